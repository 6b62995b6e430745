"""usdskin-wrinkles: static and dynamic skin wrinkles for OpenUSD meshes.

Implements Wu, Kalra & Magnenat Thalmann, "Simulation of Static and Dynamic
Wrinkles of Skin" (Computer Animation '96).

Importing this package registers the codeless schema plugin
(``plugins/skinWrinkles``) with USD's plugin registry. It must therefore be
imported before anything builds the schema registry (``UsdGeom.Mesh.Define``,
``Usd.SchemaRegistry()``...). For other hosts (usdview, renderers) put
:func:`plugin_path` on ``PXR_PLUGINPATH_NAME`` before any ``from pxr import``.
"""

from __future__ import annotations

import os
from pathlib import Path

__version__ = "0.1.0"

__all__ = ["plugin_path", "__version__"]


def plugin_path() -> str:
    """Folder holding the schema plugin's ``plugInfo.json``.

    Suitable for ``PXR_PLUGINPATH_NAME``.
    """
    here = Path(__file__).resolve().parent
    for candidate in (here / "plugins" / "skinWrinkles", here.parent / "plugins" / "skinWrinkles"):
        if (candidate / "plugInfo.json").is_file():
            return str(candidate)
    raise RuntimeError(f"usdskin-wrinkles schema plugin not found next to {here}")


def _register_plugin() -> None:
    # Registration only: querying the schema registry here would lock it
    # before other plugins (and ours, in hosts) are registered.
    from pxr import Plug

    path = plugin_path()
    already = os.environ.get("PXR_PLUGINPATH_NAME", "").split(os.pathsep)
    if path in already:
        return
    Plug.Registry().RegisterPlugins([path])


_register_plugin()

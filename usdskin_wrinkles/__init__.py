"""usdskin-wrinkles: static and dynamic skin wrinkles for OpenUSD meshes.

Implements Wu, Kalra & Magnenat Thalmann, "Simulation of Static and Dynamic
Wrinkles of Skin" (Computer Animation '96).

Layers (imports point one way only, see docs/architecture.md)::

    cli -> pipeline -> usd -> core

- :mod:`usdskin_wrinkles.core`: numpy/scipy only, never pxr (the paper's equations).
- :mod:`usdskin_wrinkles.usd`: every pxr import (schema, parameters, reading, writing).
- :mod:`usdskin_wrinkles.pipeline`: the processor and the simulator.

Importing this package does not import pxr, nor any layer above core (a host that
already has pxr loaded imports :mod:`usdskin_wrinkles.usd` itself). Importing
:mod:`usdskin_wrinkles.usd` (or anything below it) registers the codeless schema
plugin with USD's plugin registry, so import it before anything builds the schema
registry (``UsdGeom.Mesh.Define``, ``Usd.SchemaRegistry()``...). For other hosts (usdview,
renderers) put :func:`plugin_path` on ``PXR_PLUGINPATH_NAME`` before any
``from pxr import``.
"""

from __future__ import annotations

from pathlib import Path

from usdskin_wrinkles.core.errors import UsageError, WrinkleError

__version__ = "0.1.0"

__all__ = ["plugin_path", "validator_plugin_path", "WrinkleError", "UsageError", "PxrUnavailable",
           "MIN_USD_VERSION", "__version__"]

#: The oldest OpenUSD (``pxr``) the package supports, as ``(major, minor)``.
MIN_USD_VERSION = (24, 8)


class PxrUnavailable(ImportError):  # noqa: N818 - an ImportError, named for what is missing
    """No usable OpenUSD Python module (``pxr``): none at all, or one older than
    :data:`MIN_USD_VERSION`. Raised by ``import usdskin_wrinkles.usd`` (and so by
    every subcommand that reads USD) with one line that says what is missing."""

_PLUGINS = Path(__file__).resolve().parent / "plugins"


def _plugin_folder(name: str) -> str:
    folder = _PLUGINS / name
    if not (folder / "plugInfo.json").is_file():
        raise RuntimeError(f"usdskin-wrinkles plugin {name} not found: {folder}/plugInfo.json "
                           "is missing (a broken install?)")
    return str(folder)


def plugin_path() -> str:
    """Folder of the codeless schema plugin (``plugInfo.json`` + ``generatedSchema.usda``),
    shipped as package data in ``usdskin_wrinkles/plugins/skinWrinkles``.

    It holds no Python: put it on ``PXR_PLUGINPATH_NAME`` in any USD host
    (usdview, renderers) to make the three schemas known, with or without this
    package installed. ``usdskin-wrinkles plugin-path`` prints it.
    """
    return _plugin_folder("skinWrinkles")


def validator_plugin_path() -> str:
    """Folder of the second, Python plugin that declares our UsdValidation validators
    (module ``usdskin_wrinkles.usd.validation``). Importing :mod:`usdskin_wrinkles.usd`
    registers it; a host that has this package importable may also put it on
    ``PXR_PLUGINPATH_NAME`` to get the validators without importing us."""
    return _plugin_folder("skinWrinklesValidators")


"""The USD layer: every ``pxr`` import of the package lives below this folder.

Importing it first checks the host's ``pxr`` (any OpenUSD from 24.8 on: usd-core, or
the pxr that a DCC such as Blender, Houdini or Maya bundles). Without one, or with an
older one, it raises :class:`usdskin_wrinkles.PxrUnavailable` with one line that says
what is missing. Then it registers our plugins with USD's plugin registry:

- the codeless schema plugin (``plugins/skinWrinkles``: ``plugInfo.json`` +
  ``generatedSchema.usda``, no Python), which any host may also find through
  ``PXR_PLUGINPATH_NAME``;
- the Python validator plugin (``plugins/skinWrinklesValidators``), which declares
  the validators of :mod:`usdskin_wrinkles.usd.validation`. Only our package adds it,
  so a host that has the schema plugin but not this package never tries to import
  us and keeps every stock validator. A USD that cannot register Python validators
  (before 26.5, :data:`usdskin_wrinkles.usd.compat.CAN_REGISTER_VALIDATORS`) does not
  get it: there our validators run through our own ``validate`` path.

Registration only: querying the schema registry here would lock it before other
plugins are registered.

Public API (what a user or TD calls; the adapters behind it are imported from their
modules):

- the schemas: :class:`SkinWrinklesAPI`, :class:`SkinWrinkleCurveAPI`,
  :class:`SkinMuscleAPI`;
- authoring (``usdskin-wrinkles apply``): :func:`apply`, :class:`CurveSpec`,
  :class:`ApplyResult`;
- checking (``validate``): :func:`validate_stage`, :func:`validate_file`, and of a
  written output :func:`validate_output`;
- reporting (``inspect``): :func:`inspect_stage`, :func:`inspect_file`,
  :func:`format_reports`;
- reading: :func:`open_stage` (one-line errors), :func:`read_mesh_params` and its
  frozen :class:`MeshParams`, :class:`CurveParams`, :class:`MuscleParams`;
  :func:`read_mesh` (a ``UsdGeom.Mesh`` as :class:`usdskin_wrinkles.core.MeshData`).

The names are imported lazily (on first use): ``inspect``, ``validate`` and ``apply``
import this package without loading numpy.
"""

from __future__ import annotations

import os

from usdskin_wrinkles import MIN_USD_VERSION, PxrUnavailable
from usdskin_wrinkles.core.lazy import exports_table, lazy_exports

_INSTALL_HINT = ("pip install 'usdskin-wrinkles[usd]' (usd-core), or run it inside a host "
                 "that provides pxr (Blender, Houdini, Maya, an OpenUSD build)")


def _check_pxr() -> None:
    """Raise :class:`PxrUnavailable` (one line) unless ``pxr`` >= MIN_USD_VERSION imports."""
    minimum = ".".join(map(str, MIN_USD_VERSION))
    try:
        from pxr import Usd
    except ImportError as exc:
        raise PxrUnavailable(f"usdskin-wrinkles needs OpenUSD's Python module pxr ({minimum} "
                             f"or newer) and cannot import it ({exc}): {_INSTALL_HINT}"
                             ) from None
    version = tuple(Usd.GetVersion()[1:])
    if version < MIN_USD_VERSION:
        import pxr

        where = os.path.dirname(getattr(pxr, "__file__", "") or "") or "?"
        raise PxrUnavailable(f"usdskin-wrinkles needs OpenUSD {minimum} or newer; the pxr at "
                             f"{where} is {'.'.join(map(str, version))}: {_INSTALL_HINT}")


def _register_plugins() -> None:
    from pxr import Plug

    from usdskin_wrinkles import plugin_path, validator_plugin_path
    from usdskin_wrinkles.usd.compat import CAN_REGISTER_VALIDATORS

    already = {os.path.realpath(p)
               for p in os.environ.get("PXR_PLUGINPATH_NAME", "").split(os.pathsep) if p}
    wanted = [plugin_path()] + ([validator_plugin_path()] if CAN_REGISTER_VALIDATORS else [])
    paths = [p for p in wanted if os.path.realpath(p) not in already]
    if paths:
        Plug.Registry().RegisterPlugins(paths)


_check_pxr()
_register_plugins()


#: where each public name is defined: ``submodule: Name Name ...``
_EXPORTS = exports_table("""
    schema: SkinWrinklesAPI SkinWrinkleCurveAPI SkinMuscleAPI
    authoring: apply CurveSpec ApplyResult
    validation: validate_stage validate_file
    output_validation: validate_output
    report: inspect_stage inspect_file format_reports
    stages: open_stage
    params: read_mesh_params MeshParams CurveParams MuscleParams
    mesh_data: read_mesh
""")

__all__ = ["SkinWrinklesAPI", "SkinWrinkleCurveAPI", "SkinMuscleAPI", "apply",
           "CurveSpec", "ApplyResult", "validate_stage", "validate_file",
           "validate_output", "inspect_stage", "inspect_file", "format_reports",
           "open_stage", "read_mesh_params", "MeshParams", "CurveParams", "MuscleParams",
           "read_mesh"]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

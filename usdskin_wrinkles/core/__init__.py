"""The core layer: numpy/scipy only, never ``pxr``; the paper's equations as array code.

Public API (what a user or TD calls; everything else is imported from its module):

- errors: :class:`WrinkleError` (one line: prim, attribute, problem), :class:`UsageError`;
- the mesh: :class:`MeshData` (triangles, per-corner UVs, seams);
- micro structure (§3.1.1, eqs. 1-3): :class:`MicroParams`, :func:`micro_height`,
  :func:`write_micro_texture` (and the subpackage :mod:`.micro`);
- macro structure (§3.1.2, eq. 4): :func:`fit_curve`, :func:`macro_height`,
  :class:`MacroBands` (and :mod:`.macro`);
- mechanics (§3.2): :class:`StrainAnalyzer`, :func:`bulge_height`,
  :class:`SkinSimulator` (and :mod:`.mechanics`);
- textures: :func:`height_to_normal`, :func:`shade_preview`, :func:`write_height`,
  :func:`write_normal`, :func:`read_image`.

The names are imported lazily (on first use), so ``import usdskin_wrinkles`` (which
imports :mod:`.errors`) loads neither numpy nor OpenImageIO: ``inspect``, ``validate``
and ``apply`` start without the numeric stack.
"""

from __future__ import annotations

from usdskin_wrinkles.core.lazy import lazy_exports

#: public name -> the module that defines it (a subpackage maps to itself)
_EXPORTS = {
    "WrinkleError": "errors",
    "UsageError": "errors",
    "MeshData": "mesh",
    "micro": "micro",
    "MicroParams": "micro.params",
    "micro_height": "micro.height",
    "write_micro_texture": "micro.height",
    "macro": "macro",
    "fit_curve": "macro.curves",
    "macro_height": "macro.bands",
    "MacroBands": "macro.bands",
    "mechanics": "mechanics",
    "StrainAnalyzer": "mechanics.strain",
    "bulge_height": "mechanics.bulge",
    "SkinSimulator": "mechanics.biomech",
    "height_to_normal": "shading",
    "shade_preview": "shading",
    "write_height": "imagefiles",
    "write_normal": "imagefiles",
    "read_image": "imagefiles",
}

__all__ = list(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

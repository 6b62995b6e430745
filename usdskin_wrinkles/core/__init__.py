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

from usdskin_wrinkles.core.lazy import exports_table, lazy_exports

#: where each public name is defined: ``submodule: Name Name ...``
_EXPORTS = exports_table("""
    errors: WrinkleError UsageError
    mesh: MeshData
    micro: micro
    micro.params: MicroParams
    micro.height: micro_height write_micro_texture
    macro: macro
    macro.curves: fit_curve
    macro.bands: macro_height MacroBands
    mechanics: mechanics
    mechanics.strain: StrainAnalyzer
    mechanics.bulge: bulge_height
    mechanics.biomech: SkinSimulator
    shading: height_to_normal shade_preview
    imagefiles: write_height write_normal read_image
""")

__all__ = ["WrinkleError", "UsageError", "MeshData", "micro", "MicroParams",
           "micro_height", "write_micro_texture", "macro", "fit_curve", "macro_height",
           "MacroBands", "mechanics", "StrainAnalyzer", "bulge_height", "SkinSimulator",
           "height_to_normal", "shade_preview", "write_height", "write_normal",
           "read_image"]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

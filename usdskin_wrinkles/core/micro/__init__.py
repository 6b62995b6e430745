"""Micro structure (paper §3.1.1, eqs. 1-3): the small-scale skin relief.

The paper's API (what a user or TD calls):

- :class:`MicroParams`: the parameters of the micro structure (levels, cell size,
  level ratio, ridge height, exponent, alpha, anisotropy, seed, ridge shape);
- :func:`furrow_triangulations`: the hierarchy of Delaunay triangulations whose edges
  are the furrows, one per level (§3.1.1);
- :func:`shape_function`: the ridge shape of one triangle (eqs. 1-2);
- :func:`micro_height`: the height field of the whole hierarchy (eq. 3), ``(H, W)``
  float32 in scene units;
- :func:`write_micro_texture`: the standalone micro texture writer (height, normal and
  preview files; ``usdskin-wrinkles micro``).

The machinery behind it stays in the submodules, imported from there:
:mod:`.params` (the check before work, sizes, memory estimate), :mod:`.furrows` (the
levels), :mod:`.convex_delaunay` and :mod:`.point_location` (triangulation kernels),
:mod:`.height`, and beyond the paper :mod:`.dynamic` (the height filtered per frame
along the principal strains, after Nagano 2015).
"""

from __future__ import annotations

from usdskin_wrinkles.core.micro.height import (
    furrow_triangulations,
    micro_height,
    shape_function,
    write_micro_texture,
)
from usdskin_wrinkles.core.micro.params import MicroParams

__all__ = ["MicroParams", "furrow_triangulations", "shape_function", "micro_height",
           "write_micro_texture"]

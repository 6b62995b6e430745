"""Macro structure (paper §3.1.2, eq. 4): wrinkle curves (:mod:`.curves`), their mapping to
texture space (:mod:`.projection`) and their bulge bands (:mod:`.bands`).

The names below are re-exported from the submodules; import either.
"""

from __future__ import annotations

from usdskin_wrinkles.core.macro import bands, curves, projection
from usdskin_wrinkles.core.macro.bands import (
    CREASE_PROFILES,
    PROFILES,
    BandCoordinates,
    BandGeometry,
    MacroBands,
    MacroCurve,
    band_coordinates,
    bulge_profile,
    crease_profile,
    furrow_profile,
    macro_height,
    shape_function,
)
from usdskin_wrinkles.core.macro.curves import (
    add_deviation,
    arc_length,
    constraint_polyline,
    fit_bspline,
    fit_curve,
    polyline_normals,
    sample_polyline,
)
from usdskin_wrinkles.core.macro.projection import (
    DEFAULT_TOLERANCE_FRACTION,
    cylindrical_projection,
    default_tolerance,
    planar_projection,
    project_to_surface,
)

__all__ = [*bands.__all__, *curves.__all__, *projection.__all__]

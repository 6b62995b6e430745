"""Mechanics (paper §3.2): strain analysis (:mod:`.strain`), the tension-field drive
(:mod:`.tension_field`), the buckling wavelength and amplitude (:mod:`.buckling`), the
bulge of expressive wrinkles (:mod:`.bulge`), spatial smoothing of strain
(:mod:`.spatial`) and the plane-stress skin simulator (:mod:`.biomech`).

The names below are re-exported from the submodules; import either.
"""

from __future__ import annotations

from usdskin_wrinkles.core.mechanics import (
    biomech,
    buckling,
    bulge,
    spatial,
    strain,
    tension_field,
)
from usdskin_wrinkles.core.mechanics.biomech import (
    COMPRESSIVE_FACTOR,
    TOLERANCE,
    Muscle,
    SkinSimulator,
    SolveResult,
    tension_field_stress,
)
from usdskin_wrinkles.core.mechanics.buckling import (
    amplitude,
    fold_rise,
    half_wavelength,
    onset_strain,
    wavelength,
)
from usdskin_wrinkles.core.mechanics.bulge import (
    CurveProbe,
    TensorInterpolator,
    across_directions,
    across_strain,
    across_stretch,
    bulge_height,
    locate_samples,
    smooth_over_frames,
    softened_excess,
)
from usdskin_wrinkles.core.mechanics.spatial import smooth_metric, smoothing_matrix
from usdskin_wrinkles.core.mechanics.strain import (
    SLACK,
    TAUT,
    WRINKLED,
    RestFrames,
    StrainAnalyzer,
    StrainResult,
    line_strains,
    nodal_forces,
    plane_stress,
    principal_axes,
    principal_strains,
    principal_stresses,
    rest_frames,
    rosette_strain,
    smooth_faces,
    strain_from_deformation_gradient,
    tension_field_state,
    vertex_average,
    vertex_average_matrix,
)
from usdskin_wrinkles.core.mechanics.tension_field import (
    across_drive,
    tension_field_class,
    wrinkle_drive,
)

__all__ = [*strain.__all__, *tension_field.__all__, *buckling.__all__, *bulge.__all__,
           *spatial.__all__, *biomech.__all__]

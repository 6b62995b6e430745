"""Absolute curve activation: how far a pose drives a wrinkle line (issue 22).

A curve's activation at a frame is a function of that frame's deformation only:

    drive_c(t)      = mean over the curve's polyline samples i of w_i(t)
    activationRaw_c = drive_c(t) / fullDrive_c
    activation_c    = clip(activationRaw_c, 0, 1)

where ``w_i = drive·(n·e2)²`` is the wrinkling strain across the curve at sample ``i``
(the tension-field drive projected across it, :func:`.tension_field.across_drive`,
``CurveProbe.wrinkle_drive(points)[0]``; the strain pass stores it as the curve's
``strains`` ``λ − 1 = −w``, float32) and ``fullDrive_c`` the curve's reference drive
(``skinWrinkles:curve:<name>:fullDrive``): ``discover`` authors the :func:`curve_drive`
of the full-weight pose it traced, so that pose has activation 1; a hand-drawn curve
gets :data:`DEFAULT_FULL_DRIVE`. No other frame enters: every chunk, clip, merge and
shot gives one pose one activation.

A static curve (a furrow present at rest) has no drive; its activation is 1 at every
frame (its band is always on).

Pure numpy.
"""

from __future__ import annotations

import numpy as np

__all__ = ["DEFAULT_FULL_DRIVE", "curve_drive", "across_strains", "activation"]

#: reference drive of a curve without ``fullDrive`` (a hand-drawn line): a wrinkling
#: strain of 0.2 across the line, a full expression on the ICT FaceKit targets (their
#: discovered lines: median 0.17-0.20, all 0.12-0.29 at full weight, docs/processor.md),
#: well past the buckling onset (0.11 at the default stiffness ratio): a crease
#: 0.55 mm high, 29° steep at the default band (docs/look.md)
DEFAULT_FULL_DRIVE = 0.2


def across_strains(stretch: np.ndarray) -> np.ndarray:
    """``(M,)`` float32 ``λ − 1 = −w`` of the stretch ``λ (M,)`` across a curve
    (``CurveProbe.wrinkle_stretch(points)``): what the strain pass stores as the
    curve's ``strains`` and :func:`curve_drive` reads (``discover`` uses it on the
    full-weight pose, so the two see the same float32 values)."""
    return (np.asarray(stretch, np.float64) - 1.0).astype(np.float32)


def curve_drive(strains: np.ndarray) -> float:
    """The drive under a curve at one frame: the mean of ``w = −strains`` over its
    ``(M,)`` polyline samples (dimensionless strain, ≥ 0; 0 for no sample)."""
    s = np.asarray(strains, np.float64)
    if not s.size:
        return 0.0
    return float(max(-s.mean(), 0.0))


def activation(drive: np.ndarray, full_drive: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(activation, raw)`` ``(C,)`` float64 of one frame from per-curve drives and
    reference drives ``(C,)`` (> 0): ``raw = drive / full_drive``, ``activation =
    clip(raw, 0, 1)``."""
    d = np.asarray(drive, np.float64)
    f = np.asarray(full_drive, np.float64)
    if np.any(~(f > 0)):
        raise ValueError("a reference drive (fullDrive) must be > 0")
    raw = d / f
    return np.clip(raw, 0.0, 1.0), raw

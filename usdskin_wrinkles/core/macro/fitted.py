"""A wrinkle curve after fitting into texture space (paper §3.1.2): :class:`CurveInfo`
(its polyline in ``(s, t)`` and the parameters of its band, eq. 4, and bulge,
l_b² = l² + d²), :class:`FittedCurve` (the curve with the rest-surface samples it was
fitted from) and the seeded deviation of a 3-D curve within the surface.

numpy only: :func:`usdskin_wrinkles.usd.curves.read_curves` fills them from the
authored ``SkinWrinkleCurveAPI`` values; plans that carry them unpickle without pxr.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from usdskin_wrinkles.core.macro.curves import add_deviation
from usdskin_wrinkles.core.mechanics.activation import DEFAULT_FULL_DRIVE

__all__ = ["CurveInfo", "FittedCurve", "deviate_on_surface"]


@dataclass
class CurveInfo:
    """One wrinkle curve after fitting (texture space).

    Attributes:
        name: the curve's instance name (``skinWrinkles:curve:<name>``).
        kind: ``"static"`` or ``"expressive"``.
        uv: ``(M, 2)`` float64 polyline in ``(s, t)``.
        band_size: half width of the band on each side of the furrow (eq. 4's
            bandsize), scene units.
        depth: depth of the macro furrow at the line, scene units.
        bulge_height: the constant height of a static curve, the cap of an expressive
            one, scene units.
        gain: scale applied to the strain-driven bulge height of an expressive curve.
        threshold: buckling threshold c0 of the compression across the curve.
        shape: bulge shape function across the band (``core.macro.bands.PROFILES``,
            paper Fig. 9).
        static_heights: ``(M,)`` per-sample height of a static curve (0 when expressive).
        softening: onset width of the bulge response (strain).
        full_drive: reference drive of activation 1 (``fullDrive``,
            ``core.mechanics.activation``).
    """

    name: str
    kind: str  # static | expressive
    uv: np.ndarray  # (M, 2) polyline in (s, t)
    band_size: float
    depth: float
    bulge_height: float
    gain: float
    threshold: float
    shape: str
    static_heights: np.ndarray  # (M,)
    softening: float = 0.0  # onset width of the bulge response (strain)
    full_drive: float = DEFAULT_FULL_DRIVE  # reference drive of activation 1 (strain)


@dataclass
class FittedCurve:
    """A fitted curve before baking: texture-space samples and per-sample faces.

    Attributes:
        info: the curve in texture space.
        faces: ``(M,)`` triangle of each sample.
        samples3: ``(M, 3)`` rest-space samples of a 3D curve (None for ``uvPoints``).
        bary: ``(M, 3)`` barycentrics of the samples' closest points in ``faces`` (3D
            curves; computed once here and reused by :func:`texspace.curve_runs`).
    """

    info: CurveInfo
    faces: np.ndarray
    samples3: np.ndarray | None
    bary: np.ndarray | None = None

    @property
    def projection(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(face (M,), bary (M, 3))`` of a 3D curve's samples on the rest mesh."""
        if self.samples3 is None or self.bary is None:
            return None
        return self.faces, self.bary


def deviate_on_surface(samples: np.ndarray, normals: np.ndarray, amplitude: float,
                       seed: int) -> np.ndarray:
    """Smooth seeded deviation of a 3-D polyline across itself, within the surface
    (paper §3.1.2, :func:`~usdskin_wrinkles.core.macro.curves.add_deviation` along the
    arc length).

    Args:
        samples: ``(M, 3)`` polyline, scene units.
        normals: ``(M, 3)`` unit surface normal at each sample.
        amplitude: largest displacement, scene units (``<= 0``: unchanged).
        seed: random seed (the schema's ``seed``).

    Returns:
        ``(M, 3)`` float64 samples moved along ``normals × tangent``.
    """
    seg = np.linalg.norm(np.diff(samples, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    if arc[-1] <= 0 or amplitude <= 0:
        return samples
    flat = np.stack([arc, np.zeros_like(arc)], axis=1)
    offset = add_deviation(flat, amplitude, seed)[:, 1]  # left normal of +x is +y
    tan = np.gradient(samples, axis=0)
    side = np.cross(normals, tan)
    side /= np.maximum(np.linalg.norm(side, axis=1, keepdims=True), 1e-300)
    return samples + offset[:, None] * side

"""Wrinkle curves of a mesh, fitted in texture space (paper §3.1.2, DESIGN §5).

:func:`read_curves` fits every ``SkinWrinkleCurveAPI`` instance of a mesh, as read by
:func:`usdskin_wrinkles.usd.params.read_curve_params` (no prim needed): a
B-spline through ``points`` (projected on the rest surface, then sampled at about
one sample per texel of 3D length) or through ``uvPoints`` (in pixels), the seeded
deviation, and the parameters of the band (eq. 4) and of the bulge (l0² = l² + d²).
Bad values raise :class:`WrinkleError` naming the prim and the curve attribute. The
results are the pure :class:`~usdskin_wrinkles.core.macro.fitted.FittedCurve` s.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.core.macro.fitted import CurveInfo, FittedCurve, deviate_on_surface
from usdskin_wrinkles.usd.params import CurveParams

__all__ = ["read_curves"]


def read_curves(curves: Sequence[CurveParams], md, rest: np.ndarray, rasters: dict, res: int,
                scene_per_texel: float) -> list[FittedCurve]:
    """Fit every curve of ``curves`` (paper §3.1.2), read by
    :func:`usdskin_wrinkles.usd.params.read_curve_params` (values already checked
    against the schema's limits)."""
    from usdskin_wrinkles.core import geometry, macro, texspace
    from usdskin_wrinkles.core.mechanics.bulge import locate_samples

    out = []
    for cp in curves:
        path, name = cp.prim, cp.name
        band = float(cp.band_size)  # > 0: checked against the schema by read_curve_params
        has3, hasuv = cp.points is not None, cp.uv_points is not None
        if has3 and hasuv:
            raise WrinkleError("both points and uvPoints are authored (use one)", prim=path,
                               attr=cp.attr("points"))
        if not has3 and not hasuv:
            raise WrinkleError("a curve needs at least 2 points (neither points nor "
                               "uvPoints is authored)", prim=path, attr=cp.attr("points"))
        attr = cp.attr("points" if has3 else "uvPoints")
        control = np.asarray(cp.points if has3 else cp.uv_points, np.float64)
        if len(control) < 2:
            raise WrinkleError(f"a curve needs at least 2 points, got {len(control)}",
                               prim=path, attr=attr)
        fit = str(cp.fit)
        degree = int(cp.degree)
        dev = float(cp.deviation)
        seed = int(cp.seed)
        samples3 = bary = None
        try:
            if has3:
                macro.project_to_surface(control, rest, md.tris, md.uv)  # tolerance check
                dense = macro.fit_curve(control, fit, degree, spacing=scene_per_texel)
                _, face, bary, _ = geometry.closest_point_on_mesh(dense, rest, md.tris)
                if dev > 0:
                    p = rest[md.tris[face]]
                    nrm = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
                    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
                    dense = deviate_on_surface(dense, nrm, dev, seed)
                    _, face, bary, _ = geometry.closest_point_on_mesh(dense, rest, md.tris)
                samples3 = dense
                uv = np.einsum("mk,mkd->md", bary, md.uv[face])
            else:
                texspace.check_uv_points(control, rasters)
                dense = macro.fit_curve(control * res, fit, degree, spacing=1.0)
                if dev > 0:
                    dense = macro.add_deviation(dense, dev / scene_per_texel, seed)
                uv = dense / res
                face, _ = locate_samples(uv, md.uv)
        except ValueError as exc:
            raise WrinkleError(str(exc), prim=path, attr=attr) from None
        kind = str(cp.kind)
        bh = float(cp.bulge_height)
        info = CurveInfo(
            name=name, kind=kind, uv=uv, band_size=band, depth=float(cp.depth),
            bulge_height=bh, gain=float(cp.gain), threshold=float(cp.threshold),
            shape=str(cp.bulge_shape), softening=float(cp.softening),
            full_drive=float(cp.full_drive),
            static_heights=np.full(len(uv), bh if kind == "static" else 0.0))
        out.append(FittedCurve(info=info, faces=np.asarray(face), samples3=samples3,
                               bary=bary))
    return out

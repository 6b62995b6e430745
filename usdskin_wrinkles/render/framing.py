"""Where a processed stage wrinkles: the world box the preview camera frames by default.

Runs on the usd-core side (it reads the stage with the package's own mesh and
deformation readers) and hands the box to the Storm worker, which frames it
(``frame_box`` in the job). A curve counts where its baked bulge height
(``skinWrinkles:curve:<name>:heights``, one value per polyline sample, scene units)
is non-zero at a rendered frame, or everywhere along it for a static curve with a
furrow or a bulge. The samples' texture-space polyline
(``skinWrinkles:curve:<name>:polyline``) is located on the mesh through a
face-id raster of its UVs, carried to the deformed surface of each rendered frame
(barycentric in the located triangle) and into world space; the box is then grown by
the curve's ``bandSize`` (the band reaches that far from the curve, paper eq. 4).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from usdskin_wrinkles.core.errors import WrinkleError

log = logging.getLogger("usdskin_wrinkles.render")

#: Texels per side of the face-id raster that locates polyline samples on the mesh.
LOCATE_RESOLUTION = 512
#: A bulge height below this fraction of the curve's band size counts as flat.
FLAT_FRACTION = 1e-6


@dataclass
class WrinkleRegion:
    """World-space box of the wrinkled skin over the rendered frames.

    Attributes:
        lo, hi: ``(3,)`` float64 box corners (world units).
        meshes: prim paths of the meshes that contributed.
        curves: number of curves that contributed.
        whole_animation: True when no curve wrinkles at the rendered frames, so the
            box covers where they wrinkle at any baked frame instead.
    """

    lo: np.ndarray
    hi: np.ndarray
    meshes: list[str] = field(default_factory=list)
    curves: int = 0
    whole_animation: bool = False


def _attr_values(attr, times: Sequence[float | None]) -> list[np.ndarray]:
    from pxr import Usd

    out = []
    for t in times:
        v = attr.Get(Usd.TimeCode.Default() if t is None else Usd.TimeCode(t))
        if v is not None:
            out.append(np.abs(np.asarray(v, dtype=np.float64)))
    return out


def _active_samples(prim, curve, times: Sequence[float | None]) -> tuple[np.ndarray, bool]:
    """``(M,)`` bool: polyline samples of ``curve`` (CurveParams) that wrinkle at
    ``times``, and whether that needed every baked frame instead."""
    poly = prim.GetAttribute(f"skinWrinkles:curve:{curve.name}:polyline")
    n = len(poly.Get())
    if curve.kind == "static" and (float(curve.depth) > 0 or float(curve.bulge_height) > 0):
        return np.ones(n, bool), False
    heights = prim.GetAttribute(f"skinWrinkles:curve:{curve.name}:heights")
    if not heights or not heights.HasAuthoredValue():
        return np.zeros(n, bool), False
    flat = FLAT_FRACTION * float(curve.band_size)
    for frames, fallback in ((list(times), False),
                             ([float(t) for t in heights.GetTimeSamples()], True)):
        active = np.zeros(n, bool)
        for h in _attr_values(heights, frames):
            if len(h) == n:
                active |= h > flat
        if active.any():
            return active, fallback
    return active, False


def _locate(md, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Triangle ``(K,)`` and barycentrics ``(K, 3)`` of UV points ``(K, 2)`` on the
    mesh ``md`` (MeshData), through a face-id raster; points on no face are dropped
    (returned with triangle -1)."""
    from usdskin_wrinkles.core.texspace import rasterize, tile_of, uv_to_px

    rasters = rasterize(md.uv, LOCATE_RESOLUTION)
    tri = np.full(len(uv), -1, np.int64)
    bary = np.zeros((len(uv), 3))
    tiles = tile_of(uv)
    for tile, raster in rasters.items():
        sel = np.nonzero(tiles == tile)[0]
        if not len(sel):
            continue
        px = np.floor(uv_to_px(uv[sel], tile, raster.shape)).astype(np.int64)
        h, w = raster.shape
        px[:, 0] = np.clip(px[:, 0], 0, w - 1)
        px[:, 1] = np.clip(px[:, 1], 0, h - 1)
        tri[sel] = raster.face[px[:, 1], px[:, 0]]
        bary[sel] = raster.bary[px[:, 1], px[:, 0]]
    return tri, bary


def wrinkle_region(stage_path: str | os.PathLike,
                   times: Sequence[float | None]) -> WrinkleRegion | None:
    """The world box (:class:`WrinkleRegion`) of the wrinkled skin of every processed
    mesh of ``stage_path`` at ``times``, or None when nothing there wrinkles (no
    processed mesh, no curve with a non-zero height at any baked frame).

    A mesh that cannot be read is left out with a warning: framing never fails a render.
    """
    from usdskin_wrinkles.usd.deform import Deformer
    from usdskin_wrinkles.usd.mesh_data import read_mesh
    from usdskin_wrinkles.usd.params import read_curve_params
    from usdskin_wrinkles.usd.stages import open_stage

    stage = open_stage(str(stage_path))
    lows, highs, meshes, n_curves, fallback = [], [], [], 0, False
    for prim in stage.Traverse():
        if prim.GetTypeName() != "Mesh" or "SkinWrinklesAPI" not in prim.GetAppliedSchemas():
            continue
        try:
            curves = [c for c in read_curve_params(prim)
                      if prim.GetAttribute(f"skinWrinkles:curve:{c.name}:polyline")
                      .HasAuthoredValue()]
            picked = []
            for c in curves:
                active, whole = _active_samples(prim, c, times)
                if active.any():
                    picked.append((c, active))
                    fallback |= whole
            if not picked:
                continue
            md = read_mesh(prim)
            if md.uv is None:
                continue
            deformer = Deformer(prim)
            frames = [(t, deformer.points(t), deformer.to_world(t)) for t in times]
        except (WrinkleError, ValueError) as exc:
            log.warning("framing: %s left out (%s)", prim.GetPath(), exc)
            continue
        for c, active in picked:
            uv = np.asarray(prim.GetAttribute(f"skinWrinkles:curve:{c.name}:polyline").Get(),
                            np.float64)[active]
            tri, bary = _locate(md, uv)
            keep = tri >= 0
            if not keep.any():
                continue
            corners = md.tris[tri[keep]]                          # (K, 3) vertex ids
            for _t, pts, m in frames:
                local = np.einsum("kc,kcd->kd", bary[keep], pts[corners])
                world = local @ m[:3, :3] + m[3, :3]
                pad = float(c.band_size) * abs(np.linalg.det(m[:3, :3])) ** (1.0 / 3.0)
                lows.append(world.min(axis=0) - pad)
                highs.append(world.max(axis=0) + pad)
            n_curves += 1
        meshes.append(str(prim.GetPath()))
    if not lows:
        return None
    return WrinkleRegion(lo=np.min(lows, axis=0), hi=np.max(highs, axis=0), meshes=meshes,
                         curves=n_curves, whole_animation=fallback)


__all__ = ["WrinkleRegion", "wrinkle_region"]

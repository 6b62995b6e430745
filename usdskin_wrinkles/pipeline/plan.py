"""The static plan of a mesh: everything pass 2 needs, built once (docs/processor.md §1).

Per mesh, once (:func:`mesh_surface`): the UV Jacobians, the UV raster per UDIM tile
(texspace.py), the islands and the scene length per texel, shared by the plan and by
the curve probes of the strain pass. Per curve, once: its runs in texture space
(:func:`texspace.curve_runs`, reusing the closest points the curve fit found). Per
UDIM tile: the per-texel world size, the padding index, the static base height =
micro structure (paper §3.1.1, with the macro polylines as constraints of its
triangulation, Fig. 7) − the macro furrows (eq. 4), the tile's
:class:`~usdskin_wrinkles.core.macro.bands.MacroBands`, the window of the expressive
bands and the base normal map. A plan (:mod:`.compose`) holds numpy arrays and band
geometries only (no USD objects), so it can be pickled to texture workers.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.core.geometry import twice_areas
from usdskin_wrinkles.core.macro.fitted import FittedCurve
from usdskin_wrinkles.core.raster import padding_source
from usdskin_wrinkles.core.shading import height_to_normal
from usdskin_wrinkles.pipeline.compose import MeshPlan, TilePlan, compose_height, finish_plan
from usdskin_wrinkles.usd.curves import read_curves
from usdskin_wrinkles.usd.params import MeshParams, MicroSchemaParams

log = logging.getLogger("usdskin_wrinkles.pipeline.plan")

__all__ = ["MeshSurface", "mesh_surface", "build_plan"]


@dataclass
class MeshSurface:
    """Texture-space data of one mesh, computed once (plan and curve probes share it).

    Attributes:
        res: texels per tile side.
        jac: ``(F, 3, 2)`` rest Jacobians ``∂P/∂(s, t)`` (zero on degenerate UVs).
        ok: ``(F,)`` bool, non-degenerate UV triangles.
        px_jac: ``(F, 3, 2)`` scene units per pixel step.
        rasters: ``{tile: texspace.TileRaster}``.
        islands: ``(F,)`` UV island label per triangle.
        scene_per_texel: median scene length per texel.
    """

    res: int
    jac: np.ndarray
    ok: np.ndarray
    px_jac: np.ndarray
    rasters: dict
    islands: np.ndarray
    scene_per_texel: float
    #: ``{tile: (H, W) bool}`` texels covered only by faces outside
    #: ``skinWrinkles:faceSubset`` (they keep the base height 0); empty without a subset
    others: dict = field(default_factory=dict)

    @property
    def jacobians(self) -> tuple[np.ndarray, np.ndarray]:
        """``(jac, ok)`` as :class:`core.mechanics.bulge.CurveProbe` takes them."""
        return self.jac, self.ok


def _subset_rasters(md, res: int, face_subset: np.ndarray | None):
    """UV rasters of the faces to bake and, with ``face_subset`` (USD polygon indices,
    ``skinWrinkles:faceSubset``), the ``{tile: (H, W) bool}`` texels covered only by the
    other faces (kept at the base height 0)."""
    from usdskin_wrinkles.core import texspace

    if face_subset is None:
        return texspace.rasterize(md.uv, res), {}
    keep = np.isin(md.tri_face, face_subset)
    sub = np.flatnonzero(keep)
    rasters = texspace.rasterize(md.uv[sub], res)
    for r in rasters.values():
        r.face = np.where(r.mask, sub[np.maximum(r.face, 0)], -1).astype(np.int32)
    others = {}
    if (~keep).any():
        rest_r = texspace.rasterize(md.uv[~keep], res, tiles=list(rasters))
        others = {t: r.mask & ~rasters[t].mask for t, r in rest_r.items()}
    return rasters, others


def mesh_surface(md, rest: np.ndarray, res: int,
                 face_subset: np.ndarray | None = None) -> MeshSurface:
    """UV Jacobians, rasters, islands and texel size of a mesh (once per mesh).

    ``face_subset``: USD polygon indices to bake (``skinWrinkles:faceSubset``): only
    they are rasterised; the texels of the other faces are :attr:`MeshSurface.others`."""
    from usdskin_wrinkles.core import geometry, texspace

    jac, ok = geometry.uv_jacobians(md.uv, rest[md.tris])
    if not ok.any():
        raise WrinkleError("every UV triangle is degenerate", prim=md.path,
                           attr=f"primvars:{md.uv_primvar}")
    rasters, others = _subset_rasters(md, res, face_subset)
    if not rasters:
        raise WrinkleError("no UV triangle lies in the UDIM range", prim=md.path,
                           attr=f"primvars:{md.uv_primvar}")
    return MeshSurface(res=res, jac=jac, ok=ok, px_jac=texspace.pixel_jacobians(jac, res),
                       rasters=rasters, islands=texspace.uv_islands(md.uv, md.tris),
                       scene_per_texel=_scene_per_texel(md, rest, res), others=others)


def _static_base(micro_p: MicroSchemaParams, md, res: int, tile: int,
                 constraints: list[np.ndarray], scene_per_texel: float,
                 warned: set) -> np.ndarray:
    """Micro height ``(res, res)`` (paper §3.1.1) with macro polylines as constraints.

    ``constraints``: ``(M, 2)`` band polylines in pixels (resampled here with
    ``macro.constraint_polyline``).

    ``micro:cellSize`` (scene units) becomes texels with the local UV scale; levels
    finer than 2 texels are dropped with one warning per mesh (not an error).
    """
    from usdskin_wrinkles.core import micro
    from usdskin_wrinkles.core.micro.params import check_micro_params

    cell_scene = float(micro_p.cell_size)
    levels = int(micro_p.levels)
    ratio = float(micro_p.level_ratio)
    if levels <= 0 or float(micro_p.ridge_height) == 0.0:
        return np.zeros((res, res), np.float32)
    # 6 significant digits: the float32 rounding of the points differs between a mesh
    # authored in m, cm or mm; it must not change the furrow lattice (issue 13)
    cell_tx = float(f"{cell_scene / max(scene_per_texel, 1e-30):.6g}")
    usable = 0
    for r in range(1, levels + 1):
        if cell_tx * ratio ** (r - 1) >= 2.0:
            usable = r
    if usable < levels and md.path not in warned:
        baked = f"baking levels 1-{usable} only" if usable else "no micro structure baked"
        log.warning("%s: micro level %d (cell %.3g texels) is finer than 2 texels at "
                    "resolution %d; %s", md.path, usable + 1, cell_tx * ratio ** usable,
                    res, baked)
        warned.add(md.path)
    if usable == 0:
        return np.zeros((res, res), np.float32)
    try:
        from usdskin_wrinkles.core.macro.curves import constraint_polyline

        params = micro_p.core_params(cell_tx, usable, tile - 1001)
        check_micro_params(params, res)
        # the band polylines have one vertex per texel; every constraint vertex is a
        # triangulation vertex, so resample them at half a level-1 cell (vertices stay
        # on the polyline: the macro lines are still micro furrows, Fig. 7)
        coarse = [constraint_polyline(c, cell_tx) for c in constraints]
        h = micro.micro_height(res, params, constraints=coarse or None)
    except ValueError as exc:
        raise WrinkleError(f"micro structure: {exc}", prim=md.path,
                           attr="skinWrinkles:micro") from None
    return np.asarray(h, np.float32).reshape(res, res)


def _dynamic_tile(micro_p: MicroSchemaParams, md, rest: np.ndarray, surf: MeshSurface,
                  raster, micro_h: np.ndarray, tile_spt: float, pad_src: np.ndarray):
    """The static part of the dynamic micro structure of a tile (``micro:dynamic``):
    the blur basis of the tile's micro height (built lazily where it is used) and the
    face → texel interpolation of the texture-space strain (``core.micro.dynamic``), or
    None without micro structure."""
    from usdskin_wrinkles.core.micro import dynamic as dm
    from usdskin_wrinkles.pipeline.compose import DynamicTile

    levels = int(micro_p.levels)
    cell = float(micro_p.cell_size) / max(tile_spt, 1e-30)
    finest = [cell * float(micro_p.level_ratio) ** r for r in range(levels)]
    finest = [c for c in finest if c >= 2.0]
    if not finest or not np.any(micro_h):
        return None
    tri = rest[md.tris]
    area = 0.5 * twice_areas(tri[:, 0], tri[:, 1], tri[:, 2])
    field_ = dm.TexelStrainField(raster.face, raster.bary,
                                 dm.uv_vertex_ids(md.weld[md.tris], md.uv), area,
                                 dm.texture_metric(surf.jac))
    params = dm.DynamicMicroParams(float(micro_p.stretch_blur),
                                   float(micro_p.compression_sharpen), min(finest))
    return DynamicTile(basis=dm.MicroBasis(micro_h, params.cell), field=field_,
                       params=params, pad_src=pad_src)


def _scene_per_texel(md, rest: np.ndarray, res: int) -> float:
    """Median scene length per texel (sqrt of the 3D / texel area ratio)."""
    p = rest[md.tris]
    a3 = 0.5 * twice_areas(p[:, 0], p[:, 1], p[:, 2])
    u = md.uv
    a2 = 0.5 * np.abs(twice_areas(u[:, 0], u[:, 1], u[:, 2]))
    ok = (a2 > 1e-14) & (a3 > 0)
    if not ok.any():
        return 1.0
    return float(np.sqrt(np.median(a3[ok] / a2[ok]))) / res


def _curve_runs(fitted: list[FittedCurve], md, rest: np.ndarray, surf: MeshSurface
                ) -> list[list]:
    """Per curve, its runs over every tile (``texspace.CurveRun``), computed once."""
    from usdskin_wrinkles.core import texspace

    tiles = sorted(surf.rasters)
    out = []
    for c3 in fitted:
        c = c3.info
        extend = c.band_size / surf.scene_per_texel + 2.0
        if c3.samples3 is not None:
            rr = texspace.curve_runs(c3.samples3, rest, md.tris, md.uv, surf.islands,
                                     surf.res, extend_px=extend, projection=c3.projection)
        else:
            rr = texspace.uv_curve_runs(c.uv, surf.res, tiles=tiles, extend_px=extend)
        out.append([r for r in rr if len(r.polyline_px) >= 2])
    return out


def build_plan(params: MeshParams, md, rest: np.ndarray, res: int, fmt,
               tex_dir: Path, warned: set, surface: MeshSurface | None = None
                ) -> tuple[MeshPlan, list[FittedCurve]]:
    """The static plan of a mesh and its fitted curves.

    Args:
        params: the mesh's checked schema parameters (``usd.params``).
        md: ``core.mesh.MeshData``; rest: ``(V, 3)`` rest points.
        res: texels per tile side; fmt: ``"exr"``, ``"png"``, ``"png8"`` or a
            ``core.texformat.TextureFormat``.
        tex_dir: the mesh's texture folder.
        warned: keys already warned about (one warning per mesh).
        surface: :func:`mesh_surface` of the mesh when the caller shares it (computed
            here otherwise).
    """
    from usdskin_wrinkles.core import texspace
    from usdskin_wrinkles.core.macro import bands as macro
    from usdskin_wrinkles.core.mechanics.bulge import locate_samples

    surf = surface if surface is not None else mesh_surface(md, rest, res)
    if surf.res != res:
        raise ValueError(f"mesh surface of resolution {surf.res} for a plan at {res}")
    spt, px_jac = surf.scene_per_texel, surf.px_jac
    curves3 = read_curves(params.curves, md, rest, surf.rasters, res, spt)
    curves = [c.info for c in curves3]
    curve_runs = _curve_runs(curves3, md, rest, surf)
    tile_plans = []
    max_range = 1e-6
    ridge = float(params.micro.ridge_height)
    for tile, raster in surf.rasters.items():
        mask = raster.mask
        ts = texspace.texel_world_size(raster, surf.jac, fill=True)
        ts = np.where(ts > 0, ts, np.float32(spt))
        other = surf.others.get(tile)
        # texels of faces outside faceSubset are "covered" (no padding over them)
        pad_src = padding_source(mask if other is None else mask | other)
        isl = texspace.island_image(raster, surf.islands)
        runs = [(ci, run) for ci, rr in enumerate(curve_runs) for run in rr if run.tile == tile]
        constraints = [run.polyline_px for _, run in runs]
        tile_spt = (float(np.median(np.sqrt(ts[..., 0] * ts[..., 1])[mask]))
                    if mask.any() else spt)
        micro_h = _static_base(params.micro, md, res, tile, constraints, tile_spt, warned)
        geoms, band_curves = [], []
        for ci, run in runs:
            c = curves[ci]
            try:
                if run.face is None or np.all(run.face < 0):
                    run.face, _ = locate_samples(texspace.px_to_uv(run.polyline_px, tile, res),
                                                 md.uv)
                half = run.half_width_px(c.band_size, px_jac)
                allowed = (isl == run.island) if run.island >= 0 else (
                    None if other is None else mask)
                g = macro.BandGeometry.build(
                    run.to_macro_curve(half, c.depth, c.static_heights, c.shape, allowed),
                    (res, res))
            except ValueError as exc:
                raise WrinkleError(str(exc), prim=md.path,
                                   attr=f"skinWrinkles:curve:{c.name}") from None
            geoms.append(g)
            band_curves.append(ci)
        bands = macro.MacroBands((res, res), geoms)
        base = micro_h.reshape(-1) - bands.furrow
        if other is not None:
            base[other.reshape(-1)] = 0.0  # other faces: base height, no micro
        bulge_max = max([c.bulge_height for c in curves], default=0.0)
        depth_max = max([c.depth for c in curves], default=0.0)
        max_range = max(max_range, ridge + bulge_max + depth_max)
        static_h = [c.static_heights for c in curves]
        tp = TilePlan(tile=tile, res=res, base=base.astype(np.float32),
                      base_normal=np.zeros((res, res, 3), np.float32), texel_size=ts,
                      pad_src=pad_src, bands=bands, band_curves=band_curves, window=None)
        # expressive bands that cover texels (a band narrower than a texel covers none)
        dyn = [g for g, ci in zip(geoms, band_curves, strict=True)
               if curves[ci].kind == "expressive" and g.index.size]
        if dyn:
            allidx = np.concatenate([g.index for g in dyn])
            rr_, cc_ = allidx // res, allidx % res
            tp.window = (int(max(rr_.min() - 2, 0)), int(min(rr_.max() + 3, res)),
                         int(max(cc_.min() - 2, 0)), int(min(cc_.max() + 3, res)))
            y0, y1, x0, x1 = tp.window
            inwin = np.zeros((res, res), bool)
            inwin[y0:y1, x0:x1] = True
            inwin = inwin.reshape(-1)
            dst = np.flatnonzero((pad_src != np.arange(res * res)) & inwin[pad_src])
            tp.win_pad_dst, tp.win_pad_src = dst, pad_src[dst]
        if params.micro.dynamic:
            tp.dynamic = _dynamic_tile(params.micro, md, rest, surf, raster, micro_h,
                                       tile_spt, pad_src)
        finish_plan(tp)
        # base normal: static curves at their static height, expressive at 0
        height = compose_height(tp, static_h)
        nrm_img = height_to_normal(height, ts)
        tp.base_normal = nrm_img.reshape(-1, 3)[pad_src].reshape(res, res, 3)
        if not (np.all(np.isfinite(height)) and np.all(np.isfinite(tp.base_normal))):
            raise WrinkleError("non-finite static texture values (refusing to write NaN)",
                               prim=md.path)
        tile_plans.append(tp)
    from usdskin_wrinkles.core.texformat import TextureFormat

    tf = TextureFormat.of(fmt)
    plan = MeshPlan(path=md.path, name=md.name, tex_dir=str(tex_dir), fmt=tf.ext,
                    tiles=tile_plans, curves=curves, png_range=max_range, texfmt=tf)
    return plan, curves3

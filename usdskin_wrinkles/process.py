"""The processor: bake static and dynamic wrinkles of a stage (DESIGN §5, paper §3).

``process_stage(INPUT, OUTPUT, ...)`` reads every mesh with ``SkinWrinklesAPI``
(or the prims given), and:

1. once per mesh: texture space (UV raster per UDIM tile, per-texel world size,
   padding), curve polylines (B-spline fit, projection to UV, deviation), the
   static base height = micro structure (paper §3.1.1, macro polylines as
   constraints) − macro furrows, and the band geometry of every curve (eq. 4);
2. pass 1 over frames, in this process and streaming (flat memory): deformed
   points → strain analysis (primvars) and, per expressive curve, the stretch
   across the wrinkle at every polyline sample → bulge heights (l0² = l² + d²);
   optional temporal smoothing of the heights over all frames;
3. pass 2 over frames, in ``jobs`` worker processes: height = base + bulge bands
   scaled by the frame's per-sample heights (only band windows are recomputed),
   normals from the per-texel world size, padding, atomic texture writes. A
   frame's textures depend only on the static plan and the frame's heights, so
   the bytes are identical whatever ``jobs`` is;
4. the output layer(s), written last and atomically, then UsdValidation.

Farm splitting: run chunks with ``frames="A:B"`` and ``write_layer=False`` into a
shared texture folder, then one final run over all frames with
``reuse_textures=True``, which skips frames whose textures exist and writes the
layer (see docs/processor.md).
"""

from __future__ import annotations

import logging
import math
import os
import signal
import sys
import tempfile
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import WrinkleError

log = logging.getLogger("usdskin_wrinkles.process")

__all__ = ["process_stage", "ProcessSummary", "parse_frames", "texture_name"]

# ----------------------------------------------------------------------------------
# frames and names
# ----------------------------------------------------------------------------------


def parse_frames(spec: str | None) -> tuple[float, float, float] | None:
    """Parse ``A:B[:STEP]`` (or ``A`` for one frame; ``None``/``"all"`` → default range)."""
    if spec is None or str(spec).strip().lower() in ("", "all"):
        return None
    parts = str(spec).split(":")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise WrinkleError(f"--frames {spec!r}: expected A:B[:STEP] with numbers") from None
    if len(vals) == 1:
        vals = [vals[0], vals[0], 1.0]
    elif len(vals) == 2:
        vals.append(1.0)
    elif len(vals) != 3:
        raise WrinkleError(f"--frames {spec!r}: expected A:B[:STEP]")
    a, b, step = vals
    if not (math.isfinite(a) and math.isfinite(b) and step > 0 and b >= a):
        raise WrinkleError(f"--frames {spec!r}: need A <= B and STEP > 0")
    return a, b, step


def frame_label(t: float | None) -> str:
    """File label of a frame: ``0012`` for integers, ``0012.500`` otherwise, "" for static."""
    if t is None:
        return ""
    if float(t).is_integer():
        return f"{int(t):04d}"
    return f"{t:08.3f}"


def texture_name(kind: str, t: float | None, ext: str, udim: bool) -> str:
    """``height.0012.exr``, ``height.0012.<UDIM>.exr``; static: ``height.exr``."""
    parts = [kind]
    lab = frame_label(t)
    if lab:
        parts.append(lab)
    if udim:
        parts.append("<UDIM>")
    return ".".join(parts) + "." + ext


# ----------------------------------------------------------------------------------
# image helpers (padding index, normals, deterministic atomic writes)
# ----------------------------------------------------------------------------------


def _padding_source(mask: np.ndarray) -> np.ndarray:
    """Flat index of the nearest covered texel for every texel (dilation padding)."""
    from scipy.ndimage import distance_transform_edt

    if mask.all() or not mask.any():
        return np.arange(mask.size)
    _, (ri, ci) = distance_transform_edt(~mask, return_indices=True)
    return (ri * mask.shape[1] + ci).reshape(-1)


def _height_to_normal(height: np.ndarray, texel_size: np.ndarray) -> np.ndarray:
    """Tangent-space normals ``(H, W, 3)`` float32 (``textures.height_to_normal``):
    ``n = normalize(-∂h/∂s_world, -∂h/∂t_world, 1)`` with the per-texel world size."""
    from .textures import height_to_normal

    return np.asarray(height_to_normal(height, texel_size), dtype=np.float32)


def _write_image(path: Path, img: np.ndarray, kind: str, fmt: str, png_range: float) -> None:
    """Atomic write of a height ``(H, W)`` or normal ``(H, W, 3)`` image (textures.py).

    EXR (zip): height float32, normal half in [-1, 1]. PNG: 16-bit; height stored as
    ``(h + A) / 2A`` (A = ``png_range``), normal as ``n * 0.5 + 0.5``. No timestamp
    is written, so equal pixels give equal bytes (``--jobs`` and farm merges rely
    on it).
    """
    from .textures import write_height, write_normal

    comp = "zip" if fmt == "exr" else None
    if kind == "height":
        write_height(path, img, height_range=png_range, compression=comp, signed=True)
    else:
        write_normal(path, img, bits=16, compression=comp)


# ----------------------------------------------------------------------------------
# the static plan of a mesh (pickled to workers; no USD objects inside)
# ----------------------------------------------------------------------------------


@dataclass
class CurveInfo:
    """One wrinkle curve after fitting (texture space)."""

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


@dataclass
class TilePlan:
    """Everything needed to compose one tile's textures for any frame."""

    tile: int
    res: int
    base: np.ndarray  # (H*W,) float32 static height (micro − furrows), unpadded
    base_normal: np.ndarray  # (H, W, 3) float32 padded
    texel_size: np.ndarray  # (H, W, 2) float32 scene units per texel (padded)
    pad_src: np.ndarray  # (H*W,) nearest covered texel
    bands: list  # per curve: (curve index, macro.BandGeometry)
    window: tuple[int, int, int, int] | None  # y0, y1, x0, x1 of band texels + margin
    win_pad_dst: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    win_pad_src: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    base_padded: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    union: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    band_pos: list = field(default_factory=list)
    upad_dst: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    upad_src: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))


@dataclass
class MeshPlan:
    """Static data of one mesh for pass 2."""

    path: str
    name: str
    tex_dir: str
    fmt: str
    tiles: list[TilePlan]
    curves: list[CurveInfo]
    png_range: float

    @property
    def udim(self) -> bool:
        return len(self.tiles) > 1 or (len(self.tiles) == 1 and self.tiles[0].tile != 1001)


def _finish_plan(tp: TilePlan) -> None:
    """Precompute the per-frame gathers of a tile (union of band texels, padding)."""
    n = tp.res * tp.res
    tp.base_padded = tp.base[tp.pad_src]
    if tp.bands:
        tp.union = np.unique(np.concatenate([g.index for _, g in tp.bands]))
        tp.band_pos = [np.searchsorted(tp.union, g.index) for _, g in tp.bands]
        in_union = np.zeros(n, bool)
        in_union[tp.union] = True
        dst = np.flatnonzero((tp.pad_src != np.arange(n)) & in_union[tp.pad_src])
        tp.upad_dst, tp.upad_src = dst, tp.pad_src[dst]


def _compose_height(tp: TilePlan, heights: list[np.ndarray]) -> tuple[np.ndarray, None]:
    """Padded height ``(H, W)`` of one tile: base + max of the curves' bulges (eq. 4).

    Only the band texels (and the padding texels fed by them) are recomputed.
    """
    res = tp.res
    height = tp.base_padded.copy()
    if tp.bands:
        bulge = np.zeros(len(tp.union), np.float32)
        for (ci, g), pos in zip(tp.bands, tp.band_pos, strict=True):
            bulge[pos] = np.maximum(bulge[pos], g.bulge(heights[ci]))
        height[tp.union] = tp.base[tp.union] + bulge
        if len(tp.upad_dst):
            height[tp.upad_dst] = height[tp.upad_src]
    return height.reshape(res, res), None


def _window_normals(tp: TilePlan, height: np.ndarray) -> np.ndarray | None:
    """Normals ``(y1-y0, x1-x0, 3)`` of the expressive bands' window for ``height``."""
    if tp.window is None:
        return None
    res = tp.res
    y0, y1, x0, x1 = tp.window
    m = 4  # margin so that the stencil at the window border sees real neighbours
    sy0, sy1, sx0, sx1 = max(y0 - m, 0), min(y1 + m, res), max(x0 - m, 0), min(x1 + m, res)
    sub = _height_to_normal(height[sy0:sy1, sx0:sx1], tp.texel_size[sy0:sy1, sx0:sx1])
    return sub[y0 - sy0:y1 - sy0, x0 - sx0:x1 - sx0]


def _compose_tile(tp: TilePlan, heights: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Height ``(H, W)`` and normal ``(H, W, 3)`` of one tile for per-curve heights.

    The normal is the precomputed base normal except inside the window of the
    expressive bands, where it is recomputed from the frame's height. Returns new
    arrays (:func:`bake_frame` uses an in-place variant).
    """
    height, _ = _compose_height(tp, heights)
    normal = tp.base_normal.copy()
    win = _window_normals(tp, height)
    if win is not None:
        y0, y1, x0, x1 = tp.window
        normal[y0:y1, x0:x1] = win
        if len(tp.win_pad_dst):
            nf = normal.reshape(-1, 3)
            nf[tp.win_pad_dst] = nf[tp.win_pad_src]
    return height, normal


def bake_frame(plan: MeshPlan, t: float | None, heights: list[np.ndarray],
               skip_existing: bool = False) -> tuple[str, str]:
    """Compose and write one frame's textures of a mesh; returns the authored names.

    The normal image is patched in place inside the bands' window and restored
    after writing (no full-image copy per frame). Only recomputed values are checked
    for NaN/inf (the static base was checked when the plan was built).
    """
    ext = plan.fmt
    hname = texture_name("height", t, ext, plan.udim)
    nname = texture_name("normal", t, ext, plan.udim)
    frame = t if t is not None else 0.0
    for tp in plan.tiles:
        hp = Path(plan.tex_dir) / hname.replace("<UDIM>", str(tp.tile))
        np_ = Path(plan.tex_dir) / nname.replace("<UDIM>", str(tp.tile))
        if skip_existing and hp.exists() and np_.exists():
            continue
        height, _ = _compose_height(tp, heights)
        win = _window_normals(tp, height)
        if (len(tp.union) and not np.all(np.isfinite(height.reshape(-1)[tp.union]))) or (
                win is not None and not np.all(np.isfinite(win))):
            raise WrinkleError("non-finite texture values (refusing to write NaN)",
                               prim=plan.path, frame=frame)
        _write_image(hp, height, "height", ext, plan.png_range)
        normal = tp.base_normal
        if win is None:
            _write_image(np_, normal, "normal", ext, plan.png_range)
            continue
        y0, y1, x0, x1 = tp.window
        nf = normal.reshape(-1, 3)
        saved_win = normal[y0:y1, x0:x1].copy()
        saved_pad = nf[tp.win_pad_dst].copy()
        try:
            normal[y0:y1, x0:x1] = win
            if len(tp.win_pad_dst):
                nf[tp.win_pad_dst] = nf[tp.win_pad_src]
            _write_image(np_, normal, "normal", ext, plan.png_range)
        finally:
            normal[y0:y1, x0:x1] = saved_win
            nf[tp.win_pad_dst] = saved_pad
    return hname, nname


# -- worker side -----------------------------------------------------------------------

_WORKER_PLANS: list[MeshPlan] | None = None
#: "spawn": every worker starts a fresh interpreter (no inherited pxr state or threads).
_MP_CONTEXT = "spawn"


def _worker_init(plans: list[MeshPlan], threads: int) -> None:
    global _WORKER_PLANS
    _WORKER_PLANS = plans
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import OpenImageIO as oiio

    # N workers share the cores: one OpenImageIO/OpenEXR thread pool each would
    # oversubscribe them (the bytes written do not depend on the thread count)
    oiio.attribute("threads", int(threads))
    oiio.attribute("exr_threads", int(threads))


def _worker_bake(args: tuple) -> int:
    index, t, heights_per_mesh, skip = args
    for plan, heights in zip(_WORKER_PLANS, heights_per_mesh, strict=True):
        bake_frame(plan, t, heights, skip)
    return index


# ----------------------------------------------------------------------------------
# building plans (parent, USD)
# ----------------------------------------------------------------------------------


def _attr(prim, name: str, default=None):
    a = prim.GetAttribute(name)
    if a:
        v = a.Get()
        if v is not None:
            return v
    return default


@dataclass
class _Curve3:
    """A fitted curve before baking: texture-space samples and per-sample faces."""

    info: CurveInfo
    faces: np.ndarray  # (M,) triangle of each sample
    samples3: np.ndarray | None  # (M, 3) rest-space samples for 3D curves


def _deviate3(samples: np.ndarray, normals3: np.ndarray, amplitude: float, seed: int
              ) -> np.ndarray:
    """Smooth seeded deviation of a 3D polyline across itself, within the surface."""
    from . import macro

    seg = np.linalg.norm(np.diff(samples, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    if arc[-1] <= 0 or amplitude <= 0:
        return samples
    flat = np.stack([arc, np.zeros_like(arc)], axis=1)
    offset = macro.add_deviation(flat, amplitude, seed)[:, 1]  # left normal of +x is +y
    tan = np.gradient(samples, axis=0)
    side = np.cross(normals3, tan)
    side /= np.maximum(np.linalg.norm(side, axis=1, keepdims=True), 1e-300)
    return samples + offset[:, None] * side


def _read_curves(prim, md, rest: np.ndarray, rasters: dict, res: int,
                 scene_per_texel: float) -> list[_Curve3]:
    """Fit every SkinWrinkleCurveAPI instance of ``prim`` (paper §3.1.2)."""
    from . import macro, texspace
    from .dynamic import locate_samples
    from .schema import SkinWrinkleCurveAPI

    path = str(prim.GetPath())
    out = []
    for api in SkinWrinkleCurveAPI.GetAll(prim):
        name = api.GetName()
        pre = f"skinWrinkles:curve:{name}:"

        def get(base, default, pre=pre):
            return _attr(prim, pre + base, default)

        band = float(get("bandSize", 0.5))
        if not (band > 0 and math.isfinite(band)):
            raise WrinkleError(f"bandSize must be > 0, got {band:g}", prim=path,
                               attr=pre + "bandSize")
        pts3 = get("points", None)
        uvp = get("uvPoints", None)
        has3 = pts3 is not None and len(pts3) > 0
        hasuv = uvp is not None and len(uvp) > 0
        if has3 and hasuv:
            raise WrinkleError("both points and uvPoints are authored (use one)", prim=path,
                               attr=pre + "points")
        if not has3 and not hasuv:
            raise WrinkleError("a curve needs at least 2 points (neither points nor "
                               "uvPoints is authored)", prim=path, attr=pre + "points")
        attr = pre + ("points" if has3 else "uvPoints")
        control = np.asarray(pts3 if has3 else uvp, np.float64)
        if len(control) < 2:
            raise WrinkleError(f"a curve needs at least 2 points, got {len(control)}",
                               prim=path, attr=attr)
        fit = str(get("fit", "interpolate"))
        degree = int(get("degree", 3))
        dev = float(get("deviation", 0.0))
        seed = int(get("seed", 0))
        samples3 = None
        try:
            if has3:
                macro.project_to_surface(control, rest, md.tris, md.uv)  # tolerance check
                dense = macro.fit_curve(control, fit, degree, spacing=scene_per_texel)
                _, face, bary, _ = macro.closest_point_on_mesh(dense, rest, md.tris)
                if dev > 0:
                    p = rest[md.tris[face]]
                    nrm = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
                    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
                    dense = _deviate3(dense, nrm, dev, seed)
                    _, face, bary, _ = macro.closest_point_on_mesh(dense, rest, md.tris)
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
        kind = str(get("type", "expressive"))
        bh = float(get("bulgeHeight", 0.05))
        info = CurveInfo(
            name=name, kind=kind, uv=uv, band_size=band, depth=float(get("depth", 0.02)),
            bulge_height=bh, gain=float(get("gain", 1.0)),
            threshold=float(get("threshold", 0.0)), shape=str(get("bulgeShape", "cosine")),
            static_heights=np.full(len(uv), bh if kind == "static" else 0.0))
        out.append(_Curve3(info=info, faces=np.asarray(face), samples3=samples3))
    return out


def _micro_params(prim, cell_texels: float, levels: int, seed_offset: int):
    from . import micro

    names = {
        "level_ratio": ("skinWrinkles:micro:levelRatio", 0.5),
        "ridge_height": ("skinWrinkles:micro:ridgeHeight", 0.01),
        "exponent": ("skinWrinkles:micro:exponent", 1.0),
        "alpha": ("skinWrinkles:micro:alpha", 0.5),
        "min_angle": ("skinWrinkles:micro:minAngle", 20.0),
        "anisotropy": ("skinWrinkles:micro:anisotropy", 1.0),
        "orientation": ("skinWrinkles:micro:orientation", 0.0),
        "seed": ("skinWrinkles:micro:seed", 0),
        "shape": ("skinWrinkles:micro:shape", "product"),
    }
    kw = {k: _attr(prim, a, d) for k, (a, d) in names.items()}
    kw["shape"] = str(kw["shape"])
    kw["seed"] = int(kw["seed"]) + int(seed_offset)
    kw["cell_size"] = float(cell_texels)
    kw["levels"] = int(levels)
    return micro.MicroParams(**kw)


def _static_base(prim, md, res: int, tile: int, constraints: list[np.ndarray],
                 scene_per_texel: float, warned: set) -> np.ndarray:
    """Micro height ``(res, res)`` (paper §3.1.1) with macro polylines as constraints.

    ``constraints``: ``(M, 2)`` band polylines in pixels (resampled here with
    ``macro.constraint_polyline``).

    ``micro:cellSize`` (scene units) becomes texels with the local UV scale; levels
    finer than 2 texels are dropped with one warning per mesh (not an error).
    """
    try:
        from . import micro
    except ImportError:  # pragma: no cover - only while micro.py is missing
        if "micro-missing" not in warned:
            log.warning("%s: micro structure module not available; baking macro only",
                        md.path)
            warned.add("micro-missing")
        return np.zeros((res, res), np.float32)
    cell_scene = float(_attr(prim, "skinWrinkles:micro:cellSize", 0.4))
    levels = int(_attr(prim, "skinWrinkles:micro:levels", 2))
    ratio = float(_attr(prim, "skinWrinkles:micro:levelRatio", 0.5))
    if levels <= 0 or float(_attr(prim, "skinWrinkles:micro:ridgeHeight", 0.01)) == 0.0:
        return np.zeros((res, res), np.float32)
    cell_tx = cell_scene / max(scene_per_texel, 1e-30)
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
        from .macro import constraint_polyline

        params = _micro_params(prim, cell_tx, usable, tile - 1001)
        micro.check_micro_params(params, res)
        # the band polylines have one vertex per texel; every constraint vertex is a
        # triangulation vertex, so resample them at half a level-1 cell (vertices stay
        # on the polyline: the macro lines are still micro furrows, Fig. 7)
        coarse = [constraint_polyline(c, cell_tx) for c in constraints]
        h = micro.micro_height(res, params, constraints=coarse or None)
    except ValueError as exc:
        raise WrinkleError(f"micro structure: {exc}", prim=md.path,
                           attr="skinWrinkles:micro") from None
    return np.asarray(h, np.float32).reshape(res, res)


def _scene_per_texel(md, rest: np.ndarray, res: int) -> float:
    """Median scene length per texel (sqrt of the 3D / texel area ratio)."""
    p = rest[md.tris]
    a3 = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    u = md.uv
    a2 = 0.5 * np.abs((u[:, 1, 0] - u[:, 0, 0]) * (u[:, 2, 1] - u[:, 0, 1])
                      - (u[:, 2, 0] - u[:, 0, 0]) * (u[:, 1, 1] - u[:, 0, 1]))
    ok = (a2 > 1e-14) & (a3 > 0)
    if not ok.any():
        return 1.0
    return float(np.sqrt(np.median(a3[ok] / a2[ok]))) / res


def _build_plan(prim, md, rest: np.ndarray, res: int, fmt: str, tex_dir: Path,
                warned: set) -> tuple[MeshPlan, list[_Curve3]]:
    from . import macro, texspace
    from .dynamic import locate_samples

    jac, ok = texspace.uv_jacobians(md.uv, rest[md.tris])
    if not ok.any():
        raise WrinkleError("every UV triangle is degenerate", prim=md.path,
                           attr=f"primvars:{md.uv_primvar}")
    rasters = texspace.rasterize(md.uv, res)
    if not rasters:
        raise WrinkleError("no UV triangle lies in the UDIM range", prim=md.path,
                           attr=f"primvars:{md.uv_primvar}")
    px_jac = texspace.pixel_jacobians(jac, res)
    islands = texspace.uv_islands(md.uv, md.tris)
    spt = _scene_per_texel(md, rest, res)
    curves3 = _read_curves(prim, md, rest, rasters, res, spt)
    curves = [c.info for c in curves3]
    max_half = {c.name: 2.0 for c in curves}
    tile_plans = []
    max_range = 1e-6
    ridge = float(_attr(prim, "skinWrinkles:micro:ridgeHeight", 0.01))
    for tile, raster in rasters.items():
        mask = raster.mask
        ts = texspace.texel_world_size(raster, jac, fill=True)
        ts = np.where(ts > 0, ts, np.float32(spt))
        pad_src = _padding_source(mask)
        isl = texspace.island_image(raster, islands)
        runs = []
        for ci, c3 in enumerate(curves3):
            c = c3.info
            extend = c.band_size / spt + 2.0
            if c3.samples3 is not None:
                rr = texspace.curve_runs(c3.samples3, rest, md.tris, md.uv, islands, res,
                                         extend_px=extend)
            else:
                rr = texspace.uv_curve_runs(c.uv, res, tiles=[tile], extend_px=extend)
            for run in rr:
                if run.tile != tile or len(run.polyline_px) < 2:
                    continue
                runs.append((ci, run))
        constraints = [run.polyline_px for _, run in runs]
        micro_h = _static_base(prim, md, res, tile, constraints,
                               float(np.median(np.sqrt(ts[..., 0] * ts[..., 1])[mask]))
                               if mask.any() else spt, warned)
        bands = []
        for ci, run in runs:
            c = curves[ci]
            try:
                if run.face is None or np.all(run.face < 0):
                    run.face, _ = locate_samples(texspace.px_to_uv(run.polyline_px, tile, res),
                                                 md.uv)
                half = run.half_width_px(c.band_size, px_jac)
                allowed = (isl == run.island) if run.island >= 0 else None
                g = macro.BandGeometry.build(
                    run.to_macro_curve(half, c.depth, c.static_heights, c.shape, allowed),
                    (res, res))
            except ValueError as exc:
                raise WrinkleError(str(exc), prim=md.path,
                                   attr=f"skinWrinkles:curve:{c.name}") from None
            max_half[c.name] = max(max_half[c.name], float(np.max(half)))
            bands.append((ci, g))
        furrow = np.zeros(res * res, np.float32)
        for _, g in bands:
            furrow[g.index] = np.maximum(furrow[g.index], g.furrow)
        base = micro_h.reshape(-1) - furrow
        bulge_max = max([c.bulge_height for c in curves], default=0.0)
        depth_max = max([c.depth for c in curves], default=0.0)
        max_range = max(max_range, ridge + bulge_max + depth_max)
        static_h = [c.static_heights for c in curves]
        tp = TilePlan(tile=tile, res=res, base=base.astype(np.float32),
                      base_normal=np.zeros((res, res, 3), np.float32), texel_size=ts,
                      pad_src=pad_src, bands=bands, window=None)
        dyn = [g for ci, g in bands if curves[ci].kind == "expressive"]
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
        _finish_plan(tp)
        # base normal: static curves at their static height, expressive at 0
        height, _ = _compose_height(tp, static_h)
        nrm_img = _height_to_normal(height, ts)
        tp.base_normal = nrm_img.reshape(-1, 3)[pad_src].reshape(res, res, 3)
        if not (np.all(np.isfinite(height)) and np.all(np.isfinite(tp.base_normal))):
            raise WrinkleError("non-finite static texture values (refusing to write NaN)",
                               prim=md.path)
        tile_plans.append(tp)
    plan = MeshPlan(path=md.path, name=md.name, tex_dir=str(tex_dir), fmt=fmt,
                    tiles=tile_plans, curves=curves, png_range=max_range)
    return plan, curves3


# ----------------------------------------------------------------------------------
# summary
# ----------------------------------------------------------------------------------


@dataclass
class ProcessSummary:
    """What a run wrote.

    Attributes:
        output: the output root layer (None with ``write_layer=False``).
        layers: every layer file written.
        textures: every texture file written or reused.
        frames: the baked time codes (``[None]`` for a static bake).
        max_heights: ``{(mesh path, curve name): largest bulge height over frames}``.
        validation_errors: UsdValidation errors the output adds (empty when clean).
        input_validation_errors: errors the input already had (reported only).
        meshes: processed mesh paths.
        curve_heights: ``{(mesh, curve): (T,) largest height per frame}``.
        timings: seconds spent in "plan" (static, once), "strain" (pass 1),
            "bake" (textures) and "layer" (writing + validation).
    """

    output: Path | None
    layers: list[Path] = field(default_factory=list)
    textures: list[Path] = field(default_factory=list)
    frames: list = field(default_factory=list)
    max_heights: dict = field(default_factory=dict)
    validation_errors: list[str] = field(default_factory=list)
    input_validation_errors: list[str] = field(default_factory=list)
    meshes: list[str] = field(default_factory=list)
    curve_heights: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)


# ----------------------------------------------------------------------------------
# main entry
# ----------------------------------------------------------------------------------


class _Progress:
    def __init__(self, total: int, quiet: bool, label: str) -> None:
        self.total, self.label = total, label
        self.on = (not quiet) and sys.stderr.isatty() and total > 1
        self.n = 0

    def step(self) -> None:
        self.n += 1
        if self.on:
            sys.stderr.write(f"\r{self.label} {self.n}/{self.total}")
            sys.stderr.flush()
            if self.n == self.total:
                sys.stderr.write("\n")


def _select_meshes(stage, prims) -> list:
    from pxr import UsdGeom

    if prims:
        out = []
        for p in prims:
            prim = stage.GetPrimAtPath(str(p))
            if not prim or not prim.IsA(UsdGeom.Mesh):
                raise WrinkleError("--prim does not name a Mesh on the stage", prim=str(p))
            if prim.IsInstanceProxy():
                raise WrinkleError("--prim names a mesh inside an instance (an output layer "
                                   "cannot author opinions there)", prim=str(p))
            out.append(prim)
        return out
    from pxr import Usd

    found = [p for p in stage.Traverse(Usd.TraverseInstanceProxies())
             if p.IsA(UsdGeom.Mesh) and p.HasAPI("SkinWrinklesAPI")]
    proxies = [p for p in found if p.IsInstanceProxy()]
    if proxies:
        log.warning("%d instanced mesh(es) skipped (an output layer cannot author opinions "
                    "inside instances), e.g. %s: make them uninstanceable to bake them",
                    len(proxies), proxies[0].GetPath())
    return [p for p in found if not p.IsInstanceProxy()]


def _texture_folder(md, mesh_prims) -> str:
    """``<mesh name>``, or the prim path joined by ``_`` when two meshes share a name."""
    same = [p for p in mesh_prims if p.GetName() == md.name]
    if len(same) <= 1:
        return md.name
    return str(md.path).strip("/").replace("/", "_")


def _check_texture_dir(tex_root: Path, what: str = "texture directory") -> None:
    try:
        tex_root.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".write-test.", dir=tex_root)
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise WrinkleError(f"{what} is not writable ({exc.strerror})",
                           attr=str(tex_root)) from None


def _frame_times(stage, deformers, frames_spec, prim_for_error: str) -> list:
    """Frames to bake: ``[None]`` for a static stage, else sorted time codes."""
    animated = sorted({t for d in deformers for t in d.animated_times()})
    rng = parse_frames(frames_spec) if isinstance(frames_spec, str | type(None)) \
        else frames_spec
    if rng is None:
        if not animated:
            return [None]
        a = stage.GetStartTimeCode() if stage.HasAuthoredTimeCodeRange() else animated[0]
        b = stage.GetEndTimeCode() if stage.HasAuthoredTimeCodeRange() else animated[-1]
        if b < a:
            a, b = animated[0], animated[-1]
        times = [t for t in animated if a <= t <= b] or animated
        ints = np.arange(math.ceil(times[0]), math.floor(times[-1]) + 1)
        # one frame per integer time code of the animated range (plus exact samples)
        return sorted(set(float(x) for x in ints) | set(times))
    a, b, step = rng
    if not animated or b < animated[0] - 1e-9 or a > animated[-1] + 1e-9:
        raise WrinkleError(f"no time samples in --frames {a:g}:{b:g}", prim=prim_for_error,
                           attr="points", frame=a)
    n = int(math.floor((b - a) / step + 1e-9)) + 1
    return [float(a + i * step) for i in range(n)]


def _pass1_times(times: list, deformers, smooth: int) -> tuple[list, int]:
    """Frames visited by pass 1 and the index of the first requested frame in them."""
    if not smooth or smooth <= 1 or times == [None]:
        return list(times), 0
    animated = sorted({t for d in deformers for t in d.animated_times()})
    lo, hi = animated[0], animated[-1]
    step = (times[1] - times[0]) if len(times) > 1 else 1.0
    half = smooth // 2
    before = [times[0] - k * step for k in range(half, 0, -1) if times[0] - k * step >= lo - 1e-9]
    after = [times[-1] + k * step for k in range(1, half + 1)
             if times[-1] + k * step <= hi + 1e-9]
    return before + list(times) + after, len(before)


def process_stage(input, output=None, textures_dir=None, frames=None,  # noqa: A002
                  resolution: int | None = None, fmt: str = "exr", prims=None,
                  jobs: int = 1, smooth: int = 0, write_layer: bool = True,
                  reuse_textures: bool = False, quiet: bool = True,
                  validate: bool = True) -> ProcessSummary:
    """Bake wrinkles of ``input`` into ``output`` (see the module docstring).

    Args:
        input: the input stage file (never written).
        output: the output layer (``.usda``: small root + ``.data.usdc``); may be None
            only with ``write_layer=False``.
        textures_dir: texture folder (default ``<output stem>_textures`` beside
            OUTPUT); textures go to ``DIR/<mesh name>/``.
        frames: ``"A:B[:STEP]"`` or None for the stage's animated range (a single
            static frame when nothing is animated).
        resolution: texels per tile side (default ``skinWrinkles:resolution``).
        fmt: ``"exr"`` or ``"png"``.
        prims: mesh paths to process (default: every mesh with SkinWrinklesAPI).
        jobs: worker processes for the texture pass.
        smooth: centred moving-average window (frames) on curve heights (0 = off).
        write_layer: False for farm chunks (textures only).
        reuse_textures: skip frames whose texture files already exist.
        quiet: no progress output.
        validate: run UsdValidation on the written output.

    Returns:
        :class:`ProcessSummary`.
    """
    from pxr import Usd  # the package __init__ has registered the schema plugin

    from .dynamic import CurveProbe, bulge_height, smooth_over_frames
    from .stageio.deform import Deformer
    from .stageio.mesh_data import read_mesh
    from .strain import StrainAnalyzer

    in_path = Path(input).resolve()
    if not in_path.is_file():
        raise WrinkleError("input stage does not exist", attr=str(input))
    if fmt not in ("exr", "png"):
        raise WrinkleError(f"--format must be exr or png, got {fmt!r}")
    if output is None and write_layer:
        raise WrinkleError("an OUTPUT layer is required (or use --no-layer)")
    out_path = Path(output).resolve() if output is not None else None
    if out_path is not None and out_path == in_path:
        raise WrinkleError("OUTPUT must differ from INPUT (the input is never written)",
                           attr=str(output))
    if out_path is not None and out_path.suffix not in (".usda", ".usdc", ".usd"):
        raise WrinkleError("OUTPUT must end in .usda, .usdc or .usd", attr=str(output))
    if textures_dir is None:
        if out_path is None:
            raise WrinkleError("--textures is required with --no-layer")
        textures_dir = out_path.with_name(out_path.stem + "_textures")
    tex_root = Path(textures_dir).resolve()
    _check_texture_dir(tex_root)
    if out_path is not None and write_layer:
        _check_texture_dir(out_path.parent, what="output folder")

    stage = Usd.Stage.Open(str(in_path))
    if stage is None:
        raise WrinkleError("cannot open the input stage", attr=str(input))
    mesh_prims = _select_meshes(stage, prims)
    if not mesh_prims:
        raise WrinkleError("no mesh with SkinWrinklesAPI on the stage (or use --prim)",
                           attr=str(input))
    summary = ProcessSummary(output=out_path if write_layer else None)
    warned: set = set()

    # ---- static plans ----------------------------------------------------------
    clock = _time.perf_counter()
    deformers, plans, mds, probes, analyzers, guides = [], [], [], [], [], []
    for prim in mesh_prims:
        d = Deformer(prim)
        rest = d.rest_points()
        md = read_mesh(prim, rest_points=rest)
        if len(rest) != md.n_points:
            raise WrinkleError(f"rest pose has {len(rest)} points, the mesh {md.n_points}",
                               prim=md.path, attr=d.rest_source)
        res = int(resolution or _attr(prim, "skinWrinkles:resolution", 1024))
        if res < 8:
            raise WrinkleError(f"resolution must be >= 8, got {res}", prim=md.path,
                               attr="skinWrinkles:resolution")
        mtex = tex_root / _texture_folder(md, mesh_prims)
        mtex.mkdir(parents=True, exist_ok=True)
        plan, curves3 = _build_plan(prim, md, rest, res, fmt, mtex, warned)
        an = StrainAnalyzer(rest, md.weld[md.tris],
                            youngs_modulus=float(_attr(prim, "skinWrinkles:youngsModulus",
                                                       1e5)),
                            poisson_ratio=float(_attr(prim, "skinWrinkles:poissonRatio", 0.45)))
        if an.n_invalid:
            log.warning("%s: %d zero-area rest faces skipped", md.path, an.n_invalid)
        all_probes = [CurveProbe(c3.info.uv, rest, md.tris, md.uv, faces=c3.faces)
                      for c3 in curves3]
        probes.append([pr if c3.info.kind == "expressive" else None
                       for pr, c3 in zip(all_probes, curves3, strict=True)])
        guides.append(all_probes)
        deformers.append(d)
        plans.append(plan)
        mds.append(md)
        analyzers.append(an)
        summary.meshes.append(md.path)

    times = _frame_times(stage, deformers, frames, mds[0].path)
    summary.timings["plan"] = _time.perf_counter() - clock
    clock = _time.perf_counter()
    static = times == [None]
    summary.frames = list(times)

    # ---- output layer: static opinions ---------------------------------------------
    layer = None
    mouts = []
    if write_layer:
        from .stageio.output import OutputLayer, relpath

        layer = OutputLayer(in_path, out_path, stage)
        taken: set[str] = set()
        for prim, md, plan in zip(mesh_prims, mds, plans, strict=True):
            mo = layer.setup_material(prim, md.uv_primvar, fmt, taken, plan.png_range)
            if md.projected:
                layer.set_projected_uv(md.path, md.uv_primvar, md.face_varying_uv())
            for c in plan.curves:
                layer.set_polyline(md.path, c.name, c.uv)
            mo.curve_names = [c.name for c in plan.curves]
            if plan.curves:
                mo.guides_path = layer.define_guides(prim, mo.curve_names,
                                                     [len(c.uv) for c in plan.curves])
                if static:  # guides on the rest surface
                    mi_ = len(mouts)
                    gp = np.concatenate([g.positions(deformers[mi_].rest_points())
                                         for g in guides[mi_]])
                    layer.set_guide_points(mo, _to_parent_space(deformers[mi_], gp, None))
            if not static:
                layer.prepare_samples(mo, with_primvars=True, with_guides=True)
            mouts.append(mo)

    # ---- pass 1: strains and curve heights over frames (streaming) ------------------
    # With temporal smoothing, pass 1 also visits half a window of frames beyond the
    # requested range (inside the animated range), so that farm chunks smooth exactly
    # like one run over all frames.
    ptimes, first_kept = _pass1_times(times, deformers, smooth)
    n_pass = len(ptimes)
    n_frames = len(times)
    kept = range(first_kept, first_kept + n_frames)
    curve_h = [[np.zeros((n_pass, len(c.uv)), np.float32) for c in p.curves] for p in plans]
    curve_s = [[np.zeros((n_pass, len(c.uv)), np.float32) for c in p.curves] for p in plans]
    prog1 = _Progress(n_pass, quiet, "strain")
    big_tri = [md.largest_triangle(an.area) for md, an in zip(mds, analyzers, strict=True)]
    for mi, (d, plan, md, an) in enumerate(zip(deformers, plans, mds, analyzers, strict=True)):
        for fi, (t, pts) in enumerate(d.frames(ptimes)):
            for ci, c in enumerate(plan.curves):
                probe = probes[mi][ci]
                if probe is None:
                    curve_h[mi][ci][fi] = c.static_heights
                    continue
                lam = probe.stretch(pts)
                curve_s[mi][ci][fi] = lam - 1.0
                curve_h[mi][ci][fi] = bulge_height(lam, c.band_size, c.gain, c.threshold,
                                                   c.bulge_height)
            if layer is not None and not static and fi in kept:
                res_ = an.analyze(pts)
                strain_p = md.tri_to_face(res_.principal, an.area)
                dir_p = res_.direction[big_tri[mi]]
                comp = an.vertex_average(np.clip(-res_.principal[:, 1], 0.0, None))
                comp = np.clip(np.asarray(comp, np.float64)[md.weld], 0.0, None)
                vals = {"strain": strain_p, "strainDirection": dir_p, "compression": comp}
                for ci, c in enumerate(plan.curves):
                    vals[f"s:{c.name}"] = curve_s[mi][ci][fi]
                if mouts[mi].guides_path:
                    guide_pts = np.concatenate([g.positions(pts) for g in guides[mi]])
                    vals["guides"] = _to_parent_space(d, guide_pts, t)
                layer.write_frame(mouts[mi], t, vals)
            if mi == 0:
                prog1.step()
    for mi, plan in enumerate(plans):
        for ci, c in enumerate(plan.curves):
            if smooth and smooth > 1 and c.kind == "expressive" and not static:
                curve_h[mi][ci] = smooth_over_frames(curve_h[mi][ci], smooth).astype(np.float32)
            curve_h[mi][ci] = curve_h[mi][ci][first_kept:first_kept + n_frames]
            curve_s[mi][ci] = curve_s[mi][ci][first_kept:first_kept + n_frames]
            key = (plan.path, c.name)
            summary.max_heights[key] = float(curve_h[mi][ci].max()) if n_frames else 0.0
            summary.curve_heights[key] = curve_h[mi][ci].max(axis=1).copy()

    summary.timings["strain"] = _time.perf_counter() - clock
    # ---- pass 2: textures ---------------------------------------------------------
    names: list[list[tuple[str, str]]] = [[("", "")] * n_frames for _ in plans]
    work = [(fi, t, [[curve_h[mi][ci][fi] for ci in range(len(p.curves))]
                     for mi, p in enumerate(plans)], reuse_textures)
            for fi, t in enumerate(times)]
    for mi, plan in enumerate(plans):
        for fi, t in enumerate(times):
            names[mi][fi] = (texture_name("height", t, fmt, plan.udim),
                             texture_name("normal", t, fmt, plan.udim))
    prog2 = _Progress(n_frames, quiet, "bake")
    old_term = signal.getsignal(signal.SIGTERM)

    def _term(signum, frame):  # noqa: ARG001
        raise KeyboardInterrupt

    in_main = _is_main_thread()
    if in_main:
        signal.signal(signal.SIGTERM, _term)
    t0 = _time.perf_counter()
    try:
        if jobs <= 1 or n_frames <= 1:
            for item in work:
                for plan, heights in zip(plans, item[2], strict=True):
                    bake_frame(plan, item[1], heights, reuse_textures)
                prog2.step()
        else:
            import multiprocessing as mp

            ctx = mp.get_context(_MP_CONTEXT)
            n_workers = min(jobs, n_frames)
            per_worker = max(1, (os.cpu_count() or 1) // n_workers)
            pool = ctx.Pool(n_workers, initializer=_worker_init, initargs=(plans, per_worker))
            try:
                for _ in pool.imap_unordered(_worker_bake, work, chunksize=1):
                    prog2.step()
                pool.close()
            except BaseException:
                pool.terminate()
                raise
            finally:
                pool.join()
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, old_term)
    log.debug("texture pass: %.2f s for %d frames", _time.perf_counter() - t0, n_frames)

    for mi, plan in enumerate(plans):
        for fi, t in enumerate(times):
            for nm in names[mi][fi]:
                for tp in plan.tiles:
                    p = Path(plan.tex_dir) / nm.replace("<UDIM>", str(tp.tile))
                    if not p.exists():
                        raise WrinkleError("texture missing after bake", prim=plan.path,
                                           attr=str(p), frame=t if t is not None else 0.0)
                    summary.textures.append(p)

    summary.timings["bake"] = _time.perf_counter() - t0
    clock = _time.perf_counter()
    # ---- layer: asset paths, heights, save ------------------------------------------
    if layer is not None:
        out_dir = out_path.parent
        for mi, (plan, mo) in enumerate(zip(plans, mouts, strict=True)):
            for fi, t in enumerate(times):
                hrel = relpath(Path(plan.tex_dir) / names[mi][fi][0], out_dir)
                nrel = relpath(Path(plan.tex_dir) / names[mi][fi][1], out_dir)
                if static:
                    layer.set_static_assets(mo, hrel, nrel)
                    continue
                vals = {"height_file": hrel, "normal_file": nrel, "heightMap": hrel,
                        "normalMap": nrel}
                for ci, c in enumerate(plan.curves):
                    vals[f"h:{c.name}"] = curve_h[mi][ci][fi]
                layer.write_frame(mo, t, vals)
        summary.layers = layer.save()
        log.info("wrote %s (%d frames, %d textures)", out_path, n_frames,
                 len(summary.textures))
        if validate:
            summary.validation_errors, summary.input_validation_errors = _validate(
                out_path, in_path)
            for line in summary.input_validation_errors:
                log.warning("validation (already in the input): %s", line)
            for line in summary.validation_errors:
                log.error("validation: %s", line)
    summary.timings["layer"] = _time.perf_counter() - clock
    return summary


def _to_parent_space(d, local_pts: np.ndarray, t) -> np.ndarray:
    """Mesh-local points → the guide curve's parent space (the guide has no xform)."""
    from pxr import Usd, UsdGeom

    tc = Usd.TimeCode.Default() if t is None else Usd.TimeCode(t)
    m = d.to_world(t)
    world = local_pts @ m[:3, :3] + m[3, :3]
    parent = d.prim.GetParent()
    if parent and not parent.IsPseudoRoot():
        pm = np.array(UsdGeom.Xformable(parent).ComputeLocalToWorldTransform(tc), np.float64)
        inv = np.linalg.inv(pm)
        world = world @ inv[:3, :3] + inv[3, :3]
    return world


def _is_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _udim_false_positive(line: str) -> bool:
    """usd-core's NormalMapTextureValidator cannot resolve ``<UDIM>`` asset paths.

    The processor checks every tile file itself before writing the layer, so an
    'unresolvable inputs:file' error on a ``<UDIM>`` path of ours is dropped.
    """
    return "<UDIM>" in line and "unresolvable" in line and "skinWrinkles_" in line


def _validation_errors(stage) -> list[str]:
    """Error lines of UsdValidation (our validators and USD's standard ones)."""
    try:
        from .validation import validate_stage

        issues = validate_stage(stage)
        lines = [str(i) for i in issues if getattr(i, "is_error", False)]
    except ImportError:  # pragma: no cover - validation.py is part of the package
        from pxr import UsdValidation

        ctx = UsdValidation.ValidationContext(
            UsdValidation.ValidationRegistry().GetOrLoadAllValidators())
        lines = [e.GetErrorAsString() for e in ctx.Validate(stage)
                 if e.GetType() == UsdValidation.ValidationErrorType.Error]
    return [ln for ln in lines if not _udim_false_positive(ln)]


def _normalise(line: str) -> str:
    import re

    return re.sub(r"root layer <[^>]*>", "root layer <>", line)


def _validate(out_path: Path, in_path: Path) -> tuple[list[str], list[str]]:
    """``(new, inherited)``: errors the output adds, and errors already in the input.

    The processor must add no error; problems of the input itself (for example a
    token-typed ``inputs:varname`` in a third-party asset) are reported, not blamed
    on the bake.
    """
    from pxr import Usd

    out_lines = _validation_errors(Usd.Stage.Open(str(out_path)))
    if not out_lines:
        return [], []
    in_keys = {_normalise(ln) for ln in _validation_errors(Usd.Stage.Open(str(in_path)))}
    new = [ln for ln in out_lines if _normalise(ln) not in in_keys]
    old = [ln for ln in out_lines if _normalise(ln) in in_keys]
    return new, old

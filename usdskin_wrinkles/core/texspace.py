"""Texture space of a mesh: UDIM tiles, rasterised UV charts, UV scale, islands, padding.

Pure numpy/scipy. Inputs are the triangulated mesh of ``core.mesh.MeshData``:
``tri_uv (F, 3, 2)`` face-varying ``(s, t)`` and rest positions (``points[tris]``,
``(F, 3, 3)``). Conventions of ``docs/architecture.md``: UDIM tile
``1001 + floor(s) + 10 floor(t)``; inside a tile of ``(H, W)`` texels the pixel
coordinates are ``x = (s - floor(s)) W``, ``y = (1 - (t - floor(t))) H``, texel
``[i, j]`` has its centre at ``(j + 0.5, i + 0.5)``.

What it gives:

- :func:`udim_tiles`, :func:`face_tiles`: the tiles that hold faces (a face belongs to
  the tile of its UV centroid);
- :func:`rasterize`: per tile a coverage mask, face id and barycentrics per texel
  (:class:`TileRaster`); degenerate UV triangles are skipped with one warning;
- :func:`pixel_jacobians` (of :func:`usdskin_wrinkles.core.geometry.uv_jacobians`),
  :func:`texel_world_size`, :func:`scene_length_to_px`: the local UV scale, to turn
  scene-unit lengths (``bandSize``, ``cellSize``) into texels and to give the normal map its slopes;
- :func:`uv_islands`, :func:`island_image`: charts (faces connected by shared UV edges);
- :func:`curve_runs`, :func:`uv_curve_runs`: a curve split into per-island, per-tile
  runs in pixel coordinates, so a curve that crosses a UV seam is baked in each island
  (paper 3.1.2: "each point on the wrinkle polyline ... has the corresponding triangle
  reference of the 3D skin surface").

Triangle geometry (barycentrics, Jacobians, closest points, the degenerate-triangle
convention) comes from :mod:`usdskin_wrinkles.core.geometry`, texel padding and the
hull scan from :mod:`usdskin_wrinkles.core.raster`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from usdskin_wrinkles.core.geometry import (
    TriangleFrames,
    barycentric,
    closest_point_on_mesh,
    degenerate_triangles,
)
from usdskin_wrinkles.core.macro.bands import MacroCurve
from usdskin_wrinkles.core.macro.curves import polyline_normals
from usdskin_wrinkles.core.raster import dilate, hull_texels

__all__ = [
    "TileRaster",
    "CurveRun",
    "tile_of",
    "tile_origin",
    "uv_to_px",
    "px_to_uv",
    "face_tiles",
    "udim_tiles",
    "rasterize",
    "pixel_jacobians",
    "texel_world_size",
    "scene_length_to_px",
    "uv_islands",
    "island_image",
    "curve_runs",
    "uv_curve_runs",
    "check_uv_points",
]

log = logging.getLogger("usdskin_wrinkles.core.texspace")


def _shape(resolution: int | tuple[int, int]) -> tuple[int, int]:
    if np.ndim(resolution) == 0:
        n = int(resolution)
        shape = (n, n)
    else:
        shape = (int(resolution[0]), int(resolution[1]))
    if shape[0] < 1 or shape[1] < 1:
        raise ValueError(f"resolution must be >= 1 texel, got {resolution}")
    return shape


# ----------------------------------------------------------------------------------
# tiles
# ----------------------------------------------------------------------------------

def tile_of(uv: np.ndarray) -> np.ndarray:
    """UDIM tile number ``1001 + floor(s) + 10 floor(t)`` of ``(..., 2)`` UVs (int64).

    A UV with a non-finite coordinate (NaN, ±inf) has no tile: ``-1`` (no numpy
    cast warning, never a wrapped-around integer).
    """
    uv = np.asarray(uv, dtype=np.float64)
    finite = np.isfinite(uv[..., 0]) & np.isfinite(uv[..., 1])
    safe = np.where(finite[..., None], uv, 0.0)
    fs = np.floor(safe[..., 0]).astype(np.int64)
    ft = np.floor(safe[..., 1]).astype(np.int64)
    return np.where(finite, 1001 + fs + 10 * ft, -1)


def _check_finite_uv_points(p: np.ndarray) -> None:
    """Raise ``ValueError`` naming the first non-finite control point of ``(N, 2)`` UVs."""
    bad = ~np.isfinite(p).all(axis=-1)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"uvPoints must be finite: uvPoints[{i}] = "
                         f"({p[i, 0]:g}, {p[i, 1]:g})")


def tile_origin(tile: int) -> tuple[int, int]:
    """``(floor s, floor t)`` of a UDIM tile number."""
    k = int(tile) - 1001
    if k < 0 or k % 10 > 9:
        raise ValueError(f"{tile} is not a UDIM tile number (1001 and up)")
    return k % 10, k // 10


def uv_to_px(uv: np.ndarray, tile: int, resolution: int | tuple[int, int]) -> np.ndarray:
    """UVs ``(..., 2)`` to pixel coordinates of ``tile`` (``x = s W``, ``y = (1 - t) H``)."""
    h, w = _shape(resolution)
    s0, t0 = tile_origin(tile)
    uv = np.asarray(uv, dtype=np.float64)
    return np.stack([(uv[..., 0] - s0) * w, (1.0 - (uv[..., 1] - t0)) * h], axis=-1)


def px_to_uv(px: np.ndarray, tile: int, resolution: int | tuple[int, int]) -> np.ndarray:
    """Inverse of :func:`uv_to_px`."""
    h, w = _shape(resolution)
    s0, t0 = tile_origin(tile)
    px = np.asarray(px, dtype=np.float64)
    return np.stack([px[..., 0] / w + s0, 1.0 - px[..., 1] / h + t0], axis=-1)


def face_tiles(tri_uv: np.ndarray) -> np.ndarray:
    """Tile of each face ``(F,)``: the tile of its UV centroid."""
    tri_uv = np.asarray(tri_uv, dtype=np.float64)
    tiles = tile_of(tri_uv.mean(axis=1))
    # s in [0, 10) only: floor(s) >= 10 would alias the next row of tiles
    s = tri_uv.mean(axis=1)[:, 0]
    tiles = np.where((s >= 0) & (s < 10) & (tri_uv.mean(axis=1)[:, 1] >= 0), tiles, -1)
    return tiles


def udim_tiles(tri_uv: np.ndarray) -> list[int]:
    """Sorted UDIM tiles that hold faces (non-degenerate faces, by UV centroid).

    Faces whose centroid lies outside the UDIM range (``s < 0``, ``s >= 10`` or
    ``t < 0``) are not counted (:func:`rasterize` warns about them).
    """
    ft = face_tiles(tri_uv)
    ok = (ft > 0) & ~degenerate_triangles(tri_uv)
    return sorted(int(t) for t in np.unique(ft[ok]))


# ----------------------------------------------------------------------------------
# rasterisation
# ----------------------------------------------------------------------------------

@dataclass
class TileRaster:
    """Rasterised UV triangles of one UDIM tile.

    Attributes:
        tile: UDIM tile number.
        mask: ``(H, W)`` bool, texel centre covered by a face.
        face: ``(H, W)`` int32 face id (index into the triangles), -1 outside.
        bary: ``(H, W, 3)`` float32 barycentrics of the texel centre in that face
            (0 outside).
    """

    tile: int
    mask: np.ndarray
    face: np.ndarray
    bary: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.mask.shape  # type: ignore[return-value]


def _raster_tile(px: np.ndarray, fid: np.ndarray, shape: tuple[int, int],
                 max_pairs: int = 4_000_000) -> tuple[np.ndarray, np.ndarray]:
    """Rasterise triangles ``px (K, 3, 2)`` (pixels) with ids ``fid (K,)``.

    Returns ``face (H*W,)`` int32 and ``bary (H*W, 3)`` float32. A texel centre on a
    shared edge goes to the face in which it is most inside (largest min barycentric).
    """
    h, w = shape
    face = np.full(h * w, -1, np.int32)
    bary = np.zeros((h * w, 3), np.float32)
    best = np.full(h * w, -np.inf)
    pick = np.zeros(h * w, np.int64)
    frames = TriangleFrames(px[:, 0], px[:, 1], px[:, 2])
    # only the texels in each triangle's row spans (not its bounding box)
    corners = np.concatenate([px, px[:, 2:3]], axis=1)  # (K,4,2), hull = the triangle
    for qi, ys, xs in hull_texels(corners, (h, w), max_pairs):
        l0, l1, l2 = frames.coordinates(xs + 0.5, ys + 0.5, qi)
        mn = np.minimum(l0, np.minimum(l1, l2))
        ok = mn >= -1e-9
        flat = ys[ok] * w + xs[ok]
        mn = mn[ok]
        pair = np.nonzero(ok)[0]
        # per texel keep the face it is most inside (largest min barycentric), also
        # against earlier chunks; one pair index per texel keeps face and bary consistent
        np.maximum.at(best, flat, mn)
        win = mn >= best[flat]
        upd = flat[win]
        pick[upd] = pair[win]
        sel_idx = pick[upd]  # duplicates of a texel all read the same surviving pair
        face[upd] = fid[qi[sel_idx]]
        bary[upd] = np.stack([l0[sel_idx], l1[sel_idx], l2[sel_idx]], axis=1)
    return face, bary


def rasterize(tri_uv: np.ndarray, resolution: int | tuple[int, int],
              tiles: list[int] | None = None) -> dict[int, TileRaster]:
    """Rasterise the UV triangles into every UDIM tile that holds faces.

    A face is rasterised into every tile its UV bounding box overlaps (clipped), so a
    face that straddles a tile border covers texels on both sides. Degenerate UV
    triangles (:func:`usdskin_wrinkles.core.geometry.degenerate_triangles`) are skipped
    with one warning; faces outside the UDIM range are skipped with one warning. No NaN is produced.

    Args:
        tri_uv: ``(F, 3, 2)`` face-varying UVs.
        resolution: ``N`` (``N x N`` texels per tile) or ``(H, W)``.
        tiles: tiles to produce; default :func:`udim_tiles`.

    Returns:
        ``{tile: TileRaster}`` in tile order.
    """
    uv = np.asarray(tri_uv, dtype=np.float64)
    if uv.ndim != 3 or uv.shape[1:] != (3, 2):
        raise ValueError(f"tri_uv must have shape (F, 3, 2), got {uv.shape}")
    shape = _shape(resolution)
    bad = degenerate_triangles(uv)
    if np.any(bad):
        log.warning("skipping %d degenerate UV triangle(s) (zero UV area) of %d, e.g. face %d",
                    int(bad.sum()), len(uv), int(np.nonzero(bad)[0][0]))
    ft = face_tiles(uv)
    outside = (ft < 0) & ~bad
    if np.any(outside):
        log.warning("skipping %d face(s) whose UVs lie outside the UDIM range "
                    "(s in [0, 10), t >= 0), e.g. face %d", int(outside.sum()),
                    int(np.nonzero(outside)[0][0]))
    good = np.nonzero(~bad & (ft > 0))[0]
    wanted = udim_tiles(uv) if tiles is None else sorted(int(t) for t in tiles)
    if len(good):
        lo = np.floor(uv[good].min(axis=1)).astype(np.int64)
        hi = np.ceil(uv[good].max(axis=1)).astype(np.int64) - 1
        hi = np.maximum(hi, lo)
    out: dict[int, TileRaster] = {}
    for tile in wanted:
        s0, t0 = tile_origin(tile)
        if len(good):
            hit = (lo[:, 0] <= s0) & (hi[:, 0] >= s0) & (lo[:, 1] <= t0) & (hi[:, 1] >= t0)
            sel = good[hit]
        else:
            sel = good
        face, bary = _raster_tile(uv_to_px(uv[sel], tile, shape), sel.astype(np.int32), shape)
        out[tile] = TileRaster(tile=tile, mask=(face >= 0).reshape(shape),
                               face=face.reshape(shape), bary=bary.reshape(shape + (3,)))
    return out


# ----------------------------------------------------------------------------------
# UV scale
# ----------------------------------------------------------------------------------

def pixel_jacobians(jac: np.ndarray, resolution: int | tuple[int, int]) -> np.ndarray:
    """Scene units per pixel step: ``(F, 3, 2)`` columns ``dX/dx``, ``dX/dy``.

    ``x = s W`` and ``y = (1 - t) H`` give ``dX/dx = (dX/ds) / W``, ``dX/dy = -(dX/dt) / H``.
    """
    h, w = _shape(resolution)
    out = np.array(jac, dtype=np.float64, copy=True)
    out[..., 0] /= w
    out[..., 1] /= -h
    return out


def texel_world_size(raster: TileRaster, jac: np.ndarray, fill: bool = True) -> np.ndarray:
    """Per-texel world size ``(H, W, 2)`` float32: scene units per texel along s and t.

    ``|dX/ds| / W`` and ``|dX/dt| / H`` of the texel's face (the normal map's slope
    scale, architecture "Normal maps"). Texels outside every face get the value of the
    nearest covered texel when ``fill`` (so padding has sane slopes), else 0.
    """
    h, w = raster.shape
    lens = np.linalg.norm(np.asarray(jac, dtype=np.float64), axis=1)  # (F,2)
    lens = lens / np.array([w, h], dtype=np.float64)
    out = np.zeros((h, w, 2), np.float32)
    m = raster.mask
    out[m] = lens[raster.face[m]]
    if fill and m.any() and not m.all():
        out = dilate(out, m)
    return out


def scene_length_to_px(length: float | np.ndarray, px_jac: np.ndarray,
                       direction_px: np.ndarray) -> np.ndarray:
    """Convert scene-unit lengths to pixels along pixel-space directions.

    ``n_px = length / |J_px d|`` with ``J_px`` the face's :func:`pixel_jacobians` and
    ``d`` a unit direction in pixel space (e.g. a polyline's normal, to turn
    ``bandSize`` into a half-width in texels).

    Args:
        length: scalar or ``(N,)`` scene units.
        px_jac: ``(N, 3, 2)`` pixel Jacobians at the points.
        direction_px: ``(N, 2)`` directions (normalised here).

    Returns:
        ``(N,)`` lengths in pixels (``inf`` where the Jacobian is zero).
    """
    d = np.asarray(direction_px, dtype=np.float64)
    d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-300)
    world = np.linalg.norm(np.einsum("nij,nj->ni", np.asarray(px_jac, np.float64), d), axis=1)
    with np.errstate(divide="ignore"):
        return np.asarray(length, dtype=np.float64) / world


# ----------------------------------------------------------------------------------
# islands and padding
# ----------------------------------------------------------------------------------

def uv_islands(tri_uv: np.ndarray, tri_faces: np.ndarray | None = None,
               decimals: int = 7) -> np.ndarray:
    """UV islands: connected components of faces that share a UV edge.

    Two faces share a UV edge when an edge of each has the same two UV end points
    (rounded to ``decimals``) and, when ``tri_faces`` is given, the same two vertices.
    Degenerate UV faces get their own label like any face.

    Args:
        tri_uv: ``(F, 3, 2)`` UVs.
        tri_faces: optional ``(F, 3)`` vertex indices.

    Returns:
        ``(F,)`` int64 island label in ``0 .. n_islands-1``.
    """
    uv = np.asarray(tri_uv, dtype=np.float64)
    n = len(uv)
    if n == 0:
        return np.zeros(0, np.int64)
    q = np.round(np.nan_to_num(uv) * 10**decimals).astype(np.int64)  # (F,3,2)
    a = np.array([0, 1, 2])
    b = np.array([1, 2, 0])
    ea = q[:, a].reshape(-1, 2)
    eb = q[:, b].reshape(-1, 2)
    cols = [ea, eb]
    if tri_faces is not None:
        f = np.asarray(tri_faces, dtype=np.int64)
        cols = [np.concatenate([ea, f[:, a].reshape(-1, 1)], 1),
                np.concatenate([eb, f[:, b].reshape(-1, 1)], 1)]
    p0, p1 = cols
    # order the two end points of each edge canonically (lexicographic)
    less = np.zeros(len(p0), bool)
    decided = np.zeros(len(p0), bool)
    for k in range(p0.shape[1]):
        lt = (p0[:, k] < p1[:, k]) & ~decided
        gt = (p0[:, k] > p1[:, k]) & ~decided
        less |= lt
        decided |= lt | gt
    lo = np.where(less[:, None], p0, p1)
    hi = np.where(less[:, None], p1, p0)
    key = np.concatenate([lo, hi], axis=1)  # (3F, K) int64
    order = np.lexsort(key.T[::-1])
    ks = key[order]
    same = np.all(ks[1:] == ks[:-1], axis=1)  # consecutive equal keys: a shared edge
    face_of_edge = np.repeat(np.arange(n), 3)[order]
    r = face_of_edge[:-1][same]
    c = face_of_edge[1:][same]
    g = coo_matrix((np.ones(len(r)), (r, c)), shape=(n, n))
    _, labels = connected_components(g, directed=False)
    return labels.astype(np.int64)


def island_image(raster: TileRaster, islands: np.ndarray) -> np.ndarray:
    """``(H, W)`` int32 island label per texel, -1 outside every face."""
    out = np.full(raster.shape, -1, np.int32)
    m = raster.mask
    out[m] = np.asarray(islands)[raster.face[m]]
    return out


# ----------------------------------------------------------------------------------
# curves in texture space
# ----------------------------------------------------------------------------------

@dataclass
class CurveRun:
    """A piece of a curve inside one UV island of one tile, in that tile's pixels.

    Attributes:
        tile: UDIM tile.
        island: island label (-1 for :func:`uv_curve_runs`, which ignores islands).
        polyline_px: ``(R, 2)`` pixel coordinates in ``tile``.
        sample_index: ``(R,)`` index of each point in the curve's samples.
        face: ``(R,)`` face whose UV mapping placed the point (for extended points the
            boundary face of the run), -1 when unknown.
        taper_start, taper_end: True where the run begins/ends at a real curve end
            (False where it was cut at a seam or a tile border).
    """

    tile: int
    island: int
    polyline_px: np.ndarray
    sample_index: np.ndarray
    face: np.ndarray
    taper_start: bool
    taper_end: bool

    def half_width_px(self, band_size: float, px_jac: np.ndarray) -> np.ndarray:
        """``bandSize`` (scene units) as a per-sample half-width in pixels ``(R,)``.

        Measured along the run's normal with the sample's face pixel Jacobian
        (:func:`pixel_jacobians`), so a non-uniform UV scale gives a varying width.
        """
        if not band_size > 0:
            raise ValueError(f"bandSize must be > 0, got {band_size}")
        n = polyline_normals(self.polyline_px)
        f = np.where(self.face >= 0, self.face, 0)
        w = scene_length_to_px(band_size, np.asarray(px_jac)[f], n)
        if np.any(self.face < 0) or not np.all(np.isfinite(w)):
            good = np.isfinite(w) & (self.face >= 0)
            fill = float(np.median(w[good])) if good.any() else np.nan
            w = np.where(good, w, fill)
        if not np.all(np.isfinite(w)):
            raise ValueError("cannot convert bandSize to texels: the curve lies on faces "
                             "with degenerate UVs")
        return w

    def to_macro_curve(self, half_width_px: float | np.ndarray, depth: float,
                       heights: float | np.ndarray, profile: str,
                       allowed: np.ndarray | None = None, **kw: object) -> MacroCurve:
        """A :class:`MacroCurve` for this run (heights indexed by sample_index)."""
        return MacroCurve(polyline_px=self.polyline_px, half_width_px=half_width_px,
                                depth=depth, heights=heights, profile=profile,
                                sample_index=self.sample_index, taper_start=self.taper_start,
                                taper_end=self.taper_end, allowed=allowed, **kw)


def curve_runs(samples: np.ndarray, rest_points: np.ndarray, tri_faces: np.ndarray,
               tri_uv: np.ndarray, islands: np.ndarray, resolution: int | tuple[int, int],
               extend_px: float = 0.0, projection: tuple[np.ndarray, np.ndarray] | None = None
               ) -> list[CurveRun]:
    """Split a densely sampled 3D curve into per-island, per-tile pixel polylines.

    Each sample is projected to its closest point on the rest mesh (no distance check
    here: check the control points with
    :func:`usdskin_wrinkles.core.macro.projection.project_to_surface`); the
    sample's face gives its island, tile and UV. Consecutive samples with the same
    (island, tile) and a continuous UV mapping form a run (a jump of the mapping
    inside one island, such as a cylinder's wrap-around seam, also cuts: sample
    ``i+1`` mapped through sample ``i``'s face must land within ``2 + step/2`` pixels
    of its own UV). Where a run is cut (a UV seam or tile border), it is
    extended by up to ``extend_px`` pixels of arc length over the neighbouring samples,
    whose positions are mapped through the *boundary face's* UV mapping (affine
    extrapolation in the face plane), so the band continues across the seam inside
    this island (bake with ``allowed = island_image == run.island``).

    Args:
        samples: ``(M, 3)`` curve samples (scene units), about one per texel.
        rest_points, tri_faces, tri_uv: the rest mesh.
        islands: ``(F,)`` island labels (:func:`uv_islands`).
        resolution: texels per tile.
        extend_px: extension across cuts, pixels (use the band half-width + 2).
        projection: optional precomputed ``(face (M,), bary (M,3))``.

    Returns:
        Runs in curve order (runs of fewer than 2 points are dropped).
    """
    shape = _shape(resolution)
    x = np.asarray(samples, dtype=np.float64)
    v = np.asarray(rest_points, dtype=np.float64)
    f = np.asarray(tri_faces, dtype=np.int64)
    uv = np.asarray(tri_uv, dtype=np.float64)
    if projection is None:
        _, face, bary, _ = closest_point_on_mesh(x, v, f)
    else:
        face, bary = projection
    st = np.einsum("nk,nkd->nd", bary, uv[face])
    ftile = face_tiles(uv)[face]
    isl = np.asarray(islands)[face]
    bad = degenerate_triangles(uv)[face] | (ftile < 0)
    key = np.where(bad, -1, isl * 100000 + ftile)
    m = len(x)
    # a cut where the (island, tile) changes, or where the UV mapping jumps between
    # consecutive samples although the island is the same (a seam inside one chart,
    # e.g. the wrap-around seam of a cylinder): sample i+1 mapped through face i's
    # chart must land near its own UV
    jump = np.zeros(max(m - 1, 0), bool)
    if m > 1:
        tri = v[f[face[:-1]]]
        ext = barycentric(x[1:], tri[:, 0], tri[:, 1], tri[:, 2])
        st_ext = np.einsum("nk,nkd->nd", ext, uv[face[:-1]])
        h, w = shape
        dpx = np.abs(st_ext - st[1:]) * np.array([w, h])
        step = np.abs(st[1:] - st[:-1]) * np.array([w, h])
        jump = np.linalg.norm(dpx, axis=1) > 2.0 + 0.5 * np.linalg.norm(step, axis=1)
    cut = np.nonzero((key[1:] != key[:-1]) | jump)[0] + 1
    bounds = np.concatenate([[0], cut, [m]])
    runs: list[CurveRun] = []
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        if key[a] < 0:
            continue
        tile = int(ftile[a])
        px = uv_to_px(st[a:b], tile, shape)
        idx = np.arange(a, b)
        faces = face[a:b].copy()
        pre = post = np.zeros((0, 2))
        pre_i = post_i = np.zeros(0, np.int64)
        if extend_px > 0 and a > 0:
            pre, pre_i = _extend(x, a, -1, face[a], uv, v, f, tile, shape, extend_px, px[0])
        if extend_px > 0 and b < m:
            post, post_i = _extend(x, b - 1, +1, face[b - 1], uv, v, f, tile, shape,
                                   extend_px, px[-1])
        poly = np.concatenate([pre[::-1], px, post])
        sidx = np.concatenate([pre_i[::-1], idx, post_i])
        fc = np.concatenate([np.full(len(pre), face[a]), faces, np.full(len(post), face[b - 1])])
        if len(poly) < 2:
            continue
        runs.append(CurveRun(tile=tile, island=int(isl[a]), polyline_px=poly,
                             sample_index=sidx.astype(np.int64), face=fc.astype(np.int64),
                             taper_start=bool(a == 0), taper_end=bool(b == m)))
    return runs


def _extend(x: np.ndarray, at: int, step: int, face: int, uv: np.ndarray, v: np.ndarray,
            f: np.ndarray, tile: int, shape: tuple[int, int], extend_px: float,
            anchor_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Samples beyond ``at`` (direction ``step``) mapped through ``face``'s UV chart,
    up to ``extend_px`` of pixel arc length."""
    m = len(x)
    # a generous window: arc length in px grows at least ~1 px per sample
    span = int(np.ceil(extend_px)) * 4 + 4
    idx = np.arange(at + step, at + step * (span + 1), step)
    idx = idx[(idx >= 0) & (idx < m)]
    if len(idx) == 0:
        return np.zeros((0, 2)), np.zeros(0, np.int64)
    tri = v[f[face]]
    bary = barycentric(x[idx], tri[0], tri[1], tri[2])
    px = uv_to_px(bary @ uv[face], tile, shape)
    arc = np.cumsum(np.linalg.norm(np.diff(np.vstack([anchor_px, px]), axis=0), axis=1))
    keep = np.searchsorted(arc, extend_px, side="right") + 1
    keep = min(keep, len(idx))
    return px[:keep], idx[:keep]


def uv_curve_runs(polyline_uv: np.ndarray, resolution: int | tuple[int, int],
                  tiles: list[int] | None = None, extend_px: float = 0.0) -> list[CurveRun]:
    """Runs of a curve given in UV (``uvPoints``): one run per tile the curve touches.

    The curve is in texture space already, so there are no seams to follow: in each
    tile that holds one of its samples (or, with ``extend_px``, comes within that
    many pixels of the tile) the whole polyline is expressed in that tile's pixels
    (band coordinates clip to the grid). Tapers at the real ends only.

    Args:
        polyline_uv: ``(M, 2)`` samples in (s, t).
        resolution: texels per tile.
        tiles: restrict to these tiles (e.g. :func:`udim_tiles`).
        extend_px: margin in pixels for tiles the curve passes near.

    Raises:
        ValueError: a non-finite sample ("uvPoints must be finite").
    """
    shape = _shape(resolution)
    p = np.asarray(polyline_uv, dtype=np.float64).reshape(-1, 2)
    _check_finite_uv_points(p)
    offsets = [np.zeros(2)]
    if extend_px > 0:
        du, dv = extend_px / shape[1], extend_px / shape[0]
        offsets += [np.array([a, b]) for a in (-du, 0, du) for b in (-dv, 0, dv)]
    touched: set[int] = set()
    for off in offsets:
        q = p + off
        fs, ft = np.floor(q[:, 0]), np.floor(q[:, 1])
        ok = (fs >= 0) & (fs <= 9) & (ft >= 0)
        touched |= set(int(t) for t in np.unique(tile_of(q[ok])))
    if tiles is not None:
        touched &= set(int(t) for t in tiles)
    m = len(p)
    return [CurveRun(tile=t, island=-1, polyline_px=uv_to_px(p, t, shape),
                     sample_index=np.arange(m), face=np.full(m, -1, np.int64),
                     taper_start=True, taper_end=True) for t in sorted(touched)]


def check_uv_points(uv_points: np.ndarray, rasters: dict[int, TileRaster],
                    tolerance_px: float = 1.5) -> None:
    """Raise ``ValueError`` if a control point is not finite or lies outside every UV
    island.

    A point counts as inside when a covered texel of its tile lies within
    ``tolerance_px`` pixels of it.

    Args:
        uv_points: ``(N, 2)`` control points in (s, t).
        rasters: :func:`rasterize` output.
        tolerance_px: distance to the nearest covered texel centre, in pixels.
    """
    p = np.asarray(uv_points, dtype=np.float64).reshape(-1, 2)
    _check_finite_uv_points(p)
    tiles = tile_of(p)
    for i, (pt, t) in enumerate(zip(p, tiles, strict=True)):
        r = rasters.get(int(t))
        if r is None:
            raise ValueError(f"uvPoints[{i}] = ({pt[0]:g}, {pt[1]:g}) lies in UDIM tile {t}, "
                             "which holds no faces: outside every UV island")
        h, w = r.shape
        x, y = uv_to_px(pt, int(t), (h, w))
        rad = int(np.ceil(tolerance_px)) + 1
        j0, j1 = max(0, int(x) - rad), min(w, int(x) + rad + 1)
        i0, i1 = max(0, int(y) - rad), min(h, int(y) + rad + 1)
        sub = r.mask[i0:i1, j0:j1]
        jj, ii = np.meshgrid(np.arange(j0, j1) + 0.5, np.arange(i0, i1) + 0.5)
        near = (jj - x) ** 2 + (ii - y) ** 2 <= tolerance_px**2
        if not np.any(sub & near):
            raise ValueError(f"uvPoints[{i}] = ({pt[0]:g}, {pt[1]:g}) lies outside every UV "
                             "island")

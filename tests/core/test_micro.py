"""Micro structure (paper §3.1.1, eqs. 1-3) checked against the paper's definitions and
plane geometry, never against stored output of the code under test."""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np
import pytest

from usdskin_wrinkles.core.micro.height import (
    furrow_triangulations,
    micro_height,
    shape_function,
)
from usdskin_wrinkles.core.micro.params import MicroParams, check_micro_params

SIZE = 128
BASE = MicroParams(levels=1, cell_size=24.0, ridge_height=0.4, exponent=1.0, seed=3)


def texel_centres(w: int, h: int) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w]
    return np.stack([xx.ravel() + 0.5, yy.ravel() + 0.5], axis=1)


def locate_brute(tri, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Triangle and barycentrics ``(N, 3)`` of each point of ``pts`` in ``tri``, by brute
    force over every triangle whose bounding box holds the point (grid buckets of 4
    texels), independent of the code under test; the triangle the point is deepest in
    (on a shared edge either neighbour will do)."""
    pts = np.asarray(pts, dtype=np.float64)
    tp = tri.points[tri.simplices]                                   # (T, 3, 2)
    cell = 4.0
    lo = np.floor((tp.min(axis=1) - 1e-9) / cell).astype(np.int64)
    hi = np.floor((tp.max(axis=1) + 1e-9) / cell).astype(np.int64)
    qlo = np.floor(pts.min(axis=0) / cell).astype(np.int64)
    qhi = np.floor(pts.max(axis=0) / cell).astype(np.int64)
    keep = np.all((hi >= qlo) & (lo <= qhi), axis=1)      # boxes that meet the queries'
    tid = np.nonzero(keep)[0]
    lo, hi = np.maximum(lo[keep], qlo) - qlo, np.minimum(hi[keep], qhi) - qlo
    nx, ny = hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1
    cnt = nx * ny
    t_rep = np.repeat(np.arange(len(tid)), cnt)
    r = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    cx = lo[t_rep, 0] + r % nx[t_rep]
    cy = lo[t_rep, 1] + r // nx[t_rep]
    width = 1 << 20
    key = (cy + 4) * width + (cx + 4)
    order = np.argsort(key, kind="stable")
    key, t_rep = key[order], tid[t_rep[order]]
    qc = np.floor(pts / cell).astype(np.int64) - qlo
    qk = (qc[:, 1] + 4) * width + (qc[:, 0] + 4)
    first = np.searchsorted(key, qk)
    n = np.searchsorted(key, qk, side="right") - first
    assert n.min() > 0, "a point lies in no triangle's bounding box"
    qi = np.repeat(np.arange(len(pts)), n)
    cand = t_rep[np.repeat(first, n) + np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)]
    a, b, c = (tri.points[tri.simplices[cand, k]] for k in range(3))
    p = pts[qi]

    def cross(u, v, w):
        return (v[:, 0] - u[:, 0]) * (w[:, 1] - u[:, 1]) - (v[:, 1] - u[:, 1]) * (w[:, 0] - u[:, 0])

    d = cross(a, b, c)
    bary = np.stack([cross(p, b, c), cross(a, p, c), cross(a, b, p)], axis=1) / d[:, None]
    depth = bary.min(axis=1)
    order = np.lexsort((-depth, qi))
    best = order[np.searchsorted(qi[order], np.arange(len(pts)))]
    assert depth[best].min() > -1e-9, "a point lies in no triangle"
    return cand[best], bary[best]


def barycentrics(tri, pts: np.ndarray) -> np.ndarray:
    """Barycentrics ``(N, 3)`` of ``pts`` in their triangles of ``tri`` (brute force)."""
    return locate_brute(tri, pts)[1]


def closed_form(bary: np.ndarray, shape: str, n: float) -> np.ndarray:
    b = np.clip(bary, 0, None)
    k = 27 * b[:, 0] * b[:, 1] * b[:, 2] if shape == "product" else 3 * b.min(axis=1)
    return np.clip(k, 0, 1) ** n


# ------------------------------------------------------------------ eq. 2 shape function

@pytest.mark.parametrize("shape", ["product", "min"])
@pytest.mark.parametrize("n", [0.25, 1.0, 3.0])
def test_shape_function_zero_on_edges_one_at_centroid(shape, n):
    t = np.linspace(0, 1, 11)
    edges = np.concatenate([np.stack([np.zeros_like(t), t, 1 - t], 1),
                            np.stack([t, np.zeros_like(t), 1 - t], 1),
                            np.stack([t, 1 - t, np.zeros_like(t)], 1)])
    assert np.all(shape_function(edges, shape, n) == 0)
    assert shape_function(np.array([1 / 3, 1 / 3, 1 / 3]), shape, n) == pytest.approx(1.0)
    inside = np.array([[0.2, 0.3, 0.5], [0.6, 0.2, 0.2]])
    f = shape_function(inside, shape, n)
    assert np.all((f > 0) & (f < 1))


@pytest.mark.parametrize("shape", ["product", "min"])
@pytest.mark.parametrize("n", [0.25, 1.0, 3.0])
def test_texture_is_eq1_eq2_on_every_texel(shape, n):
    """Point-sampled texture = H(C)·K(u,v,w)^n with barycentrics located by brute force."""
    p = replace(BASE, shape=shape, exponent=n)
    tris = furrow_triangulations(SIZE, p)
    h = micro_height(SIZE, p, triangulations=tris, antialias=False)
    ref = p.ridge_height * closed_form(barycentrics(tris[0], texel_centres(SIZE, SIZE)),
                                       shape, n)
    assert np.allclose(h.ravel(), ref, atol=2e-3 * p.ridge_height)


def test_eq3_hierarchy_on_every_texel():
    p = MicroParams(levels=3, cell_size=32, ridge_height=1.0, alpha=0.6, exponent=1.5, seed=1)
    tris = furrow_triangulations(SIZE, p)
    h = micro_height(SIZE, p, triangulations=tris, antialias=False)
    c = texel_centres(SIZE, SIZE)
    ref = p.ridge_height * closed_form(barycentrics(tris[0], c), p.shape, p.exponent)
    for tri in tris[1:]:
        f = closed_form(barycentrics(tri, c), p.shape, p.exponent)
        ref = ref - p.alpha * ref * (1 - f)          # eq. 3
    assert np.allclose(h.ravel(), ref, atol=3e-3)


# ------------------------------------------------------------------ heights and exponent

@pytest.mark.parametrize("shape", ["product", "min"])
def test_heights_in_range_and_max_reaches_ridge_height(shape):
    p = replace(BASE, shape=shape, cell_size=32)
    h = micro_height(256, p)
    assert h.dtype == np.float32 and h.shape == (256, 256)
    assert h.min() >= 0 and h.max() <= p.ridge_height
    assert h.max() >= 0.97 * p.ridge_height


def test_larger_exponent_gives_lower_mean():
    tris = furrow_triangulations(SIZE, BASE)
    means = [micro_height(SIZE, replace(BASE, exponent=n), triangulations=tris).mean()
             for n in (0.25, 1.0, 3.0)]
    assert means[0] > means[1] > means[2]


def test_nonsquare_size():
    h = micro_height((96, 40), BASE)
    assert h.shape == (40, 96)
    assert h.max() > 0.8 * BASE.ridge_height


# ------------------------------------------------------------------ hierarchy (eq. 3)

@pytest.mark.parametrize("seed", [5, 6])
def test_alpha_zero_level_r_equals_level_r_minus_1(seed):
    """Eq. 3 with α = 0: H(r) = H(r-1), bit for bit, except at texels within float32
    rounding of a level-1 furrow, which either neighbouring triangle may hold (seed 6 at
    256² has one): there both values are the filtered furrow (one side's slope or the
    other's), far below the ridges."""
    size = 256
    p2 = MicroParams(levels=2, cell_size=32, alpha=0.0, seed=seed)
    p3 = replace(p2, levels=3)
    h2, h3 = micro_height(size, p2), micro_height(size, p3)
    tri1 = furrow_triangulations(size, p2)[0]
    on_furrow = (barycentrics(tri1, texel_centres(size, size)).min(axis=1) < 1e-4)
    on_furrow = on_furrow.reshape(size, size)
    assert on_furrow.mean() < 1e-3
    assert np.array_equal(h2[~on_furrow], h3[~on_furrow])
    assert np.maximum(h2, h3)[on_furrow].max() < 0.15 * p2.ridge_height < h2.mean()


def test_alpha_one_heights_vanish_on_finer_furrows():
    p = MicroParams(levels=2, cell_size=32, alpha=1.0, seed=5, ridge_height=1.0)
    tris = furrow_triangulations(SIZE, p)
    h = micro_height(SIZE, p, triangulations=tris, antialias=False).ravel()
    c = texel_centres(SIZE, SIZE)
    b2 = barycentrics(tris[1], c).min(axis=1)
    b1 = barycentrics(tris[0], c).min(axis=1)
    on2 = (b2 < 0.005) & (b1 > 0.1)      # on a level-2 furrow, well inside level 1
    assert on2.sum() > 20
    assert h[on2].max() < 0.05
    # the drop is level 2's doing: with alpha = 0 those texels are high
    h0 = micro_height(SIZE, replace(p, alpha=0.0), triangulations=tris, antialias=False)
    assert h0.ravel()[on2].mean() > 0.3


def local_maxima(h: np.ndarray) -> int:
    c = h[1:-1, 1:-1]
    nb = [h[1 + dy:h.shape[0] - 1 + dy, 1 + dx:h.shape[1] - 1 + dx]
          for dy in (-1, 0, 1) for dx in (-1, 0, 1) if (dy, dx) != (0, 0)]
    return int(np.all([c > b for b in nb], axis=0).sum())


def test_more_levels_more_local_maxima():
    counts = [local_maxima(micro_height(256, MicroParams(levels=lv, cell_size=32, seed=2)))
              for lv in (1, 2, 3)]
    assert counts[0] < counts[1] < counts[2]


def test_finer_levels_nest_inside_parent_triangles():
    """Level r+1 triangulates the inside of each level-r triangle: the parent edges are
    (chains of) child edges, so no child triangle straddles a parent furrow."""
    size = 160
    p = MicroParams(levels=3, cell_size=32, seed=4)
    tris = furrow_triangulations(size, p)
    u = np.linspace(0.05, 0.95, 7)
    for parent, child in zip(tris, tris[1:], strict=False):
        e = parent.edges()
        a, b = parent.points[e[:, 0]], parent.points[e[:, 1]]
        inside = np.all((a > 0) & (a < size) & (b > 0) & (b < size), axis=1)
        a, b = a[inside], b[inside]
        q = (a[:, None] + u[None, :, None] * (b - a)[:, None]).reshape(-1, 2)
        on_edge = np.abs(barycentrics(child, q)).min(axis=1) < 1e-6
        assert on_edge.all(), f"level {child.level}: {on_edge.mean():.4f}"
        # child triangles: points near each corner lie in the same parent triangle
        pts = child.points[child.simplices]
        cen = pts.mean(axis=1)
        ok = np.all((cen > 0) & (cen < size), axis=1)
        s_cen = locate_brute(parent, cen[ok])[0]
        for k in range(3):
            qk = pts[ok, k] * 0.98 + cen[ok] * 0.02
            assert np.array_equal(locate_brute(parent, qk)[0], s_cen)


def incircle(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Incircle determinant of ``d`` against counter-clockwise ``(a, b, c)``, relative to
    its magnitude bound: > 0 strictly inside the circumcircle."""
    m = np.stack([a - d, b - d, c - d], axis=1)
    m = np.concatenate([m, (m ** 2).sum(axis=2, keepdims=True)], axis=2)
    return np.linalg.det(m) / np.maximum(np.abs(m).max(axis=(1, 2)) ** 4, 1e-300)


@pytest.mark.parametrize("ratio,aniso,tileable,lines", [
    (0.5, 1.0, False, False), (0.3, 1.0, False, False), (0.5, 3.0, True, True),
    (0.4, 2.0, False, True)])
def test_child_levels_are_delaunay_inside_each_parent(ratio, aniso, tileable, lines):
    """Paper §3.1.1: level r+1 is a Delaunay triangulation of the inside of each level-r
    triangle. Every parent that overlaps the image has children, every child triangle
    lies in the parent it is filed under (brute-force location of its centroid), the
    children of a parent tile it (areas), and no point of that parent's child
    triangulation lies inside a child's circumcircle (metric frame)."""
    size = 160
    p = MicroParams(levels=3, cell_size=40, level_ratio=ratio, seed=21, anisotropy=aniso,
                    orientation=25.0)
    tris = furrow_triangulations(size, p, constraints=constraint_lines(128) if lines else None,
                                 tileable=tileable)
    for parent, child in zip(tris, tris[1:], strict=False):
        tp = parent.points[parent.simplices]
        overlaps = (np.all(tp.max(axis=1) > 0, axis=1) & np.all(tp.min(axis=1) < size, axis=1))
        assert np.all(np.diff(child.parent_ptr)[overlaps] > 0)
        m = child.metric
        pm = child.points @ m.T
        owner = np.repeat(np.arange(len(parent.simplices)), np.diff(child.parent_ptr))
        cen = child.points[child.simplices].mean(axis=1)
        assert np.array_equal(locate_brute(parent, cen)[0], owner)
        s = child.simplices.astype(np.int64)
        a, b, c = pm[s[:, 0]], pm[s[:, 1]], pm[s[:, 2]]
        area = 0.5 * ((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0])
        pp = parent.points[parent.simplices] @ m.T
        parea = 0.5 * np.abs((pp[:, 1] - pp[:, 0])[:, 0] * (pp[:, 2] - pp[:, 0])[:, 1]
                             - (pp[:, 1] - pp[:, 0])[:, 1] * (pp[:, 2] - pp[:, 0])[:, 0])
        has = np.diff(child.parent_ptr) > 0
        tiled = np.bincount(owner, np.abs(area), minlength=len(parent.simplices))
        assert np.allclose(tiled[has], parea[has], rtol=1e-9)
        ccw = np.where(area[:, None] > 0, s, s[:, [0, 2, 1]])
        # every (triangle, vertex of a sibling) pair
        lo, hi = child.parent_ptr[owner], child.parent_ptr[owner + 1]
        cnt = hi - lo
        t = np.repeat(np.arange(len(s)), cnt)
        sib = np.repeat(lo, cnt) + np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        for k in range(3):
            v = s[sib, k]
            other = np.all(ccw[t] != v[:, None], axis=1)
            det = incircle(pm[ccw[t[other], 0]], pm[ccw[t[other], 1]], pm[ccw[t[other], 2]],
                           pm[v[other]])
            assert det.max() < 1e-9, f"level {child.level}: a sibling vertex in a circumcircle"


def test_locate_matches_brute_force():
    """``Triangulation.locate`` (scipy at level 1, parent then children below) finds the
    triangle that holds each point at every level."""
    p = MicroParams(levels=3, cell_size=24, seed=13, anisotropy=2.0, orientation=35.0)
    tris = furrow_triangulations(SIZE, p)
    q = np.random.default_rng(0).random((4000, 2)) * SIZE
    for tri in tris:
        ids = tri.locate(q)
        assert (ids >= 0).all()
        a, b, c = (tri.points[tri.simplices[ids, k]] for k in range(3))
        ref_ids, ref = locate_brute(tri, q)
        d = ((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0])
        mine = np.stack([((b - q)[:, 0] * (c - q)[:, 1] - (b - q)[:, 1] * (c - q)[:, 0]),
                         ((q - a)[:, 0] * (c - a)[:, 1] - (q - a)[:, 1] * (c - a)[:, 0]),
                         ((b - a)[:, 0] * (q - a)[:, 1] - (b - a)[:, 1] * (q - a)[:, 0])],
                        axis=1) / d[:, None]
        assert mine.min() > -1e-9                  # the point is in the triangle found
        assert (ids == ref_ids).mean() > 0.999     # ties only on shared edges


# ------------------------------------------------------------------ seeds and tiling

def test_seed_reproducible_and_distinct():
    p = MicroParams(levels=2, cell_size=24, seed=11)
    a, b = micro_height(SIZE, p), micro_height(SIZE, p)
    c = micro_height(SIZE, replace(p, seed=12))
    assert np.array_equal(a, b)
    assert np.abs(a - c).mean() > 0.05 * p.ridge_height


def seam_vs_interior(h: np.ndarray) -> tuple[float, float, float, float]:
    dx = np.abs(np.diff(h, axis=1)).mean(axis=0)
    dy = np.abs(np.diff(h, axis=0)).mean(axis=1)
    seam_x = np.abs(h[:, 0] - h[:, -1]).mean()
    seam_y = np.abs(h[0] - h[-1]).mean()
    return seam_x, dx.max(), seam_y, dy.max()


@pytest.mark.parametrize("aniso,orient", [(1.0, 0.0), (2.5, 30.0)])
def test_tileable_wraps_without_seam(aniso, orient):
    p = MicroParams(levels=2, cell_size=24, seed=7, anisotropy=aniso, orientation=orient)
    h = micro_height((160, 128), p, tileable=True)
    sx, ix, sy, iy = seam_vs_interior(h)
    assert sx <= ix and sy <= iy
    # the seam check can fail: a non-tileable texture has a real seam
    g = micro_height((160, 128), p, tileable=False)
    gsx, gix, gsy, giy = seam_vs_interior(g)
    assert gsx > gix or gsy > giy


# ------------------------------------------------------------------ geometry of the pattern

def furrow_spacing(h: np.ndarray) -> float:
    """Mean distance between furrow crossings (local minima) along rows and columns."""
    mins = 0
    for a in (h, h.T):
        c = a[:, 1:-1]
        mins += int(((c < a[:, :-2]) & (c <= a[:, 2:])).sum())
    return 2 * h.size / mins


def test_furrow_spacing_tracks_cell_size():
    """Crofton: a line crosses a triangulation with edge length L per unit area
    (2/π)·L times per unit length; the hexagonal layout has L = 2·sqrt(3)/cell, so the
    crossing spacing is π·cell/(4·sqrt(3)) ≈ 0.453·cell. (Two crossings within a texel of
    each other, near a vertex, count once, which lengthens small cells a few percent.)"""
    spacing = {}
    for cell in (24.0, 48.0):
        p = MicroParams(levels=1, cell_size=cell, seed=9)
        spacing[cell] = furrow_spacing(micro_height(256, p, antialias=False))
        expect = math.pi * cell / (4 * math.sqrt(3))
        assert 0.9 * expect < spacing[cell] < 1.15 * expect
    assert 1.8 < spacing[48.0] / spacing[24.0] < 2.2


def triangle_angles(p: np.ndarray) -> np.ndarray:
    a = np.empty(p.shape[:2])
    for k in range(3):
        u = p[:, (k + 1) % 3] - p[:, k]
        v = p[:, (k + 2) % 3] - p[:, k]
        cos = (u * v).sum(1) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1)
        a[:, k] = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    return a


@pytest.mark.parametrize("min_angle", [20.0, 30.0, 40.0])
def test_level1_min_angle_away_from_border(min_angle):
    w, h = 200, 150
    tri = furrow_triangulations((w, h), MicroParams(levels=1, cell_size=16,
                                                    min_angle=min_angle, seed=1))[0]
    p = tri.points[tri.simplices]
    cen = p.mean(axis=1)
    inside = (cen[:, 0] > 0) & (cen[:, 0] < w) & (cen[:, 1] > 0) & (cen[:, 1] < h)
    ang = triangle_angles(p[inside])
    assert np.allclose(ang.sum(axis=1), 180)
    assert ang.min() >= min_angle - 1e-6
    # and the pattern stays irregular (jittered, not the bare lattice)
    assert ang.std() > 3.0


def correlation_lengths(h: np.ndarray, direction_deg: float) -> tuple[float, float]:
    """Distances (texels) at which the autocorrelation drops to 0.5 along the direction
    (counter-clockwise from +s, i.e. image x right and y up) and across it."""
    a = h - h.mean()
    f = np.fft.rfft2(a)
    ac = np.fft.irfft2(f * np.conj(f), s=a.shape)
    ac = np.fft.fftshift(ac / ac.flat[0])
    cy, cx = a.shape[0] // 2, a.shape[1] // 2
    out = []
    for th in (math.radians(direction_deg), math.radians(direction_deg + 90)):
        r = np.arange(0, min(cx, cy) - 1, 0.25)
        x = cx + r * math.cos(th)
        y = cy - r * math.sin(th)
        # bilinear sample
        x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
        fx, fy = x - x0, y - y0
        v = (ac[y0, x0] * (1 - fx) * (1 - fy) + ac[y0, x0 + 1] * fx * (1 - fy)
             + ac[y0 + 1, x0] * (1 - fx) * fy + ac[y0 + 1, x0 + 1] * fx * fy)
        out.append(float(r[np.argmax(v < 0.5)]))
    return out[0], out[1]


@pytest.mark.parametrize("orientation", [0.0, 90.0, 45.0])
def test_anisotropy_lengthens_along_orientation(orientation):
    base = MicroParams(levels=1, cell_size=16, seed=4, orientation=orientation)
    iso = correlation_lengths(micro_height(256, base), orientation)
    an = correlation_lengths(micro_height(256, replace(base, anisotropy=3.0)), orientation)
    assert 0.8 < iso[0] / iso[1] < 1.25
    assert an[0] / an[1] > 2.0


# ------------------------------------------------------------------ constraints (§3.1.2)

def constraint_lines(size: int) -> list[np.ndarray]:
    t = np.linspace(0, 1, 9)
    horizontal = np.stack([8 + t * (size - 16), np.full_like(t, 64.5)], 1)
    diagonal = np.stack([10.5 + t * 100, 20.5 + t * 100], 1)    # through texel centres
    vertical = np.stack([np.full_like(t, 100.5), 4 + t * (size - 8)], 1)
    curve = np.stack([20 + t * 90, 100 + 12 * np.sin(t * 6)], 1)
    return [horizontal, diagonal, vertical, curve]


@pytest.mark.parametrize("aniso,tileable", [(1.0, False), (3.0, True)])
def test_constraint_polylines_are_edges_at_every_level(aniso, tileable):
    size = 128
    lines = constraint_lines(size)
    p = MicroParams(levels=3, cell_size=24, seed=6, anisotropy=aniso, orientation=20.0)
    tris = furrow_triangulations(size, p, constraints=lines, tileable=tileable)
    u = np.linspace(0.02, 0.98, 23)
    for tri in tris:
        for line in lines:
            a, b = line[:-1], line[1:]
            q = (a[:, None] + u[None, :, None] * (b - a)[:, None]).reshape(-1, 2)
            bary = barycentrics(tri, q)
            # every point of every polyline segment lies on a triangle edge
            assert np.abs(bary).min(axis=1).max() < 1e-6, f"level {tri.level}"
        for line in lines:   # and every polyline vertex is a triangulation vertex
            d = np.linalg.norm(tri.points[None] - line[:, None], axis=2).min(axis=1)
            assert d.max() < 1e-6


@pytest.mark.parametrize("shape,n", [("product", 1.0), ("min", 0.25), ("product", 3.0)])
def test_near_degenerate_triangles_no_float_warnings(shape, n):
    """Two constraint lines crossing at 0.3° and a line ending a hair off another give
    sliver triangles (altitudes far below a texel); with the strongest anisotropy the
    heights stay finite in [0, H(C)] and numpy raises no overflow/divide/invalid warning
    (eqs. 1-3 are bounded by construction, so any such warning is a defect)."""
    size = 96
    t = np.linspace(0, 1, 7)[:, None]
    a = np.hstack([4 + 88 * t, 40 + 0 * t])
    b = np.hstack([4 + 88 * t, 40 + 88 * math.tan(math.radians(0.3)) * (t - 0.5)])
    c = np.hstack([50 + 1e-7 + 0 * t, 40 + 50 * t])        # starts 1e-7 px off line a
    p = MicroParams(levels=3, cell_size=24, seed=2, anisotropy=16.0, orientation=37.0,
                    shape=shape, exponent=n, ridge_height=0.7)
    with np.errstate(all="raise"), warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        h = micro_height(size, p, constraints=[a, b, c])
    assert np.all(np.isfinite(h))
    assert h.min() >= 0 and h.max() <= 0.7


def test_height_minimal_along_constraints():
    size = 128
    lines = constraint_lines(size)
    p = MicroParams(levels=2, cell_size=24, seed=6, ridge_height=1.0)
    h = micro_height(size, p, constraints=lines, antialias=False)
    row = h[64, 16:size - 16]
    assert row.max() < 1e-3                                  # exactly on the furrow
    col = h[8:size - 8, 100]
    assert col.max() < 1e-3
    i = np.arange(0, 100)
    assert h[20 + i, 10 + i].max() < 1e-3                    # the diagonal
    ha = micro_height(size, p, constraints=lines)            # filtered: still the minimum
    j = np.arange(16, size - 16)
    # the box filter spreads each furrow over a texel, but the line stays a valley
    assert ha[64, j].mean() < 0.5 * min(ha[63, j].mean(), ha[65, j].mean())
    assert ha[64, j].mean() < 0.5 * ha.mean()


# ------------------------------------------------------------------ filtering

def supersampled_reference(tri, p: MicroParams, size: int, ss: int = 8) -> np.ndarray:
    o = (np.arange(ss) + 0.5) / ss - 0.5
    c = texel_centres(size, size)
    acc = np.zeros(len(c))
    for dy in o:
        for dx in o:
            acc += closed_form(barycentrics(tri, c + [dx, dy]), p.shape, p.exponent)
    return (p.ridge_height * acc / ss**2).reshape(size, size)


@pytest.mark.parametrize("shape,n", [("min", 1.0), ("product", 1.0), ("product", 0.25)])
@pytest.mark.slow
def test_antialiasing_approaches_box_filtered_reference(shape, n):
    size = 96
    p = MicroParams(levels=1, cell_size=10, shape=shape, exponent=n, seed=8)
    tris = furrow_triangulations(size, p)
    ref = supersampled_reference(tris[0], p, size)
    aa = micro_height(size, p, triangulations=tris)
    point = micro_height(size, p, triangulations=tris, antialias=False)
    err_aa = np.sqrt(((aa - ref) ** 2).mean())
    err_pt = np.sqrt(((point - ref) ** 2).mean())
    assert err_aa < 0.6 * err_pt


@pytest.mark.parametrize("shape", ["product", "min"])
@pytest.mark.slow
def test_furrow_through_texel_centres_keeps_its_filtered_value(shape):
    """A furrow (here a constraint line) running exactly through a row of texel centres:
    the box filter gives those texels a finite value (≈ slope/4), which a point sample or
    a clamp to 0 would lose. Compared with a 16x16 supersampled reference."""
    size = 96
    t = np.linspace(0, 1, 9)
    line = [np.stack([4 + t * 88, np.full_like(t, 48.5)], 1)]
    p = MicroParams(levels=1, cell_size=16, seed=8, shape=shape)
    tris = furrow_triangulations(size, p, constraints=line)
    aa = micro_height(size, p, triangulations=tris)
    ref = supersampled_reference(tris[0], p, size, ss=16)
    j = slice(12, 84)
    assert abs(aa[48, j].mean() - ref[48, j].mean()) < 0.25 * ref[48, j].mean()
    # texel by texel too (corners, where other furrows meet the line, included)
    assert np.all(np.abs(aa[48, j] - ref[48, j]) < 0.5 * ref[48, j] + 0.01)


# ------------------------------------------------------------------ bad input

@pytest.mark.parametrize("change,size,needle", [
    (dict(levels=0), 64, "levels"),
    (dict(levels=7), 64, "levels"),
    (dict(levels=2.5), 64, "levels"),
    (dict(cell_size=0), 64, "cellSize"),
    (dict(cell_size=-3), 64, "cellSize"),
    (dict(cell_size=6, levels=3), 64, "finest level"),
    (dict(cell_size=float("nan")), 64, "cellSize"),
    (dict(exponent=0), 64, "exponent"),
    (dict(exponent=-1), 64, "exponent"),
    (dict(alpha=-0.1), 64, "alpha"),
    (dict(alpha=1.5), 64, "alpha"),
    (dict(min_angle=60), 64, "minAngle"),
    (dict(shape="cubic"), 64, "shape"),
    (dict(seed=-1), 64, "seed"),
    (dict(level_ratio=0), 64, "levelRatio"),
    (dict(anisotropy=0), 64, "anisotropy"),
    ({}, 0, "size"),
    ({}, (64, -2), "size"),
    ({}, 2_000_000, "GiB"),
])
def test_bad_input_rejected_before_work(change, size, needle, monkeypatch):
    import usdskin_wrinkles.core.micro.height as micro

    def no_work(*a, **k):  # pragma: no cover - reaching it is the failure
        raise AssertionError("work started before validation")

    monkeypatch.setattr(micro, "build_levels", no_work)
    p = replace(MicroParams(), **change)
    with pytest.raises(ValueError, match=needle):
        check_micro_params(p, size)
    with pytest.raises(ValueError, match=needle):
        micro.micro_height(size, p)


def test_triangulations_must_match_the_parameters():
    """Passing triangulations of another level count (or none at all) is refused."""
    p = MicroParams(levels=2, cell_size=24, seed=1)
    tris = furrow_triangulations(SIZE, p)
    for wrong in (tris[:1], [], [tris[1], tris[0]]):
        with pytest.raises(ValueError, match="triangulations"):
            micro_height(SIZE, p, triangulations=wrong)


def test_uncovered_texels_are_located_or_refused(monkeypatch, caplog):
    """Texels the scan conversion missed (not expected) are located one by one, with a
    warning and the same heights; if one lies in no triangle the run stops."""
    import usdskin_wrinkles.core.micro.height as micro

    p = MicroParams(levels=2, cell_size=24, seed=1)
    tris = furrow_triangulations(SIZE, p)
    ref = micro_height(SIZE, p, triangulations=tris)
    real = micro.triangle_id_image

    def holes(points, simplices, w, h):
        ids = real(points, simplices, w, h)
        ids[10:20, 30:50] = -1
        return ids

    monkeypatch.setattr(micro, "triangle_id_image", holes)
    with caplog.at_level("WARNING", logger="usdskin_wrinkles.core.micro.height"):
        h = micro_height(SIZE, p, triangulations=tris)
    assert "200 texels outside the scan conversion" in caplog.text
    assert np.allclose(h, ref, atol=1e-5)
    monkeypatch.setattr(type(tris[1]), "locate", lambda self, q: np.full(len(q), -1))
    with pytest.raises(RuntimeError, match="lie in no level-2 triangle"):
        micro_height(SIZE, p, triangulations=tris)


def test_bad_constraint_rejected():
    with pytest.raises(ValueError, match="polyline 0"):
        furrow_triangulations(64, BASE, constraints=[np.zeros((1, 2))])

"""Per-polygon Delaunay triangulations (``convex_delaunay``): checked against geometry.

Every check is computed here from the input alone: the triangle count of a triangulated
polygon, the shoelace area, the polygon sides being edges, the empty-circle property
(incircle determinant), and scipy's own Delaunay of each polygon's points.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from scipy.spatial import Delaunay

from usdskin_wrinkles.core.micro.convex_delaunay import (
    polygon_area2,
    ragged_arange,
    signed_area2,
    triangulate_convex_polygons,
    triangulate_polygons_with_points,
)
from usdskin_wrinkles.core.micro.point_location import barycentric, locate_among

INCIRCLE_TOL = 1e-9      # relative to the determinant's magnitude bound


# ----------------------------------------------------------------------------- builders

def shoelace2(xy: np.ndarray) -> float:
    """Twice the signed area of the closed polygon ``xy`` ``(n, 2)``."""
    x, y = xy[:, 0], xy[:, 1]
    return float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def split_triangle(corners: np.ndarray, ks) -> np.ndarray:
    """Counter-clockwise triangle ``corners`` with side ``i`` split into ``ks[i]`` equal pieces."""
    out = []
    for i in range(3):
        a, b = corners[i], corners[(i + 1) % 3]
        t = np.arange(ks[i])[:, None] / ks[i]
        out.append(a + t * (b - a))
    return np.concatenate(out)


def random_triangle(rng: np.random.Generator) -> np.ndarray:
    """A counter-clockwise triangle, not thin: its height is over a quarter of its longest side."""
    while True:
        c = rng.uniform(-1.0, 1.0, (3, 2)) * rng.uniform(0.2, 3.0)
        a2 = shoelace2(c)
        if a2 < 0:
            c = c[::-1].copy()
        e = np.linalg.norm(c - np.roll(c, -1, axis=0), axis=1)
        if abs(a2) > 0.25 * e.max() ** 2:
            return c


def random_ellipse_polygon(rng: np.random.Generator, n: int, circle: bool) -> np.ndarray:
    """``n`` points at random distinct angles on a random (rotated) ellipse or circle, CCW."""
    ang = np.sort(rng.uniform(0.0, 2 * np.pi, n))
    while np.min(np.diff(np.r_[ang, ang[0] + 2 * np.pi])) < 1e-3:
        ang = np.sort(rng.uniform(0.0, 2 * np.pi, n))
    ra = rng.uniform(0.5, 4.0)
    rb = ra if circle else ra * rng.uniform(0.2, 0.8)
    xy = np.stack([ra * np.cos(ang), rb * np.sin(ang)], axis=1)
    th = rng.uniform(0.0, 2 * np.pi)
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    return xy @ rot.T + rng.uniform(-10.0, 10.0, 2)


def batch(rng: np.random.Generator, polys: list[np.ndarray], extra=()):
    """Scatter the polygons' coordinates (and ``extra`` point sets) into one shuffled
    ``points`` array. Returns ``points``, the global ids of every polygon (start vertex
    rotated at random) and of every extra set, ``verts`` and ``offsets``."""
    sets = list(polys) + list(extra)
    xy = np.concatenate(sets)
    perm = rng.permutation(len(xy))
    points = np.empty_like(xy)
    points[perm] = xy
    ids, at = [], 0
    for s in sets:
        ids.append(perm[at:at + len(s)])
        at += len(s)
    poly_ids = [np.roll(g, -int(rng.integers(len(g)))) for g in ids[:len(polys)]]
    verts = np.concatenate(poly_ids) if poly_ids else np.zeros(0, np.int64)
    offsets = np.concatenate([[0], np.cumsum([len(g) for g in poly_ids])]).astype(np.int64)
    return points, poly_ids, ids[len(polys):], verts, offsets


# ----------------------------------------------------------------------------- checks

def incircle_rel(points: np.ndarray, tri: np.ndarray, cand: np.ndarray) -> np.ndarray:
    """Incircle determinant of every candidate point against every CCW triangle, divided by
    its magnitude bound: ``(T, n)``, ``> 0`` where the point is inside the circumcircle."""
    d = points[cand][None, :, :]
    a, b, c = (points[tri[:, i]][:, None, :] - d for i in range(3))
    al, bl, cl = ((u ** 2).sum(-1) for u in (a, b, c))
    ax, ay, bx, by, cx, cy = a[..., 0], a[..., 1], b[..., 0], b[..., 1], c[..., 0], c[..., 1]
    det = al * (bx * cy - cx * by) + bl * (cx * ay - ax * cy) + cl * (ax * by - bx * ay)
    bound = (al * (np.abs(bx * cy) + np.abs(cx * by)) + bl * (np.abs(cx * ay) + np.abs(ax * cy))
             + cl * (np.abs(ax * by) + np.abs(bx * ay)))
    return det / np.maximum(bound, 1e-300)


def check_tiling(points: np.ndarray, poly: np.ndarray, tri: np.ndarray,
                 inner: np.ndarray | None = None) -> None:
    """``tri`` is a CCW triangulation of convex polygon ``poly`` (global ids) with the
    interior points ``inner``: count, vertex set, areas, every side once, interior edges
    matched in opposite directions."""
    inner = np.zeros(0, np.int64) if inner is None else inner
    nb, ni = len(poly), len(inner)
    assert tri.shape == (nb + 2 * ni - 2, 3)
    assert set(tri.ravel().tolist()) == set(poly.tolist()) | set(inner.tolist())
    a2 = signed_area2(points, tri)
    area2 = shoelace2(points[poly])
    assert np.all(a2 > 1e-12 * area2)
    assert np.sum(a2) == pytest.approx(area2, rel=1e-10)
    directed = Counter()
    for t in tri.tolist():
        for i in range(3):
            directed[(t[i], t[(i + 1) % 3])] += 1
    assert max(directed.values()) == 1
    sides = {(int(poly[i]), int(poly[(i + 1) % nb])) for i in range(nb)}
    for u, v in sides:
        assert directed[(u, v)] == 1 and (v, u) not in directed, (u, v)
    for u, v in directed:
        if (u, v) not in sides:
            assert directed.get((v, u), 0) == 1, (u, v)


def check_delaunay(points: np.ndarray, tri: np.ndarray, cand: np.ndarray,
                   tol: float = INCIRCLE_TOL) -> None:
    """No point of ``cand`` strictly inside the circumcircle of any triangle of ``tri``."""
    rel = incircle_rel(points, tri, cand)
    assert rel.max() <= tol, f"a vertex lies inside a circumcircle (rel. det {rel.max():.3g})"


def by_polygon(owner: np.ndarray, npoly: int) -> list[np.ndarray]:
    assert owner.min(initial=0) >= 0 and owner.max(initial=-1) < npoly
    return [np.nonzero(owner == p)[0] for p in range(npoly)]


def split_polygons(rng: np.random.Generator, count: int) -> list[np.ndarray]:
    return [split_triangle(random_triangle(rng), rng.integers(1, 6, 3)) for _ in range(count)]


# ----------------------------------------------------------------------------- helpers

def test_ragged_arange_segments_and_positions():
    """Every element gets its segment and its 0-based position inside it."""
    counts = np.array([3, 0, 1, 2, 0])
    seg, pos = ragged_arange(counts)
    assert seg.tolist() == [0, 0, 0, 2, 3, 3]
    assert pos.tolist() == [0, 1, 2, 0, 0, 1]


def test_areas_match_shoelace():
    """``signed_area2`` / ``polygon_area2`` are twice the signed areas (sign = orientation)."""
    rng = np.random.default_rng(3)
    polys = [random_ellipse_polygon(rng, n, False) for n in (3, 7, 12)]
    points, ids, _, verts, offsets = batch(rng, polys)
    expect = [shoelace2(points[g]) for g in ids]
    assert polygon_area2(points, verts, offsets) == pytest.approx(expect, rel=1e-12)
    tri = np.array([[0, 1, 2], [0, 2, 1]])
    pts = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 3.0]])
    assert signed_area2(pts, tri).tolist() == [6.0, -6.0]


def test_incircle_check_rejects_a_non_delaunay_fan():
    """The empty-circle check used below does fail on a fan of a long ellipse polygon."""
    rng = np.random.default_rng(4)
    xy = random_ellipse_polygon(rng, 12, circle=False)
    ids = np.arange(12)
    fan = np.stack([np.zeros(10, np.int64), ids[1:-1], ids[2:]], axis=1)
    check_tiling(xy, ids, fan)
    with pytest.raises(AssertionError, match="circumcircle"):
        check_delaunay(xy, fan, ids)


# ----------------------------------------------------------------------------- convex

def test_random_convex_polygons_are_delaunay_tilings():
    """Split triangles and ellipse/circle polygons, all in one call: n-2 CCW triangles per
    polygon, areas add up, every side is an edge once, empty circumcircles."""
    rng = np.random.default_rng(0)
    polys = split_polygons(rng, 150)
    polys += [random_ellipse_polygon(rng, int(rng.integers(3, 31)), circle=i % 4 == 0)
              for i in range(150)]
    order = rng.permutation(len(polys))
    polys = [polys[i] for i in order]
    points, ids, _, verts, offsets = batch(rng, polys)
    simp, owner = triangulate_convex_polygons(points, verts, offsets)
    assert simp.dtype == np.int64 and owner.shape == (len(simp),)
    assert len(simp) == sum(len(g) - 2 for g in ids)
    for p, rows in enumerate(by_polygon(owner, len(polys))):
        check_tiling(points, ids[p], simp[rows])
        check_delaunay(points, simp[rows], ids[p])


def test_strip_of_neighbouring_split_triangles():
    """Neighbouring triangles sharing split sides (shared point ids): each is a Delaunay
    tiling, and together they tile the strip (every shared sub-segment used both ways)."""
    rng = np.random.default_rng(1)
    points, polys = strip(rng, 12)
    verts = np.concatenate(polys)
    offsets = np.concatenate([[0], np.cumsum([len(g) for g in polys])])
    simp, owner = triangulate_convex_polygons(points, verts, offsets)
    for p, rows in enumerate(by_polygon(owner, len(polys))):
        check_tiling(points, polys[p], simp[rows])
        check_delaunay(points, simp[rows], polys[p])
    directed = Counter((t[i], t[(i + 1) % 3]) for t in simp.tolist() for i in range(3))
    assert max(directed.values()) == 1
    total = sum(shoelace2(points[g]) for g in polys)
    assert signed_area2(points, simp).sum() == pytest.approx(total, rel=1e-12)


def strip(rng: np.random.Generator, count: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """A strip of ``count`` triangles between two jittered rows, every edge split into a
    random 1..5 pieces once, shared by both triangles on it. Returns points and the CCW
    polygons as global point ids."""
    nbot = (count + 2) // 2
    ntop = count + 2 - nbot
    bot = np.stack([np.arange(nbot) + rng.uniform(-0.2, 0.2, nbot),
                    rng.uniform(-0.15, 0.15, nbot)], 1)
    top = np.stack([np.arange(ntop) + 0.5 + rng.uniform(-0.2, 0.2, ntop),
                    1.0 + rng.uniform(-0.15, 0.15, ntop)], 1)
    pts = [bot, top]
    corner = {("b", i): i for i in range(nbot)} | {("t", i): nbot + i for i in range(ntop)}
    n_pts = nbot + ntop
    edge_cache: dict[tuple[int, int], list[int]] = {}

    def inner_of(u: int, v: int) -> list[int]:
        nonlocal n_pts
        key = (min(u, v), max(u, v))
        if key not in edge_cache:
            k = int(rng.integers(1, 6))
            a, b = allxy[key[0]], allxy[key[1]]
            t = np.arange(1, k)[:, None] / k
            new = a + t * (b - a)
            pts.append(new)
            allxy.extend(new)
            edge_cache[key] = list(range(n_pts, n_pts + len(new)))
            n_pts += len(new)
        mids = edge_cache[key]
        return mids if u < v else mids[::-1]

    allxy = list(np.concatenate([bot, top]))
    polys = []
    for j in range(count):
        i = j // 2
        if j % 2 == 0:
            tri = (corner[("b", i)], corner[("b", i + 1)], corner[("t", i)])
        else:
            tri = (corner[("b", i + 1)], corner[("t", i + 1)], corner[("t", i)])
        ring = []
        for s in range(3):
            u, v = tri[s], tri[(s + 1) % 3]
            ring += [u] + inner_of(u, v)
        polys.append(np.array(ring, dtype=np.int64))
    return np.array(allxy), polys


# ----------------------------------------------------------------------------- ties

def cocircular_polygons() -> list[np.ndarray]:
    ang = np.arange(6) * np.pi / 3
    hexagon = np.stack([np.cos(ang), np.sin(ang)], 1)
    ang8 = np.arange(8) * np.pi / 4
    octagon = 2.0 * np.stack([np.cos(ang8), np.sin(ang8)], 1)
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    # a 3 x 2 rectangle with every unit boundary point: many cocircular quadruples
    rect = np.array([[0, 0], [1, 0], [2, 0], [3, 0], [3, 1], [3, 2], [2, 2], [1, 2],
                     [0, 2], [0, 1]], dtype=np.float64)
    # a square with sides split in 4: symmetric, cocircular side points
    sq4 = np.concatenate([np.array(c) + np.arange(4)[:, None] / 4 * np.array(d)
                          for c, d in (([0, 0], [1, 0]), ([1, 0], [0, 1]),
                                       ([1, 1], [-1, 0]), ([0, 1], [0, -1]))])
    return [hexagon, octagon, square, rect, sq4]


def test_cocircular_ties_are_valid_and_deterministic():
    """Regular polygons and subdivided rectangles (exact cocircular ties): still n-2
    triangles tiling each polygon with no vertex strictly inside a circumcircle, and two
    calls give the same triangles."""
    rng = np.random.default_rng(5)
    polys = cocircular_polygons()
    points, ids, _, verts, offsets = batch(rng, polys)
    simp, owner = triangulate_convex_polygons(points, verts, offsets)
    for p, rows in enumerate(by_polygon(owner, len(polys))):
        check_tiling(points, ids[p], simp[rows])
        check_delaunay(points, simp[rows], ids[p])
    simp2, owner2 = triangulate_convex_polygons(points.copy(), verts.copy(), offsets.copy())
    np.testing.assert_array_equal(simp, simp2)
    np.testing.assert_array_equal(owner, owner2)


@pytest.mark.parametrize("which", ["ties", "random"])
def test_translation_gives_the_same_triangles(which: str):
    """Moving the whole input by a large offset changes no triangle (indices and owners).

    The offset ``(4096, -8192)`` is a power of two, larger than every coordinate, so
    ``x + offset`` moves every coordinate by at most ``2**-40`` (relative change
    ~1e-12, far below the 1e-9 tie tolerance): the triangles must not change."""
    rng = np.random.default_rng(6)
    if which == "ties":
        polys = cocircular_polygons()
    else:
        polys = split_polygons(rng, 40) + [random_ellipse_polygon(rng, 20, False)
                                           for _ in range(40)]
    points, ids, _, verts, offsets = batch(rng, polys)
    points = points - points.mean(axis=0)
    simp, owner = triangulate_convex_polygons(points, verts, offsets)
    moved = points + np.array([4096.0, -8192.0])
    simp2, owner2 = triangulate_convex_polygons(moved, verts, offsets)
    np.testing.assert_array_equal(simp, simp2)
    np.testing.assert_array_equal(owner, owner2)


# ----------------------------------------------------------------------------- degenerate

def test_polygons_under_three_vertices_yield_nothing():
    """Polygons of 0, 1, 2 vertices give no triangle; the others keep their owner index."""
    rng = np.random.default_rng(7)
    tri = random_triangle(rng)
    quad = random_ellipse_polygon(rng, 4, False)
    pts = np.concatenate([tri, quad, rng.uniform(0, 1, (3, 2))])
    # polygons: [], [7], tri, [8, 9], quad, []
    groups = [[], [7], [0, 1, 2], [8, 9], [3, 4, 5, 6], []]
    verts = np.array([v for g in groups for v in g], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum([len(g) for g in groups])])
    simp, owner = triangulate_convex_polygons(pts, verts, offsets)
    assert sorted(owner.tolist()) == [2, 4, 4]
    check_tiling(pts, np.array(groups[2]), simp[owner == 2])
    check_tiling(pts, np.array(groups[4]), simp[owner == 4])

    only_small = triangulate_convex_polygons(pts, np.array([0, 1, 2]), np.array([0, 1, 3, 3]))
    assert only_small[0].shape == (0, 3) and only_small[1].shape == (0,)


def test_empty_input():
    """No polygon at all: empty ``(0, 3)`` simplices and ``(0,)`` owners."""
    simp, owner = triangulate_convex_polygons(np.zeros((0, 2)), np.zeros(0, np.int64),
                                              np.array([0]))
    assert simp.shape == (0, 3) and owner.shape == (0,)
    simp, owner, dropped = triangulate_polygons_with_points(
        np.zeros((0, 2)), np.zeros(0, np.int64), np.array([0]), np.zeros(0, np.int64),
        np.zeros(0, np.int64))
    assert simp.shape == (0, 3) and owner.shape == (0,) and dropped.shape == (0,)


# ----------------------------------------------------------------------------- interior points

def interior_points(rng: np.random.Generator, corners: np.ndarray, m: int) -> np.ndarray:
    """``m`` random points well inside triangle ``corners`` (every barycentric >= 0.12)."""
    w = rng.dirichlet(np.ones(3), size=200)
    w = w[(w >= 0.12).all(1)][:m]
    assert len(w) == m
    return w @ corners


def interior_case(seed: int, count: int):
    """``count`` split triangles with 1-4 interior points each, scattered into one batch."""
    rng = np.random.default_rng(seed)
    corners = [random_triangle(rng) for _ in range(count)]
    polys = [split_triangle(c, rng.integers(1, 6, 3)) for c in corners]
    inner_xy = [interior_points(rng, c, int(rng.integers(1, 5))) for c in corners]
    points, ids, inner_ids, verts, offsets = batch(rng, polys, inner_xy)
    inner = np.concatenate(inner_ids)
    inner_owner = np.repeat(np.arange(count), [len(h) for h in inner_ids])
    return points, ids, inner_ids, verts, offsets, inner, inner_owner


def scipy_reference(points: np.ndarray, ids: np.ndarray, area2: float) -> set:
    """scipy's Delaunay of exactly these points (flat slivers along sides dropped), as a
    set of sorted global-index triples."""
    d = Delaunay(points[ids])
    tri = ids[d.simplices]
    keep = np.abs(signed_area2(points, tri)) > 1e-9 * area2
    return {tuple(sorted(t)) for t in tri[keep].tolist()}


def as_set(tri: np.ndarray) -> set:
    return {tuple(sorted(t)) for t in tri.tolist()}


def check_with_points(points, polys, inner_sets, simp, owner, dropped) -> None:
    assert dropped.dtype == bool and not dropped.any()
    assert len(simp) == sum(len(g) + 2 * len(h) - 2 for g, h in zip(polys, inner_sets,
                                                                    strict=True))
    for p, rows in enumerate(by_polygon(owner, len(polys))):
        check_tiling(points, polys[p], simp[rows], inner_sets[p])
        allp = np.concatenate([polys[p], inner_sets[p]])
        check_delaunay(points, simp[rows], allp)
        ref = scipy_reference(points, allp, shoelace2(points[polys[p]]))
        assert as_set(simp[rows]) == ref


def test_polygons_with_interior_points_match_scipy():
    """Split triangles with 1-4 interior points each, in one call: nb + 2 ni - 2 CCW
    triangles tiling each polygon, all sides and interior points used, and the same
    triangles as scipy's Delaunay of that polygon's points alone."""
    points, ids, inner_ids, verts, offsets, inner, inner_owner = interior_case(8, 60)
    rng = np.random.default_rng(80)
    shuffle = rng.permutation(len(inner))
    simp, owner, dropped = triangulate_polygons_with_points(
        points, verts, offsets, inner[shuffle], inner_owner[shuffle])
    assert dropped.shape == (len(ids),)
    check_with_points(points, ids, inner_ids, simp, owner, dropped)


def test_neighbouring_polygons_with_interior_points():
    """A strip of neighbours sharing split sides (shared ids), some without interior
    points: the batched slots still give each polygon its own Delaunay triangulation."""
    rng = np.random.default_rng(9)
    points, polys = strip(rng, 30)
    inner_xy, inner_ids, inner_owner = [], [], []
    at = len(points)
    for p, g in enumerate(polys):
        tri = points[g]
        # the three corners are the ring vertices that are not on a straight line
        prev, nxt = np.roll(tri, 1, axis=0), np.roll(tri, -1, axis=0)
        u, v = tri - prev, nxt - tri
        turn = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
        c = tri[turn > 1e-9 * np.abs(turn).max()]
        assert len(c) == 3
        m = 0 if p % 5 == 4 else int(rng.integers(1, 5))
        xy = interior_points(rng, c, m)
        inner_xy.append(xy)
        inner_ids.append(np.arange(at, at + m))
        inner_owner += [p] * m
        at += m
    points = np.concatenate([points, *inner_xy])
    verts = np.concatenate(polys)
    offsets = np.concatenate([[0], np.cumsum([len(g) for g in polys])])
    simp, owner, dropped = triangulate_polygons_with_points(
        points, verts, offsets, np.concatenate(inner_ids), np.array(inner_owner))
    check_with_points(points, polys, inner_ids, simp, owner, dropped)
    directed = Counter((t[i], t[(i + 1) % 3]) for t in simp.tolist() for i in range(3))
    assert max(directed.values()) == 1


# ----------------------------------------------------------------------------- location

def test_locate_among_and_barycentric():
    """Random queries in grouped triangles: the located simplex is in the query's group and
    holds the point (barycentrics >= -1e-12, summing to 1, reproducing it); group -1 and
    empty groups give -1."""
    rng = np.random.default_rng(10)
    corners = [random_triangle(rng) + rng.uniform(-5, 5, 2) for _ in range(25)]
    polys = [split_triangle(c, rng.integers(1, 4, 3)) for c in corners]
    points, ids, _, verts, offsets = batch(rng, polys)
    simp, owner = triangulate_convex_polygons(points, verts, offsets)
    # groups: polygon p -> group 2p (odd groups stay empty)
    order = np.argsort(owner, kind="stable")
    simp, owner = simp[order], owner[order]
    ngroup = 2 * len(polys)
    ptr = np.searchsorted(2 * owner, np.arange(ngroup + 1))
    # query points: uniform inside a random triangle of each polygon
    nq = 400
    pick = rng.integers(len(simp), size=nq)
    w = rng.dirichlet(np.ones(3), size=nq)
    q = np.einsum("qk,qkd->qd", w, points[simp[pick]])
    group = 2 * owner[pick]
    got = locate_among(points, simp, ptr, group, q)
    assert got.dtype == np.int64 and got.shape == (nq,)
    assert np.all(owner[got] == owner[pick])
    b = barycentric(points, simp, got, q)
    assert b.min() >= -1e-12
    np.testing.assert_allclose(b.sum(1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("qk,qkd->qd", b, points[simp[got]]), q,
                               rtol=0, atol=1e-12)
    # generic points lie strictly inside one triangle: brute force over the group agrees
    for i in range(nq):
        rows = np.nonzero(owner == owner[pick[i]])[0]
        bb = barycentric(points, simp, rows, np.repeat(q[i:i + 1], len(rows), 0))
        assert got[i] == rows[np.argmax(bb.min(1))]
    # barycentric of the picked triangle is the weights used to build the point
    np.testing.assert_allclose(barycentric(points, simp, pick, q), w, atol=1e-9)

    none = np.full(5, -1)
    assert locate_among(points, simp, ptr, none, q[:5]).tolist() == [-1] * 5
    empty = np.array([1, 3, 2 * len(polys) - 1])
    assert locate_among(points, simp, ptr, empty, q[:3]).tolist() == [-1] * 3
    mixed = np.array([group[0], -1, 1, group[3]])
    out = locate_among(points, simp, ptr, mixed, q[:4])
    assert out[1] == -1 and out[2] == -1
    assert out[0] == got[0] and out[3] == got[3]


def test_locate_among_point_on_shared_edge_or_just_outside():
    """A query on a shared edge, or a hair outside the group's triangles, still gets a
    simplex of its group whose barycentrics are (nearly) all non-negative."""
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    simp = np.array([[0, 1, 2], [0, 2, 3]])
    ptr = np.array([0, 2])
    q = np.array([[0.5, 0.5], [0.3, -1e-14], [1.0 + 1e-14, 0.7], [0.2, 0.6]])
    got = locate_among(pts, simp, ptr, np.zeros(4, np.int64), q)
    assert got[1] == 0 and got[2] == 0 and got[3] == 1
    b = barycentric(pts, simp, got, q)
    assert b.min() >= -1e-12


def test_polygons_redone_alone_when_the_batched_qhull_fails(monkeypatch):
    """If the one batched qhull call fails, every polygon is triangulated on its own and
    the result is still each polygon's own Delaunay triangulation."""
    import usdskin_wrinkles.core.micro.convex_delaunay as cd

    points, ids, inner_ids, verts, offsets, inner, inner_owner = interior_case(11, 8)
    real = cd._qhull_local
    sizes = []

    def fail_batched(xy):
        sizes.append(len(xy))
        return None if len(xy) == len(verts) + len(inner) else real(xy)

    monkeypatch.setattr(cd, "_qhull_local", fail_batched)
    simp, owner, dropped = cd.triangulate_polygons_with_points(points, verts, offsets, inner,
                                                               inner_owner)
    assert len(sizes) == 1 + len(ids)          # the failed batch, then one call per polygon
    check_with_points(points, ids, inner_ids, simp, owner, dropped)


def test_duplicate_interior_point_is_dropped_cleanly():
    """A polygon whose interior points cannot be triangulated (a point given twice) is
    marked ``dropped`` and tiled by its sides alone (Delaunay); the others are unaffected."""
    points, ids, inner_ids, verts, offsets, inner, inner_owner = interior_case(12, 6)
    bad = 2
    twin = len(points)
    points = np.concatenate([points, points[inner_ids[bad][:1]]])
    inner = np.concatenate([inner, [twin]])
    inner_owner = np.concatenate([inner_owner, [bad]])
    simp, owner, dropped = triangulate_polygons_with_points(points, verts, offsets, inner,
                                                            inner_owner)
    assert dropped.tolist() == [p == bad for p in range(len(ids))]
    rows = by_polygon(owner, len(ids))
    check_tiling(points, ids[bad], simp[rows[bad]])
    check_delaunay(points, simp[rows[bad]], ids[bad])
    others = [p for p in range(len(ids)) if p != bad]
    check_with_points(points, [ids[p] for p in others], [inner_ids[p] for p in others],
                      simp[np.isin(owner, others)],
                      np.searchsorted(others, owner[np.isin(owner, others)]),
                      dropped[others])

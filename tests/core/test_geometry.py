"""The geometry kernel (core/geometry.py), the texel helpers (core/raster.py) and the
triangulated mesh (core/mesh.py): closed forms, brute force, and the one convention for
degenerate triangles."""

from __future__ import annotations

import numpy as np
import pytest

from usdskin_wrinkles.core import geometry as G
from usdskin_wrinkles.core import raster
from usdskin_wrinkles.core.mechanics.bulge import locate_samples
from usdskin_wrinkles.core.mesh import MeshData, triangulate, weld_by_position
from usdskin_wrinkles.core.micro.point_location import locate_among

RNG = np.random.default_rng(7)


def random_triangles(k: int, dim: int) -> np.ndarray:
    t = RNG.normal(size=(k, 3, dim))
    keep = ~G.degenerate_triangles(t)
    return t[keep]


@pytest.mark.parametrize("dim", [2, 3])
def test_barycentric_reproduces_the_weights_of_a_point(dim):
    t = random_triangles(200, dim)
    w = RNG.dirichlet([1, 1, 1], size=len(t)) * 1.6 - 0.2  # also outside, sum 1
    w /= w.sum(1, keepdims=True)
    p = np.einsum("kc,kcd->kd", w, t)
    if dim == 3:  # add an offset along the normal: the projection keeps the weights
        n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        p = p + 0.7 * n / np.linalg.norm(n, axis=1, keepdims=True)
    got = G.barycentric(p, t[:, 0], t[:, 1], t[:, 2])
    np.testing.assert_allclose(got, w, atol=1e-9)
    np.testing.assert_allclose(got.sum(1), 1.0, atol=1e-12)


def test_triangle_frames_agree_with_barycentric_and_mark_degenerate_triangles():
    rng = np.random.default_rng(3)
    t = rng.normal(size=(600, 3, 2))
    e1, e2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    shape = np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) / (e1 ** 2 + e2 ** 2).sum(1)
    t = t[shape > 0.05][:300]  # well conditioned, so the two forms agree to 1e-9
    t[7] = [[0.0, 0.0], [1.0, 1.0], [3.0, 3.0]]  # collinear
    ids = rng.integers(0, len(t), 2000)
    p = rng.normal(size=(2000, 2))
    fr = G.TriangleFrames(t[:, 0], t[:, 1], t[:, 2])
    got = fr.barycentric(p, ids)
    want = G.barycentric(p, t[ids, 0], t[ids, 1], t[ids, 2])
    ok = ids != 7
    np.testing.assert_allclose(got[ok], want[ok], rtol=1e-9, atol=1e-9)
    assert np.isnan(got[~ok]).all() and np.isnan(want[~ok]).all()
    assert fr.bad.tolist() == G.degenerate_triangles(t).tolist()
    # the signed-area form, term by term (the rasteriser's formula)
    e1, e2, d = t[ids, 1] - t[ids, 0], t[ids, 2] - t[ids, 0], p - t[ids, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        l1 = (d[:, 0] * e2[:, 1] - d[:, 1] * e2[:, 0]) / det
    assert np.array_equal(got[ok, 1], l1[ok])
    with pytest.raises(ValueError, match=r"\(T, 2\)"):
        G.TriangleFrames(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)))


def test_barycentric_broadcasts_one_triangle_over_many_points():
    a, b, c = np.array([0.0, 0.0]), np.array([2.0, 0.0]), np.array([0.0, 4.0])
    p = np.array([[0.5, 1.0], [2.0, 0.0], [-1.0, -1.0]])
    np.testing.assert_allclose(G.barycentric(p, a, b, c),
                               [[0.5, 0.25, 0.25], [0, 1, 0], [1.75, -0.5, -0.25]], atol=1e-15)


def test_degenerate_triangles_are_scale_free():
    base = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    for s in (1e-9, 1.0, 1e9):  # well shaped at any size
        assert not G.degenerate_triangles(base * s)
    collinear = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])
    point = np.zeros((3, 3))
    sliver = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 1e-13]])   # 2·area = 1e-13 < 1e-12
    thin = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 1e-11]])     # 2·area = 1e-11: kept
    nan = np.array([[0.0, 0.0], [1.0, 0.0], [np.nan, 1.0]])
    got = [bool(G.degenerate_triangles(t)) for t in (collinear, point, sliver, thin, nan)]
    assert got == [True, True, True, False, True]
    assert G.degenerate_triangles(np.stack([base, collinear])).tolist() == [False, True]


def test_degenerate_convention_barycentric_is_nan_jacobian_and_inverse_zero():
    tri2 = np.array([[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]],     # collinear
                     [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]])    # fine
    b = G.barycentric(np.array([0.5, 0.5]), tri2[:, 0], tri2[:, 1], tri2[:, 2])
    assert np.isnan(b[0]).all() and np.allclose(b[1], [0.0, 0.5, 0.5])
    # 3D: the same rule (a collapsed triangle)
    tri3 = np.zeros((3, 3))
    assert np.isnan(G.barycentric(np.ones(3), tri3[0], tri3[1], tri3[2])).all()
    # Jacobian of a face with degenerate UVs: zero and invalid
    xyz = np.array([[[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]] * 2)
    jac, valid = G.uv_jacobians(tri2, xyz)
    assert valid.tolist() == [False, True]
    assert np.all(jac[0] == 0) and np.allclose(jac[1], [[1, 0], [0, 1], [0, 0]])
    # non-finite positions: invalid too
    bad = xyz.copy()
    bad[1, 2, 0] = np.inf
    assert G.uv_jacobians(tri2, bad)[1].tolist() == [False, False]
    # the inverse of a singular matrix, and the solve: zeros, invalid
    inv, ok = G.inverse_2x2(np.array([[[1.0, 2.0], [2.0, 4.0]], [[2.0, 0.0], [0.0, 4.0]]]))
    assert ok.tolist() == [False, True]
    assert np.all(inv[0] == 0) and np.allclose(inv[1], [[0.5, 0], [0, 0.25]])
    x, ok = G.solve_2x2(np.array([[1.0, 2.0], [2.0, 4.0]]), np.array([1.0, 1.0]))
    assert not ok and np.all(x == 0)


def test_inverse_and_solve_match_closed_forms_and_respect_a_given_mask():
    m = RNG.normal(size=(100, 2, 2)) + 3 * np.eye(2)
    inv, ok = G.inverse_2x2(m)
    assert ok.all()
    np.testing.assert_allclose(inv @ m, np.broadcast_to(np.eye(2), m.shape), atol=1e-12)
    rhs = RNG.normal(size=(100, 2))
    x, ok = G.solve_2x2(m, rhs)
    np.testing.assert_allclose(np.einsum("kij,kj->ki", m, x), rhs, atol=1e-12)
    mask = np.arange(100) % 2 == 0
    inv2, ok2 = G.inverse_2x2(m, mask)
    assert (ok2 == mask).all() and np.all(inv2[~mask] == 0)
    assert np.array_equal(inv2[mask], inv[mask])


def test_uv_jacobian_of_an_affine_map_is_its_matrix():
    a = RNG.normal(size=(3, 2))
    uv = RNG.uniform(size=(50, 3, 2))
    xyz = uv @ a.T + np.array([1.0, 2.0, 3.0])
    jac, valid = G.uv_jacobians(uv, xyz)
    assert valid.all()
    np.testing.assert_allclose(jac, np.broadcast_to(a, jac.shape), atol=1e-8)


def test_closest_point_on_triangles_regions_and_a_collapsed_triangle():
    a, b, c = np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0])
    p = np.array([[0.2, 0.2, 1.0],      # face
                  [-1.0, -1.0, 0.0],    # vertex a
                  [0.5, -2.0, 0.5],     # edge ab
                  [1.0, 1.0, 0.0]])     # edge bc
    k = len(p)
    cp, bary = G.closest_point_on_triangles(p, *(np.broadcast_to(v, (k, 3)) for v in (a, b, c)))
    np.testing.assert_allclose(cp, [[0.2, 0.2, 0], [0, 0, 0], [0.5, 0, 0], [0.5, 0.5, 0]],
                               atol=1e-15)
    assert np.all(bary >= 0) and np.allclose(bary.sum(1), 1.0)
    # collapsed onto a segment: the closest point of the segment, finite barycentrics
    seg = [np.array([[0.0, 0, 0]]), np.array([[1.0, 0, 0]]), np.array([[2.0, 0, 0]])]
    cp, bary = G.closest_point_on_triangles(np.array([[0.5, 1.0, 0.0]]), *seg)
    np.testing.assert_allclose(cp, [[0.5, 0, 0]], atol=1e-15)
    assert np.all(np.isfinite(bary))


def test_closest_point_on_mesh_equals_brute_force():
    n = 6
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    pts = np.stack([x.ravel(), y.ravel(), 0.3 * np.sin(4 * x.ravel()) * y.ravel()], 1)
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    v0 = (i * n + j).ravel()
    tris = np.concatenate([np.stack([v0, v0 + 1, v0 + n + 1], 1),
                           np.stack([v0, v0 + n + 1, v0 + n], 1)])
    q = RNG.uniform(-0.3, 1.3, size=(40, 3))
    cp, face, bary, dist = G.closest_point_on_mesh(q, pts, tris)
    t = pts[tris]
    qq = np.repeat(q, len(tris), 0)
    all_cp, _ = G.closest_point_on_triangles(qq, *(np.tile(t[:, k], (len(q), 1)) for k in range(3)))
    brute = np.linalg.norm(all_cp - qq, axis=1).reshape(len(q), len(tris)).min(1)
    np.testing.assert_allclose(dist, brute, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nk,nkd->nd", bary, t[face]), cp, atol=1e-12)


def test_point_location_never_picks_a_degenerate_candidate():
    pts = np.array([[0.0, 0], [2, 0], [1, 1], [4, 4]])
    simp = np.array([[0, 2, 3], [0, 1, 2]])  # the first one is collinear
    q = np.array([[1.0, 0.3], [1.0, 0.0]])   # inside, and on an edge of the second
    got = locate_among(pts, simp, np.array([0, 2]), np.array([0, 0]), q)
    assert got.tolist() == [1, 1]
    face, bary = locate_samples(q, pts[simp])
    assert face.tolist() == [1, 1] and np.isfinite(bary).all()


# ------------------------------------------------------------------------ raster

def test_hull_texels_cover_exactly_the_texels_inside_a_triangle():
    tri = np.array([[1.2, 0.7], [13.9, 4.1], [5.3, 11.6]])
    corners = np.concatenate([tri, tri[2:3]])[None]
    got = set()
    for q, r, c in raster.hull_texels(corners, (16, 16), 1000):
        assert np.all(q == 0)
        got |= set(zip(r.tolist(), c.tolist(), strict=True))
    rr, cc = np.mgrid[0:16, 0:16]
    centre = np.stack([cc.ravel() + 0.5, rr.ravel() + 0.5], 1)
    inside = G.barycentric(centre, *tri).min(1) >= 0
    want = set(zip(rr.ravel()[inside].tolist(), cc.ravel()[inside].tolist(), strict=True))
    assert want == got


def test_padding_source_is_the_nearest_inside_texel_and_matches_dilate():
    mask = np.zeros((7, 9), bool)
    mask[1:3, 1:3] = True
    mask[5, 7] = True
    img = RNG.uniform(size=(7, 9)).astype(np.float32)
    src = raster.padding_source(mask)
    assert np.array_equal(src[mask.ravel()], np.flatnonzero(mask))   # inside: itself
    assert mask.ravel()[src].all()
    rr, cc = np.divmod(np.arange(mask.size), 9)
    ins = np.flatnonzero(mask)
    d_all = np.hypot(rr[:, None] - rr[ins][None], cc[:, None] - cc[ins][None]).min(1)
    d_src = np.hypot(rr - rr[src], cc - cc[src])
    np.testing.assert_allclose(d_src, d_all)
    assert np.array_equal(img.ravel()[src].reshape(7, 9), raster.dilate(img, mask))
    full = np.ones((3, 3), bool)
    assert np.array_equal(raster.padding_source(full), np.arange(9))
    assert np.array_equal(raster.padding_source(~full), np.arange(9))


# ------------------------------------------------------------ core/mesh.py (no USD)

def test_fan_triangulation_of_quads_and_ngons():
    counts = np.array([3, 4, 5])
    idx = np.arange(12)
    tris, tri_face, corner = triangulate(counts, idx)
    assert tris.shape == (1 + 2 + 3, 3)
    assert tri_face.tolist() == [0, 1, 1, 2, 2, 2]
    assert tris[3].tolist() == [7, 8, 9] and tris[5].tolist() == [7, 10, 11]
    assert np.array_equal(idx[corner], tris)


def test_seam_vertices_are_welded():
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 0], [2, 0, 0], [0, 0, 1e-9]], float)
    rep = weld_by_position(pts, tolerance=1e-6)
    assert rep.tolist() == [0, 1, 1, 3, 0]


def _polygons() -> tuple[MeshData, np.ndarray]:
    """A triangle, a quad and a pentagon (fan-triangulated: 1 + 2 + 3 triangles), and
    the face-varying UVs ``(12, 2)`` its per-corner UVs come from."""
    counts = np.array([3, 4, 5])
    idx = np.arange(12)
    tris, tri_face, corner = triangulate(counts, idx)
    uv_fv = RNG.random((12, 2))
    return MeshData(path="/P", name="P", points=RNG.random((12, 3)), face_counts=counts,
                    face_indices=idx, tris=tris, tri_face=tri_face, tri_corner=corner,
                    uv=uv_fv[corner], weld=np.arange(12)), uv_fv


def test_face_varying_uv_inverts_the_per_corner_uvs():
    md, uv_fv = _polygons()
    assert np.array_equal(md.face_varying_uv(), uv_fv)


def test_largest_triangle_of_every_polygon_is_the_brute_force_argmax():
    md, _ = _polygons()
    area = RNG.random(len(md.tris))
    got = md.largest_triangle(area)
    for f in range(md.n_faces):
        mine = np.flatnonzero(md.tri_face == f)
        assert got[f] == mine[np.argmax(area[mine])]


def test_tri_to_face_falls_back_to_the_plain_mean_without_weights():
    md, _ = _polygons()
    vals = RNG.random((len(md.tris), 2))
    w = np.array([2.0, 0.0, 0.0, 1.0, 1.0, 2.0])  # the quad's triangles weigh nothing
    out = md.tri_to_face(vals, w)
    assert np.allclose(out[0], vals[0])
    assert np.allclose(out[1], vals[1:3].mean(0))
    assert np.allclose(out[2], (vals[3] + vals[4] + 2 * vals[5]) / 4.0)

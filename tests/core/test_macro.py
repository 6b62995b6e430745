"""Macro structure (paper 3.1.2, eq. 4): curve fitting, projection, bulge bands."""

from __future__ import annotations

import numpy as np
import pytest
from fixtures_meshes import cylinder
from scipy.spatial import ConvexHull

from usdskin_wrinkles.core import geometry as G
from usdskin_wrinkles.core import macro as M
from usdskin_wrinkles.core import micro
from usdskin_wrinkles.core import texspace as T
from usdskin_wrinkles.core.macro import bands

# Closed forms of the shape functions S(x) on [-1, 1], written out here independently
# of the module (docs/macro.md, paper Fig. 9).
_SIG = 1.0 / 3.0
_E1 = np.exp(-1.0 / (2 * _SIG**2))
CLOSED = {
    "cosine": lambda x: 0.5 * (1 + np.cos(np.pi * x)),
    "gaussian": lambda x: (np.exp(-x**2 / (2 * _SIG**2)) - _E1) / (1 - _E1),
    "parabolic": lambda x: 1 - x**2,
    "triangle": lambda x: 1 - np.abs(x),
    "box": lambda x: np.ones_like(x),
}


def closed_profile(name: str, v: np.ndarray, height: float, depth: float,
                   furrow_width: float = 0.5) -> np.ndarray:
    a = np.abs(v)
    if name == "crease":  # one buckled wavelength: -k (1 - v²)² (1 - 7 v²), k = √154/32
        bulge = np.where(a < 1, -(154 ** 0.5 / 32) * (1 - a * a) ** 2 * (1 - 7 * a * a), 0.0)
    else:
        bulge = np.where(a < 1, CLOSED[name](2 * a - 1), 0.0)
    if name == "box":
        bulge = np.where((a > 0) & (a < 1), 1.0, 0.0)
    furrow = np.where(a < furrow_width, 0.5 * (1 + np.cos(np.pi * a / furrow_width)), 0.0)
    return height * bulge - depth * furrow


def seg_distance(pts: np.ndarray, poly: np.ndarray, cutoff: float = 40.0) -> np.ndarray:
    """Distance from points (N,2) to a polyline (M,2): exact (brute force) where it is
    below ``cutoff``, elsewhere a lower bound that is itself above ``cutoff``."""
    from scipy.spatial import cKDTree

    a, b = poly[:-1], poly[1:]
    half = 0.5 * np.linalg.norm(b - a, axis=1).max()
    d0, _ = cKDTree(0.5 * (a + b)).query(pts)
    out = d0 - half  # every segment point is within `half` of its midpoint
    near = np.nonzero(out <= cutoff)[0]
    ab = b - a
    for c in range(0, len(near), 1024):
        p = pts[near[c:c + 1024]][:, None]
        t = np.clip(np.sum((p - a) * ab, -1) / np.maximum(np.sum(ab * ab, -1), 1e-300), 0, 1)
        out[near[c:c + 1024]] = np.min(np.linalg.norm(p - (a + t[..., None] * ab), axis=-1),
                                       axis=1)
    return out


def texel_centres(shape: tuple[int, int]) -> np.ndarray:
    yy, xx = np.mgrid[0 : shape[0], 0 : shape[1]]
    return np.stack([xx.ravel() + 0.5, yy.ravel() + 0.5], axis=1)


# ----------------------------------------------------------------------------- fitting

CTRL2 = np.array([[20.0, 100.0], [60.0, 40.0], [110.0, 130.0], [160.0, 70.0], [220.0, 110.0]])
CTRL3 = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 0.5], [3.0, 1.0, -0.5], [4.0, 3.0, 1.0]])


@pytest.mark.parametrize("degree", [1, 2, 3, 5, 9])
@pytest.mark.parametrize("ctrl", [CTRL2, CTRL3], ids=["2d", "3d"])
def test_interpolating_spline_passes_through_control_points(ctrl, degree):
    spline = M.fit_bspline(ctrl, "interpolate", degree)
    d = np.linalg.norm(np.diff(ctrl, axis=0), axis=1)
    u = np.concatenate([[0], np.cumsum(d)]) / d.sum()  # chord length
    np.testing.assert_allclose(spline(u), ctrl, atol=1e-9)
    poly = M.fit_curve(ctrl, "interpolate", degree, n_samples=500)
    # the dense polyline passes within a hair of every control point
    for c in ctrl:
        assert np.min(np.linalg.norm(poly - c, axis=1)) < 0.02 * d.max()


@pytest.mark.parametrize("degree", [1, 2, 3, 4])
def test_approximating_spline_stays_in_control_hull(degree):
    spline = M.fit_bspline(CTRL2, "approximate", degree)
    pts = spline(np.linspace(0, 1, 2000))
    hull = ConvexHull(CTRL2)
    # A x + b <= 0 inside the hull
    viol = pts @ hull.equations[:, :2].T + hull.equations[:, 2]
    assert viol.max() <= 1e-9
    np.testing.assert_allclose(pts[0], CTRL2[0], atol=1e-9)
    np.testing.assert_allclose(pts[-1], CTRL2[-1], atol=1e-9)
    if degree > 1:  # a real approximation: it does not go through the inner points
        assert np.min(np.linalg.norm(pts - CTRL2[2], axis=1)) > 1.0


def test_degree_is_clamped_to_point_count():
    two = np.array([[0.0, 0.0], [10.0, 5.0]])
    poly = M.fit_curve(two, "interpolate", 3, n_samples=11)
    np.testing.assert_allclose(poly, np.linspace(two[0], two[1], 11), atol=1e-12)


def test_sample_polyline_about_one_per_texel():
    poly = M.fit_curve(CTRL2, "interpolate", 3, spacing=1.0)
    d = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    assert d.max() <= 1.0 + 1e-6 and d.min() > 0.8
    np.testing.assert_allclose(poly[[0, -1]], CTRL2[[0, -1]], atol=1e-9)


def test_deviation_is_smooth_seeded_and_of_given_amplitude():
    base = M.sample_polyline(np.array([[10.0, 50.0], [200.0, 50.0]]))
    a = M.add_deviation(base, 3.0, seed=7)
    b = M.add_deviation(base, 3.0, seed=7)
    c = M.add_deviation(base, 3.0, seed=8)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    off = a[:, 1] - 50.0
    assert np.max(np.abs(off)) == pytest.approx(3.0)
    np.testing.assert_allclose(a[[0, -1]], base[[0, -1]], atol=1e-9)  # ends pinned
    np.testing.assert_allclose(a[:, 0], base[:, 0], atol=1e-9)  # along the normal only
    assert np.max(np.abs(np.diff(off, 2))) < 0.05  # smooth: tiny second differences


# -------------------------------------------------------------------------- projection



def test_projection_lands_on_known_uv():
    pts, tris, tri_uv = cylinder()
    rng = np.random.default_rng(0)
    f = rng.integers(0, len(tris), 40)
    w = rng.dirichlet([1, 1, 1], 40)
    on = np.einsum("nk,nkd->nd", w, pts[tris[f]])
    normal = np.c_[on[:, 0], on[:, 1], np.zeros(40)]
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    query = on + 0.004 * normal  # slightly off the surface, along the outward normal
    uv, face, dist = M.project_to_surface(query, pts, tris, tri_uv)
    expect = np.einsum("nk,nkd->nd", w, tri_uv[f])
    np.testing.assert_allclose(uv, expect, atol=2e-3)
    assert np.all(dist < 0.01)


def test_projection_of_plane_points_is_exact():
    # plane z=0, 4x2 units, UV = (x/4, y/2): closest point is the vertical foot.
    xs, ys = np.meshgrid(np.linspace(0, 4, 9), np.linspace(0, 2, 5))
    pts = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], 1)
    cols = 9
    i, j = np.meshgrid(np.arange(4), np.arange(8), indexing="ij")
    v0 = (i * cols + j).ravel()
    tris = np.concatenate([np.stack([v0, v0 + 1, v0 + cols + 1], 1),
                           np.stack([v0, v0 + cols + 1, v0 + cols], 1)])
    tri_uv = pts[tris][..., :2] / np.array([4.0, 2.0])
    q = np.array([[0.3, 0.7, 0.01], [3.9, 1.95, -0.02], [2.0, 1.0, 0.0]])
    uv, _, dist = M.project_to_surface(q, pts, tris, tri_uv)
    np.testing.assert_allclose(uv, q[:, :2] / [4.0, 2.0], atol=1e-12)
    np.testing.assert_allclose(dist, np.abs(q[:, 2]), atol=1e-12)


def test_points_far_from_surface_raise_with_tolerance():
    pts, tris, tri_uv = cylinder()
    far = np.array([[0.0, 0.0, 1.5]])  # on the axis: 1 unit from the surface
    with pytest.raises(ValueError,
                       match=r"point 0 is 0\.99\d* from the surface.*tolerance 0\.0412"):
        M.project_to_surface(far, pts, tris, tri_uv)
    # the tolerance is a parameter
    uv, _, d = M.project_to_surface(far, pts, tris, tri_uv, tolerance=1.01)
    assert d[0] == pytest.approx(1.0, abs=0.02)
    assert M.default_tolerance(pts) == pytest.approx(0.01 * np.sqrt(4 + 4 + 9))


def test_planar_and_cylindrical_projection():
    pts, tris, _ = cylinder(n_around=16, n_up=3, radius=2.0, height=5.0)
    st = M.cylindrical_projection(pts[:-1], "z")  # drop nothing important
    ang = np.mod(np.arctan2(pts[:-1, 1], pts[:-1, 0]), 2 * np.pi)
    np.testing.assert_allclose(st[:, 0], ang / (2 * np.pi), atol=1e-12)
    np.testing.assert_allclose(st[:, 1], pts[:-1, 2] / 5.0, atol=1e-12)
    fv = M.cylindrical_projection(pts, "z", faces=tris)
    assert fv.shape == (len(tris), 3, 2)
    assert fv.min() >= 0 and fv.max() <= 1
    assert np.all(np.ptp(fv[..., 0], axis=1) < 0.5)  # no face wraps the seam
    pl = M.planar_projection(pts, "z")
    assert pl.min() == 0 and pl.max() == pytest.approx(1.0)
    np.testing.assert_allclose(pl, (pts[:, :2] + 2) / 4.0, atol=1e-12)


# ------------------------------------------------------------------------ eq. 4 bands

def test_inverse_bilinear_solves_eq4():
    rng = np.random.default_rng(3)
    k = 500
    e00 = rng.normal(size=(k, 2))
    e10 = e00 + [4, 0] + rng.normal(scale=0.5, size=(k, 2))
    e01 = e00 + [0, 3] + rng.normal(scale=0.5, size=(k, 2))
    e11 = e00 + [4, 3] + rng.normal(scale=0.5, size=(k, 2))
    u, v = rng.uniform(size=k), rng.uniform(size=k)
    p = ((1 - u) * (1 - v))[:, None] * e00 + ((1 - u) * v)[:, None] * e01 \
        + (u * (1 - v))[:, None] * e10 + (u * v)[:, None] * e11
    uu, vv = bands._inverse_bilinear(p, e00, e01, e10, e11)
    np.testing.assert_allclose(uu, u, atol=1e-9)
    np.testing.assert_allclose(vv, v, atol=1e-9)


STRAIGHT = M.sample_polyline(np.array([[8.0, 64.0], [248.0, 64.0]]))


@pytest.mark.parametrize("name", M.PROFILES)
def test_profile_across_band_follows_closed_form(name):
    shape = (128, 256)
    w = 20.0
    h = M.macro_height(shape, [M.MacroCurve(STRAIGHT, w, depth=0.02, heights=0.05,
                                            profile=name)])
    col = h[:, 128].astype(np.float64)
    v = (np.arange(128) + 0.5 - 64.0) / w
    expect = closed_profile(name, v, 0.05, 0.02)
    assert np.max(np.abs(col - expect)) <= 0.05 * 0.07  # 5 % of the full range
    assert np.all(col[np.abs(v) > 1] == 0.0)


@pytest.mark.parametrize("name", M.PROFILES)
def test_bulge_profile_function_matches_closed_form(name):
    v = np.linspace(-1.2, 1.2, 241)
    expect = closed_profile(name, v, 1.0, 0.0)
    got = M.bulge_profile(name, v)
    if name == "box":  # the box is discontinuous at v = 0 and |v| = 1
        keep = (np.abs(v) > 1e-9) & (np.abs(np.abs(v) - 1) > 1e-9)
        np.testing.assert_allclose(got[keep], expect[keep], atol=1e-12)
    else:
        np.testing.assert_allclose(got, expect, atol=1e-12)
    assert np.all(got[np.abs(v) > 1] == 0)


def arc_polyline(r: float = 60.0, c=(128.0, 128.0), a0: float = 0.2, a1: float = 2.6):
    a = np.linspace(a0, a1, 400)
    return M.sample_polyline(np.c_[c[0] + r * np.cos(a), c[1] + r * np.sin(a)])


def test_outside_band_is_exactly_zero():
    shape = (256, 256)
    poly = M.add_deviation(arc_polyline(), 2.0, seed=1)
    w = 14.0
    h = M.macro_height(shape, [M.MacroCurve(poly, w, depth=0.01, heights=0.04,
                                            profile="box")])
    d = seg_distance(texel_centres(shape), poly).reshape(shape)
    assert np.all(h[d > w] == 0.0)
    # and the band is really there: texels well inside it, away from the (tapered)
    # ends, are non-zero
    c = texel_centres(shape)
    far_from_ends = np.minimum(np.linalg.norm(c - poly[0], axis=1),
                               np.linalg.norm(c - poly[-1], axis=1)).reshape(shape) > 2 * w
    inner = (d < 0.9 * w) & far_from_ends
    assert np.count_nonzero(h[inner]) == np.count_nonzero(inner) > 1000


def test_doubling_band_size_doubles_width_on_uniform_uv_scale():
    # plane 10 x 10 scene units, UVs = xy/10: uniform UV scale, 25.6 px per unit.
    pts = np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0]], float)
    tris = np.array([[0, 1, 2], [0, 2, 3]])
    tri_uv = pts[tris][..., :2] / 10.0
    res = 256
    jac, _ = G.uv_jacobians(tri_uv, pts[tris])
    pj = T.pixel_jacobians(jac, res)
    isl = T.uv_islands(tri_uv, tris)
    samples = M.fit_curve(np.array([[1.0, 5.0, 0.0], [9.0, 5.3, 0.0]]), "interpolate", 3,
                          n_samples=600)
    widths = []
    for band in (0.5, 1.0):
        (run,) = T.curve_runs(samples, pts, tris, tri_uv, isl, res)
        hw = run.half_width_px(band, pj)
        np.testing.assert_allclose(hw, band * res / 10.0, rtol=1e-3)
        h = M.macro_height((res, res), [run.to_macro_curve(hw, 0.0, 0.05, "box")])
        widths.append(np.count_nonzero(h[:, res // 2]))
    assert widths[0] == pytest.approx(2 * 12.8, abs=1)
    assert widths[1] == pytest.approx(2 * widths[0], abs=2)


def test_band_ends_taper():
    h = M.macro_height((128, 256), [M.MacroCurve(STRAIGHT, 10.0, heights=1.0)])
    crest_row = 64 - 5  # |v| = 0.5 at y = 59 (texel centre 59.5 -> v = -0.45)
    row = h[crest_row]
    assert row[8] < 0.02 and row[247] < 0.02
    assert row[128] > 0.9
    assert np.all(np.diff(row[8:18]) >= 0)  # rises monotonically from the start


def test_per_sample_heights_follow_the_curve():
    m = len(STRAIGHT)
    heights = np.linspace(0.0, 1.0, m)
    bands = M.MacroBands((128, 256), [M.MacroCurve(STRAIGHT, 10.0, heights=0.5,
                                                   taper_start=False, taper_end=False)])
    static = bands.height()
    dyn = bands.height([heights])
    # crest row: |v| close to 0.5 gives bulge_profile close to 1
    v = (59.5 - 64.0) / 10.0
    s = CLOSED["cosine"](2 * abs(v) - 1)
    x = np.arange(256) + 0.5
    inside = (x > 10) & (x < 246)
    frac = (x - 8.0) / 240.0
    np.testing.assert_allclose(dyn[59, inside], s * frac[inside], atol=2e-3)
    np.testing.assert_allclose(static[59, inside], s * 0.5, atol=1e-6)


def test_crossing_curves_do_not_spike():
    shape = (256, 256)
    a = M.sample_polyline(np.array([[20.0, 128.0], [236.0, 128.0]]))
    b = M.sample_polyline(np.array([[128.0, 20.0], [140.0, 236.0]]))
    ca = M.MacroCurve(a, 16.0, depth=0.01, heights=0.05, profile="parabolic")
    cb = M.MacroCurve(b, 16.0, depth=0.01, heights=0.05, profile="parabolic")
    ha = M.macro_height(shape, [ca])
    hb = M.macro_height(shape, [cb])
    hab = M.macro_height(shape, [ca, cb])
    assert np.all(hab <= np.maximum(ha, hb) + 1e-7)
    assert hab.max() <= 0.05 + 1e-7
    assert hab.min() >= -0.01 - 1e-7
    both = (ha > 0.02) & (hb > 0.02)
    assert both.any() and np.all(hab[both] < (ha + hb)[both])


@pytest.mark.slow
def test_sharp_bend_gives_finite_bounded_height():
    poly = M.sample_polyline(np.array([[30.0, 200.0], [128.0, 40.0], [226.0, 200.0]]))
    h = M.macro_height((256, 256), [M.MacroCurve(poly, 25.0, depth=0.02, heights=0.05)])
    assert np.all(np.isfinite(h))
    assert h.max() <= 0.05 + 1e-7 and h.min() >= -0.02 - 1e-7
    d = seg_distance(texel_centres((256, 256)), poly).reshape(256, 256)
    assert np.all(h[d > 25.0] == 0.0)


# ------------------------------------------------------------------------- bad input

def test_curve_with_fewer_than_two_points_raises():
    with pytest.raises(ValueError, match="at least 2 points"):
        M.fit_curve(np.array([[1.0, 2.0]]), "interpolate", 3)
    with pytest.raises(ValueError, match="at least 2 points"):
        M.band_coordinates(np.array([[1.0, 2.0]]), 3.0, (16, 16))
    with pytest.raises(ValueError, match="at least 2 distinct points"):
        M.fit_curve(np.array([[1.0, 2.0], [1.0, 2.0]]), "approximate", 3)


@pytest.mark.parametrize("band", [0.0, -1.0])
def test_band_size_not_positive_raises(band):
    with pytest.raises(ValueError, match="bandSize must be > 0"):
        M.band_coordinates(STRAIGHT, band, (32, 32))
    run = T.CurveRun(tile=1001, island=0, polyline_px=STRAIGHT,
                     sample_index=np.arange(len(STRAIGHT)), face=np.zeros(len(STRAIGHT), int),
                     taper_start=True, taper_end=True)
    with pytest.raises(ValueError, match="bandSize must be > 0"):
        run.half_width_px(band, np.ones((1, 3, 2)))


def test_unknown_shape_and_bad_fit_raise():
    with pytest.raises(ValueError, match="unknown bulge shape 'wavy'"):
        M.bulge_profile("wavy", np.zeros(3))
    with pytest.raises(ValueError, match="fit must be"):
        M.fit_bspline(CTRL2, "guess", 3)
    with pytest.raises(ValueError, match="heights must be finite and >= 0"):
        M.macro_height((32, 32), [M.MacroCurve(STRAIGHT, 3.0, heights=-1.0)])


# ------------------------------------------------- macro lines as micro furrows (Fig. 7)

MACRO_CTRL = np.array([[10.0, 100.0], [80.0, 60.0], [150.0, 140.0], [246.0, 90.0]])


def _constraint_lines():
    a = M.fit_curve(MACRO_CTRL, "interpolate", 3, spacing=12.0)
    b = M.fit_curve(np.array([[120.0, 10.0], [100.0, 128.0], [140.0, 246.0]]),
                    "approximate", 2, spacing=12.0)
    return [a, b]


def test_every_macro_segment_is_an_edge_of_the_micro_triangulation():
    lines = _constraint_lines()
    params = micro.MicroParams(levels=2, cell_size=24.0, ridge_height=1.0, seed=3)
    for tri in micro.furrow_triangulations((256, 256), params, constraints=lines):
        edges = {tuple(e) for e in tri.edges().tolist()}
        pts = tri.points
        tree_d = np.linalg.norm
        for line in lines:
            for a, b in zip(line[:-1], line[1:], strict=True):
                # triangulation vertices on the segment (its ends, crossings, splits)
                ab = b - a
                t = (pts - a) @ ab / (ab @ ab)
                foot = a + np.clip(t, 0, 1)[:, None] * ab
                on = np.nonzero((tree_d(pts - foot, axis=1) < 1e-6)
                                & (t > -1e-9) & (t < 1 + 1e-9))[0]
                on = on[np.argsort(t[on])]
                assert len(on) >= 2, f"level {tri.level}: segment end points missing"
                np.testing.assert_allclose(pts[on[0]], a, atol=1e-6)
                np.testing.assert_allclose(pts[on[-1]], b, atol=1e-6)
                for i, j in zip(on[:-1], on[1:], strict=True):
                    assert (min(i, j), max(i, j)) in edges, \
                        f"level {tri.level}: segment {a}->{b} is not an edge"


def test_along_a_macro_line_the_micro_height_is_minimal():
    from scipy.ndimage import map_coordinates

    lines = _constraint_lines()
    params = micro.MicroParams(levels=2, cell_size=24.0, ridge_height=1.0, seed=3)
    h = micro.micro_height((256, 256), params, constraints=lines)
    for line in lines:
        dense = M.sample_polyline(line, 0.5)[4:-4]
        n = M.polyline_normals(dense)

        def at(p):
            return map_coordinates(h, [p[:, 1] - 0.5, p[:, 0] - 0.5], order=1)

        on = at(dense)
        side = np.minimum(at(dense + 3 * n), at(dense - 3 * n))
        # the line is a furrow: lower than both sides (except where other furrows meet it)
        assert np.mean(on <= side) > 0.8
        # the mean profile across the line has its minimum on the line
        profile = [at(dense + k * n).mean() for k in range(-5, 6)]
        assert int(np.argmin(profile)) == 5
        assert profile[5] < 0.35 * h.mean()
    # with the macro furrow on top, the line is the lowest place of the combined height
    total = h + M.macro_height((256, 256), [M.MacroCurve(M.sample_polyline(lines[0]), 10.0,
                                                         depth=0.5, heights=0.3)])
    d = seg_distance(texel_centres((256, 256)), lines[0]).reshape(256, 256)
    c = texel_centres((256, 256))
    away = (np.minimum(np.linalg.norm(c - lines[0][0], axis=1),
                       np.linalg.norm(c - lines[0][-1], axis=1)) > 25).reshape(256, 256)
    band = (d < 10.0) & away
    assert total[band & (d < 0.75)].mean() < np.percentile(total[band], 10)
    lowest = np.argmin(np.where(band, total, np.inf))
    assert d.ravel()[lowest] < 1.5


def _fig8_uv(p, e00, e01, e10, e11):
    """The paper's Fig. 8 construction for one point: lines through P along S and T
    meet the quad's edges at Ps1, Ps2, Pt1, Pt2, whose (u, v) follow linearly along
    the edges; (u, v) of P is where the chords Ps1Ps2 and Pt1Pt2 cross in uv space."""
    edges = [(e00, e10, lambda a: (a, 0.0)), (e01, e11, lambda a: (a, 1.0)),
             (e00, e01, lambda a: (0.0, a)), (e10, e11, lambda a: (1.0, a))]

    def hits(axis):
        out = []
        for a, b, uv in edges:
            if abs(b[axis] - a[axis]) < 1e-12:
                continue
            t = (p[axis] - a[axis]) / (b[axis] - a[axis])
            if -1e-12 <= t <= 1 + 1e-12:
                out.append(np.array(uv(t)))
        return out[0], out[1]

    s1, s2 = hits(1)  # the S line (constant T, i.e. constant y) meets two edges
    t1, t2 = hits(0)  # the T line (constant x)
    # intersect s1 + a (s2 - s1) = t1 + b (t2 - t1) in uv space
    mat = np.column_stack([s2 - s1, t1 - t2])
    a, _ = np.linalg.solve(mat, t1 - s1)
    return s1 + a * (s2 - s1)


def test_closed_form_equals_fig8_construction_on_parallelograms():
    rng = np.random.default_rng(5)
    for _ in range(50):
        e00 = rng.normal(size=2)
        du = np.array([3.0, 0.0]) + rng.normal(scale=0.8, size=2)
        dv = np.array([0.0, 2.0]) + rng.normal(scale=0.8, size=2)
        e10, e01, e11 = e00 + du, e00 + dv, e00 + du + dv
        u, v = rng.uniform(0.05, 0.95, 2)
        p = e00 + u * du + v * dv
        fig8 = _fig8_uv(p, e00, e01, e10, e11)
        uu, vv = bands._inverse_bilinear(p[None], e00[None], e01[None], e10[None], e11[None])
        np.testing.assert_allclose(fig8, [u, v], atol=1e-9)
        np.testing.assert_allclose([uu[0], vv[0]], [u, v], atol=1e-9)


def test_constraint_polyline_lies_on_the_band_polyline():
    dense = M.fit_curve(MACRO_CTRL, "interpolate", 3, spacing=1.0)
    coarse = M.constraint_polyline(dense, 24.0)
    assert np.linalg.norm(np.diff(coarse, axis=0), axis=1).max() <= 12.0 + 1e-9
    assert seg_distance(coarse, dense).max() < 1e-9
    np.testing.assert_allclose(coarse[[0, -1]], dense[[0, -1]])


@pytest.mark.slow
def test_paper_figures_are_reproducible_and_small(tmp_path, repo_root):
    import importlib.util

    import OpenImageIO as oiio

    spec = importlib.util.spec_from_file_location("macro_figures",
                                                  repo_root / "examples" / "macro_figures.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    paths = mod.build(tmp_path)
    assert [p.name for p in paths] == ["fig7_constrained_triangulation.png",
                                       "fig9_bulge_shapes.png", "fig10_macro_micro.png"]
    for p in paths:
        spec = oiio.ImageInput.open(str(p)).spec()
        assert spec.width <= 512 and spec.height <= 512
        assert p.stat().st_size < 300_000
        img = oiio.ImageBuf(str(p)).get_pixels(oiio.FLOAT)
        assert img.std() > 0.02  # not blank


def test_per_frame_update_touches_only_band_texels():
    a = M.sample_polyline(np.array([[20.0, 60.0], [236.0, 70.0]]))
    b = M.sample_polyline(np.array([[100.0, 10.0], [120.0, 120.0]]))
    bands = M.MacroBands((128, 256), [M.MacroCurve(a, 9.0, depth=0.01, heights=0.0),
                                      M.MacroCurve(b, 6.0, depth=0.02, heights=0.0)])
    base = np.full((128, 256), 0.25, np.float32) + bands.static_height()
    ha = np.linspace(0.0, 0.05, len(a))
    hb = np.full(len(b), 0.03)
    frame = bands.add_bulge(base.copy(), [ha, hb])
    np.testing.assert_allclose(frame, 0.25 + bands.height([ha, hb]), atol=1e-7)
    assert np.all(frame[~bands.mask] == np.float32(0.25))


@pytest.mark.slow
def test_closest_point_on_triangles_matches_brute_force():
    """Ericson 5.1.5 closest point: barycentrics stay in the triangle, and the distance
    equals a brute-force minimum over a dense barycentric grid of the same triangle."""
    rng = np.random.default_rng(7)
    k = 400
    a, b, c = (rng.normal(size=(k, 3)) for _ in range(3))
    p = rng.normal(size=(k, 3)) * 2.0
    closest, bary = G.closest_point_on_triangles(p, a, b, c)
    assert np.all(bary >= -1e-12) and np.all(bary <= 1 + 1e-12)
    np.testing.assert_allclose(bary.sum(axis=1), 1.0, atol=1e-12)
    n = 120
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    keep = i + j <= n
    u, v = i[keep] / n, j[keep] / n
    w = 1.0 - u - v
    grid = (w[None, :, None] * a[:, None] + u[None, :, None] * b[:, None]
            + v[None, :, None] * c[:, None])
    brute = np.linalg.norm(grid - p[:, None], axis=2).min(axis=1)
    exact = np.linalg.norm(closest - p, axis=1)
    # the exact distance is never larger than any grid sample, and the grid's spacing
    # bounds how much smaller it can be
    assert np.all(exact <= brute + 1e-9)
    edge = np.max([np.linalg.norm(b - a, axis=1), np.linalg.norm(c - a, axis=1),
                   np.linalg.norm(c - b, axis=1)], axis=0)
    assert np.all(brute - exact <= edge / n + 1e-9)


def test_macro_bands_from_prebuilt_geometries_equal_bands_from_curves():
    """MacroBands composes band geometries built by the caller (the processor builds
    each one itself to name the curve in an error) exactly like its own."""
    shape = (48, 64)
    curves = [M.MacroCurve(np.stack([np.linspace(5, 55, 40), np.full(40, 20.0)], 1), 4.0,
                           depth=0.02, heights=0.05),
              M.MacroCurve(np.stack([np.full(30, 30.0), np.linspace(4, 44, 30)], 1), 3.0,
                           depth=0.01, heights=0.08, profile="gaussian")]
    own = M.MacroBands(shape, curves)
    given = M.MacroBands(shape, [M.BandGeometry.build(c, shape) for c in curves])
    heights = [np.linspace(0.0, 0.1, 40), np.full(30, 0.03)]
    assert np.array_equal(given.union, own.union)
    assert np.array_equal(given.furrow, own.furrow)
    assert np.array_equal(given.height(heights), own.height(heights))
    with pytest.raises(ValueError, match="shape"):
        M.MacroBands((32, 32), given.geometries)

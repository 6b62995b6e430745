"""Biomechanical skin (paper §3.2.1): checks against mechanics, not against the code."""

from __future__ import annotations

import numpy as np
import pytest

from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.core.mechanics.biomech import COMPRESSIVE_FACTOR, Muscle, SkinSimulator
from usdskin_wrinkles.core.mechanics.strain import StrainAnalyzer

E_MOD = 1.0e5


def sheet(nx: int, ny: int, length: float, width: float, jitter: float = 0.0, seed: int = 0,
          curve: float = 0.0):
    """Grid on [0, length] × [0, width] (z = curve · x²), triangles alternating diagonals."""
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.linspace(0, length, nx), np.linspace(0, width, ny), indexing="ij")
    pts = np.stack([u.ravel(), v.ravel(), np.zeros(nx * ny)], 1)
    if jitter:
        inner = (u.ravel() > 0) & (u.ravel() < length) & (v.ravel() > 0) & (v.ravel() < width)
        pts[inner, :2] += jitter * rng.uniform(-1, 1, (inner.sum(), 2)) * [
            length / (nx - 1), width / (ny - 1)]
    pts[:, 2] = curve * (pts[:, 0] - 0.5 * length) ** 2
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                            np.stack([a, c, d], -1).reshape(-1, 3)])
    return pts, faces


def centroids(pts, faces):
    return pts[faces].mean(axis=1)


def band(pts, lo=None, hi=None, axis=0):
    m = np.ones(len(pts), bool)
    if lo is not None:
        m &= pts[:, axis] <= lo
    if hi is not None:
        m &= pts[:, axis] >= hi
    return m


def strip_sim(nu=0.45, nx=31, ny=6, ends="both", muscles=(), **kw):
    pts, faces = sheet(nx, ny, 6.0, 1.0)
    att = np.zeros(len(pts))
    att[pts[:, 0] <= 0.25] = 1.0
    if ends == "both":
        att[pts[:, 0] >= 5.75] = 1.0
    sim = SkinSimulator(pts, faces, att, list(muscles), youngs_modulus=E_MOD, poisson_ratio=nu,
                        prim="/Strip", **kw)
    return sim, pts, faces


@pytest.mark.parametrize("nu", [0.3, 0.5])
def test_uniaxial_tension_matches_plane_stress_closed_form(nu):
    """Free lateral edges (plane stress): σ_x = E ε_x and σ_y = 0.

    Hooke's skin (no tension field, r = 1) contracts laterally by exactly
    ε_y = −ν ε_x. Tension-field skin carries no lateral compression, so its
    lateral strain is only bounded, ε_y ≤ −ν ε_x (it may wrinkle).
    """
    lateral = {}
    for r_factor in (1.0, COMPRESSIVE_FACTOR):
        sim, pts, faces = strip_sim(nu, compressive_factor=r_factor)
        targets = pts.copy()
        targets[pts[:, 0] >= 5.75, 0] += 0.06
        r = sim.solve([], targets=targets)
        cen = centroids(pts, faces)
        mid = (cen[:, 0] > 2.5) & (cen[:, 0] < 3.5)
        p = StrainAnalyzer(pts, faces, x_axis=[1, 0, 0]).analyze(r.points).principal[mid]
        eps_x, eps_y = p[:, 0], p[:, 1]  # engineering strains (λ − 1)
        assert 0.009 < eps_x.mean() < 0.012
        stress = sim.element_stress(r.points, [])[mid]
        assert np.allclose(stress[:, 0], E_MOD * eps_x, rtol=2e-3)
        assert np.abs(stress[:, 1]).max() < 1e-3 * E_MOD * eps_x.mean()
        lateral[r_factor] = eps_y.mean() / eps_x.mean()
    assert lateral[1.0] == pytest.approx(-nu, rel=0.01)
    assert lateral[COMPRESSIVE_FACTOR] <= -nu * 0.99


def test_patch_test_linear_boundary_displacement_gives_constant_strain():
    pts, faces = sheet(9, 6, 2.0, 1.0, jitter=0.3, seed=4)
    boundary = (pts[:, 0] == 0) | (pts[:, 0] == 2) | (pts[:, 1] == 0) | (pts[:, 1] == 1)
    att = boundary.astype(float)
    sim = SkinSimulator(pts, faces, att, [], youngs_modulus=E_MOD, attachment_stiffness=1e9,
                        prim="/Patch")
    a = np.array([[1.04, 0.015, 0.0], [0.0, 1.02, 0.0], [0.01, -0.02, 1.0]])
    r = sim.solve([], targets=pts @ a.T)
    t = StrainAnalyzer(pts, faces, x_axis=[1, 0, 0]).analyze(r.points).tensor
    c = a.T @ a
    closed = [0.5 * (c[0, 0] - 1), 0.5 * (c[1, 1] - 1), c[0, 1]]
    assert np.allclose(t, closed, atol=2e-5)
    assert np.allclose(r.points, pts @ a.T, atol=1e-5)


def _rotation(seed):
    q, rr = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q = q * np.sign(np.diag(rr))
    return q if np.linalg.det(q) > 0 else -q


def patch_with_muscle(nx=17, ny=11, curve=0.05, attach_rest=1e-3):
    pts, faces = sheet(nx, ny, 4.0, 3.0, curve=curve)
    att = np.full(len(pts), attach_rest)
    att[pts[:, 1] >= 2.7] = 1.0  # the top band holds the skin (galea-like)
    muscle = Muscle("frontalis", np.array([[2.0, 3.2, 0.0], [2.0, 0.8, 0.0]]), radius=0.8,
                    falloff=0.4, max_strain=0.3)
    return pts, faces, att, muscle


def test_rigid_motion_of_the_attachments_produces_no_stress():
    pts, faces, att, muscle = patch_with_muscle()
    sim = SkinSimulator(pts, faces, att, [muscle], youngs_modulus=E_MOD, prim="/P")
    rot, shift = _rotation(3), np.array([0.3, -2.0, 1.5])
    moved = pts @ rot.T + shift
    r = sim.solve([0.0], x0=pts, targets=moved)
    assert np.abs(sim.element_stress(r.points, [0.0])).max() < 1e-8 * E_MOD
    assert np.allclose(r.points, moved, atol=1e-9)
    # with an active muscle the stress state is the same whatever the rigid motion
    base = sim.solve([0.7], x0=pts)
    sim2 = SkinSimulator(pts, faces, att, [muscle], youngs_modulus=E_MOD, prim="/P")
    # the muscle is defined in the mesh's rest space, so the rigidly moved solve
    # must reproduce the same stresses
    r2 = sim2.solve([0.7], x0=moved, targets=moved)
    s1 = sim.element_stress(base.points, [0.7])
    s2 = sim2.element_stress(r2.points, [0.7])
    assert np.abs(s1).max() > 1e-3 * E_MOD  # the test is not trivial
    assert np.allclose(s1, s2, atol=2e-3 * np.abs(s1).max())


def test_tension_field_carries_no_compressive_stress_beyond_regularisation():
    sim, pts, faces = strip_sim(0.45, nx=25, ny=5)
    targets = pts.copy()
    right = pts[:, 0] >= 5.75
    targets[right, 0] -= 0.6  # 10 % shortening of the clamp distance
    r = sim.solve([], targets=targets)
    assert np.allclose(r.points[right, 0], targets[right, 0], atol=1e-3)  # really shortened
    stress = sim.element_stress(r.points, [])
    hooke = E_MOD / (1 - 0.45 ** 2) * 0.1  # Hooke's compressive stress at that shortening
    assert stress[:, 1].min() >= -1.5 * COMPRESSIVE_FACTOR * hooke
    # the clamps feel (almost) nothing: reaction ≤ regularisation × Hooke's (width 1)
    reaction = (sim._k_att[right, None] * (r.points[right] - targets[right])).sum(0) * E_MOD
    assert abs(reaction[0]) <= 1.5 * COMPRESSIVE_FACTOR * hooke * 1.0


def test_free_strip_under_a_muscle_has_fibre_strain_minus_c_max_strain():
    muscle = Muscle("m", np.array([[-1.0, 0.5, 0.0], [7.0, 0.5, 0.0]]), radius=2.0,
                    falloff=0.5, max_strain=0.25)
    sim, pts, faces = strip_sim(0.45, nx=25, ny=5, ends="left", muscles=[muscle])
    r = sim.solve([0.6])
    res = StrainAnalyzer(pts, faces, x_axis=[1, 0, 0]).analyze(r.points)
    cen = centroids(pts, faces)
    mid = (cen[:, 0] > 2.5) & (cen[:, 0] < 3.5)
    stretch_x = np.sqrt(1 + 2 * res.tensor[mid, 0]) - 1
    assert np.allclose(stretch_x, -0.6 * 0.25, atol=2e-3)
    assert np.allclose(res.tensor[mid, 1], 0.0, atol=2e-3)


def test_zero_contraction_keeps_points_at_rest():
    pts, faces, att, muscle = patch_with_muscle()
    sim = SkinSimulator(pts, faces, att, [muscle], prim="/P")
    assert np.array_equal(sim.solve([0.0]).points, pts)
    moved = sim.solve([0.8]).points
    assert np.abs(moved - pts).max() > 0.05
    back = sim.solve([0.0])
    assert np.allclose(back.points, pts, atol=1e-12)


def test_every_frame_reaches_the_stated_tolerance():
    pts, faces, att, muscle = patch_with_muscle(curve=0.08)
    sim = SkinSimulator(pts, faces, att, [muscle], youngs_modulus=E_MOD, prim="/P")
    cs = [0.0, 0.3, 0.6, 1.0, 0.5, 0.1]
    results = list(sim.run([[c] for c in cs], frames=range(len(cs))))
    for c, r in zip(cs, results, strict=True):
        g = sim.gradient(r.points, [c])
        rho = np.linalg.norm(g, axis=1).max() / (E_MOD * sim.h_mean)
        assert rho <= sim.tol
        assert np.isfinite(r.points).all()
    # the tolerance means something: a much tighter solve moves points very little
    tight = SkinSimulator(pts, faces, att, [muscle], youngs_modulus=E_MOD, tol=1e-9, prim="/P")
    ref = tight.solve([0.6], x0=results[2].points)
    assert np.abs(ref.points - results[2].points).max() < 0.01 * sim.h_mean


def test_preconditioner_and_warm_start_change_the_speed_not_the_solution():
    # per-frame tangent preconditioner or the constant one, a repeated contraction
    # (warm-started from its earlier solution): the same equilibrium as a cold,
    # much tighter solve, within the tolerance's 1 % of an edge
    pts, faces, att, muscle = patch_with_muscle(curve=0.08)
    tight = SkinSimulator(pts, faces, att, [muscle], youngs_modulus=E_MOD, tol=1e-9,
                          refactor=False, prim="/P")
    ref = tight.solve([0.6]).points
    for refactor in (True, False):
        sim = SkinSimulator(pts, faces, att, [muscle], youngs_modulus=E_MOD,
                            refactor=refactor, prim="/P")
        results = list(sim.run([[c] for c in (0.3, 0.6, 1.0, 0.6)]))
        for r in (results[1], results[3]):
            g = sim.gradient(r.points, [0.6])
            assert np.linalg.norm(g, axis=1).max() / (E_MOD * sim.h_mean) <= sim.tol
            assert np.abs(r.points - ref).max() < 0.01 * sim.h_mean


def _vertical_strain(n):
    pts, faces, att, muscle = patch_with_muscle(nx=4 * n + 1, ny=3 * n + 1, curve=0.0,
                                                attach_rest=1e-4)
    sim = SkinSimulator(pts, faces, att, [muscle], prim="/P")
    r = sim.solve([1.0])
    res = StrainAnalyzer(pts, faces, x_axis=[1, 0, 0]).analyze(r.points)
    cen = centroids(pts, faces)
    region = (np.abs(cen[:, 0] - 2.0) < 0.5) & (cen[:, 1] > 1.0) & (cen[:, 1] < 2.0)
    eps_y = np.sqrt(1 + 2 * res.tensor[:, 1]) - 1
    area = sim.area
    bottom = np.argmin(np.abs(pts[:, 0] - 2.0) + np.abs(pts[:, 1]))
    return (area[region] @ eps_y[region]) / area[region].sum(), r.points[bottom, 1]


def test_results_converge_as_the_mesh_is_refined():
    q = np.array([_vertical_strain(n) for n in (2, 4, 8)])
    d1 = np.abs(q[1] - q[0])
    d2 = np.abs(q[2] - q[1])
    assert (d2 < 0.6 * d1 + 1e-6).all()
    assert abs(q[2, 0]) > 0.05  # a real compression under the muscle
    assert d2[0] < 0.05 * abs(q[2, 0])


def test_wrinkles_are_transverse_to_the_muscle():
    pts, faces, att, muscle = patch_with_muscle(curve=0.05)
    sim = SkinSimulator(pts, faces, att, [muscle], prim="/P")
    r = sim.solve([1.0])
    res = StrainAnalyzer(pts, faces, x_axis=[1, 0, 0]).analyze(r.points)
    cen = centroids(pts, faces)
    under = (np.abs(cen[:, 0] - 2.0) < 0.4) & (cen[:, 1] > 1.0) & (cen[:, 1] < 2.4)
    # the most compressive direction follows the fibres (vertical) ...
    fibre = np.array([0.0, 1.0, 0.0])
    assert np.median(np.abs(res.direction[under] @ fibre)) > 0.95
    # ... so across a horizontal wrinkle (transverse to the fibres) the skin is
    # compressed much more than across a vertical one
    t = res.tensor[under]
    across_horizontal = np.sqrt(1 + 2 * t[:, 1]) - 1  # stretch along Y
    across_vertical = np.sqrt(1 + 2 * t[:, 0]) - 1  # stretch along X
    assert across_horizontal.mean() < -0.1
    # magnitudes: a wrong orientation (compression along X) fails this
    assert abs(across_horizontal.mean()) > 2 * abs(across_vertical.mean())


def test_forces_are_the_energy_gradient():
    pts, faces, att, muscle = patch_with_muscle(nx=6, ny=5, curve=0.1)
    sim = SkinSimulator(pts, faces, att, [muscle], youngs_modulus=E_MOD, prim="/P")
    rng = np.random.default_rng(1)
    x = pts + 0.02 * rng.normal(size=pts.shape)
    d = rng.normal(size=pts.shape)
    h = 1e-6
    fd = (sim.energy(x + h * d, [0.5]) - sim.energy(x - h * d, [0.5])) / (2 * h)
    assert np.einsum("ij,ij->", sim.gradient(x, [0.5]), d) == pytest.approx(fd, rel=1e-6)


# -- bad input ------------------------------------------------------------------------


def _one_line(exc):
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


def test_muscle_path_with_fewer_than_two_points():
    pts, faces, att, muscle = patch_with_muscle(nx=5, ny=4)
    muscle.path = np.array([[0.0, 0.0, 0.0]])
    with pytest.raises(WrinkleError) as exc:
        SkinSimulator(pts, faces, att, [muscle], prim="/Face")
    msg = _one_line(exc)
    assert "/Face" in msg and "skinWrinkles:muscle:frontalis:path" in msg and "2 points" in msg


@pytest.mark.parametrize("radius", [0.0, -1.0])
def test_radius_must_be_positive(radius):
    pts, faces, att, muscle = patch_with_muscle(nx=5, ny=4)
    muscle.radius = radius
    with pytest.raises(WrinkleError) as exc:
        SkinSimulator(pts, faces, att, [muscle], prim="/Face")
    assert "skinWrinkles:muscle:frontalis:radius" in _one_line(exc)


@pytest.mark.parametrize("c", [-0.1, 1.5, float("nan")])
def test_contraction_outside_unit_interval(c):
    pts, faces, att, muscle = patch_with_muscle(nx=5, ny=4)
    sim = SkinSimulator(pts, faces, att, [muscle], prim="/Face")
    with pytest.raises(WrinkleError) as exc:
        sim.solve([c], frame=12)
    msg = _one_line(exc)
    assert "skinWrinkles:muscle:frontalis:contraction" in msg and "frame 12" in msg


def test_no_attached_vertex():
    pts, faces, _, muscle = patch_with_muscle(nx=5, ny=4)
    with pytest.raises(WrinkleError) as exc:
        SkinSimulator(pts, faces, np.zeros(len(pts)), [muscle], prim="/Face")
    msg = _one_line(exc)
    assert "primvars:skinWrinkles:attachment" in msg and "no attached vertex" in msg
    # an island of the mesh without attachment is caught as well
    pts2 = np.vstack([pts, pts + [10, 0, 0]])
    faces2 = np.vstack([faces, faces + len(pts)])
    att2 = np.concatenate([np.ones(len(pts)), np.zeros(len(pts))])
    with pytest.raises(WrinkleError, match="no attached vertex"):
        SkinSimulator(pts2, faces2, att2, [muscle], prim="/Face")


def test_solve_that_does_not_converge_reports_frame_and_residual():
    pts, faces, att, muscle = patch_with_muscle()
    sim = SkinSimulator(pts, faces, att, [muscle], max_iter=2, prim="/Face")
    with pytest.raises(WrinkleError) as exc:
        sim.solve([1.0], frame=7)
    msg = _one_line(exc)
    assert "/Face" in msg and "frame 7" in msg and "residual" in msg and "did not converge" in msg

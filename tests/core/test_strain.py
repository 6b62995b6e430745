"""Strain module (paper §3.2.1): rosette formula, principal strains, Hooke, tension field."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from usdskin_wrinkles.core.mechanics import strain as S


def grid(n: int = 7, m: int = 5, jitter: float = 0.0, seed: int = 0, curved: bool = False):
    """An ``n × m`` vertex grid on [0, 2] × [0, 1] (optionally jittered/curved)."""
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.linspace(0, 2, n), np.linspace(0, 1, m), indexing="ij")
    pts = np.stack([u.ravel(), v.ravel(), np.zeros(n * m)], 1)
    pts[:, :2] += jitter * rng.uniform(-1, 1, (n * m, 2)) * np.array([2 / n, 1 / m])
    if curved:
        pts[:, 2] = 0.3 * np.sin(pts[:, 0]) * (1 + pts[:, 1])
    idx = np.arange(n * m).reshape(n, m)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                            np.stack([a, c, d], -1).reshape(-1, 3)])
    return pts, faces


def random_rotation(seed: int) -> np.ndarray:
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def gl_reference(rest, faces, pts, frames):
    """Independent Green–Lagrange tensor from the metric in each rest frame."""
    p0, p1, p2 = (rest[faces[:, k]] for k in range(3))
    q0, q1, q2 = (pts[faces[:, k]] for k in range(3))
    out = []
    for f in range(len(faces)):
        x, y = frames.x_axis[f], frames.y_axis[f]
        dm = np.array([[(p1[f] - p0[f]) @ x, (p2[f] - p0[f]) @ x],
                       [(p1[f] - p0[f]) @ y, (p2[f] - p0[f]) @ y]])
        ds = np.stack([q1[f] - q0[f], q2[f] - q0[f]], 1)
        fgrad = ds @ np.linalg.inv(dm)
        e = 0.5 * (fgrad.T @ fgrad - np.eye(2))
        out.append([e[0, 0], e[1, 1], 2 * e[0, 1]])
    return np.array(out)


def test_frames_are_orthonormal_in_the_face_plane():
    rest, faces = grid(jitter=0.3, curved=True)
    fr = S.rest_frames(rest, faces)
    assert np.allclose((fr.x_axis * fr.y_axis).sum(1), 0, atol=1e-12)
    assert np.allclose(np.linalg.norm(fr.x_axis, axis=1), 1)
    e01 = rest[faces[:, 1]] - rest[faces[:, 0]]
    assert np.allclose((e01 * fr.normal).sum(1), 0, atol=1e-12)
    # default X is the first edge
    assert np.allclose(np.cross(fr.x_axis, e01), 0, atol=1e-12)


def test_rosette_formula_theta_from_y():
    """ε_θ = ε_x sin²θ + ε_y cos²θ + γ sinθ cosθ with θ measured from Y."""
    eps = np.array([0.03, -0.02, 0.01])
    thetas = np.array([0.0, np.pi / 2, 0.7])
    lines = np.stack([np.sin(thetas), np.cos(thetas)], 1)[None]  # (1,3,2) in (X, Y)
    meas = eps[0] * np.sin(thetas) ** 2 + eps[1] * np.cos(thetas) ** 2 \
        + eps[2] * np.sin(thetas) * np.cos(thetas)
    got = S.rosette_strain(lines * 2.5, meas[None])
    assert np.allclose(got[0], eps, atol=1e-14)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_patch_test_linear_field_gives_constant_closed_form_strain(dtype):
    rest, faces = grid(9, 6, jitter=0.35, seed=3)
    a = np.array([[1.3, 0.2, 0.0], [-0.1, 0.8, 0.0], [0.25, -0.3, 1.0]])
    pts = rest @ a.T + [0.5, -2.0, 3.0]
    an = S.StrainAnalyzer(rest, faces, x_axis=[1.0, 0.0, 0.0], dtype=dtype)
    r = an.analyze(pts)
    c = a.T @ a  # for a flat rest mesh in z = 0 with X = x, Y = y
    closed = np.array([0.5 * (c[0, 0] - 1), 0.5 * (c[1, 1] - 1), c[0, 1]])
    tol = 1e-10 if dtype == np.float64 else 2e-5
    assert np.allclose(r.tensor, closed, atol=tol)
    ev = np.linalg.eigvalsh(c[:2, :2])[::-1]
    assert np.allclose(r.principal, np.sqrt(ev) - 1.0, atol=tol)


def test_rosette_agrees_with_deformation_gradient_large_deformation():
    rest, faces = grid(8, 6, jitter=0.3, seed=1, curved=True)
    rng = np.random.default_rng(5)
    pts = rest * [0.5, 1.7, 1.0] + 0.08 * rng.normal(size=rest.shape)
    pts[:, 2] += 0.4 * pts[:, 0] ** 2
    an = S.StrainAnalyzer(rest, faces)
    ref = gl_reference(rest, faces, pts, an.frames)
    assert np.allclose(an.analyze(pts).tensor, ref, atol=1e-10)
    assert np.allclose(S.strain_from_deformation_gradient(an.frames, pts, faces), ref,
                       atol=1e-10)
    # the functional rosette API gives the same
    q = np.stack([((pts[faces[:, (k + 1) % 3]] - pts[faces[:, k]]) ** 2).sum(1)
                  for k in range(3)], 1)
    eps = S.line_strains(an.frames.lengths2, q)
    assert np.allclose(S.rosette_strain(an.frames.edges2d, eps), ref, atol=1e-10)


def test_principal_direction_is_an_eigenvector_in_the_deformed_configuration():
    rest, faces = grid(6, 5, jitter=0.3, seed=2, curved=True)
    rng = np.random.default_rng(9)
    pts = rest * [0.8, 1.1, 1.0] + 0.03 * rng.normal(size=rest.shape)
    an = S.StrainAnalyzer(rest, faces)
    r = an.analyze(pts, rest_direction=True)
    ref = gl_reference(rest, faces, pts, an.frames)
    fr = an.frames
    v = np.stack([(r.rest_direction * fr.x_axis).sum(1), (r.rest_direction * fr.y_axis).sum(1)], 1)
    e = np.stack([np.stack([ref[:, 0], ref[:, 2] / 2], 1),
                  np.stack([ref[:, 2] / 2, ref[:, 1]], 1)], 1)
    lam = np.linalg.eigvalsh(e)[:, 0]
    assert np.allclose(np.einsum("fij,fj->fi", e, v), lam[:, None] * v, atol=1e-10)
    # deformed direction = F v / |F v|; stretch along it is the smaller one
    p = pts[faces]
    rest_len = 1e-4
    x0 = rest[faces[:, 0]] + rest_len * r.rest_direction
    # rest point along v expressed by barycentric coordinates -> mapped linearly
    dm_inv = fr.dm_inv
    ab = np.einsum("fij,fj->fi", dm_inv, v * rest_len)
    y0 = p[:, 0] + ab[:, :1] * (p[:, 1] - p[:, 0]) + ab[:, 1:] * (p[:, 2] - p[:, 0])
    d = (y0 - p[:, 0]) / np.linalg.norm(y0 - p[:, 0], axis=1, keepdims=True)
    assert np.allclose(np.abs((d * r.direction).sum(1)), 1.0, atol=1e-9)
    stretch = np.linalg.norm(y0 - p[:, 0], axis=1) / rest_len
    assert np.allclose(stretch - 1.0, r.principal[:, 1], atol=1e-9)
    del x0


def test_rigid_motion_leaves_strains_unchanged():
    rest, faces = grid(7, 5, jitter=0.3, seed=4, curved=True)
    rng = np.random.default_rng(2)
    pts = rest * [0.9, 1.2, 1.0] + 0.02 * rng.normal(size=rest.shape)
    an = S.StrainAnalyzer(rest, faces)
    r0 = an.analyze(pts)
    rot = random_rotation(7)
    r1 = an.analyze(pts @ rot.T + [3.0, -1.0, 10.0])
    assert np.allclose(r0.tensor, r1.tensor, atol=1e-10)
    assert np.allclose(r0.principal, r1.principal, atol=1e-10)
    assert np.allclose(np.abs((r0.direction @ rot.T * r1.direction).sum(1)), 1, atol=1e-8)
    assert (r0.state == r1.state).all()


@pytest.mark.parametrize("s", [0.95, 0.7, 0.4])
def test_uniform_compression_across_x_gives_s_minus_1(s):
    rest, faces = grid(6, 4, jitter=0.3, seed=6)
    pts = rest * [s, 1.0, 1.0]
    an = S.StrainAnalyzer(rest, faces)  # default frames (first edges), any orientation
    r = an.analyze(pts)
    assert np.allclose(r.principal[:, 0], 0.0, atol=1e-12)
    assert np.allclose(r.principal[:, 1], s - 1.0, atol=1e-12)
    assert np.allclose(np.abs(r.direction[:, 0]), 1.0, atol=1e-9)
    assert (r.state == S.WRINKLED).all()


def test_plane_stress_uniaxial_closed_form():
    e_mod, nu, eps = 2.0e5, 0.45, 0.01
    stress = S.plane_stress(np.array([[eps, -nu * eps, 0.0]]), e_mod, nu)
    assert np.allclose(stress[0], [e_mod * eps, 0.0, 0.0], atol=1e-9)
    # pure shear: τ = G γ
    stress = S.plane_stress(np.array([[0.0, 0.0, 0.02]]), e_mod, nu)
    assert np.isclose(stress[0, 2], e_mod / (2 * (1 + nu)) * 0.02)
    assert np.allclose(S.principal_stresses(stress)[0], [stress[0, 2], -stress[0, 2]])


def test_tension_field_states():
    rest, faces = grid(4, 3)
    an = S.StrainAnalyzer(rest, faces)
    assert (an.analyze(rest * [1.1, 1.05, 1]).state == S.TAUT).all()
    assert (an.analyze(rest * [1.1, 0.9, 1]).state == S.WRINKLED).all()
    assert (an.analyze(rest * [0.9, 0.95, 1]).state == S.SLACK).all()
    # with a Poisson ratio the state follows the stresses: a uniaxial stretch
    # with the free lateral contraction ε_y = −ν ε_x... (a bit less) stays taut
    an_nu = S.StrainAnalyzer(rest, faces, poisson_ratio=0.45)
    lam = 1.1
    lat = np.sqrt(1 - 0.4 * (lam ** 2 - 1))  # E_y = −0.4 E_x > −ν E_x
    assert (an_nu.analyze(rest * [lam, lat, 1]).state == S.TAUT).all()
    assert (an.analyze(rest * [lam, lat, 1]).state == S.WRINKLED).all()


def test_zero_area_faces_are_masked_with_a_warning(caplog):
    rest, faces = grid(4, 3)
    rest = np.vstack([rest, [[5, 5, 0]]])
    faces = np.vstack([faces, [[0, 0, len(rest) - 1]], [[1, 2, 2]]])
    with caplog.at_level(logging.WARNING, logger="usdskin_wrinkles.core.mechanics.strain"):
        an = S.StrainAnalyzer(rest, faces)
    assert "2 zero-area" in caplog.text
    r = an.analyze(rest * [0.5, 2.0, 1.0], rest_direction=True)
    for arr in (r.tensor, r.principal, r.direction, r.rest_direction):
        assert np.isfinite(arr).all()
    assert not an.valid[-2:].any() and an.valid[:-2].all()
    assert (r.principal[-2:] == 0).all() and (r.state[-2:] == S.TAUT).all()


def test_vertex_average_is_area_weighted():
    rest = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [3, 0, 0], [0, 3, 0]], float)
    faces = np.array([[0, 1, 2], [0, 3, 4]])  # areas 0.5 and 4.5 share vertex 0
    an = S.StrainAnalyzer(rest, faces)
    avg = an.vertex_average(np.array([1.0, 11.0]))
    assert np.isclose(avg[0], (0.5 * 1 + 4.5 * 11) / 5.0)
    assert np.isclose(avg[1], 1.0) and np.isclose(avg[3], 11.0)
    two = an.vertex_average(np.array([[1.0, 2.0], [1.0, 2.0]]))
    assert np.allclose(two, [1.0, 2.0])


def test_smoothing_keeps_constants_and_damps_noise():
    rest, faces = grid(9, 7, jitter=0.3, seed=3)
    an = S.StrainAnalyzer(rest, faces)
    assert np.allclose(an.smooth(np.full(len(faces), 0.25), 3), 0.25)
    noise = np.random.default_rng(0).normal(size=len(faces))
    smoothed = an.smooth(noise, 2)
    assert smoothed.std() < 0.6 * noise.std()
    # the area-weighted mean is (nearly) preserved on a closed-ish patch
    assert abs(an.area @ smoothed / an.area.sum() - an.area @ noise / an.area.sum()) < 0.1


def test_nodal_forces_balance_and_match_energy_gradient():
    rest, faces = grid(3, 2)
    an = S.StrainAnalyzer(rest, faces, youngs_modulus=10.0, poisson_ratio=0.3)
    eps = 1e-3
    pts = rest * [1 + eps, 1.0, 1.0]
    t = an.analyze(pts).tensor
    f = S.nodal_forces(an.frames, an.stress(t))
    assert np.allclose(f.sum(1), 0.0, atol=1e-12)
    # small strain: corner force = −∂(A·W)/∂x with W = ½ σ:ε (check one corner)
    def energy(p):
        tt = an.analyze(p).tensor
        s = an.stress(tt)
        return (an.area * 0.5 * (s[:, 0] * tt[:, 0] + s[:, 1] * tt[:, 1] + s[:, 2] * tt[:, 2]))
    h = 1e-7
    v = faces[0, 1]
    pp = pts.copy()
    pp[v, 0] += h
    grad = (energy(pp)[0] - energy(pts)[0]) / h
    fx_local = f[0, 1] @ [an.frames.x_axis[0, 0], an.frames.y_axis[0, 0]]
    assert np.isclose(fx_local, -grad, rtol=2e-3)


def test_out_reuse_and_dtypes_agree():
    rest, faces = grid(9, 7, jitter=0.3, seed=8, curved=True)
    pts = rest * [0.85, 1.1, 1.0]
    a64 = S.StrainAnalyzer(rest, faces)
    a32 = S.StrainAnalyzer(rest, faces, dtype=np.float32, block=16)
    r64 = a64.analyze(pts)
    r32 = a32.analyze(pts)
    assert np.allclose(r64.principal, r32.principal, atol=1e-5)
    assert np.allclose(r64.direction, r32.direction, atol=1e-4)
    again = a32.analyze(pts * 1.0, out=r32)
    assert np.shares_memory(again.principal, r32.principal)
    with pytest.raises(ValueError, match="expected"):
        a64.analyze(pts[:-1])


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_caller_frames_agree_with_deformation_gradient(dtype):
    """A per-face X axis (the kernel rotates its edge-frame tensor into it) gives
    the Green–Lagrange tensor of the deformation gradient in that frame."""
    rest, faces = grid(8, 6, jitter=0.3, seed=11, curved=True)
    rng = np.random.default_rng(12)
    pts = rest * [0.6, 1.4, 1.0] + 0.05 * rng.normal(size=rest.shape)
    x_axis = rng.normal(size=(len(faces), 3))
    an = S.StrainAnalyzer(rest, faces, x_axis=x_axis, dtype=dtype, block=5)
    ref = gl_reference(rest, faces, pts, an.frames)
    r = an.analyze(pts, rest_direction=True)
    tol = 1e-10 if dtype == np.float64 else 1e-5
    assert np.allclose(r.tensor, ref, atol=tol)
    # frame-independent: principal strains and directions of the default frames
    r0 = S.StrainAnalyzer(rest, faces).analyze(pts, rest_direction=True)
    assert np.allclose(r.principal, r0.principal, atol=tol)
    assert np.allclose(np.abs((r.direction * r0.direction).sum(1)), 1.0, atol=tol * 10)
    assert np.allclose(np.abs((r.rest_direction * r0.rest_direction).sum(1)), 1.0,
                       atol=tol * 10)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_isotropic_and_rigid_frames_give_unit_directions(dtype):
    """Where every direction is principal (uniform scaling, no deformation) the
    direction is still a finite unit vector in the deformed face plane."""
    rest, faces = grid(6, 5, jitter=0.3, seed=13, curved=True)
    an = S.StrainAnalyzer(rest, faces, dtype=dtype)
    rot = random_rotation(3)
    tol = 1e-12 if dtype == np.float64 else 5e-6  # float32: ~1e-7 × coordinate / edge
    for scale in (1.0, 0.7):
        pts = scale * rest @ rot.T + [1.0, 2.0, -3.0]
        r = an.analyze(pts)
        assert np.isfinite(r.direction).all()
        assert np.allclose(np.linalg.norm(r.direction, axis=1), 1.0, atol=1e-6)
        normal = np.cross(pts[faces[:, 1]] - pts[faces[:, 0]], pts[faces[:, 2]] - pts[faces[:, 0]])
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        assert np.allclose((r.direction * normal).sum(1), 0.0, atol=1e-5)
        assert np.allclose(r.principal, scale - 1.0, atol=tol)


def test_shear_sign_picks_the_compressive_diagonal():
    """Simple shear x += k·y of a flat sheet: the most compressive rest direction is
    the diagonal of the closed-form eigenvector, for both signs of k."""
    rest, faces = grid(6, 5, jitter=0.25, seed=14)
    an = S.StrainAnalyzer(rest, faces, x_axis=[1.0, 0.0, 0.0])
    for k in (0.3, -0.3):
        pts = rest + np.outer(rest[:, 1], [k, 0.0, 0.0])
        r = an.analyze(pts, rest_direction=True)
        c = np.array([[1.0, k], [k, 1.0 + k * k]])  # FᵀF of F = [[1, k], [0, 1]]
        lam, vec = np.linalg.eigh(c)
        v = vec[:, 0]  # smaller stretch
        assert np.allclose(np.abs(r.rest_direction[:, :2] @ v), 1.0, atol=1e-9)
        fv = np.array([v[0] + k * v[1], v[1]]) / np.sqrt(lam[0])
        assert np.allclose(np.abs(r.direction[:, :2] @ fv), 1.0, atol=1e-9)
        assert np.allclose(r.principal[:, 1], np.sqrt(lam[0]) - 1.0, atol=1e-12)


def test_optional_outputs_do_not_change_the_others():
    rest, faces = grid(7, 6, jitter=0.3, seed=15, curved=True)
    pts = rest * [0.8, 1.2, 1.0]
    for x_axis in (None, [1.0, 0.0, 0.0]):
        an = S.StrainAnalyzer(rest, faces, x_axis=x_axis, poisson_ratio=0.45, block=9)
        full = an.analyze(pts)
        lean = an.analyze(pts, tensor=False, state=False)
        assert lean.tensor is None and lean.state is None
        assert np.array_equal(lean.principal, full.principal)
        assert np.array_equal(lean.direction, full.direction)
        again = an.analyze(pts * 1.0, out=lean, tensor=False, state=False)
        assert np.shares_memory(again.principal, lean.principal)
        assert np.array_equal(again.principal, full.principal)
        # the rest direction needs the tensor, which is then computed but not returned
        rd = an.analyze(pts, tensor=False, rest_direction=True)
        assert rd.tensor is None
        assert np.allclose(rd.rest_direction, an.analyze(pts, rest_direction=True).rest_direction)

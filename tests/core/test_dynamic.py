"""Dynamic wrinkles (paper §3.2.1): strain across a wrinkle and l0² = l² + d²."""

from __future__ import annotations

import numpy as np
import pytest

from usdskin_wrinkles.core.mechanics.bulge import (
    CurveProbe,
    bulge_height,
    locate_samples,
    smooth_over_frames,
)


def sheet(n: int = 11, size: float = 4.0, uv_scale=(1.0, 1.0)):
    """Flat grid in the xy plane, UV = (x, y) / size (optionally anisotropic)."""
    x = np.linspace(0.0, size, n)
    xx, yy = np.meshgrid(x, x)
    pts = np.stack([xx, yy, np.zeros_like(xx)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    v0 = (i * n + j).reshape(-1)
    tris = np.concatenate([np.stack([v0, v0 + 1, v0 + n + 1], 1),
                           np.stack([v0, v0 + n + 1, v0 + n], 1)])
    uv_v = pts[:, :2] / size * np.asarray(uv_scale)
    return pts, tris, uv_v[tris]


def straight_curve(m: int = 40, t: float = 0.5, uv_scale=(1.0, 1.0)):
    """Horizontal wrinkle (along x) at height t in texture space."""
    s = np.linspace(0.2, 0.8, m) * uv_scale[0]
    return np.stack([s, np.full(m, t * uv_scale[1])], 1)


@pytest.mark.parametrize("s", [0.5, 0.7, 0.9, 0.99])
def test_across_strain_is_s_minus_one(s):
    pts, tris, uv = sheet()
    probe = CurveProbe(straight_curve(), pts, tris, uv)
    deformed = pts * [1.0, s, 1.0]  # compressed across the (horizontal) wrinkle
    lam = probe.stretch(deformed)
    assert np.allclose(lam - 1.0, s - 1.0, atol=1e-9)


def test_bulge_heights_follow_l0_squared_law():
    pts, tris, uv = sheet()
    probe = CurveProbe(straight_curve(), pts, tris, uv)
    band = 0.3
    for s in (0.4, 0.6, 0.8, 0.95):
        h = bulge_height(probe.stretch(pts * [1.0, s, 1.0]), band)
        # l0² = l² + d² with l0 = bandSize and l = s·l0
        assert np.allclose(h, band * np.sqrt(1.0 - s * s), rtol=1e-9)
        assert np.allclose(h**2 + (s * band) ** 2, band**2, rtol=1e-9)
    # linear in bandSize
    lam = probe.stretch(pts * [1.0, 0.7, 1.0])
    assert np.allclose(bulge_height(lam, 2 * band), 2 * bulge_height(lam, band))


def test_anisotropic_uvs_give_the_same_strain():
    pts, tris, uv = sheet(uv_scale=(0.5, 1.0))
    probe = CurveProbe(straight_curve(uv_scale=(0.5, 1.0)), pts, tris, uv)
    lam = probe.stretch(pts * [1.0, 0.6, 1.0])
    assert np.allclose(lam, 0.6, atol=1e-9)


def test_diagonal_wrinkle_on_anisotropic_uvs():
    """A 45° wrinkle in 3D under uniaxial compression across it: λ = s."""
    pts, tris, uv = sheet(n=21, uv_scale=(0.5, 1.0))
    m = 30
    p3 = np.stack([np.linspace(1.0, 3.0, m), np.linspace(1.0, 3.0, m)], 1)  # along (1,1)
    curve_uv = p3 / 4.0 * [0.5, 1.0]
    probe = CurveProbe(curve_uv, pts, tris, uv)
    s = 0.7
    nrm = np.array([1.0, -1.0, 0.0]) / np.sqrt(2)
    deformed = pts - (1 - s) * (pts @ nrm)[:, None] * nrm  # compress along the normal
    assert np.allclose(probe.stretch(deformed), s, atol=1e-9)


def test_stretch_and_along_compression_give_no_bulge():
    pts, tris, uv = sheet()
    probe = CurveProbe(straight_curve(), pts, tris, uv)
    stretched = probe.stretch(pts * [1.0, 1.3, 1.0])
    assert np.all(stretched > 1.0)
    assert np.all(bulge_height(stretched, 0.5) == 0.0)
    along = probe.stretch(pts * [0.6, 1.0, 1.0])  # compression along the wrinkle
    assert np.allclose(along, 1.0, atol=1e-12)
    assert np.all(bulge_height(along, 0.5) == 0.0)


def test_rigid_motion_leaves_strain_and_heights_unchanged():
    rng = np.random.default_rng(3)
    pts, tris, uv = sheet()
    probe = CurveProbe(straight_curve(), pts, tris, uv)
    deformed = pts * [1.0, 0.75, 1.0]
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    moved = deformed @ q.T + rng.normal(size=3) * 10
    a, b = probe.stretch(deformed), probe.stretch(moved)
    assert np.allclose(a, b, atol=1e-12)
    assert np.allclose(bulge_height(a, 0.4, cap=1.0), bulge_height(b, 0.4, cap=1.0))
    assert np.allclose(probe.stretch(pts @ q.T), 1.0, atol=1e-12)


def test_gain_threshold_and_cap():
    lam = np.array([1.2, 1.0, 0.95, 0.9, 0.5])
    band = 1.0
    h = bulge_height(lam, band, threshold=0.05)
    # buckling threshold: no bulge until 5 % compression; beyond it the strip of
    # buckled length l_b = 0.95 l0 bulges, l_b² = l² + d² with l = λ l0 (issue 13
    # changed the threshold from a dead zone on λ to this)
    assert h[0] == 0 and h[1] == 0 and h[2] == 0
    assert h[3] == pytest.approx(np.sqrt(0.95**2 - 0.9**2))
    assert bulge_height(lam, band, gain=2.0)[4] == pytest.approx(2 * np.sqrt(1 - 0.25))
    assert np.all(bulge_height(lam, band, cap=0.1) <= 0.1)
    assert bulge_height(np.array([np.nan, -0.5]), band).tolist() == [0.0, band]


def test_temporal_smoothing():
    rng = np.random.default_rng(0)
    v = rng.uniform(size=(20, 5))
    sm = smooth_over_frames(v, 5)
    assert np.allclose(sm[10], v[8:13].mean(axis=0))
    assert np.allclose(sm[0], v[0:3].mean(axis=0))  # shrinking window at the ends
    const = np.full((10, 3), 0.25)
    assert np.allclose(smooth_over_frames(const, 7), 0.25)
    assert np.array_equal(smooth_over_frames(v, 1), v)


def test_locate_samples_finds_containing_triangle():
    pts, tris, uv = sheet()
    rng = np.random.default_rng(1)
    q = rng.uniform(0.01, 0.99, size=(200, 2))
    face, bary = locate_samples(q, uv)
    assert np.all(face >= 0)
    assert np.all(bary >= -1e-9)
    back = np.einsum("mk,mkd->md", bary, uv[face])
    assert np.allclose(back, q, atol=1e-12)
    outside, _ = locate_samples(np.array([[1.5, 0.5]]), uv)
    assert outside[0] == -1


def test_sample_positions_follow_the_surface():
    pts, tris, uv = sheet()
    probe = CurveProbe(straight_curve(), pts, tris, uv)
    p = probe.positions(pts * [1.0, 0.5, 1.0])
    assert np.allclose(p[:, 1], 0.5 * 2.0)  # curve at y = 2 on the rest sheet, halved


def test_probe_with_the_mesh_jacobians_equals_its_own():
    """A probe given the mesh's precomputed rest Jacobians (shared by every probe of a
    mesh) measures exactly what it measures computing them itself."""
    from usdskin_wrinkles.core import geometry

    pts, tris, uv = sheet(uv_scale=(0.5, 1.0))
    shared = geometry.uv_jacobians(uv, pts[tris])
    curve = straight_curve(uv_scale=(0.5, 1.0))
    own = CurveProbe(curve, pts, tris, uv)
    given = CurveProbe(curve, pts, tris, uv, faces=own.faces, jacobians=shared)
    deformed = pts * [1.0, 0.8, 1.0]
    assert np.array_equal(given.rest_jac, own.rest_jac)
    assert np.array_equal(given.stretch(deformed), own.stretch(deformed))
    assert np.allclose(own.stretch(deformed), 0.8)

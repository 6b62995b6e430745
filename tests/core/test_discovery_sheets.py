"""Discovery on flat sheets (issue 21), against closed forms and invariants:

- the tension-field drive: a uniaxial stretch with its Poisson contraction carries no
  compressive stress (drive 0, no line); pure compression gives the full drive;
- a compressed zone ``W`` wide (uniaxial, across ``y``) gets about ``W / λ`` parallel
  lines along ``x``, ``λ`` apart;
- the lines do not depend on the vertex or face order;
- a line never jumps across a gap that the surface does not cross (two sheets that
  touch without sharing vertices: closed lips).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from usdskin_wrinkles.core.discovery import discover
from usdskin_wrinkles.core.mechanics.tension_field import wrinkle_drive as _wrinkle_drive

NU = 0.45


def sheet(lx: float = 40.0, ly: float = 30.0, h: float = 1.0, y0: float = 0.0):
    """``(pts (V,3), tris (F,3))``: a grid in z = 0 (mm), ``x ∈ ±lx/2``,
    ``y ∈ y0 ± ly/2``."""
    x = np.arange(-lx / 2, lx / 2 + 1e-9, h)
    y = y0 + np.arange(-ly / 2, ly / 2 + 1e-9, h)
    xx, yy = np.meshgrid(x, y)
    pts = np.stack([xx, yy, np.zeros_like(xx)], -1).reshape(-1, 3)
    nx = len(x)
    i, j = np.meshgrid(np.arange(len(y) - 1), np.arange(nx - 1), indexing="ij")
    v0 = (i * nx + j).ravel()
    tris = np.concatenate([np.stack([v0, v0 + 1, v0 + nx + 1], 1),
                           np.stack([v0, v0 + nx + 1, v0 + nx], 1)])
    return pts, tris


def compress(pts: np.ndarray, axis: int, w: float, e0: float, centre: float = 0.0):
    """Uniaxial compression ``e0`` along ``axis`` inside ``|coord − centre| < w/2``
    (engineering strain −e0 there, 0 elsewhere, no strain across)."""
    c = pts[:, axis] - centre
    out = pts.copy()
    out[:, axis] = pts[:, axis] - e0 * np.clip(c, -w / 2, w / 2)
    return out


def test_drive_closed_forms():
    s = np.array([0.05, 0.2])
    # uniaxial stress: a stretch s with its Poisson contraction −ν s carries no compression
    assert np.all(_wrinkle_drive(s, -NU * s, NU) == 0.0)
    # pure compression (no strain across): the full contraction
    assert np.allclose(_wrinkle_drive(np.zeros(2), -s, NU), s)
    # biaxial: −(ε2 + ν ε1), 0 where the minor stress is tensile
    e1, e2 = np.array([0.1, 0.02, 0.1]), np.array([-0.2, -0.01, -0.02])
    assert np.allclose(_wrinkle_drive(e1, e2, NU), np.maximum(0, -(e2 + NU * e1)))
    assert _wrinkle_drive(np.array([0.1]), np.array([-0.02]), NU)[0] == 0.0


@pytest.fixture(scope="module")
def zone():
    pts, tris = sheet()
    pose = compress(pts, axis=1, w=12.0, e0=0.2)
    return pts, tris, pose, discover(pts, tris, [pose], spacing=3.0, poisson=NU)


def test_a_compressed_zone_gets_parallel_lines_one_wavelength_apart(zone):
    pts, _tris, _pose, found = zone
    lam, w = 3.0, 12.0
    lines = found.lines
    assert abs(len(lines) - w / lam) <= 1  # about W / λ
    ys = np.sort([ln.points[:, 1].mean() for ln in lines])
    assert np.all(np.abs(ys) <= w / 2 + 1e-6)  # inside the zone (or on its edge)
    gaps = np.diff(ys)
    assert np.allclose(gaps, lam, rtol=0.05)  # λ apart
    for ln in lines:
        assert np.ptp(ln.points[:, 1]) < 0.1 * lam  # along x, across the compression
        assert ln.length > 0.9 * np.ptp(pts[:, 0])  # through the whole zone
        assert ln.band == lam / 2
        assert 0.05 < ln.reference_drive <= 0.2 + 1e-9  # at most −ε2 of the pose
    for ln in lines:
        if abs(ln.points[:, 1].mean()) < w / 2 - 1.0:  # inside, not on the zone's edge
            assert ln.reference_drive == pytest.approx(0.2, rel=0.02)  # −ε2 of the pose
    assert found.peak_drive == pytest.approx(0.2, rel=1e-6)


def test_uniaxial_stretch_with_poisson_contraction_gives_no_line():
    pts, tris = sheet()
    s = 0.2
    pose = pts * [1 + s, 1 - NU * s, 1.0]  # stretch x, Poisson contraction along y
    found = discover(pts, tris, [pose], spacing=3.0, poisson=NU)
    assert found.lines == [] and found.peak_drive < 1e-9
    # the same contraction with less Poisson in the skin (ν = 0.2) is a compression
    assert discover(pts, tris, [pose], spacing=3.0, poisson=0.2).peak_drive > 0.04


def _dense(p: np.ndarray, k: int = 20) -> np.ndarray:
    """The polyline ``p`` with ``k`` points per segment."""
    s = np.linspace(0, 1, k, endpoint=False)[None, :, None]
    return np.concatenate([(p[:-1, None] * (1 - s) + p[1:, None] * s).reshape(-1, 3), p[-1:]])


def _match(a, b, tol: float) -> None:
    """Every line of ``a`` lies within ``tol`` of one line of ``b`` (every sample
    within ``tol`` of its polyline) and vice versa."""
    assert len(a) == len(b)
    for x, y in ((a, b), (b, a)):
        for la in x:
            best = min(cKDTree(_dense(lb.points)).query(la.points)[0].max() for lb in y)
            assert best < tol


def test_lines_do_not_depend_on_vertex_or_face_order(zone):
    pts, tris, pose, found = zone
    rng = np.random.default_rng(3)
    perm = rng.permutation(len(pts))
    inv = np.argsort(perm)
    tris2 = inv[tris][rng.permutation(len(tris))]
    tris2 = np.roll(tris2, 1, axis=1)  # and each triangle's first corner
    again = discover(pts[perm], tris2, [pose[perm]], spacing=3.0, poisson=NU)
    _match(found.lines, again.lines, tol=1e-3 * 3.0)  # 0.1 % of the spacing


def test_lines_never_jump_across_a_gap_the_surface_does_not_cross():
    """Two sheets that touch along y = 0 (a closed mouth: 1 µm apart, no shared
    vertex), compressed along x across the contact: lines run along y and end at the
    contact, each on one sheet."""
    lo, tlo = sheet(30, 20, 1.0, y0=-10.0)
    hi, thi = sheet(30, 20, 1.0, y0=10.0 + 1e-3)
    pts = np.concatenate([lo, hi])
    tris = np.concatenate([tlo, thi + len(lo)])
    pose = compress(pts, axis=0, w=10.0, e0=0.2)
    found = discover(pts, tris, [pose], spacing=3.0, poisson=NU)
    assert len(found.lines) >= 4
    for ln in found.lines:
        on_lo = ln.faces < len(tlo)
        assert on_lo.all() or not on_lo.any()  # one sheet
        y = ln.points[:, 1]
        assert np.all(y <= 1e-9) or np.all(y >= 1e-3 - 1e-9)
        assert np.ptp(y) > 15.0  # runs up to the contact, along y
    # both sheets get their lines
    assert {bool(ln.faces[0] < len(tlo)) for ln in found.lines} == {True, False}

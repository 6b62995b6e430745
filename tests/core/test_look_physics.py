"""The physics of the bake (issue 21): the tension-field drive across a curve,
continuity along it, the buckling wavelength and amplitude on a synthetic sheet, and a
clean rest pose."""

from __future__ import annotations

import numpy as np
import pytest

from usdskin_wrinkles.core import macro as M
from usdskin_wrinkles.core.macro.bands import CREASE_SCALE, crease_profile
from usdskin_wrinkles.core.mechanics import buckling
from usdskin_wrinkles.core.mechanics.bulge import CurveProbe, bulge_height

NU = 0.45


def sheet(n: int = 6, jitter: float = 0.0, seed: int = 0):
    """Unit square, ``n × n`` vertices (coarse triangles), UV = (x, y)."""
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n), indexing="ij")
    pts = np.stack([u.ravel(), v.ravel(), np.zeros(n * n)], 1)
    inner = (pts[:, 0] > 0) & (pts[:, 0] < 1) & (pts[:, 1] > 0) & (pts[:, 1] < 1)
    pts[inner, :2] += jitter / n * rng.uniform(-1, 1, (inner.sum(), 2))
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                           np.stack([a, c, d], -1).reshape(-1, 3)])
    return pts, tris, pts[tris][:, :, :2].copy()


def line(y: float = 0.5, m: int = 257) -> np.ndarray:
    return np.stack([np.linspace(0.02, 0.98, m), np.full(m, y)], 1)


def probe(pts, tris, tri_uv, y=0.5, m=257):
    return CurveProbe(line(y, m), pts, tris, tri_uv, poisson=NU)


def test_uniaxial_stretch_with_poisson_contraction_gives_no_wrinkle():
    pts, tris, uv = sheet(6, jitter=0.3)
    pr = probe(pts, tris, uv)
    s = 0.2  # stretch along the curve, free Poisson contraction across it
    deformed = pts * [1 + s, 1 - NU * s, 1]
    assert np.all(pr.wrinkle_stretch(deformed) == pytest.approx(1.0, abs=1e-12))
    # any onset (here 1 %) leaves exactly 0: no wrinkle on stretched skin
    assert np.all(bulge_height(pr.wrinkle_stretch(deformed), 0.1, threshold=0.01) == 0.0)
    # control: the raw strain across the curve is compressive (the old criterion)
    assert np.all(pr.stretch(deformed) < 0.95)


@pytest.mark.parametrize("c", [0.05, 0.2])
def test_uniaxial_compression_across_the_curve_is_the_full_drive(c):
    pts, tris, uv = sheet(6, jitter=0.3)
    pr = probe(pts, tris, uv)
    across, drive = pr.wrinkle_drive(pts * [1, 1 - c, 1])
    assert np.allclose(across, c, atol=1e-12) and np.allclose(drive, c, atol=1e-12)
    # a curve along the compression sees no wrinkle across it
    along = CurveProbe(np.stack([np.full(257, 0.5), np.linspace(0.02, 0.98, 257)], 1),
                       pts, tris, uv, poisson=NU)
    a2, d2 = along.wrinkle_drive(pts * [1, 1 - c, 1])
    assert np.allclose(a2, 0.0, atol=1e-12) and np.allclose(d2, c, atol=1e-12)


def test_rest_pose_gives_exactly_no_drive():
    pts, tris, uv = sheet(5, jitter=0.4, seed=2)
    pr = probe(pts, tris, uv)
    lam = pr.wrinkle_stretch(pts.copy())
    assert np.all(lam == 1.0)
    assert np.all(bulge_height(lam, 0.1, threshold=0.0) == 0.0)


def test_height_is_continuous_along_the_curve_on_coarse_triangles():
    """The compression across the curve varies along it; per vertex it is piecewise
    linear, so per triangle it steps at every edge. The interpolated drive does not:
    between samples one texel apart the height changes by at most 10 % of its peak."""
    pts, tris, uv = sheet(5, jitter=0.35, seed=4)
    c = 0.25 * np.sin(np.pi * pts[:, 0]) ** 2  # per-vertex compression across the curve
    deformed = pts.copy()
    deformed[:, 1] = 0.5 + (pts[:, 1] - 0.5) * (1 - c)
    res = 512
    m = int(0.96 * res) + 1  # one sample per texel
    pr = probe(pts, tris, uv, y=0.5, m=m)
    band = 0.05
    h = bulge_height(pr.wrinkle_stretch(deformed), band, threshold=0.0)
    assert h.max() > 0
    assert np.max(np.abs(np.diff(h))) <= 0.1 * h.max()
    # control: the per-triangle strain across the curve steps by more than that
    h_tri = bulge_height(pr.stretch(deformed), band, threshold=0.0)
    assert np.max(np.abs(np.diff(h_tri))) > 0.1 * h_tri.max()


def test_crease_profile_closed_form():
    v = np.linspace(-1, 1, 200001)
    c = crease_profile(v)
    assert c[100000] == pytest.approx(-CREASE_SCALE)  # the valley on the line
    assert c.min() == c[100000]  # ... is the deepest point
    assert c.max() == pytest.approx(CREASE_SCALE * 32 / 49, rel=1e-6)
    assert abs(v[np.argmax(c)]) == pytest.approx(np.sqrt(3 / 7), abs=1e-4)
    assert np.trapezoid(c, v) == pytest.approx(0.0, abs=1e-9)  # zero mean
    d = np.gradient(c, v)
    # the arc length of the paper's straight fold of rise 1: ∫ c'² = 2
    assert np.trapezoid(d * d, v) == pytest.approx(2.0, rel=1e-6)
    # shoulders gentler than the valley's flanks
    crest = np.argmax(c)
    assert np.abs(d[crest:]).max() < 0.8 * np.abs(d[100000:crest]).max()
    assert c[0] == 0.0 and c[-1] == 0.0 and abs(d[1]) < 1e-3


def test_sheet_under_compression_gives_furrows_at_the_wavelength_and_amplitude():
    """Parallel creases authored at the predicted spacing λ across a sheet under
    uniaxial compression Δ: the baked height has its valleys on the lines, one per λ,
    and valley to crest the paper's fold rise d (the crease's 81/49·k of it), and the
    profile is as much longer than its chord as the compression it takes up."""
    t, r = 0.05, 10.0  # cm: the default skin layer
    lam = float(buckling.wavelength(t, r))
    l0 = lam / 2
    delta = 0.06  # drive beyond the onset (threshold 0 here)
    px_per_cm = 200.0
    lam_px = lam * px_per_cm
    n_lines = 6
    size = int(np.ceil((n_lines + 1) * lam_px)) + 8
    ys = (np.arange(n_lines) + 1) * lam_px
    curves = [M.MacroCurve(M.sample_polyline(np.array([[4.0, y], [size - 4.0, y]])),
                           l0 * px_per_cm, heights=0.0, profile="crease") for y in ys]
    bands = M.MacroBands((size, size), curves)
    d = float(bulge_height(np.array([1 - delta]), l0, threshold=0.0)[0])
    assert d == pytest.approx(float(buckling.fold_rise(lam, delta)))
    img = bands.height([np.full(len(c.polyline_px), d) for c in curves])
    col = img[:, size // 2].astype(np.float64)
    # valleys: the local minima below the mean surface (where two creases meet, at
    # their band edges, the height dips only to 0, between their shoulders)
    mins = np.flatnonzero((col[1:-1] < col[:-2]) & (col[1:-1] <= col[2:])) + 1
    mins = mins[col[mins] < -0.5 * d * CREASE_SCALE]
    assert len(mins) == n_lines
    assert np.allclose(np.diff(mins), lam_px, atol=1.0)
    assert np.allclose(mins + 0.5, ys, atol=1.0)
    inner = col[int(ys[0]):int(ys[-1])]
    rise = inner.max() - inner.min()
    expect = d * CREASE_SCALE * 81 / 49
    assert rise == pytest.approx(expect, rel=0.1)
    # inextensibility: arc length over the chord, between the first and last valley
    h_cm = inner
    dx = 1.0 / px_per_cm
    arc = np.sum(np.hypot(dx, np.diff(h_cm)))
    chord = dx * (len(h_cm) - 1)
    # straight fold of rise d: sqrt(1 + (d/l0)²) − 1 over each half wavelength; the
    # crease has the same ∫ slope² (small slopes): 1/(1 − Δ) − 1 ≈ Δ to 10 %
    assert arc / chord - 1 == pytest.approx(delta, rel=0.15)


def test_vertices_split_at_a_seam_are_averaged_as_one_when_welded():
    """A mesh whose vertices are duplicated along a seam (as UV seams split them)
    interpolates exactly like the unsplit mesh once the duplicates are welded."""
    pts, tris, uv = sheet(5)  # the seam column x = 0.5 is a grid column
    c = 0.3 * pts[:, 0] ** 2  # compression across the curve, growing along it
    deformed = pts.copy()
    deformed[:, 1] = 0.5 + (pts[:, 1] - 0.5) * (1 - c)
    ref = probe(pts, tris, uv).wrinkle_drive(deformed)[0]
    # split: the faces right of the seam column x = 0.5 use copies of its vertices
    seam = np.flatnonzero(np.isclose(pts[:, 0], 0.5))
    copy = {int(v): len(pts) + k for k, v in enumerate(seam)}
    right = pts[tris].mean(axis=1)[:, 0] > 0.5
    tris2 = tris.copy()
    for f in np.flatnonzero(right):
        tris2[f] = [copy.get(int(v), int(v)) for v in tris[f]]
    pts2 = np.vstack([pts, pts[seam]])
    def2 = np.vstack([deformed, deformed[seam]])
    weld = np.r_[np.arange(len(pts)), seam]
    got = CurveProbe(line(), pts2, tris2, uv, poisson=NU, weld=weld).wrinkle_drive(def2)[0]
    assert np.allclose(got, ref, atol=1e-12)
    split = CurveProbe(line(), pts2, tris2, uv, poisson=NU).wrinkle_drive(def2)[0]
    assert not np.allclose(split, ref, atol=1e-6)  # control: unwelded, the seam shows

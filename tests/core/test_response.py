"""The bulge response to strain (issue 13): closed forms of
``d = l0·sqrt((1 − c0)² − (1 − c0 − e_s)²)`` with the softened excess
``e_s = e²/(2w)`` (e < w), ``e − w/2`` (e ≥ w), ``e = max(c − c0, 0)``, c = 1 − λ."""

from __future__ import annotations

import numpy as np
import pytest

from usdskin_wrinkles.core.mechanics.bulge import bulge_height, softened_excess
from usdskin_wrinkles.core.mechanics.spatial import smoothing_matrix

L0, C0, W = 0.3, 0.01, 0.02  # the schema fallbacks at metersPerUnit 0.01


def h_of_c(c, **kw):
    return bulge_height(1.0 - np.asarray(c, np.float64), L0, **kw)


def test_exactly_zero_up_to_the_threshold():
    c = np.array([-0.5, 0.0, 1e-4, 6e-4, 9.99e-4, 0.005, 0.0099999])
    assert np.all(h_of_c(c, threshold=C0, softening=W) == 0.0)
    assert bulge_height(np.array([1 - C0]), L0, threshold=C0, softening=W)[0] == 0.0
    assert h_of_c([C0 + 1e-9], threshold=C0, softening=W)[0] > 0.0


@pytest.mark.parametrize("c", [0.015, 0.03, 0.1, 0.4, 0.8])
def test_closed_form(c):
    e = c - C0
    es = e * e / (2 * W) if e < W else e - W / 2
    expected = L0 * np.sqrt((1 - C0) ** 2 - (1 - C0 - es) ** 2)
    assert h_of_c([c], threshold=C0, softening=W)[0] == pytest.approx(expected, rel=1e-12)


def test_paper_law_without_threshold_and_softening():
    lam = np.linspace(0.05, 1.0, 20)
    assert np.allclose(bulge_height(lam, L0), L0 * np.sqrt(1 - lam**2), rtol=0, atol=1e-15)


def test_monotone_and_not_saturated_up_to_40_percent():
    c = np.linspace(C0, 0.95, 4000)
    cap = L0  # the expressive default: gain x bandSize
    h = h_of_c(c, threshold=C0, softening=W, cap=cap)
    assert np.all(np.diff(h) > 0)  # strictly increasing beyond the threshold
    assert h[-1] < cap  # the band-derived cap is never reached
    h40 = h_of_c([0.4], threshold=C0, softening=W, cap=cap)[0]
    # at 40 % the bulge is still growing with a slope comparable to l0 (no plateau)
    slope40 = (h_of_c([0.401], threshold=C0, softening=W, cap=cap)[0] - h40) / 1e-3
    assert slope40 > 0.5 * L0
    assert h40 == pytest.approx(L0 * np.sqrt(0.99**2 - (0.99 - (0.39 - 0.01)) ** 2), rel=1e-12)


def test_finite_slope_at_the_threshold():
    limit = L0 * np.sqrt((1 - C0) / W)
    for eps in (1e-5, 1e-6, 1e-7):
        s = h_of_c([C0 + eps], threshold=C0, softening=W)[0] / eps
        assert s == pytest.approx(limit, rel=1e-3)
    # and it is the largest slope anywhere: no infinite slope at the onset
    c = np.linspace(0.0, 0.9, 200001)
    slopes = np.diff(h_of_c(c, threshold=C0, softening=W)) / np.diff(c)
    assert slopes.max() <= limit * (1 + 1e-6)
    # the paper's law, by contrast, has an unbounded slope at λ = 1
    assert bulge_height(np.array([1 - 1e-8]), L0)[0] / 1e-8 > 1e3


def test_softened_excess_is_c1():
    e = np.array([0.0, W / 2, W - 1e-9, W + 1e-9, 3 * W])
    es = softened_excess(C0 + e, C0, W)
    assert es[0] == 0 and es[1] == pytest.approx(W / 8)
    assert es[2] == pytest.approx(es[3], abs=1e-8)
    assert es[4] == pytest.approx(2.5 * W)


def test_gain_and_cap():
    h = h_of_c([0.2], threshold=C0, softening=W)[0]
    assert h_of_c([0.2], threshold=C0, softening=W, gain=0.5)[0] == pytest.approx(0.5 * h)
    assert h_of_c([0.2], threshold=C0, softening=W, cap=0.01)[0] == 0.01


def test_smoothing_matrix_rows_average_the_disc():
    rng = np.random.default_rng(1)
    cent = np.c_[rng.uniform(0, 10, (500, 2)), np.zeros(500)]
    area = rng.uniform(0.5, 1.5, 500)
    q = np.array([[5.0, 5.0, 0.0], [50.0, 0.0, 0.0]])
    m = smoothing_matrix(q, cent, area, 2.0)
    assert m.shape == (2, 500)
    assert m[0].sum() == pytest.approx(1.0) and m[1].sum() == 0.0  # nobody near the 2nd
    r = np.linalg.norm(cent - q[0], axis=1)
    row = m[0].toarray().ravel()
    assert np.all(row[r >= 2.0] == 0) and np.all(row[r < 1.9] > 0)
    k = area * np.clip(1 - (r / 2.0) ** 2, 0, None) ** 2
    assert np.allclose(row, k / k.sum())
    # a linear field is reproduced at the centre of a symmetric disc only on average;
    # a constant field exactly
    assert m[0] @ np.full(500, 3.0) == pytest.approx(3.0)
    # groups: only the query's own group is averaged
    g = (cent[:, 0] > 5).astype(int)
    mg = smoothing_matrix(q[:1], cent, area, 2.0, query_group=np.array([1]), group=g)
    assert np.all(mg.toarray().ravel()[g == 0] == 0)


def sheet(n=40):
    x = np.linspace(0, 4.0, n + 1)
    xx, yy = np.meshgrid(x, x)
    pts = np.stack([xx, yy, np.zeros_like(xx)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    v0 = (i * (n + 1) + j).ravel()
    q = np.stack([v0, v0 + 1, v0 + n + 2, v0 + n + 1], 1)
    tris = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    uv = pts[:, :2] / 4.0
    return pts, tris, uv[tris]


def test_spatial_smoothing_of_the_strain_across_a_wrinkle():
    from usdskin_wrinkles.core.mechanics.bulge import CurveProbe

    pts, tris, tri_uv = sheet()
    line = np.stack([np.linspace(0.2, 0.8, 60), np.full(60, 0.5)], 1)  # along s
    raw = CurveProbe(line, pts, tris, tri_uv)
    smooth = CurveProbe(line, pts, tris, tri_uv)
    smooth.set_smoothing(pts, 0.5)
    # uniform compression across the line (y) by 0.8: smoothing a constant is exact
    squash = pts * [1.0, 0.8, 1.0]
    assert np.allclose(raw.stretch(squash), 0.8, atol=1e-12)
    assert np.allclose(smooth.stretch(squash), 0.8, atol=1e-12)
    # per-vertex noise of ±0.05 % of an edge: smoothing over 0.5 units averages it out
    rng = np.random.default_rng(3)
    noisy = squash + rng.normal(scale=0.1 * 5e-4, size=pts.shape) * [1, 1, 0]
    err_raw = np.abs(raw.stretch(noisy) - 0.8).max()
    err_smooth = np.abs(smooth.stretch(noisy) - 0.8).max()
    assert err_smooth < 0.3 * err_raw
    # radius 0 is off
    smooth.set_smoothing(pts, 0.0)
    assert np.array_equal(smooth.stretch(noisy), raw.stretch(noisy))

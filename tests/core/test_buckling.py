"""Buckling wavelength, onset and amplitude (Cerda & Mahadevan 2003), closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from usdskin_wrinkles.core.mechanics import buckling as B


def test_wavelength_is_2pi_b_over_k_to_the_quarter():
    # λ = 2π (2B/K)^¼ with B = Ē_f t³/12 and the half-space K = Ē_s k/2, k = 2π/λ
    t, ef, es = 0.4, 30.0, 1.0
    lam = float(B.wavelength(t, ef / es))
    bend = ef * t ** 3 / 12.0
    k_found = es * (2 * np.pi / lam) / 2.0
    assert lam == pytest.approx(2 * np.pi * (2 * bend / k_found) ** 0.25, rel=1e-12)
    # it minimises the buckling load B k² + K(k)/k² over k
    ks = np.linspace(0.5, 2, 2001) * 2 * np.pi / lam
    load = bend * ks ** 2 + es * ks / 2 / ks ** 2
    assert 2 * np.pi / ks[np.argmin(load)] == pytest.approx(lam, rel=2e-3)
    # scaling: λ ∝ t, λ ∝ r^⅓
    assert B.wavelength(2 * t, 30.0) == pytest.approx(2 * lam)
    assert B.wavelength(t, 8 * 30.0) == pytest.approx(2 * lam)
    assert B.half_wavelength(t, 30.0) == pytest.approx(lam / 2)


def test_onset_and_amplitude_limits():
    t, r = 0.35, 30.0
    lam = float(B.wavelength(t, r))
    ec = float(B.onset_strain(r))
    assert ec == pytest.approx(0.25 * (3 / r) ** (2 / 3))
    # no wrinkle up to the onset
    assert B.amplitude(lam, ec, ec) == 0.0
    assert B.amplitude(lam, 0.5 * ec, ec) == 0.0
    # film on substrate: A = t sqrt(Δ/ε_c − 1)
    for d in (0.06, 0.1, 0.3):
        assert B.amplitude(lam, d, ec) == pytest.approx(t * np.sqrt(d / ec - 1))
    # far from the onset: Cerda–Mahadevan A ≈ (λ/π)√Δ
    assert B.amplitude(lam, 0.3, 0.0) == pytest.approx(lam / np.pi * np.sqrt(0.3))


def test_amplitude_is_inextensibility_of_a_sinusoid():
    lam, d = 5.0, 0.02
    a = float(B.amplitude(lam, d))
    x = np.linspace(0, lam, 200001)
    y = a * np.cos(2 * np.pi * x / lam)
    arc = np.sum(np.hypot(np.diff(x), np.diff(y)))
    # arc length over the chord: 1 + Δ to first order (π²A²/λ² = Δ)
    assert arc / lam - 1 == pytest.approx(d, rel=0.02)


def test_fold_rise_is_the_paper_relation_over_half_a_wavelength():
    lam = 6.0
    l0 = lam / 2
    for d in (0.0, 0.01, 0.2, 0.7, 1.0):
        rise = float(B.fold_rise(lam, d))
        chord = (1 - d) * l0
        assert l0 ** 2 == pytest.approx(chord ** 2 + rise ** 2)
    # small compression: (λ/√2)√Δ, 11 % above the sinusoid's valley-to-crest 2A
    small = 1e-6
    assert B.fold_rise(lam, small) == pytest.approx(lam / np.sqrt(2) * np.sqrt(small), rel=1e-5)
    ratio = B.fold_rise(lam, small) / (2 * B.amplitude(lam, small))
    assert ratio == pytest.approx(np.pi / (2 * np.sqrt(2)), rel=1e-5)
    # full compression: bounded by l0
    assert B.fold_rise(lam, 1.0) == pytest.approx(l0)


@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan])
def test_non_positive_inputs_are_refused(bad):
    with pytest.raises(ValueError, match="must be > 0"):
        B.wavelength(bad, 30.0)
    with pytest.raises(ValueError, match="must be > 0"):
        B.wavelength(0.3, bad)

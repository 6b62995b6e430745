"""Buckling of the skin: wrinkle wavelength, onset strain and amplitude.

The skin is modelled as a stiff layer (thickness ``t``, plane-strain modulus ``Ē_f``)
bonded to a soft substrate (plane-strain modulus ``Ē_s``), the classic film on a
compliant foundation. Cerda & Mahadevan (Phys. Rev. Lett. 90, 074302, 2003) give the
wavelength of any wrinkle as the scaling law ``λ ∝ (B/K)^¼`` with the bending stiffness
``B = Ē_f·t³/12`` and the stiffness ``K`` of the "elastic foundation". For a foundation
that is an elastic half-space, ``K = Ē_s·k/2`` at the wave number ``k = 2π/λ``; the
wavelength that minimises the buckling load ``B·k² + K/k²`` satisfies ``B·k⁴ = K/2``,
i.e. ``λ = 2π·(2B/K)^¼``, which is the standard result

    λ = 2π·t·(Ē_f / (3·Ē_s))^⅓                                   (:func:`wavelength`)

with the stiffness ratio ``r = Ē_f/Ē_s``. The same balance of bending and substrate
energy gives the critical (onset) compression

    ε_c = ¼·(3/r)^⅔                                               (:func:`onset_strain`)

and, beyond it, inextensibility of the buckled layer fixes the amplitude: a wrinkle
``y = A·cos(2πx/λ)`` is ``π²A²/λ²`` longer than its chord, so a compression ``Δ`` taken
up by the wrinkles (beyond the onset) gives

    A = (λ/π)·sqrt(Δ − ε_c)                                       (:func:`amplitude`)

(``= t·sqrt(Δ/ε_c − 1)``, the film-on-substrate result; far from the onset it is the
Cerda–Mahadevan ``A ≈ (λ/π)·√Δ``). The paper's own relation ``l0² = l² + d²``
(§3.2.1, Fig. 13), applied over half a wavelength ``l0 = λ/2`` compressed to
``l = (1 − Δ)·l0``, is the straight-sided fold (:func:`fold_rise`): its valley-to-crest
rise is ``d = l0·sqrt(Δ·(2 − Δ))``, ``≈ (λ/√2)·√Δ`` for small ``Δ`` (11 % above the
sinusoid's valley-to-crest ``2A``: a straight fold is shorter than a curved one of
the same height) and bounded by ``l0`` at full compression. The bake uses the paper's
relation (``core.mechanics.bulge.bulge_height`` with ``bandSize = λ/2`` and the onset
as its threshold); docs/look.md states the model.

Pure numpy; lengths in any one unit.
"""

from __future__ import annotations

import numpy as np

__all__ = ["wavelength", "onset_strain", "amplitude", "fold_rise", "half_wavelength"]


def _positive(name: str, value: np.ndarray) -> np.ndarray:
    v = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise ValueError(f"{name} must be > 0, got {value}")
    return v


def wavelength(thickness: float | np.ndarray, stiffness_ratio: float | np.ndarray
               ) -> np.ndarray:
    """Wrinkle wavelength ``λ = 2π·t·(r/3)^⅓`` (module doc), in the unit of ``t``.

    Args:
        thickness: ``t`` of the stiff skin layer (> 0), any shape.
        stiffness_ratio: ``r = Ē_f/Ē_s`` (> 0), broadcast with ``thickness``.

    Example (``r = 24``: ``(r/3)^⅓ = 2``, so ``λ = 4π·t``)::

        >>> import math
        >>> from usdskin_wrinkles.core.mechanics.buckling import wavelength
        >>> float(wavelength(1.0, 24.0)) == 4 * math.pi
        True
        >>> wavelength([0.5, 1.0], 24.0).tolist() == [2 * math.pi, 4 * math.pi]
        True
    """
    t = _positive("thickness", thickness)
    r = _positive("stiffness ratio", stiffness_ratio)
    return 2.0 * np.pi * t * np.cbrt(r / 3.0)


def half_wavelength(thickness: float | np.ndarray, stiffness_ratio: float | np.ndarray
                    ) -> np.ndarray:
    """``λ/2``: the band half-width (``bandSize``), the paper's ``l0``."""
    return 0.5 * wavelength(thickness, stiffness_ratio)


def onset_strain(stiffness_ratio: float | np.ndarray) -> np.ndarray:
    """Critical compressive strain ``ε_c = ¼·(3/r)^⅔`` of the layer (unitless).

    Example (``r = 24``: ``ε_c = ¼·(1/8)^⅔ = ¼·¼``)::

        >>> from usdskin_wrinkles.core.mechanics.buckling import onset_strain
        >>> round(float(onset_strain(24.0)), 12)
        0.0625
    """
    r = _positive("stiffness ratio", stiffness_ratio)
    return 0.25 * np.cbrt(3.0 / r) ** 2


def amplitude(wavelength_: float | np.ndarray, compression: np.ndarray,
              onset: float = 0.0) -> np.ndarray:
    """Sinusoid amplitude ``A = (λ/π)·sqrt(max(Δ − ε_c, 0))`` from inextensibility.

    Args:
        wavelength_: ``λ`` (> 0).
        compression: ``(...)`` compression ``Δ`` taken up by the wrinkles (the drive).
        onset: ``ε_c`` (≥ 0): no wrinkle below it.

    Returns:
        ``(...)`` ``A`` (half the valley-to-crest height), unit of ``λ``.
    """
    lam = _positive("wavelength", wavelength_)
    e = np.clip(np.asarray(compression, np.float64) - float(onset), 0.0, None)
    return lam / np.pi * np.sqrt(e)


def fold_rise(wavelength_: float | np.ndarray, compression: np.ndarray) -> np.ndarray:
    """The paper's ``l0² = l² + d²`` over half a wavelength: ``d = l0·sqrt(Δ(2 − Δ))``.

    ``l0 = λ/2``, ``l = (1 − Δ)·l0``; ``Δ`` clipped to [0, 1]. Valley-to-crest rise,
    unit of ``λ``: ``≈ (λ/√2)·√Δ`` for small ``Δ``, ``l0`` at ``Δ = 1``.

    Example (``λ = 2``, so ``l0 = 1``: no rise uncompressed, ``l0`` fully compressed,
    ``sqrt(0.75)`` at ``Δ = ½``)::

        >>> from usdskin_wrinkles.core.mechanics.buckling import fold_rise
        >>> fold_rise(2.0, [0.0, 1.0]).tolist()
        [0.0, 1.0]
        >>> bool(fold_rise(2.0, 0.5) == 0.75 ** 0.5)
        True
    """
    l0 = 0.5 * _positive("wavelength", wavelength_)
    d = np.clip(np.asarray(compression, np.float64), 0.0, 1.0)
    return l0 * np.sqrt(d * (2.0 - d))

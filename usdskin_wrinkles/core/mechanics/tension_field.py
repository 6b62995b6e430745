"""Tension-field criterion: where the skin wrinkles, and how much (paper §3.2.1).

The paper's skin "can not support negative stresses, and hence buckles easily" (§3.2.1,
its ref. [15]): a plane-stress membrane that carries no compression. With engineering
principal strains ``ε1 ≥ ε2`` and the Poisson ratio ``ν``, plane-stress Hooke gives the
principal stresses (``E`` Young's modulus)::

    σ1 = E/(1−ν²)·(ε1 + ν·ε2),      σ2 = E/(1−ν²)·(ε2 + ν·ε1)

so the minor stress is compressive exactly where ``ε2 + ν·ε1 < 0``. A membrane that
cannot carry it wrinkles there instead (tension-field theory):

- **taut** (``ε2 + ν·ε1 ≥ 0``): both stresses ≥ 0, no wrinkle. A uniaxial stretch
  ``ε1 > 0`` with its free Poisson contraction ``ε2 = −ν·ε1`` is taut: the skin
  contracts sideways, it does not wrinkle.
- **wrinkled** (``ε2 + ν·ε1 < 0`` and ``ε1 + ν·ε2 ≥ 0``): uniaxial tension along the
  first principal direction; wrinkles run along it. The fibres across the wrinkles
  would contract to ``−ν·ε1`` under that tension; they contract to ``ε2`` instead, and
  the excess ``−(ε2 + ν·ε1)`` is taken up by the wrinkles.
- **slack** (``ε1 + ν·ε2 < 0``): both stresses would be compressive.

The **drive** is that excess contraction::

    drive = max(0, −(ε2 + ν·ε1)) = −σ2·(1 − ν²)/E  where σ2 < 0, else 0

(:func:`wrinkle_drive`): 0 under uniaxial stretch with free Poisson contraction, the
full compression ``c`` under uniaxial compression ``(ε1, ε2) = (0, −c)``, and
``c·(1 + ν)`` under equal biaxial compression. In the wrinkled state it is exactly the
shortening absorbed by the buckled skin; in the slack state it continues the stress
criterion (and exceeds the geometric shortening ``−ε2`` by ``ν·|ε1|``).

The wrinkling strain across a line: the shortening the wrinkles absorb is the tensor
``drive · e2 ⊗ e2`` (``e2`` the unit direction of ``ε2``), so a wrinkle curve whose
across direction is the unit vector ``n`` sees ``drive · (n·e2)²``
(:func:`across_drive`): the full drive when the curve runs along the tension (across
the compression), 0 when it runs along the compression.

Pure numpy; arrays of any shape (broadcast).
"""

from __future__ import annotations

import numpy as np

from usdskin_wrinkles.core.mechanics.strain import tension_field_state

__all__ = ["wrinkle_drive", "tension_field_class", "across_drive"]


def wrinkle_drive(eps1: np.ndarray, eps2: np.ndarray, poisson: float) -> np.ndarray:
    """Excess contraction beyond Poisson, ``max(0, −(ε2 + ν·ε1))`` (module doc).

    Args:
        eps1, eps2: engineering principal strains ``λ − 1`` (``ε1 ≥ ε2``), any shape
            (broadcast together).
        poisson: Poisson ratio ``ν`` of the plane-stress skin, in [0, 0.5).

    Returns:
        ``drive`` (float64, the broadcast shape), ≥ 0, exactly 0 on taut skin.

    Example (``ν = 0.25``: uniaxial compression ``c = 0.5`` gives ``c``, equal biaxial
    compression gives ``c·(1 + ν)``, a stretch with its free Poisson contraction
    ``ε2 = −ν·ε1`` gives 0)::

        >>> from usdskin_wrinkles.core.mechanics.tension_field import wrinkle_drive
        >>> wrinkle_drive([0.0, -0.5], [-0.5, -0.5], 0.25).tolist()
        [0.5, 0.625]
        >>> bool(wrinkle_drive(0.5, -0.125, 0.25) == 0)
        True
    """
    e1 = np.asarray(eps1, dtype=np.float64)
    e2 = np.asarray(eps2, dtype=np.float64)
    return np.maximum(-(e2 + float(poisson) * e1), 0.0)


def tension_field_class(eps1: np.ndarray, eps2: np.ndarray, poisson: float) -> np.ndarray:
    """TAUT / WRINKLED / SLACK (int8, the broadcast shape) from the principal strains.

    The state of :func:`..strain.tension_field_state` applied to the plane-stress
    principal stresses ``∝ (ε1 + ν·ε2, ε2 + ν·ε1)``: WRINKLED exactly where
    :func:`wrinkle_drive` > 0 and ``ε1 + ν·ε2 ≥ 0``, SLACK where ``ε1 + ν·ε2 < 0``.
    (``StrainAnalyzer``'s per-face state applies the same test to the Green–Lagrange
    principal values ``½(λ² − 1)``; the two agree to first order in the strain.)
    """
    e1, e2 = np.broadcast_arrays(np.asarray(eps1, np.float64), np.asarray(eps2, np.float64))
    nu = float(poisson)
    stress = np.stack([(e1 + nu * e2).ravel(), (e2 + nu * e1).ravel()], axis=1)
    return tension_field_state(stress).reshape(e1.shape)


def across_drive(drive: np.ndarray, e2_dir: np.ndarray, across: np.ndarray) -> np.ndarray:
    """Wrinkling strain ``drive·(n·e2)²`` across a line (module doc).

    Args:
        drive: ``(...)`` :func:`wrinkle_drive`.
        e2_dir: ``(..., k)`` unit direction of the minor principal strain.
        across: ``(..., k)`` unit direction across the line.

    Returns:
        ``(...)`` ≥ 0, at most ``drive``.
    """
    c = np.einsum("...i,...i->...", np.asarray(e2_dir, np.float64),
                  np.asarray(across, np.float64))
    return np.asarray(drive, np.float64) * np.clip(c * c, 0.0, 1.0)

"""Tension-field criterion (paper §3.2.1: skin carries no compression), closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from usdskin_wrinkles.core.mechanics import strain as S
from usdskin_wrinkles.core.mechanics.strain import SLACK, TAUT, WRINKLED
from usdskin_wrinkles.core.mechanics.tension_field import (
    across_drive,
    tension_field_class,
    wrinkle_drive,
)

NU = 0.45


@pytest.mark.parametrize("stretch", [0.01, 0.1, 0.4])
def test_uniaxial_stretch_with_free_poisson_contraction_gives_no_drive(stretch):
    e1, e2 = stretch, -NU * stretch
    assert wrinkle_drive(e1, e2, NU) == 0.0
    assert tension_field_class(e1, e2, NU) == TAUT
    # the raw strain criterion would call it compressed: the drive does not
    assert e2 < 0


@pytest.mark.parametrize("c", [0.01, 0.2, 0.6])
def test_uniaxial_compression_gives_the_full_drive(c):
    assert wrinkle_drive(0.0, -c, NU) == pytest.approx(c)
    # the stress of plane-stress Hooke, times (1 − ν²)/E, is the drive
    sig = S.principal_stresses(S.plane_stress(np.array([[0.0, -c, 0.0]]), 1.0, NU))[0]
    assert -sig[1] * (1 - NU * NU) == pytest.approx(c)


def test_biaxial_closed_forms():
    c = 0.1
    # equal biaxial compression: slack, drive c(1 + ν)
    assert wrinkle_drive(-c, -c, NU) == pytest.approx(c * (1 + NU))
    assert tension_field_class(-c, -c, NU) == SLACK
    # biaxial tension: taut
    assert wrinkle_drive(0.1, 0.05, NU) == 0.0
    # stretch along 1 with more than the Poisson contraction along 2: wrinkled,
    # the excess −(ε2 + ν ε1)
    e1, e2 = 0.1, -0.2
    assert wrinkle_drive(e1, e2, NU) == pytest.approx(0.2 - NU * 0.1)
    assert tension_field_class(e1, e2, NU) == WRINKLED
    # ν = 0: the drive is the compression itself
    assert wrinkle_drive(0.3, -0.2, 0.0) == pytest.approx(0.2)


def test_classification_agrees_with_the_stress_states_and_broadcasts():
    rng = np.random.default_rng(3)
    a, b = rng.uniform(-0.3, 0.3, (2, 4, 50))
    e1, e2 = np.maximum(a, b), np.minimum(a, b)
    cls = tension_field_class(e1, e2, NU)
    assert cls.shape == (4, 50)
    sig = S.principal_stresses(S.plane_stress(
        np.stack([e1.ravel(), e2.ravel(), np.zeros(e1.size)], 1), 1.0, NU))
    assert (cls.ravel() == S.tension_field_state(sig)).all()
    d = wrinkle_drive(e1, e2, NU)
    assert d.shape == (4, 50)
    assert ((d > 0) == (cls != TAUT)).all()
    assert np.allclose(d, np.maximum(-sig[:, 1].reshape(4, 50) * (1 - NU * NU), 0.0))


def test_across_drive_projects_the_wrinkling_strain():
    e2 = np.array([[0.0, 1.0]])
    ang = np.radians([0.0, 30.0, 90.0])
    n = np.stack([np.sin(ang), np.cos(ang)], 1)  # angle from e2
    got = across_drive(np.full(3, 0.2), np.repeat(e2, 3, 0), n)
    assert np.allclose(got, 0.2 * np.cos(ang) ** 2)

"""Contact parameters derived from the physics of one impact
(``mill.contact_parameters``, millRun's defaults): each derived value does
what its docstring promises, measured independently of how it was found."""

import math

import numpy as np
import pytest

import mill
from conftest import RHO

KN, R = 5e7, 3e-3
M_EFF = 0.5 * RHO * math.pi * R ** 2  # two equal grains


def collide(kn, gn, m_eff, v, steps=20000):
    """Restitution of a head-on collision integrated here with a fine
    semi-implicit Euler step, independent of mill.restitution's Verlet loop."""
    tc = mill.hertz_contact_time(kn, m_eff, v)
    h = tc / steps
    x, u = 0.0, v  # overlap and its rate
    while True:
        force = max(0.0, kn * max(x, 0.0) ** 1.5 + gn * u) if x > 0 else 0.0
        u -= h * force / m_eff
        x += h * u
        if x < 0:
            return -u / v


@pytest.mark.parametrize("e", [0.3, 0.5, 0.9])
def test_derived_normal_viscosity_gives_the_asked_restitution(e):
    (kn, gn), (kt, gt, mu) = mill.contact_parameters(KN, M_EFF, 1.0, e=e)
    # the integrator's error at tc/20000 is ~1e-4 of e; bisection stops far below
    assert collide(kn, gn, M_EFF, 1.0) == pytest.approx(e, abs=2e-3)


def test_derived_tangential_spring_is_two_sevenths_of_the_hertz_slope_at_peak_overlap():
    """kt = 2/7 d fn/d overlap at the largest overlap of the reference impact,
    the overlap found here from energy: 2/5 kn d^2.5 = m* v^2 / 2."""
    (kn, gn), (kt, gt, mu) = mill.contact_parameters(KN, M_EFF, 2.0)
    peak = (1.25 * M_EFF * 2.0 ** 2 / KN) ** 0.4
    slope = 1.5 * KN * math.sqrt(peak)
    assert kt == pytest.approx(2.0 / 7.0 * slope, rel=1e-12)
    assert gt == pytest.approx(0.5 * gn, rel=1e-15) and mu == 0.5


def test_given_parameters_are_kept_and_an_elastic_contact_has_no_dashpot():
    param = mill.contact_parameters(KN, M_EFF, gn=3.0, kt=1e4, gt=0.2, mu=0.1)
    assert param == [[KN, 3.0], [1e4, 0.2, 0.1]]
    (kn, gn), (kt, gt, mu) = mill.contact_parameters(KN, M_EFF, e=1.0)
    assert gn == 0.0 and gt == 0.0


def test_tangential_period_of_a_disk_pair_is_close_to_the_normal_one():
    """With kt = 2/7 of the linearised normal stiffness, a disk pair's
    tangential period 2 pi sqrt(m*/(3 kt)) is sqrt(7/6) of the linear normal
    period 2 pi sqrt(m*/k_lin), as tangential_stiffness's docstring says."""
    (kn, gn), (kt, gt, mu) = mill.contact_parameters(KN, M_EFF)
    k_lin = mill.linearised_normal_stiffness(KN, M_EFF, 1.0)
    ratio = np.sqrt(M_EFF / (3 * kt)) / np.sqrt(M_EFF / k_lin)
    assert ratio == pytest.approx(math.sqrt(7.0 / 6.0), rel=1e-12)

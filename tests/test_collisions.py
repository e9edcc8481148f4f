"""Collision physics of mill.py checked against analytic results, conservation
laws and an independent reference integration.

Conventions (mill.py's module docstring): 2D disks per metre of depth,
m = rho pi r^2, I = m r^2 / 2; spins positive counter-clockwise; a contact's
normal n points from j (grain or segment) towards grain i, its tangent is
t = (-n_y, n_x); dn < 0 is an overlap.

The analytic Hertz results used throughout (m* x'' = -kn x^1.5, x the
overlap, x'(0) = v), from energy conservation m* x'^2 / 2 + (2/5) kn x^(5/2)
= m* v^2 / 2:

    delta_max = (5 m* v^2 / (4 kn))^(2/5)
    t_c = 2 int_0^delta_max dx / x' = 2 delta_max / v * int_0^1 du / sqrt(1 - u^(5/2))
        = 2 (5/4)^(2/5) I (m*/kn)^(2/5) v^(-1/5),   I = int_0^1 du / sqrt(1 - u^(5/2))

I is computed here by Gauss-Legendre quadrature, not taken from mill's
closed form (2/5) B(2/5, 1/2), so that the tests check mill's helpers and
constant rather than repeat them.
"""

import functools
import math

import numpy as np
import pytest

import mill
from conftest import (G, RHO, box_gas, disk_inertia, disk_mass, effective_mass,
                      frictionless, polygon_drum, rectangle_box, square_box, tangent)


def hertz_integral(n):
    """I = int_0^1 du / sqrt(1 - u^(5/2)) by n-point Gauss-Legendre.

    u = 1 - s^2 removes the inverse square root at u = 1 (there
    1 - u^(5/2) ~ (5/2) s^2, so du / sqrt(...) ~ 2 ds / sqrt(5/2)), leaving
    an integrand analytic but for an s = 1 term in (1 - s)^(5/2): the error
    falls as n^-7.  1 - (1 - s^2)^(5/2) is formed as -expm1(2.5 log1p(-s^2))
    so that it keeps its digits at small s."""
    s, w = np.polynomial.legendre.leggauss(n)
    s, w = 0.5 * (s + 1.0), 0.5 * w  # [-1, 1] -> [0, 1]
    return float(np.sum(w * 2.0 * s / np.sqrt(-np.expm1(2.5 * np.log1p(-s * s)))))


HERTZ_TC = 2.0 * 1.25 ** 0.4 * hertz_integral(200)  # 3.21807


def analytic_contact_time(kn, m_eff, v):
    return HERTZ_TC * (m_eff / kn) ** 0.4 * v ** -0.2


def analytic_max_overlap(kn, m_eff, v):
    # All the kinetic energy m* v^2 / 2 stored in the spring: (2/5) kn delta^(5/2).
    return (0.5 * m_eff * v ** 2 / (0.4 * kn)) ** 0.4


def beta(gn, kn, m_eff, v):
    """The one dimensionless group of m* x'' = -kn x^1.5 - gn x', x'(0) = v."""
    return gn * kn ** -0.4 * m_eff ** -0.6 * v ** -0.2


def test_hertz_time_constant_equals_quadrature_of_the_impact_integral():
    """mill.HERTZ_TIME_CONSTANT (and the 3.2181 its docs quote) against
    2 (5/4)^(2/5) I, I by quadrature.  Doubling the points from 100 to 200
    changes I by under 1e-13 (the n^-7 convergence makes the 200-point
    error far smaller still, down to round-off ~1e-15), so rel 1e-12 is
    ten times the quadrature's error bound."""
    assert abs(hertz_integral(100) - hertz_integral(200)) < 1e-13
    assert mill.HERTZ_TIME_CONSTANT == pytest.approx(HERTZ_TC, rel=1e-12)
    assert HERTZ_TC == pytest.approx(3.2181, abs=5e-5)  # the quoted 4 decimals
    # And mill's function scales as (m*/kn)^(2/5) v^(-1/5), over decades.
    for kn, m_eff, v in [(1e9, 3.9e-3, 1.0), (3e7, 0.2, 0.05), (1e12, 1e-6, 30.0)]:
        assert mill.hertz_contact_time(kn, m_eff, v) == pytest.approx(
            analytic_contact_time(kn, m_eff, v), rel=1e-12)


def test_hertz_max_overlap_function_stores_the_impact_energy_in_the_spring():
    """At the largest overlap the whole kinetic energy m* v^2 / 2 is in the
    spring, int_0^delta kn x^1.5 dx = (2/5) kn delta^(5/2): mill's helper
    must satisfy that balance to round-off, over decades of kn, m* and v."""
    for kn, m_eff, v in [(1e9, 3.9e-3, 1.0), (3e7, 0.2, 0.05), (1e12, 1e-6, 30.0)]:
        delta = mill.hertz_max_overlap(kn, m_eff, v)
        assert 0.4 * kn * delta ** 2.5 == pytest.approx(0.5 * m_eff * v ** 2, rel=1e-12)


# ------------------------------------------------------ binary collisions ---

@functools.lru_cache(maxsize=None)
def binary_collision(r1, r2, rho1, rho2, v, kn, gn, steps_per_tc=100, angle=0.0, lead=3.3):
    """Two free grains approaching head-on along the direction ``angle`` with
    relative speed v, in the centre-of-mass frame, no gravity, no friction;
    they touch after ``lead`` steps of free flight.

    Returns a dict: contact duration (dn = 0 crossings interpolated linearly
    between steps), largest overlap, restitution (separation speed / approach
    speed), analytic t_c, and whether the contact existed exactly at the steps
    where the centres overlap.
    """
    m1, m2 = disk_mass(r1, rho1), disk_mass(r2, rho2)
    m_eff = effective_mass(m1, m2)
    tc = analytic_contact_time(kn, m_eff, v)
    dt = tc / steps_per_tc
    u = np.array([math.cos(angle), math.sin(angle)])
    gap0 = lead * v * dt
    x = np.array([[0.01, -0.02], [0.01, -0.02]]) + np.outer([0.0, r1 + r2 + gap0], u)
    vel = np.outer([v * m2 / (m1 + m2), -v * m1 / (m1 + m2)], u)
    sim = mill.Simulation(x, vel, np.zeros(2), np.array([r1, r2]), np.array([rho1, rho2]),
                          [], frictionless(kn, gn), dt, gravity=(0.0, 0.0))

    def gap():
        return float(np.hypot(*(sim.x[1] - sim.x[0]))) - r1 - r2

    times, gaps, has_contact, dn_records = [0.0], [gap()], [len(sim.contacts()) > 0], []
    while True:
        sim.step(1)
        times.append(sim.view().time)
        gaps.append(gap())
        recs = sim.contacts()
        has_contact.append(len(recs) > 0)
        if recs:
            dn_records.append((recs[0][2][0], gaps[-1]))
        if gaps[-1] > 0 and min(gaps) < 0:
            break
        assert len(times) < 100 * steps_per_tc, "the grains never separated"
    times, gaps = np.array(times), np.array(gaps)
    inside = np.flatnonzero(gaps < 0)
    a, b = inside[0], inside[-1]
    t_in = times[a - 1] + (times[a] - times[a - 1]) * gaps[a - 1] / (gaps[a - 1] - gaps[a])
    t_out = times[b] + (times[b + 1] - times[b]) * gaps[b] / (gaps[b] - gaps[b + 1])
    v_sep = float((sim.v[1] - sim.v[0]) @ u)
    return dict(duration=t_out - t_in, max_overlap=-gaps.min(), e=v_sep / v, tc=tc,
                delta_max=analytic_max_overlap(kn, m_eff, v), m_eff=m_eff,
                contact_matches_overlap=bool(np.array_equal(np.array(has_contact),
                                                            gaps < 0)),
                dn_records=dn_records, spins=sim.w.copy())


HERTZ_CASES = {
    # r1, r2, rho1, rho2, relative speed, kn, direction of the line of centres
    "equal": (1e-3, 1e-3, RHO, RHO, 1.0, 1e9, 0.0),
    "unequal": (1e-3, 2e-3, RHO, 7800.0, 0.5, 1e9, 0.7),
}


@pytest.mark.parametrize("case", sorted(HERTZ_CASES))
def test_hertz_contact_time_matches_analytic(case):
    r1, r2, rho1, rho2, v, kn, angle = HERTZ_CASES[case]
    out = binary_collision(r1, r2, rho1, rho2, v, kn, 0.0, 100, angle)
    # Verlet's error on the duration is O((dt/t_c)^2) ~ 1e-4 at dt = t_c/100.
    assert out["duration"] == pytest.approx(out["tc"], rel=5e-3)


@pytest.mark.parametrize("case", sorted(HERTZ_CASES))
def test_hertz_max_overlap_matches_analytic(case):
    r1, r2, rho1, rho2, v, kn, angle = HERTZ_CASES[case]
    out = binary_collision(r1, r2, rho1, rho2, v, kn, 0.0, 100, angle)
    # Sampling the peak at steps of t_c/100 misses it by O((pi dt/t_c)^2/8) ~ 1e-4.
    assert out["max_overlap"] == pytest.approx(out["delta_max"], rel=5e-3)


@pytest.mark.parametrize("case", sorted(HERTZ_CASES))
def test_undamped_hertz_collision_is_elastic(case):
    r1, r2, rho1, rho2, v, kn, angle = HERTZ_CASES[case]
    out = binary_collision(r1, r2, rho1, rho2, v, kn, 0.0, 100, angle)
    # Velocity Verlet is symplectic: no energy drift through one impact.
    assert out["e"] == pytest.approx(1.0, abs=1e-3)
    # A central frictionless impact exerts no torque.
    np.testing.assert_array_equal(out["spins"], 0.0)


@pytest.mark.parametrize("case", sorted(HERTZ_CASES))
def test_contact_exists_exactly_while_grains_overlap(case):
    r1, r2, rho1, rho2, v, kn, angle = HERTZ_CASES[case]
    out = binary_collision(r1, r2, rho1, rho2, v, kn, 0.0, 100, angle)
    assert out["contact_matches_overlap"]
    dn, gap = np.array(out["dn_records"]).T
    np.testing.assert_allclose(dn, gap, rtol=0, atol=1e-12 * r1)


@pytest.mark.parametrize("case", sorted(HERTZ_CASES))
def test_hertz_contact_time_function_matches_measured_duration(case):
    """mill.hertz_contact_time must give the duration the simulator shows."""
    r1, r2, rho1, rho2, v, kn, angle = HERTZ_CASES[case]
    out = binary_collision(r1, r2, rho1, rho2, v, kn, 0.0, 100, angle)
    assert mill.hertz_contact_time(kn, out["m_eff"], v) == pytest.approx(out["duration"],
                                                                         rel=5e-3)


def test_stable_time_step_resolves_the_measured_contact_time():
    """stable_time_step (which millRun uses for its default dt) promises
    ``fraction`` of the Hertz contact time; with kt = 0 that is the only
    scale, so 30 default steps must span one measured impact."""
    r1, r2, rho1, rho2, v, kn, angle = HERTZ_CASES["equal"]
    out = binary_collision(r1, r2, rho1, rho2, v, kn, 0.0, 100, angle)
    dt = mill.stable_time_step(kn, 0.0, out["m_eff"], v)
    assert 30 * dt == pytest.approx(out["duration"], rel=5e-3)


@pytest.mark.parametrize("case", sorted(HERTZ_CASES))
def test_hertz_max_overlap_function_matches_measured_overlap(case):
    r1, r2, rho1, rho2, v, kn, angle = HERTZ_CASES[case]
    out = binary_collision(r1, r2, rho1, rho2, v, kn, 0.0, 100, angle)
    assert mill.hertz_max_overlap(kn, out["m_eff"], v) == pytest.approx(out["max_overlap"],
                                                                        rel=5e-3)


# ---------------------------------------------------------- linear dashpot ---

def rk4_restitution(b, n=20000):
    """Restitution of X'' = -max(0, X^1.5 + b X'), X(0) = 0, X'(0) = 1 (the
    dashpot impact in units delta* = (m* v^2/kn)^(2/5), tau = delta*/v), by
    classical RK4 with step HERTZ_TC/n.  Once the force has vanished X' is
    constant, so -X' at the step where X turns negative is e exactly."""
    def acc(x, u):
        return -max(0.0, max(x, 0.0) ** 1.5 + b * u)

    h = HERTZ_TC / n
    x, u = 0.0, 1.0
    for _ in range(100 * n):
        k1x, k1u = u, acc(x, u)
        k2x, k2u = u + 0.5 * h * k1u, acc(x + 0.5 * h * k1x, u + 0.5 * h * k1u)
        k3x, k3u = u + 0.5 * h * k2u, acc(x + 0.5 * h * k2x, u + 0.5 * h * k2u)
        k4x, k4u = u + h * k3u, acc(x + h * k3x, u + h * k3u)
        x_new = x + h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        u_new = u + h / 6 * (k1u + 2 * k2u + 2 * k3u + k4u)
        if x_new < 0:
            return -u_new
        x, u = x_new, u_new
    raise AssertionError("the reference impact never ended")


KN_DASH = 1e9
R_DASH = 1e-3


def equal_pair_m_eff():
    return disk_mass(R_DASH) / 2


def test_dashpot_restitution_depends_only_on_beta():
    """In units delta* = (m* v^2/kn)^(2/5), tau = delta*/v the impact obeys
    X'' = -max(0, X^1.5 + beta X'): two impacts with the same beta have the
    same e.  Collision A: equal grains; B: unequal sizes and densities, 4x
    stiffer, 5x slower, gn chosen for the same beta, touching at another
    phase of the step grid.  At dt = t_c/2000 the discretisation moves e by
    at most ~4e-4 (see the RK4 test), far below the 0.5% asked."""
    gn_a, v_a = 60.0, 1.0
    b = beta(gn_a, KN_DASH, equal_pair_m_eff(), v_a)
    e_a = binary_collision(R_DASH, R_DASH, RHO, RHO, v_a, KN_DASH, gn_a, 2000)["e"]
    r1, r2, rho1, rho2, kn_b, v_b = 1e-3, 1.5e-3, RHO, 7800.0, 4e9, 0.2
    m_eff_b = effective_mass(disk_mass(r1, rho1), disk_mass(r2, rho2))
    gn_b = b * kn_b ** 0.4 * m_eff_b ** 0.6 * v_b ** 0.2
    assert gn_b != pytest.approx(gn_a, rel=0.1)  # a genuinely different collision
    e_b = binary_collision(r1, r2, rho1, rho2, v_b, kn_b, gn_b, 2000, 2.0, 3.75)["e"]
    assert 0.3 < e_a < 0.8  # the dashpot matters
    assert e_b == pytest.approx(e_a, rel=5e-3)


def test_dashpot_restitution_rises_with_impact_speed():
    # beta ~ v^(-1/5): faster impacts are relatively less damped.
    speeds = [0.1, 0.3, 1.0, 3.0]
    e = [binary_collision(R_DASH, R_DASH, RHO, RHO, v, KN_DASH, 60.0)["e"] for v in speeds]
    assert np.all(np.diff(e) > 1e-2), e
    assert 0 < e[0] and e[-1] < 1


@pytest.mark.parametrize("gn", [20.0, 60.0])
def test_dashpot_restitution_matches_converged_rk4_reference(gn):
    b = beta(gn, KN_DASH, equal_pair_m_eff(), 1.0)
    e_ref = rk4_restitution(b)
    # The reference is converged: halving its step changes e by far less
    # than the tolerance below.
    assert rk4_restitution(b, 10000) == pytest.approx(e_ref, abs=1e-6)
    # First-order errors (the dashpot's force jumps to gn v at touch, and it
    # is fed the half-step velocity): over all phases of the touch within a
    # step, |e/e_ref - 1| <= 0.8% at dt = t_c/100 and <= 4.2e-4 at t_c/2000
    # (measured, beta = 0.42); allow 1e-3.
    e_sim = binary_collision(R_DASH, R_DASH, RHO, RHO, 1.0, KN_DASH, gn, 2000)["e"]
    assert e_sim == pytest.approx(e_ref, rel=1e-3)


def test_restitution_function_matches_rk4_reference():
    """mill.restitution (a helper the docs offer for choosing gn) against the
    independent RK4 reference, at beta = 0.42 (e ~ 0.52)."""
    m_eff = equal_pair_m_eff()
    e_ref = rk4_restitution(beta(60.0, KN_DASH, m_eff, 1.0))
    assert mill.restitution(KN_DASH, 60.0, m_eff, 1.0) == pytest.approx(e_ref, rel=1e-3)


# ----------------------------------------------------- sliding then rolling ---

def floor_frame(theta):
    """Unit vectors along (s) and normal to (n) a floor tilted by theta; s is
    the floor's 'rightwards' direction, n = z x s points into the grain side."""
    s = np.array([math.cos(theta), math.sin(theta)])
    n = np.array([-s[1], s[0]])
    return s, n


@pytest.mark.parametrize("theta, v0", [(0.0, 1.0), (0.6, -0.8)])
def test_sliding_disk_rolls_at_two_thirds_launch_speed(theta, v0):
    """A disk launched without spin along a floor slides, friction mu m g
    decelerates it (a = -mu g) and spins it up (alpha = 2 mu g a / r^2, a the
    lever arm to the contact point, the middle of the overlap: a = r - d/2
    for an overlap d) until the contact point is at rest, at
    t* = |v0|/(3 mu g) (to O(d/r)) with v = v0 / (1 + r^2/(2 a^2)) (2 v0/3
    for a rigid disk) and w = -v/a (clockwise for motion along +s: contact
    point velocity v_s + w a = 0 with the lever arm -a n)."""
    r, mu = 5e-3, 0.3
    m = disk_mass(r)
    s, n = floor_frame(theta)
    kn, kt = 1e9, 1e6
    overlap = (m * G / kn) ** (2 / 3)  # equilibrium: kn overlap^1.5 = m g
    k_lin = 1.5 * kn * math.sqrt(overlap)
    gn = math.sqrt(k_lin * m)  # half of critical normal damping
    gt = math.sqrt(kt * m / 3)  # half of critical, tangential mass m/3 for a disk
    dt = 2 * math.pi / math.sqrt(max(k_lin / m, 3 * kt / m)) / 60
    floor = [[[-s * 1.0, s * 1.0], [0.0, 0.0]]]
    sim = mill.Simulation(((r - overlap) * n)[None], np.zeros((1, 2)), np.zeros(1),
                          np.array([r]), RHO, floor, [[kn, gn], [kt, gt, mu]], dt,
                          gravity=tuple(-G * n))
    sim.step(200)  # settle on the floor
    assert len(sim.contacts()) == 1
    assert float(sim.x[0] @ n) == pytest.approx(r - overlap, rel=1e-6)
    sim.v[0] = v0 * s
    t0 = sim.view().time
    t_star = abs(v0) / (3 * mu * G)
    samples = []
    while sim.view().time - t0 < 1.3 * t_star:
        sim.step(10)
        samples.append((sim.view().time - t0, float(sim.v[0] @ s), float(sim.w[0])))
    t, vs, w = np.array(samples).T
    # Sliding: v_s = v0 - sign(v0) mu g t, w r = -sign(v0) 2 mu g t.
    k = np.argmin(np.abs(t - 0.5 * t_star))
    sign = math.copysign(1.0, v0)
    assert vs[k] == pytest.approx(v0 - sign * mu * G * t[k], rel=1e-2)
    assert w[k] * r == pytest.approx(-sign * 2 * mu * G * t[k], rel=1e-2)
    # Onset of rolling: the slip speed falls by 3 mu g per second, 1e-3 v0 of
    # slip is left 3.4e-4 t* before t*; sampled every 10 steps (2.4e-3 t*).
    arm = r + float(sim.contact.dn[0]) / 2  # r - overlap/2
    assert arm == pytest.approx(r - overlap / 2, rel=1e-9)
    slip = np.abs(vs + w * arm)
    t_roll = t[np.argmax(slip < 1e-3 * abs(v0))]
    assert t_roll == pytest.approx(t_star, rel=1e-2)
    # Rolling without slipping afterwards.  Neither force changes
    # m v_s a + I w (the tangential force ft has the lever arm a: torque
    # -a ft), so once the slip v_s + w a is zero v_s = v0/(1 + I/(m a^2))
    # exactly; the tangential spring's oscillation left at the onset,
    # half-critically damped over the ~20 periods that follow, is gone.
    assert vs[-1] == pytest.approx(v0 / (1 + r ** 2 / (2 * arm ** 2)), rel=1e-9)
    assert w[-1] == pytest.approx(-vs[-1] / arm, rel=1e-9)
    assert abs(float(sim.v[0] @ n)) < 1e-3 * abs(v0)  # still on the floor


# ------------------------------------------------------------ oblique impact ---

@pytest.mark.parametrize("theta, direction", [(0.0, 1.0), (2.2, -1.0)])
def test_oblique_impact_gross_sliding_loses_mu_one_plus_e_vn(theta, direction):
    """Sliding throughout the contact, the tangential force is mu fn at every
    instant, so the tangential impulse is mu times the normal impulse
    m (1+e) v_n: the tangential speed drops by mu (1+e) v_n and, with the
    lever arm a = r - overlap/2 and I = m r^2/2, the spin changes by
    I dw = -integral of a ft dt, which is 2 mu (1+e) v_n / r for a rigid disk
    (up to the overlap's O(overlap/r) = 1.6e-2 here), in the sense that rolls
    the disk along its sliding direction (w < 0 when sliding along +s,
    s = (n_y, -n_x), as on a floor along +x)."""
    r, mu, kn, gn = 5e-3, 0.1, 1e9, 300.0
    v_n, v_t = 0.5, 5.0 * direction  # slip reversal would need 3 mu (1+e) v_n = 0.3 < 5
    m = disk_mass(r)
    s, n = floor_frame(theta)
    tc = analytic_contact_time(kn, m, v_n)
    dt = tc / 100

    def impact(param):
        wall = [[[-s * 1.0, s * 1.0], [0.0, 0.0]]]
        sim = mill.Simulation(((r + 2 * v_n * dt) * n)[None],
                              (v_t * s - v_n * n)[None], np.zeros(1), np.array([r]), RHO,
                              wall, param, dt, gravity=(0.0, 0.0))
        touched, capped, angular_impulse = False, [], 0.0
        for _ in range(10000):
            sim.step(1)
            recs = sim.contacts()
            if recs:
                touched = True
                _, _, (dn, _), normal, force = recs[0]
                fn = float(force @ normal)
                ft = float(force @ tangent(normal))
                capped.append(abs(abs(ft) - mu * fn) <= 1e-9 * fn)
                angular_impulse -= (r + dn / 2) * ft * dt
            elif touched:
                break
        return sim, capped, angular_impulse

    sim, capped, angular_impulse = impact([[kn, gn], [1e6, 50.0, mu]])
    assert all(capped), "the impact was not in gross sliding"
    e = float(sim.v[0] @ n) / v_n
    assert 0.3 < e < 0.9
    # The normal force does not depend on friction: same e without it.
    smooth, _, _ = impact(frictionless(kn, gn))
    assert e == pytest.approx(float(smooth.v[0] @ n) / v_n, rel=1e-9)
    # With every step Coulomb-capped the discrete impulses obey the relations
    # to round-off; 1e-3 leaves room for a step or two uncapped at the ends.
    loss = direction * (v_t - float(sim.v[0] @ s))
    assert loss == pytest.approx(mu * (1 + e) * v_n, rel=1e-3)
    inertia = 0.5 * m * r ** 2
    assert float(sim.w[0]) == pytest.approx(angular_impulse / inertia, rel=1e-3)
    assert float(sim.w[0]) == pytest.approx(-direction * 2 * mu * (1 + e) * v_n / r, rel=2e-2)


# ------------------------------------------------------ energy conservation ---

def test_undamped_frictionless_box_conserves_energy_over_thousands_of_collisions():
    """60 grains in a box, no dashpot, no friction, gravity on, at the
    default step t_c/30 (stable_time_step's fraction): velocity Verlet keeps
    the total energy within O((dt/t_c)^2) ~ 1e-3 of the energy of the grains
    in contact during contacts and returns it after them, so over 20000
    steps and thousands of impacts it stays within 1e-3 of the initial
    kinetic energy (measured worst: 2e-4), and check_energy never fires at
    that tolerance."""
    x, v, r, length = box_gas(60, 0.5, seed=2)
    n, kn = len(r), 1e9
    # The shortest contact: the lightest pair at 1.5x the largest head-on
    # relative speed, 2 * 1.5 * max|v| = 3 m/s.
    dt = analytic_contact_time(kn, disk_mass(r.min()) / 2, 3.0) / 30
    sim = mill.Simulation(x, v, np.zeros(n), r, RHO, square_box(length),
                          frictionless(kn), dt, gravity=(0.0, -G))
    e0 = sim.total_energy()
    ke0 = sim.kinetic_energy()
    # A contact lasts at least t_c = 30 steps, so sampling every 10 steps
    # sees every contact that starts.
    energies, started, previous = [], 0, np.zeros(0, dtype=np.int64)
    for _ in range(2000):
        sim.step(10)
        sim.check_energy(tolerance=1e-3)
        kind, a, b = sim.contact[:3]
        keys = np.where(kind == 0, a * n + b, n * n + a * 4 + b)
        started += len(np.setdiff1d(keys, previous))
        previous = keys
        energies.append(sim.total_energy())
    energies = np.array(energies)
    assert started >= 2000, started
    assert np.all(np.abs(energies - e0) <= 1e-3 * ke0), np.abs(energies - e0).max() / ke0
    np.testing.assert_array_equal(sim.w, 0.0)  # no friction, no torque
    # Everybody stays in the box.
    assert np.all((sim.x > 0) & (sim.x < length))


# --------------------------------------------- fast path equals list loop ---

def hex_pack(points_inside, lo, hi, pitch):
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0], pitch),
                         np.arange(lo[1], hi[1], pitch * math.sqrt(3) / 2))
    gx = gx + (np.arange(gx.shape[0])[:, None] % 2) * pitch / 2
    x = np.stack([gx.ravel(), gy.ravel()], axis=1)
    return x[points_inside(x)]


R0 = 1e-3
KN_FAST, KT_FAST = 1e9, 1e6
M_EFF_FAST = disk_mass(R0) / 2
DT_FAST = analytic_contact_time(KN_FAST, M_EFF_FAST, 1.0) / 50
PARAM_FAST = [[KN_FAST, 100.0], [KT_FAST, math.sqrt(KT_FAST * M_EFF_FAST / 3), 0.5]]


def box_scene(rng):
    """~70 grains on a hexagonal lattice of pitch 1.95 R0 (radii 0.9-1 R0, so
    about half the neighbours overlap slightly), the lowest row and the side
    columns touching the walls, thrown down onto the floor."""
    lx, ly, pitch, edge = 0.02, 0.03, 1.95 * R0, 0.9 * R0
    x = hex_pack(lambda p: (p[:, 0] > edge - 1e-12) & (p[:, 0] < lx - edge)
                 & (p[:, 1] > edge - 1e-12), (edge, edge), (lx, 0.012), pitch)
    r = rng.uniform(0.9, 1.0, len(x)) * R0
    v = rng.normal(0.0, 0.3, x.shape) + [0.0, -0.5]
    return x, r, v, rectangle_box(lx, ly), 0.0


def drum_scene(rng):
    """A 64-gon drum of radius 0.02 turning at 20 rad/s (wall speed 0.4 m/s):
    a row of grains along its lowest third, touching the wall, and a
    hexagonal bed above it, all thrown outwards onto the wall."""
    radius, nseg, pitch = 0.02, 64, 1.95 * R0
    segments = polygon_drum(radius, nseg)
    ring_radius = radius * math.cos(math.pi / nseg) - 0.93 * R0
    count = int(2.2 * ring_radius / pitch)
    phi = -np.pi / 2 + (np.arange(count) - (count - 1) / 2) * pitch / ring_radius
    ring = ring_radius * np.stack([np.cos(phi), np.sin(phi)], axis=1)
    bed = hex_pack(lambda p: (np.hypot(p[:, 0], p[:, 1]) < ring_radius - pitch)
                   & (p[:, 1] < -0.008), (-radius, -radius), (radius, radius), pitch)
    x = np.concatenate([ring, bed])
    r = rng.uniform(0.9, 1.0, len(x)) * R0
    v = rng.normal(0.0, 0.3, x.shape) + 0.5 * x / np.hypot(x[:, 0], x[:, 1])[:, None]
    return x, r, v, segments, 20.0


def list_segments(ends, omega):
    s = [[[e[0].copy(), e[1].copy()], [0.0, 0.0]] for e in ends]
    mill.set_angular_velocity(s, omega)
    return s


@pytest.mark.parametrize("scene", [box_scene, drum_scene], ids=["box", "rotating_drum"])
def test_fast_path_equals_list_loop(scene):
    """Simulation.step against mill.step_lists (detect_contacts +
    solve_contacts), damped and frictional, gravity on: the same arithmetic
    in the same order, so equal to round-off (rtol 1e-10)."""
    rng = np.random.default_rng(7)
    x, r, v, segments, omega = scene(rng)
    n = len(x)
    assert 50 <= n <= 120
    w = rng.normal(0.0, 300.0, n)
    mass, inertia = disk_mass(r), disk_inertia(r)
    nsteps = 400

    sim = mill.Simulation(x, v, w, r, RHO, segments, PARAM_FAST, DT_FAST, gravity=(0.0, -G),
                          omega_wall=omega, rotate_boundary=True)
    sim.step(nsteps)

    ends0, _ = mill.segment_arrays(segments)
    xl, vl, wl = x.copy(), v.copy(), w.copy()
    s = list_segments(ends0, omega)
    c, f, t, time = [], None, None, 0.0
    grain_contacts = wall_contacts = capped = 0
    started = {0: 0, 1: 0}
    keys_before = set()
    for _ in range(nsteps):
        time += DT_FAST  # accumulated as Simulation does
        s_next = list_segments(mill.rotate_points(ends0, omega * time), omega)
        c, f, t = mill.step_lists(xl, vl, wl, r, mass, inertia, s, c, PARAM_FAST, DT_FAST,
                                  (0.0, -G), f, t, s_next)
        s = s_next
        keys = {(rec[0], rec[1][0], rec[1][1]) for rec in c}
        for key in keys - keys_before:
            started[key[0]] += 1
        keys_before = keys
        grain_contacts += sum(rec[0] == 0 for rec in c)
        wall_contacts += sum(rec[0] == 1 for rec in c)
        for rec in c:
            fn = float(rec[4] @ rec[3])
            ft = float(rec[4] @ tangent(rec[3]))
            capped += fn > 0 and abs(abs(ft) - 0.5 * fn) <= 1e-12 * fn
    # The scene exercises what it should: many grain and wall contacts,
    # contacts forming, Coulomb sliding, neighbour-list rebuilds.
    assert grain_contacts / nsteps > 25 and wall_contacts / nsteps > 2.5
    assert started[0] > 50 and started[1] > 15 and capped > 100
    assert sim.rebuilds > 1
    if omega:
        np.testing.assert_allclose(sim.ends, mill.rotate_points(ends0, omega * time),
                                   rtol=0, atol=1e-15)

    np.testing.assert_allclose(sim.x, xl, rtol=1e-10, atol=1e-10 * 0.02)
    np.testing.assert_allclose(sim.v, vl, rtol=1e-10, atol=1e-10 * 1.0)
    np.testing.assert_allclose(sim.w, wl, rtol=1e-10, atol=1e-10 * 1.0 / R0)

    fast = sim.contacts()
    assert [(rec[0], list(rec[1])) for rec in fast] == [(rec[0], list(rec[1])) for rec in c]
    np.testing.assert_allclose([rec[2][0] for rec in fast], [rec[2][0] for rec in c],
                               rtol=1e-10, atol=1e-10 * R0)
    np.testing.assert_allclose([rec[2][1] for rec in fast], [rec[2][1] for rec in c],
                               rtol=1e-10, atol=1e-10 * R0)
    np.testing.assert_allclose(np.array([rec[3] for rec in fast]),
                               np.array([rec[3] for rec in c]), rtol=0, atol=1e-10)
    fscale = float(np.abs(np.array([rec[4] for rec in c])).max())
    np.testing.assert_allclose(np.array([rec[4] for rec in fast]),
                               np.array([rec[4] for rec in c]), rtol=1e-10,
                               atol=1e-10 * fscale)


def test_list_loop_continues_a_resumed_simulation_from_its_records():
    """A Simulation built mid-run from a stored tangential history hands out
    records holding that history (not one already advanced by a step), so the
    list loop started from ``sim.contacts()``, ``sim.force`` and ``sim.torque`` follows
    the fast path to round-off, friction and tangential springs included."""
    rng = np.random.default_rng(11)
    x, r, v, segments, omega = box_scene(rng)
    w = rng.normal(0.0, 300.0, len(x))
    first = mill.Simulation(x, v, w, r, RHO, segments, PARAM_FAST, DT_FAST,
                            gravity=(0.0, -G))
    first.step(150)  # sheared contacts with a tangential history
    history = first.history()
    assert np.count_nonzero(history[3]) > 20
    resumed = mill.Simulation(first.x, first.v, first.w, r, RHO, segments, PARAM_FAST,
                              DT_FAST, gravity=(0.0, -G), history=history,
                              forces=(first.force, first.torque))
    records = resumed.contacts()
    stored = {(int(k), int(i), int(j)): d for k, i, j, d in zip(*history)}
    for rec in records:
        assert rec[2][1] == stored[(rec[0], rec[1][0], rec[1][1])]
    mass, inertia = resumed.mass, resumed.inertia
    xl, vl, wl = resumed.x.copy(), resumed.v.copy(), resumed.w.copy()
    c, f, t = records, resumed.force.copy(), resumed.torque.copy()
    for _ in range(100):
        c, f, t = mill.step_lists(xl, vl, wl, r, mass, inertia, segments, c, PARAM_FAST,
                                  DT_FAST, (0.0, -G), f, t)
    resumed.step(100)
    first.step(100)
    np.testing.assert_allclose(resumed.x, xl, rtol=1e-10, atol=1e-10 * 0.02)
    np.testing.assert_allclose(resumed.w, wl, rtol=1e-10, atol=1e-10 / R0)
    # And resuming changes nothing: the uninterrupted run is the same.
    np.testing.assert_allclose(resumed.x, first.x, rtol=1e-10, atol=1e-10 * 0.02)


def test_switching_between_fast_path_and_list_api_keeps_the_trajectory():
    """Simulation.step(brief_api=True) drives the same state with the list
    functions; alternating it with fast-path steps hands the tangential
    history back and forth (records <-> neighbour list) without loss, so the
    trajectory equals the all-fast one to round-off."""
    rng = np.random.default_rng(5)
    x, r, v, segments, omega = box_scene(rng)
    w = rng.normal(0.0, 300.0, len(x))
    fast = mill.Simulation(x, v, w, r, RHO, segments, PARAM_FAST, DT_FAST, gravity=(0.0, -G))
    mixed = mill.Simulation(x, v, w, r, RHO, segments, PARAM_FAST, DT_FAST, gravity=(0.0, -G))
    for block in range(4):
        fast.step(60)
        mixed.step(60, brief_api=block % 2 == 0)
    assert np.count_nonzero(fast.history()[3]) > 20  # sheared contacts were handed over
    np.testing.assert_allclose(mixed.x, fast.x, rtol=1e-10, atol=1e-10 * 0.02)
    np.testing.assert_allclose(mixed.w, fast.w, rtol=1e-10, atol=1e-10 / R0)
    assert mixed.dissipated_energy() == pytest.approx(fast.dissipated_energy(), rel=1e-9)

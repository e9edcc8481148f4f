"""A wall contact keeps its tangential spring when it moves from one segment
to the next of a smooth wall, so the wall's friction does not depend on how
finely the boundary is cut; a grain that jumps to a wall at a sharp corner
starts afresh (mill.py's conventions, "the same wall contact")."""

import math

import numpy as np
import pytest

import mill

R, RHO, G = 1e-3, 2500.0, 9.81
MASS = RHO * math.pi * R ** 2
KN = 1e8
# damped (e = 0.5, gt = gn/2), so that the springs settle to their static values
PARAM = mill.contact_parameters(KN, 0.5 * MASS, 1.0)
KT = PARAM[1][0]
DT = 2e-6


def floor(segment_length, x_from=-4e-3, x_to=1e-3):
    """A straight floor y = 0 cut into segments of about ``segment_length``,
    with a vertex at x = 0."""
    count = max(1, round((x_to - x_from) / segment_length))
    xs = np.linspace(x_from, x_to, count + 1)
    return [[[np.array([xs[q], 0.0]), np.array([xs[q + 1], 0.0])], [0.0, 0.0]]
            for q in range(count)]


def resting_height(normal_gravity):
    return R - (MASS * normal_gravity / KN) ** (2.0 / 3.0)


def run_on(segments, v0, w0, gravity, steps):
    x0 = np.array([[0.0, resting_height(-gravity[1])]])
    sim = mill.Simulation(x0, np.array([v0]), np.array([w0]), np.array([R]), RHO, segments,
                          PARAM, DT, gravity=gravity)
    sim.step(steps)
    return sim


@pytest.mark.parametrize("segment_length", [5e-4, 5e-5, 5e-6])
def test_disk_rolling_down_a_polygonal_incline_rolls_as_on_one_long_segment(segment_length):
    """A disk rolling without slipping down a 20 degree slope (tan 20 < 3 mu)
    is held by a static friction m g sin/3, i.e. by a tangential spring
    stretched by that force / kt.  Cut into segments of 0.5 mm to 5 um (the
    disk crosses 1 to 150 vertices), the floor must give the same motion and
    spring as one segment: a spring reset at each vertex lets it slip."""
    theta = math.radians(20.0)
    gravity = (-G * math.sin(theta), -G * math.cos(theta))  # the incline, tilted
    one = run_on(floor(1.0), (0.0, 0.0), 0.0, gravity, 15000)
    cut = run_on(floor(segment_length), (0.0, 0.0), 0.0, gravity, 15000)
    assert one.contact.dt[0] == pytest.approx(MASS * G * math.sin(theta) / 3 / KT, rel=0.02)
    assert -one.x[0, 0] > 1.5 * segment_length  # it crossed vertices
    for name in ("v", "w"):
        np.testing.assert_allclose(getattr(cut, name), getattr(one, name), rtol=1e-6,
                                   atol=1e-9, err_msg=name)
    assert cut.contact.dt[0] == pytest.approx(one.contact.dt[0], rel=1e-6)


@pytest.mark.parametrize("segment_length", [5e-5, 5e-6])
def test_disk_sliding_into_rolling_on_a_cut_floor_ends_as_on_one_segment(segment_length):
    """Slide then roll (v0 = 0.03 m/s, no spin): rolling sets in at
    v0/(3 mu g) with v = 2 v0/3 and w = -v/r, held from then on by the
    spring.  The cut floor must not change any of it."""
    v0 = 0.03
    one = run_on(floor(1.0, -1e-3, 4e-3), (v0, 0.0), 0.0, (0.0, -G), 3000)
    cut = run_on(floor(segment_length, -1e-3, 4e-3), (v0, 0.0), 0.0, (0.0, -G), 3000)
    assert one.v[0, 0] == pytest.approx(2 * v0 / 3, rel=1e-3)
    assert one.x[0, 0] > 1.5 * segment_length
    np.testing.assert_allclose(cut.v, one.v, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(cut.w, one.w, rtol=1e-6)
    assert cut.contact.dt[0] == pytest.approx(one.contact.dt[0], rel=1e-6, abs=1e-15)


def contact_after_moving(corner_angle_deg):
    """A grain on the floor segment 0 (from (-1, 0) to (0, 0)) with a
    stretched spring, moved in one step so that it touches only segment 1,
    which leaves the shared vertex at ``corner_angle_deg`` above the floor."""
    a = math.radians(corner_angle_deg)
    s = [[[np.array([-1.0, 0.0]), np.array([0.0, 0.0])], [0.0, 0.0]],
         [[np.array([0.0, 0.0]), np.array([math.cos(a), math.sin(a)])], [0.0, 0.0]]]
    r = np.array([0.01])
    cold = []
    mill.detect_contacts(cold, [], np.array([[-0.05, 0.0099]]), r, s)
    assert [rec[1] for rec in cold] == [[0, 0]]
    cold[0][2][1] = 1e-5
    # the same grain, now beside segment 1's face: its normal there
    normal = np.array([-math.sin(a), math.cos(a)])
    x = 0.05 * np.array([math.cos(a), math.sin(a)]) + 0.0099 * normal
    c = []
    mill.detect_contacts(c, cold, x[None, :], r, s)
    assert [rec[1] for rec in c] == [[0, 1]]
    return c[0][2][1]


def test_contact_moving_onto_a_segment_bent_by_less_than_the_merge_angle_keeps_its_spring():
    assert contact_after_moving(5.0) == 1e-5


@pytest.mark.parametrize("corner", [15.0, 90.0])
def test_contact_jumping_to_a_wall_across_a_sharp_corner_starts_afresh(corner):
    assert contact_after_moving(corner) == 0.0


def test_contact_does_not_take_the_spring_of_a_contact_that_goes_on():
    """Two real contacts of one grain in a 90 degree corner are two springs;
    when a third starts, neither lends it its displacement (they did not end)."""
    s = [[[np.array([-1.0, 0.0]), np.array([0.0, 0.0])], [0.0, 0.0]],
         [[np.array([0.0, 0.0]), np.array([0.0, 1.0])], [0.0, 0.0]],
         [[np.array([-1.0, 0.0095]), np.array([-1.0, 1.0])], [0.0, 0.0]]]
    r = np.array([0.01])
    x = np.array([[-0.0099, 0.0099]])
    cold = []
    mill.detect_contacts(cold, [], x, r, s)
    assert sorted(rec[1][1] for rec in cold) == [0, 1]
    for rec in cold:
        rec[2][1] = 1e-5 * (1 + rec[1][1])
    c = []
    mill.detect_contacts(c, cold, x, r, s)
    assert {rec[1][1]: rec[2][1] for rec in c} == {0: 1e-5, 1: 2e-5}

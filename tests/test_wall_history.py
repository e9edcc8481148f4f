"""A wall contact keeps its tangential spring when it moves from one segment
to the next of a smooth wall, so the wall's friction does not depend on how
finely the boundary is cut; a grain that jumps to a wall at a sharp corner
starts afresh (mill.py's conventions, "the same wall contact").  At the end,
the consequence in bulk: a drum's statistics do not depend on its polygon
(the long version is ``tests/tools/study_accuracy.py``, part 4)."""

import functools
import math

import numpy as np
import pytest

import mill
from conftest import G, RHO, polygon_drum

R = 1e-3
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
    assert one.contact.displacement[0] == pytest.approx(MASS * G * math.sin(theta) / 3 / KT, rel=0.02)
    assert -one.x[0, 0] > 1.5 * segment_length  # it crossed vertices
    for name in ("v", "w"):
        np.testing.assert_allclose(getattr(cut, name), getattr(one, name), rtol=1e-6,
                                   atol=1e-9, err_msg=name)
    assert cut.contact.displacement[0] == pytest.approx(one.contact.displacement[0], rel=1e-6)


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
    assert cut.contact.displacement[0] == pytest.approx(one.contact.displacement[0], rel=1e-6, abs=1e-15)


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


# --------------------------------------------- a drum cut three ways, in bulk ---
# 400 disks (radii uniform in 0.8-1.2 mm, RHO) fill 35 % of a drum of radius
# 34.2 mm, a regular polygon of 250, 1,000 or 3,000 segments (0.43, 0.11 and
# 0.036 mean diameters long) that stays in place with the rotation's velocity
# (rotate_boundary=False, as millRun does for a smooth drum).  kn = 1e7, gn
# for e = 0.5 at 1 m/s, mu = 0.5, dt = t_c/5 (the bulk flow does not change
# down to t_c/5: study_accuracy.py, part 2; all polygons share the step).
# The grains drop from a lattice into the drum at rest (DRUM_SETTLE), which
# then turns for DRUM_WARMUP as a 250-gon; each polygon starts from that
# state, leaves out DRUM_TRANSIENT and samples DRUM_MEASURED every
# DRUM_SAMPLE.  About 25 s of CPU on this project's 2-core machine.
#
# The tangential spring: at every vertex the old, keyed-by-segment history
# dropped it, so a stuck wall contact under a tangential load F slipped F/kt
# before it held again, a slip of F/(kt L) per unit of wall travel (L the
# segment length), while the dashpot carried the load at a slip speed F/gt.
# With millRun's defaults (kt = 5.9e4 N/m, gt = 5.1 N s/m here) that changes
# the bulk statistics by a few per cent (at Froude 1 and 3,000 segments: spin
# -4 %, rotational energy -13 %), too little for runs this short.  Here
# kt = 2e4 N/m, 2/7 of the normal stiffness linearised at a wall contact's
# static load (about 1 N/m, a column of ten grains) rather than at a 1 m/s
# impact, and a weak dashpot gt = 0.5 N s/m (the measurement that found
# issue 9 had gt = 1 N s/m with kt = 2e5 N/m): the spring holds the wall, and
# the old history loses 15 % of the grains' spin and a quarter of their
# rotational energy at 3,000 segments, and adds 12 % wall contacts.
DRUM_GRAINS, DRUM_FILL, DRUM_SEED = 400, 0.35, 20240601
DRUM_RADII = (0.8e-3, 1.2e-3)
DRUM_KN, DRUM_KT, DRUM_GT = 1e7, 2e4, 0.5
DRUM_STEPS_PER_CONTACT = 5
DRUM_SETTLE, DRUM_WARMUP, DRUM_TRANSIENT, DRUM_MEASURED, DRUM_SAMPLE = 0.1, 0.2, 0.05, 0.5, 4e-3
# Batch means of 50 ms: the statistics' integrated correlation times, measured
# in 4 s runs of this scene, are 6-12 ms at Froude 1 and 23-60 ms at 0.1 (the
# centre of mass the slowest), so the errors of the slowest are if anything
# underestimated.
DRUM_BATCHES = 10
DRUM_POLYGONS = (250, 1000, 3000)
DRUM_STATISTICS = ("mean spin (rad/s)", "rotational energy (J/m)", "COM angle (deg)",
                   "wall contacts")
# Two means agree when they differ by less than this many standard errors of
# their difference (sqrt(se1^2 + se2^2): independent runs).  The test makes 16
# comparisons (4 statistics, 2 coarser polygons against the finest, 2 Froude
# numbers): at 2 standard errors one in two seeds would fail somewhere by
# chance (1 - 0.954^16), at 3 one in 25.  With the carry the largest here is
# 1.8; the old history misses by 4-7 (spin, rotational energy, wall contacts
# at Froude 1, 3,000 segments).
DRUM_AGREEMENT = 3.0


@functools.lru_cache(maxsize=None)
def drum_scene():
    """(r, drum radius, param, dt, state), built once: the grains dropped from
    a lattice into the drum at rest, DRUM_SETTLE later (all but settled: the
    warm-up turns it anyway)."""
    r = np.random.default_rng(DRUM_SEED).uniform(*DRUM_RADII, DRUM_GRAINS)
    radius = math.sqrt(float(np.sum(r ** 2)) / DRUM_FILL)  # pi R^2 fill = sum pi r^2
    m_mean = RHO * math.pi * (0.5 * sum(DRUM_RADII)) ** 2
    param = mill.contact_parameters(DRUM_KN, 0.5 * m_mean, kt=DRUM_KT, gt=DRUM_GT)
    # millRun's impact speed: free fall across the drum plus the wall's speed at Froude 1
    impact = math.sqrt(4.0 * G * radius) + math.sqrt(G * radius)
    dt = mill.stable_time_step(DRUM_KN, DRUM_KT, 0.5 * RHO * math.pi * DRUM_RADII[0] ** 2,
                               impact, 1.0 / DRUM_STEPS_PER_CONTACT)
    # a hexagonal lattice, the lowest points inside the drum, clear of the wall
    spacing, inner = 2.05 * DRUM_RADII[1], radius - 1.1 * DRUM_RADII[1]
    rows = np.arange(int(2.0 * inner / (spacing * math.sqrt(0.75))) + 1)[:, None]
    columns = np.arange(-int(inner / spacing) - 1, int(inner / spacing) + 2)[None, :]
    x, y = np.broadcast_arrays(spacing * (columns + 0.5 * (rows % 2)),
                               spacing * math.sqrt(0.75) * rows - inner)
    points = np.stack([x.ravel(), y.ravel()], axis=1)
    points = points[np.hypot(points[:, 0], points[:, 1]) <= inner]
    points = points[np.lexsort((points[:, 0], points[:, 1]))[:DRUM_GRAINS]]
    assert len(points) == DRUM_GRAINS
    sim = drum_simulation(r, radius, param, dt, 250, 0.0,
                          (points, np.zeros_like(points), np.zeros(DRUM_GRAINS), None))
    sim.step(int(round(DRUM_SETTLE / dt)))
    return r, radius, param, dt, (sim.x.copy(), sim.v.copy(), sim.w.copy(), None)


def drum_simulation(r, radius, param, dt, nseg, omega, state):
    segments = polygon_drum(radius, nseg)
    mill.set_angular_velocity(segments, omega)
    x, v, w, history = state
    # skin: 1.5 mean radii rebuilds the neighbour list 1/3 as often as the
    # default at this dt, and costs 2/3 of the time (the physics does not
    # depend on it)
    return mill.Simulation(x, v, w, r, RHO, segments, param, dt, omega_wall=omega,
                           rotate_boundary=False, history=history, skin=1.5 * r.mean())


@functools.lru_cache(maxsize=None)
def turning_drum(froude):
    """The bed after DRUM_WARMUP turning at ``froude`` in the 250-gon; its
    wall springs are dropped (their segment numbers belong to that polygon)."""
    r, radius, param, dt, settled = drum_scene()
    sim = drum_simulation(r, radius, param, dt, 250, math.sqrt(froude * G / radius), settled)
    sim.step(int(round(DRUM_WARMUP / dt)))
    history = sim.history()
    grains = history[0] == mill.GRAIN
    return sim.x.copy(), sim.v.copy(), sim.w.copy(), tuple(a[grains] for a in history)


def batch_mean(samples):
    """Time mean and its standard error from DRUM_BATCHES batch means."""
    samples = np.asarray(samples, dtype=float)
    size = len(samples) // DRUM_BATCHES
    means = samples[:size * DRUM_BATCHES].reshape(DRUM_BATCHES, size).mean(axis=1)
    return float(means.mean()), float(means.std(ddof=1) / math.sqrt(DRUM_BATCHES))


def measure_drum(froude, nseg, measured=None):
    """(mean, standard error) of each of DRUM_STATISTICS in the ``nseg``-gon,
    sampled for ``measured`` seconds (default DRUM_MEASURED)."""
    r, radius, param, dt, _ = drum_scene()
    sim = drum_simulation(r, radius, param, dt, nseg, math.sqrt(froude * G / radius),
                          turning_drum(froude))
    sim.step(int(round(DRUM_TRANSIENT / dt)))
    every = int(round(DRUM_SAMPLE / dt))
    samples = []
    for _ in range(int(round((measured or DRUM_MEASURED) / (every * dt)))):
        sim.step(every)
        com = sim.mass @ sim.x / sim.mass.sum()
        samples.append((float(sim.w.mean()), sim.rotational_energy(),
                        math.degrees(math.atan2(com[0], -com[1])),
                        np.count_nonzero(sim.contact.kind == mill.WALL)))
    return [batch_mean(column) for column in zip(*samples)]


drum_statistics = functools.lru_cache(maxsize=None)(measure_drum)  # with the carry, once


def standard_errors_apart(statistics, reference):
    """Per statistic, (a - b) / sqrt(se_a^2 + se_b^2)."""
    return [(a - b) / math.hypot(se_a, se_b)
            for (a, se_a), (b, se_b) in zip(statistics, reference)]


def agreement_report(froude, rows):
    return f"Froude {froude}:\n" + "\n".join(
        f"  {label}: " + ", ".join(f"{name} {mean:.4g} ± {se:.2g} ({z:+.1f} se)"
                                   for name, (mean, se), z in zip(DRUM_STATISTICS, stats, zs))
        for label, stats, zs in rows)


# The two tests share the drum's runs (drum_scene, turning_drum, drum_statistics:
# cached): one xdist worker runs them all (--dist loadgroup, pyproject.toml),
# so that they are made once.
@pytest.mark.xdist_group("drum_statistics")
@pytest.mark.parametrize("froude", [0.1, 1.0])
def test_drum_bulk_statistics_do_not_depend_on_how_finely_the_drum_is_cut(froude):
    """A drum's bulk statistics (mean spin, rotational energy, centre-of-mass
    angle, wall contacts) agree within DRUM_AGREEMENT standard errors between
    polygons of 250, 1,000 and 3,000 segments at Froude 0.1 and 1.  With the
    old, keyed-by-segment history the 3,000-gon at Froude 1 loses 15 % of its
    spin and 27 % of its rotational energy (5 and 7 standard errors; see the
    next test)."""
    finest = drum_statistics(froude, DRUM_POLYGONS[-1])
    rows = [(f"{nseg} segments", drum_statistics(froude, nseg),
             standard_errors_apart(drum_statistics(froude, nseg), finest))
            for nseg in DRUM_POLYGONS]
    worst = max(abs(z) for _, _, zs in rows for z in zs)
    assert worst < DRUM_AGREEMENT, agreement_report(froude, rows)


@pytest.mark.xdist_group("drum_statistics")
def test_the_old_keyed_by_segment_history_fails_that_comparison(monkeypatch):
    """The comparison above can fail: with the carry switched off (a wall
    contact's spring keyed by its segment, as before issue 9) the 3,000-gon's
    spin and rotational energy at Froude 1 fall further than DRUM_AGREEMENT
    standard errors below the same polygon's with the carry, even in half
    the measuring time (0.25 s: batches of 25 ms, still longer than these
    two statistics' correlation times at Froude 1, 6-12 ms)."""
    finest = drum_statistics(1.0, DRUM_POLYGONS[-1])
    monkeypatch.setattr(mill, "carry_along_wall",
                        lambda *args, **kwargs: (np.zeros(0, dtype=np.intp), np.zeros(0)))
    old = measure_drum(1.0, DRUM_POLYGONS[-1], measured=DRUM_MEASURED / 2)
    zs = standard_errors_apart(old, finest)
    report = agreement_report(1.0, [("3000, old history", old, zs),
                                    ("3000 segments", finest, [0.0] * 4)])
    assert zs[0] < -DRUM_AGREEMENT and zs[1] < -DRUM_AGREEMENT, report

"""What a mill user asks of a run, checked against hand computations, built
states and the mechanics of the charge: the motor torque and the power draw,
the angles of repose, the free-flight and co-rotating fractions, block
averages, the flow regime of scenes built to be in each regime, and the
torque and energy balances of a steady mill.

Conventions (mill.py, section observables): the mill turns about the
origin, counter-clockwise for omega > 0, gravity along -y; the motor torque
is the torque of the walls on the grains, sum over wall contacts of p x F,
with p the middle of the overlap.  The scenes are millRun's, small: 60
grains of radius 5-7 mm, simulated for about a second each, each once per
session (``scene``).
"""

import math

import numpy as np
import pytest

import mill
import millRun
from conftest import G, MESHES, MILL_MESH, RHO, segment

DRUM_MESH = f"{MESHES}/drum.msh"


# ------------------------------------------------------------------ scenes ---

# name: (millRun options, seconds to reach the steady state, seconds of the
# window, seconds between samples).  kn 3e6 where the impacts are gentle (dt
# 9e-5 s = t_c/36), 1e7 for the lifter mill at Froude 0.64, where 3e6 lets
# a grain sink 25 % of its radius into a lifter, and 3e7 at Froude 4, where
# 1e7 does (a grain squeezed between a lifter and its neighbour); the
# centrifuging window is one turn, 2 pi / omega = 0.32 s, over which the
# uneven ring's centre goes round the axis.  The slumping drum, slowest to
# reach its avalanches and gentlest, steps at t_c/16.
SCENES = {
    "rest": ("--mesh drum --omega 0", 0.3, 0.2, 0.01),
    "slumping": ("--mesh drum --froude 1e-3 --dt 2e-4", 2.0, 3.0, 0.01),
    "slipping": ("--mesh drum --froude 0.1 --mu 0", 0.3, 0.6, 0.005),
    "drum": ("--mesh drum --froude 0.05", 0.8, 1.0, 0.005),
    "slow_mill": ("--mesh mill --froude 0.03", 0.8, 0.8, 0.005),
    "cataracting": ("--mesh mill --froude 0.64 --kn 1e7", 0.5, 0.5, 0.005),
    "centrifuging": ("--mesh mill --froude 4 --kn 3e7", 0.4, 0.32, 0.005),
}
COMMON = "--grains 60 --radius 5e-3 7e-3 --no-stress --kn 3e6 --quiet"

_RUNS = {}


def scene(name):
    """Run scene ``name`` of SCENES once per session: its meta, the
    Simulation at the end, and the series of the window, a dict of arrays:
    the keys of mill.OBSERVABLES, "time", and "wall_work", "energy" (kinetic
    + rotational + potential + elastic) and "dissipated", J/m."""
    if name not in _RUNS:
        options, settle, window, every = SCENES[name]
        argv = (COMMON + " " + options).replace("--mesh drum", "--mesh " + DRUM_MESH)
        argv = argv.replace("--mesh mill", "--mesh " + MILL_MESH).split()
        args = millRun.parse_args(argv)
        scene, start = millRun.build_scene(args)
        sim = mill.Simulation.from_scene(scene, start)
        dt = sim.view().dt
        sim.step(int(round(settle / dt)))
        k = max(1, int(round(every / dt)))
        rows = []
        for _ in range(int(round(window / every)) + 1):
            row = sim.observables()
            row.update(time=sim.view().time, wall_work=sim.wall_work, energy=sim.total_energy(),
                       dissipated=sim.dissipated_energy())
            rows.append(row)
            sim.step(k)
        series = {key: np.array([row[key] for row in rows]) for key in rows[0]}
        _RUNS[name] = scene, sim, series
    return _RUNS[name]


def drum_radius(meta):
    return mill.boundary_radius(meta["segments"])


def flat_bed(angle, radius=0.1, r=5e-3, depth=0.04, hexagonal=False, squeeze=1.0):
    """Grains of radius r on a lattice (square, or hexagonal) filling a round
    drum of ``radius`` about the origin up to a flat top row ``depth`` above
    its bottom, turned by ``angle`` (rad) about the origin: the top row lies
    on a line at ``angle`` to the horizontal, and the bed is symmetric about
    the perpendicular to it through the axis.  ``squeeze`` < 1 brings
    neighbours closer than touching.  Returns (x (n, 2), r (n,))."""
    pitch = 2.0 * r * squeeze
    row_pitch = pitch * (math.sqrt(3.0) / 2.0 if hexagonal else 1.0)
    m = int(radius / pitch) + 1
    points = []
    for k in range(int(depth / row_pitch) + 1):
        odd = hexagonal and k % 2
        along = pitch * (np.arange(-m, m) + 0.5 if odd else np.arange(-m, m + 1))
        height = -(radius - depth) - k * row_pitch
        points += [(a, height) for a in along]
    points = np.array(points)
    points = points[np.hypot(points[:, 0], points[:, 1]) < radius - r]
    c, s = math.cos(angle), math.sin(angle)
    return points @ np.array([[c, s], [-s, c]]), np.full(len(points), r)


def contacts_of(x, r, extra=0.0):
    """Contacts (kind, i, j only) of the grain pairs of (x, r) closer than
    r_i + r_j + extra: what free_flight_fraction and free_surface_angle read."""
    i, j = mill.grain_pairs(x, r, extra)
    d = np.hypot(*(x[i] - x[j]).T)
    keep = d < r[i] + r[j] + extra
    i, j = i[keep], j[keep]
    return mill.Contacts(np.full(len(i), mill.GRAIN), i, j, None, None, None, None)


# ------------------------------------------------------ motor torque, power ---

def one_grain_on_a_tilted_floor(alpha, q, delta, dt0, kn, kt, r=3e-3, omega=0.0):
    """A grain of radius r pressed by ``delta`` into a floor segment through
    q at angle alpha, with a tangential displacement dt0 in its history, at
    rest: the Simulation, and the hand values of the normal n and tangent t."""
    u = np.array([math.cos(alpha), math.sin(alpha)])
    n = np.array([-math.sin(alpha), math.cos(alpha)])
    floor = [segment(q - 0.01 * u, q + 0.01 * u)]
    x = np.array([q + (r - delta) * n])
    sim = mill.Simulation(x, np.zeros((1, 2)), np.zeros(1), np.array([r]), RHO, floor,
                          [[kn, 0.0], [kt, 0.0, 0.5]], 1e-5, omega_wall=omega,
                          rotate_boundary=False,
                          history=([mill.WALL], [0], [0], [dt0]))
    return sim, n, np.array([-n[1], n[0]])


def test_motor_torque_of_a_grain_on_a_tilted_floor_is_p_cross_f_at_the_middle_of_the_overlap():
    """T = p x F by hand: the grain at rest presses the floor with the Hertz
    force fn = kn delta^1.5 along n and the spring force ft = -kt dt0 along
    t; p is halfway into the overlap, between the floor's point q under the
    centre and the grain's deepest point q - delta n: p = q - (delta/2) n.
    Equal to round-off (1e-12 of |p| |F|; the next lever, the floor's point
    or the grain's surface point, is off by delta |ft| / 2 = 4e-5 of it)."""
    alpha, delta, dt0, kn, kt = math.radians(20.0), 1e-5, 1e-7, 1e6, 1e4
    q = np.array([0.03, -0.07])
    sim, n, t = one_grain_on_a_tilted_floor(alpha, q, delta, dt0, kn, kt)
    fn, ft = kn * delta ** 1.5, -kt * dt0
    force = fn * n + ft * t
    np.testing.assert_allclose(sim.contact.force[0], force, rtol=1e-9)  # the law, as assumed
    p = q - 0.5 * delta * n
    expected = p[0] * force[1] - p[1] * force[0]
    scale = np.hypot(*p) * np.hypot(*force)
    assert abs(mill.motor_torque(sim.contact, sim.x, sim.r) - expected) < 1e-12 * scale
    assert abs(sim.motor_torque() - expected) < 1e-12 * scale
    np.testing.assert_allclose(mill.contact_points(sim.contact, sim.x, sim.r), [p],
                               rtol=0, atol=1e-15)


def test_motor_torque_sums_the_wall_contacts_only():
    """Two grains on a floor, pressed into each other as well: the pair's
    force (larger than either wall force here) does not enter the motor
    torque, which is the two wall terms p x F by hand (1e-12)."""
    r, delta, kn = 3e-3, 2e-5, 1e6
    n = np.array([0.0, 1.0])
    y = -0.05 + r - delta
    x = np.array([[0.02, y], [0.02 + 2 * r - 1e-4, y]])  # pair overlap 1e-4 > delta
    floor = [segment((-0.1, -0.05), (0.1, -0.05))]
    sim = mill.Simulation(x, np.zeros((2, 2)), np.zeros(2), np.full(2, r), RHO, floor,
                          [[kn, 0.0], [1e4, 0.0, 0.5]], 1e-5)
    fn = kn * delta ** 1.5
    pair = np.abs(sim.contact.force[sim.contact.kind == mill.GRAIN]).max()
    assert pair > 2 * fn
    expected = sum((xi[0] * fn * n[1]) - (xi[1] - r + 0.5 * delta) * fn * n[0] for xi in x)
    assert abs(sim.motor_torque() - expected) < 1e-12 * 0.05 * fn


def test_power_draw_is_omega_times_the_motor_torque():
    """P = omega T: the function and the Simulation's method, to round-off."""
    sim, _, _ = one_grain_on_a_tilted_floor(math.radians(-35.0), np.array([-0.02, -0.08]),
                                            2e-5, -3e-7, 1e6, 1e4, omega=2.5)
    torque = mill.motor_torque(sim.contact, sim.x, sim.r)
    assert torque != 0.0
    assert mill.power_draw(sim.contact, sim.x, sim.r, 2.5) == pytest.approx(2.5 * torque,
                                                                             rel=1e-15)
    assert sim.power_draw() == pytest.approx(2.5 * torque, rel=1e-15)


# ------------------------------------------------------------------ angles ---

def test_repose_angle_from_the_centre_of_a_charge_placed_at_a_known_angle():
    """A charge of unequal grains whose centre of mass lies at distance d
    below the axis, turned by theta about it: the angle is theta (1e-12 rad),
    positive when the charge is lifted to +x."""
    rng = np.random.default_rng(1)
    x = rng.normal(0.0, 0.01, (40, 2))
    mass = rng.uniform(0.1, 1.0, 40)
    x -= mill.centre_of_mass(mass, x) - np.array([0.0, -0.06])  # centre at (0, -0.06)
    for theta in (0.0, 0.3, -0.7, 2.0):
        c, s = math.cos(theta), math.sin(theta)
        turned = x @ np.array([[c, s], [-s, c]])  # counter-clockwise by theta
        centre = mill.centre_of_mass(mass, turned)
        np.testing.assert_allclose(centre, 0.06 * np.array([s, -c]), atol=1e-15)
        assert mill.repose_angle_from_centre(centre) == pytest.approx(theta, abs=1e-12)
    assert mill.repose_angle_from_centre([0.01, -0.05]) > 0  # lifted to +x
    assert np.isnan(mill.centre_of_mass(np.zeros(0), np.zeros((0, 2)))).all()


@pytest.mark.parametrize("hexagonal", [False, True], ids=["square", "hexagonal"])
@pytest.mark.parametrize("degrees", [0.0, 12.5, 40.0, -30.0])
def test_free_surface_of_a_flat_bed_tilted_by_a_known_angle(degrees, hexagonal):
    """The top row of a lattice bed lies on a line at the tilt: the fit gives
    it to round-off (1e-12 rad).  The bed being a symmetric circular segment,
    the centre-of-mass angle is the same (1e-12 rad)."""
    x, r = flat_bed(math.radians(degrees), hexagonal=hexagonal)
    angle, ok = mill.free_surface_angle(x, r)
    assert ok
    assert angle == pytest.approx(math.radians(degrees), abs=1e-12)
    centre = mill.centre_of_mass(r ** 2, x)
    assert mill.repose_angle_from_centre(centre) == pytest.approx(math.radians(degrees),
                                                                  abs=1e-12)


def test_free_surface_leaves_out_grains_in_flight_when_given_the_contacts():
    """Grains flying above a bed tilted by 25 deg tilt the fit of the bare
    positions; with the contacts (the bed's grains touch, the flyers touch
    nothing) it is the bed's 25 deg again (1e-12 rad)."""
    x, r = flat_bed(math.radians(25.0), squeeze=1.0 - 1e-6)
    flyers = np.array([[-0.05, -0.03], [-0.035, -0.02], [-0.02, -0.025]])
    x_all = np.concatenate([x, flyers])
    r_all = np.concatenate([r, np.full(3, 5e-3)])
    contacts = contacts_of(x_all, r_all)
    assert mill.free_flight_fraction(contacts, len(x_all)) == 3 / len(x_all)
    bare, _ = mill.free_surface_angle(x_all, r_all)
    assert abs(bare - math.radians(25.0)) > math.radians(1.0)
    angle, ok = mill.free_surface_angle(x_all, r_all, contacts)
    assert ok and angle == pytest.approx(math.radians(25.0), abs=1e-12)


def test_free_surface_above_the_axis_of_a_well_filled_drum():
    """A bed filled to 30 mm above the axis (about 70 % of the drum), tilted
    by 20 deg: the surface passes above the axis with grains around it, and
    is fitted to round-off (1e-12 rad)."""
    x, r = flat_bed(math.radians(20.0), depth=0.13)
    assert (np.hypot(*x.T) < 0.01).any()
    angle, ok = mill.free_surface_angle(x, r)
    assert ok and angle == pytest.approx(math.radians(20.0), abs=1e-12)


def ring(radius=0.094, n=48, extra=0):
    """n grains of radius 5 mm evenly round a circle, and ``extra`` more on
    an inner circle over a quarter of it (an uneven centrifuged charge)."""
    angle = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    x = radius * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    inner = np.linspace(0.0, 0.5 * np.pi, extra)
    x = np.concatenate([x, (radius - 0.0095) * np.stack([np.cos(inner), np.sin(inner)], 1)])
    return x, np.full(len(x), 5e-3)


def test_free_surface_is_undefined_without_a_bed():
    """No surface to fit (NaN, False): an empty drum, three grains, a ring of
    grains centrifuged against the wall, an uneven ring (its centre off the
    axis by more than SURFACE_MIN_OFFSET of its radius: the 'surface' found
    would be the far side of the ring, beyond the axis), a bed whose grains
    all fly."""
    x, r = flat_bed(0.3)
    nothing = mill.Contacts(*(np.zeros(0, dtype=int),) * 3, None, None, None, None)
    uneven = ring(extra=16)
    offset = np.hypot(*mill.centre_of_mass(uneven[1] ** 2, uneven[0]))
    assert offset > 1.2 * mill.SURFACE_MIN_OFFSET * 0.094
    for args in [(np.zeros((0, 2)), np.zeros(0)),
                 (np.array([[0.0, -0.09], [0.01, -0.09], [0.02, -0.09]]), np.full(3, 5e-3)),
                 ring(), uneven, (x, r, nothing)]:
        angle, ok = mill.free_surface_angle(*args)
        assert ok is False and math.isnan(angle)


# ------------------------------------------------------ grain fractions ---

def test_free_flight_fraction_counts_the_grains_touching_nothing():
    """A bed whose grains touch their neighbours (squeezed 1e-6 below
    contact) has none in flight; three grains placed apart above it are 3/n;
    grains all apart, 1; no grain, NaN."""
    x, r = flat_bed(0.2, squeeze=1.0 - 1e-6)
    assert mill.free_flight_fraction(contacts_of(x, r), len(x)) == 0.0
    apart, ra = flat_bed(0.2, squeeze=1.5)
    assert mill.free_flight_fraction(contacts_of(apart, ra), len(apart)) == 1.0
    flyers = np.array([[0.0, 0.0], [0.03, 0.02], [-0.03, 0.03]])
    x3, r3 = np.concatenate([x, flyers]), np.concatenate([r, np.full(3, 5e-3)])
    assert mill.free_flight_fraction(contacts_of(x3, r3), len(x3)) == 3 / len(x3)
    # A wall contact counts too: the simulation of a grain on a floor.
    sim, _, _ = one_grain_on_a_tilted_floor(0.1, np.array([0.0, -0.05]), 1e-5, 0.0, 1e6, 1e4)
    assert mill.free_flight_fraction(sim.contact, 1) == 0.0
    assert math.isnan(mill.free_flight_fraction(contacts_of(x[:0], r[:0]), 0))


@pytest.mark.parametrize("omega", [3.0, -7.0])
def test_co_rotating_fraction_of_rigid_rotation_and_rest(omega):
    """Grains in the rigid rotation v = omega (-y, x) co-rotate (1); at rest
    in the turning drum they do not (0); off the rigid velocity by 5 % of
    its speed they still do, by 20 % they do not (the 10 % tolerance)."""
    rng = np.random.default_rng(2)
    radius = 0.09 * np.sqrt(rng.uniform(0.05, 1.0, 200))
    heading = rng.uniform(0, 2 * np.pi, 200)
    x = np.stack([radius * np.cos(heading), radius * np.sin(heading)], axis=1)
    rigid = omega * np.stack([-x[:, 1], x[:, 0]], axis=1)
    assert mill.co_rotating_fraction(x, rigid, omega) == 1.0
    assert mill.co_rotating_fraction(x, np.zeros_like(x), omega) == 0.0
    assert mill.co_rotating_fraction(x, 1.05 * rigid, omega) == 1.0
    sideways = np.stack([-rigid[:, 1], rigid[:, 0]], axis=1)  # perpendicular, same speed
    assert mill.co_rotating_fraction(x, rigid + 0.05 * sideways, omega) == 1.0
    assert mill.co_rotating_fraction(x, rigid + 0.2 * sideways, omega) == 0.0
    assert mill.co_rotating_fraction(x, 0.8 * rigid, omega) == 0.0
    assert mill.co_rotating_fraction(x, rigid, omega, tolerance=0.0) == pytest.approx(1.0)


# ------------------------------------------------------------ block average ---

def test_block_average_of_independent_samples_gives_sigma_over_sqrt_n():
    """N = 4000 samples of N(3, 1): the error is 1/sqrt(N) to the spread of a
    10-block estimate (relative spread 1/sqrt(2 * 9) = 0.24: bounds 0.5 and
    1.6 are beyond 2 of it), and the mean is within 3 of that error."""
    rng = np.random.default_rng(3)
    values = rng.normal(3.0, 1.0, 4000)
    mean, error = mill.block_average(values)
    assert 0.5 < error * math.sqrt(4000) < 1.6
    assert abs(mean - 3.0) < 3.0 / math.sqrt(4000)


def test_block_average_of_correlated_samples_widens_the_error():
    """An AR(1) series x_k = phi x_(k-1) + noise, phi = 0.95 (correlation
    time ~ 20 samples, blocks of 4000): the true error of the mean is
    sqrt((1 + phi) / (1 - phi) / N) of its spread, 6.2 times the naive one;
    the block error is within [0.5, 1.6] of the true one."""
    phi, n = 0.95, 40000
    rng = np.random.default_rng(4)
    noise = rng.normal(0.0, math.sqrt(1 - phi * phi), n)
    values = np.empty(n)
    values[0] = noise[0] / math.sqrt(1 - phi * phi)
    for k in range(1, n):
        values[k] = phi * values[k - 1] + noise[k]
    _, error = mill.block_average(values)
    true = math.sqrt((1 + phi) / (1 - phi) / n)
    assert 0.5 < error / true < 1.6


def test_block_average_of_short_constant_and_gappy_series():
    """Constant: (c, 0) exactly; five values and ten blocks: five blocks of
    one; one value: (v, NaN); none: (NaN, NaN); NaN values are left out; the
    remainder is cut from the start (an early transient is the one to lose)."""
    assert mill.block_average(np.full(37, 2.5)) == (2.5, 0.0)
    values = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    mean, error = mill.block_average(values)
    assert mean == 3.0 and error == pytest.approx(np.std(values, ddof=1) / math.sqrt(5))
    assert mill.block_average([4.0])[0] == 4.0 and math.isnan(mill.block_average([4.0])[1])
    assert all(math.isnan(v) for v in mill.block_average([]))
    assert mill.block_average([1.0, np.nan, 3.0], blocks=2) == (2.0, pytest.approx(1.0))
    assert mill.block_average(np.r_[100.0, np.full(20, 1.0)], blocks=10) == (1.0, 0.0)


# ------------------------------------------------------------------ regimes ---

def synthetic(n=200, duration=2.0, **columns):
    """A steady window of a rolling bed (angle 25 deg, no flight, little
    co-rotation) with ``columns`` replaced: dict of arrays as observables
    gives them."""
    angle = np.full(n, 25.0)
    series = dict(time=np.linspace(0.0, duration, n), co_rotating=np.full(n, 0.1),
                  free_flight=np.full(n, 0.02), angle_com=angle, angle_surface=angle - 5.0,
                  com_x=0.06 * np.sin(np.radians(angle)),
                  com_y=-0.06 * np.cos(np.radians(angle)),
                  motor_torque=np.ones(n), power=np.ones(n), kinetic_energy=np.ones(n),
                  rotational_energy=np.ones(n))
    for key, value in columns.items():
        series[key] = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    if "angle_com" in columns and "com_x" not in columns:
        a = np.radians(series["angle_com"])
        series["com_x"], series["com_y"] = 0.06 * np.sin(a), -0.06 * np.cos(a)
    return series


ABOVE, BELOW = 1.0 + 1e-9, 1.0 - 1e-9


@pytest.mark.parametrize("key, threshold, above, below", [
    ("free_flight", mill.CASCADING_FREE_FLIGHT, "cascading", "rolling"),
    ("free_flight", mill.CATARACTING_FREE_FLIGHT, "cataracting", "cascading"),
    ("angle_com", mill.SLIPPING_ANGLE, "rolling", "slipping"),
], ids=["cascading", "cataracting", "slipping"])
def test_each_regime_criterion_flips_at_its_threshold(key, threshold, above, below):
    """On a rolling window (angle 25 deg, free flight 0.02, co-rotation
    0.1), one measure set just above and just below its threshold (1e-9
    relative) gives the regimes on either side of classify_regime's table;
    the same for the mirror-image clockwise mill."""
    for factor, expected in ((ABOVE, above), (BELOW, below)):
        series = synthetic(**{key: threshold * factor})
        assert mill.classify_regime(series, 3.0, 0.1) == expected
        for name in ("angle_com", "angle_surface", "com_x"):
            series[name] = -series[name]
        assert mill.classify_regime(series, -3.0, 0.1) == expected


def test_slumping_flips_where_the_bed_rises_with_the_wall_half_the_time():
    """angle_com rising at omega over k of 200 sample intervals and flat over
    the others: k = 100 (rise 0.5 = SLUMPING_RISE) is slumping, k = 99 rolling."""
    omega = 0.3
    time = np.linspace(0.0, 2.0, 201)
    for k, expected in ((100, "slumping"), (99, "rolling")):
        rate = np.where(np.arange(200) < k, math.degrees(omega), 0.0)
        angle = 25.0 + np.concatenate([[0.0], np.cumsum(rate * np.diff(time))])
        series = synthetic(n=201, duration=2.0, angle_com=angle)
        assert mill.classify_regime(series, omega, 0.1) == expected


def test_a_charge_lifted_against_the_turn_or_ringing_the_axis():
    """A charge lifted to -x in a counter-clockwise mill is not lifted by the
    wall: slipping.  A charge co-rotating (just above the 0.5 of
    CENTRIFUGING_CO_ROTATING) with its centre at 0.15 R (just inside
    CENTRIFUGING_COM_OFFSET) is a ring: centrifuging; at 0.16 R, not (here
    rolling)."""
    assert mill.classify_regime(synthetic(angle_com=-20.0), 3.0, 0.1) == "slipping"
    ring = dict(co_rotating=mill.CENTRIFUGING_CO_ROTATING * ABOVE, com_y=0.0)
    assert mill.classify_regime(synthetic(com_x=0.015 * BELOW, **ring), 3.0, 0.1) \
        == "centrifuging"
    assert mill.classify_regime(synthetic(com_x=0.016, **ring), 3.0, 0.1) == "rolling"


def test_a_sawtooth_of_avalanches_is_slumping_with_its_period():
    """A sawtooth: the bed turns with the wall from 30 to 36 deg at omega =
    0.05 rad/s (2.1 s) and drops back in 0.2 s: "slumping", with an
    avalanche period of 2.3 s (7 s over the window's 3 avalanches, to one
    sample, 0.01 s)."""
    omega, rise, fall = 0.05, 2.094, 0.2
    time = np.arange(0.0, 7.0, 0.01)
    phase = time % (rise + fall)
    up = phase < rise
    angle = np.where(up, 30.0 + np.degrees(omega * phase),
                     36.0 - 6.0 * (phase - rise) / fall)
    series = synthetic(n=len(time), duration=time[-1], angle_com=angle, free_flight=0.0)
    series["time"] = time
    assert mill.classify_regime(series, omega, 0.1) == "slumping"
    measures = mill.regime_measures(series, omega, 0.1)
    assert measures["rise"] == pytest.approx(rise / (rise + fall), abs=0.01)
    assert measures["avalanche_period"] == pytest.approx(7.0 / 3, abs=0.01)


def assert_regime(name, *expected):
    """Scene ``name`` is classified as (one of) ``expected``; on failure the
    message gives the measures behind the classification."""
    meta, sim, series = scene(name)
    omega, radius = float(meta["omega"]), drum_radius(meta)
    assert mill.classify_regime(series, omega, radius) in expected, \
        mill.regime_measures(series, omega, radius)


def test_a_slowly_turning_drum_slumps():
    """Froude 1e-3 (omega 0.31 rad/s): the bed turns with the wall until it
    avalanches, 10-15 deg at a time, about every second."""
    assert_regime("slumping", "slumping")


def test_a_drum_at_rest_is_at_rest():
    assert_regime("rest", "at rest")


def test_a_frictionless_drum_slips_under_its_charge():
    """mu = 0: the wall pushes only along its normals, which pass through
    the axis but for the polygon's facets (a lever of at most half a
    segment, 1.25 mm): no mean torque (within two errors of the block
    average, itself under 2 % of M g R), and the charge's centre stays under
    the axis."""
    assert_regime("slipping", "slipping")
    meta, sim, series = scene("slipping")
    mean, error = mill.block_average(series["motor_torque"])
    assert abs(mean) < 2.0 * error < 0.02 * sim.mass.sum() * G * drum_radius(meta)


def test_a_lifter_mill_far_above_critical_speed_centrifuges():
    """Froude 4: the charge rides the shell, co-rotating, its centre near the axis."""
    assert_regime("centrifuging", "centrifuging")


def test_a_slow_lifter_mill_rolls_or_cascades():
    """Froude 0.03: a lifted bed flowing down its surface."""
    assert_regime("slow_mill", "rolling", "cascading")


def test_a_lifter_mill_at_80_percent_of_critical_speed_cataracts():
    """Froude 0.64 (omega 80 % of the centrifuging sqrt(g / R)): grains are
    thrown from the lifters across the drum."""
    assert_regime("cataracting", "cataracting")


# ------------------------------------------------------------------ balances ---

# The balances, for a smooth drum and for the lifter mill at two speeds; each
# must be no 0 = 0: the torque (and power) at least this many standard errors
# from zero (measured: 19, 26 and 10.6; the cataracting charge's torque swings
# the most, with grains in flight).
BALANCE_SCENES = {"drum": 10.0, "slow_mill": 10.0, "cataracting": 5.0}


@pytest.mark.parametrize("name", list(BALANCE_SCENES))
def test_steady_motor_torque_balances_the_gravity_torque_of_the_charge(name):
    """Angular momentum about the axis, averaged over a steady window: the
    walls' torque T balances gravity's, -sum m x x g = -M g x_com for g =
    (0, -g), so <T> = M g <x_com>, within two standard errors of the block
    average of T - M g x_com.  The balance is not 0 = 0: T is positive
    (omega > 0 lifts the charge to +x) and many errors from zero."""
    meta, sim, series = scene(name)
    torque = series["motor_torque"]
    gravity = sim.mass.sum() * G * series["com_x"]
    mean, error = mill.block_average(torque - gravity)
    assert abs(mean) < 2.0 * error
    t_mean, t_error = mill.block_average(torque)
    assert t_mean > BALANCE_SCENES[name] * t_error
    assert np.mean(series["com_x"]) > 0 and np.mean(series["angle_com"]) > 0


@pytest.mark.parametrize("name", list(BALANCE_SCENES))
def test_power_drawn_is_the_energy_dissipated_plus_the_grains_energy_gained(name):
    """Energy over a steady window: the mean power omega T equals (energy
    dissipated + change of the grains' kinetic, potential and elastic energy)
    / duration, within two standard errors of the block average of the
    power.  (The Simulation counts the walls' work with each segment's
    midpoint velocity, the power with the contact point's: they differ by
    omega F.(z x (p - midpoint)), which averages out along the segments.)"""
    meta, sim, series = scene(name)
    duration = series["time"][-1] - series["time"][0]
    gained = (series["dissipated"][-1] - series["dissipated"][0]
              + series["energy"][-1] - series["energy"][0])
    mean, error = mill.block_average(series["power"])
    assert abs(mean - gained / duration) < 2.0 * error
    assert mean > BALANCE_SCENES[name] * error


@pytest.mark.parametrize("name", ["drum", "slow_mill"])
def test_contact_forces_turn_the_charge_by_the_motor_torque_alone(name):
    """Newton's third law for moments: a grain pair's forces act at one
    point, so they exert no net torque about the axis, and the contact
    forces and torques on the grains add up to the walls' torque,
    sum x x f + sum torque = T, to round-off (1e-9 of sum |x| |f|)."""
    meta, sim, series = scene(name)
    x, f = sim.x, sim.force
    total = float(np.sum(x[:, 0] * f[:, 1] - x[:, 1] * f[:, 0]) + sim.torque.sum())
    scale = float(np.sum(np.hypot(*x.T) * np.hypot(*f.T)))
    assert abs(total - sim.motor_torque()) < 1e-9 * scale


def test_angular_momentum_changes_by_the_motor_and_gravity_torques_step_by_step():
    """Velocity Verlet keeps the discrete balance L(k+1) - L(k) = dt/2
    (tau(k) + tau(k+1)) exactly, tau the total torque about the axis; with
    internal torques cancelling, tau = T - M g x_com (g = (0, -g)).  Over 50
    steps of the lifter mill, to round-off (1e-9 of |dt tau|)."""
    meta, sim, series = scene("slow_mill")
    mass, inertia = sim.mass, sim.inertia
    gravity = sim.view().gravity

    def momentum():
        x, v = sim.x, sim.v
        return float(np.dot(mass, x[:, 0] * v[:, 1] - x[:, 1] * v[:, 0])
                     + np.dot(inertia, sim.w))

    def torque():
        centre = mill.centre_of_mass(mass, sim.x)
        return sim.motor_torque() + mass.sum() * (centre[0] * gravity[1]
                                                  - centre[1] * gravity[0])

    before, tau = momentum(), torque()
    worst, scale, dt = 0.0, 0.0, sim.view().dt
    for _ in range(50):
        sim.step(1)
        after, tau_next = momentum(), torque()
        worst = max(worst, abs(after - before - 0.5 * dt * (tau + tau_next)))
        scale = max(scale, abs(dt * tau))
        before, tau = after, tau_next
    assert worst < 1e-9 * scale

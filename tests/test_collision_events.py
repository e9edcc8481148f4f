"""Collision events (``mill.Simulation(collisions=True)``, ``CollisionRecorder``):
what each contact took from the grains' motion, from first touch to separation,
against the energies of analytic impacts and slides; the ledger that adds the
events up to the contacts' work; the wear of the walls; the breakage rate.

Conventions (mill.py's module docstring): 2D disks per metre of depth,
m = rho pi r^2, I = m r^2 / 2; an event's energies are J/m (``EVENT_FIELDS``).
"""

import math
import os

import numpy as np
import pytest

import mill
import millRun
from conftest import G, MILL_MESH, RHO, disk_mass, effective_mass, frictionless

FIELDS = list(mill.EVENT_FIELDS)
DURATION, IMPACT, NORMAL, TANGENTIAL = (FIELDS.index(k) for k in (
    "duration", "impact_energy", "normal_energy", "tangential_energy"))
IMPULSE, ARCHARD = FIELDS.index("normal_impulse"), FIELDS.index("archard")
DISSIPATION = [FIELDS.index(k) for k in mill.DISSIPATION_FIELDS]
FLOOR = [[[np.array([-1.0, 0.0]), np.array([1.0, 0.0])], [0.0, 0.0]]]


def closed_events(sim, steps):
    """Step ``sim`` until its one event has closed (at most ``steps``): the
    ``CollisionRecord`` of what closed."""
    for _ in range(steps):
        sim.step(1)
        if len(sim._collisions.closed):
            return sim.take_collisions()
    raise AssertionError("the event never closed")


def hertz_dt(kn, m_eff, v, steps):
    return mill.hertz_contact_time(kn, m_eff, v) / steps


# ------------------------------------------------------------ normal impacts ---

@pytest.mark.parametrize("partner", ["grain", "wall"])
def test_normal_impact_event_dissipates_one_minus_e_squared_of_its_impact_energy(partner):
    """Head on, no friction, no gravity: the event's impact energy is
    1/2 m* v^2 exactly (no force acts before the first step in contact), and
    its normal energy what the dashpot took, (1 - e^2) 1/2 m* v^2, e the
    restitution of ``mill.restitution`` at that speed (m* = m1 m2 / (m1 + m2),
    m against a wall).  The event's energy is what the grains lost to 1e-12
    (measured: the trapezoidal sum over the half-step velocities is velocity
    Verlet's energy change); the bounce's e converges to the ODE's as
    dt / t_c (where the contact begins and ends between steps: measured
    7e-4 at 400 steps per contact, 1.7e-4 at 1600), so at 2000 steps, with
    the ODE's e from 20,000, (1 - e^2) is within 1e-3 as the issue asks."""
    r, v, kn, gn = 2e-3, 0.8, 1e8, 40.0
    m = disk_mass(r)
    if partner == "grain":
        m_eff = effective_mass(m, m)
        x = np.array([[0.0, 0.0], [2 * r + 1e-6, 0.0]])
        vel = np.array([[0.5 * v, 0.0], [-0.5 * v, 0.0]])
        walls = []
    else:
        m_eff = m
        x, vel, walls = np.array([[0.0, r + 1e-6]]), np.array([[0.0, -v]]), FLOOR
    dt = hertz_dt(kn, m_eff, v, 2000)
    sim = mill.Simulation(x, vel, np.zeros(len(x)), np.full(len(x), r), RHO, walls,
                          frictionless(kn, gn), dt, gravity=(0.0, 0.0), collisions=True)
    before = sim.kinetic_energy()
    record = closed_events(sim, 20000)
    assert len(record.kind) == 1 and record.kind[0] == (mill.GRAIN if partner == "grain"
                                                        else mill.WALL)
    event = record.event[0]
    e = mill.restitution(kn, gn, m_eff, v, steps=20000)
    assert 0.3 < e < 0.9
    assert event[IMPACT] == pytest.approx(0.5 * m_eff * v ** 2, rel=1e-12)
    assert event[NORMAL] == pytest.approx((1 - e ** 2) * 0.5 * m_eff * v ** 2, rel=1e-3)
    # ... and what the grains lost, to round-off:
    assert event[NORMAL] == pytest.approx(before - sim.kinetic_energy(), rel=1e-10)
    assert event[TANGENTIAL] == 0.0
    # The normal impulse is the momentum it reversed, m* (1 + e) v.
    assert event[IMPULSE] == pytest.approx(m_eff * (1 + e) * v, rel=1e-3)
    assert event[DURATION] == pytest.approx(mill.hertz_contact_time(kn, m_eff, v),
                                            rel=0.15)  # (damped: shorter than Hertz's)


# ----------------------------------------------------------- oblique impact ---

def test_oblique_disc_sliding_throughout_dissipates_mu_jn_u0_less_half_kappa_mu_jn_squared():
    """A disc without spin hits a flat wall obliquely, fast enough along it
    to slide throughout.  The friction force is mu fn against the slip u at
    every instant, so the tangential impulse is J_t = mu J_n, and it changes
    the slip speed u (the contact point's: v_t + r w) through the disc's
    velocity (dv_t = -dJ_t / m) and spin (r dw = -r^2 dJ_t / I):
    du = -kappa dJ_t, kappa = 1/m + r^2/I = 3/m for a disc (I = m r^2/2).  So
    the friction's work is

        int u dJ_t = int_0^{mu J_n} (u0 - kappa J) dJ = mu J_n u0 - kappa (mu J_n)^2 / 2.

    Two things stand between that and mill: the lever arm is r - overlap/2
    (overlap/r ~ 3e-3 here, so kappa is 3/m to 2e-3), and the Kelvin-Voigt
    spring holds the capped force only once stretched to it, after
    mu fn / (kt u0) ~ 1e-3 of the contact: measured 4.6e-3 off, within the
    1e-2 allowed; the normal energy, as head on, (1 - e^2) 1/2 m v_n^2 to
    1e-3."""
    r, kn, gn, mu = 2e-3, 1e8, 40.0, 0.2
    v_n, u0 = 0.8, 3.0  # slip left at the end: u0 - 3 mu (1 + e) v_n > 1.7 m/s
    m = disk_mass(r)
    dt = hertz_dt(kn, m, v_n, 2000)
    kt, gt = 1e6, 0.0
    sim = mill.Simulation(np.array([[0.0, r + 1e-6]]), np.array([[u0, -v_n]]), np.zeros(1),
                          np.array([r]), RHO, FLOOR, [[kn, gn], [kt, gt, mu]], dt,
                          gravity=(0.0, 0.0), collisions=True)
    event = closed_events(sim, 20000).event[0]
    e = mill.restitution(kn, gn, m, v_n, steps=20000)
    assert sim.v[0, 0] + r * sim.w[0] > 1.5  # still sliding at the end
    j_n = event[IMPULSE]
    assert j_n == pytest.approx(m * (1 + e) * v_n, rel=1e-3)
    kappa = 3.0 / m
    want = mu * j_n * u0 - 0.5 * kappa * (mu * j_n) ** 2
    assert event[TANGENTIAL] == pytest.approx(want, rel=1e-2)
    assert event[NORMAL] == pytest.approx((1 - e ** 2) * 0.5 * m * v_n ** 2, rel=1e-3)
    # Both are what the disc lost, to the discretisation (velocity Verlet's).
    lost = 0.5 * m * (u0 ** 2 + v_n ** 2) - sim.kinetic_energy() - sim.rotational_energy()
    assert event[NORMAL] + event[TANGENTIAL] == pytest.approx(lost, rel=1e-4)


# -------------------------------------------------------------- a slide's wear ---

def test_disc_sliding_on_a_flat_does_shear_work_mu_m_g_and_archard_m_g_times_its_slip():
    """A disc resting on a floor (its overlap at equilibrium, fn = m g) is
    launched along it without spin: friction mu m g brakes it (dv/dt =
    -mu g) and spins it up (r dw/dt = -2 mu g), so the slip speed falls as
    u = u0 - 3 mu g t and the slip distance is s(t) = u0 t - 3/2 mu g t^2
    until it rolls.  The friction's work on the floor is mu m g s and
    Archard's sum fn |u| dt is m g s: per segment (WEAR_FIELDS) as in the
    event.  The tangential spring starts from its resting stretch and the
    lever arm is r - overlap/2 (overlap/r = 2e-5): 1e-3."""
    r, kn, mu = 5e-3, 1e9, 0.3
    m = disk_mass(r)
    overlap = (m * G / kn) ** (2 / 3)
    k_lin = 1.5 * kn * math.sqrt(overlap)
    gn, kt = math.sqrt(k_lin * m), 1e6
    gt = math.sqrt(kt * m / 3)
    dt = 2 * math.pi / math.sqrt(max(k_lin / m, 3 * kt / m)) / 60
    floor = [[[np.array([-1.0, 0.0]), np.array([1.0, 0.0])], [0.0, 0.0]],
             [[np.array([1.0, 0.0]), np.array([2.0, 0.0])], [0.0, 0.0]]]
    sim = mill.Simulation(np.array([[0.0, r - overlap]]), np.zeros((1, 2)), np.zeros(1),
                          np.array([r]), RHO, floor, [[kn, gn], [kt, gt, mu]], dt,
                          collisions=True)
    sim.step(200)  # settled
    sim.take_collisions()
    start = sim.contact.event[0].copy()
    u0 = 1.0
    sim.v[0] = (u0, 0.0)
    t_roll = u0 / (3 * mu * G)
    steps = int(0.8 * t_roll / dt)
    sim.step(steps)
    t = steps * dt
    slip = u0 * t - 1.5 * mu * G * t ** 2
    event = sim.contact.event[0] - start
    assert event[TANGENTIAL] == pytest.approx(mu * m * G * slip, rel=1e-3)
    assert event[ARCHARD] == pytest.approx(m * G * slip, rel=1e-3)
    wear = sim.take_collisions().wear
    shear, archard = (list(mill.WEAR_FIELDS).index(k) for k in ("shear_work", "archard"))
    assert wear[0, shear] == pytest.approx(event[TANGENTIAL], rel=1e-12)
    assert wear[0, archard] == pytest.approx(event[ARCHARD], rel=1e-12)
    assert wear[1].tolist() == [0.0] * 4  # the segment it never touched


# ------------------------------------------------------------------ the ledger ---

def lifter_mill(froude=0.8, dt_factor=1.0, seed=0):
    args = millRun.parse_args(["--mesh", MILL_MESH, "--radius", "4e-3", "5e-3", "--kn", "3e7",
                               "--no-stress", "--froude", str(froude), "--seed", str(seed)])
    scene, state = millRun.build_scene(args)
    return scene._replace(collisions=True, dt=scene.dt * dt_factor), state


@pytest.fixture(scope="module")
def turning_lifter_mill():
    """The lifter mill at Froude 0.8 after 2,000 steps from its lattice,
    with what it recorded."""
    scene, state = lifter_mill()
    sim = mill.Simulation.from_scene(scene, state)
    open_before = sim.contact.event.copy()
    sim.step(2000)
    return sim, open_before, sim.take_collisions()


def test_closed_and_open_events_add_up_to_the_contacts_work_in_a_turning_lifter_mill(
        turning_lifter_mill):
    """Every step's -(fn u_n + ft u_t) dt of every contact lands in exactly
    one event, through neighbour-list builds and wall contacts that move on
    along the shell: closed + open = the contacts' work to round-off (1e-9;
    a few thousand additions in other orders).  And the contacts' work less
    the springs' energy is the energy balance's dissipated energy but for
    velocity Verlet's error: within 1 % here (the next test: it is the
    integrator's, falling as dt^2)."""
    sim, open_before, record = turning_lifter_mill
    assert sim.rebuilds > 10 and len(record.kind) > 100
    assert (record.kind == mill.WALL).sum() > 10
    closed = record.event[:, DISSIPATION].sum()
    still_open = record.open.event[:, DISSIPATION].sum() - open_before[:, DISSIPATION].sum()
    assert closed + still_open == pytest.approx(record.work, rel=1e-9)
    balance = sim.dissipated_energy() + sim.elastic_energy()
    assert record.work == pytest.approx(balance, rel=1e-2)


def test_the_ledgers_gap_to_the_energy_balance_is_the_integrators_error():
    """The contacts' work less the elastic energy, against the energy
    balance's dissipated energy, on one impact-rich stretch of the lifter
    mill at dt and at dt/2 from the same state: the gap is velocity
    Verlet's energy error, and halves with dt.  First order, not second:
    the brief's normal force jumps by gn |u_n| at first touch (its dashpot
    acts from the first overlap), and a force that jumps between steps
    costs O(dt) per impact.  Measured on this stretch: 4.2e-4, 2.3e-4 and
    1.2e-4 J/m at dt, dt/2, dt/4 (of 1.7 J/m of work; without the dashpot
    the ratio is erratic, the elastic bed's flow itself changing)."""
    gaps = []
    for factor in (1.0, 0.5):
        scene, state = lifter_mill(dt_factor=factor)
        sim = mill.Simulation.from_scene(scene, state)
        sim.step(int(round(1200 / factor)))
        record = sim.take_collisions()
        gaps.append(record.work - sim.elastic_energy() - sim.dissipated_energy())
        assert abs(gaps[-1]) < 1e-3 * record.work
    assert 1.6 < gaps[0] / gaps[1] < 2.4


def test_halving_the_time_step_moves_the_mean_impact_energy_within_its_error(
        turning_lifter_mill):
    """The lifter mill's flowing bed (from the fixture's state) for the same
    0.044 s at dt and at dt/2: the mean impact energy of the events that
    close differs by less than three standard errors of the two means (each
    the spread of the events over the root of their number: ~400 events,
    some 8 % of the mean each).  A scaled-down check that the impact energy
    does not hang on the step (an impact's speed taken a step late would
    shift it by the step's share of the approach); tests/tools/
    study_collisions.py does it over independent starts."""
    sim = turning_lifter_mill[0]
    state = mill.State(sim.x.copy(), sim.v.copy(), sim.w.copy(), sim.view().time, sim.steps,
                       sim.view().contact, (sim.force.copy(), sim.torque.copy()))
    scene = lifter_mill()[0]
    means = []
    for factor in (1.0, 0.5):
        halved = mill.Simulation.from_scene(scene._replace(dt=scene.dt * factor), state)
        halved.step(int(round(1500 / factor)))
        impact = halved.take_collisions().event[:, IMPACT]
        assert len(impact) > 200
        means.append((impact.mean(), impact.std() / math.sqrt(len(impact))))
    (a, ea), (b, eb) = means
    assert abs(a - b) < 3 * math.hypot(ea, eb)


def test_each_segments_wear_sums_its_wall_contacts_steps(turning_lifter_mill):
    """The wear per segment (WEAR_FIELDS) over the run equals the grain-wall
    events' sums, closed plus open (less what was open at the start): the
    same steps counted by segment instead of by event, to round-off; the
    impacts, the wall events that began (all of them here: the lattice
    starts apart from the wall)."""
    sim, open_before, record = turning_lifter_mill
    assert not (open_before[:, DURATION] > 0).any()
    wall = record.kind == mill.WALL
    open_wall = record.open.kind == mill.WALL
    wear = record.wear.sum(axis=0)
    columns = list(mill.WEAR_FIELDS)
    for name, field in (("normal_energy", NORMAL), ("shear_work", TANGENTIAL),
                        ("archard", ARCHARD)):
        events = record.event[wall, field].sum() + record.open.event[open_wall, field].sum()
        assert wear[columns.index(name)] == pytest.approx(events, rel=1e-9), name
    assert wear[columns.index("impacts")] == wall.sum() + open_wall.sum()


def test_recording_collisions_changes_no_trajectory():
    scene, state = lifter_mill()
    plain = mill.Simulation.from_scene(scene._replace(collisions=False), state)
    recorded = mill.Simulation.from_scene(scene, state)
    plain.step(600)
    recorded.step(600)
    assert plain.contact.event is None and recorded.contact.event is not None
    for name in ("x", "v", "w", "force", "torque"):
        np.testing.assert_array_equal(getattr(plain, name), getattr(recorded, name))
    with pytest.raises(ValueError, match="collisions=True"):
        plain.take_collisions()
    with pytest.raises(ValueError, match="collision events"):
        recorded.step(1, brief_api=True)


def test_a_resumed_simulation_records_what_the_uninterrupted_one_records():
    """From a state whose history holds the open events (``Contacts.event``,
    a frame's contact_event): the events that close later, the wear and the
    work, to the bit."""
    scene, state = lifter_mill()
    whole = mill.Simulation.from_scene(scene, state)
    whole.step(900)
    whole.take_collisions()
    resumed = mill.Simulation.from_scene(scene, mill.State(
        whole.x.copy(), whole.v.copy(), whole.w.copy(), whole.view().time, whole.steps,
        whole.view().contact, (whole.force.copy(), whole.torque.copy())))
    whole.step(900)
    resumed.step(900)
    a, b = whole.take_collisions(), resumed.take_collisions()
    assert len(a.kind) > 50
    for name in ("kind", "i", "j", "event", "wear"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.work == b.work
    np.testing.assert_array_equal(a.open.event, b.open.event)


def test_a_scene_in_an_ensemble_records_to_the_bit_what_it_records_alone():
    """Three lifter mills, two recording, stepped together; then the first
    leaves: each recording scene's events, wear and work are its lone run's,
    to the bit, and the one that does not record shows none."""
    made = [lifter_mill(0.8), lifter_mill(0.3, seed=1), lifter_mill(1.2, seed=2)]
    made[2] = (made[2][0]._replace(collisions=False), made[2][1])
    together = mill.Ensemble([s for s, _ in made], [st for _, st in made])
    alone = {k: mill.Ensemble([made[k][0]], [made[k][1]]) for k in (0, 1)}
    for steps, keys, leaving in ((700, (0, 1), False), (700, (0, 1), True), (500, (1,), False)):
        together.step(steps)
        for k in keys:
            alone[k].step(steps)
            a, b = together.take_collisions(k), alone[k].take_collisions(0)
            for name in ("kind", "i", "j", "event", "wear"):
                np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
            assert a.work == b.work
            np.testing.assert_array_equal(a.open.event, b.open.event)
        assert together.view(2).contact.event is None
        if leaving:
            together.remove([0])


# --------------------------------------------------------------------- breakage ---

def test_events_at_the_median_breakage_energy_break_half_a_grain_each():
    """P(E50) = 1/2 whatever the spread and the truncation, so n impacts at
    E50 on one grain in one second break 0.5 n of it; and P rises through
    the lognormal to 1 at Emax."""
    for emax in (math.inf, 40.0):
        assert mill.breakage_rate(np.full(10, 5.0), 1, 1.0, 5.0, 0.7, emax) == pytest.approx(
            5.0, rel=1e-12)
        p = mill.breakage_probability(np.array([0.0, 1.0, 5.0, 20.0, 39.0, 40.0, 80.0]),
                                      5.0, 0.7, emax)
        assert p[0] == 0.0 and np.all(np.diff(p) > 0) == math.isinf(emax)
        assert (p[-2:] == 1.0).all() != math.isinf(emax)  # 1 from Emax on
    # Untruncated, a plain lognormal: P(E50 e^sigma) = Phi(1).
    assert mill.breakage_probability(5.0 * math.e ** 0.7, 5.0, 0.7) == pytest.approx(
        0.5 * (1 + math.erf(1 / math.sqrt(2))), rel=1e-12)
    # Counts weigh the energies: per grain and per second.
    assert mill.breakage_rate([5.0, 1e9], 4, 2.0, 5.0, 0.7, counts=[8, 2]) == pytest.approx(
        (8 * 0.5 + 2 * 1.0) / 8, rel=1e-12)


@pytest.mark.parametrize("args, match", [
    ((0.0, 0.7), "e50"), ((5.0, 0.0), "sigma"), ((5.0, -1.0), "sigma"),
    ((5.0, 0.7, 5.0), "emax"), ((math.nan, 0.7), "e50")])
def test_breakage_refuses_bad_parameters_by_name(args, match):
    with pytest.raises(ValueError, match=match):
        mill.breakage_probability(1.0, *args)


def test_breakage_rate_refuses_no_grains_nan_energies_and_mismatched_counts():
    with pytest.raises(ValueError, match="grains"):
        mill.breakage_rate([1.0], 0, 1.0, 5.0, 0.7)
    with pytest.raises(ValueError, match="NaN"):
        mill.breakage_rate([math.nan], 1, 1.0, 5.0, 0.7)
    with pytest.raises(ValueError, match="counts"):
        mill.breakage_rate([1.0, 2.0], 1, 1.0, 5.0, 0.7, counts=[1])
    with pytest.raises(ValueError, match="duration"):
        mill.breakage_rate([1.0], 1, 0.0, 5.0, 0.7)


# -------------------------------------------------------------------- millRun ---

TINY = ["--mesh", MILL_MESH, "--grains", "40", "--radius", "4e-3", "5e-3", "--kn", "3e7",
        "--quiet", "--no-stress"]


def frames_of(folder):
    meta = mill.read_meta(folder)
    return [mill.read_frame(path, meta) for path in mill.list_frames(folder)]


def test_a_resumed_run_writes_the_collisions_of_the_uninterrupted_run(tmp_path):
    """Killed after frame 2 and resumed: every later frame's spectra, sums,
    wear, work and open events are the uninterrupted run's, to the bit (the
    open events go on from the last frame's contact_event); and the
    summary's ledger closes over the resumed run as over the whole one."""
    whole, part = str(tmp_path / "whole"), str(tmp_path / "part")
    run = TINY + ["--collisions", "--time", "0.08", "--frames", "4"]
    assert millRun.main(run + ["--out", whole]) == 0
    assert millRun.main(run + ["--out", part]) == 0
    for path in mill.list_frames(part)[3:]:
        os.remove(path)
    assert millRun.main(run + ["--out", part, "--resume"]) == 0
    a, b = frames_of(whole), frames_of(part)
    assert len(a) == len(b) == 5 and a[4]["collision_count"].sum() > 10
    for fa, fb in zip(a[3:], b[3:]):
        for key in mill.COLLISION_FRAME_KEYS:
            np.testing.assert_array_equal(fa[key], fb[key], err_msg=key)
    for folder in (whole, part):
        closed, still_open, work, balance, elastic = mill.read_summary(folder)[
            "collision_ledger"]
        assert closed + still_open == pytest.approx(work, rel=1e-9)
        assert work - elastic == pytest.approx(balance, rel=1e-2)


def test_a_run_without_collisions_writes_frames_key_for_key_as_before(tmp_path):
    out = str(tmp_path / "plain")
    assert millRun.main(TINY + ["--time", "0.02", "--frames", "2", "--out", out]) == 0
    assert not mill.read_meta(out)["collisions"]
    for frame in frames_of(out):
        assert not set(mill.COLLISION_FRAME_KEYS) & set(frame)
    assert "collision_rate" not in mill.read_summary(out)


@pytest.mark.parametrize("extra, match", [
    (["--breakage", "5", "0.7"], "add --collisions"),
    (["--collisions", "--breakage", "5"], "E50 SIGMA"),
    (["--collisions", "--breakage", "0", "0.7"], "e50"),
    (["--collisions", "--breakage", "5", "0.7", "2"], "emax"),
    (["--collisions", "--brief-api"], "--brief-api")])
def test_millrun_refuses_bad_collision_options_by_name_before_writing(tmp_path, capsys,
                                                                      extra, match):
    out = tmp_path / "out"
    assert millRun.main(TINY + extra + ["--time", "0.02", "--out", str(out)]) == 2
    assert match in capsys.readouterr().err
    assert not out.exists()


def test_millrun_prints_the_breakage_rate_of_each_grain_class(tmp_path, capsys):
    """--breakage E50 SIGMA: the summary's rate per grain class is
    breakage_rate on its class's specific impact spectrum (bin centres,
    over the window and the class's grains), and millRun prints it."""
    out = str(tmp_path / "run")
    e50, sigma = 0.01, 0.8  # (a weak grain, so that a short run breaks some)
    assert millRun.main(TINY + ["--collisions", "--breakage", str(e50), str(sigma), "--time",
                                "0.06", "--frames", "4", "--out", out]) == 0
    printed = capsys.readouterr().out
    assert f"breakage (E50 {e50:g} J/kg, sigma {sigma:g}" in printed
    summary = mill.read_summary(out)
    start, end = summary["collision_window"]
    centres = np.concatenate([mill.spectrum_centres(), [mill.SPECTRUM_EDGES[-1]]])
    for spectrum, grains, rate in zip(summary["class_impact_spectrum"],
                                      summary["class_grains"], summary["breakage_rate"]):
        if grains == 0:
            assert math.isnan(rate)
            continue
        assert rate == pytest.approx(mill.breakage_rate(
            centres, grains, end - start, e50, sigma, counts=spectrum[1:]), rel=1e-12)
    assert np.nansum(summary["breakage_rate"]) > 0

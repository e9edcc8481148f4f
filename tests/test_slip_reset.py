"""The tangential spring's reset when the Coulomb cap acts: the brief's
(``slip_reset="brief"``, the default), which can store energy that no work
gave the spring, and the energy-safe "spring" reset; the energy the brief's
resets create, counted so that the energy check names its cause."""

import math
import os

import numpy as np
import pytest

import mill
import millRun
from conftest import MESHES, RHO, box_gas, disk_mass, square_box

KN, KT, GT, MU, DT = 5e7, 2e4, 2.0, 0.5, 1e-6
FN = 0.2   # N/m: a light load, mu fn = 0.1 N/m
SLIDE = 0.5  # m/s: gt u_t = 1 N/m, ten times the cap


def law(displacement, u_t, slip_reset, fn=FN):
    """One step of the tangential law on one contact: (ft, new dt, the law's
    energy balance over the step)."""
    old, u_t = np.array([displacement]), np.array([u_t])
    ft, new = mill.spring_dashpot_coulomb_tangential_force(
        old, u_t, np.array([fn]), KT, GT, MU, DT, slip_reset)
    balance = float(mill.tangential_energy_balance(ft, u_t, DT, KT, old, new))
    return float(ft[0]), float(new[0]), balance


def test_the_brief_reset_stores_energy_no_work_gave_the_spring_and_spring_does_not():
    """A wall slides past a lightly pressed disk at 0.5 m/s for 100 steps,
    then stops.  The work the contact's force does on the slip is the
    friction's, -mu fn u_t per second; a passive law can store in its
    spring no more than the slip's work on it.  The brief's reset leaves the
    spring at (mu fn - gt u_t)/kt, against the slip, holding
    (gt u_t - mu fn)^2 / (2 kt), more than all the friction's work: energy
    from no work, which pushes the grain along its old slip when the wall
    stops.  "spring" is stretched by the slip itself, step by step, up to
    the capped force, never beyond, and recoils against the old slip."""
    cap = MU * FN
    for slip_reset in ("brief", "spring"):
        d, balance = 0.0, []
        for _ in range(100):
            stretched, before = d + SLIDE * DT, d
            ft, d, step_balance = law(d, SLIDE, slip_reset)
            assert ft == pytest.approx(-cap, rel=1e-12)  # the force: the same Coulomb cap
            # The balance, by hand: the force's work on the slip + the spring's change.
            assert step_balance == pytest.approx(
                ft * SLIDE * DT + 0.5 * KT * (d * d - before * before), rel=1e-9, abs=1e-30)
            balance.append(step_balance)
            if slip_reset == "spring":  # never longer than the slip stretched it: passive
                assert abs(d) <= abs(stretched) * (1 + 1e-12) and step_balance <= 1e-30
        friction_work = cap * SLIDE * DT * 100
        if slip_reset == "brief":
            assert d == pytest.approx((cap - GT * SLIDE) / KT, rel=1e-12)
            assert d < 0 < SLIDE  # the spring stretched against its own slip
            stored = (GT * SLIDE - cap) ** 2 / (2 * KT)
            assert 0.5 * KT * d * d == pytest.approx(stored, rel=1e-12)
            assert stored > friction_work  # more than all the work done on the contact
            assert sum(balance) == pytest.approx(stored - friction_work, rel=1e-9)
        else:  # stretched by the slip, step by step, up to the capped force
            assert d == pytest.approx(cap / KT, rel=1e-12)
            assert sum(balance) < 0
        # The wall stops: the spring gives back what it holds, as far as the cap lets it.
        ft, _, _ = law(d, 0.0, slip_reset)
        if slip_reset == "brief":
            assert ft == pytest.approx(cap)  # a push along the old slip, from no work
        else:
            assert ft == pytest.approx(-cap)  # the elastic recoil of a stretch the slip made


@pytest.mark.parametrize("seed", range(3))
def test_sticking_contacts_are_the_same_under_both_resets(seed):
    rng = np.random.default_rng(seed)
    n = 200
    displacement = rng.uniform(-1e-6, 1e-6, n)
    u_t = rng.uniform(-1e-3, 1e-3, n)
    fn = rng.uniform(0.5, 2.0, n)
    brief = mill.spring_dashpot_coulomb_tangential_force(displacement, u_t, fn, KT, GT, MU, DT,
                                                         "brief")
    spring = mill.spring_dashpot_coulomb_tangential_force(displacement, u_t, fn, KT, GT, MU,
                                                          DT, "spring")
    stuck = np.abs(KT * (displacement + u_t * DT) + GT * u_t) <= MU * fn
    assert stuck.sum() > n / 2
    for a, b in zip(brief, spring):
        np.testing.assert_array_equal(a[stuck], b[stuck])
    np.testing.assert_array_equal(brief[0], spring[0])  # the force is the same everywhere
    # Where capped, "spring" never lengthens: |dt_new| <= |dt + u_t dt|.
    stretched = np.abs(displacement + u_t * DT)
    assert (np.abs(spring[1]) <= stretched * (1 + 1e-12)).all()
    assert (np.abs(spring[1]) <= MU * fn / KT * (1 + 1e-12)).all()


def test_contact_solve_and_the_law_agree_under_either_reset():
    for slip_reset in mill.SLIP_RESETS:
        c = [mill.WALL, [0, 3], [-1e-6, 0.0], np.array([0.0, 1.0]), np.zeros(2)]
        # dv along t = (-1, 0): u_t = SLIDE.
        fn, ft = mill.contact_solve(c, np.array([-SLIDE, 0.0]), [[KN, 0.0], [KT, GT, MU]], DT,
                                    slip_reset)
        want_fn = KN * 1e-9
        want_ft, want_d, _ = law(0.0, SLIDE, slip_reset, fn=want_fn)
        assert (fn, ft, c[2][1]) == pytest.approx((want_fn, want_ft, want_d), rel=1e-12)
    with pytest.raises(ValueError, match="slip_reset must be one of 'brief', 'spring'"):
        mill.contact_solve(c, np.zeros(2), [[KN, 0.0], [KT, GT, MU]], DT, "spring ")


# -- the packed bed: a run the brief's reset stops -------------------------------

R_GRAIN = 0.25e-3


def packed_bed(n):
    """n equal disks (r = 0.25 mm) of a hexagonal lattice of spacing
    2r(1 - 1e-4), every grain touching its neighbours, at the bottom of the
    smooth drum (meshes/drum.msh), and the drum's segments."""
    ends = mill.segment_arrays(mill.set_segments(os.path.join(MESHES, "drum.msh")))[0]
    radius = mill.boundary_radius(ends)
    pitch = 2 * R_GRAIN * (1 - 1e-4)
    rows = []
    for k in range(int(radius / pitch)):
        y = -radius + 1.5 * R_GRAIN + k * pitch * math.sqrt(3) / 2
        xs = np.arange(-radius, radius, pitch) + (pitch / 2 if k % 2 else 0.0)
        rows.append(np.stack([xs, np.full(len(xs), y)], axis=1))
    points = np.concatenate(rows)
    inside = np.hypot(*points.T) < radius * math.cos(math.pi / len(ends)) - 1.2 * R_GRAIN
    points = points[inside]
    return points[np.lexsort((points[:, 0], points[:, 1]))][:n], ends, radius


def bed_run(slip_reset, n=200, steps=3000, every=10, dt=3.21e-6):
    """The bed with the drum turning at Froude 0.3 from the first step, the
    default law and dt (3.21e-6 s: t_c/30), check_energy every ``every`` steps:
    (Simulation, the error or None, the lowest dissipated energy seen)."""
    x, ends, radius = packed_bed(n)
    param = mill.contact_parameters(5e7, disk_mass(R_GRAIN) / 2)
    sim = mill.Simulation(x, np.zeros_like(x), np.zeros(n), np.full(n, R_GRAIN), RHO, ends,
                          param, dt, omega_wall=mill.froude_speed(0.3, radius, 9.81),
                          rotate_boundary=False, slip_reset=slip_reset)
    lowest = 0.0
    for _ in range(steps // every):
        sim.step(every)
        lowest = min(lowest, sim.dissipated_energy())
        try:
            sim.check_energy()
        except mill.InstabilityError as err:
            return sim, err, lowest
    return sim, None, lowest


def test_a_packed_bed_the_brief_reset_stops_runs_on_with_the_spring_reset():
    sim, err, lowest = bed_run("brief")
    assert sim.law_energy > 0  # the tangential law created energy
    if err is not None:  # (it does, at step 1060 here: the message names the law, not dt)
        message = str(err)
        assert "--slip-reset spring" in message and "brief's slip reset" in message, message
        assert "lower dt" not in message and "the law created it, not the time step" in message
        assert lowest < 0
    safe, safe_err, safe_lowest = bed_run("spring")
    assert safe_err is None and safe.steps == 3000
    assert safe_lowest >= 0.0 and safe.law_energy < 0  # a passive law: it only took energy
    assert safe.dissipated_energy() > 0


def test_a_too_large_step_still_stops_with_the_time_step_message():
    """Frictional grains (a capped tangential dashpot) at dt = 0.3 t_c:
    velocity Verlet gains energy at every impact, which the step checks let
    through.  The tangential law's balance is counted (it took energy) and
    the check blames the step.  (The packed bed above at t_c/4 stops at the
    time it stops at t_c/30, with the same energy: there the law is the
    cause, as the issue measured, and the check says so.)"""
    x, v, r, length = box_gas(40, 0.45, seed=1)
    kn = 1e9
    dt = 0.3 * mill.hertz_contact_time(kn, 0.5 * float(disk_mass(r.min())), 2.0)
    sim = mill.Simulation(x, v, np.zeros(len(r)), r, RHO, square_box(length),
                          [[kn, 0.0], [0.0, 0.01, 0.5]], dt, gravity=(0.0, 0.0))
    with pytest.raises(mill.InstabilityError) as info:
        for _ in range(300):
            sim.step(10)
            sim.check_energy()
    message = str(info.value)
    assert "lower dt" in message and "--slip-reset" not in message, message
    assert sim.law_energy < 0 < -sim.dissipated_energy()
    tc = mill.hertz_contact_time(5e7, disk_mass(R_GRAIN) / 2, 1.0)
    bed, err, _ = bed_run("brief", dt=0.25 * tc)
    assert err is not None and "the law created it" in str(err)
    assert bed.time == pytest.approx(0.0034, rel=0.02)  # where t_c/30 stops too


def test_the_list_api_and_the_fast_path_agree_with_the_spring_reset():
    """The lifter mill's tiny scene: its wall contacts slide and cap."""
    args = millRun.parse_args(["--mesh", os.path.join(MESHES, "mill.msh"), "--grains", "40",
                               "--radius", "4e-3", "5e-3", "--kn", "3e7",
                               "--slip-reset", "spring"])
    scene, start = millRun.build_scene(args)
    assert scene.slip_reset == "spring"
    settle = mill.Simulation.from_scene(scene, start)
    settle.step(4000)  # the charge on the wall, carried and sliding
    state = mill.State(settle.x, settle.v, settle.w, settle.view().time, settle.steps,
                       settle.history(), (settle.force, settle.torque))
    fast, lists = (mill.Simulation.from_scene(scene, state) for _ in range(2))
    brief = mill.Simulation.from_scene(scene._replace(slip_reset="brief"), state)
    assert fast.view().slip_reset == lists.view().slip_reset == "spring"
    for _ in range(8):
        fast.step(75)
        brief.step(75)
        lists.step(75, brief_api=True)
        np.testing.assert_allclose(lists.x, fast.x, rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(lists.v, fast.v, rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(lists.contact.displacement, fast.contact.displacement,
                                   rtol=1e-8, atol=1e-14)
    # The resets acted (the brief's run went elsewhere), and both paths took "spring".
    assert np.abs(brief.x - fast.x).max() > 1e-3 * scene.radius.min()


def test_millrun_records_the_reset_and_lammps_refuses_the_spring_reset(tmp_path, capsys):
    out = str(tmp_path / "spring")
    tiny = ["--mesh", os.path.join(MESHES, "mill.msh"), "--grains", "20", "--radius", "4e-3",
            "5e-3", "--kn", "3e7", "--time", "0.01", "--frames", "2", "--quiet", "--no-stress"]
    assert millRun.main(tiny + ["--slip-reset", "spring", "--out", out]) == 0
    assert "slip reset spring" in capsys.readouterr().out
    assert mill.read_scene(out).slip_reset == "spring"
    meta = dict(np.load(os.path.join(out, "meta.npz")))
    meta.pop("slip_reset")  # a folder written before the choice: the brief's
    np.savez(os.path.join(out, "meta.npz"), **meta)
    assert mill.read_scene(out).slip_reset == "brief"
    assert millRun.main(tiny + ["--engine", "lammps", "--slip-reset", "spring",
                                "--out", str(tmp_path / "lammps")]) == 2
    error = capsys.readouterr().err
    assert "--slip-reset spring" in error and "linear_history" in error and "built-in" in error


def test_scenes_of_either_slip_reset_move_in_one_ensemble_as_each_alone():
    """20 grains falling into the mill and sliding on its walls, with the
    brief's reset and the energy-safe one, in one ensemble: each reset where
    its own scene's contacts are capped, each scene as alone."""
    scene, state = millRun.build_scene(millRun.parse_args(["--grains", "20"]))
    scenes = [scene, scene._replace(slip_reset="spring")]
    ensemble = mill.Ensemble(scenes, [state, state])
    ensemble.step(4000)
    for key, one in enumerate(scenes):
        alone = mill.Simulation.from_scene(one, state)
        alone.step(4000)
        view = ensemble.view(key)
        assert view.slip_reset == one.slip_reset
        for name in ("x", "v", "w", "force", "torque"):
            np.testing.assert_array_equal(getattr(view, name), getattr(alone, name), err_msg=name)
    assert not np.array_equal(ensemble.view(0).x, ensemble.view(1).x)  # (the resets differ)

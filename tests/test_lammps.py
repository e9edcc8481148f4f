"""The LAMMPS engine (millRun.py --engine lammps) against the built-in one.

Step by step, where the two laws coincide, the trajectories agree to 1e-9
relative (in fact to round-off).  What remains different, each tested here:

* lever arms: the built-in engine takes the contact point's velocity with the
  arms r + dn/2 (the middle of the overlap, see mill.py's conventions), LAMMPS
  with the radii r; LAMMPS' wall torques also use r.  With LAMMPS' arms
  (--lever-arm radius, a field of the law) the two-grain collision agrees to
  round-off; without, the spins differ by about overlap/r times the spin
  part of the slip (measured 3e-6 relative).
* the wall: the built-in drum is the mesh's polygon, whose segments move with
  one velocity each (the brief's segment record); LAMMPS' is the circle
  through the polygon's vertices, moving as a rigid body, with R* =
  2 r Rd / (2 Rd - r).  A reference integrator of the brief's law on that
  circle (mill.hertz_kelvin_voigt_coulomb) agrees with LAMMPS to round-off.
* heat: LAMMPS' wall contact radius takes the cylinder's R*, mill's the
  grain's r; write_lammps gives the walls' heat radius k sqrt(r / R*), and a
  grain on the turning hot drum heats as mill's law on the circle, to
  round-off.
* radius classes: LAMMPS' Hertz coefficient follows the radii per pair of
  atom types only (millRun.radius_classes, its bound checked here).
* statistics: the drum at two speeds and the lifter mill agree within three
  standard errors (tests/tools/study_lammps.py runs longer windows, and four
  scenes, for the README's table).
* the run itself: the result folder reads and replays, --prepare and
  --collect on two ranks, the lifter mill on two ranks, refusals, an
  unstable run stopped with valid frames.

LAMMPS is an optional dependency (pip install ".[lammps]"): without it these
tests are skipped, unless MILL_REQUIRE_LAMMPS=1 (as in CI) makes that a
failure.
"""

import os
import subprocess

import numpy as np
import pytest

import mill
import millRun
from conftest import G, MESHES, MILL_MESH, RHO, load_frames, polygon_drum
from lammps_runs import SCENES, compare

DRUM_MESH = os.path.join(MESHES, "drum.msh")


def scene(x0, r, ends, param, dt, omega=0.0, gravity=(0.0, 0.0), rotate=False, rho=RHO):
    """A meta dict (millRun.build_scene's keys that the engines read)."""
    r = np.asarray(r, dtype=float)
    return dict(segments=np.asarray(ends, dtype=float), radius=r, mass=rho * np.pi * r ** 2,
                density=rho, param=np.asarray(param, dtype=float), dt=dt, omega=omega,
                rotate_boundary=rotate, gravity=np.asarray(gravity, dtype=float),
                mesh="test", x0=np.asarray(x0, dtype=float))


def drum_ends(radius, nseg):
    """The ends (nseg, 2, 2) of a regular polygon, vertices on the circle."""
    return mill.segment_arrays(polygon_drum(radius, nseg))[0]


def run_lammps(lammps, folder, meta, frames, v, w, classes=None):
    """Run ``meta`` on LAMMPS through millRun's files; the atoms' dumps."""
    script, _ = millRun.write_lammps(str(folder), meta, start_state(meta, v, w), frames,
                                     classes)
    work = os.path.dirname(script)
    subprocess.run(lammps + ["-in", "in.mill", "-log", "none", "-screen", "none"], cwd=work,
                   env=millRun.lammps_environment(lammps), check=True)
    out = []
    for k in range(len(frames)):
        table, names = millRun.read_dump(os.path.join(work, f"atoms.{k}.dump"))
        column = {name: table[:, c] for c, name in enumerate(names)}
        out.append((np.stack([column["x"], column["y"]], axis=1),
                    np.stack([column["vx"], column["vy"]], axis=1), column["omegaz"]))
    return out


def start_state(meta, v, w):
    """The grains at meta["x0"] with velocities v and spins w (None: at rest)."""
    n = len(meta["x0"])
    return mill.State(meta["x0"], np.zeros((n, 2)) if v is None else v,
                      np.zeros(n) if w is None else w)


def run_builtin(meta, frames, v, w):
    sim = mill.Simulation.from_scene(meta, start_state(meta, v, w))
    out = []
    for step in frames:
        sim.step(step - sim.steps)
        out.append((sim.x.copy(), sim.v.copy(), sim.w.copy()))
    return out


def largest_relative_difference(a, b):
    """max |a - b| / max |b| over all frames, for x, v and w."""
    return [max(np.abs(fa[k] - fb[k]).max() for fa, fb in zip(a, b))
            / max(np.abs(fb[k]).max() for fb in b) for k in range(3)]


# Two grains of unequal radii, spinning, meeting off-centre: sticking, then
# sliding at mu = 0.1, throughout at mu = 0.5.
TWO_R = (3e-3, 2.5e-3)
TWO_X = ((0.0, 0.0), (5.4e-3, 2e-3))
TWO_V = np.array([[0.5, 0.1], [-0.5, 0.0]])
TWO_W = np.array([10.0, -5.0])
FRAMES = list(range(0, 401, 10))


def two_grains(mu):
    return scene(TWO_X, TWO_R, drum_ends(0.05, 32), [1e7, 10.0, 1e6, 5.0, mu], 1e-6)


def test_frictionless_oblique_collision_is_the_same_in_lammps(lammps, tmp_path):
    meta = two_grains(0.0)
    builtin = run_builtin(meta, FRAMES, TWO_V, TWO_W)
    lmp = run_lammps(lammps, tmp_path, meta, FRAMES, TWO_V, TWO_W)
    assert max(largest_relative_difference(lmp, builtin)) < 1e-9
    # the grains did collide: the normal law was exercised
    assert np.abs(builtin[-1][1] - TWO_V).max() > 0.01


@pytest.mark.parametrize("mu, sticks", [(0.5, True), (0.1, False)])
def test_frictional_oblique_collision_matches_lammps_with_its_lever_arms(
        lammps, tmp_path, mu, sticks):
    meta = two_grains(mu)
    lmp = run_lammps(lammps, tmp_path, meta, FRAMES, TWO_V, TWO_W)
    builtin = run_builtin(meta, FRAMES, TWO_V, TWO_W)
    spin_change = np.abs(builtin[-1][2] - TWO_W).max() / np.abs(TWO_W).max()
    assert spin_change > 0.1  # friction acted
    # The one difference: the lever arms of the contact point's velocity,
    # r + dn/2 against r: a relative change of the spin part of the slip
    # of overlap/(2r) (here < 1e-2, and the spin part is a fraction of it).
    # A contact that slides throughout (mu = 0.1) has ft = -mu fn sign(u_t),
    # which the arms do not change.
    dx, dv, dw = largest_relative_difference(lmp, builtin)
    assert (1e-12 < dw < 1e-4) if sticks else dw < 1e-12
    same = run_builtin(dict(meta, lever_arm="radius"), FRAMES, TWO_V, TWO_W)
    assert max(largest_relative_difference(lmp, same)) < 1e-9


def reference_grain_in_turning_circle(x, v, w, r, rho, drum, omega, param, dt, steps,
                                      gravity, heat=None):
    """One grain in a circle of radius ``drum`` turning at ``omega``, by
    velocity Verlet with the brief's law (mill.hertz_kelvin_voigt_coulomb):
    the wall moves as a rigid body (its velocity omega x the surface point),
    lever arms r.  Returns (x, v, w) after each step; with ``heat`` (k, c,
    wall temperature, start temperature) (x, v, w, T, Q), T after each
    step's conduction from the wall by mill's law (R* = r, explicit after
    the forces) and Q the heat flow that moved it, W/m."""
    law = mill.ContactLaw(*param)  # (kn, gn, kt, gt, mu)
    m = rho * np.pi * r * r
    inertia = 0.5 * m * r * r
    x, v, disp = np.array(x, dtype=float), np.array(v, dtype=float), 0.0
    force, torque, out = np.zeros(2), 0.0, []
    k, c, t_wall, temperature = (0.0, 1.0, 0.0, 0.0) if heat is None else heat
    for _ in range(steps):
        v = v + 0.5 * dt * (force / m + gravity)
        w = w + 0.5 * dt * torque / inertia
        x = x + dt * v
        distance = np.hypot(*x)
        overlap = r - (drum - distance)
        force, torque, flow = np.zeros(2), 0.0, 0.0
        if overlap > 0:
            n = -x / distance                      # from the wall to the grain
            t = np.array([-n[1], n[0]])
            surface = x * drum / distance
            dv = v - omega * np.array([-surface[1], surface[0]])
            u_n, u_t = dv @ n, dv @ t - r * w
            fn, ft, disp = mill.hertz_kelvin_voigt_coulomb(overlap, disp, u_n, u_t, law, dt)
            force, torque = fn * n + ft * t, -r * ft
            flow = mill.contact_conductance(overlap, r, (k, k)) * (t_wall - temperature)
        else:
            disp = 0.0
        v = v + 0.5 * dt * (force / m + gravity)
        w = w + 0.5 * dt * torque / inertia
        temperature = temperature + dt * flow / (m * c)
        out.append((x.copy(), v.copy(), w) + (() if heat is None else (temperature, flow)))
    return out


def test_grain_dragged_by_turning_drum_wall_matches_the_law_on_lammps_cylinder(
        lammps, tmp_path):
    drum, r, omega, dt = 0.05, 3e-3, 4.0, 2e-6
    param = [1e7, 5.0, 3e5, 2.5, 0.3]
    # released 10 um above the wall: it touches after ~700 steps, once
    # LAMMPS' wall has its velocity (zero on step 0, from its angle's change)
    height = drum - r - 1e-5
    x0, gravity = np.array([[0.01, -np.sqrt(height ** 2 - 1e-4)]]), np.array([0.0, -G])
    frames = list(range(0, 20001, 500))
    # the drum's polygon (its vertices on the circle), turning
    meta = scene(x0, [r], drum_ends(drum, 256), param, dt, omega, gravity)
    lmp = run_lammps(lammps, tmp_path, meta, frames, None, None)
    reference = reference_grain_in_turning_circle(x0[0], (0.0, 0.0), 0.0, r, RHO, drum,
                                                  omega, param, dt, frames[-1], gravity)
    reference = [tuple(np.atleast_2d(a) for a in reference[k - 1])
                 for k in frames[1:]]
    assert max(largest_relative_difference(lmp[1:], reference)) < 1e-9
    # The wall's motion acted through friction: the grain spins at about the
    # wall's speed over its radius (omega drum / r = 67 rad/s) and has moved.
    assert abs(lmp[-1][2][0]) > 30.0 and abs(lmp[-1][0][0, 0] - x0[0, 0]) > 3e-4
    # The built-in engine on the polygon approaches LAMMPS' circle as the
    # polygon is refined (256 -> 1024 sides, the sagitta / 16, measured:
    # x 9e-4 -> 1.1e-4, v 0.11 -> 0.03, w 0.015 -> 0.004 relative).
    coarse = largest_relative_difference(lmp, run_builtin(meta, frames, np.zeros((1, 2)),
                                                          np.zeros(1)))
    meta["segments"] = drum_ends(drum, 1024)
    fine = largest_relative_difference(lmp, run_builtin(meta, frames, np.zeros((1, 2)),
                                                        np.zeros(1)))
    assert coarse[0] < 2e-3 and fine[0] < coarse[0] / 4
    assert fine[1] < coarse[1] / 2 and fine[2] < coarse[2] / 2


def test_grain_on_hot_turning_drum_wall_conducts_as_the_law_on_lammps_cylinder(
        lammps, tmp_path):
    """The grain dragged by the turning wall (the test above), the wall at
    600 K and the grain from 300 K: LAMMPS' temperature (its wall fix's heat
    radius k sqrt(r / R*), write_lammps, so that its conductance on the
    cylinder, 2 k sqrt(R* overlap), is mill's 2 k sqrt(r overlap)) agrees
    with the reference at every frame to 1e-9 of the change; the LAMMPS
    engine's frame (LammpsState) gives the wall's heat flow from the frame's
    contact by mill's law: the reference's to 1e-6 (the overlap, ~1e-5 m,
    from positions that agree to round-off of ~0.05 m), on one segment, and
    the walls' heat since the start, m c (T - T0), to round-off."""
    drum, r, omega, dt = 0.05, 3e-3, 4.0, 2e-6
    param = [1e7, 5.0, 3e5, 2.5, 0.3]
    height = drum - r - 1e-5
    x0, gravity = np.array([[0.01, -np.sqrt(height ** 2 - 1e-4)]]), np.array([0.0, -G])
    frames = list(range(0, 20001, 500))
    k, c, t_wall, t0 = 50.0, 800.0, 600.0, 300.0
    meta = dict(scene(x0, [r], drum_ends(drum, 256), param, dt, omega, gravity),
                thermal=True, heat_capacity=np.array([c]), conductivity=np.array([k]),
                wall_temperature=np.full(256, t_wall), initial_temperature=t0)
    script, _ = millRun.write_lammps(str(tmp_path), meta, start_state(meta, None, None), frames)
    work = os.path.dirname(script)
    subprocess.run(lammps + ["-in", "in.mill", "-log", "none", "-screen", "none"], cwd=work,
                   env=millRun.lammps_environment(lammps), check=True)
    reference = reference_grain_in_turning_circle(x0[0], (0.0, 0.0), 0.0, r, RHO, drum, omega,
                                                  param, dt, frames[-1], gravity,
                                                  (k, c, t_wall, t0))
    states, previous = [], None
    for n, step in enumerate(frames):
        previous = millRun.read_lammps_frame(work, meta, frames, n, 0.0, previous)
        states.append(previous)
    heated = np.array([s.temperature[0] - t0 for s in states[1:]])
    expected = np.array([reference[step - 1][3] - t0 for step in frames[1:]])
    assert expected[-1] > 1e-3  # (it touched, and conducted)
    assert np.abs(heated - expected).max() <= 1e-9 * np.abs(expected).max()
    touching = [(s, reference[step - 1][4]) for s, step in zip(states[1:], frames[1:])
                if len(s.contact.kind)]
    assert len(touching) > 20
    for state, flow in touching:
        assert np.count_nonzero(state.segment_heat_flow) == 1
        assert state.segment_heat_flow.sum() == pytest.approx(flow, rel=1e-6)
        capacity = RHO * np.pi * r * r * c
        assert state.wall_heat == pytest.approx(capacity * (state.temperature[0] - t0),
                                                rel=1e-9)


def test_radius_classes_bound_the_error_of_kn():
    rng = np.random.default_rng(1)
    r = rng.uniform(2.5e-3, 3.5e-3, 400)
    for classes in (None, 3, 8):
        grain_class, radii, bound = millRun.radius_classes(r, classes)
        reff = r[:, None] * r / (r[:, None] + r)
        rc = radii[grain_class]
        reff_class = rc[:, None] * rc / (rc[:, None] + rc)
        # LAMMPS applies k sqrt(R*) = kn sqrt(R* / R*_class)
        error = np.abs(np.sqrt(reff / reff_class) - 1.0).max()
        assert error <= bound * (1 + 1e-12)
        assert error > 0.5 * bound  # the bound is not loose
    assert millRun.radius_classes(r)[2] <= millRun.KN_TOLERANCE
    # few distinct radii: a class each, kn exact
    assert millRun.radius_classes([1e-3, 2e-3, 1e-3])[2] == 0.0


def test_cylinder_effective_radius_makes_the_static_overlap_hertzian(lammps, tmp_path):
    """A grain resting at the bottom of LAMMPS' drum settles at the brief's
    Hertz overlap (m g / kn)^(2/3) (a relative error of R* would show as
    1/3 of it in the overlap): the cylinder's R* is taken right."""
    drum, r, dt = 0.05, 3e-3, 2e-6
    param = [1e7, 20.0, 3e5, 10.0, 0.3]
    meta = scene([[0.0, -drum + r + 1e-5]], [r], drum_ends(drum, 64), param, dt,
                 gravity=(0.0, -G))
    x, _, _ = run_lammps(lammps, tmp_path, meta, [0, 100000], None, None)[-1]
    overlap = r - (drum - np.hypot(*x[0]))
    expected = (meta["mass"][0] * G / param[0]) ** (2.0 / 3.0)
    assert overlap == pytest.approx(expected, rel=1e-6)


def test_lammps_run_writes_a_result_folder_that_reads_and_replays(lammps, tmp_path):
    import millAnimate
    for mesh in (DRUM_MESH, MILL_MESH):
        out = tmp_path / os.path.basename(mesh)
        argv = ["--engine", "lammps", "--mesh", mesh, "--grains", "60", "--time", "0.1",
                "--frames", "4", "--radius-classes", "2", "--out", str(out), "--quiet"]
        assert millRun.main(argv) == 0
        meta = mill.read_meta(str(out))
        frames = load_frames(str(out), meta)
        assert len(frames) == 5
        assert np.isfinite(frames[-1]["x"]).all() and frames[-1]["n_contacts"] > 0
        assert mill.read_summary(str(out))["regime"] in mill.REGIMES
        assert millAnimate.main([str(out), "--png", str(tmp_path / "a.png"),
                                 "--dpi", "40"]) == 0
    assert millAnimate.main([str(out), "--save", str(tmp_path / "a.gif"), "--dpi", "30"]) == 0


def test_heated_lammps_run_writes_the_heat_of_its_frames_and_summary(lammps, tmp_path):
    """The lifter mill heated from its walls on LAMMPS: the frames and the
    summary hold the heat keys of the built-in engine's runs, the grains
    stay between the start's and the walls' temperatures (the explicit
    step is stable, heat flows down the gradient), the walls' heat grows
    frame by frame while every segment gives the grains heat (none takes
    any: the walls are the hottest bodies), and the folder replays coloured
    by temperature."""
    import millAnimate
    out = tmp_path / "heated"
    assert millRun.main(["--engine", "lammps", "--mesh", MILL_MESH, "--grains", "60", "--time",
                         "0.1", "--frames", "4", "--radius-classes", "2", "--wall-temperature",
                         "600", "--conductivity", "2000", "--out", str(out), "--quiet"]) == 0
    meta = mill.read_meta(str(out))
    frames = load_frames(str(out), meta)
    assert meta["thermal"] and set(mill.HEAT_FRAME_KEYS) <= set(frames[-1])
    assert set(mill.HEAT_SUMMARY_KEYS) <= set(mill.read_summary(str(out)))
    temperature = np.array([f["temperature"] for f in frames])
    assert temperature.min() >= 300.0 and temperature.max() < 600.0
    assert temperature[-1].max() > 300.1  # (the walls heated some grains)
    heat = [f["wall_heat"] for f in frames]
    assert heat[0] == 0.0 and np.all(np.diff(heat) > 0)
    assert all((f["segment_heat_flow"] >= 0).all() for f in frames)
    assert np.isfinite(frames[-1]["heat_transfer_coefficient"])
    assert millAnimate.main([str(out), "--png", str(tmp_path / "t.png"), "--color",
                             "temperature", "--dpi", "40"]) == 0


def test_lammps_heats_the_shell_or_the_lifters_of_heated_faces(lammps, tmp_path):
    """--heated-faces: the drum's cylinder fixes carry the heat model and its
    temperature for the shell, the lifters' block fixes for the lifters, the
    others none; a frame's heat flows come from the heated segments only."""
    for faces, region in (("shell", "wdrum_"), ("lifters", "wlifter")):
        out = tmp_path / faces
        assert millRun.main(["--engine", "lammps", "--mesh", MILL_MESH, "--grains", "60",
                             "--time", "0.1", "--frames", "4", "--radius-classes", "2",
                             "--wall-temperature", "600", "--conductivity", "2000",
                             "--heated-faces", faces, "--out", str(out), "--quiet"]) == 0
        fixes = [line for line in (out / "lammps" / "in.mill").read_text().splitlines()
                 if "wall/gran/region" in line]
        for line in fixes:
            heated = line.split()[1].startswith(region)
            assert ("temperature 600" in line) == heated and ("heat radius" in line) == heated
        meta = mill.read_meta(str(out))
        hot = np.isfinite(meta["wall_temperature"])
        frames = load_frames(str(out), meta)
        assert all((f["segment_heat_flow"][~hot] == 0).all() for f in frames)
        assert any((f["segment_heat_flow"][hot] > 0).any() for f in frames)


def test_lammps_refuses_what_it_cannot_run(lammps, tmp_path, capsys):
    box = os.path.join(MESHES, "box.msh")
    assert millRun.main(["--engine", "lammps", "--mesh", box, "--out", str(tmp_path),
                         "--quiet"]) == 2
    assert "box.msh" in capsys.readouterr().err
    assert millRun.main(["--engine", "lammps", "--resume", "--out", str(tmp_path)]) == 2
    assert "--resume" in capsys.readouterr().err
    assert millRun.main(["--engine", "lammps", "--grains", "0", "--out", str(tmp_path)]) == 2
    assert "at least one grain" in capsys.readouterr().err


# (scene, Froude number, LAMMPS options): the drum at two speeds, the lifter
# mill at one, with 4 radius classes (kn within 2 %) to keep its 7 wall fixes
# per class cheap; tests/tools/study_lammps.py runs all four for longer.
STATISTICS = [("drum", 0.1, ()), ("drum", 0.5, ()), ("mill", 0.3, ("--radius-classes", "4"))]


@pytest.mark.parametrize("scene, froude, lammps_extra", STATISTICS)
def test_bulk_statistics_agree_with_lammps(lammps, scene, froude, lammps_extra):
    """1 s after spin-up, over a 1 s window: the centre-of-mass angle, kinetic
    energy, mean spin and number of contacts agree within 3 standard errors
    (12 comparisons here: at 2 standard errors, agreeing engines would fail
    one of them half the time; at 3, about 3 % of the time)."""
    result = compare(SCENES[scene], froude, 1.0, 1.0, lammps_extra=lammps_extra)
    for name, (m1, e1, m2, e2, z) in result.items():
        assert abs(z) < 3.0, f"{name}: built-in {m1:.4g} ± {e1:.2g}, LAMMPS {m2:.4g} ± {e2:.2g}"
    # the mill was turning the bed: a spin and a tilted bed
    assert result["angle_com"][0] > 5.0 and result["mean_spin"][0] > 1.0


def test_prepared_files_run_on_two_ranks_and_collect_into_frames(lammps, tmp_path, capsys):
    """The cluster's way: --prepare, then mpirun -np 2 lmp -in in.mill in the
    LAMMPS folder, then --collect; the same frames as LAMMPS run by millRun
    on one rank, to the chaos of a different summation order.  (The lifter
    mill, whose grains cross between the ranks: with load balancing in the
    script, LAMMPS corrupted its memory there.)"""
    argv = ["--engine", "lammps", "--mesh", MILL_MESH, "--grains", "60", "--time", "0.05",
            "--frames", "2", "--radius-classes", "2", "--quiet"]
    assert millRun.main(argv + ["--prepare", "--out", str(tmp_path / "cluster")]) == 0
    assert "mpirun -np RANKS lmp -in in.mill" in capsys.readouterr().out
    assert mill.list_frames(str(tmp_path / "cluster")) == []
    prepared = mill.read_meta(str(tmp_path / "cluster"))
    assert prepared["engine"] == "lammps" and "--prepare" in prepared["engine_version"]
    work = tmp_path / "cluster" / millRun.LAMMPS_FOLDER
    command = millRun.find_lammps(2)
    subprocess.run(command + ["-in", "in.mill", "-screen", "none"], cwd=work,
                   env=millRun.lammps_environment(command), check=True)
    assert millRun.main(argv + ["--collect", "--out", str(tmp_path / "cluster")]) == 0
    assert millRun.main(argv + ["--out", str(tmp_path / "here")]) == 0
    meta = mill.read_meta(str(tmp_path / "here"))
    here, cluster = (load_frames(str(tmp_path / d), meta) for d in ("here", "cluster"))
    assert len(here) == len(cluster) == 3
    # 60 grains falling freely at first: the two agree closely after 0.05 s
    assert np.abs(here[-1]["x"] - cluster[-1]["x"]).max() < 1e-6
    assert mill.read_summary(str(tmp_path / "cluster"))["frames"] == 2
    # What made each folder: the LAMMPS that ran, as it names itself (the
    # collected folder from the banner of its log.lammps, the other from lmp -h).
    version = millRun.lammps_version(command)
    assert version.startswith("LAMMPS ") and any(c.isdigit() for c in version)
    for folder in ("here", "cluster"):
        made = mill.read_meta(str(tmp_path / folder))
        assert made["engine"] == "lammps" and made["engine_version"] == version, folder
        assert made["mill_version"].startswith(mill.__version__)


def test_unstable_lammps_run_stops_with_a_message_and_valid_frames(lammps, tmp_path, capsys):
    """Ten times the default time step (above t_c/2, forced): LAMMPS' run is
    stopped at the first bad frame, saying why, and the frames before it
    read as any."""
    out = tmp_path / "unstable"
    argv = ["--engine", "lammps", "--mesh", DRUM_MESH, "--grains", "100", "--time", "0.4",
            "--frames", "40", "--dt", "3e-4", "--force-dt", "--quiet", "--out", str(out)]
    assert millRun.main(argv) == 2
    err = capsys.readouterr().err
    assert "smaller --dt" in err and "are valid" in err
    meta = mill.read_meta(str(out))
    frames = load_frames(str(out), meta)
    assert 1 <= len(frames) < 41
    assert all(np.isfinite(f["x"]).all() for f in frames)


def test_without_lammps_the_message_says_what_to_install(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(millRun.sys, "executable", str(tmp_path / "python"))
    monkeypatch.setenv("PATH", str(tmp_path))
    assert millRun.main(["--engine", "lammps", "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert 'pip install ".[lammps]"' in err and "lmp" in err
    assert not (tmp_path / "out").exists()  # refused before writing anything


@pytest.mark.parametrize("option", [["--ranks", "2"], ["--prepare"], ["--collect"],
                                    ["--radius-classes", "3"]])
def test_builtin_engine_refuses_lammps_options(tmp_path, capsys, option):
    assert millRun.main(option + ["--out", str(tmp_path), "--quiet"]) == 2
    assert f"{option[0]} is an option of --engine lammps" in capsys.readouterr().err


def test_lifter_mill_runs_on_two_ranks(lammps, tmp_path):
    """The default lifter mill for 0.2 s on two ranks: grains cross between
    the ranks' subdomains with their wall contacts' history (a script with
    load balancing crashed LAMMPS here at t = 0.13 s)."""
    out = tmp_path / "two"
    assert millRun.main(["--engine", "lammps", "--ranks", "2", "--time", "0.2", "--frames", "6",
                         "--no-stress", "--quiet", "--out", str(out)]) == 0
    meta = mill.read_meta(str(out))
    last = mill.read_frame(mill.list_frames(str(out))[-1], meta)
    assert last["n_contacts"] > 100 and last["dissipated_energy"] > 0


def test_lammps_sweep_runs_each_speed_and_tabulates(lammps, tmp_path):
    out = tmp_path / "sweep"
    assert millRun.main(["--engine", "lammps", "--mesh", DRUM_MESH, "--grains", "40", "--time",
                         "0.05", "--frames", "2", "--froude", "0.3", "0.5", "--jobs", "1",
                         "--quiet", "--out", str(out)]) == 0
    rows = mill.read_sweep(str(out))
    assert sorted(rows["froude"]) == [0.3, 0.5]
    for run in rows["run"]:
        assert (out / run / millRun.LAMMPS_FOLDER / "in.mill").exists()


def test_ctrl_c_stops_lammps_and_keeps_whole_frames(lammps, tmp_path):
    """Ctrl-C during a LAMMPS run (sent to millRun alone, as a sweep's stop
    would): millRun stops LAMMPS, whose log stops growing, says which frames
    are complete and exits 130 without a summary."""
    import signal
    import sys
    import time
    out = str(tmp_path / "stopped")
    cmd = [sys.executable, os.path.join(os.path.dirname(MESHES), "millRun.py"), "--engine",
           "lammps", "--mesh", MILL_MESH, "--grains", "60", "--time", "20", "--frames", "2000",
           "--radius-classes", "2", "--quiet", "--out", out]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while (not os.path.isdir(out) or len(mill.list_frames(out)) < 2) and time.time() < deadline:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stdout + stderr
    assert "interrupted" in stdout and "are complete" in stdout and "Traceback" not in stderr
    meta = mill.read_meta(out)
    assert len(load_frames(out, meta)) >= 2 and mill.read_summary(out) is None
    log = os.path.join(out, millRun.LAMMPS_FOLDER, "log.lammps")
    size = os.path.getsize(log)
    time.sleep(1.5)  # LAMMPS writes its log as it goes: a live one would add to it
    assert os.path.getsize(log) == size


def test_two_species_collide_on_lammps_as_on_the_built_in_engine(lammps, tmp_path):
    # Species 0 three times as dense as species 1, and of other radii: each
    # atom type one species and one radius class, with its species' density
    # (set type ... density/disc), so the frictionless collision of a dense
    # and a light grain is the built-in engine's to round-off.
    meta = dict(two_grains(0.0), species=np.array([0, 1]), density=3 * RHO,
                species_spec=np.array([[2e-3, 4e-3, 3 * RHO, 0.5], [1e-3, 4e-3, RHO, 0.5]]))
    meta["mass"] = mill.grain_densities(meta) * np.pi * meta["radius"] ** 2
    grain_type, radii, densities, _ = millRun.lammps_types(meta)
    np.testing.assert_array_equal(densities[grain_type], [3 * RHO, RHO])
    np.testing.assert_array_equal(radii[grain_type], meta["radius"])
    builtin = run_builtin(meta, FRAMES, TWO_V, TWO_W)
    lmp = run_lammps(lammps, tmp_path, meta, FRAMES, TWO_V, TWO_W)
    assert max(largest_relative_difference(lmp, builtin)) < 1e-9
    # they collided, and the momentum the dense grain lost, its species'
    # mass times its change of velocity, is the light one's gain
    change = lmp[-1][1] - TWO_V
    assert np.abs(change).max() > 0.01
    momentum = meta["mass"][:, None] * change
    np.testing.assert_allclose(momentum[0], -momentum[1], rtol=1e-6)


def test_lammps_types_are_per_species_and_radius_class_or_refused():
    rng = np.random.default_rng(0)
    r = np.concatenate([rng.uniform(1.25e-3, 1.75e-3, 50), rng.uniform(2.5e-3, 3.5e-3, 50)])
    species = np.repeat([0, 1], 50)
    meta = dict(radius=r, density=2500.0, species=species,
                species_spec=np.array([[1.25e-3, 1.75e-3, 2500.0, 0.5],
                                       [2.5e-3, 3.5e-3, 7500.0, 0.5]]))
    grain_type, radii, densities, error = millRun.lammps_types(meta, classes=4)
    # 4 geometric classes over each species' own radii: a grain within half a
    # class (step/2 in log r) of its class's radius, kn within q^(1/4) - 1
    steps = [np.log(r[species == k].max() / r[species == k].min()) / 4 for k in (0, 1)]
    assert len(radii) == 8 and error == pytest.approx(np.expm1(0.25 * max(steps)))
    for t in range(8):       # each type one species, its density, its radius class
        mine = grain_type == t
        k = t // 4
        assert mine.any() and set(species[mine]) == {k}
        assert densities[t] == (2500.0, 7500.0)[k]
        assert np.all(np.abs(np.log(r[mine] / radii[t])) <= 0.5 * steps[k] * (1 + 1e-9))
    with pytest.raises(millRun.RunError, match=r"3\d atom types .* --radius-classes 15 or fewer"):
        millRun.lammps_types(meta)      # 17 classes each keep kn within 0.5 %


def test_two_heated_grains_collide_and_conduct_on_lammps_as_on_the_built_in_engine(
        lammps, tmp_path):
    """The oblique collision of two unequal grains at 500 K and 300 K
    (conductivity 5e4 W/(m K), so that a few hundred steps of contact carry
    a measurable heat) through millRun's LAMMPS files (write_lammps: heat
    radius in pair granular, fix property/atom temperature, fix heat/flow)
    and on the built-in engine: each grain's temperature change at every
    frame the same to 1e-9 of the largest (the trajectories agree to 1e-9
    already: test_frictional_oblique_collision...)."""
    meta = dict(two_grains(0.5), thermal=True, heat_capacity=np.array([800.0]),
                conductivity=np.array([5e4]), wall_temperature=np.full(32, np.nan),
                initial_temperature=400.0)
    start = start_state(meta, TWO_V, TWO_W)._replace(temperature=np.array([500.0, 300.0]))
    script, _ = millRun.write_lammps(str(tmp_path), meta, start, FRAMES)
    work = os.path.dirname(script)
    subprocess.run(lammps + ["-in", "in.mill", "-log", "none", "-screen", "none"], cwd=work,
                   env=millRun.lammps_environment(lammps), check=True)
    sim = mill.Simulation.from_scene(meta, start)
    theirs, ours = [], []
    for k, step in enumerate(FRAMES):
        sim.step(step - sim.steps)
        table, names = millRun.read_dump(os.path.join(work, f"atoms.{k}.dump"))
        theirs.append(table[:, names.index("c_temperature")] - [500.0, 300.0])
        ours.append(sim.temperature - [500.0, 300.0])
    theirs, ours = np.array(theirs), np.array(ours)
    assert np.abs(ours).max() > 1e-3  # (they touched, and conducted)
    assert np.abs(theirs - ours).max() <= 1e-9 * np.abs(ours).max()

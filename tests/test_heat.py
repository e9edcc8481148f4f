"""Heat conduction through the contacts (``mill.Simulation(thermal=..., temperature=...)``,
``mill.HeatConduction``, ``mill.contact_conductance``) against the exact solutions of
frozen disks: two in contact, one on a hot wall, a chain between a hot and a cold wall; and
the heat a turning mill with adiabatic walls keeps.

Frozen: kn = 1e-30, gn = 0 and no gravity, so the disks keep their overlaps (the force moves
them by less than a round-off),
while the contacts (geometry: dn < 0) conduct.  A disk's heat capacity per metre of depth
is C = m c, m = rho pi r^2; a contact's conductance G = 2 k sqrt(R* overlap) (W/K per m).
"""

import math
import os

import numpy as np
import pytest

import mill
import millRun
from conftest import MESHES, MILL_MESH, RHO, disk_mass

K, C = 2.0, 800.0  # W/(m K), J/(kg K)
FROZEN = [[1e-30, 0.0], [0.0, 0.0, 0.0]]  # (kn must be > 0: a force that moves nothing)


def frozen(x, r, segments, temperature, wall_temperature=math.nan, dt=1e-3, k=K, c=C):
    return mill.Simulation(np.asarray(x, float), np.zeros((len(x), 2)), np.zeros(len(x)),
                           np.asarray(r, float), RHO, segments, FROZEN, dt, gravity=(0.0, 0.0),
                           thermal=mill.Thermal(c, k, wall_temperature),
                           temperature=temperature)


def wall(p1, p2):
    return [[np.array(p1, float), np.array(p2, float)], [0.0, 0.0]]


def test_two_frozen_disks_relax_to_their_mean_temperature_exponentially():
    """dT = dT0 exp(-t/tau), tau = C1 C2 / (G (C1 + C2)); explicit steps of
    dt = tau/1e5 follow it to (t/tau)(dt/tau)/2 = 5e-7 at t = tau/10: the
    issue's 1e-6.  The heat content C1 T1 + C2 T2 stays to round-off."""
    r1, r2, overlap = 2e-3, 3e-3, 2e-5
    x = [[0.0, 0.0], [r1 + r2 - overlap, 0.0]]
    c1, c2 = disk_mass(r1) * C, disk_mass(r2) * C
    g = 2 * K * math.sqrt(r1 * r2 / (r1 + r2) * overlap)
    tau = c1 * c2 / (g * (c1 + c2))
    sim = frozen(x, [r1, r2], [], [400.0, 300.0], dt=tau / 1e5)
    heat = c1 * 400.0 + c2 * 300.0
    sim.step(10000)
    t = 10000 * tau / 1e5
    d = sim.temperature[0] - sim.temperature[1]
    assert d == pytest.approx(100.0 * math.exp(-t / tau), rel=1e-6)
    assert c1 * sim.temperature[0] + c2 * sim.temperature[1] == pytest.approx(heat, rel=1e-14)
    np.testing.assert_allclose(sim.x, np.asarray(x), rtol=0, atol=1e-20)  # (frozen)


def test_a_frozen_disk_on_a_hot_wall_takes_the_wall_temperature_exponentially():
    """T = T_w + (T0 - T_w) exp(-G_w t / C), G_w = 2 k sqrt(r overlap); and
    the wall's heat flow (HeatConduction.heat_flow) is what the disk gains."""
    r, overlap = 2e-3, 2e-5
    capacity = disk_mass(r) * C
    g = 2 * K * math.sqrt(r * overlap)
    tau = capacity / g
    sim = frozen([[0.0, r - overlap]], [r], [wall([-1, 0], [1, 0])], [300.0],
                 wall_temperature=600.0, dt=tau / 1e5)
    sim.step(10000)
    t = 10000 * tau / 1e5
    assert sim.temperature[0] - 600.0 == pytest.approx(-300.0 * math.exp(-t / tau), rel=1e-6)
    before = sim.temperature[0]
    sim.step(1)
    assert sim._heat.heat_flow[0] * tau / 1e5 == pytest.approx(
        capacity * (sim.temperature[0] - before), rel=1e-9)


def test_a_frozen_chain_between_a_hot_and_a_cold_wall_carries_dT_over_its_resistances():
    """Four disks in a row between a wall at 600 K and one at 300 K: in the
    steady state every contact carries Q = dT / sum(1/G) (resistances in
    series: two wall contacts, three pairs), the profile steps by Q/G at
    each contact, and the walls' heat flows are +Q and -Q."""
    r, overlap, count = 2e-3, 2e-5, 4
    pitch = 2 * r - overlap
    x = [[r - overlap + k * pitch, 0.0] for k in range(count)]
    right = x[-1][0] + r - overlap
    g_wall, g_pair = (2 * K * math.sqrt(radius * overlap) for radius in (r, r / 2))
    capacity = disk_mass(r) * C
    dt = 0.2 * capacity / (g_wall + g_pair)
    sim = frozen(x, [r] * count, [wall([0, -1], [0, 1]), wall([right, 1], [right, -1])],
                 [450.0] * count, wall_temperature=[600.0, 300.0], dt=dt)
    sim.step(20000)  # some 60 of the slowest mode's time
    q = 300.0 / (2 / g_wall + (count - 1) / g_pair)
    np.testing.assert_allclose(sim._heat.heat_flow, [q, -q], rtol=1e-9)
    steps = np.diff(np.concatenate([[600.0], sim.temperature, [300.0]]))
    np.testing.assert_allclose(-steps, q / np.array([g_wall] + [g_pair] * 3 + [g_wall]),
                               rtol=1e-9)


def periodic_lattice(kind, count, r, overlap, k):
    """The view bed_heat_transfer reads of a periodic lattice of count x count
    equal disks, each pair of neighbours in contact at ``overlap``: "square"
    (2 contacts a disk, cell (2r - overlap)^2) or "hexagonal" (3, cell
    sqrt(3)/2 (2r - overlap)^2); and the packing that makes the grains'
    area over it the lattice's area."""
    import types
    steps = [(1, 0), (0, 1)] + ([(1, -1)] if kind == "hexagonal" else [])
    cell = (2 * r - overlap) ** 2 * (math.sqrt(3) / 2 if kind == "hexagonal" else 1.0)
    a, b = [], []
    for p in range(count):
        for q in range(count):
            for dp, dq in steps:
                a.append(p * count + q)
                b.append(((p + dp) % count) * count + (q + dq) % count)
    a, b = np.array(a), np.array(b)
    contact = mill.Contacts(np.full(len(a), mill.GRAIN), np.minimum(a, b), np.maximum(a, b),
                            np.full(len(a), -overlap), np.zeros(len(a)), None, None)
    n = count * count
    view = types.SimpleNamespace(contact=contact, r=np.full(n, r), conductivity=np.full(n, k),
                                 wall_conductivity=None, wall_temperature=np.zeros(0),
                                 omega_wall=0.0, ends=np.zeros((0, 2, 2)))
    return view, math.pi * r * r / cell


@pytest.mark.parametrize("kind, network", [("square", 1.0), ("hexagonal", math.sqrt(3))])
def test_the_affine_bed_conductivity_of_a_lattice_is_its_resistor_network(kind, network):
    """A lattice of conductances G is a conductor of k = G (square) or
    sqrt(3) G (hexagonal: three bonds a site over a cell of sqrt(3)/2 d^2),
    exactly, as the affine field is the lattice's own: bed_heat_transfer's
    k_b to round-off; at rest h_pen is NaN."""
    r, overlap = 2e-3, 1e-5
    view, packing = periodic_lattice(kind, 6, r, overlap, K)
    measured = mill.bed_heat_transfer(view, 0.0, 1.0, packing)
    g = 2 * K * math.sqrt(r / 2 * overlap)
    assert measured["bed_conductivity"] == pytest.approx(network * g, rel=1e-12)
    assert math.isnan(measured["penetration_coefficient"])
    assert math.isnan(measured["wall_contact_coefficient"])


def test_a_bed_at_its_own_temperature_takes_the_wall_contacts_h():
    """Three frozen disks at 300 K pressed to different depths into a floor
    at 600 K, the two outer ones touching the middle one too: after one
    step h = q/(L (T_w - T_bed)) is the wall contacts' h_ws = sum(G_w)/L (the
    disks are at the bed's temperature, to a step's change, dt G/C ~ 1e-7),
    and h_ws the three wall conductances' sum over the floor's length."""
    r = 2e-3
    overlaps = [1e-5, 3e-5, 2e-5]
    x = [[k * (2 * r - 1e-5), r - d] for k, d in enumerate(overlaps)]
    sim = frozen(x, [r] * 3, [wall([-0.01, 0.0], [0.02, 0.0])], [300.0] * 3,
                 wall_temperature=600.0, dt=1e-4)
    sim.step(1)
    frame = mill.heat_frame(sim.view())
    h_ws = sum(2 * K * math.sqrt(r * d) for d in overlaps) / 0.03
    assert frame["wetted_length"] == pytest.approx(0.03, rel=1e-12)
    assert frame["wall_contact_coefficient"] == pytest.approx(h_ws, rel=1e-12)
    assert frame["heat_transfer_coefficient"] == pytest.approx(h_ws, rel=1e-6)
    assert frame["heat_transfer_coefficient"] != h_ws  # (the disks did warm)


def test_a_turning_mill_with_adiabatic_walls_keeps_its_heat():
    """Grains at random temperatures tumbling in the lifter mill for 2,000
    steps, every wall adiabatic: sum(m c T) is constant to round-off, while
    heat flows between them (the spread falls; a conductivity of 1e6 W/(m K)
    makes the bed's conduction time C/G some 0.1 s instead of hours)."""
    args = millRun.parse_args(["--mesh", MILL_MESH, "--radius", "4e-3", "5e-3", "--kn", "3e7",
                               "--no-stress", "--froude", "0.8"])
    scene, state = millRun.build_scene(args)
    rng = np.random.default_rng(1)
    t0 = rng.uniform(300.0, 900.0, len(scene.radius))
    sim = mill.Simulation(state.x, state.v, state.w, scene.radius, mill.grain_densities(scene),
                          scene.segments, mill.ContactLaw.of_scene(scene), float(scene.dt),
                          gravity=scene.gravity, omega_wall=float(scene.omega),
                          thermal=mill.Thermal(C, 1e6, math.nan), temperature=t0)
    plain = mill.Simulation.from_scene(scene, state)
    heat = float((sim._heat.capacity * t0).sum())
    sim.step(2000)
    plain.step(2000)
    assert float((sim._heat.capacity * sim.temperature).sum()) == pytest.approx(heat, rel=1e-13)
    assert sim.temperature.std() < 0.95 * t0.std()  # (measured 0.92: the lattice has just fallen)
    np.testing.assert_array_equal(sim.x, plain.x)  # heat does not move grains


def test_a_time_step_too_large_for_conduction_is_refused_with_the_bound():
    r, overlap = 2e-3, 2e-5
    capacity = disk_mass(r) * C
    g = 2 * K * math.sqrt(r * overlap)
    sim = frozen([[0.0, r - overlap]], [r], [wall([-1, 0], [1, 0])], [300.0],
                 wall_temperature=600.0, dt=2 * capacity / g)
    with pytest.raises(mill.InstabilityError, match=r"too large for heat conduction.*dt < "
                                                    r"m c / sum\(G\)"):
        sim.step(1)


@pytest.mark.parametrize("thermal, temperature, match", [
    (mill.Thermal(C, -1.0, math.nan), [300.0], "conductivity must be >= 0"),
    (mill.Thermal(0.0, K, math.nan), [300.0], "capacity must be > 0"),
    (mill.Thermal(C, K, math.nan), [0.0], "temperature must be > 0"),
    (mill.Thermal(C, K, math.nan), [math.nan], "temperature must be finite"),
    (mill.Thermal(C, K, [600.0, 300.0]), [300.0], "wall_temperature must be one value or 1"),
    (mill.Thermal(C, K, -5.0), [300.0], "wall_temperature must be > 0"),
    (None, [300.0], "needs both thermal"),
])
def test_bad_thermal_values_are_refused_by_name(thermal, temperature, match):
    with pytest.raises(ValueError, match=match):
        mill.Simulation(np.array([[0.0, 0.002]]), np.zeros((1, 2)), np.zeros(1),
                        np.array([2e-3]), RHO, [wall([-1, 0], [1, 0])], FROZEN, 1e-4,
                        thermal=thermal, temperature=temperature)


# ------------------------------------------------------ resume, ensembles, millRun ---

HEATED = ["--mesh", MILL_MESH, "--radius", "4e-3", "5e-3", "--kn", "3e7", "--no-stress",
          "--wall-temperature", "600", "--conductivity", "2000"]


def heated_scene(*extra):
    return millRun.build_scene(millRun.parse_args(HEATED + list(extra)))


def test_a_resumed_heated_simulation_goes_on_to_the_bit():
    """From a State holding the temperatures and what the walls gave."""
    scene, state = heated_scene("--froude", "0.8")
    whole = mill.Simulation.from_scene(scene, state)
    whole.step(800)
    view = whole.view()
    resumed = mill.Simulation.from_scene(scene, mill.State(
        whole.x.copy(), whole.v.copy(), whole.w.copy(), view.time, whole.steps,
        whole.history(), (whole.force.copy(), whole.torque.copy()), 0.0,
        view.temperature, view.wall_heat))
    whole.step(800)
    resumed.step(800)
    assert whole.temperature.max() > 300.0 + 1e-3  # (heated by now)
    np.testing.assert_array_equal(whole.temperature, resumed.temperature)
    assert whole.view().wall_heat == resumed.view().wall_heat > 0


def test_a_heated_scene_in_an_ensemble_heats_to_the_bit_as_alone():
    """Beside an unheated scene (which shows no temperatures) and a scene
    heated on part of its shell, each heated scene's temperatures, wall
    heat and heat flows are its lone run's, to the bit; also after one leaves."""
    made = [heated_scene("--froude", "0.8"), heated_scene("--froude", "0.3", "--seed", "1"),
            heated_scene("--froude", "1.2", "--seed", "2", "--heated-arc", "180", "360")]
    plain = millRun.build_scene(millRun.parse_args(HEATED[:7] + ["--seed", "3"]))
    made.insert(1, plain)
    together = mill.Ensemble([s for s, _ in made], [st for _, st in made])
    alone = {k: mill.Ensemble([made[k][0]], [made[k][1]]) for k in (0, 2, 3)}
    for rounds, leaving in ((500, False), (500, True), (300, False)):
        together.step(rounds)
        for k in list(alone):
            alone[k].step(rounds)
            a, b = together.view(k), alone[k].view(0)
            np.testing.assert_array_equal(a.temperature, b.temperature)
            np.testing.assert_array_equal(a.segment_heat_flow, b.segment_heat_flow)
            assert a.wall_heat == b.wall_heat
        if 1 in together.keys:
            assert together.view(1).temperature is None
        if leaving:
            together.remove([0])
            del alone[0]
    assert together.view(3).wall_heat > 0


def test_millrun_heats_a_mill_and_writes_its_heating_curve(tmp_path, capsys):
    """The frames hold the temperatures and the heat measures, the summary the
    heating curve and h; a resumed run's temperatures are the uninterrupted
    run's to the bit."""
    import os
    whole, part = str(tmp_path / "whole"), str(tmp_path / "part")
    run = HEATED + ["--grains", "40", "--time", "0.06", "--frames", "3", "--quiet"]
    assert millRun.main(run + ["--out", whole]) == 0
    out = capsys.readouterr().out
    assert "heated: walls at 600 K" in out and "millRun: heat: the bed from 300 K" in out
    assert millRun.main(run + ["--out", part]) == 0
    os.remove(mill.list_frames(part)[-1])
    assert millRun.main(run + ["--out", part, "--resume"]) == 0
    meta = mill.read_meta(whole)
    a = [mill.read_frame(p, meta) for p in mill.list_frames(whole)]
    b = [mill.read_frame(p, meta) for p in mill.list_frames(part)]
    for key in ("temperature", "segment_heat_flow", "wall_heat", "bed_temperature"):
        np.testing.assert_array_equal(a[-1][key], b[-1][key], err_msg=key)
    assert a[-1]["bed_temperature"] > 300.0 and a[-1]["wall_heat"] > 0
    # The walls' heat is what the bed took: sum(m c dT) over the run.
    capacity = meta["mass"] * meta["heat_capacity"][0]
    gained = float((capacity * (a[-1]["temperature"] - 300.0)).sum())
    assert gained == pytest.approx(a[-1]["wall_heat"], rel=1e-9)
    summary = mill.read_summary(whole)
    assert summary["heating_curve"].shape == (4, 3)
    assert math.isfinite(summary["heat_transfer_coefficient"][0])
    assert "what bounds h: the wall contacts' h_ws" in out
    # A heated summary written before bed_heat_transfer (without its keys)
    # still reads, prints its h and gives NaN in a sweep's new columns.
    older = {key: value for key, value in np.load(mill.summary_path(whole)).items()
             if key not in mill.BED_HEAT_SUMMARY_KEYS}
    np.savez(mill.summary_path(part), **older)
    summary = mill.read_summary(part)
    assert not set(mill.BED_HEAT_SUMMARY_KEYS) & set(summary)
    assert len(millRun.heat_lines(summary)) == 1
    values = mill.heat_sweep_values(summary)
    assert math.isnan(values["wall_contact_coefficient_mean"])
    assert values["heat_transfer_coefficient_mean"] == summary["heat_transfer_coefficient"][0]


def test_a_run_without_heat_writes_no_temperatures(tmp_path):
    out = str(tmp_path / "plain")
    assert millRun.main(HEATED[:7] + ["--grains", "30", "--time", "0.02", "--frames", "2",
                                      "--quiet", "--out", out]) == 0
    meta = mill.read_meta(out)
    assert not meta["thermal"]
    frame = mill.read_frame(mill.list_frames(out)[-1], meta)
    assert not set(mill.HEAT_FRAME_KEYS) & set(frame)


@pytest.mark.parametrize("extra, match", [
    (["--wall-temperature", "-5"], "--wall-temperature must be a temperature above 0 K"),
    (["--temperature", "0"], "--temperature must be a temperature above 0 K"),
    (["--conductivity", "-1"], "--conductivity must be >= 0"),
    (["--heat-capacity", "0"], "--heat-capacity must be > 0"),
    (["--conductivity", "1", "2"], "one value or one per species"),
    (["--heated-arc", "0", "90"], "give it too"),
    (["--heated-faces", "shell"], "--heated-faces chooses the segments at --wall-temperature"),
    (["--wall-temperature", "600", "--heated-faces", "lifters", "--heated-arc", "0", "1"],
     "--heated-faces lifters: the mesh has no such segment in --heated-arc"),
    (["--wall-temperature", "600", "--brief-api"], "--brief-api"),
    # (what LAMMPS' heat cannot give, refused before LAMMPS is looked for)
    (["--wall-temperature", "600", "--heated-arc", "0", "90", "--engine", "lammps",
      "--prepare"], "--heated-arc runs on the built-in engine only")])
def test_millrun_refuses_bad_heat_options_by_name_before_writing(tmp_path, capsys, extra, match):
    out = tmp_path / "out"
    assert millRun.main(HEATED[:7] + ["--grains", "20", "--time", "0.02", "--quiet", *extra,
                                      "--out", str(out)]) == 2
    assert match in capsys.readouterr().err
    assert not out.exists()


def test_heated_faces_choose_the_shell_or_the_lifters():
    """--heated-faces shell heats the lifter mill's segments at the boundary's
    radius and no lifter's; lifters the complement; --heated-arc narrows
    either; the smooth drum has no lifters to heat."""
    def hot(*extra, mesh=MILL_MESH):
        scene, _ = millRun.build_scene(millRun.parse_args(
            ["--mesh", mesh, "--wall-temperature", "600", *extra]))
        return np.isfinite(scene.wall_temperature), scene.segments
    shell, ends = hot("--heated-faces", "shell")
    lifters, _ = hot("--heated-faces", "lifters")
    reach = np.hypot(ends[..., 0], ends[..., 1]).min(axis=1)
    outer = reach >= 0.98 * mill.boundary_radius(ends)
    np.testing.assert_array_equal(shell, outer)
    np.testing.assert_array_equal(lifters, ~outer)
    assert 0 < lifters.sum() < shell.sum()
    arc, _ = hot("--heated-faces", "shell", "--heated-arc", "180", "360")
    assert 0 < arc.sum() < shell.sum() and not (arc & ~shell).any()
    with pytest.raises(millRun.RunError, match=r"no such segment \(a smooth drum is all shell\)"):
        hot("--heated-faces", "lifters", mesh=os.path.join(MESHES, "drum.msh"))


@pytest.mark.parametrize("field", ["conductivity", "heat_capacity"])
def test_the_lammps_engine_refuses_two_species_of_different_heat(field):
    """LAMMPS' heat/flow has one specific heat, and millRun's files one heat
    radius k for every pair of types: two values are refused by name."""
    meta = dict(thermal=True, heat_capacity=np.array([800.0, 800.0]),
                conductivity=np.array([1.0, 1.0]), wall_temperature=np.full(3, 600.0),
                initial_temperature=300.0, radius=np.ones(2))
    meta[field] = np.array([1.0, 2.0])
    with pytest.raises(millRun.RunError, match="takes one --conductivity and one "
                                               "--heat-capacity"):
        millRun.lammps_heat(meta, mill.State(np.zeros((2, 2)), np.zeros((2, 2)), np.zeros(2)))


def test_a_softened_stiffness_conducts_as_the_material_once_its_conductivity_is_scaled():
    """At one force F = kn overlap^1.5, the overlap goes as kn^(-2/3) and the
    contact radius sqrt(R* overlap) as kn^(-1/3): softened_conductivity
    makes G the material's, to round-off."""
    force, radius = 3.0, 1e-3
    overlap = lambda kn: (force / kn) ** (2 / 3)
    k = 2.0
    soft, hard = 5e7, 5e10
    g_hard = mill.contact_conductance(np.array([overlap(hard)]), np.array([radius]),
                                      (np.array([k]), np.array([k])))
    g_soft = mill.contact_conductance(np.array([overlap(soft)]), np.array([radius]),
                                      (np.array([k]), np.array([k])))
    scaled = mill.softened_conductivity(k, soft, hard)
    g_fixed = mill.contact_conductance(np.array([overlap(soft)]), np.array([radius]),
                                       (np.array([scaled]), np.array([scaled])))
    assert g_soft[0] / g_hard[0] == pytest.approx((hard / soft) ** (1 / 3), rel=1e-12)
    assert g_fixed[0] == pytest.approx(g_hard[0], rel=1e-12)


def test_the_conduction_law_is_lammps_heat_radius_step_by_step(lammps, tmp_path):
    """Five frozen disks of two sizes in a row, at 300-500 K, on LAMMPS
    (pair granular ... heat radius k, fix property/atom temperature, fix
    heat/flow constant c, density/disc masses) and in mill: each disk's
    temperature change, dumped every 40 steps for 200 steps, the same to
    1e-9 of the change, the issue's parity (measured: equal to the bit, the
    two engines making the same sums in the same order here)."""
    import subprocess
    r = np.array([2e-3, 3e-3, 2e-3, 3e-3, 2e-3])
    overlap = np.array([2e-5, 3e-5, 1e-5, 4e-5])
    x = np.zeros((5, 2))
    for k in range(1, 5):
        x[k, 0] = x[k - 1, 0] + r[k - 1] + r[k] - overlap[k - 1]
    t0 = np.array([500.0, 300.0, 450.0, 350.0, 400.0])
    k_heat, c, dt, steps, every = 2e5, 800.0, 1e-3, 200, 40
    f = "{:.17g}".format
    lines = ["units si", "dimension 2", "boundary f f p", "atom_style sphere",
             "atom_modify map array", "comm_modify vel yes",
             "region box block -0.01 0.04 -0.01 0.01 -0.5 0.5", "create_box 1 box"]
    lines += [f"create_atoms 1 single {f(xk)} 0 0" for xk in x[:, 0]]
    lines += [f"set atom {k + 1} diameter {f(2 * rk)}" for k, rk in enumerate(r)]
    lines += [f"set group all density/disc {f(RHO)}",
              "fix prop all property/atom temperature heatflow ghost yes"]
    lines += [f"set atom {k + 1} temperature {f(tk)}" for k, tk in enumerate(t0)]
    lines += ["pair_style granular",
              f"pair_coeff * * hertz 1e-30 0 tangential linear_history 0 0 0 heat radius "
              f"{f(k_heat)}",
              f"fix heat all heat/flow constant {f(c)}", "fix integrate all nve/sphere disc",
              "fix plane all enforce2d", f"timestep {f(dt)}",
              "compute t all property/atom temperature"]
    for k in range(steps // every):
        lines += [f"run {every} post no",
                  f"write_dump all custom t.{k}.dump id c_t modify sort id format float %.17g"]
    (tmp_path / "in.heat").write_text("\n".join(lines) + "\n")
    done = subprocess.run([*lammps, "-in", "in.heat", "-log", "none", "-screen", "none"],
                          cwd=tmp_path, env=millRun.lammps_environment(lammps),
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    sim = mill.Simulation(x, np.zeros((5, 2)), np.zeros(5), r, RHO, [], FROZEN, dt,
                          gravity=(0.0, 0.0), thermal=mill.Thermal(c, k_heat, math.nan),
                          temperature=t0)
    for k in range(steps // every):
        sim.step(every)
        theirs = millRun.read_dump(str(tmp_path / f"t.{k}.dump"))[0][:, 1]
        change = sim.temperature - t0
        assert np.abs(change).max() > 1e-3  # (they do conduct)
        np.testing.assert_allclose(theirs - t0, change, rtol=1e-9, atol=1e-9 * np.abs(
            change).max())

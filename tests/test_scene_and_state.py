"""The scene and the state as types (mill.Scene, mill.State), the Simulation
built from them in one call, what a result folder records of what made it,
and the run driver's table of engine-only options."""

import math
import re
import subprocess

import numpy as np
import pytest

import mill
import millRun
from conftest import MILL_MESH, G, RHO, load_frames, polygon_drum

TINY = ["--mesh", MILL_MESH, "--grains", "30", "--radius", "4e-3", "5e-3", "--kn", "3e7",
        "--quiet", "--no-stress"]


def test_a_run_records_its_engine_versions_and_command_line(tmp_path):
    out = str(tmp_path / "run")
    argv = TINY + ["--time", "0.01", "--frames", "1", "--out", out]
    assert millRun.main(argv) == 0
    meta = mill.read_meta(out)
    assert meta["engine"] == "mill" and meta["engine_version"] == mill.__version__
    assert meta["mill_version"].startswith(mill.__version__)
    # The command line, whole: running it again makes the same folder.
    assert meta["command"].startswith("python millRun.py ")
    assert meta["command"].endswith(" ".join(argv))
    again = str(tmp_path / "again")
    words = meta["command"].split()[2:]
    assert millRun.main(words[:words.index("--out") + 1] + [again]) == 0
    for first, second in zip(load_frames(out), load_frames(again)):
        assert first["x"].tobytes() == second["x"].tobytes()


def test_the_commit_is_recorded_in_a_git_checkout(tmp_path):
    """In this checkout (a git clone, as CI's), mill_version names the commit
    that ran; outside one it is the version alone."""
    done = subprocess.run(["git", "-C", millRun.HERE, "rev-parse", "--short=12", "HEAD"],
                          capture_output=True, text=True)
    version = millRun.mill_version()
    if done.returncode != 0:
        assert version == mill.__version__
    else:
        assert version.startswith(f"{mill.__version__} (git {done.stdout.strip()}")


def test_a_folder_written_before_the_provenance_reads_it_as_unrecorded(tmp_path):
    out = str(tmp_path / "run")
    assert millRun.main(TINY + ["--time", "0.01", "--frames", "1", "--out", out]) == 0
    meta = mill.read_meta(out)
    old = {key: value for key, value in meta.items() if key not in mill.PROVENANCE_KEYS}
    np.savez(f"{out}/meta.npz", **old)  # as millRun wrote it before
    again = mill.read_meta(out)
    assert all(again[key] == mill.UNRECORDED for key in mill.PROVENANCE_KEYS)
    assert mill.read_scene(out).engine == mill.UNRECORDED
    assert millRun.main(TINY + ["--time", "0.02", "--out", out, "--resume"]) == 0


def test_scene_reads_as_meta_and_derives_the_froude_number_once(tmp_path):
    out = str(tmp_path / "run")
    assert millRun.main(TINY + ["--froude", "0.6", "--time", "0.01", "--frames", "1",
                                "--out", out]) == 0
    meta, scene = mill.read_meta(out), mill.read_scene(out)
    for key in mill.META_KEYS:
        floats = np.asarray(meta[key]).dtype.kind == "f"  # (NaN: an adiabatic wall)
        assert np.array_equal(scene[key], meta[key], equal_nan=floats) and np.array_equal(
            getattr(scene, key), meta[key], equal_nan=floats), key
    radius = float(np.hypot(meta["segments"][..., 0], meta["segments"][..., 1]).max())
    assert scene.drum_radius == radius and scene.gravity_norm == G
    assert scene.froude == pytest.approx(0.6, rel=1e-12)
    assert mill.froude_speed(scene.froude, radius, G) == pytest.approx(scene.omega, rel=1e-12)
    assert mill.critical_speed(0.25) == pytest.approx(50.0)
    assert mill.froude_number(1.0, 1.0, 0.0) == math.inf


def test_a_frame_state_goes_on_as_the_run_itself(tmp_path):
    """Simulation.from_scene(scene, State.from_frame(frame k)) stepped to
    frame k + 1 gives frame k + 1 to the bit, its step count and its energy
    balance included: nothing is patched after construction."""
    out = str(tmp_path / "run")
    assert millRun.main(TINY + ["--time", "0.04", "--frames", "4", "--out", out]) == 0
    scene, frames = mill.read_scene(out), load_frames(out, mill.read_meta(out))
    sim = mill.Simulation.from_scene(scene, mill.State.from_frame(frames[2]))
    assert sim.steps == frames[2]["step"] and sim.view().time == frames[2]["time"]
    assert sim.dissipated_energy() == pytest.approx(frames[2]["dissipated_energy"],
                                                    rel=1e-9, abs=1e-15)
    sim.step(frames[3]["step"] - sim.steps)
    for key in ("x", "v", "w", "force", "torque", "contact_dt"):
        got = sim.contact.displacement if key == "contact_dt" else getattr(sim, key)
        assert got.tobytes() == frames[3][key].tobytes(), key
    assert sim.dissipated_energy() == pytest.approx(frames[3]["dissipated_energy"],
                                                    rel=1e-9, abs=1e-15)


def test_segments_as_an_array_of_ends_move_the_grains_as_records_do():
    """Two rows of grains falling into a turning 64-gon: the boundary given
    as its ends (an (nseg, 2, 2) array, as millRun gives it) and as the
    brief's records make the same trajectories, to the bit."""
    records = polygon_drum(0.05, 64)
    ends, _ = mill.segment_arrays(records)
    gx, gy = np.meshgrid(np.arange(-0.02, 0.0201, 0.0045), [-0.035, -0.0305])
    x = np.stack([gx.ravel(), gy.ravel()], axis=1)
    n = len(x)
    r = np.full(n, 2e-3)
    m_eff = 0.5 * float(RHO * np.pi * 4e-6)
    param = mill.contact_parameters(1e7, m_eff)
    dt = mill.stable_time_step(1e7, param[1][0], m_eff, 1.0)
    runs = [mill.Simulation(x, np.zeros((n, 2)), np.zeros(n), r, RHO, s, param, dt,
                            omega_wall=4.0, rotate_boundary=True) for s in (records, ends)]
    for sim in runs:
        sim.step(int(0.08 / dt))
    assert np.count_nonzero(runs[0].contact.kind == mill.WALL) > 0  # on the turning wall
    for key in ("x", "v", "w", "force"):
        assert getattr(runs[0], key).tobytes() == getattr(runs[1], key).tobytes(), key


@pytest.mark.parametrize("bad, words", [
    (dict(step=-1), "step must be >= 0"), (dict(step=1.5), "step must be an integer"),
    (dict(dissipated_energy=math.nan), "dissipated_energy must be finite"),
    (dict(segments=np.zeros((4, 2))), "(nseg, 2, 2) array of ends"),
])
def test_simulation_refuses_a_bad_start_naming_it(bad, words):
    options = dict(segments=polygon_drum(0.05, 16))
    options.update(bad)
    segments = options.pop("segments")
    with pytest.raises(ValueError, match=re.escape(words)):
        mill.Simulation(np.zeros((1, 2)), np.zeros((1, 2)), np.zeros(1), [1e-3], RHO,
                        segments, [[1e7, 0.0], [0.0, 0.0, 0.0]], 1e-6, **options)


def test_step_checks_stop_a_step_that_hands_them_a_grain_behind_a_wall():
    """The checks read only the value a step hands them: a wall contact whose
    grain lies on the outer side of its segment is a tunnelled grain."""
    segments = polygon_drum(0.05, 16)
    boundary = mill.Boundary(segments, [0.0], [False], np.zeros(1),
                             mill.SceneIndex.one(1, len(segments)))
    checks = mill.StepChecks(np.array([1e-3]), 0.25, boundary.inside_side, np.array([1e-6]),
                             np.array([1e7]), mill.SceneIndex.one(1, len(segments)))
    k = 0
    ax, ay, abx, aby, _ = mill.segment_axes(boundary.ends[[k]])
    along = np.array([abx[0], aby[0]]) / math.hypot(abx[0], aby[0])
    inward = np.array([-along[1], along[0]]) * boundary.inside_side[k]

    def handed(normal):
        contact = mill.Contacts(np.array([mill.WALL]), np.array([0]), np.array([k]),
                                np.array([-1e-5]), np.zeros(1), normal[None, :],
                                np.zeros((1, 2)))
        return mill.StepForces(contact, np.zeros((1, 2)), np.zeros(1), 0,
                               (abx, aby), 0.0)

    checks.contacts(handed(inward), 7, np.array([7e-6]), lambda s: 1e-4)  # inside: no error
    with pytest.raises(mill.InstabilityError, match="grain 0 is outside the boundary, "
                                                    "behind segment 0") as info:
        checks.contacts(handed(-inward), 7, np.array([7e-6]), lambda s: 1e-4)
    assert info.value.step == 7 and info.value.grain == 0
    deep = handed(inward)._replace(contact=handed(inward).contact._replace(
        dn=np.array([-0.5e-3])))
    with pytest.raises(mill.InstabilityError, match="overlaps segment 0 by 50%"):
        checks.contacts(deep, 7, np.array([7e-6]), lambda s: 1e-4)


@pytest.mark.parametrize("option, engine, given", millRun.ENGINE_OPTIONS,
                         ids=[o for o, _, _ in millRun.ENGINE_OPTIONS])
def test_every_engine_only_option_is_refused_by_the_other_engine(tmp_path, capsys, option,
                                                                  engine, given):
    value = {"--ranks": ["2"], "--radius-classes": ["3"], "--slip-reset": ["spring"],
             "--lever-arm": ["overlap"], "--rolling-friction": ["0.2"],
             "--wall-temperature": ["600"]}.get(
        option, [])
    other = "lammps" if engine == "mill" else "mill"
    out = str(tmp_path / "out")
    assert millRun.main(TINY + ["--engine", other, option, *value, "--out", out]) == 2
    err = capsys.readouterr().err
    assert option in err and ("built-in engine only" in err if engine == "mill"
                              else "is an option of --engine lammps" in err), err
    assert not (tmp_path / "out").exists()  # refused before anything is written
    assert given(millRun.parse_args(TINY + [option, *value]))

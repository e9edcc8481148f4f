"""millRun's ``--accuracy bulk|collision``: the time step each preset sets,
the header that names it, its refusal beside ``--dt``, and a scaled-down
check that the coarse ``bulk`` step is stable (the full measurement of what
each preset costs and buys is tests/tools/study_accuracy.py, parts collision and
drum)."""

import os

import numpy as np
import pytest

import mill
import millRun
from conftest import MESHES, load_frames, load_meta
from conftest import MILL_MESH as MILL

BOX = os.path.join(MESHES, "box.msh")
TINY = ["--mesh", MILL, "--grains", "40", "--radius", "4e-3", "5e-3", "--kn", "3e7",
        "--quiet", "--no-stress"]


def header(out):
    return next(line for line in out.splitlines() if line.startswith("millRun: 40 grains"))


@pytest.mark.parametrize("name", sorted(millRun.ACCURACY))
def test_preset_sets_dt_to_its_fraction_of_the_contact_time_and_the_header_says_so(
        tmp_path, capsys, name):
    steps = millRun.ACCURACY[name].steps
    base = TINY + ["--time", "2e-3", "--frames", "1"]
    assert millRun.main(base + ["--out", str(tmp_path / "default")]) == 0
    default_header = header(capsys.readouterr().out)
    assert millRun.main(base + ["--accuracy", name, "--out", str(tmp_path / name)]) == 0
    preset_header = header(capsys.readouterr().out)
    default, preset = load_meta(tmp_path / "default"), load_meta(tmp_path / name)
    # One time scale, two fractions of it: 1/30 (the default) and 1/steps.
    assert float(preset["dt"]) * steps == pytest.approx(
        float(default["dt"]) * millRun.DEFAULT_STEPS, rel=1e-12)
    # In this scene the Hertz time is the shortest scale: dt = t_c/steps.
    assert float(preset["contact_time"]) / float(preset["dt"]) == pytest.approx(steps, rel=1e-12)
    assert f"(t_c/{steps}, --accuracy {name}: {millRun.ACCURACY[name].note})" in preset_header
    assert "--accuracy" not in default_header and "(t_c/30)" in default_header


def test_presets_order_coarse_bulk_default_fine_collision():
    assert (millRun.ACCURACY["bulk"].steps < millRun.DEFAULT_STEPS
            < millRun.ACCURACY["collision"].steps)


def test_dt_with_accuracy_is_refused_naming_both(tmp_path, capsys):
    status = millRun.main(TINY + ["--dt", "1e-5", "--accuracy", "bulk", "--time", "1e-3",
                                  "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert status == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("millRun: error: --dt and --accuracy"), err
    assert not (tmp_path / "o").exists()


def test_help_documents_each_preset_with_its_fraction(capsys):
    with pytest.raises(SystemExit):
        millRun.parse_args(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    for name, preset in millRun.ACCURACY.items():
        assert f"{name}: t_c/{preset.steps}," in text


def test_resume_names_the_preset_of_the_run_it_continues(tmp_path, capsys):
    out = str(tmp_path / "o")
    assert millRun.main(TINY + ["--accuracy", "bulk", "--time", "1e-3", "--frames", "1",
                                "--out", out]) == 0
    capsys.readouterr()
    assert millRun.main(TINY + ["--resume", "--time", "2e-3", "--out", out]) == 0
    assert "--accuracy bulk:" in header(capsys.readouterr().out)


def test_bulk_step_is_stable_in_a_turning_mill(tmp_path, capsys):
    """A scaled-down millRun default scene (40 grains in the lifter mill,
    turning at its default Froude 0.3) at --accuracy bulk: the grains fall,
    are lifted and cascade for 0.6 s without an InstabilityError (millRun
    checks the energy at every frame), no grain leaves the mill, no overlap
    grows beyond a few percent of a radius, and no energy is created."""
    out = str(tmp_path / "o")
    assert millRun.main(TINY + ["--accuracy", "bulk", "--time", "0.6", "--frames", "30",
                                "--out", out]) == 0
    meta, frames = load_meta(out), load_frames(out)
    radius = mill.boundary_radius(meta["segments"])
    for f in frames:
        assert np.hypot(f["x"][:, 0], f["x"][:, 1]).max() < radius
        # These soft grains (kn = 3e7) overlap up to 12 % at t_c/30 too.
        assert float(f["max_overlap"]) < 0.2, float(f["max_overlap"])
        assert float(f["dissipated_energy"]) > -1e-9
    assert frames[-1]["time"] == pytest.approx(0.6, abs=float(meta["dt"]))
    assert "warning" not in capsys.readouterr().err  # t_c/10 is not "above t_c/10"


def test_bulk_step_conserves_energy_without_dissipation(tmp_path):
    """Elastic, frictionless grains dropped in a closed box at the bulk
    step: velocity Verlet keeps the total energy (potential + kinetic +
    elastic) to 0.33 % of the largest kinetic energy the fall
    gives, although a contact lasts only about 10 steps."""
    out = str(tmp_path / "o")
    assert millRun.main(["--mesh", BOX, "--grains", "30", "--radius", "4e-3", "5e-3",
                         "--kn", "3e7", "--gn", "0", "--kt", "0", "--gt", "0", "--mu", "0",
                         "--omega", "0", "--accuracy", "bulk", "--time", "0.4",
                         "--frames", "20", "--quiet", "--no-stress", "--out", out]) == 0
    frames = load_frames(out)
    drift = max(abs(float(f["dissipated_energy"])) for f in frames)
    kinetic = max(float(f["kinetic_energy"]) for f in frames)
    assert kinetic > 0
    assert drift < 6e-3 * kinetic, (drift, kinetic)  # 0.33 % here; 1.4 % at t_c/4.6

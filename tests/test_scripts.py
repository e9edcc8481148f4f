"""The study and benchmark scripts (tests/tools/) are not tests, but they
must keep running as the module changes (a part of the study once called a
function whose signature had changed, and nothing noticed): their quick
modes, end to end, in a subprocess as a user runs them."""

import math
import os
import re
import subprocess
import sys

from conftest import ROOT, TOOLS


def run_script(name, *args, tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    done = subprocess.run([sys.executable, os.path.join(TOOLS, name), *args],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    return done.stdout


def test_accuracy_study_runs_every_part_and_writes_its_figure(tmp_path):
    out = run_script("study_accuracy.py", "--quick", "--out", str(tmp_path / "study.png"),
                     "--cache", str(tmp_path / "cache"), tmp_path=tmp_path)
    assert (tmp_path / "study.png").stat().st_size > 10_000
    for heading in ("smooth drum", "lifter mill"):
        assert heading in out, out[-2000:]


def test_benchmark_quick_prints_its_table_and_fixed_cost_fit(tmp_path):
    out = run_script("benchmark.py", "--quick", "--no-features", "--cache",
                     str(tmp_path / "cache"), tmp_path=tmp_path)
    assert "fast path per step: t = a + b N" in out, out[-2000:]
    assert "list loop vs fast path after" in out and "beyond round-off" not in out
    assert "Default scene" in out and "meshes/mill.msh" in out, out[-2000:]


def test_benchmark_record_floor_prints_the_floor_next_to_mill(tmp_path):
    out = run_script("benchmark.py", "--record-floor", "--repeats", "1", "--cache",
                     str(tmp_path / "cache"), tmp_path=tmp_path)
    assert "Record floor" in out and "per contact and step" in out, out[-2000:]


def test_benchmark_runs_another_trees_mill(tmp_path):
    """--mill loads that folder's mill.py in the children too: the sha1 they
    report is the copy's (the copy differs from this tree's by a comment)."""
    copy = tmp_path / "other"
    copy.mkdir()
    source = open(os.path.join(ROOT, "mill.py")).read() + "\n# a copy\n"
    (copy / "mill.py").write_text(source)
    out = run_script("benchmark.py", "--quick", "--no-features", "--no-scene", "--no-list",
                     "--sizes", "500", "--steps", "20", "--mill", str(copy), "--cache",
                     str(tmp_path / "cache"), tmp_path=tmp_path)
    import hashlib
    sha1 = hashlib.sha1(source.encode()).hexdigest()[:10]
    assert f"mill.py sha1 {sha1}" in out, out[-2000:]


def table_rows(out, *headers):
    """The rows (lists of cells) of the first Markdown table of ``out`` whose
    header's first cells are ``headers``; asserts it is there."""
    def cells(line):
        return [cell.strip() for cell in line.strip().strip("|").split("|")]
    lines = out.splitlines()
    start = next((k for k, line in enumerate(lines) if line.startswith("|")
                  and cells(line)[:len(headers)] == list(headers)), None)
    assert start is not None, f"no table {headers} in:\n{out[-2000:]}"
    rows = []
    for line in lines[start + 2:]:  # after the header and its |---| line
        if not line.startswith("|"):
            break
        rows.append(cells(line))
    return rows


def number(cell):
    """A table cell as a float: '1,234', '0.50x', '12.3' -> float."""
    return float(cell.replace(",", "").rstrip("x"))


def test_benchmark_ensemble_quick_times_ensembles_that_end_where_the_lone_run_ends(tmp_path):
    out = run_script("benchmark_ensemble.py", "--quick", "--seeds", "--laws", tmp_path=tmp_path)
    rows = table_rows(out, "run", "scenes", "grains", "wall time of 100 steps (s)")
    assert [(r[0], r[1]) for r in rows] == [
        ("Simulation", "1"), ("Ensemble of copies", "1"), ("Ensemble of copies", "2"),
        ("Ensemble of seeds 0-1", "2"), ("Ensemble of seeds 0-1, per-scene path", "2"),
        ("Ensemble of seeds 0-1, own laws and dt", "2")], out[-2000:]
    assert "own laws and time steps, 2 scenes:" in out
    assert re.search(r"per-scene settings, 2 scenes: .* to the bit: yes", out), out[-2000:]
    for r in rows:
        seconds, us = number(r[3]), number(r[5])
        assert math.isfinite(seconds) and seconds > 0 and math.isfinite(us) and us > 0, r
    # copies end where the lone run ends, to the bit
    assert [r[-1] for r in rows] == ["yes", "yes", "yes", "-", "-", "-"], out[-2000:]
    memory = table_rows(out, "run", "scenes", "grains", "peak RSS before it (MB)")
    assert [r[0] for r in memory] == ["Simulation", "Ensemble of copies"], out[-2000:]
    assert all(0 < number(r[4]) < 10_000 for r in memory), memory


def test_overhead_observables_quick_prints_a_finite_ratio(tmp_path):
    out = run_script("overhead_observables.py", "--quick", "--species", tmp_path=tmp_path)
    pair = re.search(r"^pair 1: with (\S+) s, without (\S+) s, ratio (\S+);", out, re.M)
    assert pair, out[-2000:]
    with_, without, ratio = map(float, pair.groups())
    assert with_ > 0 and without > 0 and math.isfinite(ratio) and ratio > 0
    assert "recording the observables took" in out, out[-2000:]
    median = re.search(r"^median ratio (\S+) \(range .*\) over 1 pairs$", out, re.M)
    assert median and float(median.group(1)) == ratio, out[-2000:]


def test_benchmark_lammps_quick_prints_both_engines_rows(lammps, tmp_path):
    """Where LAMMPS is (the conftest fixture ``lammps``)."""
    out = run_script("benchmark_lammps.py", "--quick", "--grains", "300", "--steps", "20",
                     "--ranks", "1", "--scene", "packed", tmp_path=tmp_path)
    rows = table_rows(out, "scene", "engine", "ranks", "steps", "contacts", "wall s")
    assert [(r[0], r[1], r[2]) for r in rows] == [("packed", "built-in", "-"),
                                                 ("packed", "LAMMPS", "1")], out[-2000:]
    for r in rows:
        assert r[3] == "20", r  # steps
        wall, us = number(r[5]), number(r[6])
        assert math.isfinite(wall) and wall > 0 and math.isfinite(us) and us > 0, r
    # the packed bed touches from the first step, on both engines
    assert all(number(r[4]) > 0 for r in rows), rows
    assert "LAMMPS (" in out, out[-2000:]


def test_mixing_study_quick_prints_its_three_parts_and_writes_its_figure(tmp_path):
    """Parts (a), (b) and (c) a few frames long: the machinery (the sweep
    through millRun.main, tests/mixing_runs.py's starts and Run, the tables,
    the figure and the json), not the physics, which test_mixing_dynamics.py
    checks."""
    import json
    import mill
    out = run_script("study_mixing.py", "--quick", "--turns", "0.1", "--repeats", "2",
                     "--starts", "2", "--drum-turns", "0.1", "--null-turns", "0.25",
                     "--null-starts", "2", "--out", str(tmp_path / "study"), tmp_path=tmp_path)
    mixing = table_rows(out, "Froude", "regime", "turns to M = 0.9 (each start)")
    assert [r[0] for r in mixing] == ["0.1", "0.5"], out[-2000:]
    for r in mixing:
        assert set(r[1].split(", ")) <= set(mill.REGIMES), r
        assert len(r[2].split(", ")) == 2, r  # one entry per start
        final = number(r[4].split("±")[0])
        assert 0.0 <= final <= 1.2, r  # Lacey's M: 0 segregated, 1 mixed, noise above
    segregation = table_rows(out, "mixture", "grains", "Froude")
    assert [(r[0], r[1], r[2]) for r in segregation] == [("size", "200", "0.06"),
                                                        ("density", "150", "0.06")], out[-2000:]
    for r in segregation:
        start = number(r[4].split("±")[0])
        assert abs(start) < 1.0, r  # a mixed start: the species' distances within R_g
        # the largest overlap relative to the radius: a run gone unstable shows 1 or more
        assert 0.0 <= number(r[-1]) < 0.2, r
    null = table_rows(out, "turns", "M", "S")
    assert [r[0] for r in null] == ["0-0.5"], out[-2000:]
    saved = json.loads((tmp_path / "study" / "study_mixing.json").read_text())
    assert sorted(saved) == ["mixing", "null", "segregation"]
    assert sorted(saved["segregation"]) == ["density froude 0.06", "size froude 0.06"]
    assert (tmp_path / "study" / "mixing.png").stat().st_size > 10_000


def test_lammps_study_quick_prints_every_measure_and_its_z(lammps, tmp_path):
    """Where LAMMPS is (the conftest fixture ``lammps``).  A 0.2 s window
    after 0.1 s: the table, not the agreement (test_lammps.py's
    test_bulk_statistics_agree_with_lammps)."""
    from lammps_runs import MEASURES
    out = run_script("study_lammps.py", "--quick", "--scenes", "drum", "--froude", "0.5",
                     "--spin-up", "0.1", "--window", "0.2", tmp_path=tmp_path)
    rows = [line.split() for line in out.splitlines() if line.startswith("drum ")]
    assert [r[3] for r in rows] == list(MEASURES), out[-2000:]
    for r in rows:
        assert r[1] == "0.5" and r[2] == "0", r  # Froude, seed
        builtin, on_lammps, z = float(r[4]), float(r[7]), float(r[10])
        assert math.isfinite(builtin) and math.isfinite(on_lammps) and math.isfinite(z), r
    assert f"of {len(MEASURES)} measures agree within two standard errors" in out, out[-2000:]


def test_collision_study_quick_prints_its_tables_and_writes_its_figure(tmp_path):
    """Both parts a few frames long: the machinery (the --collisions sweeps
    through millRun.main, the summaries read back, the tables, the json and
    the figure), not the physics, which test_collision_events.py checks."""
    import json
    out = run_script("study_collisions.py", "--quick", "--time", "0.05", "--out",
                     str(tmp_path / "study"), tmp_path=tmp_path)
    speeds = table_rows(out, "Froude", "events/s grain-grain")
    assert [r[0] for r in speeds] == ["0.3", "0.8", "1.2"], out[-2000:]
    for r in speeds:
        assert number(r[1].split("±")[0]) > 0, r  # the falling lattice collides
        assert 0.0 <= number(r[7].split("±")[0]) <= 1.0, r  # the walls' share
    wear = table_rows(out, "Froude", "leading")
    assert [r[0] for r in wear] == ["0.3", "0.8", "1.2"], out[-2000:]
    step = table_rows(out, "quantity", "dt", "dt/2")
    assert [r[0] for r in step] == ["mean impact energy (J/m)", "impacts/s ≥ 1e-3 J/m"]
    saved = json.loads((tmp_path / "study" / "study_collisions.json").read_text())
    assert sorted(saved) == ["speeds", "time_step"]
    assert (tmp_path / "study" / "collisions.png").stat().st_size > 10_000


def test_heat_study_quick_prints_its_tables(tmp_path):
    """Every part a few frames long: the machinery (the heated sweeps of both
    scenes through millRun.main, their frames' heating curves, the tables of
    h beside what bounds it, LAMMPS' row when it is installed, the figure,
    the json), not the physics, which test_heat.py checks."""
    import json
    out = run_script("study_heat.py", "--quick", "--time", "0.04", "--out",
                     str(tmp_path / "study"), tmp_path=tmp_path)
    assert "(a) The drum at rest, 2 starts" in out, out[-2000:]
    rows = table_rows(out, "Froude", "rpm", "regime")  # (b), the drum's
    assert [r[0] for r in rows] == ["0.01", "0.05", "0.2", "0.6"], out[-2000:]
    for r in rows:
        h, h_ws = (number(cell.split(" ± ")[0]) for cell in r[3:5])
        assert h > 0 and abs(h - h_ws) < 0.05 * h, r  # (the contacts' limit)
    assert "(c) The lifter mill" in out
    saved = json.loads((tmp_path / "study" / "study_heat.json").read_text())
    assert sorted(saved) == ["lammps", "rest", "scenes", "time_step", "time_step_gap"]
    steps = table_rows(out, "quantity", "dt", "dt/2")
    assert [r[0] for r in steps] == ["h (W/(m^2 K))", "h_ws (W/(m^2 K))", "rise (K)",
                                     "spread / rise"], out[-2000:]
    assert sorted(saved["scenes"]) == ["drum", "lifter mill"]
    assert (tmp_path / "study" / "heat.png").stat().st_size > 10_000
"""The study and benchmark scripts (tests/tools/) are not tests, but they
must keep running as the module changes (a part of the study once called a
function whose signature had changed, and nothing noticed): their quick
modes, end to end, in a subprocess as a user runs them."""

import os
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

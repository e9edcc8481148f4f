"""meshes/make_meshes.py's read-back checks: the shipped meshes pass them, and
each check stops a mesh that breaks its promise (one closed counter-clockwise
loop, each node shared by two segments; a drum on its circle, a box on its
sides) with a MeshError naming the file and the problem -- also under
``python -O``, where an ``assert`` would have let the mesh through."""

import contextlib
import importlib.util
import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import MESHES, ROOT, write_mesh

gmsh = pytest.importorskip("gmsh")

_spec = importlib.util.spec_from_file_location("make_meshes",
                                               os.path.join(MESHES, "make_meshes.py"))
make_meshes = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(make_meshes)

SQUARE = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
CCW = [(0, 1), (1, 2), (2, 3), (3, 0)]
CW = [(1, 0), (2, 1), (3, 2), (0, 3)]


@contextlib.contextmanager
def gmsh_initialised():
    """make_meshes reads files with gmsh.open: it needs gmsh initialised (and
    write_mesh finalises it, so each read gets its own session)."""
    gmsh.initialize(readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        yield
    finally:
        gmsh.finalize()


def refusal(check, path):
    """The message of the MeshError that ``check(path)`` must raise."""
    with gmsh_initialised(), pytest.raises(make_meshes.MeshError) as info:
        check(path)
    assert isinstance(info.value, ValueError)  # what callers catch
    return str(info.value)


@pytest.mark.parametrize("name", make_meshes.MESHES)
def test_shipped_meshes_pass_the_read_back_checks(name):
    with gmsh_initialised():
        summary = make_meshes.check(os.path.join(MESHES, name + ".msh"))
    assert summary.startswith(f"{name}.msh: ") and "closed loop" in summary, summary


BAD_LOOPS = {
    # name: (points, lines, what the message must say)
    "clockwise": (SQUARE, CW, "loop is not counter-clockwise"),
    "open": (SQUARE, CCW[:3], "a node is not shared by exactly two segments"),
    "one_side_reversed": (SQUARE, [(0, 1), (2, 1), (2, 3), (3, 0)],
                          "segments are not consistently oriented"),
    "two_loops": (SQUARE + [(2.0, 0.0), (3.0, 0.0), (3.0, 1.0), (2.0, 1.0)],
                  CCW + [(4, 5), (5, 6), (6, 7), (7, 4)], "4 segments outside the main loop"),
    "two_segments": (SQUARE[:2], [(0, 1), (1, 0)], "only 2 segments"),
    "stray_node": (SQUARE + [(0.5, 0.5)], CCW, "unused or missing nodes"),
}


@pytest.mark.parametrize("case", sorted(BAD_LOOPS))
def test_check_loop_refuses_a_boundary_that_is_not_one_ccw_loop_naming_file_and_problem(
        tmp_path, case):
    points, lines, problem = BAD_LOOPS[case]
    path = str(tmp_path / f"{case}.msh")
    write_mesh(path, points, lines)
    assert refusal(make_meshes.check_loop, path) == f"{path}: {problem}"


@pytest.mark.parametrize("kind, points, problem", [
    ("drum", SQUARE, "node off the circle"),
    ("mill", SQUARE, "node outside the drum"),
    ("box", [(0.05, 0.0), (0.0, 0.05), (-0.05, 0.0), (0.0, -0.05)],
     "box segment not axis-aligned"),
    ("box", [(-0.02, -0.02), (0.02, -0.02), (0.02, 0.02), (-0.02, 0.02)],
     "node not on the box sides"),
], ids=["drum_square", "mill_square", "box_diamond", "box_too_small"])
def test_check_refuses_a_closed_loop_of_the_wrong_shape_for_its_name(tmp_path, kind, points,
                                                                     problem):
    """check() reads the kind from the file name; a good loop of the wrong
    shape fails that kind's geometry."""
    path = str(tmp_path / f"{kind}.msh")
    write_mesh(path, points, CCW)
    assert refusal(make_meshes.check, path) == f"{path}: {problem}"


def test_check_command_fails_on_a_bad_mesh_even_under_python_O(tmp_path):
    """The command line, optimised: exit status 1 and a CHECK FAILED line
    naming the file and the problem (with asserts it printed the summary and
    exited 0)."""
    path = str(tmp_path / "clockwise.msh")
    write_mesh(path, SQUARE, CW)
    run = subprocess.run([sys.executable, "-O", os.path.join(MESHES, "make_meshes.py"),
                          "--check", path], cwd=ROOT, capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 1, run.stdout + run.stderr
    assert run.stderr.strip() == f"CHECK FAILED {path}: loop is not counter-clockwise"
    assert run.stdout == ""



def shipped_meshes():
    """The shipped mesh files' bytes, by name."""
    return {name: open(os.path.join(MESHES, name + ".msh"), "rb").read()
            for name in make_meshes.MESHES}


def test_meshes_of_other_segment_lengths_go_to_their_own_folder_and_pass_the_checks(tmp_path):
    """--shell-segment and --lifter-segment cut the drum and the mill into
    segments of at most those lengths (the fewest that fit, so longer than
    half of them), written to --out-dir; the check counts the lifter nodes
    for the length asked, so the default count refuses that mill; the
    shipped meshes are untouched."""
    before = shipped_meshes()
    shell, lifter = 6e-3, 4e-3
    assert make_meshes.main(["drum", "mill", "--shell-segment", str(shell), "--lifter-segment",
                             str(lifter), "--out-dir", str(tmp_path)]) == 0
    assert shipped_meshes() == before
    mill_path = str(tmp_path / "mill.msh")
    with gmsh_initialised():
        for name in ("drum", "mill"):
            segments, _, _ = make_meshes.read_segments(str(tmp_path / f"{name}.msh"))
            radius = np.hypot(segments[..., 0], segments[..., 1])
            on_shell = np.all(np.abs(radius - make_meshes.DRUM_RADIUS) < 1e-9, axis=1)
            length = np.hypot(*(segments[:, 1] - segments[:, 0]).T)
            for part, target in ((on_shell, shell), (~on_shell, lifter)):
                if part.any():
                    # a chord of an arc cut in n is shorter than arc/n <= target
                    assert length[part].max() <= target
                    assert length[part].min() > 0.5 * target
        assert make_meshes.check(mill_path, lifter).startswith("mill.msh: ")
    assert "lifter nodes, expected" in refusal(make_meshes.check, mill_path)


def test_other_segment_lengths_without_an_out_dir_are_refused(capsys):
    before = shipped_meshes()
    with pytest.raises(SystemExit) as stop:
        make_meshes.main(["mill", "--shell-segment", "5e-3"])
    assert stop.value.code == 2
    assert "need --out-dir" in capsys.readouterr().err
    assert shipped_meshes() == before

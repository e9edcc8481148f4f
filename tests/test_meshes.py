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


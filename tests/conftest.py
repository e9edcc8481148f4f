"""Helpers shared by the test files: scenes, boundaries, disk properties and
parameter builders, each defined once.

They are plain functions, imported with ``from conftest import ...`` (pytest
puts this folder on ``sys.path``, as it holds no ``__init__.py``), and one
fixture, ``lammps``, which the LAMMPS tests take.

Conventions (mill.py's module docstring): segment ``[[p1, p2], [vx, vy]]``,
param ``[[kn, gn], [kt, gt, mu]]``, 2D disks per metre of depth with
m = rho pi r^2 and I = m r^2 / 2.
"""

import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

RHO = 2500.0  # grain density of the test scenes, kg/m^3
G = 9.81  # gravity, m/s^2

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MESHES = os.path.join(ROOT, "meshes")
MILL_MESH = os.path.join(MESHES, "mill.msh")
TOOLS = os.path.join(ROOT, "tests", "tools")  # the benchmarks and studies: scripts, not tests


# ------------------------------------------------------------------- disks ---

def disk_mass(r, rho=RHO):
    """Mass per metre of depth of disks of radius ``r``: rho pi r^2."""
    return rho * np.pi * np.square(r)


def disk_inertia(r, rho=RHO):
    """Moment of inertia per metre of depth of disks of radius ``r``: m r^2 / 2."""
    return 0.5 * disk_mass(r, rho) * np.square(r)


def effective_mass(m1, m2):
    """Reduced mass m1 m2 / (m1 + m2) of a pair."""
    return m1 * m2 / (m1 + m2)


# -------------------------------------------------------------- boundaries ---

def segment(p1, p2, v=(0.0, 0.0)):
    """One boundary segment from p1 to p2 moving at v (default at rest)."""
    return [[np.array(p1, dtype=float), np.array(p2, dtype=float)], [float(v[0]), float(v[1])]]


def closed_loop(points):
    """Segments joining ``points`` in order, the last one back to the first."""
    return [segment(points[k], points[(k + 1) % len(points)]) for k in range(len(points))]


def rectangle_box(width, height, origin=(0.0, 0.0)):
    """Closed counter-clockwise rectangle: 0 bottom, 1 right, 2 top, 3 left."""
    o = np.asarray(origin, dtype=float)
    return closed_loop([o + [0.0, 0.0], o + [width, 0.0], o + [width, height],
                        o + [0.0, height]])


def square_box(length, origin=(0.0, 0.0)):
    """Closed counter-clockwise square: 0 bottom, 1 right, 2 top, 3 left."""
    return rectangle_box(length, length, origin)


def polygon_drum(radius, nseg, phase=0.0):
    """Closed counter-clockwise regular ``nseg``-gon about the origin, its
    vertices at ``radius`` and at angles phase + 2 pi k / nseg; consecutive
    segments share their vertex."""
    angle = phase + 2.0 * np.pi * np.arange(nseg) / nseg
    return closed_loop(radius * np.stack([np.cos(angle), np.sin(angle)], axis=1))


def tangent(normal):
    """The contact tangent t = (-n_y, n_x) of a normal n."""
    return np.array([-normal[1], normal[0]])


# ------------------------------------------------------------------ scenes ---

def box_gas(n, phi, seed, speed=(0.5, 1.0), rmin=0.8e-3, rmax=1.2e-3):
    """n grains on a square lattice in a box sized for the area fraction phi,
    none touching a neighbour or a wall, moving in random directions at
    speeds uniform in ``speed``.

    Returns ``(x, v, r, length)``, the box being ``square_box(length)``."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(rmin, rmax, n)
    length = math.sqrt(math.pi * (r ** 2).sum() / phi)
    side = int(math.ceil(math.sqrt(n)))
    pitch = length / side
    assert pitch > 2.0 * r.max(), "the lattice must not make grains overlap"
    gx, gy = np.meshgrid((np.arange(side) + 0.5) * pitch, (np.arange(side) + 0.5) * pitch)
    x = np.stack([gx.ravel(), gy.ravel()], axis=1)[:n]
    heading = rng.uniform(0.0, 2.0 * np.pi, n)
    v = np.stack([np.cos(heading), np.sin(heading)], axis=1) * rng.uniform(*speed, n)[:, None]
    return x, v, r, length


# -------------------------------------------------------------- parameters ---

def frictionless(kn, gn=0.0):
    """Contact parameters with a Hertz spring kn, a normal dashpot gn and no
    tangential force at all."""
    return [[kn, gn], [0.0, 0.0, 0.0]]


# ------------------------------------------------------------------ meshes ---

def write_mesh(path, points, lines, dim=1):
    """Write a gmsh mesh of the straight ``lines`` (pairs of indices into
    ``points``), each one line element keeping its orientation; skip the test
    when gmsh is not installed."""
    gmsh = pytest.importorskip("gmsh")
    gmsh.initialize(readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("test")
        tags = [gmsh.model.geo.addPoint(px, py, 0.0, 100.0) for px, py in points]
        for a, b in lines:
            gmsh.model.geo.addLine(tags[a], tags[b])
        gmsh.model.geo.synchronize()
        gmsh.model.mesh.generate(dim)
        gmsh.write(str(path))
    finally:
        gmsh.finalize()


def load_meta(folder):
    """A result folder's meta.npz as the file holds it, a dict of arrays
    (unchecked: ``mill.read_meta`` is the module's checked reader)."""
    with np.load(os.path.join(folder, "meta.npz")) as m:
        return {k: m[k] for k in m.files}


def load_frames(folder, meta=None):
    """Every frame of a result folder, in order: as the files hold them,
    dicts of arrays; or, given ``meta`` (``mill.read_meta``'s), each read and
    checked against it by ``mill.read_frame``."""
    import mill
    if meta is not None:
        return [mill.read_frame(path, meta) for path in mill.list_frames(folder)]
    frames = []
    for path in mill.list_frames(folder):
        with np.load(path) as f:
            frames.append({k: f[k] for k in f.files})
    return frames


def interrupt_millrun(args, folders, frames):
    """Run ``python millRun.py args`` and send it Ctrl-C (SIGINT) once every
    one of ``folders`` holds at least ``frames`` frames (60 s at most), as a
    user would.  Returns (exit status, stdout, stderr)."""
    import mill
    proc = subprocess.Popen([sys.executable, os.path.join(ROOT, "millRun.py")] + list(args),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not all(
            os.path.isdir(f) and len(mill.list_frames(f)) >= frames for f in folders):
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    return proc.returncode, stdout, stderr


# ------------------------------------------------------------------ LAMMPS ---

@pytest.fixture(scope="module")
def lammps():
    """The command that runs LAMMPS on one rank; LAMMPS is optional, so a
    test that takes this fixture is skipped without it, unless
    MILL_REQUIRE_LAMMPS=1 (CI), which makes a missing LAMMPS a failure."""
    import millRun
    try:
        return millRun.find_lammps(1)
    except millRun.RunError as err:
        if os.environ.get("MILL_REQUIRE_LAMMPS") == "1":
            pytest.fail(f"MILL_REQUIRE_LAMMPS=1 but {err}")
        pytest.skip(str(err))

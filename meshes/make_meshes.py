#!/usr/bin/env python
"""Make the boundary meshes of the mill simulator with the gmsh Python API.

Running ``python meshes/make_meshes.py`` (re)writes, next to this script:

``drum.msh``
    A plain drum: a circle of radius ``DRUM_RADIUS`` centred on the origin.
``mill.msh``
    The same drum with ``N_LIFTERS`` rectangular lifter bars, equally spaced
    along the shell and sticking inward.  The boundary is *one* closed
    polyline: shell arcs between the lifters joined to the three sides of
    each lifter (the shell under a lifter is not part of the boundary).
``box.msh``
    A square box ``[-BOX_HALF, BOX_HALF]^2``.

``python meshes/make_meshes.py mill`` (or ``drum``, ``box``, several at once)
rewrites only the named meshes.  ``--check FILE.msh ...`` only reads existing
files back and checks them.

``--shell-segment M`` and ``--lifter-segment M`` make the drum and the mill
with other segment lengths (metres), into ``--out-dir DIR`` (required with
them: the shipped meshes keep the constants below).  The check counts a
mill's lifter nodes for the lifter segment length it was made with, so
``--check`` takes ``--lifter-segment`` too.  From Python, with gmsh
initialised, ``write_meshes(folder, ["mill"], shell_segment=...,
lifter_segment=...)`` does the same (``tests/tools/study_accuracy.py`` measures
how long the mill's segments may be).

All meshes hold 1D line elements only (``generate(1)``), written as MSH 4.1
ASCII, with one physical group ``"wall"`` holding every curve.  Every boundary
is one closed loop traversed counter-clockwise (the inside of the drum or box
is on the left of each segment), and consecutive segments share their end
node: each node is used by exactly two segments.  After writing, each file is
read back with gmsh, converted into segments ``[[x1, y1], [x2, y2]]`` and
checked; a one-line summary per file is printed.

Change a dimension in the constants below and rerun the script to remake the
meshes.  Lengths are in metres.
"""

import argparse
import math
import os
import sys

import gmsh
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))

# --- dimensions (metres) ----------------------------------------------------
DRUM_RADIUS = 0.1         # inner radius of the drum shell
SHELL_SEGMENT = 2.5e-3    # target segment length along the shell
N_LIFTERS = 6             # lifter bars, equally spaced along the shell
LIFTER_HEIGHT = 12e-3     # radial height, from the shell to the top face
LIFTER_WIDTH = 10e-3      # tangential width of a lifter
LIFTER_SEGMENT = 2.5e-3   # target segment length on the lifter sides
LIFTER_PHASE = -90.0      # angle (degrees) of the first lifter's centre line
BOX_HALF = 0.05           # the box is [-BOX_HALF, BOX_HALF]^2
BOX_SEGMENT = 5e-3        # target segment length on the box sides

MESHES = ("drum", "mill", "box")
TOL = 1e-9                # geometric tolerance of the checks


class MeshError(ValueError):
    """A mesh file that is not the closed loop described above; the message
    names the file and the problem."""


def _require(ok, path, problem):
    """Raise ``MeshError("path: problem")`` unless ``ok``.  (An ``assert``
    would vanish under ``python -O`` and let a broken mesh through.)"""
    if not ok:
        raise MeshError(f"{path}: {problem}")


def n_segments(length, size):
    """Number of segments that splits ``length`` into pieces of at most ``size``."""
    return max(1, int(math.ceil(length / size - 1e-9)))


def _start(name):
    gmsh.model.add(name)
    return gmsh.model.geo


def _finish(curves, path):
    """Mesh the curves (given as ``(tag, n_segments)``) and write ``path``."""
    geo = gmsh.model.geo
    geo.addCurveLoop([tag for tag, _ in curves])   # checks that the loop closes
    geo.synchronize()
    for tag, n in curves:
        gmsh.model.mesh.setTransfiniteCurve(tag, n + 1)   # n + 1 nodes
    gmsh.model.addPhysicalGroup(1, [tag for tag, _ in curves], name="wall")
    gmsh.model.mesh.generate(1)
    gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
    gmsh.option.setNumber("Mesh.Binary", 0)
    gmsh.write(path)
    gmsh.model.remove()


def make_drum(path, shell_segment=SHELL_SEGMENT):
    """Write the plain drum: four quarter arcs of radius ``DRUM_RADIUS``, cut
    into segments of at most ``shell_segment`` (metres)."""
    geo = _start("drum")
    r = DRUM_RADIUS
    centre = geo.addPoint(0, 0, 0)   # arc centre only: gets no mesh node
    pts = [geo.addPoint(r * math.cos(a), r * math.sin(a), 0)
           for a in (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi)]
    n = n_segments(0.5 * math.pi * r, shell_segment)
    curves = [(geo.addCircleArc(pts[i], centre, pts[(i + 1) % 4]), n)
              for i in range(4)]
    _finish(curves, path)


def lifter_corners(k):
    """Corners of lifter ``k``: base and top, in counter-clockwise loop order.

    Returns ``(b1, t1, t2, b2)``: ``b1`` and ``b2`` lie on the shell, ``t1``
    and ``t2`` on the top face, at distance ``DRUM_RADIUS - LIFTER_HEIGHT``
    from the centre.  The lifter's sides are parallel to its centre line.
    """
    r, h, hw = DRUM_RADIUS, LIFTER_HEIGHT, 0.5 * LIFTER_WIDTH
    a = math.radians(LIFTER_PHASE) + 2.0 * math.pi * k / N_LIFTERS
    radial = np.array([math.cos(a), math.sin(a)])
    tangent = np.array([-math.sin(a), math.cos(a)])     # counter-clockwise
    base = math.sqrt(r * r - hw * hw)
    b1 = base * radial - hw * tangent
    b2 = base * radial + hw * tangent
    t1 = (r - h) * radial - hw * tangent
    t2 = (r - h) * radial + hw * tangent
    return b1, t1, t2, b2


def make_mill(path, shell_segment=SHELL_SEGMENT, lifter_segment=LIFTER_SEGMENT):
    """Write the drum with ``N_LIFTERS`` lifters as one closed polyline, the
    shell arcs cut into segments of at most ``shell_segment``, the lifters'
    sides and tops of at most ``lifter_segment`` (metres)."""
    if not 0 < LIFTER_WIDTH < 2 * DRUM_RADIUS * math.sin(math.pi / N_LIFTERS):
        raise ValueError("lifters are too wide for the drum")
    if not 0 < LIFTER_HEIGHT < DRUM_RADIUS:
        raise ValueError("lifter height must lie between 0 and the drum radius")
    geo = _start("mill")
    centre = geo.addPoint(0, 0, 0)
    corners = [[geo.addPoint(p[0], p[1], 0) for p in lifter_corners(k)]
               for k in range(N_LIFTERS)]
    gap = 2.0 * math.pi / N_LIFTERS - 2.0 * math.asin(0.5 * LIFTER_WIDTH / DRUM_RADIUS)
    n_arc = n_segments(gap * DRUM_RADIUS, shell_segment)
    side = math.dist(lifter_corners(0)[0], lifter_corners(0)[1])
    n_side = n_segments(side, lifter_segment)
    n_top = n_segments(LIFTER_WIDTH, lifter_segment)
    curves = []
    for k in range(N_LIFTERS):
        b1, t1, t2, b2 = corners[k]
        curves += [(geo.addLine(b1, t1), n_side),
                   (geo.addLine(t1, t2), n_top),
                   (geo.addLine(t2, b2), n_side)]
        nxt = corners[(k + 1) % N_LIFTERS][0]
        curves.append((geo.addCircleArc(b2, centre, nxt), n_arc))
    _finish(curves, path)


def make_box(path):
    """Write the square box ``[-BOX_HALF, BOX_HALF]^2``, counter-clockwise."""
    geo = _start("box")
    b = BOX_HALF
    pts = [geo.addPoint(x, y, 0) for x, y in ((-b, -b), (b, -b), (b, b), (-b, b))]
    n = n_segments(2 * b, BOX_SEGMENT)
    curves = [(geo.addLine(pts[i], pts[(i + 1) % 4]), n) for i in range(4)]
    _finish(curves, path)


def read_segments(path):
    """Read a 1D gmsh mesh and return its line elements as segments.

    Parameters
    ----------
    path : str
        An ``.msh`` file.

    Returns
    -------
    segments : ndarray, shape (nseg, 2, 2)
        ``segments[i] = [[x1, y1], [x2, y2]]``, in the order gmsh stores them.
    conn : ndarray of int, shape (nseg, 2)
        Node tags of the two ends of each segment.
    nodes : dict
        Node tag -> ``(x, y)`` for every node in the file.
    """
    gmsh.open(path)
    tags, coords, _ = gmsh.model.mesh.getNodes()
    xyz = np.asarray(coords).reshape(-1, 3)
    nodes = {int(t): xyz[i, :2] for i, t in enumerate(tags)}
    conn = []
    for etype, _, enodes in zip(*gmsh.model.mesh.getElements(dim=1)):
        name, _, _, nper = gmsh.model.mesh.getElementProperties(etype)[:4]
        _require(nper == 2, path, f"unexpected element type {name}")
        conn.append(np.asarray(enodes, dtype=np.int64).reshape(-1, 2))
    conn = np.concatenate(conn) if conn else np.zeros((0, 2), np.int64)
    segments = np.array([[nodes[a], nodes[b]] for a, b in conn]).reshape(-1, 2, 2)
    gmsh.model.remove()
    return segments, conn, nodes


def check_loop(path):
    """Check that ``path`` is one closed counter-clockwise polyline.

    Returns ``(segments, conn, nodes)`` as :func:`read_segments`; raises
    :class:`MeshError` naming the file and the problem otherwise.
    """
    segments, conn, nodes = read_segments(path)
    _require(len(segments) >= 3, path, f"only {len(segments)} segments")
    used, counts = np.unique(conn, return_counts=True)
    _require(set(used.tolist()) == set(nodes), path, "unused or missing nodes")
    _require(np.all(counts == 2), path, "a node is not shared by exactly two segments")
    # Walk the loop: each segment must start where the previous one ended,
    # and the walk must visit every segment (one loop, not several).
    start = {int(a): i for i, (a, _) in enumerate(conn)}
    _require(len(start) == len(conn), path, "segments are not consistently oriented")
    i, seen = 0, 0
    while True:
        seen += 1
        i = start[int(conn[i, 1])]
        if i == 0:
            break
    _require(seen == len(conn), path, f"{len(conn) - seen} segments outside the main loop")
    lengths = np.linalg.norm(segments[:, 1] - segments[:, 0], axis=1)
    _require(lengths.min() > 0, path, "zero-length segment")
    p, q = segments[:, 0], segments[:, 1]
    area = 0.5 * np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1])
    _require(area > 0, path, "loop is not counter-clockwise")
    return segments, conn, nodes


def check(path, lifter_segment=LIFTER_SEGMENT):
    """Read ``path`` back, check its geometry and return a summary line;
    raise :class:`MeshError` naming the file and the problem if it fails.
    A mill's lifter nodes are counted for ``lifter_segment``, the length it
    was made with."""
    segments, conn, nodes = check_loop(path)
    xy = np.array(list(nodes.values()))
    r = np.hypot(xy[:, 0], xy[:, 1])
    kind = os.path.splitext(os.path.basename(path))[0]
    if kind == "drum":
        _require(np.all(np.abs(r - DRUM_RADIUS) < TOL), path, "node off the circle")
    elif kind == "mill":
        _require(np.all(r < DRUM_RADIUS + TOL), path, "node outside the drum")
        _require(np.all(r > DRUM_RADIUS - LIFTER_HEIGHT - TOL), path,
                 "node below the lifter tops")
        inner = np.abs(r - DRUM_RADIUS) >= TOL
        # Lifter nodes are off the circle (all but the two base corners).
        n_side = n_segments(math.dist(*lifter_corners(0)[:2]), lifter_segment)
        n_top = n_segments(LIFTER_WIDTH, lifter_segment)
        expected = N_LIFTERS * (2 * n_side + n_top - 1)
        _require(inner.sum() == expected, path,
                 f"{inner.sum()} lifter nodes, expected {expected}")
        # Lifter corners are nodes.
        for k in range(N_LIFTERS):
            for c in lifter_corners(k):
                _require(np.min(np.hypot(*(xy - c).T)) < TOL, path, "lifter corner missing")
    elif kind == "box":
        _require(np.all(np.abs(xy) < BOX_HALF + TOL), path, "node outside the box")
        on_edge = np.abs(np.max(np.abs(xy), axis=1) - BOX_HALF) < TOL
        _require(np.all(on_edge), path, "node not on the box sides")
        d = segments[:, 1] - segments[:, 0]
        _require(np.all(np.min(np.abs(d), axis=1) < TOL), path, "box segment not axis-aligned")
    lengths = np.linalg.norm(segments[:, 1] - segments[:, 0], axis=1)
    return (f"{os.path.basename(path)}: {len(segments)} segments, {len(nodes)} nodes, "
            f"length min {lengths.min() * 1e3:.3f} mm max {lengths.max() * 1e3:.3f} mm, "
            f"closed loop, {os.path.getsize(path) / 1024:.1f} kB")


def _makers(shell_segment, lifter_segment):
    """Name -> function writing that mesh to a path, with these lengths."""
    return {"drum": lambda path: make_drum(path, shell_segment),
            "mill": lambda path: make_mill(path, shell_segment, lifter_segment),
            "box": make_box}


def write_meshes(folder, names=MESHES, shell_segment=SHELL_SEGMENT,
                 lifter_segment=LIFTER_SEGMENT):
    """Write the meshes ``names`` as ``folder/NAME.msh``, read each back and
    check it.  Initialise gmsh first (``main`` does).

    Returns the paths; raises :class:`MeshError` on a mesh that fails.
    """
    makers = _makers(shell_segment, lifter_segment)
    paths = []
    for name in names:
        path = os.path.join(folder, name + ".msh")
        makers[name](path)
        check(path, lifter_segment)
        paths.append(path)
    return paths


def positive_length(text):
    """A segment length in metres, for argparse."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0 < value < math.inf:
        raise argparse.ArgumentTypeError(f"need a positive length in metres, got {text!r}")
    return value


def main(argv=None):
    """Write the requested meshes (all by default), check and summarise them."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("which", nargs="*", metavar="MESH",
                        help="drum, mill or box (default: all three)")
    parser.add_argument("--check", nargs="+", metavar="FILE",
                        help="only read these .msh files back and check them")
    parser.add_argument("--shell-segment", type=positive_length, metavar="M",
                        help=f"segment length along the shell, m (default {SHELL_SEGMENT:g}; "
                             "needs --out-dir)")
    parser.add_argument("--lifter-segment", type=positive_length, metavar="M",
                        help=f"segment length on the lifters, m (default {LIFTER_SEGMENT:g}; "
                             "needs --out-dir, or checks a --check FILE made with it)")
    parser.add_argument("--out-dir", metavar="DIR",
                        help="write the meshes here instead of next to this script")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.which) - set(MESHES))
    if unknown:
        parser.error(f"unknown mesh {', '.join(unknown)}; choose from {', '.join(MESHES)}")
    custom = args.shell_segment is not None or args.lifter_segment is not None
    if custom and not args.check and args.out_dir is None:
        parser.error("--shell-segment and --lifter-segment need --out-dir: the shipped meshes "
                     "are made from the constants at the top of this script")
    shell = SHELL_SEGMENT if args.shell_segment is None else args.shell_segment
    lifter = LIFTER_SEGMENT if args.lifter_segment is None else args.lifter_segment
    makers = _makers(shell, lifter)
    folder = HERE if args.out_dir is None else args.out_dir
    gmsh.initialize(readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        if args.check:
            paths = args.check
        else:
            os.makedirs(folder, exist_ok=True)
            paths = []
            for name in args.which or MESHES:
                path = os.path.join(folder, name + ".msh")
                makers[name](path)
                paths.append(path)
        status = 0
        for path in paths:
            try:
                print(check(path, lifter))
            except MeshError as err:
                print(f"CHECK FAILED {err}", file=sys.stderr)
                status = 1
    finally:
        gmsh.finalize()
    return status


if __name__ == "__main__":
    sys.exit(main())

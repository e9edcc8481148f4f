"""Benchmark of millRun's two engines on one large drum: the built-in NumPy engine and LAMMPS.

    python tests/tools/benchmark_lammps.py          # 100,000 grains, 2000 steps, 1 and 2 ranks: ~5 min
    python tests/tools/benchmark_lammps.py --quick  # 10,000 grains, 500 steps: ~15 s
    python tests/tools/benchmark_lammps.py --grains 30000 --steps 1000 --ranks 1 2 4
    python tests/tools/benchmark_lammps.py --scene packed --frames 10   # the frames' cost, more of them
    python tests/tools/benchmark_lammps.py --keep /tmp/bench   # keep the result folders (and LAMMPS' log)

Not a test: pytest does not collect it (its name has no ``test_`` prefix and it
defines no test functions); tests/test_scripts.py runs ``--quick`` with 300
grains, 20 steps, one rank, the packed scene (seconds), where LAMMPS is installed.

The scenes
----------
Both in ``meshes/drum.msh`` (the smooth drum, a 252-gon of radius 0.1 m;
LAMMPS sees the circle through its vertices), at millRun's defaults otherwise:
Froude 0.3 (omega = 5.42 rad/s; the packed scene's drum is at rest), density
2500 kg/m^3, kn = 5e7 N/m^1.5, gn for a restitution of 0.5 at 1 m/s, kt = 2/7
of the linearised kn, gt = gn/2, mu = 0.5, seed 0, dt = t_c/30 (millRun's
default, computed once here and passed to every run as ``--dt`` so that all
runs have the same one).  The grains start at rest and the drum (if turning)
turns from t = 0.

* lattice: millRun's own start, as ``python millRun.py --mesh
  meshes/drum.msh --grains 100000 --radius 0.2e-3 0.25e-3`` makes it: grains
  on a square lattice 2.2 rmax apart (0.3 mm radii do not fit 100,000 grains
  into the drum), released from rest.  They fall together, so in the first
  thousands of steps only the lowest row reaches the wall: the window has
  almost no contacts (2 at the end of the default run, against ~3 per grain
  in a bed) and the built-in engine, whose neighbour list then hardly needs a
  rebuild (2 in the default run), does little more than integrate free
  flight.  It measures the engines' fixed
  cost per grain, not contact work.
* packed: the same drum and law with grains of one radius, 0.25 mm, on a
  hexagonal lattice of spacing 2 r (1 - 1e-4) filling the drum from the
  bottom, at least r from its segments: every grain touches its neighbours
  from the first step (about 2.9 contacts per grain) and gravity loads the
  bed.  The drum is at rest (``--omega 0``): turning at Froude 0.3 it stops
  the built-in engine at step 250 of 10,000 grains with its energy check
  ("the total energy grew by 6.25e-06 J/m (5% of the kinetic and elastic
  energy)", grain 1079, in the second layer from the wall; with --mu 0 or
  --kt 0 it does not; LAMMPS runs it).  millRun builds the scene as for a
  run of its own; only its lattice (``millRun.lattice_inside``) is replaced,
  in the child process that runs it, by this hexagonal packing, for both
  engines.

What is measured
----------------
Each run is one ``millRun.run`` in a fresh subprocess (``--one``; BLAS/OpenMP
thread variables set to 1, so LAMMPS runs 1 OpenMP thread per MPI rank):
the built-in engine, then ``--engine lammps --ranks R`` for each of
``--ranks`` (``mpirun -np R lmp``), all with the same scene, dt and number
of steps (``--time`` = steps * dt), ``--frames`` frames (2: frames 0, 1, 2)
and ``--no-stress``.

* wall s: millRun's own wall time, from its header line to its result line
  (the child timestamps millRun's output lines as they are printed; the
  figure agrees with the "millRun: S steps ... in W s" line, to more digits).
  It includes the frames: for the built-in engine, each frame's observables
  and file; for LAMMPS, starting mpirun and LAMMPS, reading the data file,
  each frame's ``write_dump`` and its conversion into a frame file.  It
  excludes building the scene and writing the LAMMPS files, before the
  header, and the summary, after the result line.
* us/grain-step = wall / (steps * grains) * 1e6, and the speed-up: the
  built-in engine's us/grain-step over the run's, per scene.
* stepping s: for the built-in engine, wall minus its frames' work (below);
  for LAMMPS, the sum of the "Loop time" of its ``run`` commands in
  log.lammps (its time stepping, neighbour lists and communication).
* not stepping %: (wall - stepping) / wall, the frames' and (for LAMMPS) the
  start's share of the wall time: for LAMMPS, launching mpirun and LAMMPS,
  read_data, each ``write_dump`` (text, %.17g: at 100,000 packed grains
  some 14 MB of atoms and 41 MB of pairs per frame) and the last frame's
  conversion.  The other frames' conversion runs in millRun while LAMMPS
  goes on with its next ``run`` (millRun reads LAMMPS' output as it comes),
  on a second core if there is one free, so it shows on the wall clock
  mostly where cores are short (as LAMMPS' loop time growing).
* frame work s: the Python time of the frames in the child
  (``Simulation.observables``, ``mill.frame_arrays``, ``mill.write_frame``,
  and for LAMMPS ``millRun.read_dump``, ``millRun.LammpsState``,
  ``check_lammps_state``), timed by wrapping those functions.

The frames' cost, measured on this 2-core machine (load 2-3 from other
work) with 100,000 packed grains, 400 steps, LAMMPS on 1 rank: 2 frames (3
dumps) took 19.4 s of wall time, 10 frames (11 dumps) 41.7 s, so some 2.8 s
of wall time per frame (~2.9 s of Python conversion each), against 0.06 s
per frame for the built-in engine (its frame files are 16 MB each, no
stress field).  With the default 2 frames in 2000 steps the frames (with
LAMMPS' start) are about 9 % of LAMMPS' wall time for the packed bed, 3-4 %
for the lattice (few contacts: small pair dumps), and under 1 % of the
built-in engine's.
* contacts: the contacts of the last frame (millRun's result line).

The machine (cores, load average before each run: the machine may be
shared), NumPy, LAMMPS and MPI versions are printed first, the table in
Markdown, ready for the README, then LAMMPS' warnings if it gave any.
"""

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

# Thread pools pinned to one thread (mill does no linear algebra; LAMMPS
# then runs one OpenMP thread per rank), here and in the children.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                    "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "BLIS_NUM_THREADS")
os.environ.update({name: "1" for name in THREAD_VARIABLES})

import numpy as np  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))  # tests/tools/..
sys.path[:0] = [ROOT, HERE]  # mill, and the benchmark's helpers, from any folder

import benchmark as mill_benchmark  # noqa: E402  (tests/tools/benchmark.py: machine lines, tables)

MESH = os.path.join(ROOT, "meshes", "drum.msh")

# -------------------------------------------------------------- the scenes ---
SCENES = {
    # millRun's lattice, released from rest (0.3 mm radii do not fit 100,000).
    "lattice": dict(radius=(0.2e-3, 0.25e-3), packed=False, options=[]),
    # one radius on a hexagonal packing, touching from the first step; the
    # drum at rest (turning, it trips the built-in engine's energy check)
    "packed": dict(radius=(0.25e-3, 0.25e-3), packed=True, options=["--omega", "0"]),
}
SQUEEZE = 1e-4           # hexagonal spacing 2 r (1 - SQUEEZE): neighbours overlap by 2e-4 r
WALL_CLEARANCE = 1.001   # packing points at least this many r from the segments
DEFAULT_GRAINS, DEFAULT_STEPS = 100_000, 2000
QUICK_GRAINS, QUICK_STEPS = 10_000, 500

LOOP_TIME = re.compile(r"^Loop time of (\S+) on (\d+) procs for (\d+) steps")
RESULT_LINE = re.compile(r"^millRun: (\d+) steps (?:on LAMMPS )?in (\S+) s \((\S+) us per "
                         r"grain-step.*?, (\d+) contacts, largest overlap (\S+)% of a radius")


class BenchmarkError(Exception):
    """A run that failed, reported without a traceback."""


def packed_lattice(ends, n, rmax, mesh):
    """The packed scene's start, in place of ``millRun.lattice_inside``: n
    points of a hexagonal lattice of spacing 2 rmax (1 - SQUEEZE) inside the
    boundary, at least WALL_CLEARANCE rmax from its segments, the lowest
    first (``millRun.lowest_clear_points``)."""
    import millRun
    if n == 0:
        return np.zeros((0, 2))
    pts = ends.reshape(-1, 2)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    a = 2.0 * rmax * (1.0 - SQUEEZE)
    h = a * np.sqrt(3.0) / 2.0
    rows = []
    for k, y in enumerate(np.arange(lo[1] + rmax, hi[1], h)):
        xs = np.arange(lo[0] + rmax + (0.5 * a if k % 2 else 0.0), hi[0], a)
        rows.append(np.stack([xs, np.full(len(xs), y)], axis=1))
    points, room = millRun.lowest_clear_points(np.concatenate(rows), ends, n,
                                               WALL_CLEARANCE * rmax)
    if room < n:
        raise millRun.RunError(f"{n} grains of radius {rmax} m do not fit in a hexagonal "
                               f"packing inside {mesh} (room for {room})")
    return points


def millrun_argv(scene, grains, dt, steps, frames, out, engine, ranks):
    rmin, rmax = SCENES[scene]["radius"]
    argv = ["--mesh", MESH, "--grains", str(grains), "--radius", repr(rmin), repr(rmax),
            "--time", repr(steps * dt), "--frames", str(frames), "--no-stress", "--quiet",
            "--out", out, "--dt", repr(dt)] + SCENES[scene]["options"]
    if engine == "lammps":
        argv += ["--engine", "lammps", "--ranks", str(ranks)]
    return argv


def scene_dt(scene):
    """millRun's default time step of a scene (it depends on the radii, not
    on the number of grains)."""
    import millRun
    rmin, rmax = SCENES[scene]["radius"]
    args = millRun.parse_args(["--mesh", MESH, "--grains", "1", "--radius", repr(rmin),
                               repr(rmax), "--no-stress"] + SCENES[scene]["options"])
    if SCENES[scene]["packed"]:
        millRun.lattice_inside = packed_lattice
    scene, _ = millRun.build_scene(args)
    return float(scene.dt)


# ----------------------------------------------------------- one run (child) ---

class LineClock:
    """sys.stdout for millRun: keeps its lines, each with the perf_counter
    of the moment it was printed."""

    def __init__(self):
        self.lines, self._part = [], ""

    def write(self, text):
        now = time.perf_counter()
        self._part += text
        *done, self._part = self._part.split("\n")
        self.lines += [(now, line) for line in done]
        return len(text)

    def flush(self):
        pass


def timed(function, cost):
    """``function``, adding its time to cost[0] on every call."""
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            cost[0] += time.perf_counter() - start
    return wrapper


def run_one(spec):
    """Run one engine on one scene in this process (``--one``): a dict of
    the measurements."""
    import mill
    import millRun
    if SCENES[spec["scene"]]["packed"]:
        millRun.lattice_inside = packed_lattice
    frames = [0.0]
    mill.frame_arrays = timed(mill.frame_arrays, frames)
    mill.write_frame = timed(mill.write_frame, frames)
    mill.Simulation.observables = timed(mill.Simulation.observables, frames)
    millRun.read_dump = timed(millRun.read_dump, frames)
    millRun.check_lammps_state = timed(millRun.check_lammps_state, frames)
    base = millRun.LammpsState

    class TimedState(base):
        __init__ = timed(base.__init__, frames)
        observables = timed(base.observables, frames)
    millRun.LammpsState = TimedState

    args = millRun.parse_args(millrun_argv(spec["scene"], spec["grains"], spec["dt"],
                                           spec["steps"], spec["frames"], spec["out"],
                                           spec["engine"], spec["ranks"]))
    clock, stdout = LineClock(), sys.stdout
    sys.stdout = clock
    try:
        status = millRun.run(args)
    except millRun.RunError as err:
        status, error = 2, str(err)
    else:
        error = None
    finally:
        sys.stdout = stdout
    text = [line for _, line in clock.lines]
    if error is not None or status != 0:
        return dict(error=error or f"millRun.run returned {status}", output=text[-20:])
    header = next(t for t, line in clock.lines if re.match(r"millRun: \d+ grains in", line))
    end, match = next((t, RESULT_LINE.match(line)) for t, line in clock.lines
                      if RESULT_LINE.match(line))
    steps = int(match.group(1))
    result = dict(steps=steps, wall=end - header, millrun_wall=float(match.group(2)),
                  millrun_us=float(match.group(3)), contacts=int(match.group(4)),
                  overlap=float(match.group(5)), frames=frames[0],
                  result_line=next(line for line in text if RESULT_LINE.match(line)))
    if spec["engine"] == "lammps":
        log = os.path.join(spec["out"], millRun.LAMMPS_FOLDER, "log.lammps")
        loops, warnings, version = [], [], ""
        with open(log) as fh:
            for line in fh:
                if line.startswith("LAMMPS (") and not version:
                    version = line.strip()
                m = LOOP_TIME.match(line)
                if m:
                    loops.append((float(m.group(1)), int(m.group(3))))
                if "WARNING" in line or "Lost atoms" in line:
                    warnings.append(line.strip())
        result.update(loop=sum(t for t, _ in loops), loop_steps=sum(s for _, s in loops),
                      warnings=warnings, lammps=version)
    return result


# ----------------------------------------------------------- the benchmark ---

def child(spec):
    """``run_one`` in a fresh interpreter; its result dict."""
    env = dict(os.environ, **{name: "1" for name in THREAD_VARIABLES})
    proc = subprocess.run([sys.executable, os.path.abspath(__file__), "--one", json.dumps(spec)],
                          cwd=ROOT, env=env, capture_output=True, text=True)
    lines = proc.stdout.strip().splitlines()
    if proc.returncode != 0 or not lines:
        raise BenchmarkError(f"the run {spec['scene']} {spec['engine']} {spec['ranks']} failed "
                             f"(status {proc.returncode}):\n{proc.stdout[-3000:]}"
                             f"{proc.stderr[-3000:]}")
    result = json.loads(lines[-1])
    if "error" in result:
        raise BenchmarkError(f"the run {spec['scene']} {spec['engine']} {spec['ranks']}: "
                             f"{result['error']}\n" + "\n".join(result["output"]))
    result["stderr"] = proc.stderr
    return result


def machine_lines():
    """tests/tools/benchmark.py's lines on the machine and software, and the MPI."""
    lines = mill_benchmark.machine_lines()
    mpich = os.path.join(os.path.dirname(sys.executable), "mpichversion")
    if os.access(mpich, os.X_OK):
        out = subprocess.run([mpich], capture_output=True, text=True).stdout.split("\n")
        if out and out[0].strip():
            lines.append(" ".join(out[0].replace("MPICH Version:", "MPICH").split()))
    return lines


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--grains", type=int, default=None,
                        help=f"grains (default {DEFAULT_GRAINS:,}; --quick {QUICK_GRAINS:,})")
    parser.add_argument("--steps", type=int, default=None,
                        help=f"steps of every run (default {DEFAULT_STEPS}; --quick "
                             f"{QUICK_STEPS})")
    parser.add_argument("--ranks", type=int, nargs="+", default=[1, 2],
                        help="MPI ranks of the LAMMPS runs, one run each (default: 1 2)")
    parser.add_argument("--scene", nargs="+", choices=sorted(SCENES),
                        default=["lattice", "packed"], help="scenes (default: both)")
    parser.add_argument("--frames", type=int, default=2,
                        help="millRun --frames of every run (default 2: frames 0, 1, 2)")
    parser.add_argument("--no-builtin", action="store_true",
                        help="LAMMPS runs only (no speed-up column)")
    parser.add_argument("--quick", action="store_true",
                        help=f"{QUICK_GRAINS:,} grains and {QUICK_STEPS} steps: under a minute")
    parser.add_argument("--keep", metavar="DIR",
                        help="write the runs' folders into DIR and keep them (default: a "
                             "temporary folder, removed)")
    parser.add_argument("--one", metavar="JSON", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.grains is None:
        args.grains = QUICK_GRAINS if args.quick else DEFAULT_GRAINS
    if args.steps is None:
        args.steps = QUICK_STEPS if args.quick else DEFAULT_STEPS
    if args.grains < 1 or args.steps < args.frames or args.frames < 1 or min(args.ranks) < 1:
        parser.error("need --grains >= 1, --frames >= 1, --steps >= --frames, --ranks >= 1")
    return args


def benchmark(args, folder):
    began = time.perf_counter()
    for line in machine_lines():
        print(line)
    runs = ([("mill", 1)] if not args.no_builtin else []) + [("lammps", r) for r in args.ranks]
    rows, warnings, versions = [], [], set()
    for scene in args.scene:
        dt = scene_dt(scene)
        rmin, rmax = SCENES[scene]["radius"]
        print(f"\nscene {scene}: {args.grains} grains, radii {rmin * 1e3:g}-{rmax * 1e3:g} mm, "
              f"dt = {dt:.4g} s, {args.steps} steps ({args.steps * dt * 1e3:.3g} ms), "
              f"{args.frames} frames", flush=True)
        reference = None
        for engine, ranks in runs:
            out = os.path.join(folder, f"{scene}_{engine}{ranks if engine == 'lammps' else ''}")
            load = os.getloadavg()[0]
            start = time.perf_counter()
            result = child(dict(scene=scene, grains=args.grains, dt=dt, steps=args.steps,
                                frames=args.frames, out=out, engine=engine, ranks=ranks))
            elapsed = time.perf_counter() - start
            if result["steps"] != args.steps:
                raise BenchmarkError(f"{scene} {engine}: millRun ran {result['steps']} steps, "
                                     f"not {args.steps}")
            us = 1e6 * result["wall"] / (result["steps"] * args.grains)
            if engine == "mill":
                reference = us
                stepping = result["wall"] - result["frames"]
            else:
                versions.add(result["lammps"])
                stepping = result["loop"]
                if result["loop_steps"] != args.steps:
                    raise BenchmarkError(f"{scene} LAMMPS {ranks}: its log has "
                                         f"{result['loop_steps']} steps, not {args.steps}")
                warnings += [f"{scene}, {ranks} rank(s): {w}" for w in result["warnings"]]
            outside = 100.0 * (result["wall"] - stepping) / result["wall"]
            print(f"  {engine:6} ranks {ranks}: {result['result_line'][len('millRun: '):]}"
                  f"  [process {elapsed:.1f} s]", flush=True)
            rows.append([scene, "built-in" if engine == "mill" else "LAMMPS",
                         "-" if engine == "mill" else ranks, result["steps"],
                         f"{result['contacts']:,}", f"{result['wall']:.2f}", f"{us:.3f}",
                         f"{reference / us:.2f}" if reference else "-",
                         f"{stepping:.2f}", f"{outside:.1f}", f"{result['frames']:.2f}",
                         f"{load:.2f}"])
            if not args.keep:
                subprocess.run(["rm", "-rf", out], check=False)
    print(f"\n{args.grains:,} grains, {args.steps} steps, {args.frames} frames; "
          + ", ".join(sorted(versions)))
    print()
    headers = ["scene", "engine", "ranks", "steps", "contacts", "wall s", "µs/grain-step",
               "speed-up", "stepping s", "not stepping %", "frame work s", "load"]
    print(mill_benchmark.markdown_table(headers, rows, text_columns=2))
    if warnings:
        print("\nLAMMPS warnings:")
        for w in warnings:
            print("  " + w)
    print(f"\nbenchmark took {time.perf_counter() - began:.0f} s")


def main(argv=None):
    args = parse_args(argv)
    if args.one:
        print(json.dumps(run_one(json.loads(args.one))))
        return 0
    try:
        if args.keep:
            os.makedirs(args.keep, exist_ok=True)
            benchmark(args, os.path.abspath(args.keep))
        else:
            with tempfile.TemporaryDirectory(prefix="mill-bench-lammps-") as folder:
                benchmark(args, folder)
    except BenchmarkError as err:
        print(f"benchmark_lammps: error: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

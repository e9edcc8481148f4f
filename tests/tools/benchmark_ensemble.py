"""Benchmark of ``mill.Ensemble`` (K scenes stepped in one Simulation) and of millRun's sweeps.

    python tests/tools/benchmark_ensemble.py                  # part "ensemble": K = 1-16, 2000 steps, 3 repeats: ~1 min
    python tests/tools/benchmark_ensemble.py --steps 500 --repeats 1   # a quick try
    python tests/tools/benchmark_ensemble.py --quick          # a check of the code in seconds
    python tests/tools/benchmark_ensemble.py --scenes 1 8 --repeats 5
    python tests/tools/benchmark_ensemble.py --seeds          # + ensembles of different seeds: ~2 min
    python tests/tools/benchmark_ensemble.py --laws --scenes 8 --repeats 7   # own laws and dt against shared
    python tests/tools/benchmark_ensemble.py --profile 8      # cProfile of an ensemble of 8's --steps steps
    python tests/tools/benchmark_ensemble.py --profile lone   # the same for the lone Simulation
    python tests/tools/benchmark_ensemble.py --profile seeds8 # the same for seeds 0-7
    python tests/tools/benchmark_ensemble.py --sweeps --baseline /tmp/base2f   # + part "sweeps": ~30 min
    python tests/tools/benchmark_ensemble.py --sweeps --quick # both parts, runs of 0.2 s: a check of the code
    python tests/tools/benchmark_ensemble.py --no-ensemble --sweeps --time 1 --keep /tmp/sweeps

Not a test: pytest does not collect it (its name has no ``test_`` prefix and it
defines no test functions; tests/test_scripts.py runs ``--quick --seeds``).
Run it from any folder; it imports this tree's ``mill.py`` and ``millRun.py``
(the tree above ``tests/tools``).

The scene
---------
millRun's default scene, ``millRun.build_scene(millRun.parse_args([]))``: the
lifter mill ``meshes/mill.msh`` (six lifters, segments turned every step),
269 grains at 25 % fill, the default speed, law and time step.  Its grains
start at rest on millRun's lattice; a lone ``mill.Simulation`` steps them
``--settle`` steps (12,000 by default, about 0.2 s: the charge has fallen and
the lifters carry it), and that state (positions, velocities, spins,
tangential history, forces, and the time and step: the mill's walls turn
with time, so a copy must start at the same time) is every timed run's start.

Part "ensemble"
---------------
* Variants: the lone ``mill.Simulation.from_scene`` and ``mill.Ensemble`` of
  K copies of the settled state for each K of ``--scenes`` (1, 2, 4, 8, 16:
  K = 1 both ways, so that the Ensemble's own overhead shows).
* ``--seeds`` adds, for each K > 1, an Ensemble of K different scenes: seeds
  0 to K-1 of the default scene (``millRun.py --seed k``; 269 grains and one
  dt for every seed), settled ``--settle`` steps together in one Ensemble.
  Copies are an ensemble's best case: their grains move alike, so the one
  neighbour list of the ensemble (rebuilt when any grain of any scene has
  moved too far) is rebuilt as often as a lone scene's.  Different scenes
  rebuild it whenever the first of them needs it, as ``--repeats`` and a
  sweep do.
* ``--laws`` adds, for each K > 1, the Ensemble of seeds 0 to K-1 each with
  its own contact law and time step (seed k: kn, kt times 1 + 0.05 k, gn
  times 1 + 0.1 k, mu 0.5 + 0.05 k, dt times 1 - 0.03 k): what each scene's
  own settings cost against the same seeds sharing theirs (the goal: at
  most 3 % per grain-step at 8 scenes).  Seeds, not copies, on both sides:
  different scenes change their wall contacts at different steps, which
  costs an ensemble more than copies do whatever their laws.  Different
  laws also move the grains differently (other contacts, rebuilds), which
  is not the settings' cost; so ``--laws`` also times the seeds sharing
  their law with every setting read per contact and per grain as if it
  varied ("per-scene path": ``mill._shared_value`` made to find no shared
  number while the Ensemble is built): the same trajectories, to the bit,
  through the per-scene machinery, whose cost is then the difference.
* Each timed run builds its Simulation or Ensemble anew from the settled
  state (untimed: the construction builds the neighbour list) and times one
  ``step(--steps)`` (``time.perf_counter``).  Every repeat retraces the same
  trajectory (the runs are deterministic).
* One untimed round of a few steps per variant warms the process up first;
  then ``--repeats`` rounds, each timing every variant once, in forward order
  in even rounds and backward in odd ones, so that a drift of the machine's
  load hits every variant alike.  The tables give the medians.
* Figures: wall time of the ``--steps`` steps, microseconds per step and per
  grain-step (time / (steps * K * 269)), the speed-up per grain-step against
  the lone Simulation, neighbour-list builds during the steps, and whether
  every scene of the ensemble ended where the lone run ended, to the bit
  (the Ensemble's design promise: each scene moves as it does alone).
* The goal, printed beside: 8 scenes at most 0.25 us per grain-step where
  the lone scene costs 0.66, i.e. a ratio lone / 8 scenes of at least 2.64;
  the ratio is what carries over to another machine, so it is the figure
  judged.
* Memory: the peak resident memory of an ensemble of 16 (goal: under 300
  MB), measured in a fresh subprocess (``--one-memory 16``) that loads the
  settled state from a file, so that the figure is that ensemble's own
  process: the interpreter, NumPy, mill and the ensemble's ``--steps`` steps.
  The peak is ``VmHWM`` of ``/proc/self/status``, the high-water mark of the
  process's own address space, because Linux's ``ru_maxrss`` carries the
  parent's high-water mark across fork and exec (Python spawns with vfork)
  and would give the larger of this process's peak and the child's
  (``ru_maxrss`` where there is no ``/proc``).  The child also reports the
  peak before it built the ensemble (the floor of interpreter, NumPy and
  mill), and the tracemalloc peak of one more, traced, construction and
  ``--steps`` steps: the ensemble's arrays and every temporary.  The lone
  Simulation is measured the same way for comparison (``--one-memory lone``).

Part "sweeps" (``--sweeps``)
----------------------------
Real ``millRun.py`` commands, each a subprocess with ``--quiet`` writing into
a temporary folder (``--keep DIR``: into DIR, kept), timed from start to exit
(Python's start-up and imports included: a user pays them too).

a. The README's sweep of 7 speeds, ``--froude 0.03 0.1 0.3 0.5 0.8 1.2 2``,
   all of equal length ``--time`` (2 s; the README gives them ``--turns 3``,
   but equal lengths make the sweep the same work in both trees):
   ``python millRun.py --froude ... --time 2 --jobs 1 --out TMP --quiet`` in
   this tree, the same with ``--jobs 2``, and the same with ``--jobs 1`` in
   the baseline tree ``--baseline DIR`` (e.g. ``git worktree add /tmp/base2f
   2f42507``: its own ``DIR/millRun.py`` and ``mill.py``, run with DIR as the
   working folder).  Ratios baseline / this, goals: --jobs 1 at least 2.5x,
   --jobs 2 at least 4x.  Without ``--baseline`` the baseline row is skipped
   (with a note).
b. ``python millRun.py --repeats 8 --time 2 --out TMP --quiet`` (millRun's
   default ``--jobs``) in this tree against 8 runs one after another, ``python
   millRun.py --seed k --time 2 --out TMPk --quiet`` for k = 0-7; goal: at
   least 2.5x.  (``--time 2`` is millRun's default length, given so that
   ``--time``/``--quick`` shorten both sides alike.)

A command whose millRun stops with argparse's "unrecognized arguments" error
(a tree without that option, e.g. ``--repeats`` before it is written) is
skipped with a printed note, and so is the comparison it belongs to; any
other failure stops the benchmark with millRun's output.

``--quick``: a check of the code in seconds, not a measurement: in part
"ensemble" 300 settling steps, ensembles of 1 and 2 scenes, 100 steps and 1
repeat; runs of 0.2 s in part "sweeps" (options given override these).

The machine (processor, cores, NumPy and Python versions, load average, the
mill.py sha1) is printed first, the tables in Markdown.
"""

import argparse
import contextlib
import cProfile
import dataclasses
import json
import os
import pstats
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc

# Thread pools of BLAS/OpenMP libraries pinned to one thread, here and in
# every child (the machine has few cores and mill does no linear algebra).
# Set before NumPy is imported.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                    "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "BLIS_NUM_THREADS")
os.environ.update({name: "1" for name in THREAD_VARIABLES})

import numpy as np  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))  # tests/tools/..
sys.path[:0] = [ROOT, HERE]  # mill and millRun, and benchmark.py's helpers, from any folder

import benchmark as mill_benchmark  # noqa: E402  (machine lines, Markdown tables)
import mill  # noqa: E402
import millRun  # noqa: E402

# ------------------------------------------------------- part "ensemble" ---
SCENE_COUNTS = (1, 2, 4, 8, 16)  # K, the scenes of each ensemble
SETTLE_STEPS = 12_000            # lone steps from millRun's lattice to the flowing state
WARMUP_STEPS = 50                # untimed steps per variant before the timed rounds
MEMORY_SCENES = 16               # the ensemble of copies whose peak memory is measured
MEMORY_GOAL_MB = 300.0
GOAL_SCENES = 8                  # the goal: 8 scenes at GOAL_US where the lone scene costs GOAL_LONE_US
GOAL_US = 0.25
GOAL_LONE_US = 0.66
GOAL_RATIO = GOAL_LONE_US / GOAL_US  # 2.64
PROFILE_LINES = 25

# --------------------------------------------------------- part "sweeps" ---
README_FROUDE = ("0.03", "0.1", "0.3", "0.5", "0.8", "1.2", "2")  # the README's sweep
SWEEP_TIME = 2.0        # s, every run's length (millRun's default --time)
QUICK_TIME = 0.2        # s, with --quick
REPEAT_RUNS = 8         # --repeats 8 against 8 separate seeds
GOAL_SWEEP_JOBS1 = 2.5  # baseline --jobs 1 / this --jobs 1
GOAL_SWEEP_JOBS2 = 4.0  # baseline --jobs 1 / this --jobs 2
GOAL_REPEATS = 2.5      # 8 separate runs / --repeats 8
BASELINE_COMMIT = "2f42507"
UNRECOGNISED = "unrecognized arguments"  # argparse's spelling, in millRun's error line

QUICK = dict(steps=100, repeats=1, time=QUICK_TIME, settle=300, scenes=[1, 2])
DEFAULTS = dict(steps=2000, repeats=3, time=SWEEP_TIME, settle=SETTLE_STEPS,
                scenes=list(SCENE_COUNTS))


class BenchmarkError(Exception):
    """A problem reported to the user without a traceback."""


# ----------------------------------------------------------------- scene ---

def default_scene():
    """millRun's default scene and its start (grains at rest on its lattice)."""
    return millRun.build_scene(millRun.parse_args([]))


def settled_state(scene, start, steps):
    """The state after ``steps`` lone steps from ``start``: the flowing
    charge every timed run starts from, its time and step the run's own."""
    sim = mill.Simulation.from_scene(scene, start)
    sim.step(steps)
    # (copies: the history's columns are views of the Simulation's contacts)
    return mill.State(sim.x.copy(), sim.v.copy(), sim.w.copy(), sim.view().time, sim.steps,
                      tuple(np.array(column) for column in sim.history()),
                      (sim.force.copy(), sim.torque.copy()))


def copied(state):
    """A deep copy of ``state``'s arrays, so that no run can change the start
    of the next (a Simulation may keep and update the arrays it was given)."""
    def arrays(parts):  # (None: no history, or forces to compute)
        return None if parts is None else tuple(np.array(part) for part in parts)
    return mill.State(state.x.copy(), state.v.copy(), state.w.copy(), state.time, state.step,
                      arrays(state.history), arrays(state.forces), state.dissipated_energy)


def save_state(path, state):
    kind, i, j, displacement = state.history
    np.savez(path, x=state.x, v=state.v, w=state.w, time=state.time, step=state.step,
             kind=kind, i=i, j=j, displacement=displacement, force=state.forces[0],
             torque=state.forces[1])


def load_state(path):
    with np.load(path) as f:
        return mill.State(f["x"], f["v"], f["w"], float(f["time"]), int(f["step"]),
                          (f["kind"], f["i"], f["j"], f["displacement"]),
                          (f["force"], f["torque"]))


# -------------------------------------------------------- part "ensemble" ---

@dataclasses.dataclass(frozen=True)
class Variant:
    """One timed run's kind: the lone Simulation ("lone"), an Ensemble of
    ``scenes`` copies of the settled state ("copies"), of the settled states
    of seeds 0 to scenes - 1 ("seeds"), or of those seeds each with its own
    law and time step ("laws")."""
    kind: str
    scenes: int = 1

    @property
    def label(self):
        return {"lone": "Simulation", "copies": "Ensemble of copies",
                "laws": f"Ensemble of seeds 0-{self.scenes - 1}, own laws and dt",
                "arrays": f"Ensemble of seeds 0-{self.scenes - 1}, per-scene path",
                "seeds": f"Ensemble of seeds 0-{self.scenes - 1}"}[self.kind]

    @property
    def text(self):
        """As the options write it: lone, K (copies) or seedsK."""
        return {"lone": "lone", "copies": str(self.scenes), "laws": f"laws{self.scenes}",
                "arrays": f"arrays{self.scenes}",
                "seeds": f"seeds{self.scenes}"}[self.kind]


LONE = Variant("lone")
MEMORY_VARIANT = Variant("copies", MEMORY_SCENES)


class Starts:
    """The start states of the timed runs: the default scene's settled state
    and (``--seeds``) the settled states of seeds 0, 1, ..."""

    def __init__(self, scene, state, seed_scenes=(), seed_states=()):
        self.scene, self.state = scene, state
        self.seed_scenes, self.seed_states = list(seed_scenes), list(seed_states)
        self.grains = len(scene.radius)

    def scenes_and_states(self, variant):
        if variant.kind == "laws":
            scenes, states = self.scenes_and_states(Variant("seeds", variant.scenes))
            return [own_law(scene, k) for k, scene in enumerate(scenes)], states
        if variant.kind in ("seeds", "arrays"):
            if variant.scenes > len(self.seed_scenes):
                raise BenchmarkError(f"only {len(self.seed_scenes)} seeds settled, "
                                     f"{variant.scenes} asked for")
            return (self.seed_scenes[:variant.scenes],
                    [copied(s) for s in self.seed_states[:variant.scenes]])
        return [self.scene] * variant.scenes, [copied(self.state) for _ in range(variant.scenes)]

    def build(self, variant):
        """A fresh Simulation or Ensemble of ``variant``, from copies of its
        start states."""
        scenes, states = self.scenes_and_states(variant)
        if variant.kind == "lone":
            return mill.Simulation.from_scene(scenes[0], states[0])
        if variant.kind == "arrays":
            with per_scene_path():
                return mill.Ensemble(scenes, states)
        return mill.Ensemble(scenes, states)


@contextlib.contextmanager
def per_scene_path():
    """Build Simulations that read every numeric setting per contact and per
    grain (``mill.ContactColumns``, ``SceneIndex.at_grains``), as if each
    scene had its own, even where the scenes share them."""
    shared = mill._shared_value
    mill._shared_value = lambda values: None if values.dtype.kind == "f" else shared(values)
    try:
        yield
    finally:
        mill._shared_value = shared


def own_law(scene, k):
    """Seed k's scene of ``--laws``: its own contact law and time step."""
    kn, gn, kt, gt, _ = scene.param
    param = np.array([kn * (1 + 0.05 * k), gn * (1 + 0.1 * k), kt * (1 + 0.05 * k), gt,
                      0.5 + 0.05 * k])
    return scene._replace(param=param, dt=float(scene.dt) * (1 - 0.03 * k))


def settled_seed_states(count, steps):
    """Scenes of seeds 0 to count - 1 (millRun's default otherwise) and their
    states after ``steps`` steps from millRun's start, settled together in one
    Ensemble (each scene moves as it would alone: the same dt for all seeds,
    as their radii span the same range)."""
    scenes, starts = zip(*(millRun.build_scene(millRun.parse_args(["--seed", str(seed)]))
                           for seed in range(count)))
    ensemble = mill.Ensemble(list(scenes), list(starts))
    advance(ensemble, steps)
    states = []
    for key in ensemble.keys:
        m = ensemble.view(key)  # (its arrays are copies, numbered as the scene alone)
        c = m.contact
        states.append(mill.State(m.x, m.v, m.w, m.time, m.steps,
                                 (c.kind, c.i, c.j, c.displacement), (m.force, m.torque)))
    return list(scenes), states


def advance(stepper, steps):
    """Step a Simulation or an Ensemble; an ensemble's scene that left
    (unstable) would make its timing meaningless, so it is an error."""
    failed = stepper.step(steps)
    if failed:
        raise BenchmarkError(f"scenes left the ensemble as unstable: {failed}")


def positions(stepper, variant):
    """(K, n, 2): every scene's grain positions (an Ensemble's Simulation
    holds the scenes' grains one scene after another)."""
    sim = stepper if variant.kind == "lone" else stepper.sim
    return sim.x.reshape(variant.scenes, -1, 2)


def time_run(starts, variant, steps):
    """One timed ``step(steps)`` of a fresh ``variant``: (seconds, the
    neighbour-list builds during the steps, the end positions (K, n, 2))."""
    stepper = starts.build(variant)
    built = stepper.rebuilds
    start = time.perf_counter()
    advance(stepper, steps)
    seconds = time.perf_counter() - start
    return seconds, stepper.rebuilds - built, positions(stepper, variant).copy()


def measure_ensembles(starts, variants, steps, repeats):
    """Time every variant ``repeats`` times in interleaved rounds (see the
    module docstring).  Returns {variant: dict(seconds=[...], rebuilds,
    end=(K, n, 2) positions)}."""
    for variant in variants:  # warm-up: first calls, caches, allocator
        advance(starts.build(variant), min(WARMUP_STEPS, steps))
    results = {variant: dict(seconds=[]) for variant in variants}
    for round_number in range(repeats):
        # Alternate the order so that a linear drift of the load cancels out.
        order = variants if round_number % 2 == 0 else variants[::-1]
        for variant in order:
            seconds, rebuilds, end = time_run(starts, variant, steps)
            results[variant]["seconds"].append(seconds)
            results[variant].update(rebuilds=rebuilds, end=end)
    return results


def us_per_grain_step(result, variant, grains, steps):
    return statistics.median(result["seconds"]) / (steps * variant.scenes * grains) * 1e6


def ensemble_rows(results, grains, steps):
    """Rows of the ensemble table, and the lone median us/grain-step."""
    lone_us = us_per_grain_step(results[LONE], LONE, grains, steps) if LONE in results else None
    lone_end = results[LONE]["end"][0] if LONE in results else None
    rows = []
    for variant, r in results.items():
        k = variant.scenes
        seconds = statistics.median(r["seconds"])
        us = us_per_grain_step(r, variant, grains, steps)
        # Copies must end where the lone run ends, to the bit; seeds are other scenes.
        same = "-" if lone_end is None or variant.kind in ("seeds", "laws", "arrays") else (
            "yes" if all(np.array_equal(x, lone_end) for x in r["end"]) else "NO")
        rows.append([variant.label, k, f"{k * grains:,}", f"{seconds:.3f}",
                     f"{seconds / steps * 1e6:,.0f}", f"{us:.3f}",
                     f"{lone_us / us:.2f}x" if lone_us else "-", r["rebuilds"], same])
    return rows, lone_us


def goal_line(results, grains, steps, lone_us):
    """The goal 8 scenes <= 0.25 us where the lone scene costs 0.66, and the
    measured ratio (of the copies)."""
    goal = (f"goal: {GOAL_SCENES} scenes at most {GOAL_US} us per grain-step where the lone "
            f"scene costs {GOAL_LONE_US}, a ratio of at least {GOAL_RATIO:.2f}x")
    variant = Variant("copies", GOAL_SCENES)
    if variant not in results or lone_us is None:
        return goal + f" (not measured: --scenes needs {GOAL_SCENES})"
    us = us_per_grain_step(results[variant], variant, grains, steps)
    ratio = lone_us / us
    return (goal + f"; measured: lone {lone_us:.3f} us, {GOAL_SCENES} scenes {us:.3f} us, "
            f"ratio {ratio:.2f}x: {'met' if ratio >= GOAL_RATIO else 'NOT met'} "
            f"(on this machine the goal's ratio means {lone_us / GOAL_RATIO:.3f} us for "
            f"{GOAL_SCENES} scenes)")


def laws_lines(results, grains, steps):
    """The cost of each scene's own law and time step, per grain-step: the
    per-scene path against the seeds' shared one (the same trajectories: the
    machinery's cost; goal at most 3 % at 8 scenes), and the seeds with
    their own laws against them (the machinery and the other dynamics),
    with whether the per-scene path ended where the shared one did."""
    lines = []
    for variant in results:
        seeds = Variant("seeds", variant.scenes)
        if variant.kind not in ("arrays", "laws") or seeds not in results:
            continue
        own, shared = (us_per_grain_step(results[v], v, grains, steps) for v in (variant, seeds))
        if variant.kind == "arrays":
            same = np.array_equal(results[variant]["end"], results[seeds]["end"])
            lines.append(f"per-scene settings, {variant.scenes} scenes: {own:.3f} us per "
                         f"grain-step against {shared:.3f} shared, {own / shared - 1:+.1%} "
                         f"(goal at 8 scenes: at most +3 %); the same trajectories to the bit: "
                         f"{'yes' if same else 'NO'}")
        else:
            lines.append(f"own laws and time steps, {variant.scenes} scenes: {own:.3f} us per "
                         f"grain-step against {shared:.3f} shared, {own / shared - 1:+.1%} (the "
                         f"settings and the other motion their laws give the grains)")
    return lines


# ------------------------------------------------------------------ memory ---

def peak_rss_mb():
    """This process's own peak resident memory, MB: VmHWM (its address
    space's high-water mark, fresh after exec), else ru_maxrss (which, on
    Linux, also holds the parent's peak)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 2 ** 10  # kB
    except OSError:
        pass
    return mill_benchmark.peak_rss_mb()


def one_memory(variant, state_path, steps):
    """The memory figures of ``variant`` (lone or copies; ``--one-memory``,
    in a fresh process)."""
    if variant.kind == "seeds":
        raise BenchmarkError("--one-memory measures the lone run or copies, not seeds")
    starts = Starts(default_scene()[0], load_state(state_path))
    before = peak_rss_mb()
    stepper = starts.build(variant)
    advance(stepper, steps)
    peak = peak_rss_mb()
    del stepper
    tracemalloc.start()
    advance(starts.build(variant), steps)
    traced = tracemalloc.get_traced_memory()[1] / 2 ** 20
    tracemalloc.stop()
    return dict(before_mb=before, peak_mb=peak, traced_mb=traced, mill_sha1=mill_benchmark.MILL_SHA1)


def child_env():
    return dict(os.environ, **{name: "1" for name in THREAD_VARIABLES})


def run_memory_child(variant, state_path, steps):
    """``--one-memory variant`` in a fresh subprocess; its JSON result."""
    fd, json_out = tempfile.mkstemp(suffix=".json", prefix="mill-bench-ensemble-")
    os.close(fd)
    try:
        command = [sys.executable, os.path.abspath(__file__), "--one-memory", variant.text,
                   "--state", state_path, "--steps", str(steps), "--json-out", json_out]
        done = subprocess.run(command, env=child_env(), stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
        if done.returncode != 0:
            raise BenchmarkError(f"the memory subprocess ({variant.text}) failed with exit status "
                                 f"{done.returncode}:\n{done.stdout.rstrip()}")
        with open(json_out) as f:
            return json.load(f)
    finally:
        os.unlink(json_out)


def memory_table(figures, grains):
    rows = []
    for variant, f in figures.items():
        k = variant.scenes
        goal = (f"under {MEMORY_GOAL_MB:.0f} MB: {'met' if f['peak_mb'] < MEMORY_GOAL_MB else 'NOT met'}"
                if variant == MEMORY_VARIANT else "-")
        rows.append([variant.label, k, f"{k * grains:,}", f"{f['before_mb']:.0f}",
                     f"{f['peak_mb']:.0f}", f"{f['traced_mb']:.1f}", goal])
    return mill_benchmark.markdown_table(
        ["run", "scenes", "grains", "peak RSS before it (MB)", "peak RSS (MB)",
         "tracemalloc peak (MB)", "goal"], rows, text_columns=1)


def run_ensemble_part(args):
    """Part "ensemble": settle, memory subprocesses, the timed rounds, tables."""
    scene, start = default_scene()
    grains = len(scene.radius)
    t0 = time.perf_counter()
    state = settled_state(scene, start, args.settle)
    print(f"settled: {args.settle:,} lone steps of the default scene ({grains} grains, "
          f"dt = {scene.dt:.3e} s, t = {state.time:.3f} s) in {time.perf_counter() - t0:.1f} s; "
          f"{args.steps:,} steps per timed run, median of {args.repeats}\n", flush=True)
    # Memory first: the children run while this process is at its smallest.
    fd, state_path = tempfile.mkstemp(suffix=".npz", prefix="mill-bench-ensemble-")
    os.close(fd)
    try:
        save_state(state_path, state)
        memory = {variant: run_memory_child(variant, state_path, args.steps)
                  for variant in (LONE, MEMORY_VARIANT)}
    finally:
        os.unlink(state_path)
    starts = Starts(scene, state)
    variants = [LONE] + [Variant("copies", k) for k in args.scenes]
    if args.seeds or args.laws:
        seeded = [k for k in args.scenes if k > 1]
        t0 = time.perf_counter()
        starts = Starts(scene, state, *settled_seed_states(max(seeded, default=1), args.settle))
        print(f"settled: seeds 0-{max(seeded, default=1) - 1}, {args.settle:,} steps in one "
              f"Ensemble, in {time.perf_counter() - t0:.1f} s\n", flush=True)
        variants += [Variant("seeds", k) for k in seeded]
    if args.laws:
        variants += [Variant(kind, k) for k in seeded for kind in ("arrays", "laws")]
    results = measure_ensembles(starts, variants, args.steps, args.repeats)
    rows, lone_us = ensemble_rows(results, grains, args.steps)
    print(f"### Ensembles of the default scene ({args.steps:,} steps, median of "
          f"{args.repeats})\n")
    print(mill_benchmark.markdown_table(
        ["run", "scenes", "grains", f"wall time of {args.steps} steps (s)", "µs per step",
         "µs per grain-step", "speed-up per grain-step", "rebuilds", "same as lone"],
        rows, text_columns=1))
    print("\n" + goal_line(results, grains, args.steps, lone_us))
    for line in laws_lines(results, grains, args.steps):
        print(line)
    print(f"\n### Peak memory (a fresh process each, {args.steps:,} steps)\n")
    print(memory_table(memory, grains))
    shas = {f["mill_sha1"] for f in memory.values()} - {mill_benchmark.MILL_SHA1}
    if shas:
        print(f"\nnote: mill.py changed during the benchmark (the memory children ran sha1 "
              f"{', '.join(sorted(shas))}, this process {mill_benchmark.MILL_SHA1})")
    print(flush=True)


def run_profile(args):
    """cProfile of one variant's ``--steps`` steps from the settled state."""
    scene, start = default_scene()
    variant = args.profile
    starts = Starts(scene, settled_state(scene, start, args.settle),
                    *(settled_seed_states(variant.scenes, args.settle)
                      if variant.kind == "seeds" else ()))
    stepper = starts.build(variant)
    advance(stepper, min(WARMUP_STEPS, args.steps))
    profiler = cProfile.Profile()
    profiler.enable()
    advance(stepper, args.steps)
    profiler.disable()
    print(f"cProfile of {args.steps} steps of the {variant.label} ({variant.scenes} "
          f"scene(s); top {PROFILE_LINES} by tottime):")
    pstats.Stats(profiler, stream=sys.stdout).sort_stats("tottime").print_stats(PROFILE_LINES)


# ---------------------------------------------------------- part "sweeps" ---

class Skipped(Exception):
    """A millRun command that its tree does not know (an unrecognised option)."""


def run_millrun(tree, words):
    """Run ``python TREE/millRun.py WORDS`` with TREE as the working folder;
    its wall time, s.  Raises ``Skipped`` when its argparse does not know an
    option, ``BenchmarkError`` on any other failure."""
    command = [sys.executable, os.path.join(tree, "millRun.py"), *words]
    start = time.perf_counter()
    done = subprocess.run(command, cwd=tree, env=child_env(), stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        error = done.stderr.strip().splitlines()
        if done.returncode == 2 and any(UNRECOGNISED in line for line in error):
            raise Skipped(f"{tree}/millRun.py: " + next(line for line in error
                                                        if UNRECOGNISED in line))
        raise BenchmarkError(f"{' '.join(command)} (in {tree}) failed with exit status "
                             f"{done.returncode}:\n{done.stdout.rstrip()}\n{done.stderr.rstrip()}")
    return seconds


def shown(words):
    return "millRun.py " + " ".join(words)


def tree_commit(tree):
    """The short git commit of ``tree``'s HEAD, or '?'."""
    try:
        done = subprocess.run(["git", "-C", tree, "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "?"
    return done.stdout.strip() or "?"


def ratio_cell(numerator, denominator, goal):
    if numerator is None or denominator is None:
        return ["-", f"≥ {goal}x", "skipped"]
    ratio = numerator / denominator
    return [f"{ratio:.2f}x", f"≥ {goal}x", "met" if ratio >= goal else "NOT met"]


def run_sweeps(args, folder):
    """Part "sweeps" with result folders under ``folder``."""
    length = ["--time", f"{args.time:g}"]
    sweep = ["--froude", *README_FROUDE, *length]
    notes, timed = [], {}  # timed: label -> seconds, or None when skipped

    def timed_run(label, tree, words):
        print(f"running ({label}): {shown(words)}", flush=True)
        try:
            timed[label] = run_millrun(tree, words)
            print(f"  {timed[label]:.1f} s", flush=True)
        except Skipped as skip:
            timed[label] = None
            notes.append(f"skipped {label}: {skip}")
            print(f"  {notes[-1]}", flush=True)
        return timed[label]

    def out(name):
        return ["--out", os.path.join(folder, name), "--quiet"]

    # a. the README's sweep in both trees
    timed_run("this, --jobs 1", ROOT, sweep + ["--jobs", "1"] + out("sweep_jobs1"))
    if args.baseline:
        commit = tree_commit(args.baseline)
        if not commit.startswith(BASELINE_COMMIT):
            notes.append(f"note: the baseline tree {args.baseline} is at commit {commit}, "
                         f"not {BASELINE_COMMIT}")
        timed_run("baseline, --jobs 1", args.baseline,
                  sweep + ["--jobs", "1"] + out("sweep_baseline_jobs1"))
    else:
        timed["baseline, --jobs 1"] = None
        notes.append("skipped baseline, --jobs 1: no --baseline DIR (e.g. git worktree add "
                     f"/tmp/base2f {BASELINE_COMMIT})")
    timed_run("this, --jobs 2", ROOT, sweep + ["--jobs", "2"] + out("sweep_jobs2"))

    # b. --repeats 8 against 8 separate seeds, one after another
    repeats = timed_run(f"--repeats {REPEAT_RUNS}", ROOT,
                        ["--repeats", str(REPEAT_RUNS), *length] + out("repeats"))
    if repeats is None:
        timed["separate runs"] = None
        notes.append(f"skipped the {REPEAT_RUNS} separate runs: nothing to compare them with")
    else:
        total = 0.0
        for seed in range(REPEAT_RUNS):
            seconds = timed_run(f"seed {seed}", ROOT,
                                ["--seed", str(seed), *length] + out(f"seed{seed}"))
            if seconds is None:
                total = None
                break
            total += seconds
        timed["separate runs"] = total

    def cell(label):
        return "skipped" if timed.get(label) is None else f"{timed[label]:.1f}"

    base = timed["baseline, --jobs 1"]
    speeds = " ".join(README_FROUDE)
    print(f"\n### The README's sweep (Froude {speeds}, --time {args.time:g} each)\n")
    baseline_tree = f"baseline {args.baseline}" if args.baseline else "baseline (none)"
    print(mill_benchmark.markdown_table(
        ["tree", "command", "wall time (s)", "baseline / this", "goal", ""],
        [["this", shown(sweep + ["--jobs", "1", "--out", "TMP", "--quiet"]),
          cell("this, --jobs 1"), *ratio_cell(base, timed["this, --jobs 1"], GOAL_SWEEP_JOBS1)],
         ["this", shown(sweep + ["--jobs", "2", "--out", "TMP", "--quiet"]),
          cell("this, --jobs 2"), *ratio_cell(base, timed["this, --jobs 2"], GOAL_SWEEP_JOBS2)],
         [baseline_tree, shown(sweep + ["--jobs", "1", "--out", "TMP", "--quiet"]),
          cell("baseline, --jobs 1"), "(reference)", "-", ""]], text_columns=2))
    print(f"\n### {REPEAT_RUNS} starts of the default scene (--time {args.time:g})\n")
    print(mill_benchmark.markdown_table(
        ["runs", "wall time (s)", "separate / --repeats", "goal", ""],
        [[shown(["--repeats", str(REPEAT_RUNS), *length, "--out", "TMP", "--quiet"]),
          cell(f"--repeats {REPEAT_RUNS}"),
          *ratio_cell(timed["separate runs"], timed[f"--repeats {REPEAT_RUNS}"], GOAL_REPEATS)],
         [f"{REPEAT_RUNS} x " + shown(["--seed", "k", *length, "--out", "TMPk", "--quiet"])
          + " one after another", cell("separate runs"), "(reference)", "-", ""]],
        text_columns=1))
    if notes:
        print("\n" + "\n".join(notes))
    print(flush=True)


def run_sweeps_part(args):
    if args.keep:
        os.makedirs(args.keep, exist_ok=True)
        run_sweeps(args, args.keep)
    else:
        with tempfile.TemporaryDirectory(prefix="mill-bench-sweeps-") as folder:
            run_sweeps(args, folder)


# --------------------------------------------------------------- options ---

def scene_variant(text):
    """A ``Variant`` from ``lone``, a scene count K >= 1 (copies), ``seedsK``
    or ``lawsK``."""
    if text == "lone":
        return LONE
    for kind in ("seeds", "laws"):
        if text.startswith(kind):
            return Variant(kind, mill_benchmark.positive_int(text[len(kind):]))
    return Variant("copies", mill_benchmark.positive_int(text))


def positive_float(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {value}")
    return value


def parse_args(argv=None):
    p = argparse.ArgumentParser(
        description="Time mill.Ensemble (K copies of millRun's default scene in one "
                    "Simulation) against the lone Simulation, and (--sweeps) millRun's "
                    "sweeps and repeats as subprocesses.",
        epilog="Defaults: scenes 1 2 4 8 16, 2000 steps, 3 repeats, runs of 2 s in the "
               "sweeps.  --quick: settle 300 steps, scenes 1 2, 100 steps, 1 repeat, runs "
               "of 0.2 s (options given override these).")
    p.add_argument("--quick", action="store_true",
                   help="a check of the code in seconds (both parts), not a measurement")
    p.add_argument("--scenes", type=mill_benchmark.positive_int, nargs="+",
                   metavar="K", help="scene counts of the ensembles")
    p.add_argument("--steps", type=mill_benchmark.positive_int, help="steps per timed run")
    p.add_argument("--repeats", type=mill_benchmark.positive_int,
                   help="timed runs per variant (median)")
    p.add_argument("--settle", type=mill_benchmark.positive_int,
                   help="lone steps from millRun's start to the timed runs' start")
    p.add_argument("--no-ensemble", action="store_true", help="skip part \"ensemble\"")
    p.add_argument("--seeds", action="store_true",
                   help="also time ensembles of K different scenes (seeds 0 to K-1, "
                        "settled together) for each K > 1 of --scenes")
    p.add_argument("--laws", action="store_true",
                   help="also time ensembles of seeds 0 to K-1 each with its own contact "
                        "law and time step, for each K > 1 of --scenes (and the seeds "
                        "sharing theirs)")
    p.add_argument("--profile", type=scene_variant, metavar="K|seedsK|lone",
                   help="only profile --steps steps of an ensemble of K copies (of seeds "
                        "0 to K-1, or the lone Simulation): cProfile, top "
                        f"{PROFILE_LINES} by tottime")
    p.add_argument("--sweeps", action="store_true",
                   help="also part \"sweeps\": millRun.py commands as subprocesses (minutes)")
    p.add_argument("--time", type=positive_float,
                   help="simulated time of every run of the sweeps, s")
    p.add_argument("--baseline", metavar="DIR",
                   help=f"the baseline tree of the sweeps (e.g. a git worktree of "
                        f"{BASELINE_COMMIT}): DIR/millRun.py, run in DIR")
    p.add_argument("--keep", metavar="DIR",
                   help="write the sweeps' result folders into DIR (kept) instead of a "
                        "temporary folder")
    # Internal: one memory measurement in a fresh process, result as JSON.
    p.add_argument("--one-memory", type=scene_variant, help=argparse.SUPPRESS)
    p.add_argument("--state", help=argparse.SUPPRESS)
    p.add_argument("--json-out", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    for name, value in (QUICK if args.quick else DEFAULTS).items():
        if getattr(args, name) is None:
            setattr(args, name, value)
    args.scenes = sorted(set(args.scenes))
    if args.one_memory is not None and not (args.state and args.json_out):
        p.error("--one-memory needs --state and --json-out")
    if args.baseline:
        args.baseline = os.path.abspath(os.path.expanduser(args.baseline))
        if not os.path.isfile(os.path.join(args.baseline, "millRun.py")):
            p.error(f"--baseline: no millRun.py in {args.baseline}")
    if args.keep:
        args.keep = os.path.abspath(os.path.expanduser(args.keep))
    if args.no_ensemble and not args.sweeps and args.profile is None:
        p.error("--no-ensemble without --sweeps leaves nothing to do")
    return args


def main(argv=None):
    args = parse_args(argv)
    try:
        if args.one_memory is not None:
            figures = one_memory(args.one_memory, args.state, args.steps)
            with open(args.json_out, "w") as f:
                json.dump(figures, f)
            return 0
        print("\n".join(mill_benchmark.machine_lines()) + "\n", flush=True)
        if args.profile is not None:
            run_profile(args)
            return 0
        if not args.no_ensemble:
            run_ensemble_part(args)
        if args.sweeps:
            run_sweeps_part(args)
    except BenchmarkError as err:
        print(f"benchmark_ensemble.py: error: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Benchmark of mill's fast path (``Simulation``) and of the brief's list loop.

    python tests/tools/benchmark.py                     # N = 250, 1,000, 4,000, 16,000 + features
    python tests/tools/benchmark.py --quick             # N = 500, 1,000, 200 steps: < 1 minute
    python tests/tools/benchmark.py --sizes 1000 4000 --repeats 1 --list-steps 50
    python tests/tools/benchmark.py --profile 4000      # cProfile of the fast path's timed steps
    python tests/tools/benchmark.py --mill /tmp/base    # the same, with another tree's mill.py
    python tests/tools/benchmark.py --record-floor      # CPython's floor for the list records

Not a test: pytest does not collect it (its name has no ``test_`` prefix and it
defines no test functions).

The scene
---------
N grains, radii uniform in 0.8-1.2 mm, density 2500 kg/m^3, in the smooth
drum: a circle polygon built here (counter-clockwise segments about one mean
diameter long, no gmsh) whose radius R grows with N so that the grains cover
35 % of its area, R = sqrt(total grain area / 0.35 / pi).  The drum turns at
Froude number omega^2 R / g = 0.1.  Contact law: Hertz kn = 1e8 N/m^1.5 (per
metre of depth), gn for a restitution of 0.5 at 1 m/s between two mean
grains (``mill.dashpot_for_restitution``), kt = 2/7 of the normal stiffness
linearised at that impact, gt = gn/2, mu = 0.5.  Time step t_c/25, t_c the
Hertz contact time (``mill.hertz_contact_time``) of the lightest pair at
v = sqrt(2 g R) + omega R.

The settled bed
---------------
The grains start at rest on a hexagonal lattice (spacing 2.05 rmax) filling
the bottom of the drum, at least 1.05 rmax inside its wall; the drum at rest
lets them settle (steps of t_c/10: only the end state matters) until their
kinetic energy is below 1 % of m g r per grain, then a new Simulation
from that state turns the drum (``rotate_boundary=False``: a smooth drum need
not move its segments) for a warm-up.  The state after the warm-up (positions,
velocities, spins, tangential history, forces) is cached per N in a ``.npz``
(default ``~/.cache/mill-bench``; ``--cache DIR``; ``--no-cache`` settles anew
and overwrites).  The file name carries a hash of every scene parameter, the
time step included, so a change of the scene or of ``mill.hertz_contact_time``
settles a new bed instead of reusing a stale one.

What is measured
----------------
Each N is settled (or loaded) in a subprocess and measured in a fresh one
(``--one N``, single-threaded BLAS/OpenMP variables set), starting every
repeat from the same cached state.  The main process holds no grains, so the
peak RSS a child inherits from it (Linux keeps the high-water mark across
exec) stays below the child's own.

* contacts: the mean number of contacts per step, in an untimed pass of the
  same steps stepped one ``sim.step(1)`` at a time (the run is deterministic,
  so it retraces the timed trajectory); the pass also warms the process up.
* fast path: wall time of ``sim.step(steps)`` (``time.perf_counter``), median
  of ``--repeats``, as microseconds per grain-step = time / (steps * N) * 1e6;
  neighbour-list rebuilds per 1000 steps (``sim.rebuilds``, the constructor's
  build not counted); the process's peak resident memory (``ru_maxrss``: the
  whole process, interpreter and NumPy included) read right after the timed
  runs.
* tracemalloc peak: one more, untimed ``sim.step(steps)`` under
  ``tracemalloc`` (tracing slows allocation down): the peak of the Python and
  NumPy memory allocated from the Simulation's construction to the last step,
  its arrays and every temporary.
* list loop: ``mill.step_lists`` (``detect_contacts`` + ``solve_contacts`` on
  contact records) for ``--list-steps`` steps from the same state (positions,
  velocities, spins, forces, and records carrying the tangential history),
  with the fixed segments given the velocity of ``mill.set_angular_velocity``;
  median
  of ``--repeats``, microseconds per grain-step.  Its final positions are
  checked against the fast path's after as many steps (they agree to
  round-off).
* default scene: ``millRun.py``'s default scene (``meshes/mill.msh``, the
  lifter mill with its default grains and time step, segments turned every
  step), built with ``millRun.build_scene(millRun.parse_args([]))`` and
  ``mill.Simulation.from_scene``, spun up from rest in the child for
  ``SCENE_SPINUP`` steps (a few seconds, so not cached), then ``--steps``
  fast-path steps timed (median of ``--repeats``) and ``SCENE_LIST_STEPS``
  steps of ``sim.step(k, brief_api=True)``, the list loop of
  ``millRun.py --brief-api``; ``--no-scene`` skips it.
* features (``--features-n``, 4,000 by default): the fast path with
  everything as above, with mu = 0, with kt = 0, with ``rotate_boundary=True``
  (segments rotated every step, as a lifter mill needs), with the drum at
  rest, with rolling resistance (rolling_friction = 0.1) and with the
  collision events recorded (``collisions=True``); the variants'
  repeats are interleaved so that a change of the machine's load hits them
  alike.

The machine (processor, cores, NumPy and Python versions, load average) is
printed first, the tables in Markdown, ready for the README.

Another mill.py
---------------
``--mill PATH`` (a folder holding ``mill.py``, or the file) runs everything
with that ``mill.py`` instead of this tree's, in this process and in every
child (and that folder's ``millRun.py`` for the default scene, when it has
one), so that a before/after pair is two runs of the same benchmark, e.g.
``--mill /tmp/base`` for an archive of main.  The settled beds are shared:
their cache key holds the scene's numbers, not the module's version.  The
mill.py sha1 printed with each table says which module ran.  The other
tree must be 3f156f8 or newer (it reads ``mill.contact_records``,
``mill.contact_arrays`` and ``millRun.build_scene``'s (Scene, State)); an
older one is measured by the benchmark of its day (``git show
38e5320:tests/benchmark.py``, which made .readme/speed.md's table).

The record floor
----------------
``--record-floor`` measures, on ``FLOOR_RECORDS`` synthetic records shaped
as the N = 4,000 bed's, the least CPython work per record that the brief's
list API implies (prepared Python values and NumPy views, C-level
iteration: map, zip, fromiter), next to mill's own functions on the same
records, in ns per record (median of ``--repeats``, at least 5, in one
process): building ``[kind, [i, j], [dn, dt], normal, force]``, one NumPy
view per record, the garbage collector's scan of the new lists, reading
the numbers back, writing ``rec[2][1] = d; rec[4] = f`` and freeing them.
"""

import argparse
import cProfile
import dataclasses
import gc
import hashlib
import importlib.util
import itertools
import json
import math
import operator
import os
import platform
import pstats
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
import zipfile

# Thread pools of BLAS/OpenMP libraries, pinned to one thread for repeatable
# timings (mill does no linear algebra, so this is a precaution).  Set before
# NumPy is imported, here and in the subprocesses' environment.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                    "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "BLIS_NUM_THREADS")
os.environ.update({name: "1" for name in THREAD_VARIABLES})

import numpy as np  # noqa: E402

# the project root, tests/tools/..
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, ROOT)
import mill  # noqa: E402


def _sha1(path):
    with open(path, "rb") as source:
        return hashlib.sha1(source.read()).hexdigest()[:10]


# The mill.py this process runs (other work may be editing the file).
MILL_SHA1 = _sha1(mill.__file__)
MILL_TREE = ROOT  # the folder of that mill.py (``--mill``), and of millRun.py


def use_mill(path):
    """Run with the mill.py at ``path`` (a folder holding it, or the file)
    instead of this tree's: it replaces the module ``mill`` here and in
    ``sys.modules``, so that millRun imports it too (``--mill``)."""
    global mill, MILL_SHA1, MILL_TREE
    path = os.path.abspath(os.path.expanduser(path))
    if os.path.isdir(path):
        path = os.path.join(path, "mill.py")
    if not os.path.isfile(path):
        raise BenchmarkError(f"--mill: no mill.py at {path}")
    spec = importlib.util.spec_from_file_location("mill", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["mill"] = module
    spec.loader.exec_module(module)
    mill, MILL_SHA1, MILL_TREE = module, _sha1(path), os.path.dirname(path)

# -------------------------------------------------------------- the scene ---
RADIUS_RANGE = (0.8e-3, 1.2e-3)   # m, uniform
DENSITY = 2500.0                  # kg/m^3
FILL = 0.35                       # grain area / drum area
FROUDE = 0.1                      # omega^2 R / g
GRAVITY = 9.81                    # m/s^2, along -y
KN = 1e8                          # Hertz stiffness, N/m^1.5 per metre of depth
MU = 0.5                          # Coulomb friction
RESTITUTION = 0.5                 # normal restitution at REFERENCE_SPEED
REFERENCE_SPEED = 1.0             # m/s, impact speed of the gn and kt choices
DT_FRACTION = 1.0 / 25.0          # dt = DT_FRACTION * t_c
SEGMENT_LENGTH = 1.0              # drum segment length, in mean diameters
LATTICE_SPACING = 2.05            # hexagonal lattice spacing, in rmax
WALL_CLEARANCE = 1.05             # lattice points this far inside the wall, in rmax
SEED = 20240601                   # radii

# ---------------------------------------------------- settling and warm-up ---
# The settle's impacts are slower than the turning drum's, and only its end
# state matters: it takes steps of t_c/10, 2.5 times the benchmark's.
SETTLE_DT_FRACTION = 1.0 / 10.0
SETTLE_CHUNK = 250                # steps between kinetic-energy checks
SETTLE_MAX_STEPS = 100_000
# Settled: kinetic energy per grain below this fraction of m g r (mean grain),
# i.e. a mean speed of about 14 mm/s.
SETTLE_TOLERANCE = 1e-2
WARMUP_STEPS = 500
CACHE_FORMAT = 2
DEFAULT_CACHE = os.path.join(os.path.expanduser("~"), ".cache", "mill-bench")

# The list loop and the fast path do the same arithmetic: their positions
# differ by round-off only (relative to the mean radius).
ROUND_OFF = 1e-8

DEFAULT_SIZES = (250, 1000, 4000, 16000)
QUICK = dict(sizes=(500, 1000), steps=200, repeats=1, list_steps=20, features_n=1000)
DEFAULTS = dict(sizes=DEFAULT_SIZES, steps=2000, repeats=3, list_steps=100, features_n=4000)
# The default millRun scene: steps from rest before the timing (the grains
# fall from their lattice and the lifters start to carry them), and list-loop
# steps per timed run.
SCENE_SPINUP = 3000
SCENE_LIST_STEPS = 200
QUICK_SCENE = dict(spinup=300, list_steps=20)
# --record-floor: records as many as the N = 4,000 bed's contacts, a tenth of
# them with a wall.
FLOOR_RECORDS = 6500
FLOOR_GRAINS = 4000

# Fast-path variants of the features table: label -> Scene.simulation keywords.
FEATURES = {
    "everything (mu = 0.5, kt > 0, omega > 0, fixed segments)": {},
    "mu = 0 (frictionless)": dict(mu=0.0),
    "kt = 0 (no tangential spring)": dict(kt=0.0),
    "rotate_boundary=True (segments rotated each step)": dict(rotate_boundary=True),
    "drum at rest (omega_wall = 0)": dict(omega=0.0),
    "rolling resistance (rolling_friction = 0.1)": dict(rolling_friction=0.1),
    "collision events recorded (collisions=True)": dict(collisions=True),
}


class BenchmarkError(Exception):
    """A problem reported to the user without a traceback."""


# ----------------------------------------------------------------- scene ---

@dataclasses.dataclass(frozen=True)
class State:
    """A state of the grains from which Simulations start.

    ``history`` is ``Simulation.history()`` (kind, i, j, tangential
    displacement); ``forces`` the forces (n, 2) and torques (n,) of the state.
    """

    x: np.ndarray
    v: np.ndarray
    w: np.ndarray
    history: tuple = None
    forces: tuple = None

    @classmethod
    def at_rest(cls, x):
        """Grains at ``x`` with no velocity, spin or contact history."""
        return cls(x, np.zeros_like(x), np.zeros(len(x)))

    @classmethod
    def of(cls, sim):
        """A copy of the state of ``sim``."""
        return cls(sim.x.copy(), sim.v.copy(), sim.w.copy(),
                   tuple(a.copy() for a in sim.history()), (sim.force.copy(), sim.torque.copy()))

    def arrays(self):
        """The state as a dict of arrays (for ``np.savez``)."""
        kind, a, b, disp = self.history
        return dict(x=self.x, v=self.v, w=self.w, hist_kind=kind, hist_i=a, hist_j=b,
                    hist_dt=disp, force=self.forces[0], torque=self.forces[1])

    @classmethod
    def from_arrays(cls, data, n):
        """The inverse of ``arrays``, checking the grain count."""
        state = cls(data["x"], data["v"], data["w"],
                    tuple(data[k] for k in ("hist_kind", "hist_i", "hist_j", "hist_dt")),
                    (data["force"], data["torque"]))
        if state.x.shape != (n, 2) or state.forces[0].shape != (n, 2):
            raise ValueError(f"holds {len(state.x)} grains, not {n}")
        return state


@dataclasses.dataclass(frozen=True)
class Scene:
    """The benchmark's drum and grains for one N (see the module docstring)."""

    n: int
    r: np.ndarray          # (n,) radii, m
    drum_radius: float     # m, circumradius of the polygon
    ends: np.ndarray       # (nseg, 2, 2) segment ends, counter-clockwise
    omega: float           # rad/s, the turning drum
    param: tuple           # (kn, gn, kt, gt, mu)
    dt: float              # s
    contact_time: float    # s

    @classmethod
    def build(cls, n, seed=SEED):
        """The scene of ``n`` grains."""
        rmin, rmax = RADIUS_RANGE
        r = np.random.default_rng(seed).uniform(rmin, rmax, n)
        grain_area = math.pi * float(np.sum(r ** 2))
        drum_radius = math.sqrt(grain_area / FILL / math.pi)
        omega = math.sqrt(FROUDE * GRAVITY / drum_radius)
        m_eff_mean = 0.5 * DENSITY * np.pi * (0.5 * (rmin + rmax)) ** 2  # two mean grains
        m_eff_min = 0.5 * DENSITY * np.pi * rmin ** 2                    # two smallest
        gn = mill.dashpot_for_restitution(RESTITUTION, KN, m_eff_mean, REFERENCE_SPEED)
        overlap = mill.hertz_max_overlap(KN, m_eff_mean, REFERENCE_SPEED)
        kt = 2.0 / 7.0 * 1.5 * KN * math.sqrt(overlap)
        impact = math.sqrt(2.0 * GRAVITY * drum_radius) + omega * drum_radius
        contact_time = mill.hertz_contact_time(KN, m_eff_min, impact)
        return cls(n, r, drum_radius, drum_polygon(drum_radius, SEGMENT_LENGTH * (rmin + rmax)),
                   omega, (KN, gn, kt, 0.5 * gn, MU), DT_FRACTION * contact_time, contact_time)

    @property
    def nseg(self):
        return len(self.ends)

    def segments(self, omega=0.0):
        """The drum as the brief's segment records, with the velocity of a
        rotation at ``omega`` (``mill.set_angular_velocity``)."""
        s = [[[e[0].copy(), e[1].copy()], [0.0, 0.0]] for e in self.ends]
        mill.set_angular_velocity(s, omega)
        return s

    def list_param(self, mu=None, kt=None):
        """``[[kn, gn], [kt, gt, mu]]``, with ``mu`` or ``kt`` replaced."""
        kn, gn, kt0, gt, mu0 = self.param
        return [[kn, gn], [kt0 if kt is None else kt, gt, mu0 if mu is None else mu]]

    def simulation(self, state, omega=None, rotate_boundary=False, mu=None, kt=None,
                   rolling_friction=None, collisions=False):
        """A ``mill.Simulation`` of this scene from ``state``; ``omega`` (the
        scene's by default), ``rotate_boundary``, ``mu``, ``kt`` and
        ``rolling_friction``, ``collisions`` select a variant.  The clock starts at 0, so a
        rotated boundary starts where the fixed one is."""
        param = self.list_param(mu, kt)
        if rolling_friction is not None:
            param = mill.ContactLaw.from_param(param, rolling_friction=rolling_friction)
        return mill.Simulation(
            state.x, state.v, state.w, self.r, DENSITY, self.segments(), param,
            self.dt, gravity=(0.0, -GRAVITY),
            omega_wall=self.omega if omega is None else omega,
            rotate_boundary=rotate_boundary, history=state.history, forces=state.forces,
            **(dict(collisions=True) if collisions else {}))

    def key(self, warmup):
        """Every number the settled bed depends on, as a short hash."""
        record = dict(format=CACHE_FORMAT, n=self.n, radius_sum=float(self.r.sum()),
                      drum_radius=self.drum_radius, nseg=self.nseg, omega=self.omega,
                      param=list(self.param), dt=self.dt, density=DENSITY, gravity=GRAVITY,
                      lattice=LATTICE_SPACING, clearance=WALL_CLEARANCE,
                      settle_dt=SETTLE_DT_FRACTION, tolerance=SETTLE_TOLERANCE, warmup=warmup)
        text = json.dumps(record, sort_keys=True).encode()
        return hashlib.sha1(text).hexdigest()[:12]


def drum_polygon(radius, segment_length):
    """A regular polygon inscribed in the circle of ``radius``, segments of
    about ``segment_length``, counter-clockwise: ends (nseg, 2, 2)."""
    nseg = max(16, int(math.ceil(2.0 * math.pi * radius / segment_length)))
    angle = 2.0 * np.pi * np.arange(nseg + 1) / nseg
    vertex = radius * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    return np.stack([vertex[:-1], vertex[1:]], axis=1)


def hexagonal_fill(n, radius, spacing):
    """The ``n`` lowest points of a hexagonal lattice inside a disk.

    Parameters
    ----------
    n : number of points.
    radius : radius of the disk about the origin the points lie in, m (the
        drum's inner radius less the grains' clearance).
    spacing : distance between neighbouring points, m.

    Returns
    -------
    (n, 2) points, rows of the lattice from the bottom of the disk up.
    """
    dy = spacing * math.sqrt(3.0) / 2.0
    rows = np.arange(int(2.0 * radius / dy) + 1)
    y = -radius + dy * rows
    columns = np.arange(-int(radius / spacing) - 1, int(radius / spacing) + 2)
    x = spacing * (columns[None, :] + 0.5 * (rows[:, None] % 2))
    points = np.stack(np.broadcast_arrays(x, y[:, None]), axis=-1).reshape(-1, 2)
    points = points[np.hypot(points[:, 0], points[:, 1]) <= radius]
    if len(points) < n:
        raise BenchmarkError(f"a hexagonal lattice of spacing {spacing:.3g} m holds only "
                             f"{len(points)} of {n} points within {radius:.4g} m")
    order = np.lexsort((points[:, 0], points[:, 1]))
    return points[order[:n]]


# ------------------------------------------------------------ settled bed ---

def settle(scene, warmup):
    """Settle the scene's grains in the drum at rest (steps of
    SETTLE_DT_FRACTION * t_c), then turn it for ``warmup`` steps of the
    scene's dt.

    Returns
    -------
    state : State after the warm-up.
    info : dict of the settle's steps, step and seconds, and the warm-up's.
    """
    rmax = RADIUS_RANGE[1]
    apothem = scene.drum_radius * math.cos(math.pi / scene.nseg)
    x = hexagonal_fill(scene.n, apothem - WALL_CLEARANCE * rmax, LATTICE_SPACING * rmax)
    start = time.perf_counter()
    at_rest = dataclasses.replace(scene, dt=SETTLE_DT_FRACTION * scene.contact_time)
    sim = at_rest.simulation(State.at_rest(x), omega=0.0)
    r_mean = float(scene.r.mean())
    threshold = SETTLE_TOLERANCE * scene.n * DENSITY * np.pi * r_mean ** 2 * GRAVITY * r_mean
    energy = math.inf
    while sim.steps < SETTLE_MAX_STEPS:
        sim.step(SETTLE_CHUNK)
        energy = sim.kinetic_energy() + sim.rotational_energy()
        if energy < threshold:
            break
    else:
        raise BenchmarkError(f"N = {scene.n}: the bed did not settle in {SETTLE_MAX_STEPS} "
                             f"steps (kinetic energy {energy:.3g} J/m, wanted < "
                             f"{threshold:.3g})")
    settle_seconds = time.perf_counter() - start
    start = time.perf_counter()
    turning = scene.simulation(State.of(sim))
    turning.step(warmup)
    info = dict(settle_steps=sim.steps, settle_dt=at_rest.dt, settle_seconds=settle_seconds,
                settle_energy=energy, warmup_steps=warmup,
                warmup_seconds=time.perf_counter() - start)
    return State.of(turning), info


def cache_path(cache_dir, scene, warmup):
    return os.path.join(cache_dir, f"bed-n{scene.n}-{scene.key(warmup)}.npz")


def load_bed(path, scene):
    """The cached State and settle info at ``path``, or None when there is
    none or it cannot be read."""
    if not os.path.isfile(path):
        return None
    try:
        with np.load(path) as data:
            state = State.from_arrays({k: data[k] for k in data.files}, scene.n)
            info = json.loads(str(data["info"]))
        missing = {"settle_steps", "settle_dt", "settle_seconds", "warmup_steps",
                   "warmup_seconds"} - set(info)
        if missing:
            raise KeyError(", ".join(sorted(missing)))
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as err:
        print(f"  cached bed {path} is unreadable ({err}): settling anew", file=sys.stderr)
        return None
    return state, info


def save_bed(path, state, info):
    """Write the bed atomically (a temporary name, then renamed)."""
    folder = os.path.dirname(path)
    try:
        os.makedirs(folder, exist_ok=True)
        fd, tmp = tempfile.mkstemp(suffix=".npz", dir=folder)
        with os.fdopen(fd, "wb") as f:
            np.savez(f, info=json.dumps(info), **state.arrays())
        os.replace(tmp, path)
    except OSError as err:
        raise BenchmarkError(f"cannot write the cached bed to {folder}: {err} "
                             "(choose another folder with --cache DIR)") from None


def check_cache_dir(cache_dir):
    """Make the cache folder, and fail now, before any settle, when it
    cannot be written."""
    try:
        os.makedirs(cache_dir, exist_ok=True)
    except OSError as err:
        raise BenchmarkError(f"cannot make the cache folder {cache_dir}: {err} "
                             "(choose another with --cache DIR)") from None
    if not os.access(cache_dir, os.W_OK | os.X_OK):
        raise BenchmarkError(f"cannot write in the cache folder {cache_dir} "
                             "(choose another with --cache DIR)")


def settled_bed(scene, cache_dir, warmup, rebuild=False):
    """The settled and warmed State of ``scene`` and its settle info, from
    the cache or settled now (and cached); ``info["cached"]`` says which and
    ``info["path"]`` where."""
    path = cache_path(cache_dir, scene, warmup)
    found = None if rebuild else load_bed(path, scene)
    if found is not None:
        state, info = found
        return state, dict(info, cached=True, path=path)
    state, info = settle(scene, warmup)
    save_bed(path, state, info)
    return state, dict(info, cached=False, path=path)


def describe_settle(n, info):
    """One line on how the bed of ``n`` grains was settled."""
    simulated = info["settle_steps"] * info["settle_dt"]
    return (f"N = {n:,}: settled in {info['settle_steps']} steps of "
            f"{info['settle_dt'] * 1e6:.3g} µs ({simulated * 1e3:.0f} ms simulated), "
            f"{info['settle_seconds']:.1f} s, + {info['warmup_steps']} steps "
            f"turning in {info['warmup_seconds']:.1f} s; "
            + ("loaded from " if info["cached"] else "cached in ") + info["path"])


# ------------------------------------------------------------- measuring ---

def us_per_grain_step(seconds, steps, n):
    return seconds / (steps * n) * 1e6


def time_fast_path(scene, state, steps, **variant):
    """Seconds of one ``sim.step(steps)`` from ``state``, and the
    neighbour-list rebuilds during it."""
    sim = scene.simulation(state, **variant)
    built = sim.rebuilds
    start = time.perf_counter()
    sim.step(steps)
    return time.perf_counter() - start, sim.rebuilds - built


def mean_contacts(scene, state, steps):
    """Mean number of contacts per step over ``steps`` fast-path steps from
    ``state``, stepped one at a time (untimed; the run is deterministic, so
    these are the timed runs' contacts)."""
    sim = scene.simulation(state)
    contacts = 0
    for _ in range(steps):
        sim.step(1)
        contacts += len(sim.contact[0])
    return contacts / steps


def traced_peak(scene, state, steps):
    """Peak of the memory traced by ``tracemalloc`` (bytes) from building the
    Simulation through ``sim.step(steps)``: its arrays and every temporary.
    Untimed: tracing slows allocation down."""
    tracemalloc.start()
    try:
        sim = scene.simulation(state)
        sim.step(steps)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def history_records(history):
    """Contact records carrying a state's tangential history into
    ``mill.detect_contacts``, which takes only the pair and ``dt`` of the
    previous step's records."""
    if history is None:
        return []
    kind, a, b, disp = history
    return [[k, [i, j], [0.0, d], np.zeros(2), np.zeros(2)]
            for k, i, j, d in zip(kind.tolist(), a.tolist(), b.tolist(), disp.tolist()) if d]


def run_list_loop(scene, state, steps):
    """Seconds of ``steps`` steps of ``mill.step_lists`` from ``state`` and
    the final positions."""
    x, v, w = state.x.copy(), state.v.copy(), state.w.copy()
    c = history_records(state.history)
    f, t = (None, None) if state.forces is None else (a.copy() for a in state.forces)
    mass = DENSITY * np.pi * scene.r ** 2  # as Simulation has them
    inertia = 0.5 * mass * scene.r ** 2
    s = scene.segments(scene.omega)
    param, gravity = scene.list_param(), (0.0, -GRAVITY)
    start = time.perf_counter()
    for _ in range(steps):
        c, f, t = mill.step_lists(x, v, w, scene.r, mass, inertia, s, c, param, scene.dt,
                                  gravity, f, t)
    return time.perf_counter() - start, x


def peak_rss_mb():
    """Peak resident memory of this process, MB."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2 ** 20 if sys.platform == "darwin" else peak / 2 ** 10  # bytes or kB


def measure_size(scene, state, steps, repeats, list_steps):
    """Everything the main table reports for one N (run in a fresh process)."""
    contacts = mean_contacts(scene, state, steps)  # also warms the process up
    runs = [time_fast_path(scene, state, steps) for _ in range(repeats)]
    rss = peak_rss_mb()  # read right after the timed fast-path runs
    traced = traced_peak(scene, state, steps)
    seconds = [s for s, _ in runs]
    result = dict(n=scene.n, drum_radius=scene.drum_radius, nseg=scene.nseg, dt=scene.dt,
                  omega=scene.omega, steps=steps, contacts=contacts,
                  fast_seconds=seconds,
                  fast_us=us_per_grain_step(statistics.median(seconds), steps, scene.n),
                  rebuilds_per_1000=1000.0 * runs[0][1] / steps,
                  rss_mb=rss, traced_mb=traced / 2 ** 20, list_steps=list_steps)
    if list_steps:
        lists = [run_list_loop(scene, state, list_steps) for _ in range(repeats)]
        seconds = [s for s, _ in lists]
        sim = scene.simulation(state)
        sim.step(list_steps)
        result.update(list_seconds=seconds,
                      list_us=us_per_grain_step(statistics.median(seconds), list_steps,
                                                scene.n),
                      list_vs_fast=float(np.abs(lists[0][1] - sim.x).max() / scene.r.mean()))
    return result


def measure_features(scene, state, steps, repeats):
    """Fast-path medians (µs/grain-step) of the FEATURES variants; the
    repeats go round the variants so that load changes hit them alike."""
    # (a mill.py from before rolling resistance, or collision events, leaves its variant out)
    features = {label: variant for label, variant in FEATURES.items()
                if ("rolling_friction" not in variant
                    or "rolling_friction" in getattr(getattr(mill, "ContactLaw", None),
                                                     "_fields", ()))
                and ("collisions" not in variant or hasattr(mill, "CollisionRecorder"))}
    seconds = {label: [] for label in features}
    for _ in range(repeats):
        for label, variant in features.items():
            seconds[label].append(time_fast_path(scene, state, steps, **variant)[0])
    return {label: dict(seconds=s, us=us_per_grain_step(statistics.median(s), steps, scene.n))
            for label, s in seconds.items()}


def millrun_module():
    """millRun, from the tree of the mill.py that runs (``--mill``) when it
    has one, else from this tree; it imports ``mill`` from ``sys.modules``."""
    path = os.path.join(MILL_TREE, "millRun.py")
    if not os.path.isfile(path):
        path = os.path.join(ROOT, "millRun.py")
    spec = importlib.util.spec_from_file_location("millRun", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["millRun"] = module
    spec.loader.exec_module(module)
    return module


def default_scene(spinup):
    """millRun's default scene as a Simulation spun up from rest for
    ``spinup`` steps, and its meta data."""
    millrun = millrun_module()
    meta, start = millrun.build_scene(millrun.parse_args([]))
    sim = millrun.mill.Simulation.from_scene(meta, start)
    sim.step(spinup)
    return sim, meta


def measure_scene(steps, repeats, list_steps, spinup):
    """The default millRun scene's row (run in a fresh process): fast path
    and list loop from the same spun-up state, each timed run on a copy."""
    import copy
    start = time.perf_counter()
    sim0, meta = default_scene(spinup)
    spun = time.perf_counter() - start
    fast, rebuilds, lists = [], [], []
    for _ in range(repeats):
        sim = copy.deepcopy(sim0)
        built = sim.rebuilds
        start = time.perf_counter()
        sim.step(steps)
        fast.append(time.perf_counter() - start)
        rebuilds.append(sim.rebuilds - built)
    for _ in range(repeats if list_steps else 0):
        sim = copy.deepcopy(sim0)
        start = time.perf_counter()
        sim.step(list_steps, brief_api=True)
        lists.append(time.perf_counter() - start)
    n = len(sim0.r)
    result = dict(n=n, nseg=len(meta["segments"]), dt=float(meta["dt"]),
                  omega=float(meta["omega"]), rotate_boundary=bool(sim0.rotate_boundary),
                  spinup=spinup, spinup_seconds=spun, contacts=len(sim0.contact.kind),
                  steps=steps, fast_seconds=fast,
                  fast_us_step=statistics.median(fast) / steps * 1e6,
                  fast_us=us_per_grain_step(statistics.median(fast), steps, n),
                  rebuilds_per_1000=1000.0 * rebuilds[0] / steps, list_steps=list_steps)
    if lists:
        result.update(list_seconds=lists,
                      list_us_step=statistics.median(lists) / list_steps * 1e6,
                      list_us=us_per_grain_step(statistics.median(lists), list_steps, n))
    return result


def scene_table(r):
    headers = ["default scene", "N", "segments", "contacts at start", "fast µs/step",
               "fast µs/grain-step", "list µs/step", "list µs/grain-step",
               "rebuilds/1000 steps"]
    row = ["meshes/mill.msh" + (", turning segments" if r["rotate_boundary"] else ""),
           f"{r['n']:,}", r["nseg"], r["contacts"], f"{r['fast_us_step']:.0f}",
           f"{r['fast_us']:.2f}", f"{r['list_us_step']:.0f}" if "list_us" in r else "-",
           f"{r['list_us']:.2f}" if "list_us" in r else "-", f"{r['rebuilds_per_1000']:.1f}"]
    return markdown_table(headers, [row], text_columns=1)


def _time_once(work, setup=None):
    """Seconds of one ``work(setup())`` (``work()`` without setup), with the
    collector emptied first and paused (``setup``'s objects stay young, for
    the collector's scan)."""
    gc.collect()
    gc.disable()
    try:
        arg = setup() if setup else None
        start = time.perf_counter()
        if setup:
            work(arg)
        else:
            work()
        return time.perf_counter() - start
    finally:
        gc.enable()


def _interleaved_ns(jobs, repeats, q, per=None):
    """{name: median ns per record} of ``jobs`` {name: (work, setup)}, timed
    round-robin ``repeats`` times after one untimed round, so that a change
    of the machine's speed hits them alike; ``per`` {name: records} for jobs
    of another count than ``q``."""
    times = {name: [] for name in jobs}
    for k in range(repeats + 1):
        for name, (work, setup) in jobs.items():
            seconds = _time_once(work, setup)
            if k:
                times[name].append(seconds)
    per = per or {}
    return {name: statistics.median(t) / per.get(name, q) * 1e9 for name, t in times.items()}


def record_floor(q=FLOOR_RECORDS, n=FLOOR_GRAINS, repeats=9, seed=SEED, bed=None, steps=5):
    """``--record-floor``: the least CPython work per contact record that the
    brief's list API implies, against mill's helpers on the same records;
    returns {label: (floor, mill)} in ns per record (None: not measured).
    With ``bed`` (Scene, State), the list loop's ``steps`` steps on it are
    timed in the same rounds, per contact and step, gc on as a user has it."""
    rng = np.random.default_rng(seed)
    walls = q // 10
    kind = np.repeat(np.array([mill.GRAIN, mill.WALL], dtype=np.intp), (q - walls, walls))
    a = rng.integers(0, n, q).astype(np.intp)
    b = np.concatenate([rng.integers(0, n, q - walls),
                        rng.integers(0, 300, walls)]).astype(np.intp)
    dn, dt = -1e-5 * rng.random(q), 1e-6 * rng.standard_normal(q)
    angle = 2 * np.pi * rng.random(q)
    normal = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    force = rng.standard_normal((q, 2))
    contacts = mill.Contacts(kind, a, b, dn, dt, normal, None)
    # Prepared Python values: the floor's build makes only the lists.
    K = kind.tolist()
    normal_rows, force_rows = list(normal), list(force)
    zero = np.zeros(2)
    new_dt = (dt + 1e-9).tolist()
    chain, repeat = itertools.chain.from_iterable, itertools.repeat
    field = [operator.itemgetter(f) for f in range(5)]

    pairs, disps = np.stack([a, b], axis=1).tolist(), np.stack([dn, dt], axis=1).tolist()

    def lists():  # the records' outer lists, of prepared inner lists and views
        return list(map(list, zip(K, pairs, disps, normal_rows, repeat(zero))))

    def records():  # records as detect_contacts makes them (new numbers, views)
        return list(map(list, zip(kind.tolist(), np.stack([a, b], axis=1).tolist(),
                                  np.stack([dn, dt], axis=1).tolist(), list(normal),
                                  repeat(zero))))

    def read(c):  # kind, i, j, dn, dt
        return (np.fromiter(map(field[0], c), dtype=np.intp, count=q),
                np.fromiter(chain(map(field[1], c)), dtype=np.intp, count=2 * q),
                np.fromiter(chain(map(field[2], c)), dtype=float, count=2 * q))

    def read_normals(c):
        return read(c), np.concatenate(list(map(field[3], c)))

    def write(c):  # prepared floats and force views
        for rec, d, f in zip(c, new_dt, force_rows):
            rec[2][1] = d
            rec[4] = f

    def write_views(c):  # the force views made on the way (solve_contacts)
        for rec, d, f in zip(c, new_dt, force):
            rec[2][1] = d
            rec[4] = f

    def made():
        return mill.contact_records(contacts)

    def mill_read_normals(c):
        return mill.contact_arrays(c, forces=False, shared_normals=True)

    jobs, per = {}, {}
    if bed is not None:
        scene, state = bed
        sim = scene.simulation(state)
        sim.step(steps)  # the contacts of those steps, about
        per["loop"] = steps * len(sim.contact.kind)

        def loop():
            gc.enable()  # as the list loop runs for a user
            run_list_loop(scene, state, steps)
        jobs["loop"] = (loop, None)
    t = _interleaved_ns(dict(jobs,
        lists=(lists, None),
        numbers=(lambda: (np.stack([a, b], axis=1).tolist(),
                          np.stack([dn, dt], axis=1).tolist()), None),
        views=(lambda: list(normal), None),
        scan=(lambda c: gc.collect(0), records),
        read=(read, records), read_normals=(read_normals, records),
        write=(write, records), write_views=(write_views, records),
        free=(lambda c: c.clear(), records),
        mill_build=(made, None),
        mill_read=(lambda c: mill.contact_arrays(c, normals=False, forces=False), made),
        mill_read_normals=(mill_read_normals, made)), repeats, q, per)
    floor = t
    ours = dict(build=t["mill_build"], read=t["mill_read"],
                read_normals=t["mill_read_normals"])
    build = floor["lists"] + floor["numbers"] + floor["views"]
    step = (build + floor["scan"] + floor["read"] + floor["read_normals"]
            + floor["write_views"] + floor["free"])
    return {
        "build: the outer lists, of prepared items (map(list, zip(...)))":
            (floor["lists"], None),
        "build: the inner lists [i, j], [dn, dt] and their numbers (tolist)":
            (floor["numbers"], None),
        "build: one NumPy view per record (list(normal))": (floor["views"], None),
        "build: all of it (detect_contacts: mill.contact_records)":
            (build, ours["build"]),
        "collector: one gen-0 scan of the new records": (floor["scan"], None),
        "read kind, i, j, dn, dt (fromiter; detect_contacts' cold)":
            (floor["read"], ours["read"]),
        "read them and the normals (concatenate; mill: solve_contacts' c)":
            (floor["read_normals"], ours["read_normals"]),
        "write back rec[2][1] = d; rec[4] = f, prepared views": (floor["write"], None),
        "write back, making the force views (solve_contacts)": (floor["write_views"], None),
        "free the records": (floor["free"], None),
        "per contact and step: build, scan, read twice, write back, free": (step, None),
    } | ({f"list loop (step_lists) on the N = {bed[0].n:,} bed, per contact and step":
          (None, t["loop"])} if bed is not None else {})


def floor_lines(figures, q=FLOOR_RECORDS):
    rows = [[label, "-" if f is None else f"{f:.0f}", "-" if m is None else f"{m:.0f}"]
            for label, (f, m) in figures.items()]
    return [f"Record floor: {q:,} synthetic records [kind, [i, j], [dn, dt], normal, force] "
            f"(N = {FLOOR_GRAINS:,}), ns per record, median, collector paused:",
            markdown_table(["work per record", "floor", "mill"], rows, text_columns=1)]


def profile_fast_path(scene, state, steps, lines=25):
    """Print cProfile's top ``lines`` functions by own time over ``steps``
    fast-path steps."""
    sim = scene.simulation(state)
    profiler = cProfile.Profile()
    profiler.enable()
    sim.step(steps)
    profiler.disable()
    print(f"\ncProfile of sim.step({steps}) for N = {scene.n} (top {lines} by tottime):")
    pstats.Stats(profiler, stream=sys.stdout).sort_stats("tottime").print_stats(lines)


# ---------------------------------------------------------------- driver ---

def child_command(args, mode, n, json_out):
    """The command line of a subprocess working on one N (``mode`` is
    ``--settle-one``, ``--one`` or ``--features-one``)."""
    command = [sys.executable, os.path.abspath(__file__), mode, str(n),
               "--steps", str(args.steps), "--repeats", str(args.repeats),
               "--list-steps", str(args.list_steps), "--warmup", str(args.warmup),
               "--cache", args.cache, "--json-out", json_out]
    if args.mill:
        command += ["--mill", args.mill]
    if args.quick:
        command += ["--quick"]
    return (command + (["--no-list"] if args.no_list else [])
            + (["--no-cache"] if args.no_cache else []))


def run_child(args, mode, n):
    """Run ``mode`` for ``n`` grains in a fresh, single-threaded subprocess
    and return its JSON result."""
    env = dict(os.environ, **{name: "1" for name in THREAD_VARIABLES})
    fd, json_out = tempfile.mkstemp(suffix=".json", prefix="mill-bench-")
    os.close(fd)
    try:
        done = subprocess.run(child_command(args, mode, n, json_out), env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        if done.returncode != 0:
            raise BenchmarkError(f"the subprocess for N = {n} ({mode}) failed with exit "
                                 f"status {done.returncode}:\n{done.stdout.rstrip()}")
        if done.stdout.strip():  # warnings, such as an unreadable cached bed
            print(done.stdout.rstrip(), flush=True)
        with open(json_out) as f:
            return json.load(f)
    finally:
        os.unlink(json_out)


def mill_version():
    """The hash of the mill.py this process imported, and the git commit of
    the working tree."""
    try:
        def git(*words):
            return subprocess.run(["git", "-C", MILL_TREE, *words], capture_output=True,
                                  text=True, timeout=10)
        commit = git("rev-parse", "--short", "HEAD").stdout.strip()
        dirty = git("diff", "--quiet", "HEAD", "--", mill.__file__).returncode == 1
    except (OSError, subprocess.SubprocessError):
        commit, dirty = "", False
    where = f"commit {commit}" + (" + uncommitted changes" if dirty else "") if commit else ""
    return f"mill.py sha1 {MILL_SHA1}" + (f" ({where})" if where else "")


def machine_lines():
    """Lines describing the machine and the software."""
    processor = platform.processor() or "?"
    try:
        with open("/proc/cpuinfo") as f:
            model = next((line.split(":", 1)[1].strip() for line in f
                          if line.startswith("model name")), None)
    except OSError:
        model = None
    load = " ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"
    return [f"machine: {platform.platform()}, processor {processor!r}"
            + (f" ({model})" if model else ""),
            f"cores: os.cpu_count() = {os.cpu_count()}, load average {load}",
            f"numpy {np.__version__}, python {platform.python_version()} "
            f"({platform.python_implementation()}); {mill_version()}"]


def markdown_table(headers, rows, text_columns=0):
    """A Markdown table, columns padded to their widest cell; the first
    ``text_columns`` columns are left-aligned, the others (numbers) right."""
    cells = [headers] + [[str(c) for c in row] for row in rows]
    widths = [max(len(row[k]) for row in cells) for k in range(len(headers))]
    left = [k < text_columns for k in range(len(headers))]
    lines = ["| " + " | ".join(c.ljust(w) if l else c.rjust(w)
                               for c, w, l in zip(row, widths, left)) + " |"
             for row in cells]
    lines.insert(1, "|" + "|".join(":" + "-" * (w + 1) if l else "-" * (w + 1) + ":"
                                   for w, l in zip(widths, left)) + "|")
    return "\n".join(lines)


def size_table(results):
    headers = ["N", "drum R (mm)", "segments", "contacts/step", "fast µs/grain-step",
               "list µs/grain-step", "peak RSS (MB)", "tracemalloc peak (MB)",
               "rebuilds/1000 steps"]
    rows = [[f"{r['n']:,}", f"{r['drum_radius'] * 1e3:.1f}", r["nseg"], f"{r['contacts']:,.0f}",
             f"{r['fast_us']:.2f}", f"{r['list_us']:.2f}" if "list_us" in r else "-",
             f"{r['rss_mb']:.0f}", f"{r['traced_mb']:.1f}", f"{r['rebuilds_per_1000']:.1f}"]
            for r in results]
    return markdown_table(headers, rows)


def features_table(features):
    base = features[next(iter(FEATURES))]["us"]
    rows = [[label, f"{f['us']:.2f}", f"{f['us'] / base:.2f}"] for label, f in features.items()]
    return markdown_table(["fast path", "µs/grain-step", "vs everything"], rows, text_columns=1)


def run_all(args):
    """The whole benchmark: settle (or load) the beds, measure each N in a
    subprocess, print the tables."""
    start = time.perf_counter()
    print("\n".join(machine_lines()))
    sizes = list(dict.fromkeys(args.sizes))
    print(f"scene: radii {RADIUS_RANGE[0] * 1e3:g}-{RADIUS_RANGE[1] * 1e3:g} mm, "
          f"{DENSITY:g} kg/m^3, fill {FILL:g}, Froude {FROUDE:g}, kn = {KN:g} N/m^1.5, "
          f"mu = {MU:g}, dt = t_c/{1 / DT_FRACTION:g}, warm-up {args.warmup} steps")
    print(f"timing: fast path {args.steps} steps, list loop "
          + ("off" if args.no_list else f"{args.list_steps} steps")
          + f", median of {args.repeats}; cache {args.cache}\n")
    check_cache_dir(args.cache)
    versions = {MILL_SHA1: mill_version()}
    features_n = None if args.no_features else args.features_n
    settle_info = {}
    for n in dict.fromkeys(sizes + ([features_n] if features_n else [])):
        # In a subprocess too: this process stays small, and so does the
        # peak RSS its children inherit (Linux keeps it across exec).
        print(f"settled bed N = {n:,} ...", flush=True)
        settle_info[n] = run_child(args, "--settle-one", n)
        print("  " + describe_settle(n, settle_info[n]), flush=True)
    results = []
    for n in sizes:
        print(f"measuring N = {n:,} ...", flush=True)
        results.append(run_child(args, "--one", n))
    scene = None
    if not args.no_scene:
        print("measuring the default millRun scene ...", flush=True)
        scene = run_child(args, "--scene-one", 0)
    features = None
    if features_n:
        print(f"measuring the features for N = {features_n:,} ...", flush=True)
        features = run_child(args, "--features-one", features_n)
    versions.update((r["mill_sha1"], r["mill"]) for r in results + [features, scene] if r)

    print("\n".join([""] + machine_lines()))
    print(f"\nFast path: sim.step({args.steps}), median of {args.repeats}; list loop: "
          + ("not run" if args.no_list else f"mill.step_lists x {args.list_steps} steps")
          + ";\npeak RSS of the process after the timed fast-path runs; tracemalloc peak over "
          "the same steps, traced in an untimed run")
    print(size_table(results))
    for line in fit_lines(results):
        print("  " + line)
    for r in results:
        info = settle_info[r["n"]]
        line = (f"  N = {r['n']:,}: dt = {r['dt'] * 1e6:.3g} µs, omega = {r['omega']:.3g} rad/s, "
                f"settle {info['settle_steps']} steps in {info['settle_seconds']:.1f} s"
                + (" (earlier: loaded from the cache)" if info["cached"] else "")
                + f", mill.py sha1 {r['mill_sha1']}")
        if "list_vs_fast" in r:
            line += (f", list loop vs fast path after {r['list_steps']} steps: max |dx|/r = "
                     f"{r['list_vs_fast']:.1e}"
                     + (" (beyond round-off!)" if r["list_vs_fast"] > ROUND_OFF else ""))
        print(line)
    if scene:
        print(f"\nDefault scene (millRun.py's defaults): spun up {scene['spinup']} steps from "
              f"rest ({scene['spinup_seconds']:.1f} s), then fast path sim.step({scene['steps']}) "
              f"and list loop sim.step({scene['list_steps']}, brief_api=True), median of "
              f"{args.repeats}; dt = {scene['dt'] * 1e6:.3g} µs, omega = {scene['omega']:.3g} "
              f"rad/s, mill.py sha1 {scene['mill_sha1']}")
        print(scene_table(scene))
    if features:
        print(f"\nFeatures, N = {features_n:,}: fast path sim.step({args.steps}), "
              f"median of {args.repeats}, mill.py sha1 {features['mill_sha1']}")
        print(features_table(features["variants"]))
    if len(versions) > 1:
        print("\nWARNING: mill.py changed during the benchmark (the rows may mix versions): "
              + ", ".join(sorted(versions.values())))
    print(f"\nwhole benchmark: {time.perf_counter() - start:.0f} s")


def fixed_cost_fit(results):
    """Fit of the fast path's time per step to t = a + b N over the sizes
    measured: a, the fixed cost of a step's NumPy calls whatever N (µs), and
    b, the cost per grain (µs).  Returns (a, b) of the medians and the
    (min, max) of a and of b over the repeats, one fit per repeat index (the
    spread of a measured in one run; the fit of the medians, which mixes
    repeats, need not lie inside it), or None with fewer than two sizes."""
    if len(results) < 2:
        return None
    n = np.array([r["n"] for r in results], dtype=float)
    per_step = [np.array(r["fast_seconds"]) / r["steps"] * 1e6 for r in results]

    def fit(t):
        b, a = np.polyfit(n, t, 1)
        return a, b
    a, b = fit(np.array([np.median(t) for t in per_step]))
    repeats = min(len(t) for t in per_step)
    fits = [fit(np.array([t[k] for t in per_step])) for k in range(repeats)]
    return a, b, (min(f[0] for f in fits), max(f[0] for f in fits)), \
        (min(f[1] for f in fits), max(f[1] for f in fits))


def fit_lines(results):
    """The fit's lines for the report, and the smallest N's cost per
    grain-step over N = 4,000's (issue 11's ratio), when both were run."""
    lines = []
    fitted = fixed_cost_fit(results)
    if fitted:
        a, b, (a_lo, a_hi), (b_lo, b_hi) = fitted
        lines.append(f"fast path per step: t = a + b N, a = {a:.0f} µs (repeats {a_lo:.0f}-"
                     f"{a_hi:.0f}), b = {b:.3f} µs per grain ({b_lo:.3f}-{b_hi:.3f}), "
                     f"least squares over N = " + ", ".join(f"{r['n']:,}" for r in results))
    by_n = {r["n"]: r["fast_us"] for r in results}
    smallest = min(by_n)
    if 4000 in by_n and smallest < 4000:
        lines.append(f"cost per grain-step, N = {smallest:,} over N = 4,000: "
                     f"{by_n[smallest] / by_n[4000]:.2f}x")
    return lines


def run_one(args, mode, n):
    """A subprocess's work for one N (``mode`` "settle", "one" or
    "features"), or for the default millRun scene ("scene", ``n`` unused),
    its result written as JSON to --json-out."""
    if mode == "scene":
        spinup, list_steps = ((QUICK_SCENE["spinup"], QUICK_SCENE["list_steps"]) if args.quick
                              else (SCENE_SPINUP, SCENE_LIST_STEPS))
        result = measure_scene(args.steps, args.repeats, 0 if args.no_list else list_steps,
                               spinup)
        result.update(mill=mill_version(), mill_sha1=MILL_SHA1)
        with open(args.json_out, "w") as f:
            json.dump(result, f)
        return
    scene = Scene.build(n)
    if mode == "settle":
        _, result = settled_bed(scene, args.cache, args.warmup, args.no_cache)
        with open(args.json_out, "w") as f:
            json.dump(result, f)
        return
    state = load_bed(cache_path(args.cache, scene, args.warmup), scene)
    if state is None:
        raise BenchmarkError(f"no settled bed of N = {n} in {args.cache}")
    state = state[0]
    if mode == "one":
        result = measure_size(scene, state, args.steps, args.repeats,
                              0 if args.no_list else args.list_steps)
    else:
        result = dict(variants=measure_features(scene, state, args.steps, args.repeats))
    result.update(mill=mill_version(), mill_sha1=MILL_SHA1)
    with open(args.json_out, "w") as f:
        json.dump(result, f)


def run_profile(args):
    """``--profile N``: the top of cProfile's table for the fast path."""
    print("\n".join(machine_lines()))
    check_cache_dir(args.cache)
    scene = Scene.build(args.profile)
    state, info = settled_bed(scene, args.cache, args.warmup, args.no_cache)
    print(describe_settle(scene.n, info))
    profile_fast_path(scene, state, args.steps)


# --------------------------------------------------------------- options ---

def positive_int(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def grain_count(text):
    value = positive_int(text)
    if value < 10:
        raise argparse.ArgumentTypeError(f"need at least 10 grains, got {value}")
    return value


def parse_args(argv=None):
    p = argparse.ArgumentParser(
        description="Time mill's fast path (Simulation.step) and the brief's list loop "
                    "(step_lists) on a settled bed in a turning smooth drum.",
        epilog="Defaults: sizes 250 1000 4000 16000, 2000 steps, 3 repeats, 100 list-loop steps, "
               "features for N = 4000.  --quick: sizes 500 1000, 200 steps, 1 repeat, "
               "20 list-loop steps, features for N = 1000 (options given override these).")
    p.add_argument("--quick", action="store_true", help="a fast check (under a minute)")
    p.add_argument("--sizes", type=grain_count, nargs="+", metavar="N", help="grain counts")
    p.add_argument("--steps", type=positive_int, help="fast-path steps per timed run")
    p.add_argument("--repeats", type=positive_int, help="timed runs per measurement (median)")
    p.add_argument("--list-steps", type=positive_int, help="list-loop steps per timed run")
    p.add_argument("--no-list", action="store_true", help="do not time the list loop")
    p.add_argument("--features-n", type=grain_count, metavar="N",
                   help="grain count of the features table")
    p.add_argument("--no-features", action="store_true", help="skip the features table")
    p.add_argument("--no-scene", action="store_true",
                   help="skip the default millRun scene (meshes/mill.msh)")
    p.add_argument("--mill", metavar="PATH",
                   help="run with the mill.py in PATH (a folder, or the file) instead of this "
                        "tree's, here and in the children (and PATH's millRun.py for the "
                        "default scene), e.g. an archive of main for a before/after pair")
    p.add_argument("--record-floor", action="store_true",
                   help="only measure CPython's floor for building, reading and writing the "
                        "brief's contact records (ns per record), against mill's helpers")
    p.add_argument("--profile", type=grain_count, metavar="N",
                   help="only profile the fast path's --steps steps for N grains (cProfile, "
                        "top 25 by tottime)")
    p.add_argument("--warmup", type=int, default=WARMUP_STEPS,
                   help="steps of the turning drum after the settle")
    p.add_argument("--cache", default=DEFAULT_CACHE, help="folder of the settled beds")
    p.add_argument("--no-cache", action="store_true",
                   help="settle the beds anew (and overwrite the cached ones)")
    # Internal: one settle or measurement in a fresh process, result as JSON.
    p.add_argument("--settle-one", type=grain_count, help=argparse.SUPPRESS)
    p.add_argument("--one", type=grain_count, help=argparse.SUPPRESS)
    p.add_argument("--features-one", type=grain_count, help=argparse.SUPPRESS)
    p.add_argument("--scene-one", type=int, help=argparse.SUPPRESS)
    p.add_argument("--json-out", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    for name, value in (QUICK if args.quick else DEFAULTS).items():
        if getattr(args, name) is None:
            setattr(args, name, value)
    if args.warmup < 0:
        p.error(f"--warmup must be >= 0, got {args.warmup}")
    if (args.settle_one or args.one or args.features_one or args.scene_one is not None) \
            and not args.json_out:
        p.error("--settle-one, --one, --features-one and --scene-one need --json-out")
    if args.mill:
        args.mill = os.path.abspath(os.path.expanduser(args.mill))
    args.cache = os.path.abspath(os.path.expanduser(args.cache))
    return args


def main(argv=None):
    args = parse_args(argv)
    try:
        if args.mill:
            use_mill(args.mill)
        if args.record_floor:
            scene = Scene.build(FLOOR_GRAINS)
            bed = load_bed(cache_path(args.cache, scene, args.warmup), scene)
            print("\n".join(machine_lines() + [""] + floor_lines(record_floor(
                repeats=max(5, args.repeats), bed=None if bed is None else (scene, bed[0])))))
        elif args.scene_one is not None:
            run_one(args, "scene", 0)
        elif args.settle_one:
            run_one(args, "settle", args.settle_one)
        elif args.one:
            run_one(args, "one", args.one)
        elif args.features_one:
            run_one(args, "features", args.features_one)
        elif args.profile:
            run_profile(args)
        else:
            run_all(args)
    except BenchmarkError as err:
        print(f"benchmark.py: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("benchmark.py: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())

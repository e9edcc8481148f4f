"""Accuracy study: what a larger time step, softer grains or a coarser boundary
cost in accuracy.

    python tests/tools/study_accuracy.py                 # full study, about 45 minutes on 2 cores
    python tests/tools/study_accuracy.py --parts collision drum   # parts 1-3, about 17 minutes
    python tests/tools/study_accuracy.py --replot study_accuracy.pkl   # the figure again, seconds
    python tests/tools/study_accuracy.py --parts mesh-drum --froude 0.1 1   # part 4's drum, 5 min
    python tests/tools/study_accuracy.py --parts reset   # part 5, the slip reset, about 12 minutes
    python tests/tools/study_accuracy.py --parts reset --starts 8   # more starts, about twice that
    python tests/tools/study_accuracy.py --quick         # a check of the machinery, < 2 minutes
    python tests/tools/study_accuracy.py --grains 600 --out fig.png --cache /tmp/beds

Not a test: pytest does not collect it (its name has no ``test_`` prefix and
it defines no test functions).  It prints Markdown tables, a summary of
which settings buy which accuracy, and saves one figure (``--out``, default
``study_accuracy.png`` in the current folder) when parts 1 and 2 ran: the
trade itself, each setting's error against the drum's wall time per
simulated second, a panel per unit, with millRun's time-step presets
(``--accuracy bulk|collision``) and default marked.  The numbers behind it
are kept (``--results``, default the figure's name with ``.pkl``) so that
``--replot`` redraws it without running anything.

1. Two-grain collision
----------------------
Two equal grains (r = 1 mm, density 2500 kg/m^3, m* = m/2) meet head-on at
v = 1 m/s with kn = 1e8 N/m^1.5, no gravity, no friction, in a
``mill.Simulation``.  For dt = t_c/k, k steps per contact time (t_c the
analytic Hertz contact time), it measures the restitution (separation speed
over approach speed), the contact duration (the times where the gap crosses
zero, interpolated linearly between steps) and the largest overlap seen at a
step.  Undamped (gn = 0) the references are analytic: e = 1,
t_c = 3.2181 (m*/kn)^(2/5) v^(-1/5) and delta_max = (5 m* v^2/(4 kn))^(2/5).
Damped (gn for e = 0.5, ``mill.dashpot_for_restitution``) the reference is
an RK4 integration of the scalar ODE m* x'' = -max(0, kn x^1.5 + gn x')
at t_c/20000 (converged to ~1e-9); the tables' last row, the same collision
in the Simulation at dt = t_c/2000, shows how far the converged run is from
it (the damped errors fall only as dt: the dashpot's force starts where a
step first sees the overlap, up to one step after the touch).  At a
coarse step the result depends on where in a step the contact begins, so
each k is run for several start phases (the initial gap offset by a fraction
of v dt) and the tables give the mean and the standard deviation over them.
The cost is the number of steps with the grains overlapping and the wall
time of those steps; with two grains it is NumPy's per-call overhead, so
read it as a count of steps, not as the cost in a bed.

2. The drum
-----------
A small bed (400 grains by default, radii uniform in 0.8-1.2 mm, density
2500 kg/m^3) fills 35 % of a smooth drum (a counter-clockwise regular
polygon built here, segments about one mean diameter long) that turns
counter-clockwise at Froude number omega^2 R / g = 0.2 (rolling to cascading).
Contact law as ``millRun.py``'s defaults: gn for a restitution of 0.5 at
1 m/s between two mean grains, kt = 2/7 of the normal stiffness linearised
at that impact, gt = gn/2, mu = 0.5.  t_c is the shortest contact time
scale of ``mill.stable_time_step`` (the Hertz time of the lightest pair at
millRun's impact-speed estimate, free fall across the drum plus the wall
speed, or the tangential period if shorter).

The bed is settled once, at kn = 1e8 (the drum at rest, steps of t_c/10:
only the end state matters), then turned for a 0.6 s warm-up at t_c/30, by
when its angle of repose and kinetic energy have stopped drifting; that state
is cached (``--cache``, default ``~/.cache/mill-study``, the file name
carrying a hash of every number it depends on).  From it, 7 more start
states (replicas), each 0.3 s of turning (at t_c/10) after the one before,
are cached too: a bed's angle of repose fluctuates by 3.5 degrees with a
correlation time of about 30 ms (its kinetic energy by 19 %, about 0.1 s),
so that one 0.6 s average is uncertain by about 1 degree, as large as the
tolerance; 8 independent runs of 0.6 s bring the standard error of a
difference to about 0.3-0.5 degree.  Every setting runs from each start
state:

* time step: kn = 1e8, dt = t_c/k for k = 5, 10, 20, 30 (millRun's default),
  100 (the reference), from all 8 start states;
* stiffness: kn = 1e6, 1e7, 1e8, 1e9, each with dt = t_c(kn)/30 and its own
  gn, kt and gt (chosen as above, so that the restitution and the friction
  stay the same), from the first start state only (kn = 1e8 is the time
  step sweep's t_c/30 run, restricted to it): its noise is that of one
  0.6 s run, enough for the overlaps and the centre of mass distance, not
  for the angle.  Soft grains first sink into the bed a little.

Each run leaves out a transient (0.05 s simulated: the start state is
already turning, and soft grains sink within a few of their contact times)
and then samples the bed every 2.5 ms for 0.6 s: the dynamic angle of repose, the kinetic energy
(translational + rotational) per grain, the centre of mass (its distance from
the drum centre over R and its angle from the downward vertical, positive
towards the rising side), and the largest overlap over the smaller radius
(time mean and peak).  Wall time per simulated second counts the steps only.
Errors are against the finest run of each sweep (k = 100; the stiffest kn).
The bed is chaotic: runs that differ in dt drift apart, so even a perfect
integrator would show differences of the order of the statistical noise of
a time mean.  A setting's value is the mean over its start states, and a
difference is paired: the mean over the start states of (run - reference)
from the same state, with the standard error from the spread of those
differences (independent states: honest whatever the correlation within a
run).  With fewer than 3 start states (the stiffness sweep, ``--quick``)
the standard error is that of each run's 10 batch means, which for the
kinetic energy (0.06 s batches, about its correlation time) is too small.
An error within about three standard errors is not resolved.  A run that goes unstable
(``mill.InstabilityError``, or a start the Simulation refuses) is recorded
as unstable, its message printed under the table.

3. Summary
----------
Computed from the tables: for the collision, the coarsest k whose errors
stay within 1 % at every start phase, and for the phase mean (what a bed of
impacts at random phases sees on average); for the drum, the coarsest
setting from which on no run's angle of repose, kinetic energy or centre of
mass distance differs from the reference by more than 1 degree, 5 % or
0.5 % beyond three standard errors, saying where the noise is too large to
tell; the softest kn with a peak overlap below 1 % of a radius; and the cost
of each choice against t_c/30 (millRun's default step) at kn = 1e8.

4. Mesh resolution
------------------
How finely must a wall be cut?  Before issue 9 a wall contact's tangential
displacement was keyed by (grain, segment), so a grain sliding or rolling
along a polygon lost its spring at every vertex and a finer mesh gave a
weaker wall; now the spring is carried to the neighbouring segment
(``mill.carry_along_wall``).  Every boundary is run twice: with the "new"
history, and with the "old" one, ``mill.carry_along_wall`` replaced by
``old_history``, which carries nothing.

* ``mesh-drum``: part 2's grains (400 by default, 0.8-1.2 mm, 35 % of a
  drum of R = 34.2 mm) in regular polygons of 100, 250, 1,000 and 3,000
  segments (vertices on the circle: 2.1, 0.86, 0.21 and 0.072 mm, or 1.07,
  0.43, 0.11 and 0.036 mean diameters), fixed, with the rotation's velocity
  (``rotate_boundary=False``, as millRun does for a smooth drum), at Froude
  0.1, 1 and 2 (``--froude``).  kn = 1e7 (t_c about 0.42 ms), millRun's
  contact law otherwise (as part 2), dt = t_c/10 (part 2: the bulk is the
  same down to t_c/5).  The bed settles in the finest polygon at rest, turns
  0.5 s with the new history and is cached; every run starts from that state
  without its wall springs (their segment numbers belong to the finest
  polygon), leaves out 0.2 s and averages 1.5 s, sampled every 4 ms.  At
  Froude 2 this bed lies between cascading and centrifuging (runs average
  from 40 to 85 wall contacts) and may stay in either state for a whole
  run: a difference there needs longer runs to be told from a change of
  state.  About 4.5 minutes for Froude 0.1 and 1, 3 for 2.
* ``mesh-mill``: the lifter mill of ``meshes/make_meshes.py`` (R = 0.1 m,
  six lifters of 12 x 10 mm), made in a temporary folder with shell and
  lifter segments of at most 10, 5, 2.5 (the shipped ``mill.msh``) and
  1.25 mm (``make_meshes.write_meshes``), in millRun's default scene: 269
  grains of 2.5-3.5 mm, kn = 5e7, Froude 0.3, turning segments; dt =
  t_c/10.  Settled in the finest mesh, turned 1 s and cached; runs leave out
  0.3 s and average 3 s.  About 3 minutes.

Measured: the grains' mean spin (signed, counter-clockwise, the drum's sense,
positive), their rotational and translational kinetic energy per grain, the
centre of mass's angle atan2(x, -y) from the downward vertical, the number
of wall contacts, and the wall slip, the wall contacts' mean |u_t| over the
wall speed: time means with standard errors from 10 batch means.  The
tables give the values and the differences from the finest boundary with
the new history, with the standard error of the difference and how many of
them it is.  The summary says from which boundary on every statistic of the
new history lies within 2 standard errors of the finest's ("fine enough")
and within 3 (with this many comparisons 2 misses by chance somewhere with
the probability it prints), and how far the old history's lie.  The
scaled-down check is ``tests/test_wall_history.py``'s drum test.

5. Slip reset
-------------
When the Coulomb cap acts, the brief resets the tangential spring to
dt = -(ft + gt u_t)/kt (``slip_reset="brief"``, mill's default); the
energy-safe reset holds it at dt = -sign(ft) min(mu fn/kt, |dt|)
(``"spring"``; the conventions at the top of mill.py).  Part ``reset``
runs both on millRun's default scenes, as ``millRun.build_scene`` makes
them (grains of 2.5-3.5 mm at 25 % fill, kn = 5e7, its contact law, dt =
t_c/30, rotate_boundary auto):

* the smooth drum, ``meshes/drum.msh`` (a fixed 252-gon of R = 0.1 m,
  275 grains), at Froude 0.1 and at Froude 1;
* the lifter mill, ``meshes/mill.msh`` (six lifters, turning segments,
  269 grains), at Froude 0.3, millRun's default speed.

(Not part 2's 400-grain polygon: these are the scenes a user runs.)  Each
case has ``--starts`` K independent starts (default 4), made as
``millRun.py --repeats K`` makes them: start k draws its radii with seed k
and jitters the lattice by ``millRun.REPEAT_JITTER`` of RMAX; the same K
starts serve both resets.  Each start is released at rest on its lattice
at t = 0 with the drum turning, runs 1 s (left out: the fall and the
spin-up), then is sampled every 5 ms for 2 s.  The 3 K scenes of one reset
are stepped together as one ``mill.Ensemble`` (its scenes must share the
law), at the smallest of their own time steps (the Froude-1 drum's; the
others' are 3-5 % longer).

Measured, as time means over the window: the dynamic angle of repose
``angle_com`` (``mill.observables``': the centre of mass's angle from the
downward vertical, degrees), the power draw (W/m), the kinetic energy
(translational + rotational, of the whole charge, J/m), and part 4's wall
slip, the wall contacts' mean |u_t| (the tangential velocity of the
grain's contact point relative to the wall's, ``mill.relative_velocity``)
over the wall speed omega R.  A case's value is the mean over its starts,
± the standard error across them, std(ddof=1)/sqrt(K) (the house rule:
block averages of one run understate the error of a slow flow), and a
difference spring - brief has the standard error sqrt(se_s^2 + se_b^2);
it is "within" when no more than 2 of them.  With K = 4 each standard
error rests on 3 degrees of freedom, so a single difference beyond 2 of
them is weak evidence; read the table as a whole.

The energy the brief's resets created: the energy the tangential law
made (``law_balance``), per contact and step the positive part of its
balance ft u_t dt + kt (dt_new^2 - dt_old^2)/2 (the work of its force on
the slip plus the change of its spring's energy; > 0 only where a reset
stretched a spring beyond what the capped force took from the slip),
summed over the whole run, and over the energy dissipated (the energy
balance's, energy0 + wall work - energy); beside it ``sim.law_energy``,
the Simulation's signed sum of the same balance, which the energy check
reads: it nets the creation against the sliding's and the tangential
dashpots' losses, so it is negative here and shows the creation only
where it outweighs them.  (A first version of mill counted each reset's
refill of its spring, from its length after the step's slip: a light
contact sliding fast, gt |u_t| > mu fn, adds (gt |u_t| - mu fn) |u_t| a
second to that count for as long as it slides, though its force stays at
the cap and its balance is the friction's -mu fn |u_t|; the law makes only
the first stretch, (gt |u_t| - mu fn)^2/(2 kt).  In these scenes that
count was 64-145 % of the energy dissipated, the positive parts 3-5 %.)
The summary gives the window's fractions (the steady flow).
millRun's energy check (``check_energy``, which stops a run of millRun at
its first failure) is run at every sample; its first failure is recorded
and the run goes on.  About 5 minutes per reset at K = 4 (the cost is
linear in K); ``--quick``: 2 starts of 0.03 + 0.05 s, about 10 seconds.
"""

import argparse
import collections
import contextlib
import dataclasses
import functools
import hashlib
import inspect
import json
import math
import os
import pickle
import platform
import sys
import tempfile
import time
import zipfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))  # tests/tools/..
sys.path[:0] = [ROOT, HERE]  # mill, and the benchmark's helpers, from any folder
import mill  # noqa: E402
# Scene-building and table helpers shared with the benchmark (public, pure
# functions; the benchmark's Scene itself fixes kn, dt and Froude as module
# constants, so the drum here is built on its own).
from benchmark import (BenchmarkError, State, drum_polygon, hexagonal_fill,  # noqa: E402
                       machine_lines, markdown_table)

# ------------------------------------------------------------- the physics ---
DENSITY = 2500.0                  # kg/m^3
GRAVITY = 9.81                    # m/s^2, along -y
MU = 0.5                          # Coulomb friction
RESTITUTION = 0.5                 # normal restitution at REFERENCE_SPEED
REFERENCE_SPEED = 1.0             # m/s: the impact of the collision study and of gn, kt
REFERENCE_KN = 1e8                # N/m^1.5 per metre of depth: the time-step sweep's
KN_SWEEP_STEPS = 30               # steps per contact time of the stiffness sweep

# ---------------------------------------------------------- the collision ---
COLLISION_RADIUS = 1e-3           # m, both grains
CONVERGED_STEPS = 2000            # steps per t_c of the tables' last (converged) row
RK4_STEPS = 20000                 # steps per t_c of the damped reference, the scalar ODE

# ---------------------------------------------------------------- the drum ---
RADIUS_RANGE = (0.8e-3, 1.2e-3)   # m, uniform
FILL = 0.35                       # grain area / drum area
FROUDE = 0.2                      # omega^2 R / g: rolling to cascading
SEGMENT_LENGTH = 1.0              # drum segment length, in mean diameters
LATTICE_SPACING = 2.05            # the settle's hexagonal lattice, in rmax
WALL_CLEARANCE = 1.05             # lattice points this far inside the wall, in rmax
SEED = 20240601                   # radii
SETTLE_FRACTION = 1.0 / 10.0      # settle steps, in t_c
SETTLE_CHUNK = 250                # steps between the settle's kinetic-energy checks
SETTLE_MAX_STEPS = 100_000
SETTLE_TOLERANCE = 1e-2           # settled: kinetic energy per grain < this * m g r
BATCHES = 10                      # batch means for the standard error of a time mean
CACHE_FORMAT = 1
DEFAULT_CACHE = os.path.join(os.path.expanduser("~"), ".cache", "mill-study")

# ------------------------------------------ what "accurate enough" means ---
COLLISION_TOLERANCE = 1.0         # %, on e, duration and overlap
DRUM_TOLERANCES = dict(angle=1.0,         # degrees, the angle of repose
                       energy=5.0,        # %, the kinetic energy per grain
                       com_distance=0.5)  # %, the centre of mass's distance: the bed's packing
OVERLAP_LIMIT = 1.0               # %, peak overlap / radius of a "stiff enough" kn
# A drum error counts as real beyond this many standard errors: a study makes
# a few dozen comparisons, so at 2 about one would pass by chance.
SIGNIFICANCE = 3.0


@dataclasses.dataclass(frozen=True)
class Plan:
    """The sizes of one study (the full one or ``--quick``)."""

    steps_per_contact: tuple      # k of dt = t_c/k in the drum, coarse to fine
    collision_steps: tuple        # k of dt = t_c/k in the collision, coarse to fine
    kn_values: tuple              # N/m^1.5, soft to stiff
    grains: int
    warmup: float                 # s turning before the bed is cached
    transient: float              # s of each run left out
    duration: float               # s of each run measured
    sample_interval: float        # s between samples
    phases: int                   # start phases per collision
    replicas: int                 # independent start states of the time-step sweep
    replica_spacing: float        # s turning between two start states
    kn_replicas: int              # of those, the stiffness sweep's


FULL = Plan(steps_per_contact=(5, 10, 20, 30, 100), collision_steps=(5, 10, 20, 30, 50, 100),
            kn_values=(1e6, 1e7, 1e8, 1e9), grains=400, warmup=0.6, transient=0.05,
            duration=0.6, sample_interval=2.5e-3, phases=8, replicas=8, replica_spacing=0.3,
            kn_replicas=1)
QUICK = Plan(steps_per_contact=(10, 30), collision_steps=(10, 30), kn_values=(1e7, 1e8),
             grains=150, warmup=0.05, transient=0.02, duration=0.04, sample_interval=2e-3,
             phases=4, replicas=3, replica_spacing=0.02, kn_replicas=1)


class StudyError(Exception):
    """A problem reported to the user without a traceback."""


@functools.lru_cache(maxsize=None)  # a bisection over pure-Python impacts: cache it
def contact_parameters(kn, m_eff_mean):
    """``(kn, gn, kt, gt, mu)`` as ``millRun.py`` chooses them by default: gn
    for RESTITUTION at REFERENCE_SPEED, kt = 2/7 of the Hertz stiffness
    linearised at that impact, gt = gn/2."""
    gn = mill.dashpot_for_restitution(RESTITUTION, kn, m_eff_mean, REFERENCE_SPEED)
    overlap = mill.hertz_max_overlap(kn, m_eff_mean, REFERENCE_SPEED)
    kt = 2.0 / 7.0 * 1.5 * kn * math.sqrt(overlap)
    return kn, gn, kt, 0.5 * gn, MU


def relative_error(value, reference):
    """(value - reference) / reference, in percent."""
    return 100.0 * (value - reference) / reference


# ================================================ 1. two-grain collision ===

Collision = collections.namedtuple("Collision", "e duration max_overlap steps seconds")
Collision.__doc__ = """One impact: restitution, contact duration (s), largest overlap (m),
steps with the grains overlapping, and the wall time of those steps (s)."""


def collision_pair():
    """Effective mass (kg/m) of the two equal grains of the collision study."""
    return 0.5 * DENSITY * math.pi * COLLISION_RADIUS ** 2


def simulate_collision(kn, gn, dt, phase):
    """A head-on impact of two equal grains at REFERENCE_SPEED in a
    ``mill.Simulation``, stepped one step at a time.

    Parameters
    ----------
    kn, gn : normal stiffness (N/m^1.5) and viscosity (N s/m).
    dt : time step, s.
    phase : in [0, 1): the initial gap is (1 + phase) v dt, so the grains
        touch at the fraction ``phase`` of the second step.

    Returns
    -------
    Collision
    """
    r, v = COLLISION_RADIUS, REFERENCE_SPEED
    half_gap = 0.5 * (1.0 + phase) * v * dt
    x = np.array([[-r - half_gap, 0.0], [r + half_gap, 0.0]])
    velocity = np.array([[0.5 * v, 0.0], [-0.5 * v, 0.0]])
    sim = mill.Simulation(x, velocity, np.zeros(2), np.full(2, r), DENSITY, [],
                          [[kn, gn], [0.0, 0.0, 0.0]], dt, gravity=(0.0, 0.0))
    times, gaps, seconds = [0.0], [2.0 * half_gap], 0.0
    max_steps = 100 * int(mill.hertz_contact_time(kn, collision_pair(), v) / dt + 10)
    while len(times) < max_steps:
        start = time.perf_counter()
        sim.step(1)
        elapsed = time.perf_counter() - start
        gaps.append(float(sim.x[1, 0] - sim.x[0, 0]) - 2.0 * r)  # the centres stay on y = 0
        times.append(sim.view().time)
        if gaps[-1] < 0 or gaps[-2] < 0:  # a step of the contact, or the one ending it
            seconds += elapsed
        if gaps[-1] > 0 and gaps[-2] < 0:
            break
    else:
        raise StudyError(f"the grains never separated (kn = {kn:g}, gn = {gn:g}, dt = {dt:g})")
    t, g = np.array(times), np.array(gaps)
    inside = np.flatnonzero(g < 0)
    a, b = inside[0], inside[-1]
    touch = t[a - 1] + (t[a] - t[a - 1]) * g[a - 1] / (g[a - 1] - g[a])
    release = t[b] + (t[b + 1] - t[b]) * g[b] / (g[b] - g[b + 1])
    separation = float(sim.v[1, 0] - sim.v[0, 0])  # grain 1 moves off towards +x
    return Collision(separation / v, release - touch, -float(g.min()), len(inside), seconds)


def rk4_collision(kn, gn, m_eff, speed, steps=RK4_STEPS):
    """The impact m* x'' = -max(0, kn x^1.5 + gn x'), x(0) = 0, x'(0) = v
    (x the overlap) by classical RK4 with step t_c/steps: the reference of
    the damped collision, independent of mill's integrator.

    Returns
    -------
    Collision with the seconds and steps of the integration.
    """
    def acceleration(x, u):
        # In contact from x = 0 on (the dashpot acts at once); no force below.
        return -max(0.0, kn * x ** 1.5 + gn * u) / m_eff if x >= 0 else 0.0

    h = mill.hertz_contact_time(kn, m_eff, speed) / steps
    x, u, peak = 0.0, float(speed), 0.0
    start = time.perf_counter()
    for n in range(100 * steps):
        k1x, k1u = u, acceleration(x, u)
        k2x, k2u = u + 0.5 * h * k1u, acceleration(x + 0.5 * h * k1x, u + 0.5 * h * k1u)
        k3x, k3u = u + 0.5 * h * k2u, acceleration(x + 0.5 * h * k2x, u + 0.5 * h * k2u)
        k4x, k4u = u + h * k3u, acceleration(x + h * k3x, u + h * k3u)
        x_new = x + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
        u_new = u + h / 6.0 * (k1u + 2.0 * k2u + 2.0 * k3u + k4u)
        if x_new <= 0.0 and n > 0:
            # Once the force has vanished x' is constant: e is exact, the end
            # of the contact linear between the two steps.
            duration = h * (n + x / (x - x_new))
            return Collision(-u_new / speed, duration, peak, n + 1, time.perf_counter() - start)
        x, u = x_new, u_new
        peak = max(peak, x)
    raise StudyError("the RK4 reference impact never ended")


@dataclasses.dataclass
class CollisionRow:
    """The impacts at one time step, over the start phases."""

    steps_per_contact: int
    dt: float
    runs: list                    # of Collision, one per phase
    reference: Collision          # what the errors are measured against

    def errors(self, field):
        """Relative errors (%) of ``field`` ("e", "duration", "max_overlap")."""
        return np.array([relative_error(getattr(c, field), getattr(self.reference, field))
                         for c in self.runs])

    def worst(self, field):
        """The largest |error| (%) over the start phases."""
        return float(np.abs(self.errors(field)).max())


COLLISION_FIELDS = (("e", "restitution"), ("duration", "duration"), ("max_overlap", "overlap"))


def collision_study(plan):
    """Run the collision sweeps.

    Returns
    -------
    dict with, for "undamped" and "damped", ``gn``, ``reference`` (a
    Collision: analytic, or RK4) and ``rows`` (a CollisionRow per k, the
    plan's and CONVERGED_STEPS); and kn, m_eff, tc, phases.
    """
    kn, v, m_eff = REFERENCE_KN, REFERENCE_SPEED, collision_pair()
    tc = mill.hertz_contact_time(kn, m_eff, v)
    phases = np.arange(plan.phases) / plan.phases
    gn = mill.dashpot_for_restitution(RESTITUTION, kn, m_eff, v)
    analytic = Collision(1.0, tc, mill.hertz_max_overlap(kn, m_eff, v), None, None)
    # The damped reference is RK4: the Simulation at t_c/CONVERGED_STEPS
    # (the last row) still carries the first-order error of the dashpot.
    cases = {"undamped": dict(gn=0.0, reference=analytic),
             "damped": dict(gn=gn, reference=rk4_collision(kn, gn, m_eff, v))}
    for case in cases.values():
        case["rows"] = [CollisionRow(k, tc / k, [simulate_collision(kn, case["gn"], tc / k, p)
                                                 for p in phases], case["reference"])
                        for k in tuple(plan.collision_steps) + (CONVERGED_STEPS,)]
    return dict(cases, kn=kn, m_eff=m_eff, tc=tc, phases=plan.phases)


def collision_table(rows):
    """Markdown table of a collision sweep: cost, and each error's mean and
    standard deviation over the start phases."""
    headers = (["steps/t_c", "dt (µs)", "steps/collision", "wall µs/collision"]
               + [f"{label} err (%)" for _, label in COLLISION_FIELDS])
    body = []
    for row in rows:
        cells = [row.steps_per_contact, f"{row.dt * 1e6:.3g}",
                 f"{np.mean([c.steps for c in row.runs]):.1f}",
                 f"{1e6 * np.mean([c.seconds for c in row.runs]):.0f}"]
        for field, _ in COLLISION_FIELDS:
            err = row.errors(field)
            cells.append(f"{err.mean():+.3f} ± {err.std():.3f}")
        body.append(cells)
    return markdown_table(headers, body)


def print_collisions(study):
    damped = study["damped"]
    rk4 = damped["reference"]
    print(f"\n## 1. Two-grain collision: r = {COLLISION_RADIUS * 1e3:g} mm, "
          f"m* = {study['m_eff']:.4g} kg/m, v = {REFERENCE_SPEED:g} m/s, "
          f"kn = {study['kn']:g} N/m^1.5, t_c = {study['tc'] * 1e6:.2f} µs; errors: mean ± "
          f"standard deviation over {study['phases']} start phases; the last row, "
          f"t_c/{CONVERGED_STEPS}, is the converged run")
    print(f"\nUndamped (gn = 0), against e = 1, t_c and delta_max = "
          f"{study['undamped']['reference'].max_overlap * 1e6:.3f} µm (analytic):")
    print(collision_table(study["undamped"]["rows"]))
    print(f"\nDamped (gn = {damped['gn']:.4g} N s/m from mill.dashpot_for_restitution for "
          f"e = {RESTITUTION:g}), against RK4 of the scalar ODE at t_c/{RK4_STEPS} (converged "
          f"to ~1e-9): e = {rk4.e:.6f}, duration {rk4.duration * 1e6:.4f} µs, overlap "
          f"{rk4.max_overlap * 1e6:.4f} µm:")
    print(collision_table(damped["rows"]))


# ============================================================= 2. the drum ===

@dataclasses.dataclass(frozen=True)
class Drum:
    """The drum scene of the study (see the module docstring)."""

    n: int
    r: np.ndarray                 # (n,) radii, m
    radius: float                 # m, circumradius of the polygon
    ends: np.ndarray              # (nseg, 2, 2), counter-clockwise
    omega: float                  # rad/s, counter-clockwise
    impact_speed: float           # m/s, for the contact time

    @classmethod
    def build(cls, n, seed=SEED):
        rmin, rmax = RADIUS_RANGE
        r = np.random.default_rng(seed).uniform(rmin, rmax, n)
        radius = math.sqrt(float(np.sum(r ** 2)) / FILL)  # pi R^2 FILL = sum pi r^2
        omega = math.sqrt(FROUDE * GRAVITY / radius)
        # millRun's estimate: free fall across the drum plus the wall speed.
        impact = math.sqrt(2.0 * GRAVITY * 2.0 * radius) + omega * radius
        return cls(n, r, radius, drum_polygon(radius, SEGMENT_LENGTH * (rmin + rmax)), omega,
                   impact)

    @property
    def m_eff_mean(self):
        """Effective mass of two mean grains (the gn and kt choices), kg/m."""
        return 0.5 * DENSITY * math.pi * (0.5 * sum(RADIUS_RANGE)) ** 2

    def parameters(self, kn):
        return contact_parameters(kn, self.m_eff_mean)

    def contact_time(self, kn):
        """The shortest contact time scale at stiffness kn, s: ``t_c`` of the
        sweeps, whose time steps are t_c/k."""
        kn, _, kt, _, _ = self.parameters(kn)
        m_eff_min = 0.5 * DENSITY * math.pi * RADIUS_RANGE[0] ** 2
        return mill.stable_time_step(kn, kt, m_eff_min, self.impact_speed, fraction=1.0)

    def simulation(self, state, kn, dt, omega=None):
        """A ``mill.Simulation`` of the drum from ``state``.  The start forces
        are computed anew, with this kn (the state's may be for another)."""
        s = [[[e[0].copy(), e[1].copy()], [0.0, 0.0]] for e in self.ends]
        omega = self.omega if omega is None else omega
        mill.set_angular_velocity(s, omega)
        kn, gn, kt, gt, mu = self.parameters(kn)
        # A smooth drum need not move its segments: rotate_boundary=False.
        return mill.Simulation(state.x, state.v, state.w, self.r, DENSITY, s,
                               [[kn, gn], [kt, gt, mu]], dt, gravity=(0.0, -GRAVITY),
                               omega_wall=omega, rotate_boundary=False, history=state.history)

    def key(self, warmup):
        """Every number the cached bed depends on, as a short hash."""
        record = dict(format=CACHE_FORMAT, n=self.n, radius_sum=float(self.r.sum()),
                      radius=self.radius, nseg=len(self.ends), omega=self.omega,
                      param=list(self.parameters(REFERENCE_KN)),
                      tc=self.contact_time(REFERENCE_KN), density=DENSITY, gravity=GRAVITY,
                      lattice=LATTICE_SPACING, clearance=WALL_CLEARANCE,
                      settle=SETTLE_FRACTION, tolerance=SETTLE_TOLERANCE, warmup=warmup,
                      warmup_steps=KN_SWEEP_STEPS)
        return hashlib.sha1(json.dumps(record, sort_keys=True).encode()).hexdigest()[:12]


def settle(drum, warmup):
    """Settle the grains in the drum at rest at REFERENCE_KN, then turn it
    for ``warmup`` seconds at t_c/KN_SWEEP_STEPS.

    Returns
    -------
    state : State after the warm-up.  info : dict of the settle's numbers.
    """
    rmax = RADIUS_RANGE[1]
    apothem = drum.radius * math.cos(math.pi / len(drum.ends))
    try:
        x = hexagonal_fill(drum.n, apothem - WALL_CLEARANCE * rmax, LATTICE_SPACING * rmax)
    except BenchmarkError as err:
        raise StudyError(str(err)) from None
    tc = drum.contact_time(REFERENCE_KN)
    start = time.perf_counter()
    sim = drum.simulation(State.at_rest(x), REFERENCE_KN, SETTLE_FRACTION * tc, omega=0.0)
    r_mean = float(drum.r.mean())
    threshold = SETTLE_TOLERANCE * drum.n * DENSITY * math.pi * r_mean ** 3 * GRAVITY
    while sim.steps < SETTLE_MAX_STEPS:
        sim.step(SETTLE_CHUNK)
        if sim.kinetic_energy() + sim.rotational_energy() < threshold:
            break
    else:
        raise StudyError(f"the bed of {drum.n} grains did not settle in {SETTLE_MAX_STEPS} steps")
    turning = drum.simulation(State.of(sim), REFERENCE_KN, tc / KN_SWEEP_STEPS)
    turning.step(int(round(warmup / turning.view().dt)))
    info = dict(settle_steps=sim.steps, settle_time=sim.view().time, warmup=turning.view().time,
                seconds=time.perf_counter() - start)
    return State.of(turning), info


def cached_bed(drum, cache_dir, warmup):
    """The settled, warmed-up bed from the cache, or settled now and cached.

    Returns state, info (with ``cached`` and ``path``).
    """
    return cached_state(os.path.join(cache_dir, f"bed-n{drum.n}-{drum.key(warmup)}.npz"),
                        drum.n, lambda: settle(drum, warmup))


def cached_state(path, n, make):
    """The State of ``n`` grains cached at ``path``, or ``make()`` (returning
    state, info) now and cached there.

    Returns state, info (with ``cached`` and ``path``).
    """
    cache_dir = os.path.dirname(path)
    if os.path.isfile(path):
        try:
            with np.load(path) as data:
                arrays = {k: data[k] for k in data.files}
            return (State.from_arrays(arrays, n),
                    dict(json.loads(str(arrays["info"])), cached=True, path=path))
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as err:
            print(f"cached bed {path} is unreadable ({err}): settling anew", file=sys.stderr)
    def unwritable(err):
        return StudyError(f"cannot write the cached bed in {cache_dir}: {err} "
                          "(choose another folder with --cache DIR)")

    try:  # fail before the settle, not after it
        os.makedirs(cache_dir, exist_ok=True)
    except OSError as err:
        raise unwritable(err) from None
    state, info = make()
    try:
        fd, tmp = tempfile.mkstemp(suffix=".npz", dir=cache_dir)
        with os.fdopen(fd, "wb") as f:
            np.savez(f, info=json.dumps(info), **state.arrays())
        os.replace(tmp, path)  # readers never see a half-written file
    except OSError as err:
        raise unwritable(err) from None
    return state, dict(info, cached=False, path=path)


# --------------------------------------------------------- bulk measures ---

class Quantity(collections.namedtuple("Quantity", "key label unit scale relative")):
    """A bulk measure of the bed: its key, label, unit and display scale;
    ``relative``: its error is in percent of the reference (else a
    difference, in its own unit)."""

    @property
    def error_unit(self):
        return "%" if self.relative else self.unit


QUANTITIES = (
    Quantity("angle", "repose angle", "°", 1.0, False),
    Quantity("energy", "KE/grain", "µJ/m", 1e6, True),
    Quantity("com_distance", "COM dist/R", "-", 1.0, True),
    Quantity("com_angle", "COM angle", "°", 1.0, False),
    Quantity("overlap", "max overlap/r", "%", 100.0, True),
)


def bed_measures(sim, drum_radius):
    """The bulk measures of the current state, keyed as QUANTITIES.

    The dynamic angle of repose is the direction of the major principal axis
    of the mass distribution of the grains that touch something.  For a bed
    with a flat surface in a circular drum that axis is the chord of the
    surface (the segment is symmetric about the perpendicular through the
    drum centre, and at 35 % fill it is about 2.5 times wider than deep), so
    it gives the surface slope from every grain at once: no surface-grain
    detection, no bins, no thresholds to tune, and a mean slope for the
    S-shaped surface of the cascading regime.  Airborne grains (no contact)
    are left out, since their large distance would weigh heavily in a second
    moment.  The angle is positive when the surface rises towards +x, the
    side the counter-clockwise drum carries the bed up.  The centre of mass's
    angle from the downward vertical is a second estimate of the same angle
    (exact for a flat surface in a circle), from all grains.
    """
    kind, a, b, _, _, _, _ = sim.contact
    touches = np.bincount(a, minlength=len(sim.r)) + np.bincount(b[kind == mill.GRAIN],
                                                                minlength=len(sim.r))
    bed = touches > 0
    if bed.sum() < 3:  # everything airborne: fall back on all grains
        bed[:] = True
    x, m = sim.x[bed], sim.mass[bed]
    centre = m @ x / m.sum()
    d = x - centre
    cxx, cyy, cxy = m @ (d[:, 0] ** 2), m @ (d[:, 1] ** 2), m @ (d[:, 0] * d[:, 1])
    angle = 0.5 * math.degrees(math.atan2(2.0 * cxy, cxx - cyy))
    com = sim.mass @ sim.x / sim.mass.sum()
    return dict(angle=angle,
                energy=(sim.kinetic_energy() + sim.rotational_energy()) / len(sim.r),
                com_distance=math.hypot(com[0], com[1]) / drum_radius,
                com_angle=math.degrees(math.atan2(com[0], -com[1])),
                overlap=sim.max_overlap())


def mean_and_noise(samples, batches=BATCHES):
    """Time mean of correlated samples and its standard error, from the
    spread of ``batches`` batch means (samples closer in time than a batch
    are not independent, so the plain standard error would be too small)."""
    samples = np.asarray(samples, dtype=float)
    size = len(samples) // batches
    if size < 1:
        return float(samples.mean()), float("nan")
    means = samples[:size * batches].reshape(batches, size).mean(axis=1)
    return float(samples.mean()), float(means.std(ddof=1) / math.sqrt(batches))


@dataclasses.dataclass
class DrumRun:
    """One setting of a sweep, run from each of the study's start states
    (replicas): its settings, means and standard errors of the QUANTITIES
    over the replicas, peak overlap, cost, or why it stopped."""

    kn: float
    steps_per_contact: int
    dt: float
    replicas: list = dataclasses.field(default_factory=list)  # of dict(mean, noise)
    mean: dict = None
    noise: dict = None
    peak_overlap: float = None
    seconds_per_second: float = None   # wall s per simulated s, steps only
    unstable: str = None               # the InstabilityError's message

    def error(self, quantity, reference):
        """Error of ``quantity`` against the run ``reference`` and its noise
        (the standard error of the difference), in the error unit."""
        return difference(self, reference, quantity)

    def combine(self):
        """Set ``mean`` and ``noise`` from the replicas: the mean of the
        replicas' time means, and its standard error, from the spread of
        those means when there are at least MIN_SPREAD replicas (they are
        independent: honest whatever the time correlation within a run),
        else from the replicas' batch means."""
        self.mean, self.noise = {}, {}
        for q in QUANTITIES:
            means = np.array([rep["mean"][q.key] for rep in self.replicas])
            self.mean[q.key] = float(means.mean())
            if len(means) >= MIN_SPREAD:
                self.noise[q.key] = float(means.std(ddof=1) / math.sqrt(len(means)))
            else:
                self.noise[q.key] = float(math.sqrt(sum(rep["noise"][q.key] ** 2
                                                        for rep in self.replicas))
                                          / len(means))

    def subset(self, count):
        """This run restricted to its first ``count`` replicas."""
        run = dataclasses.replace(self, replicas=self.replicas[:count])
        if not run.unstable:
            run.combine()
        return run


# Replicas from which a standard error is taken from their spread (below it,
# from the batch means within each run).
MIN_SPREAD = 3


def difference(run, reference, quantity):
    """``run``'s mean of ``quantity`` less ``reference``'s, and the standard
    error of that difference, in the quantity's error unit (percent of the
    reference's mean when it is relative).

    When both ran from the same MIN_SPREAD or more start states, the
    difference is paired: the mean of the replicas' differences, and the
    standard error from their spread (a pair starts from one state, so it
    shares its first moments; the spread counts that correlation in).
    Else the two means' standard errors are combined as independent."""
    q, ref = quantity.key, reference
    scale = 100.0 / abs(ref.mean[q]) if quantity.relative else 1.0
    # The mesh study's runs (MeshRun) have no replicas: unpaired.
    mine, theirs = getattr(run, "replicas", ()), getattr(ref, "replicas", ())
    pairs = len(mine)
    if pairs >= MIN_SPREAD and len(theirs) == pairs:
        d = np.array([a["mean"][q] - b["mean"][q] for a, b in zip(mine, theirs)])
        return float(d.mean()) * scale, float(d.std(ddof=1) / math.sqrt(pairs)) * scale
    return ((run.mean[q] - ref.mean[q]) * scale,
            math.hypot(run.noise[q], ref.noise[q]) * scale)


def run_drum(drum, states, plan, kn, steps_per_contact):
    """Run the drum from each of ``states`` at stiffness kn with dt = t_c/k;
    leave out plan.transient, then sample the bed every plan.sample_interval
    for plan.duration.  Returns a DrumRun (``unstable`` set if any replica
    went unstable)."""
    dt = drum.contact_time(kn) / steps_per_contact
    run = DrumRun(kn, steps_per_contact, dt)
    per_sample = max(1, int(round(plan.sample_interval / dt)))
    seconds, simulated, peak = 0.0, 0.0, 0.0
    for state in states:
        samples = []
        try:
            sim = drum.simulation(state, kn, dt)

            def advance(steps):
                nonlocal seconds
                start = time.perf_counter()
                sim.step(steps)
                seconds += time.perf_counter() - start
                sim.check_energy()  # as millRun does: a run that creates energy is unstable

            transient = int(round(plan.transient / dt))
            for _ in range(transient // per_sample):  # in chunks: stop an unstable run early
                advance(per_sample)
            advance(transient % per_sample)
            for _ in range(max(1, int(round(plan.duration / (per_sample * dt))))):
                advance(per_sample)
                samples.append(bed_measures(sim, drum.radius))
        except mill.InstabilityError as err:
            run.unstable = str(err)
            return run
        except ValueError as err:  # a start the Simulation refuses
            run.unstable = f"refused at the start: {err}"
            return run
        simulated += sim.view().time
        mean, noise = {}, {}
        for q in QUANTITIES:
            mean[q.key], noise[q.key] = mean_and_noise([s[q.key] for s in samples])
        run.replicas.append(dict(mean=mean, noise=noise))
        peak = max(peak, max(s["overlap"] for s in samples))
    run.seconds_per_second = seconds / simulated
    run.peak_overlap = peak
    run.combine()
    return run


@dataclasses.dataclass
class Sweep:
    """Drum runs that differ in one setting, coarse (or soft) to fine (or
    stiff); the last run is the reference of the others' errors."""

    by_kn: bool                   # the setting is kn (else the steps per contact)
    title: str
    runs: list = dataclasses.field(default_factory=list)

    @property
    def reference(self):
        return self.runs[-1]

    def setting(self, run):
        return run.kn if self.by_kn else run.steps_per_contact

    def label(self, run):
        return f"kn = {run.kn:g}" if self.by_kn else f"t_c/{run.steps_per_contact}"


REPLICA_STEPS = 10                # steps per t_c while turning between two start states


def replica_states(drum, cache_dir, plan, first):
    """plan.replicas start states: the cached bed ``first``, then each
    further one plan.replica_spacing of turning (at t_c/REPLICA_STEPS: only
    the end state matters) after the one before, each cached.

    Returns the States and the wall seconds spent making them now."""
    states, made = [first], 0.0
    tc = drum.contact_time(REFERENCE_KN)
    for i in range(1, plan.replicas):
        def make(before=states[-1]):
            start = time.perf_counter()
            sim = drum.simulation(before, REFERENCE_KN, tc / REPLICA_STEPS)
            sim.step(int(round(plan.replica_spacing / sim.view().dt)))
            return State.of(sim), dict(seconds=time.perf_counter() - start)

        path = os.path.join(cache_dir, f"bed-n{drum.n}-{drum.key(plan.warmup)}-replica{i}-"
                                       f"{plan.replica_spacing:g}s.npz")
        state, info = cached_state(path, drum.n, make)
        if not info["cached"]:
            made += info["seconds"]
        states.append(state)
    return states, made


def drum_study(plan, cache_dir, grains):
    """Both sweeps from the cached start states: the time-step sweep from
    all plan.replicas of them, the stiffness sweep from the first
    plan.kn_replicas (its run at REFERENCE_KN and t_c/KN_SWEEP_STEPS is the
    time-step sweep's, when that has it).

    Returns a dict: ``drum``, ``bed_info``, ``replicas``, and the Sweeps
    ``dt`` (at REFERENCE_KN) and ``kn`` (at t_c/KN_SWEEP_STEPS).
    """
    drum = Drum.build(grains)
    state, info = cached_bed(drum, cache_dir, plan.warmup)
    print(("loaded the bed from " if info["cached"] else "settled and cached the bed in ")
          + f"{info['path']} ({info['settle_steps']} settle steps, {info['settle_time']:.3f} s "
          f"simulated, then {info['warmup']:.3f} s turning; {info['seconds']:.0f} s wall)",
          flush=True)
    states, made = replica_states(drum, cache_dir, plan, state)
    print(f"{len(states)} start states, {plan.replica_spacing:g} s of turning apart "
          f"({made:.0f} s wall to make the uncached ones)", flush=True)
    dt_sweep = Sweep(False, f"Time step, kn = {REFERENCE_KN:g}: dt = t_c/k; errors against "
                            f"t_c/{plan.steps_per_contact[-1]}")
    kn_sweep = Sweep(True, f"Stiffness, dt = t_c(kn)/{KN_SWEEP_STEPS}: errors against "
                           f"kn = {plan.kn_values[-1]:g}")

    def report(run, count):
        print(f"  kn = {run.kn:g}, dt = t_c/{run.steps_per_contact}, {count} start states: "
              + ("unstable" if run.unstable else
                 f"{run.seconds_per_second:.0f} s per simulated s"), flush=True)

    for k in plan.steps_per_contact:
        dt_sweep.runs.append(run_drum(drum, states, plan, REFERENCE_KN, k))
        report(dt_sweep.runs[-1], len(states))
    kn_states = states[:plan.kn_replicas]
    for kn in plan.kn_values:
        shared = next((r for r in dt_sweep.runs if kn == REFERENCE_KN
                       and r.steps_per_contact == KN_SWEEP_STEPS), None)
        if shared is not None:
            kn_sweep.runs.append(shared.subset(len(kn_states)))
            continue
        kn_sweep.runs.append(run_drum(drum, kn_states, plan, kn, KN_SWEEP_STEPS))
        report(kn_sweep.runs[-1], len(kn_states))
    return dict(dt=dt_sweep, kn=kn_sweep, drum=drum, bed_info=info, replicas=len(states),
                kn_replicas=len(kn_states))


# ----------------------------------------------------------------- tables ---

def drum_tables(sweep):
    """Two Markdown tables of a sweep, the measured values (± standard
    error) and the errors against the reference (± the noise of the
    difference), and the messages of its unstable runs."""
    reference = sweep.reference
    value_rows, error_rows = [], []
    for run in sweep.runs:
        label = sweep.label(run)
        if run.unstable:
            value_rows.append([label, f"{run.dt * 1e6:.3g}", "unstable"]
                              + [""] * (len(QUANTITIES) + 1))
            error_rows.append([label, "unstable"] + [""] * len(QUANTITIES))
            continue
        value_rows.append([label, f"{run.dt * 1e6:.3g}", f"{run.seconds_per_second:.0f}"]
                          + [f"{run.mean[q.key] * q.scale:.4g} ± {run.noise[q.key] * q.scale:.2g}"
                             for q in QUANTITIES] + [f"{run.peak_overlap * 100:.3g}"])
        if reference.unstable or run is reference:
            error_rows.append([label] + ["-" if reference.unstable else "ref."]
                              * (len(QUANTITIES) + 1))
            continue
        error_rows.append([label, f"{run.seconds_per_second / reference.seconds_per_second:.2f}"]
                          + ["{:+.2f} ± {:.2f}".format(*run.error(q, reference))
                             for q in QUANTITIES])
    values = markdown_table(["run", "dt (µs)", "wall s/sim s"]
                            + [f"{q.label} ({q.unit})" for q in QUANTITIES]
                            + ["peak overlap/r (%)"], value_rows, text_columns=1)
    errors = markdown_table(["run", "wall vs ref."]
                            + [f"Δ {q.label} ({q.error_unit})" for q in QUANTITIES],
                            error_rows, text_columns=1)
    notes = [f"  {sweep.label(r)}: {r.unstable}" for r in sweep.runs if r.unstable]
    return values, errors, notes


def print_drum(study, plan):
    drum, info = study["drum"], study["bed_info"]
    kn, gn, kt, gt, mu = drum.parameters(REFERENCE_KN)
    print(f"\n## 2. The drum: {drum.n} grains, radii {RADIUS_RANGE[0] * 1e3:g}-"
          f"{RADIUS_RANGE[1] * 1e3:g} mm, {DENSITY:g} kg/m^3, drum R = {drum.radius * 1e3:.1f} mm"
          f" ({len(drum.ends)} segments), Froude {FROUDE:g} (omega = {drum.omega:.3g} rad/s), "
          f"mu = {mu:g}, e = {RESTITUTION:g} at {REFERENCE_SPEED:g} m/s")
    print(f"At kn = {kn:g}: gn = {gn:.4g} N s/m, kt = {kt:.4g} N/m, gt = {gt:.4g} N s/m, "
          f"t_c = {drum.contact_time(kn) * 1e6:.1f} µs (impact speed {drum.impact_speed:.2f} "
          f"m/s).  Every setting runs from each of {study['replicas']} start states (the time "
          f"step; the stiffness from the first {study['kn_replicas']}): a settled bed turned "
          f"{info['warmup']:.2f} s at kn = {REFERENCE_KN:g}, then {plan.replica_spacing:g} s "
          f"more for each next state; each run leaves out {plan.transient:g} s and averages "
          f"{plan.duration:g} s, sampled every {plan.sample_interval * 1e3:g} ms.  Values: the "
          f"mean over the start states; ± the standard error, from the spread of the start "
          f"states' means (with {MIN_SPREAD} or more, else from {BATCHES} batch means of each "
          f"run); a difference is paired, start state by start state.")
    for name in ("dt", "kn"):
        sweep = study[name]
        values, errors, notes = drum_tables(sweep)
        print(f"\n{sweep.title}:\n{values}\n\n{errors}")
        if notes:
            print("Unstable runs:\n" + "\n".join(notes))


# ===================================================== 4. mesh resolution ===

MESH_KN = 1e7                     # N/m^1.5 of the smooth drum: t_c of 0.4 ms
MESH_STEPS = 10                   # dt = t_c/MESH_STEPS (part 2: the bulk is the same at t_c/5)
MESH_SKIN = 1.5                   # neighbour-list skin, mean radii: fewer rebuilds
MESH_AGREEMENT = 2.0              # standard errors of a difference: "fine enough"
MILL_RADII = (2.5e-3, 3.5e-3)     # m, millRun's default grains
MILL_KN = 5e7                     # N/m^1.5, millRun's default
MILL_FROUDE = 0.3                 # millRun's default: cascading


@dataclasses.dataclass(frozen=True)
class MeshPlan:
    """The sizes of the mesh-resolution part (the full one or ``--quick``)."""

    polygons: tuple               # segments of the smooth drum's polygons, coarse to fine
    froude: tuple                 # of the smooth drum
    grains: int                   # in the smooth drum
    warmup: float                 # s turning before the bed is cached
    transient: float              # s of each run left out
    duration: float               # s of each run measured
    sample_interval: float        # s between samples
    mill_segments: tuple          # m, the mill's segment lengths (shell = lifter), coarse to fine
    mill_grains: int
    mill_warmup: float
    mill_transient: float
    mill_duration: float


MESH_FULL = MeshPlan(polygons=(100, 250, 1000, 3000), froude=(0.1, 1.0, 2.0), grains=400,
                     warmup=0.5, transient=0.2, duration=1.5, sample_interval=4e-3,
                     mill_segments=(10e-3, 5e-3, 2.5e-3, 1.25e-3), mill_grains=269,
                     mill_warmup=1.0, mill_transient=0.3, mill_duration=3.0)
MESH_QUICK = MeshPlan(polygons=(250, 3000), froude=(1.0,), grains=150, warmup=0.05,
                      transient=0.02, duration=0.05, sample_interval=2e-3,
                      mill_segments=(10e-3, 2.5e-3), mill_grains=80, mill_warmup=0.05,
                      mill_transient=0.02, mill_duration=0.05)


def old_history(*args, **kwargs):
    """``mill.carry_along_wall`` before issue 9: no wall contact takes the
    spring of the one that ended on the neighbouring segment, so a wall
    contact's tangential displacement is keyed by (grain, segment) and lost
    at every vertex.  Swapped in for the runs labelled "old" only."""
    return np.zeros(0, dtype=np.intp), np.zeros(0)


@contextlib.contextmanager
def wall_history(carry):
    """With ``carry`` False, the old, keyed-by-segment history (``old_history``)."""
    saved = mill.carry_along_wall
    if not carry:
        mill.carry_along_wall = old_history
    try:
        yield
    finally:
        mill.carry_along_wall = saved


def regular_polygon(radius, nseg):
    """The counter-clockwise regular ``nseg``-gon with its vertices on the
    circle of ``radius``: ends (nseg, 2, 2)."""
    angle = 2.0 * np.pi * np.arange(nseg + 1) / nseg
    vertex = radius * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    return np.stack([vertex[:-1], vertex[1:]], axis=1)


@dataclasses.dataclass(frozen=True)
class MeshScene:
    """One boundary with its grains and contact law (see the module docstring)."""

    r: np.ndarray                 # (n,) radii, m
    ends: np.ndarray              # (nseg, 2, 2) the segments at t = 0
    omega: float                  # rad/s, counter-clockwise
    rotates: bool                 # the segments turn (the mill) or stay in place (a smooth drum)
    param: tuple                  # (kn, gn, kt, gt, mu)
    dt: float                     # s
    lattice_radius: float         # m: the settle's lattice lies in this circle
    wall_speed: float             # omega times the boundary's radius, m/s

    @property
    def diameter(self):
        return 2.0 * float(self.r.mean())

    def segment_length(self):
        """The mean segment length, m."""
        return float(np.hypot(*(self.ends[:, 1] - self.ends[:, 0]).T).mean())

    def simulation(self, state, time=0.0, omega=None):
        s = [[[e[0].copy(), e[1].copy()], [0.0, 0.0]] for e in self.ends]
        omega = self.omega if omega is None else omega
        mill.set_angular_velocity(s, omega)
        kn, gn, kt, gt, mu = self.param
        # The skin changes when the neighbour list is rebuilt, not the physics.
        return mill.Simulation(state.x, state.v, state.w, self.r, DENSITY, s,
                               [[kn, gn], [kt, gt, mu]], self.dt, gravity=(0.0, -GRAVITY),
                               omega_wall=omega, rotate_boundary=self.rotates,
                               skin=MESH_SKIN * 0.5 * self.diameter, time=time,
                               history=state.history)

    def key(self, warmup):
        """Every number the cached bed depends on, as a short hash."""
        record = dict(format=CACHE_FORMAT, n=len(self.r), radius_sum=float(self.r.sum()),
                      ends=hashlib.sha1(np.ascontiguousarray(self.ends).tobytes()).hexdigest(),
                      omega=self.omega, rotates=self.rotates, param=list(self.param),
                      dt=self.dt, lattice=self.lattice_radius, density=DENSITY,
                      gravity=GRAVITY, spacing=LATTICE_SPACING, tolerance=SETTLE_TOLERANCE,
                      warmup=warmup, skin=MESH_SKIN)
        return hashlib.sha1(json.dumps(record, sort_keys=True).encode()).hexdigest()[:12]


def drum_scene(grains, froude, nseg):
    """The smooth drum of part 2's grains as a regular ``nseg``-gon at
    ``froude``, with MESH_KN and millRun's contact law."""
    drum = Drum.build(grains)
    omega = math.sqrt(froude * GRAVITY / drum.radius)
    # millRun's impact speed: free fall across the drum plus the wall speed
    impact = math.sqrt(2.0 * GRAVITY * 2.0 * drum.radius) + omega * drum.radius
    kn, gn, kt, gt, mu = contact_parameters(MESH_KN, drum.m_eff_mean)
    m_eff_min = 0.5 * DENSITY * math.pi * RADIUS_RANGE[0] ** 2
    dt = mill.stable_time_step(kn, kt, m_eff_min, impact, 1.0 / MESH_STEPS)
    apothem = drum.radius * math.cos(math.pi / nseg)
    return MeshScene(drum.r, regular_polygon(drum.radius, nseg), omega, False,
                     (kn, gn, kt, gt, mu), dt, apothem - WALL_CLEARANCE * RADIUS_RANGE[1],
                     omega * drum.radius)


def load_make_meshes():
    """meshes/make_meshes.py as a module (the folder is no package)."""
    try:
        import gmsh  # noqa: F401
    except ImportError:
        raise StudyError("the lifter mill's meshes need gmsh (pip install gmsh)") from None
    import importlib.util
    spec = importlib.util.spec_from_file_location(
        "make_meshes", os.path.join(ROOT, "meshes", "make_meshes.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def mill_meshes(lengths):
    """The lifter mill of ``meshes/make_meshes.py`` cut into segments of at
    most each of ``lengths`` (shell and lifters alike), made in a temporary
    folder: {length: ends (nseg, 2, 2)}."""
    make_meshes = load_make_meshes()
    import gmsh
    ends = {}
    with tempfile.TemporaryDirectory() as folder:
        for length in lengths:
            sub = os.path.join(folder, f"{length:g}")
            os.mkdir(sub)
            gmsh.initialize(readConfigFiles=False)
            try:
                gmsh.option.setNumber("General.Terminal", 0)
                path, = make_meshes.write_meshes(sub, ["mill"], shell_segment=length,
                                                 lifter_segment=length)
            except make_meshes.MeshError as err:
                raise StudyError(str(err)) from None
            finally:
                gmsh.finalize()
            ends[length], _ = mill.segment_arrays(mill.set_segments(path))
    return ends, make_meshes


def mill_scene(grains, ends, make_meshes):
    """The lifter mill with ``ends``: millRun's default grains, contact law
    and Froude number; dt = t_c/MESH_STEPS."""
    r = np.random.default_rng(SEED).uniform(*MILL_RADII, grains)
    radius = float(np.hypot(ends[..., 0], ends[..., 1]).max())
    omega = math.sqrt(MILL_FROUDE * GRAVITY / radius)
    m_mean = DENSITY * math.pi * (0.5 * sum(MILL_RADII)) ** 2
    kn, gn, kt, gt, mu = contact_parameters(MILL_KN, 0.5 * m_mean)
    size = float(np.ptp(ends.reshape(-1, 2), axis=0).max())
    impact = math.sqrt(2.0 * GRAVITY * size) + omega * radius  # millRun's
    dt = mill.stable_time_step(kn, kt, 0.5 * DENSITY * math.pi * MILL_RADII[0] ** 2, impact,
                               1.0 / MESH_STEPS)
    inner = make_meshes.DRUM_RADIUS - make_meshes.LIFTER_HEIGHT  # the lifters' tops
    return MeshScene(r, ends, omega, True, (kn, gn, kt, gt, mu), dt,
                     inner - WALL_CLEARANCE * MILL_RADII[1], omega * radius)


def settle_scene(scene, warmup):
    """Settle the grains from a lattice with the boundary at rest, then turn
    it for ``warmup`` seconds from t = 0, with the carry.

    Returns state, info (with the time the state is at).
    """
    rmax = float(scene.r.max())
    try:
        x = hexagonal_fill(len(scene.r), scene.lattice_radius, LATTICE_SPACING * rmax)
    except BenchmarkError as err:
        raise StudyError(str(err)) from None
    start = time.perf_counter()
    sim = scene.simulation(State.at_rest(x), omega=0.0)
    r_mean = float(scene.r.mean())
    threshold = SETTLE_TOLERANCE * len(scene.r) * DENSITY * math.pi * r_mean ** 3 * GRAVITY
    while sim.steps < SETTLE_MAX_STEPS:
        sim.step(SETTLE_CHUNK)
        if sim.kinetic_energy() + sim.rotational_energy() < threshold:
            break
    else:
        raise StudyError(f"the bed of {len(scene.r)} grains did not settle in "
                         f"{SETTLE_MAX_STEPS} steps")
    turning = scene.simulation(State.of(sim))
    turning.step(int(round(warmup / scene.dt)))
    info = dict(settle_steps=sim.steps, settle_time=sim.view().time,
                warmup=turning.view().time, time=turning.view().time, seconds=time.perf_counter() - start)
    return State.of(turning), info


def without_wall_history(state):
    """``state`` less its wall contacts' springs: their segment numbers belong
    to the boundary the state was made in."""
    kind, a, b, disp = state.history
    keep = kind == mill.GRAIN
    return dataclasses.replace(state, history=(kind[keep], a[keep], b[keep], disp[keep]))


MESH_QUANTITIES = (
    Quantity("spin", "mean spin", "rad/s", 1.0, False),
    Quantity("rotational", "rot. energy/grain", "µJ/m", 1e6, True),
    Quantity("com_angle", "COM angle", "°", 1.0, False),
    Quantity("wall_contacts", "wall contacts", "", 1.0, False),
    Quantity("kinetic", "transl. KE/grain", "µJ/m", 1e6, True),
    Quantity("slip", "wall slip/wall speed", "%", 100.0, False),
)


def mesh_measures(sim, wall_speed):
    """The bulk statistics of the current state, keyed as MESH_QUANTITIES:
    the grains' mean spin (signed, counter-clockwise positive), rotational
    and translational kinetic energy per grain, the centre of mass's angle
    atan2(x, -y) from the downward vertical, the number of wall contacts,
    and the mean |u_t| of the wall contacts over the wall speed (how much
    the grains slide or roll on the wall)."""
    c, n = sim.contact, len(sim.r)
    wall = c.kind == mill.WALL
    g, k = c.i[wall], c.j[wall]
    _, u_t, _, _ = mill.relative_velocity(g, k, 0, c.normal[wall], c.dn[wall], sim.v, sim.w,
                                          sim.r, sim.boundary.velocity)
    com = sim.mass @ sim.x / sim.mass.sum()
    return dict(spin=float(sim.w.mean()), rotational=sim.rotational_energy() / n,
                com_angle=math.degrees(math.atan2(com[0], -com[1])),
                wall_contacts=float(len(g)), kinetic=sim.kinetic_energy() / n,
                slip=float(np.abs(u_t).mean()) / wall_speed if len(g) else 0.0)


@dataclasses.dataclass
class MeshRun:
    """One run of the mesh study: its boundary, history, means and standard
    errors of the MESH_QUANTITIES, cost, or why it stopped."""

    setting: float                # segments (the drum) or segment length, m (the mill)
    carry: bool                   # False: the old, keyed-by-segment history
    nseg: int
    segment_length: float         # mean, m
    mean: dict = None
    noise: dict = None
    seconds_per_second: float = None
    unstable: str = None

    @property
    def history(self):
        return "new" if self.carry else "old"


def run_mesh(scene, state, start, transient, duration, interval, carry, setting):
    """Run ``scene`` from ``state`` at time ``start`` with the carry on or
    off; leave out ``transient``, then sample every ``interval`` for
    ``duration``.  Returns a MeshRun."""
    run = MeshRun(setting, carry, len(scene.ends), scene.segment_length())
    every = max(1, int(round(interval / scene.dt)))
    samples, seconds = [], 0.0
    with wall_history(carry):
        try:
            sim = scene.simulation(without_wall_history(state), time=start)

            def advance(steps):
                nonlocal seconds
                begin = time.perf_counter()
                sim.step(steps)
                seconds += time.perf_counter() - begin
                sim.check_energy()

            leave_out = int(round(transient / scene.dt))
            for _ in range(leave_out // every):
                advance(every)
            advance(leave_out % every)
            for _ in range(max(BATCHES, int(round(duration / (every * scene.dt))))):
                advance(every)
                samples.append(mesh_measures(sim, scene.wall_speed))
        except mill.InstabilityError as err:
            run.unstable = str(err)
            return run
        except ValueError as err:
            run.unstable = f"refused at the start: {err}"
            return run
    run.seconds_per_second = seconds / (sim.view().time - start)
    run.mean, run.noise = {}, {}
    for q in MESH_QUANTITIES:
        run.mean[q.key], run.noise[q.key] = mean_and_noise([s[q.key] for s in samples])
    return run


def mesh_sweep(scenes, state, start, plan_times, settings, on_progress):
    """Both histories at every setting (coarse to fine), from one state.
    Returns the runs, new history first at each setting."""
    runs = []
    for setting in settings:
        for carry in (True, False):
            run = run_mesh(scenes[setting], state, start, *plan_times, carry, setting)
            runs.append(run)
            on_progress(run)
    return runs


def mesh_study(plan, cache_dir, froude=None, parts=("drum", "mill")):
    """The smooth drum at each Froude number and the lifter mill, each
    boundary cut coarse to fine, with the new and the old history.

    Returns a dict: ``drum``, {froude: dict(scene, runs, bed_info)} and
    ``mill``, dict(scene, runs, bed_info, meshes), for the parts asked.
    """
    def progress(run):
        label = (f"{run.nseg} segments" if isinstance(run.setting, int)
                 else f"segments of {run.setting * 1e3:g} mm ({run.nseg})")
        print(f"  {label}, {run.history} history: "
              + ("unstable" if run.unstable else f"{run.seconds_per_second:.0f} s per simulated s"),
              flush=True)

    def bed(scene, warmup, name):
        state, info = cached_state(os.path.join(
            cache_dir, f"{name}-n{len(scene.r)}-{scene.key(warmup)}.npz"),
            len(scene.r), lambda: settle_scene(scene, warmup))
        print(("loaded the bed from " if info["cached"] else "settled and cached the bed in ")
              + f"{info['path']} ({info['settle_steps']} settle steps, then "
              f"{info['warmup']:.3f} s turning; {info['seconds']:.0f} s wall)", flush=True)
        return state, info

    study = {}
    times = (plan.transient, plan.duration, plan.sample_interval)
    if "drum" in parts:
        study["drum"] = {}
        for fr in plan.froude if froude is None else froude:
            scenes = {nseg: drum_scene(plan.grains, fr, nseg) for nseg in plan.polygons}
            finest = scenes[plan.polygons[-1]]
            print(f"smooth drum, Froude {fr:g}:", flush=True)
            state, info = bed(finest, plan.warmup, "mesh-drum")
            runs = mesh_sweep(scenes, state, info["time"], times, plan.polygons, progress)
            study["drum"][fr] = dict(scene=finest, runs=runs, bed_info=info)
    if "mill" in parts:
        meshes, make_meshes = mill_meshes(plan.mill_segments)
        scenes = {length: mill_scene(plan.mill_grains, ends, make_meshes)
                  for length, ends in meshes.items()}
        finest = scenes[plan.mill_segments[-1]]
        print("lifter mill:", flush=True)
        state, info = bed(finest, plan.mill_warmup, "mesh-mill")
        runs = mesh_sweep(scenes, state, info["time"],
                          (plan.mill_transient, plan.mill_duration, plan.sample_interval),
                          plan.mill_segments, progress)
        study["mill"] = dict(scene=finest, runs=runs, bed_info=info, make_meshes=make_meshes)
    return study


def standard_errors_apart(run, reference, quantity):
    """(run - reference) / the standard error of the difference."""
    delta, noise = difference(run, reference, quantity)
    return delta / noise if noise > 0 else (0.0 if delta == 0 else math.inf)


def shown_difference(run, reference, quantity):
    """``difference`` in the unit the tables show: percent for a relative
    quantity, else the quantity's unit (scaled as its values)."""
    delta, noise = difference(run, reference, quantity)
    scale = 1.0 if quantity.relative else quantity.scale
    return delta * scale, noise * scale


def mesh_tables(runs, label):
    """The values (± standard error) and the differences from the finest
    boundary's run with the new history (± the standard error of the
    difference, and how many of them it is), as two Markdown tables."""
    reference = next(r for r in reversed(runs) if r.carry)
    value_rows, difference_rows = [], []
    for run in runs:
        cells = [label(run), run.history, f"{run.nseg}", f"{run.segment_length * 1e3:.3g}"]
        if run.unstable:
            value_rows.append(cells + ["unstable"] + [""] * len(MESH_QUANTITIES))
            difference_rows.append(cells + ["unstable"] + [""] * (len(MESH_QUANTITIES) - 1))
            continue
        value_rows.append(cells + [f"{run.seconds_per_second:.0f}"] + [
            f"{run.mean[q.key] * q.scale:.4g} ± {run.noise[q.key] * q.scale:.2g}"
            for q in MESH_QUANTITIES])
        if reference.unstable or run is reference:
            difference_rows.append(cells + ["ref." if run is reference else "-"]
                                   * len(MESH_QUANTITIES))
            continue
        difference_rows.append(cells + [
            "{:+.3g} ± {:.2g} ({:+.1f})".format(*shown_difference(run, reference, q),
                                                standard_errors_apart(run, reference, q))
            for q in MESH_QUANTITIES])
    head = ["boundary", "history", "segments", "mean length (mm)"]
    values = markdown_table(head + ["wall s/sim s"] + [f"{q.label} ({q.unit})" if q.unit
                                                       else q.label for q in MESH_QUANTITIES],
                            value_rows, text_columns=2)
    differences = markdown_table(
        head + [f"Δ {q.label} ({q.error_unit}; se apart)" if q.error_unit
                else f"Δ {q.label} (se apart)" for q in MESH_QUANTITIES],
        difference_rows, text_columns=2)
    return values, differences


def fine_enough(runs, describe, diameter):
    """Summary lines of one sweep: from which setting on the new history's
    statistics lie within MESH_AGREEMENT standard errors of the finest
    boundary's (and within SIGNIFICANCE, what 2 could miss by chance over
    this many comparisons), and how far the old history's lie from it."""
    new = [r for r in runs if r.carry]
    old = [r for r in runs if not r.carry]
    reference = new[-1]
    if reference.unstable:
        return ["the finest boundary's run is unstable"]

    def worst(run):
        if run.unstable:
            return math.inf, None
        return max((abs(standard_errors_apart(run, reference, q)), q.label)
                   for q in MESH_QUANTITIES)

    def where(run):
        return (f"{describe(run)} ({run.segment_length * 1e3:.3g} mm, "
                f"{run.segment_length / diameter:.2g} mean diameters)")

    lines = []
    comparisons = (len(new) - 1) * len(MESH_QUANTITIES)
    for limit in (MESH_AGREEMENT, SIGNIFICANCE):
        found = coarsest(new, [worst(r)[0] < limit for r in new])
        if found is None or found is reference:
            z, name = worst(new[-2])
            text = f"only the finest ({where(new[-2])} already: {name} {z:.1f} se apart)"
        else:
            kept = new[new.index(found):-1]
            text = f"from {where(found)} on (largest: {max(worst(r) for r in kept)[0]:.1f} se)"
        chance = 1.0 - (1.0 - math.erfc(limit / math.sqrt(2.0))) ** comparisons
        lines.append(f"new history, every statistic within {limit:g} standard errors of "
                     f"{describe(reference)}: {text} ({comparisons} comparisons: one or more "
                     f"would miss by chance with a probability of {100 * chance:.0f} %)")
    for run in old:
        if run.unstable:
            lines.append(f"old history, {describe(run)}: unstable")
            continue
        z, name = worst(run)
        changes = ", ".join(f"{q.label} {shown_difference(run, reference, q)[0]:+.2g}"
                            f"{' ' + q.error_unit if q.error_unit else ''} "
                            f"({standard_errors_apart(run, reference, q):+.1f} se)"
                            for q in MESH_QUANTITIES[:4])
        lines.append(f"old history, {describe(run)}: {changes}; largest {name} {z:.1f} se")
    return lines


def print_mesh(study, plan):
    print("\n## 4. Mesh resolution: the new wall history (a wall contact's spring carried from "
          "segment to segment) against the old (keyed by segment: mill.carry_along_wall "
          "replaced by old_history)")
    for fr, part in study.get("drum", {}).items():
        scene, runs = part["scene"], part["runs"]
        kn, gn, kt, gt, mu = scene.param
        print(f"\n### Smooth drum, Froude {fr:g}: {len(scene.r)} grains, radii "
              f"{RADIUS_RANGE[0] * 1e3:g}-{RADIUS_RANGE[1] * 1e3:g} mm, drum R = "
              f"{np.hypot(*scene.ends[0, 0]) * 1e3:.1f} mm as regular polygons of "
              f"{', '.join(map(str, plan.polygons))} segments (fixed, with the rotation's "
              f"velocity), omega = {scene.omega:.3g} rad/s; kn = {kn:g}, gn = {gn:.3g}, "
              f"kt = {kt:.3g}, gt = {gt:.3g}, mu = {mu:g}, dt = {scene.dt * 1e6:.1f} µs "
              f"(t_c/{MESH_STEPS}); {plan.transient:g} s left out, {plan.duration:g} s "
              f"averaged (every {plan.sample_interval * 1e3:g} ms); ± is the standard error "
              f"({BATCHES} batch means), of a difference in the second table")
        values, differences = mesh_tables(runs, lambda r: f"{r.nseg}-gon")
        print(f"\n{values}\n\nAgainst the {plan.polygons[-1]}-gon with the new history:\n"
              f"{differences}")
    if "mill" in study:
        part = study["mill"]
        scene, runs, mm = part["scene"], part["runs"], part["make_meshes"]
        kn, gn, kt, gt, mu = scene.param
        print(f"\n### Lifter mill (meshes/make_meshes.py: R = {mm.DRUM_RADIUS * 1e3:g} mm, "
              f"{mm.N_LIFTERS} lifters {mm.LIFTER_HEIGHT * 1e3:g} x {mm.LIFTER_WIDTH * 1e3:g} "
              f"mm; shell and lifter segments of at most "
              f"{', '.join(f'{s * 1e3:g}' for s in plan.mill_segments)} mm; turning segments), "
              f"{len(scene.r)} grains, radii {MILL_RADII[0] * 1e3:g}-{MILL_RADII[1] * 1e3:g} "
              f"mm, Froude {MILL_FROUDE:g} (omega = {scene.omega:.3g} rad/s); kn = {kn:g}, "
              f"gn = {gn:.3g}, kt = {kt:.3g}, gt = {gt:.3g}, mu = {mu:g}, dt = "
              f"{scene.dt * 1e6:.1f} µs (t_c/{MESH_STEPS}); {plan.mill_transient:g} s left "
              f"out, {plan.mill_duration:g} s averaged")
        values, differences = mesh_tables(runs, lambda r: f"mill, ≤ {r.setting * 1e3:g} mm")
        print(f"\n{values}\n\nAgainst the finest mesh with the new history:\n{differences}")


def mesh_summary(study):
    lines = []
    for fr, part in study.get("drum", {}).items():
        diameter = part["scene"].diameter
        lines += [f"* smooth drum, Froude {fr:g}, {line}"
                  for line in fine_enough(part["runs"], lambda r: f"{r.nseg}-gon", diameter)]
    if "mill" in study:
        part = study["mill"]
        lines += [f"* lifter mill, {line}" for line in fine_enough(
            part["runs"], lambda r: f"the mesh of {r.setting * 1e3:g} mm segments",
            part["scene"].diameter)]
    return lines


# ========================================================= 5. slip reset ===

@dataclasses.dataclass(frozen=True)
class ResetPlan:
    """The sizes of the slip-reset part (the full one or ``--quick``)."""

    starts: int                   # independent starts of every case and reset
    transient: float              # s from the release on the lattice, left out
    duration: float               # s measured after it
    sample_interval: float        # s between samples


RESET_FULL = ResetPlan(starts=4, transient=1.0, duration=2.0, sample_interval=5e-3)
RESET_QUICK = ResetPlan(starts=2, transient=0.03, duration=0.05, sample_interval=5e-3)
RESET_AGREEMENT = 2.0             # standard errors of spring - brief: "no difference seen"

ResetCase = collections.namedtuple("ResetCase", "name mesh froude")
ResetCase.__doc__ = """A scene of the slip-reset part: its ``name`` for the
tables, its ``mesh`` (a file in meshes/) and Froude number."""

RESET_CASES = (ResetCase("smooth drum", "drum.msh", 0.1),
               ResetCase("smooth drum", "drum.msh", 1.0),
               ResetCase("lifter mill", "mill.msh", 0.3))

RESET_QUANTITIES = (
    Quantity("angle_com", "angle_com", "°", 1.0, False),
    Quantity("power", "power draw", "W/m", 1.0, False),
    Quantity("energy", "KE", "mJ/m", 1e3, False),
    Quantity("slip", "wall slip/wall speed", "%", 100.0, False),
)


def reset_scene(case, slip_reset, start):
    """Start ``start`` of ``case`` with ``slip_reset``, as ``millRun.py
    --mesh meshes/<mesh> --froude FR --slip-reset RESET --repeats K`` makes
    its start k: millRun's defaults otherwise (grains, law, dt = t_c/30),
    the radii drawn with seed k and the lattice jittered by
    ``millRun.REPEAT_JITTER`` of RMAX, the grains at rest.

    Returns
    -------
    scene : mill.Scene.  state : mill.State at t = 0.
    """
    import millRun
    args = millRun.parse_args(["--mesh", os.path.join(ROOT, "meshes", case.mesh),
                               "--froude", f"{case.froude!r}", "--slip-reset", slip_reset,
                               "--seed", str(start), "--no-stress"])
    # millRun's sweep gives a start of --repeats the same jitter.
    try:
        return millRun.build_scene(args, jitter=millRun.REPEAT_JITTER)
    except millRun.RunError as err:
        raise StudyError(f"{case.mesh} at Froude {case.froude:g}: {err}") from None


def wall_slip_by_scene(sim, scenes):
    """Each scene's mean |u_t| over its wall contacts, m/s, (scenes,) (NaN
    for a scene without one): u_t the tangential velocity of the grain's
    contact point relative to the wall's (``mill.relative_velocity``, with
    the segment velocities the law itself used), as part 4's wall slip.
    ``sim``: an ``Ensemble``'s Simulation, whose ``scene`` numbers each
    grain's scene."""
    c = sim.contact
    wall = c.kind == mill.WALL
    g, k = c.i[wall], c.j[wall]
    _, u_t, _, _ = mill.relative_velocity(g, k, 0, c.normal[wall], c.dn[wall], sim.v, sim.w,
                                          sim.r, sim.boundary.velocity)
    owner = sim.scenes.of_grain.take(g)
    count = np.bincount(owner, minlength=scenes)
    total = np.bincount(owner, np.abs(u_t), minlength=scenes)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def reset_measures(member, slip, wall_speed):
    """The RESET_QUANTITIES of one scene now: ``mill.observables``'
    angle_com (degrees) and power draw (W/m), the kinetic energy
    (translational + rotational, J/m) and the wall slip ``slip`` (m/s)
    over ``wall_speed`` (omega R, m/s)."""
    centre = mill.centre_of_mass(member.mass, member.x)
    return dict(angle_com=math.degrees(mill.repose_angle_from_centre(centre)),
                power=member.power_draw(),
                energy=member.kinetic_energy() + member.rotational_energy(),
                slip=slip / wall_speed)


@dataclasses.dataclass
class ResetStart:
    """One start of one case: the time means of the RESET_QUANTITIES over
    the window; the energy the law made (``law_balance``), its signed
    balance ``sim.law_energy`` and the energy dissipated (the energy
    balance's), over the whole run and over the window; and the first
    failure of millRun's energy check."""

    mean: dict = None
    law_made: float = None             # J/m, made by the law (law_balance), at the end
    law_energy: float = None           # J/m, sim.law_energy (signed balance) at the end
    dissipated: float = None           # J/m, at the end (since the release)
    window_law_made: float = None      # J/m, made by the law in the window
    window_law_energy: float = None    # J/m, of sim.law_energy in the window
    window_dissipated: float = None    # J/m, in the window
    check_failed: float = None         # s: when member.check_energy() first raised
    check_by_law: bool = None          # its message blames the brief's reset
    unstable: str = None               # the Ensemble's InstabilityError


@dataclasses.dataclass
class ResetRun:
    """A case with one slip reset, over its starts: means and standard
    errors across the starts that finished."""

    case: ResetCase
    slip_reset: str
    scene: object                      # mill.Scene of start 0
    starts: list = dataclasses.field(default_factory=list)   # of ResetStart
    seconds_per_second: float = None   # of the whole ensemble the case ran in
    dt: float = None                   # s, the ensemble's step

    @property
    def finished(self):
        return [s for s in self.starts if s.unstable is None]

    def value(self, key):
        """``across_starts`` of ``key`` (a RESET_QUANTITIES key, or a
        ResetStart attribute) over the finished starts."""
        return across_starts([s.mean[key] if key in s.mean else getattr(s, key)
                              for s in self.finished])

    def ratio(self, numerator, denominator):
        """``across_starts`` of numerator/denominator (two ResetStart
        attributes), in percent, over the finished starts."""
        return across_starts([100.0 * getattr(s, numerator) / getattr(s, denominator)
                              for s in self.finished])


def across_starts(values):
    """The mean of one value per independent start and its standard error
    across them, std(ddof=1)/sqrt(k), over the finite ones (NaN with fewer
    than two)."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if len(values) == 0:
        return math.nan, math.nan
    noise = values.std(ddof=1) / math.sqrt(len(values)) if len(values) > 1 else math.nan
    return float(values.mean()), float(noise)


@contextlib.contextmanager
def law_balance():
    """Within it, every call of ``mill.tangential_energy_balance`` (the
    Simulation's one per step) also leaves, in the dict it yields under
    "made", the energy the tangential law made at each contact in that
    step: the positive part of its energy balance

        W = ft u_t dt + kt (dt_new^2 - dt_old^2) / 2,

    the work of its force on the slip over the step plus the change of the
    spring's energy (dt_old the spring before the step, dt_new after it,
    the reset included): the balance the Simulation sums, signed, into
    ``law_energy``.  Without the cap W = -kt u_t^2 dt^2/2 - gt u_t^2 dt
    <= 0 exactly (the spring's update loses, never makes); capped, W > 0
    only where the reset put more into the spring than the capped force
    took from the slip.  The signed sum nets that creation against the
    sliding's and the dashpots' losses, which are far larger; the positive
    parts keep it alone.  The balance the Simulation sums is computed
    unchanged; each contact's own is the same formula with ``np.multiply``.
    """
    balance_of = mill.tangential_energy_balance
    last = {}

    def balanced(ft, u_t, time_step, kt, old, new, dot=np.dot):
        each = balance_of(ft, u_t, time_step, kt, old, new, np.multiply)  # (per contact)
        last["made"] = np.maximum(each, 0.0)
        return balance_of(ft, u_t, time_step, kt, old, new, dot)

    mill.tangential_energy_balance = balanced
    try:
        yield last
    finally:
        mill.tangential_energy_balance = balance_of


def run_resets(plan, slip_reset):
    """Every case's plan.starts starts with ``slip_reset``, stepped together
    as one ``mill.Ensemble`` (its scenes share the law; the time step is
    the smallest of the scenes' own), one step at a time so that the
    energy the law made (``law_balance``) is added to each scene's count
    after every step.  Each start is released from its lattice at t = 0,
    runs plan.transient, then is sampled every plan.sample_interval for
    plan.duration.  millRun checks a run's energy at every frame and stops
    it when it fails; here the check's first failure is recorded and the
    run goes on, so that what the brief's reset does is measured rather
    than cut short.

    Returns
    -------
    list of ResetRun, one per RESET_CASES.
    """
    runs, scenes, states, keys = [], [], [], []
    for c, case in enumerate(RESET_CASES):
        built = [reset_scene(case, slip_reset, k) for k in range(plan.starts)]
        runs.append(ResetRun(case, slip_reset, built[0][0],
                             [ResetStart() for _ in range(plan.starts)]))
        for k, (scene, state) in enumerate(built):
            scenes.append(scene)
            states.append(state)
            keys.append((c, k))
    # One time step for every scene, the smallest of their own (as the
    # tables in .readme/accuracy.md were made): the cases differ by their law.
    dt = min(float(scene.dt) for scene in scenes)
    scenes = [scene._replace(dt=dt) for scene in scenes]
    ensemble = mill.Ensemble(scenes, states, keys=keys)
    wall_speed = {key: abs(float(scene.omega)) * scene.drum_radius
                  for key, scene in zip(keys, scenes)}
    every = max(1, int(round(plan.sample_interval / dt)))
    leave_out = int(round(plan.transient / dt))
    samples = {key: [] for key in keys}
    made = np.zeros(len(keys))                 # J/m, by the law, per key (in ``keys``' order)
    stepping = 0.0

    def start_of(key):
        return runs[key[0]].starts[key[1]]

    def running():
        """The rows of ``made`` of the scenes still in, in the ensemble's order."""
        return np.array([keys.index(key) for key in ensemble.keys], dtype=np.intp)

    rows = running()

    def advance(steps, last):
        nonlocal stepping, rows
        begin = time.perf_counter()
        for _ in range(steps):
            if not ensemble.keys:
                break
            lost = ensemble.step(1)
            for key, err in lost.items():
                start_of(key).unstable = str(err)
            if lost:
                rows = running()
            sim = ensemble.sim
            if len(last["made"]) != len(sim.contact.i):
                raise StudyError("the law's energy balance does not match the step's contacts: "
                                 "mill.Simulation calls the law otherwise than law_balance "
                                 "assumes (once per step, on the contacts it keeps)")
            made[rows] += np.bincount(sim.scenes.of_grain.take(sim.contact.i), last["made"],
                                      minlength=len(rows))
        stepping += time.perf_counter() - begin

    def members():
        """The scenes still running, each checked as millRun checks a frame."""
        for key in list(ensemble.keys):
            member = ensemble.view(key)
            start = start_of(key)
            if start.check_failed is None:
                try:
                    member.check_energy()
                except mill.InstabilityError as err:
                    start.check_failed = member.time
                    start.check_by_law = "the law created it" in str(err)
            yield key, member

    def counts(member, key):
        return made[keys.index(key)], member.law_energy, member.dissipated_energy()

    with law_balance() as last:
        for _ in range(leave_out // every):
            advance(every, last)
            for _ in members():
                pass
        advance(leave_out % every, last)
        at_window = {key: counts(member, key) for key, member in members()}
        for _ in range(max(BATCHES, int(round(plan.duration / (every * dt))))):
            advance(every, last)
            if not ensemble.keys:  # every start unstable
                break
            position = {key: s for s, key in enumerate(ensemble.keys)}
            slip = wall_slip_by_scene(ensemble.sim, len(ensemble.keys))
            for key, member in members():
                samples[key].append(reset_measures(member, slip[position[key]],
                                                   wall_speed[key]))
    for key, member in members():
        start = start_of(key)
        start.mean = {q.key: float(np.nanmean([s[q.key] for s in samples[key]]))
                      for q in RESET_QUANTITIES}
        start.law_made, start.law_energy, start.dissipated = counts(member, key)
        start.window_law_made, start.window_law_energy, start.window_dissipated = (
            end - begin for end, begin in zip(counts(member, key), at_window[key]))
    for run in runs:
        run.seconds_per_second, run.dt = stepping / (ensemble.steps * dt), dt
    return runs


def reset_study(plan):
    """Both slip resets on every case.  Returns {reset: [ResetRun per case]}."""
    study = {}
    for slip_reset in mill.SLIP_RESETS:
        began = time.perf_counter()
        study[slip_reset] = runs = run_resets(plan, slip_reset)
        lost = sum(len(run.starts) - len(run.finished) for run in runs)
        print(f"  slip reset {slip_reset}: {len(RESET_CASES)} cases x {plan.starts} starts in "
              f"one ensemble, {runs[0].seconds_per_second:.0f} wall s per simulated s "
              f"({time.perf_counter() - began:.0f} s wall)"
              + (f"; {lost} starts unstable" if lost else ""), flush=True)
    return study


def reset_difference(spring, brief, key):
    """spring - brief of ``key`` and its standard error, sqrt(se_s^2 +
    se_b^2) (the starts of the two are independent runs)."""
    (a, se_a), (b, se_b) = spring.value(key), brief.value(key)
    return a - b, math.hypot(se_a, se_b)


def case_label(case):
    return f"{case.name}, Fr {case.froude:g}"


def plus_minus(value, noise, sign=""):
    """``value ± noise``, the noise to two significant digits and the value
    to as many decimals (no exponents: the columns stay readable)."""
    decimals = (max(0, 1 - math.floor(math.log10(noise)))
                if math.isfinite(noise) and noise > 0 else None)
    if decimals is None or decimals > 6:  # no noise, or round-off's: significant digits
        return f"{value:{sign}.3g} ± {noise:.2g}"
    return f"{value:{sign}.{decimals}f} ± {noise:.{decimals}f}"


def check_note(run):
    """How many starts millRun's energy check would have stopped, when, and
    whether it blamed the brief's reset."""
    failed = [s for s in run.finished if s.check_failed is not None]
    if not failed:
        return f"passes ({len(run.finished)}/{len(run.finished)})"
    by_law = sum(bool(s.check_by_law) for s in failed)
    return (f"fails {len(failed)}/{len(run.finished)} (from t = "
            f"{min(s.check_failed for s in failed):.2f} s; {by_law} by the reset)")


def reset_tables(study):
    """The values (mean ± standard error across starts) of every case and
    reset, and the differences spring - brief (± the standard error of the
    difference, how many of them it is), as two Markdown tables."""
    value_rows, difference_rows = [], []
    for c, case in enumerate(RESET_CASES):
        for slip_reset in mill.SLIP_RESETS:
            run = study[slip_reset][c]
            cells = [case_label(case), slip_reset, f"{len(run.finished)}/{len(run.starts)}"]
            if not run.finished:
                value_rows.append(cells + ["unstable"] + [""] * (len(RESET_QUANTITIES) + 3))
                continue
            value_rows.append(cells + [
                plus_minus(*(v * q.scale for v in run.value(q.key))) for q in RESET_QUANTITIES]
                + [plus_minus(*run.value("law_made")),
                   plus_minus(*run.ratio("law_made", "dissipated")),
                   plus_minus(*run.value("law_energy")),
                   check_note(run)])
        spring, brief = study["spring"][c], study["brief"][c]
        if not (spring.finished and brief.finished):
            difference_rows.append([case_label(case)] + ["-"] * (len(RESET_QUANTITIES) + 1))
            continue
        cells, beyond = [case_label(case)], []
        for q in RESET_QUANTITIES:
            delta, noise = reset_difference(spring, brief, q.key)
            z = delta / noise if noise > 0 else math.nan
            cells.append(f"{plus_minus(delta * q.scale, noise * q.scale, '+')} ({z:+.1f})")
            if not abs(z) <= RESET_AGREEMENT:
                beyond.append(f"{q.label} ({z:+.1f} se)")
        cells.append("all" if not beyond else "not: " + ", ".join(beyond))
        difference_rows.append(cells)
    values = markdown_table(
        ["case", "reset", "starts"] + [f"{q.label} ({q.unit})" for q in RESET_QUANTITIES]
        + ["made by the law (J/m)", "of dissipated (%)", "sim.law_energy (J/m)",
           "millRun's energy check"],
        value_rows, text_columns=2)
    differences = markdown_table(
        ["case"] + [f"Δ {q.label} ({q.unit}; se apart)" for q in RESET_QUANTITIES]
        + [f"within {RESET_AGREEMENT:g} se"], difference_rows, text_columns=1)
    return values, differences


def print_resets(study, plan):
    first = study["brief"][0]
    scene = first.scene
    kn, gn, kt, gt, mu = (float(p) for p in scene.param)
    rmin, rmax = float(scene.radius.min()), float(scene.radius.max())
    grains = ", ".join(str(len(run.scene.radius)) for run in study["brief"])
    own_dt = ", ".join(f"{float(run.scene.dt) * 1e6:.3g}" for run in study["brief"])
    print(f"\n## 5. Slip reset: the spring's reset when the Coulomb cap acts, \"brief\" "
          f"(dt = -(ft + gt u_t)/kt) against \"spring\" (dt = -sign(ft) min(mu fn/kt, |dt|))")
    print(f"\nmillRun's default scenes (meshes/drum.msh: a smooth 252-gon, fixed segments; "
          f"meshes/mill.msh: six lifters, turning segments; R = {scene.drum_radius * 1e3:g} "
          f"mm), {grains} grains (start 0; radii {rmin * 1e3:.2g}-{rmax * 1e3:.2g} mm), "
          f"kn = {kn:g}, gn = {gn:.3g}, kt = {kt:.3g}, gt = {gt:.3g}, mu = {mu:g}; one "
          f"ensemble per reset at dt = {first.dt * 1e6:.3g} µs, the smallest of its scenes' "
          f"own t_c/30 ({own_dt} µs).  {plan.starts} independent starts per case (millRun's "
          f"--repeats: seed k, lattice jitter), each released at rest, {plan.transient:g} s "
          f"left out, {plan.duration:g} s averaged (every {plan.sample_interval * 1e3:g} ms).  "
          f"± is the standard error across the starts (std/sqrt(k)), of a difference "
          f"sqrt(se1^2 + se2^2); in brackets, how many of them the difference is.  KE: "
          f"translational + rotational, whole charge; wall slip: the wall contacts' mean "
          f"|u_t| over omega R.  Energies over the whole run, from the release: the energy "
          f"the tangential law made (the positive parts of its per-contact, per-step "
          f"balance ft u_t dt + kt (dt_new^2 - dt_old^2)/2), also over the energy "
          f"dissipated (the energy balance's), and sim.law_energy, the signed sum of that "
          f"balance (<= 0 for a passive law).  millRun's energy check: check_energy at "
          f"every sample (millRun stops a run at its first failure).")
    values, differences = reset_tables(study)
    print(f"\n{values}\n\nspring - brief:\n{differences}")
    for slip_reset in mill.SLIP_RESETS:
        for run in study[slip_reset]:
            for k, start in enumerate(run.starts):
                if start.unstable:
                    print(f"  {case_label(run.case)}, {slip_reset}, start {k}: unstable: "
                          f"{start.unstable}")


def reset_summary(study):
    """One line per case: whether spring and brief differ, and what the
    brief's resets made, in the window (the steady flow)."""
    lines = []
    for c, case in enumerate(RESET_CASES):
        spring, brief = study["spring"][c], study["brief"][c]
        if not (spring.finished and brief.finished):
            lines.append(f"* {case_label(case)}: unstable runs, no comparison")
            continue
        apart = []
        for q in RESET_QUANTITIES:
            delta, noise = reset_difference(spring, brief, q.key)
            if not abs(delta) <= RESET_AGREEMENT * noise:
                apart.append(f"{q.label} {plus_minus(delta * q.scale, noise * q.scale, '+')} "
                             f"{q.unit}")
        made = plus_minus(*brief.ratio("window_law_made", "window_dissipated"))
        spring_made = plus_minus(*spring.ratio("window_law_made", "window_dissipated"))
        balance = {reset: plus_minus(*study[reset][c].ratio("window_law_energy",
                                                            "window_dissipated"))
                   for reset in mill.SLIP_RESETS}
        lines.append(
            f"* {case_label(case)}: in the window the brief's law made {made} % of the energy "
            f"dissipated (spring's {spring_made} %; sim.law_energy, the signed balance, "
            f"{balance['brief']} % with brief, {balance['spring']} % with spring); "
            f"spring - brief "
            + (f"within {RESET_AGREEMENT:g} standard errors in every quantity" if not apart
               else f"beyond {RESET_AGREEMENT:g} standard errors: " + "; ".join(apart))
            + f"; millRun's energy check with brief {check_note(brief)}, with spring "
            f"{check_note(spring)}")
    return lines


# ================================================================ summary ===

def coarsest(settings, passes):
    """The coarsest setting from which on every finer one passes too (the
    lists go coarse to fine), or None when even the finest fails."""
    found = None
    for setting, ok in zip(reversed(settings), reversed(passes)):
        if not ok:
            break
        found = setting
    return found


def collision_summary(collisions):
    """Per collision measure and case: the coarsest k within
    COLLISION_TOLERANCE at every start phase, and for the phase mean (what
    a bed of many impacts at random phases sees), with the cost in steps."""
    lines = []
    for field, label in COLLISION_FIELDS:
        for case in ("undamped", "damped"):
            rows = collisions[case]["rows"]
            ks = [row.steps_per_contact for row in rows]
            found = []
            for name, error in (("every start phase", CollisionRow.worst),
                                ("the phase mean", lambda row, f: abs(row.errors(f).mean()))):
                k = coarsest(ks, [error(row, field) <= COLLISION_TOLERANCE for row in rows])
                found.append(f"{name} from t_c/{k} on ({k / KN_SWEEP_STEPS:.2g}x the steps "
                             f"of t_c/{KN_SWEEP_STEPS})" if k else f"{name} nowhere")
            lines.append(f"* collision, {case} {label} within {COLLISION_TOLERANCE:g} %: "
                         + "; ".join(found)
                         + f"; worst error at t_c/{ks[0]}: {rows[0].worst(field):.2g} %")
    return lines


def sweep_summary(sweep, quantity, tolerance, baseline):
    """One summary line: the coarsest setting of ``sweep`` from which on no
    run's ``quantity`` differs from the reference's by more than
    ``tolerance`` beyond its noise, with its cost against ``baseline`` (a
    DrumRun, or None).

    A run *differs* when its error exceeds the tolerance and SIGNIFICANCE
    times its noise (the standard error of the difference); an error above
    the tolerance but within that is *unresolved*: runs this short cannot
    tell.
    """
    reference, unit = sweep.reference, quantity.error_unit
    what = (f"* drum, {quantity.label} (tolerance {tolerance:g} {unit}, against "
            f"{sweep.label(reference)}): ")
    if reference.unstable:
        return what + "the reference run is unstable"
    errors = {id(r): r.error(quantity, reference) for r in sweep.runs if not r.unstable}

    def differs(run):
        err, noise = errors[id(run)]
        return abs(err) > tolerance and abs(err) > SIGNIFICANCE * noise

    settings = [sweep.setting(r) for r in sweep.runs]
    best = coarsest(settings, [not r.unstable and not differs(r) for r in sweep.runs])
    if best is None or best == sweep.setting(reference):
        finer = sweep.runs[-2]
        return what + (f"{sweep.label(finer)} already " + (
            "is unstable" if finer.unstable else
            "differs by {:+.2f} ± {:.2f} {}".format(*errors[id(finer)], unit)))
    kept = sweep.runs[settings.index(best):-1]
    largest = max(abs(errors[id(r)][0]) for r in kept)
    noise = max(errors[id(r)][1] for r in kept)
    unresolved = [sweep.label(r) for r in kept if abs(errors[id(r)][0]) > tolerance]
    run = kept[0]
    line = what + (f"consistent from {sweep.label(run)} on (largest |error| {largest:.2f} {unit},"
                   f" noise up to ± {noise:.2f} {unit}")
    line += (f"; above the tolerance but within {SIGNIFICANCE:g} times the noise: "
             f"{', '.join(unresolved)})" if unresolved else ")")
    if not sweep.by_kn:
        line += f"; {best / KN_SWEEP_STEPS:.2f}x the steps of t_c/{KN_SWEEP_STEPS}"
    if baseline is not None:
        line += (f"; {run.seconds_per_second / baseline.seconds_per_second:.2f}x the wall time "
                 f"of t_c/{KN_SWEEP_STEPS} at kn = {REFERENCE_KN:g}")
    if SIGNIFICANCE * noise > tolerance:
        line += (". The noise is as large as the tolerance: longer runs would be needed to "
                 "resolve it")
    return line


def summary_lines(collisions, drum):
    """The "which settings buy which accuracy" lines, from the numbers (of
    the parts that ran: either may be None)."""
    lines = collision_summary(collisions) if collisions is not None else []
    if drum is None:
        return lines
    # Cost baseline: t_c/30, millRun's default step, at the reference kn.
    baseline = next((r for r in drum["kn"].runs if r.kn == REFERENCE_KN and not r.unstable),
                    None)
    for name in ("dt", "kn"):
        for key, tolerance in DRUM_TOLERANCES.items():
            quantity = next(q for q in QUANTITIES if q.key == key)
            lines.append(sweep_summary(drum[name], quantity, tolerance, baseline))
    kn_runs = drum["kn"].runs
    kn = coarsest([r.kn for r in kn_runs],
                  [not r.unstable and 100.0 * r.peak_overlap <= OVERLAP_LIMIT for r in kn_runs])
    lines.append(f"* drum, peak overlap below {OVERLAP_LIMIT:g} % of a radius: "
                 + (f"from kn = {kn:g} on" if kn is not None else "at none of these kn"))
    for name in ("dt", "kn"):
        for run in drum[name].runs:
            if run.unstable:
                lines.append(f"* drum, {drum[name].label(run)}: unstable: {run.unstable}")
                if name == "kn":
                    lines[-1] += softness_note(drum[name], run)
    return lines


def softness_note(sweep, run):
    """For an unstable run of the stiffness sweep: the peak overlap the
    stable runs' power law kn^p predicts at its kn, against the
    Simulation's overlap limit; an empty string when it cannot tell."""
    stable = [r for r in sweep.runs if not r.unstable]
    if len(stable) < 2:
        return ""
    power, log_scale = np.polyfit(np.log([r.kn for r in stable]),
                                  np.log([r.peak_overlap for r in stable]), 1)
    predicted = math.exp(log_scale + power * math.log(run.kn))
    limit = inspect.signature(mill.Simulation).parameters["overlap_limit"].default
    if predicted < limit:
        return ""
    return (f".  The stable runs' peak overlaps go as kn^{power:.2f} and extrapolate to "
            f"{100 * predicted:.0f} % of a radius here, beyond the Simulation's overlap_limit "
            f"({100 * limit:.0f} %): the grains are too soft for this bed, whatever the time "
            "step")


# ================================================================= figure ===

def preset_steps():
    """millRun's time-step presets as (label, steps per t_c, colour), its
    default among them (the figure marks them)."""
    import millRun
    presets = [(f"--accuracy {name}", preset.steps) for name, preset in millRun.ACCURACY.items()]
    presets.append(("default", millRun.DEFAULT_STEPS))
    colours = {"--accuracy bulk": "tab:green", "--accuracy collision": "tab:purple"}
    return [(label, k, colours.get(label, "0.35")) for label, k in sorted(presets,
                                                                         key=lambda p: p[1])]


def drum_cost(sweep):
    """k -> the drum's wall s per simulated s at dt = t_c/k (kn =
    REFERENCE_KN), measured where the time-step sweep ran k, else from a
    power law fitted to the sweep (returns cost, measured)."""
    runs = [r for r in sweep.runs if not r.unstable]
    measured = {r.steps_per_contact: r.seconds_per_second for r in runs}
    if len(runs) >= 2:
        slope, offset = np.polyfit(np.log(list(measured)), np.log(list(measured.values())), 1)
    else:
        slope, offset = 1.0, math.log(next(iter(measured.values()), 1.0))

    def cost(k):
        if k in measured:
            return measured[k], True
        return math.exp(offset + slope * math.log(k)), False
    return cost


def mark_presets(ax, cost):
    """Vertical lines at the drum cost of millRun's presets and default."""
    for label, k, colour in preset_steps():
        x, _ = cost(k)
        ax.axvline(x, color=colour, lw=6, alpha=0.25, zorder=-2)
        ax.text(x, 0.99, f"{label} (t_c/{k})", color=colour, fontsize=8, rotation=90,
                transform=ax.get_xaxis_transform(), ha="center", va="top",
                bbox=dict(fc="white", ec="none", alpha=0.7, pad=1))


def plain_log_ticks(axis):
    """Log-axis tick labels as plain numbers (0.5, 2, 30: not 5x10^-1)."""
    from matplotlib import ticker
    plain = ticker.FuncFormatter(lambda value, _: f"{value:.3g}")
    axis.set_major_formatter(plain)
    axis.set_minor_formatter(ticker.FuncFormatter(
        lambda value, _: f"{value:.3g}" if f"{value:.1g}"[0] in "25" else ""))


def label_points(ax, xs, ys, labels, colour):
    for x, y, text in zip(xs, ys, labels):
        ax.annotate(text, (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7,
                    color=colour)


def plot_collisions(ax, collisions, cost):
    """The damped collision's worst |error| over the start phases (and the
    restitution's phase mean) against the drum's cost at the same step."""
    rows = collisions["damped"]["rows"][:-1]  # without the converged row
    ks = [row.steps_per_contact for row in rows]
    xs = np.array([cost(k)[0] for k in ks])
    estimated = [not cost(k)[1] for k in ks]
    for (field, worst, label), marker, colour in zip(
            (("e", True, "restitution, worst start phase"),
             ("e", False, "restitution, mean over start phases"),
             ("duration", True, "contact duration, worst start phase")),
            "osd", ("tab:blue", "tab:cyan", "tab:orange")):
        ys = np.array([row.worst(field) if worst else abs(row.errors(field).mean())
                       for row in rows])
        ax.plot(xs, ys, "-", color=colour, marker=marker, label=label)
        if any(estimated):
            ax.plot(xs[estimated], ys[estimated], marker, color="white", mec=colour, ms=5)
        if field == "e" and worst:
            label_points(ax, xs, ys, [f"t_c/{k}" for k in ks], colour)
    ax.axhline(COLLISION_TOLERANCE, color="k", lw=0.8, ls="--",
               label=f"{COLLISION_TOLERANCE:g} % (the collision preset's aim)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set(xlabel="drum wall s per simulated s at that step (open: interpolated)",
           ylabel="|error| (%)",
           title=f"(a) two-grain collision, damped (e = {RESTITUTION:g}): error vs cost")
    mark_presets(ax, cost)
    plain_log_ticks(ax.xaxis)
    plain_log_ticks(ax.yaxis)
    ax.legend(fontsize=7, loc="lower left")


def preset_text(ax, collisions, drum):
    """What each of millRun's presets and its default measured, as text."""
    ax.axis("off")
    rows = {row.steps_per_contact: row for row in collisions["damped"]["rows"]}
    sweep = drum["dt"]
    ref = sweep.reference
    runs = {r.steps_per_contact: r for r in sweep.runs if not r.unstable}
    lines = []
    for label, k, colour in preset_steps():
        text = [f"{label}: dt = t_c/{k}"]
        if k in rows:
            row = rows[k]
            text.append(f"  collision: restitution {row.errors('e').mean():+.2f} ± "
                        f"{row.errors('e').std():.2f} % (worst {row.worst('e'):.2g} %),")
            text.append(f"    duration {row.errors('duration').mean():+.2f} % (worst "
                        f"{row.worst('duration'):.2g} %)")
        run = runs.get(k)
        if run is not None and not ref.unstable:
            if run is ref:
                text.append(f"  drum: the reference; {run.seconds_per_second:.0f} wall s per "
                            "simulated s")
            else:
                parts = ["{} {:+.2f} ± {:.2f} {}".format(q.label, *run.error(q, ref),
                                                         q.error_unit)
                         for q in QUANTITIES if q.key in DRUM_TOLERANCES]
                text.append(f"  drum vs {sweep.label(ref)} "
                            f"({run.seconds_per_second / ref.seconds_per_second:.2f}x its "
                            "wall time):")
                text += [f"    {part}" for part in parts]
        lines.append(("\n".join(text), colour))
    y = 0.9
    ax.text(0.0, 1.0, "(f) millRun's presets, as measured here\n(collision: ± over the start "
                      "phases; drum: ± standard error)", fontsize=9.5, va="top",
            transform=ax.transAxes)
    for text, colour in lines:
        ax.text(0.0, y - 0.02, text, fontsize=8.5, va="top", color=colour,
                transform=ax.transAxes, family="monospace")
        y -= 0.037 * (text.count("\n") + 1) + 0.04


def plot_drum(ax, drum, keys, unit, title, tolerance):
    """Differences of the drum's bulk measures ``keys`` (all in ``unit``)
    from their sweep's reference, ± the standard error of the difference,
    against the wall time per simulated second: the time-step sweep filled,
    the stiffness sweep open."""
    quantities = [q for q in QUANTITIES if q.key in keys]
    colours = ("tab:blue", "tab:orange")
    for sweep, filled in ((drum["dt"], True), (drum["kn"], False)):
        ref = sweep.reference
        if ref.unstable:
            continue
        runs = [r for r in sweep.runs if not r.unstable]
        xs = np.array([r.seconds_per_second for r in runs])
        offsets = (1 / 1.03, 1.03) if len(quantities) > 1 else (1.0,)
        for q, colour, offset in zip(quantities, colours, offsets):
            err = np.array([(0.0, 0.0) if r is ref else r.error(q, ref) for r in runs])
            what = (f"time step (kn = {REFERENCE_KN:g}; vs t_c/{ref.steps_per_contact}; "
                    f"{len(ref.replicas)} start states)" if filled else
                    f"stiffness (t_c/{KN_SWEEP_STEPS}; vs kn = {ref.kn:g}; "
                    f"{len(ref.replicas)} start state{'s' if len(ref.replicas) > 1 else ''})")
            ax.errorbar(xs * offset, err[:, 0], yerr=err[:, 1], color=colour, capsize=2,
                        marker="o" if filled else "s", ls="-" if filled else ":",
                        mfc=colour if filled else "white", label=f"Δ {q.label}, {what}")
            if q is quantities[0]:
                label_points(ax, xs * offset, err[:, 0],
                             [sweep.label(r).replace("kn = ", "kn ") for r in runs], colour)
    ax.axhspan(-tolerance, tolerance, color="0.92", zorder=-1)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xscale("log")
    ax.set(xlabel="wall s per simulated s (the 400-grain drum)",
           ylabel=f"difference from the reference ({unit}), ± standard error", title=title)
    plain_log_ticks(ax.xaxis)
    ax.legend(fontsize=7, loc="lower left")


def plot_overlap(ax, drum):
    """The peak overlap against the wall time: the stiffness's trade."""
    for sweep, marker, colour in ((drum["dt"], "o", "tab:blue"), (drum["kn"], "s", "tab:red")):
        runs = [r for r in sweep.runs if not r.unstable]
        xs = [r.seconds_per_second for r in runs]
        ys = [100 * r.peak_overlap for r in runs]
        ax.plot(xs, ys, "-", marker=marker, color=colour,
                label="time step" if sweep is drum["dt"] else "stiffness")
        label_points(ax, xs, ys, [sweep.label(r).replace("kn = ", "kn ") for r in runs], colour)
        for r in sweep.runs:
            if r.unstable:
                ax.annotate(f"{sweep.label(r)}: unstable", (0.02, 0.95), xycoords="axes fraction",
                            fontsize=7, color=colour, va="top")
    ax.axhline(OVERLAP_LIMIT, color="k", lw=0.8, ls="--", label=f"{OVERLAP_LIMIT:g} % of a radius")
    ax.set(xscale="log", yscale="log", xlabel="wall s per simulated s (the 400-grain drum)",
           ylabel="peak overlap / radius (%)", title="(e) drum: the largest overlap vs cost")
    plain_log_ticks(ax.xaxis)
    plain_log_ticks(ax.yaxis)
    ax.legend(fontsize=7, loc="upper right")


def save_figure(path, collisions, drum):
    """The trade as a PNG at ``path``: error against wall time per
    simulated second, one point per setting, a panel per unit."""
    import matplotlib
    matplotlib.use("Agg")  # no display needed
    import matplotlib.pyplot as plt

    cost = drum_cost(drum["dt"])
    fig, axes = plt.subplots(2, 3, figsize=(19, 11.5))
    plot_collisions(axes[0, 0], collisions, cost)
    tolerance = DRUM_TOLERANCES
    plot_drum(axes[0, 1], drum, ("angle", "com_angle"), "deg",
              "(b) drum: angles (repose, centre of mass) vs cost", tolerance["angle"])
    plot_drum(axes[0, 2], drum, ("energy",), "%", "(c) drum: kinetic energy vs cost",
              tolerance["energy"])
    plot_drum(axes[1, 0], drum, ("com_distance",), "%",
              "(d) drum: centre-of-mass distance from the axis vs cost",
              tolerance["com_distance"])
    plot_overlap(axes[1, 1], drum)
    for ax in axes.flat[1:5]:
        mark_presets(ax, cost)
    preset_text(axes[1, 2], collisions, drum)
    fig.suptitle("Accuracy against speed: each point a setting (filled: the time step; open: "
                 "the stiffness); shaded, the tolerance; vertical bands, millRun's time-step "
                 "presets and default", fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    try:
        fig.savefig(path, dpi=90)
    except OSError as err:
        raise StudyError(f"cannot write the figure {path}: {err}") from None
    finally:
        plt.close(fig)


# ================================================================== main ===

PARTS = ("collision", "drum", "mesh-drum", "mesh-mill", "reset")


def parse_args(argv=None):
    p = argparse.ArgumentParser(
        description="Measure how mill's accuracy depends on the time step and on the grain "
                    "stiffness (a two-grain collision and a small rolling drum bed), on "
                    "how finely the boundary is cut (a smooth drum and the lifter mill), "
                    "and on the tangential spring's slip reset (brief or spring).",
        epilog="  ".join(f"{name}: k = {' '.join(map(str, plan.steps_per_contact))} steps per "
                         f"contact time, kn = {' '.join(f'{kn:g}' for kn in plan.kn_values)}, "
                         f"{plan.grains} grains, runs of {plan.transient:g} s + {plan.duration:g}"
                         f" s measured; mesh: {', '.join(map(str, mesh.polygons))}-gons at "
                         f"Froude {', '.join(f'{f:g}' for f in mesh.froude)}, {mesh.grains} "
                         f"grains, {mesh.transient:g} s + {mesh.duration:g} s; the mill cut "
                         f"into {', '.join(f'{x * 1e3:g}' for x in mesh.mill_segments)} mm, "
                         f"{mesh.mill_grains} grains, {mesh.mill_transient:g} s + "
                         f"{mesh.mill_duration:g} s; reset: {reset.starts} starts of "
                         f"{reset.transient:g} s + {reset.duration:g} s."
                         for name, plan, mesh, reset in (
                             ("Full study", FULL, MESH_FULL, RESET_FULL),
                             ("--quick", QUICK, MESH_QUICK, RESET_QUICK))))
    p.add_argument("--quick", action="store_true", help="a check of the machinery (< 2 minutes)")
    p.add_argument("--grains", type=int, help=f"grains in the drum (default {FULL.grains}; "
                   f"--quick {QUICK.grains})")
    p.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS), metavar="PART",
                   help=f"the parts to run, of {', '.join(PARTS)} (default: all; the figure "
                        "needs collision and drum)")
    p.add_argument("--froude", type=float, nargs="+", metavar="FR",
                   help="the smooth drum's Froude numbers in part mesh-drum (default "
                        f"{' '.join(f'{f:g}' for f in MESH_FULL.froude)})")
    p.add_argument("--starts", type=int, metavar="K",
                   help="independent starts of every case of part reset (default "
                        f"{RESET_FULL.starts}; --quick {RESET_QUICK.starts}; at least 2, for a "
                        "standard error across starts)")
    p.add_argument("--out", default="study_accuracy.png", help="the figure (PNG)")
    p.add_argument("--cache", default=DEFAULT_CACHE, help="folder of the settled beds")
    p.add_argument("--results", metavar="FILE",
                   help="where to keep the measured numbers of parts collision and drum, for "
                        "--replot (a pickle; default: --out with the suffix .pkl)")
    p.add_argument("--replot", metavar="FILE",
                   help="run nothing: draw the figure (--out) from the numbers a run kept "
                        "in FILE (--results)")
    args = p.parse_args(argv)
    if args.grains is not None and args.grains < 20:
        p.error(f"--grains must be at least 20, got {args.grains}")
    if args.starts is not None and args.starts < 2:
        p.error(f"--starts must be at least 2 (a standard error across starts needs two), "
                f"got {args.starts}")
    if args.froude is not None and not all(0 < f < math.inf for f in args.froude):
        p.error(f"--froude must be positive, got {' '.join(map(str, args.froude))}")
    args.cache = os.path.abspath(os.path.expanduser(args.cache))
    if args.results is None:
        args.results = os.path.splitext(args.out)[0] + ".pkl"
    return args


def keep_results(path, collisions, drum):
    """Pickle the two parts' numbers for --replot (the figure can then be
    redrawn without running the study again)."""
    try:
        with open(path, "wb") as f:
            pickle.dump(dict(collisions=collisions, drum=drum), f)
    except OSError as err:
        raise StudyError(f"cannot write the results {path}: {err}") from None


def replot(args):
    """--replot: the figure from kept numbers."""
    try:
        with open(args.replot, "rb") as f:
            kept = pickle.load(f)
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError) as err:
        print(f"study_accuracy.py: error: cannot read {args.replot}: {err}", file=sys.stderr)
        return 1
    try:
        save_figure(args.out, kept["collisions"], kept["drum"])
    except StudyError as err:
        print(f"study_accuracy.py: error: {err}", file=sys.stderr)
        return 1
    print(f"figure: {os.path.abspath(args.out)}")
    return 0


def main(argv=None):
    args = parse_args(argv)
    if args.replot:
        return replot(args)
    plan = QUICK if args.quick else FULL
    mesh_plan = MESH_QUICK if args.quick else MESH_FULL
    reset_plan = RESET_QUICK if args.quick else RESET_FULL
    if args.starts is not None:
        reset_plan = dataclasses.replace(reset_plan, starts=args.starts)
    if args.grains is not None:
        plan = dataclasses.replace(plan, grains=args.grains)
    parts = set(args.parts)
    start = time.perf_counter()
    print("\n".join(machine_lines()), flush=True)
    collisions = drum = None
    try:
        if "collision" in parts:
            collisions = collision_study(plan)
            print_collisions(collisions)
            print(flush=True)
        if "drum" in parts:
            drum = drum_study(plan, args.cache, plan.grains)
            print_drum(drum, plan)
        if collisions is not None or drum is not None:
            print("\n## 3. Which settings buy which accuracy")
            print("\n".join(summary_lines(collisions, drum)), flush=True)
        mesh_parts = [part[len("mesh-"):] for part in PARTS if part.startswith("mesh-")
                      and part in parts]
        if mesh_parts:
            mesh = mesh_study(mesh_plan, args.cache, args.froude, mesh_parts)
            print_mesh(mesh, mesh_plan)
            print("\nWhich boundary is fine enough:")
            print("\n".join(mesh_summary(mesh)))
        if "reset" in parts:
            print("slip reset, brief and spring:", flush=True)
            resets = reset_study(reset_plan)
            print_resets(resets, reset_plan)
            print("\nWhat the slip reset changes:")
            print("\n".join(reset_summary(resets)), flush=True)
        if collisions is not None and drum is not None:
            keep_results(args.results, collisions, drum)
            save_figure(args.out, collisions, drum)
            print(f"\nfigure: {os.path.abspath(args.out)}")
    except StudyError as err:
        print(f"study_accuracy.py: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("study_accuracy.py: interrupted", file=sys.stderr)
        return 130
    print(f"\nmachine: {platform.platform()}, {os.cpu_count()} cores, numpy {np.__version__}, "
          f"python {platform.python_version()}")
    print(f"whole study: {time.perf_counter() - start:.0f} s wall")
    return 0


if __name__ == "__main__":
    sys.exit(main())

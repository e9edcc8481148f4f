"""Run a tumbling-mill scene and write its frames to a result folder.

    python millRun.py                  # the default scene: meshes/mill.msh
    python millRun.py --help           # every option, with units
    python millAnimate.py              # replay result/
    python millRun.py --froude 0.1 0.3 1 --fill 0.2 0.3 --turns 3 --out sweep

The result folder (``meta.npz``, ``frame_NNNNN.npz`` files and, once the run
has ended, ``summary.npz``) is written and read with mill.py's section
"result format", where the format is documented; every file on disk is
complete, so an interrupted run can go on with ``--resume`` from its last
frame.  Every frame holds the observables (``mill.observables``); the run
ends with their averages over its second half and its flow regime.

Several values after a speed option or ``--fill`` make a sweep: every
combination runs in its own subfolder of ``--out``, stepped together as
ensembles (mill.Ensemble, section "ensemble") in ``--jobs`` processes, and
``sweep.csv`` tabulates them (section "sweep" below); ``--repeats K`` runs K
independent starts of each, with their means and errors across starts.

``--engine lammps`` runs the same scene and law on LAMMPS, with MPI
(``--ranks N``), into the same result folder (section "LAMMPS engine").
"""

import argparse
import collections
import contextlib
import functools
import io
import itertools
import math
import multiprocessing
import os
import shutil
import shlex
import signal
import subprocess
import sys
import time as clock
import traceback

import numpy as np

import mill

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_MESH = os.path.join("meshes", "mill.msh")  # relative to this script


class RunError(Exception):
    """A problem with the scene or the run, reported without a traceback."""


# ------------------------------------------------------------------ options ---

class Preset:
    """A time step chosen by what a run is for (``--accuracy``): dt = 1/steps
    of the shortest contact time scale (``mill.stable_time_step``); ``note``
    for the run's header, ``help`` for --help; their numbers are measured by
    tests/tools/study_accuracy.py (parts collision and drum; see
    .readme/accuracy.md)."""

    def __init__(self, steps, note, help):
        self.steps, self.note, self.help = steps, note, help


ACCURACY = {
    "bulk": Preset(
        10,
        "bulk statistics as at t_c/100 within noise; a collision's restitution off by "
        "-1.3 ± 5.1 %",
        "for bulk flow statistics: in the study's drum the angle of repose, kinetic "
        "energy and centre of mass are those of t_c/100 within its standard errors "
        "(-0.56 ± 0.36 deg, +2.3 ± 4.3 %%, -0.16 ± 0.08 %% of the radius), and the "
        "default scene runs 2.1-2.4x faster than at t_c/30; but a collision's "
        "restitution is off by -1.3 ± 5.1 %% (8.4 %% at worst), its duration by -3.3 %%"),
    "collision": Preset(
        100,
        "restitution within 1 % in every collision",
        "for collision-level accuracy: restitution within 1 %% in every collision "
        "(-0.17 ± 0.47 %%, 0.89 %% at worst), contact duration -0.27 %%; 2.4-3.3x slower "
        "than t_c/30"),
}
# The run's step without --dt or --accuracy, in steps per contact time (as
# mill.stable_time_step's default).
DEFAULT_STEPS = 30
# A start of --repeats moves each lattice point by up to this fraction of
# RMAX in x and in y: the lattice (2.2 RMAX apart, 1.1 RMAX from the walls)
# keeps its grains apart and inside for any jitter below 0.07.
REPEAT_JITTER = 0.05
# The most runs of a sweep one process steps together (--ensemble): the
# fixed cost per grain-step falls as 1/E and levels off by then (README,
# "Ensembles").
ENSEMBLE_SIZE = 16
# The grains without --species (one kind).
DEFAULT_RADIUS, DEFAULT_DENSITY = (2.5e-3, 3.5e-3), 2500.0
DEFAULT_RESTITUTION = 0.5  # at 1 m/s for two mean grains (mill.contact_parameters)
# Where the two species of --species start (--layout; build_scene).
LAYOUTS = ("mixed", "layered", "side")


def parse_args(argv=None):
    # Defaults are written into the help texts by hand ("%(default)s" where
    # the value itself says it): ArgumentDefaultsHelpFormatter would add
    # "(default: None)" to every computed default.
    p = argparse.ArgumentParser(
        description="Simulate a tumbling mill with the discrete element method and write "
                    "frames to a result folder (replay them with millAnimate.py).")
    g = p.add_argument_group("scene")
    g.add_argument("--mesh", help=f"gmsh .msh file of the boundary (m) (default: "
                                  f"{DEFAULT_MESH}, beside millRun.py)")
    g.add_argument("--grains", type=int, default=None,
                   help="number of grains (default: from --fill)")
    g.add_argument("--fill", type=float, nargs="+", default=[0.25], metavar="FILL",
                   help="fraction of the boundary's area covered by grains, used when "
                        "--grains is not given; several values: a sweep (default: 0.25)")
    g.add_argument("--radius", type=float, nargs=2, default=None,
                   metavar=("RMIN", "RMAX"),
                   help="grain radii, uniform in [RMIN, RMAX] (m) (default: "
                        f"{DEFAULT_RADIUS[0]:g} {DEFAULT_RADIUS[1]:g})")
    g.add_argument("--density", type=float, nargs="+", default=None, metavar="RHO",
                   help=f"grain density (kg/m^3); several values: a sweep (default: "
                        f"{DEFAULT_DENSITY:g})")
    g.add_argument("--species", nargs="+", default=None, metavar="SPEC",
                   help="two kinds of grain instead of --radius and --density, each SPEC "
                        "RMIN:RMAX:DENSITY:FRACTION (m, m, kg/m^3, fraction of the grains "
                        "by number; the two fractions sum to 1), species 0 first: e.g. "
                        "2.5e-3:3.5e-3:2500:0.5 1.25e-3:1.75e-3:2500:0.5. Every frame then "
                        "holds their mixing and segregation (README, \"Mixing and "
                        "segregation\")")
    g.add_argument("--layout", choices=LAYOUTS, default="mixed",
                   help="where the species start, with --species: mixed (at random), "
                        "layered (species 0 at the bottom) or side (species 0 on the left) "
                        "(default: %(default)s)")
    g.add_argument("--seed", type=int, default=0,
                   help="random seed of the radii (default: %(default)s)")
    g.add_argument("--gravity", type=float, default=9.81,
                   help="gravity, pointing -y (m/s^2) (default: %(default)s)")
    g = p.add_argument_group("rotation (one of)")
    r = g.add_mutually_exclusive_group()
    r.add_argument("--omega", type=float, nargs="+", metavar="OMEGA",
                   help="mill angular velocity (rad/s, >0 counter-clockwise)")
    r.add_argument("--froude", type=float, nargs="+", metavar="FR",
                   help="Froude number omega^2 R / g (R the largest boundary radius); "
                        "1 is the nominal critical (centrifuging) speed (default 0.3)")
    r.add_argument("--rpm", type=float, nargs="+", metavar="RPM",
                   help="mill speed in revolutions per minute. Several values of one of "
                        "these options (or of --fill): a sweep")
    g.add_argument("--rotate-boundary", choices=("auto", "yes", "no"), default="auto",
                   help="turn the segment positions with the mill (yes), or keep them in "
                        "place and only give them the rotation's velocity, as the brief "
                        "does (no: exact only for a boundary with rotational symmetry); "
                        "auto: no for a regular polygon centred on the origin (a smooth "
                        "drum), yes otherwise (lifters) (default: %(default)s)")
    g = p.add_argument_group("contact law (Hertz + dashpot, tangential spring + Coulomb)")
    g.add_argument("--kn", type=float, nargs="+", default=[5e7], metavar="KN",
                   help="Hertz stiffness (N/m^1.5 per m); several values: a sweep "
                        "(default: 5e+07)")
    g.add_argument("--restitution", type=float, nargs="+", default=None, metavar="E",
                   help="normal coefficient of restitution at 1 m/s for two mean grains, "
                        "which sets the normal viscosity gn; several values: a sweep "
                        f"(default: {DEFAULT_RESTITUTION:g})")
    g.add_argument("--gn", type=float, default=None,
                   help="normal viscosity (N s/m per m), instead of --restitution "
                        f"(default: restitution {DEFAULT_RESTITUTION:g} at 1 m/s for two "
                        "mean grains)")
    g.add_argument("--kt", type=float, default=None,
                   help="tangential stiffness (N/m per m) (default: 2/7 of the normal "
                        "stiffness linearised at a 1 m/s impact)")
    g.add_argument("--gt", type=float, default=None,
                   help="tangential viscosity (N s/m per m) (default: gn/2)")
    g.add_argument("--mu", type=float, nargs="+", default=[0.5], metavar="MU",
                   help="Coulomb friction coefficient (-); several values: a sweep "
                        "(default: 0.5)")
    g.add_argument("--rolling-friction", type=float, nargs="+", default=[0.0], metavar="MU_R",
                   help="rolling friction mu_r of the rolling resistance (EPSD, Ai et al. "
                        "2011: a rolling spring kt R_r^2 with dashpot gt R_r^2, its couple "
                        "capped at mu_r R_r fn, R_r the rolling radius; mill.py's "
                        "conventions); 0: none, the brief's law; several values: a sweep "
                        "(default: 0)")
    g.add_argument("--slip-reset", choices=mill.SLIP_RESETS, default="brief",
                   help="the tangential spring's reset when the Coulomb cap acts: brief, "
                        "the brief's dt = -(ft + gt u_t)/kt, which can store energy no work "
                        "gave the spring (a light contact sliding fast); spring, the "
                        "spring held at the capped force along it and never lengthened "
                        "(energy-safe; LIGGGHTS' and Yade's way). See .readme/design.md, "
                        "Slip reset (default: %(default)s)")
    g.add_argument("--lever-arm", choices=mill.LEVER_ARMS, default=None,
                   help="the contacts' lever arms: overlap, the contact point at the middle "
                        "of the overlap, r - delta/2, for the slip and the torques (angular "
                        "momentum kept to round-off); radius, LAMMPS' and LIGGGHTS': the slip "
                        "at the grains' surfaces, r, the torques of grain pairs at the middle "
                        "of the overlap and of wall contacts at r (see mill.py's conventions) "
                        "(default: overlap; radius with --engine lammps)")
    g = p.add_argument_group("time")
    length = g.add_mutually_exclusive_group()
    length.add_argument("--time", type=float, default=None,
                        help="simulated time (s) (default: 2)")
    length.add_argument("--turns", type=float, default=None, metavar="T",
                        help="simulated time as T turns of the mill, T * 2 pi / |omega| "
                             "(instead of --time), so that runs at different speeds turn "
                             "alike")
    g.add_argument("--dt", type=float, default=None,
                   help="time step (s) (default: 1/30 of the estimated contact time)")
    g.add_argument("--accuracy", choices=tuple(ACCURACY), default=None,
                   help="set the time step for what the run is for, instead of --dt. "
                        + "  ".join(f"{name}: t_c/{preset.steps}, {preset.help}."
                                    for name, preset in ACCURACY.items())
                        + "  (t_c: the estimated contact time; errors from "
                          "tests/tools/study_accuracy.py, see "
                          ".readme/accuracy.md)")
    g.add_argument("--force-dt", action="store_true",
                   help="run even when --dt is above half the contact time (unstable)")
    g.add_argument("--frames", type=int, default=60, metavar="N",
                   help="cut the run's length into N equal intervals and write a frame "
                        "at each end: frames 0 (the start) to N, N + 1 files, each within "
                        "one time step of k/N of the length; --resume keeps the run's "
                        "interval and goes on to --time or --turns (default: %(default)s)")
    g = p.add_argument_group("output")
    g.add_argument("--out", default="result",
                   help="output folder; a sweep's holds one subfolder per run "
                        "(default: %(default)s)")
    g.add_argument("--resume", action="store_true",
                   help="continue the run in --out from its last frame, up to --time "
                        "or --turns; a sweep runs only what is missing")
    g.add_argument("--brief-api", action="store_true",
                   help="drive the brief's plain list functions (detect_contacts, "
                        "solve_contacts) instead of the fast path (slow; for checking)")
    g.add_argument("--no-stress", action="store_true", help="do not compute the stress field")
    g.add_argument("--collisions", action="store_true",
                   help="record the collision events: each frame the interval's energy spectra "
                        "(grain-grain and grain-wall), the boundary's wear per segment and the "
                        "open events; the summary the spectra, the dissipation's shares, the "
                        "energy ledger and the wear per face (mill.CollisionRecorder; costs "
                        "some 35 %% more per step, so off by default)")
    g.add_argument("--breakage", type=float, nargs="+", default=None,
                   metavar="E50 SIGMA [EMAX]",
                   help="with --collisions, print the breakage rate per grain class for the "
                        "upper-truncated lognormal breakage probability of Tavares: median "
                        "specific impact energy E50 (J/kg), spread SIGMA, truncation EMAX "
                        "(J/kg; default none) (mill.breakage_rate)")
    g.add_argument("--quiet", action="store_true", help="no progress line")
    g = p.add_argument_group("heat (off unless one of these is given: mill.HeatConduction)")
    g.add_argument("--wall-temperature", type=float, default=None, metavar="T",
                   help="heat the walls to T (K): every segment, or those of --heated-arc; "
                        "the others adiabatic (default: all adiabatic)")
    g.add_argument("--heated-arc", type=float, nargs=2, default=None, metavar=("FROM", "TO"),
                   help="only the segments whose middle lies between these angles (deg, "
                        "counter-clockwise from +x, at t = 0; 0 360 the whole turn) are at "
                        "--wall-temperature")
    g.add_argument("--heated-faces", choices=HEATED_FACES, default=None,
                   help="only the shell's segments (those at the boundary's radius, "
                        "mill.face_kinds) or only the others (the lifters') are at "
                        "--wall-temperature (with --heated-arc: those of both; default all)")
    g.add_argument("--temperature", type=float, default=None, metavar="T0",
                   help="the grains' temperature at the start, K (default 300 with heat)")
    g.add_argument("--heat-capacity", type=float, nargs="+", default=None, metavar="C",
                   help="specific heat capacity, J/(kg K), one per species (default 800)")
    g.add_argument("--conductivity", type=float, nargs="+", default=None, metavar="K",
                   help="thermal conductivity, W/(m K), one per species (default 1); the "
                        "contact conductance 2 k sqrt(R* overlap), LAMMPS' heat radius")
    g = p.add_argument_group("engine")
    g.add_argument("--engine", choices=("mill", "lammps"), default="mill",
                   help="mill: the built-in NumPy engine; lammps: the same scene and law "
                        "on LAMMPS (pip install \".[lammps]\"), its files in OUT/lammps/ "
                        "(default: %(default)s)")
    g.add_argument("--ranks", type=int, default=1, metavar="N",
                   help="MPI ranks of a LAMMPS run (default: %(default)s)")
    g.add_argument("--prepare", action="store_true",
                   help="with --engine lammps: write the scene and the LAMMPS files into "
                        "OUT/lammps/ and stop (run them elsewhere: mpirun -np N lmp -in "
                        "in.mill in that folder)")
    g.add_argument("--collect", action="store_true",
                   help="with --engine lammps: turn the dumps of a run of --prepare's "
                        "files (OUT/lammps/) into frames and the summary")
    g.add_argument("--radius-classes", type=int, default=None, metavar="K",
                   help="LAMMPS atom types by radius (its Hertz coefficient follows the "
                        "radii per pair of types) (default: the fewest that keep kn within "
                        f"{100 * KN_TOLERANCE:g} %%)")
    g = p.add_argument_group(
        "sweep (several values of --froude, --rpm, --omega, --fill, --mu, --restitution, "
        "--kn or --density)",
        "Every combination is a run of its own in a subfolder of --out named by its "
        "values (froude0.3_fill0.25, froude0.3_fill0.25_mu0.2), each averaged over its "
        "second half (with --turns, the last half of its turns); one progress line for "
        "the sweep, each run's output in its run.log, and at the end sweep.csv in --out: "
        "one row per run.")
    g.add_argument("--jobs", type=int, default=None, metavar="J",
                   help="processes at a time, each stepping an ensemble of runs (or one "
                        "run) (default: all cores)")
    g.add_argument("--repeats", type=int, default=None, metavar="K",
                   help="K independent starts of every scene (seeds --seed to --seed + K - 1 "
                        f"for the radii and a lattice jitter of {100 * REPEAT_JITTER:g} %% of "
                        "RMAX), "
                        "each a run named <scene>_start<k>; the sweep's summary gives each "
                        "observable's mean over the starts ± its standard error across "
                        "starts, and sweep.csv a row per start and a row of means per scene")
    g = p.add_argument_group(
        "calibration (--calibrate)",
        "Find the law's value whose simulated drum shows measured angles of repose: rounds "
        "of ensembles over candidate values and --repeats independent starts at each "
        "target's speed, a bracket then secant steps on the across-start means (two values: "
        "grids of candidates and planes through them); each round a sweep in OUT/round<k>/, "
        "and OUT/calibration.csv, OUT/calibration.png.")
    g.add_argument("--calibrate", choices=LAW_OPTIONS, nargs="+", default=None, metavar="NAME",
                   help="the law's value to calibrate (mu, rolling_friction, restitution, kn "
                        "or density), or two at once (e.g. mu rolling_friction, against "
                        "targets at two speeds or more)")
    g.add_argument("--target-angle", nargs="+", default=None, metavar="RPM:DEG:ERR",
                   help="a measured dynamic angle of repose: the drum's speed (rpm), the "
                        "angle (degrees) and its uncertainty (degrees), e.g. 20:31.0:0.8")
    g.add_argument("--calibrate-range", type=float, nargs="+", default=None, metavar="LO HI",
                   help="where to search, LO HI for each value calibrated (default: 0.05 1 "
                        "for mu, 0 0.5 for rolling_friction, 0.1 1 for restitution)")
    g.add_argument("--angle", choices=("surface", "com"), default="surface",
                   help="the angle compared: of the free surface (a drum tester's camera) or "
                        "of the centre of mass (default: %(default)s)")
    g.add_argument("--rounds", type=int, default=3, metavar="N",
                   help="rounds of ensembles at most (default: %(default)s)")
    g.add_argument("--candidates", type=int, default=4, metavar="K",
                   help="candidate values of the first round, evenly over the range (two "
                        "values: K x K candidates every round, over the round's window) "
                        "(default: %(default)s)")
    g.add_argument("--ensemble", type=int, default=ENSEMBLE_SIZE, metavar="E",
                   help="at most E runs stepped together in one process, as one array "
                        "program (mill.Ensemble: the same trajectories, a step's fixed cost "
                        "paid once for all); 1: every run on its own (default: %(default)s)")
    parsed = vars(p.parse_args(argv))
    # The values of the options that take several (a sweep) go into
    # ``values``; the options themselves hold the first, as for one run.
    values = {option: parsed[option] for option in SPEED_OPTIONS + ("fill",) + LAW_OPTIONS
              if parsed[option] is not None}
    command = shlex.join(["python", "millRun.py"]
                         + list(sys.argv[1:] if argv is None else argv))
    species = None if parsed["species"] is None else [parse_species(text, k) for k, text
                                                      in enumerate(parsed["species"])]
    return argparse.Namespace(**{
        **parsed, **{option: given[0] for option, given in values.items()},
        "values": values, "command": command, "species": species,
        "mesh": parsed["mesh"] or os.path.join(HERE, DEFAULT_MESH)})


# The heat options' defaults, where a run is heated.
HEAT_DEFAULTS = dict(temperature=300.0, heat_capacity=800.0, conductivity=1.0)
HEATED_FACES = ("shell", "lifters")  # --heated-faces: the segments of the shell, or the others'


def shell_segments(ends):
    """Which segments (nseg,) are the shell's: of the faces that mill.face_kinds
    calls "shell" (at the boundary's largest radius)."""
    faces = mill.boundary_faces(ends)
    kinds, _ = mill.face_kinds(ends, faces, 1.0)
    return kinds[faces] == "shell" if len(faces) else np.zeros(0, dtype=bool)


def heated(args):
    """Whether a run of ``args`` has temperatures: any heat option given."""
    return any(getattr(args, name) is not None for name in (
        "wall_temperature", "heated_arc", "heated_faces", "temperature", "heat_capacity",
        "conductivity"))


def check_heat(args):
    """The heat options: positive temperatures and capacities, conductivities
    >= 0, one value or one per species, and not with --brief-api."""
    if args.brief_api:
        raise RunError("the heat options need the fast path: the brief's list functions "
                       "(--brief-api) conduct no heat; leave out one of them")
    for option, value in (("--wall-temperature", args.wall_temperature),
                          ("--temperature", args.temperature)):
        if value is not None and not (value > 0 and math.isfinite(value)):
            raise RunError(f"{option} must be a temperature above 0 K, got {value}")
    species = len(args.species) if args.species else 1
    for option, values, low in (("--heat-capacity", args.heat_capacity, None),
                                ("--conductivity", args.conductivity, 0.0)):
        if values is None:
            continue
        if len(values) not in (1, species):
            raise RunError(f"{option} takes one value or one per species ({species}), got "
                           f"{len(values)}")
        for value in values:
            if not math.isfinite(value) or (value < low if low is not None else value <= 0):
                raise RunError(f"{option} must be {'>= 0' if low is not None else '> 0'}, got "
                               f"{value}")
    for option, value in (("--heated-arc", args.heated_arc),
                          ("--heated-faces", args.heated_faces)):
        if value is not None and args.wall_temperature is None:
            raise RunError(f"{option} chooses the segments at --wall-temperature: give it too")


def heat_keys(args, ends, species_count):
    """The scene's THERMAL_KEYS: heated from ``args``, or not."""
    if not heated(args):
        return mill.unheated(species_count, len(ends))
    def per_species(values, default):
        values = [default] if values is None else values
        return np.array(values * (species_count if len(values) == 1 else 1), dtype=float)
    wall = np.full(len(ends), math.nan)
    if args.wall_temperature is not None:
        chosen = np.ones(len(ends), dtype=bool)
        if args.heated_arc is not None:
            middle = 0.5 * (ends[:, 0] + ends[:, 1])
            angle = np.degrees(np.arctan2(middle[:, 1], middle[:, 0])) % 360.0
            low, high = (a % 360.0 for a in args.heated_arc)
            chosen = ((angle >= low) & (angle <= high) if low <= high
                      else (angle >= low) | (angle <= high))
            if args.heated_arc[1] - args.heated_arc[0] >= 360.0:  # (a whole turn: 0 360)
                chosen[:] = True
            if not chosen.any():
                raise RunError(f"--heated-arc {args.heated_arc[0]:g} {args.heated_arc[1]:g}: no "
                               f"segment's middle lies in it")
        if args.heated_faces is not None:
            shell = shell_segments(ends)
            chosen &= shell if args.heated_faces == "shell" else ~shell
            if not chosen.any():
                raise RunError(f"--heated-faces {args.heated_faces}: the mesh has no such "
                               f"segment" + (" in --heated-arc" if args.heated_arc else "")
                               + " (a smooth drum is all shell)")
        wall[chosen] = args.wall_temperature
    return dict(thermal=True,
                heat_capacity=per_species(args.heat_capacity, HEAT_DEFAULTS["heat_capacity"]),
                conductivity=per_species(args.conductivity, HEAT_DEFAULTS["conductivity"]),
                wall_temperature=wall,
                initial_temperature=float(HEAT_DEFAULTS["temperature"] if args.temperature is None
                                          else args.temperature))


def heat_note(scene):
    """The header's words on the scene's heat, or ''."""
    if not scene.thermal:
        return ""
    wall = np.asarray(scene.wall_temperature)
    hot = np.isfinite(wall)
    walls = ("adiabatic walls" if not hot.any() else f"walls at {np.nanmax(wall):g} K" + (
        "" if hot.all() else f" ({int(hot.sum())} of {len(wall)} segments, the others "
                             f"adiabatic)"))
    return (f"heated: {walls}, grains from {float(scene.initial_temperature):g} K, c "
            f"{', '.join(f'{c:g}' for c in scene.heat_capacity)} J/(kg K), k "
            f"{', '.join(f'{k:g}' for k in scene.conductivity)} W/(m K), ")


def check_breakage(args):
    """--breakage E50 SIGMA [EMAX]: with --collisions, E50 and SIGMA > 0, EMAX > E50."""
    if not args.collisions:
        raise RunError("--breakage reads the impact energies of the collision events: add "
                       "--collisions")
    if len(args.breakage) not in (2, 3):
        raise RunError(f"--breakage takes E50 SIGMA [EMAX], got {len(args.breakage)} values")
    try:
        mill.breakage_probability(1.0, *args.breakage)
    except ValueError as err:
        raise RunError(f"--breakage: {err}") from None


def parse_species(text, k):
    """Species ``k``'s SPEC of --species, RMIN:RMAX:DENSITY:FRACTION, as a
    tuple of 4 floats (checked with the others by ``check_species``)."""
    fields = text.split(":")
    try:
        if len(fields) != 4:
            raise ValueError
        return tuple(float(field) for field in fields)
    except ValueError:
        raise RunError(f"--species: species {k}'s spec {text!r} is not "
                       f"RMIN:RMAX:DENSITY:FRACTION (four numbers, e.g. "
                       f"2.5e-3:3.5e-3:2500:0.5)") from None


def check_species(args):
    """Refuse a --species that makes no sense, naming the species and the
    field; and --radius or --density beside it (it gives them)."""
    if args.species is None:
        if args.layout != "mixed":
            raise RunError(f"--layout {args.layout} places the species of --species: give "
                           f"two with it")
        return
    given = [option for option in ("radius", "density") if getattr(args, option) is not None]
    if given:
        raise RunError(f"--species gives each species' radii and density: leave out "
                       f"--{given[0]}")
    if len(args.species) != 2:
        raise RunError(f"--species takes two species (the mixing and segregation indices "
                       f"compare two), got {len(args.species)}; one kind of grain is "
                       f"--radius and --density")
    for k, (rmin, rmax, density, fraction) in enumerate(args.species):
        where = f"--species: species {k}'s"
        if not (0 < rmin <= rmax and math.isfinite(rmax)):
            raise RunError(f"{where} radii need 0 < RMIN <= RMAX, got {rmin:g} {rmax:g}")
        if not (density > 0 and math.isfinite(density)):
            raise RunError(f"{where} DENSITY must be a positive number, got {density:g}")
        if not 0 < fraction < 1:
            raise RunError(f"{where} FRACTION must be in (0, 1), got {fraction:g}")
    total = sum(spec[3] for spec in args.species)
    if abs(total - 1.0) > 1e-9:
        raise RunError(f"--species: the fractions must sum to 1, got "
                       f"{' + '.join(f'{spec[3]:g}' for spec in args.species)} = {total:g}")


# The options of one engine only: (option, its engine, whether args gives it).
ENGINE_OPTIONS = (
    ("--resume", "mill", lambda args: args.resume),
    ("--slip-reset", "mill", lambda args: args.slip_reset != "brief"),
    ("--lever-arm", "mill", lambda args: args.lever_arm == "overlap"),
    ("--brief-api", "mill", lambda args: args.brief_api),
    ("--rolling-friction", "mill",
     lambda args: any(args.values.get("rolling_friction", [args.rolling_friction]))),
    ("--collisions", "mill", lambda args: args.collisions),
    ("--ranks", "lammps", lambda args: args.ranks != 1),
    ("--prepare", "lammps", lambda args: args.prepare),
    ("--collect", "lammps", lambda args: args.collect),
    ("--radius-classes", "lammps", lambda args: args.radius_classes is not None),
)


# Why the built-in engine only, where it is not plain.
ENGINE_OPTION_REASONS = {
    "--slip-reset": (" spring", " (LAMMPS' pair granular tangential models reset the spring "
                                "as the brief does, linear_history's xi = -(mu Fn t + "
                                "gamma_t v_t)/k_t, and none caps the spring alone)"),
    "--rolling-friction": ("", " (LAMMPS' pair granular has the same spring in force form, "
                               "rolling sds with k_roll = kt and gamma_roll = gt, but resets "
                               "it as the brief's slip reset does, and the LAMMPS engine "
                               "neither writes it nor compares it step by step with mill's)"),
    "--lever-arm": (" overlap", " (LAMMPS' pair granular takes the contact point's velocity "
                                "at the grains' surfaces, --lever-arm radius, its default)"),
    "--collisions": ("", " (LAMMPS dumps the contacts' forces at the frames, not their work "
                         "over every step, so their events cannot be summed from its output)"),
}


def check_engine_options(args):
    """Refuse an option of the other engine than --engine's, naming it."""
    for option, engine, given in ENGINE_OPTIONS:
        if given(args) and args.engine != engine:
            if engine == "mill":
                value, why = ENGINE_OPTION_REASONS.get(option, ("", ""))
                raise RunError(f"{option}{value} runs on the built-in engine only{why}: leave "
                               f"out --engine lammps")
            raise RunError(f"{option} is an option of --engine lammps")


# -------------------------------------------------------------------- scene ---

def check_options(args):
    """Refuse option values that make no sense, naming the option."""
    def positive(option, value):
        if not (value > 0 and math.isfinite(value)):
            raise RunError(f"{option} must be a positive number, got {value}")

    def finite(option, value, low=-math.inf):
        if not (math.isfinite(value) and value >= low):
            bound = "" if low == -math.inf else f" >= {low:g}"
            raise RunError(f"{option} must be a finite number{bound}, got {value}")

    check_species(args)
    for option in ("density", "kn"):
        for value in args.values.get(option, ()):
            positive(f"--{option}", value)
    for value in args.values.get("mu", ()):
        finite("--mu", value, 0.0)
    for value in args.values.get("rolling_friction", ()):
        finite("--rolling-friction", value, 0.0)
    if args.brief_api and any(args.values.get("rolling_friction", ())):
        raise RunError("--rolling-friction keeps a rolling displacement per contact, which the "
                       "brief's contact record [kind, [i, j], [dn, dt], normal, force] that "
                       "--brief-api steps has no place for: leave out one of them")
    for value in args.values.get("restitution", ()):
        if not 0 < value <= 1:
            raise RunError(f"--restitution must be in (0, 1], got {value}")
    if args.collisions and args.brief_api:
        raise RunError("--collisions sums each contact's work over its steps on the fast path; "
                       "--brief-api steps the brief's list functions, whose contact record has "
                       "no place for it: leave out one of them")
    if args.breakage is not None:
        check_breakage(args)
    if heated(args):
        check_heat(args)
    if args.restitution is not None and args.gn is not None:
        raise RunError(f"--gn {args.gn:g} and --restitution {args.restitution:g} both set "
                       f"the normal viscosity: give one")
    if args.time is not None:
        positive("--time", args.time)
    if args.turns is not None:
        positive("--turns", args.turns)
    finite("--gravity", args.gravity)
    for option in ("gn", "kt", "gt"):
        value = getattr(args, option)
        if value is not None:
            finite(f"--{option}", value, 0.0)
    for option in ("omega", "rpm", "froude"):
        value = getattr(args, option)
        if value is not None:
            finite(f"--{option}", value, 0.0 if option == "froude" else -math.inf)
    if args.dt is not None:
        positive("--dt", args.dt)
        if args.accuracy is not None:
            raise RunError(f"--dt and --accuracy both set the time step: give one (--dt "
                           f"{args.dt:g} s, or --accuracy {args.accuracy} for t_c/"
                           f"{ACCURACY[args.accuracy].steps})")
    if args.frames < 1:
        raise RunError(f"--frames must be >= 1, got {args.frames}")
    if args.seed < 0:
        raise RunError(f"--seed must be >= 0, got {args.seed}")


def build_scene(args, engine_version=mill.UNRECORDED, jitter=0.0):
    """The scene of a new run of ``args`` (a mill.Scene: segments, grains,
    parameters and what made it, ``engine_version`` the version of the engine
    that runs it) and its state at the start (mill.State: the grains at rest
    on a lattice, each lattice point moved at random by up to ``jitter``
    RMAX in x and in y: a start of --repeats, REPEAT_JITTER; or, for two
    species, the packing's candidates moved when ``jitter`` is not 0)."""
    try:
        segments = mill.set_segments(args.mesh)
    except (OSError, ValueError) as err:
        raise RunError(str(err)) from None
    ends, _ = mill.segment_arrays(segments)
    specs = species_specs(args)
    rmin, rmax = min(s[0] for s in specs), max(s[1] for s in specs)
    if not (0 < rmin <= rmax) or not math.isfinite(rmax):
        raise RunError(f"--radius: need 0 < RMIN <= RMAX, got {rmin} {rmax}")
    area = polygon_area(ends)
    rng = np.random.default_rng(args.seed)
    if args.grains is None:
        if not 0 < args.fill < 0.9:
            raise RunError(f"--fill must be in (0, 0.9), got {args.fill}")
        mean_area = sum(fraction * math.pi * (low ** 2 + low * high + high ** 2) / 3.0
                        for low, high, _, fraction in specs)
        n = int(round(args.fill * area / mean_area))
    else:
        n = args.grains
    if n < 0:
        raise RunError(f"--grains must be >= 0, got {n}")
    if len(specs) == 1:
        x = lattice_inside(ends, n, rmax, args.mesh)
        species, r = np.zeros(n, dtype=np.intp), rng.uniform(rmin, rmax, n)
        if jitter:
            # A start of --repeats (drawn after the radii, which stay the seed's).
            x = x + rng.uniform(-jitter * rmax, jitter * rmax, x.shape)
    else:
        species = species_order(n, specs[0][3], args.layout, rng)
        r = np.empty(n)
        for k, (low, high, _, _) in enumerate(specs):
            r[species == k] = rng.uniform(low, high, int(np.count_nonzero(species == k)))
        x = packed_inside(ends, r, args.mesh, species if args.layout == "side" else None,
                          rng if jitter else None)
    density = np.array([s[2] for s in specs])
    mass = density[species] * np.pi * r ** 2
    radius_boundary = mill.boundary_radius(ends)
    omega = wall_speed(args, radius_boundary)

    # Contact parameters: defaults from the physics of a 1 m/s impact of two
    # mean grains (each species' mean grain, weighted by number); the time
    # step from the largest expected impact on the lightest grains.
    m_mean = sum(fraction * rho * np.pi * (0.5 * (low + high)) ** 2
                 for low, high, rho, fraction in specs)
    m_eff_mean = 0.5 * m_mean
    m_eff_min = 0.5 * min(rho * np.pi * low ** 2 for low, _, rho, _ in specs)
    restitution = DEFAULT_RESTITUTION if args.restitution is None else args.restitution
    param = mill.contact_parameters(args.kn, m_eff_mean, 1.0, e=restitution, mu=args.mu,
                                    gn=args.gn, kt=args.kt, gt=args.gt)
    (kn, gn), (kt, gt, _) = param
    try:
        mill.check_param(param)
    except ValueError as err:
        raise RunError(str(err)) from None
    size = float(np.ptp(ends.reshape(-1, 2), axis=0).max())
    impact = math.sqrt(2.0 * abs(args.gravity) * size) + abs(omega) * radius_boundary
    tc = mill.hertz_contact_time(kn, m_eff_min, max(impact, 1e-3))
    if args.dt is not None:
        dt = args.dt
    else:
        steps = DEFAULT_STEPS if args.accuracy is None else ACCURACY[args.accuracy].steps
        dt = mill.stable_time_step(kn, kt, m_eff_min, impact, fraction=1.0 / steps)
    check_time_step(dt, tc, args.force_dt)

    grid = np.zeros((0, 2))
    mean_diameter = sum(fraction * (low + high) for low, high, _, fraction in specs)
    stress_radius = 2.0 * mean_diameter
    if not args.no_stress:
        grid, stress_radius = mill.stress_grid(ends, mean_diameter)
    length = run_length(args, omega)
    interval = length / args.frames
    if interval < dt:
        raise RunError(f"--frames {args.frames} over {length_option(args)} ({length:.3g} s) "
                       f"is a frame every {interval:.3g} s, less than the time step "
                       f"{dt:.3g} s: ask for at most {max(1, int(length / dt))} frames or a "
                       f"longer run")
    scene = mill.Scene(
        format_version=mill.FORMAT_VERSION, segments=ends, radius=r, mass=mass,
        density=float(density[0]), species=species, species_spec=np.array(specs, dtype=float),
        layout=args.layout, param=np.array([kn, gn, kt, gt, args.mu]), dt=dt,
        contact_time=tc, omega=omega,
        rotate_boundary=args.rotate_boundary == "yes" or (
            args.rotate_boundary == "auto" and not is_smooth_drum(ends)),
        gravity=np.array([0.0, -args.gravity]), grid=grid, stress_radius=stress_radius,
        slip_reset=args.slip_reset, lever_arm=lever_arm_of(args),
        rolling_friction=args.rolling_friction, collisions=bool(args.collisions),
        **heat_keys(args, ends, len(specs)),
        mesh=os.path.basename(args.mesh), frame_interval=interval, engine=args.engine,
        engine_version=engine_version, mill_version=mill_version(), command=args.command)
    return scene, mill.State.at_rest(x)


def rolling_note(scene):
    """'rolling friction 0.3, ' (or 'no rolling resistance, '): the header's
    words on the scene's rolling resistance, a choice it prints as it prints
    the others."""
    value = float(scene.rolling_friction)
    return f"rolling friction {value:g}, " if value else "no rolling resistance, "


def lever_arm_of(args):
    """The run's lever arms: --lever-arm, or its engine's own (the built-in
    engine's the middle of the overlap, LAMMPS' the radius)."""
    if args.lever_arm is not None:
        return args.lever_arm
    return "radius" if args.engine == "lammps" else "overlap"


def species_specs(args):
    """The kinds of grain of ``args``: [(RMIN, RMAX, DENSITY, FRACTION)],
    --species' two, or one of --radius and --density (or their defaults)."""
    if args.species is not None:
        return [tuple(spec) for spec in args.species]
    rmin, rmax = DEFAULT_RADIUS if args.radius is None else args.radius
    return [(rmin, rmax, DEFAULT_DENSITY if args.density is None else args.density, 1.0)]


def species_order(n, fraction, layout, rng):
    """The species of n grains in the order ``packed_inside`` places them:
    round(fraction n) of species 0 (a half rounded up), the rest species 1;
    species 0 first for "layered" and "side" (``layout``, one of LAYOUTS),
    in a random order for "mixed" (a permutation drawn from ``rng``)."""
    labels = np.ones(n, dtype=np.intp)
    labels[:int(math.floor(fraction * n + 0.5))] = 0
    return labels[rng.permutation(n)] if layout == "mixed" else labels


# The gap packed_inside leaves: centres at least PACKING_GAP (r_i + r_j)
# apart and PACKING_GAP r from the walls (as the lattice's 2.2 RMAX and
# 1.1 RMAX), on candidate points PACKING_STEP smallest radii apart.
PACKING_GAP, PACKING_STEP = 1.1, 0.5


def packed_inside(ends, r, mesh, side=None, rng=None):
    """Positions (n, 2) for grains of radii ``r`` (n,) inside the boundary,
    each placed in turn, in the order given, at the lowest (then leftmost)
    point of a fine square lattice of candidates where it touches neither
    the walls nor a grain placed before it (PACKING_GAP).  So a species
    placed first lies at the bottom (--layout layered), grains placed in a
    random order make a random bed (mixed), and with ``side`` (the grains'
    species, (n,)) species 0 takes the candidates left of the boundary's
    middle and species 1 those right of it.  Unlike the lattice of
    ``lattice_inside``, which spaces every grain by the largest radius, small
    grains pack as small grains: a bidisperse charge of radius ratio 2 fills
    the drum as deep as one of its large grains alone.  ``rng``: the
    candidates are moved by up to half their spacing at random (a start of
    --repeats).  RunError when a grain finds no room."""
    n = len(r)
    if n == 0:
        return np.zeros((0, 2))
    step = PACKING_STEP * float(r.min())
    pts = ends.reshape(-1, 2)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    gx, gy = np.arange(lo[0] + step, hi[0], step), np.arange(lo[1] + step, hi[1], step)
    cand = np.stack(np.meshgrid(gx, gy, indexing="ij"), axis=-1).reshape(-1, 2)
    if rng is not None:
        cand = cand + rng.uniform(-0.5 * step, 0.5 * step, cand.shape)
    cand = cand[mill.points_inside(cand, ends)]
    cand = cand[np.lexsort((cand[:, 0], cand[:, 1]))]
    # room: the largest radius that fits at each candidate, first the walls'
    reach = PACKING_GAP * float(r.max())
    # (the cap r.max() itself, not reach / PACKING_GAP, which may round below it)
    room = np.minimum(mill.wall_distances(cand, ends, reach) / PACKING_GAP, float(r.max()))
    middle = 0.5 * (lo[0] + hi[0])
    x, y = np.empty((n, 2)), cand[:, 1]
    for grain, radius in enumerate(r):
        fits = room >= radius
        if side is not None:
            fits &= (cand[:, 0] < middle) if side[grain] == 0 else (cand[:, 0] >= middle)
        at = int(np.argmax(fits))
        if not fits[at]:
            raise RunError(f"{n} grains of radii {r.min():.3g} to {r.max():.3g} m do not fit "
                           f"inside {mesh} (room for {grain}): use fewer grains or a lower "
                           f"--fill")
        x[grain] = cand[at]
        # the candidates within reach of it (sorted by y: one band)
        near = slice(*np.searchsorted(y, [cand[at, 1] - 2 * reach, cand[at, 1] + 2 * reach]))
        d = np.hypot(cand[near, 0] - cand[at, 0], cand[near, 1] - cand[at, 1])
        np.minimum(room[near], d / PACKING_GAP - radius, out=room[near])
    return x


@functools.lru_cache(maxsize=None)
def mill_version():
    """mill.__version__, with the git commit of this checkout when millRun.py
    runs from one (and whether its tracked files have changes since); asked
    of git once per process (a sweep builds every run's scene)."""
    version = mill.__version__
    git = ["git", "-C", HERE]
    try:
        top = subprocess.run(git + ["rev-parse", "--show-toplevel"], capture_output=True,
                             text=True, timeout=10)
        if top.returncode != 0 or os.path.realpath(top.stdout.strip()) != os.path.realpath(HERE):
            return version
        commit = subprocess.run(git + ["rev-parse", "--short=12", "HEAD"],
                                capture_output=True, text=True, timeout=10).stdout.strip()
        changed = subprocess.run(git + ["status", "--porcelain", "--untracked-files=no"],
                                 capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return version
    return f"{version} (git {commit}{', with uncommitted changes' if changed else ''})"


def frame_step(k, interval, dt):
    """The step of frame k: frames ``interval`` apart in simulated time, each
    on the step nearest to k*interval (at most half a step off, and with
    interval >= dt never two frames on one step)."""
    return int(round(k * interval / dt))


def frame_steps(meta, last_frame):
    """The step of each frame 0 to ``last_frame`` of a run of ``meta``."""
    interval, dt = float(meta["frame_interval"]), float(meta["dt"])
    return [frame_step(k, interval, dt) for k in range(last_frame + 1)]


def time_step_preset(meta, accuracy, resumed):
    """The --accuracy preset that chose the run's time step (None: none):
    ``accuracy`` for a new run.  The result format keeps dt and t_c (the
    contact time of the meta), not the preset: a ``resumed`` run names its
    preset when its dt is that preset's fraction of t_c (as it is when the
    Hertz time is the shortest time scale, in millRun's default scenes)."""
    if not resumed:
        return accuracy
    dt, tc = float(meta["dt"]), float(meta["contact_time"])
    name = next((name for name, preset in ACCURACY.items()
                 if math.isclose(tc / dt, preset.steps, rel_tol=1e-9)), None)
    if accuracy is not None and name != accuracy:
        print(f"warning: --resume keeps the run's time step, dt = {dt:.3g} s (t_c/"
              f"{tc / dt:.0f}); --accuracy {accuracy} is not used", file=sys.stderr)
    return name


def time_step_note(meta, preset):
    """What set the run's time step, for its header: "t_c/NN" and the
    --accuracy ``preset`` that chose it (time_step_preset)."""
    note = f"t_c/{float(meta['contact_time']) / float(meta['dt']):.0f}"
    return note if preset is None else f"{note}, --accuracy {preset}: {ACCURACY[preset].note}"


def check_time_step(dt, tc, force):
    if not (dt > 0 and math.isfinite(dt)):
        raise RunError(f"--dt must be a positive time step, got {dt}")
    if dt > 0.5 * tc and not force:
        raise RunError(f"--dt {dt:.3g} s is above half the estimated contact time "
                       f"t_c = {tc:.3g} s: the explicit scheme is unstable there. Use a "
                       f"smaller --dt (default t_c/30), a softer --kn, or --force-dt.")
    if dt > tc / 10 * (1.0 + 1e-9):  # not at t_c/10 itself (--accuracy bulk), to round-off
        print(f"warning: --dt {dt:.3g} s is above t_c/10 = {tc / 10:.3g} s (t_c, the "
              f"estimated contact time, is {tc:.3g} s): expect overlaps and energy errors "
              f"of several percent", file=sys.stderr)


DEFAULT_TIME = 2.0  # s, the length of a run given neither --time nor --turns
DEFAULT_FROUDE = 0.3  # the speed of a run given no --froude, --rpm or --omega


def run_length(args, omega):
    """The simulated time of a run, s: --time, or --turns turns of the mill
    turning at ``omega`` (rad/s), or DEFAULT_TIME."""
    if args.turns is None:
        return DEFAULT_TIME if args.time is None else args.time
    if omega == 0.0:
        raise RunError(f"--turns {args.turns:g}: the mill does not turn (omega = 0), so "
                       f"give the run's length with --time")
    return args.turns * 2.0 * math.pi / abs(omega)


def length_option(args):
    """The option that gave the run's length, as the command line says it."""
    if args.turns is not None:
        return f"--turns {args.turns:g}"
    return f"--time {DEFAULT_TIME if args.time is None else args.time:g}"


def wall_speed(args, radius):
    if args.omega is not None:
        omega = args.omega
    elif args.rpm is not None:
        omega = args.rpm * 2.0 * math.pi / 60.0
    else:
        froude = DEFAULT_FROUDE if args.froude is None else args.froude
        omega = mill.froude_speed(froude, radius, abs(args.gravity))
    return float(omega)


def is_smooth_drum(ends, tolerance=1e-9):
    """True for a regular polygon centred on the origin: all ends at one
    radius and all segments of one length.  Turning it only moves its
    vertices along its own outline, so its segments need not move."""
    radius = np.hypot(ends[..., 0], ends[..., 1])
    length = np.hypot(*(ends[:, 1] - ends[:, 0]).T)
    return bool(len(ends) >= 3 and np.ptp(radius) <= tolerance * radius.max()
                and np.ptp(length) <= 1e-6 * length.max())


def polygon_area(ends):
    """Area enclosed by the segments (shoelace, absolute), m^2."""
    a, b = ends[:, 0], ends[:, 1]
    return 0.5 * abs(float((a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]).sum()))


def lattice_inside(ends, n, rmax, mesh):
    """n lattice points inside the boundary, at least 1.1 rmax from it and
    2.2 rmax apart, the lowest first (grains are released from rest)."""
    if n == 0:
        return np.zeros((0, 2))
    spacing = 2.2 * rmax
    pts = ends.reshape(-1, 2)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    gx = np.arange(lo[0] + spacing, hi[0], spacing)
    gy = np.arange(lo[1] + spacing, hi[1], spacing)
    cand = np.stack(np.meshgrid(gx, gy, indexing="ij"), axis=-1).reshape(-1, 2)
    cand, room = lowest_clear_points(cand, ends, n, 1.1 * rmax)
    if room < n:
        raise RunError(f"{n} grains of radius up to {rmax} m do not fit in a lattice inside "
                       f"{mesh} (room for {room}): use fewer grains, smaller radii or "
                       f"a lower --fill")
    return cand


def lowest_clear_points(points, ends, n, clearance):
    """The ``n`` lowest of ``points`` (k, 2) inside the boundary and at least
    ``clearance`` (m) from its segments, by y then x, and how many there were
    room for (fewer than n points come back when fewer are clear)."""
    points = points[mill.points_inside(points, ends)]
    near, _ = mill.wall_pairs(points, np.full(len(points), clearance), ends)
    points = points[np.setdiff1d(np.arange(len(points)), near)]
    order = np.lexsort((points[:, 0], points[:, 1]))
    return points[order[:n]], len(points)


# ---------------------------------------------------------------------- run ---
#
# A run is planned before any engine sees it: its RunPlan (folder, scene,
# start state, the step of each frame, the few settings its recording needs)
# is made once by ``plan_run``, for a new run, a resumed one or a run of a
# sweep.  An engine (MillEngine, LammpsEngine, LammpsCollector) steps the
# runs of its plans through a stepper, and ``drive`` is the one loop for
# them all: it steps the stepper to the next frame of the runs still in,
# checks each frame's energy (one rule), writes it with the run's Recording,
# lets a run that failed leave with its error (one failure path), closes a
# run that reached its last frame, and at Ctrl-C or ``stop()`` closes the
# others (one stop path).  A lone run and a sweep's group of runs
# (``run_group``) call it alike.

def main(argv=None):
    try:
        args = parse_args(argv)
        if args.calibrate is not None:
            return calibrate(args)
        runs = sweep_runs(args)
        if runs is None:
            return run(args)
        return sweep(args, runs)
    except RunError as err:
        print(f"millRun: error: {err}", file=sys.stderr)
        return 2


RunPlan = collections.namedtuple(
    "RunPlan", "folder scene state steps first_frame existing length_option seed_note "
               "preset stress quiet breakage", defaults=(None,))
RunPlan.__doc__ = """A run, planned: its result ``folder``; its ``scene``
(mill.Scene) and ``state`` (mill.State) to go on from; ``steps``, the step of
each frame 0 to the last (frame_steps); ``first_frame``, the frame it writes
first (0, or the one after the last on disk for --resume); ``existing``,
whether its folder holds the run already (--resume, --collect: kept, but
for its summary; else cleared, its meta.npz written); and what
its recording says and writes: ``length_option`` (the option that gave its
length, for the resume hint), ``seed_note`` (the header's words on its
start), ``preset`` (the --accuracy preset of its time step, time_step_preset),
``stress`` (write the stress field), ``quiet`` (no progress line) and
``breakage`` (--breakage's E50, sigma[, Emax] for the summary, or None)."""


def plan_run(args, resume, engine_version, jitter=0.0):
    """The RunPlan of the run of ``args`` in args.out: with ``resume``, from
    the last readable frame there (load_for_resume); else a new run, its scene
    built (build_scene) for the engine of ``engine_version``, its lattice moved
    by ``jitter`` (a start of --repeats).  It ends on a frame, its length
    rounded to a whole number of frame intervals (exactly --frames of them
    for a new run)."""
    if resume:
        scene, state, first_frame = load_for_resume(args.out)
        if args.slip_reset != scene.slip_reset:
            print(f"warning: --resume keeps the run's slip reset, {scene.slip_reset}; "
                  f"--slip-reset {args.slip_reset} is not used", file=sys.stderr)
        if args.lever_arm not in (None, scene.lever_arm):
            print(f"warning: --resume keeps the run's lever arm, {scene.lever_arm}; "
                  f"--lever-arm {args.lever_arm} is not used", file=sys.stderr)
        if args.collisions and not scene.collisions:
            print("warning: --resume keeps what the run records, without its collision events; "
                  "--collisions is not used", file=sys.stderr)
        if args.rolling_friction != scene.rolling_friction:
            print(f"warning: --resume keeps the run's rolling friction, "
                  f"{scene.rolling_friction:g}; --rolling-friction {args.rolling_friction:g} "
                  f"is not used", file=sys.stderr)
    else:
        scene, state = build_scene(args, engine_version=engine_version, jitter=jitter)
        first_frame = 0
    length = run_length(args, float(scene.omega))
    last_frame = max(1, int(round(length / float(scene.frame_interval))))
    moved = (f"a lattice jitter of {jitter:.0%} of RMAX" if len(scene.species_spec) == 1
             else "the packing's candidates moved at random")
    return RunPlan(args.out, scene, state, frame_steps(scene, last_frame), first_frame, resume,
                   length_option(args),
                   f", start seed {args.seed} (radii and {moved})" if jitter else "",
                   time_step_preset(scene, args.accuracy, resume), not args.no_stress,
                   args.quiet, args.breakage if scene.collisions else None)


def engine_of(args):
    """The engine class of ``args`` (its ``plan(args, resume, jitter)`` and
    its constructor ``(plans, args)``)."""
    if args.engine == "lammps":
        return LammpsCollector if args.collect else LammpsEngine
    return MillEngine


def run(args):
    """Run one scene (``args`` with one speed and one fill) into args.out.
    Ctrl-C ends it at its next frame (frames on disk stay complete).
    Returns the exit status: 0, 2 when it failed (its error printed) or
    130 when stopped."""
    check_engine_options(args)
    check_options(args)
    kind = engine_of(args)
    plan = kind.plan(args, args.resume)
    engine = kind({0: plan}, args)
    recording = Recording(plan, engine)
    interrupted = []

    def interrupt(signum, frame):
        interrupted.append(signum)
        engine.interrupt()
    previous = signal.signal(signal.SIGINT, interrupt)
    try:
        recording.open()
        if args.prepare:
            recording.print(engine.prepared(plan))
            return 0
        drive({0: recording}, engine.stepper, lambda: bool(interrupted))
    finally:
        engine.close()
        signal.signal(signal.SIGINT, previous)
    return recording.status


def drive(recordings, stepper, stop):
    """Step the runs of ``recordings`` {key: Recording} through ``stepper``
    until each has ended, each by its own frames.

    ``stepper``: keys (the runs still in), steps, ``step(nsteps)`` -> {key:
    error} of the runs that failed on the way (they leave; the others go
    on), ``view(key)`` (the state of a run, a mill.StateMeasures), and
    ``remove(keys)``: a mill.Ensemble, or an engine's stepper of the same
    interface.  ``stop()`` is asked before every step but the first: true,
    every run still in ends as Ctrl-C ends it.  Each Recording keeps its
    run's exit status."""
    due = {key: recording.plan.first_frame for key, recording in recordings.items()}
    running = set(recordings)
    began, grain_steps, rate, first = clock.perf_counter(), 0, math.nan, True
    while stepper.keys and not (not first and stop()):
        first = False
        keys = stepper.keys
        target = min(recordings[key].plan.steps[due[key]] for key in keys)
        grains, before = sum(len(recordings[key].plan.scene.radius) for key in keys), stepper.steps
        failures = stepper.step(target - before)
        grain_steps += grains * (stepper.steps - before)
        rate = 1e6 * (clock.perf_counter() - began) / max(grain_steps, 1)
        if failures and stop():   # (Ctrl-C stopped the engine on its way)
            break
        leaving = []
        for key, err in failures.items():
            recordings[key].fail(err)
        for key in stepper.keys:
            recording, k = recordings[key], due[key]
            if recording.plan.steps[k] != target:
                continue
            view = stepper.view(key)
            try:
                if k > 0:
                    view.check_energy()
            except mill.InstabilityError as err:
                recording.fail(err)
                leaving.append(key)
                continue
            recording.write(k, view, stepper.take_collisions(key)
                            if recording.plan.scene.collisions else None)
            due[key] = k + 1
            if due[key] == len(recording.plan.steps):
                leaving.append(key)
        if leaving:
            stepper.remove(leaving)
        running -= set(failures) | set(leaving)
        for key in leaving:
            if recordings[key].status is None:
                recordings[key].close(False, rate)
    for key in sorted(running, key=list(recordings).index):   # stopped
        recordings[key].close(True, rate)


class Recording:
    """What a run writes and prints, whichever engine steps it: its folder
    made ready (``open``: a new run's cleared and its meta.npz written), the
    header line, the frames (mill.frame_arrays), the progress, the closing
    line and the summary (mill.run_summary), or its error.  Lines go to
    ``out`` (default stdout), errors to ``err`` (default stderr), the
    progress line to stderr unless ``progress(steps, total_steps)`` is
    given; ``ended(status, message)``, if given, hears how the run ended.

    plan : the run's RunPlan.  engine : the engine that steps it (its words:
    describe, closing, resume_hint).  written : the last frame written (-1:
    none).  status : None while it runs; then 0, 2 (failed; ``message``
    says why) or 130 (stopped).
    """

    def __init__(self, plan, engine, out=None, err=None, progress=None, ended=None):
        self.plan, self.engine = plan, engine
        self.out, self.err, self.progress, self.ended = out, err, progress, ended
        self.written, self.view = plan.first_frame - 1, None
        self.first_step = plan.steps[self.written] if self.written >= 0 else 0
        self.status = self.message = None
        self.cost = {"observables": 0.0}
        self.began = self.last_print = clock.perf_counter()

    def print(self, *lines):
        for line in lines:
            print(line, file=self.out or sys.stdout)

    def open(self):
        """Make the folder ready (a resumed run's loses only its summary: it
        is not finished while frames are added) and print the header."""
        plan = self.plan
        if plan.existing:
            remove_summary(plan.folder)
        else:
            new_result_folder(plan.folder)
            mill.write_meta(plan.folder, plan.scene)
        scene, steps = plan.scene, plan.steps
        self.print(f"millRun: {len(scene.radius)} grains in {scene.mesh}, omega = "
                   f"{float(scene.omega):.4g} rad/s, dt = {float(scene.dt):.3g} s "
                   f"({time_step_note(scene, plan.preset)}), slip reset {scene.slip_reset}, "
                   f"lever arm {scene.lever_arm}, {rolling_note(scene)}"
                   f"{'collision events recorded, ' if scene.collisions else ''}"
                   f"{heat_note(scene)}"
                   f"{steps[-1]} steps, frames 0 to {len(steps) - 1} every "
                   f"{float(scene.frame_interval):.3g} s{plan.seed_note}{species_note(scene)}, "
                   f"{self.engine.describe(plan)}")

    def write(self, k, view, collisions=None):
        """Write frame k of ``view`` (a mill.StateMeasures), with its interval's
        ``collisions`` (a mill.CollisionRecord) if recorded, and show the progress."""
        began = clock.perf_counter()
        observables = view.observables()
        self.cost["observables"] += clock.perf_counter() - began
        mill.write_frame(self.plan.folder, k, mill.frame_arrays(
            view, self.plan.scene, self.plan.stress, observables, collisions))
        self.written, self.view = k, view
        now, total = clock.perf_counter(), self.plan.steps[-1]
        if self.progress is not None:
            self.progress(view.steps, total)
        elif not self.plan.quiet and (now - self.last_print > 1.0 or view.steps == total):
            self.last_print = now
            rate = (view.steps - self.first_step) / max(now - self.began, 1e-9)
            print_progress(view, total, rate)

    def fail(self, err):
        """The run cannot reach its next frame (``err`` says why): its error,
        with the frames on disk that are valid."""
        self.end(2, f"{err}. {valid_frames(self.plan.folder, self.written)}")

    def end(self, status, message=None):
        if message is not None:
            print(f"millRun: error: {message}", file=self.err or sys.stderr)
        self.status, self.message = status, message
        if self.ended is not None:
            self.ended(status, message)

    def close(self, stopped, rate):
        """The closing line (``rate``: the engine's us per grain-step, as the
        driver measured it) and, for a run that reached its end, the summary;
        the status 0, or 130 when ``stopped``."""
        plan, engine, folder, written = self.plan, self.engine, self.plan.folder, self.written
        if not plan.quiet and self.progress is None:
            print(file=sys.stderr)
        wall, view = clock.perf_counter() - self.began, self.view
        if view is None:  # (stopped before its first frame)
            self.print(f"millRun: interrupted. {valid_frames(folder, written)}")
            return self.end(130)
        if stopped:
            self.print(f"millRun: interrupted at t = {view.time:.4g} s; frames 0 to {written} "
                       f"are complete. {engine.resume_hint(plan)}")
        what, extra = engine.closing(view, view.steps - self.first_step, wall, rate)
        self.print(f"millRun: {what}, {written + 1} frames in {folder}/; {end_state(view)}"
                   f"{extra}.")
        if stopped:
            return self.end(130)
        began = clock.perf_counter()
        try:
            mill.write_summary(folder, mill.run_summary(folder, plan.scene, written,
                                                        breakage=plan.breakage))
        except mill.ResultError as err:
            return self.end(2, str(err))
        summary = mill.read_summary(folder)
        cost = self.cost
        cost["summary"] = clock.perf_counter() - began
        spent = cost["observables"] + cost["summary"]
        self.print(*summary_lines(summary))
        self.print(f"millRun: recording the observables took {cost['observables']:.3g} s and "
                   f"their summary {cost['summary']:.3g} s, "
                   f"{100 * spent / max(wall + cost['summary'], 1e-9):.2g} % of the run; "
                   f"summary in {mill.summary_path(folder)}")
        self.end(0)


def species_note(scene):
    """The header's words on the species of a scene of two (none for one)."""
    if len(scene.species_spec) < 2:
        return ""
    kinds = [f"species {k}: {np.count_nonzero(scene.species == k)} grains of r "
             f"{low * 1e3:.3g}{'' if low == high else f'-{high * 1e3:.3g}'} mm, "
             f"{density:.4g} kg/m^3"
             for k, (low, high, density, _) in enumerate(scene.species_spec)]
    return f", {'; '.join(kinds)}; {scene.layout} at the start"


def print_progress(state, total_steps, rate):
    """The progress line of a run (``state``: a Simulation or a LammpsState)
    at ``rate`` steps per second, written over the previous one."""
    eta = (total_steps - state.steps) / rate if rate > 0 else float("inf")
    print(f"\r  {100.0 * state.steps / max(total_steps, 1):5.1f}%  t = {state.time:7.4f} s  "
          f"{rate:8.0f} steps/s  ETA {eta:6.0f} s  contacts {len(state.contact.kind):6d}",
          end="", file=sys.stderr, flush=True)


def end_state(state):
    """The state at a run's end, as its closing line says it (with the
    energy the tangential law created, when any: mill.Simulation.law_energy)."""
    law = float(getattr(state, "law_energy", 0.0))
    created = (f", the tangential law having created {law:.3g} J/m (the brief's slip reset: "
               f"springs stretched by no work; --slip-reset spring does not)" if law > 0 else "")
    return (f"at t = {state.time:.4g} s: kinetic {state.kinetic_energy():.4g} J/m, rotational "
            f"{state.rotational_energy():.4g} J/m, elastic {state.elastic_energy():.3g} J/m, "
            f"dissipated {state.dissipated_energy():.4g} J/m{created}, "
            f"{len(state.contact.kind)} contacts, largest overlap {state.max_overlap():.2%} of a "
            f"radius")


def summary_lines(summary):
    """The summary as the lines millRun prints."""
    start, end = summary["window"]
    lines = [f"millRun: regime {summary['regime']}; averages over the second half, "
             f"t = {start:.4g} to {end:.4g} s ({summary['frames']} frames), ± the standard "
             f"error of {summary['blocks']} block means:"]
    averages = summary["averages"]
    two_species = math.isfinite(averages.get("com1_x", (math.nan,))[0])
    for key, (mean, error) in averages.items():
        if key in mill.SPECIES_OBSERVABLES and not two_species:
            continue  # (one species: no mixing, and com0 is com)
        unit = mill.OBSERVABLES[key][0]
        if math.isnan(mean):
            value = "undefined in every frame"
        else:
            value = f"{mean:11.4g} ± {error:<9.2g} {'' if unit == '-' else unit}"
        lines.append(f"  {key:18} {value}")
    if two_species:
        lines += mixing_lines(summary)
    if "collision_rate" in summary:
        lines += collision_lines(summary)
    if "heating_curve" in summary:
        lines += heat_lines(summary)
    return lines


def heat_lines(summary):
    """The summary's lines of a heated run."""
    curve = summary["heating_curve"]
    h, error = summary["heat_transfer_coefficient"]
    reached = ", ".join(f"{name} {value:.4g} s" if math.isfinite(value) else f"{name} not reached"
                        for name, value in (("63 %", summary["time_to_63"]),
                                            ("90 %", summary["time_to_90"])))
    lines = [f"millRun: heat: the bed from {curve[0, 1]:.5g} K to {curve[-1, 1]:.5g} K in "
             f"{curve[-1, 0] - curve[0, 0]:.4g} s (of the way to the wall's temperature: "
             f"{reached}); wall-to-bed coefficient h = {h:.4g} ± {error:.2g} W/(m^2 K) over "
             f"the second half"]
    if "wall_contact_coefficient" in summary:  # (not in a summary written before them)
        h_ws, h_pen = summary["wall_contact_coefficient"], summary["penetration_coefficient"]
        lines.append(f"millRun: heat: what bounds h: the wall contacts' h_ws = {h_ws[0]:.4g} ± "
                     f"{h_ws[1]:.2g}, penetration theory's h_pen = {h_pen[0]:.4g} ± "
                     f"{h_pen[1]:.2g} W/(m^2 K) (bed conductivity "
                     f"{summary['bed_conductivity'][0]:.3g} W/(m K), penetration depth "
                     f"{summary['penetration_depth'][0]:.2g} m a pass)")
    return lines


# Impact energies (J/m) at which the summary prints the impacts per second.
IMPACT_LEVELS = (1e-5, 1e-4, 1e-3, 1e-2)
KINDS = ("grain-grain", "grain-wall")


def collision_lines(summary):
    """The summary's lines of a run that recorded its collision events."""
    start, end = summary["collision_window"]
    rate, energy, share = (summary[key] for key in ("collision_rate", "mean_impact_energy",
                                                    "dissipation_share"))
    lines = [f"millRun: collisions, t = {start:.4g} to {end:.4g} s: " + "; ".join(
        f"{name} {rate[k]:.4g}/s" + (f" (mean impact energy {energy[k]:.3g} J/m)"
                                     if rate[k] > 0 else "")
        for k, name in enumerate(KINDS))]
    if not rate.sum() > 0:
        return lines + ["  no collision ended in the window"]
    parts = ", ".join(f"{name} {part} {100 * share[k, p]:.1f} %" for k, name in enumerate(KINDS)
                      for p, part in enumerate(("normal", "tangential", "rolling"))
                      if p < 2 or share[k, 2] != 0)
    lines.append(f"  dissipated by the closed events {summary['dissipated_power']:.4g} W/m: "
                 f"{parts}")
    lines.append("  impacts per second with an impact energy of at least " + ", ".join(
        f"{level:g}" for level in IMPACT_LEVELS) + " J/m: " + "; ".join(
        f"{name} " + " ".join(f"{mill.collision_rate_at(summary, k, 0, level):.4g}"
                             for level in IMPACT_LEVELS) for k, name in enumerate(KINDS)))
    closed, still_open, work, balance, elastic = summary["collision_ledger"]
    events = closed + still_open
    lines.append(f"  energy ledger over the run: closed events {closed:.6g} + open "
                 f"{still_open:+.6g} = {events:.6g} J/m, the contacts' work {work:.6g} "
                 f"(relative difference {(events - work) / max(abs(work), 1e-300):.1e}); "
                 f"work - elastic change {work - elastic:.6g} against the energy balance's "
                 f"dissipated {balance:.6g} (the integrator's error "
                 f"{(work - elastic - balance) / max(abs(balance), 1e-300):+.1e})")
    f, kind, angle = mill.most_worn_face(summary)
    wear = summary["face_wear_rate"][f]
    by_kind = {name: summary["face_wear_rate"][summary["face_kind"] == name, 2].sum()
               for name in ("leading", "top", "trailing", "shell")}
    lines.append(f"  wear: most shear work on face {f} ({kind}, at {angle:.0f} deg at t = 0): "
                 f"{wear[2]:.3g} W/m, Archard {wear[3]:.3g} W/m, {wear[0]:.3g} impacts/s; shear "
                 f"work by kind of face: " + ", ".join(
                     f"{name} {value:.3g} W/m" for name, value in by_kind.items() if value))
    if "breakage_rate" in summary:
        e50, sigma, emax = summary["breakage"]
        lines.append(f"  breakage (E50 {e50:g} J/kg, sigma {sigma:g}, Emax {emax:g} J/kg), per "
                     f"grain per second by class: " + ", ".join(
                         f"species {c // mill.SIZE_CLASSES} size {c % mill.SIZE_CLASSES} "
                         f"({n} grains) {value:.3g}"
                         for c, (n, value) in enumerate(zip(summary["class_grains"],
                                                             summary["breakage_rate"])) if n))
    return lines


def mixing_lines(summary, samples=8):
    """The summary's lines of a run of two species: the mixing index
    against turns (at about ``samples`` frames), the turns to a mixed
    charge and the segregation index at the end."""
    curve = summary["mixing"]
    shown = curve[np.unique(np.linspace(0, len(curve) - 1, samples).round().astype(int))]
    lines = ["millRun: mixing index M (Lacey; 0 segregated, 1 random) against turns: "
             + ", ".join(f"{m:.2f} at {t:.3g}" for _, t, m in shown)]
    turns = summary["mixing_turns"]
    lines.append(f"millRun: M reached {mill.MIXED_INDEX:g} after {turns:.3g} turns"
                 if math.isfinite(turns) else
                 f"millRun: M = {mill.MIXED_INDEX:g} not reached in {curve[-1, 1]:.3g} turns")
    mean, error = summary["averages"]["segregation_index"]
    lines.append(f"millRun: segregation index S = {mean:.3g} ± {error:.2g} over the second "
                 f"half (block means; > 0: species 0 nearer the core of the bed; --repeats "
                 f"gives the error across independent starts)")
    return lines


def valid_frames(folder, last):
    """What a stopped run leaves: its frames 0 to ``last``."""
    return (f"Frames 0 to {last} in {folder}/ are valid." if last >= 0
            else f"No frame was written to {folder}/.")


def make_folder(folder):
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as err:
        raise RunError(f"--out {folder}: cannot make the folder: {err.strerror}") from None


def new_result_folder(folder):
    """Make ``folder`` if needed and remove the frames and summary of an
    earlier run."""
    make_folder(folder)
    for old in mill.list_frames(folder):
        os.remove(old)
    remove_summary(folder)


def remove_summary(folder):
    """The summary says the run is finished: it is not while frames are added."""
    with contextlib.suppress(FileNotFoundError):
        os.remove(mill.summary_path(folder))


# ---------------------------------------------------------- built-in engine ---
#
# The built-in engine steps its runs, one or the runs of a sweep's ensemble,
# as one mill.Ensemble (a lone run is an ensemble of one): each run keeps
# its own time step, law, clock and frames, one array program steps them
# all.  A run that goes unstable leaves with its error and the others go on
# unchanged.

class MillEngine:
    """The built-in engine of the runs ``plans`` {key: RunPlan} (at one
    step), with ``args``' --brief-api: ``stepper``, a
    mill.Ensemble (stepped by the brief's list API for --brief-api), and the words of its runs'
    headers and closing lines."""

    def __init__(self, plans, args):
        self.size, self.brief_api = len(plans), args.brief_api
        try:
            self.stepper = mill.Ensemble([p.scene for p in plans.values()],
                                         [p.state for p in plans.values()], keys=list(plans),
                                         brief_api=args.brief_api)
        except ValueError as err:
            raise RunError(str(err)) from None

    @classmethod
    def plan(cls, args, resume, jitter=0.0):
        return plan_run(args, resume, mill.__version__, jitter)

    @classmethod
    def ensemble_size(cls, args):
        """The most runs of a sweep one engine steps together."""
        return 1 if args.brief_api else args.ensemble

    def describe(self, plan):
        together = f" in an ensemble of {self.size} runs (mill.Ensemble)" if self.size > 1 else ""
        return (f"{'turning' if plan.scene.rotate_boundary else 'fixed'} segments, "
                f"{'brief list API' if self.brief_api else 'fast path'}{together} -> "
                f"{plan.folder}/")

    def closing(self, view, done, wall, rate):
        if self.size == 1:
            return (f"{done} steps in {wall:.1f} s ({rate:.2f} us per grain-step)",
                    f", {view.rebuilds} neighbour-list rebuilds")
        return (f"{done} steps in {wall:.1f} s in an ensemble ({rate:.2f} us per grain-step "
                f"over its grains)", f", {view.rebuilds} neighbour-list rebuilds of the ensemble")

    def resume_hint(self, plan):
        return (f"Continue with: python millRun.py --resume --out {plan.folder} "
                f"{plan.length_option}")

    def interrupt(self):
        pass

    def close(self):
        pass


def load_for_resume(folder):
    """The scene and the state of the last readable frame of a result
    folder, and the number of the frame to write next."""
    try:
        scene = mill.read_scene(folder)
        paths = mill.list_frames(folder)
    except mill.ResultError as err:
        raise RunError(f"--resume: {err}: nothing to resume") from None
    if scene.format_version != mill.FORMAT_VERSION:
        raise RunError(f"--resume: {folder} is format version {scene.format_version}, "
                       f"written before the frames held the observables; it cannot be "
                       f"continued in version {mill.FORMAT_VERSION}: run it again without "
                       f"--resume (millAnimate.py still replays it)")
    for path in reversed(paths):
        try:
            frame = mill.read_frame(path, scene)
        except mill.ResultError as err:  # a damaged frame: try the one before
            print(f"millRun: warning: skipping {err}", file=sys.stderr)
            continue
        return scene, mill.State.from_frame(frame), mill.frame_number(path) + 1
    raise RunError(f"--resume: no complete frame in {folder}")


# ----------------------------------------------------------- LAMMPS engine ---
#
# The same scene on LAMMPS (its GRANULAR package), for scenes that outgrow one
# process: millRun writes a data file and an input script into
# <out>/lammps/, runs them (``mpirun -np RANKS lmp -in in.mill``) and turns
# each frame's dumps into a frame of the result folder, so millAnimate.py and
# the summary read it as any other.  The brief's law in LAMMPS' terms (the
# table of .readme/lammps.md):
#
#   fn = max(0, kn d^1.5 - gn u_n)   pair_style granular: hertz k gn, with
#                                    k = kn / sqrt(R*) (lammps_hertz_coefficient),
#                                    damping velocity, limit_damping
#   ft = -kt dt - gt u_t, |ft|<=mu fn  tangential linear_history kt gt/gn mu
#
# LAMMPS' k multiplies sqrt(R*), R* = r_i r_j / (r_i + r_j), which the brief's
# kn does not: grains are given atom types by radius class and each pair of
# classes the k of its class radii (radius_classes bounds the error of kn).  A
# wall's R* is the grain's radius against a flat face and 2 r Rd / (2 Rd - r)
# against LAMMPS' cylinder (cylinder_effective_radius), so every radius class
# has a wall fix of its own per kind of face.
#
# The section's door is at its end: LammpsEngine (a run, or --prepare's
# files) and LammpsCollector (--collect), the engines ``run`` drives; above
# them, the law's mapping, the files (write_lammps) and a frame read back
# (LammpsState, read_lammps_frame, check_lammps_state).

LAMMPS_FOLDER = "lammps"  # subfolder of --out: data file, input script, dumps, log
KN_TOLERANCE = 0.005      # largest relative error of kn that the radius classes allow
WORK_SAMPLING = 10        # steps between samples of the walls' power (their work's mean)
LAMMPS_INSTALL = ('pip install ".[lammps]" in this project (the PyPI package lammps '
                  'with MPI, lammps[mpi]), or put a LAMMPS executable built with the '
                  'GRANULAR package on the PATH as lmp')


def lammps_hertz_coefficient(kn, reff):
    """LAMMPS' ``hertz`` k for the brief's kn: LAMMPS' normal force is
    k sqrt(R*) d^1.5 and the brief's kn d^1.5, so k = kn / sqrt(R*) (R*, m)."""
    return kn / np.sqrt(reff)


def cylinder_effective_radius(r, drum_radius):
    """R* of a grain of radius r against LAMMPS' ``region cylinder`` seen from
    inside: LAMMPS gives the concave wall the radius -2 Rd, so
    R* = r (-2 Rd) / (r - 2 Rd) = 2 r Rd / (2 Rd - r), m."""
    return 2.0 * r * drum_radius / (2.0 * drum_radius - r)


def radius_classes(r, classes=None, tolerance=KN_TOLERANCE):
    """Atom types by radius class: ``classes`` geometric bins between the
    smallest and largest radius, each with the geometric middle of its bin as
    its radius.  A grain's radius is then within a factor q^(1/2) of its
    class radius (q, the bins' ratio), and so is a pair's R*, so the kn that
    LAMMPS applies is within a factor q^(1/4) of the brief's: the default
    number of classes is the fewest for which q^(1/4) - 1 <= ``tolerance``.

    Scenes with no more distinct radii than that get a class per radius, and
    kn exactly.  Returns the class of each grain (n,) (0-based), the class
    radii (K,) and the bound on the relative error of kn, q^(1/4) - 1."""
    r = np.asarray(r, dtype=float)
    rmin, rmax = (float(r.min()), float(r.max())) if len(r) else (1.0, 1.0)
    spread = math.log(rmax / rmin)
    if classes is None:
        classes = max(1, math.ceil(spread / (4.0 * math.log1p(tolerance)) - 1e-9))
        distinct, grain_class = np.unique(r, return_inverse=True)
        if len(distinct) <= classes:  # a class per radius: kn exact
            return grain_class.ravel(), distinct, 0.0
    if classes < 1:
        raise RunError(f"--radius-classes must be >= 1, got {classes}")
    step = spread / classes
    grain_class = (np.minimum((np.log(r / rmin) / step).astype(int), classes - 1)
                   if step > 0 else np.zeros(len(r), dtype=int))
    radii = rmin * np.exp(step * (np.arange(classes) + 0.5))
    return grain_class, radii, math.expm1(0.25 * step)


# LAMMPS allows 32 groups, "all" one of them: the input script makes one
# per atom type (its wall fixes act per type).
LAMMPS_MAX_TYPES = 31


def lammps_types(scene, classes=None):
    """LAMMPS atom types of a scene's grains: one per species and radius
    class, the radius classes (``radius_classes``, ``classes`` of them or the
    default) drawn over each species' own radii, species 0's types first, so
    that a type's grains share a radius class (LAMMPS' Hertz coefficient is
    set per pair of types) and a density (``set type ... density/disc``).
    One species: the radius classes of all the grains.  RunError, naming
    --radius-classes, when they are more than LAMMPS allows.

    Returns each grain's type (n,) (0-based), each type's radius (m) and
    density (kg/m^3), and the bound on the relative error of kn."""
    species, specs = mill.species_of(scene)
    r = np.asarray(scene["radius"], dtype=float)
    grain_type, radii, densities, kn_error = np.zeros(len(r), dtype=int), [], [], 0.0
    for k, (_, _, density, _) in enumerate(specs):
        mine = species == k
        if not mine.any():
            continue
        grain_class, class_radius, error = radius_classes(r[mine], classes)
        grain_type[mine] = len(radii) + grain_class
        radii += list(class_radius)
        densities += [float(density)] * len(class_radius)
        kn_error = max(kn_error, error)
    if len(radii) > LAMMPS_MAX_TYPES:
        per = LAMMPS_MAX_TYPES // len(specs)
        raise RunError(f"--engine lammps: {len(radii)} atom types (the radius classes that "
                       f"keep kn within {100 * KN_TOLERANCE:g} % for each of "
                       f"{len(specs)} species), but LAMMPS allows "
                       f"{LAMMPS_MAX_TYPES} (32 groups, one of them all): give "
                       f"--radius-classes {per} or fewer")
    return grain_type, np.array(radii), np.array(densities), kn_error


def lammps_boundary(ends, mesh):
    """The boundary as LAMMPS regions: a dict with ``drum_radius`` (m),
    ``lifters``, a list of (angle, top, half_width) for rectangular lifter bars
    (centre line's angle, rad; the top face's distance from the axis and half
    the bar's width, m), and ``shell`` (nseg,), whether each segment is a chord
    of the drum's circle (its cylinder's; the others are the bars').  What it accepts: a regular polygon centred on the
    origin (a smooth drum: LAMMPS' circle through its vertices), and that
    circle's polygon with rectangular bars whose sides are parallel to their
    centre lines (``meshes/make_meshes.py``'s mill).  Anything else is refused
    with a RunError naming the problem."""
    refuse = (f"--engine lammps runs a drum (a regular polygon centred on the origin) or "
              f"a drum with rectangular lifters (meshes/make_meshes.py's mill); {mesh} ")
    radius = np.hypot(ends[..., 0], ends[..., 1])
    drum = float(radius.max())
    tol = 1e-6 * drum
    on_shell = radius >= drum - tol
    if is_smooth_drum(ends):
        return dict(drum_radius=drum, lifters=[], shell=np.ones(len(ends), dtype=bool))
    if not on_shell.all(axis=1).any():
        raise RunError(refuse + "is neither: none of its segments is a chord of a circle "
                                "about the origin")
    lifter_segments = ~on_shell.all(axis=1)
    # Chains of consecutive lifter segments (the mesh is one closed loop).
    chains, current = [], []
    for k in range(len(ends)):
        if lifter_segments[k]:
            current.append(k)
        elif current:
            chains.append(current)
            current = []
    if current:
        if chains and lifter_segments[0]:
            chains[0] = current + chains[0]
        else:
            chains.append(current)
    lifters = []
    for chain in chains:
        pts = ends[chain].reshape(-1, 2)
        angle = math.atan2(*pts.mean(axis=0)[::-1])
        u, s = mill.rotate_points(pts, -angle).T
        top, half = float(u.min()), float(np.abs(s).max())
        on_side = (np.abs(np.abs(s) - half) <= tol) & (u >= top - tol)
        on_top = (np.abs(u - top) <= tol) & (np.abs(s) <= half + tol)
        ends_on_shell = radius[chain[0], 0] >= drum - tol and radius[chain[-1], 1] >= drum - tol
        if not ((on_side | on_top).all() and on_top.any() and ends_on_shell
                and (s > half - tol).any() and (s < tol - half).any()):
            raise RunError(refuse + f"has a lifter at {math.degrees(angle):.1f} deg that is "
                                    f"not a rectangular bar with sides parallel to its centre "
                                    f"line")
        lifters.append((angle, top, half))
    return dict(drum_radius=drum, lifters=lifters, shell=~lifter_segments)


def write_lammps(folder, scene, state, frame_steps, classes=None):
    """Write the data file and input script of a new run of ``scene``
    (mill.Scene or meta dict) from ``state`` (mill.State: positions,
    velocities, spins) into ``folder``/lammps and return (input script's
    path, radius classes' kn error).  ``frame_steps``: the step of each
    frame (frame_steps), frame 0 first.  Each frame is a ``write_dump`` of
    the atoms (atoms.K.dump) and of the touching pairs (pairs.K.dump); the
    input prints "mill frame K WORK" after writing them."""
    out = os.path.join(folder, LAMMPS_FOLDER)
    os.makedirs(out, exist_ok=True)
    for old in os.listdir(out):
        if old.endswith(".dump"):
            os.remove(os.path.join(out, old))
    ends, r, x = scene["segments"], scene["radius"], state.x
    walls = lammps_boundary(ends, scene["mesh"])
    kn, gn, kt, gt, mu = (float(p) for p in scene["param"])
    grain_type, type_radius, type_density, kn_error = lammps_types(scene, classes)
    drum = walls["drum_radius"]
    margin = 4.0 * float(r.max()) if len(r) else drum
    lo, hi = ends.reshape(-1, 2).min(axis=0) - margin, ends.reshape(-1, 2).max(axis=0) + margin
    f = "{:.17g}".format
    data = [f"mill scene {scene['mesh']}: {len(r)} grains (millRun.py --engine lammps)", "",
            f"{len(r)} atoms", f"{len(type_radius)} atom types", "",
            f"{f(lo[0])} {f(hi[0])} xlo xhi", f"{f(lo[1])} {f(hi[1])} ylo yhi",
            "-0.5 0.5 zlo zhi", "", "Atoms # sphere", ""]
    # diameter and a density LAMMPS overrides (set density/disc: rho pi r^2)
    data += [f"{k + 1} {c + 1} {f(2.0 * rk)} {f(type_density[c])} {f(xk)} {f(yk)} 0"
             for k, (c, rk, (xk, yk)) in enumerate(zip(grain_type, r, x))]
    with open(os.path.join(out, "data.mill"), "w") as fh:
        fh.write("\n".join(data) + "\n")

    law = (f"{f(gn)} tangential linear_history {f(kt)} {f(gt / gn if gn > 0 else 0.0)} "
           f"{f(mu)} damping velocity limit_damping")
    heat = lammps_heat(scene, state)
    pair_law = law if heat is None else law + f" heat radius {f(heat['conductivity'])}"
    omega = float(scene["omega"])
    gravity = np.asarray(scene["gravity"], dtype=float)
    skin = 0.6 * float(r.mean()) if len(r) else 1e-3
    lines = [
        f"# {scene['mesh']} with {len(r)} grains, written by millRun.py --engine lammps.",
        "# Run here or on a cluster: mpirun -np 64 lmp -in in.mill",
        "units si", "dimension 2", "boundary f f p", "atom_style sphere",
        "atom_modify map array", "comm_modify vel yes", "processors * * 1",
        "read_data data.mill"]
    if len(set(type_density)) == 1:
        lines.append(f"set group all density/disc {f(type_density[0])}  # m = rho pi r^2, "
                     f"per metre")
    else:
        lines += [f"set type {t + 1} density/disc {f(rho)}  # m = rho pi r^2, per metre"
                  for t, rho in enumerate(type_density)]
    if heat is not None:  # (a temperature per atom, integrated by fix heat/flow below)
        lines.append("fix temperature all property/atom temperature heatflow ghost yes")
        lines += [f"set atom {k + 1} temperature {f(t)}" for k, t in enumerate(heat["start"])]
    v, w = np.asarray(state.v, dtype=float), np.asarray(state.w, dtype=float)
    for k in np.flatnonzero(np.any(v != 0.0, axis=1) | (w != 0.0)):
        lines.append(f"set atom {k + 1} vx {f(v[k, 0])} vy {f(v[k, 1])} omega 0 0 {f(w[k])}")
    lines += [
        f"neighbor {f(skin)} bin", "neigh_modify delay 0 every 1 check yes",
        "pair_style granular",
        f"# k = kn / sqrt(R*) for each pair of radius classes (kn = {f(kn)}; kn within "
        f"{100 * kn_error:.2g} %)"]
    for a in range(len(type_radius)):
        for b in range(a, len(type_radius)):
            reff = type_radius[a] * type_radius[b] / (type_radius[a] + type_radius[b])
            lines.append(f"pair_coeff {a + 1} {b + 1} hertz "
                         f"{f(lammps_hertz_coefficient(kn, reff))} {pair_law}")
    lines += [f"variable theta equal {f(omega)}*time  # the boundary's angle, rad",
              f"region drum cylinder z 0 0 {f(drum)} -0.5 0.5 side in "
              f"rotate v_theta 0 0 0 0 0 1"]
    for k, (angle, top, half) in enumerate(walls["lifters"]):
        lines += [f"variable lifter{k} equal {f(angle)}+v_theta",
                  f"region lifter{k} block {f(top)} {f(drum + (drum - top))} {f(-half)} "
                  f"{f(half)} -0.5 0.5 side out rotate v_lifter{k} 0 0 0 0 0 1"]
    wall_fixes = []
    for c, rc in enumerate(type_radius):
        lines.append(f"group class{c + 1} type {c + 1}")
        faces = [("drum", cylinder_effective_radius(rc, drum))]
        faces += [(f"lifter{k}", rc) for k in range(len(walls["lifters"]))]
        for region, reff in faces:
            name = f"w{region}_{c + 1}"
            wall_fixes.append((name, region))
            # (a wall with a heat model must have a temperature: adiabatic
            # walls have none; LAMMPS' contact radius sqrt(R* overlap) takes
            # the cylinder's R*, mill's the grain's r: k sqrt(r / R*) gives
            # mill's conductance, tests/test_lammps.py)
            wall_law, wall_heat = law, ""
            t_wall = None if heat is None else heat["drum" if region == "drum" else "lifters"]
            if t_wall is not None:
                wall_law += f" heat radius {f(heat['conductivity'] * math.sqrt(rc / reff))}"
                wall_heat = f" temperature {f(t_wall)}"
            lines.append(f"fix {name} class{c + 1} wall/gran/region granular hertz "
                         f"{f(lammps_hertz_coefficient(kn, reff))} {wall_law} region "
                         f"{region} contacts{wall_heat}")
    if gravity.any():
        g = float(np.hypot(*gravity))
        lines.append(f"fix gravity all gravity {f(g)} vector {f(gravity[0] / g)} "
                     f"{f(gravity[1] / g)} 0")
    if heat is not None:
        lines.append(f"fix heat all heat/flow constant {f(heat['capacity'])}")
    lines += ["fix integrate all nve/sphere disc", "fix plane all enforce2d",
              f"timestep {f(float(scene['dt']))}"]
    # Each region's wall contacts per atom (a fix's array is zero outside its
    # class, so a sum over the classes picks the atom's own), and the power
    # the walls put into the grains, F . (omega x contact point).
    regions = ["drum"] + [f"lifter{k}" for k in range(len(walls["lifters"]))]
    columns = []
    for region in regions:
        names = [name for name, reg in wall_fixes if reg == region]
        for col, what in ((1, "n"), (2, "fx"), (3, "fy"), (5, "px"), (6, "py")):
            lines.append(f"variable {region}_{what} atom " + "+".join(
                f"f_{name}[{col}]" for name in names))
            columns.append(f"v_{region}_{what}")
    power = "+".join(f"v_{g}_fx*(-{f(omega)}*v_{g}_py)+v_{g}_fy*({f(omega)}*v_{g}_px)"
                     for g in regions)
    lines += [f"variable wall_power atom {power}",
              "compute wall_power all reduce sum v_wall_power",
              # sampled every WORK_SAMPLING steps: the atom-style sums cost
              # more than the wall contacts themselves when evaluated each step
              f"fix wall_work all ave/time {WORK_SAMPLING} 1 {WORK_SAMPLING} c_wall_power "
              f"ave running",
              "compute pair_atoms all property/local patom1 patom2 cutoff radius",
              "compute pair_forces all pair/local dist force p1 p2 p10 p11 cutoff radius",
              f"thermo {max(1, frame_steps[-1])}", "thermo_modify lost error"]
    if heat is not None:
        lines.append("compute temperature all property/atom temperature")
        columns.append("c_temperature")
    atoms = ("id x y vx vy omegaz fx fy tqz " + " ".join(columns))
    local = ("c_pair_atoms[1] c_pair_atoms[2] c_pair_forces[1] c_pair_forces[2] "
             "c_pair_forces[3] c_pair_forces[4] c_pair_forces[5] c_pair_forces[6]")
    lines.append("variable work equal f_wall_work*time  # the walls' work since t = 0, J/m")
    for k, step in enumerate(frame_steps):
        lines += ["run 0 post no" if k == 0 else
                  f"run {step - frame_steps[k - 1]} pre no post no",
                  f"write_dump all custom atoms.{k}.dump {atoms} modify sort id "
                  f"format float %.17g",
                  f"write_dump all local pairs.{k}.dump {local} modify format float %.17g",
                  f"print \"mill frame {k} ${{work}}\""]
    path = os.path.join(out, "in.mill")
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    return path, kn_error


def lammps_heat(scene, state):
    """What the LAMMPS files of a heated scene need (LAMMPS' heat radius with
    fix heat/flow: mill's law, tests/test_heat.py): one conductivity and one
    specific heat (LAMMPS takes one per pair of types and one constant), the
    temperature of the drum's cylinder ("drum": its shell's segments) and of
    the lifters' blocks ("lifters": the other segments), each one value or
    None (adiabatic), the atoms' start temperatures; None for a scene without
    heat.  RunError names what it cannot give: several conductivities or heat
    capacities, walls heated in part of the shell or of the lifters."""
    thermal = scene.get("thermal", False) if isinstance(scene, dict) else scene.thermal
    if not thermal:
        return None
    k, c = np.unique(scene["conductivity"]), np.unique(scene["heat_capacity"])
    if len(k) > 1 or len(c) > 1:
        raise RunError("the LAMMPS engine takes one --conductivity and one --heat-capacity "
                       "(its heat/flow has one constant, its heat radius one k per pair of "
                       "types): give one value each")
    wall = np.asarray(scene["wall_temperature"], dtype=float)
    shell = lammps_boundary(np.asarray(scene["segments"], dtype=float), scene["mesh"])["shell"]
    regions = {}
    for region, mine in (("drum", shell), ("lifters", ~shell)):
        hot = np.isfinite(wall[mine])
        if hot.any() and (not hot.all() or len(np.unique(wall[mine])) > 1):
            raise RunError("the LAMMPS engine heats the shell and the lifters each at one "
                           "temperature or not at all: --heated-arc runs on the built-in "
                           "engine only")
        regions[region] = float(wall[mine][0]) if hot.any() else None
    n = len(scene["radius"])
    start = (np.full(n, float(scene["initial_temperature"])) if state.temperature is None
             else np.asarray(state.temperature, dtype=float))
    return dict(conductivity=float(k[0]), capacity=float(c[0]), start=start, **regions)


def read_dump(path):
    """The rows of a LAMMPS text dump (one snapshot) as a float array
    (rows, columns), and the column names."""
    with open(path) as fh:
        text = fh.read()
    _, _, body = text.partition("ITEM: ATOMS " if "ITEM: ATOMS" in text else "ITEM: ENTRIES ")
    names, _, rows = body.partition("\n")
    values = np.array(rows.split(), dtype=float)
    names = names.split()
    return values.reshape(-1, len(names)) if len(names) else values, names


class FrameError(mill.InstabilityError):
    """LAMMPS could not give a run's next frame, or gave an unsound one: the
    failure of a frame, as the built-in engine's InstabilityError is."""


class LammpsState(mill.StateMeasures):
    """A frame's state read from LAMMPS' dumps: what ``mill.frame_arrays``,
    the closing line and the energy check read of a state, so that they
    use ``mill.StateMeasures`` as for the built-in engine: x, v, w, r, mass,
    inertia, contact (``mill.Contacts``), force, torque, omega_wall, gravity,
    kn, kt, dt, time, steps, ends, energy0 and wall_work; and, as
    ``mill.SceneView`` has them for ``mill.heat_frame``, a heated scene's
    temperature, heat_capacity, conductivity, wall_conductivity (None: the
    grains'), wall_temperature, segment_heat_flow and wall_heat (else None).

    ``scene`` (mill.Scene or meta dict), the frame's ``step``, the ``atoms``
    and ``pairs`` dumps (``read_dump``), the run's energy at its start
    ``energy0`` (None: this frame is the start) and its grains' heat
    ``heat0`` (sum of m c T, J/m), the walls' ``wall_work`` since then (J/m),
    the ``frame``'s number (for its check's message) and the segments of
    the drum's cylinder, ``shell`` (``lammps_boundary``'s; None: found
    here)."""

    def __init__(self, scene, step, atoms, pairs, energy0=None, wall_work=0.0, frame=None,
                 heat0=None, shell=None):
        kn, gn, kt, gt, mu = (float(p) for p in scene["param"])
        omega = float(scene["omega"])
        self.r = np.asarray(scene["radius"], dtype=float)
        self.mass = np.asarray(scene["mass"], dtype=float)
        self.species, _ = mill.species_of(scene)
        self.inertia = 0.5 * self.mass * self.r ** 2
        self.kn, self.kt, self.omega_wall = kn, kt, omega
        self.gravity = np.asarray(scene["gravity"], dtype=float)
        self.dt = float(scene["dt"])
        self.steps, self.time = int(step), int(step) * self.dt
        self.rotate_boundary = bool(scene["rotate_boundary"])
        angle = omega * self.time if self.rotate_boundary else 0.0
        self.ends = mill.rotate_points(np.asarray(scene["segments"], dtype=float), angle)
        table, names = atoms
        column = {name: table[:, k] for k, name in enumerate(names)}
        order = np.argsort(column["id"])
        column = {name: values[order] for name, values in column.items()}
        n = len(self.r)
        if len(order) != n:
            raise FrameError(f"LAMMPS' dump has {len(order)} grains, the scene {n}: grains "
                           f"were lost (they left the drum)")
        self.x = np.stack([column["x"], column["y"]], axis=1)
        self.v = np.stack([column["vx"], column["vy"]], axis=1)
        self.w = column["omegaz"].copy()
        # LAMMPS' f holds gravity too; a frame's force is the contacts' alone.
        self.force = (np.stack([column["fx"], column["fy"]], axis=1)
                      - self.mass[:, None] * self.gravity)
        self.torque = column["tqz"].copy()
        parts = [self._pairs(pairs, kt, gt)]
        self.shell = (lammps_boundary(np.asarray(scene["segments"], dtype=float),
                                      scene["mesh"])["shell"] if shell is None else shell)
        regions = sorted({name.split("_")[1] for name in names if name.endswith("_n")})
        for region in regions:
            parts.append(self._walls(column, region, kt, gt, omega))
        fields = [np.concatenate([p[k] for p in parts]) for k in range(7)]
        fields[5] = fields[5].reshape(-1, 2)
        fields[6] = fields[6].reshape(-1, 2)
        self.contact = mill.Contacts(*fields)
        self.temperature = self.heat_capacity = self.wall_temperature = None
        self.segment_heat_flow = self.wall_heat = self.heat0 = None
        self.conductivity = self.wall_conductivity = None
        if "c_temperature" in column:
            self._heat(scene, column["c_temperature"], heat0)
        self.wall_work = float(wall_work)
        self.energy0 = self.total_energy() if energy0 is None else float(energy0)
        self.frame = frame

    def check_energy(self, tolerance=0.05):
        """The energy check of a frame (``drive``'s rule) for LAMMPS: all of
        ``check_lammps_state``; FrameError (an InstabilityError) naming it."""
        try:
            check_lammps_state(self, energy_tolerance=tolerance)
        except FrameError as err:
            raise FrameError(f"LAMMPS' frame {self.frame}: {err}") from None

    def _heat(self, scene, temperature, heat0):
        """The heat of a heated scene's frame: the dumped temperatures; the
        walls' heat since the start, the grains' heat gained (the grain
        pairs pass theirs on, to round-off); each segment's heat flow by
        mill's law from the frame's wall contacts (contact_conductance, R* =
        r: the LAMMPS files' wall k gives LAMMPS' conductance the same) at
        the dumped temperatures."""
        self.temperature = temperature.copy()
        self.heat_capacity = self.mass * np.asarray(scene["heat_capacity"], dtype=float)[
            self.species]
        self.wall_temperature = np.asarray(scene["wall_temperature"], dtype=float)
        heat = float(self.heat_capacity @ self.temperature)
        self.heat0 = heat if heat0 is None else float(heat0)
        self.wall_heat = heat - self.heat0
        c = self.contact
        walls = np.flatnonzero(c.kind == mill.WALL)
        grain, segment = c.i[walls], c.j[walls]
        self.conductivity = np.asarray(scene["conductivity"], dtype=float)[self.species]
        k = self.conductivity[grain]
        t_wall = self.wall_temperature[segment]
        hot = np.isfinite(t_wall)
        flow = (mill.contact_conductance(-c.dn[walls], self.r[grain], (k, k))
                * np.where(hot, t_wall - self.temperature[grain], 0.0))
        self.segment_heat_flow = np.bincount(segment, flow, len(self.ends))

    def _pairs(self, pairs, kt, gt):
        """Grain contacts from the pair dump: i < j, n from j to i, the force
        on i: LAMMPS' normal and tangential forces (compute pair/local's
        force and p1, p2, evaluated at the dumped state), and the tangential
        displacement that gives the latter, dt = -(ft + gt u_t)/kt with
        LAMMPS' u_t (lever arms r)."""
        table, _ = pairs
        table = table.reshape(-1, 8)
        i, j = table[:, 0].astype(int) - 1, table[:, 1].astype(int) - 1
        dist, fn = table[:, 2], table[:, 3]
        fs, dx = table[:, 4:6], table[:, 6:8]
        swap = i > j
        sign = np.where(swap, -1.0, 1.0)[:, None]
        i, j = np.where(swap, j, i), np.where(swap, i, j)
        normal = sign * dx / dist[:, None]
        fs = sign * fs
        dn = dist - self.r[i] - self.r[j]
        _, u_t_lammps = mill.normal_tangential(
            self.v[i] - self.v[j], normal, self.r[i] * self.w[i] + self.r[j] * self.w[j])
        _, ft = mill.normal_tangential(fs, normal, 0.0)
        disp = -(ft + gt * u_t_lammps) / kt if kt > 0 else np.zeros(len(ft))
        force = mill.contact_force_vectors(normal, fn, ft)
        order = np.lexsort((j, i))
        return (np.full(len(i), mill.GRAIN)[order], i[order], j[order], dn[order],
                disp[order], normal[order].ravel(), force[order].ravel())

    def _walls(self, column, region, kt, gt, omega):
        """Wall contacts of one LAMMPS region from its fixes' per-atom arrays:
        the force and contact point (on the wall's surface) of each touching
        grain; j is the segment nearest to the contact point (LAMMPS' wall
        lies within the polygon's sagitta of the mesh's segments) among the
        region's own: the shell's for the cylinder, the lifters' for a block."""
        touching = np.flatnonzero(column[f"v_{region}_n"] > 0)
        force = np.stack([column[f"v_{region}_fx"], column[f"v_{region}_fy"]], axis=1)[touching]
        point = np.stack([column[f"v_{region}_px"], column[f"v_{region}_py"]], axis=1)[touching]
        branch = self.x[touching] - point
        length = np.hypot(branch[:, 0], branch[:, 1])
        normal = branch / length[:, None]
        dn = length - self.r[touching]
        wall_velocity = omega * np.stack([-point[:, 1], point[:, 0]], axis=1)
        _, u_t = mill.normal_tangential(self.v[touching] - wall_velocity, normal,
                                         self.r[touching] * self.w[touching])
        _, ft = mill.normal_tangential(force, normal, 0.0)
        disp = -(ft + gt * u_t) / kt if kt > 0 else np.zeros(len(ft))
        # (among the region's own segments: the drum's cylinder is the shell's,
        # a lifter's block the others'; a contact by a lifter's root is the
        # cylinder's or the block's as LAMMPS has it)
        own = np.flatnonzero(self.shell == (region == "drum"))
        nearest = np.full(len(point), -1)
        if len(own) and len(point):
            mine = mill.nearest_segments(point, self.ends[own])
            nearest = np.where(mine >= 0, own[np.maximum(mine, 0)], -1)
        if (nearest < 0).any():
            raise FrameError(f"LAMMPS' wall contact at {point[nearest < 0][0]} m is farther than "
                           f"a segment's length from the mesh's segments")
        return (np.full(len(touching), mill.WALL), touching, nearest, dn, disp, normal.ravel(),
                force.ravel())


def check_lammps_state(state, overlap_limit=0.25, energy_tolerance=0.05):
    """Stop a LAMMPS run whose frame (``state``) is not sound, as the built-in
    engine's checks would (Simulation's overlap_limit, and the energy check
    of mill.StateMeasures itself): a non-finite state, an overlap beyond
    ``overlap_limit`` of the smaller radius, or energy created beyond
    ``energy_tolerance`` of the energy in motion, in the springs and from the
    walls.  Raises FrameError."""
    if not (np.isfinite(state.x).all() and np.isfinite(state.v).all()
            and np.isfinite(state.w).all()):
        raise FrameError("it holds non-finite positions or velocities: the run went "
                         "unstable; use a smaller --dt")
    try:
        mill.StateMeasures.check_energy(state, energy_tolerance)
    except mill.InstabilityError as err:
        raise FrameError(str(err)) from None
    overlap = state.max_overlap()
    if overlap > overlap_limit:
        raise FrameError(f"it has an overlap of {overlap:.0%} of a radius (limit "
                         f"{overlap_limit:.0%}): the contacts are too soft or the step too "
                         f"long; use a smaller --dt or a stiffer --kn")


def find_lammps(ranks):
    """The command that runs LAMMPS on ``ranks`` MPI ranks: lmp (beside this
    Python's executable, as pip installs it, or on the PATH), through the
    mpirun found beside it when ranks > 1.  RunError naming what to install
    when there is none."""
    here = os.path.dirname(sys.executable)
    lmp = os.path.join(here, "lmp")
    lmp = lmp if os.access(lmp, os.X_OK) else shutil.which("lmp")
    if lmp is None:
        raise RunError(f"--engine lammps: no LAMMPS executable (lmp) found: {LAMMPS_INSTALL}")
    if ranks == 1:
        return [lmp]
    mpirun = os.path.join(os.path.dirname(lmp), "mpirun")
    mpirun = mpirun if os.access(mpirun, os.X_OK) else shutil.which("mpirun")
    if mpirun is None:
        raise RunError(f"--ranks {ranks}: no mpirun found beside {lmp} or on the PATH: "
                       f"{LAMMPS_INSTALL}")
    return [mpirun, "-np", str(ranks), lmp]


def lammps_environment(command):
    """The environment for LAMMPS: the pip-installed lmp needs the MPI
    library of its environment's lib folder on LD_LIBRARY_PATH."""
    env = dict(os.environ)
    lib = os.path.join(os.path.dirname(os.path.dirname(command[-1])), "lib")
    if os.path.isdir(lib):
        env["LD_LIBRARY_PATH"] = os.pathsep.join(
            p for p in (lib, env.get("LD_LIBRARY_PATH")) if p)
    return env


def lammps_version(command):
    """The version LAMMPS gives of itself ("LAMMPS 22 Jul 2025 - Update 4"),
    from the banner of ``lmp -h``; UNRECORDED when it does not say."""
    try:
        done = subprocess.run(command[-1:] + ["-h"], capture_output=True, text=True,
                              timeout=60, env=lammps_environment(command))
    except (OSError, subprocess.SubprocessError):
        return mill.UNRECORDED
    banner = "Large-scale Atomic/Molecular Massively Parallel Simulator - "
    return next((f"LAMMPS {line.strip()[len(banner):]}" for line in done.stdout.splitlines()
                 if line.strip().startswith(banner)), mill.UNRECORDED)


def lammps_frame_line(line):
    """(frame, walls' work) from LAMMPS' line "mill frame K WORK", else None."""
    words = line.split()
    if words[:2] == ["mill", "frame"] and len(words) == 4:
        return int(words[2]), float(words[3])
    return None


def read_lammps_frame(lammps_folder, scene, steps, k, wall_work, previous):
    """Frame k of a LAMMPS run from its dumps in ``lammps_folder``: its
    LammpsState (``previous``: frame k - 1's, or None for frame 0, whose
    energy is the run's start), checked as any frame is (its check_energy).
    FrameError says why it cannot be read."""
    try:
        state = LammpsState(scene, steps[k],
                            read_dump(os.path.join(lammps_folder, f"atoms.{k}.dump")),
                            read_dump(os.path.join(lammps_folder, f"pairs.{k}.dump")),
                            None if previous is None else previous.energy0, wall_work, k,
                            None if previous is None else previous.heat0,
                            None if previous is None else previous.shell)
    except (OSError, ValueError) as err:
        raise FrameError(f"LAMMPS' frame {k} cannot be read: {err}") from None
    return state


class LammpsEngine:
    """The LAMMPS engine, the door to this section: a run's scene written as
    LAMMPS files in OUT/lammps/ and run there on --ranks MPI ranks, each frame
    read back as soon as LAMMPS has written it (and its dumps then removed: a
    frame of 100,000 grains dumps ~30 MB).  With --prepare only the files are
    written, to be run elsewhere.  One run a process: it is its own
    ``stepper`` (mill.Ensemble's interface over that one run), whose step to
    the next frame reads LAMMPS' next frame, and whose failure there (LAMMPS
    stopped, or a frame lost grains) is a FrameError."""

    @classmethod
    def plan(cls, args, resume, jitter=0.0):
        if args.ranks < 1:
            raise RunError(f"--ranks must be >= 1, got {args.ranks}")
        version = ("run elsewhere (--prepare)" if args.prepare
                   else lammps_version(find_lammps(args.ranks)))
        return plan_run(args, resume, version, jitter)

    @classmethod
    def ensemble_size(cls, args):
        return 1

    def __init__(self, plans, args):
        (key, plan), = plans.items()
        scene = plan.scene
        lammps_boundary(scene.segments, scene.mesh)  # refuse a boundary early
        if len(scene.radius) == 0:
            raise RunError("--engine lammps needs at least one grain (--grains 0 given)")
        self.ranks, self.command = args.ranks, None if args.prepare else find_lammps(args.ranks)
        lammps_heat(scene, plan.state)  # (refuse heat it cannot run before writing)
        make_folder(plan.folder)
        script, self.kn_error = write_lammps(plan.folder, scene, plan.state, plan.steps,
                                             args.radius_classes)
        self.begin(key, plan, os.path.dirname(script))

    def begin(self, key, plan, lammps_folder):
        self.key, self.scene, self.frame_steps = key, plan.scene, plan.steps
        self.lammps_folder, self.log = lammps_folder, os.path.join(lammps_folder, "log.lammps")
        self.keys, self.steps, self.stepper = [key], 0, self
        self.process, self.last = None, None
        self.last_words = collections.deque(maxlen=4)  # LAMMPS' last other lines, for a crash

    def describe(self, plan):
        where = ("prepared" if self.command is None else
                 f"LAMMPS on {self.ranks} rank{'s' if self.ranks > 1 else ''}")
        return (f"{where} (kn within {100 * self.kn_error:.2g} % by radius class) -> "
                f"{plan.folder}/ (LAMMPS files in {self.lammps_folder}/)")

    def prepared(self, plan):
        return (f"millRun: run it with: cd {self.lammps_folder} && mpirun -np RANKS lmp -in "
                f"in.mill; then python millRun.py --engine lammps --collect --out "
                f"{plan.folder}")

    # -- the stepper --------------------------------------------------------
    def step(self, nsteps):
        """On to LAMMPS' next frame (``nsteps`` steps on); {key: FrameError}
        when it cannot be had, and the run leaves."""
        try:
            self.last = self.next_frame()
        except FrameError as err:
            self.keys = []
            return {self.key: err}
        self.steps = self.last.steps
        return {}

    def view(self, key):
        return self.last

    def remove(self, keys):
        self.keys = [key for key in self.keys if key not in keys]

    def next_frame(self):
        """The next frame LAMMPS writes, read as soon as it is written (LAMMPS
        started before the first): its LammpsState.  After the last, LAMMPS
        must end with status 0."""
        if self.process is None:
            # In a session of its own, so that stopping it stops every process
            # it made (pip's lmp is a Python launcher of the real lmp; mpirun
            # starts the ranks), and Ctrl-C reaches it through ``interrupt``.
            self.process = subprocess.Popen(
                self.command + ["-in", "in.mill", "-log", "log.lammps", "-nocite"],
                cwd=self.lammps_folder, env=lammps_environment(self.command), text=True,
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
        for line in self.process.stdout:
            frame = lammps_frame_line(line)
            if frame is not None:
                state = read_lammps_frame(self.lammps_folder, self.scene, self.frame_steps,
                                          *frame, self.last)
                for name in (f"atoms.{frame[0]}.dump", f"pairs.{frame[0]}.dump"):
                    os.remove(os.path.join(self.lammps_folder, name))
                if frame[0] == len(self.frame_steps) - 1 and self.process.wait() != 0:
                    raise FrameError(self.ended(frame[0]))
                return state
            if line.strip():
                self.last_words.append(line.strip())
            if line.startswith("ERROR"):
                why = (": grains went through the wall, the time step is too large for "
                       "these contacts; use a smaller --dt" if "Lost atoms" in line else "")
                raise FrameError(f"LAMMPS stopped: {line.strip()}{why} (its log: {self.log})")
        self.process.wait()
        raise FrameError(self.ended(-1 if self.last is None else self.last.frame))

    def ended(self, last):
        return (f"LAMMPS ended with status {self.process.returncode} after frame {last} of "
                f"{len(self.frame_steps) - 1}, its last words: {' | '.join(self.last_words)} "
                f"(its log: {self.log})")

    # -- its hooks ----------------------------------------------------------
    def interrupt(self):
        """Kill LAMMPS and what it started (its session's process group)."""
        if self.process is not None:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.process.pid, signal.SIGKILL)

    def close(self):
        """At the end, whatever happened: LAMMPS stopped."""
        if self.process is not None:
            self.interrupt()
            self.process.wait()
            self.process.stdout.close()

    def closing(self, view, done, wall, rate):
        return (f"{done} steps on LAMMPS in {wall:.1f} s ({rate:.2f} us per grain-step, frames "
                f"included)", "")

    def resume_hint(self, plan):
        return "(--resume runs on the built-in engine only)"


class LammpsCollector(LammpsEngine):
    """``--collect``: the frames of a LAMMPS run made from --prepare's files
    (its dumps and log.lammps in OUT/lammps/), read as LAMMPS wrote them."""

    @classmethod
    def plan(cls, args, resume, jitter=0.0):
        """The plan of the frames LAMMPS' log says it wrote, in the folder
        --prepare made (kept; its meta.npz gets LAMMPS' version)."""
        folder = args.out
        try:
            scene = mill.read_scene(folder)
        except mill.ResultError as err:
            raise RunError(f"--collect: {err}") from None
        frames, version = collected_frames(folder)
        scene = scene._replace(engine_version=version)
        return RunPlan(folder, scene, None, frame_steps(scene, frames[-1][0]), 0, True,
                       length_option(args), "",
                       args.accuracy, not args.no_stress,
                       args.quiet)

    def __init__(self, plans, args):
        (key, plan), = plans.items()
        self.begin(key, plan, os.path.join(plan.folder, LAMMPS_FOLDER))
        self.pending = iter(collected_frames(plan.folder)[0])
        mill.write_meta(plan.folder, plan.scene)

    def describe(self, plan):
        return f"collected from LAMMPS' files in {self.lammps_folder}/ -> {plan.folder}/"

    def next_frame(self):
        return read_lammps_frame(self.lammps_folder, self.scene, self.frame_steps,
                                 *next(self.pending), self.last)

    def closing(self, view, done, wall, rate):
        return f"{done} steps on LAMMPS", ""


def collected_frames(folder):
    """The frames LAMMPS' log in ``folder``/lammps says it wrote, [(frame,
    walls' work)], and the version it gives of itself."""
    log = os.path.join(folder, LAMMPS_FOLDER, "log.lammps")
    try:
        with open(log) as fh:
            text = fh.read()
    except OSError as err:
        raise RunError(f"--collect: cannot read LAMMPS' log {log}: {err.strerror} "
                       f"(run LAMMPS in {os.path.dirname(log)}/ first)") from None
    frames = [f for f in map(lammps_frame_line, text.splitlines()) if f is not None]
    if not frames:
        raise RunError(f"--collect: LAMMPS' log {log} has no frame yet")
    version = next((f"LAMMPS {line.strip()[len('LAMMPS ('):-1]}"
                    for line in text.splitlines()
                    if line.startswith("LAMMPS (") and line.strip().endswith(")")),
                   mill.UNRECORDED)
    return frames, version


# -------------------------------------------------------------------- sweep ---
#
# Several values after the speed option (--froude, --rpm or --omega), after
# --fill, or after a law option (--mu, --restitution, --kn, --density: the
# LAW_OPTIONS) run every combination, each an ordinary run (the same frames
# and summary) in its own subfolder of --out, named by its values, such as
# froude0.3_fill0.25, or froude0.3_fill0.25_mu0.2 when --mu takes several
# (a law option's value is in the name only when it varies; with --repeats
# K, K starts of each: ..._start0 to _start<K-1>).  Each run keeps its own
# law and time step in its ensemble, so its grouping changes nothing.  The
# runs are shared out into groups of at most --ensemble, their costs
# (simulated time / time step * grains) balanced, and --jobs processes take
# the groups from a queue, the costliest first, each stepping
# its group as an ensemble (section "ensemble"; a group of one, or any run
# of --engine lammps or --brief-api, runs on its own); the parent prints one
# progress line for them all, and each run's own output goes to run.log in
# its folder.  Ctrl-C stops every run at its next frame (all frames on disk
# stay complete).  When every run has finished, sweep.csv (mill.write_sweep)
# tabulates their summaries, with --repeats a row of means across starts
# after the starts of each scene (mill.across_starts).  With --resume, a run
# whose summary.npz covers its length is finished and left alone, one with
# frames goes on from its last frame, and the others start anew.

SPEED_OPTIONS = ("froude", "rpm", "omega")
LAW_OPTIONS = ("mu", "rolling_friction", "restitution", "kn", "density")

SweepRun = collections.namedtuple("SweepRun", "name args fill scene_name start")
SweepRun.__doc__ = """A run of a sweep: its ``name`` (its subfolder), its
``args``, its ``fill`` (NaN with --grains), the ``scene_name`` of the scene
it is a start of (its name without _start<k>) and ``start``, k (0 without
--repeats)."""


def sweep_runs(args):
    """None for a single run; for a sweep, its runs as a list of SweepRun."""
    option = next((o for o in SPEED_OPTIONS if o in args.values), None)
    speeds = args.values[option] if option else [None]
    fills = args.values["fill"]
    laws = [(name, args.values[name]) for name in LAW_OPTIONS
            if len(args.values.get(name, ())) > 1]
    if len(speeds) == 1 and len(fills) == 1 and not laws and args.repeats is None:
        return None
    if args.grains is not None and len(fills) > 1:
        raise RunError(f"--grains {args.grains} fixes the number of grains, so --fill "
                       f"{' '.join(f'{f:g}' for f in fills)} cannot change it: give "
                       f"one --fill, or leave --grains out")
    for name, value in (("--jobs", args.jobs), ("--repeats", args.repeats),
                        ("--ensemble", args.ensemble)):
        if value is not None and value < 1:
            raise RunError(f"{name} must be >= 1, got {value}")
    label = option or "froude"
    runs, names = [], {}
    starts = range(1 if args.repeats is None else args.repeats)
    law_names = [name for name, _ in laws]
    for speed, fill, *law in itertools.product(speeds, fills, *(v for _, v in laws)):
        value = DEFAULT_FROUDE if speed is None else speed
        scene_name = f"{label}{value:g}" + (
            "" if args.grains is not None else f"_fill{fill:g}") + "".join(
            f"_{name}{v:g}" for name, v in zip(law_names, law))
        given = run_values(label, value, fill, law_names, law)
        if scene_name in names:
            raise RunError(f"{names[scene_name]} and {given} both make the run {scene_name}: "
                           f"give distinct values")
        names[scene_name] = given
        for start in starts:
            name = scene_name if args.repeats is None else f"{scene_name}_start{start}"
            run_args = argparse.Namespace(**{
                **vars(args), **{other: None for other in SPEED_OPTIONS}, label: value,
                "fill": fill, **dict(zip(law_names, law)),
                "out": os.path.join(args.out, name), "quiet": True, "seed": args.seed + start})
            runs.append(SweepRun(name, run_args, fill if args.grains is None else math.nan,
                                 scene_name, start))
    return runs


def run_values(label, value, fill, law_names, law):
    """A run's values as options say them: '--froude 0.3 --fill 0.25 --mu 0.2'."""
    return " ".join([f"--{label} {value!r}", f"--fill {fill:g}"]
                    + [f"--{option_name(name)} {v!r}" for name, v in zip(law_names, law)])


def option_name(name):
    """The option of an argparse name: rolling_friction -> rolling-friction."""
    return name.replace("_", "-")


def sweep(args, runs):
    """Run the sweep's ``runs`` (from sweep_runs) into args.out; write
    sweep.csv when every run has finished.  Returns the exit status."""
    began = clock.perf_counter()
    try:
        os.makedirs(args.out, exist_ok=True)
    except OSError as err:
        raise RunError(f"--out {args.out}: cannot make the folder: {err.strerror}") from None
    with contextlib.suppress(FileNotFoundError):
        os.remove(os.path.join(args.out, "sweep.csv"))
    check_engine_options(args)
    kind = engine_of(args)
    jitter = 0.0 if args.repeats is None else REPEAT_JITTER
    tasks, done_before, warnings = [], 0, []
    for index, swept in enumerate(runs):
        check_options(swept.args)
        captured = io.StringIO()
        try:
            with contextlib.redirect_stderr(captured):
                plan = plan_sweep_run(kind, swept.args, args.resume, jitter)
        except RunError as err:
            raise RunError(f"{swept.name}: {err}") from None
        lines = captured.getvalue().splitlines()
        warnings += [line for line in lines if line not in warnings]
        if plan is None:
            done_before += 1
        else:
            cost = (len(plan.steps) - 1) * float(plan.scene.frame_interval) / float(
                plan.scene.dt)
            tasks.append((cost * len(plan.scene.radius), index, swept.name, plan, lines))
    for line in warnings:
        print(line, file=sys.stderr)
    together = kind.ensemble_size(args)
    processes = args.jobs or os.cpu_count() or 1
    groups = ensemble_groups(tasks, processes, together)
    jobs = max(1, min(processes, len(groups)))
    how = (f"{len(groups)} ensemble{'s' * (len(groups) > 1)} of up to "
           f"{max(map(len, groups))} runs (mill.Ensemble), {jobs} at a time"
           if together > 1 and groups else f"{jobs} at a time")
    print(f"millRun: sweep of {len(runs)} runs in {args.out}/"
          + (f" ({done_before} finished before, {len(tasks)} to run)" if args.resume else "")
          + f", {how}; each run writes its output to run.log in its folder")
    results, stopped = run_parallel(groups, jobs, not args.quiet, args)
    # A run without a result was not started (after Ctrl-C), or its process died.
    lost = (130, "not started") if stopped else (1, "its process ended without a result")
    outcome = {index: results.get(index, lost) for _, index, _, _, _ in tasks}
    failed = [(name, outcome[index][1]) for _, index, name, _, _ in tasks
              if outcome[index][0] not in (0, 130)]
    for name, message in failed:
        print(f"millRun: error: {name}: {message} (see {os.path.join(args.out, name)}/"
              f"run.log)", file=sys.stderr)
    wall = clock.perf_counter() - began
    if stopped or failed:
        missing = sum(1 for status, _ in outcome.values() if status != 0)
        print(f"millRun: sweep {'interrupted' if stopped else 'incomplete'} after {wall:.0f} s: "
              f"{len(runs) - missing} of {len(runs)} runs finished, no sweep.csv. The same "
              f"command with --resume runs only what is missing.")
        return 130 if stopped and not failed else 2
    rows = sweep_rows(runs, args.repeats)
    path = mill.write_sweep(args.out, rows)
    print(f"millRun: sweep of {len(runs)} runs done in {wall:.0f} s; table in {path}:")
    for line in sweep_table(rows):
        print(line)
    if args.repeats is not None:
        for line in repeats_lines(rows):
            print(line)
    return 0


# --------------------------------------------------------------- calibration ---
#
# --calibrate NAME --target-angle RPM:DEG:ERR ...: each round is a sweep (the
# sweep's machinery: one ensemble of runs, each its own law) over the target
# speeds, the round's new candidate values of NAME and --repeats starts, into
# OUT/round<k>.  The residual of a candidate is the mean over the targets of
# its across-start mean angle less the target; the angle is taken to rise
# with the value (it does with the friction: .readme/regimes-and-sweeps.md).
# The first round brackets the root over the range, the next ones refine it
# by the secant through the bracket; the fit's uncertainty is the residual's
# (the across-start errors and the targets' own, combined) over the slope.
# --calibrate P Q (two values, targets at two speeds or more): each round a
# grid of candidates over a window (the ranges, then half as wide about the
# last fit), a plane per target through the candidates' angles, and the
# (P, Q) where the planes meet the targets best (``pair_fit``).  Both use
# ``calibration_round``: the one search over ensembles, whatever the values.

DEFAULT_RANGES = {"mu": (0.05, 1.0), "rolling_friction": (0.0, 0.5), "restitution": (0.1, 1.0)}
# The values whose range may start at 0 (a law without that term).
ZERO_ALLOWED = ("mu", "rolling_friction")
ANGLE_KEYS = {"surface": "angle_surface", "com": "angle_com"}


def parse_targets(texts):
    """[(rpm, degrees, error)] of --target-angle, or an error naming the one."""
    targets = []
    for text in texts or ():
        try:
            rpm, angle, error = (float(part) for part in text.split(":"))
        except ValueError:
            raise RunError(f"--target-angle {text}: need RPM:DEG:ERR, three numbers "
                           f"(e.g. 20:31.0:0.8)") from None
        if not (math.isfinite(rpm) and rpm != 0):
            raise RunError(f"--target-angle {text}: the speed must be a nonzero rpm")
        if not 0 < angle < 90:
            raise RunError(f"--target-angle {text}: the angle must be in (0, 90) degrees")
        if not (error > 0 and math.isfinite(error)):
            raise RunError(f"--target-angle {text}: the uncertainty must be > 0 degrees")
        targets.append((rpm, angle, error))
    if not targets:
        raise RunError("--calibrate needs at least one --target-angle RPM:DEG:ERR")
    return targets


def calibrate(args):
    """Fit args.calibrate (one value, or two) to the --target-angle points
    (the section comment above); print each round and the fit, write
    calibration.csv and calibration.png in args.out.  Returns the exit
    status: 0 fitted, 3 when the targets lie outside what the range
    reaches, 2 on an error."""
    targets = parse_targets(args.target_angle)
    names = list(dict.fromkeys(args.calibrate))
    if len(names) != len(args.calibrate) or len(names) > 2:
        raise RunError(f"--calibrate {' '.join(args.calibrate)}: give one value, or two "
                       f"different ones")
    ranges = calibration_ranges(names, args.calibrate_range)
    if args.candidates < 2 or args.rounds < 1:
        raise RunError("--candidates must be >= 2 and --rounds >= 1")
    several = [f"--{option_name(option)}" for option, given in args.values.items()
               if len(given) > 1 and option not in SPEED_OPTIONS + tuple(names)]
    if several:
        raise RunError(f"--calibrate {' '.join(names)}: {', '.join(several)} take one value "
                       f"here (the calibration sweeps {' and '.join(names)} and the targets' "
                       f"speeds itself)")
    if len(names) == 2 and len({rpm for rpm, _, _ in targets}) < 2:
        raise RunError(f"--calibrate {' '.join(names)}: two values need targets at two speeds "
                       f"or more (one angle cannot tell them apart)")
    starts = args.repeats or 3
    os.makedirs(args.out, exist_ok=True)
    angle = ANGLE_KEYS[args.angle]
    print("millRun: calibrating " + " and ".join(
        f"{name} in [{low:g}, {high:g}]" for name, (low, high) in zip(names, ranges)) + " to "
          + ", ".join(f"{a:g} ± {e:g}° at {rpm:g} rpm" for rpm, a, e in targets)
          + f" ({args.angle} angle, {starts} starts a candidate, at most {args.rounds} rounds)")
    search = calibrate_one if len(names) == 1 else calibrate_pair
    return search(args, names, ranges, targets, starts, angle)


def calibration_ranges(names, given):
    """[(LO, HI)] of each calibrated value: --calibrate-range's pairs, or the
    DEFAULT_RANGES; refused by name when a range is empty or out of bounds."""
    if given is not None and len(given) != 2 * len(names):
        raise RunError(f"--calibrate-range takes LO HI for each of {' '.join(names)}: "
                       f"{2 * len(names)} numbers, got {len(given)}")
    ranges = []
    for k, name in enumerate(names):
        low, high = given[2 * k:2 * k + 2] if given else DEFAULT_RANGES.get(name, (None, None))
        if low is None:
            raise RunError(f"--calibrate {name} needs --calibrate-range LO HI")
        if not (math.isfinite(low) and math.isfinite(high) and low < high) or (
                name not in ZERO_ALLOWED and low <= 0) or low < 0:
            raise RunError(f"--calibrate-range {low:g} {high:g}: need 0 <= LO < HI"
                           + ("" if name in ZERO_ALLOWED else " and LO > 0") + f" for {name}")
        ranges.append((low, high))
    return ranges


def calibrate_one(args, names, ranges, targets, starts, angle):
    """One value: a bracket over the range, then lines through a halving
    window (the section comment above)."""
    (name,), ((low, high),) = names, ranges
    means, rows, candidates = {}, [], list(np.linspace(low, high, args.candidates))
    fit = window = None
    for round_number in range(1, args.rounds + 1):
        new = [value for value in candidates if value not in means]
        if new:
            found = calibration_round(args, round_number, names, [new], targets, starts,
                                      angle, rows)
            means.update((key[0], value) for key, value in found.items())
        residual = {value: calibration_residual(means[value], targets) for value in means}
        print(f"millRun: round {round_number}: " + "; ".join(
            f"{name} {value:.4g}: {residual[value][0]:+.2f} ± {residual[value][1]:.2f}°"
            for value in sorted(residual)))
        fit = calibration_fit(residual, targets, window, (low, high))
        if fit is None or round_number == args.rounds:
            break
        value, error, (a, b) = fit
        # The next round: the fit and a quarter of the window on either side; the
        # window halves about the fit, so that the line sees less of the curve.
        quarter = (b - a) / 4
        window = (max(low, value - 2 * quarter), min(high, value + 2 * quarter))
        candidates = [v for v in (value - quarter, value, value + quarter) if low <= v <= high]
    write_calibration(args.out, names, rows)
    calibration_figure(args.out, name, means, targets, fit, args.angle)
    if fit is None:
        return calibration_out_of_reach(name, low, high, means, targets)
    value, error, _ = fit
    print(f"millRun: {name} = {value:.4g} ± {error:.2g} (a line through the candidates of the "
          f"bracket: its standard error from their scatter and the targets' uncertainty, over "
          f"its slope); every candidate, start and angle in "
          f"{os.path.join(args.out, 'calibration.csv')}")
    return 0


def calibration_round(args, k, names, axes, targets, starts, angle, rows):
    """Run round k: a sweep over the targets' speeds, the candidates (every
    combination of ``axes``' values, one list per value of ``names``) and
    ``starts`` starts into args.out/round<k> (its output in round<k>.log).
    Returns {candidate (a tuple, one value per name): [(mean, error) per
    target]} of the across-start means, and appends (round, *candidate, rpm,
    start, angle) to rows."""
    out = os.path.join(args.out, f"round{k}")
    values_of = dict(args.values, rpm=[rpm for rpm, _, _ in targets],
                     **{name: list(values) for name, values in zip(names, axes)})
    for option in ("froude", "omega"):
        values_of.pop(option, None)
    round_args = argparse.Namespace(**{**vars(args), "values": values_of, "out": out,
                                       "repeats": starts, "rpm": targets[0][0],
                                       "froude": None, "omega": None, "calibrate": None,
                                       **{name: values[0] for name, values in zip(names, axes)},
                                       "quiet": True})
    with open(os.path.join(args.out, f"round{k}.log"), "w") as log:
        with contextlib.redirect_stdout(log):
            status = sweep(round_args, sweep_runs(round_args))
    if status != 0:
        raise RunError(f"round {k}: the sweep in {out} did not finish (status {status}; "
                       f"see {out}/*/run.log)")
    table = mill.read_sweep(out)
    found = {}
    for candidate in itertools.product(*axes):
        per_target = []
        for rpm, _, _ in targets:
            at = np.isclose(table["rpm"], rpm, rtol=1e-6)
            for name, value in zip(names, candidate):
                at &= np.isclose(table[name], value, rtol=1e-6)
            mean_row = np.flatnonzero(at & (table["start"] == -1))[0]
            per_target.append((float(table[f"{angle}_mean"][mean_row]),
                               float(table[f"{angle}_se"][mean_row])))
            for i in np.flatnonzero(at & (table["start"] >= 0)):
                rows.append((k, *candidate, rpm, int(table["start"][i]),
                             float(table[f"{angle}_mean"][i])))
        found[tuple(candidate)] = per_target
    return found


def calibration_residual(per_target, targets):
    """(mean over the targets of angle - target, its standard error from the
    across-start errors) of one candidate."""
    gaps = [mean - target for (mean, _), (_, target, _) in zip(per_target, targets)]
    return float(np.mean(gaps)), error_of_mean([error for _, error in per_target])


def error_of_mean(errors):
    """The standard error of the mean of independent terms of errors ``errors``."""
    return math.sqrt(sum(e * e for e in errors)) / len(errors)


def calibration_fit(residual, targets, bracket=None, limits=(-math.inf, math.inf)):
    """(value, its uncertainty, the bracket (a, b)) of the root of the
    residual: the bracket is where it changes sign between neighbouring
    candidates (or ``bracket``, a later round's window); a straight line fitted
    through every candidate in it gives the root, its uncertainty the line's
    standard error there (from the candidates' scatter about the line, at
    least their across-start errors: the runs are chaotic, so neighbouring
    candidates scatter) and the targets' own, over the slope.  None when
    the residual does not change sign over the candidates."""
    values = sorted(residual)
    if bracket is None:
        bracket = next(((a, b) for a, b in zip(values[:-1], values[1:])
                        if residual[a][0] <= 0 <= residual[b][0]
                        or residual[b][0] <= 0 <= residual[a][0]), None)
        if bracket is None:
            return None
    a, b = bracket
    x = np.array([v for v in values if a <= v <= b])
    y = np.array([residual[v][0] for v in x])
    errors = np.array([residual[v][1] for v in x])
    slope, intercept = np.polyfit(x, y, 1)
    if slope == 0:
        return 0.5 * (a + b), b - a, bracket
    value = float(np.clip(-intercept / slope, *limits))
    scatter = (math.sqrt(float(np.sum((y - slope * x - intercept) ** 2)) / (len(x) - 2))
               if len(x) > 2 else 0.0)
    noise = max(scatter, float(np.sqrt(np.mean(errors ** 2))))
    spread = noise * math.sqrt(1 / len(x) + (value - x.mean()) ** 2
                               / max(float(np.sum((x - x.mean()) ** 2)), 1e-300))
    measured = error_of_mean([error for _, _, error in targets])
    return value, math.hypot(spread, measured) / abs(slope), bracket


def calibration_out_of_reach(name, low, high, means, targets):
    """Say which bound the targets lie beyond, and what the range reached."""
    values = sorted(means)
    edge = values[0] if calibration_residual(means[values[0]], targets)[0] > 0 else values[-1]
    reached = ", ".join(f"{mean:.1f}° at {rpm:g} rpm (target {target:g}°)"
                        for (mean, _), (rpm, target, _) in zip(means[edge], targets))
    above = edge == values[-1]
    lever = (" Sliding friction is the limit here: round disks that only slide roll too "
             "easily; rolling resistance is the lever (--rolling-friction, or --calibrate "
             "rolling_friction at a fixed --mu)." if name == "mu" and above else "")
    print(f"millRun: the targets lie {'above' if above else 'below'} what {name} in "
          f"[{low:g}, {high:g}] reaches: at {name} = {edge:.4g} the angle is {reached}.{lever}",
          file=sys.stderr)
    return 3


def calibrate_pair(args, names, ranges, targets, starts, angle):
    """Two values at once (sliding and rolling friction, as drum-calibration
    tools fit them) against targets at two speeds or more: each round a
    --candidates x --candidates grid of ensembles over the window (the
    ranges at first), a plane per target through its candidates' across-start
    angles, the two values that meet every target best (``pair_fit``), and
    the next window half as wide about them, but at least twice their
    errors either side."""
    means, rows = {}, []
    window, fit = [tuple(r) for r in ranges], None
    for round_number in range(1, args.rounds + 1):
        axes = [list(np.linspace(low, high, args.candidates)) for low, high in window]
        # (a value whose every candidate ran in an earlier round is not run again)
        axes = [[v for v in axis if not all(
            ((v, w) if k == 0 else (w, v)) in means for w in axes[1 - k])]
            for k, axis in enumerate(axes)]
        if all(axes):
            means.update(calibration_round(args, round_number, names, axes, targets, starts,
                                           angle, rows))
        inside = {key: value for key, value in means.items()
                  if all(low - 1e-12 <= v <= high + 1e-12
                         for v, (low, high) in zip(key, window))}
        fit = pair_fit(inside, targets)
        print(f"millRun: round {round_number}: {len(inside)} candidates in "
              + " x ".join(f"[{low:.4g}, {high:.4g}]" for low, high in window) + ": "
              + (pair_words(names, fit) if fit else "the planes do not meet (no fit)"))
        if fit is None or round_number == args.rounds:
            break
        # The next window: half as wide about the fit, but never narrower than
        # twice its errors (targets that do not tell the values apart keep it wide).
        value, error = fit[0], np.sqrt(np.diag(fit[1]))
        window = [(max(lo, v - half), min(hi, v + half)) for v, half, (lo, hi) in zip(
            value, (max((high - low) / 4, 2 * e) for (low, high), e in zip(window, error)),
            ranges)]
    write_calibration(args.out, names, rows)
    pair_figure(args.out, names, means, targets, fit, args.angle)
    reach = None if fit is None else [
        f"{name} {v:.4g} {'below' if v < lo else 'above'} [{lo:g}, {hi:g}]"
        for name, v, (lo, hi) in zip(names, fit[0], ranges) if not lo <= v <= hi]
    if fit is None or reach:
        print(f"millRun: the targets lie beyond what {' and '.join(names)} in their ranges "
              f"reach" + (f": the planes through the candidates meet them at "
                          f"{'; '.join(reach)}" if reach else ""), file=sys.stderr)
        return 3
    print(f"millRun: {pair_words(names, fit)} (planes through the candidates, one per target; "
          f"the errors from their scatter and the targets' uncertainty); every candidate, start "
          f"and angle in {os.path.join(args.out, 'calibration.csv')}")
    return 0


def pair_fit(means, targets):
    """The two values (p, q) whose planes meet the targets best: per target
    t a least-squares plane a_t + b_t p + c_t q through the candidates'
    across-start mean angles (``means``: {(p, q): [(mean, error) per
    target]}), then (p, q) minimising sum_t ((plane_t - T_t) / s_t)^2, s_t
    the target's error and the plane's at (p, q) combined (its noise: the
    candidates' scatter about it, at least their across-start errors).
    Returns ((p, q), covariance (2, 2), planes (T, 3)), or None with fewer
    than three candidates or planes that do not fix (p, q)."""
    keys = [key for key in sorted(means)
            if all(math.isfinite(mean) for mean, _ in means[key])]  # (angles defined)
    if len(keys) < 3:
        return None
    x = np.array([[1.0, p, q] for p, q in keys])
    normal = x.T @ x
    if np.linalg.cond(normal) > 1e12:
        return None
    planes, noise = [], []
    for t in range(len(targets)):
        y = np.array([means[key][t][0] for key in keys])
        errors = np.nan_to_num([means[key][t][1] for key in keys])  # (one start: none)
        coef = np.linalg.solve(normal, x.T @ y)
        scatter = (math.sqrt(float(np.sum((y - x @ coef) ** 2)) / (len(keys) - 3))
                   if len(keys) > 3 else 0.0)
        planes.append(coef)
        noise.append(max(scatter, float(np.sqrt(np.mean(errors ** 2)))))
    planes = np.array(planes)
    jacobian, aim = planes[:, 1:], np.array([target for _, target, _ in targets]) - planes[:, 0]
    value = np.linalg.lstsq(jacobian, aim, rcond=None)[0]
    inverse = np.linalg.inv(normal)
    for _ in range(2):  # (the planes' errors depend on where they are read)
        at = np.array([1.0, *value])
        variance = np.array([error ** 2 + (n ** 2) * float(at @ inverse @ at)
                             for (_, _, error), n in zip(targets, noise)])
        weighted = jacobian / variance[:, None]
        information = jacobian.T @ weighted
        if np.linalg.cond(information) > 1e12:
            return None
        value = np.linalg.solve(information, weighted.T @ aim)
    return value, np.linalg.inv(information), planes


def pair_words(names, fit):
    """'mu = 0.41 ± 0.05, rolling_friction = 0.1 ± 0.02 (correlation -0.8)'."""
    value, covariance, _ = fit
    error = np.sqrt(np.diag(covariance))
    correlation = covariance[0, 1] / (error[0] * error[1])
    return (", ".join(f"{name} = {v:.4g} ± {e:.2g}" for name, v, e in zip(names, value, error))
            + f" (correlation {correlation:+.2f})")


def pair_figure(folder, names, means, targets, fit, which):
    """calibration.png of two values: the candidates in the (p, q) plane,
    coloured by their mean residual over the targets, each target's line
    where its plane meets it (the fit is where the lines cross), and the fit
    with its errors."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 4.8), layout="constrained")
    keys = sorted(means)
    p, q = np.array(keys).T
    residual = np.array([calibration_residual(means[key], targets)[0] for key in keys])
    finite = np.abs(residual[np.isfinite(residual)])
    limit = max(float(finite.max()) if len(finite) else 0.0, 1e-9)
    dots = ax.scatter(p, q, c=residual, cmap="coolwarm", vmin=-limit, vmax=limit, zorder=3)
    fig.colorbar(dots, label=f"mean angle − target, {which} (°)")
    if fit is not None:
        value, covariance, planes = fit
        line = np.linspace(p.min(), p.max(), 50)
        for t, ((rpm, target, _), (a, b, c)) in enumerate(zip(targets, planes)):
            if c != 0:
                ax.plot(line, (target - a - b * line) / c, color=f"C{t}",
                        label=f"{target:g}° at {rpm:g} rpm")
        error = np.sqrt(np.diag(covariance))
        ax.errorbar(*value, xerr=error[0], yerr=error[1], fmt="k*", ms=12, label="fit", zorder=4)
    ax.set(xlabel=names[0], ylabel=names[1], ylim=(q.min() - 0.05 * np.ptp(q),
                                                   q.max() + 0.05 * np.ptp(q)))
    ax.legend(fontsize=8)
    fig.savefig(os.path.join(folder, "calibration.png"), dpi=100)
    plt.close(fig)


def write_calibration(folder, names, rows):
    """calibration.csv: round, the candidate's values (one column per name),
    rpm, start, angle (°)."""
    path = os.path.join(folder, "calibration.csv")
    with open(path, "w") as f:
        f.write(f"round,{','.join(names)},rpm,start,angle\n")
        for k, *values, rpm, start, angle in rows:
            f.write(",".join([str(k)] + [f"{value:.10g}" for value in values]
                             + [f"{rpm:.10g}", str(start), f"{angle:.10g}"]) + "\n")
    return path


def calibration_figure(folder, name, means, targets, fit, which):
    """calibration.png: the angle against the candidates, a line per target
    speed with the across-start errors, the target bands and the fit."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 4.4), layout="constrained")
    values = sorted(means)
    for t, (rpm, target, error) in enumerate(targets):
        c = f"C{t}"
        ax.errorbar(values, [means[v][t][0] for v in values],
                    [means[v][t][1] for v in values], fmt="o-", color=c, label=f"{rpm:g} rpm")
        ax.axhspan(target - error, target + error, color=c, alpha=0.15)
    if fit is not None:
        ax.axvline(fit[0], color="k", lw=1, label=f"fit {fit[0]:.3g} ± {fit[1]:.2g}")
        ax.axvspan(fit[0] - fit[1], fit[0] + fit[1], color="k", alpha=0.08)
    ax.set(xlabel=name, ylabel=f"dynamic angle of repose, {which} (°)")
    ax.legend(fontsize=8)
    fig.savefig(os.path.join(folder, "calibration.png"), dpi=100)
    plt.close(fig)


def sweep_rows(runs, repeats):
    """The rows of sweep.csv: one per run, and with --repeats, after the
    starts of each scene, the row of their means (mill.across_starts)."""
    rows = []
    for scene_name in dict.fromkeys(swept.scene_name for swept in runs):
        starts = [mill.sweep_row(p.name, p.args.out, p.fill, p.scene_name, p.start,
                                 p.args.seed, 1 if repeats is None else repeats)
                  for p in runs if p.scene_name == scene_name]
        rows += starts + ([mill.across_starts(starts)] if repeats is not None else [])
    return rows


def repeats_lines(rows):
    """What a --repeats sweep prints: per scene, each observable's mean over
    the starts ± its standard error across starts, beside the block-average
    errors of the starts (which assume independent blocks)."""
    lines = []
    for mean in (row for row in rows if row["start"] == -1):
        starts = [row for row in rows if row["scene"] == mean["scene"] and row["start"] >= 0]
        lines.append(f"millRun: {mean['scene']}: mean over {mean['starts']} starts ± its "
                     f"standard error across starts; beside, the block-average errors of the "
                     f"starts (smallest to largest):")
        two_species = math.isfinite(mean["com1_x_mean"])
        for key in mill.OBSERVABLE_KEYS:
            if key in mill.SPECIES_OBSERVABLES and not two_species:
                continue
            unit = mill.OBSERVABLES[key][0]
            value, error = mean[f"{key}_mean"], mean[f"{key}_se"]
            blocks = [row[f"{key}_se"] for row in starts if math.isfinite(row[f"{key}_se"])]
            block = f"{min(blocks):.2g} to {max(blocks):.2g}" if blocks else "-"
            text = ("undefined in every start" if math.isnan(value) else
                    f"{value:11.4g} ± {error:<9.2g} {'' if unit == '-' else unit:6}")
            lines.append(f"  {key:18} {text}  (block errors {block})")
        if two_species:
            mixed = sum(math.isfinite(row["mixing_turns"]) for row in starts)
            lines.append(f"  {'mixing_turns':18} " + (
                f"{mean['mixing_turns']:11.4g} ± {mean['mixing_turns_se']:<9.2g} turns to M = "
                f"{mill.MIXED_INDEX:g}" if mixed == len(starts) else
                f"M = {mill.MIXED_INDEX:g} reached in {mixed} of {len(starts)} starts"))
    return lines


def ensemble_groups(tasks, jobs, size):
    """The tasks [(cost, index, name, plan, warnings)] of a sweep in groups of at most
    ``size``, each run by one process as an ensemble: at least ``jobs``
    groups when there are that many tasks (so every process has one), each
    task put in the group of least cost so far, the costliest first (LPT);
    the groups come costliest first."""
    if not tasks:
        return []
    count = min(len(tasks), max(jobs, -(-len(tasks) // size)))
    groups, costs = [[] for _ in range(count)], [0.0] * count
    for task in sorted(tasks, key=lambda t: (-t[0], t[1])):
        g = min((g for g in range(count) if len(groups[g]) < size), key=costs.__getitem__)
        groups[g].append(task)
        costs[g] += task[0]
    return [groups[g] for g in sorted(range(count), key=lambda g: -costs[g])]


def plan_sweep_run(kind, run_args, resume, jitter):
    """The RunPlan of a run of a sweep (engine class ``kind``, ``jitter``
    for build_scene), or None when ``resume`` finds it finished (its summary
    covers its length).  With ``resume`` a run goes on from its last frame
    when its folder holds one it can continue, else it starts anew.  A new
    run's scene is built here, once, so that a bad option stops the sweep
    before anything runs."""
    folder = run_args.out
    scene = None
    if resume and os.path.isfile(os.path.join(folder, "meta.npz")):
        with contextlib.suppress(mill.ResultError):
            scene = mill.read_scene(folder)
    if (scene is None or scene.format_version != mill.FORMAT_VERSION
            or not mill.list_frames(folder)):
        return kind.plan(run_args, False, jitter)
    plan = kind.plan(run_args, True, jitter)
    try:
        summary = mill.read_summary(folder)
    except mill.ResultError:
        summary = None
    end = (len(plan.steps) - 1) * float(plan.scene.frame_interval)
    finished = summary is not None and summary["window"][1] >= end - 0.5 * float(
        plan.scene.frame_interval)
    return None if finished else plan


def sweep_worker(groups, events, stop, args):
    """A sweep's process: run the groups of ``groups`` (ensemble_groups) of
    the sweep of ``args`` until a None (``run_group``), reporting ("start",
    index), ("progress", index, fraction) and ("done", index, status,
    message) on ``events``; ``stop`` (an Event) ends it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is the parent's: it sets stop
    for group in iter(groups.get, None):
        if stop.is_set():
            break
        run_group(group, args, events.put, stop.is_set)


def run_group(group, args, report, stop):
    """Run a sweep's group [(cost, index, name, plan, warnings)], each run
    writing its run.log (its warnings first): the runs at one step and time
    step (a resumed run keeps its own) stepped together by one engine
    (``run_together``), reporting as ``sweep_worker``."""
    kind, together = engine_of(args), {}
    with contextlib.ExitStack() as logs:
        for _, index, _, plan, warnings in group:
            report(("start", index))
            try:
                log = logs.enter_context(run_log(plan))
            except OSError as err:
                report(("done", index, 1, f"cannot write {plan.folder}/run.log: "
                                          f"{err.strerror or err}"))
                continue
            print(*warnings, sep="\n", file=log, end="\n" if warnings else "")
            together.setdefault(plan.state.step, {})[index] = (plan, log)
        for runs in together.values():
            try:
                run_together(kind, runs, args, report, stop)
            except Exception as err:   # a bug: report it in every log, do not hang the sweep
                for index, (_, log) in runs.items():
                    traceback.print_exc(file=log)
                    report(("done", index, 1, f"{type(err).__name__}: {err}"))


def run_together(kind, runs, args, report, stop):
    """Step the runs ``runs`` {index: (RunPlan, log)} of a sweep, all at one
    step, by one engine of class ``kind``, until each has ended (``drive``)."""
    plans = {index: plan for index, (plan, _) in runs.items()}
    try:
        engine = kind(plans, args)
    except RunError as err:
        for index, (_, log) in runs.items():
            print(f"millRun: error: {err}", file=log)
            report(("done", index, 2, str(err)))
        return
    recordings = {}
    try:
        for index, plan in plans.items():
            log = runs[index][1]
            recording = Recording(
                plan, engine, out=log, err=log, progress=progress_reporter(report, index),
                ended=lambda status, message, index=index: report(
                    ("done", index, status, message)))
            try:
                with contextlib.redirect_stderr(log):
                    recording.open()
            except RunError as err:
                recording.end(2, str(err))
            else:
                if not args.prepare:
                    recordings[index] = recording
                    continue
                recording.print(engine.prepared(plan))   # (--prepare: the files only)
                recording.end(0)
            engine.stepper.remove([index])
        drive(recordings, engine.stepper, stop)
    finally:
        engine.close()


def run_log(plan):
    """The run.log of a sweep's run, opened for its output (appended to when
    its folder holds the run already: --resume)."""
    os.makedirs(plan.folder, exist_ok=True)
    return open(os.path.join(plan.folder, "run.log"), "a" if plan.existing else "w",
                encoding="utf-8")


def progress_reporter(report, index):
    """A run's ``progress(steps, total)``: report ("progress", index,
    fraction) at most every half second."""
    last = [0.0]

    def progress(steps, total):
        now = clock.perf_counter()
        if now - last[0] > 0.5 or steps == total:
            last[0] = now
            report(("progress", index, steps / max(total, 1)))
    return progress


def run_parallel(groups, jobs, show, args):
    """Run the groups of tasks [(cost, index, name, plan, warnings)]
    (ensemble_groups) of a sweep of ``args`` in ``jobs`` processes, with one
    progress line on stderr if ``show``.
    Returns ({index: (status, message)}, whether Ctrl-C stopped the sweep)."""
    tasks = [task for group in groups for task in group]
    if not tasks:
        return {}, False
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("fork" if "fork" in methods else None)
    queue, events, stop = ctx.Queue(), ctx.Queue(), ctx.Event()
    for group in groups:
        queue.put(group)
    for _ in range(jobs):
        queue.put(None)
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)   # inherited by the workers
    workers = [ctx.Process(target=sweep_worker, args=(queue, events, stop, args), daemon=True)
               for _ in range(jobs)]
    for worker in workers:
        worker.start()

    def interrupt(signum, frame):
        stop.set()
    signal.signal(signal.SIGINT, interrupt)
    cost = {task[1]: task[0] for task in tasks}
    fraction, running, results = {}, set(), {}
    began = last_print = clock.perf_counter()
    try:
        while len(results) < len(tasks):
            try:
                event = events.get(timeout=0.5)
            except Exception:   # queue.Empty
                if not any(w.is_alive() for w in workers):
                    break
                event = None
            if event is not None:
                kind, index, *rest = event
                if kind == "start":
                    running.add(index)
                elif kind == "progress":
                    fraction[index] = rest[0]
                else:
                    running.discard(index)
                    results[index] = tuple(rest)
                    if rest[0] == 0:
                        fraction[index] = 1.0
            now = clock.perf_counter()
            if show and (now - last_print > 1.0 or len(results) == len(tasks)):
                last_print = now
                done = sum(cost[i] * f for i, f in fraction.items()) / sum(cost.values())
                eta = f"{(now - began) * (1 - done) / done:5.0f} s" if done > 0 else "    ?"
                finished = sum(1 for status, _ in results.values() if status == 0)
                print(f"\r  sweep: {finished}/{len(tasks)} runs done, {len(running)} "
                      f"running, {100 * done:5.1f}%, {now - began:5.0f} s, ETA {eta}"
                      + ("  (stopping)" if stop.is_set() else ""),
                      end="", file=sys.stderr, flush=True)
    finally:
        signal.signal(signal.SIGINT, interrupt)   # until the workers have stopped
        for worker in workers:
            worker.join()
        signal.signal(signal.SIGINT, previous)
        if show:
            print(file=sys.stderr)
    return results, stop.is_set()


LAW_HEADERS = {"mu": "mu", "rolling_friction": "mu_r", "restitution": "e",
               "kn": "kn (N/m^1.5)", "density": "density (kg/m^3)"}


def sweep_table(rows):
    """The rows of sweep.csv as the Markdown table millRun prints."""
    def pm(row, key, digits, form="f"):
        mean, error = row[f"{key}_mean"], row[f"{key}_se"]
        return ("–" if math.isnan(mean) else f"{mean:.{digits}{form}}" if math.isnan(error)
                else f"{mean:.{digits}{form}} ± {error:.{digits}{form}}")
    species = any(math.isfinite(row["com1_x_mean"]) for row in rows)
    collisions = any(math.isfinite(row.get("impact_rate_mean", math.nan)) for row in rows)
    heat = any(math.isfinite(row.get("heat_transfer_coefficient_mean", math.nan))
               for row in rows)
    extra = (" mixing index | segregation index | turns to M = 0.9 |" if species else "")
    if collisions:
        extra += (f" impacts/s >= {mill.SWEEP_IMPACT_ENERGY:g} J/m | mean impact energy (J/m) |"
                  f" wall share of dissipation | most worn face (shear W/m) |")
    if heat:
        extra += " h (W/(m^2 K)) | h_ws | h_pen | time to 63 % (s) |"
    # The law's quantities that differ between the runs, each a column.
    law = [key for key in mill.SWEEP_LAW_COLUMNS
           if len({float(f"{row[key]:.6g}") for row in rows}) > 1]
    lines = ["| run | Fr | % of critical | rpm | " + "".join(f"{LAW_HEADERS[key]} | "
                                                       for key in law)
             + "grains | regime | power (W/m) | torque (N m/m) | angle_com (°) | "
             "angle_surface (°) | free flight | co-rotating |" + extra,
             "|" + "---|" * (12 + len(law) + 3 * species + 4 * collisions + 4 * heat)]
    for row in rows:
        run = row["run"] if row["start"] >= 0 else f"{row['run']}: mean of {row['starts']} starts"
        line = (f"| {run} | {row['froude']:.3g} | {row['critical_speed']:.0f} | "
                f"{row['rpm']:.1f} | " + "".join(f"{row[key]:.4g} | " for key in law)
                + f"{row['grains']} | {row['regime']} | "
                f"{pm(row, 'power', 2)} | {pm(row, 'motor_torque', 3)} | "
                f"{pm(row, 'angle_com', 1)} | {pm(row, 'angle_surface', 1)} | "
                f"{row['free_flight_mean']:.3f} | {row['co_rotating_mean']:.2f} |")
        if species:
            turns, error = row["mixing_turns"], row["mixing_turns_se"]
            mixed = ("not reached" if math.isnan(turns) else f"{turns:.2f}" if math.isnan(error)
                     else f"{turns:.2f} ± {error:.2f}")
            line += (f" {pm(row, 'mixing_index', 2)} | {pm(row, 'segregation_index', 3)} | "
                     f"{mixed} |")
        if collisions:
            line += (f" {pm(row, 'impact_rate', 4, 'g')} | {pm(row, 'mean_impact_energy', 3, 'g')}"
                     f" | {pm(row, 'wall_dissipation_share', 3)} | {row['top_wear_face'] or '–'}"
                     f" ({pm(row, 'top_face_shear', 3, 'g')}) |")
        if heat:
            line += "".join(f" {pm(row, key, 4, 'g')} |" for key in (
                "heat_transfer_coefficient", "wall_contact_coefficient",
                "penetration_coefficient")) + f" {pm(row, 'time_to_63', 3, 'g')} |"
        lines.append(line)
    return lines


if __name__ == "__main__":
    sys.exit(main())

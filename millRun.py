"""Run a tumbling-mill scene and write its frames to a result folder.

    python millRun.py                  # the default scene: meshes/mill.msh
    python millRun.py --help           # every option, with units
    python millAnimate.py              # replay result/

The result folder (``meta.npz`` and ``frame_NNNNN.npz`` files) is written
and read with mill.py's section "result format", where the format is
documented; every file on disk is complete, so an interrupted run can go
on with ``--resume`` from its last frame.
"""

import argparse
import math
import os
import signal
import sys
import time as clock

import numpy as np

import mill

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_MESH = os.path.join("meshes", "mill.msh")  # relative to this script


class RunError(Exception):
    """A problem with the scene or the run, reported without a traceback."""


# ------------------------------------------------------------------ options ---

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
    g.add_argument("--fill", type=float, default=0.25,
                   help="fraction of the boundary's area covered by grains, used when "
                        "--grains is not given (default: %(default)s)")
    g.add_argument("--radius", type=float, nargs=2, default=(2.5e-3, 3.5e-3),
                   metavar=("RMIN", "RMAX"),
                   help="grain radii, uniform in [RMIN, RMAX] (m) (default: 2.5e-3 3.5e-3)")
    g.add_argument("--density", type=float, default=2500.0,
                   help="grain density (kg/m^3) (default: %(default)s)")
    g.add_argument("--seed", type=int, default=0,
                   help="random seed of the radii (default: %(default)s)")
    g.add_argument("--gravity", type=float, default=9.81,
                   help="gravity, pointing -y (m/s^2) (default: %(default)s)")
    g = p.add_argument_group("rotation (one of)")
    r = g.add_mutually_exclusive_group()
    r.add_argument("--omega", type=float, help="mill angular velocity (rad/s, >0 counter-clockwise)")
    r.add_argument("--froude", type=float,
                   help="Froude number omega^2 R / g (R the largest boundary radius); "
                        "1 is the centrifuging speed (default 0.3: cascading)")
    r.add_argument("--rpm", type=float, help="mill speed in revolutions per minute")
    g.add_argument("--rotate-boundary", choices=("auto", "yes", "no"), default="auto",
                   help="turn the segment positions with the mill (yes), or keep them in "
                        "place and only give them the rotation's velocity, as the brief "
                        "does (no: exact only for a boundary with rotational symmetry); "
                        "auto: no for a regular polygon centred on the origin (a smooth "
                        "drum), yes otherwise (lifters) (default: %(default)s)")
    g = p.add_argument_group("contact law (Hertz + dashpot, tangential spring + Coulomb)")
    g.add_argument("--kn", type=float, default=5e7,
                   help="Hertz stiffness (N/m^1.5 per m) (default: %(default)g)")
    g.add_argument("--gn", type=float, default=None,
                   help="normal viscosity (N s/m per m) (default: restitution 0.5 at "
                        "1 m/s for two mean grains)")
    g.add_argument("--kt", type=float, default=None,
                   help="tangential stiffness (N/m per m) (default: 2/7 of the normal "
                        "stiffness linearised at a 1 m/s impact)")
    g.add_argument("--gt", type=float, default=None,
                   help="tangential viscosity (N s/m per m) (default: gn/2)")
    g.add_argument("--mu", type=float, default=0.5,
                   help="Coulomb friction coefficient (-) (default: %(default)s)")
    g = p.add_argument_group("time")
    g.add_argument("--time", type=float, default=2.0,
                   help="simulated time (s) (default: %(default)s)")
    g.add_argument("--dt", type=float, default=None,
                   help="time step (s) (default: 1/30 of the estimated contact time)")
    g.add_argument("--force-dt", action="store_true",
                   help="run even when --dt is above half the contact time (unstable)")
    g.add_argument("--frames", type=int, default=60, metavar="N",
                   help="cut --time into N equal intervals and write a frame at each end: "
                        "frames 0 (the start) to N, N + 1 files, each within one time "
                        "step of k --time/N; --resume keeps the run's interval and goes "
                        "on to --time (default: %(default)s)")
    g = p.add_argument_group("output")
    g.add_argument("--out", default="result", help="output folder (default: %(default)s)")
    g.add_argument("--resume", action="store_true",
                   help="continue the run in --out from its last frame, up to --time")
    g.add_argument("--brief-api", action="store_true",
                   help="drive the brief's plain list functions (detect_contacts, "
                        "solve_contacts) instead of the fast path (slow; for checking)")
    g.add_argument("--no-stress", action="store_true", help="do not compute the stress field")
    g.add_argument("--quiet", action="store_true", help="no progress line")
    args = p.parse_args(argv)
    if args.mesh is None:
        args.mesh = os.path.join(HERE, DEFAULT_MESH)
    return args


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

    positive("--density", args.density)
    positive("--time", args.time)
    positive("--kn", args.kn)
    finite("--gravity", args.gravity)
    finite("--mu", args.mu, 0.0)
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
    if args.frames < 1:
        raise RunError(f"--frames must be >= 1, got {args.frames}")
    if args.seed < 0:
        raise RunError(f"--seed must be >= 0, got {args.seed}")


def build_scene(args):
    """Segments, grains and parameters of a new run, as a dict (the meta)."""
    try:
        segments = mill.set_segments(args.mesh)
    except (OSError, ValueError) as err:
        raise RunError(str(err)) from None
    ends, _ = mill.segment_arrays(segments)
    rmin, rmax = args.radius
    if not (0 < rmin <= rmax) or not math.isfinite(rmax):
        raise RunError(f"--radius: need 0 < RMIN <= RMAX, got {rmin} {rmax}")
    area = polygon_area(ends)
    rng = np.random.default_rng(args.seed)
    if args.grains is None:
        if not 0 < args.fill < 0.9:
            raise RunError(f"--fill must be in (0, 0.9), got {args.fill}")
        mean_area = math.pi * (rmin ** 2 + rmin * rmax + rmax ** 2) / 3.0
        n = int(round(args.fill * area / mean_area))
    else:
        n = args.grains
    if n < 0:
        raise RunError(f"--grains must be >= 0, got {n}")
    x = lattice_inside(ends, n, rmax, args.mesh)
    r = rng.uniform(rmin, rmax, n)
    mass = args.density * np.pi * r ** 2
    radius_boundary = float(np.hypot(ends[..., 0], ends[..., 1]).max())
    omega = wall_speed(args, radius_boundary)

    # Contact parameters: defaults from the physics of a 1 m/s impact of two
    # mean grains; the time step from the largest expected impact.
    m_mean = args.density * np.pi * (0.5 * (rmin + rmax)) ** 2
    m_eff_mean = 0.5 * m_mean
    m_eff_min = 0.5 * args.density * np.pi * rmin ** 2
    param = mill.contact_parameters(args.kn, m_eff_mean, 1.0, e=0.5, mu=args.mu, gn=args.gn,
                                    kt=args.kt, gt=args.gt)
    (kn, gn), (kt, gt, _) = param
    try:
        mill._check_param(param)
    except ValueError as err:
        raise RunError(str(err)) from None
    size = float(np.ptp(ends.reshape(-1, 2), axis=0).max())
    impact = math.sqrt(2.0 * abs(args.gravity) * size) + abs(omega) * radius_boundary
    tc = mill.hertz_contact_time(kn, m_eff_min, max(impact, 1e-3))
    dt = args.dt if args.dt is not None else mill.stable_time_step(kn, kt, m_eff_min, impact)
    check_time_step(dt, tc, args.force_dt)

    grid = np.zeros((0, 2))
    stress_radius = 2.0 * (rmin + rmax)
    if not args.no_stress:
        grid, stress_radius = mill.stress_grid(ends, rmin + rmax)
    interval = args.time / args.frames
    if interval < dt:
        raise RunError(f"--frames {args.frames} over --time {args.time:g} s is a frame every "
                       f"{interval:.3g} s, less than the time step {dt:.3g} s: ask for at most "
                       f"{max(1, int(args.time / dt))} frames or a longer --time")
    return dict(format_version=mill.FORMAT_VERSION, segments=ends, radius=r, mass=mass,
                density=args.density, param=np.array([kn, gn, kt, gt, args.mu]), dt=dt,
                contact_time=tc, omega=omega,
                rotate_boundary=args.rotate_boundary == "yes" or (
                    args.rotate_boundary == "auto" and not is_smooth_drum(ends)),
                gravity=np.array([0.0, -args.gravity]), grid=grid,
                stress_radius=stress_radius, mesh=os.path.basename(args.mesh),
                frame_interval=interval, x0=x)


def frame_step(k, interval, dt):
    """The step of frame k: frames ``interval`` apart in simulated time, each
    on the step nearest to k*interval (at most half a step off, and with
    interval >= dt never two frames on one step)."""
    return int(round(k * interval / dt))


def check_time_step(dt, tc, force):
    if not (dt > 0 and math.isfinite(dt)):
        raise RunError(f"--dt must be a positive time step, got {dt}")
    if dt > 0.5 * tc and not force:
        raise RunError(f"--dt {dt:.3g} s is above half the estimated contact time "
                       f"t_c = {tc:.3g} s: the explicit scheme is unstable there. Use a "
                       f"smaller --dt (default t_c/30), a softer --kn, or --force-dt.")
    if dt > tc / 10:
        print(f"warning: --dt {dt:.3g} s is above t_c/10 = {tc / 10:.3g} s (t_c, the "
              f"estimated contact time, is {tc:.3g} s): expect overlaps and energy errors "
              f"of several percent", file=sys.stderr)


def wall_speed(args, radius):
    if args.omega is not None:
        omega = args.omega
    elif args.rpm is not None:
        omega = args.rpm * 2.0 * math.pi / 60.0
    else:
        froude = 0.3 if args.froude is None else args.froude
        omega = math.sqrt(froude * abs(args.gravity) / radius)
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
    cand = cand[mill.points_inside(cand, ends)]
    near, _ = mill.wall_pairs(cand, np.full(len(cand), 1.1 * rmax), ends)
    cand = cand[np.setdiff1d(np.arange(len(cand)), near)]
    if len(cand) < n:
        raise RunError(f"{n} grains of radius up to {rmax} m do not fit in a lattice inside "
                       f"{mesh} (room for {len(cand)}): use fewer grains, smaller radii or "
                       f"a lower --fill")
    order = np.lexsort((cand[:, 0], cand[:, 1]))
    return cand[order[:n]]


# ------------------------------------------------------------------- frames ---

def make_simulation(meta, x, v, w, t, history=None, forces=None):
    """The Simulation of a scene's meta data and a state."""
    kn, gn, kt, gt, mu = meta["param"]
    segments = [[[e[0].copy(), e[1].copy()], [0.0, 0.0]] for e in meta["segments"]]
    return mill.Simulation(
        x, v, w, meta["radius"], meta["density"], segments, [[kn, gn], [kt, gt, mu]],
        float(meta["dt"]), gravity=meta["gravity"], omega_wall=float(meta["omega"]),
        rotate_boundary=bool(meta["rotate_boundary"]), time=t, history=history,
        forces=forces)


def frame_arrays(sim, meta, stress):
    kind, a, b, dn, disp, normal, force = sim.contact
    out = dict(time=sim.time, step=sim.steps, x=sim.x, v=sim.v, w=sim.w, segments=sim.ends,
               n_contacts=len(kind), force=sim.force, torque=sim.torque,
               contact_kind=kind, contact_i=a, contact_j=b, contact_dt=disp,
               kinetic_energy=sim.kinetic_energy(), rotational_energy=sim.rotational_energy(),
               potential_energy=sim.potential_energy(), elastic_energy=sim.elastic_energy(),
               dissipated_energy=sim.dissipated_energy(), max_overlap=sim.max_overlap())
    grid = meta["grid"]
    if stress and len(grid):
        out["stress"] = mill.contact_stress(sim.contact, sim.x, grid,
                                            float(meta["stress_radius"]), sim.r)
    else:
        out["stress"] = np.zeros((len(grid), 2, 2))
    return out


# --------------------------------------------------------------------- main ---

def main(argv=None):
    args = parse_args(argv)
    try:
        return run(args)
    except RunError as err:
        print(f"millRun: error: {err}", file=sys.stderr)
        return 2


def run(args):
    folder = args.out
    check_options(args)
    if args.resume:
        meta, state, first_frame = load_for_resume(folder)
    else:
        meta = build_scene(args)
        try:
            os.makedirs(folder, exist_ok=True)
        except OSError as err:
            raise RunError(f"--out {folder}: cannot make the folder: {err.strerror}") from None
        for old in mill.list_frames(folder):
            os.remove(old)
        x0 = meta.pop("x0")
        mill.write_meta(folder, meta)
        n = len(meta["radius"])
        state = dict(x=x0, v=np.zeros((n, 2)), w=np.zeros(n), t=0.0)
        first_frame = 0
    try:
        sim = make_simulation(meta, state["x"], state["v"], state["w"], state["t"],
                              state.get("history"), state.get("forces"))
    except ValueError as err:
        raise RunError(str(err)) from None
    if "dissipated" in state:
        sim.energy0 = sim.total_energy() + state["dissipated"]
        sim.steps = state["step"]
    dt = float(meta["dt"])
    interval = float(meta["frame_interval"])
    # The run ends on a frame: --time rounded to a whole number of frame
    # intervals (exactly --frames of them for a new run).
    last_frame = max(1, int(round(args.time / interval)))
    total_steps = frame_step(last_frame, interval, dt)
    n = len(sim.r)
    print(f"millRun: {n} grains in {meta['mesh']}, omega = {float(meta['omega']):.4g} rad/s, "
          f"dt = {dt:.3g} s (t_c/{float(meta['contact_time']) / dt:.0f}), "
          f"{total_steps} steps, frames 0 to {last_frame} every {interval:.3g} s, "
          f"{'turning' if sim.rotate_boundary else 'fixed'} segments, "
          f"{'brief list API' if args.brief_api else 'fast path'} -> {folder}/")

    stop = {"now": False}

    def interrupt(signum, frame):
        stop["now"] = True
    previous = signal.signal(signal.SIGINT, interrupt)
    start = clock.perf_counter()
    start_steps = sim.steps
    last_print = start
    frame_no = first_frame
    try:
        if frame_no == 0:
            mill.write_frame(folder, 0, frame_arrays(sim, meta, not args.no_stress))
            frame_no = 1
        while frame_no <= last_frame and not stop["now"]:
            nsteps = frame_step(frame_no, interval, dt) - sim.steps
            try:
                sim.step(nsteps, brief_api=args.brief_api)
                sim.check_energy()
            except mill.InstabilityError as err:
                raise RunError(f"{err}. Frames 0 to {frame_no - 1} in {folder}/ are valid.") \
                    from None
            mill.write_frame(folder, frame_no, frame_arrays(sim, meta, not args.no_stress))
            frame_no += 1
            now = clock.perf_counter()
            if not args.quiet and (now - last_print > 1.0 or sim.steps == total_steps):
                last_print = now
                done = sim.steps - start_steps
                rate = done / (now - start)
                eta = (total_steps - sim.steps) / rate if rate > 0 else float("inf")
                print(f"\r  {100.0 * sim.steps / total_steps:5.1f}%  t = {sim.time:7.4f} s  "
                      f"{rate:8.0f} steps/s  ETA {eta:6.0f} s  contacts {len(sim.contact[0]):6d}",
                      end="", file=sys.stderr, flush=True)
    finally:
        signal.signal(signal.SIGINT, previous)
    if not args.quiet:
        print(file=sys.stderr)
    wall = clock.perf_counter() - start
    done = sim.steps - start_steps
    if stop["now"]:
        print(f"millRun: interrupted at t = {sim.time:.4g} s; frames 0 to {frame_no - 1} are "
              f"complete. Continue with: python millRun.py --resume --out {folder} "
              f"--time {args.time}")
    us = 1e6 * wall / max(done * max(n, 1), 1)
    print(f"millRun: {done} steps in {wall:.1f} s ({us:.2f} us per grain-step), {frame_no} "
          f"frames in {folder}/; at t = {sim.time:.4g} s: kinetic {sim.kinetic_energy():.4g} J/m, "
          f"rotational {sim.rotational_energy():.4g} J/m, elastic {sim.elastic_energy():.3g} J/m, "
          f"dissipated {sim.dissipated_energy():.4g} J/m, {len(sim.contact[0])} contacts, "
          f"largest overlap {sim.max_overlap():.2%} of a radius, {sim.rebuilds} neighbour-list "
          f"rebuilds.")
    return 130 if stop["now"] else 0


def load_for_resume(folder):
    """The meta data and the state of the last readable frame of a result
    folder, and the number of the frame to write next."""
    try:
        meta = mill.read_meta(folder)
        paths = mill.list_frames(folder)
    except mill.ResultError as err:
        raise RunError(f"--resume: {err}: nothing to resume") from None
    for path in reversed(paths):
        try:
            f = mill.read_frame(path, meta)
        except mill.ResultError as err:  # a damaged frame: try the one before
            print(f"millRun: warning: skipping {err}", file=sys.stderr)
            continue
        state = dict(x=f["x"], v=f["v"], w=f["w"], t=f["time"], step=f["step"],
                     history=(f["contact_kind"], f["contact_i"], f["contact_j"],
                              f["contact_dt"]),
                     forces=(f["force"], f["torque"]), dissipated=f["dissipated_energy"])
        return meta, state, mill.frame_number(path) + 1
    raise RunError(f"--resume: no complete frame in {folder}")


if __name__ == "__main__":
    sys.exit(main())

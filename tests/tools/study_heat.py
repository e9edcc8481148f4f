"""Heat study: the smooth drum and the lifter mill heated from their shells, at rest and at
four speeds, with independent starts: heating curves, the wall-to-bed coefficient h against
what bounds it (the wall contacts' limit and penetration theory), the bed's temperature
spread, and the drum on LAMMPS beside the built-in engine.

    python tests/tools/study_heat.py            # the study, some 25 minutes on 2 cores
    python tests/tools/study_heat.py --quick    # a check of the machinery, under a minute
    python tests/tools/study_heat.py --out /tmp/heat --figure heat.png

Not a test: pytest does not collect it; tests/test_scripts.py runs its --quick mode.
Every run goes through ``millRun.main`` (fill 0.25: 275 grains in meshes/drum.msh, 269 in
meshes/mill.msh; the shell at 600 K (--heated-faces shell: the lifters adiabatic), the
grains from 300 K, c = 800 J/(kg K), a conductivity of 2000 W/(m K): some 1000 times a
mineral's, so that the bed heats measurably in seconds), read back from the runs'
summary.npz and frames; +- is the standard error across --repeats independent starts (each
start a row of sweep.csv).  ``--figure`` (default ``.readme/heat.png``; with --quick,
``heat.png`` in --out).

What bounds h (``mill.bed_heat_transfer``, each frame, averaged over each run's second
half): the wall contacts' h_ws = sum(G_w)/L_wet, the h of a bed whose touching grains stay at
its mean temperature; and penetration theory's h_pen = 2 e / sqrt(pi t_c) (Schlünder and
Mollekopf; Li et al.), e = sqrt(k_b rho_b c) with k_b the contact network's affine
conductivity, t_c = L_wet/(omega R) the time a point of the wall spends under the bed, and the
depth sqrt(alpha_b t_c) the heat penetrates in that time; in series, 1/h = 1/h_ws + 1/h_pen.

(a) At rest: h against time.
(b) The drum and (c) the lifter mill at Froude 0.01, 0.05, 0.2 and 0.6 (rolling to
    cataracting): h, h_ws, h_pen, the depth, the bed's temperature rise, and its evenness,
    the grains' temperature spread over the bed's rise (std(T)/(T_bed - T0)) at the end.
(d) The drum at Froude 0.2 on LAMMPS (when lmp is installed): h against the built-in's.
(e) The drum at Froude 0.2 at half the time step (--dt), the same starts: h, h_ws, the bed's
    rise and its evenness against (b)'s, in combined standard errors.
"""

import argparse
import json
import math
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
# mill from the tree above tests/tools; the quiet millRun of the collision study beside this
for folder in (ROOT, HERE):
    if folder not in sys.path:
        sys.path.insert(0, folder)

import mill  # noqa: E402
import millRun  # noqa: E402
from study_collisions import quiet_millrun  # noqa: E402

SCENES = {"drum": os.path.join(ROOT, "meshes", "drum.msh"),
          "lifter mill": os.path.join(ROOT, "meshes", "mill.msh")}
FILL = 0.25
T0, T_WALL = 300.0, 600.0
HEAT = ["--wall-temperature", str(T_WALL), "--heated-faces", "shell", "--temperature", str(T0),
        "--heat-capacity", "800", "--conductivity", "2000"]
FROUDE = (0.01, 0.05, 0.2, 0.6)
LAMMPS_FROUDE = 0.2
FIGURE = os.path.join(ROOT, ".readme", "heat.png")


def across(values):
    """Mean and standard error across starts (NaN error for one)."""
    values = np.asarray(values, dtype=float)
    error = values.std(ddof=1) / math.sqrt(len(values)) if len(values) > 1 else math.nan
    return float(values.mean()), float(error)


def frames_of(folder):
    meta = mill.read_meta(folder)
    return [mill.read_frame(p, meta) for p in mill.list_frames(folder)]


def run_measures(folder):
    """A run's heating curve (time, bed temperature) and its evenness at the end."""
    frames = frames_of(folder)
    time_s = np.array([f["time"] for f in frames])
    bed = np.array([f["bed_temperature"] for f in frames])
    last = frames[-1]
    rise = last["bed_temperature"] - T0
    return dict(time=time_s, bed=bed, h=np.array([f["heat_transfer_coefficient"]
                                                   for f in frames]),
                evenness=float(last["temperature_spread"] / rise) if rise > 0 else math.nan)


def sweep_runs(folder):
    """{froude: [(sweep row, run folder), ...]} of the starts of a sweep folder."""
    table = mill.read_sweep(folder)
    runs = {}
    for k in range(len(table["run"])):
        if table["start"][k] >= 0:
            row = {key: table[key][k] for key in table}
            runs.setdefault(float(row["froude"]), []).append(
                (row, os.path.join(folder, str(row["run"]))))
    return runs


def speed_table(runs):
    """The rows of (b), (c) or (d): per speed, across starts."""
    rows = {}
    for froude, starts in sorted(runs.items()):
        measures = [run_measures(path) for _, path in starts]
        summaries = [mill.read_summary(path) for _, path in starts]
        row = dict(froude=froude, rpm=float(starts[0][0]["rpm"]),
                   regimes=sorted({str(r["regime"]) for r, _ in starts}), starts=len(starts))
        for key in ("heat_transfer_coefficient", "wall_contact_coefficient",
                    "penetration_coefficient", "penetration_depth", "bed_conductivity"):
            row[key] = across([s[key][0] for s in summaries])
        row["rise"] = across([m["bed"][-1] - T0 for m in measures])
        row["evenness"] = across([m["evenness"] for m in measures])
        row["series"] = 1.0 / (1.0 / row["wall_contact_coefficient"][0]
                               + 1.0 / row["penetration_coefficient"][0])
        row["curve"] = (measures[0]["time"].tolist(),
                        np.mean([m["bed"] for m in measures], axis=0).tolist())
        rows[f"{froude:g}"] = row
    return rows


def pm(pair, digits=4):
    mean, error = pair
    return f"{mean:.{digits}g}" if not math.isfinite(error) else f"{mean:.{digits}g} ± {error:.2g}"


def print_speeds(title, rows):
    print(f"\n{title}\n")
    print("| Froude | rpm | regime | h (W/(m^2 K)) | h_ws | h_pen | series 1/(1/h_ws + 1/h_pen) "
          "| depth a pass (mm) | k_b (W/(m K)) | bed's rise (K) | spread / rise at the end |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for fr, row in rows.items():
        depth = tuple(1e3 * v for v in row["penetration_depth"])
        print(f"| {fr} | {row['rpm']:.1f} | {', '.join(row['regimes'])} | "
              f"{pm(row['heat_transfer_coefficient'])} | {pm(row['wall_contact_coefficient'])} | "
              f"{pm(row['penetration_coefficient'])} | {row['series']:.4g} | {pm(depth, 2)} | "
              f"{pm(row['bed_conductivity'], 3)} | {pm(row['rise'], 3)} | "
              f"{pm(row['evenness'], 3)} |")


def figure(rest, scenes, lammps, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (left, middle, right) = plt.subplots(1, 3, figsize=(14, 4.4), layout="constrained")
    styles = {"drum": "-", "lifter mill": "--"}
    for name, rows in scenes.items():
        for k, (fr, row) in enumerate(rows.items()):
            t, bed = row["curve"]
            left.plot(t, np.asarray(bed) - T0, styles[name], color=f"C{k}",
                      label=f"{name}, Fr {fr}" if name == "drum" else
                      f"{name}, dashed, colours as the drum's" if k == 0 else None)
        rpm = [row["rpm"] for row in rows.values()]
        for key, marker, label in (("heat_transfer_coefficient", "o", "h"),
                                   ("wall_contact_coefficient", "x", "h_ws (wall contacts)"),
                                   ("penetration_coefficient", "s", "h_pen (penetration)")):
            mean = [row[key][0] for row in rows.values()]
            error = [row[key][1] for row in rows.values()]
            middle.errorbar(rpm, mean, error, fmt=marker, ls=styles[name], ms=5, capsize=2,
                            color={"o": "C0", "x": "C2", "s": "C3"}[marker],
                            mfc="none" if marker == "s" else None, label=f"{label}, {name}")
        right.errorbar(rpm, [row["evenness"][0] for row in rows.values()],
                       [row["evenness"][1] for row in rows.values()], fmt="o", ls=styles[name],
                       capsize=2, label=name)
    if lammps:
        row = next(iter(lammps.values()))
        middle.errorbar([row["rpm"]], [row["heat_transfer_coefficient"][0]],
                        [row["heat_transfer_coefficient"][1]], fmt="D", color="k", ms=6,
                        mfc="none", label="h, drum on LAMMPS")
    t, bed = rest["curve"]
    left.plot(t, np.asarray(bed) - T0, ":", color="k", label="drum at rest")
    left.set(xlabel="time (s)", ylabel="bed's mean temperature rise (K)",
             title=f"the bed heated by a shell at {T_WALL:g} K (lifters adiabatic; grains "
                   f"from {T0:g} K)")
    middle.set(xscale="log", yscale="log", xlabel="mill speed (rpm)",
               ylabel="wall-to-bed coefficient (W/(m² K))",
               title="h and what bounds it (± across starts)")
    right.set(xscale="log", xlabel="mill speed (rpm)", ylabel="std(T) / (T_bed − T0) at the end",
              title="the bed's temperature spread over its rise")
    from matplotlib.ticker import NullFormatter, ScalarFormatter
    for ax in (left, middle, right):
        ax.title.set_fontsize(9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6.5)
    for axis in (middle.xaxis, middle.yaxis, right.xaxis):  # (plain numbers on log axes)
        axis.set_major_formatter(ScalarFormatter())
        axis.set_minor_formatter(NullFormatter())
    middle.set_xticks([10, 20, 40, 70])
    right.set_xticks([10, 20, 40, 70])
    middle.set_yticks([300, 500, 1000, 2000, 3000])
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="a short check of the machinery")
    p.add_argument("--out", default=None, help="folder of the runs (default: a temporary one)")
    p.add_argument("--time", type=float, default=None, help="seconds per run (default 3; "
                                                            "--quick 0.05)")
    p.add_argument("--repeats", type=int, default=None, help="starts (default 4; --quick 2)")
    p.add_argument("--jobs", type=int, default=2, help="millRun --jobs (default 2)")
    p.add_argument("--figure", default=None, help="the figure's path")
    p.add_argument("--no-lammps", action="store_true", help="leave out (d)")
    args = p.parse_args(argv)
    length = args.time or (0.05 if args.quick else 3.0)
    repeats = args.repeats or (2 if args.quick else 4)
    out = args.out or os.path.join("/tmp", f"study_heat_{os.getpid()}")
    path = args.figure or (os.path.join(out, "heat.png") if args.quick else FIGURE)
    began = time.perf_counter()
    common = ["--fill", str(FILL), "--no-stress", "--quiet", "--frames", "30", "--time",
              str(length), "--repeats", str(repeats), *HEAT]
    # (a) at rest
    quiet_millrun(common + ["--mesh", SCENES["drum"], "--omega", "0", "--jobs", "1", "--out",
                            os.path.join(out, "rest")], "study_heat")
    (rest,) = speed_table({0.0: sweep_runs(os.path.join(out, "rest"))[0.0]}).values()
    print(f"\n(a) The drum at rest, {repeats} starts, {length:g} s: h over the second half "
          f"{pm(rest['heat_transfer_coefficient'])}, the wall contacts' h_ws "
          f"{pm(rest['wall_contact_coefficient'])} W/(m^2 K); bed conductivity "
          f"{pm(rest['bed_conductivity'], 3)} W/(m K); the bed rose {pm(rest['rise'], 3)} K")
    # (b), (c) turning
    scenes = {}
    for part, (name, mesh) in zip("bc", SCENES.items()):
        folder = os.path.join(out, name.replace(" ", "_"))
        quiet_millrun(common + ["--mesh", mesh, "--froude", *map(str, FROUDE), "--jobs",
                                str(args.jobs), "--out", folder], "study_heat")
        scenes[name] = speed_table(sweep_runs(folder))
        print_speeds(f"({part}) The {name}: over the second half of {length:g} s, ± across "
                     f"{repeats} starts", scenes[name])
    # (d) LAMMPS
    lammps = {}
    try:
        millRun.find_lammps(1)
        have_lammps = not args.no_lammps
    except millRun.RunError:
        have_lammps = False
    if have_lammps:
        folder = os.path.join(out, "drum_lammps")
        quiet_millrun(common + ["--mesh", SCENES["drum"], "--froude", str(LAMMPS_FROUDE),
                                "--engine", "lammps", "--out", folder], "study_heat")
        lammps = speed_table(sweep_runs(folder))
        mine = scenes["drum"][f"{LAMMPS_FROUDE:g}"]
        print_speeds(f"(d) The drum at Froude {LAMMPS_FROUDE:g} on LAMMPS, {repeats} starts "
                     f"(the built-in engine's: h {pm(mine['heat_transfer_coefficient'])}, "
                     f"rise {pm(mine['rise'], 3)} K)", lammps)
        theirs = lammps[f"{LAMMPS_FROUDE:g}"]["heat_transfer_coefficient"]
        ours = mine["heat_transfer_coefficient"]
        gap = (theirs[0] - ours[0]) / math.hypot(theirs[1], ours[1])
        print(f"\nLAMMPS' h - the built-in's = {theirs[0] - ours[0]:.3g} W/(m^2 K), "
              f"{gap:+.2f} combined standard errors")
    else:
        print("\n(d) left out: no LAMMPS (pip install \".[lammps]\") or --no-lammps")
    # (e) the time step halved
    scene, _ = millRun.build_scene(millRun.parse_args(
        ["--mesh", SCENES["drum"], "--fill", str(FILL), "--froude", str(LAMMPS_FROUDE)]))
    folder = os.path.join(out, "drum_half_dt")
    quiet_millrun(common + ["--mesh", SCENES["drum"], "--froude", str(LAMMPS_FROUDE), "--dt",
                            repr(0.5 * float(scene.dt)), "--jobs", "1", "--out", folder],
                  "study_heat")
    (fine,) = speed_table(sweep_runs(folder)).values()
    coarse = scenes["drum"][f"{LAMMPS_FROUDE:g}"]
    print(f"\n(e) The drum at Froude {LAMMPS_FROUDE:g} at dt = {float(scene.dt):.3g} s and at "
          f"dt/2, {repeats} starts each\n")
    print("| quantity | dt | dt/2 | difference / combined error |\n|---|---|---|---|")
    steps = {}
    for key, label in (("heat_transfer_coefficient", "h (W/(m^2 K))"),
                       ("wall_contact_coefficient", "h_ws (W/(m^2 K))"), ("rise", "rise (K)"),
                       ("evenness", "spread / rise")):
        (a, ea), (b, eb) = coarse[key], fine[key]
        steps[key] = (b - a) / math.hypot(ea, eb) if math.hypot(ea, eb) > 0 else math.nan
        print(f"| {label} | {pm(coarse[key])} | {pm(fine[key])} | {steps[key]:+.2f} |")
    figure(rest, scenes, lammps, path)
    saved = dict(rest={k: v for k, v in rest.items() if k != "curve"},
                 scenes={name: {fr: {k: v for k, v in row.items() if k != "curve"}
                                for fr, row in rows.items()} for name, rows in scenes.items()},
                 lammps={fr: {k: v for k, v in row.items() if k != "curve"}
                         for fr, row in lammps.items()},
                 time_step={k: v for k, v in fine.items() if k != "curve"},
                 time_step_gap=steps)
    with open(os.path.join(out, "study_heat.json"), "w") as fh:
        json.dump(saved, fh, indent=1)
    print(f"\nstudy_heat: {time.perf_counter() - began:.0f} s; runs in {out}; figure {path}")


if __name__ == "__main__":
    main()

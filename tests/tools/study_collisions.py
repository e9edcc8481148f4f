"""Collision study: the energy spectra of the default lifter mill at three
speeds, where its liner wears, a breakage rate, and whether halving the time
step moves the mean impact energy.

    python tests/tools/study_collisions.py            # full study, about 11 minutes, one process
    python tests/tools/study_collisions.py --quick    # a check of the machinery, under 2 minutes
    python tests/tools/study_collisions.py --out /tmp/collisions --figure collisions.png

Not a test: pytest does not collect it; tests/test_scripts.py runs its
--quick mode.  Every run goes through ``millRun.main`` with --collisions (one
sweep per part, its starts stepped as one mill.Ensemble, one process: --jobs
1); each number is read from the runs' summary.npz (mill.collision_summary)
and given as the mean +- standard error across --repeats independent starts
(seeds 0, 1, ...: radii and lattice jitter), never from one run's blocks.
It prints Markdown tables, writes ``study_collisions.json`` in --out and
``--figure`` (default ``.readme/collisions.png``; with --quick,
``collisions.png`` in --out).

(a) Spectra, wear and breakage at Froude 0.3, 0.8 and 1.2
---------------------------------------------------------
millRun's default mill (meshes/mill.msh, fill 0.25: 269 grains, six
lifters), --time seconds each, the second half measured.  Per speed: the
closed events per second (grain-grain, grain-wall), the impacts per second
above 1e-4, 1e-3 and 1e-2 J/m (the collision energy spectrum at three
energies), the mean impact energy, the dissipation's shares (grain-grain
and grain-wall, normal and tangential), the shear power and Archard rate on
each kind of face (shell, the lifters' leading, top and trailing faces) and
the lifter face that wears most, and the breakage rate per grain per second
for --breakage E50 SIGMA (J/kg).

(b) The time step
-----------------
Froude 0.8 at the default step and at half of it (--dt), the same starts:
the mean impact energy and the impacts above 1e-3 J/m per second, each
speed's difference against the two across-start errors combined.

The figure: the spectra of (a) (impacts per second with impact energy at
least E, log-log; solid grain-grain, dashed grain-wall) and the boundary of
one start at Froude 0.8 coloured by its shear power per segment.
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
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import mill  # noqa: E402
import millRun  # noqa: E402

FIGURE = os.path.join(ROOT, ".readme", "collisions.png")
FROUDE = (0.3, 0.8, 1.2)
LEVELS = (1e-4, 1e-3, 1e-2)  # J/m
FACE_KINDS = ("leading", "top", "trailing", "shell")


def quiet_millrun(args, study="study_collisions"):
    """millRun.main(args) with its output hidden; SystemExit naming the
    command when it fails (the heat study runs its sweeps through it too)."""
    with open(os.devnull, "w") as quiet:
        stdout, sys.stdout = sys.stdout, quiet
        try:
            status = millRun.main(args)
        finally:
            sys.stdout = stdout
    if status != 0:
        raise SystemExit(f"{study}: millRun {' '.join(args)} failed ({status})")


def sweep(out, froude, repeats, length, extra=()):
    """Run a --collisions sweep (one process) and return {froude: [summary of
    each start]} and the sweep's folder."""
    args = ["--collisions", "--froude", *map(str, froude), "--repeats", str(repeats),
            "--time", str(length), "--frames", "40", "--no-stress", "--jobs", "1", "--quiet",
            "--out", out, *extra]
    quiet_millrun(args)
    table = mill.read_sweep(out)
    runs = {}
    for run, fr, start in zip(table["run"], table["froude"], table["start"]):
        if start >= 0:
            runs.setdefault(round(float(fr), 6), []).append(
                mill.read_summary(os.path.join(out, str(run))))
    return runs


def across(values):
    """mean, standard error across starts (NaN error for one)."""
    values = np.asarray(values, dtype=float)
    error = values.std(ddof=1) / math.sqrt(len(values)) if len(values) > 1 else math.nan
    return float(values.mean()), float(error)


def pm(values, digits=3):
    mean, error = across(values)
    return f"{mean:.{digits}g} ± {error:.2g}"


def rate_at(summary, kind, energy):
    return mill.collision_rate_at(summary, kind, 0, energy)


def face_rates(summary, kind, column):
    return float(summary["face_wear_rate"][summary["face_kind"] == kind, column].sum())


def worst_lifter_face(summary):
    """(face, kind, shear W/m) of the lifter face with the most shear work."""
    lifter = np.flatnonzero(summary["face_kind"] != "shell")
    f = int(lifter[np.argmax(summary["face_wear_rate"][lifter, 2])])
    return f, str(summary["face_kind"][f]), float(summary["face_wear_rate"][f, 2])


def part_a(runs, breakage):
    print("\n(a) Collisions in the default mill, mean ± standard error across starts\n")
    print("| Froude | events/s grain-grain | events/s grain-wall | "
          + " | ".join(f"impacts/s ≥ {e:g} J/m" for e in LEVELS)
          + " | mean impact energy (J/m) | grain-wall share of dissipation | "
            "normal share | power dissipated (W/m) |")
    print("|" + "---|" * (9 + len(LEVELS) - 1))
    saved = {}
    for fr, summaries in runs.items():
        rates = [s["collision_rate"] for s in summaries]
        above = {e: [rate_at(s, 0, e) + rate_at(s, 1, e) for s in summaries] for e in LEVELS}
        energy = [float((s["mean_impact_energy"] * s["collision_rate"]).sum()
                        / s["collision_rate"].sum()) for s in summaries]
        wall = [float(s["dissipation_share"][1].sum()) for s in summaries]
        normal = [float(s["dissipation_share"][:, 0].sum()) for s in summaries]
        power = [float(s["dissipated_power"]) for s in summaries]
        print(f"| {fr:g} | {pm([r[0] for r in rates], 4)} | {pm([r[1] for r in rates], 4)} | "
              + " | ".join(pm(above[e], 4) for e in LEVELS)
              + f" | {pm(energy)} | {pm(wall)} | {pm(normal)} | {pm(power)} |")
        saved[f"froude {fr:g}"] = dict(
            events=[across([r[k] for r in rates]) for k in (0, 1)],
            impacts_above={f"{e:g}": across(above[e]) for e in LEVELS},
            mean_impact_energy=across(energy), wall_share=across(wall),
            normal_share=across(normal), dissipated_power=across(power))
    print("\nShear power (W/m) on each kind of face, the lifter face that wears most "
          "(how often it is the same face of the starts), and the breakage rate\n")
    print("| Froude | " + " | ".join(FACE_KINDS) + " | Archard on leading faces (W/m) | "
          "most worn lifter face | breakage per grain per s |")
    print("|" + "---|" * (len(FACE_KINDS) + 4))
    for fr, summaries in runs.items():
        shear = {k: [face_rates(s, k, 2) for s in summaries] for k in FACE_KINDS}
        archard = [face_rates(s, "leading", 3) for s in summaries]
        worst = [worst_lifter_face(s) for s in summaries]
        kinds = [w[1] for w in worst]
        common = max(sorted(set(kinds)), key=kinds.count)
        breaking = ([float(np.nansum(s["breakage_rate"] * s["class_grains"])
                           / s["class_grains"].sum()) for s in summaries]
                    if breakage else [math.nan])
        print(f"| {fr:g} | " + " | ".join(pm(shear[k]) for k in FACE_KINDS)
              + f" | {pm(archard)} | {common} ({kinds.count(common)}/{len(kinds)}) | "
                f"{pm(breaking)} |")
        saved[f"froude {fr:g}"].update(
            shear={k: across(shear[k]) for k in FACE_KINDS}, archard_leading=across(archard),
            worst_lifter_face=kinds, breakage_rate=across(breaking))
    return saved


def part_b(coarse, fine):
    print("\n(b) Froude 0.8 at dt and dt/2, the same starts: the mean impact energy and the "
          "impacts above 1e-3 J/m\n")
    print("| quantity | dt | dt/2 | difference / combined error |")
    print("|---|---|---|---|")
    saved = {}
    for name, measure in (
            ("mean impact energy (J/m)", lambda s: float(
                (s["mean_impact_energy"] * s["collision_rate"]).sum() / s["collision_rate"].sum())),
            ("impacts/s ≥ 1e-3 J/m", lambda s: rate_at(s, 0, 1e-3) + rate_at(s, 1, 1e-3))):
        a, b = ([measure(s) for s in runs] for runs in (coarse, fine))
        (ma, ea), (mb, eb) = across(a), across(b)
        z = (mb - ma) / math.hypot(ea, eb) if math.hypot(ea, eb) > 0 else math.nan
        print(f"| {name} | {pm(a, 4)} | {pm(b, 4)} | {z:+.2f} |")
        saved[name] = dict(dt=across(a), half=across(b), z=z)
    return saved


def figure(runs, wear_folder, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.6))
    edges = mill.SPECTRUM_EDGES
    for (fr, summaries), colour in zip(runs.items(), ("tab:blue", "tab:orange", "tab:red")):
        for kind, style in ((0, "-"), (1, "--")):
            curve = np.mean([s["collision_rate_above"][kind, 0] for s in summaries], axis=0)
            shown = curve > 0
            left.loglog(edges[shown], curve[shown], style, color=colour,
                        label=f"Fr {fr:g}, {millRun.KINDS[kind]}")
    left.set_xlim(1e-8, 1e-1)
    left.set_xlabel("impact energy E (J/m)")
    left.set_ylabel("impacts per second with energy ≥ E")
    left.set_title("collision energy spectra (mean of the starts)")
    left.legend(fontsize=7)
    summary, meta = mill.read_summary(wear_folder), mill.read_meta(wear_folder)
    ends = meta["segments"]
    shear = summary["segment_wear_rate"][:, 2] / np.hypot(*(ends[:, 1] - ends[:, 0]).T)
    from matplotlib.colors import LogNorm
    top = max(float(shear.max()), 1e-300)
    lines = LineCollection(ends, array=np.maximum(shear, 1e-4 * top), cmap="inferno",
                           linewidths=3, norm=LogNorm(1e-4 * top, top))
    right.add_collection(lines)
    right.set_aspect("equal")
    right.autoscale()
    right.set_facecolor("0.85")
    fig.colorbar(lines, ax=right, label="shear power per length of wall (W/m per m)")
    right.set_title(f"where the liner wears, Fr 0.8 (counter-clockwise)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="a short check of the machinery")
    p.add_argument("--out", default=None, help="folder of the runs (default: a temporary one)")
    p.add_argument("--figure", default=None, help="the figure's file")
    p.add_argument("--time", type=float, default=None, help="seconds per run (default 2; "
                                                            "--quick 0.1)")
    p.add_argument("--repeats", type=int, default=None, help="starts per speed (default 4; "
                                                             "--quick 2)")
    p.add_argument("--breakage", type=float, nargs=2, default=(0.2, 0.8),
                   metavar=("E50", "SIGMA"), help="breakage probability's E50 (J/kg) and "
                                                  "sigma (default 0.2 0.8: a weak grain; "
                                                  "ores' are 10^2-10^3 J/kg)")
    args = p.parse_args(argv)
    length = args.time or (0.1 if args.quick else 2.0)
    repeats = args.repeats or (2 if args.quick else 4)
    out = args.out or os.path.join("/tmp", f"study_collisions_{os.getpid()}")
    path = args.figure or (os.path.join(out, "collisions.png") if args.quick else FIGURE)
    began = time.perf_counter()
    breakage = ["--breakage", *map(str, args.breakage)]
    runs = sweep(os.path.join(out, "speeds"), FROUDE, repeats, length, breakage)
    saved = {"speeds": part_a(runs, args.breakage)}
    scene, _ = millRun.build_scene(millRun.parse_args(["--froude", "0.8", "--no-stress"]))
    fine = sweep(os.path.join(out, "half_dt"), (0.8,), repeats, length,
                 ["--dt", repr(0.5 * float(scene.dt))])
    saved["time_step"] = part_b(runs[0.8], fine[0.8])
    table = mill.read_sweep(os.path.join(out, "speeds"))
    first = next(str(run) for run, fr, start in zip(table["run"], table["froude"],
                                                    table["start"])
                 if start == 0 and abs(fr - 0.8) < 1e-9)
    figure(runs, os.path.join(out, "speeds", first), path)
    with open(os.path.join(out, "study_collisions.json"), "w") as fh:
        json.dump(saved, fh, indent=1)
    print(f"\nstudy_collisions: {time.perf_counter() - began:.0f} s; runs in {out}, "
          f"figure {path}")


if __name__ == "__main__":
    main()

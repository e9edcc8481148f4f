"""Mixing and segregation study: how fast a mill mixes two species alike but
for the label, and how far small or dense grains gather in the core of a
turning drum.

    python tests/tools/study_mixing.py            # full study, about 10 minutes, one process
    python tests/tools/study_mixing.py --quick    # a check of the machinery, under 2 minutes
    python tests/tools/study_mixing.py --out /tmp/mixing --figure mixing.png

Not a test: pytest does not collect it.  Its machinery (``starts``, ``Run``,
which turns independent starts together in one mill.Ensemble) is
tests/mixing_runs.py's, which tests/test_mixing_dynamics.py
imports too; tests/test_scripts.py runs this script's --quick mode with
shorter parts.  It prints Markdown
tables and writes ``--figure`` (default ``.readme/mixing.png`` in the
repository; with --quick, ``mixing.png`` in --out, so that a check does not
overwrite the README's figure): the mixing index against turns at the two
speeds (left) and a bed coloured by species (right).

(a) Mixing in the lifter mill
-----------------------------
millRun's default mill (meshes/mill.msh, default fill 0.25: 269 grains)
with two species alike but for the label (--species
2.5e-3:3.5e-3:2500:0.5 twice), species 0 at the bottom (--layout layered),
at Froude 0.1 and 0.5, --turns turns, --repeats independent starts, all
through ``millRun.main`` (one sweep, its runs stepped as one ensemble, one
process: --jobs 1), at the --accuracy bulk step (t_c/10: bulk flow
statistics as at t_c/100 within their noise, README "Accuracy against
speed").  Per speed: the turns to M = 0.9 (summary "mixing_turns", mean
+- standard error across starts) and the mixing curve (summary "mixing":
time, turns, M), the mean across starts in the figure.

(b) Segregation in the smooth drum
----------------------------------
The scenes of tests/test_mixing_dynamics.py, run longer and at a second
speed, in meshes/drum.msh (R = 0.1 m) with kn = 1e7, starting mixed:
small and large grains (200, radii 3.15-3.85 and 6.3-7.7 mm, ratio 2, one
density, equal total areas: 80 % small by number, fill 0.40) and dense
and light grains (150, radii 3.5-4.5 mm, 7500 and 2500 kg/m^3, half and
half, fill 0.24), both from millRun's start (--layout mixed), at
Froude 0.06 (rolling) and 0.3 (cascading to cataracting).  Per case: the
segregation index S = (d_1 - d_0)/R_g (species 0, the small or the dense
one, nearer the bed's core when S > 0) at the start and averaged over the
second half of the run, mean +- standard error across the starts.

(c) The null test's drum, longer
--------------------------------
100 grains alike but for the label, layered, in the smooth drum at Froude
0.3 (the null test's scene) for 8 turns: M and S per half turn, mean +-
standard error across the starts (S falls to 0 within its standard error
only after some 6 turns: the core of the slipping bed exchanges slowly).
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
# mill and millRun from the tree above tests/tools; the runs' machinery
# from tests/mixing_runs.py, which tests/test_mixing_dynamics.py shares
for folder in (ROOT, os.path.dirname(HERE)):
    if folder not in sys.path:
        sys.path.insert(0, folder)

import mill  # noqa: E402
import millRun  # noqa: E402
from mixing_runs import (ALIKE_DRUM, DENSE_LIGHT, DENSITY, SIZE, SMALL_LARGE,  # noqa: E402
                         Run, mean_and_error, starts)

MILL = os.path.join(ROOT, "meshes", "mill.msh")
FIGURE = os.path.join(ROOT, ".readme", "mixing.png")

# (a): two species alike but for the label, species 0 at the bottom.
ALIKE = ["--species", "2.5e-3:3.5e-3:2500:0.5", "2.5e-3:3.5e-3:2500:0.5", "--layout", "layered"]
# (b) and (c): tests/mixing_runs.py's SMALL_LARGE, DENSE_LIGHT (with its
# start DENSITY) and ALIKE_DRUM, the scenes of tests/test_mixing_dynamics.py.


# ------------------------------------------------------------------- study ---

def mixing_in_the_mill(out, froudes, turns, repeats, frames_per_turn):
    """Part (a): the millRun sweep; per speed, its starts' mixing turns and
    curves: {froude: {"mixing_turns": [...], "curves": [(turns, M)], "regime": [...]}}."""
    folder = os.path.join(out, "mill")
    argv = (["--mesh", MILL] + ALIKE + ["--froude"] + [f"{f:g}" for f in froudes]
            + ["--turns", f"{turns:g}", "--repeats", str(repeats), "--accuracy", "bulk",
               "--frames", str(max(2, int(round(turns * frames_per_turn)))), "--no-stress",
               "--jobs", "1", "--quiet", "--out", folder])
    print("    python millRun.py " + " ".join(os.path.relpath(a, ROOT) if a.startswith(ROOT)
                                              else a for a in argv), flush=True)
    status = millRun.main(argv)
    if status:
        raise RuntimeError(f"millRun ended with status {status}")
    results = {}
    for froude in froudes:
        runs = sorted(name for name in os.listdir(folder)
                      if name.startswith(f"froude{froude:g}_") and "_start" in name)
        entry = results.setdefault(froude, {"mixing_turns": [], "curves": [], "regime": []})
        for name in runs:
            summary = mill.read_summary(os.path.join(folder, name))
            curve = np.asarray(summary["mixing"], dtype=float)
            entry["mixing_turns"].append(float(summary["mixing_turns"]))
            entry["curves"].append((curve[:, 1], curve[:, 2]))
            entry["regime"].append(str(summary.get("regime", "")))
    return results


def segregation_in_the_drum(froudes, turns, count):
    """Part (b): {(mixture, froude): {...}} of the size and the density
    mixtures (the test's scenes: SIZE and DENSITY), each start's S at the
    start and over the second half; and each case's first start's last bed."""
    results, pictures = {}, {}
    for froude in froudes:
        speed = ["--froude", f"{froude:g}"]
        for name, mixture in (("size", SMALL_LARGE + SIZE), ("density", DENSE_LIGHT + DENSITY)):
            run = Run(starts(mixture + speed, count), turns)
            s = run.series["segregation_index"]
            results[(name, froude)] = {
                "grains": len(run.final[0][1]),
                "start": s[:, 0].tolist(),
                "late": run.late_means("segregation_index", 0.5 * turns).tolist(),
                "mixing": run.late_means("mixing_index", 0.5 * turns).tolist(),
                "regimes": run.regimes(0.5 * turns),
                "curve": (run.turns.tolist(), s.mean(axis=0).tolist()),
                "cpu": run.cpu, "max_overlap": run.max_overlap}
            pictures[(name, froude)] = run.final[0]
            print(f"    {name}, Froude {froude:g}: {count} starts of {len(run.final[0][1])} "
                  f"grains, {turns:g} turns, {run.cpu:.0f} s of CPU", flush=True)
    return results, pictures


def mixing_in_the_drum(turns, count):
    """Part (c): the null test's drum run longer (ALIKE_DRUM): per window of
    half a turn, M and S, mean and standard error across the starts."""
    run = Run(starts(ALIKE_DRUM, count), turns)
    rows = []
    for first in np.arange(0.0, turns, 0.5):
        window = run.window(first + 1e-6 if first else 0.0, first + 0.5)
        m = run.series["mixing_index"][:, window].mean(axis=1)
        s = run.series["segregation_index"][:, window].mean(axis=1)
        rows.append((first, first + 0.5, m, s))
    return rows, run


def plot(figure, mixing, picture, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.6),
                                      gridspec_kw={"width_ratios": [1.3, 1]})
    for (froude, entry), colour in zip(sorted(mixing.items()), ("tab:blue", "tab:red")):
        length = min(len(t) for t, _ in entry["curves"])
        turns = entry["curves"][0][0][:length]
        m = np.array([c[1][:length] for c in entry["curves"]])
        for row in m:
            left.plot(turns, row, color=colour, lw=0.6, alpha=0.35)
        mean = m.mean(axis=0)
        left.plot(turns, mean, color=colour, lw=2, label=f"Froude {froude:g} "
                  f"(mean of {len(m)} starts)")
        if len(m) > 1:
            error = m.std(axis=0, ddof=1) / math.sqrt(len(m))
            left.fill_between(turns, mean - error, mean + error, color=colour, alpha=0.2)
    left.axhline(mill.MIXED_INDEX, color="k", lw=0.8, ls="--")
    left.axhline(1.0, color="k", lw=0.5, ls=":")
    left.text(0.02, mill.MIXED_INDEX + 0.02, f"M = {mill.MIXED_INDEX:g}", fontsize=8,
              transform=left.get_yaxis_transform())
    left.set_xlabel("turns of the mill")
    left.set_ylabel("Lacey mixing index M")
    left.set_title("Two species alike but for the label, layered start\n(lifter mill, 269 grains)",
                   fontsize=10)
    left.set_ylim(0.0, 1.2)
    left.legend(loc="lower right", fontsize=8)
    x, r, species, ends = picture
    colours = np.where(species == 0, "tab:orange", "tab:blue")
    right.add_collection(PatchCollection([Circle(p, q) for p, q in zip(x, r)],
                                         facecolor=colours, edgecolor="k", linewidths=0.3))
    for a, b in ends:
        right.plot([a[0], b[0]], [a[1], b[1]], color="k", lw=1)
    right.set_aspect("equal")
    right.set_xlim(ends[..., 0].min() - 0.005, ends[..., 0].max() + 0.005)
    right.set_ylim(ends[..., 1].min() - 0.005, ends[..., 1].max() + 0.005)
    right.set_axis_off()
    right.set_title(title, fontsize=10)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(figure)), exist_ok=True)
    fig.savefig(figure, dpi=110)
    plt.close(fig)


def fmt(values, digits=3):
    m, e = mean_and_error(values) if len(values) > 1 else (float(np.mean(values)), math.nan)
    return f"{m:+.{digits}f} ± {e:.{digits}f}"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="a short check of the machinery")
    p.add_argument("--out", default="study_mixing",
                   help="folder for the results: the mill's runs and study_mixing.json "
                        "(default: %(default)s)")
    p.add_argument("--figure", default=None,
                   help=f"the figure (default: {os.path.relpath(FIGURE, ROOT)} in the "
                        f"repository; with --quick, mixing.png in --out)")
    p.add_argument("--froude", type=float, nargs=2, default=(0.1, 0.5),
                   help="the mill's two speeds of part (a) (default: 0.1 0.5)")
    p.add_argument("--turns", type=float, default=None,
                   help="turns of part (a) (default: 6; --quick 1)")
    p.add_argument("--repeats", type=int, default=None,
                   help="starts per speed of part (a) (default: 3; --quick 2)")
    p.add_argument("--starts", type=int, default=None,
                   help="starts per mixture and speed of part (b) (default: 4; --quick 2)")
    p.add_argument("--drum-froude", type=float, nargs="+", default=None,
                   help="speeds of part (b) (default: 0.06 0.3; --quick 0.06)")
    p.add_argument("--drum-turns", type=float, default=None,
                   help="turns of part (b) (default: 2.5; --quick 0.25)")
    p.add_argument("--null-turns", type=float, default=None,
                   help="turns of part (c) (default: 8; --quick 0.5)")
    p.add_argument("--null-starts", type=int, default=None,
                   help="starts of part (c) (default: 6; --quick 2)")
    args = p.parse_args(argv)
    quick = args.quick
    turns = args.turns or (1.0 if quick else 6.0)
    repeats = args.repeats or (2 if quick else 3)
    count = args.starts or (2 if quick else 4)
    drum_froudes = args.drum_froude or ([0.06] if quick else [0.06, 0.3])
    drum_turns = args.drum_turns or (0.25 if quick else 2.5)
    null_turns = args.null_turns or (0.5 if quick else 8.0)
    null_starts = args.null_starts or (2 if quick else 6)
    figure = args.figure or (os.path.join(args.out, "mixing.png") if quick else FIGURE)
    os.makedirs(args.out, exist_ok=True)
    began = time.perf_counter()

    print(f"## (a) Mixing in the lifter mill: two species alike but for the label, "
          f"layered, {turns:g} turns, {repeats} starts per speed\n", flush=True)
    mixing = mixing_in_the_mill(args.out, list(args.froude), turns, repeats,
                                frames_per_turn=10 if quick else 20)
    print("\n| Froude | regime | turns to M = 0.9 (each start) | mean ± SE | M at the end |")
    print("|---|---|---|---|---|")
    for froude, entry in sorted(mixing.items()):
        each = ", ".join(f"{t:.2f}" for t in entry["mixing_turns"])
        reached = [t for t in entry["mixing_turns"] if math.isfinite(t)]
        mean = (fmt(reached, 2) if len(reached) == len(entry["mixing_turns"])
                else f"{len(entry['mixing_turns']) - len(reached)} not mixed")
        final = [c[1][-1] for c in entry["curves"]]
        print(f"| {froude:g} | {', '.join(sorted(set(entry['regime'])))} | {each} | {mean} | "
              f"{fmt(final)} |")

    print(f"\n## (b) Segregation in the smooth drum: {drum_turns:g} turns, {count} starts "
          f"per case, starting mixed; S over the second half\n", flush=True)
    segregation, pictures = segregation_in_the_drum(drum_froudes, drum_turns, count)
    print("\n| mixture | grains | Froude | regimes | S at the start | S, second half | "
          "in SE | M, second half | largest overlap |")
    print("|---|---|---|---|---|---|---|---|---|")
    for (name, froude), entry in segregation.items():
        m, e = mean_and_error(entry["late"]) if count > 1 else (entry["late"][0], math.nan)
        print(f"| {name} | {entry['grains']} | {froude:g} | "
              f"{', '.join(sorted(set(entry['regimes'])))} | {fmt(entry['start'])} | "
              f"{fmt(entry['late'])} | {m / e:+.1f} | {fmt(entry['mixing'])} | "
              f"{entry['max_overlap']:.2f} |")

    print(f"\n## (c) The null test's smooth drum, longer: {null_turns:g} turns, "
          f"{null_starts} starts (100 grains alike but for the label, layered, Froude 0.3)\n",
          flush=True)
    null, null_run = mixing_in_the_drum(null_turns, null_starts)
    print("| turns | M | S | S in SE |")
    print("|---|---|---|---|")
    for first, last, m, s in null:
        se = mean_and_error(s)
        print(f"| {first:g}-{last:g} | {fmt(m)} | {fmt(s)} | {se[0] / se[1]:+.1f} |")
    print(f"\n({null_run.cpu:.0f} s of CPU; regimes over the second half: "
          f"{', '.join(sorted(set(null_run.regimes(0.5 * null_turns))))})")

    key = ("size", drum_froudes[0])
    late = segregation[key]["late"]
    plot(figure, mixing, pictures[key],
         f"Small (orange) and large grains, Froude {drum_froudes[0]:g}, smooth drum,\n"
         f"after {drum_turns:g} turns from a mixed start: S = {late[0]:+.2f}")
    with open(os.path.join(args.out, "study_mixing.json"), "w") as fh:
        json.dump({"mixing": {f"{f:g}": {k: v for k, v in e.items() if k != "curves"}
                              for f, e in mixing.items()},
                   "segregation": {f"{n} froude {f:g}": {k: v for k, v in e.items()
                                                         if k != "curve"}
                                   for (n, f), e in segregation.items()},
                   "null": [{"turns": [a, b], "M": m.tolist(), "S": s.tolist()}
                            for a, b, m, s in null]},
                  fh, indent=1)
    print(f"\nfigure {figure}; numbers in {os.path.join(args.out, 'study_mixing.json')}; "
          f"{time.perf_counter() - began:.0f} s in all")
    return 0


if __name__ == "__main__":
    sys.exit(main())

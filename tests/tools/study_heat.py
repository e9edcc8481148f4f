"""Heat study: the smooth drum heated from its shell, at rest and at three speeds, its
wall-to-bed coefficient h against penetration theory's, whose bed property (the bed's
effusivity) the drum at rest measures.

    python tests/tools/study_heat.py            # the study, some 10 minutes, one process
    python tests/tools/study_heat.py --quick    # a check of the machinery, under a minute

Not a test: pytest does not collect it; tests/test_scripts.py runs its --quick mode.
Every run goes through ``millRun.main`` (meshes/drum.msh, fill 0.25: 275 grains, the
shell at 600 K, the grains from 300 K, c = 800 J/(kg K), a conductivity of 2000 W/(m K):
some 1000 times a mineral's, so that the bed heats measurably in seconds; h scales as
sqrt(k) in penetration theory, so the comparison does not hang on it), read back from the
runs' summary.npz and frames; errors are across --repeats independent starts.

(a) The drum at rest, heated from t = 0: a semi-infinite bed's wall flux is
    q(t) = dT sqrt(k rho c / (pi t)), so h(t) sqrt(pi t) = sqrt(k rho c) = e, the bed's
    effusivity, measured as the median of h(t) sqrt(pi t) over the run's second half.
(b) The turning drum at Froude 0.05, 0.2 and 0.6: h over each run's second half against
    penetration theory (Schlünder and Mollekopf; Li et al.), a bed that renews its contact
    with the wall once a turn, h_pen = 2 e / sqrt(pi t_c), t_c = theta / (2 pi n), theta the
    filling angle of the fill (a circular segment: fill = (theta - sin theta) / (2 pi)).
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
from study_collisions import quiet_millrun  # noqa: E402

DRUM = os.path.join(ROOT, "meshes", "drum.msh")
FILL = 0.25
HEAT = ["--wall-temperature", "600", "--temperature", "300", "--heat-capacity", "800",
        "--conductivity", "2000"]
FROUDE = (0.05, 0.2, 0.6)


def filling_angle(fill):
    """theta (rad) of a circular segment covering ``fill`` of the circle: fill =
    (theta - sin theta) / (2 pi), solved by bisection."""
    low, high = 0.0, 2.0 * math.pi
    for _ in range(100):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if (mid - math.sin(mid)) / (2 * math.pi) < fill else (low, mid)
    return 0.5 * (low + high)


def effusivity(folder):
    """The median of h(t) sqrt(pi t) over the run's second half (frames where h is finite)."""
    meta = mill.read_meta(folder)
    frames = [mill.read_frame(p, meta) for p in mill.list_frames(folder)]
    end = frames[-1]["time"]
    values = [f["heat_transfer_coefficient"] * math.sqrt(math.pi * f["time"]) for f in frames
              if f["time"] >= end / 2 and math.isfinite(f["heat_transfer_coefficient"])]
    return float(np.median(values)) if values else math.nan


def across(values):
    values = np.asarray(values, dtype=float)
    error = values.std(ddof=1) / math.sqrt(len(values)) if len(values) > 1 else math.nan
    return float(values.mean()), float(error)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="a short check of the machinery")
    p.add_argument("--out", default=None, help="folder of the runs (default: a temporary one)")
    p.add_argument("--time", type=float, default=None, help="seconds per run (default 3; "
                                                            "--quick 0.05)")
    p.add_argument("--repeats", type=int, default=None, help="starts (default 2; --quick 2)")
    args = p.parse_args(argv)
    length = args.time or (0.05 if args.quick else 3.0)
    repeats = args.repeats or 2
    out = args.out or os.path.join("/tmp", f"study_heat_{os.getpid()}")
    began = time.perf_counter()
    common = ["--mesh", DRUM, "--fill", str(FILL), "--no-stress", "--quiet", "--jobs", "1",
              "--frames", "30", "--time", str(length), "--repeats", str(repeats), *HEAT]
    # (a) at rest
    rest = os.path.join(out, "rest")
    quiet_millrun(common + ["--omega", "0", "--out", rest], "study_heat")
    table = mill.read_sweep(rest)
    e_runs = [effusivity(os.path.join(rest, str(r))) for r, s in zip(table["run"],
                                                                     table["start"]) if s >= 0]
    e, e_error = across(e_runs)
    print("\n(a) The drum at rest: the bed's effusivity e = h(t) sqrt(pi t), median over the "
          "second half\n")
    print("| starts | e (W s^0.5/(m^2 K)) |\n|---|---|")
    print(f"| {len(e_runs)} | {e:.4g} ± {e_error:.2g} |")
    # (b) turning
    turning = os.path.join(out, "turning")
    quiet_millrun(common + ["--froude", *map(str, FROUDE), "--out", turning], "study_heat")
    table = mill.read_sweep(turning)
    theta = filling_angle(FILL)
    print(f"\n(b) The turning drum: h over the second half, mean ± standard error across "
          f"starts, against penetration theory h_pen = 2 e / sqrt(pi t_c), t_c = theta/(2 pi n), "
          f"theta = {math.degrees(theta):.0f} deg (fill {FILL})\n")
    print("| Froude | rpm | regime | t_c (s) | h (W/(m^2 K)) | h_pen (W/(m^2 K)) | h / h_pen | "
          "bed temperature at the end (K) |")
    print("|---|---|---|---|---|---|---|---|")
    saved = {"effusivity": (e, e_error), "speeds": {}}
    for fr in FROUDE:
        rows = [k for k in range(len(table["run"]))
                if table["start"][k] >= 0 and abs(table["froude"][k] - fr) < 1e-9]
        h = across([table["heat_transfer_coefficient_mean"][k] for k in rows])
        ends = [mill.read_summary(os.path.join(turning, str(table["run"][k])))[
            "heating_curve"][-1, 1] for k in rows]
        n = table["rpm"][rows[0]] / 60.0
        t_c = theta / (2 * math.pi * n)
        h_pen = 2 * e / math.sqrt(math.pi * t_c)
        regimes = sorted({str(table["regime"][k]) for k in rows})
        print(f"| {fr:g} | {table['rpm'][rows[0]]:.1f} | {', '.join(regimes)} | {t_c:.3g} | "
              f"{h[0]:.4g} ± {h[1]:.2g} | {h_pen:.4g} | {h[0] / h_pen:.2f} | "
              f"{np.mean(ends):.5g} |")
        saved["speeds"][f"froude {fr:g}"] = dict(h=h, h_pen=h_pen, t_c=t_c, regimes=regimes)
    with open(os.path.join(out, "study_heat.json"), "w") as fh:
        json.dump(saved, fh, indent=1)
    print(f"\nstudy_heat: {time.perf_counter() - began:.0f} s; runs in {out}")


if __name__ == "__main__":
    main()

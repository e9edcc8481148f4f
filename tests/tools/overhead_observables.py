"""What recording the observables costs a run of millRun.py.

    python tests/tools/overhead_observables.py [--time 0.5] [--pairs 3] [--species]
    python tests/tools/overhead_observables.py --quick   # a check of the code in seconds

Runs the default scene (with --species: as two species alike but for the
label, layered, so that the mixing and segregation measures are recorded
too) for --time seconds, --pairs times with the
observables recorded and as many times without (``Simulation.observables``
returning constants and no summary computed), alternating in one process so
that both see the same machine, and prints each run's CPU time (this
process's: on a shared machine wall time swings by more than the effect)
and the median ratio.  Each run also prints its own count (the wall time
spent in ``observables`` and in the summary).  ``--quick`` (--time 0.01,
one pair) checks the code, as tests/test_scripts.py does; it measures
nothing.
"""

import argparse
import contextlib
import io
import os
import statistics
import sys
import tempfile
import time

# the project root, tests/tools/..
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, ROOT)

import mill  # noqa: E402
import millRun  # noqa: E402


def timed_run(argv, record):
    """CPU time (s) of millRun.main(argv), with or without the observables,
    and the last line it printed."""
    observables, summarize = mill.Simulation.observables, mill.run_summary
    if not record:
        constant = dict.fromkeys(mill.OBSERVABLE_KEYS, 0.0)
        mill.Simulation.observables = lambda sim: constant
        mill.run_summary = lambda folder, scene, last, **options: dict(
            format_version=mill.FORMAT_VERSION, window=[0.0, 0.0], frames=0, blocks=0,
            observables=list(mill.OBSERVABLE_KEYS), mean=[0.0] * len(mill.OBSERVABLE_KEYS),
            standard_error=[0.0] * len(mill.OBSERVABLE_KEYS), regime="at rest",
            mixing=[[0.0, 0.0, 0.0]], mixing_turns=float("nan"))
    try:
        start = time.process_time()
        with contextlib.redirect_stdout(io.StringIO()) as out:
            assert millRun.main(argv) == 0
        return time.process_time() - start, out.getvalue().splitlines()[-1]
    finally:
        mill.Simulation.observables, mill.run_summary = observables, summarize


QUICK = dict(time=0.01, pairs=1)
DEFAULTS = dict(time=0.5, pairs=3)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--time", type=float, help="simulated time a run (s; default 0.5)")
    p.add_argument("--pairs", type=int, help="runs with and without (default 3)")
    p.add_argument("--species", action="store_true",
                   help="two species alike but for the label, layered")
    p.add_argument("--quick", action="store_true",
                   help="--time 0.01, one pair: a check of the code in seconds (options "
                        "given override these)")
    args = p.parse_args(argv)
    for name, value in (QUICK if args.quick else DEFAULTS).items():
        if getattr(args, name) is None:
            setattr(args, name, value)
    species = (["--species", "2.5e-3:3.5e-3:2500:0.5", "2.5e-3:3.5e-3:2500:0.5", "--layout",
                "layered"] if args.species else [])
    with tempfile.TemporaryDirectory() as folder:
        argv = ["--time", str(args.time), "--quiet", "--out", folder] + species
        ratios = []
        for k in range(args.pairs):
            with_, line = timed_run(argv, True)
            without, _ = timed_run(argv, False)
            ratios.append(with_ / without)
            print(f"pair {k + 1}: with {with_:.2f} s, without {without:.2f} s, "
                  f"ratio {with_ / without:.4f}; {line.split('; summary')[0]}")
    print(f"median ratio {statistics.median(ratios):.4f} "
          f"(range {min(ratios):.4f} - {max(ratios):.4f}) over {args.pairs} pairs")


if __name__ == "__main__":
    main()

"""The built-in engine and LAMMPS on the same scenes: do the bulk statistics agree?

    python tests/tools/study_lammps.py                 # drum and lifter mill, two speeds each
    python tests/tools/study_lammps.py --quick         # the scaled-down version the tests run
    python tests/tools/study_lammps.py --spin-up 1 --window 4 --froude 0.1 0.5

Not a test: pytest does not collect it (its name has no ``test_`` prefix).
Its machinery (``compare``, ``SCENES``, ``MEASURES``) is tests/lammps_runs.py's,
which ``tests/test_lammps.py`` imports too to run ``compare`` on a shorter
window.

What is compared
----------------
Each scene is run with ``millRun.py`` twice from the same start (the same
lattice, radii and seed; grains released at rest in a drum turning from
t = 0): once with the built-in engine and once with ``--engine lammps``,
both engines at once (one process each).  Over the frames from ``--spin-up``
seconds on (the bed has reached its steady motion by then) the bulk measures
are averaged, each with the standard error of ``BLOCKS`` block means
(``mill.block_average``): the centre-of-mass angle (angle_com, deg), the
kinetic energy (J/m), the grains' mean spin (rad/s) and the number of
contacts.  For each, z = (LAMMPS - built-in) / sqrt(se_LAMMPS^2 +
se_built-in^2); the two agree within two standard errors when |z| < 2.

The two runs are two trajectories of a chaotic system, not one: they part
within a few collisions (round-off alone does it), so only the statistics can
agree.  The engines' known differences (tests/test_lammps.py's docstring):
LAMMPS' drum is the circle through the mesh's vertices (the mesh's segments
lie inside it by up to R (1 - cos(pi/nseg)), 8 um for meshes/drum.msh), its
walls move as rigid bodies, its contact velocity's lever arms are the radii,
and its Hertz coefficient follows the radii by class (kn within 0.5 %).
"""

import argparse
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))  # tests/tools/..
# mill from the tree above tests/tools; the runs' machinery from
# tests/lammps_runs.py, which tests/test_lammps.py shares
for folder in (ROOT, os.path.dirname(HERE)):
    if folder not in sys.path:
        sys.path.insert(0, folder)

from lammps_runs import MEASURES, SCENES, compare  # noqa: E402


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scenes", nargs="+", choices=tuple(SCENES), default=list(SCENES))
    p.add_argument("--froude", type=float, nargs="+", default=[0.1, 0.5])
    p.add_argument("--spin-up", type=float, default=1.0, help="s before the window")
    p.add_argument("--window", type=float, default=None,
                   help="s averaged (default: 4; --quick 1)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0],
                   help="millRun --seed of the runs: each seed is another start (radii)")
    p.add_argument("--quick", action="store_true",
                   help="the tests' version: a 1 s window unless --window says, the "
                        "lifter mill at --radius-classes 4 on LAMMPS")
    args = p.parse_args(argv)
    window = args.window if args.window is not None else (1.0 if args.quick else 4.0)
    print(f"{'scene':5} {'Fr':>4} {'seed':>4} {'measure':15} {'built-in':>20} {'LAMMPS':>20} "
          f"{'z':>6}")
    within = total = 0
    for scene in args.scenes:
        lammps_extra = ("--radius-classes", "4") if args.quick and scene == "mill" else ()
        for froude in args.froude:
            for seed in args.seeds:
                result = compare(SCENES[scene], froude, args.spin_up, window,
                                 extra=("--seed", str(seed)), lammps_extra=lammps_extra)
                for name, (m1, e1, m2, e2, z) in result.items():
                    unit = MEASURES[name][0]
                    print(f"{scene:5} {froude:4.2g} {seed:4d} {name:15} {m1:10.4g} ± {e1:<7.2g} "
                          f"{m2:10.4g} ± {e2:<7.2g} {z:6.2f}  {unit}", flush=True)
                    within += abs(z) < 2
                    total += 1
    print(f"{within} of {total} measures agree within two standard errors "
          f"(expected for agreeing engines: about 95 %)")


if __name__ == "__main__":
    main()

"""The machinery of the comparison of the built-in engine and LAMMPS on the
same scenes, shared by tests/test_lammps.py (which runs ``compare`` on a
short window) and tests/tools/study_lammps.py (which runs it longer, on more
scenes, and prints the table): the scenes (``SCENES``), the measures
(``MEASURES``), both engines' runs of one scene (``run_both``), the block
statistics of a result folder (``window_statistics``) and ``compare``.  What
is compared, and why only statistics can agree: study_lammps.py's docstring.

A helper module, not a test file (no ``test_`` prefix): the tests import it
as ``from lammps_runs import ...`` (this folder is on ``sys.path`` under
pytest), the study puts this folder on ``sys.path`` first.
"""

import os
import subprocess
import sys
import tempfile

import numpy as np

import mill

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # tests/..

BLOCKS = 10
MEASURES = {  # name: (unit, the frame's value)
    "angle_com": ("deg", lambda f: float(f["angle_com"])),
    "kinetic_energy": ("J/m", lambda f: float(f["kinetic_energy"])),
    "mean_spin": ("rad/s", lambda f: float(np.mean(f["w"]))),
    "contacts": ("-", lambda f: float(f["n_contacts"])),
}
SCENES = {"drum": os.path.join(ROOT, "meshes", "drum.msh"),
          "mill": os.path.join(ROOT, "meshes", "mill.msh")}


def run_both(mesh, froude, length, frames, folder, extra=(), lammps_extra=()):
    """millRun.py on both engines at once, into folder/mill and folder/lammps."""
    base = [sys.executable, os.path.join(ROOT, "millRun.py"), "--mesh", mesh,
            "--froude", f"{froude:g}", "--time", f"{length:g}", "--frames", str(frames),
            "--no-stress", "--quiet", *extra]
    runs = {"mill": base + ["--out", os.path.join(folder, "mill")],
            "lammps": base + ["--engine", "lammps", *lammps_extra,
                              "--out", os.path.join(folder, "lammps")]}
    processes = {name: subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                        text=True) for name, argv in runs.items()}
    for name, process in processes.items():
        output, _ = process.communicate()
        if process.returncode != 0:
            raise RuntimeError(f"{name} run failed:\n{output}")
    return {name: os.path.join(folder, name) for name in runs}


def window_statistics(folder, start):
    """Mean and standard error of each of MEASURES over the frames of the
    result ``folder`` from time ``start`` on."""
    meta = mill.read_meta(folder)
    frames = [mill.read_frame(path, meta) for path in mill.list_frames(folder)]
    frames = [f for f in frames if float(f["time"]) >= start - 1e-12]
    return {name: mill.block_average(np.array([value(f) for f in frames]), BLOCKS)
            for name, (_, value) in MEASURES.items()}


def compare(mesh, froude, spin_up, window, frames_per_second=40, folder=None, extra=(),
            lammps_extra=()):
    """Both engines on ``mesh`` at ``froude`` for spin_up + window seconds;
    returns {measure: (built-in mean, se, LAMMPS mean, se, z)}."""
    with tempfile.TemporaryDirectory() as scratch:
        folder = folder or scratch
        length = spin_up + window
        frames = max(2, int(round(frames_per_second * length)))
        runs = run_both(mesh, froude, length, frames, folder, extra, lammps_extra)
        builtin = window_statistics(runs["mill"], spin_up)
        lammps = window_statistics(runs["lammps"], spin_up)
    out = {}
    for name in MEASURES:
        (m1, e1), (m2, e2) = builtin[name], lammps[name]
        out[name] = (m1, e1, m2, e2, (m2 - m1) / np.hypot(e1, e2))
    return out

"""The machinery of the mixing runs in the smooth drum, shared by
tests/test_mixing_dynamics.py (which judges short runs) and
tests/tools/study_mixing.py (which runs them longer, at more speeds): the
scenes' millRun options, their independent starts (``starts``), and
``Run``, which turns K starts together in one mill.Ensemble and samples
their observables.

A helper module, not a test file (no ``test_`` prefix): the tests import it
as ``from mixing_runs import ...`` (this folder is on ``sys.path`` under
pytest), the study puts this folder on ``sys.path`` first.
"""

import math
import os
import time

import numpy as np

import mill
import millRun

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # tests/..
DRUM = os.path.join(ROOT, "meshes", "drum.msh")
# The runs of the smooth drum: no stress field, the --accuracy bulk step.
COMMON = ["--mesh", DRUM, "--no-stress", "--accuracy", "bulk", "--turns", "1"]

# The size and the density mixtures (millRun --species), species 0
# the small or the dense one.
SMALL_LARGE = ["--kn", "1e7", "--species", "3.15e-3:3.85e-3:2500:0.8", "6.3e-3:7.7e-3:2500:0.2"]
DENSE_LIGHT = ["--kn", "1e7", "--species", "3.5e-3:4.5e-3:7500:0.5", "3.5e-3:4.5e-3:2500:0.5"]
# The mixtures' starts: millRun's (packed_inside), mixed; 200 grains of
# the size mixture (fill 0.40), 150 of the density one (fill 0.24).
SIZE = ["--grains", "200", "--layout", "mixed"]
DENSITY = ["--grains", "150", "--layout", "mixed"]
# The null test's drum: 100 grains alike but for the label, layered, in
# the smooth drum at Froude 0.3.
ALIKE_DRUM = ["--grains", "100", "--froude", "0.3", "--kn", "1e7", "--species",
              "4e-3:5e-3:2500:0.5", "4e-3:5e-3:2500:0.5", "--layout", "layered"]


# ------------------------------------------------------------------ starts ---

def starts(options, count, first_seed=0, mesh=DRUM):
    """``count`` independent starts of the millRun scene of ``options`` in
    ``mesh`` (default the smooth drum), as --repeats makes them: seeds
    first_seed, first_seed + 1, ... and the jitter of REPEAT_JITTER.  A list
    of (Scene, State)."""
    made = []
    for seed in range(first_seed, first_seed + count):
        args = millRun.parse_args(COMMON + ["--mesh", mesh, "--seed", str(seed)]
                                  + list(options))
        millRun.check_options(args)
        made.append(millRun.build_scene(args, jitter=millRun.REPEAT_JITTER))
    return made


# --------------------------------------------------------------------- run ---

class Run:
    """K starts turned together in one mill.Ensemble, their observables
    sampled ``samples_per_turn`` times a turn from the start (the first
    scene's speed).

    Attributes: ``turns`` (T,); ``series[key]`` (K, T) for every key of
    mill.OBSERVABLES and "time"; ``max_overlap``, the largest overlap of
    any sample (of the smaller radius); ``final``, each start's last (x, r,
    species, ends); ``cpu``, the process time it took, s."""

    def __init__(self, made, turns, samples_per_turn=8):
        cpu = time.process_time()
        ensemble = mill.Ensemble([scene for scene, _ in made], [state for _, state in made])
        self.omega = float(made[0][0].omega)
        self.drum_radius = mill.boundary_radius(made[0][0].segments)
        steps_per_turn = 2.0 * math.pi / abs(self.omega) / ensemble.view(ensemble.keys[0]).dt
        rows, self.max_overlap = [], 0.0
        for k in range(int(round(turns * samples_per_turn)) + 1):
            target = int(round(k / samples_per_turn * steps_per_turn))
            lost = ensemble.step(target - ensemble.steps)
            if lost:
                raise RuntimeError(f"starts left the ensemble: {lost}")
            members = [ensemble.view(key) for key in ensemble.keys]
            rows.append([dict(m.observables(), time=m.time) for m in members])
            self.max_overlap = max([self.max_overlap] + [m.max_overlap() for m in members])
        self.final = [(m.x, m.r, m.species, m.ends) for m in members]
        self.turns = np.array([row[0]["time"] for row in rows]) * abs(self.omega) / (2 * math.pi)
        self.series = {key: np.array([[row[s][key] for row in rows] for s in range(len(made))])
                       for key in rows[0][0]}
        self.cpu = time.process_time() - cpu

    def window(self, first_turn, last_turn=math.inf):
        """The samples from turn ``first_turn`` to ``last_turn``, a mask (T,)."""
        return (self.turns >= first_turn - 1e-9) & (self.turns <= last_turn + 1e-9)

    def late_means(self, key, first_turn, starts=slice(None), last_turn=math.inf):
        """Each start's mean of ``key`` over turns ``first_turn`` to
        ``last_turn``, (K,)."""
        return self.series[key][starts][:, self.window(first_turn, last_turn)].mean(axis=1)

    def regimes(self, first_turn, starts=slice(None)):
        """Each start's flow regime from turn ``first_turn`` on
        (mill.classify_regime)."""
        window = self.window(first_turn)
        series = {key: value[starts] for key, value in self.series.items()}
        return [mill.classify_regime({key: value[s, window] for key, value in series.items()},
                                     self.omega, self.drum_radius)
                for s in range(len(series["time"]))]


def mean_and_error(values):
    """The mean of ``values`` and its standard error, std / sqrt(K)."""
    values = np.asarray(values, dtype=float)
    return float(values.mean()), float(values.std(ddof=1) / math.sqrt(len(values)))

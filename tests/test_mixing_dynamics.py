"""Mixing and segregation of two kinds of grain in the turning smooth drum
(meshes/drum.msh, R = 0.1 m): the dynamics that tests/test_mixing.py's
constructed beds leave out.  Two species alike but for the label mix; small
grains among large ones (radius ratio 2) and dense grains among light ones
(density ratio 3) gather in the core of a rolling bed, as in experiments
(Nityanand, Manley & Henein 1986; Khakhar, McCarthy & Ottino 1997) and 2D
DEM (Ristow 1994; Dury & Ristow 1997).

Each test turns independent starts together in one mill.Ensemble (each
moves as it would alone; tests/mixing_runs.py's ``Run``, which
tests/tools/study_mixing.py runs longer) and judges a late-time mean by its
standard error across the starts: each start's mean over the window, then the mean and standard
error (std / sqrt(K)) of those K values.  Nothing is compared with a
recorded result; the docstrings give the margins measured over other sets
of seeds.  A bound of 3 standard errors, not 2: with K = 4-6 starts the
ratio mean / SE of a quantity truly 0 passes 2 by chance 10-14 % of the time
(Student's t with K - 1 degrees of freedom), so that any change of round-off
(the flow is chaotic) would fail a 2-SE test that often; 3 SE, 3-6 %.

What makes them fast enough (CPU seconds of one process below):

* 100 to 200 grains in the smooth drum, 4 to 6 starts per ensemble;
* a softer contact, kn = 1e7 N/m^1.5 (millRun's default 5e7), at the
  --accuracy bulk step, t_c/10: mixing and segregation are bulk kinematic
  effects of the flow's geometry, gravity and friction, which the contact
  stiffness enters only through the overlaps (at most 15 % of the smaller
  radius here, asserted below 20 %; at 5e6 grains settling from the start
  sink 25 % into one another, where the engine stops) and the bulk step only through
  its flow statistics (README, "Accuracy against speed");
* the shortest runs that mix or segregate reliably, measured on their
  later part.

What the drum decides, found while sizing them:

* The smooth drum slips: disks without rolling resistance roll on the
  smooth wall like bearings, and the layer at the wall moves at about 20 %
  of the wall's speed (mu 0.5; 40 % at mu 1; Froude 0.03-0.3).  The bed still flows, its
  surface at 20-30 deg: rolling or cascading by mill.classify_regime at
  Froude 0.06, which the segregation tests assert.
* Small grains gather in the core only in a bed deep enough to have one,
  in the rolling regime.  In a bed of 150 grains of radii 2.5 and 5 mm
  (fill 0.15, some 4 large grains deep) the flowing layer reaches the wall:
  the small grains percolate to the wall and the large ones ride on top,
  S = -0.1 to -0.17 at Froude 0.1-0.3, in the lifter mill too.  A bed of
  200 grains of 3.5 and 7 mm filling 40 % of the drum stays at S = 0.00 +-
  0.03 for 2 turns at Froude 0.2-0.3 (cascading to cataracting), and
  segregates at Froude 0.03-0.12 (S = +0.06 to +0.14 after one turn, most
  at 0.03-0.06).
"""

import mixing_runs as runs

OVERLAP = 0.2  # the largest overlap allowed, of the smaller radius (measured: 0.09-0.15)

# The null test: 100 grains of radius 4-5 mm (fill 0.2) alike but for the
# label, species 0 at the bottom, at Froude 0.3 (cascading to cataracting:
# free-flight fraction 0.22-0.28), which mixed fastest per CPU second of
# 0.15, 0.3 and 0.6.
ALIKE = runs.ALIKE_DRUM
ALIKE_STARTS, ALIKE_TURNS, ALIKE_WINDOW = 6, 3.0, 2.0  # starts, turns, window from turn

# The segregation tests, in the rolling drum at Froude 0.06 (wall speed
# 0.24 m/s, a turn 2.6 s), starting mixed, measured over the second half.
# Size: 200 grains of radii 3.15-3.85 and 6.3-7.7 mm (means 3.5 and 7 mm,
# ratio 2), one density, 80 % small by number (equal total areas), fill
# 0.40, from millRun's own start (--layout mixed).
SMALL_LARGE = runs.SMALL_LARGE + ["--froude", "0.06"] + runs.SIZE
SIZE_STARTS, SIZE_TURNS = 4, 2.0
# Density: 150 grains of radii 3.5-4.5 mm, 7500 and 2500 kg/m^3, half and
# half, fill 0.24, from millRun's own start (--layout mixed).
DENSE_LIGHT = runs.DENSE_LIGHT + ["--froude", "0.06"] + runs.DENSITY
DENSITY_STARTS, DENSITY_TURNS = 6, 1.25


def alike_run(first_seed=0):
    return runs.Run(runs.starts(ALIKE, ALIKE_STARTS, first_seed), ALIKE_TURNS)


def size_run(first_seed=0):
    return runs.Run(runs.starts(SMALL_LARGE, SIZE_STARTS, first_seed), SIZE_TURNS)


def density_run(first_seed=0):
    return runs.Run(runs.starts(DENSE_LIGHT, DENSITY_STARTS, first_seed), DENSITY_TURNS)


def test_identical_species_mix_and_do_not_segregate():
    """Two species alike but for the label, species 0 in the lower half of
    the bed: the drum mixes them, Lacey's M rising to 1 within 3 standard
    errors over turns 2-3, and the radial memory of the layering, S = +0.16
    to +0.21 at the start (the lower half of a circular-segment bed lies
    nearer its centroid than its wide upper half), fades by more than 3
    standard errors, never turning into the opposite segregation.

    M starts at 0.43-0.71 (seeds 0-17), not 0: the bed is two cells of
    MIXING_CELL = 3 diameters deep, so the cells along the interface hold
    both species (the
    finite-cell bias of lacey_mixing_index); asserted below 0.8.  S does not
    reach 0 in the test's 3 turns: the core of the slipping bed exchanges
    slowly, S = +0.06 +- 0.02 from turn 2 to turn 5.5 and 0 within its
    standard error only from turn 6 on (seeds 0-5, 8 turns, 72 s), too
    long for the suite (study_mixing.py's part (c) runs it).  Over turns 2-3,
    seeds 0-5 / 6-11 / 12-17: M = 0.972 +- 0.020 / 0.987 +- 0.008 / 0.990
    +- 0.016 (1.4 / 1.6 / 0.6 standard errors below 1); S = +0.072 +- 0.017
    / +0.039 +- 0.015 / +0.060 +- 0.014, down from +0.19 / +0.20 / +0.20
    by 6.6 / 10.7 / 9.7 standard errors.  6 starts, 3 turns: 28-32 s.
    """
    run = alike_run()
    start_m = run.series["mixing_index"][:, 0]
    start_s = run.series["segregation_index"][:, 0]
    assert (start_m < 0.8).all() and (start_s > 0.1).all(), (start_m, start_s)
    m, m_error = runs.mean_and_error(run.late_means("mixing_index", ALIKE_WINDOW))
    s, s_error = runs.mean_and_error(run.late_means("segregation_index", ALIKE_WINDOW))
    summary = (f"M {start_m.mean():.3f} -> {m:.3f} +- {m_error:.3f}, "
               f"S {start_s.mean():+.3f} -> {s:+.3f} +- {s_error:.3f}")
    assert abs(m - 1.0) < 3.0 * m_error, summary
    assert start_s.mean() - s > 3.0 * s_error and s > -3.0 * s_error, summary
    assert run.max_overlap < OVERLAP, run.max_overlap


def assert_core(run, first_turn):
    """Species 0 nearer the core of a rolling (or cascading) bed: its
    segregation index from turn ``first_turn`` on positive beyond 3
    standard errors across the starts."""
    regimes = run.regimes(first_turn)
    assert set(regimes) <= {"rolling", "cascading"}, regimes
    s, error = runs.mean_and_error(run.late_means("segregation_index", first_turn))
    assert s > 3.0 * error, f"S = {s:+.3f} +- {error:.3f}"
    assert run.max_overlap < OVERLAP, run.max_overlap


def test_small_grains_gather_in_the_core_of_a_rolling_bed():
    """Small grains among large ones of twice their radius, of one density
    and equal total area, starting mixed, gather in the core of the rolling
    bed: S > 0 beyond 3 standard errors over the second half (turns 1-2,
    4 starts).  At the start S = -0.11 to +0.05 (seeds 0-15): the large
    grains' centres keep further from the wall and the surface, a bias
    against the claim.  The free-flight fraction puts the bed at the rolling
    edge of "cascading" by mill.classify_regime.  Seeds 0-3 / 4-7 / 8-11 /
    12-15: S = +0.131 +- 0.014 / +0.140 +- 0.024 / +0.088 +- 0.018 / +0.137
    +- 0.024, 9.2 / 5.8 / 5.0 / 5.6 standard errors (over turns 0.75-1.5 of
    1.5 turns, 7.1 / 4.1 / 4.0 / 7.5: too close to 3, hence 2 turns).
    4 starts, 2 turns: 21-22 s.
    """
    assert_core(size_run(), 0.5 * SIZE_TURNS)


def test_dense_grains_gather_in_the_core_of_a_rolling_bed():
    """Grains three times as dense as the others, of the same radii, half
    and half, starting mixed (S = -0.01 to +0.03), gather in the core of the
    rolling bed: S > 0 beyond 3 standard errors over the second half
    (turns 0.625-1.25, 6 starts).  Seeds 0-5 / 6-11 / 12-17: S = +0.119 +-
    0.015 / +0.087 +- 0.015 / +0.123 +- 0.018, 8.1 / 6.0 / 6.9 standard
    errors; rolling (a start or two cascading).  6 starts, 1.25 turns: 31-36 s.
    """
    assert_core(density_run(), 0.5 * DENSITY_TURNS)

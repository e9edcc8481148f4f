"""Two kinds of grain (millRun.py --species, --layout) and the measures of
their mixing and segregation (mill.py, section observables): Lacey's mixing
index and the radial segregation index on constructed beds, where each has
an exact value, and the scenes millRun builds.  The dynamics (beds that mix
and segregate in a turning drum) are tests/test_mixing_dynamics.py's."""

import math
import os

import numpy as np
import pytest

import mill
import millRun
from conftest import MESHES

DRUM_MESH = os.path.join(MESHES, "drum.msh")
SMALL_LARGE = ["1.25e-3:1.75e-3:2500:0.5", "2.5e-3:3.5e-3:2500:0.5"]


def square_bed(columns, rows, d=1.0):
    """Grains of diameter d on a square lattice d apart, x from 0, y from 0:
    (n, 2) positions and (n,) radii; column c holds grains c*rows to
    (c + 1)*rows - 1."""
    ix, iy = np.meshgrid(np.arange(columns), np.arange(rows), indexing="ij")
    x = np.stack([ix.ravel() * d, iy.ravel() * d], axis=1).astype(float)
    return x, np.full(len(x), 0.5 * d)


def lacey_by_hand(x, species, cell, min_grains):
    """Lacey's M from its definition, cell by cell with Python loops."""
    lo = x.min(axis=0)
    cells = {}
    for position, kind in zip(x, species):
        key = tuple(np.floor((position - lo) / cell).astype(int))
        cells.setdefault(key, []).append(kind)
    kept = [np.array(v) for v in cells.values() if len(v) >= min_grains]
    total = sum(len(v) for v in kept)
    p = sum(int((v == 0).sum()) for v in kept) / total
    s2 = sum(len(v) * ((v == 0).mean() - p) ** 2 for v in kept) / total
    s0, sr = p * (1 - p), p * (1 - p) * (len(kept) - 1) / (total - 1)
    return (s0 - s2) / (s0 - sr), kept, total


# ------------------------------------------------------------ Lacey index ---

def test_lacey_index_of_halves_apart_along_cell_edges_is_zero():
    # Cells of 3 diameters from the bed's corner: columns 0-5 are two
    # columns of cells, so halves split after column 5 meet on a cell edge.
    x, r = square_bed(12, 9)
    species = (x[:, 0] >= 6.0).astype(int)
    m, left_out = mill.lacey_mixing_index(x, r, species)
    assert abs(m) < 1e-12 and left_out == 0.0


def test_lacey_index_of_halves_apart_across_cells_is_their_interface_bias():
    # Split after column 6: the middle column of cells holds both species.
    # s0^2 - s^2 = sum n_i phi_i (1 - phi_i) / N over the cells (the
    # docstring's finite-cell bias), here only the interface cells add to it.
    x, r = square_bed(12, 9)
    species = (x[:, 0] >= 7.0).astype(int)
    m, _ = mill.lacey_mixing_index(x, r, species)
    expected, kept, total = lacey_by_hand(x, species, 3.0, mill.MIXING_MIN_GRAINS)
    assert m == pytest.approx(expected, rel=1e-12)
    p = np.count_nonzero(species == 0) / len(x)
    cells = len(kept)
    bias = sum(len(v) * (v == 0).mean() * (1 - (v == 0).mean()) for v in kept) / total
    assert m == pytest.approx(bias / (p * (1 - p) * (total - cells) / (total - 1)), rel=1e-12)
    interface = sum(len(v) for v in kept if 0 < (v == 0).mean() < 1) / total
    # 3 of the 12 cells cut, a third of each on the far side: M = 0.25
    assert 0 < m <= 0.25 * interface / (p * (1 - p) * (total - cells) / (total - 1))


@pytest.mark.parametrize("seed", range(3))
def test_lacey_index_averages_one_over_random_labels(seed):
    # sr^2 is the exact mean of s^2 over relabellings that keep P, so M's
    # mean over them is 1: within 3 standard errors of the mean of 2000.
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, 0.1, (400, 2))
    r = rng.uniform(2e-3, 3e-3, 400)
    species = (np.arange(400) < 100 + 100 * seed).astype(int)
    values = np.array([mill.lacey_mixing_index(x, r, rng.permutation(species))[0]
                       for _ in range(2000)])
    error = values.std(ddof=1) / math.sqrt(len(values))
    assert abs(values.mean() - 1.0) < 3 * error, (values.mean(), error)


@pytest.mark.parametrize("seed", range(4))
def test_lacey_index_does_not_depend_on_which_species_is_zero(seed):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, 0.1, (300, 2))
    r = rng.uniform(2e-3, 3e-3, 300)
    species = (rng.uniform(size=300) < 0.3 + 0.1 * seed).astype(int)
    (m, left), (swapped, left_swapped) = (mill.lacey_mixing_index(x, r, s)
                                          for s in (species, 1 - species))
    assert m == pytest.approx(swapped, rel=1e-12, abs=1e-12) and left == left_swapped
    # cells of 3 mean diameters of the species of larger grains
    cell = 6 * max(r[species == 0].mean(), r[species == 1].mean())
    assert m == pytest.approx(lacey_by_hand(x, species, cell, 5)[0], rel=1e-12)


def test_lacey_index_leaves_out_thin_cells_and_says_how_many():
    x, r = square_bed(6, 6)               # 4 full cells of 9 grains
    stray = np.array([[20.0, 20.0], [20.2, 20.1], [20.4, 20.2], [20.1, 20.5]])
    x, r = np.concatenate([x, stray]), np.concatenate([r, np.full(4, 0.5)])
    species = np.r_[np.arange(36) % 2, 0, 0, 0, 0]
    m, left_out = mill.lacey_mixing_index(x, r, species)
    assert left_out == pytest.approx(4 / 40)
    assert m == pytest.approx(mill.lacey_mixing_index(x[:36], r[:36], species[:36])[0])


def test_lacey_index_is_undefined_for_one_species_or_one_cell():
    x, r = square_bed(6, 6)
    assert math.isnan(mill.lacey_mixing_index(x, r, np.zeros(36, dtype=int))[0])
    assert math.isnan(mill.lacey_mixing_index(x[:9], r[:9], np.arange(9) % 2)[0])
    assert all(math.isnan(v) for v in mill.lacey_mixing_index(np.zeros((0, 2)), np.zeros(0),
                                                              np.zeros(0, dtype=int)))


# ---------------------------------------------------- segregation index ---

def test_segregation_index_of_a_core_and_a_ring():
    # Species 0 on a circle of radius 1, species 1 on one of radius 2, about
    # the same centre, equal areas: d_0 = 1, d_1 = 2, R_g^2 = (1 + 4)/2.
    angles = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    x = np.concatenate([ring, 2 * ring]) + [3.0, -1.0]
    r, species = np.full(80, 0.1), np.repeat([0, 1], 40)
    s = mill.radial_segregation_index(x, r, species)
    assert s == pytest.approx((2 - 1) / math.sqrt(2.5), rel=1e-12)
    assert mill.radial_segregation_index(x, r, 1 - species) == pytest.approx(-s, rel=1e-12)
    assert math.isnan(mill.radial_segregation_index(x, r, np.zeros(80, dtype=int)))


def test_segregation_index_averages_zero_over_random_labels():
    rng = np.random.default_rng(5)
    x = rng.normal(0.0, 0.03, (300, 2))
    r = rng.uniform(2e-3, 3e-3, 300)
    species = (np.arange(300) < 120).astype(int)
    values = np.array([mill.radial_segregation_index(x, r, rng.permutation(species))
                       for _ in range(2000)])
    assert abs(values.mean()) < 3 * values.std(ddof=1) / math.sqrt(len(values))


def test_species_centres_are_each_species_centre_of_mass():
    rng = np.random.default_rng(2)
    x, mass = rng.uniform(-1, 1, (50, 2)), rng.uniform(1, 2, 50)
    species = (np.arange(50) % 3 == 0).astype(int)
    centres = mill.species_centres(mass, x, species)
    for k in (0, 1):
        np.testing.assert_allclose(centres[k], mill.centre_of_mass(mass[species == k],
                                                                   x[species == k]))
    alone = mill.species_centres(mass, x, np.zeros(50, dtype=int))
    np.testing.assert_allclose(alone[0], mill.centre_of_mass(mass, x))
    assert np.isnan(alone[1]).all()


# ------------------------------------------------------- millRun's scenes ---

def species_scene(*options, layout="mixed", species=SMALL_LARGE):
    args = millRun.parse_args(["--mesh", DRUM_MESH, "--species", *species, "--layout", layout,
                               *options])
    millRun.check_options(args)
    return millRun.build_scene(args)


@pytest.mark.parametrize("layout", millRun.LAYOUTS)
def test_species_are_drawn_by_their_specs_and_placed_by_the_layout(layout):
    scene, state = species_scene("--grains", "201", "--seed", "4", layout=layout)
    species, x, r = scene.species, state.x, scene.radius
    # round(0.5 * 201) of species 0, rounding half up
    assert np.count_nonzero(species == 0) == 101 and np.count_nonzero(species == 1) == 100
    np.testing.assert_array_equal(scene.species_spec, [[1.25e-3, 1.75e-3, 2500.0, 0.5],
                                                       [2.5e-3, 3.5e-3, 2500.0, 0.5]])
    small, large = r[species == 0], r[species == 1]
    assert 1.25e-3 <= small.min() and small.max() <= 1.75e-3
    assert 2.5e-3 <= large.min() and large.max() <= 3.5e-3
    np.testing.assert_allclose(scene.mass, 2500.0 * np.pi * r ** 2, rtol=1e-15)
    assert scene.layout == layout
    if layout == "layered":
        assert x[species == 0, 1].max() <= x[species == 1, 1].min()
    elif layout == "side":
        assert x[species == 0, 0].max() <= x[species == 1, 0].min()
    else:   # at random: neither below nor left of the other
        assert x[species == 0, 1].max() > x[species == 1, 1].min()
        assert x[species == 0, 0].max() > x[species == 1, 0].min()


def test_species_densities_set_each_grains_mass_and_the_time_step():
    light, dense = "2e-3:2e-3:1000:0.5", "2e-3:2e-3:3000:0.5"
    scene, _ = species_scene("--grains", "40", species=[dense, light])
    np.testing.assert_array_equal(scene.grain_density, np.where(scene.species == 0, 3000.0,
                                                                1000.0))
    np.testing.assert_allclose(scene.mass, scene.grain_density * np.pi * 4e-6, rtol=1e-15)
    assert scene.density == 3000.0     # meta's density: species 0's
    # The step is set by the lightest grains: as a run of them alone.
    alone = millRun.parse_args(["--mesh", DRUM_MESH, "--grains", "40", "--radius", "2e-3",
                                "2e-3", "--density", "1000"])
    assert scene.dt == millRun.build_scene(alone)[0].dt
    sim = mill.Simulation.from_scene(scene, _)
    np.testing.assert_array_equal(sim.mass, scene.mass)
    np.testing.assert_array_equal(sim.species, scene.species)


def test_one_kind_of_grain_draws_as_before_species():
    # Without --species the radii are the seed's first draw, as before.
    args = millRun.parse_args(["--mesh", DRUM_MESH, "--grains", "30", "--seed", "7"])
    scene, _ = millRun.build_scene(args)
    np.testing.assert_array_equal(scene.radius, np.random.default_rng(7).uniform(2.5e-3, 3.5e-3,
                                                                                 30))
    np.testing.assert_array_equal(scene.species, np.zeros(30))
    np.testing.assert_array_equal(scene.species_spec, [[2.5e-3, 3.5e-3, 2500.0, 1.0]])


@pytest.mark.parametrize("argv, words", [
    (["--species", "1e-3:2e-3:2500"], ["species 0's spec '1e-3:2e-3:2500'",
                                       "RMIN:RMAX:DENSITY:FRACTION"]),
    (["--species", "1e-3:2e-3:2500:0.5", "a:2e-3:2500:0.5"], ["species 1's spec"]),
    (["--species", "2e-3:1e-3:2500:0.5", "1e-3:2e-3:2500:0.5"],
     ["species 0's radii need 0 < RMIN <= RMAX, got 0.002 0.001"]),
    (["--species", "1e-3:2e-3:2500:0.5", "1e-3:2e-3:-1:0.5"],
     ["species 1's DENSITY must be a positive number, got -1"]),
    (["--species", "1e-3:2e-3:2500:1", "1e-3:2e-3:2500:0"], ["species 0's FRACTION", "(0, 1)"]),
    (["--species", "1e-3:2e-3:2500:0.5", "1e-3:2e-3:2500:0.6"],
     ["fractions must sum to 1", "0.5 + 0.6 = 1.1"]),
    (["--species", "1e-3:2e-3:2500:1"], ["takes two species", "got 1", "--radius"]),
    (["--species", "1e-3:2e-3:2500:0.3", "1e-3:2e-3:2500:0.3", "1e-3:2e-3:2500:0.4"],
     ["takes two species", "got 3"]),
    (["--species", *SMALL_LARGE, "--radius", "1e-3", "2e-3"], ["leave out --radius"]),
    (["--species", *SMALL_LARGE, "--density", "3000"], ["leave out --density"]),
    (["--layout", "layered"], ["--layout layered", "--species"]),
])
def test_bad_species_are_refused_by_name(argv, words, capsys):
    assert millRun.main(["--mesh", DRUM_MESH, "--grains", "10", "--time", "0.01", *argv]) == 2
    err = capsys.readouterr().err
    for word in words:
        assert word in err, err


def test_a_species_run_records_and_prints_its_species(tmp_path, capsys):
    out = tmp_path / "run"
    assert millRun.main(["--mesh", DRUM_MESH, "--grains", "60", "--time", "0.02", "--frames",
                         "4", "--out", str(out), "--quiet", "--layout", "layered",
                         "--species", *SMALL_LARGE]) == 0
    printed = capsys.readouterr().out
    assert ("species 0: 30 grains of r 1.25-1.75 mm, 2500 kg/m^3; species 1: 30 grains of r "
            "2.5-3.5 mm, 2500 kg/m^3; layered at the start") in printed
    scene = mill.read_scene(out)
    assert scene.format_version == 3 and scene.layout == "layered"
    frames = [mill.read_frame(p, scene) for p in mill.list_frames(out)]
    for frame in frames:
        x = frame["x"]
        m, left = mill.lacey_mixing_index(x, scene.radius, scene.species)
        np.testing.assert_equal([frame["mixing_index"], frame["mixing_left_out"]], [m, left])
        assert frame["segregation_index"] == mill.radial_segregation_index(x, scene.radius,
                                                                           scene.species)
        small = scene.species == 0
        np.testing.assert_allclose([frame["com0_x"], frame["com0_y"]],
                                   mill.centre_of_mass(scene.mass[small], x[small]))
    summary = mill.read_summary(out)
    np.testing.assert_equal(summary["mixing"][:, 2], [f["mixing_index"] for f in frames])
    np.testing.assert_allclose(summary["mixing"][:, 1], [abs(float(scene.omega)) * f["time"]
                                                         / (2 * np.pi) for f in frames])
    assert "segregation index S = " in printed and "mixing index M (Lacey" in printed
    assert ("not reached in" in printed) == math.isnan(summary["mixing_turns"])


def test_a_run_of_one_species_prints_no_mixing(tmp_path, capsys):
    out = tmp_path / "run"
    assert millRun.main(["--mesh", DRUM_MESH, "--grains", "30", "--time", "0.01", "--frames",
                         "2", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "mixing" not in printed and "com0_x" not in printed
    frame = mill.read_frame(mill.list_frames(out)[-1], mill.read_meta(out))
    assert math.isnan(frame["mixing_index"]) and math.isnan(frame["segregation_index"])
    assert (frame["com0_x"], frame["com0_y"]) == (frame["com_x"], frame["com_y"])


def test_turns_to_mix_interpolates_between_frames():
    turns = np.array([0.0, 1.0, 2.0, 3.0])
    assert mill.turns_to_mix(turns, np.array([0.1, 0.5, 0.8, 1.0])) == pytest.approx(2.5)
    assert mill.turns_to_mix(turns, np.array([0.95, 0.5, 0.8, 1.0])) == 0.0
    assert math.isnan(mill.turns_to_mix(turns, np.array([0.1, 0.5, 0.8, 0.85])))
    assert math.isnan(mill.turns_to_mix(turns, np.full(4, np.nan)))


def test_a_scene_of_two_species_moves_in_an_ensemble_as_alone():
    made = [species_scene("--grains", "60", "--seed", str(seed), "--froude", "0.5",
                          species=["2e-3:2e-3:7500:0.5", "2e-3:2e-3:2500:0.5"])
            for seed in (1, 2)]
    dt = min(scene.dt for scene, _ in made)
    scenes = [scene._replace(dt=dt) for scene, _ in made]
    ensemble = mill.Ensemble(scenes, [state for _, state in made])
    ensemble.step(400)
    alone = mill.Simulation.from_scene(scenes[1], made[1][1])
    alone.step(400)
    member = ensemble.view(1)
    np.testing.assert_array_equal(member.x, alone.x)
    np.testing.assert_array_equal(member.species, alone.species)
    assert member.observables() == pytest.approx(alone.observables(), nan_ok=True, rel=0,
                                                 abs=0)


def test_a_resumed_run_of_two_species_goes_on_as_one_uninterrupted(tmp_path):
    # The densities and labels come back from meta.npz: the frames after the
    # resume are those of the run that never stopped, bit for bit.
    base = ["--mesh", DRUM_MESH, "--grains", "50", "--quiet", "--no-stress", "--frames", "4",
            "--species", "2e-3:2e-3:7500:0.5", "2.5e-3:3e-3:2500:0.5", "--layout", "side"]
    whole, part = str(tmp_path / "whole"), str(tmp_path / "part")
    assert millRun.main(base + ["--time", "0.02", "--out", whole]) == 0
    assert millRun.main(base + ["--time", "0.01", "--frames", "2", "--out", part]) == 0
    assert millRun.main(base + ["--time", "0.02", "--out", part, "--resume"]) == 0
    meta = mill.read_meta(whole)
    for a, b in zip(mill.list_frames(whole), mill.list_frames(part)):
        fa, fb = mill.read_frame(a, meta), mill.read_frame(b, meta)
        np.testing.assert_array_equal(fa["x"], fb["x"])
        np.testing.assert_equal([fa[k] for k in mill.SPECIES_OBSERVABLES],
                                [fb[k] for k in mill.SPECIES_OBSERVABLES])
    assert len(mill.list_frames(part)) == 5


def assert_apart_by_the_gap(x, r):
    """Every pair of grains at least the packing's gap, 1.1 (r_i + r_j), apart."""
    d = np.hypot(*(x[:, None, :] - x[None, :, :]).transpose(2, 0, 1))
    apart = d >= millRun.PACKING_GAP * (r[:, None] + r[None, :]) * (1 - 1e-12)
    assert apart[~np.eye(len(r), dtype=bool)].all()


@pytest.mark.parametrize("layout", millRun.LAYOUTS)
def test_two_species_pack_apart_and_inside_where_the_lattice_has_no_room(layout):
    # Equal areas of radius ratio 2 at millRun's default fill in the lifter
    # mill: 672 grains, which a lattice spaced by the large grains cannot
    # hold (room for 468); packed one by one, every grain clears the
    # walls and the others by the gap the lattice keeps (10 %).
    species = ["1.25e-3:1.75e-3:2500:0.8", "2.5e-3:3.5e-3:2500:0.2"]
    args = millRun.parse_args(["--species", *species, "--layout", layout])
    scene, state = millRun.build_scene(args)
    x, r = state.x, scene.radius
    assert len(r) == 672
    with pytest.raises(millRun.RunError, match="do not fit in a lattice"):
        millRun.lattice_inside(scene.segments, len(r), 3.5e-3, "mill.msh")
    assert mill.points_inside(x, scene.segments).all()
    assert np.all(mill.wall_distances(x, scene.segments, 0.01) >= 1.1 * r * (1 - 1e-12))
    assert_apart_by_the_gap(x, r)
    if layout == "layered":
        assert np.median(x[scene.species == 0, 1]) < np.median(x[scene.species == 1, 1])


def test_starts_of_two_species_differ_and_stay_apart():
    # --repeats: each start's candidates moved at random, its grains too.
    made = []
    for seed in (0, 1):
        args = millRun.parse_args(["--mesh", DRUM_MESH, "--grains", "150", "--seed", str(seed),
                                   "--species", *SMALL_LARGE, "--layout", "layered"])
        made.append(millRun.build_scene(args, jitter=millRun.REPEAT_JITTER))
    (a, start_a), (b, start_b) = made
    assert np.abs(start_a.x - start_b.x).max() > 1e-4
    for scene, state in made:
        assert_apart_by_the_gap(state.x, scene.radius)


def test_species_must_be_zero_or_one_per_grain():
    x, r = square_bed(2, 2, d=0.01)
    drum = mill.segment_arrays(mill.set_segments(DRUM_MESH))[0]
    param = [[5e7, 1.0], [1e5, 0.5, 0.5]]
    with pytest.raises(ValueError, match="species must be 0 or 1, got 2 for grain 3"):
        mill.Simulation(x - 0.005, np.zeros((4, 2)), np.zeros(4), r, 2500.0, drum, param, 1e-6,
                        species=[0, 1, 0, 2])
    with pytest.raises(ValueError, match=r"shape \(4,\), got shape \(3,\)"):
        mill.Simulation(x - 0.005, np.zeros((4, 2)), np.zeros(4), r, 2500.0, drum, param, 1e-6,
                        species=[0, 1, 0])

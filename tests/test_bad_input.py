"""Bad input to mill's public functions and to millRun: every likely mistake
must give a clear error at the API edge, never a NumPy traceback from deep
inside, a silent NaN or a silently wrong result.

The contract checked for each case:

* the exception type: ``ValueError`` (``FileNotFoundError`` for a missing
  file), raised by mill itself, not an ``IndexError``/``TypeError`` or a
  NumPy message;
* the message names the argument (``x``, ``r``, ``v``, ``omega``, ``dt``,
  ``param: kn``, ``segments``, ``c``/contact ...) and the offending value or
  index, so that the caller knows what to fix;
* millRun: exit status 2, one line ``millRun: error: ...`` on stderr naming
  the option, no traceback.

Conventions (mill.py's module docstring): segment ``[[p1, p2], [vx, vy]]``,
contact ``[kind, [i, j], [dn, dt], normal, force]``, param
``[[kn, gn], [kt, gt, mu]]``.
"""

import contextlib
import copy
import os
import re
import signal

import numpy as np
import pytest

import mill
import millRun
from conftest import MILL_MESH as MILL
from conftest import RHO, ROOT, square_box, write_mesh

PARAM = [[1e6, 1.0], [1e4, 1.0, 0.5]]
DT = 1e-5


# ------------------------------------------------------------------ helpers ---

def unit_box():
    """Closed counter-clockwise unit square: 0 bottom, 1 right, 2 top, 3 left."""
    return square_box(1.0)


# Three grains in the unit box: 0 and 1 overlap by 10% of a radius, 2 sits
# on the floor (segment 0) with the same overlap; nothing else touches.
X = np.array([[0.3, 0.3], [0.357, 0.3], [0.5, 0.057]])
R = np.array([0.03, 0.03, 0.06])
V = np.array([[0.1, 0.0], [-0.1, 0.0], [0.0, -0.2]])
W = np.array([1.0, -2.0, 0.5])


def contacts():
    """The scene's two contact records, grain 0-1 then grain 2-segment 0."""
    c = []
    mill.detect_contacts(c, [], X, R, unit_box())
    assert [(rec[0], rec[1]) for rec in c] == [(0, [0, 1]), (1, [2, 0])]
    return c


def record(kind=0, pair=(0, 1), disp=(-0.003, 0.0), normal=(1.0, 0.0)):
    return [kind, list(pair), list(disp), np.array(normal, dtype=float), np.zeros(2)]


def solve(c=None, v=V, omega=W, r=R, s=None, param=PARAM, dt=DT):
    return mill.solve_contacts(contacts() if c is None else c, v, omega, r,
                               unit_box() if s is None else s, param, dt)


def simulation(x=X, v=V, w=W, r=R, rho=RHO, segments=None, param=PARAM, dt=DT, **kw):
    return mill.Simulation(x, v, w, r, rho, unit_box() if segments is None else segments,
                           param, dt, **kw)


def names(*parts):
    """A regex that needs all of ``parts`` (escaped), in that order."""
    return ".*".join(re.escape(p) for p in parts)


# ------------------------------------------------------- positions and radii ---

GRAIN_CASES = {
    # name: (x, r, regex the message must match)
    "x_n_by_3": (np.zeros((3, 3)), R, names("x", "(n, 2)", "(3, 3)")),
    "x_flat": (X.ravel(), R, names("x", "(n, 2)", "(6,)")),
    "x_3d": (X[None], R, names("x", "(n, 2)", "(1, 3, 2)")),
    "r_too_short": (X, R[:2], names("x has 3 grains", "r has 2")),
    "r_too_long": (X, np.append(R, 0.01), names("x has 3 grains", "r has 4")),
    "r_negative": (X, np.array([0.03, -0.03, 0.06]), names("r", "[1]", "-0.03")),
    "r_zero": (X, np.array([0.03, 0.03, 0.0]), names("r", "[2]", "0")),
    "r_nan": (X, np.array([np.nan, 0.03, 0.06]), names("r", "[0]", "nan")),
    "r_inf": (X, np.array([0.03, np.inf, 0.06]), names("r", "[1]", "inf")),
    "x_nan": (np.array([[0.3, 0.3], [0.357, np.nan], [0.5, 0.057]]), R,
              names("x", "grain 1", "nan")),
    "x_inf": (np.array([[0.3, 0.3], [0.357, 0.3], [-np.inf, 0.057]]), R,
              names("x", "grain 2", "inf")),
}


@pytest.mark.parametrize("case", sorted(GRAIN_CASES))
def test_detect_contacts_rejects_bad_positions_and_radii_naming_them(case):
    x, r, pattern = GRAIN_CASES[case]
    c = ["untouched"]
    with pytest.raises(ValueError, match=pattern):
        mill.detect_contacts(c, [], x, r, unit_box())
    assert c == ["untouched"]  # the caller's list is left alone on error


@pytest.mark.parametrize("case", sorted(GRAIN_CASES))
def test_simulation_rejects_bad_positions_and_radii_naming_them(case):
    x, r, pattern = GRAIN_CASES[case]
    n = len(x) if np.ndim(x) == 2 else 3
    with pytest.raises(ValueError, match=pattern):
        simulation(x=x, r=r, v=np.zeros((n, 2)), w=np.zeros(n))


@pytest.mark.parametrize("case", ["r_negative", "r_zero", "r_nan", "r_inf"])
def test_solve_contacts_rejects_bad_radii_naming_them(case):
    """solve_contacts uses r for the lever arms and the torques: a negative
    radius flips the torque's sign, NaN makes every force NaN.  Today no
    check: the call returns silently."""
    _, r, pattern = GRAIN_CASES[case]
    with pytest.raises(ValueError, match=pattern):
        solve(r=r)


# -------------------------------------------------------------- velocities ---

@pytest.mark.parametrize("v, omega, pattern", [
    (np.zeros((3, 3)), W, names("v", "(3, 2)", "(3, 3)")),
    (np.zeros((2, 2)), W, names("v", "(3, 2)", "(2, 2)")),
    (np.zeros(6), W, names("v", "(3, 2)", "(6,)")),
    (V, np.zeros(2), names("omega", "(3,)", "(2,)")),
    (V, np.zeros((3, 2)), names("omega", "(3,)", "(6,)")),
], ids=["v_n_by_3", "v_too_short", "v_flat", "omega_too_short", "omega_n_by_2"])
def test_solve_contacts_rejects_velocity_and_spin_shapes_naming_them(v, omega, pattern):
    with pytest.raises(ValueError, match=pattern):
        solve(v=v, omega=omega)


@pytest.mark.parametrize("which", ["v", "omega"])
def test_solve_contacts_rejects_non_finite_velocity_or_spin(which):
    """A NaN velocity turns every force it touches into NaN, silently."""
    v, omega = V.copy(), W.copy()
    (v if which == "v" else omega)[1] = np.nan
    with pytest.raises(ValueError, match=rf"\b{which}\b.*(nan|non-finite|finite)"):
        solve(v=v, omega=omega)


def test_solve_contacts_returns_torques_in_the_shape_of_an_n_by_1_omega():
    """The brief gives omega and the torques t as n x 1: a harness writing
    ``omega + dt * t / I`` with those shapes must not broadcast to n x n."""
    f1, t1 = solve()
    omega = W.reshape(3, 1)
    f2, t2 = solve(omega=omega)
    np.testing.assert_array_equal(f1, f2)
    assert t1.shape == (3,) and t2.shape == (3, 1)
    np.testing.assert_array_equal(t1, t2[:, 0])
    inertia = np.full((3, 1), 1e-6)
    assert (omega + 1e-5 * t2 / inertia).shape == (3, 1)


@pytest.mark.parametrize("v, w, pattern", [
    (np.zeros((2, 2)), W, names("v", "(3, 2)", "(2, 2)")),
    (np.full((3, 2), np.nan), W, names("v", "non-finite")),
    (V, np.zeros(2), names("w", "(3,)", "(2,)")),
    (V, np.array([0.0, np.inf, 0.0]), names("w", "non-finite")),
], ids=["v_shape", "v_nan", "w_shape", "w_inf"])
def test_simulation_rejects_bad_velocities_and_spins_naming_them(v, w, pattern):
    with pytest.raises(ValueError, match=pattern):
        simulation(v=v, w=w)


# -------------------------------------------------------------- parameters ---

PARAM_CASES = {
    "flat_list": ([1e6, 1.0, 1e4, 1.0, 0.5], names("param", "[[kn, gn], [kt, gt, mu]]")),
    "wrong_nesting": ([[1e6, 1.0, 1e4], [1.0, 0.5]], names("param", "[[kn, gn], [kt, gt, mu]]")),
    "missing_mu": ([[1e6, 1.0], [1e4, 1.0]], names("param", "[[kn, gn], [kt, gt, mu]]")),
    "none": (None, names("param", "None")),
    "text": ([["stiff", 1.0], [1e4, 1.0, 0.5]], names("param", "stiff")),
    "kn_negative": ([[-1e6, 1.0], [1e4, 1.0, 0.5]], names("kn", "-1000000")),
    "kn_zero": ([[0.0, 1.0], [1e4, 1.0, 0.5]], names("kn", "0")),
    "kn_nan": ([[np.nan, 1.0], [1e4, 1.0, 0.5]], names("kn", "nan")),
    "gn_negative": ([[1e6, -1.0], [1e4, 1.0, 0.5]], names("gn", "-1")),
    "kt_negative": ([[1e6, 1.0], [-1e4, 1.0, 0.5]], names("kt", "-10000")),
    "gt_negative": ([[1e6, 1.0], [1e4, -1.0, 0.5]], names("gt", "-1")),
    "mu_negative": ([[1e6, 1.0], [1e4, 1.0, -0.5]], names("mu", "-0.5")),
    "mu_inf": ([[1e6, 1.0], [1e4, 1.0, np.inf]], names("mu", "inf")),
}


@pytest.mark.parametrize("case", sorted(PARAM_CASES))
def test_solve_contacts_rejects_malformed_or_unphysical_param_naming_it(case):
    param, pattern = PARAM_CASES[case]
    with pytest.raises(ValueError, match=pattern):
        solve(param=param)


@pytest.mark.parametrize("case", sorted(PARAM_CASES))
def test_contact_solve_rejects_malformed_or_unphysical_param_naming_it(case):
    param, pattern = PARAM_CASES[case]
    with pytest.raises(ValueError, match=pattern):
        mill.contact_solve(contacts()[0], np.zeros(2), param, DT)


@pytest.mark.parametrize("case", sorted(PARAM_CASES))
def test_simulation_rejects_malformed_or_unphysical_param_naming_it(case):
    param, pattern = PARAM_CASES[case]
    with pytest.raises(ValueError, match=pattern):
        simulation(param=param)


DT_CASES = {"zero": 0.0, "negative": -1e-5, "nan": float("nan"), "inf": float("inf"),
            "none": None}


@pytest.mark.parametrize("case", sorted(DT_CASES))
def test_simulation_rejects_a_time_step_that_is_not_positive_and_finite(case):
    with pytest.raises(ValueError, match=names("dt", str(DT_CASES[case]))):
        simulation(dt=DT_CASES[case])


@pytest.mark.parametrize("case", sorted(DT_CASES))
def test_solve_contacts_rejects_a_time_step_that_is_not_positive_and_finite(case):
    """dt advances the tangential spring: dt <= 0 runs it backwards, NaN
    makes the tangential forces NaN, None gives a TypeError deep in the
    contact law.  Today only None fails, and with a TypeError."""
    with pytest.raises(ValueError, match=names("dt", str(DT_CASES[case]))):
        solve(dt=DT_CASES[case])


@pytest.mark.parametrize("case", sorted(DT_CASES))
def test_contact_solve_rejects_a_time_step_that_is_not_positive_and_finite(case):
    with pytest.raises(ValueError, match=names("dt", str(DT_CASES[case]))):
        mill.contact_solve(contacts()[0], np.array([0.1, 0.2]), PARAM, DT_CASES[case])


@pytest.mark.parametrize("rho, pattern", [
    (0.0, names("rho", "0")), (-2500.0, names("rho", "-2500")), (np.nan, names("rho", "nan")),
    ([2500.0, -1.0, 2500.0], names("rho", "-1")), ([2500.0, 2500.0], names("rho", "(3,)")),
], ids=["zero", "negative", "nan", "one_negative", "wrong_length"])
def test_simulation_rejects_a_density_that_is_not_positive_naming_it(rho, pattern):
    with pytest.raises(ValueError, match=pattern):
        simulation(rho=rho)


@pytest.mark.parametrize("name, value", [
    ("omega_wall", float("nan")), ("omega_wall", float("inf")),
    ("skin", float("nan")), ("skin", -1e-3),
    ("overlap_limit", -0.1), ("overlap_limit", 0.0), ("overlap_limit", float("nan")),
    ("gravity", (0.0, float("nan"))),
])
def test_simulation_rejects_bad_keyword_settings_naming_them(name, value):
    """A NaN wall speed or skin ends in 'list argument must have no negative
    elements' from np.bincount; a negative skin silently misses every
    contact shallower than |skin|; a non-positive overlap_limit refuses any
    start with a contact (blaming the grains) or stops the first contact."""
    x = np.array([[0.3, 0.3], [0.5, 0.5], [0.7, 0.7]])  # nothing touches
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        simulation(x=x, **{name: value})


# ---------------------------------------------------------------- segments ---

SEGMENT_CASES = {
    # A bad record at index 1 of the unit box's four segments.
    "flat_numbers": [1.0, 0.0, 1.0, 1.0],
    "three_points": [[[1.0, 0.0], [1.0, 0.5], [1.0, 1.0]], [0.0, 0.0]],
    "no_velocity": [[1.0, 0.0], [1.0, 1.0]],
    "velocity_of_3": [[[1.0, 0.0], [1.0, 1.0]], [0.0, 0.0, 0.0]],
    "point_of_3": [[[1.0, 0.0, 0.0], [1.0, 1.0]], [0.0, 0.0]],
    "nan_end": [[[1.0, np.nan], [1.0, 1.0]], [0.0, 0.0]],
    "inf_velocity": [[[1.0, 0.0], [1.0, 1.0]], [np.inf, 0.0]],
}


def bad_segments(case):
    s = unit_box()
    s[1] = copy.deepcopy(SEGMENT_CASES[case])
    return s


SEGMENT_MESSAGE = r"(segments?\[1\]|segment 1\b)"


# detect_contacts and Simulation use the end points only (Simulation sets
# the velocities from omega_wall), solve_contacts the velocities only: each
# is checked on what it reads, and on the record's shape.
SHAPE_CASES = sorted(set(SEGMENT_CASES) - {"nan_end", "inf_velocity"})


@pytest.mark.parametrize("case", SHAPE_CASES + ["nan_end"])
def test_detect_contacts_rejects_a_malformed_segment_naming_it(case):
    """The message must say which record of the list is wrong (index 1 of
    four) -- today it quotes NumPy's 'inhomogeneous shape' error for the
    whole list, and a NaN end point reaches the cell grid ('negative
    dimensions are not allowed')."""
    with pytest.raises(ValueError, match=SEGMENT_MESSAGE):
        mill.detect_contacts([], [], X, R, bad_segments(case))


@pytest.mark.parametrize("case", SHAPE_CASES + ["inf_velocity"])
def test_solve_contacts_rejects_a_malformed_segment_naming_it(case):
    """An infinite segment velocity gives silent inf/NaN forces today."""
    with pytest.raises(ValueError, match=SEGMENT_MESSAGE):
        solve(s=bad_segments(case))


@pytest.mark.parametrize("case", SHAPE_CASES + ["nan_end"])
def test_simulation_rejects_a_malformed_segment_naming_it(case):
    """A NaN end point: 'list argument must have no negative elements'
    from np.bincount today."""
    with pytest.raises(ValueError, match=SEGMENT_MESSAGE):
        simulation(segments=bad_segments(case))


@pytest.mark.parametrize("case", ["flat_numbers", "no_velocity", "three_points"])
def test_set_angular_velocity_rejects_a_malformed_segment_naming_it(case):
    """Today: TypeError ('int' object is not subscriptable) or 'too many
    values to unpack' from the loop."""
    with pytest.raises(ValueError, match=SEGMENT_MESSAGE):
        mill.set_angular_velocity(bad_segments(case), 2.0)


@pytest.mark.parametrize("omega", [float("nan"), float("inf")])
def test_set_angular_velocity_rejects_a_non_finite_speed(omega):
    s = unit_box()
    with pytest.raises(ValueError, match=names("omega", str(omega))):
        mill.set_angular_velocity(s, omega)
    assert s[1][1] == [0.0, 0.0]  # untouched


# --------------------------------------------------------- contact records ---

RECORD_CASES = {
    # A bad record at index 1, after the good grain-grain record.
    "four_fields": [0, [0, 1], [-0.003, 0.0], np.array([1.0, 0.0])],
    "pair_of_3": [0, [0, 1, 2], [-0.003, 0.0], np.array([1.0, 0.0]), np.zeros(2)],
    "pair_of_1": [0, [1], [-0.003, 0.0], np.array([1.0, 0.0]), np.zeros(2)],
    "disp_of_1": [0, [0, 1], [-0.003], np.array([1.0, 0.0]), np.zeros(2)],
    "normal_of_3": [0, [0, 1], [-0.003, 0.0], np.array([1.0, 0.0, 0.0]), np.zeros(2)],
    "text_dn": [0, [0, 1], ["deep", 0.0], np.array([1.0, 0.0]), np.zeros(2)],
    "not_a_list": 42,
}
RECORD_MESSAGE = r"(c\[1\]|contact 1\b|record 1\b)"


def with_bad_record(case):
    c = contacts()
    c[1] = copy.deepcopy(RECORD_CASES[case])
    return c


@pytest.mark.parametrize("case", sorted(RECORD_CASES))
def test_solve_contacts_rejects_a_malformed_contact_record_naming_it(case):
    """Which record (index 1) must be named; today a record without its
    force field gives 'IndexError: list assignment index out of range' from
    the write-back loop, and the others a message about all records."""
    with pytest.raises(ValueError, match=RECORD_MESSAGE):
        solve(c=with_bad_record(case))


@pytest.mark.parametrize("case", sorted(set(RECORD_CASES) - {"pair_of_1", "pair_of_3"}))
def test_contact_solve_rejects_a_malformed_contact_record(case):
    """contact_solve reads dn, dt and the normal and writes dt and the force
    (not the pair), with no check at all: IndexError, TypeError or NumPy's
    matmul message today."""
    with pytest.raises(ValueError, match=r"\b(c|contact|record)\b"):
        mill.contact_solve(copy.deepcopy(RECORD_CASES[case]), np.array([0.1, 0.0]), PARAM, DT)


@pytest.mark.parametrize("rec, pattern", [
    (record(0, (0, 5)), names("grain", "5")),
    (record(0, (-1, 1)), names("grain", "-1")),
    (record(0, (3, 1)), names("grain", "3")),
    (record(1, (2, 4)), names("segment", "4")),
    (record(1, (7, 0)), names("grain", "7")),
    (record(2, (0, 1)), names("kind", "2")),
], ids=["grain_j_too_large", "grain_i_negative", "grain_i_too_large", "segment_too_large",
        "wall_grain_too_large", "kind_2"])
def test_solve_contacts_rejects_a_record_naming_a_grain_or_segment_that_does_not_exist(
        rec, pattern):
    """The message must give the offending index (and which record);
    today it says only 'a contact names a grain outside 0..2'."""
    c = contacts()
    c[1] = rec
    with pytest.raises(ValueError, match=pattern):
        solve(c=c)
    with pytest.raises(ValueError, match=RECORD_MESSAGE):
        solve(c=copy.deepcopy(c))


@pytest.mark.parametrize("field, value", [
    ("dn", float("nan")), ("normal", (np.nan, 0.0)), ("normal", (3.0, 0.0)),
], ids=["dn_nan", "normal_nan", "normal_not_unit"])
def test_solve_contacts_rejects_non_finite_or_non_unit_record_geometry(field, value):
    """A NaN gap gives a silent zero force; a NaN normal NaN forces; a
    normal of length 3 (x_i - x_j not normalised, a likely slip when records
    are built by hand) silently triples the force."""
    c = contacts()
    if field == "dn":
        c[0][2][0] = value
    else:
        c[0][3] = np.array(value)
    with pytest.raises(ValueError, match=rf"\b{field}\b"):
        solve(c=c)


@pytest.mark.parametrize("dv, pattern", [
    (np.zeros(3), names("dv", "(3,)")), (np.zeros((1, 2)), names("dv", "(1, 2)")),
    (1.0, names("dv", "()")), (np.array([np.nan, 0.0]), names("dv", "nan")),
], ids=["three", "row", "scalar", "nan"])
def test_contact_solve_rejects_dv_of_the_wrong_shape_or_not_finite(dv, pattern):
    c = contacts()[0]
    before = copy.deepcopy(c)
    with pytest.raises(ValueError, match=pattern):
        mill.contact_solve(c, dv, PARAM, DT)
    assert c[2] == before[2]  # the record is not half-updated


def test_detect_contacts_rejects_a_malformed_previous_contact_list_naming_cold():
    """The bad list is ``cold``; today the message speaks of 'contacts'
    records, which the caller reads as ``c``."""
    cold = [record(), [0, [0]]]
    with pytest.raises(ValueError, match=r"\bcold\b"):
        mill.detect_contacts([], cold, X, R, unit_box())


def test_detect_contacts_does_not_give_a_history_to_the_wrong_pair_from_a_bad_cold_record():
    """Contacts are matched to ``cold`` by the key i*n + j.  A stale record
    naming grain 5 of a 3-grain scene has key 0*3 + 5 = 5 = 1*3 + 2: today
    contact (1, 2) silently inherits its tangential displacement.  The bad
    record must be refused (naming cold and the index) -- or at least
    ignored."""
    x = np.array([[0.0, 0.0], [1.0, 0.0], [1.9, 0.0]])
    r = np.full(3, 0.5)
    cold = [record(0, (0, 5), (-0.01, 0.123))]
    c = []
    try:
        mill.detect_contacts(c, cold, x, r, [])
    except ValueError as err:
        assert re.search(r"\bcold\b", str(err)) and "5" in str(err), str(err)
        return
    assert [(rec[0], rec[1]) for rec in c] == [(0, [1, 2])]
    assert c[0][2][1] == 0.0, "contact (1, 2) took the history of cold record (0, 5)"


def test_simulation_does_not_give_a_history_to_the_wrong_pair_from_a_bad_history_entry():
    """The same key aliasing through ``Simulation(history=(kind, i, j, dt))``
    (millRun --resume passes a frame's history): an entry naming grain 5 of
    3 lands on pair (1, 2), whose first force then carries a tangential
    spring force it never built up.  Refuse it (naming history and the
    index) or ignore it."""
    x = np.array([[0.0, 0.0], [1.0, 0.0], [1.92, 0.0]])
    r = np.full(3, 0.5)
    history = (np.array([0]), np.array([0]), np.array([5]), np.array([0.123]))
    try:
        sim = mill.Simulation(x, np.zeros((3, 2)), np.zeros(3), r, RHO, [],
                              [[1e3, 0.0], [1e3, 0.0, 0.5]], DT, gravity=(0.0, 0.0),
                              history=history)
    except ValueError as err:
        assert re.search(r"\bhistory\b", str(err)) and "5" in str(err), str(err)
        return
    (rec,) = sim.contacts()
    assert rec[1] == [1, 2]
    assert rec[2][1] == 0.0, "pair (1, 2) took the history of entry (0, 5)"


# ------------------------------------------------------------------ stress ---

@pytest.mark.parametrize("R_, pattern", [
    (0.0, names("R", "0")), (-1.0, names("R", "-1")), (float("nan"), names("R", "nan")),
    (float("inf"), names("R", "inf")),
], ids=["zero", "negative", "nan", "inf"])
def test_compute_stress_tensor_rejects_an_averaging_radius_that_is_not_positive(R_, pattern):
    with pytest.raises(ValueError, match=pattern):
        mill.compute_stress_tensor(contacts(), X, np.array([[0.3, 0.3]]), R_)


@pytest.mark.parametrize("p, pattern", [
    (np.zeros((2, 3)), names("p", "(m, 2)", "(2, 3)")),
    (np.zeros(3), names("p", "(m, 2)", "(3,)")),
    (np.zeros((1, 2, 2)), names("p", "(m, 2)", "(1, 2, 2)")),
    (np.array([[0.3, np.nan]]), names("p", "non-finite")),
], ids=["m_by_3", "flat_3", "3d", "nan"])
def test_compute_stress_tensor_rejects_grid_points_of_the_wrong_shape(p, pattern):
    with pytest.raises(ValueError, match=pattern):
        mill.compute_stress_tensor(contacts(), X, p, 0.1)


def test_compute_stress_tensor_rejects_contacts_naming_grains_beyond_x():
    with pytest.raises(ValueError, match=names("grain", "0..0")):
        mill.compute_stress_tensor(contacts(), X[:1], np.array([[0.3, 0.3]]), 0.1)


def test_compute_stress_tensor_rejects_radii_not_matching_x():
    with pytest.raises(ValueError, match=names("x has 3 grains", "r has 2")):
        mill.compute_stress_tensor(contacts(), X, np.array([[0.3, 0.3]]), 0.1, r=R[:2])


# ------------------------------------------------------ scene at the start ---

@pytest.mark.parametrize("where, grain", [((1.5, 0.5), 1), ((-0.2, 0.5), 2), ((0.5, 7.0), 0)])
def test_simulation_refuses_a_grain_outside_the_boundary_naming_it(where, grain):
    x = np.array([[0.2, 0.2], [0.5, 0.5], [0.8, 0.8]])
    x[grain] = where
    with pytest.raises(ValueError, match=rf"\bgrain {grain}\b.*outside the boundary"):
        simulation(x=x, r=np.full(3, 0.05), v=np.zeros((3, 2)), w=np.zeros(3))


@pytest.mark.parametrize("x, pattern", [
    ([[0.3, 0.3], [0.31, 0.3], [0.5, 0.5]], r"\bgrain 0\b.*overlaps grain 1\b"),
    ([[0.3, 0.3], [0.6, 0.6], [0.5, 0.02]], r"\bgrain 2\b.*overlaps segment 0\b"),
    ([[0.3, 0.3], [0.6, 0.6], [0.5, 0.0]], r"\bgrain 2\b.*overlaps segment 0\b"),
], ids=["two_grains", "grain_in_floor", "centre_on_floor"])
def test_simulation_refuses_grains_deeply_overlapping_at_the_start_naming_them(x, pattern):
    r = np.full(3, 0.05)
    with pytest.raises(ValueError, match=pattern + r".*overlap_limit"):
        simulation(x=np.array(x), r=r, v=np.zeros((3, 2)), w=np.zeros(3))


# ----------------------------------------------------------------- meshes ---

def test_set_segments_on_a_missing_file_raises_file_not_found_naming_it(tmp_path):
    path = tmp_path / "nowhere.msh"
    with pytest.raises(FileNotFoundError, match=re.escape(str(path))):
        mill.set_segments(path)


@pytest.mark.parametrize("content", ["this is not a mesh\n1 2 3\n$Nodes\nfoo\n",
                                     "\x00\x01\x02\xff" * 64],
                         ids=["text", "binary"])
def test_set_segments_on_a_file_that_is_not_a_mesh_raises_value_error_naming_it(
        tmp_path, content):
    path = tmp_path / "garbage.msh"
    path.write_bytes(content.encode("latin-1"))
    with pytest.raises(ValueError, match=re.escape(str(path))):
        mill.set_segments(str(path))


def test_set_segments_on_a_mesh_without_line_elements_raises_value_error_naming_it(tmp_path):
    path = tmp_path / "points_only.msh"
    write_mesh(path, [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)], [])
    assert "$Nodes" in path.read_text()
    with pytest.raises(ValueError, match=names(str(path), "no line elements")):
        mill.set_segments(str(path))


def test_set_segments_on_a_directory_raises_an_error_naming_it(tmp_path):
    with pytest.raises((FileNotFoundError, IsADirectoryError, ValueError),
                       match=re.escape(str(tmp_path))):
        mill.set_segments(str(tmp_path))


# ------------------------------------------------------------------ millRun ---

@contextlib.contextmanager
def time_limit(seconds):
    """Fail instead of hanging: raise TimeoutError in the main thread."""
    def expire(signum, frame):
        raise TimeoutError(f"millRun.main still running after {seconds} s")
    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


SCENE = ["--mesh", MILL, "--grains", "10", "--radius", "4e-3", "5e-3", "--kn", "3e7",
         "--time", "0.002", "--frames", "1", "--quiet"]

MILLRUN_CASES = {
    # name: (arguments replacing or adding to SCENE, what the message must name)
    "missing_mesh": (["--mesh", "/nonexistent/drum.msh"], ["mesh", "/nonexistent/drum.msh"]),
    "mesh_not_a_mesh": (["--mesh", os.path.join(ROOT, "README.md")], ["mesh", "README.md"]),
    "radius_zero": (["--radius", "0", "5e-3"], ["--radius", "0"]),
    "radius_reversed": (["--radius", "5e-3", "4e-3"], ["--radius", "0.005", "0.004"]),
    "radius_nan": (["--radius", "nan", "5e-3"], ["--radius", "nan"]),
    "radius_inf": (["--radius", "4e-3", "inf"], ["--radius", "inf"]),
    "fill_zero": (["--grains", None, "--fill", "0"], ["--fill", "0"]),
    "fill_too_large": (["--grains", None, "--fill", "0.95"], ["--fill", "0.95"]),
    "fill_nan": (["--grains", None, "--fill", "nan"], ["--fill", "nan"]),
    "grains_too_many": (["--grains", "100000"], ["100000", "grains"]),
    "grains_negative": (["--grains", "-3"], ["--grains", "-3"]),
    "froude_negative": (["--froude", "-1"], ["--froude", "-1"]),
    "froude_nan": (["--froude", "nan"], ["--froude", "nan"]),
    "density_zero": (["--density", "0"], ["--density", "0"]),
    "density_inf": (["--density", "inf"], ["--density", "inf"]),
    "kn_zero": (["--kn", "0"], ["kn", "0"]),
    "kn_negative": (["--kn", "-1"], ["kn", "-1"]),
    "mu_negative": (["--mu", "-0.1"], ["mu", "-0.1"]),
    "dt_zero": (["--dt", "0"], ["--dt", "0"]),
    "dt_nan": (["--dt", "nan"], ["--dt", "nan"]),
    "time_negative": (["--time", "-1"], ["--time", "-1"]),
    "time_nan": (["--time", "nan"], ["--time", "nan"]),
    "turns_zero": (["--time", None, "--turns", "0"], ["--turns", "0"]),
    "turns_nan": (["--time", None, "--turns", "nan"], ["--turns", "nan"]),
    "frames_zero": (["--frames", "0"], ["--frames", "0"]),
    "gravity_nan": (["--gravity", "nan"], ["--gravity", "nan"]),
    "seed_negative": (["--seed", "-1"], ["--seed", "-1"]),
}


def scene_args(changes, out):
    """SCENE with the options in ``changes`` set (value None: removed);
    --radius takes two values."""
    args = list(SCENE)
    k = 0
    while k < len(changes):
        option = changes[k]
        width = 2 if option == "--radius" else 1
        values = changes[k + 1:k + 1 + width]
        k += 1 + width
        if option in args:
            at = args.index(option)
            del args[at:at + 1 + width]
        if values[0] is not None:
            args += [option] + values
    return args + ["--out", out]


def run_millrun(argv, capsys):
    with time_limit(3.0):  # an error needs ~0.05 s; --kn 0 hangs today
        status = millRun.main(argv)
    captured = capsys.readouterr()
    return status, captured.err


@pytest.mark.parametrize("case", sorted(MILLRUN_CASES))
def test_millrun_bad_option_exits_2_with_one_line_naming_the_option(tmp_path, capsys, case):
    changes, needed = MILLRUN_CASES[case]
    argv = scene_args(changes, str(tmp_path / "out"))
    status, err = run_millrun(argv, capsys)
    assert status == 2, err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("millRun: error: "), err
    for word in needed:
        assert word in lines[0], (word, lines[0])


def test_millrun_output_folder_that_cannot_be_made_exits_2_naming_it(tmp_path, capsys):
    """--out below a regular file: today an uncaught FileExistsError /
    NotADirectoryError traceback from os.makedirs."""
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    out = str(blocker / "run")
    status, err = run_millrun(scene_args([], out), capsys)
    assert status == 2, err
    assert "Traceback" not in err
    assert "--out" in err and out in err, err

"""Neighbour search, contact detection, contact law, contact forces, stress
and segment input of ``mill``, checked against brute-force references and
analytic values.

Conventions under test are those of ``mill``'s module docstring: contact
records ``[kind, [i, j], [dn, dt], normal, force]``, dn < 0 when
overlapping, normal from j (grain or closest point of segment) to grain i,
t = (-n_y, n_x), dv = v_i - v_j - (r_i w_i + r_j w_j) t, torque -r ft on both
grains, stress compression positive.
"""

import copy
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import mill
from conftest import polygon_drum, segment, square_box, tangent, write_mesh

# Near-ties: a pair whose distance is within this relative band of its
# threshold is left out of the set comparisons (floating point may put it on
# either side; outside the band both sides must agree exactly).
TIE = 1e-9

FAST = settings(max_examples=40, deadline=None,
                suppress_health_check=[HealthCheck.too_slow])
FEW = settings(max_examples=15, deadline=None,
               suppress_health_check=[HealthCheck.too_slow])

PARAM = [[1.0e5, 10.0], [2.0e4, 5.0, 0.4]]  # kn, gn ; kt, gt, mu
STEP = 1.0e-4


# ------------------------------------------------------------------ helpers ---

def point_segment(p, a, b):
    """Pure-Python distance from p to segment ab: (dist, closest point)."""
    ax, ay = float(a[0]), float(a[1])
    bx, by = float(b[0]), float(b[1])
    px, py = float(p[0]), float(p[1])
    ex, ey = bx - ax, by - ay
    l2 = ex * ex + ey * ey
    s = 0.0 if l2 == 0.0 else ((px - ax) * ex + (py - ay) * ey) / l2
    s = min(1.0, max(0.0, s))
    cx, cy = ax + s * ex, ay + s * ey
    return math.hypot(px - cx, py - cy), np.array([cx, cy])


def point_segment_vec(x, ends):
    """Distances (n, nseg) from points to segments, numpy brute force."""
    a = ends[None, :, 0, :]
    e = ends[None, :, 1, :] - a
    ap = x[:, None, :] - a
    l2 = (e ** 2).sum(-1)
    s = np.where(l2 > 0, (ap * e).sum(-1) / np.where(l2 > 0, l2, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)
    d = ap - s[..., None] * e
    return np.hypot(d[..., 0], d[..., 1])


def as_set(i, j):
    return set(zip(np.asarray(i).tolist(), np.asarray(j).tolist()))


def check_sorted_pairs(i, j, strict_lt):
    i, j = np.asarray(i), np.asarray(j)
    assert i.shape == j.shape and i.ndim == 1
    assert np.issubdtype(i.dtype, np.integer) and np.issubdtype(j.dtype, np.integer)
    if strict_lt:
        assert (i < j).all()
    keys = list(zip(i.tolist(), j.tolist()))
    assert keys == sorted(set(keys)), "pairs must be unique and sorted by (i, j)"


def detect(x, r, s, cold=()):
    c = []
    mill.detect_contacts(c, list(cold), np.asarray(x, float), np.asarray(r, float), s)
    return c


def wall_records(c):
    return [rec for rec in c if rec[0] == 1]


def random_disks(rng, n, rmin, ratio, box):
    """n disks of radii rmin to ratio * rmin, centred anywhere in the square
    [0, box]^2: they overlap (a stress test of the search, not a start)."""
    r = rmin * rng.uniform(1.0, ratio, n)
    x = rng.uniform(0.0, box, (n, 2))
    return x, r


def check_record_format(rec):
    assert isinstance(rec, list) and len(rec) == 5
    kind, pair, disp, normal, force = rec
    assert isinstance(kind, (int, np.integer)) and not isinstance(kind, bool)
    assert kind in (0, 1)
    assert isinstance(pair, list) and len(pair) == 2
    assert all(isinstance(q, (int, np.integer)) for q in pair)
    if kind == 0:
        assert pair[0] < pair[1]
    assert isinstance(disp, list) and len(disp) == 2
    assert all(isinstance(q, (float, np.floating)) for q in disp)
    assert isinstance(normal, np.ndarray) and normal.shape == (2,)
    assert abs(np.hypot(*normal) - 1.0) < 1e-12
    assert isinstance(force, np.ndarray) and force.shape == (2,)


# ------------------------------------------------------- 1. neighbour search ---

@FAST
@example(seed=1, n=300, ratio=5.0, packing=0.9, aspect=1.0, scale=1.0, offset=0.0,
         reach_frac=0.0)
@example(seed=2, n=300, ratio=1.0, packing=1.2, aspect=3.0, scale=1e-3, offset=-7.0,
         reach_frac=0.5)
@given(seed=st.integers(0, 2 ** 32 - 1), n=st.integers(0, 300),
       ratio=st.floats(1.0, 5.0), packing=st.floats(0.05, 1.5),
       aspect=st.floats(0.2, 5.0), scale=st.sampled_from([1e-3, 1.0, 50.0]),
       offset=st.floats(-1e3, 1e3), reach_frac=st.one_of(st.just(0.0), st.floats(0.0, 3.0)))
def test_grain_pairs_match_brute_force_on_polydisperse_packings(
        seed, n, ratio, packing, aspect, scale, offset, reach_frac):
    rng = np.random.default_rng(seed)
    r = scale * rng.uniform(1.0, ratio, n)
    area = np.pi * float((r ** 2).sum()) / packing if n else 1.0
    side = math.sqrt(area / aspect)
    x = rng.uniform(0.0, 1.0, (n, 2)) * [side * aspect, side] + offset * scale
    reach = reach_frac * scale
    i, j = mill.grain_pairs(x, r, reach)
    check_sorted_pairs(i, j, strict_lt=True)
    got = as_set(i, j)
    ii, jj = np.triu_indices(n, 1)
    dist = np.hypot(*(x[ii] - x[jj]).T)
    thr = r[ii] + r[jj] + reach
    near = np.abs(dist - thr) <= TIE * thr
    want = as_set(ii[(dist < thr) & ~near], jj[(dist < thr) & ~near])
    ties = as_set(ii[near], jj[near])
    assert got - ties == want


def test_grain_pairs_count_coincident_and_exactly_touching_grains():
    # Same centre: distance 0 < 2r.  Exactly 2r apart: not closer than 2r.
    x = np.array([[0.0, 0.0], [0.0, 0.0], [2.0, 0.0], [10.0, 0.0]])
    r = np.ones(4)
    assert as_set(*mill.grain_pairs(x, r, 0.0)) == {(0, 1)}
    assert as_set(*mill.grain_pairs(x, r, 0.5)) == {(0, 1), (0, 2), (1, 2)}


def random_segments(rng, n_long, n_mid, n_short, n_zero, n_axis, box, rmin, rmax):
    ends = []
    for _ in range(n_long):  # crossing the whole box, many cells
        p = rng.uniform(0, box, 2)
        th = rng.uniform(0, 2 * np.pi)
        ell = rng.uniform(0.7, 1.5) * box
        ends.append([p - 0.5 * ell * np.array([np.cos(th), np.sin(th)]),
                     p + 0.5 * ell * np.array([np.cos(th), np.sin(th)])])
    for _ in range(n_mid):
        p = rng.uniform(0, box, 2)
        th = rng.uniform(0, 2 * np.pi)
        ell = rng.uniform(0.1, 3.0) * rmax
        ends.append([p, p + ell * np.array([np.cos(th), np.sin(th)])])
    for _ in range(n_short):  # far shorter than a grain
        p = rng.uniform(0, box, 2)
        th = rng.uniform(0, 2 * np.pi)
        ell = 10.0 ** rng.uniform(-6, -2) * rmin
        ends.append([p, p + ell * np.array([np.cos(th), np.sin(th)])])
    for _ in range(n_zero):  # degenerate: a point
        p = rng.uniform(0, box, 2)
        ends.append([p, p.copy()])
    for _ in range(n_axis):  # horizontal and vertical, flat bounding boxes
        p = rng.uniform(0, box, 2)
        q = p.copy()
        q[rng.integers(2)] += rng.uniform(-1, 1) * box
        ends.append([p, q])
    return np.array(ends, dtype=float).reshape(-1, 2, 2)


@FAST
@example(seed=3, n=200, ratio=5.0, n_long=4, n_mid=30, n_short=30, n_zero=2, n_axis=3,
         reach_frac=0.0)
@example(seed=4, n=200, ratio=2.0, n_long=2, n_mid=10, n_short=10, n_zero=1, n_axis=2,
         reach_frac=1.0)
@given(seed=st.integers(0, 2 ** 32 - 1), n=st.integers(0, 200), ratio=st.floats(1.0, 5.0),
       n_long=st.integers(0, 4), n_mid=st.integers(0, 30), n_short=st.integers(0, 30),
       n_zero=st.integers(0, 2), n_axis=st.integers(0, 3),
       reach_frac=st.one_of(st.just(0.0), st.floats(0.0, 3.0)))
def test_wall_pairs_match_brute_force_for_long_short_and_degenerate_segments(
        seed, n, ratio, n_long, n_mid, n_short, n_zero, n_axis, reach_frac):
    rng = np.random.default_rng(seed)
    rmin = 0.01
    box = 1.0
    r = rmin * rng.uniform(1.0, ratio, n)
    x = rng.uniform(-0.1, 1.1, (n, 2)) * box
    ends = random_segments(rng, n_long, n_mid, n_short, n_zero, n_axis, box, rmin, rmin * ratio)
    reach = reach_frac * rmin
    g, k = mill.wall_pairs(x, r, ends, reach)
    check_sorted_pairs(g, k, strict_lt=False)
    got = as_set(g, k)
    if len(ends) == 0 or n == 0:
        assert got == set()
        return
    dist = point_segment_vec(x, ends)
    thr = (r + reach)[:, None] * np.ones(len(ends))
    near = np.abs(dist - thr) <= TIE * thr
    gi, ki = np.nonzero((dist < thr) & ~near)
    ti, tk = np.nonzero(near)
    assert got - as_set(ti, tk) == as_set(gi, ki)


@FEW
@given(seed=st.integers(0, 2 ** 32 - 1), n=st.integers(1, 300), ratio=st.floats(1.0, 5.0),
       reach_frac=st.one_of(st.just(0.0), st.floats(0.0, 2.0)), phase=st.floats(0.0, 1.0))
def test_wall_pairs_match_brute_force_in_a_200_segment_polygon_drum(seed, n, ratio,
                                                                    reach_frac, phase):
    rng = np.random.default_rng(seed)
    s = polygon_drum(1.0, 200, phase)
    ends, _ = mill.segment_arrays(s)
    rmin = 0.01
    r = rmin * rng.uniform(1.0, ratio, n)
    # Most grains near the wall (inside and a few outside), some in the bulk.
    rho = np.where(rng.random(n) < 0.8, rng.uniform(0.9, 1.05, n), rng.uniform(0, 1, n))
    th = rng.uniform(0, 2 * np.pi, n)
    x = rho[:, None] * np.stack([np.cos(th), np.sin(th)], axis=1)
    reach = reach_frac * rmin
    g, k = mill.wall_pairs(x, r, ends, reach)
    check_sorted_pairs(g, k, strict_lt=False)
    dist = point_segment_vec(x, ends)
    thr = (r + reach)[:, None] * np.ones(len(ends))
    near = np.abs(dist - thr) <= TIE * thr
    gi, ki = np.nonzero((dist < thr) & ~near)
    ti, tk = np.nonzero(near)
    assert as_set(g, k) - as_set(ti, tk) == as_set(gi, ki)


@pytest.mark.parametrize("far", [1e3, 1e7])
def test_neighbour_search_matches_brute_force_with_far_flung_grains_and_segments(far):
    """A few grains and segments ``far`` away from a packing: the cell grid
    spans (far / cell)^2 cells, and the pairs must still be exact."""
    rng = np.random.default_rng(5)
    n = 200
    x, r = random_disks(rng, n, 0.01, 5.0, 0.5)
    x[-3:] = far + np.array([[0.0, 0.0], [0.012, 0.0], [0.0, 0.015]])
    ends = random_segments(rng, 2, 20, 10, 1, 2, 0.5, 0.01, 0.05)
    ends = np.concatenate([ends, ends[:3] - ends[0, 0] + far])
    i, j = mill.grain_pairs(x, r, 0.002)
    ii, jj = np.triu_indices(n, 1)
    d = np.hypot(*(x[ii] - x[jj]).T)
    close = d < r[ii] + r[jj] + 0.002
    assert as_set(i, j) == as_set(ii[close], jj[close])
    assert {(n - 3, n - 2), (n - 3, n - 1)} <= as_set(i, j)
    g, k = mill.wall_pairs(x, r, ends, 0.001)
    gi, ki = np.nonzero(point_segment_vec(x, ends) < (r + 0.001)[:, None])
    assert as_set(g, k) == as_set(gi, ki)


# ------------------------------------------------------ 2. contact detection ---

def reference_contacts(x, r, ends):
    """Brute force: {(kind, i, j): (dn, normal)}, pure Python loops, for
    segments without shared vertices (every overlap is a contact)."""
    out = {}
    n = len(x)
    for i in range(n):
        for j in range(i + 1, n):
            dx, dy = float(x[i, 0] - x[j, 0]), float(x[i, 1] - x[j, 1])
            dist = math.hypot(dx, dy)
            gap = dist - r[i] - r[j]
            if gap < 0:
                out[(0, i, j)] = (gap, np.array([dx, dy]) / dist)
    for i in range(n):
        for k, (a, b) in enumerate(ends):
            dist, closest = point_segment(x[i], a, b)
            gap = dist - r[i]
            if gap < 0:
                out[(1, i, k)] = (gap, (x[i] - closest) / dist)
    return out


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2 ** 32 - 1), n=st.integers(0, 80), ratio=st.floats(1.0, 5.0),
       nseg=st.integers(0, 10))
def test_detect_contacts_matches_brute_force_on_random_packings_and_segments(seed, n, ratio,
                                                                             nseg):
    rng = np.random.default_rng(seed)
    x, r = random_disks(rng, n, 0.05, ratio, 2.0)
    ends = random_segments(rng, min(nseg, 2), nseg, nseg // 2, 0, 0, 2.0, 0.05, 0.05 * ratio)
    s = [segment(a, b) for a, b in ends]
    c = detect(x, r, s)
    for rec in c:
        check_record_format(rec)
        assert (rec[4] == 0).all()
    # Grain-grain contacts first, each group sorted (documented order).
    kinds = [rec[0] for rec in c]
    assert kinds == sorted(kinds)
    got = {(rec[0], rec[1][0], rec[1][1]): rec for rec in c}
    assert len(got) == len(c), "a contact is listed twice"
    want = reference_contacts(x, r, ends)
    ties = ({key for key, (gap, _) in want.items() if gap > -1e-9}
            | {key for key, rec in got.items() if rec[2][0] > -1e-9})
    assert set(got) - ties == set(want) - ties
    for key, rec in got.items():
        assert rec[2][0] < 0
        if key in want:
            assert rec[2][0] == pytest.approx(want[key][0], abs=1e-12)
            np.testing.assert_allclose(rec[3], want[key][1], atol=1e-12)
            assert rec[2][1] == 0.0  # no history given


def test_detect_contacts_normal_points_from_j_to_i_and_dn_is_minus_overlap():
    x = np.array([[0.0, 0.0], [0.3, 0.4]])  # distance 0.5
    r = np.array([0.2, 0.35])
    (rec,) = detect(x, r, [])
    assert rec[0] == 0 and rec[1] == [0, 1]
    assert rec[2][0] == pytest.approx(-0.05, abs=1e-15)
    np.testing.assert_allclose(rec[3], [-0.6, -0.8], atol=1e-15)
    assert rec[2][1] == 0.0
    np.testing.assert_array_equal(rec[4], [0.0, 0.0])


def test_grain_on_open_segment_end_gets_endpoint_contact_with_normal_from_endpoint():
    s = [segment((-1.0, 0.0), (1.0, 0.0))]
    x = np.array([[1.06, 0.08]])  # beyond the end x = 1: distance 0.1 to (1, 0)
    (rec,) = detect(x, [0.12], s)
    check_record_format(rec)
    assert rec[0] == 1 and rec[1] == [0, 0]
    assert rec[2][0] == pytest.approx(0.1 - 0.12, abs=1e-14)
    np.testing.assert_allclose(rec[3], [0.6, 0.8], atol=1e-14)
    # Beyond the end and out of reach of the endpoint: no contact, although
    # the infinite line would be touched.
    assert detect(np.array([[1.2, 0.05]]), [0.12], s) == []


@pytest.mark.parametrize("angle_deg", [10.0, 30.0, 45.0, 60.0, 80.0])
@pytest.mark.parametrize("corner", [0, 1, 2, 3])
def test_grain_outside_convex_lifter_corner_gets_one_vertex_contact_on_lower_segment(
        corner, angle_deg):
    s = square_box(1.0)
    verts = [np.array(v) for v in [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]]
    # Outward quadrant of each corner: from the direction of one side to the
    # other.
    base = {0: 180.0, 1: 270.0, 2: 0.0, 3: 90.0}[corner]
    th = math.radians(base + angle_deg)
    dist, rad = 0.09, 0.1
    x = verts[corner] + dist * np.array([math.cos(th), math.sin(th)])
    c = detect(x[None, :], [rad], s)
    assert len(c) == 1, c
    rec = c[0]
    check_record_format(rec)
    # The two segments meeting at corner k are k-1 and k (mod 4).
    assert rec[0] == 1 and rec[1] == [0, min(corner, (corner - 1) % 4)]
    assert rec[2][0] == pytest.approx(dist - rad, abs=1e-14)
    np.testing.assert_allclose(rec[3], (x - verts[corner]) / dist, atol=1e-13)


def test_grain_on_lifter_top_near_corner_gets_one_face_contact():
    s = square_box(1.0)
    # Above the top face, 0.04 from the right side: the corner (1, 1) is
    # within reach too, but it lies inside the face contact.
    x = np.array([[0.96, 1.08]])
    c = detect(x, [0.1], s)
    assert len(c) == 1
    assert c[0][1] == [0, 2]
    assert c[0][2][0] == pytest.approx(-0.02, abs=1e-14)
    np.testing.assert_allclose(c[0][3], [0.0, 1.0], atol=1e-14)


@pytest.mark.parametrize("shift", [0.0, 1e-9, -1e-9, 0.02, -0.02, 0.05, -0.05])
@pytest.mark.parametrize("line_deg", [0.0, 30.0, 117.0])
def test_grain_across_collinear_shared_vertex_feels_the_force_of_a_single_segment(
        line_deg, shift):
    th = math.radians(line_deg)
    e = np.array([math.cos(th), math.sin(th)])
    nrm = np.array([-e[1], e[0]])
    vtx = np.array([0.3, -0.2])
    split = [segment(vtx - e, vtx), segment(vtx, vtx + 1.5 * e)]
    whole = [segment(vtx - e, vtx + 1.5 * e)]
    rad = 0.1
    x = (vtx + shift * e + 0.097 * nrm)[None, :]
    v = np.array([[0.3, -0.1]])
    w = np.array([2.0])
    c_split, c_whole = detect(x, [rad], split), detect(x, [rad], whole)
    assert len(c_whole) == 1
    assert len(c_split) == 1, "one contact at a flat joint, not two"
    assert c_split[0][2][0] == pytest.approx(c_whole[0][2][0], abs=1e-12)
    f_s, t_s = mill.solve_contacts(c_split, v, w, np.array([rad]), split, PARAM, STEP)
    f_w, t_w = mill.solve_contacts(c_whole, v, w, np.array([rad]), whole, PARAM, STEP)
    np.testing.assert_allclose(f_s, f_w, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(t_s, t_w, rtol=1e-9, atol=1e-12)


def test_large_grain_on_a_straight_wall_split_into_short_segments_feels_a_single_segment_force():
    """A straight wall made of 10 unit segments (as a meshed box side or
    lifter face), a grain of radius 10 over segment 5 near vertex 6,
    overlapping by 0.06 (0.6 % of r).  Vertex 7 lies inside the grain too
    (it is the closest point of segment 7), but the wall is flat: the force
    must be that of one unsplit segment."""
    split = [segment((float(k), 0.0), (k + 1.0, 0.0)) for k in range(10)]
    whole = [segment((0.0, 0.0), (10.0, 0.0))]
    rad, overlap = 10.0, 0.06
    x = np.array([[5.99, rad - overlap]])
    v, w = np.array([[0.2, -0.1]]), np.array([0.05])
    c_split, c_whole = detect(x, [rad], split), detect(x, [rad], whole)
    f_w, t_w = mill.solve_contacts(c_whole, v, w, np.array([rad]), whole, PARAM, STEP)
    f_s, t_s = mill.solve_contacts(c_split, v, w, np.array([rad]), split, PARAM, STEP)
    assert [rec[1] for rec in c_split] == [[0, 5]]
    np.testing.assert_allclose(f_s, f_w, rtol=1e-9)
    np.testing.assert_allclose(t_s, t_w, rtol=1e-9)


@pytest.mark.parametrize("turn_deg", [0.0, 25.0, 200.0])
def test_grain_in_concave_right_angle_corner_gets_one_contact_on_each_wall(turn_deg):
    turn = math.radians(turn_deg)
    o = np.array([0.5, 0.5])
    floor = mill.rotate_points(np.array([[0.0, 0.0], [1.0, 0.0]]), turn) + o
    wall = mill.rotate_points(np.array([[0.0, 1.0], [0.0, 0.0]]), turn) + o
    s = [[[floor[0], floor[1]], [0.0, 0.0]], [[wall[0], wall[1]], [0.0, 0.0]]]
    x = mill.rotate_points(np.array([[0.08, 0.07]]), turn) + o
    c = detect(x, [0.1], s)
    assert sorted(rec[1][1] for rec in c) == [0, 1]
    by_seg = {rec[1][1]: rec for rec in c}
    assert by_seg[0][2][0] == pytest.approx(0.07 - 0.1, abs=1e-13)
    assert by_seg[1][2][0] == pytest.approx(0.08 - 0.1, abs=1e-13)
    np.testing.assert_allclose(by_seg[0][3], mill.rotate_points(np.array([0.0, 1.0]), turn),
                               atol=1e-13)
    np.testing.assert_allclose(by_seg[1][3], mill.rotate_points(np.array([1.0, 0.0]), turn),
                               atol=1e-13)


@pytest.mark.parametrize("offset", [0.0, 0.01, -0.05, 0.1, -0.15])
@pytest.mark.parametrize("overlap", [1e-4, 1e-3, 5e-3])
def test_grain_at_fine_polygon_drum_vertex_feels_single_straight_wall_force(offset, overlap):
    """200-gon drum of radius 1: a grain (radius 0.05, 1.6 segment lengths)
    at the wall near vertex 37, at ``offset`` segment-halves from it,
    overlapping the deepest face by ``overlap``; it overlaps both faces at
    the vertex.  Its force must be that of one straight wall (the line of
    the deepest face) at that overlap, not twice it."""
    nside, rad = 200, 0.05
    s = polygon_drum(1.0, nside, 0.1)
    ends, _ = mill.segment_arrays(s)
    half = np.pi / nside
    th = 0.1 + 2 * np.pi * 37 / nside + offset * half
    u = np.array([math.cos(th), math.sin(th)])
    # Place the grain at the radial distance where its deepest overlap is
    # ``overlap``: bisection on the brute-force distance to the polygon.
    lo, hi = 0.5, 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if point_segment_vec((mid * u)[None, :], ends).min() > rad - overlap:
            lo = mid
        else:
            hi = mid
    x = (0.5 * (lo + hi) * u)[None, :]
    dist = point_segment_vec(x, ends)[0]
    assert (dist < rad).sum() == 2  # both faces at the vertex are overlapped
    c = detect(x, [rad], s)
    assert len(c) == 1, [rec[1] for rec in c]
    assert c[0][2][0] == pytest.approx(dist.min() - rad, abs=1e-12)
    f, t = mill.solve_contacts(c, np.zeros((1, 2)), np.zeros(1), np.array([rad]), s,
                               PARAM, STEP)
    # The kept face is a deepest one (at the bisector, offset 0, both are).
    k = c[0][1][1]
    assert dist[k] <= dist.min() + 1e-12
    a, b = ends[k]
    e = (b - a) / np.hypot(*(b - a))
    straight = [segment(a - 0.5 * e, b + 0.5 * e)]
    cs = detect(x, [rad], straight)
    fs, _ = mill.solve_contacts(cs, np.zeros((1, 2)), np.zeros(1), np.array([rad]),
                                straight, PARAM, STEP)
    assert np.hypot(*fs[0]) == pytest.approx(PARAM[0][0] * overlap ** 1.5, rel=1e-6)
    # The same face line, so the same dn and normal up to the round-off of
    # positions of order 1 (~1e-15 on overlaps >= 1e-4: <= 1.5e-11 on the
    # force).  A doubled force, or the vertex's normal (pi/200 = 1.6 % off
    # at the bisector), would not pass.
    assert np.hypot(*f[0]) == pytest.approx(np.hypot(*fs[0]), rel=1e-9)
    np.testing.assert_allclose(f, fs, rtol=1e-9, atol=1e-9 * np.hypot(*fs[0]))


@FEW
@given(seed=st.integers(0, 2 ** 32 - 1), n=st.integers(1, 60), ratio=st.floats(1.0, 5.0),
       max_overlap=st.floats(1e-3, 0.05))
def test_grains_inside_fine_polygon_drum_get_exactly_one_wall_contact_at_the_closest_face(
        seed, n, ratio, max_overlap):
    """200-gon drum of radius 1 (segments 0.0314 long), grains of radius
    0.05 to 0.25 (1.6 to 8 segment lengths), overlapping the wall by 0.1 % to
    5 % of their radius (the overlaps of a stiff to soft DEM contact): each
    grain presses on one smooth-ish wall, so it must get one wall contact,
    as deep as its deepest face and along that face's normal."""
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0, 1)
    s = polygon_drum(1.0, 200, phase)
    ends, _ = mill.segment_arrays(s)
    r = 0.05 * rng.uniform(1, ratio, n)
    overlap = rng.uniform(1e-3, max_overlap, n) * r
    th = rng.uniform(0, 2 * np.pi, n)
    # Radial position at which the nearest face (the one whose mid-angle is
    # closest to th) is overlapped by ``overlap``.
    mid_angles = phase + 2 * np.pi * (np.arange(200) + 0.5) / 200
    closest_face = np.cos(th[:, None] - mid_angles[None, :]).max(axis=1)
    rho = (np.cos(np.pi / 200) - r + overlap) / closest_face
    x = rho[:, None] * np.stack([np.cos(th), np.sin(th)], axis=1)
    np.testing.assert_allclose(point_segment_vec(x, ends).min(axis=1), r - overlap,
                               atol=1e-12)
    c = detect(x, r, s)
    walls = wall_records(c)
    per_grain = np.bincount([rec[1][0] for rec in walls], minlength=n)
    assert per_grain.tolist() == [1] * n, f"wall contacts per grain: {per_grain.tolist()}"
    dist = point_segment_vec(x, ends)
    for rec in walls:
        g, k = rec[1]
        assert rec[2][0] == pytest.approx(dist[g].min() - r[g], abs=1e-12)
        _, closest = point_segment(x[g], *ends[k])
        np.testing.assert_allclose(rec[3], (x[g] - closest) / np.hypot(*(x[g] - closest)),
                                   atol=1e-9)


def test_large_grain_spanning_several_drum_segments_feels_a_single_wall_force():
    """Minimal case: 200-gon of radius 1, a grain of radius 0.25 (8 segment
    lengths) on the bisector of segment 0, overlapping it by 0.005 (2 % of
    r).  The disk also holds vertices 199 and 2, the nearest points of
    segments 198 and 2: these are not corners the grain sits on, and
    counting them adds spurious contacts at 1.8 * 2 degrees off."""
    s = polygon_drum(1.0, 200)
    ends, _ = mill.segment_arrays(s)
    rad, overlap = 0.25, 0.005
    th = np.pi / 200
    x = ((np.cos(th) - rad + overlap) * np.array([np.cos(th), np.sin(th)]))[None, :]
    assert point_segment_vec(x, ends).min() == pytest.approx(rad - overlap, abs=1e-12)
    c = detect(x, [rad], s)
    f, _ = mill.solve_contacts(c, np.zeros((1, 2)), np.zeros(1), np.array([rad]), s,
                               PARAM, STEP)
    assert [rec[1] for rec in c] == [[0, 0]]
    # The overlap is placed to 1e-12 (above): the Hertz force to
    # 1.5e-12/0.005 = 3e-10.
    assert np.hypot(*f[0]) == pytest.approx(PARAM[0][0] * overlap ** 1.5, rel=1e-9)


# ----------------------------------------------------------------- 3. history ---

def test_detect_contacts_keeps_dt_of_persisting_contacts_and_starts_new_ones_at_zero():
    s = [segment((-5.0, 0.0), (5.0, 0.0))]
    r = np.array([0.1, 0.1, 0.1, 0.1])
    x = np.array([[0.0, 0.09], [0.19, 0.09], [2.0, 0.5], [2.19, 0.5]])
    c0 = detect(x, r, s)
    assert {(rec[0], *rec[1]) for rec in c0} == {(0, 0, 1), (1, 0, 0), (1, 1, 0), (0, 2, 3)}
    old_dt = {}
    for q, rec in enumerate(c0):
        rec[2][1] = 1e-6 * (q + 1)
        old_dt[(rec[0], *rec[1])] = rec[2][1]
    # Next step: grains 2, 3 drop onto the wall (new contacts), 0, 1 stay.
    x1 = x.copy()
    x1[2:, 1] = 0.095
    c1 = detect(x1, r, s, cold=c0)
    for rec in c1:
        key = (rec[0], *rec[1])
        assert rec[2][1] == old_dt.get(key, 0.0), key
        np.testing.assert_array_equal(rec[4], [0.0, 0.0])
    new = {(rec[0], *rec[1]) for rec in c1} - set(old_dt)
    assert new == {(1, 2, 0), (1, 3, 0)}


def test_detect_contacts_resets_force_and_updates_dn_and_normal_of_persisting_contacts():
    x = np.array([[0.0, 0.0], [0.19, 0.0]])
    r = np.array([0.1, 0.1])
    c0 = detect(x, r, [])
    mill.solve_contacts(c0, np.array([[0.1, 0.2], [0.0, 0.0]]), np.zeros(2), r, [], PARAM, STEP)
    assert np.hypot(*c0[0][4]) > 0 and c0[0][2][1] != 0
    x1 = np.array([[0.0, 0.0], [0.18, 0.01]])
    (rec,) = detect(x1, r, [], cold=c0)
    assert rec[2][1] == c0[0][2][1]
    assert rec[2][0] == pytest.approx(math.hypot(0.18, 0.01) - 0.2, abs=1e-15)
    np.testing.assert_allclose(rec[3], -np.array([0.18, 0.01]) / math.hypot(0.18, 0.01),
                               atol=1e-15)
    np.testing.assert_array_equal(rec[4], [0.0, 0.0])


def test_contact_that_breaks_and_reforms_restarts_at_zero_dt():
    x = np.array([[0.0, 0.0], [0.19, 0.0]])
    r = np.array([0.1, 0.1])
    c0 = detect(x, r, [])
    c0[0][2][1] = 3e-5
    apart = detect(np.array([[0.0, 0.0], [0.25, 0.0]]), r, [], cold=c0)
    assert apart == []
    (again,) = detect(x, r, [], cold=apart)
    assert again[2][1] == 0.0


def test_history_tells_grain_contacts_from_wall_contacts_with_the_same_indices():
    # Grain 0 touches grain 1 (kind 0, [0, 1]) and segment 1 (kind 1, [0, 1]).
    s = [segment((5.0, 5.0), (6.0, 5.0)), segment((-1.0, 0.0), (1.0, 0.0))]
    x = np.array([[0.0, 0.09], [0.0, 0.28]])
    r = np.array([0.1, 0.1])
    c0 = detect(x, r, s)
    assert {(rec[0], *rec[1]) for rec in c0} == {(0, 0, 1), (1, 0, 1)}
    for rec in c0:
        rec[2][1] = 1e-6 if rec[0] == 0 else 7e-6
    c1 = detect(x, r, s, cold=c0)
    assert {(rec[0], *rec[1]): rec[2][1] for rec in c1} == {(0, 0, 1): 1e-6, (1, 0, 1): 7e-6}


@pytest.mark.parametrize("angle_deg", [30.0, -30.0])
def test_rigid_rotation_of_touching_pair_keeps_dt_and_rotates_normal(angle_deg):
    x = np.array([[0.2, 0.3], [0.47, 0.41]])
    r = np.array([0.12, 0.18])
    (rec0,) = detect(x, r, [])
    rec0[2][1] = -4.2e-5
    mid = 0.5 * (x[0] + x[1])
    ang = math.radians(angle_deg)
    x1 = mill.rotate_points(x - mid, ang) + mid
    (rec1,) = detect(x1, r, [], cold=[rec0])
    assert rec1[2][1] == -4.2e-5
    assert rec1[2][0] == pytest.approx(rec0[2][0], abs=1e-14)
    np.testing.assert_allclose(rec1[3], mill.rotate_points(rec0[3], ang), atol=1e-14)
    # The angle between the two normals is the rotation angle.
    cross = rec0[3][0] * rec1[3][1] - rec0[3][1] * rec1[3][0]
    assert math.atan2(cross, rec0[3] @ rec1[3]) == pytest.approx(ang, abs=1e-12)


def test_detect_contacts_fills_the_callers_list_in_place():
    c = [["stale"], ["records"]]
    same = c
    x = np.array([[0.0, 0.0], [0.19, 0.0], [5.0, 5.0]])
    mill.detect_contacts(c, [], x, np.full(3, 0.1), [segment((-1, -0.05), (1, -0.05))])
    assert c is same
    assert {(rec[0], *rec[1]) for rec in c} == {(0, 0, 1), (1, 0, 0), (1, 1, 0)}
    mill.detect_contacts(c, list(c), np.array([[9.0, 9.0]]), np.array([0.1]), [])
    assert c is same and c == []


# ------------------------------------------------------------ 4. contact law ---

def record(dn, dt0=0.0, normal=(0.6, 0.8), kind=0, pair=(0, 1)):
    return [kind, list(pair), [float(dn), float(dt0)], np.array(normal, dtype=float),
            np.zeros(2)]


def velocity(u_n, u_t, normal=(0.6, 0.8)):
    n = np.array(normal)
    return u_n * n + u_t * tangent(n)


@pytest.mark.parametrize("u_n", [-0.05, -0.01, 0.0, 0.01])
def test_normal_force_is_hertz_spring_minus_normal_damping(u_n):
    kn, gn = PARAM[0]
    rec = record(-1e-3)
    fn, ft = mill.contact_solve(rec, velocity(u_n, 0.0), PARAM, STEP)
    assert fn == pytest.approx(kn * 1e-3 ** 1.5 - gn * u_n, rel=1e-12)
    assert abs(ft) < 1e-12  # no tangential motion (up to rounding of dv)


def test_separating_contact_with_large_normal_velocity_gets_zero_not_negative_normal_force():
    rec = record(-1e-3, dt0=2e-6)
    fn, ft = mill.contact_solve(rec, velocity(10.0, 0.3), PARAM, STEP)
    assert fn == 0.0
    assert ft == 0.0  # Coulomb cap mu*fn = 0
    np.testing.assert_array_equal(rec[4], [0.0, 0.0])


def test_normal_force_is_zero_for_a_record_with_a_positive_gap_even_when_approaching():
    """The brief: fn = 0 when delta_n > 0, whatever u_n.  A dashpot pulling
    or pushing across an open gap is not a contact force."""
    rec = record(+1e-4)
    fn, ft = mill.contact_solve(rec, velocity(-1.0, 0.0), PARAM, STEP)
    assert fn == 0.0
    c = [record(+1e-4)]
    f, t = mill.solve_contacts(c, np.array([[-0.6, -0.8], [0.0, 0.0]]), np.zeros(2),
                               np.array([0.1, 0.1]), [], PARAM, STEP)
    np.testing.assert_array_equal(f, np.zeros((2, 2)))


@pytest.mark.parametrize("dt0,u_t", [(1e-5, 1e-3), (-2e-5, 3e-3), (0.0, -2e-3), (4e-6, 0.0)])
def test_tangential_spring_below_cap_updates_displacement(dt0, u_t):
    kn, gn = PARAM[0]
    kt, gt, mu = PARAM[1]
    rec = record(-1e-3, dt0)
    fn, ft = mill.contact_solve(rec, velocity(-0.01, u_t), PARAM, STEP)
    want = -kt * (dt0 + u_t * STEP) - gt * u_t
    assert abs(want) < mu * fn  # the case is below the cap
    assert ft == pytest.approx(want, rel=1e-12, abs=1e-15)
    assert rec[2][1] == pytest.approx(dt0 + u_t * STEP, rel=1e-12, abs=1e-18)


@pytest.mark.parametrize("dt0,u_t", [(1e-3, 1e-3), (-1e-3, 1e-3), (0.0, -2.0), (2e-4, 0.5)])
def test_tangential_force_above_cap_is_coulomb_with_uncapped_sign_and_reset_displacement(dt0,
                                                                                        u_t):
    kt, gt, mu = PARAM[1]
    rec = record(-1e-3, dt0)
    fn, ft = mill.contact_solve(rec, velocity(-0.01, u_t), PARAM, STEP)
    uncapped = -kt * (dt0 + u_t * STEP) - gt * u_t
    assert abs(uncapped) > mu * fn  # the case is above the cap
    assert abs(ft) == pytest.approx(mu * fn, rel=1e-12)
    assert np.sign(ft) == np.sign(uncapped)
    assert rec[2][1] == pytest.approx(-(ft + gt * u_t) / kt, rel=1e-12)


@pytest.mark.parametrize("u_t", [1e-3, -1e-3, 2.0, -2.0])
def test_zero_kt_gives_capped_viscous_friction_and_no_displacement(u_t):
    param = [PARAM[0], [0.0, 5.0, 0.4]]
    rec = record(-1e-3, dt0=0.0)
    fn, ft = mill.contact_solve(rec, velocity(-0.01, u_t), param, STEP)
    want = -5.0 * u_t
    if abs(want) > 0.4 * fn:
        want = math.copysign(0.4 * fn, want)
    assert ft == pytest.approx(want, rel=1e-12)
    assert rec[2][1] == 0.0


@pytest.mark.parametrize("dt0,u_t", [(1e-5, 1e-3), (0.0, -3.0)])
def test_zero_friction_coefficient_gives_no_tangential_force(dt0, u_t):
    param = [PARAM[0], [2e4, 5.0, 0.0]]
    rec = record(-1e-3, dt0)
    fn, ft = mill.contact_solve(rec, velocity(-0.01, u_t), param, STEP)
    assert fn > 0 and ft == 0.0
    np.testing.assert_allclose(rec[4], fn * rec[3], rtol=1e-15)


@pytest.mark.parametrize("normal", [(1.0, 0.0), (0.0, -1.0), (0.6, 0.8), (-0.28, 0.96)])
def test_record_force_is_fn_normal_plus_ft_tangent(normal):
    rec = record(-2e-3, 1e-5, normal=normal)
    fn, ft = mill.contact_solve(rec, velocity(-0.02, 4e-3, normal), PARAM, STEP)
    n = np.array(normal)
    assert isinstance(rec[4], np.ndarray) and rec[4].shape == (2,)
    np.testing.assert_allclose(rec[4], fn * n + ft * np.array([-n[1], n[0]]), rtol=1e-14,
                               atol=1e-15)
    assert ft != 0.0 and fn > 0.0


def random_contact_set(rng, n, nseg, q):
    r = rng.uniform(0.05, 0.25, n)
    v = rng.normal(0, 0.5, (n, 2))
    w = rng.normal(0, 5.0, n)
    s = [segment(rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2), rng.normal(0, 0.5, 2))
         for _ in range(nseg)]
    c = []
    for _ in range(q):
        kind = int(rng.integers(2)) if nseg else 0
        if kind == 0:
            i, j = sorted(rng.choice(n, 2, replace=False).tolist())
        else:
            i, j = int(rng.integers(n)), int(rng.integers(nseg))
        th = rng.uniform(0, 2 * np.pi)
        c.append([kind, [i, j], [float(-rng.uniform(0, 5e-3)), float(rng.normal(0, 1e-4))],
                  np.array([math.cos(th), math.sin(th)]), np.zeros(2)])
    return r, v, w, s, c


def relative_velocity_reference(rec, v, w, r, s):
    """dv of the contact points, both at the middle of the overlap: lever
    arms r + dn/2 (mill's conventions)."""
    kind, (i, j), (dn, _), n, _ = rec
    t = tangent(n)
    if kind == 0:
        return v[i] - v[j] - ((r[i] + dn / 2) * w[i] + (r[j] + dn / 2) * w[j]) * t
    return v[i] - np.asarray(s[j][1], float) - (r[i] + dn / 2) * w[i] * t


@pytest.mark.parametrize("seed", range(4))
def test_contact_solve_and_solve_contacts_agree_on_random_contacts(seed):
    rng = np.random.default_rng(seed)
    n, nseg = 12, 4
    r, v, w, s, c = random_contact_set(rng, n, nseg, 40)
    one = copy.deepcopy(c)
    fns, fts = [], []
    for rec in one:
        fn, ft = mill.contact_solve(rec, relative_velocity_reference(rec, v, w, r, s), PARAM,
                                    STEP)
        fns.append(fn)
        fts.append(ft)
    capped = np.abs(fts) >= 0.4 * np.array(fns) * (1 - 1e-12)
    assert capped.any() and not capped.all(), "the set should mix both friction regimes"
    many = copy.deepcopy(c)
    f, t = mill.solve_contacts(many, v, w, r, s, PARAM, STEP)
    for a, b in zip(one, many):
        np.testing.assert_allclose(b[4], a[4], rtol=1e-12, atol=1e-12)
        assert b[2][1] == pytest.approx(a[2][1], rel=1e-12, abs=1e-18)
    # Sums over the grains, by hand.
    f_ref, t_ref = np.zeros((n, 2)), np.zeros(n)
    for rec, ft in zip(one, fts):
        kind, (i, j), (dn, _), _, force = rec
        f_ref[i] += force
        t_ref[i] -= (r[i] + dn / 2) * ft
        if kind == 0:
            f_ref[j] -= force
            t_ref[j] -= (r[j] + dn / 2) * ft
    np.testing.assert_allclose(f, f_ref, rtol=1e-12, atol=1e-12 * np.abs(f_ref).max())
    np.testing.assert_allclose(np.reshape(t, -1), t_ref, rtol=1e-12,
                               atol=1e-12 * np.abs(t_ref).max())


# --------------------------------------------------------- 5. solve_contacts ---

@pytest.mark.parametrize("seed", range(3))
def test_grain_grain_contact_forces_obey_newtons_third_law(seed):
    rng = np.random.default_rng(seed)
    n = 150
    x, r = random_disks(rng, n, 0.05, 5.0, 2.5)
    c = detect(x, r, [])
    assert len(c) > 50
    v, w = rng.normal(0, 0.3, (n, 2)), rng.normal(0, 3, n)
    f, t = mill.solve_contacts(copy.deepcopy(c), v, w, r, [], PARAM, STEP)
    # The brief passes omega as an n x 1 array: same result.
    f1, t1 = mill.solve_contacts(c, v, w.reshape(-1, 1), r, [], PARAM, STEP)
    np.testing.assert_array_equal(f1, f)
    np.testing.assert_array_equal(np.reshape(t1, -1), np.reshape(t, -1))
    assert f.shape == (n, 2) and np.reshape(t, -1).shape == (n,)
    scale = max(np.hypot(*rec[4]) for rec in c)
    np.testing.assert_allclose(f.sum(axis=0), [0.0, 0.0], atol=1e-12 * scale * len(c))
    # Every contact: torques -(r_i + dn/2) ft and -(r_j + dn/2) ft (lever arms
    # to the middle of the overlap), ft read from the record.
    t_ref = np.zeros(n)
    for rec in c:
        i, j = rec[1]
        dn = rec[2][0]
        ft = rec[4] @ tangent(rec[3])
        t_ref[i] -= (r[i] + dn / 2) * ft
        t_ref[j] -= (r[j] + dn / 2) * ft
    np.testing.assert_allclose(np.reshape(t, -1), t_ref, rtol=1e-10,
                               atol=1e-12 * np.abs(t_ref).max())


@pytest.mark.parametrize("w_i,w_j", [(3.0, 0.0), (0.0, 3.0), (-2.0, 1.0), (1.0, -0.5)])
def test_spin_enters_relative_velocity_with_documented_lever_arms(w_i, w_j):
    """Two touching grains at rest, spins only, viscous friction only:
    u_t = -((r_i + dn/2) w_i + (r_j + dn/2) w_j), the lever arms reaching the
    middle of the overlap, and ft = -gt u_t."""
    gt = 5.0
    param = [[1e5, 0.0], [0.0, gt, 1e6]]
    x = np.array([[0.0, 0.0], [0.0, 0.299]])  # normal from j to i: (0, -1)
    r = np.array([0.1, 0.2])
    c = detect(x, r, [])
    np.testing.assert_allclose(c[0][3], [0.0, -1.0])
    f, t = mill.solve_contacts(c, np.zeros((2, 2)), np.array([w_i, w_j]), r, [], param, STEP)
    half_gap = c[0][2][0] / 2  # -0.0005
    arm = r + half_gap
    u_t = -(arm[0] * w_i + arm[1] * w_j)
    ft = c[0][4] @ tangent(c[0][3])
    assert ft == pytest.approx(-gt * u_t, abs=1e-12)
    t_vec = tangent(c[0][3])  # (1, 0)
    fn = PARAM[0][0] * 0.001 ** 1.5
    np.testing.assert_allclose(f[0], fn * c[0][3] - gt * u_t * t_vec, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(f[1], -f[0], rtol=1e-15)
    np.testing.assert_allclose(np.reshape(t, -1), [-arm[0] * ft, -arm[1] * ft], atol=1e-12)


@pytest.mark.parametrize("w_i,w_j", [(3.0, 0.0), (-2.0, 1.0)])
def test_lammps_lever_arms_take_the_slip_at_the_surfaces_and_wall_torques_at_the_radius(
        w_i, w_j):
    """lever_arm "radius": u_t = -(r_i w_i + r_j w_j) for two grains, the
    torques of the pair still -(r + dn/2) ft (equal and opposite moments
    about the contact point); a grain on a floor, u_t = -r w and torque
    -r ft (LAMMPS' fix wall/gran)."""
    gt = 5.0
    law = mill.ContactLaw.from_param([[1e5, 0.0], [0.0, gt, 1e6]], lever_arm="radius")
    x = np.array([[0.0, 0.0], [0.0, 0.299]])
    r = np.array([0.1, 0.2])
    c = detect(x, r, [])
    f, t = mill.solve_contacts(c, np.zeros((2, 2)), np.array([w_i, w_j]), r, [], law, STEP)
    u_t = -(r[0] * w_i + r[1] * w_j)
    ft = c[0][4] @ tangent(c[0][3])
    assert ft == pytest.approx(-gt * u_t, abs=1e-12)
    arm = r + c[0][2][0] / 2
    np.testing.assert_allclose(np.reshape(t, -1), [-arm[0] * ft, -arm[1] * ft], atol=1e-12)
    s = [segment((-1.0, 0.0), (1.0, 0.0))]
    x, r = np.array([[0.0, 0.099]]), np.array([0.1])
    c = detect(x, r, s)
    f, t = mill.solve_contacts(c, np.zeros((1, 2)), np.array([4.0]), r, s, law, STEP)
    assert f[0, 0] == pytest.approx(-gt * 0.1 * 4.0, rel=1e-9)
    assert np.reshape(t, -1)[0] == pytest.approx(-0.1 * gt * 0.1 * 4.0, rel=1e-9)


def test_torque_opposes_the_spin_of_a_grain_spinning_on_a_fixed_floor():
    param = [[1e5, 0.0], [0.0, 5.0, 1e6]]
    s = [segment((-1.0, 0.0), (1.0, 0.0))]
    x = np.array([[0.0, 0.099]])
    r = np.array([0.1])
    c = detect(x, r, s)
    f, t = mill.solve_contacts(c, np.zeros((1, 2)), np.array([4.0]), r, s, param, STEP)
    # Spinning CCW, the contact point (the middle of the overlap, lever arm
    # r - overlap/2 = 0.0995) moves along +x at 0.0995 w: friction -x.
    arm = 0.1 - 0.001 / 2
    assert f[0, 0] == pytest.approx(-5.0 * arm * 4.0, rel=1e-9)
    assert np.reshape(t, -1)[0] == pytest.approx(-arm * 5.0 * arm * 4.0, rel=1e-9)


@pytest.mark.parametrize("omega", [2.0, -2.0])
def test_grain_on_moving_segment_is_dragged_along_the_wall_motion(omega):
    s = [segment((-1.0, -1.0), (1.0, -1.0))]  # midpoint (0, -1)
    mill.set_angular_velocity(s, omega)
    wall_v = np.array([omega * 1.0, 0.0])  # omega x (0, -1)
    np.testing.assert_allclose(s[0][1], wall_v)
    r = np.array([0.1])
    x = np.array([[0.3, -1.0 + 0.099]])
    c = detect(x, r, s)
    f, t = mill.solve_contacts(c, np.zeros((1, 2)), np.zeros(1), r, s, PARAM, STEP)
    fn = PARAM[0][0] * 0.001 ** 1.5
    assert f[0, 1] == pytest.approx(fn, rel=1e-9)
    assert np.sign(f[0, 0]) == np.sign(wall_v[0])
    assert abs(f[0, 0]) == pytest.approx(min(PARAM[1][2] * fn, abs(
        PARAM[1][0] * 2.0 * STEP + PARAM[1][1] * 2.0)), rel=1e-9)
    # Dragged at its bottom along the wall: spun the way the wall turns.
    assert np.sign(np.reshape(t, -1)[0]) == np.sign(omega)


# ----------------------------------------------------------------- 6. stress ---

def squeezed_pair(angle=0.0, tangential=False):
    x = mill.rotate_points(np.array([[0.0, 0.0], [0.19, 0.0]]), angle) + [0.4, -0.2]
    r = np.array([0.1, 0.1])
    c = detect(x, r, [])
    v = np.zeros((2, 2))
    if tangential:
        v[0] = mill.rotate_points(np.array([0.0, 0.3]), angle)
    mill.solve_contacts(c, v, np.zeros(2), r, [], PARAM, STEP)
    return x, r, c


@pytest.mark.parametrize("with_r", [False, True])
def test_stress_of_squeezed_pair_is_force_times_branch_over_area_near_and_zero_far(with_r):
    x, r, c = squeezed_pair()
    f = c[0][4]
    fn = PARAM[0][0] * 0.01 ** 1.5
    np.testing.assert_allclose(f, [-fn, 0.0], rtol=1e-12)  # force on i = grain 0, pushed -x
    R = 0.15
    contact = 0.5 * (x[0] + x[1])
    p = np.array([contact + [0.05, 0.1], [10.0, 10.0]])
    sigma = mill.compute_stress_tensor(c, x, p, R, r if with_r else None)
    assert sigma.shape == (2, 2, 2)
    np.testing.assert_allclose(sigma[0], np.outer(f, x[0] - x[1]) / (np.pi * R ** 2),
                               rtol=1e-12)
    np.testing.assert_array_equal(sigma[1], np.zeros((2, 2)))
    assert np.trace(sigma[0]) > 0  # compression positive


@pytest.mark.parametrize("angle", [0.3, 1.0, 2.5])
def test_stress_of_central_force_is_symmetric_and_compressive(angle):
    x, r, c = squeezed_pair(angle)
    sigma = mill.compute_stress_tensor(c, x, [0.5 * (x[0] + x[1])], 0.2, r)[0]
    assert abs(sigma[0, 1] - sigma[1, 0]) <= 1e-12 * np.abs(sigma).max()
    assert np.trace(sigma) > 0
    assert np.linalg.eigvalsh(0.5 * (sigma + sigma.T)).min() > -1e-12 * np.abs(sigma).max()
    # With friction the tensor is not symmetric in general: the test above
    # is not trivially true.
    xt, rt, ct = squeezed_pair(angle, tangential=True)
    st_ = mill.compute_stress_tensor(ct, xt, [0.5 * (xt[0] + xt[1])], 0.2, rt)[0]
    assert abs(st_[0, 1] - st_[1, 0]) > 1e-6 * np.abs(st_).max()


def test_stress_counts_wall_contacts_with_branch_from_contact_point_only_when_r_is_given():
    s = [segment((-1.0, 0.0), (1.0, 0.0))]
    r = np.array([0.1])
    x = np.array([[0.2, 0.098]])
    c = detect(x, r, s)
    mill.solve_contacts(c, np.zeros((1, 2)), np.zeros(1), r, s, PARAM, STEP)
    fn = PARAM[0][0] * 0.002 ** 1.5
    np.testing.assert_allclose(c[0][4], [0.0, fn], rtol=1e-12, atol=1e-12 * fn)
    R = 0.1
    p = np.array([[0.25, 0.05], [0.2, 0.3]])  # contact point (0.2, 0): near, far
    sigma = mill.compute_stress_tensor(c, x, p, R, r)
    want = np.outer([0.0, fn], [0.0, 0.098]) / (np.pi * R ** 2)
    np.testing.assert_allclose(sigma[0], want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    np.testing.assert_array_equal(sigma[1], np.zeros((2, 2)))
    np.testing.assert_array_equal(mill.compute_stress_tensor(c, x, p, R), np.zeros((2, 2, 2)))


def reference_stress(c, x, p, R, ends=None, r=None):
    """Double loop over (grid point, contact)."""
    sigma = np.zeros((len(p), 2, 2))
    for m, pt in enumerate(p):
        for kind, (i, j), _, n, f in c:
            if kind == 0:
                branch = x[i] - x[j]
                if r is None:
                    point = 0.5 * (x[i] + x[j])
                else:  # middle of the two surface points
                    point = 0.5 * ((x[i] - r[i] * n) + (x[j] + r[j] * n))
            else:
                if r is None:
                    continue
                _, point = point_segment(x[i], *ends[j])
                branch = x[i] - point
            if math.hypot(*(point - pt)) < R:
                sigma[m] += np.outer(f, branch)
    return sigma / (np.pi * R * R)


@pytest.mark.parametrize("seed", range(3))
def test_stress_of_random_packing_matches_brute_force_double_loop(seed):
    rng = np.random.default_rng(seed)
    n = 120
    x, r = random_disks(rng, n, 0.04, 5.0, 1.6)
    s = square_box(1.75, origin=(-0.05, -0.05))
    ends, _ = mill.segment_arrays(s)
    c = detect(x, r, s)
    assert sum(rec[0] == 1 for rec in c) > 3 and sum(rec[0] == 0 for rec in c) > 30
    for rec in c:
        rec[2][1] = float(rng.normal(0, 1e-5))
    mill.solve_contacts(c, rng.normal(0, 0.3, (n, 2)), rng.normal(0, 3, n), r, s, PARAM, STEP)
    R = 0.25
    gx = np.arange(0.05, 1.7, 0.2)
    p = np.stack(np.meshgrid(gx, gx, indexing="ij"), -1).reshape(-1, 2) + rng.uniform(
        -0.01, 0.01, 2)
    p = np.concatenate([p, [[1e6, -1e6]]])  # a far grid point: zero stress
    for radii in (None, r):
        got = mill.compute_stress_tensor(c, x, p, R, radii)
        want = reference_stress(c, x, p, R, ends, radii)
        assert np.abs(want).max() > 0
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
        np.testing.assert_array_equal(got[-1], np.zeros((2, 2)))


# --------------------------------------------------------------- 7. segments ---

@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), nseg=st.integers(0, 40),
       omega=st.floats(-50.0, 50.0))
def test_set_angular_velocity_gives_each_segment_omega_cross_its_midpoint(seed, nseg, omega):
    rng = np.random.default_rng(seed)
    s = [segment(rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2), rng.normal(0, 1, 2))
         for _ in range(nseg)]
    before = copy.deepcopy(s)
    mill.set_angular_velocity(s, omega)
    assert len(s) == nseg
    for new, old in zip(s, before):
        np.testing.assert_array_equal(new[0][0], old[0][0])
        np.testing.assert_array_equal(new[0][1], old[0][1])
        mid = 0.5 * (old[0][0] + old[0][1])
        np.testing.assert_allclose(np.asarray(new[1], float), [-omega * mid[1], omega * mid[0]],
                                   rtol=1e-14, atol=1e-14)
        assert len(new[1]) == 2


def test_set_segments_reads_the_four_sides_of_a_square_mesh(tmp_path):
    corners = [(0.0, 0.0), (2.0, 0.0), (2.0, 1.5), (0.0, 1.5)]
    path = tmp_path / "square.msh"
    write_mesh(path, corners, [(0, 1), (1, 2), (2, 3), (3, 0)])
    s = mill.set_segments(str(path))
    assert len(s) == 4
    got = set()
    for rec in s:
        assert isinstance(rec, list) and len(rec) == 2
        (p1, p2), vel = rec
        assert isinstance(p1, np.ndarray) and p1.shape == (2,)
        assert isinstance(p2, np.ndarray) and p2.shape == (2,)
        assert list(vel) == [0.0, 0.0]
        got.add((tuple(p1.tolist()), tuple(p2.tolist())))
    # Each line element keeps the orientation of its gmsh line.
    assert got == {(corners[k], corners[(k + 1) % 4]) for k in range(4)}
    # The segments are usable: a grain on the bottom side touches segment 0.
    (rec,) = detect(np.array([[1.0, 0.09]]), [0.1], s)
    assert rec[1] == [0, 0]


def test_solve_contacts_reads_the_normals_the_records_hold_after_edits_in_place_or_swaps():
    """solve_contacts takes the normals of the records detect_contacts just
    built from the array behind their views, when the records still hold
    those views: an edit in place of a view, a swapped-in array and a
    reordered list must all be read as the records say."""
    rng = np.random.default_rng(3)
    x, r = random_disks(rng, 60, 0.8e-3, 1.5, 0.03)
    s = square_box(0.03)
    v, w = rng.standard_normal((len(x), 2)) * 0.01, rng.standard_normal(len(x))
    param, dt = [[1e8, 1.0], [1e5, 0.5, 0.5]], 1e-6
    c = detect(x, r, s)
    assert len(c) > 3

    def solved(records):  # from fresh arrays, no shared views
        fresh = [[k, list(ij), list(d), np.array(nrm), np.array(f)] for k, ij, d, nrm, f in records]
        return mill.solve_contacts(fresh, v, w, r, s, param, dt)

    turned = np.array([[math.cos(0.1), -math.sin(0.1)], [math.sin(0.1), math.cos(0.1)]])
    edits = {
        "in place": lambda c: c[1][3].__setitem__(slice(None), turned @ c[1][3]),
        "swapped": lambda c: c.__setitem__(2, c[2][:3] + [turned @ c[2][3], c[2][4]]),
        "reordered": lambda c: c.reverse(),
    }
    for name, edit in edits.items():
        c = detect(x, r, s)
        edit(c)
        want = solved(c)
        got = mill.solve_contacts(c, v, w, r, s, param, dt)
        for a, b in zip(got, want):
            np.testing.assert_array_equal(a, b, err_msg=name)

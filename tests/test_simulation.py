"""Simulation's parts and the one contact-array type: the state a
Simulation keeps is its own, the contact sets it hands out agree with the
brief's records, and its neighbour list is rebuilt when, and only when, a
contact could otherwise be missed."""

import numpy as np
import pytest

import mill
from conftest import RHO

PARAM = [[1e7, 0.0], [1e4, 0.0, 0.5]]
DT = 1e-5


def floor(half_width=0.1, y=0.0):
    return [[[np.array([-half_width, y]), np.array([half_width, y])], [0.0, 0.0]]]


def two_grains_on_a_floor():
    x = np.array([[0.0, 0.0009], [0.0019, 0.0009]])  # touching each other and the floor
    return x, np.full(2, 1e-3)


def test_simulation_keeps_its_own_copy_of_the_radii():
    """Changing the caller's radius array afterwards must not desynchronise
    the radii from the masses, inertias and radius sums computed from them."""
    x, r = two_grains_on_a_floor()
    sim = mill.Simulation(x, np.zeros((2, 2)), np.zeros(2), r, RHO, floor(), PARAM, DT)
    mass = sim.mass.copy()
    r[:] = 5e-3
    assert np.all(sim.r == 1e-3)
    np.testing.assert_array_equal(sim.mass, mass)
    sim.step(10)
    assert sim.max_overlap() < 0.2  # with r = 5 mm they would overlap by 80 %


def test_fast_path_contacts_are_the_records_read_back():
    """sim.contact (Contacts) and sim.contacts() (the brief's records) are one
    contact set: reading the records back gives the same arrays."""
    x, r = two_grains_on_a_floor()
    sim = mill.Simulation(x, np.array([[0.1, 0.0], [0.0, 0.0]]), np.zeros(2), r, RHO,
                          floor(), PARAM, DT)
    sim.step(20)
    c = sim.contact
    assert isinstance(c, mill.Contacts)
    assert list(c.kind) == [mill.GRAIN, mill.WALL, mill.WALL]
    back = mill.contact_arrays(sim.contacts())
    for field in mill.Contacts._fields:
        np.testing.assert_array_equal(getattr(back, field), getattr(c, field), err_msg=field)
    assert np.any(c.displacement != 0.0), "sliding contacts carry a tangential displacement"


def test_force_on_the_grains_is_the_sum_of_the_contact_forces():
    """sim.force is the contact forces summed onto the grains (action on i,
    reaction on j for a grain pair), and sim.torque is -(r + dn/2) ft per
    contact (the lever arm reaches the middle of the overlap)."""
    x, r = two_grains_on_a_floor()
    sim = mill.Simulation(x, np.array([[0.1, 0.0], [-0.05, 0.0]]), np.array([3.0, -2.0]), r,
                          RHO, floor(), PARAM, DT)
    sim.step(5)
    c = sim.contact
    expected = np.zeros((2, 2))
    torque = np.zeros(2)
    for kind, a, b, dn, force, normal in zip(c.kind, c.i, c.j, c.dn, c.force, c.normal):
        ft = force @ np.array([-normal[1], normal[0]])
        expected[a] += force
        torque[a] -= (r[a] + dn / 2) * ft
        if kind == mill.GRAIN:
            expected[b] -= force
            torque[b] -= (r[b] + dn / 2) * ft
    np.testing.assert_allclose(sim.force, expected, rtol=1e-12, atol=1e-12 * abs(expected).max())
    np.testing.assert_allclose(sim.torque, torque, rtol=1e-12, atol=1e-12 * abs(torque).max())


def test_neighbour_list_is_rebuilt_once_a_grain_has_moved_half_the_skin():
    """A free grain moving at speed u crosses half the skin after skin/(2u):
    no rebuild before, one right after (two grains approaching each other
    could otherwise close the skin unseen)."""
    x = np.array([[0.0, 0.05], [0.03, 0.05]])
    r = np.full(2, 1e-3)
    u = 1.0
    sim = mill.Simulation(x, np.array([[u, 0.0], [0.0, 0.0]]), np.zeros(2), r, RHO,
                          floor(), PARAM, DT, gravity=(0.0, 0.0), skin=1e-3)
    steps_to_half_skin = round(0.5e-3 / (u * DT))  # 50
    sim.step(steps_to_half_skin - 2)
    assert sim.rebuilds == 1  # the constructor's build
    sim.step(4)
    assert sim.rebuilds == 2


def test_turning_boundary_is_rebuilt_when_the_wall_arc_exceeds_the_skin():
    """Grains at rest in a drum turning its segments: the only motion is the
    wall's, r_drum * omega * t, so the list is rebuilt after skin/(R omega)."""
    sides = 64
    angle = np.linspace(0.0, 2 * np.pi, sides + 1)
    pts = 0.05 * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    segments = [[[pts[k].copy(), pts[k + 1].copy()], [0.0, 0.0]] for k in range(sides)]
    x, r = np.array([[0.0, 0.0]]), np.array([1e-3])
    omega, skin = 2.0, 1e-3
    sim = mill.Simulation(x, np.zeros((1, 2)), np.zeros(1), r, RHO, segments, PARAM, DT,
                          gravity=(0.0, 0.0), omega_wall=omega, rotate_boundary=True, skin=skin)
    steps = round(skin / (sim.boundary.radius * omega * DT))  # 1000
    sim.step(steps - 2)
    assert sim.rebuilds == 1
    sim.step(4)
    assert sim.rebuilds == 2
    np.testing.assert_allclose(sim.ends, mill.rotate_points(sim.boundary.ends0,
                                                            omega * sim.view().time),
                               atol=1e-15)


def test_history_given_as_contacts_or_as_columns_resumes_the_same_run():
    """Simulation(history=...) takes the tangential history as Contacts or as
    its (kind, i, j, dt) columns: both resume the same trajectory."""
    x, r = two_grains_on_a_floor()
    v0 = np.array([[0.1, 0.0], [0.0, 0.0]])
    first = mill.Simulation(x, v0, np.zeros(2), r, RHO, floor(), PARAM, DT)
    first.step(30)
    resumed = []
    for history in (first.contact, first.history()):
        sim = mill.Simulation(first.x, first.v, first.w, r, RHO, floor(), PARAM, DT,
                              time=first.time, history=history,
                              forces=(first.force, first.torque))
        sim.step(30)
        resumed.append(sim.x.copy())
    first.step(30)
    np.testing.assert_array_equal(resumed[0], resumed[1])
    np.testing.assert_array_equal(resumed[0], first.x)


@pytest.mark.parametrize("omega_shape", [(2,), (2, 1)])
def test_step_lists_and_the_fast_path_agree_with_omega_of_either_shape(omega_shape):
    """solve_contacts returns torques in omega's shape; the list loop's spin
    update must stay (n,), so the two paths still agree."""
    x, r = two_grains_on_a_floor()
    w = np.array([1.0, -1.0])
    sim = mill.Simulation(x, np.zeros((2, 2)), w, r, RHO, floor(), PARAM, DT)
    c = []
    mill.detect_contacts(c, [], x, r, floor())
    f, t = mill.solve_contacts(c, np.zeros((2, 2)), w.reshape(omega_shape), r, floor(), PARAM,
                               DT)
    assert t.shape == omega_shape
    np.testing.assert_allclose(t.reshape(-1), sim.torque, rtol=1e-12)


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_a_copied_simulation_steps_exactly_as_the_original(how):
    """Simulation keeps v, w and the walls' velocities as views of one table;
    a copy must link its own views, not step stale ones (a copy that lost the
    link drifts with velocities its kicks never change)."""
    import copy
    import pickle
    x, r = two_grains_on_a_floor()
    v0 = np.array([[0.1, -0.2], [0.0, 0.0]])
    sim = mill.Simulation(x, v0, np.zeros(2), r, RHO, floor(), PARAM, DT,
                          omega_wall=3.0, rotate_boundary=True)
    sim.step(20)
    twin = copy.deepcopy(sim) if how == "deepcopy" else pickle.loads(pickle.dumps(sim))
    sim.step(200)
    twin.step(200)
    assert np.count_nonzero(sim.v) and sim.steps == twin.steps
    for name in ("x", "v", "w", "force", "torque"):
        np.testing.assert_array_equal(getattr(twin, name), getattr(sim, name), err_msg=name)
    assert twin.wall_work == sim.wall_work


def test_default_skin_grows_for_fast_grains_without_changing_the_trajectory():
    """The default skin adapts to how long the neighbour list lasts: a hot
    gas (grains at 3-5 m/s, the list lasting a few steps at 0.6 mean radii)
    grows it towards 2 mean radii and rebuilds less often, and the
    trajectory is the same to the bit as with the fixed 0.6 (the skin only
    chooses candidates; contacts and their history do not depend on it)."""
    from conftest import box_gas, square_box
    x, v, r, length = box_gas(100, 0.3, seed=3, speed=(3.0, 5.0))
    args = (x, v, np.zeros(len(x)), r, RHO, square_box(length), [[1e10, 0.0], [3e6, 0.0, 0.5]],
            2e-6)
    fixed = mill.Simulation(*args, gravity=(0.0, 0.0), skin=0.6 * r.mean())
    adaptive = mill.Simulation(*args, gravity=(0.0, 0.0))
    fixed.step(1500)
    adaptive.step(1500)
    assert fixed.rebuilds > 1500 / mill.SKIN_STEPS  # the fixed list lasts fewer steps
    assert adaptive.skin > 1.2 * r.mean() and adaptive.rebuilds < 0.7 * fixed.rebuilds
    assert adaptive.skin <= mill.SKIN_RADII[1] * r.mean() * (1 + 1e-12)
    np.testing.assert_array_equal(adaptive.x, fixed.x)
    np.testing.assert_array_equal(adaptive.w, fixed.w)
    assert np.count_nonzero(fixed.history()[3])  # frictional contacts were carried


def test_default_skin_shrinks_back_when_the_grains_slow_down():
    """A list that lasts more than 4 * SKIN_STEPS steps shrinks the skin back
    to 0.6 mean radii (fewer candidates per step)."""
    x, r = two_grains_on_a_floor()
    sim = mill.Simulation(x, np.array([[1e-3, 0.0], [0.0, 0.0]]), np.zeros(2), r, RHO,
                          floor(), PARAM, DT, gravity=(0.0, 0.0))
    sim.skin = mill.SKIN_RADII[1] * r.mean()  # as if grown
    sim._build_neighbours()  # a build right after the last: would grow it
    grown = sim.skin
    sim.neighbours.step_built = sim.steps - 10 * mill.SKIN_STEPS
    sim._build_neighbours()
    assert sim.skin == pytest.approx(grown / 1.25)
    for _ in range(10):
        sim.neighbours.step_built = sim.steps - 10 * mill.SKIN_STEPS
        sim._build_neighbours()
    assert sim.skin == pytest.approx(mill.SKIN_RADII[0] * r.mean())

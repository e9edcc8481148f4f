"""Contacts between grains conserve angular momentum: the force on grain i
and its opposite on grain j act at one point, the middle of the overlap, so
no contact makes a torque of its own (mill.py's conventions, "Contact
point").  Velocity Verlet then keeps L = sum(m x cross v + I w) to
round-off: a kick changes it by h sum(x_i cross f_i + torque_i) = 0, a drift
by dt v cross v = 0."""

import math

import numpy as np
import pytest

import mill
from conftest import RHO

PARAM = [[1e8, 5.0], [3e5, 2.0, 0.5]]  # damped, frictional, with a spring


def angular_momentum(x, v, w, r):
    """L about the origin and a scale for it (the sum of the magnitudes)."""
    m = RHO * math.pi * r ** 2
    orbital = m * (x[:, 0] * v[:, 1] - x[:, 1] * v[:, 0])
    spin = 0.5 * m * r ** 2 * w
    return float(orbital.sum() + spin.sum()), float(np.abs(orbital).sum() + np.abs(spin).sum())


def oblique_pair():
    """Two spinning grains meeting off-centre, away from the origin (so that
    the orbital part is large), sliding and sticking during the contact."""
    x = np.array([[0.03, 0.02], [0.0326, 0.0212]])
    v = np.array([[0.4, 0.1], [-0.3, -0.05]])
    w = np.array([60.0, -25.0])
    r = np.array([1.0e-3, 1.5e-3])
    return x, v, w, r


def spinning_cluster(n=60, seed=3):
    """A cloud of spinning grains flying inward, colliding many times."""
    rng = np.random.default_rng(seed)
    side = int(math.ceil(math.sqrt(n)))
    grid = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:n]
    x = 2.3e-3 * grid + rng.uniform(-1e-4, 1e-4, (n, 2)) + np.array([0.05, -0.02])
    centre = x.mean(axis=0)
    v = -20.0 * (x - centre) + rng.normal(0.0, 0.1, (n, 2))
    w = rng.normal(0.0, 80.0, n)
    r = rng.uniform(0.9e-3, 1.2e-3, n)
    return x, v, w, r


def time_step(r):
    m = RHO * math.pi * float(r.min()) ** 2
    return mill.stable_time_step(PARAM[0][0], PARAM[1][0], 0.5 * m, 1.0)


def test_oblique_frictional_collision_of_spinning_grains_conserves_angular_momentum():
    x, v, w, r = oblique_pair()
    L0, scale = angular_momentum(x, v, w, r)
    sim = mill.Simulation(x, v, w, r, RHO, [], PARAM, time_step(r), gravity=(0.0, 0.0))
    touched, sheared = False, False
    for _ in range(3000):
        sim.step(1)
        if len(sim.contact.kind):
            touched = True
            sheared |= bool(np.any(sim.contact.displacement != 0))
        elif touched:
            break
    assert touched and sheared and not len(sim.contact.kind)
    L, _ = angular_momentum(sim.x, sim.v, sim.w, r)
    assert abs(L - L0) <= 1e-13 * scale, (L - L0) / scale
    # ... where lever arms of r_i and r_j change it by ~1e-4 of its scale


@pytest.mark.parametrize("lever_arm", mill.LEVER_ARMS)
@pytest.mark.parametrize("driver", ["fast path", "list API"])
def test_cluster_of_spinning_frictional_grains_conserves_angular_momentum(driver, lever_arm):
    """Many collisions at once, in free space (no wall, no gravity), through
    Simulation and through the brief's list functions (step_lists), with
    either lever arm: LAMMPS' ("radius") takes the slip at the surfaces but
    the torques of a grain pair at the middle of the overlap, as ours, so
    it keeps angular momentum as well."""
    x, v, w, r = spinning_cluster()
    L0, scale = angular_momentum(x, v, w, r)
    law = mill.ContactLaw.from_param(PARAM, lever_arm=lever_arm)
    sim = mill.Simulation(x, v, w, r, RHO, [], law, time_step(r), gravity=(0.0, 0.0))
    contacts = 0
    for _ in range(300):
        sim.step(1, brief_api=driver == "list API")
        contacts += len(sim.contact.kind)
    assert contacts > 1000  # contact-steps
    L, _ = angular_momentum(sim.x, sim.v, sim.w, r)
    assert abs(L - L0) <= 1e-12 * scale, (L - L0) / scale


def test_contacts_between_grains_make_no_torque_of_their_own():
    """For any state, solve_contacts' forces and torques satisfy
    sum(x_i cross f_i + t_i) = 0 over grain-grain contacts."""
    x, v, w, r = spinning_cluster(seed=5)
    x = 0.45 * (x - x.mean(axis=0))  # squeeze: many overlaps
    c = []
    mill.detect_contacts(c, [], x, r, [])
    assert len(c) > 50
    for rec in c:
        rec[2][1] = 1e-6 * np.sin(rec[1][0])  # stretched springs of both signs
    f, t = mill.solve_contacts(c, v, w, r, [], PARAM, 1e-6)
    moment = float((x[:, 0] * f[:, 1] - x[:, 1] * f[:, 0]).sum() + t.sum())
    size = float(np.abs(t).sum() + np.abs(x[:, 0] * f[:, 1] - x[:, 1] * f[:, 0]).sum())
    assert abs(moment) <= 1e-12 * size

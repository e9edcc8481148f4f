"""mill: a 2D Discrete Element Method simulator of a tumbling mill, in NumPy.

Frictional disks in a drum made of straight segments.  The module gives the
homework's list API (``set_segments``, ``set_angular_velocity``,
``detect_contacts``, ``solve_contacts``, ``contact_solve``,
``compute_stress_tensor``) and, on the same kernels and the same contact law,
a stateful fast path for real runs (``Simulation``).

Units and conventions (the single place where they are written)
---------------------------------------------------------------
* SI units, per metre of depth: a grain is a disk of radius r, mass
  m = rho*pi*r**2 (kg/m), moment of inertia I = m*r**2/2.  Angles in radians,
  angular velocities positive counter-clockwise, 2D cross product
  a x b = a_x b_y - a_y b_x.
* Segment record: ``[[p1, p2], [vx, vy]]`` (p1, p2 arrays of 2 floats).
* Contact record: ``[kind, [i, j], [dn, dt], normal, force]``

  - ``kind`` 0: grain i against grain j, with i < j; ``kind`` 1: grain i
    against segment j.
  - ``dn``: the signed gap, negative when the two overlap (overlap = -dn).
  - ``normal``: unit vector pointing from j (grain j, or the closest point of
    segment j) towards grain i.  Two grains at the same centre get (1, 0).
  - ``dt``: the scalar tangential displacement along t = (-n_y, n_x).  It is
    kept in the contact frame, so a rigid rotation of a touching pair leaves
    it unchanged; it lives as long as the contact and is zero when it breaks.
  - ``force``: the contact force on grain i, fn*n + ft*t (the opposite acts
    on j).
* Contact point: the middle of the overlap, for grain pairs and wall
  contacts alike, reached from grain i by the lever arm (r_i + dn/2) along
  -n and from grain j by (r_j + dn/2) along +n (dn/2 = -overlap/2).  The
  force on i and its opposite on j then act at one point, so the contacts
  between grains conserve angular momentum sum(m x cross v + I w) exactly
  (lever arms of r_i and r_j would add a spurious torque overlap*ft per
  pair).  A wall contact uses the same rule, so one rule serves every
  contact and the mill's motor torque is taken at the point where the spin's
  torque acts.
* Relative velocity ``dv`` of a contact: velocity of grain i's contact point
  minus that of grain j's (or of the segment), with the same lever arms:
  dv = v_i - v_j - ((r_i + dn/2) w_i + (r_j + dn/2) w_j) t, so that a
  contact's power is exactly fn u_n + ft u_t.
  u_n = dv.n (negative when approaching), u_t = dv.t.
  The law's ``lever_arm="radius"`` (``LEVER_ARMS``; LAMMPS' and LIGGGHTS'
  arms, to compare with them) takes the slip at the grains' surfaces,
  dv = v_i - v_j - (r_i w_i + r_j w_j) t, and a wall contact's torque at the
  radius, -r_g ft, while a grain pair's torques stay at the middle of the
  overlap (so a pair still keeps angular momentum); the contact's power
  then differs from fn u_n + ft u_t by ft dn/2 times the spins' part.
* Contact law (``hertz_kelvin_voigt_coulomb``)::

      fn = max(0, kn*overlap**1.5 - gn*u_n)   (0 without overlap)
      dt <- dt + u_t*time_step
      ft = -kt*dt - gt*u_t,  capped at |ft| <= mu*fn,
      when capped: dt = -(ft + gt*u_t)/kt   (kt = 0: no spring, dt = 0;
                                             mu = 0: ft = 0 and dt = 0)

  That reset is the brief's (``slip_reset="brief"``, the default), as in
  LAMMPS' ``linear_history`` and MercuryDPM's sliding friction: the spring
  then pulls with -kt dt = ft + gt u_t = (gt |u_t| - mu fn) along the slip,
  so once gt |u_t| > mu fn (a light contact sliding fast) it points with the
  slip and holds kt dt^2/2 that no work gave it, which it returns when the
  slip stops: the law creates energy.  ``slip_reset="spring"`` caps the
  spring itself, as LIGGGHTS' ``tangential_model_history`` and Yade's
  viscoelastic law do (the spring scaled back to mu fn along the force)::

      when capped: dt = -sign(ft) min(mu fn / kt, |dt|)

  so that the spring alone holds at most the capped force, along it, and no
  reset lengthens it (its energy never rises at a reset); the force is the
  same capped ft.  ``Simulation`` counts the tangential law's energy balance,
  the work of its force on the slip plus the change of its springs' energy
  (``law_energy``, ``tangential_energy_balance``: <= 0 for a passive law),
  summed per scene, so that its energy check tells
  the law's creation from a too-large step's.

  The torque of a contact is -(r_i + dn/2) ft on grain i and
  -(r_j + dn/2) ft on grain j.
* Rolling resistance (``rolling_resistance``; off unless the law's
  ``rolling_friction`` mu_r > 0): the elastic-plastic spring-dashpot model
  (EPSD) of Ai, Chen, Rotter and Ooi (2011, Powder Technology 206, 269-282,
  their model C), in 2D.  The rolling radius R_r = r_i r_j / (r_i + r_j)
  for two grains and r_g for a wall; the rolling velocity

      u_r = R_r (w_i - w_j)        (w_j = the wall's omega for a wall contact)

  drives the tangential law's spring, dashpot and cap, with the "spring"
  reset (the spring itself held at the cap, so no reset creates energy)::

      dr <- dr + u_r*time_step,   fr = -kt*dr - gt*u_r,  |fr| <= mu_r*fn,
      when capped: dr = -sign(fr) min(mu_r fn / kt, |dr|)

  and turns the grains by the couple M = R_r fr on grain i, -M on grain j
  (a wall takes -M).  In angles (theta_r = dr / R_r) that is Ai et al.'s
  spring k_r = kt R_r^2 (the stiffness of Iwashita and Oda, 1998, from the
  tangential one), dashpot C_r = gt R_r^2 and cap M <= mu_r R_r fn; at full
  mobilisation the couple is the cap, their model's with the dashpot off
  there (f = 0).  A couple's power is M (w_i - w_j) = fr u_r, so the
  rolling spring's energy 1/2 kt dr^2 joins the elastic energy and its
  balance joins the law's (``tangential_energy_balance``); LAMMPS' ``rolling
  sds`` is the same spring in force form (k_roll = kt, gamma_roll = gt) but
  resets it as the brief's slip reset does, dr = -(fr + gt u_r)/kt.
  The displacement dr (m) is contact history, kept and carried like dt
  (``Contacts.rolling``); the brief's record has no place for it, so the
  list API refuses a law with rolling resistance.
* Collision events (``CollisionRecorder``; recorded only where a scene asks,
  ``Simulation(collisions=True)``, millRun's --collisions): a contact's event
  runs from its first step in contact to its last, the life of its
  tangential history (so it goes on across neighbour-list builds, along a
  smooth wall from segment to segment, into a resumed run).  Over its steps
  it sums (``EVENT_FIELDS``, J/m per metre of depth as every energy here)

      normal_energy     = -sum 1/2 (fn_prev + fn) u_n dt,
      tangential_energy = -sum 1/2 (ft_prev + ft) u_t dt   (rolling: fr, u_r),
      normal_impulse    =  sum 1/2 (fn_prev + fn) dt,
      archard           =  sum 1/2 (fn_prev + fn) |u_t| dt,

  u the half-step relative velocity (the one that moved the grains), the
  forces those of the step's two ends (the trapezoidal rule, fn_prev = 0 at
  first touch), and impact_energy = 1/2 m* u_n^2 at the first step, m* =
  m_i m_j/(m_i + m_j), m_i against a wall.  Once the contact has ended the
  springs hold nothing, so normal_energy is what the dashpot took and
  tangential_energy what friction took, the spring's energy at the end
  included.  Summed over every contact and step the same terms are the
  contacts' work (``CollisionRecorder.work``): closed events plus open ones
  equal it to round-off (the ledger), and it less the springs' energy is the
  energy balance's dissipated energy but for velocity Verlet's error, which
  the brief's dashpot (a force that jumps at first touch) makes first order
  in dt.  Each wall contact's step also adds to its segment's wear
  (``WEAR_FIELDS``: impacts begun, normal energy, shear work -ft u_t dt,
  Archard's fn |u_t| dt); a face is the segments joined at corners gentler
  than CORNER_MERGE_ANGLE (``boundary_faces``).  A grain-grain impact gives
  each grain half its energy, a wall impact all of it to the grain, per kg
  of the grain for the breakage probability (``grain_impact_energies``).
* Heat (``HeatConduction``; only in a scene with temperatures,
  ``Simulation(thermal=..., temperature=...)``): per metre of depth, as
  the masses, a disk's heat capacity is C = m c (J/K per m, m = rho pi r^2)
  and a contact's conductance G (W/K per m) that of LAMMPS' ``heat radius``,

      Q = G (T_j - T_i) into grain i,  G = 2 k a,  a = sqrt(R* overlap),

  k the harmonic mean 2 k_i k_j/(k_i + k_j) (a wall contact: the grain's k
  unless the wall has its own), read per metre of depth as LAMMPS' 2D reads
  a sphere's contact (a 2D contact between cylinders is a strip, whose
  conductance per length would be another law: this one is chosen to
  compare with LAMMPS).  m c dT/dt = sum Q is stepped explicitly after each
  step's forces, stable while dt sum(G)/(m c) < 1.  A softened stiffness
  inflates conduction: at a given force the overlap goes as kn^(-2/3), so
  a as kn^(-1/3); a run at kn_DEM matches a material of kn with the
  conductivity scaled by (kn_DEM/kn)^(1/3) (``softened_conductivity``).
* Segments of a polygon that share a vertex: a grain touching that vertex
  gets one contact there, not one per segment (see ``_merge_corner_contacts``).
* The same wall contact: a contact is (kind, i, j), so a grain sliding or
  rolling along a polygon would change contact at every vertex.  A wall
  contact of grain g that starts on segment k at the step when a contact of
  g on a segment sharing a vertex with k ends, with normals (this step's and
  the previous step's) closer than ``CORNER_MERGE_ANGLE`` (10 deg), is that
  contact moving on: it keeps its tangential displacement dt, unchanged in
  the contact frame, which turns with the normal.  So the wall's friction
  does not depend on how finely the wall is cut.  A grain that jumps onto
  another face across a sharper corner (a lifter's) starts afresh; one that
  rolls around a corner keeps its contact, whose normal turns smoothly.
* Stress (``compute_stress_tensor``): compression positive,
  sigma = 1/(pi R^2) sum f (x) l over the contacts whose contact point lies
  within R of the grid point, f the force on grain i, l = x_i - x_j for two
  grains and, for a wall, the vector from the segment's closest point (the
  wall's surface, not the contact point above: the branch ends on the wall)
  to grain i.
* Time integration (``Simulation``, ``step_lists``): velocity Verlet, with
  the half-step velocities fed to the damping terms (as LAMMPS' nve/sphere).

Contents, in the order data flows (each section's public functions first)
-------------------------------------------------------------------------
speed idioms      the few NumPy habits the hot path relies on, explained once
geometry          set_segments, set_angular_velocity, segment_arrays,
                  rotate_points, points_inside; segment axes and distances
neighbour search  grain_pairs, wall_pairs: sorted cell binning
contacts          detect_contacts; touching pairs, polygon corners, the
                  tangential history's lookup, records <-> ``Contacts``
contact law       ContactLaw (the law's parameters as one value);
                  hertz_kelvin_voigt_coulomb = hertz_dashpot_normal_force +
                  spring_dashpot_coulomb_tangential_force, and the tangential
                  law's energy balance; contact_solve;
                  Hertz theory (contact time, overlap, restitution) and the
                  calibration of gn, kt and dt from it
forces            solve_contacts; relative velocity, force vectors, sums,
                  the walls' power
integration       step_lists (the list API's loop), then Simulation and its
                  parts: Boundary, NeighbourList, StateMeasures (energies,
                  observables, energy check: both engines'), StepChecks (handed
                  each step's StepForces), ListStepper (the list-API mode),
                  CollisionRecorder (the collision events, where recorded)
scenes            SceneIndex (K scenes in one set of arrays, one being K = 1:
                  the bookkeeping the parts above take), EnergyLedger,
                  SceneView (one scene's state and measures); Ensemble:
                  scenes by key, which leave when done or unstable
stress            compute_stress_tensor, stress_grid
diagnostics       energies, largest overlap
observables       motor torque and power, angles of repose, free-flight and
                  co-rotating fractions, flow regime, the mixing and segregation
                  of two species, block averages; the collision events'
                  spectra, the boundary's faces, the breakage probability
                  (Tavares) and rate
result format     the result folder millRun writes and millAnimate reads (meta,
                  frames, a run's summary, a sweep's table): keys, the Scene
                  and State types, atomic writes, strict reads (ResultError),
                  and the code that fills it (frame_arrays, run_summary,
                  sweep_row, the Froude number)
validation        the checks at the API's edge
"""


import collections
import gc
import itertools
import math
import operator
import os
import zipfile

import numpy as np


__version__ = "0.1.0"  # pyproject.toml reads it from here

__all__ = [
    "set_segments", "set_angular_velocity", "segment_arrays", "InstabilityError",
    "detect_contacts", "solve_contacts", "contact_solve",
    "GRAIN", "WALL", "rotate_points", "boundary_radius", "points_inside", "Boundary",
    "NeighbourList",
    "hertz_kelvin_voigt_coulomb", "hertz_dashpot_normal_force",
    "spring_dashpot_coulomb_tangential_force", "Contacts", "Simulation", "step_lists",
    "StateMeasures", "StepChecks", "StepForces", "ListStepper", "adapted_skin", "check_param",
    "compute_stress_tensor", "contact_stress", "stress_grid",
    "hertz_contact_time", "hertz_max_overlap", "restitution", "dashpot_for_restitution",
    "linearised_normal_stiffness", "tangential_stiffness", "contact_parameters",
    "stable_time_step", "kinetic_energy", "rotational_energy",
    "potential_energy", "elastic_energy", "max_relative_overlap",
    "OBSERVABLES", "REGIMES", "contact_points", "motor_torque", "power_draw",
    "centre_of_mass", "repose_angle_from_centre", "free_surface_angle",
    "free_flight_fraction", "co_rotating_fraction", "observables", "classify_regime",
    "regime_measures", "block_average",
    "FORMAT_VERSION", "META_KEYS", "FRAME_KEYS", "ResultError", "frame_path", "frame_number",
    "list_frames", "write_meta", "write_frame", "read_meta", "read_frame",
    "SUMMARY_KEYS", "SWEEP_COLUMNS", "OBSERVABLE_KEYS", "READABLE_VERSIONS", "frame_keys",
    "summary_path", "write_summary", "read_summary", "write_sweep", "read_sweep",
    "PROVENANCE_KEYS", "UNRECORDED", "LAW_CHOICE_KEYS", "SLIP_RESETS", "LEVER_ARMS", "Scene",
    "State",
    "read_scene", "froude_number",
    "froude_speed", "critical_speed", "SUMMARY_BLOCKS", "frame_arrays", "run_summary",
    "sweep_row", "normal_tangential", "nearest_segments", "wall_distances", "segment_axes",
    "contact_arrays",
    "contact_records", "carry_along_wall", "Ensemble", "SceneView", "SceneIndex",
    "EnergyLedger", "ContactLaw", "tangential_energy_balance", "across_starts",
    "SWEEP_REPEAT_COLUMNS", "SWEEP_SPECIES_COLUMNS", "SWEEP_LAW_COLUMNS",
    "reference_restitution", "SPECIES_KEYS", "SPECIES_OBSERVABLES",
    "MIXING_CELL", "MIXING_MIN_GRAINS", "MIXED_INDEX", "lacey_mixing_index",
    "radial_segregation_index", "species_centres", "mixing_curve", "turns_to_mix",
    "species_of", "rolling_resistance", "rolling_velocity", "rolling_radii",
    "OPTIONAL_FRAME_KEYS", "EVENT_FIELDS", "DISSIPATION_FIELDS", "WEAR_FIELDS",
    "CollisionRecorder", "CollisionRecord", "SPECTRUM_RANGE", "SPECTRUM_BINS_PER_DECADE",
    "SPECTRUM_EDGES", "SPECTRUM_QUANTITIES", "SIZE_CLASSES", "spectrum_counts",
    "spectrum_centres", "grain_impact_energies", "grain_classes", "collision_frame",
    "boundary_faces", "face_kinds", "breakage_probability", "breakage_rate",
    "collision_summary", "COLLISION_FRAME_KEYS", "COLLISION_SUMMARY_KEYS",
    "BREAKAGE_SUMMARY_KEYS", "RECORDING_KEYS", "RECORDING_DEFAULTS", "COLLISION_SWEEP_KEYS",
    "SWEEP_COLLISION_COLUMNS", "SWEEP_IMPACT_ENERGY", "collision_sweep_values",
    "collision_rate_at", "most_worn_face",
    "Thermal", "HeatConduction", "contact_conductance", "softened_conductivity",
    "THERMAL_KEYS", "HEAT_FRAME_KEYS", "HEAT_SUMMARY_KEYS", "BED_HEAT_SUMMARY_KEYS",
    "bed_heat_transfer", "BED_PACKING", "heat_frame", "heat_summary",
    "thermal_of", "unheated", "HEAT_SWEEP_KEYS", "SWEEP_HEAT_COLUMNS", "heat_sweep_values",
]


GRAIN, WALL = 0, 1


Contacts = collections.namedtuple("Contacts", "kind i j dn displacement normal force rolling "
                                               "couple event", defaults=(None, None, None))
Contacts.__doc__ = """A set of contacts as arrays, one row per contact, with the fields of
the brief's record: ``kind`` (q,) GRAIN or WALL, ``i`` (q,) grain, ``j`` (q,)
grain or segment, ``dn`` (q,) signed gap (m), ``displacement`` (q,)
tangential displacement (m, the record's ``dt``), ``normal`` (q, 2),
``force`` (q, 2) on grain i (N/m); with rolling resistance (a law whose
``rolling_friction`` > 0) also ``rolling`` (q,) the rolling spring's
displacement (m, history like ``displacement``) and ``couple`` (q,) its
couple on grain i (N m/m; minus it on j or the wall), None without; with
collision events recorded (``Simulation(collisions=True)``) ``event`` (q, 10)
each contact's event so far (``EVENT_FIELDS``, history like
``displacement``), None without.

The one contact-array type: ``detect_contacts`` builds its records from it,
records are read back into it, ``Simulation.contact`` is one, and stress,
frames and the tangential history read it.  ``detect_contacts`` and
``Simulation`` keep the grain pairs first, then the grain-segment pairs
(block order, which ``wall_power`` relies on).  Fields not known are None
(a history has no normals)."""


class InstabilityError(RuntimeError):
    """A run went unstable; the message names the step, the grain and the
    likely cause.  ``step`` and ``grain`` hold them."""

    def __init__(self, message, step=None, grain=None):
        super().__init__(message)
        self.step, self.grain = step, grain


# ------------------------------------------------------------ speed idioms ---
#
# The hot path (``Simulation.step``) runs a few dozen NumPy calls per step on
# arrays of a few hundred to a few thousand rows, where a call's fixed cost
# matters as much as its work.  The habits below are each measured (NumPy
# 2.4); everything else is written plainly.
#
# * ``_take(a, index)`` (np.take along axis 0) instead of ``a[index]``: up to
#   13x faster for gathering rows of (n, 2) arrays.
# * Column-wise arithmetic (``d[:, 0] * nx + d[:, 1] * ny``, two reductions of
#   columns) instead of broadcasting over (n, 2) or reducing along axis 0:
#   several to ~20x faster for two columns.
# * ``np.minimum(np.maximum(a, lo), hi)`` instead of np.clip, and
#   ``_indices(mask)`` instead of np.flatnonzero: the same C loops without
#   their Python-level wrappers, which cost more than the work on small arrays.
# * Sums onto grains with ``np.bincount(index, weights, n)``, not np.add.at.
# * One set of calls for grain pairs and wall contacts: the segments are extra
#   rows of the tables of body velocities (``body_velocities``), so a contact's
#   partner is a row whatever its kind, and each kernel runs once per step.
# * What a step would recompute from the neighbour list (partner rows, radius
#   sums, the corner table with its orientation and smoothness) is made once
#   at its build.
# * A cheap bound before an exact reduction: the rebuild test and the speed
#   check compute the grains' displacements only when a bound (the step's
#   largest component) says they may matter; the contact law drops its masks
#   when every overlap is positive, and its mask of idle springs (contacts of
#   a law without spring or friction, among others) when every contact has one.
# * A setting that every scene shares is one float (``SceneIndex.at_grains``,
#   ``ContactColumns``): a lone run's arithmetic, and no gather; settings that
#   vary are gathered per contact in one take a step, each row contiguous.
# * No strided views with a short inner dimension on large arrays (an (n, 2)
#   view of an (n, 3) table, a (q, 2) / (q, 1) broadcast): NumPy then loops
#   two elements at a time, up to 7x slower at 16,000 grains.  The arrays
#   the step works on stay contiguous.
# * The list API's records are built and read with C-level iteration
#   (tolist, map, zip, np.fromiter), with the cyclic garbage collector paused
#   while tens of thousands of lists are made (``contact_records``).

def _take(a, index):
    """``a[index]`` along the first axis (see above)."""
    return a.take(index, axis=0)


def _indices(mask):
    """Indices of the True entries of a 1-D mask (see above)."""
    return mask.nonzero()[0]


def _bounds(points):
    """Lower and upper corners (2,) of the bounding box of points (q, 2),
    reduced column by column (see above)."""
    return (np.array([points[:, 0].min(), points[:, 1].min()]),
            np.array([points[:, 0].max(), points[:, 1].max()]))


# ---------------------------------------------------------------- geometry ---

def set_segments(filename):
    """Read the line elements of a gmsh ``.msh`` file as boundary segments.

    Parameters
    ----------
    filename : str or path-like
        A mesh file gmsh can read, holding 1D (line) elements.

    Returns
    -------
    list of segments ``[[p1, p2], [0.0, 0.0]]``, p1 and p2 arrays of shape (2,)
    in metres, at rest.
    """
    filename = os.fspath(filename)
    if not os.path.isfile(filename):
        what = "is a folder, not a mesh file" if os.path.isdir(filename) else "does not exist"
        raise FileNotFoundError(f"mesh file {filename!r} {what}")
    try:
        import gmsh
    except ImportError as err:  # pragma: no cover - gmsh is a dependency
        raise ImportError("reading a mesh needs the gmsh module: pip install gmsh") from err
    was_initialized = gmsh.isInitialized()
    if not was_initialized:
        gmsh.initialize(readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        try:
            gmsh.open(filename)
        except Exception as err:
            raise ValueError(f"gmsh cannot read mesh file {filename!r}: {err}") from None
        tags, coords, _ = gmsh.model.mesh.getNodes()
        types, _, nodes = gmsh.model.mesh.getElements(dim=1)
        gmsh.clear()
    finally:
        if not was_initialized:
            gmsh.finalize()
    lines = [n for t, n in zip(types, nodes) if t == 1]  # 2-node lines only
    if not lines:
        raise ValueError(f"mesh file {filename!r} has no line elements (gmsh type 1)")
    coords = np.asarray(coords, dtype=float).reshape(-1, 3)[:, :2]
    index = np.empty(int(np.max(tags)) + 1, dtype=np.intp)
    index[np.asarray(tags, dtype=np.intp)] = np.arange(len(tags))
    ends = coords[index[np.concatenate(lines).astype(np.intp)]].reshape(-1, 2, 2)
    return [[[p[0].copy(), p[1].copy()], [0.0, 0.0]] for p in ends]


def set_angular_velocity(s, omega):
    """Give every segment the velocity of a rigid rotation about the origin.

    Each segment moves as its midpoint does: v = omega x midpoint, i.e.
    ``(-omega*y_mid, omega*x_mid)``.  Positions are not changed.

    Parameters
    ----------
    s : list of segments, modified in place.
    omega : float, angular velocity in rad/s, positive counter-clockwise.
    """
    omega = float(omega)
    if not math.isfinite(omega):
        raise ValueError(f"omega must be a finite number, got {omega!r}")
    ends, _ = segment_arrays(s)  # checks every record before changing any
    for seg, velocity in zip(s, _rigid_velocity(ends, omega).tolist()):
        seg[1] = velocity


def segment_arrays(s):
    """Return the segments as arrays ``(ends, velocity)``.

    ``ends`` has shape (nseg, 2, 2): ``ends[k, 0]`` is p1 and ``ends[k, 1]``
    p2 of segment k; ``velocity`` has shape (nseg, 2).  A malformed or
    non-finite record is named in the error.
    """
    if len(s) == 0:
        return np.zeros((0, 2, 2)), np.zeros((0, 2))
    try:
        ends = np.array([seg[0] for seg in s], dtype=float)
        velocity = np.array([seg[1] for seg in s], dtype=float)
        if ends.shape != (len(s), 2, 2) or velocity.shape != (len(s), 2):
            raise ValueError
    except (ValueError, TypeError, IndexError, KeyError):
        k = next(k for k, seg in enumerate(s) if not _is_segment(seg))
        raise ValueError(f"segments[{k}] = {s[k]!r} is not a segment [[p1, p2], [vx, vy]] "
                         f"with points and velocity of 2 numbers") from None
    for name, values in (("end point", ends), ("velocity", velocity)):
        if not np.isfinite(values).all():
            k = int(_indices(~np.isfinite(values.reshape(len(s), -1)).all(axis=1))[0])
            raise ValueError(f"segments[{k}] has a non-finite {name}: {s[k]!r}")
    return ends, velocity


def rotate_points(points, angle):
    """Rotate points (..., 2) about the origin by ``angle`` (rad, CCW)."""
    out = np.empty_like(points)
    out[..., 0], out[..., 1] = _rotated(points[..., 0], points[..., 1], angle)
    return out


def _rotated(x, y, angle):
    """The coordinates x, y (any shape) turned about the origin by ``angle``."""
    c, s = math.cos(angle), math.sin(angle)
    return c * x - s * y, s * x + c * y


def boundary_radius(ends):
    """The largest distance of a segment end (nseg, 2, 2) from the mill axis,
    the origin, m (0 without segments): the R of the Froude number
    omega^2 R / g and the radius a turning boundary sweeps."""
    return float(np.hypot(ends[..., 0], ends[..., 1]).max()) if len(ends) else 0.0


def points_inside(points, ends):
    """Even-odd rule: which points lie inside the closed polygon of segments."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    inside = np.zeros(len(points), dtype=bool)
    for (ax, ay), (bx, by) in ends:  # one pass per segment, vectorised over points
        cross = (ay > points[:, 1]) != (by > points[:, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = ax + (points[:, 1] - ay) * (bx - ax) / (by - ay)
        inside ^= cross & (points[:, 0] < xc)
    return inside


def segment_axes(ends):
    """Per segment (q, 2, 2): start point, direction and 1/length^2, the
    arrays ``_offsets_from_segments`` works with, as a tuple (ax, ay, abx, aby,
    inv_length2); a zero-length segment gets inv_length2 = 0 (a point)."""
    return _axes_of(ends[:, :, 0], ends[:, :, 1])


def _axes_of(x, y):
    """``segment_axes`` of segments given by the x and y coordinates
    (q, 2) of their two ends."""
    ax, ay = x[:, 0], y[:, 0]
    abx, aby = x[:, 1] - ax, y[:, 1] - ay
    length2 = abx * abx + aby * aby
    if length2.min(initial=math.inf) > 0:
        return ax, ay, abx, aby, 1.0 / length2
    inv_length2 = np.divide(1.0, length2, out=np.zeros_like(length2), where=length2 > 0)
    return ax, ay, abx, aby, inv_length2


def _offsets_from_segments(points, axes, out=None):
    """The vectors (q, 2) from the closest points of segments (``segment_axes``)
    to points (q, 2), pairwise, written into ``out`` when given, and the
    segment parameter s (q,) in [0, 1] of each closest point."""
    ax, ay, abx, aby, inv_length2 = axes
    s = ((points[:, 0] - ax) * abx + (points[:, 1] - ay) * aby) * inv_length2
    np.minimum(np.maximum(s, 0.0, out=s), 1.0, out=s)  # a clip (see speed idioms)
    d = np.empty_like(points) if out is None else out
    np.subtract(points[:, 0], ax + s * abx, out=d[:, 0])
    np.subtract(points[:, 1], ay + s * aby, out=d[:, 1])
    return d, s


def _unit(d, dist, along_x=None, along_y=None):
    """d / dist row by row, (q, 2), with a defined direction where dist == 0.

    Two grains at the same centre get (1, 0); a grain centre exactly on a
    segment gets the segment's left normal.
    """
    normal = np.empty_like(d)
    zero = dist == 0
    if not zero.any():
        np.divide(d[:, 0], dist, out=normal[:, 0])
        np.divide(d[:, 1], dist, out=normal[:, 1])
        return normal
    safe = np.where(zero, 1.0, dist)
    normal[:, 0] = np.where(zero, 1.0, d[:, 0] / safe)
    normal[:, 1] = np.where(zero, 0.0, d[:, 1] / safe)
    if along_x is not None:
        length = np.sqrt(along_x * along_x + along_y * along_y)
        left = zero & (length > 0)
        normal[left, 0] = -along_y[left] / length[left]
        normal[left, 1] = along_x[left] / length[left]
    return normal


def _vertex_ids(ends):
    """Give equal ids to segment ends at the same point.

    Returns an int array (nseg, 2).  Ends are rounded to a grid of spacing
    h = 1e-9 of the mesh size: ends at the same point (gmsh's shared nodes)
    get one id, ends more than h apart always get two, and ends closer than
    h get one id unless a grid line falls between them.
    """
    if len(ends) == 0:
        return np.zeros((0, 2), dtype=np.intp)
    pts = ends.reshape(-1, 2)
    scale = max(float(np.ptp(pts)), 1e-300)
    # One 64-bit key per point (each coordinate, in units of 1e-9 of the
    # size, fits in 32 bits): np.unique of a 1-D array is ~10x faster than
    # np.unique(axis=0).
    grid = np.empty(pts.shape, dtype=np.uint64)
    for axis in (0, 1):  # offsets from the lowest point: 0 .. 1e9
        grid[:, axis] = np.round((pts[:, axis] - pts[:, axis].min()) / (scale * 1e-9))
    keys = grid[:, 0] << np.uint64(32) | grid[:, 1]
    _, ids = np.unique(keys, return_inverse=True)
    return ids.reshape(-1, 2).astype(np.intp)


def _inside_sides(ends, vertex):
    """For a closed boundary (every vertex shared by two segment ends), +1
    for the segments whose left side is inside and -1 for the others, found
    by probing a point just left of each midpoint (so loops of any
    orientation, and holes, are handled); None for an open boundary, where
    inside and outside are not defined."""
    if len(ends) < 3 or not (np.bincount(vertex.ravel()) == 2).all():
        return None
    ab = ends[:, 1] - ends[:, 0]
    length = np.sqrt(ab[:, 0] ** 2 + ab[:, 1] ** 2)
    probe = 0.5 * (ends[:, 0] + ends[:, 1])
    probe[:, 0] -= 1e-6 * ab[:, 1]
    probe[:, 1] += 1e-6 * ab[:, 0]
    inside = points_inside(probe, ends) & (length > 0)
    return np.where(inside, 1.0, -1.0)


def _rigid_velocity(ends, omega, out=None):
    """omega x midpoint of each segment, (nseg, 2), written into ``out`` when
    given; ``ends`` (nseg, 2, 2), or the tuple (x, y) of its coordinates
    (nseg, 2) [start, end]."""
    x, y = (ends[:, :, 0], ends[:, :, 1]) if isinstance(ends, np.ndarray) else ends
    velocity = np.empty((len(x), 2)) if out is None else out
    np.multiply(-omega, 0.5 * (y[:, 0] + y[:, 1]), out=velocity[:, 0])
    np.multiply(omega, 0.5 * (x[:, 0] + x[:, 1]), out=velocity[:, 1])
    return velocity


# -------------------------------------------------------- neighbour search ---

def grain_pairs(x, r, reach=0.0, scene_of_grain=None):
    """Pairs of grains closer than ``r_i + r_j + reach``, by sorted cell binning.

    Parameters
    ----------
    x : (n, 2) positions, r : (n,) radii, reach : extra distance (skin), m.
    scene_of_grain : (n,) the scene of each grain (``SceneIndex.of_grain``,
        >= 0): only grains of one scene pair, wherever they lie (each scene bins
        into its own layer of cells); None: one scene.

    Returns
    -------
    i, j : int arrays with i < j, sorted by (i, j).
    """
    n = len(x)
    if n < 2:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    cell = 2.0 * float(r.max()) + reach
    grid = _CellGrid(*_bounds(x), cell, layers=_layers(scene_of_grain))
    keys = grid.keys(x, scene_of_grain)
    order = grid.bin(keys)
    ny = grid.shape[1]
    # Half stencil: the own cell and 4 of its neighbours, so that each pair of
    # cells is visited once.  In the own cell every pair comes twice (and each
    # grain with itself): keep i < j there.
    q, position = _expand_ranges(*grid.ranges(keys))
    other = order.take(position)
    own = _indices(q < other)
    ii, jj = [q.take(own)], [other.take(own)]
    for offset in (ny - 1, ny, ny + 1, 1):
        q, position = _expand_ranges(*grid.ranges(keys + offset))
        ii.append(q)
        jj.append(order.take(position))
    i, j = np.concatenate(ii), np.concatenate(jj)
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    d = _take(x, lo)
    d -= _take(x, hi)
    reach_ij = r.take(lo) + r.take(hi) + reach
    close = _indices(d[:, 0] ** 2 + d[:, 1] ** 2 < reach_ij ** 2)
    lo, hi = lo.take(close), hi.take(close)
    sort = np.argsort(lo * np.int64(n) + hi)
    return lo.take(sort).astype(np.intp), hi.take(sort).astype(np.intp)


def wall_pairs(x, r, ends, reach=0.0, scene_of_grain=None, scene_of_segment=None):
    """Pairs (grain, segment) closer than ``r_grain + reach``, by cell binning.

    Each segment is binned into every cell its bounding box, grown by
    ``max(r) + reach``, covers; a grain then only meets the segments of its
    own cell.  ``scene_of_grain`` (n,) and ``scene_of_segment`` (nseg,): the
    scene of each grain and segment (``grain_pairs``), or None for one scene.

    Returns
    -------
    g, k : int arrays (grain, segment), sorted by (g, k).
    """
    if len(x) == 0 or len(ends) == 0:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    grow = float(r.max()) + reach
    seg_lo = np.minimum(ends[:, 0], ends[:, 1]) - grow
    seg_hi = np.maximum(ends[:, 0], ends[:, 1]) + grow
    lo = np.minimum(_bounds(x)[0], _bounds(seg_lo)[0])
    hi = np.maximum(_bounds(x)[1], _bounds(seg_hi)[1])
    extent = np.abs(ends[:, 1] - ends[:, 0]).max(axis=1)
    middle = len(extent) // 2  # (a median of the segments' extents, without np.median's wrapper)
    cell = max(2.0 * grow, float(np.partition(extent, middle)[middle]))
    grid = _CellGrid(lo, hi, cell,
                     layers=max(_layers(scene_of_grain), _layers(scene_of_segment)))
    c_lo, c_hi = grid.coords(seg_lo), grid.coords(seg_hi)
    # Every segment covers a rectangle of cells: list (cell, segment) entries.
    nx = c_hi[:, 0] - c_lo[:, 0] + 1
    nyc = c_hi[:, 1] - c_lo[:, 1] + 1
    k, position = _expand_ranges(np.zeros(len(ends), dtype=np.int64), nx * nyc)
    cx = c_lo[k, 0] + position // nyc[k]
    cy = c_lo[k, 1] + position % nyc[k]
    cells = cx * grid.shape[1] + cy
    if scene_of_segment is not None:
        cells += scene_of_segment.take(k) * grid.cells
    order = grid.bin(cells)
    g, position = _expand_ranges(*grid.ranges(grid.keys(x, scene_of_grain)))
    k = k.take(order.take(position))
    d, _ = _offsets_from_segments(_take(x, g), segment_axes(_take(ends, k)))
    dist = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
    close = _indices(dist < r.take(g) + reach)
    g, k = g.take(close), k.take(close)
    sort = np.argsort(g * np.int64(len(ends)) + k)
    return g.take(sort).astype(np.intp), k.take(sort).astype(np.intp)


def wall_distances(points, ends, reach):
    """The distance (q,) of each of ``points`` (q, 2) to the nearest of the
    segments ``ends`` (nseg, 2, 2), m, for those within ``reach`` (m) of
    one; inf for the others."""
    g, k = wall_pairs(points, np.full(len(points), float(reach)), ends)
    gap, _ = _offsets_from_segments(points[g], segment_axes(ends[k]))
    distance = np.full(len(points), np.inf)
    np.minimum.at(distance, g, np.hypot(gap[:, 0], gap[:, 1]))
    return distance


def nearest_segments(points, ends):
    """The segment of ``ends`` (nseg, 2, 2) nearest to each of ``points``
    (q, 2), among those within the longest segment's length of it, as
    indices (q,), -1 where none is that close."""
    reach = float(np.hypot(*(ends[:, 1] - ends[:, 0]).T).max())
    g, k = wall_pairs(points, np.full(len(points), reach), ends)
    gap, _ = _offsets_from_segments(points[g], segment_axes(ends[k]))
    order = np.lexsort((gap[:, 0] ** 2 + gap[:, 1] ** 2, g))  # per point, nearest first
    first = np.ones(len(order), dtype=bool)
    first[1:] = g[order][1:] != g[order][:-1]
    nearest = np.full(len(points), -1)
    nearest[g[order][first]] = k[order][first]
    return nearest


class _CellGrid:
    """A regular grid of square cells over a box, with a one-cell margin, in
    ``layers`` layers (one per scene of an ``Ensemble``).

    Points are binned by the key ``layer*cells + cx*ny + cy``; the margin
    means that the eight neighbours of any cell of a point inside the box
    are valid cells of the same layer, so points of different layers never
    meet, whatever their coordinates.
    """

    def __init__(self, lo, hi, cell, layers=1):
        self.cell = float(cell)
        self.lo = np.asarray(lo, dtype=float) - self.cell
        span = np.asarray(hi, dtype=float) + self.cell - self.lo
        self.shape = (np.maximum(np.ceil(span / self.cell), 1).astype(np.int64) + 1)
        self.cells = int(self.shape[0] * self.shape[1])
        self.size = self.cells * layers

    def coords(self, points):
        c = np.empty(points.shape, dtype=np.int64)
        for axis in (0, 1):  # column by column (see speed idioms)
            c[:, axis] = np.floor((points[:, axis] - self.lo[axis]) / self.cell)
        for axis in (0, 1):  # a clip to the cells inside the margin (see speed idioms)
            np.minimum(np.maximum(c[:, axis], 1, out=c[:, axis]), self.shape[axis] - 2,
                       out=c[:, axis])
        return c

    def keys(self, points, layer=None):
        """The cell keys of points (q, 2), in their ``layer`` (q,) (None: 0)."""
        c = self.coords(points)
        keys = c[:, 0] * self.shape[1] + c[:, 1]
        if layer is not None:
            keys += layer * self.cells
        return keys

    def bin(self, keys):
        """Sort the members by cell key; afterwards ``ranges(k)`` gives, for
        cell keys k, the slices ``order[start:stop]`` of their members."""
        self.order = np.argsort(keys, kind="stable")
        if self.size <= 4 * len(keys) + (1 << 20):
            # A dense table of cell starts: one lookup per query.
            self._start = np.zeros(self.size + 1, dtype=np.int64)
            np.cumsum(np.bincount(keys, minlength=self.size), out=self._start[1:])
            self._sorted = None
        else:
            # A sparse grid (a grain far away): binary search, memory O(n).
            self._sorted = keys[self.order]
        return self.order

    def ranges(self, keys):
        if self._sorted is None:
            return self._start[keys], self._start[keys + 1]
        return (np.searchsorted(self._sorted, keys, "left"),
                np.searchsorted(self._sorted, keys, "right"))


def _layers(scene_of):
    """The number of cell layers that the scene of each point (None: one
    scene) needs."""
    return 1 if scene_of is None or len(scene_of) == 0 else int(scene_of.max()) + 1


def _expand_ranges(start, stop):
    """For ranges [start_q, stop_q): return (q, position) for every member."""
    counts = stop - start
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.int64)
    q = np.repeat(np.arange(len(start)), counts)
    first = np.cumsum(counts) - counts
    position = np.arange(total, dtype=np.int64) - np.repeat(first - start, counts)
    return q, position


# ---------------------------------------------------------------- contacts ---

def detect_contacts(c, cold, x, r, s):
    """Find the contacts between grains and with the boundary segments.

    Parameters
    ----------
    c : list, emptied and filled in place with contact records
        ``[kind, [i, j], [dn, dt], normal, force]`` (see the module's
        conventions), grain-grain contacts first, each group sorted by (i, j).
    cold : list of the previous step's contact records.  A contact found in
        both keeps its tangential displacement ``dt``; ``dn`` and ``normal``
        are new and ``force`` is reset to zero (one read-only zero vector
        shared by the new records: ``solve_contacts`` replaces it).
    x : (n, 2) grain positions, m.  r : (n,) radii, m.
    s : list of boundary segments ``[[p1, p2], [vx, vy]]``.
    """
    x, r = _check_grains(x, r)
    ends, _ = segment_arrays(s)
    n, nseg = len(x), len(ends)
    i, j = grain_pairs(x, r)
    g, k = wall_pairs(x, r, ends)
    vertex = _vertex_ids(ends)
    rows, ng, gap, normal = touching_contacts(
        x, i, j, g, segment_axes(_take(ends, k)),
        np.concatenate([r.take(i) + r.take(j), r.take(g)]), corner_table(g, k, vertex, ends))
    kind = _kinds(ng, len(rows) - ng)
    a = np.concatenate([i, g]).take(rows)
    b = np.concatenate([j, k]).take(rows)
    wall_normal = normal[ng:]
    tangential = np.zeros(len(kind))
    if cold and len(kind):  # (a stale cold list is harmless when nothing touches)
        old = contact_arrays(cold, normals=False, forces=False, name="cold")
        _check_contact_indices(old.kind, old.i, old.j, n, nseg, name="cold")
        tangential = _carried_displacement(old, kind, a, b, n, nseg)
        old_wall = _indices(old.kind == WALL)

        def old_normal_of(rows):
            return np.array([cold[q][3] for q in old_wall.take(rows).tolist()],
                            dtype=float).reshape(-1, 2)
        rows, carried = carry_along_wall(a[ng:], b[ng:], wall_normal, old.i.take(old_wall),
                                         old.j.take(old_wall), old.displacement.take(old_wall),
                                         old_normal_of, vertex)
        tangential[ng + rows] = carried
    contacts = Contacts(kind, a, b, gap, tangential, normal, None)
    c.clear()
    c.extend(contact_records(contacts))


def touching_contacts(x, i, j, g, axes, radius_sum, corners):
    """The touching ones among candidate contacts in block order: the grain
    pairs (i, j), then the grain-segment pairs (g, segment), without the
    duplicates that a polygon's corners would give.

    Parameters
    ----------
    x : (n, 2) positions, m.  i, j : (p,) candidate grain pairs.
    g : (pw,) grains of the grain-segment candidates; axes : the
        ``segment_axes`` of their segments.
    radius_sum : (p + pw,) r_i + r_j of the pairs, then r_g, m.
    corners : the grain-segment candidates' ``corner_table``.

    Returns
    -------
    rows : (q,) indices into the candidates of the contacts, the ng grain
    pairs first; ng : int; gap : (q,) signed gaps (< 0), m; normal : (q, 2)
    unit normals from grain j, or from the segment's closest point, to grain i.
    """
    p = len(i)
    d = np.empty((p + len(g), 2))  # from j (or the closest point) to i
    np.subtract(_take(x, i), _take(x, j), out=d[:p])
    s = _offsets_from_segments(_take(x, g), axes, out=d[p:])[1]
    dist = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
    gap = dist - radius_sum
    touching = gap < 0
    if len(corners[0]):
        _merge_corner_contacts(touching[p:], gap[p:], s, *corners)
    rows = _indices(touching)
    ng = int(rows.searchsorted(p))
    d, dist = _take(d, rows), dist.take(rows)
    if len(rows) and dist.min() > 0:
        normal = np.empty_like(d)  # (column by column: see speed idioms)
        np.divide(d[:, 0], dist, out=normal[:, 0])
        np.divide(d[:, 1], dist, out=normal[:, 1])
    else:  # (a defined direction where a centre lies on the other's centre or segment)
        walls = rows[ng:] - p
        normal = np.concatenate([_unit(d[:ng], dist[:ng]),
                                 _unit(d[ng:], dist[ng:], axes[2].take(walls),
                                       axes[3].take(walls))])
    return rows, ng, gap.take(rows), normal


def corner_table(g, k, vertex, ends):
    """Pairs of candidates (p, q) of the same grain on two segments that
    share a vertex: the corners where ``_merge_corner_contacts`` may find one
    contact seen twice.

    Parameters
    ----------
    g, k : candidate (grain, segment) pairs, sorted by grain.
    vertex : (nseg, 2) vertex ids of the segment ends (``_vertex_ids``).
    ends : (nseg, 2, 2) the segments, m.

    Returns
    -------
    p, q : indices into g, k, with k[p] < k[q];  end_p, end_q : the segment
    parameter s (0.0 or 1.0) of each segment's end at the shared vertex;
    far_p, far_q : that of its other end (1 - end);  smooth : whether the two
    segments continue each other within ``CORNER_MERGE_ANGLE`` (the angle
    between their directions away from the vertex is within that of 180 deg),
    so that the normals of a grain on both faces differ by less than it.
    """
    # Every pair of candidates of one grain (g is sorted: a grain's are a run).
    p, q = _expand_ranges(np.arange(1, len(g) + 1), np.searchsorted(g, g, "right"))
    p, q = p.astype(np.intp), q.astype(np.intp)
    kp, kq = k.take(p), k.take(q)
    # Which ends coincide: (pairs, end of p, end of q).
    pair, end_p, end_q = np.nonzero((vertex[kp][:, :, None] == vertex[kq][:, None, :])
                                    & (kp != kq)[:, None, None])
    p, q = p.take(pair), q.take(pair)
    swap = k.take(q) < k.take(p)
    p, q = np.where(swap, q, p), np.where(swap, p, q)
    end_p, end_q = np.where(swap, end_q, end_p), np.where(swap, end_p, end_q)
    # The directions from the shared vertex along each segment.
    seg_p, seg_q = k.take(p), k.take(q)
    along_p = ends[seg_p, 1 - end_p] - ends[seg_p, end_p]
    along_q = ends[seg_q, 1 - end_q] - ends[seg_q, end_q]
    length = np.hypot(along_p[:, 0], along_p[:, 1]) * np.hypot(along_q[:, 0], along_q[:, 1])
    straightness = -(along_p[:, 0] * along_q[:, 0] + along_p[:, 1] * along_q[:, 1])
    smooth = (length > 0) & (straightness > math.cos(CORNER_MERGE_ANGLE) * length)
    end_p, end_q = end_p.astype(float), end_q.astype(float)
    return p, q, end_p, end_q, 1.0 - end_p, 1.0 - end_q, smooth


def carry_along_wall(g, k, normal, old_g, old_k, old_displacement, old_normal_of, vertex):
    """The tangential displacements that the wall contacts starting at this
    step take from contacts that ended at this step: the same contact, moved
    from one segment of a smooth wall to the next (see the conventions).
    ``detect_contacts`` (from ``cold``) and ``Simulation`` (from the last
    step's ``contact``) both call it.

    Parameters
    ----------
    g, k : (q,) the wall contacts now (grain, segment); normal : (q, 2).
    old_g, old_k, old_displacement : (p,) the wall contacts of the previous
        step and their displacements, m ((p, c): c history columns, the
        tangential and the rolling spring's, carried together).
    old_normal_of : a function of indices into old_g giving those contacts'
        normals at the previous step, (e, 2): only the ended ones are asked
        for (the list API reads them from the records).
    vertex : (nseg, 2) vertex ids of the segment ends (``_vertex_ids``).

    Returns
    -------
    rows : indices into g, k of the contacts that take a displacement;
    displacement : (len(rows),) (or (len(rows), c)) the displacements they take, m.
    """
    nseg = len(vertex)
    changed = _wall_transitions(g * nseg + k, old_g * nseg + old_k)
    if changed is None:
        return np.zeros(0, dtype=np.intp), np.zeros(0)
    started, ended = changed
    rows, carried = _same_wall_contacts(
        g.take(started), k.take(started), _take(normal, started), old_g.take(ended),
        old_k.take(ended), old_normal_of(ended), old_displacement.take(ended, axis=0), vertex)
    return started.take(rows), carried


def contact_records(contacts):
    """Build the brief's contact records from ``Contacts``: the one
    per-contact Python work that the list API cannot avoid, done with C-level
    iteration (tolist, map, zip), the garbage collector paused.  The rows of
    ``normal`` and ``force`` become the records' arrays (views); with
    ``force`` None every record gets the read-only ``_ZERO_FORCE``."""
    global _LAST_NORMALS
    with _GcPaused():
        kind, a, b, dn, displacement, normal, force = contacts[:7]
        pairs = np.stack([a, b], axis=1).tolist()
        disp = np.stack([dn, displacement], axis=1).tolist()
        normal_rows = list(normal)
        force_rows = itertools.repeat(_ZERO_FORCE) if force is None else list(force)
        records = list(map(list, zip(kind.tolist(), pairs, disp, normal_rows, force_rows)))
    _LAST_NORMALS = (normal, normal_rows)
    return records


def contact_arrays(c, normals=True, forces=True, name="c", shared_normals=False):
    """``Contacts`` read from contact records (in their order); normal and
    force are None unless asked for.  A malformed record is named in the
    error as ``name[q]``.  With ``shared_normals``, ``normal`` may be the
    array whose row views the records hold (``_LAST_NORMALS``), not a copy:
    for reading only."""
    q = len(c)
    if q == 0:
        z, zi, z2 = np.zeros(0), np.zeros(0, dtype=np.intp), np.zeros((0, 2))
        return Contacts(zi, zi, zi, z, z, z2 if normals else None, z2 if forces else None)
    chain = itertools.chain.from_iterable
    try:
        with _GcPaused():
            # One pass over the records for their five columns (zip checks
            # that every record has at least five fields).
            columns = list(zip(*c))
        if len(columns) < 5:
            raise ValueError
        kinds, pairs, disps, normal_rows, force_rows = columns[:5]
        kind = np.fromiter(kinds, dtype=np.intp, count=q)
        pair = np.fromiter(chain(pairs), dtype=np.intp)
        disp = np.fromiter(chain(disps), dtype=float)
        normal = np.zeros(2 * q)
        if normals:
            rows, views = _LAST_NORMALS
            if shared_normals and len(views) == q and all(map(operator.is_, normal_rows,
                                                                views)):
                normal = rows.reshape(-1)
            else:
                normal = np.concatenate(normal_rows, dtype=float)
        force = np.concatenate(force_rows, dtype=float) if forces else np.zeros(2 * q)
        if not (len(pair) == len(disp) == len(normal) == len(force) == 2 * q):
            raise ValueError
    except (ValueError, TypeError, IndexError, KeyError):
        bad = next((k for k, rec in enumerate(c) if not _is_record(rec)), None)
        where = f"{name}[{bad}] = {c[bad]!r} is not" if bad is not None else f"{name} holds"
        raise ValueError(f"{where} a contact record [kind, [i, j], [dn, dt], normal, force] "
                         f"(ints i, j; floats dn, dt; arrays of 2 floats)") from None
    pair, disp = pair.reshape(q, 2), disp.reshape(q, 2)
    return Contacts(kind, pair[:, 0], pair[:, 1], disp[:, 0], disp[:, 1],
                    normal.reshape(q, 2) if normals else None,
                    force.reshape(q, 2) if forces else None)


# Two contacts of one grain with neighbouring segments whose normals differ by
# less than this angle are the same contact seen twice (a polygon standing for
# a smooth wall): only the deeper one is kept.
CORNER_MERGE_ANGLE = math.radians(10.0)


def _merge_corner_contacts(keep, gap, s, p, q, end_p, end_q, far_p, far_q, smooth):
    """Drop (in ``keep``) the duplicate contacts at polygon vertices, for the
    corner pairs (p, q) of ``corner_table`` (q on the higher segment index)
    whose two candidates both touch.

    * Both closest points at the shared vertex V: one contact, kept on the
      lower segment index (p).
    * Only one closest point at V: V is not the grain's nearest boundary
      point (the other segment's face, or its other end, is nearer), so that
      vertex contact lies inside another contact and is dropped.  A large
      grain over a straight wall cut into short segments thus keeps only the
      contact below it.
    * Both on their faces at a ``smooth`` corner (normals closer than
      ``CORNER_MERGE_ANGLE``: a polygon standing for a smooth wall): the
      shallower is dropped (ties: q).  Faces at a sharper angle (a lifter's
      corner) are two real contacts.
    """
    both = keep.take(p) & keep.take(q)
    if not both.any():
        return
    sp, sq = s.take(p), s.take(q)
    at_p, at_q = sp == end_p, sq == end_q  # the closest point is the shared vertex
    # Neither at V: both on their faces unless one is at its far end.
    on_faces = np.greater(smooth, (sp == far_p) | (sq == far_q))  # (a & ~b)
    merged = both & (at_p | at_q | on_faces)
    drop_p = np.greater((gap.take(q) < gap.take(p)) | at_p, at_q)
    keep[np.where(drop_p, p, q)[merged]] = False


def _kinds(grain_contacts, wall_contacts):
    """The ``kind`` column of contacts in block order: GRAIN then WALL."""
    return _KIND_VALUES.repeat((grain_contacts, wall_contacts))  # the method: no wrapper


_KIND_VALUES = np.array([GRAIN, WALL], dtype=np.intp)


def _carried_displacement(old, kind, a, b, n, nseg, field="displacement"):
    """The tangential displacements (or another history ``field`` of
    ``Contacts``: "rolling") that the contacts or candidate pairs (kind, a,
    b) carry over from ``old`` (``Contacts``, a history); zero for the new
    ones, and for all when ``old`` has no such field (None).  A vectorised
    key lookup (sort + searchsorted)."""
    values = getattr(old, field)
    if len(old.kind) == 0 or len(kind) == 0 or values is None:
        return np.zeros(len(kind))
    return _lookup(_contact_keys(old.kind, old.i, old.j, n, nseg), values,
                   _contact_keys(kind, a, b, n, nseg))


def _wall_transitions(key, old_key):
    """The wall contacts that started and ended at this step, from their
    keys grain*nseg + segment now (``key``, (q,)) and at the previous step
    (``old_key``, (p,)): (started rows of key, ended rows of old_key), or
    None when the two sets are equal (the usual step, for one comparison)."""
    if len(key) == len(old_key) and (key == old_key).all():
        return None
    if len(key) == 0 or len(old_key) == 0:
        return np.arange(len(key)), np.arange(len(old_key))
    return _indices(~_member(key, old_key)), _indices(~_member(old_key, key))


def _member(a, b):
    """For each entry of a, whether it is in b (b need not be sorted)."""
    sb = np.sort(b)
    pos = np.minimum(sb.searchsorted(a), len(sb) - 1)
    return sb.take(pos) == a


def _same_wall_contacts(g, k, normal, old_g, old_k, old_normal, old_displacement, vertex):
    """Which started wall contacts are ended ones moved on (``carry_along_wall``).

    A started contact (grain g on segment k, unit normal ``normal``) takes
    the displacement of an ended contact of the same grain on a segment that
    shares a vertex with k, when the two normals differ by less than
    ``CORNER_MERGE_ANGLE``; of several, the one whose normal is nearest.  The
    scalar displacement is kept as it is: it lives in the contact frame,
    which turns with the normal from one segment to the next.

    Parameters
    ----------
    g, k : (q,) started wall contacts; normal : (q, 2).
    old_g, old_k, old_displacement : (p,) ended wall contacts and their
        displacements (m); old_normal : (p, 2) their normals at the previous step.
    vertex : (nseg, 2) vertex ids of the segment ends (``_vertex_ids``).

    Returns
    -------
    rows : indices into the started contacts that take a displacement;
    displacement : (len(rows),) the displacements they take, m.
    """
    empty = np.zeros(0, dtype=np.intp), np.zeros(0)
    if len(g) == 0 or len(old_g) == 0:
        return empty
    by_grain = np.argsort(old_g, kind="stable")
    sorted_g = old_g.take(by_grain)
    started, position = _expand_ranges(sorted_g.searchsorted(g, "left"),
                                       sorted_g.searchsorted(g, "right"))
    if len(started) == 0:
        return empty
    ended = by_grain.take(position)
    v_new, v_old = _take(vertex, k.take(started)), _take(vertex, old_k.take(ended))
    adjacent = ((v_new[:, 0] == v_old[:, 0]) | (v_new[:, 0] == v_old[:, 1])
                | (v_new[:, 1] == v_old[:, 0]) | (v_new[:, 1] == v_old[:, 1]))
    n_new, n_old = _take(normal, started), _take(old_normal, ended)
    cosine = n_new[:, 0] * n_old[:, 0] + n_new[:, 1] * n_old[:, 1]
    same = _indices(adjacent & (cosine > math.cos(CORNER_MERGE_ANGLE)))
    if len(same) == 0:
        return empty
    started, ended, cosine = started.take(same), ended.take(same), cosine.take(same)
    best = np.lexsort((-cosine, started))  # per started contact, the nearest normal first
    started, ended = started.take(best), ended.take(best)
    first = np.ones(len(started), dtype=bool)
    first[1:] = started[1:] != started[:-1]
    return started[first], old_displacement.take(ended[first], axis=0)


def _contact_keys(kind, a, b, n, nseg):
    """One integer per contact identity (kind, i, j)."""
    return np.where(kind == GRAIN, a * n + b, n * n + a * max(nseg, 1) + b)


def _lookup(old_keys, old_values, keys):
    """Values of ``old_values`` at ``keys`` (0 where a key is absent)."""
    out = np.zeros(len(keys))
    if len(old_keys) == 0 or len(keys) == 0:
        return out
    order = np.argsort(old_keys, kind="stable")
    sk = old_keys[order]
    pos = np.searchsorted(sk, keys)
    pos_c = np.minimum(pos, len(sk) - 1)
    found = sk[pos_c] == keys
    out[found] = old_values[order[pos_c[found]]]
    return out


# A reset contact force: one read-only zero vector shared by the records of a
# detection (solve_contacts replaces it), which saves an array per contact.
_ZERO_FORCE = np.zeros(2)
_ZERO_FORCE.flags.writeable = False
_FIELDS = [operator.itemgetter(f) for f in range(5)]
# The normal arrays of the last records built (``contact_records``): (rows, the
# list of their row views).  A list whose records still hold exactly these
# views, in order, has these normals (views share their memory, so an edit in
# place shows in ``rows``), and ``contact_arrays`` reads them as ``rows``
# instead of gathering one array per record.  Strong references: the views
# cannot be freed and their ids reused while they are compared by identity.
_LAST_NORMALS = (None, ())


class _GcPaused:
    """``with _GcPaused():`` pauses the cyclic garbage collector.  Building
    or transposing tens of thousands of lists (records, or zip's iterators)
    would otherwise trigger it many times over, and each collection scans
    every young record; these objects hold no cycles."""

    def __enter__(self):
        self.collecting = gc.isenabled()
        gc.disable()

    def __exit__(self, *exc):
        if self.collecting:
            gc.enable()


# ------------------------------------------------------------- contact law ---

# The resets of the tangential spring when the Coulomb cap acts, and the
# lever arms of a contact (the conventions at the top of the module).
SLIP_RESETS = ("brief", "spring")
LEVER_ARMS = ("overlap", "radius")


class ContactLaw(collections.namedtuple(
        "ContactLaw", "kn gn kt gt mu slip_reset lever_arm rolling_friction",
        defaults=("brief", "overlap", 0.0))):
    """The contact law as one value: the Hertz stiffness ``kn`` (N/m^1.5)
    and normal dashpot ``gn`` (N s/m), the tangential spring ``kt`` (N/m) and
    dashpot ``gt`` (N s/m), the friction coefficient ``mu``, the spring's
    reset when the Coulomb cap acts, ``slip_reset`` ("brief", the default, or
    "spring": ``SLIP_RESETS``), the contact's lever arms, ``lever_arm``
    ("overlap", the default: the middle of the overlap; or "radius", LAMMPS'
    and LIGGGHTS': ``LEVER_ARMS``, the conventions), and the rolling
    friction mu_r, ``rolling_friction`` (0, the default: no rolling
    resistance; ``rolling_resistance``).

    ``hertz_kelvin_voigt_coulomb`` reads it.  The brief's ``param`` list
    ``[[kn, gn], [kt, gt, mu]]`` becomes one once, at the list API's edge
    (``from_param``), and ``param`` gives the list back.  A new choice of
    law is a new field, whose default is the brief's behaviour."""

    __slots__ = ()

    @classmethod
    def from_param(cls, param, slip_reset="brief", lever_arm="overlap", rolling_friction=0.0):
        """The law of the brief's ``param`` ``[[kn, gn], [kt, gt, mu]]``
        (checked: ``check_param``) with ``slip_reset``, ``lever_arm`` and
        ``rolling_friction`` (checked)."""
        if isinstance(param, ContactLaw):
            return param
        return cls(*check_param(param), _check_choice("slip_reset", slip_reset, SLIP_RESETS),
                   _check_choice("lever_arm", lever_arm, LEVER_ARMS),
                   _check_setting("rolling_friction", rolling_friction, low=0.0))

    @classmethod
    def of_scene(cls, scene):
        """The law of a ``Scene`` (or meta dict): its ``param`` (kn, gn, kt,
        gt, mu), slip reset, lever arm and rolling friction."""
        kn, gn, kt, gt, mu = scene["param"]
        return cls.from_param([[kn, gn], [kt, gt, mu]], *(
            _law_choice(scene, key) for key in ("slip_reset", "lever_arm", "rolling_friction")))

    @classmethod
    def of_scenes(cls, laws):
        """The laws of K scenes as one: each field (K,), scene s's value at s
        (``scene``); the choices (slip reset, lever arm) arrays of strings."""
        return cls(*(np.array(field) if name in _LAW_CHOICES else np.array(field, dtype=float)
                     for name, field in zip(cls._fields, zip(*laws))))

    def scene(self, s):
        """Scene s's law, of floats, from a law of K scenes (``of_scenes``)."""
        return ContactLaw(*(str(field[s]) if name in _LAW_CHOICES else float(field[s])
                            for name, field in zip(self._fields, self)))

    @property
    def param(self):
        """The brief's ``[[kn, gn], [kt, gt, mu]]``."""
        return [[self.kn, self.gn], [self.kt, self.gt, self.mu]]


# The fields of a ContactLaw that are choices (strings), not numbers.
_LAW_CHOICES = ("slip_reset", "lever_arm")


def hertz_kelvin_voigt_coulomb(overlap, tangential_displacement, u_n, u_t, law, time_step):
    """The contact law: ``hertz_dashpot_normal_force`` composed with
    ``spring_dashpot_coulomb_tangential_force``.  Works on scalars and on
    arrays alike.

    Parameters
    ----------
    overlap : -dn, m (>= 0 for a contact).
    tangential_displacement : dt before this step, m.
    u_n, u_t : normal and tangential relative velocity of the contact points,
        m/s (u_n < 0 when approaching).
    law : ``ContactLaw`` (kn, gn, kt, gt, mu, slip_reset).  time_step : s.

    Returns
    -------
    fn : normal force (>= 0), N; ft : tangential force, N;
    displacement : the updated dt, m.  (The tangential law's energy
    balance over the step is ``tangential_energy_balance``'s.)
    """
    fn = hertz_dashpot_normal_force(overlap, u_n, law.kn, law.gn)
    return (fn,) + spring_dashpot_coulomb_tangential_force(
        tangential_displacement, u_t, fn, law.kt, law.gt, law.mu, time_step, law.slip_reset)


def hertz_dashpot_normal_force(overlap, u_n, kn, gn):
    """Hertz (1882) spring with a linear dashpot, never pulling:

        fn = max(0, kn overlap^1.5 - gn u_n)   (0 without overlap).

    overlap (m), u_n (m/s, < 0 approaching), kn (N/m^1.5), gn (N s/m): kn
    and gn one value, or one per contact (the contacts of several scenes);
    returns fn (N, per metre of depth).
    """
    overlap = np.asarray(overlap, dtype=float)
    if overlap.ndim and overlap.min(initial=math.inf) > 0:
        # Every one overlaps (as the contacts of a step do): no masks needed.
        fn = kn * overlap * np.sqrt(overlap)
        if _some(gn):
            fn -= gn * u_n
        return np.maximum(fn, 0.0, out=fn)
    touching = overlap > 0
    overlap = np.maximum(overlap, 0.0)
    fn = kn * overlap * np.sqrt(overlap)
    if _some(gn):
        fn = fn - gn * u_n
    # No force at all without overlap, even when approaching (the brief's
    # case delta_n > 0); the dashpot never pulls (max with 0).
    return np.where(touching, np.maximum(fn, 0.0), 0.0)


def spring_dashpot_coulomb_tangential_force(tangential_displacement, u_t, fn, kt, gt, mu,
                                            time_step, slip_reset="brief"):
    """Tangential Kelvin-Voigt spring and dashpot with a Coulomb cap, the
    spring's displacement kept for the life of the contact (Cundall & Strack,
    1979):

        dt <- dt + u_t time_step,   ft = -kt dt - gt u_t,   |ft| <= mu fn,
        when capped, slip_reset "brief":  dt = -(ft + gt u_t) / kt,
                     slip_reset "spring": dt = -sign(ft) min(mu fn / kt, |dt|).

    The brief's reset lets the spring hold the capped force less the
    dashpot's, which may stretch it beyond what any work gave it; "spring"
    never lengthens it (the conventions at the top of the module).
    Without a spring (kt = 0) dt stays 0; without friction (mu = 0, or
    kt = gt = 0) ft = 0 and dt = 0.

    Parameters
    ----------
    tangential_displacement : dt before this step, m.  u_t : m/s.
    fn : the normal force, N.  kt : N/m, gt : N s/m, mu : -, time_step : s.
    slip_reset : "brief" or "spring" (``SLIP_RESETS``).
    Each of kt, gt, mu, time_step and slip_reset is one value or one per
    contact (the contacts of several scenes, each its own law): every
    contact then gets, to the bit, what its own values alone give it.

    Returns
    -------
    ft : tangential force along t = (-n_y, n_x), N; displacement : the new dt, m.
    """
    fn = np.asarray(fn, dtype=float)
    spring, dashpot = _some(kt), _some(gt)
    if not _some(mu) or not (spring or dashpot):
        # No tangential force: no tangential machinery either.
        zero = np.zeros_like(fn)
        return zero, zero
    damping = gt * u_t if dashpot else 0.0
    if spring:
        displacement = tangential_displacement + u_t * time_step
        ft = -kt * displacement - damping if dashpot else -kt * displacement
    else:
        displacement = np.zeros_like(fn)
        ft = -damping
    cap = mu * fn
    capped_ft = np.minimum(np.maximum(ft, -cap), cap)  # a clip (see speed idioms)
    if not spring:
        return capped_ft, displacement
    if type(displacement) is not np.ndarray or displacement.ndim == 0:
        displacement = np.array(displacement, dtype=float)  # (a scalar: writable)
    capped = capped_ft != ft
    # A spring is held where kt > 0 and mu > 0; elsewhere (contacts of
    # another law among them) dt is 0, as that law alone keeps it.
    if not (_positive_everywhere(kt) and _positive_everywhere(mu)):
        held = (kt > 0) & (mu != 0)
        displacement[~held] = 0.0
        capped &= held
    for reset, where in _choices(slip_reset, capped):
        if reset == "brief":
            # Where capped, the spring keeps the stretch the capped force allows.
            np.divide(capped_ft + damping, -kt, out=displacement, where=where)
        elif reset == "spring":
            # Along the force, as long as the capped force alone asks, never longer.
            stiffness = np.where(kt > 0, kt, 1.0) if type(kt) is np.ndarray else kt
            held_length = np.minimum(cap / stiffness, np.abs(displacement))
            np.copysign(held_length, -capped_ft, out=displacement, where=where)
        else:
            raise ValueError(f"slip_reset must be one of {', '.join(SLIP_RESETS)}, got "
                             f"{reset!r}")
    return capped_ft, displacement


def rolling_resistance(rolling_displacement, u_r, fn, law, time_step):
    """The rolling resistance of Ai, Chen, Rotter and Ooi (2011, Powder
    Technology 206: the elastic-plastic spring-dashpot model, EPSD) in its
    force form: the tangential law's spring ``kt``, dashpot ``gt`` and cap,
    with the rolling friction mu_r for mu and the "spring" reset, on the
    rolling velocity u_r = R_r (w_i - w_j) (the conventions at the top of
    the module, where its angular form is written):

        dr <- dr + u_r time_step,   fr = -kt dr - gt u_r,   |fr| <= mu_r fn,
        when capped: dr = -sign(fr) min(mu_r fn / kt, |dr|).

    The couple on grain i is R_r fr (``Simulation._rolling_couples``).  Contacts whose
    law has mu_r = 0 get fr = 0 and dr = 0, as that law alone keeps them.

    Parameters
    ----------
    rolling_displacement : dr before this step, m.  u_r : m/s.  fn : the
        normal force, N.  law : ``ContactLaw`` (kt, gt, rolling_friction:
        one value or one per contact).  time_step : s.

    Returns
    -------
    fr : the rolling force, N (the couple over R_r); displacement : the new dr, m.
    """
    return spring_dashpot_coulomb_tangential_force(
        rolling_displacement, u_r, fn, law.kt, law.gt, law.rolling_friction, time_step,
        "spring")


def rolling_velocity(spin_a, spin_b, rolling_radius, wall_spin, ng):
    """u_r = R_r (w_a - w_b) (q,) m/s, for contacts in block order (the ``ng``
    grain pairs first) whose bodies spin at ``spin_a`` and ``spin_b`` (q,),
    rad/s (a segment's row of the bodies' spins is 0: ``body_velocities``),
    where a wall contact's partner turns at ``wall_spin``, the wall's angular
    velocity (rad/s, one or one per wall contact).  ``rolling_radius`` (q,)
    R_r, m."""
    relative = spin_a - spin_b
    relative[ng:] -= wall_spin
    return rolling_radius * relative


def rolling_radii(r, a, b, ng):
    """R_r (q,) m of contacts in block order: r_a r_b / (r_a + r_b) for the
    ``ng`` grain pairs (a, b), then r_a for the wall contacts (a wall's
    radius is infinite)."""
    radius = r.take(a)
    partner = r.take(b[:ng])
    radius[:ng] *= partner / (radius[:ng] + partner)
    return radius


# -- heat conduction (a scene with temperatures: ``Simulation(temperature=...)``)

# The solid fraction of a bed of disks, for its area in bed_heat_transfer: 2D
# random close packing of polydisperse disks, 0.82-0.84 (Berryman 1983, Phys.
# Rev. A 27); a flowing bed dilates a little below it.
BED_PACKING = 0.82


def softened_conductivity(conductivity, kn_dem, kn_material):
    """The conductivity (W/(m K)) that gives a run at the softened Hertz
    stiffness ``kn_dem`` the contact conductances of a material of stiffness
    ``kn_material``: at a given force a = sqrt(R* overlap) grows as
    kn^(-1/3), so k (kn_dem / kn_material)^(1/3)."""
    return conductivity * (kn_dem / kn_material) ** (1.0 / 3.0)


def contact_conductance(overlap, radius, conductivity):
    """The conductance G of contacts (W/K per metre of depth: Q = G dT, W/m),
    LAMMPS' ``heat radius`` law (pair granular), Q = 2 k a dT: the Hertz
    contact radius a = sqrt(R* overlap) and the harmonic mean k of the two
    bodies' conductivities (W/(m K); LAMMPS takes one coefficient per pair
    of types, which this mean gives for equal k).  ``overlap`` (q,) m,
    ``radius`` (q,) R* (m: r_i r_j / (r_i + r_j), r_i against a wall,
    ``rolling_radii``), ``conductivity`` ((q,), (q,)): each contact's two
    bodies' k (a wall's: that of the grain, unless given its own)."""
    k_a, k_b = conductivity
    mean = 2.0 * k_a * k_b / np.where(k_a + k_b > 0, k_a + k_b, 1.0)
    return 2.0 * mean * np.sqrt(radius * np.maximum(overlap, 0.0))

def _some(value):
    """Whether a law's value (one float, or one per contact) is nonzero
    anywhere: a term that is zero everywhere is left out, as a lone run of
    that law leaves it out."""
    return bool(value.any()) if type(value) is np.ndarray else value != 0


def _positive_everywhere(value):
    """Whether a law's value (one float, or one per contact) is > 0
    everywhere (a reduction, cheaper than the masks it saves)."""
    return value.min(initial=1.0) > 0 if type(value) is np.ndarray else value > 0


def _choices(choice, mask):
    """(value, where) for each value of a choice that is one string, or one
    per contact (q,): where it is that value and ``mask`` (None: every
    contact; then ``where`` is None for a choice of one string)."""
    if isinstance(choice, str):
        return [(choice, mask)]
    return [(value, (choice == value) if mask is None else mask & (choice == value))
            for value in np.unique(choice)]


def tangential_energy_balance(ft, u_t, time_step, kt, old, new, dot=np.dot):
    """The tangential law's energy balance over a step, J: the work of its
    force on the slip plus the change of its springs' energy,

        sum of  ft u_t time_step + kt (dt_new^2 - dt_old^2) / 2

    over the contacts, for the forces ft (N) and slips u_t (m/s) of the step
    and the springs' displacements old and new (m).  ``dot(a, b)`` makes the
    sum of a b: ``np.dot`` over all (the default), or ``np.multiply`` for
    each contact's own (``SceneIndex.reduce_by_scene`` sums those per scene,
    as ``Simulation`` counts ``law_energy``).  A passive law makes it <= 0
    (what the dashpot and the sliding take); > 0 is energy the law created
    (the brief's reset of a light contact sliding fast; the "spring" reset
    never creates any)."""
    return time_step * dot(ft, u_t) + 0.5 * kt * (dot(new, new) - dot(old, old))


def contact_solve(c, dv, param, dt, slip_reset="brief"):
    """Solve one contact: return its normal and tangential force components.

    Parameters
    ----------
    c : a contact record ``[kind, [i, j], [dn, dt], normal, force]``; its
        tangential displacement ``c[2][1]`` and force ``c[4]`` are updated.
    dv : (2,) velocity of grain i's contact point minus that of j, m/s.
    param : ``[[kn, gn], [kt, gt, mu]]``.
    dt : time step, s.
    slip_reset : the spring's reset when capped, "brief" (the brief's) or
        "spring" (``SLIP_RESETS``).

    Returns
    -------
    fn : float >= 0, ft : float (along t = (-n_y, n_x)), N.
    """
    law = _list_api_law(param, slip_reset)
    dt = _check_time_step(dt)
    if not _is_record(c):
        raise ValueError(f"c must be a contact record [kind, [i, j], [dn, dt], normal, force]"
                         f" (arrays of 2 floats), got {c!r}")
    normal = np.asarray(c[3], dtype=float).reshape(1, 2)
    _check_record_geometry(np.array([float(c[2][0])]), normal, "c")
    dv = np.asarray(dv, dtype=float)
    if dv.shape != (2,):
        raise ValueError(f"dv must be an array of 2 floats, got shape {dv.shape}")
    if not np.isfinite(dv).all():
        raise ValueError(f"dv must be finite, got {dv}")
    # The projection and force vector of solve_contacts, on one row; dv is
    # already the contact points' velocity, so no spin term.
    u_n, u_t = normal_tangential(dv.reshape(1, 2), normal, 0.0)
    fn, ft, displacement = hertz_kelvin_voigt_coulomb(
        np.array([-float(c[2][0])]), np.array([float(c[2][1])]), u_n, u_t, law, dt)
    c[2][1] = float(displacement[0])
    c[4] = contact_force_vectors(normal, fn, ft)[0]
    return float(fn[0]), float(ft[0])


def _list_api_law(param, slip_reset):
    """The ``ContactLaw`` of the list API's ``param`` and ``slip_reset``;
    refused with rolling resistance, whose history the brief's record
    ``[kind, [i, j], [dn, dt], normal, force]`` has no field for."""
    law = ContactLaw.from_param(param, slip_reset)
    if law.rolling_friction != 0:
        raise ValueError(f"rolling_friction = {law.rolling_friction}: rolling resistance keeps "
                         f"a rolling displacement per contact that the brief's contact record "
                         f"[kind, [i, j], [dn, dt], normal, force] has no place for; step it "
                         f"with Simulation (not the list API, brief_api), or leave it 0")
    return law


def hertz_contact_time(kn, effective_mass, impact_speed):
    """Duration of an undamped Hertz impact (m* x'' = -kn x^1.5), s.

    t_c = 3.2181 (m*/kn)^(2/5) v^(-1/5), the constant being
    (4/5) (5/4)^(2/5) sqrt(pi) Gamma(2/5) / Gamma(9/10).
    """
    return HERTZ_TIME_CONSTANT * (effective_mass / kn) ** 0.4 * impact_speed ** -0.2


# t_c = 2 (delta_max / v) int_0^1 du / sqrt(1 - u^(5/2)), the integral being
# (2/5) B(2/5, 1/2): t_c = (4/5) (5/4)^(2/5) sqrt(pi) Gamma(2/5)/Gamma(9/10) ...
HERTZ_TIME_CONSTANT = (0.8 * 1.25 ** 0.4 * math.sqrt(math.pi)
                       * math.gamma(0.4) / math.gamma(0.9))


def hertz_max_overlap(kn, effective_mass, impact_speed):
    """Largest overlap of an undamped Hertz impact, (5 m* v^2 / (4 kn))^(2/5), m."""
    return (1.25 * effective_mass * impact_speed ** 2 / kn) ** 0.4


def restitution(kn, gn, effective_mass, impact_speed, steps=2000):
    """Normal restitution of a Hertz + linear-dashpot impact, by integrating
    m* x'' = -max(0, kn x^1.5 + gn x') (x the overlap) with velocity Verlet.

    e depends only on beta = gn kn^(-2/5) m*^(-3/5) v^(-1/5).
    """
    if gn == 0:
        return 1.0
    tc = hertz_contact_time(kn, effective_mass, impact_speed)
    h = tc / steps
    x, u = 0.0, float(impact_speed)  # overlap and its rate
    a = 0.0
    for _ in range(100 * steps):
        u_half = u + 0.5 * h * a
        x += h * u_half
        if x <= 0.0:
            return min(1.0, -u_half / impact_speed)
        a = -max(0.0, kn * x ** 1.5 + gn * u_half) / effective_mass
        u = u_half + 0.5 * h * a
    return 0.0


def dashpot_for_restitution(e, kn, effective_mass, impact_speed):
    """The normal viscosity gn (N s/m) giving restitution ``e`` at the given
    impact speed and effective mass (bisection on ``restitution``)."""
    if not 0 < e <= 1:
        raise ValueError(f"restitution must be in (0, 1], got {e!r}")
    for name, value in (("kn", kn), ("effective_mass", effective_mass),
                        ("impact_speed", impact_speed)):
        _check_setting(name, value, positive=True)
    if e == 1:
        return 0.0
    scale = kn ** 0.4 * effective_mass ** 0.6 * impact_speed ** 0.2  # gn of beta = 1
    lo, hi = 0.0, scale
    while restitution(kn, hi, effective_mass, impact_speed, 1000) > e:
        hi *= 2.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if restitution(kn, mid, effective_mass, impact_speed, 1000) > e:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def linearised_normal_stiffness(kn, effective_mass, impact_speed):
    """Slope d fn / d overlap = 1.5 kn sqrt(overlap) of the Hertz law at the
    largest overlap of an undamped impact (``hertz_max_overlap``), N/m."""
    return 1.5 * kn * math.sqrt(hertz_max_overlap(kn, effective_mass, impact_speed))


def tangential_stiffness(kn, effective_mass, impact_speed, ratio=2.0 / 7.0):
    """A tangential spring kt (N/m) of ``ratio`` times the linearised normal
    stiffness of an impact.  2/7 is the classic ratio that gives spheres equal
    normal and tangential periods (their contact point has a tangential mass
    2 m*/7); for disks (tangential mass m*/3) the tangential period is then
    sqrt(7/6) = 1.08 times the normal one, so neither limits dt much more."""
    return ratio * linearised_normal_stiffness(kn, effective_mass, impact_speed)


def contact_parameters(kn, effective_mass, impact_speed=1.0, e=0.5, mu=0.5, gn=None,
                       kt=None, gt=None):
    """The brief's ``param`` ``[[kn, gn], [kt, gt, mu]]``, with the values not
    given derived from one reference impact (effective mass m*, kg/m, at
    ``impact_speed``, m/s): gn for a normal restitution ``e``
    (``dashpot_for_restitution``), kt = 2/7 of the linearised normal
    stiffness (``tangential_stiffness``), gt = gn/2.  millRun's defaults are
    these for two grains of the mean radius at 1 m/s."""
    if gn is None:
        gn = dashpot_for_restitution(e, kn, effective_mass, impact_speed)
    if kt is None:
        kt = tangential_stiffness(kn, effective_mass, impact_speed)
    if gt is None:
        gt = 0.5 * gn
    return [[kn, gn], [kt, gt, mu]]


def stable_time_step(kn, kt, effective_mass, impact_speed, fraction=1.0 / 30.0):
    """A time step ``fraction`` of the shortest contact time scale, s.

    The Hertz contact time at ``impact_speed`` and, when kt > 0, the period of
    the tangential spring on a disk pair, 2 pi sqrt(m*/(3 kt)) (a disk's
    contact point has an effective tangential mass m*/3).
    """
    tc = hertz_contact_time(kn, effective_mass, impact_speed)
    if kt > 0:
        tc = min(tc, 2.0 * math.pi * math.sqrt(effective_mass / (3.0 * kt)))
    return fraction * tc


# ------------------------------------------------------------------ forces ---

def solve_contacts(c, v, omega, r, s, param, dt, slip_reset="brief"):
    """Solve every contact and sum the forces and torques on the grains.

    Parameters
    ----------
    c : list of contact records; each record's tangential displacement and
        force are updated (as ``contact_solve`` does for one).
    v : (n, 2) velocities, m/s.  omega : (n,) or (n, 1) spins, rad/s.
    r : (n,) radii, m.  s : list of segments.
    param : ``[[kn, gn], [kt, gt, mu]]``.  dt : time step, s.
    slip_reset : the spring's reset when capped, "brief" (the brief's) or
        "spring" (``SLIP_RESETS``).

    Returns
    -------
    f : (n, 2) contact forces, N/m.  t : torques, N m/m, in omega's shape:
    (n,), or (n, 1) as the brief writes it, so that ``omega + dt * t / I``
    keeps its shape.
    """
    law = _list_api_law(param, slip_reset)
    dt = _check_time_step(dt)
    r = _check_radii(r)
    n = len(r)
    v = np.asarray(v, dtype=float)
    omega = np.asarray(omega, dtype=float)
    if v.shape != (n, 2):
        raise ValueError(f"v must have shape ({n}, 2) for {n} radii, got {v.shape}")
    if omega.shape not in ((n,), (n, 1)):
        raise ValueError(f"omega must have shape ({n},) (or ({n}, 1)) for {n} radii, got "
                         f"{omega.shape}" + (f" = ({omega.size},)" if omega.ndim > 1 else ""))
    spin = omega.reshape(-1)
    _check_finite_rows("v", v)
    _check_finite_rows("omega", spin)
    _, seg_velocity = segment_arrays(s)
    contacts = contact_arrays(c, forces=False, shared_normals=True)
    _check_contact_indices(contacts.kind, contacts.i, contacts.j, n, len(seg_velocity))
    _check_record_geometry(contacts.dn, contacts.normal, "c")
    # Work in block order, the grain pairs first: the order the fast path
    # keeps, so that both sum the forces in the same order.
    gi, wi = _indices(contacts.kind == GRAIN), _indices(contacts.kind != GRAIN)
    order = np.concatenate([gi, wi])
    a, b = contacts.i.take(order), contacts.j.take(order)
    normal = _take(contacts.normal, order)
    dn = contacts.dn.take(order)
    ng = len(gi)
    u_n, u_t, arm_a, arm_b = relative_velocity(a, b, ng, normal, dn, v, spin, r, seg_velocity,
                                               law.lever_arm)
    fn, ft, displacement = hertz_kelvin_voigt_coulomb(
        -dn, contacts.displacement.take(order), u_n, u_t, law, dt)
    wrench, torque_j = contact_wrenches(normal, fn, ft, arm_a, arm_b, ng)
    force = wrench[:2].T
    record_force = np.empty((len(c), 2))
    record_force[order] = force
    record_displacement = np.empty(len(c))
    record_displacement[order] = displacement
    for rec, d, fv in zip(c, record_displacement.tolist(), record_force):
        rec[2][1] = d
        rec[4] = fv
    f, torque = sum_wrenches(n, a, wrench, b[:ng], torque_j)
    return f, torque.reshape(omega.shape)


def relative_velocity(a, b, ng, normal, dn, v, w, r, seg_velocity, arms="overlap"):
    """Normal and tangential relative velocities of the contact points, and
    the contacts' lever arms, for contacts in block order: the ``ng`` grain
    pairs (i, j) = (a[:ng], b[:ng]), then the grain-segment pairs
    (g, k) = (a[ng:], b[ng:]).  Each contact point is the middle of the
    overlap, reached from grain i by the lever arm r_i + dn/2 along -n and
    from grain j by r_j + dn/2 along +n (see the conventions):

        dv = v_i - v_j - ((r_i + dn/2) w_i + (r_j + dn/2) w_j) t,
        dv = v_g - v_k - (r_g + dn/2) w_g t.

    Parameters
    ----------
    a, b : (q,) contact indices; normal : (q, 2); dn : (q,) signed gaps, m.
    v : (n, 2) m/s, w : (n,) rad/s, r : (n,) m of the grains.
    seg_velocity : (nseg, 2), m/s.  arms : the law's ``lever_arm``
    ("overlap", the above; or "radius", LAMMPS': ``_relative_velocity``).

    Returns
    -------
    u_n, u_t : (q,) m/s; arm_a : (q,) torques' lever arms of grains a, arm_b :
    (ng,) of grains b[:ng], m.
    """
    n = len(r)
    partner = np.concatenate([b[:ng], b[ng:] + n])
    radius = np.concatenate([r, np.zeros(len(seg_velocity))])
    u_n, u_t, arm_a, arm_b, *_ = _relative_velocity(
        a, partner, normal, dn, *body_velocities(v, w, seg_velocity), radius, ng, arms)
    return u_n, u_t, arm_a, arm_b[:ng]


def body_velocities(v, w, seg_velocity):
    """The velocities (n + nseg, 2) and spins (n + nseg,) of every body,
    grains then segments (a segment does not spin): the tables
    ``_relative_velocity`` gathers both partners of every contact from, so
    that grain pairs and wall contacts go through one set of calls."""
    n = len(v)
    velocities = np.concatenate([np.asarray(v, dtype=float).reshape(n, 2), seg_velocity])
    spins = np.zeros(len(velocities))
    spins[:n] = w
    return velocities, spins


def _relative_velocity(a, partner, normal, dn, velocities, spins, radius, ng,
                       arms="overlap"):
    """``relative_velocity`` on the tables of every body (``body_velocities``):
    grain a (q,) and its partner (q,), a row of the tables (n + k for segment
    k), with the bodies' radii (n + nseg,) (0 for a segment), the first
    ``ng`` contacts grain pairs.  Returns u_n, u_t, the lever arms of the
    torques of both (q,) (a segment's multiplies its zero spin), the
    partners' velocities (q, 2) and both bodies' spins (q,), (q,).

    ``arms`` (``LEVER_ARMS``, one, or one per contact): "overlap", the
    middle of the overlap for the velocity and the torques (r + dn/2, the
    conventions); "radius", LAMMPS' and LIGGGHTS' arms: the contact points'
    velocities at the grains' surfaces (r), the torques of grain pairs at
    the middle of the overlap (which keeps their angular momentum) and of
    wall contacts at the radius (r)."""
    velocity_b = _take(velocities, partner)
    dv = _take(velocities, a) - velocity_b
    arm_a = lever_arm(radius, a, dn)
    arm_b = lever_arm(radius, partner, dn)
    spin_a, spin_b = spins.take(a), spins.take(partner)
    spin = arm_a * spin_a + arm_b * spin_b
    for rule, where in _choices(arms, None):
        if rule == "radius":   # (where: None for every contact)
            radius_a = radius.take(a)
            at_surface = radius_a * spin_a + radius.take(partner) * spin_b
            walls = np.arange(len(a)) >= ng
            if where is None:
                spin = at_surface
            else:
                np.copyto(spin, at_surface, where=where)
                walls &= where
            np.copyto(arm_a, radius_a, where=walls)
        elif rule != "overlap":
            raise ValueError(f"lever_arm must be one of {', '.join(LEVER_ARMS)}, got {rule!r}")
    return (*normal_tangential(dv, normal, spin), arm_a, arm_b, velocity_b, spin_a, spin_b)


def lever_arm(r, grains, dn):
    """The lever arms r + dn/2 (m) from the centres of ``grains`` to their
    contacts' points, the middle of each overlap (dn < 0): the one place of
    the rule that the torques, the contact points' velocity and the motor
    torque (``contact_points``) share (see the conventions)."""
    return r.take(grains) + 0.5 * dn


def normal_tangential(dv, normal, spin):
    """u_n = dv.n and u_t = dv.t - spin (q,), for relative velocities dv
    (q, 2), normals (q, 2) and the spin part
    r_i w_i + r_j w_j (q,) or 0."""
    nx, ny = normal[:, 0], normal[:, 1]
    u_n = dv[:, 0] * nx + dv[:, 1] * ny
    u_t = dv[:, 1] * nx - dv[:, 0] * ny - spin
    return u_n, u_t


def contact_force_vectors(normal, fn, ft, out=None):
    """The force on grain i, fn*n + ft*t with t = (-n_y, n_x), (q, 2), N/m:
    the transposed view of its components (2, q), written into ``out``
    (2, q) when given (contiguous rows: see ``contact_wrenches``)."""
    nx, ny = normal[:, 0], normal[:, 1]
    force = np.empty((2, len(normal))) if out is None else out
    np.subtract(fn * nx, ft * ny, out=force[0])
    np.add(fn * ny, ft * nx, out=force[1])
    return force.T


def contact_wrenches(normal, fn, ft, arm_a, arm_b, ng):
    """What each contact does to its grains: the force components f_x, f_y
    and the torque on grain i, as rows (3, q), and the torque on grain j of
    the grain pairs.  (Rows, not columns: their writes and ``sum_wrenches``'
    sums run over contiguous memory, which counts from a few thousand
    contacts up.)

    Parameters
    ----------
    normal : (q, 2); fn, ft : (q,) force components, N/m; arm_a : (q,) lever
        arms of grains i; arm_b : (ng,) or longer, those of the grains j of
        the grain pairs, the first ng contacts, m.

    Returns
    -------
    wrench : (3, q) the force fn*n + ft*t on grain i and its torque
    -(r_i + dn/2) ft; torque_j : (ng,) the torque -(r_j + dn/2) ft on grain j
    of each grain pair (the force on j is minus i's).
    """
    wrench = np.empty((3, len(normal)))
    contact_force_vectors(normal, fn, ft, out=wrench[:2])
    np.multiply(-arm_a, ft, out=wrench[2])
    return wrench, -arm_b[:ng] * ft[:ng]


def sum_wrenches(n, a, wrench, j, torque_j):
    """Add up the contacts' forces and torques on the n grains, one
    np.bincount per component and side (each sums in contact order).

    Parameters
    ----------
    a : (q,) the grains i of the contacts; wrench : (3, q) ``contact_wrenches``'
        rows.  j : (ng,) the grains j of the grain pairs, the first ng
        contacts; torque_j : (ng,) their torques.

    Returns the net force (n, 2), N/m, and torque (n,), N m/m, of each grain.
    """
    if wrench.shape[1] == 0:  # (np.bincount of nothing is an integer array)
        return np.zeros((n, 2)), np.zeros(n)
    ng = len(j)
    force = np.empty((n, 2))
    for axis in (0, 1):  # the force on j is minus that on i
        np.subtract(np.bincount(a, wrench[axis], n), np.bincount(j, wrench[axis, :ng], n),
                    out=force[:, axis])
    return force, np.bincount(a, wrench[2], n) + np.bincount(j, torque_j, n)


def wall_power(force, velocity, scenes, grains, couples=None):
    """Power of moving segments on the grains they push, sum F.v_segment,
    W/m, per scene (K,): the wall contacts' forces (q, 2), their segments'
    velocities (q, 2) and grains (q,), summed by the ``SceneIndex``
    ``scenes`` (``sum_by_scene``).  With rolling resistance, ``couples``
    (M, omega): the couples (q,) on the grains and each scene's wall spin
    (K,), whose power omega sum M joins it (a couple M does work M omega on a
    body turning at omega, and the wall takes -M)."""
    power = scenes.sum_by_scene(force * velocity, grains)
    if couples is not None:
        power += couples[1] * scenes.sum_by_scene(couples[0], grains)
    return power


def _first_wall(contacts):
    """Index of the first wall contact of ``Contacts`` kept in block order
    (grain pairs, then grain-segment pairs: the order of ``detect_contacts``
    and of ``Simulation``)."""
    return int(contacts.kind.searchsorted(WALL))  # the method: no Python wrapper


# ------------------------------------------------------------- integration ---

def step_lists(x, v, w, r, mass, inertia, s, c, param, dt, gravity=(0.0, -9.81),
               force=None, torque=None, s_next=None, slip_reset="brief"):
    """One velocity-Verlet step driven by the brief's list functions only.

    The reference loop for ``Simulation``: drift, ``detect_contacts``, then
    ``solve_contacts`` with the half-step velocities.

    Parameters
    ----------
    x, v, w : (n, 2), (n, 2), (n,) arrays, updated in place.
    r, mass, inertia : (n,) radii (m), masses (kg/m), inertias (kg m).
    s : segments at the start of the step.  s_next : segments at its end
        (default ``s``: a fixed boundary).
    c : the contact list of the previous step.
    force, torque : forces (n, 2) and torques (n,) of the previous step; None
        computes them (first step).  slip_reset : as ``solve_contacts``'.

    Returns
    -------
    c, force, torque : the new contact list, forces (n, 2) and torques (n,).
    """
    terms = _kick_terms(mass, inertia, gravity)
    h = 0.5 * dt
    if force is None:
        # Forces of the starting state, on a copy of the contacts so that
        # they do not advance the tangential history (as in Simulation).
        first = []
        detect_contacts(first, c, x, r, s)
        c = [[k, list(ij), list(d), nrm, frc] for k, ij, d, nrm, frc in first]
        force, torque = solve_contacts(first, v, w, r, s, param, dt, slip_reset)
    _kick_lists(v, w, force, torque, terms, h)
    x += dt * v
    s = s if s_next is None else s_next
    new = []
    detect_contacts(new, c, x, r, s)
    force, torque = solve_contacts(new, v, w, r, s, param, dt, slip_reset)
    _kick_lists(v, w, force, torque, terms, h)
    return new, force, torque


def _kick_terms(mass, inertia, gravity):
    """Per-grain factors of a velocity kick, 1/m, 1/I and g, as arrays of the
    velocities' shapes (element-wise, not broadcast: see speed idioms);
    ``gravity`` (2,), or (n, 2) one row per grain."""
    n = len(mass)
    gravity = np.asarray(gravity, dtype=float)
    return (np.repeat(1.0 / mass, 2).reshape(n, 2), 1.0 / inertia,
            gravity.copy() if gravity.ndim == 2 else np.tile(gravity, (n, 1)))


def _kick(velocity, load, inverse_inertia, gravity, h, scratch=None):
    """Half a velocity-Verlet kick, in place: velocity += h (load/inertia + g),
    that is v += h (f/m + g) and, without gravity (None), w += h t/I; h a
    float or one per row (the velocity's shape: scenes of several time
    steps); in the buffer ``scratch`` when given (the fast path's, which
    allocates nothing)."""
    if scratch is None:
        scratch = load * inverse_inertia
    else:
        np.multiply(load, inverse_inertia, out=scratch)
    if gravity is not None:
        scratch += gravity
    scratch *= h
    velocity += scratch


def _grain_steps(dt, n):
    """The fast path's per-grain steps (dt, dt/2 for the velocities, dt/2
    for the spins) from ``dt``, a float or (n,) each grain's: floats, or
    arrays of the shapes they multiply, (n, 2), (n, 2), (n,) (element-wise,
    not broadcast: see speed idioms)."""
    if type(dt) is not np.ndarray:
        return dt, 0.5 * dt, 0.5 * dt
    h = 0.5 * dt
    return np.repeat(dt, 2).reshape(n, 2), np.repeat(h, 2).reshape(n, 2), h


def _kick_lists(v, w, force, torque, terms, h):
    inv_mass, inv_inertia, gravity = terms
    _kick(v, force, inv_mass, gravity, h)
    _kick(w, torque, inv_inertia, None, h)


class Boundary:
    """The walls of a ``Simulation``: segments that turn about the origin at
    ``omega`` (or stay in place with the rotation's velocity, the brief's way),
    scene by scene: each scene's walls turn about the origin (its own axis) at
    its own speed, and vertices, sides and corners are found per scene (an
    ensemble's scenes lie on top of each other).

    ``segments``: records ``[[p1, p2], [vx, vy]]`` or their ends as an
    (nseg, 2, 2) array.  ``omega`` (K,) rad/s and ``rotates`` (K,) bool: each
    scene's.  ``scenes``: the ``SceneIndex``.

    Attributes
    ----------
    ends0 : (nseg, 2, 2) the segments at time 0, m.
    ends : (nseg, 2, 2) the segments now (``ends0`` turned by omega*time where
        they turn), m.  x, y : (nseg, 2) their ends' coordinates [start, end].
    velocity : (nseg, 2) omega x midpoint of each segment, m/s (updated in
        place: ``Simulation`` keeps it as rows of its tables of velocities).
    vertex : (nseg, 2) vertex ids of the segment ends (``_vertex_ids``).
    inside_side : (nseg,) +1 where a segment's left side is inside, -1 where
        it is outside, or None for an open boundary (``_inside_sides``).
    omega : (K,) rad/s.  turning : (K,) whether each scene's segments turn.
    rotates : whether any segment turns.  moves : whether any segment moves
    (omega != 0).  radius : the largest distance of a segment end from the
    origin, m.
    """

    def __init__(self, segments, omega, rotates, time, scenes):
        self.ends0 = _segment_ends(segments)
        self.scenes = scenes
        self.omega = np.asarray(omega, dtype=float)
        # Each scene's turn rate: its angular velocity where its segments
        # turn, 0 where they stay in place.
        self._turn_rate = np.where(np.asarray(rotates, dtype=bool), self.omega, 0.0)
        self.turning = self._turn_rate != 0.0
        self.rotates = bool(self.turning.any())
        self.moves = bool(self.omega.any())
        # The ends' coordinates, each (nseg, 2) [start, end] and contiguous:
        # a turn is then six calls on whole arrays (``rotate_points``' formula).
        self._x0, self._y0 = self.ends0[:, :, 0].copy(), self.ends0[:, :, 1].copy()
        self.x, self.y, self._ends = self._x0, self._y0, self.ends0.copy()
        self._segment_omega = self.omega.take(scenes.of_segment)
        self.velocity = _rigid_velocity(self.ends0, self._segment_omega)
        self.turn_to(time)
        self.vertex, self.inside_side = self._corners_and_sides()
        self.radius = boundary_radius(self.ends)
        reach = (np.hypot(self.ends0[..., 0], self.ends0[..., 1]).max(axis=1)
                 if len(self.ends0) else np.zeros(0))
        # Each scene's fastest wall point's speed, m/s (``travel``).
        self._sweep_speed = np.zeros(scenes.count)
        np.maximum.at(self._sweep_speed, scenes.of_segment,
                      reach * np.abs(self._turn_rate.take(scenes.of_segment)))

    def _corners_and_sides(self):
        """``_vertex_ids`` and ``_inside_sides``, scene by scene (an
        ensemble's scenes share their vertices' coordinates, not their
        vertices); no side (None) unless every scene's walls are closed."""
        scenes = self.scenes
        vertex = np.zeros((len(self.ends), 2), dtype=np.intp)
        side = np.zeros(len(self.ends))
        closed = len(self.ends) > 0
        for s in range(scenes.count):
            rows = scenes.segments(s)
            if rows.start == rows.stop:
                continue
            ends = self.ends[rows]
            ids = _vertex_ids(ends)
            vertex[rows] = ids + (vertex.max() + 1 if s else 0)
            sides = _inside_sides(ends, ids)
            closed = closed and sides is not None
            if sides is not None:
                side[rows] = sides
        return vertex, side if closed else None

    @property
    def ends(self):
        """(nseg, 2, 2) the segments now, m (assembled when asked for)."""
        if self._ends is None:
            self._ends = np.stack([self.x, self.y], axis=-1)
        return self._ends

    def turn_to(self, time):
        """Put turning segments where they are at each scene's ``time`` (K,), s."""
        if not self.rotates:
            return
        # Each scene's angle, one cosine and sine per scene, at its segments'
        # ends (the same numbers as a scene alone computes).
        c, s = self.scenes.rotation_at_segment_ends(self._turn_rate, time)
        self.x, self.y = c * self._x0 - s * self._y0, s * self._x0 + c * self._y0
        self._ends = None
        _rigid_velocity((self.x, self.y), self._segment_omega, out=self.velocity)

    def axes(self, segments):
        """``segment_axes`` of the segments (q,) where they are now."""
        return _axes_of(_take(self.x, segments), _take(self.y, segments))

    def travel(self, duration):
        """An upper bound of how far any wall point moves in each scene's
        ``duration`` (K,), s: the longest arc of a scene's farthest point, m
        (0 for fixed segments)."""
        if not self.rotates:
            return 0.0
        return float((self._sweep_speed * np.abs(duration)).max())

    def records(self):
        """The segments now as the brief's records ``[[p1, p2], [vx, vy]]``."""
        return [[[e[0].copy(), e[1].copy()], list(vel)]
                for e, vel in zip(self.ends, self.velocity.tolist())]


class NeighbourList:
    """The contact candidates of a ``Simulation`` (a Verlet list): grain pairs
    (i, j) closer than r_i + r_j + skin, then grain-segment pairs (g, k)
    closer than r_g + skin, with the tangential displacement of each, and
    what every step needs of them prepared once.

    Built at positions ``x_built`` and step ``step_built`` (of the
    simulation's count); valid while no
    grain has moved more than skin/2 and the walls less than the rest of the
    skin (``needs_rebuild``).  A candidate's tangential displacement is
    carried over from ``history`` (``Contacts``, or (kind, i, j, dt)) at build
    time, kept while it touches and zeroed as soon as it stops, so the
    physics does not depend on the skin.  ``scenes``: the ``SceneIndex``
    (grains and segments pair only within a scene).

    Attributes
    ----------
    kind, a, b : (p + pw,) the candidates as contact identities, the p grain
        pairs first (block order): ``contacts(rows)`` gathers rows of them.
    i, j : (p,) grain pairs, i < j (views of a, b).  g, k : (pw,) grain-segment
        pairs (views).
    partner : (p + pw,) the row of b in the simulation's tables of body
        velocities (``body_velocities``): j, or n + k for segment k.
    radius_sum : (p + pw,) r_i + r_j, then r_g, m.
    corners : the grain-segment pairs' ``corner_table``.
    axes : ``segment_axes`` of the segments k (for fixed segments).
    displacement : (p + pw,) tangential displacements, m.
    rolling, rolling_radius : (p + pw,) rolling displacements (m) and rolling
        radii R_r (m, ``rolling_radii``) with rolling resistance, else None.
    event : (10, p + pw) the candidates' open collision events, a row per
        field, where they are recorded (``CollisionRecorder``: zero where
        none is open; the current contacts' as of the last change of
        contacts, their own in ``Contacts.event``), else None.
    moved : an upper bound of the largest grain displacement since the
        build, m (``moved_by``).
    previous_wall : the rows of the wall contacts at the last step.
    """

    def __init__(self, x, r, boundary, skin, scenes, history=None, step=0, rolling=False):
        self.skin = skin
        n = len(r)
        i, j = grain_pairs(x, r, skin, scenes.of_grain)
        g, k = wall_pairs(x, r, boundary.ends, skin, scenes.of_grain, scenes.of_segment)
        self.grain_pairs = p = len(i)
        self.kind = _kinds(p, len(g))
        self.a, self.b = np.concatenate([i, g]), np.concatenate([j, k])
        self.i, self.j, self.g, self.k = self.a[:p], self.b[:p], self.a[p:], self.b[p:]
        self.partner = np.concatenate([j, k + n])
        self.radius_sum = np.concatenate([r.take(i) + r.take(j), r.take(g)])
        self.corners = corner_table(g, k, boundary.vertex, boundary.ends)
        self.axes = segment_axes(_take(boundary.ends, k))
        self.displacement = np.zeros(len(self.a))
        self.rolling = np.zeros(len(self.a)) if rolling else None
        if history is not None:
            self.displacement = _carried_displacement(history, self.kind, self.a, self.b,
                                                      n, len(boundary.ends))
            if rolling:
                self.rolling = _carried_displacement(history, self.kind, self.a, self.b,
                                                     n, len(boundary.ends), "rolling")
        self.rolling_radius = rolling_radii(r, self.a, self.b, p) if rolling else None
        self.event = None  # (the CollisionRecorder's, where events are recorded)
        self.x_built = x.copy()
        self.step_built = step
        self.moved = 0.0
        self.previous_wall = None

    def moved_by(self, distance):
        """Note that no grain moved more than ``distance`` (m) at this step."""
        self.moved += distance

    def needs_rebuild(self, x, wall_step, step):
        """True when a pair closer than contact may be missing at step
        ``step``: twice the largest grain displacement since the build (two
        grains approaching) plus the walls' travel, at most ``wall_step`` (m)
        a step, exceeds the skin.  The displacements are computed only once
        the bound ``moved`` allows it (a reduction over the grains saved on
        most steps; the answer is the same)."""
        travel = wall_step * (step - self.step_built)
        if 2.0 * self.moved * (1.0 + 1e-9) + travel <= self.skin or len(x) == 0:
            return False
        d = x - self.x_built
        self.moved = math.sqrt(float((d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]).max()))
        return 2.0 * self.moved + travel > self.skin

    def wall_axes(self, boundary):
        """``segment_axes`` of the candidates' segments where they are now."""
        return boundary.axes(self.k) if boundary.rotates else self.axes

    def keep_displacements(self, rows, displacement, rolling=None):
        """Store the advanced tangential (and ``rolling``) displacements of
        the touching candidates ``rows`` and zero the others: a broken
        contact forgets its springs."""
        self.displacement = np.zeros(len(self.a))
        self.displacement.put(rows, displacement)
        if rolling is not None:
            self.rolling = np.zeros(len(self.a))
            self.rolling.put(rows, rolling)

    def carry_wall_history(self, old, vertex, wall, g, k, normal, displacement, first,
                           rolling=None, event=None):
        """Wall contacts (g, k, normal) that start at this step take the
        tangential (and ``rolling``) displacement of the same grain's contact
        that ended on a neighbouring segment (``carry_along_wall``), compared
        with the previous step's contacts ``old``; ``displacement[first:]``
        (and ``rolling[first:]``, and the rows of ``event``, the collision
        events: the event goes on) is updated.  ``wall``: the touching
        candidates' rows; ``vertex``: the boundary's.  Returns the indices
        into ``old`` of the contacts that moved on."""
        previous, self.previous_wall = self.previous_wall, wall
        if previous is not None and previous.tobytes() == wall.tobytes():
            return _NONE  # the same candidates touch the walls as at the last step (bytes: fast)
        old_first = _first_wall(old)
        old_normal = old.normal[old_first:]
        old_history = old.displacement[old_first:]
        columns = [old_history] + ([] if rolling is None else [old.rolling[old_first:]])
        if event is not None:  # (and which contact each one is, to end it)
            columns += [np.arange(old_first, len(old.kind), dtype=float)] + list(
                old.event[old_first:].T)
        if len(columns) > 1:  # every column carried by one search
            old_history = np.stack(columns, axis=1)
        rows, carried = carry_along_wall(g, k, normal, old.i[old_first:], old.j[old_first:],
                                         old_history, lambda ended: _take(old_normal, ended),
                                         vertex)
        if len(columns) == 1:
            displacement[first + rows] = carried
            return _NONE
        if not len(rows):
            return _NONE
        displacement[first + rows] = carried[:, 0]
        if rolling is not None:
            rolling[first + rows] = carried[:, 1]
        if event is None:
            return _NONE
        c = 1 + (rolling is not None)
        event[first + rows] = carried[:, c + 1:]
        return carried[:, c].astype(np.intp)


# -- collision events (``Simulation(collisions=True)``) ---------------------
#
# A contact's event runs from its first step in contact to its first step out
# of it: the lifetime of its tangential history (carried as that is, through
# neighbour-list builds, along a smooth wall and into a resumed run).  Each
# open event is a row of EVENT_FIELDS, summed step by step over the step's
# relative displacement u dt (u at the half step, the velocities that moved
# the grains) times the mean of the force at the two ends of the step, the
# trapezoidal rule: the work of a force sampled once per step, dt f_new u,
# would miss the spring's energy by O(dt / t_c) per impact (a few per cent),
# the trapezoid by O((dt / t_c)^2), as velocity Verlet's own energy error.

EVENT_FIELDS = {
    # field: (unit, meaning); the columns of ``Contacts.event``
    "duration": ("s", "time in contact, the sum of its steps"),
    "impact_energy": ("J/m", "1/2 m* u_n^2 at the first step in contact (m* = m_i m_j / "
                             "(m_i + m_j) for two grains, m_i against a wall)"),
    "normal_energy": ("J/m", "-sum fn u_n dt: the normal force's work on the normal motion, "
                             "what the dashpot took once the contact has ended"),
    "tangential_energy": ("J/m", "-sum ft u_t dt: the tangential force's work on the slip, "
                                 "the spring's energy at the end (lost with it) included"),
    "rolling_energy": ("J/m", "-sum fr u_r dt: the rolling resistance's (0 without it)"),
    "normal_impulse": ("N s/m", "sum fn dt"),
    "archard": ("J/m", "Archard's sum fn |u_t| dt (a wall's worn volume is k_w times it "
                       "over its hardness)"),
    # The forces at the event's last step, the trapezoidal rule's next terms.
    "fn": ("N/m", "the normal force at the last step"),
    "ft": ("N/m", "the tangential force at the last step"),
    "fr": ("N/m", "the rolling force at the last step (0 without rolling resistance)"),
}
(_DURATION, _IMPACT, _NORMAL, _TANGENTIAL, _ROLLING, _IMPULSE, _ARCHARD, _FN, _FT,
 _FR) = range(len(EVENT_FIELDS))
_SUMS = _FN  # the columns before it are sums over the event's steps
# The energies of an event that the contact took from the grains' motion.
DISSIPATION_FIELDS = ("normal_energy", "tangential_energy", "rolling_energy")
# Per boundary segment (``CollisionRecorder.wear``), summed over its wall contacts' steps.
WEAR_FIELDS = {
    "impacts": ("-", "wall events that began on the segment"),
    "normal_energy": ("J/m", "-sum fn u_n dt of its contacts"),
    "shear_work": ("J/m", "-sum ft u_t dt of its contacts: the friction's work on the wall"),
    "archard": ("J/m", "sum fn |u_t| dt of its contacts (Archard's wear law)"),
}
_WEAR_ROWS = [_NORMAL, _TANGENTIAL, _ARCHARD]  # the events' fields of the last three


class CollisionRecorder:
    """The collision events of a ``Simulation`` (``collisions=True``): the
    open ones as rows of ``EVENT_FIELDS`` carried with the contacts' history
    (``NeighbourList.event``, ``Contacts.event``), the closed ones kept until
    ``take`` hands a scene's over, with the boundary's wear per segment
    (``WEAR_FIELDS``) and the contacts' work per scene since then.

    Every quantity is a sum over one contact's steps in step order, or over
    one scene's contacts in the order the scene alone has them, so a scene
    records to the bit what it records alone (in an ensemble, after a
    resume).

    Attributes
    ----------
    rows : (p,) for each contact of the last step (``Simulation.contact``),
        its row among the neighbour list's candidates (-1: not a candidate).
    open : (p,) bool, whether that contact's event is in progress (a start
        state's contacts without a carried event are not), or None: all are
        (after a step).
    closed : the closed events since the last ``take``: a list of (kind, i,
        j, event) chunks, in step order.
    wear : (4, nseg) ``WEAR_FIELDS`` since the last take (a record's is
        (nseg, 4)).  work : (K,) J/m,
        -sum (fn u_n + ft u_t + fr u_r) dt over every contact since then:
        the contacts' share of the energy balance, which the closed events
        and the open ones add up to (``collision_ledger``).
    """

    def __init__(self, mass, scenes, nseg):
        self.mass, self.scenes = mass, scenes
        self.rows, self.open = np.zeros(0, dtype=np.intp), np.zeros(0, dtype=bool)
        self._same = self._rebuilt = False
        self.closed = []
        self.wear = np.zeros((len(WEAR_FIELDS), nseg))
        self._wear_offsets = (nseg * np.arange(len(WEAR_FIELDS)))[:, None]
        self.work = np.zeros(scenes.count)

    def link(self, nl, history, n, nseg):
        """Give a new neighbour list ``nl`` the open events of ``history``
        (``Contacts`` with ``event``, or None), and note each history
        contact's candidate row (``rows``: a rebuild's history is the last
        step's contacts)."""
        nl.event = np.zeros((len(EVENT_FIELDS), len(nl.a)))  # (a row per field: see record)
        self._impact_mass = _impact_mass(self.mass, nl.a, nl.b,
                                         np.arange(len(nl.a)) < nl.grain_pairs)
        self._rebuilt = True
        if history is None or history.event is None or len(history.kind) == 0:
            self.rows = np.full(0 if history is None else len(history.kind), -1, dtype=np.intp)
            return
        self.rows = _positions(_contact_keys(nl.kind, nl.a, nl.b, n, nseg),
                               _contact_keys(history.kind, history.i, history.j, n, nseg))
        found = self.rows >= 0
        nl.event[:, self.rows[found]] = history.event[found].T

    def carried(self, nl, rows, before):
        """The events (q, 10) that the touching candidates ``rows`` carry in
        from the last step, whose contacts were ``before``: its own events
        when they are the same contacts (no gather: a settled bed's usual
        step); else ``nl.event`` brought up to date with them, then gathered.
        (The current contacts' events live in ``Contacts.event``, and go back
        to the candidates' table only when the contacts change.)"""
        self._same = (self.open is None and len(rows) == len(self.rows)
                      and rows.tobytes() == self.rows.tobytes())
        if self._same:
            return before.event
        if self._rebuilt:  # (a new list: some of the last step's contacts may be no candidates)
            known = self.rows >= 0
            nl.event[:, self.rows[known]] = before.event[known].T
            self._rebuilt = False
        else:
            nl.event[:, self.rows] = before.event.T
        return nl.event.take(rows, axis=1).T

    def start(self, rows, event):
        """The start state's contacts are the candidates ``rows`` with
        carried ``event`` (q, 10): those with a duration are open."""
        self.rows, self.open = rows, event[:, _DURATION] > 0

    def record(self, nl, before, rows, ng, a, b, fn, u_n, ft, u_t, time_step, event,
               moved_on, rolling=None):
        """One step of the contacts ``rows`` (the ``ng`` grain pairs first,
        grains ``a``, partners ``b``) with their forces and relative
        velocities: their events (q, 10) on from ``event`` (what they carried
        in, ``carried``; zero rows begin here), the events of ``before`` (the
        last step's ``Contacts``) that ended closed, except ``moved_on``
        (indices into ``before`` whose wall contact moved on to the next
        segment), their rows of ``nl.event`` cleared, the wear and the work
        counted.  ``rolling``: (fr, u_r) with rolling resistance.  Returns
        the events, which the step's ``Contacts`` keeps."""
        q = len(rows)
        before_rows, before_open = self.rows, self.open
        # A step whose contacts are the last step's (``carried``: about half
        # of a flowing bed's steps, most of a settled one's) has no event to
        # begin or end: those searches are skipped.
        same = self._same
        half_step = 0.5 * time_step
        # A row per field (q,) for the arithmetic: the (q, 10) events are the
        # transpose of a (10, q) table (``carried``), so its rows are contiguous.
        fields = event.T
        last = fields[_FN:]  # (the forces of the last step; 0 for a new contact)
        increment = np.empty((_SUMS, q))
        increment[_DURATION] = time_step
        increment[_IMPACT] = 0.0
        np.multiply(fn + last[0], half_step, out=increment[_IMPULSE])
        np.multiply(increment[_IMPULSE], -u_n, out=increment[_NORMAL])
        np.multiply((ft + last[1]) * u_t, -half_step, out=increment[_TANGENTIAL])
        np.multiply(increment[_IMPULSE], np.abs(u_t), out=increment[_ARCHARD])
        work = increment[_NORMAL] + increment[_TANGENTIAL]
        if rolling is None:
            increment[_ROLLING] = 0.0
        else:
            np.multiply((rolling[0] + last[2]) * rolling[1], -half_step,
                        out=increment[_ROLLING])
            work += increment[_ROLLING]
        new = None if same else fields[_DURATION] == 0
        started = _NONE if same else _indices(new)
        if len(started):
            speed = u_n.take(started)
            increment[_IMPACT, started] = 0.5 * self._impact_mass.take(
                rows.take(started)) * speed * speed
        # The sums go on; the forces are this step's.
        table = np.empty((len(EVENT_FIELDS), q))
        np.add(fields[:_SUMS], increment, out=table[:_SUMS])
        table[_FN], table[_FT] = fn, ft
        table[_FR] = 0.0 if rolling is None else rolling[0]
        event = table.T
        # The contacts' work this step, each scene's own sum in its own order.
        self.work += (self.scenes.sum_by_scene(work[:ng], a[:ng])
                      + self.scenes.sum_by_scene(work[ng:], a[ng:]))
        segment = b[ng:]
        if len(segment):
            # Each segment's four sums in its contacts' order (one bincount).
            weights = np.empty((len(WEAR_FIELDS), len(segment)))
            weights[0] = 0.0 if same else new[ng:]
            weights[1:] = increment[_WEAR_ROWS, ng:]
            column = segment + self._wear_offsets
            self.wear += np.bincount(column.ravel(), weights.ravel(),
                                     self.wear.size).reshape(self.wear.shape)
        self.rows, self.open = rows, None
        if same:
            return event
        # The last step's events that do not go on: closed.
        touching = np.zeros(len(nl.a) + 1, dtype=bool)  # (the last: rows of -1)
        touching.put(rows, True)
        ended = ~touching.take(before_rows)
        if before_open is not None:
            ended &= before_open
        if len(moved_on):
            ended[moved_on] = False
            left = before_rows.take(moved_on)
            nl.event[:, left[left >= 0]] = 0.0
        gone = _indices(ended)
        if len(gone):
            self.closed.append((before.kind.take(gone), before.i.take(gone),
                                before.j.take(gone), before.event.take(gone, axis=0)))
            gone = before_rows.take(gone)
            nl.event[:, gone[gone >= 0]] = 0.0
        return event

    def take(self, s, contact):
        """Scene s's record since the last take (its closed events
        renumbered as the scene alone, its segments' wear, its contacts'
        work), which the recorder then forgets: a ``CollisionRecord``.
        ``contact``: the scene's current ``Contacts`` (its open events)."""
        record, self.closed = self.part(s, (self.closed, self.wear, self.work), contact)
        self.wear[:, self.scenes.segments(s)] = 0.0
        self.work[s] = 0.0
        return record

    def state(self):
        """What the scenes go on from (an ``Ensemble``'s snapshot): the closed
        chunks so far, the wear and the work, copied."""
        return list(self.closed), self.wear.copy(), self.work.copy()

    def part(self, s, state, contact=None):
        """Scene s's ``CollisionRecord`` in ``state`` (``state()``), numbered as
        the scene alone, and the other scenes' closed events (one chunk)."""
        closed, wear, work = state
        if closed:
            kind, i, j, event = (np.concatenate(column) for column in zip(*closed))
        else:
            kind = i = j = np.zeros(0, dtype=np.intp)
            event = np.zeros((0, len(EVENT_FIELDS)))
        grains = self.scenes.grains(s)
        mine = (i >= grains.start) & (i < grains.stop)
        others = ~mine
        rest = [(kind[others], i[others], j[others], event[others])] if others.any() else []
        i, j = self.scenes._renumbered(s, kind[mine], i[mine], j[mine], back=True)
        return CollisionRecord(kind[mine], i, j, event[mine],
                               wear[:, self.scenes.segments(s)].T.copy(), float(work[s]),
                               contact), rest

    def carry(self, s, record):
        """Go on with scene s's ``CollisionRecord`` (``part``: what it had
        recorded and not handed over, in the Simulation it continues)."""
        i, j = self.scenes._renumbered(s, record.kind, record.i, record.j)
        if len(record.kind):
            self.closed.append((record.kind, i, j, record.event))
        self.wear[:, self.scenes.segments(s)] += record.wear.T
        self.work[s] += record.work


CollisionRecord = collections.namedtuple("CollisionRecord", "kind i j event wear work open")
CollisionRecord.__doc__ = """A scene's collisions over a frame interval
(``CollisionRecorder.take``): the events closed in it, ``kind``, ``i``, ``j``
(q,) and ``event`` (q, 10) ``EVENT_FIELDS``, each segment's ``wear`` (nseg, 4)
``WEAR_FIELDS``, the contacts' ``work`` (J/m, -sum of (fn u_n + ft u_t +
fr u_r) dt) and ``open``, the scene's ``Contacts`` at its end (their
``event``: the events still open)."""


def _impact_mass(mass, a, b, pair):
    """m* (kg/m) of contacts of grains ``a`` with partners ``b``: m_a m_b /
    (m_a + m_b) where ``pair`` (two grains), m_a against a wall."""
    m = mass.take(a)
    if pair.any():
        partner = mass.take(np.where(pair, b, a))
        m = np.where(pair, m * partner / (m + partner), m)
    return m


def _positions(keys, wanted):
    """The index in ``keys`` (unique) of each of ``wanted``, -1 where absent."""
    out = np.full(len(wanted), -1, dtype=np.intp)
    if len(keys) == 0 or len(wanted) == 0:
        return out
    order = np.argsort(keys, kind="stable")
    sk = keys.take(order)
    pos = np.minimum(sk.searchsorted(wanted), len(sk) - 1)
    found = sk.take(pos) == wanted
    out[found] = order.take(pos[found])
    return out


_NONE = np.zeros(0, dtype=np.intp)  # no rows


# -- heat conduction (``Simulation(thermal=..., temperature=...)``) -----------

Thermal = collections.namedtuple("Thermal", "capacity conductivity wall_temperature "
                                            "wall_conductivity", defaults=(None,))
Thermal.__doc__ = """The thermal properties of a heated scene: each grain's specific heat
``capacity`` (J/(kg K)) and ``conductivity`` (W/(m K)), each (n,) or one
value; each segment's ``wall_temperature`` (K; NaN: adiabatic), (nseg,) or
one value; ``wall_conductivity`` (W/(m K), (nseg,) or one value; None: each
wall contact takes its grain's).  ``Simulation(thermal=..., temperature=T0)``."""


class HeatConduction:
    """Conduction through the contacts of a ``Simulation`` with temperatures
    (Chaudhuri, Muzzio and Tomassone 2006, Chem. Eng. Sci. 61; LAMMPS'
    ``heat radius``, ``contact_conductance``): after each step's forces, a
    grain pair passes Q = G (T_j - T_i) to grain i (and -Q to j), a wall
    contact Q = G_w (T_w - T_i) (none on an adiabatic segment), and

        m c dT/dt = sum of Q,   T <- T + dt sum(Q) / (m c)   (explicit),

    stable while dt sum(G) / (m c) < 1 for every grain, which ``step``
    checks (InstabilityError: the bound and what to change).

    Attributes: capacity (n,) m c, J/K per metre of depth; conductivity
    (n,); wall_temperature (nseg,) (NaN adiabatic), wall_conductivity
    (nseg,); heat_flow (nseg,) the heat each segment gave the grains at the
    last step, W/m; wall_heat (K,) J/m, what the walls gave each scene's
    grains since the start.
    """

    def __init__(self, mass, thermal, n, nseg, scenes, dt):
        capacity, conductivity, wall_t, wall_k = thermal
        c = _per_item("capacity", capacity, n, positive=True)
        self.capacity = mass * c
        self.conductivity = _per_item("conductivity", conductivity, n, low=0.0)
        self.wall_temperature = _per_item("wall_temperature", wall_t, nseg, nan=True,
                                          positive=True)
        self.wall_conductivity = (None if wall_k is None else
                                  _per_item("wall_conductivity", wall_k, nseg, low=0.0))
        self.heat_flow = np.zeros(nseg)
        self.wall_heat = np.zeros(scenes.count)
        self.scenes, self.dt = scenes, dt  # (dt: each scene's, (K,), for wall_heat)
        # What a step can leave out: the harmonic means where every body has
        # one conductivity (the mean is then that value), the walls where
        # none is heated; and dt / (m c), made at the first step.
        conductivities = np.concatenate([self.conductivity, [] if self.wall_conductivity is None
                                         else self.wall_conductivity])
        self._shared_k = (float(conductivities[0]) if len(conductivities)
                          and (conductivities == conductivities[0]).all() else None)
        self._heated_walls = bool(np.isfinite(self.wall_temperature).any())
        self._step_factor = None

    def step(self, temperature, contact, r, dt, steps, time):
        """Advance ``temperature`` (n,) K in place by one step ``dt`` (a float
        or (n,)) through ``contact`` (``Contacts``, block order)."""
        kind, a, b, dn = contact[:4]
        ng = _first_wall(contact)
        if not self._heated_walls:  # (adiabatic walls: only the grain pairs conduct)
            kind, a, b, dn = kind[:ng], a[:ng], b[:ng], dn[:ng]
        partner = b[:ng]
        walls = b[ng:]
        radius = rolling_radii(r, a, b, ng)
        if self._shared_k is not None:
            conductance = 2.0 * self._shared_k * np.sqrt(radius * -dn)
        else:
            k_a = self.conductivity.take(a)
            k_b = np.concatenate([self.conductivity.take(partner),
                                  k_a[ng:] if self.wall_conductivity is None
                                  else self.wall_conductivity.take(walls)])
            conductance = contact_conductance(-dn, radius, (k_a, k_b))
        other = temperature.take(partner)
        if self._heated_walls:
            t_wall = self.wall_temperature.take(walls)
            heated = ~np.isnan(t_wall)
            conductance[ng:] *= heated
            other = np.concatenate([other, np.where(heated, t_wall, 0.0)])
        flow = conductance * (other - temperature.take(a))  # into grain a
        n = len(temperature)
        into = np.bincount(a, flow, n) - np.bincount(partner, flow[:ng], n)
        load = np.bincount(a, conductance, n) + np.bincount(partner, conductance[:ng], n)
        if self._step_factor is None:
            self._step_factor = dt / self.capacity
        ratio = load * self._step_factor
        if n and not ratio.max() < 1.0:
            worst = int(np.argmax(ratio))
            bound = float(self.capacity[worst] / load[worst])
            raise InstabilityError(
                f"step {steps}: the time step {float(np.broadcast_to(dt, (n,))[worst]):.3g} s "
                f"is too large for heat conduction: grain {worst} (heat capacity "
                f"{self.capacity[worst]:.3g} J/K per m, contacts' conductance "
                f"{load[worst]:.3g} W/K per m) needs dt < m c / sum(G) = {bound:.3g} s; lower "
                f"dt, or the conductivity, or raise the heat capacity", steps, worst)
        if self._heated_walls:
            self.heat_flow = np.bincount(walls, flow[ng:], len(self.heat_flow))
            self.wall_heat += self.dt * self.scenes.sum_by_scene(
                flow[ng:], a[ng:])
        temperature += into * self._step_factor


def _ensemble_heat(scenes, states):
    """Simulation's heat options for an Ensemble's ``scenes`` in ``states``:
    the heated scenes' own, the others' conducting nothing (and left out of
    their views); none when no scene is heated."""
    heated = [bool(scene.thermal) for scene in scenes]
    if not any(heated):
        return {}
    parts = []
    for scene, state, hot in zip(scenes, states, heated):
        n, nseg = len(scene.radius), len(scene.segments)
        if hot:
            options = _heat_options(scene, state)
            parts.append((*options["thermal"][:3], options["temperature"], state.wall_heat))
        else:
            parts.append((np.ones(n), np.zeros(n), np.full(nseg, math.nan), np.ones(n), 0.0))
    capacity, conductivity, wall_t, temperature, wall_heat = zip(*parts)
    return dict(thermal=Thermal(*(np.concatenate(column) for column in
                                  (capacity, conductivity, wall_t))),
                temperature=np.concatenate(temperature), wall_heat=list(wall_heat),
                heated=heated)


def _heat_options(scene, state):
    """Simulation's thermal, temperature and wall_heat for a Scene (or meta
    dict) in a State: none without heat."""
    thermal = thermal_of(scene)
    if thermal is None:
        return {}
    temperature = state.temperature
    if temperature is None:
        temperature = np.full(len(scene["radius"]), float(scene["initial_temperature"]))
    return dict(thermal=thermal, temperature=temperature, wall_heat=state.wall_heat)


def _thermal(thermal, temperature, mass, n, nseg, scenes, dt):
    """(temperature (n,) copied, HeatConduction) of a Simulation's
    ``thermal`` and ``temperature``, or (None, None) without heat."""
    if thermal is None and temperature is None:
        return None, None
    if thermal is None or temperature is None:
        raise ValueError("heat conduction needs both thermal (the Thermal properties) and "
                         "temperature (the grains' temperatures, K)")
    temperature = _per_item("temperature", temperature, n, positive=True).copy()
    return temperature, HeatConduction(mass, Thermal(*thermal), n, nseg, scenes, dt)


def _per_item(name, value, count, low=None, positive=False, nan=False):
    """One value, or ``count`` of them, as (count,) floats, checked by name."""
    value = np.asarray(value, dtype=float)
    if value.ndim == 0:
        value = np.full(count, float(value))
    if value.shape != (count,):
        raise ValueError(f"{name} must be one value or {count}, got shape {value.shape}")
    finite = value[~np.isnan(value)] if nan else value
    if not np.isfinite(finite).all():
        raise ValueError(f"{name} must be finite{' (or NaN: adiabatic)' if nan else ''}, "
                         f"got {value[~np.isfinite(value)][:3].tolist()}")
    if positive and not (finite > 0).all():
        raise ValueError(f"{name} must be > 0, got {finite[~(finite > 0)][:3].tolist()}")
    if low is not None and not (finite >= low).all():
        raise ValueError(f"{name} must be >= {low:g}, got {finite[~(finite >= low)][:3].tolist()}")
    return value


# sqrt(2) max(|v_x|, |v_y|) bounds a grain's speed, with a margin for round-off.
_SPEED_BOUND = math.sqrt(2.0) * (1.0 + 1e-12)

# The default skin's range, in mean radii, and the neighbour list's life in
# steps below which it grows (``adapted_skin``).
SKIN_RADII = (0.6, 2.0)
SKIN_STEPS = 40


def adapted_skin(skin, skin_range, lasted):
    """The default skin after a neighbour list that lasted ``lasted`` steps:
    grown by a quarter when it lasted fewer than ``SKIN_STEPS`` steps, shrunk
    by as much when it lasted more than 4 times as many, within
    ``skin_range`` (``SKIN_RADII`` mean radii), m.  A build costs some 5 to
    10 steps; a larger skin, more candidates every step."""
    low, high = skin_range
    if lasted < SKIN_STEPS:
        return min(high, 1.25 * skin)
    if lasted > 4 * SKIN_STEPS:
        return max(low, skin / 1.25)
    return skin


def _fastest_contact_time(kn, mass, v):
    """Hertz contact time (s) of the lightest pair of grains (masses (n,))
    at the fastest grain's speed (velocities (n, 2)); inf without grains."""
    if len(v) == 0:
        return math.inf
    speed = float(np.sqrt(v[:, 0] ** 2 + v[:, 1] ** 2).max())
    return hertz_contact_time(kn, 0.5 * float(mass.min()), max(speed, 1e-3))


class StateMeasures:
    """The energies, largest overlap, observables and energy check of one
    scene's grain state: the part that both engines share.  ``SceneView`` (a
    scene of a ``Simulation``) derives from it, and so does millRun's state
    of a LAMMPS frame, so that a frame, a run's closing line and its energy
    check read the same quantities whichever engine made them.

    A subclass holds these attributes: x, v (n, 2), w, r, mass, inertia (n,);
    contact (``Contacts``); kn, kt (the law's stiffnesses); gravity (2,);
    omega_wall (rad/s); dt (s); time (s) and steps; energy0, the total energy
    at the start of the run, and wall_work, the walls' work since then (J/m),
    all floats; optionally law_energy (J/m) and slip_reset.
    """

    # The measures, which a one-scene Simulation answers through its view.
    MEASURES = ("kinetic_energy", "rotational_energy", "potential_energy", "elastic_energy",
                "total_energy", "dissipated_energy", "max_overlap", "motor_torque",
                "power_draw", "observables", "contact_time", "check_energy")

    def kinetic_energy(self):
        return kinetic_energy(self.mass, self.v)

    def rotational_energy(self):
        return rotational_energy(self.inertia, self.w)

    def potential_energy(self):
        return potential_energy(self.mass, self.x, self.gravity)

    def elastic_energy(self):
        c = self.contact
        return elastic_energy(c.dn, c.displacement, self.kn, self.kt, c.rolling)

    def total_energy(self):
        return (self.kinetic_energy() + self.rotational_energy() + self.potential_energy()
                + self.elastic_energy())

    def dissipated_energy(self):
        """Energy lost to damping and friction since the start, J/m:
        initial energy + work of the walls - current energy."""
        return self.energy0 + self.wall_work - self.total_energy()

    def max_overlap(self):
        c = self.contact
        return max_relative_overlap(c.dn, c.kind, c.i, c.j, self.r)

    def motor_torque(self):
        """``motor_torque`` of the current contacts, N m/m."""
        return motor_torque(self.contact, self.x, self.r)

    def power_draw(self):
        """``power_draw`` of the current contacts, W/m."""
        return power_draw(self.contact, self.x, self.r, self.omega_wall)

    def observables(self):
        """``observables`` of the current state: dict of ``OBSERVABLES``."""
        return observables(self)

    def contact_time(self):
        """Hertz contact time of the lightest pair at the fastest grain's speed."""
        return _fastest_contact_time(self.kn, self.mass, self.v)

    def check_energy(self, tolerance=0.05):
        """Raise ``InstabilityError`` when the run has created energy: when
        the dissipated energy is below -tolerance times the energy in motion
        and in the springs (kinetic + rotational + elastic + wall work).

        The message names the cause.  The dissipated energy is what the
        normal dashpots took (>= 0) less the tangential law's energy balance
        (``law_energy``, counted by a Simulation: its force's work on the
        slip plus its springs' change, <= 0 for a passive law; a state that
        does not count it, 0) less what the steps created.  So the energy a
        step created, beyond the normal dashpots' share, is -(dissipated +
        law_energy): when that is within the tolerance, the law made the
        energy (the brief's slip reset), and the message says so and names
        the energy-safe reset; otherwise the message says to lower dt."""
        scale = (self.kinetic_energy() + self.rotational_energy() + self.elastic_energy()
                 + abs(self.wall_work))
        created = -self.dissipated_energy()
        if not (created > tolerance * scale and created > 1e-12 * abs(self.energy0)):
            return
        by_law = float(getattr(self, "law_energy", 0.0))
        grew = (f"step {self.steps} (t = {self.time:.6g} s): the total energy grew by "
                f"{created:.3g} J/m ({created / max(scale, 1e-300):.0%} of the kinetic and "
                f"elastic energy)")
        if created - by_law <= tolerance * scale:
            cure = (" Run with --slip-reset spring (mill.Simulation(..., slip_reset='spring')),"
                    " whose reset never lengthens a spring" if getattr(
                        self, "slip_reset", "brief") == "brief" else "")
            raise InstabilityError(
                f"{grew}, and the tangential contact law's own balance is {by_law:+.3g} J/m: "
                f"the law created it, not the time step {self.dt:.3g} s. The brief's slip "
                f"reset does: when the Coulomb cap acts it leaves a spring holding the capped "
                f"force less the dashpot's, stretched beyond what any work gave it (a lightly "
                f"loaded contact sliding fast).{cure}", self.steps)
        speed2 = self.v[:, 0] ** 2 + self.v[:, 1] ** 2
        g = int(np.argmax(speed2))
        law = f" (the tangential law's own balance: {by_law:+.3g} J/m)" if by_law > 0 else ""
        raise InstabilityError(
            f"{grew}{law}, which no contact law creates; the fastest grain is grain "
            f"{g} at {math.sqrt(speed2[g]):.3g} m/s. The time step {self.dt:.3g} s is too "
            f"large: lower dt (the contact time t_c ~ {self.contact_time():.3g} s)",
            self.steps, g)


StepForces = collections.namedtuple("StepForces",
                                    "contact force torque first_wall wall_axes wall_power")
StepForces.__doc__ = """What a step's contact solve hands to the rest of the step: ``contact``
(``Contacts``, grain pairs first), the net ``force`` (n, 2) and ``torque``
(n,) on the grains, ``first_wall`` (the row of the first wall contact),
``wall_axes`` (the segment axes (abx, aby), each (q_w,), of the wall
contacts' segments, or None for an open boundary, which the tunnelling
check does not need) and ``wall_power`` (the walls' power on the grains,
W/m)."""


class StepChecks:
    """The checks of a ``Simulation``'s steps, at the cost of a few array
    reductions each: no grain moves more than half its radius in a step
    (``speed``), positions stay finite and no overlap exceeds
    ``overlap_limit`` of the smaller radius, and, for a closed boundary, no
    grain touches a wall from outside (``contacts``).  Each takes what the
    step hands it and raises ``InstabilityError`` naming the step, the grain
    and the likely cause; ``initial`` refuses a start state (ValueError).

    r : (n,) radii, m.  overlap_limit : fraction of the smaller radius.
    inside_side : the boundary's (``Boundary.inside_side``).  dt : (K,)
    each scene's time step, s.  kn : (K,) each scene's Hertz stiffness, for
    the messages.  scenes : the ``SceneIndex``.  A message names the step,
    and the time, time step and stiffness of the grain's scene.
    """

    def __init__(self, r, overlap_limit, inside_side, dt, kn, scenes):
        self.r, self.rmin = r, float(r.min()) if len(r) else 1.0
        self.overlap_limit, self.inside_side = overlap_limit, inside_side
        self.dt, self.kn, self.scenes = dt, kn, scenes
        # The grains' time steps: one float where the scenes share it.
        self._grain_dt = scenes.at_grains(dt)

    def worst_overlap(self, contact):
        """(relative overlap, kind, i, j) of the deepest contact, relative to
        the smaller radius; NaN overlaps count as infinitely deep."""
        kind, a, b, dn = contact[:4]
        relative = -dn / _smaller_radius(kind, a, b, self.r)
        worst = int(np.argmax(np.where(np.isnan(relative), np.inf, relative)))
        return float(relative[worst]), int(kind[worst]), int(a[worst]), int(b[worst])

    def initial(self, contact):
        if len(contact.kind) == 0:
            return
        overlap, kind, i, j = self.worst_overlap(contact)
        if not overlap <= self.overlap_limit:
            raise ValueError(
                f"x: grain {i} overlaps {'grain' if kind == GRAIN else 'segment'} {j} by "
                f"{overlap:.0%} of its radius at the start, beyond overlap_limit = "
                f"{self.overlap_limit:.0%}: place the grains apart")

    def speed(self, v, step, time, drift=None):
        """Stop a run in which a grain moves more than half its radius in a
        step (it could cross a wall unseen).  Returns the bound on the step's
        displacements that it computes, for the neighbour list (``moved_by``).
        ``time``: each scene's (K,), s.  ``drift``: the step's displacements
        dt*v (n, 2), when at hand (it must be, for scenes of several time
        steps)."""
        if len(v) == 0:
            return 0.0
        # |dx| <= sqrt(2) max|dx|, |dy|: a cheap bound first, the exact check
        # only when the bound says a grain may move half a radius in a step.
        if drift is None:
            largest = max(v.max(), -v.min()) * self._grain_dt
        else:  # (a contiguous array reduces faster than v, a view)
            largest = max(drift.max(), -drift.min())
        if largest > 0.35 * self.rmin:
            speed2 = v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1]
            step_length = np.sqrt(speed2) * self._grain_dt / self.r
            fast = int(np.argmax(np.where(np.isnan(step_length), np.inf, step_length)))
            if not step_length[fast] <= 0.5:
                s = self.scenes.scene_of_grain(fast)
                raise InstabilityError(
                    f"step {step} (t = {time[s]:.6g} s): grain {fast} moves "
                    f"{step_length[fast]:.2g} of its radius per step (speed "
                    f"{math.sqrt(speed2[fast]):.3g} m/s): it may cross a wall unseen; the "
                    f"run is unstable or the time step {self.dt[s]:.3g} s too large for "
                    f"this speed: lower dt", step, fast)
        return _SPEED_BOUND * largest

    def contacts(self, forces, step, time, contact_time):
        """Stop a run whose contacts (``forces``, a ``StepForces``) went
        unstable; ``time``: each scene's (K,); ``contact_time(s)`` gives scene
        s's t_c for the message."""
        contact = forces.contact
        gap = contact.dn
        if len(gap) and not gap.min() >= -self.overlap_limit * self.rmin:  # and NaN
            overlap, kind, i, j = self.worst_overlap(contact)
            if not overlap <= self.overlap_limit:
                s = self.scenes.scene_of_grain(i)
                dt, kn, tc = float(self.dt[s]), float(self.kn[s]), contact_time(s)
                if dt <= tc / 10:  # the contacts are resolved: too soft
                    cause = (f"the time step {dt:.3g} s resolves the contact time "
                             f"(t_c ~ {tc:.3g} s), so the grains are too soft for this load: "
                             f"raise kn = {kn:.3g}")
                else:
                    cause = (f"the time step {dt:.3g} s is too large for the contact "
                             f"time t_c ~ {tc:.3g} s at kn = {kn:.3g}, or the grains are "
                             f"too soft: lower dt or raise kn")
                raise InstabilityError(
                    f"step {step} (t = {time[s]:.6g} s): grain {i} overlaps "
                    f"{'grain' if kind == GRAIN else 'segment'} {j} by {overlap:.0%} of its "
                    f"radius (limit {self.overlap_limit:.0%}): {cause}", step, i)
        first = forces.first_wall
        if self.inside_side is not None and first < len(gap):
            # The side of each wall contact's grain: the sign of AB x (x_g - A),
            # which is that of AB x normal (the closest point lies on AB).
            g, k = contact.i[first:], contact.j[first:]
            abx, aby = forces.wall_axes
            normal = contact.normal[first:]
            side = self.inside_side.take(k) * (abx * normal[:, 1] - aby * normal[:, 0])
            if side.min() < 0:
                q = int(np.argmin(side))
                raise InstabilityError(
                    f"step {step} (t = {time[self.scenes.scene_of_grain(g[q])]:.6g} s): "
                    f"grain {int(g[q])} is outside the "
                    f"boundary, behind segment {int(k[q])}: it tunnelled through the wall;"
                    f" lower dt or raise kn", step, int(g[q]))


class ListStepper:
    """The list-API mode of a ``Simulation`` of one scene
    (``step(brief_api=True)``): the brief's contact records, advanced by
    ``step_lists``; the Simulation keeps the state, the clock, the boundary
    and the checks (a reference, which leaves ``law_energy`` uncounted)."""

    def __init__(self, sim):
        sim.scenes.single("the brief's list API (brief_api)")
        _list_api_law(sim.law.scene(0), sim.law.slip_reset[0])
        self.sim, self.records = sim, sim.contacts()

    def step(self, nsteps):
        sim = self.sim
        boundary = sim.boundary
        segments = sim.segments()
        law, dt = sim.law.scene(0), float(sim.dt[0])
        for _ in range(nsteps):
            sim.advance_clock()
            segments_next = sim.segments()
            self.records, force, torque = step_lists(
                sim.x, sim.v, sim.w, sim.r, sim.mass, sim.inertia, segments, self.records,
                law, dt, sim.gravity[0], sim.force, sim.torque, segments_next)
            segments = segments_next
            contact = contact_arrays(self.records)
            first = _first_wall(contact)
            k = contact.j[first:]
            axes = None if boundary.inside_side is None else boundary.axes(k)[2:4]
            power = (np.zeros(1) if not boundary.moves else wall_power(
                contact.force[first:], _take(boundary.velocity, k), sim.scenes,
                contact.i[first:]))
            sim.neighbours.moved_by(sim.checks.speed(sim.v, sim.steps, sim.time))
            sim.accept(StepForces(contact, force, torque, first, axes, power))


class Simulation:
    """Grains, boundary and contacts of K scenes (one by default) as arrays,
    advanced by velocity Verlet: the stepper.

    Its parts: the contact candidates are a ``NeighbourList`` (pairs closer
    than ``r_i + r_j + skin``, grain-segment pairs closer than ``r + skin``),
    rebuilt only when twice the largest grain displacement plus the walls'
    travel since the build exceeds the skin; the walls a ``Boundary``; the
    step's checks ``StepChecks``; the list-API mode a ``ListStepper``; the
    scenes' bookkeeping a ``SceneIndex``.  Grain pairs and wall contacts go
    through one set of kernels (``touching_contacts``, ``_relative_velocity``,
    the contact law, ``contact_wrenches``, ``sum_wrenches``), the segments
    being extra rows of the tables of body velocities: a step's fixed cost is
    some 300 NumPy operations whatever the number of grains (.readme/speed.md).
    ``from_scene`` builds one from the result format's ``Scene`` and ``State``.

    What is measured of a state (energies, observables, the energy check) is
    asked of one scene's ``view(s)``, a ``StateMeasures``; a Simulation of one
    scene answers those measures itself (``sim.kinetic_energy()`` is
    ``sim.view().kinetic_energy()``), and one of several refuses them.

    Parameters
    ----------
    x, v : (n, 2) positions (m) and velocities (m/s).  w : (n,) spins, rad/s.
    r : (n,) radii, m.  rho : density, kg/m^3 (scalar or (n,)).  All copied.
    segments : segment records ``[[p1, p2], [vx, vy]]`` (their velocities
        unused) or their ends, an (nseg, 2, 2) array, m.
    param : the contact law, a ``ContactLaw`` (its choices of slip reset
        and lever arm with it), or the brief's ``[[kn, gn], [kt, gt, mu]]``
        with ``slip_reset``; or a list of K of them, each scene's own.
        dt : time step, s, or (K,) each scene's own.
    gravity : (2,), or (K, 2) one row per scene, m/s^2.  omega_wall : the
        boundary's angular velocity about the origin, rad/s (segment
        velocities as set_angular_velocity), or (K,) one per scene.
    rotate_boundary : move the segments with the rotation (needed for a
        boundary without rotational symmetry, such as a mill with lifters);
        a bool, or (K,) one per scene.
    skin : neighbour-list skin, m.  Default: adaptive (``adapted_skin``), from
        0.6 mean radii.  The trajectories do not depend on it, to the bit.
    time, step : simulated time (s, or (K,) each scene's) and step count of
        the given state (the boundary is ``segments`` turned by
        omega_wall*time).  history, forces,
        dissipated_energy : for a resumed run, the tangential history
        (``Contacts`` or ``(kind, i, j, dt)``), the forces ``(force, torque)``
        of the state and what the run had dissipated before it, J/m (a
        float, or (K,) one per scene).
    overlap_limit : largest overlap, as a fraction of the smaller radius: a
        start state beyond it is refused, a run that reaches it stopped.
    slip_reset : with a ``param`` list, the spring's reset when the Coulomb
        cap acts, "brief" (the brief's, the default) or "spring"
        (``SLIP_RESETS``: the conventions at the top of the module).
    scenes : the ``SceneIndex`` of K scenes whose grains and segments these
        are (only grains and segments of one scene touch), or None: one scene.
    species : (n,) each grain's kind, 0 or 1 (default all 0), read only by
        the mixing observables (``observables``): a grain's radius and
        density are what the dynamics know of it.
    collisions : record the collision events (``CollisionRecorder``: what
        each contact dissipated, the walls' wear; ``take_collisions``), a
        bool or (K,) one per scene.  Off by default; recording changes no
        trajectory.
    thermal, temperature : heat conduction (``HeatConduction``), off by
        default: the grains' and walls' ``Thermal`` properties and the
        grains' temperatures (n,) K (> 0), given together.  wall_heat : what
        the walls had given each scene's grains before (J/m, a resumed run).
        heated : (K,) which scenes are heated (default: all, with thermal).

    Attributes
    ----------
    species : (n,) the grains' kinds (0 or 1), for the mixing observables.
    x, v, w, r, mass, inertia : the grains' state and properties (v and w
        are the first n rows of the tables of body velocities and spins,
        ``body_velocities``; assigning to them copies into those).
    force : (n, 2) contact forces, N/m; torque : (n,) contact torques, N m/m.
    contact : ``Contacts`` of the current state, grain pairs first.
    law : each scene's ``ContactLaw``, its fields (K,) (``law.scene(s)``).
    scenes : the ``SceneIndex``.  dt (K,) s, time (K,) s, gravity (K, 2)
    m/s^2, omega_wall (K,) rad/s : each scene's: every scene moves at its own
    time step, by its own law, on its own clock, as it does alone.
    boundary, neighbours, checks : the parts above.  steps (one count for
    all), rebuilds (neighbour-list builds).  Per scene (K,), J/m: energy0 (the total energy
    at the start, with what was dissipated before), wall_work (the walls'
    work since) and law_energy, the tangential law's energy balance since the
    start (the work of its force on the slip plus its springs' change; <= 0
    for a passive law, > 0 what it created: the brief's slip reset), which
    ``check_energy`` tells apart from a too-large step's creation.
    """

    def __init__(self, x, v, w, r, rho, segments, param, dt, gravity=(0.0, -9.81),
                 omega_wall=0.0, rotate_boundary=True, skin=None, time=0.0,
                 history=None, forces=None, overlap_limit=0.25, step=0,
                 dissipated_energy=0.0, slip_reset="brief", scenes=None, species=None,
                 collisions=False, thermal=None, temperature=None, wall_heat=0.0,
                 heated=None):
        x, r = _check_grains(x, r)
        n = len(r)
        ends = _segment_ends(segments)
        self.scenes = scenes = _check_scene_index(scenes, n, len(ends))
        self.species = _check_species(species, n)
        self.x, self.r = x.copy(), r.copy()
        v, w = _check_array("v", v, (n, 2)), _check_array("w", np.reshape(w, -1), (n,))
        self.rho = _check_density(rho, n)
        self.mass = self.rho * np.pi * self.r ** 2
        self.inertia = 0.5 * self.mass * self.r ** 2
        self.law = ContactLaw.of_scenes(_scene_laws(param, slip_reset, scenes.count))
        self.dt = _per_scene("dt", dt, (), scenes.count,
                             check=lambda name, value: _check_time_step(value, name))
        self.gravity = _per_scene("gravity", gravity, (2,), scenes.count)
        self.omega_wall = _per_scene("omega_wall", omega_wall, (), scenes.count)
        rotate_boundary = np.broadcast_to(rotate_boundary, (scenes.count,))
        self._kick_terms = _kick_terms(self.mass, self.inertia, scenes.spread(self.gravity))
        # Each contact's law and time step, each grain's step (``_verlet_steps``):
        # one float for what the scenes share, as a scene alone has it.
        self._law_at = scenes.at_contacts(tuple(self.law) + (self.dt,))
        self._grain_step = _grain_steps(scenes.at_grains(self.dt), n)
        self.time = _per_scene("time", time, (), scenes.count)
        self.steps = _check_count("step", step)
        self.boundary = Boundary(ends, self.omega_wall, rotate_boundary, self.time, scenes)
        limit = _check_setting("overlap_limit", overlap_limit, positive=True)
        self.checks = StepChecks(self.r, limit, self.boundary.inside_side, self.dt, self.law.kn,
                                 scenes)
        # The velocities and spins of every body, the grains then the segments
        # (which do not spin), with the bodies' radii (0 for a segment): a
        # contact's two partners are two rows of them, whatever their kind
        # (``_relative_velocity``).  v, w and the walls' velocities are views.
        self._velocities, self._spins = body_velocities(v, w, self.boundary.velocity)
        self._link_views()
        self._radius = np.concatenate([self.r, np.zeros(len(self.boundary.ends))])
        _check_inside(self.x, self.boundary, scenes)
        mean_radius = float(self.r.mean()) if n else 0.0
        self._skin_range = (None if skin is not None else
                            tuple(radii * mean_radius for radii in SKIN_RADII))
        self.skin = _check_setting("skin", self._skin_range[0] if skin is None else skin,
                                   low=0.0)
        self.rebuilds = 0
        self.wall_work, self.law_energy = np.zeros(scenes.count), np.zeros(scenes.count)
        self._step_powers, self._step_balances = [], []  # a step's terms of those sums
        _check_wall_step(self.boundary, self.dt, self.checks.rmin if n else None)
        if history is not None:
            history = _check_history(history, n, len(self.boundary.ends))
        self._lists = None  # the ListStepper while the list API drives
        # Rolling resistance, where any scene's law has it (``_rolling_couples``):
        # its history, and each segment's spin, its scene's omega_wall.
        self._rolling = _some(self.law.rolling_friction)
        self._segment_spin = self.omega_wall.take(scenes.of_segment) if self._rolling else None
        self._wall_spin = _shared_value(self.omega_wall)  # (a float when the scenes share it)
        # The collision events, where any scene records them.
        self.collisions = np.broadcast_to(np.asarray(collisions, dtype=bool),
                                          (scenes.count,)).copy()
        self._collisions = (CollisionRecorder(self.mass, scenes, len(self.boundary.ends))
                            if self.collisions.any() else None)
        self._build_neighbours(history)
        self.temperature, self._heat = _thermal(thermal, temperature, self.mass, n,
                                                len(self.boundary.ends), scenes, self.dt)
        # Which scenes are heated (an ensemble's unheated ones conduct nothing).
        self.heated = np.broadcast_to(np.asarray(
            self._heat is not None if heated is None else heated, dtype=bool),
            (scenes.count,)).copy()
        if self._heat is not None:
            self._heat.wall_heat[:] = _per_scene("wall_heat", wall_heat, (), scenes.count)
        self._grain_dt = scenes.at_grains(self.dt)
        # The forces of the starting state; they do not advance the
        # tangential history, which the first step does.
        initial = self._contact_forces(commit=False)
        self.contact, self.force, self.torque = initial.contact, initial.force, initial.torque
        self.checks.initial(self.contact)
        if forces is not None:
            self.force = _check_array("forces[0]", forces[0], (n, 2))
            self.torque = _check_array("forces[1]", np.reshape(forces[1], -1), (n,))
        dissipated = _per_scene("dissipated_energy", dissipated_energy, (), scenes.count)
        self.energy0 = np.array([self.view(s).total_energy() for s in range(scenes.count)])
        self.energy0 += dissipated
        self._wall_power = initial.wall_power

    @classmethod
    def from_scene(cls, scene, state, **options):
        """The Simulation of a ``Scene`` (or a meta dict) in a ``State``
        (``options``: skin, overlap_limit)."""
        return cls(state.x, state.v, state.w, scene["radius"], grain_densities(scene),
                   scene["segments"], ContactLaw.of_scene(scene), float(scene["dt"]),
                   gravity=scene["gravity"], omega_wall=float(scene["omega"]),
                   rotate_boundary=bool(scene["rotate_boundary"]), time=state.time,
                   step=state.step, history=state.history, forces=state.forces,
                   dissipated_energy=state.dissipated_energy, species=species_of(scene)[0],
                   collisions=bool(_law_choice(scene, "collisions")),
                   **_heat_options(scene, state), **options)

    # The grains' velocities and spins, as views of the tables the step
    # works on.  A copy (copy.deepcopy, pickle) links its own.
    _VIEWS = ("_velocity", "_spin")

    def _link_views(self):
        n = len(self.r)
        self._velocity, self._spin = self._velocities[:n], self._spins[:n]
        self.boundary.velocity = self._velocities[n:]

    def __getstate__(self):
        return {key: value for key, value in self.__dict__.items() if key not in self._VIEWS}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._link_views()

    def _set_v(self, value):
        self._velocity[...] = value

    def _set_w(self, value):
        self._spin[...] = np.reshape(value, -1)

    v = property(lambda self: self._velocity, _set_v, doc="(n, 2) velocities, m/s.")
    w = property(lambda self: self._spin, _set_w, doc="(n,) spins, rad/s.")
    overlap_limit = property(lambda self: self.checks.overlap_limit,
                             doc="largest overlap allowed, of the smaller radius.")

    # The boundary's arrays, under the names the brief's functions use.
    rotate_boundary = property(lambda self: self.boundary.rotates,
                               doc="whether any segment turns.")
    ends = property(lambda self: self.boundary.ends,
                    doc="(nseg, 2, 2) the segments now, m.")
    seg_velocity = property(lambda self: self.boundary.velocity,
                            doc="(nseg, 2) the segments' velocities, m/s.")

    # -- time stepping -----------------------------------------------------
    def step(self, nsteps=1, brief_api=False):
        """Advance ``nsteps`` steps of velocity Verlet.

        With ``brief_api`` the brief's list functions (``detect_contacts``,
        ``solve_contacts``, through ``ListStepper``) move the grains of its
        one scene instead of the fast path: the same state, bookkeeping and
        checks, many times slower; the reference the fast path is tested
        against.
        """
        if brief_api and self._heat is not None:
            raise ValueError("brief_api: the brief's list functions conduct no heat; step "
                             "this Simulation (thermal=...) on the fast path")
        if brief_api and self._collisions is not None:
            raise ValueError("brief_api: the brief's list functions keep no collision "
                             "events (their record [kind, [i, j], [dn, dt], normal, force] has "
                             "no place for them); step this Simulation (collisions=True) on "
                             "the fast path")
        try:
            if brief_api:
                self._lists = self._lists or ListStepper(self)
                self._lists.step(int(nsteps))
            else:
                self._verlet_steps(int(nsteps))
        finally:
            self._add_step_sums()

    def _verlet_steps(self, nsteps):
        """``nsteps`` steps of the fast path (kick, drift, forces, kick)."""
        if self._lists is not None:
            # Back from list steps: their records hold the tangential history.
            self._build_neighbours(self.contact)
            self._lists = None
        dt, h, spin_h = self._grain_step
        x, v, w = self.x, self._velocity, self._spin
        inv_mass, inv_inertia, gravity = self._kick_terms
        scratch, spin_scratch, drift = np.empty(v.shape), np.empty(w.shape), np.empty(x.shape)
        speed_check = self.checks.speed
        # The walls' largest travel in a step, with a margin for the round-off
        # of the scenes' clocks (a bound: the trajectories do not depend on it).
        wall_step = self.boundary.travel(self.dt) * (1.0 + 1e-9)
        for _ in range(nsteps):
            _kick(v, self.force, inv_mass, gravity, h, scratch)                 # kick
            _kick(w, self.torque, inv_inertia, None, spin_h, spin_scratch)
            x += np.multiply(v, dt, out=drift)                                  # drift
            self.advance_clock()                                                # boundary
            self.neighbours.moved_by(speed_check(v, self.steps, self.time, drift))
            if self.neighbours.needs_rebuild(x, wall_step, self.steps):
                self._build_neighbours(self.contact)
            self.accept(self._contact_forces())                                 # forces
            _kick(v, self.force, inv_mass, gravity, h, scratch)                 # kick
            _kick(w, self.torque, inv_inertia, None, spin_h, spin_scratch)
            if self._heat is not None:                                          # heat
                self._heat.step(self.temperature, self.contact, self.r, self._grain_dt,
                                self.steps, self.time)

    def advance_clock(self):
        """One step on: the time, the step count and the boundary."""
        self.time += self.dt
        self.steps += 1
        self.boundary.turn_to(self.time)

    def accept(self, forces):
        """Make a step's ``StepForces`` the current state's, after checking
        them, and keep the walls' power for their work (``_add_step_sums``)."""
        self.contact, self.force, self.torque = forces.contact, forces.force, forces.torque
        self.checks.contacts(forces, self.steps, self.time, self._contact_time)
        self._step_powers.append(forces.wall_power)

    def _add_step_sums(self):
        """Add the terms the steps kept to each scene's sums over steps:
        wall_work, the walls' power by the trapezoidal rule, and law_energy,
        the tangential law's balances.  np.add.accumulate adds them in step
        order, so the sums are those of a += at every step to the bit, made
        by a few array operations per ``step(n)`` instead of a few (K,)
        operations per step (2 % of a lone run's time)."""
        powers, balances = self._step_powers, self._step_balances
        if powers:
            power = np.array([self._wall_power] + powers)  # (steps + 1, K)
            work = 0.5 * self.dt * (power[:-1] + power[1:])
            self.wall_work = np.add.accumulate(np.vstack([self.wall_work, work]))[-1]
            self._wall_power = power[-1]
        if balances:
            balance = np.reshape(balances, (len(balances), self.scenes.count))
            self.law_energy = np.add.accumulate(np.vstack([self.law_energy, balance]))[-1]
        powers.clear()
        balances.clear()

    def _contact_time(self, s):
        """Scene s's ``contact_time`` (for the checks' messages)."""
        grains = self.scenes.grains(s)
        return _fastest_contact_time(float(self.law.kn[s]), self.mass[grains], self.v[grains])

    # -- neighbour list and forces -----------------------------------------
    def _build_neighbours(self, history=None):
        if self._skin_range is not None and self.rebuilds:
            self.skin = adapted_skin(self.skin, self._skin_range,
                                     self.steps - self.neighbours.step_built)
        self.neighbours = NeighbourList(self.x, self.r, self.boundary, self.skin, self.scenes,
                                        history, self.steps, self._rolling)
        if self._collisions is not None:
            self._collisions.link(self.neighbours, history, len(self.r),
                                  len(self.boundary.ends))
        self.rebuilds += 1

    def history(self):
        """The current contacts' history, (kind, i, j, dt) columns, and the
        rolling displacements with rolling resistance: (kind, i, j, dt, dr)."""
        c = self.contact
        return (c.kind, c.i, c.j, c.displacement) + (
            (c.rolling,) if c.rolling is not None else ())

    def _contact_forces(self, commit=True):
        """The ``StepForces`` of the current positions; ``commit`` stores the
        advanced tangential displacements and counts the tangential law's
        energy balance (the start state's forces do neither)."""
        nl = self.neighbours
        candidate_axes = nl.wall_axes(self.boundary)
        rows, ng, dn, normal = touching_contacts(self.x, nl.i, nl.j, nl.g, candidate_axes,
                                                 nl.radius_sum, nl.corners)
        a, b, partner = nl.a.take(rows), nl.b.take(rows), nl.partner.take(rows)
        displacement = nl.displacement.take(rows)
        rolling = couple = event = None
        moved_on = _NONE
        if self._rolling:
            rolling = nl.rolling.take(rows)
        if self._collisions is not None:
            event = (self._collisions.carried(nl, rows, self.contact) if commit
                     else nl.event.take(rows, axis=1).T)
        if commit:
            moved_on = nl.carry_wall_history(self.contact, self.boundary.vertex, rows[ng:],
                                              a[ng:], b[ng:], normal[ng:], displacement, ng,
                                              rolling, event)
        *law, time_step = self._law_at.at(a)
        law = ContactLaw._make(law)
        u_n, u_t, arm_a, arm_b, velocity_b, *spins = _relative_velocity(
            a, partner, normal, dn, self._velocities, self._spins, self._radius, ng,
            law.lever_arm)
        fn, ft, advanced = hertz_kelvin_voigt_coulomb(-dn, displacement, u_n, u_t, law,
                                                      time_step)
        wrench, torque_j = contact_wrenches(normal, fn, ft, arm_a, arm_b, ng)
        rolling_balance = rolling_work = None
        if self._rolling:
            couple, rolling, rolling_balance, rolling_work = self._rolling_couples(
                rows, a, b, ng, spins, fn, law, time_step, rolling, commit)
            wrench[2] += couple
            torque_j -= couple[:ng]
        if event is not None:
            if commit:
                event = self._collisions.record(nl, self.contact, rows, ng, a, b, fn, u_n, ft,
                                                u_t, time_step, event, moved_on, rolling_work)
            else:
                self._collisions.start(rows, event)
        if commit:
            # The energy check tells from this balance whether the law or the
            # step created energy (``check_energy``).
            def balance(dot):
                total = tangential_energy_balance(ft, u_t, time_step, law.kt, displacement,
                                                  advanced, dot)
                return total if rolling_balance is None else total + rolling_balance(dot)
            self._step_balances.append(self.scenes.reduce_by_scene(balance, a))
            displacement = advanced
            nl.keep_displacements(rows, displacement, rolling)
        force = wrench[:2].T
        contact = Contacts(nl.kind.take(rows), a, b, dn, displacement, normal, force, rolling,
                           couple, event)
        axes = None
        if self.boundary.inside_side is not None and ng < len(rows):
            walls = rows[ng:] - nl.grain_pairs  # the candidates' axes, at the wall contacts
            axes = candidate_axes[2].take(walls), candidate_axes[3].take(walls)
        # (the partners of the wall contacts are their segments)
        power = (wall_power(force[ng:], velocity_b[ng:], self.scenes, a[ng:],
                            None if couple is None else (couple[ng:], self.omega_wall))
                 if self.boundary.moves else np.zeros(self.scenes.count))
        return StepForces(contact, *sum_wrenches(len(self.r), a, wrench, b[:ng], torque_j),
                          ng, axes, power)

    def _rolling_couples(self, rows, a, b, ng, spins, fn, law, time_step, rolling, commit):
        """The rolling resistance of the touching candidates ``rows`` (grains
        ``a`` and partners ``b``, the ``ng`` grain pairs first, and their
        ``spins``, (q,) each), with their normal forces ``fn``, laws and time
        steps, from their rolling displacements ``rolling``: each contact's
        couple on grain a (q,), N m/m, its rolling displacement after the step
        (``rolling`` itself unless ``commit``) and its energy balance over the
        step as ``reduce_by_scene`` takes it, a function of ``dot``
        (``tangential_energy_balance``; None unless ``commit``), and (fr,
        u_r), what the collision events read (None unless ``commit``)."""
        radius = self.neighbours.rolling_radius.take(rows)
        wall_spin = self._wall_spin if self._wall_spin is not None else (
            self._segment_spin.take(b[ng:]))
        u_r = rolling_velocity(*spins, radius, wall_spin, ng)
        fr, advanced = rolling_resistance(rolling, u_r, fn, law, time_step)
        if not commit:
            return radius * fr, rolling, None, None
        return radius * fr, advanced, lambda dot: tangential_energy_balance(
            fr, u_r, time_step, law.kt, rolling, advanced, dot), (fr, u_r)

    # -- views -------------------------------------------------------------
    def view(self, s=None, rebuilds=None):
        """Scene ``s`` (0 to K-1; None: the one scene) as it is now: a
        ``SceneView``, its state copied and numbered as the scene alone
        numbers it, with its measures."""
        if s is None:
            s = self.scenes.single("sim.view()")
        return SceneView(self, s, rebuilds)

    def ledger(self, s):
        """Scene s's ``EnergyLedger``: what a run that goes on carries over."""
        return EnergyLedger(float(self.energy0[s]), float(self.wall_work[s]),
                            float(self._wall_power[s]), float(self.law_energy[s]))

    def carry_ledger(self, s, ledger):
        """Go on with scene s's energy bookkeeping from ``ledger`` (an
        ``EnergyLedger`` of the run it continues)."""
        (self.energy0[s], self.wall_work[s], self._wall_power[s],
         self.law_energy[s]) = ledger

    def take_collisions(self, s=None):
        """Scene s's collisions since the last take (None: the one scene), a
        ``CollisionRecord`` numbered as the scene alone; its closed events,
        wear and work are then forgotten (millRun takes them at every frame,
        so that each frame holds its interval's)."""
        if s is None:
            s = self.scenes.single("sim.take_collisions()")
        if self._collisions is None or not self.collisions[s]:
            raise ValueError("take_collisions: this scene does not record its collision "
                             "events; make it with collisions=True")
        return self._collisions.take(s, self.view(s).contact)

    def contacts(self):
        """The current contacts as the brief's list records."""
        c = self.contact
        return contact_records(c._replace(normal=c.normal.copy(), force=c.force.copy()))

    def segments(self):
        """The boundary as the brief's segment records."""
        return self.boundary.records()


def _one_scene_measure(name):
    """``StateMeasures.<name>`` of a Simulation's one scene (its ``view()``)."""
    def measure(self, *args, **kwargs):
        return getattr(self.view(), name)(*args, **kwargs)
    measure.__name__ = measure.__qualname__ = name
    measure.__doc__ = (f"``StateMeasures.{name}`` of the one scene (``view().{name}``); a "
                       f"Simulation of several scenes asks each scene's ``view(s)``.")
    return measure


for _name in StateMeasures.MEASURES:
    setattr(Simulation, _name, _one_scene_measure(_name))
del _name


# ------------------------------------------------------------------ scenes ---

class SceneIndex:
    """Where each of K scenes lies in the arrays of one ``Simulation``: the
    one place that knows that several scenes share them (an ``Ensemble``'s),
    one scene being K = 1.

    Each scene's grains are a block of consecutive rows, the scenes in
    order, and so are its segments; a scene's contacts are then its rows of
    each block of the contacts (grain pairs, then wall contacts, both sorted
    by grain), in the order the scene alone has them.  Sums over a scene's
    contacts (``sum_by_scene``) are made as the scene alone makes them.

    Parameters
    ----------
    grains, segments : (K,) the number of grains and of segments of each scene.

    Attributes
    ----------
    count : K.  grain_offset, segment_offset : (K + 1,) the first row of each
    scene's grains and segments, then the totals.  of_grain (n,),
    of_segment (nseg,) : the scene of each grain and segment.
    """

    def __init__(self, grains, segments):
        grains, segments = (np.asarray(a).reshape(-1) for a in (grains, segments))
        if (len(grains) != len(segments) or not len(grains)
                or any(a.dtype.kind not in "iu" or a.min() < 0 for a in (grains, segments))):
            raise ValueError(f"a SceneIndex needs one count of grains and one of segments "
                             f"per scene (integers >= 0, at least one scene), got "
                             f"{grains.tolist()} and {segments.tolist()}")
        self.count = len(grains)
        self.grain_offset = np.concatenate([[0], np.cumsum(grains)]).astype(np.intp)
        self.segment_offset = np.concatenate([[0], np.cumsum(segments)]).astype(np.intp)
        scene = np.arange(self.count)
        self.of_grain, self.of_segment = np.repeat(scene, grains), np.repeat(scene, segments)
        self._scene_of_ends = np.repeat(self.of_segment, 2).reshape(-1, 2)

    @classmethod
    def one(cls, n, nseg):
        """One scene of n grains and nseg segments."""
        return cls([n], [nseg])

    def grains(self, s):
        """The rows (a slice) of scene s's grains."""
        return slice(int(self.grain_offset[s]), int(self.grain_offset[s + 1]))

    def segments(self, s):
        """The rows (a slice) of scene s's segments."""
        return slice(int(self.segment_offset[s]), int(self.segment_offset[s + 1]))

    def scene_of_grain(self, grain):
        """The scene of the grain row ``grain``."""
        return int(np.searchsorted(self.grain_offset, grain, side="right")) - 1

    def single(self, what):
        """Scene 0 when there is one scene; for several, an error saying that
        ``what`` is asked of one scene (``Simulation.view``)."""
        if self.count != 1:
            raise ValueError(f"{what}: this Simulation steps {self.count} scenes; ask one "
                             f"scene's, through sim.view(s) (or an Ensemble's view(key))")
        return 0

    def spread(self, per_scene):
        """Each scene's values (K, ...) as rows of its grains (n, ...)."""
        return np.asarray(per_scene).take(self.of_grain, axis=0)

    def at_grains(self, per_scene):
        """Each scene's value (K,) at every grain: the one value the scenes
        share, as a float (what a scene alone computes with), or (n,)."""
        shared = _shared_value(per_scene)
        return self.spread(per_scene) if shared is None else shared

    def at_contacts(self, columns):
        """``ContactColumns``: ``columns`` (each (K,), one value per scene: a
        law's fields, a time step) read at contacts."""
        return ContactColumns(self.of_grain, columns)

    def reduce_by_scene(self, total, grains):
        """Each scene's value (K,) of a sum over contacts (of the grains
        ``grains``, q,) that ``total(dot)`` computes, ``dot(p, q)`` making its
        sums of p q: one scene's with np.dot (a float, as a scene alone sums
        it); several with np.multiply, each contact's own value, summed in
        contact order (np.bincount), one pass however many sums ``total``
        makes."""
        if self.count == 1:
            return total(np.dot)
        return np.bincount(self.of_grain.take(grains), total(np.multiply), self.count)

    def rotation_at_segment_ends(self, rate, time):
        """The cosine and sine of each scene's angle rate * time (rate (K,),
        rad/s; time (K,), s) at its segments' ends, broadcastable to the
        (nseg, 2) tables of the ends' coordinates: one scene's two floats
        (math.cos, as a scene alone), or each scene's at the rows of its
        segments."""
        if self.count == 1:
            angle = float(rate[0]) * float(time[0])
            return math.cos(angle), math.sin(angle)
        angle = rate * time
        return np.cos(angle).take(self._scene_of_ends), np.sin(angle).take(self._scene_of_ends)

    def sum_by_scene(self, values, grains):
        """The sum (K,) over each scene's contacts of ``values`` (q,) or (q, 2)
        (both columns summed), for a block of contacts (sorted by grain) of
        the grains ``grains`` (q,).  Each scene sums its rows as it does
        alone, ``values.sum()`` (pairwise), to the bit: one reduction per
        scene."""
        if self.count == 1:
            return np.add.reduce(values.ravel(), keepdims=True)  # values.sum(), as (1,)
        bounds = grains.searchsorted(self.grain_offset).tolist()
        return np.array([np.add.reduce(values[lo:hi].ravel())
                         for lo, hi in zip(bounds[:-1], bounds[1:])])

    # -- renumbering: a scene's own numbers <-> the shared arrays' ----------
    def joined_history(self, histories):
        """One history (kind, i, j, dt), or (kind, i, j, dt, dr) where a
        scene's has rolling displacements (the others' zero), of the shared
        arrays from each scene's (``Contacts``, or None for a scene without),
        numbered as each scene alone; None when no scene has one."""
        parts = [(h.kind, *self._renumbered(s, h.kind, h.i, h.j), h.displacement,
                  np.zeros(len(h.kind)) if h.rolling is None else h.rolling,
                  np.zeros((len(h.kind), len(EVENT_FIELDS))) if h.event is None else h.event)
                 for s, h in enumerate(histories) if h is not None]
        if not parts:
            return None
        rolling = any(h.rolling is not None for h in histories if h is not None)
        columns = [np.concatenate(column) for column in zip(*parts)]
        if not any(h.event is not None for h in histories if h is not None):
            return tuple(columns[:5 if rolling else 4])
        return Contacts(*columns[:3], None, columns[3], None, None,
                        columns[4] if rolling else None, None, columns[5])

    def scene_contacts(self, s, contact):
        """The contacts (``Contacts``) of scene s among ``contact`` (in block
        order), renumbered as the scene alone numbers its grains and
        segments: its rows of each block, which keep their order."""
        c, grains = contact, self.grains(s)
        first = _first_wall(c)
        grain_rows = slice(*c.i[:first].searchsorted([grains.start, grains.stop]))
        wall_rows = slice(*(first + c.i[first:].searchsorted([grains.start, grains.stop])))
        rows = np.r_[grain_rows, wall_rows]
        kind = c.kind.take(rows)
        i, j = self._renumbered(s, kind, c.i.take(rows), c.j.take(rows), back=True)
        return Contacts(kind, i, j, None if c.dn is None else c.dn.take(rows),
                        c.displacement.take(rows), _take(c.normal, rows), _take(c.force, rows),
                        *(None if column is None else column.take(rows, axis=0)
                          for column in (c.rolling, c.couple, c.event)))

    def _renumbered(self, s, kind, i, j, back=False):
        """Contact indices (kind, i, j) of scene s moved from its own numbers
        to the shared arrays' (or ``back``)."""
        g0, k0 = self.grain_offset[s], self.segment_offset[s]
        sign = -1 if back else 1
        return i + sign * g0, j + sign * np.where(kind == GRAIN, g0, k0)


class ContactColumns:
    """Settings with one value per scene (each (K,): a law's fields, a time
    step), read at contacts: ``at(grains)``, for the contacts of the grains
    ``grains`` (q,), gives each setting as the one value the scenes share, a
    float or string (what a scene alone computes with, and no gather), or
    each contact's scene's (q,).  So one scene, or scenes that share a
    setting, pay nothing for it."""

    def __init__(self, of_grain, columns):
        self.of_grain, self.columns = of_grain, columns
        self.shared = [_shared_value(column) for column in columns]
        self.varies = any(value is None for value in self.shared)
        # The numbers that vary, one row each of a (m, K) table: one take
        # gathers them all, each row contiguous (``at``).
        self._rows = [c for c, (value, column) in enumerate(zip(self.shared, columns))
                      if value is None and column.dtype.kind == "f"]
        self._table = np.array([columns[c] for c in self._rows], dtype=float).reshape(
            len(self._rows), len(columns[0]))
        # The choices that vary (strings), one per scene: a take each.
        self._choices = [c for c, value in enumerate(self.shared)
                         if value is None and c not in self._rows]

    def at(self, grains):
        if not self.varies:
            return list(self.shared)
        scene = self.of_grain.take(grains)
        values = list(self.shared)
        for c, row in zip(self._rows, self._table.take(scene, axis=1)):
            values[c] = row
        for c in self._choices:
            values[c] = self.columns[c].take(scene)
        return values


EnergyLedger = collections.namedtuple("EnergyLedger", "energy0 wall_work wall_power law_energy")
EnergyLedger.__doc__ = """A scene's energy bookkeeping (J/m, W/m), what a run that goes on
carries over: its total energy at the start of the run (with what it had
dissipated before), the walls' work since, the walls' power at the last step
(the trapezoidal rule's next term) and the tangential law's energy balance."""


class SceneView(StateMeasures):
    """Scene s of a ``Simulation`` as it is now: its grains, segments and
    contacts copied out and numbered as the scene alone numbers them, with
    the attributes a ``StateMeasures`` and ``frame_arrays`` read: its
    energies, observables, energy check and frame are the scene's own.

    Attributes: x, v, w, r, mass, inertia, species, force, torque, contact, ends,
    gravity (2,), omega_wall, rotate_boundary (whether its segments turn),
    law (its ``ContactLaw``), kn, kt, slip_reset, dt, time, steps, energy0,
    wall_work, law_energy (floats), rebuilds (the Simulation's, or
    ``rebuilds`` when given); for a heated scene temperature (n,) K,
    segment_heat_flow (nseg,) W/m, wall_heat (J/m), heat_capacity (n,) m c,
    wall_temperature (nseg,), conductivity (n,) and wall_conductivity
    ((nseg,), or None: the grains'), else None.
    """

    def __init__(self, sim, s, rebuilds=None):
        scenes = sim.scenes
        grains, segments = scenes.grains(s), scenes.segments(s)
        for name in ("x", "v", "w", "r", "mass", "inertia", "force", "torque", "species"):
            setattr(self, name, getattr(sim, name)[grains].copy())
        self.law = sim.law.scene(s)
        self.contact = scenes.scene_contacts(s, sim.contact)
        if self.contact.rolling is not None and not self.law.rolling_friction:
            # (the zero rolling springs of a scene without, beside scenes with)
            self.contact = self.contact._replace(rolling=None, couple=None)
        if self.contact.event is not None and not sim.collisions[s]:
            self.contact = self.contact._replace(event=None)  # (a scene that does not record)
        self.ends = sim.ends[segments].copy()
        self.gravity = sim.gravity[s].copy()
        self.omega_wall = float(sim.omega_wall[s])
        self.rotate_boundary = bool(sim.boundary.turning[s])
        self.kn, self.kt, self.slip_reset = self.law.kn, self.law.kt, self.law.slip_reset
        self.dt, self.time, self.steps = float(sim.dt[s]), float(sim.time[s]), sim.steps
        # (energy0: nan while the Simulation is being made, which asks the
        # views for their energies)
        self.energy0 = float(getattr(sim, "energy0", np.full(scenes.count, math.nan))[s])
        self.wall_work, self.law_energy = float(sim.wall_work[s]), float(sim.law_energy[s])
        self.rebuilds = sim.rebuilds if rebuilds is None else rebuilds
        # A heated scene's temperatures, its segments' heat flow (W/m) at the
        # last step and what its walls gave its grains (J/m); None without.
        hot = sim._heat is not None and sim.heated[s]
        self.temperature = sim.temperature[grains].copy() if hot else None
        self.segment_heat_flow = sim._heat.heat_flow[segments].copy() if hot else None
        self.wall_heat = float(sim._heat.wall_heat[s]) if hot else None
        self.heat_capacity = sim._heat.capacity[grains].copy() if hot else None
        self.wall_temperature = sim._heat.wall_temperature[segments].copy() if hot else None
        self.conductivity = sim._heat.conductivity[grains].copy() if hot else None
        walls_k = None if not hot else sim._heat.wall_conductivity
        self.wall_conductivity = None if walls_k is None else walls_k[segments].copy()


class Ensemble:
    """K independent scenes stepped together, in the arrays of one
    ``Simulation`` (its ``SceneIndex``), so that a step's fixed cost (some 300
    NumPy calls) is paid once for all K: the lever for the small scenes of a
    sweep or of repeated starts (.readme/ensembles.md), and, with K = 1, a
    lone run.

    Design: a scene index.  Every scene keeps its own coordinates (each mill
    turns about the origin, the scenes lie on top of one another) and the
    neighbour search bins each scene into its own layer of cells
    (``grain_pairs``' ``scene_of_grain``), so no grain ever meets a grain or
    segment of another scene.  Every operation of a step is element-wise per
    grain or per contact, each with its scene's time step and contact law
    (``SceneIndex.at_contacts``), the contacts keep a lone run's order (sorted
    by grain) and each grain's forces are summed in that order: a scene moves
    to the bit as it does alone.  Translated copies side
    by side would have needed no new search, but they round the coordinates
    differently and drift apart from the scene alone like round-off.  The
    walls' power is summed per scene as the scene alone sums it
    (``SceneIndex.sum_by_scene``), so a frame's dissipated energy is the
    lone run's too; only the tangential law's balance (``law_energy``, read
    by the energy check's message) is summed in another order
    (``SceneIndex.reduce_by_scene``), equal to a lone run's within round-off.

    Each scene keeps its own settings: time step (``dt``), contact law
    (``param``, slip reset), mesh, grains, speed, gravity, turning or not,
    and its own clock (one step of the ensemble is one step of each, at its
    own dt).  The scenes start at one step (their times are their own).  A
    scene that goes unstable in ``step`` leaves
    alone (the others go on from where they were, exactly); ``remove`` takes
    out scenes that have finished.  Each scene's measures (energies,
    observables, energy check, frames) are those of its ``view``, numbered as
    a lone run numbers.

    Parameters
    ----------
    scenes : list of ``Scene`` (or meta dicts).  states : list of ``State``,
        one per scene, all at one time and step.
    keys : a label per scene (default 0 to K-1), kept as scenes leave.
    brief_api : step through the brief's list functions (``Simulation.step``'s
        ``brief_api``; an ensemble of one scene).
    options : skin, overlap_limit, as for ``Simulation``.

    Attributes
    ----------
    keys : the labels of the scenes still in.  sim : the Simulation.
    steps, brief_api.  rebuilds : neighbour-list builds so far.  Each scene's
    time step and time are its ``view(key)``'s ``dt`` and ``time``.
    """

    def __init__(self, scenes, states, keys=None, brief_api=False, **options):
        scenes = [s if isinstance(s, Scene) else Scene.from_meta(s) for s in scenes]
        keys = list(range(len(scenes))) if keys is None else list(keys)
        if not len(scenes) == len(states) == len(keys) or not scenes:
            raise ValueError(f"an ensemble needs one state and one key per scene, got "
                             f"{len(scenes)} scenes, {len(states)} states, {len(keys)} keys")
        for key, state in zip(keys, states):
            if state.step != states[0].step:
                raise ValueError(f"scene {key!r} is at step {state.step}, scene {keys[0]!r} "
                                 f"at step {states[0].step}: the scenes of an ensemble start "
                                 f"at one step")
        if brief_api and len(scenes) > 1:
            raise ValueError(f"the brief's list API steps one scene, got {len(scenes)}: "
                             f"an ensemble of several steps on the fast path")
        self.brief_api, self._options, self._rebuilds_before, self.sim = (
            bool(brief_api), options, 0, None)
        self._build(keys, scenes, states, [None] * len(keys))

    @classmethod
    def _continued(cls, keys, scenes, states, ledgers, brief_api, options, collisions=None):
        """The ensemble of scenes that go on from ``states`` (``_build``)."""
        ensemble = cls.__new__(cls)
        ensemble.brief_api, ensemble._options = brief_api, options
        ensemble._rebuilds_before, ensemble.sim = 0, None
        ensemble._build(keys, scenes, states, ledgers, collisions)
        return ensemble

    def _build(self, keys, scenes, states, ledgers, collisions=None):
        """Make the Simulation of ``scenes`` in ``states``; ``ledgers``: per
        scene None (a start: its energy from the state) or the
        ``EnergyLedger`` of the run it continues; ``collisions``: per scene
        None or the ``CollisionRecord`` it had not handed over."""
        self.keys, self._scene_of_key = list(keys), dict(zip(keys, scenes))
        index = SceneIndex([len(s.radius) for s in scenes], [len(s.segments) for s in scenes])
        history = index.joined_history([
            None if state.history is None else _check_history(
                state.history, len(scene.radius), len(scene.segments))
            for scene, state in zip(scenes, states)])
        sim = Simulation(
            np.concatenate([np.reshape(s.x, (-1, 2)) for s in states]),
            np.concatenate([np.reshape(s.v, (-1, 2)) for s in states]),
            np.concatenate([np.reshape(s.w, -1) for s in states]),
            np.concatenate([s.radius for s in scenes]),
            np.concatenate([s.grain_density for s in scenes]),
            np.concatenate([s.segments for s in scenes]),
            [ContactLaw.of_scene(s) for s in scenes], [float(s.dt) for s in scenes],
            gravity=np.array([s.gravity for s in scenes], dtype=float),
            omega_wall=[float(s.omega) for s in scenes],
            rotate_boundary=[bool(s.rotate_boundary) for s in scenes],
            time=[float(state.time) for state in states], step=states[0].step, history=history,
            dissipated_energy=[0.0 if ledger is not None else state.dissipated_energy
                               for state, ledger in zip(states, ledgers)],
            scenes=index, species=np.concatenate([s.species for s in scenes]),
            collisions=[bool(s.collisions) for s in scenes],
            **_ensemble_heat(scenes, states), **self._options)
        for s, state in enumerate(states):
            if state.forces is not None:  # (a resumed scene: the forces of its frame)
                grains = index.grains(s)
                n = grains.stop - grains.start
                sim.force[grains] = _check_array("forces[0]", state.forces[0], (n, 2))
                sim.torque[grains] = _check_array("forces[1]",
                                                  np.reshape(state.forces[1], -1), (n,))
            if ledgers[s] is not None:
                sim.carry_ledger(s, ledgers[s])
            if collisions is not None and collisions[s] is not None:
                sim._collisions.carry(s, collisions[s])
        if self.sim is not None:
            self._rebuilds_before += self.sim.rebuilds
        self.sim = sim

    def __len__(self):
        return len(self.keys)

    steps = property(lambda self: self.sim.steps, doc="step count.")
    rebuilds = property(lambda self: self._rebuilds_before + self.sim.rebuilds,
                        doc="neighbour-list builds so far, over every Simulation it made.")

    def view(self, key):
        """Scene ``key`` as it is now: a ``SceneView``."""
        return self.sim.view(self.keys.index(key), self.rebuilds)

    def take_collisions(self, key):
        """Scene ``key``'s ``CollisionRecord`` since its last take
        (``Simulation.take_collisions``)."""
        return self.sim.take_collisions(self.keys.index(key))

    def step(self, nsteps):
        """Advance every scene ``nsteps`` steps.  A scene that goes unstable
        leaves, and the others go on exactly as they would have without it.

        Returns
        -------
        dict
            {key: InstabilityError} of the scenes that left, each error the
            one the scene alone raises (its step, its own grain numbers).
        """
        failed, target = {}, self.steps + int(nsteps)
        while self.keys and self.steps < target:
            before = self._snapshot()
            try:
                self.sim.step(target - self.steps, self.brief_api)
            except InstabilityError as err:
                if err.grain is None:
                    raise
                key = self.keys[self.sim.scenes.scene_of_grain(err.grain)]
                parts = self._parts(before)
                failed[key] = err if len(self.keys) == 1 else self._alone(key, parts, target, err)
                self._rebuild(parts, leaving={key})
        return failed

    def remove(self, keys):
        """Take the scenes ``keys`` out (finished), the others going on exactly."""
        self._rebuild(self._parts(self._snapshot()), leaving=set(keys))

    def _snapshot(self):
        """What every scene goes on from, copied (a few arrays: it is taken
        before every ``step``, and split into scenes only when needed)."""
        sim = self.sim
        heat = sim._heat
        return _EnsembleSnapshot(sim.x.copy(), sim.v.copy(), sim.w.copy(), sim.force.copy(),
                                 sim.torque.copy(), sim.contact,
                                 [sim.ledger(s) for s in range(len(self.keys))],
                                 sim.time.copy(), sim.steps,
                                 None if sim._collisions is None else sim._collisions.state(),
                                 None if heat is None else sim.temperature.copy(),
                                 None if heat is None else heat.wall_heat.copy())

    def _parts(self, snapshot):
        """The (key, Scene, State, EnergyLedger, CollisionRecord or None) of
        each scene of a snapshot, each numbered as the scene alone."""
        parts, sim = [], self.sim
        index = sim.scenes
        for s, key in enumerate(self.keys):
            grains = index.grains(s)
            c = index.scene_contacts(s, snapshot.contact)
            if c.event is not None and not sim.collisions[s]:
                c = c._replace(event=None)
            hot = snapshot.temperature is not None and sim.heated[s]
            state = State(snapshot.x[grains], snapshot.v[grains], snapshot.w[grains],
                          float(snapshot.time[s]), snapshot.steps,
                          c, (snapshot.force[grains], snapshot.torque[grains]), 0.0,
                          snapshot.temperature[grains] if hot else None,
                          float(snapshot.wall_heat[s]) if hot else 0.0)
            record = (sim._collisions.part(s, snapshot.collisions)[0]
                      if sim.collisions[s] else None)
            parts.append((key, self._scene_of_key[key], state, snapshot.ledgers[s], record))
        return parts

    def _rebuild(self, parts, leaving):
        kept = [part for part in parts if part[0] not in leaving]
        if kept:
            keys, scenes, states, ledgers, collisions = zip(*kept)
            self._build(keys, scenes, states, ledgers, collisions)
        else:  # (the last Simulation stays, for the time and the counts)
            self.keys, self._scene_of_key = [], {}

    def _alone(self, key, parts, target, err):
        """The error scene ``key`` raises stepped alone from ``parts`` to step
        ``target`` (a lone run's message), or ``err`` if it does not fail."""
        _, scene, state, ledger, record = next(part for part in parts if part[0] == key)
        alone = Ensemble._continued([key], [scene], [state], [ledger], False, self._options,
                                    [record])
        failed = alone.step(target - alone.steps)
        return failed.get(key, err)


_EnsembleSnapshot = collections.namedtuple(
    "_EnsembleSnapshot", "x v w force torque contact ledgers time steps collisions temperature "
                         "wall_heat")


# ------------------------------------------------------------------ stress ---

def compute_stress_tensor(c, x, p, R, r=None):
    """Average stress tensor of the contacts around grid points.

    sigma(p) = 1/(pi R^2) * sum over contacts with contact point within R of
    p of f (x) l (compression positive).  f is the force on grain i; l is
    x_i - x_j for two grains, and the vector from the contact point to grain i
    for a wall contact.

    Parameters
    ----------
    c : list of contact records.  x : (n, 2) positions, m.
    p : (m, 2) grid points, m.  R : averaging radius, m.
    r : (n,) radii, optional.  With radii, a grain-grain contact point is the
        middle of the overlap and wall contacts are counted; without, the
        contact point is the middle of the two centres and wall contacts
        (whose branch needs the radius) are left out.

    Returns
    -------
    sigma : (m, 2, 2), Pa (N/m of contact force per metre of depth, times m, over m^2).
    """
    x = _check_points("x", x)
    p = _check_points("p", p)
    R = float(R)
    if not (R > 0 and math.isfinite(R)):
        raise ValueError(f"R must be a positive radius, got {R!r}")
    contacts = contact_arrays(c)
    _check_contact_indices(contacts.kind, contacts.i, contacts.j, len(x), None)
    if r is not None:
        x, r = _check_grains(x, r)
    return contact_stress(contacts, x, p, R, r)


def contact_stress(contacts, x, p, R, r=None):
    """``compute_stress_tensor`` of ``Contacts`` (unchecked), (m, 2, 2), Pa:
    what millRun writes in every frame from ``Simulation.contact``."""
    point, branch = contact_points_and_branches(contacts, x, r)
    force = contacts.force
    if r is None:
        grain = contacts.kind == GRAIN
        point, branch, force = point[grain], branch[grain], force[grain]
    return stress_from_contacts(point, branch, force, p, R)


def stress_grid(ends, mean_diameter):
    """The brief's grid: spacing 2 sqrt(2) d over the boundary's bounding box,
    keeping the points inside the boundary polygon; returns (points, R = 2d)."""
    d = float(mean_diameter)
    spacing = 2.0 * math.sqrt(2.0) * d
    pts = ends.reshape(-1, 2)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    gx = np.arange(lo[0] + 0.5 * spacing, hi[0], spacing)
    gy = np.arange(lo[1] + 0.5 * spacing, hi[1], spacing)
    grid = np.stack(np.meshgrid(gx, gy, indexing="ij"), axis=-1).reshape(-1, 2)
    return grid[points_inside(grid, ends)], 2.0 * d


def contact_points_and_branches(contacts, x, r=None):
    """Contact points (q, 2) and branch vectors (q, 2) of ``Contacts``, as
    ``compute_stress_tensor`` defines them (with or without radii)."""
    kind, a, b, dn, normal = contacts.kind, contacts.i, contacts.j, contacts.dn, contacts.normal
    grain = (kind == GRAIN)[:, None]
    xa, xb = _take(x, a), _take(x, np.where(kind == GRAIN, b, 0))
    branch = np.where(grain, xa - xb, 0.0)
    if r is None:
        return np.where(grain, 0.5 * (xa + xb), xa), branch
    # Middle of the overlap between two grains; the closest point of the
    # segment, r_i + dn behind grain i, for a wall.
    depth = (r.take(a) + np.where(grain[:, 0], 0.5, 1.0) * dn)[:, None]
    return xa - depth * normal, np.where(grain, branch, depth * normal)


def stress_from_contacts(point, branch, force, p, R):
    """sigma (m, 2, 2) from contact points, branches and forces; grid points
    and contact points meet by cell binning with cells of size R."""
    m = len(p)
    sigma = np.zeros((m, 2, 2))
    if m == 0 or len(point) == 0:
        return sigma
    grid = _CellGrid(np.minimum(_bounds(p)[0], _bounds(point)[0]),
                     np.maximum(_bounds(p)[1], _bounds(point)[1]), R)
    order = grid.bin(grid.keys(p))
    ckeys = grid.keys(point)
    ny = grid.shape[1]
    for off in (-ny - 1, -ny, -ny + 1, -1, 0, 1, ny - 1, ny, ny + 1):
        q, position = _expand_ranges(*grid.ranges(ckeys + off))
        gp = order[position]
        d = point[q] - p[gp]
        inside = d[:, 0] ** 2 + d[:, 1] ** 2 <= R * R
        q, gp = q[inside], gp[inside]
        for u in range(2):
            for w_ in range(2):
                sigma[:, u, w_] += np.bincount(gp, force[q, u] * branch[q, w_], m)
    return sigma / (np.pi * R * R)


# ------------------------------------------------------------- diagnostics ---

def kinetic_energy(mass, v):
    """Translational kinetic energy sum m v^2 / 2, J/m."""
    return 0.5 * float(np.dot(mass, v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1])) if len(mass) else 0.0


def rotational_energy(inertia, w):
    """Rotational kinetic energy sum I w^2 / 2, J/m."""
    return 0.5 * float(np.dot(inertia, w * w)) if len(inertia) else 0.0


def potential_energy(mass, x, gravity):
    """Gravitational energy -sum m g.x, J/m (zero at the origin); ``gravity``
    (2,), or one row per grain (n, 2) (an ensemble's scenes)."""
    gravity = np.asarray(gravity, dtype=float)
    if gravity.ndim == 2:
        return -float(np.dot(mass, x[:, 0] * gravity[:, 0] + x[:, 1] * gravity[:, 1]))
    return -float(np.dot(mass, x @ gravity)) if len(mass) else 0.0


def elastic_energy(dn, tangential_displacement, kn, kt, rolling_displacement=None):
    """Energy stored in the contact springs, J/m:
    sum 2/5 kn overlap^(5/2) + 1/2 kt dt^2 (+ 1/2 kt dr^2, the rolling
    springs' with rolling resistance: ``rolling_resistance``)."""
    overlap = np.maximum(-np.asarray(dn, dtype=float), 0.0)
    disp = np.asarray(tangential_displacement, dtype=float)
    energy = float(0.4 * kn * (overlap ** 2.5).sum() + 0.5 * kt * (disp * disp).sum())
    if rolling_displacement is not None:
        energy += 0.5 * kt * float(np.dot(rolling_displacement, rolling_displacement))
    return energy


def max_relative_overlap(dn, kind, a, b, r):
    """Largest overlap divided by the smaller radius of the contact, -."""
    if len(dn) == 0:
        return 0.0
    return float(np.max(np.maximum(-dn, 0.0) / _smaller_radius(kind, a, b, r)))


def _smaller_radius(kind, a, b, r):
    """The smaller radius of each contact's grains (the grain's, for a wall)."""
    grain = kind == GRAIN
    return np.where(grain, np.minimum(r[a], r[np.where(grain, b, a)]), r[a])


# ------------------------------------------------------------- observables ---
#
# What a mill user asks of a run: the torque and the power the motor gives,
# the charge's dynamic angle of repose (from its centre of mass and from its
# free surface), how many grains fly or ride with the wall, and from these
# the flow regime (Mellmann 2001, Powder Technology 118, 251-270); and, with
# two kinds of grain, how mixed they are and where each kind goes.
#
# Frame of reference, as millRun sets it up: the mill turns about the
# origin, counter-clockwise for omega > 0, and gravity points along -y.  The
# bottom of a counter-clockwise shell, at (0, -R), moves at omega x (0, -R)
# = (omega R, 0), towards +x: it drags the charge up the right side.  So for
# omega > 0 the centre of mass lies at x > 0, the angles of repose are
# positive, and in a steady state the motor torque M g x_com and the power
# omega M g x_com are positive (the torque balance, ``motor_torque``).

OBSERVABLES = {
    # key: (unit, meaning), the keys of ``observables``
    "motor_torque": ("N m/m", "torque of the walls on the grains about the mill axis, "
                              "counter-clockwise > 0: what the motor gives"),
    "power": ("W/m", "power draw, omega * motor_torque"),
    "com_x": ("m", "centre of mass of the charge, x"),
    "com_y": ("m", "centre of mass of the charge, y"),
    "angle_com": ("deg", "angle of repose from the centre of mass, atan2(x_com, -y_com), "
                         "> 0 when the charge is lifted to +x"),
    "angle_surface": ("deg", "angle of the least-squares free surface to the horizontal, "
                             "> 0 rising to +x; NaN where undefined"),
    "free_flight": ("-", "fraction of the grains without any contact"),
    "co_rotating": ("-", "fraction of the grains moving with the wall's rigid rotation, "
                         "to within 10 % of its speed"),
    "kinetic_energy": ("J/m", "translational kinetic energy of the grains"),
    "rotational_energy": ("J/m", "rotational kinetic energy of the grains"),
    # Mixing and segregation of species 0 and 1 (format version 3; NaN in a
    # run of one species, where com0 is the charge's centre of mass).
    "mixing_index": ("-", "Lacey mixing index of species 0 over cells of the bed, 0 "
                          "segregated, 1 random (lacey_mixing_index); NaN with one species"),
    "mixing_left_out": ("-", "fraction of the grains in cells left out of mixing_index "
                             "(under MIXING_MIN_GRAINS grains)"),
    "segregation_index": ("-", "radial segregation index (d_1 - d_0)/R_g, > 0 when species 0 "
                               "is nearer the bed's core (radial_segregation_index)"),
    "com0_x": ("m", "centre of mass of species 0, x"),
    "com0_y": ("m", "centre of mass of species 0, y"),
    "com1_x": ("m", "centre of mass of species 1, x (NaN with one species)"),
    "com1_y": ("m", "centre of mass of species 1, y (NaN with one species)"),
}
# The observables of mixing and segregation, new in format version 3.
SPECIES_OBSERVABLES = ("mixing_index", "mixing_left_out", "segregation_index", "com0_x",
                       "com0_y", "com1_x", "com1_y")

REGIMES = ("at rest", "slipping", "slumping", "rolling", "cascading", "cataracting",
           "centrifuging")

# Free surface (``free_surface_angle``).
SURFACE_COLUMN_WIDTH = 1.5   # width of a column, in mean grain diameters (> 1: each
                             # column holds a grain of a top row of touching grains)
SURFACE_TRIM = 0.15          # fraction of the surface's length left out at each end
SURFACE_MIN_COLUMNS = 4      # fewer columns left: no surface
SURFACE_MIN_OFFSET = 0.15    # |x_com| below this times mean |x|: no surface (a ring)

# Regime criteria (``classify_regime``), measured on the scenes of
# tests/test_observables.py (60 grains of radius 5-7 mm, restitution 0.5,
# mu = 0.5, in meshes/drum.msh and meshes/mill.msh) and on millRun's default
# scene; other materials may need other values, hence the names.
REST_WALL_SPEED = 1e-9           # m/s: a wall slower than this does not turn
CENTRIFUGING_CO_ROTATING = 0.5   # mean co-rotating fraction, at least
CENTRIFUGING_COM_OFFSET = 0.15   # |mean centre of mass| / drum radius, at most
SLIPPING_ANGLE = 5.0             # deg: mean angle_com (turned with omega) below it
CATARACTING_FREE_FLIGHT = 0.25   # mean free-flight fraction, at least
SLUMPING_RISE = 0.5              # fraction of the window angle_com rises with the wall
RISE_BAND = (0.5, 1.5)           # ... at a rate within these multiples of omega
CASCADING_FREE_FLIGHT = 0.08     # mean free-flight fraction, at least


def contact_points(contacts, x, r):
    """The point where each contact's force acts: the middle of the overlap,

        p = x_i - (r_i - delta/2) n,   delta = -dn (the overlap),

    for a grain pair (the same point seen from j: x_j + (r_j - delta/2) n)
    and for a wall contact (halfway between grain i's surface and the
    segment).  This must be the point whose lever arm turns the grain's
    spin (``relative_velocity``'s arms r + dn/2, whose torques -(r + dn/2) ft
    ``sum_wrenches`` adds up): only then do the forces of a grain pair exert
    no net torque about any axis, and the torque of the walls
    (``motor_torque``) is all the charge's angular momentum changes by,
    besides gravity (tests/test_observables.py checks both to round-off).

    Parameters
    ----------
    contacts : ``Contacts`` (kind, i, dn, normal are read).
    x : (n, 2) positions, m.  r : (n,) radii, m.

    Returns
    -------
    p : (q, 2) contact points, m.
    """
    lever = lever_arm(r, contacts.i, contacts.dn)
    return _take(x, contacts.i) - lever[:, None] * contacts.normal


def motor_torque(contacts, x, r):
    """Torque about the mill axis (the origin) of the forces the walls exert
    on the grains, N m per metre of depth:

        T = sum over wall contacts of p x F = p_x F_y - p_y F_x   (+ M),

    F the contact force on the grain (``contacts.force``), p its point of
    action (``contact_points``), M the couple of rolling resistance on it
    (``contacts.couple``, where the law has it).  The grains push the walls back with -F,
    so T is the torque the motor must give to keep the mill turning at
    constant speed; counter-clockwise > 0.  In a steady state the walls'
    torque balances gravity's on the charge, T = -sum m (x x g) = M g x_com
    for g = (0, -g) (angular momentum about the axis, time-averaged).

    Parameters
    ----------
    contacts : ``Contacts``; only its rows of kind WALL count.
    x : (n, 2) positions, m.  r : (n,) radii, m.

    Returns
    -------
    float, N m/m.
    """
    wall = _indices(contacts.kind == WALL)
    if len(wall) == 0:
        return 0.0
    p = _take(contact_points(contacts, x, r), wall)
    force = _take(contacts.force, wall)
    torque = float(np.dot(p[:, 0], force[:, 1]) - np.dot(p[:, 1], force[:, 0]))
    if contacts.couple is not None:  # rolling resistance: the walls' couples on the grains
        torque += float(contacts.couple.take(wall).sum())
    return torque


def power_draw(contacts, x, r, omega):
    """Power the motor gives the mill, P = omega T, W per metre of depth:
    ``omega`` (rad/s) times ``motor_torque`` (N m/m)."""
    return float(omega) * motor_torque(contacts, x, r)


def centre_of_mass(mass, x):
    """Centre of mass of the grains, sum m x / sum m, (2,) m (NaN for no
    grain).  ``mass`` (n,) kg/m, ``x`` (n, 2) m."""
    mass = np.asarray(mass, dtype=float)
    total = float(mass.sum())
    if not total > 0:
        return np.full(2, np.nan)
    return np.array([np.dot(mass, x[:, 0]), np.dot(mass, x[:, 1])]) / total


def repose_angle_from_centre(centre):
    """Angle of repose from the centre of mass, radians:

        theta = atan2(x_com, -y_com),

    the angle between the downward vertical through the mill axis and the
    line from the axis to the centre of mass (gravity along -y, axis at the
    origin).  For a flat bed in a round drum it is the angle of the surface
    to the horizontal, since a circular segment's centroid lies on the
    perpendicular to its chord through the centre.  Positive when the charge
    is lifted to +x, as a counter-clockwise mill (omega > 0) lifts it.
    """
    return math.atan2(float(centre[0]), -float(centre[1]))


def free_surface_angle(x, r, contacts=None):
    """Angle of the charge's free surface to the horizontal, radians, > 0
    when the surface rises towards +x, from a least-squares line through
    the surface grains.

    The surface grains: the grains are cut into columns of width
    ``SURFACE_COLUMN_WIDTH`` mean diameters perpendicular to the surface,
    and each column's surface grain is the one whose top (its centre plus
    its radius, along the surface's normal, away from the bed) reaches
    farthest from the drum wall.  The columns of the outer
    ``SURFACE_TRIM`` of the surface's length at each end (where it meets
    the wall, or lifters hold grains above it) are left out, and the line
    h = a + b s is fitted by least squares to the tops (s, h) of the
    others.  The surface direction comes from the centre of the grains'
    areas first (a flat bed's surface is perpendicular to the line from the
    axis to it), then once more from that first fit.  With ``contacts``,
    grains without any contact (in free flight above the bed) are left out.

    Parameters
    ----------
    x : (n, 2) positions, m (axis at the origin, gravity along -y).
    r : (n,) radii, m.
    contacts : ``Contacts``, optional.

    Returns
    -------
    (angle, ok) : angle in radians and True, or (NaN, False) where there is
    no surface to fit:

    * fewer than ``SURFACE_MIN_COLUMNS`` columns (an empty drum, a few
      grains);
    * a centre within ``SURFACE_MIN_OFFSET`` times the grains' mean
      distance of the axis (a uniform ring of centrifuged grains, a full
      drum);
    * a surface passing above the axis with no grain within two mean
      diameters of it: the column tops found lie beyond the axis, on the
      far side of a ring (a centrifuged charge whose ring is uneven).
    """
    x = np.asarray(x, dtype=float)
    r = np.asarray(r, dtype=float)
    if contacts is not None and len(x):
        touching = _contact_counts(contacts, len(x)) > 0
        x, r = x[touching], r[touching]
    if len(x) < SURFACE_MIN_COLUMNS:
        return math.nan, False
    area = r * r
    centre = centre_of_mass(area, x)
    distance = np.hypot(x[:, 0], x[:, 1])
    reach = float(np.dot(area, distance)) / float(area.sum())
    if not math.hypot(centre[0], centre[1]) > SURFACE_MIN_OFFSET * reach:
        return math.nan, False
    angle = math.atan2(centre[1], centre[0]) + 0.5 * math.pi
    diameter = 2.0 * float(r.mean())
    for _ in range(2):
        fit = _surface_fit(x, r, angle, SURFACE_COLUMN_WIDTH * diameter)
        if fit is None:
            return math.nan, False
        slope, height = fit
        angle += math.atan(slope)
    if height > 0 and not distance.min() < 2.0 * diameter:
        return math.nan, False
    return math.atan2(math.sin(angle), math.cos(angle)), True


def _surface_fit(x, r, angle, width):
    """The least-squares line h = a + b s through the column tops of grains
    (x, r), in the frame turned by ``angle`` about the axis (s along the
    surface, h away from the bed): (b, a), a the height of the line over the
    axis, m; None with fewer than SURFACE_MIN_COLUMNS columns left."""
    s, h = _rotated(x[:, 0], x[:, 1], -angle)
    h = h + r
    column = np.floor((s - s.min()) / width).astype(np.int64)
    order = np.lexsort((h, column))
    column = column.take(order)
    top = order[np.append(column[1:] != column[:-1], True)]
    st, ht = s.take(top), h.take(top)
    low, high = st.min(), st.max()
    trim = SURFACE_TRIM * (high - low)
    keep = (st >= low + trim) & (st <= high - trim)
    if np.count_nonzero(keep) < SURFACE_MIN_COLUMNS:
        return None
    st, ht = st[keep], ht[keep]
    ds = st - st.mean()
    slope = float(np.dot(ds, ht - ht.mean()) / np.dot(ds, ds))
    return slope, float(ht.mean() - slope * st.mean())


def _contact_counts(contacts, n):
    """Number of contacts of each of n grains, (n,): a grain pair counts for
    both its grains, a wall contact for its grain."""
    grain = contacts.kind == GRAIN
    return (np.bincount(contacts.i, minlength=n)
            + np.bincount(contacts.j[grain], minlength=n))


def free_flight_fraction(contacts, n):
    """Fraction of the n grains that touch nothing (no grain, no wall), -;
    NaN for n = 0.  ``contacts``: ``Contacts``."""
    if n == 0:
        return math.nan
    return float(np.count_nonzero(_contact_counts(contacts, n) == 0)) / n


def co_rotating_fraction(x, v, omega, tolerance=0.1):
    """Fraction of the grains moving with the wall's rigid rotation, -:
    those whose velocity differs from omega x x = omega (-y, x) by at most
    ``tolerance`` times that rigid speed,

        |v - omega x x| <= tolerance |omega| |x|.

    A grain at rest in a turning drum is not co-rotating (|v - omega x x| =
    |omega| |x|); in a drum at rest (omega = 0) only grains at rest are.
    ``x``, ``v``: (n, 2), m and m/s; ``omega``: rad/s.  NaN for no grain.
    """
    n = len(x)
    if n == 0:
        return math.nan
    dx = v[:, 0] + omega * x[:, 1]
    dy = v[:, 1] - omega * x[:, 0]
    rigid2 = (tolerance * omega) ** 2 * (x[:, 0] * x[:, 0] + x[:, 1] * x[:, 1])
    return float(np.count_nonzero(dx * dx + dy * dy <= rigid2)) / n


# Mixing and segregation of two kinds of grain.  ``species`` (n,) labels
# each grain 0 or 1 (millRun's --species: the order of the specs); the
# labels do not enter the dynamics, where a grain's radius and density say
# what it is.

MIXING_CELL = 3.0        # side of a cell of the mixing index, in mean grain diameters:
#                          some 9 grains in a packed bed, fine enough that a layer
#                          of half the default mill's charge is two cells thick (at
#                          4 diameters the cells on a layered start's interface
#                          read M = 0.28, at 3 0.08), coarse enough that random
#                          labels of its bed scatter M by only 0.03
MIXING_MIN_GRAINS = 5    # a cell with fewer grains is left out: its fraction moves in
#                          steps of 1/5 or more, the bed's thin edge or flying grains


def lacey_mixing_index(x, r, species, cell=None, min_grains=MIXING_MIN_GRAINS):
    """Lacey's mixing index of species 0 among the grains (Lacey 1954,
    J. Appl. Chem. 4, 257-268), and the fraction of the grains left out.

    The grains are binned into square cells of side ``cell`` (default
    MIXING_CELL mean diameters of the species of larger grains, so that the
    cells among the large grains hold enough of them; those among the small
    grains hold more) on a grid from the lower left corner of the grains'
    bounding box; a cell with fewer than ``min_grains`` grains is left
    out (the bed's thin free edge, flying grains: their fractions are too
    coarse to say anything).  Over the Nc cells kept, holding N grains of
    which a fraction P are of species 0, cell i holding n_i grains of which a
    fraction phi_i,

        s^2  = sum_i n_i (phi_i - P)^2 / N        (the grain-weighted variance)
        s0^2 = P (1 - P)                          (fully segregated: phi_i 0 or 1)
        sr^2 = P (1 - P) (Nc - 1) / (N - 1)       (random labels)
        M    = (s0^2 - s^2) / (s0^2 - sr^2),

    so M = 0 for a fully segregated bed and M = 1 for a random one.  sr^2 is
    the exact mean of s^2 over the random labellings of the N grains with P
    held (phi_i hypergeometric), so M's mean over them is 1 exactly; Lacey's
    P (1 - P) / n (n = N / Nc) is its limit for many cells.  M is unchanged
    when species 0 and 1 swap labels.

    Finite-cell bias: s0^2 - s^2 = sum_i n_i phi_i (1 - phi_i) / N, so a bed
    whose two species are apart, but meet inside cells along their
    interface, has M = that sum / (s0^2 - sr^2) > 0: at most a quarter of the
    share of grains in the interface's cells, over s0^2 - sr^2 (0 when the
    interface follows cell edges).

    Parameters
    ----------
    x : (n, 2) positions, m.  r : (n,) radii, m.  species : (n,) 0 or 1.
    cell : cell side, m.  min_grains : fewest grains a cell counts with.

    Returns
    -------
    (M, left_out) : floats; M NaN where undefined (one species among the
    grains kept, or fewer than two cells), left_out the fraction of the
    grains in cells left out (NaN for no grain).
    """
    n = len(x)
    if n == 0:
        return math.nan, math.nan
    if cell is None:
        cell = MIXING_CELL * 2.0 * max(float(r[species == k].mean()) for k in (0, 1)
                                       if np.any(species == k))
    lo = x.min(axis=0)
    index = np.floor((x - lo) / cell).astype(np.intp)
    columns = int(index[:, 1].max()) + 1
    key = index[:, 0] * columns + index[:, 1]
    grains = np.bincount(key)
    first = np.bincount(key, weights=(species == 0))
    kept = grains >= min_grains
    grains, first = grains[kept], first[kept]
    total, cells = int(grains.sum()), len(grains)
    left_out = 1.0 - total / n
    if cells < 2:
        return math.nan, left_out
    p = float(first.sum()) / total
    s0 = p * (1.0 - p)
    if not s0 > 0:
        return math.nan, left_out
    phi = first / grains
    s2 = float(np.dot(grains, (phi - p) ** 2)) / total
    sr = s0 * (cells - 1) / (total - 1)
    return (s0 - s2) / (s0 - sr), left_out


def radial_segregation_index(x, r, species):
    """The radial segregation index of species 0 in the bed,

        S = (d_1 - d_0) / R_g,

    d_k the mean distance of the grains of species k from the bed's
    centroid c (the grains' area-weighted mean position, which the
    densities do not move), R_g the bed's radius of gyration about it,
    sqrt(sum a_i |x_i - c|^2 / sum a_i), a_i = pi r_i^2.  S > 0 when species
    0 lies nearer the core of the bed than species 1: the radial segregation
    of a rolling drum, where small or dense grains form the core (Nityanand,
    Manley & Henein 1986, Metall. Trans. B 17, 247-257; Khakhar, McCarthy &
    Ottino 1997, Phys. Fluids 9, 3600-3614, measure it by the species'
    radial positions likewise).  Its mean over random labellings of one bed
    is 0: each species' mean distance is then the bed's.  Swapping the
    labels changes its sign.

    ``x`` (n, 2) m, ``r`` (n,) m, ``species`` (n,) 0 or 1.  Returns a float,
    NaN where a species is missing.
    """
    zero = species == 0
    if not (zero.any() and not zero.all()):
        return math.nan
    area = r * r
    centre = np.array([np.dot(area, x[:, 0]), np.dot(area, x[:, 1])]) / area.sum()
    distance = np.hypot(x[:, 0] - centre[0], x[:, 1] - centre[1])
    gyration = math.sqrt(float(np.dot(area, distance * distance)) / float(area.sum()))
    if not gyration > 0:
        return math.nan
    return float(distance[~zero].mean() - distance[zero].mean()) / gyration


def species_centres(mass, x, species):
    """Each species' centre of mass, ``centre_of_mass`` of its grains:
    (2, 2) m, row k for species k (NaN where it has no grain)."""
    return np.array([centre_of_mass(mass[species == k], x[species == k]) for k in (0, 1)])


def observables(sim):
    """The ``OBSERVABLES`` of a ``Simulation``'s current state, as a dict of
    floats (units in ``OBSERVABLES``): motor torque and power (``motor_torque``,
    ``power_draw``), centre of mass and the angle of repose from it
    (``repose_angle_from_centre``, degrees), the free surface's angle
    (``free_surface_angle`` with the contacts, degrees, NaN where undefined),
    free-flight and co-rotating fractions, kinetic and rotational energies,
    and the mixing and segregation of the grains' ``species``
    (``lacey_mixing_index``, ``radial_segregation_index``,
    ``species_centres``; a state without ``species`` is one species)."""
    contacts, x, r, omega = sim.contact, sim.x, sim.r, sim.omega_wall
    torque = motor_torque(contacts, x, r)
    centre = centre_of_mass(sim.mass, x)
    surface, ok = free_surface_angle(x, r, contacts)
    species = getattr(sim, "species", None)
    species = np.zeros(len(x), dtype=np.intp) if species is None else species
    mixing, left_out = lacey_mixing_index(x, r, species)
    centres = species_centres(sim.mass, x, species)
    return {
        "motor_torque": torque,
        "power": omega * torque,
        "com_x": float(centre[0]),
        "com_y": float(centre[1]),
        "angle_com": (math.degrees(repose_angle_from_centre(centre)) if len(x) else math.nan),
        "angle_surface": math.degrees(surface) if ok else math.nan,
        "free_flight": free_flight_fraction(contacts, len(x)),
        "co_rotating": co_rotating_fraction(x, sim.v, omega),
        "kinetic_energy": sim.kinetic_energy(),
        "rotational_energy": sim.rotational_energy(),
        "mixing_index": mixing,
        "mixing_left_out": left_out,
        "segregation_index": radial_segregation_index(x, r, species),
        "com0_x": float(centres[0, 0]), "com0_y": float(centres[0, 1]),
        "com1_x": float(centres[1, 0]), "com1_y": float(centres[1, 1]),
    }


def classify_regime(series, omega, drum_radius, gravity=9.81):
    """The flow regime of a steady window of a run, one of ``REGIMES``
    (Mellmann 2001's names, with "at rest" for a drum that does not turn).

    Parameters
    ----------
    series : dict of equal-length arrays, the keys of ``OBSERVABLES`` and
        "time" (s), sampled over a window where the run is steady (the
        caller's choice, e.g. its second half).
    omega : the mill's angular velocity, rad/s.  drum_radius : m.
    gravity : m/s^2, for the Froude number omega^2 R / g that
        ``regime_measures`` reports beside the criteria.

    Returns
    -------
    str: the first regime of this table whose criterion holds.  The
    measures are ``regime_measures``: means over the window, angles turned
    with omega (a clockwise mill reads as a counter-clockwise one)::

        regime        criterion                          why
        at rest       |omega| R < REST_WALL_SPEED        the wall does not move
                      (1e-9 m/s)
        centrifuging  co_rotating >= CENTRIFUGING_CO_    the charge turns with
                      ROTATING (0.5) and |com| <=        the wall, spread round
                      CENTRIFUGING_COM_OFFSET (0.15) R   the axis (a ring)
        slipping      angle_com < SLIPPING_ANGLE (5 deg) the wall turns without
                                                         lifting the charge
        cataracting   free_flight >= CATARACTING_FREE_   grains thrown free
                      FLIGHT (0.25)                      across the drum
        slumping      rise >= SLUMPING_RISE (0.5)        the bed turns with the
                                                         wall between avalanches
        cascading     free_flight >= CASCADING_FREE_     the surface layer no
                      FLIGHT (0.08)                      longer flows in lasting
                                                         contact: grains hop
        rolling       otherwise                          a steady dense flow
                                                         down the surface

    The free-flight thresholds sit between the scenes they were measured on
    (mean free-flight fraction, 60 grains of radius 5-7 mm): rolling ones
    0.02-0.07 (smooth drum at Froude 0.01-0.05, lifter mill at 0.01),
    cascading ones 0.10-0.20 (smooth drum at 0.1, lifter mill at 0.03-0.1),
    cataracting ones 0.37-0.46 (lifter mill at 0.3-0.8; millRun's default
    scene, 269 grains at 0.3: 0.38), in line with Mellmann's Froude ranges
    (rolling 1e-4 to 1e-2, cascading 1e-3 to 0.1, cataracting 0.1 to 1).
    The rise of a slumping bed (smooth drum at Froude 3e-4 to 1e-3, 60
    grains) is 0.61-0.76, at most 0.36 in the rolling scenes, 0-0.05 in the
    others.  The shape of the surface, which Mellmann uses to tell rolling
    from cascading, is not used: in beds a few grains deep its measure,
    angle_com - angle_surface, is 2-7 deg in every scene, a bed at rest
    included (grains climbing the wall at the ends of the surface), and
    the surface angle of one frame scatters by 4-14 deg.
    """
    m = regime_measures(series, omega, drum_radius, gravity)
    if m["wall_speed"] < REST_WALL_SPEED:
        return "at rest"
    if (m["co_rotating"] >= CENTRIFUGING_CO_ROTATING
            and m["com_offset"] <= CENTRIFUGING_COM_OFFSET):
        return "centrifuging"
    if not m["angle_com"] >= SLIPPING_ANGLE:
        return "slipping"
    if m["free_flight"] >= CATARACTING_FREE_FLIGHT:
        return "cataracting"
    if m["rise"] >= SLUMPING_RISE:
        return "slumping"
    if m["free_flight"] >= CASCADING_FREE_FLIGHT:
        return "cascading"
    return "rolling"


def regime_measures(series, omega, drum_radius, gravity=9.81):
    """The measures of a window of a run that ``classify_regime`` compares
    with its thresholds, and a few more that describe it, as a dict of floats:

    wall_speed : |omega| R, m/s.  froude : omega^2 R / g, -.
    co_rotating, free_flight : means over the window, -.
    com_offset : |mean centre of mass| / R, -.
    angle_com : mean, deg, turned with omega (sign(omega) angle_com).
    angle_swing : standard deviation of angle_com, deg.
    rise : the fraction of the sample intervals over which angle_com grows
        at between RISE_BAND (0.5 and 1.5) times omega: a slumping bed
        turning with the wall (its angle of repose from the centre rises at
        omega exactly while it does), -.  Grains co-rotating one by one
        (co_rotating) tell this less well: at the slow speeds of slumping
        their jitter exceeds 10 % of the wall's speed.
    avalanche_period : the window's duration over the number of times
        angle_com falls through its mean (an avalanche of a slumping bed;
        any large fluctuation otherwise), s; NaN when it never does.
    angle_surface : mean where defined, deg, turned with omega; NaN if never.
    """
    sign = 1.0 if omega >= 0 else -1.0
    time = np.asarray(series["time"], dtype=float)
    com = np.array([np.mean(series["com_x"]), np.mean(series["com_y"])])
    angle = sign * np.asarray(series["angle_com"], dtype=float)
    rise = math.nan
    if omega and len(angle) > 1:
        rate = np.diff(angle) / np.diff(time) / math.degrees(abs(omega))
        rise = float(np.mean((rate > RISE_BAND[0]) & (rate < RISE_BAND[1])))
    above = angle > angle.mean()
    falls = int(np.count_nonzero(above[:-1] & ~above[1:]))
    duration = float(time[-1] - time[0]) if len(time) else 0.0
    surface = sign * np.asarray(series["angle_surface"], dtype=float)
    surface = surface[np.isfinite(surface)]
    return {
        "wall_speed": abs(omega) * drum_radius,
        "froude": omega * omega * drum_radius / gravity if gravity else math.inf,
        "co_rotating": float(np.mean(series["co_rotating"])),
        "free_flight": float(np.mean(series["free_flight"])),
        "com_offset": float(np.hypot(com[0], com[1])) / drum_radius,
        "angle_com": float(np.mean(angle)),
        "angle_swing": float(np.std(angle)),
        "rise": rise,
        "avalanche_period": duration / falls if falls else math.nan,
        "angle_surface": float(np.mean(surface)) if len(surface) else math.nan,
    }


def block_average(values, blocks=10):
    """Mean of a time series and its standard error from block averages.

    The finite values are cut into ``blocks`` consecutive blocks of equal
    length (the first len % blocks values left out), and

        mean = mean of the block means,
        error = std(block means, ddof=1) / sqrt(blocks),

    which holds for correlated samples as long as a block is longer than
    the correlation time.  A series shorter than ``blocks`` uses one block
    per value; with fewer than two values the error is NaN (and the mean
    NaN for none).

    Returns
    -------
    (mean, error) : floats, in the unit of ``values``.
    """
    a = np.asarray(values, dtype=float).ravel()
    a = a[np.isfinite(a)]
    if len(a) == 0:
        return math.nan, math.nan
    nb = max(1, min(int(blocks), len(a)))
    size = len(a) // nb
    means = a[len(a) - nb * size:].reshape(nb, size).mean(axis=1)
    if nb < 2:
        return float(means[0]), math.nan
    return float(means.mean()), float(means.std(ddof=1) / math.sqrt(nb))


# Collisions (``CollisionRecorder``'s events, binned per frame interval).
# Spectra of energies E (J/m, or J/kg for the specific impact energy) in
# log-spaced bins, SPECTRUM_BINS_PER_DECADE to a decade from SPECTRUM_RANGE[0]
# to SPECTRUM_RANGE[1]: counts (bins + 2,), the first the events below the
# range (zero and negative energies among them: a contact that gave energy
# back, as the brief's slip reset may), the last those above it.
SPECTRUM_RANGE = (1e-12, 1e4)
SPECTRUM_BINS_PER_DECADE = 5
SPECTRUM_EDGES = 10.0 ** np.linspace(
    math.log10(SPECTRUM_RANGE[0]), math.log10(SPECTRUM_RANGE[1]),
    round(SPECTRUM_BINS_PER_DECADE * math.log10(SPECTRUM_RANGE[1] / SPECTRUM_RANGE[0])) + 1)
# The spectra of a frame, for grain-grain (row 0) and grain-wall (row 1) events.
SPECTRUM_QUANTITIES = {
    "impact_energy": ("J/m", "1/2 m* u_n^2 at first touch"),
    "normal_energy": ("J/m", "what the normal dashpot took over the event"),
    "tangential_energy": ("J/m", "what the friction and its spring took"),
    "specific_impact_energy": ("J/kg", "each grain's share of the impact energy over its "
                                       "mass (grain_impact_energies): one count per grain"),
}
SIZE_CLASSES = 3  # size classes of each species, for the breakage rate (grain_classes)


def spectrum_counts(values, edges=SPECTRUM_EDGES):
    """Counts (len(edges) + 1,) of ``values`` in the bins of ``edges``: below
    edges[0], then [edges[k-1], edges[k]), then from edges[-1] on."""
    return np.bincount(np.searchsorted(edges, values, side="right"),
                       minlength=len(edges) + 1)


def grain_impact_energies(kind, i, j, impact_energy, mass):
    """Each grain's share of its events' impact energies, per unit of its
    mass: (grains (g,), J/kg (g,)).  A grain-grain event gives each of its two
    grains half its energy (two grains of one law are equally stiff, and an
    impact's energy is shared in inverse proportion to the partners'
    stiffnesses: Tavares and King 1998), a grain-wall event all of it to the
    grain (a wall does not deform)."""
    pair = kind == GRAIN
    grains = np.concatenate([i, j[pair]])
    energy = np.concatenate([np.where(pair, 0.5, 1.0) * impact_energy,
                             0.5 * impact_energy[pair]])
    return grains, energy / mass.take(grains)


def grain_classes(r, species):
    """Each grain's class for the breakage rate, (n,): species *
    SIZE_CLASSES + its size class, the radii's range [min, max] cut in
    SIZE_CLASSES equal parts (one class where all radii are equal)."""
    r = np.asarray(r, dtype=float)
    if len(r) == 0:
        return np.zeros(0, dtype=np.intp)
    low, high = float(r.min()), float(r.max())
    size = (np.zeros(len(r), dtype=np.intp) if high <= low else
            np.minimum(((r - low) / (high - low) * SIZE_CLASSES).astype(np.intp),
                       SIZE_CLASSES - 1))
    return np.asarray(species, dtype=np.intp) * SIZE_CLASSES + size


def collision_frame(record, mass, classes):
    """The frame arrays (COLLISION_FRAME_KEYS) of a scene's ``CollisionRecord``
    over a frame interval, its grains' masses (n,) and ``grain_classes``."""
    kind, i, j, event = record.kind, record.i, record.j, record.event
    # Each grain's share of each impact, once: the events' grains i, then the
    # grain pairs' j (grain_impact_energies' order), and each share's kind.
    grains, specific = grain_impact_energies(kind, i, j, event[:, _IMPACT], mass)
    share_kind = np.concatenate([kind, kind[kind == GRAIN]])
    spectrum = np.zeros((2, len(SPECTRUM_QUANTITIES), len(SPECTRUM_EDGES) + 1), dtype=np.int64)
    sums = np.zeros((2, _SUMS))
    for row, which in enumerate((GRAIN, WALL)):
        e = event[kind == which]
        for q, column in enumerate((_IMPACT, _NORMAL, _TANGENTIAL)):
            spectrum[row, q] = spectrum_counts(e[:, column])
        spectrum[row, 3] = spectrum_counts(specific[share_kind == which])
        sums[row] = e[:, :_SUMS].sum(axis=0)
    by_class = np.zeros((2 * SIZE_CLASSES, len(SPECTRUM_EDGES) + 1), dtype=np.int64)
    bins = np.searchsorted(SPECTRUM_EDGES, specific, side="right")
    np.add.at(by_class, (classes.take(grains), bins), 1)
    return {"collision_spectrum": spectrum, "collision_sums": sums,
            "collision_count": np.array([np.count_nonzero(kind == GRAIN),
                                         np.count_nonzero(kind == WALL)]),
            "class_impact_spectrum": by_class, "segment_wear": record.wear,
            "contact_work": float(record.work)}


def boundary_faces(ends):
    """Each segment's face (nseg,): the segments joined end to end at corners
    gentler than CORNER_MERGE_ANGLE (where a wall contact moves on from one
    to the next) make one face, a drum's whole shell or a lifter's flank;
    faces numbered from 0 in the order of their first segment."""
    ends = np.asarray(ends, dtype=float)
    vertex = _vertex_ids(ends)
    parent = list(range(len(ends)))

    def root(k):
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k
    direction = ends[:, 1] - ends[:, 0]
    length = np.maximum(np.hypot(direction[:, 0], direction[:, 1]), 1e-300)
    direction = direction / length[:, None]
    by_vertex = collections.defaultdict(list)
    for k, ids in enumerate(vertex.tolist()):  # (setup, once per boundary)
        for v in ids:
            by_vertex[v].append(k)
    for segments in by_vertex.values():
        for a, b in itertools.combinations(segments, 2):
            if abs(float(direction[a] @ direction[b])) > math.cos(CORNER_MERGE_ANGLE):
                parent[root(a)] = root(b)
    roots = [root(k) for k in range(len(ends))]
    first = {}
    return np.array([first.setdefault(r, len(first)) for r in roots], dtype=np.intp)


def breakage_probability(energy, e50, sigma, emax=math.inf):
    """The probability that a grain breaks under an impact of mass-specific
    energy E (J/kg): the upper-truncated lognormal of Tavares and King (1998,
    "Single-particle fracture under impact loading", Int. J. Miner. Process.
    54, 1-28; Tavares 2007, Handbook of Powder Technology 12, ch. 1):

        P(E) = 1/2 [1 + erf(ln(E* / E50*) / (sqrt(2) sigma))],
        E* = E Emax / (Emax - E),  E50* = E50 Emax / (Emax - E50),

    1 from Emax on, 0 for E <= 0; E50 the median (P(E50) = 1/2 whatever
    Emax), sigma the spread of ln E*, Emax the truncation (inf: none).
    ``energy`` an array or a float; E50, sigma > 0 and Emax > E50 (checked,
    by name)."""
    e50 = _check_setting("e50", e50, positive=True)
    sigma = _check_setting("sigma", sigma, positive=True)
    emax = float(emax)
    if not (emax > e50):
        raise ValueError(f"emax must be above e50 = {e50:g} J/kg (inf: no truncation), got "
                         f"{emax:g}")
    energy = np.asarray(energy, dtype=float)
    if np.isnan(energy).any():
        raise ValueError("breakage_probability: energy has NaN values")
    below = np.minimum(energy, emax)
    with np.errstate(divide="ignore", invalid="ignore"):
        if math.isinf(emax):
            ratio = below / e50
        else:
            ratio = (below * (emax - e50)) / (e50 * (emax - below))
        z = np.log(ratio) / (math.sqrt(2.0) * sigma)
    erf = np.vectorize(math.erf, otypes=[float])
    p = 0.5 * (1.0 + erf(np.where(np.isfinite(z), z, np.sign(z) * 40.0)))
    p = np.where(energy <= 0, 0.0, np.where(energy >= emax, 1.0, p))
    return float(p) if p.ndim == 0 else p


def breakage_rate(energy, grains, duration, e50, sigma, emax=math.inf, counts=None):
    """Expected breakages per grain per second, 1/s: sum over the impacts of
    P(E) (``breakage_probability``, E the mass-specific impact energies
    (J/kg) each grain took: ``grain_impact_energies``) over ``grains`` grains
    and ``duration`` seconds, each energy counted ``counts`` times (a
    spectrum's bin centres and counts; default once)."""
    grains = _check_count("grains", grains)
    duration = _check_setting("duration", duration, positive=True)
    if grains == 0:
        raise ValueError("breakage_rate: grains must be at least 1, got 0")
    p = breakage_probability(np.asarray(energy, dtype=float), e50, sigma, emax)
    weight = np.ones_like(p) if counts is None else np.asarray(counts, dtype=float)
    if np.shape(weight) != np.shape(p):
        raise ValueError(f"breakage_rate: counts has shape {np.shape(weight)}, the energies "
                         f"{np.shape(p)}")
    return float(np.sum(weight * p)) / (grains * duration)


def spectrum_centres(edges=SPECTRUM_EDGES):
    """The bins' geometric centres (len(edges) - 1,), of the counts [1:-1]."""
    return np.sqrt(edges[:-1] * edges[1:])


def heat_frame(state):
    """The HEAT_FRAME_KEYS of a heated scene's state (a ``SceneView``: its
    temperature, heat_capacity, conductivity, wall_conductivity,
    segment_heat_flow, wall_heat, wall_temperature, contact, x, r, ends and
    omega_wall)."""
    temperature, flow = state.temperature, state.segment_heat_flow
    capacity = state.heat_capacity
    bed = float((capacity * temperature).sum() / capacity.sum()) if len(temperature) else math.nan
    wall_t = state.wall_temperature
    c = state.contact
    touched = np.unique(c.j[c.kind == WALL])
    wetted = touched[~np.isnan(wall_t.take(touched))]
    ends = state.ends
    length = np.hypot(*(ends[:, 1] - ends[:, 0]).T)
    wetted_length = float(length.take(wetted).sum())
    total = float(flow.sum())
    t_wall = (float((wall_t.take(wetted) * length.take(wetted)).sum() / wetted_length)
              if wetted_length > 0 else math.nan)
    h = (total / (wetted_length * (t_wall - bed))
         if wetted_length > 0 and t_wall != bed else math.nan)
    return dict(temperature=temperature, segment_heat_flow=flow, wall_heat=state.wall_heat,
                bed_temperature=bed, temperature_spread=float(temperature.std()),
                wall_heat_flow=total, wetted_length=wetted_length,
                heat_transfer_coefficient=h,
                **bed_heat_transfer(state, wetted_length, float(capacity.sum())))


def bed_heat_transfer(state, wetted_length, capacity, packing=BED_PACKING):
    """What bounds h in a frame (the series law of Schlünder and Mollekopf,
    1/h = 1/h_ws + 1/h_pen): ``wall_contact_coefficient`` h_ws = sum of the
    heated wall contacts' G over ``wetted_length`` (W/(m^2 K): the h of a
    bed whose touching grains stay at its mean temperature, the contacts'
    limit); ``bed_conductivity`` k_b, the affine estimate of the contact
    network (every grain at the temperature of a uniform gradient, exact for
    a lattice), k_b = sum over grain pairs of G |branch|^2 / (2 A), A = the
    grains' area / ``packing`` (W/(m K)); and penetration theory's
    ``penetration_coefficient`` h_pen = 2 e / sqrt(pi t_c) for that bed (e =
    sqrt(k_b C / A), C = ``capacity``, the grains' m c) renewed at the wall
    after a contact time t_c = wetted_length / (|omega| R), R the boundary's
    radius (NaN at rest or dry), with its ``penetration_depth``
    sqrt(k_b t_c A / C) (m: below a grain's diameter the bed is not the
    continuum the theory assumes)."""
    c, r = state.contact, state.r
    if not len(r):
        return dict.fromkeys(("wall_contact_coefficient", "bed_conductivity",
                              "penetration_coefficient", "penetration_depth"), math.nan)
    ng = _first_wall(c)
    i, j, dn = c.i, c.j, c.dn
    k = state.conductivity
    wall_k = (k.take(i[ng:]) if state.wall_conductivity is None
              else state.wall_conductivity.take(j[ng:]))
    radius = rolling_radii(r, i, j, ng)
    conductance = contact_conductance(-dn, radius, (k.take(i), np.concatenate(
        [k.take(j[:ng]), wall_k])))
    heated = ~np.isnan(state.wall_temperature.take(j[ng:]))
    h_ws = (float(conductance[ng:][heated].sum()) / wetted_length if wetted_length > 0
            else math.nan)
    area = float(np.pi * (r * r).sum()) / packing
    branch = r.take(i[:ng]) + r.take(j[:ng]) + dn[:ng]
    k_bed = float((conductance[:ng] * branch * branch).sum()) / (2.0 * area) if area else math.nan
    speed = abs(state.omega_wall) * boundary_radius(state.ends)
    t_c = wetted_length / speed if speed > 0 and wetted_length > 0 else math.nan
    h_pen = 2.0 * math.sqrt(k_bed * capacity / area) / math.sqrt(math.pi * t_c)
    return dict(wall_contact_coefficient=h_ws, bed_conductivity=k_bed,
                penetration_coefficient=h_pen,
                penetration_depth=math.sqrt(k_bed * t_c * area / capacity))


def face_kinds(ends, faces, omega):
    """What each face of ``boundary_faces`` is, (nf,) strings: "shell" (its
    segments all at the boundary's largest radius, within 2 %), else a
    lifter's "leading" face (its normal into the mill along the wall's
    motion omega x r, within 60 deg: it pushes the grains), "trailing"
    (against it) or "top"; and each face's angle about the origin, deg
    (of its middle, counter-clockwise from +x)."""
    ends = np.asarray(ends, dtype=float)
    count = int(faces.max()) + 1 if len(faces) else 0
    middle = 0.5 * (ends[:, 0] + ends[:, 1])
    d = ends[:, 1] - ends[:, 0]
    length = np.hypot(d[:, 0], d[:, 1])
    side = _inside_sides(ends, _vertex_ids(ends))
    inward = np.stack([-d[:, 1], d[:, 0]], axis=1) * (1.0 if side is None else side)[:, None]
    motion = np.sign(omega) if omega else 1.0
    tangent = motion * np.stack([-middle[:, 1], middle[:, 0]], axis=1)
    along = (inward * tangent).sum(axis=1) / np.maximum(
        length * np.hypot(middle[:, 0], middle[:, 1]), 1e-300)
    reach = np.hypot(ends[..., 0], ends[..., 1]).min(axis=1)
    outer = reach >= 0.98 * boundary_radius(ends)
    kinds, angles = [], []
    for f in range(count):
        mine = faces == f
        weight = length[mine]
        mean_along = float((along[mine] * weight).sum() / max(weight.sum(), 1e-300))
        centre = (middle[mine] * weight[:, None]).sum(axis=0)
        angles.append(math.degrees(math.atan2(centre[1], centre[0])))
        if outer[mine].all():
            kinds.append("shell")
        elif mean_along > 0.5:
            kinds.append("leading")
        elif mean_along < -0.5:
            kinds.append("trailing")
        else:
            kinds.append("top")
    return np.array(kinds, dtype=str), np.array(angles)


def collision_summary(frames, scene, window, breakage=None):
    """The COLLISION_SUMMARY_KEYS of a run that recorded its collisions:
    ``frames`` (its frames' dicts, in order, from frame 0 or its first),
    ``window`` the (first, last) frame indices into ``frames`` of the
    measurement window (each frame holds the interval that ends at it, so
    the window's are those after its first frame), ``breakage`` (E50,
    sigma, Emax) or None."""
    first, last = window
    inside = frames[first + 1:last + 1]
    duration = frames[last]["time"] - frames[first]["time"]
    if not inside or not duration > 0:
        raise ResultError("the collision summary needs two frames in its window")
    spectrum = sum(f["collision_spectrum"] for f in inside)
    sums = sum(f["collision_sums"] for f in inside)
    count = sum(f["collision_count"] for f in inside)
    # Events per second with each quantity at least each edge: the bins from it on.
    above = np.cumsum(spectrum[..., ::-1], axis=-1)[..., ::-1][..., 1:] / duration
    dissipated = sums[:, [_NORMAL, _TANGENTIAL, _ROLLING]]
    total = float(dissipated.sum())
    wear = sum(f["segment_wear"] for f in inside) / duration
    faces = boundary_faces(scene["segments"])
    kinds, angles = face_kinds(scene["segments"], faces, float(scene["omega"]))
    face_wear = np.zeros((len(kinds), len(WEAR_FIELDS)))
    np.add.at(face_wear, faces, wear)
    by_class = sum(f["class_impact_spectrum"] for f in inside)
    classes = grain_classes(scene["radius"], species_of(scene)[0])
    class_grains = np.bincount(classes, minlength=2 * SIZE_CLASSES)
    everything = frames[1:]
    closed = float(sum(f["collision_sums"][:, [_NORMAL, _TANGENTIAL, _ROLLING]].sum()
                       for f in everything))
    still_open = float(frames[-1]["contact_event"][:, [_NORMAL, _TANGENTIAL, _ROLLING]].sum()
                       - frames[0]["contact_event"][:, [_NORMAL, _TANGENTIAL, _ROLLING]].sum())
    work = float(sum(f["contact_work"] for f in everything))
    balance = float(frames[-1]["dissipated_energy"] - frames[0]["dissipated_energy"])
    elastic = float(frames[-1]["elastic_energy"] - frames[0]["elastic_energy"])
    out = {"collision_window": np.array([frames[first]["time"], frames[last]["time"]]),
           "collision_rate": count / duration,
           "collision_rate_above": above,
           "mean_impact_energy": np.where(count > 0, sums[:, _IMPACT] / np.maximum(count, 1),
                                          math.nan),
           "dissipated_power": total / duration,
           "dissipation_share": dissipated / total if total > 0 else dissipated * math.nan,
           "collision_ledger": np.array([closed, still_open, work, balance, elastic]),
           "segment_wear_rate": wear, "face_of_segment": faces, "face_kind": kinds,
           "face_angle": angles, "face_wear_rate": face_wear,
           "class_impact_spectrum": by_class, "class_grains": class_grains}
    if breakage is not None:
        e50, sigma, emax = (tuple(breakage) + (math.inf,))[:3]
        centres = np.concatenate([[SPECTRUM_EDGES[0]], spectrum_centres(), [SPECTRUM_EDGES[-1]]])
        rates = [breakage_rate(centres[1:], max(int(grains), 1), duration, e50, sigma, emax,
                               counts=row[1:]) if grains else math.nan
                 for row, grains in zip(by_class, class_grains)]
        out["breakage"] = np.array([e50, sigma, emax], dtype=float)
        out["breakage_rate"] = np.array(rates)
    return out


# ----------------------------------------------------------- result format ---

# The result folder of a run, format version 3: millRun.py writes it,
# millAnimate.py and millRun.py --resume read it, through the functions
# below.  This section is the one place the format is written down.
#
# * ``meta.npz`` holds the scene, written once when a run starts, and one
#   ``frame_NNNNN.npz`` per frame (``frame_path``: the number has five digits
#   or more, so frame 100000 follows frame 99999; ``list_frames`` sorts by
#   the number, never by the name).  Their keys, shapes and units are the
#   tables META_KEYS and FRAME_KEYS; a size named by a letter must agree
#   across the files: n grains, nseg segments, m stress-grid points, q
#   contacts (q = n_contacts).  SI units per metre of depth, as everywhere
#   in this module.
# * Frame k lies at step round(k * frame_interval / dt): frames are
#   frame_interval apart in simulated time, to within one step.
# * Each file is written under a temporary name in its folder (a dot, the
#   name, ".tmp": it never matches ``frame_<digits>.npz``), flushed to disk
#   (fsync) and renamed to its name (os.replace, atomic): a reader, even one
#   that follows a run still writing, sees whole files or none.
# * Reading is strict: a file that cannot be used (missing, not an .npz,
#   pickled/object data, another format_version, a key of the table
#   missing, a wrong shape or type) raises ResultError, whose message names
#   the file and the problem.  Keys beyond the tables are ignored.
# * Version 2 added the observables to every frame (OBSERVABLE_KEYS, the keys
#   of section observables' ``observables``, whose OBSERVABLES table gives
#   each one's formula) and ``summary.npz``.  A version-1 folder is still
#   read, for replaying it: ``read_frame`` then gives FRAME_KEYS less the
#   observables that version 1 did not have (``frame_keys(1)``).
# * Version 3 added the kinds of grain: ``species`` and ``species_spec`` in
#   meta.npz (SPECIES_KEYS), the mixing and segregation observables in every
#   frame (SPECIES_OBSERVABLES) and the mixing index against time in the
#   summary.  A version-2 folder reads as one species (``_with_provenance``),
#   its frames without those observables (``frame_keys(2)``), its summary
#   without the mixing curve.  Only version 3 is written, so a run of an
#   older version cannot be resumed (millRun.py --resume says so): run it
#   again.
# * ``summary.npz`` (SUMMARY_KEYS) is written last, when a run has reached
#   its end: the time averages of the observables over the run's
#   measurement window (its second half) with their standard errors
#   (``block_average``) and the regime (``classify_regime``).  A folder that
#   holds one is a finished run; a run that starts or resumes removes it
#   first.  Another number than FORMAT_VERSION in it is an error.
# * ``meta.npz`` holds the choices of the law made since (LAW_CHOICE_KEYS:
#   the slip reset, the lever arm, the rolling friction), which a folder
#   written before them reads as the value it ran with (LAW_CHOICE_DEFAULTS).
# * A frame holds OPTIONAL_FRAME_KEYS only where its scene asks for them
#   (``contact_rolling``: the rolling springs of a run with rolling
#   resistance), read and checked when present; the others' frames are as
#   before, key for key.
# * ``meta.npz`` also says what made the folder (PROVENANCE_KEYS: the engine
#   and its version, mill's version, the command line); a folder written
#   before they were kept reads them as UNRECORDED (same format version:
#   they are keys beyond the tables of older readers, which ignore them).
# * ``Scene`` is meta.npz as a type (``read_scene``), ``State`` what a run
#   goes on from (``State.from_frame``): ``Simulation.from_scene(scene,
#   state)`` builds the Simulation of either a new run or a resumed one.
# * A sweep (millRun.py with several speeds or fills) is a folder of result
#   folders, one per run, and ``sweep.csv`` (SWEEP_COLUMNS, one row per run,
#   a header line of the column names, then comma-separated values, NaN as
#   "nan"), written when every run has finished.

FORMAT_VERSION = 3
READABLE_VERSIONS = (1, 2, 3)

META_KEYS = {
    # key: (type, shape, meaning and unit)
    "format_version": (int, (), "FORMAT_VERSION"),
    "segments": (float, ("nseg", 2, 2), "wall segment ends at t = 0, m"),
    "radius": (float, ("n",), "grain radii, m"),
    "mass": (float, ("n",), "grain masses, kg/m"),
    "density": (float, (), "grain density, kg/m^3 (with two species, species 0's: "
                           "species_spec gives each one's)"),
    "param": (float, (5,), "kn (N/m^1.5 per m), gn (N s/m per m), kt (N/m per m), "
                           "gt (N s/m per m), mu (-)"),
    "dt": (float, (), "time step, s"),
    "contact_time": (float, (), "estimated Hertz contact time t_c, s"),
    "omega": (float, (), "mill angular velocity, rad/s, counter-clockwise > 0"),
    "rotate_boundary": (bool, (), "True: the segments turn by omega*t; False: they stay "
                                  "in place and only move with the rotation's velocity"),
    "gravity": (float, (2,), "gravity, m/s^2"),
    "grid": (float, ("m", 2), "stress points, m: stress_grid's lattice inside the "
                              "boundary (m = 0: no stress computed)"),
    "stress_radius": (float, (), "averaging radius R of the stress, m"),
    "mesh": (str, (), "file name of the boundary mesh"),
    "frame_interval": (float, (), "simulated time between frames, s"),
}

# What made the folder, so that a folder found later says how to make it
# again; written by millRun since mill 0.1.0's second pass, read as
# UNRECORDED from the folders written before (their meta.npz lacks them).
PROVENANCE_KEYS = {
    "engine": (str, (), "the engine that ran the scene: mill (the built-in one) or lammps"),
    "engine_version": (str, (), "that engine's version (LAMMPS' own for lammps)"),
    "mill_version": (str, (), "mill.__version__, and the git commit of its checkout"),
    "command": (str, (), "the command line that made the folder"),
}
UNRECORDED = "unrecorded"
META_KEYS.update(PROVENANCE_KEYS)
# Choices of the contact law added since version 2 began, each with the
# value that every folder written before them ran with.
LAW_CHOICE_KEYS = {
    "slip_reset": (str, (), "the spring's reset when the Coulomb cap acts, one of "
                            "SLIP_RESETS (the conventions at the top of the module)"),
    "lever_arm": (str, (), "the contacts' lever arms, one of LEVER_ARMS (the conventions "
                           "at the top of the module)"),
    "rolling_friction": (float, (), "the rolling friction mu_r of rolling resistance, -: "
                                    "0 for none (rolling_resistance)"),
}
LAW_CHOICE_DEFAULTS = {"slip_reset": "brief", "lever_arm": "overlap", "rolling_friction": 0.0}
META_KEYS.update(LAW_CHOICE_KEYS)
# What a run records beyond the frames' keys, added since version 3 began;
# a folder written before records none of it.
RECORDING_KEYS = {
    "collisions": (bool, (), "whether the frames hold the collision events "
                             "(COLLISION_FRAME_KEYS)"),
}
RECORDING_DEFAULTS = {"collisions": False}
META_KEYS.update(RECORDING_KEYS)
# A heated scene (``thermal``: HeatConduction), added since version 3 began;
# a folder written before is not heated (``_with_provenance``).
THERMAL_KEYS = {
    "thermal": (bool, (), "whether the grains have temperatures (heat conduction)"),
    "heat_capacity": (float, ("ns",), "each species' specific heat capacity, J/(kg K)"),
    "conductivity": (float, ("ns",), "each species' thermal conductivity, W/(m K)"),
    "wall_temperature": (float, ("nseg",), "each segment's temperature, K; NaN: adiabatic"),
    "initial_temperature": (float, (), "the grains' temperature at t = 0, K"),
}
META_KEYS.update(THERMAL_KEYS)
# The kinds of grain (format version 3): a folder written before reads as
# one species (``_with_provenance``).
SPECIES_KEYS = {
    "species": (int, ("n",), "each grain's species, 0 or 1 (millRun's --species, in "
                             "the order given)"),
    "species_spec": (float, ("ns", 4), "each species' RMIN (m), RMAX (m), density "
                                       "(kg/m^3) and fraction of the grains by number"),
    "layout": (str, (), "where the species started: mixed (at random), layered (species "
                        "0 at the bottom) or side (species 0 on the left)"),
}
META_KEYS.update(SPECIES_KEYS)

FRAME_KEYS = {
    "time": (float, (), "simulated time, s"),
    "step": (int, (), "time steps since t = 0"),
    "x": (float, ("n", 2), "grain positions, m"),
    "v": (float, ("n", 2), "grain velocities, m/s"),
    "w": (float, ("n",), "grain spins, rad/s, counter-clockwise > 0"),
    "segments": (float, ("nseg", 2, 2), "wall segment ends at this time, m"),
    "force": (float, ("n", 2), "contact force on each grain, N/m (Simulation.force)"),
    "torque": (float, ("n",), "contact torque on each grain, N (Simulation.torque)"),
    "n_contacts": (int, (), "number of contacts, q"),
    "contact_kind": (int, ("q",), "the contacts as Contacts: GRAIN or WALL"),
    "contact_i": (int, ("q",), "grain i of each contact"),
    "contact_j": (int, ("q",), "grain or segment j of each contact"),
    "contact_dt": (float, ("q",), "tangential displacement of each contact, m (with "
                                  "force and torque, what --resume needs to go on exactly)"),
    "kinetic_energy": (float, (), "translational kinetic energy, J/m"),
    "rotational_energy": (float, (), "rotational kinetic energy, J/m"),
    "potential_energy": (float, (), "gravitational energy, J/m"),
    "elastic_energy": (float, (), "energy in the contact springs, J/m"),
    "dissipated_energy": (float, (), "energy dissipated since t = 0, J/m"),
    "max_overlap": (float, (), "largest overlap over the smaller radius, -"),
    "stress": (float, ("m", 2, 2), "stress at the grid points, Pa, compression positive "
                                   "(zero with no stress computed)"),
}

# Keys a frame holds only where its scene asks for them: written and read
# (checked as FRAME_KEYS are) when present.
OPTIONAL_FRAME_KEYS = {
    "contact_rolling": (float, ("q",), "rolling displacement of each contact, m: with "
                                       "rolling resistance only (rolling_friction > 0), "
                                       "what --resume needs of it"),
}
# A run that records its collision events (meta's ``collisions``): each
# frame its open events and, over the interval since the frame before (none
# for frame 0 or a resumed run's first), the closed ones binned (spectra of
# SPECTRUM_EDGES), their sums, the boundary's wear and the contacts' work.
_SPECTRUM_BINS = len(SPECTRUM_EDGES) + 1
COLLISION_FRAME_KEYS = {
    "contact_event": (float, ("q", len(EVENT_FIELDS)), "each contact's collision event so "
                                                       "far, EVENT_FIELDS: the open events"),
    "collision_spectrum": (int, (2, len(SPECTRUM_QUANTITIES), _SPECTRUM_BINS),
                           "events closed in the interval, grain-grain (0) and grain-wall "
                           "(1), counted by SPECTRUM_QUANTITIES in the bins of SPECTRUM_EDGES "
                           "(first: below, last: above)"),
    "collision_sums": (float, (2, _SUMS), "sums of the closed events' EVENT_FIELDS (duration "
                                          "to archard), grain-grain and grain-wall"),
    "collision_count": (int, (2,), "events closed in the interval, grain-grain and "
                                   "grain-wall"),
    "class_impact_spectrum": (int, (2 * SIZE_CLASSES, _SPECTRUM_BINS),
                              "specific impact energies (J/kg) of the interval's closed "
                              "events by grain class (grain_classes), for breakage_rate"),
    "segment_wear": (float, ("nseg", len(WEAR_FIELDS)), "each segment's WEAR_FIELDS over "
                                                        "the interval"),
    "contact_work": (float, (), "-sum (fn u_n + ft u_t + fr u_r) dt over the interval's "
                                "contacts and steps, J/m (collision_ledger)"),
}
OPTIONAL_FRAME_KEYS.update(COLLISION_FRAME_KEYS)
# A heated scene's frames (meta's ``thermal``): the temperatures, and the
# measures of its heating (``heat_frame``).
HEAT_FRAME_KEYS = {
    "temperature": (float, ("n",), "each grain's temperature, K"),
    "segment_heat_flow": (float, ("nseg",), "the heat each segment gives the grains at the "
                                            "frame's step, W/m"),
    "wall_heat": (float, (), "the heat the walls gave the grains since t = 0, J/m"),
    "bed_temperature": (float, (), "the grains' mean temperature, weighted by their heat "
                                   "capacities, K"),
    "temperature_spread": (float, (), "the standard deviation of the grains' temperatures, K"),
    "wall_heat_flow": (float, (), "the heat the walls give the grains, W/m"),
    "wetted_length": (float, (), "the length of the heated wall under the bed: of the "
                                 "heated segments that a grain touches, m"),
    "heat_transfer_coefficient": (float, (), "h = wall_heat_flow / (wetted_length (T_w - "
                                             "bed_temperature)), T_w the wetted segments' "
                                             "mean temperature, W/(m^2 K); NaN when dry"),
    # (bed_heat_transfer's: absent from the frames of runs written before them)
    "wall_contact_coefficient": (float, (), "h_ws, the heated wall contacts' conductance "
                                            "over wetted_length, W/(m^2 K)"),
    "bed_conductivity": (float, (), "k_b, the contact network's affine conductivity, "
                                    "W/(m K)"),
    "penetration_coefficient": (float, (), "h_pen = 2 e / sqrt(pi t_c) of penetration "
                                           "theory for that bed, W/(m^2 K); NaN at rest"),
    "penetration_depth": (float, (), "sqrt(alpha_b t_c), m"),
}
OPTIONAL_FRAME_KEYS.update(HEAT_FRAME_KEYS)

# Since version 2 every frame also holds observables(sim) of its state, each
# described once, in OBSERVABLES (kinetic_energy and rotational_energy, above,
# are two of them, there since version 1).
OBSERVABLE_KEYS = tuple(OBSERVABLES)
_NEW_IN_VERSION_2 = tuple(key for key in OBSERVABLE_KEYS
                          if key not in FRAME_KEYS and key not in SPECIES_OBSERVABLES)
FRAME_KEYS.update((key, (float, (), f"{OBSERVABLES[key][1]}, {OBSERVABLES[key][0]}"))
                  for key in OBSERVABLE_KEYS if key not in FRAME_KEYS)


def frame_keys(version=FORMAT_VERSION):
    """The FRAME_KEYS table of a frame of format ``version`` (one of
    READABLE_VERSIONS): version 1 lacks the observables but the energies,
    version 2 the mixing and segregation (SPECIES_OBSERVABLES)."""
    left_out = {1: _NEW_IN_VERSION_2 + SPECIES_OBSERVABLES, 2: SPECIES_OBSERVABLES}
    return {k: v for k, v in FRAME_KEYS.items() if k not in left_out.get(version, ())}


SUMMARY_KEYS = {
    "format_version": (int, (), "FORMAT_VERSION"),
    "window": (float, (2,), "start and end of the measurement window (the run's second "
                            "half), s"),
    "frames": (int, (), "number of frames in the window"),
    "blocks": (int, (), "number of blocks of the block averages"),
    "observables": (str, ("k",), "the keys averaged: OBSERVABLE_KEYS"),
    "mean": (float, ("k",), "time average of each over the window, its unit "
                            "(FRAME_KEYS); NaN where never defined"),
    "standard_error": (float, ("k",), "standard error of each mean, from the spread of "
                                      "block means (block_average); NaN with under two"),
    "regime": (str, (), "classify_regime over the window"),
    "mixing": (float, ("f", 3), "the mixing index against time: per frame of the run, the "
                                "time (s), the mill's turns |omega| t / 2 pi and mixing_index"),
    "mixing_turns": (float, (), "turns until the mixing index first reaches MIXED_INDEX, "
                                "linear between frames; NaN: not reached (or one species)"),
}
# mixing and mixing_turns were added in version 3: a version-2 summary
# reads them as no frame and NaN (read_summary).
# A run that recorded its collisions (meta's ``collisions``) has these too
# (collision_summary), over the measurement window unless said; with
# millRun's --breakage also "breakage" and "breakage_rate".
COLLISION_SUMMARY_KEYS = {
    "collision_window": (float, (2,), "the window the rates are over, s: the interval "
                                      "after the window's first frame to its last"),
    "collision_rate": (float, (2,), "closed events per second, grain-grain and grain-wall, "
                                    "1/s"),
    "collision_rate_above": (float, (2, len(SPECTRUM_QUANTITIES), len(SPECTRUM_EDGES)),
                             "events per second whose SPECTRUM_QUANTITIES is at least each "
                             "of SPECTRUM_EDGES, 1/s (the collision energy spectrum)"),
    "mean_impact_energy": (float, (2,), "mean impact energy of the closed events, J/m"),
    "dissipated_power": (float, (), "what the closed events dissipated per second, W/m"),
    "dissipation_share": (float, (2, 3), "its share by grain-grain / grain-wall and normal / "
                                         "tangential / rolling, -"),
    "collision_ledger": (float, (5,), "over the whole run, J/m: the closed events' "
                                      "dissipation, the open events' change, their sum's "
                                      "reference the contacts' work (equal to round-off), the "
                                      "energy balance's dissipated energy and the change of "
                                      "the elastic energy (the work less it is the dissipated "
                                      "energy but for the integrator's error)"),
    "segment_wear_rate": (float, ("nseg", len(WEAR_FIELDS)), "each segment's WEAR_FIELDS per "
                                                             "second"),
    "face_of_segment": (int, ("nseg",), "each segment's face (boundary_faces)"),
    "face_kind": (str, ("nf",), "each face's kind, shell, leading, top or trailing "
                                "(face_kinds)"),
    "face_angle": (float, ("nf",), "each face's angle about the axis at t = 0, deg"),
    "face_wear_rate": (float, ("nf", len(WEAR_FIELDS)), "each face's WEAR_FIELDS per second"),
    "class_impact_spectrum": (int, (2 * SIZE_CLASSES, len(SPECTRUM_EDGES) + 1),
                              "specific impact energies by grain class (grain_classes) over "
                              "the window, the bins of SPECTRUM_EDGES"),
    "class_grains": (int, (2 * SIZE_CLASSES,), "grains of each class"),
}
HEAT_SUMMARY_KEYS = {
    "heating_curve": (float, ("f", 3), "per frame of the run: the time (s), the bed's "
                                       "temperature (K) and h (W/(m^2 K))"),
    "time_to_63": (float, (), "time for the bed to go 63 % of the way from its start to the "
                              "wetted wall's temperature, s (linear between frames; NaN: not "
                              "reached)"),
    "time_to_90": (float, (), "the same for 90 %, s"),
    "heat_transfer_coefficient": (float, (2,), "h's time average over the window and its "
                                               "standard error (block_average), W/(m^2 K)"),
}
# bed_heat_transfer's frame keys averaged as h (NaN over frames without them);
# a table of its own, as a heated run's summary written before them lacks it.
BED_HEAT_SUMMARY_KEYS = {
    "wall_contact_coefficient": (float, (2,), "h_ws over the window, W/(m^2 K)"),
    "penetration_coefficient": (float, (2,), "h_pen over the window, W/(m^2 K)"),
    "bed_conductivity": (float, (2,), "k_b over the window, W/(m K)"),
    "penetration_depth": (float, (2,), "sqrt(alpha_b t_c) over the window, m"),
}
BREAKAGE_SUMMARY_KEYS = {
    "breakage": (float, (3,), "E50 (J/kg), sigma and Emax (J/kg, inf: none) of "
                              "breakage_probability"),
    "breakage_rate": (float, (2 * SIZE_CLASSES,), "expected breakages per grain per second "
                                                  "of each class (breakage_rate on the bins' "
                                                  "centres), 1/s; NaN for an empty class"),
}
MIXED_INDEX = 0.9  # the mixing index of a mixed charge (Lacey's M), for mixing_turns

SWEEP_COLUMNS = {
    # column: (type, meaning and unit); then <key>_mean and <key>_se for each
    # of OBSERVABLE_KEYS, the unit of FRAME_KEYS[key].
    "run": (str, "the run's subfolder of the sweep folder"),
    "froude": (float, "Froude number omega^2 R / g, R the largest boundary radius, -"),
    "critical_speed": (float, "speed as a percentage of the critical speed, 100 sqrt(Fr), %"),
    "rpm": (float, "mill speed, revolutions per minute"),
    "omega": (float, "mill angular velocity, rad/s"),
    "fill": (float, "--fill of the run (fraction of the boundary's area; NaN with "
                    "--grains), -"),
    "grains": (int, "number of grains"),
    "mass": (float, "mass of the charge, kg/m"),
    "gravity": (float, "gravity, m/s^2"),
    "drum_radius": (float, "largest boundary radius R, m"),
    "window_start": (float, "start of the measurement window, s"),
    "window_end": (float, "end of the measurement window (of the run), s"),
    "regime": (str, "classify_regime over the window (of a row of means across "
                    "starts: the starts' most common, with its count when they differ)"),
    "scene": (str, "the scene: the run's name less its _start<k> (--repeats), or the run"),
    "start": (int, "the start k of --repeats (seed --seed + k), 0 without; -1 on the "
                   "scene's row of means across its starts"),
    "seed": (int, "the seed of the run's radii and lattice jitter; -1 on a row of means"),
    "starts": (int, "the number of starts of the scene (--repeats, 1 without)"),
    "mu": (float, "the friction coefficient of the law, -"),
    "rolling_friction": (float, "the rolling friction mu_r of the law (0: no rolling "
                                "resistance), -"),
    "restitution": (float, "the normal restitution of the law at the reference impact (1 m/s, "
                           "two grains of the mean mass: reference_restitution), -"),
    "kn": (float, "the Hertz stiffness of the law, N/m^1.5 per m"),
    "density": (float, "the grains' density (species 0's), kg/m^3"),
    "mixing_turns": (float, "turns to a mixing index of MIXED_INDEX (summary's mixing_turns), "
                            "NaN: not reached; on a row of means, the mean over the starts "
                            "(NaN unless every start reached it)"),
    "mixing_turns_se": (float, "its standard error across starts, std / sqrt(starts), on a "
                               "row of means; NaN otherwise"),
}
# Added with --repeats (mill 0.1.0's ensembles): an older sweep.csv reads
# them as one start per scene, the seed unknown (-1).
SWEEP_REPEAT_COLUMNS = ("scene", "start", "seed", "starts")
for _key in OBSERVABLE_KEYS:
    SWEEP_COLUMNS[f"{_key}_mean"] = (float, f"time average of {_key}, {OBSERVABLES[_key][0]}")
    SWEEP_COLUMNS[f"{_key}_se"] = (float, f"standard error of {_key}_mean, "
                                          f"{OBSERVABLES[_key][0]}: from the run's block "
                                          f"means, or, on a row of means across starts, "
                                          f"their standard deviation / sqrt(starts)")
del _key
# Added with the sweeps over the law: an older sweep.csv reads them as NaN.
SWEEP_LAW_COLUMNS = ("mu", "rolling_friction", "restitution", "kn", "density")
# Added with the collision events: a run without them (or an older
# sweep.csv) reads NaN, and "" for the face.
SWEEP_IMPACT_ENERGY = 1e-3  # J/m: impact_rate counts the impacts above it
COLLISION_SWEEP_KEYS = {
    "impact_rate": ("1/s", f"impacts per second, grain-grain and grain-wall, of impact "
                           f"energy >= {SWEEP_IMPACT_ENERGY:g} J/m"),
    "mean_impact_energy": ("J/m", "mean impact energy of the closed events"),
    "wall_dissipation_share": ("-", "the grain-wall events' share of what the closed events "
                                    "dissipated"),
    "top_face_shear": ("W/m", "the shear power on the face that wears most by it"),
}


def _mean_and_error_columns(keys, mean, error):
    """Add to SWEEP_COLUMNS a <key>_mean and a <key>_se float column for each
    of ``keys`` ({key: (units, meaning)}), described by ``mean`` and ``error``
    (formatted with key, units and meaning); the new columns' names."""
    for key, (units, meaning) in keys.items():
        SWEEP_COLUMNS[f"{key}_mean"] = (float, mean.format(key=key, units=units,
                                                           meaning=meaning))
        SWEEP_COLUMNS[f"{key}_se"] = (float, error.format(key=key, units=units,
                                                          meaning=meaning))
    return tuple(f"{key}_{part}" for key in keys for part in ("mean", "se"))


SWEEP_COLLISION_COLUMNS = _mean_and_error_columns(
    COLLISION_SWEEP_KEYS, "{meaning}, {units} (the summary's, over its window; on a row of "
                          "means, the starts' mean)",
    "standard error of {key}_mean, {units}: across starts on a row of means, NaN otherwise"
) + ("top_wear_face",)
SWEEP_COLUMNS["top_wear_face"] = (str, "that face, 'face K (kind)' (face_kinds; a row of "
                                       "means: its first start's)")
# Added with the heated scenes: NaN for a run without heat (or an older sweep.csv).
HEAT_SWEEP_KEYS = {
    "heat_transfer_coefficient": ("W/(m^2 K)", "the wall-to-bed coefficient h over the window "
                                               "(the summary's)"),
    "time_to_63": ("s", "the time for the bed to go 63 % of the way to the wall's temperature "
                        "(the summary's; NaN: not reached)"),
    "wall_contact_coefficient": ("W/(m^2 K)", "h_ws, the wall contacts' limit of h "
                                              "(bed_heat_transfer; the summary's)"),
    "penetration_coefficient": ("W/(m^2 K)", "h_pen, penetration theory's h for the bed "
                                             "(bed_heat_transfer; the summary's)"),
}
SWEEP_HEAT_COLUMNS = _mean_and_error_columns(
    HEAT_SWEEP_KEYS, "{meaning}, {units}; on a row of means, the starts' mean",
    "standard error of {key}_mean, {units}: the run's block means' for h, across starts on a "
    "row of means")
# Added with the species (format version 3): an older sweep.csv reads them
# as NaN.
SWEEP_SPECIES_COLUMNS = ("mixing_turns", "mixing_turns_se") + tuple(
    f"{key}_{part}" for key in SPECIES_OBSERVABLES for part in ("mean", "se"))


class Scene(collections.namedtuple("Scene", tuple(META_KEYS))):
    """A run's scene: what ``meta.npz`` holds, one field per key of
    META_KEYS (the table gives each one's type, shape and unit), with the
    quantities derived from it computed here once.  ``read_scene`` reads one,
    ``write_meta`` writes one.  It reads by key as the meta dict does
    (``scene["radius"]``), so ``read_frame`` and the replay take either."""

    __slots__ = ()

    @classmethod
    def from_meta(cls, meta):
        """The Scene of a meta dict (``read_meta``'s; PROVENANCE_KEYS it
        lacks read as UNRECORDED)."""
        meta = _with_provenance(dict(meta))
        return cls(**{key: meta[key] for key in META_KEYS})

    def __getitem__(self, key):
        return getattr(self, key) if isinstance(key, str) else tuple.__getitem__(self, key)

    @property
    def grain_density(self):
        """Each grain's density, (n,) kg/m^3 (``grain_densities``)."""
        return grain_densities(self)

    @property
    def drum_radius(self):
        """The largest distance of a segment end from the axis, R, m."""
        return boundary_radius(self.segments)

    @property
    def gravity_norm(self):
        """|g|, m/s^2."""
        return float(np.hypot(*self.gravity))

    @property
    def froude(self):
        """``froude_number`` of the scene's speed."""
        return froude_number(float(self.omega), self.drum_radius, self.gravity_norm)


def froude_number(omega, drum_radius, gravity):
    """The Froude number omega^2 R / g of a mill of radius R (m) turning at
    omega (rad/s) under gravity g (m/s^2): 1 at the nominal critical,
    centrifuging, speed (inf without gravity).  ``critical_speed`` gives the
    speed as a percentage of the critical one, 100 sqrt(Fr)."""
    return omega * omega * drum_radius / gravity if gravity > 0 else math.inf


def froude_speed(froude, drum_radius, gravity):
    """The angular velocity (rad/s, >= 0) of the Froude number ``froude``:
    the inverse of ``froude_number``."""
    return math.sqrt(froude * gravity / drum_radius)


def critical_speed(froude):
    """The speed as a percentage of the critical speed, 100 sqrt(Fr), %."""
    return 100.0 * math.sqrt(froude)


class State(collections.namedtuple(
        "State", "x v w time step history forces dissipated_energy temperature wall_heat",
        defaults=(0.0, 0, None, None, 0.0, None, 0.0))):
    """A state of a run's grains, from which ``Simulation.from_scene`` goes
    on: positions x (n, 2, m), velocities v (n, 2, m/s), spins w (n, rad/s),
    time (s) and step (the step count since t = 0), the tangential history
    (``Contacts`` or (kind, i, j, dt), None at the start), the forces
    (force (n, 2), torque (n,)) of the state, or None to compute them, and
    dissipated_energy, what the run dissipated before this state (J/m): with
    the state's own energy it fixes the run's energy at its start, so that
    the energy balance of a resumed run goes on where it was; for a heated
    scene the grains' temperatures (n,) K (None: the scene's initial
    temperature) and wall_heat, what its walls had given the grains (J/m)."""

    __slots__ = ()

    @classmethod
    def at_rest(cls, x):
        """Grains at ``x`` (n, 2), at rest, at t = 0."""
        n = len(x)
        return cls(x, np.zeros((n, 2)), np.zeros(n))

    @classmethod
    def from_frame(cls, frame):
        """The state of a frame (``read_frame``'s dict): what --resume needs to
        go on exactly as the run would have."""
        history = (frame["contact_kind"], frame["contact_i"], frame["contact_j"],
                   frame["contact_dt"]) + (
                       (frame["contact_rolling"],) if "contact_rolling" in frame else ())
        if "contact_event" in frame:  # (the open collision events, to go on with)
            history = Contacts(*history[:3], None, history[3], None, None,
                               rolling=history[4] if len(history) > 4 else None,
                               event=frame["contact_event"])
        return cls(frame["x"], frame["v"], frame["w"], frame["time"], frame["step"],
                   history, (frame["force"], frame["torque"]), frame["dissipated_energy"],
                   frame.get("temperature"), frame.get("wall_heat", 0.0))

# The dtype kinds a value of each type may be stored as.
_DTYPE_KINDS = {int: "iu", float: "fiu", bool: "b", str: "U"}


class ResultError(ValueError):
    """A result folder or file that cannot be used; the message names the
    file and the problem."""


def frame_path(folder, number):
    """The path of frame ``number`` (int >= 0) in ``folder``: frame_NNNNN.npz."""
    if isinstance(number, bool) or not isinstance(number, (int, np.integer)) or number < 0:
        raise ValueError(f"a frame number must be an integer >= 0, got {number!r}")
    return os.path.join(folder, f"frame_{int(number):05d}.npz")


def frame_number(path):
    """The number of a frame file ``frame_<digits>.npz`` (any folder), or
    None for any other name (meta.npz, a ``.frame_*.npz.tmp`` being written)."""
    name = os.path.basename(path)
    digits = name[6:-4] if name.startswith("frame_") and name.endswith(".npz") else ""
    # isascii: str.isdigit also takes other scripts' digits and superscripts.
    return int(digits) if digits.isascii() and digits.isdigit() else None


def list_frames(folder):
    """The frame files of a result folder, sorted by frame number.

    Parameters
    ----------
    folder : str or os.PathLike

    Returns
    -------
    list of str
        Paths of the files named ``frame_<digits>.npz``, in the order of
        their numbers (frame_100000.npz after frame_99999.npz).

    Raises
    ------
    ResultError
        If the folder cannot be listed.
    """
    try:
        with os.scandir(folder) as entries:
            found = [(frame_number(e.name), e.name) for e in entries if e.is_file()]
    except OSError as err:
        raise ResultError(f"cannot list the result folder {os.fspath(folder)}: "
                          f"{err.strerror or err}") from None
    return [os.path.join(folder, name) for number, name in sorted(
        item for item in found if item[0] is not None)]


def write_meta(folder, meta):
    """Write ``meta.npz`` of a result folder atomically.

    Parameters
    ----------
    folder : str or os.PathLike
        An existing folder.
    meta : dict or Scene
        Exactly the keys of META_KEYS, of their shapes (PROVENANCE_KEYS
        left out are written as UNRECORDED).

    Returns
    -------
    str
        The path written.
    """
    path = os.path.join(folder, "meta.npz")
    meta = meta._asdict() if isinstance(meta, Scene) else dict(meta)
    meta = _checked(path, _with_provenance(meta), META_KEYS, {}, exact=True)
    if meta["format_version"] != FORMAT_VERSION:
        raise ResultError(f"{path}: format_version {meta['format_version']}, but only "
                          f"format_version {FORMAT_VERSION} is written")
    _write_npz(path, meta)
    return path


def write_frame(folder, number, frame):
    """Write frame ``number`` of a result folder atomically.

    Parameters
    ----------
    folder : str or os.PathLike
        An existing folder.
    number : int
        The frame number, >= 0; the file is ``frame_path(folder, number)``.
    frame : dict
        Exactly the keys of FRAME_KEYS, of their shapes.

    Returns
    -------
    str
        The path written.
    """
    path = frame_path(folder, number)
    frame = _checked(path, frame, _with_optional_keys(FRAME_KEYS, frame), {}, exact=True)
    if frame["n_contacts"] != len(frame["contact_kind"]):
        raise ResultError(f"{path}: n_contacts is {frame['n_contacts']} but there are "
                          f"{len(frame['contact_kind'])} contacts")
    _write_npz(path, frame)
    return path


def _write_npz(path, arrays):
    """np.savez to ``.<name>.tmp`` beside ``path``, fsync, then rename over
    ``path``: a reader sees the old file, the new one, or none, never half."""
    folder, name = os.path.split(os.fspath(path))
    tmp = os.path.join(folder, f".{name}.tmp")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def read_meta(folder):
    """Read and check ``meta.npz`` of a result folder.

    Parameters
    ----------
    folder : str or os.PathLike

    Returns
    -------
    dict
        The keys of META_KEYS: scalars as Python int, float, bool or str,
        the rest as arrays (float arrays as float64).

    Raises
    ------
    ResultError
        If the folder or its meta.npz is missing or cannot be used.
    """
    folder = os.fspath(folder)
    if not os.path.exists(folder):
        raise ResultError(f"result folder {folder} does not exist")
    if not os.path.isdir(folder):
        raise ResultError(f"{folder} is not a folder")
    path = os.path.join(folder, "meta.npz")
    if not os.path.isfile(path):
        raise ResultError(f"{folder} has no meta.npz: not a result folder (millRun.py "
                          f"writes meta.npz when a run starts)")
    data = _load_npz(path)
    # The version first: another version may have other keys.
    version = _checked(path, data, {"format_version": META_KEYS["format_version"]}, {})
    version = version["format_version"]
    if version not in READABLE_VERSIONS:
        raise ResultError(f"{path} has format_version {version}, this mill.py reads "
                          f"format_version {' or '.join(map(str, READABLE_VERSIONS))}")
    return _checked(path, _with_provenance(data), META_KEYS, {}, version=version)


def read_scene(folder):
    """The ``Scene`` of a result folder: ``read_meta``, as a Scene."""
    return Scene.from_meta(read_meta(folder))


def _with_provenance(meta):
    """``meta`` (a dict, changed in place) with UNRECORDED for the
    PROVENANCE_KEYS it lacks (a folder written before they were kept),
    LAW_CHOICE_DEFAULTS for the LAW_CHOICE_KEYS (before those choices) and
    one species for SPECIES_KEYS (before version 3): every grain species 0,
    its spec the radii's range and the density."""
    for key in PROVENANCE_KEYS:
        meta.setdefault(key, UNRECORDED)
    for key, value in {**LAW_CHOICE_DEFAULTS, **RECORDING_DEFAULTS}.items():
        meta.setdefault(key, value)
    meta.setdefault("layout", "mixed")
    if "radius" in meta and "density" in meta:
        meta["species"], meta["species_spec"] = species_of(meta)
    if "thermal" not in meta and "species_spec" in meta and "segments" in meta:
        meta.update(unheated(len(meta["species_spec"]), len(meta["segments"])))
    return meta


def unheated(species, segments):
    """THERMAL_KEYS of a scene without heat (``species`` and ``segments``
    counts): not thermal, its properties placeholders."""
    return dict(thermal=False, heat_capacity=np.ones(species), conductivity=np.zeros(species),
                wall_temperature=np.full(segments, math.nan), initial_temperature=1.0)


def thermal_of(scene):
    """The ``Thermal`` of a heated Scene (per grain, from its species), or None."""
    if not _law_choice(scene, "thermal"):
        return None
    species = species_of(scene)[0]
    return Thermal(np.asarray(scene["heat_capacity"], dtype=float)[species],
                   np.asarray(scene["conductivity"], dtype=float)[species],
                   np.asarray(scene["wall_temperature"], dtype=float))


def _law_choice(scene, key):
    """A LAW_CHOICE_KEYS (or RECORDING_KEYS, or thermal) choice of a Scene or a meta
    dict (its default when a dict lacks it)."""
    if isinstance(scene, Scene) or key in scene:
        return scene[key]
    return {**LAW_CHOICE_DEFAULTS, **RECORDING_DEFAULTS, "thermal": False}[key]


def grain_densities(scene):
    """Each grain's density, (n,) kg/m^3, of a Scene or a meta dict: with
    one species meta's density, with two its species' (species_spec)."""
    species, spec = species_of(scene)
    if len(spec) == 1:
        return np.full(len(species), float(scene["density"]))
    return spec[species, 2]


def species_of(scene):
    """Each grain's species (n,) and the species' specs (ns, 4) of a Scene
    or a meta dict (SPECIES_KEYS); for a meta dict without them (a folder
    written before version 3), one species: every grain 0, its spec the
    radii's range, the density and a fraction of 1."""
    if isinstance(scene, Scene) or ("species" in scene and "species_spec" in scene):
        return np.asarray(scene["species"]), np.asarray(scene["species_spec"], dtype=float)
    radius = np.asarray(scene["radius"], dtype=float)
    low, high = (radius.min(), radius.max()) if len(radius) else (0.0, 0.0)
    return (np.zeros(len(radius), dtype=np.intp),
            np.array([[low, high, float(scene["density"]), 1.0]]))


def read_frame(path, meta):
    """Read and check one frame file against its folder's meta data.

    Parameters
    ----------
    path : str or os.PathLike
        A ``frame_NNNNN.npz`` file.
    meta : dict
        From :func:`read_meta`: gives the sizes n, nseg and m.

    Returns
    -------
    dict
        The keys of FRAME_KEYS (of ``frame_keys(meta["format_version"])``
        for a version-1 folder): scalars as Python int or float, the rest as
        arrays (float arrays as float64).

    Raises
    ------
    ResultError
        If the file is missing or cannot be used, or its shapes disagree
        with ``meta``.
    """
    path = os.fspath(path)
    where = "as in meta.npz"
    sizes = {"n": (len(meta["radius"]), where), "nseg": (len(meta["segments"]), where),
             "m": (len(meta["grid"]), where)}
    version = meta["format_version"]
    data = _load_npz(path)
    frame = _checked(path, data, _with_optional_keys(frame_keys(version), data), sizes,
                     version=version)
    if frame["n_contacts"] != len(frame["contact_kind"]):
        raise ResultError(f"{path}: n_contacts is {frame['n_contacts']} but it holds "
                          f"{len(frame['contact_kind'])} contacts")
    return frame


def _with_optional_keys(table, frame):
    """``table`` (a FRAME_KEYS table) with the OPTIONAL_FRAME_KEYS that
    ``frame`` (a dict of arrays) holds."""
    present = {key: value for key, value in OPTIONAL_FRAME_KEYS.items() if key in frame}
    return {**table, **present} if present else table


def _load_npz(path):
    """All arrays of the .npz file ``path``, as a dict, or ResultError."""
    if not os.path.isfile(path):
        raise ResultError(f"{path} does not exist")
    try:
        if not zipfile.is_zipfile(path):
            raise ResultError(f"{path} is not an .npz file (corrupt or half-written?)")
        with np.load(path, allow_pickle=False) as data:
            out = {}
            for key in data.files:
                try:
                    out[key] = data[key]
                except ValueError as err:
                    if "allow_pickle" not in str(err):
                        raise
                    raise ResultError(f"{path}: {key} holds pickled (object) data, "
                                      f"which is never loaded") from None
            return out
    except ResultError:
        raise
    except Exception as err:  # BadZipFile, zlib.error, EOFError, OSError...
        reason = str(err) or type(err).__name__
        raise ResultError(f"{path} cannot be read (corrupt or half-written?): {reason}") \
            from None


def _checked(path, data, table, sizes, exact=False, version=FORMAT_VERSION):
    """The values of ``table``'s keys in ``data``, checked and converted.

    ``sizes`` maps the letters of the shapes to (value, where it came
    from); a letter met for the first time is bound here (in place).  With
    ``exact``, keys not in ``table`` are an error too (for writing).
    ``version``: the format version the file says it has (for messages).
    """
    missing = [key for key in table if key not in data]
    if missing:
        raise ResultError(f"{path} lacks {', '.join(missing)} (format version "
                          f"{version})")
    if exact:
        extra = sorted(set(data) - set(table))
        if extra:
            raise ResultError(f"{path}: {', '.join(extra)} not in the result format "
                              f"(mill.py, section result format)")
    out = {}
    for key, (kind, shape, _) in table.items():
        a = np.asarray(data[key])
        if a.dtype.kind not in _DTYPE_KINDS[kind]:
            raise ResultError(f"{path}: {key} has dtype {a.dtype}, expected "
                              f"{kind.__name__}")
        expected = []
        for size in shape:
            if isinstance(size, str):
                if size not in sizes and len(expected) < a.ndim:
                    sizes[size] = (a.shape[len(expected)], f"as in {key}")
                size = sizes.get(size, (size, ""))[0]
            expected.append(size)
        if a.shape != tuple(expected):
            letters = [s for s in shape if isinstance(s, str) and s in sizes]
            binding = ", ".join(f"{s} = {sizes[s][0]} {sizes[s][1]}" for s in letters)
            want = ", ".join(map(str, shape)) + ("," if len(shape) == 1 else "")
            raise ResultError(f"{path}: {key} has shape {a.shape}, expected ({want})"
                              + (f" with {binding}" if binding else ""))
        if shape == ():
            out[key] = kind(a)
        else:
            out[key] = a.astype(float, copy=False) if kind is float else a
    return out


def summary_path(folder):
    """The path of a result folder's ``summary.npz``."""
    return os.path.join(folder, "summary.npz")


def write_summary(folder, summary):
    """Write ``summary.npz`` of a finished run atomically.

    Parameters
    ----------
    folder : str or os.PathLike
        The run's result folder.
    summary : dict
        Exactly the keys of SUMMARY_KEYS ("observables", "mean" and
        "standard_error" of one length).

    Returns
    -------
    str
        The path written.
    """
    path = summary_path(folder)
    _write_npz(path, _checked(path, summary, _summary_table(summary), {}, exact=True))
    return path


def _summary_table(summary):
    """SUMMARY_KEYS with the optional tables whose first key ``summary`` holds."""
    table = dict(SUMMARY_KEYS)
    for optional in (COLLISION_SUMMARY_KEYS, BREAKAGE_SUMMARY_KEYS, HEAT_SUMMARY_KEYS,
                     BED_HEAT_SUMMARY_KEYS):
        if next(iter(optional)) in summary:
            table.update(optional)
    return table


def read_summary(folder):
    """The summary of a finished run, or None if its folder has none.

    Returns
    -------
    dict or None
        The keys of SUMMARY_KEYS, and "averages": {key: (mean, standard
        error)} for each of "observables".

    Raises
    ------
    ResultError
        If the summary.npz there cannot be used (damaged, another version).
    """
    path = summary_path(os.fspath(folder))
    if not os.path.exists(path):
        return None
    data = _load_npz(path)
    version = _checked(path, data, {"format_version": SUMMARY_KEYS["format_version"]},
                       {})["format_version"]
    if version not in (2, FORMAT_VERSION):
        raise ResultError(f"{path} has format_version {version}, this mill.py reads "
                          f"format_version 2 or {FORMAT_VERSION}")
    if version == 2:
        data = dict(data, mixing=np.zeros((0, 3)), mixing_turns=math.nan)
    out = _checked(path, data, _summary_table(data), {}, version=version)
    out["averages"] = {str(k): (float(m), float(e)) for k, m, e in zip(
        out["observables"], out["mean"], out["standard_error"])}
    return out


def write_sweep(folder, rows):
    """Write ``sweep.csv`` of a sweep folder atomically.

    Parameters
    ----------
    folder : str or os.PathLike
        The sweep's folder.
    rows : list of dict
        One per run, each with exactly the keys of SWEEP_COLUMNS.

    Returns
    -------
    str
        The path written.
    """
    path = os.path.join(folder, "sweep.csv")
    lines = [",".join(SWEEP_COLUMNS)]
    for row in rows:
        if set(row) != set(SWEEP_COLUMNS):
            wrong = sorted(set(row) ^ set(SWEEP_COLUMNS))
            raise ResultError(f"{path}: a row's columns differ from SWEEP_COLUMNS in "
                              f"{', '.join(wrong)}")
        cells = []
        for key, (kind, _) in SWEEP_COLUMNS.items():
            value = row[key]
            if kind is str and ("," in str(value) or "\n" in str(value)):
                raise ResultError(f"{path}: {key} {value!r} holds a comma or a new line")
            cells.append(f"{float(value):.10g}" if kind is float else str(kind(value)))
        lines.append(",".join(cells))
    folder_, name = os.path.split(path)
    tmp = os.path.join(folder_, f".{name}.tmp")
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return path


def read_sweep(folder):
    """Read and check ``sweep.csv`` of a sweep folder.

    Returns
    -------
    dict
        Each of SWEEP_COLUMNS as an array of one value per run (float, int
        or str); columns beyond them are ignored.

    Raises
    ------
    ResultError
        If the file is missing, lacks a column, or a value is not of its
        column's type.
    """
    path = os.path.join(os.fspath(folder), "sweep.csv")
    try:
        with open(path, encoding="utf-8") as fh:
            lines = [line.rstrip("\n") for line in fh if line.strip()]
    except OSError as err:
        raise ResultError(f"cannot read {path}: {err.strerror or err}") from None
    except UnicodeDecodeError:
        raise ResultError(f"{path} is not a text file") from None
    if not lines:
        raise ResultError(f"{path} is empty (no header line)")
    header = lines[0].split(",")
    missing = [key for key in SWEEP_COLUMNS if key not in header
               and key not in SWEEP_REPEAT_COLUMNS + SWEEP_SPECIES_COLUMNS + SWEEP_LAW_COLUMNS
               + SWEEP_COLLISION_COLUMNS + SWEEP_HEAT_COLUMNS]
    if missing:
        raise ResultError(f"{path} lacks the column{'s' * (len(missing) > 1)} "
                          f"{', '.join(missing)}")
    rows = [line.split(",") for line in lines[1:]]
    for number, row in enumerate(rows, start=2):
        if len(row) != len(header):
            raise ResultError(f"{path}, line {number}: {len(row)} values for "
                              f"{len(header)} columns")
    out = {}
    for key, (kind, _) in SWEEP_COLUMNS.items():
        if key not in header:  # (an older file's: filled below)
            continue
        at = header.index(key)
        try:
            values = [kind(row[at]) for row in rows]
        except ValueError:
            bad = next(n for n, row in enumerate(rows, start=2) if not _parses(kind, row[at]))
            raise ResultError(f"{path}, line {bad}: {key} {rows[bad - 2][at]!r} is not "
                              f"{'an' if kind is int else 'a'} {kind.__name__}") from None
        out[key] = np.array(values, dtype=kind)
    older = dict(scene=out["run"], start=np.zeros(len(rows), dtype=int),
                 seed=np.full(len(rows), -1), starts=np.ones(len(rows), dtype=int))
    for key in SWEEP_REPEAT_COLUMNS:
        out.setdefault(key, older[key])
    for key in (SWEEP_SPECIES_COLUMNS + SWEEP_LAW_COLUMNS + SWEEP_COLLISION_COLUMNS[:-1]
                + SWEEP_HEAT_COLUMNS):
        out.setdefault(key, np.full(len(rows), math.nan))
    out.setdefault("top_wear_face", np.full(len(rows), "", dtype=str))
    return out


def _parses(kind, text):
    try:
        kind(text)
    except ValueError:
        return False
    return True


# Filling the format: a frame of a state, a run's summary, a sweep's row.
# Both engines' states and every derived quantity go through these.

SUMMARY_BLOCKS = 10  # blocks of a summary's block averages


def frame_arrays(state, scene, stress=True, observables=None, collisions=None):
    """The arrays of a frame (FRAME_KEYS) of ``state``, a ``StateMeasures``
    with force, torque and ends (a ``Simulation``, or millRun's LAMMPS
    state) in ``scene`` (``Scene`` or meta dict); ``observables``: those of
    the state, when already computed (``state.observables()``); ``stress``
    False writes a zero stress field; ``collisions``: the scene's
    ``CollisionRecord`` of the interval (``take_collisions``), whose
    COLLISION_FRAME_KEYS the frame then holds."""
    kind, a, b, dn, displacement, normal, force = state.contact[:7]
    out = dict(time=state.time, step=state.steps, x=state.x, v=state.v, w=state.w,
               segments=state.ends, n_contacts=len(kind), force=state.force,
               torque=state.torque, contact_kind=kind, contact_i=a, contact_j=b,
               contact_dt=displacement, potential_energy=state.potential_energy(),
               elastic_energy=state.elastic_energy(),
               dissipated_energy=state.dissipated_energy(), max_overlap=state.max_overlap())
    if getattr(state.contact, "rolling", None) is not None:
        out["contact_rolling"] = state.contact.rolling
    if getattr(state, "temperature", None) is not None:
        out.update(heat_frame(state))
    if collisions is not None:
        out["contact_event"] = state.contact.event
        out.update(collision_frame(collisions, state.mass, grain_classes(state.r,
                                                                          state.species)))
    out.update(state.observables() if observables is None else observables)
    grid = scene["grid"]
    if stress and len(grid):
        out["stress"] = contact_stress(state.contact, state.x, grid,
                                       float(scene["stress_radius"]), state.r)
    else:
        out["stress"] = np.zeros((len(grid), 2, 2))
    return out


def run_summary(folder, scene, last_frame, blocks=SUMMARY_BLOCKS, breakage=None):
    """The summary (SUMMARY_KEYS) of a run that has written frames 0 to
    ``last_frame`` into ``folder``: the time averages of the observables over
    its second half, frames last_frame/2 to last_frame, with standard errors
    from ``blocks`` block means (``block_average``), and ``classify_regime``
    over them; for a run that recorded its collisions, ``collision_summary``
    (with ``breakage``, (E50, sigma[, Emax]), its breakage rates), and for a
    heated one ``heat_summary``.
    ResultError names a frame that cannot be read."""
    frames = []
    for path in list_frames(folder):
        if last_frame / 2 <= frame_number(path) <= last_frame:
            try:
                frames.append(read_frame(path, scene))
            except ResultError as err:
                raise ResultError(f"cannot average the observables: {err}") from None
    series = {key: np.array([f[key] for f in frames], dtype=float)
              for key in ("time",) + OBSERVABLE_KEYS}
    averages = [block_average(series[key], blocks) for key in OBSERVABLE_KEYS]
    scene = scene if isinstance(scene, Scene) else Scene.from_meta(scene)
    mixing = mixing_curve(folder, scene, last_frame)
    regime = classify_regime(series, float(scene.omega), scene.drum_radius,
                             gravity=scene.gravity_norm)
    summary = dict(format_version=FORMAT_VERSION,
                   window=np.array([series["time"][0], series["time"][-1]]),
                   frames=len(frames), blocks=min(blocks, len(frames)),
                   observables=np.array(OBSERVABLE_KEYS),
                   mean=np.array([m for m, _ in averages]),
                   standard_error=np.array([e for _, e in averages]), regime=regime,
                   mixing=mixing, mixing_turns=turns_to_mix(mixing[:, 1], mixing[:, 2]))
    if scene.collisions or scene.thermal:
        # Every frame, read once for both: (first, last) of the window among them.
        numbers = [frame_number(path) for path in list_frames(folder)
                   if frame_number(path) <= last_frame]
        every = [read_frame(frame_path(folder, k), scene) for k in numbers]
        window = (numbers.index(next(k for k in numbers if k >= last_frame / 2)),
                  len(numbers) - 1)
        if scene.collisions:
            summary.update(collision_summary(every, scene, window, breakage))
        if scene.thermal:
            summary.update(heat_summary(every, scene, window, blocks))
    return summary


def heat_summary(frames, scene, window, blocks=SUMMARY_BLOCKS):
    """HEAT_SUMMARY_KEYS of a heated run's ``frames`` (their dicts, in order):
    its heating curve, the times to 63 % and 90 % of the way to the wall's
    temperature and h over the ``window`` (first, last) of the frames' indices
    (the run's second half)."""
    curve = np.array([(f["time"], f["bed_temperature"], f["heat_transfer_coefficient"])
                      for f in frames], dtype=float).reshape(-1, 3)
    heated = np.asarray(scene["wall_temperature"], dtype=float)
    wall = float(np.nanmean(heated)) if np.isfinite(heated).any() else math.nan
    start = curve[0, 1] if len(curve) else math.nan
    progress = (curve[:, 1] - start) / (wall - start) if wall != start else curve[:, 1] * math.nan
    first, last = window

    def over_window(key):
        values = np.array([f.get(key, math.nan) for f in frames[first:last + 1]], dtype=float)
        return np.array(block_average(values[np.isfinite(values)], blocks))
    return dict(heating_curve=curve, time_to_63=_first_crossing(curve[:, 0], progress, 0.63),
                time_to_90=_first_crossing(curve[:, 0], progress, 0.9),
                heat_transfer_coefficient=over_window("heat_transfer_coefficient"),
                **{key: over_window(key) for key in BED_HEAT_SUMMARY_KEYS})


def _first_crossing(time, values, level):
    """The first time ``values`` reach ``level``, linear between samples; NaN if never."""
    above = np.flatnonzero(values >= level)
    if not len(above):
        return math.nan
    k = int(above[0])
    if k == 0:
        return float(time[0])
    t0, t1, v0, v1 = time[k - 1], time[k], values[k - 1], values[k]
    return float(t0 + (t1 - t0) * (level - v0) / (v1 - v0))


def mixing_curve(folder, scene, last_frame):
    """The mixing index against time of the frames 0 to ``last_frame`` in
    ``folder``: (f, 3), each frame's time (s), the mill's turns
    |omega| t / 2 pi and its mixing_index (NaN for a frame of a version
    without it).  Reads only those keys of each frame (ResultError names a
    frame that cannot be read)."""
    omega, rows = abs(float(scene["omega"])), []
    for path in list_frames(folder):
        if frame_number(path) <= last_frame:
            try:
                with np.load(path, allow_pickle=False) as data:
                    time = float(data["time"])
                    index = (float(data["mixing_index"]) if "mixing_index" in data.files
                             else math.nan)
            except (OSError, ValueError, KeyError, zipfile.BadZipFile) as err:
                raise ResultError(f"cannot read the mixing index of {path}: "
                                  f"{str(err) or type(err).__name__}") from None
            rows.append((time, omega * time / (2.0 * math.pi), index))
    return np.array(rows, dtype=float).reshape(-1, 3)


def turns_to_mix(turns, index, mixed=MIXED_INDEX):
    """The turns at which ``index`` (against ``turns``, increasing) first
    reaches ``mixed``, linear between the samples around it (the first
    sample's turns if it is there already): a float, NaN when never
    reached.  ``turns``, ``index``: (f,) arrays."""
    reached = np.flatnonzero(np.asarray(index) >= mixed)
    if len(reached) == 0:
        return math.nan
    k = int(reached[0])
    if k == 0:
        return float(turns[0])
    t0, t1, m0, m1 = turns[k - 1], turns[k], index[k - 1], index[k]
    if not math.isfinite(m0):
        return float(t1)
    return float(t0 + (t1 - t0) * (mixed - m0) / (m1 - m0))


def sweep_row(name, folder, fill, scene_name=None, start=0, seed=-1, starts=1):
    """The row of sweep.csv (SWEEP_COLUMNS) of the finished run in
    ``folder``, the sweep's run ``name`` at --fill ``fill`` (NaN with
    --grains), start ``start`` of the ``starts`` of scene ``scene_name``
    (default: ``name``) with seed ``seed``."""
    scene, summary = read_scene(folder), read_summary(folder)
    omega, froude = float(scene.omega), scene.froude
    row = dict(run=name, froude=froude, critical_speed=critical_speed(froude),
               rpm=omega * 30.0 / math.pi, omega=omega, fill=fill,
               grains=len(scene.radius), mass=float(scene.mass.sum()),
               gravity=scene.gravity_norm, drum_radius=scene.drum_radius,
               window_start=summary["window"][0], window_end=summary["window"][1],
               regime=summary["regime"], scene=name if scene_name is None else scene_name,
               start=start, seed=seed, starts=starts, mu=float(scene.param[4]),
               restitution=reference_restitution(scene), kn=float(scene.param[0]),
               density=float(scene.density), rolling_friction=float(scene.rolling_friction),
               mixing_turns=float(summary["mixing_turns"]), mixing_turns_se=math.nan)
    for key in SPECIES_OBSERVABLES:  # (a version-2 run's summary lacks them)
        row[f"{key}_mean"] = row[f"{key}_se"] = math.nan
    for key, (mean, error) in summary["averages"].items():
        row[f"{key}_mean"], row[f"{key}_se"] = mean, error
    row.update(collision_sweep_values(summary))
    row.update(heat_sweep_values(summary))
    return row


def heat_sweep_values(summary):
    """The sweep columns of a heated run (HEAT_SWEEP_KEYS, from its summary;
    NaN for a run without heat)."""
    values = dict.fromkeys(SWEEP_HEAT_COLUMNS, math.nan)
    if "heating_curve" in summary:
        for key in ("heat_transfer_coefficient", "wall_contact_coefficient",
                    "penetration_coefficient"):
            mean, error = summary.get(key, (math.nan, math.nan))
            values.update({f"{key}_mean": float(mean), f"{key}_se": float(error)})
        values["time_to_63_mean"] = float(summary["time_to_63"])
    return values


def collision_sweep_values(summary):
    """The sweep columns of a run's collisions (COLLISION_SWEEP_KEYS, from
    its summary; NaN and "" for a run that did not record them)."""
    values = dict.fromkeys(SWEEP_COLLISION_COLUMNS[:-1], math.nan)
    values["top_wear_face"] = ""
    if "collision_rate" not in summary:
        return values
    count = summary["collision_rate"]
    dissipated = summary["dissipation_share"]
    face, kind, _ = most_worn_face(summary)
    values.update(
        impact_rate_mean=(collision_rate_at(summary, 0, 0, SWEEP_IMPACT_ENERGY)
                          + collision_rate_at(summary, 1, 0, SWEEP_IMPACT_ENERGY)),
        mean_impact_energy_mean=float((summary["mean_impact_energy"] * count).sum()
                                      / max(count.sum(), 1e-300)),
        wall_dissipation_share_mean=float(dissipated[1].sum()),
        top_face_shear_mean=float(summary["face_wear_rate"][face, 2]),
        top_wear_face=f"face {face} ({kind})")
    return values


def collision_rate_at(summary, kind, quantity, energy):
    """A collision summary's events per second of ``kind`` (0 grain-grain, 1
    grain-wall) whose ``quantity`` (an index of SPECTRUM_QUANTITIES) is at
    least ``energy`` (the nearest of SPECTRUM_EDGES), 1/s."""
    k = int(np.argmin(np.abs(np.log(SPECTRUM_EDGES / energy))))
    return float(summary["collision_rate_above"][kind, quantity, k])


def most_worn_face(summary, column=2):
    """A collision summary's face that wears most by WEAR_FIELDS' ``column``
    (2: the shear work): (face, its kind, its angle at t = 0 in deg)."""
    f = int(np.argmax(summary["face_wear_rate"][:, column]))
    return f, str(summary["face_kind"][f]), float(summary["face_angle"][f])


def reference_restitution(scene):
    """The normal restitution of a scene's law at millRun's reference impact,
    1 m/s between two grains of the mean mass of its species (``restitution``
    with the steps of ``dashpot_for_restitution``): what --restitution set,
    to within the bisection's round-off."""
    kn, gn = (float(value) for value in scene.param[:2])
    mean_mass = sum(fraction * rho * math.pi * (0.5 * (low + high)) ** 2
                    for low, high, rho, fraction in np.asarray(scene.species_spec, dtype=float))
    return restitution(kn, gn, 0.5 * mean_mass, 1.0, 1000)


def across_starts(rows):
    """The row of means across the starts of one scene (sweep.csv's rows of
    its starts, ``sweep_row``): each observable's mean over the starts'
    time averages, and its standard error across the starts,

        se = std(means, ddof=1) / sqrt(k),

    over the k starts where it is defined (NaN with fewer than two).  Unlike
    a block average's error, it does not assume the blocks of one run to be
    independent: slow flows and avalanches correlate them
    (.readme/ensembles.md).  The other columns are the first start's, with start and
    seed -1 and the regime the most common (with its count when they
    differ), the window and the charge's mass their means, and the turns to
    a mixed charge their mean and its error across starts (NaN unless every
    start mixed: the mean of those that did would be biased low)."""
    row = dict(rows[0], start=-1, seed=-1, run=rows[0]["scene"], starts=len(rows))
    for key in OBSERVABLE_KEYS + tuple(COLLISION_SWEEP_KEYS) + tuple(HEAT_SWEEP_KEYS):
        means = np.array([r.get(f"{key}_mean", math.nan) for r in rows], dtype=float)
        means = means[np.isfinite(means)]
        row[f"{key}_mean"] = float(means.mean()) if len(means) else math.nan
        row[f"{key}_se"] = (float(means.std(ddof=1) / math.sqrt(len(means)))
                            if len(means) > 1 else math.nan)
    turns = np.array([r["mixing_turns"] for r in rows], dtype=float)
    row["mixing_turns"] = float(turns.mean())  # (NaN unless every start mixed)
    row["mixing_turns_se"] = (float(turns.std(ddof=1) / math.sqrt(len(turns)))
                              if len(turns) > 1 else math.nan)
    regimes = [r["regime"] for r in rows]
    common = max(sorted(set(regimes)), key=regimes.count)
    row["regime"] = (common if regimes.count(common) == len(regimes)
                     else f"{common} ({regimes.count(common)}/{len(regimes)})")
    for key in ("window_start", "window_end", "mass"):
        row[key] = float(np.mean([r[key] for r in rows]))
    return row


# -------------------------------------------------------------- validation ---

def _check_grains(x, r):
    """Positions (n, 2) and radii (n,) as float arrays, or a clear error."""
    x = np.asarray(x, dtype=float)
    r = np.asarray(r, dtype=float).reshape(-1)
    if x.size == 0 and len(r) == 0:
        return x.reshape(0, 2), r
    if x.ndim != 2 or x.shape[1] != 2:
        raise ValueError(f"x must be an (n, 2) array of positions, got shape {x.shape}")
    if len(x) != len(r):
        raise ValueError(f"x has {len(x)} grains but r has {len(r)} radii")
    if not np.isfinite(x).all():
        bad = int(_indices(~np.isfinite(x).all(axis=1))[0])
        raise ValueError(f"x has a non-finite position at grain {bad}: {x[bad]}")
    return x, _check_radii(r)


def _check_radii(r):
    """Radii (n,) positive and finite, or an error naming the first bad one."""
    r = np.asarray(r, dtype=float).reshape(-1)
    good = (r > 0) & np.isfinite(r)
    if not good.all():
        bad = int(_indices(~good)[0])
        raise ValueError(f"r must be positive and finite: r[{bad}] = {r[bad]}")
    return r


def _check_finite_rows(name, a):
    """Raise naming the first grain (row) of ``a`` with a non-finite value."""
    if not np.isfinite(a).all():
        rows = a.reshape(len(a), -1)
        bad = int(_indices(~np.isfinite(rows).all(axis=1))[0])
        raise ValueError(f"{name} has a non-finite value at grain {bad}: {a[bad]}")


def _check_time_step(dt, name="dt"):
    """dt as a positive finite float, or an error naming it."""
    try:
        value = float(dt)
    except (TypeError, ValueError):
        value = math.nan
    if not (value > 0 and math.isfinite(value)):
        raise ValueError(f"{name} must be a positive, finite time step in s, got {dt!r}")
    return value


def _check_setting(name, value, low=None, positive=False):
    """A finite float (> 0 when ``positive``, >= ``low`` when given)."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(value) or (positive and not value > 0) or (
            low is not None and not value >= low):
        need = "> 0" if positive else f">= {low}" if low is not None else "finite"
        raise ValueError(f"{name} must be finite and {need}, got {value!r}")
    return value


def _check_history(history, n, nseg):
    """A tangential history, ``Contacts`` or (kind, i, j, dt) of equal-length
    arrays naming existing grains and segments, as ``Contacts`` (without dn,
    normal and force; with the collision events of a ``Contacts`` that has
    them)."""
    event = None
    if isinstance(history, Contacts):
        event = history.event
        history = (history.kind, history.i, history.j, history.displacement) + (
            () if history.rolling is None else (history.rolling,))
    try:
        if len(history) not in (4, 5):
            raise ValueError
        kind, a, b, *springs = (np.asarray(h).reshape(-1) for h in history)
        kind, a, b = (z.astype(np.intp, casting="same_kind") for z in (kind, a, b))
        springs = [spring.astype(float) for spring in springs]
    except (ValueError, TypeError):
        raise ValueError("history must be (kind, i, j, dt) or (kind, i, j, dt, dr): arrays of "
                         "ints, ints, ints and floats") from None
    lengths = [len(kind), len(a), len(b)] + [len(spring) for spring in springs]
    if len(set(lengths)) > 1:
        raise ValueError(f"history: kind, i, j, dt{', dr' if len(springs) > 1 else ''} must "
                         f"have one length, got {', '.join(map(str, lengths))}")
    _check_contact_indices(kind, a, b, n, nseg, name="history")
    for name, spring in zip(("dt", "dr"), springs):
        if not np.isfinite(spring).all():
            raise ValueError(f"history: {name} has non-finite values")
    if event is not None:
        event = np.asarray(event, dtype=float)
        if event.shape != (len(kind), len(EVENT_FIELDS)) or not np.isfinite(event).all():
            raise ValueError(f"history: event must be ({len(kind)}, {len(EVENT_FIELDS)}) "
                             f"finite floats (EVENT_FIELDS), got shape {event.shape}")
    return Contacts(kind, a, b, None, springs[0], None, None,
                    rolling=springs[1] if len(springs) > 1 else None, event=event)


def _check_points(name, value):
    """An (m, 2) array of finite points, or a clear error naming it."""
    a = np.asarray(value, dtype=float)
    if a.size == 0:
        return a.reshape(0, 2)
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"{name} must be an (m, 2) array of points, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} has non-finite values")
    return a


def _check_array(name, value, shape):
    a = np.asarray(value, dtype=float)
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} has non-finite values")
    return a


def _check_density(rho, n):
    """A density, or one per grain, as an (n,) array of positive floats."""
    rho = np.asarray(rho, dtype=float)
    if rho.ndim and rho.shape != (n,):
        raise ValueError(f"rho must be a density or one per grain, shape ({n},), got "
                         f"shape {rho.shape}")
    rho = np.broadcast_to(rho, (n,)).copy()
    good = (rho > 0) & np.isfinite(rho)
    if not good.all():
        raise ValueError(f"rho must be a positive density, got {rho[~good][0]}")
    return rho


def _check_species(species, n):
    """Each grain's species, an (n,) array of 0 and 1 (None: all 0)."""
    if species is None:
        return np.zeros(n, dtype=np.intp)
    a = np.asarray(species)
    if a.shape != (n,) or a.dtype.kind not in "iub":
        raise ValueError(f"species must be one integer per grain, shape ({n},), got "
                         f"shape {a.shape} of {a.dtype}")
    bad = (a != 0) & (a != 1)
    if bad.any():
        raise ValueError(f"species must be 0 or 1, got {a[bad][0]} for grain "
                         f"{int(np.argmax(bad))}")
    return a.astype(np.intp)


def _check_scene_index(scenes, n, nseg):
    """The ``SceneIndex`` of a Simulation's n grains and nseg segments
    (None: one scene), or an error naming the mismatch."""
    if scenes is None:
        return SceneIndex.one(n, nseg)
    if not isinstance(scenes, SceneIndex):
        raise ValueError(f"scenes must be a SceneIndex (or None for one scene), got "
                         f"{type(scenes).__name__}")
    if (scenes.grain_offset[-1], scenes.segment_offset[-1]) != (n, nseg):
        raise ValueError(f"scenes: its {scenes.count} scenes hold {scenes.grain_offset[-1]} "
                         f"grains and {scenes.segment_offset[-1]} segments, the Simulation "
                         f"{n} grains and {nseg} segments")
    return scenes


def _per_scene(name, value, shape, count, check=_check_setting):
    """A setting of shape ``shape`` for each of ``count`` scenes, as
    (count, *shape) floats: one value for all, or one per scene (checked
    finite, or by ``check(name, value)`` for a number, naming the scene)."""
    a = np.asarray(value, dtype=float) if np.ndim(value) else value
    if np.shape(a) == shape:
        a = [a] * count
    if np.shape(a)[:1] != (count,) or np.shape(a)[1:] != shape:
        raise ValueError(f"{name} must " + (f"have shape {shape}" if shape else "be a number")
                         + (f" or {(count,) + shape}, one per scene" if count > 1 else "")
                         + f", got shape {np.shape(value)}")
    if shape:
        return np.stack([_check_array(name if count == 1 else f"{name}[{s}]", row, shape)
                         for s, row in enumerate(a)])
    return np.array([check(name if count == 1 else f"{name}[{s}]", row)
                     for s, row in enumerate(a)])


def _scene_laws(param, slip_reset, count):
    """Each of ``count`` scenes' ``ContactLaw``: ``param`` one law (a
    ContactLaw, or the brief's list with ``slip_reset``) for all, a list of
    ``count`` of them, or a law of K scenes (``ContactLaw.of_scenes``)."""
    if isinstance(param, ContactLaw) and np.ndim(param.kn) == 1:
        param = [param.scene(s) for s in range(len(param.kn))]
    if not (isinstance(param, (list, tuple)) and param and all(map(_is_law, param))):
        return [ContactLaw.from_param(param, slip_reset)] * count
    if len(param) != count:
        raise ValueError(f"param must be one contact law or one per scene ({count}), got "
                         f"{len(param)} laws")
    return [ContactLaw.from_param(law, slip_reset) for law in param]


def _is_law(value):
    """Whether ``value`` looks like one contact law (a ContactLaw, or a list
    [[kn, gn], [...]]) rather than a list of them."""
    return isinstance(value, ContactLaw) or (
        isinstance(value, (list, tuple)) and len(value) == 2
        and isinstance(value[0], (list, tuple, np.ndarray)) and np.ndim(value[0][0]) == 0)


def _shared_value(per_scene):
    """The value every scene has (a float, or a string), or None."""
    first = per_scene[0]
    return first.item() if (per_scene == first).all() else None


def _check_choice(name, value, choices):
    """``value`` if it is one of ``choices``, or an error naming them."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}, got "
                         f"{value!r}")
    return value


def _check_count(name, value):
    """A count (step number): an integer >= 0, or an error naming it."""
    try:
        count = operator.index(value)
    except TypeError:
        raise ValueError(f"{name} must be an integer, got {value!r}") from None
    if count < 0:
        raise ValueError(f"{name} must be >= 0, got {count}")
    return count


def _check_inside(x, boundary, scenes):
    """Refuse grains outside a closed boundary, naming the first: each
    scene's grains inside its own walls (``SceneIndex`` ``scenes``)."""
    if boundary.inside_side is None or not len(x):
        return
    inside = np.zeros(len(x), dtype=bool)
    for s in range(scenes.count):
        grains = scenes.grains(s)
        if grains.start < grains.stop:
            inside[grains] = points_inside(x[grains], boundary.ends[scenes.segments(s)])
    outside = _indices(~inside)
    if len(outside):
        g = int(outside[0])
        raise ValueError(f"x: grain {g} at {x[g]} is outside the boundary "
                         f"({len(outside)} grains are)")


def _check_wall_step(boundary, dt, rmin):
    """Refuse a boundary that moves more than half the smallest radius
    ``rmin`` (None: no grain) per step of a scene (dt (K,), s)."""
    if rmin is None or boundary.travel(dt) <= 0.5 * rmin:
        return
    for s, step in enumerate(dt):
        wall_step = boundary.travel(np.where(np.arange(len(dt)) == s, step, 0.0))
        if wall_step > 0.5 * rmin:
            raise ValueError(
                f"omega_wall = {abs(boundary.omega[s]):.4g} rad/s moves the boundary by "
                f"{wall_step:.3g} m per step of dt = {step:.3g} s"
                f"{f' (scene {s})' if len(dt) > 1 else ''}, more than half the smallest "
                f"radius ({rmin:.3g} m): grains would be swept through the wall unseen; "
                f"lower dt or omega_wall")


def _segment_ends(segments):
    """The ends (nseg, 2, 2) of segment records or of an array of ends."""
    if isinstance(segments, np.ndarray) and segments.dtype != object:
        ends = np.array(segments, dtype=float)
        if ends.ndim != 3 or ends.shape[1:] != (2, 2):
            raise ValueError(f"segments must be records [[p1, p2], [vx, vy]] or an "
                             f"(nseg, 2, 2) array of ends, got shape {ends.shape}")
        if not np.isfinite(ends).all():
            raise ValueError("segments has non-finite end points")
        return ends
    return segment_arrays(segments)[0]


def check_param(param):
    """``[[kn, gn], [kt, gt, mu]]`` -> five floats, with clear errors."""
    try:
        (kn, gn), (kt, gt, mu) = param
        values = [float(kn), float(gn), float(kt), float(gt), float(mu)]
    except (TypeError, ValueError):
        raise ValueError(f"param must be [[kn, gn], [kt, gt, mu]], got {param!r}") from None
    for name, val in zip(("kn", "gn", "kt", "gt", "mu"), values):
        if not (math.isfinite(val) and val >= 0):
            raise ValueError(f"param: {name} must be a finite number >= 0, got {val!r}")
    if values[0] == 0:
        raise ValueError("param: kn must be positive, got 0")
    return values


def _is_segment(seg):
    """True for a well-formed segment record [[p1, p2], [vx, vy]]."""
    try:
        (p1, p2), velocity = seg
        return all(np.shape(np.asarray(q, dtype=float)) == (2,) for q in (p1, p2, velocity))
    except (ValueError, TypeError):
        return False


def _check_record_geometry(dn, normal, name):
    """Gaps finite and normals finite unit vectors, naming ``name[q]``."""
    if not np.isfinite(dn).all():
        q = int(_indices(~np.isfinite(dn))[0])
        raise ValueError(f"{name}[{q}]: dn must be finite, got {dn[q]}")
    length2 = normal[:, 0] ** 2 + normal[:, 1] ** 2
    bad = ~(np.abs(length2 - 1.0) <= 1e-6)  # also NaN
    if bad.any():
        q = int(_indices(bad)[0])
        raise ValueError(f"{name}[{q}]: normal must be a finite unit vector, got {normal[q]}")


def _is_record(rec):
    """True for a well-formed contact record (the error path's check)."""
    try:
        kind, (i, j), (dn, dt), normal, force = rec
        float(dn), float(dt)
        return (all(float(z) == int(z) for z in (kind, i, j))
                and np.shape(np.asarray(normal, dtype=float)) == (2,)
                and np.shape(np.asarray(force, dtype=float)) == (2,))
    except (ValueError, TypeError):
        return False


def _check_contact_indices(kind, a, b, n, nseg, name="c"):
    """Contacts must be of kind 0 or 1 and name existing grains and segments
    (segments unchecked when ``nseg`` is None); the error names the first
    bad record ``name[q]``."""
    if len(kind) == 0:
        return
    grain = kind == GRAIN
    limit_b = np.where(grain, n, nseg if nseg is not None else np.iinfo(np.intp).max)
    bad = ~(grain | (kind == WALL)) | (a < 0) | (a >= n) | (b < 0) | (b >= limit_b)
    if not bad.any():
        return
    q = int(_indices(bad)[0])
    k, i, j = int(kind[q]), int(a[q]), int(b[q])
    if k not in (GRAIN, WALL):
        why = f"kind must be 0 (grain-grain) or 1 (grain-segment), got {k}"
    elif not 0 <= i < n:
        why = f"grain {i} does not exist (grains 0..{n - 1})"
    elif k == GRAIN:
        why = f"grain {j} does not exist (grains 0..{n - 1})"
    else:
        why = f"segment {j} does not exist (segments 0..{nseg - 1})"
    raise ValueError(f"{name}[{q}] = [{k}, [{i}, {j}], ...]: {why}")

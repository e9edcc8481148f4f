#!/usr/bin/env python
"""Replay a result folder written by ``millRun.py`` as a matplotlib animation.

    python millAnimate.py result                     # play in a window
    python millAnimate.py result --color spin --stress pressure
    python millAnimate.py result --save mill.gif --every 2 --plot
    python millAnimate.py result --png mill.png --frame -1
    python millAnimate.py sweep --png sweep.png      # a millRun.py sweep folder
    python millAnimate.py result --color species --plot   # a run of two species

The folder is read with mill.py's section "result format" (``read_meta``,
``list_frames``, ``read_frame``, ``read_sweep``), where the format is
documented.  Playback follows a run that is still writing; a sweep folder
(one with sweep.csv) is drawn as one figure of power, angle and torque
against speed: one point per run with its block-average standard error, or,
with ``millRun.py --repeats``, one per scene, the mean of its starts with the
standard error across them, each start faint behind it.

A run of two kinds of grain (``millRun.py --species``, format version 3)
can be drawn with ``--color species``, each grain in its species' colour
(SPECIES_COLOURS, colour-blind safe) and a legend naming each species by
its spec; a folder of one species (an older format, or a run without
--species) draws every grain in species 0's colour, with a warning naming
the folder.  With ``--plot`` such a run gains a panel of its mixing index
(Lacey's M, 0 segregated, 1 random; dashed: mill.MIXED_INDEX, mixed) and
radial segregation index against the mill's turns |omega| t / 2 pi; a run
of one species has no such panel.  A sweep of two-species runs (finite
segregation_index_mean in sweep.csv) gains panels of the segregation and
mixing indices against speed, with the same error bars as the others.

A run of ``millRun.py --collisions`` can be drawn with ``--wear KIND``: the
boundary coloured by its wear (impacts, normal energy, shear work or
Archard's sum, mill.WEAR_FIELDS) summed from frame 0 up to the frame shown,
so that an animation shows it building up, and beside the frame the
collisions per second above each impact energy, grain-grain and grain-wall,
over the same frames.  A sweep of such runs draws with ``--spectra`` each
run's collision energy spectrum from its summary.npz, one colour per speed.

    python millAnimate.py result --wear shear --save wear.gif
    python millAnimate.py sweep --spectra --png spectra.png

A heated run (``millRun.py --wall-temperature T``, meta's ``thermal``) can
be drawn with ``--color temperature``: each grain in the colour of its
temperature (K, TEMPERATURE_CMAP) on a scale fixed over the animation, from
the run's initial temperature to its hottest wall's (``temperature_limits``),
and the heated segments in HEATED_WALL_COLOUR, thicker than the adiabatic
ones.  With ``--plot`` such a run gains a panel of the bed's mean
temperature, a band of plus and minus the spread of its grains'
temperatures and the wall's temperature dashed, and one of the wall-to-bed
heat transfer coefficient h, both against time; a run without heat has none.

    python millAnimate.py result --color temperature --plot --save heat.gif

``python millAnimate.py --help`` tells every option.
"""

import argparse
import math
import sys
import time
from pathlib import Path

import matplotlib
import numpy as np

import mill

PROG = "millAnimate"
# matplotlib's built-in backends that draw to files only.
NON_INTERACTIVE = {"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"}


def warn(message):
    """Print a warning line on stderr."""
    print(f"{PROG}: warning: {message}", file=sys.stderr)


# ------------------------------------------------------------------ reading ---

def stress_field(stress, kind):
    """The scalar field ``kind`` (m,) of stress tensors (m, 2, 2), Pa:
    "pressure" p = (s_xx + s_yy)/2 (compression positive), or "shear", the
    largest shear stress sqrt(((s_xx - s_yy)/2)^2 + s_xy^2), s_xy the mean
    of the two off-diagonal terms."""
    s = np.asarray(stress, dtype=float)
    if kind == "pressure":
        return 0.5 * (s[:, 0, 0] + s[:, 1, 1])
    if kind == "shear":
        return np.hypot(0.5 * (s[:, 0, 0] - s[:, 1, 1]), 0.5 * (s[:, 0, 1] + s[:, 1, 0]))
    raise ValueError(f"unknown stress field {kind!r}")


# The heated run's series (mill.HEAT_FRAME_KEYS): the bed's temperature and
# its spread (K) and the wall-to-bed coefficient h (W/(m^2 K), NaN when dry).
HEAT_SERIES_KEYS = ("bed_temperature", "temperature_spread", "heat_transfer_coefficient")
SERIES_KEYS = ("time", "kinetic_energy", "rotational_energy", "n_contacts", "motor_torque",
               "angle_com", "angle_surface", "mixing_index", "segregation_index",
               *HEAT_SERIES_KEYS)


def series_row(frame):
    """The SERIES_KEYS of a frame as floats (NaN for the observables that a
    frame of an older format lacks: version 1 the torque and angles,
    version 2 the mixing and segregation indices, and for those a run
    without heat lacks, HEAT_SERIES_KEYS)."""
    return [float(frame.get(key, math.nan)) for key in SERIES_KEYS]


def species_count(meta):
    """How many kinds of grain the run of ``meta`` has: the rows of its
    species_spec (1 for a folder older than format version 3, which
    ``mill.read_meta`` reads as one species)."""
    return len(meta["species_spec"])


def species_label(meta, k):
    """Species ``k`` of ``meta`` by its spec, for a legend:
    "species 0: r 2.5–3.5 mm, 2500 kg/m³, 50 %"."""
    rmin, rmax, density, fraction = np.asarray(meta["species_spec"], dtype=float)[k]
    radii = (f"{1e3 * rmin:.3g}" if np.isclose(rmin, rmax)
             else f"{1e3 * rmin:.3g}–{1e3 * rmax:.3g}")
    return f"species {k}: r {radii} mm, {density:.4g} kg/m³, {100 * fraction:.3g} %"


def turns(time, omega):
    """The mill's turns |omega| t / 2 pi at the times ``time`` (s); with
    omega 0 (a mill at rest) the times themselves, and the axis label of
    either."""
    t = np.asarray(time, dtype=float)
    if omega == 0.0:
        return t, "time (s)"
    return abs(omega) * t / (2.0 * math.pi), "turns |ω| t / 2π"


def time_series(paths, meta):
    """Time (s), kinetic energies (J/m), contact count, motor torque (N m/m),
    angles of repose (deg), mixing indices (-) and the heated run's bed
    temperature and spread (K) and h (W/(m^2 K)) of the frame files
    ``paths`` (of the folder of ``meta``): a dict of the SERIES_KEYS, each
    (k,), sorted by time (NaN where a frame lacks a key).
    Files that cannot be read are left out (the animation warns about them)."""
    rows = []
    for path in paths:
        try:
            rows.append(series_row(mill.read_frame(path, meta)))
        except mill.ResultError:
            continue
    a = np.array(sorted(rows), dtype=float).reshape(-1, len(SERIES_KEYS))
    return dict(zip(SERIES_KEYS, a.T))


class FrameFollower:
    """Iterate over the frames of a result folder, also those written later.

    Yields frame dicts (``mill.read_frame``'s, plus ``number``) of every
    ``every``-th frame file of ``folder`` (``meta`` from ``mill.read_meta``),
    in frame order.  After the newest frame the folder is re-scanned every
    ``poll`` seconds and ``None`` is yielded while waiting (the caller keeps
    the picture and asks again).  When no new frame has come for ``wait``
    seconds, iteration ends, or with ``loop`` starts again: ``wait=0`` plays
    what is there, ``wait=inf`` follows for ever.  A frame that cannot be
    read is skipped with one warning.  ``clock`` (seconds) is for tests.
    """

    def __init__(self, folder, meta, every=1, wait=5.0, loop=False, poll=0.5,
                 clock=time.monotonic):
        self.folder, self.meta = folder, meta
        self.every, self.wait, self.loop, self.poll = every, wait, loop, poll
        self.clock = clock
        self.paths = mill.list_frames(folder)
        self.bad = set()

    def load(self, path):
        """The frame in ``path``, or ``None`` (warning once) if it cannot be read."""
        if path in self.bad:
            return None
        try:
            frame = mill.read_frame(path, self.meta)
        except mill.ResultError as err:
            self.bad.add(path)
            warn(f"{err}; skipped")
            return None
        frame["number"] = mill.frame_number(path)
        return frame

    def rescan(self):
        """Re-list the folder; return ``True`` if there are more frames."""
        old = len(self.paths)
        try:
            self.paths = mill.list_frames(self.folder)
        except mill.ResultError as err:   # folder removed meanwhile: keep what we had
            warn(str(err))
        return len(self.paths) > old

    def __iter__(self):
        i = 0
        waiting_since = None
        last_scan = -math.inf
        while True:
            if i < len(self.paths):
                frame = self.load(self.paths[i])
                i += self.every
                if frame is not None:
                    yield frame
                continue
            now = self.clock()
            if waiting_since is None:
                waiting_since = now
            if now - last_scan >= self.poll or now - waiting_since >= self.wait:
                last_scan = now
                if self.rescan():
                    waiting_since = None
                    continue
            if now - waiting_since >= self.wait:
                if not self.loop or not self.paths:
                    return
                i, waiting_since = 0, None
                continue
            yield None


# --------------------------------------------------------------- collisions ---

# --wear's choices and the column of the frames' segment_wear (mill.WEAR_FIELDS)
# each draws, with its name on the colour bar.
WEAR_CHOICES = {"impacts": ("impacts", "wall impacts"),
                "normal": ("normal_energy", "normal energy −Σ fn u_n dt"),
                "shear": ("shear_work", "shear work −Σ ft u_t dt"),
                "archard": ("archard", "Archard's Σ fn |u_t| dt")}


def wear_column(kind):
    """The column of segment_wear (mill.WEAR_FIELDS) that ``--wear kind`` draws."""
    return list(mill.WEAR_FIELDS).index(WEAR_CHOICES[kind][0])


def wear_label(kind):
    """The colour bar's label of ``--wear kind``, with its unit (count for impacts)."""
    unit = mill.WEAR_FIELDS[WEAR_CHOICES[kind][0]][0]
    return (f"{WEAR_CHOICES[kind][1]} since frame 0 ({'count' if unit == '-' else unit}; "
            f"grey: none)")


def cumulative_wear(records, kind):
    """Each segment's wear ``kind`` (a key of WEAR_CHOICES), (nseg,), J/m (a
    count for impacts), summed over ``records``: frame dicts with
    segment_wear (nseg, 4) from frame 0 up to the frame shown (each holds
    the interval that ends at it, frame 0 none)."""
    if not records:
        raise ValueError("cumulative_wear: no frames")
    column = wear_column(kind)
    return np.sum([np.asarray(r["segment_wear"], dtype=float)[:, column] for r in records],
                  axis=0)


def rate_above(records, quantity="impact_energy"):
    """The collision spectrum of ``records`` (frame dicts with time (s) and
    collision_spectrum (2, 4, len(mill.SPECTRUM_EDGES) + 1), from frame 0 up
    to the frame shown): events per second, (2, len(mill.SPECTRUM_EDGES)),
    grain-grain (row 0) and grain-wall (row 1), whose ``quantity`` (a key of
    mill.SPECTRUM_QUANTITIES) is at least each edge: the counts of the bins
    from that edge up, overflow included, of the intervals after the first
    record (each record holds the one that ends at it; frame 0's is empty)
    over the time since it, as the summary's collision_rate_above over its
    window.  NaN while no time has passed (frame 0 alone)."""
    shape = (2, len(mill.SPECTRUM_EDGES))
    elapsed = float(records[-1]["time"]) - float(records[0]["time"]) if records else 0.0
    if len(records) < 2 or not elapsed > 0:
        return np.full(shape, math.nan)
    q = list(mill.SPECTRUM_QUANTITIES).index(quantity)
    counts = np.sum([np.asarray(r["collision_spectrum"])[:, q] for r in records[1:]], axis=0)
    # Bin k + 1 is the first at or above edge k (bin 0 is the underflow).
    return np.cumsum(counts[:, ::-1], axis=-1)[:, ::-1][:, 1:] / elapsed


def positive(values):
    """``values`` masked where not above 0 (zero counts, NaN): log axes cannot show them."""
    values = np.asarray(values, dtype=float)
    return np.ma.masked_where(~(values > 0), values)


class CollisionHistory:
    """The collision records of a result folder's frames, each file read once.

    ``upto(frame)`` gives the records of every frame file from frame 0 up
    to ``frame``, whatever frames the animation shows (--every, --loop, a
    run still writing), for :func:`cumulative_wear` and :func:`rate_above`.
    A record is a dict of the frame's time (s), segment_wear (nseg, 4) and
    collision_spectrum (2, 4, bins + 2).  A frame file that cannot be read
    is left out, with one warning.
    """

    KEYS = ("time", "segment_wear", "collision_spectrum")

    def __init__(self, folder, meta):
        self.folder, self.meta = folder, meta
        self.records = {}            # frame number -> record, or None if unreadable
        self.paths = []

    def _read(self, path):
        try:
            frame = mill.read_frame(path, self.meta)
        except mill.ResultError as err:
            warn(f"{err}; the wear and the spectrum leave its interval out")
            return None
        return {key: frame[key] for key in self.KEYS}

    def upto(self, frame):
        """The records of the frames numbered up to ``frame["number"]``, in
        order (``frame`` itself, a FrameFollower frame, is not read again)."""
        number = frame["number"]
        self.records[number] = {key: frame[key] for key in self.KEYS}
        if not self.paths or mill.frame_number(self.paths[-1]) < number:
            self.paths = mill.list_frames(self.folder)   # written since we last looked
        out = []
        for path in self.paths:
            k = mill.frame_number(path)
            if k > number:
                break
            if k not in self.records:
                self.records[k] = self._read(path)
            if self.records[k] is not None:
                out.append(self.records[k])
        return out


def _check_heat(folder, meta, option):
    """Raise ResultError if the folder's grains have no temperatures."""
    if not meta.get("thermal", False):
        raise mill.ResultError(f"{option} needs the grains' temperatures, and {folder} has "
                               f"none (its meta.npz: thermal False, a run without heat); run "
                               f"millRun.py with --wall-temperature T (and --conductivity K) "
                               f"to heat it")


def _check_collisions(folder, meta, option):
    """Raise ResultError if the folder's frames hold no collision events."""
    if not meta.get("collisions", False):
        raise mill.ResultError(f"{option} needs the collision events, and {folder} has none "
                               f"(its meta.npz: collisions False); run millRun.py with "
                               f"--collisions")


# ------------------------------------------------------------------ drawing ---

def _nice_ceil(x):
    """Smallest of 1, 2, 2.5, 5 times a power of ten that is >= ``x`` (> 0)."""
    if not np.isfinite(x) or x <= 0:
        return 1.0
    e = 10.0 ** math.floor(math.log10(x))
    return next((m * e for m in (1.0, 2.0, 2.5, 5.0) if m * e >= x * (1 - 1e-12)), 10.0 * e)


def _scale(values):
    """Robust size of a data set: 99th percentile of its absolute values."""
    a = np.abs(np.asarray(values, dtype=float))
    a = a[np.isfinite(a)]
    return float(np.percentile(a, 99)) if a.size else 0.0


# The colours of species 0 and 1 (--color species): Tableau's blue and
# orange, told apart also with the common colour blindnesses.
SPECIES_COLOURS = ("tab:blue", "tab:orange")


def species_colours(meta):
    """Each grain's face colour, (n, 4) RGBA: its species' SPECIES_COLOURS."""
    from matplotlib.colors import to_rgba_array
    return to_rgba_array(SPECIES_COLOURS)[np.asarray(meta["species"], dtype=int)]


def _grain_values(frame, color):
    """What ``color`` colours each grain by, (n,): its speed |v| (m/s), spin
    w (rad/s) or temperature (K; a heated run's frame)."""
    if color == "speed":
        return np.hypot(frame["v"][:, 0], frame["v"][:, 1])
    if color == "temperature":
        return np.asarray(frame["temperature"], dtype=float)
    return frame["w"]


# --color temperature: a sequential map (the grains at the start dark, the
# hot ones bright), and the heated walls in a warm colour, thicker.
TEMPERATURE_CMAP = "inferno"
HEATED_WALL_COLOUR = "tab:red"
HEATED_WALL_WIDTH = 3.0    # points; an adiabatic wall is 1.2 (0.6 over the wear)


def wall_temperatures(meta):
    """The distinct temperatures of the heated segments (K), sorted; empty
    when every wall is adiabatic (NaN in meta's wall_temperature, (nseg,))."""
    wall = np.asarray(meta["wall_temperature"], dtype=float)
    return np.unique(wall[np.isfinite(wall)])


def temperature_limits(meta, frame):
    """The colour scale of ``--color temperature``, (low, high) in K: from
    the run's initial_temperature to its hottest wall's, so that it is the
    same for every frame; walls colder than the start (a bed cooling) widen
    it down to the coldest one.  With every wall adiabatic, the span of
    ``frame``'s temperatures (n,).  At least 1 K wide, about its middle,
    so that a bed at one temperature still has a scale."""
    walls = wall_temperatures(meta)
    if len(walls):
        start = float(meta["initial_temperature"])
        low, high = min(start, walls[0]), max(start, walls[-1])
    else:
        t = np.asarray(frame["temperature"], dtype=float)
        t = t[np.isfinite(t)]
        low, high = ((float(t.min()), float(t.max())) if t.size
                     else (float(meta["initial_temperature"]),) * 2)
    if high - low < 1.0:
        middle = 0.5 * (low + high)
        low, high = middle - 0.5, middle + 0.5
    return low, high


def _temperature_label(meta):
    """The colour bar's label of --color temperature: the unit, and what the walls are."""
    walls = wall_temperatures(meta)
    if not len(walls):
        return "grain temperature T (K); every wall adiabatic"
    hot = (f"{walls[0]:.4g} K" if len(walls) == 1 else f"{walls[0]:.4g}–{walls[-1]:.4g} K")
    heated = np.isfinite(np.asarray(meta["wall_temperature"], dtype=float))
    rest = "" if heated.all() else ", black adiabatic"
    return f"grain temperature T (K); red walls heated, {hot}{rest}"


def _limits(meta):
    """Axis limits that hold the walls in every position they take."""
    pts = meta["segments"].reshape(-1, 2)
    if meta["omega"] != 0.0 and meta["rotate_boundary"]:   # the walls turn
        rmax = mill.boundary_radius(meta["segments"])
        lo, hi = np.array([-rmax, -rmax]), np.array([rmax, rmax])
    else:
        lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.04 * float(np.max(hi - lo))
    return (lo[0] - pad, hi[0] + pad), (lo[1] - pad, hi[1] + pad)


def _stress_image(lattice, values):
    """The (rows, columns) image of grid values on their lattice, blank
    (masked) where the lattice lies outside the boundary."""
    xs, ys, ix, iy = lattice
    field = np.full((len(ys), len(xs)), np.nan)
    field[iy, ix] = values
    return np.ma.masked_invalid(field)


def make_figure(meta, frame, color="speed", stress=None, vmax=None, smax=None,
                figsize=None, wear=None, history=None):
    """Make the figure and artists that show one frame.

    Parameters
    ----------
    meta, frame : dict
        From ``mill.read_meta`` and :class:`FrameFollower`.
    color : {"speed", "spin", "species", "temperature"}
        Grains coloured by speed |v| (m/s), spin w (rad/s), by species
        (SPECIES_COLOURS, a legend naming each species by its spec, no
        colour bar; ``vmax`` is then unused), or by temperature (K, a heated
        run: ``temperature_limits``, fixed; the heated segments drawn in
        HEATED_WALL_COLOUR, HEATED_WALL_WIDTH thick).
    stress : {None, "pressure", "shear"}
        Stress field (Pa) drawn on the stress grid, under the grains.
    vmax, smax : float, optional
        Top of the grain and stress colour scales.  By default the speed
        scale is the wall speed |omega| R, the temperature scale's top the
        hottest wall's, the others follow the data (99th percentile, only
        ever growing).  A ``vmax`` (K) not above the temperature scale's
        bottom is a ResultError.
    figsize : (float, float), optional
        Inches (default 7 x 6, with ``wear`` 13 x 6).
    wear : {None, "impacts", "normal", "shear", "archard"}
        Draw the boundary coloured by this wear (WEAR_CHOICES) summed from
        frame 0 up to the frame shown (log scale, WEAR_DECADES deep), and
        beside the frame the spectrum of collisions per second above each
        impact energy, grain-grain and grain-wall, over the same frames:
        a folder of ``millRun.py --collisions``.
    history : CollisionHistory
        The folder's, with ``wear``: where the earlier frames' records come from.

    Returns
    -------
    fig : matplotlib.figure.Figure
    view : dict
        The artists and settings :func:`draw_frame` updates.
    """
    import matplotlib.pyplot as plt
    from matplotlib.collections import EllipseCollection, LineCollection
    from matplotlib.colors import Normalize, to_rgba

    # "compressed" keeps the colour bars next to an equal-aspect axes.
    if wear is None:
        fig, ax = plt.subplots(figsize=figsize or (7.0, 6.0), layout="compressed")
    elif history is None:
        raise ValueError("make_figure: wear needs the folder's CollisionHistory")
    else:
        fig, (ax, spectrum_ax) = plt.subplots(1, 2, figsize=figsize or (13.0, 6.0),
                                              layout="compressed", width_ratios=(1.3, 1))
    ax.set_aspect("equal")
    xlim, ylim = _limits(meta)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    n, omega = len(meta["radius"]), meta["omega"]
    title = f"{meta['mesh']}: {n} grains, ω = {omega:.3g} rad/s"
    fig.suptitle(title + (f" ({omega * 30.0 / math.pi:.3g} rpm)" if omega else ""), fontsize=10)
    view = {"color": color, "stress_kind": None, "wear_kind": None}

    d = 2.0 * meta["radius"]
    if color == "species":
        # A grain's species never changes: its colour is set once, here.
        grains = EllipseCollection(d, d, np.zeros(n), units="xy", offsets=frame["x"],
                                   offset_transform=ax.transData,
                                   facecolors=species_colours(meta),
                                   edgecolors=(0, 0, 0, 0.35), linewidths=0.3, zorder=2)
        ax.add_collection(grains)
        _species_legend(fig, meta)
        grow = False
    elif color == "temperature":
        # Fixed, so that a colour means one temperature all through an animation.
        low, high = temperature_limits(meta, frame)
        if vmax is not None and not vmax > low:
            raise mill.ResultError(f"--vmax {vmax:g}: the temperature scale starts at "
                                   f"{low:.4g} K; give a top above it")
        norm = Normalize(low, high if vmax is None else vmax)
        grains = EllipseCollection(d, d, np.zeros(n), units="xy", offsets=frame["x"],
                                   offset_transform=ax.transData, cmap=TEMPERATURE_CMAP,
                                   norm=norm, edgecolors=(0, 0, 0, 0.35), linewidths=0.3,
                                   zorder=2)
        grains.set_array(_grain_values(frame, color))
        ax.add_collection(grains)
        fig.colorbar(grains, ax=ax, label=_temperature_label(meta), extend="both", shrink=0.85)
        grow = False
    else:
        grow = vmax is None
        if grow and color == "speed" and omega != 0.0:
            vmax, grow = abs(omega) * mill.boundary_radius(meta["segments"]), False
        if vmax is None:
            vmax = _nice_ceil(_scale(_grain_values(frame, color)))
        if color == "speed":
            norm, cmap, label, extend = (Normalize(0.0, vmax), "viridis", "speed |v| (m/s)",
                                         "max")
        else:
            norm, cmap, label, extend = (Normalize(-vmax, vmax), "coolwarm",
                                         "spin ω (rad/s, counter-clockwise > 0)", "both")
        grains = EllipseCollection(d, d, np.zeros(n), units="xy", offsets=frame["x"],
                                   offset_transform=ax.transData, cmap=cmap, norm=norm,
                                   edgecolors=(0, 0, 0, 0.35), linewidths=0.3, zorder=2)
        grains.set_array(_grain_values(frame, color))
        ax.add_collection(grains)
        fig.colorbar(grains, ax=ax, label=label, extend=extend, shrink=0.85)
    width = 1.2 if wear is None else 0.6
    colours, widths = "k", width
    if color == "temperature":
        heated = np.isfinite(np.asarray(meta["wall_temperature"], dtype=float))
        colours = np.where(heated[:, None], to_rgba(HEATED_WALL_COLOUR), to_rgba("k"))
        # Over the wear's colours the heated walls stay thin: colour alone tells them.
        widths = np.where(heated, HEATED_WALL_WIDTH if wear is None else width, width)
    walls = LineCollection(frame["segments"], colors=colours, linewidths=widths, zorder=4)
    ax.add_collection(walls)
    view.update(grains=grains, grow_grains=grow, walls=walls)
    if wear is not None:
        _add_wear(fig, ax, frame, wear, view)
        _add_spectrum(spectrum_ax, view)
        view["history"] = history

    if stress is not None and len(meta["grid"]) == 0:
        warn("the run has no stress (millRun.py --no-stress); --stress ignored")
    elif stress is not None:
        grid = meta["grid"]
        # The grid is stress_grid's lattice clipped to the boundary: its
        # distinct x and y values are the lattice's columns and rows.
        xs, ix = np.unique(grid[:, 0], return_inverse=True)
        ys, iy = np.unique(grid[:, 1], return_inverse=True)
        lattice = (xs, ys, ix.ravel(), iy.ravel())
        values = stress_field(frame["stress"], stress)
        snorm = Normalize(0.0, smax if smax is not None else _nice_ceil(_scale(values)))
        art = ax.pcolormesh(xs, ys, _stress_image(lattice, values), shading="nearest",
                            cmap="Oranges", norm=snorm, alpha=0.6, zorder=1, linewidth=0,
                            antialiased=False)
        names = {"pressure": "pressure p = (σxx + σyy)/2 (Pa)",
                 "shear": "shear √(((σxx − σyy)/2)² + σxy²) (Pa)"}
        fig.colorbar(art, ax=ax, label=names[stress], location="bottom", shrink=0.7,
                     extend="max")
        view.update(stress_kind=stress, stress_art=art, lattice=lattice,
                    grow_stress=smax is None)

    # Time and counters above the axes, where they hide nothing.
    view["text"] = ax.set_title(" ", loc="left", fontsize=9)
    draw_frame(view, frame)
    return fig, view


def _species_legend(fig, meta):
    """A legend below the grains naming each species (``species_label``)
    beside a disc of its colour, and how the species started (``layout``)."""
    from matplotlib.lines import Line2D
    handles = [Line2D([], [], ls="none", marker="o", ms=8, mfc=SPECIES_COLOURS[k],
                      mec=(0, 0, 0, 0.35), label=species_label(meta, k))
               for k in range(species_count(meta))]
    counts = np.bincount(np.asarray(meta["species"], dtype=int), minlength=len(handles))
    for handle, count in zip(handles, counts):
        handle.set_label(f"{handle.get_label()} ({count} grains)")
    title = f"started {meta['layout']}" if len(handles) > 1 else "one species"
    fig.legend(handles=handles, loc="outside lower center", ncols=1, fontsize=8,
               title=title, title_fontsize=8, frameon=False)


def draw_frame(view, frame):
    """Update the artists of :func:`make_figure` to show ``frame``; only
    offsets, colours, walls, stress values and the text change, so this
    stays quick for thousands of grains.  Returns the artists changed."""
    grains = view["grains"]
    grains.set_offsets(frame["x"])
    if view["color"] != "species":          # (a grain keeps its species' colour)
        values = _grain_values(frame, view["color"])
        grains.set_array(values)
        if view["grow_grains"] and _scale(values) > grains.norm.vmax:
            grains.norm.vmax = _nice_ceil(_scale(values))
            if view["color"] == "spin":
                grains.norm.vmin = -grains.norm.vmax
    view["walls"].set_segments(frame["segments"])
    changed = [grains, view["walls"], view["text"]]
    if view["stress_kind"]:
        values = stress_field(frame["stress"], view["stress_kind"])
        art = view["stress_art"]
        art.set_array(_stress_image(view["lattice"], values))
        if view["grow_stress"] and _scale(values) > art.norm.vmax:
            art.norm.vmax = _nice_ceil(_scale(values))
        changed.append(art)
    if view["wear_kind"]:
        changed += _draw_collisions(view, frame)
    view["text"].set_text(f"t = {frame['time']:.3f} s,  frame {frame['number']},  "
                          f"step {frame['step']},  {frame['n_contacts']} contacts")
    return changed


# The wear's colour scale: logarithmic (the shell's wear is decades above a
# lifter top's), WEAR_DECADES below its top, which follows the largest value.
WEAR_DECADES = 4
WEAR_WIDTH = 4.0           # points: the coloured wall, under the 0.6-point black line


def _fit_wear_norm(norm, values, fresh):
    """Set the LogNorm ``norm`` to span WEAR_DECADES below the 1-2-2.5-5
    ceiling of ``values``' largest: while ``fresh`` (no wear shown yet) to
    it, after that only ever up, so an animation's colours keep their
    meaning.  Returns whether the norm is fitted to some wear now."""
    largest = float(np.max(values, initial=0.0))
    if largest > 0 and (fresh or largest > norm.vmax):
        top = _nice_ceil(largest)
        norm.vmin, norm.vmax = top / 10.0 ** WEAR_DECADES, top
    return not fresh or largest > 0


def _add_wear(fig, ax, frame, kind, view):
    """The boundary coloured by its wear ``kind`` (a LineCollection under the
    wall line), its colour bar, and what :func:`_draw_collisions` updates."""
    from matplotlib.collections import LineCollection
    from matplotlib.colors import LogNorm
    # Segments without any wear are masked on the log scale: light grey.
    cmap = matplotlib.colormaps["plasma"].with_extremes(bad="0.8")
    art = LineCollection(frame["segments"], cmap=cmap, norm=LogNorm(1e-4, 1.0),
                         linewidths=WEAR_WIDTH, capstyle="round", zorder=3)
    art.set_array(positive(np.zeros(len(frame["segments"]))))
    ax.add_collection(art)
    fig.colorbar(art, ax=ax, label=wear_label(kind), extend="min", shrink=0.85)
    view.update(wear_kind=kind, wear_art=art, wear_fitted=False)


def _spectrum_axes(ax, title=""):
    """Log-log axes of collisions per second above an impact energy (J/m)."""
    ax.set(xscale="log", yscale="log", xlabel="impact energy E = ½ m* u_n² (J/m)",
           ylabel="collisions per second with impact energy ≥ E (1/s)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3, which="both")


def _add_spectrum(ax, view):
    """The spectrum panel beside the frame: grain-grain and grain-wall lines."""
    _spectrum_axes(ax)
    lines = [ax.plot([], [], style, color=colour, marker=".", label=label, gid=gid)[0]
             for style, colour, label, gid in (("-", "C0", "grain-grain", "grain-grain"),
                                               ("--", "C3", "grain-wall", "grain-wall"))]
    ax.legend(loc="upper right", fontsize=8)
    view.update(spectrum_lines=lines, spectrum_ax=ax)


def spectrum_xlim(rates, edges=mill.SPECTRUM_EDGES):
    """x limits (J/m) that show where rates (r, len(edges)) change: from two
    edges below the first edge that some event falls short of (below it
    every event passes and the curve is flat, down to 1e-12 J/m) to the
    edge after the last that any event reaches; None when no rate is above 0."""
    rates = np.nan_to_num(np.asarray(rates, dtype=float).reshape(-1, len(edges)))
    rows = rates[rates[:, 0] > 0]
    if not len(rows):
        return None
    first = min(int(np.argmax(row < row[0])) if (row < row[0]).any() else len(edges) - 1
                for row in rows)
    last = max(int(np.flatnonzero(row > 0)[-1]) for row in rows)
    return edges[max(first - 2, 0)], edges[min(last + 1, len(edges) - 1)]


def _draw_collisions(view, frame):
    """Update the wear and the spectrum to the frames up to ``frame``."""
    records = view["history"].upto(frame)
    art = view["wear_art"]
    wear = cumulative_wear(records, view["wear_kind"])
    art.set_segments(frame["segments"])
    art.set_array(positive(wear))
    view["wear_fitted"] = _fit_wear_norm(art.norm, wear, not view["wear_fitted"])
    rates = rate_above(records)
    for line, rate in zip(view["spectrum_lines"], rates):
        line.set_data(mill.SPECTRUM_EDGES, positive(rate))
    ax = view["spectrum_ax"]
    xlim = spectrum_xlim(rates)
    if xlim is not None:
        ax.set_xlim(*xlim)
        ax.relim()
        ax.autoscale_view(scalex=False)
    ax.set_title(f"closed from t = {records[0]['time']:.3f} to {frame['time']:.3f} s",
                 fontsize=9)
    return [art, *view["spectrum_lines"], ax.title]


def make_series_figure(series, meta):
    """Figure of kinetic energy (J/m), contact count, motor torque (N m/m)
    with the power draw omega * torque (W/m) on its right axis, and the
    angles of repose (deg) against time (s) of ``series`` (from
    :func:`time_series`) of the run of ``meta``; returns the figure and
    ``update(series)``, which redraws the curves with new data.

    A heated run (meta's ``thermal``) has two more time panels below
    those: the bed's temperature (K, its heat-capacity weighted mean, gid
    "bed_temperature") with a band of plus and minus the spread of its
    grains' temperatures (gid "temperature_spread") and each heated wall's
    temperature dashed (gid "wall_temperature"), and the wall-to-bed heat
    transfer coefficient h (W/(m^2 K), gid "heat_transfer_coefficient"),
    its NaN frames (no heated wall touched) left out; a run without heat
    has neither.

    A run of two species (``species_count``) has a last panel, below, of
    its mixing index and segregation index against the mill's turns
    (``turns``; time with omega 0), the dashed line at mill.MIXED_INDEX
    where the charge counts as mixed; a run of one species has none."""
    import matplotlib.pyplot as plt

    mixing = species_count(meta) > 1
    heat = bool(meta.get("thermal", False))
    count = 4 + 2 * heat
    fig = plt.figure(figsize=(7.0, 8.0 + 3.6 * heat + 2.0 * mixing), layout="constrained")
    axes = fig.subplots(count + mixing, 1,
                        height_ratios=[1] * count + [1.3] if mixing else None)
    ax1, ax2, ax3, ax4 = axes[:4]
    time_axes = axes[:count]
    for ax in time_axes[:-1]:         # the time axes: one x, labelled at the bottom one
        ax.sharex(time_axes[-1])
        ax.tick_params(labelbottom=False)
    total, = ax1.plot([], [], "-", label="kinetic, total")
    trans, = ax1.plot([], [], "--", label="translational")
    rot, = ax1.plot([], [], ":", label="rotational")
    ax1.set_ylabel("energy (J/m)")
    ax1.legend(loc="best", fontsize=8)
    ax1.grid(alpha=0.3)
    contacts, = ax2.plot([], [], "-", color="C3")
    ax2.set_ylabel("contacts")
    torque, = ax3.plot([], [], "-", color="C4")
    ax3.set_ylabel("motor torque (N m/m)")
    omega = meta["omega"]
    if omega != 0.0:   # the power is omega times the torque: one curve, two scales
        ax3.secondary_yaxis("right", functions=(lambda t: omega * t, lambda p: p / omega)) \
            .set_ylabel("power (W/m)")
    com, = ax4.plot([], [], "-", label="from the centre of mass")
    surface, = ax4.plot([], [], ".", ms=3, label="of the free surface")
    ax4.set_ylabel("angle of repose (°)")
    ax4.legend(loc="best", fontsize=8)
    time_axes[-1].set_xlabel("time (s)")
    if meta["format_version"] == 1:
        for ax in (ax3, ax4):
            ax.text(0.5, 0.5, "not recorded (result format version 1)", ha="center",
                    va="center", transform=ax.transAxes, color="0.4")
    for ax in (ax2, ax3, ax4):
        ax.grid(alpha=0.3)
    if heat:
        heat_view = _add_heat_panels(axes[4], axes[5], meta)
    if mixing:
        ax5 = axes[count]
        xlabel = turns(0.0, meta["omega"])[1]
        index, = ax5.plot([], [], "-", color="C0", label="mixing index M (Lacey)", gid="mixing")
        segregation, = ax5.plot([], [], "-", color="C1",
                                label="segregation index (> 0: species 0 nearer the core)",
                                gid="segregation")
        ax5.axhline(mill.MIXED_INDEX, color="C0", ls="--", lw=1,
                    label=f"mixed, M = {mill.MIXED_INDEX:g}", gid="mixed")
        ax5.axhline(0.0, color="0.5", lw=0.8, zorder=0)
        ax5.set(xlabel=xlabel, ylabel="mixing, segregation (–)")
        ax5.set_title(f"{species_label(meta, 0)};  {species_label(meta, 1)}; "
                      f"started {meta['layout']}", fontsize=7)
        ax5.legend(loc="best", fontsize=8)
        ax5.grid(alpha=0.3)

    def update(s):
        t, ke, re_ = s["time"], s["kinetic_energy"], s["rotational_energy"]
        total.set_data(t, ke + re_)
        trans.set_data(t, ke)
        rot.set_data(t, re_)
        contacts.set_data(t, s["n_contacts"])
        torque.set_data(t, s["motor_torque"])
        com.set_data(t, s["angle_com"])
        surface.set_data(t, s["angle_surface"])
        if mixing:
            x = turns(t, meta["omega"])[0]
            index.set_data(x, s["mixing_index"])
            segregation.set_data(x, s["segregation_index"])
        if heat:
            _draw_heat_panels(heat_view, s)
        for ax in axes:
            ax.relim()
            if heat and ax is heat_view["temperature_ax"]:
                # relim leaves collections out: the band's edges by hand.
                _include_band(ax, s)
            ax.autoscale_view()
        fig.canvas.draw_idle()

    update(series)
    return fig, update


def _add_heat_panels(tax, hax, meta):
    """The heated run's panels of :func:`make_series_figure`: bed
    temperature (K) with its spread's band and the walls' temperatures on
    ``tax``, h (W/(m^2 K)) on ``hax``.  Returns what
    :func:`_draw_heat_panels` updates."""
    from matplotlib.patches import Patch
    bed, = tax.plot([], [], "-", color="C3", label="bed (heat-capacity weighted mean)",
                    gid="bed_temperature")
    for k, wall in enumerate(wall_temperatures(meta)):
        tax.axhline(wall, color="C3", ls="--", lw=1, gid="wall_temperature",
                    label=f"heated wall, {wall:.4g} K" if k < 3 else None)
    tax.axhline(float(meta["initial_temperature"]), color="0.5", lw=0.8, ls=":",
                label=f"start, {float(meta['initial_temperature']):.4g} K",
                gid="initial_temperature")
    tax.set_ylabel("temperature (K)")
    # The band in the legend, after the bed: its polygon is remade by each redraw.
    handles = tax.get_legend_handles_labels()[0]
    handles.insert(1, Patch(color="C3", alpha=0.25,
                            label="bed ± spread (std of the grains' temperatures)"))
    tax.legend(handles=handles, loc="best", fontsize=8)
    tax.grid(alpha=0.3)
    h, = hax.plot([], [], "-", marker=".", ms=4, color="C1", gid="heat_transfer_coefficient")
    hax.set_ylabel("wall-to-bed h (W/(m² K))")
    hax.grid(alpha=0.3)
    dry = hax.text(0.5, 0.5, "no heated wall touched yet", ha="center", va="center",
                   transform=hax.transAxes, color="0.4")
    return dict(temperature_ax=tax, bed=bed, band=None, h=h, dry=dry)


def _draw_heat_panels(view, s):
    """Redraw the heat panels of :func:`_add_heat_panels` with the series ``s``."""
    t, bed, spread = s["time"], s["bed_temperature"], s["temperature_spread"]
    view["bed"].set_data(t, bed)
    if view["band"] is not None:     # a band's polygon cannot be given new data: a new one
        view["band"].remove()
    view["band"] = view["temperature_ax"].fill_between(
        t, bed - spread, bed + spread, color="C3", alpha=0.25, lw=0, gid="temperature_spread")
    wet = np.isfinite(s["heat_transfer_coefficient"])
    view["h"].set_data(t[wet], s["heat_transfer_coefficient"][wet])
    view["dry"].set_visible(not wet.any())


def _include_band(ax, s):
    """Widen ``ax``'s data limits to the band mean ± spread of series ``s``."""
    edges = np.concatenate([s["bed_temperature"] - s["temperature_spread"],
                            s["bed_temperature"] + s["temperature_spread"]])
    t = np.concatenate([s["time"], s["time"]])
    ok = np.isfinite(edges) & np.isfinite(t)
    if ok.any():
        ax.update_datalim(np.column_stack([t[ok], edges[ok]]))


# ------------------------------------------------------------ sweep figure ---

REGIME_MARKERS = {"at rest": "x", "slipping": "v", "slumping": "s", "rolling": "o",
                  "cascading": "D", "cataracting": "^", "centrifuging": "*"}
# How faint the starts behind a scene's mean are: visible as a spread, but
# never mistaken for the points the error bars belong to.
START_ALPHA, START_SIZE = 0.35, 3.5


def regime_of(text):
    """The regime named by sweep.csv's ``regime`` cell: a row of means
    across starts that disagree reads "cascading (5/8)", its most common
    regime and that one's count, which is not a key of REGIME_MARKERS."""
    return str(text).split(" (")[0]


def hogg_fuerstenau_torque(table):
    """Hogg & Fuerstenau's (1972) torque of each row of a sweep table, N m/m:
    M g r_com sin(angle_com), M the charge's mass per metre, r_com the
    distance of its centre of mass from the axis and angle_com its angle of
    repose, from the row's own time averages (on a row of means across
    starts, from the means over its starts)."""
    r_com = np.hypot(table["com_x_mean"], table["com_y_mean"])
    return (table["mass"] * table["gravity"] * r_com
            * np.sin(np.radians(table["angle_com_mean"])))


def sweep_points(table):
    """Which rows of a sweep table the figure draws as its points, and
    which faintly behind them.

    Parameters
    ----------
    table : dict of numpy.ndarray
        ``mill.read_sweep``'s table.

    Returns
    -------
    points : numpy.ndarray of int
        The rows drawn with error bars and joined by lines: each scene's
        row of means across starts (start -1), and every row of a scene
        without one (a sweep without --repeats: each run).
    starts : numpy.ndarray of int
        The starts of the scenes that have a row of means, drawn faintly
        behind it (empty without --repeats).
    """
    means = table["start"] == -1
    averaged = np.isin(table["scene"], table["scene"][means])
    return np.flatnonzero(means | ~averaged), np.flatnonzero(averaged & ~means)


def _starts_text(counts):
    """"8" of scenes of 8 starts each, "6–8" of scenes of 6 to 8."""
    low, high = int(np.min(counts)), int(np.max(counts))
    return f"{low}" if low == high else f"{low}–{high}"


def sweep_count(table):
    """What a sweep table holds, for a title: "3 runs" without --repeats,
    "7 scenes × 8 starts" with (scenes of unequal starts: "× 6–8")."""
    points, starts = sweep_points(table)
    if not len(starts):
        return f"{len(points)} run{'s' * (len(points) != 1)}"
    scenes = len(np.unique(table["scene"]))
    return (f"{scenes} scene{'s' * (scenes != 1)} × "
            f"{_starts_text(table['starts'][table['start'] == -1])} starts")


def error_bar_meaning(table, points):
    """The legend's words for the error bars of the rows ``points``: a run's
    own block-average standard error without --repeats ("measured ± s.e."),
    the standard error across the starts on a row of means."""
    means = table["start"][points] == -1
    if not means.any():
        return "measured ± s.e."
    text = (f"mean of {_starts_text(table['starts'][points][means])} starts "
            f"± s.e. across starts")
    if not means.all():      # a scene of one start beside them: its own block error
        text += "; a lone run ± its block s.e."
    return text


def sweep_has_species(table):
    """Whether the runs of a sweep table have two species: a finite
    segregation_index_mean on some row (NaN on every row of a sweep of one
    species, and absent from a table older than format version 3)."""
    values = table.get("segregation_index_mean")
    return values is not None and bool(np.isfinite(np.asarray(values, dtype=float)).any())


def sweep_has_heat(table):
    """Whether the runs of a sweep table were heated: a finite
    heat_transfer_coefficient_mean on some row (absent from an older table)."""
    values = table.get("heat_transfer_coefficient_mean")
    return values is not None and bool(np.isfinite(np.asarray(values, dtype=float)).any())


# The quantities a sweep figure can put on its x axis: sweep.csv's column and
# the axis' label.  "speed" is the default figure's (Froude number on the
# angle's panel).
SWEEP_AXES = {
    "speed": ("critical_speed", "speed, % of critical (100 √Fr)"),
    "froude": ("froude", "Froude number ω²R/g"),
    "rpm": ("rpm", "mill speed (rpm)"),
    "fill": ("fill", "fill (fraction of the area, –)"),
    "mu": ("mu", "friction coefficient μ (–)"),
    "rolling_friction": ("rolling_friction", "rolling friction μ_r (–)"),
    "restitution": ("restitution", "restitution e at 1 m/s (–)"),
    "kn": ("kn", "Hertz stiffness kn (N/m^1.5 per m)"),
    "density": ("density", "grain density (kg/m³)"),
}


def _varies(table, column):
    values = np.asarray(table.get(column, []), dtype=float)
    return len(np.unique(values[np.isfinite(values)])) > 1


def sweep_axis(table, x=None):
    """The x axis of a sweep figure: ``x`` (a key of SWEEP_AXES), or the
    first quantity that varies between the runs: the law's mu, rolling
    friction, restitution, kn and density (a sweep over the law, one line per
    speed), then the speed, then the fill (the speed when none does)."""
    if x is not None:
        return x
    return next((name for name in ("mu", "rolling_friction", "restitution", "kn", "density",
                                   "speed", "fill")
                 if _varies(table, SWEEP_AXES[name][0])), "speed")


def sweep_groups(table, axis):
    """The lines of a sweep figure, one colour each: (values (rows,), label
    of a value).  Against the speed, one per fill (as always), or per value
    of the law quantity that varies; against another quantity, one per
    value of the first other quantity that varies (the speed, the fill, the
    law's), or one line."""
    fill = np.nan_to_num(np.asarray(table["fill"], dtype=float), nan=-1.0)
    names = {"froude": "Fr", "fill": "fill", "mu": "μ", "rolling_friction": "μ_r",
             "restitution": "e", "kn": "kn", "density": "density"}
    speed = axis in ("speed", "froude", "rpm")
    other = next((column for column in names
                  if column not in (SWEEP_AXES[axis][0], "froude" if speed else "")
                  and _varies(table, column)), None)
    if speed and other in (None, "fill"):
        return fill, lambda v: f"fill {v:g}" if v >= 0 else "fill from --grains"
    if other is None:
        return np.zeros(len(fill)), lambda v: ""
    return (np.nan_to_num(np.asarray(table[other], dtype=float), nan=-1.0),
            lambda v: f"{names[other]} {v:.3g}")


def make_sweep_figure(table, title, x=None):
    """One figure of a sweep table (``mill.read_sweep``): power draw against
    the fraction of the critical speed, angle of repose against Froude
    number, and the motor torque beside Hogg & Fuerstenau's; one point per
    run, its marker its regime, one colour per fill, the error bar the
    run's block-average standard error.  With --repeats, one point per
    scene, its row of means across starts with their standard error
    across starts, the lines joining those only, and each start a small
    faint marker behind it (``sweep_points``), so that the spread shows.

    A sweep of two-species runs (``sweep_has_species``) has a second row:
    the segregation index and the mixing index (the dashed line at
    mill.MIXED_INDEX, mixed) against the fraction of the critical speed,
    their points and error bars drawn as the power's; ``fig.axes`` is then
    power, angle, torque, segregation, mixing.  A sweep of heated runs
    (``sweep_has_heat``) has in that row the wall-to-bed coefficient h,
    beside what bounds it (``_heat_sweep_panel``), last in ``fig.axes``.

    ``x`` (``sweep_axis``: by default the quantity that varies) puts another
    swept quantity on every panel's x axis, such as the friction coefficient
    of a sweep over --mu, one line per speed (``sweep_groups``)."""
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    species, heat = sweep_has_species(table), sweep_has_heat(table)
    if species or heat:
        fig = plt.figure(figsize=(13.0, 8.6), layout="constrained")
        grid = fig.add_gridspec(2, 6)
        ax1, ax2, ax3 = (fig.add_subplot(grid[0, 2 * k:2 * k + 2]) for k in range(3))
        count = 2 * species + heat
        spans = {1: [(1, 5)], 2: [(0, 3), (3, 6)], 3: [(0, 2), (2, 4), (4, 6)]}[count]
        below = [fig.add_subplot(grid[1, a:b]) for a, b in spans]
        ax4, ax5 = below[:2] if species else (None, None)
        ax6 = below[-1] if heat else None
    else:
        fig, (ax1, ax2, ax3) = plt.subplots(1, 3, figsize=(13.0, 4.3), layout="constrained")
    fig.suptitle(title, fontsize=10)
    t = table
    points, starts = sweep_points(t)
    axis = sweep_axis(t, x)
    column, x_label = SWEEP_AXES[axis]
    speed, froude = np.asarray(t[column], dtype=float), t["froude"]
    if axis != "speed":    # every panel against the one quantity
        froude = speed
    # Each panel: axes, x, measured mean and error, the open markers beside (dashed: a model).
    panels = [(ax1, speed, t["power_mean"], t["power_se"], None, ""),
              (ax2, froude, t["angle_com_mean"], t["angle_com_se"], t["angle_surface_mean"], ""),
              (ax3, speed, t["motor_torque_mean"], t["motor_torque_se"],
               hogg_fuerstenau_torque(t), "--")]
    if species:
        panels += [(ax4, speed, t["segregation_index_mean"], t["segregation_index_se"],
                    None, ""),
                   (ax5, speed, t["mixing_index_mean"], t["mixing_index_se"], None, "")]
    if heat:  # (h beside penetration theory's h_pen, dashed, for each run's bed)
        panels.append((ax6, speed, t["heat_transfer_coefficient_mean"],
                       t["heat_transfer_coefficient_se"], t["penetration_coefficient_mean"],
                       "--"))
    group, group_label = sweep_groups(t, axis)
    for colour, value in enumerate(np.unique(group[points])):
        runs = points[group[points] == value]
        runs, c = runs[np.argsort(speed[runs], kind="stable")], f"C{colour}"
        behind = starts[group[starts] == value]
        label = group_label(value)
        for ax, x, y, error, beside, style in panels:
            ax.plot(x[runs], y[runs], "-", color=c, lw=1, label=label)
            if style:
                ax.plot(x[runs], beside[runs], style, color=c, lw=1)
            for i in behind:
                ax.plot(x[i], y[i], REGIME_MARKERS.get(regime_of(t["regime"][i]), "P"),
                        color=c, ms=START_SIZE, alpha=START_ALPHA, mew=0, zorder=1,
                        gid="start")
            for i in runs:
                m = REGIME_MARKERS.get(regime_of(t["regime"][i]), "P")
                ax.errorbar(x[i], y[i], error[i], fmt=m, color=c)
                if beside is not None:
                    ax.plot(x[i], beside[i], m, color=c, mfc="none")
    if axis == "speed":
        ax1.axvspan(65, 80, color="0.92", zorder=0, label="ball mills, 65–80 %")
        ax1.axvline(100, color="0.5", ls=":", lw=1)
    ax1.set(xlabel=x_label, ylabel="power draw (W/m)")
    if froude.min() > 0 and froude.max() > 10 * froude.min():
        ax2.set_xscale("log")
    ax2.set(xlabel=SWEEP_AXES["froude"][1] if axis == "speed" else x_label,
            ylabel="dynamic angle of repose (°)")
    ax3.set(xlabel=x_label, ylabel="motor torque (N m/m)")
    meaning = error_bar_meaning(t, points)
    # Without --repeats the legends stay as they were; with, they say what
    # the error bars are and which markers are single starts.
    start_handles = [Line2D([], [], color="k", marker="o", ls="none", ms=START_SIZE,
                            alpha=START_ALPHA, mew=0, label="one start")] if len(starts) else []
    mean_handles = [Line2D([], [], color="k", marker="o", label=meaning)] if len(starts) else []
    drawn_regimes = {regime_of(cell) for cell in t["regime"]}
    regimes = [r for r in REGIME_MARKERS if r in drawn_regimes]
    ax1.legend(handles=ax1.get_legend_handles_labels()[0] + mean_handles + start_handles + [
        Line2D([], [], color="k", marker=REGIME_MARKERS[r], ls="none", label=r)
        for r in regimes], fontsize=7, loc="best")
    ax2.legend(handles=[Line2D([], [], color="k", marker="o", label="from the centre of mass"),
                        Line2D([], [], color="k", marker="o", mfc="none", ls="none",
                               label="of the free surface")] + start_handles, fontsize=7)
    ax3.legend(handles=[Line2D([], [], color="k", marker="o",
                               label=meaning),
                        Line2D([], [], color="k", marker="o", mfc="none", ls="--",
                               label="Hogg & Fuerstenau: M g r_com sin θ_com")]
               + start_handles, fontsize=7)
    if species:
        ax4.axhline(0.0, color="0.5", lw=0.8, zorder=0)
        ax4.set(xlabel=x_label, ylabel="radial segregation index (–)",
                title="> 0: species 0 nearer the core of the bed")
        ax5.axhline(mill.MIXED_INDEX, color="0.4", ls="--", lw=1, gid="mixed")
        ax5.set(xlabel=x_label, ylabel="mixing index M (Lacey, –)",
                title="0 segregated, 1 random")
        for ax in (ax4, ax5):
            ax.title.set_fontsize(8)
        bars = [Line2D([], [], color="k", marker="o", label=meaning)]
        ax4.legend(handles=bars + start_handles, fontsize=7, loc="best")
        ax5.legend(handles=bars + start_handles + [
            Line2D([], [], color="0.4", ls="--", label=f"mixed, M = {mill.MIXED_INDEX:g}")],
            fontsize=7, loc="best")
    if heat:
        _heat_sweep_panel(ax6, t, speed, points, group, x_label, meaning, start_handles)
    for ax in fig.axes:
        ax.grid(alpha=0.3)
    return fig


def _heat_sweep_panel(ax, t, speed, points, group, x_label, meaning, start_handles):
    """The heated sweep's panel: h (drawn with the others), the wall
    contacts' limit h_ws dotted, penetration theory's h_pen dashed (both
    mill.bed_heat_transfer's, for each run's own bed), on a log scale."""
    from matplotlib.lines import Line2D
    h_ws = np.asarray(t["wall_contact_coefficient_mean"], dtype=float)
    for colour, value in enumerate(np.unique(group[points])):
        runs = points[group[points] == value]
        runs = runs[np.argsort(speed[runs], kind="stable")]
        ax.plot(speed[runs], h_ws[runs], ":", marker="x", color=f"C{colour}", lw=1,
                gid="wall_contact_coefficient")
    values = np.concatenate([np.asarray(t[key], dtype=float)[points] for key in (
        "heat_transfer_coefficient_mean", "penetration_coefficient_mean")])
    if np.isfinite(values).any() and np.nanmin(values) > 0:
        ax.set_yscale("log")
    ax.set(xlabel=x_label, ylabel="wall-to-bed coefficient (W/(m² K))",
           title="h = q / (L_wet (T_w − T_bed)); what bounds it")
    ax.title.set_fontsize(8)
    ax.legend(handles=[Line2D([], [], color="k", marker="o", label=f"h, {meaning}"),
                       Line2D([], [], color="k", marker="x", ls=":",
                              label="h_ws: the wall contacts' Σ G / L_wet"),
                       Line2D([], [], color="k", marker="o", mfc="none", ls="--",
                              label="h_pen = 2 e / √(π t_c), penetration theory")]
              + start_handles, fontsize=7, loc="best")


def sweep_runs(table):
    """The rows of a sweep table that are runs with a folder of their own
    (``run`` names it): all but --repeats' rows of means across starts."""
    return np.flatnonzero(np.asarray(table["start"]) != -1)


def sweep_spectra(folder, table):
    """Each run's impact-energy spectrum from its summary.npz: rows (r,) of
    the table (``sweep_runs``) and their collision_rate_above[:, 0] (r, 2,
    len(mill.SPECTRUM_EDGES)), collisions per second, grain-grain and
    grain-wall, with an impact energy at least each edge (J/m).  Raises
    ResultError naming the runs that have none."""
    rows, rates, missing = sweep_runs(table), [], []
    for i in rows:
        run = table["run"][i]
        summary = mill.read_summary(Path(folder) / run)
        if summary is None:
            missing.append(f"{run} (no summary.npz: unfinished)")
        elif "collision_rate_above" not in summary:
            missing.append(f"{run} (recorded without --collisions)")
        else:
            rates.append(summary["collision_rate_above"][:, 0])
    if missing:
        raise mill.ResultError(f"--spectra needs each run's collision spectrum, and "
                               f"{folder} has {len(missing)} run{'s' * (len(missing) != 1)} "
                               f"without: {', '.join(missing)}; run the sweep with millRun.py "
                               f"--collisions (and let it finish, or --resume it)")
    return rows, np.array(rates).reshape(len(rows), 2, len(mill.SPECTRUM_EDGES))


def speed_label(table, i):
    """Row ``i``'s speed for a legend: "Fr 0.4 (63 % critical, 60 rpm)"."""
    return (f"Fr {table['froude'][i]:.3g} ({table['critical_speed'][i]:.3g} % critical, "
            f"{table['rpm'][i]:.3g} rpm)")


SPECTRUM_MARKERS = ("o", "s", "^", "D", "v", "P", "X")


def make_spectra_figure(folder, table, title):
    """One log-log panel of the sweep's collision energy spectra: each run's
    collisions per second with an impact energy at least E (its
    summary.npz, over its measurement window) against E (J/m, the edges
    mill.SPECTRUM_EDGES), solid grain-grain, dashed grain-wall, one colour
    per speed (Froude number), zero rates left out.  Where another quantity
    varies too (``sweep_groups``: the fill, the law's), its values have a
    marker each; the starts of --repeats share their scene's colour."""
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    rows, rates = sweep_spectra(folder, table)
    froude = np.asarray(table["froude"], dtype=float)
    speeds = np.unique(froude[rows])
    group, group_label = sweep_groups(table, "speed")
    groups = np.unique(group[rows])
    fig, ax = plt.subplots(figsize=(8.0, 6.0), layout="constrained")
    fig.suptitle(title, fontsize=10)
    _spectrum_axes(ax, "each run's measurement window (its summary.npz)")
    colour_of = {value: plt.get_cmap("viridis")(k / max(len(speeds) - 1, 1) * 0.9)
                 for k, value in enumerate(speeds)}
    for i, rate in zip(rows, rates):
        marker = SPECTRUM_MARKERS[int(np.searchsorted(groups, group[i])) % len(SPECTRUM_MARKERS)]
        for row, style in ((0, "-"), (1, "--")):
            ax.plot(mill.SPECTRUM_EDGES, positive(rate[row]), style, color=colour_of[froude[i]],
                    marker=marker if len(groups) > 1 else ".", ms=3, lw=1.2,
                    gid=f"{table['run'][i]}:{('grain-grain', 'grain-wall')[row]}")
    # The legend: the speeds slowest first, then what the styles and markers mean.
    handles = [Line2D([], [], color=colour_of[value],
                      label=speed_label(table, rows[np.argmax(froude[rows] == value)]))
               for value in speeds]
    handles += [Line2D([], [], color="k", ls="-", label="grain-grain"),
                Line2D([], [], color="k", ls="--", label="grain-wall")]
    if len(groups) > 1:
        handles += [Line2D([], [], color="k", ls="none", ms=5, label=group_label(value),
                           marker=SPECTRUM_MARKERS[k % len(SPECTRUM_MARKERS)])
                    for k, value in enumerate(groups)]
    ax.legend(handles=handles, fontsize=8, loc="best")
    xlim = spectrum_xlim(rates)
    if xlim is not None:
        ax.set_xlim(*xlim)
    return fig


def show_sweep(args):
    """Draw the sweep folder ``args.folder`` (show it, or write --png)."""
    if args.save or args.frame is not None:
        raise mill.ResultError(f"{args.folder} is a sweep (it holds sweep.csv), drawn as one "
                               f"figure: use --png FILE, or no option to show it")
    if args.wear:
        raise mill.ResultError(f"--wear draws one run's frames, and {args.folder} is a sweep "
                               f"(it holds sweep.csv): give one of its run folders, or use "
                               f"--spectra for the runs' collision spectra")
    table = mill.read_sweep(args.folder)
    if not len(table["run"]):
        raise mill.ResultError(f"{args.folder}/sweep.csv holds no runs")
    if not args.png:
        _check_display()
    count = sweep_count(table)
    title = f"{args.folder}: {count}, {table['grains'].max()} grains at most"
    fig = (make_spectra_figure(args.folder, table, title) if args.spectra
           else make_sweep_figure(table, title, args.x))
    if args.png:
        _save_figure(fig, args.png, args.dpi)
        print(f"{PROG}: wrote {args.png} ({count})", file=sys.stderr)
        return 0
    import matplotlib.pyplot as plt
    plt.show()
    return 0


# ------------------------------------------------------------- command line ---

def _number(kind, low, strict, what):
    def parse(text):
        value = kind(text)
        if not (value > low if strict else value >= low):
            raise argparse.ArgumentTypeError(f"must be {what}")
        return value
    return parse


def build_parser():
    """The argparse parser of the command line."""
    parser = argparse.ArgumentParser(
        prog="millAnimate.py",
        description="Replay a millRun.py result folder as an animation: grains as circles "
                    "at their true radius coloured by speed, spin, species or temperature, "
                    "the walls turning with the mill, optionally the stress field under "
                    "them.",
        epilog="Playback follows a run that is still writing: after the newest frame it "
               "re-scans the folder every 0.5 s, and when no new frame has come for "
               "--wait seconds it stops on the last frame (the window stays open), or "
               "with --loop starts again. --save takes the frames present (--wait 0) "
               "unless --wait is given. Unreadable frame files are skipped with a "
               "warning. Space pauses/resumes. Errors exit with status 2.")
    parser.add_argument("folder", nargs="?", default="result",
                        help="result folder written by millRun.py, or a sweep folder "
                             "(one with sweep.csv), drawn as one figure (default: "
                             "%(default)s)")
    parser.add_argument("--color", choices=("speed", "spin", "species", "temperature"),
                        default="speed",
                        help="colour grains by speed |v|, spin w, species (a run of "
                             "millRun.py --species: species 0 blue, 1 orange, a legend "
                             "naming each by its radii, density and fraction; a folder of "
                             "one species, older or run without --species, draws every "
                             "grain blue with a warning), or temperature (K; a run of "
                             "millRun.py --wall-temperature: the scale from the initial "
                             "temperature to the hottest wall's, the heated walls red) "
                             "(default: %(default)s)")
    parser.add_argument("--stress", choices=("pressure", "shear"),
                        help="draw this stress field on the stress grid, under the grains")
    parser.add_argument("--vmax", type=_number(float, 0, True, "more than 0"),
                        help="top of the grain colour scale (default: wall speed for "
                             "speed, the hottest wall's temperature for temperature (K), "
                             "else grows with the data; unused with --color species)")
    parser.add_argument("--smax", type=_number(float, 0, True, "more than 0"),
                        help="top of the stress colour scale, Pa (default: grows with "
                             "the data)")
    out = parser.add_mutually_exclusive_group()
    out.add_argument("--save", metavar="FILE",
                     help="write the animation to FILE.gif (Pillow) or FILE.mp4 (needs "
                          "ffmpeg) instead of showing it; a GIF keeps all frames in "
                          "memory, so use --every for long runs")
    out.add_argument("--png", metavar="FILE",
                     help="render one frame (see --frame) to FILE.png and exit")
    parser.add_argument("--frame", type=int, metavar="K",
                        help="with --png: K-th frame file in frame order (0 = first, "
                             "-1 = last; default: the last readable frame)")
    parser.add_argument("--fps", type=_number(float, 0, True, "more than 0"), default=10.0,
                        help="frames per second of playback or of the saved file "
                             "(default: %(default)s)")
    parser.add_argument("--every", type=_number(int, 1, False, "1 or more"), default=1,
                        metavar="K", help="use every K-th frame (default: %(default)s)")
    parser.add_argument("--wait", type=_number(float, 0, False, "0 or more (inf allowed)"),
                        metavar="SECONDS",
                        help="after the newest frame, wait this long for new frames "
                             "before stopping (default: 5 when showing, 0 with --save; "
                             "'inf' follows for ever)")
    parser.add_argument("--loop", action="store_true",
                        help="when showing, start again from the first frame instead "
                             "of stopping")
    parser.add_argument("--plot", action="store_true",
                        help="also show kinetic energy, contact count, motor torque and "
                             "power, and the angles of repose against time, for a heated "
                             "run the bed's temperature (band: ± its spread; dashed: the "
                             "wall's) and the wall-to-bed h against time, and for a run "
                             "of two species its mixing index (dashed: mixed, M = "
                             f"{mill.MIXED_INDEX:g}) and segregation index against the "
                             "mill's turns; with --save or --png, write it as "
                             "<stem>_plot.png next to FILE")
    parser.add_argument("--x", choices=tuple(SWEEP_AXES), default=None,
                        help="for a sweep folder: the quantity on the figure's x axis "
                             "(default: the one that varies between its runs: the speed, "
                             "else the fill, mu, restitution, kn or density)")
    parser.add_argument("--wear", choices=tuple(WEAR_CHOICES),
                        help="colour the boundary by its wear summed from frame 0 up to the "
                             "frame shown, log scale: impacts (count), normal energy, shear "
                             "work or Archard's sum fn |u_t| dt (J/m), and beside the frame "
                             "the collisions per second above each impact energy, "
                             "grain-grain and grain-wall (a run of millRun.py --collisions)")
    parser.add_argument("--spectra", action="store_true",
                        help="for a sweep folder: instead of the sweep figure, each run's "
                             "collision energy spectrum from its summary.npz, one colour per "
                             "speed (a sweep of millRun.py --collisions)")
    parser.add_argument("--dpi", type=_number(float, 0, True, "more than 0"), default=100.0,
                        help="resolution of --save and --png output (default: %(default)s)")
    return parser


def make_updater(view, series=None, series_update=None):
    """The per-frame callback of the on-screen animation: ``update(frame)``
    draws a frame (``None``, waiting for new frames, leaves the picture) and
    with ``series_update`` appends frames later than ``series``'s last time
    to it and redraws the time-series figure."""
    def update(frame):
        if frame is None:
            return []
        if series_update is not None and (not len(series["time"]) or
                                          frame["time"] > series["time"][-1]):
            for key, value in zip(SERIES_KEYS, series_row(frame)):
                series[key] = np.append(series[key], value)
            series_update(series)
        return draw_frame(view, frame)

    return update


def _check_species(folder, meta):
    """Warn that ``--color species`` shows nothing of a folder of one species."""
    if species_count(meta) > 1:
        return
    why = ("a run of millRun.py without --species" if meta["format_version"] >= 3 else
           f"result format version {meta['format_version']}, from before --species")
    warn(f"{folder} has one species ({why}): --color species draws every grain in "
         f"species 0's colour")


def _check_display():
    """Raise ResultError if matplotlib cannot open a window."""
    backend = matplotlib.get_backend().lower()
    if backend in NON_INTERACTIVE:
        raise mill.ResultError(f"no interactive display (matplotlib backend '{backend}'); "
                               "use --save FILE.gif or --png FILE.png")


def _pick_frame(follower, index=None):
    """Frame ``paths[index]``, or with ``index`` None the last readable one."""
    paths = follower.paths
    if not paths:
        raise mill.ResultError(f"no frames (frame_*.npz) in {follower.folder}; "
                               "has millRun.py written any yet?")
    if index is not None:
        if not -len(paths) <= index < len(paths):
            raise mill.ResultError(f"--frame {index} is out of range: {follower.folder} "
                                   f"has {len(paths)} frames")
        frame = mill.read_frame(paths[index], follower.meta)
        frame["number"] = mill.frame_number(paths[index])
        return frame
    for path in reversed(paths):
        frame = follower.load(path)
        if frame is not None:
            return frame
    raise mill.ResultError(f"no readable frame in {follower.folder} "
                           f"({len(paths)} frame files, all corrupt)")


def _save_figure(fig, path, dpi):
    import matplotlib.pyplot as plt
    try:
        fig.savefig(path, dpi=dpi)
    except OSError as err:
        raise mill.ResultError(f"cannot write {path}: {err.strerror or err}") from None
    finally:
        plt.close(fig)


def _save_series(folder, meta, target, dpi):
    """Write the time-series figure as ``<stem of target>_plot.png``."""
    fig, _ = make_series_figure(time_series(mill.list_frames(folder), meta), meta)
    path = Path(target).with_name(Path(target).stem + "_plot.png")
    _save_figure(fig, path, dpi)
    print(f"{PROG}: wrote {path}", file=sys.stderr)


def _writer(path, fps):
    """The animation writer for the file name, or ResultError."""
    from matplotlib import animation
    ext = Path(path).suffix.lower()
    if ext == ".gif":
        return animation.PillowWriter(fps=fps)
    if ext == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise mill.ResultError("cannot write .mp4: ffmpeg is missing (not on PATH); "
                                   "install ffmpeg or save as .gif instead")
        return animation.FFMpegWriter(fps=fps)
    raise mill.ResultError(f"--save {path}: unknown file type '{ext}'; use .gif or .mp4")


def made_by(meta):
    """What made a result folder, as its meta.npz says (mill.PROVENANCE_KEYS):
    the command line, the engine and mill's version."""
    if meta["command"] == mill.UNRECORDED:
        return "what made it is unrecorded (written before mill kept it)"
    engine = ("the built-in engine" if meta["engine"] == "mill"
              else f"{meta['engine']}: {meta['engine_version']}")
    return f"made by {meta['command']} ({engine}; mill {meta['mill_version']})"


def run(args):
    """Carry out the parsed command line; raise ResultError on bad input."""
    headless = bool(args.save or args.png)
    if headless:
        matplotlib.use("Agg")
    if args.frame is not None and not args.png:
        raise mill.ResultError("--frame goes with --png")
    if args.png and Path(args.png).suffix.lower() != ".png":
        raise mill.ResultError(f"--png {args.png}: the file name must end in .png")
    if (Path(args.folder) / "sweep.csv").is_file():
        return show_sweep(args)
    if args.spectra:
        raise mill.ResultError(f"--spectra draws a sweep folder (one with sweep.csv), and "
                               f"{args.folder} is one run: use --wear KIND for its spectrum "
                               f"beside the frame")
    writer = _writer(args.save, args.fps) if args.save else None

    meta = mill.read_meta(args.folder)
    print(f"{PROG}: {args.folder}: {made_by(meta)}", file=sys.stderr)
    if args.color == "species":
        _check_species(args.folder, meta)
    elif args.color == "temperature":
        _check_heat(args.folder, meta, "--color temperature")
    history = None
    if args.wear:
        _check_collisions(args.folder, meta, f"--wear {args.wear}")
        history = CollisionHistory(args.folder, meta)
    wait = args.wait if args.wait is not None else (0.0 if headless else 5.0)
    follower = FrameFollower(args.folder, meta, every=args.every, wait=wait,
                             loop=args.loop and not headless)
    import matplotlib.pyplot as plt

    if args.png:
        frame = _pick_frame(follower, args.frame)
        fig, _ = make_figure(meta, frame, args.color, args.stress, args.vmax, args.smax,
                             wear=args.wear, history=history)
        _save_figure(fig, args.png, args.dpi)
        print(f"{PROG}: wrote {args.png} (t = {frame['time']:.3f} s)", file=sys.stderr)
        if args.plot:
            _save_series(args.folder, meta, args.png, args.dpi)
        return 0

    if not headless:
        _check_display()
        # A run that has just started may not have written a frame yet.
        deadline = time.monotonic() + wait
        while not follower.paths and time.monotonic() < deadline:
            time.sleep(follower.poll)
            follower.rescan()
    # The figure is built on the first readable frame.
    first = next((f for f in map(follower.load, follower.paths) if f is not None), None)
    if first is None:
        _pick_frame(follower)            # raises the message that fits
    fig, view = make_figure(meta, first, args.color, args.stress, args.vmax, args.smax,
                            wear=args.wear, history=history)

    if args.save:
        count = 0
        try:
            with writer.saving(fig, args.save, args.dpi):
                for frame in follower:
                    if frame is None:          # --wait: the run is still going
                        time.sleep(follower.poll)
                        continue
                    draw_frame(view, frame)
                    writer.grab_frame()
                    count += 1
        except KeyboardInterrupt:
            warn(f"interrupted; {args.save} holds the first {count} frames")
        except OSError as err:
            raise mill.ResultError(f"cannot write {args.save}: {err.strerror or err}") from None
        finally:
            plt.close(fig)
        print(f"{PROG}: wrote {args.save} ({count} frames)", file=sys.stderr)
        if args.plot:
            _save_series(args.folder, meta, args.save, args.dpi)
        return 0

    from matplotlib.animation import FuncAnimation
    series = series_update = None
    if args.plot:
        series = time_series(follower.paths, meta)
        sfig, series_update = make_series_figure(series, meta)
        sfig.canvas.manager.set_window_title("millAnimate: time series")
    update = make_updater(view, series, series_update)
    fig.canvas.manager.set_window_title(f"millAnimate: {args.folder}")
    frame_ms = 1000.0 / args.fps
    wait_ms = max(frame_ms, 1000.0 * follower.poll)

    def step(frame):
        # While waiting for new frames, tick (and redraw) only once per poll.
        timer = getattr(anim, "event_source", None)
        if timer is not None:
            timer.interval = wait_ms if frame is None else frame_ms
        return update(frame)

    anim = FuncAnimation(fig, step, frames=follower, interval=frame_ms,
                         repeat=False, cache_frame_data=False)
    paused = [False]

    def on_key(event):
        if event.key == " ":
            (anim.resume if paused[0] else anim.pause)()
            paused[0] = not paused[0]

    fig.canvas.mpl_connect("key_press_event", on_key)
    plt.show()  # (anim must stay referenced while the window is open)
    return 0


def main(argv=None):
    """Command line entry point: ``argv`` without the program name (default
    ``sys.argv[1:]``).  Returns 0; bad input prints ``millAnimate: error:
    ...`` on stderr and raises ``SystemExit(2)``."""
    args = build_parser().parse_args(argv)
    try:
        return run(args)
    except mill.ResultError as err:
        print(f"{PROG}: error: {err}", file=sys.stderr)
        raise SystemExit(2) from None
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())

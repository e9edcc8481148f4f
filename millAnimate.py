#!/usr/bin/env python
"""Replay a result folder written by ``millRun.py`` as a matplotlib animation.

Usage examples::

    python millAnimate.py result                     # play in a window
    python millAnimate.py result --color spin --stress pressure
    python millAnimate.py result --save mill.gif --every 2 --plot
    python millAnimate.py result --png mill.png --frame -1

Result folder, format version 1
-------------------------------
``meta.npz``
    ``format_version`` (1), ``segments`` (nseg, 2, 2) wall segments at t = 0,
    ``radius`` (n,), ``mass`` (n,), ``param`` (kn, gn, kt, gt, mu), ``dt``,
    ``omega`` (mill angular velocity, rad/s, counter-clockwise > 0),
    ``gravity`` (2,), ``grid`` (m, 2) stress grid points (m may be 0),
    ``stress_radius``, ``mesh`` (str), ``frame_interval`` (simulated s).
``frame_00000.npz``, ``frame_00001.npz``, ...
    ``time``, ``step``, ``x`` (n, 2), ``v`` (n, 2), ``w`` (n,),
    ``segments`` (nseg, 2, 2) at that time, ``n_contacts``, ``stress``
    (m, 2, 2), compression positive, ``kinetic_energy``,
    ``rotational_energy``, ``potential_energy``, ``elastic_energy``,
    ``dissipated_energy``, ``max_overlap``.  The writer saves each frame under
    a temporary name starting with a dot and renames it, so a
    ``frame_*.npz`` file is normally complete; one that cannot be read is
    skipped with a warning.

Only ``time``, ``x``, ``v`` and ``w`` are required in a frame: missing
``segments`` are taken from ``meta.npz`` turned by ``omega * time`` about the
origin (not turned if ``meta.npz`` holds ``rotate_boundary`` False), other
missing values show as blank or NaN.  Other keys are ignored.
"""

import argparse
import math
import os
import re
import sys
import time
import zipfile
from pathlib import Path

import matplotlib
import numpy as np

FORMAT_VERSION = 1
FRAME_RE = re.compile(r"^frame_(\d+)\.npz$")
ENERGY_KEYS = ("kinetic_energy", "rotational_energy", "potential_energy",
               "elastic_energy", "dissipated_energy", "max_overlap")
PROG = "millAnimate"


class ResultError(Exception):
    """A result folder or file that cannot be used; the message says why."""


def warn(message):
    """Print a warning line on stderr."""
    print(f"{PROG}: warning: {message}", file=sys.stderr)


# --------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------

def _array(data, key, shape, source, dtype=float):
    """Return ``data[key]`` as an array of ``shape`` (``-1`` = any length)."""
    a = np.asarray(data[key], dtype=dtype)
    ok = a.ndim == len(shape) and all(s in (-1, t) for s, t in zip(shape, a.shape))
    if not ok:
        want = "(" + ", ".join("n" if s == -1 else str(s) for s in shape) + ")"
        raise ResultError(f"{source}: {key} has shape {a.shape}, expected {want}")
    return a


def load_meta(folder):
    """Read and check ``meta.npz`` of a result folder.

    Parameters
    ----------
    folder : str or Path
        A result folder written by ``millRun.py``.

    Returns
    -------
    dict
        The keys of the format (see the module docstring) as NumPy arrays or
        Python numbers, plus ``folder`` (Path).  Optional keys that are
        missing get neutral values (``omega`` 0, empty ``grid``, NaN).

    Raises
    ------
    ResultError
        If the folder or ``meta.npz`` is missing, unreadable, of another
        ``format_version`` or lacks ``segments`` / ``radius``.
    """
    folder = Path(folder)
    if not folder.exists():
        raise ResultError(f"result folder '{folder}' does not exist")
    if not folder.is_dir():
        raise ResultError(f"'{folder}' is not a folder")
    path = folder / "meta.npz"
    if not path.is_file():
        raise ResultError(f"'{folder}' has no meta.npz; is it a folder written by millRun.py?")
    if not zipfile.is_zipfile(path):
        raise ResultError(f"{path} is not an .npz file (corrupt or half-written?)")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except Exception as err:   # BadZipFile, OSError, ValueError, EOFError...
        raise ResultError(f"cannot read {path}: {err}") from None
    if "format_version" not in data:
        raise ResultError(f"{path} has no format_version; is it a millRun.py result?")
    try:
        version = int(data["format_version"])
    except (TypeError, ValueError):
        raise ResultError(f"{path}: format_version {data['format_version']!r} "
                          "is not an integer") from None
    if version != FORMAT_VERSION:
        raise ResultError(f"{path} has format_version {version}, but this "
                          f"millAnimate.py reads format_version {FORMAT_VERSION}")
    for key in ("segments", "radius"):
        if key not in data:
            raise ResultError(f"{path} has no '{key}'")

    def scalar(key, default):
        return float(data[key]) if key in data else default

    meta = {
        "folder": folder,
        "format_version": version,
        "segments": _array(data, "segments", (-1, 2, 2), path),
        "radius": _array(data, "radius", (-1,), path),
        "omega": scalar("omega", 0.0),
        "dt": scalar("dt", math.nan),
        "stress_radius": scalar("stress_radius", math.nan),
        "frame_interval": scalar("frame_interval", math.nan),
        "mesh": str(data["mesh"]) if "mesh" in data else "",
        "grid": (_array(data, "grid", (-1, 2), path) if "grid" in data and
                 np.size(data["grid"]) else np.zeros((0, 2))),
    }
    n = len(meta["radius"])
    meta["mass"] = _array(data, "mass", (n,), path) if "mass" in data else np.full(n, math.nan)
    meta["param"] = np.asarray(data.get("param", np.full(5, math.nan)), dtype=float)
    meta["gravity"] = np.asarray(data.get("gravity", np.zeros(2)), dtype=float)
    # millRun.py --rotate-boundary no (or auto, for a smooth drum): omega drives the
    # walls' speed, their positions do not turn.
    meta["rotate_boundary"] = bool(data["rotate_boundary"]) if "rotate_boundary" in data else True
    return meta


def frame_number(path):
    """Frame number in a ``frame_NNNNN.npz`` file name, or ``None``."""
    m = FRAME_RE.match(Path(path).name)
    return int(m.group(1)) if m else None


def list_frames(folder):
    """List the frame files of a result folder in time order.

    Parameters
    ----------
    folder : str or Path

    Returns
    -------
    list of Path
        Files named ``frame_<digits>.npz``, sorted by frame number.  Files
        being written (``.frame_*.npz.tmp``) do not match and are left out.
    """
    folder = Path(folder)
    try:
        entries = list(os.scandir(folder))
    except OSError as err:
        raise ResultError(f"cannot list '{folder}': {err.strerror}") from None
    found = [(frame_number(e.name), e.name) for e in entries
             if FRAME_RE.match(e.name) and e.is_file()]
    return [folder / name for _, name in sorted(found)]


def load_frame(path, meta=None):
    """Read one frame file.

    Parameters
    ----------
    path : str or Path
        A ``frame_NNNNN.npz`` file.
    meta : dict, optional
        From :func:`load_meta`; when given, array shapes are checked against
        it and missing ``segments`` are made by turning ``meta["segments"]``
        by ``omega * time`` about the origin.

    Returns
    -------
    dict
        ``path``, ``number``, ``time``, ``step`` (-1 if missing), ``x``,
        ``v``, ``w``, ``segments`` (or ``None``), ``n_contacts`` (-1 if
        missing), ``stress`` (or ``None``) and the energies and
        ``max_overlap`` (NaN if missing).

    Raises
    ------
    ResultError
        If the file is missing, truncated, corrupt or of the wrong shape.
    """
    path = Path(path)
    try:
        if not zipfile.is_zipfile(path):
            raise ResultError(f"cannot read frame {path.name}: not an .npz file "
                              "(corrupt or half-written?)")
        with np.load(path, allow_pickle=False) as z:
            keys = set(z.files)
            missing = [k for k in ("time", "x", "v", "w") if k not in keys]
            if missing:
                raise ResultError(f"frame {path.name} lacks {', '.join(missing)}")
            frame = {
                "path": path,
                "number": frame_number(path),
                "time": float(z["time"]),
                "step": int(z["step"]) if "step" in keys else -1,
                "x": _array(z, "x", (-1, 2), path.name),
                "v": _array(z, "v", (-1, 2), path.name),
                "w": _array(z, "w", (-1,), path.name),
                "segments": (_array(z, "segments", (-1, 2, 2), path.name)
                             if "segments" in keys else None),
                "n_contacts": int(z["n_contacts"]) if "n_contacts" in keys else -1,
                "stress": (_array(z, "stress", (-1, 2, 2), path.name)
                           if "stress" in keys and np.size(z["stress"]) else None),
            }
            for key in ENERGY_KEYS:
                frame[key] = float(z[key]) if key in keys else math.nan
    except ResultError:
        raise
    except Exception as err:   # BadZipFile, OSError, EOFError, ValueError...
        reason = str(err) or type(err).__name__
        raise ResultError(f"cannot read frame {path.name} (corrupt or half-written?): "
                          f"{reason}") from None
    if meta is not None:
        n, nseg, m = len(meta["radius"]), len(meta["segments"]), len(meta["grid"])
        turn = meta["omega"] if meta.get("rotate_boundary", True) else 0.0
        for key in ("x", "v", "w"):
            if len(frame[key]) != n:
                raise ResultError(f"frame {path.name}: {key} has {len(frame[key])} "
                                  f"grains, meta.npz has {n}")
        if frame["segments"] is None:
            frame["segments"] = rotate(meta["segments"], turn * frame["time"])
        elif len(frame["segments"]) != nseg:
            raise ResultError(f"frame {path.name}: {len(frame['segments'])} segments, "
                              f"meta.npz has {nseg}")
        if frame["stress"] is not None and len(frame["stress"]) != m:
            raise ResultError(f"frame {path.name}: stress at {len(frame['stress'])} "
                              f"points, meta.npz grid has {m}")
    return frame


def rotate(points, angle):
    """Turn points (any shape ``(..., 2)``) by ``angle`` radians about the origin."""
    c, s = math.cos(angle), math.sin(angle)
    p = np.asarray(points, dtype=float)
    return np.stack([c * p[..., 0] - s * p[..., 1], s * p[..., 0] + c * p[..., 1]], axis=-1)


def stress_field(stress, kind):
    """Scalar field of 2x2 stress tensors (compression positive).

    Parameters
    ----------
    stress : ndarray, shape (m, 2, 2)
    kind : {"pressure", "shear"}
        ``pressure`` p = (s_xx + s_yy) / 2; ``shear`` is the largest shear
        stress sqrt(((s_xx - s_yy) / 2)^2 + s_xy^2), with s_xy the mean of
        the two off-diagonal terms.

    Returns
    -------
    ndarray, shape (m,)
    """
    s = np.asarray(stress, dtype=float)
    if kind == "pressure":
        return 0.5 * (s[:, 0, 0] + s[:, 1, 1])
    if kind == "shear":
        sxy = 0.5 * (s[:, 0, 1] + s[:, 1, 0])
        return np.hypot(0.5 * (s[:, 0, 0] - s[:, 1, 1]), sxy)
    raise ValueError(f"unknown stress field {kind!r}")


def energy_series(paths):
    """Time series of kinetic energy and contact count over frame files.

    Reads only the scalar entries of each file; unreadable files are left
    out silently (the animation warns about them).

    Returns
    -------
    dict of ndarray
        ``time``, ``kinetic_energy`` (translational), ``rotational_energy``
        and ``n_contacts`` (NaN where missing), sorted by time.
    """
    keys = ("kinetic_energy", "rotational_energy", "n_contacts")
    rows = []
    for path in paths:
        try:
            with np.load(path, allow_pickle=False) as z:
                rows.append([float(z["time"])] +
                            [float(z[k]) if k in z.files else math.nan for k in keys])
        except Exception:
            continue
    a = np.array(sorted(rows), dtype=float).reshape(-1, 1 + len(keys))
    return dict(zip(("time",) + keys, a.T))


# --------------------------------------------------------------------------
# following a folder that is still being written
# --------------------------------------------------------------------------

class FrameFollower:
    """Iterate over the frames of a result folder, also those written later.

    Iterating yields ``frame`` dicts (see :func:`load_frame`) in time order,
    every ``every``-th frame file.  After the newest frame the folder is
    re-scanned every ``poll`` seconds and ``None`` is yielded while waiting
    (the caller keeps the picture and asks again).  When no new frame has
    appeared for ``wait`` seconds, iteration ends, or with ``loop`` starts
    again from the first frame.  ``wait=0`` means: play what is there (plus
    whatever appeared meanwhile, found by one last scan) and stop;
    ``wait=inf`` follows for ever.

    Frames that cannot be read are skipped with one warning each (again if
    the file changes later).

    Parameters
    ----------
    folder : str or Path
    meta : dict
        From :func:`load_meta`.
    every : int
        Use every ``every``-th frame file.
    wait : float
        Seconds to wait for a new frame after the newest one.
    loop : bool
        Start again from the first frame instead of stopping.
    poll : float
        Seconds between re-scans of the folder while waiting.
    clock : callable
        Time source (for tests), ``time.monotonic`` by default.
    """

    def __init__(self, folder, meta, every=1, wait=5.0, loop=False, poll=0.5,
                 clock=time.monotonic):
        self.folder = Path(folder)
        self.meta = meta
        self.every = max(1, int(every))
        self.wait = float(wait)
        self.loop = loop
        self.poll = float(poll)
        self.clock = clock
        self.paths = list_frames(self.folder)
        self._bad = {}          # path -> (size, mtime) when it failed

    def load(self, path):
        """Load a frame, or return ``None`` (warning once) if it is unreadable."""
        try:
            stat = path.stat()
            key = (stat.st_size, stat.st_mtime_ns)
        except OSError:
            key = None
        if path in self._bad and self._bad[path] == key:
            return None
        try:
            return load_frame(path, self.meta)
        except ResultError as err:
            self._bad[path] = key
            warn(f"{err}; skipped")
            return None

    @property
    def n_bad(self):
        """Number of frame files found unreadable so far."""
        return len(self._bad)

    def rescan(self):
        """Re-list the folder; return ``True`` if there are more frames."""
        old = len(self.paths)
        try:
            self.paths = list_frames(self.folder)
        except ResultError as err:   # folder removed meanwhile: keep what we had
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


# --------------------------------------------------------------------------
# drawing
# --------------------------------------------------------------------------

def _nice_ceil(x):
    """Smallest of 1, 2, 2.5, 5 times a power of ten that is >= ``x`` (> 0)."""
    if not np.isfinite(x) or x <= 0:
        return 1.0
    e = 10.0 ** math.floor(math.log10(x))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        if m * e >= x * (1 - 1e-12):
            return m * e
    return 10.0 * e


def _grain_values(frame, color):
    if color == "speed":
        return np.hypot(frame["v"][:, 0], frame["v"][:, 1])
    return frame["w"]


def _scale(values):
    """Robust size of a data set: 99th percentile of its absolute values."""
    a = np.abs(np.asarray(values, dtype=float))
    a = a[np.isfinite(a)]
    return float(np.percentile(a, 99)) if a.size else 0.0


def _limits(meta, frame):
    """Square-ish axis limits that hold the walls in every position."""
    pts = meta["segments"].reshape(-1, 2)
    if len(pts) == 0:      # no walls: use the grains
        r = meta["radius"][:, None]
        lo = np.min(frame["x"] - r, axis=0)
        hi = np.max(frame["x"] + r, axis=0)
    elif meta["omega"] != 0.0 and meta.get("rotate_boundary", True):   # walls turn
        rmax = float(np.max(np.hypot(pts[:, 0], pts[:, 1])))
        lo, hi = np.array([-rmax, -rmax]), np.array([rmax, rmax])
    else:
        lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.04 * max(float(np.max(hi - lo)), 1e-12)
    return (lo[0] - pad, hi[0] + pad), (lo[1] - pad, hi[1] + pad)


def _lattice(grid):
    """Place grid points on a rectangular lattice, or return ``None``.

    The points must sit on the crossings of their distinct x and y values
    (a lattice clipped to the inside of the drum is fine: the missing cells
    stay blank).  Returns ``(xs, ys, ix, iy)`` with ``grid[k] ==
    (xs[ix[k]], ys[iy[k]])``.
    """
    if len(grid) < 4:
        return None
    span = float(np.max(np.ptp(grid, axis=0))) or 1.0
    q = np.round(grid / (1e-9 * span)).astype(np.int64)    # merge rounding noise
    ux, ix = np.unique(q[:, 0], return_inverse=True)
    uy, iy = np.unique(q[:, 1], return_inverse=True)
    ix, iy = ix.ravel(), iy.ravel()
    if len(ux) < 2 or len(uy) < 2 or len(ux) * len(uy) > 4 * len(grid):
        return None                  # not (mostly) a lattice
    if len(np.unique(ix * len(uy) + iy)) != len(grid):
        return None                  # two points in one cell
    xs = np.array([grid[ix == k, 0].mean() for k in range(len(ux))])
    ys = np.array([grid[iy == k, 1].mean() for k in range(len(uy))])
    return xs, ys, ix, iy


def make_figure(meta, frame, color="speed", stress=None, vmax=None, smax=None,
                figsize=(7.0, 6.0)):
    """Make the figure and artists that show one frame.

    Parameters
    ----------
    meta : dict
        From :func:`load_meta`.
    frame : dict
        From :func:`load_frame`; sets the first picture.
    color : {"speed", "spin"}
        What colours the grains: speed |v| (m/s) or spin w (rad/s).
    stress : {None, "pressure", "shear"}
        Stress field drawn on the grid, under the grains.
    vmax, smax : float, optional
        Top of the grain and stress colour scales.  By default the speed
        scale is the wall speed ``|omega| * R`` of the mill, and other
        scales follow the data (99th percentile, only ever growing).
    figsize : (float, float)
        Figure size in inches.

    Returns
    -------
    fig : matplotlib.figure.Figure
    view : dict
        The artists and settings :func:`draw_frame` updates.
    """
    import matplotlib.pyplot as plt
    from matplotlib.collections import EllipseCollection, LineCollection
    from matplotlib.colors import Normalize

    # "compressed" keeps the colour bars next to an equal-aspect axes.
    fig, ax = plt.subplots(figsize=figsize, layout="compressed")
    ax.set_aspect("equal")
    xlim, ylim = _limits(meta, frame)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    n = len(meta["radius"])
    rpm = meta["omega"] * 30.0 / math.pi
    title = f"{Path(meta['mesh']).name or 'mill'}: {n} grains, ω = {meta['omega']:.3g} rad/s"
    fig.suptitle(title + (f" ({rpm:.3g} rpm)" if meta["omega"] else ""), fontsize=10)

    view = {"fig": fig, "ax": ax, "meta": meta, "color": color, "stress_kind": None}

    # Grain colour scale.
    grow = vmax is None
    if vmax is None and color == "speed" and meta["omega"] != 0.0 and len(meta["segments"]):
        pts = meta["segments"].reshape(-1, 2)
        vmax = abs(meta["omega"]) * float(np.max(np.hypot(pts[:, 0], pts[:, 1])))
        grow = False
    if vmax is None:
        vmax = _nice_ceil(_scale(_grain_values(frame, color)))
    if color == "speed":
        norm, cmap, label, extend = Normalize(0.0, vmax), "viridis", "speed |v| (m/s)", "max"
    else:
        norm, cmap, label, extend = Normalize(-vmax, vmax), "coolwarm", \
            "spin ω (rad/s, counter-clockwise > 0)", "both"
    d = 2.0 * meta["radius"]
    grains = EllipseCollection(d, d, np.zeros(n), units="xy", offsets=frame["x"],
                               offset_transform=ax.transData, cmap=cmap, norm=norm,
                               edgecolors=(0, 0, 0, 0.35), linewidths=0.3, zorder=2)
    grains.set_array(_grain_values(frame, color))
    ax.add_collection(grains)
    fig.colorbar(grains, ax=ax, label=label, extend=extend, shrink=0.85)
    view.update(grains=grains, grow_grains=grow)

    # Walls.
    walls = LineCollection(frame["segments"], colors="k", linewidths=1.2, zorder=3)
    ax.add_collection(walls)
    view["walls"] = walls

    # Stress overlay.
    if stress is not None:
        grid = meta["grid"]
        if len(grid) == 0:
            warn("meta.npz has no stress grid; --stress ignored")
        elif frame["stress"] is None:
            warn(f"frame {frame['path'].name} has no stress; --stress ignored")
        else:
            vals = stress_field(frame["stress"], stress)
            top = smax if smax is not None else _nice_ceil(_scale(vals))
            snorm = Normalize(0.0, top)
            lattice = _lattice(grid)
            if lattice is not None:
                xs, ys, ix, iy = lattice
                field = np.full((len(ys), len(xs)), np.nan)
                field[iy, ix] = vals
                art = ax.pcolormesh(xs, ys, np.ma.masked_invalid(field), shading="nearest",
                                    cmap="Oranges", norm=snorm, alpha=0.6, zorder=1,
                                    linewidth=0, antialiased=False)
            else:
                # Square markers about as wide as the grid spacing.
                span = max(xlim[1] - xlim[0], ylim[1] - ylim[0])
                spacing = span / max(math.sqrt(len(grid)), 1.0)
                if len(grid) > 1:
                    ext = np.ptp(grid, axis=0)
                    spacing = math.sqrt(max(ext[0], spacing) * max(ext[1], spacing) / len(grid))
                points_per_unit = 72.0 * fig.get_figwidth() * 0.75 / span
                art = ax.scatter(grid[:, 0], grid[:, 1], c=vals, cmap="Oranges", norm=snorm,
                                 marker="s", s=(spacing * points_per_unit) ** 2,
                                 alpha=0.6, linewidths=0, zorder=1)
                lattice = None
            names = {"pressure": "pressure p = (σxx + σyy)/2",
                     "shear": "shear √(((σxx − σyy)/2)² + σxy²)"}
            fig.colorbar(art, ax=ax, label=names[stress], location="bottom",
                         shrink=0.7, extend="max")
            view.update(stress_kind=stress, stress_art=art, lattice=lattice,
                        grow_stress=smax is None)

    # Time and counters above the axes, where they hide nothing.
    view["text"] = ax.set_title(" ", loc="left", fontsize=9)
    draw_frame(view, frame)
    return fig, view


def draw_frame(view, frame):
    """Update the artists of :func:`make_figure` to show ``frame``.

    Only offsets, colours, wall segments, the stress values and the text
    change, so this stays quick for thousands of grains.

    Returns
    -------
    list
        The artists that changed.
    """
    grains = view["grains"]
    grains.set_offsets(frame["x"])
    values = _grain_values(frame, view["color"])
    grains.set_array(values)
    if view["grow_grains"]:
        norm = grains.norm
        top = _scale(values)
        if top > norm.vmax:
            norm.vmax = _nice_ceil(top)
            if view["color"] == "spin":
                norm.vmin = -norm.vmax
    view["walls"].set_segments(frame["segments"])
    changed = [grains, view["walls"], view["text"]]
    if view["stress_kind"] and frame["stress"] is not None:
        vals = stress_field(frame["stress"], view["stress_kind"])
        art = view["stress_art"]
        if view["lattice"] is not None:
            xs, ys, ix, iy = view["lattice"]
            field = np.full((len(ys), len(xs)), np.nan)
            field[iy, ix] = vals
            art.set_array(np.ma.masked_invalid(field))
        else:
            art.set_array(vals)
        if view["grow_stress"] and _scale(vals) > art.norm.vmax:
            art.norm.vmax = _nice_ceil(_scale(vals))
        changed.append(art)
    parts = [f"t = {frame['time']:.3f} s"]
    if frame["number"] is not None:
        parts.append(f"frame {frame['number']}")
    if frame["step"] >= 0:
        parts.append(f"step {frame['step']}")
    if frame["n_contacts"] >= 0:
        parts.append(f"{frame['n_contacts']} contacts")
    view["text"].set_text(",  ".join(parts))
    return changed


def make_energy_figure(series):
    """Figure of kinetic energy and contact count against time.

    Parameters
    ----------
    series : dict
        From :func:`energy_series`.

    Returns
    -------
    fig : matplotlib.figure.Figure
    update : callable
        ``update(series)`` redraws the curves with new data.
    """
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(7.0, 5.0), layout="constrained")
    total, = ax1.plot([], [], "-", label="kinetic, total")
    trans, = ax1.plot([], [], "--", label="translational")
    rot, = ax1.plot([], [], ":", label="rotational")
    ax1.set_ylabel("energy (J/m)")
    ax1.legend(loc="best", fontsize=8)
    ax1.grid(alpha=0.3)
    contacts, = ax2.plot([], [], "-", color="C3")
    ax2.set_ylabel("contacts")
    ax2.set_xlabel("time (s)")
    ax2.grid(alpha=0.3)

    def update(s):
        t = s["time"]
        ke, re_ = s["kinetic_energy"], s["rotational_energy"]
        total.set_data(t, ke + re_)
        trans.set_data(t, ke)
        rot.set_data(t, re_)
        contacts.set_data(t, s["n_contacts"])
        for ax in (ax1, ax2):
            ax.relim()
            ax.autoscale_view()
        fig.canvas.draw_idle()

    update(series)
    return fig, update


# --------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------

def _positive_int(text):
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError("must be 1 or more")
    return value


def _positive_float(text):
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError("must be more than 0")
    return value


def _nonnegative_float(text):
    value = float(text)
    if not value >= 0:
        raise argparse.ArgumentTypeError("must be 0 or more (inf allowed)")
    return value


def build_parser():
    """The argparse parser of the command line."""
    parser = argparse.ArgumentParser(
        prog="millAnimate.py",
        description="Replay a millRun.py result folder (format version 1) as an "
                    "animation: grains as circles at their true radius coloured by "
                    "speed or spin, the walls turning with the mill, optionally the "
                    "stress field under them.",
        epilog="Following a live run: during playback the folder is re-scanned for "
               "new frame_*.npz files. After the newest frame, playback waits for "
               "more, re-scanning every 0.5 s; when none has appeared for --wait "
               "seconds it stops on the last frame (the window stays open), or with "
               "--loop starts again from the first frame. --save by default takes "
               "the frames present when it reaches the end (--wait 0); give --wait "
               "to keep recording a run that is still going. Unreadable frame files "
               "are skipped with a warning. Press the space bar to pause/resume. "
               "Errors exit with status 2.")
    parser.add_argument("folder", nargs="?", default="result",
                        help="result folder written by millRun.py (default: %(default)s)")
    parser.add_argument("--color", choices=("speed", "spin"), default="speed",
                        help="colour grains by speed |v| or spin w (default: %(default)s)")
    parser.add_argument("--stress", choices=("pressure", "shear"),
                        help="draw this stress field on the stress grid, under the grains")
    parser.add_argument("--vmax", type=_positive_float,
                        help="top of the grain colour scale (default: wall speed for "
                             "speed, else grows with the data)")
    parser.add_argument("--smax", type=_positive_float,
                        help="top of the stress colour scale (default: grows with the data)")
    out = parser.add_mutually_exclusive_group()
    out.add_argument("--save", metavar="FILE",
                     help="write the animation to FILE.gif (Pillow) or FILE.mp4 (needs "
                          "ffmpeg) instead of showing it; a GIF keeps all frames in "
                          "memory, so use --every for long runs")
    out.add_argument("--png", metavar="FILE",
                     help="render one frame (see --frame) to FILE.png and exit")
    parser.add_argument("--frame", type=int, metavar="K",
                        help="with --png: K-th frame file in time order (0 = first, "
                             "-1 = last; default: the last readable frame)")
    parser.add_argument("--fps", type=_positive_float, default=10.0,
                        help="frames per second of playback or of the saved file "
                             "(default: %(default)s)")
    parser.add_argument("--every", type=_positive_int, default=1, metavar="K",
                        help="use every K-th frame (default: %(default)s)")
    parser.add_argument("--wait", type=_nonnegative_float, metavar="SECONDS",
                        help="after the newest frame, wait this long for new frames "
                             "before stopping (default: 5 when showing, 0 with --save; "
                             "'inf' follows for ever)")
    parser.add_argument("--loop", action="store_true",
                        help="when showing, start again from the first frame instead "
                             "of stopping")
    parser.add_argument("--plot", action="store_true",
                        help="also show kinetic energy and contact count against time; "
                             "with --save or --png, write it as <stem>_energy.png next to FILE")
    parser.add_argument("--dpi", type=_positive_float, default=100.0,
                        help="resolution of --save and --png output (default: %(default)s)")
    return parser


def make_updater(view, series=None, energy_update=None):
    """The per-frame callback of the on-screen animation.

    Parameters
    ----------
    view : dict
        From :func:`make_figure`.
    series : dict, optional
        From :func:`energy_series`; frames later than its last time are
        appended to it and ``energy_update(series)`` is called.
    energy_update : callable, optional
        From :func:`make_energy_figure`.

    Returns
    -------
    callable
        ``update(frame)``: draws a frame dict; ``None`` (waiting for new
        frames) leaves the picture as it is.
    """
    def update(frame):
        if frame is None:
            return []
        if energy_update is not None and (not len(series["time"]) or
                                          frame["time"] > series["time"][-1]):
            for key in ("time", "kinetic_energy", "rotational_energy", "n_contacts"):
                series[key] = np.append(series[key], float(frame[key]))
            energy_update(series)
        return draw_frame(view, frame)

    return update


def _check_display():
    """Raise ResultError if matplotlib cannot open a window."""
    from matplotlib.backends import BackendFilter, backend_registry
    backend = matplotlib.get_backend().lower()
    if backend in backend_registry.list_builtin(BackendFilter.NON_INTERACTIVE):
        raise ResultError(f"no interactive display (matplotlib backend '{backend}'); "
                          "use --save FILE.gif or --png FILE.png")


def _first_frame(follower, index=None):
    """The frame to build the figure with: ``paths[index]``, or the first
    readable one (for playback) when ``index`` is ``None``."""
    paths = follower.paths
    if not paths:
        raise ResultError(f"no frames (frame_*.npz) in '{follower.folder}'; "
                          "has millRun.py written any yet?")
    if index is not None:
        try:
            path = paths[index]
        except IndexError:
            raise ResultError(f"--frame {index} is out of range: '{follower.folder}' "
                              f"has {len(paths)} frames") from None
        return load_frame(path, follower.meta)
    for path in paths:
        frame = follower.load(path)
        if frame is not None:
            return frame
    raise ResultError(f"no readable frame in '{follower.folder}' "
                      f"({len(paths)} frame files, all corrupt)")


def _energy_png(target):
    target = Path(target)
    return target.with_name(target.stem + "_energy.png")


def _save_energy(folder, target, dpi):
    import matplotlib.pyplot as plt
    series = energy_series(list_frames(folder))
    fig, _ = make_energy_figure(series)
    path = _energy_png(target)
    try:
        fig.savefig(path, dpi=dpi)
    except OSError as err:
        raise ResultError(f"cannot write {path}: {err.strerror or err}") from None
    finally:
        plt.close(fig)
    print(f"{PROG}: wrote {path}", file=sys.stderr)


def _writer(path, fps):
    """Pick the animation writer from the file name, or raise ResultError."""
    from matplotlib import animation
    ext = Path(path).suffix.lower()
    if ext == ".gif":
        return animation.PillowWriter(fps=fps)
    if ext == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise ResultError("cannot write .mp4: ffmpeg is missing (not on PATH); "
                              "install ffmpeg or save as .gif instead")
        return animation.FFMpegWriter(fps=fps)
    raise ResultError(f"--save {path}: unknown file type '{ext}'; use .gif or .mp4")


def run(args):
    """Carry out the parsed command line; raise ResultError on bad input."""
    headless = bool(args.save or args.png)
    if headless:
        matplotlib.use("Agg")
    if args.frame is not None and not args.png:
        raise ResultError("--frame goes with --png")
    if args.png and Path(args.png).suffix.lower() != ".png":
        raise ResultError(f"--png {args.png}: the file name must end in .png")
    writer = _writer(args.save, args.fps) if args.save else None

    meta = load_meta(args.folder)
    wait = args.wait if args.wait is not None else (0.0 if headless else 5.0)
    follower = FrameFollower(args.folder, meta, every=args.every, wait=wait,
                             loop=args.loop and not headless)
    import matplotlib.pyplot as plt

    if args.png:
        if args.frame is None:
            # Last readable frame.
            frame = None
            for path in reversed(follower.paths):
                frame = follower.load(path)
                if frame is not None:
                    break
            if frame is None:
                _first_frame(follower)        # raises the right message
        else:
            frame = _first_frame(follower, args.frame)
        fig, view = make_figure(meta, frame, args.color, args.stress, args.vmax, args.smax)
        try:
            fig.savefig(args.png, dpi=args.dpi)
        except OSError as err:
            raise ResultError(f"cannot write {args.png}: {err.strerror or err}") from None
        finally:
            plt.close(fig)
        print(f"{PROG}: wrote {args.png} (t = {frame['time']:.3f} s)", file=sys.stderr)
        if args.plot:
            _save_energy(args.folder, args.png, args.dpi)
        return 0

    if not headless:
        _check_display()
        # A run that has just started may not have written a frame yet.
        deadline = time.monotonic() + wait
        while not follower.paths and time.monotonic() < deadline:
            time.sleep(follower.poll)
            follower.rescan()

    first = _first_frame(follower)
    fig, view = make_figure(meta, first, args.color, args.stress, args.vmax, args.smax)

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
            raise ResultError(f"cannot write {args.save}: {err.strerror or err}") from None
        finally:
            plt.close(fig)
        print(f"{PROG}: wrote {args.save} ({count} frames)", file=sys.stderr)
        if args.plot:
            _save_energy(args.folder, args.save, args.dpi)
        return 0

    from matplotlib.animation import FuncAnimation
    energy_update = series = None
    if args.plot:
        series = energy_series(follower.paths)
        efig, energy_update = make_energy_figure(series)
        efig.canvas.manager.set_window_title("millAnimate: energy")

    update = make_updater(view, series if args.plot else None, energy_update)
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
    plt.show()
    del anim
    return 0


def main(argv=None):
    """Command line entry point.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success.  Bad input prints ``millAnimate: error: ...`` on stderr
        and raises ``SystemExit(2)``.
    """
    args = build_parser().parse_args(argv)
    try:
        return run(args)
    except ResultError as err:
        print(f"{PROG}: error: {err}", file=sys.stderr)
        raise SystemExit(2) from None
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())

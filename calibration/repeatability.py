"""Pose repeatability and accuracy from a measured trajectory (ISO 9283; seed 001 §3.2.3).

A robot is sent to targets P1…Pk in turn, several times; a marker on its end
effector is tracked (``jawgauge track-markers``). The steps:

1. **Stops** (:func:`find_dwells`): the speed at each sample is the slope of a
   straight-line fit to the positions within ±``min_dwell_s``/4; a stop is a
   run of samples slower than ``speed_m_per_s`` that lasts at least
   ``min_dwell_s``. By default the speed limit of each axis is 5 times the
   speed noise the tracking noise alone would give on it (σ of the positions
   from their second differences, :func:`jawgauge.robust.difference_noise_sigma`),
   so a robot at rest is still and a robot moving is not. The attained
   position of a stop is the mean of its samples (their windows reach no
   further than the arrival and the departure).
2. **Targets** (:func:`group_dwells`): with commanded targets each stop goes to
   the nearest one; without, the stops are clustered (complete linkage) and
   cut at ``group_radius_m``, by default at the largest jump in the merge
   distances (at least ×3; none = one target).
3. **Figures** per target (:func:`pose_statistics`), ISO 9283 §7.2.1 and
   §7.2.2: the barycentre x̄ of the n attained positions, their distances
   l_j = |x_j − x̄|, l̄, S_l with n − 1, **RP = l̄ + 3·S_l**, and with a
   commanded position x_c the accuracy **AP = |x̄ − x_c|**.

:func:`repeatability` is the figure of one target's positions as plain data
(the contract's entry; used by ``benchmarks/bench_identify.py`` on the
simulated arm), :func:`trajectory_repeatability` the whole chain from a
trajectory.

Note on small samples: l_j is measured from the sample's own barycentre, which
sits closer to the points than the true mean does, so with n attained
positions l̄ is smaller than the population's by √((n − 1)/n) on average
(−11 % at the seed's n = 5, −2 % at ISO's n = 30); ``benchmarks/bench_repeatability.py``
gives the estimator's bias and spread. The figures here are ISO's, unchanged.

Examples
--------
>>> P = 1e-3 * np.array([[1.0, 0, 0], [-1, 0, 0], [0, 2, 0], [0, -2, 0]])   # four stops about one point
>>> s = pose_statistics(P)
>>> round(s.l_mean_m * 1e3, 4), round(s.s_l_m * 1e3, 4), round(s.rp_m * 1e3, 4)
(1.5, 0.5774, 3.2321)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from jawgauge.vision.markers import TRAJECTORY_COLUMNS

from jawgauge.io import InputError, ParameterError, check_rows, csv_header, not_increasing, read_csv_columns, read_input_bytes
from jawgauge.robust import difference_noise_sigma

__all__ = [
    "REPEATABILITY_FORMAT",
    "Trajectory",
    "read_trajectory",
    "Dwell",
    "find_dwells",
    "read_targets",
    "group_dwells",
    "PoseStatistics",
    "pose_statistics",
    "TargetResult",
    "RepeatabilityResult",
    "trajectory_repeatability",
    "repeatability",
    "repeatability_by_target",
]

REPEATABILITY_FORMAT = "jawgauge-repeatability/1"
_POSE = ("x_m", "y_m", "z_m", "rx_rad", "ry_rad", "rz_rad")


# ------------------------------------------------------------------ input
@dataclass(frozen=True)
class Trajectory:
    """One marker's trusted positions over time (rows with ``ok = 1``), metres and seconds."""

    t_s: np.ndarray
    frame: np.ndarray
    position_m: np.ndarray
    marker_id: int
    n_rows: int
    path: Path | None = None

    def __len__(self) -> int:
        return len(self.t_s)


def read_trajectory(path, marker_id: int | None = None) -> Trajectory:
    """Read a ``track-markers`` CSV and keep one marker's ok rows.

    Raises
    ------
    InputError
        Missing columns, bad cells, ok rows without a position, frames out of
        order, or no ok row at all.
    ParameterError
        Several markers without ``marker_id``, a marker that is not in the
        file, or no times (``fps``: the tracking had no frame rate).
    """
    path = Path(path)
    cols = read_csv_columns(path, list(TRAJECTORY_COLUMNS), integer=("frame", "marker_id", "ok"),
                            allow_empty_cells=("time_s", "reproj_px") + _POSE)
    ids = np.unique(cols["marker_id"])
    if marker_id is None:
        if len(ids) > 1:
            raise ParameterError("marker", f"the file holds markers {ids.tolist()}", "choose one with {name} ID", path=path)
        marker_id = int(ids[0])
    mine = cols["marker_id"] == int(marker_id)
    if not np.any(mine):
        raise ParameterError("marker", f"marker {marker_id} is not in the file (it holds {ids.tolist()})", "pass {name} with one of those ids", path=path)
    lines = np.flatnonzero(mine) + 2
    frame, t, ok = cols["frame"][mine], cols["time_s"][mine], cols["ok"][mine]
    check_rows(path, ~np.isin(ok, (0, 1)), lambda i: f"ok is {ok[i]}, not 0 or 1", "write ok as 0 or 1", lines=lines)
    check_rows(path, not_increasing(frame), lambda i: f"frame {frame[i]} of marker {marker_id} does not follow frame {frame[i - 1]}",
               "keep one row per marker per frame, in frame order", lines=lines)
    xyz = np.column_stack([cols[c][mine] for c in ("x_m", "y_m", "z_m")])
    good = ok == 1
    check_rows(path, good & ~np.all(np.isfinite(xyz), axis=1), "an ok row has no position",
               "fill x_m, y_m, z_m or set ok = 0", lines=lines)
    if not np.any(good):
        raise InputError(path, f"marker {marker_id} has no ok row", "track a sequence in which the marker is seen (ok = 1)")
    if not np.all(np.isfinite(t[good])):
        raise ParameterError("fps", "time_s is empty", "re-run the tracking with {name} (an image folder has no times of its own)",
                             path=path, line=int(lines[np.flatnonzero(good & ~np.isfinite(t))[0]]))
    check_rows(path, not_increasing(t[good]), "time_s does not increase", "give each frame its own, increasing time",
               lines=lines[good])
    return Trajectory(t[good], frame[good], xyz[good], int(marker_id), int(mine.sum()), path)


def read_targets(path) -> tuple[list[str], np.ndarray]:
    """Commanded targets: a CSV ``id, x_m, y_m, z_m`` (ids are names such as ``P1``), in the trajectory's frame.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "targets.csv"
    >>> _ = p.write_text("id,x_m,y_m,z_m\\nP1,0,0,0.5\\nP2,0.05,0,0.5\\n")
    >>> names, xyz = read_targets(p)
    >>> names, xyz[1].tolist()
    (['P1', 'P2'], [0.05, 0.0, 0.5])
    """
    path = Path(path)
    header = csv_header(path, ("id", "x_m", "y_m", "z_m"))
    if "id" not in header:
        raise InputError(path, f"required column 'id' is missing (found: {', '.join(header)})", "add an 'id' column naming each target (P1, P2, ...)", line=1)
    cols = read_csv_columns(path, ["x_m", "y_m", "z_m"])
    j = header.index("id")
    text = read_input_bytes(path, "a CSV file", "check the path").decode("utf-8-sig").splitlines()
    names = [ln.split(",")[j].strip() for ln in text[1 : 1 + len(cols["x_m"])]]
    check_rows(path, np.array([not n for n in names]), "a target has an empty id", "name every target")
    seen = {}
    for i, n in enumerate(names):
        if n in seen:
            raise InputError(path, f"target id {n!r} repeats line {seen[n] + 2}", "give each target its own id", line=i + 2)
        seen[n] = i
    return names, np.column_stack([cols["x_m"], cols["y_m"], cols["z_m"]])


# ------------------------------------------------------------------ stops
@dataclass(frozen=True)
class Dwell:
    """One stop: its time span, the samples averaged and the attained position (m)."""

    t_start_s: float
    t_end_s: float
    n_samples: int
    position_m: np.ndarray
    spread_m: float


def _window_velocity(t: np.ndarray, xyz: np.ndarray, half_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Velocity (m/s, (N, 3)) from a least-squares line over ±``half_s`` around each sample, and that window's Σ(t − t̄)²."""
    lo = np.searchsorted(t, t - half_s, side="left")
    hi = np.searchsorted(t, t + half_s, side="right")
    n = (hi - lo).astype(float)
    tc = t - t[0]  # centred on the start for numerical range

    def wsum(v):
        c = np.concatenate([np.zeros((1,) + v.shape[1:]), np.cumsum(v, axis=0)])
        return c[hi] - c[lo]

    st, stt = wsum(tc), wsum(tc * tc)
    sx, stx = wsum(xyz), wsum(tc[:, None] * xyz)
    sxx_t = stt - st * st / n
    with np.errstate(invalid="ignore", divide="ignore"):
        slope = (stx - st[:, None] * sx / n[:, None]) / sxx_t[:, None]
    return slope, sxx_t


def find_dwells(t_s, position_m, *, min_dwell_s: float = 0.5, speed_m_per_s: float | None = None, path=None) -> tuple[list[Dwell], np.ndarray]:
    """The stops of a trajectory (see the module docstring) and the speed limit used per axis (m/s).

    Parameters
    ----------
    t_s : (N,) increasing times
    position_m : (N, 3) positions
    min_dwell_s : float
        Shortest stop.
    speed_m_per_s : float, optional
        Slowest motion that is not a stop (the speed's magnitude). By default
        each axis gets 5 × its own speed noise (a camera sees depth far less
        precisely than across), and a sample is still when its speed, in units
        of those limits, is below 1.
    path : for error messages

    Raises
    ------
    ParameterError
        When the trajectory has no stop (``min_dwell_s`` / ``speed_m_per_s``).

    Examples
    --------
    >>> t = np.arange(0, 6, 0.01)
    >>> x = np.clip(t - 2, 0, 1) * 0.05 + np.clip(t - 4, 0, 1) * 0.05    # still, move, still, move, still
    >>> dwells, _ = find_dwells(t, np.column_stack([x, 0 * x, 0 * x]))
    >>> [round(float(d.position_m[0]), 3) for d in dwells]
    [0.0, 0.05, 0.1]
    """
    t = np.asarray(t_s, float)
    xyz = np.asarray(position_m, float).reshape(-1, 3)
    if not (min_dwell_s > 0):
        raise ParameterError("min_dwell_s", f"{{name}} {min_dwell_s} is not positive", "give the shortest stop in seconds, e.g. 0.5")
    half = 0.25 * min_dwell_s
    velocity, sxx = _window_velocity(t, xyz, half)
    if speed_m_per_s is not None:
        limits = np.full(3, float(speed_m_per_s))
        moving = np.linalg.norm(velocity, axis=1) / float(speed_m_per_s)
    else:
        sigma = np.array([difference_noise_sigma(xyz[:, k]) for k in range(3)])
        sigma = np.maximum(np.nan_to_num(sigma, nan=0.0), max(float(np.nanmax(sigma)) * 1e-3, 1e-9) if np.any(np.isfinite(sigma)) else 1e-9)
        typical = float(np.nanmedian(sxx[sxx > 0])) if np.any(sxx > 0) else math.nan
        limits = 5.0 * sigma / math.sqrt(typical) if np.isfinite(typical) else np.full(3, math.inf)
        moving = np.linalg.norm(velocity / limits, axis=1)
    still = np.isfinite(moving) & (moving < 1.0)
    # a gap in the tracking longer than the window breaks a stop: what happened there is unknown
    breaks = np.concatenate([[True], np.diff(t) > half, [True]])
    dwells = []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        for lo, hi in _split_at(a, b, breaks):
            # the windows at either end of a still run reach `half` into the motion: the stop is that much longer
            if t[hi - 1] - t[lo] + 2 * half < min_dwell_s or hi - lo < 2:
                continue
            p = xyz[lo:hi].mean(axis=0)
            dwells.append(Dwell(float(t[lo]), float(t[hi - 1]), int(hi - lo), p, float(np.linalg.norm(xyz[lo:hi] - p, axis=1).max())))
    if not dwells:
        raise ParameterError("min_dwell_s", f"the trajectory has no stop of {min_dwell_s:g} s or longer (slower than {_mm_per_s(limits)})",
                             "record the robot resting at each target, or lower {name} / raise {speed_m_per_s}", path=path,
                             others=("speed_m_per_s",))
    return dwells, limits


def _mm_per_s(limits) -> str:
    lim = np.asarray(limits, float) * 1e3
    return f"{lim[0]:.3g} mm/s" if np.allclose(lim, lim[0]) else "(" + ", ".join(f"{v:.3g}" for v in lim) + ") mm/s in x, y, z"


def _split_at(a: int, b: int, breaks: np.ndarray):
    """Index ranges [lo, hi) of a still run a..b-1, cut where the tracking has a gap."""
    cuts = [a] + [i for i in range(a + 1, b) if breaks[i]] + [b]
    return list(zip(cuts[:-1], cuts[1:]))


# ---------------------------------------------------------------- targets
def _complete_linkage_groups(points: np.ndarray, radius_m: float | None) -> np.ndarray:
    """Cluster labels of points by complete linkage, cut at ``radius_m`` (or at the largest merge-distance jump)."""
    from scipy.cluster.hierarchy import fcluster, linkage

    if len(points) == 1:
        return np.zeros(1, np.int64)
    Z = linkage(points, method="complete")
    heights = Z[:, 2]
    if radius_m is None:
        h = np.maximum(heights, max(float(heights.max()) * 1e-9, 1e-12))
        jumps = h[1:] / h[:-1]
        if len(jumps) == 0 or jumps.max() < 3.0:
            return np.zeros(len(points), np.int64)  # no clear gap between repetitions and targets: one target
        k = int(np.argmax(jumps))
        radius_m = float(np.sqrt(h[k] * h[k + 1]))
    return fcluster(Z, t=radius_m, criterion="distance").astype(np.int64) - 1


def group_dwells(dwells: list[Dwell], *, targets_m: np.ndarray | None = None, group_radius_m: float | None = None) -> np.ndarray:
    """Target index of each stop: the nearest commanded target, or a cluster (numbered in the order first reached).

    Examples
    --------
    >>> d = [Dwell(i, i + 1, 10, np.array([x, 0.0, 0.0]), 0.0) for i, x in enumerate([0, 0.05, 0.0001, 0.0501, 0.0002])]
    >>> group_dwells(d).tolist()
    [0, 1, 0, 1, 0]
    """
    pts = np.array([d.position_m for d in dwells])
    if targets_m is not None:
        tg = np.asarray(targets_m, float).reshape(-1, 3)
        return np.argmin(np.linalg.norm(pts[:, None, :] - tg[None, :, :], axis=2), axis=1)
    labels = _complete_linkage_groups(pts, group_radius_m)
    order = {}
    for lab in labels:  # renumber in the order first reached
        order.setdefault(int(lab), len(order))
    return np.array([order[int(lab)] for lab in labels], np.int64)


# ---------------------------------------------------------------- figures
@dataclass(frozen=True)
class PoseStatistics:
    """ISO 9283 figures of one target's attained positions (metres); ``s_l_m`` and ``rp_m`` are NaN for n < 2."""

    n: int
    barycentre_m: np.ndarray
    l_m: np.ndarray
    l_mean_m: float
    s_l_m: float
    rp_m: float
    ap_m: float | None = None


def pose_statistics(attained_m, commanded_m=None) -> PoseStatistics:
    """RP = l̄ + 3·S_l about the barycentre, and AP = |x̄ − x_c| with a commanded position (ISO 9283).

    Examples
    --------
    >>> s = pose_statistics([[0.0, 0, 0], [0.002, 0, 0]], commanded_m=[0.0, 0.0, 0.001])
    >>> s.l_mean_m, s.s_l_m, round(s.ap_m, 6)
    (0.001, 0.0, 0.001414)
    """
    P = np.asarray(attained_m, float).reshape(-1, 3)
    bary = P.mean(axis=0)
    l = np.linalg.norm(P - bary, axis=1)
    l_mean = float(l.mean())
    s_l = float(l.std(ddof=1)) if len(P) > 1 else math.nan
    ap = None if commanded_m is None else float(np.linalg.norm(bary - np.asarray(commanded_m, float)))
    return PoseStatistics(len(P), bary, l, l_mean, s_l, l_mean + 3.0 * s_l, ap)


def repeatability(positions_m, *, commanded_m=None) -> dict:
    """RP (and AP) of positions attained at one target: ``{"n", "barycentre_m", "l_mean_m", "s_l_m", "rp_m", "ap_m"}``.

    Positions are ``(n, 2)`` or ``(n, 3)`` (2-D ones get z = 0); n ≥ 2. The
    figures are :func:`pose_statistics`'.

    Examples
    --------
    >>> pos = np.array([[0.0, 0, 0], [1.0, 0, 0], [0.0, 1, 0], [1.0, 1, 0]])
    >>> r = repeatability(pos, commanded_m=[0.5, 0.5, 1.0])
    >>> round(r["rp_m"], 6), round(r["ap_m"], 6), r["n"]
    (0.707107, 1.0, 4)
    """
    p = np.atleast_2d(np.asarray(positions_m, float))
    if p.shape[1] == 2:
        p = np.column_stack([p, np.zeros(len(p))])
    if p.shape[1] != 3 or len(p) < 2:
        raise ValueError("repeatability needs two or more positions of 2 or 3 coordinates")
    c = None
    if commanded_m is not None:
        c = np.asarray(commanded_m, float)
        c = np.r_[c, 0.0] if c.size == 2 else c
    s = pose_statistics(p, c)
    return {"n": s.n, "barycentre_m": s.barycentre_m.tolist(), "l_mean_m": s.l_mean_m, "s_l_m": s.s_l_m, "rp_m": s.rp_m, "ap_m": s.ap_m}


def repeatability_by_target(target_ids, positions_m, *, commanded_m=None) -> list:
    """One :func:`repeatability` per target, in the order targets are first reached (the contract's ``targets``).

    ``commanded_m`` maps a target id to its commanded position (optional).
    """
    ids = list(target_ids)
    p = np.asarray(positions_m, float)
    order = list(dict.fromkeys(ids))
    out = []
    for t in order:
        rows = [k for k, i in enumerate(ids) if i == t]
        r = repeatability(p[rows], commanded_m=None if commanded_m is None else commanded_m.get(t))
        out.append({"id": t, **r})
    return out


@dataclass(frozen=True)
class TargetResult:
    """One target: its name, its stops' indices, its statistics and the commanded position (or None)."""

    id: str
    dwells: tuple[int, ...]
    stats: PoseStatistics
    commanded_m: np.ndarray | None = None

    def to_json(self) -> dict:
        s = self.stats
        return {
            "id": self.id, "n": s.n, "barycentre_m": [float(v) for v in s.barycentre_m],
            "l_mean_m": s.l_mean_m, "s_l_m": s.s_l_m if s.n > 1 else None, "rp_m": s.rp_m if s.n > 1 else None,
            "ap_m": s.ap_m,
            "commanded_m": None if self.commanded_m is None else [float(v) for v in self.commanded_m],
            "dwells": list(self.dwells),
        }


@dataclass(frozen=True)
class RepeatabilityResult:
    """Stops, targets and their figures for one trajectory."""

    dwells: tuple[Dwell, ...]
    labels: np.ndarray
    targets: tuple[TargetResult, ...]
    speed_m_per_s: np.ndarray
    min_dwell_s: float
    marker_id: int | None = None
    notes: tuple[str, ...] = field(default=())

    def to_json(self) -> dict:
        """``repeatability.json`` (format ``jawgauge-repeatability/1``, docs/markers.md)."""
        return {
            "format": REPEATABILITY_FORMAT,
            "targets": [t.to_json() for t in self.targets],
            "marker_id": self.marker_id,
            "n_dwells": len(self.dwells),
            "dwell_detection": {"min_dwell_s": self.min_dwell_s, "speed_limit_m_per_s": [float(v) for v in np.ravel(self.speed_m_per_s)]},
            "notes": list(self.notes),
        }

    def summary(self) -> str:
        parts = []
        for t in self.targets:
            rp = "n/a" if t.stats.n < 2 else f"{t.stats.rp_m * 1e3:.3g} mm"
            ap = "" if t.stats.ap_m is None else f", AP {t.stats.ap_m * 1e3:.3g} mm"
            parts.append(f"{t.id} (n={t.stats.n}) RP {rp}{ap}")
        return f"{len(self.dwells)} stops, {len(self.targets)} targets: " + "; ".join(parts)


def trajectory_repeatability(t_s, position_m, *, targets=None, min_dwell_s: float = 0.5, speed_m_per_s: float | None = None,
                             group_radius_m: float | None = None, marker_id: int | None = None, path=None) -> RepeatabilityResult:
    """Stops → targets → ISO 9283 RP (and AP with ``targets = (names, positions)``), targets in the order first reached.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> t = np.arange(0, 8, 0.02)
    >>> x = 0.05 * (np.floor(t) % 2) + 1e-4 * rng.standard_normal(t.size)   # 1 s at 0, 1 s at 5 cm, ...
    >>> r = trajectory_repeatability(t, np.column_stack([x, 0 * x, 0 * x]), min_dwell_s=0.5)
    >>> [(tg.id, tg.stats.n) for tg in r.targets]
    [('T1', 4), ('T2', 4)]
    """
    dwells, speed = find_dwells(t_s, position_m, min_dwell_s=min_dwell_s, speed_m_per_s=speed_m_per_s, path=path)
    names, commanded = (None, None) if targets is None else targets
    labels = group_dwells(dwells, targets_m=commanded, group_radius_m=group_radius_m)
    order = list(dict.fromkeys(int(lab) for lab in labels))  # first reached first
    notes = []
    results = []
    for lab in order:
        idx = tuple(int(i) for i in np.flatnonzero(labels == lab))
        P = np.array([dwells[i].position_m for i in idx])
        cmd = None if commanded is None else commanded[lab]
        name = f"T{len(results) + 1}" if names is None else names[lab]
        results.append(TargetResult(name, idx, pose_statistics(P, cmd), cmd))
        if len(idx) < 2:
            notes.append(f"target {name} was reached once: no repeatability (ISO 9283 asks for 30 cycles)")
    if names is not None:
        for lab, name in enumerate(names):
            if lab not in order:
                notes.append(f"commanded target {name} was never reached")
    return RepeatabilityResult(tuple(dwells), labels, tuple(results), speed, float(min_dwell_s), marker_id, tuple(notes))

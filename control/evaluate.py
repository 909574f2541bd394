"""Per-cycle tracking error (seed 000 Fig. 15) and error reduction rate (Table 3).

A cycle runs from one upward crossing of the expected trajectory's midline to
the next (every profile of :mod:`.profiles` starts on one, so cycle 1 begins at
t = 0). The error of a cycle is the mean absolute difference between the
actual jaw angle θa and the expected θe over the samples of θa inside it:
θa may be sampled at the drive rate (the simulator's truth) or at the camera's
frame times (vision), with θe interpolated to those instants.

``ERR = 1 − MAE/MAE_none`` (Table 3) compares a compensator's overall MAE with
that of no compensation on the same cycles. The first ``warmup_cycles`` are
listed but left out of the overall figure: the instrument starts at rest in
the middle of its play, and the compensators are still measuring the play.

Examples
--------
>>> import numpy as np
>>> t = np.arange(0, 4.0, 1e-3); e = 30 * np.sin(2 * np.pi * 1.0 * t)
>>> b = cycle_bounds(t, e)
>>> len(b) - 1, [round(float(t[i]), 3) for i in b[:2]]
(3, [0.0, 1.001])
>>> r = cycle_errors(t, e, t, e + 0.5, b, warmup_cycles=1)
>>> round(r["overall"], 3), len(r["per_cycle"])
(0.5, 3)
"""

from __future__ import annotations

import numpy as np

__all__ = ["cycle_bounds", "cycle_bounds_by_time", "cycle_errors", "error_reduction"]


def cycle_bounds(t_s, expected_deg, *, hysteresis: float = 0.1) -> np.ndarray:
    """Sample indices where cycles start: upward crossings of the midline of θe.

    A crossing counts only after θe has been below ``midline − hysteresis·half
    range`` since the previous one, so noise or a pause at the midline does not
    split a cycle. Index 0 starts the first cycle when θe starts at the
    midline going up. Consecutive entries bound one complete cycle, so
    ``len(bounds) - 1`` cycles are complete.
    """
    e = np.asarray(expected_deg, dtype=float)
    if e.ndim != 1 or len(e) < 3:
        raise ValueError("expected_deg must be a 1-D array of at least 3 samples")
    hi, lo = float(np.max(e)), float(np.min(e))
    mid, half = 0.5 * (hi + lo), 0.5 * (hi - lo)
    if half <= 0:
        raise ValueError("the expected trajectory does not move: no cycles")
    low = e < mid - hysteresis * half
    candidates = list(np.flatnonzero((e[:-1] < mid) & (e[1:] >= mid)) + 1)
    if abs(e[0] - mid) <= hysteresis * half and e[1] >= e[0]:
        candidates.insert(0, 0)
    starts: list[int] = []
    for i in candidates:
        if not starts or low[starts[-1] : i].any():
            starts.append(int(i))
    return np.array(starts, dtype=np.int64)


def cycle_bounds_by_time(t_s, frequency_hz: float) -> np.ndarray:
    """Sample indices where cycles of a fixed period ``1/frequency_hz`` start, counted from ``t_s[0]``.

    For a motion without a midline to cross (or to compare with a period set
    beforehand): cycle k holds the samples with ``k ≤ (t − t₀)·f < k + 1``.
    The last entry closes the last whole cycle and may be ``len(t_s)`` (the
    cycle ends with the record); the incomplete tail is left out. Feed the
    result to :func:`cycle_errors` as its ``bounds``.

    Examples
    --------
    >>> t = np.arange(0, 2.5, 0.25)
    >>> cycle_bounds_by_time(t, 1.0).tolist()
    [0, 4, 8]
    >>> cycle_bounds_by_time(t[:8], 1.0).tolist()  # the second cycle ends with the record
    [0, 4, 8]
    """
    t = np.asarray(t_s, dtype=float)
    rate = 1.0 / float(np.median(np.diff(t))) if t.size > 1 else 1.0
    # the 1e-9 keeps a sample that sits on a cycle's start (t = k/f) in that cycle
    cycle = np.floor((t - t[0]) * frequency_hz + 1e-9).astype(np.int64)
    n_full = int(np.floor((t[-1] - t[0] + 1.0 / rate) * frequency_hz + 1e-9))
    return np.searchsorted(cycle, np.arange(n_full + 1), side="left").astype(np.int64)


def cycle_errors(t_s, expected_deg, actual_t_s, actual_deg, bounds, *, warmup_cycles: int = 1, valid=None) -> dict:
    """Per-cycle MAE of θa against θe.

    Parameters
    ----------
    t_s, expected_deg : θe on the drive clock.
    actual_t_s, actual_deg : θa and its sample times (drive clock); NaN or
        ``valid == False`` samples (frames without a trustworthy edge) are
        left out.
    bounds : from :func:`cycle_bounds` or :func:`cycle_bounds_by_time`
        (indices into ``t_s``; a last entry ``len(t_s)`` closes the last cycle
        at the end of the record).
    warmup_cycles : cycles left out of ``overall``.

    Returns
    -------
    dict with ``per_cycle`` (MAE per complete cycle, degrees), ``overall``
    (mean absolute error over all samples of the cycles after the warm-up),
    ``samples`` per cycle, ``warmup_cycles``.
    """
    t = np.asarray(t_s, float)
    e = np.asarray(expected_deg, float)
    ta = np.asarray(actual_t_s, float)
    a = np.asarray(actual_deg, float)
    ok = np.isfinite(a) if valid is None else (np.asarray(valid, bool) & np.isfinite(a))
    err = np.abs(a - np.interp(ta, t, e))
    b = np.asarray(bounds)
    if len(b) < 2:
        raise ValueError("fewer than one complete cycle: record longer")
    # a bound of len(t) is the end of the record: the last cycle keeps every sample after its start
    edges = np.append(t, np.inf)[b]
    per, counts = [], []
    sel_all = np.zeros(len(ta), dtype=bool)
    for c in range(len(b) - 1):
        sel = ok & (ta >= edges[c]) & (ta < edges[c + 1])
        counts.append(int(sel.sum()))
        per.append(float(np.mean(err[sel])) if sel.any() else float("nan"))
        if c >= warmup_cycles:
            sel_all |= sel
    overall = float(np.mean(err[sel_all])) if sel_all.any() else float("nan")
    return {"per_cycle": per, "overall": overall, "samples": counts, "warmup_cycles": int(warmup_cycles)}


def error_reduction(mae_deg: float, mae_none_deg: float) -> float:
    """ERR = 1 − MAE / MAE_none (Table 3); nan when MAE_none is not positive."""
    if not (mae_none_deg > 0):
        return float("nan")
    return float(1.0 - mae_deg / mae_none_deg)

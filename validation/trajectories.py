"""A robot's end effector visiting targets with known repetition scatter: test material for repeatability.

The end effector rests at each target for ``dwell_s`` and moves to the next
in ``move_s`` along a minimum-jerk path (``10τ³ − 15τ⁴ + 6τ⁵``). Each visit
ends at the target plus a fresh repetition error (Gaussian, ``repeat_sigma_m``
per axis); what a tracker would report adds white tracking noise
(``track_sigma_m``). The attained positions are known exactly, so the ISO 9283
figures of the very positions the robot reached can be compared with what a
method recovers from the noisy trajectory, and the population's own RP
(:func:`population_rp_m`) with what a finite number of repetitions estimates.

Examples
--------
>>> tr = visit_targets([[0, 0, 0.5], [0.05, 0, 0.5]], repetitions=3, repeat_sigma_m=1e-4, seed=1)
>>> tr.attained_m.shape, tr.target_index.tolist()
((6, 3), [0, 1, 0, 1, 0, 1])
>>> round(population_rp_m(1e-3) * 1e3, 4)   # isotropic Gaussian scatter of 1 mm per axis
3.6161
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["VisitTrajectory", "visit_targets", "population_rp_m", "iso_rp_m"]


@dataclass(frozen=True)
class VisitTrajectory:
    """Sampled times, the true and the tracked positions, and each visit's attained position and target."""

    t_s: np.ndarray
    position_m: np.ndarray
    measured_m: np.ndarray
    attained_m: np.ndarray
    target_index: np.ndarray
    dwell_spans_s: np.ndarray


def _min_jerk(tau):
    return tau**3 * (10 - 15 * tau + 6 * tau * tau)


def visit_targets(targets_m, *, repetitions: int = 5, dwell_s: float = 1.0, move_s: float = 1.0, rate_hz: float = 30.0,
                  repeat_sigma_m=5e-4, track_sigma_m: float = 0.0, seed: int = 0) -> VisitTrajectory:
    """The targets visited in order (P1 → … → Pk), ``repetitions`` times.

    ``repeat_sigma_m`` is a scalar or one σ per axis (m).
    """
    rng = np.random.default_rng(seed)
    tg = np.asarray(targets_m, float).reshape(-1, 3)
    order = np.tile(np.arange(len(tg)), int(repetitions))
    sig = np.broadcast_to(np.asarray(repeat_sigma_m, float), (3,))
    attained = tg[order] + rng.normal(0.0, 1.0, (len(order), 3)) * sig
    dt = 1.0 / float(rate_hz)
    t = np.arange(0.0, len(order) * (dwell_s + move_s) - move_s + dwell_s * 1e-9, dt)
    pos = np.empty((len(t), 3))
    spans = np.empty((len(order), 2))
    for i, p in enumerate(attained):
        start = i * (dwell_s + move_s)
        spans[i] = (start, start + dwell_s)
        rest = (t >= start) & (t < start + dwell_s)
        pos[rest] = p
        if i + 1 < len(order):
            move = (t >= start + dwell_s) & (t < start + dwell_s + move_s)
            tau = _min_jerk((t[move] - start - dwell_s) / move_s)
            pos[move] = p + tau[:, None] * (attained[i + 1] - p)
    pos[t >= spans[-1, 0]] = attained[-1]
    measured = pos + rng.normal(0.0, float(track_sigma_m), pos.shape) if track_sigma_m > 0 else pos.copy()
    return VisitTrajectory(t, pos, measured, attained, order, spans)


def population_rp_m(sigma_m: float) -> float:
    """RP of an isotropic Gaussian scatter (σ per axis) about its true mean: l is Maxwell distributed.

    l̄ = 2σ√(2/π) and S_l = σ√(3 − 8/π), so RP = σ(2√(2/π) + 3√(3 − 8/π)) = 3.6161 σ.
    """
    return float(sigma_m) * (2.0 * math.sqrt(2.0 / math.pi) + 3.0 * math.sqrt(3.0 - 8.0 / math.pi))


def iso_rp_m(points_m) -> float:
    """ISO 9283 RP of a set of positions, written here apart from :mod:`jawgauge.calibration.repeatability`."""
    P = np.asarray(points_m, float)
    d = np.sqrt(((P - P.mean(axis=0)) ** 2).sum(axis=1))
    return float(d.mean() + 3.0 * math.sqrt(((d - d.mean()) ** 2).sum() / (len(d) - 1)))

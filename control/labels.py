"""Movement-stage labels ξ from the synchronised jaw angle and the motor angle.

Backlash is "the motor moves and the jaw does not" (seed §2.2): the label is
the direction in which the jaw is being driven, or 0 while it is at rest,

* ξ = +1 while the jaw moves the way positive motor motion drives it,
* ξ = −1 while it moves the other way,
* ξ = 0 while it does not move (stage I: the motor is in the play; stage II:
  the cable stretches below the jaw's breakaway; and any pause of the motor).

This is the simulator's true stage by construction, and it needs only the jaw
angle and the sign of the transmission. The jaw velocity is a central
difference over ``jaw_span_s`` (labels are made offline, so they need not be
causal); the jaw counts as moving above the larger of four times the noise of
that difference (the angle noise is estimated robustly from second
differences, which remove any smooth motion) and ``moving_fraction`` of its
typical speed.

The transmission is identified on the side: a robust least-squares fit of
``θa = a·θm + b + c·sgn(θ̇m)`` on samples where the motor moves clearly
(samples crossing the play are rejected as outliers, iteratively) gives the
gain ``a`` (its sign orients ξ), and the play width ``2|c|/|a|`` in motor
degrees that the classic inverse compensator needs.

Examples
--------
>>> import numpy as np
>>> t = np.arange(4000) * 1e-3
>>> motor = 30 * np.sin(2 * np.pi * 0.5 * t)
>>> jaw = np.empty_like(motor); j = 0.0
>>> for k, m in enumerate(motor):
...     j = min(max(j, m - 3.0), m + 3.0); jaw[k] = j
>>> xi, info = stage_labels(motor, jaw, rate_hz=1000)
>>> round(info["width_deg"], 1)
6.0
"""

from __future__ import annotations

import numpy as np

from jawgauge.robust import difference_noise_sigma, mad_sigma

__all__ = ["stage_labels", "label_agreement"]


def _noise_sigma(x: np.ndarray) -> float:
    """Robust white-noise σ from second differences (σ(Δ²x) = √6·σ)."""
    return difference_noise_sigma(x, order=2) if len(x) >= 3 else 0.0


def stage_labels(
    motor_angle_deg,
    jaw_angle_deg,
    *,
    rate_hz: float = 1000.0,
    moving_fraction: float = 0.01,
    jaw_span_s: float = 0.01,
    velocity_span_s: float = 0.02,
    min_velocity_deg_per_s: float | None = None,
):
    """Label each sample ξ ∈ {+1, −1, 0} from jaw and motor angle.

    Parameters
    ----------
    motor_angle_deg, jaw_angle_deg : 1-D arrays on the same (drive) clock.
    rate_hz : sample rate.
    moving_fraction : share of the jaw's typical speed (95th percentile of
        |θ̇a|) above which it counts as moving (the threshold is never below
        four times the noise of the velocity estimate).
    jaw_span_s : span of the central difference for the jaw velocity.
    velocity_span_s : span of the difference used to tell the motor's direction.
    min_velocity_deg_per_s : |θ̇m| above which a sample counts as clearly
        moving when the levels are estimated (default: 10 % of the 95th
        percentile of |θ̇m|).

    Returns
    -------
    xi : int array (−1, 0, +1)
    info : dict with ``gain``, ``offset_deg``, ``level_pos_deg``,
        ``level_neg_deg``, ``width_deg``, ``tol_deg``, ``noise_deg``.
    """
    m = np.asarray(motor_angle_deg, dtype=float)
    j = np.asarray(jaw_angle_deg, dtype=float)
    if m.shape != j.shape or m.ndim != 1:
        raise ValueError("motor and jaw angle must be 1-D arrays of equal length")
    if len(m) < 10:
        raise ValueError("need at least 10 samples to label movement stages")
    h = max(1, int(round(velocity_span_s * rate_hz)))
    vel = np.empty_like(m)
    vel[h:] = (m[h:] - m[:-h]) * (rate_hz / h)
    vel[:h] = vel[h] if len(m) > h else 0.0
    vmin = min_velocity_deg_per_s
    if vmin is None:
        vmin = 0.1 * float(np.percentile(np.abs(vel), 95))
    moving = np.abs(vel) > vmin
    if (vel > vmin).sum() < 5 or (vel < -vmin).sum() < 5:
        raise ValueError("the motor must move clearly in both directions to label stages")
    noise = _noise_sigma(j)
    steps = np.abs(np.diff(j))
    steps = steps[steps > 0]
    if steps.size:
        # a quantised encoder: its rounding noise q/√12 is a floor that the
        # second differences (mostly zero between counts) do not see
        noise = max(noise, float(np.min(steps)) / np.sqrt(12.0))
    # jaw = gain·motor + offset + half·σ on engaged samples, σ = motor direction;
    # samples crossing the play are outliers of this fit and are dropped in turn
    keep = moving.copy()
    sigma_dir = np.sign(vel)
    for _ in range(4):
        A = np.column_stack([m[keep], np.ones(keep.sum()), sigma_dir[keep]])
        (gain, offset, half), *_ = np.linalg.lstsq(A, j[keep], rcond=None)
        r = j - (gain * m + offset + half * sigma_dir)
        rk = r[keep]
        spread = mad_sigma(rk)
        keep = moving & (np.abs(r) <= max(3.0 * spread, 4.0 * noise, 1e-9))
        if keep.sum() < 10:
            break
    lp, ln = float(half), float(-half)
    width = abs(lp - ln)
    # the jaw's velocity (central difference: labels are made offline) and the
    # threshold above which it counts as moving: noise of the difference, or a
    # small share of the jaw's typical speed, whichever is larger
    hj = max(1, int(round(jaw_span_s * rate_hz / 2)))
    vj = np.zeros_like(j)
    vj[hj:-hj] = (j[2 * hj :] - j[: -2 * hj]) * (rate_hz / (2 * hj))
    vj[:hj], vj[-hj:] = vj[hj], vj[-hj - 1]
    sigma_v = np.sqrt(2.0) * noise * rate_hz / (2 * hj)
    v_thr = max(4.0 * sigma_v, moving_fraction * float(np.percentile(np.abs(vj), 95)))
    direction_sign = 1 if gain >= 0 else -1
    xi = np.where(np.abs(vj) > v_thr, direction_sign * np.sign(vj), 0).astype(np.int64)
    tol = float(v_thr)
    info = {
        "gain": float(gain),
        "offset_deg": float(offset),
        "level_pos_deg": lp,
        "level_neg_deg": ln,
        "width_deg": float(width / abs(gain)) if gain != 0 else float("nan"),
        "gap_width_deg": float(width),
        "jaw_velocity_threshold_deg_per_s": float(tol),
        "noise_deg": noise,
        "shares": {str(k): float(np.mean(xi == k)) for k in (-1, 0, 1)},
    }
    return xi, info


def label_agreement(xi, true_stage) -> dict:
    """Share of samples where the labels equal the simulator's true stages.

    Returns ``overall`` and, per true stage, the share labelled the same.
    """
    xi = np.asarray(xi)
    st = np.asarray(true_stage)
    out = {"overall": float(np.mean(xi == st))}
    for k in (-1, 0, 1):
        sel = st == k
        out[str(k)] = float(np.mean(xi[sel] == k)) if sel.any() else float("nan")
    return out

"""Movement-stage labels ξ from the synchronised jaw angle and the motor angle.

Backlash is "the motor moves and the jaw does not" (seed §2.2): the label is
the direction in which the jaw is being driven, or 0 while it is at rest,

* ξ = +1 while the jaw moves the way positive motor motion drives it,
* ξ = −1 while it moves the other way,
* ξ = 0 while it does not move (stage I: the motor is in the play; stage II:
  the cable stretches below the jaw's breakaway; and any pause of the motor).

This is the simulator's true stage by construction. Two ways to tell it:

``method="strokes"`` (default)
    The motor's turning points (:func:`~.features.turning_points`) cut the
    run into strokes. In each stroke the jaw rests until it leaves its rest
    level (the stroke's lowest point in the driven direction) by more than
    the larger of 1.5 encoder counts and 6σ of its noise; the engagement is
    dated back to the last sample at that rest level (within half a count or
    2σ). From there on the jaw is driven, ξ = s, wherever the motor moves:
    its travel over ``motor_span_s`` (centred, cut at the stroke's ends)
    exceeds the encoder's count and noise; where it stands, ξ = 0. For a jaw
    angle whose white noise exceeds its count (a camera's), the departure must
    also clear the spread of the stroke's noisy samples (≈ 2√(2 ln n)·σ + 2σ) and the
    rest level is the resting stretch's median, not its lowest sample. A
    position criterion resolves the engagement to about one count of the jaw
    encoder, and the motor's (finer) encoder tells its pauses.
``method="velocity"``
    The jaw velocity, a central difference over ``jaw_span_s`` (labels are
    made offline, so they need not be causal), against the larger of four
    times the noise of that difference and ``moving_fraction`` of its typical
    speed. A coarse encoder forces a long span and a high threshold, and then
    every slow stretch of the jaw reads as rest: with the MRD bench's 0.09°
    per count this labeller's own B→N error is ≈ 9 % against the simulator's
    true stage, the stroke labeller's ≈ 0 % (benchmarks/bench_sessions.py).

Either way the transmission is identified on the side: a robust
least-squares fit of ``θa = a·θm + b + c·sgn(θ̇m)`` on samples where the
motor moves clearly (samples crossing the play are rejected as outliers,
iteratively) gives the gain ``a`` (its sign orients ξ), and the play width
``2|c|/|a|`` in motor degrees that the classic inverse compensator needs.

Examples
--------
>>> import numpy as np
>>> t = np.arange(4000) * 1e-3
>>> motor = 30 * np.sin(2 * np.pi * 0.5 * t)
>>> jaw = np.empty_like(motor); j = 0.0
>>> for k, m in enumerate(motor):
...     j = min(max(j, m - 3.0), m + 3.0); jaw[k] = j
>>> xi, info = stage_labels(motor, jaw, rate_hz=1000)
>>> round(info["width_deg"], 1), info["method"]
(6.0, 'strokes')
"""

from __future__ import annotations

import numpy as np

from jawgauge.robust import difference_noise_sigma, mad_sigma

from .features import turning_points

__all__ = ["LABEL_METHODS", "stage_labels", "label_agreement", "label_floor"]

LABEL_METHODS = ("strokes", "velocity")


def _noise_sigma(x: np.ndarray) -> float:
    """Robust white-noise σ from second differences (σ(Δ²x) = √6·σ)."""
    return difference_noise_sigma(x, order=2) if len(x) >= 3 else 0.0


def _quantum(x: np.ndarray) -> float:
    """The smallest non-zero step between samples (an encoder's count; ≈ 0 for continuous data)."""
    steps = np.abs(np.diff(x))
    steps = steps[steps > 0]
    return float(np.min(steps)) if steps.size else 0.0


def encoder_noise(x: np.ndarray) -> tuple[float, float]:
    """``(σ, q)``: the white noise of an angle signal and its quantum (the count).

    A quantised encoder's rounding noise q/√12 is a floor that the second
    differences (mostly zero between counts) do not see.
    """
    q = _quantum(x)
    return max(_noise_sigma(x), q / np.sqrt(12.0)), q


def _motor_velocity(m: np.ndarray, rate_hz: float, span_s: float) -> np.ndarray:
    """Backward difference over ``span_s`` (the first samples repeat the first full one)."""
    h = max(1, int(round(span_s * rate_hz)))
    vel = np.empty_like(m)
    vel[h:] = (m[h:] - m[:-h]) * (rate_hz / h)
    vel[:h] = vel[h] if len(m) > h else 0.0
    return vel


def _transmission(m, j, vel, vmin, noise):
    """``(gain, offset, half)`` of ``jaw = gain·motor + offset + half·sgn(θ̇m)`` on samples moving faster than ``vmin``.

    Samples crossing the play are outliers of this fit and are dropped in turn.
    """
    moving = np.abs(vel) > vmin
    keep = moving.copy()
    sigma_dir = np.sign(vel)
    for _ in range(4):
        A = np.column_stack([m[keep], np.ones(keep.sum()), sigma_dir[keep]])
        (gain, offset, half), *_ = np.linalg.lstsq(A, j[keep], rcond=None)
        r = j - (gain * m + offset + half * sigma_dir)
        spread = mad_sigma(r[keep])
        keep = moving & (np.abs(r) <= max(3.0 * spread, 4.0 * noise, 1e-9))
        if keep.sum() < 10:
            break
    return float(gain), float(offset), float(half)


def stage_labels(
    motor_angle_deg,
    jaw_angle_deg,
    *,
    rate_hz: float = 1000.0,
    method: str = "strokes",
    moving_fraction: float = 0.01,
    jaw_span_s: float = 0.01,
    velocity_span_s: float = 0.02,
    min_velocity_deg_per_s: float | None = None,
    motor_span_s: float = 0.05,
    departure_counts: float = 1.5,
    jaw_noise_deg: float | None = None,
):
    """Label each sample ξ ∈ {+1, −1, 0} from jaw and motor angle.

    Parameters
    ----------
    motor_angle_deg, jaw_angle_deg : 1-D arrays on the same (drive) clock.
    rate_hz : sample rate.
    method : ``"strokes"`` (default) or ``"velocity"`` (see the module docstring).
    moving_fraction : (velocity) share of the jaw's typical speed (95th
        percentile of |θ̇a|) above which it counts as moving (the threshold is
        never below four times the noise of the velocity estimate).
    jaw_span_s : (velocity) span of the central difference for the jaw velocity.
    velocity_span_s : span of the difference used to tell the motor's direction
        for the transmission fit.
    min_velocity_deg_per_s : |θ̇m| above which a sample counts as clearly
        moving when the transmission is fitted (default: 10 % of the 95th
        percentile of |θ̇m|).
    motor_span_s : (strokes) span of the motor's travel that tells whether it moves.
    departure_counts : (strokes) the jaw has left its rest level once it is
        this many counts of its encoder above it (and 6σ of its noise).
    jaw_noise_deg : the jaw angle's noise where it is known better than from
        the samples given (a camera's jaw angle interpolated onto the drive
        clock is smooth between frames; give the noise of the frames).

    Returns
    -------
    xi : int array (−1, 0, +1)
    info : dict with ``method``, ``gain``, ``offset_deg``, ``level_pos_deg``,
        ``level_neg_deg``, ``width_deg``, ``gap_width_deg``, ``noise_deg``,
        ``shares``, and the method's own thresholds.

    Raises
    ------
    ValueError
        For arrays of different shapes, fewer than 10 samples, or a motor that
        does not move clearly in both directions.
    """
    m = np.asarray(motor_angle_deg, dtype=float)
    j = np.asarray(jaw_angle_deg, dtype=float)
    if method not in LABEL_METHODS:
        raise ValueError(f"method must be one of {', '.join(LABEL_METHODS)}")
    if m.shape != j.shape or m.ndim != 1:
        raise ValueError("motor and jaw angle must be 1-D arrays of equal length")
    if len(m) < 10:
        raise ValueError("need at least 10 samples to label movement stages")
    vel = _motor_velocity(m, rate_hz, velocity_span_s)
    vmin = min_velocity_deg_per_s
    if vmin is None:
        vmin = 0.1 * float(np.percentile(np.abs(vel), 95))
    if (vel > vmin).sum() < 5 or (vel < -vmin).sum() < 5:
        raise ValueError("the motor must move clearly in both directions to label stages")
    noise, q_jaw = encoder_noise(j)
    if jaw_noise_deg is not None:
        noise = max(noise, float(jaw_noise_deg))
    gain, offset, half = _transmission(m, j, vel, vmin, noise)
    direction_sign = 1 if gain >= 0 else -1
    if method == "velocity":
        xi, own = _velocity_labels(j, direction_sign, rate_hz=rate_hz, noise=noise, jaw_span_s=jaw_span_s, moving_fraction=moving_fraction)
    else:
        xi, own = _stroke_labels(m, j, direction_sign, rate_hz=rate_hz, noise=noise, q_jaw=q_jaw, motor_span_s=motor_span_s, departure_counts=departure_counts)
    width = abs(2.0 * half)
    info = {
        "method": method,
        "gain": gain,
        "offset_deg": offset,
        "level_pos_deg": half,
        "level_neg_deg": -half,
        "width_deg": float(width / abs(gain)) if gain != 0 else float("nan"),
        "gap_width_deg": float(width),
        "noise_deg": float(noise),
        **own,
        "shares": {str(k): float(np.mean(xi == k)) for k in (-1, 0, 1)},
    }
    return xi, info


def _velocity_labels(j, direction_sign, *, rate_hz, noise, jaw_span_s, moving_fraction):
    """ξ from the jaw's central-difference velocity against a noise and typical-speed threshold."""
    hj = max(1, int(round(jaw_span_s * rate_hz / 2)))
    vj = np.zeros_like(j)
    if len(j) > 2 * hj:
        vj[hj:-hj] = (j[2 * hj :] - j[: -2 * hj]) * (rate_hz / (2 * hj))
        vj[:hj], vj[-hj:] = vj[hj], vj[-hj - 1]
    sigma_v = np.sqrt(2.0) * noise * rate_hz / (2 * hj)
    v_thr = max(4.0 * sigma_v, moving_fraction * float(np.percentile(np.abs(vj), 95)))
    xi = np.where(np.abs(vj) > v_thr, direction_sign * np.sign(vj), 0).astype(np.int64)
    return xi, {"jaw_velocity_threshold_deg_per_s": float(v_thr)}


def _stroke_labels(m, j, direction_sign, *, rate_hz, noise, q_jaw, motor_span_s, departure_counts):
    """ξ per motor stroke: 0 until the jaw leaves its rest level, then s wherever the motor moves."""
    n = len(m)
    sigma_m, q_m = encoder_noise(m)
    turn_deadband = max(2.5 * q_m, 6.0 * sigma_m, 1e-9)
    turns, _, dirs = turning_points(m, turn_deadband)
    depart = max(departure_counts * q_jaw, 6.0 * noise, 1e-9)
    at_rest = max(0.5 * q_jaw, 2.0 * noise)
    move_thr = max(0.99 * q_m, 4.0 * np.sqrt(2.0) * sigma_m, 1e-9)
    h = max(1, int(round(motor_span_s * rate_hz / 2)))
    xi = np.zeros(n, dtype=np.int64)
    bounds = np.r_[turns, n]
    engaged_strokes = 0
    noisy = noise > 0.5 * q_jaw  # white noise above the jaw's count (a camera), not an encoder resting on a count
    for a, b, s in zip(bounds[:-1], bounds[1:], dirs):
        seg = s * direction_sign * j[a:b]
        i_rest = int(np.argmin(seg))
        rise = seg[i_rest:] - seg[i_rest]
        if noisy:
            # the lowest of n noisy samples lies ≈ √(2 ln n)·σ below the rest level, and the
            # highest as far above it: a departure must clear that spread as well
            up = np.flatnonzero(rise > max(depart, (2.0 * np.sqrt(2.0 * np.log(max(b - a, 2))) + 2.0) * noise))
        else:  # a rest on one encoder count has no such spread
            up = np.flatnonzero(rise > depart)
        if not up.size:
            continue  # the motor turned inside the play: the jaw never moved
        # dated back to the last sample at the rest level: for a noisy angle the resting stretch's median, not its lowest sample
        level = float(np.median(rise[: up[0]])) if noisy else 0.0
        still = np.flatnonzero(rise[: up[0]] <= level + at_rest)
        k0 = a + i_rest + (int(still[-1]) + 1 if still.size else 0)
        k = np.arange(k0, b)
        lo, hi = np.maximum(k - h, a), np.minimum(k + h, b - 1)
        xi[k0:b] = np.where(s * (m[hi] - m[lo]) > move_thr, s, 0)
        engaged_strokes += 1
    own = {
        "strokes": int(len(turns)),
        "engaged_strokes": engaged_strokes,
        "departure_deg": float(depart),
        "motor_moving_deg": float(move_thr),
        "motor_turn_deadband_deg": float(turn_deadband),
    }
    return xi, own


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


#: per method, the labeller's own choices that the encoders' resolution leaves
#: open, each moved to either end of its defensible range (see :func:`label_floor`)
FLOOR_VARIANTS = {
    "strokes": ({"departure_counts": 0.75}, {"departure_counts": 3.0}, {"motor_span_s": 0.025}, {"motor_span_s": 0.1}),
    "velocity": ({"jaw_span_factor": 0.5}, {"jaw_span_factor": 2.0}, {"moving_fraction": 0.005}, {"moving_fraction": 0.02}),
}


def label_floor(motor_angle_deg, jaw_angle_deg, direction, xi=None, *, rate_hz: float = 1000.0, **label_params) -> dict:
    """How precisely the labels themselves are known: Table 2 of equally defensible labels against these.

    Where the stage boundary lies within the encoders' resolution is a choice
    of the labeller (how many counts make a departure, over how long the motor
    must move). Each choice of :data:`FLOOR_VARIANTS` is moved to the other
    end of its range; the share of samples whose class (normal in direction
    s, or not) then changes is a rate no classifier can be judged below. Per
    rate the mean over the variants is returned, in the shape of
    :func:`~.stage.error_rates` (``B->N``/``N->B`` × ``positive``/``negative``),
    with the variants listed under ``variants``.

    Examples
    --------
    >>> t = np.arange(8000) * 1e-3
    >>> m = 30 * np.sin(2 * np.pi * 0.5 * t)
    >>> jaw = np.round(np.clip(m, -27, 27) / 0.09) * 0.09  # a coarse jaw encoder
    >>> d = np.where(np.cos(2 * np.pi * 0.5 * t) >= 0, 1, -1)
    >>> fl = label_floor(m, jaw, d)
    >>> sorted(fl), 0 <= fl["B->N"]["positive"] < 0.1
    (['B->N', 'N->B', 'variants'], True)
    """
    from .stage import error_rates, normal_target

    if xi is None:
        xi, _ = stage_labels(motor_angle_deg, jaw_angle_deg, rate_hz=rate_hz, **label_params)
    base = normal_target(xi, direction)
    variants = FLOOR_VARIANTS[label_params.get("method", "strokes")]
    rows = []
    for variant in variants:
        params = {**label_params, **variant}
        if "jaw_span_factor" in params:
            params["jaw_span_s"] = params.get("jaw_span_s", 0.01) * params.pop("jaw_span_factor")
        alt, _ = stage_labels(motor_angle_deg, jaw_angle_deg, rate_hz=rate_hz, **params)
        rows.append(error_rates(base, normal_target(alt, direction), direction))
    with np.errstate(all="ignore"):
        out = {kind: {name: _nanmean([r[kind][name] for r in rows]) for name in ("positive", "negative")} for kind in ("B->N", "N->B")}
    out["variants"] = [dict(v) for v in variants]
    return out


def _nanmean(values) -> float:
    v = np.asarray(values, dtype=float)
    return float(np.mean(v[np.isfinite(v)])) if np.isfinite(v).any() else float("nan")

"""The effect vocabulary (docs/diagnosis.md) and the physics operators that define it.

One implementation of each effect, shared by the plant simulator
(:mod:`jawgauge.control.plant`, which runs them inside its closed loop) and by
the discrepancy diagnosis (which fits them to recorded data):

============================  ==================================================
effect (parameter)            operator
============================  ==================================================
``backlash`` (width_deg)      :func:`play_operator`: the jaw follows the motor
                              only after the motor has travelled the width
``coulomb_friction``          :func:`coulomb_current`: the current gains ±F with
(current_A)                   the sign of the jaw velocity
``cable_elasticity``          :func:`second_order_lag`: the jaw follows the
(natural_hz)                  motor through a spring
``time_delay`` (delay_s)      :func:`delay_signal`: the measured jaw angle is the
                              true one, late by the delay
``hysteresis``                :func:`bouc_wen`: Bouc–Wen (n = 1) smooth lag that
(amplitude_deg)               saturates at the amplitude, no dead band
``scale_error`` (gain)        jaw = gain × motor (:func:`scale_signal`)
``none``                      nothing beyond the noise
============================  ==================================================

All operators are pure functions over sampled signals (degrees, seconds,
amperes); they never modify their inputs.

The vocabulary itself (each effect's name, parameter and unit, accepted range,
the channels it shows in and what it does) is one registry,
:data:`EFFECT_REGISTRY`; :data:`EFFECTS` and :data:`EFFECT_RANGES` are views of
it, and the discrepancy diagnosis (:mod:`jawgauge.calibration.discrepancy`)
takes its candidates from it.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np
from scipy import signal as _signal

from jawgauge.io import InputError

__all__ = [
    "EffectSpec",
    "EFFECT_REGISTRY",
    "EFFECT_NAMES",
    "EFFECTS",
    "EFFECT_RANGES",
    "TRANSMISSION_ORDER",
    "Effect",
    "parse_effect",
    "parse_name_value",
    "play_operator",
    "play_step",
    "bouc_wen",
    "bouc_wen_step",
    "second_order_lag",
    "delay_signal",
    "coulomb_current",
    "scale_signal",
]

@dataclass(frozen=True)
class EffectSpec:
    """One entry of the effect vocabulary (docs/diagnosis.md, "The effect vocabulary").

    Attributes
    ----------
    name : the effect's name.
    param : the name of its one parameter, with the unit in it (``"value"`` for ``none``).
    unit : the parameter's unit (``"1"``: dimensionless).
    range : accepted closed range ``(low, high)`` of the parameter.
    channels : the channels of a recording the effect shows in, the main one
        first: ``"angle"`` (the jaw angle against the motor) and ``"current"``
        (the motor current; an effect that makes the jaw move unlike the motor
        moves the jaw's share of the current with it).
    description : what it does to the data.
    """

    name: str
    param: str
    unit: str
    range: tuple
    channels: tuple
    description: str


#: The vocabulary, in its order (the diagnosis tries candidates in this order). The
#: ranges are the physically sensible span for a surgical cable-pulley instrument driven at 1 kHz.
EFFECT_REGISTRY = {
    spec.name: spec
    for spec in (
        EffectSpec("backlash", "width_deg", "deg", (0.0, 30.0), ("angle", "current"),  # jaw travel lost at a reversal
                   "after each reversal the motor travels the width before the jaw moves (play operator); "
                   "while disengaged, the jaw's share of the current is absent"),
        EffectSpec("coulomb_friction", "current_A", "A", (0.0, 5.0), ("current",),  # extra motor current
                   "the current gains ±F with the sign of the jaw velocity; with a rigid cable the angles are unchanged"),
        EffectSpec("cable_elasticity", "natural_hz", "Hz", (0.05, 200.0), ("angle", "current"),  # above ~200 Hz the cable is rigid at 1 kHz
                   "the jaw follows the motor through a spring: the jaw's own inertia and viscous load make a "
                   "second-order lag whose gain and phase depend on frequency"),
        EffectSpec("time_delay", "delay_s", "s", (0.0, 1.0), ("angle",),
                   "the measured jaw angle is the true one, late by a fixed delay; the current is not delayed"),
        EffectSpec("hysteresis", "amplitude_deg", "deg", (0.0, 20.0), ("angle", "current"),
                   "Bouc–Wen (n = 1): after a reversal the jaw lags smoothly and saturates at the amplitude, with no dead band"),
        EffectSpec("scale_error", "gain", "1", (0.5, 2.0), ("angle",),
                   "jaw = gain × motor: a wrong transmission ratio (a pulley radius off)"),
        EffectSpec("none", "value", "", (0.0, 0.0), (), "nothing is missing beyond the noise"),
    )
}

#: the effects of the vocabulary (without "none"), in the registry's order.
EFFECT_NAMES = tuple(n for n in EFFECT_REGISTRY if n != "none")

#: effect name -> the name of its one parameter (a view of :data:`EFFECT_REGISTRY`); "none" not included.
EFFECTS = {n: EFFECT_REGISTRY[n].param for n in EFFECT_NAMES}

#: accepted closed range (low, high) of each effect's parameter, "none" included (a view of :data:`EFFECT_REGISTRY`).
EFFECT_RANGES = {n: spec.range for n, spec in EFFECT_REGISTRY.items()}


#: The one order of operations, shared by the plant simulator and the diagnosis: the effects in
#: the order the motion passes them from the motor to the observer. The clearance (``backlash``)
#: sits at the motor (gearhead, drum key), the Bouc–Wen element (``hysteresis``) between drum and
#: cable, the ratio (``scale_error``) where the cable leaves the drum; the jaw's friction
#: (``coulomb_friction``) stretches the cable and the jaw follows through it
#: (``cable_elasticity``); the observer sees the jaw late (``time_delay``). Widths and amplitudes
#: are therefore motor-side (jaw-equivalent) values, scaled by the ratio after them.
TRANSMISSION_ORDER = ("backlash", "hysteresis", "scale_error", "coulomb_friction", "cable_elasticity", "time_delay")
assert set(TRANSMISSION_ORDER) == set(EFFECT_NAMES)


def _vocabulary() -> str:
    return ", ".join(f"{k}=<{v}>" for k, v in EFFECTS.items()) + ", none"


def parse_name_value(text: str, params, *, what: str = "effect", vocabulary: str | None = None) -> tuple[str, float]:
    """``"NAME=VALUE"`` → ``(NAME, float(VALUE))``, NAME one of ``params`` (name → its parameter).

    The one parser of the NAME=VALUE options: the instrument's effects
    (:func:`parse_effect`), the arm's (:func:`jawgauge.control.arm.parse_arm_effect`)
    and the drifting play's fields. ``what`` names the thing in messages,
    ``vocabulary`` (default: every ``name=<param>``) is the list the fix offers.

    Raises
    ------
    jawgauge.io.InputError
        (a ValueError) without ``=``, for an unknown name, or a value that is not a number.

    Examples
    --------
    >>> parse_name_value("backlash=2.5", EFFECTS)
    ('backlash', 2.5)
    """
    vocabulary = vocabulary or ", ".join(f"{k}=<{v}>" for k, v in params.items())
    s = str(text).strip()
    name, eq, value = s.partition("=")
    name, value = name.strip(), value.strip()
    if not eq:
        fix = f"write {s}=<{params[s]}>" if s in params else f"write NAME=VALUE with NAME one of: {vocabulary}"
        raise InputError(None, f"{what} {text!r} has no value", fix)
    if name not in params:
        raise InputError(None, f"unknown {what} {name!r} in {text!r}", f"use one of: {vocabulary}")
    try:
        v = float(value)
    except ValueError:
        raise InputError(None, f"{what} {name}: value {value!r} is not a number",
                         f"write {name}=<{params[name]}> with a number, e.g. {name}=1.0") from None
    return name, v


@dataclass(frozen=True)
class Effect:
    """One effect of the vocabulary with its parameter value.

    Parameters
    ----------
    name : str
        One of :data:`EFFECT_REGISTRY` (``"none"`` included).
    value : float
        The effect's parameter in the unit its name says
        (``EFFECT_REGISTRY[name].param``), within its range.

    Examples
    --------
    >>> Effect("backlash", 2.5).param
    'width_deg'
    """

    name: str
    value: float

    def __post_init__(self):
        if self.name not in EFFECT_REGISTRY:
            raise InputError(
                None,
                f"unknown effect {self.name!r}",
                f"use one of: {_vocabulary()}",
            )
        try:
            value = float(self.value)
        except (TypeError, ValueError):
            raise InputError(None, f"effect {self.name}: value {self.value!r} is not a number",
                             f"give a number, e.g. {self.name}=1.0") from None
        object.__setattr__(self, "value", value)
        lo, hi = EFFECT_REGISTRY[self.name].range
        if not math.isfinite(value) or not (lo <= value <= hi):
            unit = self.param
            raise InputError(
                None,
                f"effect {self.name}: {unit} = {self.value!r} is outside [{lo:g}, {hi:g}]",
                f"give {self.name}=<{unit}> with {lo:g} <= {unit} <= {hi:g}",
            )

    @property
    def param(self) -> str:
        """Name of the parameter (with unit), e.g. ``'width_deg'``."""
        return EFFECT_REGISTRY[self.name].param

    def to_dict(self) -> dict:
        return {"effect": self.name, self.param: self.value}

    def __str__(self) -> str:
        return "none" if self.name == "none" else f"{self.name}={self.value:g}"


def parse_effect(text: str) -> Effect:
    """Parse ``"NAME=VALUE"`` (e.g. ``"backlash=2.5"``) or ``"none"``.

    Raises
    ------
    jawgauge.io.InputError
        (a ValueError) naming the vocabulary when the name or value is bad.

    Examples
    --------
    >>> parse_effect("time_delay=0.02")
    Effect(name='time_delay', value=0.02)
    >>> parse_effect("none")
    Effect(name='none', value=0.0)
    """
    if str(text).strip() == "none":
        return Effect("none", 0.0)
    return Effect(*parse_name_value(text, EFFECTS, what="effect", vocabulary=_vocabulary()))


# ----------------------------------------------------------------- operators
def _as_1d(x, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"{what} must be a 1-D array, got shape {a.shape}")
    return a


def play_step(y_prev: float, x: float, half_width: float) -> float:
    """One step of the play operator: keep ``y`` unless ``x`` drags it along."""
    if x - half_width > y_prev:
        return x - half_width
    if x + half_width < y_prev:
        return x + half_width
    return y_prev


def play_operator(x_deg, width_deg, initial_deg: float | None = None) -> np.ndarray:
    """Backlash (play, dead band) operator.

    The output stays put until the input has travelled the whole width after a
    reversal, then follows it at a distance of half the width:
    ``y[k] = clip(y[k-1], x[k] - w/2, x[k] + w/2)``.

    Parameters
    ----------
    x_deg : (N,) array
        Input (motor, jaw-equivalent), degrees.
    width_deg : float or (N,) array
        Total play ``w`` >= 0: the motor travel lost at each reversal; an array
        gives a width that changes sample by sample (``w[k]`` in the clip).
    initial_deg : float, optional
        Output before the first sample (clipped into the band around
        ``x_deg[0]``); by default ``x_deg[0]``, i.e. centred in the play.

    Returns
    -------
    y_deg : (N,) array

    Examples
    --------
    >>> play_operator([0, 1, 2, 1, 0], 2.0).tolist()
    [0.0, 0.0, 1.0, 1.0, 1.0]
    """
    x = _as_1d(x_deg, "x_deg")
    w = np.asarray(width_deg, dtype=float)
    if w.ndim > 1 or (w.ndim == 1 and w.shape != x.shape) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"width_deg must be >= 0, a number or one per sample of x_deg, got {width_deg!r}")
    if x.size == 0:
        return x.copy()
    half = 0.5 * np.broadcast_to(w, x.shape)
    y0 = x[0] if initial_deg is None else float(initial_deg)
    y = min(max(y0, x[0] - half[0]), x[0] + half[0])
    out = np.empty_like(x)
    # A scalar loop over plain floats: ~10 ms per 60 000 samples, fast enough to
    # sit inside scipy.optimize; the recursion has no closed vectorised form.
    for k, (xk, h) in enumerate(zip(x.tolist(), half.tolist())):
        if xk - h > y:
            y = xk - h
        elif xk + h < y:
            y = xk + h
        out[k] = y
    return out


def bouc_wen_step(z: float, dx: float, amplitude: float, shape: float) -> float:
    """Advance the Bouc–Wen (n = 1) lag ``z`` by an input increment ``dx``.

    ``dz = A·dx − β·|dx|·z − γ·dx·|z|`` with ``A = shape`` and
    ``β = γ = shape / (2·amplitude)``: while loading (``dx·z > 0``)
    ``dz = A·dx·(1 − |z|/amplitude)`` saturates at ±amplitude; while unloading
    ``dz = A·dx``. With ``0 < shape < 1`` the output ``x − z`` always moves
    (slope ≥ 1 − shape): no dead band. Exact for a linear input over the step.
    """
    if dx == 0.0 or amplitude <= 0.0:
        return z
    s = 1.0 if dx > 0 else -1.0
    rem = abs(dx)
    if s * z < 0.0:  # unloading: linear until z crosses zero
        need = -s * z / shape  # input travel that brings z to 0
        if rem <= need:
            return z + shape * dx
        z = 0.0
        rem -= need
    # loading from z towards s·amplitude: exponential in the input travel
    target = s * amplitude
    return target - (target - z) * math.exp(-shape * rem / amplitude)


def bouc_wen(t_s, x_deg, amplitude_deg: float, *, shape: float = 0.5, initial_lag_deg: float = 0.0) -> np.ndarray:
    """Bouc–Wen (n = 1) hysteresis: a smooth lag that saturates at the amplitude.

    Returns ``y = x − z`` where the lag ``z`` obeys :func:`bouc_wen_step`.
    Rate independent (``t_s`` only checks the length and keeps the signature of
    the other operators). After a reversal the output turns at once with slope
    ``1 − shape`` (no dead band), the lag crosses zero and approaches
    ``∓amplitude`` exponentially in the input travel (scale
    ``amplitude/shape``).

    Parameters
    ----------
    t_s : (N,) array
        Sample times (unused by the physics, must match ``x_deg``).
    x_deg : (N,) array
        Input (motor, jaw-equivalent), degrees.
    amplitude_deg : float
        Saturated lag, degrees (>= 0).
    shape : float
        ``A`` in (0, 1): the share of a reversal's input travel taken up as lag.
    initial_lag_deg : float
        ``z`` before the first sample.

    Examples
    --------
    >>> x = np.r_[np.linspace(0, 40, 401), np.linspace(40, 0, 401)]
    >>> y = bouc_wen(np.arange(x.size), x, 2.0)
    >>> round(float(x[400] - y[400]), 3)  # saturated lag after a long sweep
    2.0
    """
    x = _as_1d(x_deg, "x_deg")
    if np.asarray(t_s).shape != x.shape:
        raise ValueError("t_s and x_deg must have the same shape")
    a = float(amplitude_deg)
    if not math.isfinite(a) or a < 0:
        raise ValueError(f"amplitude_deg must be >= 0, got {amplitude_deg!r}")
    if not (0.0 < shape < 1.0):
        raise ValueError(f"shape must be in (0, 1), got {shape!r}")
    if x.size == 0 or a == 0.0:
        return x.copy()
    z = float(initial_lag_deg)
    out = np.empty_like(x)
    xs = x.tolist()
    prev = xs[0]
    for k, xk in enumerate(xs):
        z = bouc_wen_step(z, xk - prev, a, shape)
        prev = xk
        out[k] = xk - z
    return out


def second_order_lag(t_s, x_deg, natural_hz: float, damping_ratio: float) -> np.ndarray:
    """Cable elasticity: the jaw follows the motor through a spring.

    ``ÿ + 2ζω·ẏ + ω²·y = ω²·x`` with ``ω = 2π·natural_hz`` (jaw inertia on a
    cable spring with a viscous load on the jaw), starting at rest at ``x[0]``.
    Exact for an input that is linear between samples (first-order hold);
    ``t_s`` must be increasing. Uniform sampling is filtered in one vectorised
    pass (``lfilter``); uneven sampling steps the two modes in closed form
    (a scalar loop, ≈ 2 µs per sample).

    Examples
    --------
    >>> t = np.arange(0, 20, 1e-3)
    >>> y = second_order_lag(t, np.ones_like(t), 2.0, 0.5)
    >>> round(float(y[-1]), 6)
    1.0
    """
    t = _as_1d(t_s, "t_s")
    x = _as_1d(x_deg, "x_deg")
    if t.shape != x.shape:
        raise ValueError("t_s and x_deg must have the same shape")
    if not (natural_hz > 0 and math.isfinite(natural_hz)):
        raise ValueError(f"natural_hz must be > 0, got {natural_hz!r}")
    if not (damping_ratio >= 0 and math.isfinite(damping_ratio)):
        raise ValueError(f"damping_ratio must be >= 0, got {damping_ratio!r}")
    if x.size < 2:
        return x.copy()
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise ValueError("t_s must be strictly increasing")
    w = 2.0 * math.pi * natural_hz
    A = np.array([[0.0, 1.0], [-w * w, -2.0 * damping_ratio * w]])
    B = np.array([[0.0], [w * w]])
    C = np.array([[1.0, 0.0]])
    D = np.array([[0.0]])
    # Work relative to x[0] so that the initial state (at rest at x[0]) is zero.
    u = x - x[0]
    if np.allclose(dt, dt[0], rtol=1e-9, atol=0.0):
        Ad, Bd, Cd, Dd, _ = _signal.cont2discrete((A, B, C, D), float(dt[0]), method="foh")
        b, a = _signal.ss2tf(Ad, Bd, Cd, Dd)
        y = _signal.lfilter(b[0], a, u)
    else:
        y = _foh_nonuniform(w, float(damping_ratio), u, dt)
    return np.asarray(y, dtype=float) + x[0]


def _foh_nonuniform(w: float, zeta: float, u: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """Exact first-order-hold response of ``ÿ + 2ζωẏ + ω²y = ω²u`` from rest on uneven steps.

    Modal form: ``y = q1 + q2``, ``q̇i = λi·qi + ri·u`` with the two poles λi and
    residues ``r1 = −r2 = ω²/(λ1 − λ2)``; each step is integrated in closed form
    for an input linear over the step.
    """
    if abs(zeta - 1.0) < 1e-6:  # repeated pole: split it by a negligible amount
        zeta = 1.0 + 1e-6
    disc = complex(zeta * zeta - 1.0) ** 0.5
    l1 = w * (-zeta + disc)
    l2 = w * (-zeta - disc)
    r1 = w * w / (l1 - l2)
    r2 = -r1
    q1 = q2 = 0j
    uu = u.tolist()
    y = np.empty(u.size)
    y[0] = 0.0
    for k, h in enumerate(dt.tolist()):
        u0 = uu[k]
        s = (uu[k + 1] - u0) / h
        e1 = cmath.exp(l1 * h)
        e2 = cmath.exp(l2 * h)
        q1 = e1 * q1 + r1 * (u0 * (e1 - 1.0) / l1 + s * (e1 - 1.0 - l1 * h) / (l1 * l1))
        q2 = e2 * q2 + r2 * (u0 * (e2 - 1.0) / l2 + s * (e2 - 1.0 - l2 * h) / (l2 * l2))
        y[k + 1] = (q1 + q2).real
    return y


def delay_signal(t_s, x, delay_s: float) -> np.ndarray:
    """Delay a sampled signal by ``delay_s`` (linear interpolation, sub-sample).

    ``y(t) = x(t − delay)``; before the first sample the first value is held.
    Exact for a signal that is linear between samples.

    Examples
    --------
    >>> t = np.arange(5) * 1e-3
    >>> delay_signal(t, t * 1000, 0.0015).tolist()
    [0.0, 0.0, 0.5, 1.5, 2.5]
    """
    t = _as_1d(t_s, "t_s")
    xv = _as_1d(x, "x")
    if t.shape != xv.shape:
        raise ValueError("t_s and x must have the same shape")
    d = float(delay_s)
    if not math.isfinite(d) or d < 0:
        raise ValueError(f"delay_s must be >= 0, got {delay_s!r}")
    if d == 0.0 or xv.size == 0:
        return xv.copy()
    return np.interp(t - d, t, xv, left=xv[0], right=xv[-1])


def coulomb_current(jaw_velocity_deg_s, current_A: float, smooth_deg_s: float = 2.0) -> np.ndarray:
    """Coulomb friction's share of the motor current: ``F·tanh(v / v_s)``.

    The smoothed sign (``v_s = smooth_deg_s``) stands in for the stick phase at
    a reversal, where static friction takes any value in [−F, F].

    Examples
    --------
    >>> coulomb_current(np.array([-100.0, 0.0, 100.0]), 0.1).round(6).tolist()
    [-0.1, 0.0, 0.1]
    """
    v = np.asarray(jaw_velocity_deg_s, dtype=float)
    if not (smooth_deg_s > 0):
        raise ValueError(f"smooth_deg_s must be > 0, got {smooth_deg_s!r}")
    return float(current_A) * np.tanh(v / float(smooth_deg_s))


def scale_signal(x_deg, gain: float) -> np.ndarray:
    """Scale error: ``jaw = gain × motor`` (a pulley radius off its nominal value)."""
    return float(gain) * np.asarray(x_deg, dtype=float)

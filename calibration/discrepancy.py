"""Where model and measurement disagree, and which physical effect is missing.

The workflow of docs/diagnosis.md:

1. Fit the baseline ``rigid`` model to a recording: jaw = motor + offset in the
   angle channel, current = a·θ̈m + b·θ̇m + c in the current channel (linear
   least squares).
2. Analyse the residuals of both channels: where they live (after reversals,
   with velocity, acceleration, amplitude, at high frequency, everywhere),
   whiteness (autocorrelation, Ljung–Box) and cross-correlation with the input.
3. Fit one candidate per vocabulary entry (``backlash``, ``coulomb_friction``,
   ``cable_elasticity``, ``time_delay``, ``hysteresis``, ``scale_error``), each a
   model term built from the simulator's own operators in
   :mod:`jawgauge.control.effects`, its parameters fitted by
   :func:`scipy.optimize.least_squares` on the *training* cycles.
4. Compare the candidates on the *held-out* cycles (every other motion cycle)
   by a held-out BIC (Gaussian likelihood with the noise level of each channel
   estimated from the data) plus a noise-relative significance margin, so that
   clean data gives ``none``; between look-alikes the one with fewer
   parameters wins unless the other is better by a margin.
5. Add the winner, refit everything, drop an earlier effect the new one made
   redundant, and look again until nothing significant remains.

The model a diagnosis ends with is plain data (:func:`model_to_dict`) and can be
passed back as the starting model of a later diagnosis.

Model structure
---------------
The jaw is the motor angle passed through the angle effects in the order of the
transmission, the simulator's (:data:`jawgauge.control.effects.TRANSMISSION_ORDER`):
``backlash`` (play operator, at the motor) → ``hysteresis`` (Bouc–Wen) →
``scale_error`` (a pulley radius off) → ``coulomb_friction`` (a play of
``stretch_deg``: the friction moment stretching a compliant cable, 0 for a
rigid cable) → ``cable_elasticity`` (second-order lag); ``time_delay`` delays
only the *measured* jaw. The current is linear in
``[θ̈m, θ̇m, 1]``, plus ``[θ̈j, θ̇j]`` of the modelled true jaw when an effect
makes the jaw move differently from the motor (the jaw's share of inertia and
viscous load follows the jaw, so it is absent while the play is open), plus
F times the friction's unit current for ``coulomb_friction`` (±1 by
``coulomb_current`` while the jaw slips, a linear ramp while the cable
stretches at a reversal). The motor angle the models see is smoothed by the
same Savitzky–Golay window as its derivatives.

Examples
--------
>>> import numpy as np
>>> t = np.arange(0, 12, 1e-3)
>>> rng = np.random.default_rng(0)
>>> motor = 30 * np.sin(2 * np.pi * 0.5 * t)
>>> jaw = motor + 1.0 + rng.normal(0, 0.01, t.size)
>>> cur = 1e-3 * np.gradient(motor, t) + rng.normal(0, 0.01, t.size)
>>> d = diagnose_signals(t, motor, cur, t, jaw)   # doctest: +SKIP
>>> d["verdict"]                                  # doctest: +SKIP
'none'
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import ndimage, optimize, signal, stats

from jawgauge.control.effects import EFFECT_NAMES, EFFECT_REGISTRY, EFFECTS, TRANSMISSION_ORDER
from jawgauge.report import JsonReport
from jawgauge.robust import difference_noise_sigma

__all__ = [
    "FORMAT",
    "EFFECT_ORDER",
    "DiagnosisData",
    "Diagnosis",
    "Model",
    "prepare_data",
    "noise_level",
    "quantisation_noise",
    "motion_cycles",
    "predict",
    "fit_model",
    "score_model",
    "analyse_residual",
    "residuals",
    "diagnose_signals",
    "model_to_dict",
    "model_from_dict",
    "plant_effects",
    "plain_play_model",
    "guard_model",
    "heldout_cost",
    "model_label",
    "misfit_share",
    "lag_signature",
]

FORMAT = "jawgauge-diagnosis/1"
BASELINE = "rigid"

# The candidates: the vocabulary's effects (control.effects.EFFECT_REGISTRY), tried in its order.
EFFECT_ORDER = EFFECT_NAMES
# The model's structure: the angle effects in the order of the transmission, the simulator's own
# (control.effects.TRANSMISSION_ORDER; coulomb_friction acts on the angle only through a compliant
# cable's stretch; time_delay only on the measurement).
ANGLE_CHAIN = TRANSMISSION_ORDER
# Effects that make the true jaw move unlike the motor, so the jaw's share of the current follows
# the jaw: those the registry says show in the current.
_JAW_DYNAMICS = tuple(e for e in EFFECT_ORDER if "current" in EFFECT_REGISTRY[e].channels)
# Effects seen in the angle channel only: without a jaw angle they are not candidates.
_ANGLE_ONLY = tuple(e for e in EFFECT_ORDER if EFFECT_REGISTRY[e].channels == ("angle",))

# Largest dead band the cable stretch of Coulomb friction may take (deg). A stiff
# surgical cable stretches by hundredths of a degree under the friction force (the
# simulator's clean instrument: 0.019 deg); a wider band is play, i.e. backlash, and is
# left to that candidate, which otherwise shares the band with this one (both are play
# operators in series, so only their sum is seen in the angle channel). Beside hysteresis,
# where a backlash is never fitted, the bound is lifted (_stretch_upper_deg).
STRETCH_MAX_DEG = 0.05

# Nonlinear parameters of each candidate: (name, lower, upper, log-scaled).
# The first is the vocabulary parameter (its name from the registry), bounded for the
# fit (wider than the range a simulation accepts, so that a fit at the edge of what is
# plausible is not clipped); extra ones are nuisance parameters of the same physics
# (the lag's damping ratio).
_PARAMS = {
    "backlash": ((EFFECTS["backlash"], 1e-4, 60.0, True),),
    # the force current_A is linear (solved with the current coefficients); the friction
    # moment stretches a compliant cable, so the motor travels stretch_deg = 2F/k before
    # the jaw breaks away after a reversal (0 for a rigid cable: the angles are unchanged).
    "coulomb_friction": (("stretch_deg", 1e-5, STRETCH_MAX_DEG, True),),
    "cable_elasticity": ((EFFECTS["cable_elasticity"], 0.05, 500.0, True), ("damping_ratio", 0.02, 5.0, True)),
    "time_delay": ((EFFECTS["time_delay"], 1e-6, 1.0, True),),
    "hysteresis": ((EFFECTS["hysteresis"], 1e-4, 60.0, True),),
    "scale_error": ((EFFECTS["scale_error"], -10.0, 10.0, False),),
}

def _required_params(name: str) -> list:
    """Every parameter a model's effect must hold: the fitted ones, then the vocabulary's own if it is linear."""
    need = [p[0] for p in _PARAMS[name]]
    return need + [EFFECTS[name]] if EFFECTS[name] not in need else need

# Selection thresholds (see compare, select_effect): a held-out BIC gain of 10 is
# "very strong" evidence (Kass & Raftery 1995); the noise-relative margin
# asks a candidate to remove at least a tenth of the noise variance from the
# held-out residual, so that a statistically real but physically negligible
# improvement (a model a hair better than rigid) is not named as an effect.
BIC_MARGIN = 10.0
NOISE_MARGIN = 0.1
# Between candidates that explain the data about equally (a second-order lag far above
# the motion band is a pure delay; a cable stretch with no friction force is a play),
# the one with fewer parameters is named unless the other removes 2 % of the noise
# variance more on the held-out cycles (measured: nested look-alikes differ by
# <= 0.006, a 50 Hz lag and a delay by 0.04 on a 0.47 Hz sine).
PARSIMONY_MARGIN = 0.02


def _ops():
    """The simulator's physics operators (one implementation of the physics)."""
    from jawgauge.control import effects

    return effects


# ------------------------------------------------------------------ data
@dataclass(frozen=True)
class DiagnosisData:
    """Signals prepared for the diagnosis, on the drive clock.

    The angle channel is sampled at ``jaw_t_s`` (possibly a camera rate), the
    current channel at ``t_s``. ``*_train``/``*_test`` are boolean masks of the
    fitting and the held-out cycles; samples before the first reversal are in
    neither (the play and hysteresis states are unknown there).
    """

    t_s: np.ndarray
    motor_deg: np.ndarray
    current_A: np.ndarray
    motor_vel_deg_s: np.ndarray
    motor_acc_deg_s2: np.ndarray
    cycle: np.ndarray
    train: np.ndarray
    test: np.ndarray
    reversal_s: np.ndarray
    sigma_current_A: float
    jaw_t_s: np.ndarray | None = None
    jaw_deg: np.ndarray | None = None
    jaw_train: np.ndarray | None = None
    jaw_test: np.ndarray | None = None
    sigma_angle_deg: float = float("nan")
    use_angle: bool = True
    use_current: bool = True
    smooth_s: float = 0.03
    notes: tuple = ()

    @property
    def dt_s(self) -> float:
        return float(np.median(np.diff(self.t_s)))


def noise_level(x, *, order: int = 3) -> float:
    """Robust white-noise level of a sampled signal from its high-order differences.

    For white noise of standard deviation σ, the ``order``-th difference has
    variance σ²·C(2·order, order); a smooth signal sampled fast contributes
    almost nothing to it. The median absolute deviation keeps isolated jumps
    (reversals, steps) from inflating the estimate. A quantised signal whose
    samples rarely change (a coarse encoder moving slowly) is floored at its
    quantisation noise, step/√12 (the step: the 1st percentile of its nonzero
    sample-to-sample changes).

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> x = np.sin(np.linspace(0, 6, 20000)) + rng.normal(0, 0.05, 20000)
    >>> round(noise_level(x), 2)
    0.05
    """
    x = np.asarray(x, dtype=float)
    d = np.diff(x, n=order)
    if d.size < 10:
        return float("nan")
    q_floor = quantisation_noise(x)
    sigma = difference_noise_sigma(x, order=order)
    if sigma == 0.0:  # quantised signal that rarely changes: fall back to the plain std
        sigma = float(np.std(d)) / math.sqrt(math.comb(2 * order, order))
    return float(max(sigma, q_floor))


def quantisation_noise(x) -> float:
    """Noise floor step/√12 of a quantised signal (0 when it is not visibly quantised).

    The step is the 1st percentile of the nonzero sample-to-sample changes;
    a signal counts as quantised when its changes take few distinct values
    (at most a tenth as many as there are changes).

    Examples
    --------
    >>> round(quantisation_noise(np.round(100 * np.sin(np.linspace(0, 20, 20000)))), 3)
    0.289
    """
    x = np.asarray(x, dtype=float)
    steps = np.abs(np.diff(x))
    steps = steps[steps > 1e-12 * max(1.0, float(np.max(np.abs(x))) if x.size else 1.0)]
    if steps.size < 100 or np.unique(np.round(steps / steps.min(), 6)).size > steps.size // 10:
        return 0.0
    return float(np.percentile(steps, 1)) / math.sqrt(12.0)


@functools.lru_cache(maxsize=32)
def _savgol_kernel(win: int, deriv: int, dt_s: float) -> np.ndarray:
    return signal.savgol_coeffs(win, 3, deriv=deriv, delta=dt_s, use="conv")


def _savgol(x, dt_s, smooth_s, deriv):
    """Savitzky–Golay smoothing / derivative (cubic, window ``smooth_s``); edges are mirrored.

    The diagnosis never scores the first and last window, where the mirror
    distorts derivatives.
    """
    x = np.asarray(x, float)
    win = max(5, int(round(smooth_s / dt_s)) | 1)
    if win >= len(x):
        win = max(5, (len(x) - 2) | 1)
    return ndimage.convolve1d(x, _savgol_kernel(win, deriv, float(dt_s)), mode="mirror")


def motion_cycles(t_s, motor_deg, *, smooth_s: float = 0.03, min_cycles: int = 4):
    """Split a motion into cycles between every second reversal of the motor.

    Returns ``(cycle, reversal_s)``: the cycle index of each sample (−1 before
    the first reversal) and the reversal times. A reversal is an extreme of the
    smoothed motor angle from which the motor comes back by a tenth of its
    range, so dwelling and encoder noise at a turn do not make false reversals. With fewer than
    ``min_cycles`` full cycles the motion is split into ``2·min_cycles`` equal
    time blocks instead (a slow, non-periodic motion).
    """
    t_s = np.asarray(t_s, float)
    dt = float(np.median(np.diff(t_s)))
    x = _savgol(np.asarray(motor_deg, float), dt, max(smooth_s, 5 * dt), 0)
    # zig-zag turning points: a reversal counts once the motor has come back
    # a tenth of its range from the extreme, so dwelling and encoder noise at
    # a turn do not make false reversals
    h = 0.1 * float(np.percentile(x, 98) - np.percentile(x, 2))
    rev = []
    if h > 0:
        xs = x.tolist()
        ext_i, ext_v, direction = 0, xs[0], 0
        lo_i, lo_v, hi_i, hi_v = 0, xs[0], 0, xs[0]
        for i, xi in enumerate(xs):
            if direction == 0:
                if xi > hi_v:
                    hi_i, hi_v = i, xi
                if xi < lo_v:
                    lo_i, lo_v = i, xi
                if hi_v - xi > h and hi_i > 0:
                    rev.append(hi_i)
                    direction, ext_i, ext_v = -1, i, xi
                elif xi - lo_v > h and lo_i > 0:
                    rev.append(lo_i)
                    direction, ext_i, ext_v = 1, i, xi
            elif direction > 0:
                if xi > ext_v:
                    ext_i, ext_v = i, xi
                elif ext_v - xi > h:
                    rev.append(ext_i)
                    direction, ext_i, ext_v = -1, i, xi
            else:
                if xi < ext_v:
                    ext_i, ext_v = i, xi
                elif xi - ext_v > h:
                    rev.append(ext_i)
                    direction, ext_i, ext_v = 1, i, xi
    rev = np.asarray(rev, dtype=int)
    cycle = np.full(t_s.size, -1, dtype=int)
    if rev.size >= 2 * min_cycles + 1:
        bounds = rev[::2]
        for i in range(len(bounds)):
            end = bounds[i + 1] if i + 1 < len(bounds) else t_s.size
            cycle[bounds[i] : end] = i
    else:
        start = rev[0] if rev.size else 0
        start = min(start, t_s.size // 10)
        edges = np.linspace(start, t_s.size, 2 * min_cycles + 1).astype(int)
        for i in range(2 * min_cycles):
            cycle[edges[i] : edges[i + 1]] = i
    return cycle, t_s[rev] if rev.size else np.zeros(0)


def prepare_data(t_s, motor_deg, current_A, jaw_t_s=None, jaw_deg=None, *, smooth_s: float = 0.03) -> DiagnosisData:
    """Derivatives, cycles, held-out split and noise levels of a recording's signals.

    Parameters
    ----------
    t_s, motor_deg, current_A : array
        Drive clock, jaw-equivalent motor angle and motor current.
    jaw_t_s, jaw_deg : array, optional
        The measured jaw angle on the drive clock (any rate inside the drive's
        time range). Without it only the current channel is analysed.
    smooth_s : float
        Savitzky–Golay window for the motor's velocity and acceleration.

    Every other cycle (odd cycle numbers) is held out from the fit.
    """
    t_s = np.asarray(t_s, float)
    motor = np.asarray(motor_deg, float)
    cur = np.asarray(current_A, float)
    dt = float(np.median(np.diff(t_s)))
    smooth_s = max(smooth_s, 5 * dt)
    vel = _savgol(motor, dt, smooth_s, 1)
    acc = _savgol(motor, dt, smooth_s, 2)
    # the models see the motor angle through the same cubic smoother as its derivatives:
    # the encoder's quantisation noise would otherwise pass into the model's jaw, and a
    # low-pass candidate (cable_elasticity) would win by filtering it, not by physics
    motor_raw = motor
    motor = _savgol(motor_raw, dt, smooth_s, 0)
    cycle, rev_s = motion_cycles(t_s, motor_raw, smooth_s=smooth_s)
    # skip a smoothing window at both ends (filter edge effects)
    edge = int(round(smooth_s / dt))
    valid = cycle >= 0
    valid[:edge] = False
    valid[len(valid) - edge :] = False
    train = valid & (cycle % 2 == 0)
    test = valid & (cycle % 2 == 1)
    notes = []
    sig_c = noise_level(cur)
    use_current = bool(np.isfinite(sig_c) and np.ptp(cur) > 0)
    if not use_current:
        notes.append("the current is constant: the current channel carries no information")
    kw = {}
    if jaw_deg is not None:
        jt = np.asarray(jaw_t_s, float)
        jaw = np.asarray(jaw_deg, float)
        inside = (jt >= t_s[0]) & (jt <= t_s[-1]) & np.isfinite(jaw)
        jt, jaw = jt[inside], jaw[inside]
        idx = np.clip(np.searchsorted(t_s, jt), 0, t_s.size - 1)
        jtrain, jtest = train[idx].copy(), test[idx].copy()
        # the angle noise is what the rigid residual shows at high frequency: jaw sensor plus encoder
        motor_at_jaw = np.interp(jt, t_s, motor_raw)
        # the angle residual's noise: jaw sensor plus what is left of the encoder after smoothing,
        # at least a quantised jaw encoder's step/sqrt(12)
        sig_a = max(noise_level(jaw - np.interp(jt, t_s, motor)), quantisation_noise(jaw))
        if not np.isfinite(sig_a):
            sig_a = 0.0
        use_angle = bool(np.ptp(jaw - motor_at_jaw) > 1e-9 * max(1.0, np.ptp(motor)))
        if not use_angle:
            notes.append("the jaw angle equals the motor angle exactly (one sensor plays both): the angle channel carries no information")
        if use_angle and sig_a == 0.0:
            sig_a = 1e-9 * max(1.0, np.ptp(motor))
        kw = dict(jaw_t_s=jt, jaw_deg=jaw, jaw_train=jtrain, jaw_test=jtest, sigma_angle_deg=float(sig_a), use_angle=use_angle)
    else:
        kw = dict(use_angle=False)
        notes.append("no jaw angle in the recording: only the current channel is analysed")
    return DiagnosisData(
        t_s=t_s, motor_deg=motor, current_A=cur, motor_vel_deg_s=vel, motor_acc_deg_s2=acc,
        cycle=cycle, train=train, test=test, reversal_s=rev_s, sigma_current_A=float(sig_c),
        use_current=use_current, smooth_s=smooth_s, notes=tuple(notes), **kw,
    )


# ------------------------------------------------------------------ model
@dataclass(frozen=True)
class Model:
    """A fitted model: the rigid baseline plus named effects.

    ``effects`` maps effect name → its nonlinear parameters (dict). The linear
    part is ``offset_deg`` (angle) and ``current_coef`` (name → coefficient of
    the current regressors ``motor_acc``, ``motor_vel``, ``const``,
    ``jaw_acc``, ``jaw_vel``, ``coulomb``).
    """

    effects: dict = field(default_factory=dict)
    offset_deg: float = 0.0
    current_coef: dict = field(default_factory=dict)

    @property
    def names(self) -> tuple:
        return tuple(e for e in EFFECT_ORDER if e in self.effects)

    def with_effect(self, name, params) -> "Model":
        eff = dict(self.effects)
        eff[name] = dict(params)
        return replace(self, effects=eff)


def _jaw_chain(model_effects: dict, d: DiagnosisData):
    """The modelled true jaw and, with ``coulomb_friction``, the friction's unit current.

    The friction's share of the current is ``F·u``: while the jaw slips,
    ``u = coulomb_current(θ̇j, 1)`` (±1 with the jaw's direction); while it
    sticks after a reversal and the motor stretches the cable through the
    ``stretch_deg`` band, the cable's spring force ramps ``u`` linearly from
    one sign to the other (seed Fig. 6 stage II: rising current).
    """
    ops = _ops()
    x = d.motor_deg
    basis = None
    for name in ANGLE_CHAIN:
        p = model_effects.get(name)
        if p is None or name == "time_delay":
            continue
        if name == "scale_error":
            x = ops.scale_signal(x, p["gain"])
        elif name == "backlash":
            x = ops.play_operator(x, p["width_deg"])
        elif name == "hysteresis":
            x = ops.bouc_wen(d.t_s, x, p["amplitude_deg"])
        elif name == "coulomb_friction":
            w = float(p.get("stretch_deg", 0.0))
            y = ops.play_operator(x, w)
            slip = np.asarray(ops.coulomb_current(_savgol(y, d.dt_s, d.smooth_s, 1), 1.0), float)
            if w > 0:
                ramp = np.clip(2.0 * (x - y) / w, -1.0, 1.0)
                stick = np.abs(x - y) < 0.5 * w * (1 - 1e-9)
                basis = np.where(stick, ramp, slip)
            else:
                basis = slip
            x = y
        elif name == "cable_elasticity":
            x = ops.second_order_lag(d.t_s, x, p["natural_hz"], p["damping_ratio"])
    return np.asarray(x, float), basis


def _jaw_measured(model_effects: dict, d: DiagnosisData, jaw_true) -> np.ndarray:
    if "time_delay" in model_effects:
        jaw_true = _ops().delay_signal(d.t_s, jaw_true, model_effects["time_delay"]["delay_s"])
    return np.asarray(jaw_true, float)


def _current_design(model_effects: dict, d: DiagnosisData, jaw_true, coulomb_basis=None):
    cols = {"motor_acc": d.motor_acc_deg_s2, "motor_vel": d.motor_vel_deg_s, "const": np.ones_like(d.t_s)}
    if any(n in model_effects for n in _JAW_DYNAMICS):
        cols["jaw_acc"] = _savgol(jaw_true, d.dt_s, d.smooth_s, 2)
        cols["jaw_vel"] = _savgol(jaw_true, d.dt_s, d.smooth_s, 1)
    if "coulomb_friction" in model_effects:
        cols["coulomb"] = coulomb_basis
    return cols


def predict(model: Model, d: DiagnosisData):
    """Model output: ``(jaw_pred_deg at d.jaw_t_s or None, current_pred_A, jaw_true_deg)``."""
    jt, basis = _jaw_chain(model.effects, d)
    jaw_pred = None
    if d.jaw_deg is not None:
        jm = _jaw_measured(model.effects, d, jt)
        jaw_pred = np.interp(d.jaw_t_s, d.t_s, jm) + model.offset_deg
    cols = _current_design(model.effects, d, jt, basis)
    cur = np.zeros_like(d.t_s)
    for k, v in cols.items():
        cur = cur + model.current_coef.get(k, 0.0) * v
    if "coulomb_friction" in model.effects:
        # the force is kept in the effect's params, the design column is for a unit force
        cur = cur - model.current_coef.get("coulomb", 0.0) * cols["coulomb"] + model.effects["coulomb_friction"]["current_A"] * cols["coulomb"]
    return jaw_pred, cur, jt


def _solve_linear(effects: dict, d: DiagnosisData, mask_name: str = "train"):
    """Offset and current coefficients by linear least squares on the given cycles."""
    jt, basis = _jaw_chain(effects, d)
    offset = 0.0
    jaw_res = None
    if d.jaw_deg is not None:
        jm = np.interp(d.jaw_t_s, d.t_s, _jaw_measured(effects, d, jt))
        m = d.jaw_train if mask_name == "train" else (d.jaw_train | d.jaw_test)
        offset = float(np.mean((d.jaw_deg - jm)[m])) if m.any() else 0.0
        jaw_res = d.jaw_deg - jm - offset
    cols = _current_design(effects, d, jt, basis)
    names = list(cols)
    X = np.column_stack([cols[k] for k in names])
    m = d.train if mask_name == "train" else (d.train | d.test)
    # scale columns for a well-conditioned solve
    # normal equations on unit-scaled columns: a few regressors, thousands of rows
    Xm = X[m]
    scale = np.maximum(np.sqrt(np.mean(Xm**2, axis=0)), 1e-300)
    Xs = Xm / scale
    G = Xs.T @ Xs
    rhs = Xs.T @ d.current_A[m]
    try:
        # a whisker of ridge keeps nearly collinear columns (a jaw that moves like the motor) stable
        beta = np.linalg.solve(G + 1e-9 * np.trace(G) * np.eye(G.shape[0]), rhs)
    except np.linalg.LinAlgError:
        beta, *_ = np.linalg.lstsq(Xs, d.current_A[m], rcond=None)
    beta = beta / scale
    coef = dict(zip(names, map(float, beta)))
    cur_res = d.current_A - X @ beta
    return offset, coef, jaw_res, cur_res


def _finish(effects: dict, d: DiagnosisData) -> Model:
    offset, coef, _, _ = _solve_linear(effects, d)
    eff = {k: dict(v) for k, v in effects.items()}
    if "coulomb_friction" in eff:
        eff["coulomb_friction"] = {"current_A": float(coef.get("coulomb", 0.0)), "stretch_deg": float(eff["coulomb_friction"].get("stretch_deg", 0.0))}
    return Model(effects=eff, offset_deg=offset, current_coef=coef)


def _weighted_residual(effects: dict, d: DiagnosisData, mask: str = "train"):
    try:
        with np.errstate(all="ignore"):
            _, _, jr, cr = _solve_linear(effects, d)
    except (ValueError, np.linalg.LinAlgError):
        jr, cr = None, None
    if (jr is not None and not np.all(np.isfinite(jr))) or cr is None or not np.all(np.isfinite(cr)):
        # an operator driven outside its range: a large, finite cost keeps the optimiser away
        n = (int(d.jaw_train.sum()) if d.use_angle and d.jaw_train is not None else 0) + (int(d.train.sum()) if d.use_current else 0)
        return np.full(max(n, 1), 1e6)
    parts = []
    if d.use_angle and jr is not None:
        m = d.jaw_train if mask == "train" else d.jaw_test
        parts.append(jr[m] / d.sigma_angle_deg)
    if d.use_current:
        m = d.train if mask == "train" else d.test
        parts.append(cr[m] / d.sigma_current_A)
    return np.concatenate(parts) if parts else np.zeros(1)


def _free_params(effects: dict, only=None, angle: bool = True):
    """The nonlinear parameters to fit, as a list of (effect, name, lo, hi, log).

    Without an angle channel the cable stretch of Coulomb friction is not
    identifiable and stays at its start (a rigid cable). Beside a
    ``hysteresis`` and no ``backlash``, the stretch may take the play's whole
    range (:func:`_stretch_upper_deg`).
    """
    out = []
    for e in EFFECT_ORDER:
        if e in effects and (only is None or e == only):
            for (name, lo, hi, log) in _PARAMS[e]:
                if name == "stretch_deg":
                    if not angle:
                        continue
                    hi = _stretch_upper_deg(effects)
                out.append((e, name, lo, hi, log))
    return out


def _stretch_upper_deg(effects: dict) -> float:
    """Upper bound of the friction's cable stretch in a model with these effects.

    :data:`STRETCH_MAX_DEG` leaves a dead band wider than a cable's stretch to
    ``backlash``, the play that can sit beside the friction. Beside its
    look-alike ``hysteresis`` a backlash is never fitted (:func:`select_effect`),
    so that bound would leave the part of a stretch above it with no term to
    explain it, and a delay, a gain or a narrower loop would be fitted to its
    trace. There the stretch is the chain's only sharp play and takes the
    play's range.
    """
    if "hysteresis" in effects and "backlash" not in effects:
        return _PARAMS["backlash"][0][2]
    return STRETCH_MAX_DEG


def _pack(effects, free):
    v = []
    for e, n, lo, hi, log in free:
        x = float(np.clip(effects[e][n], lo, hi))
        v.append(math.log(x) if log else x)
    return np.asarray(v)


def _unpack(vec, effects, free):
    eff = {k: dict(v) for k, v in effects.items()}
    for x, (e, n, lo, hi, log) in zip(vec, free):
        eff[e][n] = float(math.exp(x) if log else x)
    return eff


def _start_values(name: str, d: DiagnosisData, effects: dict):
    """Grid of starting values for a new candidate's parameters (multi-start against local minima)."""
    amp = float(np.percentile(d.motor_deg, 98) - np.percentile(d.motor_deg, 2)) / 2 or 1.0
    if name in ("backlash", "hysteresis"):
        key = EFFECTS[name]
        return [{key: float(v)} for v in amp * np.logspace(-4, -0.5, 6)]
    if name == "time_delay":
        return [{"delay_s": float(v)} for v in np.logspace(-4, -0.7, 6)]
    if name == "cable_elasticity":
        rate = 1.0 / d.dt_s
        return [{"natural_hz": float(f), "damping_ratio": 0.5} for f in np.logspace(0, math.log10(rate / 8), 6)]
    if name == "scale_error":
        g0 = 1.0
        if d.jaw_deg is not None:
            mt = np.interp(d.jaw_t_s, d.t_s, d.motor_deg)
            c = np.cov(mt, d.jaw_deg)
            g0 = float(c[0, 1] / c[0, 0]) if c[0, 0] > 0 else 1.0
        return [{"gain": g0}]
    if name == "coulomb_friction":
        if not d.use_angle:
            return [{"current_A": 0.0, "stretch_deg": 1e-5}]
        return [{"current_A": 0.0, "stretch_deg": float(min(v, STRETCH_MAX_DEG))} for v in (1e-5, amp * 1e-4, amp * 1e-3, amp * 1e-2)]
    raise ValueError(name)


def fit_model(d: DiagnosisData, effects: dict | None = None, new_effect: str | None = None, *, refit_all: bool = True) -> Model:
    """Fit a model with the given effects (plus ``new_effect``) on the training cycles.

    Nonlinear parameters by :func:`scipy.optimize.least_squares` (bounded, log
    scale for positive quantities) from the best of a grid of starting values
    for the new effect; the linear part (offset, current coefficients,
    Coulomb force) is solved exactly inside every residual evaluation
    (variable projection). With ``refit_all=False`` only the new effect's
    parameters move (the quick screening of candidates).
    """
    effects = {k: dict(v) for k, v in (effects or {}).items()}
    starts = [effects]
    if new_effect is not None:
        starts = [{**effects, new_effect: s} for s in _start_values(new_effect, d, effects)]
    free = _free_params(starts[0], only=None if (refit_all or new_effect is None) else new_effect, angle=d.use_angle)
    if not free:
        return _finish(starts[0], d)
    # pick the best start by training cost
    costs = [float(np.sum(_weighted_residual(s, d) ** 2)) for s in starts]
    best = starts[int(np.argmin(costs))]
    x0 = _pack(best, free)
    lo = np.array([math.log(f[2]) if f[4] else f[2] for f in free])
    hi = np.array([math.log(f[3]) if f[4] else f[3] for f in free])
    x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
    try:
        sol = optimize.least_squares(
            lambda v: _weighted_residual(_unpack(v, best, free), d), x0, bounds=(lo, hi),
            x_scale=1.0, diff_step=1e-3, max_nfev=30 * len(free), method="trf", ftol=1e-6, xtol=1e-6,
        )
        xbest = sol.x if sol.cost <= 0.5 * min(costs) + 1e-12 else x0
    except (ValueError, np.linalg.LinAlgError):
        xbest = x0
    return _finish(_unpack(xbest, best, free), d)


def _train_cost(model: Model, d: DiagnosisData) -> float:
    return float(np.sum(_weighted_residual(model.effects, d) ** 2))


def _polish(model: Model, d: DiagnosisData) -> Model:
    """Refit all nonlinear parameters of ``model`` from where they are; keep the better fit.

    Run on every model that is adopted, so that a later candidate is never
    credited with the improvement a longer refit of the same model would give.
    """
    if not _free_params(model.effects):
        return model
    again = fit_model(d, model.effects)
    return again if _train_cost(again, d) < _train_cost(model, d) else model


# ------------------------------------------------------------------ scores
def residuals(model: Model, d: DiagnosisData):
    """Measured minus modelled, per channel: ``(angle residual at d.jaw_t_s or None, current residual at d.t_s)``.

    Over every sample (fitted, held-out and neither); the angle residual is
    None without a jaw angle. Degrees and amperes.
    """
    jp, cp, _ = predict(model, d)
    jr = None if jp is None else d.jaw_deg - jp
    return jr, d.current_A - cp


def score_model(model: Model, d: DiagnosisData) -> dict:
    """Held-out gaps (RMS residual per channel on the held-out cycles) and MSEs."""
    jr, cr = residuals(model, d)
    out = {"angle_rms_deg": None, "current_rms_A": None, "_mse": {}, "_n": {}, "_res": {}}
    if jr is not None and d.jaw_test.any():
        r = jr[d.jaw_test]
        out["angle_rms_deg"] = float(np.sqrt(np.mean(r**2)))
        if d.use_angle:
            out["_mse"]["angle"], out["_n"]["angle"], out["_res"]["angle"] = float(np.mean(r**2)), r.size, r
    if d.test.any():
        r = cr[d.test]
        out["current_rms_A"] = float(np.sqrt(np.mean(r**2)))
        if d.use_current:
            out["_mse"]["current"], out["_n"]["current"], out["_res"]["current"] = float(np.mean(r**2)), r.size, r
    return out


def _n_params(model: Model) -> int:
    return len(_free_params(model.effects)) + len(model.current_coef) + 1


def compare(base: Model, cand: Model, d: DiagnosisData, sb: dict | None = None, sc: dict | None = None) -> dict:
    """Held-out evidence that ``cand`` is better than ``base``.

    With the noise level σ of each channel estimated from the data, the
    Gaussian log-likelihood ratio of the held-out cycles is
    ``(RSS_base − RSS_cand) / (2σ²)``. ``bic_gain`` is twice that, summed over
    the channels, minus ``Δk·log(n)`` (n held-out samples, Δk extra
    parameters): the held-out BIC difference. ``noise_gain`` =
    Σ_channels (MSE_base − MSE_cand)/σ² says how much of the noise variance
    the candidate removes. A channel the candidate improves by less than
    :data:`NOISE_MARGIN` is not counted as evidence for it (an extra smooth
    regressor always soaks up a little of the derivative estimates' noise),
    while a channel it makes worse always counts against it.
    """
    sb = sb or score_model(base, d)
    sc = sc or score_model(cand, d)
    sig = {"angle": d.sigma_angle_deg, "current": d.sigma_current_A}
    bic, noise_gain, n_tot, per_channel = 0.0, 0.0, 0, {}
    for ch, mb in sb["_mse"].items():
        mc = sc["_mse"][ch]
        n = sb["_n"][ch]
        n_tot += n
        g = (mb - mc) / sig[ch] ** 2
        per_channel[ch] = {"noise_gain": float(g), "n": int(n)}
        if g > NOISE_MARGIN or g < 0:
            bic += n * g
            noise_gain += g
    dk = _n_params(cand) - _n_params(base)
    bic -= dk * math.log(max(n_tot, 2))
    return {"bic_gain": float(bic), "noise_gain": float(noise_gain), "channels": per_channel, "score": sc}


# ------------------------------------------------------------------ where
def _ljung_box(r, lags=20):
    n = r.size
    r = r - r.mean()
    den = float(np.sum(r * r))
    if den <= 0 or n <= lags + 1:
        return float("nan"), float("nan")
    ac = np.array([np.sum(r[k:] * r[:-k]) / den for k in range(1, lags + 1)])
    q = n * (n + 2) * np.sum(ac**2 / (n - np.arange(1, lags + 1)))
    return float(q), float(stats.chi2.sf(q, lags))


def _r2(r, x):
    x = x - x.mean()
    r = r - r.mean()
    den = float(np.sum(x * x) * np.sum(r * r))
    return float(np.sum(r * x) ** 2 / den) if den > 0 else 0.0


def analyse_residual(t_s, r, *, sigma, motor_deg, vel_deg_s, acc_deg_s2, reversal_s, unit: str, channel: str) -> dict:
    """Where a residual lives, in numbers and in words.

    Returns a dict with ``rms``, ``noise``, ``excess`` (RMS above the noise),
    ``after_reversal`` (share of residual energy in the time right after motor
    reversals, and the share of time those windows take), ``r2`` of the
    residual against direction, velocity, acceleration and motor angle,
    ``high_freq_share`` (residual power above 10× the motion frequency, minus
    the white-noise share), ``ljung_box`` (Q, p), ``input_xcorr`` (largest
    |cross-correlation| with the motor velocity within ±0.5 s, and its 99 %
    band) and ``words``.
    """
    t_s = np.asarray(t_s, float)
    r = np.asarray(r, float)
    rms = float(np.sqrt(np.mean(r**2)))
    excess = float(math.sqrt(max(rms**2 - sigma**2, 0.0)))
    out = {"channel": channel, "rms": rms, "noise": float(sigma), "excess": excess}
    dt = float(np.median(np.diff(t_s))) if t_s.size > 1 else 1.0
    # after reversals: the first 10 % of each half cycle
    if reversal_s.size >= 2:
        half = float(np.median(np.diff(reversal_s)))
    else:
        half = float(t_s[-1] - t_s[0]) / 2
    win = max(0.1 * half, 3 * dt)
    k = np.searchsorted(reversal_s, t_s, side="right") - 1
    since = np.where(k >= 0, t_s - reversal_s[np.clip(k, 0, None)] if reversal_s.size else np.inf, np.inf)
    after = since < win
    e = r - r.mean()
    e2 = e**2
    tot = float(np.sum(e2)) or 1e-300
    share_e = float(np.sum(e2[after]) / tot)
    share_t = float(np.mean(after))
    out["after_reversal"] = {"energy_share": share_e, "time_share": share_t, "window_s": win}
    out["r2"] = {
        "direction": _r2(r, np.sign(vel_deg_s)),
        "velocity": _r2(r, vel_deg_s),
        "acceleration": _r2(r, acc_deg_s2),
        "amplitude": _r2(r, motor_deg),
    }
    f_motion = 1.0 / (2 * half) if half > 0 else 0.0
    f_hf = 10 * f_motion
    nyq = 0.5 / dt
    if r.size > 64 and f_hf < nyq:
        f, p = signal.welch(e, fs=1 / dt, nperseg=min(4096, r.size))
        share = float(np.sum(p[f >= f_hf]) / max(np.sum(p), 1e-300))
        white_share = (nyq - f_hf) / nyq * min(1.0, sigma**2 / max(rms**2, 1e-300))
        out["high_freq_share"] = float(max(share - white_share, 0.0))
        out["high_freq_hz"] = f_hf
    else:
        out["high_freq_share"], out["high_freq_hz"] = 0.0, f_hf
    q, p = _ljung_box(r)
    out["ljung_box"] = {"q": q, "p": p, "lags": 20, "white": bool(p > 0.01) if np.isfinite(p) else None}
    # cross-correlation with the input (motor velocity) within ±0.5 s
    L = int(min(0.5 / dt, r.size // 4))
    v = vel_deg_s - vel_deg_s.mean()
    den = math.sqrt(float(np.sum(e2)) * float(np.sum(v * v))) or 1e-300
    xc = signal.correlate(e, v, mode="full", method="fft")[r.size - 1 - L : r.size + L] / den
    i = int(np.argmax(np.abs(xc)))
    band = 2.58 / math.sqrt(r.size)
    out["input_xcorr"] = {"max_abs": float(abs(xc[i])), "lag_s": float((i - L) * dt), "band_99": band, "correlated": bool(abs(xc[i]) > band)}
    out["words"] = _words(out, unit)
    return out


def _fmt(x, unit):
    if x == 0:
        return f"0 {unit}"
    digits = max(0, 2 - int(math.floor(math.log10(abs(x)))))
    return f"{x:.{digits}f} {unit}"


def _words(a: dict, unit: str) -> str:
    ch = a["channel"]
    head = f"{ch}: {_fmt(a['rms'], unit)} RMS against {_fmt(a['noise'], unit)} noise"
    lb = a["ljung_box"]
    if a["excess"] < 0.3 * a["noise"] or (lb["white"] and not a["input_xcorr"]["correlated"]):
        p = lb["p"]
        if not np.isfinite(p):
            return head + ", within the noise"
        return head + (f", within the noise (white: Ljung-Box p = {p:.2f})" if p > 0.01 else f", within the noise (a little colour: Ljung-Box p = {p:.1g})")
    parts = []
    ar = a["after_reversal"]
    if ar["time_share"] > 0 and ar["energy_share"] > 2 * ar["time_share"]:
        parts.append(
            (ar["energy_share"], f"right after motor reversals ({100 * ar['energy_share']:.0f} % of the residual energy in the "
             f"{1e3 * ar['window_s']:.0f} ms after each reversal, {100 * ar['time_share']:.0f} % of the time)")
        )
    label = {"direction": "with the direction of motion (sign of velocity)", "velocity": "with velocity",
             "acceleration": "with acceleration", "amplitude": "with the motor angle (amplitude)"}
    for k, r2 in a["r2"].items():
        if r2 > 0.25:
            parts.append((r2, f"{label[k]} (explains {100 * r2:.0f} %)"))
    if a["high_freq_share"] > 0.3:
        parts.append((a["high_freq_share"], f"at high frequency ({100 * a['high_freq_share']:.0f} % of its power above {a['high_freq_hz']:.1f} Hz)"))
    parts.sort(key=lambda p: -p[0])
    body = "; ".join(p[1] for p in parts) if parts else "everywhere, with no pattern in reversals, velocity, acceleration or amplitude"
    xc = a["input_xcorr"]
    tail = f"; not white (Ljung-Box p = {lb['p']:.1g})" if lb["p"] is not None and np.isfinite(lb["p"]) else ""
    if xc["correlated"]:
        tail += f", correlated with the motor velocity (|rho| = {xc['max_abs']:.2f} at lag {1e3 * xc['lag_s']:.0f} ms)"
    return f"{head}, {body}{tail}"


def analyse_model(model: Model, d: DiagnosisData) -> dict:
    """Residual analysis of both channels of ``model`` over the fitted and held-out cycles."""
    jr, cr = residuals(model, d)
    out = {}
    m = d.train | d.test
    if jr is not None and d.use_angle:
        mj = d.jaw_train | d.jaw_test
        tt = d.jaw_t_s[mj]
        out["angle"] = analyse_residual(
            tt, jr[mj], sigma=d.sigma_angle_deg, motor_deg=np.interp(tt, d.t_s, d.motor_deg),
            vel_deg_s=np.interp(tt, d.t_s, d.motor_vel_deg_s), acc_deg_s2=np.interp(tt, d.t_s, d.motor_acc_deg_s2),
            reversal_s=d.reversal_s, unit="deg", channel="angle",
        )
    if d.use_current:
        out["current"] = analyse_residual(
            d.t_s[m], cr[m], sigma=d.sigma_current_A, motor_deg=d.motor_deg[m], vel_deg_s=d.motor_vel_deg_s[m],
            acc_deg_s2=d.motor_acc_deg_s2[m], reversal_s=d.reversal_s, unit="A", channel="current",
        )
    return out


# ------------------------------------------------------------------ plain data
def model_to_dict(model: Model) -> dict:
    """The model as plain JSON data (passable back to :func:`model_from_dict`)."""
    return {
        "baseline": BASELINE,
        "effects": [{"effect": e, "params": dict(model.effects[e])} for e in model.names],
        "offset_deg": float(model.offset_deg),
        "current_coef": {k: float(v) for k, v in model.current_coef.items()},
        "structure": "jaw = " + " -> ".join(["motor"] + [e for e in ANGLE_CHAIN if e in model.effects]) + " + offset_deg; "
        "current = sum(current_coef[k] * regressor_k), regressors motor_acc, motor_vel, const, jaw_acc, jaw_vel, coulomb",
    }


def model_from_dict(data: dict, *, source=None) -> Model:
    """Read a model written by :func:`model_to_dict` (a diagnosis.json ``model``)."""
    from jawgauge.io import InputError

    if "model" in data and "effects" not in data:
        data = data["model"]
    if data.get("baseline") != BASELINE:
        raise InputError(source, f"model baseline is {data.get('baseline')!r}, not 'rigid'", "pass the `model` of a jawgauge-diagnosis/1 file")
    eff = {}
    for item in data.get("effects", []):
        name = item.get("effect")
        if name not in _PARAMS:
            raise InputError(source, f"unknown effect {name!r}", f"use one of {', '.join(EFFECT_ORDER)}")
        need = _required_params(name)
        params = item.get("params", {})
        missing = [p for p in need if p not in params]
        if missing:
            raise InputError(source, f"effect {name} lacks parameter(s) {missing}", "write every parameter of the effect")
        eff[name] = {k: float(v) for k, v in params.items()}
    coef = {k: float(v) for k, v in data.get("current_coef", {}).items()}
    if "coulomb_friction" in eff:
        coef["coulomb"] = eff["coulomb_friction"]["current_A"]
    return Model(effects=eff, offset_deg=float(data.get("offset_deg", 0.0)), current_coef=coef)


def plant_effects(model, base=None) -> tuple[tuple, dict, list]:
    """The effects of a diagnosis' model mapped onto the plant's own parameters.

    One vocabulary, one order (:data:`~jawgauge.control.effects.TRANSMISSION_ORDER`):
    each fitted effect is the plant's effect of the same name with the same
    value; the lag's damping ratio becomes ``PlantConfig.elastic_damping_ratio``.
    A value outside the range the simulator accepts is clipped to it and said
    in the notes. ``coulomb_friction`` is split by where the fit says it acts:
    the share that stretches the cable by the fitted ``stretch_deg`` (a
    friction moment F on a drive stiffness K stretches it by 2F/K) sits on the
    jaw (the plant's effect), the rest on the motor shaft
    (``PlantConfig.motor_friction_Nm``), where it adds current without moving
    the jaw unlike the motor.

    Parameters
    ----------
    model : Model or dict
        A diagnosis' ``model`` (:func:`model_to_dict`) or the whole diagnosis.
    base : PlantConfig, optional
        The instrument the effects go on (default the clean instrument, the
        diagnosis' ``rigid`` baseline); its drive stiffness sets the split of the friction.

    Returns
    -------
    (effects, overrides, notes)
        ``effects`` a tuple of :class:`~jawgauge.control.effects.Effect`,
        ``overrides`` keyword values for :class:`~jawgauge.control.plant.PlantConfig`,
        ``notes`` what was clipped or left out, in words.

    Examples
    --------
    >>> m = Model(effects={"backlash": {"width_deg": 2.0}, "cable_elasticity": {"natural_hz": 9.0, "damping_ratio": 0.3}})
    >>> fx, over, notes = plant_effects(m)
    >>> [str(e) for e in fx], over
    (['backlash=2', 'cable_elasticity=9'], {'elastic_damping_ratio': 0.3})
    """
    from dataclasses import replace as _replace

    from jawgauge.control.effects import Effect
    from jawgauge.control.plant import PlantConfig

    if isinstance(model, dict):
        model = model_from_dict(model)
    base = PlantConfig.clean() if base is None else base
    effects, overrides, notes = [], {}, []
    for name in TRANSMISSION_ORDER:
        params = model.effects.get(name)
        if params is None or name == "coulomb_friction":
            continue
        if name == "cable_elasticity":
            overrides["elastic_damping_ratio"] = float(params.get("damping_ratio", 0.5))
        effects.append(Effect(name, _clipped(name, float(params[EFFECTS[name]]), notes)))
    fc = model.effects.get("coulomb_friction")
    if fc is not None:
        force_A = abs(float(fc["current_A"]))  # a friction moment opposes the motion: the sign is the current's convention
        cfg = _replace(base, effects=tuple(base.effects) + tuple(effects), **overrides)
        ncta = cfg.nominal_ratio * cfg.torque_constant_Nm_per_A  # jaw-equivalent N·m per ampere
        stiffness = cfg.effective_parameters()["drive_stiffness_Nm_per_rad"]
        jaw_A = min(force_A, 0.5 * math.radians(float(fc.get("stretch_deg", 0.0))) * stiffness / ncta)
        effects.append(Effect("coulomb_friction", _clipped("coulomb_friction", jaw_A, notes)))
        if force_A - jaw_A > 0:
            overrides["motor_friction_Nm"] = base.motor_friction_Nm + (force_A - jaw_A) * cfg.torque_constant_Nm_per_A
            notes.append(f"coulomb_friction: {jaw_A:.3g} A on the jaw (the fitted cable stretch {fc.get('stretch_deg', 0.0):.3g} deg), "
                         f"{force_A - jaw_A:.3g} A on the motor shaft (it adds current without stretching the cable)")
    order = {n: i for i, n in enumerate(TRANSMISSION_ORDER)}
    return tuple(sorted(effects, key=lambda e: order[e.name])), overrides, notes


def _clipped(name: str, value: float, notes: list) -> float:
    """``value`` within the simulator's range for effect ``name`` (a note says when it was clipped)."""
    lo, hi = EFFECT_REGISTRY[name].range
    if lo <= value <= hi:
        return value
    clipped = min(max(value, lo), hi)
    notes.append(f"{name}: {EFFECTS[name]} = {value:.4g} is outside the simulator's range [{lo:g}, {hi:g}]; clipped to {clipped:g}")
    return clipped


def _public_params(name: str, params: dict) -> dict:
    return {k: float(v) for k, v in params.items()}


def _gap(score: dict) -> dict:
    return {"angle_rms_deg": score["angle_rms_deg"], "current_rms_A": score["current_rms_A"]}


# ------------------------------------------------------------------ the loop
def _swap_start(model: Model, name: str):
    """Starting effects in which ``name`` takes over the dead band an adopted effect explains.

    Backlash and the cable stretch of Coulomb friction are both play operators:
    a greedy search that adopted one cannot hand the band to the other by
    adding it next to it, only by a joint refit from a swapped start.
    """
    eff = {k: dict(v) for k, v in model.effects.items()}
    if name == "backlash" and "coulomb_friction" in eff and eff["coulomb_friction"].get("stretch_deg", 0) > 1e-4:
        w = eff["coulomb_friction"]["stretch_deg"]
        eff["coulomb_friction"]["stretch_deg"] = 1e-5
        return {**eff, "backlash": {"width_deg": w}}
    if name == "coulomb_friction" and "backlash" in eff and eff["backlash"]["width_deg"] > 1e-4:
        w = eff["backlash"]["width_deg"]
        eff["backlash"]["width_deg"] = 1e-4
        return {**eff, "coulomb_friction": {"current_A": 0.0, "stretch_deg": w}}
    return None


def select_effect(model: Model, d: DiagnosisData, candidates=EFFECT_ORDER, progress=None, *, fixed=()):
    """Fit every candidate not yet in ``model``; return ``(winner or None, table)``.

    A candidate whose look-alike (:data:`_LOOK_ALIKES`) is in ``model`` is
    fitted in its place, never beside it (``table[name]["replaces"]`` names the
    look-alike): two look-alikes in series explain each other's residue, not a
    second effect. One whose look-alike is in ``fixed`` (a starting model's
    effects) is not tried.
    """
    sb = score_model(model, d)
    fitted, replaces = {}, {}
    for name in candidates:
        if name in model.effects:
            continue
        if not d.use_angle and name in _ANGLE_ONLY:
            continue  # angle-only effects cannot be seen without an angle channel
        twins = [t for t in _LOOK_ALIKES.get(name, ()) if t in model.effects]
        if any(t in fixed for t in twins):
            continue
        rest = {k: v for k, v in model.effects.items() if k not in twins}
        replaces[name] = twins
        # every parameter is refit with the new effect: an adopted effect that absorbed part of
        # a second one gives it back only in a joint fit
        cand = fit_model(d, rest, new_effect=name, refit_all=True)
        swap = _swap_start(model, name) if not twins else None
        if swap is not None:
            # plays in series add their widths, so a play already taken by one effect can
            # only pass to another by a joint refit from the swapped start
            alt = fit_model(d, swap)
            if _train_cost(alt, d) < _train_cost(cand, d):
                cand = alt
        fitted[name] = (cand, score_model(cand, d))
        if progress is not None:
            progress(name)
    table = {}
    for name, (cand, sc) in fitted.items():
        c = compare(model, cand, d, sb, sc=sc)
        c["significant"] = bool(c["bic_gain"] > BIC_MARGIN and c["noise_gain"] > NOISE_MARGIN)
        c["model"] = cand
        c["replaces"] = replaces[name]
        table[name] = c
    sig = [n for n, c in table.items() if c["significant"]]
    if not sig:
        return None, table
    # parsimony: a candidate with more parameters must remove PARSIMONY_MARGIN of the noise
    # variance more than a simpler one to be preferred
    top = max(sig, key=lambda n: table[n]["bic_gain"])
    close = [n for n in sig if table[n]["noise_gain"] > table[top]["noise_gain"] - PARSIMONY_MARGIN]
    return min(close, key=lambda n: (_n_params(table[n]["model"]), -table[n]["bic_gain"])), table


def diagnose_signals(t_s, motor_deg, current_A, jaw_t_s=None, jaw_deg=None, *, model: Model | None = None,
                     max_effects: int = 3, smooth_s: float = 0.03, progress=None, notes=()) -> Diagnosis:
    """The diagnosis of a set of signals: baseline ``rigid``, residual analysis, missing effects.

    Parameters
    ----------
    t_s, motor_deg, current_A, jaw_t_s, jaw_deg : array
        As :func:`prepare_data` (the jaw angle is optional).
    model : Model, optional
        Starting model instead of the fitted rigid baseline (a previous
        diagnosis' ``model``, :func:`model_from_dict`). Its parameters are
        used as given for ``gap_before``; added effects refit everything.
    max_effects : int
        At most this many effects are added one after another.
    notes : sequence of str
        Said in the diagnosis' ``notes`` after those of the data.

    Returns
    -------
    Diagnosis
        Reads as the ``jawgauge-diagnosis/1`` content (see docs/diagnosis.md) plus ``noise``,
        ``baseline_gap``, ``final_gap``, ``candidates`` (every candidate's
        held-out evidence per round); its ``data``, ``baseline_model`` and
        ``final_model`` are the arrays and models behind it, :meth:`Diagnosis.to_json` the document.
    """
    d = prepare_data(t_s, motor_deg, current_A, jaw_t_s, jaw_deg, smooth_s=smooth_s)
    if notes:
        d = replace(d, notes=d.notes + tuple(notes))
    return _diagnose(d, model=model, max_effects=max_effects, progress=progress)


def _cap_noise(d: DiagnosisData, model: Model) -> DiagnosisData:
    """The noise cannot exceed what the starting model leaves: cap the difference-based estimates.

    (A drive's controller colours the current noise, which biases the
    difference estimator upwards.)
    """
    jr, cr = residuals(model, d)
    m = d.train | d.test
    sc = min(d.sigma_current_A, float(np.std(cr[m]))) if d.use_current else d.sigma_current_A
    sa = d.sigma_angle_deg
    if d.use_angle:
        mj = d.jaw_train | d.jaw_test
        sa = min(sa, float(np.std(jr[mj]))) or sa
    return replace(d, sigma_current_A=sc or d.sigma_current_A, sigma_angle_deg=sa)


def _diagnose(d: DiagnosisData, *, model=None, max_effects=3, progress=None) -> dict:
    # Thousands of tiny matrix operations (the lag's discretisation, 5×5 solves):
    # a multi-threaded BLAS only adds thread hand-over to each, so run them on one thread.
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return _diagnose_loop(d, model=model, max_effects=max_effects, progress=progress)


# Effects that explain the angle channel alike over a motion band: a second-order lag far below
# its natural frequency is a pure delay, a Bouc–Wen loop is a rounded play. A greedy search can
# adopt the one that also soaks up another effect's current and keep it once that other effect
# is in the model; the exchange step (_settle) then tries the look-alike in its place.
_LOOK_ALIKES = {"cable_elasticity": ("time_delay",), "time_delay": ("cable_elasticity",),
                "hysteresis": ("backlash",), "backlash": ("hysteresis",)}


def _outside_vocabulary(name: str, params: dict) -> bool:
    """True when a fitted effect's parameter lies outside the vocabulary's range (e.g. a lag above 200 Hz: rigid at 1 kHz)."""
    lo, hi = EFFECT_REGISTRY[name].range
    v = params.get(EFFECTS[name])
    return v is not None and name != "coulomb_friction" and not (lo <= abs(v) <= hi)


def _settle(current: Model, found: list, dropped: list, baseline: Model, d: DiagnosisData, compared: list | None = None) -> Model:
    """After the forward/backward search: drop what the vocabulary does not name, exchange look-alikes.

    1. An adopted effect whose final parameter left the vocabulary's range (a
       joint refit moved a 10 Hz lag to 460 Hz: the cable is then rigid at
       1 kHz) is not a named effect: it is dropped and the rest refit. A
       backlash no wider than a cable's stretch (:data:`STRETCH_MAX_DEG`) next
       to ``coulomb_friction`` is, by that bound's definition, the friction's
       stretch: it is handed to it and the model refit (the held-out cost is
       said in the reason).
    2. An adopted effect is exchanged for a look-alike not in the model
       (:data:`_LOOK_ALIKES`) when the exchanged model, refit jointly, is as
       good on the held-out cycles (within :data:`PARSIMONY_MARGIN` of the
       noise variance) with no more parameters, and its held-out BIC is higher
       or it has fewer parameters.
    """
    for f in list(found):
        name = f["effect"]
        if name in current.effects and name not in baseline.effects and _outside_vocabulary(name, current.effects[name]):
            without = _polish(fit_model(d, {k: v for k, v in current.effects.items() if k != name}), d)
            if compared is not None:
                compared.append(without)
            found.remove(f)
            dropped.append({"effect": name, "params": _public_params(name, current.effects[name]),
                            "reason": f"its fitted {EFFECTS[name]} left the vocabulary's range {EFFECT_REGISTRY[name].range}"})
            current = without
    fb = next((f for f in found if f["effect"] == "backlash"), None)
    if (fb is not None and "coulomb_friction" in current.effects and "backlash" not in baseline.effects
            and current.effects["backlash"]["width_deg"] <= STRETCH_MAX_DEG):
        # a play as narrow as a cable's stretch next to the friction that stretches it: the stretch
        eff = {k: dict(v) for k, v in current.effects.items() if k != "backlash"}
        w = current.effects["backlash"]["width_deg"]
        eff["coulomb_friction"]["stretch_deg"] = min(STRETCH_MAX_DEG, eff["coulomb_friction"].get("stretch_deg", 0.0) + w)
        merged = _polish(fit_model(d, eff), d)
        if compared is not None:
            compared.append(merged)
        c = compare(current, merged, d)
        found.remove(fb)
        dropped.append({"effect": "backlash", "params": _public_params("backlash", current.effects["backlash"]),
                        "reason": f"a play of {w:.3g} deg (<= {STRETCH_MAX_DEG} deg) is the cable stretch of coulomb_friction "
                                  f"(held-out noise variance {c['noise_gain']:+.3f} with it as the stretch)"})
        current = merged
    for f in found:
        name = f["effect"]
        if name in baseline.effects:
            continue
        for alt in _LOOK_ALIKES.get(name, ()):
            if alt in current.effects or (not d.use_angle and alt in _ANGLE_ONLY):
                continue
            rest = {k: v for k, v in current.effects.items() if k != name}
            swapped = _polish(fit_model(d, rest, new_effect=alt, refit_all=True), d)
            if compared is not None:
                compared.append(swapped)
            c = compare(current, swapped, d)
            fewer = _n_params(swapped) < _n_params(current)
            if _n_params(swapped) <= _n_params(current) and c["noise_gain"] > -PARSIMONY_MARGIN and (fewer or c["bic_gain"] > 0):
                dropped.append({"effect": name, "params": _public_params(name, current.effects[name]),
                                "reason": f"exchanged for its look-alike {alt} (held-out BIC gain {c['bic_gain']:.1f}, "
                                          f"{_n_params(swapped) - _n_params(current)} parameters)"})
                f.update(effect=alt, params=_public_params(alt, swapped.effects[alt]))
                current = swapped
                break
    return current

# ------------------------------------------------------------------ the guard
PLAIN_PLAY = "plain_play"


def model_label(model: Model) -> str:
    """A model's effects in words: ``rigid`` or ``backlash+scale_error`` (vocabulary order)."""
    return "+".join(model.names) or BASELINE


def heldout_cost(model: Model, d: DiagnosisData, score: dict | None = None) -> float:
    """Held-out misfit in units of the noise: Σ over the channels used of MSE/σ² on the held-out cycles.

    The quantity whose differences :func:`compare` calls ``noise_gain``; 1 per
    channel is a model that meets the noise exactly.
    """
    sc = score or score_model(model, d)
    sig = {"angle": d.sigma_angle_deg, "current": d.sigma_current_A}
    return float(sum(mse / sig[ch] ** 2 for ch, mse in sc["_mse"].items()))


def plain_play_model(d: DiagnosisData) -> Model | None:
    """The plain play, jaw = gain·play(motor, width) + offset: the simplest loop, and the reference a diagnosis must not lose to.

    Its three angle parameters (``backlash`` width, ``scale_error`` gain, the
    offset) are fitted on the fitting cycles' angle alone; its current is the
    linear part on the same regressors as every model's (solved exactly). None
    without an angle channel.

    Examples
    --------
    >>> t = np.arange(0, 12, 1e-3)
    >>> motor = 30 * np.sin(2 * np.pi * 0.5 * t)
    >>> from jawgauge.control.effects import play_operator
    >>> jaw = 0.9 * play_operator(motor, 3.0) + 1.0 + np.random.default_rng(0).normal(0, 0.01, t.size)
    >>> d = prepare_data(t, motor, np.gradient(motor, t), t, jaw)
    >>> m = plain_play_model(d)
    >>> round(m.effects["backlash"]["width_deg"], 1), round(m.effects["scale_error"]["gain"], 2)
    (3.0, 0.9)
    """
    if not d.use_angle:
        return None
    angle_only = replace(d, use_current=False)
    gain = fit_model(angle_only, {}, new_effect="scale_error")
    fitted = fit_model(angle_only, gain.effects, new_effect="backlash", refit_all=True)
    return _finish(fitted.effects, d)


def guard_model(final: Model, compared, d: DiagnosisData, *, plain: Model | None = None) -> tuple[Model, dict]:
    """The model a diagnosis may end with: never worse on the held-out cycles than a simpler one it compared.

    ``compared`` are every model the search scored (the baseline, each
    candidate of each round, each adopted and each reduced model, the plain
    play). The result is the model of ``{final} ∪ compared`` such that no model
    with as many parameters or fewer has a lower held-out cost
    (:func:`heldout_cost`), and no model with more parameters is better by the
    margins an effect must pass to be added (held-out BIC gain >
    :data:`BIC_MARGIN` and removed noise variance > :data:`NOISE_MARGIN`).
    It is reached by moving to the best violating model until none is left;
    each move lowers the held-out cost, so this ends, and it holds whatever
    order the search took.

    Returns ``(model, report)``; ``report`` holds ``replaced`` (the models the
    guard moved away from, in order), ``runners_up`` (every other distinct
    model, best first, with its held-out gap and its ``cost_gap``: how much
    more noise variance it leaves than the final) and the ``rule``.
    """
    scored = {}
    for m in [final, *compared]:
        if m is None:
            continue
        label = PLAIN_PLAY if m is plain else model_label(m)
        sc = score_model(m, d)
        cost = heldout_cost(m, d, sc)
        if label not in scored or cost < scored[label][2]:
            scored[label] = (m, sc, cost)
    # the jaw's angle is what the instrument is judged by, and the plain play predicts only it: a model whose held-out
    # angle misfit exceeds the plain play's by more than the noise margin (in units of the angle noise variance) is
    # not admissible, whatever it gains in the current
    plain_mse = scored[PLAIN_PLAY][1]["_mse"].get("angle") if PLAIN_PLAY in scored else None

    def admissible(lab):
        mse = scored[lab][1]["_mse"].get("angle")
        return plain_mse is None or mse is None or (mse - plain_mse) / d.sigma_angle_deg**2 <= NOISE_MARGIN

    # the final is scored under its effects' label; a compared fit of the same effects that predicts better takes its place
    cur_label = model_label(final)
    replaced = []
    if not admissible(cur_label):
        best = min((lab for lab in scored if admissible(lab)), key=lambda lab: scored[lab][2])
        replaced.append({"model": cur_label, "by": best, "cost_gap": float(scored[cur_label][2] - scored[best][2]),
                         "why": "its held-out angle misfit exceeds the plain play's"})
        cur_label = best
    while True:
        cur, cur_sc, cur_cost = scored[cur_label]
        k = _n_params(cur)
        beaten = []
        for lab, (m, sc, cost) in scored.items():
            if lab == cur_label or cost >= cur_cost or not admissible(lab):
                continue
            if _n_params(m) <= k:
                beaten.append(lab)
            else:
                c = compare(cur, m, d, cur_sc, sc)
                if c["bic_gain"] > BIC_MARGIN and c["noise_gain"] > NOISE_MARGIN:
                    beaten.append(lab)
        if not beaten:
            break
        best = min(beaten, key=lambda lab: scored[lab][2])
        replaced.append({"model": cur_label, "by": best, "cost_gap": float(cur_cost - scored[best][2]),
                         "why": "it predicts the held-out cycles better" + (" with no more parameters" if _n_params(scored[best][0]) <= k
                                                                          else " by the selection margins")})
        cur_label = best
    cur, cur_sc, cur_cost = scored[cur_label]
    runners = sorted((lab for lab in scored if lab != cur_label), key=lambda lab: scored[lab][2])
    report = {
        "model": cur_label,
        "gap": _gap(cur_sc),
        "replaced": replaced,
        "runners_up": [{
            "model": lab, "effects": list(scored[lab][0].names), "n_params": _n_params(scored[lab][0]),
            "gap": _gap(scored[lab][1]), "cost_gap": float(scored[lab][2] - cur_cost),
            "simpler": bool(_n_params(scored[lab][0]) <= _n_params(cur)), "admissible": bool(admissible(lab)),
        } for lab in runners],
        "rule": "the final model's held-out angle misfit exceeds the plain play's (jaw = gain*play(motor, width) + offset, fitted "
                "on the fitting cycles' angle) by at most noise_margin of the angle noise variance; among such models, none the "
                "search compared with as many parameters or fewer (the rigid baseline, each single effect, each smaller set, the "
                "plain play) has a lower held-out misfit (sum over channels of MSE / noise variance), and none with more "
                "parameters beats it by the selection margins; cost_gap: the noise variance a runner-up leaves more than the final",
    }
    return cur, report


def _rebuild_found(found: list, dropped: list, final: Model, baseline: Model, d: DiagnosisData, guard: dict) -> None:
    """After the guard moved the final model: ``found`` lists its effects, ``dropped`` the search's others, with the reason."""
    r0 = guard["replaced"][0]
    why = f"the guard: {r0['model']} was replaced by {guard['model']} ({r0['why']})"
    for f in list(found):
        if f["effect"] not in final.effects:
            found.remove(f)
            dropped.append({"effect": f["effect"], "params": f["params"], "reason": why})
    have = {f["effect"] for f in found}
    new = [e for e in final.names if e not in have and e not in baseline.effects]
    if not new:
        return
    after = score_model(final, d)
    for e in new:
        # each effect's own share: the final model without it (its other parameters as they are, the linear part re-solved)
        without = _finish({k: v for k, v in final.effects.items() if k != e}, d)
        before = score_model(without, d)
        c = compare(without, final, d, before, after)
        words = "; ".join(a["words"] for a in analyse_model(without, d).values())
        found.append({"effect": e, "params": _public_params(e, final.effects[e]), "where": words,
                      "gap_before": _gap(before), "gap_after": _gap(after),
                      "evidence": {"bic_gain": c["bic_gain"], "noise_gain": c["noise_gain"]}, "added_by": "guard"})


def misfit_share(f: dict, base_gap: dict, noise: dict) -> float:
    """The share of the baseline's held-out misfit above the noise that a found effect removed, in its best channel.

    From the entry's ``gap_before``/``gap_after``: (before² − after²) /
    (baseline² − noise²), over the channels whose baseline misfit is above the
    noise by the selection's noise margin. A scale-free size: the current's
    sample count and noise estimate do not weigh it against the angle.
    """
    best = 0.0
    for key, nkey in (("angle_rms_deg", "angle_deg"), ("current_rms_A", "current_A")):
        b0, s = base_gap.get(key), noise.get(nkey)
        gb, ga = f["gap_before"].get(key), f["gap_after"].get(key)
        if None in (b0, s, gb, ga) or not s:
            continue
        excess = b0 * b0 - s * s
        if excess <= NOISE_MARGIN * s * s:
            continue
        best = max(best, (gb * gb - ga * ga) / excess)
    return float(best)


def _diagnose_loop(d: DiagnosisData, *, model=None, max_effects=3, progress=None) -> Diagnosis:
    if not d.test.any() or not d.train.any():
        raise ValueError("the recording is too short to hold out cycles from the fit")
    baseline = model if model is not None else fit_model(d)
    d = _cap_noise(d, baseline)
    base_score = score_model(baseline, d)
    current = baseline
    found, rounds, dropped = [], [], []
    compared = [baseline]  # every model the search scored on the held-out cycles: the guard's field
    for _ in range(max_effects + 2):
        if len(current.effects) - len(baseline.effects) >= max_effects:
            break
        analysis = analyse_model(current, d)
        skip = tuple(x["effect"] for x in dropped)
        winner, table = select_effect(current, d, candidates=tuple(e for e in EFFECT_ORDER if e not in skip), progress=progress,
                                      fixed=tuple(baseline.effects))
        rounds.append({
            n: {"bic_gain": c["bic_gain"], "noise_gain": c["noise_gain"], "significant": c["significant"],
                "params": _public_params(n, c["model"].effects[n]), "gap": _gap(c["score"])}
            for n, c in table.items()
        })
        compared.extend(c["model"] for c in table.values())
        if winner is None:
            break
        cand = _polish(table[winner]["model"], d)
        compared.append(cand)
        if cand is not table[winner]["model"]:
            table[winner] = {**table[winner], **compare(current, cand, d), "model": cand}
        before = score_model(current, d)
        found.append({
            "effect": winner,
            "params": _public_params(winner, cand.effects[winner]),
            "where": "; ".join(a["words"] for a in analysis.values()) or "no channel to analyse",
            "gap_before": _gap(before),
            "gap_after": _gap(table[winner]["score"]),
            "evidence": {"bic_gain": table[winner]["bic_gain"], "noise_gain": table[winner]["noise_gain"]},
        })
        for f in [f for f in found[:-1] if f["effect"] in table[winner]["replaces"]]:
            found.remove(f)
            dropped.append({"effect": f["effect"], "params": f["params"],
                            "reason": f"exchanged for its look-alike {winner} (held-out BIC gain {table[winner]['bic_gain']:.1f})"})
        current = cand
        # backward step: an effect adopted earlier that the new one makes redundant is dropped
        for f in list(found[:-1]):
            name = f["effect"]
            if name not in current.effects or name in baseline.effects:
                continue
            without = _polish(fit_model(d, {k: v for k, v in current.effects.items() if k != name}), d)
            compared.append(without)
            keep = compare(without, current, d)
            if not (keep["bic_gain"] > BIC_MARGIN and keep["noise_gain"] > NOISE_MARGIN):
                found.remove(f)
                dropped.append({"effect": name, "params": f["params"],
                                "reason": f"redundant once {winner} was added (held-out BIC gain of keeping it {keep['bic_gain']:.1f})"})
                current = without
    current = _settle(current, found, dropped, baseline, d, compared)
    plain = plain_play_model(d)
    if plain is not None:
        compared.append(plain)
        if d.use_current and "coulomb_friction" not in plain.effects:
            # the plain play's angle with a friction force in the current: the force is linear, so the angle is the plain play's
            compared.append(_finish({**plain.effects, "coulomb_friction": {"current_A": 0.0, "stretch_deg": 1e-5}}, d))
    current, guard = guard_model(current, compared, d, plain=plain)
    if guard["replaced"]:
        _rebuild_found(found, dropped, current, baseline, d, guard)
    for f in found:
        # later joint refits move earlier effects' parameters: report the final ones
        f["params_at_step"] = f["params"]
        f["params"] = _public_params(f["effect"], current.effects[f["effect"]])
    final_analysis = analyse_model(current, d)
    noise = {"angle_deg": d.sigma_angle_deg if d.use_angle else None, "current_A": d.sigma_current_A if d.use_current else None}
    for f in found:
        f["misfit_share"] = misfit_share(f, _gap(base_score), noise)
        if f["effect"] == "cable_elasticity":
            sig = lag_signature(current, d)
            f["beyond_delay_deg"] = sig
            # a resonance whose mark beyond a delay is below the angle noise is not named (it stays in the model)
            f["nameable"] = bool(sig is None or sig > d.sigma_angle_deg)
    for k, f in enumerate(found):
        f["step"] = k  # the search's order; ``found`` itself is in the verdict's order (DESIGN.md: the verdict is found[0])
    found.sort(key=_verdict_key(_gap(base_score), noise, _nameable), reverse=True)
    report = {
        "format": FORMAT,
        "baseline": BASELINE,
        "verdict": _verdict(found, _gap(base_score), noise, _nameable),
        "found": found,
        "model": model_to_dict(current),
        "start_model": model_to_dict(baseline),
        "noise": noise,
        "baseline_gap": _gap(base_score),
        "final_gap": _gap(score_model(current, d)),
        "where_after": "; ".join(a["words"] for a in final_analysis.values()),
        "candidates": rounds,
        "dropped": dropped,
        "held_out": {"cycles_fit": int(len(np.unique(d.cycle[d.train]))), "cycles_held_out": int(len(np.unique(d.cycle[d.test]))),
                     "rule": "every other motion cycle (odd cycle numbers) is held out from the fit"},
        "selection": {"bic_margin": BIC_MARGIN, "noise_margin": NOISE_MARGIN, "parsimony_margin": PARSIMONY_MARGIN,
                      "rule": "significant: held-out BIC gain (noise level from the data) > bic_margin and removed noise variance > noise_margin; "
                              "among candidates within parsimony_margin of the best removed noise variance, the fewest parameters wins"},
        "guard": guard,
        "notes": list(d.notes),
    }
    return Diagnosis(report, d, baseline, current)


def lag_signature(model: Model, d: DiagnosisData) -> float | None:
    """What a fitted ``cable_elasticity`` does to this motion beyond a pure delay: RMS (deg) on the held-out cycles.

    Far below its natural frequency a second-order lag is a delay
    (τ ≈ 2ζ/ω_n) and its only other mark, a gain error of order (f/f_n)², is
    all that tells a cable resonance from a rigid transmission read late. The
    lag's response to the recorded motor is compared with the best pure delay
    of the motor (τ fitted); below the angle noise the resonance cannot be told
    apart on this motion. None without the effect or an angle channel.
    """
    p = model.effects.get("cable_elasticity")
    if p is None or not d.use_angle:
        return None
    ops = _ops()
    y = ops.second_order_lag(d.t_s, d.motor_deg, p["natural_hz"], p["damping_ratio"])
    tau0 = 2.0 * p["damping_ratio"] / (2 * math.pi * p["natural_hz"])

    def rms(tau):
        r = (y - ops.delay_signal(d.t_s, d.motor_deg, max(tau, 0.0)))[d.test]
        return float(np.sqrt(np.mean((r - r.mean()) ** 2)))

    best = optimize.minimize_scalar(rms, bounds=(0.0, 3.0 * tau0 + 10 * d.dt_s), method="bounded", options={"xatol": 1e-5})
    return float(min(best.fun, rms(tau0)))


def _nameable(f: dict) -> bool:
    """Whether a found effect may be the verdict (a ``cable_elasticity`` the motion cannot tell from a delay may not)."""
    return f.get("nameable", True)


def _verdict(found: list, base_gap: dict, noise: dict, nameable=lambda f: True) -> str:
    """The found effect that removed the largest share of the baseline's held-out misfit (:func:`misfit_share`), or ``none``.

    Only effects the data can tell apart (``nameable``) may be the verdict; with none of those, the largest of all.
    """
    if not found:
        return "none"
    return max(found, key=_verdict_key(base_gap, noise, nameable))["effect"]


def _verdict_key(base_gap: dict, noise: dict, nameable=lambda f: True):
    """The verdict's ranking of a found effect: nameable first, then :func:`misfit_share`, then the held-out BIC gain.

    ``found`` sorted by it (descending, stable) starts with the verdict.
    """
    return lambda f: (bool(nameable(f)), misfit_share(f, base_gap, noise), f["evidence"]["bic_gain"])


@dataclass(frozen=True, eq=False)
class Diagnosis(JsonReport):
    """What :func:`diagnose_signals` found: the report (``diagnosis.json``) and the data and models it came from.

    It reads as the report (``diagnosis["verdict"]``, ``diagnosis["found"]``, a
    read-only mapping); :meth:`to_json` is the document ``diagnosis.json``
    holds. ``data`` is the prepared :class:`DiagnosisData`, ``baseline_model``
    the starting (rigid) model and ``final_model`` the model with the found
    effects; :attr:`residuals` are theirs on every sample, computed once.
    """

    data: DiagnosisData
    baseline_model: Model
    final_model: Model

    @functools.cached_property
    def residuals(self):
        """``((angle before, after), (current before, after))``: the starting and the final model's residuals (:func:`residuals`)."""
        jb, cb = residuals(self.baseline_model, self.data)
        ja, ca = residuals(self.final_model, self.data)
        return (jb, ja), (cb, ca)


def public(diagnosis) -> dict:
    """The diagnosis' JSON document: a :class:`Diagnosis`' :meth:`~Diagnosis.to_json`, or a plain
    dict (e.g. an identification's) without its private keys."""
    if isinstance(diagnosis, Diagnosis):
        return diagnosis.to_json()
    return {k: v for k, v in diagnosis.items() if not k.startswith("_")}

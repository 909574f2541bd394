"""One model of an instrument across the runs of a session, chosen by leave-one-run-out prediction.

A lab records a session: one instrument driven at several rates and loads. The
single-run diagnosis (:mod:`jawgauge.calibration.discrepancy`) fits each run on
its own cycles; here one model, with the same effects for every run, is fitted
on all runs but one and must predict the run left out. A parameter may be
constant or depend linearly on a run's condition (``sine_frequency_hz``,
``reaction_torque_percent``) or on a measured stream (``load_torque_Nm``: the
play then widens and narrows sample by sample with the jaw's load):

    value = base + slope · (x − x_ref)

with ``x_ref`` the session's mean of ``x`` (so ``base`` is the value at the
session's typical conditions).

The model of a run's jaw angle is the motor angle through the angle effects in
the transmission's order (``backlash`` → ``hysteresis`` → ``cable_elasticity``,
``time_delay`` on the measurement), times the run's own rigid transmission
gain, plus the run's own offset: the two numbers a run may fit on itself (the
encoders' zero and the jaw-equivalent ratio, which an importer estimates per
run). Every effect parameter of a held-out run's prediction comes from the
other runs.

Selection (:func:`select_session_model`): every candidate is scored by its
leave-one-run-out (LORO) gap, the mean over runs of the held-out run's angle
RMS. Single effects first, then a second effect beside the best, then each
parameter's dependence. The chosen model is the candidate with the fewest
parameters among those within :data:`SESSION_MARGIN` of the best LORO gap, so
every simpler candidate that was scored (the rigid baseline, each single effect,
each constant-parameter version) has a worse LORO gap: the guard holds by
construction, whatever the search order.

Examples
--------
>>> import numpy as np
>>> t = np.arange(0, 20, 0.01)
>>> runs = []
>>> for k, load in enumerate((0.02, 0.05, 0.08)):
...     m = 30 * np.sin(2 * np.pi * 0.3 * t)
...     tau = np.full(t.size, load)
...     jaw = varying_play(m, 1.0 + 40 * tau) + 0.3 * k
...     runs.append(session_run(f"r{k}", t, m, t, jaw, load_torque_Nm=tau))
>>> sel = select_session_model(runs)                  # doctest: +SKIP
>>> sel.model.describe()                              # doctest: +SKIP
'backlash: width_deg = 2.4 + 40·(load_torque_Nm − 0.05)'
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

from jawgauge.control.effects import TRANSMISSION_ORDER, bouc_wen, delay_signal, play_operator, second_order_lag

from .discrepancy import _savgol, motion_cycles, noise_level

__all__ = [
    "SESSION_EFFECTS",
    "VARIABLES",
    "STREAM_VARIABLES",
    "SESSION_MARGIN",
    "SessionRun",
    "SessionModel",
    "LoroResult",
    "SessionSelection",
    "session_run",
    "varying_play",
    "predict_run",
    "fit_session",
    "loro",
    "rigid_gaps",
    "current_gaps",
    "select_session_model",
]

#: the effects a session model may hold, in the transmission's order (scale_error is the run's own gain;
#: coulomb_friction's cable stretch is bounded to hundredths of a degree and shows in the current)
SESSION_EFFECTS = tuple(e for e in TRANSMISSION_ORDER if e in ("backlash", "hysteresis", "cable_elasticity", "time_delay"))
#: what a parameter may depend on: a run's conditions (meta.json) and the measured load torque
VARIABLES = ("load_torque_Nm", "reaction_torque_percent", "sine_frequency_hz")
#: variables that are streams: a play follows them sample by sample, any other parameter the run's mean
STREAM_VARIABLES = ("load_torque_Nm",)
#: a candidate with more parameters is chosen only if its LORO gap is at least this share below every simpler one's
SESSION_MARGIN = 0.03
#: the parameters fitted per effect: (name, lower, upper); the first may depend on a variable
_PARAMS = {
    "backlash": (("width_deg", 1e-3, 30.0),),
    "hysteresis": (("amplitude_deg", 1e-3, 30.0),),
    "cable_elasticity": (("natural_hz", 0.2, 200.0), ("damping_ratio", 0.05, 5.0)),
    "time_delay": (("delay_s", 1e-5, 0.5),),
}
_START = {"width_deg": (0.5, 2.0, 5.0), "amplitude_deg": (0.5, 2.0, 5.0), "natural_hz": (2.0, 10.0, 40.0),
          "damping_ratio": (0.5,), "delay_s": (0.005, 0.03, 0.1)}
#: the load torque a play follows is low-passed over this time (a key yields over tens of milliseconds)
LOAD_SMOOTH_S = 0.05


# ------------------------------------------------------------------ data
@dataclass(frozen=True, eq=False)
class SessionRun:
    """One run's signals at the session's fitting rate; ``scored`` marks the jaw samples from its first motor reversal on.

    ``motor_deg`` is smoothed as the single-run diagnosis smooths it; ``jaw_deg``
    is the measured jaw at ``jaw_t_s``; ``load_abs_Nm`` the low-passed
    |load torque| on ``t_s`` (None when the run has none); ``conditions`` the
    run's meta.json conditions (``sine_frequency_hz``, ``reaction_torque_percent``).
    """

    name: str
    t_s: np.ndarray
    motor_deg: np.ndarray
    jaw_t_s: np.ndarray
    jaw_deg: np.ndarray
    current_A: np.ndarray | None = None
    motor_vel_deg_s: np.ndarray | None = None
    motor_acc_deg_s2: np.ndarray | None = None
    load_abs_Nm: np.ndarray | None = None
    conditions: dict = field(default_factory=dict)
    sigma_angle_deg: float = float("nan")
    scored: np.ndarray | None = None
    current_scored: np.ndarray | None = None

    @property
    def scored_t_s(self) -> np.ndarray:
        """The times of the scored jaw samples (from the first motor reversal on)."""
        return self.jaw_t_s if self.scored is None else self.jaw_t_s[self.scored]

    def variable(self, name: str):
        """The run's value of a variable: an array for a stream, a float for a condition, None when absent."""
        if name == "load_torque_Nm":
            return self.load_abs_Nm
        v = self.conditions.get(name)
        return None if v is None else float(v)

    def mean_variable(self, name: str):
        v = self.variable(name)
        return None if v is None else float(np.mean(v))


def session_run(name, t_s, motor_deg, jaw_t_s, jaw_deg, *, current_A=None, load_torque_Nm=None, conditions=None,
                fit_rate_hz: float = 100.0, smooth_s: float = 0.03) -> SessionRun:
    """A run's signals prepared for the session fit.

    Parameters
    ----------
    name : str
        The run's name (its recording folder).
    t_s, motor_deg : array
        Drive clock and jaw-equivalent motor angle.
    jaw_t_s, jaw_deg : array
        The measured jaw angle on the drive clock.
    current_A, load_torque_Nm : array, optional
        Motor current and load (jaw side) torque on ``t_s``.
    conditions : dict, optional
        The run's conditions, e.g. ``{"sine_frequency_hz": 0.3, "reaction_torque_percent": 30}``.
    fit_rate_hz : float
        The rate the session is fitted and scored at (the MRD motions are 0.1–0.5 Hz: 100 Hz keeps
        200 samples a cycle and costs a tenth of 1 kHz).
    smooth_s : float
        Savitzky–Golay window of the motor angle and its derivatives (as the single-run diagnosis).

    Samples before the first motor reversal are left out (the play's state is unknown there).
    """
    t = np.asarray(t_s, float)
    m_raw = np.asarray(motor_deg, float)
    if t.size < 20 or m_raw.shape != t.shape:
        raise ValueError(f"run {name}: the drive streams are too short or of unequal length")
    dt = float(np.median(np.diff(t)))
    smooth_s = max(smooth_s, 5 * dt)
    m = _savgol(m_raw, dt, smooth_s, 0)
    cycle, rev = motion_cycles(t, m_raw, smooth_s=smooth_s)
    start = float(rev[0]) if rev.size else float(t[0])
    step = max(1, int(round(1.0 / (fit_rate_hz * dt))))
    # the model runs from the run's start (so the play is engaged when the first reversal comes), scored from it on
    keep = np.zeros(t.size, bool)
    keep[::step] = True
    jt = np.asarray(jaw_t_s, float)
    jv = np.asarray(jaw_deg, float)
    inside = (jt >= t[0]) & (jt <= t[-1]) & np.isfinite(jv)
    jt, jv = jt[inside], jv[inside]
    jstep = max(1, int(round(1.0 / (fit_rate_hz * float(np.median(np.diff(jt)))))) if jt.size > 1 else 1)
    jt, jv = jt[::jstep], jv[::jstep]
    scored = jt >= start
    if scored.sum() < 20:
        raise ValueError(f"run {name}: fewer than 20 jaw-angle samples after the first motor reversal")
    cur = vel = acc = None
    if current_A is not None:
        cur = np.asarray(current_A, float)[keep]
        vel = _savgol(m_raw, dt, smooth_s, 1)[keep]
        acc = _savgol(m_raw, dt, smooth_s, 2)[keep]
    load = None
    if load_torque_Nm is not None:
        tau = np.abs(np.asarray(load_torque_Nm, float))
        a = 1.0 - math.exp(-dt / LOAD_SMOOTH_S)
        from scipy.signal import lfilter

        load = lfilter([a], [1.0, a - 1.0], tau, zi=[tau[0] * (1 - a)])[0][keep]
    sig = noise_level(jv - np.interp(jt, t[keep], m[keep]))
    return SessionRun(name=str(name), t_s=t[keep], motor_deg=m[keep], jaw_t_s=jt, jaw_deg=jv, current_A=cur,
                      motor_vel_deg_s=vel, motor_acc_deg_s2=acc, load_abs_Nm=load, conditions=dict(conditions or {}),
                      sigma_angle_deg=float(sig), scored=scored, current_scored=t[keep] >= start)


def varying_play(x_deg, width_deg) -> np.ndarray:
    """The play operator with a width that may change sample by sample.

    ``y[k] = clip(y[k-1], x[k] − w[k]/2, x[k] + w[k]/2)``, starting centred;
    :func:`jawgauge.control.effects.play_operator` with the width clipped at zero.

    Examples
    --------
    >>> varying_play([0, 1, 2, 1, 0], [2, 2, 2, 2, 0]).tolist()
    [0.0, 0.0, 1.0, 1.0, 0.0]
    """
    x = np.asarray(x_deg, float)
    # a dependence extrapolated below zero width means no play there, not an error
    return play_operator(x, np.broadcast_to(np.maximum(np.asarray(width_deg, float), 0.0), x.shape).copy())


# ------------------------------------------------------------------ model
@dataclass(frozen=True)
class SessionModel:
    """Effects and how each parameter depends on a variable.

    ``params`` maps ``"effect.param"`` → ``{"base": value at x_ref, "slope": per unit of x,
    "varies_with": variable or None, "x_ref": session mean of x}``.
    """

    effects: tuple = ()
    params: dict = field(default_factory=dict)

    @property
    def n_params(self) -> int:
        return sum(1 + (p["varies_with"] is not None) for p in self.params.values())

    @property
    def key(self) -> tuple:
        return (self.effects, tuple(sorted((k, p["varies_with"]) for k, p in self.params.items())))

    def value(self, key: str, run: SessionRun, *, stream: bool = True):
        """A parameter's value on a run: an array when it follows a stream (and ``stream``), else a float."""
        p = self.params[key]
        if p["varies_with"] is None:
            return p["base"]
        x = run.variable(p["varies_with"]) if stream and p["varies_with"] in STREAM_VARIABLES and key == "backlash.width_deg" \
            else run.mean_variable(p["varies_with"])
        if x is None:
            raise ValueError(f"run {run.name} has no {p['varies_with']}, which the model's {key} depends on")
        lo, hi = _bounds(key)
        return np.clip(p["base"] + p["slope"] * (np.asarray(x, float) - p["x_ref"]), lo, hi) if np.ndim(x) else \
            float(min(max(p["base"] + p["slope"] * (x - p["x_ref"]), lo), hi))

    def at_run(self, run: SessionRun) -> dict:
        """Effect → parameters on this run, each a float (a stream's mean)."""
        out = {}
        for key in self.params:
            e, n = key.split(".")
            out.setdefault(e, {})[n] = float(np.mean(self.value(key, run)))
        return out

    def describe(self) -> str:
        parts = []
        for key, p in self.params.items():
            e, n = key.split(".")
            if p["varies_with"] is None:
                parts.append(f"{e}: {n} = {p['base']:.4g}")
            else:
                parts.append(f"{e}: {n} = {p['base']:.4g} + {p['slope']:.4g}·({p['varies_with']} − {p['x_ref']:.4g})")
        return "; ".join(parts) or "rigid"

    def to_dict(self) -> dict:
        return {"effects": list(self.effects), "params": {k: dict(v) for k, v in self.params.items()},
                "form": "value = base + slope * (x - x_ref) where varies_with names x, else value = base; "
                        "a backlash width follows the low-passed |load_torque_Nm| sample by sample, any other parameter the run's mean"}

    @classmethod
    def from_dict(cls, data: dict) -> "SessionModel":
        effects = tuple(data["effects"])
        unknown = [e for e in effects if e not in _PARAMS]
        if unknown:
            raise ValueError(f"unknown session effect(s) {unknown}; use {', '.join(SESSION_EFFECTS)}")
        params = {}
        for k, v in data["params"].items():
            if v.get("varies_with") is not None and v["varies_with"] not in VARIABLES:
                raise ValueError(f"{k} varies with {v['varies_with']!r}, not one of {', '.join(VARIABLES)}")
            params[k] = {"base": float(v["base"]), "slope": float(v.get("slope", 0.0)), "varies_with": v.get("varies_with"),
                         "x_ref": float(v.get("x_ref", 0.0))}
        return cls(effects, params)


def _bounds(key: str):
    e, n = key.split(".")
    for name, lo, hi in _PARAMS[e]:
        if name == n:
            return lo, hi
    raise KeyError(key)


def _through(model: SessionModel, run: SessionRun, effects) -> np.ndarray:
    """The motor angle through the model's transmission effects among ``effects``, in the transmission's order, on ``run.t_s``."""
    x = run.motor_deg
    for e in TRANSMISSION_ORDER:
        if e not in model.effects or e not in effects or e == "time_delay":
            continue
        if e == "backlash":
            x = varying_play(x, model.value("backlash.width_deg", run))
        elif e == "hysteresis":
            x = bouc_wen(run.t_s, x, model.value("hysteresis.amplitude_deg", run))
        elif e == "cable_elasticity":
            x = second_order_lag(run.t_s, x, model.value("cable_elasticity.natural_hz", run), model.value("cable_elasticity.damping_ratio", run))
    return x


def _chain(model: SessionModel, run: SessionRun) -> np.ndarray:
    """The modelled jaw at ``run.jaw_t_s`` before the run's own gain and offset."""
    x = _through(model, run, model.effects)
    if "time_delay" in model.effects:
        x = delay_signal(run.t_s, x, model.value("time_delay.delay_s", run))
    return np.interp(run.jaw_t_s, run.t_s, x)


def _own_gain_offset(y, jaw):
    """The run's own rigid gain and offset: jaw ≈ g·y + c by least squares; returns the residual."""
    A = np.column_stack([y, np.ones_like(y)])
    coef, *_ = np.linalg.lstsq(A, jaw, rcond=None)
    return jaw - A @ coef, coef


def predict_run(model: SessionModel, run: SessionRun):
    """``(residual, (gain, offset))`` on the scored samples: the run's jaw angle minus the model, the run's own gain and
    offset fitted on it."""
    y = _chain(model, run)
    if run.scored is not None:
        return _own_gain_offset(y[run.scored], run.jaw_deg[run.scored])
    return _own_gain_offset(y, run.jaw_deg)


def _rms(r) -> float:
    return float(np.sqrt(np.mean(np.square(r))))


# ------------------------------------------------------------------ fitting
def _layout(model: SessionModel):
    """The free numbers of a model: (key, 'base'|'slope', lo, hi, log)."""
    out = []
    for key, p in model.params.items():
        lo, hi = _bounds(key)
        out.append((key, "base", lo, hi, True))
        if p["varies_with"] is not None:
            out.append((key, "slope", -np.inf, np.inf, False))
    return out


def _with(model: SessionModel, vec, layout) -> SessionModel:
    params = {k: dict(v) for k, v in model.params.items()}
    for x, (key, what, lo, hi, log) in zip(vec, layout):
        params[key][what] = float(math.exp(x)) if log else float(x)
    return SessionModel(model.effects, params)


def _slope_scale(key: str, variable: str, runs) -> float:
    """A slope that moves the parameter by its own size over the variable's spread (the optimiser's unit)."""
    xs = np.array([r.mean_variable(variable) for r in runs], float)
    spread = float(np.ptp(xs)) if xs.size > 1 and np.ptp(xs) > 0 else max(float(np.mean(np.abs(xs))), 1e-9)
    if variable in STREAM_VARIABLES:
        spread = max(spread, float(np.mean([np.ptp(r.variable(variable)) for r in runs])))
    return 1.0 / spread


def fit_session(model: SessionModel, runs, *, max_nfev: int = 60) -> SessionModel:
    """The model's parameters fitted on ``runs`` (each run its own gain and offset; every run weighs the same).

    ``model`` gives the structure and the starting values.
    """
    layout = _layout(model)
    if not layout:
        return model
    weights = [1.0 / math.sqrt(max(r.scored_t_s.size, 1)) for r in runs]
    scales = np.array([1.0 if log else _slope_scale(key, model.params[key]["varies_with"], runs) for key, _, _, _, log in layout])

    def resid(v):
        m = _with(model, _unscale(v, layout, scales), layout)
        try:
            return np.concatenate([predict_run(m, r)[0] * w for r, w in zip(runs, weights)])
        except (ValueError, FloatingPointError, np.linalg.LinAlgError):
            return np.full(sum(r.scored_t_s.size for r in runs), 1e3)

    x0 = np.array([math.log(min(max(model.params[k][w], lo * 1.0001), hi * 0.9999)) if log else model.params[k][w] / scales[i]
                   for i, (k, w, lo, hi, log) in enumerate(layout)])
    lo = np.array([math.log(f[2]) if f[4] else -np.inf for f in layout])
    hi = np.array([math.log(f[3]) if f[4] else np.inf for f in layout])
    with np.errstate(all="ignore"):
        sol = optimize.least_squares(resid, x0, bounds=(lo, hi), diff_step=1e-3, max_nfev=max_nfev * len(layout), method="trf",
                                     ftol=1e-5, xtol=1e-5)
        best = sol.x if sol.cost <= 0.5 * float(np.sum(resid(x0) ** 2)) else x0
    return _with(model, _unscale(best, layout, scales), layout)


def _unscale(v, layout, scales):
    return np.array([x if f[4] else x * s for x, f, s in zip(v, layout, scales)])


def _starts(effects: tuple, runs, fixed: dict | None = None):
    """Starting models for a set of constant-parameter effects: the grid of each effect not in ``fixed``."""
    grids = []
    for e in effects:
        if fixed and e in fixed:
            grids.append([fixed[e]])
            continue
        names = [n for n, _, _ in _PARAMS[e]]
        combos = [{}]
        for n in names:
            combos = [{**c, n: v} for c in combos for v in _START[n]]
        grids.append(combos)
    out = [{}]
    for e, g in zip(effects, grids):
        out = [{**o, e: c} for o in out for c in g]
    models = []
    for o in out:
        params = {f"{e}.{n}": {"base": float(v), "slope": 0.0, "varies_with": None, "x_ref": 0.0} for e in effects for n, v in o[e].items()}
        models.append(SessionModel(tuple(e for e in TRANSMISSION_ORDER if e in effects), params))
    return models


def _cost(model, runs) -> float:
    return float(np.mean([_rms(predict_run(model, r)[0]) ** 2 for r in runs]))


def fit_best_start(starts, runs, *, max_nfev: int = 60) -> SessionModel:
    """The best of several starting models by cost on ``runs``, then fitted."""
    best = min(starts, key=lambda m: _cost(m, runs))
    return fit_session(best, runs, max_nfev=max_nfev)


@dataclass(frozen=True)
class LoroResult:
    """A model's leave-one-run-out gaps: ``gaps[name]`` the held-out run's angle RMS, ``folds[name]`` the model fitted without it."""

    model: SessionModel
    gaps: dict
    folds: dict

    @property
    def score(self) -> float:
        return float(np.mean(list(self.gaps.values())))


def _fold(args):
    model, runs, i = args
    train = [r for j, r in enumerate(runs) if j != i]
    m = fit_session(model, train)
    return m, _rms(predict_run(m, runs[i])[0])


def loro(model: SessionModel, runs, *, map_fn=map) -> LoroResult:
    """Leave one run out: fit ``model`` (its values as the start) on all runs but each one, score that one.

    ``map_fn`` maps the folds (``map``, or a Dask client's map-and-gather).
    """
    out = list(map_fn(_fold, [(model, runs, i) for i in range(len(runs))]))
    return LoroResult(model, {r.name: g for r, (_, g) in zip(runs, out)}, {r.name: m for r, (m, _) in zip(runs, out)})


def rigid_gaps(runs) -> dict:
    """Each run's angle RMS under the rigid baseline: jaw = g·motor + c with the run's own gain and offset."""
    return {r.name: _rms(predict_run(SessionModel(), r)[0]) for r in runs}


def _current_design(run: SessionRun, jaw_true=None, with_load: bool = False):
    cols = [run.motor_acc_deg_s2, run.motor_vel_deg_s, np.ones_like(run.t_s)]
    if jaw_true is not None:
        dt = float(np.median(np.diff(run.t_s)))
        v = _savgol(jaw_true, dt, 5 * dt, 1)
        cols += [_savgol(jaw_true, dt, 5 * dt, 2), v, np.tanh(v / 2.0)]
        if with_load:
            cols.append(np.tanh(v / 2.0) * run.mean_variable("load_torque_Nm"))
    return np.column_stack(cols)


def current_gaps(model: SessionModel | None, runs) -> dict:
    """Each run's current RMS when the current coefficients are fitted on the other runs (None without a current).

    Rigid (``model`` None): ``a·θ̈m + b·θ̇m + c``. With a model: plus the modelled jaw's acceleration and velocity
    (its share of inertia and viscous load) and a Coulomb term ``F·tanh(θ̇j/2)``, its force growing with the run's
    mean |load torque| where every run has one.
    """
    if any(r.current_A is None for r in runs):
        return {r.name: None for r in runs}
    with_load = model is not None and all(r.load_abs_Nm is not None for r in runs)
    designs = []
    for r in runs:
        jt = None if model is None else _through(model, r, ("backlash", "hysteresis"))  # the jaw's own motion, before the cable
        m = r.current_scored if r.current_scored is not None else slice(None)
        designs.append((_current_design(r, jt, with_load)[m], r.current_A[m]))
    out = {}
    for i, r in enumerate(runs):
        X = np.vstack([d for j, (d, _) in enumerate(designs) if j != i])
        y = np.concatenate([c for j, (_, c) in enumerate(designs) if j != i])
        s = np.maximum(np.sqrt(np.mean(X**2, axis=0)), 1e-300)
        beta, *_ = np.linalg.lstsq(X / s, y, rcond=None)
        out[r.name] = _rms(designs[i][1] - designs[i][0] @ (beta / s))
    return out


# ------------------------------------------------------------------ selection
@dataclass(frozen=True)
class SessionSelection:
    """What :func:`select_session_model` tried and chose.

    ``model`` is the chosen model fitted on every run, ``loro`` its leave-one-run-out result, ``rigid`` each run's
    rigid-baseline gap, ``candidates`` every candidate's LORO result in the order tried, ``evidence`` each chosen
    effect's LORO gap without it (the model refit on the rest), ``verdict`` the effect whose removal costs most,
    ``without`` each chosen effect's rest model, fitted on every run (no effects: the rigid baseline).
    """

    model: SessionModel
    loro: LoroResult
    rigid: dict
    candidates: tuple
    evidence: dict
    verdict: str
    variables: tuple
    without: dict = field(default_factory=dict)

    @property
    def rigid_score(self) -> float:
        return float(np.mean(list(self.rigid.values())))


def _with_dependence(model: SessionModel, key: str, variable: str, runs) -> SessionModel:
    xs = [r.mean_variable(variable) for r in runs]
    params = {k: dict(v) for k, v in model.params.items()}
    params[key].update(varies_with=variable, slope=0.0, x_ref=float(np.mean(xs)))
    return SessionModel(model.effects, params)


def available_variables(runs) -> tuple:
    """The variables every run has, with a spread across the runs (a constant condition says nothing)."""
    out = []
    for v in VARIABLES:
        vals = [r.mean_variable(v) for r in runs]
        if all(x is not None for x in vals) and float(np.ptp(vals)) > 1e-12 * max(1.0, float(np.max(np.abs(vals)))):
            out.append(v)
    return tuple(out)


def select_session_model(runs, *, effects=SESSION_EFFECTS, max_effects: int = 2, margin: float = SESSION_MARGIN,
                         map_fn=map, progress=None) -> SessionSelection:
    """The session model chosen by leave-one-run-out prediction, with the guard by construction.

    1. Each effect alone, constant parameters (fitted on all runs from a grid of starts, then LORO).
    2. Up to ``max_effects``: a further effect beside the best so far.
    3. Each parameter of the best set: each variable of :func:`available_variables` it may depend on.
    4. The chosen model is the candidate with the fewest parameters among those whose LORO gap is within
       ``margin`` of the best (and below the rigid baseline's by that margin, else rigid: ``none``).

    Parameters
    ----------
    runs : sequence of SessionRun
        At least three runs (two to fit, one to predict).
    map_fn : callable
        Maps the LORO folds (``map``, or a Dask client's).
    progress : callable, optional
        Called with each candidate's description once it is scored.
    """
    runs = list(runs)
    if len(runs) < 3:
        raise ValueError(f"a session diagnosis needs at least 3 runs (two to fit, one to predict); got {len(runs)}")
    names = [r.name for r in runs]
    if len(set(names)) != len(names):
        raise ValueError(f"two runs share a name: {names}")
    rigid = rigid_gaps(runs)
    rigid_score = float(np.mean(list(rigid.values())))
    tried: dict = {}

    def score(model):
        if model.key not in tried:
            tried[model.key] = loro(model, runs, map_fn=map_fn)
            if progress is not None:
                progress(f"{model.describe()}: LORO {tried[model.key].score:.4g} deg")
        return tried[model.key]

    fitted_sets: dict = {}

    def fitted_set(effs, fixed=None):
        key = tuple(e for e in TRANSMISSION_ORDER if e in effs)
        if key not in fitted_sets:
            fitted_sets[key] = fit_best_start(_starts(key, runs, fixed), runs)
        return fitted_sets[key]

    # 1–2: effect sets with constant parameters
    best = None
    for _ in range(max_effects):
        base_effects = best.model.effects if best is not None else ()
        fixed = None
        if best is not None:
            fixed = {e: {k.split(".")[1]: v["base"] for k, v in best.model.params.items() if k.startswith(e + ".")} for e in base_effects}
        round_best = None
        for e in effects:
            if e in base_effects:
                continue
            res = score(fitted_set(base_effects + (e,), fixed))
            if round_best is None or res.score < round_best.score:
                round_best = res
        if round_best is None or (best is not None and round_best.score > best.score * (1 - margin)):
            break
        best = round_best
    # 3: each parameter's dependence, greedily
    variables = available_variables(runs)
    if best is not None:
        improved = True
        while improved:
            improved = False
            trial = None
            for key, p in best.model.params.items():
                if p["varies_with"] is not None or key == "cable_elasticity.damping_ratio":
                    continue
                for v in variables:
                    m = fit_session(_with_dependence(best.model, key, v, runs), runs)
                    res = score(m)
                    if trial is None or res.score < trial.score:
                        trial = res
            if trial is not None and trial.score < best.score * (1 - margin):
                best, improved = trial, True
    # 4: the guard: the fewest parameters among those within the margin of the best LORO gap
    all_res = list(tried.values())
    top = min([rigid_score] + [r.score for r in all_res])
    ok = [r for r in all_res if r.score <= top * (1 + margin) and r.score < rigid_score * (1 - margin)]
    if not ok:
        chosen = LoroResult(SessionModel(), dict(rigid), {})
        evidence, without, verdict = {}, {}, "none"
        final = SessionModel()
    else:
        chosen = min(ok, key=lambda r: (r.model.n_params, r.score))
        final = chosen.model  # fitted on every run before its LORO
        evidence, without = {}, {}
        for e in chosen.model.effects:
            rest = tuple(x for x in chosen.model.effects if x != e)
            if not rest:
                evidence[e], without[e] = rigid_score, SessionModel()
                continue
            params = {k: dict(v) for k, v in chosen.model.params.items() if not k.startswith(e + ".")}
            without[e] = fit_session(SessionModel(rest, params), runs)
            evidence[e] = score(without[e]).score
        verdict = max(evidence, key=evidence.get)
    return SessionSelection(model=final, loro=chosen, rigid=rigid, candidates=tuple(all_res), evidence=evidence, verdict=verdict,
                            variables=variables, without=without)


def alone_parameters(model: SessionModel, run: SessionRun) -> dict:
    """The model's effects with constant parameters fitted on this run alone (the parameters' spread across runs)."""
    params = {k: {"base": float(np.mean(model.value(k, run))), "slope": 0.0, "varies_with": None, "x_ref": 0.0} for k in model.params}
    return fit_session(SessionModel(model.effects, params), [run]).at_run(run)


__all__ += ["alone_parameters", "available_variables", "fit_best_start"]

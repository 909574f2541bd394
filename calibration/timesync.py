"""Camera clock → drive clock: offset and drift from the jaw angle or from trigger edges.

The model (docs/sync.md; :mod:`jawgauge.clock`)::

    t_drive = t_cam · (1 + drift_ppm · 1e-6) + offset_s

Two ways to find it:

``angle``
    Align the measured jaw angle θa (camera clock) with the drive's motor angle
    (drive clock, jaw-equivalent). Where the transmission moves normally the jaw
    follows the motor with a direction-dependent offset (backlash puts the jaw
    ``w/2`` behind the motor in either direction)::

        θa(t_cam) ≈ g · motor(t_drive(t_cam)) + c₊  (motor moving up)
        θa(t_cam) ≈ g · motor(t_drive(t_cam)) + c₋  (motor moving down)

    After each reversal the motor crosses the play before the jaw moves again;
    those samples are excluded (motor travel since the turning point shorter
    than ``exclusion_factor`` × the fitted play) and what remains is weighted
    with Tukey's biweight, so neither the dead band nor outliers pull the clock.
    The fit is a Gauss–Newton / IRLS on the residual with the motor interpolated
    by a cubic spline at the predicted drive times (sub-sample precision),
    started from a masked normalised cross-correlation on a uniform grid
    (robust to dropped frames: gaps are masked, not filled).

``trigger``
    When drive.csv has a ``trigger`` column (0/1, the camera's trigger output
    sampled by the drive), rising edges are matched to frame numbers (dropped
    frames leave their edge unmatched) and the clock is a straight-line fit of
    edge time against frame time: precise to the drive tick.

What the angle method cannot separate: a constant transmission lag (cable
elasticity's phase lag at low frequency, a measurement delay) looks exactly like
a clock offset; the angle method reports their sum. So its σ says so: a lag
given by the lab (``transmission_lag_s``, ``--lag-s``) is added back with its
own σ; without one the lag is bounded by the worst plausible cable of the
instrument class (:func:`jawgauge.calibration.transmission.instrument_class_lag`)
and that bound goes into ``offset_sigma_s`` (``lag_limited``, ``lag_warning``
name the fix). The trigger method measures the clocks alone; with both
available sync.json reports the difference as ``apparent_transmission_lag_s``.

This module holds the estimators, on arrays; the ``jawgauge sync`` step that
loads a recording, measures its frames and writes ``jaw.csv`` and
``sync.json`` is :mod:`jawgauge.pipeline.sync`.

Examples
--------
>>> import numpy as np
>>> t_drive = np.arange(0, 10, 1e-3)
>>> motor = 20 * np.sin(2 * np.pi * 0.4 * t_drive) + 5 * np.sin(2 * np.pi * 1.1 * t_drive)
>>> t_cam = np.arange(0.5, 9.5, 0.05)
>>> true_drive = t_cam * (1 + 40e-6) + 0.0123
>>> theta = np.interp(true_drive, t_drive, motor) - 3.0
>>> r = estimate_clock_sync(t_cam, theta, np.ones(t_cam.size, bool), t_drive, motor)
>>> abs(r.offset_s - 0.0123) < 1e-4, abs(r.drift_ppm - 40) < 5
(True, True)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from scipy import optimize, signal
from scipy.interpolate import CubicSpline

from jawgauge.calibration.transmission import TransmissionLag, instrument_class_lag
from jawgauge.clock import CLOCK_MODEL, ClockModel
from jawgauge.control.features import turning_points
from jawgauge.robust import difference_noise_sigma, mad_sigma

__all__ = [
    "SyncConfig",
    "SyncResult",
    "estimate_clock_sync",
    "apply_sync",
    "synced_jaw",
    "reversal_travel",
    "coarse_offset_xcorr",
    "SYNC_FORMAT",
    "OffsetSigmaBudget",
    "offset_sigma_budget",
    "OFFSET_TARGET_S",
    "OFFSET_SIGMA_PARTS",
]

SYNC_FORMAT = "jawgauge-sync/1"
MODEL = CLOCK_MODEL


# ------------------------------------------------------------------ config / result
@dataclass(frozen=True)
class SyncConfig:
    """Hyper-parameters of :func:`estimate_clock_sync`.

    Parameters
    ----------
    method : {"auto", "angle", "trigger"}
        ``auto`` uses the trigger edges when given, else the angles.
    fit_gain : bool
        Fit the jaw/motor scale ``g`` (a transmission ratio or image scale
        error); otherwise ``g = ±1``.
    exclusion_factor, exclusion_margin_deg : float
        After a reversal, samples are used only once the motor has travelled
        ``exclusion_factor × play + exclusion_margin_deg`` from the turning
        point (play = the fitted c₋ − c₊ gap).
    reversal_threshold_deg : float
        The motor has reversed once it has come back this far from its extreme
        (raised to 5× the encoder noise if that is larger).
    tukey_c : float
        Tukey biweight tuning constant, in robust standard deviations.
    offset_range_s : (float, float) or None
        Search range of the coarse offset; ``None`` = every offset at which at
        least ``min_overlap`` of the frames fall inside the drive log.
    coarse_rate_hz : float
        Grid rate of the coarse cross-correlation.
    model_jitter : bool
        Fit a noise model ``var = a·σ² + b·(g·v)²`` (vision noise plus
        timestamp jitter × jaw speed) and weight with it.
    trigger_reference : {"rise", "centre"}
        Which instant of a trigger pulse the frame's timestamp (its exposure
        midpoint) corresponds to: ``rise`` = rising edge + exposure_s/2
        (exposure from frames.csv, else 0), ``centre`` = midpoint of the pulse.
    transmission_lag_s : float or None
        Angle method: the jaw's known lag behind the motor (a lab's
        measurement, or a triggered run's ``apparent_transmission_lag_s``);
        it is added to the offset. ``None`` = not known: the offset keeps the
        lag and its σ takes the instrument class's bound.
    transmission_lag_sigma_s : float
        1-σ of a given ``transmission_lag_s``.
    transmission_lag_source : str
        Where a given ``transmission_lag_s`` comes from (sync.json's
        ``transmission_lag_source``): ``"given"``, or ``"drive streams: …"``
        from :func:`jawgauge.calibration.lag.lag_from_torque`.
    lag_class_min_natural_hz, lag_class_max_damping_ratio, lag_class_max_lead_s : float
        The instrument class whose worst plausible cable bounds an unknown lag,
        and how far a loop's shape may make the jaw appear to lead
        (:func:`jawgauge.calibration.transmission.instrument_class_lag`).
    lag_change_s : float or None
        How far the transmission lag may change during a run (a loop that
        changes with load, temperature, wear). A lag changing by ΔL over the
        used frames' span T fakes a drift of up to ΔL/T, which the angles
        cannot tell from a clock drift: the angle method's ``drift_sigma_ppm``
        takes ``ΔL/(√3·T)`` in quadrature (``lag_drift_sigma_ppm``), and the
        trigger method's band is narrowed by the angles' drift only within that.
        ``None``: 20 ms when the lag is unknown (the instrument class; chosen
        on the MRD tool 4 runs 00, 09, 22, 41, where the angles' drift was off
        by up to 1050 ppm over 19 s), 0 when ``transmission_lag_s`` is given
        (the lab characterised its transmission: give its change here too).
    """

    method: str = "auto"
    fit_gain: bool = True
    exclusion_factor: float = 1.5
    exclusion_margin_deg: float = 0.1
    reversal_threshold_deg: float = 0.05
    tukey_c: float = 4.685
    max_iter: int = 60
    offset_range_s: tuple | None = None
    min_overlap: float = 0.5
    coarse_rate_hz: float = 200.0
    model_jitter: bool = True
    trigger_reference: str = "rise"
    transmission_lag_s: float | None = None
    transmission_lag_sigma_s: float = 0.0
    transmission_lag_source: str = "given"
    lag_class_min_natural_hz: float = 5.0
    lag_class_max_damping_ratio: float = 1.0
    lag_class_max_lead_s: float = 0.010
    lag_change_s: float | None = None

    def __post_init__(self):
        if self.method not in ("auto", "angle", "trigger"):
            raise ValueError(f"method must be auto, angle or trigger, not {self.method!r}")
        if self.trigger_reference not in ("rise", "centre"):
            raise ValueError(f"trigger_reference must be rise or centre, not {self.trigger_reference!r}")
        if self.lag_change_s is not None and not (self.lag_change_s >= 0):
            raise ValueError(f"lag_change_s must be >= 0, not {self.lag_change_s!r}")
        if not (self.transmission_lag_sigma_s >= 0):
            raise ValueError(f"transmission_lag_sigma_s must be >= 0, not {self.transmission_lag_sigma_s!r}")

    def lag_drift_sigma_ppm(self, span_s: float) -> float:
        """1-σ of the drift a lag changing by up to ``lag_change_s`` over ``span_s`` fakes, in ppm."""
        change = self.lag_change_s if self.lag_change_s is not None else (0.020 if self.transmission_lag_s is None else 0.0)
        return float(change / (math.sqrt(3.0) * span_s) * 1e6) if span_s > 0 else 0.0

    def transmission_lag(self) -> TransmissionLag:
        """The lag the angle method adds back: the given one, else the instrument class's bound."""
        if self.transmission_lag_s is not None:
            return TransmissionLag(float(self.transmission_lag_s), float(self.transmission_lag_sigma_s), self.transmission_lag_source)
        return instrument_class_lag(self.lag_class_min_natural_hz, self.lag_class_max_damping_ratio, self.lag_class_max_lead_s)


#: how :meth:`SyncResult.lag_warning` names what lifts the lag's limit: the library's parameters (the CLI passes its flags)
LAG_FIX_NAMES = MappingProxyType({"method": "method='trigger'", "lag_s": "lag_s"})


@dataclass(frozen=True)
class SyncResult:
    """Clock model and how well it is known (1-σ).

    ``offset_s`` is the offset at camera time 0 (the contract's model); when
    the camera clock's zero lies far from the recording it is strongly
    correlated with the drift, so ``offset_ref_s`` gives the offset at
    ``t_ref_cam_s`` (the middle of the used frames), nearly uncorrelated.

    With the angle method the offset is ``clock offset − transmission lag``
    plus the lag sync added back (``transmission_lag_s``): ``offset_sigma_s``
    and ``offset_ref_sigma_s`` hold the fit's own σ (``clock_offset_sigma_s``,
    ``clock_offset_ref_sigma_s``) and the lag's (``transmission_lag_sigma_s``)
    in quadrature. With the trigger method the offset is the clocks' alone.
    """

    offset_s: float
    drift_ppm: float
    offset_sigma_s: float
    drift_sigma_ppm: float
    method: str
    n_frames: int
    n_used: int
    residual_rms_deg: float
    t_ref_cam_s: float
    offset_ref_s: float
    offset_ref_sigma_s: float
    offset_drift_correlation: float
    jaw_zero_offset_deg: float = float("nan")
    jaw_motor_gain: float = float("nan")
    direction_offsets_deg: tuple = (float("nan"), float("nan"))
    play_deg: float = float("nan")
    exclusion_travel_deg: float = float("nan")
    jitter_s: float = float("nan")
    condition_number: float = float("nan")
    conditioning: str = "unknown"
    converged: bool = True
    iterations: int = 0
    n_triggers: int = 0
    trigger_residual_rms_s: float = float("nan")
    angle_offset_ref_s: float = float("nan")
    angle_offset_ref_sigma_s: float = float("nan")
    clock_offset_sigma_s: float = float("nan")
    clock_offset_ref_sigma_s: float = float("nan")
    transmission_lag_s: float = 0.0
    transmission_lag_sigma_s: float = 0.0
    transmission_lag_source: str = "trigger"
    transmission_lag_bound_s: tuple = (float("nan"), float("nan"))
    clock_drift_sigma_ppm: float = float("nan")
    lag_drift_sigma_ppm: float = 0.0
    notes: tuple = ()
    used: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def clock(self) -> ClockModel:
        """The fitted camera → drive clock model."""
        return ClockModel(self.offset_s, self.drift_ppm)

    @property
    def lag_limited(self) -> bool:
        """Whether the offset is known only as well as an unmeasured transmission lag allows.

        True when the lag's σ is the instrument class's bound rather than a
        measurement (angle method, no ``lag_s`` given): the offset may then be off
        by anything in ``transmission_lag_bound_s``.
        """
        return self.method == "angle" and self.transmission_lag_source == "instrument class"

    def lag_warning(self, names: Mapping[str, str] = LAG_FIX_NAMES) -> str:
        """The sentence a summary line carries when the offset cannot be trusted beyond the lag's bound ("" otherwise).

        The facts (the bound, the σ) and the fix; ``names`` says how the fix
        names what to change (``method``, ``lag_s``): the library's parameters
        by default, the front door passes its flags.
        """
        if not self.lag_limited:
            return ""
        hi = self.transmission_lag_bound_s[1]
        lo = self.transmission_lag_bound_s[0]
        return (f"offset includes the transmission lag (anything in {lo * 1e3:.3g}…{hi * 1e3:.3g} ms for the instrument class), "
                f"which the angles cannot tell from the clock: sigma {self.offset_sigma_s * 1e3:.3g} ms. "
                f"Fix: record the camera trigger (drive.csv trigger column: {names['method']}, to the drive tick), "
                f"or pass {names['lag_s']} with the lag measured on a triggered run (apparent_transmission_lag_s)")

    def to_json(self, names: Mapping[str, str] = LAG_FIX_NAMES) -> dict:
        """The sync.json document (docs/sync.md; the ``used`` mask is left out); the front door adds the recording's fields.

        ``names``: how ``lag_warning`` names what to change (see :meth:`lag_warning`).
        """
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "used"}
        d["direction_offsets_deg"] = {"up": float(self.direction_offsets_deg[0]), "down": float(self.direction_offsets_deg[1])}
        d["transmission_lag_bound_s"] = [float(v) for v in self.transmission_lag_bound_s]
        d["offset_composition"] = (
            "clock offset minus the jaw's transmission lag behind the motor, plus transmission_lag_s added back; "
            "offset_ref_sigma_s = sqrt(clock_offset_ref_sigma_s^2 + transmission_lag_sigma_s^2), offset_sigma_s also adds "
            "t_ref_cam_s * lag_drift_sigma_ppm (a lag that changes during the run fakes a drift)" if self.method == "angle"
            else "clock offset alone (trigger edges): no transmission lag in it")
        d["lag_limited"] = self.lag_limited
        d["lag_warning"] = self.lag_warning(names) or None
        d["notes"] = list(self.notes)
        if self.method == "trigger" and math.isfinite(self.angle_offset_ref_s):
            # jaw behind motor: the angles see the drive clock early by the lag
            d["apparent_transmission_lag_s"] = float(self.offset_ref_s - self.angle_offset_ref_s)
        return {"format": SYNC_FORMAT, "model": MODEL, **d}


# ------------------------------------------------------------------ what the offset's sigma is made of
#: the error a sync without a trigger is asked to reach (issue #23: the seed instrument, |error| ≤ 100 µs)
OFFSET_TARGET_S = 100e-6
#: the stated σ assures an error bound only at this many σ (≈ 95 % for a normal error; the same 2σ the
#: project's coverage check |error| ≤ 2σ + 20 µs uses): a sync stands behind ``target`` only when 2σ ≤ target
OFFSET_COVERAGE_FACTOR = 2.0

#: the parts of ``offset_sigma_s``: what each is, and what lifts it (keys of LAG_FIX_NAMES / the front door's flags)
OFFSET_SIGMA_PARTS = MappingProxyType({
    "fit": ("the clock fit's own noise (the angles' noise and timing jitter over the motion)", ("method",)),
    "trigger_fit": ("the trigger edges' own timing (the drive tick and the frames' jitter, over the run's span)", ()),
    "lag_change": ("the allowance for a lag that changes during the run (it fakes a drift, which moves the offset at camera "
                   "time 0)", ("method",)),
    "instrument_class_lag": ("the instrument class's bound on the unmeasured transmission lag", ("method", "lag_s")),
    "given_lag": ("the given transmission lag's own sigma", ("method", "lag_sigma")),
    "lag_model": ("the torque lag's model allowance (part of the drum's torque loads pulleys before the jaw, "
                  "and a lag that is no cable stretch)", ("method", "lag_s")),
    "compliance": ("the cable compliance's uncertainty", ("method", "lag_s", "compliance")),
    "lag_fit": ("the noise of the fit against the stretch-corrected motor (the torque's noise)", ("method", "lag_s")),
})


@dataclass(frozen=True)
class OffsetSigmaBudget:
    """What a sync's stated ``offset_sigma_s`` is made of, and whether it assures ``target_error_s``.

    ``parts_s``: (name, σ in seconds) pairs of :data:`OFFSET_SIGMA_PARTS`,
    independent, so ``sigma_s² = Σ part²``. ``dominant`` is the largest part;
    ``fixes`` what lifts it (``"method"``: the camera trigger; ``"lag_s"``: a
    lag measured on a triggered calibration run; ``"lag_sigma"``: that lag
    measured more precisely; ``"compliance"``: a better compliance; none for
    the trigger's own timing). The sync assures ``target_error_s`` only when
    ``coverage_factor × sigma_s ≤ target_error_s``.

    >>> b = OffsetSigmaBudget((("fit", 30e-6), ("lag_model", 140e-6)), 100e-6)
    >>> b.dominant, b.fixes, b.assures_target, round(b.sigma_s * 1e6, 1)
    ('lag_model', ('method', 'lag_s'), False, 143.2)
    """

    parts_s: tuple
    target_error_s: float = OFFSET_TARGET_S
    coverage_factor: float = OFFSET_COVERAGE_FACTOR

    def __post_init__(self):
        unknown = [k for k, _ in self.parts_s if k not in OFFSET_SIGMA_PARTS]
        if unknown or not self.parts_s:
            raise ValueError(f"parts_s needs names among {sorted(OFFSET_SIGMA_PARTS)}, not {unknown or 'none'}")

    @property
    def sigma_s(self) -> float:
        return float(math.sqrt(sum(float(v) ** 2 for _, v in self.parts_s)))

    @property
    def dominant(self) -> str:
        return max(self.parts_s, key=lambda kv: kv[1])[0]

    @property
    def dominant_share(self) -> float:
        """The dominant part's share of the variance (0–1)."""
        s2 = self.sigma_s ** 2
        return float(dict(self.parts_s)[self.dominant] ** 2 / s2) if s2 > 0 else 1.0

    @property
    def fixes(self) -> tuple:
        return OFFSET_SIGMA_PARTS[self.dominant][1]

    @property
    def assures_target(self) -> bool:
        return bool(self.coverage_factor * self.sigma_s <= self.target_error_s)

    def to_json(self) -> dict:
        return {"parts_s": {k: float(v) for k, v in self.parts_s}, "sigma_s": self.sigma_s, "target_error_s": float(self.target_error_s),
                "coverage_factor": float(self.coverage_factor), "assures_target": self.assures_target,
                "dominant": self.dominant, "dominant_description": OFFSET_SIGMA_PARTS[self.dominant][0],
                "dominant_share_of_variance": self.dominant_share, "fixes": list(self.fixes)}


def offset_sigma_budget(result: SyncResult, lag_parts_s=None, *, target_error_s: float = OFFSET_TARGET_S,
                        coverage_factor: float = OFFSET_COVERAGE_FACTOR) -> OffsetSigmaBudget:
    """Split a sync's ``offset_sigma_s`` into its parts (:class:`OffsetSigmaBudget`).

    The parts are those :func:`estimate_clock_sync` adds in quadrature: the
    clock fit's own σ (``clock_offset_sigma_s``), the transmission lag's σ
    (named by ``transmission_lag_source``) and the lag change's
    ``t_ref_cam_s × lag_drift_sigma_ppm``. ``lag_parts_s`` replaces the lag's
    σ by its own parts when they are known (a mapping with the names
    ``lag_model``, ``compliance``, ``lag_fit``: :meth:`TorqueLag.sigma_parts
    <jawgauge.calibration.lag.TorqueLag.sigma_parts>`); they must add up to it.
    """
    parts = [("fit" if result.method == "angle" else "trigger_fit", float(result.clock_offset_sigma_s))]
    if result.method == "angle":
        if lag_parts_s is not None:
            lp = [(k, float(v)) for k, v in dict(lag_parts_s).items()]
            total = math.sqrt(sum(v * v for _, v in lp))
            if not math.isclose(total, result.transmission_lag_sigma_s, rel_tol=1e-6, abs_tol=1e-12):
                raise ValueError(f"lag_parts_s add up to {total!r} s, not the result's transmission_lag_sigma_s {result.transmission_lag_sigma_s!r}")
            parts += lp
        else:
            name = "instrument_class_lag" if result.transmission_lag_source == "instrument class" else "given_lag"
            parts.append((name, float(result.transmission_lag_sigma_s)))
        parts.append(("lag_change", float(abs(result.t_ref_cam_s) * result.lag_drift_sigma_ppm * 1e-6)))
    return OffsetSigmaBudget(tuple(parts), float(target_error_s), float(coverage_factor))


# ------------------------------------------------------------------ drive-side helpers
def reversal_travel(motor_angle_deg, threshold_deg: float = 0.05):
    """Direction of motion and travel since the last turning point, per sample.

    A reversal is declared once the angle has come back ``threshold_deg`` from
    its running extreme; the turning point is that extreme, and the samples
    after it are labelled with the new direction retroactively.

    Parameters
    ----------
    motor_angle_deg : (M,) array
    threshold_deg : float

    Returns
    -------
    direction : (M,) int8 array
        +1 moving up, −1 moving down (a turning point starts the new stroke),
        0 before the first movement.
    travel_deg : (M,) float array
        ``|angle − angle at the last turning point|`` (0 where direction is 0).

    Examples
    --------
    >>> d, tr = reversal_travel(np.array([0, 1, 2, 3, 2, 1, 2.0]), threshold_deg=0.5)
    >>> d.tolist(), tr.tolist()
    ([1, 1, 1, -1, -1, 1, 1], [0.0, 1.0, 2.0, 0.0, 1.0, 0.0, 1.0])
    """
    m = np.asarray(motor_angle_deg, dtype=np.float64)
    n = m.size
    direction = np.zeros(n, np.int8)
    travel = np.zeros(n)
    idx, _, dirs = turning_points(m, threshold_deg)
    if not idx.size:
        return direction, travel
    dirs = dirs.astype(np.int8)
    seg = np.searchsorted(idx, np.arange(n), side="right") - 1  # last turning point at or before k
    moving = seg >= 0
    direction[moving] = dirs[seg[moving]]
    travel[moving] = np.abs(m[moving] - m[idx[seg[moving]]])
    return direction, travel


def _encoder_noise_deg(m: np.ndarray) -> float:
    """Robust noise of a densely sampled angle from its second differences."""
    if m.size < 5:
        return 0.0
    return difference_noise_sigma(m, order=2)



# ------------------------------------------------------------------ coarse search
def coarse_offset_xcorr(t_cam_s, theta_deg, drive_t_s, motor_angle_deg, *, rate_hz: float = 200.0,
                        offset_range_s=None, min_overlap: float = 0.5, max_gap_s: float | None = None):
    """Whole-grid-step offset by masked normalised cross-correlation (zero drift).

    Both signals are put on a uniform grid at ``rate_hz``; grid points farther
    than ``max_gap_s`` from a camera sample (dropped frames, bad frames) are
    masked out, and the correlation is normalised over the overlap at each lag
    (Padfield's masked NCC, by FFT), so gaps and partial overlap do not bias it.

    The score is |NCC| × overlap fraction: a periodic motion matches equally
    well whole periods off, and the overlap breaks that tie in favour of the
    lag that keeps the camera inside the drive log. Give ``offset_range_s``
    when the camera ran outside the log and the motion is periodic.

    Returns
    -------
    offset_s : float
        ``t_drive − t_cam`` at the best lag (parabolic peak refinement).
    ncc : float
        The normalised correlation there (negative if θ and motor have
        opposite signs).

    Examples
    --------
    >>> td = np.arange(0, 20, 1e-3); m = np.sin(2 * np.pi * 0.5 * td) + 0.3 * np.sin(2 * np.pi * 1.3 * td)
    >>> tc = np.arange(0, 15, 0.05); th = np.interp(tc + 2.5, td, m)
    >>> round(coarse_offset_xcorr(tc, th, td, m)[0], 2)
    2.5
    """
    tc = np.asarray(t_cam_s, float)
    th = np.asarray(theta_deg, float)
    td = np.asarray(drive_t_s, float)
    m = np.asarray(motor_angle_deg, float)
    if tc.size < 3:
        raise ValueError("need at least 3 camera samples")
    dt = 1.0 / rate_hz
    if max_gap_s is None:
        max_gap_s = 1.5 * float(np.median(np.diff(tc)))
    c0 = tc[0]
    ncam = int(math.floor((tc[-1] - c0) / dt)) + 1
    tg = c0 + dt * np.arange(ncam)
    x = np.interp(tg, tc, th)
    # distance from each grid point to the nearest camera sample
    j = np.clip(np.searchsorted(tc, tg), 1, tc.size - 1)
    near = np.minimum(np.abs(tg - tc[j - 1]), np.abs(tc[j] - tg))
    mx = (near <= max_gap_s).astype(float)
    d0 = td[0]
    ndr = int(math.floor((td[-1] - d0) / dt)) + 1
    y = np.interp(d0 + dt * np.arange(ndr), td, m)
    my = np.ones(ndr)
    xm = (x - np.average(x, weights=mx)) * mx
    ym = y - y.mean()

    def corr(g, f):  # sum_k f[k] g[k + L] for L = -(len(f)-1) .. len(g)-1
        return signal.fftconvolve(g, f[::-1], mode="full")

    n = corr(my, mx)
    sxy = corr(ym, xm)
    sx = corr(my, xm)
    sy = corr(ym, mx)
    sxx = corr(my, xm * xm)
    syy = corr(ym * ym, mx)
    lags = np.arange(-(ncam - 1), ndr)
    offsets = d0 - c0 + lags * dt
    with np.errstate(invalid="ignore", divide="ignore"):
        nn = np.maximum(n, 1e-9)
        cov = sxy - sx * sy / nn
        vx = sxx - sx * sx / nn
        vy = syy - sy * sy / nn
        ncc = cov / np.sqrt(np.maximum(vx * vy, 1e-300))
    valid = n >= min_overlap * mx.sum() - 0.5
    valid &= (vx > 0) & (vy > 0)
    if offset_range_s is not None:
        valid &= (offsets >= offset_range_s[0]) & (offsets <= offset_range_s[1])
    if not valid.any():
        raise ValueError("no offset gives enough overlap between the camera and drive time ranges")
    # A periodic motion correlates as well one period off; weighting by the overlap
    # prefers the lag that keeps the most frames inside the drive log (aliases lose
    # frames at the ends), which is right whenever the camera ran within the log.
    score = np.where(valid, np.abs(ncc) * n / mx.sum(), -np.inf)
    k = int(np.argmax(score))
    frac = 0.0
    if 0 < k < len(score) - 1 and np.isfinite(score[k - 1]) and np.isfinite(score[k + 1]):
        a, b, c = score[k - 1], score[k], score[k + 1]
        den = a - 2 * b + c
        if den < 0:
            frac = float(np.clip(0.5 * (a - c) / den, -0.5, 0.5))
    return float(offsets[k] + frac * dt), float(ncc[k])


# ------------------------------------------------------------------ angle fit
@dataclass
class _Drive:
    t: np.ndarray
    m: np.ndarray
    spline: CubicSpline
    dspline: CubicSpline
    direction: np.ndarray
    travel: np.ndarray
    threshold_deg: float

    @classmethod
    def build(cls, t, m, threshold_deg):
        noise = _encoder_noise_deg(m)
        thr = max(threshold_deg, 5 * noise)
        sp = CubicSpline(t, m)
        d, tr = reversal_travel(m, thr)
        return cls(t, m, sp, sp.derivative(), d, tr, thr)

    def at(self, tau):
        m = self.spline(tau)
        v = self.dspline(tau)
        k = np.clip(np.searchsorted(self.t, tau), 0, self.t.size - 1)
        # nearest drive sample's direction; travel linearly interpolated
        km = np.clip(k - 1, 0, self.t.size - 1)
        pick = np.where(np.abs(self.t[km] - tau) < np.abs(self.t[k] - tau), km, k)
        direction = self.direction[pick]
        travel = np.interp(tau, self.t, self.travel)
        return m, v, direction, travel


def _tukey_weights(r, c):
    """Tukey's biweight ``(1 − (r/c)²)²`` inside ``|r| < c``, 0 outside."""
    u = r / c
    w = (1 - u * u) ** 2
    w[np.abs(u) >= 1] = 0.0
    return w


def _gain_and_offsets(th, m, direction, mask, weights, g_fixed: float, fit_gain: bool):
    """Weighted least squares of ``θ ≈ g·m + c±`` over ``mask`` at fixed timing.

    Returns ``(g, c, present)``: the gain (``g_fixed`` unless ``fit_gain``),
    the up/down offsets ``c = [c_up, c_down]`` and which of the two directions
    had samples (an absent one keeps c = 0).
    """
    cols = [(direction == 1).astype(float), (direction == -1).astype(float)]
    if fit_gain:
        cols = [m] + cols
    X = np.stack(cols, axis=1)[mask]
    y = (th if fit_gain else th - g_fixed * m)[mask]
    sw = np.sqrt(weights[mask])
    present = np.abs(X).sum(axis=0) > 0
    sol = np.zeros(X.shape[1])
    sol[present] = np.linalg.lstsq(X[:, present] * sw[:, None], y * sw, rcond=None)[0]
    if fit_gain:
        return sol[0], sol[1:], present[1:]
    return g_fixed, sol, present


def _exclusion_travel_deg(play_deg: float, cfg: SyncConfig, threshold_deg: float) -> float:
    """Motor travel after a reversal before the transmission counts as engaged (see SyncConfig)."""
    return cfg.exclusion_factor * max(play_deg, 0.0) + cfg.exclusion_margin_deg + threshold_deg


def _angle_jacobian(g, m, v, direction, tc, t_ref, fit_gain: bool):
    """Columns of the derivative of ``θ ≈ g·m(τ) + c±`` w.r.t. [o_ref, drift_ppm, (g,) c_up, c_down]."""
    cols = [g * v, g * v * (tc - t_ref) * 1e-6]
    if fit_gain:
        cols.append(m)
    cols += [(direction == 1).astype(float), (direction == -1).astype(float)]
    return np.stack(cols, axis=1)


def _biweights(z, engaged, tukey_c: float):
    """Tukey weights of the engaged standardised residuals ``z`` (0 elsewhere) and their robust scale."""
    s = mad_sigma(z[engaged])
    if not np.isfinite(s) or s <= 0:
        s = float(np.sqrt(np.mean(z[engaged] ** 2))) or 1.0
    w_tukey = np.zeros_like(z)
    w_tukey[engaged] = _tukey_weights(z[engaged], tukey_c * s)
    return w_tukey, s


def _gauss_newton_step(A, r_w):
    """Least-squares step for the weighted Jacobian ``A`` and residual ``r_w``, and the 1-σ of its two timing terms.

    Columns are scaled to unit norm first (offset, drift and the angle terms
    differ by orders of magnitude); the σ are in units of the residual scale.
    """
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    An = A / scale
    step, *_ = np.linalg.lstsq(An, r_w, rcond=None)
    step = step / scale
    try:
        sig_step = np.sqrt(np.abs(np.diag(np.linalg.inv(An.T @ An))))[:2] / scale[:2]
    except np.linalg.LinAlgError:
        sig_step = np.zeros(2)
    return step, sig_step


def _jitter_noise_model(base_var, r, gv, inliers):
    """Fit ``r² ≈ a·σ² + b·(g·v)²`` over the inliers: vision noise scale ``a`` and timestamp jitter² ``b`` (s²).

    Non-negative least squares on r²/σ²; when both come out zero the plain
    ``a = 1, b = 0`` is kept.
    """
    Xn = np.stack([base_var[inliers], gv[inliers] ** 2], axis=1)
    coef, _ = optimize.nnls(Xn / base_var[inliers, None], r[inliers] ** 2 / base_var[inliers])
    if coef[0] <= 0 and coef[1] <= 0:
        coef = np.array([1.0, 0.0])
    return float(coef[0]), float(coef[1])


def _sandwich_covariance(z_engaged, A, tukey_c: float):
    """Covariance of the M-estimate, its condition number and the variance scale.

    Huber's sandwich: cov = s²·K·(AᵀA)⁻¹ with
    K = [Σψ(u)²/(n−p)] / [Σψ'(u)/n]², u = z/(c·s), over every engaged sample;
    ``A`` is the Jacobian of the engaged samples divided by their σ.
    """
    ze = z_engaged
    s_rob = mad_sigma(ze)
    u = ze / (tukey_c * s_rob)
    inside_c = np.abs(u) < 1
    psi = np.where(inside_c, ze / s_rob * (1 - u * u) ** 2, 0.0)
    dpsi = np.where(inside_c, (1 - u * u) * (1 - 5 * u * u), 0.0)
    ne = ze.size
    K = (np.sum(psi ** 2) / max(ne - A.shape[1], 1)) / (np.sum(dpsi) / ne) ** 2
    s2 = float(s_rob ** 2 * K)
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    An = A / scale
    sv = np.linalg.svd(An, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    with np.errstate(invalid="ignore"):
        cov_n = np.linalg.pinv(An.T @ An)
    return cov_n / np.outer(scale, scale) * s2, cond, s2


def _fit_angle(tc, th, sig, drive: _Drive, t_ref, o_ref0, drift0_ppm, cfg: SyncConfig, sign0: float):
    """IRLS Gauss–Newton on [o_ref, drift_ppm, g, c_up, c_down].

    Stage 0 weighs with the given σ; once the timing steps are small, stage 1
    fits the jitter noise model and iterates again with it. The exclusion
    travel follows the fitted play for the first half of ``max_iter``, then is
    frozen so that the sample set cannot oscillate.
    """
    lo_t, hi_t = drive.t[0], drive.t[-1]

    def drive_at(o_ref, dppm):
        tau = t_ref + o_ref + (tc - t_ref) * (1 + dppm * 1e-6)
        return ((tau >= lo_t) & (tau <= hi_t), *drive.at(tau))

    o_ref, dppm = o_ref0, drift0_ppm
    base_var = sig * sig
    var = base_var.copy()
    excl = np.inf  # start: set from a first linear fit
    noise_b = 0.0
    converged = False
    it = 0
    stage = 0  # 0: robust fit with fixed σ; 1: with the jitter noise model

    # initial linear fit: all inside samples with a direction, equal weights
    inside, m, v, direction, travel = drive_at(o_ref, dppm)
    mask = inside & (direction != 0)
    if mask.sum() < 10:
        raise ValueError("fewer than 10 frames fall inside the drive log while the motor moves")
    g, c, present = _gain_and_offsets(th, m, direction, mask, 1.0 / var, sign0, cfg.fit_gain)
    for it in range(1, cfg.max_iter + 1):
        inside, m, v, direction, travel = drive_at(o_ref, dppm)
        if it <= cfg.max_iter // 2:
            excl = _exclusion_travel_deg((c[1] - c[0]) / g if (present.all() and g != 0) else 0.0, cfg, drive.threshold_deg)
        engaged = inside & (direction != 0) & (travel > excl)
        if engaged.sum() < 10:
            raise ValueError(
                f"fewer than 10 frames where the transmission moves normally (motor travel > {excl:.3g} deg after a reversal)"
            )
        r = th - g * m - np.where(direction == 1, c[0], c[1])
        w_tukey, s = _biweights(r / np.sqrt(var), engaged, cfg.tukey_c)
        w = w_tukey / var
        J = _angle_jacobian(g, m, v, direction, tc, t_ref, cfg.fit_gain)
        keep = np.ones(J.shape[1], bool)
        keep[-2:] = present & (np.abs(J[engaged, -2:]).sum(axis=0) > 0)
        sw = np.sqrt(w[engaged])
        step, sig_step = _gauss_newton_step(J[:, keep][engaged] * sw[:, None], r[engaged] * sw)
        sig_step = sig_step * s
        # damp absurd timing steps (outside the linear range of the motion)
        step[0] = float(np.clip(step[0], -0.05, 0.05))
        o_ref += step[0]
        dppm += step[1]
        j = 2
        if cfg.fit_gain:
            g += step[j]
            j += 1
        cc = c.copy()
        cc[keep[-2:]] += step[j:]
        c = cc
        # converged when the timing steps are tiny in absolute terms or against their
        # own 1-σ (noisy real data never settle to 1 ns: weights and exclusions flicker)
        small = (abs(step[0]) < max(1e-9, 1e-3 * sig_step[0])) and (abs(step[1]) < max(1e-4, 1e-3 * sig_step[1]))
        if small:
            if stage == 0 and cfg.model_jitter:
                noise_a, noise_b = _jitter_noise_model(base_var, r, g * v, engaged & (w_tukey > 0))
                var = np.maximum(noise_a * base_var + noise_b * (g * v) ** 2, 1e-12 * base_var.max())
                stage = 1
                continue
            converged = True
            break
    # final quantities at the solution
    inside, m, v, direction, travel = drive_at(o_ref, dppm)
    r = th - g * m - np.where(direction == 1, c[0], c[1])
    z = r / np.sqrt(var)
    used = engaged & (w_tukey > 0)
    A = _angle_jacobian(g, m, v, direction, tc, t_ref, cfg.fit_gain)[:, keep][engaged] / np.sqrt(var[engaged])[:, None]
    cov, cond, s2 = _sandwich_covariance(z[engaged], A, cfg.tukey_c)
    jitter = math.sqrt(noise_b) if stage == 1 else float("nan")
    return dict(
        o_ref=o_ref, drift_ppm=dppm, g=g, c=c, cov=cov, cond=cond, used=used, excl=excl,
        play=(c[1] - c[0]) / g if g else float("nan"), resid_rms=float(np.sqrt(np.mean(r[used] ** 2))),
        converged=converged, iterations=it, jitter=jitter, scale2=s2,
    )


def _conditioning(cond: float, corr: float) -> str:
    if not math.isfinite(cond) or cond > 1e8:
        return "degenerate"
    if cond > 1e4 or abs(corr) > 0.999:
        return "weak"
    return "good"


# ------------------------------------------------------------------ trigger fit
def _trigger_edges(drive_t, trigger, reference, half_exposure_s):
    """Intervals (lo, hi] holding each frame's exposure midpoint on the drive clock.

    A rising edge seen first at drive sample k happened in (t[k−1], t[k]];
    ``rise``: midpoint = rise + exposure/2; ``centre``: midpoint of the pulse
    (rise and fall intervals averaged).
    """
    trig = np.asarray(trigger).astype(np.int64)
    if not np.isin(trig, (0, 1)).all():
        raise ValueError("trigger must hold only 0 and 1")
    rises = np.flatnonzero((trig[1:] == 1) & (trig[:-1] == 0)) + 1
    lo, hi = drive_t[rises - 1], drive_t[rises]
    if reference == "centre":
        falls = np.flatnonzero((trig[1:] == 0) & (trig[:-1] == 1)) + 1
        j = np.searchsorted(falls, rises)
        ok = j < falls.size  # a pulse still high at the end of the log is dropped
        fl, fh = drive_t[falls[j[ok]] - 1], drive_t[falls[j[ok]]]
        return 0.5 * (lo[ok] + fl), 0.5 * (hi[ok] + fh)
    return lo + half_exposure_s, hi + half_exposure_s


def _fit_trigger(tc, frame, edge_lo, edge_hi, tick_s, min_overlap, offset_hint_s=None, slope_prior=None,
                 lag_window_s=(-np.inf, np.inf), *, tukey_c):
    """Match frames to edges, then fit the clock line to the edge intervals.

    Two ways a camera can lose frames: the frame was triggered but lost in
    transfer (its edge is in drive.csv: edge index = frame number + shift), or
    it was never triggered (no edge: edge index = row + shift). Both are tried;
    with drops only the right one fits. A regular frame rate makes every shift
    fit equally well (the offset is then known only modulo the frame period),
    so the shift is chosen by ``offset_hint_s`` (t_drive − t_cam from the
    angles, at the mean frame time) when given, else by assuming that the
    first edge in the drive log belongs to frame 0 (or to the first row).
    With the hint, ``lag_window_s`` is where the transmission lag may lie
    (the clock = hint + lag): the first-edge match is kept when it falls
    inside, else the shift nearest the hint.
    """
    f_num = np.asarray(frame, np.int64) - int(frame[0])
    edge_t = 0.5 * (edge_lo + edge_hi)
    ne, nf = edge_t.size, f_num.size
    if ne < 3:
        raise ValueError(f"only {ne} trigger edges in drive.csv")
    need = max(3, int(math.ceil(min_overlap * min(nf, ne))))
    t_mid = float(np.mean(tc))
    modes = {"frame numbers": (f_num, int(frame[0]))}
    if f_num[-1] != nf - 1:  # gaps: the dropped frames may not have fired at all
        modes["rows"] = (np.arange(nf), 0)
    cands = []
    for mode, (f, _) in modes.items():
        for shift in range(-int(f[-1]), ne):
            j = f + shift
            valid = (j >= 0) & (j < ne)
            if valid.sum() < need:
                continue
            x = tc[valid]
            y = edge_t[j[valid]]
            A = np.stack([np.ones_like(x), x], axis=1)
            sol, *_ = np.linalg.lstsq(A, y, rcond=None)
            rms = float(np.sqrt(np.mean((y - A @ sol) ** 2)))
            cands.append((mode, shift, rms, float(sol[0] + (sol[1] - 1.0) * t_mid)))
    if not cands:
        raise ValueError("no alignment of frame numbers and trigger edges overlaps enough")
    rms_min = min(c[2] for c in cands)
    good = [c for c in cands if c[2] <= 1.5 * rms_min + tick_s]
    how = "unique"
    if len(good) == 1:
        mode, shift = good[0][:2]
    elif offset_hint_s is not None:
        # the angles see the clock early by the transmission lag: the clock lies in
        # [hint + lag_lo, hint + lag_hi]. Inside that window the first edge belonging
        # to the first frame is taken when it is a candidate (the usual log), else
        # the shift nearest the hint (a lag beyond half a period then picks wrong)
        lo, hi = lag_window_s
        inside = [c for c in good if offset_hint_s + lo <= c[3] <= offset_hint_s + hi]
        first = [c for c in inside if c[1] == modes[c[0]][1]]
        mode, shift = (first or [min(inside or good, key=lambda c: abs(c[3] - offset_hint_s))])[0][:2]
        how = "angles and first edge = first frame" if first else "angles"
    else:
        default = [c for c in good if c[1] == modes[c[0]][1]]
        if not default:
            raise ValueError("the frame period makes the edge-to-frame match ambiguous and the first edge does not "
                             "belong to the first frame; provide measured angles to resolve it")
        mode, shift = default[0][:2]
        how = "first edge = first frame"
    f = modes[mode][0]
    j = f + shift
    valid = (j >= 0) & (j < ne)
    x = tc[valid]
    lo = edge_lo[j[valid]]
    hi = edge_hi[j[valid]]
    t_ref = float(x.mean())
    fit = _interval_line(x - t_ref, lo, hi, tick_s, slope_prior, tukey_c=tukey_c)
    used = np.zeros(nf, bool)
    used[np.flatnonzero(valid)[fit["inlier"]]] = True
    return dict(t_ref=t_ref, intercept=fit["a"], slope=fit["b"], cov=fit["cov"], used=used, n=int(fit["inlier"].sum()),
                resid_rms=fit["resid_rms"], sigma_s=fit["s"], shift=shift, n_edges=ne, match=how, n_ambiguous=len(good),
                slope_from_angles=fit["slope_from_prior"], index_mode=mode)


def _feasible_box(x, lo, hi, b_bounds=(None, None)):
    """Ranges of a and b over the lines a + b·x with lo ≤ a + b·x ≤ hi everywhere (None if empty)."""
    A_ub = np.concatenate([np.stack([np.ones_like(x), x], 1), -np.stack([np.ones_like(x), x], 1)])
    b_ub = np.concatenate([hi, -lo])
    out = []
    for k in range(2):
        ends = []
        for sign in (1.0, -1.0):
            c = np.zeros(2)
            c[k] = sign
            r = optimize.linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=[(None, None), tuple(b_bounds)], method="highs")
            if r.status != 0:
                return None
            ends.append(r.x[k])
        out.append((min(ends), max(ends)))
    return out


def _log_interval_prob(mu, lo, hi, s):
    """log P(lo < N(mu, s) <= hi), accurate in both tails."""
    from scipy.special import log_ndtr

    zl, zh = (lo - mu) / s, (hi - mu) / s
    below = zl > 0  # mu below the interval: use the upper tail form
    a = np.where(below, -zl, zh)
    b = np.where(below, -zh, zl)
    la, lb = log_ndtr(a), log_ndtr(b)
    return la + np.log1p(-np.exp(np.minimum(lb - la, -1e-300)))


def _interval_line(xc, lo, hi, tick_s, slope_prior=None, *, tukey_c):
    """Interval regression: edge time a + b·xc + N(0, s) lies in (lo, hi] (one drive tick).

    Quantised edges of a slowly walking phase make least squares biased in the
    slope (the rounding error is a sawtooth, not noise); the likelihood of the
    intervals uses where the staircase steps, which pins the line to a fraction
    of a tick. s absorbs timestamp jitter; it is floored at 2 % of a tick so the
    likelihood stays smooth. Returns a, b, s, their covariance (a, b) from the
    numerical Hessian, inliers and the RMS of the residual to the interval centres.
    """
    mid = 0.5 * (lo + hi)
    A = np.stack([np.ones_like(xc), xc], axis=1)
    sol, *_ = np.linalg.lstsq(A, mid, rcond=None)
    # a Tukey pass first to drop spurious or missed edges
    w = np.ones(xc.size)
    for _ in range(5):
        sw = np.sqrt(w)
        sol, *_ = np.linalg.lstsq(A * sw[:, None], mid * sw, rcond=None)
        res = mid - A @ sol
        sc = max(mad_sigma(res[w > 0]), tick_s / math.sqrt(12))
        w = _tukey_weights(res, tukey_c * sc)
    inl = w > 0
    x, l, h = xc[inl], lo[inl], hi[inl]
    a0, b0 = float(sol[0]), float(sol[1])
    s_floor = 0.02 * tick_s
    span = max(float(np.ptp(x)), tick_s)
    # parameters scaled to order one: da in ticks, db in ticks per span, log(s/tick)
    def unpack(p):
        return a0 + p[0] * tick_s, b0 + p[1] * tick_s / span, s_floor + tick_s * math.exp(p[2])

    def nll(p):
        a, b, s = unpack(p)
        return -float(np.sum(_log_interval_prob(a + b * x, l, h, s)))

    # continuation: the likelihood is flat inside the feasible band for small s,
    # so shrink s from a third of a tick and carry the line along
    ab = np.zeros(2)
    for s_rel in (0.3, 0.1, 0.03):
        ls = math.log(max(s_rel - s_floor / tick_s, 1e-6))
        r = optimize.minimize(lambda q: nll(np.array([q[0], q[1], ls])), ab, method="BFGS")
        ab = r.x
    p0 = np.array([ab[0], ab[1], math.log(0.1)])
    simplex = np.array([p0, p0 + [0.2, 0, 0], p0 + [0, 0.2, 0], p0 + [0, 0, 0.5]])
    best = optimize.minimize(nll, p0, method="Nelder-Mead",
                             options={"initial_simplex": simplex, "xatol": 1e-6, "fatol": 1e-9, "maxiter": 4000})
    p = best.x
    a, b, s = unpack(p)
    # covariance of (a, b) from the numerical Hessian in the scaled parameters
    H = np.zeros((3, 3))
    eps = np.array([1e-3, 1e-3, 1e-3])
    for i in range(3):
        for k in range(i, 3):
            ei, ek = np.eye(3)[i] * eps[i], np.eye(3)[k] * eps[k]
            H[i, k] = H[k, i] = (nll(p + ei + ek) - nll(p + ei - ek) - nll(p - ei + ek) + nll(p - ei - ek)) / (4 * eps[i] * eps[k])
    try:
        cov_p = np.linalg.inv(H)
        if np.any(np.diag(cov_p)[:2] <= 0):
            raise np.linalg.LinAlgError
    except np.linalg.LinAlgError:
        # flat likelihood (no phase walk at all): fall back to the quantisation bound
        cov_p = np.diag([1 / 12, 1.0, 1.0])
    Jt = np.diag([tick_s, tick_s / span])
    cov = Jt @ cov_p[:2, :2] @ Jt
    # The likelihood is flat inside the band of lines that pass through every
    # interval, so the Hessian understates the spread when jitter is small: take
    # the band's extent (intervals widened by 3 s) as a uniform spread and use
    # the band's centre unless jitter dominates.
    from_prior = False
    if slope_prior is not None:
        # slope known independently (the angles' drift): the band of lines through every
        # interval with the slope within 2 σ of it; its extent is the uncertainty
        b_bounds = (slope_prior[0] - 2 * slope_prior[1], slope_prior[0] + 2 * slope_prior[1])
        box = _feasible_box(x, l - 3 * s, h + 3 * s, b_bounds)
        if box is not None:
            (a_lo, a_hi), (b_lo, b_hi) = box
            a, b = 0.5 * (a_lo + a_hi), 0.5 * (b_lo + b_hi)
            var_b = min((b_hi - b_lo) ** 2 / 12, slope_prior[1] ** 2)
            cov = np.diag([(a_hi - a_lo) ** 2 / 12, var_b])
            from_prior = True
    if not from_prior and s < 0.25 * tick_s:
        box = _feasible_box(x, l - 3 * s, h + 3 * s)
        if box is not None:
            (a_lo, a_hi), (b_lo, b_hi) = box
            a, b = 0.5 * (a_lo + a_hi), 0.5 * (b_lo + b_hi)
            cov = np.diag([(a_hi - a_lo) ** 2 / 12, (b_hi - b_lo) ** 2 / 12])
    inlier = inl.copy()
    resid = mid[inl] - (a + b * x)
    return dict(a=float(a), b=float(b), s=float(s), cov=cov, inlier=inlier, slope_from_prior=from_prior, resid_rms=float(np.sqrt(np.mean(resid ** 2))))


# ------------------------------------------------------------------ public API
def _check_arrays(t_cam_s, theta_deg, ok, drive_t_s, motor_angle_deg, sigma_deg):
    tc = np.asarray(t_cam_s, dtype=np.float64)
    td = np.asarray(drive_t_s, dtype=np.float64)
    m = np.asarray(motor_angle_deg, dtype=np.float64)
    if tc.ndim != 1 or td.ndim != 1 or m.shape != td.shape:
        raise ValueError("t_cam_s must be 1-D and drive_t_s, motor_angle_deg 1-D of equal length")
    if td.size < 4 or np.any(np.diff(td) <= 0):
        raise ValueError("drive_t_s must be strictly increasing with at least 4 samples")
    if tc.size and np.any(np.diff(tc) <= 0):
        raise ValueError("t_cam_s must be strictly increasing")
    if not np.all(np.isfinite(m)):
        raise ValueError("motor_angle_deg holds non-finite values")
    th = None if theta_deg is None else np.asarray(theta_deg, dtype=np.float64)
    okm = np.ones(tc.size, bool) if ok is None else np.asarray(ok).astype(bool)
    if okm.shape != tc.shape:
        raise ValueError("ok must have the length of t_cam_s")
    sig = None if sigma_deg is None else np.asarray(sigma_deg, dtype=np.float64)
    if th is not None:
        if th.shape != tc.shape:
            raise ValueError("theta_deg must have the length of t_cam_s")
        okm = okm & np.isfinite(th)
        if sig is not None:
            if sig.shape != tc.shape:
                raise ValueError("sigma_deg must have the length of t_cam_s")
            okm = okm & np.isfinite(sig) & (sig > 0)
    return tc, th, okm, td, m, sig


def estimate_clock_sync(
    t_cam_s,
    theta_deg,
    ok,
    drive_t_s,
    motor_angle_deg,
    sigma_deg=None,
    trigger=None,
    frame=None,
    *,
    exposure_s=None,
    config: SyncConfig = SyncConfig(),
) -> SyncResult:
    """Estimate ``t_drive = t_cam·(1 + drift_ppm·1e-6) + offset_s``.

    Parameters
    ----------
    t_cam_s : (N,) array
        Frame times on the camera clock (exposure midpoints), increasing.
    theta_deg : (N,) array or None
        Measured jaw angle (any zero; NaN where not measured). May be None
        with a trigger.
    ok : (N,) bool array or None
        Frames with a trustworthy angle.
    drive_t_s, motor_angle_deg : (M,) arrays
        The drive log (jaw-equivalent motor angle).
    sigma_deg : (N,) array, optional
        1-σ of each θ; frames without one weigh the same.
    trigger : (M,) 0/1 array, optional
        Camera trigger sampled on the drive clock. Needs ``frame``.
    frame : (N,) int array, optional
        Frame numbers (gaps = dropped frames), to match trigger edges.
    exposure_s : float or (N,) array, optional
        Exposure time; with ``trigger_reference="rise"`` the frame time is
        taken as rising edge + exposure/2.
    config : SyncConfig

    Returns
    -------
    SyncResult

    Notes
    -----
    Angle method: (1) masked NCC on a 200 Hz grid for the coarse offset;
    (2) IRLS Gauss–Newton (Tukey biweight) on the residual
    θ − (g·motor(τ) + c±) with τ the predicted drive time and the motor a
    cubic spline, excluding samples within ``exclusion_factor`` × play after a
    reversal; (3) a noise model var = a·σ² + b·(g·v)² (b = jitter²) and a
    second pass with those weights; (4) covariance = s²·(JᵀWJ)⁻¹ with the
    robust residual scale s. The expected precision is
    σ_offset ≈ σ_θ / (v_rms·√N) and σ_drift ≈ √12·σ_offset / T.

    Examples
    --------
    >>> td = np.arange(0, 10, 1e-3); m = 15 * np.sin(2 * np.pi * 0.5 * td) ** 3 + 5 * td
    >>> tc = np.arange(0.2, 9.0, 0.05)
    >>> th = np.interp(tc * (1 - 20e-6) + 0.3, td, m)
    >>> r = estimate_clock_sync(tc, th, None, td, m)
    >>> round(r.offset_s, 4), round(r.drift_ppm)
    (0.3, -20)
    """
    cfg = config
    tc, th, okm, td, m, sig = _check_arrays(t_cam_s, theta_deg, ok, drive_t_s, motor_angle_deg, sigma_deg)
    method = cfg.method
    if method == "auto":
        method = "trigger" if trigger is not None else "angle"
    notes = []
    drive = _Drive.build(td, m, cfg.reversal_threshold_deg)
    angle_fit = None
    if th is not None and okm.sum() >= 10:
        angle_fit = _angle_step(tc, th, okm, sig, drive, method, cfg, notes)
    elif method == "angle":
        raise ValueError("the angle method needs at least 10 frames with a measured angle")
    if method == "angle":
        return _angle_result(angle_fit, tc, okm, cfg, notes)
    return _trigger_result(tc, th, okm, sig, drive, trigger, frame, exposure_s, angle_fit, cfg, notes)


def _angle_step(tc, th, okm, sig, drive: _Drive, method: str, cfg: SyncConfig, notes: list) -> dict | None:
    """The angle fit on the ok frames: coarse offset, local scan, Gauss–Newton.

    With the trigger method the angles only help (they resolve the trigger's
    whole-frame-period ambiguity, and their drift, immune to a constant
    transmission lag, narrows the trigger's band): a failure is a note, and
    the fit carries ``offset_hint`` (t_drive − t_cam at the mean frame time).
    """
    tca, tha = tc[okm], th[okm]
    siga = sig[okm] if sig is not None else np.ones(tca.size)
    if sig is None:
        notes.append("no per-frame sigma: frames weighted equally, sigma from the residuals")
    t_ref = float(np.mean(tca))

    def coarse_then_fit():
        o0, ncc = coarse_offset_xcorr(tca, tha, drive.t, drive.m, rate_hz=cfg.coarse_rate_hz,
                                      offset_range_s=cfg.offset_range_s, min_overlap=cfg.min_overlap)
        if method == "angle" and abs(ncc) < 0.5:
            notes.append(f"weak coarse correlation ({ncc:.2f}): the motion may be too poor to align")
        # refine the coarse offset on the real samples before Gauss–Newton
        o0 = _local_scan(tca, tha, drive, o0, 2.0 / cfg.coarse_rate_hz)
        return _fit_angle(tca, tha, siga, drive, t_ref, o0, 0.0, cfg, 1.0 if ncc >= 0 else -1.0)

    if method == "angle":
        return coarse_then_fit()
    try:
        angle_fit = coarse_then_fit()
    except ValueError as exc:
        notes.append(f"angle fit beside the trigger failed: {exc}")
        return None
    angle_fit["offset_hint"] = angle_fit["o_ref"] + (float(np.mean(tc)) - t_ref) * angle_fit["drift_ppm"] * 1e-6
    angle_fit["t_ref"] = t_ref
    return angle_fit


def _angle_result(f: dict, tc, okm, cfg: SyncConfig, notes: list) -> SyncResult:
    """The SyncResult of the angle method from its fit: offset at camera time 0, σ, conditioning, notes."""
    n_frames = int(tc.size)
    cov = f["cov"]
    var_o, var_d, cov_od = cov[0, 0], cov[1, 1], cov[0, 1]
    t_ref = float(np.mean(tc[okm]))
    sd_o = math.sqrt(max(var_o, 0.0))
    sd_d = math.sqrt(max(var_d, 0.0))
    corr = float(cov_od / (sd_o * sd_d)) if sd_o > 0 and sd_d > 0 else float("nan")
    lag = cfg.transmission_lag()
    o_ref, dppm = f["o_ref"] + lag.lag_s, f["drift_ppm"]
    if lag.known:
        notes.append(f"a known transmission lag of {lag.lag_s * 1e3:.4g} ± {lag.sigma_s * 1e3:.3g} ms was added to the offset")
    else:
        notes.append(f"transmission lag unknown: bounded by the instrument class (cable mode >= {cfg.lag_class_min_natural_hz:g} Hz, "
                     f"damping ratio <= {cfg.lag_class_max_damping_ratio:g}, apparent lead <= {cfg.lag_class_max_lead_s * 1e3:g} ms: "
                     f"{lag.bound_s[0] * 1e3:.3g}…{lag.bound_s[1] * 1e3:.3g} ms), "
                     f"sigma {lag.sigma_s * 1e3:.3g} ms in offset_sigma_s")
    offset = o_ref - t_ref * dppm * 1e-6
    # offset at t_cam = 0: o = o_ref − t_ref·d
    var_off0 = var_o + (t_ref * 1e-6) ** 2 * var_d - 2 * t_ref * 1e-6 * cov_od
    # a lag that changes during the run fakes a drift: its σ widens the drift and, through t_ref, offset_s
    tca = tc[okm]
    sd_lag_drift = cfg.lag_drift_sigma_ppm(float(tca.max() - tca.min()))
    conditioning = _conditioning(f["cond"], corr)
    if conditioning != "good":
        notes.append(f"{conditioning} conditioning (condition number {f['cond']:.3g}): the motion has little velocity variety")
    if not f["converged"]:
        notes.append("Gauss-Newton did not converge within max_iter")
    if f["g"] < 0:
        notes.append(f"jaw and motor angles have opposite signs (gain {f['g']:.3f})")
    used = np.zeros(n_frames, bool)
    used[np.flatnonzero(okm)[f["used"]]] = True
    c_up, c_dn = f["c"]
    sd_off0 = math.sqrt(max(var_off0, 0.0))
    return SyncResult(
        offset_s=float(offset), drift_ppm=float(dppm),
        offset_sigma_s=float(np.sqrt(sd_off0 ** 2 + lag.sigma_s ** 2 + (t_ref * sd_lag_drift * 1e-6) ** 2)),
        drift_sigma_ppm=math.hypot(sd_d, sd_lag_drift), clock_drift_sigma_ppm=sd_d, lag_drift_sigma_ppm=sd_lag_drift, method="angle", n_frames=n_frames, n_used=int(used.sum()),
        residual_rms_deg=f["resid_rms"], t_ref_cam_s=t_ref, offset_ref_s=float(o_ref), offset_ref_sigma_s=math.hypot(sd_o, lag.sigma_s),
        clock_offset_sigma_s=sd_off0, clock_offset_ref_sigma_s=sd_o, transmission_lag_s=lag.lag_s,
        transmission_lag_sigma_s=lag.sigma_s, transmission_lag_source=lag.source, transmission_lag_bound_s=lag.bound_s,
        offset_drift_correlation=corr, jaw_zero_offset_deg=float(-0.5 * (c_up + c_dn)),
        jaw_motor_gain=float(f["g"]), direction_offsets_deg=(float(c_up), float(c_dn)),
        play_deg=float(f["play"]), exclusion_travel_deg=float(f["excl"]), jitter_s=float(f["jitter"]),
        condition_number=f["cond"], conditioning=conditioning, converged=bool(f["converged"]),
        iterations=int(f["iterations"]), notes=tuple(notes), used=used,
    )


def _check_trigger_inputs(tc, td, trigger, frame):
    """Frame numbers and trigger as arrays, or ValueError saying what the trigger method lacks."""
    if trigger is None:
        raise ValueError("method 'trigger' needs the trigger column")
    if frame is None:
        raise ValueError("the trigger method needs frame numbers to match edges to frames")
    frame = np.asarray(frame, np.int64)
    if frame.shape != tc.shape or np.any(np.diff(frame) <= 0):
        raise ValueError("frame must be increasing and have the length of t_cam_s")
    trig = np.asarray(trigger)
    if trig.shape != td.shape:
        raise ValueError("trigger must have the length of drive_t_s")
    return frame, trig


def _trigger_notes(tf: dict, tick_s: float) -> list[str]:
    """What sync.json should say about the frame-to-edge match of :func:`_fit_trigger`."""
    notes = []
    if tf.get("slope_from_angles"):
        notes.append("trigger band narrowed by the angles' drift (2-sigma bound); offset from the trigger edges")
    if tf["n_ambiguous"] > 1:
        notes.append(f"frame-to-edge match chosen by {tf['match']} among {tf['n_ambiguous']} equally good shifts "
                     "(a regular frame rate leaves the offset ambiguous by whole frame periods; the angles are late by the "
                     "transmission lag: without the first frame's edge a lag over half a period picks a wrong period, unless the lag is given)")
    notes.append("trigger edges indexed by " + ("frame number (dropped frames fired the trigger)" if tf["index_mode"] == "frame numbers"
                                                 else "row (dropped frames never fired)"))
    if tf["resid_rms"] > 5 * tick_s + 1e-3:
        notes.append(f"trigger residual {tf['resid_rms'] * 1e3:.2f} ms is large: edges and frames may not match")
    return notes


def _trigger_result(tc, th, okm, sig, drive: _Drive, trigger, frame, exposure_s, angle_fit, cfg: SyncConfig, notes: list) -> SyncResult:
    """The trigger method: edges → frame match → interval line; the angles add the jaw's zero and their own view."""
    td = drive.t
    frame, trig = _check_trigger_inputs(tc, td, trigger, frame)
    tick = float(np.median(np.diff(td)))
    if exposure_s is None:
        half_exp = 0.0
        if cfg.trigger_reference == "rise":
            notes.append("no exposure time: frame time taken at the trigger's rising edge")
    else:
        exp = np.broadcast_to(np.asarray(exposure_s, float), tc.shape)
        half_exp = 0.5 * float(np.median(exp))
    edge_lo, edge_hi = _trigger_edges(td, trig, cfg.trigger_reference, half_exp)
    slope_prior = None
    if angle_fit is not None and angle_fit["cov"][1, 1] > 0:
        tca = tc[okm]
        sd = math.hypot(math.sqrt(angle_fit["cov"][1, 1]), cfg.lag_drift_sigma_ppm(float(tca.max() - tca.min())))
        slope_prior = (1.0 + angle_fit["drift_ppm"] * 1e-6, sd * 1e-6)
    offset_hint = angle_fit["offset_hint"] if angle_fit is not None else None
    lag = cfg.transmission_lag()
    if offset_hint is not None:
        offset_hint += lag.lag_s
    window = lag.bound_s if not lag.known else (-3 * lag.sigma_s - tick, 3 * lag.sigma_s + tick)
    tf = _fit_trigger(tc, frame, edge_lo, edge_hi, tick, cfg.min_overlap, offset_hint, slope_prior, window, tukey_c=cfg.tukey_c)
    notes.extend(_trigger_notes(tf, tick))
    t_ref = tf["t_ref"]
    cov = tf["cov"]
    slope = tf["slope"]
    dppm = (slope - 1.0) * 1e6
    o_ref = tf["intercept"] - t_ref  # drive time at t_ref minus t_ref
    offset = tf["intercept"] - slope * t_ref
    sd_o = math.sqrt(cov[0, 0])
    sd_d = math.sqrt(cov[1, 1]) * 1e6
    var_off0 = cov[0, 0] + t_ref ** 2 * cov[1, 1] - 2 * t_ref * cov[0, 1]
    corr = float(cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1])) if cov[0, 0] > 0 and cov[1, 1] > 0 else float("nan")
    extra = {}
    if th is not None and okm.sum() >= 10:
        # jaw zero offset at the trigger clock, and the angle method's view for comparison
        tca, tha = tc[okm], th[okm]
        siga = sig[okm] if sig is not None else np.ones(tca.size)
        try:
            extra.update(_linear_at_clock(tca, tha, siga, drive, offset, dppm, cfg))
        except ValueError as exc:
            notes.append(f"jaw zero offset not fitted at the trigger clock: {exc}")
        if angle_fit is not None:
            af = angle_fit
            # compare at the trigger fit's reference time
            extra["angle_offset_ref_s"] = float(af["o_ref"] + (t_ref - af["t_ref"]) * af["drift_ppm"] * 1e-6)
            extra["angle_offset_ref_sigma_s"] = float(math.sqrt(af["cov"][0, 0]))
            extra["residual_rms_deg"] = af["resid_rms"]
    return SyncResult(
        offset_s=float(offset), drift_ppm=float(dppm), offset_sigma_s=math.sqrt(max(var_off0, 0.0)),
        clock_offset_sigma_s=math.sqrt(max(var_off0, 0.0)), clock_offset_ref_sigma_s=sd_o,
        drift_sigma_ppm=sd_d, clock_drift_sigma_ppm=sd_d, method="trigger", n_frames=int(tc.size), n_used=tf["n"],
        residual_rms_deg=float(extra.get("residual_rms_deg", float("nan"))), t_ref_cam_s=t_ref,
        offset_ref_s=float(o_ref), offset_ref_sigma_s=sd_o, offset_drift_correlation=corr,
        jaw_zero_offset_deg=float(extra.get("zero", float("nan"))), jaw_motor_gain=float(extra.get("g", float("nan"))),
        direction_offsets_deg=tuple(extra.get("c", (float("nan"), float("nan")))),
        play_deg=float(extra.get("play", float("nan"))), exclusion_travel_deg=float(extra.get("excl", float("nan"))),
        condition_number=float("nan"), conditioning="good", converged=True, iterations=0,
        n_triggers=int(tf["n_edges"]), trigger_residual_rms_s=tf["resid_rms"],
        angle_offset_ref_s=float(extra.get("angle_offset_ref_s", float("nan"))),
        angle_offset_ref_sigma_s=float(extra.get("angle_offset_ref_sigma_s", float("nan"))),
        notes=tuple(notes), used=tf["used"],
    )


def _local_scan(tc, th, drive: _Drive, o0, half_width_s, n=81):
    """Best offset near ``o0`` by the |correlation| of θ with the motor (zero drift)."""
    offs = o0 + np.linspace(-half_width_s, half_width_s, n)
    tau = tc[None, :] + offs[:, None]
    inside = (tau >= drive.t[0]) & (tau <= drive.t[-1])
    mm = np.interp(tau, drive.t, drive.m)
    score = np.full(n, -np.inf)
    for i in range(n):
        sel = inside[i]
        if sel.sum() < 10:
            continue
        score[i] = abs(np.corrcoef(th[sel], mm[i, sel])[0, 1])
    return float(offs[int(np.argmax(score))])


def _linear_at_clock(tc, th, sig, drive: _Drive, offset, dppm, cfg: SyncConfig):
    """g and c± at a known clock (robust), for the jaw's zero offset."""
    tau = tc * (1 + dppm * 1e-6) + offset
    inside = (tau >= drive.t[0]) & (tau <= drive.t[-1])
    m, v, direction, travel = drive.at(tau)
    w = np.ones(tc.size) / sig ** 2
    excl = cfg.exclusion_margin_deg + drive.threshold_deg
    for _ in range(8):
        mask = inside & (direction != 0) & (travel > excl) & (w > 0)
        if mask.sum() < 10:  # a play (or lag) that leaves no engaged frame: no zero to fit
            raise ValueError(f"fewer than 10 frames where the transmission moves normally (motor travel > {excl:.3g} deg after a reversal)")
        g, c, _ = _gain_and_offsets(th, m, direction, mask, w, 1.0, cfg.fit_gain)
        r = (th - g * m - np.where(direction == 1, c[0], c[1])) * np.sqrt(w)
        s = mad_sigma(r[mask])
        w = _tukey_weights(r, cfg.tukey_c * max(s, 1e-12)) / sig ** 2
        play = (c[1] - c[0]) / g if g else 0.0
        excl = _exclusion_travel_deg(play, cfg, drive.threshold_deg)
    return dict(g=float(g), c=(float(c[0]), float(c[1])), zero=float(-0.5 * (c[0] + c[1])), play=float(play), excl=float(excl))


def apply_sync(t_cam_s, sync: SyncResult):
    """Camera times → drive times with the fitted model.

    Examples
    --------
    >>> r = SyncResult(0.01, 50.0, 0, 0, "angle", 0, 0, 0, 0, 0.01, 0, 0)
    >>> apply_sync(np.array([0.0, 1.0]), r).round(6).tolist()
    [0.01, 1.01005]
    """
    return sync.clock.to_drive(t_cam_s)


def synced_jaw(t_cam_s, theta_deg, ok, sigma_deg, sync: SyncResult):
    """The measured jaw on the drive clock: ``(t_s, jaw_angle_deg, sigma_deg)`` for ok frames.

    ``jaw_angle_deg = theta_deg + sync.jaw_zero_offset_deg``: the vision angle,
    unscaled, with the zero that centres it on the motor angle in normal motion
    (the midpoint of the up/down offsets, so that the play splits evenly).
    Frames without a trustworthy angle are left out, never filled in. Frames
    without a per-frame sigma get the fit's residual RMS.
    """
    tc = np.asarray(t_cam_s, float)
    th = np.asarray(theta_deg, float)
    okm = np.ones(tc.size, bool) if ok is None else np.asarray(ok).astype(bool)
    okm &= np.isfinite(th)
    if sigma_deg is None:
        sg = np.full(tc.size, sync.residual_rms_deg)
    else:
        sg = np.asarray(sigma_deg, float)
        bad = ~np.isfinite(sg)
        sg = np.where(bad, sync.residual_rms_deg, sg)
    zero = sync.jaw_zero_offset_deg if math.isfinite(sync.jaw_zero_offset_deg) else 0.0
    return apply_sync(tc[okm], sync), th[okm] + zero, sg[okm]

"""Movement-stage features from the drive's streams (seed 000, §2.2 and §3.2).

From the motor current ``I``, the jaw-equivalent motor angle ``θm`` and the
expected angle ``θe`` sampled at a fixed rate, each sample gets

========================  ==================================================
``F1_A``                  magnitude of the current's sliding-window DFT at the
                          first non-zero frequency (bin 1), as a first-harmonic
                          amplitude in amperes (``2·|X1|/N``)
``F2_A_per_s``            first time derivative of F1 (backward difference)
``F3_A_per_s2``           second time derivative of F1
``motor_velocity_deg_per_s``   θ̇m (backward difference)
``motor_accel_deg_per_s2``     θ̈m
``theta_er_deg``          θer = θe − θe at the last current reversal (Eq. 12)
``theta_mr_deg``          θmr = θm − θm at the last current reversal (Eq. 11)
``theta_mx_deg``          θm − its extreme against s since the last reversal:
                          the motor's travel from where it actually turned
                          (it lags θe a little, and a drive may stall at the
                          turn), i.e. how far the play has been crossed
``motor_speed_deg_per_s`` s·θ̇m over ``speed_span_s`` (a coarse encoder needs
                          a longer span than ``diff_s``), clipped to
                          ±``speed_clip_deg_per_s``
``theta_mx_rel``          θmx / ŵ: the travel as a share of the play ŵ this
                          run's own earlier strokes showed in the current
                          (:class:`PlayTracker`), so a model carries over to
                          an instrument of another play
``load_take_up``          tanh(k / k_ref), k = s·ΔL / max(s·Δθm, floor) over
                          ``take_up_span_s``: how fast the drive's load L
                          (the spindle torque where the drive logs it, else
                          the current; ``load_stream``) rises per degree of
                          motor travel. While the cable takes up the play it
                          rises steeply; once the jaw moves it stays flat
========================  ==================================================

plus the direction ``s`` (±1, 0 before the first reversal): by default the
direction of the expected trajectory θe, or (``reversal_source="current"``, the
seed's reading) the sign of the current after its last reversal, detected with
a Schmitt trigger so that noise around zero current is not taken for one, or
(``reversal_source="motor"``, for runs without a planned trajectory) the
motor's own turning points (:func:`turning_points`, ``motor_deadband_deg``).

Why the last two. On a real rig (the MRD da Vinci bench, 0.1–0.5 Hz, loads
of 10–100 %) the first-harmonic features F1–F3 carry little: the current's
10 Hz content barely changes at the engagement, and its level follows the
load of the run. What tells the play from normal movement is how far the
motor has come back from its turn and whether it moves at all: the drive
stalls at each turn and pauses under load, and a paused motor drives no jaw.
On the MRD bench the spindle torque rises 20–120 mN·m per degree of motor
travel while the jaw rests in the play, and about 1 mN·m/deg once it moves,
in every run of all three shared sessions, whereas where the engagement
lies in θmx moves by a degree from one session (or wrist configuration) to
the next: ``load_take_up`` tells the stages apart without knowing the play.
The speed is clipped because the classifier needs "moving or not", and an RBF
decision far outside the training speeds falls back to its intercept: a
model trained at 0.1–0.3 Hz then calls every sample of a 0.5 Hz run
backlash (benchmarks/bench_sessions.py).

Streaming and batch give the same numbers. The sliding DFT is the *modulated*
form: the running sum ``S(n) = Σ x[i]·W^(i mod N)`` over the window, with
``W = exp(−2πj/N)``, is updated in O(1) per sample (one sample enters, the one
that left had the same twiddle because it sat at the same ring-buffer slot);
``|S(n)|`` equals the window's DFT magnitude at bin 1. Unlike the classic
resonator ``X ← (X + x_new − x_old)·W`` it has no pole on the unit circle, and
every N samples ``S`` is recomputed exactly from the ring buffer (one dot
product, O(1) amortised), so rounding error can never accumulate beyond one
window however long the run: hours of 1 kHz data stay at the 1e-13 level.

Examples
--------
>>> import numpy as np
>>> t = np.arange(2000) * 1e-3
>>> X = np.column_stack([np.sign(np.sin(2 * np.pi * t)), 30 * np.sin(2 * np.pi * t), 30 * np.sin(2 * np.pi * t)])
>>> batch = CurrentFeatures(rate_hz=1000).fit_transform(X)
>>> stream = StreamingFeatures(FeatureConfig(rate_hz=1000))
>>> rows = np.array([stream.update(*x) for x in X])
>>> bool(np.allclose(rows, batch, atol=1e-9))
True
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin

__all__ = [
    "FEATURE_NAMES",
    "FeatureConfig",
    "batch_features",
    "reversal_state",
    "turning_points",
    "PlayTracker",
    "current_plays",
    "load_residual",
    "load_stream",
    "StreamingFeatures",
    "CurrentFeatures",
]

FEATURE_NAMES = (
    "F1_A",
    "F2_A_per_s",
    "F3_A_per_s2",
    "motor_velocity_deg_per_s",
    "motor_accel_deg_per_s2",
    "theta_er_deg",
    "theta_mr_deg",
    "theta_mx_deg",
    "motor_speed_deg_per_s",
    "theta_mx_rel",
    "load_take_up",
)
SEED_SYMBOLS = {  # the seed's names, for tables
    "F1_A": "F1",
    "F2_A_per_s": "F2",
    "F3_A_per_s2": "F3",
    "motor_velocity_deg_per_s": "dθm",
    "motor_accel_deg_per_s2": "ddθm",
    "theta_er_deg": "θer",
    "theta_mr_deg": "θmr",
    "theta_mx_deg": "θmx",
    "motor_speed_deg_per_s": "s·θ̇m",
    "theta_mx_rel": "θmx/ŵ",
    "load_take_up": "tanh(s·ΔL/s·Δθm)",
}


REVERSAL_SOURCES = ("expected", "current", "motor")
LOAD_STREAMS = ("current", "spindle_torque")
# k_ref of ``load_take_up`` per load stream, per degree of motor travel. The torque's was
# chosen on the tool 4 L_4 session only (in the play 20–116 mN·m/deg, moving ≈ 1); the
# current's on the simulator's seed instrument
TAKE_UP_REF_PER_DEG = {"current": 0.01, "spindle_torque": 0.005}


@dataclass(frozen=True)
class FeatureConfig:
    """Parameters of the feature extractor.

    rate_hz : sample rate of the drive streams.
    window_s : sliding-DFT window (bin 1 is the frequency 1/window_s).
    diff_s : span of the backward differences used for the derivatives.
    reversal_threshold_A : Schmitt-trigger half-width: the current reverses
        when it crosses from above +threshold to below −threshold (or back).
    reversal_source : what marks a reversal (θmk, θek of Eq. 11–12):
        ``"current"`` the current's sign as in the seed, ``"expected"`` (default)
        the direction of the expected trajectory θe, ``"motor"`` the motor's
        own turning points. In closed loop the
        compensator's own command steps make the current ring through zero
        within one stroke, and each ring would be taken for a reversal; θe is
        what the feedforward controller plans, known exactly and free of feedback.
        ``"motor"`` serves runs whose θe never moves (no plan was logged).
    reversal_deadband_deg : a change of θe from one sample to the next smaller
        than this does not set the direction (pauses keep the last one).
    speed_span_s : span of the backward difference of ``motor_speed_deg_per_s``.
    speed_clip_deg_per_s : ``motor_speed_deg_per_s`` is clipped to ± this.
    motor_deadband_deg : with ``reversal_source="motor"``, the motor has turned
        once it has come back this far from its extreme (above the encoder's
        counts and noise).
    play_prior_deg : the play ``theta_mx_rel`` divides by until the run's own
        strokes have measured one (:class:`PlayTracker`); training stores the
        median its runs measured. None: 1° (``theta_mx_rel`` = θmx until then).
    play_memory : strokes per direction whose measured plays are medianed
        (1, the last one: chosen on the constant-play seed instrument, where the
        per-stroke spread of the take-up is ≈ 0.1° and a longer median only
        lags a play that changes).
    current_smooth_s : running mean of the current before its rise is found
        (without the load observer).
    load_observer_s : span of the motor-velocity differences of the load
        observer the play is read from (:func:`load_residual`): the current
        less what the motor's own acceleration takes. 0: the raw current.
    load_stream : the drive's load L of ``load_take_up``: ``"current"`` (A)
        or ``"spindle_torque"`` (N·m, the drive's spindle torque sensor).
    take_up_span_s : span of the differences ΔL and Δθm of ``load_take_up``.
    take_up_min_travel_deg : the least motor travel s·Δθm divided by (a
        stalled or backing motor gives no slope).
    take_up_ref_per_deg : k_ref, the slope (load units per degree) mapped to
        tanh(1) = 0.76; None: :data:`TAKE_UP_REF_PER_DEG` of the load stream.
    """

    rate_hz: float = 1000.0
    window_s: float = 0.1
    diff_s: float = 0.01
    reversal_threshold_A: float = 0.02
    reversal_source: str = "expected"
    reversal_deadband_deg: float = 1e-6
    speed_span_s: float = 0.03
    speed_clip_deg_per_s: float = 5.0
    motor_deadband_deg: float = 0.2
    play_prior_deg: float | None = None
    play_memory: int = 1
    current_smooth_s: float = 0.01
    load_observer_s: float = 0.004
    load_stream: str = "current"
    take_up_span_s: float = 0.02
    take_up_min_travel_deg: float = 0.05
    take_up_ref_per_deg: float | None = None

    def __post_init__(self):
        if self.load_stream not in LOAD_STREAMS:
            raise ValueError(f"load_stream must be one of {', '.join(LOAD_STREAMS)}")
        if not (self.take_up_span_s > 0 and self.take_up_min_travel_deg > 0):
            raise ValueError("take_up_span_s and take_up_min_travel_deg must be > 0")
        if self.take_up_ref_per_deg is not None and not (self.take_up_ref_per_deg > 0 and np.isfinite(self.take_up_ref_per_deg)):
            raise ValueError("take_up_ref_per_deg must be a finite number > 0 (or None)")
        if self.reversal_source not in REVERSAL_SOURCES:
            raise ValueError(f"reversal_source must be one of {', '.join(REVERSAL_SOURCES)}")
        if not (self.rate_hz > 0 and self.window_s > 0 and self.diff_s > 0 and self.speed_span_s > 0):
            raise ValueError("rate_hz, window_s, diff_s and speed_span_s must be > 0")
        if not (self.speed_clip_deg_per_s > 0 and self.motor_deadband_deg > 0):
            raise ValueError("speed_clip_deg_per_s and motor_deadband_deg must be > 0")
        if not (self.play_memory >= 1 and self.current_smooth_s > 0):
            raise ValueError("play_memory must be >= 1 and current_smooth_s > 0")
        if not (self.load_observer_s >= 0 and np.isfinite(self.load_observer_s)):
            raise ValueError("load_observer_s must be a finite number >= 0 (0: the raw current)")
        if self.play_prior_deg is not None and not (self.play_prior_deg > 0 and np.isfinite(self.play_prior_deg)):
            raise ValueError("play_prior_deg must be a finite number > 0 (or None)")

    @property
    def window_n(self) -> int:
        return max(4, int(round(self.window_s * self.rate_hz)))

    @property
    def diff_n(self) -> int:
        return max(1, int(round(self.diff_s * self.rate_hz)))

    @property
    def speed_n(self) -> int:
        return max(1, int(round(self.speed_span_s * self.rate_hz)))

    @property
    def take_up_n(self) -> int:
        return max(1, int(round(self.take_up_span_s * self.rate_hz)))

    @property
    def take_up_ref(self) -> float:
        return TAKE_UP_REF_PER_DEG[self.load_stream] if self.take_up_ref_per_deg is None else self.take_up_ref_per_deg

    @property
    def smooth_n(self) -> int:
        return max(1, int(round(self.current_smooth_s * self.rate_hz)))

    @property
    def observer_n(self) -> int:
        """Samples of the load observer's spans (0: off, the raw current)."""
        return 0 if self.load_observer_s == 0 else max(2, int(round(self.load_observer_s * self.rate_hz)))

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_model(cls, model, *, rate_hz: float | None = None) -> "FeatureConfig":
        """The extractor a trained model's features were computed with.

        Parameters
        ----------
        model : :class:`~jawgauge.control.stage.StageModel` or None
            Its ``feature_config`` (the fields of this class, as stored in
            ``model.json``) is used when it has one.
        rate_hz : float, optional
            The drive rate of the data at hand, for a model that does not say
            how its features were made (or no model): the default extractor at
            that rate (at the class default without it).

        Examples
        --------
        >>> from types import SimpleNamespace
        >>> FeatureConfig.from_model(SimpleNamespace(feature_config={"rate_hz": 500.0, "window_s": 0.2})).window_n
        100
        >>> FeatureConfig.from_model(None, rate_hz=250.0).rate_hz
        250.0
        """
        stored = getattr(model, "feature_config", None)
        if stored:
            return cls(**stored)
        return cls() if rate_hz is None else cls(rate_hz=rate_hz)


# ------------------------------------------------------------------ batch
def _lagged_diff(x: np.ndarray, h: int) -> np.ndarray:
    """x[n] − x[n−h], with x[n<0] = x[0] (a constant past)."""
    past = np.concatenate([np.full(h, x[0]), x[:-h]]) if len(x) > h else np.full(len(x), x[0])
    return x - past


def _backward_diff(x: np.ndarray, h: int, dt: float) -> np.ndarray:
    """(x[n] − x[n−h]) / (h·dt), with x[n<0] = x[0] (a constant past)."""
    return _lagged_diff(x, h) / (h * dt)


def reversal_state(current_A: np.ndarray, threshold_A: float) -> tuple[np.ndarray, np.ndarray]:
    """Direction after the last current reversal and the index of that reversal.

    A Schmitt trigger: the direction becomes +1 when the current exceeds
    ``+threshold_A`` and −1 when it falls below ``−threshold_A``; between the
    thresholds it keeps its last value (0 before the first crossing).

    Returns
    -------
    direction : int array (−1, 0, +1)
    anchor : int array, index of the sample where the present direction began
        (0 before the first reversal).
    """
    i = np.asarray(current_A, dtype=float)
    n = len(i)
    level = np.where(i > threshold_A, 1, np.where(i < -threshold_A, -1, 0))
    idx = np.where(level != 0, np.arange(n), -1)
    last = np.maximum.accumulate(idx) if n else idx
    direction = np.where(last >= 0, level[np.maximum(last, 0)], 0).astype(np.int64)
    change = np.flatnonzero(np.diff(direction) != 0) + 1
    marks = np.zeros(n, dtype=np.int64)
    marks[change] = change
    anchor = np.maximum.accumulate(marks) if n else marks
    return direction, anchor


def turning_points(angle_deg, threshold_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where an angle turns: its extremes, once it has come back ``threshold_deg`` from them.

    A zigzag (play-operator) detector: while moving in direction d the angle's
    running extreme is followed; it has turned once it has come back more than
    ``threshold_deg`` from that extreme. Before the first move it waits until
    the angle has left its running minimum or maximum by the threshold.

    Returns
    -------
    turn_idx : int array
        Index of each turning point (the extreme itself; the first entry is
        where the first move began).
    detect_idx : int array
        Index of the sample at which each turn was detected (a causal detector
        knows of the turn from here on).
    directions : int array
        The direction (+1/−1) of motion after each turning point.

    Examples
    --------
    >>> turning_points(np.array([0, 1, 2, 3, 2, 1, 2.0]), 0.5)
    (array([0, 3, 5]), array([1, 4, 6]), array([ 1, -1,  1]))
    """
    x = np.asarray(angle_deg, dtype=np.float64).tolist()
    turns, detects, dirs = [], [], []
    if not x:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64)
    # sequential by nature (a play operator): a loop over plain floats
    d = 0
    hi = lo = ext = x[0]
    i_hi = i_lo = i_ext = 0
    for k in range(1, len(x)):
        v = x[k]
        if d == 0:
            if v > hi:
                hi, i_hi = v, k
            if v < lo:
                lo, i_lo = v, k
            if v - lo > threshold_deg:
                d, ext, i_ext = 1, hi, i_hi
                turns.append(i_lo)
            elif hi - v > threshold_deg:
                d, ext, i_ext = -1, lo, i_lo
                turns.append(i_hi)
            else:
                continue
            if d * (v - ext) >= 0:  # a plateau's turning point is its last sample
                ext, i_ext = v, k
            detects.append(k)
            dirs.append(d)
        # moving in direction d: follow the extreme, turn once back from it by more than the threshold
        # (±1 factors are exact, so both directions compare exactly as written out)
        elif d * (v - ext) >= 0:
            ext, i_ext = v, k
        elif d * (ext - v) > threshold_deg:
            d = -d
            turns.append(i_ext)
            detects.append(k)
            dirs.append(d)
            ext, i_ext = v, k
    return np.array(turns, np.int64), np.array(detects, np.int64), np.array(dirs, np.int64)


def _motor_reversals(th_m: np.ndarray, deadband_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Direction (causal: from each turn's detection on) and the anchor (the turning point) per sample."""
    n = len(th_m)
    turn, detect, dirs = turning_points(th_m, deadband_deg)
    seg = np.searchsorted(detect, np.arange(n), side="right") - 1
    on = seg >= 0
    direction = np.zeros(n, np.int64)
    anchor = np.zeros(n, np.int64)
    direction[on] = dirs[seg[on]]
    anchor[on] = turn[seg[on]]
    return direction, anchor


def _travel_from_extreme(th_m: np.ndarray, direction: np.ndarray, anchor: np.ndarray) -> np.ndarray:
    """θmx: θm minus its running extreme against s since the sample where the present direction began."""
    s = np.where(direction >= 0, 1.0, -1.0)
    out = np.empty_like(th_m)
    starts = np.r_[0, np.flatnonzero(np.diff(direction) != 0) + 1, len(th_m)]
    for a, b in zip(starts[:-1], starts[1:]):
        # the extreme runs from the turning point itself when it lies before the detection
        a0 = min(int(anchor[a]), a)
        seg = s[a] * th_m[a0:b]
        out[a:b] = s[a] * (seg - np.minimum.accumulate(seg))[a - a0 :]
    return out


def _take_up(dL: float | np.ndarray, dm: float | np.ndarray, s, config: FeatureConfig):
    """``load_take_up`` from the differences ΔL, Δθm over ``take_up_span_s`` and the direction s."""
    return np.tanh(s * dL / np.maximum(s * dm, config.take_up_min_travel_deg) / config.take_up_ref)


def load_stream(config: FeatureConfig, current_A, spindle_torque_Nm=None):
    """The load L that ``load_take_up`` follows: the current, or the spindle torque when ``config.load_stream`` asks for it.

    Raises
    ------
    ValueError
        When the config asks for the spindle torque and none is given.
    """
    if config.load_stream == "current":
        return current_A
    if spindle_torque_Nm is None:
        raise ValueError("these features follow the spindle torque (load_stream='spindle_torque'), and none was given: "
                         "give the drive's spindle_torque_Nm, or use features trained with load_stream='current'")
    return spindle_torque_Nm


def batch_features(current_A, motor_angle_deg, expected_deg, config: FeatureConfig = FeatureConfig(), spindle_torque_Nm=None):
    """All features for whole arrays at once (vectorised; equals streaming).

    Parameters
    ----------
    current_A, motor_angle_deg, expected_deg : 1-D arrays of equal length,
        sampled at ``config.rate_hz``.
    spindle_torque_Nm : 1-D array of the same length, needed when
        ``config.load_stream == "spindle_torque"`` (ignored otherwise).

    Returns
    -------
    features : (n, 11) float array, columns :data:`FEATURE_NAMES`.
    direction : (n,) int array, −1/0/+1 (see :func:`reversal_state`).

    Examples
    --------
    >>> import numpy as np
    >>> x = np.ones(500)
    >>> f, d = batch_features(x, np.zeros(500), np.linspace(0, 1, 500))
    >>> float(abs(f[:, 0]).max()) < 1e-12, int(d[-1]), round(float(f[-1, 5]), 3)
    (True, 1, 0.998)
    """
    cur = np.asarray(current_A, dtype=float)
    th_m = np.asarray(motor_angle_deg, dtype=float)
    th_e = np.asarray(expected_deg, dtype=float)
    if not (cur.shape == th_m.shape == th_e.shape) or cur.ndim != 1:
        raise ValueError("current, motor angle and expected angle must be 1-D arrays of equal length")
    load = np.asarray(load_stream(config, cur, spindle_torque_Nm), dtype=float)
    if load.shape != cur.shape:
        raise ValueError(f"the spindle torque has {load.size} samples, the current {cur.size}: give them on the same clock")
    n = len(cur)
    if n == 0:
        return np.zeros((0, len(FEATURE_NAMES))), np.zeros(0, dtype=np.int64)
    N, h, dt = config.window_n, config.diff_n, 1.0 / config.rate_hz
    tw = np.exp(-2j * np.pi * np.arange(N) / N)
    # window sums of x[i]·W^(i mod N), history before sample 0 = x[0]
    pad_idx = np.arange(-(N - 1), 0)
    xs = np.concatenate([np.full(N - 1, cur[0]), cur])
    phase = tw[np.concatenate([pad_idx % N, np.arange(n) % N])]
    y = xs * phase
    ones = np.ones(N)
    s_re = np.convolve(y.real, ones, mode="valid")
    s_im = np.convolve(y.imag, ones, mode="valid")
    f1 = 2.0 * np.hypot(s_re, s_im) / N
    f2 = _backward_diff(f1, h, dt)
    f3 = _backward_diff(f2, h, dt)
    vel = _backward_diff(th_m, h, dt)
    acc = _backward_diff(vel, h, dt)
    if config.reversal_source == "current":
        direction, anchor = reversal_state(cur, config.reversal_threshold_A)
    elif config.reversal_source == "motor":
        direction, anchor = _motor_reversals(th_m, config.motor_deadband_deg)
    else:
        direction, anchor = reversal_state(np.diff(th_e, prepend=th_e[0]), config.reversal_deadband_deg)
    th_er = th_e - th_e[anchor]
    th_mr = th_m - th_m[anchor]
    th_mx = _travel_from_extreme(th_m, direction, anchor)
    s = np.where(direction >= 0, 1.0, -1.0)
    lim = config.speed_clip_deg_per_s
    speed = np.clip(s * _backward_diff(th_m, config.speed_n, dt), -lim, lim)
    play, _ = current_plays(cur, th_mx, direction, config, motor_angle_deg=th_m)
    hT = config.take_up_n
    take_up = _take_up(_lagged_diff(load, hT), _lagged_diff(th_m, hT), s, config)
    return np.column_stack([f1, f2, f3, vel, acc, th_er, th_mr, th_mx, speed, th_mx / play, take_up]), direction


# ------------------------------------------------------------ the play, online
def _stroke_play(travel: list, drive: list, smooth_n: int = 10) -> float | None:
    """The travel at which a finished stroke's current took up the load, or None.

    ``travel`` is |θmx| and ``drive`` the smoothed current in the stroke's
    direction, s·Ī, per sample of the stroke. While the motor crosses the play it
    moves only itself (a small current, once the previous stroke's current has
    unwound through zero); once the cable takes up the load the current rises to
    the stroke's driving level, the median of its second half. The play is the
    travel where s·Ī first rises through half that level after it has unwound,
    in the stroke's first half. It must be a step: below :data:`LOW_SHARE` of
    the level over the ``smooth_n`` samples a window before the crossing (the
    running mean blurs it), above :data:`HIGH_SHARE` of it over the
    ``4·smooth_n`` after (a jaw that bounces off the drum dips the current for a
    few ms). A stroke whose driving level is not positive, or whose current
    rises without such a step (drifts up, sits on an offset), gives none.
    """
    n = len(drive)
    if n < 8:
        return None
    half = n // 2
    x = np.asarray(drive, dtype=float)
    hi = float(np.median(x[half:]))
    if not hi > 0:
        return None
    unwound = np.flatnonzero(x[:half] >= 0.0)  # the previous stroke's current has unwound through zero
    if not unwound.size:
        return None
    i0 = int(unwound[0])
    up = np.flatnonzero(x[i0:half] > 0.5 * hi)
    if not up.size:
        return None
    c = i0 + int(up[0])
    # a take-up is a step: low before it, near the driving level soon after it
    # (a current that only drifts up through the stroke, or sits on an offset, gives none)
    m = max(4, smooth_n)
    # (after it over 4 windows: a jaw that bounces off the drum dips the current for a few ms)
    if c < 2 * m or not (np.median(x[c - 2 * m : c - m]) < LOW_SHARE * hi and np.median(x[c : c + 4 * m]) > HIGH_SHARE * hi):
        return None
    return float(travel[c])


#: the current's step at the take-up: below LOW_SHARE of the driving level before it, above HIGH_SHARE after
LOW_SHARE, HIGH_SHARE = 0.4, 0.6


def _observer_gain(lsq) -> float:
    """The slope of s·Ī on s·θ̈m (with an intercept) from the sums n, Σx, Σy, Σx², Σxy; 0 without spread."""
    n, sx, sy, sxx, sxy = lsq
    den = n * sxx - sx * sx
    return float((n * sxy - sx * sy) / den) if n > 2 and den > 1e-12 * max(1.0, n * sxx) else 0.0


def load_residual(travel, current_A, motor_angle_deg, direction: int, span_n: int, lsq=None):
    """A load observer over one stroke: the current less what the motor's own acceleration takes.

    While the motor crosses the play it moves only itself: its current is its
    inertia times its acceleration (plus its friction). Once the cable takes
    up the load, a torque the motor's motion does not explain appears: the
    residual r = s·Ī − g·s·θ̈m steps up to the stroke's driving level, whether
    the crossing was slow (the current itself steps) or driven fast (the
    current is high throughout, spent on accelerating the motor). θ̈m is the
    change over ``span_n`` samples of the motor velocity over ``span_n``
    samples and Ī the current's mean over the same samples, so both describe
    the same moment, ``span_n`` samples back: the travel returned is the one
    of that moment. The gain g (current per unit of acceleration, per sample²)
    comes from ``lsq`` (sums n, Σx, Σy, Σx², Σxy of earlier free-motion
    samples; none: g = 0, the plain current).

    Returns
    -------
    travel, residual, x = s·θ̈m, y = s·Ī : arrays over the stroke's samples
    from index 2·span_n on (shorter strokes give empty arrays).
    """
    h = int(span_n)
    tr = np.asarray(travel, float)
    cur = np.asarray(current_A, float)
    th = np.asarray(motor_angle_deg, float)
    n = len(th)
    if n <= 2 * h:
        e = np.zeros(0)
        return e, e, e, e
    vel = th[h:] - th[:-h]  # index j ↔ sample j + h, describes j + h/2
    acc = vel[h:] - vel[:-h]  # index i ↔ sample i + 2h, describes i + h
    cs = np.concatenate([[0.0], np.cumsum(cur)])
    i = np.arange(2 * h, n)
    mean = (cs[i - h + 1 + h // 2] - cs[i - 2 * h + 1 + h // 2]) / h  # h samples centred on i − h
    x, y = direction * acc, direction * mean
    g = 0.0 if lsq is None else _observer_gain(lsq)
    return tr[i - h], y - g * x, x, y


class PlayTracker:
    """The play per stroke direction, measured online from the current where the cable takes up the load.

    Step it once per sample with :meth:`update` (direction s, θmx, current);
    :attr:`play_deg` (or :meth:`play_for`) is the median of the last
    ``memory`` plays measured in that direction (:func:`_stroke_play`, once a
    stroke has ended), the other direction's before its own has one, and
    ``prior_deg`` before either has. Nothing here uses the jaw: it runs in the
    controller on a new instrument as well as in training. With ``observer_n``
    > 0 (``FeatureConfig.load_observer_s``, the default) the take-up is read
    from a load observer (:func:`load_residual`, the current less what the
    motor's own acceleration takes) and ``update`` needs the motor angle: a
    motor driven fast across the play draws as much current accelerating
    itself as it later draws on the load, and the plain current shows no step.

    Examples
    --------
    >>> tr = PlayTracker(prior_deg=2.0, smooth_n=1)
    >>> travel = np.r_[np.linspace(0, 3, 30), np.linspace(3, 20, 70)]
    >>> current = np.where(travel < 1.5, 0.01, 0.2)
    >>> for s in (1, -1, 1, -1):
    ...     for m, i in zip(travel, current):
    ...         _ = tr.update(s, s * m, s * i)
    >>> round(tr.play_for(1), 2), round(tr.play_for(-1), 2)
    (1.55, 1.55)
    """

    __slots__ = ("prior_deg", "memory", "smooth_n", "observer_n", "_plays", "_estimate", "_dir", "_strokes", "_travel", "_drive", "_ring", "_sum",
                 "_pos", "_filled", "_raw", "_motor", "_lsq", "_history")

    def __init__(self, prior_deg: float | None = None, memory: int = 5, smooth_n: int = 10, observer_n: int = 0):
        self.prior_deg = 1.0 if prior_deg is None else float(prior_deg)
        self.memory = int(memory)
        self.smooth_n = int(smooth_n)
        self.observer_n = int(observer_n)
        self.reset()

    def reset(self) -> None:
        self._plays = {1: [], -1: []}
        self._history = []
        self._estimate = {1: self.prior_deg, -1: self.prior_deg}
        self._dir = 0
        self._strokes = 0
        self._travel, self._drive = [], []
        self._raw, self._motor = [], []
        self._lsq = np.zeros(5)  # the load observer's fit so far: n, Σx, Σy, Σx², Σxy over free-motion samples
        self._ring = [0.0] * self.smooth_n
        self._sum = 0.0
        self._pos = 0
        self._filled = 0

    def play_for(self, direction: int) -> float:
        """The present play estimate for strokes in ``direction`` (deg)."""
        return self._estimate[1 if direction >= 0 else -1]

    def _update_estimate(self) -> None:
        """Each direction's median (the other's, then the prior, without its own): once per stroke, not per sample."""
        med = {k: float(np.median(v)) if v else None for k, v in self._plays.items()}
        self._estimate = {k: next((m for m in (med[k], med[-k]) if m is not None), self.prior_deg) for k in (1, -1)}

    @property
    def play_deg(self) -> float:
        return self.play_for(self._dir)

    @property
    def measured(self) -> list:
        """Every play measured so far, in stroke order (the estimate keeps only the last ``memory`` per direction)."""
        return list(self._history)

    def update(self, direction: int, theta_mx_deg: float, current_A: float, motor_angle_deg: float = 0.0) -> float:
        """One sample; returns the play the present stroke's θmx is to be divided by.

        ``motor_angle_deg`` is read only with the load observer (``observer_n`` > 0).
        """
        # running mean of the current over smooth_n samples (plain floats: the 1 kHz loop)
        old = self._ring[self._pos]
        self._ring[self._pos] = current_A
        self._pos = (self._pos + 1) % self.smooth_n
        self._sum += current_A - (old if self._filled >= self.smooth_n else 0.0)
        self._filled = min(self._filled + 1, self.smooth_n)
        mean = self._sum / self._filled
        if direction != self._dir:
            # the first stroke starts from an unknown place in the play: its travel is no play
            if self._dir != 0 and self._strokes > 1:
                if self.observer_n:
                    play = self._observed_play()
                else:
                    play = _stroke_play(self._travel, self._drive, self.smooth_n)
                if play is not None and play > 0:
                    self._plays[self._dir].append(play)
                    self._history.append(play)
                    del self._plays[self._dir][: -self.memory]
                    self._update_estimate()
            self._dir = direction
            self._strokes += 1
            self._travel, self._drive = [], []
            self._raw, self._motor = [], []
        if direction != 0:
            self._travel.append(abs(theta_mx_deg))
            self._drive.append(direction * mean)
            if self.observer_n:
                self._raw.append(current_A)
                self._motor.append(motor_angle_deg)
        return self.play_for(direction)

    def _observed_play(self) -> float | None:
        """The finished stroke's play read from the load observer's residual (:func:`load_residual`).

        The observer's gain (current per unit of motor acceleration) is fitted
        over every stroke so far, on the samples whose travel lies between 10 %
        and 50 % of the present estimate: whatever the play within ±50 %, the
        motor moves only itself there.
        """
        s = self._dir
        travel, res, x, y = load_residual(self._travel, self._raw, self._motor, s, self.observer_n, self._lsq)
        w = self.play_for(s)
        free = (travel > 0.1 * w) & (travel < 0.5 * w)
        if free.any():
            xf, yf = x[free], y[free]
            self._lsq += (len(xf), xf.sum(), yf.sum(), xf @ xf, xf @ yf)
            res = y - _observer_gain(self._lsq) * x
        # the step is judged over the current's windows (smooth_n): at contact the observer rings for ~20 ms
        return _stroke_play(travel, res, self.smooth_n)


def current_plays(current_A, theta_mx_deg, direction, config: "FeatureConfig", motor_angle_deg=None) -> tuple[np.ndarray, list]:
    """The play estimate ŵ per sample (:class:`PlayTracker` over a run) and the plays measured.

    Examples
    --------
    >>> w, plays = current_plays(np.zeros(10), np.zeros(10), np.zeros(10, int), FeatureConfig(play_prior_deg=3.0))
    >>> float(w[0]), plays
    (3.0, [])
    """
    observer = config.observer_n if motor_angle_deg is not None else 0
    tr = PlayTracker(config.play_prior_deg, config.play_memory, config.smooth_n, observer_n=observer)
    cur = np.asarray(current_A, float).tolist()
    mx = np.asarray(theta_mx_deg, float).tolist()
    d = np.asarray(direction).tolist()
    m = np.asarray(motor_angle_deg, float).tolist() if observer else [0.0] * len(cur)
    w = np.array([tr.update(d[k], mx[k], cur[k], m[k]) for k in range(len(cur))], dtype=float)
    return w, tr.measured


# -------------------------------------------------------------- streaming
class _Delay:
    """Ring buffer giving x[n−h] with a constant past equal to the first sample."""

    __slots__ = ("h", "buf", "pos", "started")

    def __init__(self, h: int):
        self.h = h
        self.buf = [0.0] * h
        self.pos = 0
        self.started = False

    def push(self, x: float) -> float:
        if not self.started:
            self.buf = [x] * self.h
            self.started = True
        old = self.buf[self.pos]
        self.buf[self.pos] = x
        self.pos = (self.pos + 1) % self.h
        return old


class _MotorTurns:
    """The causal form of :func:`turning_points` for the streaming extractor: one sample at a time.

    ``update(m, e)`` returns ``(direction, turn_m, turn_e)`` when a turn is
    detected at this sample (with θm and θe at the turning point), else None.
    """

    __slots__ = ("threshold", "d", "hi", "lo", "hi_e", "lo_e", "ext", "ext_e", "started")

    def __init__(self, threshold_deg: float):
        self.threshold = threshold_deg
        self.d = 0
        self.started = False

    def update(self, m: float, e: float):
        if not self.started:
            self.started = True
            self.hi = self.lo = self.ext = m
            self.hi_e = self.lo_e = self.ext_e = e
            return None
        d = self.d
        if d == 0:
            if m > self.hi:
                self.hi, self.hi_e = m, e
            if m < self.lo:
                self.lo, self.lo_e = m, e
            if m - self.lo > self.threshold:
                self.d, self.ext, self.ext_e = 1, self.hi, self.hi_e
                turn = (1, self.lo, self.lo_e)
            elif self.hi - m > self.threshold:
                self.d, self.ext, self.ext_e = -1, self.lo, self.lo_e
                turn = (-1, self.hi, self.hi_e)
            else:
                return None
            if self.d * (m - self.ext) >= 0:
                self.ext, self.ext_e = m, e
            return turn
        if d * (m - self.ext) >= 0:
            self.ext, self.ext_e = m, e
            return None
        if d * (self.ext - m) > self.threshold:
            turn = (-d, self.ext, self.ext_e)
            self.d, self.ext, self.ext_e = -d, m, e
            return turn
        return None


class StreamingFeatures:
    """O(1)-per-sample feature extractor for the 1 kHz control loop.

    ``update(current_A, motor_angle_deg, expected_deg[, spindle_torque_Nm])``
    returns the feature row of the new sample (the same numbers :func:`batch_features` gives at
    that index); ``direction`` holds the present direction s.
    """

    def __init__(self, config: FeatureConfig = FeatureConfig()):
        self.config = config
        N = config.window_n
        self._N = N
        self._tw = np.exp(-2j * np.pi * np.arange(N) / N)
        self._tw_list = [complex(v) for v in self._tw]
        self._h = config.diff_n
        self._inv = 1.0 / (self._h / config.rate_hz)
        self._inv_speed = 1.0 / (config.speed_n / config.rate_hz)
        self.reset()

    def reset(self) -> None:
        self._n = 0
        self._buf = np.zeros(self._N)
        self._S = 0j
        self._d_f1 = _Delay(self._h)
        self._d_f2 = _Delay(self._h)
        self._d_m = _Delay(self._h)
        self._d_v = _Delay(self._h)
        self._d_speed = _Delay(self.config.speed_n)
        self._d_load = _Delay(self.config.take_up_n)
        self._d_m_take_up = _Delay(self.config.take_up_n)
        self._turns = _MotorTurns(self.config.motor_deadband_deg)
        self.play_tracker = PlayTracker(self.config.play_prior_deg, self.config.play_memory, self.config.smooth_n, observer_n=self.config.observer_n)
        self.direction = 0
        self._th_ek = None
        self._th_mk = None
        self._prev_e = None
        self._m_ext = None

    def update(self, current_A: float, motor_angle_deg: float, expected_deg: float, spindle_torque_Nm: float | None = None) -> np.ndarray:
        x = float(current_A)
        load = float(load_stream(self.config, x, spindle_torque_Nm))
        N = self._N
        th_m, e = float(motor_angle_deg), float(expected_deg)
        if self._n == 0:
            # constant past equal to the first sample: the buffer slots of
            # samples −(N−1)..0 all hold x
            self._buf[:] = x
            self._S = complex(np.dot(self._buf, self._tw))
            self._th_ek = e
            self._th_mk = th_m
            self._m_ext = th_m
        else:
            p = self._n % N
            self._S += (x - self._buf[p]) * self._tw_list[p]
            self._buf[p] = x
            if p == N - 1:  # exact re-anchor: no rounding error survives a window
                self._S = complex(np.dot(self._buf, self._tw))
        self._n += 1
        f1 = 2.0 * abs(self._S) / N
        f2 = (f1 - self._d_f1.push(f1)) * self._inv
        f3 = (f2 - self._d_f2.push(f2)) * self._inv
        vel = (th_m - self._d_m.push(th_m)) * self._inv
        acc = (vel - self._d_v.push(vel)) * self._inv
        speed = (th_m - self._d_speed.push(th_m)) * self._inv_speed
        self._update_direction(x, th_m, e)
        s = 1.0 if self.direction >= 0 else -1.0
        self._m_ext = min(self._m_ext, th_m) if s > 0 else max(self._m_ext, th_m)
        lim = self.config.speed_clip_deg_per_s
        speed = min(max(s * speed, -lim), lim)
        mx = th_m - self._m_ext
        play = self.play_tracker.update(self.direction, mx, x, th_m)
        dL = load - self._d_load.push(load)
        dm = th_m - self._d_m_take_up.push(th_m)
        take_up = float(_take_up(dL, dm, s, self.config))
        return np.array([f1, f2, f3, vel, acc, e - self._th_ek, th_m - self._th_mk, mx, speed, mx / play, take_up])

    def _update_direction(self, x: float, th_m: float, e: float) -> None:
        """The direction s and the anchors (θm, θe, the extreme for θmx) after this sample."""
        cfg = self.config
        if cfg.reversal_source == "motor":
            turn = self._turns.update(th_m, e)
            if turn is not None:
                # anchored at the turning point itself, which lies in the past
                self.direction, self._th_mk, self._th_ek = turn
                self._m_ext = self._th_mk
            return
        if cfg.reversal_source == "current":
            thr, sig = cfg.reversal_threshold_A, x
        else:
            thr, sig = cfg.reversal_deadband_deg, (0.0 if self._prev_e is None else e - self._prev_e)
            self._prev_e = e
        level = 1 if sig > thr else (-1 if sig < -thr else 0)
        if level != 0 and level != self.direction:
            self.direction = level
            self._th_ek = e
            self._th_mk = th_m
            self._m_ext = th_m


# ------------------------------------------------------------ transformer
class CurrentFeatures(TransformerMixin, BaseEstimator):
    """scikit-learn transformer: columns (current_A, motor_angle_deg, expected_deg) → features.

    Stateless across calls (each ``transform`` call is one contiguous run);
    ``direction_`` of the last transformed run is kept for the per-direction
    classifier. With ``with_direction=True`` the direction is also appended as
    the last column, the input :class:`~.stage.StageClassifier` takes, so that
    ``Pipeline([("features", CurrentFeatures(with_direction=True)), ("svm",
    StageClassifier())])`` maps drive streams to stages.

    Examples
    --------
    >>> import numpy as np
    >>> X = np.zeros((300, 3))
    >>> CurrentFeatures().fit_transform(X).shape
    (300, 11)
    >>> CurrentFeatures(with_direction=True).fit_transform(X).shape
    (300, 12)
    """

    def __init__(self, rate_hz=1000.0, window_s=0.1, diff_s=0.01, reversal_threshold_A=0.02, reversal_source="expected", reversal_deadband_deg=1e-6,
                 speed_span_s=0.03, speed_clip_deg_per_s=5.0, motor_deadband_deg=0.2, with_direction=False):
        self.rate_hz = rate_hz
        self.window_s = window_s
        self.diff_s = diff_s
        self.reversal_threshold_A = reversal_threshold_A
        self.reversal_source = reversal_source
        self.reversal_deadband_deg = reversal_deadband_deg
        self.speed_span_s = speed_span_s
        self.speed_clip_deg_per_s = speed_clip_deg_per_s
        self.motor_deadband_deg = motor_deadband_deg
        self.with_direction = with_direction

    def _config(self) -> FeatureConfig:
        return FeatureConfig(self.rate_hz, self.window_s, self.diff_s, self.reversal_threshold_A, self.reversal_source, self.reversal_deadband_deg,
                             self.speed_span_s, self.speed_clip_deg_per_s, self.motor_deadband_deg)

    def fit(self, X, y=None):
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != 3:
            raise ValueError("X must have 3 columns: current_A, motor_angle_deg, expected_deg")
        self.n_features_in_ = 3
        return self

    def transform(self, X):
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != 3:
            raise ValueError("X must have 3 columns: current_A, motor_angle_deg, expected_deg")
        f, d = batch_features(X[:, 0], X[:, 1], X[:, 2], self._config())
        self.direction_ = d
        return np.column_stack([f, d]) if self.with_direction else f

    def get_feature_names_out(self, input_features=None):
        return np.array(FEATURE_NAMES + (("direction",) if self.with_direction else ()), dtype=object)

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
========================  ==================================================

plus the direction ``s`` (±1, 0 before the first reversal): by default the
direction of the expected trajectory θe, or (``reversal_source="current"``, the
seed's reading) the sign of the current after its last reversal, detected with
a Schmitt trigger so that noise around zero current is not taken for one.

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
)
SEED_SYMBOLS = {  # the seed's names, for tables
    "F1_A": "F1",
    "F2_A_per_s": "F2",
    "F3_A_per_s2": "F3",
    "motor_velocity_deg_per_s": "dθm",
    "motor_accel_deg_per_s2": "ddθm",
    "theta_er_deg": "θer",
    "theta_mr_deg": "θmr",
}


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
        the direction of the expected trajectory θe. In closed loop the
        compensator's own command steps make the current ring through zero
        within one stroke, and each ring would be taken for a reversal; θe is
        what the feedforward controller plans, known exactly and free of feedback.
    reversal_deadband_deg : a change of θe from one sample to the next smaller
        than this does not set the direction (pauses keep the last one).
    """

    rate_hz: float = 1000.0
    window_s: float = 0.1
    diff_s: float = 0.01
    reversal_threshold_A: float = 0.02
    reversal_source: str = "expected"
    reversal_deadband_deg: float = 1e-6

    def __post_init__(self):
        if self.reversal_source not in ("expected", "current"):
            raise ValueError("reversal_source must be 'expected' or 'current'")
        if not (self.rate_hz > 0 and self.window_s > 0 and self.diff_s > 0):
            raise ValueError("rate_hz, window_s and diff_s must be > 0")

    @property
    def window_n(self) -> int:
        return max(4, int(round(self.window_s * self.rate_hz)))

    @property
    def diff_n(self) -> int:
        return max(1, int(round(self.diff_s * self.rate_hz)))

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
def _backward_diff(x: np.ndarray, h: int, dt: float) -> np.ndarray:
    """(x[n] − x[n−h]) / (h·dt), with x[n<0] = x[0] (a constant past)."""
    past = np.concatenate([np.full(h, x[0]), x[:-h]]) if len(x) > h else np.full(len(x), x[0])
    return (x - past) / (h * dt)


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


def batch_features(current_A, motor_angle_deg, expected_deg, config: FeatureConfig = FeatureConfig()):
    """All features for whole arrays at once (vectorised; equals streaming).

    Parameters
    ----------
    current_A, motor_angle_deg, expected_deg : 1-D arrays of equal length,
        sampled at ``config.rate_hz``.

    Returns
    -------
    features : (n, 7) float array, columns :data:`FEATURE_NAMES`.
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
    else:
        direction, anchor = reversal_state(np.diff(th_e, prepend=th_e[0]), config.reversal_deadband_deg)
    th_er = th_e - th_e[anchor]
    th_mr = th_m - th_m[anchor]
    return np.column_stack([f1, f2, f3, vel, acc, th_er, th_mr]), direction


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


class StreamingFeatures:
    """O(1)-per-sample feature extractor for the 1 kHz control loop.

    ``update(current_A, motor_angle_deg, expected_deg)`` returns the feature
    row of the new sample (the same numbers :func:`batch_features` gives at
    that index); ``direction`` holds the present Schmitt-trigger direction.
    """

    def __init__(self, config: FeatureConfig = FeatureConfig()):
        self.config = config
        N = config.window_n
        self._N = N
        self._tw = np.exp(-2j * np.pi * np.arange(N) / N)
        self._tw_list = [complex(v) for v in self._tw]
        self._h = config.diff_n
        self._inv = 1.0 / (self._h / config.rate_hz)
        self.reset()

    def reset(self) -> None:
        self._n = 0
        self._buf = np.zeros(self._N)
        self._S = 0j
        self._d_f1 = _Delay(self._h)
        self._d_f2 = _Delay(self._h)
        self._d_m = _Delay(self._h)
        self._d_v = _Delay(self._h)
        self.direction = 0
        self._th_ek = None
        self._th_mk = None
        self._prev_e = None

    def update(self, current_A: float, motor_angle_deg: float, expected_deg: float) -> np.ndarray:
        x = float(current_A)
        N = self._N
        if self._n == 0:
            # constant past equal to the first sample: the buffer slots of
            # samples −(N−1)..0 all hold x
            self._buf[:] = x
            self._S = complex(np.dot(self._buf, self._tw))
            self._th_ek = float(expected_deg)
            self._th_mk = float(motor_angle_deg)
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
        th_m = float(motor_angle_deg)
        vel = (th_m - self._d_m.push(th_m)) * self._inv
        acc = (vel - self._d_v.push(vel)) * self._inv
        if self.config.reversal_source == "current":
            thr, sig = self.config.reversal_threshold_A, x
        else:
            e = float(expected_deg)
            thr, sig = self.config.reversal_deadband_deg, (0.0 if self._prev_e is None else e - self._prev_e)
            self._prev_e = e
        level = 1 if sig > thr else (-1 if sig < -thr else 0)
        if level != 0 and level != self.direction:
            self.direction = level
            self._th_ek = float(expected_deg)
            self._th_mk = th_m
        return np.array([f1, f2, f3, vel, acc, float(expected_deg) - self._th_ek, th_m - self._th_mk])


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
    (300, 7)
    >>> CurrentFeatures(with_direction=True).fit_transform(X).shape
    (300, 8)
    """

    def __init__(self, rate_hz=1000.0, window_s=0.1, diff_s=0.01, reversal_threshold_A=0.02, reversal_source="expected", reversal_deadband_deg=1e-6, with_direction=False):
        self.rate_hz = rate_hz
        self.window_s = window_s
        self.diff_s = diff_s
        self.reversal_threshold_A = reversal_threshold_A
        self.reversal_source = reversal_source
        self.reversal_deadband_deg = reversal_deadband_deg
        self.with_direction = with_direction

    def _config(self) -> FeatureConfig:
        return FeatureConfig(self.rate_hz, self.window_s, self.diff_s, self.reversal_threshold_A, self.reversal_source, self.reversal_deadband_deg)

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

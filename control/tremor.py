"""Removing the surgeon's physiological tremor (8–12 Hz) from master-hand motion (seed 001 §2.4.1).

The seed filters the master device's position, sampled at 100 Hz, with "a
second-order band-stop Butterworth filter" and prints its coefficients to two
decimals: b = (0.89, −1.45, 0.89), a = (1, −1.45, 0.78) (the paper's text
lost the minus signs of b1 and a1; with a1 = +1.45 the filter would notch
40 Hz, not the tremor). **Which design gives them:** a first-order Butterworth
low-pass prototype turned into a band-stop with its −3 dB edges at exactly
8 and 12 Hz, through the bilinear transform with pre-warped edges, i.e.
``scipy.signal.butter(1, [8, 12], btype="bandstop", fs=100)``:
b = (0.88784, −1.44797, 0.88784), a = (1, −1.44797, 0.77568), which rounds to
the printed values (:func:`seed_bandstop`). The band-stop of a first-order
prototype is second order: zeros on the unit circle at the notch
f0 = (fs/π)·atan(√(tan(π f1/fs)·tan(π f2/fs))) = 9.82 Hz (the rounded
coefficients put it at 9.85 Hz), poles at radius √0.776 = 0.881, unit gain
at 0 Hz and at Nyquist.

Forms:

* :class:`StreamingFilter`: causal, one sample in and one out (direct form II
  transposed biquads, any number of channels), started in steady state on
  the first sample: for live teleoperation;
* :func:`filter_causal`: the same over a whole record (``scipy.signal.sosfilt``);
* :func:`filter_zero_phase`: forwards and backwards (``scipy.signal.sosfiltfilt``):
  no delay, the magnitude squared, for offline analysis only.

For comparison: a higher-order Butterworth band-stop
(:func:`butterworth_bandstop`) and an adaptive canceller, the weighted-frequency
Fourier linear combiner with a Fourier linear combiner (WFLC-FLC, Riviere et
al. 1998; :class:`WFLC`), which follows the tremor's frequency and subtracts
its estimate, and so adds no delay to the voluntary motion.
:func:`simulate_hand_motion` makes hand motion with tremor of varying
amplitude and frequency, :func:`score_filter` measures tremor removed against
delay added (``benchmarks/bench_tremor.py``).

Examples
--------
>>> b, a = seed_bandstop(100.0)
>>> np.round(b, 2).tolist(), np.round(a, 2).tolist()
([0.89, -1.45, 0.89], [1.0, -1.45, 0.78])
>>> f = filter_figures(tf2sos(b, a), 100.0)
>>> round(f.notch_hz, 2), round(f.attenuation_db[10.0], 1), round(f.attenuation_db[8.0], 2), round(f.group_delay_ms[1.0], 2)
(9.82, 21.3, 3.01, 7.04)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from jawgauge.io import InputError, ParameterError

__all__ = [
    "SEED_B",
    "SEED_A",
    "TREMOR_BAND_HZ",
    "check_rate",
    "seed_bandstop",
    "butterworth_bandstop",
    "tf2sos",
    "FilterFigures",
    "filter_figures",
    "StreamingFilter",
    "filter_causal",
    "filter_zero_phase",
    "WFLC",
    "HandMotion",
    "simulate_hand_motion",
    "FilterScore",
    "score_filter",
    "slow_lag",
]

#: the seed's printed coefficients (§2.4.1), minus signs of b1 and a1 restored
SEED_B = (0.89, -1.45, 0.89)
SEED_A = (1.0, -1.45, 0.78)
#: physiological tremor (seed 001, after Veluvolu et al.)
TREMOR_BAND_HZ = (8.0, 12.0)


def check_rate(rate_hz: float, band_hz=TREMOR_BAND_HZ) -> float:
    """The sample rate, checked: it must be finite and put the band below the Nyquist frequency.

    Examples
    --------
    >>> try:
    ...     check_rate(20.0)
    ... except InputError as exc:
    ...     print(exc.problem)
    a sample rate of 20 Hz cannot serve a band-stop at 8-12 Hz: its Nyquist frequency is 10 Hz
    """
    lo, hi = (float(v) for v in band_hz)
    if not (0 < lo < hi):
        raise InputError(None, f"the band {lo:g}-{hi:g} Hz is not two increasing positive frequencies", "give the band as LOW,HIGH in Hz, e.g. 8,12")
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise ParameterError("rate_hz", f"{{name}} {rate_hz} is not a positive sample rate", "give the rate the samples were taken at, in Hz (the seed's master device: 100)")
    if hi >= 0.5 * rate_hz:
        raise InputError(None, f"a sample rate of {rate_hz:g} Hz cannot serve a band-stop at {lo:g}-{hi:g} Hz: its Nyquist frequency is {0.5 * rate_hz:g} Hz",
                         f"sample faster than {2 * hi:g} Hz (the seed's master device runs at 100 Hz), or filter a band below {0.5 * rate_hz:g} Hz")
    return float(rate_hz)


def seed_bandstop(rate_hz: float = 100.0, band_hz=TREMOR_BAND_HZ) -> tuple[np.ndarray, np.ndarray]:
    """The seed's tremor filter, designed: ``butter(1, band, "bandstop", fs=rate)``, as (b, a)."""
    check_rate(rate_hz, band_hz)
    b, a = signal.butter(1, [float(band_hz[0]), float(band_hz[1])], btype="bandstop", fs=float(rate_hz))
    return b, a


def butterworth_bandstop(order: int, rate_hz: float = 100.0, band_hz=TREMOR_BAND_HZ) -> np.ndarray:
    """A Butterworth band-stop of prototype order ``order`` (transfer-function order 2·order) as second-order sections.

    Examples
    --------
    >>> butterworth_bandstop(3, 100.0).shape
    (3, 6)
    """
    check_rate(rate_hz, band_hz)
    if int(order) < 1:
        raise ParameterError("order", f"{{name}} {order} is not a positive filter order", "give an order of 1 (the seed's) or more")
    return signal.butter(int(order), [float(band_hz[0]), float(band_hz[1])], btype="bandstop", fs=float(rate_hz), output="sos")


def tf2sos(b, a) -> np.ndarray:
    """(b, a) → second-order sections."""
    return signal.tf2sos(np.asarray(b, float), np.asarray(a, float))


@dataclass(frozen=True)
class FilterFigures:
    """What a tremor filter does: attenuation (dB, positive) at tremor frequencies, the largest
    gain error below ``pass_hz`` (dB), group delay (ms) at slow frequencies, and the deepest notch (Hz)."""

    attenuation_db: dict
    passband_loss_db: float
    pass_hz: float
    group_delay_ms: dict
    notch_hz: float


def _freqz(sos, freqs_hz, rate_hz):
    _, h = signal.sosfreqz(sos, worN=np.asarray(freqs_hz, float), fs=rate_hz)
    return h


def _group_delay_s(sos, freqs_hz, rate_hz) -> np.ndarray:
    """−dφ/dω from the unwrapped phase of the frequency response, by a central difference."""
    f = np.asarray(freqs_hz, float)
    df = 1e-4 * rate_hz
    ph = np.unwrap(np.angle(_freqz(sos, np.concatenate([f - df, f + df]), rate_hz)).reshape(2, -1), axis=0)
    return -(ph[1] - ph[0]) / (2.0 * math.pi * 2.0 * df)


def filter_figures(sos, rate_hz: float, *, tremor_hz=(8.0, 10.0, 12.0), pass_hz: float = 2.0, delay_hz=(0.5, 1.0, 2.0)) -> FilterFigures:
    """Attenuation at ``tremor_hz``, loss below ``pass_hz``, group delay at ``delay_hz`` of a filter (SOS)."""
    sos = np.atleast_2d(np.asarray(sos, float))
    att = -20.0 * np.log10(np.abs(_freqz(sos, tremor_hz, rate_hz)))
    low = np.linspace(0.0, pass_hz, 401)
    loss = float(np.max(np.abs(20.0 * np.log10(np.abs(_freqz(sos, low, rate_hz))))))
    gd = _group_delay_s(sos, delay_hz, rate_hz) * 1e3
    grid = np.linspace(0.5, 0.5 * rate_hz - 0.5, 20001)
    notch = float(grid[np.argmin(np.abs(_freqz(sos, grid, rate_hz)))])
    return FilterFigures(dict(zip((float(f) for f in tremor_hz), (float(v) for v in att))), loss, float(pass_hz),
                         dict(zip((float(f) for f in delay_hz), (float(v) for v in gd))), notch)


class StreamingFilter:
    """A causal IIR filter, one sample in and one out, for any number of channels.

    Second-order sections in direct form II transposed. The state starts in
    steady state on the first sample (as if the hand had rested there), so
    switching the filter on does not make the master jump.

    Parameters
    ----------
    sos : (n_sections, 6) array
        E.g. ``tf2sos(*seed_bandstop(100.0))``.

    Examples
    --------
    >>> f = StreamingFilter(tf2sos(*seed_bandstop(100.0)))
    >>> out = [f.step(np.array([0.01]))[0] for _ in range(3)]   # a hand at rest stays at rest
    >>> np.round(out, 12).tolist()
    [0.01, 0.01, 0.01]
    """

    def __init__(self, sos):
        self.sos = np.atleast_2d(np.asarray(sos, float))
        self._zi_unit = signal.sosfilt_zi(self.sos)  # (n_sections, 2): the state for a unit step held forever
        self.state = None

    def reset(self, x0) -> None:
        """Start in steady state at ``x0`` (one value per channel)."""
        x0 = np.atleast_1d(np.asarray(x0, float))
        self.state = self._zi_unit[:, :, None] * x0[None, None, :]

    def step(self, x) -> np.ndarray:
        """Filter one sample (one value per channel) and return the filtered sample."""
        x = np.atleast_1d(np.asarray(x, float))
        if self.state is None:
            self.reset(x)
        y = x
        for k, (b0, b1, b2, _, a1, a2) in enumerate(self.sos):
            z = self.state[k]
            out = b0 * y + z[0]
            z[0] = b1 * y - a1 * out + z[1]
            z[1] = b2 * y - a2 * out
            y = out
        return y


def filter_causal(x, sos) -> np.ndarray:
    """:class:`StreamingFilter` over a whole record at once (``scipy.signal.sosfilt``), along axis 0."""
    x = np.asarray(x, float)
    sos = np.atleast_2d(np.asarray(sos, float))
    zi = signal.sosfilt_zi(sos)
    zi = zi.reshape(zi.shape + (1,) * (x.ndim - 1)) * x[:1]
    return signal.sosfilt(sos, x, axis=0, zi=zi)[0]


def filter_zero_phase(x, sos) -> np.ndarray:
    """Forwards and backwards (``scipy.signal.sosfiltfilt``) along axis 0: no delay, the magnitude squared."""
    x = np.asarray(x, float)
    if len(x) <= 3 * (2 * len(np.atleast_2d(sos)) + 1):
        raise ParameterError("zero_phase", f"{len(x)} samples are too few for the zero-phase filter", "filter a longer record, or drop {name}")
    return signal.sosfiltfilt(np.atleast_2d(np.asarray(sos, float)), x, axis=0)


class _Canceller:
    """An adaptive canceller's plumbing: the high-pass that keeps the voluntary motion out of the
    adaptation, applied alike to the input and to the regressors (filtered-reference LMS)."""

    def _init_prefilter(self, rate_hz: float, highpass_hz: float, highpass_order: int, n_ref: int) -> None:
        self.highpass_hz = float(highpass_hz)
        self.highpass_order = int(highpass_order)
        self._hp = signal.butter(self.highpass_order, self.highpass_hz, btype="highpass", fs=rate_hz, output="sos")
        self._n_ref = int(n_ref)

    def _reset_prefilter(self) -> None:
        self._hp_in = StreamingFilter(self._hp)
        self._hp_ref = StreamingFilter(self._hp)
        self._hp_in.reset([0.0])
        self._hp_ref.reset(np.zeros(self._n_ref))
        self._first = None

    def _prefiltered(self, x: float) -> float:
        if self._first is None:
            self._first = x  # start the high-pass at rest on the first sample: no start-up step
        return float(self._hp_in.step([x - self._first])[0])

    def _cancel(self, x: float, x_f: float, ref: np.ndarray) -> float:
        """One LMS step of the amplitude weights on the filtered reference; the input less the tremor estimate."""
        ref_f = self._hp_ref.step(ref)
        err = x_f - float(self.weights @ ref_f)
        self.weights += 2.0 * self.mu * err * ref_f
        return x - float(self.weights @ ref)

    def filter(self, x) -> np.ndarray:
        """``step`` over a record (one channel), from a fresh start."""
        self.reset()
        return np.array([self.step(v) for v in np.asarray(x, float).ravel()])


class WFLC(_Canceller):
    """Weighted-frequency Fourier linear combiner with a Fourier linear combiner (Riviere, Rader, Thakor 1998): one channel.

    A WFLC follows the tremor's frequency: one sine-cosine pair whose
    frequency ω is adapted by LMS along with its weights, on the high-passed
    input normalised to unit power (so the steps do not depend on the tremor's
    size). An FLC at that frequency then estimates the tremor itself, with
    amplitude weights adapted on the high-passed input against the equally
    high-passed regressors (filtered-reference LMS: the estimate keeps the
    unfiltered signal's own phase), and the estimate is subtracted: no delay for the voluntary motion, and a tremor that changes
    frequency is followed.

    Parameters
    ----------
    rate_hz : float
    f0_hz : float
        Starting frequency.
    band_hz : (float, float)
        The frequency is kept inside this band.
    mu_frequency, mu_frequency_weights : steps of the frequency and of the WFLC's own weights
    mu : step of the FLC's amplitude weights
    power_s : time constant of the power normalisation (s)
    highpass_hz, highpass_order : the pre-filter of the adaptation

    Examples
    --------
    >>> rate = 100.0
    >>> t = np.arange(0, 30, 1 / rate)
    >>> tremor = 1e-3 * np.sin(2 * np.pi * (9 * t + 0.05 * t * t))     # 9 Hz rising to 12 Hz
    >>> out = WFLC(rate).filter(0.05 * np.sin(2 * np.pi * 0.3 * t) + tremor)
    >>> late = t > 10
    >>> bool(np.std(out[late] - 0.05 * np.sin(2 * np.pi * 0.3 * t[late])) < 0.2 * np.std(tremor))
    True
    """

    def __init__(self, rate_hz: float, f0_hz: float = 10.0, band_hz=(6.0, 14.0), mu_frequency: float = 2e-3, mu_frequency_weights: float = 0.02,
                 mu: float = 0.05, power_s: float = 2.0, highpass_hz: float = 4.0, highpass_order: int = 4):
        self.rate_hz = check_rate(rate_hz, band_hz)
        self.f0_hz = float(f0_hz)
        self.band_hz = (float(band_hz[0]), float(band_hz[1]))
        self.mu_frequency = float(mu_frequency)
        self.mu_frequency_weights = float(mu_frequency_weights)
        self.mu = float(mu)
        self.power_s = float(power_s)
        self._init_prefilter(self.rate_hz, highpass_hz, highpass_order, 2)
        self.reset()

    def reset(self) -> None:
        self.omega = 2.0 * math.pi * self.f0_hz / self.rate_hz  # rad per sample
        self.weights = np.zeros(2)
        self._wf = np.zeros(2)
        self._phase_f = self._phase = 0.0
        self._power = 0.0
        self._reset_prefilter()

    @property
    def frequency_hz(self) -> float:
        """The tremor frequency followed now."""
        return self.omega * self.rate_hz / (2.0 * math.pi)

    def step(self, x: float) -> float:
        """One sample in, the sample with the tremor estimate removed out."""
        x = float(x)
        x_f = self._prefiltered(x)
        alpha = 1.0 / (self.power_s * self.rate_hz)
        self._power += alpha * (x_f * x_f - self._power)
        x_n = x_f / (math.sqrt(2.0 * self._power) + 1e-300)  # unit amplitude for a pure tone
        self._phase_f += self.omega
        r = np.array([math.sin(self._phase_f), math.cos(self._phase_f)])
        e = x_n - float(self._wf @ r)
        self.omega += 2.0 * self.mu_frequency * e * (self._wf[0] * r[1] - self._wf[1] * r[0])
        lo, hi = (2.0 * math.pi * f / self.rate_hz for f in self.band_hz)
        self.omega = min(max(self.omega, lo), hi)
        self._wf += 2.0 * self.mu_frequency_weights * e * r
        self._phase += self.omega
        return self._cancel(x, x_f, np.array([math.sin(self._phase), math.cos(self._phase)]))


@dataclass(frozen=True)
class HandMotion:
    """Simulated master-hand motion of one axis (m): ``voluntary + tremor``, with the tremor's frequency over time."""

    t_s: np.ndarray
    voluntary_m: np.ndarray
    tremor_m: np.ndarray
    tremor_hz: np.ndarray

    @property
    def position_m(self) -> np.ndarray:
        return self.voluntary_m + self.tremor_m


def simulate_hand_motion(duration_s: float = 60.0, rate_hz: float = 100.0, *, seed: int = 0, voluntary_rms_m: float = 0.01,
                         voluntary_hz: float = 1.5, tremor_rms_m: float = 3e-4, tremor_hz=(8.0, 12.0), amplitude_swing: float = 0.6,
                         frequency_period_s: float = 20.0) -> HandMotion:
    """Voluntary motion (white noise through a 4th-order low-pass at ``voluntary_hz``) plus tremor.

    The tremor's frequency sweeps the band ``tremor_hz`` smoothly (a sine of
    period ``frequency_period_s``; a band of one frequency gives a fixed
    tone); its amplitude swings by ±``amplitude_swing`` with a slow random
    envelope. RMS values are of the whole record.
    """
    rng = np.random.default_rng(seed)
    n = int(round(duration_s * rate_hz))
    t = np.arange(n) / rate_hz
    lp = signal.butter(4, voluntary_hz, fs=rate_hz, output="sos")
    vol = signal.sosfiltfilt(lp, rng.standard_normal(n + 400))[200:-200]
    vol *= voluntary_rms_m / np.std(vol)
    lo, hi = (float(v) for v in tremor_hz)
    f = 0.5 * (lo + hi) + 0.5 * (hi - lo) * np.sin(2 * np.pi * t / frequency_period_s + rng.uniform(0, 2 * np.pi))
    phase = 2 * np.pi * np.cumsum(f) / rate_hz
    env_lp = signal.butter(2, 0.3, fs=rate_hz, output="sos")
    env = signal.sosfiltfilt(env_lp, rng.standard_normal(n + 400))[200:-200]
    env = 1.0 + amplitude_swing * env / max(np.abs(env).max(), 1e-12)
    trem = env * np.sin(phase)
    trem *= tremor_rms_m / np.std(trem)
    return HandMotion(t, vol, trem, f)


@dataclass(frozen=True)
class FilterScore:
    """Tremor removed (share of its RMS, after ``skip_s``), the voluntary motion's delay (ms) and what remains of its error after that delay (m RMS)."""

    tremor_removed: float
    delay_ms: float
    voluntary_error_m: float
    residual_tremor_m: float


def score_filter(motion: HandMotion, output_m, *, rate_hz: float, skip_s: float = 5.0, band_hz=(6.0, 14.0), slow_hz: float = 3.0,
                 max_delay_s: float = 0.1) -> FilterScore:
    """How well ``output_m`` keeps the voluntary motion and removes the tremor.

    The residual tremor is the output's content in ``band_hz`` (a zero-phase
    band-pass; the voluntary motion has none there); the delay is the lag
    that best aligns the output's slow part (below ``slow_hz``) with the true
    voluntary motion.
    """
    y = np.asarray(output_m, float)
    keep = motion.t_s >= motion.t_s[0] + skip_s
    bp = signal.butter(4, band_hz, btype="bandpass", fs=rate_hz, output="sos")
    resid = signal.sosfiltfilt(bp, y)[keep]
    before = signal.sosfiltfilt(bp, motion.position_m)[keep]
    lag, err = slow_lag(motion.t_s, motion.voluntary_m, y, rate_hz=rate_hz, slow_hz=slow_hz, max_s=max_delay_s, keep=keep)
    return FilterScore(float(1.0 - np.std(resid) / np.std(before)), float(lag * 1e3), err, float(np.std(resid)))


def slow_lag(t_s, reference, output, *, rate_hz: float, slow_hz: float = 3.0, max_s: float = 0.1, step_s: float = 0.0005, keep=None):
    """The lag that best aligns ``output``'s slow part with ``reference``'s, and the RMS distance left at it.

    Both (N,) or (N, d) on ``t_s`` go through the same zero-phase low-pass below ``slow_hz`` (so only the
    output's own error is left); lags from −20 ms to ``max_s`` in steps of ``step_s`` (s; positive: the output
    late); the distance is over the samples ``keep`` (all by default), summed over columns.

    >>> t = np.arange(0, 10, 0.01); x = np.sin(2 * np.pi * 0.5 * t)
    >>> round(slow_lag(t, x, np.sin(2 * np.pi * 0.5 * (t - 0.03)), rate_hz=100.0)[0], 4)
    0.03
    """
    t = np.asarray(t_s, float)
    keep = np.ones(len(t), bool) if keep is None else np.asarray(keep, bool)
    lp = signal.butter(4, slow_hz, fs=rate_hz, output="sos")
    a = signal.sosfiltfilt(lp, np.asarray(reference, float).reshape(len(t), -1), axis=0)
    b = signal.sosfiltfilt(lp, np.asarray(output, float).reshape(len(t), -1), axis=0)
    lags = np.arange(-0.02, max_s, step_s)
    errs = [np.sqrt(np.mean(np.sum((b[keep] - np.column_stack([np.interp(t[keep] - lag, t, col) for col in a.T])) ** 2, axis=1)))
            for lag in lags]
    k = int(np.argmin(errs))
    return float(lags[k]), float(errs[k])

"""Motion profiles of seed 000 Fig. 12: the expected jaw angle θe on the drive clock.

Every profile is periodic with period ``1/frequency_hz``, swings between
``±amplitude_deg`` with a reversal at each extreme, and starts at θe = 0 on
an upward zero crossing (like ``amplitude·sin(2π f t)``), so whole cycles can
be chained without a jump (``mixed``).

==============  ===============================================================
``sine``        ``amplitude·sin(2π f t)``
``uniform``     constant-speed sweeps (triangle wave, speed 4·A·f/0.95), turns
                rounded by a constant deceleration over 10 % of each sweep
``accel``       uniformly accelerated sweeps: constant acceleration for the
                first half of each sweep, the opposite for the second half
``variable``    variable acceleration: minimum-jerk (quintic) sweeps, the
                rising sweep 35 % of the period, the falling one 65 %
``mixed``       uniform, accel, variable, sine in a row (seed Fig. 12 a–d),
                each a whole number of cycles, joined at a +amplitude reversal
                (at rest) so that angle and speed are continuous
==============  ===============================================================
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["PROFILES", "motion_profile", "profile_shape"]

PROFILES = ("sine", "uniform", "accel", "variable", "mixed")

_UNIFORM_BLEND = 0.10  # share of a sweep spent turning round in 'uniform'
_VARIABLE_RISE = 0.35  # share of the period spent rising in 'variable'


def _tri(phase):
    """Unit triangle wave: −1 at phase 0, +1 at phase 0.5."""
    p = np.mod(phase, 1.0)
    return np.where(p < 0.5, -1.0 + 4.0 * p, 3.0 - 4.0 * p)


def _tri_integral(phase):
    """Antiderivative (in phase) of :func:`_tri`, continuous and periodic (mean 0)."""
    p = np.mod(phase, 1.0)
    up = -p + 2.0 * p * p  # ∫0^p (−1 + 4s) ds
    down = (3.0 * p - 2.0 * p * p) - 1.0  # ∫0^0.5 + ∫0.5^p (3 − 4s) ds, zero at p = 1
    return np.where(p < 0.5, up, down)


def profile_shape(name: str, phase) -> np.ndarray:
    """Unit shape (−1 … +1) of a periodic profile at ``phase`` (cycles), −1 at phase 0."""
    p = np.asarray(phase, dtype=float)
    if name == "sine":
        return np.sin(2.0 * math.pi * (p - 0.25))  # = −cos(2πp), exact zero at the start
    if name == "uniform":
        # Box average of the triangle over a window b (in phase): straight where
        # the window misses the corners, a parabola (constant deceleration) across them.
        b = _UNIFORM_BLEND * 0.5
        shape = (_tri_integral(p + b / 2) - _tri_integral(p - b / 2)) / b
        return shape / (1.0 - b)  # peak of the averaged triangle is 1 − b: rescale to ±1
    if name == "accel":
        q = np.mod(p, 1.0)
        rising = q < 0.5
        u = np.where(rising, q / 0.5, (q - 0.5) / 0.5)
        s = np.where(u < 0.5, 2.0 * u * u, 1.0 - 2.0 * (1.0 - u) ** 2)  # bang-bang sweep 0→1
        return np.where(rising, -1.0 + 2.0 * s, 1.0 - 2.0 * s)
    if name == "variable":
        q = np.mod(p, 1.0)
        r = _VARIABLE_RISE
        rising = q < r
        u = np.where(rising, q / r, (q - r) / (1.0 - r))
        s = u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u)  # minimum-jerk sweep 0→1
        return np.where(rising, -1.0 + 2.0 * s, 1.0 - 2.0 * s)
    raise ValueError(f"unknown profile {name!r}; use one of {PROFILES}")


def _start_phase(name: str) -> float:
    """Phase of the upward zero crossing (the middle of the rising sweep)."""
    return 0.5 * _VARIABLE_RISE if name == "variable" else 0.25


def _peak_phase(name: str) -> float:
    """Phase of the +amplitude reversal (end of the rising sweep)."""
    return _VARIABLE_RISE if name == "variable" else 0.5


def motion_profile(
    name: str,
    *,
    duration_s: float,
    rate_hz: float = 1000.0,
    amplitude_deg: float = 30.0,
    frequency_hz: float = 0.47,
) -> tuple[np.ndarray, np.ndarray]:
    """Expected jaw angle θe of a seed Fig. 12 motion profile on the drive clock.

    Parameters
    ----------
    name : str
        One of :data:`PROFILES`.
    duration_s : float
        Length; samples at ``k / rate_hz`` for ``0 <= k / rate_hz < duration_s``.
    rate_hz : float
        Drive clock rate (1 kHz in the seed).
    amplitude_deg, frequency_hz : float
        Swing ±amplitude, cycles per second.

    Returns
    -------
    t_s, expected_deg : (N,) arrays

    Examples
    --------
    >>> t, th = motion_profile("sine", duration_s=1.0)
    >>> t.size, float(th[0])
    (1000, 0.0)
    """
    if name not in PROFILES:
        raise ValueError(f"unknown profile {name!r}; use one of: {', '.join(PROFILES)}")
    for label, v in (("duration_s", duration_s), ("rate_hz", rate_hz), ("frequency_hz", frequency_hz)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{label} must be > 0, got {v!r}")
    if not (math.isfinite(amplitude_deg) and amplitude_deg >= 0):
        raise ValueError(f"amplitude_deg must be >= 0, got {amplitude_deg!r}")
    n = int(math.ceil(duration_s * rate_hz - 1e-9))
    t = np.arange(n) / rate_hz
    if name != "mixed":
        phase = _start_phase(name) + frequency_hz * t
        return t, amplitude_deg * profile_shape(name, phase)
    # mixed: each part a whole number of cycles, joined at a +amplitude reversal where
    # every profile is at rest, so position and velocity are continuous.
    parts = ("uniform", "accel", "variable", "sine")
    cycles = duration_s * frequency_hz
    per = max(1, int((cycles - 0.25) // 4))
    out = np.empty(n)
    first_end = (per + _peak_phase(parts[0]) - _start_phase(parts[0])) / frequency_hz
    bounds = [0.0] + [first_end + i * per / frequency_hz for i in range(len(parts) - 1)] + [math.inf]
    for i, part in enumerate(parts):
        sel = (t >= bounds[i]) & (t < bounds[i + 1])
        phase0 = _start_phase(part) if i == 0 else _peak_phase(part)
        phase = phase0 + frequency_hz * (t[sel] - bounds[i])
        out[sel] = amplitude_deg * profile_shape(part, phase)
    return t, out

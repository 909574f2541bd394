"""Motor→jaw transmission: its gain from a drive-side and a jaw-side angle, and its time lag.

The lag (:class:`TransmissionLag`) is what the angle method of clock sync
cannot tell from a clock offset: given by the lab, or bounded by the instrument
class (:func:`instrument_class_lag`) when nothing better is known.

The MRD importer (:mod:`jawgauge.importers.mrd`) uses it to make a spindle
encoder jaw-equivalent (docs/README.md: the encoder angle divided by the nominal
transmission ratio) when the ratio is not in the data.

Examples
--------
>>> import numpy as np
>>> r = estimate_transmission(np.array([0., 1, 2, 3, 2, 1, 0]), np.array([0., -.9, -1.8, -2.7, -1.8, -.9, 0]))
>>> round(r.jaw_per_motor, 3)
-0.9
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import uniform_filter1d

__all__ = ["Transmission", "estimate_transmission", "TransmissionLag", "second_order_lag_s", "instrument_class_lag"]


@dataclass(frozen=True)
class Transmission:
    """Motor (spindle) → jaw gain estimated from data.

    ``jaw_per_motor`` is the gain g of ``jaw ≈ g·spindle + offset`` (dimensionless,
    negative when the jaw turns the other way); ``ratio`` = 1/g is the nominal
    transmission ratio by which the spindle angle is divided to make it
    jaw-equivalent (docs/README.md).
    """

    jaw_per_motor: float
    offset_deg: float
    loop_half_width_deg: float
    std_jaw_per_motor: float
    plain_jaw_per_motor: float
    residual_rms_deg: float
    n_samples: int
    method: str

    @property
    def ratio(self) -> float:
        """The nominal transmission ratio 1/g."""
        return 1.0 / self.jaw_per_motor


def estimate_transmission(motor_deg, jaw_deg, *, window_samples: int = 51, still_quantile: float = 0.2) -> Transmission:
    """Estimate the motor→jaw gain g from ``jaw ≈ g·motor + c + h·sign(motor velocity)``.

    The direction term ``h`` absorbs the direction-dependent loop (backlash,
    friction, cable stretch under load) that would otherwise bias a plain
    regression; samples where the motor is nearly still (the slowest
    ``still_quantile`` of speeds, around reversals, where the loop is being
    traversed) are left out. The plain regression ``jaw ≈ g·motor + c`` over all
    samples is returned beside it as a cross-check.

    Parameters
    ----------
    motor_deg, jaw_deg : ndarray
        The drive-side and jaw angles, same length, in degrees.
    window_samples : int
        Moving-average length for the velocity sign (odd; 51 ms at 1 kHz).
    still_quantile : float
        Share of the slowest samples left out (0–1).
    """
    motor = np.asarray(motor_deg, dtype=float)
    jaw = np.asarray(jaw_deg, dtype=float)
    if motor.shape != jaw.shape or motor.ndim != 1 or len(motor) < 3:
        raise ValueError("motor_deg and jaw_deg must be 1-D arrays of equal length >= 3")
    A_plain = np.c_[motor, np.ones_like(motor)]
    plain = np.linalg.lstsq(A_plain, jaw, rcond=None)[0]
    v = uniform_filter1d(np.gradient(motor), size=min(window_samples, len(motor)), mode="nearest")
    speed = np.abs(v)
    keep = speed > np.quantile(speed, still_quantile)
    if keep.sum() < 3 or np.ptp(motor[keep]) == 0:
        keep = np.ones_like(motor, dtype=bool)
    A = np.c_[motor, np.ones_like(motor), np.sign(v)][keep]
    coef, *_ = np.linalg.lstsq(A, jaw[keep], rcond=None)
    r = jaw[keep] - A @ coef
    dof = max(len(r) - 3, 1)
    cov = np.linalg.pinv(A.T @ A) * (r @ r / dof)
    return Transmission(
        jaw_per_motor=float(coef[0]),
        offset_deg=float(coef[1]),
        loop_half_width_deg=float(abs(coef[2])),
        std_jaw_per_motor=float(np.sqrt(max(cov[0, 0], 0.0))),
        plain_jaw_per_motor=float(plain[0]),
        residual_rms_deg=float(np.sqrt(np.mean(r**2))),
        n_samples=int(keep.sum()),
        method=(
            "least squares jaw_deg = g*spindle_deg + c + h*sign(spindle velocity, "
            f"{window_samples}-sample mean) on the {100 * (1 - still_quantile):.0f}% of samples where the spindle moves fastest; "
            "the direction term h absorbs the direction-dependent loop"
        ),
    )


# ------------------------------------------------------------------ transmission lag
@dataclass(frozen=True)
class TransmissionLag:
    """How far the jaw runs behind the motor in time, and how well that is known.

    The angle method of :mod:`jawgauge.calibration.timesync` measures the
    clock offset *minus* this lag (the two are indistinguishable for motion
    far below the cable's mode); ``lag_s`` is what sync adds back and
    ``sigma_s`` goes into its ``offset_sigma_s``.

    ``source`` says where the number comes from: ``"given"`` (``--lag-s``, a
    lab's own measurement), ``"trigger"`` (a triggered run's
    ``apparent_transmission_lag_s``, passed as given) or ``"instrument class"``
    (nothing known: ``lag_s = 0``, the lag lies in ``bound_s`` and ``sigma_s`` is
    the RMS error of not correcting a lag spread uniformly over it).
    """

    lag_s: float
    sigma_s: float
    source: str
    bound_s: tuple = (float("nan"), float("nan"))

    @property
    def known(self) -> bool:
        """Whether the lag was measured (given), not only bounded by the instrument class."""
        return self.source != "instrument class"


def second_order_lag_s(natural_hz: float, damping_ratio: float, frequency_hz: float = 0.0) -> float:
    """Group delay of a second-order lag (a jaw on an elastic cable) at ``frequency_hz``.

    At low frequency it is ``2ζ/ωn`` (= viscous load / cable stiffness), the
    constant delay that a clock offset cannot be told from.

    Examples
    --------
    >>> round(second_order_lag_s(25.0, 0.5) * 1e3, 3)
    6.366
    """
    w = 2.0 * np.pi * natural_hz
    if frequency_hz <= 0:
        return float(2.0 * damping_ratio / w)
    r = frequency_hz / natural_hz
    # d(phase)/dω of ωn²/(s² + 2ζωn·s + ωn²)
    return float(2.0 * damping_ratio * (1 + r * r) / (w * ((1 - r * r) ** 2 + (2 * damping_ratio * r) ** 2)))


def instrument_class_lag(min_natural_hz: float = 5.0, max_damping_ratio: float = 1.0, max_lead_s: float = 0.010) -> TransmissionLag:
    """The lag bound of the worst plausible cable of an instrument class, when nothing better is known.

    A cable whose jaw mode is no slower than ``min_natural_hz`` and no more
    damped than ``max_damping_ratio`` lags by at most ``L = 2ζ/ωn``
    (:func:`second_order_lag_s`). A direction-dependent loop that is not a
    pure play (stretch under load, hysteresis) can make the jaw *appear* to
    lead the motor: up to ``max_lead_s``. The lag is not corrected
    (``lag_s = 0``); the lag lies in ``[a, b] = [−max_lead_s, L]`` and
    ``sigma_s = max(|a|, b)/√3``, the RMS error of not correcting a lag spread
    uniformly over ``[0, max(|a|, b)]`` (at least the RMS over ``[a, b]``), so
    the error never exceeds ``√3·σ``.

    The defaults span the cables of cable-driven surgical jaws: stiff ones
    ring near 50–100 Hz, real da Vinci tools show apparent modes of 3–6 Hz
    (slower than 5 Hz is a different class: pass its bound). The 10 ms lead
    was chosen on the MRD tool 4 runs 00, 09, 22, 41 (apparent lags −6.6 to
    +4.3 ms between jaw and spindle encoder on one clock).

    Examples
    --------
    >>> b = instrument_class_lag()
    >>> [round(v * 1e3, 2) for v in b.bound_s], round(b.sigma_s * 1e3, 2)
    ([-10.0, 63.66], 36.76)
    """
    if min_natural_hz <= 0 or max_damping_ratio < 0 or max_lead_s < 0:
        raise ValueError("the instrument class needs min_natural_hz > 0, max_damping_ratio >= 0 and max_lead_s >= 0")
    a, b = -float(max_lead_s), second_order_lag_s(min_natural_hz, max_damping_ratio)
    return TransmissionLag(0.0, float(max(-a, b) / np.sqrt(3.0)), "instrument class", (a, float(b)))

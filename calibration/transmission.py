"""Motor→jaw transmission gain from a drive-side and a jaw-side angle.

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

__all__ = ["Transmission", "estimate_transmission"]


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

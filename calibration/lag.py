"""The transmission lag from the drive's own streams: a measured torque and the cable's compliance.

Without a trigger, the angle method of clock sync (:mod:`jawgauge.calibration.timesync`)
measures the clock offset minus the jaw's lag behind the motor. For motion far
below the cable's mode that lag is the cable's stretch: the jaw-side loads
(viscous, inertial) pull on the cable, the cable stretches by ``torque ×
compliance``, and the jaw runs behind the motor by that stretch. A drive that
records the torque it puts into the cable (the MRD bench's spindle Futek,
``drive.csv`` ``spindle_torque_Nm``) therefore carries the lag: subtract the
stretch from the motor angle (:func:`stretch_corrected_motor`) and the angle
method sees a jaw that no longer lags. The lag is the difference of the two
fits' offsets on the same frames (:func:`lag_from_torque`).

The compliance (jaw-equivalent degrees of stretch per N·m) is either given
(a lab's measurement, or ``(180/π)/K`` from a known drum→jaw stiffness ``K``)
or identified on a run where the jaw angle is on the drive clock (the jaw
encoder of a bench, a triggered run): :func:`identify_compliance`; or, with
nothing known, from the camera's own angles with the lag left free
(:func:`identify_compliance_from_frames`; it refuses where the torque only
follows the speed).

What the stretch does not explain is the model's error, stated in the lag's σ:

* a share of the drive-side torque loads the drum and the idlers, which do not
  stretch the whole span to the jaw (``model_fraction`` of the correction:
  0.3 by default, the idlers' share of the seed instrument's viscous load is
  29 %);
* a loop that is not a cable stretch (friction hysteresis, a play that changes
  with load): ``model_floor_s``, 15 ms by default (chosen on the MRD tool 4
  runs 00, 09, 22, 41; 0 for a pure cable).

The cable's ringing in the motor current is not used: on the simulator it
does not reach the current above the controller's dither, on stiff or soft
cables (docs/sync.md).

Examples
--------
>>> import numpy as np
>>> t = np.arange(0, 20, 1e-3)
>>> m = 30 * np.sin(2 * np.pi * 0.3 * t)
>>> tau = 0.02 * np.gradient(m, t) / 60 + 0.01 * np.sin(2 * np.pi * 1.7 * t)  # viscous + another load
>>> jaw = 0.9 * (m - 40.0 * tau)                                               # 40 deg/N·m of stretch
>>> c = identify_compliance(m, jaw, tau)
>>> round(c.deg_per_Nm, 2)
40.0
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import uniform_filter1d

from .timesync import SyncConfig, SyncResult, estimate_clock_sync
from .transmission import TransmissionLag

#: defaults of the torque route (see :class:`TorqueLagConfig`): the share of the correction that may load pulleys
#: before the jaw, the allowance for a lag that is no cable stretch (s), the torque's centred smoothing (s)
MODEL_FRACTION = 0.3
MODEL_FLOOR_S = 0.015
TORQUE_SMOOTHING_S = 0.025

__all__ = ["Compliance", "TorqueLag", "TorqueLagConfig", "identify_compliance", "identify_compliance_from_frames", "stretch_corrected_motor", "lag_from_torque", "sync_with_torque_lag"]


@dataclass(frozen=True)
class Compliance:
    """The cable's stretch per N·m of drive-side torque (jaw-equivalent degrees per N·m), with its 1-σ.

    ``source``: ``"given"``, ``"encoders"`` (identified on a run with the jaw
    angle on the drive clock) or ``"frames"`` (from the camera's angles:
    :func:`identify_compliance_from_frames`).
    """

    deg_per_Nm: float
    sigma_deg_per_Nm: float
    source: str = "given"
    n_samples: int = 0

    def __post_init__(self):
        if not math.isfinite(self.deg_per_Nm) or not (self.sigma_deg_per_Nm >= 0):
            raise ValueError(f"a compliance needs a finite deg_per_Nm and sigma_deg_per_Nm >= 0, not {self.deg_per_Nm!r} ± {self.sigma_deg_per_Nm!r}")

    @classmethod
    def from_stiffness(cls, stiffness_Nm_per_rad: float, rel_sigma: float = 0.0) -> "Compliance":
        """The compliance of a drum→jaw stiffness ``K`` (N·m/rad, jaw-equivalent) known to ``rel_sigma``."""
        if not (stiffness_Nm_per_rad > 0) or not (rel_sigma >= 0):
            raise ValueError(f"need stiffness_Nm_per_rad > 0 and rel_sigma >= 0, not {stiffness_Nm_per_rad!r}, {rel_sigma!r}")
        b = math.degrees(1.0) / float(stiffness_Nm_per_rad)
        return cls(b, b * float(rel_sigma), "given")

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class TorqueLag:
    """The lag the torque's stretch explains (:func:`lag_from_torque`), its σ and the parts of that σ (seconds).

    ``lag_s`` = offset(stretch-corrected motor) − offset(motor) of the angle
    method on the same frames; ``sigma_s`` = the compliance's part
    (``|lag|·σ_b/b``), the model's part (``(model_fraction·|lag| +
    model_floor_s)/√3``, a uniform error up to that allowance) and the
    corrected fit's own σ (``fit_sigma_s``: the torque's noise enters through
    it) in quadrature.
    """

    lag_s: float
    sigma_s: float
    compliance_sigma_s: float
    model_sigma_s: float
    fit_sigma_s: float
    compliance: Compliance
    torque_column: str
    model_fraction: float
    model_floor_s: float

    def transmission_lag(self) -> TransmissionLag:
        """As the :class:`~jawgauge.calibration.transmission.TransmissionLag` sync adds back (source ``"<column> × compliance"``)."""
        return TransmissionLag(self.lag_s, self.sigma_s, f"drive streams: {self.torque_column}")

    def sigma_parts(self) -> dict:
        """The parts of ``sigma_s`` by the names of :func:`~jawgauge.calibration.timesync.offset_sigma_budget`, seconds."""
        return {"lag_model": self.model_sigma_s, "compliance": self.compliance_sigma_s, "lag_fit": self.fit_sigma_s}

    def to_json(self) -> dict:
        d = dataclasses.asdict(self)
        d["compliance"] = self.compliance.to_json()
        return d


@dataclass(frozen=True)
class TorqueLagConfig:
    """How :func:`sync_with_torque_lag` takes the lag from a drive.csv torque column (the front door's ``sync --cable-compliance``).

    ``model_floor_s`` 15 ms: chosen on the MRD tool 4 runs 00, 09, 22, 41,
    whose angle-method errors the spindle torque's stretch leaves up to 15 ms
    (run 00); 0 for an instrument whose lag is a pure cable stretch.
    """

    compliance: Compliance
    torque_column: str = "spindle_torque_Nm"
    model_fraction: float = MODEL_FRACTION
    model_floor_s: float = MODEL_FLOOR_S
    torque_smoothing_s: float = TORQUE_SMOOTHING_S

    def __post_init__(self):
        if self.torque_column not in ("spindle_torque_Nm", "load_torque_Nm"):
            raise ValueError(f"torque_column must be spindle_torque_Nm or load_torque_Nm, not {self.torque_column!r}")

    def lag_options(self) -> dict:
        """The keyword arguments of :func:`lag_from_torque`."""
        return {"model_fraction": self.model_fraction, "model_floor_s": self.model_floor_s,
                "torque_smoothing_s": self.torque_smoothing_s, "torque_column": self.torque_column}


def identify_compliance(motor_deg, jaw_deg, torque_Nm, *, exclusion_travel_deg: float = 6.0, reversal_threshold_deg: float = 0.05,
                        n_blocks: int = 5, t_s=None, min_independent_share: float = 0.05) -> Compliance:
    """The stretch per N·m from ``jaw ≈ g·(motor − b·torque) + c + h·direction`` on one clock.

    ``motor_deg``, ``jaw_deg`` and ``torque_Nm`` must be sampled at the same
    instants (a bench's jaw encoder, or a jaw angle already synced by
    trigger). The direction term absorbs the play. Samples within
    ``exclusion_travel_deg`` of motor travel after a reversal are left out:
    there the play is crossed and the jaw sticks until it breaks away, so the
    torque does not stretch the cable to the jaw (6° was chosen on the
    simulated seed instrument, 3° of clearance: at 3° of exclusion the
    compliance comes out 2.3× too large, from 6° on within 7 %). The σ is the
    spread of ``b`` over ``n_blocks`` contiguous blocks of the run
    (``std/√n_blocks``), which holds the model's errors that change along the
    run (a stiffness that depends on the load), not only the noise.

    Parameters
    ----------
    motor_deg, jaw_deg : ndarray
        Jaw-equivalent motor angle and the jaw angle, degrees, same length.
    torque_Nm : ndarray
        The drive-side torque into the cable, N·m.
    t_s : ndarray, optional
        The samples' times. Given, the fit also has a free lag term
        ``L·g·motor velocity``, so that a jaw angle on a clock known only up to
        the transmission lag (an angle-method sync) still gives the
        compliance, from the torque's changes that do not follow the speed
        (:func:`identify_compliance_from_frames`).
    min_independent_share : float
        With ``t_s``: refuse (ValueError) when the part of the torque that
        follows neither the speed nor the direction is smaller than this
        share of it (its RMS): the compliance then rests on noise.
    """
    from .timesync import reversal_travel

    m, j, tau = (np.asarray(a, dtype=float) for a in (motor_deg, jaw_deg, torque_Nm))
    if not (m.shape == j.shape == tau.shape) or m.ndim != 1 or len(m) < 20 * n_blocks:
        raise ValueError(f"motor_deg, jaw_deg and torque_Nm must be 1-D of equal length >= {20 * n_blocks}")
    if not (np.all(np.isfinite(m)) and np.all(np.isfinite(j)) and np.all(np.isfinite(tau))):
        raise ValueError("motor_deg, jaw_deg and torque_Nm must be finite (drop the samples without a jaw angle first)")
    direction, travel = reversal_travel(m, reversal_threshold_deg)
    keep = (direction != 0) & (travel > exclusion_travel_deg)
    if keep.sum() < 20 * n_blocks or np.std(tau[keep]) == 0:
        raise ValueError(f"too few samples beyond {exclusion_travel_deg:g}° of travel after a reversal, or a torque that does not "
                         "change there: the compliance cannot be identified from this run")

    cols = [m, np.ones_like(m), direction, tau]
    if t_s is not None:
        t = np.asarray(t_s, dtype=float)
        if t.shape != m.shape:
            raise ValueError(f"t_s must have one time per sample ({m.size}), not shape {t.shape}")
        cols.append(np.gradient(m, t))

    def fit(sel):
        A = np.c_[tuple(cols)][sel]
        coef = np.linalg.lstsq(A, j[sel], rcond=None)[0]
        return -coef[3] / coef[0]

    if t_s is not None:
        # with a free lag term the compliance rests on the torque's part that does not follow the speed
        others = np.c_[tuple(cols[:3] + cols[4:])][keep]
        t_perp = tau[keep] - others @ np.linalg.lstsq(others, tau[keep], rcond=None)[0]
        if np.std(t_perp) < min_independent_share * np.std(tau[keep]):
            raise ValueError(f"the torque follows the motor's speed and direction (only {np.std(t_perp) / np.std(tau[keep]):.1%} of it does not, "
                             f"< {min_independent_share:.0%}): with the lag free, the compliance cannot be identified from this run")
    b = fit(keep)
    edges = np.linspace(0, len(m), n_blocks + 1).astype(int)
    idx = np.arange(len(m))
    blocks = [fit(keep & (idx >= lo) & (idx < hi)) for lo, hi in zip(edges[:-1], edges[1:]) if np.sum(keep[lo:hi]) >= 20]
    sd = float(np.std(blocks, ddof=1) / math.sqrt(len(blocks))) if len(blocks) >= 2 else float("inf")
    return Compliance(float(b), sd, "encoders" if t_s is None else "frames", int(keep.sum()))


def identify_compliance_from_frames(t_cam_s, theta_deg, ok, drive_t_s, motor_angle_deg, torque_Nm, sync: SyncResult, *,
                                    torque_smoothing_s: float = TORQUE_SMOOTHING_S, **options) -> Compliance:
    """The compliance from the camera's own angles, when nothing else gives it.

    The frames are put on the drive clock by an angle-method ``sync`` (known
    up to the transmission lag), the motor angle and the torque (smoothed as
    in :func:`lag_from_torque`) are interpolated there, and
    :func:`identify_compliance` is fitted with a free lag term: the compliance
    comes from the torque's changes that do not follow the speed (friction
    breakaway, inertia, a load that changes), and cannot be identified where
    the torque only follows the speed (a ValueError then, or a large σ).
    ``options`` go to :func:`identify_compliance`.
    """
    tc, th = np.asarray(t_cam_s, dtype=float), np.asarray(theta_deg, dtype=float)
    okm = np.isfinite(th) if ok is None else (np.asarray(ok, dtype=bool) & np.isfinite(th))
    td = np.asarray(drive_t_s, dtype=float)
    tau = _smoothed_torque(td, torque_Nm, torque_smoothing_s)
    t_drive = tc[okm] * (1 + sync.drift_ppm * 1e-6) + sync.offset_s
    inside = (t_drive >= td[0]) & (t_drive <= td[-1])
    t_drive = t_drive[inside]
    m = np.interp(t_drive, td, np.asarray(motor_angle_deg, dtype=float))
    return identify_compliance(m, th[okm][inside], np.interp(t_drive, td, tau), t_s=t_drive, **options)


def _smoothed_torque(drive_t_s: np.ndarray, torque_Nm, smoothing_s: float) -> np.ndarray:
    """The torque's centred moving average over ``smoothing_s`` (centred: it adds no lag); as it is below two samples."""
    tau = np.asarray(torque_Nm, dtype=float)
    n = int(round(smoothing_s / float(np.median(np.diff(drive_t_s))))) if smoothing_s > 0 and tau.size > 1 else 0
    return uniform_filter1d(tau, size=n, mode="nearest") if n > 1 else tau


def stretch_corrected_motor(motor_angle_deg, torque_Nm, compliance_deg_per_Nm: float):
    """The motor angle minus the cable's stretch: where the jaw would be without the cable's lag (jaw-equivalent degrees).

    >>> stretch_corrected_motor(np.array([1.0, 2.0]), np.array([0.0, 0.01]), 30.0).round(3).tolist()
    [1.0, 1.7]
    """
    return np.asarray(motor_angle_deg, dtype=float) - float(compliance_deg_per_Nm) * np.asarray(torque_Nm, dtype=float)


def lag_from_torque(t_cam_s, theta_deg, ok, drive_t_s, motor_angle_deg, torque_Nm, compliance: Compliance, *,
                    sigma_deg=None, config: SyncConfig = SyncConfig(), model_fraction: float = MODEL_FRACTION,
                    model_floor_s: float = MODEL_FLOOR_S, torque_smoothing_s: float = TORQUE_SMOOTHING_S,
                    torque_column: str = "spindle_torque_Nm") -> TorqueLag:
    """The jaw's lag behind the motor that the measured torque's stretch explains, with its σ.

    Runs the angle method twice on the same frames: against the motor angle
    and against :func:`stretch_corrected_motor`. The offsets differ by the lag
    the stretch makes (the jaw lags the motor: the plain fit sees the drive
    clock early by it).

    Parameters
    ----------
    t_cam_s, theta_deg, ok, drive_t_s, motor_angle_deg, sigma_deg :
        As :func:`~jawgauge.calibration.timesync.estimate_clock_sync`.
    torque_Nm : (M,) array
        The drive-side torque on the drive clock, N·m.
    compliance : Compliance
    model_fraction : float
        Share of the correction that may be wrong because part of the torque
        loads pulleys before the jaw (0–1).
    model_floor_s : float
        An absolute allowance for a lag that is no cable stretch, seconds
        (15 ms: see :class:`TorqueLagConfig`; 0 for a pure cable).
    torque_smoothing_s : float
        Length of the centred moving average the torque is smoothed with
        before it corrects the motor angle (centred: it adds no lag). A
        sensor's noise × compliance would otherwise make the corrected motor
        noisier than the encoder (1 mN·m × 30°/N·m = 0.03°); 25 ms keeps the
        stretch's changes after a reversal (tens of ms).
    """
    if not (0 <= model_fraction <= 1) or not (model_floor_s >= 0):
        raise ValueError(f"need 0 <= model_fraction <= 1 and model_floor_s >= 0, not {model_fraction!r}, {model_floor_s!r}")
    tau = np.asarray(torque_Nm, dtype=float)
    td = np.asarray(drive_t_s, dtype=float)
    if tau.shape != np.shape(motor_angle_deg) or not np.all(np.isfinite(tau)):
        raise ValueError(f"{torque_column}: needs one finite value per drive sample ({np.shape(motor_angle_deg)[0]}), "
                         f"has shape {tau.shape}" + ("" if np.all(np.isfinite(tau)) else " with non-finite values"))
    tau = _smoothed_torque(td, tau, torque_smoothing_s)
    cfg = dataclasses.replace(config, method="angle", transmission_lag_s=0.0, transmission_lag_sigma_s=0.0)
    plain = estimate_clock_sync(t_cam_s, theta_deg, ok, drive_t_s, motor_angle_deg, sigma_deg, config=cfg)
    corrected = estimate_clock_sync(t_cam_s, theta_deg, ok, drive_t_s,
                                    stretch_corrected_motor(motor_angle_deg, tau, compliance.deg_per_Nm), sigma_deg, config=cfg)
    lag = float(corrected.offset_ref_s - plain.offset_ref_s)
    rel = compliance.sigma_deg_per_Nm / abs(compliance.deg_per_Nm) if compliance.deg_per_Nm != 0 else float("inf")
    s_comp = abs(lag) * rel
    s_model = (model_fraction * abs(lag) + model_floor_s) / math.sqrt(3.0)
    s_fit = float(corrected.clock_offset_ref_sigma_s)
    return TorqueLag(lag, float(math.sqrt(s_comp**2 + s_model**2 + s_fit**2)), float(s_comp), float(s_model), s_fit, compliance, torque_column,
                     float(model_fraction), float(model_floor_s))


def sync_with_torque_lag(t_cam_s, theta_deg, ok, drive_t_s, motor_angle_deg, torque_Nm, compliance: Compliance, *,
                         sigma_deg=None, config: SyncConfig = SyncConfig(), **lag_options) -> tuple[SyncResult, TorqueLag]:
    """Angle-method sync with the lag of :func:`lag_from_torque` added back; its σ goes into ``offset_sigma_s``.

    ``transmission_lag_source`` is ``"drive streams: <torque column>"``. The
    stretch follows the load along the run, so only what it does not explain
    may change: ``config.lag_change_s`` defaults to ``model_floor_s`` here (a
    lag changing during the run fakes a drift; see
    :class:`~jawgauge.calibration.timesync.SyncConfig`).
    """
    if config.transmission_lag_s is not None:
        raise ValueError(f"config already gives transmission_lag_s = {config.transmission_lag_s!r}: take the lag either "
                         "from it or from the torque, not both")
    est = lag_from_torque(t_cam_s, theta_deg, ok, drive_t_s, motor_angle_deg, torque_Nm, compliance,
                          sigma_deg=sigma_deg, config=config, **lag_options)
    tl = est.transmission_lag()
    change = config.lag_change_s if config.lag_change_s is not None else est.model_floor_s
    cfg = dataclasses.replace(config, method="angle", transmission_lag_s=tl.lag_s, transmission_lag_sigma_s=tl.sigma_s,
                              transmission_lag_source=tl.source, lag_change_s=change)
    return estimate_clock_sync(t_cam_s, theta_deg, ok, drive_t_s, motor_angle_deg, sigma_deg, config=cfg), est

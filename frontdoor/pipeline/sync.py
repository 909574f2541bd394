"""The front door's ``sync``: a recording's frames → measured angles → clock fit → ``jaw.csv`` and ``sync.json``.

The estimators are :mod:`jawgauge.calibration.timesync`'s; this step loads the
recording, takes the angles from a ``jawgauge measure`` CSV (or measures the
frames now with :mod:`jawgauge.vision.measure`), joins them to frames.csv by
frame number, fits the clock and writes the two files, each whole or not at
all (docs/sync.md: sync adds ``jaw.csv`` and ``sync.json`` and touches
nothing else).

Examples
--------
>>> import tempfile, pathlib
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> sync_recording(folder / "missing")
Traceback (most recent call last):
...
jawgauge.io.InputError: .../missing: the recording folder does not exist. Fix: ...
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..angles import read_angles_csv
from ..calibration.timesync import OFFSET_SIGMA_PARTS, OffsetSigmaBudget, SyncConfig, SyncResult, estimate_clock_sync, offset_sigma_budget, synced_jaw
from ..io import InputError, atomic_write_bytes, format_csv, write_json
from ..recording import JAW_FILE, SYNC_FILE, Recording, load_jaw, load_recording
from ..report import JsonReport, Unpacks

__all__ = ["SyncRun", "SyncReport", "sync_recording", "measure_angles", "join_angles", "synced_recording", "with_measured_jaw", "write_sync_rrd", "LAG_FIX_FLAGS", "offset_sigma_warning"]

#: the flags that lift the lag's limit, as sync.json's lag_warning and the summary line name them (timesync.LAG_FIX_NAMES)
LAG_FIX_FLAGS = {"method": "--method trigger", "lag_s": "--lag-s S", "lag_sigma": "--lag-sigma-s", "compliance": "--cable-compliance",
                 "compliance_sigma": "--cable-compliance-sigma"}

#: what sync.json says about the two columns of jaw.csv beside the numbers
JAW_ZERO_OFFSET_NOTE = ("jaw.csv jaw_angle_deg = vision theta_deg + jaw_zero_offset_deg: unscaled vision angle, "
                        "zero set so the jaw is centred on the motor angle in normal motion (up/down offsets split evenly)")
SIGMA_NOTE = ("jaw.csv sigma_deg is the vision 1-sigma per frame (the fit's residual RMS where the frame has none); "
              "clock uncertainty is not included")


@dataclass(frozen=True, eq=False)
class SyncReport(JsonReport):
    """``sync.json`` as :func:`sync_recording` wrote it: the clock part (:meth:`SyncResult.to_json`) and the recording's keys."""


@dataclass(frozen=True, eq=False)
class SyncRun(Unpacks):
    """What :func:`sync_recording` did: the fitted clock (``result``) and the ``sync.json`` it wrote (``report``).

    It unpacks as ``(result, report)``, the pair the step returned before it had a type.
    """

    result: SyncResult
    report: SyncReport

    def to_json(self) -> dict:
        """sync.json."""
        return self.report.to_json()

    def trust_warning(self) -> str:
        """What the summary line adds when the offset is not trusted to its σ or not assured to the target ("" else).

        The same words for ``jawgauge sync`` and each row of ``jawgauge batch sync``, worded with the flags.
        """
        if self.result.lag_limited:
            return f"NOT TRUSTED beyond the lag bound: {self.result.lag_warning(LAG_FIX_FLAGS)}"
        warning = self.report["offset_sigma_warning"]
        return f"OFFSET NOT ASSURED to the target: {warning}" if warning else ""


def sync_recording(recording, out_path=None, *, force: bool = False, angles=None, config: SyncConfig = SyncConfig(),
                   measure_config=None, torque_lag=None) -> SyncRun:
    """Sync a recording folder: write ``jaw.csv`` (drive clock) and ``sync.json``.

    Parameters
    ----------
    recording : path-like or Recording
        A ``jawgauge-recording/1`` folder with frames.csv.
    out_path : path-like, optional
        Folder for jaw.csv and sync.json; default the recording folder itself
        (the contract: sync adds those two files and touches nothing else).
    force : bool
        Replace an existing jaw.csv / sync.json (otherwise refuse).
    angles : path-like, optional
        A ``jawgauge measure`` CSV; default ``RECORDING/angles.csv`` when it
        exists, else the frames are measured now (vision.measure).
    config : SyncConfig
    measure_config : vision.measure.MeasureConfig, optional
    torque_lag : calibration.lag.TorqueLagConfig, optional
        Angle method: take the transmission lag from a drive.csv torque
        column and the cable's compliance
        (:func:`jawgauge.calibration.lag.sync_with_torque_lag`); sync.json
        then holds the estimate under ``torque_lag``. Ignored, with a note,
        when the trigger is used.

    Returns
    -------
    SyncRun
        The fit (``result``) and the sync.json content that was written (``report``); unpacks as the pair.
    """
    rec = recording if isinstance(recording, Recording) else load_recording(recording)
    if rec.path is None:
        raise ValueError("the recording has no folder (load it with load_recording)")
    rec_path = Path(rec.path)
    out_dir = Path(out_path) if out_path is not None else rec_path
    jaw_out, sync_out = out_dir / JAW_FILE, out_dir / SYNC_FILE
    if rec.frames is None:
        raise InputError(rec_path / "frames.csv", "the recording has no camera frames to sync",
                         "add frames.csv with the frames (camera clock); a recording whose jaw.csv is already on the drive clock needs no sync")
    replaced = [p.name for p in (jaw_out, sync_out) if p.exists()]
    if replaced and not force:
        raise InputError(jaw_out if jaw_out.exists() else sync_out, f"{' and '.join(replaced)} already exist",
                         "pass --force to replace them (a jaw.csv from a jaw encoder would be lost), or --out elsewhere")
    ang, source, angle_source = _recording_angles(rec_path, angles, measure_config)
    theta, sigma, ok, agree = join_angles(rec.frames, ang, source)
    tc = np.asarray(rec.frames.t_s)
    sig_arg = sigma if np.isfinite(sigma[ok]).all() and ok.any() else None
    uses_trigger = config.method == "trigger" or (config.method == "auto" and rec.drive.trigger is not None)
    torque_est, notes = None, []
    tau = _torque_column(rec_path, rec, torque_lag) if torque_lag is not None and not uses_trigger else None
    try:
        if tau is not None:
            from ..calibration.lag import sync_with_torque_lag

            res, torque_est = sync_with_torque_lag(tc, theta, ok, rec.drive.t_s, rec.drive.motor_angle_deg, tau, torque_lag.compliance,
                                                   sigma_deg=sig_arg, config=config, **torque_lag.lag_options())
        else:
            if torque_lag is not None:
                notes.append("the torque's lag was not used: the trigger edges give the clock without any transmission lag")
            res = estimate_clock_sync(
                tc, theta, ok, rec.drive.t_s, rec.drive.motor_angle_deg, sigma_deg=sig_arg,
                trigger=rec.drive.trigger, frame=rec.frames.frame, exposure_s=rec.frames.exposure_s, config=config,
            )
    except ValueError as exc:
        raise InputError(rec_path, f"cannot sync the clocks: {exc}",
                         "check that the frames and drive.csv cover the same motion (the motor must move, with reversals and changing speed); "
                         "a soft cable whose lag swallows the strokes needs the camera trigger (drive.csv trigger column, --method trigger)") from None
    t_s, jaw_deg, sg = synced_jaw(tc, theta, ok, sig_arg, res)
    notes = list(res.notes) + notes
    if not agree:
        notes.append("angles time_s differ from frames.csv t_s; frames.csv times were used")
    if replaced:
        notes.append(f"replaced existing {', '.join(replaced)} (--force)")
    doc = res.to_json(LAG_FIX_FLAGS)
    doc["notes"] = notes
    if torque_est is not None:
        doc["torque_lag"] = torque_est.to_json()
    budget = offset_sigma_budget(res, torque_est.sigma_parts() if torque_est is not None else None)
    doc["offset_sigma_budget"] = budget.to_json()
    doc["offset_sigma_warning"] = offset_sigma_warning(budget) or None
    doc.update({
        "recording": str(rec_path),
        "angle_source": angle_source,
        "jaw_rows": int(t_s.size),
        "jaw_zero_offset_note": JAW_ZERO_OFFSET_NOTE,
        "sigma_note": SIGMA_NOTE,
    })
    jaw_bytes = format_csv({"t_s": t_s, "jaw_angle_deg": jaw_deg, "sigma_deg": sg},
                           {"t_s": "%.9f", "jaw_angle_deg": "%.6f", "sigma_deg": "%.6g"}).encode()
    _write_both(out_dir, doc, jaw_bytes)
    return SyncRun(res, SyncReport(doc))


def offset_sigma_warning(budget: OffsetSigmaBudget, names=LAG_FIX_FLAGS) -> str:
    """The sentence the summary line carries when the stated σ does not assure the target error ("" when it does).

    The facts are the budget's (:func:`jawgauge.calibration.timesync.offset_sigma_budget`): 2σ against the
    target, the part of σ that dominates it, and what lifts that part, worded here with ``names`` (the flags).
    """
    if budget.assures_target:
        return ""
    words = {"method": f"record the camera trigger (drive.csv trigger column, {names['method']}: the clocks to the drive tick, no lag in them)",
             "lag_s": f"pass {names['lag_s']} with the lag measured on a triggered calibration run of the same rig (apparent_transmission_lag_s)",
             "lag_sigma": f"measure the lag more precisely (a smaller {names['lag_sigma']}: a longer triggered calibration run, a finer drive tick)",
             "compliance": f"identify the compliance on a bench run with a jaw encoder (a smaller {names['compliance_sigma']})"}
    part_s = dict(budget.parts_s)[budget.dominant]
    fixes = "; or ".join(words[k] for k in budget.fixes)
    return (f"{budget.coverage_factor:g} sigma = {budget.coverage_factor * budget.sigma_s * 1e6:.0f} us exceeds the "
            f"{budget.target_error_s * 1e6:.0f} us target; sigma is dominated by {OFFSET_SIGMA_PARTS[budget.dominant][0]} "
            f"({part_s * 1e6:.0f} us, {budget.dominant_share:.0%} of the variance)"
            + (f". Fix: {fixes}" if fixes else ". No option lifts it: it is the trigger's own precision (a finer drive tick or a longer run would)"))


def _torque_column(rec_path: Path, rec: Recording, torque_lag) -> np.ndarray:
    """The drive.csv torque column the lag is taken from; drive.csv named, with the fix, when it is absent."""
    tau = getattr(rec.drive, torque_lag.torque_column)
    if tau is None:
        raise InputError(rec_path / "drive.csv", f"there is no {torque_lag.torque_column} column to take the transmission lag from",
                         "record the drive's torque (jawgauge import mrd writes spindle_torque_Nm and load_torque_Nm), "
                         "or sync without the torque (the lag is then bounded by the instrument class)")
    return np.asarray(tau, dtype=float)


def _recording_angles(rec_path: Path, angles, measure_config) -> tuple[dict, Path, str]:
    """The angles to sync, where they come from, and sync.json's ``angle_source``.

    ``angles`` if given, else ``RECORDING/angles.csv`` if it exists, else the
    frames measured now.
    """
    if angles is not None:
        source = Path(angles)
        return read_angles_csv(source), source, str(source)
    if (rec_path / "angles.csv").exists():
        source = rec_path / "angles.csv"
        return read_angles_csv(source), source, "angles.csv"
    return measure_angles(rec_path, measure_config), rec_path, "measured now (pipeline.measure.measure_input, default MeasureConfig)"


def _write_both(out_dir: Path, doc: dict, jaw_bytes: bytes) -> None:
    """sync.json first, then jaw.csv: each whole-or-nothing; sync.json is undone if jaw.csv fails."""
    jaw_out, sync_out = out_dir / JAW_FILE, out_dir / SYNC_FILE
    out_dir.mkdir(parents=True, exist_ok=True)
    old_sync = sync_out.read_bytes() if sync_out.exists() else None
    write_json(sync_out, doc)
    try:
        atomic_write_bytes(jaw_out, jaw_bytes)
    except BaseException:
        if old_sync is None:
            sync_out.unlink(missing_ok=True)
        else:
            atomic_write_bytes(sync_out, old_sync)
        raise


def measure_angles(rec_path, measure_config=None) -> dict[str, np.ndarray]:
    """Measure a recording's frames now: the columns of a ``jawgauge measure`` CSV (no file is written).

    Parameters
    ----------
    rec_path : path-like
        The recording folder.
    measure_config : vision.measure.MeasureConfig, optional
        Default ``MeasureConfig()``.

    Returns
    -------
    dict
        ``frame``, ``time_s``, ``theta_deg``, ``sigma_deg``, ``ok`` as
        :func:`jawgauge.angles.read_angles_csv` gives them.
    """
    rec_path = Path(rec_path)
    try:
        from ..vision.measure import MeasureConfig
        from .measure import measure_input
    except ImportError as exc:  # pragma: no cover - depends on the vision wing being installed
        raise InputError(rec_path, f"no angles.csv and the vision measurement is unavailable ({exc})",
                         "run `jawgauge measure RECORDING --out RECORDING/angles.csv` first, or pass --angles") from None
    res = measure_input(rec_path, measure_config or MeasureConfig(), strict=True)
    return {
        "frame": np.asarray(res.frame, np.int64),
        "time_s": np.asarray(res.time_s, float),
        "theta_deg": np.asarray(res.theta_deg, float),
        "sigma_deg": np.asarray(res.sigma_deg, float),
        "ok": np.asarray(res.ok).astype(np.int64),
    }


def join_angles(frames, angles: dict, source):
    """Angles by frame number onto frames.csv's camera times (frames.csv is authoritative).

    Parameters
    ----------
    frames : FramesStream
        The recording's frames.
    angles : dict
        ``frame``, ``time_s``, ``theta_deg``, ``sigma_deg``, ``ok`` columns
        (:func:`jawgauge.angles.read_angles_csv` or :func:`measure_angles`).
    source : Path
        Where the angles came from, for the error message; a CSV's line is
        named when ``source`` is a path.

    Returns
    -------
    theta_deg, sigma_deg : (N,) float arrays
        One per row of frames.csv, NaN where a frame has no angle.
    ok : (N,) bool array
    agree : bool
        Whether the angles' ``time_s`` match frames.csv's ``t_s`` (to 1 µs).

    Raises
    ------
    InputError
        When an angle's frame number is not in frames.csv.
    """
    fr = np.asarray(frames.frame)
    pos = np.searchsorted(fr, angles["frame"])
    pos_c = np.clip(pos, 0, fr.size - 1)
    missing = fr[pos_c] != angles["frame"]
    if missing.any():
        i = int(np.flatnonzero(missing)[0])
        raise InputError(source, f"frame {int(angles['frame'][i])} is not in frames.csv", "measure the recording's own frames",
                         line=i + 2 if isinstance(source, Path) else None)
    n = fr.size
    theta = np.full(n, np.nan)
    sigma = np.full(n, np.nan)
    ok = np.zeros(n, bool)
    theta[pos_c] = angles["theta_deg"]
    sigma[pos_c] = angles["sigma_deg"]
    ok[pos_c] = angles["ok"] == 1
    dt = np.abs(np.asarray(angles["time_s"]) - np.asarray(frames.t_s)[pos_c])
    agree = bool(np.all(dt[np.isfinite(dt)] < 1e-6))
    return theta, sigma, ok, agree


def synced_recording(recording, out_path=None) -> Recording:
    """The recording as sync left it: loaded again, with the jaw.csv from ``out_path`` when sync wrote there.

    Parameters
    ----------
    recording : path-like or Recording
        The recording folder (a Recording stands for its folder).
    out_path : path-like, optional
        The ``out_path`` given to :func:`sync_recording`; ``None`` when sync
        wrote into the recording folder.
    """
    rec = load_recording(recording.path if isinstance(recording, Recording) else recording)
    if out_path is not None:
        rec = rec.replace(jaw=load_jaw(Path(out_path) / JAW_FILE))
    return rec


def with_measured_jaw(recording: Recording, out_dir) -> tuple[Recording, SyncResult | None]:
    """The recording with a jaw angle on the drive clock: its own ``jaw.csv``, or its frames measured and synced into ``out_dir``.

    A recording with frames but no ``jaw.csv`` is measured (or its
    ``angles.csv`` taken) and synced; ``jaw.csv`` and ``sync.json`` go to
    ``out_dir``, never into the recording. Returns the recording (with that
    jaw angle) and the sync result, or the recording as it was and None when
    it already has a jaw angle or has no frames to measure.
    """
    if recording.jaw is not None or recording.frames is None:
        return recording, None
    out_dir = Path(out_dir)
    res, _ = sync_recording(recording, out_path=out_dir, force=True)
    return recording.replace(jaw=load_jaw(out_dir / JAW_FILE)), res


def write_sync_rrd(rrd_path, recording, result: SyncResult, out_path=None) -> None:
    """A Rerun recording of a synced run: drive streams, the synced jaw angle, truth if any, frames on the fitted clock."""
    from ..rerun_log import log_recording_rrd

    rec = synced_recording(recording, out_path)
    log_recording_rrd(rrd_path, rec, name=f"sync {rec.path.name}", clock=result.clock,
                      notes=[f"sync: {result.method}, offset {result.offset_s:.6f} s, drift {result.drift_ppm:.3f} ppm"])

"""Diagnose a recording: the ``jawgauge diagnose`` step and its reports.

A recording's drive streams and measured jaw angle go to the estimators of
:mod:`jawgauge.calibration.discrepancy` (rigid baseline, residual analysis,
the missing effects of the vocabulary). A recording with frames but no
``jaw.csv`` is measured and synced first, into the output folder
(:func:`run_diagnosis`). Beside the step: the before/after residual plot
(:func:`plot_diagnosis`) and the Rerun logging (:func:`log_diagnosis`,
:func:`write_diagnosis_rrd`).

Examples
--------
>>> diagnose_recording("rec")["verdict"]     # doctest: +SKIP
'backlash'
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..calibration.discrepancy import Diagnosis, diagnose_signals, model_from_dict
from ..io import InputError, atomic_write_bytes, read_json, write_json
from ..recording import JAW_FILE, SYNC_FILE, load_recording
from ..rerun_log import RunLog, as_times, log_drive, log_jaw_angle, log_truth, residual_path, run_logger
from .figures import png_bytes, pyplot

__all__ = [
    "log_residuals",
    "recording_signals",
    "diagnose_recording",
    "read_start_model",
    "run_diagnosis",
    "DiagnosisRun",
    "residual_series",
    "plot_diagnosis",
    "log_diagnosis",
    "write_diagnosis_rrd",
    "format_params",
    "format_runners_up",
]


def recording_signals(recording):
    """``(t_s, motor_deg, current_A, jaw_t_s, jaw_deg, source)`` of a loaded recording.

    The jaw angle comes from ``jaw.csv``. A recording with frames but no
    ``jaw.csv`` needs ``jawgauge measure`` and ``jawgauge sync`` first (they
    write ``jaw.csv``); until then only the current channel is diagnosed.
    """
    dr = recording.drive
    if recording.jaw is not None:
        return dr.t_s, dr.motor_angle_deg, dr.motor_current_A, recording.jaw.t_s, recording.jaw.jaw_angle_deg, JAW_FILE
    src = "none (frames present: run `jawgauge measure` and `jawgauge sync` to write jaw.csv)" if recording.frames is not None else "none"
    return dr.t_s, dr.motor_angle_deg, dr.motor_current_A, None, None, src


def diagnose_recording(recording, model=None, *, max_effects: int = 3, smooth_s: float = 0.03, progress=None) -> Diagnosis:
    """Diagnose a recording: baseline ``rigid``, residual analysis, missing effects.

    Parameters
    ----------
    recording : jawgauge.recording.Recording or path
        The recording (drive.csv; jaw.csv for the angle channel).
    model : dict or Model, optional
        Starting model instead of the fitted rigid baseline: a previous
        diagnosis.json ``model`` (or the whole diagnosis). Its parameters are
        used as given for ``gap_before``; added effects refit everything.
    max_effects : int
        At most this many effects are added one after another.

    Returns
    -------
    dict
        What :func:`~jawgauge.calibration.discrepancy.diagnose_signals`
        returns, plus ``jaw_source`` (where the angle channel came from).
    """
    if isinstance(recording, (str, Path)):
        recording = load_recording(recording)
    if isinstance(model, dict):
        model = model_from_dict(model)
    t, m, c, jt, j, src = recording_signals(recording)
    # a recording whose frames were never measured is diagnosed on its current alone: say so
    notes = (f"jaw angle source: {src}",) if jt is None and recording.frames is not None else ()
    out = diagnose_signals(t, m, c, jt, j, model=model, max_effects=max_effects, smooth_s=smooth_s, progress=progress, notes=notes)
    return replace(out, report={**out.report, "jaw_source": src})


def read_start_model(path):
    """The starting model in a diagnosis.json written by an earlier run (its ``model``)."""
    data = read_json(path)
    if not isinstance(data, dict):
        raise InputError(path, "the model file does not hold a JSON object", "pass a diagnosis.json written by `jawgauge diagnose`")
    return model_from_dict(data, source=path)


@dataclass(frozen=True)
class DiagnosisRun:
    """What :func:`run_diagnosis` did: the diagnosis, the files it wrote, and the sync it ran first (or None)."""

    diagnosis: dict
    recording: object
    json_path: Path
    plot_path: Path
    rrd_path: Path
    sync: object = None


def run_diagnosis(recording, out, *, model=None, max_effects: int = 3, rrd=None) -> DiagnosisRun:
    """Diagnose a recording into the folder ``out``: ``diagnosis.json``, ``diagnosis.png`` and a Rerun recording.

    A recording with frames but no ``jaw.csv`` is measured and synced first
    (``jaw.csv``, ``sync.json`` into ``out``); the recording itself is never
    modified. Nothing is written, and ``out`` is not created, until the
    diagnosis has succeeded. ``rrd`` defaults to ``out/diagnosis.rrd``.

    Raises
    ------
    InputError
        For a recording that cannot be diagnosed (too short to hold cycles
        out of the fit, a motor that does not move), naming it.
    """
    from .sync import with_measured_jaw

    rec = recording if not isinstance(recording, (str, Path)) else load_recording(recording)
    if max_effects < 0:
        raise InputError(None, "--max-effects is negative", "give 0 or more")
    out = Path(out)
    with tempfile.TemporaryDirectory(prefix=".jawgauge-diagnose.") as work:
        rec, sync = with_measured_jaw(rec, work)
        try:
            diag = diagnose_recording(rec, model=model, max_effects=max_effects)
        except InputError:
            raise
        except ValueError as exc:
            raise InputError(rec.path, f"cannot diagnose the recording ({exc})",
                             "record a longer run: several cycles in which the motor reverses (the fit holds whole cycles out)") from None
        out.mkdir(parents=True, exist_ok=True)
        for name in (SYNC_FILE, JAW_FILE):  # sync's order, each whole or not at all
            if (Path(work) / name).exists():
                atomic_write_bytes(out / name, (Path(work) / name).read_bytes())
    rrd = Path(rrd) if rrd else out / "diagnosis.rrd"
    write_json(out / "diagnosis.json", diag.to_json())
    atomic_write_bytes(out / "diagnosis.png", plot_diagnosis(diag))
    write_diagnosis_rrd(rrd, rec, diag)
    return DiagnosisRun(diagnosis=diag, recording=rec, json_path=out / "diagnosis.json", plot_path=out / "diagnosis.png", rrd_path=rrd, sync=sync)


def format_params(p: dict) -> str:
    """An effect's parameters in words, e.g. ``(width_deg=1.5)``."""
    return "(" + ", ".join(f"{k}={v:.4g}" for k, v in p.items()) + ")"


def format_runners_up(diag, n: int = 3) -> str:
    """What the verdict beat, in words: the guard's best ``n`` runners-up with their held-out angle gaps and noise-variance gaps.

    Examples
    --------
    >>> g = {"model": "backlash", "gap": {"angle_rms_deg": 0.01, "current_rms_A": None},
    ...      "runners_up": [{"model": "hysteresis", "gap": {"angle_rms_deg": 0.2, "current_rms_A": None}, "cost_gap": 399.0}]}
    >>> format_runners_up({"guard": g})
    'final backlash 0.01 deg; beat hysteresis 0.2 deg (+399 noise variance)'
    """
    g = diag.get("guard") if hasattr(diag, "get") else None
    if not g:
        return ""

    def gap(x):
        a = x["gap"]["angle_rms_deg"]
        return f"{a:.4g} deg" if a is not None else f"{x['gap']['current_rms_A']:.4g} A"

    beat = ", ".join([f"{r['model']} {gap(r)} ({r['cost_gap']:+.3g} noise variance)" for r in g["runners_up"] if r["cost_gap"] >= 0][:n])
    close = [f"{r['model']} {gap(r)} ({r['cost_gap']:+.3g})" for r in g["runners_up"] if r["cost_gap"] < 0][:2]
    tail = f"; more parameters, better by less than the margins: {', '.join(close)}" if close else ""
    return f"final {g['model']} {gap(g)}; beat {beat or 'nothing else'}{tail}"


def residual_series(diag):
    """``(data, (angle before, after), (current before, after))``: the residuals of the starting and the final model
    on the full drive/jaw clocks (:attr:`~jawgauge.calibration.discrepancy.Diagnosis.residuals`, computed once:
    the plot and the Rerun recording both show them)."""
    return (diag.data, *diag.residuals)


def plot_diagnosis(diag: dict) -> bytes:
    """Before/after residual plot of both channels on the held-out cycles, as PNG bytes."""
    d, (jb, ja), (cb, ca) = residual_series(diag)
    rows = [r for r in (("angle", d.jaw_t_s, jb, ja, d.jaw_test, "deg"), ("current", d.t_s, cb, ca, d.test, "A")) if r[2] is not None]
    fig, axes = pyplot().subplots(len(rows), 1, figsize=(10, 3.2 * len(rows)), squeeze=False, sharex=True)
    names = " + ".join(f["effect"] for f in diag["found"]) or "none"
    for ax, (ch, t, before, after, test, unit) in zip(axes[:, 0], rows):
        b = np.where(test, before, np.nan)
        a = np.where(test, after, np.nan)
        rb = np.sqrt(np.nanmean(b**2)) if np.any(test) else float("nan")
        ra = np.sqrt(np.nanmean(a**2)) if np.any(test) else float("nan")
        ax.plot(t, b, color="0.6", lw=0.8, label=f"rigid baseline (RMS {rb:.3g} {unit})")
        ax.plot(t, a, color="tab:orange", lw=0.8, label=f"with {names} (RMS {ra:.3g} {unit})")
        ax.set_ylabel(f"{ch} residual [{unit}]")
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s] (held-out cycles only)")
    fig.suptitle(f"jawgauge diagnose: verdict {diag['verdict']}", fontsize=11)
    return png_bytes(fig)


@run_logger
def log_residuals(log, t_s, channel: str, before, after) -> None:
    """Diagnosis residuals of one channel (e.g. ``angle`` in deg, ``current`` in A) at ``diagnosis/<channel>/before|after``."""
    t = as_times(t_s, "log_residuals")
    for which, values, color in (("before", before, (150, 150, 150)), ("after", after, (230, 85, 13))):
        log.log_series(residual_path(channel, which), t, values, name=f"{channel} residual {which}", color=color, what=f"{channel} {which}")


def log_diagnosis(log, diag: dict) -> None:
    """Log a diagnosis into an open :class:`jawgauge.rerun_log.RunLog`: residuals before/after, verdict.

    ``diagnosis/<angle|current>/before`` is the starting (rigid) model's residual,
    ``.../after`` the final model's, on the drive clock; the found effects and the
    verdict go to the text log.
    """
    d, (jb, ja), (cb, ca) = residual_series(diag)
    if jb is not None:
        log_residuals(log, d.jaw_t_s, "angle", jb, ja)
    log_residuals(log, d.t_s, "current", cb, ca)
    for f in diag["found"]:
        log.log_text(f"found {f['effect']} {format_params(f['params'])}: {f['where']}", t_s=float(d.t_s[-1]))
    log.log_text(f"diagnosis verdict: {diag['verdict']}", t_s=float(d.t_s[-1]))


def write_diagnosis_rrd(path, rec, diag: dict) -> Path:
    """One Rerun recording of the diagnosis: drive streams, jaw angle, residuals before/after, verdict."""
    dr = rec.drive
    with RunLog(path, recording_name=f"diagnose {rec.path.name if rec.path else ''}".strip()) as log:
        log_drive(log, dr.t_s, dr.motor_angle_deg, dr.motor_current_A, dr.command_deg, dr.expected_deg)
        if rec.jaw is not None:
            log_jaw_angle(log, rec.jaw.t_s, rec.jaw.jaw_angle_deg, rec.jaw.sigma_deg)
        if rec.truth is not None:
            log_truth(log, rec.truth.t_s, rec.truth.jaw_angle_deg)
        log_diagnosis(log, diag)
    return Path(path)

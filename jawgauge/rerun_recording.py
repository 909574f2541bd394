"""A recording's own streams in a run log: the drive, the measured and the true jaw angle, the stages; a whole recording as one .rrd.

These are the core's data (:class:`jawgauge.recording.Recording`), logged by
every step that reads or writes a recording (simulate, sync, import, measure,
train, evaluate). Each function takes the run log first
(:class:`~jawgauge.rerun_writer.RunLog`, or a :class:`~jawgauge.rerun_writer.NullRunLog` that drops it all).

Examples
--------
>>> import numpy as np, tempfile, pathlib
>>> from jawgauge.rerun_reader import read_rrd
>>> from jawgauge.rerun_writer import RunLog
>>> out = pathlib.Path(tempfile.mkdtemp()) / "run.rrd"
>>> t_s = np.arange(1000) / 1000.0
>>> with RunLog(out) as log:
...     log_drive(log, t_s, np.sin(t_s), 0.1 * np.cos(t_s), np.sin(t_s))
>>> read_rrd(out)["drive/motor_angle"].rows
1000
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .frames import open_frames
from .recording import SYNC_FILE, load_sync_clock
from .rerun_paths import (
    CAMERA_TIME,
    CONTROL_STAGE,
    DRIVE_COMMAND,
    DRIVE_CURRENT,
    DRIVE_EXPECTED,
    DRIVE_MOTOR_ANGLE,
    JAW_ANGLE,
    JAW_SIGMA,
    JAW_TRUTH,
    TIME,
    stage_path,
)
from .rerun_writer import RunLog, as_series, as_times, run_logger, viewer_image

__all__ = ["log_drive", "log_truth", "log_jaw_angle", "log_stage", "log_recording", "log_recording_rrd", "drive_clock_note"]


@run_logger
def log_drive(log, t_s, motor_angle_deg, motor_current_A, command_deg, expected_deg=None) -> None:
    """Drive streams (drive clock, typically 1 kHz): motor angle, current, command, expected.

    Examples
    --------
    >>> # log_drive(log, drive.t_s, drive.motor_angle_deg, drive.motor_current_A, drive.command_deg)
    """
    t = as_times(t_s, "log_drive")
    log.log_series(DRIVE_MOTOR_ANGLE, t, motor_angle_deg, what="motor_angle_deg")
    log.log_series(DRIVE_CURRENT, t, motor_current_A, what="motor_current_A")
    log.log_series(DRIVE_COMMAND, t, command_deg, what="command_deg")
    if expected_deg is not None:
        log.log_series(DRIVE_EXPECTED, t, expected_deg, what="expected_deg")


@run_logger
def log_truth(log, t_s, jaw_angle_deg) -> None:
    """The simulator's true jaw angle (synthetic runs only), drive clock."""
    log.log_series(JAW_TRUTH, as_times(t_s, "log_truth"), jaw_angle_deg, what="jaw_angle_deg")


@run_logger
def log_jaw_angle(log, t_s, jaw_angle_deg, sigma_deg=None, frame=None, *, timeline: str = TIME) -> None:
    """Measured jaw angle (drive clock), optionally its 1-sigma and the frame numbers.

    NaN angles (frames without a trustworthy edge) are left out, and so is their sigma.
    Where no drive clock is known, ``timeline="camera_time"`` puts ``t_s`` (camera
    clock) there, or ``t_s=None`` logs the angles on ``frame`` alone.
    """
    n = np.asarray(frame).size if t_s is None else as_times(t_s, "log_jaw_angle").size
    angle = as_series(jaw_angle_deg, n, "jaw_angle_deg")
    log.log_series(JAW_ANGLE, t_s, angle, frame=frame, timeline=timeline, what="log_jaw_angle")
    if sigma_deg is not None:
        sigma = np.where(np.isfinite(angle), as_series(sigma_deg, n, "sigma_deg"), np.nan)  # none for a flagged frame
        log.log_series(JAW_SIGMA, t_s, sigma, frame=frame, timeline=timeline, what="log_jaw_angle")


@run_logger
def log_stage(log, t_s, stage, label: str = "svm") -> None:
    """Movement stage (−1, 0, +1) over the drive clock.

    ``label="svm"`` (the classifier) goes to ``control/stage``; any other
    label to ``control/stage/<label>``, e.g. ``"true"`` for the simulator's stages.
    """
    path = stage_path(label)
    named = {} if path == CONTROL_STAGE else {"name": f"stage ({label})", "interpolation": "StepAfter"}
    log.log_series(path, as_times(t_s, "log_stage"), stage, what="stage", **named)


@run_logger
def log_recording(log, recording) -> None:
    """The drive-clock streams of a loaded :class:`jawgauge.recording.Recording`.

    Logs ``drive`` (with ``expected_deg`` if present), ``jaw`` (measured
    angle, on the drive clock) and ``truth`` (angle, and its stages as
    ``control/stage/true``) where present. Frames are not decoded here: the
    step that reads them logs them with ``log.log_frame``.
    """
    d = recording.drive
    log_drive(log, d.t_s, d.motor_angle_deg, d.motor_current_A, d.command_deg, expected_deg=d.expected_deg)
    if recording.jaw is not None:
        log_jaw_angle(log, recording.jaw.t_s, recording.jaw.jaw_angle_deg, sigma_deg=recording.jaw.sigma_deg)
    if recording.truth is not None:
        log_truth(log, recording.truth.t_s, recording.truth.jaw_angle_deg)
        if recording.truth.stage is not None:
            log_stage(log, recording.truth.t_s, recording.truth.stage, label="true")


def drive_clock_note(clock, clock_from: str) -> str:
    """The text log's note that frames are on the drive clock ``clock`` (a :class:`jawgauge.clock.ClockModel`) from ``clock_from``.

    Examples
    --------
    >>> from jawgauge.clock import ClockModel
    >>> drive_clock_note(ClockModel(0.0123, 35.0), "sync.json")
    "frames are placed on the drive clock ('time') with sync.json (offset 0.012300 s, drift 35.000 ppm)"
    """
    return f"frames are placed on the drive clock ('time') with {clock_from} (offset {clock.offset_s:.6f} s, drift {clock.drift_ppm:.3f} ppm)"


def log_recording_rrd(path, recording, *, name: str | None = None, clock=None, clock_from: str | None = None, notes=(),
                      max_frames: int | None = None) -> Path:
    """Write one .rrd of a recording folder: its drive-clock streams and, if it has frames, the frames.

    Frames sit on the camera clock. With ``clock`` (a :class:`jawgauge.clock.ClockModel`:
    a sync result's ``clock``, a simulator's true clock) they are placed on the drive
    clock (``time``), and a note names ``clock_from`` (where the clock came from) if
    given; without one, the recording's own ``sync.json`` gives the clock (and a
    note says so); a recording with neither has its frames on ``camera_time``
    (camera clock) and ``frame``, never on ``time`` (a note says so too).
    """
    with RunLog(path, recording_name=name) as log:
        log_recording(log, recording)
        fr = recording.frames
        if fr is not None:
            if clock is None and recording.path is not None:
                clock, clock_from = load_sync_clock(recording.path), f"the recording's {SYNC_FILE}"
            if clock is not None and clock_from:
                log.log_text(drive_clock_note(clock, clock_from))
            if clock is None:
                log.log_text("no drive clock is known (no sync yet): frames are on 'camera_time' (camera clock, seconds) and 'frame', not on 'time'")
            for i, (n, t_cam, img) in enumerate(open_frames(fr)):
                if max_frames is not None and i >= max_frames:
                    break
                t = t_cam if clock is None else clock.to_drive(t_cam)
                log.log_frame(int(n), float(t), viewer_image(img), timeline=CAMERA_TIME if clock is None else TIME)
        for note in notes:
            log.log_text(note)
    return Path(path)

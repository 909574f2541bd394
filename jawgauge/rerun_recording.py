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

from dataclasses import dataclass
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
    FRAME,
    JAW_ANGLE,
    JAW_SIGMA,
    JAW_TRUTH,
    TIME,
    stage_path,
)
from .rerun_writer import RunLog, as_series, as_times, run_logger, viewer_image

__all__ = ["log_drive", "log_truth", "log_jaw_angle", "log_stage", "log_recording", "log_recording_rrd", "drive_clock_note", "FrameClock"]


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


def drive_clock_note(clock, clock_from: str, what: str = "frames") -> str:
    """The text log's note that frames (or ``what``) are on the drive clock ``clock`` (a :class:`jawgauge.clock.ClockModel`) from ``clock_from``.

    Examples
    --------
    >>> from jawgauge.clock import ClockModel
    >>> drive_clock_note(ClockModel(0.0123, 35.0), "sync.json")
    "frames are placed on the drive clock ('time') with sync.json (offset 0.012300 s, drift 35.000 ppm)"
    """
    return f"{what} are placed on the drive clock ('time') with {clock_from} (offset {clock.offset_s:.6f} s, drift {clock.drift_ppm:.3f} ppm)"


@dataclass(frozen=True)
class FrameClock:
    """Where a run puts its camera-timed rows (frames, their overlays, what was measured on them).

    With ``clock`` (camera → drive, a :class:`jawgauge.clock.ClockModel`; ``clock_from``
    says where it came from) they go on the drive clock, ``time``. Without one no drive
    clock is known: they go on ``camera_time`` (the camera clock's seconds) and ``frame``,
    or on ``frame`` alone when the input has no times (an image folder without
    ``--fps``), never on ``time``; a layout's time panel then starts on ``frame``.

    Examples
    --------
    >>> import tempfile
    >>> fc = FrameClock.of(tempfile.mkdtemp())   # a folder without sync.json
    >>> fc.timeline, fc.panel_timeline, fc.seconds([0.5, 0.6]).tolist(), fc.seconds([float("nan")])
    ('camera_time', 'frame', [0.5, 0.6], None)
    """

    clock: object = None
    clock_from: str = ""

    @classmethod
    def of(cls, folder, clock=None, clock_from: str = "") -> "FrameClock":
        """``clock`` if given, else the ``sync.json`` clock of the recording folder ``folder`` (``jawgauge sync`` wrote it), else none."""
        if clock is None and folder is not None and Path(folder).is_dir():
            found = load_sync_clock(folder)
            if found is not None:
                return cls(found, f"the recording's {SYNC_FILE}")
        return cls(clock, clock_from)

    @property
    def timeline(self) -> str:
        """The seconds timeline of the rows: ``time`` (drive clock) or ``camera_time`` (camera clock)."""
        return TIME if self.clock is not None else CAMERA_TIME

    @property
    def panel_timeline(self) -> str:
        """The timeline a layout's time panel starts on: ``time``, or ``frame`` where no drive clock is known."""
        return TIME if self.clock is not None else FRAME

    def seconds(self, t_s):
        """Camera-clock ``t_s`` as seconds on :attr:`timeline` (drive clock with the clock), or None if any is not finite (no times)."""
        t = np.asarray(t_s, dtype=float)
        if not np.all(np.isfinite(t)):
            return None
        return t if self.clock is None else self.clock.to_drive(t)

    def note(self, what: str = "frames", *, timed: bool = True) -> str:
        """The text log's note saying which timelines ``what`` are on (``timed=False``: the input has no times)."""
        if self.clock is not None:
            return drive_clock_note(self.clock, self.clock_from, what)
        if not timed:
            return f"no drive clock is known and the input has no times: {what} are on 'frame' alone, not on 'time'"
        return f"no drive clock is known: {what} are on 'camera_time' (camera clock, seconds) and 'frame', not on 'time'"

    def log_note(self, log, t_s, frame, what: str = "frames") -> None:
        """:meth:`note` at the first row (``t_s`` from :meth:`seconds`, or None; ``frame``), on the rows' timelines; nothing without rows."""
        frames = np.asarray(frame).reshape(-1)
        if not frames.size:
            return
        t = None if t_s is None else float(np.asarray(t_s, dtype=float).reshape(-1)[0])
        log.log_text(self.note(what, timed=t_s is not None), t_s=t, frame=int(frames[0]), timeline=self.timeline)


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
            fc = FrameClock.of(recording.path, clock, clock_from or "")
            if fc.clock is None or fc.clock_from:
                log.log_text(fc.note())
            for i, (n, t_cam, img) in enumerate(open_frames(fr)):
                if max_frames is not None and i >= max_frames:
                    break
                log.log_frame(int(n), float(fc.seconds(t_cam)), viewer_image(img), timeline=fc.timeline)
        for note in notes:
            log.log_text(note)
    return Path(path)

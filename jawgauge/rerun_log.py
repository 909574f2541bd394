"""The one Rerun logging module: entity paths, timelines, default blueprint, .rrd in and out.

Every stage logs a run through :class:`RunLog`, one ``rerun.RecordingStream`` per
run (an explicit recording object, never Rerun's global one). Entity paths are the
constants below (docs/rerun.md); the two timelines are ``time``
(drive clock, seconds, a Rerun *duration* timeline) and ``frame`` (camera frame
number, a *sequence* timeline). The .rrd is written whole or not at all: Rerun
streams into a temp file beside the target, which replaces the target only when
the run closes cleanly.

What is logged where
--------------------
=========================  ========================================  =================
entity path                what                                      timelines
=========================  ========================================  =================
``camera/image``           the frame, JPEG-encoded by default        time, frame
``camera/edge_points``     sub-pixel edge points (px)                time, frame
``camera/edge_line``       the fitted line (px)                      time, frame
``jaw/angle``              measured jaw angle (deg)                  time (+ frame)
``jaw/sigma``              its 1-sigma estimate (deg)                time (+ frame)
``jaw/truth``              simulator's true jaw angle (deg)          time
``drive/motor_angle``      jaw-equivalent motor angle (deg)          time
``drive/current``          motor current (A)                         time
``drive/command``          commanded angle (deg)                     time
``drive/expected``         expected angle theta_e (deg), optional    time
``control/stage``          movement stage from the classifier        time
``control/stage/<label>``  other stage sources, e.g. ``true``        time
``control/compensation``   feedforward compensation theta_f (deg)    time
``eval/cycle_error``       per-cycle MAE, one series per compensator time (cycle end)
``diagnosis/<ch>/before``  residual of the baseline model            time
``diagnosis/<ch>/after``   residual once the named effect is added   time
``log``                    text messages                             time
``camera/links/<name>``    an arm link's fitted line (px)            time, frame
``arm/joint/<k>``          measured joint angle k (deg)              time, frame
``arm/joint/<k>/truth``    simulator's true joint angle k (deg)      time, frame
``arm/motor/<k>``          motor angle k at rest (deg)               time, frame
``identify/<k>/before``    motor k's residual, nominal model (deg)   time, frame
``identify/<k>/after``     motor k's residual, identified (deg)      time, frame
``camera/markers``         ArUco marker outlines (px)                time, frame
``world``                  3-D: marker poses and paths, targets,     static, time,
                           safety zones, the hand (m)                frame
``markers/<id>/position``  a marker's x, y, z (m)                    time (+ frame)
``tremor/<col>/<which>``   a filter's ``input`` and ``output``       time
=========================  ========================================  =================

An arm's run (seed 001) has one frame per static pose: ``frame`` is the pose
number and ``time`` its frames.csv time (or the pose number in seconds).

Pixel coordinates come in the OpenCV convention (x = column, y = row, the centre of
pixel (0, 0) at (0, 0)). Rerun puts the centre of pixel (0, 0) at (0.5, 0.5)
(rerun-io/rerun#3896), so overlays are shifted by :data:`PIXEL_CENTRE_OFFSET_PX`
when logged and sit on the pixels they were measured on.

Examples
--------
>>> import numpy as np, tempfile, pathlib
>>> out = pathlib.Path(tempfile.mkdtemp()) / "run.rrd"
>>> t_s = np.arange(1000) / 1000.0
>>> with RunLog(out) as log:
...     log.log_drive(t_s, np.sin(t_s), 0.1 * np.cos(t_s), np.sin(t_s))
>>> read_rrd(out)[DRIVE_MOTOR_ANGLE].rows
1000
"""

from __future__ import annotations

import os
import re
import tempfile
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from jawgauge.frames import open_frames
from jawgauge.io import InputError

__all__ = [
    "log_recording_rrd",
    "viewer_image",
    "TIME",
    "FRAME",
    "CAMERA",
    "CAMERA_IMAGE",
    "CAMERA_EDGE_POINTS",
    "CAMERA_EDGE_LINE",
    "JAW_ANGLE",
    "JAW_SIGMA",
    "JAW_TRUTH",
    "DRIVE_MOTOR_ANGLE",
    "DRIVE_CURRENT",
    "DRIVE_COMMAND",
    "DRIVE_EXPECTED",
    "CONTROL_STAGE",
    "CONTROL_STAGE_TRUE",
    "CONTROL_COMPENSATION",
    "EVAL_CYCLE_ERROR",
    "DIAGNOSIS",
    "TEXT_LOG",
    "CONTRACT_PATHS",
    "PIXEL_CENTRE_OFFSET_PX",
    "CAMERA_MARKERS",
    "WORLD",
    "WORLD_CAMERA",
    "WORLD_TARGETS",
    "MARKERS",
    "TREMOR",
    "stage_path",
    "residual_path",
    "marker_path",
    "default_blueprint",
    "spatial_blueprint",
    "RunLog",
    "NullRunLog",
    "open_run_log",
    "EntityData",
    "read_rrd",
    "rrd_info",
    "read_blueprint_views",
    "ARM_LINKS",
    "ARM_JOINT",
    "ARM_MOTOR",
    "IDENTIFY",
    "arm_path",
    "arm_blueprint",
]

# ----------------------------------------------------------------- timelines
TIME = "time"  # drive clock, seconds (duration timeline)
FRAME = "frame"  # camera frame number (sequence timeline)

# -------------------------------------------------------------- entity paths
CAMERA = "camera"
CAMERA_IMAGE = "camera/image"
CAMERA_EDGE_POINTS = "camera/edge_points"
CAMERA_EDGE_LINE = "camera/edge_line"
JAW_ANGLE = "jaw/angle"
JAW_SIGMA = "jaw/sigma"
JAW_TRUTH = "jaw/truth"
DRIVE_MOTOR_ANGLE = "drive/motor_angle"
DRIVE_CURRENT = "drive/current"
DRIVE_COMMAND = "drive/command"
DRIVE_EXPECTED = "drive/expected"
CONTROL_STAGE = "control/stage"
CONTROL_STAGE_TRUE = "control/stage/true"
CONTROL_COMPENSATION = "control/compensation"
EVAL_CYCLE_ERROR = "eval/cycle_error"
DIAGNOSIS = "diagnosis"
TEXT_LOG = "log"
ARM_LINKS = "camera/links"
ARM_JOINT = "arm/joint"
ARM_MOTOR = "arm/motor"
IDENTIFY = "identify"
CAMERA_MARKERS = "camera/markers"
WORLD = "world"  # 3-D: the camera's frame (OpenCV axes) or the joint plane's
WORLD_CAMERA = "world/camera"
WORLD_MARKERS = "world/markers"
WORLD_PATHS = "world/paths"
WORLD_TARGETS = "world/targets"
WORLD_ZONES = "world/zones"
MARKERS = "markers"
TREMOR = "tremor"

#: The paths docs/rerun.md promises in every run that has the matching data.
CONTRACT_PATHS = (
    CAMERA_IMAGE,
    CAMERA_EDGE_POINTS,
    CAMERA_EDGE_LINE,
    JAW_ANGLE,
    JAW_TRUTH,
    DRIVE_MOTOR_ANGLE,
    DRIVE_CURRENT,
    DRIVE_COMMAND,
    CONTROL_STAGE,
    EVAL_CYCLE_ERROR,
)

#: Added to OpenCV pixel coordinates so they land on the same pixel in Rerun.
PIXEL_CENTRE_OFFSET_PX = 0.5

_NAME_RE = re.compile(r"^[A-Za-z0-9_\-]+$")
_UNSAFE_NAME_RE = re.compile(r"[^A-Za-z0-9_\-]")

# Series styling: (legend name, RGB colour, line interpolation or "points").
# Measured angles are points: a flagged frame is then a visible gap, not bridged by a line.
_STYLE = {
    JAW_ANGLE: ("measured jaw angle", (230, 85, 13), "points"),
    JAW_SIGMA: ("measured 1-sigma", (253, 141, 60), "points"),
    JAW_TRUTH: ("true jaw angle", (49, 163, 84), "Linear"),
    DRIVE_MOTOR_ANGLE: ("motor angle (jaw-equivalent)", (49, 130, 189), "Linear"),
    DRIVE_COMMAND: ("command", (150, 150, 150), "Linear"),
    DRIVE_EXPECTED: ("expected", (117, 107, 177), "Linear"),
    DRIVE_CURRENT: ("motor current", (222, 45, 38), "Linear"),
    CONTROL_STAGE: ("stage (classifier)", (49, 130, 189), "StepAfter"),
    CONTROL_COMPENSATION: ("compensation", (117, 107, 177), "StepAfter"),
}
_PALETTE = [(49, 130, 189), (230, 85, 13), (49, 163, 84), (117, 107, 177), (222, 45, 38), (99, 99, 99)]


def _check_name(kind: str, name: str) -> str:
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise ValueError(f"{kind} {name!r} must be letters, digits, '_' or '-' (it becomes part of an entity path)")
    return name


def stage_path(label: str = "svm") -> str:
    """Entity path for a movement-stage series: the classifier's ``svm`` is ``control/stage``.

    Examples
    --------
    >>> stage_path("svm"), stage_path("true")
    ('control/stage', 'control/stage/true')
    """
    label = _check_name("stage label", label)
    return CONTROL_STAGE if label == "svm" else f"{CONTROL_STAGE}/{label}"


def residual_path(channel: str, which: str) -> str:
    """Entity path of a diagnosis residual, ``diagnosis/<channel>/<before|after>``.

    Examples
    --------
    >>> residual_path("angle", "before")
    'diagnosis/angle/before'
    """
    if which not in ("before", "after"):
        raise ValueError(f"residual must be 'before' or 'after', not {which!r}")
    return f"{DIAGNOSIS}/{_check_name('residual channel', channel)}/{which}"


def arm_path(kind: str, k: int, which: str = "") -> str:
    """Entity path of an arm series: ``arm/joint/3``, ``arm/joint/3/truth``, ``arm/motor/3``, ``identify/3/after``.

    Examples
    --------
    >>> arm_path("joint", 3, "truth"), arm_path("identify", 2, "before")
    ('arm/joint/3/truth', 'identify/2/before')
    """
    base = {"joint": ARM_JOINT, "motor": ARM_MOTOR, "identify": IDENTIFY}[kind]
    return f"{base}/{int(k)}" + (f"/{_check_name('series', which)}" if which else "")


def arm_blueprint() -> rrb.Blueprint:
    """The layout of an arm's run: the frame with each link's line, joint and motor angles, identification residuals.

    Examples
    --------
    >>> type(arm_blueprint()).__name__
    'Blueprint'
    """
    camera = rrb.Spatial2DView(name="Camera: arm links", origin=CAMERA, contents=["$origin/**"])

    def view(name, contents):
        return rrb.TimeSeriesView(name=name, origin="/", contents=contents, plot_legend=rrb.PlotLegend(corner="LeftTop"))

    right = rrb.Vertical(
        view("Joint angles [deg]", [f"{ARM_JOINT}/**"]),
        view("Motor angles [deg]", [f"{ARM_MOTOR}/**"]),
        rrb.Horizontal(view("Motor residual, nominal [deg]", [f"{IDENTIFY}/*/before"]),
                       view("Motor residual, identified [deg]", [f"{IDENTIFY}/*/after"]), name="Identification"),
        rrb.TextLogView(name="Log", origin="/", contents=[TEXT_LOG]),
        row_shares=[3, 2, 2, 1],
    )
    return rrb.Blueprint(rrb.Horizontal(camera, right, column_shares=[1, 1]), rrb.BlueprintPanel(state="collapsed"),
                         rrb.SelectionPanel(state="collapsed"), rrb.TimePanel(timeline=FRAME, state="collapsed"))


def marker_path(marker_id: int) -> str:
    """The 3-D entity of a marker's pose, ``world/markers/<id>``.

    Examples
    --------
    >>> marker_path(7)
    'world/markers/7'
    """
    if int(marker_id) != marker_id or marker_id < 0:
        raise ValueError(f"marker id {marker_id!r} must be a non-negative integer")
    return f"{WORLD_MARKERS}/{int(marker_id)}"


# ----------------------------------------------------------------- blueprint
# Layout of the default blueprint, as seen in Rerun's web viewer (`jawgauge view RUN.rrd --screenshot`).
# Column and row shares: the camera and the evaluation on the left, the time series over the drive clock on the right.
_BP_COLUMN_SHARES = (1, 1)
_BP_LEFT_ROW_SHARES = (5, 3, 1.5)  # camera, per-cycle errors, text log
_BP_RIGHT_ROW_SHARES = (3, 2, 2, 2)  # angles, current, stage | compensation (tabs), diagnosis residuals
#: Order of the compensators in ``eval/cycle_error`` (the evaluation's, ``control.compensate.COMPENSATORS``):
#: the uncompensated baseline ``none`` first. The "compensated" view hides that series.
_BP_CYCLE_ERROR_ORDER = ("none", "svm", "oracle", "inverse")
#: The movement stage is −1, 0 or +1: a fixed range leaves a band above +1 for the legend.
_BP_STAGE_RANGE = (-1.25, 2.6)
#: Legend corner of each multi-series view (single-series views hide theirs: the view title names the series).
_BP_LEGEND = {
    "angles": "LeftTop",
    "stage": "RightTop",
    "cycle_error": "RightTop",
    "cycle_error_compensated": "RightTop",
    "diagnosis": "LeftTop",
}
#: Text log columns, in order; the entity path one is hidden.
_BP_LOG_COLUMNS = ("LogLevel", "Body", "EntityPath")
#: Diagnosis residual channels (``diagnosis/<channel>/...``) and their units: one view each, never mixed units.
_BP_DIAGNOSIS_CHANNELS = (("angle", "deg"), ("current", "A"))


def default_blueprint() -> rrb.Blueprint:
    """The layout every jawgauge .rrd opens with.

    Left: the camera frame with its edge points and fitted line; below it the
    per-cycle error of every compensator, beside the same errors without the
    uncompensated ``none`` (which is ten times larger and would flatten the
    others to a line at zero: Rerun 0.41 has no log axis), and the text log.
    Right, over the drive clock: angles (measured, true, motor, command,
    expected), motor current, movement stage / compensation (tabs), and the
    diagnosis residuals, one view per channel so degrees and amperes never share
    an axis. Legends sit in corners where they cover least, single-series views
    have none; Rerun's blueprint, selection and time panels start collapsed so
    the views get the window. The time panel starts on the ``time`` timeline.

    Examples
    --------
    >>> bp = default_blueprint()
    >>> type(bp).__name__
    'Blueprint'
    """

    def series_view(name, contents, legend=None, **kw):
        plot_legend = rrb.PlotLegend(corner=legend) if legend else rrb.PlotLegend(visible=False)
        return rrb.TimeSeriesView(name=name, origin="/", contents=contents, plot_legend=plot_legend, **kw)

    camera = rrb.Spatial2DView(name="Camera: jaw edge", origin=CAMERA, contents=["$origin/**"])
    angles = series_view(
        "Angles [deg]", [JAW_ANGLE, JAW_TRUTH, DRIVE_MOTOR_ANGLE, DRIVE_COMMAND, DRIVE_EXPECTED], _BP_LEGEND["angles"]
    )
    current = series_view("Motor current [A]", [DRIVE_CURRENT])
    stage = series_view(
        "Movement stage",
        [f"{CONTROL_STAGE}/**"],
        _BP_LEGEND["stage"],
        axis_y=rrb.ScalarAxis(range=_BP_STAGE_RANGE, zoom_lock=False),
    )
    compensation = series_view("Compensation [deg]", [CONTROL_COMPENSATION])
    # recorded runs log one series per recording beneath the contract path (see log_recorded_cycle_error)
    cycle_error = series_view("Per-cycle error [deg]", [EVAL_CYCLE_ERROR, f"{EVAL_CYCLE_ERROR}/**"], _BP_LEGEND["cycle_error"])
    compensated = series_view(
        "Per-cycle error, compensated [deg]",
        [EVAL_CYCLE_ERROR, f"{EVAL_CYCLE_ERROR}/**"],
        _BP_LEGEND["cycle_error_compensated"],
        overrides={
            EVAL_CYCLE_ERROR: rr.SeriesLines.from_fields(visible_series=[n != "none" for n in _BP_CYCLE_ERROR_ORDER])
        },
    )
    diagnosis = [
        series_view(f"Diagnosis: {ch} residual [{unit}]", [f"{DIAGNOSIS}/{ch}/**"], _BP_LEGEND["diagnosis"])
        for ch, unit in _BP_DIAGNOSIS_CHANNELS
    ]
    text = rrb.TextLogView(
        name="Log",
        origin="/",
        contents=[TEXT_LOG],
        columns=rrb.TextLogColumns(  # every message is at `log`: its entity path column says nothing
            text_log_columns=[rrb.encodings.TextLogColumn(kind, visible=kind != "EntityPath") for kind in _BP_LOG_COLUMNS]
        ),
    )
    left = rrb.Vertical(camera, rrb.Horizontal(cycle_error, compensated), text, row_shares=list(_BP_LEFT_ROW_SHARES))
    right = rrb.Vertical(
        angles,
        current,
        rrb.Tabs(stage, compensation, name="Control"),
        rrb.Horizontal(*diagnosis, name="Diagnosis"),
        row_shares=list(_BP_RIGHT_ROW_SHARES),
    )
    return rrb.Blueprint(
        rrb.Horizontal(left, right, column_shares=list(_BP_COLUMN_SHARES)),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=TIME, state="collapsed"),
    )


def spatial_blueprint() -> rrb.Blueprint:
    """The layout of the 3-D runs (track-markers, repeatability, safety zones, filter-tremor).

    Left, the 3-D scene (``world``: marker poses and paths, targets with their
    repeatability spheres, safety zones and the hand); right, the camera frame
    with the marker outlines, the markers' x, y, z over time, the tremor
    filter's input and output, and the text log. Views a run did not fill stay empty.

    Examples
    --------
    >>> type(spatial_blueprint()).__name__
    'Blueprint'
    """
    scene = rrb.Spatial3DView(name="3-D: markers, targets, zones", origin=WORLD, contents=["$origin/**"])
    camera = rrb.Spatial2DView(name="Camera: markers", origin=CAMERA, contents=["$origin/**"])
    position = rrb.TimeSeriesView(name="Marker position [m]", origin="/", contents=[f"{MARKERS}/**"], plot_legend=rrb.PlotLegend(corner="LeftTop"))
    tremor = rrb.TimeSeriesView(name="Tremor filter", origin="/", contents=[f"{TREMOR}/**"], plot_legend=rrb.PlotLegend(corner="LeftTop"))
    text = rrb.TextLogView(name="Log", origin="/", contents=[TEXT_LOG])
    return rrb.Blueprint(
        rrb.Horizontal(scene, rrb.Vertical(camera, rrb.Tabs(position, tremor, name="Series"), text, row_shares=[4, 3, 1]), column_shares=[3, 2]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=TIME, state="collapsed"),
    )


def _points_m(points, what: str) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.size == 0:
        return np.zeros((0, 3))
    p = p.reshape(-1, 3)
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{what}: positions must be finite metres")
    return p


# -------------------------------------------------------------- array checks
def _times(t_s, what: str) -> np.ndarray:
    t = np.asarray(t_s, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{what}: times must be finite seconds")
    return t


def _ns(t_s) -> np.ndarray:
    """Seconds → timedelta64[ns], rounded to the nearest nanosecond (Rerun would truncate floats)."""
    return np.rint(np.asarray(t_s, dtype=np.float64) * 1e9).astype(np.int64).astype("timedelta64[ns]")


def _series(values, n: int, what: str) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if v.shape[0] != n:
        raise ValueError(f"{what}: {v.shape[0]} values for {n} times")
    return v


def _points_px(points, what: str) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.size == 0:
        return np.zeros((0, 2), dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"{what}: expected an (N, 2) array of (x_px, y_px), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{what}: pixel coordinates must be finite")
    return p + PIXEL_CENTRE_OFFSET_PX


def _sniff_media_type(data: bytes) -> str:
    if data[:3] == b"\xff\xd8\xff":
        return "image/jpeg"
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return "image/png"
    raise ValueError("encoded frame is neither JPEG nor PNG; pass the decoded array instead")


def _image_archetype(image, jpeg_quality: int | None, channel_order: str):
    """A Rerun image archetype for one frame: JPEG by default, raw when jpeg_quality is None."""
    if isinstance(image, (bytes, bytearray, memoryview)):
        data = bytes(image)
        return rr.EncodedImage(contents=data, media_type=_sniff_media_type(data))
    import cv2  # core dependency; imported here so that logging without frames needs no OpenCV

    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
        raise ValueError(f"frame must be H×W (grey) or H×W×3 (colour), got shape {img.shape}")
    if channel_order not in ("bgr", "rgb"):
        raise ValueError(f"channel_order must be 'bgr' (OpenCV) or 'rgb', not {channel_order!r}")
    if jpeg_quality is None:
        color_model = "L" if img.ndim == 2 else channel_order.upper()
        return rr.Image(np.ascontiguousarray(img), color_model=color_model)
    if img.dtype != np.uint8:
        raise ValueError(f"JPEG needs uint8 frames, got {img.dtype}; convert to uint8 or pass jpeg_quality=None (raw)")
    if not 1 <= int(jpeg_quality) <= 100:
        raise ValueError(f"jpeg_quality must be 1..100, not {jpeg_quality}")
    if img.ndim == 3 and channel_order == "rgb":
        img = img[:, :, ::-1]  # cv2 encodes BGR
    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(img), [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    if not ok:
        raise ValueError("OpenCV could not JPEG-encode the frame")
    return rr.EncodedImage(contents=buf.tobytes(), media_type="image/jpeg")


# ------------------------------------------------------------------- RunLog
class RunLog:
    """One Rerun recording for one run, written to ``path`` (.rrd) when closed.

    Use as a context manager. Data streams into a temp file beside ``path``; a
    clean close flushes, finalises the file (footer and manifest included) and
    renames it over ``path``; an exception inside the ``with`` block deletes the
    temp file and leaves any earlier ``path`` untouched. The default blueprint
    (:func:`default_blueprint`) is stored in the file.

    Parameters
    ----------
    path : str or Path
        Target .rrd file.
    application_id : str
        Rerun application id (the viewer keys blueprints by it).
    recording_name : str, optional
        Name shown in the viewer; defaults to the file's stem.
    blueprint : rerun.blueprint.Blueprint, optional
        Layout to store instead of :func:`default_blueprint`.

    Notes
    -----
    Times are drive-clock seconds. Series (drive, angles, stage, ...) go through
    ``send_columns`` in one batch per call, so pass whole arrays, not samples.
    Frames use ``set_time`` right before they are logged; Rerun keeps that time
    per thread, so frames may be logged from several threads, but all threads
    must have finished logging before :meth:`close` (Rerun's flush only waits
    for the calling thread's data). Never log from a forked child process.
    Non-finite samples (flagged frames, ``ok = 0``) are not logged: the series
    has a gap there, never a made-up value.

    Examples
    --------
    >>> import numpy as np, tempfile, pathlib
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "run.rrd"
    >>> with RunLog(out, recording_name="doc") as log:
    ...     log.log_jaw_angle([0.0, 0.05, 0.10], [1.0, np.nan, 1.2], frame=[0, 1, 2])
    >>> read_rrd(out)[JAW_ANGLE].rows  # the NaN (flagged) frame is not logged
    2
    """

    def __init__(self, path, application_id: str = "jawgauge", recording_name: str | None = None, *, blueprint=None):
        self.path = Path(path)
        if self.path.suffix != ".rrd":
            raise ValueError(f"{self.path}: a Rerun recording file must end in .rrd")
        self.application_id = application_id
        self.recording_name = recording_name or self.path.stem
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
        os.close(fd)
        self._tmp = Path(tmp)
        self._closed = False
        self._styled: set[str] = set()
        self._cycle_names: tuple[str, ...] | None = None
        self._recorded_series = 0
        self._t_last_s = 0.0
        try:
            # An explicit recording with a fresh id: nothing global, nothing shared between runs.
            self.rec = rr.RecordingStream(application_id, default_enabled=True)
            if not self.rec.is_enabled():
                raise RuntimeError("Rerun logging is disabled in this environment (RERUN=off); unset RERUN to write .rrd files")
            self.rec.save(self._tmp, default_blueprint=blueprint if blueprint is not None else default_blueprint())
            self.rec.send_recording_name(self.recording_name)
            # Only our two timelines: no log_tick / log_time columns on stateful logs.
            self.rec.set_log_tick_enabled(False)
            self.rec.set_log_time_enabled(False)
        except BaseException:
            self._tmp.unlink(missing_ok=True)
            raise

    # ------------------------------------------------------------ lifecycle
    def __enter__(self) -> RunLog:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> Path:
        """Flush, finalise and move the .rrd into place; returns its path."""
        if self._closed:
            return self.path
        self._closed = True
        try:
            self.rec.flush()
            self.rec.disconnect()  # finalises the file sink: footer + manifest
            with open(self._tmp, "rb+") as fh:
                os.fsync(fh.fileno())
            os.replace(self._tmp, self.path)
        except BaseException:
            self._tmp.unlink(missing_ok=True)
            raise
        return self.path

    def abort(self) -> None:
        """Drop the run: nothing is written and any earlier file at ``path`` stays."""
        if self._closed:
            return
        self._closed = True
        try:
            self.rec.disconnect()
        finally:
            self._tmp.unlink(missing_ok=True)

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"{self.path}: the run log is closed")

    # -------------------------------------------------------------- helpers
    def _style(self, path: str, name: str | None = None, color=None, interpolation: str | None = None) -> None:
        if path in self._styled:
            return
        default = _STYLE.get(path, (path, _PALETTE[len(self._styled) % len(_PALETTE)], "Linear"))
        name, color, interpolation = name or default[0], color or default[1], interpolation or default[2]
        if interpolation == "points":
            style = rr.SeriesPoints(names=name, colors=[color], markers="circle", marker_sizes=[2.0])
        else:
            style = rr.SeriesLines(names=name, colors=[color], interpolation_mode=interpolation)
        self.rec.log(path, style, static=True, strict=True)
        self._styled.add(path)

    def _send_scalars(self, path: str, t_s: np.ndarray, values: np.ndarray, frame=None) -> int:
        """send_columns of one 1-D series; non-finite values are left out. Returns rows sent."""
        keep = np.isfinite(values)
        if not np.any(keep):
            return 0
        indexes = [rr.TimeColumn(TIME, duration=_ns(t_s[keep]))]
        if frame is not None:
            indexes.append(rr.TimeColumn(FRAME, sequence=frame[keep]))
        self._style(path)
        self.rec.send_columns(path, indexes=indexes, columns=rr.Scalars.columns(scalars=values[keep]), strict=True)
        self._t_last_s = max(self._t_last_s, float(t_s[keep].max()))
        return int(keep.sum())

    # ------------------------------------------------------------- loggers
    def log_drive(self, t_s, motor_angle_deg, motor_current_A, command_deg, expected_deg=None) -> None:
        """Drive streams (drive clock, typically 1 kHz): motor angle, current, command, expected.

        Examples
        --------
        >>> # log.log_drive(drive.t_s, drive.motor_angle_deg, drive.motor_current_A, drive.command_deg)
        """
        self._check_open()
        t = _times(t_s, "log_drive")
        self._send_scalars(DRIVE_MOTOR_ANGLE, t, _series(motor_angle_deg, t.size, "motor_angle_deg"))
        self._send_scalars(DRIVE_CURRENT, t, _series(motor_current_A, t.size, "motor_current_A"))
        self._send_scalars(DRIVE_COMMAND, t, _series(command_deg, t.size, "command_deg"))
        if expected_deg is not None:
            self._send_scalars(DRIVE_EXPECTED, t, _series(expected_deg, t.size, "expected_deg"))

    def log_truth(self, t_s, jaw_angle_deg) -> None:
        """The simulator's true jaw angle (synthetic runs only), drive clock."""
        self._check_open()
        t = _times(t_s, "log_truth")
        self._send_scalars(JAW_TRUTH, t, _series(jaw_angle_deg, t.size, "jaw_angle_deg"))

    def log_jaw_angle(self, t_s, jaw_angle_deg, sigma_deg=None, frame=None) -> None:
        """Measured jaw angle (drive clock), optionally its 1-sigma and the frame numbers.

        NaN angles (frames without a trustworthy edge) are left out.
        """
        self._check_open()
        t = _times(t_s, "log_jaw_angle")
        angle = _series(jaw_angle_deg, t.size, "jaw_angle_deg")
        frames = None
        if frame is not None:
            frames = np.asarray(frame).reshape(-1)
            if frames.size != t.size or not np.issubdtype(frames.dtype, np.integer):
                raise ValueError(f"log_jaw_angle: frame must be {t.size} integers")
            frames = frames.astype(np.int64)
        self._send_scalars(JAW_ANGLE, t, angle, frames)
        if sigma_deg is not None:
            sigma = np.where(np.isfinite(angle), _series(sigma_deg, t.size, "sigma_deg"), np.nan)  # none for a flagged frame
            self._send_scalars(JAW_SIGMA, t, sigma, frames)

    def log_frame(
        self,
        frame: int,
        t_s: float,
        image,
        edge_points_px=None,
        edge_line_px=None,
        jpeg_quality: int | None = 90,
        *,
        channel_order: str = "bgr",
    ) -> None:
        """One camera frame with its overlays, on both timelines.

        Parameters
        ----------
        frame : int
            Frame number (``frame`` timeline).
        t_s : float
            Exposure midpoint on the drive clock (``time`` timeline); use the
            camera time if the clocks are not synchronised yet.
        image : ndarray or bytes
            uint8 H×W or H×W×3 array, or an already encoded JPEG/PNG (stored as is).
        edge_points_px : (N, 2) array, optional
            Edge points (x = column, y = row, OpenCV pixel-centre convention).
        edge_line_px : (M, 2) array, optional
            The fitted line as a polyline, e.g. its two end points.
        jpeg_quality : int or None
            JPEG quality 1–100; ``None`` logs the raw pixels (files get ~10–20× larger).
        channel_order : {"bgr", "rgb"}
            Channel order of a colour array (OpenCV gives BGR).

        Notes
        -----
        A frame without an edge still gets (empty) overlays, so the viewer never
        shows the previous frame's edge on it.
        """
        self._check_open()
        t = float(t_s)
        if not np.isfinite(t):
            raise ValueError("log_frame: t_s must be finite")
        if int(frame) != frame or frame < 0:
            raise ValueError(f"log_frame: frame must be a non-negative integer, not {frame!r}")
        img = _image_archetype(image, jpeg_quality, channel_order)
        points = _points_px(edge_points_px if edge_points_px is not None else [], "edge_points_px")
        line = _points_px(edge_line_px if edge_line_px is not None else [], "edge_line_px")
        self.rec.reset_time()
        self.rec.set_time(TIME, duration=_ns(t)[()])
        self.rec.set_time(FRAME, sequence=int(frame))
        self.rec.log(CAMERA_IMAGE, img, strict=True)
        self.rec.log(
            CAMERA_EDGE_POINTS,
            rr.Points2D(points, radii=rr.components.Radius.ui_points(1.5), colors=[(255, 215, 0)]),
            strict=True,
        )
        strips = [line] if line.shape[0] >= 2 else []
        self.rec.log(
            CAMERA_EDGE_LINE,
            rr.LineStrips2D(strips, radii=rr.components.Radius.ui_points(1.0), colors=[(0, 200, 255)]),
            strict=True,
        )
        self.rec.reset_time()
        self._t_last_s = max(self._t_last_s, t)

    def log_stage(self, t_s, stage, label: str = "svm") -> None:
        """Movement stage (−1, 0, +1) over the drive clock.

        ``label="svm"`` (the classifier) goes to ``control/stage``; any other
        label to ``control/stage/<label>``, e.g. ``"true"`` for the simulator's stages.
        """
        self._check_open()
        t = _times(t_s, "log_stage")
        path = stage_path(label)
        if path != CONTROL_STAGE:
            self._style(path, name=f"stage ({label})", interpolation="StepAfter")
        self._send_scalars(path, t, _series(stage, t.size, "stage"))

    def log_compensation(self, t_s, theta_f_deg) -> None:
        """Feedforward compensation theta_f added to the command (deg)."""
        self._check_open()
        t = _times(t_s, "log_compensation")
        self._send_scalars(CONTROL_COMPENSATION, t, _series(theta_f_deg, t.size, "theta_f_deg"))

    def log_cycle_errors(self, t_s_cycle_end, mae_deg_by_name: Mapping[str, Sequence[float]]) -> None:
        """Per-cycle MAE of every compensator at ``eval/cycle_error``, one series per name.

        All compensators share the entity (the contract path), one scalar per
        name in each row, in the order of the first call; later calls must give
        the same names.
        """
        self._check_open()
        t = _times(t_s_cycle_end, "log_cycle_errors")
        names = tuple(_check_name("compensator name", n) for n in mae_deg_by_name)
        if not names:
            raise ValueError("log_cycle_errors: no compensators given")
        if self._cycle_names is None:
            self._cycle_names = names
            colors = [_PALETTE[i % len(_PALETTE)] for i in range(len(names))]
            self.rec.log(EVAL_CYCLE_ERROR, rr.SeriesLines(names=list(names), colors=colors), static=True, strict=True)
        elif set(names) != set(self._cycle_names):
            raise ValueError(f"log_cycle_errors: names {sorted(names)} differ from the first call's {sorted(self._cycle_names)}")
        values = np.column_stack([_series(mae_deg_by_name[n], t.size, f"mae_deg[{n}]") for n in self._cycle_names])
        if not np.all(np.isfinite(values)):
            raise ValueError("log_cycle_errors: per-cycle errors must be finite")
        self.rec.send_columns(
            EVAL_CYCLE_ERROR,
            indexes=[rr.TimeColumn(TIME, duration=_ns(t))],
            columns=rr.Scalars.columns(scalars=values),
            strict=True,
        )
        self._t_last_s = max(self._t_last_s, float(t.max()))

    def log_recorded_cycle_error(self, name: str, t_s_cycle_end, mae_deg) -> str:
        """One recorded run's per-cycle MAE at ``eval/cycle_error/<entity>``, on that run's own drive clock.

        Recorded runs differ in their cycles' times and count, so each gets its
        own series beneath the contract path (the compensators of a simulated
        run share one entity, :meth:`log_cycle_errors`). ``name`` is the
        series' label; the entity is ``name`` with every character outside
        letters, digits, '_' and '-' replaced by '_'. Cycles without a valid
        sample (NaN) are left out. Returns the entity path.
        """
        self._check_open()
        t = _times(t_s_cycle_end, "log_recorded_cycle_error")
        v = _series(mae_deg, t.size, "mae_deg")
        entity = _UNSAFE_NAME_RE.sub("_", name) or "run"
        path = f"{EVAL_CYCLE_ERROR}/{entity}"
        ok = np.isfinite(v)
        color = _PALETTE[self._recorded_series % len(_PALETTE)]
        self._recorded_series += 1
        self.rec.log(path, rr.SeriesLines(names=[name], colors=[color]), static=True, strict=True)
        if ok.any():
            self.rec.send_columns(path, indexes=[rr.TimeColumn(TIME, duration=_ns(t[ok]))], columns=rr.Scalars.columns(scalars=v[ok]), strict=True)
            self._t_last_s = max(self._t_last_s, float(t[ok].max()))
        return path

    def log_residuals(self, t_s, channel: str, before, after) -> None:
        """Diagnosis residuals of one channel (e.g. ``angle`` in deg, ``current`` in A)."""
        self._check_open()
        t = _times(t_s, "log_residuals")
        for which, values, color in (("before", before, (150, 150, 150)), ("after", after, (230, 85, 13))):
            path = residual_path(channel, which)
            self._style(path, name=f"{channel} residual {which}", color=color)
            self._send_scalars(path, t, _series(values, t.size, f"{channel} {which}"))

    def log_series(self, path: str, t_s, values, *, frame=None, name: str | None = None) -> None:
        """Any scalar series at ``path`` (an :func:`arm_path`), on ``time`` and, given, ``frame``; NaN left out."""
        self._check_open()
        t = _times(t_s, f"log_series {path}")
        frames = None if frame is None else np.asarray(frame, dtype=np.int64).reshape(-1)
        if name is not None:
            self._style(path, name=name)
        self._send_scalars(path, t, _series(values, t.size, path), frames)

    def log_arm_frame(self, frame: int, t_s: float, image, link_lines_px, jpeg_quality: int | None = 90) -> None:
        """One frame of an arm with each link's fitted line at ``camera/links/<name>`` (``{name: (2, 2) px or None}``)."""
        self.log_frame(frame, t_s, image, jpeg_quality=jpeg_quality)
        self.rec.reset_time()
        self.rec.set_time(TIME, duration=_ns(float(t_s))[()])
        self.rec.set_time(FRAME, sequence=int(frame))
        for k, (name, line) in enumerate(link_lines_px.items()):
            pts = _points_px(line if line is not None and np.all(np.isfinite(line)) else [], f"link {name}")
            self.rec.log(f"{ARM_LINKS}/{_check_name('link', name)}",
                         rr.LineStrips2D([pts] if len(pts) >= 2 else [], radii=rr.components.Radius.ui_points(1.5),
                                         colors=[_PALETTE[k % len(_PALETTE)]]), strict=True)
        self.rec.reset_time()

    def log_recording(self, recording) -> None:
        """The drive-clock streams of a loaded :class:`jawgauge.recording.Recording`.

        Logs ``drive`` (with ``expected_deg`` if present), ``jaw`` (measured
        angle, on the drive clock) and ``truth`` (angle, and its stages as
        ``control/stage/true``) where present. Frames are not decoded here: the
        stage that reads them logs them with :meth:`log_frame`.
        """
        self._check_open()
        d = recording.drive
        self.log_drive(d.t_s, d.motor_angle_deg, d.motor_current_A, d.command_deg, expected_deg=d.expected_deg)
        if recording.jaw is not None:
            self.log_jaw_angle(recording.jaw.t_s, recording.jaw.jaw_angle_deg, sigma_deg=recording.jaw.sigma_deg)
        if recording.truth is not None:
            self.log_truth(recording.truth.t_s, recording.truth.jaw_angle_deg)
            if recording.truth.stage is not None:
                self.log_stage(recording.truth.t_s, recording.truth.stage, label="true")

    # ------------------------------------------------------- 3-D and markers
    def log_world(self, frame_ref: str = "camera", *, camera_matrix=None, image_size=None) -> None:
        """The 3-D scene's axes, once: OpenCV's camera axes (x right, y down, z forward) or the
        joint plane's (z towards the camera); with ``camera_matrix`` the camera's frustum at the origin."""
        self._check_open()
        if frame_ref not in ("camera", "plane"):
            raise ValueError(f"frame_ref must be 'camera' or 'plane', not {frame_ref!r}")
        self.rec.log(WORLD, rr.ViewCoordinates.RDF if frame_ref == "camera" else rr.ViewCoordinates.RUB, static=True, strict=True)
        if camera_matrix is not None and frame_ref == "camera":
            self.rec.log(WORLD_CAMERA, rr.Pinhole(image_from_camera=np.asarray(camera_matrix, float), resolution=list(image_size),
                                                  image_plane_distance=0.05), static=True, strict=True)

    def log_marker_outlines(self, frame: int, t_s: float, ids, corners_px) -> None:
        """The detected markers' outlines on the camera frame (closed quadrilaterals, labelled by id)."""
        self._check_open()
        quads = [np.vstack([_points_px(c, "corners_px"), _points_px(c[:1], "corners_px")]) for c in np.asarray(corners_px, float).reshape(-1, 4, 2)]
        self.rec.reset_time()
        self.rec.set_time(TIME, duration=_ns(float(t_s))[()])
        self.rec.set_time(FRAME, sequence=int(frame))
        self.rec.log(CAMERA_MARKERS, rr.LineStrips2D(quads, labels=[str(int(i)) for i in ids], colors=[(255, 64, 160)],
                                                     radii=rr.components.Radius.ui_points(1.5)), strict=True)
        self.rec.reset_time()

    def log_marker_track(self, marker_id: int, t_s, frame, position_m, rvec, *, size_m: float) -> None:
        """One marker's poses: its axes and square at ``world/markers/<id>`` (ok frames only), its path as a
        static line at ``world/paths/<id>``, and its x, y, z over time at ``markers/<id>/position``."""
        from scipy.spatial.transform import Rotation

        self._check_open()
        t = _times(t_s, "log_marker_track")
        pos = np.asarray(position_m, float).reshape(-1, 3)
        rv = np.asarray(rvec, float).reshape(-1, 3)
        ok = np.all(np.isfinite(pos), axis=1) & np.all(np.isfinite(rv), axis=1)
        if not np.any(ok):
            return
        entity = marker_path(marker_id)
        h = 0.5 * float(size_m)
        self.rec.log(entity + "/square", rr.LineStrips3D([[[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0], [-h, h, 0]]], colors=[(255, 64, 160)]),
                     static=True, strict=True)
        self.rec.log(entity, rr.TransformAxes3D(axis_length=2.0 * h), static=True, strict=True)
        indexes = [rr.TimeColumn(TIME, duration=_ns(t[ok])), rr.TimeColumn(FRAME, sequence=np.asarray(frame)[ok])]
        quat = Rotation.from_rotvec(rv[ok]).as_quat()  # x, y, z, w: Rerun's order
        self.rec.send_columns(entity, indexes=indexes, columns=rr.Transform3D.columns(translation=pos[ok], quaternion=quat), strict=True)
        self.rec.log(f"{WORLD_PATHS}/{int(marker_id)}", rr.LineStrips3D([pos[ok]], colors=[(255, 64, 160)], labels=[f"marker {int(marker_id)}"]),
                     static=True, strict=True)
        series = f"{MARKERS}/{int(marker_id)}/position"
        self.rec.log(series, rr.SeriesLines(names=["x", "y", "z"], colors=[(230, 85, 13), (49, 163, 84), (49, 130, 189)]), static=True, strict=True)
        self.rec.send_columns(series, indexes=indexes, columns=rr.Scalars.columns(scalars=pos[ok]), strict=True)
        self._t_last_s = max(self._t_last_s, float(t[ok].max()))

    def log_targets(self, names, barycentres_m, rp_m, attained_m=(), labels=()) -> None:
        """Repeatability targets: barycentres labelled by name, a sphere of radius RP about each
        (where known), and the attained positions (static, ``world/targets``)."""
        self._check_open()
        bary = _points_m(barycentres_m, "barycentres_m")
        self.rec.log(WORLD_TARGETS, rr.Points3D(bary, labels=[str(n) for n in names], radii=rr.components.Radius.ui_points(5.0),
                                                colors=[(49, 130, 189)]), static=True, strict=True)
        rp = np.asarray(rp_m, float).ravel()
        known = np.isfinite(rp) & (rp > 0)
        if np.any(known):
            self.rec.log(WORLD_TARGETS + "/rp", rr.Ellipsoids3D(centers=bary[known], radii=rp[known], colors=[(49, 130, 189, 90)],
                                                               fill_mode="MajorWireframe"), static=True, strict=True)
        att = _points_m(attained_m, "attained_m")
        if len(att):
            self.rec.log(WORLD_TARGETS + "/attained", rr.Points3D(att, labels=[str(x) for x in labels] or None,
                                                                 radii=rr.components.Radius.ui_points(3.0), colors=[(230, 85, 13)]),
                         static=True, strict=True)

    def log_zone(self, name: str, zone) -> None:
        """A safety zone (static, ``world/zones/<name>``): a sphere, or a segment as a capsule of its tolerance."""
        self._check_open()
        path = f"{WORLD_ZONES}/{_check_name('zone name', name)}"
        if hasattr(zone, "radius_m"):
            self.rec.log(path, rr.Ellipsoids3D(centers=[zone.centre_m], radii=[zone.radius_m], colors=[(49, 163, 84, 80)], fill_mode="MajorWireframe"),
                         static=True, strict=True)
            return
        a, b = np.asarray(zone.a_m, float), np.asarray(zone.b_m, float)
        axis = (b - a) / np.linalg.norm(b - a)
        z = np.array([0.0, 0.0, 1.0])
        turn = np.cross(z, axis)
        angle = float(np.arctan2(np.linalg.norm(turn), z @ axis))
        rot = rr.RotationAxisAngle(axis=turn / np.linalg.norm(turn) if np.linalg.norm(turn) > 1e-12 else [1.0, 0.0, 0.0], radians=angle)
        self.rec.log(path, rr.Capsules3D(lengths=[float(np.linalg.norm(b - a))], radii=[max(float(zone.tolerance_m), 1e-4)], translations=[a],
                                         rotation_axis_angles=[rot], colors=[(49, 163, 84, 80)]), static=True, strict=True)

    def log_moving_point(self, name: str, t_s, position_m, force_n=None) -> None:
        """A point moving over time (``world/<name>``, e.g. ``hand``), its path (static, ``world/<name>/path``)
        and, with ``force_n``, the force on it as arrows (``world/<name>/force``, 1 mm per newton)."""
        self._check_open()
        t = _times(t_s, "log_moving_point")
        pos = _points_m(position_m, "position_m")
        entity = f"{WORLD}/{_check_name('point name', name)}"
        indexes = [rr.TimeColumn(TIME, duration=_ns(t))]
        self.rec.send_columns(entity, indexes=indexes, columns=rr.Points3D.columns(positions=pos), strict=True)
        self.rec.log(entity + "/path", rr.LineStrips3D([pos], colors=[(230, 85, 13)]), static=True, strict=True)
        if force_n is not None:
            f = _points_m(force_n, "force_n") * 1e-3
            self.rec.send_columns(entity + "/force", indexes=indexes, columns=rr.Arrows3D.columns(origins=pos, vectors=f), strict=True)
        self._t_last_s = max(self._t_last_s, float(t.max()))

    def log_filter_series(self, column: str, t_s, input_values, output_values) -> None:
        """A tremor filter's input and output of one column, ``tremor/<column>/input|output`` (the column's name made path-safe)."""
        self._check_open()
        t = _times(t_s, "log_filter_series")
        entity = _UNSAFE_NAME_RE.sub("_", column) or "column"
        for which, values, color in (("input", input_values, (150, 150, 150)), ("output", output_values, (230, 85, 13))):
            path = f"{TREMOR}/{entity}/{which}"
            self._style(path, name=f"{column} {which}", color=color)
            self._send_scalars(path, t, _series(values, t.size, f"{column} {which}"))

    def log_text(self, text: str, level: str = "INFO", t_s: float | None = None) -> None:
        """A text message at ``t_s`` (default: the latest time logged so far)."""
        self._check_open()
        t = self._t_last_s if t_s is None else float(t_s)
        self.rec.reset_time()
        self.rec.set_time(TIME, duration=_ns(t)[()])
        self.rec.log(TEXT_LOG, rr.TextLog(str(text), level=level), strict=True)
        self.rec.reset_time()


class NullRunLog:
    """Stands in for :class:`RunLog` when no ``--rrd`` was given: every call does nothing."""

    path = None
    closed = False

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        return None

    def close(self):
        return None

    def abort(self) -> None:
        return None

    def _noop(self, *args, **kwargs) -> None:
        return None

    log_drive = log_truth = log_jaw_angle = log_frame = log_stage = _noop
    log_compensation = log_cycle_errors = log_recorded_cycle_error = log_residuals = log_text = log_recording = log_series = log_arm_frame = _noop
    log_world = log_marker_outlines = log_marker_track = log_targets = log_zone = log_moving_point = log_filter_series = _noop


def open_run_log(path, **kwargs) -> RunLog | NullRunLog:
    """A :class:`RunLog` on ``path``, or a :class:`NullRunLog` when ``path`` is None.

    Examples
    --------
    >>> with open_run_log(None) as log:
    ...     log.log_text("nothing is written")
    """
    return NullRunLog() if path is None else RunLog(path, **kwargs)


def viewer_image(image) -> np.ndarray:
    """An 8-bit copy of a frame for the viewer's JPEG (the measurement used all of its bits): 16-bit frames keep their top 8 bits, float frames in 0..1 are scaled.

    Examples
    --------
    >>> viewer_image(np.array([[0, 51200]], np.uint16)).tolist()
    [[0, 200]]
    """
    img = np.asarray(image)
    if img.dtype == np.uint16:
        return (img >> 8).astype(np.uint8)
    if img.dtype != np.uint8:
        return np.clip(np.asarray(img, float) * 255.0, 0, 255).astype(np.uint8)
    return img


def log_recording_rrd(path, recording, *, name: str | None = None, clock=None, notes=(), max_frames: int | None = None) -> Path:
    """Write one .rrd of a recording folder: its drive-clock streams and, if it has frames, the frames.

    Frames sit on the camera clock; with ``clock`` (a :class:`jawgauge.clock.ClockModel`,
    e.g. a sync result's ``clock``) they are placed on the drive clock,
    otherwise at their camera time (and a note says so).
    """
    with RunLog(path, recording_name=name) as log:
        log.log_recording(recording)
        fr = recording.frames
        if fr is not None:
            if clock is None:
                log.log_text("frames are placed at their camera-clock time (no sync yet)")
            for i, (n, t_cam, img) in enumerate(open_frames(fr)):
                if max_frames is not None and i >= max_frames:
                    break
                log.log_frame(int(n), float(clock.to_drive(t_cam)) if clock is not None else t_cam, viewer_image(img))
        for note in notes:
            log.log_text(note)
    return Path(path)


# -------------------------------------------------------------------- reader
@dataclass(frozen=True)
class EntityData:
    """Everything one entity holds in an .rrd, rows in the order they were logged.

    ``time_s`` is NaN and ``frame`` −1 for rows without that timeline; ``frame``
    is None when no row has it. ``columns`` maps a component (``"Scalars:scalars"``,
    ``"EncodedImage:blob"``, ``"Points2D:positions"``, ...) to one value per row;
    ``static`` holds the static components (e.g. ``"SeriesLines:names"``).
    """

    path: str
    rows: int
    time_s: np.ndarray | None
    frame: np.ndarray | None
    columns: dict = field(default_factory=dict)
    static: dict = field(default_factory=dict)

    @property
    def scalars(self) -> np.ndarray:
        """The ``Scalars`` column as (rows,) or (rows, n_series)."""
        rows = self.columns.get("Scalars:scalars")
        if rows is None:
            raise KeyError(f"{self.path} holds no scalars")
        if not rows:
            return np.zeros(0)
        widths = {len(r) for r in rows}
        if len(widths) != 1:
            raise ValueError(f"{self.path}: rows hold different numbers of scalars {sorted(widths)}")
        arr = np.stack(rows)
        return arr[:, 0] if arr.shape[1] == 1 else arr


def _open_reader(path):
    from rerun.chunk import RrdReader

    path = Path(path)
    if not path.is_file():
        raise InputError(path, "no such .rrd file", "pass the path of a recording written with --rrd (or by Rerun)")
    try:
        with warnings.catch_warnings():  # a file without footer is still readable by stream(); say nothing
            warnings.simplefilter("ignore")
            reader = RrdReader(path)
            reader.recordings()
    except (RuntimeError, ValueError, OSError) as exc:
        raise InputError(path, f"not a readable Rerun recording ({exc})", "pass a complete .rrd file written by Rerun 0.41") from exc
    return reader


def _row_values(col) -> list:
    """One Python/NumPy value per row of a component column (a list array)."""
    import pyarrow as pa

    if isinstance(col, pa.ChunkedArray):
        col = col.combine_chunks()
    n = len(col)
    item = col.type.value_type
    if col.null_count == 0:
        offsets = col.offsets.to_numpy()
        offsets = offsets - offsets[0]
        flat = col.flatten()
        if pa.types.is_integer(item) or pa.types.is_floating(item) or pa.types.is_boolean(item):
            vals = flat.to_numpy(zero_copy_only=False)
            return np.split(vals, offsets[1:-1]) if n else []
        if pa.types.is_fixed_size_list(item) and pa.types.is_floating(item.value_type):
            vals = flat.flatten().to_numpy(zero_copy_only=False).reshape(-1, item.list_size)
            return np.split(vals, offsets[1:-1]) if n else []
        if pa.types.is_list(item) and pa.types.is_uint8(item.value_type) and flat.null_count == 0:  # blobs
            inner = flat.offsets.to_numpy()
            data = flat.flatten().to_numpy(zero_copy_only=False).tobytes()
            base = inner[0]
            blobs = [data[a - base : b - base] for a, b in zip(inner[:-1], inner[1:])]
            return [blobs[a:b] for a, b in zip(offsets[:-1], offsets[1:])]
        if pa.types.is_list(item) and pa.types.is_fixed_size_list(item.value_type) and flat.null_count == 0:  # strips
            inner = flat.offsets.to_numpy()
            inner = inner - inner[0]
            size = item.value_type.list_size
            pts = flat.flatten().flatten().to_numpy(zero_copy_only=False).reshape(-1, size)
            strips = np.split(pts, inner[1:-1]) if len(flat) else []
            return [strips[a:b] for a, b in zip(offsets[:-1], offsets[1:])]
    return col.to_pylist()


def _index_values(col) -> np.ndarray:
    import pyarrow as pa

    if isinstance(col, pa.ChunkedArray):
        col = col.combine_chunks()
    return col.cast(pa.int64()).to_numpy(zero_copy_only=False)


def read_rrd(path) -> dict[str, EntityData]:
    """Read a recording back with Rerun's own reader (``rerun.chunk.RrdReader``).

    Returns entity path (without the leading ``/``) → :class:`EntityData`;
    Rerun's internal ``__properties`` entity is left out.

    Examples
    --------
    >>> # data = read_rrd("run.rrd"); data["jaw/angle"].time_s, data["jaw/angle"].scalars
    """
    reader = _open_reader(path)
    parts: dict[str, list] = {}
    statics: dict[str, dict] = {}
    for chunk in reader.stream():
        entity = chunk.entity_path.lstrip("/")
        if entity.startswith("__"):
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        comps = [n for n in names if ":" in n]
        if chunk.is_static:
            st = statics.setdefault(entity, {})
            for n in comps:
                st[n] = _row_values(batch.column(n))[-1]
            parts.setdefault(entity, [])
            continue
        ids = batch.column("rerun.controls.RowId")  # TUIDs: (nanoseconds, counter), increasing in logging order
        rowid = np.frombuffer(ids.buffers()[1], dtype=">u8")[2 * ids.offset : 2 * (ids.offset + len(ids))].reshape(-1, 2)
        t = _index_values(batch.column(TIME)) / 1e9 if TIME in names else np.full(batch.num_rows, np.nan)
        fr = _index_values(batch.column(FRAME)) if FRAME in names else None
        cols = {n: _row_values(batch.column(n)) for n in comps}
        parts.setdefault(entity, []).append((rowid, t, fr, cols, batch.num_rows))
    out: dict[str, EntityData] = {}
    for entity, pieces in parts.items():
        if not pieces:
            out[entity] = EntityData(entity, 0, None, None, {}, statics.get(entity, {}))
            continue
        rowid = np.concatenate([p[0] for p in pieces])
        order = np.lexsort((rowid[:, 1], rowid[:, 0]))
        t = np.concatenate([p[1] for p in pieces])[order]
        has_frame = any(p[2] is not None for p in pieces)
        frame = (
            np.concatenate([p[2] if p[2] is not None else np.full(p[4], -1, np.int64) for p in pieces])[order]
            if has_frame
            else None
        )
        cols: dict[str, list] = {}
        comp_names = sorted({n for p in pieces for n in p[3]})
        for n in comp_names:
            rows: list = []
            for p in pieces:
                rows.extend(p[3].get(n, [None] * p[4]))
            cols[n] = [rows[i] for i in order]
        out[entity] = EntityData(entity, int(rowid.shape[0]), t, frame, cols, statics.get(entity, {}))
    return out


def rrd_info(path) -> dict:
    """Stores in an .rrd: application and recording ids, recording name, blueprint count."""
    reader = _open_reader(path)
    recs = reader.recordings()
    bps = reader.blueprints()
    name = None
    for chunk in reader.stream().filter(content="/__properties", is_static=True):
        batch = chunk.to_record_batch()
        if "RecordingInfo:name" in batch.schema.names:
            name = batch.column("RecordingInfo:name").to_pylist()[-1][0]
    return {
        "recordings": [{"application_id": r.application_id, "recording_id": r.recording_id} for r in recs],
        "recording_name": name,
        "blueprints": [{"application_id": b.application_id, "recording_id": b.recording_id} for b in bps],
    }


def read_blueprint_views(path) -> list[dict]:
    """The views of the blueprint stored in an .rrd: class, name, origin, contents.

    Examples
    --------
    >>> # [v["name"] for v in read_blueprint_views("run.rrd")]
    """
    reader = _open_reader(path)
    blueprints = reader.blueprints()
    if not blueprints:
        return []
    views: dict[str, dict] = {}
    for chunk in reader.stream(store=blueprints[0]):
        entity = chunk.entity_path.lstrip("/")
        if not entity.startswith("view/"):
            continue
        batch = chunk.to_record_batch()
        key = entity.split("/")[1]
        v = views.setdefault(key, {"class": None, "name": None, "origin": None, "contents": []})
        for col, slot in (
            ("ViewBlueprint:class_identifier", "class"),
            ("ViewBlueprint:display_name", "name"),
            ("ViewBlueprint:space_origin", "origin"),
        ):
            if col in batch.schema.names:
                v[slot] = batch.column(col).to_pylist()[-1][0]
        if "ViewContents:query" in batch.schema.names:
            v["contents"] = batch.column("ViewContents:query").to_pylist()[-1]
    return list(views.values())

"""The generic Rerun writer: one recording per run, written whole or not at all.

:class:`RunLog` holds one ``rerun.RecordingStream`` (an explicit recording
object, never Rerun's global one) and knows no domain: scalar series, frames
with the contract's edge overlays, any archetype at a time or static, text.
What a run logs is decided by its step: the ``log_*`` functions beside each
pipeline step (``jawgauge.pipeline.*``) and :mod:`jawgauge.rerun_recording` for a
recording's own streams. Entity paths: :mod:`jawgauge.rerun_paths`; layouts:
:mod:`jawgauge.rerun_blueprint`; reading back: :mod:`jawgauge.rerun_reader`.

Pixel coordinates come in the OpenCV convention (x = column, y = row, the centre of
pixel (0, 0) at (0, 0)). Rerun puts the centre of pixel (0, 0) at (0.5, 0.5)
(rerun-io/rerun#3896), so overlays are shifted by
:data:`~jawgauge.rerun_paths.PIXEL_CENTRE_OFFSET_PX` when logged and sit on the
pixels they were measured on.

Examples
--------
>>> import numpy as np, tempfile, pathlib
>>> out = pathlib.Path(tempfile.mkdtemp()) / "run.rrd"
>>> with RunLog(out) as log:
...     log.log_series("drive/current", np.arange(3) / 1000.0, [0.1, 0.2, 0.3])
3
"""

from __future__ import annotations

import functools
import os
import tempfile
from pathlib import Path

import numpy as np
import rerun as rr

from .rerun_blueprint import PALETTE, SERIES_STYLE, default_blueprint
from .rerun_paths import CAMERA_EDGE_LINE, CAMERA_EDGE_POINTS, CAMERA_IMAGE, CAMERA_TIME, FRAME, PIXEL_CENTRE_OFFSET_PX, TEXT_LOG, TIME

__all__ = ["RunLog", "NullRunLog", "open_run_log", "run_logger", "viewer_image", "as_times", "as_series", "as_points_px", "as_points_m", "as_ns"]


# -------------------------------------------------------------- array checks
def as_points_m(points, what: str) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.size == 0:
        return np.zeros((0, 3))
    p = p.reshape(-1, 3)
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{what}: positions must be finite metres")
    return p


def as_times(t_s, what: str) -> np.ndarray:
    t = np.asarray(t_s, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{what}: times must be finite seconds")
    return t


def as_ns(t_s) -> np.ndarray:
    """Seconds → timedelta64[ns], rounded to the nearest nanosecond (Rerun would truncate floats)."""
    return np.rint(np.asarray(t_s, dtype=np.float64) * 1e9).astype(np.int64).astype("timedelta64[ns]")


def as_series(values, n: int, what: str) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if v.shape[0] != n:
        raise ValueError(f"{what}: {v.shape[0]} values for {n} times")
    return v


def as_points_px(points, what: str) -> np.ndarray:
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
    The writer knows no domain: it logs scalar series, images with the edge
    overlays of the contract, any archetype at a time or static, and text; each
    front-door step logs its own data with these (``jawgauge.pipeline.*``: ``log_*``
    functions taking the run log first). Times are drive-clock seconds on ``time``; a writer
    that knows no drive clock passes ``timeline=CAMERA_TIME`` (camera-clock seconds), or
    ``t_s=None`` with ``frame`` (no time at all), and never writes camera seconds into
    ``time``. Series go through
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
    ...     log.log_series("jaw/angle", [0.0, 0.05, 0.10], [1.0, np.nan, 1.2], frame=[0, 1, 2])
    2
    >>> from jawgauge.rerun_reader import read_rrd
    >>> read_rrd(out)["jaw/angle"].rows  # the NaN (flagged) frame is not logged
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
        self._series_names: dict[str, tuple[str, ...]] = {}
        self._colours: dict[str, int] = {}
        self._t_last_s = 0.0
        try:
            # An explicit recording with a fresh id: nothing global, nothing shared between runs.
            self.rec = rr.RecordingStream(application_id, default_enabled=True)
            if not self.rec.is_enabled():
                raise RuntimeError("Rerun logging is disabled in this environment (RERUN=off); unset RERUN to write .rrd files")
            self.rec.save(self._tmp, default_blueprint=blueprint if blueprint is not None else default_blueprint())
            self.rec.send_recording_name(self.recording_name)
            # Only our own timelines (time, frame, camera_time): no log_tick / log_time columns on stateful logs.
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
        default = SERIES_STYLE.get(path, (path, PALETTE[len(self._styled) % len(PALETTE)], "Linear"))
        name, color, interpolation = name or default[0], color or default[1], interpolation or default[2]
        if interpolation == "points":
            style = rr.SeriesPoints(names=name, colors=[color], markers="circle", marker_sizes=[2.0])
        else:
            style = rr.SeriesLines(names=name, colors=[color], interpolation_mode=interpolation)
        self.rec.log(path, style, static=True, strict=True)
        self._styled.add(path)

    def _indexes(self, t_s, frame=None, timeline: str = TIME) -> list:
        indexes = [] if t_s is None else [rr.TimeColumn(_seconds_timeline(timeline), duration=as_ns(t_s))]
        if frame is not None:
            indexes.append(rr.TimeColumn(FRAME, sequence=frame))
        return indexes

    def _set_time(self, t_s: float | None, frame: int | None, timeline: str, what: str) -> None:
        """Reset the stream's time, then set ``timeline`` to ``t_s`` and ``frame`` (at least one of them)."""
        if t_s is None and frame is None:
            raise ValueError(f"{what}: give t_s or frame")
        if t_s is not None and not np.isfinite(t_s):
            raise ValueError(f"{what}: t_s must be finite")
        self.rec.reset_time()
        if t_s is not None:
            self.rec.set_time(_seconds_timeline(timeline), duration=as_ns(t_s)[()])
        if frame is not None:
            self.rec.set_time(FRAME, sequence=int(frame))

    # ------------------------------------------------------------ writers
    enabled = True  #: a :class:`NullRunLog` says False: loggers may skip preparing what it would drop

    def log_series(self, path: str, t_s, values, *, frame=None, timeline: str = TIME, name: str | None = None, color=None,
                   interpolation: str | None = None, what: str | None = None) -> int:
        """A scalar series at ``path`` on ``time`` (or ``timeline``) and, given, ``frame``; non-finite values are left out.

        ``t_s=None`` logs the series on ``frame`` alone (frames without a known time).

        The series is styled once (legend ``name``, ``color``, ``interpolation``
        "Linear", "StepAfter" or "points"; defaults from :data:`~jawgauge.rerun_blueprint.SERIES_STYLE`
        or the palette). ``what`` names the values in error messages (default ``path``).
        Returns the rows logged.
        """
        self._check_open()
        what = what or path
        t, frames, n = self._rows(t_s, frame, what)
        v = as_series(values, n, what)
        if name is not None or color is not None or interpolation is not None:
            self._style(path, name=name, color=color, interpolation=interpolation)  # a named series has a legend even when empty
        keep = np.isfinite(v)
        if not np.any(keep):
            return 0
        self._style(path)
        self._send(path, None if t is None else t[keep], None if frames is None else frames[keep], timeline, rr.Scalars.columns(scalars=v[keep]))
        return int(keep.sum())

    def log_series_names(self, path: str, names, colors=None) -> None:
        """Legend names (and colours) of a multi-series entity, static; :meth:`series_names` gives them back."""
        self._check_open()
        names = tuple(names)
        colors = list(colors) if colors is not None else [PALETTE[i % len(PALETTE)] for i in range(len(names))]
        self.rec.log(path, rr.SeriesLines(names=list(names), colors=colors), static=True, strict=True)
        self._series_names[path] = names

    def series_names(self, path: str) -> tuple[str, ...] | None:
        """The names :meth:`log_series_names` gave ``path``, or None."""
        return self._series_names.get(path)

    def next_colour(self, group: str) -> tuple:
        """The palette's next colour for series of ``group`` (each group counts from the first colour)."""
        k = self._colours.get(group, 0)
        self._colours[group] = k + 1
        return PALETTE[k % len(PALETTE)]

    def send_columns(self, path: str, t_s, columns, *, frame=None, timeline: str = TIME, what: str | None = None) -> None:
        """Rows of any archetype's ``columns`` (e.g. ``rr.Scalars.columns(...)``) at times ``t_s`` on ``time`` (or
        ``timeline``: ``camera_time``) and, given, ``frame``; ``t_s=None`` sends them on ``frame`` alone."""
        self._check_open()
        t, frames, _ = self._rows(t_s, frame, what or path)
        self._send(path, t, frames, timeline, columns)

    def _rows(self, t_s, frame, what: str):
        """``t_s`` as finite seconds (None: none), ``frame`` as int64 (None: none), and their row count."""
        if t_s is None and frame is None:
            raise ValueError(f"{what}: give t_s or frame")
        t = None if t_s is None else as_times(t_s, what)
        n = np.asarray(frame).size if t is None else t.size
        frames = None
        if frame is not None:
            frames = np.asarray(frame).reshape(-1)
            if frames.size != n or not np.issubdtype(frames.dtype, np.integer):
                raise ValueError(f"{what}: frame must be {n} integers")
            frames = frames.astype(np.int64)
        return t, frames, n

    def _send(self, path: str, t, frames, timeline: str, columns) -> None:
        self.rec.send_columns(path, indexes=self._indexes(t, frames, timeline), columns=columns, strict=True)
        if t is not None and t.size and timeline == TIME:
            self._t_last_s = max(self._t_last_s, float(t.max()))

    def log_static(self, path: str, archetype) -> None:
        """``archetype`` at ``path`` for the whole run (a legend, a 3-D scene's axes, a target)."""
        self._check_open()
        self.rec.log(path, archetype, static=True, strict=True)

    def log_at(self, t_s: float | None, entries, *, frame: int | None = None, timeline: str = TIME) -> None:
        """Each ``{path: archetype}`` of ``entries`` at one time ``t_s`` on ``timeline`` (and, given, ``frame``), in order.

        ``t_s=None`` logs them on ``frame`` alone.
        """
        self._check_open()
        t = None if t_s is None else float(t_s)
        self._set_time(t, frame, timeline, "log_at")
        for path, archetype in entries.items():
            self.rec.log(path, archetype, strict=True)
        self.rec.reset_time()
        if t is not None and timeline == TIME:
            self._t_last_s = max(self._t_last_s, t)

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
        timeline: str = TIME,
    ) -> None:
        """One camera frame with its overlays, on ``frame`` and on ``time`` (or ``timeline``).

        Parameters
        ----------
        frame : int
            Frame number (``frame`` timeline).
        t_s : float or None
            Exposure midpoint on the drive clock (``time`` timeline). If the
            clocks are not synchronised, the camera time with
            ``timeline=CAMERA_TIME``, or None when the frame has no time.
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
        timeline : {"time", "camera_time"}
            The timeline of ``t_s``: the drive clock's (default) or the camera clock's.

        Notes
        -----
        A frame without an edge still gets (empty) overlays, so the viewer never
        shows the previous frame's edge on it.
        """
        self._check_open()
        t = None if t_s is None else float(t_s)
        if t is not None and not np.isfinite(t):
            raise ValueError("log_frame: t_s must be finite")
        if int(frame) != frame or frame < 0:
            raise ValueError(f"log_frame: frame must be a non-negative integer, not {frame!r}")
        img = _image_archetype(image, jpeg_quality, channel_order)
        points = as_points_px(edge_points_px if edge_points_px is not None else [], "edge_points_px")
        line = as_points_px(edge_line_px if edge_line_px is not None else [], "edge_line_px")
        strips = [line] if line.shape[0] >= 2 else []
        self.log_at(t, {
            CAMERA_IMAGE: img,
            CAMERA_EDGE_POINTS: rr.Points2D(points, radii=rr.components.Radius.ui_points(1.5), colors=[(255, 215, 0)]),
            CAMERA_EDGE_LINE: rr.LineStrips2D(strips, radii=rr.components.Radius.ui_points(1.0), colors=[(0, 200, 255)]),
        }, frame=int(frame), timeline=timeline)


    def log_text(self, text: str, level: str = "INFO", t_s: float | None = None, *, frame: int | None = None,
                 timeline: str = TIME) -> None:
        """A text message at ``t_s`` (default on ``time``: the latest time logged so far) and, given, ``frame``.

        With ``frame`` or on another ``timeline`` (``camera_time``), ``t_s=None`` logs it on ``frame`` alone
        (a run that knows no drive clock).
        """
        self._check_open()
        t = self._t_last_s if t_s is None and timeline == TIME and frame is None else t_s
        self._set_time(t, frame, timeline, "log_text")
        self.rec.log(TEXT_LOG, rr.TextLog(str(text), level=level), strict=True)
        self.rec.reset_time()


def _seconds_timeline(timeline: str) -> str:
    """``timeline`` if it is one of the two seconds timelines (``time``: drive clock, ``camera_time``: camera clock)."""
    if timeline not in (TIME, CAMERA_TIME):
        raise ValueError(f"timeline must be {TIME!r} (drive clock) or {CAMERA_TIME!r} (camera clock), not {timeline!r}")
    return timeline


def _nothing(*args, **kwargs) -> None:
    return None


class NullRunLog:
    """Stands in for :class:`RunLog` when no ``--rrd`` was given: every writer (and every step's
    ``log_*`` function, which sees ``enabled`` False) does nothing."""

    path = None
    closed = False
    enabled = False

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        return None

    def __getattr__(self, name: str):
        if name.startswith("_"):
            raise AttributeError(name)
        return _nothing


def run_logger(fn):
    """Mark ``fn(log, ...)`` as a step's logger: it returns None at once on a :class:`NullRunLog`.

    Examples
    --------
    >>> @run_logger
    ... def log_gain(log, t_s, gain):
    ...     log.log_series("drive/gain", t_s, gain)
    >>> log_gain(NullRunLog(), [0.0], [1.0]) is None
    True
    """

    @functools.wraps(fn)
    def logger(log, *args, **kwargs):
        if not log.enabled:
            return None
        return fn(log, *args, **kwargs)

    return logger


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

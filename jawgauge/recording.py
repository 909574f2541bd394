"""The recording folder, format ``jawgauge-recording/1``: model, loader, writer.

A recording is a folder::

    meta.json      {"format": "jawgauge-recording/1", ...}        required
    drive.csv      t_s, motor_angle_deg, motor_current_A, command_deg
                   [, expected_deg] [, trigger]
                   [, spindle_torque_Nm] [, load_torque_Nm]         required
    frames.csv     frame, t_s [, exposure_s]  + video.* or frames/  optional
    jaw.csv        t_s, jaw_angle_deg [, sigma_deg]  (drive clock)  optional
    truth.csv      t_s, jaw_angle_deg [, stage]      (synthetic)    optional

Two clocks: drive.csv, jaw.csv and truth.csv are on the drive clock,
frames.csv on the camera clock.

Examples
--------
>>> import numpy as np, tempfile, pathlib
>>> t = np.arange(5) * 1e-3
>>> drive = DriveStream(t_s=t, motor_angle_deg=t, motor_current_A=0 * t, command_deg=t)
>>> out = pathlib.Path(tempfile.mkdtemp()) / "rec"
>>> _ = write_recording(out, Recording(meta={"notes": "doc"}, drive=drive))
>>> load_recording(out).drive.rate_hz
1000.0
"""

from __future__ import annotations

import dataclasses
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .clock import ClockModel
from .io import InputError, atomic_directory, check_rows, not_increasing, read_csv_columns, read_json, write_csv, write_json

__all__ = [
    "JAW_FILE",
    "SYNC_FILE",
    "FORMAT",
    "InputError",
    "DriveStream",
    "FramesStream",
    "JawStream",
    "TruthStream",
    "Recording",
    "load_recording",
    "write_recording",
    "load_drive",
    "load_frames",
    "load_jaw",
    "load_truth",
    "load_sync_clock",
    "IMAGE_SUFFIXES",
    "VIDEO_SUFFIXES",
]

FORMAT = "jawgauge-recording/1"
#: the measured jaw angle on the drive clock and the clock sync that put it there (written by ``jawgauge sync``)
JAW_FILE = "jaw.csv"
SYNC_FILE = "sync.json"
IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".jpg", ".jpeg", ".bmp", ".pgm", ".ppm")
VIDEO_SUFFIXES = (".mkv", ".avi", ".mp4", ".mov", ".webm")


def _rate(t_s: np.ndarray) -> float:
    """Median sample rate in Hz (nan for fewer than two samples)."""
    if len(t_s) < 2:
        return float("nan")
    # timestamps are stored to 1 ns; round away the representation noise of 1/dt
    return float(np.round(1.0 / np.median(np.diff(t_s)), 6))


def _freeze(arr, dtype=np.float64):
    a = np.array(arr, dtype=dtype, copy=True)
    a.setflags(write=False)
    return a


def _check_lengths(name: str, **cols):
    n = {k: len(v) for k, v in cols.items() if v is not None}
    if len(set(n.values())) > 1:
        raise ValueError(f"{name}: columns differ in length: {n}")


class _Stream:
    """What every stream shares: read-only columns of one length, a time column ``t_s`` and its rate.

    The streams are frozen dataclasses over this; their columns are frozen
    copies (``_INTEGER`` ones as int64, the rest float64), optional columns
    may be ``None``, and ``_NOT_COLUMNS`` fields are left as they are.
    """

    _NAME = "stream"
    _INTEGER: tuple[str, ...] = ()
    _NOT_COLUMNS: tuple[str, ...] = ()

    def __post_init__(self):
        cols = {}
        for f in dataclasses.fields(self):
            if f.name in self._NOT_COLUMNS:
                continue
            v = getattr(self, f.name)
            if v is not None or f.default is dataclasses.MISSING:
                v = _freeze(v, np.int64 if f.name in self._INTEGER else np.float64)
                object.__setattr__(self, f.name, v)
            cols[f.name] = v
        _check_lengths(self._NAME, **cols)

    @property
    def rate_hz(self) -> float:
        """Median sample rate in Hz (nan for fewer than two samples)."""
        return _rate(self.t_s)

    def __len__(self) -> int:
        return len(self.t_s)


@dataclass(frozen=True)
class DriveStream(_Stream):
    """The drive's log on the drive clock (1 kHz in the simulator).

    ``motor_angle_deg`` is jaw-equivalent: the encoder angle divided by the
    nominal transmission ratio. ``spindle_torque_Nm`` (the drive side) and
    ``load_torque_Nm`` (the jaw side, what loads the cable) are measured
    torques where the bench has torque sensors (``import mrd``), else None.
    """

    _NAME = "drive"
    _INTEGER = ("trigger",)

    t_s: np.ndarray
    motor_angle_deg: np.ndarray
    motor_current_A: np.ndarray
    command_deg: np.ndarray
    expected_deg: np.ndarray | None = None
    trigger: np.ndarray | None = None
    spindle_torque_Nm: np.ndarray | None = None
    load_torque_Nm: np.ndarray | None = None


@dataclass(frozen=True)
class FramesStream(_Stream):
    """Camera frames on the camera clock: ``frame`` numbers, exposure-midpoint times.

    Exactly one of ``video`` (a file holding the rows in order) and
    ``image_dir`` (one image per row, named by frame number) is set.
    """

    _NAME = "frames"
    _INTEGER = ("frame",)
    _NOT_COLUMNS = ("video", "image_dir")

    frame: np.ndarray
    t_s: np.ndarray
    exposure_s: np.ndarray | None = None
    video: Path | None = None
    image_dir: Path | None = None

    def image_path(self, frame_number: int) -> Path:
        """Path of the image of ``frame_number`` in ``image_dir``."""
        if self.image_dir is None:
            raise ValueError("this frames stream is a video, not an image folder")
        return _find_image(self.image_dir, int(frame_number))


@dataclass(frozen=True)
class JawStream(_Stream):
    """Measured jaw angle on the drive clock (from a jaw encoder or from ``jawgauge sync``)."""

    _NAME = "jaw"

    t_s: np.ndarray
    jaw_angle_deg: np.ndarray
    sigma_deg: np.ndarray | None = None


@dataclass(frozen=True)
class TruthStream(_Stream):
    """The simulator's true jaw angle and movement stage (−1, 0, +1) on the drive clock."""

    _NAME = "truth"
    _INTEGER = ("stage",)

    t_s: np.ndarray
    jaw_angle_deg: np.ndarray
    stage: np.ndarray | None = None


@dataclass(frozen=True)
class Recording:
    """A loaded recording folder. Streams that are absent are ``None``."""

    meta: dict
    drive: DriveStream
    frames: FramesStream | None = None
    jaw: JawStream | None = None
    truth: TruthStream | None = None
    path: Path | None = None

    def replace(self, **changes) -> "Recording":
        return dataclasses.replace(self, **changes)

    def summary(self) -> dict:
        """Streams, rates, durations and both clocks' ranges, as plain data."""
        out: dict = {"path": str(self.path) if self.path else None, "format": self.meta.get("format", FORMAT), "streams": {}}
        for name in ("drive", "frames", "jaw", "truth"):
            s = getattr(self, name)
            if s is None:
                continue
            t = s.t_s
            d = {
                "samples": int(len(t)),
                "clock": "camera" if name == "frames" else "drive",
                "t_first_s": float(t[0]),
                "t_last_s": float(t[-1]),
                "duration_s": float(t[-1] - t[0]),
                "rate_hz": s.rate_hz,
            }
            if name == "frames":
                d["source"] = str(s.video.name) if s.video is not None else f"{s.image_dir.name}/"
                gaps = np.diff(s.frame)
                d["dropped_frames"] = int(np.sum(gaps - 1)) if len(gaps) else 0
            if name == "drive":
                d["columns"] = [f.name for f in dataclasses.fields(s) if getattr(s, f.name) is not None]
            if name == "truth" and s.stage is not None:
                d["stage_share"] = {str(k): float(np.mean(s.stage == k)) for k in (-1, 0, 1)}
            out["streams"][name] = d
        clocks = {}
        for clock in ("drive", "camera"):
            ranges = [(v["t_first_s"], v["t_last_s"]) for v in out["streams"].values() if v["clock"] == clock]
            if ranges:
                clocks[clock] = [min(r[0] for r in ranges), max(r[1] for r in ranges)]
        out["clocks"] = clocks
        return out


# ---------------------------------------------------------------- loaders
_DRIVE_REQUIRED = ("t_s", "motor_angle_deg", "motor_current_A", "command_deg")
_DRIVE_OPTIONAL = ("expected_deg", "trigger", "spindle_torque_Nm", "load_torque_Nm")


def load_drive(path) -> DriveStream:
    """Load ``drive.csv``; raises :class:`InputError` naming file, line and fix."""
    c = read_csv_columns(path, _DRIVE_REQUIRED, _DRIVE_OPTIONAL, integer=("trigger",), increasing="t_s")
    return DriveStream(**c)


def load_jaw(path) -> JawStream:
    c = read_csv_columns(path, ("t_s", "jaw_angle_deg"), ("sigma_deg",), increasing="t_s", allow_empty_cells=())
    if "sigma_deg" in c:
        check_rows(path, c["sigma_deg"] < 0, "sigma_deg is negative", "write a 1-sigma uncertainty of zero or more")
    return JawStream(**c)


def load_truth(path) -> TruthStream:
    c = read_csv_columns(path, ("t_s", "jaw_angle_deg"), ("stage",), integer=("stage",), increasing="t_s")
    if "stage" in c:
        check_rows(path, ~np.isin(c["stage"], (-1, 0, 1)), lambda i: f"stage {c['stage'][i]} is not one of -1, 0, +1", "label stages -1, 0 or 1")
    return TruthStream(**c)


def load_sync_clock(folder) -> ClockModel | None:
    """The camera → drive clock of the ``sync.json`` in a recording folder (``jawgauge sync`` wrote it), or None without one.

    Examples
    --------
    >>> import tempfile
    >>> load_sync_clock(tempfile.mkdtemp()) is None
    True
    """
    path = Path(folder) / SYNC_FILE
    if not path.is_file():
        return None
    doc = read_json(path)
    try:
        return ClockModel(float(doc["offset_s"]), float(doc["drift_ppm"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(path, f"no usable clock (offset_s, drift_ppm): {exc}",
                         "run `jawgauge sync` on the recording again (--force) to rewrite jaw.csv and sync.json") from None


def _find_image(folder: Path, number: int) -> Path:
    for width in (6, 0):
        stem = f"{number:0{width}d}" if width else str(number)
        for suf in IMAGE_SUFFIXES:
            p = folder / (stem + suf)
            if p.is_file():
                return p
    raise FileNotFoundError(folder / f"{number:06d}.png")


def _image_index(folder: Path) -> dict[int, Path]:
    index = {}
    for p in folder.iterdir():
        if p.suffix.lower() in IMAGE_SUFFIXES and p.stem.isdigit():
            index.setdefault(int(p.stem), p)
    return index


def load_frames(folder) -> FramesStream:
    """Load ``frames.csv`` and check that its images or its video exist."""
    folder = Path(folder)
    csv = folder / "frames.csv"
    c = read_csv_columns(csv, ("frame", "t_s"), ("exposure_s",), integer=("frame",), increasing="t_s")
    fr = c["frame"]
    check_rows(csv, not_increasing(fr), lambda i: f"frame numbers are not increasing ({fr[i - 1]} then {fr[i]})", "number frames in capture order without repeats")
    check_rows(csv, fr < 0, lambda i: f"negative frame number {fr[i]}", "number frames from 0")
    if "exposure_s" in c:
        check_rows(csv, c["exposure_s"] < 0, "negative exposure_s", "write the exposure time in seconds (>= 0)")
    videos = sorted(p for p in folder.glob("video.*") if p.suffix.lower() in VIDEO_SUFFIXES)
    image_dir = folder / "frames"
    if videos and image_dir.is_dir():
        raise InputError(folder, "the recording has both a video and a frames/ folder", "keep one frame source (video.* or frames/)")
    if len(videos) > 1:
        raise InputError(folder, f"several videos: {[v.name for v in videos]}", "keep exactly one video.* file")
    if videos:
        return FramesStream(video=videos[0], **c)
    if not image_dir.is_dir():
        raise InputError(csv, "frames.csv has no frame source beside it", "add video.* or a frames/ folder with one image per row (000123.png)")
    index = _image_index(image_dir)
    missing = [(i, int(n)) for i, n in enumerate(fr) if int(n) not in index]
    if missing:
        i, n = missing[0]
        more = f" and {len(missing) - 1} more" if len(missing) > 1 else ""
        raise InputError(
            csv,
            f"the image of frame {n} is missing from frames/{more}",
            f"add frames/{n:06d}.png, or delete the rows of frames that were dropped",
            line=i + 2,
        )
    return FramesStream(image_dir=image_dir, **c)


def load_recording(path) -> Recording:
    """Load and validate a recording folder.

    Raises
    ------
    InputError
        For anything that is not a valid ``jawgauge-recording/1`` folder; the
        message names the file, the line and the fix.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(path, "the recording folder does not exist", "check the path, or create one with `jawgauge simulate`")
    if not path.is_dir():
        raise InputError(path, "a recording is a folder, not a file", "point to the folder that holds meta.json and drive.csv")
    meta_path = path / "meta.json"
    if not meta_path.exists():
        raise InputError(meta_path, "meta.json is missing", f'write {{"format": "{FORMAT}"}} into the folder')
    meta = read_json(meta_path)
    fmt = meta.get("format")
    if fmt != FORMAT:
        raise InputError(meta_path, f"format is {fmt!r}, not {FORMAT!r}", f'set "format": "{FORMAT}" (or convert with a jawgauge importer)')
    drive = load_drive(path / "drive.csv")
    frames = load_frames(path) if (path / "frames.csv").exists() else None
    if frames is None and ((path / "frames").is_dir() or any(path.glob("video.*"))):
        raise InputError(path / "frames.csv", "frames are present but frames.csv is missing", "write frames.csv with columns frame,t_s (camera clock)")
    jaw = load_jaw(path / JAW_FILE) if (path / JAW_FILE).exists() else None
    truth = load_truth(path / "truth.csv") if (path / "truth.csv").exists() else None
    return Recording(meta=meta, drive=drive, frames=frames, jaw=jaw, truth=truth, path=path)


# ----------------------------------------------------------------- writer
def _columns(stream, skip=("video", "image_dir")) -> dict:
    return {f.name: getattr(stream, f.name) for f in dataclasses.fields(stream) if f.name not in skip and getattr(stream, f.name) is not None}


_FORMATS = {"t_s": "%.9f", "frame": "%d", "stage": "%d", "trigger": "%d"}


def write_streams(folder: Path, rec: Recording) -> None:
    """Write the streams of ``rec`` into an existing folder (no atomicity)."""
    meta = {"format": FORMAT, **{k: v for k, v in rec.meta.items() if k != "format"}}
    write_json(folder / "meta.json", meta)
    write_csv(folder / "drive.csv", _columns(rec.drive), _FORMATS)
    for name in ("jaw", "truth"):
        s = getattr(rec, name)
        if s is not None:
            write_csv(folder / f"{name}.csv", _columns(s), _FORMATS)
    if rec.frames is not None:
        write_csv(folder / "frames.csv", _columns(rec.frames), _FORMATS)


def write_recording(path, rec: Recording, overwrite: bool = False, frame_writer=None) -> Path:
    """Write ``rec`` as a recording folder, whole or not at all.

    Parameters
    ----------
    path : path-like
        Output folder; it must not exist unless ``overwrite``.
    rec : Recording
        The streams. If ``rec.frames`` points to an existing video or image
        folder, it is copied; otherwise ``frame_writer(tmp_folder)`` must
        create ``video.*`` or ``frames/`` itself.
    frame_writer : callable, optional
        Called with the temporary folder to write the frames.
    """
    path = Path(path)
    with atomic_directory(path, overwrite=overwrite) as tmp:
        write_streams(tmp, rec)
        if frame_writer is not None:
            frame_writer(tmp)
        elif rec.frames is not None:
            if rec.frames.video is not None:
                shutil.copy2(rec.frames.video, tmp / ("video" + rec.frames.video.suffix.lower()))
            else:
                shutil.copytree(rec.frames.image_dir, tmp / "frames")
        # validate what was written before it becomes visible
        load_recording(tmp)
    return path

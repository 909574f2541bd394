"""Camera frames on disk: reading and writing image folders and video files.

One reader serves every consumer (the measurement, the Rerun logging, the
demo, the calibration): :func:`open_source` opens a recording folder, a video
file or a folder of images as an iterable of ``(frame_number, time_s, image)``;
:func:`open_frames` does the same for a loaded recording's frames stream.
Images come out as they are stored (uint8 or uint16, grey or BGR colour; a
16-bit FFV1 video stays 16-bit grey). Anything unreadable raises
:class:`jawgauge.io.InputError` naming the file and the frame; a source opened
with ``unreadable="mark"`` instead yields an :class:`UnreadableFrame` in place
of an image file that cannot be decoded, so that one bad file among many costs
one frame, not the run.

Writing: :func:`write_image_folder` writes one lossless PNG per frame, named
by its frame number (``000123.png``), each file atomically (8-bit frames give
8-bit PNGs, 12- and 16-bit frames 16-bit PNGs); :func:`write_video` writes a
video through ``cv2.VideoWriter``, the default ``FFV1`` in a ``.mkv`` being
lossless for 8-bit and 16-bit grey, ``mp4v`` and ``MJPG`` **lossy** (8-bit
only: fine to look at, not for measuring sub-pixel edges). The file appears
only once complete.

Examples
--------
>>> import tempfile, pathlib
>>> out = pathlib.Path(tempfile.mkdtemp())
>>> frames = [np.full((8, 8), i, dtype=np.uint8) for i in range(3)]
>>> write_image_folder(out / "frames", frames, [0, 1, 5])
3
>>> [(n, int(im[0, 0])) for n, _, im in open_source(out / "frames")]
[(0, 0), (1, 1), (5, 2)]
"""

from __future__ import annotations

import dataclasses
import os
import queue
import re
import tempfile
import threading
from collections import deque
from collections.abc import Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .io import InputError, ParameterError, atomic_write_bytes
from .progress import progress
from .recording import IMAGE_SUFFIXES, FramesStream, load_frames

__all__ = [
    "FrameSource",
    "UnreadableFrame",
    "UNREADABLE",
    "open_source",
    "open_frames",
    "read_image",
    "read_grey_image",
    "frame_filename",
    "natural_key",
    "IMAGE_ORDERS",
    "write_image_folder",
    "write_video",
    "read_ahead",
    "READ_AHEAD_FRAMES",
    "LOSSLESS_CODECS",
    "VIDEO_CODECS",
]

#: frames decoded ahead of the consumer by the reader thread (:meth:`FrameSource.__iter__`)
READ_AHEAD_FRAMES = 4

#: codec → default container suffix
VIDEO_CODECS = {"FFV1": ".mkv", "mp4v": ".mp4", "MJPG": ".avi"}
LOSSLESS_CODECS = ("FFV1",)


def frame_filename(frame_number: int) -> str:
    """``000123.png``: the frame number, zero-padded to (at least) 6 digits."""
    n = int(frame_number)
    if n < 0:
        raise ValueError(f"frame numbers are non-negative, got {n}")
    return f"{n:06d}.png"


def _check_frame(img: np.ndarray, i: int) -> np.ndarray:
    img = np.asarray(img)
    if img.ndim != 2 or img.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"frame {i}: expected a 2-D uint8 or uint16 grey image, got shape {img.shape} dtype {img.dtype}")
    return img


def write_image_folder(folder, frames_iter: Iterable[np.ndarray], frame_numbers, *, png_compression: int = 1, show_progress: bool | None = None) -> int:
    """Write frames as ``folder/<frame>.png``, one lossless PNG per frame.

    Parameters
    ----------
    folder : path-like
        The image folder itself (for a recording: ``<recording>/frames``);
        created if missing. Existing files of the same names are replaced.
    frames_iter : iterable of ndarray
        2-D uint8 (8-bit PNG) or uint16 (16-bit PNG; 12-bit values stored as they are) frames.
    frame_numbers : sequence of int
        One number per frame, strictly increasing (dropped frames simply skip numbers).
    png_compression : int
        zlib level 0–9 (1: fast; all levels are lossless).

    Returns
    -------
    int
        The number of frames written.
    """
    folder = Path(folder)
    numbers = np.asarray(frame_numbers, dtype=np.int64).ravel()
    if numbers.size and (np.any(np.diff(numbers) <= 0) or numbers[0] < 0):
        raise ValueError("frame_numbers must be non-negative and strictly increasing")
    folder.mkdir(parents=True, exist_ok=True)
    params = [cv2.IMWRITE_PNG_COMPRESSION, int(png_compression)]
    count = 0
    it = iter(frames_iter)
    # PNG encoding and the file write release the GIL: do them on worker threads
    # while the caller's iterator renders the next frame (a bounded queue keeps
    # memory flat and surfaces the first error promptly)
    pending: deque = deque()
    with ThreadPoolExecutor(max_workers=2) as pool:
        for i, n in enumerate(progress(numbers, desc="writing frames", unit="frame", enabled=show_progress)):
            try:
                img = next(it)
            except StopIteration:
                raise ValueError(f"{numbers.size} frame numbers but only {i} frames") from None
            img = np.array(_check_frame(img, i), copy=True, order="C")
            pending.append(pool.submit(_write_png, folder / frame_filename(n), img, params, int(n)))
            while len(pending) > 8:
                pending.popleft().result()
            count += 1
        for job in pending:
            job.result()
    if next(it, None) is not None:
        raise ValueError(f"more frames than the {numbers.size} frame numbers")
    return count


def _write_png(path: Path, img: np.ndarray, params, n: int) -> None:
    ok, buf = cv2.imencode(".png", img, params)
    if not ok:
        raise RuntimeError(f"PNG encoding of frame {n} failed")
    atomic_write_bytes(path, buf.tobytes())


def write_video(path, frames_iter: Iterable[np.ndarray], fps: float, codec: str = "FFV1", *, total: int | None = None, show_progress: bool | None = None) -> Path:
    """Write grey frames to a video file, whole or not at all.

    Parameters
    ----------
    path : path-like
        Output file; its suffix picks the container (``.mkv`` for FFV1).
    frames_iter : iterable of ndarray
        2-D frames of one size, all uint8, or all uint16 (FFV1 only).
    fps : float
        Nominal frame rate stored in the file (the true times live in frames.csv).
    codec : "FFV1" | "mp4v" | "MJPG"
        FFV1 is lossless (8 and 16 bit); mp4v and MJPG are lossy, 8-bit only.
    total : int, optional
        Number of frames, for the progress bar.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    if codec not in VIDEO_CODECS:
        raise ValueError(f"codec must be one of {sorted(VIDEO_CODECS)}, got {codec!r}")
    if not (fps > 0):
        raise ValueError("fps must be positive")
    path.parent.mkdir(parents=True, exist_ok=True)
    # the temporary file keeps the container suffix, which FFmpeg uses to pick the muxer
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".tmp" + path.suffix, dir=path.parent)
    os.close(fd)
    writer = None
    try:
        shape = dtype = None
        for i, img in enumerate(progress(frames_iter, desc="writing video", total=total, unit="frame", enabled=show_progress)):
            img = _check_frame(img, i)
            if writer is None:
                shape, dtype = img.shape, img.dtype
                h, w = shape
                fourcc = cv2.VideoWriter_fourcc(*codec)
                params = [cv2.VIDEOWRITER_PROP_IS_COLOR, 0]
                if dtype == np.uint16:
                    if codec not in LOSSLESS_CODECS:
                        raise ValueError(f"16-bit frames need the FFV1 codec ({codec} is 8-bit only)")
                    params += [cv2.VIDEOWRITER_PROP_DEPTH, cv2.CV_16U]
                with _quiet_video_io():  # a writer that cannot open is our RuntimeError below
                    writer = cv2.VideoWriter(tmp, cv2.CAP_FFMPEG, fourcc, float(fps), (w, h), params)
                if not writer.isOpened():
                    raise RuntimeError(f"cv2.VideoWriter could not open {codec} for {path.suffix} (try FFV1 with .mkv)")
            elif img.shape != shape or img.dtype != dtype:
                raise ValueError(f"frame {i}: {img.shape} {img.dtype} differs from the first frame's {shape} {dtype}")
            writer.write(np.ascontiguousarray(img))
        if writer is None:
            raise ValueError("no frames to write")
        writer.release()
        writer = None
        os.replace(tmp, path)
    except BaseException:
        if writer is not None:
            writer.release()
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


# ----------------------------------------------------------------- reading
_TRAILING_DIGITS = re.compile(r"(\d+)$")


def read_image(path, *, frame: int | None = None) -> np.ndarray:
    """Read one image file unchanged (8/16-bit, grey or colour).

    Raises
    ------
    InputError
        If the file is missing, empty or cannot be decoded.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "the image file does not exist", "check the path", line=frame, what="frame")
    if path.stat().st_size == 0:
        raise InputError(path, "the image file is empty (0 bytes)", "re-export the image", line=frame, what="frame")
    data = np.fromfile(path, dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise InputError(path, "the image cannot be decoded (corrupt or not an image)", "re-export the image as PNG or TIFF", line=frame, what="frame")
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    return img


def read_grey_image(path, *, frame: int | None = None) -> np.ndarray:
    """:func:`read_image`, converted to one grey channel (depth kept)."""
    img = read_image(path, frame=frame)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    return img


#: how the reason of an :class:`UnreadableFrame` begins (a measurement's summary counts them by it)
UNREADABLE = "unreadable image"


@dataclass(frozen=True)
class UnreadableFrame:
    """Yielded in place of an image whose file cannot be read (a source opened with ``unreadable="mark"``).

    ``reason`` says why, naming the file (the frame number travels beside it).
    """

    reason: str


@dataclass(frozen=True)
class FrameSource:
    """An iterable of ``(frame_number, time_s, image)``.

    Attributes
    ----------
    path : the input (recording folder, video file or image folder)
    kind : "recording", "video" or "images"
    n_frames : number of frames expected (from frames.csv, the folder, or the
        video header; ``None`` when the video does not say)
    fps : frame rate used for ``time_s`` when the source carries no
        timestamps (None: times are NaN)
    unreadable : "raise" (an image file that cannot be read raises
        :class:`~jawgauge.io.InputError`) or "mark" (it is yielded as an
        :class:`UnreadableFrame`)
    """

    path: Path
    kind: str
    n_frames: int | None
    fps: float | None
    _frames: tuple = ()
    _times: tuple = ()
    _files: tuple = ()
    _video: Path | None = None
    unreadable: str = "raise"

    def __len__(self) -> int:
        return int(self.n_frames or 0)

    @property
    def file_names(self) -> tuple | None:
        """An image folder's file names, one per frame in reading order (None for a video or a recording)."""
        return tuple(f.name for f in self._files) if self.kind == "images" else None

    def __iter__(self):
        # OpenCV's decoders release the GIL: a reader thread decodes the next frames while the
        # consumer measures this one; the frames, their order and any error are those of a plain read
        yield from read_ahead(self._iter_in_order(), READ_AHEAD_FRAMES)

    def _iter_in_order(self):
        if self._video is not None:
            yield from self._iter_video()
        else:
            for n, t, f in zip(self._frames, self._times, self._files):
                yield int(n), float(t), self._image(f, int(n))

    def sample(self, positions):
        """The frames at ``positions`` (row indices, increasing) as ``(frame_number, time_s, image)``:
        image files are read directly, a video is decoded up to the last position."""
        wanted = sorted(set(int(p) for p in positions))
        if self._video is None:
            for i in wanted:
                yield int(self._frames[i]), float(self._times[i]), self._image(self._files[i], int(self._frames[i]))
            return
        want = set(wanted)
        for k, item in enumerate(self):
            if k in want:
                yield item
            if k >= wanted[-1]:
                return

    def _image(self, path, n: int):
        """The image of frame ``n``, or (``unreadable="mark"``) an :class:`UnreadableFrame` saying why not."""
        try:
            return read_image(path, frame=n)
        except InputError as exc:
            if self.unreadable != "mark":
                raise
            return UnreadableFrame(f"{UNREADABLE} {Path(path).name}: {exc.problem}")

    def _iter_video(self):
        path = self._video
        cap = _open_video(path)
        try:
            expected = self.n_frames
            k = 0
            while True:
                good, img = cap.read()
                if not good:
                    break
                if expected is not None and k >= expected and self.kind == "recording":
                    raise InputError(path, f"the video holds more frames than frames.csv has rows ({expected})", "write one frames.csv row per video frame", line=k, what="frame")
                if self._frames:
                    n, t = int(self._frames[k]), float(self._times[k])
                else:
                    n = k
                    t = k / self.fps if self.fps else float("nan")
                yield n, t, img
                k += 1
            if k == 0:
                raise InputError(path, "the video holds no readable frame (empty or corrupt)", "re-export the video", line=0, what="frame")
            if expected is not None and k < expected:
                raise InputError(
                    path,
                    f"the video ends after {k} frames but {expected} were expected (truncated or corrupt)",
                    "re-export the video, or delete the frames.csv rows of the frames that are missing",
                    line=k, what="frame",
                )
        finally:
            cap.release()


_DONE = object()


def read_ahead(items: Iterator, depth: int) -> Iterator:
    """Yield what ``items`` yields, while a thread already takes the next ``depth`` items from it.

    The items come in the same order; an exception ``items`` raises is raised here where its
    item would have come. Stopping early (``break``, ``close()``) stops the thread and closes
    ``items`` (a video is released) before this generator returns.

    Examples
    --------
    >>> list(read_ahead(iter(range(5)), 2))
    [0, 1, 2, 3, 4]
    """
    if depth < 1:
        raise ValueError(f"depth must be >= 1, not {depth}")
    ready: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def hand_over(entry) -> bool:
        while not stop.is_set():
            try:
                ready.put(entry, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def reader():
        try:
            for item in items:
                if not hand_over((item, None)):
                    return
            hand_over((_DONE, None))
        except BaseException as exc:  # raised in the consumer, at the item it replaces
            hand_over((_DONE, exc))
        finally:
            close = getattr(items, "close", None)
            if close is not None:
                close()

    thread = threading.Thread(target=reader, name="jawgauge-read-ahead", daemon=True)
    thread.start()
    try:
        while True:
            item, exc = ready.get()
            if item is _DONE:
                if exc is not None:
                    raise exc
                return
            yield item
    finally:
        stop.set()
        thread.join()


@contextmanager
def _quiet_video_io():
    """OpenCV's and FFmpeg's own terminal messages off while a video is opened: on a bad file they print
    ``[ WARN:0@…] global cap.cpp:… open VIDEOIO(FFMPEG)`` and ``[mov,mp4…] moov atom not found`` where our own
    error (the file, the frame, the fix) says it better. OpenCV reads ``OPENCV_FFMPEG_LOGLEVEL`` once, when it first
    uses FFmpeg in this process; the variable and the log level are restored after."""
    level = cv2.utils.logging.getLogLevel()
    before = os.environ.get(_FFMPEG_LOG_VARIABLE)
    if before is None:
        os.environ[_FFMPEG_LOG_VARIABLE] = "-8"  # AV_LOG_QUIET (a user's own setting is kept)
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
    try:
        yield
    finally:
        cv2.utils.logging.setLogLevel(level)
        if before is None:
            os.environ.pop(_FFMPEG_LOG_VARIABLE, None)


_FFMPEG_LOG_VARIABLE = "OPENCV_FFMPEG_LOGLEVEL"


def _open_video(path: Path):
    """A ``cv2.VideoCapture`` on ``path``; an FFV1 video decodes as stored
    (GRAY8/GRAY16LE: no colour round trip, 16 bit kept)."""
    with _quiet_video_io():
        cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
    if not cap.isOpened():
        cap.release()
        raise InputError(path, "the video cannot be opened (corrupt, truncated or an unknown codec)", "re-export the video (mp4/avi/mkv) or export the frames as PNG images")
    fourcc = int(cap.get(cv2.CAP_PROP_FOURCC)).to_bytes(4, "little").decode("ascii", "replace")
    if fourcc.upper() == "FFV1":
        cap.release()
        # OpenCV warns that GRAY8/GRAY16LE are the only formats it has tested unconverted: ours are those
        with _quiet_video_io():
            cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG, [cv2.CAP_PROP_CONVERT_RGB, 0])
    return cap


def _frame_number(p: Path) -> int | None:
    m = _TRAILING_DIGITS.search(p.stem)
    return int(m.group(1)) if m else None


#: how an image folder's files are ordered: ``natural`` (digit runs compared as numbers), ``name`` (plain text)
IMAGE_ORDERS = ("natural", "name")
_DIGIT_RUNS = re.compile(r"(\d+)")


def natural_key(name: str) -> tuple:
    """Sort key comparing digit runs as numbers: ``2_degree.jpg`` before ``10_degree.jpg``.

    Examples
    --------
    >>> sorted(["10_degree.jpg", "2_degree.jpg", "1_degree.jpg"], key=natural_key)
    ['1_degree.jpg', '2_degree.jpg', '10_degree.jpg']
    """
    # (kind, value, text) per run keeps the key total (a number never meets a string); numbers sort
    # before text, as digits do before letters in plain order
    return tuple((0, int(run), run) if run.isdigit() else (1, 0, run) for run in _DIGIT_RUNS.split(name) if run)


def _image_folder(path: Path, fps: float | None, order: str = "natural") -> FrameSource:
    found = [p for p in path.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES]
    if not found:
        raise InputError(path, "the folder holds no images (png, tif, jpg ...)", "point to a folder of images, a video, or a recording folder")
    files = sorted(found, key=(lambda p: natural_key(p.name)) if order == "natural" else (lambda p: p.name))
    numbers = [_frame_number(p) for p in files]
    if all(n is not None for n in numbers) and len(set(numbers)) == len(numbers) and (order == "natural" or numbers == sorted(numbers)):
        # names ending in distinct frame numbers (000123.png): read in number order, numbered by it
        rank = np.argsort(numbers, kind="stable")
        files = [files[i] for i in rank]
        frames = [numbers[i] for i in rank]
    else:
        # otherwise frames are counted in the chosen order of the names
        frames = list(range(len(files)))
    times = [n / fps if fps else float("nan") for n in frames]
    return FrameSource(path, "images", len(files), fps, tuple(frames), tuple(times), tuple(files))


def _video_file(path: Path, fps: float | None) -> FrameSource:
    if path.stat().st_size == 0:
        raise InputError(path, "the video file is empty (0 bytes)", "re-export the video", line=0, what="frame")
    cap = _open_video(path)
    try:
        count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        header_fps = float(cap.get(cv2.CAP_PROP_FPS))
    finally:
        cap.release()
    use_fps = fps if fps else (header_fps if header_fps > 0 else None)
    return FrameSource(path, "video", count if count > 0 else None, use_fps, _video=path)


def _recording(path: Path, fps: float | None) -> FrameSource:
    if not (path / "frames.csv").is_file():
        raise InputError(path / "frames.csv", "the recording has no frames.csv, so no camera frames", "record or simulate with a camera (frames.csv + video.* or frames/)")
    return open_frames(load_frames(path), path=path, fps=fps)


def open_frames(frames: FramesStream, *, path=None, fps: float | None = None) -> FrameSource:
    """The frames of a loaded recording (``Recording.frames``) as a :class:`FrameSource`.

    Times come from ``frames.csv`` (camera clock); ``fps`` is only recorded.
    """
    numbers = tuple(int(n) for n in frames.frame)
    times = tuple(float(t) for t in frames.t_s)
    where = Path(path) if path is not None else (frames.video or frames.image_dir)
    if frames.video is not None:
        if frames.video.stat().st_size == 0:
            raise InputError(frames.video, "the video file is empty (0 bytes)", "re-export the video", line=0, what="frame")
        return FrameSource(where, "recording", len(numbers), fps, numbers, times, (), _video=frames.video)
    files = tuple(frames.image_path(n) for n in numbers)
    return FrameSource(where, "recording", len(numbers), fps, numbers, times, files)


def open_source(path, fps: float | None = None, *, order: str = "natural", unreadable: str = "raise") -> FrameSource:
    """Open a recording folder, a video file or a folder of images.

    Parameters
    ----------
    path : path-like
        A ``jawgauge-recording/1`` folder (timestamps from ``frames.csv``,
        frames from ``video.*`` or ``frames/``), a video file (mp4, avi, mkv),
        or a folder of PNG/TIFF/JPEG images whose names end in the frame
        number (``000123.png``).
    fps : float, optional
        Frame rate for ``time_s = frame / fps`` where the source has no
        timestamps: image folders, and videos (default: the video's own rate).
        Recordings always use ``frames.csv``.
    order : "natural" or "name"
        How an image folder is ordered: ``natural`` (the default) compares the
        digit runs of the names as numbers, so ``2_degree.jpg`` comes before
        ``10_degree.jpg``; ``name`` is plain text order. Names ending in
        distinct frame numbers (``000123.png``) are numbered by them.
    unreadable : "raise" or "mark"
        What an image file that cannot be read does while iterating: raise
        :class:`~jawgauge.io.InputError` (default), or come out as an
        :class:`UnreadableFrame` in place of the image.

    Returns
    -------
    FrameSource
        Iterate it for ``(frame_number, time_s, image)``.

    Raises
    ------
    InputError
        Missing path, empty folder, unreadable video or image (naming the frame).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _ = cv2.imwrite(str(d / "000007.png"), np.zeros((4, 6), np.uint8))
    >>> [(n, t, im.shape) for n, t, im in open_source(d, fps=10.0)]
    [(7, 0.7, (4, 6))]
    """
    path = Path(path)
    if order not in IMAGE_ORDERS:
        raise InputError(path, f"unknown image order {order!r}", f"use one of {', '.join(IMAGE_ORDERS)}")
    if unreadable not in ("raise", "mark"):
        raise ValueError(f"unreadable must be 'raise' or 'mark', got {unreadable!r}")
    source = _open_source(path, fps, order)
    return dataclasses.replace(source, unreadable=unreadable) if unreadable != source.unreadable else source


def _open_source(path: Path, fps: float | None, order: str) -> FrameSource:
    if fps is not None and not (np.isfinite(fps) and fps > 0):
        raise ParameterError("fps", f"{{name}} must be a positive number, got {fps}", "pass the camera frame rate in frames per second", path=path)
    if not path.exists():
        raise InputError(path, "the input does not exist", "point to a recording folder, a video file or a folder of images")
    if path.is_dir():
        if (path / "meta.json").is_file() or (path / "frames.csv").is_file():
            return _recording(path, fps)
        return _image_folder(path, fps, order)
    if path.suffix.lower() in IMAGE_SUFFIXES:
        n = _frame_number(path)
        n = 0 if n is None else n
        t = n / fps if fps else float("nan")
        return FrameSource(path, "images", 1, fps, (n,), (t,), (path,))
    return _video_file(path, fps)

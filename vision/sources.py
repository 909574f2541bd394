"""Frame sources: recording folders, video files and folders of images, each an
iterable of ``(frame_number, time_s, image)``.

Images come out as they are stored (uint8 or uint16, grey or BGR colour);
:func:`jawgauge.vision.edges.to_float_image` turns them into grey 0–1 floats.
Anything unreadable raises :class:`jawgauge.io.InputError` naming the file and
the frame.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from jawgauge.io import InputError
from jawgauge.recording import IMAGE_SUFFIXES, VIDEO_SUFFIXES, load_frames

__all__ = ["FrameSource", "open_source", "read_image", "VIDEO_EXTENSIONS"]

VIDEO_EXTENSIONS = tuple(sorted(set(VIDEO_SUFFIXES) | {".mp4", ".avi", ".mkv", ".mov"}))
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
    """

    path: Path
    kind: str
    n_frames: int | None
    fps: float | None
    _frames: tuple = ()
    _times: tuple = ()
    _files: tuple = ()
    _video: Path | None = None

    def __len__(self) -> int:
        return int(self.n_frames or 0)

    def __iter__(self):
        if self._video is not None:
            yield from self._iter_video()
        else:
            for n, t, f in zip(self._frames, self._times, self._files):
                yield int(n), float(t), read_image(f, frame=int(n))

    def _iter_video(self):
        path = self._video
        cap = cv2.VideoCapture(str(path))
        try:
            if not cap.isOpened():
                raise InputError(path, "the video cannot be opened (corrupt, truncated or an unknown codec)", "re-export the video (mp4/avi/mkv) or export the frames as PNG images")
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


def _frame_number(p: Path) -> int | None:
    m = _TRAILING_DIGITS.search(p.stem)
    return int(m.group(1)) if m else None


def _image_folder(path: Path, fps: float | None) -> FrameSource:
    files = sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise InputError(path, "the folder holds no images (png, tif, jpg ...)", "point to a folder of images, a video, or a recording folder")
    numbers = [_frame_number(p) for p in files]
    if all(n is not None for n in numbers) and len(set(numbers)) == len(numbers):
        order = np.argsort(numbers, kind="stable")
        files = [files[i] for i in order]
        frames = [numbers[i] for i in order]
    else:
        # names without distinct numbers: frames are counted in name order
        frames = list(range(len(files)))
    times = [n / fps if fps else float("nan") for n in frames]
    return FrameSource(path, "images", len(files), fps, tuple(frames), tuple(times), tuple(files))


def _video_file(path: Path, fps: float | None) -> FrameSource:
    if path.stat().st_size == 0:
        raise InputError(path, "the video file is empty (0 bytes)", "re-export the video", line=0, what="frame")
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise InputError(path, "the video cannot be opened (corrupt, truncated or an unknown codec)", "re-export the video (mp4/avi/mkv) or export the frames as PNG images")
        count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        header_fps = float(cap.get(cv2.CAP_PROP_FPS))
    finally:
        cap.release()
    use_fps = fps if fps else (header_fps if header_fps > 0 else None)
    return FrameSource(path, "video", count if count > 0 else None, use_fps, _video=path)


def _recording(path: Path, fps: float | None) -> FrameSource:
    if not (path / "frames.csv").is_file():
        raise InputError(path / "frames.csv", "the recording has no frames.csv, so no camera frames", "record or simulate with a camera (frames.csv + video.* or frames/)")
    fs = load_frames(path)
    frames = tuple(int(n) for n in fs.frame)
    times = tuple(float(t) for t in fs.t_s)
    if fs.video is not None:
        if fs.video.stat().st_size == 0:
            raise InputError(fs.video, "the video file is empty (0 bytes)", "re-export the video", line=0, what="frame")
        return FrameSource(path, "recording", len(frames), fps, frames, times, (), _video=fs.video)
    files = tuple(fs.image_path(n) for n in frames)
    return FrameSource(path, "recording", len(frames), fps, frames, times, files)


def open_source(path, fps: float | None = None) -> FrameSource:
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
    if fps is not None and not (np.isfinite(fps) and fps > 0):
        raise InputError(path, f"--fps must be a positive number, got {fps}", "pass the camera frame rate in frames per second")
    if not path.exists():
        raise InputError(path, "the input does not exist", "point to a recording folder, a video file or a folder of images")
    if path.is_dir():
        if (path / "meta.json").is_file() or (path / "frames.csv").is_file():
            return _recording(path, fps)
        return _image_folder(path, fps)
    if path.suffix.lower() in IMAGE_SUFFIXES:
        n = _frame_number(path)
        n = 0 if n is None else n
        t = n / fps if fps else float("nan")
        return FrameSource(path, "images", 1, fps, (n,), (t,), (path,))
    return _video_file(path, fps)

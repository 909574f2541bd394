"""Writing (and reading back) frames: a lossless image folder or a video file.

* :func:`write_image_folder` writes one PNG per frame, named by its frame
  number (``000123.png``), each file atomically. 8-bit frames give 8-bit PNGs,
  12- and 16-bit frames (uint16) 16-bit PNGs; PNG is lossless.
* :func:`write_video` writes a video through ``cv2.VideoWriter``; the default
  ``FFV1`` in a ``.mkv`` is lossless for 8-bit and 16-bit grey. ``mp4v`` and
  ``MJPG`` are **lossy** (8-bit only): fine to look at, not for measuring
  sub-pixel edges. The file appears only once complete.

Examples
--------
>>> import numpy as np, tempfile, pathlib
>>> out = pathlib.Path(tempfile.mkdtemp())
>>> frames = [np.full((8, 8), i, dtype=np.uint8) for i in range(3)]
>>> write_image_folder(out / "frames", frames, [0, 1, 5])
3
>>> sorted(p.name for p in (out / "frames").iterdir())
['000000.png', '000001.png', '000005.png']
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable, Iterator
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np

from jawgauge.io import InputError, atomic_write_bytes
from jawgauge.progress import progress

__all__ = [
    "frame_filename",
    "write_image_folder",
    "write_video",
    "read_image_folder",
    "read_video",
    "LOSSLESS_CODECS",
    "VIDEO_CODECS",
]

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
def read_image_folder(folder) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(frame_number, image)`` for every ``<number>.png`` in ``folder``, in frame order (unchanged depth)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "the image folder does not exist", "check the path")
    items = []
    for p in folder.iterdir():
        if p.suffix.lower() == ".png" and p.stem.isdigit():
            items.append((int(p.stem), p))
    for n, p in sorted(items):
        img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise InputError(p, "the image cannot be decoded", "re-export the frame as PNG", line=n, what="frame")
        if img.ndim == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
        yield n, img


def read_video(path) -> Iterator[np.ndarray]:
    """Yield the frames of a video as 2-D grey arrays (uint8, or uint16 for 16-bit FFV1), undecoded depth kept."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "the video file does not exist", "check the path")
    cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
    if not cap.isOpened():
        raise InputError(path, "the video cannot be opened", "re-encode it (FFV1 .mkv is lossless)")
    fourcc = int(cap.get(cv2.CAP_PROP_FOURCC)).to_bytes(4, "little").decode("ascii", "replace")
    if fourcc.upper() == "FFV1":
        # FFV1 grey decodes to GRAY8/GRAY16LE: take it as it is (keeps 16 bit, no colour round trip)
        cap.release()
        cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG, [cv2.CAP_PROP_CONVERT_RGB, 0])
    try:
        while True:
            ok, img = cap.read()
            if not ok:
                break
            if img.ndim == 3:
                img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
            yield img
    finally:
        cap.release()

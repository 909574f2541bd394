"""Lossy round trips of frames: JPEG through ``cv2.imencode``/``cv2.imdecode``,
and video through ``cv2.VideoWriter``/``cv2.VideoCapture``.

Which video codecs the installed OpenCV can write is found by trying
(:func:`writable_fourccs`), never assumed: an OpenCV wheel without an H.264
encoder opens no ``avc1`` writer.

Examples
--------
>>> img = np.tile(np.arange(64, dtype=np.uint8) * 4, (48, 1))
>>> back = jpeg_roundtrip(img, 85)
>>> back.shape, back.dtype, bool(np.abs(back.astype(int) - img).max() < 12)
((48, 64), dtype('uint8'), True)
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

import cv2
import numpy as np

__all__ = ["jpeg_roundtrip", "jpeg_frames", "writable_fourccs", "video_roundtrip"]


def jpeg_roundtrip(image, quality: int) -> np.ndarray:
    """Encode a grey 8-bit image as JPEG at ``quality`` (0–100) and decode it again."""
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim != 2:
        raise ValueError(f"expected a 2-D uint8 image, got {img.dtype} {img.shape}")
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("cv2.imencode could not write a JPEG")
    return cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)


def jpeg_frames(frames: Iterable, quality: int) -> Iterator[tuple[int, float, np.ndarray]]:
    """``(n, t, image)`` frames, each through :func:`jpeg_roundtrip`."""
    for n, t, img in frames:
        yield n, t, jpeg_roundtrip(img, quality)


@contextlib.contextmanager
def _quiet_stderr():
    """Silence the C libraries' complaints while probing codecs (FFmpeg prints to fd 2)."""
    try:
        fd = os.dup(2)
    except OSError:
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(fd, 2)
        os.close(fd)


def _suffix(fourcc: str) -> str:
    return ".avi" if fourcc.upper() in ("MJPG", "XVID", "FFV1") else ".mp4"


def writable_fourccs(candidates=("mp4v", "avc1"), size_px=(64, 48)) -> tuple[str, ...]:
    """The codecs among ``candidates`` that this OpenCV can write and read back.

    Each is tried: a writer must open, take three frames, and the file must
    decode to three frames of the right size.
    """
    good = []
    w, h = size_px
    with tempfile.TemporaryDirectory() as tmp:
        for cc in candidates:
            path = str(Path(tmp) / f"probe_{cc}{_suffix(cc)}")
            with _quiet_stderr():
                wr = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*cc), 10.0, (w, h), True)
                opened = wr.isOpened()
                if opened:
                    for i in range(3):
                        wr.write(np.full((h, w, 3), 60 * i, np.uint8))
                wr.release()
                n = 0
                if opened and os.path.exists(path) and os.path.getsize(path) > 0:
                    cap = cv2.VideoCapture(path)
                    while True:
                        ok, fr = cap.read()
                        if not ok:
                            break
                        n += fr.shape[:2] == (h, w)
                    cap.release()
            if n == 3:
                good.append(cc)
    return tuple(good)


def video_roundtrip(frames: Iterable, fourcc: str = "mp4v", *, fps: float = 30.0, workdir=None) -> list[tuple[int, float, np.ndarray]]:
    """Write grey ``(n, t, image)`` frames as a video with ``fourcc`` and read them back.

    Frames are written as BGR (grey repeated, which every codec accepts) and
    read back as grey. Returns the decoded frames with the same numbers and
    times; raises RuntimeError if the codec cannot be written or frames are
    lost (check :func:`writable_fourccs` first). ``workdir``: where the
    temporary file goes (default a fresh temporary directory, removed after).
    """
    frames = list(frames)
    if not frames:
        return []
    h, w = frames[0][2].shape[:2]
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        path = str(Path(tmp) / f"roundtrip{_suffix(fourcc)}")
        with _quiet_stderr():
            wr = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*fourcc), float(fps), (w, h), True)
        if not wr.isOpened():
            raise RuntimeError(f"this OpenCV cannot write {fourcc!r} video")
        for _, _, img in frames:
            wr.write(cv2.cvtColor(np.asarray(img, np.uint8), cv2.COLOR_GRAY2BGR))
        wr.release()
        cap = cv2.VideoCapture(path)
        out = []
        for n, t, _ in frames:
            ok, fr = cap.read()
            if not ok:
                break
            out.append((n, t, cv2.cvtColor(fr, cv2.COLOR_BGR2GRAY)))
        cap.release()
    if len(out) != len(frames):
        raise RuntimeError(f"{fourcc!r} video gave back {len(out)} of {len(frames)} frames")
    return out

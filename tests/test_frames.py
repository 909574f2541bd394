"""Reading frames ahead on a thread: the same frames, in the same order, the same errors where they were, nothing left running."""

from __future__ import annotations

import threading

import cv2
import numpy as np
import pytest

from jawgauge.frames import open_source, read_ahead, write_image_folder, write_video
from jawgauge.io import InputError


def _readers() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == "jawgauge-read-ahead"]


def _frames(n, h=48, w=64):
    rng = np.random.default_rng(3)
    return [rng.integers(0, 256, (h, w), dtype=np.uint8) for _ in range(n)]


def test_read_ahead_yields_every_item_in_order_and_raises_where_the_source_did():
    assert list(read_ahead(iter(range(100)), 3)) == list(range(100))

    def failing():
        yield from range(5)
        raise RuntimeError("item 5 is broken")

    got = []
    with pytest.raises(RuntimeError, match="item 5 is broken"):
        for x in read_ahead(failing(), 2):
            got.append(x)
    assert got == [0, 1, 2, 3, 4]
    assert not _readers()
    with pytest.raises(ValueError, match="depth"):
        list(read_ahead(iter(()), 0))


def test_stopping_early_stops_the_reader_and_closes_the_source():
    closed = threading.Event()

    def endless():
        try:
            k = 0
            while True:
                yield k
                k += 1
        finally:
            closed.set()

    it = read_ahead(endless(), 4)
    assert [next(it) for _ in range(3)] == [0, 1, 2]
    it.close()
    assert closed.is_set() and not _readers()


def test_an_image_folder_reads_as_plain_imread_does(tmp_path):
    frames = _frames(12)
    write_image_folder(tmp_path / "f", frames, range(0, 24, 2))
    got = list(open_source(tmp_path / "f", fps=10.0))
    assert [n for n, _, _ in got] == list(range(0, 24, 2))
    assert [t for _, t, _ in got] == pytest.approx([n / 10.0 for n in range(0, 24, 2)])
    for (n, _, img), ref in zip(got, frames):
        assert np.array_equal(img, cv2.imread(str(tmp_path / "f" / f"{n:06d}.png"), cv2.IMREAD_UNCHANGED)) and np.array_equal(img, ref)
    # a consumer that leaves after two frames leaves no reader behind
    for k, _ in enumerate(open_source(tmp_path / "f")):
        if k == 1:
            break
    assert not _readers()


def test_a_bad_image_raises_after_the_good_frames_before_it(tmp_path):
    write_image_folder(tmp_path / "f", _frames(6), range(6))
    (tmp_path / "f" / "000004.png").write_bytes(b"not a png")
    seen = []
    with pytest.raises(InputError, match="000004.png"):
        for n, _, _ in open_source(tmp_path / "f"):
            seen.append(n)
    assert seen == [0, 1, 2, 3] and not _readers()
    # marked instead of raised: the bad frame is an UnreadableFrame at its place, the others images
    kinds = [type(img).__name__ for _, _, img in open_source(tmp_path / "f", unreadable="mark")]
    assert kinds == ["ndarray"] * 4 + ["UnreadableFrame", "ndarray"]


def test_a_video_reads_as_a_plain_capture_and_is_released_when_left(tmp_path):
    frames = _frames(10)
    path = write_video(tmp_path / "v.mkv", frames, fps=25.0)
    # FFV1 decoded as stored (grey, no colour round trip), as jawgauge opens it
    cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG, [cv2.CAP_PROP_CONVERT_RGB, 0])
    plain = []
    while True:
        good, img = cap.read()
        if not good:
            break
        plain.append(img)
    cap.release()
    got = [img for _, _, img in open_source(path)]
    assert len(got) == len(plain) == 10
    assert all(np.array_equal(a, b) and np.array_equal(a, c) for a, b, c in zip(got, plain, frames))  # FFV1 is lossless
    src = open_source(path)
    assert [n for n, _, _ in src.sample([1, 3])] == [1, 3] and not _readers()

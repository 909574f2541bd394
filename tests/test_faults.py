"""What a lab's disk, files and hands do during a run, with real faults (no mocks).

A truncated image among many, a full tmpfs, a read-only mount, a real signal to a
real child process (the Rerun viewer, a batch on a real LocalCluster), two batches
into one folder at once.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.special import erf

from jawgauge.angles import read_angles_csv
from jawgauge.cli import main


def _edge_frames(folder: Path, angles_deg, ext: str = ".png") -> list[Path]:
    """One image per angle: a blurred straight edge through the centre, at that angle."""
    folder.mkdir(parents=True, exist_ok=True)
    y, x = np.mgrid[0:120, 0:160]
    paths = []
    for n, a in enumerate(angles_deg):
        r = np.radians(a)
        d = (x - 80) * np.sin(r) + (y - 60) * np.cos(r)
        path = folder / f"{n:06d}{ext}"
        cv2.imwrite(str(path), (60 + 120 * 0.5 * (1 + erf(d / 1.5))).astype(np.uint8))
        paths.append(path)
    return paths


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


# ------------------------------------------------------------------ 1. a frame that cannot be decoded
@pytest.mark.parametrize("ext", [".png", ".jpg"])
def test_a_truncated_image_is_a_frame_with_ok_0_and_measuring_goes_on(tmp_path, capsys, ext):
    angles = 5.0 + 0.5 * np.arange(12)
    files = _edge_frames(tmp_path / "frames", angles, ext)
    _truncate(files[7])
    out = tmp_path / "angles.csv"
    assert main(["measure", str(tmp_path / "frames"), "--fps", "10", "--out", str(out)]) == 0
    line = capsys.readouterr().out
    assert "12 frames, 11 ok" in line and "1 unreadable (frame 7)" in line
    a = read_angles_csv(out)
    assert a["ok"].tolist() == [1] * 7 + [0] + [1] * 4
    assert np.isnan(a["angle_deg"][7]) and a["frame"][7] == 7
    good = a["ok"] == 1
    # the other frames are measured as if the bad one were not there (JPEG: its 8x8 blocks bias the edge a little)
    tol = 0.05 if ext == ".png" else 0.3
    np.testing.assert_allclose(a["theta_deg"][good], (angles - angles[0])[good], atol=tol)


def test_strict_stops_at_the_first_unreadable_image(tmp_path, capsys):
    files = _edge_frames(tmp_path / "frames", 5.0 + np.arange(6))
    _truncate(files[3])
    out = tmp_path / "angles.csv"
    assert main(["measure", str(tmp_path / "frames"), "--fps", "10", "--out", str(out), "--strict"]) == 2
    err = capsys.readouterr().err
    assert "000003.png, frame 3: the image cannot be decoded" in err and "Fix:" in err
    assert not out.exists()


def test_when_no_frame_can_be_read_measure_stops(tmp_path, capsys):
    for f in _edge_frames(tmp_path / "frames", 5.0 + np.arange(4)):
        _truncate(f)
    out = tmp_path / "angles.csv"
    assert main(["measure", str(tmp_path / "frames"), "--fps", "10", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no frame can be read" in err and "000000.png" in err and "Fix:" in err
    assert not out.exists()

"""Size of a run's .rrd per minute of recording, and how fast it is written.

Drive streams at 1 kHz (motor angle, current, command, expected) plus camera
frames at 20 and 50 fps, each frame JPEG-encoded (the default, quality 90 and
75) side by side with raw pixels (the baseline), and the drive streams alone
side by side with the same samples as drive.csv.

Frames are a synthetic jaw edge: a dark wedge on a bright background, blurred
(sigma 1.5 px) with Gaussian sensor noise (sigma 2 grey levels), rotating slowly,
with 200 edge points and a fitted line as overlays. Sizes are measured on a
short recording and scaled to one minute: the size is a fixed part (blueprint,
properties, footer; measured on an empty run and printed) plus a part linear in
duration (every frame and every drive sample is stored once), and only the linear
part is scaled.

    python benchmarks/bench_rerun.py [--quick] [--size 640x480]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from jawgauge.io import write_csv
from jawgauge.rerun_log import RunLog, read_rrd, CAMERA_IMAGE, log_drive

DRIVE_HZ = 1000.0


def jaw_frame(width_px: int, height_px: int, angle_deg: float, rng: np.random.Generator) -> np.ndarray:
    """uint8 frame: a dark wedge (the jaw) whose upper edge is at ``angle_deg``, blurred and noisy."""
    import cv2

    y, x = np.mgrid[0:height_px, 0:width_px].astype(np.float32)
    cx, cy = 0.2 * width_px, 0.55 * height_px
    a = np.deg2rad(angle_deg)
    # signed distance to the edge line through (cx, cy); screen y up = image rows down
    d = -(x - cx) * np.sin(a) - (y - cy) * np.cos(a)
    img = np.where((d < 0) & (x > cx), 40.0, 200.0).astype(np.float32)
    img = cv2.GaussianBlur(img, (0, 0), 1.5)
    img += rng.normal(0.0, 2.0, img.shape).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8)


def edge_overlay(width_px: int, height_px: int, angle_deg: float, n: int = 200):
    cx, cy = 0.2 * width_px, 0.55 * height_px
    s = np.linspace(0, 0.7 * width_px, n)
    a = np.deg2rad(angle_deg)
    pts = np.column_stack([cx + s * np.cos(a), cy - s * np.sin(a)])
    return pts, pts[[0, -1]]


def drive_columns(duration_s: float, rng: np.random.Generator) -> dict:
    """1 kHz drive streams: a 0.5 Hz, ±30° sine with a noisy current."""
    n = int(round(duration_s * DRIVE_HZ))
    t = np.arange(n) / DRIVE_HZ
    motor = 30 * np.sin(2 * np.pi * 0.5 * t)
    current = 0.2 * np.cos(2 * np.pi * 0.5 * t) + rng.normal(0, 0.01, n)
    return {"t_s": t, "motor_angle_deg": motor, "motor_current_A": current, "command_deg": motor + 0.5, "expected_deg": motor - 0.5}


def write_run(path: Path, duration_s: float, fps: float | None, jpeg_quality, size, rng) -> float:
    """Write one run; returns wall seconds spent logging + closing."""
    d = drive_columns(duration_s, rng)
    frames = []
    if fps:
        w, h = size
        # pre-render a few frames so that rendering is not timed with the logging
        angles = 20 * np.sin(2 * np.pi * 0.5 * np.arange(int(duration_s * fps)) / fps)
        bank = {round(a, 1): jaw_frame(w, h, a, rng) for a in np.unique(np.round(angles, 0))}
        frames = [(i, i / fps, bank[round(float(np.round(a, 0)), 1)], *edge_overlay(w, h, a)) for i, a in enumerate(angles)]
    t0 = time.perf_counter()
    with RunLog(path) as log:
        log_drive(log, d["t_s"], d["motor_angle_deg"], d["motor_current_A"], d["command_deg"], expected_deg=d["expected_deg"])
        for i, tf, img, pts, line in frames:
            log.log_frame(i, tf, img, pts, line, jpeg_quality=jpeg_quality)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 s recordings instead of 12 s")
    ap.add_argument("--size", default="640x480", help="frame size WxH")
    args = ap.parse_args(argv)
    w, h = (int(v) for v in args.size.lower().split("x"))
    duration_s = 3.0 if args.quick else 12.0
    rng = np.random.default_rng(7)
    per_min = 60.0 / duration_s
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        # drive alone: .rrd vs the same samples as CSV (the baseline)
        with RunLog(tmp / "empty.rrd"):
            pass
        fixed_b = (tmp / "empty.rrd").stat().st_size
        write_csv(tmp / "drive.csv", drive_columns(duration_s, np.random.default_rng(7)))
        rows.append(("drive 1 kHz, drive.csv (baseline)", None, (tmp / "drive.csv").stat().st_size * per_min, None, None))
        sec = write_run(tmp / "drive.rrd", duration_s, None, None, (w, h), np.random.default_rng(7))
        rows.append(("drive 1 kHz, .rrd", None, ((tmp / "drive.rrd").stat().st_size - fixed_b) * per_min, sec, None))
        for fps in (20.0, 50.0):
            for label, q in (("raw (baseline)", None), ("JPEG q90 (default)", 90), ("JPEG q75", 75)):
                p = tmp / f"run_{int(fps)}_{q}.rrd"
                sec = write_run(p, duration_s, fps, q, (w, h), rng)
                size = p.stat().st_size - fixed_b
                n_frames = read_rrd(p)[CAMERA_IMAGE].rows
                assert n_frames == int(duration_s * fps), (n_frames, duration_s * fps)
                rows.append((f"drive + {w}x{h} @ {fps:.0f} fps, {label}", fps, size * per_min, sec, n_frames / sec))
                os.unlink(p)
    base = {}
    print(f"\n.rrd size per minute of recording (measured on {duration_s:.0f} s runs, scaled x{per_min:.0f}); "
          f"plus a fixed {fixed_b / 1e3:.0f} kB per file (blueprint, properties, footer)")
    print(f"{'recording':52s} {'MB/min':>9s} {'vs raw':>8s} {'log+close s':>12s} {'frames/s':>9s}")
    for name, fps, size_b, sec, rate in rows:
        if fps is not None and "raw" in name:
            base[fps] = size_b
        ratio = f"{base[fps] / size_b:7.1f}x" if fps in base and "raw" not in name else ""
        sec_s = f"{sec:12.2f}" if sec is not None else " " * 12
        rate_s = f"{rate:9.0f}" if rate is not None else ""
        print(f"{name:52s} {size_b / 1e6:9.2f} {ratio:>8s} {sec_s} {rate_s}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

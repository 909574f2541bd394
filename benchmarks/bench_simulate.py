"""How long `jawgauge simulate` takes, part by part, against real time.

    python benchmarks/bench_simulate.py            # 60 s at 1 kHz, 640x480 at 50 fps
    python benchmarks/bench_simulate.py --quick    # 10 s

Prints the wall time of the plant (1 kHz drive clock), the synthetic camera
(rendering) and writing, for a PNG folder and a lossless FFV1 video, side by
side with the recording's own duration (real time) and with the plant alone.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from jawgauge.pipeline.simulate import SimulationSpec, simulate_recording


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--duration", type=float, default=None)
    args = ap.parse_args()
    duration = args.duration or (10.0 if args.quick else 60.0)
    tmp = Path(tempfile.mkdtemp())
    rows = []
    try:
        for label, spec in [
            ("plant only (no video)", SimulationSpec(duration_s=duration, video=False)),
            ("PNG folder, 50 fps", SimulationSpec(duration_s=duration, camera_fps=50, video_format="png")),
            ("FFV1 .mkv, 50 fps", SimulationSpec(duration_s=duration, camera_fps=50, video_format="mkv")),
        ]:
            out = tmp / label.split()[0]
            t0 = time.perf_counter()
            rec, timing = simulate_recording(out, spec)
            wall = time.perf_counter() - t0
            n = len(rec.frames) if rec.frames is not None else 0
            size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file()) / 1e6
            rows.append((label, n, timing.plant_s, timing.camera_s, timing.write_s, wall, size))
            shutil.rmtree(out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"simulate {duration:g} s of the seed instrument at 1 kHz (real time: {duration:g} s)")
    print(f"{'case':24s} {'frames':>6s} {'plant s':>8s} {'camera s':>9s} {'write s':>8s} {'total s':>8s} {'x real time':>11s} {'ms/frame':>9s} {'MB':>7s}")
    for label, n, p, c, w, wall, size in rows:
        per = f"{1e3 * c / n:9.2f}" if n else f"{'-':>9s}"
        print(f"{label:24s} {n:6d} {p:8.2f} {c:9.2f} {w:8.2f} {wall:8.2f} {duration / wall:10.1f}x {per} {size:7.1f}")
    print("camera s = rendering + encoding/writing the frames; write s = the CSV/JSON streams and validation")


if __name__ == "__main__":
    main()

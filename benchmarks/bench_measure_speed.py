"""`jawgauge measure` end to end against a plain OpenCV loop on the same frames, and where its time goes.

Issue #24's target: ``jawgauge measure`` end to end (a fresh process: start-up, decoding, acquisition,
tracking, the CSV written) at least as fast as a plain OpenCV loop over the same PNG files (decode,
``cv2.Canny``, ``cv2.fitLine`` on the edge pixels, in a fresh process too), and 1.5x it as a goal.

The frames are the user's: ``jawgauge simulate REC --duration 6 --camera-fps 50 --video-format png``
(296 clean 640x480 PNG frames of the synthetic camera). Each command runs ``--runs`` times, this tree,
the baseline tree (``--baseline-python``: the Python that has the baseline's jawgauge installed) and
the plain loop interleaved run by run, so that all meet the same load on a shared machine; the median
wall time is printed as frames/s. The two trees' ``angles.csv`` are compared byte for byte.

Then the tracked steady state (the jaw found once, then frame after frame in memory), and where the time goes: one in-process run of this tree's ``measure_input`` under cProfile, the
functions with the largest cumulative time (calls into the library's own modules and OpenCV).

    python benchmarks/bench_measure_speed.py [--runs N] [--baseline-python PY] [--frames DIR]
"""

from __future__ import annotations

import argparse
import cProfile
import filecmp
import io
import os
import pstats
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PLAIN = "plain OpenCV loop (imread, Canny, fitLine)"
CLI_CODE = "import sys; from jawgauge.cli import main; sys.exit(main(sys.argv[1:]))"
PLAIN_LOOP = r"""
import sys, pathlib
import cv2, numpy as np
angles = []
for p in sorted(pathlib.Path(sys.argv[1]).glob("*.png")):
    img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
    edges = cv2.Canny(img, 50, 150)
    pts = cv2.findNonZero(edges)
    vx, vy, _, _ = cv2.fitLine(pts, cv2.DIST_L2, 0, 0.01, 0.01).ravel()
    angles.append(float(np.degrees(np.arctan2(vy, vx))))
pathlib.Path(sys.argv[2]).write_text("\n".join(f"{a:.6f}" for a in angles))
"""


def wall_s(argv: list[str], cwd: str) -> float:
    t0 = time.perf_counter()
    p = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=cwd)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed:\n{p.stderr}")
    return time.perf_counter() - t0


def make_frames(python: str, folder: Path) -> Path:
    rec = folder / "rec"
    subprocess.run([python, "-c", CLI_CODE, "simulate", str(rec), "--duration", "6", "--camera-fps", "50", "--video-format", "png",
                    "--seed", "0"], check=True, stdout=subprocess.DEVNULL, cwd=folder)
    return rec


def profile_table(rec: Path, top: int) -> str:
    from jawgauge.pipeline.measure import measure_input
    from jawgauge.vision.measure import MeasureConfig

    prof = cProfile.Profile()
    with tempfile.TemporaryDirectory() as td:
        prof.enable()
        measure_input(rec, MeasureConfig(), out=Path(td) / "a.csv")
        prof.disable()
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("cumulative").print_stats(top)
    lines = buf.getvalue().splitlines()
    start = next(i for i, line in enumerate(lines) if line.lstrip().startswith("ncalls"))
    return "\n".join(lines[start:start + top + 1])


def tracked_steady_state(frames_dir: Path) -> str:
    """Issue #24's tracked steady state: frames decoded beforehand (grey, in memory), one OpenCV thread, the jaw found
    over the sequence's sample as measure_frames finds it (its acquisition, a private step, called here alone); then
    measure_image per frame with the previous frame's state, timed per frame (median and mean after the first ten)."""
    import cv2
    import numpy as np

    from jawgauge.vision.measure import MeasureConfig, _acquire, measure_image

    cv2.setNumThreads(1)
    images = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in sorted(frames_dir.glob("*.png"))]
    config = MeasureConfig()
    _, state, acquire_s = _acquire([(k, k / 50.0, im) for k, im in enumerate(images)], config, len(images))
    per_frame, ok = [], 0
    for im in images:
        t0 = time.perf_counter()
        m = measure_image(im, config, state)
        per_frame.append(time.perf_counter() - t0)
        state, ok = m.state, ok + int(m.ok)
    steady = np.array(per_frame[10:])
    return (f"tracked steady state (in-process, frames in memory, one OpenCV thread): {len(per_frame)} frames, {ok} ok; "
            f"median {1e3 * np.median(steady):.2f} ms/frame = {1 / np.median(steady):.0f} frames/s, mean {1 / steady.mean():.0f} frames/s; "
            f"the jaw's acquisition before them {acquire_s:.2f} s (target (issue #24): >= 500 frames/s)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="runs per command (median reported; default 5)")
    ap.add_argument("--baseline-python", default="", help="Python of the baseline tree (default: none)")
    ap.add_argument("--frames", type=Path, help="a recording folder to measure (default: simulated as above)")
    ap.add_argument("--top", type=int, default=25, help="profile rows")
    args = ap.parse_args(argv)

    sides = {"this tree": sys.executable}
    if args.baseline_python:
        sides["baseline"] = args.baseline_python
    with tempfile.TemporaryDirectory(prefix="bench_measure_speed_") as td:
        return _run(args, sides, Path(td))


def _run(args, sides: dict, work: Path) -> int:
    rec = args.frames or make_frames(sys.executable, work)
    frames_dir = rec / "frames"
    n = len(list(frames_dir.glob("*.png")))
    print(f"frames: {rec} ({n} PNG); load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"{args.runs} runs per command, median wall time, interleaved\n")

    def command(label: str, run: int) -> list[str]:  # a fresh output file per run: measure never overwrites silently
        if label == PLAIN:
            return [sys.executable, "-c", PLAIN_LOOP, str(frames_dir), str(work / f"plain_{run}.txt")]
        k = labels.index(label)
        return [list(sides.values())[k], "-c", CLI_CODE, "measure", str(rec), "--out", str(work / f"{k}_{run}.csv")]

    labels = [f"jawgauge measure [{s}]" for s in sides]
    for label in [*labels, PLAIN]:  # a first run of each, not timed: bytecode compiled, files in the page cache
        wall_s(command(label, -1), str(work))
    times = {label: [] for label in [*labels, PLAIN]}
    for run in range(args.runs):
        for label in times:
            times[label].append(wall_s(command(label, run), str(work)))
    plain = statistics.median(times[PLAIN])
    print(f"{'command':48s}{'wall s':>9s}{'frames/s':>10s}{'x plain':>9s}")
    for label, ts in times.items():
        med = statistics.median(ts)
        print(f"{label:48s}{med:9.3f}{n / med:10.1f}{plain / med:9.2f}")
    print("\ntarget (issue #24): measure end to end >= 1.00 x the plain loop (goal 1.5 x)")
    if len(sides) > 1:
        same = filecmp.cmp(work / "0_0.csv", work / "1_0.csv", shallow=False)
        print(f"angles.csv of this tree and the baseline: {'identical byte for byte' if same else 'DIFFERENT'}")
    print("\n" + tracked_steady_state(frames_dir))
    print(f"\nwhere the time goes: measure_input in-process under cProfile (cumulative s, top {args.top})")
    print(profile_table(rec, args.top))
    print(f"\nload average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

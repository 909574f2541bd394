"""`jawgauge batch` on Dask against the plain sequential loop, per step, and a worker's memory on long videos.

For each step the same inputs run twice, side by side in one run:

* **loop**: a plain Python loop in this process calling the step's library
  function on each input, one after another (what a user scripts today),
  after importing its modules (so that neither side pays imports in its
  per-input times);
* **batch**: :func:`jawgauge.pipeline.batch.run_batch` on a fresh
  ``LocalCluster`` of ``--workers`` single-threaded worker processes.

Figures per step: the loop's wall time; the batch's wall time from nothing
(cluster start-up + worker warm-up + the inputs) and without the start-up;
both speed-ups; the serial parts (start-up, warm-up, the scheduler's
overhead per input = batch run wall − the best possible schedule of the
measured per-input times on N workers); and a prediction for N workers:

    T(N) ≈ S + max(t_max, Σt / N)   (list scheduling: the longest input or the
                                     work shared out, whichever is longer)

with Σt and t_max from the loop's per-input times (uncontended) and S the
measured serial part (start-up + warm-up + per-input overhead × inputs / N).

Memory: long FFV1 videos (recording folders, 640×480 grey frames) measured
by a batch; each worker's peak RSS (the kernel's high-water mark, ``VmHWM``)
against an idle worker's and against the decoded size of one video and of
all of them; a short video measured first gives what a worker keeps per
frame (the slope of the peak over the video's length).

The machine is shared: the load average is printed before and after, since
other processes on the two cores change every figure here; beside the wall
times, the CPU seconds of both sides and the cores each side got on average
(CPU seconds / wall seconds; at most N for the batch) tell contention from
overhead.

Run: ``python benchmarks/bench_batch.py [--quick] [--workers N] [--json FILE]``
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import shutil
import tempfile
import time
from pathlib import Path

from jawgauge.pipeline.batch import (
    DiagnoseStep,
    EvaluateStep,
    ImportMrdStep,
    MeasureStep,
    SyncStep,
    _peak_rss_mib,
    make_items,
    open_engine,
    run_batch,
)
from jawgauge.pipeline.simulate import SimulationSpec, simulate_recording

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
MRD_SESSIONS = ("mrd-davinci-tool4-left", "mrd-davinci-tool5-left-3")


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _simulate_many(root: Path, n: int, **spec) -> list[Path]:
    out = []
    for k in range(n):
        p = root / f"rec{k:02d}"
        if not p.exists():
            simulate_recording(p, SimulationSpec(seed=100 + k, profile=("sine", "uniform", "accel", "variable", "mixed")[k % 5], **spec))
        out.append(p)
    return out


def _cases(quick: bool, root: Path):
    """(label, step, inputs, notes) per step."""
    from jawgauge.pipeline.evaluate import ClosedLoopConfig

    mrd = sorted(str(p) for s in MRD_SESSIONS for p in (DATA / s).glob("*.TXT"))
    if quick:
        mrd = mrd[:4]
    videos = _simulate_many(root / "video", 4 if quick else 6, duration_s=2.0 if quick else 4.0)
    plain = _simulate_many(root / "plain", 4 if quick else 6, duration_s=4.0 if quick else 10.0, video=False)
    cases = []
    if mrd:
        cases.append(("import mrd", ImportMrdStep(), mrd, f"{len(mrd)} shared MRD runs"))
    cases.append(("measure", MeasureStep(), [str(p) for p in videos], f"{len(videos)} simulated recordings, PNG frames at 20 fps"))
    cases.append(("sync", SyncStep(), [str(p) for p in videos], "the same recordings; no angles.csv, so each is measured first (the single command's default)"))
    cases.append(("diagnose", DiagnoseStep(), [str(p) for p in plain], f"{len(plain)} simulated recordings without frames (jaw.csv)"))
    if quick:
        ev = EvaluateStep(config=ClosedLoopConfig(cycles=3, measured_by="truth", compensators=("none", "inverse"), inverse_width_deg=5.8))
        cases.append(("evaluate", ev, ["sine:0", "uniform:0", "sine:1", "uniform:1"], "4 cases, none + inverse only (no training), truth, 3 cycles"))
    else:
        ev = EvaluateStep(config=ClosedLoopConfig(cycles=5, measured_by="truth"))
        cases.append(("evaluate", ev, ["sine:0", "uniform:0", "sine:1", "uniform:1"], "4 cases, each trains its own model first (the default), truth, 5 cycles"))
    return cases


def _loop(step, inputs, out: Path) -> tuple[float, list[float], float]:
    """The plain sequential loop: the step's library function on each input in turn (wall, per-input walls, CPU seconds)."""
    for name in step.modules:
        importlib.import_module(name)
    items = make_items(step, inputs, out)
    times = []
    t0, c0 = time.perf_counter(), time.process_time()
    for item in items:
        t1 = time.perf_counter()
        step.run(item)
        times.append(time.perf_counter() - t1)
    return time.perf_counter() - t0, times, time.process_time() - c0


def _batch(step, inputs, out: Path, workers: int) -> dict:
    t0 = time.perf_counter()
    with open_engine(workers=workers, dashboard_address=":0") as engine:
        res = run_batch(engine, step, make_items(step, inputs, out), out, show_progress=False)
    total = time.perf_counter() - t0
    s = res.summary
    bad = [r for r in res.rows if r.status != "ok"]
    if bad:
        raise RuntimeError(f"batch {step.title}: {bad[0].input}: {bad[0].message}")
    return {"total_s": total, "startup_s": s["engine"]["startup_seconds"], "warmup_s": s["warmup_seconds"], "run_s": s["wall_seconds"] - s["warmup_seconds"],
            "times": [r.seconds for r in res.rows], "cpu_s": s["work_cpu_seconds"], "peak_MiB": max(w["peak_rss_MiB"] for w in s["workers"].values())}


def _best_schedule(times, n: int) -> float:
    """Longest-processing-time-first list schedule of ``times`` on ``n`` workers: its makespan."""
    loads = [0.0] * n
    for t in sorted(times, reverse=True):
        loads[loads.index(min(loads))] += t
    return max(loads)


def _predict(times, serial_s: float, per_input_s: float, n: int) -> float:
    return serial_s + per_input_s * len(times) / n + max(max(times), sum(times) / n)


def bench_steps(cases, root: Path, workers: int) -> list[dict]:
    out = []
    for label, step, inputs, notes in cases:
        loop_s, loop_t, loop_cpu = _loop(step, inputs, root / "loop" / label.replace(" ", "-"))
        b = _batch(step, inputs, root / "batch" / label.replace(" ", "-"), workers)
        ideal = _best_schedule(b["times"], workers)
        per_input = max(0.0, (b["run_s"] - ideal)) / len(inputs) * workers
        serial = b["startup_s"] + b["warmup_s"]
        row = {"step": label, "inputs": len(inputs), "notes": notes, "loop_s": loop_s, "loop_mean_s": loop_s / len(inputs),
               "batch_total_s": b["total_s"], "batch_run_s": b["run_s"], "startup_s": b["startup_s"], "warmup_s": b["warmup_s"],
               "speedup_total": loop_s / b["total_s"], "speedup_run": loop_s / b["run_s"], "worker_mean_s": sum(b["times"]) / len(inputs),
               "overhead_per_input_s": per_input, "worker_peak_MiB": b["peak_MiB"],
               "loop_cpu_s": loop_cpu, "batch_cpu_s": b["cpu_s"], "loop_cores_used": loop_cpu / loop_s, "batch_cores_used": b["cpu_s"] / b["run_s"],
               "predicted_s": {n: _predict(loop_t, serial, per_input, n) for n in (2, 8, 32, 128)},
               "predicted_inputs_500_s": {n: _predict(loop_t * math.ceil(500 / len(loop_t)), serial, per_input, n) for n in (1, 2, 8, 32, 128)}}
        out.append(row)
        print(f"  {label:<11} {len(inputs):>3} in   loop {loop_s:7.1f} s ({loop_s / len(inputs):5.2f} s/input)   "
              f"batch {b['total_s']:6.1f} s (start {b['startup_s']:.1f} + warm-up {b['warmup_s']:.1f} + run {b['run_s']:.1f})   "
              f"speed-up {row['speedup_total']:.2f}x from nothing, {row['speedup_run']:.2f}x warm   "
              f"worker {row['worker_mean_s']:5.2f} s/input, overhead {per_input * 1e3:.0f} ms/input   "
              f"CPU {loop_cpu:.1f} s vs {b['cpu_s']:.1f} s, cores used {row['loop_cores_used']:.2f} vs {row['batch_cores_used']:.2f}", flush=True)
    return out


def bench_memory(root: Path, workers: int, quick: bool) -> dict:
    """Long videos measured in a batch: a worker's peak against one video's and all videos' decoded size.

    The same cluster first measures one short video; the difference of the
    peaks over the difference of the lengths is what a worker keeps per frame.
    """
    from jawgauge.pipeline.batch import _import_modules

    n_long, frames, short_frames, fps = (2, 200, 50, 20.0) if quick else (3, 600, 100, 20.0)
    longs = _simulate_many(root / "long", n_long, duration_s=frames / fps, camera_fps=fps, video_format="mkv")
    short = _simulate_many(root / "short", 1, duration_s=short_frames / fps, camera_fps=fps, video_format="mkv")
    frame_mib = 640 * 480 / 2**20
    step = MeasureStep()
    with open_engine(workers=workers, dashboard_address=":0") as engine:
        engine.client.run(_import_modules, step.modules)  # as run_batch's warm-up does
        idle = max(engine.client.run(_peak_rss_mib).values())
        r_short = run_batch(engine, step, make_items(step, [str(p) for p in short], root / "mem-short"), root / "mem-short", show_progress=False)
        after_short = max(w["peak_rss_MiB"] for w in r_short.summary["workers"].values())
        res = run_batch(engine, step, make_items(step, [str(p) for p in longs], root / "mem-long"), root / "mem-long", show_progress=False)
    peaks = {w: v["peak_rss_MiB"] for w, v in res.summary["workers"].items()}
    n_frames = [int(r.message.split()[0]) for r in res.rows]
    n_short = int(r_short.rows[0].message.split()[0])
    worst = max(peaks.values())
    per_frame_kib = (worst - after_short) * 1024 / (max(n_frames) - n_short)
    out = {"videos": n_long, "frames_each": n_frames, "short_frames": n_short, "decoded_MiB_each": max(n_frames) * frame_mib,
           "decoded_MiB_all": sum(n_frames) * frame_mib, "video_file_MiB_each": sum(f.stat().st_size for f in (root / "long" / "rec00").glob("video.*")) / 2**20,
           "worker_idle_MiB": idle, "worker_after_short_MiB": after_short, "worker_peaks_MiB": peaks, "kept_per_frame_KiB": per_frame_kib,
           "inputs_per_worker": {w: v["inputs"] for w, v in res.summary["workers"].items()}}
    print(f"  {n_long} videos of {max(n_frames)} frames (640x480 grey, FFV1 {out['video_file_MiB_each']:.0f} MiB each): decoded "
          f"{out['decoded_MiB_each']:.0f} MiB each, {out['decoded_MiB_all']:.0f} MiB all; inputs per worker {list(out['inputs_per_worker'].values())}")
    print(f"  worker peak RSS: idle (imports done) {idle:.0f} MiB, after a {n_short}-frame video {after_short:.0f} MiB, after the long ones "
          + ", ".join(f"{v:.0f}" for v in peaks.values())
          + f" MiB: {worst - idle:.0f} MiB above idle = {100 * (worst - idle) / out['decoded_MiB_each']:.0f} % of one video decoded, "
          f"{100 * (worst - idle) / out['decoded_MiB_all']:.0f} % of all; kept per frame {per_frame_kib:.1f} KiB "
          f"(a decoded frame is {frame_mib * 1024:.0f} KiB)")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer and shorter inputs, evaluate without training")
    ap.add_argument("--workers", type=int, default=2, help="worker processes of the local cluster (default 2, this machine's cores)")
    ap.add_argument("--json", help="write the figures as JSON here")
    ap.add_argument("--keep", help="build the inputs and outputs in this folder and keep them")
    args = ap.parse_args(argv)
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench-batch-"))
    root.mkdir(parents=True, exist_ok=True)
    try:
        print(f"bench_batch: {args.workers} workers, {os.cpu_count()} CPUs, load average {_load()} (1, 5, 15 min)", flush=True)
        cases = _cases(args.quick, root)
        print("per step (loop = this process, one input after another; batch = LocalCluster of worker processes):")
        steps = bench_steps(cases, root, args.workers)
        print("predicted wall time for N workers, these inputs  |  500 such inputs (s):")
        for r in steps:
            print(f"  {r['step']:<11} " + "  ".join(f"N={n}: {v:6.1f}" for n, v in r["predicted_s"].items()) + "   |  "
                  + "  ".join(f"N={n}: {v:7.0f}" for n, v in r["predicted_inputs_500_s"].items()))
        print("memory (batch measure over long videos, streamed frame by frame):")
        mem = bench_memory(root, args.workers, args.quick)
        print(f"bench_batch: load average after {_load()}")
        if args.json:
            Path(args.json).write_text(json.dumps({"workers": args.workers, "quick": args.quick, "steps": steps, "memory": mem}, indent=2, default=str))
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()

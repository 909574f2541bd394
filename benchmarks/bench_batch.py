"""`jawgauge batch` on Dask against the plain sequential loop, per step, and a worker's memory on long videos.

For each step the same inputs run twice, side by side in one run:

* **loop**: a plain Python loop in this process calling the step's library
  function on each input, one after another (what a user scripts today),
  after importing its modules (so that neither side pays imports in its
  per-input times);
* **batch**: :func:`jawgauge.pipeline.batch.run_batch` on a fresh
  ``LocalCluster`` of ``--workers`` single-threaded worker processes.

Figures per step: the loop's wall time; the batch's wall time from nothing
(cluster start-up + worker warm-up + the inputs) and warm (the inputs only);
both speed-ups. The machine is shared with other users, so wall times alone
mislead: beside them, the CPU seconds of both sides, the cores each side got
on average (CPU seconds / wall seconds; at most N for the batch), and the
speed-up on free cores: the loop's CPU seconds over the batch's per-input
CPU seconds list-scheduled on N workers plus the engine's overhead.

Serial and per-input parts: the cluster's start-up (a running cluster has
none), the warm-up (every worker imports the step's modules, all at once),
and the engine's overhead per input, measured on a batch of inputs that fail
at once. A prediction for 500 such inputs on N workers of a running cluster:

    T(N) = warm-up + overhead x 500 / N + makespan of the per-input CPU seconds on N

(the makespan is at least the longest input and at least the work shared out).

Memory: long FFV1 videos (recording folders, 640×480 grey frames) measured
by a batch; each worker's peak RSS (the kernel's high-water mark, ``VmHWM``)
against an idle worker's and against the decoded size of one video and of
all of them; a short video measured first gives what a worker keeps per
frame (the slope of the peak over the video's length).

The load average is printed before and after.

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
    make_items,
    open_engine,
    peak_rss_mib,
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


def _loop(step, inputs, out: Path) -> dict:
    """The plain sequential loop: the step's library function on each input in turn."""
    for name in step.modules:
        importlib.import_module(name)
    items = make_items(step, inputs, out)
    walls, cpus = [], []
    t0, c0 = time.perf_counter(), time.process_time()
    for item in items:
        t1, c1 = time.perf_counter(), time.process_time()
        step.run(item)
        walls.append(time.perf_counter() - t1)
        cpus.append(time.process_time() - c1)
    return {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0, "walls": walls, "cpus": cpus}


def _batch(step, inputs, out: Path, workers: int, *, expect_ok: bool = True) -> dict:
    t0 = time.perf_counter()
    with open_engine(workers=workers, dashboard_address=":0") as engine:
        res = run_batch(engine, step, make_items(step, inputs, out), out, show_progress=False)
    total = time.perf_counter() - t0
    s = res.summary
    bad = [r for r in res.rows if r.status != "ok"]
    if bad and expect_ok:
        raise RuntimeError(f"batch {step.title}: {bad[0].input}: {bad[0].message}")
    return {"total_s": total, "startup_s": s["engine"]["startup_seconds"], "warmup_s": s["warmup_seconds"], "run_s": s["wall_seconds"] - s["warmup_seconds"],
            "walls": [r.seconds for r in res.rows], "cpus": [r.cpu_seconds for r in res.rows], "cpu_s": float(sum(r.cpu_seconds for r in res.rows)),
            "peak_MiB": max(w["peak_rss_MiB"] for w in s["workers"].values())}


def _makespan(times, n: int) -> float:
    """Longest-processing-time-first list schedule of ``times`` on ``n`` workers: its makespan."""
    loads = [0.0] * n
    for t in sorted(times, reverse=True):
        loads[loads.index(min(loads))] += t
    return max(loads)


def engine_overhead(root: Path, workers: int, n: int) -> float:
    """The engine's own cost per input: ``n`` sweep cases that fail at once (no step work), wall seconds per input × workers."""
    b = _batch(EvaluateStep(), [f"nosuch:{k}" for k in range(n)], root / "overhead", workers, expect_ok=False)
    return b["run_s"] / n * workers


def bench_steps(cases, root: Path, workers: int, overhead_s: float) -> list[dict]:
    out = []
    for label, step, inputs, notes in cases:
        lp = _loop(step, inputs, root / "loop" / label.replace(" ", "-"))
        b = _batch(step, inputs, root / "batch" / label.replace(" ", "-"), workers)
        free = _makespan(b["cpus"], workers)  # the batch's run on free cores: each worker a core of its own
        row = {"step": label, "inputs": len(inputs), "notes": notes, "loop_s": lp["wall_s"], "loop_cpu_s": lp["cpu_s"],
               "batch_total_s": b["total_s"], "batch_run_s": b["run_s"], "batch_cpu_s": b["cpu_s"], "startup_s": b["startup_s"], "warmup_s": b["warmup_s"],
               "speedup_total": lp["wall_s"] / b["total_s"], "speedup_run": lp["wall_s"] / b["run_s"],
               "loop_cores_used": lp["cpu_s"] / lp["wall_s"], "batch_cores_used": b["cpu_s"] / b["run_s"],
               "speedup_free_cores": lp["cpu_s"] / (free + overhead_s * len(inputs) / workers), "worker_peak_MiB": b["peak_MiB"],
               "loop_cpus": lp["cpus"]}
        out.append(row)
        print(f"  {label:<10} {len(inputs):>2}  loop {lp['wall_s']:6.1f} s   batch {b['total_s']:6.1f} s = start {b['startup_s']:4.1f} + warm-up {b['warmup_s']:3.1f} "
              f"+ run {b['run_s']:5.1f}   speed-up {row['speedup_total']:4.2f}x from nothing, {row['speedup_run']:4.2f}x warm   "
              f"CPU s {lp['cpu_s']:5.1f} / {b['cpu_s']:5.1f}, cores got {row['loop_cores_used']:.2f} / {row['batch_cores_used']:.2f}   "
              f"on free cores {row['speedup_free_cores']:4.2f}x", flush=True)
    return out


def predictions(steps, serial_s: float, overhead_s: float, sizes=(1, 2, 8, 32, 128), inputs: int = 500) -> dict:
    """T(N) = serial + per-input overhead x n / N + makespan of the loop's per-input CPU seconds on N workers, for ``inputs`` such inputs."""
    out = {}
    for r in steps:
        times = (r["loop_cpus"] * math.ceil(inputs / len(r["loop_cpus"])))[:inputs]
        out[r["step"]] = {n: serial_s + overhead_s * inputs / n + _makespan(times, n) for n in sizes}
        print(f"  {r['step']:<10} " + "  ".join(f"N={n}: {v:6.0f} s" for n, v in out[r["step"]].items())
              + f"   (one input {sum(r['loop_cpus']) / len(r['loop_cpus']):.2f} CPU s)")
    return out


def bench_memory(root: Path, workers: int, quick: bool) -> dict:
    """Long videos measured in a batch: a worker's peak against one video's and all videos' decoded size.

    The same cluster first measures one short video per worker; the rise of
    each worker's peak from there over the extra frames of the long videos is
    what a worker keeps per frame.
    """
    from jawgauge.pipeline.batch import import_modules

    n_long, frames, short_frames, fps = (3, 200, 50, 20.0) if quick else (5, 600, 100, 20.0)
    longs = _simulate_many(root / "long", n_long, duration_s=frames / fps, camera_fps=fps, video_format="mkv")
    shorts = _simulate_many(root / "short", workers, duration_s=short_frames / fps, camera_fps=fps, video_format="mkv")
    frame_mib = 640 * 480 / 2**20
    step = MeasureStep()
    with open_engine(workers=workers, dashboard_address=":0") as engine:
        engine.client.run(import_modules, step.modules)  # as run_batch's warm-up does
        idle = engine.client.run(peak_rss_mib)
        r_short = run_batch(engine, step, make_items(step, [str(p) for p in shorts], root / "mem-short"), root / "mem-short", show_progress=False)
        res = run_batch(engine, step, make_items(step, [str(p) for p in longs], root / "mem-long"), root / "mem-long", show_progress=False)
    short_peak = {w: v["peak_rss_MiB"] for w, v in r_short.summary["workers"].items()}
    peaks = {w: v["peak_rss_MiB"] for w, v in res.summary["workers"].items()}
    per_worker = {w: v["inputs"] for w, v in res.summary["workers"].items()}
    n_frames = [int(r.message.split()[0]) for r in res.rows]
    n_short = min(int(r.message.split()[0]) for r in r_short.rows)
    slopes = [(peaks[w] - short_peak[w]) * 1024 / (max(n_frames) - n_short) for w in peaks if w in short_peak]
    out = {"videos": n_long, "frames_each": n_frames, "short_frames": n_short, "decoded_MiB_each": max(n_frames) * frame_mib,
           "decoded_MiB_all": sum(n_frames) * frame_mib, "video_file_MiB_each": sum(f.stat().st_size for f in (root / "long" / "rec00").glob("video.*")) / 2**20,
           "worker_idle_MiB": idle, "worker_after_short_MiB": short_peak, "worker_peaks_MiB": peaks, "inputs_per_worker": per_worker,
           "kept_per_frame_KiB": slopes}
    rise = max(peaks[w] - idle.get(w, min(idle.values())) for w in peaks)
    print(f"  {n_long} videos of {max(n_frames)} frames (640x480 grey, FFV1 {out['video_file_MiB_each']:.0f} MiB each): decoded "
          f"{out['decoded_MiB_each']:.0f} MiB each, {out['decoded_MiB_all']:.0f} MiB all; videos per worker {sorted(per_worker.values())}")
    print("  worker peak RSS (MiB): idle " + ", ".join(f"{v:.0f}" for v in idle.values())
          + f"; after a {n_short}-frame video " + ", ".join(f"{v:.0f}" for v in short_peak.values())
          + "; after the long ones " + ", ".join(f"{peaks[w]:.0f} ({per_worker[w]} videos)" for w in peaks))
    print(f"  largest rise above idle {rise:.0f} MiB = {100 * rise / out['decoded_MiB_each']:.0f} % of one video decoded, "
          f"{100 * rise / out['decoded_MiB_all']:.0f} % of all; kept per frame " + ", ".join(f"{k:.1f}" for k in slopes)
          + f" KiB (a decoded frame is {frame_mib * 1024:.0f} KiB)")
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
        overhead = engine_overhead(root, args.workers, 100 if args.quick else 400)
        print(f"engine overhead: {overhead * 1e3:.1f} ms per input per worker (submit, schedule, run_item's checks, result, bookkeeping)")
        print("per step (loop = this process, one input after another; batch = LocalCluster of worker processes; "
              "CPU s and cores got: loop / batch; on free cores = loop CPU s / (batch per-input CPU s scheduled on N workers + engine overhead)):")
        steps = bench_steps(cases, root, args.workers, overhead)
        serial = max(r["warmup_s"] for r in steps)
        print(f"predicted wall time of 500 such inputs on N workers of a running cluster (serial part: warm-up {serial:.1f} s, "
              f"overhead {overhead * 1e3:.0f} ms/input; work: the loop's per-input CPU seconds, list-scheduled):")
        predicted = predictions(steps, serial, overhead)
        print("memory (batch measure over long videos, streamed frame by frame):")
        mem = bench_memory(root, args.workers, args.quick)
        print(f"bench_batch: load average after {_load()}")
        if args.json:
            Path(args.json).write_text(json.dumps({"workers": args.workers, "quick": args.quick, "engine_overhead_s": overhead, "steps": steps,
                                                   "predicted_500_s": predicted, "memory": mem}, indent=2, default=str))
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()

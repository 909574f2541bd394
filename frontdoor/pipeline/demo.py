"""The whole pipeline on the built-in sample: simulate → measure → sync → train → evaluate → diagnose.

The built-in sample (``samples/seed_sine``) is a simulated run of the seed
instrument on the seed's experiment (θe = 30·sin(2π·0.47 t), 24 s) without
frames: video would make it far larger than the few MB we ship. The demo films
it with the synthetic camera named in its ``meta.json`` (the same code path as
``jawgauge simulate``), measures every frame, syncs the camera clock to the drive
clock, trains the movement-stage classifier on the vision-measured jaw angle,
evaluates the compensators in closed loop (θa measured by vision again) and
diagnoses what a rigid model of the instrument is missing. Everything goes
into one report folder and one Rerun recording.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ..control.plant import PlantConfig
from ..control.stage import save_model
from ..frames import open_frames
from ..io import InputError, atomic_write_bytes, write_json
from ..progress import progress
from ..recording import load_recording
from ..report import JsonReport
from ..rerun_log import RunLog, drive_clock_note, log_recording
from ..vision.measure import MeasureConfig
from .diagnose import diagnose_recording, log_diagnosis, plot_diagnosis
from .evaluate import ClosedLoopConfig, evaluate_closed_loop, log_cycle_errors, plot_cycle_errors, write_evaluation
from .measure import measure_input
from .simulate import SimulationSpec, add_camera, true_clock
from .sync import sync_recording
from .train import log_stages, train_recordings

__all__ = ["sample_path", "run_demo", "DemoConfig", "DemoResult", "DemoSummary", "format_summary", "SAMPLE_COMMAND"]

SAMPLE = "seed_sine"
#: how the shipped sample was made (tests check that it reproduces bit for bit)
SAMPLE_COMMAND = ("simulate", "samples/seed_sine", "--profile", "sine", "--duration", "24", "--seed", "2026", "--camera-fps", "50", "--no-video")


def sample_path(name: str = SAMPLE) -> Path:
    """Folder of a built-in sample recording (installed with the package)."""
    p = Path(resources.files("jawgauge.samples")) / name
    if not (p / "meta.json").exists():
        raise InputError(p, "the built-in sample is missing from this installation", "reinstall jawgauge (`pip install .`) from a complete checkout")
    return p


@dataclass(frozen=True, eq=False)
class DemoSummary(JsonReport):
    """The demo's ``summary.json``: ``sample``, ``out``, one entry per step (``vision``, ``sync``, ``train``,
    ``evaluate``, ``diagnose``), ``timings_s``, ``rrd``, ``seconds`` (:func:`format_summary` prints it)."""


@dataclass(frozen=True)
class DemoResult:
    """A finished demo: its folder, its summary (summary.json) and how long it took."""

    out: Path
    summary: DemoSummary
    seconds: float

    def to_json(self) -> dict:
        """summary.json."""
        return self.summary.to_json()


def _clock_error(rec, sync) -> dict:
    from ..control.evaluate import cycle_bounds
    from .evaluate import lag_mae_shift

    cam = rec.meta["camera"]
    d = rec.drive
    shift = lag_mae_shift(d.t_s, d.expected_deg, rec.jaw.t_s, rec.jaw.jaw_angle_deg, cycle_bounds(d.t_s, d.expected_deg),
                          sync.transmission_lag_sigma_s) if sync.transmission_lag_sigma_s > 0 else None
    return {
        "transmission_lag_sigma_s": sync.transmission_lag_sigma_s,
        "transmission_lag_source": sync.transmission_lag_source,
        "lag_limited": sync.lag_limited,
        "lag_mae_shift_deg": shift,
        "offset_true_s": cam["true_offset_s"],
        "offset_s": sync.offset_s,
        "offset_error_s": sync.offset_s - cam["true_offset_s"],
        "offset_sigma_s": sync.offset_sigma_s,
        "drift_true_ppm": cam["true_drift_ppm"],
        "drift_ppm": sync.drift_ppm,
        "drift_error_ppm": sync.drift_ppm - cam["true_drift_ppm"],
        "drift_sigma_ppm": sync.drift_sigma_ppm,
    }


def _vision_error(rec, m) -> dict:
    """Vision θ against the truth at each frame's true drive-clock instant (the zero reference removed)."""
    cam = rec.meta["camera"]
    t_true = true_clock(rec).to_drive(m.time_s)
    truth = np.interp(t_true, rec.truth.t_s, rec.truth.jaw_angle_deg)
    ok = np.asarray(m.ok, bool)
    d = np.asarray(m.theta_deg)[ok] - truth[ok]
    d = d - np.mean(d)  # θ is relative to the zero frame; compare shapes, not the arbitrary zero
    return {
        "frames": int(len(ok)),
        "ok_frames": int(ok.sum()),
        "rms_error_deg": float(np.sqrt(np.mean(d**2))) if d.size else None,
        "max_abs_error_deg": float(np.max(np.abs(d))) if d.size else None,
        "median_sigma_deg": float(np.median(np.asarray(m.sigma_deg)[ok])) if ok.any() else None,
        "cramer_rao_sigma_deg": cam.get("cramer_rao_sigma_deg"),
        "frames_per_s": float(m.fps),
    }


def _plot_vision(rec, m, sync_result) -> bytes:
    from .figures import png_bytes, pyplot

    plt = pyplot()
    ok = np.asarray(m.ok, bool)
    t = sync_result.clock.to_drive(m.time_s)
    fig, ax = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    ax[0].plot(rec.truth.t_s, rec.truth.jaw_angle_deg, color="0.5", lw=1, label="truth (simulator)")
    ax[0].plot(rec.drive.t_s, rec.drive.motor_angle_deg, color="tab:blue", lw=0.6, alpha=0.6, label="motor (jaw-equivalent)")
    theta = np.asarray(m.theta_deg)
    truth_at = np.interp(t, rec.truth.t_s, rec.truth.jaw_angle_deg)
    zero = np.mean(truth_at[ok] - theta[ok])
    ax[0].plot(t[ok], theta[ok] + zero, ".", ms=2.5, color="tab:orange", label="camera θa (synced)")
    ax[0].set_ylabel("angle [deg]")
    ax[0].legend(fontsize=8, loc="upper right")
    t_true = true_clock(rec).to_drive(m.time_s)
    truth_true = np.interp(t_true, rec.truth.t_s, rec.truth.jaw_angle_deg)
    d_true = theta[ok] - truth_true[ok]
    ax[1].plot(t[ok], (theta[ok] + zero - truth_at[ok]) * 1e3, ".", ms=2, color="0.6", label="on the synced clock (includes the sync's clock error)")
    ax[1].plot(t[ok], (d_true - np.mean(d_true)) * 1e3, ".", ms=2.5, color="tab:orange", label="on the true clock (the vision error)")
    ax[1].set_ylabel("camera − truth [mdeg]")
    ax[1].legend(fontsize=8, loc="upper right")
    ax[1].set_xlabel("drive clock [s]")
    for a in ax:
        a.grid(alpha=0.3)
    return png_bytes(fig)


def _log_frames(log, rec, m, sync_result):
    """Frames with their edge points and fitted line, on both timelines (drive clock after sync)."""
    log.log_text(drive_clock_note(sync_result.clock, "the clock the demo's sync fitted (as jaw.csv)"))
    t = sync_result.clock.to_drive(m.time_s)
    row = {int(n): i for i, n in enumerate(m.frame)}
    for n, _, img in open_frames(rec.frames):
        i = row[int(n)]
        pts = m.edge_points_px[i] if m.edge_points_px is not None else None
        line = m.line_px[i] if m.line_px is not None and m.ok[i] else None
        log.log_frame(n, float(t[i]), img, edge_points_px=pts, edge_line_px=line)


@dataclass(frozen=True)
class DemoConfig:
    """How much work the demo does (the defaults are the seed's experiment; tests use less)."""

    cycles: int = 11
    camera_fps: float | None = None  # None: the sample's camera rate
    train_kwargs: dict | None = None  # for the closed-loop evaluation's classifier (train_simulated)


def run_demo(out, *, sample: Path | None = None, config: DemoConfig = DemoConfig(), show_progress: bool | None = None, rrd: Path | None = None) -> DemoResult:
    """Run the whole pipeline on the built-in sample into the folder ``out``.

    Returns the summary (also written to ``out/summary.json``).
    """
    t_start = time.perf_counter()
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(out, "the demo's output folder is a file", "pass --out NEW_FOLDER")
    if out.exists() and any(out.iterdir()):
        raise InputError(out, "the demo's output folder exists and is not empty", "pass --out NEW_FOLDER or remove it")
    out.mkdir(parents=True, exist_ok=True)
    sample = Path(sample) if sample is not None else sample_path()
    src = load_recording(sample)
    steps = ["simulate: film the sample", "measure", "sync", "train", "evaluate", "diagnose", "report"]
    bar = progress(total=len(steps), desc="demo", unit="step", enabled=show_progress)
    timings = {}
    summary: dict = {"sample": str(sample), "out": str(out)}
    rrd = Path(rrd) if rrd is not None else out / "demo.rrd"

    def step(name):
        bar.set_description(f"demo: {name}")
        timings[name] = time.perf_counter()

    def done(name):
        timings[name] = time.perf_counter() - timings[name]
        bar.update(1)

    with RunLog(rrd, recording_name="jawgauge demo") as log:
        # 1. simulate: the synthetic camera films the sample
        step("simulate")
        spec = SimulationSpec.from_dict({**src.meta["simulation"], "video": True, **({"camera_fps": config.camera_fps} if config.camera_fps else {})})
        rec, _ = add_camera(src, out / "recording", spec)
        done("simulate")

        # 2. measure every frame
        step("measure")
        m = measure_input(rec.path, MeasureConfig(), show_progress=False, strict=True)
        m.to_csv(out / "angles.csv")
        summary["vision"] = _vision_error(rec, m)
        done("measure")

        # 3. sync the camera clock to the drive clock: jaw.csv + sync.json
        step("sync")
        sync_result, _ = sync_recording(rec.path, angles=out / "angles.csv")
        rec = load_recording(rec.path)
        summary["sync"] = _clock_error(rec, sync_result)
        done("sync")

        # 4. train the stage classifier on the vision-measured, synced jaw angle
        step("train")
        training = train_recordings([rec])
        model, report = training.model, training.report
        save_model(model, out / "model")
        write_json(out / "model" / "report.json", training)
        summary["train"] = {k: report[k] for k in ("n_samples", "train_seconds", "error_rates", "features")}
        summary["train"]["labels"] = report.get("labels")
        done("train")

        # 5. evaluate the compensators in closed loop, θa measured by vision
        step("evaluate")
        # The compensator's classifier is trained on simulated open- and closed-loop
        # runs of the same instrument (evaluate's default): under compensation the
        # motor crosses the play faster than in the open-loop sample, and a model
        # trained on open-loop data alone misses the engagement there (its plays
        # are then rejected and svm falls back to the trained play width).
        evaluation = evaluate_closed_loop(None, ClosedLoopConfig(profiles=("sine",), cycles=config.cycles, measured_by="vision", camera_fps=spec.camera_fps, seed=spec.seed,
                                                                 plant_config=PlantConfig.from_dict(rec.meta["true_parameters"]["plant"]), train_kwargs=config.train_kwargs))
        write_evaluation(out / "evaluate", evaluation)
        svm = evaluation.headline["svm"]
        summary["evaluate"] = {
            "measured_by": evaluation["measured_by"],
            "vision_error_deg": evaluation["vision_error_deg"],
            **{k: evaluation.overall(k) for k in ("none", "svm", "oracle", "inverse")},
            "svm_stage_agreement": svm.get("stage_agreement"),
            "svm_plays": {"measured": svm.get("plays_measured"), "rejected": svm.get("plays_rejected")},
            "classifier_trained_on": "simulated open- and closed-loop runs of the sample's instrument",
        }
        done("evaluate")

        # 6. diagnose what a rigid model of the instrument misses
        step("diagnose")
        diag = diagnose_recording(rec)
        (out / "diagnose").mkdir(exist_ok=True)
        write_json(out / "diagnose" / "diagnosis.json", diag.to_json())
        summary["diagnose"] = {
            "verdict": diag["verdict"],
            "found": [{k: f[k] for k in ("effect", "params", "where", "gap_before", "gap_after")} for f in diag["found"]],
        }
        done("diagnose")

        # 7. report: plots, the Rerun recording, the summary
        step("report")
        report_dir = out / "report"
        atomic_write_bytes(report_dir / "cycle_error.png", plot_cycle_errors(evaluation))
        atomic_write_bytes(report_dir / "vision.png", _plot_vision(rec, m, sync_result))
        atomic_write_bytes(report_dir / "diagnosis.png", plot_diagnosis(diag))
        log_recording(log, rec)  # drive, the measured jaw (jaw.csv), the truth and its stages
        _log_frames(log, rec, m, sync_result)
        log_stages(log, rec, model)
        log_cycle_errors(log, evaluation)
        log_diagnosis(log, diag)
        done("report")
    bar.close()
    summary["timings_s"] = {k: round(v, 2) for k, v in timings.items()}
    summary["rrd"] = str(rrd)
    summary["seconds"] = time.perf_counter() - t_start
    result = DemoResult(out=out, summary=DemoSummary(summary), seconds=summary["seconds"])
    write_json(out / "summary.json", result)
    return result


def format_summary(s: Mapping) -> str:
    """The demo's summary table (plain text)."""
    v, sy, tr, ev = s["vision"], s["sync"], s["train"], s["evaluate"]
    crb = v.get("cramer_rao_sigma_deg") or {}
    lines = [
        "jawgauge demo — seed instrument, θe = 30·sin(2π·0.47 t)",
        "",
        f"vision    {v['ok_frames']}/{v['frames']} frames ok, RMS error vs truth {v['rms_error_deg']:.4f} deg "
        f"(median σ {v['median_sigma_deg']:.4f} deg, Cramér–Rao {crb.get('lower', float('nan')):.4f} deg), {v['frames_per_s']:.0f} frames/s",
        f"sync      offset {sy['offset_s'] * 1e3:.4f} ms (true {sy['offset_true_s'] * 1e3:.4f}, error {sy['offset_error_s'] * 1e6:+.1f} µs ± {sy['offset_sigma_s'] * 1e6:.1f}), "
        f"drift {sy['drift_ppm']:.2f} ppm (true {sy['drift_true_ppm']:.2f}, error {sy['drift_error_ppm']:+.2f} ± {sy['drift_sigma_ppm']:.2f})",
        *([f"          of that σ, {sy['transmission_lag_sigma_s'] * 1e6:.0f} µs is the transmission lag ({sy['transmission_lag_source']}"
           + (": not trusted beyond it, fix: --trigger or --lag-s" if sy["lag_limited"] else "")
           + f"); it moves the per-cycle MAE by up to {sy['lag_mae_shift_deg']['max']:.3f} deg"] if sy.get("lag_mae_shift_deg") else []),
        "",
        "Table 2  error rates (fractions)      positive     negative",
    ]
    for split in ("train", "test"):
        for kind in ("B->N", "N->B"):
            r = tr["error_rates"][split][kind]
            lines.append(f"         {split:5s} {kind:4s}                   {100 * r['positive']:8.3f} %   {100 * r['negative']:8.3f} %")
    lines += [
        f"         {tr['n_samples']} samples, trained in {tr['train_seconds']:.1f} s",
        "",
        f"Table 3  per-cycle MAE, θa measured by {ev['measured_by']} (vision error {ev['vision_error_deg']:.4f} deg RMS)",
    ]
    for k in ("none", "inverse", "svm", "oracle"):
        lines.append(f"         {k:8s} MAE {ev[k]['mae_deg']:.4f} deg   ERR {ev[k]['err']:.4f}")
    plays = ev.get("svm_plays") or {}
    lines.append(
        f"         svm: stage agreement {ev.get('svm_stage_agreement') or float('nan'):.3f}, "
        f"{plays.get('rejected')}/{plays.get('measured')} measured plays rejected (rejected plays fall back to the trained width)"
    )
    dg = s["diagnose"]
    lines += ["", f"diagnose verdict: {dg['verdict']}"]
    for f in dg["found"]:
        params = ", ".join(f"{k}={val:.4g}" for k, val in f["params"].items())
        gb, ga = f["gap_before"], f["gap_after"]
        lines.append(f"         {f['effect']} ({params}): {f['where']}")
        lines.append(
            f"         held-out gap angle {gb.get('angle_rms_deg') or float('nan'):.4g} -> {ga.get('angle_rms_deg') or float('nan'):.4g} deg, "
            f"current {gb.get('current_rms_A') or float('nan'):.4g} -> {ga.get('current_rms_A') or float('nan'):.4g} A"
        )
    lines += ["", "times: " + ", ".join(f"{k} {v:.1f} s" for k, v in s["timings_s"].items())]
    return "\n".join(lines)

"""``jawgauge diagnose RECORDING --out DIR``: where model and data disagree, and the missing effect.

Writes ``DIR/diagnosis.json`` (format ``jawgauge-diagnosis/1``), ``DIR/diagnosis.png``
(residuals before and after on the held-out cycles) and a Rerun recording
(``--rrd FILE``, default ``DIR/diagnosis.rrd``) with the drive streams, the
measured jaw angle and the residuals of both channels before and after.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ..io import InputError, atomic_write_bytes, read_json, write_json
from ..recording import load_recording


def register(sub):
    p = sub.add_parser(
        "diagnose",
        help="fit the rigid baseline, find where it disagrees with the data and name the missing effect",
        description=(
            "Fit the rigid model (jaw = motor + offset; current = a*acc + b*vel + c) to the recording, "
            "analyse the residuals of the angle (jaw.csv) and current (drive.csv) channels, fit each "
            "effect of the vocabulary and keep those that shrink the gap on held-out cycles."
        ),
    )
    p.add_argument("recording", help="recording folder (jawgauge-recording/1) with drive.csv and, for the angle channel, jaw.csv")
    p.add_argument("--out", required=True, help="output folder for diagnosis.json and diagnosis.png")
    p.add_argument("--model", help="start from this model: a diagnosis.json (its `model`) from an earlier run")
    p.add_argument("--rrd", help="Rerun recording to write (default OUT/diagnosis.rrd)")
    p.add_argument("--max-effects", type=int, default=3, help="add at most this many effects (default 3)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..calibration.discrepancy import diagnose_recording, model_from_dict, public

    rec = load_recording(args.recording)
    model = None
    if args.model:
        data = read_json(args.model)
        if not isinstance(data, dict):
            raise InputError(args.model, "the model file does not hold a JSON object", "pass a diagnosis.json written by `jawgauge diagnose`")
        model = model_from_dict(data, source=args.model)
    if args.max_effects < 0:
        raise InputError(None, "--max-effects is negative", "give 0 or more")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if rec.jaw is None and rec.frames is not None:
        # only frames: measure and sync them first, into OUT (the recording is never modified)
        from ..pipeline.sync import sync_recording
        from ..recording import load_jaw

        res, _ = sync_recording(rec, out_path=out, force=True)
        rec = rec.replace(jaw=load_jaw(out / "jaw.csv"))
        print(f"diagnose: the recording has frames but no jaw.csv: measured and synced them first ({res.method}, "
              f"offset {res.offset_s * 1e3:.3f} ms, drift {res.drift_ppm:.2f} ppm) -> {out / 'jaw.csv'}, {out / 'sync.json'}")
    diag = diagnose_recording(rec, model=model, max_effects=args.max_effects)
    rrd = Path(args.rrd) if args.rrd else out / "diagnosis.rrd"
    write_json(out / "diagnosis.json", public(diag))
    atomic_write_bytes(out / "diagnosis.png", plot_diagnosis(diag))
    write_diagnosis_rrd(rrd, rec, diag)
    found = ", ".join(f"{f['effect']} {_params(f['params'])}" for f in diag["found"]) or "nothing beyond the noise"
    gb, ga = diag["baseline_gap"], diag["final_gap"]
    print(f"  where: {diag['found'][0]['where'] if diag['found'] else diag['where_after']}")
    print(
        f"diagnose: {rec.path.name}: verdict {diag['verdict']}; found {found}; held-out gap "
        f"angle {_num(gb['angle_rms_deg'])} -> {_num(ga['angle_rms_deg'])} deg, "
        f"current {_num(gb['current_rms_A'])} -> {_num(ga['current_rms_A'])} A; wrote {out / 'diagnosis.json'}, {rrd}"
    )
    return 0


def _num(x):
    return "n/a" if x is None else f"{x:.4g}"


def _params(p: dict) -> str:
    return "(" + ", ".join(f"{k}={v:.4g}" for k, v in p.items()) + ")"


def _residual_series(diag: dict):
    """Residuals of the starting and the final model on the full drive/jaw clocks."""
    from ..calibration.discrepancy import _residuals

    d = diag["_data"]
    jb, cb = _residuals(diag["_baseline_model"], d)
    ja, ca = _residuals(diag["_final_model"], d)
    return d, (jb, ja), (cb, ca)


def plot_diagnosis(diag: dict) -> bytes:
    """Before/after residual plot of both channels on the held-out cycles, as PNG bytes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d, (jb, ja), (cb, ca) = _residual_series(diag)
    rows = [r for r in (("angle", d.jaw_t_s, jb, ja, d.jaw_test, "deg"), ("current", d.t_s, cb, ca, d.test, "A")) if r[2] is not None]
    fig, axes = plt.subplots(len(rows), 1, figsize=(10, 3.2 * len(rows)), squeeze=False, sharex=True)
    names = " + ".join(f["effect"] for f in diag["found"]) or "none"
    for ax, (ch, t, before, after, test, unit) in zip(axes[:, 0], rows):
        b = np.where(test, before, np.nan)
        a = np.where(test, after, np.nan)
        rb = np.sqrt(np.nanmean(b**2)) if np.any(test) else float("nan")
        ra = np.sqrt(np.nanmean(a**2)) if np.any(test) else float("nan")
        ax.plot(t, b, color="0.6", lw=0.8, label=f"rigid baseline (RMS {rb:.3g} {unit})")
        ax.plot(t, a, color="tab:orange", lw=0.8, label=f"with {names} (RMS {ra:.3g} {unit})")
        ax.set_ylabel(f"{ch} residual [{unit}]")
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s] (held-out cycles only)")
    fig.suptitle(f"jawgauge diagnose: verdict {diag['verdict']}", fontsize=11)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def log_diagnosis(log, diag: dict) -> None:
    """Log a diagnosis into an open :class:`jawgauge.rerun_log.RunLog`: residuals before/after, verdict.

    ``diagnosis/<angle|current>/before`` is the starting (rigid) model's residual,
    ``.../after`` the final model's, on the drive clock; the found effects and the
    verdict go to the text log.
    """
    d, (jb, ja), (cb, ca) = _residual_series(diag)
    if jb is not None:
        log.log_residuals(d.jaw_t_s, "angle", jb, ja)
    log.log_residuals(d.t_s, "current", cb, ca)
    for f in diag["found"]:
        log.log_text(f"found {f['effect']} {_params(f['params'])}: {f['where']}", t_s=float(d.t_s[-1]))
    log.log_text(f"diagnosis verdict: {diag['verdict']}", t_s=float(d.t_s[-1]))


def write_diagnosis_rrd(path, rec, diag: dict) -> Path:
    """One Rerun recording of the diagnosis: drive streams, jaw angle, residuals before/after, verdict."""
    from ..rerun_log import RunLog

    dr = rec.drive
    with RunLog(path, recording_name=f"diagnose {rec.path.name if rec.path else ''}".strip()) as log:
        log.log_drive(dr.t_s, dr.motor_angle_deg, dr.motor_current_A, dr.command_deg, dr.expected_deg)
        if rec.jaw is not None:
            log.log_jaw_angle(rec.jaw.t_s, rec.jaw.jaw_angle_deg, rec.jaw.sigma_deg)
        if rec.truth is not None:
            log.log_truth(rec.truth.t_s, rec.truth.jaw_angle_deg)
        log_diagnosis(log, diag)
    return Path(path)

"""``jawgauge diagnose RECORDING --out DIR``: where model and data disagree, and the missing effect.

Writes ``DIR/diagnosis.json`` (format ``jawgauge-diagnosis/1``), ``DIR/diagnosis.png``
(residuals before and after on the held-out cycles) and a Rerun recording
(``--rrd FILE``, default ``DIR/diagnosis.rrd``) with the drive streams, the
measured jaw angle and the residuals of both channels before and after.
"""

from __future__ import annotations

from ..recording import JAW_FILE, SYNC_FILE, load_recording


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
    p.add_argument("--rrd", help="Rerun recording to write (default OUT/diagnosis.rrd)")
    add_diagnose_options(p)
    p.set_defaults(func=run)


def add_diagnose_options(p) -> None:
    """The options of the diagnosis, shared with ``jawgauge batch diagnose``."""
    p.add_argument("--model", help="start from this model: a diagnosis.json (its `model`) from an earlier run")
    p.add_argument("--max-effects", type=int, default=3, help="add at most this many effects (default 3)")


def run(args) -> int:
    from ..pipeline.diagnose import format_params, read_start_model, run_diagnosis

    rec = load_recording(args.recording)
    model = read_start_model(args.model) if args.model else None
    done = run_diagnosis(rec, args.out, model=model, max_effects=args.max_effects, rrd=args.rrd)
    diag, out = done.diagnosis, done.json_path.parent
    if done.sync is not None:
        res = done.sync
        print(f"diagnose: the recording has frames but no jaw.csv: measured and synced them first ({res.method}, "
              f"offset {res.offset_s * 1e3:.3f} ms, drift {res.drift_ppm:.2f} ppm) -> {out / JAW_FILE}, {out / SYNC_FILE}")
    found = ", ".join(f"{f['effect']} {format_params(f['params'])}" for f in diag["found"]) or "nothing beyond the noise"
    gb, ga = diag["baseline_gap"], diag["final_gap"]
    print(f"  where: {diag['found'][0]['where'] if diag['found'] else diag['where_after']}")
    print(
        f"diagnose: {rec.path.name}: verdict {diag['verdict']}; found {found}; held-out gap "
        f"angle {_num(gb['angle_rms_deg'])} -> {_num(ga['angle_rms_deg'])} deg, "
        f"current {_num(gb['current_rms_A'])} -> {_num(ga['current_rms_A'])} A; wrote {done.json_path}, {done.rrd_path}"
    )
    return 0


def _num(x):
    return "n/a" if x is None else f"{x:.4g}"

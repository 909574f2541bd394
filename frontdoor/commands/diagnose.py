"""``jawgauge diagnose RECORDING [RECORDING ...] --out DIR``: where model and data disagree, and the missing effect.

Writes ``DIR/diagnosis.json`` (format ``jawgauge-diagnosis/1``), ``DIR/diagnosis.png``
(residuals before and after on the held-out cycles) and a Rerun recording
(``--rrd FILE``, default ``DIR/diagnosis.rrd``) with the drive streams, the
measured jaw angle and the residuals of both channels before and after.

Several recordings of one instrument are a session
(:func:`jawgauge.pipeline.session.run_session_diagnosis`): one model for all
runs, chosen by leave-one-run-out prediction, ``DIR/diagnosis.json`` with its
``session`` section, each run also diagnosed alone into ``DIR/runs/NAME/``, on
Dask (a local cluster, or ``--scheduler ADDRESS``).
"""

from __future__ import annotations

from pathlib import Path

from ..io import InputError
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
    p.add_argument("recording", nargs="+", help="recording folder (jawgauge-recording/1) with drive.csv and, for the angle channel, jaw.csv; "
                   "several recordings of one instrument are diagnosed together as a session")
    p.add_argument("--out", required=True, help="output folder for diagnosis.json and diagnosis.png")
    p.add_argument("--rrd", help="Rerun recording to write (default OUT/diagnosis.rrd; a session writes OUT/runs/NAME/*.rrd)")
    add_diagnose_options(p)
    s = p.add_argument_group("a session (several recordings)")
    s.add_argument("--scheduler", metavar="ADDRESS", help="run on the Dask cluster at ADDRESS (default: a local cluster on this machine)")
    s.add_argument("--workers", type=int, help="worker processes of the local cluster (default: one per CPU)")
    s.add_argument("--session-effects", type=int, default=2, metavar="N", help="at most N effects in the session model (default 2)")
    p.set_defaults(func=run)


def add_diagnose_options(p) -> None:
    """The options of the diagnosis, shared with ``jawgauge batch diagnose``."""
    p.add_argument("--model", help="start from this model: a diagnosis.json (its `model`) from an earlier run")
    p.add_argument("--max-effects", type=int, default=3, help="add at most this many effects (default 3)")


def run(args) -> int:
    from ..pipeline.diagnose import format_params, format_runners_up, run_diagnosis

    if len(args.recording) > 1:
        return run_session(args)
    if args.scheduler or args.workers is not None:
        raise InputError(None, "--scheduler/--workers run a session (several recordings) on Dask; one recording is diagnosed here",
                         "leave them out, or pass several recordings of the instrument")
    rec = load_recording(args.recording[0])
    model = start_model(args.model, rec) if args.model else None
    done = run_diagnosis(rec, args.out, model=model, max_effects=args.max_effects, rrd=args.rrd)
    diag, out = done.diagnosis, done.json_path.parent
    if done.sync is not None:
        res = done.sync
        print(f"diagnose: the recording has frames but no jaw.csv: measured and synced them first ({res.method}, "
              f"offset {res.offset_s * 1e3:.3f} ms, drift {res.drift_ppm:.2f} ppm) -> {out / JAW_FILE}, {out / SYNC_FILE}")
    found = ", ".join(f"{f['effect']} {format_params(f['params'])}" for f in diag["found"]) or "nothing beyond the noise"
    gb, ga = diag["baseline_gap"], diag["final_gap"]
    print(f"  where: {diag['found'][0]['where'] if diag['found'] else diag['where_after']}")
    print(f"  held-out runners-up: {format_runners_up(diag)}")
    print(
        f"diagnose: {rec.path.name}: verdict {diag['verdict']}; found {found}; held-out gap "
        f"angle {_num(gb['angle_rms_deg'])} -> {_num(ga['angle_rms_deg'])} deg, "
        f"current {_num(gb['current_rms_A'])} -> {_num(ga['current_rms_A'])} A; wrote {done.json_path}, {done.rrd_path}"
    )
    return 0


def start_model(path, rec):
    """The ``--model`` file's model for this recording: a single run's as it is, a session's at the recording's conditions."""
    from ..io import read_json
    from ..pipeline.diagnose import read_start_model
    from ..pipeline.session import is_session_model, session_model_for

    doc = read_json(path)
    if isinstance(doc, dict) and is_session_model(doc):
        return session_model_for(doc, rec, source=path)
    return read_start_model(path)


def run_session(args) -> int:
    from ..pipeline.session import run_session_diagnosis

    if args.model:
        raise InputError(args.model, "--model starts a single-run diagnosis; a session chooses its own model from its runs",
                         "leave out --model, or diagnose one recording with it")
    if args.rrd:
        raise InputError(args.rrd, "--rrd names one run's Rerun recording; a session writes one per run under OUT/runs/NAME/",
                         "leave out --rrd")
    diag = run_session_diagnosis(args.recording, args.out, scheduler=args.scheduler, workers=args.workers,
                                 max_effects=args.session_effects, alone_max_effects=args.max_effects)
    ses = diag["session"]
    print(f"diagnose: session of {len(ses['runs'])} runs, each predicted from the others: verdict {diag['verdict']}; model {ses['model']}")
    for r in ses["runs"]:
        b, a = r["gap_before"]["angle_rms_deg"], r["gap_after"]["angle_rms_deg"]
        pp = r.get("plain_play") or {}
        print(f"  {r['name']}: held-out angle gap {b:.3f} -> {a:.3f} deg ({100 * a / b:.0f} % of rigid; plain play "
              f"{_num(pp.get('angle_rms_deg'))}), alone: {r['verdict_alone'] or 'n/a'}")
    gb, ga = diag["baseline_gap"], diag["final_gap"]
    print(f"diagnose: mean held-out gap angle {_num(gb['angle_rms_deg'])} -> {_num(ga['angle_rms_deg'])} deg, "
          f"current {_num(gb['current_rms_A'])} -> {_num(ga['current_rms_A'])} A; wrote {Path(args.out) / 'diagnosis.json'}, {Path(args.out) / 'runs'}")
    return 0


def _num(x):
    return "n/a" if x is None else f"{x:.4g}"

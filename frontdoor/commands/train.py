"""``jawgauge train RECORDING ... --out DIR``: train the movement-stage classifier.

Labels ξ come from each recording's measured, synchronised jaw angle
(``jaw.csv``) and its drive streams (``drive.csv``); the model is written as
plain JSON (``DIR/model.json``) beside ``DIR/report.json`` (Table 1 mutual
information, Table 2 error rates, timings).
"""

from __future__ import annotations

from pathlib import Path

from ..io import InputError


def register(sub):
    p = sub.add_parser("train", help="train the SVM movement-stage classifier on recordings with a measured jaw angle")
    p.add_argument("recordings", nargs="+", help="recording folders with jaw.csv (run `jawgauge sync` first)")
    p.add_argument("--test", nargs="+", default=[], metavar="REC", help="held-out recordings (e.g. another session), never trained on: report.json error_rates.heldout")
    p.add_argument("--out", required=True, help="output folder for model.json and report.json")
    p.add_argument("--method", choices=("exact", "nystroem"), default="exact", help="exact RBF SVC on a stratified subsample (default) or Nystroem + LinearSVC on all samples")
    p.add_argument("--features", default=None, help="comma-separated feature names, or 'auto' (mutual-information ranking), or 'torque' (the default plus load_take_up, from the spindle torque where every recording logs it), or 'play' (the travel as a share of the play read online from the current, where the drive shows the take-up of the load in at least half the training strokes: follows a play that drifts; report.json play_tracking says which); default theta_mx_deg,motor_speed_deg_per_s")
    p.add_argument("--max-samples", type=int, default=None, help="use at most this many samples")
    p.add_argument("--seed", type=int, default=0, help="seed of the 70/30 split and subsampling")
    p.add_argument("--labels", choices=("strokes", "velocity"), default="strokes", help="how the labels tell a resting jaw: per motor stroke from the jaw's departure and the motor's motion (default), or from the jaw's velocity")
    p.add_argument("--jaw-span-s", type=float, default=0.01, help="--labels velocity: span of the jaw-velocity difference (longer for a coarse jaw encoder); default 0.01")
    p.add_argument("--split", choices=("random", "strokes"), default="random", help="the 30 %% test part: random samples (default, the seed's Table 2) or whole strokes")
    p.add_argument("--direction", choices=("auto", "expected", "motor", "current"), default="auto",
                   help="motor direction s from theta_e (expected), the motor's turning points, or the current; auto (default): theta_e when it moves in every recording, else the motor")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    p.add_argument("--rrd", metavar="FILE", help="also write a Rerun recording of the first recording: streams, labels and the classifier's stage")
    p.set_defaults(func=run)


def _pct(x):
    return "n/a" if x is None or x != x else f"{100 * x:.3f}%"


def run(args) -> int:
    from ..control.features import FEATURE_NAMES
    from ..pipeline.train import train_recordings, write_training, write_training_rrd

    features = "default"
    if args.features:
        named = args.features.strip()
        features = named if named in ("auto", "torque", "play") else tuple(f.strip() for f in args.features.split(",") if f.strip())
        if features not in ("auto", "torque", "play"):
            bad = [f for f in features if f not in FEATURE_NAMES]
            if bad:
                raise InputError(None, f"unknown feature(s) {', '.join(bad)}", f"use names from {', '.join(FEATURE_NAMES)}, 'auto' or 'torque'")
    if args.max_samples is not None and args.max_samples < 100:
        raise InputError(None, "--max-samples must be at least 100", "give a larger number")
    if not (0 < args.jaw_span_s <= 1.0):
        raise InputError(None, "--jaw-span-s must be in (0, 1] seconds", "give e.g. --jaw-span-s 0.05")
    if Path(args.out).exists() and not args.overwrite:
        raise InputError(args.out, "the output folder already exists", "choose a new --out or pass --overwrite")
    label_params = {"method": args.labels} if args.labels == "strokes" else {"method": args.labels, "jaw_span_s": args.jaw_span_s}
    training = train_recordings(
        [Path(r) for r in args.recordings], features=features, method=args.method, max_samples=args.max_samples, seed=args.seed,
        label_params=label_params, test_recordings=[Path(r) for r in args.test], split=args.split, direction=args.direction,
    )
    model, report = training.model, training.report
    out = write_training(args.out, model, report, overwrite=args.overwrite)
    if args.rrd:
        write_training_rrd(args.rrd, model, args.recordings, label_params=label_params)
    if report["direction"]["why"].startswith("theta_e never moves"):
        print(f"train: note: {report['direction']['why']}")
    rates = report["error_rates"]
    held = f", heldout {_table2(rates['heldout'])}" if "heldout" in rates else ""
    print(
        f"train: {report['n_samples']} samples, features {', '.join(model.features)}, "
        f"test {_table2(rates['test'])}{held} (positive/negative), "
        f"trained in {report['train_seconds']:.1f} s -> {out / 'model.json'}"
    )
    for run in report.get("heldout", {}).get("per_run", []):
        print(f"train: heldout {Path(run['name']).name}: {_table2(run['error_rates'])}, labels' floor {_table2(run['floor'])}")
    return 0


def _table2(rates: dict) -> str:
    return f"B->N {_pct(rates['B->N']['positive'])}/{_pct(rates['B->N']['negative'])}, N->B {_pct(rates['N->B']['positive'])}/{_pct(rates['N->B']['negative'])}"

"""``jawgauge evaluate [RECORDING | --simulate] [--model DIR] --out DIR``.

Closed-loop evaluation of the compensators (none, svm, oracle, inverse) on the
simulated instrument, θa measured through the vision pipeline (default) from
rendered frames; writes ``DIR/cycles.csv`` and ``DIR/evaluation.json``.
A synthetic RECORDING names the instrument (its ``meta.json`` true
parameters) and, without ``--model``, is the training data.
"""

from __future__ import annotations

from pathlib import Path

from ..io import InputError


def register(sub):
    p = sub.add_parser("evaluate", help="closed-loop per-cycle error of the compensators (none, svm, oracle, inverse)")
    p.add_argument("recording", nargs="?", help="a synthetic recording: its instrument is evaluated (and, without --model, trained on)")
    p.add_argument("--simulate", action="store_true", help="evaluate on the built-in simulated instrument")
    p.add_argument("--out", required=True, help="output folder for cycles.csv and evaluation.json")
    p.add_argument("--profile", action="append", default=None, help="motion profile(s): sine (default), uniform, accel, variable, mixed; repeat for several")
    add_closed_loop_options(p)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    p.add_argument("--rrd", metavar="FILE", help="also write a Rerun recording: the svm run (drive, jaw, stage, compensation) and every compensator's per-cycle error")
    p.set_defaults(func=run)


def add_closed_loop_options(p) -> None:
    """The options of a closed-loop run, shared with ``jawgauge batch evaluate --simulate``."""
    p.add_argument("--model", help="folder with model.json from `jawgauge train` (default: train first)")
    p.add_argument("--cycles", type=int, default=11, help="cycles per run (the first is warm-up; default 11)")
    p.add_argument("--measured-by", choices=("vision", "truth"), default="vision", help="θa from rendered frames measured by the vision pipeline (default) or the simulator's truth")
    p.add_argument("--camera-fps", type=float, default=50.0, help="camera rate for --measured-by vision (default 50)")


def run(args) -> int:
    from dataclasses import replace

    from ..control.stage import load_model
    from ..pipeline.evaluate import closed_loop_config, evaluate_closed_loop, plant_from_recording, write_evaluation
    from ..pipeline.train import train_recordings
    from ..recording import load_recording
    from ..rerun_log import open_run_log

    if bool(args.recording) == bool(args.simulate):
        raise InputError(None, "give either a RECORDING or --simulate", "e.g. `jawgauge evaluate --simulate --out eval/`")
    profiles = tuple(args.profile or ["sine"])
    config = closed_loop_config(profiles=profiles, cycles=args.cycles, seed=args.seed, measured_by=args.measured_by, camera_fps=args.camera_fps)
    if Path(args.out).exists() and not args.overwrite:
        raise InputError(args.out, "the output folder already exists", "choose a new --out or pass --overwrite")
    model = load_model(args.model) if args.model else None
    plant = None
    if args.recording:
        rec = load_recording(args.recording)
        plant = plant_from_recording(rec)
        if model is None:
            print(f"evaluate: training on {args.recording} first (no --model given)")
            model, _ = train_recordings([rec])
    with open_run_log(args.rrd, recording_name="evaluate") as run_log:
        res = evaluate_closed_loop(model, replace(config, plant_config=plant), log=lambda m: print(f"evaluate: {m}"), run_log=None if args.rrd is None else run_log)
    head = res["profiles"][profiles[0]]
    n = head["cycles"]
    out = write_evaluation(args.out, res, overwrite=args.overwrite)
    ve = res["vision_error_deg"]
    ve_txt = f", vision error {ve:.4f} deg RMS at {res['camera_fps']:g} fps" if res["measured_by"] == "vision" and ve is not None else ""
    print(
        f"evaluate: {profiles[0]}, {n} cycles, measured by {res['measured_by']}{ve_txt}: "
        + ", ".join(f"{k} MAE {res[k]['mae_deg']['overall']:.3f} deg ERR {res[k]['err']:.3f}" for k in ("none", "svm", "oracle", "inverse"))
        + f" -> {out / 'evaluation.json'}"
    )
    return 0

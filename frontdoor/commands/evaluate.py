"""``jawgauge evaluate [RECORDING... | --simulate] [--baseline REC] [--model DIR] --out DIR``.

Two evaluations, one output shape (``DIR/cycles.csv``, ``DIR/evaluation.json``):

* closed loop on the simulated instrument (``--simulate``, or one synthetic
  RECORDING whose ``meta.json`` names it): the compensators none, svm,
  oracle and inverse, θa measured through the vision pipeline (default) from
  rendered frames; without ``--model`` the classifier is trained first;
* runs recorded on a rig (recordings that name no simulated instrument, or
  ``--as-recorded`` / ``--baseline``): the per-cycle error between θe and
  the measured jaw angle of each, and ERR against ``--baseline``.
"""

from __future__ import annotations

from pathlib import Path

from ..io import InputError

#: the closed-loop options (None in argparse: given or not is known; the defaults are ClosedLoopConfig's)
CLOSED_LOOP_OPTIONS = ("model", "profile", "cycles", "measured_by", "camera_fps")


def register(sub):
    p = sub.add_parser("evaluate", help="per-cycle error: closed loop of the compensators on the simulated instrument, or of runs recorded on a rig")
    p.add_argument("recording", nargs="*", help="recordings: runs made on a rig (per-cycle error of each), or one synthetic recording (its instrument in closed loop)")
    p.add_argument("--simulate", action="store_true", help="evaluate on the built-in simulated instrument")
    p.add_argument("--baseline", metavar="REC", help="recorded runs: the uncompensated run of the same profile; err = 1 - MAE/MAE_baseline")
    p.add_argument("--as-recorded", action="store_true", help="evaluate a synthetic recording like a rig's run (its jaw angle against theta_e) instead of running its instrument")
    p.add_argument("--warmup-cycles", type=int, default=None, help="first cycles listed but not counted in overall (default 1 in closed loop, 0 for recorded runs)")
    p.add_argument("--out", required=True, help="output folder for cycles.csv and evaluation.json")
    p.add_argument("--profile", action="append", default=None, help="closed loop: motion profile(s): sine (default), uniform, accel, variable, mixed; repeat for several")
    add_closed_loop_options(p)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    p.add_argument("--rrd", metavar="FILE", help="also write a Rerun recording: closed loop: the svm run and every compensator's per-cycle error; recorded: the first run and every run's per-cycle error")
    p.set_defaults(func=run)


def add_closed_loop_options(p) -> None:
    """The options of a closed-loop run, shared with ``jawgauge batch evaluate --simulate``."""
    p.add_argument("--model", help="closed loop: folder with model.json from `jawgauge train` (default: train first)")
    p.add_argument("--cycles", type=int, default=None, help="closed loop: cycles per run (the first is warm-up; default 11)")
    p.add_argument("--measured-by", choices=("vision", "truth"), default=None, help="closed loop: θa from rendered frames measured by the vision pipeline (default) or the simulator's truth")
    p.add_argument("--camera-fps", type=float, default=None, help="closed loop: camera rate for --measured-by vision (default 50)")


def run(args) -> int:
    from ..pipeline.evaluate import evaluation_mode
    from ..recording import load_recording

    if bool(args.recording) == bool(args.simulate):
        raise InputError(None, "give either RECORDING(s) or --simulate", "e.g. `jawgauge evaluate --simulate --out eval/` or `jawgauge evaluate REC... --out eval/`")
    if Path(args.out).exists() and not args.overwrite:
        raise InputError(args.out, "the output folder already exists", "choose a new --out or pass --overwrite")
    recs = [load_recording(r) for r in args.recording]
    if evaluation_mode(recs, simulate=args.simulate, as_recorded=args.as_recorded, baseline=args.baseline) == "closed_loop":
        return _closed_loop(args, recs[0] if recs else None)
    return _recorded(args, recs)


def _closed_loop(args, rec) -> int:
    from ..control.stage import load_model
    from ..pipeline.evaluate import closed_loop_config, run_closed_loop_evaluation
    from ..pipeline.train import RETRAIN

    if args.baseline or args.as_recorded:
        raise InputError(None, "--baseline and --as-recorded evaluate recorded runs, not the simulated closed loop", "give the recordings, not --simulate")
    profiles = tuple(args.profile or ["sine"])
    config = closed_loop_config(profiles=profiles, cycles=args.cycles, seed=args.seed, measured_by=args.measured_by, camera_fps=args.camera_fps,
                                warmup_cycles=args.warmup_cycles)
    model = load_model(args.model, retrain=RETRAIN) if args.model else None
    res = run_closed_loop_evaluation(rec, args.out, model=model, config=config, log=lambda m: print(f"evaluate: {m}"), rrd=args.rrd,
                                     overwrite=args.overwrite)
    out = Path(args.out)
    head = res["profiles"][profiles[0]]
    ve = res["vision_error_deg"]
    ve_txt = f", vision error {ve:.4f} deg RMS at {res['camera_fps']:g} fps" if res["measured_by"] == "vision" and ve is not None else ""
    print(
        f"evaluate: {profiles[0]}, {head['cycles']} cycles, measured by {res['measured_by']}{ve_txt}: "
        + ", ".join(f"{k} MAE {res[k]['mae_deg']['overall']:.3f} deg ERR {res[k]['err']:.3f}" for k in ("none", "svm", "oracle", "inverse"))
        + f" -> {out / 'evaluation.json'}"
    )
    return 0


def _recorded(args, recs) -> int:
    from ..pipeline.evaluate import measured_by_words, run_recorded_evaluation
    from ..recording import load_recording

    given = [f"--{k.replace('_', '-')}" for k in CLOSED_LOOP_OPTIONS if getattr(args, k) is not None]
    if given:
        raise InputError(None, f"{', '.join(given)} set(s) the simulated closed loop, which recorded runs do not run",
                         "leave it out (recorded runs are evaluated as they were run), or evaluate with --simulate")
    baseline = load_recording(args.baseline) if args.baseline else None
    res = run_recorded_evaluation(recs, args.out, baseline=baseline, warmup_cycles=args.warmup_cycles or 0, overwrite=args.overwrite, rrd=args.rrd)
    for name, e in res["recorded"].items():
        s = e.get("sync")
        if s and s.get("from"):  # its own jaw.csv, synced earlier by `jawgauge sync`
            print(f"evaluate: {name}: jaw.csv on the clock that `jawgauge sync` fitted ({s.get('method')}, offset {s.get('offset_s', float('nan')) * 1e3:.3f} ms, "
                  f"lag sigma {s.get('transmission_lag_sigma_s', 0.0) * 1e6:.0f} us, from its {s['from']})")
        elif s:
            print(f"evaluate: {name} has frames but no jaw.csv: measured and synced them first ({s['method']}, offset {s['offset_s'] * 1e3:.3f} ms, "
                  f"drift {s['drift_ppm']:.2f} ppm) -> {Path(args.out) / s['jaw_csv']}")
        if e.get("lag_mae_shift_deg"):
            shift = e["lag_mae_shift_deg"]
            print(f"evaluate: {name}: the lag's sigma ({shift['sigma_s'] * 1e6:.0f} us) moves a cycle's MAE by up to {shift['max']:.4f} deg "
                  f"(the overall MAE by {shift['overall']:.4f} deg)")
    parts = []
    for name, e in res["recorded"].items():
        err = "" if e["err"] is None else (" (baseline)" if name == res["baseline"] else f" ERR {e['err']:.3f}")
        parts.append(f"{name} MAE {e['mae_deg']['overall']:.3f} deg over {e['cycles'] - res['warmup_cycles']} cycle(s){err}")
    print(f"evaluate: {len(res['recorded'])} recorded run(s), measured by {measured_by_words(res)}: " + ", ".join(parts) + f" -> {Path(args.out) / 'evaluation.json'}")
    return 0

"""``jawgauge batch STEP INPUTS... --out DIR``: a step over many inputs, on Dask distributed.

STEP is ``import mrd``, ``measure``, ``sync``, ``diagnose`` or ``evaluate
--simulate``; each input runs through the single command's library function
on a worker (:mod:`jawgauge.pipeline.batch`). Without ``--scheduler`` the
workers are a local cluster of ``--workers`` processes; with it, a running
Dask cluster's. Writes ``DIR/batch.csv`` (input, status, output, seconds,
message, ...) and ``DIR/summary.json``. Exit code 0 when every input is ok or
skipped, 3 when some failed (the table says which and why), 2 when the batch
could not start.
"""

from __future__ import annotations

import sys

from .diagnose import add_diagnose_options
from .evaluate import add_closed_loop_options
from .import_ import add_mrd_options
from .measure import add_measure_options, measure_config
from .sync import add_sync_options, sync_config

#: exit code of a batch that ran to the end with some inputs failed
EXIT_SOME_FAILED = 3

_EPILOG = """\
On a cluster: start a scheduler (`dask scheduler`) and workers that have jawgauge
installed (`dask worker tcp://HOST:8786 --nthreads 1`), with the inputs and DIR on a
filesystem they all see at the same paths, then pass --scheduler tcp://HOST:8786.
Run the same command again to resume: inputs whose output exists and validates are
skipped (--force does them all again).
"""


def register(sub):
    p = sub.add_parser(
        "batch",
        help="run import mrd, measure, sync, diagnose or an evaluate --simulate sweep over many inputs (Dask: this machine or a cluster)",
        description="Run one step over many inputs on Dask distributed workers: a local cluster, or a scheduler's address.",
        epilog=_EPILOG,
    )
    steps = p.add_subparsers(dest="step", metavar="STEP")
    steps.required = True

    imp = steps.add_parser("import", help="real bench data into recording folders")
    kinds = imp.add_subparsers(dest="kind", metavar="KIND")
    kinds.required = True
    m = kinds.add_parser("mrd", help="MRD da Vinci tool bench files (XY.TXT) → OUT/XY/ recordings")
    m.add_argument("inputs", nargs="+", metavar="FILE.TXT")
    add_mrd_options(m)
    _add_engine_options(m)

    for name, help_text, metavar, add_options in _RECORDING_STEPS:
        sp = steps.add_parser(name, help=help_text)
        sp.add_argument("inputs", nargs="+", metavar=metavar)
        add_options(sp)
        _add_engine_options(sp)

    ev = steps.add_parser("evaluate", help="a sweep of closed-loop evaluations, one per PROFILE:SEED → OUT/PROFILE-seedSEED/")
    ev.add_argument("inputs", nargs="*", metavar="PROFILE:SEED", help="cases, e.g. sine:0 uniform:3 (added to those of --profile x --seed)")
    ev.add_argument("--simulate", action="store_true", required=True, help="on the built-in simulated instrument (the only kind of sweep)")
    ev.add_argument("--profile", action="append", default=None, help="profile(s) of the sweep; with --seed, every profile x seed is a case")
    ev.add_argument("--seed", action="append", default=None, metavar="N|A-B", help="seed(s) of the sweep: N or a range A-B; repeat for several (default 0)")
    add_closed_loop_options(ev)
    _add_engine_options(ev)
    p.set_defaults(func=run)


def _add_sync_batch_options(p) -> None:
    add_sync_options(p)
    p.add_argument("--angles-dir", metavar="DIR", help="take each recording's angles from DIR/NAME_angles.csv (a `batch measure` output folder)")


#: the steps over recordings (or videos): name, help, what an input is, the step's own options
_RECORDING_STEPS = (
    ("measure", "the jaw angle of every frame → OUT/NAME_angles.csv", "INPUT", add_measure_options),
    ("sync", "camera clock → drive clock → OUT/NAME/jaw.csv and sync.json (the recordings are not touched)", "RECORDING", _add_sync_batch_options),
    ("diagnose", "the missing effect of each recording → OUT/NAME/diagnosis.json, .png, .rrd", "RECORDING", add_diagnose_options),
)


def _add_engine_options(p) -> None:
    p.add_argument("--out", required=True, metavar="DIR", help="output folder: one output per input, batch.csv, summary.json")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (default: a local cluster)")
    p.add_argument("--scheduler-file", metavar="FILE", help="the scheduler file written by `dask scheduler --scheduler-file FILE`")
    p.add_argument("--workers", type=int, default=None, metavar="N", help="worker processes of the local cluster (default: one per CPU)")
    p.add_argument("--dashboard-address", default=":8787", metavar="[HOST]:PORT", help="the local cluster's dashboard (default :8787; :0 for any free port)")
    p.add_argument("--force", action="store_true", help="redo inputs whose output exists and validates (default: skip them)")


def _step(args):
    from ..pipeline import batch

    if args.step == "import":
        return batch.ImportMrdStep(jaw_per_motor=args.gain, trim_glitches=not args.keep_glitches, command_source=args.command_source), args.inputs
    if args.step == "measure":
        return batch.MeasureStep(config=measure_config(args), fps=args.fps), args.inputs
    if args.step == "sync":
        angles = None if args.angles_dir is None else str(_absolute(args.angles_dir))
        return batch.SyncStep(config=sync_config(args), angles_dir=angles), args.inputs
    if args.step == "diagnose":
        if args.max_effects < 0:
            from ..io import InputError

            raise InputError(None, "--max-effects is negative", "give 0 or more")
        return batch.DiagnoseStep(max_effects=args.max_effects, model_path=_checked(args.model, _read_start_model)), args.inputs
    return _evaluate_step(args)


def _evaluate_step(args):
    from ..control.stage import load_model
    from ..pipeline import batch
    from ..pipeline.train import RETRAIN
    from ..pipeline.evaluate import closed_loop_config

    config = closed_loop_config(cycles=args.cycles, measured_by=args.measured_by, camera_fps=args.camera_fps)
    cases = list(args.inputs)
    if args.profile or args.seed:
        closed_loop_config(profiles=args.profile or ["sine"])  # an unknown profile stops the batch before it starts
        cases += batch.sweep_cases(args.profile or ["sine"], args.seed or ["0"])
    return batch.EvaluateStep(config=config, model_path=_checked(args.model, lambda p: load_model(p, retrain=RETRAIN))), cases


def _absolute(path):
    from pathlib import Path

    return Path(path).expanduser().absolute()


def _checked(path, loader):
    """``path`` made absolute after ``loader`` read it (a bad file stops the batch before it starts); None stays None."""
    if path is None:
        return None
    loader(path)
    return str(_absolute(path))


def _read_start_model(path):
    from ..pipeline.diagnose import read_start_model

    return read_start_model(path)


def run(args) -> int:
    from ..pipeline.batch import BatchInterrupted, batch_lock, make_items, open_engine, run_batch

    step, inputs = _step(args)
    items = make_items(step, inputs, args.out)
    title = f"batch {step.title}"
    try:
        with batch_lock(args.out), open_engine(args.scheduler, workers=args.workers, scheduler_file=args.scheduler_file,
                                               dashboard_address=args.dashboard_address) as engine:
            print(f"{title}: {len(items)} input(s) on {engine.describe()} (started in {engine.startup_seconds:.1f} s)", flush=True)
            try:
                res = run_batch(engine, step, items, args.out, force=args.force)
            except BatchInterrupted as stop:
                print(f"{title}: interrupted after {stop.finished} of {stop.total}; run the same command again to resume "
                      f"(the finished inputs' outputs are in place, {stop.csv_path} lists the others as cancelled); "
                      "stopping the workers once their running input returns", file=sys.stderr, flush=True)
                return 130
    except KeyboardInterrupt:
        print(f"{title}: interrupted before any input ran; nothing was written", file=sys.stderr)
        return 130
    s = res.summary
    for r in res.failed:
        print(f"{title}: {r.status}: {r.input}: {r.message}", file=sys.stderr)
    peak = max((w["peak_rss_MiB"] for w in s["workers"].values()), default=float("nan"))
    print(
        f"{title}: {s['ok']} ok, {s['skipped']} skipped, {s['failed'] + s['cancelled']} failed of {s['inputs']} in {s['wall_seconds']:.1f} s "
        f"({s['work_seconds']:.1f} s of work on {engine.workers} worker(s), worker peak memory {peak:.0f} MiB) -> {res.csv_path}, {res.json_path}"
    )
    return EXIT_SOME_FAILED if res.failed else 0

"""``jawgauge demo [--out DIR]``: the whole pipeline on the built-in sample."""

from __future__ import annotations

from pathlib import Path


def register(sub):
    p = sub.add_parser(
        "demo",
        help="run the whole pipeline (simulate → measure → sync → train → evaluate → diagnose) on the built-in sample",
    )
    p.add_argument("--out", default=None, help="report folder, new or empty (default ./jawgauge-demo, or -2, -3 ... if that is taken)")
    p.add_argument("--rrd", default=None, help="Rerun recording to write (default OUT/demo.rrd)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..pipeline.demo import format_summary, run_demo

    res = run_demo(Path(args.out) if args.out else _free_folder(Path("jawgauge-demo")), rrd=args.rrd)
    print(format_summary(res.summary))
    ev = res.summary["evaluate"]
    print(
        f"demo: {res.out}: vision {res.summary['vision']['rms_error_deg']:.4f} deg RMS, "
        f"sync offset error {res.summary['sync']['offset_error_s'] * 1e6:+.0f} µs, "
        f"svm ERR {ev['svm']['err']:.3f} (oracle {ev['oracle']['err']:.3f}), verdict {res.summary['diagnose']['verdict']}; "
        f"{res.seconds:.0f} s; report in {res.out / 'report'}, Rerun: {res.summary['rrd']}"
    )
    return 0


def _free_folder(base: Path) -> Path:
    """``base`` if it is new or empty, else the first free ``base-2``, ``base-3``, ..."""
    candidate, k = base, 1
    while candidate.exists() and any(candidate.iterdir()):
        k += 1
        candidate = base.with_name(f"{base.name}-{k}")
    return candidate

"""``jawgauge import mrd FILE.TXT OUT`` / ``jawgauge import emps FILE.mat OUT``: real bench data → recording.

The module is ``import_`` because ``import`` is a Python keyword; the CLI name is ``import``.
"""

from __future__ import annotations

import sys


def register(sub):
    p = sub.add_parser("import", help="convert real bench data (MRD da Vinci tool, EMPS) into a recording folder")
    kinds = p.add_subparsers(dest="kind", metavar="KIND")
    kinds.required = True
    m = kinds.add_parser(
        "mrd",
        help="an MRD da Vinci tool bench file (XY.TXT, MRDLab/mis-tool-characterization)",
        description="drive.csv from the spindle encoder (jaw-equivalent, ratio estimated from the data), the motor current and the "
        "trajectory target; jaw.csv from the jaw encoder. Start-up transients are reported and trimmed unless --keep-glitches.",
    )
    m.add_argument("file", help="the XY.TXT bench file")
    m.add_argument("out", help="recording folder to create")
    add_mrd_options(m)
    m.add_argument("--overwrite", action="store_true", help="replace OUT if it exists")
    m.add_argument("--rrd", metavar="FILE", help="also write a Rerun recording of the imported streams")
    m.set_defaults(func=run)
    e = kinds.add_parser(
        "emps",
        help="the EMPS benchmark's DATA_EMPS.mat (position in mm as motor and jaw, force in N as current)",
    )
    e.add_argument("file", help="DATA_EMPS.mat")
    e.add_argument("out", help="recording folder to create")
    e.add_argument("--overwrite", action="store_true", help="replace OUT if it exists")
    e.add_argument("--rrd", metavar="FILE", help="also write a Rerun recording of the imported streams")
    e.set_defaults(func=run)


def add_mrd_options(m) -> None:
    """The options of an MRD import, shared with ``jawgauge batch import mrd``."""
    m.add_argument("--gain", type=float, default=None, help="jaw/spindle gain to use instead of the estimate (e.g. -0.89)")
    m.add_argument("--keep-glitches", action="store_true", help="keep detected start transients in the data (they are still reported)")
    # dest: `command` is the subcommand's name (cli.py)
    m.add_argument("--command", dest="command_source", choices=("auto", "target", "header", "spindle"), default="auto",
                   help="command_deg from the trajectory target (column 10), the header's sine, or the spindle angle; "
                        "auto (default): the target if it moves, else the header's sine if the spindle follows it, else the spindle")


def run(args) -> int:
    # the importers (scipy) are imported here, when used: `jawgauge --help` stays quick (issue #24)
    from ..importers import import_emps, import_mrd

    if args.kind == "mrd":
        res = import_mrd(args.file, args.out, jaw_per_motor=args.gain, trim_glitches=not args.keep_glitches, command=args.command_source, overwrite=args.overwrite)
    else:
        res = import_emps(args.file, args.out, overwrite=args.overwrite)
    if args.rrd:
        from ..recording import load_recording
        from ..rerun_log import log_recording_rrd

        log_recording_rrd(args.rrd, load_recording(args.out), name=f"import {args.kind}", notes=[f"warning: {w}" for w in res.warnings])
    for w in res.warnings:
        print(f"import {args.kind}: warning: {w}", file=sys.stderr)
    # the machine-readable result is the recording's meta.json (glitches, trimmed, transmission)
    print(res.summary())
    return 0

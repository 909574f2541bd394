"""``jawgauge repeatability TRAJ.csv --out DIR``: ISO 9283 pose repeatability (and accuracy) from a marker trajectory."""

from __future__ import annotations

from pathlib import Path

from ..io import InputError, ParameterError

_EPILOG = """\
TRAJ.csv is a track-markers output. The stops (the robot at rest for at least
--min-dwell-s) are found, grouped by target (the nearest of --targets, or by
clustering) and per target RP = l + 3 S_l about the barycentre (ISO 9283),
and AP = |barycentre - commanded| with --targets. --targets is a CSV
id,x_m,y_m,z_m in the trajectory's frame. Writes DIR/repeatability.json,
repeatability.csv (per target), dwells.csv (per stop) and repeatability.png.
"""


def register(sub):
    p = sub.add_parser(
        "repeatability",
        help="ISO 9283 repeatability RP = l + 3 S_l (and accuracy AP) per target from a marker trajectory",
        description="Pose repeatability and accuracy from the stops of a tracked marker.",
        epilog=_EPILOG,
    )
    p.add_argument("trajectory", metavar="TRAJ.csv", help="a track-markers CSV")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created if needed)")
    p.add_argument("--targets", metavar="FILE", help="commanded targets, CSV id,x_m,y_m,z_m (gives AP)")
    p.add_argument("--marker", type=int, metavar="ID", help="the marker to use when the file holds several")
    p.add_argument("--min-dwell-s", type=float, default=0.5, help="shortest stop, seconds (default 0.5)")
    p.add_argument("--speed-m-per-s", type=float, help="slowest motion that is not a stop (default: 5 x the speed noise of the tracking)")
    p.add_argument("--group-radius-m", type=float, help="stops closer than this belong to one target (default: the largest gap between them)")
    p.add_argument("--rrd", metavar="FILE", help="also write a Rerun recording of the path, the stops and the targets")
    p.set_defaults(func=run)


def run(args) -> int:
    from jawgauge.pipeline.repeatability import run_repeatability

    for name, value in (("--speed-m-per-s", args.speed_m_per_s), ("--group-radius-m", args.group_radius_m)):
        if value is not None and not value > 0:
            raise InputError(None, f"{name} {value} is not positive", f"give {name} in SI units, or leave it out")
    rrd = Path(args.rrd) if args.rrd else None
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(out, "--out is a file, not a folder", "give a folder for the results (it is created if needed)")
    try:
        result = run_repeatability(args.trajectory, out, marker_id=args.marker, targets_path=args.targets, min_dwell_s=args.min_dwell_s,
                                   speed_m_per_s=args.speed_m_per_s, group_radius_m=args.group_radius_m, rrd=rrd)
    except ParameterError as exc:
        if exc.parameter != "fps":
            raise  # one of this command's own options: cli.main says its flag
        raise exc.as_input_error("track-markers --fps") from None  # the frame rate is the tracking's option
    print(f"repeatability: {Path(args.trajectory).name}: {result.summary()} -> {out / 'repeatability.json'}")
    for note in result.notes:
        print(f"repeatability: {note}")
    return 0

"""``jawgauge teleop MASTER.csv --out DIR``: seed 001's master–slave loop on a master trajectory, measured by the slave's marker."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from ..io import InputError
from . import parse_band_hz

_EPILOG = """\
MASTER.csv: t_s (uniform at --rate-hz), x_m, y_m, z_m (the master's position in its
own base frame, metres) and optionally clutch (1 held, 0 let go; default 1). With
--simulate SEED instead of MASTER.csv a simulated operator does the seed's
ring-grasping task (reach, grasp, lift, re-index, carry, release, return) with
8-12 Hz tremor, pushed back by the safety zone; its master trajectory is written
as DIR/master.csv (a valid MASTER.csv). The zone's force acts on the master; the
slave is also held within --zone-depth-mm outside it (by default, with --simulate,
the static depth of the task's push). --zones FILE: {"format": "jawgauge-zones/1",
"zones": [{"kind": "sphere", "centre_m": [x, y, z], "radius_m": r}, {"kind": "line",
"a_m": [...], "b_m": [...], "tolerance_m": t}]}, slave base frame, metres, each zone
optionally with its own "depth_limit_m". DIR gets slave.csv, markers.csv (the
track-markers output), camera.json, frames/, teleop.json, teleop.png and
teleop.rrd. See docs/teleop.md.
"""


def register(sub):
    p = sub.add_parser("teleop", help="seed 001's master-slave loop (incremental mapping, clutch, tremor filter, safety zones, 3-D IK), measured by a tracked marker",
                       description="Run a master trajectory through the master-slave loop and measure the slave by its rendered, tracked marker.",
                       epilog=_EPILOG)
    p.add_argument("master", nargs="?", metavar="MASTER.csv", help="the master trajectory (omit with --simulate)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (must not exist unless --force)")
    p.add_argument("--simulate", type=int, metavar="SEED", help="a simulated reach-and-grasp operator instead of MASTER.csv")
    p.add_argument("--scale", type=float, default=1.0, help="motion scale, slave mm per master mm (default 1)")
    p.add_argument("--rotation-deg", type=float, default=90.0, help="master base -> slave base turn about z, degrees (default 90)")
    p.add_argument("--filter", choices=("wflc", "seed", "butterworth", "none"), default="wflc",
                   help="tremor filter on the increments (default wflc: adaptive, no delay; seed: the seed's 2nd-order band-stop)")
    p.add_argument("--order", type=int, default=4, help="--filter butterworth: prototype order (default 4)")
    p.add_argument("--band-hz", default="7,13", metavar="LOW,HIGH", help="--filter butterworth: -3 dB edges (default 7,13)")
    p.add_argument("--zone-radius-mm", type=float, default=None, help="the spherical safety zone about the slave's home tip, mm (0: none; default 24; not with --zones)")
    p.add_argument("--zones", metavar="FILE", help="the safety zones from a jawgauge-zones/1 JSON file (spheres and lines in the slave's base frame, m; docs/teleop.md)")
    p.add_argument("--zone-depth-mm", default=None, metavar="D|static|none",
                   help="hold the slave within D mm outside each zone that states no depth limit of its own (static: the static depth of the "
                        "simulated task's push, stated before the run; default: static with --simulate, none with MASTER.csv)")
    p.add_argument("--stiffness", type=float, default=300.0, help="zone stiffness K at the master, N/m (default 300)")
    p.add_argument("--damping", type=float, default=None,
                   help="zone damping C at the master, N s/m (default: critical for the assumed hand, 2*sqrt(m*(k_h+K)) - b; 27.6 at K 300)")
    p.add_argument("--rate-hz", type=float, default=100.0, help="the master's sample rate (default 100, the seed's)")
    p.add_argument("--camera-fps", type=float, default=50.0, help="frames of the slave's marker per second (a divisor of --rate-hz; default 50)")
    p.add_argument("--no-rrd", action="store_true", help="do not write teleop.rrd")
    p.add_argument("--force", action="store_true", help="replace DIR if it exists")
    p.set_defaults(func=run)


def _zone_depth(text, *, simulated: bool):
    """--zone-depth-mm: a depth in mm (float), "static" or None (no limit)."""
    if text is None:
        return "static" if simulated else None
    if text in ("static", "none"):  # static with a MASTER.csv is refused by the step (a recording has no intent)
        return None if text == "none" else "static"
    try:
        depth = float(text)
    except ValueError:
        depth = float("nan")
    if not depth >= 0:
        raise InputError(None, f"--zone-depth-mm {text!r} is not a depth", "give a number of mm >= 0, static or none")
    return depth


def run(args) -> int:
    from jawgauge.control.teleop import TeleopConfig, default_zone, rotation_about_z
    from jawgauge.pipeline.teleop import read_zones, run_teleop_step

    if (args.master is None) == (args.simulate is None):
        raise InputError(None, "give MASTER.csv or --simulate SEED (exactly one)", "e.g. jawgauge teleop master.csv --out run, or jawgauge teleop --simulate 0 --out run")
    band = parse_band_hz(args.band_hz, "7,13")
    if not args.scale > 0:
        raise InputError(None, f"--scale {args.scale:g} is not positive", "give the slave's motion per master motion, e.g. --scale 0.5")
    if args.master is not None and not Path(args.master).is_file():
        raise InputError(args.master, "the master trajectory does not exist", "give the MASTER.csv file (t_s, x_m, y_m, z_m[, clutch])")
    try:
        cfg = TeleopConfig(rate_hz=args.rate_hz, motion_scale=args.scale, rotation=rotation_about_z(args.rotation_deg), tremor_filter=args.filter,
                           filter_order=args.order, filter_band_hz=band, zone_stiffness_n_per_m=args.stiffness, zone_damping_n_s_per_m=args.damping)
    except ValueError as exc:
        raise InputError(None, str(exc), "check --rate-hz (above twice the tremor band), --stiffness and --damping (>= 0)") from None
    if args.zones is not None:
        if args.zone_radius_mm is not None:
            raise InputError(args.zones, "--zones and --zone-radius-mm both give the zones", "give one of them")
        zones = read_zones(args.zones)
    else:
        radius = 24.0 if args.zone_radius_mm is None else args.zone_radius_mm
        zones = (default_zone(cfg, radius_mm=radius),) if radius > 0 else ()
    depth = _zone_depth(args.zone_depth_mm, simulated=args.simulate is not None)
    if isinstance(depth, float):
        zones = tuple(z if z.depth_limit_m is not None else replace(z, depth_limit_m=depth * 1e-3) for z in zones)
    cfg = replace(cfg, zones=zones)
    report = run_teleop_step(Path(args.master) if args.master else None, Path(args.out), cfg, simulate_seed=args.simulate, camera_fps=args.camera_fps,
                             rrd=not args.no_rrd, overwrite=args.force, hold_at_static_depth=depth == "static")
    print(f"teleop: {report.summary()} -> {args.out}")
    return 0

"""``jawgauge measure INPUT``: the jaw edge's angle in every frame, to a CSV."""

from __future__ import annotations

from pathlib import Path

from ..io import InputError, check_outside_input

_EPILOG = """\
INPUT is a recording folder (timestamps from frames.csv), a video file (mp4, avi,
mkv) or a folder of images, read in natural order (2_degree.jpg before 10_degree.jpg;
--order name for plain text order; names ending in a frame number, 000123.png, give
that frame number). The CSV has the columns frame, time_s, angle_deg, theta_deg,
sigma_deg, ok (and taper_deg with --edge axis; source, the image's file name, for an
image folder); a frame without a trustworthy edge has ok = 0 and empty angle cells,
and so has an image that cannot be decoded (the summary counts them; --strict stops).
With no options the jaw is the straight edge that turns over the sequence:
static edges in view (a table, the instrument's body) are left out. angle_deg is the edge's
orientation in the image (or in the joint plane with --camera), counter-clockwise
positive, in (-90, 90]; theta_deg is relative to the zero frame.
"""


def register(sub):
    p = sub.add_parser(
        "measure",
        help="measure the jaw edge angle in every frame (sub-pixel edges, robust line fit)",
        description="Measure the jaw edge's angle in every frame of a recording, video or image folder.",
        epilog=_EPILOG,
    )
    p.add_argument("input", help="recording folder, video file, or folder of images")
    add_measure_options(p)
    p.add_argument("--out", help="output CSV (default ./<input-name>_angles.csv; the input is never modified)")
    p.add_argument("--order", choices=("natural", "name"), default="natural",
                   help="how an image folder is read: natural (default: 2_degree.jpg before 10_degree.jpg) or name (plain text order)")
    p.add_argument("--rrd", metavar="FILE", help="also write a Rerun recording with the frames, edge points and line")
    p.add_argument("--joints", metavar="joints.json", help="an arm (seed 001): measure every link and joint angle of each frame (jawgauge-joints/1); "
                                                          "the CSV then has frame, time_s, joint<k>_deg, joint<k>_sigma_deg, ok, link<k>_deg")
    p.add_argument("--poses", metavar="POSES.csv", help="with --joints on an arm recording: also write the poses table (measured joints, motors.csv at rest)")
    p.add_argument("--strict", action="store_true", help="stop at the first image that cannot be decoded (default: its row has ok = 0 and the summary counts it)")
    p.add_argument("--joints-method", choices=("ours", "avm"), default="ours", help="with --joints: our sub-pixel fit (default) or seed 001's AVM baseline")
    p.set_defaults(func=run)


def add_measure_options(p) -> None:
    """The options of how to measure the jaw, shared with ``jawgauge batch measure`` (read back by :func:`measure_config`)."""
    p.add_argument("--roi", metavar="X,Y,W,H", help="only look inside this box (pixels)")
    p.add_argument("--edge", choices=("auto", "lower", "upper", "axis"), default="auto",
                   help="which edge: auto = the straight edge that turns over the sequence (on one image the most salient); "
                        "lower/upper = of the jaw's two sides the lower/higher on screen in the first frame; "
                        "axis = both sides, their bisector as angle_deg and the angle between them as taper_deg")
    p.add_argument("--pivot", metavar="X,Y", help="the jaw's hinge in the image (pixels), a hint: the jaw's sides keep their distances from it")
    p.add_argument("--fps", type=float, help="frame rate for time_s where the input has no timestamps (image folders; videos default to their own rate)")
    p.add_argument("--camera", metavar="camera.json", help="camera model (jawgauge-camera/1): undistort and measure in the joint plane")
    p.add_argument("--zero-frame", type=int, help="frame number whose angle is theta = 0 (default: the first ok frame)")
    p.add_argument("--sigma-px", type=float, help="derivative filter in pixels (default: chosen from the image noise)")
    p.add_argument("--min-length-px", type=float, default=40.0, help="shortest edge accepted (pixels, default 40)")


def default_out(input_path: Path) -> Path:
    """``./<input-name>_angles.csv`` in the working folder: never inside the input."""
    name = input_path.resolve().name or "input"
    stem = input_path.stem if input_path.is_file() else name
    return Path.cwd() / f"{stem}_angles.csv"


def _parsed(text, parse, flag: str, fix: str):
    """``parse(text)``, or None without ``text``; a bad value is an :class:`InputError` naming the option."""
    if not text:
        return None
    try:
        return parse(text)
    except ValueError as exc:
        raise InputError(None, f"{flag} {text!r}: {exc}", fix) from None


def measure_config(args, *, keep_overlays: bool = False):
    """The :class:`~jawgauge.vision.measure.MeasureConfig` of the options :func:`add_measure_options` added, checked."""
    from jawgauge.vision.measure import MeasureConfig, parse_point, parse_roi

    roi = _parsed(args.roi, parse_roi, "--roi", "give --roi X,Y,W,H in pixels, e.g. --roi 100,50,400,300")
    pivot = _parsed(args.pivot, parse_point, "--pivot", "give the jaw's hinge as --pivot X,Y in pixels, e.g. --pivot 212,240")
    camera = None
    if args.camera:
        from jawgauge.vision.camera import CameraModel

        camera = CameraModel.from_json(args.camera)
    if args.sigma_px is not None and not args.sigma_px > 0.3:
        raise InputError(None, f"--sigma-px {args.sigma_px} is too small", "give a filter of more than 0.3 px, or leave it out")
    return MeasureConfig(
        roi_px=roi, edge=args.edge, pivot_px=pivot, camera=camera, zero_frame=args.zero_frame,
        sigma_px=args.sigma_px, min_edge_length_px=args.min_length_px, keep_overlays=keep_overlays,
    )


def run(args) -> int:
    if args.joints:
        return _run_joints(args)
    if args.poses:
        raise InputError(None, "--poses needs --joints", "pass --joints joints.json to measure an arm")
    from jawgauge.pipeline.measure import measure_input

    src_path = Path(args.input)
    out = Path(args.out) if args.out else default_out(src_path)
    check_outside_input(src_path, out)
    rrd = Path(args.rrd) if args.rrd else None
    config = measure_config(args, keep_overlays=rrd is not None)
    result = measure_input(src_path, config, fps=args.fps, order=args.order, out=out, rrd=rrd, strict=args.strict)
    print(f"measure: {src_path.name}: {result.summary()} -> {out}")
    if result.note:
        print(f"measure: {result.note}")
    return 0


def _run_joints(args) -> int:
    from jawgauge.pipeline.measure import measure_joints

    src = Path(args.input)
    out = Path(args.out) if args.out else Path.cwd() / f"{src.resolve().name or 'input'}_joints.csv"
    check_outside_input(src, out, *([args.poses] if args.poses else []), option="--out/--poses")
    done = measure_joints(src, args.joints, out, poses=args.poses, rrd=args.rrd, method=args.joints_method)
    extra = f"; poses table ({len(done.poses)} poses) -> {done.poses_path}" if done.poses_path else ""
    print(f"measure: {src.name}: {done.result.summary()} ({args.joints_method}) -> {out}{extra}")
    return 0

"""``jawgauge track-markers INPUT``: ArUco markers' poses in every frame, to a trajectory CSV."""

from __future__ import annotations

from pathlib import Path

from ..io import InputError, check_outside_input

_EPILOG = """\
INPUT is a recording folder, a video file or a folder of images (as for measure).
One row per marker per frame: frame, time_s, marker_id, x_m, y_m, z_m (the
marker centre), rx_rad, ry_rad, rz_rad (its rotation, a Rodrigues vector),
reproj_px, ok, flip_ratio (the odds of the other of the two poses that fit a
square: 0 = ruled out, 1 = as likely). Poses are marker -> camera in OpenCV's
camera axes (x right, y down, z forward), or in the joint plane's frame with
--frame plane. A frame without the marker, whose pose does not reproject
within --max-reproj-px, or whose flip is undecided (flip_ratio above
--max-flip-ratio) has ok = 0 and empty pose cells. Continuity in time is used
only between frames that are a sequence (small motion against the two poses'
difference), so a folder of unrelated photos is fine.
"""


def register(sub):
    p = sub.add_parser(
        "track-markers",
        help="ArUco markers' poses in every frame (sub-pixel corners, IPPE with the flip resolved) to a trajectory CSV",
        description="Track ArUco markers through a recording, video or image folder.",
        epilog=_EPILOG,
    )
    p.add_argument("input", help="recording folder, video file, or folder of images")
    p.add_argument("--camera", required=True, metavar="camera.json", help="camera model (jawgauge-camera/1) calibrated at the frames' resolution")
    p.add_argument("--dict", required=True, dest="dictionary", metavar="NAME", help="ArUco dictionary of the printed markers, e.g. DICT_4X4_50")
    p.add_argument("--size-m", required=True, type=float, help="side of the marker's black square, metres")
    p.add_argument("--out", help="output CSV (default ./<input-name>_markers.csv; the input is never modified)")
    p.add_argument("--ids", metavar="ID,ID", help="track only these marker ids")
    p.add_argument("--frame", choices=("camera", "plane"), default="camera", help="poses in the camera's frame, or in the joint plane's (camera.json 'plane')")
    p.add_argument("--corners", choices=("edges", "subpix", "contour", "apriltag", "none"), default="edges",
                   help="corner refinement: edges = lines fitted to the marker's sub-pixel edges (default); the others are OpenCV's")
    p.add_argument("--max-reproj-px", type=float, default=1.0, help="largest RMS reprojection error of a trusted pose (default 1 px)")
    p.add_argument("--no-continuity", action="store_true", help="decide every frame's flip on its own evidence, even where the frames are a sequence")
    p.add_argument("--max-flip-ratio", type=float, default=0.05,
                   help="largest odds of the other IPPE pose for a trusted pose (default 0.05); above it the flip is undecided: ok = 0")
    p.add_argument("--no-edge-shift", action="store_true",
                   help="keep the marker's sides where their edges are found (default: remove the edges' common shift towards the dark side)")
    p.add_argument("--fps", type=float, help="frame rate for time_s where the input has no timestamps (image folders)")
    p.add_argument("--rrd", metavar="FILE", help="also write a Rerun recording: frames with marker outlines, 3-D poses and paths")
    p.set_defaults(func=run)


def _ids(text):
    try:
        ids = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise InputError(None, f"--ids {text!r} is not a list of whole numbers", "give marker ids as --ids 3,7") from None
    if not ids or min(ids) < 0:
        raise InputError(None, f"--ids {text!r} holds no non-negative id", "give marker ids as --ids 3,7")
    return ids


def run(args) -> int:
    from jawgauge.pipeline.track_markers import track_input
    from jawgauge.vision.camera import CameraModel
    from jawgauge.vision.markers import MarkerConfig, aruco_dictionary

    src = Path(args.input)
    aruco_dictionary(args.dictionary)  # an unknown name stops here, before any frame is read
    camera = CameraModel.from_json(args.camera)
    if not (args.max_reproj_px > 0):
        raise InputError(None, f"--max-reproj-px {args.max_reproj_px} is not positive", "give the largest trusted reprojection error in pixels, e.g. 1")
    if not (0 < args.max_flip_ratio <= 1):
        raise InputError(None, f"--max-flip-ratio {args.max_flip_ratio} is not in (0, 1]", "give the largest trusted odds of the other pose, e.g. 0.05")
    config = MarkerConfig(dictionary=args.dictionary.upper(), size_m=args.size_m, ids=_ids(args.ids) if args.ids else None,
                          corners=args.corners, max_reproj_px=args.max_reproj_px, resolve_flips=not args.no_continuity,
                          max_flip_ratio=args.max_flip_ratio, edge_shift=not args.no_edge_shift)
    out = Path(args.out) if args.out else Path.cwd() / f"{(src.stem if src.is_file() else src.resolve().name) or 'input'}_markers.csv"
    check_outside_input(src, out)
    rrd = Path(args.rrd) if args.rrd else None
    track = track_input(src, camera, config, fps=args.fps, frame_ref=args.frame, out=out, rrd=rrd)
    print(f"track-markers: {src.name}: {track.summary()} -> {out}")
    return 0

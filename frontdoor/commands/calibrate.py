"""``jawgauge calibrate IMAGE... --board SPEC --out camera.json``: camera intrinsics and the joint plane.

Writes camera.json (format ``jawgauge-camera/1``, OpenCV conventions) with the
per-view reprojection errors; views without a board are named and skipped.
With ``--plane-image`` it also stores the joint plane's pose from one image of
a flat target laid in the jaw's plane. ``--camera`` reuses the intrinsics of an
existing camera.json, so the plane can be added without recalibrating.
"""

from __future__ import annotations

import sys

from ..io import InputError, ParameterError, read_json, write_json


def register(sub):
    p = sub.add_parser(
        "calibrate",
        help="camera intrinsics from chessboard/ChArUco images, and the joint plane's pose → camera.json",
        description=(
            "Calibrate a camera from images of a board (OpenCV's model) and optionally the joint plane's pose. "
            "A chessboard counts inner corners (chessboard:9x6:0.025); a ChArUco board counts squares "
            "(charuco:5x7:0.04:0.02:DICT_6X6_250)."
        ),
    )
    p.add_argument("images", nargs="*", help="board images, or folders of them")
    p.add_argument("--board", required=True, help="chessboard:COLSxROWS:SQUARE_M or charuco:COLSxROWS:SQUARE_M:MARKER_M:DICT")
    p.add_argument("--out", required=True, help="camera.json to write")
    p.add_argument("--camera", help="existing camera.json whose intrinsics to keep (then no IMAGE is needed)")
    p.add_argument("--plane-image", help="image of a flat target laid in the jaw's plane of rotation")
    p.add_argument("--plane-board", help="board spec of the plane target (default: --board)")
    p.add_argument("--plane-offset-m", type=float, default=0.0, help="target thickness: the joint plane lies this far behind the target's surface (m)")
    p.add_argument("--fix-aspect-ratio", action="store_const", const=1.0, default=None, help="square pixels: hold fx = fy, as OpenCV's sample -a 1")
    p.add_argument("--zero-tangent", action="store_true", help="assume no tangential distortion (p1 = p2 = 0)")
    p.add_argument("--fix-k3", action="store_true", help="hold k3 at 0 (few or central views)")
    p.add_argument("--fix-principal-point", action="store_true", help="hold the principal point at the image centre")
    p.add_argument("--subpix-window", type=int, default=11, metavar="PX", help="cornerSubPix half-window (OpenCV's sample: 11); 0 keeps it within half the corner spacing (more accurate on small squares)")
    p.set_defaults(func=run)


def run(args) -> int:
    # OpenCV is imported here, when used: `jawgauge --help` stays quick (issue #24)
    from ..calibration.intrinsics import calibrate_images, camera_json, parse_board
    from ..calibration.plane import estimate_plane_pose
    from ..vision.camera import CameraModel

    board = parse_board(args.board)
    if args.camera and args.images:
        raise InputError(args.camera, "both --camera and calibration images were given", "pass images to calibrate, or --camera to reuse intrinsics, not both")
    if args.camera:
        if not args.plane_image:
            raise InputError(args.camera, "--camera without --plane-image has nothing to do", "add --plane-image IMAGE of the target in the joint plane")
        cam = CameraModel.from_json(args.camera)
        content = {k: v for k, v in read_json(args.camera).items() if k != "plane"}
        K, dist = cam.K, cam.dist
        head = f"intrinsics from {args.camera}"
    else:
        if not args.images:
            raise InputError(None, "no calibration images were given", "pass image files or a folder of board images (or --camera camera.json with --plane-image)")
        result = calibrate_images(
            args.images,
            board,
            aspect_ratio=args.fix_aspect_ratio,
            zero_tangent_dist=args.zero_tangent,
            fix_k3=args.fix_k3,
            fix_principal_point=args.fix_principal_point,
            subpix_window_px=None if args.subpix_window == 0 else args.subpix_window,
        )
        for name, reason in result.skipped:
            print(f"calibrate: skipped {name}: {reason}", file=sys.stderr)
        worst = max(result.views, key=lambda v: v.rms_px)
        content = camera_json(result)
        K, dist = result.K, result.dist
        head = (
            f"{result.n_images} of {result.n_images + len(result.skipped)} images, rms {result.rms_px:.3f} px "
            f"(worst {worst.rms_px:.3f} px), fx {K[0, 0]:.2f} fy {K[1, 1]:.2f} cx {K[0, 2]:.2f} cy {K[1, 2]:.2f}"
        )
    plane_txt = ""
    if args.plane_image:
        try:
            pboard = parse_board(args.plane_board) if args.plane_board else board
            pose = estimate_plane_pose(args.plane_image, pboard, K, dist, offset_m=args.plane_offset_m)
        except ParameterError as exc:  # the plane's board is --plane-board's (its default is --board's)
            raise exc.as_input_error("--plane-board") from None
        content["plane"] = pose.to_json()
        plane_txt = f", plane tilt {pose.tilt_deg:.2f} deg at {pose.distance_m:.4f} m (rms {pose.rms_px:.3f} px)"
    # the written file must load as the shared camera model
    CameraModel.from_dict(content, path=args.out)
    write_json(args.out, content)
    print(f"calibrate: {head}{plane_txt} -> {args.out}")
    return 0

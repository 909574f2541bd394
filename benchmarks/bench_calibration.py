"""Jaw-angle error without and with camera calibration, on the synthetic camera.

A synthetic camera with lens distortion looks obliquely at the joint plane.
Everything the calibration sees is rendered through that true camera:

1. ``--views`` chessboard views in random poses (``calibration.intrinsics.render_chessboard``,
   with sensor noise) → ``calibrate_images`` → K̂, dist̂;
2. one chessboard laid in the joint plane → ``estimate_plane_pose`` → the plane's pose;
3. jaw frames at known angles θ (``vision.render``, default noise and blur)
   measured by ``vision.measure`` four ways, side by side:

   * ``uncalibrated``: the image angle of the edge (no camera model; the baseline),
   * ``undistort only``: K̂, dist̂ but no plane (the plane taken fronto-parallel),
   * ``calibrated``: K̂, dist̂ and the estimated plane (what `calibrate` gives a user),
   * ``true model``: the renderer's own camera (the floor set by edge noise).

The angle error is that of θ relative to the first frame (``theta_deg`` of
`measure`, the zero reference), against the true relative angle.

    python benchmarks/bench_calibration.py [--quick] [--tilt-deg 35] [--seed 0]
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from jawgauge.calibration.intrinsics import calibrate_images, parse_board, pixel_rays, render_chessboard
from jawgauge.calibration.plane import estimate_plane_pose
from jawgauge.vision.camera import CameraModel, plane_pose
from jawgauge.vision.measure import MeasureConfig, measure_image
from jawgauge.vision.render import RenderConfig, render_frame

IMAGE_SIZE = (640, 480)
TRUE_K = np.array([[820.0, 0.0, 326.5], [0.0, 818.0, 236.0], [0.0, 0.0, 1.0]])
TRUE_DIST = np.array([-0.28, 0.12, 0.0006, -0.0004, 0.0])
BOARD = "chessboard:9x6:0.0015"  # a 1.5 mm board: the jaw is 10 mm long, ~4 cm from the lens


def true_camera(tilt_x_deg: float, tilt_y_deg: float) -> CameraModel:
    cam = CameraModel(IMAGE_SIZE, TRUE_K, TRUE_DIST)
    # pivot left of centre so that the 10 mm jaw spans the image; 4.5 cm away
    rvec, tvec = plane_pose(cam, (200.0, 250.0), 0.045, tilt_x_deg=tilt_x_deg, tilt_y_deg=tilt_y_deg)
    return cam.with_plane(rvec, tvec)


def calibration_views(n: int, rng: np.random.Generator, supersample: int):
    board = parse_board(BOARD)
    rays = pixel_rays(TRUE_K, TRUE_DIST, IMAGE_SIZE, supersample=supersample)
    centre = np.array([(board.cols - 1) / 2, (board.rows - 1) / 2, 0.0]) * board.square_m
    views = []
    for _ in range(n):
        rv = np.array([rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(-0.5, 0.5)])
        R = cv2.Rodrigues(rv)[0]
        t = np.array([rng.uniform(-0.004, 0.004), rng.uniform(-0.003, 0.003), rng.uniform(0.035, 0.05)]) - R @ centre
        img = render_chessboard(board, TRUE_K, TRUE_DIST, rv, t, IMAGE_SIZE, supersample=supersample, rays=rays)
        views.append(np.clip(img + rng.normal(0, 2.0, img.shape), 0, 255).astype(np.uint8))
    return views


def plane_target_view(cam: CameraModel, rng: np.random.Generator, supersample: int):
    """The chessboard laid in the joint plane, covering the jaw's sweep (board x = plane x)."""
    board = parse_board(BOARD)
    Rp = cam.plane_rotation
    tp = np.asarray(cam.plane_tvec)
    F = np.diag([1.0, -1.0, -1.0])  # board frame → plane frame (y and z flipped)
    p0 = np.array([0.001, 0.0035, 0.0])  # the board's first inner corner in the plane (m)
    Rb = Rp @ F
    tb = Rp @ p0 + tp
    img = render_chessboard(board, TRUE_K, TRUE_DIST, cv2.Rodrigues(Rb)[0].ravel(), tb, IMAGE_SIZE, supersample=supersample)
    return np.clip(img + rng.normal(0, 2.0, img.shape), 0, 255).astype(np.uint8)


def angle_errors(frames, truth_deg, camera) -> tuple[float, float, int]:
    cfg = MeasureConfig(camera=camera, edge="lower")
    angles = []
    for img in frames:
        m = measure_image(img, cfg)
        angles.append(m.angle_deg if m.ok else np.nan)
    a = np.asarray(angles)
    ok = np.isfinite(a)
    rel = a - a[0]
    rel = (rel + 90.0) % 180.0 - 90.0
    err = rel - (truth_deg - truth_deg[0])
    err = err[ok]
    return float(np.sqrt(np.mean(err**2))), float(np.max(np.abs(err))), int(ok.sum())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer views, angles and tilts")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--views", type=int, default=None)
    ap.add_argument("--tilt-deg", type=float, nargs="*", default=None, help="plane tilts about the plane x axis to run (tilt about y is half of it)")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    n_views = args.views or (6 if args.quick else 14)
    ss = 2 if args.quick else 3
    tilts = args.tilt_deg if args.tilt_deg is not None else ([35.0] if args.quick else [0.0, 20.0, 35.0, 50.0])
    truth = np.linspace(-30.0, 30.0, 7 if args.quick else 25)

    t0 = time.perf_counter()
    views = calibration_views(n_views, rng, ss)
    t_render = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = calibrate_images(views, BOARD, show_progress=False)
    t_cal = time.perf_counter() - t0
    K = res.K
    print(f"calibration: {res.n_images} of {n_views} rendered views (skipped {len(res.skipped)}), rms {res.rms_px:.3f} px, "
          f"render {t_render:.1f} s, calibrate {t_cal:.2f} s")
    print(f"{'':14s}{'fx':>10s}{'fy':>10s}{'cx':>10s}{'cy':>10s}{'k1':>10s}{'k2':>10s}")
    print(f"{'true':14s}{TRUE_K[0,0]:10.2f}{TRUE_K[1,1]:10.2f}{TRUE_K[0,2]:10.2f}{TRUE_K[1,2]:10.2f}{TRUE_DIST[0]:10.4f}{TRUE_DIST[1]:10.4f}")
    print(f"{'estimated':14s}{K[0,0]:10.2f}{K[1,1]:10.2f}{K[0,2]:10.2f}{K[1,2]:10.2f}{res.dist[0]:10.4f}{res.dist[1]:10.4f}")
    print()
    header = f"{'tilt':>6s} {'plane tilt est/true':>20s} {'method':>16s} {'rms err deg':>12s} {'max err deg':>12s} {'ok':>4s}"
    print(header)
    print("-" * len(header))
    for tilt in tilts:
        cam_true = true_camera(tilt, tilt / 2)
        plane_img = plane_target_view(cam_true, rng, ss)
        pose = estimate_plane_pose(plane_img, BOARD, K, res.dist)
        true_tilt = float(np.degrees(np.arccos(abs(cam_true.plane_rotation[2, 2]))))
        cam_cal = CameraModel(IMAGE_SIZE, K, res.dist, pose.rvec, pose.tvec)
        cam_undist = CameraModel(IMAGE_SIZE, K, res.dist)
        rcfg = RenderConfig(camera=cam_true)
        frames = [render_frame(float(a), rcfg, rng=rng) for a in truth]
        rows = [
            ("uncalibrated", None),
            ("undistort only", cam_undist),
            ("calibrated", cam_cal),
            ("true model", cam_true),
        ]
        for i, (name, cam) in enumerate(rows):
            rms, mx, n_ok = angle_errors(frames, truth, cam)
            lead = f"{tilt:6.1f} {pose.tilt_deg:9.2f}/{true_tilt:<10.2f}" if i == 0 else f"{'':6s} {'':20s}"
            print(f"{lead} {name:>16s} {rms:12.4f} {mx:12.4f} {n_ok:>4d}")
    print()
    print(f"jaw angles {truth[0]:.0f}..{truth[-1]:.0f} deg in {len(truth)} steps; error of theta relative to the first frame")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

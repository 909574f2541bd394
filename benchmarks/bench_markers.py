"""Marker pose figures: position and orientation error against distance, blur, tilt, noise and JPEG; the flip rate
with and without continuity; and real photographs.

Data (jawgauge.validation.markers, written apart from vision.markers): OpenCV's
own DICT_4X4_50 marker, 40 mm, rendered at a known pose by tracing every
sub-pixel sample onto its plane (4x4 per pixel), then Gaussian blur, Gaussian
noise, 8-bit rounding and optionally JPEG. Camera: 640x480, f = 800 px, no
distortion ("ideal") or OpenCV's sample camera with its published distortion
("lens"). Poses: random tilts up to the row's, random spin, random position
in the field of view at the row's distance.

Methods side by side, same images, same IPPE_SQUARE pose:
  edges      ours: the detector's corners refined from the four sides' sub-pixel edge lines
  subpix     OpenCV CORNER_REFINE_SUBPIX (cornerSubPix), the issue's "sub-pixel corner refinement"
  contour    OpenCV CORNER_REFINE_CONTOUR
  apriltag   OpenCV CORNER_REFINE_APRILTAG
  none       OpenCV CORNER_REFINE_NONE
The reference: the Cramér–Rao bound of the corners (validation.markers.edge_corner_sigma_px)
carried to the pose through the Fisher information of the 8 corner coordinates (pose_sigma):
"crb" columns are the RMS of those 1-sigma over the poses.

Flip: a marker turning from -30 deg through head-on to +30 deg (31 frames, 5 noise seeds); a
flip is a frame where the chosen pose is the wrong one of two that differ by more than 5 deg.

Real data (../shared/data/opencv-chessboard-left, skipped if absent): (a) IPPE_SQUARE on the
4 detected corners of a 125 mm square of the board against solvePnP on all 54 corners; (b) a
100 mm marker printed on the board plane, rendered through the real lens into each photograph
(blur 0.7 px, noise 2 DN, JPEG 90), against the pose from the 54 corners.

Usage::

    python benchmarks/bench_markers.py [--quick]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from jawgauge.validation.chessboard import chessboard_folder
from jawgauge.validation.markers import (
    MarkerScene,
    board_square,
    chessboard_cases,
    degrade,
    edge_corner_sigma_px,
    facing_rvec,
    marker_on_photo,
    pose_sigma,
    render_marker,
    render_sequence,
)
from jawgauge.vision.camera import CameraModel
from jawgauge.vision.markers import (CORNER_METHODS, MarkerConfig, NoMarkerError, choose_poses, estimate_corner_sigma_px, pose_candidates,
                                     rotation_angles_deg, track_markers)

ROOT = Path(__file__).resolve().parents[1]
IDEAL = CameraModel.ideal((640, 480), 800.0)
LENS = CameraModel((640, 480), np.array([[535.916, 0, 342.283], [0, 535.916, 235.571], [0, 0, 1]]),
                   np.array([-0.26637, -0.03859, 0.001783, -0.000281, 0.23839]))
SIZE_M = 0.04


def _poses(rng, n, distance_m, tilt_deg, cam):
    f = cam.K[0, 0]
    out = []
    for _ in range(n):
        tilt = rng.uniform(-tilt_deg, tilt_deg, 2) if tilt_deg > 0 else np.zeros(2)
        rv = facing_rvec(*tilt, spin_deg=rng.uniform(-180, 180))
        half_w = 0.35 * 640 / f * distance_m
        tv = np.array([rng.uniform(-half_w, half_w), rng.uniform(-0.7 * half_w, 0.7 * half_w), distance_m])
        out.append((rv, tv))
    return out


def condition_row(name, cam, *, distance_m, tilt_deg, blur_px, noise_dn, jpeg, n, seed):
    """Median errors of every corner method on the same n images, and the bound."""
    rng = np.random.default_rng(seed)
    scene = MarkerScene(size_m=SIZE_M)
    poses = _poses(rng, n, distance_m, tilt_deg, cam)
    images = [degrade(render_marker(scene, cam.K, cam.dist, rv, tv, cam.image_size), blur_px=blur_px, noise_dn=noise_dn,
                      jpeg_quality=jpeg, rng=rng) for rv, tv in poses]
    row = {"name": name}
    for method in CORNER_METHODS:
        pos, rot = [], []
        for (rv, tv), img in zip(poses, images):
            try:
                tr = track_markers([(0, 0.0, img)], cam, MarkerConfig(size_m=SIZE_M, corners=method, max_reproj_px=5.0), show_progress=False)
            except NoMarkerError:
                continue  # not detected: counted out of the frames column
            if not tr.ok[0]:
                continue
            pos.append(np.linalg.norm(tr.position_m[0] - tv) * 1e3)
            rot.append(rotation_angles_deg(tr.rvec[:1], [rv])[0])
        row[method] = (np.median(pos) if pos else np.nan, np.median(rot) if rot else np.nan, len(pos))
    crb_t, crb_r = [], []
    for rv, tv in poses:
        side = cam.K[0, 0] * SIZE_M / tv[2]
        s = edge_corner_sigma_px(side, contrast_dn=scene.light_dn - scene.dark_dn, noise_dn=max(noise_dn, 0.5), blur_px=blur_px)
        st, sr = pose_sigma(SIZE_M, cam.K, rv, tv, s)
        crb_t.append(np.linalg.norm(st) * 1e3)
        crb_r.append(sr)
    row["crb"] = (float(np.sqrt(np.mean(np.square(crb_t)))), float(np.sqrt(np.mean(np.square(crb_r)))))
    return row


def print_conditions(quick: bool):
    n = 4 if quick else 12
    base = dict(distance_m=0.5, tilt_deg=30.0, blur_px=1.0, noise_dn=2.0, jpeg=None)
    rows = [("base: 0.5 m, tilt<=30, blur 1, noise 2", IDEAL, base)]
    for z in ((0.3, 0.8, 1.2) if not quick else (0.3, 1.0)):
        rows.append((f"distance {z} m", IDEAL, {**base, "distance_m": z}))
    for b in ((0.5, 2.0) if not quick else (2.0,)):
        rows.append((f"blur {b} px", IDEAL, {**base, "blur_px": b}))
    for tl in ((0.0, 50.0, 65.0) if not quick else (60.0,)):
        rows.append((f"tilt <= {tl} deg", IDEAL, {**base, "tilt_deg": tl}))
    rows.append(("noise 6 DN", IDEAL, {**base, "noise_dn": 6.0}))
    rows.append(("JPEG 80", IDEAL, {**base, "jpeg": 80}))
    rows.append(("lens (real distortion)", LENS, base))
    print(f"\nA. 40 mm marker, {n} poses a row: median position error [mm] / orientation error [deg] (frames found and ok);")
    print("   crb: RMS over the poses of the bound's 1-sigma (position: the norm of its 3 axes)")
    head = f"{'condition':40s}" + "".join(f"{m:>20s}" for m in CORNER_METHODS) + f"{'crb (ours)':>16s}"
    print(head)
    for k, (name, cam, kw) in enumerate(rows):
        r = condition_row(name, cam, n=n, seed=k, **kw)
        cells = "".join(f"{r[m][0]:8.3f} /{r[m][1]:6.3f} ({r[m][2]:2d})" for m in CORNER_METHODS)
        print(f"{name:40s}{cells}{r['crb'][0]:8.3f} /{r['crb'][1]:6.3f}")


def flip_counts(size_m, distance_m, corners, seeds):
    tilts = np.linspace(-30, 30, 31)
    rvecs = [facing_rvec(a, 0.3 * a, spin_deg=12) for a in tilts]
    none = cont = frames_n = 0
    for seed in range(seeds):
        frames = list(render_sequence(MarkerScene(size_m=size_m), IDEAL.K, None, rvecs, [[0.02, 0.01, distance_m]] * len(tilts),
                                      IDEAL.image_size, blur_px=1.0, noise_dn=3.0, seed=seed))
        tr = track_markers(frames, IDEAL, MarkerConfig(size_m=size_m, corners=corners, resolve_flips=False, max_reproj_px=5.0), show_progress=False)
        cands = [d.candidates for d in tr.detections]
        rows = [d.row for d in tr.detections]
        for pick, slot in ((np.zeros(len(cands), int), 0), (choose_poses(cands, rows, corner_sigma_px=estimate_corner_sigma_px(cands)).pick, 1)):
            n = 0
            for d, k in zip(tr.detections, pick):
                e = rotation_angles_deg(d.candidates.rvecs, [rvecs[d.row]] * 2)
                apart = rotation_angles_deg(d.candidates.rvecs[:1], d.candidates.rvecs[1:])[0]
                n += bool(e[k] > e[1 - k] and apart > 5.0)
            if slot == 0:
                none += n
            else:
                cont += n
        frames_n += len(cands)
    return none, cont, frames_n


def print_flips(quick: bool):
    seeds = 2 if quick else 5
    print(f"\nB. flip rate, marker turning -30..30 deg through head-on, {seeds} seeds x 31 frames: flips without / with continuity")
    cases = [(0.025, 0.8), (0.03, 0.9), (0.03, 0.6), (0.04, 0.5)]
    if quick:
        cases = cases[:2]
    print(f"{'marker':>10s} {'distance':>9s} {'side px':>8s} {'edges none':>11s} {'edges cont':>11s} {'subpix none':>12s} {'subpix cont':>12s}")
    for size, z in cases:
        e0, e1, n = flip_counts(size, z, "edges", seeds)
        s0, s1, ns = flip_counts(size, z, "subpix", seeds)
        print(f"{size * 1e3:8.0f}mm {z:8.2f}m {800 * size / z:8.1f} {100 * e0 / n:10.1f}% {100 * e1 / n:10.1f}% {100 * s0 / ns:11.1f}% {100 * s1 / ns:11.1f}%")


def print_photos(quick: bool):
    folder = chessboard_folder(ROOT)
    if folder is None:
        print("\nC. real photographs: ../shared/data/opencv-chessboard-left absent, skipped")
        return
    cases = chessboard_cases(folder)
    if quick:
        cases = cases[:4]
    print(f"\nC. OpenCV's chessboard photographs ({len(cases)}), the board's pose from its 54 corners as reference")
    print(f"{'photo':12s} {'board rms':>9s} | {'125 mm square: pos mm':>21s} {'rot deg':>8s} {'ratio':>7s} {'right=1st':>9s} | "
          f"{'marker edges mm/deg':>20s} {'marker subpix mm/deg':>21s}")
    rng = np.random.default_rng(0)
    scene = MarkerScene(size_m=0.1, marker_id=9)
    for case in cases:
        corners, rv, tv, side = board_square(case)
        cand = pose_candidates(corners, side, case.K, case.dist)
        errs = rotation_angles_deg(cand.rvecs, [rv, rv])
        img, mrv, mtv = marker_on_photo(case, scene)
        img = degrade(img, blur_px=0.7, noise_dn=2.0, jpeg_quality=90, rng=rng)
        cam = CameraModel((640, 480), case.K, case.dist)
        cells = []
        for method in ("edges", "subpix"):
            tr = track_markers([(0, 0.0, img)], cam, MarkerConfig(size_m=0.1, corners=method, max_reproj_px=5.0), show_progress=False)
            cells.append(f"{np.linalg.norm(tr.position_m[0] - mtv) * 1e3:8.3f} / {rotation_angles_deg(tr.rvec[:1], [mrv])[0]:6.3f}")
        print(f"{case.name:12s} {case.rms_px:9.3f} | {np.linalg.norm(cand.tvecs[0] - tv) * 1e3:21.3f} {errs[0]:8.3f} {cand.ratio:7.1f} "
              f"{str(errs[0] < errs[1]):>9s} | {cells[0]:>20s} {cells[1]:>21s}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer poses, conditions and seeds")
    args = ap.parse_args()
    t0 = time.perf_counter()
    print_conditions(args.quick)
    print_flips(args.quick)
    print_photos(args.quick)
    print(f"\n({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()

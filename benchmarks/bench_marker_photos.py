"""Markers on real photographs with an independent reference: flips, ok share, range and lateral error, before -> after.

Data: OpenCV's 13 chessboard photographs (../shared/data/opencv-chessboard-left, a real
640x480 camera, 25 mm squares, the published intrinsics). The reference of every pose is
the board's pose from all 54 inner corners (cv2.solvePnP with the published intrinsics;
the corners are X-junctions, which neither blur nor the camera's tone curve moves).

Split: rules and thresholds were chosen on left01-left07 ("choice"); left08-left14
("report") were only reported on. Both halves are printed.

B. Real squares as markers: each black square between inner corners (20 a photo, 25 mm,
   31-47 px a side) is a "marker" whose 4 corners come from its sides' edges
   (vision.markers.edge_corners); IPPE_SQUARE on them against the board's pose of that
   square. Real print, real lens, real blur, real tone curve; no rendering at all.
   "before": the sides' lines as found (the code of /work/base); "after": the edges'
   shift towards the dark side measured from the white neighbours' far sides
   (pair_edge_at = -1), pooled over the photo's squares and removed (frame_edge_corners,
   as track-markers does over a frame's markers).
A. Markers composited into the photographs: 4 DICT_6X6_250 markers printed on the board
   plane (size a run's), rendered through the real lens at the board's pose into the
   photograph taken back to linear light, blurred by the photograph's own blur (from its
   edge profiles), encoded again with the run's gamma (2.2: a camera's tone curve; 1:
   linear), 1 DN noise, JPEG 90. The 13 photographs are one folder of unrelated views
   (the issue's case). Each folder goes through `jawgauge track-markers` (the CLI and the
   CSV it writes) of /work/base ("before", its own Python) and of this tree ("after").
   flipped = an ok row whose orientation is more than 10 deg off (a flip is 2x the
   tilt off the line of sight); range error = (|t| - |t_ref|) / |t_ref|; lateral = the
   position error across the line of sight.

R. Rendered markers (validation.markers, no tone curve) in a folder of 40 unrelated views, a
   video of a marker turning through head-on three times, and the same pass repeated (each
   jump back lands on the mirror pose: what continuity cannot tell from a small motion),
   through both trees' track-markers.

Usage::

    python benchmarks/bench_marker_photos.py [--baseline-python /work/venvs/base/bin/python] [--sizes-mm 20,30]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from jawgauge.io import read_csv_columns
from jawgauge.validation.chessboard import chessboard_folder
from jawgauge.validation.markers import MarkerScene, chessboard_cases, markers_on_photo, photo_blur_px, rotation_angle_deg
from jawgauge.vision.camera import CameraModel
from jawgauge.vision.markers import (TRAJECTORY_COLUMNS, choose_poses, estimate_corner_sigma_px, flip_undecided, frame_edge_corners,
                                     pose_candidates)

ROOT = Path(__file__).resolve().parents[1]
CHOICE = {f"left0{k}.jpg" for k in range(1, 8)}
#: board centres (in squares) of the 4 markers: inside squares, clear of one another
SPOTS = ((1.5, 1.5), (6.5, 1.5), (1.5, 3.5), (6.5, 3.5))
FLIP_DEG = 10.0


def _errors(tvec, rvec, ref_t, ref_r):
    ref_t = np.asarray(ref_t, float)
    d = np.asarray(tvec, float) - ref_t
    los = ref_t / np.linalg.norm(ref_t)
    rng_pct = 100.0 * (np.linalg.norm(tvec) - np.linalg.norm(ref_t)) / np.linalg.norm(ref_t)
    lateral_mm = 1e3 * np.linalg.norm(d - (d @ los) * los)
    return rng_pct, lateral_mm, rotation_angle_deg(rvec, ref_r)


def _tilt_deg(rvec, tvec):
    n = cv2.Rodrigues(np.asarray(rvec, float))[0][:, 2]
    return float(np.degrees(np.arccos(abs(n @ tvec) / np.linalg.norm(tvec))))


def _summary(rows, label):
    """rows: dicts with ok, flipped, range_pct, lateral_mm, side_px, tilt_deg."""
    if not rows:
        return f"{label}: no rows"
    ok = [r for r in rows if r["ok"]]
    flips = sum(r["flipped"] for r in ok)
    good = [r for r in ok if not r["flipped"]]
    rng = np.array([r["range_pct"] for r in good]) if good else np.array([np.nan])
    lat = np.array([r["lateral_mm"] for r in good]) if good else np.array([np.nan])
    return (f"{label}: {len(rows)} marker-views, ok {100 * len(ok) / len(rows):5.1f} %, flipped among ok {flips}, "
            f"range error median {np.median(rng):+.3f} % (|.| {np.median(np.abs(rng)):.3f} %), lateral median {np.median(lat):.3f} mm")


def _binned(rows, key, edges, label):
    out = [f"   {label}:"]
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = [r for r in rows if lo <= r[key] < hi and r["ok"] and not r["flipped"]]
        n_all = sum(lo <= r[key] < hi for r in rows)
        if not n_all:
            continue
        flips = sum(r["flipped"] for r in rows if lo <= r[key] < hi and r["ok"])
        rng = np.median([r["range_pct"] for r in sel]) if sel else np.nan
        lat = np.median([r["lateral_mm"] for r in sel]) if sel else np.nan
        out.append(f"     {lo:5.0f}-{hi:<5.0f} n {n_all:3d}  ok {len(sel) + flips:3d}  flipped {flips}  range {rng:+.3f} %  lateral {lat:.3f} mm")
    return "\n".join(out)


def squares(cases):
    """B: the real black squares as markers, before (lines as found) and after (shift removed)."""
    print("\nB. real black squares (25 mm) as markers: IPPE on the edge corners against the board's pose")
    for pair, label in ((None, "before (lines as found)"), (-1.0, "after (shift removed)")):
        rows = {True: [], False: []}
        for case in cases:
            cam = CameraModel((640, 480), case.K, case.dist)
            C = case.corners_px
            Rb = cv2.Rodrigues(case.board_rvec)[0]
            squares = []
            for j in range(5):
                for i in range(8):
                    q = np.array([C[j, i], C[j, i + 1], C[j + 1, i + 1], C[j + 1, i]])
                    mask = np.zeros(case.image.shape, np.uint8)
                    cv2.fillConvexPoly(mask, np.round(q.mean(0) + (q - q.mean(0)) * 0.5).astype(np.int32), 1)
                    if case.image[mask > 0].mean() < 100:
                        squares.append((i, j, q))  # a black square
            found, _ = frame_edge_corners(case.image, [q for *_, q in squares], cam, pair_edge_at=pair)  # one shift a photo
            kept = [(sq, pose_candidates(ec, 0.025, case.K, None)) for sq, ec in zip(squares, found) if ec is not None]
            sigma_c = estimate_corner_sigma_px([c for _, c in kept])
            for (i, j, q), cand in kept:
                    # each square on its own evidence, as track-markers decides a view that is no sequence; ok by its rule
                    choice = choose_poses([cand], [0], corner_sigma_px=sigma_c)
                    k = int(choice.pick[0])
                    ok = not flip_undecided(cand, k, choice.flip_ratio[0], choice.apart_deg[0], size_m=0.025, K=case.K, corner_sigma_px=sigma_c)
                    # the square's frame: x along the board's x, z out of the board towards the camera (board z is into it)
                    R = Rb @ np.diag([1.0, -1.0, -1.0])
                    ref_t = Rb @ (np.array([i + 0.5, j + 0.5, 0.0]) * 0.025) + case.board_tvec
                    ref_r = cv2.Rodrigues(R)[0].ravel()
                    # IPPE's square frame has its own axes order: compare normals for the flip, positions for the rest
                    n_ref = R[:, 2]
                    normal_err = [np.degrees(np.arccos(np.clip(abs(cv2.Rodrigues(r)[0][:, 2] @ n_ref), -1, 1))) for r in cand.rvecs]
                    rng_pct, lat, _ = _errors(cand.tvecs[k], cand.rvecs[k], ref_t, ref_r)
                    side = 0.025 * case.K[0, 0] / ref_t[2]
                    rows[case.name in CHOICE].append({"ok": ok, "flipped": normal_err[k] > FLIP_DEG, "range_pct": rng_pct,
                                                      "lateral_mm": lat, "side_px": side, "tilt_deg": _tilt_deg(ref_r, ref_t)})
        print(f"  {label}")
        print("   " + _summary(rows[True], "choice photos left01-07"))
        print("   " + _summary(rows[False], "report photos left08-14"))
        print(_binned(rows[False], "side_px", [30, 36, 42, 48], "report photos by side [px]"))


def make_folders(cases, sizes_mm, gammas, work: Path, seed: int = 0):
    """A: the composite folders and their reference poses."""
    rng = np.random.default_rng(seed)
    blur = {c.name: photo_blur_px(c) for c in cases}
    folders = []
    for size_mm in sizes_mm:
        for gamma in gammas:
            folder = work / f"m{size_mm}mm_g{gamma:g}"
            folder.mkdir(parents=True)
            refs = {}
            for n, case in enumerate(cases):
                scenes = [MarkerScene(dictionary="DICT_6X6_250", marker_id=k, size_m=size_mm * 1e-3, margin_cells=1.0) for k in range(len(SPOTS))]
                centres = [(a * 0.025, b * 0.025, 0.0) for a, b in SPOTS]
                img, poses = markers_on_photo(case, scenes, centres, blur_px=blur[case.name], gamma=gamma, rng=rng)
                cv2.imwrite(str(folder / f"{n:06d}.png"), img)
                for k, (rv, tv) in enumerate(poses):
                    refs[(n, k)] = (case.name, rv, tv)
            folders.append((folder, size_mm, gamma, refs))
    return folders, blur


def track(python, tree, folder: Path, camera: Path, size_mm, out: Path, dictionary: str = "DICT_6X6_250"):
    cmd = [python, "-m", "jawgauge", "track-markers", str(folder), "--camera", str(camera), "--dict", dictionary,
           "--size-m", f"{size_mm * 1e-3}", "--out", str(out)]
    res = subprocess.run(cmd, cwd=tree, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {res.stderr}")
    return res.stdout.strip()


def composite_rows(csv: Path, refs, size_mm, K):
    cols = read_csv_columns(csv, list(TRAJECTORY_COLUMNS), integer=("frame", "marker_id", "ok"),
                            allow_empty_cells=("time_s", "reproj_px", "x_m", "y_m", "z_m", "rx_rad", "ry_rad", "rz_rad"))
    rows = {True: [], False: []}
    for i in range(len(cols["frame"])):
        key = (int(cols["frame"][i]), int(cols["marker_id"][i]))
        if key not in refs:
            continue
        name, ref_r, ref_t = refs[key]
        side = K[0, 0] * size_mm * 1e-3 / ref_t[2]
        row = {"ok": bool(cols["ok"][i]), "flipped": False, "range_pct": np.nan, "lateral_mm": np.nan, "side_px": side,
               "tilt_deg": _tilt_deg(ref_r, ref_t)}
        if row["ok"]:
            t = np.array([cols["x_m"][i], cols["y_m"][i], cols["z_m"][i]])
            r = np.array([cols["rx_rad"][i], cols["ry_rad"][i], cols["rz_rad"][i]])
            row["range_pct"], row["lateral_mm"], rot = _errors(t, r, ref_t, ref_r)
            row["flipped"] = rot > FLIP_DEG
        rows[name in CHOICE].append(row)
    return rows


def composites(cases, sizes_mm, gammas, baseline_python, baseline_tree):
    print("\nA. DICT_6X6_250 markers composited into the 13 photographs (one folder of unrelated views), through `jawgauge track-markers`")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        folders, blur = make_folders(cases, sizes_mm, gammas, work)
        print("   the photographs' own blur sigma [px]: " + ", ".join(f"{k[4:6]} {v:.2f}" for k, v in blur.items()))
        camera = work / "camera.json"
        CameraModel((640, 480), cases[0].K, cases[0].dist).to_json(camera)
        for folder, size_mm, gamma, refs in folders:
            print(f"\n  {size_mm} mm markers, gamma {gamma:g}")
            for label, python, tree in (("before", baseline_python, baseline_tree), ("after ", sys.executable, ROOT)):
                if python is None:
                    continue
                out = work / f"{folder.name}_{label.strip()}.csv"
                said = track(python, tree, folder, camera, size_mm, out)
                rows = composite_rows(out, refs, size_mm, cases[0].K)
                print(f"   {label} " + _summary(rows[True], "choice") + "\n          " + _summary(rows[False], "report"))
                print(f"          ({said.split(': ', 2)[-1]})")
                if label.strip() == "after":
                    both = rows[True] + rows[False]
                    print(_binned(both, "side_px", [15, 22, 28, 34, 45, 60], "all photos by side [px]"))
                    print(_binned(both, "tilt_deg", [0, 20, 30, 40, 50, 70], "all photos by tilt [deg]"))


def rendered(baseline_python, baseline_tree, seed: int = 3):
    """R: rendered markers on a flat background (validation.markers, no tone curve): a folder of unrelated views and
    a folder of a marker turning through head-on, through both trees' track-markers."""
    from jawgauge.validation.markers import facing_rvec, render_sequence

    cam = CameraModel.ideal((640, 480), 800.0)
    rng = np.random.default_rng(seed)
    sets = []
    n = 40
    rv = [facing_rvec(*rng.uniform(-30, 30, 2), spin_deg=rng.uniform(-180, 180)) for _ in range(n)]
    tv = [np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.07, 0.07), rng.uniform(0.6, 0.9)]) for _ in range(n)]
    sets.append(("unrelated views, 25 mm at 0.6-0.9 m (22-33 px)", rv, tv))
    tilts = np.linspace(-30, 30, 31)
    rv = sum(([facing_rvec(a, 0.3 * a, spin_deg=spin) for a in tilts] for spin in (12, 70, 140)), [])
    tv = [np.array([0.02, 0.01, 0.8])] * len(rv)
    sets.append(("a video of 3 passes turning -30..30 deg through head-on (spin 12, 70, 140 deg), 25 mm at 0.8 m (25 px)", rv, tv))
    rv = [facing_rvec(a, 0.3 * a, spin_deg=12) for a in tilts] * 3
    sets.append(("the same pass 3 times: each jump lands on the other pose's mirror (the known limit)", rv, tv))
    print("\nR. rendered 25 mm DICT_4X4_50 markers (blur 1 px, noise 3 DN), through `jawgauge track-markers`")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        camera = work / "camera.json"
        cam.to_json(camera)
        for k, (label, rv, tv) in enumerate(sets):
            folder = work / f"set{k}"
            folder.mkdir()
            for m, _, img in render_sequence(MarkerScene(size_m=0.025), cam.K, None, rv, tv, cam.image_size, blur_px=1.0, noise_dn=3.0, seed=k):
                cv2.imwrite(str(folder / f"{m:06d}.png"), img)
            refs = {(m, 0): ("render", r, t) for m, (r, t) in enumerate(zip(rv, tv))}
            print(f"  {label}")
            for tag, python, tree in (("before", baseline_python, baseline_tree), ("after ", sys.executable, ROOT)):
                if python is None:
                    continue
                out = work / f"set{k}_{tag.strip()}.csv"
                said = track(python, tree, folder, camera, 25, out, dictionary="DICT_4X4_50")
                rows = composite_rows(out, refs, 25, cam.K)
                print(f"   {tag} " + _summary(rows[False], "all") + f"\n          ({said.split(': ', 2)[-1].rsplit(' -> ', 1)[0]})")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-python", default="/work/venvs/base/bin/python", help="Python of the 'before' tree ('' to skip)")
    ap.add_argument("--baseline-tree", default="/work/base", help="the 'before' tree (its working directory)")
    ap.add_argument("--sizes-mm", default="20,30", help="marker sizes of the composites")
    ap.add_argument("--gammas", default="2.2,1", help="tone curves of the composites")
    ap.add_argument("--skip-renders", action="store_true", help="leave out section R")
    args = ap.parse_args()
    folder = chessboard_folder(ROOT)
    if folder is None:
        print("../shared/data/opencv-chessboard-left absent: nothing to measure")
        return
    t0 = time.perf_counter()
    cases = chessboard_cases(folder)
    base = args.baseline_python if args.baseline_python and Path(args.baseline_python).exists() else None
    if not args.skip_renders:
        rendered(base, args.baseline_tree)
    squares(cases)
    composites(cases, [int(v) for v in args.sizes_mm.split(",")], [float(v) for v in args.gammas.split(",")], base, args.baseline_tree)
    print(f"\n({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()

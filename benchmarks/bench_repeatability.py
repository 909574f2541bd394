"""Repeatability figures: RP recovered from simulated trajectories with known repetition noise, and the ISO
estimator's own bias and spread against the scatter's true RP.

Data (jawgauge.validation.trajectories): the seed's experiment, an end effector
visiting P1 -> P2 -> P3 -> P4 (a 80 x 60 mm rectangle at 0.48-0.52 m in the
camera frame) five times, resting ``dwell`` s at each and moving between them
in 0.8 s on minimum-jerk paths; each visit ends at the target plus a fresh
Gaussian repetition error of sigma_r per axis. The tracker's view adds white
noise of sigma_t per sample (across the image, and ten times that in depth,
as a camera sees a marker). Sampled at 30 Hz.

A. Recovery (ours, from the noisy trajectory: stops, targets, ISO RP) against the ISO
   RP of the very positions the robot reached (known to the simulator); side by side
   with the baseline "oracle", the same ISO RP from the mean of the samples inside
   the true rest spans (the segmentation given, only the tracking noise left).
   |err| = mean over targets and seeds of |RP/RP_true - 1|; max in brackets.
B. The ISO estimator itself (RP = l + 3 S_l about the sample barycentre) on n
   positions of an isotropic scatter, against the population's RP = 3.6161 sigma_r
   (distances to the true mean are Maxwell distributed): mean bias and spread over
   4000 draws, and the same with the distances scaled by sqrt(n/(n-1)) (the
   sample barycentre sits that much closer to the points than the true mean does).
C. The whole chain from rendered frames (render -> track-markers -> repeatability),
   40 mm marker at ~0.5 m, 20 fps, against the ISO RP of the reached positions.

D. The chain of C with a camera's tone curve (the markers' range bias on real photographs),
   through the CLIs of the baseline tree and of this one on the same frames: AP and RP.

Usage::

    python benchmarks/bench_repeatability.py [--quick]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from jawgauge.calibration.repeatability import trajectory_repeatability
from jawgauge.validation.markers import MarkerScene, facing_rvec, render_sequence
from jawgauge.validation.trajectories import iso_rp_m, population_rp_m, visit_targets
from jawgauge.vision.camera import CameraModel
from jawgauge.vision.markers import MarkerConfig, track_markers

TARGETS = np.array([[-0.04, -0.03, 0.50], [0.04, -0.03, 0.50], [0.04, 0.03, 0.52], [-0.04, 0.03, 0.48]])
NAMES = ["P1", "P2", "P3", "P4"]


def recovery(sigma_r, sigma_t, dwell_s, seeds):
    ours, oracle, found = [], [], 0
    for seed in range(seeds):
        tr = visit_targets(TARGETS, repetitions=5, dwell_s=dwell_s, move_s=0.8, rate_hz=30.0, repeat_sigma_m=sigma_r, seed=seed)
        noisy = tr.position_m + np.random.default_rng(1000 + seed).normal(0, 1, tr.position_m.shape) * np.array([1.0, 1.0, 10.0]) * sigma_t
        res = trajectory_repeatability(tr.t_s, noisy, targets=(NAMES, TARGETS), min_dwell_s=0.5 * dwell_s)
        found += len(res.dwells) == 20 and res.labels.tolist() == tr.target_index.tolist()
        inside = [(tr.t_s >= a) & (tr.t_s < b) for a, b in tr.dwell_spans_s]
        att_oracle = np.array([noisy[m].mean(axis=0) for m in inside])
        for k, tg in enumerate(res.targets):
            truth = iso_rp_m(tr.attained_m[tr.target_index == k])
            ours.append(tg.stats.rp_m / truth - 1)
            oracle.append(iso_rp_m(att_oracle[tr.target_index == k]) / truth - 1)
    o, b = np.abs(ours), np.abs(oracle)
    return 100 * o.mean(), 100 * o.max(), 100 * b.mean(), 100 * b.max(), found


def print_recovery(quick):
    seeds = 3 if quick else 20
    print(f"\nA. RP recovered from the trajectory against the RP of the reached positions ({seeds} seeds x 4 targets; 20 stops each)")
    print(f"{'sigma_r':>8s} {'sigma_t (xy/z)':>15s} {'dwell':>6s} | {'ours |err|':>15s} {'oracle |err|':>15s} {'stops right':>12s}")
    for sr, st, dw in ((5e-4, 1e-5, 1.0), (5e-4, 3e-5, 1.0), (5e-4, 1e-4, 1.0), (2e-4, 3e-5, 1.0), (5e-4, 3e-5, 0.5), (1e-3, 1e-4, 2.0)):
        om, ox, bm, bx, ok = recovery(sr, st, dw, seeds)
        print(f"{sr * 1e3:6.2f}mm {st * 1e6:6.0f}/{st * 1e7:4.0f} um {dw:5.1f}s | {om:6.2f}% ({ox:5.1f}%) {bm:6.2f}% ({bx:5.1f}%) {ok:>5d}/{seeds}")


def print_estimator(quick):
    draws = 1000 if quick else 4000
    rng = np.random.default_rng(0)
    print(f"\nB. the ISO estimator against the population's RP (isotropic sigma_r, {draws} draws)")
    print(f"{'n':>4s} {'bias':>8s} {'spread':>8s} | {'bias x sqrt(n/(n-1))':>22s} {'spread':>8s} {'within 5%':>10s}")
    pop = population_rp_m(1.0)
    for n in (3, 5, 10, 30, 100):
        est, corr = np.empty(draws), np.empty(draws)
        for i in range(draws):
            P = rng.normal(0, 1.0, (n, 3))
            est[i] = iso_rp_m(P)
            corr[i] = est[i] * math.sqrt(n / (n - 1))
        r = est / pop - 1
        rc = corr / pop - 1
        print(f"{n:4d} {100 * r.mean():7.1f}% {100 * r.std():7.1f}% | {100 * rc.mean():21.1f}% {100 * rc.std():7.1f}% {100 * np.mean(np.abs(r) < 0.05):9.0f}%")


def print_chain(quick):
    cam = CameraModel.ideal((640, 480), 800.0)
    reps = 2 if quick else 5
    tr = visit_targets(TARGETS, repetitions=reps, dwell_s=1.0, move_s=0.5, rate_hz=20.0, repeat_sigma_m=5e-4, seed=3)
    rv = [facing_rvec(18.0 + 4 * math.sin(t), 8.0, spin_deg=15.0) for t in tr.t_s]
    frames = render_sequence(MarkerScene(size_m=0.04, marker_id=2), cam.K, None, rv, tr.position_m, cam.image_size, times_s=tr.t_s,
                             blur_px=0.8, noise_dn=2.0, seed=5, supersample=3)
    track = track_markers(frames, cam, MarkerConfig(size_m=0.04), total=len(tr.t_s), show_progress=False)
    ok = track.ok
    res = trajectory_repeatability(track.time_s[ok], track.position_m[ok], targets=(NAMES, TARGETS))
    print(f"\nC. rendered frames -> track-markers -> repeatability ({len(tr.t_s)} frames, {reps} repetitions, {len(res.dwells)} stops found)")
    print(f"{'target':>7s} {'RP ours mm':>11s} {'RP reached mm':>14s} {'err':>7s} {'AP ours mm':>11s} {'AP reached mm':>14s}")
    for k, tg in enumerate(res.targets):
        truth = tr.attained_m[tr.target_index == k]
        rp_t = iso_rp_m(truth)
        ap_t = float(np.linalg.norm(truth.mean(axis=0) - TARGETS[k]))
        print(f"{tg.id:>7s} {tg.stats.rp_m * 1e3:11.4f} {rp_t * 1e3:14.4f} {100 * (tg.stats.rp_m / rp_t - 1):6.2f}% {tg.stats.ap_m * 1e3:11.4f} {ap_t * 1e3:14.4f}")


def print_chain_trees(quick, baseline_python, baseline_tree):
    """D: the chain with a camera's tone curve, through the CLIs (track-markers, then repeatability --targets) of
    the baseline tree and of this one, on the same frames: how the range bias (and any flip) moves AP and RP."""
    import json
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    import cv2

    from jawgauge.validation.markers import camera_response, render_marker

    cam = CameraModel.ideal((640, 480), 800.0)
    reps = 2 if quick else 4
    tr = visit_targets(TARGETS, repetitions=reps, dwell_s=1.0, move_s=0.5, rate_hz=20.0, repeat_sigma_m=5e-4, seed=3)
    scene = MarkerScene(dictionary="DICT_6X6_250", size_m=0.03, marker_id=2)
    rng = np.random.default_rng(8)
    print(f"\nD. rendered frames with a tone curve (gamma 2.2, blur 1 px in linear light, 1 DN noise), 30 mm DICT_6X6_250 at ~0.5 m"
          f" (48 px), {len(tr.t_s)} frames -> track-markers -> repeatability --targets, through each tree's CLI")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        (work / "frames").mkdir()
        for n, (t, p) in enumerate(zip(tr.t_s, tr.position_m)):
            rv = facing_rvec(18.0 + 4 * math.sin(t), 8.0, spin_deg=15.0)
            img = camera_response(render_marker(scene, cam.K, None, rv, p, cam.image_size, supersample=3), blur_px=1.0, gamma=2.2,
                                  noise_dn=1.0, rng=rng)
            cv2.imwrite(str(work / "frames" / f"{n:06d}.png"), img)
        cam.to_json(work / "camera.json")
        (work / "targets.csv").write_text("id,x_m,y_m,z_m\n" + "".join(f"{nm},{x},{y},{z}\n" for nm, (x, y, z) in zip(NAMES, TARGETS)))
        print(f"{'tree':>7s} {'target':>7s} {'RP mm':>8s} {'RP reached':>11s} {'AP mm':>8s} {'AP reached':>11s} {'z bias mm':>10s}")
        for tag, python, tree in (("before", baseline_python, baseline_tree), ("after", sys.executable, Path(__file__).resolve().parents[1])):
            if python is None:
                continue
            traj, out = work / f"{tag}.csv", work / f"rep_{tag}"
            for cmd in (["track-markers", str(work / "frames"), "--camera", str(work / "camera.json"), "--dict", "DICT_6X6_250",
                         "--size-m", "0.03", "--fps", "20", "--out", str(traj)],
                        ["repeatability", str(traj), "--out", str(out), "--targets", str(work / "targets.csv")]):
                res = subprocess.run([python, "-m", "jawgauge", *cmd], cwd=tree, capture_output=True, text=True)
                if res.returncode:
                    raise RuntimeError(res.stderr)
            doc = json.loads((out / "repeatability.json").read_text())
            for k, tg in enumerate(doc["targets"]):
                idx = NAMES.index(tg["id"])
                truth = tr.attained_m[tr.target_index == idx]
                ap_t = float(np.linalg.norm(truth.mean(axis=0) - TARGETS[idx]))
                zb = (tg["barycentre_m"][2] - truth.mean(axis=0)[2]) * 1e3
                print(f"{tag:>7s} {tg['id']:>7s} {tg['rp_m'] * 1e3:8.4f} {iso_rp_m(truth) * 1e3:11.4f} {tg['ap_m'] * 1e3:8.4f} {ap_t * 1e3:11.4f} {zb:10.3f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer seeds, draws and frames")
    ap.add_argument("--baseline-python", default="/work/venvs/base/bin/python", help="Python of the 'before' tree for D ('' to skip)")
    ap.add_argument("--baseline-tree", default="/work/base", help="the 'before' tree (its working directory)")
    ap.add_argument("--only-trees", action="store_true", help="run section D only")
    args = ap.parse_args()
    t0 = time.perf_counter()
    if not args.only_trees:
        print_recovery(args.quick)
        print_estimator(args.quick)
        print_chain(args.quick)
    from pathlib import Path

    base = args.baseline_python if args.baseline_python and Path(args.baseline_python).exists() else None
    print_chain_trees(args.quick, base, args.baseline_tree)
    print(f"\n({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()

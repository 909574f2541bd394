"""Every joint angle from one frame of the rendered arm rig: ours (sub-pixel axis fit per link) against seed 001's AVM.

Frames of :mod:`jawgauge.vision.arm_render` (1600x1200 and 800x600, camera
noise, blur 1 px) at the seed protocol's poses and random poses; per joint the
error of the measured relative link angle against the truth, RMS and max,
for ours and AVM side by side (AVM run in the same box around each link), the
reported 1-σ against the actual error, and the frames per second. The seed
reports 0.96° as AVM's largest difference from IC Measure on the real arm.

The same poses are then drawn by a second camera written apart from
``arm_render`` (:mod:`jawgauge.validation.arm_scene` on
:mod:`jawgauge.validation.polyrender`: supersampled polygons, a sampled PSF),
as the rig's camera would film them and with a defocus disc, 18 % vignetting
and a 10 % light gradient, and measured with the same configuration, ours
beside AVM.

Run: ``python benchmarks/bench_joints.py [--quick]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from jawgauge.control.wire import protocol_joint_angles_deg
from jawgauge.progress import progress
from jawgauge.validation.arm_scene import render_arm_pose
from jawgauge.validation.polyrender import PSF
from jawgauge.vision.arm_render import ArmView, frame_fits, render_arm
from jawgauge.vision.joints import joints_config_for, measure_joints_image

#: the second camera's conditions: as the rig's own camera (a Gaussian blur), and with artefacts the rig's camera has not
INDEPENDENT = {
    "polyrender, Gaussian blur": {},
    "polyrender, defocus disc + vignetting 18 % + light gradient 10 %": {"psf": PSF.from_rms(1.2), "vignetting": 0.18, "light_gradient": 0.10},
}


def run(view, poses, seed, render=None, title="arm_render"):
    cfg = joints_config_for(view)
    rng = np.random.default_rng(seed)
    render = render or (lambda q: render_arm(q, view, rng))
    err = {"ours": [], "avm": []}
    sig, secs = [], {"ours": 0.0, "avm": 0.0}
    for q in progress(poses, desc=title):
        img = render(q)
        for method in err:
            t0 = time.perf_counter()
            m = measure_joints_image(img, cfg, method=method)
            secs[method] += time.perf_counter() - t0
            err[method].append(m.joint_deg - q)
            if method == "ours":
                sig.append(m.joint_sigma_deg)
    n = len(poses)
    print(f"\n-- {title}: {view.image_size[0]}x{view.image_size[1]}, {n} poses, links {view.link_length_px[0]:.0f} px x {view.link_width_px:.0f} px --")
    print(f"{'joint':>6} {'ours RMS':>9} {'ours max':>9} {'AVM RMS':>9} {'AVM max':>9} {'ours sigma':>10} {'ok ours/AVM':>12}")
    e_o, e_a, s = np.array(err["ours"]), np.array(err["avm"]), np.array(sig)
    for j in range(6):
        o, a = e_o[:, j], e_a[:, j]
        print(f"{j + 1:>6} {np.sqrt(np.nanmean(o**2)):>9.4f} {np.nanmax(np.abs(o)):>9.4f} {np.sqrt(np.nanmean(a**2)):>9.4f} {np.nanmax(np.abs(a)):>9.4f} "
              f"{np.nanmedian(s[:, j]):>10.4f} {np.isfinite(o).sum():>5}/{np.isfinite(a).sum():<5}")
    print(f"all joints: ours max {np.nanmax(np.abs(e_o)):.4f} deg, AVM max {np.nanmax(np.abs(e_a)):.4f} deg (seed: AVM vs IC Measure max 0.96 deg); "
          f"normalised error RMS (error/sigma) {np.sqrt(np.nanmean((e_o / s) ** 2)):.2f}; "
          f"{n / secs['ours']:.1f} frames/s ours, {n / secs['avm']:.1f} frames/s AVM (all six joints per frame)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    proto = protocol_joint_angles_deg(step_deg=20.0 if args.quick else 5.0)
    rng = np.random.default_rng(1)
    view = ArmView()
    rand = [q for q in rng.uniform(-40, 40, (80, 6)) if frame_fits(q, view, 8.0)][: 10 if args.quick else 50]
    poses = np.vstack([proto, rand])
    for v in (view, view.scaled((800, 600))):
        run(v, poses, 2)
    # the second camera is slower (about 3 s a frame at 1600x1200): every third pose
    few = poses[:: 3 if not args.quick else 2]
    for v in (view.scaled((800, 600)), view):
        rig = v.to_dict()
        for k, (title, options) in enumerate(INDEPENDENT.items()):
            rng_i = np.random.default_rng(10 + k)
            run(v, few, 3, render=lambda q, rig=rig, options=options, rng_i=rng_i: render_arm_pose(q, rig, rng=rng_i, **options), title=title)


if __name__ == "__main__":
    main()

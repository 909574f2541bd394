"""Vision benchmark: angle error against truth as a ratio to the Cramér–Rao bound,
ours beside seed 001's AVM and a plain Canny + fitLine; frames per second.

    python benchmarks/bench_vision.py [--quick] [--trials N]

Scenes are exact: a bright plate (two long straight edges, short ends) with a
Gaussian blur, 8-bit quantisation and Gaussian noise, so the bound
sigma_theta = sqrt(12) sigma_x / L^1.5, sigma_x = 1.88 (sigma/A) sqrt(sigma_b)
(docs/measure.md; sigma includes the 1/12 DN^2 of quantisation) applies as written.
One row per setting; the first line of each block is the reference setting.
The last block uses the project's synthetic camera (jaw with rounded tip and
clevis, shot noise) when vision.render is present.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core, as the target says
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402
from jawgauge.vision.baselines import avm_angle, canny_fitline_angle  # noqa: E402
from jawgauge.vision.linefit import edge_angle_bound_deg, wrap_line_deg  # noqa: E402
from jawgauge.vision.measure import MeasureConfig, measure_frames, measure_image  # noqa: E402
from scipy.special import erf  # noqa: E402

cv2.setNumThreads(1)

REF = dict(angle_deg=12.3, contrast=150.0, noise=2.0, blur_px=1.0, length_px=300.0, motion_deg=0.0)


def plate(angle_deg, *, contrast, noise, blur_px, length_px, motion_deg=0.0, rng, h=480, w=640, width_px=None, base=40.0):
    """8-bit frame of a bright plate at ``angle_deg``; ``motion_deg`` spreads the
    angle over the exposure (rotation about the plate's left end). The plate is
    ``length_px`` long and ``min(80, length/3)`` wide, so its long edges stay long."""
    width_px = min(80.0, length_px / 3) if width_px is None else width_px
    y, x = np.mgrid[0:h, 0:w].astype(float)
    s = blur_px * np.sqrt(2)
    phi = lambda z: 0.5 * (1 + erf(z / s))  # noqa: E731
    angles = [angle_deg] if motion_deg == 0 else np.linspace(angle_deg - motion_deg / 2, angle_deg + motion_deg / 2, 9)
    pivot = np.array([w / 2 - length_px / 2 * np.cos(np.radians(angle_deg)), h / 2 + length_px / 2 * np.sin(np.radians(angle_deg))])
    img = np.zeros((h, w))
    for a_deg in angles:
        a = np.radians(a_deg)
        u = np.array([np.cos(a), -np.sin(a)])
        c = pivot + u * length_px / 2
        t = (x - c[0]) * u[0] + (y - c[1]) * u[1]
        d = (x - c[0]) * np.sin(a) + (y - c[1]) * np.cos(a)
        img += phi(width_px / 2 - d) * phi(width_px / 2 + d) * phi(length_px / 2 - t) * phi(length_px / 2 + t)
    img = base + contrast * img / len(angles) + rng.normal(0, noise, (h, w))
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def bound_deg(contrast, noise, blur_px, length_px):
    # the 8-bit rounding adds 1/12 DN^2 of noise
    return edge_angle_bound_deg(contrast=contrast, noise=float(np.hypot(noise, np.sqrt(1 / 12))), blur_px=blur_px, length_px=length_px)


METHODS = {
    "ours": lambda img: measure_image(img, MeasureConfig(edge="lower")).angle_deg,
    "AVM": lambda img: avm_angle(img, edge="lower").angle_deg,
    "Canny+fitLine": lambda img: canny_fitline_angle(img, edge="lower").angle_deg,
}


def run_setting(setting, trials, rng):
    truth = setting["angle_deg"]
    errs = {m: [] for m in METHODS}
    z = []  # ours: error / own sigma
    for _ in range(trials):
        img = plate(rng=rng, **setting)
        for m, f in METHODS.items():
            errs[m].append(float(wrap_line_deg(f(img) - truth)))
        mm = measure_image(img, MeasureConfig(edge="lower"))
        z.append(float(wrap_line_deg(mm.angle_deg - truth)) / mm.sigma_deg if mm.ok else np.nan)
    b = bound_deg(setting["contrast"], setting["noise"], setting["blur_px"], setting["length_px"])
    out = {}
    for m, e in errs.items():
        e = np.asarray(e)
        ok = np.isfinite(e)
        rmse = float(np.sqrt(np.mean(e[ok] ** 2))) if ok.any() else float("nan")
        out[m] = (rmse, float(np.mean(e[ok])) if ok.any() else float("nan"), rmse / b, ok.mean())
    z = np.asarray(z)
    out["rms_z"] = float(np.sqrt(np.nanmean(z**2))) if np.isfinite(z).any() else float("nan")
    return b, out


SWEEPS = [
    ("contrast", "contrast", [150.0, 75.0, 30.0]),
    ("noise", "noise", [2.0, 0.5, 8.0]),
    ("blur", "blur_px", [1.0, 0.7, 2.5]),
    ("motion blur", "motion_deg", [0.0, 0.5, 2.0]),
    ("edge length", "length_px", [300.0, 150.0, 80.0]),
    ("angle", "angle_deg", [12.3, 0.0, 0.2, 44.8, 45.0, 89.9]),
]


def print_sweeps(trials, seed):
    rng = np.random.default_rng(seed)
    print(f"accuracy: {trials} frames per row, 640x480 8-bit; reference A=150 DN, noise 2 DN, blur 1 px, L=300 px, 12.3 deg")
    head = f"{'sweep':12s} {'value':>7s} {'bound':>9s} |" + "|".join(f" {m:>13s} rmse  bias   x bound  ok " for m in METHODS) + "| ours rms(e/s)"
    print(head)
    print("-" * len(head))
    worst = 0.0
    for name, key, values in SWEEPS:
        for v in values:
            setting = dict(REF, **{key: v})
            b, res = run_setting(setting, trials, rng)
            cells = []
            for m in METHODS:
                rmse, bias, ratio, ok = res[m]
                cells.append(f" {rmse:18.5f} {bias:+8.5f} {ratio:7.2f} {ok:4.0%} ")
            if key != "motion_deg":
                worst = max(worst, res["ours"][2])
            print(f"{name:12s} {v:7.2f} {b:9.6f} |" + "|".join(cells) + f"| {res['rms_z']:8.2f}")
    print(f"ours: worst ratio to the bound outside motion blur (where the bound does not apply): {worst:.2f} (target <= 1.5)")


def clean_rmse(trials, seed):
    rng = np.random.default_rng(seed)
    truth = np.linspace(-40, 40, trials) + 0.0123
    frames = [(k, k / 30, plate(a, contrast=150.0, noise=0.5, blur_px=1.0, length_px=300.0, rng=rng)) for k, a in enumerate(truth)]
    r = measure_frames(frames, MeasureConfig(edge="lower"))
    e = r.angle_deg - truth
    print(f"clean 640x480 (A=150 DN, noise 0.5 DN, L=300 px), {trials} frames at -40..40 deg: RMSE {np.sqrt(np.nanmean(e**2)):.5f} deg, "
          f"max {np.nanmax(np.abs(e)):.5f} deg, ok {r.ok.mean():.0%} (target RMSE <= 0.005 deg); bound {bound_deg(150, 0.5, 1.0, 300):.6f} deg")


def speed(n_frames, seed):
    rng = np.random.default_rng(seed)
    print(f"speed: one core (OpenCV 1 thread, BLAS 1 thread), {n_frames} frames of a plate turning 0.05 deg/frame;")
    print(f"  'cpu' = frames per second of process CPU time (fair on a shared machine), 'wall' = elapsed; load average {os.getloadavg()[0]:.1f}")
    for h, w, L in ((480, 640, 300.0), (1200, 1600, 750.0)):
        base = plate(10.0, contrast=150.0, noise=0.0, blur_px=1.0, length_px=L, rng=rng, h=h, w=w)
        frames = [(k, k / 100, plate(10.0 + 0.05 * k, contrast=150.0, noise=2.0, blur_px=1.0, length_px=L, rng=rng, h=h, w=w)) for k in range(n_frames)]
        row = [f"{w}x{h}"]
        for track in (True, False):
            c0 = time.process_time()
            r = measure_frames(frames, MeasureConfig(edge="lower", track=track, keep_overlays=False))
            cpu = len(frames) / (time.process_time() - c0)
            cell = f"ours {'tracked' if track else 'full-frame'} {cpu:6.1f} fps cpu / {r.fps:6.1f} wall ({r.ok.mean():.0%} ok)"
            if track:
                # steady state: the first frame searches the whole image and picks the filter width
                state, ticks = None, []
                for _, _, img in frames:
                    c1 = time.process_time()
                    m = measure_image(img, MeasureConfig(edge="lower", track=True, keep_overlays=False), state=state)
                    ticks.append(time.process_time() - c1)
                    state = m.state
                cell += f", steady state {1.0 / np.mean(ticks[1:]):6.1f} fps cpu (first frame {1e3 * ticks[0]:.1f} ms)"
            row.append(cell)
        for name, f in (("AVM", avm_angle), ("Canny+fitLine", canny_fitline_angle)):
            t0, c0 = time.perf_counter(), time.process_time()
            for _, _, img in frames:
                f(img, edge="lower")
            row.append(f"{name} {len(frames) / (time.process_time() - c0):6.1f} cpu / {len(frames) / (time.perf_counter() - t0):6.1f} wall")
        del base
        print("  " + " | ".join(row))
    print("  target: >= 500 fps at 640x480 with ROI tracking")


def synthetic_camera(trials, seed):
    try:
        from jawgauge.vision import render
        from jawgauge.vision.camera import CameraModel
    except ImportError:
        print("synthetic camera: vision.render not available, skipped")
        return
    rng = np.random.default_rng(seed)
    for label, kw in (("jaw, default camera", {}), ("jaw + 6 clutter shapes", dict(clutter_shapes=6, clutter_seed=3)), ("jaw, 12-bit, blur 1.5", dict(bit_depth=12, blur_px=1.5))):
        cfg = render.RenderConfig(camera=CameraModel.ideal((640, 480)), **kw)
        fr = render.FrameRenderer(cfg)
        errs = {m: [] for m in METHODS}
        truth = rng.uniform(-30, 30, trials)
        for a in truth:
            img = fr.render(float(a), rng)
            expect = render.expected_image_angle_deg(float(a), cfg, "lower")
            for m, f in METHODS.items():
                errs[m].append(float(wrap_line_deg(f(img) - expect)))
        b = cfg.cramer_rao_sigma_deg("lower")
        cells = []
        for m, e in errs.items():
            e = np.asarray(e)
            ok = np.isfinite(e)
            rmse = float(np.sqrt(np.mean(e[ok] ** 2))) if ok.any() else float("nan")
            med = float(np.median(np.abs(e[ok]))) if ok.any() else float("nan")
            cells.append(f"{m} rmse {rmse:.5f} ({rmse / b:.2f}x) median|e| {med:.5f}, ok {ok.mean():.0%}")
        print(f"  {label:24s} bound {b:.5f} deg | " + " | ".join(cells))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="few trials, for a smoke run")
    ap.add_argument("--trials", type=int, help="frames per accuracy row (default 30, quick 6)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    trials = args.trials or (6 if args.quick else 30)
    print_sweeps(trials, args.seed)
    print()
    clean_rmse(12 if args.quick else 40, args.seed + 1)
    print()
    speed(20 if args.quick else 60, args.seed + 2)
    print()
    print("synthetic camera (vision.render), truth = expected_image_angle_deg, bound = RenderConfig.cramer_rao_sigma_deg:")
    synthetic_camera(trials, args.seed + 3)


if __name__ == "__main__":
    main()

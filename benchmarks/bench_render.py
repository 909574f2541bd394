"""Synthetic camera speed and exactness, beside a naive supersampling renderer.

For 640×480 and 1600×1200 frames (ideal camera, default geometry/noise) it
prints the milliseconds per frame of ``vision.render`` (edge tiles + erf
profile + closed-form motion blur) for: still jaw, still + noise, motion blur
at 100 °/s and 400 °/s over a 5 ms exposure, motion blur + noise; next to a
naive renderer that fills the silhouette's polygons (cv2.fillPoly, sub-pixel
vertices) on an 8× (1600×1200: 4×) canvas, area-downsamples, Gaussian-blurs
the result (cv2.GaussianBlur) and averages sub-frames (0.5 px apart at the tip)
for motion blur.

Exactness is the largest error of the noise-free edge position (px) on the
middle of the straight lower edge, read back by inverting the edge profile;
for motion blur the largest intensity difference (DN) against a 400-instant
time average of still renderings.

Times are CPU seconds of this process (``time.process_time``; the machine is
shared) and wall seconds, median over repetitions.

    python benchmarks/bench_render.py [--quick]
"""

from __future__ import annotations

import argparse
import math
import time

import cv2
import numpy as np
from scipy.special import erfcinv

from jawgauge.vision.camera import CameraModel
from jawgauge.vision.render import FrameRenderer, RenderConfig, edge_segment_px


def timed(fn, reps):
    fn()
    cpu, wall = [], []
    for _ in range(reps):
        c0, w0 = time.process_time(), time.perf_counter()
        fn()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return 1e3 * float(np.median(cpu)), 1e3 * float(np.median(wall))


class NaiveRenderer:
    """Baseline: the silhouette as polygons filled by cv2.fillPoly on an S× canvas, area-downsampled, blurred."""

    def __init__(self, config: RenderConfig, supersample: int):
        self.cfg = config
        self.S = supersample
        self.w, self.h = config.camera.image_size
        self.pivot = config.pivot_image_px()
        self.px_per_mm = 1.0 / config.mm_per_px_at_pivot()
        self.reach_px = FrameRenderer(config).reach_px
        g = config.geometry
        xc, rc = g.tip_circle
        s = g.taper_slope
        # body: lower edge, round tip (arc from the lower to the upper tangent point), upper edge (jaw frame, mm)
        a_lo = math.atan2(-1.0, s)  # direction from the tip centre to the lower tangent point
        arc = [(xc + rc * math.cos(t), rc * math.sin(t)) for t in np.linspace(a_lo, -a_lo, 64)]
        h0 = g.root_width_mm / 2
        self.body = np.array([(0.0, -h0)] + arc + [(0.0, h0)])
        t = np.linspace(0, 2 * math.pi, 256, endpoint=False)
        self.clevis = np.c_[g.clevis_radius_mm * np.cos(t), g.clevis_radius_mm * np.sin(t)]
        bg, jaw = config.levels_dn()
        self.bg, self.jaw = bg, jaw

    def coverage(self, angle_deg):
        a = math.radians(angle_deg)
        R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        S, shift = self.S, 8
        canvas = np.zeros((self.h * S, self.w * S), np.uint8)
        polys = []
        for poly in (self.body, self.clevis):
            p = poly @ R.T * self.px_per_mm
            # image coords of the supersampled canvas: pixel centre (i + 0.5)·S - 0.5
            x = (self.pivot[0] + p[:, 0] + 0.5) * S - 0.5
            y = (self.pivot[1] - p[:, 1] + 0.5) * S - 0.5
            polys.append(np.round(np.c_[x, y] * (1 << shift)).astype(np.int32))
        for poly in polys:  # one call each: a single call would XOR their overlap
            cv2.fillPoly(canvas, [poly], 255, lineType=cv2.LINE_8, shift=shift)
        small = cv2.resize(canvas, (self.w, self.h), interpolation=cv2.INTER_AREA)
        return small.astype(np.float32) / 255.0

    def mean_image(self, angle_deg, angles_during_exposure_deg=None, step_px=0.5):
        if angles_during_exposure_deg is None:
            cov = self.coverage(angle_deg)
        else:
            a0, a1 = angles_during_exposure_deg[0], angles_during_exposure_deg[-1]
            n = max(1, math.ceil(abs(math.radians(a1 - a0)) * self.reach_px / step_px))
            cov = np.mean([self.coverage(a0 + (k + 0.5) / n * (a1 - a0)) for k in range(n)], axis=0)
        if self.cfg.blur_px > 0:
            cov = cv2.GaussianBlur(cov, (0, 0), self.cfg.blur_px)
        return self.bg + (self.jaw - self.bg) * cov


def edge_error_px(mean, cfg, angle_deg):
    bg, jaw = cfg.levels_dn()
    cov = (mean.astype(np.float64) - bg) / (jaw - bg)
    with np.errstate(invalid="ignore", divide="ignore"):
        d_obs = math.sqrt(2.0) * cfg.effective_blur_px() * erfcinv(2.0 * cov)
    p = edge_segment_px(angle_deg, cfg, "lower")
    t = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
    n = np.array([-t[1], t[0]])
    yy, xx = np.mgrid[0 : mean.shape[0], 0 : mean.shape[1]].astype(np.float64)
    along = (xx - p[0, 0]) * t[0] + (yy - p[0, 1]) * t[1]
    dist = (xx - p[0, 0]) * n[0] + (yy - p[0, 1]) * n[1]
    L = np.linalg.norm(p[1] - p[0])
    sel = (np.abs(dist) < 0.3) & (along > 0.2 * L) & (along < 0.8 * L)
    # the edge position error at a pixel next to the edge: observed vs true distance (the baseline's profile
    # is not an erf of σ_eff, so only pixels within 0.3 px of the edge are read, where both profiles are linear)
    return float(np.max(np.abs(d_obs[sel] - dist[sel])))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, 640×480 baseline only")
    args = ap.parse_args(argv)
    reps = 5 if args.quick else 15
    exposure_s = 0.005
    angle = 12.0
    print(f"{'frame':>10} {'case':<28} {'render ms cpu/wall':>20} {'naive ms cpu/wall':>24} {'render err':>12} {'naive err':>12}")
    for size, focal in (((640, 480), 800.0), ((1600, 1200), 2000.0)):
        cfg = RenderConfig(camera=CameraModel.ideal(size, focal_px=focal), exposure_s=exposure_s)
        r = FrameRenderer(cfg)
        run_naive = not (args.quick and size[0] > 640)
        naive = NaiveRenderer(cfg, 8 if size[0] <= 640 else 4) if run_naive else None
        rng = np.random.default_rng(0)
        cases = [("still, noise-free", None, False), ("still + noise", None, True)]
        for speed in (100.0, 400.0):
            sweep = speed * exposure_s
            cases.append((f"blur {speed:.0f} deg/s", np.linspace(angle - sweep / 2, angle + sweep / 2, 17), False))
        cases.append(("blur 400 deg/s + noise", cases[-1][1], True))
        for name, sweep, noisy in cases:
            t_r = timed(lambda: r.render(angle, rng if noisy else None, angles_during_exposure_deg=sweep), reps)
            if naive is not None:
                def naive_frame():
                    m = naive.mean_image(angle, sweep)
                    if noisy:
                        read, gain = cfg.noise_params()
                        m = m + np.sqrt(np.maximum(m, 0) * gain + read**2) * rng.standard_normal(m.shape, dtype=np.float32)
                    return np.clip(np.rint(m), 0, 255).astype(np.uint8)
                t_n = timed(naive_frame, max(2, reps // 3))
                naive_txt = f"{t_n[0]:10.1f} /{t_n[1]:7.1f}"
            else:
                naive_txt = f"{'(skipped)':>18}"
            if sweep is None and not noisy:
                err_r = f"{edge_error_px(r.mean_image(angle), cfg, angle):.1e} px"
                err_n = f"{edge_error_px(naive.mean_image(angle), cfg, angle):.1e} px" if naive is not None else "-"
            elif sweep is not None and not noisy:
                ref = np.mean([r.mean_image(a) for a in sweep[0] + (np.arange(400) + 0.5) / 400 * (sweep[-1] - sweep[0])], axis=0)
                err_r = f"{np.abs(r.mean_image(angle, angles_during_exposure_deg=sweep) - ref).max():.2f} DN"
                err_n = f"{np.abs(naive.mean_image(angle, sweep) - ref).max():.2f} DN" if naive is not None else "-"
            else:
                err_r = err_n = ""
            print(f"{size[0]:>5}x{size[1]:<4} {name:<28} {t_r[0]:10.2f} /{t_r[1]:7.2f} {naive_txt:>24} {err_r:>12} {err_n:>12}")
        # what `simulate` pays per frame on top: the lossless PNG
        img = r.render(angle, rng, angles_during_exposure_deg=cases[2][1])
        t_png = timed(lambda: cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 1]), reps)
        print(f"{size[0]:>5}x{size[1]:<4} {'PNG encode (level 1)':<28} {t_png[0]:10.2f} /{t_png[1]:7.2f}")
    print("contrast 153 DN (8 bit); noise σ ≈ 1.8 DN; σ_eff = 0.85 px; motion blur reference: 400-instant average of still frames")


if __name__ == "__main__":
    main()

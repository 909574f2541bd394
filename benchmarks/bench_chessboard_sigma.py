"""What sigma misses on the real chessboard sides (issue 20, item 4): diagnostics behind docs/measure.md.

Three checks on OpenCV's 13 chessboard photos (../shared/data/opencv-chessboard-left),
each printed as RMS(error / sigma) with the reference's sigma added:

* ``blocks``: the lack-of-fit block length (12 px before; the default now follows
  ``lack_of_fit_block_px``), on the photos it was chosen on (left01-06) and on the rest;
* ``jpeg``: a clean straight edge of each side's geometry (its ROI, angle, levels, the
  JPEG block grid of the photo), with Gaussian noise, measured as it is and after a JPEG
  pass at the photos' own quality (50): how much the compression alone explains;
* ``halves``: the two halves of each measured stretch measured apart: do they agree
  within their sigmas? (a wobble of the edge on the stretch's scale makes them differ).

The block sweep sets ``fit_edge_profile``'s default (a diagnostic: measure has no option
for it). Usage: ``python benchmarks/bench_chessboard_sigma.py [blocks|jpeg|halves] [--step N]``.
"""

from __future__ import annotations

import argparse
import math

import cv2
import numpy as np
from scipy.special import ndtr

from jawgauge.validation import chessboard
from jawgauge.vision import profile
from jawgauge.vision.linefit import wrap_line_deg
from jawgauge.vision.measure import MeasureConfig, measure_image

CHOSEN_ON = ("left01", "left02", "left03", "left04", "left05", "left06")


def _config(case, roi=None, min_len=None):
    return MeasureConfig(roi_px=roi or case.roi_px, min_edge_length_px=min_len or chessboard.min_edge_length_px(case), track=False, keep_overlays=False)


def _rms(z) -> float:
    return float(np.sqrt(np.mean(np.square(z)))) if len(z) else float("nan")


def blocks(cases, images):
    for label, part in (("chosen on left01-06", True), ("reported, left07-14", False)):
        sel = [c for c in cases if any(p in c.image_path for p in CHOSEN_ON) == part]
        for block in (12.0, None):
            profile.fit_edge_profile.__kwdefaults__["block_px"] = block
            z, s = [], []
            for c in sel:
                m = measure_image(images(c), _config(c))
                if m.ok:
                    z.append(float(wrap_line_deg(m.angle_deg - c.reference_deg)) / math.hypot(m.sigma_deg, c.reference_sigma_deg))
                    s.append(m.sigma_deg)
            name = "12 px" if block else "lack_of_fit_block_px"
            print(f"blocks {name:21s} {label}: {len(z)} sides, RMS(e/s, ref added) {_rms(z):.2f}, median sigma {np.median(s):.4f} deg")
        profile.fit_edge_profile.__kwdefaults__["block_px"] = None


def jpeg(cases, images, noise_dn=3.0, quality=50, seed=1):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:480, 0:640].astype(float)
    out = {"as rendered": [], f"JPEG q{quality}": []}
    for c in cases:
        img = images(c)
        m = measure_image(img, _config(c))
        if not m.ok:
            continue
        (x0, y0), (x1, y1) = m.line_px
        x, y, w, h = c.roi_px
        roi = img[y:y + h, x:x + w].astype(float)
        lo, hi = np.percentile(roi, 5), np.percentile(roi, 95)
        a = math.atan2(y1 - y0, x1 - x0)
        d = (xx - x0) * -math.sin(a) + (yy - y0) * math.cos(a)
        near = np.abs(d) < 4
        side = 1.0 if img[near & (d > 1)].mean() > img[near & (d < -1)].mean() else -1.0
        clean = lo + (hi - lo) * ndtr(side * d / 0.85)
        truth = math.degrees(math.atan2(-(y1 - y0), x1 - x0))
        for name in out:
            syn = np.clip(clean + rng.normal(0, noise_dn, clean.shape), 0, 255).astype(np.uint8)
            if name != "as rendered":
                syn = cv2.imdecode(cv2.imencode(".jpg", syn, [cv2.IMWRITE_JPEG_QUALITY, quality])[1], cv2.IMREAD_GRAYSCALE)
            r = measure_image(syn, _config(c))
            if r.ok:
                out[name].append((float(wrap_line_deg(r.angle_deg - truth)), r.sigma_deg))
    for name, v in out.items():
        v = np.array(v)
        print(f"jpeg: clean edge of each side's geometry, {noise_dn:g} DN noise, {name:12s}: {len(v)} sides, "
              f"RMS error {_rms(v[:, 0]):.4f} deg, RMS(e/s) {_rms(v[:, 0] / v[:, 1]):.2f}")


def halves(cases, images):
    z, diff = [], []
    for c in cases:
        x, y, w, h = c.roi_px
        a, b = np.array(c.corners_px)
        along_x = abs(b[0] - a[0]) >= abs(b[1] - a[1])
        parts = ([(x, y, w // 2 + 1, h), (x + w // 2, y, w - w // 2, h)] if along_x else [(x, y, w, h // 2 + 1), (x, y + h // 2, w, h - h // 2)])
        ms = [measure_image(images(c), _config(c, r, max(5.0, 0.3 * c.usable_px))) for r in parts]
        if all(m.ok for m in ms):
            d = float(wrap_line_deg(ms[0].angle_deg - ms[1].angle_deg))
            z.append(d / math.hypot(ms[0].sigma_deg, ms[1].sigma_deg))
            diff.append(d)
    print(f"halves: {len(z)} sides, RMS(half - half) {_rms(diff):.3f} deg, RMS of it over its sigma {_rms(z):.2f} (1 if the edge were straight)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checks", nargs="*", default=["blocks", "jpeg", "halves"], choices=["blocks", "jpeg", "halves"])
    ap.add_argument("--step", type=int, default=1, help="every N-th side (default all 1085)")
    args = ap.parse_args(argv)
    folder = chessboard.chessboard_folder()
    if folder is None:
        print("../shared/data/opencv-chessboard-left not found, skipped")
        return
    cases = chessboard.edge_cases(folder)[::args.step]
    cache = {}

    def images(c):
        return cache.setdefault(c.image_path, cv2.imread(c.image_path, cv2.IMREAD_GRAYSCALE))

    print(f"{len(cases)} square sides of 13 OpenCV chessboard photos (640x480, JPEG quality 50)")
    for name in args.checks:
        {"blocks": blocks, "jpeg": jpeg, "halves": halves}[name](cases, images)


if __name__ == "__main__":
    main()

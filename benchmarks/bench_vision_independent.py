"""Vision accuracy on material our own renderer did not make.

    python benchmarks/bench_vision_independent.py [--quick] [--only NAME ...] [--cases N]

Frames come from jawgauge.validation (a polygon renderer with a defocus PSF,
textured and cluttered scenes, lossy encodings, the jaw over real photos)
and from real photographs (the sides of OpenCV's chessboard squares, against
a reference fitted to the board's corners). Per condition, side by side:
ours (measure_frames, default MeasureConfig() and edge="lower"), seed 001's
AVM and Canny + fitLine (both edge="lower"): RMSE against truth, its ratio to
the numeric Cramér–Rao bound, RMS(error / our sigma), median sigma, ok share,
bias, correlation of the error with the true angle, share of ok frames on
the wrong edge, the change from the lossless frames (encoded conditions),
and the most common failure reasons. The conditions and the scoring are
importable (jawgauge.validation.conditions / .scoring); this script prints.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core, as bench_vision does
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from jawgauge.validation import chessboard  # noqa: E402
from jawgauge.validation.conditions import render_condition, standard_conditions  # noqa: E402
from jawgauge.validation.scoring import MethodRun, score_cases, score_run  # noqa: E402
from jawgauge.vision.baselines import avm_angle, canny_fitline_angle  # noqa: E402
from jawgauge.vision.linefit import wrap_line_deg  # noqa: E402
from jawgauge.vision.measure import MeasureConfig, measure_frames, measure_image  # noqa: E402

cv2.setNumThreads(1)


def _ours(config):
    def run(frames, name):
        t0 = time.process_time()
        r = measure_frames(frames, config, show_progress=False)
        return MethodRun(name, r.angle_deg, r.sigma_deg, r.ok, r.reasons, r.line_px, time.process_time() - t0)
    return run


def _baseline(fn):
    def run(frames, name):
        t0 = time.process_time()
        res = [fn(img, edge="lower") for _, _, img in frames]
        ang = np.array([r.angle_deg for r in res])
        return MethodRun(name, ang, np.full(len(res), np.nan), np.isfinite(ang), tuple(r.reason for r in res),
                         np.array([r.line_px for r in res]), time.process_time() - t0)
    return run


METHODS = (
    ("ours", "auto", _ours(MeasureConfig())),
    ("ours lower", "lower", _ours(MeasureConfig(edge="lower"))),
    ("ours axis", "axis", _ours(MeasureConfig(edge="axis"))),
    ("AVM", "lower", _baseline(avm_angle)),
    ("Canny+fitLine", "lower", _baseline(canny_fitline_angle)),
)


def _f(v, spec):
    if isinstance(v, (int, float)) and math.isfinite(v):
        return format(v, spec)
    width = "".join(ch for ch in spec.split(".")[0] if ch.isdigit())
    return "-".rjust(int(width) if width else 1)


def _reasons(top):
    return "; ".join(f"{n}x {r[:70]}" for r, n in top) if top else ""


def print_condition(rc, cache_runs):
    c, b = rc.condition, rc.bound
    print(f"== {c.name}: {c.description}; {len(rc.frames)} frames")
    print(f"   bound (numeric CRB, RMS over {len(b.samples)} angles): lower {b.lower_deg:.5f} deg, upper {b.upper_deg:.5f} deg, "
          f"axis {b.axis_deg:.5f} deg; straight part used {np.mean([s.lower_length_px for s in b.samples]):.0f} px")
    print(f"   {'method':14s} {'edge':5s} {'rmse':>9s} {'xbound':>8s} {'rms(e/s)':>8s} {'med sig':>8s} {'ok':>5s} {'bias':>9s} "
          f"{'corr':>5s} {'wrong':>5s} {'vs lossless':>11s}  failures")
    for name, edge, fn in METHODS:
        run = fn(rc.frames, name)
        ref = None
        if rc.lossless is not None:
            key = (c.source_key, name)
            if key not in cache_runs:
                cache_runs[key] = fn(rc.lossless, name)
            ref = cache_runs[key]
        elif c.encoding is None:
            cache_runs[(c.source_key, name)] = run
        s = score_run(run, rc.truth, edge=edge, bound_deg=b.edge_deg("lower"), reference=ref)
        if s.target != "lower":  # the bound of the edge the method was scored on
            s = score_run(run, rc.truth, edge=edge, bound_deg=b.edge_deg(s.target), reference=ref)
        print(f"   {name:14s} {s.target:5s} {_f(s.rmse_deg, '9.5f')} {_f(s.ratio, '8.1f')} {_f(s.rms_z, '8.1f')} "
              f"{_f(s.median_sigma_deg, '8.5f')} {s.ok_share:5.0%} {_f(s.bias_deg, '+9.5f')} {_f(s.corr_angle, '+5.2f')} "
              f"{_f(s.wrong_edge_share, '5.0%')} {_f(s.rms_vs_reference_deg, '11.5f')}  {_reasons(s.top_reasons)}")
    print()


def print_chessboard(n_cases):
    folder = chessboard.chessboard_folder()
    if folder is None:
        print("== real chessboard edges: ../shared/data/opencv-chessboard-left not found, skipped")
        return
    cases = chessboard.edge_cases(folder)
    if n_cases and n_cases < len(cases):
        pick = np.unique(np.round(np.linspace(0, len(cases) - 1, n_cases)).astype(int))
        cases = tuple(cases[i] for i in pick)
    ref = np.array([c.reference_deg for c in cases])
    chord = np.array([c.chord_deg for c in cases])
    d = (chord - ref + 90.0) % 180.0 - 90.0
    print(f"== real chessboard edges: {len(cases)} square sides in 13 OpenCV photos (640x480 JPEG), "
          f"sides {np.median([c.length_px for c in cases]):.0f} px (ROI holds the middle {np.median([c.usable_px for c in cases]):.0f} px)")
    print(f"   reference: row/column line of sub-pixel corners fitted after undistortion; RMS reference sigma "
          f"{np.sqrt(np.mean(np.square([c.reference_sigma_deg for c in cases]))):.4f} deg; chord between the two corners vs reference: "
          f"RMS {np.sqrt(np.mean(d ** 2)):.4f} deg (chord sigma {np.median([c.chord_sigma_deg for c in cases]):.4f} deg)")
    print("   ours: MeasureConfig(roi_px=case ROI, min_edge_length_px=60 % of the usable length, track=False); "
          "baselines with roi_px=ROI")
    print(f"   {'method':14s} {'rmse':>9s} {'ref sig':>8s} {'rms(e/s)':>8s} {'e/s+ref':>8s} {'med sig':>8s} {'ok':>5s} {'bias':>9s} {'med|e|':>8s}  failures")
    rows = {}
    t0 = time.process_time()
    res = [measure_image(cv2.imread(c.image_path, cv2.IMREAD_GRAYSCALE),
                         MeasureConfig(roi_px=c.roi_px, min_edge_length_px=chessboard.min_edge_length_px(c), track=False, keep_overlays=False))
           for c in cases]
    rows["ours"] = ([m.angle_deg for m in res], [m.sigma_deg for m in res], [m.ok for m in res], [m.reason for m in res])
    for name, fn in (("AVM", avm_angle), ("Canny+fitLine", canny_fitline_angle)):
        out = [fn(cv2.imread(c.image_path, cv2.IMREAD_GRAYSCALE), roi_px=c.roi_px) for c in cases]
        a = [r.angle_deg for r in out]
        rows[name] = (a, [np.nan] * len(a), list(np.isfinite(a)), [r.reason for r in out])
    del t0
    for name, (a, s, ok, why) in rows.items():
        sc = score_cases(name, a, s, ok, why, cases)
        print(f"   {name:14s} {_f(sc.rmse_deg, '9.4f')} {_f(sc.reference_sigma_deg, '8.4f')} {_f(sc.rms_z_own, '8.1f')} "
              f"{_f(sc.rms_z_both, '8.1f')} {_f(sc.median_sigma_deg, '8.4f')} {sc.ok_share:5.0%} {_f(sc.bias_deg, '+9.4f')} "
              f"{_f(sc.median_abs_deg, '8.4f')}  {_reasons(sc.top_reasons)}")
    # the lack-of-fit block rule was chosen looking at photos 01-06 only; 07-14 are reported on
    photo = np.array([Path(c.image_path).stem for c in cases])
    for label, part in (("chosen on left01-06", photo <= "left06"), ("reported, left07-14", photo > "left06")):
        pick = [i for i in np.flatnonzero(part) if res[i].ok]
        if not pick:
            print(f"   ours, {label}: no ok side among the cases measured")
            continue
        e = np.array([float(wrap_line_deg(res[i].angle_deg - cases[i].reference_deg)) for i in pick])
        s_own = np.array([res[i].sigma_deg for i in pick])
        s_ref = np.array([cases[i].reference_sigma_deg for i in pick])
        print(f"   ours, {label}: {len(pick)} sides, rms(e/s) {np.sqrt(np.mean((e / s_own) ** 2)):.2f}, "
              f"e/s+ref {np.sqrt(np.mean(e ** 2 / (s_own ** 2 + s_ref ** 2))):.2f}")
    print()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="24 frames per condition, 2 bound samples, 150 chessboard edges")
    ap.add_argument("--only", nargs="*", help="run only the conditions whose names contain one of these words")
    ap.add_argument("--cases", type=int, help="chessboard edges to measure (default: all, quick 150)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    conds = standard_conditions(quick=args.quick)
    if args.only:
        conds = tuple(c for c in conds if any(w.lower() in c.name.lower() for w in args.only))
    print(f"jawgauge vision on independent material (jawgauge.validation), {'quick' if args.quick else 'full'} run; "
          f"one core; load average {os.getloadavg()[0]:.1f}")
    print("columns: rmse (deg) against truth | xbound = rmse / numeric CRB | rms(e/s) = RMS(error / own sigma) | med sig = median own "
          "sigma (deg) | ok share | bias (deg) | corr = correlation of the error with the true angle | wrong = ok frames on the other "
          "edge or on neither | vs lossless = RMS change from the same method on the lossless frames")
    print()
    cache, runs = {}, {}
    for c in conds:
        print_condition(render_condition(c, cache), runs)
    if not args.only or any("chess" in w.lower() for w in args.only):
        print_chessboard(args.cases if args.cases is not None else (150 if args.quick else 0))
    print(f"total {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()

"""Tests of the independent test material itself (jawgauge.validation): the
renderer's truth, the Cramér–Rao reference, the chessboard references, the
lossy round trips, determinism. Not of the vision's accuracy.

Tolerances come from the physics of each check (sampling steps, noise,
published precisions), stated beside each.
"""

from __future__ import annotations

import doctest
import importlib
import math
import pkgutil
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from jawgauge.validation import chessboard, crb, lossy, polyrender, scoring
from jawgauge.validation.composite import composite_bounds, composite_expected
from jawgauge.validation.conditions import clean_scene, render_condition, standard_conditions
from jawgauge.validation.polyrender import PSF, JawBar, bar_mask, disc, rectangle, render_expected, sweep, truth_table

REPO = Path(__file__).resolve().parents[1]
CHESS = chessboard.chessboard_folder(REPO)
needs_chess = pytest.mark.skipif(CHESS is None, reason="../shared/data/opencv-chessboard-left is absent (not part of the project)")
SMALL = clean_scene(size_px=(320, 240), bar=JawBar(150.0, 35.0, 25.0, 24.0), read_noise_dn=2.0)  # half size, for slow checks


@pytest.fixture(scope="module")
def cases():
    return chessboard.edge_cases(CHESS)

SCENE = clean_scene(read_noise_dn=0.0, gain_dn_per_e=0.0)


def _validation_modules():
    pkg = importlib.import_module("jawgauge.validation")
    return ["jawgauge.validation"] + [f"jawgauge.validation.{m.name}" for m in pkgutil.iter_modules(pkg.__path__)]


@pytest.mark.parametrize("name", _validation_modules())
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0


def test_no_code_from_the_project_renderer():
    # the material must not share a method (or a mistake) with what it tests: no import of vision
    for path in (REPO / "validation").glob("*.py"):
        imports = [line for line in path.read_text().splitlines() if line.lstrip().startswith(("import ", "from "))]
        assert not any("vision" in line for line in imports), path


# ----------------------------------------------------------------------------- rasterisation truth
def _column_crossings(mask, crop, ss, seg):
    """Per sample column: the edge's row from the supersampled mask (the boundary between
    the last bar sample and the first background sample below it), against the geometric line."""
    x0, y0, w, h = crop
    (xa, ya), (xb, yb) = seg
    xs = x0 + (np.arange(w * ss) + 0.5) / ss - 0.5
    use = (xs > min(xa, xb) + 12) & (xs < max(xa, xb) - 12)
    errs, cols = [], []
    for j in np.flatnonzero(use):
        yline = ya + (xs[j] - xa) * (yb - ya) / (xb - xa)
        i0 = int(round((yline - y0 + 0.5) * ss - 0.5))
        col = mask[i0 - 24:i0 + 24, j].astype(int)
        step = np.flatnonzero(np.diff(col) == -1)  # bar (1) above, background (0) below
        assert len(step) == 1, "one crossing per column"
        y_cross = y0 + (i0 - 24 + step[0] + 1) / ss - 0.5
        errs.append(y_cross - yline)
        cols.append(xs[j])
    return np.array(cols), np.array(errs)


@pytest.mark.parametrize("theta", [12.3, -27.1])
def test_supersampled_mask_is_exact_centre_sampling(theta):
    # every sample is inside exactly when its centre is: the crossing row of each column lies
    # within half a sample (1/32 px) of the geometric edge, and on average on it
    ss = 16
    seg = SCENE.edge_segment_px(theta, "lower")
    lo, hi = np.floor(seg.min(axis=0)).astype(int) - 30, np.ceil(seg.max(axis=0)).astype(int) + 30
    crop = (int(lo[0]), int(lo[1]), int(hi[0] - lo[0]), int(hi[1] - lo[1]))
    mask = bar_mask(SCENE, theta, crop, ss)
    x, e = _column_crossings(mask, crop, ss, seg)
    assert len(e) > 1000
    assert np.all(np.abs(e) <= 0.5 / ss + 1e-9)
    # uniform quantisation: mean 0 within 4 standard errors, slope 0 within 4 standard errors
    se = (1.0 / ss) / math.sqrt(12 * len(e))
    assert abs(e.mean()) < 4 * se
    slope = np.polyfit(x, e, 1)[0]
    assert abs(slope) < 4 * se * math.sqrt(12) / (x.max() - x.min())


def test_tiles_match_the_whole_supersampled_grid():
    # only tiles a boundary crosses are supersampled; the rest must be uniform indeed
    crop = (150, 100, 400, 300)
    k = SCENE.psf_oversample
    alpha = polyrender.alpha_grid(SCENE, crop, [12.3])
    full = bar_mask(SCENE, 12.3, crop)
    ref = cv2.resize(full.astype(np.float32), (crop[2] * k, crop[3] * k), interpolation=cv2.INTER_AREA)
    assert np.array_equal(alpha, ref)


def _column_sum_edge(img, scene, theta, edge, lo, hi, half=9, trim=25):
    """Edge row per pixel column from the column sum of the coverage: exact for a straight
    edge under any symmetric blur (the sum over a column strip of a straight step is its
    position at the column's centre). Returns the fitted angle, offset at the middle and residuals."""
    (xa, ya), (xb, yb) = scene.edge_segment_px(theta, edge)
    xs, ys = [], []
    for x in range(int(min(xa, xb)) + trim, int(max(xa, xb)) - trim):
        yc = ya + (x - xa) * (yb - ya) / (xb - xa)
        r0, r1 = int(yc) - half, int(yc) + half
        cov = 1.0 - (img[r0:r1 + 1, x] - lo) / (hi - lo)  # bar coverage
        ys.append(r0 - 0.5 + cov.sum() if edge == "lower" else r1 + 0.5 - cov.sum())
        xs.append(x)
    xs, ys = np.array(xs, float), np.array(ys)
    p = np.polyfit(xs, ys, 1)
    res = ys - np.polyval(p, xs)
    xm = 0.5 * (xa + xb)
    return math.degrees(math.atan(-p[0])), np.polyval(p, xm) - (ya + (xm - xa) * (yb - ya) / (xb - xa)), res, xs


@pytest.mark.parametrize("psf", [PSF(0.0, 0.0), PSF.from_rms(1.2)])
@pytest.mark.parametrize("edge", ["lower", "upper"])
def test_rendered_edge_lies_where_the_geometry_says(psf, edge):
    # noise-free renders, with and without blur: the edge found by column sums lies on the
    # geometric line; its angle agrees with the truth table within 4 standard errors of the fit,
    # and the residual scatter is below the worst 16x area quantisation (1/(2*16) px)
    theta = 12.3
    scene = replace(SCENE, psf=psf)
    img = render_expected(scene, theta)
    ang, off, res, xs = _column_sum_edge(img, scene, theta, edge, scene.bar_dn, scene.background_dn)
    truth = float(truth_table(scene, [theta]).edge_deg(edge)[0])
    se = math.degrees(res.std() * math.sqrt(12.0 / len(xs)) / (xs.max() - xs.min()))
    assert res.std() < 0.5 / scene.supersample
    assert abs(ang - truth) < 4 * se + 1e-6
    assert abs(off) < 4 * res.std() / math.sqrt(len(xs)) + 1e-6


def test_16x_and_32x_supersampling_agree():
    # the 16x edge differs from the 32x one by the 16x quantisation only: well inside the
    # residual scatter of the 16x render, and its angle within the two fits' standard errors
    theta = -27.1
    fits = []
    for ss in (16, 32):
        scene = replace(SCENE, supersample=ss)
        img = render_expected(scene, theta)
        fits.append((_column_sum_edge(img, scene, theta, "lower", scene.bar_dn, scene.background_dn), img))
    (a16, o16, r16, xs), img16 = fits[0]
    (a32, o32, r32, _), img32 = fits[1]
    se = math.degrees(math.hypot(r16.std(), r32.std()) * math.sqrt(12.0 / len(xs)) / (xs.max() - xs.min()))
    assert abs(a16 - a32) < 4 * se + 1e-6
    assert abs(o16 - o32) < 4 * math.hypot(r16.std(), r32.std()) / math.sqrt(len(xs)) + 1e-6
    # per pixel: a sample row moves a pixel's coverage by at most 1/16 of the contrast before the
    # blur, which spreads it over ~2 pi rms^2 px^2 (4x allowed for neighbours adding up)
    rms = SCENE.psf.rms_px
    assert np.max(np.abs(img16 - img32)) < 4 * SCENE.contrast_dn / 16 / (2 * math.pi * rms**2)


def test_psf_grid_converges():
    # the PSF is applied on a 4x grid of the 16x coverage; an 8x grid changes the blur only by
    # the grid cells' own box (variance 2 (1/12) (1/16 - 1/64) px^2, ~0.3 % of 1.2 px): well
    # under a DN per pixel, and the edge's angle not at all beyond the fits' standard errors
    theta = 12.3
    imgs = [render_expected(replace(SCENE, psf_oversample=k), theta) for k in (4, 8)]
    assert np.max(np.abs(imgs[0] - imgs[1])) < 0.5
    (a4, _, r4, xs), (a8, _, r8, _) = (_column_sum_edge(i, SCENE, theta, "lower", SCENE.bar_dn, SCENE.background_dn) for i in imgs)
    se = math.degrees(math.hypot(r4.std(), r8.std()) * math.sqrt(12.0 / len(xs)) / (xs.max() - xs.min()))
    assert abs(a4 - a8) < 4 * se + 1e-6


def test_motion_blur_is_the_mean_of_its_sub_exposures_and_truth_is_mid_exposure():
    theta, motion = 12.3, 3.0
    scene = replace(SMALL, read_noise_dn=0.0, gain_dn_per_e=0.0)
    blurred = render_expected(scene, theta, motion_deg=motion)
    angles = polyrender.sub_angles(scene, theta, motion)
    mean = np.mean([render_expected(scene, float(a)) for a in angles], axis=0)
    assert np.max(np.abs(blurred - mean)) < 1e-3  # linear: same coverage average, float32 rounding
    # the column sums of the blurred image are the mean of the sub-exposures' edge lines, itself a
    # line of slope mean(-tan(phi + delta)): the mid-exposure angle plus the known second-order term
    # (about |tan phi| sec^2 phi var(delta)), which the fit must reproduce to its standard error
    ang, _, res, xs = _column_sum_edge(blurred, scene, theta, "lower", scene.bar_dn, scene.background_dn, half=12, trim=15)
    truth = float(truth_table(scene, [theta], motion_deg=motion).lower_deg[0])
    delta = np.radians(angles - theta)
    expected = math.degrees(math.atan(np.mean(np.tan(math.radians(truth) + delta))))
    se = math.degrees(res.std() * math.sqrt(12.0 / len(xs)) / (xs.max() - xs.min()))
    assert abs(expected - truth) > 10 * se  # the term is resolved, so the check has teeth
    assert abs(ang - expected) < 4 * se + 2e-4  # 2e-4 deg: the static render's own truth error (16x)
    # sub-exposures close enough that the tip moves under half a blur width between them
    step = scene.bar.reach_px * math.radians(motion) / len(angles)
    assert step <= 0.5 * scene.psf.rms_px


def test_static_shape_area_and_levels():
    # a rectangle drawn behind (no bar in it, no blur): its pixel-summed area is its geometric area
    scene = replace(SCENE, psf=PSF(0.0, 0.0), shapes=(rectangle("box", (520.3, 80.6), (70.0, 50.0), 20.0, angle_deg=17.0),))
    img = render_expected(scene, 30.0)
    region = img[20:145, 460:585]
    area = np.sum((scene.background_dn - region) / (scene.background_dn - 20.0))
    # exact centre sampling: each of the ~240 * 16 sample columns along the outline is off by a
    # uniform +-half sample (1/256 px^2): about 0.07 px^2 in all, 0.5 allowed (worst case 15)
    assert abs(area - 3500.0) < 0.5


def test_truth_table_relations():
    scene = clean_scene(pivot_px=(320.0, 400.0), bar=JawBar(260.0, 70.0, 50.0, 48.0))
    a = np.linspace(0.0, 180.0, 19) + 0.0123
    t = truth_table(scene, a)
    tap = scene.bar.taper_deg
    np.testing.assert_allclose(polyrender.wrap_line_deg(t.lower_deg - t.upper_deg), 2 * tap, atol=1e-9)
    np.testing.assert_allclose(t.axis_deg, polyrender.wrap_line_deg(a), atol=1e-12)
    assert np.all((t.lower_deg > -90) & (t.lower_deg <= 90))
    # the jaw's lower edge is lower on screen while the axis points right, upper past 90 deg
    assert np.all(t.lower_on_screen[a < 89]) and not np.any(t.lower_on_screen[a > 91])
    # the segments' own directions agree with the stated orientations
    for i in range(len(a)):
        d = t.lower_px[i, 1] - t.lower_px[i, 0]
        assert abs(polyrender.wrap_line_deg(math.degrees(math.atan2(-d[1], d[0])) - t.lower_deg[i])) < 1e-9


def test_bar_leaving_the_frame_is_refused():
    with pytest.raises(ValueError, match="leaves"):
        next(sweep(clean_scene(), [0.0, 95.0]))


# ----------------------------------------------------------------------------- Cramér–Rao reference
@pytest.mark.parametrize("sigma_px", [0.8, 1.6])
def test_bound_agrees_with_design_formula(sigma_px):
    # flat background, Gaussian PSF, Gaussian noise: docs/measure.md's sqrt(12) sigma_x / L^1.5 with
    # sigma_x = 1.88 (sigma / A) sqrt(sigma_b); sigma_b includes the pixel's box (1/12 px^2),
    # sigma the rounding (1/12 DN^2), L the length of the band used. Within 10 %.
    scene = replace(SCENE, psf=PSF(0.0, sigma_px), read_noise_dn=2.0, gain_dn_per_e=0.0)
    b = crb.edge_bounds(scene, 12.3)
    noise = math.sqrt(4.0 + 1.0 / 12.0)
    blur = math.sqrt(sigma_px**2 + 1.0 / 12.0)
    for edge in ("lower", "upper"):
        formula = crb.design_bound_deg(scene.contrast_dn, noise, blur, getattr(b, f"{edge}_length_px"))
        assert abs(b.edge_deg(edge) / formula - 1.0) < 0.10
    # two independent edges of equal information: the axis bound is 1/sqrt(2) of one edge's
    assert abs(b.axis_deg / (b.lower_deg / math.sqrt(2.0)) - 1.0) < 0.03


def test_bound_scales_with_noise_and_contrast():
    base = replace(SCENE, read_noise_dn=3.0, gain_dn_per_e=0.0)
    b1 = crb.edge_bounds(base, 12.3).lower_deg
    b2 = crb.edge_bounds(replace(base, read_noise_dn=6.0), 12.3).lower_deg
    assert abs(b2 / b1 - math.sqrt((36 + 1 / 12) / (9 + 1 / 12))) < 1e-3  # variance 6^2 + 1/12 vs 3^2 + 1/12
    b3 = crb.edge_bounds(replace(base, bar_dn=130.0), 12.3).lower_deg  # contrast 80 instead of 160
    assert abs(b3 / b1 - 2.0) < 0.01


def test_composite_bound_over_a_flat_photo_equals_the_renderer_bound():
    scene = clean_scene()
    flat = np.full((480, 640), scene.background_dn)
    a, b = composite_bounds(flat, scene, 12.3), crb.edge_bounds(scene, 12.3)
    assert abs(a.lower_deg / b.lower_deg - 1) < 1e-3 and abs(a.axis_deg / b.axis_deg - 1) < 1e-3
    np.testing.assert_allclose(composite_expected(flat, scene, 12.3), render_expected(scene, 12.3), atol=1e-3)


def test_band_leaves_out_crossings_and_the_clevis():
    scene = clean_scene(shapes=(disc("object", (380.0, 240.0), 80.0, 15.0),))
    crop = (0, 0, 640, 480)
    mask, length = crb.band_mask(scene, 0.0123, "lower", crop, other_segments=crb.shape_segments(scene))
    yy, xx = np.nonzero(mask)
    clear = scene.psf.radius_px() + 1.5
    # no band pixel near the object's rim or the clevis
    assert np.all(np.abs(np.hypot(xx - 380.0, yy - 240.0) - 80.0) > clear)
    assert np.all(np.hypot(xx - scene.pivot_px[0], yy - scene.pivot_px[1]) - scene.bar.clevis_radius_px > clear - 1e-9)
    x0, x1 = scene.bar.straight_range_px()
    assert length < (x1 - x0) - 2 * clear


def test_motion_bound_is_wider_than_the_static_one():
    s = crb.edge_bounds(SMALL, 12.3)
    m = crb.edge_bounds(SMALL, 12.3, motion_deg=1.5)
    assert m.lower_deg > s.lower_deg


# ----------------------------------------------------------------------------- real chessboard edges
@needs_chess
def test_undistortion_straightens_the_rows():
    # with the published intrinsics the corners lie on straight rows and columns to the corner
    # detector's precision (~0.1 px in these 640x480 JPEGs); without, the lens bends them
    k, d = chessboard.load_intrinsics(CHESS / "left_intrinsics.yml")
    for path in sorted(CHESS.glob("left*.jpg")):
        fit = chessboard.fit_board(path, k, d)
        assert fit is not None, path
        assert fit.scatter_px < 0.25
        assert fit.scatter_px < 0.5 * fit.scatter_distorted_px


@needs_chess
def test_chord_agrees_with_the_line_fitted_without_its_corners(cases):
    # chord and the leave-two-out line use disjoint corners: their difference over its stated
    # sigma must look like unit-variance noise (RMS near 1, no outliers past 5 sigma)
    assert len(cases) > 500
    d = np.array([polyrender.wrap_line_deg(c.chord_deg - c.loo_deg) for c in cases])
    s = np.array([math.hypot(c.chord_sigma_deg, c.loo_sigma_deg) for c in cases])
    z = d / s
    assert 0.7 < math.sqrt(np.mean(z**2)) < 1.3
    assert np.max(np.abs(z)) < 5.0
    # the reference (all corners) is several times sharper than the chord
    assert np.median([c.chord_sigma_deg / c.reference_sigma_deg for c in cases]) > 4.0


@needs_chess
def test_rois_hold_the_side_and_nothing_else(cases):
    for c in cases[::7]:
        x, y, w, h = c.roi_px
        a, b = np.array(c.corners_px)
        mid = 0.5 * (a + b)
        assert x <= mid[0] <= x + w - 1 and y <= mid[1] <= y + h - 1
        for p in (a, b):  # the X-junctions stay out
            dx = max(x - p[0], 0.0, p[0] - (x + w - 1))
            dy = max(y - p[1], 0.0, p[1] - (y + h - 1))
            assert math.hypot(dx, dy) >= 3.0
        assert 0 <= x and 0 <= y and x + w <= 640 and y + h <= 480
        assert c.usable_px >= 10.0 and 0.0 < c.reference_sigma_deg < 0.2


# ----------------------------------------------------------------------------- lossy round trips
def _frames(n=3, seed=1):
    return list(sweep(clean_scene(), np.linspace(-5, 5, n), seed=seed))


def test_jpeg_error_grows_as_quality_falls():
    frames = _frames(2)
    errs = []
    for q in (95, 85, 75):
        back = list(lossy.jpeg_frames(frames, q))
        assert [(n, t) for n, t, _ in back] == [(n, t) for n, t, _ in frames]
        errs.append(np.mean([np.abs(b.astype(int) - a.astype(int)).mean() for (_, _, a), (_, _, b) in zip(frames, back)]))
        assert back[0][2].dtype == np.uint8 and back[0][2].shape == frames[0][2].shape
    assert 0 < errs[0] < errs[1] < errs[2] < 6.0


def test_video_roundtrip_for_every_writable_codec():
    codecs = lossy.writable_fourccs(("mp4v", "avc1"))
    assert set(codecs) <= {"mp4v", "avc1"}
    if not codecs:
        pytest.skip("this OpenCV writes neither mp4v nor avc1")
    frames = _frames(4)
    for cc in codecs:
        back = lossy.video_roundtrip(frames, cc)
        assert [(n, t) for n, t, _ in back] == [(n, t) for n, t, _ in frames]
        err = [np.abs(b.astype(int) - a.astype(int)).mean() for (_, _, a), (_, _, b) in zip(frames, back)]
        assert 0 < max(err) < 6.0  # lossy, but the same picture
    with pytest.raises(RuntimeError):
        lossy.video_roundtrip(frames, "ZZZZ")


# ----------------------------------------------------------------------------- determinism, scoring
def test_same_seed_same_frames():
    a, b, c = _frames(2, seed=5), _frames(2, seed=5), _frames(2, seed=6)
    assert all(np.array_equal(x[2], y[2]) for x, y in zip(a, b))
    assert not np.array_equal(a[0][2], c[0][2])
    # the noise has the stated size: read 2 DN and shot gain*S about the expected image
    exp = render_expected(clean_scene(), -5.0)
    r = a[0][2].astype(float) - exp
    bg = exp > 200
    want = math.sqrt(4.0 + 0.005 * 210.0 + 1 / 12)
    assert abs(r[bg].std() / want - 1.0) < 0.05


def test_scoring_catches_the_other_edge():
    t = truth_table(SCENE, np.linspace(-20, 20, 5))
    wrong = scoring.MethodRun("upper", t.upper_deg, np.full(5, 0.01), np.ones(5, bool), ("",) * 5, t.upper_px)
    s = scoring.score_run(wrong, t, edge="lower", bound_deg=0.002)
    assert s.target == "lower" and s.wrong_edge_share == 1.0
    assert abs(s.rmse_deg - 2 * SCENE.bar.taper_deg) < 1e-9
    auto = scoring.score_run(wrong, t, edge="auto")
    assert auto.target == "upper" and auto.rmse_deg < 1e-9 and auto.wrong_edge_share == 0.0


def test_conditions_render_and_share_frames():
    conds = [replace(c, angles_deg=c.angles_deg[:3], bound_samples=1)
             for c in standard_conditions(quick=True, fourccs=(), photo=None) if c.name in ("clean", "jpeg q85")]
    cache = {}
    clean, jpeg = (render_condition(c, cache) for c in conds)
    assert jpeg.lossless is clean.frames and len(jpeg.frames) == len(clean.frames) == len(clean.truth)
    assert clean.bound.lower_deg > 0 and jpeg.bound is clean.bound

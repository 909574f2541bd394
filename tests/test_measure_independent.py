"""The measurement on frames our own renderer did not make (jawgauge.validation's polygon
renderer: a defocus PSF, lighting, static scene edges, objects behind the jaw).

Tolerances come from the numeric Cramér–Rao bound of each condition and from the
statistics of ``n`` frames: an RMS over ``n`` errors is known to about
``1/sqrt(2 n)``, so the allowances below are two of those beyond each target.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from scipy.special import erf

from jawgauge.validation import chessboard
from jawgauge.validation.conditions import render_condition, standard_conditions
from jawgauge.validation.scoring import MethodRun, score_run
from jawgauge.vision.linefit import wrap_line_deg
from jawgauge.vision.measure import MeasureConfig, measure_frames, measure_image

CONDITIONS = {c.name: c for c in standard_conditions(quick=True, photo=None)}


def _score(name, edge="lower"):
    rc = render_condition(CONDITIONS[name])
    r = measure_frames(rc.frames, MeasureConfig(edge=edge), show_progress=False)
    run = MethodRun("ours", r.angle_deg, r.sigma_deg, r.ok, r.reasons, r.line_px)
    s = score_run(run, rc.truth, edge=edge, bound_deg=rc.bound.edge_deg(edge if edge in ("lower", "upper", "axis") else "lower"))
    return rc, r, s


def _slack(n: int) -> float:
    """Two standard errors of an RMS over ``n`` frames, relative."""
    return 2.0 / math.sqrt(2.0 * n)


@pytest.mark.parametrize("name", ["clean", "static distractors"])
def test_at_the_bound_with_an_honest_sigma_and_never_a_static_edge(name):
    rc, r, s = _score(name)
    n = len(rc.frames)
    assert s.ok_share == 1.0, r.reasons
    assert s.wrong_edge_share == 0.0  # the table edge, servo body and pole never win
    assert s.ratio <= 1.5 * (1 + _slack(n)), s
    assert 0.8 * (1 - _slack(n)) <= s.rms_z <= 1.25 * (1 + _slack(n)), s


def test_a_dark_object_behind_the_jaw_flips_the_contrast_and_the_frame_is_kept():
    rc, r, s = _score("dark object behind")
    n = len(rc.frames)
    assert s.ok_share >= 0.9, r.reasons
    assert s.wrong_edge_share == 0.0
    assert s.rms_z <= 1.25 * (1 + _slack(n)), s  # imprecise there, never overconfident


def test_a_sweep_past_90_deg_stays_on_one_side_and_continuous():
    rc, r, s = _score("sweep 0-180 deg")
    assert s.ok_share == 1.0 and s.wrong_edge_share == 0.0, r.reasons
    # theta follows the jaw over the whole half turn, continuous through +-90 deg
    truth = rc.truth.jaw_deg - rc.truth.jaw_deg[0]
    assert np.ptp(truth) > 170
    dev = r.theta_deg - truth
    assert np.max(np.abs(dev - dev.mean())) < 10 * np.max(r.sigma_deg) + 0.01


def test_the_axis_has_root_two_less_noise_and_a_constant_taper():
    rc, r, s = _score("clean", edge="axis")
    n = len(rc.frames)
    assert s.ok_share == 1.0 and s.wrong_edge_share == 0.0
    assert s.ratio <= 1.5 * (1 + _slack(n)), s
    assert 0.8 * (1 - _slack(n)) <= s.rms_z <= 1.25 * (1 + _slack(n)), s
    # the taper: the angle between the sides (the truth's taper_deg is each side's angle to
    # the axis), the same in every frame to its noise
    taper_sigma = 2.0 * np.median(r.sigma_deg)  # σ(a - b) = 2 σ((a + b) / 2)
    assert abs(np.mean(r.taper_deg) - 2.0 * rc.truth.taper_deg) < 5 * taper_sigma / math.sqrt(n) + 2e-3
    assert np.std(r.taper_deg, ddof=1) < 1.5 * taper_sigma


def test_an_edge_of_pieces_too_short_for_the_profile_keeps_its_edge_points_line():
    # a dashed edge: gap-free pieces of 3 px, each less than four blur widths once trimmed,
    # leave the pixel-profile fit no stretch (the old code returned a bare None there, which
    # its caller unpacked into two values); the edge points' line stands
    from jawgauge.vision.linefit import fit_line
    from jawgauge.vision.segments import Segment
    from jawgauge.vision.tracking import refine_line

    y, x = np.mgrid[0:40, 0:80]
    img = (0.2 + 0.5 * 0.5 * (1 + erf((y - 20.3) / (1.2 * np.sqrt(2))))).astype(np.float32)
    xs = np.arange(10.0, 70.0)
    fit = fit_line(np.stack([xs, np.full(xs.size, 20.3)], axis=1), loss="none")
    starts = np.arange(10.0, 70.0, 8.0)
    pieces = np.stack([np.stack([[a0, 20.3], [a0 + 3.0, 20.3]]) for a0 in starts])
    seg = Segment(fit=fit, index=np.arange(xs.size), polarity=np.array([0.0, 1.0]), length_px=3.0 * len(starts), pieces_px=pieces)
    prof, reason = refine_line(img, np.zeros(2), fit, width_px=np.full(xs.size, 1.5), sigma_px=1.0, seg=seg,
                                pts_xy=np.stack([xs, np.full(xs.size, 20.3)], 1), others_px=np.zeros((0, 2)))
    assert prof is None and reason == ""
    # and a whole frame of such an edge is measured from its edge points, not refused
    m = measure_image((img * 255).astype(np.uint8), MeasureConfig(min_edge_length_px=5.0))
    assert m.ok, m.reason


def test_a_single_image_with_several_edges_says_which_it_took(tmp_path, capsys):
    import cv2

    from jawgauge.cli import main as cli_main

    y, x = np.mgrid[0:240, 0:320]
    img = np.full((240, 320), 200, np.uint8)
    img[60:180, 40:280] = 60  # a dark bar: two long sides and two short ends
    img = cv2.GaussianBlur(img, (0, 0), 1.2)
    d = tmp_path / "one"
    d.mkdir()
    cv2.imwrite(str(d / "000000.png"), img)
    m = measure_image(img)
    assert m.ok and "took the most salient" in m.note and "straight edge(s)" in m.note
    assert cli_main(["measure", str(d), "--out", str(tmp_path / "a.csv")]) == 0
    assert "took the most salient" in capsys.readouterr().out


# ----------------------------------------------------------------------------- real chessboard sides
CHESS = chessboard.chessboard_folder()
needs_chess = pytest.mark.skipif(CHESS is None, reason="../shared/data/opencv-chessboard-left is absent (not part of the project)")


@pytest.fixture(scope="module")
def chess_z():
    """error / sqrt(own sigma² + reference sigma²) on every third real square side (about 360)."""
    z = []
    for c in chessboard.edge_cases(CHESS)[::3]:
        m = measure_image(cv2.imread(c.image_path, cv2.IMREAD_GRAYSCALE),
                          MeasureConfig(roi_px=c.roi_px, min_edge_length_px=chessboard.min_edge_length_px(c), track=False, keep_overlays=False))
        if m.ok:
            z.append(float(wrap_line_deg(m.angle_deg - c.reference_deg)) / math.hypot(m.sigma_deg, c.reference_sigma_deg))
    return np.array(z)


@needs_chess
def test_sigma_on_real_chessboard_sides_is_not_overstated(chess_z):
    # real edges only add to the noise: a sigma that covered more than the errors would be dishonest too
    assert len(chess_z) > 300
    assert math.sqrt(np.mean(chess_z**2)) >= 1.0 - _slack(len(chess_z))


@needs_chess
@pytest.mark.xfail(strict=True, reason="issue 20 item 4, not met: the sides' position wobbles at scales of the 19 px ROI, "
                                       "which a fit inside the ROI cannot see (docs/measure.md, 'sigma on real edges')")
def test_sigma_on_real_chessboard_sides_meets_the_target(chess_z):
    assert math.sqrt(np.mean(chess_z**2)) <= 1.5 * (1 + _slack(len(chess_z)))

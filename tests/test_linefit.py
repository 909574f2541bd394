"""Robust line fit, straight-segment splitting, edge selection and the pixel-level
profile fit (jawgauge.vision.linefit)."""

import numpy as np
import pytest
from scipy.special import erf

from jawgauge.vision.linefit import edge_angle_bound_deg, fit_line, line_angle_deg, wrap_line_deg
from jawgauge.vision.profile import fit_edge_profile
from jawgauge.vision.segments import select_segment, straight_segments


def line_points(angle_deg, n=200, spacing=1.0, origin=(100.0, 80.0)):
    a = np.radians(angle_deg)
    u = np.array([np.cos(a), -np.sin(a)])  # image axes, y down
    t = (np.arange(n) - (n - 1) / 2) * spacing
    return np.asarray(origin) + np.outer(t, u), np.tile([np.sin(a), np.cos(a)], (n, 1))


def test_angle_convention_ccw_with_screen_y_up():
    assert line_angle_deg([1.0, -1.0]) == pytest.approx(45.0)  # up-right on screen
    assert line_angle_deg([1.0, 1.0]) == pytest.approx(-45.0)
    assert line_angle_deg([0.0, 1.0]) == pytest.approx(90.0)  # vertical: +90, never -90
    assert line_angle_deg([1.0, 1.0], y_down=False) == pytest.approx(45.0)
    np.testing.assert_allclose(wrap_line_deg([-90.0, 179.0, -179.5]), [90.0, -1.0, 0.5])


@pytest.mark.parametrize("angle_deg", [0.0, 30.0, 89.9, -45.0])
def test_tukey_fit_ignores_gross_outliers(angle_deg):
    rng = np.random.default_rng(0)
    xy, nv = line_points(angle_deg)
    noise_px = 0.05
    xy = xy + rng.normal(0, noise_px, xy.shape)
    bad = rng.choice(len(xy), 40, replace=False)  # 20 % outliers, 3-30 px off the line
    xy[bad] += rng.uniform(3, 30, (40, 1)) * rng.choice([-1, 1], (40, 1)) * nv[bad]
    fit = fit_line(xy)
    plain = fit_line(xy, loss="none")
    assert not fit.inliers[bad].any()
    # the robust fit's error stays within its own 1-sigma x 5; the plain TLS is thrown off
    assert abs(wrap_line_deg(fit.angle_deg - angle_deg)) < 5 * fit.sigma_deg
    assert abs(wrap_line_deg(plain.angle_deg - angle_deg)) > 10 * fit.sigma_deg


def test_line_sigma_matches_monte_carlo():
    rng = np.random.default_rng(1)
    xy0, _ = line_points(20.0, n=150)
    errs, sig = [], []
    for _ in range(300):
        f = fit_line(xy0 + rng.normal(0, 0.1, xy0.shape))
        errs.append(f.angle_deg - 20.0)
        sig.append(f.sigma_deg)
    # 300 trials: the sample std is known to ~4 %; Tukey costs ~5 % efficiency
    assert np.std(errs) == pytest.approx(np.median(sig), rel=0.15)
    assert abs(np.mean(errs)) < 4 * np.std(errs) / np.sqrt(300)


def test_segments_split_a_polyline_and_skip_a_circle():
    xy1, n1 = line_points(10.0, n=150, origin=(100, 60))
    xy2, n2 = line_points(-35.0, n=120, origin=(120, 160))
    th = np.linspace(0, 2 * np.pi, 300, endpoint=False)
    circle = np.stack([260 + 25 * np.cos(th), 120 + 25 * np.sin(th)], 1)
    ncirc = np.stack([np.cos(th), np.sin(th)], 1)
    xy = np.concatenate([xy1, xy2, circle])
    nv = np.concatenate([n1, n2, ncirc])
    segs = straight_segments(xy, nv, min_length_px=20)
    assert len(segs) == 2
    got = sorted(s.fit.angle_deg for s in segs)
    np.testing.assert_allclose(got, [-35.0, 10.0], atol=1e-6)
    assert all(s.index.max() < len(xy1) + len(xy2) for s in segs)  # no circle point used


def test_opposite_polarity_never_merges_and_gaps_split():
    xy, nv = line_points(0.0, n=200)
    nv = nv.copy()
    nv[100:] *= -1  # the right half is a dark-to-bright edge the other way
    segs = straight_segments(xy, nv, min_length_px=20)
    assert len(segs) == 2
    keep = np.r_[0:80, 120:200]  # a 40 px gap: two runs
    segs = straight_segments(xy[keep], np.tile([0.0, 1.0], (160, 1)), min_length_px=20, max_gap_px=4)
    assert sorted(round(s.length_px) for s in segs) == [79, 79]


def test_select_lower_upper_auto():
    lo, nlo = line_points(5.0, n=200, origin=(150, 200))
    up, nup = line_points(-5.0, n=180, origin=(150, 100))
    short, nsh = line_points(60.0, n=40, origin=(300, 150))
    segs = straight_segments(np.concatenate([lo, up, short]), np.concatenate([nlo, -nup, nsh]), min_length_px=20)
    assert select_segment(segs, "lower").fit.angle_deg == pytest.approx(5.0)
    assert select_segment(segs, "upper").fit.angle_deg == pytest.approx(-5.0)
    assert select_segment(segs, "auto").fit.angle_deg == pytest.approx(5.0)  # the longest
    # tracking: the edge that continues the previous one wins over the longest
    prev = [s for s in segs if s.fit.angle_deg < 0][0]
    assert select_segment(segs, "auto", previous=prev.fit, previous_polarity=prev.polarity).fit.angle_deg == pytest.approx(-5.0)


def crb_deg(contrast, noise, blur_px, length_px):
    return edge_angle_bound_deg(contrast=contrast, noise=noise, blur_px=blur_px, length_px=length_px)


def test_profile_fit_reaches_the_cramer_rao_bound():
    rng = np.random.default_rng(7)
    h, w, L, blur, A, noise = 100, 260, 200.0, 1.3, 0.4, 0.02
    y, x = np.mgrid[0:h, 0:w].astype(float)
    a = np.radians(8.0)
    d = (x - 130) * np.sin(a) + (y - 50) * np.cos(a)
    clean = 0.2 + A * 0.5 * (1 + erf(d / (blur * np.sqrt(2))))
    start_xy, _ = line_points(8.3, n=3, spacing=60, origin=(130.0, 50.4))  # 0.3 deg, 0.4 px off
    start = fit_line(start_xy, loss="none")
    errs, sig = [], []
    for _ in range(40):
        p = fit_edge_profile(clean + rng.normal(0, noise, clean.shape), start, t_range_px=(-L / 2, L / 2), blur_px=1.0)
        assert p is not None and p.converged
        errs.append(p.angle_deg - 8.0)
        sig.append(p.sigma_deg)
    bound = crb_deg(A, noise, blur, L)
    rmse = float(np.sqrt(np.mean(np.square(errs))))
    # the target is 1.5x the bound; 40 trials know the RMSE to ~11 %
    assert rmse < 1.5 * bound
    # the reported sigma is the robust fit's own (M-estimator sandwich): it sits between the
    # bound and the 1.5x target, and matches the scatter of the errors (below)
    assert 0.9 * bound < np.median(sig) < 1.5 * bound
    np.testing.assert_allclose(np.median(sig), np.std(errs), rtol=0.35)


def test_median_helper_matches_numpy():
    from jawgauge.robust import median

    rng = np.random.default_rng(3)
    for n in (1, 2, 3, 10, 11, 600, 601):
        for dtype in (np.float32, np.float64):
            a = rng.normal(size=n).astype(dtype)
            assert median(a) == float(np.median(a))
            assert median(np.abs(a).round(1)) == float(np.median(np.abs(a).round(1)))  # ties


def test_hough_votes_are_the_3x3_box_sum_wrapping_in_angle():
    from jawgauge.vision.segments import hough_votes

    rng = np.random.default_rng(4)
    n_rho = 12
    phi = np.concatenate([rng.uniform(0, 360, 300), [0.0, 359.99, 1.99, 2.0, 358.0]])
    rho = np.concatenate([rng.uniform(-14, 14, 300), [-30.0, 30.0, 0.0, -11.9, 11.9]])  # some beyond the range: clipped
    acc, n_phi = hough_votes(phi, rho, 2.0, 2.0, -12.0, n_rho)
    ip = np.floor(phi / 2.0).astype(int) % n_phi
    ir = np.clip(np.floor((rho + 12.0) / 2.0).astype(int), 0, n_rho - 1)
    votes = np.zeros((n_phi, n_rho))
    np.add.at(votes, (ip, ir), 1.0)
    box = votes + np.roll(votes, 1, 0) + np.roll(votes, -1, 0)
    expect = box.copy()
    expect[:, 1:] += box[:, :-1]
    expect[:, :-1] += box[:, 1:]
    np.testing.assert_array_equal(acc, expect)


@pytest.mark.parametrize("block_px", [1e9, 40.0])
def test_profile_fit_with_shared_or_own_levels_per_block(block_px):
    # a noise-free step: shared levels and a level pair per 40 px block
    # (the other code path) both find the edge exactly
    y, x = np.mgrid[0:80, 0:200].astype(float)
    a = np.radians(-14.0)
    d = (x - 100) * np.sin(a) + (y - 40) * np.cos(a)
    img = 0.2 + 0.5 * 0.5 * (1 + erf(d / (1.1 * np.sqrt(2))))
    start_xy, _ = line_points(-14.2, n=3, spacing=40, origin=(100.0, 40.3))
    p = fit_edge_profile(img, fit_line(start_xy, loss="none"), t_range_px=(-80, 80), blur_px=1.0, block_px=block_px)
    assert p is not None and p.converged
    assert abs(p.angle_deg + 14.0) < 1e-4
    assert p.blur_px == pytest.approx(1.1, abs=1e-3)
    assert p.contrast == pytest.approx(0.5, abs=1e-3)

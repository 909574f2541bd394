"""Synthetic camera: exact edges, motion blur, noise statistics, bit depths, frames on disk."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import erfc, erfcinv

from jawgauge.frames import open_source, write_image_folder, write_video
from jawgauge.vision.camera import CameraModel, image_to_plane, plane_pose
from jawgauge.vision.render import (
    FrameRenderer,
    JawGeometry,
    RenderConfig,
    edge_segment_px,
    expected_image_angle_deg,
    render_frame,
    render_frames,
)

SMALL = CameraModel.ideal((320, 240), focal_px=400.0)


def _observed_distance_px(mean, cfg):
    """Invert the edge profile: I = bg + (jaw - bg)·Φ(-d/σ)  →  d (px) for every pixel."""
    bg, jaw = cfg.levels_dn()
    cov = (mean.astype(np.float64) - bg) / (jaw - bg)
    with np.errstate(invalid="ignore", divide="ignore"):
        return math.sqrt(2.0) * cfg.effective_blur_px() * erfcinv(2.0 * cov)


def _true_lower_edge_distance_px(cfg, angle_deg, shape, edge="lower"):
    """Signed distance (px, > 0 outside the jaw) of every pixel centre to the line of the straight ``edge``."""
    p = edge_segment_px(angle_deg, cfg, edge)  # float64 projection of the geometry
    t = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
    n = np.array([-t[1], t[0]])  # in image coords (rows down) this points away from the jaw body for the lower edge
    if edge == "upper":
        n = -n
    yy, xx = np.mgrid[0 : shape[0], 0 : shape[1]].astype(np.float64)
    along = (xx - p[0, 0]) * t[0] + (yy - p[0, 1]) * t[1]
    dist = (xx - p[0, 0]) * n[0] + (yy - p[0, 1]) * n[1]
    return dist, along, float(np.linalg.norm(p[1] - p[0]))


@pytest.mark.parametrize(
    "angle_deg,edge,bright_jaw",
    [(0.0, "lower", False), (45.0, "lower", False), (-30.0, "lower", False), (12.345, "lower", False), (80.0, "lower", False),
     (0.0, "upper", False), (-52.5, "upper", False), (33.0, "lower", True)],
)
def test_noise_free_edge_lies_on_the_geometry(angle_deg, edge, bright_jaw):
    levels = {"background_dn": 30.0, "jaw_dn": 220.0} if bright_jaw else {}
    cfg = RenderConfig(camera=SMALL, pivot_px=(100.0, 120.0), **levels)
    mean = render_frame(angle_deg, cfg, quantize=False)
    d_obs = _observed_distance_px(mean, cfg)
    d_true, along, length = _true_lower_edge_distance_px(cfg, angle_deg, mean.shape, edge)
    sigma = cfg.effective_blur_px()
    # pixels on the middle of the lower edge, away from the clevis, the tip and the upper edge
    sel = (np.abs(d_true) < 2.0 * sigma) & (along > 0.2 * length) & (along < 0.8 * length)
    assert sel.sum() > 100
    sign = np.sign(np.median(d_obs[sel] * d_true[sel]))
    assert sign == 1.0  # outside the jaw is on the side the geometry says
    # every pixel's profile value is at its true distance: the edge is exact, not just on average
    assert np.max(np.abs(d_obs[sel] - d_true[sel])) < 1e-3
    # the 50 % line fitted from the pixels has the orientation θ + offset, CCW-positive with rows flipped
    yy, xx = np.nonzero(sel)
    A = np.column_stack([xx, yy, np.ones(xx.size)])
    coef, *_ = np.linalg.lstsq(A, d_obs[sel], rcond=None)
    normal = coef[:2] / np.linalg.norm(coef[:2])
    direction_img = np.array([normal[1], -normal[0]])
    measured = math.degrees(math.atan2(-direction_img[1], direction_img[0]))
    expected = angle_deg + cfg.geometry.edge_angle_offset_deg(edge)
    diff = (measured - expected + 90.0) % 180.0 - 90.0
    assert abs(diff) < 1e-4
    assert abs(expected_image_angle_deg(angle_deg, cfg, edge) - ((expected + 90) % 180 - 90)) < 1e-9


def test_anti_aliasing_is_mirror_symmetric():
    # pivot on a pixel row: the jaw at +θ and at -θ are mirror images about that row
    cfg = RenderConfig(camera=SMALL, pivot_px=(100.0, 120.0))
    r = FrameRenderer(cfg)
    for a in (7.3, 33.0):
        up = r.mean_image(a)
        down = r.mean_image(-a)
        k = np.arange(1, 120)  # rows 120 ± k
        # float32 rounding only: a few ulps of ~200 DN (the mirrored pixels see rounded, not equal, coordinates)
        assert np.max(np.abs(up[120 - k] - down[120 + k])) < 2e-4
    # and the edge profile is symmetric: coverage at +d equals 1 - coverage at -d
    mean = r.mean_image(20.0)
    d_true, along, length = _true_lower_edge_distance_px(cfg, 20.0, mean.shape)
    bg, jaw = cfg.levels_dn()
    cov = (mean - bg) / (jaw - bg)
    sel = (along > 0.2 * length) & (along < 0.8 * length) & (np.abs(d_true) < 3)
    model = 0.5 * erfc(d_true[sel] / (math.sqrt(2) * cfg.effective_blur_px()))
    assert np.max(np.abs(cov[sel] - model)) < 1e-5


def test_tilted_distorted_camera_edge_follows_the_projection():
    cfg = RenderConfig(camera=_tilted_small())
    assert not FrameRenderer(cfg).uniform
    angle = 17.0
    mean = render_frame(angle, cfg, quantize=False)
    d_obs = _observed_distance_px(mean, cfg)
    # true zero crossing of the lower edge down a column: the plane point on the edge line, found by bisection
    ends = cfg.geometry.edge_endpoints_mm("lower")
    a = math.radians(angle)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    p0, p1 = ends @ rot.T
    nrm = np.array([-(p1 - p0)[1], (p1 - p0)[0]]) / np.linalg.norm(p1 - p0)

    def plane_dist(x, y):
        q = image_to_plane([[x, y]], cfg.resolved_camera())[0] * 1e3
        return float((q - p0) @ nrm)

    seg = edge_segment_px(angle, cfg, "lower", n_points=7)
    errors = []
    for x_mid in seg[2:5, 0]:
        x = round(float(x_mid))
        y_guess = float(np.interp(x, seg[:, 0], seg[:, 1]))
        lo, hi = y_guess - 3.0, y_guess + 3.0
        flo = plane_dist(x, lo)
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            fm = plane_dist(x, mid)
            if np.sign(fm) == np.sign(flo):
                lo, flo = mid, fm
            else:
                hi = mid
        y_true = 0.5 * (lo + hi)
        col = d_obs[:, x]
        r0 = int(math.floor(y_true))
        da, db = col[r0], col[r0 + 1]
        y_obs = r0 + da / (da - db)
        errors.append(y_obs - y_true)
    assert np.max(np.abs(errors)) < 2e-3


def _tilted_small():
    cam = CameraModel.ideal((320, 240), focal_px=400.0, dist=[-0.2, 0.05, 0.001, -0.0005, 0.0])
    return cam.with_plane(*plane_pose(cam, (110.0, 125.0), 0.05, tilt_x_deg=25.0, tilt_y_deg=-15.0))


def test_motion_blur_matches_the_time_average_tilted_and_distorted():
    cfg = RenderConfig(camera=_tilted_small())
    r = FrameRenderer(cfg)
    blurred = r.mean_image(11.5, angles_during_exposure_deg=[10.0, 13.0])
    n = 400
    reference = np.mean([r.mean_image(a) for a in 10.0 + (np.arange(n) + 0.5) / n * 3.0], axis=0)
    # same bound as the ideal camera's whole-image one (reach ~150 px here, the reference's step 0.02 px)
    slope = cfg.contrast_dn() / (math.sqrt(2 * math.pi) * cfg.effective_blur_px())
    assert np.max(np.abs(blurred - reference)) < slope * 0.035


def test_motion_blur_matches_the_time_average():
    cfg = RenderConfig(camera=SMALL, pivot_px=(100.0, 120.0))
    r = FrameRenderer(cfg)
    a0, a1 = 4.0, 7.0
    blurred = r.mean_image(5.5, angles_during_exposure_deg=[a0, a1])
    n = 600
    instants = a0 + (np.arange(n) + 0.5) / n * (a1 - a0)
    reference = np.mean([r.mean_image(a) for a in instants], axis=0)
    # reference error: midpoint rule, step (a1-a0)/n · reach ≈ 0.0006 px → < 1e-4 DN; renderer: straight
    # edges exact to motion_tolerance_px (0.002 px → A·φ(0)/σ·0.002 ≈ 0.2 DN), curved parts to
    # step²/(8ρ) with step ≤ 1 px, ρ ≥ 3.6 px (tip radius − 3σ) → ≤ 0.035 px → ≤ 3 DN
    A = cfg.contrast_dn()
    slope = A / (math.sqrt(2 * math.pi) * cfg.effective_blur_px())
    d_true, along, length = _true_lower_edge_distance_px(cfg, 5.5, blurred.shape)
    straight = (along > 0.2 * length) & (along < 0.8 * length) & (np.abs(d_true) < 8)
    assert np.max(np.abs(blurred - reference)[straight]) < slope * cfg.motion_tolerance_px
    assert np.max(np.abs(blurred - reference)) < slope * 0.035


def test_motion_blur_widens_the_edge_with_exposure_times_speed():
    cfg = RenderConfig(camera=SMALL, pivot_px=(60.0, 120.0), exposure_s=0.01)
    speed_deg_s = 300.0
    frames = list(render_frames([0.0], lambda t: speed_deg_s * t, cfg, quantize=False))
    still = list(render_frames([0.0], lambda t: speed_deg_s * t, cfg, exposure_s=0.0, quantize=False))
    col = 60 + 80  # 80 px from the pivot along the jaw (the tip is at 108 px)
    sweep_deg = speed_deg_s * cfg.exposure_s
    # vertical travel of the lower edge across the exposure at this column, from the geometry
    ys = []
    for a in (-sweep_deg / 2, sweep_deg / 2):
        p = edge_segment_px(a, cfg, "lower")
        ys.append(np.interp(col, p[:, 0], p[:, 1]))
    travel = abs(ys[1] - ys[0])
    p = edge_segment_px(0.0, cfg, "lower")
    t = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
    sigma_v = cfg.effective_blur_px() / abs(t[0])  # profile width along a column

    def variance(img):
        prof = img[:, col].astype(np.float64)
        g = np.abs(np.diff(prof))[121:160]  # the lower edge only (rows ~129; the upper edge is at ~111)
        y = np.arange(g.size)
        m = (g * y).sum() / g.sum()
        return (g * (y - m) ** 2).sum() / g.sum()

    v_still, v_blur = variance(still[0]), variance(frames[0])
    # differences of samples add the unit box (1/12); motion adds the box of the travel (travel²/12)
    assert v_still == pytest.approx(sigma_v**2 + 1 / 12, rel=0.01)
    assert v_blur == pytest.approx(sigma_v**2 + 1 / 12 + travel**2 / 12, rel=0.02)
    assert travel > 3 * sigma_v  # the test is about a real widening


@pytest.mark.parametrize("exact_poisson", [False, True])
def test_noise_statistics_follow_poisson_gaussian(exact_poisson):
    cfg = RenderConfig(camera=SMALL, bit_depth=12, read_noise_dn=3.0, gain_dn_per_e=0.5, exact_poisson=exact_poisson)
    r = FrameRenderer(cfg)
    mean = r.mean_image(10.0)
    bg, jaw = cfg.levels_dn()
    rng = np.random.default_rng(7)
    stack = np.stack([r.render(10.0, rng).astype(np.float64) for _ in range(8)])
    for level in (bg, jaw):
        mask = np.abs(mean - level) < 1e-3
        x = stack[:, mask].ravel()
        n = x.size
        assert n > 10000
        var_model = cfg.noise_sigma_dn(level) ** 2  # read² + gain·level + 1/12 (rounding)
        assert abs(x.mean() - level) < 5 * math.sqrt(var_model / n)
        assert abs(x.var() / var_model - 1) < 5 * math.sqrt(2.0 / n)
    # noise-free rendering is deterministic; seeded noise is reproducible
    assert np.array_equal(r.render(3.0), r.render(3.0))
    assert np.array_equal(r.render(3.0, 11), r.render(3.0, 11))
    assert not np.array_equal(r.render(3.0, 11), r.render(3.0, 12))


@pytest.mark.parametrize("bits,dtype", [(8, np.uint8), (12, np.uint16), (16, np.uint16)])
def test_bit_depths(bits, dtype):
    cfg = RenderConfig(camera=SMALL, bit_depth=bits)
    img = render_frame(0.0, cfg, rng=1)
    fs = (1 << bits) - 1
    assert img.dtype == dtype and img.shape == (240, 320)
    assert int(img.max()) <= fs
    bg, jaw = cfg.levels_dn()
    assert (bg, jaw) == (0.8 * fs, 0.2 * fs)
    assert abs(np.median(img) - round(bg)) <= cfg.noise_sigma_dn(bg)
    # a bright background at full scale saturates instead of wrapping round
    hot = RenderConfig(camera=SMALL, bit_depth=bits, background_dn=fs, jaw_dn=0.0)
    sat = render_frame(0.0, hot, rng=2)
    assert int(sat.max()) == fs and int(sat.min()) == 0


def test_vignetting_and_clutter():
    cfg = RenderConfig(camera=SMALL, vignetting=0.3, clutter_shapes=5, clutter_seed=3)
    r = FrameRenderer(cfg)
    mean = r.mean_image(0.0)
    bg, jaw = cfg.levels_dn()
    plain = FrameRenderer(RenderConfig(camera=SMALL, vignetting=0.3)).mean_image(0.0)
    # the far corner from the principal point (159.5, 119.5) is darkened by exactly 1 - 0.3
    assert plain[0, 0] == pytest.approx(bg * 0.7, rel=1e-6)
    # clutter changes the background but not the jaw, and is reproducible from its seed
    assert np.any(np.abs(mean - plain) > 1)
    pivot = np.round(cfg.pivot_image_px()).astype(int)
    assert mean[pivot[1], pivot[0]] == pytest.approx(plain[pivot[1], pivot[0]], abs=1e-4)
    again = FrameRenderer(RenderConfig(camera=SMALL, vignetting=0.3, clutter_shapes=5, clutter_seed=3)).mean_image(0.0)
    other = FrameRenderer(RenderConfig(camera=SMALL, vignetting=0.3, clutter_shapes=5, clutter_seed=4)).mean_image(0.0)
    assert np.array_equal(mean, again) and not np.array_equal(mean, other)


def test_geometry_offsets_and_lengths():
    g = JawGeometry(clevis_radius_mm=2.0, length_mm=10.0, root_width_mm=3.0, tip_width_mm=1.0, tip="square")
    assert g.edge_angle_offset_deg("lower") == pytest.approx(math.degrees(math.atan(0.1)))
    assert g.edge_angle_offset_deg("upper") == -g.edge_angle_offset_deg("lower")
    ends = g.edge_endpoints_mm("lower")
    assert np.hypot(*ends[0]) == pytest.approx(2.0)  # leaves the clevis disc
    assert ends[1].tolist() == pytest.approx([10.0, -0.5])
    with pytest.raises(ValueError):
        JawGeometry(tip="pointed")
    with pytest.raises(ValueError):
        RenderConfig(camera=SMALL.with_plane(*plane_pose(SMALL, (100, 100), 0.1)), pivot_px=(1.0, 2.0))
    # the square tip renders, and a cut through the tip end is where the geometry puts it
    cfg = RenderConfig(camera=SMALL, geometry=g, pivot_px=(60.0, 120.0))
    mean = render_frame(0.0, cfg, quantize=False)
    d = _observed_distance_px(mean, cfg)[120]
    tip_x = 60.0 + 10.0 / cfg.mm_per_px_at_pivot()
    c = int(math.floor(tip_x))
    assert c + d[c] / (d[c] - d[c + 1]) == pytest.approx(tip_x, abs=1e-3)  # d is linear along the axis


def test_render_frames_callable_and_samples_agree():
    cfg = RenderConfig(camera=SMALL, exposure_s=0.004)
    times = np.array([0.1, 0.2, 0.3])
    f = lambda t: 20.0 * np.sin(2 * np.pi * t)  # noqa: E731
    ts = np.linspace(0, 0.5, 5001)
    a = list(render_frames(times, f, cfg))
    b = list(render_frames(times, (ts, f(ts)), cfg))
    assert len(a) == 3
    assert max(int(np.abs(x.astype(int) - y).max()) for x, y in zip(a, b)) <= 1
    c = list(render_frames(times, f, cfg, rng=5))
    d = list(render_frames(times, f, cfg, rng=5))
    assert all(np.array_equal(x, y) for x, y in zip(c, d))


def test_large_frame_renders():
    cam = CameraModel.ideal((1600, 1200), focal_px=2000.0)
    img = render_frame(25.0, RenderConfig(camera=cam), rng=0)
    assert img.shape == (1200, 1600)


def test_frames_round_trip_losslessly(tmp_path):
    cfg8 = RenderConfig(camera=SMALL)
    cfg16 = RenderConfig(camera=SMALL, bit_depth=12)
    f8 = [render_frame(a, cfg8, rng=i) for i, a in enumerate((0.0, 5.0, 10.0))]
    f16 = [render_frame(a, cfg16, rng=i) for i, a in enumerate((0.0, 5.0, 10.0))]
    for frames in (f8, f16):
        folder = tmp_path / f"png{frames[0].dtype}"
        assert write_image_folder(folder, frames, [0, 2, 7]) == 3
        back = list(open_source(folder))
        assert [n for n, _, _ in back] == [0, 2, 7]
        assert all(np.array_equal(a, b) and a.dtype == b.dtype for (_, _, a), b in zip(back, frames))
        video = write_video(tmp_path / f"v{frames[0].dtype}.mkv", frames, fps=20.0)
        decoded = [im for _, _, im in open_source(video)]
        assert len(decoded) == 3
        assert all(np.array_equal(a, b) and a.dtype == b.dtype for a, b in zip(decoded, frames))
    lossy = [im for _, _, im in open_source(write_video(tmp_path / "v.mp4", f8, fps=20.0, codec="mp4v"))]
    assert len(lossy) == 3 and lossy[0].shape[:2] == f8[0].shape  # decodes (as BGR), but mp4v is lossy by design
    with pytest.raises(ValueError):
        write_video(tmp_path / "bad.mp4", f16, fps=20.0, codec="mp4v")
    assert not (tmp_path / "bad.mp4").exists()
    with pytest.raises(ValueError):
        write_image_folder(tmp_path / "x", f8, [0, 1])

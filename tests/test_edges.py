"""Sub-pixel edge points (jawgauge.vision.edges) against exact synthetic steps."""

import numpy as np
import pytest
from scipy.special import erf

from jawgauge.vision.edges import gaussian_gradients, subpixel_edges, to_float_image
from jawgauge.vision.linefit import edge_position_bound_px


def step_image(h, w, angle_deg, cx, cy, blur_px, contrast=0.6, base=0.2):
    """An ideal straight step through (cx, cy) at ``angle_deg`` (CCW, screen y up),
    bright below-right of the line's normal, blurred by a Gaussian of blur_px."""
    y, x = np.mgrid[0:h, 0:w].astype(float)
    a = np.radians(angle_deg)
    d = (x - cx) * np.sin(a) + (y - cy) * np.cos(a)
    return (base + contrast * 0.5 * (1 + erf(d / (blur_px * np.sqrt(2))))).astype(np.float32)


def distance_to_truth(pts, angle_deg, cx, cy):
    a = np.radians(angle_deg)
    return (pts.xy_px - [cx, cy]) @ np.array([np.sin(a), np.cos(a)])


@pytest.mark.parametrize("angle_deg", [0.0, 0.3, 12.0, 45.0, 60.0, 89.7])
@pytest.mark.parametrize("blur_px", [0.7, 1.5])
def test_points_sit_on_a_noise_free_step(angle_deg, blur_px):
    img = step_image(120, 120, angle_deg, 60.3, 59.6, blur_px)
    pts = subpixel_edges(img, sigma_px=1.0)
    inner = np.all((pts.xy_px > 10) & (pts.xy_px < 110), axis=1)
    d = distance_to_truth(pts, angle_deg, 60.3, 59.6)[inner]
    assert inner.sum() > 80
    # the Gaussian (log-parabola) peak is exact for a Gaussian profile; what is
    # left is the sampling of the filter: a few thousandths of a pixel
    assert np.max(np.abs(d)) < 0.005
    # profile width = optics blur (+) filter; contrast = the step height
    np.testing.assert_allclose(np.median(pts.width_px[inner]), np.hypot(blur_px, 1.0), rtol=0.01)
    np.testing.assert_allclose(np.median(pts.contrast[inner]), 0.6, rtol=0.01)
    # normals point from dark to bright
    a = np.radians(angle_deg)
    assert np.all(pts.normal[inner] @ np.array([np.sin(a), np.cos(a)]) > 0.999)


def test_point_scatter_follows_the_noise():
    """Position noise per point ~ the per-row bound: the detector is not noise-blind."""
    rng = np.random.default_rng(3)
    sigma_noise, contrast, blur = 0.01, 0.5, 1.2
    img = step_image(200, 200, 10.0, 100.0, 100.0, blur, contrast) + rng.normal(0, sigma_noise, (200, 200)).astype(np.float32)
    pts = subpixel_edges(img, sigma_px=1.0)
    inner = np.all((pts.xy_px > 15) & (pts.xy_px < 185), axis=1)
    d = distance_to_truth(pts, 10.0, 100.0, 100.0)[inner]
    bound_px = edge_position_bound_px(contrast=contrast, noise=sigma_noise, blur_px=blur)  # per-row Cramer-Rao bound
    # the filter averages along the edge (over ~3.5 px): each point beats the
    # per-row bound, but not by more than the filter's averaging length allows
    assert bound_px / 3.0 < np.std(d) < bound_px
    assert abs(np.mean(d)) < 4 * bound_px / np.sqrt(inner.sum() / 3.5)


def test_noise_alone_gives_no_long_chains():
    rng = np.random.default_rng(1)
    img = (0.5 + rng.normal(0, 0.02, (200, 200))).astype(np.float32)
    pts = subpixel_edges(img)
    # automatic thresholds sit 4-8 noise sigmas above the gradient noise
    counts = np.bincount(pts.chain) if len(pts) else np.zeros(1)
    assert len(pts) < 50 and counts.max() < 10


def test_blank_image_gives_no_points():
    assert len(subpixel_edges(np.full((50, 60), 128, np.uint8))) == 0


def test_hysteresis_keeps_weak_part_connected_to_strong():
    # a step whose contrast fades along the edge: the weak end stays if connected
    y, x = np.mgrid[0:80, 0:200].astype(float)
    fade = np.clip(x / 200.0, 0.05, 1.0) * 0.5
    img = (0.2 + fade * 0.5 * (1 + erf((y - 40.0) / (1.0 * np.sqrt(2))))).astype(np.float32)
    strong_only = subpixel_edges(img, low_threshold=0.08, high_threshold=0.08)
    linked = subpixel_edges(img, low_threshold=0.02, high_threshold=0.08)
    assert linked.xy_px[:, 0].min() < strong_only.xy_px[:, 0].min() - 50
    assert len(np.unique(linked.chain)) == 1


def test_float_image_conversion():
    g8, s8 = to_float_image(np.array([[0, 255]], np.uint8))
    g16, s16 = to_float_image(np.array([[0, 65535]], np.uint16))
    assert g8.dtype == np.float32 and g8[0, 1] == 1.0 and s8 == 1.0
    assert g16[0, 1] == 1.0 and s16 == 1.0
    colour = np.zeros((4, 4, 3), np.uint8)
    colour[..., 1] = 255
    grey, _ = to_float_image(colour)
    assert grey.shape == (4, 4) and 0.5 < grey[0, 0] < 0.65  # BT.601 green weight 0.587
    _, sf = to_float_image(np.zeros((3, 3), np.float32))
    assert sf == float("inf")
    with pytest.raises(ValueError):
        to_float_image(np.zeros((3, 3), bool))
    with pytest.raises(ValueError):
        to_float_image(np.full((3, 3), np.nan, np.float32))


def test_gradient_of_a_ramp_is_its_slope():
    ramp = (0.01 * np.arange(64, dtype=np.float32))[None, :] * np.ones((32, 1), np.float32)
    gx, gy = gaussian_gradients(ramp, sigma_px=1.5)
    np.testing.assert_allclose(gx[16, 10:54], 0.01, rtol=1e-4)
    np.testing.assert_allclose(gy[16, 10:54], 0.0, atol=1e-7)

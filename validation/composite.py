"""The rendered jaw over real photographs, with known truth.

The bar's coverage comes from :mod:`.polyrender` (supersampled polygons,
the scene's PSF, the pixel's box): ``alpha`` in 0–1 per pixel. Each frame is

    I = photo * (1 - alpha) + bar_dn * alpha

plus the scene's shot and read noise, rounded to 8 bit. The photograph is
already an image (its own blur, noise, JPEG blocks and vignetting), so the
scene's light gradient, texture and vignetting are not used; blurring the
bar's coverage rather than the bar-over-scene is the usual compositing
approximation (exact where the photograph is smooth within a PSF width).
Truth is :func:`jawgauge.validation.polyrender.truth_table` of the same scene.

OpenCV's chessboard photographs (full of static straight edges of both
polarities) make a hard scene: along the jaw's edge the contrast changes
size and sign from square to square.

Examples
--------
>>> from jawgauge.validation.polyrender import PolyScene, JawBar
>>> photo = np.tile(np.linspace(80, 220, 320), (240, 1))
>>> scene = PolyScene(size_px=(320, 240), bar=JawBar(150, 36, 26, 24), bar_dn=30.0)
>>> n, t, img = next(composite_sweep(photo, scene, [5.0], seed=0))
>>> img.shape, img.dtype, int(img[120, 200]) < 60
((240, 320), dtype('uint8'), True)
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence

import cv2
import numpy as np

from .crb import EdgeBound, SweepBound, edge_bounds_from, band_mask
from .polyrender import PolyScene, add_noise, bar_alpha, check_in_frame

__all__ = ["load_photo", "composite_expected", "composite_sweep", "composite_bounds", "composite_sweep_bounds"]


def load_photo(path, size_px=None, crop_px=None) -> np.ndarray:
    """A grey photograph as float64 DN, cut to ``crop_px`` (x, y, w, h) and resized (area) to ``size_px``."""
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise ValueError(f"cannot read the photograph {path}")
    if crop_px is not None:
        x, y, w, h = (int(v) for v in crop_px)
        img = img[y:y + h, x:x + w]
    if size_px is not None and (img.shape[1], img.shape[0]) != tuple(size_px):
        interp = cv2.INTER_AREA if img.shape[1] > size_px[0] else cv2.INTER_CUBIC
        img = cv2.resize(img, tuple(int(v) for v in size_px), interpolation=interp)
    return img.astype(np.float64)


def _check(photo, scene):
    photo = np.asarray(photo, float)
    if photo.shape != (scene.size_px[1], scene.size_px[0]):
        raise ValueError(f"the photograph is {photo.shape[1]}x{photo.shape[0]}, the scene {scene.size_px[0]}x{scene.size_px[1]}")
    return photo


def composite_expected(photo, scene: PolyScene, theta_deg: float, *, motion_deg: float = 0.0) -> np.ndarray:
    """Noise-free frame (float64 DN): the bar at ``theta_deg`` over ``photo``."""
    photo = _check(photo, scene)
    alpha, (x0, y0, w, h) = bar_alpha(scene, theta_deg, motion_deg=motion_deg)
    out = photo.copy()
    part = out[y0:y0 + h, x0:x0 + w]
    out[y0:y0 + h, x0:x0 + w] = part * (1.0 - alpha) + scene.bar_dn * alpha
    return out


def composite_sweep(photo, scene: PolyScene, angles_deg: Sequence[float], *, fps: float = 30.0, motion_deg: float = 0.0, seed: int = 0) -> Iterator[tuple[int, float, np.ndarray]]:
    """``(frame_number, time_s, image)`` of the bar swept over ``photo`` (noise from ``seed``)."""
    photo = _check(photo, scene)
    angles = np.asarray(angles_deg, float)
    check_in_frame(scene, angles, motion_deg)
    rng = np.random.default_rng(seed)
    for n, a in enumerate(angles):
        yield n, n / fps, add_noise(composite_expected(photo, scene, float(a), motion_deg=motion_deg), scene, rng)


def composite_bounds(photo, scene: PolyScene, theta_deg: float, *, motion_deg: float = 0.0, step_px: float = 0.25, blur_step: float = 0.05) -> EdgeBound:
    """Cramér–Rao bounds (see :mod:`.crb`) for the composite: the photograph is the
    background (its level a nuisance offset), the noise is the scene's added noise only."""
    photo = _check(photo, scene)
    alpha0, crop = bar_alpha(scene, theta_deg, motion_deg=motion_deg)  # its crop leaves room for a 10 % wider PSF
    x0, y0, w, h = crop
    bg = photo[y0:y0 + h, x0:x0 + w]
    bar = scene.bar_dn
    mu = bg * (1.0 - alpha0) + bar * alpha0
    x_a, x_b = scene.bar.straight_range_px()
    dtheta = math.degrees(step_px / (0.5 * (x_b - x_a)))
    der = {}
    for edge in ("lower", "upper"):
        for name, tw, step in (("theta", (dtheta, 0.0), dtheta), ("offset", (0.0, step_px), step_px)):
            plus = bar_alpha(scene, theta_deg, motion_deg=motion_deg, tweaks={edge: tw}, crop_px=crop)[0]
            minus = bar_alpha(scene, theta_deg, motion_deg=motion_deg, tweaks={edge: (-tw[0], -tw[1])}, crop_px=crop)[0]
            der[f"{name}_{edge}"] = (bar - bg) * (plus - minus) / (2.0 * step)
    der["contrast"] = alpha0
    der["background"] = 1.0 - alpha0
    plus = bar_alpha(scene, theta_deg, motion_deg=motion_deg, psf_scale=1.0 + blur_step, crop_px=crop)[0]
    minus = bar_alpha(scene, theta_deg, motion_deg=motion_deg, psf_scale=1.0 - blur_step, crop_px=crop)[0]
    der["blur"] = (bar - bg) * (plus - minus) / (2.0 * blur_step)
    masks, lengths = {}, {}
    for edge in ("lower", "upper"):
        masks[edge], lengths[edge] = band_mask(scene, theta_deg, edge, crop, motion_deg=motion_deg)
    return edge_bounds_from(scene, theta_deg, motion_deg, mu, der, masks, lengths)


def composite_sweep_bounds(photo, scene: PolyScene, angles_deg, *, motion_deg: float = 0.0, samples: int = 3) -> SweepBound:
    """:func:`composite_bounds` at ``samples`` angles of the sweep, and their RMS."""
    a = np.asarray(angles_deg, float)
    idx = np.unique(np.round(np.linspace(0, len(a) - 1, max(1, samples))).astype(int))
    bs = tuple(composite_bounds(photo, scene, float(a[i]), motion_deg=motion_deg) for i in idx)
    rms = lambda v: float(np.sqrt(np.mean(np.square(v))))  # noqa: E731
    return SweepBound(bs, rms([b.lower_deg for b in bs]), rms([b.upper_deg for b in bs]), rms([b.axis_deg for b in bs]))

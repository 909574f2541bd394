"""Baselines for side-by-side figures: seed 001's AVM (contours + approxPolyDP +
Hough + arctan) and a plain ``cv2.Canny`` + ``cv2.fitLine``.

Both return the same orientation convention as :mod:`jawgauge.vision.measure`:
degrees, counter-clockwise positive with screen y up, in (-90, 90]; NaN when
they find nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .linefit import line_angle_deg, wrap_line_deg

__all__ = ["BaselineResult", "avm_angle", "canny_fitline_angle"]


@dataclass(frozen=True)
class BaselineResult:
    """Angle (NaN if none), the line's endpoints (pixels) and a word on failure."""

    angle_deg: float
    line_px: np.ndarray
    reason: str = ""


def _grey_u8(image, roi_px):
    a = np.asarray(image)
    if a.ndim == 3:
        a = cv2.cvtColor(a, cv2.COLOR_BGR2GRAY if a.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if a.dtype == np.uint16:  # 12- or 16-bit: stretch its own range to 8 bit
        a = np.clip(a.astype(np.float64) * (255.0 / max(int(a.max()), 1)) + 0.5, 0, 255).astype(np.uint8)
    elif a.dtype != np.uint8:
        f = a.astype(np.float64)
        lo, hi = float(f.min()), float(f.max())
        a = np.zeros(f.shape, np.uint8) if hi <= lo else np.clip((f - lo) / (hi - lo) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    x0 = y0 = 0
    if roi_px is not None:
        x0, y0, w, h = (int(v) for v in roi_px)
        a = a[y0:y0 + h, x0:x0 + w]
    return np.ascontiguousarray(a), x0, y0


def _pick(lines_xy, edge):
    """lines_xy: (K, 2, 2) endpoints. 'auto': longest; lower/upper: of the two
    longest lines, the one lower/higher on screen (largest/smallest mean y)."""
    length = np.hypot(*(lines_xy[:, 1] - lines_xy[:, 0]).T)
    order = np.argsort(-length)
    if edge == "auto" or len(order) == 1:
        return lines_xy[order[0]]
    top2 = lines_xy[order[:2]]
    y = top2[:, :, 1].mean(1)
    return top2[int(np.argmax(y))] if edge == "lower" else top2[int(np.argmin(y))]


def avm_angle(
    image,
    *,
    roi_px=None,
    edge: str = "auto",
    blur_ksize: int = 5,
    approx_epsilon_share: float = 0.002,
    hough_theta_deg: float = 0.1,
    hough_threshold: int = 40,
    min_line_share: float = 0.4,
    max_line_gap_px: int = 5,
) -> BaselineResult:
    """Seed 001's automatic vision-based measurement (AVM, §2.5).

    Steps, as the paper lists them: crop (``roi_px``), background removal
    (Gaussian blur and Otsu threshold: the jaw is the object against a
    uniform background), contour detection (``cv2.findContours``), the
    largest contour smoothed with ``cv2.approxPolyDP``, the ROI, the Hough
    transform on the drawn contour (``cv2.HoughLinesP``) and the angle from
    the slope of the chosen line by the arctangent. The paper gives no
    parameters; these are ordinary choices (the Hough angle step of 0.1° is
    finer than the common 1°, in the baseline's favour).

    Parameters
    ----------
    image : 2-D or 3-D array
    roi_px : (x, y, w, h), optional
    edge : {"auto", "lower", "upper"}
        ``auto`` the longest Hough line; lower/upper of the two longest.

    Returns
    -------
    BaselineResult

    Examples
    --------
    >>> img = np.full((120, 200), 200, np.uint8)
    >>> pts = np.array([[20, 80], [180, 50], [180, 70], [20, 100]], np.int32)
    >>> _ = cv2.fillPoly(img, [pts], 40)
    >>> r = avm_angle(img, edge="lower")
    >>> bool(abs(r.angle_deg - np.degrees(np.arctan2(30, 160))) < 0.5)
    True
    """
    grey, x0, y0 = _grey_u8(image, roi_px)
    k = max(1, int(blur_ksize) | 1)
    smooth = cv2.GaussianBlur(grey, (k, k), 0)
    _, mask = cv2.threshold(smooth, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    # the object is the minority class: make it white
    if np.count_nonzero(mask) > mask.size / 2:
        mask = 255 - mask
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return BaselineResult(float("nan"), np.full((2, 2), np.nan), "no contour")
    big = max(contours, key=cv2.contourArea)
    if cv2.contourArea(big) < 50:
        return BaselineResult(float("nan"), np.full((2, 2), np.nan), "no object")
    poly = cv2.approxPolyDP(big, approx_epsilon_share * cv2.arcLength(big, True), True)
    canvas = np.zeros_like(mask)
    cv2.polylines(canvas, [poly], True, 255, 1)
    # Hough lines at least min_line_share of the object's long side
    min_len = max(10, int(min_line_share * max(cv2.minAreaRect(big)[1])))
    lines = cv2.HoughLinesP(canvas, 1, np.radians(hough_theta_deg), hough_threshold, minLineLength=min_len, maxLineGap=max_line_gap_px)
    if lines is None or len(lines) == 0:
        return BaselineResult(float("nan"), np.full((2, 2), np.nan), "no Hough line")
    seg = _pick(lines.reshape(-1, 2, 2).astype(float), edge)
    dx, dy = seg[1] - seg[0]
    # arctangent of the slope (image y down, so the sign flips for CCW-positive)
    angle = float(wrap_line_deg(np.degrees(np.arctan2(-dy, dx))))
    return BaselineResult(angle, seg + [x0, y0])


def canny_fitline_angle(
    image,
    *,
    roi_px=None,
    edge: str = "auto",
    blur_sigma_px: float = 1.0,
    low: int = 30,
    high: int = 90,
    min_points: int = 20,
) -> BaselineResult:
    """Plain ``cv2.Canny`` edges and ``cv2.fitLine`` on the chosen edge chain.

    The Canny pixels are grouped by gradient direction (45° bins) into
    8-connected chains, so an outline breaks at its corners; ``auto`` fits
    the largest chain, lower/upper the lower/higher (mean row) of the two
    largest.
    ``cv2.fitLine`` with the Huber distance on integer pixel positions.

    Examples
    --------
    >>> img = np.full((120, 200), 200, np.uint8)
    >>> pts = np.array([[20, 80], [180, 50], [180, 70], [20, 100]], np.int32)
    >>> _ = cv2.fillPoly(img, [pts], 40, lineType=cv2.LINE_AA)
    >>> r = canny_fitline_angle(img, edge="upper")
    >>> bool(abs(r.angle_deg - np.degrees(np.arctan2(30, 160))) < 0.5)
    True
    """
    grey, x0, y0 = _grey_u8(image, roi_px)
    if blur_sigma_px > 0:
        grey = cv2.GaussianBlur(grey, (0, 0), blur_sigma_px)
    edges = cv2.Canny(grey, low, high, L2gradient=True) > 0
    if not edges.any():
        return BaselineResult(float("nan"), np.full((2, 2), np.nan), "no Canny edge")
    # break the outline at its corners: group edge pixels by gradient direction
    # (45-degree bins, polarity kept; a second grid shifted by half a bin so an
    # edge on a bin border stays whole) and take 8-connected chains per bin
    gx = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3)
    direction = np.degrees(np.arctan2(gy, gx)) % 360.0
    chains = []
    for shift in (0.0, 22.5):
        bins = (((direction + shift) % 360.0) // 45.0).astype(np.int32)
        for b_ in range(8):
            m = (edges & (bins == b_)).astype(np.uint8)
            if not m.any():
                continue
            n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
            for lab in range(1, n):
                if stats[lab, cv2.CC_STAT_AREA] >= min_points:
                    ys, xs = np.nonzero(labels == lab)
                    chains.append((xs, ys))
    if not chains:
        return BaselineResult(float("nan"), np.full((2, 2), np.nan), "edge too short")
    chains.sort(key=lambda c: -len(c[0]))
    cand = [chains[0]]
    for c in chains[1:]:  # the second longest chain that is not the same pixels again
        if len(np.intersect1d(c[0] * 100000 + c[1], chains[0][0] * 100000 + chains[0][1])) < 0.2 * len(c[0]):
            cand.append(c)
            break
    fits = []
    for xs, ys in cand:
        pts = np.stack([xs, ys], 1).astype(np.float32)
        vx, vy, cx, cy = cv2.fitLine(pts, cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
        t = (pts[:, 0] - cx) * vx + (pts[:, 1] - cy) * vy
        ends = np.array([[cx + t.min() * vx, cy + t.min() * vy], [cx + t.max() * vx, cy + t.max() * vy]])
        fits.append((line_angle_deg([vx, vy]), ends, float(ys.mean())))
    if edge == "auto" or len(fits) == 1:
        a, ends, _ = fits[0]
    else:
        pick = max(fits, key=lambda f: f[2]) if edge == "lower" else min(fits, key=lambda f: f[2])
        a, ends, _ = pick
    return BaselineResult(float(a), ends + [x0, y0])

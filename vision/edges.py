"""Sub-pixel edge points: Gaussian-derivative gradients, Canny/Devernay
non-maximum suppression with a Gaussian (log-parabolic) sub-pixel peak, and
hysteresis thresholds by connected-component labelling.

Coordinates follow OpenCV: the centre of pixel (row r, column c) is at
``(x, y) = (c, r)``; x grows to the right, y grows *down* the image.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from jawgauge.robust import median

__all__ = ["EdgePoints", "to_float_image", "gaussian_gradients", "noise_gain", "subpixel_edges"]

_SQRT_2PI = float(np.sqrt(2.0 * np.pi))
# median of a Rayleigh distribution = sigma * sqrt(2 ln 2): turns the median
# gradient magnitude of a mostly flat image into the per-component noise sigma
_RAYLEIGH_MEDIAN = float(np.sqrt(2.0 * np.log(2.0)))


@dataclass(frozen=True)
class EdgePoints:
    """Sub-pixel edge points of one image.

    Attributes
    ----------
    xy_px : (N, 2) float64
        Edge positions (x right, y down), pixel centres at integers.
    normal : (N, 2) float64
        Unit gradient direction (dark → bright) in image axes.
    strength : (N,) float64
        Gradient magnitude at the peak, in intensity units per pixel
        (intensity on the 0–1 scale of :func:`to_float_image`).
    contrast : (N,) float64
        Step height estimated from the peak and the profile width:
        ``strength * sqrt(2 pi) * width_px``.
    width_px : (N,) float64
        Standard deviation of the edge profile across the edge (optical blur
        and the derivative filter together), from the peak's curvature.
    chain : (N,) int64
        Connected edge chain (8-connected component) each point belongs to.
    sigma_px : float
        Standard deviation of the derivative filter that was used.
    noise : float
        Estimated image noise (same intensity scale), or NaN if unknown.
    """

    xy_px: np.ndarray
    normal: np.ndarray
    strength: np.ndarray
    contrast: np.ndarray
    width_px: np.ndarray
    chain: np.ndarray
    sigma_px: float
    noise: float = float("nan")

    def __len__(self) -> int:
        return len(self.xy_px)

    def take(self, index) -> "EdgePoints":
        """The subset ``index`` (boolean mask or integer indices)."""
        return EdgePoints(
            self.xy_px[index], self.normal[index], self.strength[index], self.contrast[index],
            self.width_px[index], self.chain[index], self.sigma_px, self.noise,
        )

    def shifted(self, dx_px: float, dy_px: float) -> "EdgePoints":
        """The same points with ``(dx, dy)`` added (crop → full-frame coordinates)."""
        return EdgePoints(
            self.xy_px + np.array([dx_px, dy_px]), self.normal, self.strength, self.contrast,
            self.width_px, self.chain, self.sigma_px, self.noise,
        )


def to_float_image(image) -> tuple[np.ndarray, float]:
    """Grey float32 image on a 0–1 scale, and the value that means saturated.

    uint8 and uint16 are divided by their full scale; colour (3 or 4 channel,
    OpenCV's BGR order) is converted to grey first; float images are taken as
    they are (their saturation value is unknown: returned as ``inf``).

    Examples
    --------
    >>> im, sat = to_float_image(np.full((2, 2), 255, np.uint8))
    >>> float(im[0, 0]), sat
    (1.0, 1.0)
    """
    a = np.asarray(image)
    if a.ndim == 3:
        if a.shape[2] == 1:
            a = a[:, :, 0]
        elif a.shape[2] in (3, 4):
            if a.dtype not in (np.uint8, np.uint16, np.float32):
                a = a.astype(np.float32)
            a = cv2.cvtColor(a, cv2.COLOR_BGR2GRAY if a.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
        else:
            raise ValueError(f"an image has 1, 3 or 4 channels, not {a.shape[2]}")
    if a.ndim != 2:
        raise ValueError(f"expected a 2-D grey or 3-D colour image, got shape {a.shape}")
    if a.size == 0:
        raise ValueError("the image is empty")
    # one pass: the integers convert exactly to float32, then scale
    if a.dtype == np.uint8:
        return np.multiply(a, np.float32(1 / 255), dtype=np.float32), 1.0
    if a.dtype == np.uint16:
        return np.multiply(a, np.float32(1 / 65535), dtype=np.float32), 1.0
    if a.dtype == np.bool_ or a.dtype.kind not in "fiu":
        raise ValueError(f"unsupported image dtype {a.dtype}")
    if a.dtype.kind in "iu":
        info = np.iinfo(a.dtype)
        return (a.astype(np.float32) / np.float32(info.max)), 1.0
    out = a.astype(np.float32, copy=False)
    if not np.all(np.isfinite(out)):
        raise ValueError("the image holds NaN or inf values")
    return out, float("inf")


@functools.lru_cache(maxsize=32)
def _gaussian_kernels(sigma_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Smoothing and derivative kernels (cached: every frame uses the same few;
    the arrays are read-only)."""
    r = int(np.ceil(4.0 * sigma_px))
    x = np.arange(-r, r + 1, dtype=np.float64)
    g = np.exp(-0.5 * (x / sigma_px) ** 2)
    g /= g.sum()
    # correlation kernel of d/dx (G * image); scaled so a unit ramp gives exactly 1
    d = x * g
    d /= np.sum(x * d)
    g, d = g.astype(np.float32), d.astype(np.float32)
    g.flags.writeable = d.flags.writeable = False
    return g, d


@functools.lru_cache(maxsize=32)
def noise_gain(sigma_px: float) -> float:
    """Standard deviation of each gradient component of :func:`gaussian_gradients`
    for unit white image noise: ``sqrt(sum d^2 * sum g^2)`` of the separable filter.

    Examples
    --------
    >>> round(noise_gain(1.0), 4)
    0.1993
    """
    g, d = _gaussian_kernels(sigma_px)
    return float(np.sqrt(np.sum(d.astype(np.float64) ** 2) * np.sum(g.astype(np.float64) ** 2)))


def gaussian_gradients(image, *, sigma_px: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Derivatives of the Gaussian-smoothed image along x (columns) and y (rows).

    Parameters
    ----------
    image : 2-D float32 array
    sigma_px : float
        Standard deviation of the Gaussian, in pixels.

    Returns
    -------
    gx, gy : float32 arrays
        Intensity change per pixel; ``gy`` is along increasing row index.

    Examples
    --------
    >>> ramp = np.tile(np.arange(16, dtype=np.float32), (8, 1))
    >>> gx, gy = gaussian_gradients(ramp, sigma_px=1.0)
    >>> round(float(gx[4, 8]), 6), round(float(gy[4, 8]), 6)
    (1.0, 0.0)
    """
    g, d = _gaussian_kernels(float(sigma_px))
    img = np.asarray(image, dtype=np.float32)
    gx = cv2.sepFilter2D(img, cv2.CV_32F, d, g, borderType=cv2.BORDER_REPLICATE)
    gy = cv2.sepFilter2D(img, cv2.CV_32F, g, d, borderType=cv2.BORDER_REPLICATE)
    return gx, gy


def _noise_from_gradient(mag: np.ndarray, sigma_px: float) -> float:
    """Image noise sigma from the median gradient magnitude (flat pixels dominate)."""
    step = max(1, int(np.sqrt(mag.size / 4000)))
    grad_sigma = median(mag[::step, ::step].ravel()) / _RAYLEIGH_MEDIAN
    # white noise of sigma s gives a derivative-of-Gaussian output of
    # s * sqrt(sum d^2 * sum g^2): undo that gain
    return grad_sigma / noise_gain(sigma_px)


def _local_maxima(gx, gy, mag, low):
    """Devernay NMS on candidate pixels: compare with the two neighbours along
    the dominant gradient axis and place the peak by a Gaussian (log-parabola)
    fit through the three magnitudes."""
    h, w = mag.shape
    cand = mag > low
    cand[0, :] = cand[-1, :] = False
    cand[:, 0] = cand[:, -1] = False
    idx = np.flatnonzero(cand)
    if idx.size == 0:
        return idx, None
    fx = gx.ravel()[idx]
    fy = gy.ravel()[idx]
    horizontal = np.abs(fx) >= np.abs(fy)
    step = np.where(horizontal, 1, w)
    flat = mag.ravel()
    m0 = flat[idx]
    mm = flat[idx - step]
    mp = flat[idx + step]
    # strict on one side, non-strict on the other: a plateau of two equal
    # pixels yields one point, not two
    keep = (m0 > mm) & (m0 >= mp)
    idx, fx, fy, horizontal, m0, mm, mp = (a[keep] for a in (idx, fx, fy, horizontal, m0, mm, mp))
    tiny = np.float32(1e-30)
    la = np.log(np.maximum(mm, tiny)).astype(np.float64)
    lb = np.log(m0).astype(np.float64)
    lc = np.log(np.maximum(mp, tiny)).astype(np.float64)
    curv = la - 2.0 * lb + lc  # < 0 at a strict maximum
    slope = 0.5 * (lc - la)
    safe = np.where(curv < -1e-12, curv, -1e-12)
    offset = np.clip(-slope / safe, -0.5, 0.5)
    peak = np.exp(lb + 0.5 * slope * offset)
    return idx, dict(fx=fx, fy=fy, horizontal=horizontal, offset=offset, curv=safe, peak=peak)


def _hysteresis(idx, strength, high, shape):
    """Keep the 8-connected chains of local maxima that reach the high threshold."""
    mask = np.zeros(shape, np.uint8)
    mask.ravel()[idx] = 1
    n, labels = cv2.connectedComponents(mask, connectivity=8, ltype=cv2.CV_32S)
    lab = labels.ravel()[idx]
    good = np.zeros(n, bool)
    good[lab[strength >= high]] = True
    good[0] = False
    keep = good[lab]
    # renumber the surviving chains 0..k-1, in label order
    chain = np.cumsum(good, dtype=np.int64) - 1
    return keep, chain[lab[keep]]


def subpixel_edges(
    image,
    *,
    sigma_px: float = 1.0,
    low_threshold: float | None = None,
    high_threshold: float | None = None,
    min_contrast: float = 0.02,
    noise_k: tuple[float, float] = (4.0, 8.0),
) -> EdgePoints:
    """Sub-pixel edge points with normal, strength and contrast (Canny/Devernay).

    Parameters
    ----------
    image : 2-D array (grey) or 3-D (BGR colour); uint8, uint16 or float
        Integer images are scaled to 0–1; float images are used as they are.
    sigma_px : float
        Standard deviation of the Gaussian derivative filter, in pixels.
        About the optical blur is a good choice; 1.0 suits sharp images.
    low_threshold, high_threshold : float, optional
        Hysteresis thresholds on the gradient magnitude (intensity on the
        0–1 scale per pixel). By default they follow the image noise
        (``noise_k`` times the gradient noise), and never drop below what a
        step of ``min_contrast`` produces.
    min_contrast : float
        Smallest step height (0–1 scale) worth reporting.
    noise_k : (float, float)
        Low and high thresholds in units of the gradient noise.

    Returns
    -------
    EdgePoints
        Positions, unit normals, strength, contrast, profile width and chain
        labels of the edge points, ordered by raster position.

    Notes
    -----
    The steps are:

    * Gaussian derivatives ``gx, gy`` (separable, float32) and the gradient
      magnitude.
    * Non-maximum suppression after Devernay [1]_ in the form of [2]_: a
      pixel is an edge pixel if its magnitude is a maximum against its two
      neighbours along the dominant axis of the gradient (horizontal if
      ``|gx| >= |gy|``, else vertical). Only pixels above the low threshold
      are examined, so the cost follows the number of edge pixels.
    * Sub-pixel position along that axis from a parabola through the
      *logarithm* of the three magnitudes. A blurred step has a Gaussian
      gradient profile, whose logarithm is exactly a parabola, so this
      removes most of the "pixel locking" bias a plain parabola leaves. The
      curvature gives the profile width and, with the peak, the contrast.
    * Hysteresis as in scikit-image: label the 8-connected components of the
      local maxima above the low threshold and keep the components holding a
      pixel above the high threshold. The component is the point's chain.

    References
    ----------
    .. [1] F. Devernay, "A non-maxima suppression method for edge detection
           with sub-pixel accuracy", INRIA RR-2724, 1995.
    .. [2] R. Grompone von Gioi, G. Randall, "A sub-pixel edge detector: an
           implementation of the Canny/Devernay algorithm", IPOL 7 (2017).
    .. [3] J. Canny, "A computational approach to edge detection", IEEE
           TPAMI 8 (1986) 679-698.

    Examples
    --------
    >>> from scipy.special import erf
    >>> x = np.arange(64)[None, :] * np.ones((32, 1))
    >>> img = 0.2 + 0.6 * 0.5 * (1 + erf((x - 30.3) / (1.2 * np.sqrt(2))))
    >>> pts = subpixel_edges(img.astype(np.float32), sigma_px=1.0)
    >>> bool(np.all(np.abs(pts.xy_px[:, 0] - 30.3) < 0.01))
    True
    """
    img, _ = to_float_image(image)
    if sigma_px <= 0.3:
        raise ValueError(f"sigma_px must be > 0.3 px, got {sigma_px}")
    if min(img.shape) < 3:
        raise ValueError(f"the image is too small for edge detection: {img.shape}")
    gx, gy = gaussian_gradients(img, sigma_px=sigma_px)
    mag = cv2.magnitude(gx, gy)

    low, high, noise = _thresholds(mag, sigma_px, low_threshold, high_threshold, min_contrast, noise_k)
    idx, f = _local_maxima(gx, gy, mag, np.float32(low))
    if idx.size == 0 or f is None:
        return _empty(sigma_px, noise)
    keep, chain = _hysteresis(idx, f["peak"], high, mag.shape)
    if not np.any(keep):
        return _empty(sigma_px, noise)
    return _points(idx[keep], {k: v[keep] for k, v in f.items()}, chain, mag.shape[1], sigma_px, noise)


def _thresholds(mag, sigma_px, low, high, min_contrast, noise_k):
    """Hysteresis thresholds: given, or ``noise_k`` times the gradient noise (never below what a
    step of ``min_contrast`` gives); and the image noise when it was estimated (else NaN)."""
    noise = float("nan")
    floor_high = min_contrast / (_SQRT_2PI * sigma_px * 2.0)
    if low is None or high is None:
        noise = _noise_from_gradient(mag, float(sigma_px))
        grad_noise = noise * noise_gain(float(sigma_px))
    if low is None:
        low = max(noise_k[0] * grad_noise, 0.5 * floor_high)
    if high is None:
        high = max(noise_k[1] * grad_noise, floor_high)
    if high < low:
        raise ValueError(f"high_threshold {high} is below low_threshold {low}")
    return low, high, noise


def _points(idx, f, chain, width_px: int, sigma_px, noise) -> EdgePoints:
    """The kept local maxima as :class:`EdgePoints`: sub-pixel positions, unit normals, and the
    profile width and contrast from the log-magnitude curvature."""
    row, col = np.divmod(idx, width_px)
    x = col.astype(np.float64) + np.where(f["horizontal"], f["offset"], 0.0)
    y = row.astype(np.float64) + np.where(f["horizontal"], 0.0, f["offset"])
    fx = f["fx"].astype(np.float64)
    fy = f["fy"].astype(np.float64)
    norm = np.hypot(fx, fy)
    normal = np.stack([fx / norm, fy / norm], axis=1)
    # profile width across the edge: log-magnitude curvature along the axis
    # is -1/s_axis^2, and s_axis = width / |normal component on that axis|
    axis_share = np.where(f["horizontal"], np.abs(normal[:, 0]), np.abs(normal[:, 1]))
    width = np.sqrt(-1.0 / f["curv"]) * axis_share
    contrast = f["peak"] * _SQRT_2PI * width
    return EdgePoints(
        xy_px=np.stack([x, y], axis=1),
        normal=normal,
        strength=f["peak"].astype(np.float64),
        contrast=contrast,
        width_px=width,
        chain=chain,
        sigma_px=float(sigma_px),
        noise=noise,
    )


def _empty(sigma_px, noise) -> EdgePoints:
    z = np.zeros(0)
    return EdgePoints(np.zeros((0, 2)), np.zeros((0, 2)), z, z, z, np.zeros(0, np.int64), float(sigma_px), noise)

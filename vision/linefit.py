"""Straight lines through sub-pixel edge points: a robust total-least-squares
fit with a covariance, line orientations and the Cramér–Rao bound of an edge.

Angles follow the project convention: degrees, counter-clockwise positive with
the screen y axis up (image rows go down, so image ``dy`` is negated), and a
line's orientation lies in (-90, 90].
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from jawgauge.robust import MAD_TO_SIGMA, median

__all__ = [
    "LineFit",
    "fit_line",
    "line_angle_deg",
    "wrap_line_deg",
    "edge_position_bound_px",
    "edge_angle_bound_deg",
    "correlation_factor",
]

def wrap_line_deg(angle_deg):
    """Wrap a line orientation into (-90, 90] degrees (a line turned by 180° is itself).

    A Python or NumPy float gives a float (without an array round trip: the
    per-frame code calls this often), anything else an array.

    Examples
    --------
    >>> [float(a) for a in wrap_line_deg(np.array([-90.0, 90.0, 135.0, -135.0, 0.0]))]
    [90.0, 90.0, -45.0, 45.0, 0.0]
    >>> wrap_line_deg(-100.0)
    80.0
    """
    if isinstance(angle_deg, (float, int)):
        a = (angle_deg + 90.0) % 180.0 - 90.0
        return float(a + 180.0 if a <= -90.0 else a)
    a = np.mod(np.asarray(angle_deg, dtype=float) + 90.0, 180.0) - 90.0  # [-90, 90)
    return np.where(a <= -90.0, a + 180.0, a)


def edge_position_bound_px(*, contrast: float, noise: float, blur_px: float) -> float:
    """Cramér–Rao bound of a blurred step's position along one pixel row or column.

    ``σx ≈ 1.88·(σ/A)·√σb`` for a step of height ``contrast`` (A), white
    noise ``noise`` (σ, same units) and a Gaussian blur of ``blur_px`` (σb).

    Examples
    --------
    >>> round(edge_position_bound_px(contrast=100.0, noise=1.0, blur_px=1.0), 4)
    0.0188
    """
    return 1.88 * (noise / contrast) * math.sqrt(blur_px)


def edge_angle_bound_deg(*, contrast: float, noise: float, blur_px: float, length_px: float) -> float:
    """Cramér–Rao bound of a straight edge's orientation from one frame, degrees.

    ``σθ ≈ √12·σx / L^1.5`` with ``σx`` from :func:`edge_position_bound_px`
    and ``L`` the edge length in pixels: every row (or column) the edge
    crosses locates it to ``σx``, and a line through ``L`` such points has a
    slope variance of ``12·σx²/L³``.

    Examples
    --------
    >>> round(edge_angle_bound_deg(contrast=150.0, noise=2.0, blur_px=1.0, length_px=300.0), 6)
    0.000957
    """
    sigma_x = edge_position_bound_px(contrast=contrast, noise=noise, blur_px=blur_px)
    return math.degrees(math.sqrt(12.0) * sigma_x / length_px**1.5)


def line_angle_deg(direction, *, y_down: bool = True) -> float:
    """Orientation of a direction vector, CCW-positive, in (-90, 90].

    Parameters
    ----------
    direction : (2,) array
        ``(dx, dy)``; with ``y_down`` (image coordinates) dy is negated first.

    Examples
    --------
    >>> line_angle_deg([1.0, -1.0])  # up and to the right on screen
    45.0
    """
    dx, dy = float(direction[0]), float(direction[1])
    if y_down:
        dy = -dy
    return wrap_line_deg(math.degrees(math.atan2(dy, dx)))


@functools.lru_cache(maxsize=256)
def correlation_factor(sigma_px: float, spacing_px: float = 1.0) -> float:
    """Variance inflation of a line fit to edge points whose noise is
    correlated along the edge by a Gaussian filter of ``sigma_px``.

    Neighbouring points share noise through the filter: their correlation at
    distance d is ``exp(-d**2 / (4 sigma**2))``; the slope variance of a long
    fit grows by the sum of the correlations over the point spacing.

    Examples
    --------
    >>> round(correlation_factor(1.0), 3)
    3.545
    """
    if sigma_px <= 0:
        return 1.0
    k = np.arange(-int(np.ceil(8 * sigma_px / spacing_px)) - 1, int(np.ceil(8 * sigma_px / spacing_px)) + 2)
    return float(max(1.0, np.sum(np.exp(-((k * spacing_px) ** 2) / (4.0 * sigma_px**2)))))


@dataclass(frozen=True)
class LineFit:
    """A fitted straight line.

    Attributes
    ----------
    point_px : (2,) centroid of the inliers (weighted)
    direction : (2,) unit direction (pointing to +x, or to screen-up when vertical)
    normal : (2,) unit normal, ``direction`` turned by +90° in image axes
    angle_deg : orientation, CCW-positive with screen y up, in (-90, 90]
    sigma_deg : 1-σ uncertainty of ``angle_deg`` from the fit's covariance
    sigma_offset_px : 1-σ uncertainty of the line's position at the centroid
    scale_px : robust residual scale (1.4826 · MAD of the final residuals)
    rms_px : weighted RMS residual of the inliers
    length_px : extent of the inliers along the line
    endpoints_px : (2, 2) the inliers' extreme projections onto the line
    inliers : (N,) bool, points with non-zero final weight
    weights : (N,) final robust weights
    n_iter : IRLS iterations used
    """

    point_px: np.ndarray
    direction: np.ndarray
    normal: np.ndarray
    angle_deg: float
    sigma_deg: float
    sigma_offset_px: float
    scale_px: float
    rms_px: float
    length_px: float
    endpoints_px: np.ndarray
    inliers: np.ndarray
    weights: np.ndarray
    n_iter: int

    @property
    def n_inliers(self) -> int:
        return int(np.count_nonzero(self.inliers))

    def distance_px(self, xy) -> np.ndarray:
        """Signed distance of points to the line (along ``normal``)."""
        return (np.asarray(xy, float) - self.point_px) @ self.normal


def _tls(pts, w):
    """Weighted centroid and principal direction of points given as rows
    ``(2, N)`` (closed form for the 2x2 scatter matrix)."""
    sw = w.sum()
    c = (pts @ w) / sw
    d = pts - c[:, None]
    s = (d * w) @ d.T  # weighted scatter matrix [[sxx, sxy], [sxy, syy]]
    theta = 0.5 * math.atan2(2.0 * s[0, 1], s[0, 0] - s[1, 1])
    u = np.array([math.cos(theta), math.sin(theta)])
    return c, u


def _tukey_irls(pts, c, u, w, prior, *, tukey_c, max_iter, min_scale_px):
    """Tukey-biweight IRLS from the line ``(c, u)``: ``(c, u, weights, iterations)``.

    The scale is the MAD of the residuals, refreshed only once the weights have
    settled for it (re-estimating it each time costs a median per iteration).
    """
    scale = None
    refresh = True
    it = 0
    for it in range(1, max_iter + 1):
        r = np.array([-u[1], u[0]]) @ (pts - c[:, None])
        if refresh:
            # residuals of a TLS line through the weighted centroid are centred: the MAD is the median of |r|
            new_scale = max(MAD_TO_SIGMA * median(np.abs(r[w > 0])), min_scale_px)
            if scale is not None and abs(new_scale - scale) <= 0.05 * scale:
                break  # weights settled and the scale agrees with them
            scale = new_scale
        z = r / (tukey_c * scale)
        w_new = np.square(np.maximum(1.0 - z * z, 0.0))  # (1 - z^2)^2 inside |z| < 1, zero outside
        if prior is not None:
            w_new *= prior
        if np.count_nonzero(w_new) < 3:
            break
        c_new, u_new = _tls(pts, w_new)
        if u_new @ u < 0:
            u_new = -u_new
        refresh = np.abs(w_new - w).max() < 1e-2
        c, u, w = c_new, u_new, w_new
    return c, u, w, it


def fit_line(
    xy,
    *,
    weights=None,
    loss: str = "tukey",
    tukey_c: float = 4.685,
    max_iter: int = 30,
    min_scale_px: float = 1e-4,
    corr_factor: float = 1.0,
    y_down: bool = True,
) -> LineFit:
    """Total-least-squares line through points with iterative robust weights.

    Parameters
    ----------
    xy : (N, 2) array
        Points, N >= 3.
    weights : (N,) array, optional
        Prior weights (e.g. inverse variances); default all ones.
    loss : {"tukey", "none"}
        ``"tukey"``: Tukey's biweight on residuals scaled by the MAD, re-weighted
        until the weights settle (IRLS); ``"none"``: one plain TLS fit.
    tukey_c : float
        Biweight cut-off in robust sigmas (4.685: 95 % efficiency for Gaussian noise).
    max_iter : int
        Maximum IRLS iterations.
    min_scale_px : float
        Floor of the robust scale, so noise-free points do not reject each other.
    corr_factor : float
        Variance inflation for noise correlated between neighbouring points
        (see :func:`correlation_factor`); 1 for independent points.
    y_down : bool
        True for image coordinates (rows down); False for a y-up plane.

    Returns
    -------
    LineFit

    Notes
    -----
    The angle variance is the sandwich estimate of weighted least squares for
    the slope, ``s^2 * sum(w^2 t^2) / (sum(w t^2))^2`` times ``corr_factor``,
    with ``t`` the position along the line and ``s^2`` the weighted residual
    variance with two degrees of freedom removed.

    Examples
    --------
    >>> t = np.linspace(-50, 50, 101)
    >>> xy = np.stack([t, -0.5 * t + 3.0], axis=1)   # rises to the right on screen
    >>> xy[10, 1] += 40.0                             # one gross outlier
    >>> fit = fit_line(xy)
    >>> round(fit.angle_deg, 6), bool(fit.inliers[10])
    (26.565051, False)
    """
    xy = np.asarray(xy, dtype=np.float64)
    n = len(xy)
    if xy.ndim != 2 or xy.shape[1] != 2 or n < 3:
        raise ValueError(f"need an (N, 2) array with N >= 3 points, got shape {xy.shape}")
    # the points as two rows: arithmetic along contiguous rows is several
    # times faster than on (N, 2) columns
    pts = np.ascontiguousarray(xy.T)
    w0 = np.ones(n) if weights is None else np.asarray(weights, dtype=np.float64)
    w = w0.copy()
    c, u = _tls(pts, w)
    it = 0
    if loss == "tukey":
        c, u, w, it = _tukey_irls(pts, c, u, w, None if weights is None else w0, tukey_c=tukey_c, max_iter=max_iter, min_scale_px=min_scale_px)
    elif loss != "none":
        raise ValueError(f"loss must be 'tukey' or 'none', got {loss!r}")
    # orient: towards +x, or towards screen-up for a vertical line
    if u[0] < -1e-12 or (abs(u[0]) <= 1e-12 and (u[1] > 0 if y_down else u[1] < 0)):
        u = -u
    nrm = np.array([-u[1], u[0]])
    t, r = np.array([u, nrm]) @ (pts - c[:, None])  # along and across the line
    inl = w > 0
    n_in = int(np.count_nonzero(inl))
    # zero weights add nothing: sums over all points are sums over the inliers
    sw = float(w.sum())
    wr2 = float(w @ (r * r))
    s2 = wr2 / sw * n_in / max(n_in - 2, 1)
    wt2 = w * (t * t)
    stt = float(wt2.sum())
    var_slope = s2 * float(w @ wt2) / stt**2 * corr_factor if stt > 0 else math.inf
    var_off = s2 * float(w @ w) / sw**2 * corr_factor
    scale = MAD_TO_SIGMA * median(np.abs(r[inl]))
    t_in = t[inl]
    t_lo, t_hi = float(t_in.min()), float(t_in.max())
    ends = c + np.array([[t_lo], [t_hi]]) * u
    return LineFit(
        point_px=c,
        direction=u,
        normal=nrm,
        angle_deg=line_angle_deg(u, y_down=y_down),
        sigma_deg=math.degrees(math.sqrt(var_slope)),
        sigma_offset_px=math.sqrt(var_off),
        scale_px=scale,
        rms_px=math.sqrt(wr2 / sw),
        length_px=t_hi - t_lo,
        endpoints_px=ends,
        inliers=inl,
        weights=w,
        n_iter=it,
    )

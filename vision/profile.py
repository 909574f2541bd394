"""A blurred straight step fitted to the raw pixels along an edge: the angle at the
Cramér–Rao bound, with a 1-σ that includes the model's lack of fit.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

from jawgauge.robust import median

from .linefit import LineFit, line_angle_deg
from .special import half_erfc_and_gauss

__all__ = ["ProfileFit", "fit_edge_profile"]


def _robust_scale(r) -> float:
    """Noise sigma from the 90 % smallest squared residuals.

    Unlike the MAD it does not collapse to zero on quantised images, where
    most residuals of a flat area are exactly 0. For Gaussian noise the
    mean square below the 90 % quantile is 0.6231 sigma^2.
    """
    r = np.asarray(r, float)
    r2 = r * r
    k = max(int(0.9 * len(r2)), 1)
    part = np.partition(r2, k - 1)[:k]
    return float(np.sqrt(part.sum() / k / 0.6231))


def _band_pixels(c, u, n, t0, t1, band, w, h):
    """Integer pixel coordinates within ``band`` of the line stretch c + t u, t in [t0, t1],
    and each pixel's position ``t`` along the line.

    Walks the line's major axis (one column, or one row, at a time) and takes
    the pixels across it, so the cost follows the band, not its bounding box.
    """
    major = 0 if abs(u[0]) >= abs(u[1]) else 1
    minor = 1 - major
    p0, p1 = c + t0 * u, c + t1 * u
    lo, hi = sorted((p0[major], p1[major]))
    a = np.arange(int(np.ceil(lo)), int(np.floor(hi)) + 1)
    size = (w, h)
    a = a[(a >= 0) & (a < size[major])]
    if a.size == 0:
        return np.zeros(0, int), np.zeros(0, int), np.zeros(0)
    # the line's minor coordinate at each major coordinate; the band spans band/|n_minor|
    centre = c[minor] + (a - c[major]) * (u[minor] / u[major])
    half = band / max(abs(n[minor]), 1e-6)
    k = int(np.ceil(half))
    off = np.arange(-k - 1, k + 2)
    b = np.rint(centre).astype(int)[:, None] + off[None, :]
    # offsets from c along the major axis (one per row of b) and the minor axis
    da = (a - c[major])[:, None]
    db = b - c[minor]
    d = da * n[major] + db * n[minor]
    t = da * u[major] + db * u[minor]
    ok = (np.abs(d) <= band) & (t >= t0) & (t <= t1) & (b >= 0) & (b < size[minor])
    f = np.flatnonzero(ok)
    aa = a[f // b.shape[1]]
    bb = b.ravel()[f]
    xx, yy = (aa, bb) if major == 0 else (bb, aa)
    return xx, yy, t.ravel()[f]


@dataclass(frozen=True)
class ProfileFit:
    """A straight blurred step fitted to the pixel intensities (see :func:`fit_edge_profile`).

    Attributes
    ----------
    point_px, direction, normal : line through ``point_px`` (image axes);
        ``normal`` points from dark to bright
    angle_deg, sigma_deg : orientation (CCW-positive, screen y up) and its 1-σ,
        which includes the lack of fit (``sigma_noise_deg * sqrt(lack_of_fit)``)
    sigma_noise_deg : the 1-σ that the pixel noise alone explains
    lack_of_fit : reduced χ² of the edge's local positions along its length
        (blocks of ``block_px``) about the fitted line, floored at 1: above 1 the
        pixels hold structure the model lacks (texture, compression, a bend)
    sigma_offset_px : 1-σ of the line's position across the edge
    contrast : fitted step height at the middle of the stretch (image units)
    blur_px : fitted Gaussian blur of the step (pixels)
    noise : robust residual scale (intensity units)
    n_pixels : pixels used (non-zero weight)
    endpoints_px : (2, 2) ends of the fitted stretch
    converged : whether the fit settled
    """

    point_px: np.ndarray
    direction: np.ndarray
    normal: np.ndarray
    angle_deg: float
    sigma_deg: float
    sigma_offset_px: float
    contrast: float
    blur_px: float
    noise: float
    n_pixels: int
    endpoints_px: np.ndarray
    converged: bool
    sigma_noise_deg: float = float("nan")
    lack_of_fit: float = 1.0


@dataclass(frozen=True)
class _Band:
    """The pixels of the band around a starting line, as the fit needs them."""

    pxy: np.ndarray  # (2, N) pixel centres relative to the starting point c
    val: np.ndarray  # (N,) intensities
    t: np.ndarray  # (N,) position along the starting line
    basis: np.ndarray  # (k+1, N) level polynomial in tau = normalised position along the edge
    c: np.ndarray
    t0: float
    owner: np.ndarray | None = None  # (N,) stretch of each pixel when stretches have levels of their own
    yx: tuple | None = None  # the pixels' integer (rows, columns), to sample a background image
    tau: np.ndarray | None = None  # (N,) position along the whole edge, -1 … 1 (the blur's slope)

    def take(self, keep) -> "_Band":
        """The band's pixels where ``keep``."""
        return _Band(self.pxy[:, keep], self.val[keep], self.t[keep], np.ascontiguousarray(self.basis[:, keep]), self.c, self.t0,
                     None if self.owner is None else self.owner[keep], None if self.yx is None else (self.yx[0][keep], self.yx[1][keep]),
                     None if self.tau is None else self.tau[keep])


def _take_band(img, line: LineFit, ranges, band, level_order, own_levels=False) -> _Band | None:
    h, w = img.shape
    u0 = np.asarray(line.direction, float)
    n0 = np.asarray(line.normal, float)
    c = np.asarray(line.point_px, float)
    t0, t1 = float(ranges[:, 0].min()), float(ranges[:, 1].max())
    xx, yy, tt = _band_pixels(c, u0, n0, t0, t1, band, w, h)
    where = np.zeros(tt.size, np.int64)
    if len(ranges) > 1:
        inside = (tt[:, None] >= ranges[None, :, 0]) & (tt[:, None] <= ranges[None, :, 1])
        keep = np.any(inside, axis=1)
        xx, yy, tt, where = xx[keep], yy[keep], tt[keep], np.argmax(inside[keep], axis=1)
    if xx.size < 20:
        return None
    owner = None
    tau_all = (tt - 0.5 * (t0 + t1)) / max(0.5 * (t1 - t0), 1.0)
    if own_levels and len(ranges) > 1:
        owner = where
        # each stretch its own level polynomials: the contrast may change size or sign between them
        lo, hi = ranges[where, 0], ranges[where, 1]
        tau = (tt - 0.5 * (lo + hi)) / np.maximum(0.5 * (hi - lo), 1.0)
        one = np.vander(tau, level_order + 1, increasing=True).T
        basis = np.zeros((len(ranges) * (level_order + 1), tt.size))
        for r in range(len(ranges)):  # a handful of stretches, not pixels
            basis[r * (level_order + 1):(r + 1) * (level_order + 1), where == r] = one[:, where == r]
    else:
        tau = (tt - 0.5 * (t0 + t1)) / max(0.5 * (t1 - t0), 1.0)
        basis = np.vander(tau, level_order + 1, increasing=True).T  # rows 1, tau, tau^2 ...
    return _Band(np.stack([xx - c[0], yy - c[1]]), img[yy, xx].astype(np.float64), tt, np.ascontiguousarray(basis), c, t0, owner, (yy, xx), tau_all)


#: the geometric parameters every model starts with: the normal's angle, the offset, and the
#: log-blur at the middle of the edge and its slope along it
_GEO = 4


def _blur_and_distance(q, band):
    """Distances across (from the trial line) and along, and the blur ``s(tau) =
    exp(ls0 + ls1·tau)``: motion blur grows with the distance from the pivot, defocus
    changes across the field, so the blur may change along the edge."""
    phi, rho, ls0, ls1 = q[:_GEO]
    cphi, sphi = math.cos(phi), math.sin(phi)
    s = np.exp(ls0 + ls1 * band.tau)
    dt = np.array([[cphi, sphi], [-sphi, cphi]]) @ band.pxy  # across, along
    return (dt[0] - rho) / s, dt[1], s


def _cdf_and_gauss(z):
    """``Φ(z)`` and ``exp(-z²/2)`` in one pass (float32, to 4e-7: far below any pixel noise)."""
    return half_erfc_and_gauss(np.multiply(z, -1.0 / math.sqrt(2.0), dtype=np.float32))


def _geometric_rows(J, g, z, t, s, tau):
    """The Jacobian's rows of the geometric parameters, from ``g = dI/dd``."""
    np.multiply(g, t, out=J[0])  # d/dphi
    np.negative(g, out=J[1])  # d/drho
    np.multiply(J[1], z, out=J[2])
    J[2] *= s  # d/dlog(s) at the middle
    np.multiply(J[2], tau, out=J[3])  # d/d(slope of log s)


class _StepModel:
    """``I = B(tau) + A(tau)·Phi((d - rho)/s(tau))``: a straight step blurred by a Gaussian of
    ``s`` px whose levels change smoothly along the edge (polynomials in tau).

    Parameters ``q = [phi, rho, ls0, ls1, a_0..a_k, b_0..b_k]``, ``phi`` the
    normal's angle in image axes, ``d`` a pixel's distance along that normal.
    """

    def __init__(self, band: _Band):
        self.band = band
        self.k = band.basis.shape[0]
        self.n_par = _GEO + 2 * self.k
        self.J = np.zeros((self.n_par, band.val.size))
        self.J[_GEO + self.k:] = band.basis  # d/db_j does not depend on q
        self.prior = None  # per-pixel weights known beforehand (none: all pixels alike)
        self.tukey_c = None  # the robust fit's cut-off, for its covariance

    def levels(self, q):
        k = self.k
        return q[_GEO:_GEO + k] @ self.band.basis, q[_GEO + k:] @ self.band.basis

    def residuals(self, q):
        """Residuals and what the Jacobian needs: z = d/s, the CDF, t along the trial line, s,
        the contrast and the Gaussian ``exp(-z²/2)``."""
        z, t, s = _blur_and_distance(q, self.band)
        cdf, gauss = _cdf_and_gauss(z)
        A, B = self.levels(q)
        return self.band.val - (B + A * cdf), (z, cdf, t, s, A, gauss)

    def jacobian(self, aux):
        z, cdf, t, s, A, gauss = aux
        J = self.J
        g = A * gauss / (math.sqrt(2 * math.pi) * s)  # dI/dd
        _geometric_rows(J, g, z, t, s, self.band.tau)
        np.multiply(self.band.basis, cdf, out=J[_GEO:_GEO + self.k])  # d/da_j
        return J


class _OccluderModel:
    """``I = (g·S + o)·(1 - C) + J(tau)·C``: the jaw, of level ``J`` (a polynomial along the
    edge), in front of a known static scene ``S`` (its pixels from the background image,
    up to a gain and an offset), with ``C = Phi(side·(d - rho)/s)`` the jaw's blurred
    coverage. Texture, clutter and objects behind the jaw are in ``S``: where the scene
    behind is darker than the jaw the edge's contrast flips, and the model with it.

    Parameters ``q = [phi, rho, ls0, ls1, j_0..j_k, g, o]``; ``side`` (+1/-1) says on which
    side of the starting line's normal the jaw lies.
    """

    def __init__(self, band: _Band, scene: np.ndarray, side: float):
        self.band = band
        self.scene = scene
        self.side = float(side)
        self.k = band.basis.shape[0]
        self.n_par = _GEO + self.k + 2
        self.J = np.zeros((self.n_par, band.val.size))
        self.prior = None  # set from the scene's views: its median is noisier where fewer frames saw it
        self.tukey_c = None  # the robust fit's cut-off, for its covariance

    def residuals(self, q):
        z, t, s = _blur_and_distance(q, self.band)
        cover, gauss = _cdf_and_gauss(self.side * z)
        jaw = q[_GEO:_GEO + self.k] @ self.band.basis
        back = q[_GEO + self.k] * self.scene + q[_GEO + 1 + self.k]
        contrast = back - jaw  # the step seen along the normal, signed like the step model's
        return self.band.val - (back + (jaw - back) * cover), (z, cover, t, s, contrast * -self.side, gauss)

    def jacobian(self, aux):
        z, cover, t, s, A, gauss = aux
        J = self.J
        # dI/dd = (jaw - back)·phi(side z)·side/s = A·phi(z)/s, as in the step model
        g = A * gauss / (math.sqrt(2 * math.pi) * s)
        _geometric_rows(J, g, z, t, s, self.band.tau)
        np.multiply(self.band.basis, cover, out=J[_GEO:_GEO + self.k])
        np.multiply(self.scene, 1.0 - cover, out=J[_GEO + self.k])
        np.subtract(1.0, cover, out=J[_GEO + 1 + self.k])
        return J


def _has_structure(band: _Band, scene, d0, side, blur_px, views, noise) -> bool:
    """Whether the scene beside the edge (on the side away from the jaw) holds more than smooth
    levels: its residual from a polynomial along the edge and a slope across it exceeds twice
    the noise a median of its views has."""
    off = np.isfinite(scene) & (side * d0 < -(2.0 * float(blur_px) + 1.0))
    if np.count_nonzero(off) < 3 * band.basis.shape[0] + 10:
        return True  # too little to tell: let the scene speak
    X = np.vstack([band.basis[:, off], d0[off]]).T
    coef, *_ = np.linalg.lstsq(X, scene[off], rcond=None)
    resid = scene[off] - X @ coef
    n = np.maximum(np.asarray(views, np.float64)[band.yx][off], 1.0) if views is not None else np.full(resid.size, 10.0)
    expected = noise * np.sqrt(0.5 * math.pi / n)
    return bool(np.sqrt(np.mean(resid**2)) > 2.0 * np.sqrt(np.mean(expected**2)))


def _start_occluder(band: _Band, scene, phi: float, half_band: float, side: float, k: int):
    """Jaw levels from the pixels clearly on the jaw's side; gain 1 and offset 0 for the scene,
    refined by a straight-line fit of the background side's pixels against the scene's."""
    d = band.pxy[0] * math.cos(phi) + band.pxy[1] * math.sin(phi)
    jaw_px, back_px = side * d > half_band / 2, side * d < -half_band / 2
    coef = np.zeros(k)
    if np.count_nonzero(jaw_px) > 3 * k:
        coef, *_ = np.linalg.lstsq(band.basis.T[jaw_px], band.val[jaw_px], rcond=None)
    else:
        coef[0] = band.val[jaw_px].mean() if jaw_px.any() else band.val.mean()
    gain, offset = 1.0, 0.0
    if np.count_nonzero(back_px) > 10 and np.ptp(scene[back_px]) > 1e-6:
        gain, offset = np.polyfit(scene[back_px], band.val[back_px], 1)
        if not (0.5 < gain < 2.0):
            gain, offset = 1.0, float(np.median(band.val[back_px] - scene[back_px]))
    return np.concatenate([[phi, 0.0], coef, [gain, offset]])


def _start_levels(band: _Band, phi: float, half_band: float, k: int):
    """Polynomial levels fitted to the pixels clearly on either side of the starting line."""
    d = band.pxy[0] * math.cos(phi) + band.pxy[1] * math.sin(phi)
    lo, hi = d < -half_band / 2, d > half_band / 2
    V = band.basis.T
    q = []
    for side in (lo, hi):
        if np.count_nonzero(side) > 3 * k:
            Vs = V[side]  # normal equations: a k x k solve, far cheaper than lstsq's SVD
            coef = np.linalg.solve(Vs.T @ Vs + 1e-12 * np.eye(k), Vs.T @ band.val[side])
        else:
            coef = np.zeros(k)
            coef[0] = band.val[side].mean() if side.any() else band.val.mean()
        q.append(coef)
    B, hi_lv = q
    return hi_lv - B, B  # contrast A = bright - dark, base B


def _lm_solve(model, q, keep_px, *, max_iter, tukey_c, settled_start=False):
    """Least squares to convergence, then Tukey weights from its residuals and the weighted
    fit to convergence: weights taken from a fit that has not settled yet (a wrong start
    blur, say) down-weight the pixels along the edge unevenly and tilt the line. From a
    ``settled_start`` (the last frame's blur, a tracked line) one step settles enough."""
    base = keep_px.astype(float) if model.prior is None else keep_px * model.prior
    plain = _lm_iterate(model, q, base, max_iter=1 if settled_start else max_iter)
    if plain is None:
        return None
    q, _, r, aux = plain
    scale = max(_robust_scale(r[keep_px]), 1e-9 * max(float(np.max(np.abs(q[_GEO:]))), 1e-9))
    u = r / (tukey_c * scale)
    wts = np.where(np.abs(u) < 1, (1 - u * u) ** 2, 0.0) * base
    weighted = _lm_iterate(model, q, wts, max_iter=max_iter, at=(r, aux))
    if weighted is None:
        return None
    q, converged, r, aux = weighted
    model.tukey_c = tukey_c
    return q, wts, converged, r, aux


def _lm_iterate(model: _StepModel, q, wts, *, max_iter, at=None):
    """Levenberg–Marquardt on the weighted residuals until every step is a small fraction of
    its own uncertainty (or no step lowers the cost). ``at``: the residuals at ``q``, if known."""
    n_par = model.n_par
    lam = 1e-3
    converged = False
    r, aux = model.residuals(q) if at is None else at
    for it in range(max_iter):
        cost = float((wts * r) @ r)
        JW = model.jacobian(aux) * wts
        H = JW @ model.J.T
        grad = JW @ r
        h_diag = H.diagonal().copy()
        for _ in range(12):  # damp until the weighted cost goes down
            damped = H.copy()
            damped.flat[::n_par + 1] = (h_diag + lam * h_diag) + 1e-12
            try:
                step = np.linalg.solve(damped, grad)
            except np.linalg.LinAlgError:
                return None
            q_try = q + step
            r_try, aux_try = model.residuals(q_try)
            if float((wts * r_try) @ r_try) <= cost:
                lam = max(lam / 10.0, 1e-9)
                break
            lam *= 10.0
        else:
            converged = True  # no step lowers the cost: at the minimum
            break
        q, r, aux = q_try, r_try, aux_try
        noise2 = cost / max(float(wts.sum()), 1e-12)
        try:
            sd = np.sqrt(np.maximum(np.linalg.inv(H + 1e-12 * np.eye(n_par)).diagonal() * noise2, 1e-30))
        except np.linalg.LinAlgError:
            return None
        if np.all((np.abs(step) < 0.03 * sd) | (np.abs(step) < 1e-12)):
            converged = True
            break
    return q, converged, r, aux


def _inconsistent_stretches(band: _Band, model_contrast, r, z, wts, check_px):
    """Stretches of ``check_px`` whose mean residual on either side of the edge is off by more
    than 5 standard errors and 2 % of the contrast: clutter or a shadow behind the edge there."""
    chk = np.maximum(np.floor((band.t - band.t0) / check_px).astype(np.int64), 0)
    n_chk = int(chk.max()) + 1
    used = wts > 0
    noise = _robust_scale(r[used]) if np.any(used) else 0.0
    # per stretch, pixels and summed residuals on the dark side (z < -1, column 0)
    # and the bright side (z > 1, column 1) of the edge; column 2 the rest
    side = (z > 1.0) + 2 * (np.abs(z) <= 1.0)
    key = 3 * chk + side
    n_k = np.bincount(key, minlength=3 * n_chk).reshape(n_chk, 3)[:, :2]
    m_k = np.bincount(key, weights=r, minlength=3 * n_chk).reshape(n_chk, 3)[:, :2] / np.maximum(n_k, 1)
    level_tol = 0.02 * median(np.abs(model_contrast))
    bad = np.any((n_k >= 5) & (np.abs(m_k) > 5.0 * noise / np.sqrt(np.maximum(n_k, 1)) + level_tol), axis=1)
    return bad[chk], noise


@functools.lru_cache(maxsize=8)
def _tukey_variance_factor(c: float) -> float:
    """How much more variance Tukey's M-estimator (cut-off ``c`` robust sigmas) has under
    Gaussian noise than the weighted-least-squares sandwich with its weights claims:
    ``(E[ψ²] / E[ψ']²) / (E[w·r²] / E[w] · E[w²] / E[w]²)``, by quadrature (1.25 at c = 4.685,
    i.e. 12 % more σ).

    Examples
    --------
    >>> round(_tukey_variance_factor(4.685), 3)
    1.253
    """
    x = np.linspace(-c, c, 20001)
    pdf = np.exp(-0.5 * x * x) / math.sqrt(2.0 * math.pi)
    u = x / c
    w = (1.0 - u * u) ** 2
    slope = (1.0 - u * u) * (1.0 - 5.0 * u * u)  # ψ'(x) for ψ = w·x
    mean = lambda f: float(np.trapezoid(f * pdf, x))  # noqa: E731
    true = mean((w * x) ** 2) / mean(slope) ** 2
    claimed = mean(w * x * x) / mean(w) * mean(w * w) / mean(w) ** 2
    return true / claimed


def _covariance(model, q, wts, r, aux):
    """The robust fit's covariance, and the residual variance.

    The weighted-least-squares sandwich ``s²·H⁻¹ (Σ w²·J·Jᵀ) H⁻¹`` with
    ``H = Σ w·J·Jᵀ``, times the asymptotic correction of Tukey's M-estimator
    (:func:`_tukey_variance_factor`): the weights depend on the residuals, so
    the fit is noisier than a fit with those weights given would be (about
    12 % in σ for Gaussian noise).
    """
    J = model.jacobian(aux)
    used = wts > 0
    n_used = int(np.count_nonzero(used))
    dof = max(n_used - model.n_par, 1)
    s2 = float((wts * r) @ r / wts.sum() * n_used / dof)
    JW = J * wts
    Hinv = np.linalg.inv(JW @ J.T)
    factor = _tukey_variance_factor(float(model.tukey_c)) if model.tukey_c is not None else 1.0
    return factor * s2 * Hinv @ ((JW * wts) @ J.T) @ Hinv, s2, J


def lack_of_fit_block_px(length_px: float) -> float:
    """The block length of the lack-of-fit test for an edge of ``length_px``: 12 px, shorter on
    short edges (a sixth of the length, at least 4 px) so that they too have blocks enough.

    A block must be longer than the noise's correlation along the edge (compressed and
    demosaiced pixels are correlated over 2–3 px), and an edge needs about six of them for the
    test to see a wobble of its position: on a 19 px stretch one 12 px block saw nothing,
    and ``sigma_deg`` kept only the white noise.

    Examples
    --------
    >>> [lack_of_fit_block_px(n) for n in (19.0, 48.0, 300.0)]
    [4.0, 8.0, 12.0]
    """
    return float(min(12.0, max(4.0, length_px / 6.0)))


def _lack_of_fit(model: _StepModel, g, wts, r, s2, block_px) -> float:
    """Reduced χ² of the edge's local positions about the fitted line, floored at 1.

    In each block of ``block_px`` along the edge, one Gauss–Newton step on the
    offset alone gives the local position of the edge relative to the fitted
    line and its variance under white noise. Noise alone gives a reduced χ² of
    about 1; texture behind the edge, compression blocks or a bend give more,
    and the angle's σ is scaled by its square root (a scale factor, as when
    combining discrepant measurements). ``g`` is the Jacobian's row of the offset.
    """
    band = model.band
    if block_px is None:
        block_px = lack_of_fit_block_px(float(band.t.max() - band.t.min()))
    blk = np.floor((band.t - band.t0) / block_px).astype(np.int64)
    n_blk = int(blk.max()) + 1
    if n_blk < 4:
        return 1.0
    gw = g * wts
    info = np.bincount(blk, weights=gw * g, minlength=n_blk)
    score = np.bincount(blk, weights=gw * r, minlength=n_blk)
    tb = np.bincount(blk, weights=gw * g * band.t, minlength=n_blk)
    good = info > 1e-12 * max(info.max(), 1e-300)
    if np.count_nonzero(good) < 4:
        return 1.0
    delta = score[good] / info[good]  # local offset of the edge, px
    var = s2 / info[good]
    t_b = tb[good] / info[good]
    # what is left of the local offsets once a line (offset + rotation) is taken out
    X = np.stack([np.ones_like(t_b), t_b], axis=1) / np.sqrt(var)[:, None]
    y = delta / np.sqrt(var)
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    chi2 = float(np.sum((y - X @ coef) ** 2))
    return max(1.0, chi2 / (len(delta) - 2))


def _contrast_keeps_sign(A, band: _Band) -> bool:
    """Within each stretch with levels of its own the fitted contrast never changes sign."""
    if band.owner is None:
        return bool(np.all(np.sign(A) == np.sign(A[0])))
    for r in np.unique(band.owner):
        a = A[band.owner == r]
        if not np.all(np.sign(a) == np.sign(a[0])):
            return False
    return True


def fit_edge_profile(
    image,
    line: LineFit,
    *,
    t_range_px: tuple[float, float] | None = None,
    blur_px: float = 1.0,
    band_px: float | None = None,
    level_order: int = 2,
    max_iter: int = 12,
    tukey_c: float = 4.685,
    check_px: float = 24.0,
    block_px: float | None = None,
    own_levels: bool = False,
    background=None,
    jaw_side: float | None = None,
    background_views=None,
    background_noise: float | None = None,
    settled_start: bool = False,
) -> ProfileFit | None:
    """Refine a line by fitting a blurred step to the raw pixels around it.

    The model is ``I = B(τ) + A(τ)·Φ(d / s)`` with ``d`` the signed distance
    of a pixel centre from the line, ``Φ`` the normal CDF, ``s`` the blur and
    ``τ`` the normalised position along the edge: a straight step edge
    blurred by a Gaussian whose two levels may change smoothly along the edge
    (polynomials of ``level_order`` in ``τ``), as vignetting, uneven light or
    a shaded background make them do. Its parameters are found by
    Levenberg–Marquardt with Tukey weights on the residuals, so clutter pixels
    in the band lose their say. This is the maximum-likelihood estimate under
    white Gaussian noise, so its angle error reaches the Cramér–Rao bound that
    the edge points' line fit (which sees each pixel only through a filter)
    misses by a factor of about two.

    Parameters
    ----------
    image : 2-D float array
        The grey image (any intensity scale).
    line : LineFit
        Starting line (from :func:`~jawgauge.vision.linefit.fit_line` on edge points).
    t_range_px : (float, float) or list of them, optional
        Stretch(es) along the line, relative to ``line.point_px``; default the
        line's inlier extent. Several stretches skip the gaps between them.
    blur_px : float
        Starting blur (e.g. the edge points' profile width).
    band_px : float, optional
        Half-width of the band of pixels used; default ``3 * blur_px + 3``:
        the step itself lies within 3 blur sigmas, and a few pixels of level
        beyond it on either side pin the levels, which a shift of the edge
        would otherwise absorb.
    level_order : int
        Degree of the level polynomials along the edge (0: constant levels).
        A linear term costs a little efficiency (a level tilt along the edge
        and a rotation look partly alike); the band's plateaus keep that small.
    check_px : float
        After the first fit, stretches of this length whose mean residual on
        either side of the edge is off by more than 5 standard errors (and 2 %
        of the contrast) are left out, and the fit is repeated once.
    block_px : float, optional
        Block length for the lack-of-fit test that scales ``sigma_deg``
        (default: :func:`lack_of_fit_block_px` of the band's length, 12 px on long edges).
    own_levels : bool
        Give each stretch of ``t_range_px`` its own level polynomials, so the
        contrast may change in size or sign from one to the next (the jaw's
        edge passing in front of something darker than the jaw).
    background : 2-D array like ``image``, optional
        The static scene behind the jaw (e.g. the median of frames in which
        the jaw moved), in the same pixels and intensity scale. With it and
        ``jaw_side``, the side of the edge away from the jaw is modelled by
        the scene itself, up to a gain and an offset, instead of by smooth
        levels (see ``_OccluderModel``): texture, clutter and objects behind
        the jaw no longer pull the edge.
    jaw_side : {+1, -1}, optional
        On which side of ``line.normal`` the jaw lies (needed with ``background``).
    background_views : 2-D array like ``image``, optional
        How many frames each background pixel is the median of: a median of
        ``n`` frames has a variance of ``(π/2)·σ²/n``, so pixels on the
        scene's side of the edge weigh ``1 / (1 + (π/2)/n)``.
    background_noise : float, optional
        The frames' pixel noise (the scene's ``noise``). With it the scene is
        used only where it has structure beside the edge that smooth levels
        cannot follow (its residual from them more than twice its own noise):
        elsewhere the smooth levels are the better model (the scene's median
        adds its own noise), and they are fitted instead.
    settled_start : bool
        ``line`` and ``blur_px`` are already close (the last frame's fit, when
        tracking): one least-squares step, rather than a fit to convergence,
        comes before the robust weights are set.

    Returns
    -------
    ProfileFit, or None when the band holds too few pixels or the fit fails.

    Examples
    --------
    >>> from scipy.special import erf
    >>> from jawgauge.vision.linefit import fit_line
    >>> y, x = np.mgrid[0:80, 0:120].astype(float)
    >>> a = np.radians(20.0)
    >>> d = (x - 60) * np.sin(a) + (y - 40) * np.cos(a)
    >>> img = 0.2 + 0.5 * 0.5 * (1 + erf(d / (1.3 * np.sqrt(2))))
    >>> start = fit_line(np.array([[40.0, 40 + 20 * np.tan(a)], [80.0, 40 - 20 * np.tan(a)], [60.0, 40.0]]), loss="none")
    >>> p = fit_edge_profile(img, start, t_range_px=(-40, 40), blur_px=1.0)
    >>> round(p.angle_deg, 6), round(p.blur_px, 4), round(p.contrast, 4)
    (20.0, 1.3, 0.5)
    """
    img = np.asarray(image, dtype=np.float64 if np.asarray(image).dtype == np.float64 else np.float32)
    ranges = _stretch_ranges(line, t_range_px)
    if ranges is None:
        return None
    half_band = float(band_px) if band_px is not None else 3.0 * float(blur_px) + 3.0
    band = _take_band(img, line, ranges, half_band, int(level_order), own_levels)
    if band is None:
        return None
    n0 = np.asarray(line.normal, float)
    phi0 = math.atan2(n0[1], n0[0])
    geo0 = (phi0, math.log(max(blur_px, 0.3)))
    built = None
    if background is not None and jaw_side is not None:
        built = _occluder_start(band, background, background_views, background_noise, jaw_side, geo0, blur_px, half_band)
    if built is None:  # smooth levels: no scene, or nothing in it beside the edge they cannot follow
        built = _step_start(band, geo0, half_band)
    return _fit(*built, max_iter=max_iter, tukey_c=tukey_c, check_px=check_px, block_px=block_px, settled_start=settled_start)


def _stretch_ranges(line: LineFit, t_range_px):
    """``(k, 2)`` sorted, non-empty stretches along ``line`` (default its inlier extent), or None."""
    if t_range_px is None:
        t_in = (line.endpoints_px - np.asarray(line.point_px, float)) @ np.asarray(line.direction, float)
        t_range_px = (float(t_in.min()), float(t_in.max()))
    ranges = np.sort(np.atleast_2d(np.asarray(t_range_px, dtype=float)), axis=1)
    ranges = ranges[ranges[:, 1] > ranges[:, 0]]
    return ranges if len(ranges) else None


def _step_start(band: _Band, geo0, half_band):
    model = _StepModel(band)
    A0, B0 = _start_levels(band, geo0[0], half_band, model.k)
    return model, np.concatenate([[geo0[0], 0.0, geo0[1], 0.0], A0, B0])


def _occluder_start(band: _Band, background, views, noise, side, geo0, blur_px, half_band):
    """The occluder model and its start, or None where the scene is unknown along most of the
    edge, or (``noise`` given) has no structure beside it that smooth levels cannot follow."""
    phi0 = geo0[0]
    scene = np.asarray(background, np.float64)[band.yx]
    d0 = band.pxy[0] * math.cos(phi0) + band.pxy[1] * math.sin(phi0)
    # deep on the jaw's side the scene does not enter the model (the jaw covers it), and
    # there it is often unknown (the jaw lay there in most frames); elsewhere it must be known
    deep = side * d0 > 3.0 * float(blur_px) + 1.0
    known = np.isfinite(scene) | deep
    if np.count_nonzero(known & ~deep) < max(20, 0.3 * np.count_nonzero(~deep)):
        return None
    if not known.all():
        band, scene, d0 = band.take(known), scene[known], d0[known]
    if noise is not None and not _has_structure(band, scene, d0, side, blur_px, views, noise):
        return None
    model = _OccluderModel(band, scene, side)
    start = _start_occluder(band, np.where(np.isfinite(scene), scene, 0.0), phi0, half_band, side, model.k)
    # where the scene is unknown, the jaw's own level: the model's (1 - C)·(S - J) stays ~0 there
    model.scene = np.where(np.isfinite(scene), scene, start[2] if model.k else 0.0)
    if views is not None:
        seen = np.asarray(views, np.float64)[band.yx]
        beside = ndtr(-side * d0 / max(float(blur_px), 0.3))  # 1 - the jaw's coverage
        model.prior = 1.0 / (1.0 + 0.5 * math.pi * beside**2 / np.maximum(seen, 1.0))
    return model, np.concatenate([start[:2], [geo0[1], 0.0], start[2:]])


def _fit(model, q0, *, max_iter, tukey_c, check_px, block_px, settled_start):
    """The robust fit, once more without stretches whose levels differ from the rest (clutter
    behind the edge, a shadow would tilt it), and the result."""
    band = model.band
    fitted = _lm_solve(model, q0, np.ones(band.val.size, bool), max_iter=max_iter, tukey_c=tukey_c, settled_start=settled_start)
    if fitted is None:
        return None
    q, wts, converged, r, aux = fitted
    bad, noise = _inconsistent_stretches(band, aux[4], r, aux[0], wts, check_px)
    refit = False
    if np.any(bad) and np.count_nonzero(~bad) >= 20:
        again = _lm_solve(model, q.copy(), ~bad, max_iter=max_iter, tukey_c=tukey_c, settled_start=True)
        if again is not None:
            q, wts, converged, r, aux = again
            refit = True
    return _finish(model, q, wts, converged, r, aux, noise if not refit else None, block_px)


def _finish(model, q, wts, converged, r, aux, noise, block_px) -> ProfileFit | None:
    """The line, its covariance and the lack of fit, as a :class:`ProfileFit`."""
    band = model.band
    A = aux[4]
    # the normal points from dark to bright where the edge's pixels mostly are
    A_mid = float(np.median(A))
    if not np.all(np.isfinite(q)) or abs(A_mid) < 1e-12:
        return None
    if isinstance(model, _StepModel) and not _contrast_keeps_sign(A, band):
        return None
    used = wts > 0
    try:
        cov, s2, J = _covariance(model, q, wts, r, aux)
    except np.linalg.LinAlgError:
        return None
    lof = _lack_of_fit(model, J[1], wts, r, s2, block_px)
    scale = max(_robust_scale(r[used]) if noise is None else noise, 1e-12)
    phi, rho, ls = (float(v) for v in q[:3])  # ls: the log-blur at the middle of the edge
    if A_mid < 0:  # keep the normal pointing from dark to bright
        phi += np.pi
        rho, A_mid = -rho, -A_mid
    nrm = np.array([math.cos(phi), math.sin(phi)])
    u = np.array([nrm[1], -nrm[0]])
    if u[0] < -1e-12 or (abs(u[0]) <= 1e-12 and u[1] > 0):
        u = -u
    point = band.c + rho * nrm
    # positions along the line from its point (u is normal to nrm: rho drops out)
    tu = (u @ band.pxy)[used]
    ends = point + np.array([[tu.min()], [tu.max()]]) * u
    sigma_noise = math.degrees(math.sqrt(max(cov[0, 0], 0.0)))
    return ProfileFit(
        point_px=point,
        direction=u,
        normal=nrm,
        angle_deg=line_angle_deg(u, y_down=True),
        sigma_deg=sigma_noise * math.sqrt(lof),
        sigma_offset_px=math.sqrt(max(cov[1, 1], 0.0) * lof),
        contrast=float(A_mid),
        blur_px=float(math.exp(ls)),
        noise=scale,
        n_pixels=int(np.count_nonzero(used)),
        endpoints_px=ends,
        converged=converged,
        sigma_noise_deg=sigma_noise,
        lack_of_fit=lof,
    )

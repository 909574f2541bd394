"""A blurred straight step fitted to the raw pixels along an edge: the angle at the
Cramér–Rao bound, with a 1-σ that includes the model's lack of fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from jawgauge.robust import median

from .linefit import LineFit, line_angle_deg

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
    angle_deg, sigma_deg : orientation (CCW-positive, screen y up) and its 1-σ
    sigma_offset_px : 1-σ of the line's position across the edge
    contrast : fitted step height (image intensity units)
    blur_px : fitted Gaussian blur of the step (pixels)
    noise : robust residual scale (intensity units)
    n_pixels : pixels used (non-zero weight)
    endpoints_px : (2, 2) ends of the fitted stretch
    converged : whether Gauss–Newton settled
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


def fit_edge_profile(
    image,
    line: LineFit,
    *,
    t_range_px: tuple[float, float] | None = None,
    blur_px: float = 1.0,
    band_px: float | None = None,
    max_iter: int = 12,
    tukey_c: float = 4.685,
    block_px: float = 1e9,
    check_px: float = 24.0,
) -> ProfileFit | None:
    """Refine a line by fitting a blurred step to the raw pixels around it.

    The model is ``I = B_k + A_k * Phi(d / s)`` with ``d`` the signed distance
    of a pixel centre from the line, ``Phi`` the normal CDF and ``k`` the
    block (``block_px`` long) along the line: a straight step edge blurred by
    a Gaussian of ``s`` pixels, whose levels may change along the edge. Its
    parameters (normal angle, offset, s, and A_k, B_k) are found by
    Levenberg–Marquardt with Tukey
    weights on the residuals (MAD scale), so clutter pixels in the band lose
    their say. This is the maximum-likelihood estimate under white Gaussian
    noise, so its angle error reaches the Cramér–Rao bound that the edge
    points' line fit (which sees each pixel only through a filter) misses by
    a factor of about two.

    Parameters
    ----------
    image : 2-D float array
        The grey image (any intensity scale).
    line : LineFit
        Starting line (from :func:`fit_line` on edge points).
    t_range_px : (float, float) or list of them, optional
        Stretch(es) along the line, relative to ``line.point_px``; default the
        line's inlier extent. Several stretches skip the gaps between them.
    blur_px : float
        Starting blur (e.g. the edge points' profile width).
    band_px : float, optional
        Half-width of the band of pixels used; default ``2.5 * blur_px + 1``
        (beyond 2.5 blur sigmas a pixel says next to nothing about the edge).
    block_px : float
        Length of the blocks along the line that get their own contrast and
        base level (the line and the blur are shared by all). Own levels cost
        efficiency (a local shift and a level change look alike), so by
        default the levels are shared and stretches whose levels disagree are
        dropped instead (see ``check_px``).
    check_px : float
        After the first fit, stretches of this length whose mean residual on
        either side of the edge is off by more than 5 standard errors (and 2 %
        of the contrast) are left out, and the fit is repeated once.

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
    from scipy.special import ndtr  # the standard normal CDF

    img = np.asarray(image, dtype=np.float64 if np.asarray(image).dtype == np.float64 else np.float32)
    h, w = img.shape
    u0 = np.asarray(line.direction, float)
    n0 = np.asarray(line.normal, float)
    c = np.asarray(line.point_px, float)
    if t_range_px is None:
        t_in = (line.endpoints_px - c) @ u0
        t_range_px = (float(t_in.min()), float(t_in.max()))
    ranges = np.atleast_2d(np.asarray(t_range_px, dtype=float))
    ranges = np.sort(ranges, axis=1)
    ranges = ranges[ranges[:, 1] > ranges[:, 0]]
    if len(ranges) == 0:
        return None
    t0, t1 = float(ranges[:, 0].min()), float(ranges[:, 1].max())
    band = float(band_px) if band_px is not None else 2.5 * float(blur_px) + 1.0
    xx, yy, tt = _band_pixels(c, u0, n0, t0, t1, band, w, h)
    if len(ranges) > 1:
        keep = np.any((tt[:, None] >= ranges[None, :, 0]) & (tt[:, None] <= ranges[None, :, 1]), axis=1)
        xx, yy, tt = xx[keep], yy[keep], tt[keep]
    if xx.size < 20:
        return None
    n_px = len(xx)
    # pixel centres relative to c as two rows, so that one (2, 2) @ (2, N)
    # product turns them into distances across and along a trial line
    pxy = np.stack([xx - c[0], yy - c[1]])
    val = img[yy, xx].astype(np.float64)
    # parameters: normal angle phi (image axes), offset rho, log blur, and a
    # contrast A_k and base B_k per block of block_px along the line, so that a
    # background that changes along the edge (clutter behind it, vignetting,
    # uneven light) does not tilt the line
    phi = math.atan2(n0[1], n0[0])
    if block_px >= t1 - t0:
        blk = np.zeros(n_px, np.int64)
    else:
        blk = np.floor((tt - t0) / max(block_px, 1.0)).astype(np.int64)
        _, blk = np.unique(blk, return_inverse=True)
    nb = int(blk.max()) + 1
    d = pxy[0] * math.cos(phi) + pxy[1] * math.sin(phi)
    A0 = np.empty(nb)
    B0 = np.empty(nb)
    for k in range(nb):  # a loop over ~10 blocks, not pixels
        vk, dk = (val, d) if nb == 1 else (val[blk == k], d[blk == k])
        lo, hi = vk[dk < -band / 2], vk[dk > band / 2]
        B0[k] = median(lo) if lo.size else vk.min()
        A0[k] = (median(hi) if hi.size else vk.max()) - B0[k]
    ls = math.log(max(blur_px, 0.3))
    n_par = 3 + 2 * nb
    # Jacobian rows (parameters x pixels); the rows of the levels do not depend
    # on the parameters except through the model's CDF
    J = np.zeros((n_par, n_px))
    if nb == 1:
        J[4] = 1.0  # d/dB
    else:
        J[3 + nb + blk, np.arange(n_px)] = 1.0  # d/dB_k

    def levels(q):
        return (q[3], q[4]) if nb == 1 else (q[3:3 + nb][blk], q[3 + nb:][blk])

    def residuals(q):
        """Residuals and what the Jacobian needs: z = d/s, the CDF, t along the line, s."""
        phi_, rho_, ls_ = q[:3]
        cphi, sphi = math.cos(phi_), math.sin(phi_)
        s_ = math.exp(ls_)
        dt = np.array([[cphi, sphi], [-sphi, cphi]]) @ pxy  # across, along
        z = (dt[0] - rho_) / s_
        cdf = ndtr(z)
        A_, B_ = levels(q)
        r_ = val - (B_ + A_ * cdf)
        return r_, (z, cdf, dt[1], s_)

    def jacobian(q, z, cdf, t_, s_):
        amp = levels(q)[0]
        g = amp * np.exp(-0.5 * z * z) * (1.0 / (math.sqrt(2 * math.pi) * s_))  # dI/dd
        np.multiply(g, t_, out=J[0])  # d/dphi
        np.negative(g, out=J[1])  # d/drho
        np.multiply(J[1], z, out=J[2])
        J[2] *= s_  # d/dlog(s)
        if nb == 1:
            J[3] = cdf  # d/dA
        else:
            J[3 + blk, np.arange(n_px)] = cdf  # d/dA_k
        return J

    def solve(q, keep_px):
        wts = keep_px.astype(float)
        lam = 1e-3
        converged = False
        r, aux = residuals(q)
        for it in range(max_iter):
            if it == 1:  # re-weight once, then hold the weights so the fit settles
                scale = max(_robust_scale(r), 1e-9 * max(float(np.max(np.abs(q[3:3 + nb]))), 1e-9))
                u_ = r / (tukey_c * scale)
                wts = np.where(np.abs(u_) < 1, (1 - u_ * u_) ** 2, 0.0) * keep_px
            cost = float((wts * r) @ r)
            JW = jacobian(q, *aux) * wts
            H = JW @ J.T
            grad = JW @ r
            h_diag = H.diagonal().copy()
            # Levenberg-Marquardt: damp until the weighted cost goes down
            for _ in range(12):
                damped = H.copy()
                damped.flat[::n_par + 1] = (h_diag + lam * h_diag) + 1e-12
                try:
                    step = np.linalg.solve(damped, grad)
                except np.linalg.LinAlgError:
                    return None
                q_try = q + step
                r_try, aux_try = residuals(q_try)
                if float((wts * r_try) @ r_try) <= cost:
                    lam = max(lam / 10.0, 1e-9)
                    break
                lam *= 10.0
            else:
                converged = True  # no step lowers the cost: at the minimum
                break
            q, r, aux = q_try, r_try, aux_try
            # settled: every step a small fraction of its own uncertainty
            if it >= 2:
                noise2 = cost / max(float(wts.sum()), 1e-12)
                undamped = H.copy()
                undamped.flat[::n_par + 1] += 1e-12
                try:
                    sd = np.sqrt(np.maximum(np.linalg.inv(undamped).diagonal() * noise2, 1e-30))
                except np.linalg.LinAlgError:
                    return None
                if np.all((np.abs(step) < 0.03 * sd) | (np.abs(step) < 1e-12)):
                    converged = True
                    break
        return q, wts, converged, r, aux

    fitted = solve(np.concatenate([[phi, 0.0, ls], A0, B0]), np.ones(n_px, bool))
    if fitted is None:
        return None
    q, wts, converged, r, aux = fitted
    # a stretch whose levels differ from the rest (clutter behind the edge, a
    # shadow) would tilt the shared-level fit: drop such stretches and refit
    z = aux[0]
    chk = np.maximum(np.floor((tt - t0) / check_px).astype(np.int64), 0)  # bins from t0: no relabelling needed
    n_chk = int(chk.max()) + 1
    used = wts > 0
    noise = _robust_scale(r[used]) if np.any(used) else 0.0
    # per stretch, pixels and summed residuals on the dark side (z < -1, column
    # 0) and the bright side (z > 1, column 1) of the edge; column 2 the rest
    side = (z > 1.0) + 2 * (np.abs(z) <= 1.0)
    key = 3 * chk + side
    n_k = np.bincount(key, minlength=3 * n_chk).reshape(n_chk, 3)[:, :2]
    m_k = np.bincount(key, weights=r, minlength=3 * n_chk).reshape(n_chk, 3)[:, :2] / np.maximum(n_k, 1)
    level_tol = 0.02 * abs(median(q[3:3 + nb]))
    bad = np.any((n_k >= 5) & (np.abs(m_k) > 5.0 * noise / np.sqrt(np.maximum(n_k, 1)) + level_tol), axis=1)
    refit = None
    if np.any(bad) and np.count_nonzero(~bad[chk]) >= 20:
        refit = solve(q.copy(), ~bad[chk])
        if refit is not None:
            q, wts, converged, r, aux = refit
            used = wts > 0
    phi, rho, ls = (float(v) for v in q[:3])
    A = median(q[3:3 + nb])
    if not np.all(np.isfinite(q)) or abs(A) < 1e-12 or np.any(np.sign(q[3:3 + nb]) != np.sign(A)):
        return None
    # final weights and covariance (sandwich, with the final weights)
    s = aux[3]
    JW = jacobian(q, *aux) * wts
    n_used = int(np.count_nonzero(used))
    scale = max(_robust_scale(r[used]) if refit is not None else noise, 1e-12)
    dof = max(n_used - n_par, 1)
    s2 = float((wts * r) @ r / wts.sum() * n_used / dof)
    try:
        Hinv = np.linalg.inv(JW @ J.T)
    except np.linalg.LinAlgError:
        return None
    cov = s2 * Hinv @ ((JW * wts) @ J.T) @ Hinv
    if A < 0:  # keep the normal pointing from dark to bright
        phi += np.pi
        rho, A = -rho, -A
    nrm = np.array([math.cos(phi), math.sin(phi)])
    u = np.array([nrm[1], -nrm[0]])
    if u[0] < -1e-12 or (abs(u[0]) <= 1e-12 and u[1] > 0):
        u = -u
    point = c + rho * nrm
    # positions along the line from its point (u is normal to nrm: rho drops out)
    tu = (u @ pxy)[used]
    ends = point + np.array([[tu.min()], [tu.max()]]) * u
    return ProfileFit(
        point_px=point,
        direction=u,
        normal=nrm,
        angle_deg=line_angle_deg(u, y_down=True),
        sigma_deg=math.degrees(math.sqrt(max(cov[0, 0], 0.0))),
        sigma_offset_px=math.sqrt(max(cov[1, 1], 0.0)),
        contrast=float(A),
        blur_px=float(s),
        noise=scale,
        n_pixels=n_used,
        endpoints_px=ends,
        converged=converged,
    )

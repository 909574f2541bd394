"""Straight edges from sub-pixel edge points: segmentation, target selection and
a robust total-least-squares line fit with a covariance.

Angles follow the project convention: degrees, counter-clockwise positive with
the screen y axis up (image rows go down, so image ``dy`` is negated), and a
line's orientation lies in (-90, 90].
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from jawgauge.robust import MAD_TO_SIGMA, median

__all__ = [
    "LineFit",
    "Segment",
    "fit_line",
    "line_angle_deg",
    "wrap_line_deg",
    "edge_position_bound_px",
    "edge_angle_bound_deg",
    "straight_segments",
    "select_segment",
    "correlation_factor",
    "ProfileFit",
    "fit_edge_profile",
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
        # scale from the MAD of the first fit's residuals, refreshed every few
        # iterations: re-estimating it each time costs a median per iteration
        scale = None
        refresh = True
        for it in range(1, max_iter + 1):
            r = np.array([-u[1], u[0]]) @ (pts - c[:, None])
            if refresh:
                ra = r[w > 0]
                # residuals of a TLS line through the weighted centroid are
                # centred: the MAD is the median of |r|
                new_scale = max(MAD_TO_SIGMA * median(np.abs(ra)), min_scale_px)
                if scale is not None and abs(new_scale - scale) <= 0.05 * scale:
                    break  # weights settled and the scale agrees with them
                scale = new_scale
            z = r / (tukey_c * scale)
            # Tukey's biweight (1 - z^2)^2 inside |z| < 1, zero outside
            w_new = np.square(np.maximum(1.0 - z * z, 0.0))
            if weights is not None:
                w_new *= w0
            if np.count_nonzero(w_new) < 3:
                break
            c_new, u_new = _tls(pts, w_new)
            if u_new @ u < 0:
                u_new = -u_new
            # re-estimate the scale only once the weights have settled for it
            refresh = np.abs(w_new - w).max() < 1e-2
            c, u, w = c_new, u_new, w_new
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


@dataclass(frozen=True)
class Segment:
    """A straight run of edge points.

    Attributes
    ----------
    fit : LineFit of the run's (end-trimmed) points
    index : indices of the run's points into the EdgePoints it came from
    polarity : (2,) mean unit gradient direction of the run (dark → bright)
    length_px : length of line the run's pieces cover (gaps bridged, not counted)
    mean_xy_px : mean position of the run's points
    run_endpoints_px : (2, 2) the run's untrimmed ends, projected on the line
    pieces_px : (k, 2, 2) ends of the gap-free pieces the run is made of
    contrast : median step height of the run's points (NaN if not given)
    """

    fit: LineFit
    index: np.ndarray
    polarity: np.ndarray
    length_px: float
    mean_xy_px: np.ndarray = field(default_factory=lambda: np.zeros(2))
    run_endpoints_px: np.ndarray = field(default_factory=lambda: np.full((2, 2), np.nan))
    pieces_px: np.ndarray = field(default_factory=lambda: np.full((1, 2, 2), np.nan))
    contrast: float = float("nan")


def _accumulate(phi_deg, rho, phi_bin, rho_bin, rho_min, n_rho):
    """Hough votes in (angle, distance) bins, summed over each bin's 3x3
    neighbourhood (wrapping in angle) so a line on a bin border still peaks."""
    n_phi = int(round(360 / phi_bin))
    ip = np.floor(phi_deg / phi_bin).astype(np.int64) % n_phi
    ir = np.floor((rho - rho_min) / rho_bin).astype(np.int64)
    ir = np.minimum(np.maximum(ir, 0), n_rho - 1)
    # the box sum of the votes = every point voting in the nine bins around its
    # own (far cheaper than filtering the mostly empty accumulator), counted
    # with a margin of one bin all round
    stride = n_rho + 2
    near = np.array([-1, 0, 1])
    nine = (near[:, None] * stride + near).ravel()
    own = (ip + 1) * stride + (ir + 1)
    acc = np.bincount((own[:, None] + nine).ravel(), minlength=(n_phi + 2) * stride).reshape(n_phi + 2, stride)
    acc[1] += acc[-1]  # angle wraps: the margin rows are the last and the first row
    acc[-2] += acc[0]
    return acc[1:-1, 1:-1], n_phi


def straight_segments(
    xy_px,
    normal,
    *,
    min_length_px: float = 20.0,
    angle_tol_deg: float = 6.0,
    gather_px: float = 1.5,
    max_gap_px: float = 4.0,
    bridge_gap_px: float = 25.0,
    end_trim_px: float = 3.0,
    max_segments: int = 8,
    corr_factor: float = 1.0,
    contrast=None,
) -> list[Segment]:
    """Split edge points into straight segments, longest first.

    Parameters
    ----------
    xy_px : (N, 2) array
        Edge point positions (image axes).
    normal : (N, 2) array
        Unit gradient directions; edges of opposite polarity never merge.
    min_length_px : float
        Shortest segment reported.
    angle_tol_deg : float
        How far a point's normal may turn from the line's normal.
    gather_px : float
        Distance from the line within which points join it (at least; also
        at least 4 robust sigmas of the first fit).
    max_gap_px : float
        A gap longer than this along the line splits it into pieces.
    bridge_gap_px : float
        Pieces closer than this join into one run (a speck or a crossing
        shadow should not halve the edge); its length counts only the pieces.
    end_trim_px : float
        Points this close to a run's ends are left out of its fit: the
        derivative filter mixes corners and tips into them.
    max_segments : int
        Stop after this many segments.
    corr_factor : float
        Passed to :func:`fit_line` for the covariance.
    contrast : (N,) array, optional
        Step height of each point; the segment keeps its median (used to
        pair the jaw's two sides in :func:`select_segment`).

    Returns
    -------
    list of Segment

    Notes
    -----
    A Hough vote on (normal angle, distance) — with the normal taken from
    the gradient (O'Gorman & Clowes), every point votes once — finds the
    strongest line; the points close to it in position and normal are
    gathered, split at gaps into runs along the line, and each long run is
    fitted by :func:`fit_line`. The gathered points leave the pool and the
    vote repeats. A curved edge (clevis, rounded tip) spreads its normals
    over many angle bins, so only a short piece of it can gather, and it is
    dropped as too short or is down-weighted by the robust fit.

    Examples
    --------
    >>> t = np.arange(100.0)
    >>> xy = np.stack([t, 0.2 * t + 10], 1)
    >>> nrm = np.tile([-0.2, 1.0] / np.hypot(0.2, 1.0), (100, 1))
    >>> segs = straight_segments(xy, nrm)
    >>> len(segs), round(segs[0].fit.angle_deg, 4)
    (1, -11.3099)
    """
    xy = np.asarray(xy_px, dtype=np.float64)
    nv = np.asarray(normal, dtype=np.float64)
    n = len(xy)
    if n < 3:
        return []
    origin = xy.sum(0) / n  # = xy.mean(0), without np.mean's overhead (also below)
    rel = xy - origin
    phi = np.degrees(np.arctan2(nv[:, 1], nv[:, 0])) % 360.0
    rho = rel[:, 0] * nv[:, 0] + rel[:, 1] * nv[:, 1]
    phi_bin, rho_bin = 2.0, 2.0
    rmax = float(np.max(np.abs(rho))) + rho_bin
    n_rho = int(np.ceil(2 * rmax / rho_bin)) + 1
    cos_tol = math.cos(math.radians(angle_tol_deg))
    pool = np.ones(n, bool)
    segments: list[Segment] = []
    for _ in range(4 * max_segments):
        if len(segments) >= max_segments or np.count_nonzero(pool) < max(3, min_length_px / 2):
            break
        acc, n_phi = _accumulate(phi[pool], rho[pool], phi_bin, rho_bin, -rmax, n_rho)
        k = int(np.argmax(acc))
        if acc.flat[k] < max(3.0, 0.5 * min_length_px):
            break
        ip, ir = divmod(k, n_rho)
        phi0 = (ip + 0.5) * phi_bin
        rho0 = -rmax + (ir + 0.5) * rho_bin
        dphi = np.abs((phi - phi0 + 180.0) % 360.0 - 180.0)
        cand = pool & (dphi <= 1.5 * phi_bin + angle_tol_deg / 2) & (np.abs(rho - rho0) <= 1.5 * rho_bin + gather_px)
        if np.count_nonzero(cand) < 3:
            pool &= ~cand
            continue
        first = fit_line(xy[cand], max_iter=3)
        # gather every pool point near the line with a matching normal
        pol = nv[cand].sum(0) / np.count_nonzero(cand)
        nl = first.normal if np.dot(first.normal, pol) >= 0 else -first.normal
        dist = np.abs((xy - first.point_px) @ nl)
        gate = max(gather_px, 4.0 * first.scale_px)
        near = pool & (dist <= gate) & (nv @ nl >= cos_tol)
        if np.count_nonzero(near) < 3:
            pool &= ~cand
            continue
        pool &= ~near
        idx = np.flatnonzero(near)
        t = (xy[idx] - first.point_px) @ first.direction
        order = np.argsort(t)
        idx, t = idx[order], t[order]
        bounds = [0, *(np.flatnonzero(np.diff(t) > max_gap_px) + 1).tolist(), len(idx)]
        pieces = [(idx[a:b], t[a:b]) for a, b in itertools.pairwise(bounds)]
        # bridge short gaps (a crossing shadow, a speck, a clutter corner):
        # the pieces lie on one line by construction
        runs, cur = [], [pieces[0]]
        for pc in pieces[1:]:
            if pc[1][0] - cur[-1][1][-1] <= bridge_gap_px:
                cur.append(pc)
            else:
                runs.append(cur)
                cur = [pc]
        runs.append(cur)
        for run in runs:
            covered = float(sum(pt[-1] - pt[0] for _, pt in run))
            if covered < min_length_px:
                continue
            # trim every piece at both ends: the filter bends points near corners and gaps
            use = np.concatenate([pi[(pt >= pt[0] + end_trim_px) & (pt <= pt[-1] - end_trim_px)] for pi, pt in run])
            run_idx = np.concatenate([pi for pi, _ in run])
            if len(use) < 3:
                use = run_idx
            fit = fit_line(xy[use], corr_factor=corr_factor)
            p = nv[run_idx].sum(0) / len(run_idx)
            p /= max(math.sqrt(p @ p), 1e-12)
            proj = lambda q: fit.point_px + np.outer((q - fit.point_px) @ fit.direction, fit.direction)  # noqa: E731
            ends = proj(xy[run_idx[[0, -1]]])
            intervals = np.stack([proj(xy[pi[[0, -1]]]) for pi, _ in run])
            con = median(np.asarray(contrast)[run_idx]) if contrast is not None else float("nan")
            segments.append(Segment(fit=fit, index=use, polarity=p, length_px=covered, mean_xy_px=xy[run_idx].sum(0) / len(run_idx),
                                    run_endpoints_px=ends, pieces_px=intervals, contrast=con))
    segments.sort(key=lambda s: -s.length_px)
    return segments


def select_segment(
    segments,
    edge: str = "auto",
    previous: LineFit | None = None,
    *,
    previous_polarity=None,
    long_share: float = 0.5,
    max_turn_deg: float = 10.0,
    max_shift_px: float = 30.0,
    max_pair_deg: float = 30.0,
    max_contrast_change: float = 0.3,
) -> Segment | None:
    """Pick the target edge among straight segments.

    Parameters
    ----------
    segments : list of Segment
    edge : {"auto", "lower", "upper"}
        ``"auto"``: the most salient segment (length × contrast), or — given
        ``previous`` — the one that continues it (same polarity, angle within
        ``max_turn_deg``, passing within ``max_shift_px`` of the previous
        centre), most salient first.
        ``"lower"`` / ``"upper"``: the jaw's two long sides are the most
        salient segment and the nearest segment of opposite polarity that is at least
        ``long_share`` of its length and runs within ``max_pair_deg`` of it;
        of the two, the one lower / higher on screen (seed 000 measures "the
        bottom edge of the tip"). The partner must also have the same contrast
        (within ``max_contrast_change``): the jaw's two sides separate the same
        two levels, a clutter edge beside the jaw does not. Without such a
        partner: the longest.
        Given ``previous``, the segment that continues it (any ``edge``).
    previous : LineFit, optional
        The edge found in the previous frame.

    Returns
    -------
    Segment or None
        None when nothing qualifies.
    """
    if edge not in ("auto", "lower", "upper"):
        raise ValueError(f"edge must be 'auto', 'lower' or 'upper', got {edge!r}")
    if not segments:
        return None
    if previous is not None:
        def continues(s):
            turn = abs(wrap_line_deg(s.fit.angle_deg - previous.angle_deg))
            shift = abs(float(s.fit.distance_px(previous.point_px[None, :])[0]))
            same_pol = previous_polarity is None or float(np.dot(s.polarity, previous_polarity)) > 0
            return turn <= max_turn_deg and shift <= max_shift_px and same_pol
        segments = [s for s in segments if continues(s)]
        if not segments:
            return None
    def salience(s):  # a long, strong edge; clutter is usually fainter than the jaw
        return s.length_px * (s.contrast if np.isfinite(s.contrast) else 1.0)

    anchor = max(segments, key=salience)
    if edge == "auto" or previous is not None:
        return anchor
    # the jaw's two long sides: the longest edge and the nearest long edge of
    # opposite polarity running within max_pair_deg of it. Clutter elsewhere
    # in the frame, however low or high, is not part of the pair.
    def partners_of(check_contrast):
        return [
            s for s in segments
            if s is not anchor and s.length_px >= long_share * anchor.length_px
            and float(np.dot(s.polarity, anchor.polarity)) < 0
            and abs(float(wrap_line_deg(s.fit.angle_deg - anchor.fit.angle_deg))) <= max_pair_deg
            # both sides of one jaw step between the same two levels: equal contrast
            and not (check_contrast and abs(np.log(s.contrast / anchor.contrast)) > np.log(1.0 + max_contrast_change))
        ]

    # equal contrast first; a side seen partly against clutter may differ, so relax
    partners = partners_of(True) or partners_of(False)
    if not partners:
        return anchor
    partner = min(partners, key=lambda s: abs(float(anchor.fit.distance_px(s.mean_xy_px[None, :])[0])))
    pair = (anchor, partner)
    # screen-lowest = largest image y where the two lines pass the pair's middle
    mid = 0.5 * (anchor.mean_xy_px + partner.mean_xy_px)
    def y_at_mid(s):
        u = s.fit.direction
        if abs(u[0]) < 1e-9:
            return s.mean_xy_px[1]
        return s.fit.point_px[1] + (mid[0] - s.fit.point_px[0]) * u[1] / u[0]
    ys = [y_at_mid(s) for s in pair]
    return pair[int(np.argmax(ys))] if edge == "lower" else pair[int(np.argmin(ys))]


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

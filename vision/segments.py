"""Straight segments in a cloud of sub-pixel edge points, and the choice of the target edge.

Angles follow the project convention (``docs/README.md``): degrees,
counter-clockwise positive with the screen y axis up, line orientations in
(-90, 90].
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from jawgauge.robust import median

from .linefit import LineFit, fit_line, wrap_line_deg

__all__ = ["Segment", "straight_segments", "select_segment", "salience"]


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
    flipped : (len(index),) bool or None: points whose gradient opposes
        ``polarity`` (only with ``fold_polarity``; None when there are none)
    """

    fit: LineFit
    index: np.ndarray
    polarity: np.ndarray
    length_px: float
    mean_xy_px: np.ndarray = field(default_factory=lambda: np.zeros(2))
    run_endpoints_px: np.ndarray = field(default_factory=lambda: np.full((2, 2), np.nan))
    pieces_px: np.ndarray = field(default_factory=lambda: np.full((1, 2, 2), np.nan))
    contrast: float = float("nan")
    flipped: np.ndarray | None = None


def hough_votes(phi_deg, rho, phi_bin, rho_bin, rho_min, n_rho):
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
    fold_polarity: bool = False,
) -> list[Segment]:
    """Split edge points into straight segments, longest first.

    Parameters
    ----------
    xy_px : (N, 2) array
        Edge point positions (image axes).
    normal : (N, 2) array
        Unit gradient directions; edges of opposite polarity never merge
        unless ``fold_polarity``.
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
    fold_polarity : bool
        Let points of either polarity along one line form one segment (a jaw
        crossing something darker than itself behind it): the segment's
        ``flipped`` marks the points whose gradient opposes its polarity.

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
    vote_nv = nv
    if fold_polarity:  # one normal per line: turn every normal into the half-plane of the first
        vote_nv = nv * np.where(nv @ _fold_axis(nv) >= 0, 1.0, -1.0)[:, None]
    hough = _Hough.of(xy, vote_nv)
    cos_tol = math.cos(math.radians(angle_tol_deg))
    pool = np.ones(n, bool)
    segments: list[Segment] = []
    for _ in range(4 * max_segments):
        if len(segments) >= max_segments or np.count_nonzero(pool) < max(3, min_length_px / 2):
            break
        cand = hough.peak_points(pool, min_votes=max(3.0, 0.5 * min_length_px), gather_px=gather_px, angle_tol_deg=angle_tol_deg)
        if cand is None:
            break
        if np.count_nonzero(cand) < 3:
            pool &= ~cand
            continue
        near, first = _gather(xy, vote_nv, pool, cand, gather_px, cos_tol)
        if near is None:
            pool &= ~cand
            continue
        pool &= ~near
        for run in _runs_along(xy, near, first, max_gap_px, bridge_gap_px):
            seg = _run_segment(run, xy, nv, first, min_length_px=min_length_px, end_trim_px=end_trim_px,
                               corr_factor=corr_factor, contrast=contrast, fold_polarity=fold_polarity)
            if seg is not None:
                segments.append(seg)
    segments.sort(key=lambda s: -s.length_px)
    return segments


def _fold_axis(nv) -> np.ndarray:
    """A reference direction for folding normals: the principal axis of their directions."""
    m = nv.T @ nv
    w, v = np.linalg.eigh(m)
    return v[:, -1]


@dataclass(frozen=True)
class _Hough:
    """Each point's vote in (normal angle, distance), and the accumulator's geometry."""

    phi: np.ndarray
    rho: np.ndarray
    rmax: float
    n_rho: int
    phi_bin: float = 2.0
    rho_bin: float = 2.0

    @classmethod
    def of(cls, xy, nv):
        origin = xy.sum(0) / len(xy)  # = xy.mean(0), without np.mean's overhead
        rel = xy - origin
        phi = np.degrees(np.arctan2(nv[:, 1], nv[:, 0])) % 360.0
        rho = rel[:, 0] * nv[:, 0] + rel[:, 1] * nv[:, 1]
        rmax = float(np.max(np.abs(rho))) + 2.0
        return cls(phi, rho, rmax, int(np.ceil(2 * rmax / 2.0)) + 1)

    def peak_points(self, pool, *, min_votes, gather_px, angle_tol_deg):
        """The pool points in the strongest bin's neighbourhood, or None when no bin has ``min_votes``."""
        acc, _ = hough_votes(self.phi[pool], self.rho[pool], self.phi_bin, self.rho_bin, -self.rmax, self.n_rho)
        k = int(np.argmax(acc))
        if acc.flat[k] < min_votes:
            return None
        ip, ir = divmod(k, self.n_rho)
        phi0 = (ip + 0.5) * self.phi_bin
        rho0 = -self.rmax + (ir + 0.5) * self.rho_bin
        dphi = np.abs((self.phi - phi0 + 180.0) % 360.0 - 180.0)
        return pool & (dphi <= 1.5 * self.phi_bin + angle_tol_deg / 2) & (np.abs(self.rho - rho0) <= 1.5 * self.rho_bin + gather_px)


def _gather(xy, nv, pool, cand, gather_px, cos_tol):
    """Every pool point near the candidates' line with a matching normal, and that first line."""
    first = fit_line(xy[cand], max_iter=3)
    pol = nv[cand].sum(0) / np.count_nonzero(cand)
    nl = first.normal if np.dot(first.normal, pol) >= 0 else -first.normal
    dist = np.abs((xy - first.point_px) @ nl)
    gate = max(gather_px, 4.0 * first.scale_px)
    near = pool & (dist <= gate) & (nv @ nl >= cos_tol)
    if np.count_nonzero(near) < 3:
        return None, first
    return near, first


def _runs_along(xy, near, first: LineFit, max_gap_px, bridge_gap_px):
    """The gathered points as runs along the line: gap-free pieces ``(indices, t)``, with
    gaps up to ``bridge_gap_px`` bridged (a crossing shadow, a speck, a clutter corner:
    the pieces lie on one line by construction)."""
    idx = np.flatnonzero(near)
    t = (xy[idx] - first.point_px) @ first.direction
    order = np.argsort(t)
    idx, t = idx[order], t[order]
    bounds = [0, *(np.flatnonzero(np.diff(t) > max_gap_px) + 1).tolist(), len(idx)]
    pieces = [(idx[a:b], t[a:b]) for a, b in itertools.pairwise(bounds)]
    runs, cur = [], [pieces[0]]
    for pc in pieces[1:]:
        if pc[1][0] - cur[-1][1][-1] <= bridge_gap_px:
            cur.append(pc)
        else:
            runs.append(cur)
            cur = [pc]
    runs.append(cur)
    return runs


def _run_segment(run, xy, nv, first, *, min_length_px, end_trim_px, corr_factor, contrast, fold_polarity):
    """The :class:`Segment` of one run, or None when its pieces cover less than ``min_length_px``."""
    covered = float(sum(pt[-1] - pt[0] for _, pt in run))
    if covered < min_length_px:
        return None
    # trim every piece at both ends: the filter bends points near corners and gaps
    use = np.concatenate([pi[(pt >= pt[0] + end_trim_px) & (pt <= pt[-1] - end_trim_px)] for pi, pt in run])
    run_idx = np.concatenate([pi for pi, _ in run])
    if len(use) < 3:
        use = run_idx
    fit = fit_line(xy[use], corr_factor=corr_factor)
    flipped = None
    if fold_polarity:
        # the polarity of the longest part (by points): the rest is flipped
        sign = np.where(nv[run_idx] @ first.normal >= 0, 1.0, -1.0)
        major = 1.0 if np.count_nonzero(sign > 0) >= sign.size / 2 else -1.0
        p = major * first.normal
        flipped = (nv[use] @ p) < 0
        if not flipped.any():
            flipped = None
    else:
        p = nv[run_idx].sum(0) / len(run_idx)
        p /= max(math.sqrt(p @ p), 1e-12)
    proj = lambda q: fit.point_px + np.outer((q - fit.point_px) @ fit.direction, fit.direction)  # noqa: E731
    ends = proj(xy[run_idx[[0, -1]]])
    intervals = np.stack([proj(xy[pi[[0, -1]]]) for pi, _ in run])
    con = median(np.asarray(contrast)[run_idx]) if contrast is not None else float("nan")
    return Segment(fit=fit, index=use, polarity=p, length_px=covered, mean_xy_px=xy[run_idx].sum(0) / len(run_idx),
                   run_endpoints_px=ends, pieces_px=intervals, contrast=con, flipped=flipped)


def salience(seg: Segment) -> float:
    """Length × contrast: the jaw is usually the long, strong edge; clutter is fainter."""
    return seg.length_px * (seg.contrast if np.isfinite(seg.contrast) else 1.0)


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

"""One frame, one edge: where to look, which straight segment is the jaw's side, how
far to trust it, and its angle from the pixels.

The steps :func:`jawgauge.vision.measure.measure_image` runs for each side it
measures: :func:`search_box` (the ROI, narrowed to the last edge when
tracking) → :func:`edge_points` → :func:`straight_candidates` →
:func:`continue_edge` or :func:`choose_fresh` → :func:`measure_segment`
(quality checks, the pixel-profile refinement and the joint-plane angle).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass

import numpy as np

from jawgauge.robust import median

from .config import MeasureConfig
from .edges import EdgePoints, noise_gain, subpixel_edges
from .linefit import LineFit, correlation_factor, fit_line, wrap_line_deg
from .profile import fit_edge_profile
from .segments import Segment, salience, select_segment, straight_segments
from .target import JawTarget, edge_line

__all__ = ["EdgeTrack", "SideResult", "SceneBehind", "SIGMA_CHOICES_PX"]

#: the derivative filters the measurement chooses from (pixels)
SIGMA_CHOICES_PX = (1.0, 1.5, 2.0, 3.0, 4.0)


@dataclass(frozen=True)
class EdgeTrack:
    """What one frame hands to the next about one tracked edge."""

    fit: LineFit | None = None
    polarity: np.ndarray | None = None
    lengths_px: tuple = ()
    motion_px: float = 0.0
    turn_deg: float = 0.0
    motion_known: bool = False
    lost: int = 0
    blur_px: float = float("nan")  # the last profile fit's blur (the next fit starts from it)

    def lost_one_more(self) -> "EdgeTrack":
        return dataclasses.replace(self, lost=self.lost + 1, motion_known=False)


@dataclass(frozen=True)
class SceneBehind:
    """The static scene behind the jaw, cut to one frame's crop, for the occlusion model of
    :func:`~jawgauge.vision.profile.fit_edge_profile`.

    ``image`` is the scene (0–1, the crop's pixels), ``views`` how many sampled
    frames saw each of its pixels (None: all), ``noise`` the pixel noise of the
    frames it was made from, ``jaw_side`` the side (+1/-1) of the edge's
    polarity normal the jaw lies on.
    """

    image: np.ndarray
    views: np.ndarray | None
    noise: float | None
    jaw_side: float


@dataclass(frozen=True)
class SideResult:
    """One edge's measurement in one frame (angles NaN unless ``ok``)."""

    ok: bool
    reason: str
    angle_deg: float
    sigma_deg: float
    points_px: np.ndarray
    line_px: np.ndarray
    track: EdgeTrack
    length_px: float = float("nan")
    rms_px: float = float("nan")
    contrast: float = float("nan")
    refined: bool = False
    lack_of_fit: float = float("nan")


def box_intersect(a, b):
    """Intersection of two ``(x, y, w, h)`` boxes, or None."""
    x0, y0 = max(a[0], b[0]), max(a[1], b[1])
    x1, y1 = min(a[0] + a[2], b[0] + b[2]), min(a[1] + a[3], b[1] + b[3])
    if x1 <= x0 or y1 <= y0:
        return None
    return (x0, y0, x1 - x0, y1 - y0)


def base_box(shape, config: MeasureConfig):
    """The whole frame, or the config's ROI within it."""
    h, w = shape
    base = (0, 0, w, h)
    if config.roi_px is not None:
        base = box_intersect(base, config.roi_px)
        if base is None:
            raise ValueError(f"the ROI {config.roi_px} lies outside the {w}x{h} image")
    return base


def search_box(shape, config: MeasureConfig, track: EdgeTrack | None):
    """Where to look for ``track``'s edge: near its last line, or the whole base box.

    Returns ``(box, tracked)``.
    """
    base = base_box(shape, config)
    if not config.track or track is None or track.fit is None or track.lost > 0:
        return base, False
    e = track.fit.endpoints_px
    m = config.track_margin_px + 2.0 * track.motion_px
    x0, y0 = np.floor(e.min(0) - m).astype(int)
    x1, y1 = np.ceil(e.max(0) + m).astype(int)
    box = box_intersect(base, (int(x0), int(y0), int(x1 - x0), int(y1 - y0)))
    return (box if box is not None else base), box is not None


def edge_points(img, box, config: MeasureConfig, sigma_px: float, origin=(0, 0)) -> EdgePoints:
    """Edges in ``box`` (pixels of ``img``), in coordinates of the frame ``img`` was cut
    from at ``origin``; the crop is padded so the filter sees real pixels at its border."""
    h, w = img.shape
    pad = int(np.ceil(4 * sigma_px)) + 2
    x, y, bw, bh = box
    xa, ya = max(0, x - pad), max(0, y - pad)
    xb, yb = min(w, x + bw + pad), min(h, y + bh + pad)
    pts = subpixel_edges(
        img[ya:yb, xa:xb], sigma_px=sigma_px, low_threshold=config.low_threshold,
        high_threshold=config.high_threshold, min_contrast=config.min_contrast,
    )
    if len(pts) == 0:
        return pts.shifted(xa + origin[0], ya + origin[1])
    x, y = x - xa, y - ya  # the box in the coordinates of the filtered crop
    p = pts.xy_px
    inside = (p[:, 0] >= x - 0.5) & (p[:, 0] < x + bw - 0.5) & (p[:, 1] >= y - 0.5) & (p[:, 1] < y + bh - 0.5)
    return (pts if inside.all() else pts.take(inside)).shifted(xa + origin[0], ya + origin[1])


def choose_sigma(pts: EdgePoints, segs) -> float:
    """Smallest derivative filter whose edge peak stands 25 gradient-noise sigmas
    above the noise: below that, noise breaks the edge into fragments.

    The step contrast C and blur come from the longest segment (or the
    strongest points), the noise from the image: a step blurred by b gives a
    peak of ``C / (sqrt(2 pi) sqrt(b^2 + s^2))``, the filter passes white
    noise with gain :func:`~jawgauge.vision.edges.noise_gain`.
    """
    if not np.isfinite(pts.noise) or pts.noise <= 0 or len(pts) == 0:
        return SIGMA_CHOICES_PX[0]
    if segs:
        idx = segs[0].index
        contrast, width = median(pts.contrast[idx]), median(pts.width_px[idx])
    else:
        strong = pts.strength >= np.quantile(pts.strength, 0.9)
        contrast, width = median(pts.contrast[strong]), median(pts.width_px[strong])
    blur = np.sqrt(max(width**2 - pts.sigma_px**2, 0.09))
    for s in SIGMA_CHOICES_PX:
        peak = contrast / (np.sqrt(2 * np.pi) * np.hypot(blur, s))
        if peak >= 25.0 * pts.noise * noise_gain(s):
            return s
    return SIGMA_CHOICES_PX[-1]


def straight_candidates(pts: EdgePoints, config: MeasureConfig, sigma_px: float, *, max_segments: int = 8, fold_polarity: bool = False) -> list[Segment]:
    """The straight segments of ``pts`` with the config's segmentation settings."""
    trim = config.end_trim_px if config.end_trim_px is not None else 3.0 * sigma_px + 1.0
    return straight_segments(
        pts.xy_px, pts.normal, min_length_px=min(config.min_edge_length_px, 20.0) / 2.0,
        angle_tol_deg=config.angle_tol_deg, max_gap_px=config.max_gap_px, end_trim_px=trim,
        corr_factor=correlation_factor(sigma_px, 1.0), max_segments=max_segments, contrast=pts.contrast,
        fold_polarity=fold_polarity,
    )


def track_gates(config: MeasureConfig, track: EdgeTrack) -> tuple[float, float]:
    """``(shift_px, turn_deg)``: how far the tracked edge may move and turn in this frame.

    Once the edge was found in two frames running the gates shrink to a few
    times its last motion, so an occluder's edge nearby cannot take its place;
    every lost frame widens them.
    """
    scale = 1 + track.lost
    shift, turn = config.max_shift_px * scale, config.max_turn_deg * scale
    if track.lost == 0 and track.motion_known:
        shift = min(shift, 10.0 + 3.0 * track.motion_px)
        turn = min(turn, 4.0 + 2.0 * track.turn_deg)
    return shift, turn


def without_static(pts: EdgePoints, jaw: JawTarget | None, keep_near: LineFit | None = None) -> EdgePoints:
    """``pts`` less the points on the scene's static lines (unless the jaw's own line is there)."""
    if jaw is None or not jaw.static or len(pts) == 0:
        return pts
    drop = np.zeros(len(pts), bool)
    for s in jaw.static:
        if keep_near is not None and abs(wrap_line_deg(s.angle_deg - keep_near.angle_deg)) < 2.0 \
                and abs(float(s.normal @ keep_near.point_px) - s.offset_px) < 3.0:
            continue  # the jaw lies along this static line now: its points are the jaw's too
        on = np.abs(pts.xy_px @ s.normal - s.offset_px) <= 1.5
        drop |= on & (np.abs(pts.normal @ s.normal) >= math.cos(math.radians(10.0)))
    return pts if not drop.any() else pts.take(~drop)


def continue_edge(pts: EdgePoints, config: MeasureConfig, sigma_px, track: EdgeTrack, jaw: JawTarget | None, side: int = 0):
    """The segment continuing ``track``'s edge (jaw side ``side``) among ``pts`` (either
    polarity), or ``(None, reason)``."""
    prev = track.fit
    shift_gate, turn_gate = track_gates(config, track)
    near = np.abs(prev.distance_px(pts.xy_px)) <= shift_gate + 2.0 * track.motion_px
    if track.polarity is not None:
        # either sign: where something darker than the jaw lies behind it the edge's polarity flips
        near &= np.abs(pts.normal @ track.polarity) >= math.cos(math.radians(turn_gate + config.angle_tol_deg))
    pts = without_static(pts.take(near) if not near.all() else pts, jaw, keep_near=prev)
    if len(pts) < 3:
        return None, "the tracked edge is gone (no edge points near it)", pts
    segs = straight_candidates(pts, config, sigma_px, max_segments=3, fold_polarity=True)
    segs = [_oriented(s, track.polarity) for s in segs]
    if not segs:
        return None, "no straight edge found", pts
    if jaw is not None:
        # auto follows the jaw's side 0 by its shape about the pivot; lower/upper/axis keep
        # their screen order, which the jaw's sides (found by the pivot fit) do not share
        fits = jaw.fits_side if config.edge == "auto" else jaw.keeps_distance
        kept = [s for s in segs if fits(edge_line(s), side)]
        if not kept:
            return None, "the edge found does not keep the jaw's distance from the pivot", pts
        # from one frame to the next the side's distance from the pivot hardly moves: an edge
        # that keeps the sequence's loose distance but jumps from the last frame's is another
        # edge the jaw came near (a static one), not the jaw
        kept = [s for s in kept if jaw.continues(prev, edge_line(s), side)]
        if not kept:
            return None, "the edge found jumped in its distance from the pivot since the last frame", pts
        segs = kept
    seg = select_segment(segs, "auto", previous=prev, previous_polarity=track.polarity, max_turn_deg=turn_gate, max_shift_px=shift_gate)
    if seg is None:
        return None, "the tracked edge is gone (no straight edge continues it)", pts
    return seg, "", pts


def _oriented(seg: Segment, polarity) -> Segment:
    """A folded segment's polarity turned to the tracked edge's, its flipped points with it."""
    if polarity is None or float(seg.polarity @ polarity) >= 0:
        return seg
    flipped = np.ones(len(seg.index), bool) if seg.flipped is None else ~seg.flipped
    return dataclasses.replace(seg, polarity=-seg.polarity, flipped=flipped if flipped.any() else None)


def choose_fresh(segs, config: MeasureConfig, jaw: JawTarget | None, n_sides: int, previous: tuple = ()):
    """The segment(s) to measure when nothing is tracked (the first frame, or after a loss),
    and a note on the choice.

    With the jaw found over the sequence, side ``k`` is the most salient segment that
    fits it (:meth:`~jawgauge.vision.target.JawTarget.fits_side`: its distance from the
    pivot, its hand and its stretch), static lines left out: whatever the last frame
    showed, a frame is measured from the jaw itself, so a big step, a reordered sequence
    or a loss does not hand the jaw to another edge. ``previous`` (the tracks of edges
    lost in earlier frames) breaks ties: among the fitting segments the one that continues
    it is preferred. Without a jaw: the most salient segment (or pair).
    """
    total = len(segs)
    if jaw is not None:
        segs = [s for s in segs if not jaw.is_static(edge_line(s))]
    if jaw is not None and jaw.pivot_px is not None and jaw.shapes and config.edge == "auto":
        out = []
        for k in range(n_sides):
            fitting = [s for s in segs if jaw.fits_side(edge_line(s), k)]
            if not fitting:
                what = "the jaw's side" if n_sides == 1 else f"the jaw's side {k + 1}"
                return None, f"{what} is not found among the {total} straight edge(s) (none keeps its distance, hand and stretch about the pivot)"
            # pieces too short to pass as the jaw's edge only when nothing longer fits; the
            # lost track only breaks ties among the strong candidates: after a jump (a
            # reordered folder, a big step) it sits on whatever lies where the jaw was
            whole = [s for s in fitting if s.length_px >= config.min_edge_length_px] or fitting
            best = max(whole, key=salience)
            ties = [s for s in whole if salience(s) >= 0.5 * salience(best)]
            seg = None
            if previous and k < len(previous) and previous[k].fit is not None:
                shift, turn = track_gates(config, previous[k])
                seg = select_segment(ties, "auto", previous=previous[k].fit, previous_polarity=None, max_turn_deg=turn, max_shift_px=shift)
            out.append(seg if seg is not None else best)
        return out, f"took the jaw's {'side' if n_sides == 1 else 'two sides'} about the pivot among {total} straight edge(s)"
    if jaw is not None:
        segs = [s for s in segs if jaw.keeps_distance(edge_line(s))]
    if previous and previous[0].fit is not None:
        out = []
        for track in previous[:n_sides]:
            shift, turn = track_gates(config, track)
            seg = select_segment(segs, "auto", previous=track.fit, previous_polarity=track.polarity, max_turn_deg=turn, max_shift_px=shift)
            if seg is None:
                return None, "the tracked edge is gone (no straight edge continues it)"
            out.append(seg)
        return out, ""
    if not segs:
        return None, "no straight edge found" if total == 0 else f"none of the {total} straight edges can be the jaw's (static, or off the pivot)"
    if jaw is not None and jaw.pivot_px is not None and (n_sides == 2 or config.edge in ("lower", "upper")):
        # the pivot says which side of the jaw each edge is: below or above it on screen
        below = [s for s in segs if screen_side(s, jaw.pivot_px) > 0]
        above = [s for s in segs if screen_side(s, jaw.pivot_px) < 0]
        want = (below, above) if n_sides == 2 else ((below,) if config.edge == "lower" else (above,))
        if not all(want):
            return None, "the jaw's " + (" and ".join(w for w, c in zip(("lower", "upper"), (below, above)) if not c) if n_sides == 2 else config.edge) + " side is not found"
        out = [max(c, key=salience) for c in want]
        return out, f"took the jaw's {'two sides' if n_sides == 2 else config.edge + ' side'} (below/above the pivot) among {total} straight edge(s)"
    if n_sides == 2:
        pair = select_pair(segs)
        if pair is None:
            return None, "no pair of long edges of opposite polarity for the jaw's axis"
        return list(pair), f"took the jaw's two sides among {total} straight edge(s)"
    edge = config.edge if config.edge in ("lower", "upper") else "auto"
    seg = select_segment(segs, edge)
    what = {"auto": "the most salient (length x contrast)", "lower": "the lower side of the most salient pair", "upper": "the upper side of the most salient pair"}[edge]
    note = f"took {what} of {total} straight edge(s): {seg.length_px:.0f} px at {seg.fit.angle_deg:.2f} deg" if total > 1 else ""
    return [seg], note


def screen_side(seg: Segment, pivot_px) -> float:
    """+1 when ``seg``'s line passes below ``pivot_px`` on screen (the foot of the pivot on
    it has the larger image y), -1 above, 0 through it."""
    p = np.asarray(pivot_px, float)
    foot = p - float(seg.fit.distance_px(p[None, :])[0]) * seg.fit.normal
    return float(np.sign(foot[1] - p[1]))


def select_pair(segs):
    """The jaw's two sides, ``(lower, upper)`` on screen, or None."""
    lower = select_segment(segs, "lower")
    upper = select_segment(segs, "upper")
    if lower is None or upper is None or lower is upper:
        return None
    return lower, upper


def measure_segment(img, off, saturation, pts: EdgePoints, seg: Segment, *, config: MeasureConfig, sigma_px: float,
                    track: EdgeTrack | None, others_px=None, behind: SceneBehind | None = None) -> SideResult:
    """Quality checks, the pixel-profile refinement and the joint-plane angle of one segment.

    ``img`` is the converted crop of the frame at offset ``off``; ``pts`` and
    ``seg`` are in frame pixels; ``others_px`` are all edge points of the
    search region (default ``pts``), which keep the profile's band off other
    edges; ``behind`` is the static scene behind the jaw (:class:`SceneBehind`).
    """
    fit = _spacing_corrected(seg, sigma_px)
    sel = seg.index[fit.inliers]  # the points the line rests on
    xy_in = pts.xy_px[sel]
    contrast = median(pts.contrast[sel])
    prior = track if track is not None else EdgeTrack()

    def fail(reason):
        return SideResult(False, reason, float("nan"), float("nan"), xy_in, fit.endpoints_px, prior.lost_one_more(),
                          length_px=seg.length_px, rms_px=fit.rms_px, contrast=contrast)

    reason = _quality(seg, fit, prior, config, width_px=float(median(pts.width_px[sel])))
    if not reason:
        clipped = _clipped_share(img, xy_in - off, pts.normal[sel], pts.width_px[sel], saturation)
        if clipped > config.saturation_share:
            reason = f"saturated: {100 * clipped:.0f} % of the samples beside the edge are clipped"
    if reason:
        return fail(reason)
    angle, sigma_deg, line_px, profile = fit.angle_deg, fit.sigma_deg, fit.endpoints_px, None
    cam = config.camera
    if config.refine and (cam is None or not cam.has_distortion):
        profile, disagree = refine_line(img, off, fit, width_px=pts.width_px[sel], sigma_px=sigma_px, seg=seg, pts_xy=pts.xy_px,
                                        others_px=pts.xy_px if others_px is None else others_px,
                                        behind=behind, noise=pts.noise, blur_px=prior.blur_px)
        if disagree:
            return fail(disagree)
        if profile is not None:
            angle, sigma_deg, line_px, contrast = profile.angle_deg, profile.sigma_deg, profile.endpoints_px, profile.contrast
    if cam is not None:
        angle, sigma_deg = _plane_angle_of(cam, profile, xy_in, fit, sigma_px)
    track = _next_track(fit, seg, prior)
    if profile is not None:
        track = dataclasses.replace(track, blur_px=float(profile.blur_px))
    return SideResult(True, "", float(angle), float(sigma_deg), xy_in, line_px, track,
                      length_px=seg.length_px, rms_px=fit.rms_px, contrast=contrast, refined=profile is not None,
                      lack_of_fit=profile.lack_of_fit if profile is not None else float("nan"))


def _spacing_corrected(seg: Segment, sigma_px) -> LineFit:
    """The segment's fit with its σ rescaled for the actual point spacing (the segment was
    fitted assuming one point per pixel; points sit one per row or column)."""
    fit = seg.fit
    spacing = fit.length_px / max(np.count_nonzero(fit.inliers) - 1, 1)
    corr = correlation_factor(float(sigma_px), round(max(spacing, 0.5), 2))
    corr0 = correlation_factor(float(sigma_px), 1.0)
    if corr == corr0:
        return fit
    k = math.sqrt(corr / corr0)
    return dataclasses.replace(fit, sigma_deg=fit.sigma_deg * k, sigma_offset_px=fit.sigma_offset_px * k)


def _quality(seg: Segment, fit: LineFit, track: EdgeTrack, config: MeasureConfig, width_px: float = 0.0) -> str:
    """Why the edge cannot be trusted (length, occlusion, straightness), or ''.

    The straightness limit is ``config.max_residual_px`` or half the edge's width,
    whichever is larger: the points of a blurred real edge (JPEG blocks, chroma at half
    resolution) wander on the scale of its width while the line through them holds.
    """
    if seg.length_px < config.min_edge_length_px:
        return f"edge too short ({seg.length_px:.0f} px < {config.min_edge_length_px:.0f} px)"
    if len(track.lengths_px) >= 3:
        ref = median(np.asarray(track.lengths_px, float))
        if seg.length_px < config.occlusion_share * ref:
            return f"edge occluded or cut short ({seg.length_px:.0f} px of usual {ref:.0f} px)"
    limit = max(config.max_residual_px, 0.5 * width_px) if np.isfinite(width_px) else config.max_residual_px
    if fit.rms_px > limit:
        return f"residuals too large ({fit.rms_px:.2f} px > {limit:.2f} px)"
    return ""


def _next_track(fit: LineFit, seg: Segment, prior: EdgeTrack) -> EdgeTrack:
    motion, turn, known = 0.0, 0.0, False
    # a seed from the sequence's first frame (no length yet) says nothing of the motion
    if prior.fit is not None and prior.lost == 0 and prior.lengths_px:
        motion = float(np.max(np.abs(fit.distance_px(prior.fit.endpoints_px))))
        turn = abs(wrap_line_deg(fit.angle_deg - prior.fit.angle_deg))
        known = True
    return EdgeTrack(fit=fit, polarity=seg.polarity, lengths_px=tuple(prior.lengths_px)[-9:] + (seg.length_px,),
                     motion_px=motion, turn_deg=turn, motion_known=known, lost=0)


def _clipped_share(img, pts_xy, normal, width, saturation):
    """Share of samples just either side of the edge that sit at full scale or zero."""
    if not np.isfinite(saturation) or len(pts_xy) == 0:
        return 0.0
    h, w = img.shape
    off = min(max(median(np.asarray(width, float)), 0.8), 4.0)
    # the nearest pixels off the edge on its bright side (row 0) and dark side (row 1)
    q = np.rint(pts_xy + np.array([off, -off])[:, None, None] * normal).astype(int)
    v = img[np.minimum(np.maximum(q[..., 1], 0), h - 1), np.minimum(np.maximum(q[..., 0], 0), w - 1)]
    n = len(pts_xy)
    bright = np.count_nonzero(v[0] >= saturation - 1e-6) / n
    dark = np.count_nonzero(v[1] <= 1e-6) / n
    return max(0.0, bright, dark)


def _stretches(fit: LineFit, seg: Segment, pts_xy, blur0: float):
    """The stretches along ``fit`` for the profile fit, and whether each needs levels of its own.

    Without polarity flips: the run's gap-free pieces, sharing their levels.
    With flips: the runs of points of one polarity, each with levels of its
    own. Either way less three blur widths at each end, where a corner, the
    tip, a crossing or the flip bends the profile.
    """
    own = seg.flipped is not None
    if own:
        t_pts = (pts_xy[seg.index] - fit.point_px) @ fit.direction
        order = np.argsort(t_pts)
        t_pts, flip = t_pts[order], seg.flipped[order]
        bounds = [0, *(np.flatnonzero(np.diff(flip.astype(np.int8)) != 0) + 1).tolist(), len(t_pts)]
        t = np.array([[t_pts[i], t_pts[j - 1]] for i, j in itertools.pairwise(bounds)])
    else:
        pieces = seg.pieces_px if np.all(np.isfinite(seg.pieces_px)) else fit.endpoints_px[None]
        t = np.sort((np.asarray(pieces) - fit.point_px) @ fit.direction, axis=1)  # (k, 2)
    shrink = np.minimum(3.0 * blur0 + 1.0, 0.25 * (t[:, 1] - t[:, 0]))
    ranges = np.stack([t[:, 0] + shrink, t[:, 1] - shrink], axis=1)
    return ranges[ranges[:, 1] - ranges[:, 0] >= 2.0], own


def refine_line(img, off, fit: LineFit, *, width_px, sigma_px: float, seg: Segment, pts_xy, others_px,
                behind: SceneBehind | None = None, noise: float = float("nan"), blur_px: float = float("nan")):
    """Fit the blurred-step model to the pixels along the edge (:func:`~jawgauge.vision.profile.fit_edge_profile`).

    Returns ``(profile or None, reason)``: the profile fit in frame pixels, or
    None with an empty reason when the pixels do not support it (too few, a
    failed fit: the edge points' line stands), or None with the reason why the
    frame cannot be trusted (the two disagree).
    """
    width = median(np.asarray(width_px, float))
    # the last frame's fitted blur, where tracked: the fit then starts settled
    blur0 = float(blur_px) if np.isfinite(blur_px) else float(np.sqrt(max(width**2 - sigma_px**2, 0.09)))
    fit_c = dataclasses.replace(fit, point_px=fit.point_px - off, endpoints_px=fit.endpoints_px - off)
    ranges, own = _stretches(fit, seg, pts_xy, blur0)
    if len(ranges) == 0:
        return None, ""
    band = _band_half_width(fit, ranges, blur0, others_px)
    settled = bool(np.isfinite(blur_px))
    prof = None
    if behind is not None:
        # the jaw in front of the static scene: texture, clutter and objects behind no longer
        # pull the edge; where the scene is not what lies behind (the jaw rested there, the
        # light changed) the residuals say so, and smooth levels take over
        side = behind.jaw_side * (1.0 if float(fit.normal @ seg.polarity) >= 0 else -1.0)
        prof = fit_edge_profile(img, fit_c, t_range_px=ranges, blur_px=blur0, band_px=band, background=behind.image, jaw_side=side,
                                background_views=behind.views, background_noise=behind.noise, settled_start=settled)
        if prof is not None and (not prof.converged or (np.isfinite(noise) and prof.noise > 2.0 * noise + 0.002)):
            prof = None
    if prof is None:
        prof = fit_edge_profile(img, fit_c, t_range_px=ranges, blur_px=blur0, own_levels=own, band_px=band, settled_start=settled)
    if prof is None or not prof.converged or not np.isfinite(prof.sigma_deg):
        return None, ""
    if not (0.1 < prof.blur_px < 4.0 * width + 1.0):
        return None, ""
    # the pixel fit must agree with the edge points: if not, something (a crossing
    # edge, clutter merging into the edge) fools one of them. The edge points' line
    # has a bias of its own (pixel locking, the filter's response to shading) of up
    # to ~0.1 px across its length, which the tolerance allows for.
    turn = abs(wrap_line_deg(prof.angle_deg - fit.angle_deg))
    limit = 8.0 * float(np.hypot(fit.sigma_deg, prof.sigma_deg)) + math.degrees(0.2 / max(fit.length_px, 1.0))
    if turn > limit:
        return None, f"edge profile and edge points disagree ({turn:.3f} deg > {limit:.3f} deg)"
    prof = dataclasses.replace(prof, point_px=prof.point_px + off, endpoints_px=prof.endpoints_px + off)
    return prof, ""


def _band_half_width(fit: LineFit, ranges, blur0: float, others_px) -> float:
    """The profile band's half-width: the default ``3·blur + 3`` px, narrowed to stay clear of
    the nearest other edge running beside this one (a parallel edge a few pixels away, the
    jaw's other side on a thin jaw), but never below ``2.5·blur + 1`` (the step itself)."""
    wide = 3.0 * blur0 + 3.0
    xy = np.asarray(others_px, float)
    if xy.size == 0:
        return wide
    rel = xy - fit.point_px
    t, d = rel @ fit.direction, np.abs(rel @ fit.normal)
    beside = (t >= ranges[:, 0].min()) & (t <= ranges[:, 1].max()) & (d > 2.0 * blur0 + 1.0) & (d < wide + 2.0 * blur0 + 2.0)
    if np.count_nonzero(beside) < 5:  # a speck is handled by the robust weights
        return wide
    nearest = float(np.partition(d[beside], 4)[4])
    return float(np.clip(nearest - 2.0 * blur0 - 1.0, 2.5 * blur0 + 1.0, wide))


def _plane_angle_of(cam, profile, xy_in, fit: LineFit, sigma_px):
    """The angle in the joint plane: of the profile line when the camera has no distortion
    (a straight image line maps to a straight plane line), else of the undistorted points."""
    from .camera import image_to_plane

    if profile is not None:
        return plane_angle(profile, cam, image_to_plane)
    spacing = fit.length_px / max(np.count_nonzero(fit.inliers) - 1, 1)
    corr = correlation_factor(float(sigma_px), round(max(spacing, 0.5), 2))
    pfit = fit_line(image_to_plane(xy_in, cam), weights=fit.weights[fit.inliers], loss="none", corr_factor=corr, y_down=False)
    return pfit.angle_deg, pfit.sigma_deg


def plane_angle(profile, camera, image_to_plane):
    """Plane angle of an image line (camera without distortion), and its 1-sigma."""
    c = profile.point_px
    half = 0.5 * float(np.linalg.norm(profile.endpoints_px[1] - profile.endpoints_px[0]))
    a = np.radians(profile.angle_deg)

    def plane_deg(a_rad):
        u = np.array([np.cos(a_rad), -np.sin(a_rad)])  # image direction, y down
        p = image_to_plane(np.array([c - half * u, c + half * u]), camera)
        return float(np.degrees(np.arctan2(p[1, 1] - p[0, 1], p[1, 0] - p[0, 0])))

    d = 1e-4
    ang = float(wrap_line_deg(plane_deg(a)))
    gain = abs(float(wrap_line_deg(plane_deg(a + d) - plane_deg(a - d)))) / np.degrees(2 * d)
    return ang, profile.sigma_deg * gain

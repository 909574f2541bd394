"""Per-frame jaw-edge angle: sub-pixel edges → straight segments → target edge →
robust line fit, with ROI tracking, a zero reference and quality flags.

A frame whose edge cannot be trusted is reported with ``ok = False``, a reason
and a NaN angle; it is never given a made-up number.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from jawgauge.io import InputError, write_csv
from jawgauge.progress import progress
from jawgauge.robust import median

from .edges import EdgePoints, noise_gain, subpixel_edges, to_float_image
from .linefit import LineFit, correlation_factor, fit_line, wrap_line_deg
from .profile import fit_edge_profile
from .segments import select_segment, straight_segments

__all__ = [
    "MeasureConfig",
    "TrackState",
    "FrameMeasurement",
    "MeasureResult",
    "measure_image",
    "measure_frames",
    "measure_path",
    "parse_roi",
]


@dataclass(frozen=True)
class MeasureConfig:
    """How to measure the jaw edge.

    Parameters
    ----------
    roi_px : (x, y, w, h), optional
        Only look inside this box (pixels); default the whole frame.
    edge : {"auto", "lower", "upper"}
        ``auto``: the longest straight edge, then the same edge frame to
        frame; ``lower``/``upper``: the lowest/highest long edge on screen.
    sigma_px : float, optional
        Gaussian derivative filter (pixels) for finding the edge. Default
        None: the smallest of 1, 1.5, 2, 3, 4 px at which the edge stands
        clear of the noise, chosen on the first frame. The angle itself comes
        from the pixel-level refinement, which does not depend on it.
    low_threshold, high_threshold : float, optional
        Hysteresis thresholds (gradient, 0–1 intensity per pixel); default
        from the image noise.
    min_contrast : float
        Weakest step worth an edge (0–1 scale).
    min_edge_length_px : float
        A shorter target edge gives ``ok = False`` ("too short").
    max_residual_px : float
        Robust RMS distance of the edge points from the line above which the
        edge is not straight or not clean enough (``ok = False``).
    angle_tol_deg, max_gap_px, end_trim_px :
        Segmentation (see :func:`jawgauge.vision.segments.straight_segments`);
        ``end_trim_px=None`` trims ``3 * sigma_px + 1``.
    track : bool
        Search the next frame only near the last edge (faster, and keeps
        ``auto`` on the same edge).
    track_margin_px : float
        Margin around the last edge's bounding box, plus the last motion.
    max_turn_deg, max_shift_px : float
        How far the tracked edge may turn / move between frames at most; once
        it was found in two frames running the gates shrink to a few times
        its last motion (2x turn + 4°, 3x shift + 10 px), so an occluder's
        edge cannot take over.
    occlusion_share : float
        ``ok = False`` ("occluded") when the edge is shorter than this share of
        its median length over the previous ok frames.
    saturation_share : float
        ``ok = False`` ("saturated") when more than this share of the samples
        just either side of the edge are clipped at the full-scale value.
    camera : CameraModel, optional
        With a camera the edge points are undistorted and mapped into the
        joint plane (:func:`jawgauge.vision.camera.image_to_plane`) before the
        line fit, so the angle is the angle in the joint plane.
    zero_frame : int, optional
        Frame number whose angle is ``theta = 0``; default the first ok frame.
    keep_overlays : bool
        Keep each frame's edge points and line in the result (for Rerun).
    refine : bool
        Refine the line by fitting a blurred step to the pixels along it
        (:func:`jawgauge.vision.profile.fit_edge_profile`): reaches the
        Cramér–Rao bound; without it the edge points' robust line is used.
        Skipped with a distorting camera (the edge points are undistorted
        and fitted in the plane instead).
    """

    roi_px: tuple | None = None
    edge: str = "auto"
    sigma_px: float | None = None
    low_threshold: float | None = None
    high_threshold: float | None = None
    min_contrast: float = 0.02
    min_edge_length_px: float = 40.0
    max_residual_px: float = 1.0
    angle_tol_deg: float = 6.0
    max_gap_px: float = 4.0
    end_trim_px: float | None = None
    track: bool = True
    track_margin_px: float = 16.0
    max_turn_deg: float = 10.0
    max_shift_px: float = 40.0
    occlusion_share: float = 0.6
    saturation_share: float = 0.2
    camera: object | None = None
    zero_frame: int | None = None
    keep_overlays: bool = True
    refine: bool = True

    def __post_init__(self):
        if self.edge not in ("auto", "lower", "upper"):
            raise ValueError(f"edge must be 'auto', 'lower' or 'upper', got {self.edge!r}")
        if self.roi_px is not None:
            roi = tuple(int(v) for v in self.roi_px)
            if len(roi) != 4 or roi[2] <= 0 or roi[3] <= 0 or roi[0] < 0 or roi[1] < 0:
                raise ValueError(f"roi_px must be (x, y, w, h) with w, h > 0 and x, y >= 0, got {self.roi_px}")
            object.__setattr__(self, "roi_px", roi)
        if self.sigma_px is not None and self.sigma_px <= 0.3:
            raise ValueError("sigma_px must be > 0.3 (or None: chosen from the image)")


@dataclass(frozen=True)
class TrackState:
    """What one frame hands to the next: the last good edge and its history."""

    fit: LineFit | None = None
    polarity: np.ndarray | None = None
    lengths_px: tuple = ()
    motion_px: float = 0.0
    turn_deg: float = 0.0
    motion_known: bool = False
    lost: int = 0
    sigma_px: float | None = None


@dataclass(frozen=True)
class FrameMeasurement:
    """The measurement of one frame.

    ``angle_deg`` is NaN unless ``ok``; ``reason`` says why not (empty if ok).
    ``edge_points_px`` are the points the line was fitted to (image pixels),
    ``line_px`` the line's two endpoints ((2, 2), image pixels; NaN if none).
    """

    frame: int
    time_s: float
    angle_deg: float
    sigma_deg: float
    ok: bool
    reason: str
    edge_points_px: np.ndarray
    line_px: np.ndarray
    length_px: float = float("nan")
    rms_px: float = float("nan")
    contrast: float = float("nan")
    search_px: tuple | None = None
    state: TrackState | None = field(default=None, repr=False)
    refined: bool = False


def parse_roi(text: str) -> tuple[int, int, int, int]:
    """``"X,Y,W,H"`` → ``(x, y, w, h)``.

    Examples
    --------
    >>> parse_roi("10,20,300,200")
    (10, 20, 300, 200)
    """
    parts = [p.strip() for p in str(text).split(",")]
    try:
        vals = tuple(int(p) for p in parts)
    except ValueError:
        raise ValueError(f"ROI must be four integers X,Y,W,H, got {text!r}") from None
    if len(vals) != 4 or vals[2] <= 0 or vals[3] <= 0 or vals[0] < 0 or vals[1] < 0:
        raise ValueError(f"ROI must be X,Y,W,H with W, H > 0 and X, Y >= 0, got {text!r}")
    return vals


def _box_intersect(a, b):
    x0, y0 = max(a[0], b[0]), max(a[1], b[1])
    x1, y1 = min(a[0] + a[2], b[0] + b[2]), min(a[1] + a[3], b[1] + b[3])
    if x1 <= x0 or y1 <= y0:
        return None
    return (x0, y0, x1 - x0, y1 - y0)


def _search_box(shape, config: MeasureConfig, state: TrackState | None):
    h, w = shape
    base = (0, 0, w, h)
    if config.roi_px is not None:
        base = _box_intersect(base, config.roi_px)
        if base is None:
            raise ValueError(f"the ROI {config.roi_px} lies outside the {w}x{h} image")
    if not config.track or state is None or state.fit is None or state.lost > 0:
        return base, False
    e = state.fit.endpoints_px
    m = config.track_margin_px + 2.0 * state.motion_px
    x0, y0 = np.floor(e.min(0) - m).astype(int)
    x1, y1 = np.ceil(e.max(0) + m).astype(int)
    box = _box_intersect(base, (int(x0), int(y0), int(x1 - x0), int(y1 - y0)))
    return (box if box is not None else base), box is not None


def _edge_points(img, box, config: MeasureConfig, sigma_px: float, origin=(0, 0)) -> EdgePoints:
    """Edges in ``box`` (pixels of ``img``), in coordinates of the frame ``img``
    was cut from at ``origin``; the crop is padded so the filter sees real
    pixels at its border."""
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
    # the box in the coordinates of the filtered crop
    x, y = x - xa, y - ya
    p = pts.xy_px
    inside = (p[:, 0] >= x - 0.5) & (p[:, 0] < x + bw - 0.5) & (p[:, 1] >= y - 0.5) & (p[:, 1] < y + bh - 0.5)
    return (pts if inside.all() else pts.take(inside)).shifted(xa + origin[0], ya + origin[1])


_SIGMA_CHOICES_PX = (1.0, 1.5, 2.0, 3.0, 4.0)


def _choose_sigma(pts: EdgePoints, segs) -> float:
    """Smallest derivative filter whose edge peak stands 25 gradient-noise sigmas
    above the noise: below that, noise breaks the edge into fragments.

    The step contrast C and blur come from the longest segment (or the
    strongest points), the noise from the image: a step blurred by b gives a
    peak of ``C / (sqrt(2 pi) sqrt(b^2 + s^2))``, the filter passes white
    noise with gain ``sqrt(sum d^2 * sum g^2)``.
    """
    if not np.isfinite(pts.noise) or pts.noise <= 0 or len(pts) == 0:
        return _SIGMA_CHOICES_PX[0]
    if segs:
        idx = segs[0].index
        contrast = float(np.median(pts.contrast[idx]))
        width = float(np.median(pts.width_px[idx]))
    else:
        strong = pts.strength >= np.quantile(pts.strength, 0.9)
        contrast = float(np.median(pts.contrast[strong]))
        width = float(np.median(pts.width_px[strong]))
    blur = np.sqrt(max(width**2 - pts.sigma_px**2, 0.09))
    for s in _SIGMA_CHOICES_PX:
        gain = noise_gain(s)
        peak = contrast / (np.sqrt(2 * np.pi) * np.hypot(blur, s))
        if peak >= 25.0 * pts.noise * gain:
            return s
    return _SIGMA_CHOICES_PX[-1]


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


def _refine(img, fit, width_px, sigma_px, pieces_px):
    """Fit the blurred-step model to the pixels along the edge (see fit_edge_profile).

    The stretches are the run's gap-free pieces less three blur widths at
    each end, where a corner, the tip or a crossing starts to bend the profile.
    """
    width = median(np.asarray(width_px, float))
    blur0 = float(np.sqrt(max(width**2 - sigma_px**2, 0.09)))
    if not np.all(np.isfinite(pieces_px)):
        pieces_px = fit.endpoints_px[None]
    t = (np.asarray(pieces_px) - fit.point_px) @ fit.direction  # (k, 2)
    t = np.sort(t, axis=1)
    shrink = np.minimum(3.0 * blur0 + 1.0, 0.25 * (t[:, 1] - t[:, 0]))
    ranges = np.stack([t[:, 0] + shrink, t[:, 1] - shrink], axis=1)
    ranges = ranges[ranges[:, 1] - ranges[:, 0] >= 2.0]
    if len(ranges) == 0:
        return None
    prof = fit_edge_profile(img, fit, t_range_px=ranges, blur_px=blur0)
    if prof is None or not prof.converged or not np.isfinite(prof.sigma_deg):
        return None, ""
    # the pixel fit must agree with the edge points: if not, something (a
    # crossing edge, clutter merging into the edge) fools one of them
    turn = abs(wrap_line_deg(prof.angle_deg - fit.angle_deg))
    limit = 8.0 * float(np.hypot(fit.sigma_deg, prof.sigma_deg)) + 0.02
    if turn > limit:
        return None, f"edge profile and edge points disagree ({turn:.3f} deg > {limit:.3f} deg)"
    if not (0.1 < prof.blur_px < 4.0 * width + 1.0):
        return None, ""
    return prof, ""


def _plane_angle(profile, camera, image_to_plane):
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


def _fail(reason, state, search, sigma_px, pts=None):
    nan2 = np.full((2, 2), np.nan)
    lost = TrackState(
        fit=state.fit if state else None, polarity=state.polarity if state else None,
        lengths_px=state.lengths_px if state else (), motion_px=state.motion_px if state else 0.0,
        turn_deg=state.turn_deg if state else 0.0,
        lost=(state.lost + 1) if state else 1, sigma_px=sigma_px,
    )
    return FrameMeasurement(-1, float("nan"), float("nan"), float("nan"), False, reason,
                            np.zeros((0, 2)) if pts is None else pts, nan2, search_px=search, state=lost)


def _segments(pts, config, sigma_px, max_segments=8):
    trim = config.end_trim_px if config.end_trim_px is not None else 3.0 * sigma_px + 1.0
    return straight_segments(
        pts.xy_px, pts.normal, min_length_px=min(config.min_edge_length_px, 20.0) / 2.0,
        angle_tol_deg=config.angle_tol_deg, max_gap_px=config.max_gap_px, end_trim_px=trim,
        corr_factor=correlation_factor(sigma_px, 1.0), max_segments=max_segments, contrast=pts.contrast,
    )


def measure_image(image, config: MeasureConfig = MeasureConfig(), state: TrackState | None = None) -> FrameMeasurement:
    """Measure the target edge's angle in one frame.

    Parameters
    ----------
    image : 2-D (grey) or 3-D (BGR) array, uint8/uint16/float
    config : MeasureConfig
    state : TrackState, optional
        The ``state`` of the previous frame's result (tracking); None for a
        frame on its own.

    Returns
    -------
    FrameMeasurement
        With ``frame = -1`` and ``time_s = NaN`` (see :func:`measure_frames`)
        and ``state`` to pass to the next frame.

    Notes
    -----
    Steps: search region (``roi_px``, narrowed to the last edge when
    tracking) → :func:`~jawgauge.vision.edges.subpixel_edges` →
    :func:`~jawgauge.vision.segments.straight_segments` →
    :func:`~jawgauge.vision.segments.select_segment` → quality checks (length,
    occlusion, residuals, clipping) → pixel-level refinement
    (:func:`~jawgauge.vision.profile.fit_edge_profile`) → joint-plane angle
    when a camera is given. With ``sigma_px=None`` the derivative filter is
    chosen from the image's noise and contrast on the first frame and kept.

    Examples
    --------
    >>> from scipy.special import erf
    >>> y, x = np.mgrid[0:120, 0:160]
    >>> a = np.radians(12.0)          # an edge at +12 deg (CCW, screen y up)
    >>> d = (x - 80) * np.sin(a) + (y - 60) * np.cos(a)
    >>> img = (60 + 120 * 0.5 * (1 + erf(d / 1.5))).astype(np.uint8)
    >>> m = measure_image(img)
    >>> m.ok, abs(m.angle_deg - 12.0) < 0.01
    (True, True)
    """
    raw = np.asarray(image)
    if raw.ndim not in (2, 3) or raw.size == 0:
        raise ValueError(f"expected a 2-D grey or 3-D colour image, got shape {raw.shape}")
    search, tracked = _search_box(raw.shape[:2], config, state)
    # convert only the search region (plus room for the widest filter and the
    # profile band): tracking then costs what the region costs, not the frame
    pad = int(np.ceil(4 * _SIGMA_CHOICES_PX[-1])) + 4
    sx, sy, sw, sh = search
    ox, oy = max(0, sx - pad), max(0, sy - pad)
    img, saturation = to_float_image(raw[oy:min(raw.shape[0], sy + sh + pad), ox:min(raw.shape[1], sx + sw + pad)])
    off = np.array([ox, oy], dtype=float)
    box = (sx - ox, sy - oy, sw, sh)
    prev = state.fit if (state is not None and (tracked or state.lost <= 10)) else None
    if state is not None and state.fit is not None and not tracked and state.lost > 10:
        state = TrackState(sigma_px=state.sigma_px)  # lost for long: start afresh
    sigma = config.sigma_px or (state.sigma_px if state is not None else None)
    chosen_segs = None  # the segments the filter was chosen by, if they are this frame's
    if sigma is None:
        pts = _edge_points(img, box, config, _SIGMA_CHOICES_PX[0], (ox, oy))
        chosen_segs = _segments(pts, config, _SIGMA_CHOICES_PX[0]) if len(pts) >= 3 else []
        sigma = _choose_sigma(pts, chosen_segs)
        if sigma != _SIGMA_CHOICES_PX[0]:
            pts = _edge_points(img, box, config, sigma, (ox, oy))
            chosen_segs = None
    else:
        pts = _edge_points(img, box, config, sigma, (ox, oy))
    if len(pts) < 3:
        return _fail("no edge in the search region", state, search, config.sigma_px or None)
    lost_scale = 1 + (state.lost if state is not None else 0)
    shift_gate, turn_gate = config.max_shift_px * lost_scale, config.max_turn_deg * lost_scale
    if state is not None and state.lost == 0 and state.motion_known:
        # the edge moved motion_px / turned turn_deg between the last two frames:
        # allow a few times that and a little, so an occluder's edge nearby
        # cannot take its place
        shift_gate = min(shift_gate, 10.0 + 3.0 * state.motion_px)
        turn_gate = min(turn_gate, 4.0 + 2.0 * state.turn_deg)
    if prev is not None and config.track and tracked:
        # tracking: only points near the last edge, with its polarity, can continue it
        near = np.abs(prev.distance_px(pts.xy_px)) <= shift_gate + 2.0 * state.motion_px
        if state.polarity is not None:
            near &= pts.normal @ state.polarity >= np.cos(np.radians(turn_gate + config.angle_tol_deg))
        if not near.all():
            pts = pts.take(near)
        if len(pts) < 3:
            return _fail("the tracked edge is gone (no edge points near it)", state, search, sigma)
        segs = _segments(pts, config, sigma, max_segments=1)
    else:
        segs = chosen_segs if chosen_segs is not None else _segments(pts, config, sigma)
    if not segs:
        return _fail("no straight edge found", state, search, config.sigma_px or None, pts.xy_px[:0])
    seg = select_segment(
        segs, config.edge, previous=prev if config.track else None,
        previous_polarity=state.polarity if (state is not None and config.track) else None,
        max_turn_deg=turn_gate, max_shift_px=shift_gate,
    )
    if seg is None:
        return _fail("the tracked edge is gone (no straight edge continues it)", state, search, sigma)
    fit = seg.fit
    inl = fit.inliers
    # points sit one per row or column: their spacing sets how many share noise
    spacing = fit.length_px / max(np.count_nonzero(inl) - 1, 1)
    corr = correlation_factor(float(sigma), round(max(spacing, 0.5), 2))
    corr0 = correlation_factor(sigma, 1.0)
    if corr != corr0:  # the segment was fitted assuming unit spacing: rescale its sigma
        fit = dataclasses.replace(fit, sigma_deg=fit.sigma_deg * np.sqrt(corr / corr0), sigma_offset_px=fit.sigma_offset_px * np.sqrt(corr / corr0))
    sel = seg.index[inl]  # the points the line rests on
    xy_in = pts.xy_px[sel]
    width_in = pts.width_px[sel]
    contrast = median(pts.contrast[sel])

    def fail(reason):
        m = _fail(reason, state, search, sigma, xy_in)
        return dataclasses.replace(m, line_px=fit.endpoints_px, length_px=seg.length_px, rms_px=fit.rms_px, contrast=contrast)

    if seg.length_px < config.min_edge_length_px:
        return fail(f"edge too short ({seg.length_px:.0f} px < {config.min_edge_length_px:.0f} px)")
    if state is not None and len(state.lengths_px) >= 3:
        ref = median(np.asarray(state.lengths_px, float))
        if seg.length_px < config.occlusion_share * ref:
            return fail(f"edge occluded or cut short ({seg.length_px:.0f} px of usual {ref:.0f} px)")
    if fit.rms_px > config.max_residual_px:
        return fail(f"residuals too large ({fit.rms_px:.2f} px > {config.max_residual_px:.2f} px)")
    clipped = _clipped_share(img, xy_in - off, pts.normal[sel], width_in, saturation)
    if clipped > config.saturation_share:
        return fail(f"saturated: {100 * clipped:.0f} % of the samples beside the edge are clipped")

    angle, sigma_deg, line_px = fit.angle_deg, fit.sigma_deg, fit.endpoints_px
    profile = None
    cam = config.camera
    if config.refine and (cam is None or not cam.has_distortion):
        fit_c = dataclasses.replace(fit, point_px=fit.point_px - off, endpoints_px=fit.endpoints_px - off)
        profile, disagree = _refine(img, fit_c, width_in, sigma, seg.pieces_px - off)
        if disagree:
            return fail(disagree)
        if profile is not None:
            profile = dataclasses.replace(profile, point_px=profile.point_px + off, endpoints_px=profile.endpoints_px + off)
            angle, sigma_deg, line_px = profile.angle_deg, profile.sigma_deg, profile.endpoints_px
            contrast = profile.contrast
    if cam is not None:
        from .camera import image_to_plane

        if profile is not None:
            # no distortion: the image line maps to a straight plane line
            angle, sigma_deg = _plane_angle(profile, cam, image_to_plane)
        else:
            plane = image_to_plane(xy_in, cam)
            pfit = fit_line(plane, weights=fit.weights[inl], loss="none", corr_factor=corr, y_down=False)
            angle, sigma_deg = pfit.angle_deg, pfit.sigma_deg

    motion, turn, known = 0.0, 0.0, False
    if state is not None and state.fit is not None and state.lost == 0:
        motion = float(np.max(np.abs(fit.distance_px(state.fit.endpoints_px))))
        turn = abs(wrap_line_deg(fit.angle_deg - state.fit.angle_deg))
        known = True
    new_state = TrackState(
        fit=fit, polarity=seg.polarity, lengths_px=(tuple(state.lengths_px) if state else ())[-9:] + (seg.length_px,),
        motion_px=motion, turn_deg=turn, motion_known=known, lost=0, sigma_px=sigma,
    )
    return FrameMeasurement(
        frame=-1, time_s=float("nan"), angle_deg=float(angle), sigma_deg=float(sigma_deg), ok=True, reason="",
        edge_points_px=xy_in, line_px=line_px, length_px=seg.length_px, rms_px=fit.rms_px,
        contrast=contrast, search_px=search, state=new_state, refined=profile is not None,
    )


@dataclass(frozen=True)
class MeasureResult:
    """Angles of a sequence of frames.

    Arrays are one entry per frame. ``angle_deg`` / ``theta_deg`` /
    ``sigma_deg`` are NaN where ``ok`` is False; ``reasons`` says why.
    ``fps`` is the measuring speed (frames per second of measurement time,
    decoding excluded); ``wall_fps`` includes reading the frames.
    """

    frame: np.ndarray
    time_s: np.ndarray
    angle_deg: np.ndarray
    theta_deg: np.ndarray
    sigma_deg: np.ndarray
    ok: np.ndarray
    reasons: tuple
    fps: float
    wall_fps: float = float("nan")
    zero_frame: int | None = None
    edge_points_px: tuple | None = None
    line_px: np.ndarray | None = None
    length_px: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.frame)

    def columns(self) -> dict:
        """The CSV columns, in contract order."""
        return {
            "frame": self.frame.astype(np.int64),
            "time_s": self.time_s,
            "angle_deg": np.where(self.ok, self.angle_deg, np.nan),
            "theta_deg": np.where(self.ok, self.theta_deg, np.nan),
            "sigma_deg": np.where(self.ok, self.sigma_deg, np.nan),
            "ok": self.ok.astype(np.int64),
        }

    def to_csv(self, path) -> Path:
        """Write ``frame, time_s, angle_deg, theta_deg, sigma_deg, ok`` (empty cells where not ok)."""
        return write_csv(path, self.columns(), formats={"time_s": "%.9f", "angle_deg": "%.6f", "theta_deg": "%.6f", "sigma_deg": "%.3e"})

    def summary(self) -> str:
        """One line: frames, ok share, median sigma, speed."""
        n = len(self.frame)
        k = int(np.count_nonzero(self.ok))
        med = float(np.median(self.sigma_deg[self.ok])) if k else float("nan")
        share = 100.0 * k / n if n else 0.0
        line = f"{n} frames, {k} ok ({share:.1f} %), median sigma {med:.2g} deg, {self.fps:.0f} frames/s"
        if k < n:
            reasons = [r for r in self.reasons if r]
            common = max(set(reasons), key=reasons.count) if reasons else ""
            line += f"; most common failure: {common}"
        return line


def measure_frames(frames, config: MeasureConfig = MeasureConfig(), *, show_progress: bool | None = None, total: int | None = None, on_frame=None) -> MeasureResult:
    """Measure every frame of an iterable of ``(frame_number, time_s, image)``.

    ``on_frame(image, measurement)``, if given, is called after each frame
    (e.g. to log it to Rerun without keeping the images).

    The edge is tracked from frame to frame (``config.track``); ``theta_deg``
    is the angle unwrapped over the sequence (a line turns by 180° to itself)
    and taken relative to ``config.zero_frame`` or the first ok frame.

    Raises
    ------
    InputError
        When ``config.zero_frame`` is not among the frames or has no ok edge.

    Examples
    --------
    >>> from scipy.special import erf
    >>> y, x = np.mgrid[0:120, 0:160]
    >>> def frame(a_deg):
    ...     a = np.radians(a_deg)
    ...     d = (x - 80) * np.sin(a) + (y - 60) * np.cos(a)
    ...     return (60 + 120 * 0.5 * (1 + erf(d / 1.5))).astype(np.uint8)
    >>> r = measure_frames([(0, 0.0, frame(5.0)), (1, 0.04, frame(7.0))])
    >>> np.round(r.theta_deg, 2).tolist()
    [0.0, 2.0]
    """
    total = total if total is not None else (len(frames) if hasattr(frames, "__len__") else None)
    rows = []
    state = None
    busy = 0.0
    t_wall = time.perf_counter()
    for n, t, image in progress(frames, desc="measure", total=total, unit="frame", enabled=show_progress):
        t0 = time.perf_counter()
        try:
            m = measure_image(image, config, state)
        except ValueError as exc:
            raise InputError(None, f"frame {n} cannot be measured ({exc})", "check the frame source and the --roi", line=int(n), what="frame") from None
        busy += time.perf_counter() - t0
        state = m.state
        m = dataclasses.replace(m, frame=int(n), time_s=float(t), state=None)
        if on_frame is not None:
            on_frame(image, m)
        rows.append(m)
    wall = time.perf_counter() - t_wall
    k = len(rows)
    frame = np.array([r.frame for r in rows], dtype=np.int64)
    ok = np.array([r.ok for r in rows], dtype=bool)
    angle = np.array([r.angle_deg for r in rows], dtype=float)
    sigma = np.array([r.sigma_deg for r in rows], dtype=float)
    theta = np.full(k, np.nan)
    zero = None
    if np.any(ok):
        unwrapped = np.full(k, np.nan)
        unwrapped[ok] = np.unwrap(angle[ok], period=180.0)
        if config.zero_frame is not None:
            hit = np.flatnonzero(frame == config.zero_frame)
            if hit.size == 0:
                raise InputError(None, f"the zero frame {config.zero_frame} is not among the frames", "choose a frame number that exists", line=config.zero_frame, what="frame")
            if not ok[hit[0]]:
                raise InputError(None, f"the zero frame {config.zero_frame} has no trustworthy edge ({rows[hit[0]].reason})", "choose another zero frame", line=config.zero_frame, what="frame")
            zi = int(hit[0])
        else:
            zi = int(np.flatnonzero(ok)[0])
        zero = int(frame[zi])
        theta = unwrapped - unwrapped[zi]
    elif config.zero_frame is not None and k:
        raise InputError(None, f"the zero frame {config.zero_frame} has no trustworthy edge (no frame has one)", "check the ROI and the edge choice", line=config.zero_frame, what="frame")
    return MeasureResult(
        frame=frame,
        time_s=np.array([r.time_s for r in rows], dtype=float),
        angle_deg=angle,
        theta_deg=theta,
        sigma_deg=sigma,
        ok=ok,
        reasons=tuple(r.reason for r in rows),
        fps=k / busy if busy > 0 else float("nan"),
        wall_fps=k / wall if wall > 0 else float("nan"),
        zero_frame=zero,
        edge_points_px=tuple(r.edge_points_px for r in rows) if config.keep_overlays else None,
        line_px=np.array([r.line_px for r in rows]).reshape(k, 2, 2) if config.keep_overlays else None,
        length_px=np.array([r.length_px for r in rows], dtype=float),
    )


def measure_path(path, config: MeasureConfig = MeasureConfig(), fps: float | None = None, *, show_progress: bool | None = None) -> MeasureResult:
    """Open ``path`` (recording folder, video or image folder) and measure it.

    Raises
    ------
    InputError
        From :func:`jawgauge.frames.open_source` and while reading.
    """
    from jawgauge.frames import open_source

    src = open_source(path, fps=fps)
    return measure_frames(src, config, show_progress=show_progress, total=src.n_frames)

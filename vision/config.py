"""How to measure the jaw edge: :class:`MeasureConfig`, shared by the frame steps
(:mod:`.tracking`) and the sequence (:mod:`.measure`).

Examples
--------
>>> MeasureConfig(edge="axis").n_sides
2
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["MeasureConfig", "EDGES"]

#: what ``edge`` may be
EDGES = ("auto", "lower", "upper", "axis")


@dataclass(frozen=True)
class MeasureConfig:
    """How to measure the jaw edge.

    Parameters
    ----------
    roi_px : (x, y, w, h), optional
        Only look inside this box (pixels); default the whole frame.
    edge : {"auto", "lower", "upper", "axis"}
        ``auto``: in a sequence the straight edge that turns (the jaw's side),
        on one image the most salient (length × contrast), then the same edge
        frame to frame; ``lower``/``upper``: of the jaw's two long sides the
        one lower/higher on screen in the first frame, then tracked;
        ``axis``: both sides, reporting their bisector (the jaw's axis: √2
        less noise, and biases common to both sides cancel) and the taper
        (the angle between them).
    pivot_px : (x, y), optional
        The jaw's hinge in the image, a hint: the jaw's straight sides keep
        their distances from it whatever the angle. Default: fitted over the
        sequence when the jaw turns enough.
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
        edge is not straight or not clean enough (``ok = False``); half the
        edge's width when that is larger (a blurred real edge's points wander
        on the scale of its width).
    angle_tol_deg, max_gap_px, end_trim_px :
        Segmentation (see :func:`jawgauge.vision.segments.straight_segments`);
        ``end_trim_px=None`` trims ``3 * sigma_px + 1``.
    track : bool
        Search the next frame only near the last edge (faster, and keeps
        the same edge).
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
    acquire_frames : int
        How many frames of a sequence (spread over it) are searched for the
        edge that turns before measuring (:func:`jawgauge.vision.target.find_jaw`).
    min_turn_deg : float
        An edge that turns less than this over those frames counts as still.
    colour : bool
        For colour frames, measure in the colour channel that best separates
        the jaw from the scene behind it, when it beats grey clearly
        (:func:`jawgauge.vision.colour.choose_channel`); else grey.
    """

    roi_px: tuple | None = None
    edge: str = "auto"
    pivot_px: tuple | None = None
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
    acquire_frames: int = 24
    min_turn_deg: float = 1.0
    colour: bool = True

    def __post_init__(self):
        if self.edge not in EDGES:
            raise ValueError(f"edge must be one of {', '.join(EDGES)}, got {self.edge!r}")
        if self.roi_px is not None:
            roi = tuple(int(v) for v in self.roi_px)
            if len(roi) != 4 or roi[2] <= 0 or roi[3] <= 0 or roi[0] < 0 or roi[1] < 0:
                raise ValueError(f"roi_px must be (x, y, w, h) with w, h > 0 and x, y >= 0, got {self.roi_px}")
            object.__setattr__(self, "roi_px", roi)
        if self.pivot_px is not None:
            pivot = tuple(float(v) for v in self.pivot_px)
            if len(pivot) != 2 or not all(np.isfinite(pivot)):
                raise ValueError(f"pivot_px must be (x, y), got {self.pivot_px}")
            object.__setattr__(self, "pivot_px", pivot)
        if self.sigma_px is not None and self.sigma_px <= 0.3:
            raise ValueError("sigma_px must be > 0.3 (or None: chosen from the image)")
        if self.acquire_frames < 1:
            raise ValueError("acquire_frames must be at least 1")

    @property
    def n_sides(self) -> int:
        """How many edges each frame measures: 2 for the axis, else 1."""
        return 2 if self.edge == "axis" else 1

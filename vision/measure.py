"""Per-frame jaw angle: sub-pixel edges → straight segments → the jaw's edge →
robust line fit and pixel-profile refinement, with tracking, a zero reference
and quality flags.

Over a sequence the jaw is the straight edge that turns (:mod:`.target`): the
scene's static edges never win. A frame whose edge cannot be trusted is
reported with ``ok = False``, a reason and a NaN angle; it is never given a
made-up number.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from jawgauge.angles import ANGLE_COLUMNS
from jawgauge.frames import UNREADABLE, UnreadableFrame
from jawgauge.io import InputError, ParameterError, write_csv
from jawgauge.progress import progress

from .background import StaticScene, static_scene
from .colour import Channel, choose_channel, to_channel
from .config import EDGES, MeasureConfig
from .linefit import wrap_line_deg
from .target import JawTarget, edge_line, find_jaw
from .tracking import (
    SIGMA_CHOICES_PX,
    EdgeTrack,
    SceneBehind,
    SideResult,
    choose_fresh,
    choose_sigma,
    continue_edge,
    edge_points,
    measure_segment,
    screen_side,
    search_box,
    straight_candidates,
)

__all__ = [
    "MeasureConfig",
    "TrackState",
    "FrameMeasurement",
    "MeasureResult",
    "measure_image",
    "measure_frames",
    "parse_roi",
    "parse_point",
    "EDGES",
]

_NO_POINTS = np.zeros((0, 2))


@dataclass(frozen=True)
class TrackState:
    """What one frame hands to the next: the tracked edge(s), the filter, the jaw."""

    sides: tuple = ()
    sigma_px: float | None = None
    jaw: JawTarget | None = None
    scene: StaticScene | None = None
    channel: Channel | None = None  # the colour channel the frames are measured in (None: grey)

    @property
    def fit(self):
        """The first side's last line (None when nothing is tracked)."""
        return self.sides[0].fit if self.sides else None


@dataclass(frozen=True)
class FrameMeasurement:
    """The measurement of one frame.

    ``angle_deg`` is NaN unless ``ok``; ``reason`` says why not (empty if ok).
    ``edge_points_px`` are the points the line was fitted to (image pixels),
    ``line_px`` the line's two endpoints ((2, 2), image pixels; NaN if none);
    for the axis, ``line_px`` is the bisector and ``taper_deg`` the angle
    between the sides. ``note`` says which edge was taken when there was a
    choice.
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
    taper_deg: float = float("nan")
    note: str = ""
    lack_of_fit: float = float("nan")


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


def parse_point(text: str) -> tuple[float, float]:
    """``"X,Y"`` → ``(x, y)`` in pixels.

    Examples
    --------
    >>> parse_point("212.5,240")
    (212.5, 240.0)
    """
    parts = [p.strip() for p in str(text).split(",")]
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise ValueError(f"a point is two numbers X,Y, got {text!r}") from None
    if len(vals) != 2 or not all(np.isfinite(vals)):
        raise ValueError(f"a point is two numbers X,Y, got {text!r}")
    return vals


@dataclass(frozen=True)
class _Crop:
    """The part of a frame this frame's search needs, converted once to 0–1 floats."""

    img: np.ndarray
    saturation: float
    off: np.ndarray  # frame coordinates of the crop's pixel (0, 0)
    boxes: tuple  # per side: (search box in frame pixels, tracked)
    scene: np.ndarray | None = None  # the same crop of the static scene behind the jaw
    views: np.ndarray | None = None  # and of how many frames saw each of its pixels
    scene_noise: float | None = None  # the frames' pixel noise the scene was made from


def _crop(raw, config: MeasureConfig, state: TrackState | None) -> _Crop:
    tracks = state.sides if state is not None and state.sides and config.track else (None,) * config.n_sides
    boxes = tuple(search_box(raw.shape[:2], config, t) for t in tracks)
    x0 = min(b[0][0] for b in boxes)
    y0 = min(b[0][1] for b in boxes)
    x1 = max(b[0][0] + b[0][2] for b in boxes)
    y1 = max(b[0][1] + b[0][3] for b in boxes)
    # convert only the search region (plus room for the widest filter and the
    # profile band): tracking then costs what the region costs, not the frame
    pad = int(np.ceil(4 * SIGMA_CHOICES_PX[-1])) + 4 + 26
    ox, oy = max(0, x0 - pad), max(0, y0 - pad)
    ya, xa = min(raw.shape[0], y1 + pad), min(raw.shape[1], x1 + pad)
    img, saturation = to_channel(raw[oy:ya, ox:xa], state.channel if state is not None else None)
    scene = views = None
    if state is not None and state.scene is not None and state.scene.image.shape == raw.shape[:2]:
        scene = state.scene.image[oy:ya, ox:xa]
        views = state.scene.views[oy:ya, ox:xa] if state.scene.views is not None else None
    return _Crop(img, saturation, np.array([ox, oy], float), boxes, scene, views, state.scene.noise if scene is not None else None)


def _local(box, off):
    return (box[0] - int(off[0]), box[1] - int(off[1]), box[2], box[3])


def _filter_and_points(crop: _Crop, config, state, box):
    """The derivative filter (chosen on the first frame) and the edge points in ``box``."""
    sigma = config.sigma_px or (state.sigma_px if state is not None else None)
    origin = (int(crop.off[0]), int(crop.off[1]))
    if sigma is not None:
        return sigma, edge_points(crop.img, _local(box, crop.off), config, sigma, origin), None
    pts = edge_points(crop.img, _local(box, crop.off), config, SIGMA_CHOICES_PX[0], origin)
    segs = straight_candidates(pts, config, SIGMA_CHOICES_PX[0]) if len(pts) >= 3 else []
    sigma = choose_sigma(pts, segs)
    if sigma != SIGMA_CHOICES_PX[0]:
        return sigma, edge_points(crop.img, _local(box, crop.off), config, sigma, origin), None
    return sigma, pts, segs


def measure_image(image, config: MeasureConfig = MeasureConfig(), state: TrackState | None = None) -> FrameMeasurement:
    """Measure the jaw edge's angle in one frame.

    Parameters
    ----------
    image : 2-D (grey) or 3-D (BGR) array, uint8/uint16/float
    config : MeasureConfig
    state : TrackState, optional
        The ``state`` of the previous frame's result (tracking), or the state
        :func:`measure_frames` seeds from the sequence; None for a frame on
        its own.

    Returns
    -------
    FrameMeasurement
        With ``frame = -1`` and ``time_s = NaN`` (see :func:`measure_frames`)
        and ``state`` to pass to the next frame.

    Notes
    -----
    Steps (:mod:`jawgauge.vision.tracking`): search region (``roi_px``,
    narrowed to the last edge when tracking) → sub-pixel edge points →
    straight segments → the segment continuing the tracked edge (either
    polarity: where something darker than the jaw lies behind it, the edge's
    contrast flips) or, with nothing tracked, the choice among them (static
    lines and lines off the pivot left out) → quality checks (length,
    occlusion, residuals, clipping) → pixel-level refinement → joint-plane
    angle when a camera is given. For the axis both sides go through these
    steps. With ``sigma_px=None`` the derivative filter is chosen from the
    image's noise and contrast on the first frame and kept.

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
    state = _restart_if_lost_long(state)
    crop = _crop(raw, config, state)
    jaw = state.jaw if state is not None else None
    tracks = state.sides if state is not None and state.sides and config.track else ()
    tracked = bool(tracks) and all(t for _, t in crop.boxes) and all(tr.lost == 0 for tr in tracks)
    m = _measure_tracked(crop, config, state, tracks, jaw) if tracked else _measure_fresh(crop, config, state, tracks, jaw)
    if tracked and not m.ok and jaw is not None and jaw.shapes and config.edge == "auto":
        # re-acquisition in the same frame: the jaw itself (its distance, hand and stretch
        # about the pivot) is looked for in the whole search region, the reason kept
        again = _measure_fresh(_crop(raw, config, _untracked(state)), config, state, m.state.sides if m.state is not None else tracks, jaw)
        if again.ok:
            m = dataclasses.replace(again, note=f"re-acquired the jaw ({m.reason})")
    if state is not None and state.channel is not None and m.state is not None:
        m = dataclasses.replace(m, state=dataclasses.replace(m.state, channel=state.channel))
    return m


def _untracked(state: TrackState) -> TrackState:
    """``state`` without its tracked edges: the whole search region is looked at."""
    return dataclasses.replace(state, sides=())


def _restart_if_lost_long(state: TrackState | None) -> TrackState | None:
    """After more than 10 lost frames the old edge says nothing any more: start afresh."""
    if state is not None and state.sides and all(t.lost > 10 for t in state.sides):
        return dataclasses.replace(state, sides=())
    return state


def _measure_tracked(crop: _Crop, config, state: TrackState, tracks, jaw) -> FrameMeasurement:
    sides = []
    sigma = state.sigma_px
    for side, (track, (box, _)) in enumerate(zip(tracks, crop.boxes)):
        sigma, pts, _ = _filter_and_points(crop, config, state, box)
        seg, why, pts_near = continue_edge(pts, config, sigma, track, jaw, side)
        if seg is None:
            sides.append(SideResult(False, why, float("nan"), float("nan"), pts_near.xy_px[:0], np.full((2, 2), np.nan), track.lost_one_more()))
            continue
        sides.append(measure_segment(crop.img, crop.off, crop.saturation, pts_near, seg, config=config, sigma_px=sigma, track=track,
                                     others_px=pts.xy_px, behind=_behind(crop, jaw, side)))
    return _combine(sides, config, sigma, jaw, crop, "", state.scene)


def _measure_fresh(crop: _Crop, config, state: TrackState | None, tracks, jaw) -> FrameMeasurement:
    box = crop.boxes[0][0]
    sigma, pts, segs = _filter_and_points(crop, config, state, box)
    if len(pts) < 3:
        return _failed("no edge in the search region", config, sigma, jaw, tracks, crop, scene=state.scene if state is not None else None)
    if segs is None or jaw is not None:
        # with a jaw to find, look further down the list: a cluttered scene's long static
        # edges can fill the first places
        segs = straight_candidates(pts, config, sigma, max_segments=24 if jaw is not None else 8)
    chosen, note = choose_fresh(segs, config, jaw, config.n_sides, previous=tracks)
    if chosen is None:
        return _failed(note, config, sigma, jaw, tracks, crop, pts.xy_px[:0], state.scene if state is not None else None)
    if tracks and len(chosen) == len(tracks):
        priors = tracks
    else:
        priors = (None,) * len(chosen)
    sides = [measure_segment(crop.img, crop.off, crop.saturation, pts, seg, config=config, sigma_px=sigma, track=prior, behind=_behind(crop, jaw, k))
             for k, (seg, prior) in enumerate(zip(chosen, priors))]
    return _combine(sides, config, sigma, jaw, crop, note if not tracks else "", state.scene if state is not None else None)


def _behind(crop: _Crop, jaw: JawTarget | None, side: int) -> SceneBehind | None:
    """The static scene behind the jaw in this crop, for the occlusion model, or None (no
    static scene, or no pivot to say on which side of the edge the jaw lies)."""
    if crop.scene is None or jaw is None or jaw.pivot_px is None or side >= len(jaw.sides):
        return None
    # the pivot lies inside the jaw: at the side's signed distance along its polarity normal
    return SceneBehind(crop.scene, crop.views, crop.scene_noise, float(np.sign(jaw.sides[side][1])))


def _failed(reason, config, sigma, jaw, tracks, crop, pts=None, scene=None) -> FrameMeasurement:
    lost = tuple(t.lost_one_more() for t in tracks) if tracks else ()
    return FrameMeasurement(-1, float("nan"), float("nan"), float("nan"), False, reason,
                            np.zeros((0, 2)) if pts is None else pts, np.full((2, 2), np.nan),
                            search_px=crop.boxes[0][0], state=TrackState(lost, sigma, jaw, scene))


def _combine(sides, config, sigma, jaw, crop, note, scene=None) -> FrameMeasurement:
    """One frame's measurement from its side(s): the side itself, or the axis of two."""
    state = TrackState(tuple(s.track for s in sides), sigma, jaw, scene)
    search = crop.boxes[0][0]
    points = np.concatenate([s.points_px for s in sides]) if len(sides) > 1 else sides[0].points_px
    bad = [s for s in sides if not s.ok]
    first = sides[0]
    common = dict(length_px=min(s.length_px for s in sides), rms_px=max(s.rms_px for s in sides), contrast=first.contrast,
                  search_px=search, state=state, note=note)
    if bad:
        reason = bad[0].reason if len(sides) == 1 else f"side {sides.index(bad[0]) + 1}: {bad[0].reason}"
        return FrameMeasurement(-1, float("nan"), float("nan"), float("nan"), False, reason, points, first.line_px, **common)
    if len(sides) == 1:
        return FrameMeasurement(-1, float("nan"), first.angle_deg, first.sigma_deg, True, "", points, first.line_px,
                                refined=first.refined, lack_of_fit=first.lack_of_fit, **common)
    a, b = sides
    half = wrap_line_deg(b.angle_deg - a.angle_deg) / 2.0
    axis = wrap_line_deg(a.angle_deg + half)
    line = 0.5 * (a.line_px + _same_order(a.line_px, b.line_px))
    return FrameMeasurement(-1, float("nan"), float(axis), 0.5 * float(np.hypot(a.sigma_deg, b.sigma_deg)), True, "", points, line,
                            refined=a.refined and b.refined, taper_deg=float(-2.0 * half),
                            lack_of_fit=max(a.lack_of_fit, b.lack_of_fit), **common)


def _same_order(ref, other):
    """``other``'s endpoints in the order that pairs them with ``ref``'s."""
    swapped = other[::-1]
    return other if np.sum((ref - other) ** 2) <= np.sum((ref - swapped) ** 2) else swapped


@dataclass(frozen=True)
class MeasureResult:
    """Angles of a sequence of frames.

    Arrays are one entry per frame. ``angle_deg`` / ``theta_deg`` /
    ``sigma_deg`` are NaN where ``ok`` is False; ``reasons`` says why.
    ``taper_deg`` (the angle between the jaw's sides) is measured only for
    ``edge="axis"`` (NaN otherwise). ``fps`` is the measuring speed (frames
    per second of measurement time, decoding excluded); ``wall_fps``
    includes reading the frames. ``note`` says how the jaw's edge was found.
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
    taper_deg: np.ndarray | None = None
    note: str = ""
    pivot_px: tuple | None = None
    source: tuple | None = None  # an image folder's file name per frame (the CSV's ``source`` column)

    def __len__(self) -> int:
        return len(self.frame)

    def columns(self) -> dict:
        """The CSV columns, in contract order (``taper_deg`` last, for the axis)."""
        values = {
            "frame": self.frame.astype(np.int64),
            "time_s": self.time_s,
            "angle_deg": np.where(self.ok, self.angle_deg, np.nan),
            "theta_deg": np.where(self.ok, self.theta_deg, np.nan),
            "sigma_deg": np.where(self.ok, self.sigma_deg, np.nan),
            "ok": self.ok.astype(np.int64),
        }
        cols = {name: values[name] for name in ANGLE_COLUMNS}
        if self.taper_deg is not None:
            cols["taper_deg"] = np.where(self.ok, self.taper_deg, np.nan)
        if self.source is not None:
            cols["source"] = np.array(self.source, dtype=object)
        return cols

    def to_csv(self, path) -> Path:
        """Write ``frame, time_s, angle_deg, theta_deg, sigma_deg, ok`` [``, taper_deg``] [``, source``] (empty cells where not ok)."""
        return write_csv(path, self.columns(), formats={"time_s": "%.9f", "angle_deg": "%.6f", "theta_deg": "%.6f", "sigma_deg": "%.3e", "taper_deg": "%.6f"})

    def summary(self) -> str:
        """One line: frames, ok share, median sigma (and taper spread), speed."""
        n = len(self.frame)
        k = int(np.count_nonzero(self.ok))
        med = float(np.median(self.sigma_deg[self.ok])) if k else float("nan")
        share = 100.0 * k / n if n else 0.0
        line = f"{n} frames, {k} ok ({share:.1f} %), median sigma {med:.2g} deg, {self.fps:.0f} frames/s"
        if self.taper_deg is not None and k > 1:
            line += f", taper {np.mean(self.taper_deg[self.ok]):.3f} deg (spread {np.std(self.taper_deg[self.ok], ddof=1):.2g} deg)"
        unreadable = [int(f) for f, r in zip(self.frame, self.reasons) if r.startswith(UNREADABLE)]
        if unreadable:
            shown = ", ".join(map(str, unreadable[:5])) + (", ..." if len(unreadable) > 5 else "")
            line += f"; {len(unreadable)} unreadable (frame {shown})"
        if k < n:
            reasons = [r for r in self.reasons if r]
            common = max(set(reasons), key=reasons.count) if reasons else ""
            line += f"; most common failure: {common}"
        return line


def measure_frames(frames, config: MeasureConfig = MeasureConfig(), *, show_progress: bool | None = None, total: int | None = None, on_frame=None) -> MeasureResult:
    """Measure every frame of an iterable of ``(frame_number, time_s, image)``.

    ``on_frame(image, measurement)``, if given, is called after each frame
    (e.g. to log it to Rerun without keeping the images).

    First the jaw is found: a sample of ``config.acquire_frames`` frames
    spread over the sequence (the first ones, for a one-pass iterable) is
    searched for the straight edge that turns (:func:`jawgauge.vision.target.find_jaw`);
    the measurement starts from it in the first frame. Then the edge is
    tracked from frame to frame (``config.track``); ``theta_deg`` is the
    angle unwrapped over the sequence (a line turns by 180° to itself) and
    taken relative to ``config.zero_frame`` or the first ok frame.

    Raises
    ------
    InputError
        When ``config.zero_frame`` is not among the frames or has no ok edge.
    ParameterError
        When a frame cannot be measured with this ``roi`` (parameter ``roi``).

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
    t_wall = time.perf_counter()
    frames, state, busy = _acquire(frames, config, total)
    rows = []
    for n, t, image in progress(frames, desc="measure", total=total, unit="frame", enabled=show_progress):
        if isinstance(image, UnreadableFrame):
            # no image, no trustworthy edge: the frame is a row with ok = 0 and its reason; tracking carries on past it
            rows.append(FrameMeasurement(int(n), float(t), float("nan"), float("nan"), False, image.reason, _NO_POINTS, np.full((2, 2), np.nan)))
            continue
        t0 = time.perf_counter()
        try:
            m = measure_image(image, config, state)
        except ValueError as exc:
            raise ParameterError("roi", f"frame {n} cannot be measured ({exc})", "check the frame source and {name}", line=int(n), what="frame") from None
        busy += time.perf_counter() - t0
        state = m.state
        m = dataclasses.replace(m, frame=int(n), time_s=float(t), state=None)
        if on_frame is not None:
            on_frame(image, m)
        # a long video's per-frame edge points would add up: keep them only when asked
        rows.append(m if config.keep_overlays else dataclasses.replace(m, edge_points_px=_NO_POINTS))
    wall = time.perf_counter() - t_wall
    jaw = state.jaw if state is not None else None
    return _result(rows, config, busy, wall, jaw)


def _result(rows, config: MeasureConfig, busy: float, wall: float, jaw: JawTarget | None) -> MeasureResult:
    k = len(rows)
    frame = np.array([r.frame for r in rows], dtype=np.int64)
    ok = np.array([r.ok for r in rows], dtype=bool)
    angle = np.array([r.angle_deg for r in rows], dtype=float)
    theta, zero = _theta(frame, ok, angle, rows, config, _pointing(rows, ok, angle, jaw))
    note = jaw.note if jaw is not None else (rows[0].note if rows else "")
    return MeasureResult(
        frame=frame,
        time_s=np.array([r.time_s for r in rows], dtype=float),
        angle_deg=angle,
        theta_deg=theta,
        sigma_deg=np.array([r.sigma_deg for r in rows], dtype=float),
        ok=ok,
        reasons=tuple(r.reason for r in rows),
        fps=k / busy if busy > 0 else float("nan"),
        wall_fps=k / wall if wall > 0 else float("nan"),
        zero_frame=zero,
        edge_points_px=tuple(r.edge_points_px for r in rows) if config.keep_overlays else None,
        line_px=np.array([r.line_px for r in rows]).reshape(k, 2, 2) if config.keep_overlays else None,
        length_px=np.array([r.length_px for r in rows], dtype=float),
        taper_deg=np.array([r.taper_deg for r in rows], dtype=float) if config.edge == "axis" else None,
        note=note,
        pivot_px=tuple(float(v) for v in jaw.pivot_px) if jaw is not None and jaw.pivot_px is not None else None,
    )


def _pointing(rows, ok, angle, jaw: JawTarget | None):
    """Per frame the direction the jaw points in (deg, CCW, screen y up; NaN where not ok):
    the measured line turned to point away from the pivot, so a line's 180 deg ambiguity
    is gone. None without a pivot, or when a line passes too near the pivot to tell."""
    if jaw is None or jaw.pivot_px is None or not np.any(ok):
        return None
    p = np.asarray(jaw.pivot_px, float)
    out = np.full(len(rows), np.nan)
    for i in np.flatnonzero(ok):
        e = np.asarray(rows[i].line_px, float)
        mid = e.mean(0)
        u = np.array([np.cos(np.radians(angle[i])), -np.sin(np.radians(angle[i]))])
        along = float((mid - p) @ u)
        if not np.all(np.isfinite(e)) or abs(along) < 10.0:
            return None
        out[i] = angle[i] if along > 0 else angle[i] + 180.0
    return out


def _theta(frame, ok, angle, rows, config: MeasureConfig, pointing=None):
    """The angle unwrapped over the sequence, relative to the zero frame; and that frame.

    With the jaw's pointing (a pivot known), frames may come in any order: when
    consecutive ok frames turn by less than 90 deg the pointing is unwrapped (more than
    a turn is kept); else each frame is taken within half a turn of the sequence's
    circular mean.
    """
    k = len(frame)
    if not np.any(ok):
        if config.zero_frame is not None and k:
            raise InputError(None, f"the zero frame {config.zero_frame} has no trustworthy edge (no frame has one)", "check the ROI and the edge choice", line=config.zero_frame, what="frame")
        return np.full(k, np.nan), None
    unwrapped = np.full(k, np.nan)
    if pointing is None:
        unwrapped[ok] = np.unwrap(angle[ok], period=180.0)
    else:
        a = pointing[ok]
        steps = np.abs((np.diff(a) + 180.0) % 360.0 - 180.0)
        if np.all(steps < 90.0):
            unwrapped[ok] = np.unwrap(a, period=360.0)
        else:
            mean = np.degrees(np.angle(np.mean(np.exp(1j * np.radians(a)))))
            unwrapped[ok] = mean + (a - mean + 180.0) % 360.0 - 180.0
    if config.zero_frame is not None:
        hit = np.flatnonzero(frame == config.zero_frame)
        if hit.size == 0:
            raise InputError(None, f"the zero frame {config.zero_frame} is not among the frames", "choose a frame number that exists", line=config.zero_frame, what="frame")
        if not ok[hit[0]]:
            raise InputError(None, f"the zero frame {config.zero_frame} has no trustworthy edge ({rows[hit[0]].reason})", "choose another zero frame", line=config.zero_frame, what="frame")
        zi = int(hit[0])
    else:
        zi = int(np.flatnonzero(ok)[0])
    return unwrapped - unwrapped[zi], int(frame[zi])


# ----------------------------------------------------------------- the jaw, over the sequence
def _acquire(frames, config: MeasureConfig, total):
    """Find the jaw over a sample of the sequence; return the frames to measure (a buffered
    one-pass iterable is chained back), the state the first frame starts from, and the
    measuring time spent."""
    t0 = time.perf_counter()
    if isinstance(frames, Sequence) or hasattr(frames, "sample"):
        n = len(frames)
        if n < 3:
            return frames, None, 0.0
        positions = np.unique(np.linspace(0, n - 1, min(n, config.acquire_frames)).round().astype(int))
        sample = list(frames.sample(positions)) if hasattr(frames, "sample") else [frames[i] for i in positions]
        rest = frames
    else:
        it = iter(frames)
        buffered = list(itertools.islice(it, 2 * config.acquire_frames))
        rest = itertools.chain(buffered, it)
        if len(buffered) < 3:
            return rest, None, 0.0
        step = max(1, len(buffered) // config.acquire_frames)
        sample = buffered[::step]
    images = [img for _, _, img in sample if not isinstance(img, UnreadableFrame)]
    if not images:
        return rest, None, time.perf_counter() - t0
    state = _jaw_state(images, config)
    return rest, state, time.perf_counter() - t0


def _jaw_state(images, config: MeasureConfig) -> TrackState:
    """The jaw found in ``images`` (the first is the sequence's first frame) and the
    tracking state that starts the measurement on it."""
    channel = choose_channel(images) if config.colour else None
    seed = TrackState(channel=channel)
    sigma, per_frame, first_segs = _lines_in(images, config, seed, config.sigma_px)
    jaw = find_jaw(per_frame, pivot_px=config.pivot_px, min_turn_deg=config.min_turn_deg)
    if config.sigma_px is None:
        # the noise's filter can break a lossy real edge (JPEG blocks, chroma at half
        # resolution) into pieces too short to count, and the pivot fit then rests on a
        # coincidence of the scene's lines: where fewer than four in five sampled frames
        # back the pivot, the next two filters at least twice as wide are tried and the best-backed jaw
        # is kept
        for wider in [s for s in SIGMA_CHOICES_PX if s >= 2.0 * sigma][:2]:
            if _backing(jaw) >= 0.8 * len(images):
                break
            trial = _lines_in(images, config, seed, wider)
            other = find_jaw(trial[1], pivot_px=config.pivot_px, min_turn_deg=config.min_turn_deg)
            if _backing(other) > _backing(jaw):
                jaw, (sigma, per_frame, first_segs) = other, trial
    if channel is not None:
        jaw = dataclasses.replace(jaw, note=f"{jaw.note}; measured in the {channel.describe()}")
    if config.sigma_px is None and jaw.first:
        sigma = _sigma_for_jaw(images, config, seed, jaw, sigma)
    # the scene behind the jaw, where the jaw turned about a known pivot (which says
    # on which side of its edge the jaw lies)
    scene = None
    if jaw.pivot_px is not None and jaw.sides and config.refine:
        shape = np.asarray(images[0]).shape[:2]
        masks = jaw.covered_frames(shape, range(len(images)))
        # a frame where the jaw was not found says nothing certain about the scene
        scene = static_scene([to_channel(im, channel)[0] for im in images] if channel is not None else images, covered=[m if m is not None else np.ones(shape, bool) for m in masks])
    if not jaw.first or not config.track:
        return TrackState(sigma_px=sigma, jaw=jaw, scene=scene, channel=channel)
    chosen = [first_segs[k] for k in jaw.first]
    if config.n_sides == 2 or config.edge in ("lower", "upper"):
        below = [s for s in chosen if screen_side(s, jaw.pivot_px) > 0] if jaw.pivot_px is not None else []
        above = [s for s in chosen if screen_side(s, jaw.pivot_px) < 0] if jaw.pivot_px is not None else []
        want = (below, above) if config.n_sides == 2 else ((below,) if config.edge == "lower" else (above,))
        if not all(want):
            return TrackState(sigma_px=sigma, jaw=jaw, scene=scene, channel=channel)  # the first frame chooses afresh
        chosen = [c[0] for c in want]
    else:
        chosen = chosen[:1]
    sides = tuple(EdgeTrack(fit=s.fit, polarity=s.polarity) for s in chosen)
    return TrackState(sides=sides, sigma_px=sigma, jaw=jaw, scene=scene, channel=channel)


def _lines_in(images, config: MeasureConfig, seed: TrackState, sigma):
    """``(sigma, lines per frame, the first frame's segments)``: the straight segments of the
    sampled frames with the derivative filter ``sigma`` (None: the first frame's noise chooses)."""
    per_frame, first_segs = [], None
    for img in images:
        crop = _crop(np.asarray(img), config, seed)
        sig, pts, segs = _filter_and_points(crop, config, TrackState(sigma_px=sigma), crop.boxes[0][0])
        sigma = sig
        # many segments: a cluttered scene's long static edges can fill the first places
        segs = straight_candidates(pts, config, sig, max_segments=24) if len(pts) >= 3 else []
        if first_segs is None:
            first_segs = segs
        # only segments long enough to pass as the jaw's edge (the clevis's arc breaks into
        # short straight pieces, all tangent to one circle about the pivot)
        per_frame.append([edge_line(s, k) for k, s in enumerate(segs) if s.length_px >= 0.5 * config.min_edge_length_px])
    return sigma, per_frame, first_segs


def _backing(jaw: JawTarget) -> int:
    """How many sampled frames back the jaw's fitted pivot (0 without one, or when the jaw is
    not found in the first frame)."""
    return len(jaw.frame_sides) if jaw.pivot_px is not None and jaw.first else 0


def _sigma_for_jaw(images, config: MeasureConfig, seed: TrackState, jaw: JawTarget, sigma: float) -> float:
    """The smallest derivative filter, from ``sigma`` (the noise's choice) up, at which the
    jaw's side comes out whole in three quarters of up to twelve sampled frames that showed
    it: JPEG blocks and chroma at half resolution are not white noise and break a real edge
    into pieces at a filter the noise level alone would allow. Frame by frame the choice
    wanders by a step or two (where the jaw crosses the servo's body or the wall, how the
    JPEG blocks fall), so a median of a few frames decided by which frames were sampled:
    the filter must hold the edge in most frames, not in a typical one."""
    shown = sorted(jaw.frame_sides)
    if not shown:
        return sigma
    picks = [shown[i] for i in np.unique(np.linspace(0, len(shown) - 1, min(12, len(shown))).round().astype(int))]
    choices = []
    for fi in picks:
        line = jaw.frame_sides[fi][0]
        image = np.asarray(images[fi])
        u = np.array([-line.normal[1], line.normal[0]])
        e = np.array([line.mid_px - 0.5 * line.length_px * u, line.mid_px + 0.5 * line.length_px * u])
        h, w = image.shape[:2]
        x0, y0 = max(0, int(e[:, 0].min()) - 12), max(0, int(e[:, 1].min()) - 12)
        x1, y1 = min(w, int(e[:, 0].max()) + 13), min(h, int(e[:, 1].max()) + 13)
        if x1 - x0 < 8 or y1 - y0 < 8:
            continue
        # only the side's neighbourhood is converted (room for the widest filter around it)
        pad = int(np.ceil(4 * SIGMA_CHOICES_PX[-1])) + 4
        ox, oy = max(0, x0 - pad), max(0, y0 - pad)
        img = to_channel(image[oy:min(h, y1 + pad), ox:min(w, x1 + pad)], seed.channel)[0]
        lengths = {}
        for s in (c for c in SIGMA_CHOICES_PX if c >= sigma):
            pts = edge_points(img, (x0 - ox, y0 - oy, x1 - x0, y1 - y0), config, s, (ox, oy))
            segs = straight_candidates(pts, config, s, max_segments=4) if len(pts) >= 3 else []
            # the side's segment, counted only when straight enough to pass (as measure_segment checks)
            along = [c.length_px for c in segs if abs(wrap_line_deg(c.fit.angle_deg - line.angle_deg)) < 5.0
                     and abs(abs(float(line.normal @ c.mean_xy_px)) - abs(line.offset_px)) < 6.0
                     and c.fit.rms_px <= max(config.max_residual_px, 0.5 * float(np.median(pts.width_px[c.index])))]
            lengths[s] = max(along, default=0.0)
        best = max(lengths.values(), default=0.0)
        if best > 0:
            choices.append(min(s for s, n in lengths.items() if n >= 0.85 * best))
    return float(np.quantile(choices, 0.75, method="higher")) if choices else sigma

"""Which straight edge is the jaw: over a sequence, the one that turns.

A camera on an instrument sees the jaw's straight sides and, often, longer and
stronger straight edges that never move: a table edge, the instrument's body,
a fixture. On one frame nothing tells them apart. Over a sequence the jaw's
sides turn about the pivot and the scene's edges stay put, so
:func:`find_jaw` looks at the straight segments of a sample of frames and

1. calls a segment *static* when nearly the same line (same polarity,
   orientation within ``static_deg``, position within ``static_px``) stands in
   most of the sampled frames (``static_share``);
2. fits the pivot to the remaining, moving segments: a rigid jaw's straight
   side keeps its distance to the pivot, so its lines over the frames are
   tangents of one circle about it (RANSAC over triples of frames);
3. takes as the jaw the side those tangents belong to (and, for the axis, the
   side of opposite polarity that shares the pivot).

Without enough turning for a pivot fit, the most salient moving segment is
taken; without any moving segment, the most salient segment (and the note
says so). A pivot given by the user (``pivot_px``) replaces step 2.

Examples
--------
>>> lines = [[EdgeLine(0, 10.0 * k, np.array([0.0, 1.0]), 5.0, 300.0, 0.3, np.zeros(2))] for k in range(3)]
>>> find_jaw(lines).note
'no edge turned in the 3 sampled frames; took the most salient straight edge'
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .linefit import wrap_line_deg

__all__ = ["EdgeLine", "JawTarget", "find_jaw", "edge_line"]


@dataclass(frozen=True)
class EdgeLine:
    """One straight segment of one sampled frame, as a line ``normal · x = offset_px``.

    ``normal`` is the unit gradient direction (dark → bright, image axes),
    ``angle_deg`` the line's orientation (CCW-positive, screen y up), ``index``
    the segment's position in its frame's list.
    """

    index: int
    angle_deg: float
    normal: np.ndarray
    offset_px: float
    length_px: float
    contrast: float
    mid_px: np.ndarray
    sigma_deg: float = 0.0
    sigma_offset_px: float = 0.0

    @property
    def salience(self) -> float:
        """Length × contrast: the jaw is usually the long, strong edge."""
        return self.length_px * (self.contrast if math.isfinite(self.contrast) else 1.0)

    def distance_to(self, point_px) -> float:
        """Signed distance of ``point_px`` from the line (along ``normal``)."""
        return float(self.normal @ np.asarray(point_px, float) - self.offset_px)


def edge_line(segment, index: int = 0) -> EdgeLine:
    """The :class:`EdgeLine` of a :class:`~jawgauge.vision.segments.Segment`."""
    n = np.asarray(segment.polarity, float)
    # the fitted line's own normal, turned to the polarity's side
    nl = segment.fit.normal if float(segment.fit.normal @ n) >= 0 else -segment.fit.normal
    return EdgeLine(index, float(segment.fit.angle_deg), nl, float(nl @ segment.fit.point_px), float(segment.length_px),
                    float(segment.contrast), np.asarray(segment.mean_xy_px, float),
                    float(segment.fit.sigma_deg), float(segment.fit.sigma_offset_px))


@dataclass(frozen=True)
class JawTarget:
    """What a sequence says about the jaw.

    Attributes
    ----------
    pivot_px : (2,) or None
        The hinge in the image (fitted, or the user's hint).
    sides : tuple of (normal, distance_px)
        Per jaw side found: its polarity normal in the first sampled frame and
        its signed distance ``normal · pivot - offset`` from the pivot (kept
        by a rigid jaw whatever its angle). Empty without a pivot.
    static : tuple of EdgeLine
        The scene's static lines (to be kept out of the jaw's edge).
    first : tuple of int
        Index of the jaw side(s) among the first sampled frame's segments
        (the first side is the most salient); empty when none was found there.
    turned_deg : float
        How far the jaw turned over the sampled frames.
    note : str
        In words, which edge was taken and why.
    """

    pivot_px: np.ndarray | None
    sides: tuple = ()
    static: tuple = ()
    first: tuple = ()
    turned_deg: float = 0.0
    note: str = ""
    pivot_tol_px: float = 4.0
    extra: dict = field(default_factory=dict, repr=False, compare=False)

    def keeps_distance(self, line: EdgeLine) -> bool:
        """Whether ``line`` keeps one of the jaw sides' distances from the pivot."""
        if self.pivot_px is None or not self.sides:
            return True
        d = line.distance_to(self.pivot_px)
        return any(abs(d - dist) <= self.pivot_tol_px + 0.03 * abs(dist) for _, dist in self.sides)

    def is_static(self, line: EdgeLine, *, angle_deg: float = 0.5, offset_px: float = 2.0) -> bool:
        """Whether ``line`` is one of the scene's static lines."""
        return any(_same_line(line, s, angle_deg, offset_px) for s in self.static)


def _same_line(a: EdgeLine, b: EdgeLine, angle_deg: float, offset_px: float) -> bool:
    """Whether two lines are one, to ``angle_deg`` and ``offset_px`` or five of their
    combined 1-σ, whichever is larger."""
    tol_deg = max(angle_deg, 5.0 * math.hypot(a.sigma_deg, b.sigma_deg))
    if float(a.normal @ b.normal) < math.cos(math.radians(tol_deg)):
        return False
    return abs(a.offset_px - b.offset_px) <= max(offset_px, 5.0 * math.hypot(a.sigma_offset_px, b.sigma_offset_px))


def find_jaw(
    lines_per_frame,
    *,
    pivot_px=None,
    static_share: float = 0.8,
    static_deg: float = 0.1,
    static_px: float = 0.5,
    min_turn_deg: float = 1.0,
    tol_px: float = 2.0,
    seed: int = 0,
) -> JawTarget:
    """The jaw among the straight segments of sampled frames (see the module notes).

    Parameters
    ----------
    lines_per_frame : sequence of sequences of EdgeLine
        The segments of each sampled frame, the first frame first.
    pivot_px : (x, y), optional
        The jaw's hinge in the image, if the user knows it.
    static_share, static_deg, static_px : float
        A line standing in this share of the other sampled frames, to within
        ``static_deg`` and ``static_px`` (or five of the two fits' combined
        1-σ, if larger), is static: a scene edge stands still to within its
        noise, a jaw turning even slowly does not.
    min_turn_deg : float
        Less turning than this over the sample is no turning at all.
    tol_px : float
        How far a tangent may miss the pivot's circle in the RANSAC.
    seed : int
        For the RANSAC's draws.

    Returns
    -------
    JawTarget
    """
    frames = [list(f) for f in lines_per_frame]
    n_f = len(frames)
    static_mask = [[_stands_elsewhere(line, i, frames, static_share, static_deg, static_px) for line in f] for i, f in enumerate(frames)]
    static = _static_lines(frames, static_mask)
    moving = [[line for line, st in zip(f, m) if not st] for f, m in zip(frames, static_mask)]
    n_moving = sum(bool(m) for m in moving)
    if n_f == 0 or not frames[0]:
        return JawTarget(None, static=static, note="no straight edge in the first frame")
    if n_moving == 0:
        best = max(range(len(frames[0])), key=lambda k: frames[0][k].salience)
        return JawTarget(None, static=(), first=(best,), note=f"no edge turned in the {n_f} sampled frames; took the most salient straight edge")
    pivot = np.asarray(pivot_px, float) if pivot_px is not None else None
    found = _pivot_and_distance(moving, pivot, tol_px, min_turn_deg, seed, min_frames=max(3, int(np.ceil(0.4 * n_f))))
    if found is None:
        cand = moving[0] or [line for line in frames[0] if not _is_static_in(line, static, static_deg, static_px)] or frames[0]
        best = max(cand, key=lambda line: line.salience)
        turned = _spread_deg([max(m, key=lambda line: line.salience).angle_deg for m in moving if m])
        return JawTarget(None, static=static, first=(best.index,), turned_deg=turned,
                         note=f"took the most salient of the edges that moved ({turned:.1f} deg over the sample; too little turning for a pivot fit)")
    pivot, dist, turned, inliers = found
    first = _first_sides(frames[0], static, pivot, dist, tol_px, static_deg, static_px)
    if not first:
        note = f"the jaw turned {turned:.1f} deg about ({pivot[0]:.1f}, {pivot[1]:.1f}) px but is not found in the first frame"
        return JawTarget(pivot, sides=((None, dist),), static=static, turned_deg=turned, note=note, pivot_tol_px=tol_px)
    sides = tuple((frames[0][k].normal, frames[0][k].distance_to(pivot)) for k in first)
    how = "given" if pivot_px is not None else "fitted"
    note = (f"the edge that turned ({turned:.1f} deg over {inliers} of {n_f} sampled frames) about the {how} pivot "
            f"({pivot[0]:.1f}, {pivot[1]:.1f}) px; {len(static)} static edge(s) ignored")
    return JawTarget(pivot, sides=sides, static=static, first=first, turned_deg=turned, note=note, pivot_tol_px=max(tol_px, 3.0))


def _stands_elsewhere(line, i, frames, share, angle_deg, offset_px) -> bool:
    others = len(frames) - 1
    if others < 2:
        return False
    hits = sum(any(_same_line(line, o, angle_deg, offset_px) for o in f) for k, f in enumerate(frames) if k != i)
    return hits >= share * others


def _static_lines(frames, mask) -> tuple:
    out = []
    for f, m in zip(frames, mask):
        for line, st in zip(f, m):
            if st and not any(_same_line(line, s, 0.5, 2.0) for s in out):
                out.append(line)
    return tuple(out)


def _is_static_in(line, static, angle_deg, offset_px) -> bool:
    return any(_same_line(line, s, angle_deg, offset_px) for s in static)


def _spread_deg(angles) -> float:
    if len(angles) < 2:
        return 0.0
    a = np.unwrap(np.radians(np.asarray(angles, float)) * 2.0) / 2.0
    return float(np.degrees(a.max() - a.min()))


def _pivot_and_distance(moving, pivot, tol_px, min_turn_deg, seed, min_frames=3):
    """``(pivot, distance, turned_deg, n_frames)`` of the jaw side with the most support, or None.

    Every line ``n · x = c`` of a rigid side satisfies ``n · pivot - c = distance``:
    linear in ``(pivot, distance)``, so three lines from different frames fix them.
    """
    lines = [(fi, line) for fi, m in enumerate(moving) for line in m]
    if len(lines) < 3:
        return None
    N = np.array([line.normal for _, line in lines])
    C = np.array([line.offset_px for _, line in lines])
    fr = np.array([fi for fi, _ in lines])
    sal = np.array([line.salience for _, line in lines])
    ang = np.array([line.angle_deg for _, line in lines])
    rng = np.random.default_rng(seed)
    best = None
    trials = 1 if pivot is not None else 400
    for _ in range(trials):
        if pivot is not None:
            p = pivot
            dists = N @ p - C
            # the distance with the most frames behind it
            cand = [float(d) for d in dists]
        else:
            pick = rng.choice(len(lines), 3, replace=False)
            if len(set(fr[pick].tolist())) < 3:
                continue
            A = np.column_stack([N[pick], -np.ones(3)])
            if abs(np.linalg.det(A)) < 1e-3:
                continue
            sol = np.linalg.solve(A, C[pick])
            p, cand = sol[:2], [float(sol[2])]
        for dist in cand:
            res = np.abs(N @ p - C - dist)
            inl = res <= tol_px + 0.01 * abs(dist)
            frames_in = set(fr[inl].tolist())
            if len(frames_in) < min_frames:
                continue
            turned = _spread_deg(ang[inl])
            if turned < max(min_turn_deg, 0.5):
                continue
            score = len(frames_in) + 1e-6 * float(sal[inl].sum())
            if best is None or score > best[0]:
                best = (score, p, dist, inl)
    if best is None:
        return None
    _, p, dist, inl = best
    if pivot is None:  # least squares over the inliers
        A = np.column_stack([N[inl], -np.ones(int(inl.sum()))])
        sol, *_ = np.linalg.lstsq(A, C[inl], rcond=None)
        p, dist = sol[:2], float(sol[2])
    turned = _spread_deg(ang[inl])
    return np.asarray(p, float), float(dist), turned, len(set(fr[inl].tolist()))


def _first_sides(first, static, pivot, dist, tol_px, static_deg, static_px) -> tuple:
    """The jaw side at ``dist`` from the pivot in the first frame (most salient first), and the
    side of opposite polarity that keeps its own distance on the other side of the pivot."""
    ok = [k for k, line in enumerate(first)
          if not _is_static_in(line, static, static_deg, static_px) and abs(line.distance_to(pivot) - dist) <= 2 * tol_px + 0.02 * abs(dist)]
    if not ok:
        return ()
    main = max(ok, key=lambda k: first[k].salience)
    m = first[main]
    # the other side: opposite polarity, within 30 deg, the pivot on its dark side as on the main one's
    other = [k for k, line in enumerate(first)
             if k != main and float(line.normal @ m.normal) < 0 and abs(wrap_line_deg(line.angle_deg - m.angle_deg)) <= 30.0
             and not _is_static_in(line, static, static_deg, static_px)
             and np.sign(line.distance_to(pivot)) == np.sign(m.distance_to(pivot))]
    if not other:
        return (main,)
    return (main, max(other, key=lambda k: first[k].salience))

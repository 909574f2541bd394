"""Which straight edge is the jaw: over a sequence, the one that turns.

A camera on an instrument sees the jaw's straight sides and, often, longer and
stronger straight edges that never move: a table edge, the instrument's body,
a fixture. On one frame nothing tells them apart. Over a sequence the jaw's
sides turn about the pivot and the scene's edges stay put, so
:func:`find_jaw` looks at the straight segments of a sample of frames and

1. links each segment to the same line (same polarity, orientation within
   ``static_deg``, position within ``static_px``) in the next sampled frames,
   and calls the segments of a chain *static* when the chain spans at least
   ``static_share`` of the frames and turns by less than ``min_turn_deg``;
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
'unsure: no edge turned in the 3 sampled frames; took the most salient straight edge'
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .linefit import wrap_line_deg

__all__ = ["EdgeLine", "JawTarget", "find_jaw", "edge_line", "side_shape"]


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
    frame_sides: dict = field(default_factory=dict, repr=False, compare=False)
    shapes: tuple = ()  # per side: its (hand, along_px, length_px) about the pivot (:func:`side_shape`)

    def covered(self, shape, frame: int, *, margin_px: float = 10.0) -> np.ndarray | None:
        """Where the jaw lay in sampled frame ``frame`` (its sides, the clevis about the pivot),
        as a mask of ``shape``, grown by ``margin_px``; None when that frame did not show it."""
        return self.covered_frames(shape, [frame], margin_px=margin_px)[0]

    def covered_frames(self, shape, frames, *, margin_px: float = 10.0) -> list:
        """:meth:`covered` for each of ``frames``, the pixel grid built once."""
        pts = None
        masks = []
        for frame in frames:
            lines = self.frame_sides.get(frame)
            if not lines or self.pivot_px is None:
                masks.append(None)
                continue
            if pts is None:
                h, w = shape
                yy, xx = np.mgrid[0:h, 0:w]
                pts = np.stack([xx.ravel(), yy.ravel()], axis=1).astype(np.float64)
            masks.append(self._covered_by(lines, pts, shape, margin_px))
        return masks

    def _covered_by(self, lines, pts, shape, margin_px) -> np.ndarray:
        h, w = shape
        p = self.pivot_px
        main = lines[0]
        d_main = main.distance_to(p)
        inside = np.sign(d_main)
        # across: from the main side's line to the other side's (or as far beyond the pivot)
        width = abs(d_main) + (abs(lines[1].distance_to(p)) if len(lines) > 1 else abs(d_main))
        across = inside * (pts @ main.normal - main.offset_px)
        u = np.array([-main.normal[1], main.normal[0]])
        along = (pts - p) @ u
        mid_along = float((main.mid_px - p) @ u)
        lo, hi = sorted((0.0, mid_along + np.sign(mid_along) * 0.5 * main.length_px))
        # along: from behind the pivot to past the tip (the side's segment ends short of the round tip)
        band = (across > -margin_px) & (across < width + margin_px) & (along > lo - margin_px - width) & (along < hi + margin_px + width)
        clevis = np.hypot(pts[:, 0] - p[0], pts[:, 1] - p[1]) < 1.2 * width + margin_px
        return (band | clevis).reshape(h, w)

    def keeps_distance(self, line: EdgeLine, side: int | None = None) -> bool:
        """Whether ``line`` keeps the distance from the pivot of jaw side ``side`` (any side when None)."""
        if self.pivot_px is None or not self.sides:
            return True
        d = line.distance_to(self.pivot_px)
        sides = self.sides if side is None or side >= len(self.sides) else self.sides[side:side + 1]
        return any(abs(d - dist) <= self.pivot_tol_px + 0.03 * abs(dist) for _, dist in sides)

    def fits_side(self, line: EdgeLine, side: int = 0) -> bool:
        """Whether ``line`` can be jaw side ``side`` in any frame: it keeps that side's distance
        from the pivot (either polarity: the jaw's contrast can flip along its edge), lies on
        the same hand of the jaw (the two sides of a symmetric jaw keep the same distance)
        and along the same stretch from the pivot (a line elsewhere on the same circle is not
        the jaw). True without a pivot (nothing to check against)."""
        if self.pivot_px is None or not self.sides or side >= len(self.sides):
            return True
        dist = self.sides[side][1]
        d = line.distance_to(self.pivot_px)
        # loose in distance (a real jaw seen at an angle, a horn that wobbles, a pivot fitted
        # to a pixel or two: its side's distance wanders by a third), tight in what the
        # distance alone cannot tell: the hand and the stretch
        if abs(abs(d) - abs(dist)) > self.pivot_tol_px + 0.3 * abs(dist):
            return False
        if side >= len(self.shapes):
            return True
        hand, along, length = self.shapes[side]
        hand_now, along_now = side_shape(line, self.pivot_px)[:2]
        if hand != 0 and hand_now != 0 and abs(dist) > 2.0 * self.pivot_tol_px and hand_now != hand:
            return False
        # the segment may be cut short (occlusion, a flip of contrast): its stretch overlaps the side's
        half = 0.5 * line.length_px
        return along_now + half > along - 0.5 * length - self.pivot_tol_px and along_now - half < along + 0.5 * length + self.pivot_tol_px

    def continues(self, previous, line: EdgeLine, side: int = 0) -> bool:
        """Whether ``line`` can be jaw side ``side`` one frame after ``previous`` (the side's
        :class:`~jawgauge.vision.linefit.LineFit` in that frame). A rigid side keeps its
        distance from the pivot; what :meth:`fits_side` allows over the sequence (a third,
        for a jaw seen at an angle or a wobbling horn) comes with the jaw's turn, so between
        two frames only that share of it that the turn since ``previous`` brings (all of it
        from a quarter turn on), plus the pivot's tolerance. True without a pivot."""
        if self.pivot_px is None or not self.sides or side >= len(self.sides) or previous is None:
            return True
        pivot = np.asarray(self.pivot_px, float)
        before = abs(float(previous.distance_px(pivot[None])[0]))
        turn = abs(wrap_line_deg(line.angle_deg - previous.angle_deg))
        allowed = self.pivot_tol_px + 0.3 * abs(self.sides[side][1]) * min(1.0, turn / 90.0)
        return abs(abs(line.distance_to(pivot)) - before) <= allowed

    def is_static(self, line: EdgeLine, *, angle_deg: float = 0.5, offset_px: float = 2.0) -> bool:
        """Whether ``line`` is one of the scene's static lines."""
        return any(_same_line(line, s, angle_deg, offset_px) for s in self.static)


def side_shape(line: EdgeLine, pivot_px) -> tuple[int, float, float]:
    """``(hand, along_px, length_px)`` of a line about the pivot, the same whatever the jaw's
    angle: ``along_px`` how far its middle lies along it from the pivot's foot; ``hand``
    (+1/-1, 0 through the pivot) on which side of the line, looking from the foot toward
    its middle, the pivot lies (the jaw's left or right side)."""
    p = np.asarray(pivot_px, float)
    n = line.normal
    foot = p - line.distance_to(p) * n
    u = np.array([-n[1], n[0]])
    a = float((line.mid_px - foot) @ u)
    t = u if a >= 0 else -u
    cross = float(t[0] * (p - foot)[1] - t[1] * (p - foot)[0])
    # a line that runs past the pivot's foot (a bar about a central pivot) has no hand
    straddles = abs(a) < 0.25 * line.length_px
    return (int(np.sign(cross)) if abs(cross) > 1e-6 and not straddles else 0), abs(a), float(line.length_px)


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
    static_share: float = 0.5,
    static_deg: float = 0.5,
    static_px: float = 2.0,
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
        Segments of consecutive sampled frames that agree to within
        ``static_deg`` and ``static_px`` (or five of the two fits' combined
        1-σ, if larger) are one line; a line seen in this share of the frames
        that turns less than ``min_turn_deg`` over them is static. The link
        tolerance is loose because a scene edge the jaw passes in front of is
        cut short and bent a little; a jaw that turns less than
        ``min_turn_deg`` over the whole sample is taken for still.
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
    if n_f == 0 or not frames[0]:
        return JawTarget(None, note="no straight edge in the first frame")
    static_mask = _static_by_chains(frames, static_share, static_deg, static_px, min_turn_deg)
    counted = _static_by_count(frames, static_share, static_deg, static_px, min_turn_deg)
    static_mask = [[a or b for a, b in zip(m, c)] for m, c in zip(static_mask, counted)]
    static = _static_lines(frames, static_mask)
    moving = [[line for line, st in zip(f, m) if not st] for f, m in zip(frames, static_mask)]
    pivot = np.asarray(pivot_px, float) if pivot_px is not None else None
    found = None
    if any(moving):
        found = _pivot_and_distance(moving, pivot, tol_px, min_turn_deg, seed, min_frames=max(3, int(np.ceil(0.4 * n_f))))
    if found is None:
        return _without_pivot(frames, moving, static, n_f, min_turn_deg)
    pivot, dist, turned, inliers, main_lines = found
    # a real jaw's tangents miss the pivot's circle by more than a rendered one's (the horn
    # wobbles, the camera looks at an angle, JPEG): the tracking tolerance follows what
    # the sample showed, four robust σ of the inliers' misses
    miss = np.array([line.distance_to(pivot) - dist for _, line in main_lines])
    spread_px = 1.4826 * float(np.median(np.abs(miss - np.median(miss)))) if miss.size >= 3 else 0.0
    keep_tol = max(tol_px, 3.0, 4.0 * spread_px)
    dist2 = _partner_distance(moving, main_lines, pivot, dist, tol_px, min_frames=max(3, int(np.ceil(0.4 * n_f))))
    first = _first_sides(frames[0], static, pivot, dist, dist2, tol_px, static_deg, static_px)
    if not first:
        note = f"the jaw turned {turned:.1f} deg about ({pivot[0]:.1f}, {pivot[1]:.1f}) px but is not found in the first frame"
        return JawTarget(pivot, sides=((None, dist),), static=static, turned_deg=turned, note=note, pivot_tol_px=tol_px)
    sides = tuple((frames[0][k].normal, frames[0][k].distance_to(pivot)) for k in first)
    how = "given" if pivot_px is not None else "fitted"
    note = (f"the edge that turned ({turned:.1f} deg over {inliers} of {n_f} sampled frames) about the {how} pivot "
            f"({pivot[0]:.1f}, {pivot[1]:.1f}) px; {len(static)} static edge(s) ignored")
    if inliers < 0.6 * n_f:
        # few sampled frames agree: the pivot (and so the edge) may be a coincidence of lines
        note += f"; unsure: only {inliers} of {n_f} sampled frames agree on this pivot"
    frame_sides = {}
    for fi, m in main_lines:
        partner = [line for line in moving[fi] if dist2 is not None and _is_partner(line, m, pivot) and abs(line.distance_to(pivot) - dist2) <= 2 * tol_px]
        frame_sides[fi] = (m, *partner[:1])
    # each side's shape about the pivot: over the frames that showed it (the first frame's
    # segment may be cut short by an edge it lies along)
    shapes = []
    for k, line0 in zip(range(len(first)), (frames[0][i] for i in first)):
        seen = [fs[k] for fs in frame_sides.values() if len(fs) > k] or [line0]
        hands = [side_shape(line, pivot)[0] for line in seen]
        hand = side_shape(line0, pivot)[0] if all(hands) else 0
        alongs = np.array([side_shape(line, pivot)[1] for line in seen])
        lengths = np.array([line.length_px for line in seen])
        shapes.append((hand, float(np.median(alongs)), float(np.max(lengths))))
    return JawTarget(pivot, sides=sides, static=static, first=first, turned_deg=turned, note=note, pivot_tol_px=keep_tol,
                     frame_sides=frame_sides, shapes=tuple(shapes))


def _without_pivot(frames, moving, static, n_f, min_turn_deg) -> JawTarget:
    """No pivot fits: the most salient edge of the first frame that moved, if the moving
    edges turned at all; else the most salient edge, static or not (nothing is known)."""
    first_moving = moving[0]
    turned = _spread_deg([max(m, key=lambda line: line.salience).normal for m in moving if m])
    if first_moving and turned >= min_turn_deg:
        best = max(first_moving, key=lambda line: line.salience)
        # a jaw that rests for much of the sample leaves "static" copies of itself: not scene edges
        static = tuple(st for st in static if not _same_line(st, best, 2.0, 10.0))
        return JawTarget(None, static=static, first=(best.index,), turned_deg=turned,
                         note=f"unsure: took the most salient edge of those that moved (too little turning about one point for a pivot fit); {len(static)} static edge(s) ignored")
    best = max(frames[0], key=lambda line: line.salience)
    return JawTarget(None, first=(best.index,), note=f"unsure: no edge turned in the {n_f} sampled frames; took the most salient straight edge")


def _static_by_chains(frames, share, angle_deg, offset_px, min_turn_deg):
    """Per frame and line, whether it is static: chains of the same line in consecutive
    sampled frames (a frame may be skipped: the jaw can hide a scene edge) that span
    ``share`` of the frames and turn less than ``min_turn_deg``."""
    ids = [(i, k) for i, f in enumerate(frames) for k in range(len(f))]
    parent = {key: key for key in ids}

    def root(key):
        while parent[key] != key:
            parent[key] = parent[parent[key]]
            key = parent[key]
        return key

    for i, f in enumerate(frames):
        for j in (i + 1, i + 2):
            if j >= len(frames):
                continue
            for k, line in enumerate(f):
                for m, other in enumerate(frames[j]):
                    if _same_line(line, other, angle_deg, offset_px):  # collinear pieces of one edge: all one line
                        parent[root((i, k))] = root((j, m))
    chains: dict = {}
    for key in ids:
        chains.setdefault(root(key), []).append(key)
    mask = [[False] * len(f) for f in frames]
    for members in chains.values():
        seen = {i for i, _ in members}
        if len(seen) < max(2, share * len(frames)):
            continue
        normals = [frames[i][k].normal for i, k in sorted(members)]
        if _spread_deg(normals) < min_turn_deg:
            for i, k in members:
                mask[i][k] = True
            continue
        # links are transitive: one piece of the jaw lying along a scene edge in one frame,
        # or a short noisy piece within its wide 5-sigma tolerance, joins the chain and makes
        # the whole edge "turn". The edge is still static where most frames see it in one
        # place: the chain's core, the members on its median line
        core = _chain_core([frames[i][k] for i, k in members], angle_deg, offset_px)
        kept = [key for key, c in zip(members, core) if c]
        if len({i for i, _ in kept}) >= max(2, share * len(frames)) and \
                _spread_deg([frames[i][k].normal for i, k in sorted(kept)]) < min_turn_deg:
            for i, k in kept:
                mask[i][k] = True
    return mask


def _static_by_count(frames, share, angle_deg, offset_px, min_turn_deg):
    """Per frame and line, whether the same line (as :func:`_same_line`) is seen in ``share``
    of the sampled frames: a scene edge, wherever the frames come from in the sequence. The
    chains of :func:`_static_by_chains` link consecutive sampled frames only, so a scene edge
    that the jaw hides, or that drops out of the strongest segments, in two frames running
    breaks into short chains, none spanning enough frames (the sampled frames of a reordered
    folder jump about)."""
    lines = [(fi, line) for fi, f in enumerate(frames) for line in f]
    mask = [[False] * len(f) for f in frames]
    if not lines:
        return mask
    N = np.array([line.normal for _, line in lines])
    C = np.array([line.offset_px for _, line in lines])
    sa = np.array([line.sigma_deg for _, line in lines])
    sc = np.array([line.sigma_offset_px for _, line in lines])
    fr = np.array([fi for fi, _ in lines])
    tol_deg = np.maximum(angle_deg, 5.0 * np.hypot(sa[:, None], sa[None, :]))
    tol_c = np.maximum(offset_px, 5.0 * np.hypot(sc[:, None], sc[None, :]))
    same = (N @ N.T >= np.cos(np.radians(tol_deg))) & (np.abs(C[:, None] - C[None, :]) <= tol_c)
    seen = np.zeros((len(lines), len(frames)), bool)
    for fi in range(len(frames)):
        seen[:, fi] = same[:, fr == fi].any(axis=1)
    # a line known no better than the turn that makes it move cannot be called still (a
    # short noisy piece: its wide 5-sigma tolerance would take the jaw's edge for a scene edge)
    static = (seen.sum(axis=1) >= max(2, share * len(frames))) & (sa <= min_turn_deg)
    k = 0
    for fi, f in enumerate(frames):
        for j in range(len(f)):
            mask[fi][j] = bool(static[k])
            k += 1
    return mask


def _chain_core(lines, angle_deg, offset_px) -> np.ndarray:
    """Which of a chain's lines lie on its median line (same polarity as most of them, within
    ``angle_deg`` and ``offset_px``, or five of the line's own 1-sigma)."""
    n = np.array([line.normal for line in lines])
    ref = np.median(n, axis=0)
    ref /= max(float(np.linalg.norm(ref)), 1e-12)
    same = n @ ref > 0
    ang = np.degrees(np.arctan2(n[:, 1], n[:, 0]))
    a0 = float(np.median(ang[same]))
    c0 = float(np.median(np.array([line.offset_px for line in lines])[same]))
    d_ang = np.abs((ang - a0 + 180.0) % 360.0 - 180.0)
    d_off = np.abs(np.array([line.offset_px for line in lines]) - c0)
    tol_a = np.maximum(angle_deg, 5.0 * np.array([line.sigma_deg for line in lines]))
    tol_c = np.maximum(offset_px, 5.0 * np.array([line.sigma_offset_px for line in lines]))
    return same & (d_ang <= tol_a) & (d_off <= tol_c)


def _static_lines(frames, mask) -> tuple:
    out = []
    for f, m in zip(frames, mask):
        for line, st in zip(f, m):
            if st and not any(_same_line(line, s, 0.5, 2.0) for s in out):
                out.append(line)
    return tuple(out)


def _is_static_in(line, static, angle_deg, offset_px) -> bool:
    return any(_same_line(line, s, angle_deg, offset_px) for s in static)


def _spread_deg(normals, robust: bool = False) -> float:
    """How far the lines of a sequence of unit normals turned (their orientation, unwrapped
    in the order given: either side of the jaw, whichever polarity); ``robust``: between
    the 10 % and 90 % quantiles (at least one
    line off each end), so one stray line does not make a still edge turn."""
    if len(normals) < 2:
        return 0.0
    n = np.asarray(normals, float)
    a = np.degrees(np.unwrap(2.0 * np.arctan2(n[:, 1], n[:, 0])) / 2.0)
    if robust and a.size >= 5:
        k = max(1, int(round(0.1 * a.size)))
        a = np.sort(a)[k:-k]
    return float(a.max() - a.min())


def _distinct_directions(normals, gap_deg: float = 0.3) -> int:
    """How many different directions a set of unit normals holds: clusters of sorted
    directions split where neighbours differ by more than ``gap_deg`` (a line that barely
    moves stays one cluster, however many frames repeat it)."""
    a = np.sort(np.degrees(np.arctan2(np.asarray(normals)[:, 1], np.asarray(normals)[:, 0])))
    gaps = np.diff(np.concatenate([a, [a[0] + 360.0]]))
    return max(1, int(np.count_nonzero(gaps > gap_deg)))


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
    M = np.array([line.mid_px for _, line in lines])
    L = np.array([line.length_px for _, line in lines])
    rng = np.random.default_rng(seed)
    hypotheses = []
    trials = 1 if pivot is not None else 1500
    # every other draw weighted by length: the jaw's sides are long, a real scene's clutter
    # (arc pieces, a cable) is many short lines that would make a draw of three sides rare;
    # the plain draws keep a jaw whose sides are not the longest lines in reach
    draw_p = L / L.sum()
    # a pivot far outside the scene the lines span is a coincidence of near-parallel lines
    lo, hi = M.min(0), M.max(0)
    span = float(np.max(hi - lo))
    reach = lo - 2.0 * span - 50.0, hi + 2.0 * span + 50.0
    for trial in range(trials):
        if pivot is not None:
            p = pivot
            dists = N @ p - C
            # the distance with the most frames behind it
            cand = [float(d) for d in dists]
        else:
            pick = rng.choice(len(lines), 3, replace=False, p=draw_p if trial % 2 else None)
            if len(set(fr[pick].tolist())) < 3:
                continue
            A = np.column_stack([N[pick], -np.ones(3)])
            if abs(np.linalg.det(A)) < 1e-3:
                continue
            sol = np.linalg.solve(A, C[pick])
            p, cand = sol[:2], [float(sol[2])]
            if np.any(p < reach[0]) or np.any(p > reach[1]):
                continue
        for dist in cand:
            res = np.abs(N @ p - C - dist)
            inl = _one_per_frame(res <= tol_px, -L, fr)
            # one rigid side: its stretch along the line, seen from the pivot, stays put
            inl[inl] &= _same_stretch(N[inl], M[inl], L[inl], p)
            n_frames = int(inl.sum())
            if n_frames < min_frames:
                continue
            # a jaw's side turns smoothly through many directions; the edges of a box
            # around the pivot (a servo body, say) also keep their distance, in few directions
            if _distinct_directions(N[inl]) < max(3, n_frames // 2):
                continue
            spread = _spread_deg(N[inl], robust=True)
            if spread < max(min_turn_deg, 0.5):
                continue
            # MSAC: every inlier counts by how well it fits, so the true pivot, on whose
            # circle the tangents lie to a fraction of a pixel, beats a loose coincidence,
            # and by its length: the clevis's arc also yields short tangents of one circle
            score = float(np.sum((1.0 - (res[inl] / tol_px) ** 2) * L[inl]))
            hypotheses.append((score, spread, p, dist, inl))
    if not hypotheses:
        return None
    # and by how far they turn: long scene edges that JPEG noise makes wobble by a few
    # degrees are tangents of some circle too, while the jaw sweeps. A hypothesis turning
    # much less than the strong ones loses weight (none does when all turn alike)
    top = max(h[0] for h in hypotheses)
    sweep = max(h[1] for h in hypotheses if h[0] >= 0.3 * top)
    ref = min(20.0, 0.5 * sweep)
    _, _, p, dist, inl = max(hypotheses, key=lambda h: h[0] * min(1.0, h[1] / ref))
    if pivot is None:  # least squares over the inliers
        A = np.column_stack([N[inl], -np.ones(int(inl.sum()))])
        sol, *_ = np.linalg.lstsq(A, C[inl], rcond=None)
        p, dist = sol[:2], float(sol[2])
    chosen = [lines[i] for i in np.flatnonzero(inl)]
    return np.asarray(p, float), float(dist), _spread_deg(N[inl]), int(inl.sum()), chosen


def _same_stretch(normals, mids, lengths, pivot) -> np.ndarray:
    """Which segments lie along the jaw's sides turning about ``pivot``: the distance of each
    segment's middle along its line from the pivot's foot (invariant under a rotation about
    the pivot), within a quarter of the typical length of the median (a segment may be cut
    short by occlusion)."""
    u = np.stack([-normals[:, 1], normals[:, 0]], axis=1)
    # unsigned: a symmetric jaw's two sides are tangents of one circle, their directions opposite
    along = np.abs(np.einsum("ij,ij->i", mids - pivot, u))
    return np.abs(along - np.median(along)) <= 0.25 * np.median(lengths) + 5.0


def _one_per_frame(close, rank, fr) -> np.ndarray:
    """``close`` keeping, in each frame, only the line of lowest ``rank`` (the longest, for
    ``rank = -length``: where the jaw's two sides keep the same distance from the pivot, or a
    side is broken into pieces, the longest piece is the one side to follow)."""
    keep = np.zeros(close.size, bool)
    idx = np.flatnonzero(close)
    order = idx[np.lexsort((rank[idx], fr[idx]))]
    _, first = np.unique(fr[order], return_index=True)
    keep[order[first]] = True
    return keep


def _is_partner(line: EdgeLine, main: EdgeLine, pivot) -> bool:
    """The jaw's other side: opposite polarity, within 30 deg, the pivot on the same (the
    jaw's) side of both."""
    return (float(line.normal @ main.normal) < 0 and abs(wrap_line_deg(line.angle_deg - main.angle_deg)) <= 30.0
            and np.sign(line.distance_to(pivot)) == np.sign(main.distance_to(pivot)))


def _partner_distance(moving, main_lines, pivot, dist, tol_px, min_frames):
    """The distance from the pivot that the jaw's other side keeps over the frames, or None.

    In each frame where the main side was found, the partner candidates are the moving
    lines of opposite polarity beside it; the distance most of those frames share (to
    ``tol_px``) is the other side's.
    """
    per_frame = []
    for fi, m in main_lines:
        ds = [line.distance_to(pivot) for line in moving[fi] if _is_partner(line, m, pivot)]
        if ds:
            per_frame.append(np.array(ds))
    if len(per_frame) < min_frames:
        return None
    best, best_score = None, 0.0
    for d0 in np.concatenate(per_frame):  # a symmetric jaw's other side keeps the same distance
        score = sum(max(0.0, 1.0 - float(np.min(np.abs(ds - d0))) / tol_px) ** 2 for ds in per_frame if np.min(np.abs(ds - d0)) <= tol_px)
        n = sum(bool(np.min(np.abs(ds - d0)) <= tol_px) for ds in per_frame)
        if n >= min_frames and score > best_score:
            best, best_score = float(d0), score
    return best


def _first_sides(first, static, pivot, dist, dist2, tol_px, static_deg, static_px) -> tuple:
    """The jaw side at ``dist`` from the pivot in the first frame (most salient first), and the
    other side at ``dist2`` (when the frames showed one)."""
    tol = 2 * tol_px + 0.02 * abs(dist)
    ok = [k for k, line in enumerate(first)
          if not _is_static_in(line, static, static_deg, static_px) and abs(line.distance_to(pivot) - dist) <= tol]
    if not ok:
        return ()
    main = max(ok, key=lambda k: first[k].salience)
    if dist2 is None:
        return (main,)
    other = [k for k, line in enumerate(first)
             if k != main and _is_partner(line, first[main], pivot) and abs(line.distance_to(pivot) - dist2) <= tol
             and not _is_static_in(line, static, static_deg, static_px)]
    if not other:
        return (main,)
    return (main, max(other, key=lambda k: first[k].salience))

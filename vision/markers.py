"""ArUco markers: detection, sub-pixel corners, pose with its flip resolved, trajectories.

The steps, per frame and marker:

1. **Detection** by OpenCV's ``cv2.aruco.ArucoDetector`` with its sub-pixel
   corner refinement (``CORNER_REFINE_SUBPIX``: ``cornerSubPix`` on each corner).
2. **Corners from the marker's edges** (``corners="edges"``, the default): the
   four outer sides of the black border are straight lines; sub-pixel edge
   points along the middle of each side (:func:`jawgauge.vision.edges.subpixel_edges`),
   undistorted with the camera model, are fitted with a robust line
   (:func:`jawgauge.vision.linefit.fit_line`) and the corners are the
   intersections of neighbouring lines. A corner found by ``cornerSubPix`` is
   pulled towards the inside of the marker by the blur (0.1–0.5 px per axis
   for a blur of 0.5–2 px); a straight edge under a symmetric blur stays where
   it is, so its lines give the corner without that bias and from many more
   pixels (``benchmarks/bench_markers.py``). Where a side shows too few edge
   points the detector's corners are used and the frame is counted.
   In a photograph every black/white edge also lies some δ towards its dark
   side (the camera's tone curve applied after the blur: 0–0.4 px in
   OpenCV's chessboard photographs), which shrinks the marker and puts it
   too far (+1–2 % of the range at 30–50 px). δ is measured on the border's
   inner edge, one cell inside (a dark strip looks 2δ narrower), pooled
   over the frame's markers (else the input's) and removed (:func:`edge_corners`,
   :func:`frame_edge_corners`; ``benchmarks/bench_marker_photos.py``).
3. **Pose** by ``cv2.solvePnPGeneric`` with ``SOLVEPNP_IPPE_SQUARE``. A square
   seen nearly head-on has two poses that fit its corners almost equally well
   (the normal tilted towards or away from the line of sight: the "flip");
   IPPE returns both, with their reprojection errors, and both are kept.
4. **The flip** (:func:`choose_poses`): the reprojection errors give each
   candidate a likelihood under the corner noise (estimated from all the
   input's fits). Continuity in time is further evidence only between
   frames that are a sequence, decided from the data: the motion between
   them is small against the difference between the two poses. Along such
   frames the orientation is a random walk and each frame's two poses get
   their posterior over the chain (forward–backward); a folder of unrelated
   views is no chain, each view on its own evidence. ``flip_ratio`` is the
   posterior odds of the pose not taken; above ``max_flip_ratio`` (with the
   two poses clearly apart) the flip is undecided and the row is ``ok = 0``.

How good: on rendered markers (``benchmarks/bench_markers.py``) the corners
from the edges are within 0.01–0.06 px of the truth where ``cornerSubPix``'s
are 0.2–0.9 px off. What is left is mostly the pull of the border's inner
edge where a white cell lies against it (the border is one cell wide), which
grows as the cells shrink below some 5 px.

Poses map marker → camera (OpenCV axes: x right, y down, z forward): the
marker frame has its origin at the marker's centre, x to the right of the
printed marker, y up, z out of the print; ``tvec`` is the centre's position,
``rvec`` a Rodrigues vector. With a joint plane in the camera model,
:meth:`MarkerTrack.in_plane` expresses the same in the plane's (the board's)
frame.

A frame in which a marker is not found, or whose pose does not reproject
within ``max_reproj_px``, gets ``ok = 0`` and empty pose cells: never an
invented pose.

Examples
--------
>>> aruco_dictionary("DICT_4X4_50").markerSize
4
>>> try:
...     aruco_dictionary("DICT_4X4_51")
... except ValueError as exc:
...     print(exc.problem)
unknown ArUco dictionary 'DICT_4X4_51'
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from jawgauge.io import InputError, ParameterError, write_csv
from jawgauge.progress import progress

from .camera import CameraModel, undistort_pixels
from .edges import subpixel_edges
from .linefit import fit_line

__all__ = [
    "DICTIONARY_NAMES",
    "CORNER_METHODS",
    "TRAJECTORY_COLUMNS",
    "FLIP_COLUMN",
    "aruco_dictionary",
    "NoMarkerError",
    "MarkerConfig",
    "make_detector",
    "detect_markers",
    "edge_corners",
    "shifted_corners",
    "frame_edge_corners",
    "pooled_shift",
    "PoseCandidates",
    "pose_candidates",
    "choose_poses",
    "FlipChoice",
    "estimate_corner_sigma_px",
    "orientation_sigma_deg",
    "flip_undecided",
    "Detection",
    "MarkerTrack",
    "track_markers",
    "suggest_dictionaries",
    "rotation_angles_deg",
]

#: every predefined dictionary of the installed OpenCV
DICTIONARY_NAMES = tuple(sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_")))
#: corner refinements: ours from the edges, or one of OpenCV's own
CORNER_METHODS = ("edges", "subpix", "contour", "apriltag", "none")
#: the track-markers CSV (docs/markers.md, "The trajectory CSV")
TRAJECTORY_COLUMNS = ("frame", "time_s", "marker_id", "x_m", "y_m", "z_m", "rx_rad", "ry_rad", "rz_rad", "reproj_px", "ok")
#: the column after them (docs/markers.md, "The trajectory CSV"): the odds of the IPPE pose not taken; files without it are still read
FLIP_COLUMN = "flip_ratio"

_OPENCV_REFINE = {
    "edges": "CORNER_REFINE_SUBPIX",
    "subpix": "CORNER_REFINE_SUBPIX",
    "contour": "CORNER_REFINE_CONTOUR",
    "apriltag": "CORNER_REFINE_APRILTAG",
    "none": "CORNER_REFINE_NONE",
}
# one dictionary per family with the most ids: a marker of a smaller one of the family is found too
_FAMILY_PROBES = (
    "DICT_4X4_1000", "DICT_5X5_1000", "DICT_6X6_1000", "DICT_7X7_1000", "DICT_ARUCO_ORIGINAL", "DICT_ARUCO_MIP_36h12",
    "DICT_APRILTAG_16h5", "DICT_APRILTAG_25h9", "DICT_APRILTAG_36h10", "DICT_APRILTAG_36h11",
)


def aruco_dictionary(name: str) -> "cv2.aruco.Dictionary":
    """OpenCV's predefined dictionary ``name`` (e.g. ``DICT_4X4_50``); an unknown name is a :class:`~jawgauge.io.ParameterError`."""
    key = str(name).strip().upper()
    if key not in DICTIONARY_NAMES:
        close = [n for n in DICTIONARY_NAMES if n.startswith(key.rsplit("_", 1)[0])] or list(DICTIONARY_NAMES[:6])
        raise ParameterError("dictionary", f"unknown ArUco dictionary '{name}'", f"give {{name}} one of OpenCV's names, e.g. {', '.join(close[:6])}")
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, key))


#: what to check when no marker is found; the front door names its own flags for ``dictionary`` and ``ids``
NO_MARKER_FIX = "check {dictionary} (the printed marker's dictionary) and {ids}, and that the marker is in view, in focus and lit"


class NoMarkerError(InputError):
    """No marker of the dictionary (and ids) in any frame: the input is fine, the marker is not there."""


@dataclass(frozen=True)
class MarkerConfig:
    """How markers are found and their poses chosen.

    Parameters
    ----------
    dictionary : str
        OpenCV's dictionary name, e.g. ``"DICT_4X4_50"``.
    size_m : float
        Side of the printed marker's black square, metres.
    ids : tuple of int, optional
        Track only these ids (default: every id seen).
    corners : {"edges", "subpix", "contour", "apriltag", "none"}
        ``edges``: OpenCV's sub-pixel corners refined from the four sides'
        lines (see the module docstring); the others are OpenCV's own.
    edge_sigma_px : float
        Derivative filter of the edge points (px).
    max_reproj_px : float
        Largest RMS reprojection error of a trusted pose (px); worse is ``ok = 0``.
    resolve_flips : bool
        Let continuity in time weigh in where the frames are a sequence
        (:func:`choose_poses`); ``False``: every frame on its own evidence.
    turn_sigma_deg : float
        Scale of a plausible change of orientation from one frame to the next (deg).
    max_flip_ratio : float
        Largest odds of the other IPPE pose (``flip_ratio``) for a trusted
        pose; above it the flip is undecided and the row is ``ok = 0`` (unless
        the two poses agree within ``flip_sigmas`` of the orientation's own σ).
    flip_sigmas : float
        Two candidates closer than this many σ of the orientation (from the
        corner noise) are one pose: no flip to decide.
    sequence_share : float
        Continuity ties two frames only where the motion between them is less
        than this share of the two poses' difference (:func:`choose_poses`).
    edge_shift : bool
        Remove the edges' common shift towards the dark side, measured on the
        border's inner edge (:func:`edge_corners`, ``pair_edge_at``) and
        pooled over the frame's markers (a frame that shows none takes the
        whole input's).
    shift_sigmas : float
        The shift is removed only where it exceeds this many of its standard
        errors (else it is noise: on a linear render there is none).
    corner_floor_px : float
        Floor of the corner noise σ estimated from the fits (px).
    """

    dictionary: str = "DICT_4X4_50"
    size_m: float = 0.04
    ids: tuple[int, ...] | None = None
    corners: str = "edges"
    edge_sigma_px: float = 1.0
    max_reproj_px: float = 1.0
    resolve_flips: bool = True
    turn_sigma_deg: float = 5.0
    max_flip_ratio: float = 0.05
    flip_sigmas: float = 3.0
    sequence_share: float = 0.5
    edge_shift: bool = True
    shift_sigmas: float = 3.0
    corner_floor_px: float = 0.02

    def __post_init__(self):
        if not (np.isfinite(self.size_m) and self.size_m > 0):
            raise ParameterError("size_m", f"{{name}} {self.size_m} is not a positive length", "give the printed marker's side in metres, e.g. {name} 0.04")
        if self.corners not in CORNER_METHODS:
            raise ValueError(f"corners must be one of {CORNER_METHODS}, got {self.corners!r}")
        if not (self.max_reproj_px > 0 and self.turn_sigma_deg > 0 and self.edge_sigma_px > 0.3):
            raise ValueError("max_reproj_px and turn_sigma_deg must be > 0, edge_sigma_px > 0.3")
        if not (0 < self.max_flip_ratio <= 1 and self.flip_sigmas >= 0 and 0 < self.sequence_share and self.corner_floor_px > 0):
            raise ValueError("max_flip_ratio must be in (0, 1], flip_sigmas >= 0, sequence_share and corner_floor_px > 0")
        if self.ids is not None:
            object.__setattr__(self, "ids", tuple(sorted({int(i) for i in self.ids})))


def make_detector(config: MarkerConfig) -> "cv2.aruco.ArucoDetector":
    """The ``cv2.aruco.ArucoDetector`` for ``config`` (dictionary and OpenCV corner refinement)."""
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = getattr(cv2.aruco, _OPENCV_REFINE[config.corners])
    return cv2.aruco.ArucoDetector(aruco_dictionary(config.dictionary), params)


def _grey(image) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    elif img.dtype != np.uint8:
        img = np.clip(np.asarray(img, float) * 255.0, 0, 255).astype(np.uint8)
    return img


def detect_markers(image, detector) -> tuple[np.ndarray, np.ndarray]:
    """Ids ``(N,)`` and corners ``(N, 4, 2)`` (px, ArUco's order) of the markers in one image.

    Examples
    --------
    >>> ids, corners = detect_markers(np.full((60, 80), 200, np.uint8), make_detector(MarkerConfig()))
    >>> ids.shape, corners.shape
    ((0,), (0, 4, 2))
    """
    corners, ids, _ = detector.detectMarkers(_grey(image))
    if ids is None or len(corners) == 0:
        return np.zeros(0, np.int64), np.zeros((0, 4, 2))
    return np.asarray(ids, np.int64).ravel(), np.asarray(corners, np.float64).reshape(-1, 4, 2)


def _undistorted_px(points_px, camera: CameraModel) -> np.ndarray:
    """Distorted pixels → pixels of the same camera without its lens distortion."""
    norm = undistort_pixels(points_px, camera)
    return np.column_stack([norm, np.ones(len(norm))]) @ camera.K[:2].T


def _intersections(lines) -> np.ndarray | None:
    """Corner i where side i-1 (from corner i-1) meets side i (to corner i+1); lines as (point, direction)."""
    out = np.empty((4, 2))
    for i in range(4):
        (p1, d1), (p2, d2) = lines[i - 1], lines[i]
        A = np.column_stack([d1, -d2])
        if abs(np.linalg.det(A)) < 1e-6:
            return None
        s = np.linalg.solve(A, p2 - p1)
        out[i] = p1 + s[0] * d1
    return out


def _square_homography(corners_u: np.ndarray) -> np.ndarray:
    """Unit square (0,0), (1,0), (1,1), (0,1) → the 4 corners (ArUco's order)."""
    unit = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    return cv2.getPerspectiveTransform(unit.astype(np.float32), corners_u.astype(np.float32)).astype(float)


def _apply_h(H, uv) -> np.ndarray:
    p = np.column_stack([uv, np.ones(len(uv))]) @ H.T
    return p[:, :2] / p[:, 2:3]


#: narrowest strip between a side and its pair edge that measures the shift, in edge-profile σ (chosen on the renders and
#: the composites of left01-07: narrower strips under a tone curve give too small a shift)
STRIP_SIGMAS = 4.0
#: smallest shift worth removing (px): above the estimator's own bias on linear renders (−0.002 to −0.02 px,
#: ``benchmarks/bench_markers.py``), which pooling over many frames would otherwise make "significant"
SHIFT_FLOOR_PX = 0.05
#: per side, the unit-square point at its middle and the unit inward direction (sides 0..3: top, right, bottom, left)
_SIDE_MID = np.array([[0.5, 0.0], [1.0, 0.5], [0.5, 1.0], [0.0, 0.5]])
_SIDE_IN = np.array([[0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [1.0, 0.0]])


def edge_corners(image, corners_px, camera: CameraModel, *, sigma_px: float = 1.0, end_share: float = 0.12, gate_px: float = 1.5,
                 min_points: int = 6, pair_edge_at: float | None = None, min_shift_sigmas: float = 3.0, details: bool = False):
    """The marker's corners from its four sides' lines, in *undistorted* pixels (4, 2), or None.

    Parameters
    ----------
    image : 2-D array
        The frame (grey).
    corners_px : (4, 2)
        Approximate corners (the detector's, distorted pixels), ArUco's order.
    camera : CameraModel
        Its distortion is removed from the edge points before the lines are fitted.
    sigma_px : float
        Derivative filter of the edge points.
    end_share : float
        Share of each side left out at either end (the blurred corners bend the edge there).
    gate_px : float
        Largest distance of an edge point from the detector's side (undistorted px).
    min_points : int
        Fewest edge points per side.
    pair_edge_at : float, optional
        Where the nearest parallel edge of the other polarity lies, as a share
        of the side, inwards: ``1 / cells`` for a marker (the inner edge of its
        one-cell black border, wherever a white cell lies against it), ``-1``
        for a chessboard square (the far side of its white neighbour). With
        it, the edges' common shift towards the dark side is measured and
        removed (see Notes). None: the lines as found.
    min_shift_sigmas : float
        The shift is removed only where it exceeds this many of its standard
        errors (on an image without it, e.g. a linear render, the estimate is
        noise and moving the sides by it would only add that noise).
    details : bool
        Also return ``{"shift_px": δ, "shift_se_px": its standard error,
        "pair_points": n, "applied": bool}`` (δ 0 and n 0 where no pair edge
        was seen or ``pair_edge_at`` is None).

    Returns
    -------
    ndarray (4, 2) or None
        None when a side has too few edge points. With ``details``, ``(corners, dict)``.

    Notes
    -----
    In a photograph an edge's gradient peak is not where the print's edge
    is: the camera's response to light is not linear (gamma, tone curve) and
    the blur happens before it, so every black/white edge moves towards its
    dark side by some δ (0–0.4 px in OpenCV's chessboard photographs,
    depending on the photo's focus and exposure). A black square then comes
    out too small, and its pose too far: +0.5–2 % of the range for a marker
    of 40–60 px. δ is the same on every edge with the same two grey levels,
    whatever the (monotonic) response and (symmetric) blur, so it shows as
    the gap between two edges of opposite polarity at a known spacing: a
    dark strip (the marker's border) looks 2δ narrower, a bright one 2δ
    wider. The spacing is predicted from the square's own homography, δ
    solved from it (pooled over the sides, weighted by their points), and
    the four sides moved out by δ.

    Examples
    --------
    >>> img = np.full((80, 80), 230, np.uint8); img[20:60, 20:60] = 20   # a black square, pixels 20..59
    >>> cam = CameraModel.ideal((80, 80), 100.0)
    >>> rough = np.array([[20.3, 20.2], [58.6, 19.8], [59.2, 59.1], [19.9, 58.7]])
    >>> edge_corners(img, rough, cam).round(2).tolist()   # the true corners sit on pixel boundaries
    [[19.5, 19.5], [59.5, 19.5], [59.5, 59.5], [19.5, 59.5]]
    """
    img = _grey(image)
    c = np.asarray(corners_px, float).reshape(4, 2)
    h, w = img.shape
    span = float(np.ptp(c, axis=0).max())
    reach = abs(pair_edge_at) * span if pair_edge_at is not None and pair_edge_at < 0 else 0.0  # an outside pair edge widens the crop
    pad = int(math.ceil(4 * sigma_px + gate_px + 2 + 1.3 * reach))
    x0, y0 = max(0, int(math.floor(c[:, 0].min())) - pad), max(0, int(math.floor(c[:, 1].min())) - pad)
    x1, y1 = min(w, int(math.ceil(c[:, 0].max())) + pad + 1), min(h, int(math.ceil(c[:, 1].max())) + pad + 1)
    crop = img[y0:y1, x0:x1]
    nothing = (None, {"shift_px": 0.0, "shift_se_px": math.inf, "pair_points": 0, "applied": False}) if details else None
    if min(crop.shape) < 8:
        return nothing
    # a marker crop is mostly edges, so the noise-based thresholds would be far too high: scale them to the step itself
    contrast = float(np.percentile(crop, 95) - np.percentile(crop, 5)) / 255.0
    if contrast <= 0.05:
        return nothing
    pts = subpixel_edges(crop, sigma_px=sigma_px, low_threshold=0.02 * contrast, high_threshold=0.04 * contrast)
    if len(pts) < 4 * min_points:
        return nothing
    xy = pts.xy_px + np.array([x0, y0], float)
    ahead = pts.xy_px + np.array([x0, y0], float) + 0.5 * pts.normal  # a step along dark → bright, to turn the normals with the lens
    xy_u, ahead_u, c_u = (_undistorted_px(p, camera) for p in (xy, ahead, c))
    normal_u = ahead_u - xy_u
    normal_u /= np.linalg.norm(normal_u, axis=1, keepdims=True)
    centre = c_u.mean(axis=0)
    lines, frames = [], []
    for i in range(4):
        a, b = c_u[i], c_u[(i + 1) % 4]
        length = float(np.linalg.norm(b - a))
        u = (b - a) / length
        n = np.array([-u[1], u[0]])
        if n @ (a - centre) < 0:
            n = -n  # outwards: the border is dark inside, the quiet zone bright outside
        t, r = (xy_u - a) @ u, (xy_u - a) @ n
        side = (t > end_share * length) & (t < (1 - end_share) * length) & (np.abs(r) < gate_px) & (normal_u @ n > 0.9)
        if np.count_nonzero(side) < min_points:
            return nothing
        fit = fit_line(xy_u[side])
        d = fit.direction if fit.direction @ u > 0 else -fit.direction
        lines.append((fit.point_px, d))
        frames.append((a, u, length, np.array([-d[1], d[0]]) * (1.0 if np.array([-d[1], d[0]]) @ n > 0 else -1.0), int(np.count_nonzero(side))))
    out = _intersections(lines)
    if out is None:
        return nothing
    if np.max(np.linalg.norm(out - c_u, axis=1)) > 2 * gate_px:
        return nothing
    shift, shift_se, push, n_pair = 0.0, math.inf, np.zeros(4), 0
    if pair_edge_at is not None:
        shift, shift_se, push, n_pair = _edge_shift(lines, frames, xy_u, normal_u, pts.width_px, float(pair_edge_at), end_share, gate_px, min_points)
    info = {"shift_px": float(shift), "shift_se_px": float(shift_se), "pair_points": int(n_pair), "applied": False,
            "sides": tuple((p, d, fr[3]) for (p, d), fr in zip(lines, frames)), "push_px": push, "found": out}
    if n_pair and abs(shift) > min_shift_sigmas * shift_se:
        moved = shifted_corners(info, shift)
        if moved is not None:
            out, info["applied"] = moved, True
    return (out, info) if details else out


def shifted_corners(info: dict, shift_px: float) -> np.ndarray | None:
    """The corners of :func:`edge_corners` (its ``details``) with the sides moved out by ``shift_px``
    (less the push of the pair edge that was measured): e.g. a frame's pooled shift. None if two sides are parallel."""
    return _intersections([(p + (shift_px - q) * n, d) for (p, d, n), q in zip(info["sides"], info["push_px"])])


def _edge_shift(lines, frames, xy_u, normal_u, width_px, pair_at: float, end_share: float, gate_px: float,
                min_points: int, iterations: int = 3) -> tuple[float, float, np.ndarray, int]:
    """δ, the common shift of the edges towards the dark side (px), from the pair edges, and its standard
    error; the push of each side's pair edge on it (4,, px outwards), and the number of pair-edge points
    (0: none seen, nothing to move).

    Per side, the pair edge's points (the other polarity: normals inwards)
    near where the square's homography puts it; their median distance from
    the side's line is the measured gap ``g`` (inwards positive). The side
    found lies δ inside the true one and the pair edge δ towards its own
    dark side, which for both a marker's border and a chessboard's white
    neighbour is outwards. Where the strip between the two edges is narrow
    against the blur, each edge's gradient peak is also pushed away from the
    other by ``p = w·exp(−w²/2σe²)`` (``w`` the strip, ``σe`` the edge
    profile's width): the side only where its pair edge is (a share ``f``
    of it). So ``g = E − 2δ + ς(1 + f)p`` (ς = +1 for a pair edge inside,
    −1 outside), ``E`` the true gap from the homography of the square with
    each side moved out by ``δ − ςfp`` (``dE/dδ ≈ 2·pair_at``); δ is solved
    by Newton's method. A strip narrower than ``STRIP_SIGMAS`` σe is not used (the
    push is then no longer a small correction, and other edges near by
    push too). The standard error is the
    larger of the gaps' (each a median: 1.25 σ/√n, σ from the points' MAD)
    carried through, and the scatter of the sides' gaps about the fit.
    """
    sign = 1.0 if pair_at > 0 else -1.0
    shrink = max(pair_at, 0.0)  # an inside pair edge stops a cell short of the corners
    gaps, weights, sides, share, push, gap_se = [], [], [], np.zeros(4), np.zeros(4), []
    base = _intersections(lines)
    H = _square_homography(base)
    for i, ((p, d), (a, u, length, n, n_side)) in enumerate(zip(lines, frames)):
        mid, far = _apply_h(H, np.array([_SIDE_MID[i], _SIDE_MID[i] + pair_at * _SIDE_IN[i]]))
        expect = float((mid - far) @ n)  # > 0: the pair edge lies inside
        t, r = (xy_u - p) @ d, (xy_u - p) @ n
        t0 = (a - p) @ d
        lo, hi = t0 + (end_share + shrink) * length, t0 + (1 - end_share - shrink) * length
        tol = max(gate_px, 0.25 * abs(expect))
        sel = (t > lo) & (t < hi) & (np.abs(-r - expect) < tol) & (normal_u @ n < -0.9)
        if np.count_nonzero(sel) < min_points:
            continue
        sigma_e = float(np.median(width_px[sel]))
        if abs(expect) < STRIP_SIGMAS * sigma_e:
            continue
        gaps.append(float(np.median(-r[sel])))
        weights.append(float(np.count_nonzero(sel)))
        gap_se.append(1.2533 * 1.4826 * float(np.median(np.abs(-r[sel] - gaps[-1]))) / math.sqrt(weights[-1]))
        sides.append(i)
        share[i] = min(1.0, np.count_nonzero(sel) / (1 - 2 * end_share - 2 * shrink) / (n_side / (1 - 2 * end_share)))
        push[i] = abs(expect) * math.exp(-(expect**2) / (2.0 * sigma_e**2))
    if not gaps:
        return 0.0, math.inf, np.zeros(4), 0
    gaps, weights = np.array(gaps), np.array(weights)
    slope = 2.0 * pair_at - 2.0
    se = float(np.sqrt(np.sum((weights * np.array(gap_se)) ** 2)) / weights.sum() / abs(slope))
    delta = 0.0
    for _ in range(iterations):
        move = delta - sign * share * push
        moved = _intersections([(p + m * fr[3], d) for (p, d), fr, m in zip(lines, frames, move)])  # as shifted_corners
        if moved is None:
            return 0.0, math.inf, np.zeros(4), 0
        Hm = _square_homography(moved)
        pred = []
        for i in sides:
            mid, far = _apply_h(Hm, np.array([_SIDE_MID[i], _SIDE_MID[i] + pair_at * _SIDE_IN[i]]))
            pred.append(float((mid - far) @ frames[i][3]) - 2.0 * delta + sign * (1.0 + share[i]) * push[i])
        per_side = gaps - np.array(pred)
        resid = float(np.sum(weights * per_side) / weights.sum())
        delta += resid / slope
    if len(sides) > 1:  # the sides' own scatter: correlated points and each side's pattern make the within-side error optimistic
        spread = float(np.sqrt(np.sum(weights * (per_side - resid) ** 2) / weights.sum() * len(sides) / (len(sides) - 1)))
        se = max(se, spread / math.sqrt(len(sides)) / abs(slope))
    return float(delta), se, sign * share * push, int(weights.sum())


@dataclass(frozen=True)
class PoseCandidates:
    """The two IPPE poses of one marker in one frame, best reprojection first.

    ``rvecs``, ``tvecs`` (2, 3); ``rms_px`` (2,) RMS reprojection error over the
    4 corners; ``sse_px2`` (2,) the sum of squared corner errors.
    """

    rvecs: np.ndarray
    tvecs: np.ndarray
    rms_px: np.ndarray

    @property
    def sse_px2(self) -> np.ndarray:
        return 4.0 * self.rms_px**2

    @property
    def ratio(self) -> float:
        """Reprojection error of the second pose over the first's (≥ 1; near 1 = ambiguous)."""
        return float(self.rms_px[1] / max(self.rms_px[0], 1e-12))


def _square_points(size_m: float) -> np.ndarray:
    h = 0.5 * float(size_m)
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def pose_candidates(corners_px, size_m: float, K, dist=None) -> PoseCandidates:
    """Both poses of a square marker from its 4 corners (``cv2.solvePnPGeneric``, ``SOLVEPNP_IPPE_SQUARE``).

    ``corners_px`` in ArUco's order (top-left, top-right, bottom-right,
    bottom-left of the printed marker); ``dist`` None for undistorted corners.

    Examples
    --------
    >>> K = np.array([[800.0, 0, 320], [0, 800, 240], [0, 0, 1]])
    >>> R = np.diag([1.0, -1.0, -1.0])                    # facing the camera, upright
    >>> pts, _ = cv2.projectPoints(_square_points(0.04), cv2.Rodrigues(R)[0], np.array([0.0, 0.0, 0.5]), K, None)
    >>> cand = pose_candidates(pts.reshape(4, 2), 0.04, K)
    >>> cand.tvecs[0].round(6).tolist(), bool(cand.rms_px[0] < 1e-6)
    ([0.0, 0.0, 0.5], True)
    """
    c = np.asarray(corners_px, np.float64).reshape(4, 1, 2)
    d = None if dist is None or not np.any(dist) else np.asarray(dist, np.float64)
    n, rvecs, tvecs, err = cv2.solvePnPGeneric(_square_points(size_m), c, np.asarray(K, np.float64), d, flags=cv2.SOLVEPNP_IPPE_SQUARE)
    rv = np.asarray(rvecs, float).reshape(-1, 3)
    tv = np.asarray(tvecs, float).reshape(-1, 3)
    e = np.asarray(err, float).ravel()
    if n == 1:
        rv, tv, e = np.vstack([rv, rv]), np.vstack([tv, tv]), np.concatenate([e, e])
    order = np.argsort(e[:2], kind="stable")
    return PoseCandidates(rv[order], tv[order], e[order])


def rotation_angles_deg(rvecs_a, rvecs_b) -> np.ndarray:
    """Angle of the rotation between paired orientations (Rodrigues vectors (N, 3)), degrees.

    Examples
    --------
    >>> rotation_angles_deg([[0, 0, 0]], [[0, 0, np.pi / 2]]).round(6).tolist()
    [90.0]
    """
    a = np.atleast_2d(np.asarray(rvecs_a, float))
    b = np.atleast_2d(np.asarray(rvecs_b, float))
    out = np.empty(len(a))
    for i, (ra, rb) in enumerate(zip(a, b)):
        Ra, Rb = cv2.Rodrigues(ra.reshape(3, 1))[0], cv2.Rodrigues(rb.reshape(3, 1))[0]
        out[i] = math.degrees(math.acos(min(1.0, max(-1.0, (np.trace(Ra.T @ Rb) - 1.0) / 2.0))))
    return out


def estimate_corner_sigma_px(candidates: list[PoseCandidates], floor_px: float = 0.02) -> float:
    """The corners' noise σ (px per axis) from the best fits: the median of their SSE over ``2 ln 2``.

    The best pose leaves a χ² with 8 − 6 = 2 degrees of freedom, whose
    median is ``2 ln 2 · σ²``; pooled over every detection given (all markers
    of an input), floored at ``floor_px``.
    """
    if not candidates:
        return float(floor_px)
    sse = np.array([c.sse_px2[0] for c in candidates])
    return max(math.sqrt(float(np.median(sse)) / (2.0 * math.log(2.0))), float(floor_px))


def orientation_sigma_deg(size_m: float, K, rvec, tvec, corner_sigma_px: float) -> float:
    """1-σ of a square marker's orientation (deg) from corners of σ per axis (Fisher information, 8 coordinates → 6)."""
    _, jac = cv2.projectPoints(_square_points(size_m), np.asarray(rvec, float), np.asarray(tvec, float), np.asarray(K, float), None)
    info = jac[:, :6].T @ jac[:, :6]
    try:
        cov = np.linalg.inv(info)
    except np.linalg.LinAlgError:
        return float("inf")
    return math.degrees(corner_sigma_px * math.sqrt(max(float(np.trace(cov[:3, :3])), 0.0)))


@dataclass(frozen=True)
class FlipChoice:
    """Which IPPE pose each detection of one marker takes, and how sure that is.

    ``pick`` (n,) 0 or 1; ``flip_ratio`` (n,) the posterior probability of
    the pose not taken over the taken one's (0 = ruled out, 1 =
    indistinguishable); ``linked`` (n,) True where the detection is tied to
    the one before it by continuity (a sequence, see :func:`choose_poses`);
    ``apart_deg`` (n,) the angle between the two candidates.
    """

    pick: np.ndarray
    flip_ratio: np.ndarray
    linked: np.ndarray
    apart_deg: np.ndarray


def _logsumexp(a, axis):
    m = np.max(a, axis=axis, keepdims=True)
    return np.squeeze(m, axis=axis) + np.log(np.sum(np.exp(a - m), axis=axis))


def _forward_backward(loglik: np.ndarray, log_t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Log forward and backward messages of a two-state chain (``log_t[t]``: from t-1 to t)."""
    n = len(loglik)
    fwd = np.empty((n, 2))
    fwd[0] = loglik[0]
    for t in range(1, n):
        fwd[t] = loglik[t] + _logsumexp(fwd[t - 1][:, None] + log_t[t], axis=0)
    bwd = np.zeros((n, 2))
    for t in range(n - 1, 0, -1):
        bwd[t - 1] = _logsumexp(log_t[t] + (loglik[t] + bwd[t])[None, :], axis=1)
    return fwd, bwd


def choose_poses(candidates: list[PoseCandidates], frames, *, turn_sigma_deg: float = 5.0, corner_sigma_px: float | None = None,
                 sequence_share: float = 0.5, continuity: bool = True, sure_ratio: float = 0.01) -> FlipChoice:
    """Which of the two IPPE poses to take in each frame of one marker, with the odds of the other.

    Each detection's two poses are weighed by the likelihood of its corners
    under Gaussian noise σc (``exp(−sse / 2σc²)``; σc from
    :func:`estimate_corner_sigma_px` unless given). Continuity in time adds evidence
    **only where the frames are a sequence**, which is decided from the data,
    link by link: two consecutive detections are tied when the smallest
    rotation between a candidate of one and a candidate of the other is

    * less than ``sequence_share`` × the larger of the two frames' candidate
      separations (the motion is small against the difference the flip
      makes, so it can tell the two branches apart), and
    * less than 3 ``turn_sigma_deg`` √gap (a plausible motion between frames).

    A folder of unrelated views fails these, so each view stands on its own
    evidence. Nor are two frames tied whose own evidence is each sure (odds
    of the other pose below ``sure_ratio``) of poses that the closest
    pairing does not join: unrelated views that happen to face alike. What
    this cannot see: a jump between two frames that lands near the other
    pose's mirror image, with neither frame sure, looks like a small motion
    (the flip is that mirror) and ties the two parts. Along tied detections the orientation is a random walk of
    ``turn_sigma_deg`` per frame; the posterior of each frame's two poses
    is computed over the whole chain (forward–backward), the more probable
    one is taken and ``flip_ratio`` is the other's probability over it.

    Examples
    --------
    >>> up, tilt = np.zeros(3), np.array([0.3, 0.0, 0.0])
    >>> sure = PoseCandidates(np.array([tilt, up]), np.zeros((2, 3)), np.array([0.01, 0.5]))
    >>> unsure = PoseCandidates(np.array([up, tilt + 0.01]), np.zeros((2, 3)), np.array([0.010, 0.011]))
    >>> choice = choose_poses([sure, unsure, sure], [0, 1, 2])   # frame 1 follows its neighbours
    >>> choice.pick.tolist(), choice.linked.tolist(), bool(choice.flip_ratio[1] < 1e-3)
    ([0, 1, 0], [False, True, True], True)
    >>> alone = choose_poses([unsure], [0])                     # on its own, a coin toss: the odds say so
    >>> alone.pick.tolist(), bool(alone.flip_ratio[0] > 0.9)
    ([0], True)
    """
    n = len(candidates)
    if n == 0:
        z = np.zeros(0)
        return FlipChoice(z.astype(np.int64), z, z.astype(bool), z)
    sse = np.array([c.sse_px2 for c in candidates])
    if corner_sigma_px is None:
        corner_sigma_px = estimate_corner_sigma_px(candidates)
    loglik = -sse / (2.0 * max(corner_sigma_px, 1e-6) ** 2)
    apart = np.array([rotation_angles_deg(c.rvecs[:1], c.rvecs[1:])[0] for c in candidates])
    frames = np.asarray(frames, float)
    log_t = np.zeros((n, 2, 2))  # log P(branch j at t | branch i at t-1); uniform where not linked
    log_t[:] = math.log(0.5)
    linked = np.zeros(n, bool)
    for t in range(1, n if continuity else 0):
        gap = max(frames[t] - frames[t - 1], 1.0)
        theta = rotation_angles_deg(np.repeat(candidates[t - 1].rvecs, 2, axis=0), np.tile(candidates[t].rvecs, (2, 1))).reshape(2, 2)
        move = float(theta.min())
        own = np.argmax(loglik[t - 1]), np.argmax(loglik[t])
        sure = all(abs(loglik[k, 0] - loglik[k, 1]) > -math.log(sure_ratio) for k in (t - 1, t))
        # the two frames' own evidence, each sure, joined by the closest pairing into different branches: no continuation
        against = sure and int(np.argmin(theta[own[0]])) != own[1]
        if move < sequence_share * max(apart[t - 1], apart[t]) and move < 3.0 * turn_sigma_deg * math.sqrt(gap) and not against:
            linked[t] = True
            lt = -(theta**2) / (2.0 * turn_sigma_deg**2 * gap)
            log_t[t] = lt - _logsumexp(lt, axis=1)[:, None]
    fwd, bwd = _forward_backward(loglik, log_t)
    post = fwd + bwd
    pick = np.argmax(post, axis=1).astype(np.int64)
    ratio = np.exp(post[np.arange(n), 1 - pick] - post[np.arange(n), pick])
    return FlipChoice(pick, ratio, linked, apart)


def flip_undecided(candidates: PoseCandidates, pick: int, flip_ratio: float, apart_deg: float, *, size_m: float, K,
                   corner_sigma_px: float, max_flip_ratio: float = 0.05, flip_sigmas: float = 3.0) -> bool:
    """True where the pose taken is not to be trusted for its flip: the other pose's odds are above
    ``max_flip_ratio`` and the two are further apart than ``flip_sigmas`` σ of the orientation (closer, they are one pose)."""
    if not flip_ratio > max_flip_ratio:
        return False
    sigma = orientation_sigma_deg(size_m, K, candidates.rvecs[pick], candidates.tvecs[pick], corner_sigma_px)
    return bool(apart_deg > flip_sigmas * sigma)


@dataclass(frozen=True)
class Detection:
    """One marker in one frame: where its corners are and its two candidate poses."""

    row: int
    marker_id: int
    corners_px: np.ndarray
    candidates: PoseCandidates
    edge_refined: bool
    shift_px: float = 0.0
    edge_info: dict | None = field(default=None, repr=False, compare=False)


@dataclass(frozen=True)
class MarkerTrack:
    """Every tracked marker in every frame: one row per marker per frame (the track-markers CSV).

    Arrays of length N = frames × markers, in frame order then id order;
    ``position_m`` (N, 3) and ``rvec`` (N, 3) are NaN where ``ok`` is 0;
    ``reproj_px`` and ``flip_ratio`` are NaN where the marker was not found.
    ``frame_ref`` says in which frame the poses are: ``"camera"`` or ``"plane"``.
    """

    frame: np.ndarray
    time_s: np.ndarray
    marker_id: np.ndarray
    position_m: np.ndarray
    rvec: np.ndarray
    reproj_px: np.ndarray
    ok: np.ndarray
    flip_ratio: np.ndarray | None = None
    frame_ref: str = "camera"
    n_frames: int = 0
    n_edge_fallback: int = 0
    n_undecided: int = 0
    n_linked: int = 0
    n_continuity: int = 0
    n_duplicates: int = 0
    detections: tuple = field(default=(), repr=False)

    def __len__(self) -> int:
        return len(self.frame)

    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(int(i) for i in np.unique(self.marker_id))

    def columns(self) -> dict:
        """The CSV's columns (docs/markers.md: frame, time_s, marker_id, x_m … rz_rad, reproj_px, ok, flip_ratio)."""
        flip = self.flip_ratio if self.flip_ratio is not None else np.full(len(self.frame), np.nan)
        return {
            "frame": self.frame, "time_s": self.time_s, "marker_id": self.marker_id,
            "x_m": self.position_m[:, 0], "y_m": self.position_m[:, 1], "z_m": self.position_m[:, 2],
            "rx_rad": self.rvec[:, 0], "ry_rad": self.rvec[:, 1], "rz_rad": self.rvec[:, 2],
            "reproj_px": self.reproj_px, "ok": self.ok.astype(np.int64), FLIP_COLUMN: flip,
        }

    def to_csv(self, path):
        """Write the trajectory CSV whole or not at all (empty cells where there is no value)."""
        fmt = {c: "%.9g" for c in ("x_m", "y_m", "z_m", "rx_rad", "ry_rad", "rz_rad")}
        fmt.update({"time_s": "%.9g", "reproj_px": "%.5g", FLIP_COLUMN: "%.3g"})
        return write_csv(path, self.columns(), fmt)

    def in_plane(self, camera: CameraModel) -> "MarkerTrack":
        """The same track in the frame of the camera model's joint plane (the board of ``calibrate --plane-image``)."""
        if camera.plane_rvec is None:
            raise InputError(None, "the camera model has no joint plane (no 'plane' in camera.json)",
                             "measure one (calibration.plane.estimate_plane_pose, CameraModel.with_plane), or keep the track in the camera's frame")
        Rp = camera.plane_rotation
        tp = np.asarray(camera.plane_tvec, float)
        pos = (self.position_m - tp) @ Rp  # rows: Rp^T (x - tp)
        rv = np.full_like(self.rvec, np.nan)
        good = self.ok.astype(bool)
        for i in np.flatnonzero(good):
            rv[i] = cv2.Rodrigues(Rp.T @ cv2.Rodrigues(self.rvec[i].reshape(3, 1))[0])[0].ravel()
        return replace(self, position_m=pos, rvec=rv, frame_ref="plane")

    def summary(self) -> str:
        ok = int(self.ok.sum())
        text = f"{self.n_frames} frames, markers {list(self.ids)}, {ok} of {len(self)} marker-frames ok"
        if self.n_undecided:
            text += f", flip undecided in {self.n_undecided} (ok = 0)"
        if self.n_linked:
            text += f", {self.n_linked} frame pairs a sequence (continuity changed {self.n_continuity} choices)"
        else:
            text += ", no frames a sequence (each pose on its own evidence)"
        shifts = [d.shift_px for d in self.detections if d.shift_px]
        if shifts:
            text += f", edges' shift towards the dark side removed in {len(shifts)} (median {np.median(shifts):.2f} px)"
        if self.n_edge_fallback:
            text += f", {self.n_edge_fallback} with the detector's corners (too few edge points)"
        if self.n_duplicates:
            text += f", {self.n_duplicates} marker-frames with a repeated id (ok = 0)"
        return text


def _detect_frame(row: int, image, detector, config: MarkerConfig, camera: CameraModel) -> list[Detection]:
    """The detections of one frame: corners (refined from the edges where asked) and both poses."""
    image = _grey(image)  # once per frame, not once per marker (grey frames pass through unchanged)
    pair_at = 1.0 / (detector.getDictionary().markerSize + 2) if config.edge_shift else None  # the border is one cell of markerSize + 2
    ids, corners = detect_markers(image, detector)
    keep = [k for k, mid in enumerate(ids) if config.ids is None or int(mid) in config.ids]
    refined, shift, infos = [None] * len(keep), 0.0, [None] * len(keep)
    if config.corners == "edges" and keep:
        refined, shift, infos = frame_edge_corners(image, corners[keep], camera, sigma_px=config.edge_sigma_px, pair_edge_at=pair_at,
                                                   shift_sigmas=config.shift_sigmas, details=True)
    out = []
    for k, ref, info in zip(keep, refined, infos):
        if ref is not None:
            cand = pose_candidates(ref, config.size_m, camera.K, None)
        else:
            cand = pose_candidates(corners[k], config.size_m, camera.K, camera.dist)
        out.append(Detection(row, int(ids[k]), corners[k], cand, ref is not None, shift if ref is not None else 0.0,
                             info if ref is not None else None))
    return out


def _input_shift(dets: list[Detection], config: MarkerConfig, camera: CameraModel) -> list[Detection]:
    """Frames that showed no shift of their own take the one the whole input shows (one camera, one focus and
    exposure: the same tone curve and blur), e.g. where the marker's cells are too narrow to measure it."""
    shift = pooled_shift([d.edge_info for d in dets if d.edge_info is not None], config.shift_sigmas)
    if not shift:
        return dets
    out = []
    for d in dets:
        if d.edge_info is not None and d.shift_px == 0.0:
            moved = shifted_corners(d.edge_info, shift)
            if moved is not None:
                d = replace(d, candidates=pose_candidates(moved, config.size_m, camera.K, None), shift_px=shift)
        out.append(d)
    return out


def frame_edge_corners(image, rough_corners_px, camera: CameraModel, *, sigma_px: float = 1.0, pair_edge_at: float | None = None,
                       shift_sigmas: float = 3.0, details: bool = False) -> tuple:
    """:func:`edge_corners` of every square of one frame, with one shift towards the dark side for them all.

    The shift belongs to the photograph (its blur and tone curve), not to a
    square, so the squares' estimates are pooled (inverse variance) and a
    square whose cells are too narrow to show it takes the one the others
    show. It is removed only where it exceeds ``shift_sigmas`` of its
    standard error. Returns the corners (undistorted px, None where a
    square's sides were not found) and the shift removed (0 if none); with
    ``details`` also each square's :func:`edge_corners` details.
    """
    found = [edge_corners(image, c, camera, sigma_px=sigma_px, pair_edge_at=pair_edge_at, min_shift_sigmas=math.inf, details=True)
             for c in rough_corners_px]
    shift = pooled_shift([i for c, i in found if c is not None], shift_sigmas)
    corners = [c if c is None or not shift else shifted_corners(i, shift) for c, i in found]
    return (corners, shift, [i for _, i in found]) if details else (corners, shift)


def pooled_shift(infos: list[dict], sigmas: float = 3.0, floor_px: float = None) -> float:
    """The squares' shift estimates (:func:`edge_corners` ``details``) pooled by inverse variance; 0 unless the
    pooled shift exceeds ``sigmas`` of its standard error and ``floor_px`` (default :data:`SHIFT_FLOOR_PX`)."""
    floor_px = SHIFT_FLOOR_PX if floor_px is None else floor_px
    est = [(i["shift_px"], i["shift_se_px"]) for i in infos if i is not None and i["pair_points"] and 0 < i["shift_se_px"] < math.inf]
    if not est:
        return 0.0
    d, se = np.array(est).T
    w = 1.0 / se**2
    pooled, pooled_se = float(np.sum(w * d) / w.sum()), float(1.0 / math.sqrt(w.sum()))
    return pooled if abs(pooled) > max(sigmas * pooled_se, floor_px) else 0.0


def _check_size(image, camera: CameraModel, path, frame: int) -> None:
    h, w = np.asarray(image).shape[:2]
    if (w, h) != tuple(camera.image_size):
        raise InputError(path, f"the frame is {w}x{h} px but the camera model is for {camera.image_size[0]}x{camera.image_size[1]}",
                         "pass the camera.json calibrated at this resolution (poses from another resolution would be wrong)",
                         line=frame, what="frame")


def track_markers(frames: Iterable, camera: CameraModel, config: MarkerConfig = MarkerConfig(), *, path=None,
                  total: int | None = None, on_frame: Callable | None = None, show_progress: bool | None = None) -> MarkerTrack:
    """Track ArUco markers through ``(frame_number, time_s, image)`` frames.

    Parameters
    ----------
    frames : iterable of (int, float, ndarray)
        E.g. :func:`jawgauge.frames.open_source`.
    camera : CameraModel
        Intrinsics and distortion; frames must have its ``image_size``.
    config : MarkerConfig
    path : path-like, optional
        The input, for error messages.
    on_frame : callable, optional
        ``on_frame(frame_number, time_s, image, detections)`` after each frame
        (e.g. to log it), with that frame's :class:`Detection` list.

    Returns
    -------
    MarkerTrack
        One row per marker per frame, in camera coordinates.

    Raises
    ------
    InputError
        No frame, or a frame of another size than the camera model's.
    NoMarkerError
        No marker of the dictionary (and ``ids``) in any frame.
    """
    detector = make_detector(config)
    numbers, times, dets = [], [], []
    for row, (n, t, img) in enumerate(progress(frames, desc="markers", total=total, unit="frame", enabled=show_progress)):
        _check_size(img, camera, path, int(n))
        found = _detect_frame(row, img, detector, config, camera)
        numbers.append(int(n))
        times.append(float(t))
        dets.extend(found)
        if on_frame is not None:
            on_frame(int(n), float(t), img, found)
    if not numbers:
        raise InputError(path, "the input holds no frames", "point to a video, an image folder or a recording with frames")
    if not dets:
        which = f"with ids {list(config.ids)} " if config.ids is not None else ""
        raise NoMarkerError(path, f"no {config.dictionary} marker {which}was found in any of the {len(numbers)} frames",
                         NO_MARKER_FIX.format(dictionary="the dictionary", ids="the ids"))
    if config.edge_shift and config.corners == "edges":
        dets = _input_shift(dets, config, camera)
    return _assemble(np.array(numbers), np.array(times), dets, config, camera)


def _assemble(numbers: np.ndarray, times: np.ndarray, dets: list[Detection], config: MarkerConfig, camera: CameraModel) -> MarkerTrack:
    """One row per marker per frame from the detections, the flips decided per marker."""
    ids = sorted(config.ids) if config.ids is not None else sorted({d.marker_id for d in dets})
    n_f, n_m = len(numbers), len(ids)
    pos = np.full((n_f, n_m, 3), np.nan)
    rvec = np.full((n_f, n_m, 3), np.nan)
    reproj = np.full((n_f, n_m), np.nan)
    flip = np.full((n_f, n_m), np.nan)
    ok = np.zeros((n_f, n_m), bool)
    # one corner noise for the whole input: a marker seen once cannot estimate its own
    sigma_c = estimate_corner_sigma_px([d.candidates for d in dets], config.corner_floor_px)
    n_undecided = n_linked = n_cont = n_dup = 0
    for j, mid in enumerate(ids):
        mine = [d for d in dets if d.marker_id == mid]
        rows = np.array([d.row for d in mine])
        repeated = np.isin(rows, rows[np.diff(rows, prepend=-1) == 0])
        n_dup += int(repeated.sum())
        mine = [d for d, r in zip(mine, repeated) if not r]  # two markers of one id in a frame: neither can be told apart
        if not mine:
            continue
        cands = [d.candidates for d in mine]
        choice = choose_poses(cands, numbers[[d.row for d in mine]], turn_sigma_deg=config.turn_sigma_deg, corner_sigma_px=sigma_c,
                              sequence_share=config.sequence_share, continuity=config.resolve_flips)
        n_linked += int(choice.linked.sum())
        n_cont += int(np.count_nonzero(choice.pick))  # the candidates are sorted best first: 1 = not the frame's own best
        for d, k, ratio, apart in zip(mine, choice.pick, choice.flip_ratio, choice.apart_deg):
            err = float(d.candidates.rms_px[k])
            reproj[d.row, j] = err
            flip[d.row, j] = ratio
            if err > config.max_reproj_px:
                continue
            if flip_undecided(d.candidates, k, ratio, apart, size_m=config.size_m, K=camera.K, corner_sigma_px=sigma_c,
                              max_flip_ratio=config.max_flip_ratio, flip_sigmas=config.flip_sigmas):
                n_undecided += 1
                continue
            ok[d.row, j] = True
            pos[d.row, j] = d.candidates.tvecs[k]
            rvec[d.row, j] = d.candidates.rvecs[k]
    return MarkerTrack(
        frame=np.repeat(numbers, n_m), time_s=np.repeat(times, n_m), marker_id=np.tile(np.array(ids, np.int64), n_f),
        position_m=pos.reshape(-1, 3), rvec=rvec.reshape(-1, 3), reproj_px=reproj.ravel(), ok=ok.ravel(), flip_ratio=flip.ravel(),
        n_frames=n_f, n_edge_fallback=sum(config.corners == "edges" and not d.edge_refined for d in dets),
        n_undecided=n_undecided, n_linked=n_linked, n_continuity=n_cont, n_duplicates=n_dup, detections=tuple(dets),
    )


def suggest_dictionaries(images: Iterable) -> dict[str, list[int]]:
    """Families of predefined dictionaries whose markers show in ``images``: name → ids seen.

    For the message when the given dictionary finds nothing. One dictionary
    per family is tried (the largest: ``DICT_4X4_1000`` also finds the
    markers of ``DICT_4X4_50``).

    Examples
    --------
    >>> d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_6X6_250)
    >>> img = np.full((120, 120), 255, np.uint8)
    >>> img[30:90, 30:90] = cv2.aruco.generateImageMarker(d, 7, 60)
    >>> suggest_dictionaries([img])
    {'DICT_6X6_1000': [7]}
    """
    found: dict[str, set] = {}
    greys = [_grey(im) for im in images]
    for name in _FAMILY_PROBES:
        if not hasattr(cv2.aruco, name):
            continue
        det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name)))
        for g in greys:
            ids, _ = detect_markers(g, det)
            if ids.size:
                found.setdefault(name, set()).update(int(i) for i in ids)
    return {k: sorted(v) for k, v in found.items()}

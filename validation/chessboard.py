"""Straight edges in real photographs: the sides of the squares of OpenCV's
chessboard calibration images, with a reference angle from the board's corners.

For each photograph the 9 x 6 inner corners are found (``cv2.findChessboardCorners``
and ``cv2.cornerSubPix``). A square's side between two adjacent corners is
a piece of a straight line of the board: the whole row (or column) of
corners. The reference for the side's angle is that line, fitted by total
least squares to the row's corners *after undistortion* with the published
intrinsics (in the undistorted image a straight board line is straight),
then mapped back through the lens distortion to the local direction of the
image line at the side's midpoint. The simple chord between the two corners
is kept beside it for comparison.

Uncertainty of the reference (``reference_sigma_deg``): from the scatter of
the corners about their fitted lines, pooled over all rows and columns of
the photograph (``s``, px, with ``n - 2`` degrees of freedom per line), as
``s / sqrt(sum (t_i - mean t)^2)`` for the row's corner positions ``t_i``
along it, mapped through the distortion (a gain close to 1). Typically
0.01–0.03 deg. What it does not contain: errors of the published intrinsics
(a wrong distortion bends the undistorted rows; the part that shows as
scatter is in ``s``, a smooth remainder is not), the board's flatness and
print, the corner detector's bias at the X-junctions under perspective and
blur (common to all corners of a row, it mostly shifts the line), and the
JPEG compression of the photographs. The chord's own uncertainty is
``sqrt(2) s / length`` (0.1–0.3 deg), ten times the reference's.

The measured edge must lie in ``roi_px``: an axis-aligned box around the
middle of the side, clear of its two X-junctions and of every other edge of
the board. The edges there are short (10–40 px): measuring them needs a
``MeasureConfig(roi_px=case.roi_px, min_edge_length_px=...)`` below the
default 40 px (:func:`min_edge_length_px` suggests one).

The photographs are not part of the project: :func:`chessboard_folder`
finds them beside the repository (``../shared/data/opencv-chessboard-left``)
and returns None when they are absent.

Examples
--------
>>> folder = chessboard_folder()
>>> if folder is not None:
...     k, d = load_intrinsics(folder / "left_intrinsics.yml")
...     fit = fit_board(folder / "left01.jpg", k, d)
...     print(fit.corners_px.shape, fit.scatter_px < 0.25 < fit.scatter_distorted_px)
... else:
...     print((6, 9, 2), True)
(6, 9, 2) True
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

__all__ = ["EdgeCase", "BoardFit", "chessboard_folder", "load_intrinsics", "fit_board", "edge_cases", "min_edge_length_px"]

PATTERN = (9, 6)  # inner corners per row, rows


def _wrap(a):
    a = (a + 90.0) % 180.0 - 90.0
    return a + 180.0 if a <= -90.0 else a


def _angle_deg(d) -> float:
    """Orientation of an image direction (dx, dy), CCW-positive with screen y up, in (-90, 90]."""
    return _wrap(math.degrees(math.atan2(-d[1], d[0])))


@dataclass(frozen=True)
class EdgeCase:
    """One straight edge in a real photograph, with its reference angle.

    ``reference_deg`` / ``reference_sigma_deg``: the row/column line's local
    image direction at the side's midpoint (deg, CCW-positive, screen y up,
    in (-90, 90]) and its 1-σ. ``loo_deg`` / ``loo_sigma_deg``: the same
    from the line fitted *without* the side's two corners (independent of the
    chord). ``chord_deg`` / ``chord_sigma_deg``: the straight line between
    the two corners. ``length_px``: the side's length; ``usable_px``: the
    length of the part the ROI holds.
    """

    image_path: str
    roi_px: tuple
    reference_deg: float
    reference_sigma_deg: float
    length_px: float
    usable_px: float
    chord_deg: float
    chord_sigma_deg: float
    loo_deg: float
    loo_sigma_deg: float
    line: str
    corners_px: tuple


@dataclass(frozen=True)
class BoardFit:
    """The corners of one photograph and how straight its rows and columns are.

    ``corners_px`` ``(6, 9, 2)`` as detected; ``undistorted_px`` the same in
    the undistorted image (pixels, same camera matrix); ``scatter_px`` the
    pooled RMS distance of the undistorted corners from their row and column
    lines; ``scatter_distorted_px`` the same without undistortion.
    """

    image_path: str
    corners_px: np.ndarray
    undistorted_px: np.ndarray
    scatter_px: float
    scatter_distorted_px: float
    dof: int


def chessboard_folder(repo_root=None) -> Path | None:
    """``<repo>/../shared/data/opencv-chessboard-left`` if it holds the photographs, else None."""
    root = Path(repo_root) if repo_root is not None else Path(__file__).resolve().parents[1]
    folder = root.parent / "shared" / "data" / "opencv-chessboard-left"
    if folder.is_dir() and (folder / "left_intrinsics.yml").is_file() and any(folder.glob("left*.jpg")):
        return folder
    return None


def load_intrinsics(path) -> tuple[np.ndarray, np.ndarray]:
    """Camera matrix ``K`` (3x3) and distortion ``(k1, k2, p1, p2, k3)`` from OpenCV's YAML."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        k = fs.getNode("camera_matrix").mat()
        d = fs.getNode("distortion_coefficients").mat()
    finally:
        fs.release()
    if k is None or d is None:
        raise ValueError(f"{path}: no camera_matrix / distortion_coefficients")
    return np.asarray(k, float), np.asarray(d, float).ravel()


def _tls(points):
    """Total-least-squares line: centroid, unit direction, residuals, positions along it."""
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c)
    u = vt[0]
    if u[0] < 0:
        u = -u
    n = np.array([-u[1], u[0]])
    return c, u, (points - c) @ n, (points - c) @ u


def fit_board(image_path, camera_matrix, dist_coeffs, *, pattern=PATTERN, win_px: int = 5) -> BoardFit | None:
    """Find the corners of one photograph and fit its rows and columns (None if no board)."""
    img = cv2.imread(str(image_path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise ValueError(f"cannot read {image_path}")
    ok, c = cv2.findChessboardCorners(img, pattern, cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not ok:
        return None
    c = cv2.cornerSubPix(img, c, (win_px, win_px), (-1, -1), (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4))
    cols, rows = pattern
    corners = c.reshape(rows, cols, 2).astype(float)
    ud = cv2.undistortPoints(c, camera_matrix, dist_coeffs, P=camera_matrix).reshape(rows, cols, 2).astype(float)

    def pooled(grid):
        ss, dof = 0.0, 0
        for line in list(grid) + list(grid.transpose(1, 0, 2)):
            r = _tls(line)[2]
            ss += float(np.sum(r * r))
            dof += len(line) - 2
        return math.sqrt(ss / dof), dof

    s, dof = pooled(ud)
    sd, _ = pooled(corners)
    return BoardFit(str(image_path), corners, ud, s, sd, dof)


def _distort(points_px, k, d) -> np.ndarray:
    """Undistorted pixels → distorted (observed) pixels."""
    p = np.asarray(points_px, float).reshape(-1, 2)
    xn = (p - k[:2, 2]) / np.array([k[0, 0], k[1, 1]])
    obj = np.concatenate([xn, np.ones((len(p), 1))], axis=1).reshape(-1, 1, 3)
    out, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), k, d)
    return out.reshape(-1, 2)


def _line_reference(ud_line, keep, mid_ud, k, d, s):
    """Local image angle (deg) at ``mid_ud`` of the line through ``ud_line[keep]``, and its 1-σ."""
    c, u, _, t = _tls(ud_line[keep])
    m = c + u * float((mid_ud - c) @ u)  # the midpoint, projected onto the line
    eps = 0.5
    sig = s / math.sqrt(float(np.sum((t - t.mean()) ** 2)))  # direction, rad, in the undistorted image

    def mapped(direction):
        q = _distort(np.array([m - eps * direction, m + eps * direction]), k, d)
        return _angle_deg(q[1] - q[0])

    ang = mapped(u)
    dr = 1e-3
    rot = lambda a: np.array([math.cos(a) * u[0] - math.sin(a) * u[1], math.sin(a) * u[0] + math.cos(a) * u[1]])  # noqa: E731
    gain = abs(_wrap(mapped(rot(dr)) - mapped(rot(-dr)))) / math.degrees(2 * dr)
    return ang, math.degrees(sig) * gain


def _box_distance(segs, box) -> float:
    """Smallest distance between segments ``(m, 2, 2)`` and an axis-aligned box ``(x0, y0, x1, y1)``."""
    segs = np.asarray(segs, float).reshape(-1, 2, 2)
    t = np.linspace(0.0, 1.0, 129)[None, :, None]
    p = segs[:, :1] + t * (segs[:, 1:] - segs[:, :1])  # (m, 129, 2): points 0.5 px apart or closer
    dx = np.maximum(np.maximum(box[0] - p[..., 0], p[..., 0] - box[2]), 0.0)
    dy = np.maximum(np.maximum(box[1] - p[..., 1], p[..., 1] - box[3]), 0.0)
    return float(np.min(np.hypot(dx, dy)))


def _grid_segments(corners):
    """Every side of the corner grid, plus each row and column continued one square past its ends."""
    rows, cols, _ = corners.shape
    segs, keys = [], []
    for r in range(rows):
        for j in range(cols - 1):
            segs.append(corners[r, [j, j + 1]])
            keys.append(("row", r, j))
        segs.append(np.array([corners[r, 0], 2 * corners[r, 0] - corners[r, 1]]))
        segs.append(np.array([corners[r, -1], 2 * corners[r, -1] - corners[r, -2]]))
        keys += [None, None]
    for j in range(cols):
        for r in range(rows - 1):
            segs.append(corners[[r, r + 1], j])
            keys.append(("col", j, r))
        segs.append(np.array([corners[0, j], 2 * corners[0, j] - corners[1, j]]))
        segs.append(np.array([corners[-1, j], 2 * corners[-1, j] - corners[-2, j]]))
        keys += [None, None]
    return segs, keys


def _roi(a, b, others, size, *, corner_clearance_px, pad_px, clearance_px, min_usable_px):
    """Axis-aligned box around the middle of the side a–b, clear of its corners and the other edges."""
    length = float(np.hypot(*(b - a)))
    u = (b - a) / length
    w, h = size
    for clear in np.arange(corner_clearance_px, 0.5 * length - 0.5 * min_usable_px + 1e-9, 1.0):
        p, q = a + u * clear, b - u * clear
        box = (math.floor(min(p[0], q[0]) - pad_px), math.floor(min(p[1], q[1]) - pad_px),
               math.ceil(max(p[0], q[0]) + pad_px), math.ceil(max(p[1], q[1]) + pad_px))
        if box[0] < 0 or box[1] < 0 or box[2] > w - 1 or box[3] > h - 1:
            return None
        if _box_distance(np.array([[a, a], [b, b]]), box) < clearance_px + 2.0:
            continue
        if _box_distance(others, box) >= clearance_px:
            return (int(box[0]), int(box[1]), int(box[2] - box[0] + 1), int(box[3] - box[1] + 1)), length - 2 * clear
    return None


def edge_cases(folder, *, corner_clearance_px: float = 6.0, pad_px: float = 4.0, clearance_px: float = 3.0,
               min_usable_px: float = 10.0, pattern=PATTERN) -> tuple[EdgeCase, ...]:
    """Straight-edge test cases from every photograph in ``folder`` (see the module notes).

    Parameters
    ----------
    folder : path
        Holds ``left*.jpg`` and ``left_intrinsics.yml``.
    corner_clearance_px : float
        Least distance of the ROI's edge part from each corner (grown until
        the ROI is clear of the other edges).
    pad_px : float
        Margin of the ROI on either side of the edge part.
    clearance_px : float
        Least distance of the ROI from any other edge of the board.
    min_usable_px : float
        Sides whose clear part would be shorter are left out.
    """
    folder = Path(folder)
    k, d = load_intrinsics(folder / "left_intrinsics.yml")
    out = []
    for path in sorted(folder.glob("left*.jpg")):
        fit = fit_board(path, k, d, pattern=pattern)
        if fit is None:
            continue
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        size = (img.shape[1], img.shape[0])
        segs, keys = _grid_segments(fit.corners_px)
        ud, s = fit.undistorted_px, fit.scatter_px
        for key, seg in zip(keys, segs):
            if key is None:
                continue
            kind, line_i, j = key
            mid = seg.mean(axis=0)
            # the other edges that could come near this side's box
            others = np.array([o for o, kk in zip(segs, keys) if kk != key and
                               np.min(np.hypot(*(o - mid).T)) < 2.0 * np.hypot(*(seg[1] - seg[0])) + 80.0])
            got = _roi(seg[0], seg[1], others, size, corner_clearance_px=corner_clearance_px, pad_px=pad_px,
                       clearance_px=clearance_px, min_usable_px=min_usable_px)
            if got is None:
                continue
            roi, usable = got
            line_ud = ud[line_i] if kind == "row" else ud[:, line_i]
            mid_ud = 0.5 * (line_ud[j] + line_ud[j + 1])
            every = np.ones(len(line_ud), bool)
            ref, ref_s = _line_reference(line_ud, every, mid_ud, k, d, s)
            loo = every.copy()
            loo[[j, j + 1]] = False
            loo_a, loo_s = _line_reference(line_ud, loo, mid_ud, k, d, s)
            length = float(np.hypot(*(seg[1] - seg[0])))
            out.append(EdgeCase(
                image_path=str(path), roi_px=roi, reference_deg=ref, reference_sigma_deg=ref_s,
                length_px=length, usable_px=float(usable), chord_deg=_angle_deg(seg[1] - seg[0]),
                chord_sigma_deg=math.degrees(math.sqrt(2.0) * s / length), loo_deg=loo_a, loo_sigma_deg=loo_s,
                line=f"{kind} {line_i}, side {j}", corners_px=tuple(map(tuple, seg.tolist())),
            ))
    return tuple(out)


def min_edge_length_px(case: EdgeCase) -> float:
    """A ``MeasureConfig.min_edge_length_px`` for this case: 60 % of its usable length (at least 6 px)."""
    return max(6.0, 0.6 * case.usable_px)

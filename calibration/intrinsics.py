"""Camera intrinsics from images of a chessboard or ChArUco board.

The steps follow OpenCV's own calibration sample (``samples/cpp/calibration.cpp``)
so that a camera.json written here matches what OpenCV users expect:

1. parse the board spec (:func:`parse_board`),
2. find the board in each image (:func:`detect_board`): chessboard inner corners
   by ``findChessboardCorners`` + ``cornerSubPix`` (half-window 11 px, 30
   iterations, 0.1 px step, the sample's settings), ChArUco corners by
   ``cv2.aruco.CharucoDetector`` (which refines them itself),
3. ``cv2.calibrateCamera`` on the views that show the board; views without it
   are named and skipped,
4. per-view reprojection errors from the final poses.

``rms_px`` is the RMS reprojection error over all corners of all views, the
figure OpenCV's sample stores as ``avg_reprojection_error``.

Examples
--------
>>> board = parse_board("chessboard:9x6:0.025")
>>> board.n_corners, board.square_m
(54, 0.025)
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from jawgauge.vision.camera import CAMERA_FORMAT, CameraModel

from jawgauge.frames import read_image
from jawgauge.io import InputError, ParameterError, write_json
from jawgauge.progress import progress
from jawgauge.recording import IMAGE_SUFFIXES

__all__ = [
    "CAMERA_FORMAT",
    "BoardSpec",
    "parse_board",
    "ViewDetection",
    "ViewError",
    "CalibrationResult",
    "load_gray",
    "detect_board",
    "detect_chessboard",
    "detect_charuco",
    "calibrate_detections",
    "calibrate_images",
    "camera_json",
    "write_camera_json",
    "pixel_rays",
    "render_chessboard",
]


_SPEC_HELP = "write chessboard:COLSxROWS:SQUARE_M (inner corners, e.g. chessboard:9x6:0.025) or charuco:COLSxROWS:SQUARE_M:MARKER_M:DICT (squares, e.g. charuco:5x7:0.04:0.02:DICT_6X6_250)"


# ------------------------------------------------------------------ board
@dataclass(frozen=True)
class BoardSpec:
    """A calibration board.

    A chessboard counts inner corners (as ``findChessboardCorners``); a ChArUco
    board counts squares (as ``cv2.aruco.CharucoBoard``). Lengths in metres.
    """

    kind: str
    cols: int
    rows: int
    square_m: float
    marker_m: float | None = None
    dictionary: str | None = None

    @property
    def spec(self) -> str:
        """The spec string this board was parsed from (canonical form)."""
        base = f"{self.kind}:{self.cols}x{self.rows}:{self.square_m:g}"
        if self.kind == "charuco":
            base += f":{self.marker_m:g}:{self.dictionary}"
        return base

    @property
    def n_corners(self) -> int:
        """Number of corners the board has (inner corners for both kinds)."""
        if self.kind == "chessboard":
            return self.cols * self.rows
        return (self.cols - 1) * (self.rows - 1)

    def object_points(self) -> np.ndarray:
        """All corners in the board frame, (N, 3) metres, z = 0, OpenCV's order."""
        if self.kind == "charuco":
            return np.asarray(self.charuco_board().getChessboardCorners(), dtype=np.float64).reshape(-1, 3)
        grid = np.mgrid[0 : self.cols, 0 : self.rows].T.reshape(-1, 2)
        pts = np.zeros((self.cols * self.rows, 3))
        pts[:, :2] = grid * self.square_m
        return pts

    def charuco_board(self):
        """The ``cv2.aruco.CharucoBoard`` for a ChArUco spec."""
        if self.kind != "charuco":
            raise ValueError("not a ChArUco board")
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.cols, self.rows), self.square_m, self.marker_m, dictionary)


def _spec_error(spec: str, problem: str) -> ParameterError:
    return ParameterError("board", problem, _SPEC_HELP, path=f"{{name}} {spec}")


def parse_board(spec: str) -> BoardSpec:
    """Parse ``chessboard:COLSxROWS:SQUARE_M`` or ``charuco:COLSxROWS:SQUARE_M:MARKER_M:DICT``.

    Raises
    ------
    ParameterError
        For anything else (parameter ``board``), with the expected form as the fix.

    Examples
    --------
    >>> parse_board("charuco:5x7:0.04:0.02:DICT_6X6_250").n_corners
    24
    """
    parts = str(spec).strip().split(":")
    kind = parts[0].lower()
    if kind not in ("chessboard", "charuco"):
        raise _spec_error(spec, f"unknown board kind '{parts[0]}' (expected chessboard or charuco)")
    want = 3 if kind == "chessboard" else 5
    if len(parts) != want:
        raise _spec_error(spec, f"a {kind} spec has {want} ':'-separated fields, this one has {len(parts)}")
    m = re.fullmatch(r"(\d+)[xX](\d+)", parts[1])
    if not m:
        raise _spec_error(spec, f"'{parts[1]}' is not COLSxROWS (two whole numbers, e.g. 9x6)")
    cols, rows = int(m.group(1)), int(m.group(2))
    least = 2 if kind == "chessboard" else 3
    if cols < least or rows < least:
        raise _spec_error(spec, f"a {kind} needs at least {least}x{least} ({'inner corners' if kind == 'chessboard' else 'squares'})")
    lengths = []
    for name, text in zip(("square", "marker"), parts[2:4]):
        try:
            v = float(text)
        except ValueError:
            raise _spec_error(spec, f"the {name} size '{text}' is not a number (metres)") from None
        if not np.isfinite(v) or v <= 0:
            raise _spec_error(spec, f"the {name} size {text} is not a positive length in metres")
        lengths.append(v)
    if kind == "chessboard":
        return BoardSpec("chessboard", cols, rows, lengths[0])
    square_m, marker_m = lengths
    if marker_m >= square_m:
        raise _spec_error(spec, f"the marker ({marker_m:g} m) must be smaller than the square ({square_m:g} m)")
    dict_name = parts[4].upper()
    if not dict_name.startswith("DICT_") or not hasattr(cv2.aruco, dict_name):
        known = sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_"))
        raise _spec_error(spec, f"unknown ArUco dictionary '{parts[4]}' (known: {', '.join(known[:6])}, ...)")
    board = BoardSpec("charuco", cols, rows, square_m, marker_m, dict_name)
    n_markers = (cols * rows) // 2
    dict_size = int(cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dict_name)).bytesList.shape[0])
    if n_markers > dict_size:
        raise _spec_error(spec, f"the board needs {n_markers} markers but {dict_name} has only {dict_size}")
    return board


# -------------------------------------------------------------- detection
@dataclass(frozen=True)
class ViewDetection:
    """The board corners found in one image."""

    name: str
    image_size: tuple[int, int]  # (w, h)
    image_points: np.ndarray  # (N, 2) px
    object_points: np.ndarray  # (N, 3) m, board frame
    ids: np.ndarray | None = None  # ChArUco corner ids


def load_gray(path) -> np.ndarray:
    """Read an image file as 8-bit grey; :class:`InputError` if it cannot be read."""
    return _to_gray(read_image(path))


def _to_gray(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if img.dtype != np.uint8:
        lo, hi = float(np.min(img)), float(np.max(img))
        img = np.clip((img - lo) * (255.0 / max(hi - lo, 1e-12)), 0, 255).astype(np.uint8)
    return img


def detect_chessboard(
    image: np.ndarray,
    board: BoardSpec,
    *,
    subpix_window_px: int | None = 11,
    subpix_max_iter: int = 30,
    subpix_eps_px: float = 0.1,
) -> np.ndarray | None:
    """Inner chessboard corners with sub-pixel refinement, or ``None``.

    Parameters
    ----------
    image : ndarray
        Grey or BGR image.
    board : BoardSpec
        A chessboard spec (inner corners).
    subpix_window_px : int
        Half-width of ``cornerSubPix``'s search window. The default 11 (a 23×23
        window) is OpenCV's sample, so results match OpenCV's published ones;
        it is shortened when it would reach a neighbouring corner. ``None``
        also keeps it inside the four squares around each corner (at most
        half the corner spacing): on OpenCV's left*.jpg photos this lowers
        the RMS reprojection error from 0.39 px to 0.23 px.
    subpix_max_iter, subpix_eps_px : int, float
        ``cornerSubPix`` stop criteria (OpenCV's sample: 30 iterations, 0.1 px).

    Returns
    -------
    ndarray or None
        (N, 2) corner positions in px, in ``findChessboardCorners`` order.

    Examples
    --------
    >>> import numpy as np
    >>> detect_chessboard(np.zeros((60, 80), np.uint8), parse_board("chessboard:3x3:0.01")) is None
    True
    """
    gray = _to_gray(image)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
    found, corners = cv2.findChessboardCorners(gray, (board.cols, board.rows), flags=flags)
    if not found or corners is None:
        return None
    pts = corners.reshape(-1, 2).astype(np.float32)
    grid = pts.reshape(board.rows, board.cols, 2)
    # the window must not reach the next corner, or it would refine onto it
    spacing = min(
        np.min(np.linalg.norm(np.diff(grid, axis=1), axis=-1)) if board.cols > 1 else np.inf,
        np.min(np.linalg.norm(np.diff(grid, axis=0), axis=-1)) if board.rows > 1 else np.inf,
    )
    if subpix_window_px is None:  # OpenCV's window, kept inside the four squares around the corner
        win = min(11, np.floor(spacing / 2.0) - 1)
    else:  # OpenCV's fixed window, kept short of the neighbouring corners
        win = min(subpix_window_px, np.floor(spacing) - 2)
    win = int(max(2, win))
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, int(subpix_max_iter), float(subpix_eps_px))
    refined = cv2.cornerSubPix(gray, pts.reshape(-1, 1, 2).copy(), (win, win), (-1, -1), criteria)
    return refined.reshape(-1, 2).astype(np.float64)


def detect_charuco(image: np.ndarray, board: BoardSpec, *, min_corners: int = 6):
    """ChArUco corners (sub-pixel, refined by OpenCV) and their ids, or ``None``.

    Returns ``(image_points (N, 2), ids (N,), object_points (N, 3))`` when at least
    ``min_corners`` corners that are not all on one line were found.

    Boards with an even number of rows printed by OpenCV < 4.6 (or calib.io)
    use the legacy layout, on which OpenCV finds the markers but silently no
    corners; when that happens the legacy layout is tried as well.
    """
    gray = _to_gray(image)
    cb = board.charuco_board()
    found = _charuco_corners(gray, cb, min_corners)
    if found is None and board.rows % 2 == 0:
        cb.setLegacyPattern(True)
        found = _charuco_corners(gray, cb, min_corners)
    return found


def _charuco_corners(gray, cb, min_corners):
    detector = cv2.aruco.CharucoDetector(cb)
    corners, ids, _, _ = detector.detectBoard(gray)
    if corners is None or ids is None or len(ids) < min_corners:
        return None
    ids = ids.reshape(-1).astype(np.int64)
    if cb.checkCharucoCornersCollinear(ids.astype(np.int32).reshape(-1, 1)):
        return None
    obj = np.asarray(cb.getChessboardCorners(), dtype=np.float64).reshape(-1, 3)[ids]
    return corners.reshape(-1, 2).astype(np.float64), ids, obj


def detect_board(image, board: BoardSpec, *, name: str | None = None, **chessboard_kw) -> ViewDetection | None:
    """Find ``board`` in one image (path or array); ``None`` if it is not there."""
    if isinstance(image, (str, Path)):
        name = name or Path(image).name
        gray = load_gray(image)
    else:
        gray = _to_gray(image)
    h, w = gray.shape[:2]
    name = name or "<array>"
    if board.kind == "chessboard":
        pts = detect_chessboard(gray, board, **chessboard_kw)
        if pts is None:
            return None
        return ViewDetection(name, (w, h), pts, board.object_points())
    found = detect_charuco(gray, board)
    if found is None:
        return None
    pts, ids, obj = found
    return ViewDetection(name, (w, h), pts, obj, ids)


# ------------------------------------------------------------ calibration
@dataclass(frozen=True)
class ViewError:
    """Per-view reprojection error and pose (board → camera)."""

    name: str
    n_points: int
    rms_px: float
    max_px: float
    rvec: tuple[float, float, float]
    tvec: tuple[float, float, float]


@dataclass(frozen=True)
class CalibrationResult:
    """Intrinsics in OpenCV's model, with the evidence behind them.

    ``rms_px`` is the RMS reprojection error over all corners (OpenCV's
    ``avg_reprojection_error``); ``views`` the per-view errors; ``skipped`` the
    images without a usable board and why.
    """

    image_size: tuple[int, int]
    K: np.ndarray
    dist: np.ndarray
    rms_px: float
    views: tuple[ViewError, ...]
    skipped: tuple[tuple[str, str], ...] = ()
    board: str = ""
    flags: tuple[str, ...] = ()
    std_intrinsics: np.ndarray | None = field(default=None, repr=False)

    @property
    def n_images(self) -> int:
        return len(self.views)

    @property
    def mean_view_rms_px(self) -> float:
        return float(np.mean([v.rms_px for v in self.views]))

    def camera_model(self):
        """This result as ``jawgauge.vision.camera.CameraModel`` (no plane)."""
        return CameraModel(tuple(self.image_size), np.array(self.K), np.array(self.dist), rms_px=float(self.rms_px), n_images=self.n_images)


_FLAG_NAMES = {
    "fix_aspect_ratio": cv2.CALIB_FIX_ASPECT_RATIO,
    "zero_tangent_dist": cv2.CALIB_ZERO_TANGENT_DIST,
    "fix_principal_point": cv2.CALIB_FIX_PRINCIPAL_POINT,
    "fix_k3": cv2.CALIB_FIX_K3,
    "rational_model": cv2.CALIB_RATIONAL_MODEL,
}


def calibrate_detections(
    detections: Sequence[ViewDetection],
    *,
    board: str = "",
    aspect_ratio: float | None = None,
    zero_tangent_dist: bool = False,
    fix_principal_point: bool = False,
    fix_k3: bool = False,
    skipped: Sequence[tuple[str, str]] = (),
    min_views: int = 3,
) -> CalibrationResult:
    """``cv2.calibrateCamera`` on detected views, with per-view errors.

    Parameters
    ----------
    detections : sequence of ViewDetection
        Views of the board, all of the same image size.
    aspect_ratio : float, optional
        As OpenCV's sample ``-a``: fx/fy is held at this value (1.0 for
        square pixels). ``None`` leaves fx and fy free.
    zero_tangent_dist, fix_principal_point, fix_k3 : bool
        The matching OpenCV flags.
    min_views : int
        Fewer usable views than this is an error: the model is not determined.

    Raises
    ------
    ParameterError
        Too few views show the board (parameter ``board``: is it the printed one?).
    InputError
        Views of different image size.
    """
    dets = list(detections)
    if len(dets) < min_views:
        names = ", ".join(n for n, _ in skipped) or "none"
        raise ParameterError(
            "board",
            f"only {len(dets)} image(s) show the board (skipped: {names}); calibration needs at least {min_views}",
            "check that {name} matches the printed board (a chessboard counts inner corners) and add views from several angles",
            path=dets[0].name if dets else (skipped[0][0] if skipped else None),
        )
    size = dets[0].image_size
    for d in dets:
        if d.image_size != size:
            raise InputError(d.name, f"image size {d.image_size[0]}x{d.image_size[1]} differs from {size[0]}x{size[1]} of {dets[0].name}", "calibrate one camera at one resolution at a time")
    flags = 0
    names = []
    K0 = np.eye(3)
    if aspect_ratio is not None:
        flags |= cv2.CALIB_FIX_ASPECT_RATIO
        names.append("fix_aspect_ratio")
        K0[0, 0] = float(aspect_ratio)  # OpenCV reads the ratio fx/fy from the initial matrix
    for on, key in ((zero_tangent_dist, "zero_tangent_dist"), (fix_principal_point, "fix_principal_point"), (fix_k3, "fix_k3")):
        if on:
            flags |= _FLAG_NAMES[key]
            names.append(key)
    obj = [d.object_points.astype(np.float32).reshape(-1, 1, 3) for d in dets]
    img = [d.image_points.astype(np.float32).reshape(-1, 1, 2) for d in dets]
    if fix_principal_point:
        K0[0, 2], K0[1, 2] = (size[0] - 1) / 2.0, (size[1] - 1) / 2.0
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    out = cv2.calibrateCameraExtended(obj, img, size, K0, None, flags=flags, criteria=criteria)
    rms, K, dist, rvecs, tvecs, std_int, _std_ext, _per_view = out
    views = []
    for d, o, ip, rv, tv in zip(dets, obj, img, rvecs, tvecs):
        proj, _ = cv2.projectPoints(o, rv, tv, K, dist)
        e = np.linalg.norm(proj.reshape(-1, 2) - ip.reshape(-1, 2), axis=1)
        views.append(
            ViewError(d.name, int(len(e)), float(np.sqrt(np.mean(e**2))), float(e.max()), tuple(float(x) for x in rv.ravel()), tuple(float(x) for x in tv.ravel()))
        )
    return CalibrationResult(
        image_size=(int(size[0]), int(size[1])),
        K=np.asarray(K, dtype=np.float64),
        dist=np.asarray(dist, dtype=np.float64).ravel(),
        rms_px=float(rms),
        views=tuple(views),
        skipped=tuple(skipped),
        board=board,
        flags=tuple(names),
        std_intrinsics=np.asarray(std_int, dtype=np.float64).ravel(),
    )


def _expand_images(inputs) -> list:
    """Paths (files, or folders of images) and arrays → flat list, sorted within folders."""
    items = []
    for x in inputs:
        if isinstance(x, (str, Path)):
            p = Path(x)
            if p.is_dir():
                files = sorted(q for q in p.iterdir() if q.suffix.lower() in IMAGE_SUFFIXES)
                if not files:
                    raise InputError(p, "the folder holds no images", f"put {', '.join(IMAGE_SUFFIXES[:3])} images of the board in it, or list image files")
                items.extend(files)
            else:
                items.append(p)
        else:
            items.append(np.asarray(x))
    return items


def calibrate_images(
    images,
    board: BoardSpec | str,
    *,
    names: Sequence[str] | None = None,
    aspect_ratio: float | None = None,
    zero_tangent_dist: bool = False,
    fix_principal_point: bool = False,
    fix_k3: bool = False,
    min_views: int = 3,
    show_progress: bool = True,
    **chessboard_kw,
) -> CalibrationResult:
    """Calibrate a camera from images of a board.

    Parameters
    ----------
    images : sequence of path-like or ndarray
        Image files, folders of images, or image arrays.
    board : BoardSpec or str
        The board (see :func:`parse_board`).
    names : sequence of str, optional
        Names for array inputs (default ``view000``...).
    aspect_ratio, zero_tangent_dist, fix_principal_point, fix_k3, min_views
        See :func:`calibrate_detections`.
    **chessboard_kw
        ``subpix_window_px``, ``subpix_max_iter``, ``subpix_eps_px`` for chessboards.

    Returns
    -------
    CalibrationResult
        Views without a board are listed in ``skipped``.

    Examples
    --------
    >>> import numpy as np
    >>> try:
    ...     calibrate_images([np.zeros((48, 64), np.uint8)] * 3, "chessboard:4x3:0.01", show_progress=False)
    ... except Exception as e:
    ...     print(type(e).__name__)
    ParameterError
    """
    if isinstance(board, str):
        board = parse_board(board)
    items = _expand_images(images)
    if not items:
        raise InputError(None, "no images were given", "pass image files or a folder of images of the board")
    dets, skipped = [], []
    for i, item in enumerate(progress(items, desc="corners", unit="img", enabled=None if show_progress else False)):
        if isinstance(item, Path):
            name = str(item)
            det = detect_board(item, board, name=name, **chessboard_kw)
        else:
            name = names[i] if names is not None else f"view{i:03d}"
            det = detect_board(item, board, name=name, **chessboard_kw)
        if det is None:
            what = f"{board.cols}x{board.rows} inner-corner chessboard" if board.kind == "chessboard" else f"ChArUco board {board.spec} (>= 6 corners)"
            skipped.append((name, f"no {what} found"))
        else:
            dets.append(det)
    return calibrate_detections(
        dets,
        board=board.spec,
        aspect_ratio=aspect_ratio,
        zero_tangent_dist=zero_tangent_dist,
        fix_principal_point=fix_principal_point,
        fix_k3=fix_k3,
        skipped=skipped,
        min_views=min_views,
    )


# ------------------------------------------------------------ camera.json
def camera_json(result: CalibrationResult, plane: dict | None = None) -> dict:
    """camera.json content, format ``jawgauge-camera/1`` (docs/camera.md), as a dict.

    Contract keys: ``format``, ``image_size`` [w, h], ``K`` 3×3, ``dist`` (OpenCV
    order k1 k2 p1 p2 k3 ...), ``rms_px``, ``n_images``, optional ``plane``.
    Extra keys: ``board``, ``flags``, ``mean_view_rms_px``, ``views`` (per-view
    errors), ``skipped``.
    """
    out = {
        "format": CAMERA_FORMAT,
        "image_size": [int(result.image_size[0]), int(result.image_size[1])],
        "K": np.asarray(result.K, dtype=float).tolist(),
        "dist": np.asarray(result.dist, dtype=float).ravel().tolist(),
        "rms_px": float(result.rms_px),
        "n_images": int(result.n_images),
    }
    if plane is not None:
        out["plane"] = plane
    out.update(
        {
            "board": result.board,
            "flags": list(result.flags),
            "mean_view_rms_px": result.mean_view_rms_px,
            "views": [{"image": v.name, "n_points": v.n_points, "rms_px": v.rms_px, "max_px": v.max_px} for v in result.views],
            "skipped": [{"image": n, "reason": r} for n, r in result.skipped],
        }
    )
    if result.std_intrinsics is not None:
        s = result.std_intrinsics
        out["std"] = {"fx": float(s[0]), "fy": float(s[1]), "cx": float(s[2]), "cy": float(s[3]), "dist": [float(x) for x in s[4 : 4 + len(result.dist)]]}
    return out


def write_camera_json(path, result: CalibrationResult, plane: dict | None = None) -> Path:
    """Write camera.json (whole or not at all)."""
    return write_json(path, camera_json(result, plane))


# ------------------------------------------------------- synthetic views
def pixel_rays(K, dist, image_size: tuple[int, int], *, supersample: int = 3) -> np.ndarray:
    """Normalised undistorted coordinates of every sub-pixel sample of an image.

    The expensive half of :func:`render_chessboard`, which depends only on the
    camera: compute it once and pass it as ``rays=`` for many views.

    Returns
    -------
    ndarray, shape (h·w·s², 2)
        ``(x/z, y/z)`` of the sample points, row-major over (h, w, s, s).
    """
    w, h = image_size
    s = int(supersample)
    off = (np.arange(s) + 0.5) / s - 0.5
    # sub-pixel sample positions, shape (h, w, s, s)
    uu, vv = np.broadcast_arrays(np.arange(w)[None, :, None, None] + off[None, None, None, :], np.arange(h)[:, None, None, None] + off[None, None, :, None])
    pts = np.stack([uu.ravel(), vv.ravel()], axis=1)
    dist = np.asarray(dist, float).ravel()
    if not np.any(dist):
        hom = np.column_stack([pts, np.ones(len(pts))]) @ np.linalg.inv(np.asarray(K, float)).T
        return hom[:, :2] / hom[:, 2:3]
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)
    return cv2.undistortPoints(pts.reshape(-1, 1, 2), np.asarray(K, float), dist, None, None, None, crit).reshape(-1, 2)


def render_chessboard(
    board: BoardSpec | str,
    K,
    dist,
    rvec,
    tvec,
    image_size: tuple[int, int],
    *,
    supersample: int = 3,
    rays: np.ndarray | None = None,
    dark: float = 30.0,
    light: float = 220.0,
    background: float = 128.0,
    margin_squares: float = 1.0,
) -> np.ndarray:
    """Synthetic grey image of a chessboard seen by a camera with lens distortion.

    Every output sub-pixel is traced back (``cv2.undistortPoints``, iterated to
    convergence) onto the board plane and the board's squares are averaged over
    ``supersample``² sub-pixels per pixel (box-filter anti-aliasing). Used by
    tests and benchmarks to calibrate a known camera.

    Parameters
    ----------
    board : BoardSpec or str
        A chessboard spec; the printed board has one more square than inner
        corners in each direction, plus a light margin of ``margin_squares``.
    K, dist : ndarray
        True camera matrix and OpenCV distortion coefficients.
    rvec, tvec : ndarray
        Board → camera pose (OpenCV board frame: inner corner (i, j) at
        ``(i·square, j·square, 0)``).
    image_size : (int, int)
        ``(width, height)``.
    rays : ndarray, optional
        :func:`pixel_rays` of this camera (same ``supersample``), to render
        many views without undistorting again.

    Returns
    -------
    ndarray of float64, shape (h, w)
        Grey levels (0–255, no noise).

    Examples
    --------
    >>> K = np.array([[500.0, 0, 160], [0, 500, 120], [0, 0, 1]])
    >>> img = render_chessboard("chessboard:5x4:0.01", K, np.zeros(5), np.zeros(3), [-0.02, -0.015, 0.25], (320, 240))
    >>> img.shape, detect_chessboard(img.astype(np.uint8), parse_board("chessboard:5x4:0.01")) is not None
    ((240, 320), True)
    """
    if isinstance(board, str):
        board = parse_board(board)
    if board.kind != "chessboard":
        raise ValueError("render_chessboard draws chessboards only")
    w, h = image_size
    s = int(supersample)
    norm = pixel_rays(K, dist, image_size, supersample=s) if rays is None else rays
    if norm.shape != (w * h * s * s, 2):
        raise ValueError("rays do not match image_size and supersample")
    R = cv2.Rodrigues(np.asarray(rvec, float).reshape(3, 1))[0]
    H = np.column_stack([R[:, 0], R[:, 1], np.asarray(tvec, float).ravel()])
    Hi = np.linalg.inv(H) * np.sign(np.linalg.det(H))  # sign: positive depth in front of the camera
    nx, ny = norm[:, 0], norm[:, 1]
    qz = Hi[2, 0] * nx + Hi[2, 1] * ny + Hi[2, 2]
    in_front = qz > 0
    scale = 1.0 / (np.where(in_front, qz, 1.0) * board.square_m)
    x = (Hi[0, 0] * nx + Hi[0, 1] * ny + Hi[0, 2]) * scale
    y = (Hi[1, 0] * nx + Hi[1, 1] * ny + Hi[1, 2]) * scale
    m = margin_squares
    on_board = in_front & (x >= -1 - m) & (x < board.cols + m) & (y >= -1 - m) & (y < board.rows + m)
    ix = np.floor(np.clip(x, -2 - m, board.cols + m + 1)).astype(np.int64)
    iy = np.floor(np.clip(y, -2 - m, board.rows + m + 1)).astype(np.int64)
    on_squares = (ix >= -1) & (ix < board.cols) & (iy >= -1) & (iy < board.rows)
    black = on_squares & (((ix + iy) & 1) == 0)
    val = np.where(on_board, np.where(black, dark, light), background)
    return val.reshape(h, w, s * s).mean(axis=2)

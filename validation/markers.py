"""ArUco markers rendered at known poses, written apart from :mod:`jawgauge.vision.markers`.

The marker is OpenCV's own (``cv2.aruco.generateImageMarker`` at one pixel per
cell, so each cell's colour is read exactly), printed with a white quiet zone
on a plane whose pose in the camera frame is the truth. Every sub-pixel
sample of the image is traced back onto that plane: undistorted with
``cv2.undistortPoints`` (iterated to convergence), intersected with the plane,
and given the colour of the cell it lands in; a pixel is the mean of its
``supersample``² samples (its whole square's light). Then an optional
Gaussian blur, Gaussian noise, rounding to 8 bit and a JPEG round trip.

Frames and axes (the ones ``cv2.SOLVEPNP_IPPE_SQUARE`` uses): the marker frame
has its origin at the marker's centre, x to the right of the printed marker,
y up, z out of the print (towards a camera that sees it); the corners, in
ArUco's order (top-left, top-right, bottom-right, bottom-left), are
``(-s/2, s/2), (s/2, s/2), (s/2, -s/2), (-s/2, -s/2)``. A pose ``(rvec, tvec)``
maps marker → camera (OpenCV camera axes: x right, y down, z forward), so
``tvec`` is the marker centre in the camera frame.

Only a box around the marker is traced; the rest of the frame is the
background (a flat grey or a photograph).

Examples
--------
>>> K = np.array([[800.0, 0, 319.5], [0, 800, 239.5], [0, 0, 1]])
>>> scene = MarkerScene(size_m=0.04)
>>> img = render_marker(scene, K, None, facing_rvec(10.0, 0.0), [0.0, 0.0, 0.5], (640, 480))
>>> img.shape, int(img[239, 319]) in (scene.dark_dn, scene.light_dn)
((480, 640), True)
>>> det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))
>>> corners, ids, _ = det.detectMarkers(degrade(img))
>>> ids.ravel().tolist()
[0]
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .lossy import jpeg_roundtrip

__all__ = [
    "MarkerScene",
    "marker_corners_m",
    "facing_rvec",
    "rotation_angle_deg",
    "render_marker",
    "degrade",
    "project_corners",
    "render_sequence",
    "PhotoCase",
    "chessboard_cases",
    "board_square",
    "marker_on_photo",
    "photo_blur_px",
    "markers_on_photo",
    "camera_response",
    "edge_corner_sigma_px",
    "neighbour_pull_px",
    "pose_sigma",
]


@dataclass(frozen=True)
class MarkerScene:
    """One printed ArUco marker.

    ``margin_cells`` is the white quiet zone around the black border, in
    cells; grey levels are 8-bit DN.
    """

    dictionary: str = "DICT_4X4_50"
    marker_id: int = 0
    size_m: float = 0.04
    margin_cells: float = 1.0
    dark_dn: int = 20
    light_dn: int = 235
    background_dn: int = 110

    def cells(self) -> np.ndarray:
        """The marker's cells (black border included) as a bool array, True = white."""
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        n = d.markerSize + 2
        img = cv2.aruco.generateImageMarker(d, int(self.marker_id), n, borderBits=1)
        return img > 127


def marker_corners_m(size_m: float) -> np.ndarray:
    """The 4 outer corners in the marker frame, ArUco's order, (4, 3) metres."""
    h = 0.5 * float(size_m)
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def facing_rvec(tilt_x_deg: float = 0.0, tilt_y_deg: float = 0.0, spin_deg: float = 0.0) -> np.ndarray:
    """Rodrigues vector of a marker that faces the camera, then turned.

    The start is a marker seen head-on and upright (marker x → camera x,
    marker y → camera −y, marker z → camera −z); it is turned by ``spin_deg``
    about its own z axis, then tilted by ``tilt_x_deg`` about its x axis and
    ``tilt_y_deg`` about its y axis.
    """
    face = np.diag([1.0, -1.0, -1.0])
    ax, ay, az = (math.radians(v) for v in (tilt_x_deg, tilt_y_deg, spin_deg))
    rx = np.array([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]])
    ry = np.array([[math.cos(ay), 0, math.sin(ay)], [0, 1, 0], [-math.sin(ay), 0, math.cos(ay)]])
    rz = np.array([[math.cos(az), -math.sin(az), 0], [math.sin(az), math.cos(az), 0], [0, 0, 1]])
    return cv2.Rodrigues(face @ rx @ ry @ rz)[0].ravel()


def rotation_angle_deg(rvec_a, rvec_b) -> float:
    """The angle of the rotation between two orientations (degrees, 0–180)."""
    ra = cv2.Rodrigues(np.asarray(rvec_a, float).reshape(3, 1))[0]
    rb = cv2.Rodrigues(np.asarray(rvec_b, float).reshape(3, 1))[0]
    c = (np.trace(ra.T @ rb) - 1.0) / 2.0
    return math.degrees(math.acos(min(1.0, max(-1.0, c))))


def project_corners(size_m: float, K, dist, rvec, tvec) -> np.ndarray:
    """True image positions of the 4 corners (px), ArUco's order, (4, 2)."""
    d = None if dist is None else np.asarray(dist, float)
    img, _ = cv2.projectPoints(marker_corners_m(size_m), np.asarray(rvec, float), np.asarray(tvec, float), np.asarray(K, float), d)
    return img.reshape(4, 2)


def _rays(us, vs, K, dist) -> np.ndarray:
    """Normalised undistorted image coordinates of pixel positions (N, 2)."""
    pts = np.column_stack([us, vs])
    if dist is None or not np.any(np.asarray(dist, float)):
        kinv = np.linalg.inv(np.asarray(K, float))
        h = np.column_stack([pts, np.ones(len(pts))]) @ kinv.T
        return h[:, :2] / h[:, 2:3]
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    return cv2.undistortPoints(pts.reshape(-1, 1, 2), np.asarray(K, float), np.asarray(dist, float), None, None, None, crit).reshape(-1, 2)


def _box(scene: MarkerScene, K, dist, rvec, tvec, size, pad_px: int):
    """Pixel box (x0, y0, x1, y1), exclusive ends, around the printed square with its margin."""
    n = scene.cells().shape[0]
    outer = scene.size_m * (n + 2 * scene.margin_cells) / n
    corners = project_corners(outer, K, dist, rvec, tvec)
    w, h = size
    x0 = int(max(0, math.floor(corners[:, 0].min()) - pad_px))
    y0 = int(max(0, math.floor(corners[:, 1].min()) - pad_px))
    x1 = int(min(w, math.ceil(corners[:, 0].max()) + pad_px + 1))
    y1 = int(min(h, math.ceil(corners[:, 1].max()) + pad_px + 1))
    return x0, y0, x1, y1


def render_marker(scene: MarkerScene, K, dist, rvec, tvec, image_size, *, supersample: int = 4, background=None) -> np.ndarray:
    """A noise-free 8-bit grey image of the marker at pose ``(rvec, tvec)``.

    Parameters
    ----------
    scene : MarkerScene
    K, dist : camera matrix and OpenCV distortion (``None`` for none)
    rvec, tvec : marker → camera pose (Rodrigues vector, metres)
    image_size : (width, height)
    supersample : samples per pixel side
    background : ndarray (h, w), optional
        A grey photograph behind the marker (default: flat ``background_dn``).

    Returns
    -------
    ndarray of uint8, shape (h, w)
    """
    w, h = (int(v) for v in image_size)
    if background is None:
        out = np.full((h, w), float(scene.background_dn))
    else:
        out = np.asarray(background, float).copy()
        if out.shape != (h, w):
            raise ValueError(f"background has shape {out.shape}, expected {(h, w)}")
    R = cv2.Rodrigues(np.asarray(rvec, float).reshape(3, 1))[0]
    t = np.asarray(tvec, float).ravel()
    if R[:, 2] @ t >= 0:
        raise ValueError("the marker faces away from the camera")
    x0, y0, x1, y1 = _box(scene, K, dist, rvec, tvec, (w, h), pad_px=2)
    if x1 <= x0 or y1 <= y0:
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)
    s = int(supersample)
    off = (np.arange(s) + 0.5) / s - 0.5
    vv, uu, sv, su = np.meshgrid(np.arange(y0, y1), np.arange(x0, x1), off, off, indexing="ij")
    norm = _rays((uu + su).ravel(), (vv + sv).ravel(), K, dist)
    # ray (x, y, 1)·λ meets the plane n·(X − t) = 0, n = R[:, 2]
    nrm = R[:, 2]
    lam = (nrm @ t) / (norm @ nrm[:2] + nrm[2])
    pts = np.column_stack([norm * lam[:, None], lam]) - t
    mx, my = pts @ R[:, 0], pts @ R[:, 1]
    cells = scene.cells()
    n = cells.shape[0]
    cell_m = scene.size_m / n
    col = np.floor((mx + 0.5 * scene.size_m) / cell_m)
    row = np.floor((0.5 * scene.size_m - my) / cell_m)
    on_marker = (col >= 0) & (col < n) & (row >= 0) & (row < n) & (lam > 0)
    margin = scene.margin_cells
    on_print = (col >= -margin) & (col < n + margin) & (row >= -margin) & (row < n + margin) & (lam > 0)
    white = np.zeros(col.shape, bool)
    white[on_marker] = cells[row[on_marker].astype(int), col[on_marker].astype(int)]
    bg = np.broadcast_to(out[y0:y1, x0:x1, None, None], vv.shape).ravel()
    val = np.where(on_print, np.where(on_marker & ~white, float(scene.dark_dn), float(scene.light_dn)), bg)
    out[y0:y1, x0:x1] = val.reshape(y1 - y0, x1 - x0, s * s).mean(axis=2)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def degrade(image, *, blur_px: float = 0.0, noise_dn: float = 0.0, jpeg_quality: int | None = None, rng=None) -> np.ndarray:
    """Gaussian blur (σ in px), Gaussian noise (σ in DN), 8-bit rounding, then a JPEG round trip.

    Examples
    --------
    >>> img = np.full((32, 32), 100, np.uint8)
    >>> out = degrade(img, noise_dn=2.0, jpeg_quality=80, rng=np.random.default_rng(1))
    >>> out.dtype, bool(abs(float(out.mean()) - 100) < 1)
    (dtype('uint8'), True)
    """
    img = np.asarray(image, float)
    if blur_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), sigmaX=float(blur_px), sigmaY=float(blur_px), borderType=cv2.BORDER_REPLICATE)
    if noise_dn > 0:
        if rng is None:
            raise ValueError("noise needs a numpy.random.Generator (rng=)")
        img = img + rng.normal(0.0, float(noise_dn), img.shape)
    out = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return out if jpeg_quality is None else jpeg_roundtrip(out, int(jpeg_quality))


def render_sequence(scene: MarkerScene, K, dist, rvecs, tvecs, image_size, *, times_s=None, blur_px: float = 0.0, noise_dn: float = 0.0,
                    jpeg_quality: int | None = None, seed: int = 0, supersample: int = 4, background=None):
    """Frames ``(n, t_s, image)`` of the marker at one pose per frame, each degraded (:func:`degrade`).

    ``times_s`` default ``n / 30``; the noise of every frame comes from one
    ``numpy.random.Generator`` seeded with ``seed``.
    """
    rng = np.random.default_rng(seed)
    rv = np.asarray(rvecs, float).reshape(-1, 3)
    tv = np.asarray(tvecs, float).reshape(-1, 3)
    times = np.arange(len(rv)) / 30.0 if times_s is None else np.asarray(times_s, float)
    for n, (r, t) in enumerate(zip(rv, tv)):
        img = render_marker(scene, K, dist, r, t, image_size, supersample=supersample, background=background)
        yield n, float(times[n]), degrade(img, blur_px=blur_px, noise_dn=noise_dn, jpeg_quality=jpeg_quality, rng=rng)


# ------------------------------------------------------------ real photographs
@dataclass(frozen=True)
class PhotoCase:
    """One of OpenCV's chessboard photographs with its board's pose from all 54 corners (the published intrinsics).

    ``board_rvec``/``board_tvec`` map OpenCV's board frame (inner corner
    (i, j) at ``(i, j, 0)·square``, z into the board) to the camera;
    ``corners_px`` (6, 9, 2) as detected; ``rms_px`` the pose's reprojection RMS.
    """

    name: str
    image: np.ndarray
    K: np.ndarray
    dist: np.ndarray
    board_rvec: np.ndarray
    board_tvec: np.ndarray
    corners_px: np.ndarray
    rms_px: float
    square_m: float = 0.025


def chessboard_cases(folder) -> list[PhotoCase]:
    """Every photograph of ``folder`` (``../shared/data/opencv-chessboard-left``) whose board is found."""
    from pathlib import Path

    from .chessboard import PATTERN, fit_board, load_intrinsics

    folder = Path(folder)
    K, dist = load_intrinsics(folder / "left_intrinsics.yml")
    cols, rows = PATTERN
    obj = np.zeros((rows * cols, 3))
    obj[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * 0.025
    out = []
    for path in sorted(folder.glob("left*.jpg")):
        fit = fit_board(path, K, dist)
        if fit is None:
            continue
        img_pts = fit.corners_px.reshape(-1, 2)
        ok, rvec, tvec = cv2.solvePnP(obj, img_pts, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
        proj, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
        rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img_pts) ** 2, axis=1))))
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        out.append(PhotoCase(path.name, img, K, dist, rvec.ravel(), tvec.ravel(), fit.corners_px, rms))
    return out


def board_square(case: PhotoCase, first=(2, 0), squares: int = 5) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """A square of ``squares`` board squares from inner corner ``first`` (i, j): its 4 detected corners in
    ArUco's order, and the pose of a marker frame on it (centre, z towards the camera) from the whole board.

    Returns ``(corners_px (4, 2), rvec, tvec, side_m)``.
    """
    i0, j0 = first
    k = int(squares)
    idx = [(i0, j0), (i0 + k, j0), (i0 + k, j0 + k), (i0, j0 + k)]  # (-h,-h), (h,-h), (h,h), (-h,h) in the board frame
    corners = np.array([case.corners_px[j, i] for i, j in idx])
    centre = np.array([i0 + 0.5 * k, j0 + 0.5 * k, 0.0]) * case.square_m
    rvec, tvec = _marker_on_board_pose(case, centre)
    return corners, rvec, tvec, k * case.square_m


def _marker_on_board_pose(case: PhotoCase, centre_board_m) -> tuple[np.ndarray, np.ndarray]:
    Rb = cv2.Rodrigues(case.board_rvec.reshape(3, 1))[0]
    Rm = Rb @ np.diag([1.0, -1.0, -1.0])  # marker y = -board y, z out of the board towards the camera
    return cv2.Rodrigues(Rm)[0].ravel(), Rb @ np.asarray(centre_board_m, float) + case.board_tvec


def marker_on_photo(case: PhotoCase, scene: MarkerScene, centre_board_m=(0.1, 0.0625, 0.0), *, supersample: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The marker printed on the board's plane at ``centre_board_m``, rendered into the photograph through
    the real lens (its distortion included): ``(image, rvec, tvec)`` with the pose from the whole board."""
    rvec, tvec = _marker_on_board_pose(case, centre_board_m)
    h, w = case.image.shape
    img = render_marker(scene, case.K, case.dist, rvec, tvec, (w, h), supersample=supersample, background=case.image)
    return img, rvec, tvec


# ------------------------------------------------------------------ bounds
def edge_corner_sigma_px(side_px: float, *, contrast_dn: float, noise_dn: float, blur_px: float, end_share: float = 0.12) -> float:
    """Cramér–Rao bound (per axis) of a corner found as the intersection of two sides' lines.

    Each pixel row a side crosses locates it to ``σx = 1.88·(σ/A)·√σb`` (a
    blurred step, ``σb`` the blur with the pixel's own box added); a line
    through the middle ``L = (1 − 2·end_share)·side`` of the side has an
    offset σ of ``σx/√L`` and a slope σ of ``√12·σx/L^1.5``, so at the corner,
    ``side/2`` from the middle, ``σ⊥ = σx/√L · √(1 + 12·(side/2)²/L²)``. The
    corner's two coordinates are each fixed by one of two nearly
    perpendicular sides.
    """
    sb = math.sqrt(blur_px**2 + 1.0 / 12.0)
    sx = 1.88 * (noise_dn / contrast_dn) * math.sqrt(sb)
    L = (1.0 - 2.0 * end_share) * side_px
    return sx / math.sqrt(L) * math.sqrt(1.0 + 12.0 * (0.5 * side_px) ** 2 / L**2)


def neighbour_pull_px(side_px: float, *, cells: int, blur_px: float, filter_px: float = 1.0) -> float:
    """How far the border's inner edge (the other polarity, one cell inside) pulls the outer edge's gradient peak.

    Two opposite steps ``w`` apart under a Gaussian of ``σe`` move each peak
    away from the other by about ``w·exp(−w²/(2σe²))``; ``w`` is one cell
    (``side / cells``, the border included in ``cells``), ``σe`` the blur, the
    pixel box and the derivative filter together.
    """
    w = side_px / cells
    se2 = blur_px**2 + 1.0 / 12.0 + filter_px**2
    return w * math.exp(-(w * w) / (2.0 * se2))


def pose_sigma(size_m: float, K, rvec, tvec, corner_sigma_px: float) -> tuple[np.ndarray, float]:
    """1-σ of a square marker's position (m, per camera axis) and orientation (deg) from corners of σ per axis.

    The Fisher information of the 8 corner coordinates about the 6 pose
    parameters (``cv2.projectPoints``' Jacobian): ``Cov = σ²·(JᵀJ)⁻¹``.
    """
    _, jac = cv2.projectPoints(marker_corners_m(size_m), np.asarray(rvec, float), np.asarray(tvec, float), np.asarray(K, float), None)
    J = jac[:, :6]
    cov = corner_sigma_px**2 * np.linalg.inv(J.T @ J)
    return np.sqrt(np.diag(cov)[3:]), math.degrees(math.sqrt(np.trace(cov[:3, :3])))


def photo_blur_px(case: PhotoCase, *, half_width_px: float = 5.0) -> float:
    """The photograph's own blur σ (px), from the edge-spread profiles across the board's inner square sides.

    Each side between two neighbouring inner corners separates a black and a
    white square. Across its middle half the image is sampled on lines normal
    to it (bilinear, 0.25 px steps), the mean profile is fitted with a
    blurred step ``a + b·Φ(d/s)`` (a free centre), and the pixel's own width
    (1/12 px² for a box) is taken out of ``s²``. The median over all sides is
    returned. Written apart from ``vision/``: no edge detector of the project.
    """
    from scipy.optimize import curve_fit
    from scipy.special import ndtr

    img = case.image.astype(np.float32)
    grid = case.corners_px.reshape(6, 9, 2).astype(float)
    d = np.arange(-half_width_px, half_width_px + 1e-9, 0.25)
    u = np.linspace(0.25, 0.75, 9)
    sigmas = []
    for a, b in [(grid[r, c], grid[r, c + 1]) for r in range(6) for c in range(8)] + [(grid[r, c], grid[r + 1, c]) for r in range(5) for c in range(9)]:
        along = b - a
        length = float(np.hypot(*along))
        if length < 4 * half_width_px:
            continue
        tangent = along / length
        normal = np.array([-tangent[1], tangent[0]])
        pts = a[None, None, :] + (u[:, None, None] * along[None, None, :]) + d[None, :, None] * normal[None, None, :]
        samples = cv2.remap(img, pts[..., 0].astype(np.float32), pts[..., 1].astype(np.float32), cv2.INTER_LINEAR)
        profile = samples.mean(axis=0)
        lo, hi = float(profile[:4].mean()), float(profile[-4:].mean())
        try:
            (_, _, _, s), _ = curve_fit(lambda x, o, g, c, s: o + g * ndtr((x - c) / s), d, profile, p0=(lo, hi - lo, 0.0, 1.0), maxfev=2000)
        except RuntimeError:
            continue
        if np.isfinite(s) and 0.1 < abs(s) < half_width_px:
            sigmas.append(abs(s))
    if not sigmas:
        raise ValueError(f"{case.name}: no inner square side gave an edge profile")
    s = float(np.median(sigmas))
    return math.sqrt(max(s**2 - 1.0 / 12.0, 0.04))


def markers_on_photo(case: PhotoCase, scenes, centres_board_m, *, blur_px: float, gamma: float = 2.2, noise_dn: float = 1.0,
                     jpeg_quality: int | None = 90, rng=None, supersample: int = 4):
    """Markers printed on the board's plane, composited into the photograph as a camera would see them.

    The photograph is taken back to linear light (``(dn/255)^gamma``), the
    markers are rendered into it through the real lens at the board's pose,
    the whole is blurred by ``blur_px`` (the photograph's own, e.g.
    :func:`photo_blur_px`) in linear light, then encoded again
    (``^(1/gamma)``: the camera's response, which moves every blurred edge
    towards its dark side), given ``noise_dn`` of noise, rounded and JPEG'd.
    ``gamma = 1`` is a linear camera. Returns ``(image, [(rvec, tvec), ...])``.
    """
    h, w = case.image.shape
    lin = 255.0 * (case.image.astype(float) / 255.0) ** gamma
    img = np.clip(np.rint(lin), 0, 255).astype(np.uint8)
    poses = []
    for scene, centre in zip(scenes, centres_board_m):
        rvec, tvec = _marker_on_board_pose(case, centre)
        img = render_marker(scene, case.K, case.dist, rvec, tvec, (w, h), supersample=supersample, background=img)
        poses.append((rvec, tvec))
    return camera_response(img, blur_px=blur_px, gamma=gamma, noise_dn=noise_dn, jpeg_quality=jpeg_quality, rng=rng), poses


def camera_response(linear, *, blur_px: float, gamma: float = 2.2, noise_dn: float = 0.0, jpeg_quality: int | None = None, rng=None) -> np.ndarray:
    """What a camera makes of a scene in linear light (0–255): the optics' Gaussian blur, then its tone curve
    ``255·(v/255)^(1/gamma)``, then noise, 8-bit rounding and JPEG (:func:`degrade`). ``gamma = 1``: a linear camera.

    Examples
    --------
    >>> step = np.zeros((8, 40)); step[:, 20:] = 255.0
    >>> out = camera_response(step, blur_px=1.5, gamma=2.2).astype(float)
    >>> bool(out[4, 19] > 127)   # the 50 % point of the encoded edge lies inside the dark side
    True
    """
    out = np.asarray(linear, float)
    if blur_px > 0:
        out = cv2.GaussianBlur(out, (0, 0), sigmaX=float(blur_px), sigmaY=float(blur_px), borderType=cv2.BORDER_REPLICATE)
    out = 255.0 * (np.clip(out, 0, 255) / 255.0) ** (1.0 / gamma)
    return degrade(out, noise_dn=noise_dn, jpeg_quality=jpeg_quality, rng=rng)

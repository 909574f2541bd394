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

"""Camera model with OpenCV's conventions, shared by renderer, measurement and calibration.

Frames and axes
---------------
* **Camera frame** (OpenCV): x right, y down, z forward along the optical axis;
  pixel coordinates ``(u, v)`` = (column, row), the centre of the top-left pixel
  is ``(0, 0)``. ``K`` and ``dist`` follow ``cv2.projectPoints`` exactly
  (``dist`` in OpenCV order k1 k2 p1 p2 k3 [k4 k5 k6 [s1..s4 [tx ty]]]).
* **Joint plane frame**: the plane in which the jaw rotates; plane points are
  ``(x, y, 0)`` in metres. ``plane_rvec``/``plane_tvec`` map plane → camera
  (``X_cam = R(plane_rvec) @ X_plane + plane_tvec``), exactly like the pose a
  ``cv2.solvePnP`` of a target lying in the plane returns. The plane's ``z``
  axis must face the camera, so that counter-clockwise in plane coordinates
  (x → y) is counter-clockwise *as seen by the camera*.
* ``plane_rvec = None`` means the plane is parallel to the image:
  it is taken as ``rvec = (pi, 0, 0)``, ``tvec = (0, 0, 1)`` m, i.e. plane x →
  image right, plane y → image **up** (rows go down!), plane origin on the
  optical axis at 1 m. Angles in that plane do not depend on the distance, so
  the 1 m is only a scale for ``image_to_plane`` (its coordinates are then the
  undistorted normalised image coordinates with y flipped).

Angle convention (contract): an angle is measured in the plane from plane x
towards plane y, i.e. counter-clockwise positive as seen by the camera. For an
ideal camera with a fronto-parallel plane a plane direction ``(cos a, sin a)``
appears in the image as ``(du, dv) = (cos a, -sin a)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from jawgauge.io import InputError, read_json, write_json

__all__ = [
    "CAMERA_FORMAT",
    "FRONTO_PARALLEL_RVEC",
    "CameraModel",
    "project_plane_points",
    "image_to_plane",
    "plane_pose",
    "image_angle_deg",
]

CAMERA_FORMAT = "jawgauge-camera/1"
#: plane → camera rotation of a plane parallel to the image with plane y pointing up in the image
FRONTO_PARALLEL_RVEC = (np.pi, 0.0, 0.0)
_VALID_DIST_LENGTHS = (0, 4, 5, 8, 12, 14)


def _frozen_array(a, shape=None, name="array") -> np.ndarray:
    arr = np.array(a, dtype=np.float64, copy=True)
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} holds non-finite values")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class CameraModel:
    """A pinhole camera with OpenCV lens distortion and an optional joint-plane pose.

    Parameters
    ----------
    image_size : (int, int)
        ``(width, height)`` in pixels.
    K : ndarray, shape (3, 3)
        Intrinsic matrix ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` in pixels.
    dist : ndarray, shape (n,)
        Distortion coefficients in OpenCV order (k1 k2 p1 p2 k3 ...); empty or
        zeros for none.
    plane_rvec, plane_tvec : ndarray, shape (3,), optional
        Pose of the joint plane (plane frame → camera frame, Rodrigues vector
        and translation in metres). ``None`` = plane parallel to the image
        (see the module docstring).
    rms_px, n_images : optional
        Calibration quality (reprojection RMS) and the number of images used;
        ``0.0`` / ``0`` for a synthetic camera.

    Examples
    --------
    >>> cam = CameraModel.ideal((640, 480), focal_px=800.0)
    >>> cam.K[0, 2], cam.K[1, 2]
    (np.float64(319.5), np.float64(239.5))
    >>> project_plane_points([[0.0, 0.0]], cam).round(3).tolist()
    [[319.5, 239.5]]
    """

    image_size: tuple[int, int]
    K: np.ndarray
    dist: np.ndarray
    plane_rvec: np.ndarray | None = None
    plane_tvec: np.ndarray | None = None
    rms_px: float | None = None
    n_images: int | None = None

    def __post_init__(self):
        w, h = (int(v) for v in self.image_size)
        if w <= 0 or h <= 0 or tuple(self.image_size) != (w, h):
            raise ValueError(f"image_size must be two positive integers (w, h), got {self.image_size!r}")
        object.__setattr__(self, "image_size", (w, h))
        K = _frozen_array(self.K, (3, 3), "K")
        if K[0, 0] <= 0 or K[1, 1] <= 0 or abs(K[1, 0]) + abs(K[2, 0]) + abs(K[2, 1]) != 0 or K[2, 2] != 1:
            raise ValueError("K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0")
        object.__setattr__(self, "K", K)
        dist = _frozen_array(np.ravel(self.dist), None, "dist")
        if dist.size not in _VALID_DIST_LENGTHS:
            raise ValueError(f"dist must have 0, 4, 5, 8, 12 or 14 coefficients (OpenCV), got {dist.size}")
        object.__setattr__(self, "dist", dist)
        if (self.plane_rvec is None) != (self.plane_tvec is None):
            raise ValueError("give both plane_rvec and plane_tvec, or neither")
        if self.plane_rvec is not None:
            object.__setattr__(self, "plane_rvec", _frozen_array(np.ravel(self.plane_rvec), (3,), "plane_rvec"))
            object.__setattr__(self, "plane_tvec", _frozen_array(np.ravel(self.plane_tvec), (3,), "plane_tvec"))
            R = self.plane_rotation
            t = self.plane_tvec
            # the plane normal (plane z) must face the camera, and the plane must lie in front of it
            if float(R[:, 2] @ t) >= 0:
                raise ValueError("the joint plane's z axis must face the camera (R[:, 2] · tvec < 0); flip the plane pose")
            if t[2] <= 0:
                raise ValueError("the joint plane's origin must lie in front of the camera (tvec z > 0)")

    # ------------------------------------------------------------ constructors
    @classmethod
    def ideal(
        cls,
        image_size: tuple[int, int] = (640, 480),
        focal_px: float = 800.0,
        *,
        principal_px: tuple[float, float] | None = None,
        dist=(),
        plane_rvec=None,
        plane_tvec=None,
    ) -> "CameraModel":
        """A pinhole camera, square pixels, principal point at the image centre.

        By default no distortion and a fronto-parallel plane; ``dist`` and the
        plane pose can be given to build a synthetic non-ideal camera.
        """
        w, h = image_size
        cx, cy = principal_px if principal_px is not None else ((w - 1) / 2.0, (h - 1) / 2.0)
        K = np.array([[focal_px, 0.0, cx], [0.0, focal_px, cy], [0.0, 0.0, 1.0]])
        return cls((w, h), K, np.asarray(dist, dtype=float), plane_rvec, plane_tvec, rms_px=0.0, n_images=0)

    def with_plane(self, rvec, tvec) -> "CameraModel":
        """The same camera with the joint plane at pose ``(rvec, tvec)`` (``None`` to drop it)."""
        return CameraModel(self.image_size, self.K, self.dist, rvec, tvec, self.rms_px, self.n_images)

    # -------------------------------------------------------------- properties
    @property
    def has_distortion(self) -> bool:
        return bool(np.any(self.dist != 0))

    @property
    def effective_plane_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """``(rvec, tvec)`` of the plane; the fronto-parallel 1 m plane when none is set."""
        if self.plane_rvec is None:
            return np.array(FRONTO_PARALLEL_RVEC), np.array([0.0, 0.0, 1.0])
        return np.array(self.plane_rvec), np.array(self.plane_tvec)

    @property
    def plane_rotation(self) -> np.ndarray:
        rvec, _ = self.effective_plane_pose
        return cv2.Rodrigues(rvec.reshape(3, 1))[0]

    @property
    def plane_homography(self) -> np.ndarray:
        """3×3 ``H = [r1 r2 t]``: plane (x, y, 1) in metres → normalised undistorted image point (homogeneous)."""
        R = self.plane_rotation
        _, t = self.effective_plane_pose
        return np.column_stack([R[:, 0], R[:, 1], t])

    # ---------------------------------------------------------------- equality
    def __eq__(self, other) -> bool:
        if not isinstance(other, CameraModel):
            return NotImplemented

        def same(a, b):
            if a is None or b is None:
                return a is None and b is None
            return np.array_equal(a, b)

        return (
            self.image_size == other.image_size
            and same(self.K, other.K)
            and same(self.dist, other.dist)
            and same(self.plane_rvec, other.plane_rvec)
            and same(self.plane_tvec, other.plane_tvec)
            and self.rms_px == other.rms_px
            and self.n_images == other.n_images
        )

    __hash__ = None

    # -------------------------------------------------------------------- JSON
    def to_dict(self) -> dict:
        """Plain data in the ``jawgauge-camera/1`` layout."""
        d = {
            "format": CAMERA_FORMAT,
            "image_size": [int(self.image_size[0]), int(self.image_size[1])],
            "K": self.K.tolist(),
            "dist": self.dist.tolist(),
            "rms_px": None if self.rms_px is None else float(self.rms_px),
            "n_images": None if self.n_images is None else int(self.n_images),
        }
        if self.plane_rvec is not None:
            d["plane"] = {"rvec": self.plane_rvec.tolist(), "tvec": self.plane_tvec.tolist()}
        return d

    def to_json(self, path) -> Path:
        """Write ``camera.json`` (format ``jawgauge-camera/1``) atomically."""
        return write_json(path, self.to_dict())

    @classmethod
    def from_dict(cls, d: dict, path=None) -> "CameraModel":
        """Build from ``jawgauge-camera/1`` plain data; :class:`InputError` names what is wrong."""
        fix_fmt = f'write a camera file with "format": "{CAMERA_FORMAT}" (jawgauge calibrate writes one)'
        if not isinstance(d, dict):
            raise InputError(path, "the camera model is not a JSON object", fix_fmt)
        if d.get("format") != CAMERA_FORMAT:
            raise InputError(path, f"format is {d.get('format')!r}, expected {CAMERA_FORMAT!r}", fix_fmt)
        for key in ("image_size", "K", "dist"):
            if key not in d:
                raise InputError(path, f"the key '{key}' is missing", f"add '{key}' (see the jawgauge-camera/1 format)")

        def numbers(key, value, shape=None):
            try:
                arr = np.array(value, dtype=np.float64)
            except (TypeError, ValueError):
                raise InputError(path, f"'{key}' is not an array of numbers", f"write '{key}' as a JSON array of numbers") from None
            if shape is not None and arr.shape != shape:
                raise InputError(path, f"'{key}' has shape {list(arr.shape)}, expected {list(shape)}", f"write '{key}' with shape {list(shape)}")
            if not np.all(np.isfinite(arr)):
                raise InputError(path, f"'{key}' holds non-finite values", f"write finite numbers in '{key}'")
            return arr

        size = numbers("image_size", d["image_size"], (2,))
        if np.any(size <= 0) or np.any(size != np.round(size)):
            raise InputError(path, f"image_size {d['image_size']} is not two positive integers", "write image_size as [width, height] in pixels")
        K = numbers("K", d["K"], (3, 3))
        dist = numbers("dist", d["dist"])
        if dist.ndim != 1 and dist.size > 0:
            dist = dist.ravel()
        rvec = tvec = None
        if d.get("plane") is not None:
            plane = d["plane"]
            if not isinstance(plane, dict) or "rvec" not in plane or "tvec" not in plane:
                raise InputError(path, "'plane' must be an object with 'rvec' and 'tvec'", "write plane as {\"rvec\": [3 numbers], \"tvec\": [3 numbers] (metres)}")
            rvec = numbers("plane.rvec", plane["rvec"], (3,))
            tvec = numbers("plane.tvec", plane["tvec"], (3,))
        rms = d.get("rms_px")
        n_img = d.get("n_images")
        if rms is not None and (not isinstance(rms, (int, float)) or isinstance(rms, bool) or not np.isfinite(rms) or rms < 0):
            raise InputError(path, f"rms_px {rms!r} is not a non-negative number", "write the reprojection RMS in pixels, or null")
        if n_img is not None and (not isinstance(n_img, int) or isinstance(n_img, bool) or n_img < 0):
            raise InputError(path, f"n_images {n_img!r} is not a non-negative integer", "write the number of calibration images, or null")
        try:
            return cls((int(size[0]), int(size[1])), K, dist, rvec, tvec, None if rms is None else float(rms), n_img)
        except ValueError as exc:
            raise InputError(path, str(exc), "repair the camera model (or recalibrate)") from None

    @classmethod
    def from_json(cls, path) -> "CameraModel":
        """Read ``camera.json`` (format ``jawgauge-camera/1``); bad files raise :class:`InputError`."""
        return cls.from_dict(read_json(path), path=Path(path))


# ----------------------------------------------------------------- geometry
def _as_points(points, name) -> np.ndarray:
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim == 1 and pts.size == 2:
        pts = pts.reshape(1, 2)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"{name} must have shape (N, 2), got {pts.shape}")
    return pts


def project_plane_points(points_plane_m, camera: CameraModel) -> np.ndarray:
    """Joint-plane coordinates (metres) → distorted pixel coordinates.

    Parameters
    ----------
    points_plane_m : array_like, shape (N, 2)
        ``(x, y)`` in the plane frame (y up as seen by the camera).
    camera : CameraModel

    Returns
    -------
    ndarray, shape (N, 2)
        ``(u, v)`` pixel coordinates (column, row) via ``cv2.projectPoints``.

    Examples
    --------
    >>> cam = CameraModel.ideal((640, 480), focal_px=1000.0)
    >>> project_plane_points([[0.001, 0.001]], cam).round(6).tolist()   # 1 mm right and up at 1 m
    [[320.5, 238.5]]
    """
    pts = _as_points(points_plane_m, "points_plane_m")
    if len(pts) == 0:
        return np.empty((0, 2))
    obj = np.column_stack([pts, np.zeros(len(pts))]).reshape(-1, 1, 3)
    rvec, tvec = camera.effective_plane_pose
    img, _ = cv2.projectPoints(obj, rvec.reshape(3, 1), tvec.reshape(3, 1), camera.K, camera.dist if camera.dist.size else None)
    return img.reshape(-1, 2)


def undistort_pixels(points_px, camera: CameraModel) -> np.ndarray:
    """Distorted pixels → normalised undistorted image coordinates ``(x/z, y/z)`` (``cv2.undistortPoints``)."""
    pts = _as_points(points_px, "points_px")
    if len(pts) == 0:
        return np.empty((0, 2))
    if not camera.has_distortion:
        Kinv = np.linalg.inv(camera.K)
        h = np.column_stack([pts, np.ones(len(pts))]) @ Kinv.T
        return h[:, :2] / h[:, 2:3]
    # the default runs 5 fixed iterations, visibly off towards the corners: iterate to convergence
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    out = cv2.undistortPoints(pts.reshape(-1, 1, 2), camera.K, camera.dist, None, None, None, crit)
    return out.reshape(-1, 2)


def image_to_plane(points_px, camera: CameraModel) -> np.ndarray:
    """Distorted pixel coordinates → joint-plane coordinates (metres).

    Undistorts with ``cv2.undistortPoints`` (iterated to convergence) and intersects
    the viewing rays with the joint plane. With no plane pose the plane is the
    fronto-parallel one at 1 m (see the module docstring), so the result is the
    normalised undistorted coordinate with y pointing up.

    Examples
    --------
    >>> cam = CameraModel.ideal((640, 480), focal_px=1000.0)
    >>> image_to_plane([[320.5, 238.5]], cam).round(9).tolist()
    [[0.001, 0.001]]
    """
    norm = undistort_pixels(points_px, camera)
    if len(norm) == 0:
        return np.empty((0, 2))
    Hinv = np.linalg.inv(camera.plane_homography)
    p = np.column_stack([norm, np.ones(len(norm))]) @ Hinv.T
    return p[:, :2] / p[:, 2:3]


def plane_pose(
    camera: CameraModel,
    origin_px: tuple[float, float],
    distance_m: float,
    *,
    tilt_x_deg: float = 0.0,
    tilt_y_deg: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Pose of a joint plane whose origin appears at ``origin_px``, ``distance_m`` from the camera.

    The plane starts fronto-parallel (plane x → image right, plane y → image
    up) and is then tilted by ``tilt_x_deg`` about its own x axis and
    ``tilt_y_deg`` about its own y axis. The origin is placed on the viewing
    ray of ``origin_px`` (through the distortion) at depth ``distance_m``.

    Returns
    -------
    rvec, tvec : ndarray, shape (3,)
        To pass to :meth:`CameraModel.with_plane`.

    Examples
    --------
    >>> cam = CameraModel.ideal((640, 480), focal_px=800.0)
    >>> rvec, tvec = plane_pose(cam, (200.0, 240.0), 0.1, tilt_x_deg=20.0)
    >>> project_plane_points([[0.0, 0.0]], cam.with_plane(rvec, tvec)).round(6).tolist()
    [[200.0, 240.0]]
    """
    R0 = cv2.Rodrigues(np.array(FRONTO_PARALLEL_RVEC).reshape(3, 1))[0]
    ax, ay = np.deg2rad(tilt_x_deg), np.deg2rad(tilt_y_deg)
    Rx = np.array([[1, 0, 0], [0, np.cos(ax), -np.sin(ax)], [0, np.sin(ax), np.cos(ax)]])
    Ry = np.array([[np.cos(ay), 0, np.sin(ay)], [0, 1, 0], [-np.sin(ay), 0, np.cos(ay)]])
    R = R0 @ Rx @ Ry
    ray = undistort_pixels([origin_px], camera)[0]
    tvec = float(distance_m) * np.array([ray[0], ray[1], 1.0])
    rvec = cv2.Rodrigues(R)[0].ravel()
    return rvec, tvec


def image_angle_deg(direction_plane_deg: float, camera: CameraModel, origin_plane_m=(0.0, 0.0), step_m: float = 1e-4) -> float:
    """Image orientation (CCW-positive, y up, degrees in (-180, 180]) of a plane direction at a plane point.

    Projects a short segment ``origin → origin + step·(cos a, sin a)`` and
    returns its orientation in the image with the row axis flipped. Useful
    for the truth of what an uncalibrated measurement sees under tilt and
    distortion.
    """
    a = np.deg2rad(direction_plane_deg)
    o = np.asarray(origin_plane_m, dtype=float)
    pts = np.array([o - 0.5 * step_m * np.array([np.cos(a), np.sin(a)]), o + 0.5 * step_m * np.array([np.cos(a), np.sin(a)])])
    uv = project_plane_points(pts, camera)
    du, dv = uv[1] - uv[0]
    return float(np.rad2deg(np.arctan2(-dv, du)))

"""The joint plane's pose from one image of a flat target laid in it.

A chessboard (or ChArUco board) is laid flat in the jaw's plane of rotation and
photographed once by the calibrated camera. ``solvePnP`` (IPPE for planar
targets, then Levenberg–Marquardt refinement) gives the board's pose. The
``plane`` entry of camera.json follows ``jawgauge.vision.camera``'s convention:
``X_cam = R(rvec)·X_plane + tvec`` with the plane's z axis facing the camera, so
that x → y is counter-clockwise as seen by the camera. OpenCV's board frame
(x along the corner rows, y down the columns, z into the board) is therefore
turned by 180° about its x axis (y → −y, z → −z): the plane's x runs along the
board's first row, its y points the other way from the board's y.

When the target has a thickness, its top surface is not the joint plane:
``offset_m`` moves the plane that far away from the camera along its normal (a
board of thickness d lying on the joint plane takes ``offset_m = d``).

Examples
--------
>>> import numpy as np, cv2
>>> from jawgauge.calibration.intrinsics import parse_board
>>> board = parse_board("chessboard:6x4:0.01")
>>> K = np.array([[600.0, 0, 320], [0, 600, 240], [0, 0, 1]])
>>> rvec, tvec = np.array([0.3, -0.2, 0.1]), np.array([-0.02, -0.015, 0.3])
>>> img, _ = cv2.projectPoints(board.object_points(), rvec, tvec, K, None)
>>> pose = plane_pose_from_points(board.object_points(), img.reshape(-1, 2), K, np.zeros(5))
>>> R_board = cv2.Rodrigues(rvec)[0]
>>> bool(np.allclose(pose.R @ [0.01, 0.02, 0] + pose.tvec, R_board @ [0.01, -0.02, 0] + tvec))
True
>>> bool(pose.normal_cam @ pose.tvec < 0)   # the plane's z faces the camera
True
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from jawgauge.io import InputError, ParameterError

from .intrinsics import BoardSpec, detect_board, load_gray, parse_board

__all__ = ["PlanePose", "plane_pose_from_points", "estimate_plane_pose"]


@dataclass(frozen=True)
class PlanePose:
    """Pose of the joint plane in the camera frame (plane → camera).

    ``tilt_deg`` is the angle between the plane's normal and the optical axis
    (0 when the camera looks straight at the plane).
    """

    rvec: np.ndarray
    tvec: np.ndarray
    rms_px: float
    n_points: int
    offset_m: float = 0.0
    image: str = ""
    board: str = ""

    @property
    def R(self) -> np.ndarray:
        return cv2.Rodrigues(np.asarray(self.rvec, dtype=float).reshape(3, 1))[0]

    @property
    def normal_cam(self) -> np.ndarray:
        """Unit normal of the plane (its z axis) in camera coordinates."""
        return self.R[:, 2].copy()

    @property
    def tilt_deg(self) -> float:
        return float(np.degrees(np.arccos(min(1.0, abs(self.normal_cam[2])))))

    @property
    def distance_m(self) -> float:
        """Distance from the camera centre to the plane along its normal."""
        return float(abs(self.normal_cam @ np.asarray(self.tvec, dtype=float)))

    def to_json(self) -> dict:
        """The ``plane`` entry of camera.json."""
        return {
            "rvec": [float(v) for v in np.ravel(self.rvec)],
            "tvec": [float(v) for v in np.ravel(self.tvec)],
            "convention": "X_cam = R(rvec) @ X_plane + tvec; plane x along the target's first corner row, z towards the camera (jawgauge.vision.camera)",
            "rms_px": float(self.rms_px),
            "n_points": int(self.n_points),
            "offset_m": float(self.offset_m),
            "tilt_deg": self.tilt_deg,
            "distance_m": self.distance_m,
            "image": self.image,
            "board": self.board,
        }


def plane_pose_from_points(object_points, image_points, K, dist, *, offset_m: float = 0.0, image: str = "", board: str = "") -> PlanePose:
    """Plane pose from matched target points (N, 3; z = 0) and image points (N, 2).

    The returned pose maps the joint-plane frame (z facing the camera) into the
    camera frame; see the module docstring for how it relates to the board frame.

    Parameters
    ----------
    object_points : ndarray
        Target points in the target frame (m), all with z = 0.
    image_points : ndarray
        Their positions in the (distorted) image, px.
    K, dist : ndarray
        Camera matrix and OpenCV distortion coefficients.
    offset_m : float
        Shift of the joint plane along the target's normal (the target's thickness).
    """
    obj = np.asarray(object_points, dtype=np.float64).reshape(-1, 3)
    img = np.asarray(image_points, dtype=np.float64).reshape(-1, 2)
    if len(obj) != len(img) or len(obj) < 4:
        raise ValueError("need at least 4 matched points")
    K = np.asarray(K, dtype=np.float64)
    dist = np.asarray(dist, dtype=np.float64).ravel()
    ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise ValueError("solvePnP found no pose")
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, dist, rvec, tvec)
    proj, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
    rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1))))
    R = cv2.Rodrigues(rvec)[0]
    tvec = tvec.ravel()
    if R[:, 2] @ tvec > 0:  # board z points away from the camera: turn the frame so that z faces it
        R = R @ np.diag([1.0, -1.0, -1.0])
    tvec = tvec - R[:, 2] * float(offset_m)  # -z is away from the camera
    rvec_plane = cv2.Rodrigues(R)[0].ravel()
    return PlanePose(rvec_plane, tvec.copy(), rms, int(len(obj)), float(offset_m), image, board)


def estimate_plane_pose(
    image,
    board: BoardSpec | str,
    K,
    dist,
    *,
    offset_m: float = 0.0,
    name: str | None = None,
    subpix_window_px: int | None = None,
) -> PlanePose:
    """Find the target in ``image`` (path or array) and return the joint plane's pose.

    ``subpix_window_px=None`` keeps the corner refinement window inside the
    four squares around each corner (see
    :func:`~jawgauge.calibration.intrinsics.detect_chessboard`). An oblique
    target foreshortens its squares, and OpenCV's fixed 23×23 window then
    reaches the neighbouring squares' edges: on a synthetic target tilted by
    54° it biases the corners by 0.23 px RMS and the plane's tilt by 0.13°,
    against 0.05 px and 0.003° with the window kept inside.

    Raises
    ------
    InputError
        When the image cannot be read.
    ParameterError
        When it holds no ``board`` (the parameter: is it the printed target?).
    """
    if isinstance(board, str):
        board = parse_board(board)
    if isinstance(image, (str, Path)):
        name = name or str(image)
        image = load_gray(image)
    name = name or "<array>"
    kw = {"subpix_window_px": subpix_window_px} if board.kind == "chessboard" else {}
    det = detect_board(image, board, name=name, **kw)
    if det is None:
        raise ParameterError("board", f"no {board.spec} target found in the plane image",
                             "photograph the target flat in the jaw's plane, fully visible, and check {name}", path=name)
    return plane_pose_from_points(det.object_points, det.image_points, K, dist, offset_m=offset_m, image=name, board=board.spec)

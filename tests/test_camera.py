"""Camera model (OpenCV conventions, camera.json) and the camera clock."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from jawgauge.io import InputError
from jawgauge.vision.camera import (
    CameraModel,
    image_angle_deg,
    image_to_plane,
    plane_pose,
    project_plane_points,
)
from jawgauge.vision.render import CameraClock, camera_timestamps

DIST = [-0.25, 0.08, 0.0012, -0.0007, -0.01]


def _tilted():
    cam = CameraModel.ideal((640, 480), focal_px=820.0, dist=DIST)
    rvec, tvec = plane_pose(cam, (250.0, 260.0), 0.12, tilt_x_deg=30.0, tilt_y_deg=-20.0)
    return cam.with_plane(rvec, tvec)


def test_ideal_camera_axes_follow_the_convention():
    cam = CameraModel.ideal((640, 480), focal_px=1000.0)
    px = project_plane_points([[0.0, 0.0], [0.001, 0.0], [0.0, 0.001]], cam)
    assert px[0].tolist() == pytest.approx([319.5, 239.5])
    assert (px[1] - px[0]).tolist() == pytest.approx([1.0, 0.0])  # plane x → image right, 1 mm at 1 m = 1 px
    assert (px[2] - px[0]).tolist() == pytest.approx([0.0, -1.0])  # plane y → image up (rows go down)
    assert image_angle_deg(30.0, cam) == pytest.approx(30.0)  # CCW-positive as seen by the camera
    assert image_angle_deg(-75.0, cam) == pytest.approx(-75.0)


def test_projection_and_back_projection_are_inverse_with_distortion_and_tilt():
    cam = _tilted()
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.02, 0.02, size=(500, 2))
    px = project_plane_points(pts, cam)
    inside = (px[:, 0] > 0) & (px[:, 0] < 639) & (px[:, 1] > 0) & (px[:, 1] < 479)
    assert inside.sum() > 300
    assert np.max(np.abs(image_to_plane(px[inside], cam) - pts[inside])) < 1e-12  # metres
    grid = np.stack(np.meshgrid(np.linspace(0, 639, 33), np.linspace(0, 479, 25)), -1).reshape(-1, 2)
    assert np.max(np.abs(project_plane_points(image_to_plane(grid, cam), cam) - grid)) < 1e-8  # pixels
    # the projection is OpenCV's, with the plane pose as the object pose
    R = cv2.Rodrigues(cam.plane_rvec)[0]
    X = (R @ np.c_[pts, np.zeros(len(pts))].T).T + cam.plane_tvec
    x, y = X[:, 0] / X[:, 2], X[:, 1] / X[:, 2]
    k1, k2, p1, p2, k3 = DIST
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    K = cam.K
    assert np.max(np.abs(np.c_[K[0, 0] * xd + K[0, 2], K[1, 1] * yd + K[1, 2]] - px)) < 1e-9


def test_plane_pose_puts_the_origin_at_the_pixel_and_tilt_changes_image_angles():
    cam = _tilted()
    assert project_plane_points([[0.0, 0.0]], cam)[0].tolist() == pytest.approx([250.0, 260.0], abs=1e-9)
    # a tilted plane foreshortens: image angles differ from plane angles (calibration removes that)
    assert abs(image_angle_deg(45.0, cam) - 45.0) > 1.0
    with pytest.raises(ValueError):  # the plane's normal must face the camera
        CameraModel.ideal().with_plane([0.0, 0.0, 0.0], [0.0, 0.0, 1.0])


def test_camera_json_round_trip(tmp_path):
    cam = _tilted()
    path = cam.to_json(tmp_path / "camera.json")
    back = CameraModel.from_json(path)
    assert back == cam
    d = json.loads(path.read_text())
    assert d["format"] == "jawgauge-camera/1"
    assert d["image_size"] == [640, 480] and len(d["K"]) == 3 and len(d["dist"]) == 5
    assert set(d["plane"]) == {"rvec", "tvec"}
    assert "rms_px" in d and "n_images" in d
    plain = CameraModel.ideal((800, 600), focal_px=900.0)
    plain_back = CameraModel.from_json(plain.to_json(tmp_path / "plain.json"))
    assert plain_back == plain and plain_back.plane_rvec is None and "plane" not in json.loads((tmp_path / "plain.json").read_text())


GOOD = {"format": "jawgauge-camera/1", "image_size": [640, 480], "K": [[800, 0, 320], [0, 800, 240], [0, 0, 1]], "dist": [0, 0, 0, 0, 0], "rms_px": 0.2, "n_images": 12}


@pytest.mark.parametrize(
    "change,needle",
    [
        ({"format": "opencv"}, "format"),
        ({"K": [[800, 0, 320], [0, 800, 240]]}, "'K' has shape"),
        ({"K": [[800, 0, 320], [0, 800, 240], [0, 0, 2]]}, "K must be"),
        ({"dist": [0.1, 0.2, 0.3]}, "coefficients"),
        ({"dist": ["a", 0, 0, 0]}, "not an array of numbers"),
        ({"image_size": [640]}, "image_size"),
        ({"image_size": [640, -480]}, "positive integers"),
        ({"plane": {"rvec": [3.14159, 0, 0]}}, "plane"),
        ({"plane": {"rvec": [0, 0, 0], "tvec": [0, 0, 1]}}, "face the camera"),
        ({"rms_px": -1}, "rms_px"),
        ({"n_images": 2.5}, "n_images"),
    ],
)
def test_bad_camera_json_raises_input_error(tmp_path, change, needle):
    d = dict(GOOD)
    d.update(change)
    p = tmp_path / "camera.json"
    p.write_text(json.dumps(d))
    with pytest.raises(InputError) as exc:
        CameraModel.from_json(p)
    assert needle in str(exc.value) and str(p) in str(exc.value)


def test_bad_camera_json_missing_key_nan_and_syntax(tmp_path):
    p = tmp_path / "camera.json"
    d = dict(GOOD)
    del d["K"]
    p.write_text(json.dumps(d))
    with pytest.raises(InputError, match="'K' is missing"):
        CameraModel.from_json(p)
    p.write_text(json.dumps(GOOD).replace("800, 0, 320", "NaN, 0, 320", 1))
    with pytest.raises(InputError, match="non-finite"):
        CameraModel.from_json(p)
    p.write_text('{"format": "jawgauge-camera/1",\n "K": [1, 2,')
    with pytest.raises(InputError, match="line 2"):
        CameraModel.from_json(p)
    with pytest.raises(InputError, match="does not exist"):
        CameraModel.from_json(tmp_path / "missing.json")


# ------------------------------------------------------------------- clock
def test_clock_offset_and_drift_exact_without_jitter():
    clock = CameraClock(rate_hz=50.0, offset_s=0.137, drift_ppm=250.0, exposure_s=0.004)
    n, t_cam, t_drive = camera_timestamps(10.0, clock, rng=0)
    assert np.array_equal(np.diff(n), np.ones(n.size - 1))  # nothing dropped
    assert np.allclose(t_cam, n / 50.0, rtol=0, atol=1e-15)
    assert np.allclose(t_drive, t_cam * (1 + 250e-6) + 0.137, rtol=0, atol=1e-12)
    assert np.allclose(clock.to_camera(t_drive), t_cam, rtol=0, atol=1e-12)
    # every exposure lies inside the drive recording, and no frame that fits is missing
    assert t_drive[0] - 0.002 >= 0 and t_drive[-1] + 0.002 <= 10.0
    assert clock.to_drive((n[-1] + 1) / 50.0) + 0.002 > 10.0
    assert n[0] == 0


def test_clock_negative_offset_starts_later():
    clock = CameraClock(rate_hz=20.0, offset_s=-0.5, exposure_s=0.01)
    n, t_cam, t_drive = camera_timestamps(2.0, clock)
    assert n[0] == 11  # frame 10 at t_drive = 0.0 would start before the recording
    assert t_drive[0] == pytest.approx(0.05)


def test_clock_jitter_and_drops_statistics_and_seed():
    clock = CameraClock(rate_hz=100.0, offset_s=0.02, drift_ppm=-80.0, jitter_s=2e-4, drop_probability=0.1, exposure_s=0.002)
    n, t_cam, t_drive = camera_timestamps(60.0, clock, rng=np.random.default_rng(3))
    total = 6000  # candidate frames in 60 s at 100 Hz (± the edges)
    dropped = (n[-1] - n[0] + 1) - n.size
    p = 0.1
    assert abs(dropped - p * total) < 5 * math.sqrt(total * p * (1 - p))
    assert np.all(np.diff(n) >= 1) and np.any(np.diff(n) > 1)  # numbers skip where frames were dropped
    resid = t_drive - clock.to_drive(t_cam)
    sd = 2e-4 * (1 - 80e-6)
    assert abs(resid.mean()) < 5 * sd / math.sqrt(n.size)
    assert abs(resid.std() / sd - 1) < 5 * math.sqrt(1 / (2 * n.size))
    again = camera_timestamps(60.0, clock, rng=np.random.default_rng(3))
    other = camera_timestamps(60.0, clock, rng=np.random.default_rng(4))
    assert all(np.array_equal(a, b) for a, b in zip((n, t_cam, t_drive), again))
    assert not np.array_equal(n, other[0])


def test_clock_validation():
    with pytest.raises(ValueError):
        CameraClock(rate_hz=0)
    with pytest.raises(ValueError):
        CameraClock(rate_hz=100.0, exposure_s=0.02)  # longer than a frame
    with pytest.raises(ValueError):
        CameraClock(drop_probability=1.0)

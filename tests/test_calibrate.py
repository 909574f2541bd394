"""Camera calibration (chessboard, ChArUco), camera.json, the joint plane, and `jawgauge calibrate`."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from jawgauge.calibration.intrinsics import (
    calibrate_images,
    camera_json,
    detect_board,
    parse_board,
    pixel_rays,
    render_chessboard,
)
from jawgauge.calibration.plane import estimate_plane_pose, plane_pose_from_points
from jawgauge.cli import main
from jawgauge.io import InputError, ParameterError
from jawgauge.vision.camera import CameraModel, image_to_plane, project_plane_points

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
LEFT = DATA / "opencv-chessboard-left"

# OpenCV's published result for left01..left14 (left_intrinsics.yml, fixed aspect ratio)
PUBLISHED_K = (535.91573396163199, 342.28315473308373, 235.57082909788173)
PUBLISHED_DIST = np.array([-0.26637260909660682, -0.038588898922304653, 0.0017831947042852964, -0.00028122100441115472, 0.23839153080878486])
PUBLISHED_RMS = 0.39259098975581364


def _need_left():
    if not (LEFT / "left01.jpg").is_file():
        pytest.skip(f"OpenCV's sample photos are not at {LEFT} (shared data absent)")
    return sorted(LEFT.glob("left*.jpg"))


# ---------------------------------------------------------------- board spec
@pytest.mark.parametrize(
    "spec, kind, n",
    [("chessboard:9x6:0.025", "chessboard", 54), ("charuco:5x7:0.04:0.02:DICT_6X6_250", "charuco", 24), ("CHESSBOARD:4X3:1e-2", "chessboard", 12)],
)
def test_parse_board_accepts_the_documented_forms(spec, kind, n):
    b = parse_board(spec)
    assert (b.kind, b.n_corners) == (kind, n)
    assert parse_board(b.spec) == b


@pytest.mark.parametrize(
    "spec, words",
    [
        ("chessboard:9x6", "3 ':'-separated"),
        ("chessboard:9-6:0.025", "COLSxROWS"),
        ("chessboard:9x6:abc", "not a number"),
        ("chessboard:9x6:-1", "positive"),
        ("circles:9x6:0.02", "unknown board kind"),
        ("charuco:5x7:0.04:0.05:DICT_6X6_250", "smaller than the square"),
        ("charuco:5x7:0.04:0.02:DICT_NOPE", "unknown ArUco dictionary"),
        ("charuco:30x30:0.04:0.02:DICT_4X4_50", "has only 50"),
    ],
)
def test_parse_board_rejects_bad_specs_with_the_fix(spec, words):
    with pytest.raises(ParameterError) as e:
        parse_board(spec)
    msg = str(e.value)
    assert words in msg and "Fix:" in msg and spec in msg
    # from Python the library's words; the command line's flag only in the front door's wording
    assert e.value.parameter == "board" and "--board" not in msg and f"--board {spec}: " in str(e.value.as_input_error())


# ------------------------------------------------------------- real photos
def test_reproduces_opencv_published_intrinsics_on_its_sample_photos():
    files = _need_left()
    res = calibrate_images(files, "chessboard:9x6:0.025", aspect_ratio=1.0, show_progress=False)
    assert res.n_images == 13 and not res.skipped
    fx, fy, cx, cy = res.K[0, 0], res.K[1, 1], res.K[0, 2], res.K[1, 2]
    assert fx == pytest.approx(fy, rel=1e-12)  # the fixed aspect ratio held
    for got, want in zip((fx, cx, cy), PUBLISHED_K):
        assert got == pytest.approx(want, rel=0.005)  # the 0.5 %
    assert abs(res.rms_px - PUBLISHED_RMS) <= 0.05  # the 0.05 px
    # distortion: compare the models, not the correlated coefficients — the pixel
    # displacement they predict over the image differs by well under the corner noise
    w, h = res.image_size
    grid = np.stack(np.meshgrid(np.linspace(0, w - 1, 17), np.linspace(0, h - 1, 13)), -1).reshape(-1, 1, 2)
    Kp = np.array([[PUBLISHED_K[0], 0, PUBLISHED_K[1]], [0, PUBLISHED_K[0], PUBLISHED_K[2]], [0, 0, 1]])
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    a = cv2.undistortPoints(grid, res.K, res.dist, R=None, P=Kp, criteria=crit).reshape(-1, 2)
    b = cv2.undistortPoints(grid, Kp, PUBLISHED_DIST, R=None, P=Kp, criteria=crit).reshape(-1, 2)
    assert np.max(np.linalg.norm(a - b, axis=1)) < res.rms_px
    # per-view errors combine into the overall RMS
    n = np.array([v.n_points for v in res.views])
    e = np.array([v.rms_px for v in res.views])
    assert np.sqrt(np.sum(n * e**2) / n.sum()) == pytest.approx(res.rms_px, rel=1e-6)


def test_a_view_without_the_board_is_named_and_skipped(tmp_path):
    files = _need_left()[:4]
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((480, 640), 200, np.uint8))
    res = calibrate_images([*files, blank], "chessboard:9x6:0.025", show_progress=False)
    assert res.n_images == 4
    assert [Path(n).name for n, _ in res.skipped] == ["blank.png"]
    assert "9x6" in res.skipped[0][1]


# ------------------------------------------------------- synthetic cameras
W, H = 320, 240
TRUE_K = np.array([[380.0, 0.0, 162.0], [0.0, 381.5, 118.0], [0.0, 0.0, 1.0]])
TRUE_DIST = np.array([-0.18, 0.05, 0.0008, -0.0005, 0.0])
BOARD = "chessboard:7x5:0.01"


def _random_pose(rng, centre, distance_m, tilt_rad):
    rv = np.array([rng.uniform(-tilt_rad, tilt_rad), rng.uniform(-tilt_rad, tilt_rad), rng.uniform(-0.4, 0.4)])
    R = cv2.Rodrigues(rv)[0]
    t = np.array([rng.uniform(-0.01, 0.01), rng.uniform(-0.008, 0.008), distance_m * rng.uniform(0.9, 1.1)]) - R @ centre
    return rv, t


def _chessboard_views(n, seed, noise=1.5):
    """Rendered views of BOARD through the true camera, and the true image corners of each."""
    board = parse_board(BOARD)
    rng = np.random.default_rng(seed)
    rays = pixel_rays(TRUE_K, TRUE_DIST, (W, H), supersample=3)
    centre = np.array([(board.cols - 1) / 2, (board.rows - 1) / 2, 0]) * board.square_m
    views, truth = [], []
    for _ in range(n):
        rv, t = _random_pose(rng, centre, 0.16, 0.6)
        img = render_chessboard(board, TRUE_K, TRUE_DIST, rv, t, (W, H), supersample=3, rays=rays)
        views.append(np.clip(img + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8))
        truth.append(cv2.projectPoints(board.object_points(), rv, t, TRUE_K, TRUE_DIST)[0].reshape(-1, 2))
    return views, truth


def test_recovers_a_known_distorted_camera_from_rendered_chessboards():
    views, truth = _chessboard_views(8, seed=7)
    board = parse_board(BOARD)
    res = calibrate_images(views, board, show_progress=False)
    assert res.n_images == 8
    # how well the corners themselves were found, against the true projections
    errs = []
    for img, tr in zip(views, truth):
        det = detect_board(img, board)
        e = np.linalg.norm(det.image_points - tr, axis=1)
        if np.median(e) > 10:  # findChessboardCorners may start at the other end of the board
            e = np.linalg.norm(det.image_points[::-1] - tr, axis=1)
        errs.append(e)
    corner_rms = float(np.sqrt(np.mean(np.concatenate(errs) ** 2)))
    assert corner_rms < 0.2  # sub-pixel corners
    # the fitted model explains the corners down to their own detection error (no model mismatch)
    assert res.rms_px <= 1.1 * corner_rms
    for k, (i, j) in enumerate(((0, 0), (1, 1), (0, 2), (1, 2))):
        assert abs(res.K[i, j] - TRUE_K[i, j]) < max(5 * res.std_intrinsics[k], 0.005 * TRUE_K[0, 0]), (i, j, res.K[i, j])
    # the fitted model is equivalent to the true one where the board was seen (k3 and the
    # principal point trade off, so compare what they predict): it reproduces the *true*
    # corners, with a pose of its own per view, to within the corners' detection error
    obj = board.object_points()
    res_true = []
    for tr in truth:
        ok, rv, tv = cv2.solvePnP(obj, tr, res.K, res.dist)
        rv, tv = cv2.solvePnPRefineLM(obj, tr, res.K, res.dist, rv, tv)
        res_true.append(np.linalg.norm(cv2.projectPoints(obj, rv, tv, res.K, res.dist)[0].reshape(-1, 2) - tr, axis=1))
    assert float(np.sqrt(np.mean(np.concatenate(res_true) ** 2))) < corner_rms
    # CameraModel round trip through camera.json
    cam = CameraModel.from_dict(camera_json(res))
    assert np.allclose(cam.K, res.K) and cam.n_images == 8


def _charuco_views(board, K, n, seed):
    """Warp OpenCV's own board image by known homographies K [r1 r2 t] S (pinhole, no distortion)."""
    cb = board.charuco_board()
    px = 60  # board image pixels per square
    tex = cb.generateImage((board.cols * px, board.rows * px), marginSize=0, borderBits=1)
    m = board.square_m / px
    S = np.array([[m, 0, 0.5 * m], [0, m, 0.5 * m], [0, 0, 1]])  # texture pixel centre → board metres
    A = np.array([[2, 0, 0.5], [0, 2, 0.5], [0, 0, 1]])  # render at 2x, then area-average down
    rng = np.random.default_rng(seed)
    centre = np.array([board.cols / 2, board.rows / 2, 0]) * board.square_m
    views = []
    for _ in range(n):
        rv, t = _random_pose(rng, centre, 0.75, 0.5)
        R = cv2.Rodrigues(rv)[0]
        Hm = K @ np.column_stack([R[:, 0], R[:, 1], t]) @ S
        big = cv2.warpPerspective(tex, A @ Hm, (2 * 640, 2 * 480), flags=cv2.INTER_LINEAR, borderValue=128)
        img = cv2.resize(big, (640, 480), interpolation=cv2.INTER_AREA).astype(float)
        views.append(np.clip(img + rng.normal(0, 2.0, img.shape), 0, 255).astype(np.uint8))
    return views


def test_charuco_recovers_known_intrinsics_from_warped_board_images():
    board = parse_board("charuco:5x7:0.04:0.02:DICT_6X6_250")
    K = np.array([[800.0, 0, 330.0], [0, 800.0, 245.0], [0, 0, 1]])
    views = _charuco_views(board, K, 7, seed=1)
    res = calibrate_images(views, board, zero_tangent_dist=True, fix_k3=True, show_progress=False)
    assert res.n_images == 7 and all(v.n_points >= 20 for v in res.views)
    assert res.rms_px < 0.15
    std = res.std_intrinsics
    for k, (i, j) in enumerate(((0, 0), (1, 1), (0, 2), (1, 2))):
        # within 5 standard errors, and within the 0.5 % target in any case
        assert abs(res.K[i, j] - K[i, j]) < max(5 * std[k], 1e-9), (i, j, res.K[i, j], std[k])
        assert abs(res.K[i, j] - K[i, j]) < 0.005 * K[0, 0]
    # a pinhole camera: where the board was seen the fitted lens model moves points by well
    # under a pixel (k2 alone is poorly determined by views that stay near the centre)
    pts = np.concatenate([detect_board(v, board).image_points for v in views]).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    moved = cv2.undistortPoints(pts, res.K, res.dist, R=None, P=res.K, criteria=crit) - pts
    assert np.max(np.linalg.norm(moved.reshape(-1, 2), axis=1)) < 0.5


def test_too_few_views_is_an_input_error_naming_the_fix():
    with pytest.raises(ParameterError, match="at least 3.*Fix: check that board matches the printed board"):
        calibrate_images([np.full((240, 320), 128, np.uint8)] * 2 + _chessboard_views(1, seed=3)[0], BOARD, show_progress=False)


# --------------------------------------------------------------- the plane
def test_plane_pose_from_a_rendered_target_matches_the_truth_and_maps_angles():
    board = parse_board(BOARD)
    rv = np.array([0.45, -0.25, 0.3])  # a clearly oblique plane
    t = np.array([-0.03, -0.02, 0.14])
    img = render_chessboard(board, TRUE_K, TRUE_DIST, rv, t, (W, H), supersample=3)
    img = np.clip(img + np.random.default_rng(5).normal(0, 1.0, img.shape), 0, 255).astype(np.uint8)
    pose = estimate_plane_pose(img, board, TRUE_K, TRUE_DIST)
    R = cv2.Rodrigues(rv)[0]
    # the plane frame is the board frame turned about x (y -> -y) with z facing the camera
    assert pose.normal_cam @ pose.tvec < 0
    for p in ([0, 0, 0], [0.06, 0, 0], [0, 0.04, 0], [0.06, 0.04, 0]):
        p = np.array(p, float)
        want = R @ (p * [1, -1, 1]) + t
        assert np.linalg.norm(pose.R @ p + pose.tvec - want) < 2e-4  # 0.2 mm at 14 cm
    assert pose.tilt_deg == pytest.approx(np.degrees(np.arccos(abs(R[2, 2]))), abs=0.5)
    # with the shared camera model a 30 deg direction in the plane comes back as 30 deg
    cam = CameraModel((W, H), TRUE_K, TRUE_DIST, pose.rvec, pose.tvec)
    ends = np.array([[0.02, -0.02], [0.02 + 0.03 * np.cos(np.radians(30)), -0.02 + 0.03 * np.sin(np.radians(30))]])
    back = image_to_plane(project_plane_points(ends, cam), cam)
    d = back[1] - back[0]
    assert np.degrees(np.arctan2(d[1], d[0])) == pytest.approx(30.0, abs=1e-6)


def test_plane_offset_moves_the_plane_away_from_the_camera():
    board = parse_board("chessboard:6x4:0.01")
    K = np.array([[600.0, 0, 320], [0, 600, 240], [0, 0, 1]])
    rv, t = np.array([0.2, 0.1, 0.0]), np.array([-0.02, -0.015, 0.3])
    img, _ = cv2.projectPoints(board.object_points(), rv, t, K, None)
    p0 = plane_pose_from_points(board.object_points(), img.reshape(-1, 2), K, np.zeros(5))
    p1 = plane_pose_from_points(board.object_points(), img.reshape(-1, 2), K, np.zeros(5), offset_m=0.003)
    assert p1.distance_m - p0.distance_m == pytest.approx(0.003, abs=1e-9)


# ------------------------------------------------------------------- CLI
def test_cli_calibrate_writes_camera_json_with_plane(tmp_path, capsys):
    files = _need_left()
    out = tmp_path / "camera.json"
    rc = main(["calibrate", str(LEFT), "--board", "chessboard:9x6:0.025", "--fix-aspect-ratio", "--out", str(out), "--plane-image", str(files[0])])
    assert rc == 0
    line = capsys.readouterr().out.strip().splitlines()
    assert len(line) == 1 and line[0].startswith("calibrate: 13 of 13 images")
    d = json.loads(out.read_text())
    assert d["format"] == "jawgauge-camera/1" and d["image_size"] == [640, 480] and d["n_images"] == 13
    assert np.shape(d["K"]) == (3, 3) and len(d["dist"]) == 5 and len(d["views"]) == 13
    assert abs(d["rms_px"] - PUBLISHED_RMS) <= 0.05
    cam = CameraModel.from_json(out)
    assert cam.plane_rvec is not None and d["plane"]["rms_px"] < 1.0
    # reuse the intrinsics to store another plane
    out2 = tmp_path / "camera2.json"
    assert main(["calibrate", "--camera", str(out), "--board", "chessboard:9x6:0.025", "--plane-image", str(files[2]), "--out", str(out2)]) == 0
    d2 = json.loads(out2.read_text())
    # a plane image without the target: the library says the parameter, the command its flag
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((480, 640), 128, np.uint8))
    assert main(["calibrate", "--camera", str(out), "--board", "chessboard:9x6:0.025", "--plane-image", str(blank), "--out", str(tmp_path / "c3.json")]) == 2
    err = capsys.readouterr().err
    assert "no chessboard:9x6:0.025 target found in the plane image" in err and "check --plane-board" in err
    with pytest.raises(ParameterError, match="fully visible, and check board$"):
        estimate_plane_pose(str(blank), "chessboard:9x6:0.025", cam.K, cam.dist)
    assert d2["K"] == d["K"] and d2["plane"]["image"] != d["plane"]["image"]


def test_cli_calibrate_bad_input_exits_2_and_names_the_problem(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["calibrate", str(empty), "--board", "chessboard:9x6:0.025", "--out", str(tmp_path / "c.json")]) == 2
    assert "holds no images" in capsys.readouterr().err
    assert main(["calibrate", str(empty), "--board", "chessboard:9x6", "--out", str(tmp_path / "c.json")]) == 2
    err = capsys.readouterr().err
    assert "chessboard:COLSxROWS:SQUARE_M" in err and "--board chessboard:9x6: " in err
    txt = tmp_path / "notes.png"
    txt.write_text("not an image")
    assert main(["calibrate", str(txt), "--board", "chessboard:9x6:0.025", "--out", str(tmp_path / "c.json")]) == 2
    assert "notes.png" in capsys.readouterr().err
    assert not (tmp_path / "c.json").exists()


# ------------------------------------------- measure in the calibrated plane
def test_measure_with_the_calibrated_plane_removes_the_tilt_error():
    """End to end with vision's renderer and measure: a 35 deg oblique view with lens distortion."""
    from jawgauge.vision.camera import plane_pose
    from jawgauge.vision.measure import MeasureConfig, measure_image
    from jawgauge.vision.render import RenderConfig, render_frame

    size = (640, 480)
    K = np.array([[820.0, 0.0, 326.5], [0.0, 818.0, 236.0], [0.0, 0.0, 1.0]])
    dist = np.array([-0.28, 0.12, 0.0006, -0.0004, 0.0])
    cam0 = CameraModel(size, K, dist)
    cam_true = cam0.with_plane(*plane_pose(cam0, (200.0, 250.0), 0.045, tilt_x_deg=35.0, tilt_y_deg=17.5))
    rng = np.random.default_rng(11)
    # the plane target: a 1.5 mm chessboard laid in the joint plane (board frame = plane frame turned about x)
    board = parse_board("chessboard:9x6:0.0015")
    Rp, tp = cam_true.plane_rotation, np.asarray(cam_true.plane_tvec)
    Rb = Rp @ np.diag([1.0, -1.0, -1.0])
    img = render_chessboard(board, K, dist, cv2.Rodrigues(Rb)[0].ravel(), Rp @ [0.001, 0.0035, 0.0] + tp, size, supersample=2)
    img = np.clip(img + rng.normal(0, 2.0, img.shape), 0, 255).astype(np.uint8)
    pose = estimate_plane_pose(img, board, K, dist)
    cam_cal = CameraModel(size, K, dist, pose.rvec, pose.tvec)
    truth = np.array([-25.0, 0.0, 25.0])
    frames = [render_frame(float(a), RenderConfig(camera=cam_true), rng=rng) for a in truth]

    def rel_error(camera):
        a = np.array([measure_image(f, MeasureConfig(camera=camera, edge="lower")).angle_deg for f in frames])
        rel = (a - a[0] + 90.0) % 180.0 - 90.0
        return np.max(np.abs(rel - (truth - truth[0])))

    e_none, e_cal, e_true = rel_error(None), rel_error(cam_cal), rel_error(cam_true)
    assert e_none > 1.0  # the oblique view bends a 50 deg sweep by degrees
    # the estimated plane brings the error to within 0.02 deg of the noise floor of the true model
    assert e_cal < e_true + 0.02, (e_none, e_cal, e_true)


def test_cli_calibrate_charuco_folder(tmp_path, capsys):
    board = parse_board("charuco:5x7:0.04:0.02:DICT_6X6_250")
    K = np.array([[800.0, 0, 330.0], [0, 800.0, 245.0], [0, 0, 1]])
    folder = tmp_path / "views"
    folder.mkdir()
    for i, v in enumerate(_charuco_views(board, K, 6, seed=2)):
        cv2.imwrite(str(folder / f"view{i:02d}.png"), v)
    cv2.imwrite(str(folder / "empty.png"), np.full((480, 640), 90, np.uint8))
    out = tmp_path / "camera.json"
    assert main(["calibrate", str(folder), "--board", board.spec, "--zero-tangent", "--fix-k3", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith("calibrate: 6 of 7 images") and "empty.png" in captured.err
    d = json.loads(out.read_text())
    assert d["board"] == board.spec and [Path(s["image"]).name for s in d["skipped"]] == ["empty.png"]
    assert abs(d["K"][0][0] - 800.0) < 0.005 * 800.0


def test_charuco_board_in_the_legacy_layout_is_still_found():
    board = parse_board("charuco:6x8:0.04:0.02:DICT_6X6_250")  # even rows: the layouts differ
    legacy = board.charuco_board()
    legacy.setLegacyPattern(True)
    img = legacy.generateImage((6 * 60, 8 * 60), marginSize=40)
    det = detect_board(img, board)
    assert det is not None and len(det.ids) == board.n_corners
    # the corners found are the legacy board's corners, in its own frame
    obj = np.asarray(legacy.getChessboardCorners()).reshape(-1, 3)[det.ids]
    assert np.allclose(det.object_points, obj)

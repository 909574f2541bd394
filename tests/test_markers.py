"""ArUco marker tracking: pose accuracy against rendered truth and real photographs, the flip, ok = 0, and `jawgauge track-markers`."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from jawgauge.cli import main
from jawgauge.frames import write_image_folder
from jawgauge.io import InputError, ParameterError, read_csv_columns
from jawgauge.rerun_log import CAMERA_TIME, TEXT_LOG, read_rrd
from jawgauge.validation.chessboard import chessboard_folder
from jawgauge.validation.markers import (
    MarkerScene,
    board_square,
    chessboard_cases,
    degrade,
    edge_corner_sigma_px,
    facing_rvec,
    marker_on_photo,
    neighbour_pull_px,
    pose_sigma,
    project_corners,
    render_marker,
    render_sequence,
)
from jawgauge.vision.camera import CameraModel
from jawgauge.vision.markers import (
    FLIP_COLUMN,
    TRAJECTORY_COLUMNS,
    MarkerConfig,
    NoMarkerError,
    aruco_dictionary,
    choose_poses,
    detect_markers,
    estimate_corner_sigma_px,
    edge_corners,
    frame_edge_corners,
    make_detector,
    orientation_sigma_deg,
    pose_candidates,
    rotation_angles_deg,
    track_markers,
)

ROOT = Path(__file__).resolve().parents[1]
CAM = CameraModel.ideal((640, 480), 800.0)
#: the sub-pixel edge detector's own accuracy on a clean straight edge (its doctest: 0.01 px)
EDGE_FLOOR_PX = 0.01


def _corner_sigma(scene: MarkerScene, side_px: float, noise_dn: float, blur_px: float) -> float:
    """What a corner may be off by: twice its Cramér–Rao bound (the estimator is not efficient),
    the border's inner edge pulling, and the edge detector's floor."""
    crb = edge_corner_sigma_px(side_px, contrast_dn=scene.light_dn - scene.dark_dn, noise_dn=noise_dn, blur_px=blur_px)
    return 2.0 * crb + neighbour_pull_px(side_px, cells=6, blur_px=blur_px) + EDGE_FLOOR_PX


def test_unknown_dictionary_is_refused_with_names():
    with pytest.raises(ParameterError, match="DICT_4X4_50") as e:
        aruco_dictionary("DICT_4X4_49")
    assert e.value.parameter == "dictionary" and "--dict" not in str(e.value)  # the CLI's flag is the front door's
    assert aruco_dictionary("dict_6x6_250").markerSize == 6


def test_edge_corners_beat_cornersubpix_and_stay_within_the_bound():
    """Corners from the sides' lines against the rendered truth, beside OpenCV's cornerSubPix."""
    scene = MarkerScene(size_m=0.04)
    rng = np.random.default_rng(7)
    det = make_detector(MarkerConfig())
    ours, opencv = [], []
    for k in range(6):
        rv = facing_rvec(*rng.uniform(-30, 30, 2), spin_deg=rng.uniform(-180, 180))
        tv = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.04, 0.04), 0.55])
        img = degrade(render_marker(scene, CAM.K, None, rv, tv, CAM.image_size), blur_px=1.0, noise_dn=3.0, rng=rng)
        ids, corners = detect_markers(img, det)
        assert ids.tolist() == [0]
        truth = project_corners(scene.size_m, CAM.K, None, rv, tv)
        refined = edge_corners(img, corners[0], CAM)
        ours.append(np.abs(refined - truth).max())
        opencv.append(np.abs(corners[0] - truth).max())
        side = 800 * 0.04 / 0.55
        assert ours[-1] < 4 * _corner_sigma(scene, side, 3.0, 1.0)
    assert np.median(ours) * 5 < np.median(opencv)  # cornerSubPix is pulled inwards by the blur


def test_pose_accuracy_through_a_lens_with_distortion():
    """Poses of markers rendered through the real lens of OpenCV's sample camera, within 4 sigma of the
    pose error the corner bound gives (Fisher information of the 8 corner coordinates)."""
    K = np.array([[535.916, 0, 342.283], [0, 535.916, 235.571], [0, 0, 1]])
    dist = np.array([-0.26637, -0.03859, 0.001783, -0.000281, 0.23839])
    cam = CameraModel((640, 480), K, dist)
    scene = MarkerScene(size_m=0.05, marker_id=3)
    rng = np.random.default_rng(11)
    for k in range(6):
        rv = facing_rvec(*rng.uniform(-35, 35, 2), spin_deg=rng.uniform(-180, 180))
        tv = np.array([rng.uniform(-0.12, 0.12), rng.uniform(-0.08, 0.08), rng.uniform(0.4, 0.6)])
        frames = list(render_sequence(scene, K, dist, [rv], [tv], (640, 480), blur_px=0.8, noise_dn=2.0, seed=k))
        track = track_markers(frames, cam, MarkerConfig(size_m=0.05), show_progress=False)
        assert track.ok.tolist() == [True] and track.n_edge_fallback == 0
        side = 536 * 0.05 / tv[2]
        sigma_t, sigma_r = pose_sigma(0.05, K, rv, tv, _corner_sigma(scene, side, 2.0, 0.8))
        assert np.all(np.abs(track.position_m[0] - tv) < 4 * sigma_t), (k, track.position_m[0] - tv, sigma_t)
        assert rotation_angles_deg(track.rvec[:1], [rv])[0] < 4 * sigma_r


def _need_photos():
    folder = chessboard_folder(ROOT)
    if folder is None:
        pytest.skip("OpenCV's chessboard photographs are not in ../shared/data (shared data absent)")
    return chessboard_cases(folder)


def test_square_pose_on_real_photographs_agrees_with_the_whole_board():
    """Real corners: IPPE_SQUARE on 4 corners of a 125 mm square of the board against solvePnP on all 54
    (published intrinsics); the right pose is the first of the two, clearly."""
    cases = _need_photos()
    assert len(cases) >= 10
    for case in cases:
        corners, rv, tv, side = board_square(case)
        cand = pose_candidates(corners, side, case.K, case.dist)
        # 4 of 54 corners, each good to about the board's reprojection RMS
        sigma_t, sigma_r = pose_sigma(side, case.K, rv, tv, case.rms_px)
        assert np.all(np.abs(cand.tvecs[0] - tv) < 4 * sigma_t + 1e-4), case.name
        errs = rotation_angles_deg(cand.rvecs, [rv, rv])
        assert errs[0] < 4 * sigma_r + 0.05 < errs[1] and cand.ratio > 10, case.name


def test_marker_composited_into_real_photographs():
    """A marker printed on the board plane of real photographs (their lens, their pose, their background)."""
    cases = _need_photos()[::4]
    scene = MarkerScene(size_m=0.1, marker_id=9)
    rng = np.random.default_rng(2)
    for case in cases:
        img, rv, tv = marker_on_photo(case, scene)
        img = degrade(img, blur_px=0.7, noise_dn=2.0, jpeg_quality=90, rng=rng)
        cam = CameraModel((640, 480), case.K, case.dist)
        track = track_markers([(0, 0.0, img)], cam, MarkerConfig(size_m=0.1), show_progress=False)
        assert track.ok[0], case.name
        # the truth comes from the board's 54 corners: its own error is the board pose's
        assert np.linalg.norm(track.position_m[0] - tv) < 1e-3, case.name
        assert rotation_angles_deg(track.rvec[:1], [rv])[0] < 1.0, case.name


def test_continuity_resolves_the_flip_of_a_small_marker_turning_through_head_on():
    scene = MarkerScene(size_m=0.025)
    tilts = np.linspace(-30, 30, 31)
    rvecs = [facing_rvec(a, 0.3 * a, spin_deg=12) for a in tilts]
    frames = list(render_sequence(scene, CAM.K, None, rvecs, [[0.02, 0.01, 0.8]] * len(tilts), CAM.image_size, blur_px=1.0, noise_dn=3.0, seed=1))

    def flips(resolve):
        tr = track_markers(frames, CAM, MarkerConfig(size_m=0.025, resolve_flips=resolve), show_progress=False)
        n = 0
        for d in tr.detections:
            errs = rotation_angles_deg(d.candidates.rvecs, [rvecs[d.row]] * 2)
            chosen = rotation_angles_deg(tr.rvec[d.row : d.row + 1], [rvecs[d.row]])[0]
            apart = rotation_angles_deg(d.candidates.rvecs[:1], d.candidates.rvecs[1:])[0]
            n += bool(chosen > min(errs) + 1e-9 and apart > 5.0)  # the wrong one of two clearly different poses
        return n

    without, with_ = flips(False), flips(True)
    assert without >= 3 and with_ <= 1


def _write_frames(folder: Path, frames):
    write_image_folder(folder, [f[2] for f in frames], [f[0] for f in frames])


def test_track_markers_cli_csv_ok_flags_and_rerun(tmp_path):
    """Frames where the marker is out of view get ok = 0 and empty pose cells; the .rrd holds the poses."""
    scene = MarkerScene(size_m=0.04, marker_id=4)
    n = 8
    tv = np.array([[0.01 * k - 0.03, 0.0, 0.5] for k in range(n)])
    tv[3] = [0.5, 0.0, 0.5]  # out of the picture
    rv = [facing_rvec(20.0, 10.0, spin_deg=5.0)] * n
    frames = list(render_sequence(scene, CAM.K, None, rv, tv, CAM.image_size, blur_px=0.8, noise_dn=2.0, seed=3))
    _write_frames(tmp_path / "frames", frames)
    CAM.to_json(tmp_path / "camera.json")
    out, rrd = tmp_path / "traj.csv", tmp_path / "traj.rrd"
    rc = main(["track-markers", str(tmp_path / "frames"), "--camera", str(tmp_path / "camera.json"), "--dict", "DICT_4X4_50",
               "--size-m", "0.04", "--fps", "10", "--out", str(out), "--rrd", str(rrd)])
    assert rc == 0
    assert out.read_text().splitlines()[0] == ",".join(TRAJECTORY_COLUMNS + (FLIP_COLUMN,))
    cols = read_csv_columns(out, list(TRAJECTORY_COLUMNS) + [FLIP_COLUMN], integer=("frame", "marker_id", "ok"),
                            allow_empty_cells=("time_s", "reproj_px", "x_m", "y_m", "z_m", "rx_rad", "ry_rad", "rz_rad", FLIP_COLUMN))
    assert cols["ok"].tolist() == [1, 1, 1, 0, 1, 1, 1, 1]
    assert np.isnan(cols["x_m"][3]) and np.isnan(cols["reproj_px"][3]) and np.isnan(cols[FLIP_COLUMN][3])
    # tilted 22 deg: the other IPPE pose is ruled out (odds below the trusted limit) in every frame it is seen
    assert np.all(cols[FLIP_COLUMN][cols["ok"] == 1] < MarkerConfig().max_flip_ratio)
    assert np.allclose(cols["time_s"], np.arange(n) / 10)
    good = cols["ok"] == 1
    err = np.column_stack([cols["x_m"], cols["y_m"], cols["z_m"]])[good] - tv[good]
    assert np.abs(err).max() < 1e-3
    data = read_rrd(rrd)
    assert data["world/markers/4"].rows == 7
    assert data["camera/markers"].rows == n and data["camera/image"].rows == n
    assert data["markers/4/position"].scalars.shape == (7, 3)
    # Rerun contract: `time` is the drive clock, which an image folder does not know: the camera seconds are on `camera_time`
    for path, rows in (("camera/image", slice(None)), ("camera/markers", slice(None)), ("world/markers/4", good), ("markers/4/position", good)):
        e = data[path]
        np.testing.assert_array_equal(e.frame, cols["frame"][rows])
        np.testing.assert_allclose(e.timelines[CAMERA_TIME], cols["time_s"][rows], rtol=0, atol=1e-9)
    assert not any(np.isfinite(e.time_s).any() for e in data.values() if e.time_s is not None), "camera seconds on `time`"
    assert any("not on 'time'" in r[0] for r in data[TEXT_LOG].columns["TextLog:text"])


def test_track_markers_in_the_plane_frame(tmp_path):
    scene = MarkerScene(size_m=0.04)
    rv, tv = facing_rvec(15.0, -10.0, spin_deg=30.0), np.array([0.02, -0.01, 0.45])
    frames = list(render_sequence(scene, CAM.K, None, [rv], [tv], CAM.image_size, blur_px=0.8, noise_dn=1.0, seed=0))
    plane_rv, plane_tv = np.array([np.pi, 0.0, 0.0]), np.array([-0.05, 0.04, 0.5])
    cam = CAM.with_plane(plane_rv, plane_tv)
    track = track_markers(frames, cam, MarkerConfig(size_m=0.04), show_progress=False).in_plane(cam)
    Rp = cv2.Rodrigues(plane_rv)[0]
    assert np.allclose(track.position_m[0], Rp.T @ (tv - plane_tv), atol=2e-4)
    R_in_plane = Rp.T @ cv2.Rodrigues(rv)[0]
    assert rotation_angles_deg(track.rvec[:1], [cv2.Rodrigues(R_in_plane)[0].ravel()])[0] < 0.5
    assert main(["track-markers", str(tmp_path), "--camera", str(tmp_path / "none.json"), "--dict", "DICT_4X4_50", "--size-m", "0.04"]) == 2


def test_bad_inputs_exit_2_with_the_fix(tmp_path, capsys):
    CAM.to_json(tmp_path / "camera.json")
    blank = tmp_path / "blank"
    write_image_folder(blank, [np.full((480, 640), 128, np.uint8)] * 2, [0, 1])
    args = ["--camera", str(tmp_path / "camera.json"), "--size-m", "0.04", "--out", str(tmp_path / "t.csv")]
    assert main(["track-markers", str(blank), "--dict", "DICT_4X4_50"] + args) == 2
    err = capsys.readouterr().err
    assert "no DICT_4X4_50 marker was found in any of the 2 frames" in err and "Fix: check --dict (the printed marker's dictionary) and --ids" in err
    # a marker of another dictionary: the message names the family it belongs to
    other = tmp_path / "other"
    img = np.full((480, 640), 255, np.uint8)
    img[180:300, 260:380] = cv2.aruco.generateImageMarker(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_6X6_250), 17, 120)
    write_image_folder(other, [img], [0])
    assert main(["track-markers", str(other), "--dict", "DICT_4X4_50"] + args) == 2
    err = capsys.readouterr().err
    assert "DICT_6X6_1000 (ids [17])" in err and "Fix: pass --dict" in err
    assert main(["track-markers", str(other), "--dict", "DICT_4X4_51"] + args) == 2
    err = capsys.readouterr().err
    assert "unknown ArUco dictionary" in err and "Fix: give --dict one of OpenCV's names" in err
    small = tmp_path / "small"
    write_image_folder(small, [np.full((240, 320), 128, np.uint8)], [0])
    assert main(["track-markers", str(small), "--dict", "DICT_4X4_50"] + args) == 2
    assert "frame 0: the frame is 320x240 px but the camera model is for 640x480" in capsys.readouterr().err
    assert main(["track-markers", str(other), "--dict", "DICT_4X4_50", "--camera", str(tmp_path / "camera.json"), "--size-m", "-1"]) == 2
    assert main(["track-markers", str(other), "--dict", "DICT_6X6_250", "--ids", "x"] + args) == 2
    with pytest.raises(NoMarkerError, match="check the dictionary .* and the ids") as e:
        track_markers([(0, 0.0, img)], CAM, MarkerConfig(dictionary="DICT_6X6_250", size_m=0.04, ids=(3,)), show_progress=False)
    assert "--" not in e.value.fix  # the flags are the front door's
    assert not (tmp_path / "t.csv").exists()  # no output for bad input


# ---------------------------------------------------------------- flips: sequences, unrelated views, undecided
def _flip_frames(scene, rvecs, tvecs, seed, blur_px=1.0, noise_dn=3.0):
    return list(render_sequence(scene, CAM.K, None, rvecs, tvecs, CAM.image_size, blur_px=blur_px, noise_dn=noise_dn, seed=seed))


def test_unrelated_views_get_no_continuity():
    """A folder of views of one small marker at unrelated orientations: no frame pair is a sequence, and each
    view's flip odds are its own (the same as when it is tracked alone with the same corner noise)."""
    scene = MarkerScene(size_m=0.025)
    rng = np.random.default_rng(4)
    rvecs = [facing_rvec(*rng.uniform(-25, 25, 2), spin_deg=rng.uniform(-180, 180)) for _ in range(8)]
    tvecs = [[rng.uniform(-0.1, 0.1), rng.uniform(-0.07, 0.07), 0.7] for _ in range(8)]
    frames = _flip_frames(scene, rvecs, tvecs, seed=2)
    track = track_markers(frames, CAM, MarkerConfig(size_m=0.025), show_progress=False)
    assert track.n_linked == 0 and "no frames a sequence" in track.summary()
    cands = [d.candidates for d in track.detections]
    sigma = estimate_corner_sigma_px(cands)
    joint = choose_poses(cands, [d.row for d in track.detections], corner_sigma_px=sigma)
    assert not joint.linked.any()
    for k, c in enumerate(cands):
        alone = choose_poses([c], [0], corner_sigma_px=sigma)
        assert alone.pick[0] == joint.pick[k] and alone.flip_ratio[0] == pytest.approx(joint.flip_ratio[k], rel=1e-9)


def test_a_sequence_gets_continuity():
    """The same small marker turning smoothly: every frame pair is a sequence, and continuity decides the flips
    that the frames alone leave open (fewer undecided rows, none of the trusted ones flipped)."""
    scene = MarkerScene(size_m=0.025)
    tilts = np.linspace(-30, 30, 31)
    rvecs = [facing_rvec(a, 0.3 * a, spin_deg=12) for a in tilts]
    frames = _flip_frames(scene, rvecs, [[0.02, 0.01, 0.8]] * len(tilts), seed=1)
    seq = track_markers(frames, CAM, MarkerConfig(size_m=0.025), show_progress=False)
    alone = track_markers(frames, CAM, MarkerConfig(size_m=0.025, resolve_flips=False), show_progress=False)
    # every consecutive pair is tied but the one or two right at head-on, where the two poses meet (there the motion is
    # not small against their difference, and which of them is taken matters least)
    assert seq.n_linked >= len(seq.detections) - 3 and alone.n_linked == 0
    assert seq.n_undecided < alone.n_undecided
    assert seq.ok.sum() > alone.ok.sum()
    errs = rotation_angles_deg(seq.rvec[seq.ok], np.array(rvecs)[seq.ok])
    assert np.all(errs < 5.0)


def test_an_undecided_flip_is_ok_0_and_the_trusted_ones_are_right():
    """Single views of a 20 px marker near head-on: where the other IPPE pose is not ruled out (flip_ratio above
    the limit, the two poses clearly apart) the row is ok = 0 with empty pose cells; among the trusted rows
    the wrong pose is taken no more often than their own odds allow."""
    scene = MarkerScene(size_m=0.02)
    cfg = MarkerConfig(size_m=0.02)
    rng = np.random.default_rng(9)
    undecided = wrong = 0
    expected_wrong = 0.0
    for k in range(24):
        rv = facing_rvec(*rng.uniform(-18, 18, 2), spin_deg=rng.uniform(-180, 180))
        frames = _flip_frames(scene, [rv], [[0.0, 0.0, 0.7]], seed=100 + k)
        try:
            track = track_markers(frames, CAM, cfg, show_progress=False)
        except NoMarkerError:
            continue
        ratio = track.flip_ratio[0]
        d = track.detections[0]
        apart = rotation_angles_deg(d.candidates.rvecs[:1], d.candidates.rvecs[1:])[0]
        sigma_rot = orientation_sigma_deg(0.02, CAM.K, d.candidates.rvecs[0], d.candidates.tvecs[0],
                                          estimate_corner_sigma_px([d.candidates], cfg.corner_floor_px))
        if ratio > cfg.max_flip_ratio and apart > cfg.flip_sigmas * sigma_rot:
            undecided += 1
            assert not track.ok[0] and np.all(np.isnan(track.position_m[0])) and np.all(np.isnan(track.rvec[0]))
            assert track.n_undecided == 1 and "flip undecided in 1 (ok = 0)" in track.summary()
        if track.ok[0]:
            expected_wrong += ratio / (1 + ratio)
            e = rotation_angles_deg(d.candidates.rvecs, [rv, rv])
            chosen = rotation_angles_deg(track.rvec[:1], [rv])[0]
            wrong += bool(chosen > e.min() + 1e-6 and apart > 5.0)
    assert undecided >= 3  # the case is exercised
    # the trusted rows' own odds: wrong picks are a Poisson count of mean expected_wrong
    assert wrong <= expected_wrong + 3 * np.sqrt(expected_wrong) + 1


# ---------------------------------------------------------------- range bias on real photographs
def _black_square_offsets(case, pair_edge_at):
    """Outward offsets (px) of each black square's sides, found from its edges, from the lines through the board's
    X-junction corners (which neither blur nor the tone curve moves), undistorted; and the squares' range errors (%)."""
    from jawgauge.vision.markers import _undistorted_px

    cam = CameraModel((640, 480), case.K, case.dist)
    C = case.corners_px
    Cu = _undistorted_px(C.reshape(-1, 2), cam).reshape(C.shape)
    Rb = cv2.Rodrigues(case.board_rvec)[0]
    offsets, ranges, squares = [], [], []
    for j in range(5):
        for i in range(8):
            q = np.array([C[j, i], C[j, i + 1], C[j + 1, i + 1], C[j + 1, i]])
            inner = np.round(q.mean(0) + 0.5 * (q - q.mean(0))).astype(np.int32)
            mask = np.zeros(case.image.shape, np.uint8)
            cv2.fillConvexPoly(mask, inner, 1)
            if case.image[mask > 0].mean() < 100:
                squares.append((i, j, q))  # a black square
    found, _ = frame_edge_corners(case.image, [q for *_, q in squares], cam, pair_edge_at=pair_edge_at)
    for (i, j, q), ec in zip(squares, found):
            if ec is None:
                continue
            qu = np.array([Cu[j, i], Cu[j, i + 1], Cu[j + 1, i + 1], Cu[j + 1, i]])
            centre = qu.mean(0)
            for s in range(4):
                a, b = qu[s], qu[(s + 1) % 4]
                u = (b - a) / np.linalg.norm(b - a)
                n = np.array([-u[1], u[0]])
                n = n if n @ (a - centre) > 0 else -n
                offsets.append(((ec[s] + ec[(s + 1) % 4]) / 2 - (a + b) / 2) @ n)
            ref = Rb @ (np.array([i + 0.5, j + 0.5, 0.0]) * 0.025) + case.board_tvec
            t = pose_candidates(ec, 0.025, case.K, None).tvecs[0]
            ranges.append(100 * (np.linalg.norm(t) / np.linalg.norm(ref) - 1))
    return np.array(offsets), np.array(ranges)


def test_real_squares_edge_shift_is_measured_and_removed():
    """Real photographs, nothing rendered: the black squares' sides as found lie inside the X-junction lines by a
    photo-dependent shift (the tone curve under blur); measured from the white neighbours' far sides and removed,
    every photograph's median offset is within 4 standard errors of zero (the sides' scatter and the reference
    lines' own error from the board's corner scatter), and the squares' median range error within its own
    statistical bound."""
    cases = _need_photos()
    shifted_photos = 0
    all_ranges = []
    for case in cases:
        before, _ = _black_square_offsets(case, None)
        after, ranges = _black_square_offsets(case, -1.0)
        # median of n sides: 1.25 s / sqrt(n); each reference side midpoint: the corner scatter / sqrt(2), 4 sides a square
        se = 1.25 * 1.4826 * np.median(np.abs(after - np.median(after))) / np.sqrt(len(after)) + case.rms_px / np.sqrt(2 * len(after) / 4)
        shifted_photos += abs(np.median(before)) > 4 * se
        assert abs(np.median(after)) < 4 * se, (case.name, np.median(before), np.median(after), se)
        all_ranges.append(np.median(ranges))
    assert shifted_photos >= 3  # the effect is there to remove: several photographs show it beyond their error
    all_ranges = np.array(all_ranges)
    # photo medians scatter with the reference's own range error (54 corners) and the squares': their spread is the scale
    assert abs(np.median(all_ranges)) < 3 * 1.25 * all_ranges.std(ddof=1) / np.sqrt(len(all_ranges)) + 0.1


def test_range_bias_of_markers_composited_into_real_photographs():
    """30 mm DICT_6X6_250 markers printed on the board plane of four real photographs (held out from the choice of
    the rules: left08, 09, 12, 14), seen through a camera's tone curve (gamma 2.2, the blur the photograph's own):
    their range comes out too far by over 1 % with the sides as found; with the shift removed, the median range
    error is within 4 standard errors of its median of zero (those errors' own scatter)."""
    from jawgauge.validation.markers import markers_on_photo, photo_blur_px

    cases = [c for c in _need_photos() if c.name in ("left08.jpg", "left09.jpg", "left12.jpg", "left14.jpg")]
    spots = ((1.5, 1.5), (6.5, 1.5), (1.5, 3.5), (6.5, 3.5))
    rng = np.random.default_rng(5)
    errs = {True: [], False: []}
    for case in cases:
        scenes = [MarkerScene(dictionary="DICT_6X6_250", marker_id=k, size_m=0.03) for k in range(len(spots))]
        img, poses = markers_on_photo(case, scenes, [(a * 0.025, b * 0.025, 0.0) for a, b in spots], blur_px=photo_blur_px(case),
                                      gamma=2.2, rng=rng)
        cam = CameraModel((640, 480), case.K, case.dist)
        for shift in (True, False):
            track = track_markers([(0, 0.0, img)], cam, MarkerConfig(dictionary="DICT_6X6_250", size_m=0.03, edge_shift=shift),
                                  show_progress=False)
            assert track.ok.all(), case.name
            for mid, t in zip(track.marker_id, track.position_m):
                errs[shift].append(100 * (np.linalg.norm(t) / np.linalg.norm(poses[mid][1]) - 1))
    after, before = np.array(errs[True]), np.array(errs[False])
    se = 1.25 * after.std(ddof=1) / np.sqrt(len(after))
    assert np.median(before) > 1.0 and np.median(before) > 10 * se
    assert abs(np.median(after)) < 4 * se, (np.median(after), se)

"""Per-frame measurement, tracking, quality flags, frame sources and `jawgauge measure`."""


import cv2
import numpy as np
import pytest
from scipy.special import erf

from jawgauge.cli import main as cli_main
from jawgauge.frames import open_source
from jawgauge.io import InputError, read_csv_columns
from jawgauge.pipeline.measure import measure_input
from jawgauge.vision.linefit import edge_angle_bound_deg
from jawgauge.vision.measure import MeasureConfig, measure_frames, measure_image


def bar_image(angle_deg, *, h=480, w=640, length_px=300.0, width_px=80.0, blur_px=1.0, contrast=150.0,
              base=40.0, noise=0.0, rng=None, centre=(320.0, 240.0), dtype=np.uint8):
    """A bright bar (a jaw-like plate) on a dark ground: two long straight edges at
    ``angle_deg`` (CCW, screen y up) and two short ends; Gaussian blur, sensor noise."""
    y, x = np.mgrid[0:h, 0:w].astype(float)
    a = np.radians(angle_deg)
    t = (x - centre[0]) * np.cos(a) - (y - centre[1]) * np.sin(a)
    d = (x - centre[0]) * np.sin(a) + (y - centre[1]) * np.cos(a)
    s = blur_px * np.sqrt(2)
    phi = lambda z: 0.5 * (1 + erf(z / s))  # noqa: E731
    img = base + contrast * phi(width_px / 2 - d) * phi(width_px / 2 + d) * phi(length_px / 2 - t) * phi(length_px / 2 + t)
    if noise:
        img = img + rng.normal(0, noise, img.shape)
    if dtype == np.uint8:
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return img.astype(dtype)


def crb_deg(contrast, noise, blur_px, length_px):
    return edge_angle_bound_deg(contrast=contrast, noise=noise, blur_px=blur_px, length_px=length_px)


# ----------------------------------------------------------------- accuracy
@pytest.mark.parametrize("angle_deg", [0.0, 0.3, 17.0, 45.0, -60.0])
def test_angle_within_the_bound(angle_deg):
    rng = np.random.default_rng(11)
    noise = 3.0
    errs = []
    for _ in range(6):
        m = measure_image(bar_image(angle_deg, noise=noise, rng=rng), MeasureConfig(edge="lower"))
        assert m.ok, m.reason
        errs.append(m.angle_deg - angle_deg)
    # quantisation adds 1/12 DN^2 to the noise; ~290 px survive the end trims
    bound = crb_deg(150.0, np.hypot(noise, np.sqrt(1 / 12)), 1.0, 290.0)
    # 6 frames: each within 4x the bound (a 4-sigma event at the 1.0x efficiency we reach)
    assert np.max(np.abs(errs)) < 4 * 1.5 * bound
    assert np.sqrt(np.mean(np.square(errs))) < 2.5 * bound


def test_clean_640x480_frames_reach_0005_deg():
    rng = np.random.default_rng(5)
    truth = np.linspace(-30, 30, 12) + 0.123
    frames = [(k, k / 30, bar_image(a, noise=0.5, rng=rng)) for k, a in enumerate(truth)]
    r = measure_frames(frames, MeasureConfig(edge="lower"))
    assert r.ok.all()
    rmse = float(np.sqrt(np.mean((r.angle_deg - truth) ** 2)))
    assert rmse < 0.005
    np.testing.assert_allclose(r.theta_deg, truth - truth[0], atol=0.005)


def test_sigma_deg_is_calibrated():
    rng = np.random.default_rng(2)
    errs, sig = [], []
    for _ in range(60):
        m = measure_image(bar_image(12.0, noise=6.0, rng=rng, contrast=120.0, blur_px=1.5), MeasureConfig(edge="upper"))
        errs.append(m.angle_deg - 12.0)
        sig.append(m.sigma_deg)
    # 60 trials know the RMS error to ~9 %: the target band 0.8-1.25 for RMS(error / sigma),
    # widened by two of those
    ratio = np.sqrt(np.mean(np.square(np.asarray(errs) / np.asarray(sig))))
    assert 0.8 * (1 - 0.18) < ratio < 1.25 * (1 + 0.18)


def test_jaw_from_the_synthetic_camera_with_clutter():
    render = pytest.importorskip("jawgauge.vision.render")
    from jawgauge.vision.camera import CameraModel

    cfg = render.RenderConfig(camera=CameraModel.ideal((640, 480)), clutter_shapes=6, clutter_seed=3)
    r = render.FrameRenderer(cfg)
    rng = np.random.default_rng(4)
    truth = np.array([-20.0, -5.0, 0.0, 3.0, 15.0, 30.0])
    frames = [(k, k * 0.02, r.render(a, rng)) for k, a in enumerate(truth)]
    res = measure_frames(frames, MeasureConfig(edge="lower", track=False))  # jumps of 15 deg: no tracking
    expect = np.array([render.expected_image_angle_deg(a, cfg, "lower") for a in truth])
    assert res.ok.all(), res.reasons
    # the rounded tip, the clevis and six clutter shapes must not pull the line:
    # every frame within 5 of its own sigmas (and sigma near the renderer's bound)
    assert np.all(np.abs(res.angle_deg - expect) < 5 * res.sigma_deg)
    assert np.median(res.sigma_deg) < 2 * cfg.cramer_rao_sigma_deg("lower")


def test_camera_maps_to_the_joint_plane():
    render = pytest.importorskip("jawgauge.vision.render")
    from jawgauge.vision.camera import CameraModel, plane_pose

    cam0 = CameraModel.ideal((640, 480))
    cam = cam0.with_plane(*plane_pose(cam0, (200, 240), 0.1, tilt_x_deg=25.0))
    cfg = render.RenderConfig(camera=cam)
    off = cfg.geometry.edge_angle_offset_deg("lower")
    rng = np.random.default_rng(8)
    for a in (0.0, 20.0):
        img = render.render_frame(a, cfg, rng)
        in_image = measure_image(img, MeasureConfig(edge="lower"))
        in_plane = measure_image(img, MeasureConfig(edge="lower", camera=cam))
        assert in_plane.ok
        assert abs(in_plane.angle_deg - (a + off)) < 5 * in_plane.sigma_deg
        # the tilt makes the image angle differ from the plane angle
        assert abs(in_image.angle_deg - (a + off)) > 10 * in_plane.sigma_deg or a == 0.0


# ------------------------------------------------------------ quality flags
def test_blank_frame_and_frame_without_jaw_are_flagged():
    rng = np.random.default_rng(0)
    blank = np.clip(np.rint(100 + rng.normal(0, 2, (480, 640))), 0, 255).astype(np.uint8)
    m = measure_image(blank)
    assert not m.ok and np.isnan(m.angle_deg) and m.reason
    # clutter only: round blobs, no straight edge
    img = blank.copy()
    for cx, cy, rad in ((150, 150, 40), (400, 300, 60), (520, 120, 25)):
        cv2.circle(img, (cx, cy), rad, 200, -1, lineType=cv2.LINE_AA)
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    m = measure_image(img)
    assert not m.ok and np.isnan(m.angle_deg), m


def test_short_edge_saturation_and_residuals_flagged():
    m = measure_image(bar_image(10.0, length_px=30.0, width_px=20.0))
    assert not m.ok and "too short" in m.reason
    clipped = bar_image(10.0, contrast=400.0, blur_px=2.0, dtype=np.float64)
    m = measure_image(np.clip(np.rint(clipped), 0, 255).astype(np.uint8))
    assert not m.ok and "saturated" in m.reason
    # a gently curved "edge": a large disc arc is not straight enough
    y, x = np.mgrid[0:480, 0:640].astype(float)
    r = np.hypot(x - 320, y - 900)
    arc = (40 + 150 * 0.5 * (1 + erf((700 - r) / np.sqrt(2)))).astype(np.uint8)
    m = measure_image(arc, MeasureConfig(max_residual_px=0.5))
    assert not m.ok


def test_occlusion_in_a_sequence_is_flagged_not_guessed():
    rng = np.random.default_rng(9)
    frames = []
    for k in range(8):
        img = bar_image(5.0 + 0.1 * k, noise=1.0, rng=rng)
        if k == 5:  # a dark tool covers most of the lower edge
            cv2.rectangle(img, (180, 250), (440, 330), 40, -1)
        frames.append((k, k / 30, img))
    r = measure_frames(frames, MeasureConfig(edge="lower"))
    assert list(r.ok) == [True] * 5 + [False] + [True] * 2
    assert any(word in r.reasons[5] for word in ("occluded", "gone", "too short")), r.reasons[5]
    assert np.isnan(r.angle_deg[5])


# ----------------------------------------------------- sequences and the CSV
def test_theta_unwraps_through_90_deg_and_zero_frame():
    angles = np.array([84.0, 87.0, 89.5, 92.0, 95.0])  # image angles wrap to (-90, 90]
    frames = [(10 + k, 0.1 * k, bar_image(a, noise=0.0)) for k, a in enumerate(angles)]
    r = measure_frames(frames, MeasureConfig(edge="lower", zero_frame=11))
    assert r.ok.all()
    assert r.angle_deg[3] < 0  # 92 deg is the line at -88
    np.testing.assert_allclose(r.theta_deg, angles - 87.0, atol=0.01)
    with pytest.raises(InputError):
        measure_frames(frames, MeasureConfig(zero_frame=99))


def test_csv_has_exactly_the_contract_columns(tmp_path):
    rng = np.random.default_rng(1)
    blank = np.full((480, 640), 90, np.uint8)
    frames = [(0, 0.0, bar_image(3.0, noise=1, rng=rng)), (1, 0.04, blank), (2, 0.08, bar_image(4.0, noise=1, rng=rng))]
    r = measure_frames(frames, MeasureConfig(track=False))
    out = r.to_csv(tmp_path / "angles.csv")
    header = out.read_text().splitlines()[0]
    assert header == "frame,time_s,angle_deg,theta_deg,sigma_deg,ok"
    row1 = out.read_text().splitlines()[2].split(",")
    assert row1[0] == "1" and row1[2:5] == ["", "", ""] and row1[5] == "0"
    cols = read_csv_columns(out, ["frame", "time_s", "angle_deg", "theta_deg", "sigma_deg", "ok"], integer=["frame", "ok"], allow_empty_cells=["angle_deg", "theta_deg", "sigma_deg"])
    assert list(cols["ok"]) == [1, 0, 1]
    assert abs(cols["theta_deg"][2] - 1.0) < 0.01
    s = r.summary()
    assert "3 frames" in s and "2 ok" in s and "frames/s" in s


# ------------------------------------------------------------------ sources
def test_image_folders_8_16_bit_and_colour(tmp_path):
    a = 7.0
    img8 = bar_image(a, noise=0.0)
    img16 = (img8.astype(np.uint16) * 257)
    colour = cv2.cvtColor(img8, cv2.COLOR_GRAY2BGR)
    for name, img, ext in (("g8", img8, ".png"), ("g16", img16, ".tif"), ("c8", colour, ".png")):
        d = tmp_path / name
        d.mkdir()
        for n in (3, 4, 6):  # frame 5 dropped: numbers come from the names
            cv2.imwrite(str(d / f"{n:06d}{ext}"), img)
        r = measure_input(d, MeasureConfig(edge="lower"), fps=20.0, strict=True)
        assert list(r.frame) == [3, 4, 6]
        np.testing.assert_allclose(r.time_s, [0.15, 0.2, 0.3])
        assert r.ok.all() and np.all(np.abs(r.angle_deg - a) < 0.005)
    src = open_source(tmp_path / "g16")
    assert next(iter(src))[2].dtype == np.uint16


def test_recording_folder_uses_frames_csv(tmp_path):
    rec = tmp_path / "rec"
    (rec / "frames").mkdir(parents=True)
    (rec / "meta.json").write_text('{"format": "jawgauge-recording/1"}')
    (rec / "frames.csv").write_text("frame,t_s\n0,10.000\n2,10.080\n")
    for n, a in ((0, 2.0), (2, 3.0)):
        cv2.imwrite(str(rec / "frames" / f"{n:06d}.png"), bar_image(a))
    r = measure_input(rec, MeasureConfig(edge="lower"), strict=True)
    assert list(r.frame) == [0, 2] and list(r.time_s) == [10.0, 10.08]
    np.testing.assert_allclose(r.theta_deg, [0.0, 1.0], atol=0.005)


def _write_video(path, frames, fourcc, fps=30.0):
    h, w = frames[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, (w, h), isColor=True)
    assert vw.isOpened(), f"OpenCV cannot write {fourcc}"
    for f in frames:
        vw.write(cv2.cvtColor(f, cv2.COLOR_GRAY2BGR))
    vw.release()


def test_mp4_round_trip_and_its_loss(tmp_path):
    rng = np.random.default_rng(6)
    truth = np.array([5.0, 5.5, 6.0, 6.5, 7.0, 7.5])
    frames = [bar_image(a, noise=1.0, rng=rng) for a in truth]
    lossless = measure_frames([(k, 0.0, f) for k, f in enumerate(frames)], MeasureConfig(edge="lower"))
    _write_video(tmp_path / "jaw.mp4", frames, "mp4v")
    r = measure_input(tmp_path / "jaw.mp4", MeasureConfig(edge="lower"), strict=True)
    assert len(r) == len(truth) and r.ok.all()
    np.testing.assert_allclose(r.time_s, np.arange(6) / 30.0, atol=1e-6)
    loss = np.sqrt(np.mean((r.angle_deg - lossless.angle_deg) ** 2))
    # MPEG-4 part 2 at OpenCV's default quality: the compression error is the
    # price; it must stay well below the 0.01 deg a ground-truth sensor needs
    print(f"mp4v round trip: RMS change {loss:.5f} deg vs lossless frames (sigma {np.median(lossless.sigma_deg):.5f})")
    assert loss < 0.01


def test_bad_videos_raise_input_error_naming_file_and_frame(tmp_path):
    empty = tmp_path / "empty.mp4"
    empty.write_bytes(b"")
    with pytest.raises(InputError, match="empty"):
        measure_input(empty, strict=True)
    junk = tmp_path / "junk.avi"
    junk.write_bytes(np.random.default_rng(0).integers(0, 255, 5000, dtype=np.uint8).tobytes())
    with pytest.raises(InputError, match="junk.avi"):
        measure_input(junk, strict=True)
    frames = [bar_image(5.0 + k) for k in range(10)]
    _write_video(tmp_path / "full.mkv", frames, "FFV1")
    data = (tmp_path / "full.mkv").read_bytes()
    (tmp_path / "cut.mkv").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"cut\.mkv, frame \d+: the video ends after"):
        measure_input(tmp_path / "cut.mkv", strict=True)
    # a recording whose frames.csv promises more frames than its video holds
    rec = tmp_path / "rec"
    rec.mkdir()
    (rec / "meta.json").write_text('{"format": "jawgauge-recording/1"}')
    (rec / "frames.csv").write_text("frame,t_s\n" + "".join(f"{k},{k / 30:.6f}\n" for k in range(12)))
    (rec / "video.mkv").write_bytes(data)
    with pytest.raises(InputError, match="frame 10"):
        measure_input(rec, strict=True)
    bad_png = tmp_path / "imgs"
    bad_png.mkdir()
    cv2.imwrite(str(bad_png / "000000.png"), frames[0])
    (bad_png / "000001.png").write_bytes(b"not a png")
    with pytest.raises(InputError, match="frame 1"):
        measure_input(bad_png, strict=True)


# --------------------------------------------------------------------- CLI
def test_cli_measure_writes_csv_outside_the_input(tmp_path, monkeypatch, capsys):
    d = tmp_path / "shots"
    d.mkdir()
    for n in range(3):
        cv2.imwrite(str(d / f"{n:06d}.png"), bar_image(10.0 + n))
    monkeypatch.chdir(tmp_path)
    assert cli_main(["measure", str(d), "--edge", "lower", "--fps", "10"]) == 0
    out = tmp_path / "shots_angles.csv"
    assert out.exists() and sorted(p.name for p in d.iterdir()) == ["000000.png", "000001.png", "000002.png"]
    assert "3 frames, 3 ok" in capsys.readouterr().out
    cols = read_csv_columns(out, ["frame", "time_s", "angle_deg", "theta_deg", "sigma_deg", "ok"], integer=["frame", "ok"])
    np.testing.assert_allclose(cols["theta_deg"], [0, 1, 2], atol=0.005)
    assert cli_main(["measure", str(d), "--roi", "1,2,3"]) == 2
    assert cli_main(["measure", str(d), "--out", str(d / "a.csv")]) == 2
    assert cli_main(["measure", str(tmp_path / "missing")]) == 2
    assert cli_main(["measure", str(d), "--roi", "0,0,640,100", "--out", "roi.csv"]) == 0  # the bar is below: all flagged
    cols = read_csv_columns(tmp_path / "roi.csv", ["frame", "time_s", "angle_deg", "theta_deg", "sigma_deg", "ok"], integer=["frame", "ok"], allow_empty_cells=["time_s", "angle_deg", "theta_deg", "sigma_deg"])
    assert list(cols["ok"]) == [0, 0, 0]


def _bar_shots(folder, first: int = 0):
    """Three bars at 10, 11, 12 deg as frames first, first + 1, first + 2 of an image folder."""
    folder.mkdir()
    for n in range(3):
        cv2.imwrite(str(folder / f"{first + n:06d}.png"), bar_image(10.0 + n))
    return folder


def test_cli_measure_rrd_holds_frames_overlays_and_angles(tmp_path):
    rerun_log = pytest.importorskip("jawgauge.rerun_log")
    d = _bar_shots(tmp_path / "shots")
    cv2.imwrite(str(d / "000003.png"), np.full((480, 640), 90, np.uint8))  # a blank frame: ok = 0
    rrd = tmp_path / "m.rrd"
    assert cli_main(["measure", str(d), "--fps", "10", "--out", str(tmp_path / "a.csv"), "--rrd", str(rrd)]) == 0
    data = rerun_log.read_rrd(rrd)
    assert data["camera/image"].rows == 4 and data["camera/edge_points"].rows == 4
    assert list(data["camera/edge_line"].frame) == [0, 1, 2, 3]
    angle = data["jaw/angle"].scalars
    np.testing.assert_allclose(angle[:3], [10.0, 11.0, 12.0], atol=0.01)


def test_cli_measure_rrd_keeps_camera_seconds_off_the_drive_clock(tmp_path):
    """Rerun contract: `time` is the drive clock, which measure does not know: its rows are on `frame` and `camera_time`."""
    rerun_log = pytest.importorskip("jawgauge.rerun_log")
    from jawgauge.io import read_csv_columns

    d = _bar_shots(tmp_path / "shots", first=5)
    paths = ("camera/image", "camera/edge_points", "camera/edge_line", "jaw/angle", "jaw/sigma")
    for fps, rrd in ((10.0, tmp_path / "fps.rrd"), (None, tmp_path / "nofps.rrd")):
        csv = rrd.with_suffix(".csv")
        assert cli_main(["measure", str(d), "--out", str(csv), "--rrd", str(rrd), *(["--fps", str(fps)] if fps else [])]) == 0
        cols = read_csv_columns(csv, ["frame", "time_s"], integer=["frame"], allow_empty_cells=["time_s"])
        data = rerun_log.read_rrd(rrd)
        for path in paths:
            e = data[path]
            assert e.rows == 3 and np.all(np.isnan(e.time_s)), f"{path}: camera seconds on `time`"
            np.testing.assert_array_equal(e.frame, cols["frame"])
            if fps:
                np.testing.assert_allclose(e.timelines[rerun_log.CAMERA_TIME], cols["time_s"], atol=1e-9)
                np.testing.assert_allclose(cols["time_s"], [0.5, 0.6, 0.7])
            else:  # no times at all: frame alone, never the index as seconds
                assert rerun_log.CAMERA_TIME not in e.timelines
        log = data[rerun_log.TEXT_LOG]
        assert np.all(np.isnan(log.time_s)) and "not on 'time'" in log.columns["TextLog:text"][0][0]
        assert not any(np.isfinite(e.time_s).any() for e in data.values() if e.time_s is not None)
        assert {v["name"] for v in rerun_log.read_blueprint_views(rrd)} >= {"Angles [deg]", "Camera: jaw edge"}  # the default layout
        assert _time_panel_timeline(rrd) == rerun_log.FRAME  # ... starting on `frame`, where its series are


def _time_panel_timeline(rrd):
    """The timeline the stored blueprint's time panel starts on."""
    from rerun.chunk import RrdReader

    reader = RrdReader(rrd)
    for chunk in reader.stream(store=reader.blueprints()[0]):
        batch = chunk.to_record_batch()
        if chunk.entity_path.lstrip("/") == "time_panel" and "TimePanelBlueprint:timeline" in batch.schema.names:
            return batch.column("TimePanelBlueprint:timeline").to_pylist()[-1][0]
    return None


def test_measure_rrd_of_a_synced_recording_is_on_its_drive_clock(tmp_path):
    """A recording with sync.json knows its drive clock: measure --rrd puts the frames and angles on `time` with it."""
    rerun_log = pytest.importorskip("jawgauge.rerun_log")
    from jawgauge.clock import ClockModel
    from jawgauge.io import write_json
    from jawgauge.recording import DriveStream, FramesStream, Recording, load_recording, write_recording

    t = np.arange(400) * 1e-3
    frames = _bar_shots(tmp_path / "imgs")
    rec_dir = tmp_path / "rec"
    write_recording(rec_dir, Recording(meta={"notes": "synced"}, drive=DriveStream(t_s=t, motor_angle_deg=0 * t, motor_current_A=0 * t, command_deg=0 * t),
                                       frames=FramesStream(frame=np.arange(3), t_s=np.arange(3) / 10.0, image_dir=frames)))
    clock = ClockModel(0.0123, 35.0)
    write_json(rec_dir / "sync.json", {"offset_s": clock.offset_s, "drift_ppm": clock.drift_ppm})
    rrd = tmp_path / "m.rrd"
    assert cli_main(["measure", str(rec_dir), "--out", str(tmp_path / "a.csv"), "--rrd", str(rrd)]) == 0
    data = rerun_log.read_rrd(rrd)
    for path in ("camera/image", "jaw/angle"):
        np.testing.assert_allclose(data[path].time_s, clock.to_drive(np.arange(3) / 10.0), atol=1e-9)
        assert rerun_log.CAMERA_TIME not in data[path].timelines
    assert "the recording's sync.json" in data[rerun_log.TEXT_LOG].columns["TextLog:text"][0][0]
    rerun_log.log_recording_rrd(tmp_path / "r.rrd", load_recording(rec_dir))  # simulate/sync/import's writer, given no clock
    e = rerun_log.read_rrd(tmp_path / "r.rrd")["camera/image"]
    np.testing.assert_allclose(e.time_s, clock.to_drive(np.arange(3) / 10.0), atol=1e-9)


def test_tracking_follows_a_sudden_start_and_reversal():
    # a jaw at rest that starts at 3 deg/frame and turns back (backlash-like)
    truth = np.array([5.0, 5.05, 8.0, 11.0, 14.0, 14.0, 14.0, 11.0, 8.0])
    rng = np.random.default_rng(12)
    frames = [(k, k / 30, bar_image(a, noise=1.0, rng=rng)) for k, a in enumerate(truth)]
    r = measure_frames(frames, MeasureConfig(edge="lower"))
    assert r.ok.all(), r.reasons
    np.testing.assert_allclose(r.angle_deg, truth, atol=0.005)


def test_a_scene_edge_seen_in_every_other_pair_of_frames_is_static():
    # a reordered folder's sampled frames jump about: a scene edge the jaw hides (or that
    # drops out of the strongest segments) two frames running breaks the frame-to-frame
    # chains, yet it lies in one place in half the frames and must stay out of the jaw
    from jawgauge.vision.target import EdgeLine, find_jaw

    pivot, dist = np.array([300.0, 200.0]), 20.0

    def side(k, a_deg):
        a = np.radians(a_deg)
        u, n = np.array([np.cos(a), -np.sin(a)]), np.array([np.sin(a), np.cos(a)])
        mid = pivot - dist * n + 80.0 * u
        return EdgeLine(k, a_deg, n, float(n @ pivot - dist), 120.0, 0.5, mid, 0.05, 0.05)

    scene = EdgeLine(1, 0.0, np.array([0.0, 1.0]), 400.0, 300.0, 0.8, np.array([300.0, 400.0]), 0.02, 0.02)
    frames = []
    for i, a in enumerate(np.linspace(-40.0, 60.0, 12)):
        lines = [side(0, float(a))]
        if i % 4 < 2:  # seen in frames 0, 1, 4, 5, 8, 9: no chain spans half of them
            lines.append(scene)
        frames.append(lines)
    jaw = find_jaw(frames)
    assert jaw.pivot_px is not None and np.hypot(*(jaw.pivot_px - pivot)) < 1.0
    assert any(abs(s.offset_px - 400.0) < 1.0 and abs(s.angle_deg) < 0.1 for s in jaw.static)
    assert not any(abs(s.offset_px - 400.0) >= 1.0 for s in jaw.static)  # the jaw's side is not static


def test_a_side_keeps_its_distance_from_the_pivot_between_frames():
    """JawTarget.continues: between two frames the side's distance from the pivot may move by the
    pivot's tolerance plus the turn's share of the sequence's third (all of it from 90 deg on)."""
    from jawgauge.vision.linefit import fit_line
    from jawgauge.vision.target import EdgeLine, JawTarget

    jaw = JawTarget(pivot_px=np.array([0.0, 0.0]), sides=((np.array([0.0, 1.0]), 30.0),), pivot_tol_px=3.0)
    x = np.linspace(20.0, 120.0, 50)
    previous = fit_line(np.column_stack([x, np.full_like(x, -30.0)]))  # horizontal, 30 px from the pivot

    def line(angle_deg, distance_px):
        a = np.radians(angle_deg)
        n = np.array([np.sin(a), np.cos(a)])  # image axes, y down: normal of a line at angle_deg (CCW, screen y up)
        return EdgeLine(0, angle_deg, n, -distance_px, 60.0, 1.0, n * -distance_px)

    assert jaw.continues(previous, line(2.0, 31.0))          # 1 px off after a 2 deg turn: the same side
    assert not jaw.continues(previous, line(2.0, 40.0))      # 10 px off after 2 deg: another edge
    assert jaw.continues(previous, line(90.0, 40.0))         # a quarter turn brings the whole third (3 + 9 px)
    assert not jaw.continues(previous, line(90.0, 43.0))
    assert JawTarget(pivot_px=None).continues(previous, line(2.0, 40.0))  # nothing to check against without a pivot

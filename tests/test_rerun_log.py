"""Rerun logging: every run is read back with Rerun's own reader (rerun.chunk.RrdReader).

Checks entity paths (the contract, docs/rerun.md), row counts, values, both timelines,
the stored default blueprint, whole-or-nothing writing, and `jawgauge view`.
"""

from __future__ import annotations

import threading

import cv2
import numpy as np
import pytest
import rerun as rr

from jawgauge import rerun_log as rl
from jawgauge.cli import COMMANDS, main
from jawgauge.commands import view as view_cmd
from jawgauge.io import InputError
from jawgauge.pipeline.diagnose import log_residuals
from jawgauge.pipeline.evaluate import log_compensation, log_cycle_error_series
from jawgauge.rerun_log import log_drive, log_jaw_angle, log_recording, log_stage, log_truth

# Rerun stores duration timelines as integer nanoseconds; RunLog rounds to the nearest one,
# so a time comes back within half a nanosecond (plus float64 rounding of ~1e-15 s).
TIME_QUANTUM_S = 0.5e-9 + 1e-12


def _frame(angle_deg: float, w: int = 160, h: int = 120) -> np.ndarray:
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    d = -(x - 30) * np.sin(np.deg2rad(angle_deg)) - (y - 60) * np.cos(np.deg2rad(angle_deg))
    img = np.where(d < 0, 40.0, 200.0).astype(np.float32)
    return cv2.GaussianBlur(img, (0, 0), 1.5).astype(np.uint8)


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    """A run with everything logged once; returns (path, what was logged)."""
    path = tmp_path_factory.mktemp("rrd") / "run.rrd"
    rng = np.random.default_rng(3)
    t = np.arange(3000) / 1000.0  # 3 s at 1 kHz
    drive = {
        "motor": 20 * np.sin(2 * np.pi * t),
        "current": 0.1 * np.cos(2 * np.pi * t) + rng.normal(0, 0.01, t.size),
        "command": 20 * np.sin(2 * np.pi * t) + 0.3,
        "expected": 20 * np.sin(2 * np.pi * t) - 0.3,
    }
    truth = 19 * np.sin(2 * np.pi * t)
    n_frames = 30
    frame_numbers = np.arange(n_frames) + 100
    t_frame = 0.1 * np.arange(n_frames) + 0.0123
    angle = 19 * np.sin(2 * np.pi * t_frame)
    angle[[4, 17]] = np.nan  # two frames without a trustworthy edge
    sigma = np.full(n_frames, 0.004)
    edges = {}
    stage = np.sign(np.cos(2 * np.pi * t))
    stage_true = np.sign(np.cos(2 * np.pi * (t - 0.002)))
    comp = 0.5 * stage
    t_cycle = np.array([1.0, 2.0, 3.0])
    mae = {"none": np.array([3.4, 3.5, 3.3]), "svm": np.array([0.4, 0.35, 0.37]), "oracle": np.array([0.2, 0.21, 0.19])}
    t_res = t[::50]
    res_before, res_after = np.sin(t_res), 0.1 * np.sin(t_res)
    with rl.RunLog(path, recording_name="full") as log:
        log_drive(log, t, drive["motor"], drive["current"], drive["command"], expected_deg=drive["expected"])
        log_truth(log, t, truth)
        log_jaw_angle(log, t_frame, angle, sigma_deg=sigma, frame=frame_numbers)
        for k in range(n_frames):
            if np.isfinite(angle[k]):
                pts = rng.uniform(0, 100, (20 + k, 2))
                line = np.array([[30.0, 60.0], [150.0, 60.0 - 120 * np.tan(np.deg2rad(angle[k]))]])
            else:
                pts = line = None
            edges[k] = (pts, line)
            log.log_frame(int(frame_numbers[k]), t_frame[k], _frame(0 if np.isnan(angle[k]) else angle[k]), pts, line)
        log_stage(log, t, stage)
        log_stage(log, t, stage_true, label="true")
        log_compensation(log, t, comp)
        log_cycle_error_series(log, t_cycle, mae)
        log_residuals(log, t_res, "angle", res_before, res_after)
        log.log_text("evaluation finished")
    logged = dict(
        t=t, drive=drive, truth=truth, frame_numbers=frame_numbers, t_frame=t_frame, angle=angle, sigma=sigma,
        edges=edges, stage=stage, stage_true=stage_true, comp=comp, t_cycle=t_cycle, mae=mae, t_res=t_res,
        res_before=res_before, res_after=res_after,
    )
    return path, logged


@pytest.fixture(scope="module")
def data(full_run):
    return rl.read_rrd(full_run[0])


def test_contract_paths_present(data):
    missing = [p for p in rl.CONTRACT_PATHS if p not in data]
    assert not missing, f"contract entity paths missing from the .rrd: {missing}"
    for extra in (rl.DRIVE_EXPECTED, rl.JAW_SIGMA, rl.CONTROL_STAGE_TRUE, rl.CONTROL_COMPENSATION,
                  "diagnosis/angle/before", "diagnosis/angle/after", rl.TEXT_LOG):
        assert extra in data, extra


def test_drive_rows_values_and_time(data, full_run):
    logged = full_run[1]
    for path, key in ((rl.DRIVE_MOTOR_ANGLE, "motor"), (rl.DRIVE_CURRENT, "current"),
                      (rl.DRIVE_COMMAND, "command"), (rl.DRIVE_EXPECTED, "expected")):
        e = data[path]
        assert e.rows == logged["t"].size
        np.testing.assert_array_equal(e.scalars, logged["drive"][key])  # float64 stored as is
        np.testing.assert_allclose(e.time_s, logged["t"], rtol=0, atol=TIME_QUANTUM_S)
        assert e.frame is None  # drive streams live on the drive clock only
    np.testing.assert_array_equal(data[rl.JAW_TRUTH].scalars, logged["truth"])


def test_series_have_legend_names(data):
    assert data[rl.DRIVE_MOTOR_ANGLE].static["SeriesLines:names"] == ["motor angle (jaw-equivalent)"]
    assert data[rl.DRIVE_CURRENT].static["SeriesLines:names"] == ["motor current"]
    assert data[rl.JAW_ANGLE].static["SeriesPoints:names"] == ["measured jaw angle"]  # points: gaps stay visible


def test_jaw_angle_both_timelines_and_flagged_frames_left_out(data, full_run):
    logged = full_run[1]
    ok = np.isfinite(logged["angle"])
    e = data[rl.JAW_ANGLE]
    assert e.rows == ok.sum() == logged["angle"].size - 2
    np.testing.assert_array_equal(e.scalars, logged["angle"][ok])
    np.testing.assert_array_equal(e.frame, logged["frame_numbers"][ok])
    np.testing.assert_allclose(e.time_s, logged["t_frame"][ok], rtol=0, atol=TIME_QUANTUM_S)
    s = data[rl.JAW_SIGMA]
    np.testing.assert_array_equal(s.frame, logged["frame_numbers"][ok])
    np.testing.assert_array_equal(s.scalars, logged["sigma"][ok])
    assert np.all(logged["sigma"] == 0.004)  # the caller's arrays are not modified


def test_frames_on_both_timelines(data, full_run):
    logged = full_run[1]
    for path in (rl.CAMERA_IMAGE, rl.CAMERA_EDGE_POINTS, rl.CAMERA_EDGE_LINE):
        e = data[path]
        assert e.rows == logged["frame_numbers"].size, path
        np.testing.assert_array_equal(e.frame, logged["frame_numbers"])
        np.testing.assert_allclose(e.time_s, logged["t_frame"], rtol=0, atol=TIME_QUANTUM_S)


def test_timeline_kinds(full_run):
    """`time` is a duration timeline (ns), `frame` a sequence timeline; nothing else is added."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    seen = {}
    for chunk in RrdReader(full_run[0]).stream():
        if chunk.entity_path.startswith("/__") or chunk.is_static:
            continue
        schema = chunk.to_record_batch().schema
        for name in chunk.timeline_names:
            seen.setdefault(name, set()).add(str(schema.field(name).type))
    assert seen == {rl.TIME: {str(pa.duration("ns"))}, rl.FRAME: {str(pa.int64())}}


def test_frames_are_jpeg_and_decode_to_the_logged_image(data, full_run):
    logged = full_run[1]
    e = data[rl.CAMERA_IMAGE]
    assert all(m == ["image/jpeg"] for m in e.columns["EncodedImage:media_type"])
    k = 3
    blob = e.columns["EncodedImage:blob"][k][0]
    decoded = cv2.imdecode(np.frombuffer(blob, np.uint8), cv2.IMREAD_UNCHANGED)
    original = _frame(logged["angle"][k])
    assert decoded.shape == original.shape
    assert len(blob) < original.nbytes / 3  # the point of JPEG: much smaller than raw
    # JPEG q90 on a smooth, blurred edge: errors are a few grey levels at most, far below the 160-level contrast
    err = np.abs(decoded.astype(int) - original.astype(int))
    assert err.mean() < 1.0 and err.max() < 16


def test_edge_overlays_shifted_to_rerun_pixel_centres_and_empty_without_edge(data, full_run):
    logged = full_run[1]
    pts_rows = data[rl.CAMERA_EDGE_POINTS].columns["Points2D:positions"]
    line_rows = data[rl.CAMERA_EDGE_LINE].columns["LineStrips2D:strips"]
    for k, (pts, line) in logged["edges"].items():
        if pts is None:
            assert pts_rows[k].shape == (0, 2)  # cleared, so the previous frame's edge is not shown
            assert line_rows[k] == []
        else:
            # stored as float32; 1e-4 px is float32 resolution at ~100 px
            np.testing.assert_allclose(pts_rows[k], pts + rl.PIXEL_CENTRE_OFFSET_PX, rtol=0, atol=1e-4)
            assert len(line_rows[k]) == 1
            np.testing.assert_allclose(line_rows[k][0], line + rl.PIXEL_CENTRE_OFFSET_PX, rtol=0, atol=1e-4)


def test_stage_compensation_and_residuals(data, full_run):
    logged = full_run[1]
    np.testing.assert_array_equal(data[rl.CONTROL_STAGE].scalars, logged["stage"])
    np.testing.assert_array_equal(data[rl.CONTROL_STAGE_TRUE].scalars, logged["stage_true"])
    np.testing.assert_array_equal(data[rl.CONTROL_COMPENSATION].scalars, logged["comp"])
    assert data[rl.CONTROL_STAGE].static["SeriesLines:interpolation_mode"].tolist() == [2]  # StepAfter
    np.testing.assert_array_equal(data["diagnosis/angle/before"].scalars, logged["res_before"])
    np.testing.assert_array_equal(data["diagnosis/angle/after"].scalars, logged["res_after"])
    np.testing.assert_allclose(data["diagnosis/angle/after"].time_s, logged["t_res"], rtol=0, atol=TIME_QUANTUM_S)


def test_cycle_errors_one_series_per_compensator(data, full_run):
    logged = full_run[1]
    e = data[rl.EVAL_CYCLE_ERROR]
    names = e.static["SeriesLines:names"]
    assert names == list(logged["mae"])
    assert e.scalars.shape == (3, 3)
    for j, name in enumerate(names):
        np.testing.assert_array_equal(e.scalars[:, j], logged["mae"][name])
    np.testing.assert_allclose(e.time_s, logged["t_cycle"], rtol=0, atol=TIME_QUANTUM_S)


def test_text_log_at_latest_time(data, full_run):
    e = data[rl.TEXT_LOG]
    assert e.columns["TextLog:text"] == [["evaluation finished"]]
    latest = max(full_run[1]["t"].max(), full_run[1]["t_cycle"].max())  # the latest time logged before it
    assert e.time_s[0] == pytest.approx(latest, abs=TIME_QUANTUM_S)


def test_blueprint_stored_in_file(full_run):
    info = rl.rrd_info(full_run[0])
    assert info["recording_name"] == "full"
    assert [r["application_id"] for r in info["recordings"]] == ["jawgauge"]
    assert [b["application_id"] for b in info["blueprints"]] == ["jawgauge"]
    views = rl.read_blueprint_views(full_run[0])
    camera = [v for v in views if v["class"] == "2D"]
    assert len(camera) == 1 and camera[0]["origin"] == rl.CAMERA
    plotted = {c for v in views if v["class"] == "TimeSeries" for c in v["contents"]}
    for needed in (rl.JAW_ANGLE, rl.JAW_TRUTH, rl.DRIVE_MOTOR_ANGLE, rl.DRIVE_CURRENT, f"{rl.CONTROL_STAGE}/**",
                   rl.EVAL_CYCLE_ERROR):
        assert needed in plotted, needed


def test_raw_frames_stored_exactly(tmp_path):
    img = _frame(12.0)
    with rl.RunLog(tmp_path / "raw.rrd") as log:
        log.log_frame(0, 0.0, img, jpeg_quality=None)
        log.log_frame(1, 0.05, cv2.imencode(".png", img)[1].tobytes())  # already encoded: stored as is
    e = rl.read_rrd(tmp_path / "raw.rrd")[rl.CAMERA_IMAGE]
    assert e.rows == 2
    assert "Image:buffer" in e.columns
    np.testing.assert_array_equal(np.frombuffer(e.columns["Image:buffer"][0][0], np.uint8), img.ravel())
    assert e.columns["EncodedImage:media_type"][1] == ["image/png"]
    png = e.columns["EncodedImage:blob"][1][0]
    np.testing.assert_array_equal(cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED), img)


def test_a_16_bit_recording_is_logged_with_its_top_8_bits(tmp_path):
    """log_recording_rrd (simulate/sync/import --rrd) on a 16-bit FFV1 recording: its frames are shown, not refused."""
    from jawgauge.frames import write_video
    from jawgauge.recording import DriveStream, FramesStream, Recording, load_recording, write_recording

    t = np.arange(200) * 1e-3
    rec_dir = tmp_path / "deep"
    video = write_video(tmp_path / "video.mkv", [np.full((32, 48), 200 * 256, np.uint16)] * 3, fps=10.0, codec="FFV1")
    write_recording(rec_dir, Recording(meta={"notes": "16-bit frames"}, drive=DriveStream(t_s=t, motor_angle_deg=0 * t, motor_current_A=0 * t, command_deg=0 * t),
                                       frames=FramesStream(frame=np.arange(3), t_s=np.arange(3) / 10.0, video=video)))
    rl.log_recording_rrd(tmp_path / "deep.rrd", load_recording(rec_dir))
    e = rl.read_rrd(tmp_path / "deep.rrd")[rl.CAMERA_IMAGE]
    grey = cv2.imdecode(np.frombuffer(e.columns["EncodedImage:blob"][0][0], np.uint8), cv2.IMREAD_UNCHANGED)
    assert e.rows == 3 and grey.dtype == np.uint8 and np.all(np.abs(grey.astype(int) - 200) <= 1)
    # no sync.json, no clock given: the frames are not on the drive clock's `time`, but on `camera_time` and `frame`
    assert np.all(np.isnan(e.time_s)) and list(e.frame) == [0, 1, 2]
    np.testing.assert_allclose(e.timelines[rl.CAMERA_TIME], [0.0, 0.1, 0.2])
    notes = [r[0] for r in rl.read_rrd(tmp_path / "deep.rrd")[rl.TEXT_LOG].columns["TextLog:text"]]
    assert any("no drive clock is known" in n for n in notes), notes


def test_camera_seconds_go_on_their_own_timeline(tmp_path):
    """The writer keeps camera-clock seconds off `time`: `camera_time`, or `frame` alone."""
    with rl.RunLog(tmp_path / "cam.rrd") as log:
        log.log_frame(3, 0.25, np.zeros((4, 4), np.uint8), timeline=rl.CAMERA_TIME)
        log.log_frame(4, None, np.zeros((4, 4), np.uint8))
        assert log.log_series(rl.JAW_ANGLE, [0.25, 0.3], [1.0, 2.0], frame=[3, 4], timeline=rl.CAMERA_TIME) == 2
        assert log.log_series(rl.JAW_SIGMA, None, [0.1, 0.2], frame=[3, 4]) == 2
        log.log_text("camera clock", frame=3, timeline=rl.CAMERA_TIME)
        log.send_columns("world/p", [0.25, 0.3], rr.Points3D.columns(positions=[[0, 0, 1], [0, 0, 2]]), frame=[3, 4], timeline=rl.CAMERA_TIME)
        log.send_columns("world/q", None, rr.Points3D.columns(positions=[[0, 0, 1]]), frame=[7])
        log.log_text("a pose", frame=7)  # frame given, no t_s: on `frame` alone, not at the last drive-clock time
        with pytest.raises(ValueError, match="timeline"):
            log.log_series(rl.JAW_TRUTH, [0.0], [1.0], timeline="wall")
        with pytest.raises(ValueError, match="t_s or frame"):
            log.log_series(rl.JAW_TRUTH, None, [1.0])
    data = rl.read_rrd(tmp_path / "cam.rrd")
    img, angle, sigma, text = data[rl.CAMERA_IMAGE], data[rl.JAW_ANGLE], data[rl.JAW_SIGMA], data[rl.TEXT_LOG]
    for e in (img, angle, sigma, text):
        assert np.all(np.isnan(e.time_s))
    np.testing.assert_array_equal(img.frame, [3, 4])
    np.testing.assert_allclose(img.timelines[rl.CAMERA_TIME], [0.25, np.nan])  # frame 4 has no time at all
    np.testing.assert_allclose(angle.timelines[rl.CAMERA_TIME], [0.25, 0.3])
    assert rl.CAMERA_TIME not in sigma.timelines and list(sigma.frame) == [3, 4]
    assert list(text.frame) == [3, 7] and rl.CAMERA_TIME not in text.timelines
    p, q = data["world/p"], data["world/q"]
    assert np.all(np.isnan(p.time_s)) and np.all(np.isnan(q.time_s)) and list(q.frame) == [7] and rl.CAMERA_TIME not in q.timelines
    np.testing.assert_allclose(p.timelines[rl.CAMERA_TIME], [0.25, 0.3])


@pytest.mark.parametrize("jpeg_quality", [90, None])
def test_colour_frames_keep_their_channel_order(tmp_path, jpeg_quality):
    red_bgr = np.zeros((16, 16, 3), np.uint8)
    red_bgr[..., 2] = 255  # OpenCV order: red is the last channel
    red_rgb = red_bgr[..., ::-1].copy()
    with rl.RunLog(tmp_path / "c.rrd") as log:
        log.log_frame(0, 0.0, red_bgr, jpeg_quality=jpeg_quality)  # channel_order="bgr" (default)
        log.log_frame(1, 0.1, red_rgb, jpeg_quality=jpeg_quality, channel_order="rgb")
    e = rl.read_rrd(tmp_path / "c.rrd")[rl.CAMERA_IMAGE]
    for k in range(2):
        if jpeg_quality is None:
            # raw frames keep their bytes; the stored format names the channel order
            raw = np.frombuffer(e.columns["Image:buffer"][k][0], np.uint8).reshape(16, 16, 3)
            np.testing.assert_array_equal(raw, red_bgr if k == 0 else red_rgb)
        else:
            blob = e.columns["EncodedImage:blob"][k][0]
            bgr = cv2.imdecode(np.frombuffer(blob, np.uint8), cv2.IMREAD_COLOR)
            # a flat red patch survives JPEG to within a few levels per channel
            assert np.all(bgr[..., 2] > 240) and np.all(bgr[..., :2] < 15)
    if jpeg_quality is None:
        formats = e.columns["Image:format"]
        assert formats[0][0]["color_model"] != formats[1][0]["color_model"]  # BGR vs RGB recorded, so the viewer shows both as red


def test_frames_from_several_threads(tmp_path):
    """Frame time is per thread in Rerun; each frame keeps its own time and number."""
    img = _frame(5.0)

    def worker(start):
        for k in range(start, 40, 2):
            log.log_frame(k, k * 0.025, img, [[1.0, 2.0]], None)

    with rl.RunLog(tmp_path / "threads.rrd") as log:
        threads = [threading.Thread(target=worker, args=(s,)) for s in (0, 1)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()  # all logging done before close()
    e = rl.read_rrd(tmp_path / "threads.rrd")[rl.CAMERA_IMAGE]
    assert e.rows == 40
    order = np.argsort(e.frame)
    np.testing.assert_array_equal(e.frame[order], np.arange(40))
    np.testing.assert_allclose(e.time_s[order], np.arange(40) * 0.025, rtol=0, atol=TIME_QUANTUM_S)


def test_nothing_written_until_close_and_nothing_on_error(tmp_path):
    path = tmp_path / "run.rrd"
    with rl.RunLog(path) as log:
        log_truth(log, [0.0, 0.001], [1.0, 2.0])
        assert not path.exists()
    first = path.read_bytes()
    with pytest.raises(ZeroDivisionError):
        with rl.RunLog(path) as log:
            log_truth(log, [0.0], [5.0])
            1 / 0
    assert path.read_bytes() == first  # the earlier run is untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.rrd"]  # no temp file left behind
    np.testing.assert_array_equal(rl.read_rrd(path)[rl.JAW_TRUTH].scalars, [1.0, 2.0])


def test_closed_log_refuses_more_data(tmp_path):
    log = rl.RunLog(tmp_path / "r.rrd")
    log.close()
    with pytest.raises(RuntimeError, match="closed"):
        log.log_text("late")


def test_bad_arguments_raise(tmp_path):
    with pytest.raises(ValueError, match=".rrd"):
        rl.RunLog(tmp_path / "run.txt")
    with rl.RunLog(tmp_path / "r.rrd") as log:
        with pytest.raises(ValueError, match="values for"):
            log_truth(log, [0.0, 1.0], [1.0])
        with pytest.raises(ValueError, match="finite"):
            log_truth(log, [0.0, np.nan], [1.0, 2.0])
        with pytest.raises(ValueError, match="uint8"):
            log.log_frame(0, 0.0, np.zeros((4, 4), np.float32))
        with pytest.raises(ValueError, match=r"\(N, 2\)"):
            log.log_frame(0, 0.0, np.zeros((4, 4), np.uint8), edge_points_px=np.zeros((3, 3)))
        log_cycle_error_series(log, [1.0], {"none": [1.0], "svm": [0.5]})
        with pytest.raises(ValueError, match="differ"):
            log_cycle_error_series(log, [2.0], {"none": [1.0]})
        with pytest.raises(ValueError, match="entity path"):
            log_stage(log, [0.0], [1.0], label="a/b")


def test_log_recording_streams(tmp_path):
    from jawgauge.recording import DriveStream, JawStream, Recording, TruthStream

    t = np.arange(500) / 1000.0
    rec = Recording(
        meta={"format": "jawgauge-recording/1"},
        drive=DriveStream(t, np.sin(t), np.cos(t), np.sin(t) + 1, expected_deg=np.sin(t) - 1),
        jaw=JawStream(t[::10], np.sin(t[::10]) * 0.9, sigma_deg=np.full(50, 0.01)),
        truth=TruthStream(t, np.sin(t) * 0.95, stage=np.where(t < 0.25, 1, -1)),
    )
    with rl.RunLog(tmp_path / "r.rrd") as log:
        log_recording(log, rec)
    data = rl.read_rrd(tmp_path / "r.rrd")
    np.testing.assert_array_equal(data[rl.DRIVE_EXPECTED].scalars, rec.drive.expected_deg)
    np.testing.assert_array_equal(data[rl.JAW_ANGLE].scalars, rec.jaw.jaw_angle_deg)
    np.testing.assert_array_equal(data[rl.JAW_SIGMA].scalars, rec.jaw.sigma_deg)
    np.testing.assert_array_equal(data[rl.JAW_TRUTH].scalars, rec.truth.jaw_angle_deg)
    np.testing.assert_array_equal(data[rl.CONTROL_STAGE_TRUE].scalars, rec.truth.stage)
    assert rl.CONTROL_STAGE not in data  # no classifier ran


def test_null_run_log_writes_nothing(tmp_path):
    with rl.open_run_log(None) as log:
        log_drive(log, [0.0], [1.0], [0.1], [1.0])
        log.log_frame(0, 0.0, np.zeros((4, 4), np.uint8))
    assert list(tmp_path.iterdir()) == []
    assert isinstance(rl.open_run_log(tmp_path / "x.rrd"), rl.RunLog)


def test_reader_names_missing_and_foreign_files(tmp_path):
    with pytest.raises(InputError, match="no such"):
        rl.read_rrd(tmp_path / "missing.rrd")
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(b"this is not a rerun file")
    with pytest.raises(InputError, match="not a readable Rerun recording"):
        rl.read_rrd(bad)


# ---------------------------------------------------------------- jawgauge view
def test_view_is_a_command():
    assert "view" in COMMANDS


def test_viewer_command_is_the_bundled_binary_bound_to_localhost():
    cmd = view_cmd.viewer_command("run.rrd")
    assert cmd[0] == str(view_cmd.rerun_binary()) and view_cmd.rerun_binary().is_file()
    assert cmd[1:] == ["run.rrd", "--bind", "127.0.0.1"]
    web = view_cmd.viewer_command("run.rrd", web=True, port=9877, web_port=0)
    assert web[1:] == ["run.rrd", "--bind", "127.0.0.1", "--port", "9877", "--web-viewer", "--web-viewer-port", "0"]


def test_view_dry_run(full_run, capsys):
    assert main(["view", str(full_run[0]), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "--bind 127.0.0.1" in out and "default blueprint" in out


class _ExitedViewer:
    """Stands in for the viewer child: it has exited with 0 (the real child is tested in test_faults.py)."""

    def wait(self):
        return 0


def _no_viewer(monkeypatch, start):
    monkeypatch.setattr(view_cmd, "start_child", start)
    monkeypatch.setattr(view_cmd, "stop_child", lambda child: None)


def test_view_starts_the_viewer_with_that_command(full_run, monkeypatch, capsys):
    calls = []
    _no_viewer(monkeypatch, lambda cmd: calls.append(cmd) or _ExitedViewer())
    monkeypatch.setattr(view_cmd, "_has_display", lambda: True)
    assert main(["view", str(full_run[0])]) == 0
    assert calls == [view_cmd.viewer_command(full_run[0])]
    assert main(["view", str(full_run[0]), "--web", "--web-port", "9123"]) == 0
    assert calls[-1] == view_cmd.viewer_command(full_run[0], web=True, web_port=9123)


def test_view_without_display_says_use_web(full_run, monkeypatch, capsys):
    _no_viewer(monkeypatch, lambda cmd: pytest.fail("viewer started without a display"))
    monkeypatch.setattr(view_cmd, "_has_display", lambda: False)
    assert main(["view", str(full_run[0])]) == 1
    assert "--web" in capsys.readouterr().err


@pytest.mark.parametrize("content, problem", [(None, "no such"), (b"RRF2 but garbage", "not a readable"),
                                              (b"plain text", "not a readable")])
def test_view_fails_clearly_on_missing_or_invalid_file(tmp_path, monkeypatch, capsys, content, problem):
    _no_viewer(monkeypatch, lambda cmd: pytest.fail("viewer started on a bad file"))
    path = tmp_path / "run.rrd"
    if content is not None:
        path.write_bytes(content)
    assert main(["view", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and problem in err and "Fix:" in err


def test_view_truncated_file(full_run, tmp_path, monkeypatch, capsys):
    _no_viewer(monkeypatch, lambda cmd: pytest.fail("viewer started on a bad file"))
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(full_run[0].read_bytes()[: full_run[0].stat().st_size // 2])
    assert main(["view", str(cut)]) == 2
    assert "not a readable Rerun recording" in capsys.readouterr().err

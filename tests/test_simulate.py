"""`jawgauge simulate`: plant + synthetic camera into a valid recording with known truth."""

from __future__ import annotations

import json

import numpy as np
import pytest

from jawgauge.cli import main
from jawgauge.pipeline.simulate import SimulationSpec, simulate_recording
from jawgauge.recording import load_recording


def test_simulate_with_frames_writes_a_valid_recording(tmp_path, capsys):
    out = tmp_path / "rec"
    assert main(["simulate", str(out), "--duration", "2", "--seed", "3", "--camera-fps", "20", "--image-size", "320x240"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.startswith("simulate: ") and "frames @ 20 fps" in line
    rec = load_recording(out)
    assert rec.drive.rate_hz == pytest.approx(1000.0)
    assert rec.frames is not None and rec.truth is not None and rec.jaw is None
    meta = rec.meta
    clock = meta["camera"]["clock"]
    assert clock["offset_s"] == pytest.approx(0.0123) and clock["drift_ppm"] == pytest.approx(35.0)
    assert meta["simulation"]["seed"] == 3 and meta["synthetic"] is True
    # frames are 8-bit images of the requested size, one per row of frames.csv
    import cv2

    img = cv2.imread(str(rec.frames.image_path(int(rec.frames.frame[0]))), cv2.IMREAD_UNCHANGED)
    assert img.shape == (240, 320) and img.dtype == np.uint8
    # camera clock rows: nominal 1/fps spacing on the camera clock, frame numbers skip where dropped
    assert np.allclose(np.diff(rec.frames.t_s) / np.diff(rec.frames.frame), 1 / 20)
    # truth holds the true stage with all three values on a sine with reversals
    assert set(np.unique(rec.truth.stage)) == {-1, 0, 1}


def test_same_seed_reproduces_and_other_seed_differs(tmp_path):
    spec = SimulationSpec(duration_s=1.5, seed=11, video=False)
    a, _ = simulate_recording(tmp_path / "a", spec)
    b, _ = simulate_recording(tmp_path / "b", spec)
    c, _ = simulate_recording(tmp_path / "c", SimulationSpec(duration_s=1.5, seed=12, video=False))
    assert (tmp_path / "a" / "drive.csv").read_bytes() == (tmp_path / "b" / "drive.csv").read_bytes()
    assert not np.array_equal(a.drive.motor_current_A, c.drive.motor_current_A)
    np.testing.assert_array_equal(a.truth.jaw_angle_deg, b.truth.jaw_angle_deg)


def test_no_video_jaw_sensor_follows_truth_within_its_noise(tmp_path):
    rec, _ = simulate_recording(tmp_path / "r", SimulationSpec(duration_s=3, seed=1, video=False, jaw_noise_deg=0.01))
    err = rec.jaw.jaw_angle_deg - rec.truth.jaw_angle_deg
    # white noise of 0.01 deg over 3000 samples: the sample std is within ±5 % (≈ 4 standard errors)
    assert np.std(err) == pytest.approx(0.01, rel=0.05)
    assert abs(np.mean(err)) < 4 * 0.01 / np.sqrt(len(err))


def test_effects_from_the_command_line(tmp_path):
    clean = tmp_path / "clean"
    delayed = tmp_path / "delayed"
    assert main(["simulate", str(clean), "--duration", "2", "--no-video", "--effect", "none"]) == 0
    assert main(["simulate", str(delayed), "--duration", "2", "--no-video", "--effect", "time_delay=0.05", "--effect", "scale_error=1.02"]) == 0
    c, d = load_recording(clean), load_recording(delayed)
    assert c.meta["effects"] == [] and c.meta["instrument"] == "clean"
    assert sorted(d.meta["effects"]) == ["scale_error=1.02", "time_delay=0.05"]
    # scale error: truth is 1.02 x motor on the clean instrument (within the encoder's quantisation)
    ratio = np.polyfit(d.drive.motor_angle_deg, d.truth.jaw_angle_deg, 1)[0]
    assert ratio == pytest.approx(1.02, abs=2e-3)
    # time delay: the measured jaw angle lags the truth by 50 ms; the truth itself is not delayed
    t = d.truth.t_s
    delays = np.arange(0, 0.1, 0.001)
    rms = [np.sqrt(np.mean((d.jaw.jaw_angle_deg - np.interp(t - dl, t, d.truth.jaw_angle_deg))[t > 0.1] ** 2)) for dl in delays]
    assert delays[int(np.argmin(rms))] == pytest.approx(0.05, abs=1e-9)
    assert min(rms) < 0.012  # what is left is the sensor's 0.01 deg white noise
    # the clean instrument has (nearly) no tracking error: jaw follows motor
    assert np.sqrt(np.mean((c.truth.jaw_angle_deg - c.drive.motor_angle_deg) ** 2)) < 0.05


@pytest.mark.parametrize("argv, message", [
    (["--effect", "gravity=3"], "gravity"),
    (["--effect", "backlash=-1"], "backlash"),
    (["--effect", "backlash=1", "--effect", "backlash=2"], "--effect backlash given twice"),  # the plant's ParameterError, in the CLI's words
    (["--duration", "0"], "duration"),
])
def test_bad_arguments_exit_2_with_a_fix(tmp_path, capsys, argv, message):
    assert main(["simulate", str(tmp_path / "x"), "--no-video"] + argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Fix:" in err
    assert not (tmp_path / "x").exists()


def test_existing_output_is_refused(tmp_path, capsys):
    out = tmp_path / "rec"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert main(["simulate", str(out), "--duration", "1", "--no-video"]) == 2
    assert "already exists" in capsys.readouterr().err
    assert (out / "keep.txt").read_text() == "mine" and len(list(out.iterdir())) == 1


def test_trigger_edges_mark_each_delivered_exposure(tmp_path):
    rec, _ = simulate_recording(tmp_path / "r", SimulationSpec(duration_s=1.0, camera_fps=20, image_size=(160, 120), trigger=True, drop_probability=0.0))
    edges = np.flatnonzero(rec.drive.trigger)
    assert len(edges) == len(rec.frames)
    # one edge per frame period of the camera clock, stretched by the drift
    period = np.diff(rec.drive.t_s[edges])
    assert np.all(np.abs(period - 0.05) <= 1.5e-3)


def test_meta_holds_the_true_parameters(tmp_path):
    rec, _ = simulate_recording(tmp_path / "r", SimulationSpec(duration_s=1.0, video=False, effects=("backlash=2.5",)))
    meta = json.loads((tmp_path / "r" / "meta.json").read_text())
    assert meta["true_parameters"]["plant"]["effects"] == [{"effect": "backlash", "width_deg": 2.5}]
    assert rec.meta["effects"] == ["backlash=2.5"] and rec.meta["simulation"]["effects"] == ["backlash=2.5"]
    # the meta's plant parameters rebuild the same instrument
    from jawgauge.control.plant import PlantConfig

    assert PlantConfig.from_dict(meta["true_parameters"]["plant"]) == PlantConfig.clean(effects=("backlash=2.5",))


def test_filming_a_recording_later_shows_the_same_observed_jaw(tmp_path):
    from jawgauge.pipeline.simulate import add_camera, observed_jaw_deg, simulate_streams

    spec = SimulationSpec(duration_s=1.0, video=False, effects=("time_delay=0.02",), seed=4)
    res, rec = simulate_streams(spec)
    # the camera stage re-derives what the plant's observer saw from truth + the true delay
    np.testing.assert_allclose(observed_jaw_deg(rec), res.jaw_measured_deg, atol=1e-12)
    filmed, timing = add_camera(rec, tmp_path / "filmed", SimulationSpec.from_dict({**spec.to_dict(), "video": True, "image_size": [160, 120]}))
    assert filmed.jaw is None and filmed.frames is not None and len(filmed.frames) >= 18
    assert filmed.meta["camera"]["true_offset_s"] == pytest.approx(0.0123)
    assert SimulationSpec.from_dict(spec.to_dict()) == spec
    seed_spec = SimulationSpec(duration_s=1.0)
    assert SimulationSpec.from_dict(seed_spec.to_dict()).plant_config() == seed_spec.plant_config()


def test_simulate_rrd_holds_the_run(tmp_path):
    from jawgauge.rerun_log import CAMERA_IMAGE, DRIVE_CURRENT, JAW_TRUTH, read_rrd

    out, rrd = tmp_path / "rec", tmp_path / "run.rrd"
    assert main(["simulate", str(out), "--duration", "1", "--image-size", "160x120", "--drop-rate", "0", "--rrd", str(rrd)]) == 0
    rec = load_recording(out)
    data = read_rrd(rrd)
    assert data[DRIVE_CURRENT].rows == len(rec.drive) and data[JAW_TRUTH].rows == len(rec.truth)
    assert data[CAMERA_IMAGE].rows == len(rec.frames)
    np.testing.assert_allclose(data[DRIVE_CURRENT].scalars, rec.drive.motor_current_A)


def test_simulate_rrd_puts_the_frames_on_the_drive_clock(tmp_path):
    """Rerun contract: `time` is the drive clock; the frames sit at their true drive-clock instants, not frames.csv t_s."""
    from jawgauge.pipeline.simulate import true_clock
    from jawgauge.rerun_log import CAMERA_EDGE_LINE, CAMERA_EDGE_POINTS, CAMERA_IMAGE, CAMERA_TIME, TEXT_LOG, read_rrd

    out, rrd = tmp_path / "rec", tmp_path / "run.rrd"
    assert main(["simulate", str(out), "--duration", "1", "--image-size", "160x120", "--clock-offset", "0.0123",
                 "--clock-drift", "35", "--rrd", str(rrd)]) == 0
    rec = load_recording(out)
    data = read_rrd(rrd)
    t_drive = true_clock(rec).to_drive(rec.frames.t_s)
    assert rec.meta["camera"]["true_offset_s"] == pytest.approx(0.0123)
    for path in (CAMERA_IMAGE, CAMERA_EDGE_POINTS, CAMERA_EDGE_LINE):
        e = data[path]
        np.testing.assert_array_equal(e.frame, rec.frames.frame)
        np.testing.assert_allclose(e.time_s, t_drive, rtol=0, atol=1e-9)  # stored to the nanosecond
        assert CAMERA_TIME not in e.timelines
    assert np.min(np.abs(data[CAMERA_IMAGE].time_s - rec.frames.t_s)) > 0.012  # not the camera clock's 12.3 ms off
    notes = [r[0] for r in data[TEXT_LOG].columns["TextLog:text"]]
    assert any("drive clock ('time') with the simulator's true camera clock" in n for n in notes), notes


def _tree_bytes(folder):
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_simulate_like_replays_a_recording_with_the_diagnosed_effects(tmp_path, capsys):
    from jawgauge.control.effects import bouc_wen, play_operator

    src = tmp_path / "src"
    main(["simulate", str(src), "--duration", "9", "--no-video", "--effect", "backlash=2", "--effect", "hysteresis=0.8", "--seed", "3"])
    before = _tree_bytes(src)
    diag = tmp_path / "diagnosis.json"
    # a diagnosis' model (jawgauge-diagnosis/1 `model`), written as diagnose writes it
    diag.write_text(json.dumps({"model": {"baseline": "rigid", "offset_deg": 0.0, "current_coef": {},
                                          "effects": [{"effect": "backlash", "params": {"width_deg": 2.0}},
                                                      {"effect": "hysteresis", "params": {"amplitude_deg": 0.8}}]}}))
    out = tmp_path / "like"
    assert main(["simulate", str(out), "--like", str(src), "--model", str(diag)]) == 0
    assert "nominal" in capsys.readouterr().out
    assert _tree_bytes(src) == before  # the input is never modified
    rec, orig = load_recording(out), load_recording(src)
    replay = rec.meta["replay"]
    assert replay["effects"] == ["backlash=2", "hysteresis=0.8"]
    np.testing.assert_array_equal(rec.drive.motor_angle_deg, orig.drive.motor_angle_deg)
    # the replayed jaw is the transmission chain of the recorded motor (written apart: the operators)
    pred = bouc_wen(rec.drive.t_s, play_operator(orig.drive.motor_angle_deg, 2.0), 0.8)
    late = rec.drive.t_s > 2.0
    assert np.sqrt(np.mean((rec.jaw.jaw_angle_deg - pred)[late] ** 2)) < 0.01
    # gap to the measured jaw: the rigid nominal misses the play; with the effects only the
    # sensor's noise (0.01 deg) and the start inside the play remain
    assert replay["gap_before"]["angle_rms_deg"] > 0.5
    assert replay["gap_after"]["angle_rms_deg"] < 0.03
    # without a model: the nominal simulator, whose gap is the "before"
    nominal = tmp_path / "nominal"
    assert main(["simulate", str(nominal), "--like", str(src)]) == 0
    assert load_recording(nominal).meta["replay"]["gap_after"] == replay["gap_before"]


def test_simulate_like_needs_a_recording_and_a_diagnosis(tmp_path, capsys):
    assert main(["simulate", str(tmp_path / "x"), "--model", str(tmp_path / "d.json")]) == 2
    assert "--like" in capsys.readouterr().err
    bad = tmp_path / "d.json"
    bad.write_text("[1, 2]")
    src = tmp_path / "src"
    main(["simulate", str(src), "--duration", "2", "--no-video"])
    assert main(["simulate", str(tmp_path / "y"), "--like", str(src), "--model", str(bad)]) == 2
    assert "d.json" in capsys.readouterr().err
    assert not (tmp_path / "y").exists()


def test_play_drift_from_the_command_line(tmp_path, capsys):
    """--play-drift puts a drifting play on the simulated instrument: meta.json names it and the truth shows it grow."""
    from jawgauge.pipeline.evaluate import plant_from_recording

    assert main(["simulate", str(tmp_path / "d"), "--no-video", "--play-drift", "clearance_growth_per_s=0.015"]) == 0
    assert "the play drifting (clearance_growth_per_s=0.015)" in capsys.readouterr().out
    rec = load_recording(tmp_path / "d")
    assert plant_from_recording(rec).clearance_growth_per_s == 0.015  # `jawgauge evaluate REC` runs this instrument
    t, gap = rec.truth.t_s, rec.drive.motor_angle_deg - rec.truth.jaw_angle_deg
    # the motor-jaw span is the play plus the cable's stretch; the play grows by 1.5 %/s: from ~1.04 (first 5 s) to ~1.26 (last 5 s) of its start
    assert 1.1 < np.ptp(gap[t > 15]) / np.ptp(gap[t < 5]) < 1.3
    assert main(["simulate", str(tmp_path / "e"), "--no-video", "--play-drift", "wobble=1"]) == 2
    assert "unknown --play-drift field 'wobble'" in capsys.readouterr().err


def test_drive_csv_carries_the_drum_torque_with_its_sensor_noise_and_nothing_else_changes(tmp_path):
    """spindle_torque_Nm = the plant's cable moment on the drum + N(0, torque_noise_Nm); the other streams are as without it."""
    from jawgauge.pipeline.simulate import simulate_streams

    spec = SimulationSpec(duration_s=3.0, seed=5, video=False, drive_torque=True)
    res, _ = simulate_streams(spec)
    rec, _ = simulate_recording(tmp_path / "n", spec)
    quiet, _ = simulate_recording(tmp_path / "q", SimulationSpec(duration_s=3.0, seed=5, video=False, drive_torque=True, torque_noise_Nm=0.0))
    without, _ = simulate_recording(tmp_path / "w", SimulationSpec(duration_s=3.0, seed=5, video=False))
    assert without.drive.spindle_torque_Nm is None  # opt-in: train would otherwise switch its load stream to the torque
    noise = rec.drive.spindle_torque_Nm - res.cable_torque_Nm
    n = noise.size
    # white noise of 1 mN·m: its sample σ within 4 standard errors (σ/√(2n)), its mean within 4 σ/√n
    assert abs(np.std(noise) - spec.torque_noise_Nm) <= 4 * spec.torque_noise_Nm / np.sqrt(2 * n)
    assert abs(np.mean(noise)) <= 4 * spec.torque_noise_Nm / np.sqrt(n)
    assert np.allclose(quiet.drive.spindle_torque_Nm, res.cable_torque_Nm, rtol=1e-9, atol=1e-12)
    # the torque pulls the cable back while the motor drives the jaw up: it is not a zero column
    assert np.std(res.cable_torque_Nm) > 10 * spec.torque_noise_Nm
    for f in ("truth.csv", "jaw.csv"):
        assert (tmp_path / "n" / f).read_bytes() == (tmp_path / "w" / f).read_bytes()
    # drive.csv is the one without the torque plus that last column, byte for byte
    lines_n = [ln.rsplit(",", 1)[0] for ln in (tmp_path / "n" / "drive.csv").read_text().splitlines()]
    assert lines_n == (tmp_path / "w" / "drive.csv").read_text().splitlines()
    assert (tmp_path / "n" / "drive.csv").read_text().splitlines()[0].endswith(",spindle_torque_Nm")

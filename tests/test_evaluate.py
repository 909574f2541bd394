"""Per-cycle error, ERR, and the train / evaluate commands end to end (short runs)."""

import json
from pathlib import Path

import numpy as np
import pytest

from jawgauge.cli import main
from jawgauge.control.effects import play_operator
from jawgauge.control.evaluate import cycle_bounds, cycle_errors, error_reduction
from jawgauge.control.plant import PlantConfig, simulate_plant
from jawgauge.control.profiles import motion_profile
from jawgauge.control.stage import save_model
from jawgauge.control.engagement import engagement_plays
from jawgauge.pipeline.evaluate import ClosedLoopConfig, evaluate_closed_loop
from jawgauge.pipeline.train import simulated_run, train_recordings
from jawgauge.recording import load_recording
from jawgauge.io import InputError
from jawgauge.recording import DriveStream, JawStream, Recording, TruthStream, write_recording

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


def test_cycle_bounds_follow_the_profile_period():
    for prof in ("sine", "uniform", "accel", "variable"):
        t, e = motion_profile(prof, duration_s=5.0 / 0.47)
        b = cycle_bounds(t, e)
        assert len(b) - 1 == 4, prof  # 5 periods minus the last, unfinished at the midline
        assert np.allclose(np.diff(t[b]), 1 / 0.47, atol=2e-3), prof


def test_cycle_errors_and_err():
    t = np.arange(0, 3.0, 1e-3)
    e = 10 * np.sin(2 * np.pi * t)
    b = cycle_bounds(t, e)
    a = e + np.where(t < t[b[1]], 2.0, 0.5)
    r = cycle_errors(t, e, t, a, b, warmup_cycles=1)
    assert r["per_cycle"][0] == pytest.approx(2.0) and r["per_cycle"][1] == pytest.approx(0.5)
    assert r["overall"] == pytest.approx(0.5)
    # frames at 50 fps with one invalid frame: θe is interpolated to the frame times
    tf = np.arange(0.01, 2.99, 0.02)
    af = np.interp(tf, t, a)
    ok = np.ones(len(tf), bool)
    ok[60] = False
    af[60] = 1e9
    rf = cycle_errors(t, e, tf, af, b, warmup_cycles=1, valid=ok)
    assert rf["overall"] == pytest.approx(0.5, abs=1e-3)
    assert error_reduction(0.5, 2.0) == pytest.approx(0.75)


def _ideal_play_run(width_deg=4.0):
    """A 20 deg, 0.5 Hz sine through an ideal play: time, motor, its direction, the jaw's stage."""
    t = np.arange(6000) * 1e-3
    m = 20 * np.sin(2 * np.pi * 0.5 * t)
    d = np.sign(np.diff(m, prepend=m[0])).astype(int)
    jaw = play_operator(m, width_deg, initial_deg=0.0)
    xi = np.sign(np.diff(jaw, prepend=jaw[0])).astype(int)
    return t, m, d, xi


def test_engagement_plays_of_an_ideal_play():
    t, m, d, xi = _ideal_play_run()
    plays = engagement_plays(m, d, xi)
    assert len(plays) >= 3
    # one encoder-free sample of motor travel at most (the play is read a sample early)
    step = np.max(np.abs(np.diff(m)))
    assert np.all(np.abs(plays - 4.0) <= 2 * step)


@pytest.fixture(scope="module")
def small_model():
    runs = [simulated_run("mixed", duration_s=17.0, seed=5), simulated_run("sine", duration_s=9.0, seed=6)]
    return train_recordings(runs, seed=0, classifier_params={"max_search_samples": 1500, "max_exact_samples": 4000})


def test_train_report_contract(small_model):
    model, report = small_model
    # the typed result unpacks as the pair, and writes report.json
    assert small_model.model is model and small_model.report is report and small_model.to_json() == report.to_json()
    assert report["n_samples"] > 20000 and report["train_seconds"] > 0
    for part in ("train", "test"):
        for kind in ("B->N", "N->B"):
            for d in ("positive", "negative"):
                v = report["error_rates"][part][kind][d]
                assert 0.0 <= v <= 1.0
    assert {row["name"] for row in report["features"]} >= {"F1_A", "theta_er_deg", "theta_mr_deg"}
    assert report["labels"]["agreement_with_true_stage"]["overall"] > 0.95
    assert 5.6 < model.info["width_deg"] < 10.0


def test_features_play_is_opt_in_and_follows_the_drive():
    """``features="play"`` takes the play-relative travel where the drive shows the take-up of the load in at least
    PLAY_SHARE_MIN of the training strokes (the simulator: every stroke); the default keeps the travel in degrees."""
    from jawgauge.pipeline.train import DEFAULT_FEATURES, PLAY_FEATURES, PLAY_SHARE_MIN

    runs = [simulated_run("sine", duration_s=9.0, seed=6)]
    params = {"max_search_samples": 800, "max_exact_samples": 2000}
    default, _ = train_recordings(runs, seed=0, classifier_params=params)
    play, report = train_recordings(runs, seed=0, classifier_params=params, features="play")
    assert default.features == DEFAULT_FEATURES and play.features == PLAY_FEATURES
    tracking = report["play_tracking"]
    assert tracking["strokes"] > 0 and tracking["measured_strokes"] >= PLAY_SHARE_MIN * tracking["strokes"]


def test_closed_loop_truth_svm_close_to_oracle(small_model):
    model, _ = small_model
    res = evaluate_closed_loop(model, ClosedLoopConfig(profiles=("sine",), cycles=4, measured_by="truth", seed=3))
    for name in ("none", "svm", "oracle", "inverse"):
        assert set(res[name]) == {"mae_deg", "err"} and len(res[name]["mae_deg"]["per_cycle"]) == 4
    assert res["measured_by"] == "truth"
    # the seed instrument: ≈ 3.4° without compensation; the oracle law removes > 90 %
    assert 2.5 < res["none"]["mae_deg"]["overall"] < 4.5
    assert res["oracle"]["err"] > 0.9 and res["inverse"]["err"] > 0.9
    assert res["svm"]["err"] > 0.5


def test_closed_loop_measured_through_vision():
    """Two cycles, 25 fps, none and inverse only: θa comes from rendered, measured frames."""
    res = evaluate_closed_loop(
        None, ClosedLoopConfig(profiles=("sine",), cycles=2, measured_by="vision", camera_fps=25.0, compensators=("none", "inverse"), inverse_width_deg=7.5, seed=1)
    )
    assert res["measured_by"] == "vision"
    prof = res["profiles"]["sine"]
    assert prof["none"]["vision"]["ok_frames"] >= 0.95 * prof["none"]["vision"]["frames"]
    # the renderer's edge is measured to a few hundredths of a degree; the
    # per-cycle figures at the frame times agree with the truth at those times to that level
    assert 0 < res["vision_error_deg"] < 0.1
    for name in ("none", "inverse"):
        assert abs(prof[name]["mae_deg"]["overall"] - prof[name]["truth_at_frames_mae_deg"]["overall"]) < 2 * res["vision_error_deg"] + 0.01


def _recording(tmp_path, with_jaw=True):
    t, e = motion_profile("sine", duration_s=9.0)
    r = simulate_plant(t, e, PlantConfig.seed_instrument(), rng=np.random.default_rng(2))
    drive = DriveStream(t_s=t, motor_angle_deg=r.motor_angle_deg, motor_current_A=r.motor_current_A, command_deg=r.command_deg, expected_deg=e)
    jaw = JawStream(t_s=t, jaw_angle_deg=r.jaw_measured_deg) if with_jaw else None
    truth = TruthStream(t_s=t, jaw_angle_deg=r.jaw_angle_deg, stage=r.stage)
    out = tmp_path / ("rec" if with_jaw else "rec_nojaw")
    meta = {"notes": "test", "true_parameters": {"plant": PlantConfig.seed_instrument().to_dict()}}
    write_recording(out, Recording(meta=meta, drive=drive, jaw=jaw, truth=truth))
    return out


def test_train_without_jaw_csv_says_run_sync(tmp_path, capsys):
    rec = _recording(tmp_path, with_jaw=False)
    with pytest.raises(InputError, match="jawgauge sync"):
        train_recordings([rec])
    assert main(["train", str(rec), "--out", str(tmp_path / "m")]) == 2
    assert "jawgauge sync" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()


def test_train_and_evaluate_commands(tmp_path, capsys, small_model):
    rec = _recording(tmp_path)
    assert main(["train", str(rec), "--out", str(tmp_path / "m"), "--max-samples", "6000"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.startswith("train: ")
    rep = json.loads((tmp_path / "m" / "report.json").read_text())
    assert {"n_samples", "train_seconds", "features", "error_rates"} <= set(rep)
    assert (tmp_path / "m" / "model.json").exists()
    # evaluate with a saved model, truth-measured, 3 cycles
    model, _ = small_model
    save_model(model, tmp_path / "m2")
    assert main(["evaluate", "--simulate", "--model", str(tmp_path / "m2"), "--out", str(tmp_path / "e"), "--cycles", "3", "--measured-by", "truth"]) == 0
    ev = json.loads((tmp_path / "e" / "evaluation.json").read_text())
    assert ev["measured_by"] == "truth" and set(ev) >= {"none", "svm", "oracle", "inverse", "vision_error_deg"}
    head = (tmp_path / "e" / "cycles.csv").read_text().splitlines()[0]
    assert head == "cycle,warmup,none_mae_deg,svm_mae_deg,oracle_mae_deg,inverse_mae_deg"
    # a recording that names no instrument cannot be run in closed loop
    assert main(["evaluate", "--out", str(tmp_path / "x")]) == 2


def test_train_and_evaluate_write_rerun_recordings(tmp_path, small_model):
    from jawgauge.rerun_log import CONTROL_COMPENSATION, CONTROL_STAGE, DRIVE_CURRENT, EVAL_CYCLE_ERROR, read_rrd, stage_path

    rec = _recording(tmp_path)
    assert main(["train", str(rec), "--out", str(tmp_path / "m"), "--max-samples", "6000", "--rrd", str(tmp_path / "train.rrd")]) == 0
    data = read_rrd(tmp_path / "train.rrd")
    n = len(load_recording(rec).drive)
    assert data[DRIVE_CURRENT].rows == n and data[CONTROL_STAGE].rows == n and data[stage_path("label")].rows > 0.9 * n
    assert set(np.unique(data[CONTROL_STAGE].scalars)) <= {-1.0, 0.0, 1.0}
    model, _ = small_model
    save_model(model, tmp_path / "m2")
    assert main(["evaluate", "--simulate", "--model", str(tmp_path / "m2"), "--out", str(tmp_path / "e"), "--cycles", "3",
                 "--measured-by", "truth", "--rrd", str(tmp_path / "eval.rrd")]) == 0
    data = read_rrd(tmp_path / "eval.rrd")
    ev = json.loads((tmp_path / "e" / "evaluation.json").read_text())
    # per-cycle error: one row per cycle, one series per compensator
    assert data[EVAL_CYCLE_ERROR].rows == len(ev["svm"]["mae_deg"]["per_cycle"])
    assert data[CONTROL_COMPENSATION].rows == data[DRIVE_CURRENT].rows > 1000


def test_engagement_plays_report_speed_and_direction_at_the_first_hit():
    t, m, d, xi = _ideal_play_run()
    speed = np.gradient(m, t)
    plays, speeds, dirs = engagement_plays(m, d, xi, speed_deg_per_s=speed)
    assert np.array_equal(plays, engagement_plays(m, d, xi))
    assert set(dirs.tolist()) == {-1, 1} and np.all(dirs[1:] == -dirs[:-1])  # strokes alternate
    # engagement after 4° of travel from a turning point of a 20° sine at 0.5 Hz:
    # |θ̇| = 2π·0.5·20·sin(acos(1 − 4/20)) = 37.7 °/s
    assert np.allclose(speeds, 2 * np.pi * 0.5 * 20 * np.sin(np.arccos(1 - 4 / 20)), rtol=0.02)


def test_play_bias_curve_groups_strokes_by_speed_and_drops_misdetections():
    from jawgauge.control.engagement import play_bias_curve, play_bias_curves

    w = 7.5
    rng = np.random.default_rng(0)
    v = np.concatenate([rng.normal(90, 1, 10), rng.normal(170, 2, 10), [300.0, 301.0]])
    p = np.concatenate([np.full(10, w + 0.1), np.full(10, w - 1.0), [w, w]])
    v = np.append(v, 90.0)
    p = np.append(p, 0.7)  # a detection 0.7° into the play: a misdetection, not a bias
    c = play_bias_curve(p, v, w)
    assert c["strokes"] == [10, 10]  # the two-stroke group at 300 °/s is too small
    assert c["bias_deg"] == pytest.approx([0.1, -1.0])
    assert c["speed_deg_per_s"][0] == pytest.approx(90, abs=1) and c["speed_deg_per_s"][1] == pytest.approx(170, abs=2)
    d = np.where(np.arange(len(p)) < 10, 1, -1)
    cs = play_bias_curves(p, v, d, w)
    assert cs["positive"]["bias_deg"] == pytest.approx([0.1]) and cs["negative"]["bias_deg"] == pytest.approx([-1.0])
    assert play_bias_curve(p[:3], v[:3], w) is None

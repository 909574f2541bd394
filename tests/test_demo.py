"""The built-in sample and the demo pipeline end to end."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from jawgauge.cli import main
from jawgauge.pipeline.demo import SAMPLE_COMMAND, DemoConfig, format_summary, run_demo, sample_path
from jawgauge.pipeline.simulate import SimulationSpec, simulate_recording
from jawgauge.recording import load_recording


def test_sample_is_what_its_command_makes(tmp_path):
    shipped = sample_path()
    argv = list(SAMPLE_COMMAND)
    argv[1] = str(tmp_path / "again")
    assert main(argv) == 0
    for name in ("drive.csv", "truth.csv", "jaw.csv", "meta.json"):
        assert (tmp_path / "again" / name).read_bytes() == (shipped / name).read_bytes(), name
    size_mb = sum(p.stat().st_size for p in shipped.iterdir()) / 1e6
    assert size_mb < 5, "the built-in sample must stay a few MB"


def test_sample_is_the_seed_experiment():
    rec = load_recording(sample_path())
    assert rec.meta["instrument"] == "seed" and rec.meta["simulation"]["profile"] == "sine"
    assert rec.drive.rate_hz == pytest.approx(1000.0) and rec.drive.t_s[-1] >= 23.9
    err = rec.drive.expected_deg - rec.truth.jaw_angle_deg
    assert 3.0 < np.mean(np.abs(err[rec.drive.t_s > 1 / 0.47])) < 3.9  # the seed's 3.441 deg, uncompensated


@pytest.mark.slow
def test_demo_end_to_end_on_a_short_sample(tmp_path):
    from jawgauge.rerun_log import CONTRACT_PATHS, read_blueprint_views, read_rrd

    sample = tmp_path / "sample"
    simulate_recording(sample, SimulationSpec(duration_s=8.0, seed=5, camera_fps=25, video=False))
    quick = DemoConfig(cycles=3, train_kwargs={"duration_s": 12.0, "rounds": 1, "closed_loop_duration_s": 6.0, "closed_loop_profiles": ("sine",)})
    res = run_demo(tmp_path / "demo", sample=sample, config=quick, show_progress=False)
    s = res.summary
    out = tmp_path / "demo"
    # every stage left its machine-readable result
    for rel in ("angles.csv", "recording/jaw.csv", "recording/sync.json", "model/model.json", "model/report.json",
                "evaluate/evaluation.json", "evaluate/cycles.csv", "diagnose/diagnosis.json", "summary.json",
                "report/cycle_error.png", "report/vision.png", "report/diagnosis.png", "demo.rrd"):
        assert (out / rel).is_file(), rel
    assert json.loads((out / "summary.json").read_text())["diagnose"]["verdict"] == s["diagnose"]["verdict"]
    # the camera measured the jaw within a few Cramér–Rao bounds (clock jitter adds ~speed x 50 µs)
    assert s["vision"]["ok_frames"] >= 0.95 * s["vision"]["frames"]
    assert s["vision"]["rms_error_deg"] < 0.02
    # sync found the true clock (the seed instrument's cable lag biases the angle method by < 1 ms)
    assert abs(s["sync"]["offset_error_s"]) < 2e-3 and abs(s["sync"]["drift_error_ppm"]) < 50
    # no trigger, no --lag-s: the stated σ covers the lag (the class bound), and says what it does to the MAE:
    # a clock error δ moves θe − θa by at most |θ̇e|max·δ (30°, 0.47 Hz: 88.6°/s)
    sy = s["sync"]
    assert sy["lag_limited"] and abs(sy["offset_error_s"]) <= 2 * sy["offset_sigma_s"]
    assert 0 < sy["lag_mae_shift_deg"]["max"] <= 2 * math.pi * 0.47 * 30.0 * sy["transmission_lag_sigma_s"]
    ev = s["evaluate"]
    assert ev["measured_by"] == "vision" and ev["none"]["mae_deg"] > 2.0 and ev["inverse"]["err"] > 0.5
    # the seed instrument's missing effect, seen from a rigid model, is backlash
    assert s["diagnose"]["verdict"] == "backlash"
    # one Rerun recording with the contract's paths and a blueprint
    data = read_rrd(out / "demo.rrd")
    missing = [p for p in CONTRACT_PATHS if p not in data]
    assert not missing, missing
    rec = load_recording(out / "recording")
    assert data["drive/current"].rows == len(rec.drive)
    assert data["camera/image"].rows == len(rec.frames)
    # the frames on `time` at their drive-clock instants, by the clock the demo's sync fitted (sync.json), and the log says so
    from jawgauge.recording import load_sync_clock

    t_drive = load_sync_clock(out / "recording").to_drive(rec.frames.t_s)
    np.testing.assert_allclose(data["camera/image"].time_s, t_drive, rtol=0, atol=1e-9)
    assert any("drive clock ('time') with the clock the demo's sync fitted" in r[0] for r in data["log"].columns["TextLog:text"])
    assert read_blueprint_views(out / "demo.rrd")
    text = format_summary(s)
    assert "Table 2" in text and "Table 3" in text and "diagnose verdict" in text
    assert "transmission lag" in text and "--lag-s" in text


def test_demo_refuses_a_non_empty_output(tmp_path, capsys):
    out = tmp_path / "busy"
    out.mkdir()
    (out / "mine.txt").write_text("keep")
    assert main(["demo", "--out", str(out)]) == 2
    assert "not empty" in capsys.readouterr().err and (out / "mine.txt").read_text() == "keep"

"""The transmission lag from the drive's streams (calibration/lag.py, issue 23 item 2).

Tolerances come from the physics of a viscous cable (stretch = compliance ×
torque, torque = c·speed ⇒ lag = compliance·c at first order) and from the
least-squares noise, not from observed luck.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from jawgauge.calibration.lag import Compliance, identify_compliance, lag_from_torque, sync_with_torque_lag
from jawgauge.calibration.timesync import estimate_clock_sync

OFFSET_S, DRIFT_PPM = 0.0123, 35.0


def _viscous_cable(lag_s, *, seed, duration_s=20.0, compliance=50.0):
    """Drive clock at 1 kHz; a jaw behind the motor by a viscous cable's stretch; the spindle torque that stretches it."""
    rng = np.random.default_rng(seed)
    td = np.arange(0.0, duration_s, 1e-3)
    m = 30 * np.sin(2 * np.pi * 0.47 * td) + 6 * np.sin(2 * np.pi * 1.3 * td + 0.4)
    c_v = lag_s / compliance  # N·m per deg/s, so that compliance·c_v = lag
    tau = c_v * np.gradient(m, td) + rng.normal(0.0, 1e-4, td.size)
    jaw = 0.9 * (m - compliance * c_v * np.gradient(m, td))
    return td, m, jaw, tau


def _film(td, jaw, *, seed, fps=50.0, noise_deg=0.005):
    rng = np.random.default_rng(seed)
    tc = np.arange(0.5, td[-1] - 0.5, 1.0 / fps)
    t_true = tc * (1 + DRIFT_PPM * 1e-6) + OFFSET_S
    return tc, np.interp(t_true, td, jaw) + rng.normal(0.0, noise_deg, tc.size)


def test_compliance_is_identified_to_the_least_squares_noise():
    rng = np.random.default_rng(3)
    td = np.arange(0.0, 20.0, 1e-3)
    m = 30 * np.sin(2 * np.pi * 0.3 * td)
    tau = 0.02 * np.sin(2 * np.pi * 1.7 * td) + 0.01 * np.sign(np.cos(2 * np.pi * 0.3 * td))
    noise = 0.01
    jaw = 0.9 * (m - 40.0 * tau) + 1.5 * np.sign(np.cos(2 * np.pi * 0.3 * td)) + rng.normal(0.0, noise, td.size)
    c = identify_compliance(m, jaw, tau)
    se = noise / (0.9 * np.std(0.02 * np.sin(2 * np.pi * 1.7 * td)) * math.sqrt(c.n_samples))
    assert abs(c.deg_per_Nm - 40.0) < 5 * se
    assert c.source == "encoders" and math.isfinite(c.sigma_deg_per_Nm)


@pytest.mark.parametrize("lag_s", [0.002, 0.008])
def test_the_lag_of_a_viscous_cable_is_the_compliance_times_the_viscous_load(lag_s):
    td, m, jaw, tau = _viscous_cable(lag_s, seed=1)
    tc, th = _film(td, jaw, seed=2)
    plain = estimate_clock_sync(tc, th, None, td, m)
    assert abs(plain.offset_s - OFFSET_S) > lag_s / 2  # the plain angle fit keeps the lag in its offset
    est = lag_from_torque(tc, th, None, td, m, tau, Compliance(50.0, 0.0), model_floor_s=0.0)
    # first order: stretch = L·ṁ is m(t) − m(t − L) up to L²·m̈/2 (< 1 µs here); the two fits share the frames
    assert abs(est.lag_s - lag_s) < 3 * math.sqrt(2) * plain.clock_offset_ref_sigma_s + 20e-6
    assert est.model_sigma_s == pytest.approx(0.3 * abs(est.lag_s) / math.sqrt(3))


def test_a_compliance_known_to_20_percent_is_covered_by_its_sigma():
    lag_s = 0.006
    td, m, jaw, tau = _viscous_cable(lag_s, seed=4)
    tc, th = _film(td, jaw, seed=5)
    s, est = sync_with_torque_lag(tc, th, None, td, m, tau, Compliance(60.0, 12.0), model_fraction=0.0, model_floor_s=0.0)
    assert est.compliance_sigma_s == pytest.approx(abs(est.lag_s) * 0.2)
    # the lag comes out 20 % large (60 for 50): one σ of the compliance
    assert abs(s.offset_s - OFFSET_S) <= 2 * s.offset_sigma_s + 20e-6
    assert abs(s.offset_s - OFFSET_S) > 0.5 * 0.2 * lag_s
    doc = s.to_json()
    assert doc["transmission_lag_source"] == "drive streams: spindle_torque_Nm" and not doc["lag_limited"]
    assert doc["transmission_lag_sigma_s"] == pytest.approx(est.sigma_s)


def _seed_instrument_torque_sync():
    """The seed instrument's 0.47 Hz sine filmed at 50 fps, synced with its drum torque (1 mN·m noise) and K known to 10 %."""
    from jawgauge.control.plant import PlantConfig, simulate_plant
    from jawgauge.control.profiles import motion_profile

    t, e = motion_profile("sine", duration_s=12.0, frequency_hz=0.47, amplitude_deg=30.0)
    cfg = PlantConfig.seed_instrument()
    r = simulate_plant(t, e, cfg, rng=np.random.default_rng(100))
    rng = np.random.default_rng(200)
    tc = np.arange(0.5, r.t_s[-1] - 0.5, 0.02)
    th = np.interp(tc * (1 + DRIFT_PPM * 1e-6) + OFFSET_S, r.t_s, r.jaw_angle_deg) + rng.normal(0, 0.005, tc.size)
    tau = r.cable_torque_Nm + rng.normal(0.0, 1e-3, r.t_s.size)
    K = cfg.effective_parameters()["drive_stiffness_Nm_per_rad"]
    s, est = sync_with_torque_lag(tc, th, None, r.t_s, r.motor_angle_deg, tau, Compliance.from_stiffness(K, 0.10), model_floor_s=0.0)
    return s, est, cfg


def test_seed_instrument_with_its_cable_torque_is_covered_and_overshoots_by_at_most_the_idlers_share():
    s, est, cfg = _seed_instrument_torque_sync()
    err = s.offset_s - OFFSET_S
    # the seed's jaw mode (54 Hz, ζ 0.08 by its pulleys' viscous load) lags the motor by ~0.6 ms
    assert 0.3e-3 < est.lag_s < 1.0e-3
    assert abs(err) <= 2 * s.offset_sigma_s + 20e-6
    # the drum's torque also holds the idlers' loads, which do not stretch the span to the jaw: the
    # correction can overshoot by at most their share of the viscous load (no more than the model allowance)
    B = cfg.effective_parameters()["pulley_viscous_Nms"]
    idler_share = 1 - B[cfg.effective_parameters()["jaw_index"]] / sum(B)
    assert idler_share <= est.model_fraction
    assert abs(err) <= idler_share * est.lag_s + 2 * est.fit_sigma_s + 20e-6


def test_a_torque_column_of_the_wrong_length_is_refused_by_name():
    td, m, jaw, tau = _viscous_cable(0.002, seed=6)
    tc, th = _film(td, jaw, seed=7)
    with pytest.raises(ValueError, match="spindle_torque_Nm"):
        lag_from_torque(tc, th, None, td, m, tau[:-5], Compliance(50.0, 0.0))
    with pytest.raises(ValueError, match="compliance cannot be identified"):
        identify_compliance(m, jaw, np.zeros_like(m))


def _torque_recording(tmp_path, lag_s, *, with_torque=True):
    """A frames-only recording folder whose drive.csv has the viscous cable's spindle torque, and its angles.csv."""
    import cv2

    from jawgauge.io import write_csv
    from jawgauge.recording import DriveStream, FramesStream, Recording, write_recording

    td, m, jaw, tau = _viscous_cable(lag_s, seed=8, duration_s=14.0)
    tc, th = _film(td, jaw, seed=9)
    frame = np.arange(tc.size)
    rec = Recording(meta={"notes": "test_lag"},
                    drive=DriveStream(t_s=td, motor_angle_deg=m, motor_current_A=np.zeros(td.size), command_deg=m,
                                      spindle_torque_Nm=tau if with_torque else None),
                    frames=FramesStream(frame=frame, t_s=tc, image_dir=tmp_path / "unused"))

    def frame_writer(folder):
        (folder / "frames").mkdir()
        for n in frame:
            cv2.imwrite(str(folder / "frames" / f"{int(n):06d}.png"), np.zeros((4, 4), np.uint8))

    path = write_recording(tmp_path / "rec", rec, frame_writer=frame_writer)
    write_csv(path / "angles.csv", {"frame": frame, "time_s": tc, "angle_deg": th, "theta_deg": th,
                                    "sigma_deg": np.full(tc.size, 0.005), "ok": np.ones(tc.size, np.int64)},
              {"frame": "%d", "time_s": "%.9f", "ok": "%d"})
    return path


def test_cli_sync_takes_the_lag_from_the_drive_torque(tmp_path, capsys):
    import json

    from jawgauge.cli import main

    lag_s = 0.005
    path = _torque_recording(tmp_path, lag_s)
    assert main(["sync", str(path), "--out", str(tmp_path / "plain")]) == 0
    plain = json.loads((tmp_path / "plain" / "sync.json").read_text())
    assert plain["lag_limited"] and abs(plain["offset_s"] - OFFSET_S) > lag_s / 2
    assert main(["sync", str(path), "--cable-compliance", "50", "--cable-compliance-sigma", "5", "--lag-model-floor-s", "0"]) == 0
    out = capsys.readouterr().out
    assert "NOT TRUSTED" not in out.splitlines()[-1]
    doc = json.loads((path / "sync.json").read_text())
    assert doc["transmission_lag_source"] == "drive streams: spindle_torque_Nm" and not doc["lag_limited"]
    assert doc["torque_lag"]["compliance"]["deg_per_Nm"] == 50.0
    assert abs(doc["offset_s"] - OFFSET_S) <= 2 * doc["offset_sigma_s"] + 20e-6
    assert doc["offset_sigma_s"] < 0.2 * plain["offset_sigma_s"]
    # evaluate on the synced recording: the torque route's lag σ (from its sync.json) moves each cycle's MAE,
    # by at most |dθe/dt|max·σ
    assert main(["evaluate", str(path), "--out", str(tmp_path / "ev")]) == 0
    out = capsys.readouterr().out
    assert "measured and synced them first" not in out and "from its sync.json" in out and "moves a cycle's MAE by up to" in out
    e = json.loads((tmp_path / "ev" / "evaluation.json").read_text())["recorded"][path.name]
    assert e["measured_by"] == "jaw.csv" and e["sync"]["from"] == "sync.json"
    shift = e["lag_mae_shift_deg"]
    assert shift["sigma_s"] == doc["transmission_lag_sigma_s"] > 0
    from jawgauge.recording import load_recording

    rec = load_recording(path)
    assert 0 < shift["max"] <= np.max(np.abs(np.gradient(rec.drive.command_deg, rec.drive.t_s))) * shift["sigma_s"] * 1.01


def test_cli_sync_without_a_torque_column_names_drive_csv(tmp_path, capsys):
    from jawgauge.cli import main

    path = _torque_recording(tmp_path, 0.002, with_torque=False)
    assert main(["sync", str(path), "--cable-compliance", "50"]) == 2
    err = capsys.readouterr().err
    assert "drive.csv" in err and "spindle_torque_Nm" in err
    assert not (path / "sync.json").exists()


def test_the_compliance_comes_from_the_frames_when_the_torque_does_more_than_follow_the_speed():
    from jawgauge.calibration.lag import identify_compliance_from_frames

    lag_s, compliance, noise = 0.004, 50.0, 0.005
    td, m, _, tau_v = _viscous_cable(lag_s, seed=10, compliance=compliance)
    tau_x = 0.01 * np.sin(2 * np.pi * 1.7 * td + 0.3)  # a load that does not follow the speed
    tau = tau_v + tau_x
    jaw = 0.9 * (m - compliance * tau)
    tc, th = _film(td, jaw, seed=11, noise_deg=noise)
    plain = estimate_clock_sync(tc, th, None, td, m)
    c = identify_compliance_from_frames(tc, th, None, td, m, tau, plain)
    assert c.source == "frames"
    # least squares on ~n frames: se = noise / (g · RMS of the independent torque · √n)
    se = noise / (0.9 * 0.01 / math.sqrt(2) * math.sqrt(c.n_samples))
    assert abs(c.deg_per_Nm - compliance) < 5 * se + 0.01 * compliance  # 1 %: the 25 ms smoothing of the 1.7 Hz load
    s, est = sync_with_torque_lag(tc, th, None, td, m, tau, c, model_floor_s=0.0)
    assert abs(s.offset_s - OFFSET_S) <= 2 * s.offset_sigma_s + 20e-6
    # a torque that only follows the speed leaves the compliance to the noise: refused
    _, th_v = _film(td, 0.9 * (m - compliance * tau_v), seed=12, noise_deg=noise)
    with pytest.raises(ValueError, match="cannot be identified"):
        identify_compliance_from_frames(tc, th_v, None, td, m, tau_v, estimate_clock_sync(tc, th_v, None, td, m))


def test_cli_sync_summary_names_the_part_of_sigma_that_keeps_it_from_the_target(tmp_path, capsys):
    """The torque route (#23 done-when): when 2σ exceeds the 100 µs target, the line says which part of σ and the fix."""
    import json

    from jawgauge.calibration.timesync import OFFSET_SIGMA_PARTS
    from jawgauge.cli import main

    path = _torque_recording(tmp_path, 0.005)
    cases = {  # the options → the part that must dominate: a 20 % compliance gives 1 ms; the 15 ms floor gives 8.7 ms
        "compliance": ["--cable-compliance", "50", "--cable-compliance-sigma", "10", "--lag-model-floor-s", "0"],
        "lag_model": ["--cable-compliance", "50", "--cable-compliance-sigma", "0.5"],
    }
    for dominant, opts in cases.items():
        out_dir = tmp_path / dominant
        assert main(["sync", str(path), "--out", str(out_dir)] + opts) == 0
        line = capsys.readouterr().out.strip().splitlines()[-1]
        doc = json.loads((out_dir / "sync.json").read_text())
        b = doc["offset_sigma_budget"]
        # the parts are the ones sync added in quadrature: they make up the stated σ
        assert math.sqrt(sum(v * v for v in b["parts_s"].values())) == pytest.approx(doc["offset_sigma_s"], rel=1e-9)
        assert set(b["parts_s"]) == {"fit", "lag_model", "compliance", "lag_fit", "lag_change"}
        assert b["dominant"] == dominant and not b["assures_target"]
        assert max(b["parts_s"], key=b["parts_s"].get) == dominant
        assert "NOT ASSURED" in line and OFFSET_SIGMA_PARTS[dominant][0] in line and "--method trigger" in line and "--lag-s S" in line
        assert doc["offset_sigma_warning"] in line
        assert ("--cable-compliance-sigma" in line) == (dominant == "compliance")
        assert abs(doc["offset_s"] - OFFSET_S) <= 2 * doc["offset_sigma_s"] + 20e-6
    # the class-bound route keeps its NOT TRUSTED sentence; its budget names the class bound
    assert main(["sync", str(path), "--out", str(tmp_path / "plain")]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    doc = json.loads((tmp_path / "plain" / "sync.json").read_text())
    assert "NOT TRUSTED" in line and doc["offset_sigma_budget"]["dominant"] == "instrument_class_lag"


def test_the_seed_instrument_budget_says_what_keeps_its_torque_lag_above_100_us():
    """The seed without a trigger: σ ≈ 150 µs from the torque's model allowance (the idlers' share), so 100 µs is not assured."""
    from jawgauge.calibration.timesync import offset_sigma_budget

    s, est, _ = _seed_instrument_torque_sync()
    b = offset_sigma_budget(s, est.sigma_parts())
    assert b.sigma_s == pytest.approx(s.offset_sigma_s, rel=1e-9)
    # 2σ > 100 µs: not assured, and it says so; the lag's model allowance (0.3·lag/√3) outweighs the compliance's 10 %
    assert not b.assures_target and b.dominant == "lag_model" and b.fixes == ("method", "lag_s")
    assert dict(b.parts_s)["lag_model"] > dict(b.parts_s)["compliance"] > dict(b.parts_s)["fit"]

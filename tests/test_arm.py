"""Seed 001's arm rig end to end: simulate → measure every joint from one frame → identify → diagnose; Rerun read back."""

from __future__ import annotations

import json

import numpy as np
import pytest

from jawgauge.calibration.arm_discrepancy import diagnose_arm
from jawgauge.calibration.repeatability import repeatability
from jawgauge.cli import main
from jawgauge.control.arm import ArmConfig, planar_positions_mm, simulate_poses
from jawgauge.control.wire import protocol_joint_angles_deg
from jawgauge.io import read_csv_columns
from jawgauge.pipeline.arm import load_arm_rig
from jawgauge.poses import PosesTable, read_poses_csv
from jawgauge.rerun_log import CAMERA_TIME, read_rrd


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    d = tmp_path_factory.mktemp("arm")
    assert main(["simulate", str(d / "rig"), "--instrument", "arm6", "--image-size", "800x600", "--step-deg", "10",
                 "--validation-poses", "12", "--seed", "5"]) == 0
    assert main(["measure", str(d / "rig"), "--joints", str(d / "rig" / "joints.json"), "--out", str(d / "joints.csv"),
                 "--poses", str(d / "poses.csv"), "--rrd", str(d / "joints.rrd")]) == 0
    return d


def test_every_joint_from_one_frame_beats_avm(rig, tmp_path):
    r = load_arm_rig(rig / "rig")
    t = read_poses_csv(rig / "poses.csv")
    assert len(t) == len(r.frame) == 66 and t.heldout.sum() == 12
    err = t.joint_deg - r.truth
    sigma = t.sigma_deg
    # the reported 1-sigma holds: errors within 5 sigma, RMS of the normalised errors near 1
    assert np.all(np.abs(err) < 5 * sigma + 1e-3), np.abs(err / sigma).max()
    z = np.sqrt(np.mean((err / sigma) ** 2))
    assert 0.5 < z < 2.0, z
    assert np.sqrt(np.mean(err**2)) < 0.05
    # seed 001's AVM on the same frames: an order of magnitude worse
    assert main(["measure", str(rig / "rig"), "--joints", str(rig / "rig" / "joints.json"), "--joints-method", "avm",
                 "--out", str(tmp_path / "avm.csv"), "--poses", str(tmp_path / "avm_poses.csv")]) == 0
    avm = read_poses_csv(tmp_path / "avm_poses.csv")
    rows = np.searchsorted(r.frame, np.arange(len(r.frame)))
    avm_rms = np.sqrt(np.mean((avm.joint_deg - r.truth[rows[: len(avm)]]) ** 2)) if len(avm) == len(r.frame) else np.inf
    assert avm_rms > 3 * np.sqrt(np.mean(err**2))


def test_identify_measured_poses_at_the_noise_floor(rig, capsys):
    assert main(["identify", str(rig / "poses.csv"), "--out", str(rig / "id"), "--method", "lm"]) == 0
    res = json.loads((rig / "id" / "identification.json").read_text())
    assert res["rank"] == 17
    r = load_arm_rig(rig / "rig")
    truth = ArmConfig.seeded(5).true_model
    t = read_poses_csv(rig / "poses.csv")
    held = t.subset(t.heldout)
    floor = np.sqrt(np.mean((truth.motor_angles_deg(held.joint_deg) - held.motor_deg) ** 2))
    assert res["heldout"]["motor_rms_deg_identified"] <= 1.5 * floor, (res["heldout"], floor)
    assert res["heldout"]["motor_rms_deg_nominal"] > 5 * floor
    assert r.meta["arm"]["manufacturing_errors_mm"]["h2"] == pytest.approx(truth["h2"] - 2.18)


def test_rerun_has_each_links_line_and_the_angles(rig):
    data = read_rrd(rig / "joints.rrd")
    assert data["camera/image"].rows == 66
    assert data["camera/links/link3"].rows == 66
    assert data["arm/joint/2"].rows == 66 and data["arm/joint/2/truth"].rows == 66 and data["arm/motor/6"].rows == 66
    assert main(["identify", str(rig / "poses.csv"), "--out", str(rig / "id2"), "--method", "lm"]) == 0
    ident = read_rrd(rig / "id2" / "identification.rrd")
    assert ident["identify/4/before"].rows == 54 and ident["identify/4/after"].rows == 54
    # Rerun contract: `time` is the drive clock. The rig's frames (no sync.json) are on `camera_time`, frames.csv's t_s,
    # and `frame`; a poses table has no time, so identify's rows are on `frame` alone, at their pose number
    cam = read_csv_columns(rig / "rig" / "frames.csv", ["frame", "t_s"], integer=["frame"])
    for path in ("camera/image", "camera/links/link3", "arm/joint/2", "arm/joint/2/truth", "arm/motor/6"):
        np.testing.assert_array_equal(data[path].frame, cam["frame"])
        np.testing.assert_allclose(data[path].timelines[CAMERA_TIME], cam["t_s"], rtol=0, atol=1e-9)
    poses = read_poses_csv(rig / "poses.csv")
    np.testing.assert_array_equal(ident["arm/joint/1"].frame, np.arange(len(poses)))
    np.testing.assert_array_equal(ident["identify/4/before"].frame, np.flatnonzero(~poses.heldout))
    for run in (data, ident):
        assert not any(np.isfinite(e.time_s).any() for e in run.values() if e.time_s is not None), "camera seconds or pose numbers on `time`"
    assert all(CAMERA_TIME not in e.timelines for e in ident.values())
    before = np.abs(ident["identify/4/before"].scalars).mean()
    after = np.abs(ident["identify/4/after"].scalars).mean()
    assert after < before / 3


def _table(effects, seed=1, n_val=40):
    arm = ArmConfig.seeded(seed, effects=effects)
    rng = np.random.default_rng(seed)
    targets = np.vstack([protocol_joint_angles_deg(), rng.uniform(-40, 40, (n_val, 6))])
    q, m, _ = simulate_poses(targets, arm, rng)
    q = q + rng.normal(0, 0.02, q.shape)  # the camera's noise
    return PosesTable(q, m, heldout=np.r_[np.zeros(102, bool), np.ones(n_val, bool)])


def test_the_hidden_dead_band_is_named_and_the_unseen_gap_shrinks():
    diag = diagnose_arm(_table((("dead_band", 0.4),)))
    assert diag["verdict"] == "dead_band"
    f = diag["found"][0]
    assert np.allclose(f["params"]["width_deg"], 0.4, atol=0.05)
    assert f["gap_after"]["heldout_motor_rms_deg"] < f["gap_before"]["heldout_motor_rms_deg"] / 4
    assert "direction" in f["where"]


@pytest.mark.parametrize("effects", [(), (("elasticity", 0.3),)])
def test_no_false_alarm_and_elasticity_is_absorbed(effects):
    t = _table(effects, seed=2)
    diag = diagnose_arm(t)
    assert diag["verdict"] == "none"
    # absorbed: the identified model predicts unseen poses at the camera's noise floor
    floor = 0.02 * 0.73 * np.sqrt(3)  # 0.02 deg per joint through a typical wire's gain and three coupled joints
    assert diag["baseline_gap"]["heldout_motor_rms_deg"] < 1.5 * floor


def test_repeatability_is_iso_9283():
    rng = np.random.default_rng(0)
    p = rng.normal(0, 1e-4, (5, 3)) + [0.1, 0.2, 0.0]
    r = repeatability(p, commanded_m=[0.1, 0.2, 0.0])
    bary = p.mean(0)
    l = np.sqrt(((p - bary) ** 2).sum(1))
    assert r["rp_m"] == pytest.approx(l.mean() + 3 * np.sqrt(((l - l.mean()) ** 2).sum() / 4))
    assert r["ap_m"] == pytest.approx(np.linalg.norm(bary - [0.1, 0.2, 0.0]))
    assert planar_positions_mm([[0] * 6]).shape == (1, 7, 2)


def test_every_joint_on_frames_of_the_second_camera():
    """Frames drawn apart from arm_render (supersampled polygons, a sampled PSF, vignetting, a light gradient): σ still holds."""
    from jawgauge.validation.arm_scene import render_arm_pose
    from jawgauge.validation.polyrender import PSF
    from jawgauge.vision.arm_render import ArmView, frame_fits
    from jawgauge.vision.joints import joints_config_for, measure_joints_image

    view = ArmView().scaled((800, 600))
    rng = np.random.default_rng(4)
    poses = [q for q in rng.uniform(-35, 35, (20, 6)) if frame_fits(q, view, 8.0)][:6]
    cfg = joints_config_for(view)
    err, sigma = [], []
    for q in poses:
        img = render_arm_pose(q, view.to_dict(), rng=rng, psf=PSF.from_rms(1.0), vignetting=0.18, light_gradient=0.1)
        m = measure_joints_image(img, cfg)
        err.append(m.joint_deg - q)
        sigma.append(m.joint_sigma_deg)
    err, sigma = np.array(err), np.array(sigma)
    assert len(poses) == 6 and np.isfinite(err).all()
    # 36 joint angles: each within 5 σ, and the RMS of error/σ inside chi-square's 99.9 % band for 36 draws
    assert np.all(np.abs(err) < 5 * sigma), np.abs(err / sigma).max()
    z = np.sqrt(np.mean((err / sigma) ** 2))
    assert 0.6 < z < 1.45, z

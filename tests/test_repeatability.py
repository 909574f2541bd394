"""ISO 9283 repeatability from trajectories: the estimator, stops and targets, `jawgauge repeatability`, and the chain from rendered frames."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from jawgauge.calibration.repeatability import find_dwells, pose_statistics, read_trajectory, repeatability, trajectory_repeatability
from jawgauge.cli import main
from jawgauge.frames import write_image_folder
from jawgauge.io import ParameterError, write_csv
from jawgauge.rerun_log import CAMERA_TIME, TEXT_LOG, read_rrd
from jawgauge.validation.markers import MarkerScene, facing_rvec, render_sequence
from jawgauge.validation.trajectories import iso_rp_m, population_rp_m, visit_targets
from jawgauge.vision.camera import CameraModel

TARGETS = np.array([[-0.04, -0.03, 0.50], [0.04, -0.03, 0.50], [0.04, 0.03, 0.52], [-0.04, 0.03, 0.48]])  # P1..P4, camera frame
TRACK_SIGMA_M = np.array([1e-5, 1e-5, 1e-4])  # what a camera sees of a marker at 0.5 m: depth ten times worse than across


def _traj_csv(path, t, xyz, ok=None, marker_id=0):
    n = len(t)
    ok = np.ones(n, int) if ok is None else ok
    z = np.zeros(n)
    write_csv(path, {"frame": np.arange(n), "time_s": t, "marker_id": np.full(n, marker_id), "x_m": xyz[:, 0], "y_m": xyz[:, 1],
                     "z_m": xyz[:, 2], "rx_rad": z, "ry_rad": z, "rz_rad": z, "reproj_px": z, "ok": ok})
    return path


def test_pose_statistics_match_an_independent_formula():
    rng = np.random.default_rng(0)
    for n in (2, 5, 30):
        P = rng.normal(0, 1e-3, (n, 3)) + [0.1, 0.2, 0.5]
        s = pose_statistics(P, commanded_m=[0.1, 0.2, 0.5])
        assert s.rp_m == pytest.approx(iso_rp_m(P), rel=1e-12)
        assert s.ap_m == pytest.approx(float(np.linalg.norm(P.mean(axis=0) - [0.1, 0.2, 0.5])), rel=1e-12)
        d = repeatability(P, commanded_m=[0.1, 0.2, 0.5])  # the plain-data entry of one target
        assert d["rp_m"] == s.rp_m and d["ap_m"] == s.ap_m and d["barycentre_m"] == s.barycentre_m.tolist()
    flat = repeatability([[0.0, 0.0], [2e-3, 0.0]], commanded_m=[1e-3, 1e-3])
    assert flat["l_mean_m"] == pytest.approx(1e-3) and flat["ap_m"] == pytest.approx(1e-3)
    with pytest.raises(ValueError):
        repeatability([[0.0, 0.0, 0.0]])
    one = pose_statistics([[0.0, 0.0, 0.0]])
    assert one.l_mean_m == 0.0 and math.isnan(one.rp_m) and one.ap_m is None
    # the population's RP of an isotropic scatter (Maxwell-distributed distances) against a large sample
    big = np.random.default_rng(1).normal(0, 1e-3, (400_000, 3))
    assert iso_rp_m(big) == pytest.approx(population_rp_m(1e-3), rel=2e-3)


def _seed_experiment(seed=4):
    tr = visit_targets(TARGETS, repetitions=5, dwell_s=1.0, move_s=0.8, rate_hz=30.0, repeat_sigma_m=5e-4, seed=seed)
    noisy = tr.position_m + np.random.default_rng(seed + 100).normal(0, 1, tr.position_m.shape) * TRACK_SIGMA_M
    return tr, noisy


def test_stops_targets_and_rp_of_the_seed_experiment():
    """P1..P4 five times: every stop found and assigned, RP within 5 % of the ISO figure of the positions the robot reached."""
    tr, noisy = _seed_experiment()
    res = trajectory_repeatability(tr.t_s, noisy, targets=(["P1", "P2", "P3", "P4"], TARGETS))
    assert len(res.dwells) == 20
    assert res.labels.tolist() == tr.target_index.tolist()
    n_samples = np.array([d.n_samples for d in res.dwells])
    attained = np.array([d.position_m for d in res.dwells])
    # each stop is the mean of its samples: within 5 sigma of the truth per axis
    assert np.all(np.abs(attained - tr.attained_m) < 5 * TRACK_SIGMA_M / np.sqrt(n_samples)[:, None])
    for k, tg in enumerate(res.targets):
        truth = tr.attained_m[tr.target_index == k]
        assert tg.id == f"P{k + 1}" and tg.stats.n == 5
        assert tg.stats.rp_m == pytest.approx(iso_rp_m(truth), rel=0.05)
        assert tg.stats.ap_m == pytest.approx(float(np.linalg.norm(truth.mean(axis=0) - TARGETS[k])), abs=5 * np.linalg.norm(TRACK_SIGMA_M) / np.sqrt(25))
    # without commanded targets the stops cluster into the same four, numbered as first reached
    auto = trajectory_repeatability(tr.t_s, noisy)
    assert [t.id for t in auto.targets] == ["T1", "T2", "T3", "T4"] and auto.labels.tolist() == tr.target_index.tolist()
    assert all(t.stats.ap_m is None for t in auto.targets)


def test_repeatability_cli_writes_the_contract(tmp_path):
    tr, noisy = _seed_experiment(seed=9)
    traj = _traj_csv(tmp_path / "traj.csv", tr.t_s, noisy, marker_id=7)
    write_csv(tmp_path / "targets.csv", {"id": ["P1", "P2", "P3", "P4"], "x_m": TARGETS[:, 0], "y_m": TARGETS[:, 1], "z_m": TARGETS[:, 2]})
    out = tmp_path / "rep"
    assert main(["repeatability", str(traj), "--targets", str(tmp_path / "targets.csv"), "--out", str(out), "--rrd", str(tmp_path / "r.rrd")]) == 0
    doc = json.loads((out / "repeatability.json").read_text())
    assert doc["format"] == "jawgauge-repeatability/1" and doc["marker_id"] == 7
    assert [t["id"] for t in doc["targets"]] == ["P1", "P2", "P3", "P4"]
    for k, t in enumerate(doc["targets"]):
        assert set(t) >= {"id", "n", "barycentre_m", "l_mean_m", "s_l_m", "rp_m", "ap_m"}
        assert t["n"] == 5 and t["rp_m"] == pytest.approx(t["l_mean_m"] + 3 * t["s_l_m"], rel=1e-12)
        assert t["rp_m"] == pytest.approx(iso_rp_m(tr.attained_m[tr.target_index == k]), rel=0.05)
    assert (out / "repeatability.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len((out / "dwells.csv").read_text().splitlines()) == 21
    assert (out / "repeatability.csv").read_text().splitlines()[0] == "target,n,x_m,y_m,z_m,l_mean_m,s_l_m,rp_m,ap_m"
    # Rerun contract: `time` is the drive clock; a trajectory's time_s is the camera's, so the path is on `camera_time` and `frame`
    data = read_rrd(tmp_path / "r.rrd")
    e, rows = data["world/marker_7"], read_trajectory(traj)
    np.testing.assert_array_equal(e.frame, rows.frame)
    np.testing.assert_allclose(e.timelines[CAMERA_TIME], rows.t_s, rtol=0, atol=1e-9)  # the CSV's time_s, to the nanosecond
    assert not any(np.isfinite(e.time_s).any() for e in data.values() if e.time_s is not None), "camera seconds on `time`"
    assert data["world/targets"].static and any("repeatability:" in r[0] for r in data[TEXT_LOG].columns["TextLog:text"])


def test_bad_trajectories_exit_2(tmp_path, capsys):
    t = np.arange(0, 5, 1 / 30)
    moving = np.column_stack([0.02 * t, 0 * t, 0.5 + 0 * t]) + np.random.default_rng(0).normal(0, 1e-5, (t.size, 3))
    assert main(["repeatability", str(_traj_csv(tmp_path / "moving.csv", t, moving)), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "no stop of 0.5 s or longer" in err and "lower --min-dwell-s / raise --speed-m-per-s" in err
    with pytest.raises(ParameterError, match="no stop") as e:
        find_dwells(t, moving)
    # from Python the fix names the parameters; the flags are the front door's
    assert e.value.parameters == ("min_dwell_s", "speed_m_per_s") and "--" not in str(e.value)
    assert "lower min_dwell_s / raise speed_m_per_s" in str(e.value)
    still = np.tile([0.0, 0.0, 0.5], (t.size, 1))
    two = tmp_path / "two.csv"
    a, b = _traj_csv(tmp_path / "a.csv", t, still, marker_id=1), _traj_csv(tmp_path / "b.csv", t, still, marker_id=2)
    two.write_text(a.read_text() + "".join(b.read_text().splitlines(keepends=True)[1:]))
    assert main(["repeatability", str(two), "--out", str(tmp_path / "o")]) == 2
    assert "holds markers [1, 2]" in capsys.readouterr().err
    assert main(["repeatability", str(two), "--marker", "3", "--out", str(tmp_path / "o")]) == 2
    none_ok = _traj_csv(tmp_path / "none.csv", t, still, ok=np.zeros(t.size, int))
    assert main(["repeatability", str(none_ok), "--out", str(tmp_path / "o")]) == 2
    assert "has no ok row" in capsys.readouterr().err
    no_time = tmp_path / "notime.csv"
    lines = a.read_text().splitlines()
    no_time.write_text("\n".join([lines[0]] + [",".join(f if i != 1 else "" for i, f in enumerate(ln.split(","))) for ln in lines[1:]]) + "\n")
    assert main(["repeatability", str(no_time), "--out", str(tmp_path / "o")]) == 2
    assert "re-run the tracking with track-markers --fps" in capsys.readouterr().err
    with pytest.raises(ParameterError, match="time_s is empty") as e:
        read_trajectory(no_time)
    assert e.value.parameter == "fps" and "--" not in str(e.value) and "notime.csv, line 2" in str(e.value)
    bad_targets = tmp_path / "targets.csv"
    bad_targets.write_text("x_m,y_m,z_m\n0,0,0.5\n")
    assert main(["repeatability", str(a), "--targets", str(bad_targets), "--out", str(tmp_path / "o")]) == 2
    assert "'id' is missing" in capsys.readouterr().err
    assert not (tmp_path / "o" / "repeatability.json").exists()


def test_from_rendered_frames_to_rp(tmp_path):
    """The whole chain: a marker on a robot visiting two targets three times, rendered, tracked, its RP."""
    cam = CameraModel.ideal((640, 480), 800.0)
    cam.to_json(tmp_path / "camera.json")
    targets = TARGETS[:2]
    tr = visit_targets(targets, repetitions=3, dwell_s=0.6, move_s=0.3, rate_hz=20.0, repeat_sigma_m=6e-4, seed=2)
    rv = [facing_rvec(18.0, 8.0, spin_deg=15.0)] * len(tr.t_s)
    frames = list(render_sequence(MarkerScene(size_m=0.04, marker_id=2), cam.K, None, rv, tr.position_m, cam.image_size,
                                  times_s=tr.t_s, blur_px=0.8, noise_dn=2.0, seed=5, supersample=3))
    write_image_folder(tmp_path / "frames", [f[2] for f in frames], [f[0] for f in frames])
    traj = tmp_path / "traj.csv"
    assert main(["track-markers", str(tmp_path / "frames"), "--camera", str(tmp_path / "camera.json"), "--dict", "DICT_4X4_50",
                 "--size-m", "0.04", "--fps", "20", "--out", str(traj)]) == 0
    assert main(["repeatability", str(traj), "--out", str(tmp_path / "rep"), "--min-dwell-s", "0.4"]) == 0
    doc = json.loads((tmp_path / "rep" / "repeatability.json").read_text())
    assert [t["n"] for t in doc["targets"]] == [3, 3]
    for k, t in enumerate(doc["targets"]):
        truth = tr.attained_m[tr.target_index == k]
        assert np.allclose(t["barycentre_m"], truth.mean(axis=0), atol=1e-4)
        # a 64 px marker's depth is good to some 30 um a frame, 10 um over a stop's 12 frames: far inside the 0.6 mm scatter
        assert t["rp_m"] == pytest.approx(iso_rp_m(truth), rel=0.05)

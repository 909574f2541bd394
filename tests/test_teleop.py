"""The master–slave loop: mapping, clutch, zones' force, tremor, and the teleop command measured by the tracked marker.

Tolerances: the IK stops within 1e-6 mm of its command (so a loop without a
filter follows its reference to that); a tremor of 0.3 mm RMS per master axis
is 0.15 mm at scale 0.5 (0.3 mm at the default scale 1), so a path that removed none would miss the
reference by ~0.26 mm (0.52 mm) RMS in 3-D; the marker's depth from a 48 px square at
0.2 m with corner noise ~0.05 px is good to ≈ 0.2 m·0.05/48·√2 ≈ 0.3 mm.
"""

from __future__ import annotations

import numpy as np
import pytest

from jawgauge.cli import main
from jawgauge.control.safety import SphericalZone
from jawgauge.control.teleop import TeleopConfig, default_zone, loop_figures, reach_and_grasp, rotation_about_z, run_teleop, simulate_operator
from jawgauge.io import InputError
from jawgauge.pipeline.teleop import read_master_csv, write_master_csv
from jawgauge.rerun_log import CAMERA_TIME, read_rrd


def _line(n=120, axis=0, amp=0.01):
    t = np.arange(n) / 100.0
    m = np.zeros((n, 3))
    m[:, axis] = amp * (1 - np.cos(np.pi * t / t[-1])) / 2
    return t, m


def test_increments_are_rotated_scaled_and_followed():
    t, m = _line()
    cfg = TeleopConfig(tremor_filter="none", rotation=rotation_about_z(90.0), motion_scale=0.4, zones=())
    run = run_teleop(t, m, np.ones(len(t), bool), cfg)
    moved = run.reference_mm[-1] - run.reference_mm[0]
    assert np.allclose(moved, [0.0, 0.4 * 10.0, 0.0], atol=1e-9)  # master +x 10 mm -> slave +y 4 mm
    assert np.max(np.linalg.norm(run.slave_mm - run.reference_mm, axis=1)) < 1e-5 and run.reached.all()
    # the motors are the wire model's for the IK's joints
    assert np.allclose(cfg.arm.wire.joint_angles_deg(run.motor_deg), run.joint_deg, atol=1e-9)


def test_the_clutch_reindexes():
    t, m = _line(200)
    clutch = np.ones(200, bool)
    clutch[60:140] = False  # let go: the hand goes on, the slave stays
    run = run_teleop(t, m, clutch, TeleopConfig(tremor_filter="none", rotation=np.eye(3), motion_scale=1.0, zones=()))
    assert np.allclose(run.reference_mm[60:140], run.reference_mm[59], atol=1e-12)
    # after re-engaging only the increments from there on count: the master's motion while open is dropped
    expected = (m[59, 0] - m[0, 0]) + (m[-1, 0] - m[140, 0])
    assert run.reference_mm[-1, 0] - run.reference_mm[0, 0] == pytest.approx(expected * 1e3, abs=1e-9)


def test_the_zone_pushes_the_master_back():
    cfg = TeleopConfig(tremor_filter="none", rotation=rotation_about_z(90.0), motion_scale=0.5, zones=())
    home = run_teleop(np.arange(2) / 100.0, np.zeros((2, 3)), np.ones(2, bool), cfg).reference_mm[0] * 1e-3
    zone = SphericalZone(tuple(home), 0.002)  # 2 mm about the home tip, slave frame
    cfg = TeleopConfig(tremor_filter="none", rotation=rotation_about_z(90.0), motion_scale=0.5, zones=(zone,), zone_damping_n_s_per_m=0.0)
    t, m = _line(100, axis=0, amp=0.01)  # master +x 10 mm -> slave +y 5 mm: 3 mm outside
    run = run_teleop(t, m, np.ones(100, bool), cfg)
    f = run.force_n[-1]
    # P at the slave is +y 3 mm; at the master R^T P / scale = +x... 6 mm, so F = -K * 6 mm along master x
    assert f == pytest.approx([-cfg.zone_stiffness_n_per_m * 0.006, 0.0, 0.0], abs=1e-9)
    assert np.allclose(run.force_n[:10], 0.0)


@pytest.fixture(scope="module")
def session():
    cfg = TeleopConfig(tremor_filter="wflc")
    cfg = TeleopConfig(tremor_filter="wflc", zones=(default_zone(cfg),))
    return cfg, simulate_operator(reach_and_grasp(cfg), cfg, np.random.default_rng(3))


def test_the_simulated_reach_and_grasp_is_followed_and_the_tremor_removed(session):
    cfg, s = session
    run = s.run
    assert run.reached.all()
    f = loop_figures(run.t_s, run.reference_mm, run.slave_mm, rate_hz=cfg.rate_hz, zones=cfg.zones)
    assert f.rms_mm < 1.0 and f.tremor_power_removed >= 0.9
    none = loop_figures(run.t_s, run.reference_mm, run.reference_mm + 0.0, rate_hz=cfg.rate_hz)
    assert none.tremor_power_removed == pytest.approx(0.0, abs=1e-12)
    # the operator was pushed back: the intent went beyond the zone, the slave less far
    assert np.max(np.linalg.norm(run.force_n, axis=1)) > 0.1 and 0 < f.zone_depth_mm[0]


def test_master_csv_round_trip_and_errors(tmp_path):
    t, m = _line(50)
    clutch = np.ones(50, int)
    write_master_csv(tmp_path / "m.csv", t, m, clutch)
    t2, m2, c2 = read_master_csv(tmp_path / "m.csv", 100.0)
    assert np.allclose(m2, m) and c2.all()
    text = (tmp_path / "m.csv").read_text().splitlines()
    text[5] = text[5].rsplit(",", 1)[0] + ",3"
    (tmp_path / "bad.csv").write_text("\n".join(text) + "\n")
    with pytest.raises(InputError, match="clutch is 3") as e:
        read_master_csv(tmp_path / "bad.csv", 100.0)
    assert "line 6" in str(e.value) and "bad.csv" in str(e.value)
    with pytest.raises(InputError, match="rate"):
        read_master_csv(tmp_path / "m.csv", 50.0)


def test_the_command_measures_the_slave_by_its_tracked_marker(tmp_path):
    t, m = _line(300, axis=1, amp=0.02)
    m[:, 2] = 0.004 * np.sin(2 * np.pi * 0.7 * t)
    write_master_csv(tmp_path / "master.csv", t, m, np.ones(300, int))
    before = (tmp_path / "master.csv").read_bytes()
    assert main(["teleop", str(tmp_path / "master.csv"), "--out", str(tmp_path / "run"), "--camera-fps", "25", "--filter", "seed", "--scale", "0.5"]) == 0
    assert (tmp_path / "master.csv").read_bytes() == before
    import json
    rep = json.loads((tmp_path / "run" / "teleop.json").read_text())
    assert rep["camera"]["tracked_ok"] == rep["camera"]["frames"] == 75
    assert rep["tracking_error_mm"]["rms"] < 0.3
    assert rep["consistency"]["tracked"]["rms_mm"] < 1.0
    # markers.csv is the track-markers output, on the loop's clock (every 4th master sample at 25 fps)
    from jawgauge.io import read_csv_columns
    mk = read_csv_columns(tmp_path / "run" / "markers.csv", ["frame", "time_s"], integer=["frame"],
                          known_extra=lambda c: True)
    assert np.allclose(mk["time_s"], t[::4])
    data = read_rrd(tmp_path / "run" / "teleop.rrd")
    assert data["world/slave"].rows == 300 and data["world/reference"].rows == 300 and "world/zones/zone0" in data
    assert data["camera/image"].rows == 75
    # the loop's clock is the master's, this run's drive clock: the frames stay on `time` at the loop instants they show
    np.testing.assert_allclose(data["camera/image"].time_s, t[::4], rtol=0, atol=1e-9)
    np.testing.assert_allclose(data["world/slave"].time_s, t, rtol=0, atol=1e-9)
    assert all(CAMERA_TIME not in e.timelines for e in data.values())
    # bad input: exit 2, nothing written
    (tmp_path / "bad.csv").write_text("t_s,x_m,y_m\n0,0,0\n")
    assert main(["teleop", str(tmp_path / "bad.csv"), "--out", str(tmp_path / "run2")]) == 2
    assert not (tmp_path / "run2").exists()


def test_zone_depths_against_the_static_and_dynamic_bounds():
    """Without tremor, at the default (critical) damping, the hand stays within the dynamic bound and the static depth's
    sampled margin (one sample's travel at the entry speed); at C 2 it rings beyond the static depth. The slave adds the
    filter's error on the voluntary path (WFLC: < 0.05 mm here), so it is checked against the dynamic bound only."""
    from jawgauge.control.teleop import zone_depths

    out = {}
    for C in (None, 2.0):
        cfg = TeleopConfig(zone_damping_n_s_per_m=C)
        cfg = TeleopConfig(zone_damping_n_s_per_m=C, zones=(default_zone(cfg),))
        s = simulate_operator(reach_and_grasp(cfg), cfg, np.random.default_rng(0), tremor_rms_m=0.0)
        out[C] = z = zone_depths(s, cfg)[0]
        assert z["intent_depth_mm"] > z["static_depth_mm"] > 0 and z["approach_speed_mm_per_s"] > 0
        assert z["hand_depth_mm"] <= z["dynamic_depth_mm"] and z["slave_depth_mm"] <= z["dynamic_depth_mm"]
    crit = out[None]
    assert crit["hand_depth_mm"] <= crit["static_depth_mm"] + crit["approach_speed_mm_per_s"] / 100.0
    assert out[2.0]["hand_depth_mm"] > out[2.0]["static_depth_mm"] + 0.05


def test_a_zones_depth_limit_holds_the_slave_where_the_force_alone_cannot():
    """The force on the master alone leaves the slave beyond the task's static depth (a hand arriving at speed
    overshoots it, the filter's residual tremor adds to it); with the zone's depth limit set to that static depth the
    slave stays within it to the IK's tolerance (1e-6 mm), while the master still feels the zone."""
    from dataclasses import replace

    from jawgauge.control.teleop import reference_path_mm, task_static_depth_m, zone_depths

    cfg = TeleopConfig()
    zone = default_zone(cfg)
    plan = reach_and_grasp(cfg)
    stated = task_static_depth_m(plan, replace(cfg, zones=(zone,)), zone)
    depths = {}
    for limit in (None, stated):
        c = replace(cfg, zones=(replace(zone, depth_limit_m=limit),))
        s = simulate_operator(plan, c, np.random.default_rng(1))
        depths[limit] = z = zone_depths(s, c)[0]
        assert (z["depth_limit_mm"] is None) == (limit is None) and (s.run.held.any() == (limit is not None))
        assert np.max(np.linalg.norm(s.run.force_n, axis=1)) > 0.1
        if limit is not None:  # flagged exactly where the limit moved the command: there the command sits at the limit
            at_limit = np.abs(np.linalg.norm(zone.penetration(s.run.command_mm * 1e-3), axis=1) - limit) < 1e-12
            assert np.array_equal(s.run.held, at_limit)
    assert depths[None]["slave_depth_mm"] > stated * 1e3 + 0.05 and depths[None]["within_depth_limit"] is None
    assert depths[stated]["slave_depth_mm"] <= stated * 1e3 + 1e-6 and depths[stated]["within_depth_limit"]
    # the stated depth is the plan's, mapped as the loop maps the master: the loop's own reference without tremor
    run = run_teleop(plan.t_s, plan.intent_m, plan.clutch, replace(cfg, tremor_filter="none"))
    assert np.allclose(reference_path_mm(plan.intent_m, plan.clutch, cfg), run.reference_mm, atol=1e-9)


def test_zones_file_is_read_and_refused_with_the_zone_and_the_fix(tmp_path):
    import json

    from jawgauge.pipeline.teleop import read_zones

    good = {"format": "jawgauge-zones/1", "zones": [{"kind": "sphere", "centre_m": [0.2, 0.0, 0.01], "radius_m": 0.02, "depth_limit_m": 0.001},
                                                     {"kind": "line", "a_m": [0, 0, 0], "b_m": [0, 0, 0.1], "tolerance_m": 0.002}]}
    (tmp_path / "z.json").write_text(json.dumps(good))
    a, b = read_zones(tmp_path / "z.json")
    assert a == SphericalZone((0.2, 0.0, 0.01), 0.02, 0.001) and b.tolerance_m == 0.002 and b.depth_limit_m is None
    for zone, match in (({"kind": "sphere", "centre_m": [0, 0, 0], "radius_mm": 20}, "zone 0 .*missing radius_m"),
                        ({"kind": "cube"}, "zone 0: kind is 'cube'"),
                        ({"kind": "sphere", "centre_m": [0, 0], "radius_m": 0.02}, "zone 0 .*3-D centre"),
                        ({"kind": "sphere", "centre_m": [0, 0, 0], "radius_m": 0.02, "depth_limit_m": -1}, "depth limit")):
        (tmp_path / "bad.json").write_text(json.dumps({"format": "jawgauge-zones/1", "zones": [zone]}))
        with pytest.raises(InputError, match=match) as e:
            read_zones(tmp_path / "bad.json")
        assert "bad.json" in str(e.value)


def test_the_command_keeps_the_contract_and_takes_a_zones_file(tmp_path):
    """teleop.json's contract keys (../shared/DESIGN.md), slave.csv's x_m, y_m, z_m from the start, --zones FILE."""
    import json

    from jawgauge.io import read_csv_columns

    t, m = _line(200, axis=0, amp=0.02)
    write_master_csv(tmp_path / "master.csv", t, m, np.ones(200, int))
    cfg = TeleopConfig()
    home = run_teleop(t[:2], m[:2], np.ones(2, bool), cfg).slave_mm[0] * 1e-3
    zones = {"format": "jawgauge-zones/1", "zones": [{"kind": "sphere", "centre_m": list(home), "radius_m": 0.005, "depth_limit_m": 0.001}]}
    (tmp_path / "zones.json").write_text(json.dumps(zones))
    assert main(["teleop", str(tmp_path / "master.csv"), "--out", str(tmp_path / "run"), "--camera-fps", "25", "--zones", str(tmp_path / "zones.json"),
                 "--filter", "none", "--no-rrd"]) == 0
    rep = json.loads((tmp_path / "run" / "teleop.json").read_text())
    assert rep["scale"] == 1.0 and rep["filter"] == "none" and set(rep["consistency_mm"]) == {"rms", "max"}
    assert {"tremor_removed", "delay_ms"} <= set(rep) and set(rep["zone_penetration_mm"]) == {"zone0"}
    z = rep["zones"][0]
    assert z["depth_limit_mm"] == pytest.approx(1.0) and z["within_depth_limit"] and z["held_samples"] > 0
    # master +y 20 mm through R (90 deg about z) at scale 1 -> slave -x 20 mm; 15 mm beyond the 5 mm sphere, held at 1 mm
    assert z["reference_depth_mm"] > 14.0 and z["slave_depth_mm"] <= 1.0 + 1e-6
    cols = read_csv_columns(tmp_path / "run" / "slave.csv", ["t_s", "x_m", "y_m", "z_m", "slave_x_mm"], known_extra=lambda c: True)
    assert cols["x_m"][0] == 0.0 and np.allclose(cols["x_m"] * 1e3, cols["slave_x_mm"] - cols["slave_x_mm"][0], atol=1e-6)
    # static needs an intent: a recorded master has none
    assert main(["teleop", str(tmp_path / "master.csv"), "--out", str(tmp_path / "run2"), "--zone-depth-mm", "static"]) == 2
    assert main(["teleop", str(tmp_path / "master.csv"), "--out", str(tmp_path / "run2"), "--zones", str(tmp_path / "zones.json"),
                 "--zone-radius-mm", "10"]) == 2
    assert not (tmp_path / "run2").exists()

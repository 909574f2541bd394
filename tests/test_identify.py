"""jawgauge identify: rank 17, the gauge, PSO beside LM, σ that holds, unseen poses at the noise floor.

The poses tables come from jawgauge.validation.arm_poses, a second implementation
of the wire model with its own CSV writer: identify never sees our own model's output.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from jawgauge.calibration.identify import ParticleSwarm, WireIdentifier, gauge_transport, identifiability
from jawgauge.cli import main
from jawgauge.control.wire import PARAMETER_NAMES, WireModel, motor_angles_deg, protocol_joint_angles_deg
from jawgauge.poses import read_poses_csv
from jawgauge.validation import arm_poses

TRUE = {n: v + 0.1 for n, v in arm_poses.SEED_TABLE5_MM.items()}  # Table 5's experiment: 0.1 mm on all 19
JOINT_NOISE_DEG = 0.02  # our vision's per-joint 1-sigma on the rendered rig
ENCODER_DEG = 0.01


def _table(tmp_path, *, noise=JOINT_NOISE_DEG, seed=3, n_heldout=60, true=TRUE):
    poses = arm_poses.seed_protocol() + arm_poses.random_poses(n_heldout, seed + 100)
    rows = arm_poses.poses_rows(true, poses, joint_noise_deg=noise, encoder_step_deg=ENCODER_DEG, seed=seed,
                                heldout=[0] * 102 + [1] * n_heldout)
    return arm_poses.write_poses_table(tmp_path / "poses.csv", rows), rows


def test_identify_an_independent_table_predicts_unseen_poses_at_the_noise_floor(tmp_path, capsys):
    path, rows = _table(tmp_path)
    assert main(["identify", str(path), "--out", str(tmp_path / "out")]) == 0
    assert "rank 17 of 19" in capsys.readouterr().out
    res = json.loads((tmp_path / "out" / "identification.json").read_text())
    assert res["format"] == "jawgauge-identification/1" and res["rank"] == 17 and res["n_parameters"] == 19
    assert set(res["methods"]) == {"pso", "lm"}
    assert [n for n, p in res["parameters"].items() if not p["identifiable"]] == ["D", "R"]
    assert res["parameters"]["D"]["sigma"] is None and res["parameters"]["h2"]["sigma"] > 0
    # the floor: the true model's motor angles from the same noisy joint angles, against the encoders
    held = [r for r in rows if r["heldout"]]
    q = np.array([[r[f"joint{i}_deg"] for i in range(1, 7)] for r in held])
    m = np.array([[r[f"motor{i}_deg"] for i in range(1, 7)] for r in held])
    floor = float(np.sqrt(np.mean((np.array([arm_poses.motor_angles(TRUE, x) for x in q]) - m) ** 2)))
    h = res["heldout"]
    assert h["n_poses"] == 60
    assert h["motor_rms_deg_identified"] <= 1.5 * floor, (h, floor)
    assert h["motor_rms_deg_nominal"] > 10 * floor
    # the identifiable combinations are the true ratios, within a few sigma
    for c in res["identifiable_combinations"]:
        a, b = c["expression"].split("/")
        assert abs(c["identified"] - TRUE[a] / TRUE[b]) < 5 * c["sigma"] + 1e-9, c


def test_table5_noise_free_lm_is_exact_and_the_gauge_changes_no_motor_angle(tmp_path):
    rows = arm_poses.poses_rows(TRUE, arm_poses.random_poses(100, 5), joint_noise_deg=0.0, encoder_step_deg=0.0)
    path = arm_poses.write_poses_table(tmp_path / "t5.csv", rows)
    t = read_poses_csv(path)
    est = WireIdentifier(method="both", random_state=0).fit(t.joint_deg, t.motor_deg)
    assert np.abs(est.predict(t.joint_deg) - t.motor_deg).max() < 1e-9
    assert est.methods_["pso"]["evaluations"] == 100 * 161
    assert 0 < est.methods_["pso"]["fitness_deg"] < 0.5  # a swarm stops short of the exact answer
    d = dict(zip(PARAMETER_NAMES, est.params_))
    assert abs(d["d"] / d["D"] - TRUE["d"] / TRUE["D"]) < 1e-12 and abs(d["h34"] / d["R"] - TRUE["h34"] / TRUE["R"]) < 1e-12
    # any other gauge: the same motor angles
    other = est.params_.copy()
    other[[0, 1]] *= 1.3
    other[2:] *= 0.8
    assert np.abs(motor_angles_deg(t.joint_deg, other) - t.motor_deg).max() < 1e-9
    back = gauge_transport(other, est.identifiability_, WireModel.nominal().vector)
    assert np.allclose(back, est.params_, atol=1e-12)


def test_sigma_matches_the_spread_over_noise_draws():
    """Predicted 1-sigma against the empirical spread over 40 noisy tables (same poses, fresh noise)."""
    poses = arm_poses.seed_protocol()
    fits, sigmas = [], []
    for seed in range(40):
        rows = arm_poses.poses_rows(TRUE, poses, joint_noise_deg=0.05, encoder_step_deg=0.0, seed=seed)
        q = np.array([[r[f"joint{i}_deg"] for i in range(1, 7)] for r in rows])
        m = np.array([[r[f"motor{i}_deg"] for i in range(1, 7)] for r in rows])
        est = WireIdentifier(method="lm").fit(q, m)
        fits.append(est.params_)
        sigmas.append(est.sigma_)
    spread = np.std(fits, axis=0, ddof=1)
    free = np.isfinite(sigmas[0])
    predicted = np.mean(np.array(sigmas)[:, free], axis=0)
    ratio = spread[free] / predicted
    # 40 draws: a standard deviation is known to ~11 % (1/sqrt(2*39)); allow 3.5 of those
    assert np.all(np.abs(ratio - 1) < 0.4), dict(zip(np.array(PARAMETER_NAMES)[free], np.round(ratio, 2)))


def test_a_narrow_table_says_what_it_cannot_identify(tmp_path, capsys):
    poses = [q for q in arm_poses.seed_protocol() if q[1] != 0 or q[2] != 0]  # only joints 2 and 3 move
    rows = arm_poses.poses_rows(TRUE, poses, joint_noise_deg=0.01, encoder_step_deg=0.0)
    path = arm_poses.write_poses_table(tmp_path / "narrow.csv", rows)
    assert main(["identify", str(path), "--out", str(tmp_path / "o"), "--method", "lm"]) == 0
    out = capsys.readouterr().out
    assert "joint 4 never moves" in out and "rank 10 of 19" in out
    res = json.loads((tmp_path / "o" / "identification.json").read_text())
    assert not res["parameters"]["h45"]["identifiable"] and res["parameters"]["h45"]["identified"] == res["parameters"]["h45"]["nominal"]
    assert res["parameters"]["h36"]["identifiable"]


def test_a_tiny_table_leaves_combinations_undetermined():
    q = protocol_joint_angles_deg()[[5, 20, 40, 60, 75, 95]]
    ident = identifiability(q, WireModel.nominal().vector)
    assert ident.rank < 17 and any("too small or too narrow" in w for w in ident.warnings)


def test_swarm_is_seeded_and_vectorised():
    q = protocol_joint_angles_deg()
    m = WireModel.from_dict(TRUE).motor_angles_deg(q)
    a = ParticleSwarm(n_iterations=20, random_state=4).fit(q, m, WireModel.nominal().vector)
    b = ParticleSwarm(n_iterations=20, random_state=4).fit(q, m, WireModel.nominal().vector)
    assert np.array_equal(a.params_, b.params_) and a.history_[-1] <= a.history_[0]
    assert np.all(np.diff(a.history_) <= 0)


def test_bad_poses_table_is_an_input_error(tmp_path, capsys):
    p = tmp_path / "bad.csv"
    p.write_text("joint1_deg,joint2_deg\n1,2\n")
    assert main(["identify", str(p), "--out", str(tmp_path / "o")]) == 2
    assert "joint3_deg" in capsys.readouterr().err
    path, _ = _table(tmp_path, n_heldout=0)
    path = Path(path)
    text = path.read_text().splitlines()
    text[3] = text[3].replace(text[3].split(",")[7], "nan", 1)
    path.write_text("\n".join(text) + "\n")
    assert main(["identify", str(path), "--out", str(tmp_path / "o2")]) == 2
    assert "line 4" in capsys.readouterr().err

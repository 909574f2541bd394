"""Real sessions: the MRD command, held-out sessions in training, the labels and their floor, recorded runs evaluated per cycle."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from jawgauge.cli import main
from jawgauge.control.evaluate import cycle_bounds, cycle_errors
from jawgauge.control.features import FEATURE_NAMES, FeatureConfig, batch_features
from jawgauge.control.labels import stage_labels
from jawgauge.control.stage import error_rates, normal_target
from jawgauge.importers.mrd import import_mrd
from jawgauge.io import InputError
from jawgauge.pipeline.evaluate import run_recorded_evaluation
from jawgauge.pipeline.train import predict_recording_stages, run_from_recording, simulated_run, train_recordings
from jawgauge.recording import DriveStream, JawStream, Recording, load_jaw, load_recording, write_recording
from jawgauge.rerun_log import EVAL_CYCLE_ERROR
from jawgauge.rerun_reader import read_rrd
from jawgauge.validation.mrd_reference import raw_mrd_cycle_mae

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
TOOL4, TOOL5 = DATA / "mrd-davinci-tool4-left", DATA / "mrd-davinci-tool5-left-3"
MRD_Q_DEG = 360 / 4000  # the MRD jaw encoder's count


def _mrd(folder: Path, run: str) -> Path:
    p = folder / f"{run}.TXT"
    if not p.is_file():
        pytest.skip(f"MRD bench file {p} is absent (shared data not present)")
    return p


# ------------------------------------------------------------ the command
def test_tool5_command_is_the_headers_sine_and_says_so(tmp_path):
    res = import_mrd(_mrd(TOOL5, "03"), tmp_path / "r")
    src = res.meta["command_source"]
    assert src["source"] == "header" and any("never moves" in w for w in res.warnings)
    rec = load_recording(tmp_path / "r")
    # the spindle follows the rebuilt sine as closely as tool 4's spindle follows its recorded target (0.5-0.9 deg RMS)
    assert src["check"]["rms_deg"] < 1.0 and abs(src["check"]["spindle_per_target"] - 1) < 0.05
    assert np.ptp(rec.drive.command_deg) == pytest.approx(np.ptp(rec.drive.motor_angle_deg), rel=0.05)
    with pytest.raises(InputError, match="never moves"):
        import_mrd(_mrd(TOOL5, "03"), tmp_path / "t", command="target")
    import_mrd(_mrd(TOOL5, "03"), tmp_path / "s", command="spindle")
    s = load_recording(tmp_path / "s")
    assert np.array_equal(s.drive.command_deg, s.drive.motor_angle_deg)


def test_the_headers_sine_is_what_tool4_records_as_its_target(tmp_path):
    src = _mrd(TOOL4, "41")  # the fastest run: 0.5 Hz
    import_mrd(src, tmp_path / "target")
    import_mrd(src, tmp_path / "header", command="header")
    a, b = load_recording(tmp_path / "target").drive, load_recording(tmp_path / "header").drive
    # they may differ by one drive sample of the fastest slope (the file's clock starts a tick off) and a count
    g = abs(load_recording(tmp_path / "target").meta["transmission"]["jaw_per_motor"])
    bound = 30 * g * 2 * np.pi * 0.5 * 1e-3 * 1.5 + g * 360 / 8192
    assert np.max(np.abs(a.command_deg - b.command_deg)) < bound


# -------------------------------------------------- labels and their floor
@pytest.fixture(scope="module")
def sim_runs():
    return [simulated_run("mixed", duration_s=20.0, seed=11), simulated_run("sine", duration_s=9.0, seed=12)]


@pytest.fixture(scope="module")
def trained(sim_runs):
    return train_recordings(sim_runs, seed=0)


def _near_boundaries(stage: np.ndarray, radius: int) -> np.ndarray:
    """Samples within ``radius`` of a change of the true stage."""
    edges = np.flatnonzero(np.diff(stage) != 0)
    near = np.zeros(len(stage), bool)
    for e in edges:
        near[max(0, e - radius + 1) : e + radius + 1] = True
    return near


@pytest.mark.parametrize("quantum", [0.0, MRD_Q_DEG])
def test_stroke_labels_miss_the_true_stage_only_next_to_its_changes(sim_runs, quantum):
    """With a perfect jaw sensor and with the MRD bench's 0.09 deg encoder: every wrong label lies within 25 ms of a
    true stage change. At a start one count of the jaw takes a few ms; at a stop the motor's encoder stands still
    while the motor creeps on between counts, and the labeller's motor window (motor_span_s = 50 ms, centred) is
    what decides there."""
    for r in sim_runs:
        jaw = r.jaw_angle_deg if quantum == 0 else np.round(r.jaw_angle_deg / quantum) * quantum
        xi, info = stage_labels(r.motor_angle_deg, jaw, rate_hz=r.rate_hz)
        wrong = xi != r.true_stage
        assert info["method"] == "strokes"
        far = wrong & ~_near_boundaries(r.true_stage, 25)
        assert not np.any(far), np.flatnonzero(far)[:10]


def test_velocity_labels_on_a_coarse_encoder_call_slow_motion_rest(sim_runs):
    """The previous labeller with the span the MRD encoder needs: a slow jaw reads as resting, far from any change."""
    r = sim_runs[1]
    jaw = np.round(r.jaw_angle_deg / MRD_Q_DEG) * MRD_Q_DEG
    F, d = batch_features(r.motor_current_A, r.motor_angle_deg, r.expected_deg, FeatureConfig())
    on = d != 0
    rates = {}
    for method, kw in (("velocity", {"jaw_span_s": 0.05}), ("strokes", {})):
        xi, _ = stage_labels(r.motor_angle_deg, jaw, method=method, **kw)
        rates[method] = error_rates(normal_target(r.true_stage[on], d[on]), normal_target(xi[on], d[on]), d[on])
    assert rates["velocity"]["B->N"]["positive"] > 5 * max(rates["strokes"]["B->N"]["positive"], 0.005)


def test_report_separates_the_labels_floor_from_the_classifier(trained):
    model, rep = trained
    lab = rep["labels"]
    for part in ("train", "test"):
        assert set(rep["error_rates_vs_true_stage"][part]) == {"B->N", "N->B"}
    assert set(lab["error_rates_vs_true_stage"]) == {"B->N", "N->B"} and set(lab["floor"]) == {"B->N", "N->B"}
    # the labels against the truth: within the 10 ms of each change shown above, ≪ the rates a classifier is judged by
    assert max(lab["error_rates_vs_true_stage"][k][s] for k in ("B->N", "N->B") for s in ("positive", "negative")) < 0.02
    assert all(0 <= e["floor"]["B->N"]["positive"] <= 1 for e in lab["runs"])


# ----------------------------------------------------- held-out sessions
def test_held_out_recordings_are_scored_and_never_trained_on(sim_runs, trained):
    other = simulated_run("uniform", duration_s=10.0, seed=13)
    model_a, rep_a = trained
    model_b, rep_b = train_recordings(sim_runs, seed=0, test_recordings=[other])
    assert "heldout" not in rep_a["error_rates"]
    # the held-out run changes nothing of the model
    for name in ("positive", "negative"):
        assert np.array_equal(model_a.decisions[name].centers, model_b.decisions[name].centers)
        assert model_a.decisions[name].intercept == model_b.decisions[name].intercept
    assert rep_a["error_rates"]["test"] == rep_b["error_rates"]["test"]
    held = rep_b["error_rates"]["heldout"]
    # scored against its own labels, as model_a predicts it
    xi, _ = stage_labels(other.motor_angle_deg, other.jaw_angle_deg)
    F, d = batch_features(other.motor_current_A, other.motor_angle_deg, other.expected_deg, FeatureConfig.from_model(model_a))
    on = d != 0
    assert held == error_rates(normal_target(xi[on], d[on]), model_a.normal(F[on], d[on]), d[on])
    assert rep_b["heldout"]["n_samples"] == int(on.sum())


def test_held_out_runs_are_reported_one_by_one(sim_runs):
    """Per held-out run its own Table 2, the same as scoring that run alone; the pooled figure weighs them by samples."""
    others = [simulated_run("uniform", duration_s=8.0, seed=13), simulated_run("sine", duration_s=8.0, seed=14)]
    model, rep = train_recordings(sim_runs, seed=0, test_recordings=others, max_samples=15000)
    per_run = rep["heldout"]["per_run"]
    assert [r["name"] for r in per_run] == [o.name for o in others]
    fc = FeatureConfig.from_model(model)
    for run, o in zip(per_run, others):
        xi, _ = stage_labels(o.motor_angle_deg, o.jaw_angle_deg)
        F, d = batch_features(o.motor_current_A, o.motor_angle_deg, o.expected_deg, fc)
        on = d != 0
        assert run["error_rates"] == error_rates(normal_target(xi[on], d[on]), model.normal(F[on], d[on]), d[on])
        assert run["n_samples"] == int(on.sum()) and set(run["floor"]) >= {"B->N", "N->B"}
    assert rep["heldout"]["n_samples"] == sum(r["n_samples"] for r in per_run)


def test_train_test_cli_across_the_two_real_sessions(tmp_path, capsys):
    recs = {}
    for name, folder in (("t4", TOOL4), ("t5", TOOL5)):
        recs[name] = []
        for run in sorted(p.stem for p in folder.glob("*.TXT")) or ["missing"]:
            import_mrd(_mrd(folder, run), tmp_path / f"{name}-{run}")
            recs[name].append(tmp_path / f"{name}-{run}")
    assert main(["train", *map(str, recs["t4"]), "--test", *map(str, recs["t5"]), "--out", str(tmp_path / "m"), "--max-samples", "20000"]) == 0
    out = capsys.readouterr().out
    rep = json.loads((tmp_path / "m" / "report.json").read_text())
    held = rep["error_rates"]["heldout"]
    assert "heldout" in out and set(held) == {"B->N", "N->B"}
    assert rep["heldout"]["recordings"] == [str(p) for p in recs["t5"]]
    # the labels hold both stages in both directions, and a classifier far better than the majority class
    mean = np.mean([held[k][s] for k in ("B->N", "N->B") for s in ("positive", "negative")])
    assert mean < 0.25, held


ROLL = DATA / "mrd-davinci-tool4-left-roll-1"


@pytest.mark.parametrize("folder, run", [(TOOL4, "22"), (TOOL5, "17"), (ROLL, "203")])
def test_spindle_torque_rises_in_the_play_and_stays_flat_once_the_jaw_moves(tmp_path, folder, run):
    """``load_take_up`` on the lab's own runs, labelled from the jaw encoder: the rule (k_ref 5 mN·m/deg) was read off
    tool 4 L_4 (the torque rises 20-116 mN·m/deg in the play there, ≈ 1 once the jaw moves); tool 5 and the roll only check it."""
    r = run_from_recording(import_mrd(_mrd(folder, run), tmp_path / "r").path)
    cfg = FeatureConfig(rate_hz=r.rate_hz, load_stream="spindle_torque")
    F, s = batch_features(r.motor_current_A, r.motor_angle_deg, r.expected_deg, cfg, spindle_torque_Nm=r.spindle_torque_Nm)
    xi, _ = stage_labels(r.motor_angle_deg, r.jaw_angle_deg, rate_hz=r.rate_hz)
    on = s != 0
    normal = normal_target(xi, s)
    moving = on & (F[:, 8] >= 2.0)  # the motor moves (a stalled motor gives no slope: the speed tells that stage)
    col = FEATURE_NAMES.index("load_take_up")
    # 20 mN·m/deg gives tanh(4) ≈ 1; 2 mN·m/deg gives tanh(0.4) = 0.38
    assert np.median(F[moving & ~normal, col]) > 0.9
    assert np.median(F[moving & normal, col]) < 0.5


def test_torque_recordings_train_on_the_torque_and_a_torque_model_refuses_a_run_without_it(tmp_path):
    rec = import_mrd(_mrd(TOOL4, "22"), tmp_path / "r22").path
    plain, _ = train_recordings([rec], max_samples=5000)
    # opt-in: the default features stay the drive's travel and speed, and follow no torque, so the compensator can run them
    assert "load_take_up" not in plain.features and plain.feature_config["load_stream"] == "current"
    model, rep = train_recordings([rec], features="torque", max_samples=5000)
    assert rep["direction"]["load_stream"] == "spindle_torque" and model.feature_config["load_stream"] == "spindle_torque"
    assert "load_take_up" in model.features
    r = load_recording(rec)
    bare = tmp_path / "bare"
    write_recording(bare, Recording(meta=r.meta, drive=DriveStream(t_s=r.drive.t_s, motor_angle_deg=r.drive.motor_angle_deg,
                                                                   motor_current_A=r.drive.motor_current_A, command_deg=r.drive.command_deg), jaw=r.jaw))
    with pytest.raises(InputError, match="spindle_torque"):
        predict_recording_stages(model, bare)
    # trained with a run that has no torque, the model follows the current and serves both
    model2, rep2 = train_recordings([rec], test_recordings=[bare], features="torque", max_samples=5000)
    assert rep2["direction"]["load_stream"] == "current" and model2.feature_config["load_stream"] == "current"
    t_s, xi = predict_recording_stages(model2, bare)  # a current-following model serves a run without torque
    assert len(xi) == len(t_s) == len(r.drive.t_s) and {0, 1} <= set(np.unique(xi).tolist()) <= {-1, 0, 1}


# ------------------------------------------------------------ recorded runs
def _known_run(folder: Path, offsets_deg, *, cycles=4, f=0.5, cam_fps=50.0) -> Path:
    """θe a sine; the jaw, sampled by a 50 fps camera, is θe + offsets_deg[k] during cycle k (known per-cycle MAE)."""
    t = np.arange(0, (cycles + 0.2) / f, 1e-3)
    e = 30 * np.sin(2 * np.pi * f * t)
    tc = np.arange(0.0021, t[-1], 1 / cam_fps)  # frame times, not on the drive samples
    k = np.floor(tc * f).astype(int)
    jaw = 30 * np.sin(2 * np.pi * f * tc) + np.asarray(offsets_deg)[np.minimum(k, len(offsets_deg) - 1)]
    drive = DriveStream(t_s=t, motor_angle_deg=e, motor_current_A=0 * t, command_deg=e + 1.0, expected_deg=e)
    write_recording(folder, Recording(meta={"notes": "known error"}, drive=drive, jaw=JawStream(t_s=tc, jaw_angle_deg=jaw)))
    return folder


def test_recorded_runs_of_known_per_cycle_error_and_err(tmp_path):
    comp = _known_run(tmp_path / "comp", [0.1, -0.2, 0.3, -0.4])
    base = _known_run(tmp_path / "base", [2.0, -2.0, 2.0, -2.0])
    res = run_recorded_evaluation([comp], tmp_path / "out", baseline=base, rrd=tmp_path / "e.rrd")
    r = res["recorded"]
    assert res["baseline"] == "base" and res["measured_by"] == "jaw.csv" and set(r) == {"comp", "base"}
    # expected_deg, not command_deg (which is off by 1 deg), is theta_e
    assert r["comp"]["mae_deg"]["per_cycle"] == pytest.approx([0.1, 0.2, 0.3, 0.4], abs=1e-9)
    assert r["comp"]["mae_deg"]["overall"] == pytest.approx(0.25, abs=0.01)  # cycles of 50 frames each, give or take one
    assert r["base"]["err"] == 0.0 and r["comp"]["err"] == pytest.approx(1 - r["comp"]["mae_deg"]["overall"] / 2.0)
    assert r["comp"]["theta_e_from"] == "expected_deg" and r["comp"]["cycles"] == 4
    cycles = (tmp_path / "out" / "cycles.csv").read_text().splitlines()
    assert cycles[0] == "recording,cycle,warmup,mae_deg,samples,start_s,end_s" and len(cycles) == 1 + 8
    assert (tmp_path / "out" / "cycles.png").read_bytes()[:4] == b"\x89PNG"
    saved = json.loads((tmp_path / "out" / "evaluation.json").read_text())
    assert saved["recorded"]["comp"]["mae_deg"]["per_cycle"] == pytest.approx(r["comp"]["mae_deg"]["per_cycle"])
    # every run's per-cycle error is in the Rerun recording, read back with Rerun's reader
    ent = read_rrd(tmp_path / "e.rrd")
    got = ent[f"{EVAL_CYCLE_ERROR}/comp"].scalars.ravel()
    assert got == pytest.approx([0.1, 0.2, 0.3, 0.4], abs=1e-9)
    # the contract path itself holds the baseline's rows, at its cycles' end times
    assert ent[EVAL_CYCLE_ERROR].scalars.ravel() == pytest.approx([2.0, 2.0, 2.0, 2.0], abs=1e-9)
    assert ent[EVAL_CYCLE_ERROR].time_s == pytest.approx(r["base"]["cycle_end_s"])
    assert list(np.ravel(ent[EVAL_CYCLE_ERROR].static["SeriesLines:names"])) == ["base (baseline)"]
    # the warm-up is listed and left out; without a baseline the contract path holds the first run's rows
    res2 = run_recorded_evaluation([comp], tmp_path / "out2", warmup_cycles=1, rrd=tmp_path / "e2.rrd")
    assert res2["recorded"]["comp"]["mae_deg"]["overall"] == pytest.approx(0.3, abs=0.01) and res2["recorded"]["comp"]["err"] is None
    ent2 = read_rrd(tmp_path / "e2.rrd")
    assert ent2[EVAL_CYCLE_ERROR].scalars.ravel() == pytest.approx([0.1, 0.2, 0.3, 0.4], abs=1e-9)
    assert list(np.ravel(ent2[EVAL_CYCLE_ERROR].static["SeriesLines:names"])) == ["comp (first run)"]
    assert ent2[f"{EVAL_CYCLE_ERROR}/comp"].rows == 4


def test_recorded_runs_with_frames_only_are_measured_and_synced_first(tmp_path, capsys):
    rec = tmp_path / "filmed"
    assert main(["simulate", str(rec), "--profile", "sine", "--duration", "7", "--camera-fps", "20", "--image-size", "320x240", "--seed", "3"]) == 0
    assert main(["evaluate", str(rec), "--as-recorded", "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "measured and synced them first" in out and not (rec / "jaw.csv").exists()  # the input is not touched
    res = json.loads((tmp_path / "out" / "evaluation.json").read_text())
    e = res["recorded"]["filmed"]
    assert res["measured_by"] == "vision" and e["sync"]["jaw_csv"] == "filmed/jaw.csv"
    # independent: the simulator's true jaw angle at the synced frame times gives the same per-cycle error, to
    # within the mean |vision - truth| of each cycle (| |a| - |b| | <= |a - b|, sample by sample)
    r = load_recording(rec)
    jaw = load_jaw(tmp_path / "out" / "filmed" / "jaw.csv")
    t, th_e = r.drive.t_s, r.drive.expected_deg
    b = cycle_bounds(t, th_e)
    truth = np.interp(jaw.t_s, r.truth.t_s, r.truth.jaw_angle_deg)
    ref = cycle_errors(t, th_e, jaw.t_s, truth, b, warmup_cycles=0)["per_cycle"]
    edges = np.append(t, np.inf)[b]
    for c, (v, w) in enumerate(zip(e["mae_deg"]["per_cycle"], ref)):
        sel = (jaw.t_s >= edges[c]) & (jaw.t_s < edges[c + 1])
        dev = float(np.mean(np.abs(jaw.jaw_angle_deg[sel] - truth[sel])))
        assert abs(v - w) <= dev + 1e-12 and dev < 0.1, (c, v, w, dev)
    assert e["mae_deg"]["overall"] == pytest.approx(3.4, abs=0.1)  # the seed instrument uncompensated: ≈ 3.43 deg
    # no trigger: the lag's σ (the instrument class's bound) and what it does to each cycle's MAE, at most |θ̇e|max·σ
    shift = e["lag_mae_shift_deg"]
    assert e["sync"]["lag_limited"] and shift["sigma_s"] == e["sync"]["transmission_lag_sigma_s"] > 0.01
    assert len(shift["per_cycle"]) == len(e["mae_deg"]["per_cycle"])
    assert 0 < shift["max"] <= np.max(np.abs(np.gradient(th_e, t))) * shift["sigma_s"] * 1.01


def test_runs_measured_in_different_ways_keep_the_contracts_measured_by(tmp_path, capsys):
    filmed = tmp_path / "filmed"  # frames only: measured and synced here (vision)
    assert main(["simulate", str(filmed), "--profile", "sine", "--duration", "5", "--camera-fps", "20", "--image-size", "320x240", "--seed", "3"]) == 0
    comp = _known_run(tmp_path / "comp", [0.1, -0.2, 0.3, -0.4])  # its own jaw.csv
    assert main(["evaluate", str(comp), "--baseline", str(filmed), "--out", str(tmp_path / "out")]) == 0
    printed = capsys.readouterr().out
    res = json.loads((tmp_path / "out" / "evaluation.json").read_text())
    # one of the contract's two values, the baseline's (though the first run has its own jaw.csv), and each run's beside it
    assert res["measured_by"] == "vision"
    assert res["measured_by_runs"] == {"comp": "jaw.csv", "filmed": "vision"}
    assert {k: e["measured_by"] for k, e in res["recorded"].items()} == res["measured_by_runs"]
    assert "measured by comp jaw.csv, filmed vision:" in printed


def test_recorded_mrd_runs_match_the_raw_files(tmp_path):
    """theta_e = the trajectory target (the header's sine on tool 5); the reference reads the .TXT apart from jawgauge."""
    pairs = [(TOOL4, "22"), (TOOL5, "46")]
    recs = []
    for folder, run in pairs:
        import_mrd(_mrd(folder, run), tmp_path / f"{folder.name}-{run}")
        recs.append(tmp_path / f"{folder.name}-{run}")
    res = run_recorded_evaluation(recs, tmp_path / "out", baseline=recs[0])
    for (folder, run), rec in zip(pairs, recs):
        got = res["recorded"][rec.name]["mae_deg"]["per_cycle"]
        ref = raw_mrd_cycle_mae(folder / f"{run}.TXT")
        # the two fits of the transmission agree to 2e-4 in gain (≈ 0.006 deg over the 30 deg stroke), the cycles'
        # edges to a sample: 0.01 deg
        assert len(got) == len(ref) and np.allclose(got, ref, atol=0.01), (got, ref)
    assert res["recorded"][recs[1].name]["err"] == pytest.approx(1 - res["recorded"][recs[1].name]["mae_deg"]["overall"] / res["recorded"][recs[0].name]["mae_deg"]["overall"])


def test_recorded_evaluation_refuses_what_it_cannot_cut(tmp_path):
    run = _known_run(tmp_path / "a", [0.1])
    with pytest.raises(InputError, match="no complete cycle"):
        run_recorded_evaluation([_known_run(tmp_path / "b", [0.1], cycles=0.5)], tmp_path / "o1")
    with pytest.raises(InputError, match="leaves none"):
        run_recorded_evaluation([run], tmp_path / "o2", warmup_cycles=10)
    (tmp_path / "x").mkdir()
    with pytest.raises(InputError, match="folder name"):
        run_recorded_evaluation([run, _known_run(tmp_path / "x" / "a", [0.2])], tmp_path / "o3")
    assert not any((tmp_path / o).exists() for o in ("o1", "o2", "o3"))
    with pytest.raises(InputError, match="closed loop"):
        from jawgauge.commands.evaluate import run as evaluate_cli
        from jawgauge.cli import build_parser

        evaluate_cli(build_parser().parse_args(["evaluate", str(run), "--model", "m", "--out", str(tmp_path / "o4")]))

"""Session diagnosis: one model across runs, chosen by leave-one-run-out prediction (DESIGN.md, Sessions).

The simulated sessions are made by a generator written here, apart from the estimator: a sine on the
motor, a load torque that swells and ebbs within each run, and a play whose width grows with the
low-passed |load torque| (its own loop, not calibration.session.varying_play).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from jawgauge.calibration.session import SessionModel, select_session_model, session_run
from jawgauge.cli import main
from jawgauge.recording import DriveStream, JawStream, Recording, write_recording

NOISE_DEG = 0.02
DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


def _session(loads_Nm, *, w0=1.0, w1=20.0, freqs=None, seed=0, duration_s=16.0, rate_hz=1000.0, torque=True):
    """Runs ``(name, t, motor, jaw, tau, freq, gain, offset)`` of a play ``w = w0 + w1·|τ|`` (τ low-passed over 50 ms)."""
    rng = np.random.default_rng(seed)
    freqs = freqs or [0.3 + 0.1 * (k % 3) for k in range(len(loads_Nm))]
    out = []
    for k, (L, f) in enumerate(zip(loads_Nm, freqs)):
        t = np.arange(0.0, duration_s, 1.0 / rate_hz)
        motor = 30.0 * np.sin(2 * np.pi * f * t) + 0.7 * k
        tau = -L * (1.0 + 0.6 * np.sin(2 * np.pi * 0.07 * t + k))
        a = 1.0 - math.exp(-1.0 / (rate_hz * 0.05))
        lp, y, jaw = abs(tau[0]), motor[0], np.empty_like(t)
        for i in range(t.size):
            lp += a * (abs(tau[i]) - lp)
            h = 0.5 * (w0 + w1 * lp) if torque else 0.5 * w0
            y = max(min(y, motor[i] + h), motor[i] - h)
            jaw[i] = y
        gain, offset = 1.0 + 0.01 * k, 0.5 - 0.3 * k
        jaw = gain * jaw + offset + rng.normal(0, NOISE_DEG, t.size)
        out.append((f"run{k}", t, motor, jaw, tau, f, L))
    return out


def _runs(session):
    return [session_run(n, t, m, t, j, load_torque_Nm=tau, conditions={"sine_frequency_hz": f}) for n, t, m, j, tau, f, _ in session]


def _write(session, folder: Path, *, torque=True, meta=None):
    paths = []
    rng = np.random.default_rng(len(session))
    for n, t, m, j, tau, f, L in session:
        cur = 0.001 * np.gradient(m, t) + 0.01 * np.sign(np.gradient(m, t)) + rng.normal(0, 0.005, t.size)
        drive = DriveStream(t_s=t, motor_angle_deg=m, motor_current_A=cur, command_deg=m, load_torque_Nm=tau if torque else None,
                            spindle_torque_Nm=tau if torque else None)
        rec = Recording(meta={"format": "jawgauge-recording/1", "source_format": "test-bench", "sine_frequency_hz": f,
                              "reaction_torque_percent": round(1000 * L), **(meta or {})},
                        drive=drive, jaw=JawStream(t_s=t, jaw_angle_deg=j))
        paths.append(write_recording(folder / n, rec))
    return paths


def _guard_holds(sel):
    """Every scored candidate with fewer parameters than the chosen one has a larger LORO gap (the rigid baseline too)."""
    chosen = sel.loro.score
    simpler = [c.score for c in sel.candidates if c.model.n_params < sel.model.n_params]
    return chosen < sel.rigid_score and all(s > chosen for s in simpler)


def test_loro_finds_a_play_that_widens_with_load():
    # widths 1.4-3.2 deg at mean loads 0.02-0.11 N·m, each swinging by ±60 % within its run
    runs = _runs(_session([0.02, 0.05, 0.08, 0.11], w0=1.0, w1=20.0))
    sel = select_session_model(runs)
    p = sel.model.params["backlash.width_deg"]
    assert sel.model.effects == ("backlash",) and sel.verdict == "backlash"
    assert p["varies_with"] == "load_torque_Nm"
    # the slope is the generator's (20 deg/N·m) within 5 %, and the width at the session's mean load is w0 + w1·x_ref
    assert p["slope"] == pytest.approx(20.0, rel=0.05)
    assert p["base"] == pytest.approx(1.0 + 20.0 * p["x_ref"], abs=0.05)
    # held out, each run is predicted to the noise (the jaw's own noise plus the play's 1 ms steps)
    for name, g in sel.loro.gaps.items():
        assert g < 2.5 * NOISE_DEG, (name, g)
    assert sel.without == {"backlash": SessionModel()}  # without its one effect, the model is the rigid baseline
    const = [c for c in sel.candidates if c.model.effects == ("backlash",) and c.model.params["backlash.width_deg"]["varies_with"] is None]
    assert const and const[0].score > 3 * sel.loro.score  # a constant play mispredicts the lightest and heaviest runs
    assert _guard_holds(sel)


def test_a_constant_play_gets_no_dependence():
    runs = _runs(_session([0.02, 0.05, 0.08, 0.11], w0=2.0, torque=False, seed=1))
    sel = select_session_model(runs)
    assert sel.model.effects == ("backlash",)
    assert sel.model.params["backlash.width_deg"]["varies_with"] is None
    assert sel.model.params["backlash.width_deg"]["base"] == pytest.approx(2.0, abs=0.03)
    assert _guard_holds(sel)


def test_rigid_runs_give_none():
    runs = _runs(_session([0.02, 0.05, 0.08], w0=0.0, torque=False, seed=2))
    sel = select_session_model(runs)
    assert sel.verdict == "none" and sel.model.effects == ()


def test_the_run_order_does_not_change_the_model():
    s = _session([0.02, 0.05, 0.08, 0.11], seed=3)
    a = select_session_model(_runs(s)).model
    b = select_session_model(_runs(s[::-1])).model
    assert a.key == b.key
    assert a.params["backlash.width_deg"]["slope"] == pytest.approx(b.params["backlash.width_deg"]["slope"], rel=1e-3)


def test_session_model_round_trips_as_plain_data():
    m = SessionModel(("backlash",), {"backlash.width_deg": {"base": 2.0, "slope": 10.0, "varies_with": "load_torque_Nm", "x_ref": 0.05}})
    assert SessionModel.from_dict(json.loads(json.dumps(m.to_dict()))) == m
    with pytest.raises(ValueError, match="varies with"):
        SessionModel.from_dict({"effects": ["backlash"], "params": {"backlash.width_deg": {"base": 1, "varies_with": "colour"}}})


# ------------------------------------------------------------ the command
def test_cli_session_end_to_end(tmp_path, capsys):
    paths = _write(_session([0.03, 0.06, 0.09], duration_s=12.0, seed=4), tmp_path / "in")
    out = tmp_path / "diag"
    assert main(["diagnose", *map(str, paths), "--out", str(out), "--workers", "1"]) == 0
    printed = capsys.readouterr().out
    assert "session of 3 runs" in printed
    doc = json.loads((out / "diagnosis.json").read_text())
    assert doc["format"] == "jawgauge-diagnosis/1" and doc["verdict"] == "backlash"
    ses = doc["session"]
    assert ses["held_out"] == "run" and [r["name"] for r in ses["runs"]] == ["run0", "run1", "run2"]
    for r in ses["runs"]:
        assert r["gap_after"]["angle_rms_deg"] < 0.3 * r["gap_before"]["angle_rms_deg"]
        assert r["verdict_alone"] in ("backlash", "hysteresis")  # each run's own diagnosis (a play, alone)
        assert r["conditions"]["sine_frequency_hz"] > 0
        assert (out / "runs" / r["name"] / "diagnosis.json").is_file() and (out / "runs" / r["name"] / "session.rrd").stat().st_size > 0
        assert (out / "runs" / r["name"] / "diagnosis.rrd").stat().st_size > 0
    assert set(ses["parameters"]["backlash.width_deg"]["per_run"]) == {"run0", "run1", "run2"}
    # the top-level found's gaps are means over the runs of their LORO gaps, the current's as the angle's
    assert doc["found"][0]["effect"] == doc["verdict"]
    for f in doc["found"]:
        assert f["gap_after"] == pytest.approx(doc["final_gap"])
        assert f["gap_after"]["current_rms_A"] == pytest.approx(np.mean([r["gap_after"]["current_rms_A"] for r in ses["runs"]]))
    # the one effect: the model without it is the rigid baseline, in both channels
    assert [f["effect"] for f in doc["found"]] == ["backlash"]
    assert doc["found"][0]["gap_before"] == pytest.approx(doc["baseline_gap"])
    assert doc["found"][0]["gap_before"]["current_rms_A"] == pytest.approx(np.mean([r["gap_before"]["current_rms_A"] for r in ses["runs"]]))
    assert (out / "session.png").stat().st_size > 0
    # the session's model starts a single-run diagnosis, at that run's conditions
    assert main(["diagnose", str(paths[0]), "--model", str(out / "diagnosis.json"), "--out", str(tmp_path / "one")]) == 0
    one = json.loads((tmp_path / "one" / "diagnosis.json").read_text())
    w_start = one["start_model"]["effects"][0]["params"]["width_deg"]
    assert w_start == pytest.approx(ses["parameters"]["backlash.width_deg"]["per_run"]["run0"]["session"], rel=1e-6)
    # and the simulator replays a run with it
    assert main(["simulate", str(tmp_path / "sim"), "--like", str(paths[1]), "--model", str(out / "diagnosis.json")]) == 0


def test_one_recording_keeps_the_single_run_path(tmp_path):
    paths = _write(_session([0.05], duration_s=10.0, seed=5), tmp_path / "in")
    assert main(["diagnose", str(paths[0]), "--out", str(tmp_path / "d")]) == 0
    doc = json.loads((tmp_path / "d" / "diagnosis.json").read_text())
    assert "session" not in doc and (tmp_path / "d" / "diagnosis.rrd").is_file()


# ------------------------------------------------------------ bad input
def test_mixed_instruments_are_refused_naming_the_file(tmp_path, capsys):
    s = _session([0.03, 0.06, 0.09], duration_s=8.0, seed=6)
    a = _write(s[:2], tmp_path / "a")
    b = _write(s[2:], tmp_path / "b", meta={"source_format": "other-bench"})
    assert main(["diagnose", *map(str, a + b), "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err
    assert "different instruments" in err and str(b[0]) in err and "separately" in err
    assert not (tmp_path / "d").exists()


def test_a_run_without_the_torque_is_refused_naming_drive_csv(tmp_path, capsys):
    s = _session([0.03, 0.06, 0.09], duration_s=8.0, seed=7)
    a = _write(s[:2], tmp_path / "a")
    b = _write(s[2:], tmp_path / "b", torque=False)
    inputs = [p / "drive.csv" for p in a + b]
    before = [p.read_bytes() for p in inputs]
    assert main(["diagnose", *map(str, a + b), "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err
    assert str(b[0] / "drive.csv") in err and "load_torque_Nm" in err and "import mrd" in err
    assert [p.read_bytes() for p in inputs] == before and not (tmp_path / "d").exists()


def test_a_session_model_needing_the_torque_names_the_recording_without_it(tmp_path, capsys):
    s = _session([0.03, 0.06, 0.09], duration_s=12.0, seed=8)
    paths = _write(s, tmp_path / "in")
    out = tmp_path / "diag"
    assert main(["diagnose", *map(str, paths), "--out", str(out), "--workers", "1"]) == 0
    bare = _write(s[:1], tmp_path / "bare", torque=False)[0]
    assert main(["simulate", str(tmp_path / "sim"), "--like", str(bare), "--model", str(out / "diagnosis.json")]) == 2
    err = capsys.readouterr().err
    assert str(bare / "drive.csv") in err and "load_torque_Nm" in err
    assert not (tmp_path / "sim").exists()


def test_two_recordings_are_not_a_session(tmp_path, capsys):
    paths = _write(_session([0.03, 0.06], duration_s=8.0, seed=9), tmp_path / "in")
    assert main(["diagnose", *map(str, paths), "--out", str(tmp_path / "d")]) == 2
    assert "at least 3 recordings" in capsys.readouterr().err


# ------------------------------------------------------------ real data
def test_tool4_session_predicts_held_out_runs(tmp_path):
    from jawgauge.importers.mrd import import_mrd
    from jawgauge.pipeline.session import recording_run
    from jawgauge.recording import load_recording

    files = [DATA / "mrd-davinci-tool4-left" / f"{n}.TXT" for n in ("00", "09", "22", "41")]
    if not all(f.is_file() for f in files):
        pytest.skip("the MRD tool 4 files are absent (shared data not present)")
    runs = []
    for f in files:
        import_mrd(f, tmp_path / f.stem)
        runs.append(recording_run(load_recording(tmp_path / f.stem)))
    sel = select_session_model(runs)
    assert sel.verdict in ("backlash", "hysteresis")
    assert _guard_holds(sel)
    for r in runs:  # the target: every held-out run within half the rigid baseline's gap
        assert sel.loro.gaps[r.name] <= 0.5 * sel.rigid[r.name], r.name

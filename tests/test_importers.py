"""`jawgauge import mrd` / `import emps`: real bench data → jawgauge-recording/1."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from jawgauge.calibration.transmission import estimate_transmission
from jawgauge.cli import main
from jawgauge.importers.emps import import_emps
from jawgauge.importers.mrd import detect_mrd_glitches, import_mrd, read_mrd
from jawgauge.io import InputError
from jawgauge.recording import load_recording

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
MRD = DATA / "mrd-davinci-tool4-left"
EMPS = DATA / "emps" / "DATA_EMPS.mat"
RUNS = ("00", "09", "22", "41")
ROLL = DATA / "mrd-davinci-tool4-left-roll-1"
FUTEK_NM_PER_COUNT = 0.000039811  # ../shared/data/README.md, columns 3 and 6


def _mrd(run, folder=MRD):
    p = folder / f"{run}.TXT"
    if not p.is_file():
        pytest.skip(f"MRD bench file {p} is absent (shared data not present)")
    return p


HEADER = (
    "%Used left spindle of tool number 5 with a 0.10 Hz Sine wave was implemented with and amplitude of 30.00 degrees, "
    "and a reaction torque of 10.00 percent torque\n%Back-end Time [ms], ...\n"
)


def _synthetic_mrd(tmp_path, *, gain=-0.9, ring_counts=0, n=4000, name="S.TXT"):
    """A small MRD-format file with a known jaw/spindle gain and an optional start ring."""
    t = np.arange(n) * 1e-3
    still = 200
    phase = np.clip(t - still * 1e-3, 0, None)
    target = 682.67 * (1 + np.cos(2 * np.pi * 1.0 * phase))  # spindle counts, 60 deg p-p
    spindle = np.round(target)
    spindle_deg = spindle * 360 / 8192
    jaw_deg = gain * spindle_deg + 50.0
    ring = ring_counts * np.exp(-t / 0.03) * np.sin(2 * np.pi * 40 * t)
    ring[still:] = 0
    jaw = np.round(jaw_deg / 360 * 4000 + ring)
    rows = np.column_stack([t, spindle, 400 + 0 * t, 0.05 + 0 * t, jaw, -220 + 0 * t, 0.1 + 0 * t, -0.03 + 0 * t, -spindle * 17.9, target])
    body = "\n".join(",".join(f"{v:.6g}" if j not in (0,) else f"{v:.3f}" for j, v in enumerate(r)) for r in rows)
    p = tmp_path / name
    p.write_text(HEADER + body + "\n")
    return p


# -------------------------------------------------------------- synthetic
def test_known_gain_is_recovered_and_streams_are_jaw_equivalent(tmp_path):
    src = _synthetic_mrd(tmp_path, gain=-0.9)
    res = import_mrd(src, tmp_path / "rec")
    rec = load_recording(tmp_path / "rec")
    tr = rec.meta["transmission"]
    # quantisation (0.044 deg spindle, 0.09 deg jaw) is the only error: the gain to 1e-3
    assert tr["jaw_per_motor"] == pytest.approx(-0.9, abs=1e-3)
    assert tr["ratio"] == pytest.approx(1 / tr["jaw_per_motor"])
    assert rec.meta["transmission_ratio_estimated"] is True and "least squares" in tr["method"]
    # a rigid, play-free transmission gives jaw = motor (to the jaw encoder's count)
    assert np.max(np.abs(rec.jaw.jaw_angle_deg - rec.drive.motor_angle_deg)) < 360 / 4000
    assert rec.meta["command_units_check"]["spindle_per_target"] == pytest.approx(1.0, abs=0.01)
    assert res.glitches == () and rec.meta["glitches"] == [] and rec.meta["trimmed"] is None
    assert rec.meta["sine_frequency_hz"] == 0.1 and rec.meta["reaction_torque_percent"] == 10.0


def test_a_start_ring_is_reported_and_trimmed_or_kept_as_told(tmp_path):
    src = _synthetic_mrd(tmp_path, ring_counts=60)
    trimmed = import_mrd(src, tmp_path / "trim")
    kept = import_mrd(src, tmp_path / "keep", trim_glitches=False)
    cols, _ = read_mrd(src)
    first_move = int(np.flatnonzero(np.abs(cols["spindle_counts"] - cols["spindle_counts"][0]) > 2)[0])
    for r in (trimmed, kept):
        assert [g.kind for g in r.glitches] == ["start_transient"]
        # the ring ends with the still stretch; 60 counts of a 4000-count encoder are 5.4 deg
        assert r.glitches[0].last_sample == first_move - 1 and r.glitches[0].size_deg > 5
        assert r.warnings and "start_transient" in r.warnings[0]
    rt, rk = load_recording(tmp_path / "trim"), load_recording(tmp_path / "keep")
    assert len(rk.drive) == 4000 and rk.meta["trimmed"] is None and rk.meta["glitches"]
    assert len(rt.drive) == 4000 - rt.meta["trimmed"]["samples"] and rt.drive.t_s[0] > 0
    assert "trimmed" in trimmed.summary() and "kept" in kept.summary()


def test_a_given_gain_is_used_and_the_estimate_kept_beside_it(tmp_path):
    src = _synthetic_mrd(tmp_path, gain=-0.9)
    rec = load_recording(import_mrd(src, tmp_path / "rec", jaw_per_motor=-0.85).path)
    tr = rec.meta["transmission"]
    assert tr["jaw_per_motor"] == -0.85 and tr["chosen"] == "given" and rec.meta["transmission_ratio_estimated"] is False
    assert tr["estimated_jaw_per_motor"] == pytest.approx(-0.9, abs=1e-3)


def test_transmission_estimate_is_not_pulled_by_a_direction_dependent_loop():
    t = np.arange(20000) * 1e-3
    motor = 30 * np.sin(2 * np.pi * 0.2 * t)
    v = np.gradient(motor)
    jaw = -0.88 * motor + 1.5 * np.sign(v)  # a 3 deg dead band-like loop
    tr = estimate_transmission(motor, jaw)
    assert tr.jaw_per_motor == pytest.approx(-0.88, abs=1e-3)
    assert tr.loop_half_width_deg == pytest.approx(1.5, abs=0.05)


@pytest.mark.parametrize(
    "text, words",
    [
        ("%only a header\n", "no data rows"),
        (HEADER + "0.000,1,2,3\n", "4 fields"),
        (HEADER + "0.000,1,2,3,4,5,6,7,8,x\n", "'x' is not a number"),
        (HEADER + "0.001,1,2,3,4,5,6,7,8,9\n0.001,1,2,3,4,5,6,7,8,9\n", "not increasing"),
    ],
)
def test_bad_mrd_files_raise_input_errors_naming_the_line(tmp_path, text, words):
    p = tmp_path / "bad.TXT"
    p.write_text(text)
    with pytest.raises(InputError) as e:
        read_mrd(p)
    assert words in str(e.value) and "bad.TXT" in str(e.value)


# ------------------------------------------------------------- real runs
@pytest.mark.parametrize("run", RUNS)
def test_shared_mrd_runs_import_cleanly(tmp_path, run):
    src = _mrd(run)
    import_mrd(src, tmp_path / run)
    rec = load_recording(tmp_path / run)
    tr = rec.meta["transmission"]
    # README: jaw vs spindle gain about -0.89
    assert -0.92 < tr["jaw_per_motor"] < -0.86
    # the 60 deg spindle stroke becomes ~54 deg of jaw-equivalent motion, like the jaw's
    assert np.ptp(rec.drive.motor_angle_deg) == pytest.approx(np.ptp(rec.jaw.jaw_angle_deg), rel=0.1)
    # the loop between motor and jaw is the README's 2-3 deg (plus the load's deflection)
    gap = rec.jaw.jaw_angle_deg - rec.drive.motor_angle_deg
    assert 1.0 < np.ptp(gap) < 8.0
    assert rec.meta["command_units_check"]["spindle_per_target"] == pytest.approx(1.0, abs=0.05)
    assert np.all(np.abs(rec.drive.motor_current_A) < 5)
    assert rec.drive.rate_hz == pytest.approx(1000.0, rel=1e-6) and rec.drive.t_s[-1] == pytest.approx(19.976 if run == "00" else 19.999)
    kinds = [g["kind"] for g in rec.meta["glitches"]]
    if run == "00":  # this run starts at rest: nothing to report
        assert kinds == [] and len(rec.drive) == 19977
    else:  # the others ring at the start while the spindle stands still
        assert kinds == ["start_transient"] and rec.meta["trimmed"]["samples"] == rec.meta["glitches"][0]["last_sample"] + 1
    if run == "09":  # 100 % load: the big one, 80 jaw counts
        assert rec.meta["glitches"][0]["size_deg"] == pytest.approx(80 * 360 / 4000)


def test_glitch_detector_on_the_raw_100_percent_run():
    cols, _ = read_mrd(_mrd("09"))
    gl = detect_mrd_glitches(cols)
    assert [g.kind for g in gl] == ["start_transient"]
    assert gl[0].last_sample == 489  # the spindle first moves at sample 490


def test_cli_import_mrd_prints_one_line_and_warns(tmp_path, capsys):
    src = _mrd("09")
    assert main(["import", "mrd", str(src), str(tmp_path / "r")]) == 0
    out, err = capsys.readouterr()
    assert len(out.strip().splitlines()) == 1 and out.startswith("import mrd: r: 19510 samples")
    assert "warning" in err and "start_transient" in err
    assert main(["import", "mrd", str(src), str(tmp_path / "r")]) == 2  # exists: not overwritten
    assert "already exists" in capsys.readouterr().err
    assert main(["info", str(tmp_path / "r")]) == 0


# ------------------------------------------------------------------- EMPS
def test_emps_imports_with_units_stated(tmp_path):
    if not EMPS.is_file():
        pytest.skip(f"{EMPS} is absent (shared data not present)")
    res = import_emps(EMPS, tmp_path / "emps")
    rec = load_recording(res.path)
    m = rec.meta
    assert len(rec.drive) == 24841 and rec.drive.rate_hz == pytest.approx(1000.0, rel=1e-3)
    assert "mm" in m["units"]["motor_angle_deg"] and "N" in m["units"]["motor_current_A"]
    assert np.array_equal(rec.jaw.jaw_angle_deg, rec.drive.motor_angle_deg)
    # position 0..246 mm, force = gtau*vir within ±gtau*4.4 V
    assert 240 < np.ptp(rec.drive.motor_angle_deg) < 250
    assert np.max(np.abs(rec.drive.motor_current_A)) == pytest.approx(35.15065188 * 4.325661900120147, rel=1e-6)
    # the published inverse model fits this force (a check of the unit conversion): with
    # velocity/acceleration by central differences it leaves a residual far below the force's spread
    q = rec.drive.motor_angle_deg / 1000.0
    dt = np.median(np.diff(rec.drive.t_s))
    from scipy.signal import savgol_filter

    qd = savgol_filter(q, 51, 3, deriv=1, delta=dt)
    qdd = savgol_filter(q, 51, 3, deriv=2, delta=dt)
    p = m["published_inverse_model"]["SI"]
    model = p["M_kg"] * qdd + p["Fv_N_s_per_m"] * qd + p["Fc_N"] * np.sign(qd) + p["offset_N"]
    resid = rec.drive.motor_current_A - model
    assert np.std(resid[100:-100]) < 0.25 * np.std(rec.drive.motor_current_A)


def test_emps_bad_file_is_an_input_error(tmp_path, capsys):
    p = tmp_path / "x.mat"
    p.write_text("not a mat file")
    with pytest.raises(InputError, match="x.mat"):
        import_emps(p, tmp_path / "out")
    assert main(["import", "emps", str(p), str(tmp_path / "out")]) == 2
    assert not (tmp_path / "out").exists()


# ------------------------------------------------- the Futek torques and the header's conditions
def _raw_rows(path):
    """The file's data rows read apart from read_mrd (numpy's own parser), for an independent check."""
    return np.loadtxt(path, delimiter=",", comments="%")


@pytest.mark.parametrize("folder, run", [(MRD, "22"), (MRD, "09"), (ROLL, "203"), (ROLL, "000")])
def test_torques_are_the_futek_columns_in_newton_metres(tmp_path, folder, run):
    src = _mrd(run, folder)
    drive = load_recording(import_mrd(src, tmp_path / "rec").path).drive
    raw = _raw_rows(src)
    rows = np.searchsorted(raw[:, 0], drive.t_s)  # the kept samples (a start transient may be trimmed)
    np.testing.assert_array_equal(raw[rows, 0], drive.t_s)
    np.testing.assert_allclose(drive.spindle_torque_Nm, raw[rows, 2] * FUTEK_NM_PER_COUNT, rtol=1e-12, atol=0)
    np.testing.assert_allclose(drive.load_torque_Nm, raw[rows, 5] * FUTEK_NM_PER_COUNT, rtol=1e-12, atol=0)
    # a da Vinci tool's cable drive: milli- to a few tenths of a newton metre, never tens
    for x in (drive.spindle_torque_Nm, drive.load_torque_Nm):
        assert 1e-3 < np.quantile(np.abs(x), 0.99) < 1.0


def test_load_torque_grows_with_the_headers_reaction_torque(tmp_path):
    """The jaw-side torque follows the load the header states: 10 % < 30 % < 100 % (tool 4 L_2)."""
    load = {}
    for run in ("00", "22", "09"):
        rec = load_recording(import_mrd(_mrd(run), tmp_path / run).path)
        load[rec.meta["reaction_torque_percent"]] = float(np.median(np.abs(rec.drive.load_torque_Nm)))
    assert sorted(load) == [10.0, 30.0, 100.0]
    assert load[10.0] < load[30.0] < load[100.0]


def test_meta_json_keeps_the_headers_conditions(tmp_path):
    rec = load_recording(import_mrd(_mrd("22"), tmp_path / "rec").path)
    assert rec.meta["sine_frequency_hz"] == 0.3 and rec.meta["reaction_torque_percent"] == 30.0
    assert rec.meta["sine_amplitude_deg"] == 30.0
    assert rec.meta["header_values"]["torque0AverageTorque"] == 338.56
    assert set(rec.meta["columns"]) >= {"drive.spindle_torque_Nm", "drive.load_torque_Nm"}


# the README's file naming: ZXY.TXT, Z the wrist yaw, Y the torque level
ROLL_YAW_RAD = {"0": 0.52, "1": 0.0, "2": -0.52, "3": -1.05, "4": -1.57}
ROLL_TORQUE_PERCENT = {"0": 20.0, "3": 80.0}


@pytest.mark.parametrize("run", ["000", "003", "200", "203", "400", "403"])
def test_roll_session_header_values_follow_the_file_names(tmp_path, run):
    src = _mrd(run, ROLL)
    res = import_mrd(src, tmp_path / run)
    meta = load_recording(res.path).meta
    values = meta["header_values"]
    assert values["Yaw_rad"] == ROLL_YAW_RAD[run[0]]
    assert values["Freq_Hz"] == 0.3 and meta["sine_frequency_hz"] == 0.3
    assert values["Torque_Pct"] == ROLL_TORQUE_PERCENT[run[2]] == meta["reaction_torque_percent"]
    assert not any("%Used line" in w for w in res.warnings)  # the two statements agree in these files


def test_header_name_value_lines_stand_in_and_disagreements_are_warned(tmp_path):
    src = _synthetic_mrd(tmp_path)
    text = src.read_text()
    no_used = tmp_path / "N.TXT"
    no_used.write_text("%Freq_Hz=1.00\n%Torque_Pct=40.00\n%Yaw_rad=-0.52\n" + text.split("\n", 1)[1])
    meta = load_recording(import_mrd(no_used, tmp_path / "n").path).meta
    assert meta["sine_frequency_hz"] == 1.0 and meta["reaction_torque_percent"] == 40.0
    assert meta["header_values"] == {"Freq_Hz": 1.0, "Torque_Pct": 40.0, "Yaw_rad": -0.52}
    both = tmp_path / "B.TXT"
    both.write_text("%Torque_Pct=40.00\n" + text)  # the %Used line says 10 %
    res = import_mrd(both, tmp_path / "b")
    assert load_recording(res.path).meta["reaction_torque_percent"] == 10.0
    assert any("reaction_torque_percent 10 in its %Used line and 40 in %Torque_Pct=" in w for w in res.warnings)


def test_synthetic_torques_are_scaled(tmp_path):
    drive = load_recording(import_mrd(_synthetic_mrd(tmp_path), tmp_path / "rec").path).drive
    np.testing.assert_allclose(drive.spindle_torque_Nm, 400 * FUTEK_NM_PER_COUNT)
    np.testing.assert_allclose(drive.load_torque_Nm, -220 * FUTEK_NM_PER_COUNT)


@pytest.mark.parametrize("bad, words", [("-22o", "'-22o' is not a number"), ("nan", "non-finite"), ("", "'' is not a number")],
                         ids=["typo", "nan", "empty"])
def test_malformed_torque_column_is_an_input_error_naming_the_line(tmp_path, bad, words):
    src = _synthetic_mrd(tmp_path)
    lines = src.read_text().split("\n")
    line = 2 + 1 + 40  # two header lines, then the 41st data row
    cells = lines[line - 1].split(",")
    cells[5] = bad  # column 6, the jaw-side Futek torque
    lines[line - 1] = ",".join(cells)
    src.write_text("\n".join(lines))
    before = src.read_bytes()
    with pytest.raises(InputError, match=words) as exc:
        import_mrd(src, tmp_path / "rec")
    assert exc.value.line == line and exc.value.path == src and "Fix:" in str(exc.value)
    assert not (tmp_path / "rec").exists() and src.read_bytes() == before

"""The recording format jawgauge-recording/1: round trips and every documented bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jawgauge.io import InputError, read_csv_columns, write_csv
from jawgauge.recording import (
    FORMAT,
    DriveStream,
    FramesStream,
    JawStream,
    Recording,
    TruthStream,
    load_recording,
    write_recording,
)


def make_recording(n=200, rate_hz=1000.0, with_truth=True, with_jaw=True):
    t = np.arange(n) / rate_hz
    motor = 30 * np.sin(2 * np.pi * 0.47 * t)
    drive = DriveStream(
        t_s=t,
        motor_angle_deg=motor,
        motor_current_A=0.1 * np.cos(2 * np.pi * 0.47 * t),
        command_deg=motor,
        expected_deg=motor,
    )
    truth = TruthStream(t_s=t, jaw_angle_deg=motor - 1.0, stage=np.sign(np.cos(2 * np.pi * 0.47 * t)).astype(int)) if with_truth else None
    jaw = JawStream(t_s=t, jaw_angle_deg=motor - 1.0, sigma_deg=np.full(n, 0.01)) if with_jaw else None
    return Recording(meta={"rates_hz": {"drive": rate_hz}, "notes": "test"}, drive=drive, truth=truth, jaw=jaw)


def write_frames(folder: Path, numbers, t_cam):
    import cv2

    (folder / "frames").mkdir()
    for n in numbers:
        cv2.imwrite(str(folder / "frames" / f"{n:06d}.png"), np.full((8, 8), n % 255, np.uint8))
    write_csv(folder / "frames.csv", {"frame": np.asarray(numbers), "t_s": np.asarray(t_cam)})


def test_round_trip_preserves_every_stream(tmp_path):
    rec = make_recording()
    out = write_recording(tmp_path / "rec", rec)
    back = load_recording(out)
    assert back.meta["format"] == FORMAT
    assert back.meta["notes"] == "test"
    for name in ("t_s", "motor_angle_deg", "motor_current_A", "command_deg", "expected_deg"):
        np.testing.assert_allclose(getattr(back.drive, name), getattr(rec.drive, name), rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(back.truth.stage, rec.truth.stage)
    np.testing.assert_allclose(back.jaw.sigma_deg, rec.jaw.sigma_deg)
    assert back.drive.trigger is None and back.frames is None
    assert back.drive.rate_hz == pytest.approx(1000.0)


def test_round_trip_with_image_frames_and_dropped_frame(tmp_path):
    rec = make_recording()
    src = tmp_path / "src"
    src.mkdir()
    numbers = [0, 1, 3, 4]  # frame 2 dropped: simply absent
    write_frames(src, numbers, [0.0, 0.05, 0.15, 0.2])
    frames = FramesStream(frame=numbers, t_s=[0.0, 0.05, 0.15, 0.2], image_dir=src / "frames")
    out = write_recording(tmp_path / "rec", rec.replace(frames=frames))
    back = load_recording(out)
    assert list(back.frames.frame) == numbers
    assert back.frames.image_path(3).name == "000003.png"
    s = back.summary()
    assert s["streams"]["frames"]["dropped_frames"] == 1
    assert s["clocks"]["camera"] == [0.0, 0.2]


def test_existing_output_is_refused_and_left_alone(tmp_path):
    out = write_recording(tmp_path / "rec", make_recording())
    before = (out / "drive.csv").read_bytes()
    with pytest.raises(InputError, match="already exists"):
        write_recording(out, make_recording(n=10))
    assert (out / "drive.csv").read_bytes() == before


def test_failed_write_leaves_nothing(tmp_path):
    def broken_writer(folder):
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        write_recording(tmp_path / "rec", make_recording(), frame_writer=broken_writer)
    assert list(tmp_path.iterdir()) == []


@pytest.fixture
def rec_dir(tmp_path):
    return write_recording(tmp_path / "rec", make_recording(n=20))


def _edit(path: Path, fn):
    lines = path.read_text().split("\n")
    path.write_text("\n".join(fn(lines)))


@pytest.mark.parametrize(
    "edit, match, line",
    [
        (lambda L: [L[0].replace(",command_deg", ",cmd")] + [l for l in L[1:]], "required column 'command_deg' is missing", 1),
        (lambda L: [L[0].replace("t_s", "t_ms")] + L[1:], "unit 'ms'", 1),
        (lambda L: [L[0].replace("motor_current_A", "motor_current_mA")] + L[1:], "unit 'mA'", 1),
        (lambda L: L[:5] + [L[4]] + L[5:], "duplicate", 6),
        (lambda L: L[:3] + [L[5], L[4], L[3]] + L[6:], "decreasing", 5),
        (lambda L: L[:7] + [L[7].replace(L[7].split(",")[1], "nan", 1)] + L[8:], "non-finite", 8),
        (lambda L: L[:7] + [L[7].replace(L[7].split(",")[1], "inf", 1)] + L[8:], "non-finite", 8),
        (lambda L: L[:9] + [L[9].replace(L[9].split(",")[2], "abc", 1)] + L[10:], "not a number", 10),
        (lambda L: L[:-2] + [L[-2][: len(L[-2]) // 2]], "truncated", 21),
        (lambda L: L[:1], "empty", 2),
        (lambda L: [""], "empty", 1),
    ],
    ids=["missing-column", "unknown-time-unit", "unknown-current-unit", "duplicate-t", "decreasing-t", "nan", "inf", "text", "truncated", "empty-stream", "empty-file"],
)
def test_bad_drive_csv_names_file_line_and_fix(rec_dir, edit, match, line):
    _edit(rec_dir / "drive.csv", edit)
    with pytest.raises(InputError, match=match) as exc:
        load_recording(rec_dir)
    err = exc.value
    assert err.path == rec_dir / "drive.csv"
    assert err.line == line
    assert "Fix:" in str(err) and str(rec_dir / "drive.csv") in str(err)


def test_meta_errors(rec_dir):
    (rec_dir / "meta.json").write_text(json.dumps({"format": "other/2"}))
    with pytest.raises(InputError, match="not 'jawgauge-recording/1'"):
        load_recording(rec_dir)
    (rec_dir / "meta.json").write_text("{broken")
    with pytest.raises(InputError, match="invalid JSON") as exc:
        load_recording(rec_dir)
    assert exc.value.line == 1
    (rec_dir / "meta.json").unlink()
    with pytest.raises(InputError, match="meta.json is missing"):
        load_recording(rec_dir)


def test_frames_rows_without_images_are_named(tmp_path):
    rec_dir = write_recording(tmp_path / "rec", make_recording(n=20))
    write_frames(rec_dir, [0, 1, 2, 3], [0.0, 0.05, 0.1, 0.15])
    (rec_dir / "frames" / "000002.png").unlink()
    with pytest.raises(InputError, match="frame 2 is missing") as exc:
        load_recording(rec_dir)
    assert exc.value.line == 4 and exc.value.path.name == "frames.csv"


def test_frames_without_source_and_source_without_csv(tmp_path):
    rec_dir = write_recording(tmp_path / "rec", make_recording(n=20))
    write_csv(rec_dir / "frames.csv", {"frame": np.arange(3), "t_s": np.arange(3) * 0.05})
    with pytest.raises(InputError, match="no frame source"):
        load_recording(rec_dir)
    (rec_dir / "frames.csv").unlink()
    (rec_dir / "frames").mkdir()
    with pytest.raises(InputError, match="frames.csv is missing"):
        load_recording(rec_dir)


def test_bad_truth_stage_and_jaw_sigma(rec_dir):
    _edit(rec_dir / "truth.csv", lambda L: L[:3] + [L[3].rsplit(",", 1)[0] + ",2"] + L[4:])
    with pytest.raises(InputError, match="stage 2") as exc:
        load_recording(rec_dir)
    assert exc.value.line == 4


def test_info_command_summarises(rec_dir, capsys):
    from jawgauge.cli import main

    assert main(["info", str(rec_dir)]) == 0
    out = capsys.readouterr().out
    assert "valid jawgauge-recording/1" in out and "drive" in out and "1000.000 Hz" in out
    assert main(["info", str(rec_dir), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["streams"]["drive"]["samples"] == 20
    assert summary["clocks"]["drive"] == [0.0, pytest.approx(0.019)]


def test_info_command_bad_input_exit_code_2(rec_dir, capsys):
    from jawgauge.cli import main

    _edit(rec_dir / "drive.csv", lambda L: L[:4] + [L[3]] + L[4:])
    assert main(["info", str(rec_dir)]) == 2
    err = capsys.readouterr().err
    assert "drive.csv, line 5" in err and "Fix:" in err


# ------------------------------------------------------- property-based tests
HEADER = "t_s,motor_angle_deg,motor_current_A,command_deg"
cell = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-5, 5).map(str),
    st.sampled_from(["", "nan", "-inf", "1e999", "abc", "0x1", " ", "1,2", "\x00", "é"]),
)
row = st.lists(cell, min_size=0, max_size=6).map(",".join)
header = st.one_of(st.just(HEADER), st.sampled_from([HEADER.replace("t_s", "t_ms"), "t_s,motor_angle_deg", HEADER + ",trigger", ""]))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(h=header, rows=st.lists(row, max_size=8), trailing_newline=st.booleans())
def test_malformed_drive_csv_only_raises_documented_error(tmp_path_factory, h, rows, trailing_newline):
    folder = tmp_path_factory.mktemp("prop")
    text = "\n".join([h] + rows) + ("\n" if trailing_newline else "")
    path = folder / "drive.csv"
    path.write_bytes(text.encode("utf-8"))
    (folder / "meta.json").write_text(json.dumps({"format": FORMAT}))
    before = sorted(p.name for p in folder.iterdir()), path.read_bytes()
    try:
        rec = load_recording(folder)
    except InputError as exc:
        assert exc.path is not None and "Fix:" in str(exc)
    else:
        d = rec.drive
        assert len(d) >= 1 and np.all(np.isfinite(d.motor_angle_deg)) and np.all(np.diff(d.t_s) > 0)
    assert (sorted(p.name for p in folder.iterdir()), path.read_bytes()) == before  # nothing written or modified


@settings(max_examples=60, deadline=None)
@given(
    t=st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=30, unique=True).map(sorted),
    seed=st.integers(0, 2**32 - 1),
)
def test_round_trip_property(tmp_path_factory, t, seed):
    rng = np.random.default_rng(seed)
    t = np.asarray(t)
    if len(t) > 1 and np.min(np.diff(t)) < 1e-6:
        return  # below the 1 ns precision of the time column by construction; not a valid drive log
    a = rng.normal(0, 30, len(t))
    rec = Recording(meta={}, drive=DriveStream(t_s=t, motor_angle_deg=a, motor_current_A=a / 100, command_deg=a))
    back = load_recording(write_recording(tmp_path_factory.mktemp("rt") / "rec", rec))
    np.testing.assert_allclose(back.drive.t_s, t, atol=1e-9 * max(1, np.abs(t).max()))
    np.testing.assert_allclose(back.drive.motor_angle_deg, a, rtol=1e-9)


def test_read_csv_columns_optional_and_empty_cells(tmp_path):
    p = tmp_path / "a.csv"
    p.write_text("t_s,jaw_angle_deg,sigma_deg\n0,1,\n1,2,0.1\n")
    c = read_csv_columns(p, ["t_s", "jaw_angle_deg"], ["sigma_deg"], allow_empty_cells=["sigma_deg"])
    assert np.isnan(c["sigma_deg"][0]) and c["sigma_deg"][1] == 0.1


# ------------------------------------------------ python-control must not be shadowed
def test_python_control_is_not_shadowed():
    pytest.importorskip("control", reason="python-control is part of the test extras")
    code = (
        "import control, jawgauge.control, jawgauge.vision, jawgauge.calibration;"
        "assert hasattr(control, 'tf') and hasattr(control, 'step_response'), control.__file__;"
        "assert jawgauge.control.__name__ == 'jawgauge.control';"
        "print(control.__file__)"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    # from a neutral folder (a user's project) ...
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=Path(__file__).parent, env=env)
    assert out.returncode == 0, out.stderr
    assert "jawgauge" not in Path(out.stdout.strip()).parts[-3:-1]
    # ... and in this very process
    import control

    import jawgauge.control

    assert hasattr(control, "tf") and jawgauge.control.__name__ == "jawgauge.control"


# ------------------------------------------------- measured torques (optional drive columns)
def _with_torques(rec_dir, spindle="0.01", load="-0.02", header=("spindle_torque_Nm", "load_torque_Nm")):
    def add(L):
        out = [L[0] + "," + ",".join(header)]
        out += [ln + f",{spindle},{load}" if ln else ln for ln in L[1:]]
        return out

    _edit(rec_dir / "drive.csv", add)


def test_torque_columns_load_when_present_and_are_none_when_absent(rec_dir, capsys):
    from jawgauge.cli import main

    before = load_recording(rec_dir).drive
    assert before.spindle_torque_Nm is None and before.load_torque_Nm is None
    _with_torques(rec_dir, spindle="0.0125", load="-0.0375")
    drive = load_recording(rec_dir).drive
    assert drive.spindle_torque_Nm.tolist() == [0.0125] * 20
    assert drive.load_torque_Nm.tolist() == [-0.0375] * 20
    np.testing.assert_array_equal(drive.motor_angle_deg, before.motor_angle_deg)
    assert main(["info", str(rec_dir), "--json"]) == 0
    cols = json.loads(capsys.readouterr().out)["streams"]["drive"]["columns"]
    assert "spindle_torque_Nm" in cols and "load_torque_Nm" in cols


@pytest.mark.parametrize(
    "kw, match, line",
    [
        ({"load": "abc"}, "column 'load_torque_Nm' holds 'abc', which is not a number", 2),
        ({"spindle": "nan"}, "column 'spindle_torque_Nm' holds a non-finite value", 2),
        ({"header": ("spindle_torque_Nm", "load_torque_mNm")}, "unit 'mNm'", 1),
        ({"header": ("spindle_torque_counts", "load_torque_Nm")}, "unit 'counts'", 1),
    ],
    ids=["text", "nan", "milli-newton-metre", "raw-counts"],
)
def test_malformed_torque_column_names_file_line_and_fix(rec_dir, kw, match, line):
    _with_torques(rec_dir, **kw)
    with pytest.raises(InputError, match=match) as exc:
        load_recording(rec_dir)
    assert exc.value.path == rec_dir / "drive.csv" and exc.value.line == line
    assert "Fix:" in str(exc.value)


def test_committed_sample_still_loads_without_torques():
    sample = Path(__file__).resolve().parents[1] / "samples" / "seed_sine"
    if not (sample / "meta.json").exists():
        pytest.skip("samples/seed_sine is absent")
    drive = load_recording(sample).drive
    assert drive.spindle_torque_Nm is None and drive.load_torque_Nm is None

"""Every command over odd inputs: exit code 0 or 2, a message that names the input and the fix, never a traceback.

The odd inputs: real runs cut short, a run that moves one way only, constant
signals, a jaw that never rests (no play), a few frames, files that are not
what they claim, and each shared real session (MRD tool 4 L_4, tool 5 L_3,
EMPS; skipped when ../shared/data is absent).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from jawgauge.cli import COMMANDS, main
from jawgauge.recording import DriveStream, JawStream, Recording, write_recording

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
MRD_SESSIONS = {"tool4": DATA / "mrd-davinci-tool4-left", "tool5": DATA / "mrd-davinci-tool5-left-3"}
#: the commands that take a recording, each run on every odd recording (:func:`_assert_every_command_is_fine`)
RECORDING_COMMANDS = ("info", "train", "evaluate", "diagnose", "sync", "measure")


def _junk(tmp: Path) -> Path:
    junk = tmp / "junk.txt"
    junk.write_text("not what it claims\n")
    return junk


def _trajectory(tmp: Path, speed_m_per_s: float) -> Path:
    """A marker trajectory moving at a constant speed (0: one long stop)."""
    rows = ["frame,time_s,marker_id,x_m,y_m,z_m,rx_rad,ry_rad,rz_rad,reproj_px,ok"]
    rows += [f"{k},{k / 30:.4f},0,{0.01 + speed_m_per_s * k / 30:.6f},0.02,0.5,0,0,0,0.1,1" for k in range(90)]
    path = tmp / f"traj{speed_m_per_s:g}.csv"
    path.write_text("\n".join(rows) + "\n")
    return path


def _signal_csv(tmp: Path) -> Path:
    path = tmp / "signal.csv"
    path.write_text("time_s,x_m\n" + "".join(f"{k / 100:.2f},{np.sin(k / 10):.6f}\n" for k in range(200)))
    return path


#: the other commands, each with its odd command lines (built in a fresh folder) and the exit code they must end with
STANDALONE_CASES = {
    "simulate": [(lambda d: ["simulate", d / "s0", "--duration", 0], 2), (lambda d: ["simulate", d / "s1", "--effect", "wobble=3"], 2),
                 (lambda d: ["simulate", d / "s2", "--like", _junk(d)], 2), (lambda d: ["simulate", d / "s3", "--model", _junk(d)], 2),
                 (lambda d: ["simulate", d / "s4", "--no-video", "--play-drift", "clearance_swing_hz=-1"], 2)],
    "import": [(lambda d: ["import", "mrd", _junk(d), d / "i0"], 2), (lambda d: ["import", "mrd", d / "missing.TXT", d / "i1"], 2),
               (lambda d: ["import", "emps", _junk(d), d / "i2"], 2)],
    "calibrate": [(lambda d: ["calibrate", _junk(d), "--board", "chessboard:9x6:0.025", "--out", d / "cam.json"], 2)],
    "view": [(lambda d: ["view", _junk(d), "--dry-run"], 2), (lambda d: ["view", d / "missing.rrd", "--dry-run"], 2)],
    "demo": [(lambda d: ["demo", "--out", _junk(d)], 2)],  # a file where the report folder should go
    "measure": [(lambda d: ["measure", _junk(d)], 2)],
    # commands other branches add (identify, batch): their cases run once they are in COMMANDS
    "identify": [(lambda d: ["identify", _junk(d), "--out", d / "id", "--rrd", d / "id.txt"], 2)],
    "batch": [(lambda d: ["batch", "diagnose", _junk(d), "--out", d / "b", "--max-effects", -1], 2)],
    "track-markers": [(lambda d: ["track-markers", _junk(d), "--camera", _junk(d), "--dict", "DICT_4X4_50", "--size-m", 0.04, "--out", d / "t.csv"], 2)],
    "repeatability": [(lambda d: ["repeatability", _junk(d), "--out", d / "r0"], 2), 
                      # one stop reached once: written, RP n/a with a note; a trajectory that never stops: refused
                      (lambda d: ["repeatability", _trajectory(d, 0.0), "--out", d / "r1"], 0), (lambda d: ["repeatability", _trajectory(d, 0.05), "--out", d / "r2"], 2)],
    "teleop": [(lambda d: ["teleop", _junk(d), "--out", d / "t0"], 2), (lambda d: ["teleop", _signal_csv(d), "--out", d / "t1"], 2),
               (lambda d: ["teleop", "--out", d / "t2"], 2), (lambda d: ["teleop", "--simulate", 0, "--scale", 0, "--out", d / "t3"], 2)],
    "filter-tremor": [(lambda d: ["filter-tremor", _junk(d), "--rate-hz", 100, "--out", d / "f0.csv"], 2),
                      (lambda d: ["filter-tremor", _signal_csv(d), "--rate-hz", 20, "--out", d / "f1.csv"], 2)],
}


def test_every_command_has_odd_inputs():
    """A command added to the CLI needs its odd inputs here too."""
    missing = set(COMMANDS) - set(STANDALONE_CASES) - set(RECORDING_COMMANDS)
    assert not missing, f"add odd-input cases for: {', '.join(sorted(missing))}"


@pytest.mark.parametrize("command", sorted(set(STANDALONE_CASES) & set(COMMANDS)))
def test_commands_over_odd_files_and_options(capsys, tmp_path, command):
    for k, (argv, want) in enumerate(STANDALONE_CASES[command]):
        folder = tmp_path / str(k)
        folder.mkdir()
        assert run_cli(capsys, *argv(folder))[0] == want


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    """One command line in-process; its exit code must be 0 or 2, and 2 must come with a proper message."""
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "Traceback" not in out, err
    assert rc in (0, 2), (argv, rc, err)
    if rc == 2:
        assert err.startswith(f"jawgauge {argv[0]}: error: ") and ". Fix: " in err, err
    return rc, out, err


def _recording(folder: Path, t, motor, jaw, current=None, command=None) -> Path:
    t = np.asarray(t, float)
    drive = DriveStream(t_s=t, motor_angle_deg=motor, motor_current_A=np.zeros_like(t) if current is None else current,
                        command_deg=motor if command is None else command)
    write_recording(folder, Recording(meta={"notes": "odd input"}, drive=drive, jaw=JawStream(t_s=t, jaw_angle_deg=jaw)))
    return folder


def _play(motor, width):
    jaw, j = np.empty_like(motor), float(motor[0])
    for k, m in enumerate(motor):
        j = min(max(j, m - width / 2), m + width / 2)
        jaw[k] = j
    return jaw


@pytest.fixture(scope="module")
def odd(tmp_path_factory):
    """The synthetic odd recordings, each a folder."""
    root = tmp_path_factory.mktemp("odd")
    t = np.arange(6000) * 1e-3
    sine = 30 * np.sin(2 * np.pi * 0.5 * t)
    rng = np.random.default_rng(0)
    cur = 0.1 * np.sign(np.cos(2 * np.pi * 0.5 * t)) + 0.005 * rng.standard_normal(len(t))
    ramp = np.linspace(0, 30, len(t))
    return {
        "short": _recording(root / "short", t[:40], sine[:40], _play(sine[:40], 4.0)),
        "one_direction": _recording(root / "one_direction", t, ramp, ramp - 2.0, current=0.1 + 0 * t),
        "constant": _recording(root / "constant", t, np.full(len(t), 5.0), np.full(len(t), 5.0), current=np.full(len(t), 0.1)),
        "never_rests": _recording(root / "never_rests", t, sine, sine.copy(), current=cur),
        "flat_command": _recording(root / "flat_command", t, sine, _play(sine, 4.0), current=cur, command=np.zeros(len(t))),
    }


def _assert_every_command_is_fine(capsys, rec: Path, out: Path) -> dict:
    """info, train, evaluate, diagnose, sync, measure and simulate --like on one recording; their exit codes by command."""
    extra = {"info": [], "train": ["--out", out / "train", "--max-samples", 20000], "evaluate": ["--out", out / "evaluate"],
             "diagnose": ["--out", out / "diagnose"], "sync": ["--out", out / "sync"], "measure": ["--out", out / "angles.csv"]}
    codes = {cmd: run_cli(capsys, cmd, rec, *extra[cmd])[0] for cmd in RECORDING_COMMANDS}
    codes["simulate --like"] = run_cli(capsys, "simulate", out / "like", "--like", rec)[0]  # the recording's motor replayed
    for cmd, rc in codes.items():  # a refusal writes nothing
        if rc == 2 and cmd in ("train", "evaluate", "diagnose"):
            assert not (out / cmd).exists(), cmd
    return codes


@pytest.mark.parametrize("case", ["short", "one_direction", "constant", "never_rests", "flat_command"])
def test_odd_recordings_through_every_recording_command(capsys, tmp_path, odd, case):
    codes = _assert_every_command_is_fine(capsys, odd[case], tmp_path)
    assert codes["info"] == 0  # each is a valid recording: only what is asked of it is impossible
    assert codes["sync"] == 2 and codes["measure"] == 2  # no frames to measure
    if case in ("short", "one_direction", "constant", "never_rests"):
        # no backlash to learn from: a jaw that never rests, a motor that never turns, or nothing at all
        assert codes["train"] == 2
    if case == "flat_command":
        # theta_e never moves: train takes the direction from the motor (and says so); there are no cycles to evaluate
        assert codes["train"] == 0 and codes["evaluate"] == 2


def test_the_refusals_say_what_is_wrong(capsys, tmp_path, odd):
    _, _, err = run_cli(capsys, "train", odd["never_rests"], "--out", tmp_path / "m")
    assert "backlash" in err and "never_rests" in err
    _, _, err = run_cli(capsys, "train", odd["flat_command"], "--out", tmp_path / "m2", "--direction", "expected")
    assert "never moves" in err and "--direction motor" in err
    _, _, err = run_cli(capsys, "evaluate", odd["flat_command"], "--out", tmp_path / "e")
    assert "does not move" in err and "drive.csv" in err
    _, _, err = run_cli(capsys, "diagnose", odd["short"], "--out", tmp_path / "d")
    assert "too short" in err and not (tmp_path / "d").exists()


def test_a_few_frames_are_refused_cleanly(capsys, tmp_path):
    rec = tmp_path / "frames"
    assert run_cli(capsys, "simulate", rec, "--duration", 0.3, "--camera-fps", 20, "--image-size", "160x120")[0] == 0
    _assert_every_command_is_fine(capsys, rec, tmp_path / "out")


def _mrd_file(session: str, run: str) -> Path:
    p = MRD_SESSIONS[session] / f"{run}.TXT"
    if not p.is_file():
        pytest.skip(f"MRD bench file {p} is absent (shared data not present)")
    return p


@pytest.mark.parametrize("rows", [150, 1500, 6000])
def test_real_runs_cut_short(capsys, tmp_path, rows):
    """The first rows of a real run (0.15 s, 1.5 s and 6 s of a 0.1 Hz sine: less than one cycle)."""
    src = _mrd_file("tool5", "03")
    lines = src.read_text(encoding="latin-1").splitlines()
    header = [ln for ln in lines if ln.startswith("%")]
    cut = tmp_path / "03cut.TXT"
    cut.write_text("\n".join(header + [ln for ln in lines if not ln.startswith("%")][:rows]) + "\n")
    rc, _, _ = run_cli(capsys, "import", "mrd", cut, tmp_path / "rec")
    if rc == 0:
        codes = _assert_every_command_is_fine(capsys, tmp_path / "rec", tmp_path / "out")
        assert codes["evaluate"] == 2  # no complete cycle in any of them


@pytest.mark.parametrize("session", sorted(MRD_SESSIONS))
def test_each_shared_real_session_trains_and_evaluates(capsys, tmp_path, session):
    files = sorted(MRD_SESSIONS[session].glob("*.TXT"))
    if not files:
        pytest.skip(f"{MRD_SESSIONS[session]} is absent (shared data not present)")
    recs = []
    for f in files:
        assert run_cli(capsys, "import", "mrd", f, tmp_path / f.stem)[0] == 0
        recs.append(tmp_path / f.stem)
    rc, out, _ = run_cli(capsys, "train", *recs[1:], "--test", recs[0], "--out", tmp_path / "model", "--max-samples", 20000)
    assert rc == 0 and "heldout" in out
    assert run_cli(capsys, "evaluate", *recs, "--baseline", recs[0], "--out", tmp_path / "eval")[0] == 0
    assert run_cli(capsys, "diagnose", recs[-1], "--out", tmp_path / "diag")[0] == 0
    assert run_cli(capsys, "info", recs[0])[0] == 0


def test_the_emps_session(capsys, tmp_path):
    src = DATA / "emps" / "DATA_EMPS.mat"
    if not src.is_file():
        pytest.skip(f"{src} is absent (shared data not present)")
    assert run_cli(capsys, "import", "emps", src, tmp_path / "emps")[0] == 0
    # a linear axis without play: nothing to train on, but said so
    assert run_cli(capsys, "train", tmp_path / "emps", "--out", tmp_path / "m", "--max-samples", 20000)[0] in (0, 2)
    assert run_cli(capsys, "evaluate", tmp_path / "emps", "--out", tmp_path / "e")[0] in (0, 2)


def test_a_closed_pipe_ends_quietly(tmp_path, odd):
    """`jawgauge info REC | head` closes the pipe early: no BrokenPipeError traceback."""
    p = subprocess.Popen([sys.executable, "-m", "jawgauge", "info", str(odd["never_rests"])], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()  # the reader is gone before the first line is printed
    err = p.stderr.read().decode()
    p.wait(timeout=60)
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    assert p.returncode == 141


@pytest.mark.parametrize("extra", [[], ["--joints", "joints.json"]])
def test_an_output_that_is_the_input_is_refused_first(capsys, tmp_path, extra):
    video = tmp_path / "run.mp4"
    video.write_bytes(b"not decoded: the check comes first")
    rc, _, err = run_cli(capsys, "measure", video, *extra, "--out", video)
    assert rc == 2 and "the output would be written inside the input" in err
    assert video.read_bytes() == b"not decoded: the check comes first"


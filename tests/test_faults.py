"""What a lab's disk, files and hands do during a run, with real faults (no mocks).

A truncated image among many, a full tmpfs, a read-only mount, a real signal to a
real child process (the Rerun viewer, a batch on a real LocalCluster), two batches
into one folder at once.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.special import erf

from jawgauge.angles import read_angles_csv
from jawgauge.cli import main


def _edge_frames(folder: Path, angles_deg, ext: str = ".png") -> list[Path]:
    """One image per angle: a blurred straight edge through the centre, at that angle."""
    folder.mkdir(parents=True, exist_ok=True)
    y, x = np.mgrid[0:120, 0:160]
    paths = []
    for n, a in enumerate(angles_deg):
        r = np.radians(a)
        d = (x - 80) * np.sin(r) + (y - 60) * np.cos(r)
        path = folder / f"{n:06d}{ext}"
        cv2.imwrite(str(path), (60 + 120 * 0.5 * (1 + erf(d / 1.5))).astype(np.uint8))
        paths.append(path)
    return paths


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


# ------------------------------------------------------------------ 1. a frame that cannot be decoded
@pytest.mark.parametrize("ext", [".png", ".jpg"])
def test_a_truncated_image_is_a_frame_with_ok_0_and_measuring_goes_on(tmp_path, capsys, ext):
    angles = 5.0 + 0.5 * np.arange(12)
    files = _edge_frames(tmp_path / "frames", angles, ext)
    _truncate(files[7])
    out = tmp_path / "angles.csv"
    assert main(["measure", str(tmp_path / "frames"), "--fps", "10", "--out", str(out)]) == 0
    line = capsys.readouterr().out
    assert "12 frames, 11 ok" in line and "1 unreadable (frame 7)" in line
    a = read_angles_csv(out)
    assert a["ok"].tolist() == [1] * 7 + [0] + [1] * 4
    assert np.isnan(a["angle_deg"][7]) and a["frame"][7] == 7
    good = a["ok"] == 1
    # the other frames are measured as if the bad one were not there (JPEG: its 8x8 blocks bias the edge a little)
    tol = 0.05 if ext == ".png" else 0.3
    np.testing.assert_allclose(a["theta_deg"][good], (angles - angles[0])[good], atol=tol)


def test_strict_stops_at_the_first_unreadable_image(tmp_path, capsys):
    files = _edge_frames(tmp_path / "frames", 5.0 + np.arange(6))
    _truncate(files[3])
    out = tmp_path / "angles.csv"
    assert main(["measure", str(tmp_path / "frames"), "--fps", "10", "--out", str(out), "--strict"]) == 2
    err = capsys.readouterr().err
    assert "000003.png, frame 3: the image cannot be decoded" in err and "Fix:" in err
    assert not out.exists()


def test_when_no_frame_can_be_read_measure_stops(tmp_path, capsys):
    for f in _edge_frames(tmp_path / "frames", 5.0 + np.arange(4)):
        _truncate(f)
    out = tmp_path / "angles.csv"
    assert main(["measure", str(tmp_path / "frames"), "--fps", "10", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no frame can be read" in err and "000000.png" in err and "Fix:" in err
    assert not out.exists()


# ------------------------------------------------------------------ 2. the system refuses a file operation
@pytest.fixture
def small_tmpfs(tmp_path):
    """A real 64 KiB tmpfs mounted under ``tmp_path`` (skipped where this process may not mount one)."""
    where = tmp_path / "disk"
    where.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(where)], capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({done.stderr.strip() or 'mount failed'})")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def _fill(folder: Path) -> None:
    with pytest.raises(OSError) as exc:
        with open(folder / "filler", "wb") as fh:
            fh.write(b"x" * (1 << 20))
            fh.flush()
            os.fsync(fh.fileno())
    assert exc.value.errno == 28


def test_a_full_disk_is_the_users_error_named_with_its_own_exit_code(tmp_path, small_tmpfs, capsys):
    _edge_frames(tmp_path / "frames", 5.0 + np.arange(5))
    _fill(small_tmpfs)
    out = small_tmpfs / "angles.csv"
    assert main(["measure", str(tmp_path / "frames"), "--fps", "10", "--out", str(out)]) == 4
    err = capsys.readouterr().err
    assert f"{out}: no space is left on the device. Fix: free some space" in err
    assert "internal error" not in err and "bug" not in err
    assert sorted(p.name for p in small_tmpfs.iterdir()) == ["filler"]  # no partial file, no temporary file


def test_a_read_only_disk_is_named_with_the_fix(tmp_path, small_tmpfs, capsys):
    _edge_frames(tmp_path / "frames", 5.0 + np.arange(5))
    done = subprocess.run(["mount", "-o", "remount,ro", str(small_tmpfs)], capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot remount the tmpfs read-only ({done.stderr.strip()})")
    out = small_tmpfs / "run" / "angles.csv"
    assert main(["measure", str(tmp_path / "frames"), "--fps", "10", "--out", str(out)]) == 4
    err = capsys.readouterr().err
    assert f"{out}: the file system is read-only. Fix: write to a folder on a writable disk" in err


def test_a_folder_the_system_will_not_write_into_is_named_with_the_fix(tmp_path, capsys):
    """Root passes every permission bit, not an immutable folder (``chattr +i``: EPERM); skipped where the file system has no such flag."""
    _edge_frames(tmp_path / "frames", 5.0 + np.arange(5))
    locked = tmp_path / "locked"
    locked.mkdir()
    done = subprocess.run(["chattr", "+i", str(locked)], capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot make a folder immutable here ({done.stderr.strip() or 'chattr failed'})")
    try:
        out = locked / "angles.csv"
        assert main(["measure", str(tmp_path / "frames"), "--fps", "10", "--out", str(out)]) == 4
        err = capsys.readouterr().err
        assert f"{out}: the operation is not permitted. Fix: write to a folder you may write to, or change its permissions" in err
        assert not any(locked.iterdir())
    finally:
        subprocess.run(["chattr", "-i", str(locked)], check=False)


# ------------------------------------------------------------------ 5. Ctrl-C during a batch; two batches into one folder
def _wait_for(predicate, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.2)
    pytest.fail(f"gave up after {timeout_s:.0f} s waiting for {what}")


def _group_gone(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return True
    return False


def test_ctrl_c_stops_a_batch_on_a_real_local_cluster_cleanly_and_a_second_batch_is_locked_out(tmp_path, capsys):
    inputs = []
    for k in range(5):
        _edge_frames(tmp_path / f"in{k}", 5.0 + 0.3 * np.arange(60))
        inputs.append(str(tmp_path / f"in{k}"))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "jawgauge", "batch", "measure", *inputs, "--fps", "10", "--out", str(out), "--workers", "1", "--dashboard-address", ":0"]
    # its own process group, as a terminal's foreground job: Ctrl-C reaches the command, the cluster's nannies and workers alike
    child = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True, cwd=tmp_path)
    try:
        _wait_for(lambda: list(out.glob("*_angles.csv")) or child.poll() is not None, 240, "the first input's output")
        assert child.poll() is None, child.communicate()
        # a second batch into the same folder meanwhile: stopped by the lock, naming the first one's pid
        assert main(["batch", "measure", *inputs, "--fps", "10", "--out", str(out), "--workers", "1", "--dashboard-address", ":0"]) == 2
        err = capsys.readouterr().err
        assert f"another batch (pid {child.pid} on" in err and "choose another --out" in err
        os.killpg(child.pid, signal.SIGINT)
        stdout, stderr = child.communicate(timeout=240)
    finally:
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGKILL)
            child.communicate()
    assert child.returncode == 130, stderr
    assert "interrupted after " in stderr and " of 5; run the same command again to resume" in stderr
    # no tracebacks, no worker killed mid-task, no cancellation logged by the workers, no semaphore leaked
    # (Dask's "event loop was unresponsive" warnings of a loaded machine are left alone: they are not the fault's)
    for noise in ("leaked semaphore", "Traceback", "still alive after", "CancelledError", "KeyboardInterrupt"):
        assert noise not in stderr, stderr
    finished = int(stderr.split("interrupted after ")[1].split(" ")[0])
    rows = [line.split(",")[1] for line in (out / "batch.csv").read_text().splitlines()[1:]]
    assert 1 <= finished < 5 and rows.count("ok") == finished and rows.count("cancelled") == 5 - finished
    _wait_for(lambda: _group_gone(child.pid), 30, "the batch's worker processes to end")
    assert not (out / ".batch" / "lock").exists()
    # resumed: the finished ones are skipped, the others done
    assert main(["batch", "measure", *inputs, "--fps", "10", "--out", str(out), "--workers", "1", "--dashboard-address", ":0"]) == 0
    capsys.readouterr()
    rows = [line.split(",")[1] for line in (out / "batch.csv").read_text().splitlines()[1:]]
    # the finished are skipped (so may be the one that was running at Ctrl-C: its worker let it return), the others done
    assert rows.count("skipped") >= finished and rows.count("skipped") + rows.count("ok") == 5


def test_a_stale_lock_of_a_process_that_is_gone_is_taken_over(tmp_path):
    from jawgauge.pipeline.batch import batch_lock

    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()  # a real pid, of a process that has ended
    lock = tmp_path / ".batch" / "lock"
    lock.parent.mkdir()
    import socket

    lock.write_text(f"{gone.pid} {socket.gethostname()}\n")
    with batch_lock(tmp_path) as held:
        assert held.read_text().split()[0] == str(os.getpid())
    assert not lock.exists()


# ------------------------------------------------------------------ 4. a signal to `jawgauge view --web` ends the viewer too
def _port_free(port: int) -> bool:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _still_running(pids) -> list[int]:
    """The pids among ``pids`` that still run (a zombie has ended)."""
    import psutil

    running = []
    for pid in pids:
        try:
            if psutil.Process(pid).status() != psutil.STATUS_ZOMBIE:
                running.append(pid)
        except psutil.NoSuchProcess:
            pass
    return running


def _descendants(pid: int) -> list[int]:
    import psutil

    try:
        return [p.pid for p in psutil.Process(pid).children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


@pytest.fixture(scope="module")
def small_rrd(tmp_path_factory):
    pytest.importorskip("rerun")
    from jawgauge.rerun_log import RunLog, log_jaw_angle

    path = tmp_path_factory.mktemp("rrd") / "run.rrd"
    with RunLog(path, recording_name="faults test") as log:
        log_jaw_angle(log, np.arange(10) / 10.0, np.linspace(0, 5, 10), sigma_deg=np.full(10, 0.01), frame=np.arange(10))
    return path


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP])
def test_a_signal_to_view_web_ends_the_viewer_and_frees_both_ports(small_rrd, tmp_path, sig):
    import psutil
    from jawgauge.viewer import free_port, rerun_binary

    if not rerun_binary().exists():
        pytest.skip("the Rerun viewer binary is not installed")
    web, grpc = free_port(), free_port()
    cmd = [sys.executable, "-m", "jawgauge", "view", str(small_rrd), "--web", "--web-port", str(web), "--port", str(grpc)]
    child = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        _wait_for(lambda: (not _port_free(web) and not _port_free(grpc)) or child.poll() is not None, 120, "the viewer's two ports")
        assert child.poll() is None, child.communicate()
        viewers = _descendants(child.pid)
        assert viewers, "the viewer runs as a child of jawgauge view"
        child.send_signal(sig)
        _, stderr = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
            child.communicate()
    assert child.returncode == (130 if sig == signal.SIGINT else 128 + sig), stderr
    assert "Traceback" not in stderr
    # the viewer (and anything it started) is gone, and both ports are free for the next `jawgauge view`
    _wait_for(lambda: not _still_running(viewers), 30, "the viewer to end")
    _wait_for(lambda: _port_free(web) and _port_free(grpc), 30, "both ports to be free")


def test_sigterm_during_a_screenshot_ends_the_viewer_and_chromium(small_rrd, tmp_path):
    import psutil
    from jawgauge.viewer import ViewerError, find_chromium

    try:
        find_chromium()
    except ViewerError as exc:
        pytest.skip(str(exc))
    pytest.importorskip("websocket")
    out = tmp_path / "shot.png"
    cmd = [sys.executable, "-m", "jawgauge", "view", str(small_rrd), "--screenshot", str(out), "--wait-s", "120", "--size", "400x300"]
    child = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)

    def browser_started():
        if child.poll() is not None:
            return True
        names = []
        for p in _descendants(child.pid):
            try:
                names.append(psutil.Process(p).name())
            except psutil.NoSuchProcess:
                pass
        return any("chrom" in n for n in names)  # the viewer is up, Chromium started

    import tempfile

    shot_folders = lambda: set(Path(tempfile.gettempdir()).glob("jawgauge-shot-*"))  # noqa: E731
    before = shot_folders()
    try:
        _wait_for(browser_started, 120, "the viewer and Chromium")
        started = _descendants(child.pid)
        assert child.poll() is None and len(started) >= 2, child.communicate()
        child.send_signal(signal.SIGTERM)
        _, stderr = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
            child.communicate()
    assert child.returncode == 128 + signal.SIGTERM and "stopped by SIGTERM" in stderr, stderr
    _wait_for(lambda: not _still_running(started), 30,
              f"the viewer, Chromium and its helpers ({len(started)} processes) to end")
    assert not out.exists()
    # its working folder (Chromium's profile) went with it: no helper outside Chromium's group wrote it back
    assert shot_folders() <= before, shot_folders() - before


# ------------------------------------------------------------------ 3. other libraries' terminal output
@pytest.mark.parametrize("codec", ["mp4v", "FFV1"])
def test_a_truncated_video_gets_our_message_only(tmp_path, codec):
    """OpenCV's ``[ WARN:0@…] global cap.cpp`` and FFmpeg's ``moov atom not found`` / ``File ended prematurely``
    stay off the terminal: the command's own line names the file, the frame and the fix (a fresh process, as a user's)."""
    from jawgauge.frames import VIDEO_CODECS, write_video

    frames = [cv2.GaussianBlur(np.where(np.arange(160)[None, :] + 0 * np.arange(120)[:, None] < 60 + k, 40, 200).astype(np.uint8), (0, 0), 1.5)
              for k in range(30)]
    full = write_video(tmp_path / f"full{VIDEO_CODECS[codec]}", frames, 30.0, codec=codec)
    cut = tmp_path / f"cut{full.suffix}"
    data = full.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    done = subprocess.run([sys.executable, "-m", "jawgauge", "measure", str(cut), "--out", str(tmp_path / "a.csv")],
                          capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"jawgauge measure: error: {cut}") and "Fix:" in lines[0], done.stderr
    assert "WARN" not in done.stderr and "moov" not in done.stderr and "prematurely" not in done.stderr

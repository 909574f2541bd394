"""Clock sync (calibration.timesync, pipeline.sync, `jawgauge sync`): offset/drift on synthetic data with known values.

The synthetic cases here are self-contained (a play operator for backlash, a
multi-sine motor so the motion has velocity variety, a camera clock with the
docs/sync.md model, Gaussian timestamp jitter, dropped frames and vision noise),
so they test the algorithm without the plant or the renderer; one test goes
through the plant simulator and one end to end through rendered frames.

Tolerances: the issue's targets (offset ≤ 0.1 ms, drift ≤ 2 ppm on 30 s at
20 fps) and, for single fits, 4.5 reported σ (a fit whose σ is honest fails
that about once in 10⁵); the σ themselves are checked against the spread over
seeds and against the Cramér–Rao-style prediction σ_o ≈ σ_θ / (v_rms·√N).
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

from jawgauge.calibration.timesync import (
    SyncConfig,
    apply_sync,
    coarse_offset_xcorr,
    estimate_clock_sync,
    reversal_travel,
    synced_jaw,
)
from jawgauge.io import InputError, write_csv
from jawgauge.pipeline.sync import LAG_FIX_FLAGS, sync_recording
from jawgauge.recording import DriveStream, FramesStream, Recording, load_recording, write_recording

OFFSET_TARGET_S = 1e-4
DRIFT_TARGET_PPM = 2.0
Z_MAX = 4.5


# ------------------------------------------------------------------ synthetic data
def play_operator(m, width_deg):
    """Backlash: the output moves only when the input pushes it (width = total play)."""
    h = width_deg / 2
    out = np.empty_like(m)
    y = float(m[0])
    for k, v in enumerate(m.tolist()):
        if v - y > h:
            y = v - h
        elif y - v > h:
            y = v + h
        out[k] = y
    return out


def synthetic(seed=0, *, offset_s=0.0123, drift_ppm=35.0, backlash_deg=2.0, fps=20.0, duration_s=30.0,
              jitter_s=50e-6, drop=0.02, sigma_deg=0.01, gain=1.0, t_cam0_s=0.0, motion="multisine", tick_s=1e-3):
    rng = np.random.default_rng(seed)
    td = np.arange(0.0, duration_s + 2.0, tick_s)
    if motion == "multisine":
        m = 25 * np.sin(2 * np.pi * 0.35 * td) + 8 * np.sin(2 * np.pi * 0.9 * td + 1) + 3 * np.sin(2 * np.pi * 1.7 * td + 2)
    elif motion == "ramp":
        m = 2.0 * td
    elif motion == "still":
        m = np.full(td.size, 3.0)
    else:
        raise ValueError(motion)
    jaw = gain * play_operator(m, backlash_deg) + 4.0
    n = int(duration_s * fps)
    frame = np.arange(n)
    tc = t_cam0_s + frame / fps
    # camera run inside the drive log: t_drive = t_cam (1 + d) + o must land in [0.5, duration + 1.5]
    t_true = (tc + rng.normal(0.0, jitter_s, n)) * (1 + drift_ppm * 1e-6) + offset_s
    keep = rng.random(n) >= drop
    th = np.interp(t_true, td, jaw) + rng.normal(0.0, sigma_deg, n)
    return dict(tc=tc[keep], th=th[keep], sig=np.full(keep.sum(), sigma_deg), td=td, m=m, frame=frame[keep],
                t_true=t_true[keep], jaw_td=jaw)


def fit(c, **kw):
    return estimate_clock_sync(c["tc"], c["th"], None, c["td"], c["m"], sigma_deg=c["sig"], **kw)


def check_close(r, offset_s, drift_ppm):
    eo, ed = r.offset_s - offset_s, r.drift_ppm - drift_ppm
    assert abs(eo) <= OFFSET_TARGET_S, f"offset error {eo * 1e6:.1f} us"
    assert abs(ed) <= DRIFT_TARGET_PPM, f"drift error {ed:.2f} ppm"
    assert abs(eo) <= Z_MAX * r.clock_offset_sigma_s, f"offset error {eo * 1e6:.1f} us vs sigma {r.clock_offset_sigma_s * 1e6:.1f} us"
    assert abs(ed) <= Z_MAX * r.clock_drift_sigma_ppm, f"drift error {ed:.2f} vs sigma {r.clock_drift_sigma_ppm:.2f} ppm"


# ------------------------------------------------------------------ drive-side helper
def test_reversal_travel_turning_points():
    m = np.array([0, 1, 2, 3, 2.96, 2, 1, 1.5, 2.5])
    d, tr = reversal_travel(m, threshold_deg=0.1)
    # the 0.04 dip at index 4 alone stays below the threshold, but once the motor is 0.1 back the
    # reversal is dated to the extreme (index 3), retroactively; a turning point starts its stroke
    assert d.tolist() == [1, 1, 1, -1, -1, -1, 1, 1, 1]
    assert tr[2] == 2.0 and tr[3] == 0.0 and tr[5] == pytest.approx(1.0) and tr[8] == pytest.approx(1.5)


def test_coarse_xcorr_ignores_gaps():
    for backlash_deg in (0.0, 2.0):
        c = synthetic(1, drop=0.3, offset_s=1.234, backlash_deg=backlash_deg)
        o, ncc = coarse_offset_xcorr(c["tc"], c["th"], c["td"], c["m"], rate_hz=200.0)
        assert ncc > 0.9
        v_rms = np.sqrt(np.mean(np.gradient(c["m"], c["td"]) ** 2))
        # a grid step (5 ms) refined by the parabola; the dead band after reversals
        # lags the jaw by up to play / speed, which the plain correlation averages in
        assert abs(o - 1.234) < 2.5e-3 + backlash_deg / v_rms


# ------------------------------------------------------------------ angle method
def test_recovers_offset_and_drift_30s_20fps():
    r = fit(synthetic(0))
    check_close(r, 0.0123, 35.0)
    assert r.method == "angle" and r.conditioning == "good" and r.converged
    assert r.play_deg == pytest.approx(2.0, abs=0.02)
    assert r.jaw_motor_gain == pytest.approx(1.0, abs=1e-3)


@pytest.mark.parametrize("backlash_deg", [0.0, 5.0])
def test_backlash_width_does_not_pull_the_clock(backlash_deg):
    r = fit(synthetic(3, backlash_deg=backlash_deg))
    check_close(r, 0.0123, 35.0)
    # excluded: every frame whose motor travel since the turning point is below factor × play
    assert r.exclusion_travel_deg >= 1.5 * backlash_deg


def test_backlash_would_pull_a_fit_that_keeps_the_dead_band():
    """Without the exclusion (and without Tukey) the dead band biases the clock: the fix is doing work."""
    c = synthetic(4, backlash_deg=5.0)
    good = fit(c)
    naive = fit(c, config=SyncConfig(exclusion_factor=0.0, exclusion_margin_deg=0.0, tukey_c=1e9, model_jitter=False))
    assert abs(good.offset_s - 0.0123) < OFFSET_TARGET_S
    assert abs(naive.offset_s - 0.0123) > 3 * abs(good.offset_s - 0.0123) + 2 * good.clock_offset_sigma_s


def test_large_offset_negative_drift_and_mirrored_camera():
    # camera clock running ~1000 s ahead (epoch-like), slow camera, image mirrored (gain −0.9)
    o = -1000.0 * (1 - 80e-6) + 0.5
    c = synthetic(5, offset_s=o, drift_ppm=-80.0, gain=-0.9, t_cam0_s=1000.0)
    r = fit(c)
    # offset at camera time 0 is 1000 s from the data: judge it where it is measured
    t_ref = r.t_ref_cam_s
    true_ref = t_ref * (-80e-6) + o
    assert abs(r.offset_ref_s - true_ref) <= min(OFFSET_TARGET_S, Z_MAX * r.clock_offset_ref_sigma_s)
    assert abs(r.drift_ppm + 80.0) <= min(DRIFT_TARGET_PPM, Z_MAX * r.clock_drift_sigma_ppm)
    assert r.jaw_motor_gain == pytest.approx(-0.9, abs=2e-3)
    assert any("opposite signs" in n for n in r.notes)


@pytest.mark.parametrize("fps", [10.0, 60.0])
def test_frame_rates(fps):
    r = fit(synthetic(6, fps=fps))
    check_close(r, 0.0123, 35.0)


def test_heavy_drops_and_jitter():
    c = synthetic(7, drop=0.25, jitter_s=300e-6)
    r = fit(c)
    eo, ed = r.offset_s - 0.0123, r.drift_ppm - 35.0
    assert abs(eo) <= Z_MAX * r.clock_offset_sigma_s and abs(ed) <= Z_MAX * r.clock_drift_sigma_ppm
    # the noise model finds the timestamp jitter (300 us) to within a factor 1.5
    assert 200e-6 < r.jitter_s < 450e-6


def test_sigmas_match_the_spread_over_seeds():
    """Reported 1-σ against the empirical spread of 32 seeds (a χ² check)."""
    z_o, z_d, sig_o = [], [], []
    for seed in range(32):
        r = fit(synthetic(100 + seed, duration_s=20.0))
        z_o.append((r.offset_ref_s - (r.t_ref_cam_s * 35e-6 + 0.0123)) / r.clock_offset_ref_sigma_s)
        z_d.append((r.drift_ppm - 35.0) / r.clock_drift_sigma_ppm)
        sig_o.append(r.clock_offset_ref_sigma_s)
    # rms z of 32 honest draws lies in [0.69, 1.33] with 99 % probability (chi2, 32 dof)
    for z in (z_o, z_d):
        rms = float(np.sqrt(np.mean(np.square(z))))
        assert 0.69 < rms < 1.33, rms
    # the σ agrees with the Fisher information computed independently from the truth: time shift
    # (v), drift (v·t), gain (motor) and the two direction offsets, weighted by σ_θ² + (v·σ_jitter)²
    c = synthetic(100, duration_s=20.0)
    r = fit(c)
    v = np.interp(c["t_true"], c["td"], np.gradient(c["m"], c["td"]))[r.used]
    m = np.interp(c["t_true"], c["td"], c["m"])[r.used]
    t = c["tc"][r.used] - r.t_ref_cam_s
    X = np.stack([v, v * t, m, (v > 0).astype(float), (v < 0).astype(float)], axis=1)
    w = 1.0 / (0.01 ** 2 + (v * 50e-6) ** 2)
    predicted = math.sqrt(np.linalg.inv(X.T @ (X * w[:, None]))[0, 0])
    assert 0.75 < np.median(sig_o) / predicted < 1.33


def test_degenerate_motion_is_reported():
    """A constant-speed ramp: offset, drift, gain and zero trade off — the result says so."""
    r = fit(synthetic(8, motion="ramp", backlash_deg=0.0))
    assert r.conditioning in ("weak", "degenerate")
    assert any("conditioning" in n for n in r.notes)


def test_no_motion_raises():
    with pytest.raises(ValueError):
        fit(synthetic(9, motion="still"))


def test_synced_jaw_zero_and_times():
    c = synthetic(10, backlash_deg=2.0)
    r = fit(c)
    t_s, jaw, sg = synced_jaw(c["tc"], c["th"], None, c["sig"], r)
    assert np.allclose(t_s, apply_sync(c["tc"], r))
    assert np.max(np.abs(t_s - c["t_true"])) < 5 * 50e-6 + 1e-4  # the jitter plus the fit error
    # the zero centres the jaw on the motor: in normal motion jaw − motor = ∓ play/2
    m_at = np.interp(t_s, c["td"], c["m"])
    d, tr = reversal_travel(c["m"])
    dd = d[np.clip(np.searchsorted(c["td"], t_s), 0, c["td"].size - 1)]
    trv = np.interp(t_s, c["td"], tr)
    up, down = (dd == 1) & (trv > 4), (dd == -1) & (trv > 4)
    assert np.median((jaw - m_at)[up]) == pytest.approx(-1.0, abs=0.02)
    assert np.median((jaw - m_at)[down]) == pytest.approx(1.0, abs=0.02)


# ------------------------------------------------------------------ trigger method
def trigger_column(td, t_true_all, exposure_s):
    trig = np.zeros(td.size, np.int64)
    tick = td[1] - td[0]
    start = np.ceil((t_true_all - exposure_s / 2 - td[0]) / tick - 1e-9).astype(int)
    stop = np.ceil((t_true_all + exposure_s / 2 - td[0]) / tick - 1e-9).astype(int)
    for a, b in zip(start, stop):
        trig[max(a, 0):max(b, 0)] = 1
    return trig


@pytest.mark.parametrize("drift_ppm", [35.0, 250.0])
def test_trigger_edges(drift_ppm):
    rng = np.random.default_rng(11)
    td = np.arange(0.0, 32.0, 1e-3)
    n = 600
    tc_all = 0.5 + np.arange(n) / 20.0
    t_true = (tc_all + rng.normal(0, 50e-6, n)) * (1 + drift_ppm * 1e-6) + 0.0123
    exp = 0.004
    trig = trigger_column(td, t_true, exp)
    keep = rng.random(n) > 0.05  # dropped frames still fired the trigger
    frame = np.arange(n)[keep]
    m = 20 * np.sin(2 * np.pi * 0.4 * td)
    r = estimate_clock_sync(tc_all[keep], None, None, td, m, trigger=trig, frame=frame, exposure_s=exp)
    assert r.method == "trigger" and r.n_triggers == n
    eo, ed = r.offset_s - 0.0123, r.drift_ppm - drift_ppm
    # precise to the drive tick: offset within a tick; both within the reported σ
    assert abs(eo) < 1e-3
    assert abs(eo) <= Z_MAX * r.clock_offset_sigma_s and abs(ed) <= Z_MAX * r.drift_sigma_ppm
    # σ is at most the quantisation bound of a single edge for the offset at mid-recording
    assert r.offset_ref_sigma_s <= 1e-3 / math.sqrt(12) * 1.2


def test_trigger_period_ambiguity_resolved_by_angles():
    """Frames numbered from 1000 (not the first edge): only the angles can pick the right period."""
    c = synthetic(12, drop=0.0, jitter_s=0.0)
    n_all = c["frame"].size
    t_true_all = c["tc"] * (1 + 35e-6) + 0.0123
    trig = trigger_column(c["td"], t_true_all, 0.004)
    frame = c["frame"] + 1000
    r = estimate_clock_sync(c["tc"], c["th"], None, c["td"], c["m"], sigma_deg=c["sig"], trigger=trig, frame=frame, exposure_s=0.004)
    assert r.n_triggers == n_all
    assert abs(r.offset_s - 0.0123) < 1e-3
    assert any("chosen by angles" in n for n in r.notes)
    # the angles alone agree with the trigger clock (no transmission lag in this case)
    assert abs(r.angle_offset_ref_s - r.offset_ref_s) < 1e-3
    with pytest.raises(ValueError, match="ambiguous"):
        estimate_clock_sync(c["tc"], None, None, c["td"], c["m"], trigger=trig, frame=frame, exposure_s=0.004)


# ------------------------------------------------------------------ recording level / CLI
def _tiny_recording(tmp_path: Path, c, with_angles=True, trigger=None, exposure_s=None) -> Path:
    import cv2

    rec = Recording(
        meta={"notes": "test_timesync"},
        drive=DriveStream(t_s=c["td"], motor_angle_deg=c["m"], motor_current_A=np.zeros(c["td"].size),
                          command_deg=c["m"], trigger=trigger),
        frames=FramesStream(frame=c["frame"], t_s=c["tc"], image_dir=tmp_path / "unused",
                            exposure_s=None if exposure_s is None else np.full(c["tc"].size, exposure_s)),
    )

    def frame_writer(folder: Path):
        (folder / "frames").mkdir()
        img = np.zeros((4, 4), np.uint8)
        for n in c["frame"]:
            cv2.imwrite(str(folder / "frames" / f"{int(n):06d}.png"), img)

    path = write_recording(tmp_path / "rec", rec, frame_writer=frame_writer)
    if with_angles:
        ok = np.ones(c["tc"].size, np.int64)
        ok[5] = 0
        theta = c["th"].copy()
        theta[5] = np.nan
        write_csv(path / "angles.csv", {"frame": c["frame"], "time_s": c["tc"], "angle_deg": theta, "theta_deg": theta,
                                        "sigma_deg": np.where(ok == 1, c["sig"], np.nan), "ok": ok},
                  {"frame": "%d", "time_s": "%.9f", "ok": "%d"})
    return path


def _digest(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_sync_recording_writes_jaw_and_sync_json(tmp_path):
    c = synthetic(13, duration_s=12.0, drop=0.05)
    path = _tiny_recording(tmp_path, c)
    before = _digest(path)
    res, doc = sync_recording(path)
    after = _digest(path)
    assert {k: v for k, v in after.items() if k in before} == before  # existing files untouched
    assert set(after) - set(before) == {"jaw.csv", "sync.json"}
    rec = load_recording(path)  # jaw.csv is a valid drive-clock stream
    assert rec.jaw is not None and len(rec.jaw) == c["tc"].size - 1  # the ok=0 frame is left out
    sj = json.loads((path / "sync.json").read_text())
    assert list(sj) == list(doc.to_json()) and sj["jaw_rows"] == doc["jaw_rows"]  # the typed report is the file written
    for key in ("offset_s", "drift_ppm", "offset_sigma_s", "drift_sigma_ppm", "model", "jaw_zero_offset_deg"):
        assert key in sj
    assert sj["model"] == "t_drive = t_cam*(1 + drift_ppm*1e-6) + offset_s"
    assert abs(sj["offset_s"] - 0.0123) < Z_MAX * sj["clock_offset_sigma_s"]
    assert np.allclose(rec.jaw.jaw_angle_deg, np.delete(c["th"], 5) + sj["jaw_zero_offset_deg"], atol=1e-5)
    assert np.allclose(rec.jaw.sigma_deg, 0.01)
    # refuses to overwrite, then --force replaces and says so
    with pytest.raises(InputError, match="already exist"):
        sync_recording(path)
    res2, doc2 = sync_recording(path, force=True)
    assert any("replaced" in n for n in doc2["notes"])


def test_cli_sync(tmp_path, capsys):
    from jawgauge.cli import main

    c = synthetic(14, duration_s=10.0)
    path = _tiny_recording(tmp_path, c)
    assert main(["sync", str(path)]) == 0
    out = capsys.readouterr().out
    assert out.strip().splitlines()[-1].startswith("sync: ")
    assert main(["sync", str(path)]) == 2  # existing jaw.csv: refused, nothing changed
    assert "--force" in capsys.readouterr().err


def test_cli_sync_trigger_column(tmp_path):
    from jawgauge.cli import main

    c = synthetic(15, duration_s=10.0, jitter_s=0.0)
    t_true_all = np.arange(int(10.0 * 20)) / 20.0 * (1 + 35e-6) + 0.0123
    trig = trigger_column(c["td"], t_true_all, 0.004)
    path = _tiny_recording(tmp_path, c, trigger=trig, exposure_s=0.004)
    assert main(["sync", str(path), "--out", str(tmp_path / "out")]) == 0
    sj = json.loads((tmp_path / "out" / "sync.json").read_text())
    assert sj["method"] == "trigger"
    assert abs(sj["offset_s"] - 0.0123) < 1e-3
    assert "apparent_transmission_lag_s" in sj
    assert not (path / "jaw.csv").exists()
    # the trigger's σ is the edges' alone (a 1 ms drive tick here): assured exactly when 2σ ≤ 100 µs, and no flag is offered
    b = sj["offset_sigma_budget"]
    assert set(b["parts_s"]) == {"trigger_fit"} and b["sigma_s"] == pytest.approx(sj["offset_sigma_s"]) and b["fixes"] == []
    assert b["assures_target"] == (2 * sj["offset_sigma_s"] <= 100e-6)
    assert (sj["offset_sigma_warning"] is None) == b["assures_target"]
    assert sj["offset_sigma_warning"] is None or "--method trigger" not in sj["offset_sigma_warning"]


def test_sync_without_frames_is_an_input_error(tmp_path):
    c = synthetic(16, duration_s=3.0)
    rec = Recording(meta={}, drive=DriveStream(t_s=c["td"], motor_angle_deg=c["m"], motor_current_A=0 * c["m"], command_deg=c["m"]))
    path = write_recording(tmp_path / "r", rec)
    with pytest.raises(InputError, match="no camera frames"):
        sync_recording(path)



def test_bad_angles_csv_names_file_line_and_fix(tmp_path):
    c = synthetic(17, duration_s=3.0)
    path = _tiny_recording(tmp_path, c)
    text = (path / "angles.csv").read_text().splitlines()
    cases = (
        (3, lambda row: row[:-1] + "2", r"angles\.csv, line 4: ok is 2, not 0 or 1\. Fix: write ok as 0 or 1"),
        (2, lambda row: ",".join(row.split(",")[:2] + ["", "", ""] + ["1"]), r"angles\.csv, line 3: a frame marked ok has no theta_deg"),
        (4, lambda row: "99999" + row[row.index(","):], r"bad\.csv, line 5: frame 99999 is not in frames\.csv"),
    )
    for k, edit, match in cases:
        bad = tmp_path / "bad.csv"
        rows = list(text)
        rows[k] = edit(rows[k])
        if "99999" in rows[k]:  # keep the frame numbers increasing: cut the rows after it
            rows = rows[: k + 1]
        bad.write_text("\n".join(rows) + "\n")
        if "angles" in match:
            (path / "angles.csv").write_text(bad.read_text())
        with pytest.raises(InputError, match=match):
            sync_recording(path, angles=None if "angles" in match else bad)
        (path / "angles.csv").write_text("\n".join(text) + "\n")
    assert not (path / "jaw.csv").exists() and not (path / "sync.json").exists()


def test_cli_sync_rrd_with_out_holds_the_synced_jaw(tmp_path):
    from jawgauge.cli import main
    from jawgauge.rerun_log import DRIVE_MOTOR_ANGLE, JAW_ANGLE, read_rrd

    c = synthetic(18, duration_s=4.0)
    path = _tiny_recording(tmp_path, c)
    out, rrd = tmp_path / "out", tmp_path / "sync.rrd"
    assert main(["sync", str(path), "--out", str(out), "--rrd", str(rrd)]) == 0
    data = read_rrd(rrd)
    jaw = np.loadtxt(out / "jaw.csv", delimiter=",", skiprows=1)
    assert data[JAW_ANGLE].rows == len(jaw) == c["tc"].size - 1
    np.testing.assert_allclose(data[JAW_ANGLE].scalars, jaw[:, 1], atol=1e-6)
    assert data[DRIVE_MOTOR_ANGLE].rows == c["td"].size


# ------------------------------------------------------------------ with the other wings
def test_plant_clean_instrument_with_backlash():
    """The plant simulator's clean instrument + 2° backlash, camera clock from vision.render."""
    plant = pytest.importorskip("jawgauge.control.plant")
    profiles = pytest.importorskip("jawgauge.control.profiles")
    render = pytest.importorskip("jawgauge.vision.render")
    t, th = profiles.motion_profile("mixed", duration_s=31.0)
    p = plant.simulate_plant(t, th, plant.PlantConfig.clean(("backlash=2",)), rng=np.random.default_rng(0))
    clk = render.CameraClock(rate_hz=20.0, offset_s=0.0123, drift_ppm=35.0, jitter_s=50e-6, drop_probability=0.01)
    n, tc, tdr = render.camera_timestamps(31.0, clk, np.random.default_rng(1))
    theta = np.interp(tdr, p.t_s, p.jaw_angle_deg) + np.random.default_rng(2).normal(0, 0.01, tc.size)
    r = estimate_clock_sync(tc, theta, None, p.t_s, p.motor_angle_deg, sigma_deg=np.full(tc.size, 0.01))
    # the clean cable still lets the jaw trail the motor by ~16 us (J/b and viscous load over stiffness),
    # which no angle alignment can tell from a clock offset; the target holds with it included
    check_close(r, 0.0123, 35.0)


def test_end_to_end_rendered_frames(tmp_path):
    """Plant → rendered PNG frames (vision.render) → `sync_recording` (runs vision.measure itself) → true clock."""
    import cv2

    plant = pytest.importorskip("jawgauge.control.plant")
    profiles = pytest.importorskip("jawgauge.control.profiles")
    render = pytest.importorskip("jawgauge.vision.render")
    camera = pytest.importorskip("jawgauge.vision.camera")
    pytest.importorskip("jawgauge.vision.measure")
    T = 8.0
    t, th = profiles.motion_profile("mixed", duration_s=T)
    p = plant.simulate_plant(t, th, plant.PlantConfig.clean(("backlash=2",)), rng=np.random.default_rng(0))
    clk = render.CameraClock(rate_hz=20.0, offset_s=0.0123, drift_ppm=35.0, jitter_s=50e-6, drop_probability=0.02, exposure_s=0.005)
    n, tc, tdr = render.camera_timestamps(T, clk, np.random.default_rng(1))
    cfg = render.RenderConfig(camera=camera.CameraModel.ideal((320, 240)), exposure_s=0.005)
    frames = render.render_frames(tdr, (p.t_s, p.jaw_angle_deg), cfg, np.random.default_rng(2))
    rec = Recording(
        meta={"notes": "test_timesync end to end"},
        drive=DriveStream(t_s=p.t_s, motor_angle_deg=p.motor_angle_deg, motor_current_A=p.motor_current_A, command_deg=p.command_deg),
        frames=FramesStream(frame=n, t_s=tc, image_dir=tmp_path / "unused"),
    )

    def frame_writer(folder):
        (folder / "frames").mkdir()
        for k, img in zip(n, frames):
            cv2.imwrite(str(folder / "frames" / f"{int(k):06d}.png"), img)

    path = write_recording(tmp_path / "rec", rec, frame_writer=frame_writer)
    res, doc = sync_recording(path)
    assert doc["angle_source"].startswith("measured now")
    assert not (path / "angles.csv").exists()  # sync adds jaw.csv and sync.json only
    # 8 s instead of 30 s: the offset target scales as T^-1/2, the drift target as T^-3/2; the
    # clean cable's ~20 us transmission lag is inside the offset error (angles cannot see it)
    assert abs(res.offset_s - 0.0123) < max(OFFSET_TARGET_S * math.sqrt(30 / T), Z_MAX * res.clock_offset_sigma_s)
    assert abs(res.drift_ppm - 35.0) < max(DRIFT_TARGET_PPM * (30 / T) ** 1.5, Z_MAX * res.clock_drift_sigma_ppm)
    assert res.jaw_motor_gain == pytest.approx(1.0, abs=0.01)


def test_simulated_recording_with_trigger_seed_instrument(tmp_path):
    """`jawgauge simulate --trigger` (seed instrument: elastic cable) → `jawgauge sync`.

    The angles alone see the clock late by the cable's lag (~0.6 ms, above the target);
    the trigger edges give the clock itself, and sync.json reports the lag.
    """
    sim = pytest.importorskip("jawgauge.pipeline.simulate")
    pytest.importorskip("jawgauge.vision.measure")
    from jawgauge.cli import main

    spec = sim.SimulationSpec(profile="mixed", duration_s=8.0, seed=4, image_size=(320, 240), trigger=True, drop_probability=0.05)
    sim.simulate_recording(tmp_path / "rec", spec)
    assert main(["sync", str(tmp_path / "rec")]) == 0
    sj = json.loads((tmp_path / "rec" / "sync.json").read_text())
    meta = json.loads((tmp_path / "rec" / "meta.json").read_text())["camera"]
    assert sj["method"] == "trigger"
    true_ref = sj["t_ref_cam_s"] * meta["true_drift_ppm"] * 1e-6 + meta["true_offset_s"]
    err = sj["offset_ref_s"] - true_ref
    # within the drive tick's quantisation and within the reported σ
    assert abs(err) < 1e-3 / math.sqrt(12) and abs(err) <= Z_MAX * sj["offset_ref_sigma_s"]
    assert abs(sj["drift_ppm"] - meta["true_drift_ppm"]) <= max(Z_MAX * sj["drift_sigma_ppm"], DRIFT_TARGET_PPM)
    # the jaw trails the motor through the elastic cable: a positive lag, well above the trigger's σ
    assert sj["apparent_transmission_lag_s"] > 3 * sj["offset_ref_sigma_s"]


# ------------------------------------------------------------------ the transmission lag (issue 23)
LAG_S = 0.016  # 0.8 of the 50 fps frame period: a soft cable


def lagged(seed, lag_s=LAG_S, **kw):
    """synthetic() whose jaw runs lag_s behind the motor on a 0.0123 s clock: the data see the clock early by the lag."""
    c = synthetic(seed, offset_s=0.0123 - lag_s, fps=50.0, duration_s=12.0, **kw)
    c["t_clock"] = c["t_true"] + lag_s  # where the frames really are on the drive clock
    return c


def test_an_unknown_lag_is_bounded_by_the_instrument_class_and_said():
    from jawgauge.calibration.transmission import instrument_class_lag

    r = fit(lagged(30))
    bound = instrument_class_lag()
    # the offset holds clock − lag: the fit's own σ cannot cover it, the class bound does (|err| <= sqrt(3) σ by construction)
    err = r.offset_s - 0.0123
    assert abs(err + LAG_S) <= Z_MAX * r.clock_offset_sigma_s
    assert abs(err) > 10 * r.clock_offset_sigma_s
    assert r.transmission_lag_sigma_s == pytest.approx(bound.sigma_s)
    assert r.offset_ref_sigma_s == pytest.approx(math.hypot(r.clock_offset_ref_sigma_s, bound.sigma_s))
    # at camera time 0 the lag's possible change during the run adds t_ref × its drift σ
    assert r.offset_sigma_s == pytest.approx(math.hypot(r.clock_offset_sigma_s, bound.sigma_s, r.t_ref_cam_s * r.lag_drift_sigma_ppm * 1e-6))
    assert r.drift_sigma_ppm == pytest.approx(math.hypot(r.clock_drift_sigma_ppm, r.lag_drift_sigma_ppm))
    assert abs(err) <= math.sqrt(3) * r.offset_sigma_s
    assert r.lag_limited and "--lag-s" in r.lag_warning(LAG_FIX_FLAGS) and "trigger" in r.lag_warning(LAG_FIX_FLAGS)
    # from Python the same facts name the parameters, no flag
    assert "--" not in r.lag_warning() and "pass lag_s with the lag" in r.lag_warning() and "method='trigger'" in r.lag_warning()
    assert r.to_json()["lag_warning"] == r.lag_warning() and r.to_json(LAG_FIX_FLAGS)["lag_warning"] == r.lag_warning(LAG_FIX_FLAGS)
    d = r.to_json()
    assert d["lag_limited"] and d["transmission_lag_source"] == "instrument class" and d["transmission_lag_bound_s"][1] == pytest.approx(bound.bound_s[1])


def test_a_given_lag_is_added_back_with_its_sigma():
    sigma_lag = 30e-6
    rng = np.random.default_rng(31)
    errs = []
    for seed in range(8):
        # the lab's measurement of the lag, itself off by its 1-σ
        given = LAG_S + rng.normal(0.0, sigma_lag)
        r = fit(lagged(40 + seed), config=SyncConfig(transmission_lag_s=given, transmission_lag_sigma_s=sigma_lag))
        assert not r.lag_limited and r.lag_warning() == "" and r.transmission_lag_source == "given"
        assert r.offset_ref_sigma_s == pytest.approx(math.hypot(r.clock_offset_ref_sigma_s, sigma_lag))
        errs.append((r.offset_ref_s - (0.0123 + r.t_ref_cam_s * 35e-6)) / r.offset_ref_sigma_s)
    # z of 8 honest draws: rms in [0.35, 1.75] with 99 % probability (chi2, 8 dof)
    rms = float(np.sqrt(np.mean(np.square(errs))))
    assert 0.35 < rms < 1.75, rms


def test_a_given_lag_keeps_the_source_it_is_given_in_sync_json():
    cfg = SyncConfig(transmission_lag_s=LAG_S, transmission_lag_sigma_s=1e-4, transmission_lag_source="drive streams: spindle_torque_Nm")
    r = fit(lagged(60), config=cfg)
    doc = r.to_json()
    assert doc["transmission_lag_source"] == "drive streams: spindle_torque_Nm" and not doc["lag_limited"]
    assert r.transmission_lag_sigma_s == 1e-4 and abs(r.offset_ref_s - (0.0123 + r.t_ref_cam_s * 35e-6)) < 5 * r.offset_ref_sigma_s


def test_trigger_match_is_not_fooled_by_a_lag_below_a_frame_period():
    c = lagged(32, drop=0.0)
    trig = trigger_column(c["td"], c["t_clock"], 0.002)
    r = estimate_clock_sync(c["tc"], c["th"], None, c["td"], c["m"], sigma_deg=c["sig"], trigger=trig, frame=c["frame"], exposure_s=0.002)
    assert r.method == "trigger" and not r.lag_limited
    # the clock within the drive tick (1 ms); the old nearest-to-the-angles rule took the edge one period (20 ms) early
    assert abs(r.offset_s - 0.0123) < 1e-3
    assert r.to_json()["apparent_transmission_lag_s"] == pytest.approx(LAG_S, abs=1e-3)


def test_sync_command_says_when_it_cannot_be_trusted(tmp_path, capsys):
    from jawgauge.cli import main

    c = lagged(33, drop=0.02)
    path = _tiny_recording(tmp_path, c)
    assert main(["sync", str(path)]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert "NOT TRUSTED" in line and "--lag-s" in line and "trigger" in line
    sj = json.loads((path / "sync.json").read_text())
    assert sj["lag_limited"] and sj["offset_sigma_s"] > sj["clock_offset_sigma_s"]
    assert "pass --lag-s S with the lag" in sj["lag_warning"] and "--method trigger" in sj["lag_warning"]  # the CLI's words in its file
    assert abs(sj["offset_s"] - 0.0123) <= 2 * sj["offset_sigma_s"]
    assert main(["sync", str(path), "--force", "--lag-s", str(LAG_S), "--lag-sigma-s", "5e-5"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert "NOT TRUSTED" not in line
    sj = json.loads((path / "sync.json").read_text())
    assert not sj["lag_limited"] and sj["transmission_lag_s"] == pytest.approx(LAG_S)
    assert abs(sj["offset_s"] - 0.0123) <= Z_MAX * sj["offset_sigma_s"]


def test_trigger_match_without_the_first_frames_edge_takes_the_shift_nearest_the_angles():
    # the drive log's trigger starts 30 frames late: "first edge = first frame" is 0.6 s off, outside any
    # plausible lag, so the shift nearest the angles' offset is taken (right for a lag below half a period)
    c = lagged(34, lag_s=0.004, drop=0.0)
    trig = trigger_column(c["td"], c["t_clock"], 0.002)
    first_late = np.flatnonzero(np.diff(trig.astype(int)) == 1)[30]
    trig[:first_late] = 0
    r = estimate_clock_sync(c["tc"], c["th"], None, c["td"], c["m"], sigma_deg=c["sig"], trigger=trig, frame=c["frame"], exposure_s=0.002)
    assert abs(r.offset_s - 0.0123) < 1e-3
    assert any("chosen by angles among" in n for n in r.notes)


def test_a_lag_that_changes_during_the_run_is_covered_by_the_drift_sigma():
    # the jaw's lag grows from 0 to 15 ms over the 12 s run (a loop that changes with load): the angles see a
    # drift of about -15 ms / 12 s = -1250 ppm, which lag_change_s (20 ms) covers; lag_change_s = 0 trusts the fit
    c = synthetic(35, fps=50.0, duration_s=12.0)
    lag = 0.015 * (c["tc"] - c["tc"][0]) / np.ptp(c["tc"])
    th = np.interp(c["t_true"] - lag, c["td"], c["jaw_td"]) + np.random.default_rng(35).normal(0, 0.01, c["tc"].size)
    r = estimate_clock_sync(c["tc"], th, None, c["td"], c["m"], sigma_deg=c["sig"])
    ed = r.drift_ppm - 35.0
    assert abs(ed) > 20 * r.clock_drift_sigma_ppm
    assert abs(ed) <= math.sqrt(3) * r.drift_sigma_ppm
    naive = estimate_clock_sync(c["tc"], th, None, c["td"], c["m"], sigma_deg=c["sig"], config=SyncConfig(lag_change_s=0.0))
    assert naive.drift_sigma_ppm == pytest.approx(naive.clock_drift_sigma_ppm) and abs(naive.drift_ppm - 35.0) > 20 * naive.drift_sigma_ppm


def test_the_lag_change_allowance_is_the_class_default_and_off_with_a_given_lag():
    assert SyncConfig().lag_drift_sigma_ppm(10.0) == pytest.approx(0.020 / (math.sqrt(3) * 10.0) * 1e6)
    assert SyncConfig(transmission_lag_s=0.001).lag_drift_sigma_ppm(10.0) == 0.0
    assert SyncConfig(transmission_lag_s=0.001, lag_change_s=0.002).lag_drift_sigma_ppm(10.0) > 0


def test_sync_with_a_given_lag_says_when_its_sigma_cannot_assure_the_target(tmp_path, capsys):
    """The --lag-s route: a lag known to 1 ms cannot assure 100 µs and the line says the lag's σ is why; 10 µs can."""
    from jawgauge.calibration.timesync import OFFSET_SIGMA_PARTS
    from jawgauge.cli import main

    path = _tiny_recording(tmp_path, lagged(33, drop=0.02))
    assert main(["sync", str(path), "--lag-s", str(LAG_S), "--lag-sigma-s", "1e-3"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    sj = json.loads((path / "sync.json").read_text())
    b = sj["offset_sigma_budget"]
    assert math.sqrt(sum(v * v for v in b["parts_s"].values())) == pytest.approx(sj["offset_sigma_s"], rel=1e-9)
    assert b["dominant"] == "given_lag" and not b["assures_target"] and b["fixes"] == ["method", "lag_sigma"]
    assert "a smaller --lag-sigma-s" in line
    assert "NOT TRUSTED" not in line and "NOT ASSURED" in line and OFFSET_SIGMA_PARTS["given_lag"][0] in line
    assert "--method trigger" in line and "calibration.lag" not in line
    assert main(["sync", str(path), "--force", "--lag-s", str(LAG_S), "--lag-sigma-s", "1e-5"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    sj = json.loads((path / "sync.json").read_text())
    # assured exactly when 2σ ≤ 100 µs; then the line carries no warning
    assert sj["offset_sigma_budget"]["assures_target"] == (2 * sj["offset_sigma_s"] <= 100e-6)
    assert ("NOT ASSURED" in line) == (not sj["offset_sigma_budget"]["assures_target"])

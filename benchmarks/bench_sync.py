"""Clock sync figures: offset and drift recovered on synthetic recordings with known values.

Issue 4 item 3 targets (30 s of 20 fps video): offset error ≤ 0.1 ms, drift error ≤ 2 ppm.

Data: the plant simulator (control.plant, clean instrument + backlash of the
given width, or the seed instrument) on a motion profile; the camera clock and
frame times from vision.render.camera_timestamps (offset, drift, 50 µs jitter,
1 % dropped frames, 5 ms exposure); θa = the true jaw averaged over each
exposure + Gaussian vision noise (σ = 0.01° unless stated). Rendering and
vision measurement are not in the loop here (see tests/test_timesync.py for
the end-to-end test); the vision σ is a parameter of the sweep instead.

Methods side by side, same data:
  ours       estimate_clock_sync (angle method)
  no-excl    ours without the post-reversal exclusion and without Tukey (ablation)
  xcorr      baseline: plain cross-correlation at whole drive-tick resolution
             (1 ms) over all frames; drift from the two halves' offsets
  trigger    estimate_clock_sync with a hardware trigger column (trigger rows only)

Columns: |err| is the mean absolute error over seeds (max in brackets), σ̂ the
mean reported 1-σ, sd the empirical standard deviation of the error over
seeds, pass = share of runs within both targets. Offsets are judged at
mid-recording (offset_ref_s), where they are measured; the error of the
contract's offset at camera time 0 is reported too (col "o(0)").

The seed instrument's elastic cable makes the jaw trail the motor by
≈ 0.6 ms; no alignment of angles can tell that from a clock offset. Its rows
show the raw error and, in "lag-corr", the error after subtracting the lag
measured on the drive clock itself (the same fit on the true jaw at 1 kHz).

Usage::

    python benchmarks/bench_sync.py [--quick] [--seeds N]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from jawgauge.calibration.timesync import SyncConfig, coarse_offset_xcorr, estimate_clock_sync
from jawgauge.control.plant import PlantConfig, simulate_plant
from jawgauge.control.profiles import motion_profile
from jawgauge.progress import progress
from jawgauge.vision.render import CameraClock, camera_timestamps

OFFSET_TARGET_S = 1e-4
DRIFT_TARGET_PPM = 2.0
NAIVE = SyncConfig(exclusion_factor=0.0, exclusion_margin_deg=0.0, tukey_c=1e9, model_jitter=False)


def exposure_mean(t_s, y, t_mid, exposure_s):
    """Mean of y over [t_mid ± exposure/2] (trapezoid integral on the drive grid)."""
    if exposure_s <= 0:
        return np.interp(t_mid, t_s, y)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t_s))])
    a = np.interp(t_mid - exposure_s / 2, t_s, cum)
    b = np.interp(t_mid + exposure_s / 2, t_s, cum)
    return (b - a) / exposure_s


def xcorr_whole_tick(tc, th, td, m, tick_s):
    """Baseline: argmax of the Pearson correlation over whole drive ticks (zero drift)."""
    o0, _ = coarse_offset_xcorr(tc, th, td, m, rate_hz=200.0)
    lags = np.round(o0 / tick_s) * tick_s + tick_s * np.arange(-40, 41)
    best, best_c = o0, -np.inf
    for o in lags:
        tau = tc + o
        sel = (tau >= td[0]) & (tau <= td[-1])
        c = abs(np.corrcoef(th[sel], np.interp(tau[sel], td, m))[0, 1])
        if c > best_c:
            best, best_c = o, c
    return best


def xcorr_baseline(tc, th, td, m, tick_s):
    """Offset at mid-recording and drift (ppm) from whole-tick xcorr of the two halves."""
    half = tc.size // 2
    o1 = xcorr_whole_tick(tc[:half], th[:half], td, m, tick_s)
    o2 = xcorr_whole_tick(tc[half:], th[half:], td, m, tick_s)
    t1, t2 = tc[:half].mean(), tc[half:].mean()
    drift = (o2 - o1) / (t2 - t1) * 1e6
    o_all = xcorr_whole_tick(tc, th, td, m, tick_s)
    return o_all, drift, float(tc.mean())


def trigger_column(td, t_mid, exposure_s):
    tick = td[1] - td[0]
    trig = np.zeros(td.size, np.int64)
    start = np.ceil((t_mid - exposure_s / 2 - td[0]) / tick - 1e-9).astype(int)
    stop = np.ceil((t_mid + exposure_s / 2 - td[0]) / tick - 1e-9).astype(int)
    for a, b in zip(start, stop):
        trig[max(a, 0):max(b, 0)] = 1
    return trig


def run_case(plant, clock: CameraClock, seed: int, sigma_deg: float, duration_s: float, with_trigger: bool, lag_s: float):
    rng = np.random.default_rng(10_000 + seed)
    n, tc, tdr = camera_timestamps(duration_s, clock, rng)
    theta = exposure_mean(plant.t_s, plant.jaw_angle_deg, tdr, clock.exposure_s) + rng.normal(0, sigma_deg, tc.size)
    sig = np.full(tc.size, sigma_deg)
    td, m = plant.t_s, plant.motor_angle_deg
    out = {}
    for name, cfg in (("ours", SyncConfig()), ("no-excl", NAIVE)):
        r = estimate_clock_sync(tc, theta, None, td, m, sigma_deg=sig, config=cfg)
        true_ref = r.t_ref_cam_s * clock.drift_ppm * 1e-6 + clock.offset_s
        out[name] = dict(eo=r.offset_ref_s - true_ref, eo0=r.offset_s - clock.offset_s, ed=r.drift_ppm - clock.drift_ppm,
                         so=r.offset_ref_sigma_s, sd=r.drift_sigma_ppm, eo_lag=r.offset_ref_s - true_ref - (-lag_s))
    o, d, tref = xcorr_baseline(tc, theta, td, m, float(np.median(np.diff(td))))
    true_ref = tref * clock.drift_ppm * 1e-6 + clock.offset_s
    out["xcorr"] = dict(eo=o - true_ref, eo0=o - tref * d * 1e-6 - clock.offset_s, ed=d - clock.drift_ppm, so=np.nan, sd=np.nan,
                        eo_lag=o - true_ref + lag_s)
    if with_trigger:
        trig = trigger_column(td, tdr_all(clock, duration_s, seed), clock.exposure_s)
        r = estimate_clock_sync(tc, theta, None, td, m, sigma_deg=sig, trigger=trig, frame=n, exposure_s=clock.exposure_s)
        true_ref = r.t_ref_cam_s * clock.drift_ppm * 1e-6 + clock.offset_s
        out["trigger"] = dict(eo=r.offset_ref_s - true_ref, eo0=r.offset_s - clock.offset_s, ed=r.drift_ppm - clock.drift_ppm,
                              so=r.offset_ref_sigma_s, sd=r.drift_sigma_ppm, eo_lag=r.offset_ref_s - true_ref)
    return out


def tdr_all(clock: CameraClock, duration_s: float, seed: int):
    """True exposure midpoints of every frame, dropped ones included (they still fired the trigger)."""
    full = CameraClock(rate_hz=clock.rate_hz, offset_s=clock.offset_s, drift_ppm=clock.drift_ppm, jitter_s=clock.jitter_s,
                       drop_probability=0.0, exposure_s=clock.exposure_s)
    # the same seed draws the same jitter for every candidate frame (camera_timestamps draws for all)
    _, _, t = camera_timestamps(duration_s, full, np.random.default_rng(10_000 + seed))
    return t


def apparent_lag(plant):
    """Lag of the jaw behind the motor on the drive clock itself (same fit, identity clock, 100 Hz)."""
    t, j = plant.t_s[::10], plant.jaw_angle_deg[::10]
    r = estimate_clock_sync(t, j, None, plant.t_s, plant.motor_angle_deg)
    return -r.offset_ref_s


def summarise(rows, key, lag=False):
    eo = np.array([r[key]["eo_lag" if lag else "eo"] for r in rows])
    eo0 = np.array([r[key]["eo0"] for r in rows])
    ed = np.array([r[key]["ed"] for r in rows])
    so = np.array([r[key]["so"] for r in rows])
    sd = np.array([r[key]["sd"] for r in rows])
    ok = (np.abs(eo) <= OFFSET_TARGET_S) & (np.abs(ed) <= DRIFT_TARGET_PPM)
    return dict(eo=np.mean(np.abs(eo)) * 1e6, eo_max=np.max(np.abs(eo)) * 1e6, eo_sd=np.std(eo) * 1e6, so=np.nanmean(so) * 1e6,
                eo0=np.mean(np.abs(eo0)) * 1e6, ed=np.mean(np.abs(ed)), ed_max=np.max(np.abs(ed)), ed_sd=np.std(ed),
                sd=np.nanmean(sd), passed=float(np.mean(ok)))


def fmt(s):
    so = "   -  " if not math.isfinite(s["so"]) else f"{s['so']:6.1f}"
    sd = "  -  " if not math.isfinite(s["sd"]) else f"{s['sd']:5.2f}"
    return (f"{s['eo']:7.1f} [{s['eo_max']:7.1f}] {s['eo_sd']:6.1f} {so} {s['eo0']:8.1f} | "
            f"{s['ed']:6.2f} [{s['ed_max']:6.2f}] {s['ed_sd']:5.2f} {sd} | {s['passed'] * 100:4.0f}%")


def end_to_end(n_seeds: int, duration_s: float, tmp_root):
    """Plant → rendered frames → vision.measure → sync, against the true clock (clean + 2° backlash)."""
    import cv2

    from jawgauge.pipeline.sync import sync_recording
    from jawgauge.recording import DriveStream, FramesStream, Recording, write_recording
    from jawgauge.vision.camera import CameraModel
    from jawgauge.vision.render import RenderConfig, render_frames

    rows = []
    for seed in range(n_seeds):
        t, th = motion_profile("mixed", duration_s=duration_s)
        p = simulate_plant(t, th, PlantConfig.clean(("backlash=2",)), rng=np.random.default_rng(seed))
        lag = apparent_lag(p)
        clk = CameraClock(rate_hz=20.0, offset_s=0.0123, drift_ppm=35.0, jitter_s=50e-6, drop_probability=0.01, exposure_s=0.005)
        n, tc, tdr = camera_timestamps(duration_s, clk, np.random.default_rng(100 + seed))
        cfg = RenderConfig(camera=CameraModel.ideal((640, 480)), exposure_s=0.005)
        frames = render_frames(tdr, (p.t_s, p.jaw_angle_deg), cfg, np.random.default_rng(200 + seed))
        rec = Recording(meta={"notes": "bench_sync end to end"},
                        drive=DriveStream(t_s=p.t_s, motor_angle_deg=p.motor_angle_deg, motor_current_A=p.motor_current_A,
                                          command_deg=p.command_deg),
                        frames=FramesStream(frame=n, t_s=tc, image_dir=tmp_root / "unused"))

        def frame_writer(folder, n=n, frames=frames):
            (folder / "frames").mkdir()
            for k, img in zip(n, frames):
                cv2.imwrite(str(folder / "frames" / f"{int(k):06d}.png"), img)

        path = write_recording(tmp_root / f"e2e{seed}", rec, frame_writer=frame_writer)
        r, _ = sync_recording(path)
        true_ref = r.t_ref_cam_s * 35e-6 + 0.0123
        rows.append(dict(eo=r.offset_ref_s - true_ref, eo_lag=r.offset_ref_s - true_ref + lag, ed=r.drift_ppm - 35.0,
                         so=r.offset_ref_sigma_s, sd=r.drift_sigma_ppm, rms=r.residual_rms_deg))
    return rows


def mrd_real(n_seeds: int):
    """Real bench data (MRD da Vinci tool): the jaw encoder sampled as a 20 fps camera on a known clock.

    The jaw encoder and spindle share one clock, so the imposed camera clock is
    the truth up to the real transmission's own lag, measured by the same fit on
    the 1 kHz data itself (identity clock), which also shows an apparent drift
    (the real loop changes during the run). Reports the error against the
    imposed clock plus those apparent values: what 20 fps sampling, jitter,
    drops and the real loop cost on top of the model error.
    """
    from pathlib import Path

    folder = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "mrd-davinci-tool4-left"
    if not folder.is_dir():
        return None
    out = []
    for name in ("00.TXT", "22.TXT", "41.TXT"):
        d = np.loadtxt(folder / name, comments="%", delimiter=",")
        td = d[:, 0] - d[0, 0]
        spindle = d[:, 1] * 360.0 / 8192
        jaw = d[:, 4] * 360.0 / 4000
        ref = estimate_clock_sync(td[::10], jaw[::10], None, td, spindle)
        lag = -ref.offset_ref_s
        dur = float(td[-1])
        errs = []
        for seed in range(n_seeds):
            clk = CameraClock(rate_hz=20.0, offset_s=0.0123, drift_ppm=35.0, jitter_s=50e-6, drop_probability=0.01, exposure_s=0.0)
            n, tc, tdr = camera_timestamps(dur, clk, np.random.default_rng(300 + seed))
            theta = np.interp(tdr, td, jaw)
            r = estimate_clock_sync(tc, theta, None, td, spindle)
            true_ref = r.t_ref_cam_s * 35e-6 + 0.0123
            errs.append((r.offset_ref_s - true_ref + lag, r.drift_ppm - 35.0 - ref.drift_ppm, r.offset_ref_sigma_s, r.drift_sigma_ppm,
                         r.jaw_motor_gain, r.play_deg, r.n_used, r.n_frames, r.condition_number))
        out.append((name, lag, ref.jaw_motor_gain, ref.play_deg, np.array(errs), ref.drift_ppm, ref.drift_sigma_ppm))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 seeds and a reduced sweep")
    ap.add_argument("--seeds", type=int, default=None, help="seeds per configuration (default 8, quick 3)")
    ap.add_argument("--profile", default="mixed", help="motion profile (default mixed)")
    ap.add_argument("--no-render", action="store_true", help="skip the end-to-end rows through rendered frames")
    args = ap.parse_args(argv)
    n_seeds = args.seeds or (3 if args.quick else 8)
    duration = 30.0
    base = dict(rate_hz=20.0, offset_s=0.0123, drift_ppm=35.0, jitter_s=50e-6, drop_probability=0.01, exposure_s=0.005)
    sweeps = [("default", {}, 0.01)]
    offs = (-2.5, 0.75) if args.quick else (-2.5, -0.3, 0.75, 4.0)
    drifts = (-100.0, 250.0) if args.quick else (-100.0, 0.0, 100.0, 250.0)
    fpss = (10.0, 60.0) if args.quick else (10.0, 30.0, 60.0)
    sweeps += [(f"offset {o:+g} s", {"offset_s": o}, 0.01) for o in offs]
    sweeps += [(f"drift {d:+g} ppm", {"drift_ppm": d}, 0.01) for d in drifts]
    sweeps += [(f"{f:g} fps", {"rate_hz": f, "exposure_s": min(0.005, 0.5 / f)}, 0.01) for f in fpss]
    sweeps += [("jitter 300 us", {"jitter_s": 300e-6}, 0.01), ("drops 20 %", {"drop_probability": 0.2}, 0.01)]
    sweeps += [("vision σ 0.005°", {}, 0.005), ("vision σ 0.02°", {}, 0.02)]
    backlashes = (0.0, 2.0, 5.8) if args.quick else (0.0, 1.0, 2.0, 5.8, 10.0)
    plants = [(f"clean+backlash {w:g}°", PlantConfig.clean((f"backlash={w}",) if w else ())) for w in backlashes]
    plants.append(("seed instrument", PlantConfig.seed_instrument()))

    t_start = time.perf_counter()
    print(f"bench_sync: profile {args.profile}, {duration:g} s, {n_seeds} seeds per row; targets offset <= 0.1 ms, drift <= 2 ppm")
    print("offset columns in us: |err| [max] sd σ̂ o(0)-|err| ; drift columns in ppm: |err| [max] sd σ̂ ; pass = both targets")
    header = f"{'plant':22s} {'camera':16s} {'method':8s} {'|eo| [max]':>17s} {'sd':>6s} {'σ̂':>6s} {'o(0)':>8s} | {'|ed| [max]':>15s} {'sd':>5s} {'σ̂':>5s} | pass"
    print(header)
    print("-" * len(header))
    results = []
    for pname, pcfg in plants:
        sims = []
        for seed in range(n_seeds):
            t, th = motion_profile(args.profile, duration_s=duration + 1.0)
            sims.append(simulate_plant(t, th, pcfg, rng=np.random.default_rng(seed)))
        lags = [apparent_lag(p) for p in sims]
        lag_note = f" (jaw trails motor by {np.mean(lags) * 1e6:.0f} us)" if abs(np.mean(lags)) > 5e-6 else ""
        rows_to_run = sweeps if pname.startswith("clean+backlash 2") or pname == "seed instrument" else sweeps[:1]
        for cname, change, sigma in progress(rows_to_run, desc=pname):
            clock = CameraClock(**{**base, **change})
            with_trig = cname == "default"
            rows = [run_case(p, clock, seed, sigma, duration + 1.0, with_trig, lag) for seed, (p, lag) in enumerate(zip(sims, lags))]
            methods = ["ours", "no-excl", "xcorr"] + (["trigger"] if with_trig else [])
            for meth in methods:
                s = summarise(rows, meth)
                results.append((pname, cname, meth, s))
                print(f"{pname:22s} {cname:16s} {meth:8s} {fmt(s)}")
            if lag_note and cname == "default":
                s = summarise(rows, "ours", lag=True)
                print(f"{pname:22s} {cname:16s} {'lag-corr':8s} {fmt(s)}{lag_note}")
    if not args.no_render:
        import tempfile
        from pathlib import Path

        n_e2e = 1 if args.quick else 3
        with tempfile.TemporaryDirectory() as tmp:
            rows = end_to_end(n_e2e, duration + 1.0, Path(tmp))
        eo = np.array([r["eo"] for r in rows]) * 1e6
        eol = np.array([r["eo_lag"] for r in rows]) * 1e6
        ed = np.array([r["ed"] for r in rows])
        print(f"end to end (640x480 rendered PNG frames, vision.measure, clean+backlash 2°, {n_e2e} seeds, 30 s @ 20 fps): "
              f"offset err {np.round(eo, 1).tolist()} us (lag-corrected {np.round(eol, 1).tolist()}), σ̂ "
              f"{np.round([r['so'] * 1e6 for r in rows], 1).tolist()} us; drift err {np.round(ed, 2).tolist()} ppm, σ̂ "
              f"{np.round([r['sd'] for r in rows], 2).tolist()}; vision residual rms {np.round([r['rms'] for r in rows], 4).tolist()} deg")
    mrd = mrd_real(3 if args.quick else n_seeds)
    if mrd is None:
        print("real MRD bench data: ../shared/data/mrd-davinci-tool4-left absent, skipped")
    else:
        for name, lag, g, play, e, rd, rsd in mrd:
            print(f"real MRD {name}: same-clock fit: apparent lag {lag * 1e6:.0f} us, apparent drift {rd:.1f} ± {rsd:.1f} ppm "
                  f"(model error of rigid+play on this transmission), gain {g:.3f}, loop {play:.2f}°; "
                  f"jaw encoder as 20 fps camera, errors vs imposed clock + those apparent values, "
                  f"{len(e)} clocks: |offset err| mean {np.mean(np.abs(e[:, 0])) * 1e6:.1f} us (max {np.max(np.abs(e[:, 0])) * 1e6:.1f}, "
                  f"σ̂ {np.mean(e[:, 2]) * 1e6:.1f}), |drift err| mean {np.mean(np.abs(e[:, 1])):.2f} ppm (max {np.max(np.abs(e[:, 1])):.2f}, "
                  f"σ̂ {np.mean(e[:, 3]):.2f}), frames used {int(np.mean(e[:, 6]))}/{int(np.mean(e[:, 7]))}, "
                  f"condition number {np.mean(e[:, 8]):.3g}")
    ours = [s for p, c, m, s in results if m == "ours" and not p.startswith("seed")]
    print(f"bench_sync: {len(results)} rows; clean+backlash rows, ours: mean |offset err| {np.mean([s['eo'] for s in ours]):.1f} us, "
          f"mean |drift err| {np.mean([s['ed'] for s in ours]):.2f} ppm, pass {np.mean([s['passed'] for s in ours]) * 100:.0f}%; "
          f"{time.perf_counter() - t_start:.0f} s")


if __name__ == "__main__":
    main()

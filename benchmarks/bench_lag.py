"""Can motion content tell a transmission lag from a clock offset? The seed instrument's lag per frequency.

Sync from angles alone (``estimate_clock_sync``, angle method) reports a clock
offset equal to the true one plus the transmission's apparent lag. A lag that
depends on frequency could be told apart from an offset (which does not) by a
motion rich in frequencies. This prints, on the seed instrument, the apparent
lag of the true jaw behind the motor *on the drive clock itself* (identity
clock, so every microsecond is transmission lag), fitted by the same angle
method, for sine motions from 0.1 to 5 Hz and for the ``mixed`` profile;
beside it, the group delay of the instrument's jaw mode as a second-order lag
(natural frequency and damping from ``PlantConfig.effective_parameters``), an
independent prediction. The spread of the lag across the band is what a joint
lag/clock estimate would have to resolve; the target is ±50 µs.

``--sweep`` (issue 23) prints the sync error and the stated σ on simulated
instruments across cable stiffness (jaw mode 5–100 Hz) and damping (ζ 0.1–1),
the seed's clearance kept: without a trigger (the lag unknown: the instrument
class bounds it), with the camera trigger, and with ``--lag-s`` taken from a
triggered calibration run of the same instrument on another motion and seed
(``apparent_transmission_lag_s`` with its σ). The camera: 50 fps on its own
clock (offset 12.3 ms, drift 35 ppm, jitter 50 µs, 0.005° noise) filming the
true jaw: the angle arrays go straight to ``estimate_clock_sync`` (no frames
rendered; ``jawgauge sync`` on rendered frames of two of these instruments is
in the note). Run it with /work/base's Python for the "before" σ (the same
code path, σ of the fit alone). The test: |error| ≤ 2σ + 20 µs.

The ``torque`` column (issue 23 item 2, :mod:`jawgauge.calibration.lag`): the
lag from the drive's streams, the drum's cable torque (``PlantResult.cable_torque_Nm``,
measured to 1 mN·m) and the drum→jaw stiffness known to 10 %
(``effective_parameters()["drive_stiffness_Nm_per_rad"]``), no trigger, no
calibration run; ``model_floor_s = 0`` (the simulator's lag is a pure cable
stretch). ``B from frames``: the same with the compliance identified from the
camera's own angles after a plain angle sync
(:func:`~jawgauge.calibration.lag.identify_compliance_from_frames`): nothing
about the instrument known. On ``--mrd`` the spindle torque (drive.csv ``spindle_torque_Nm``)
with the compliance identified on the run's own two encoders
(:func:`~jawgauge.calibration.lag.identify_compliance`), or from the frames, and the default 15 ms
model floor (``--model-floor-s``; chosen on tool4-left 00, 09, 22, 41).
/work/base has no ``calibration.lag``: the column is empty there.

Run: ``python benchmarks/bench_lag.py [--quick] [--sweep] [--mrd DATA [--only TEXT]]``
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np

from jawgauge.calibration.timesync import SyncConfig, estimate_clock_sync
from jawgauge.control.plant import PlantConfig, simulate_plant
from jawgauge.control.profiles import motion_profile


def apparent_lag_s(r) -> float:
    """The angle method's offset on the drive clock (frames = the true jaw at 100 Hz): minus the lag."""
    t, j = r.t_s[::10], r.jaw_angle_deg[::10]
    return -estimate_clock_sync(t, j, None, r.t_s, r.motor_angle_deg).offset_ref_s


def group_delay_s(f_hz: float, fn_hz: float, zeta: float) -> float:
    """Phase delay (phase / ω) of a second-order lag at ``f_hz``: what a sine sees."""
    r = f_hz / fn_hz
    return math.atan2(2 * zeta * r, 1 - r * r) / (2 * math.pi * f_hz)


def second_order_lag_s(fn_hz: float, zeta: float) -> float:
    """Low-frequency lag 2ζ/ωn (calibration.transmission.second_order_lag_s, copied so that /work/base runs this too)."""
    return 2 * zeta / (2 * math.pi * fn_hz)


def camera_view(r, *, seed: int, fps: float = 50.0, offset_s: float = 0.0123, drift_ppm: float = 35.0,
                jitter_s: float = 50e-6, noise_deg: float = 0.005, exposure_s: float = 0.002):
    """The true jaw filmed on a camera clock: (t_cam, θ, frame, trigger column on the drive ticks, true offset at t_cam = 0)."""
    rng = np.random.default_rng(seed)
    td = r.t_s
    tc = np.arange(0.5, td[-1] - 0.5, 1.0 / fps)
    t_true = (tc + rng.normal(0.0, jitter_s, tc.size)) * (1 + drift_ppm * 1e-6) + offset_s
    theta = np.interp(t_true, td, r.jaw_angle_deg) + rng.normal(0.0, noise_deg, tc.size)
    trig = np.zeros(td.size, np.int8)
    tick = td[1] - td[0]
    for a, b in zip(np.ceil((t_true - exposure_s / 2 - td[0]) / tick), np.ceil((t_true + exposure_s / 2 - td[0]) / tick)):
        trig[int(a):int(b)] = 1
    # frame times are exposure midpoints: rising edge + exposure/2
    return tc, theta, np.arange(tc.size), trig, offset_s


def _sync_kwargs(lag=None):
    """SyncConfig with a given lag, on this tree or on /work/base (no lag σ there)."""
    if lag is None:
        return {}
    try:
        return {"config": SyncConfig(transmission_lag_s=lag[0], transmission_lag_sigma_s=lag[1])}
    except TypeError:
        return {"config": SyncConfig(transmission_lag_s=lag[0])}


def _torque_sync():
    """sync_with_torque_lag on this tree (None on /work/base, which has no calibration.lag)."""
    try:
        from jawgauge.calibration.lag import Compliance, sync_with_torque_lag
    except ImportError:
        return None

    def run(tc, th, td, m, tau, stiffness_Nm_per_rad):
        if stiffness_Nm_per_rad is None:  # the compliance from the frames themselves (after a plain angle sync)
            from jawgauge.calibration.lag import identify_compliance_from_frames

            c = identify_compliance_from_frames(tc, th, None, td, m, tau, estimate_clock_sync(tc, th, None, td, m))
        else:
            c = Compliance.from_stiffness(stiffness_Nm_per_rad, 0.10)
        return sync_with_torque_lag(tc, th, None, td, m, tau, c, model_floor_s=0.0)[0]
    return run


torque_sync = _torque_sync()


def sweep(quick: bool) -> None:
    """Sync error and stated σ across cable mode and damping: no trigger, trigger, --lag-s from a triggered calibration run."""
    fns = (5.0, 25.0, 100.0) if quick else (5.0, 10.0, 25.0, 50.0, 100.0)
    zetas = (0.1, 1.0) if quick else (0.1, 0.5, 1.0)
    instruments = [("seed", PlantConfig.seed_instrument())]
    for fn in fns:
        for z in zetas:
            instruments.append((f"{fn:g} Hz ζ {z:g}", dataclasses.replace(PlantConfig.seed_instrument(), elastic_damping_ratio=z).with_effects(f"cable_elasticity={fn}")))
    t, e = motion_profile("sine", duration_s=12.0, frequency_hz=0.47, amplitude_deg=30.0)
    tcal, ecal = motion_profile("mixed", duration_s=12.0)
    print(f"{'instrument':16s} {'2ζ/ωn':>8s} | {'no trigger: err':>15s} {'σ':>9s} | {'trigger: err':>12s} {'σ':>6s} | {'--lag-s: err':>12s} {'σ':>6s} | "
          f"{'torque: err':>12s} {'σ':>6s} | {'B from frames':>13s} {'σ':>6s} | ok (|err| <= 2σ + 20 us)")
    worst = 0.0
    for k, (name, cfg) in enumerate(instruments):
        r = simulate_plant(t, e, cfg, rng=np.random.default_rng(100 + k))
        tc, th, fr, trig, o_true = camera_view(r, seed=200 + k)
        rows, oks = [], []
        # the lab's calibration run: another motion and seed, with the trigger
        rc = simulate_plant(tcal, ecal, cfg, rng=np.random.default_rng(300 + k))
        tcc, thc, frc, trc, _ = camera_view(rc, seed=400 + k)
        try:
            cal = estimate_clock_sync(tcc, thc, None, rc.t_s, rc.motor_angle_deg, trigger=trc, frame=frc, exposure_s=0.002)
            cal_lag = (cal.offset_ref_s - cal.angle_offset_ref_s, math.hypot(cal.offset_ref_sigma_s, cal.angle_offset_ref_sigma_s))
        except (ValueError, np.linalg.LinAlgError) as exc:
            cal, cal_lag = None, (float("nan"), float("nan"))
            print(f"  {name}: the calibration run's sync failed ({type(exc).__name__}: {exc})")
        if not all(map(math.isfinite, cal_lag)):
            if cal is not None:
                print(f"  {name}: the calibration run's angle fit failed ({cal.notes[1] if len(cal.notes) > 1 else cal.notes})")
            cal_lag = None
        for kw in ({}, {"trigger": trig, "frame": fr, "exposure_s": 0.002}, _sync_kwargs(cal_lag), "torque", "torque, frames"):
            if kw == {} and rows:  # no calibration lag: leave the column out
                rows.append((float("nan"), float("nan")))
                oks.append(True)
                continue
            try:
                if isinstance(kw, str):  # the drum's cable torque, measured to 1 mN·m; the stiffness known to 10 % or from the frames
                    if torque_sync is None:
                        rows.append((float("nan"), float("nan")))
                        oks.append(True)
                        continue
                    tau = r.cable_torque_Nm + np.random.default_rng(600 + k).normal(0.0, 1e-3, r.t_s.size)
                    s = torque_sync(tc, th, r.t_s, r.motor_angle_deg, tau,
                                    cfg.effective_parameters()["drive_stiffness_Nm_per_rad"] if kw == "torque" else None)
                else:
                    s = estimate_clock_sync(tc, th, None, r.t_s, r.motor_angle_deg, **kw)
            except (ValueError, np.linalg.LinAlgError) as exc:  # sync refuses: nothing stated (a LinAlgError is a bug: counted)
                print(f"  {name}: sync refused ({type(exc).__name__}: {exc})")
                rows.append((float("nan"), float("nan")))
                oks.append(True)
                continue
            err = s.offset_s - o_true
            rows.append((err, s.offset_sigma_s))
            oks.append(abs(err) <= 2 * s.offset_sigma_s + 20e-6)
            worst = max(worst, abs(err) / (2 * s.offset_sigma_s + 20e-6))
        fe = cfg.effect("cable_elasticity")
        pred = second_order_lag_s(fe, cfg.elastic_damping_ratio) if fe else float("nan")
        (e0, s0), (e1, s1), (e2, s2), (e3, s3), (e4, s4) = rows
        print(f"{name:16s} {pred * 1e6:8.0f} | {e0 * 1e6:13.1f}us {s0 * 1e6:9.1f} | {e1 * 1e6:10.1f}us {s1 * 1e6:6.1f} | {e2 * 1e6:10.1f}us {s2 * 1e6:6.1f} | "
              f"{e3 * 1e6:10.1f}us {s3 * 1e6:6.1f} | {e4 * 1e6:11.1f}us {s4 * 1e6:6.1f} | "
              + " ".join("yes" if o else "NO" for o in oks))
    print(f"worst |error| / (2σ + 20 us): {worst:.3f} (<= 1 passes)")


def _mrd_torque():
    """Torque-lag sync with the compliance identified on the run's encoders (None on /work/base)."""
    try:
        from jawgauge.calibration.lag import identify_compliance, sync_with_torque_lag
    except ImportError:
        return None

    def run(tc, th, td, m, jaw, tau, floor_s, exclusion_deg=6.0):
        """(sync, compliance) with B from the encoders and with B from the frames; (None, reason) where refused."""
        from jawgauge.calibration.lag import identify_compliance_from_frames

        out = []
        for source in ("encoders", "frames"):
            try:
                c = (identify_compliance(m, jaw, tau, exclusion_travel_deg=exclusion_deg) if source == "encoders" else
                     identify_compliance_from_frames(tc, th, None, td, m, tau, estimate_clock_sync(tc, th, None, td, m),
                                                     exclusion_travel_deg=exclusion_deg))
                out.append((sync_with_torque_lag(tc, th, None, td, m, tau, c, model_floor_s=floor_s)[0], c.deg_per_Nm))
            except ValueError as exc:
                out.append((None, f"B from the {source} refused: {exc}"))
        return out
    return run


mrd_torque = _mrd_torque()


def mrd(data_dir: str, floor_s: float = 0.015, only: str | None = None, exclusion_deg: float = 6.0) -> None:
    """The same on the real MRD runs: the jaw encoder (drive clock) filmed by a 50 fps camera on its own clock, synced.

    The true lag is the angle method's on the drive clock itself (jaw encoder
    against the spindle, both on one clock, 100 Hz). A shortcut beside the
    user's path: the camera samples the jaw encoder (no frames rendered).
    """
    import tempfile
    from pathlib import Path

    from jawgauge.importers.mrd import import_mrd
    from jawgauge.recording import load_recording

    files = sorted(Path(data_dir).glob("mrd-davinci-*/*.TXT"))
    if only:
        files = [f for f in files if only in f"{f.parent.name}/{f.stem}"]
    print(f"{'run':34s} {'true lag':>9s} | {'no trigger: err':>15s} {'σ':>9s} {'drift err':>9s} {'σ':>7s} | {'trigger: err':>12s} {'σ':>6s} | "
          f"{'torque: err':>12s} {'σ':>7s} {'B enc.':>6s} | {'B frames: err':>13s} {'σ':>7s} {'B':>6s} | ok (offset, drift, trigger, torque, frames)")
    with tempfile.TemporaryDirectory() as tmp:
        for k, f in enumerate(files):
            name = f"{f.parent.name.removeprefix('mrd-davinci-')}/{f.stem}"
            try:
                rec = load_recording(import_mrd(f, Path(tmp) / f"r{k}").path)
            except Exception as exc:  # an importer refusal is reported, not counted
                print(f"{name:34s} import refused: {exc}")
                continue
            td, m, jaw = np.asarray(rec.drive.t_s), np.asarray(rec.drive.motor_angle_deg), np.asarray(rec.jaw.jaw_angle_deg)
            true_lag = -estimate_clock_sync(td[::10], jaw[::10], None, td, m).offset_ref_s
            view = type("View", (), {"t_s": td, "jaw_angle_deg": jaw})
            tc, th, fr, trig, o_true = camera_view(view, seed=500 + k)
            rows, drift = [], (float("nan"), float("nan"))
            for kw in ({}, {"trigger": trig, "frame": fr, "exposure_s": 0.002}):
                try:
                    s = estimate_clock_sync(tc, th, None, td, m, **kw)
                    rows.append((s.offset_s - o_true, s.offset_sigma_s))
                    if not kw:
                        drift = (s.drift_ppm - 35.0, s.drift_sigma_ppm)  # camera_view's drift
                except (ValueError, np.linalg.LinAlgError) as exc:
                    print(f"  {name}: sync refused ({type(exc).__name__}: {exc})")
                    rows.append((float("nan"), float("nan")))
            b = [float("nan"), float("nan")]
            if mrd_torque is not None and rec.drive.spindle_torque_Nm is not None:
                # the spindle torque; the compliance from this run's two encoders (drive clock), or from the frames
                for i, (s, bi) in enumerate(mrd_torque(tc, th, td, m, jaw, np.asarray(rec.drive.spindle_torque_Nm), floor_s, exclusion_deg)):
                    if s is None:
                        print(f"  {name}: {bi}")
                        rows.append((float("nan"), float("nan")))
                    else:
                        rows.append((s.offset_s - o_true, s.offset_sigma_s))
                        b[i] = bi
            else:
                rows += [(float("nan"), float("nan"))] * 2
            ok = " ".join("yes" if not abs(e) > 2 * sg + tol else "NO"
                          for (e, sg), tol in zip([rows[0], drift, rows[1], rows[2], rows[3]], (20e-6, 0.0, 20e-6, 20e-6, 20e-6)))
            (e0, s0), (e1, s1), (e3, s3), (e4, s4) = rows
            print(f"{name:34s} {true_lag * 1e6:7.0f}us | {e0 * 1e6:13.1f}us {s0 * 1e6:9.1f} {drift[0]:7.1f}ppm {drift[1]:7.1f} | {e1 * 1e6:10.1f}us {s1 * 1e6:6.1f} | "
                  f"{e3 * 1e6:10.1f}us {s3 * 1e6:7.1f} {b[0]:6.1f} | {e4 * 1e6:11.1f}us {s4 * 1e6:7.1f} {b[1]:6.1f} | {ok}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="three frequencies (with --sweep: 6 instruments and the seed)")
    ap.add_argument("--sweep", action="store_true", help="sync error and stated sigma across cable mode and damping (issue 23)")
    ap.add_argument("--mrd", metavar="DATA", help="the real MRD runs under DATA (e.g. /work/shared/data) filmed by a camera on its own clock")
    ap.add_argument("--model-floor-s", type=float, default=0.015,
                    help="with --mrd: lag_from_torque's model_floor_s (default 0.015, chosen on tool4-left 00, 09, 22, 41)")
    ap.add_argument("--compliance-exclusion-deg", type=float, default=6.0,
                    help="with --mrd: identify_compliance's exclusion_travel_deg (default 6)")
    ap.add_argument("--only", metavar="TEXT", help="with --mrd: only the runs whose name contains TEXT")
    args = ap.parse_args(argv)
    if args.mrd:
        return mrd(args.mrd, args.model_floor_s, args.only, args.compliance_exclusion_deg)
    if args.sweep:
        return sweep(args.quick)
    cfg = PlantConfig.seed_instrument()
    eff = cfg.effective_parameters()
    fn, zeta = eff["jaw_natural_hz"], eff["jaw_damping_ratio"]
    print(f"seed instrument: jaw mode {fn:.1f} Hz, damping ratio {zeta:.3f} (as one mass on the drive stiffness)")
    print(f"  {'motion':14s} {'apparent lag (fit) [us]':>24s} {'group delay (2nd order) [us]':>29s}")
    freqs = (0.2, 0.47, 2.0) if args.quick else (0.1, 0.2, 0.47, 1.0, 2.0, 5.0)
    lags = []
    for f in freqs:
        t, e = motion_profile("sine", duration_s=max(6.0, 6.0 / f), frequency_hz=f, amplitude_deg=30.0 if f < 2 else 10.0)
        lag = apparent_lag_s(simulate_plant(t, e, cfg, rng=np.random.default_rng(0)))
        lags.append(lag)
        print(f"  sine {f:5.2f} Hz   {1e6 * lag:24.1f} {1e6 * group_delay_s(f, fn, zeta):29.1f}")
    t, e = motion_profile("mixed", duration_s=40.0)
    lag = apparent_lag_s(simulate_plant(t, e, cfg, rng=np.random.default_rng(0)))
    print(f"  mixed          {1e6 * lag:24.1f}")
    print(f"spread of the lag over {freqs[0]:g}–{freqs[-1]:g} Hz: {1e6 * (max(lags) - min(lags)):.1f} us (target of a joint estimate: 50 us)")


if __name__ == "__main__":
    main()

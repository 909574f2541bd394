"""Master–slave loop figures (seed 001 §2.4.1, §2.4.3, §3.3): kinematics, consistency, tremor, zones, markers.

A. The hybrid arm's 3-D kinematics (control.kinematics3d) against the independent products-of-exponentials
   implementation (validation.arm3d): the tip's largest distance over random poses (joints uniform in
   +-40 deg), from joints and from motor angles (each through its own wire model); the DLS inverse's
   round trip (forward, inverse from home, forward); the inverse's verdicts on a grid of targets.
B-D. The simulated reach-and-grasp (control.teleop.reach_and_grasp: reach, grasp, lift, re-index with the
   clutch open, carry beyond the spherical zone, release, return; 9.6 s at 100 Hz; tremor 0.3 mm RMS per
   master axis, 8-12 Hz, the tremor bench's hand model) through the loop; the true slave tip against the
   scaled master path (the reference): RMS and max distance (mm), share of the 8-12 Hz power removed,
   delay added (ms), the slave's largest depth outside the zone against the stated static depth
   k_h d / (k_h + K) (d: the intent's depth beyond the zone, mapped to the slave), the hand's own (tremor-free)
   depth, and the dynamic bound k_h d int|h| + m v0 max h of a hand arriving at speed v0
   (control.safety.dynamic_depth_bound_m, control.teleop.zone_depths). Mean over seeds, the
   spread (max - min) in brackets. The zone's damping C is by default critical for the hand (27.6 N s/m).
   B: against the motion scale (WFLC); C: against the tremor filter (scale 1, the command's default); D: against
   the zone's stiffness K and damping C (WFLC, scale 1). B-D are the seed's scheme: the zone's force on the master alone.
F. The zone's depth limit (control.safety.hold_within): the slave held at the task's static depth, stated before the
   run (control.teleop.task_static_depth_m: k_h d / (k_h + K) of the plan's intent, without tremor), beside the force
   alone, per scale; the slave's depth against the stated depth and against the run's own static depth.
E. Through the user's path: `jawgauge teleop --simulate SEED --out DIR` (the slave's 12 mm marker rendered at
   50 fps from 0.2 m, tracked by the track-markers step in the slave's base frame); teleop.json's figures
   for the tracked path beside the true slave path (the shortcut), and the tracker's own error; the command holds the
   slave at the task's static depth by default (--zone-depth-mm static).

There is no "before": the loop and the 3-D kinematics are new (main at 19b0744 has neither).

Usage::

    python benchmarks/bench_teleop.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from jawgauge.control.kinematics3d import HOME_JOINTS_DEG, HybridArm, motor_commands_deg, round_trip_error_mm, solve_position, tip_from_motors_mm, tip_position_mm
from jawgauge.control.safety import contact_damping_ratio, critical_damping_n_s_per_m
from jawgauge.control.teleop import TeleopConfig, default_zone, loop_figures, reach_and_grasp, simulate_operator, task_static_depth_m, zone_depths
from jawgauge.validation import arm3d

ARM = HybridArm()


def print_kinematics(quick):
    n = 200 if quick else 1000
    q = np.random.default_rng(0).uniform(-40, 40, (n, 6))
    ours = tip_position_mm(q, ARM)
    theirs = np.array([arm3d.tip_mm(r) for r in q])
    d_fk = np.linalg.norm(ours - theirs, axis=1).max()
    m = motor_commands_deg(q[: n // 4], ARM)
    d_m = max(np.linalg.norm(tip_from_motors_mm(r, ARM) - np.array(arm3d.tip_from_motors_mm(r))) for r in m)
    rt = round_trip_error_mm(np.random.default_rng(1).uniform(-25, 25, (50 if quick else 200, 6)), ARM)
    print("A. 3-D kinematics")
    print(f"   forward vs products of exponentials, {n} poses: max {d_fk * 1e-3:.2e} m   (target 1e-9 m: {'met' if d_fk * 1e-3 < 1e-9 else 'NOT met'})")
    print(f"   motor angles -> tip, both wire models, {len(m)} poses: max {d_m * 1e-3:.2e} m")
    ok = np.isfinite(rt)
    print(f"   round trip (forward, DLS inverse from home, forward), {len(rt)} poses in +-25 deg: reached {ok.sum()}/{len(rt)}, "
          f"max {np.nanmax(rt) * 1e-3:.2e} m, median {np.nanmedian(rt) * 1e-3:.2e} m")
    home = tip_position_mm(HOME_JOINTS_DEG, ARM)
    verdicts = {}
    for dx in (-25, 0, 25):
        for dy in (-25, 0, 25):
            for dz in (-25, 0, 25):
                r = solve_position(home + np.array([dx, dy, dz]), HOME_JOINTS_DEG, ARM, max_iter=300)
                verdicts[r.status] = verdicts.get(r.status, 0) + 1
    far = solve_position([400.0, 0, 0], HOME_JOINTS_DEG, ARM).status
    print(f"   inverse on the 27 targets home +- 25 mm: {verdicts}; a point 400 mm out: {far}")


def _session(cfg, seed, tremor_rms_m=3e-4):
    plan = reach_and_grasp(cfg)
    s = simulate_operator(plan, cfg, np.random.default_rng(seed), tremor_rms_m=tremor_rms_m)
    r = s.run
    f = loop_figures(r.t_s, r.reference_mm, r.slave_mm, rate_hz=cfg.rate_hz, zones=cfg.zones)
    z = zone_depths(s, cfg)[0]
    return [f.rms_mm, f.max_mm, 100 * f.tremor_power_removed, f.delay_ms, z["slave_depth_mm"], z["static_depth_mm"], z["hand_depth_mm"],
            z["dynamic_depth_mm"], z["approach_speed_mm_per_s"], int(r.held.sum())]


def _cfg(**kw):
    cfg = TeleopConfig(**kw)
    return TeleopConfig(**kw, zones=(default_zone(cfg),))


HEAD = (f"{'':34s} {'RMS mm':>14s} {'max mm':>14s} {'8-12Hz removed':>16s} {'delay ms':>12s} {'slave depth':>14s} {'static':>7s} "
        f"{'hand':>6s} {'dynamic':>8s} {'v0 mm/s':>8s}  verdicts (all seeds)")


def _row(name, rows):
    a = np.array(rows)
    mean, spread = a.mean(axis=0), a.max(axis=0) - a.min(axis=0)
    cell = lambda k, w, p: f"{mean[k]:{w - 8}.{p}f} ({spread[k]:.{p}f})"
    static = "slave<=static" if np.all(a[:, 4] <= a[:, 5] + 1e-9) else "SLAVE>STATIC"
    dyn = "slave<=dynamic" if np.all(a[:, 4] <= a[:, 7] + 1e-9) else "SLAVE>DYNAMIC"
    hand = "hand<=dynamic" if np.all(a[:, 6] <= a[:, 7] + 1e-9) else "HAND>DYNAMIC"
    print(f"{name:34s} {cell(0, 14, 3)} {cell(1, 14, 3)} {mean[2]:9.1f}% ({spread[2]:.1f}) {cell(3, 12, 1)} {cell(4, 14, 3)} {mean[5]:7.3f} "
          f"{mean[6]:6.3f} {mean[7]:8.3f} {mean[8]:8.1f}  {static} {dyn} {hand}")


def print_loop(quick):
    seeds = [0] if quick else [0, 1, 2]
    C0 = TeleopConfig().zone_damping_n_s_per_m
    print(f"\nB. consistency against the motion scale (WFLC, K 300 N/m, C {C0:.1f} N s/m = critical for the hand; {len(seeds)} seed(s))")
    print(HEAD)
    for scale in (0.25, 0.5, 1.0):
        _row(f"scale {scale:g}", [_session(_cfg(motion_scale=scale), s) for s in seeds])
    print(f"\nC. against the tremor filter (scale {TeleopConfig().motion_scale:g})")
    print(HEAD)
    for name, kw in (("none", dict(tremor_filter="none")), ("seed (butter(1, [8, 12]))", dict(tremor_filter="seed")),
                     ("butterworth order 2, 8-12 Hz", dict(tremor_filter="butterworth", filter_order=2, filter_band_hz=(8.0, 12.0))),
                     ("butterworth order 2, 7-13 Hz", dict(tremor_filter="butterworth", filter_order=2, filter_band_hz=(7.0, 13.0))),
                     ("butterworth order 4, 7-13 Hz", dict(tremor_filter="butterworth", filter_order=4, filter_band_hz=(7.0, 13.0))),
                     ("WFLC-FLC canceller", dict(tremor_filter="wflc"))):
        _row(name, [_session(_cfg(**kw), s) for s in seeds])
    print(f"\nD. against the zone's stiffness and damping (WFLC, scale {TeleopConfig().motion_scale:g}; the hand: 0.5 kg, 200 N/m, 4 N s/m); "
          "zeta = contact damping ratio, crit = 2 sqrt(m (k_h + K)) - b")
    print(HEAD)
    for K in (100.0, 300.0, 800.0):
        crit = critical_damping_n_s_per_m(K)
        for label, C in (("2", 2.0), ("crit", crit), ("2 crit", 2 * crit)):
            name = f"K {K:g}, C {label} = {C:.1f} (zeta {contact_damping_ratio(K, C):.2f})"
            _row(name, [_session(_cfg(zone_stiffness_n_per_m=K, zone_damping_n_s_per_m=C), s) for s in seeds])
    print("   without tremor (tremor_rms_m = 0):")
    for C in (2.0, None):
        cfg = _cfg(zone_damping_n_s_per_m=C)
        _row(f"K 300, C {cfg.zone_damping_n_s_per_m:.1f}, no tremor", [_session(cfg, s, tremor_rms_m=0.0) for s in seeds])


def print_held(quick):
    seeds = [0] if quick else [0, 1, 2]
    print(f"\nF. the zone's depth limit at the task's static depth, stated before the run, beside the force alone (WFLC, {len(seeds)} seed(s))")
    print(f"{'':22s} {'RMS mm':>7s} {'max mm':>7s} {'removed':>8s} {'slave depth':>12s} {'stated':>7s} {'run static':>11s} {'held':>6s}  verdicts (all seeds)")
    for scale in (0.5, 1.0):
        cfg = TeleopConfig(motion_scale=scale)
        zone = default_zone(cfg)
        plan = reach_and_grasp(cfg)
        stated = task_static_depth_m(plan, TeleopConfig(motion_scale=scale, zones=(zone,)), zone)
        for name, limit in (("force alone", None), ("held at stated depth", stated)):
            c = TeleopConfig(motion_scale=scale, zones=(default_zone(cfg, depth_limit_m=limit),))
            a = np.array([_session(c, sd) for sd in seeds])[:, [0, 1, 2, 4, 5, 9]]  # RMS, max, removed, slave depth, static, held
            within = "slave<=stated" if np.all(a[:, 3] <= stated * 1e3 + 1e-6) else "SLAVE>STATED"
            run_static = "slave<=run static" if np.all(a[:, 3] <= a[:, 4] + 1e-9) else "SLAVE>RUN STATIC"
            print(f"scale {scale:g}, {name:20s} {a[:, 0].mean():7.3f} {a[:, 1].mean():7.3f} {a[:, 2].mean():7.1f}% {a[:, 3].max():12.3f} "
                  f"{stated * 1e3:7.3f} {a[:, 4].min():11.3f} {a[:, 5].mean():6.0f}  {within} {run_static}  (depth: the seeds' max; run static: their min)")


def print_markers(quick):
    seeds = [0] if quick else [0, 1, 2]
    print(f"\nE. through the CLI: jawgauge teleop --simulate SEED --out DIR ({len(seeds)} seed(s)); tracked path vs true slave path")
    print(f"{'seed':>5s} {'frames ok':>10s} {'track err RMS/max mm':>22s} | {'tracked: RMS':>13s} {'max':>7s} {'removed':>8s} {'delay':>7s} | "
          f"{'true slave: RMS':>16s} {'max':>7s} {'removed':>8s} {'delay':>7s}")
    with tempfile.TemporaryDirectory() as d:
        for s in seeds:
            out = Path(d) / f"run{s}"
            subprocess.run([sys.executable, "-m", "jawgauge", "teleop", "--simulate", str(s), "--out", str(out), "--no-rrd"], check=True,
                           stdout=subprocess.DEVNULL)
            rep = json.loads((out / "teleop.json").read_text())
            c, tr, te = rep["consistency"]["tracked"], rep["consistency"]["true_slave"], rep["tracking_error_mm"]
            print(f"{s:5d} {rep['camera']['tracked_ok']:5d}/{rep['camera']['frames']:<4d} {te['rms']:10.3f} / {te['max']:.3f}    | "
                  f"{c['rms_mm']:13.3f} {c['max_mm']:7.3f} {100 * c['tremor_power_removed']:7.1f}% {c['delay_ms']:5.1f}ms | "
                  f"{tr['rms_mm']:16.3f} {tr['max_mm']:7.3f} {100 * tr['tremor_power_removed']:7.1f}% {tr['delay_ms']:5.1f}ms")
            v = rep["consistency"]["tremor_free"]
            print(f"      against the scaled master without its tremor: tracked {v['tracked_rms_mm']:.3f} mm RMS (max {v['tracked_max_mm']:.3f}), "
                  f"true slave {v['true_slave_rms_mm']:.3f} (max {v['true_slave_max_mm']:.3f})")
            z = rep["zones"][0]
            excess = z["tracked_depth_mm"] - z["depth_limit_mm"]
            print(f"      held: limit {z['depth_limit_mm']:.3f} mm (the task's static depth) in {z['held_samples']} samples; true slave "
                  f"{'within' if z['within_depth_limit'] else 'BEYOND'}; tracked {excess:+.3f} mm against it (tracker error RMS {te['rms']:.3f} mm)")
            print(f"      zone: tracked depth {z['tracked_depth_mm']:.3f} mm, true {z['slave_depth_mm']:.3f} mm, hand {z['hand_depth_mm']:.3f} mm; "
                  f"static {z['static_depth_mm']:.3f} mm (true slave {'within' if z['within_static_depth'] else 'BEYOND'}, tracked "
                  f"{'within' if z['tracked_within_static_depth'] else 'BEYOND'}), dynamic {z['dynamic_depth_mm']:.3f} mm "
                  f"(v0 {z['approach_speed_mm_per_s']:.1f} mm/s; true slave {'within' if z['within_dynamic_depth'] else 'BEYOND'})")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one seed, fewer poses")
    args = ap.parse_args()
    t0 = time.perf_counter()
    print_kinematics(args.quick)
    print_loop(args.quick)
    print_held(args.quick)
    print_markers(args.quick)
    print(f"\n({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()

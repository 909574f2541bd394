"""Plant simulator speed and seed figures.

For every motion profile: wall time to simulate the closed loop (1 kHz drive
clock) against real time, for the seed instrument and the clean one; the
uncompensated per-cycle MAE against the seed's 3.441 deg; the stage shares.

    python benchmarks/bench_plant.py [--quick] [--duration S]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from jawgauge.control.evaluate import cycle_bounds_by_time, cycle_errors
from jawgauge.control.plant import PlantConfig, simulate_plant
from jawgauge.control.profiles import PROFILES, motion_profile

SEED_MAE_DEG = 3.441  # seed 000 §3.3, without compensation, θe = 30 sin(2π·0.47 t)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="10 s instead of 60 s")
    ap.add_argument("--duration", type=float, default=None, help="simulated seconds (default 60)")
    args = ap.parse_args(argv)
    duration = args.duration or (10.0 if args.quick else 60.0)

    print(f"plant: {duration:g} s simulated at 1 kHz per run (real time = {duration:g} s)")
    head = (f"{'profile':9s} {'instrument':10s} {'sub':>3s} {'wall s':>7s} {'x real time':>11s} "
            f"{'MAE deg':>8s} {'seed MAE':>8s} {'stage -1/0/+1':>17s}")
    print(head)
    print("-" * len(head))
    for name in PROFILES:
        t, th = motion_profile(name, duration_s=duration)
        for label, cfg in (("seed", PlantConfig.seed_instrument()), ("clean", PlantConfig.clean())):
            t0 = time.perf_counter()
            r = simulate_plant(t, th, cfg, rng=np.random.default_rng(0))
            wall = time.perf_counter() - t0
            # cycles of 1/0.47 s from t = 0 for every profile (not all of them cross a
            # midline at that period); the mean of the per-cycle MAE after the first
            per = cycle_errors(t, th, t, r.jaw_angle_deg, cycle_bounds_by_time(t, 0.47))["per_cycle"]
            mae = np.mean(per[1:])
            shares = "/".join(f"{np.mean(r.stage == s):.2f}" for s in (-1, 0, 1))
            seed = f"{SEED_MAE_DEG:8.3f}" if (name == "sine" and label == "seed") else f"{'':8s}"
            print(f"{name:9s} {label:10s} {r.substeps:3d} {wall:7.2f} {duration / wall:10.0f}x "
                  f"{mae:8.3f} {seed} {shares:>17s}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Compensation where the play drifts: none / svm / oracle / inverse through vision, per profile.

The movement-stage model and the classic inverse's play width are trained
once on the seed instrument with its constant clearance (5.8°), as a lab
trains before a session; the runs evaluated then have a clearance that
drifts (control.plant, ``PlantConfig.clearance_*``):

* ``constant``: the seed instrument as trained (the baseline of this table);
* ``growing``: the clearance grows by 30 % over the run (wear, a cable loosening);
* ``swing``: it oscillates by ±25 % over one period per run (temperature, tension);
* ``load``: it widens by 6 % per 0.01 N·m of cable moment (a key that yields
  under load; ≈ +25 % while the cable pulls hardest).

θa is measured through the vision pipeline (rendered frames at the camera
rate, measured by ``jawgauge.vision.measure``; ``--truth`` uses the
simulator's jaw angle at 1 kHz instead) and ERR = 1 − MAE/MAE(none) is
printed per compensator and profile, with the adaptive law's margin over the
fixed inverse (svm − inverse).

Run: ``python benchmarks/bench_drift.py [--quick] [--truth] [--features default|play|...] [--json FILE]``
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

from jawgauge.control.plant import PlantConfig
from jawgauge.io import write_json
from jawgauge.pipeline.evaluate import ClosedLoopConfig, evaluate_closed_loop
from jawgauge.pipeline.train import train_simulated

COMPENSATORS = ("none", "svm", "oracle", "inverse")


def drifting_plants(run_s: float) -> dict:
    """The instruments of the table; the drifts are scaled to the run's length."""
    seed = PlantConfig.seed_instrument()
    return {
        "constant": seed,
        "growing": replace(seed, clearance_growth_per_s=0.30 / run_s),
        "swing": replace(seed, clearance_swing=0.25, clearance_swing_hz=1.0 / run_s),
        "load": replace(seed, clearance_load_per_Nm=6.0),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="6 cycles, two profiles, a shorter training")
    ap.add_argument("--truth", action="store_true", help="measure θa from the simulator's truth at 1 kHz, not through vision")
    ap.add_argument("--json", help="write the figures here")
    ap.add_argument("--features", default="default", help="the model's features, as train's --features: default, play (the travel as a share of "
                    "the play read online), torque, auto, or comma-separated names (default: default)")
    args = ap.parse_args(argv)
    cycles = 6 if args.quick else 11
    profiles = ("sine", "uniform") if args.quick else ("sine", "uniform", "accel", "variable")
    t0 = time.perf_counter()
    features = args.features if args.features in ("default", "play", "torque", "auto") else tuple(f.strip() for f in args.features.split(","))
    model, _ = train_simulated(seed=0, duration_s=20.0 if args.quick else 40.0, features=features)
    print(f"model trained on the constant-play seed instrument in {time.perf_counter() - t0:.0f} s; trained play {model.info['width_deg']:.2f} deg; "
          f"features {', '.join(model.features)}")
    run_s = (cycles + 0.05) / 0.47
    report = {}
    by = "truth" if args.truth else "vision"
    print(f"ERR per compensator, θa measured by {by}; margin = svm − inverse (> 0: the adaptive law wins)")
    print(f"  {'play':9s} {'profile':9s} " + " ".join(f"{c:>8s}" for c in COMPENSATORS) + "   margin")
    for name, plant in drifting_plants(run_s).items():
        t0 = time.perf_counter()
        res = evaluate_closed_loop(model, ClosedLoopConfig(profiles=profiles, cycles=cycles, measured_by=by, camera_fps=50.0, plant_config=plant, seed=0))
        report[name] = {"plant": {k: v for k, v in plant.to_dict().items() if k.startswith("clearance")},
                        "seconds": time.perf_counter() - t0,
                        "profiles": {p: {c: {"err": d[c]["err"], "mae_deg": d[c]["mae_deg"]["overall"], "truth_err": d[c].get("truth_err")}
                                         for c in COMPENSATORS} for p, d in res["profiles"].items()}}
        for p, d in report[name]["profiles"].items():
            margin = d["svm"]["err"] - d["inverse"]["err"]
            d["svm_minus_inverse"] = margin
            print(f"  {name:9s} {p:9s} " + " ".join(f"{d[c]['err']:8.3f}" for c in COMPENSATORS) + f"   {margin:+.3f}")
    wins = [(n, p) for n, r in report.items() if n != "constant" for p, d in r["profiles"].items() if d["svm_minus_inverse"] > 0]
    total = sum(len(r["profiles"]) for n, r in report.items() if n != "constant")
    print(f"the adaptive svm law beats the fixed inverse in {len(wins)}/{total} drifting cases")
    if args.json:
        write_json(args.json, report)


if __name__ == "__main__":
    main()

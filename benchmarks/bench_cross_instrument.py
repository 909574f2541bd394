"""The simulator's cross-instrument Table 2: trained on the seed instrument, tested on others; per-sample latency.

Run ``python benchmarks/bench_cross_instrument.py [--features theta_mx_rel,motor_speed_deg_per_s] [--json FILE]``; for the figures before
this branch run the same file with the base tree's Python
(``cd /work/base && /work/venvs/base/bin/python /work/wt-i28/benchmarks/bench_cross_instrument.py``):
it trains with the defaults of whatever ``jawgauge`` is installed.

Training: the seed instrument (clearance 5.8°), a 30 s ``mixed`` and a 15 s ``sine`` run,
labelled from the plant's measured jaw angle (``train_recordings`` defaults). Tested, each on a
25 s ``mixed`` and a 25 s ``sine`` run of another seed, against the simulator's true stage:

``seed``          the instrument trained on;
``clearance-30%`` / ``clearance+30%``   another instrument of 0.7× / 1.3× the clearance;
``growing``       the clearance grows by 30 % over the run;
``swing``         it oscillates by ±25 % over one period per run;
``load``          it widens by 6 % per 0.01 N·m of cable moment.

Latency: the streaming features plus the model's decision for one sample, as the
compensator calls them at 1 kHz (median and 99th percentile over 10 000 samples).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from jawgauge.control.features import FeatureConfig, StreamingFeatures, batch_features
from jawgauge.control.plant import PlantConfig
from jawgauge.control.stage import error_rates, normal_target
from jawgauge.io import write_json
from jawgauge.pipeline.train import simulated_run, train_recordings

KINDS = (("B->N", "positive"), ("B->N", "negative"), ("N->B", "positive"), ("N->B", "negative"))
RUN_S = 25.0


def instruments() -> dict:
    seed = PlantConfig.seed_instrument()
    return {
        "seed": seed,
        "clearance-30%": replace(seed, clearance_deg=0.7 * seed.clearance_deg),
        "clearance+30%": replace(seed, clearance_deg=1.3 * seed.clearance_deg),
        "growing": replace(seed, clearance_growth_per_s=0.30 / RUN_S),
        "swing": replace(seed, clearance_swing=0.25, clearance_swing_hz=1.0 / RUN_S),
        "load": replace(seed, clearance_load_per_Nm=6.0),
    }


def vs_truth(model, runs) -> dict:
    fc = FeatureConfig.from_model(model)
    t, p, dd = [], [], []
    for r in runs:
        F, d = batch_features(r.motor_current_A, r.motor_angle_deg, r.expected_deg, fc)
        on = d != 0
        t.append(normal_target(r.true_stage[on], d[on]))
        p.append(model.normal(F[on], d[on]))
        dd.append(d[on])
    return error_rates(np.concatenate(t), np.concatenate(p), np.concatenate(dd))


def latency_us(model, run, n=10_000) -> dict:
    sf = StreamingFeatures(FeatureConfig.from_model(model))
    cur, mot, exp = (np.asarray(a[:n], float).tolist() for a in (run.motor_current_A, run.motor_angle_deg, run.expected_deg))
    dt = np.empty(len(cur))
    for k in range(len(cur)):
        t0 = time.perf_counter()
        row = sf.update(cur[k], mot[k], exp[k])
        model.predict_one(row, sf.direction)
        dt[k] = time.perf_counter() - t0
    return {"median": float(np.median(dt) * 1e6), "p99": float(np.percentile(dt, 99) * 1e6), "max": float(dt.max() * 1e6)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the figures here")
    ap.add_argument("--features", help="comma-separated features (default: train_recordings' default), e.g. theta_mx_rel,motor_speed_deg_per_s")
    args = ap.parse_args(argv)
    train = [simulated_run("mixed", duration_s=30.0, seed=11), simulated_run("sine", duration_s=15.0, seed=12)]
    kw = {"features": tuple(args.features.split(","))} if args.features else {}
    model, rep = train_recordings(train, seed=0, **kw)
    print(f"trained on the seed instrument: features {', '.join(model.features)}; jawgauge from {__import__('jawgauge').__file__}")
    res = {"features": list(model.features), "play_tracking": rep.get("play_tracking"), "table": {}}
    print("Table 2 against the simulator's true stage [%] (B->N pos, neg, N->B pos, neg, mean)")
    for name, plant in instruments().items():
        runs = [simulated_run(p, duration_s=RUN_S, seed=20 + i, plant_config=plant) for i, p in enumerate(("mixed", "sine"))]
        e = vs_truth(model, runs)
        v = [100 * e[k][s] for k, s in KINDS]
        res["table"][name] = e
        print(f"  {name:14s} " + " ".join(f"{x:5.2f}" for x in v) + f"  {np.mean(v):5.2f}")
    res["latency_us"] = latency_us(model, train[0])
    lat = res["latency_us"]
    print(f"per-sample latency (streaming features + decision): median {lat['median']:.1f} us, p99 {lat['p99']:.1f} us, max {lat['max']:.0f} us")
    if args.json:
        write_json(args.json, res)


if __name__ == "__main__":
    main()

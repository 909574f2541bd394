"""Control benchmarks: the seed 000 Table 1/2/3 analogues, training time, latency, throughput.

Run ``python benchmarks/bench_control.py [--quick] [--out DIR]``.

Printed, each beside its baseline from the same run or the seed's figure:

1. training time against sample count: the scalable paths (exact RBF SVC on
   a stratified subsample, Nystroem + LinearSVC on all samples) against an
   exact SVC on a small subsample, with their test error rates;
2. per-sample latency in the 1 kHz loop (streaming features + decision)
   against the seed's < 30 ms, and the streaming feature throughput against
   the batch (vectorised) extractor;
3. Table 1 (mutual information) and Table 2 (error rates per direction);
4. Table 3: closed-loop per-cycle MAE and ERR of none / svm / oracle / inverse
   on θe = 30·sin(2π·0.47 t) measured through the vision pipeline, and on the
   other profiles (truth-measured), against the seed's 3.441° → 0.364°
   (ERR 0.8942); a per-cycle error plot (PNG) and table (CSV).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from jawgauge.control.features import FeatureConfig, StreamingFeatures, batch_features
from jawgauge.control.stage import StageClassifier, error_rates, normal_target, with_direction
from jawgauge.pipeline.evaluate import ClosedLoopConfig, evaluate_closed_loop
from jawgauge.pipeline.train import DEFAULT_FEATURES, simulated_run, train_simulated
from jawgauge.io import write_csv, write_json

SEED_TABLE1 = {  # seed 000 Table 1 (positive / negative movement)
    "F1_A": (0.0290, 0.0210),
    "F2_A_per_s": (0.0229, 0.0162),
    "F3_A_per_s2": (0.0173, 0.0128),
    "motor_velocity_deg_per_s": (0.0067, 0.0055),
    "motor_accel_deg_per_s2": (0.0166, 0.0113),
    "theta_er_deg": (0.0200, 0.0125),
}
SEED_TABLE2 = {"train": {"B->N": (0.0, 0.00002), "N->B": (0.0, 0.0)}, "test": {"B->N": (0.00069, 0.00039), "N->B": (0.00026, 0.00003)}}


def _features_of(runs, fc):
    from jawgauge.control.labels import stage_labels

    Fs, xs, ds = [], [], []
    for r in runs:
        xi, _ = stage_labels(r.motor_angle_deg, r.jaw_angle_deg, rate_hz=r.rate_hz)
        F, d = batch_features(r.motor_current_A, r.motor_angle_deg, r.expected_deg, fc)
        keep = d != 0
        Fs.append(F[keep]), xs.append(xi[keep]), ds.append(d[keep])
    return np.vstack(Fs), np.concatenate(xs), np.concatenate(ds)


def bench_training(sizes, seed=0):
    total_s = max(sizes) / 1000.0 * 1.05
    runs = [simulated_run("mixed", duration_s=total_s * 0.7, seed=seed + 1), simulated_run("sine", duration_s=total_s * 0.3, seed=seed + 2)]
    F, xi, d = _features_of(runs, FeatureConfig())
    rng = np.random.default_rng(seed)
    rows = []
    for n in sizes:
        idx = np.sort(rng.choice(len(F), min(n, len(F)), replace=False))
        Fn, xn, dn = F[idx], xi[idx], d[idx]
        test = np.random.default_rng(seed + n).random(len(idx)) < 0.3
        for label, kw in (
            ("exact SVC, 5k subsample (baseline)", {"method": "exact", "max_exact_samples": 5000}),
            ("exact SVC, 20k subsample (default)", {"method": "exact", "max_exact_samples": 20000}),
            ("Nystroem 300 + LinearSVC, all", {"method": "nystroem", "n_components": 300}),
        ):
            clf = StageClassifier(features=DEFAULT_FEATURES, seed=seed, **kw)
            X = with_direction(Fn[~test], dn[~test])
            t0 = time.perf_counter()
            clf.fit(X, xn[~test])
            dt = time.perf_counter() - t0
            y = normal_target(xn[test], dn[test])
            pred = clf.model_.normal(Fn[test], dn[test])
            er = error_rates(y, pred, dn[test])
            size = sum(len(v.alpha) for v in clf.model_.decisions.values())
            rows.append({"samples": int(len(idx)), "method": label, "train_s": dt, "test_error": float(np.mean(pred != y)), "error_rates": er, "kernel_centres": int(size)})
            print(f"  {len(idx):7d}  {label:38s} {dt:7.2f} s   test error {100 * np.mean(pred != y):6.3f} %   centres {size}")
    return rows


def bench_latency(model, n=5000):
    r = simulated_run("sine", duration_s=n / 1000.0 + 0.1, seed=11)
    sf = StreamingFeatures(FeatureConfig.from_model(model))
    lat, feat_only = np.empty(n), np.empty(n)
    for k in range(n):
        t0 = time.perf_counter()
        row = sf.update(r.motor_current_A[k], r.motor_angle_deg[k], r.expected_deg[k])
        t1 = time.perf_counter()
        model.predict_one(row, sf.direction)
        t2 = time.perf_counter()
        lat[k], feat_only[k] = t2 - t0, t1 - t0
    t0 = time.perf_counter()
    batch_features(r.motor_current_A, r.motor_angle_deg, r.expected_deg, FeatureConfig.from_model(model))
    batch_s = time.perf_counter() - t0
    out = {
        "decision_median_us": float(np.median(lat) * 1e6),
        "decision_p99_us": float(np.percentile(lat, 99) * 1e6),
        "features_median_us": float(np.median(feat_only) * 1e6),
        "streaming_samples_per_s": float(n / np.sum(feat_only)),
        "batch_samples_per_s": float(len(r.t_s) / batch_s),
    }
    print(f"  features + decision per sample: median {out['decision_median_us']:.1f} us, p99 {out['decision_p99_us']:.1f} us (seed: < 30 ms; budget 50 us)")
    print(f"  streaming features {out['streaming_samples_per_s']:.0f} samples/s vs batch {out['batch_samples_per_s']:.0f} samples/s (real time needs 1000)")
    return out


def _plot(res, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    head = res["profiles"][res["profile"]]
    n = head["cycles"]
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, style in (("none", "o-"), ("svm", "s-"), ("oracle", "^--"), ("inverse", "d:")):
        ax.plot(np.arange(1, n + 1), head[name]["mae_deg"]["per_cycle"], style, label=f"{name} (ERR {head[name]['err']:.3f})")
    ax.set_yscale("log")
    ax.set_xlabel("cycle")
    ax.set_ylabel("mean absolute error per cycle [deg]")
    ax.set_title(f"θe = 30·sin(2π·0.47 t), θa measured by {res['measured_by']} ({res.get('camera_fps') or 1000:g} Hz)")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller sample counts, fewer cycles")
    ap.add_argument("--out", default="benchmarks/out/control", help="folder for the PNG, CSV and JSON")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report = {}

    print("1. training time vs samples (4 features, both directions, 70 % of the samples)")
    sizes = (10_000, 50_000) if args.quick else (10_000, 50_000, 100_000, 200_000)
    report["training"] = bench_training(sizes)

    print("2. the model used below: trained on separate simulated runs (open loop + one closed-loop round)")
    t0 = time.perf_counter()
    model, trep = train_simulated(seed=0, duration_s=40.0 if not args.quick else 20.0)
    print(f"  {trep['n_samples']} samples, fit {trep['train_seconds']:.1f} s, total {time.perf_counter() - t0:.1f} s (incl. simulation)")
    report["model_training"] = {k: trep[k] for k in ("n_samples", "train_seconds", "error_rates", "training_runs")}
    report["latency"] = bench_latency(model)

    print("3. Table 1: mutual information with 'normal in the present direction' (nats; seed units unknown)")
    print(f"  {'feature':28s} {'positive':>9s} {'negative':>9s}   seed pos/neg   selected")
    for row in trep["features"]:
        mi = row["mutual_information"]
        seed = SEED_TABLE1.get(row["name"])
        seed_txt = f"{seed[0]:.4f}/{seed[1]:.4f}" if seed else "    —    "
        print(f"  {row['name']:28s} {mi['positive']:9.4f} {mi['negative']:9.4f}   {seed_txt}   {'yes' if row['selected'] else ''}")
    print("   Table 2: error rates (fractions), ours vs seed")
    for part in ("train", "test"):
        for kind in ("B->N", "N->B"):
            e = trep["error_rates"][part][kind]
            s = SEED_TABLE2[part][kind]
            print(f"  {part:5s} {kind}: positive {100 * e['positive']:7.3f} %  negative {100 * e['negative']:7.3f} %   (seed {100 * s[0]:.3f} % / {100 * s[1]:.3f} %)")
    report["table1"] = trep["features"]
    report["table2"] = trep["error_rates"]

    print("4. Table 3: closed loop, per-cycle MAE")
    cycles = 6 if args.quick else 11
    t0 = time.perf_counter()
    res = evaluate_closed_loop(model, ClosedLoopConfig(profiles=("sine",), cycles=cycles, measured_by="vision", camera_fps=50.0, seed=0))
    vis_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    res_t = evaluate_closed_loop(model, ClosedLoopConfig(profiles=("sine", "uniform", "accel", "variable"), cycles=cycles, measured_by="truth", seed=0))
    truth_s = time.perf_counter() - t0
    head = res["profiles"]["sine"]
    print(f"  sine, vision at 50 fps (vision error {res['vision_error_deg']:.4f} deg RMS), {vis_s:.0f} s; seed: none 3.441 deg, svm 0.364 deg, ERR 0.8942")
    print(f"  {'compensator':11s} {'MAE vision':>11s} {'MAE truth@frames':>17s} {'MAE truth 1kHz':>15s} {'ERR vision':>11s} {'ERR truth':>10s}")
    for name in ("none", "svm", "oracle", "inverse"):
        h = head[name]
        print(f"  {name:11s} {h['mae_deg']['overall']:11.4f} {h['truth_at_frames_mae_deg']['overall']:17.4f} {h['truth_mae_deg']['overall']:15.4f} {h['err']:11.4f} {h['truth_err']:10.4f}")
    print(f"  other profiles (truth at 1 kHz, {truth_s:.0f} s):")
    for prof, d in res_t["profiles"].items():
        print("  " + f"{prof:9s} " + "  ".join(f"{n} {d[n]['mae_deg']['overall']:.3f}° ERR {d[n]['err']:.3f}" for n in ("none", "svm", "oracle", "inverse")))
    report["table3_vision"] = res
    report["table3_truth"] = res_t
    n = head["cycles"]
    cols = {"cycle": np.arange(1, n + 1)}
    for name in ("none", "svm", "oracle", "inverse"):
        cols[f"{name}_mae_deg"] = np.asarray(head[name]["mae_deg"]["per_cycle"])
        cols[f"{name}_truth_mae_deg"] = np.asarray(head[name]["truth_mae_deg"]["per_cycle"])
    write_csv(out / "per_cycle_sine.csv", cols, {"cycle": "%d"})
    _plot(res, out / "per_cycle_sine.png")
    write_json(out / "bench_control.json", report)
    print(f"wrote {out / 'per_cycle_sine.png'}, {out / 'per_cycle_sine.csv'}, {out / 'bench_control.json'}")


if __name__ == "__main__":
    main()

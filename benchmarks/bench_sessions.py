"""Real sessions: Table 2 within, across and leave-one-file-out; the labels' floor; per-cycle error of recorded runs.

Run ``python benchmarks/bench_sessions.py [--quick] [--data ../shared/data] [--out DIR]``.

Data: the MRD da Vinci bench sessions in ``../shared/data`` (tool 4 session
L_4: runs 00, 09, 22, 41; tool 5 session L_3: runs 03, 17, 34, 46), imported
with ``jawgauge import mrd`` into a temporary folder; and the built-in
simulator. Printed, each configuration beside the other from the same run:

``before``  the previous defaults: the seed's current features F1–F3 and θmr,
            labels from the jaw velocity (``--jaw-span-s 0.05``, what the
            docs advised for the MRD encoder; 0.01 s, the default, in simulation). On tool 5 this needs this
            branch's importer (the session's target column is all zeros;
            before, ``train`` stopped with a traceback).
``after``   this branch's defaults: θmx and the clipped motor speed, labels
            per motor stroke.

1. Table 2 on the real sessions: within a session (the seed's random 70/30
   split of the samples, and 70/30 of whole strokes, pooled over four draws), across sessions
   (trained on one, ``--test`` the other), leave one file out (the mean over
   the four folds); the labels' own floor (their Table 2 against equally
   defensible labels, :func:`jawgauge.control.labels.label_floor`) beside.
2. Table 2 on 200 000 simulated samples (the seed instrument, mixed + sine):
   the classifier against the labels and against the simulator's true stage,
   and the labels against the true stage, with a perfect jaw sensor and with
   the MRD bench's 0.09° jaw encoder.
3. The per-cycle error of recorded runs (``jawgauge evaluate REC...``): the
   eight MRD runs (θe = their trajectory target, the header's sine on tool 5)
   beside the same figure computed apart from jawgauge from the raw ``.TXT``
   (:mod:`jawgauge.validation.mrd_reference`); and two simulated runs recorded as a rig would record
   them (closed loop with and without the SVM compensator, filmed at 50 fps, no
   instrument named): evaluated from their frames (measured and synced)
   against ``--baseline`` the uncompensated run, beside the same figures from
   the simulator's truth.

``mean`` is the mean of the four rates (B→N and N→B, positive and negative).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from jawgauge.control.compensate import make_compensator
from jawgauge.control.evaluate import cycle_bounds, cycle_errors, error_reduction
from jawgauge.control.features import FeatureConfig, batch_features
from jawgauge.control.labels import stage_labels
from jawgauge.control.plant import PlantConfig, simulate_plant
from jawgauge.control.profiles import motion_profile
from jawgauge.control.stage import error_rates, normal_target
from jawgauge.importers.mrd import import_mrd
from jawgauge.io import write_json
from jawgauge.pipeline.evaluate import evaluate_recorded
from jawgauge.pipeline.simulate import SimulationSpec, add_camera
from jawgauge.pipeline.train import DEFAULT_FEATURES, SEED_FEATURES, simulated_run, train_recordings, train_simulated
from jawgauge.recording import DriveStream, Recording, TruthStream
from jawgauge.validation.mrd_reference import raw_mrd_cycle_mae

ROOT = Path(__file__).resolve().parents[1]
SESSIONS = {"tool4 L_4": "mrd-davinci-tool4-left", "tool5 L_3": "mrd-davinci-tool5-left-3"}
CONFIGS = {
    "before": {"features": SEED_FEATURES, "label_params": {"method": "velocity", "jaw_span_s": 0.05}},
    "after": {"features": DEFAULT_FEATURES, "label_params": {"method": "strokes"}},
}
#: in simulation the previous default labelled with the jaw velocity over 0.01 s (its default then)
SIM_CONFIGS = {**CONFIGS, "before": {**CONFIGS["before"], "label_params": {"method": "velocity"}}}
#: draws of the whole-stroke split pooled into "within_strokes"
STROKE_SPLITS = 4
KINDS = (("B->N", "positive"), ("B->N", "negative"), ("N->B", "positive"), ("N->B", "negative"))


def mean_rate(r: dict) -> float:
    return float(np.nanmean([r[k][s] for k, s in KINDS]))


def fmt(r: dict) -> str:
    cells = " ".join(f"{100 * r[k][s]:5.1f}" for k, s in KINDS)
    return f"{cells}  {100 * mean_rate(r):5.1f}"


def pooled(rates: list[dict]) -> dict:
    return {k: {s: float(np.nanmean([r[k][s] for r in rates])) for s in ("positive", "negative")} for k in ("B->N", "N->B")}


# ------------------------------------------------------------ 1. real sessions
def import_sessions(data: Path, work: Path) -> dict[str, list[Path]]:
    out = {}
    for name, folder in SESSIONS.items():
        files = sorted((data / folder).glob("*.TXT"))
        if not files:
            raise SystemExit(f"no MRD files in {data / folder}: give --data (the shared data folder)")
        out[name] = [import_mrd(f, work / f"{folder}-{f.stem}").path for f in files]
    return out


def real_table2(sessions: dict, config: dict, *, max_samples) -> dict:
    kw = {"features": config["features"], "label_params": config["label_params"], "max_samples": max_samples}
    res = {}
    names = list(sessions)
    for name in names:
        runs = sessions[name]
        _, rep = train_recordings(runs, **kw)
        # a session has a few dozen strokes: one 70/30 draw of them is a noisy figure, so several are pooled
        strokes = [train_recordings(runs, split="strokes", seed=seed, **kw).report["error_rates"]["test"] for seed in range(STROKE_SPLITS)]
        other = [n for n in names if n != name][0]
        _, rep_x = train_recordings(runs, test_recordings=sessions[other], **kw)
        folds = [train_recordings([r for r in runs if r != held], test_recordings=[held], **kw).report["error_rates"]["heldout"] for held in runs]
        res[name] = {
            "within_random": rep["error_rates"]["test"],
            f"within_strokes (x{STROKE_SPLITS})": pooled(strokes),
            f"across (-> {other})": rep_x["error_rates"]["heldout"],
            "leave_one_file_out": pooled(folds),
            "leave_one_file_out_folds": folds,
            "labels_floor": rep["labels"]["floor"],
        }
    return res


def print_real(all_res: dict) -> None:
    print(f"  {'':8s} {'session':10s} {'figure':22s}  B->N pos  neg  N->B pos  neg   mean   [%]")
    for cfg, res in all_res.items():
        for name, figs in res.items():
            for fig, r in figs.items():
                if fig != "leave_one_file_out_folds":
                    print(f"  {cfg:8s} {name:10s} {fig:22s}  {fmt(r)}")


# ---------------------------------------------------------- 2. simulation
def sim_table2(config: dict, *, n_samples: int, seed: int = 0) -> dict:
    total = n_samples / 1000.0 * 1.01
    runs = [simulated_run("mixed", duration_s=0.7 * total, seed=seed + 1), simulated_run("sine", duration_s=0.3 * total, seed=seed + 2)]
    _, rep = train_recordings(runs, features=config["features"], label_params=config["label_params"], seed=seed)
    out = {"n_samples": rep["n_samples"], "classifier_vs_labels": rep["error_rates"]["test"], "classifier_vs_true_stage": rep["error_rates_vs_true_stage"]["test"],
           "labels_vs_true_stage": rep["labels"]["error_rates_vs_true_stage"], "train_seconds": rep["train_seconds"]}
    # the labels against the truth when the jaw is read by the MRD bench's 0.09 deg encoder
    q = 360.0 / 4000
    lab = []
    for r in runs:
        F, d = batch_features(r.motor_current_A, r.motor_angle_deg, r.expected_deg, FeatureConfig())
        xi, _ = stage_labels(r.motor_angle_deg, np.round(r.jaw_angle_deg / q) * q, **config["label_params"])
        on = d != 0
        lab.append((normal_target(r.true_stage[on], d[on]), normal_target(xi[on], d[on]), d[on]))
    out["labels_vs_true_stage_0.09deg_encoder"] = error_rates(*(np.concatenate(c) for c in zip(*lab)))
    return out


# ------------------------------------------------------- 3. recorded runs
def recorded_mrd(sessions: dict, data: Path, work: Path) -> dict:
    runs = [p for paths in sessions.values() for p in paths]
    res = evaluate_recorded(runs, work_dir=work / "eval-mrd")
    out = {}
    for name, e in res["recorded"].items():
        folder, stem = name.rsplit("-", 1)
        raw = raw_mrd_cycle_mae(data / folder / f"{stem}.TXT")
        out[name] = {"jawgauge": e["mae_deg"]["per_cycle"], "raw_txt": raw}
    return out


def rig_runs(work: Path, *, quick: bool, seed: int = 0) -> dict:
    """Closed-loop runs with and without the SVM compensator, recorded as a rig would (frames, no instrument), evaluated from their frames."""
    model, _ = train_simulated(seed=seed, duration_s=20.0 if quick else 40.0, rounds=2)
    cycles = 4 if quick else 8
    t, e = motion_profile("sine", duration_s=(cycles + 0.05) / 0.47)
    paths, truth = {}, {}
    for name in ("none", "svm"):
        c = make_compensator(name, model=model, width_deg=model.info["width_deg"])
        r = simulate_plant(t, e, PlantConfig.seed_instrument(), rng=np.random.default_rng(seed + 5), controller=c)
        rec = Recording(meta={"notes": "a closed-loop run recorded as a rig records it: no simulated instrument named"},
                        drive=DriveStream(**r.drive_columns()), truth=TruthStream(**r.truth_columns()))
        paths[name] = add_camera(rec, work / f"rig-{name}", SimulationSpec(camera_fps=50.0, seed=seed + 7, duration_s=float(t[-1]))).recording.path
        truth[name] = cycle_errors(t, e, t, r.jaw_angle_deg, cycle_bounds(t, e), warmup_cycles=1)
    res = evaluate_recorded([paths["svm"]], baseline=paths["none"], warmup_cycles=1, work_dir=work / "eval-rig")
    out = {}
    for name, p in paths.items():
        v = res["recorded"][p.name]
        out[name] = {"vision": v["mae_deg"], "err_vision": v["err"], "truth": {"overall": truth[name]["overall"], "per_cycle": truth[name]["per_cycle"]},
                     "err_truth": error_reduction(truth[name]["overall"], truth["none"]["overall"])}
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="at most 20 000 samples per training, 50 000 simulated samples, shorter rig runs")
    ap.add_argument("--data", default=str(ROOT / ".." / "shared" / "data"), help="the shared data folder (MRD sessions)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "out" / "sessions"), help="folder for bench_sessions.json")
    args = ap.parse_args(argv)
    data, out = Path(args.data), Path(args.out)
    report = {}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench-sessions-") as tmp:
        work = Path(tmp)
        sessions = import_sessions(data, work)
        print("1. Table 2 on the real MRD sessions (test error rates, %)")
        report["real"] = {cfg: real_table2(sessions, c, max_samples=20_000 if args.quick else None) for cfg, c in CONFIGS.items()}
        print_real(report["real"])
        n = 50_000 if args.quick else 200_000
        print(f"2. Table 2 on {n} simulated samples (test part, %); seed: B->N 0.069/0.039, N->B 0.026/0.003")
        report["simulation"] = {cfg: sim_table2(c, n_samples=n) for cfg, c in SIM_CONFIGS.items()}
        for cfg, r in report["simulation"].items():
            for fig in ("classifier_vs_labels", "classifier_vs_true_stage", "labels_vs_true_stage", "labels_vs_true_stage_0.09deg_encoder"):
                print(f"  {cfg:8s} {fig:38s}  {fmt(r[fig])}")
        print("3. per-cycle error of recorded runs [deg] (jawgauge evaluate REC...)")
        report["recorded_mrd"] = recorded_mrd(sessions, data, work)
        for name, r in report["recorded_mrd"].items():
            diff = max(abs(a - b) for a, b in zip(r["jawgauge"], r["raw_txt"])) if len(r["jawgauge"]) == len(r["raw_txt"]) else float("nan")
            print(f"  {name:30s} jawgauge {' '.join(f'{v:.3f}' for v in r['jawgauge']):55s} raw .TXT {' '.join(f'{v:.3f}' for v in r['raw_txt'])}  (max diff {diff:.4f})")
        report["recorded_rig"] = rig_runs(work, quick=args.quick)
        for name, r in report["recorded_rig"].items():
            err_v = "" if r["err_vision"] is None else f" ERR {r['err_vision']:.3f}"
            print(f"  rig-{name:5s} from frames (vision, synced): MAE {r['vision']['overall']:.4f}{err_v}   simulator's truth: MAE {r['truth']['overall']:.4f} ERR {r['err_truth']:.3f}")
            print(f"           per cycle vision {' '.join(f'{v:.4f}' for v in r['vision']['per_cycle'])}")
            print(f"           per cycle truth  {' '.join(f'{v:.4f}' for v in r['truth']['per_cycle'])}")
    report["seconds"] = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "bench_sessions.json", report)
    print(f"wrote {out / 'bench_sessions.json'} ({report['seconds']:.0f} s)")


if __name__ == "__main__":
    main()

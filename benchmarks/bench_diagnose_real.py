"""Every real MRD run diagnosed alone, against the plain play operator on the same held-out cycles.

The plain play is the issue's reference (#26): jaw = g·play(motor, w) + c, three
parameters, fitted on the diagnosis' fitting cycles (even cycle numbers) and
scored on its held-out ones (odd). It is fitted here with its own play loop and
least squares, apart from the diagnosis' operators, so it is an independent
check of the diagnosis' own guard.

Printed per run: the conditions, the verdict and the effects found, the held-out
angle gap of the rigid baseline, of the diagnosis' final model and of the plain
play, and (on a tree with the guard) the runners-up the verdict beat.

Tuning/report split (say which is which in any note): the tool 4 L_4 session
(``mrd-davinci-tool4-left`` and ``-4-grid``) is where rules may be chosen; tool 5
(``mrd-davinci-tool5-left-3``) and the wrist-rolled session
(``mrd-davinci-tool4-left-roll-1``) are only reported on.

Run ``python benchmarks/bench_diagnose_real.py [--sessions tool5,roll] [--runs 22,41] [--json FILE]``;
the same file runs under another tree's Python for the before figures
(``cd /work/base && /work/venvs/base/bin/python /path/to/bench_diagnose_real.py``).
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy import optimize

from jawgauge.calibration.discrepancy import prepare_data
from jawgauge.importers.mrd import import_mrd
from jawgauge.pipeline.diagnose import diagnose_recording
from jawgauge.recording import load_recording

ROOT = Path(__file__).resolve().parents[1]
SESSIONS = {
    "tool4": ("mrd-davinci-tool4-left", "mrd-davinci-tool4-left-4-grid"),  # rules chosen here
    "tool5": ("mrd-davinci-tool5-left-3",),  # reported only
    "roll": ("mrd-davinci-tool4-left-roll-1",),  # reported only
}
LOOPS = ("backlash", "hysteresis")


def play(x: np.ndarray, width: float) -> np.ndarray:
    """Play operator written apart from jawgauge.control.effects: y = clip(y_prev, x - w/2, x + w/2), centred at the start."""
    h = 0.5 * width
    y = np.empty_like(x)
    prev = float(x[0])
    for i, xi in enumerate(x.tolist()):
        prev = min(max(prev, xi - h), xi + h)
        y[i] = prev
    return y


def plain_play_gap(t_s, motor_deg, jaw_t_s, jaw_deg, train, test) -> tuple[float, float]:
    """Held-out angle RMS of jaw = g·play(motor, w) + c fitted on ``train`` samples; returns (rms, w)."""
    x = np.interp(jaw_t_s, t_s, motor_deg)

    def fit(w):
        y = play(x, w)
        A = np.column_stack([y[train], np.ones(int(train.sum()))])
        coef, *_ = np.linalg.lstsq(A, jaw_deg[train], rcond=None)
        return coef, y

    def cost(w):
        coef, y = fit(w)
        return float(np.mean((jaw_deg[train] - coef[0] * y[train] - coef[1]) ** 2))

    span = float(np.ptp(x))
    ws = np.linspace(0.0, 0.3 * span, 31)
    c = [cost(w) for w in ws]
    i = int(np.argmin(c))
    lo, hi = ws[max(i - 1, 0)], ws[min(i + 1, len(ws) - 1)]
    w = float(optimize.minimize_scalar(cost, bounds=(lo, hi), method="bounded", options={"xatol": 1e-4}).x) if hi > lo else float(ws[i])
    coef, y = fit(w)
    r = jaw_deg[test] - coef[0] * y[test] - coef[1]
    return float(math.sqrt(np.mean(r**2))), w


def loses(row) -> bool:
    """The final model's held-out angle misfit exceeds the plain play's by more than a tenth of the angle noise variance (the guard's tolerance)."""
    return (row["final_deg"] ** 2 - row["plain_play_deg"] ** 2) / row["noise_deg"] ** 2 > 0.1


def verdict_vs_play(row) -> str:
    return "LOSES" if loses(row) else ("worse" if row["final_deg"] > row["plain_play_deg"] else "ok")


def compare(before_path, after_path):
    """Per run, before -> after: verdict, final gap, plain play gap, and whether the final loses to it (the guard's tolerance)."""
    before = {(r["folder"], r["run"]): r for r in json.loads(Path(before_path).read_text())}
    after = {(r["folder"], r["run"]): r for r in json.loads(Path(after_path).read_text())}
    print(f"{'session':6s} {'run':22s} {'Hz':>4s} {'%':>4s}  {'rigid':>6s} {'plain':>6s}  {'final before -> after':>22s}  "
          f"{'vs plain before -> after':>25s}  verdict before -> after")
    keys = [k for k in after if k in before]
    for k in keys:
        b, a = before[k], after[k]
        b.setdefault("noise_deg", a["noise_deg"])  # the same prepare_data in both trees; an older --json has no noise
        print(f"{a['session']:6s} {k[0][12:] + ' ' + k[1]:22s} {a['freq_hz'] or 0:4.1f} {a['torque_pct'] or 0:4.0f}  {a['rigid_deg']:6.3f} "
              f"{a['plain_play_deg']:6.3f}  {b['final_deg']:9.3f} -> {a['final_deg']:.3f}  {verdict_vs_play(b):>12s} -> {verdict_vs_play(a):5s}  "
              f"  {b['verdict']} -> {a['verdict']}")
    for s in dict.fromkeys(after[k]["session"] for k in keys):
        ks = [k for k in keys if after[k]["session"] == s]
        for label, rows in (("before", [before[k] for k in ks]), ("after", [after[k] for k in ks])):
            print(f"  {s:6s} {label:6s}: {len(rows)} runs, final gap above the plain play's on {sum(r['final_deg'] > r['plain_play_deg'] for r in rows)}, "
                  f"LOSES (by > 0.1 angle noise variance) on {sum(map(loses, rows))}, loop verdicts {sum(r['verdict'] in LOOPS for r in rows)}, "
                  f"max final - plain {max(r['final_deg'] - r['plain_play_deg'] for r in rows):+.3f} deg")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(ROOT / ".." / "shared" / "data"))
    ap.add_argument("--sessions", default="tool4,tool5,roll", help="comma-separated: tool4 (tuning), tool5, roll (report)")
    ap.add_argument("--runs", help="only these run names (file stems), comma-separated")
    ap.add_argument("--json", help="write the rows here")
    ap.add_argument("--compare", nargs=2, metavar=("BEFORE.json", "AFTER.json"),
                    help="print two runs' rows side by side (e.g. /work/base's and this tree's --json), then stop")
    args = ap.parse_args(argv)
    if args.compare:
        return compare(*args.compare)
    data = Path(args.data)
    only = set(args.runs.split(",")) if args.runs else None
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-diag-real-") as tmp:
        for session in args.sessions.split(","):
            for folder in SESSIONS[session]:
                for f in sorted((data / folder).glob("*.TXT")):
                    if only and f.stem not in only:
                        continue
                    rec = load_recording(import_mrd(f, Path(tmp) / f"{folder}-{f.stem}").path)
                    t0 = time.perf_counter()
                    d = diagnose_recording(rec)
                    sec = time.perf_counter() - t0
                    dd = d.data if hasattr(d, "data") else prepare_data(rec.drive.t_s, rec.drive.motor_angle_deg, rec.drive.motor_current_A,
                                                                       rec.jaw.t_s, rec.jaw.jaw_angle_deg)
                    pp, w = plain_play_gap(dd.t_s, dd.motor_deg, dd.jaw_t_s, dd.jaw_deg, dd.jaw_train, dd.jaw_test)
                    meta = rec.meta
                    row = {
                        "session": session, "folder": folder, "run": f.stem,
                        "freq_hz": meta.get("sine_frequency_hz"), "torque_pct": meta.get("reaction_torque_percent"),
                        "verdict": d["verdict"], "found": [x["effect"] for x in d["found"]],
                        "rigid_deg": d["baseline_gap"]["angle_rms_deg"], "final_deg": d["final_gap"]["angle_rms_deg"],
                        "plain_play_deg": pp, "plain_play_width_deg": w, "seconds": sec, "noise_deg": d["noise"]["angle_deg"],
                        "guard": d.report.get("guard"),
                    }
                    rows.append(row)
                    print(f"{session:6s} {folder[12:]:18s} {f.stem:4s} {row['freq_hz'] or 0:4.1f} Hz {row['torque_pct'] or 0:4.0f} %  "
                          f"verdict {row['verdict']:17s} rigid {row['rigid_deg']:.3f}  final {row['final_deg']:.3f}  plain play {pp:.3f} "
                          f"(w {w:.2f})  {verdict_vs_play(row):5s} found {'+'.join(row['found']) or '-'}  {sec:.0f} s", flush=True)
                    g = row["guard"]
                    if g:
                        print("        runners-up: " + "; ".join(f"{r['model']} {r['gap']['angle_rms_deg']:.3f} deg" for r in g["runners_up"][:4]), flush=True)
    n = len(rows)
    worse = sum(r["final_deg"] > r["plain_play_deg"] for r in rows)
    loops = sum(r["verdict"] in LOOPS for r in rows)
    print(f"\n{n} runs: final model's held-out angle gap above the plain play's on {worse} (LOSES, by more than a tenth of the angle "
          f"noise variance: {sum(map(loses, rows))}); verdict a loop ({'/'.join(LOOPS)}) on {loops}")
    for s in dict.fromkeys(r["session"] for r in rows):
        rs = [r for r in rows if r["session"] == s]
        print(f"  {s:6s}: {len(rs)} runs, above plain play {sum(r['final_deg'] > r['plain_play_deg'] for r in rs)} (LOSES {sum(map(loses, rs))}), "
              f"loop verdicts {sum(r['verdict'] in LOOPS for r in rs)}, median final/plain {np.median([r['final_deg'] / r['plain_play_deg'] for r in rs]):.3f}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()

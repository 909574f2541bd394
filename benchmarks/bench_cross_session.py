"""Table 2 across the three shared MRD sessions: within, every cross-session pairing, leave one session out.

Run ``python benchmarks/bench_cross_session.py [--data ../shared/data] [--max-samples N] [--json FILE]``;
for the figures before this branch run the same file with the base tree's Python
(``cd /work/base && /work/venvs/base/bin/python /work/wt-j28/benchmarks/bench_cross_session.py``):
it trains with the defaults of whatever ``jawgauge`` is installed (``--features torque`` adds
``load_take_up``, from the spindle torque the recordings carry).

Sessions (``jawgauge import mrd`` into a temporary folder):

``tool4 L_4``   ``mrd-davinci-tool4-left/`` + ``mrd-davinci-tool4-left-4-grid/`` (17 runs)
``tool5 L_3``   ``mrd-davinci-tool5-left-3/`` (4 runs)
``tool4 roll``  ``mrd-davinci-tool4-left-roll-1/`` (6 runs)

Printed per figure: the four Table 2 rates (B→N, N→B × positive, negative), their
mean, and the labels' own floor on the data scored (their Table 2 against
equally defensible labels, :func:`jawgauge.control.labels.label_floor`).

``within``   the session's own 70/30 split of whole strokes (four draws pooled);
``A -> B``   trained on all of session A, ``--test`` every run of B;
``LOSO B``   trained on the two other sessions, tested on B.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from jawgauge.importers.mrd import import_mrd
from jawgauge.io import write_json
from jawgauge.pipeline.train import train_recordings

ROOT = Path(__file__).resolve().parents[1]
SESSIONS = {
    "tool4 L_4": ("mrd-davinci-tool4-left", "mrd-davinci-tool4-left-4-grid"),
    "tool5 L_3": ("mrd-davinci-tool5-left-3",),
    "tool4 roll": ("mrd-davinci-tool4-left-roll-1",),
}
KINDS = (("B->N", "positive"), ("B->N", "negative"), ("N->B", "positive"), ("N->B", "negative"))
STROKE_SPLITS = 4


def mean_rate(r: dict) -> float:
    return float(np.nanmean([r[k][s] for k, s in KINDS]))


def fmt(r: dict) -> str:
    return " ".join(f"{100 * r[k][s]:5.1f}" for k, s in KINDS) + f"  {100 * mean_rate(r):5.1f}"


def pooled(rates: list) -> dict:
    return {k: {s: float(np.nanmean([r[k][s] for r in rates])) for s in ("positive", "negative")} for k in ("B->N", "N->B")}


def import_sessions(data: Path, work: Path) -> dict:
    out = {}
    for name, folders in SESSIONS.items():
        files = [f for folder in folders for f in sorted((data / folder).glob("*.TXT"))]
        if not files:
            raise SystemExit(f"no MRD files for {name} in {data}: give --data (the shared data folder)")
        out[name] = [import_mrd(f, work / f"{f.parent.name}-{f.stem}").path for f in files]
    return out


def table(sessions: dict, *, max_samples, features="default") -> dict:
    kw = {"max_samples": max_samples, "features": features}
    res = {}
    for a, runs in sessions.items():
        within = [train_recordings(runs, split="strokes", seed=seed, **kw).report for seed in range(STROKE_SPLITS)]
        res[f"within {a}"] = {"rates": pooled([w["error_rates"]["test"] for w in within]), "floor": within[0]["labels"]["floor"]}
        for b, held in sessions.items():
            if b == a:
                continue
            _, rep = train_recordings(runs, test_recordings=held, **kw)
            res[f"{a} -> {b}"] = {"rates": rep["error_rates"]["heldout"], "floor": rep["labels"]["heldout_floor"],
                                  "per_run": rep.get("heldout", {}).get("per_run")}
    for b, held in sessions.items():
        train = [p for a, runs in sessions.items() if a != b for p in runs]
        _, rep = train_recordings(train, test_recordings=held, **kw)
        res[f"LOSO {b}"] = {"rates": rep["error_rates"]["heldout"], "floor": rep["labels"]["heldout_floor"]}
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(ROOT / ".." / "shared" / "data"), help="the shared data folder (MRD sessions)")
    ap.add_argument("--max-samples", type=int, default=60_000, help="at most this many training samples (evenly thinned)")
    ap.add_argument("--features", default="default", help="the classifier's features: default, torque (adds load_take_up), auto")
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench-cross-") as tmp:
        sessions = import_sessions(Path(args.data), Path(tmp))
        res = table(sessions, max_samples=args.max_samples, features=args.features)
    print(f"Table 2 [%] (B->N pos, neg, N->B pos, neg, mean) | the labels' floor; jawgauge from {__import__('jawgauge').__file__}")
    for name, r in res.items():
        print(f"  {name:26s} {fmt(r['rates'])}   | floor {fmt(r['floor'])}")
    cross = [mean_rate(r["rates"]) for n, r in res.items() if "->" in n]
    worst, where = max((r["rates"][k][s], f"{n}, {k} {s}") for n, r in res.items() if "->" in n for k, s in KINDS)
    print(f"across sessions: mean of the four rates {100 * min(cross):.1f}-{100 * max(cross):.1f} % over the {len(cross)} pairings, worst single rate {100 * worst:.1f} %"
          f" ({where}) ({time.perf_counter() - t0:.0f} s)")
    if args.json:
        write_json(args.json, res)


if __name__ == "__main__":
    main()

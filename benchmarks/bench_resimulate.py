"""The diagnosis closes the loop in the simulator: re-simulated against measured, before and after.

For each recording: ``jawgauge diagnose`` finds the missing effects, then
``jawgauge simulate --like RECORDING --model diagnosis.json`` replays the
recording's motor angle through the plant (the clean instrument, the
diagnosis' rigid baseline) with those effects mapped onto the plant's own
parameters. Printed per recording, on the diagnosis' held-out cycles:

* the angle gap between the re-simulated and the measured jaw, before (the
  nominal simulator: the clean instrument alone) and after (with the
  effects), and the shrink;
* beside it, the diagnosis' own lumped model's gaps (rigid baseline and final
  model): an independent check that the plant reproduces what the diagnosis fitted.

Recordings: the built-in demo sample (``samples/seed_sine``, the simulated
seed instrument) and the shared real MRD bench runs (``../shared/data``,
imported with ``jawgauge import mrd``; skipped when absent).

Run: ``python benchmarks/bench_resimulate.py [--quick] [--json FILE]``
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from jawgauge.calibration.discrepancy import public
from jawgauge.importers.mrd import import_mrd
from jawgauge.io import write_json
from jawgauge.pipeline.demo import sample_path
from jawgauge.pipeline.diagnose import diagnose_recording
from jawgauge.pipeline.simulate import replay_gap, resimulate
from jawgauge.recording import load_recording

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
REAL = ("mrd-davinci-tool4-left", "mrd-davinci-tool5-left-3")


def recordings(tmp: Path, quick: bool):
    """``(name, recording)``: the demo sample, then the real runs imported into ``tmp``."""
    yield "demo samples/seed_sine", load_recording(sample_path())
    for folder in REAL:
        files = sorted((DATA / folder).glob("*.TXT"))
        for f in files[:1] if quick else files:
            out = tmp / f"{folder}-{f.stem}"
            import_mrd(f, out)
            yield f"{folder}/{f.name}", load_recording(out)


def one(name, rec) -> dict:
    t0 = time.perf_counter()
    diag = diagnose_recording(rec)
    nominal, _ = resimulate(rec, None)
    res, notes = resimulate(rec, diag["model"])
    before, after = replay_gap(rec, nominal)["angle_rms_deg"], replay_gap(rec, res)["angle_rms_deg"]
    return {"recording": name, "verdict": diag["verdict"], "found": [f["effect"] for f in public(diag)["found"]],
            "plant_effects": [str(e) for e in res.config.effects], "notes": notes,
            "resim_gap_before_deg": before, "resim_gap_after_deg": after, "resim_shrink": 1 - after / before,
            "lumped_gap_before_deg": diag["baseline_gap"]["angle_rms_deg"], "lumped_gap_after_deg": diag["final_gap"]["angle_rms_deg"],
            "lumped_shrink": 1 - diag["final_gap"]["angle_rms_deg"] / diag["baseline_gap"]["angle_rms_deg"],
            "seconds": time.perf_counter() - t0}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the demo and one real run per session")
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args(argv)
    rows = []
    print("held-out angle gap [deg]: re-simulated plant vs measured jaw (nominal -> with the diagnosis' effects), "
          "beside the diagnosis' lumped model (rigid -> final)")
    print(f"  {'recording':40s} {'verdict':17s} {'resim before':>12s} {'after':>7s} {'shrink':>7s}   {'lumped before':>13s} {'after':>7s} {'shrink':>7s}")
    with tempfile.TemporaryDirectory() as tmp:
        for name, rec in recordings(Path(tmp), args.quick):
            r = one(name, rec)
            rows.append(r)
            print(f"  {name:40s} {r['verdict']:17s} {r['resim_gap_before_deg']:12.4f} {r['resim_gap_after_deg']:7.4f} {100 * r['resim_shrink']:6.1f}%"
                  f"   {r['lumped_gap_before_deg']:13.4f} {r['lumped_gap_after_deg']:7.4f} {100 * r['lumped_shrink']:6.1f}%   ({', '.join(r['plant_effects'])})")
    real = [r for r in rows if not r["recording"].startswith("demo")]
    if real:
        print(f"real runs: re-simulated shrink {100 * min(r['resim_shrink'] for r in real):.1f}–{100 * max(r['resim_shrink'] for r in real):.1f} % "
              f"over {len(real)} runs; >= 75 % on {sum(r['resim_shrink'] >= 0.75 for r in real)}/{len(real)}")
    if args.json:
        write_json(args.json, rows)


if __name__ == "__main__":
    main()

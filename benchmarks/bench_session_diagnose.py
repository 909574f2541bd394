"""Session diagnosis on the shared MRD sessions, through the user's path (``jawgauge import mrd``, ``jawgauge diagnose REC...``).

Per session: the leave-one-run-out table (rigid baseline → session model, each run predicted from the others),
the plain play beside it (jaw = g·play(spindle, w) + c, w fitted on the other runs, g and c on the run as the
contract allows the session model), each run's verdict alone against the session's, each parameter against
torque and frequency (plots into ``--out``), and the wall time and peak memory of the session diagnosis against
the sum of its runs' single diagnoses (which the session runs too, on the same Dask workers).

Split: the dependence forms, the margin and the fit rate were chosen on tool 4 (``mrd-davinci-tool4-left`` +
``-4-grid``, session L_4); tool 5 (L_3) and the rolled wrist (L_Roll_1) are only reported.

    python benchmarks/bench_session_diagnose.py [--quick] [--out DIR] [--workers N]

``--quick``: tool 4's four runs of ``mrd-davinci-tool4-left`` instead of its 17.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
SESSIONS = {
    "tool4 L_4 (chosen on)": [DATA / "mrd-davinci-tool4-left", DATA / "mrd-davinci-tool4-left-4-grid"],
    "tool5 L_3 (reported)": [DATA / "mrd-davinci-tool5-left-3"],
    "tool4 roll (reported)": [DATA / "mrd-davinci-tool4-left-roll-1"],
}


def _jawgauge(*args) -> tuple[float, float, str]:
    """Run the CLI; (wall s, peak RSS MiB of the client process and its waited-for children, stdout)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "jawgauge", *map(str, args)], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"jawgauge {' '.join(map(str, args))} failed:\n{p.stderr}")
    return wall, max(before, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss) / 1024, p.stdout


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="benchmarks/out/session_diagnose")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--only", help="a substring of the session names to run")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    summary = {}
    for title, folders in SESSIONS.items():
        if args.only and args.only not in title:
            continue
        files = sorted(f for d in folders if d.is_dir() for f in d.glob("*.TXT"))
        if args.quick and title.startswith("tool4 L_4"):
            files = [f for f in files if f.parent.name == "mrd-davinci-tool4-left"]
        if len(files) < 3:
            print(f"{title}: skipped (the shared data is absent)")
            continue
        slug = title.split(" (")[0].replace(" ", "_")
        recs = []
        for f in files:
            rec = out / "recordings" / slug / f.stem
            if not (rec / "drive.csv").is_file():
                _jawgauge("import", "mrd", f, rec)
            recs.append(rec)
        dout = out / f"diagnose_{slug}"
        wall, rss, stdout = _jawgauge("diagnose", *recs, "--out", dout, "--workers", args.workers)
        doc = json.loads((dout / "diagnosis.json").read_text())
        batch = json.loads((dout / "runs" / "summary.json").read_text())
        ses = doc["session"]
        print(f"\n== {title}: {len(recs)} runs; session verdict {doc['verdict']}; model {ses['model']}")
        print(f"{'run':>5} {'Hz':>4} {'torque%':>7} {'|tau| Nm':>8}  {'rigid':>6} -> {'session':>7} {'ratio':>6}  {'plain play':>10}  alone")
        ratios = []
        for r in ses["runs"]:
            c = r["conditions"]
            b, a = r["gap_before"]["angle_rms_deg"], r["gap_after"]["angle_rms_deg"]
            pp = r["plain_play"]["angle_rms_deg"] if r.get("plain_play") else float("nan")
            ratios.append(a / b)
            print(f"{r['name']:>5} {c.get('sine_frequency_hz', float('nan')):>4.1f} {c.get('reaction_torque_percent', float('nan')):>7.0f} "
                  f"{c.get('load_torque_abs_mean_Nm', float('nan')):>8.3f}  {b:>6.3f} -> {a:>7.3f} {a / b:>6.1%}  {pp:>10.3f}  {r['verdict_alone']}")
        alone = [r["verdict_alone"] for r in ses["runs"]]
        loop = doc["verdict"] in ("backlash", "hysteresis")
        print(f"mean held-out gap: rigid {doc['baseline_gap']['angle_rms_deg']:.3f} -> session {doc['final_gap']['angle_rms_deg']:.3f} deg; "
              f"current {doc['baseline_gap']['current_rms_A']} -> {doc['final_gap']['current_rms_A']} A")
        print(f"worst run ratio {max(ratios):.1%} (target <= 50 %: {'met' if max(ratios) <= 0.5 else 'NOT met'}; goal <= 30 %: "
              f"{'met' if max(ratios) <= 0.3 else 'not met'}); verdict a direction-dependent loop: {'met' if loop else 'NOT met'}")
        print(f"verdicts alone: {', '.join(f'{v}x{alone.count(v)}' for v in sorted(set(map(str, alone))))}; session: {doc['verdict']}")
        singles = batch["work_seconds"]
        peak_single = max((w["peak_rss_MiB"] for w in batch["workers"].values()), default=float("nan"))
        print(f"wall time: session diagnosis {wall:.1f} s (with the single diagnoses on {args.workers} workers) against the sum of its runs' "
              f"single diagnoses {singles:.1f} s; peak memory: client {rss:.0f} MiB, a single-diagnosis worker {peak_single:.0f} MiB")
        # each parameter against torque and frequency
        params = ses["parameters"]
        if params:
            fig, axes = plt.subplots(len(params), 2, figsize=(10, 3.4 * len(params)), squeeze=False)
            for row, (key, p) in zip(axes, params.items()):
                for ax, var, label in ((row[0], "load_torque_abs_mean_Nm", "mean |load torque| [N·m]"), (row[1], "sine_frequency_hz", "sine frequency [Hz]")):
                    xs = [r["conditions"].get(var) for r in ses["runs"]]
                    ax.plot(xs, [p["per_run"][r["name"]]["alone"] for r in ses["runs"]], "o", label="fitted on the run alone")
                    ax.plot(xs, [p["per_run"][r["name"]]["session"] for r in ses["runs"]], "x", label=f"session model ({p['varies_with'] or 'constant'})")
                    ax.set_xlabel(label)
                    ax.set_ylabel(key)
                    ax.grid(alpha=0.3)
                    ax.legend(fontsize=7)
            fig.suptitle(f"{title}: {ses['model']}"[:110], fontsize=9)
            fig.tight_layout()
            fig.savefig(out / f"parameters_{slug}.png", dpi=90)
            plt.close(fig)
        summary[title] = {"runs": len(recs), "verdict": doc["verdict"], "model": ses["model"], "worst_ratio": max(ratios),
                          "mean_ratio": sum(ratios) / len(ratios), "wall_s": wall, "singles_work_s": singles, "client_peak_MiB": rss,
                          "single_worker_peak_MiB": peak_single, "verdicts_alone": alone}
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(f"\nwrote {out / 'summary.json'} and the parameter plots {out}/parameters_*.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

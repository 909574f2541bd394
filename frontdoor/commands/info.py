"""``jawgauge info RECORDING``: validate a recording and summarise it."""

from __future__ import annotations

import json

from ..recording import load_recording


def register(sub):
    p = sub.add_parser("info", help="validate a recording and summarise its streams, rates and clocks")
    p.add_argument("recording", help="recording folder (jawgauge-recording/1)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON only")
    p.set_defaults(func=run)


def run(args) -> int:
    rec = load_recording(args.recording)
    s = rec.summary()
    if args.json:
        print(json.dumps(s, indent=2))
        return 0
    print(f"{rec.path}: valid {s['format']}")
    for name, d in s["streams"].items():
        extra = ""
        if name == "frames":
            extra = f", source {d['source']}, {d['dropped_frames']} dropped"
        if name == "drive":
            extra = f", columns {', '.join(d['columns'])}"
        print(
            f"  {name:7s} {d['samples']:8d} samples  {d['rate_hz']:9.3f} Hz  {d['duration_s']:9.3f} s"
            f"  [{d['t_first_s']:.6f}, {d['t_last_s']:.6f}] s ({d['clock']} clock){extra}"
        )
    for clock, (a, b) in s["clocks"].items():
        print(f"  {clock} clock: {a:.6f} .. {b:.6f} s")
    streams = ", ".join(f"{k} {v['samples']}" for k, v in s["streams"].items())
    print(f"info: {rec.path.name}: {streams}; drive {s['streams']['drive']['duration_s']:.3f} s")
    return 0

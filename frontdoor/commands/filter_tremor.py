"""``jawgauge filter-tremor INPUT.csv --rate-hz F --out OUT.csv``: remove the 8–12 Hz physiological tremor from every column."""

from __future__ import annotations

from pathlib import Path

from ..io import InputError
from . import parse_band_hz

_EPILOG = """\
INPUT has a t_s column, uniform at --rate-hz, and any numeric columns; OUT has
the same columns, each filtered (t_s unchanged). --filter seed (default) is the
seed's second-order band-stop, designed as scipy.signal.butter(1, band,
"bandstop"): at 100 Hz its coefficients round to the seed's
b = (0.89, -1.45, 0.89), a = (1, -1.45, 0.78). Causal (as a live master would
run it) unless --zero-phase (forwards and backwards: no delay, offline only).
"""


def register(sub):
    p = sub.add_parser(
        "filter-tremor",
        help="remove the 8-12 Hz tremor from every column of a CSV (the seed's band-stop, causal or zero-phase)",
        description="Band-stop (or adaptively cancel) the physiological tremor in a uniformly sampled CSV.",
        epilog=_EPILOG,
    )
    p.add_argument("input", metavar="INPUT.csv", help="CSV with t_s and numeric columns")
    p.add_argument("--rate-hz", required=True, type=float, help="the sample rate of INPUT (the seed's master device: 100)")
    p.add_argument("--out", required=True, metavar="OUT.csv", help="output CSV (the input is never modified)")
    p.add_argument("--zero-phase", action="store_true", help="filter forwards and backwards (no delay; offline only)")
    p.add_argument("--filter", choices=("seed", "butterworth", "wflc"), default="seed",
                   help="seed: 2nd-order band-stop (default); butterworth: prototype order --order; wflc: adaptive canceller (causal)")
    p.add_argument("--order", type=int, default=4, help="prototype order of --filter butterworth (default 4: an 8th-order band-stop)")
    p.add_argument("--band-hz", default="8,12", metavar="LOW,HIGH", help="the band's -3 dB edges, Hz (default 8,12)")
    p.add_argument("--rrd", metavar="FILE", help="also write a Rerun recording of every column before and after")
    p.set_defaults(func=run)


def run(args) -> int:
    from jawgauge.pipeline.filter_tremor import filter_tremor_csv

    band = parse_band_hz(args.band_hz, "8,12")
    src, out = Path(args.input), Path(args.out)
    if out.resolve() == src.resolve():
        raise InputError(out, "the output would overwrite the input", "choose another --out (the input is never modified)")
    if out.is_dir():
        raise InputError(out, "--out is a folder", "give the output CSV's file name, e.g. --out filtered.csv")
    rrd = Path(args.rrd) if args.rrd else None
    run_ = filter_tremor_csv(src, out, rate_hz=args.rate_hz, method=args.filter, band_hz=band, order=args.order, zero_phase=args.zero_phase, rrd=rrd)
    print(f"filter-tremor: {src.name}: {run_.summary()} -> {out}")
    return 0

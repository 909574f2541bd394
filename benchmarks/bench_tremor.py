"""Tremor filter figures: the seed's band-stop (as printed and as designed) beside higher-order Butterworth
band-stops, their zero-phase forms and an adaptive canceller (WFLC-FLC).

A. Frequency response (100 Hz): attenuation at 8/10/12 Hz, the largest gain error below
   2 Hz, group delay at 0.5/1/2 Hz, the notch. Zero-phase forms square the magnitude and
   have no delay. The canceller is adaptive: its figures are measured in B.
B. Simulated master-hand motion (control.tremor.simulate_hand_motion, 60 s at 100 Hz):
   voluntary motion of 10 mm RMS below 1.5 Hz plus tremor of 0.3 mm RMS whose amplitude
   swings by +-60 % and whose frequency is fixed (8, 10, 12 Hz) or sweeps 8-12 Hz (over
   60 s or 20 s). "removed" = 1 - RMS of the output's 6-14 Hz content / the input's (after
   5 s); "delay" = the lag that best aligns the output's slow part with the voluntary
   motion; "err" = what remains of the slow part after that lag (um RMS). 3 seeds each.

Usage::

    python benchmarks/bench_tremor.py [--quick]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from jawgauge.control.tremor import (
    SEED_A,
    SEED_B,
    WFLC,
    butterworth_bandstop,
    filter_causal,
    filter_figures,
    filter_zero_phase,
    score_filter,
    seed_bandstop,
    simulate_hand_motion,
    tf2sos,
)

RATE = 100.0


def _lti():
    b, a = seed_bandstop(RATE)
    return [
        ("seed, as printed (b, a to 2 decimals)", tf2sos(SEED_B, SEED_A)),
        ("seed, designed: butter(1, [8, 12])", tf2sos(b, a)),
        ("butterworth order 2, 8-12 Hz", butterworth_bandstop(2, RATE)),
        ("butterworth order 4, 8-12 Hz", butterworth_bandstop(4, RATE)),
        ("butterworth order 2, 7-13 Hz", butterworth_bandstop(2, RATE, (7.0, 13.0))),
        ("butterworth order 4, 7-13 Hz", butterworth_bandstop(4, RATE, (7.0, 13.0))),
    ]


def print_response():
    print("\nA. frequency response at 100 Hz (causal; zero-phase: attenuation x 2, delay 0)")
    print(f"{'filter':40s} {'8 Hz':>7s} {'10 Hz':>7s} {'12 Hz':>7s} {'loss<2Hz':>9s} {'gd 0.5':>7s} {'gd 1':>7s} {'gd 2':>7s} {'notch':>7s}")
    print(f"{'':40s} {'dB':>7s} {'dB':>7s} {'dB':>7s} {'dB':>9s} {'ms':>7s} {'ms':>7s} {'ms':>7s} {'Hz':>7s}")
    for name, sos in _lti():
        f = filter_figures(sos, RATE)
        a, g = f.attenuation_db, f.group_delay_ms
        print(f"{name:40s} {a[8.0]:7.2f} {a[10.0]:7.2f} {a[12.0]:7.2f} {f.passband_loss_db:9.4f} {g[0.5]:7.2f} {g[1.0]:7.2f} {g[2.0]:7.2f} {f.notch_hz:7.2f}")


def print_hand(quick):
    seeds = 1 if quick else 3
    duration = 30.0 if quick else 60.0
    cases = [("8 Hz", (8.0, 8.0), 60.0), ("10 Hz", (10.0, 10.0), 60.0), ("12 Hz", (12.0, 12.0), 60.0),
             ("sweep 8-12 / 60 s", (8.0, 12.0), 60.0), ("sweep 8-12 / 20 s", (8.0, 12.0), 20.0)]
    methods = [(name, lambda x, s=sos: filter_causal(x, s)) for name, sos in _lti()[1:2] + _lti()[3:4] + _lti()[5:6]]
    methods += [("seed, designed, zero-phase (offline)", lambda x, s=_lti()[1][1]: filter_zero_phase(x, s)),
                ("WFLC-FLC canceller (causal)", lambda x: WFLC(RATE).filter(x))]
    print(f"\nB. simulated hand motion, tremor removed / delay added ({seeds} seed(s), {duration:.0f} s each)")
    print(f"{'filter':40s}" + "".join(f"{c[0]:>26s}" for c in cases))
    print(f"{'':40s}" + "".join(f"{'removed  delay   err':>26s}" for _ in cases))
    for name, run in methods:
        cells = []
        for _, band, period in cases:
            scores = [score_filter(m, run(m.position_m), rate_hz=RATE)
                      for m in (simulate_hand_motion(duration, RATE, seed=s, tremor_hz=band, frequency_period_s=period) for s in range(seeds))]
            rem = np.mean([s.tremor_removed for s in scores])
            dl = np.mean([s.delay_ms for s in scores])
            err = np.mean([s.voluntary_error_m for s in scores]) * 1e6
            cells.append(f"{100 * rem:7.1f}% {dl:6.1f}ms {err:5.1f}um")
        print(f"{name:40s}" + "".join(f"{c:>26s}" for c in cells))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one seed, 30 s records")
    args = ap.parse_args()
    t0 = time.perf_counter()
    print_response()
    print_hand(args.quick)
    print(f"\n({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()

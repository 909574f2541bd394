"""Hidden-effect sweep for ``jawgauge diagnose``: is the missing effect named right?

Each case simulates the clean instrument (control.plant, ``PlantConfig.clean``)
with one effect (or two, or none) at a magnitude from just above the noise to
large, on several motion profiles, adds a jaw sensor's white noise
(JAW_NOISE_DEG) and hands only the signals to the diagnosis.

Figures printed:

* confusion matrix (true effect → verdict), for the diagnosis and, side by
  side, a naive baseline selector run on the same fits (the candidate that
  shrinks the held-out gap most, no information criterion, no margin);
* per effect: the smallest magnitude named right (with every larger one right
  too), the noise-limited detection threshold (the magnitude at which the
  effect's signature, the rigid model's held-out gap above the noise, equals
  the noise: SNR = 1), and whether every case above 3× that threshold is named
  right;
* false alarms on clean recordings;
* two effects at once: both found;
* gap shrink: held-out RMS gap before/after in the channel the effect acts on.

Run: ``python benchmarks/bench_diagnose.py [--quick] [--json FILE]``
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections import Counter, defaultdict

import numpy as np

from jawgauge.calibration.discrepancy import diagnose_signals
from jawgauge.control.effects import EFFECT_NAMES, EFFECT_REGISTRY, Effect
from jawgauge.control.plant import PlantConfig, simulate_plant
from jawgauge.control.profiles import motion_profile
from jawgauge.progress import progress

JAW_NOISE_DEG = 0.005
DURATION_S = 10.0

# magnitudes from below the noise to large; cable_elasticity is weaker at a higher natural frequency
MAGNITUDES = {
    "backlash": [0.003, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0],
    "coulomb_friction": [0.001, 0.003, 0.01, 0.03, 0.1, 0.3],
    "cable_elasticity": [200.0, 100.0, 50.0, 20.0, 10.0, 5.0, 2.0],
    "time_delay": [1e-5, 3e-5, 1e-4, 3e-4, 1e-3, 1e-2, 5e-2],
    "hysteresis": [0.003, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0],
    "scale_error": [1 + 1e-5, 1 + 3e-5, 1 + 1e-4, 1 + 3e-4, 1 + 1e-3, 1 + 1e-2, 1.05],
}
PAIRS = [(("backlash", 2.0), ("coulomb_friction", 0.05)), (("time_delay", 0.01), ("coulomb_friction", 0.05)),
         (("scale_error", 1.02), ("backlash", 1.0)), (("hysteresis", 1.0), ("time_delay", 0.005))]
# two effects at once, magnitudes/profiles/seeds apart from PAIRS (chosen before any run): a hysteresis beside a delay or a
# Coulomb friction, where a backlash, its look-alike, must not be added beside it (#26 item 4)
HELD_OUT_PAIRS = [((("hysteresis", 3.0), ("time_delay", 0.02)), "sine", 1), ((("hysteresis", 0.3), ("time_delay", 0.002)), "uniform", 2),
                  ((("hysteresis", 1.0), ("time_delay", 0.01)), "accel", 3), ((("hysteresis", 2.0), ("time_delay", 0.005)), "variable", 4),
                  ((("coulomb_friction", 0.1), ("hysteresis", 3.0)), "sine", 1), ((("coulomb_friction", 0.02), ("hysteresis", 0.3)), "uniform", 2),
                  ((("coulomb_friction", 0.05), ("hysteresis", 1.0)), "accel", 3), ((("coulomb_friction", 0.2), ("hysteresis", 2.0)), "variable", 4)]
# a fresh set for checking a rule chosen on HELD_OUT_PAIRS (#26 item 4, j26c): the same pairs, each on the next profile of
# the cycle below and a seed 20 higher (chosen before any run)
_NEXT_PROFILE = {"sine": "uniform", "uniform": "accel", "accel": "variable", "variable": "sine"}
FRESH_PAIRS = [(pair, _NEXT_PROFILE[p], seed + 20) for pair, p, seed in HELD_OUT_PAIRS]
# the friction's cable stretch beside a hysteresis (j26c): Coulomb forces whose stretch on the clean instrument (0.354 deg/A)
# exceeds the 0.05 deg cap, and a hysteresis alone, where the stretch's wider range must not add a play beside it
STRETCH_CASES = [((("coulomb_friction", f), ("hysteresis", a)), p, 31 + i)
                 for i, (f, a, p) in enumerate([(0.15, 0.5, "sine"), (0.15, 3.0, "variable"), (0.3, 0.5, "variable"), (0.3, 3.0, "sine"),
                                                (0.15, 0.5, "accel"), (0.3, 3.0, "uniform")])]
STRETCH_CASES += [((("hysteresis", a),), p, 41 + i) for i, (a, p) in enumerate([(0.3, "uniform"), (3.0, "accel"), (1.0, "variable")])]
CHANNEL = {e: EFFECT_REGISTRY[e].channels[0] for e in EFFECT_NAMES}  # the channel each effect acts on most


def strength(effect: str, value: float) -> float:
    """A number that grows with the effect's size (1/f for the elasticity, |g−1| for the scale)."""
    if effect == "cable_elasticity":
        return 1.0 / value
    if effect == "scale_error":
        return abs(value - 1.0)
    return value


def simulate(effects, profile, seed):
    t, expected = motion_profile(profile, duration_s=DURATION_S)
    cfg = PlantConfig.clean(effects=tuple(Effect(n, v) for n, v in effects))
    r = simulate_plant(t, expected, cfg, rng=np.random.default_rng(seed))
    jaw = r.jaw_measured_deg + np.random.default_rng(seed + 7919).normal(0.0, JAW_NOISE_DEG, t.size)
    return r.t_s, r.motor_angle_deg, r.motor_current_A, r.t_s, jaw


def naive_verdict(diag) -> str:
    """Baseline selector: the candidate that removes most held-out residual variance, if any."""
    r0 = diag["candidates"][0] if diag["candidates"] else {}
    if not r0:
        return "none"
    best = max(r0, key=lambda n: r0[n]["noise_gain"])
    return best if r0[best]["noise_gain"] > 0 else "none"


def snr(diag) -> float:
    """Signature-to-noise of the rigid model's held-out gap, the larger of the two channels."""
    out = 0.0
    for ch, key in (("angle", "angle_rms_deg"), ("current", "current_rms_A")):
        g, s = diag["baseline_gap"][key], diag["noise"][f"{ch}_deg" if ch == "angle" else "current_A"]
        if g is not None and s:
            out = max(out, math.sqrt(max(g * g / (s * s) - 1.0, 0.0)))
    return out


def run_case(effects, profile, seed):
    t0 = time.perf_counter()
    d = diagnose_signals(*simulate(effects, profile, seed))
    return {
        "effects": [list(e) for e in effects], "profile": profile, "seed": seed,
        "verdict": d["verdict"], "found": [f["effect"] for f in d["found"]], "naive": naive_verdict(d), "snr": snr(d),
        "gaps": [(f["effect"], f["gap_before"], f["gap_after"]) for f in d["found"]],
        "baseline_gap": d["baseline_gap"], "final_gap": d["final_gap"], "seconds": time.perf_counter() - t0,
    }


def threshold(cases):
    """Magnitude at SNR = 1 by log-log interpolation of SNR against strength."""
    pts = sorted((strength(c["effects"][0][0], c["effects"][0][1]), c["snr"], c["effects"][0][1]) for c in cases)
    for (s0, r0, v0), (s1, r1, v1) in zip(pts, pts[1:]):
        if r0 < 1.0 <= r1 and r0 > 0:
            f = (math.log(1.0) - math.log(r0)) / (math.log(r1) - math.log(r0))
            return math.exp(math.log(s0) + f * (math.log(s1) - math.log(s0)))
        if r0 <= 0 < 1.0 <= r1:
            return s1
    return pts[0][0] if pts and pts[0][1] >= 1.0 else float("nan")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="one profile (sine), fewer magnitudes, fewer clean seeds")
    ap.add_argument("--json", help="write every case as JSON here")
    ap.add_argument("--set", choices=("sweep", "pairs", "fresh-pairs", "stretch", "all-pairs", "single15"), default="sweep",
                    help="sweep: the whole sweep (default); pairs: HELD_OUT_PAIRS, exactly the two effects named?; fresh-pairs: FRESH_PAIRS; stretch: STRETCH_CASES; all-pairs: "
                         "PAIRS on sine and uniform too; single15: each effect at its two largest magnitudes on the sine plus three clean seeds")
    args = ap.parse_args(argv)
    if args.set != "sweep":
        return small_sets(args.set, args.json)
    profiles = ["sine"] if args.quick else ["sine", "uniform", "mixed"]
    mags = {k: (v[::2] if args.quick else v) for k, v in MAGNITUDES.items()}
    clean_seeds = [0, 1] if args.quick else [0, 1, 2, 3]
    jobs = [(((e, m),), p, 11) for p in profiles for e, ms in mags.items() for m in ms]
    jobs += [((), p, s) for p in profiles for s in clean_seeds]
    jobs += [(pair, p, 5) for p in profiles[:2] for pair in (PAIRS[:2] if args.quick else PAIRS)]
    t0 = time.perf_counter()
    cases = [run_case(*j) for j in progress(jobs, desc="diagnose sweep")]
    wall = time.perf_counter() - t0

    # ---------------------------------------------------------------- confusion
    names = ["none"] + list(MAGNITUDES)
    singles = [c for c in cases if len(c["effects"]) <= 1]
    for label, key in (("diagnosis (held-out BIC + margin)", "verdict"), ("baseline: largest held-out gap shrink, no criterion", "naive")):
        conf = Counter((c["effects"][0][0] if c["effects"] else "none", c[key]) for c in singles)
        print(f"\nConfusion matrix, {label}: rows = hidden effect, columns = verdict")
        short = {n: n[:8] for n in names}
        print(f"{'':18s}" + "".join(f"{short[n]:>9s}" for n in names))
        for r in names:
            print(f"{r:18s}" + "".join(f"{conf.get((r, c), 0):9d}" for c in names))
        right = sum(v for (r, c), v in conf.items() if r == c)
        print(f"named right: {right}/{len(singles)}")

    # -------------------------------------------------------- per-effect limits
    print("\nPer effect and profile: smallest magnitude named right (all larger right too), "
          "noise-limited threshold (SNR = 1), all right above 3x threshold?  [baseline selector in brackets]")
    print(f"{'effect':18s}{'profile':9s}{'smallest right':>15s}{'threshold':>12s}{'>=3x all right':>16s}{'[baseline]':>12s}")
    target_ok = True
    for e in MAGNITUDES:
        for p in profiles:
            cs = sorted((c for c in singles if c["effects"] and c["effects"][0][0] == e and c["profile"] == p),
                        key=lambda c: strength(e, c["effects"][0][1]))
            smallest = None
            for c in reversed(cs):
                if c["verdict"] != e:
                    break
                smallest = c["effects"][0][1]
            thr = threshold(cs)
            above = [c for c in cs if math.isfinite(thr) and strength(e, c["effects"][0][1]) >= 3 * thr]
            ok = all(c["verdict"] == e for c in above)
            ok_naive = all(c["naive"] == e for c in above)
            target_ok &= ok
            # shown in the effect's own unit; the scale error as gain - 1
            thr_value = (1.0 / thr if e == "cable_elasticity" else thr) if math.isfinite(thr) else float("nan")
            sm = None if smallest is None else (smallest - 1.0 if e == "scale_error" else smallest)
            print(f"{e + (' (g-1)' if e == 'scale_error' else ''):18s}{p:9s}{(f'{sm:.4g}' if sm is not None else '-'):>15s}{thr_value:>12.4g}"
                  f"{('yes' if ok else 'NO') + f' ({len(above)})':>16s}{('yes' if ok_naive else 'no'):>12s}")

    clean = [c for c in cases if not c["effects"]]
    fa = sum(c["verdict"] != "none" for c in clean)
    fa_naive = sum(c["naive"] != "none" for c in clean)
    print(f"\nFalse alarms on clean recordings: {fa}/{len(clean)}  (baseline selector: {fa_naive}/{len(clean)})")
    pairs = [c for c in cases if len(c["effects"]) == 2]
    both = sum({e[0] for e in c["effects"]} <= set(c["found"]) for c in pairs)
    print(f"Two effects at once, both found: {both}/{len(pairs)}")
    for c in pairs:
        print(f"  {c['profile']:8s} {' + '.join(f'{n}={v:g}' for n, v in c['effects'])}: found {c['found']}")

    # ------------------------------------------------------------- gap shrink
    print("\nHeld-out gap shrink where named right (median over cases, channel the effect acts on)")
    shrink = defaultdict(list)
    for c in singles:
        if c["effects"] and c["verdict"] == c["effects"][0][0] and c["snr"] > 1:
            e = c["effects"][0][0]
            ch = "current_rms_A" if CHANNEL.get(e) == "current" else "angle_rms_deg"
            _, before, after = c["gaps"][0]
            shrink[e].append((before[ch], after[ch]))
    for e, v in shrink.items():
        b = np.array(v)
        unit = "A" if CHANNEL.get(e) == "current" else "deg"
        print(f"  {e:18s} {np.median(b[:, 0]):.4g} -> {np.median(b[:, 1]):.4g} {unit}  (median ratio {np.median(b[:, 1] / b[:, 0]):.3f}, n={len(v)})")
    print(f"\n{len(cases)} cases, {wall:.0f} s ({wall / len(cases):.1f} s per case); target (every case right above 3x threshold, "
          f"no false alarm): {'met' if target_ok and fa == 0 else 'NOT met'}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(cases, fh, indent=1)


def small_sets(which: str, json_path=None):
    """The two-effect pairs or the 15 single-run cases, one line each, and the count right."""
    if which == "fresh-pairs":
        jobs = list(FRESH_PAIRS)
    elif which == "stretch":
        jobs = list(STRETCH_CASES)
    elif which in ("pairs", "all-pairs"):
        jobs = list(HELD_OUT_PAIRS) + ([(pair, p, 5) for p in ("sine", "uniform") for pair in PAIRS] if which == "all-pairs" else [])
    else:
        jobs = [(((e, m),), "sine", 11) for e, ms in MAGNITUDES.items() for m in sorted(ms, key=lambda v: strength(e, v))[-2:]]
        jobs += [((), "sine", s) for s in (0, 1, 2)]
    cases = []
    for effects, profile, seed in jobs:
        c = run_case(effects, profile, seed)
        c["ok"] = sorted(c["found"]) == sorted(e for e, _ in effects) if which != "single15" else \
            c["verdict"] == (effects[0][0] if effects else "none")
        cases.append(c)
        what = " + ".join(f"{n}={v:g}" for n, v in effects) or "clean"
        print(f"  {profile:9s} seed {seed:2d} {what:42s} verdict {c['verdict']:17s} found {'+'.join(c['found']) or '-':40s} "
              f"{'ok' if c['ok'] else 'WRONG'}  {c['seconds']:.0f} s", flush=True)
    right = sum(c["ok"] for c in cases)
    if which != "single15":
        twins = sum({"backlash", "hysteresis"} <= set(c["found"]) or {"cable_elasticity", "time_delay"} <= set(c["found"]) for c in cases)
        print(f"two effects at once, exactly the two named: {right}/{len(cases)}; a look-alike beside its twin: {twins}")
    else:
        fa = sum(c["verdict"] != "none" for c in cases if not c["effects"])
        print(f"single-run cases named right: {right}/{len(cases)}; false alarms on clean runs: {fa}")
    if json_path:
        with open(json_path, "w") as fh:
            json.dump(cases, fh, indent=1)


if __name__ == "__main__":
    main()

"""Safety-zone figures: how far an operator pushing out of a zone gets, against K and C, and where the
sampled haptic loop starts a growing oscillation.

The operator (control.safety.Operator: 0.5 kg of hand and handle, held by the arm's 200 N/m
and 4 N s/m towards the intended position; assumed values) moves the intent 20 mm past the
boundary of a 50 mm spherical zone in 0.5 s (minimum jerk) and holds it there for 3 s. The
device samples the hand at the row's rate, estimates V by a backward difference, renders
F = -K P - C V and holds it until the next sample; the hand's dynamics are integrated
exactly between samples.

Side by side, per (rate, K, C):
  sim max / final   the simulated deepest and final (last 10 %) depth outside the zone, mm
  static            the springs in series: k_h d / (k_h + K), mm (the reference for "final")
  rho               the contact loop's spectral radius (its eigenvalues; < 1: oscillation dies)
  sim grows         the simulation's verdict: the oscillation has not died away at the end
  agree             sim grows == (rho >= 1)

Writes benchmarks/out/safety/safety.png (depth against K for several C at 100 Hz and
1 kHz, the stability map, a time trace) and safety.rrd (the zones and a push in Rerun).

Usage::

    python benchmarks/bench_safety.py [--quick]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from jawgauge.control.safety import LinearZone, Operator, SphericalZone, contact_spectral_radius, growing_oscillation, simulate_push
from jawgauge.io import atomic_write_bytes
from jawgauge.pipeline.figures import png_bytes, pyplot
from jawgauge.rerun_log import RunLog, spatial_blueprint
from jawgauge.pipeline.scene import log_moving_point, log_world, log_zone

OUT = Path(__file__).resolve().parent / "out" / "safety"
ZONE = SphericalZone((0.0, 0.0, 0.0), 0.05)
START, INTENT = (0.0, 0.0, 0.0), (0.07, 0.0, 0.0)
OP = Operator()


def sweep(rates, Ks, Cs):
    rows = []
    for rate in rates:
        for K in Ks:
            for C in Cs:
                r = simulate_push(ZONE, START, INTENT, stiffness_n_per_m=K, damping_n_s_per_m=C, operator=OP, rate_hz=rate)
                rho = contact_spectral_radius(K, C, operator=OP, rate_hz=rate)
                grows = growing_oscillation(r)
                static = 0.02 * OP.stiffness_n_per_m / (OP.stiffness_n_per_m + K)
                rows.append(dict(rate=rate, K=K, C=C, max=r.max_depth_m, final=r.final_depth_m, static=static, rho=rho, grows=grows, result=r))
    return rows


def print_rows(rows):
    print(f"{'rate':>6s} {'K N/m':>7s} {'C Ns/m':>7s} | {'sim max':>8s} {'final':>8s} {'static':>8s} | {'rho':>7s} {'sim grows':>10s} {'agree':>6s}")
    agree = n = 0
    for r in rows:
        ok = r["grows"] == (r["rho"] >= 1.0)
        agree += ok
        n += 1
        final = f"{r['final'] * 1e3:8.3f}" if r["final"] < 1 else f"{'diverged':>8s}"
        mx = f"{r['max'] * 1e3:8.3f}" if r["max"] < 1 else f"{'>1 m':>8s}"
        print(f"{r['rate']:6.0f} {r['K']:7.0f} {r['C']:7.1f} | {mx} {final} {r['static'] * 1e3:8.3f} | {r['rho']:7.4f} {str(r['grows']):>10s} {str(ok):>6s}")
    print(f"simulation and eigenvalues agree in {agree} of {n} cases")


def figure(rows, Ks, Cs, rates):
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4))
    for rate, style in zip(rates, ("-", "--")):
        for j, C in enumerate(Cs):
            sel = [r for r in rows if r["rate"] == rate and r["C"] == C]
            depth = [min(r["max"], 0.05) * 1e3 for r in sel]
            axes[0].plot([r["K"] for r in sel], depth, style, marker="o", color=f"C{j}", label=f"{rate:.0f} Hz, C={C:g}")
            bad = [r for r in sel if r["grows"]]
            axes[0].scatter([r["K"] for r in bad], [min(r["max"], 0.05) * 1e3 for r in bad], marker="x", s=60, color="k", zorder=3)
    axes[0].plot(Ks, [0.02 * OP.stiffness_n_per_m / (OP.stiffness_n_per_m + K) * 1e3 for K in Ks], ":", color="0.3", label="static k_h d/(k_h+K)")
    axes[0].set_xscale("log")
    axes[0].xaxis.set_minor_formatter(plt.NullFormatter())
    axes[0].set_xlabel("K [N/m]")
    axes[0].set_ylabel("deepest penetration [mm] (x: growing oscillation)")
    axes[0].legend(fontsize=6, ncol=2)
    Kg, Cg = np.geomspace(50, 20000, 60), np.linspace(0, 60, 61)
    for rate, ax in zip(rates, axes[1:2]):
        rho = np.array([[contact_spectral_radius(K, C, operator=OP, rate_hz=rate) for K in Kg] for C in Cg])
        cs = ax.contourf(Kg, Cg, np.clip(rho, 0.6, 1.2), levels=np.linspace(0.6, 1.2, 13), cmap="RdYlGn_r")
        ax.contour(Kg, Cg, rho, levels=[1.0], colors="k")
        for r in rows:
            if r["rate"] == rate:
                ax.scatter(r["K"], r["C"], marker="x" if r["grows"] else "o", color="k", s=30)
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(plt.NullFormatter())
        ax.set_xlabel("K [N/m]")
        ax.set_ylabel("C [N s/m]")
        ax.set_title(f"contact loop spectral radius at {rate:.0f} Hz (line: 1; x: sim grows)")
        fig.colorbar(cs, ax=ax)
    for r in rows:
        if r["rate"] == rates[0] and r["K"] in (Ks[len(Ks) // 2], Ks[-1]) and r["C"] == Cs[1]:
            axes[2].plot(r["result"].t_s, np.minimum(r["result"].depth_m, 0.05) * 1e3, label=f"{r['rate']:.0f} Hz K={r['K']:g} C={r['C']:g}")
    axes[2].set_xlabel("t [s]")
    axes[2].set_ylabel("depth outside the zone [mm]")
    axes[2].legend(fontsize=7)
    axes[2].set_title("a push through the boundary")
    return fig


def write_rrd(path):
    r = simulate_push(ZONE, START, INTENT, stiffness_n_per_m=1000.0, damping_n_s_per_m=10.0, operator=OP, rate_hz=1000.0)
    line = LinearZone((0.0, -0.05, 0.0), (0.0, 0.05, 0.0), tolerance_m=0.002)
    r2 = simulate_push(line, (0.0, 0.0, 0.0), (0.01, 0.03, 0.0), stiffness_n_per_m=1000.0, damping_n_s_per_m=10.0, operator=OP, rate_hz=1000.0)
    with RunLog(path, recording_name="safety zones", blueprint=spatial_blueprint()) as log:
        log_world(log, "camera")
        log_zone(log, "sphere", ZONE)
        log_zone(log, "line", line)
        log_moving_point(log, "hand", r.t_s, r.position_m, r.force_n)
        log_moving_point(log, "hand_on_line", r2.t_s, r2.position_m, r2.force_n)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a smaller sweep")
    args = ap.parse_args()
    t0 = time.perf_counter()
    rates = (100.0, 1000.0)
    Ks = (200.0, 1000.0, 5000.0) if args.quick else (100.0, 300.0, 1000.0, 2000.0, 5000.0, 20000.0)
    Cs = (0.0, 10.0) if args.quick else (0.0, 5.0, 10.0, 20.0, 50.0)
    rows = sweep(rates, Ks, Cs)
    print(f"operator {OP}, intent 20 mm past a 50 mm sphere")
    print_rows(rows)
    OUT.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(OUT / "safety.png", png_bytes(figure(rows, Ks, Cs, rates)))
    write_rrd(OUT / "safety.rrd")
    print(f"wrote {OUT / 'safety.png'} and {OUT / 'safety.rrd'} ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()

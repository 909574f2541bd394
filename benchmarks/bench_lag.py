"""Can motion content tell a transmission lag from a clock offset? The seed instrument's lag per frequency.

Sync from angles alone (``estimate_clock_sync``, angle method) reports a clock
offset equal to the true one plus the transmission's apparent lag. A lag that
depends on frequency could be told apart from an offset (which does not) by a
motion rich in frequencies. This prints, on the seed instrument, the apparent
lag of the true jaw behind the motor *on the drive clock itself* (identity
clock, so every microsecond is transmission lag), fitted by the same angle
method, for sine motions from 0.1 to 5 Hz and for the ``mixed`` profile;
beside it, the group delay of the instrument's jaw mode as a second-order lag
(natural frequency and damping from ``PlantConfig.effective_parameters``), an
independent prediction. The spread of the lag across the band is what a joint
lag/clock estimate would have to resolve; the target is ±50 µs.

Run: ``python benchmarks/bench_lag.py [--quick]``
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from jawgauge.calibration.timesync import estimate_clock_sync
from jawgauge.control.plant import PlantConfig, simulate_plant
from jawgauge.control.profiles import motion_profile


def apparent_lag_s(r) -> float:
    """The angle method's offset on the drive clock (frames = the true jaw at 100 Hz): minus the lag."""
    t, j = r.t_s[::10], r.jaw_angle_deg[::10]
    return -estimate_clock_sync(t, j, None, r.t_s, r.motor_angle_deg).offset_ref_s


def group_delay_s(f_hz: float, fn_hz: float, zeta: float) -> float:
    r = f_hz / fn_hz
    return math.atan2(2 * zeta * r, 1 - r * r) / (2 * math.pi * f_hz)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="three frequencies")
    args = ap.parse_args(argv)
    cfg = PlantConfig.seed_instrument()
    eff = cfg.effective_parameters()
    fn, zeta = eff["jaw_natural_hz"], eff["jaw_damping_ratio"]
    print(f"seed instrument: jaw mode {fn:.1f} Hz, damping ratio {zeta:.3f} (as one mass on the drive stiffness)")
    print(f"  {'motion':14s} {'apparent lag (fit) [us]':>24s} {'group delay (2nd order) [us]':>29s}")
    freqs = (0.2, 0.47, 2.0) if args.quick else (0.1, 0.2, 0.47, 1.0, 2.0, 5.0)
    lags = []
    for f in freqs:
        t, e = motion_profile("sine", duration_s=max(6.0, 6.0 / f), frequency_hz=f, amplitude_deg=30.0 if f < 2 else 10.0)
        lag = apparent_lag_s(simulate_plant(t, e, cfg, rng=np.random.default_rng(0)))
        lags.append(lag)
        print(f"  sine {f:5.2f} Hz   {1e6 * lag:24.1f} {1e6 * group_delay_s(f, fn, zeta):29.1f}")
    t, e = motion_profile("mixed", duration_s=40.0)
    lag = apparent_lag_s(simulate_plant(t, e, cfg, rng=np.random.default_rng(0)))
    print(f"  mixed          {1e6 * lag:24.1f}")
    print(f"spread of the lag over {freqs[0]:g}–{freqs[-1]:g} Hz: {1e6 * (max(lags) - min(lags)):.1f} us (target of a joint estimate: 50 us)")


if __name__ == "__main__":
    main()

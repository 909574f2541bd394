"""The closed-loop plant simulator (jawgauge.control.plant) and the motion profiles."""

from __future__ import annotations

import json

import numpy as np
import pytest

from jawgauge.control.effects import (
    Effect,
    bouc_wen,
    coulomb_current,
    delay_signal,
    parse_effect,
    play_operator,
    second_order_lag,
)
from jawgauge.control.evaluate import cycle_bounds_by_time, cycle_errors
from jawgauge.control.plant import PlantConfig, PlantResult, simulate_plant
from jawgauge.control.profiles import PROFILES, motion_profile
from jawgauge.io import InputError, ParameterError

F_SEED = 0.47  # Hz, the seed's sinusoid θe = 30 sin(2π·0.47 t)


def per_cycle_mae(r, frequency_hz=F_SEED):
    """MAE |θe − θa| of each whole cycle of 1/f s, without the first (the start from rest in mid-clearance)."""
    per = cycle_errors(r.t_s, r.expected_deg, r.t_s, r.jaw_angle_deg, cycle_bounds_by_time(r.t_s, frequency_hz))["per_cycle"]
    return np.array(per[1:])


def _sim(cfg, profile="sine", duration_s=8.0, seed=0, **kw):
    t, th = motion_profile(profile, duration_s=duration_s)
    return simulate_plant(t, th, cfg, rng=np.random.default_rng(seed), **kw)


@pytest.fixture(scope="module")
def seed_sine():
    return _sim(PlantConfig.seed_instrument(), duration_s=15.0)


@pytest.fixture(scope="module")
def clean_sine():
    return _sim(PlantConfig.clean())


def _rms(a):
    return float(np.sqrt(np.mean(np.square(a))))


# -------------------------------------------------------------------- profiles
@pytest.mark.parametrize("name", PROFILES)
def test_profiles_swing_back_and_forth_from_zero(name):
    t, th = motion_profile(name, duration_s=20.0)
    assert t.size == 20000 and t[1] - t[0] == pytest.approx(1e-3)
    assert abs(th[0]) < 1e-12
    assert th.max() == pytest.approx(30.0, abs=0.05) and th.min() == pytest.approx(-30.0, abs=0.05)
    v = np.diff(th) * 1000.0
    moving = v[np.abs(v) > 1e-6]
    reversals = np.count_nonzero(np.diff(np.sign(moving)))
    assert reversals == pytest.approx(2 * 20.0 * F_SEED, abs=2)  # two per cycle
    # continuous angle and speed (no jumps anywhere, mixed included): the largest
    # step is the fastest profile's speed times 1 ms, the largest speed change per
    # ms is the sharpest turn's deceleration times 1 ms (< 2 deg/s)
    assert np.abs(np.diff(th)).max() < 0.2
    assert np.abs(np.diff(v)).max() < 2.0


def test_profile_shapes_differ_as_named():
    t, sine = motion_profile("sine", duration_s=2.0 / F_SEED)
    np.testing.assert_allclose(sine, 30 * np.sin(2 * np.pi * F_SEED * t), atol=1e-9)
    _, uni = motion_profile("uniform", duration_s=2.0 / F_SEED)
    v = np.diff(uni) * 1000.0
    # constant speed over most of each sweep: 4·A·f, raised by 1/(1 − 0.05) because
    # the rounded turns (5 % of the period) would otherwise fall short of ±A
    assert np.mean(np.isclose(np.abs(v), 4 * 30 * F_SEED / 0.95, rtol=1e-6)) > 0.8
    _, acc = motion_profile("accel", duration_s=2.0 / F_SEED)
    a = np.diff(acc, 2) * 1e6
    # uniformly accelerated: |acceleration| = 32·A·f² almost everywhere
    assert np.mean(np.isclose(np.abs(a), 32 * 30 * F_SEED**2, rtol=1e-3)) > 0.95
    _, var = motion_profile("variable", duration_s=2.0 / F_SEED)
    av = np.diff(var, 2) * 1e6
    assert np.std(np.abs(av)) > 0.3 * np.mean(np.abs(av))  # acceleration varies
    with pytest.raises(ValueError, match="unknown profile"):
        motion_profile("zigzag", duration_s=1.0)


# ------------------------------------------------------- seed instrument, Fig. 6
def test_seed_mae_matches_paper(seed_sine):
    r = seed_sine
    mae = per_cycle_mae(r)
    assert mae.size >= 5
    # Seed: 3.441 deg per cycle without compensation. Only the clearance width
    # was set to meet it; MAE moves ~0.5 deg per degree of clearance, so ±0.15 deg
    # pins the clearance to ±0.3 deg. The cycles repeat (steady state): spread < 0.01 deg.
    assert mae.mean() == pytest.approx(3.441, abs=0.15)
    assert mae.std() < 0.01


def _reversal_windows(r):
    """Index ranges [motor reversal, next reversal) of the command."""
    v = np.gradient(r.command_deg)
    sgn = np.sign(v)
    rev = np.flatnonzero(np.diff(sgn) != 0) + 1
    return [(a, b, int(sgn[a + 5])) for a, b in zip(rev[:-1], rev[1:])]


@pytest.mark.parametrize("profile", PROFILES)
def test_stage_current_pattern_of_fig6(profile, seed_sine):
    r = seed_sine if profile == "sine" else _sim(PlantConfig.seed_instrument(), profile, duration_s=12.0)
    I = r.current_true_A
    Im = r.motor_current_A
    windows = _reversal_windows(r)
    assert len(windows) >= 10
    for a, b, d in windows:
        # the jaw stops within a few ticks of the command's reversal (the PID's lag)
        assert np.all(r.stage[a:a + 10] != d) and r.stage[a + 10] == 0
        a += 10
        # ... and moves until a few ticks before the next one (the motor crawls to its turn)
        b -= 10
        st = r.stage[a:b]
        # the window starts in stage 0 and ends in normal motion with the sign of the motion
        assert st[0] == 0 and st[-1] == d
        first_normal = a + int(np.flatnonzero(st == d)[0])
        assert np.all(r.stage[a:first_normal] == 0)
        assert np.all(r.stage[first_normal:b] == d)  # no flicker once moving
        back = slice(a, first_normal)
        eng = r.engaged[back]
        clear = np.flatnonzero(eng == 0)
        stretch = np.flatnonzero(eng == d)
        assert clear.size > 20 and stretch.size > 5
        assert clear[-1] < stretch[0]  # clearance first, cable stretch after it
        normal_level = np.median(np.abs(Im[first_normal + 50:b - 50]))
        # stage I (clearance): small current -- motor inertia and friction only
        assert np.median(np.abs(Im[a + clear])) < 0.3 * normal_level
        # stage II (stretch): the current rises steadily towards the breakaway level
        seg = d * I[a + stretch]
        assert seg[-1] > 0.8 * normal_level and seg[0] < 0.5 * normal_level
        assert np.corrcoef(np.arange(seg.size), seg)[0, 1] > 0.9
        # stage III (normal motion): current at the friction/inertia level, sign of motion
        assert np.sign(np.median(Im[first_normal + 50:b - 50])) == d


def test_stage_shares_and_definition(seed_sine):
    r = seed_sine
    shares = {s: float(np.mean(r.stage == s)) for s in (-1, 0, 1)}
    # the clearance + stretch take 5.8 + ~1.9 deg of motor travel at each reversal:
    # on the 30 deg sine that is ~20 % of the time in stage 0, the rest split evenly
    assert 0.15 < shares[0] < 0.30
    assert abs(shares[1] - shares[-1]) < 0.05
    # stage ±1 <=> the jaw moves that way; stage 0 <=> it stays (within a tick)
    dj = np.diff(r.jaw_angle_deg)
    st = r.stage[1:]
    assert np.all(dj[st == 1] >= 0) and np.all(dj[st == -1] <= 0)
    assert np.abs(dj[st == 0]).max() < 1e-3


@pytest.mark.parametrize("name", ("uniform", "accel", "variable", "mixed"))
def test_every_profile_shows_the_stages(name):
    r = _sim(PlantConfig.seed_instrument(), name, duration_s=10.0)
    st = r.stage.astype(int)
    n_rev = len(_reversal_windows(r)) + 1
    # one 0-interval and one normal interval per reversal: no flicker
    assert np.count_nonzero(np.diff(st)) == pytest.approx(2 * n_rev, abs=2)
    mae = per_cycle_mae(r)
    assert 3.0 < mae.mean() < 4.0


# ------------------------------------------------- clean instrument and effects
def test_clean_is_the_rigid_baseline(clean_sine):
    r = clean_sine
    assert not np.any(r.engaged)
    # jaw = motor: the stiff cable (120 N·m/rad) under the viscous load lags < 0.01 deg
    assert np.abs(r.jaw_angle_deg - r.motor_true_deg).max() < 0.01
    # current = a·θ̈m + b·θ̇m + c: residual at the noise level (sensor 5 mA + PID dither
    # from the encoder's 0.0056 deg steps, together < 15 mA rms)
    m = r.motor_true_deg
    from scipy.signal import savgol_filter

    v = savgol_filter(m, 51, 3, deriv=1, delta=1e-3)
    a = savgol_filter(m, 51, 3, deriv=2, delta=1e-3)
    X = np.c_[a, v, np.ones_like(v)][100:]
    y = r.motor_current_A[100:]
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    assert _rms(y - X @ coef) < 0.015
    assert coef[0] > 0 and coef[1] > 0


def test_backlash_is_a_play_operator(clean_sine):
    w = 2.5
    r = _sim(PlantConfig.clean([Effect("backlash", w)]))
    pred = play_operator(r.motor_angle_deg, w)
    # encoder steps (0.0056 deg) and the cable's stretch (< 0.01 deg) bound the fit
    assert _rms(r.jaw_angle_deg - pred) < 0.01
    assert _rms(r.jaw_angle_deg - r.motor_angle_deg) > 0.5  # and the effect is there
    # while disengaged the jaw's share of the current (its viscous load) is absent:
    # the drive carries only the motor, so |current| in the clearance is below the clean run's
    open_ = r.engaged == 0
    assert open_.mean() > 0.02
    assert np.mean(np.abs(r.current_true_A[open_])) <= np.mean(np.abs(clean_sine.current_true_A[open_])) + 0.002


def test_scale_error_scales_the_jaw():
    r = _sim(PlantConfig.clean([Effect("scale_error", 1.05)]))
    assert _rms(r.jaw_angle_deg - 1.05 * r.motor_angle_deg) < 0.01
    assert _rms(r.jaw_angle_deg - r.motor_angle_deg) > 0.5


def test_time_delay_delays_only_the_measured_jaw(clean_sine):
    d = 0.02
    r = _sim(PlantConfig.clean([Effect("time_delay", d)]))
    np.testing.assert_array_equal(r.jaw_angle_deg, clean_sine.jaw_angle_deg)  # truth untouched
    np.testing.assert_array_equal(r.motor_current_A, clean_sine.motor_current_A)  # current untouched
    np.testing.assert_array_equal(r.motor_angle_deg, clean_sine.motor_angle_deg)
    np.testing.assert_allclose(r.jaw_measured_deg, delay_signal(r.t_s, r.jaw_angle_deg, d), atol=1e-12)
    assert _rms(r.jaw_measured_deg - r.jaw_angle_deg) > 0.5


def test_coulomb_friction_adds_current_with_jaw_velocity_sign(clean_sine):
    F = 0.1
    r = _sim(PlantConfig.clean([Effect("coulomb_friction", F)]))
    dI = r.current_true_A - clean_sine.current_true_A
    vj = np.gradient(r.jaw_angle_deg, r.t_s)
    moving = np.abs(vj) > 5.0
    # away from reversals the current gains exactly ±F (the PID integral supplies it)
    np.testing.assert_allclose(np.median(dI[moving & (vj > 0)]), F, atol=0.005)
    np.testing.assert_allclose(np.median(dI[moving & (vj < 0)]), -F, atol=0.005)
    assert _rms(dI - coulomb_current(vj, F)) < 0.03  # the smoothed-sign operator, reversals included
    # angles nearly unchanged: cable stretch F·Ct·N / 120 N·m/rad = 0.018 deg
    assert np.abs(r.jaw_angle_deg - r.motor_true_deg).max() < 0.03


@pytest.mark.parametrize("fn", (1.5, 3.0, 10.0))
def test_cable_elasticity_is_a_second_order_lag(fn):
    cfg = PlantConfig.clean([Effect("cable_elasticity", fn)])
    r = _sim(cfg)
    assert cfg.effective_parameters()["jaw_natural_hz"] == pytest.approx(fn)
    assert cfg.effective_parameters()["jaw_damping_ratio"] == pytest.approx(cfg.elastic_damping_ratio)
    pred = second_order_lag(r.t_s, r.motor_true_deg, fn, cfg.elastic_damping_ratio)
    lag = r.jaw_angle_deg - r.motor_true_deg
    assert _rms(lag) > 0.5  # a real lag at 0.47 Hz ...
    assert _rms(r.jaw_angle_deg - pred) < 0.02 * _rms(lag)  # ... that the operator describes


def test_hysteresis_is_bouc_wen():
    a = 1.5
    cfg = PlantConfig.clean([Effect("hysteresis", a)])
    r = _sim(cfg)
    pred = bouc_wen(r.t_s, r.motor_angle_deg, a, shape=cfg.hysteresis_shape)
    assert _rms(r.jaw_angle_deg - pred) < 0.01
    assert _rms(r.jaw_angle_deg - r.motor_angle_deg) > 0.5 * a
    assert np.abs(r.jaw_angle_deg - r.motor_angle_deg).max() < a + 0.02
    assert np.all(r.stage[200:] != 0) or np.mean(r.stage == 0) < 0.01  # no dead band


def test_effects_combine(clean_sine):
    effs = [parse_effect("backlash=2"), parse_effect("scale_error=0.95"), parse_effect("time_delay=0.03")]
    r = _sim(PlantConfig.clean(effs))
    # the transmission order: clearance at the motor, then the ratio, then the sensor's delay
    pred = delay_signal(r.t_s, 0.95 * play_operator(r.motor_angle_deg, 2.0), 0.03)
    assert _rms(r.jaw_measured_deg - pred) < 0.01
    seeded = _sim(PlantConfig.seed_instrument(["coulomb_friction=0.05", "backlash=3"]), duration_s=6.0)
    base = _sim(PlantConfig.seed_instrument(["backlash=3"]), duration_s=6.0)
    moving = seeded.stage != 0
    assert np.median(np.abs(seeded.current_true_A[moving]) - np.abs(base.current_true_A[moving])) == pytest.approx(0.05, abs=0.01)


def test_backlash_effect_sets_the_seed_clearance():
    a = _sim(PlantConfig.seed_instrument(), duration_s=6.0)
    b = _sim(PlantConfig.seed_instrument([Effect("backlash", 2.0)]), duration_s=6.0)
    ma = per_cycle_mae(a).mean()
    mb = per_cycle_mae(b).mean()
    # the play's share of the lag is half its width: 3.8 deg less width -> ~1.9 deg less MAE
    assert ma - mb == pytest.approx((5.8 - 2.0) / 2, abs=0.3)


def test_invalid_effects_rejected():
    with pytest.raises(InputError, match="backlash=<width_deg>"):
        PlantConfig.clean(["gravity=1"])
    with pytest.raises(InputError, match="outside"):
        PlantConfig.seed_instrument(["time_delay=5"])
    with pytest.raises(ParameterError, match="effect backlash given twice"):  # the library's words; the CLI's --effect: test_simulate
        PlantConfig.clean(["backlash=1", "backlash=2"])
    with pytest.raises(ValueError, match="rate_hz"):
        t, th = motion_profile("sine", duration_s=1.0, rate_hz=500.0)
        simulate_plant(t, th, PlantConfig.clean(), rng=0)


# --------------------------------------------------- reproducibility and hooks
def test_reproducible_with_seed():
    a = _sim(PlantConfig.seed_instrument(), duration_s=3.0, seed=7)
    b = _sim(PlantConfig.seed_instrument(), duration_s=3.0, seed=7)
    c = _sim(PlantConfig.seed_instrument(), duration_s=3.0, seed=8)
    for f in ("motor_current_A", "jaw_angle_deg", "motor_angle_deg", "stage"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    assert not np.array_equal(a.motor_current_A, c.motor_current_A)
    # the sensor noise is not fed back: the truth does not depend on the seed
    np.testing.assert_array_equal(a.jaw_angle_deg, c.jaw_angle_deg)
    assert np.std(a.motor_current_A - a.current_true_A) == pytest.approx(0.005, rel=0.1)


class _OffsetController:
    def __init__(self, offset_deg):
        self.offset_deg = offset_deg
        self.calls = []
        self.resets = 0

    def reset(self):
        self.resets += 1
        self.calls = []

    def step(self, k, t_s, expected_deg, motor_angle_deg, motor_current_A):
        self.calls.append((k, t_s, expected_deg, motor_angle_deg, motor_current_A))
        return expected_deg + self.offset_deg


class _TruthWatcher(_OffsetController):
    def reset(self):
        super().reset()
        self.truth = []

    def step(self, k, *args):
        # the truth of the previous tick has arrived before this tick's step
        assert len(self.truth) == k
        return super().step(k, *args)

    def observe_truth(self, k, stage):
        self.truth.append((k, stage))


def test_controller_hook_called_each_tick_and_applied():
    ctrl = _OffsetController(2.0)
    r = _sim(PlantConfig.seed_instrument(), duration_s=3.0, controller=ctrl)
    assert ctrl.resets == 1
    assert [c[0] for c in ctrl.calls] == list(range(r.t_s.size))
    np.testing.assert_array_equal([c[1] for c in ctrl.calls], r.t_s)
    np.testing.assert_array_equal(r.command_deg, r.expected_deg + 2.0)
    # it sees the encoder at tick k and the latest current (tick k-1)
    np.testing.assert_array_equal([c[3] for c in ctrl.calls], r.motor_angle_deg)
    np.testing.assert_array_equal([c[4] for c in ctrl.calls][1:], r.motor_current_A[:-1])
    # and the command is applied: the motor follows θe + 2
    assert np.mean(r.motor_true_deg[500:] - r.expected_deg[500:]) == pytest.approx(2.0, abs=0.05)


def test_controller_observes_the_true_stage_one_tick_late():
    ctrl = _TruthWatcher(0.0)
    r = _sim(PlantConfig.seed_instrument(), duration_s=2.0, controller=ctrl)
    assert [k for k, _ in ctrl.truth] == list(range(r.t_s.size))
    np.testing.assert_array_equal([s for _, s in ctrl.truth], r.stage)
    # with a zero offset the controller changes nothing: same run as without it
    np.testing.assert_array_equal(r.jaw_angle_deg, _sim(PlantConfig.seed_instrument(), duration_s=2.0).jaw_angle_deg)


def test_config_round_trips_as_plain_data():
    cfg = PlantConfig.seed_instrument(["backlash=3", "time_delay=0.01"])
    d = json.loads(json.dumps(cfg.to_dict()))
    assert d["effects"] == [{"effect": "backlash", "width_deg": 3.0}, {"effect": "time_delay", "delay_s": 0.01}]
    assert PlantConfig.from_dict(d) == cfg
    assert cfg.nominal_ratio == pytest.approx(19 * 5 / 6)
    with pytest.raises(ValueError, match="unknown"):
        PlantConfig.from_dict({"warp": 1})


def test_result_fields():
    r = _sim(PlantConfig.seed_instrument(), duration_s=1.0)
    assert isinstance(r, PlantResult) and len(r) == 1000
    assert r.stage.dtype == np.int8 and set(np.unique(r.stage)) <= {-1, 0, 1}
    # encoder quantisation: whole counts of 360/(4096·N) deg
    q = 360.0 / (4096 * PlantConfig().nominal_ratio)
    np.testing.assert_allclose(r.motor_angle_deg / q, np.round(r.motor_angle_deg / q), atol=1e-6)
    assert np.abs(r.motor_angle_deg - r.motor_true_deg).max() <= q / 2 + 1e-9


def test_none_effect_is_the_clean_instrument():
    a = _sim(PlantConfig.clean(["none"]), duration_s=2.0)
    b = _sim(PlantConfig.clean(), duration_s=2.0)
    np.testing.assert_array_equal(a.jaw_angle_deg, b.jaw_angle_deg)
    np.testing.assert_array_equal(a.motor_current_A, b.motor_current_A)


def _varying_play(x, width):
    """A play operator whose width changes sample by sample (written apart from the plant)."""
    y = np.empty_like(x)
    yk = x[0]
    for k, (xk, wk) in enumerate(zip(x, width)):
        yk = min(max(yk, xk - wk / 2), xk + wk / 2)
        y[k] = yk
    return y


@pytest.mark.parametrize("drift", [{"clearance_growth_per_s": 0.3 / 6.0}, {"clearance_swing": 0.25, "clearance_swing_hz": 1 / 6.0}])
def test_play_that_drifts_follows_its_law(drift):
    from dataclasses import replace

    cfg = replace(PlantConfig.clean([Effect("backlash", 2.5)]), **drift)
    r = _sim(cfg, duration_s=6.0)
    expected_width = 2.5 * cfg.clearance_factor(r.t_s)
    assert np.allclose(r.clearance_deg, expected_width, atol=1e-9)
    assert np.ptp(r.clearance_deg) >= 0.29 * 2.5  # 30 % growth, or ±25 %, over the run
    # the jaw is the play operator of the drifting width (encoder steps and the stretch of a stiff cable bound it)
    assert _rms(r.jaw_angle_deg - _varying_play(r.motor_angle_deg, r.clearance_deg)) < 0.02
    # and not that of the constant start width
    assert _rms(r.jaw_angle_deg - play_operator(r.motor_angle_deg, 2.5)) > 0.05


def test_play_that_widens_with_load():
    base = _sim(PlantConfig.seed_instrument(), duration_s=6.0)
    r = _sim(PlantConfig(clearance_load_per_Nm=6.0), duration_s=6.0)
    assert np.all(base.clearance_deg == 5.8)
    # the key yields with the (low-passed) cable moment: wider while the cable pulls hard
    pulling = np.abs(r.cable_torque_Nm) > 0.03
    slack = np.abs(r.cable_torque_Nm) < 0.002
    assert r.clearance_deg[pulling].mean() > 5.8 * (1 + 6.0 * 0.02)
    assert r.clearance_deg[slack].mean() < r.clearance_deg[pulling].mean()
    assert r.clearance_deg.min() >= 5.8


def test_replay_imposes_the_motor_and_applies_the_transmission_order():
    from jawgauge.control.effects import TRANSMISSION_ORDER
    from jawgauge.control.plant import replay_plant

    t = np.arange(0, 8, 1e-3)
    m = 30 * np.sin(2 * np.pi * 0.47 * t) + 3 * np.sin(2 * np.pi * 1.9 * t)
    r = replay_plant(t, m, PlantConfig.clean(["scale_error=1.04", "hysteresis=1", "backlash=2"]), rng=0)
    assert np.array_equal(r.motor_angle_deg, m)
    # clearance at the motor, then Bouc–Wen, then the ratio: the order the diagnosis uses too
    assert TRANSMISSION_ORDER.index("backlash") < TRANSMISSION_ORDER.index("hysteresis") < TRANSMISSION_ORDER.index("scale_error")
    pred = 1.04 * bouc_wen(t, play_operator(m, 2.0), 1.0)
    other_order = bouc_wen(t, play_operator(1.04 * m, 2.0), 1.0)
    assert _rms(r.jaw_angle_deg - pred) < 0.005
    assert _rms(r.jaw_angle_deg - other_order) > 4 * _rms(r.jaw_angle_deg - pred)
    # the current is the imposed motion's inverse dynamics: on the clean instrument a·θ̈ + b·θ̇ (both > 0)
    clean = replay_plant(t, m, PlantConfig.clean(), rng=0)
    vel = np.gradient(m, t)
    X = np.column_stack([np.gradient(vel, t), vel])[100:-100]
    coef, *_ = np.linalg.lstsq(X, clean.current_true_A[100:-100], rcond=None)
    assert np.all(coef > 0)
    assert _rms(clean.current_true_A[100:-100] - X @ coef) < 0.02 * _rms(clean.current_true_A[100:-100])


def test_replay_of_a_simulated_run_gives_back_its_jaw():
    from jawgauge.control.plant import replay_plant

    cfg = PlantConfig.clean(["backlash=3", "cable_elasticity=8"])
    run = _sim(cfg, duration_s=6.0)
    r = replay_plant(run.t_s, run.motor_true_deg, cfg, rng=1)
    # an ideal drive imposing the same motor motion: the same jaw (the simulated drive's
    # torque ripple and the start centred in the play bound the difference)
    late = run.t_s > 1.0
    assert _rms((r.jaw_angle_deg - run.jaw_angle_deg)[late]) < 0.02

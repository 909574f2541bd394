"""Sliding-DFT current features: streaming equals batch, exact DFT, no drift."""

import numpy as np
import pytest
from sklearn.base import clone

from jawgauge.control.features import (
    FEATURE_NAMES,
    CurrentFeatures,
    FeatureConfig,
    PlayTracker,
    StreamingFeatures,
    batch_features,
    current_plays,
    reversal_state,
    turning_points,
)

EPS = np.finfo(float).eps


def _signals(n=6000, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    current = 0.15 * np.sign(np.sin(2 * np.pi * 0.8 * t)) + 0.05 * np.sin(2 * np.pi * 3 * t) + 0.01 * rng.standard_normal(n)
    motor = 30 * np.sin(2 * np.pi * 0.8 * t) + np.round(rng.standard_normal(n) * 2) * 0.004  # quantised encoder
    expected = 30 * np.sin(2 * np.pi * 0.8 * t)
    return current, motor, expected


def _tolerances(cfg, current, motor):
    """Rounding bounds: a window sum of N terms, then backward differences (÷ h·dt each)."""
    N, hd = cfg.window_n, cfg.diff_n / cfg.rate_hz
    base = 8 * N * EPS * np.max(np.abs(current))
    ang = 8 * EPS * np.max(np.abs(motor))
    hs = cfg.speed_n / cfg.rate_hz
    return np.array([base, 2 * base / hd, 4 * base / hd**2, 2 * ang / hd, 4 * ang / hd**2, 0.0, 0.0, 0.0, 2 * ang / hs, 0.0, 0.0])


@pytest.mark.parametrize("source", ["expected", "current", "motor"])
def test_streaming_equals_batch(source):
    cfg = FeatureConfig(reversal_source=source)
    cur, mot, exp = _signals()
    batch, direction = batch_features(cur, mot, exp, cfg)
    s = StreamingFeatures(cfg)
    rows, dirs = [], []
    for a, b, c in zip(cur, mot, exp):
        rows.append(s.update(a, b, c))
        dirs.append(s.direction)
    rows = np.array(rows)
    assert rows.shape == (len(cur), len(FEATURE_NAMES))
    err = np.max(np.abs(rows - batch), axis=0)
    assert np.all(err <= _tolerances(cfg, cur, mot)), err
    assert np.array_equal(np.array(dirs), direction)
    # and reset really restarts
    s.reset()
    again = np.array([s.update(a, b, c) for a, b, c in zip(cur[:500], mot[:500], exp[:500])])
    assert np.array_equal(again, rows[:500])


def test_f1_is_the_window_dft_at_bin_one():
    cfg = FeatureConfig(window_s=0.064)
    cur, mot, exp = _signals(n=3000, seed=3)
    f, _ = batch_features(cur, mot, exp, cfg)
    N = cfg.window_n
    for n in (N - 1, 1000, 2999):
        win = cur[n - N + 1 : n + 1]
        want = 2 * np.abs(np.fft.fft(win)[1]) / N
        assert f[n, 0] == pytest.approx(want, abs=8 * N * EPS * np.max(np.abs(cur)))


def test_no_rounding_error_survives_a_window():
    """A 1e6 A transient, then 5 minutes at 1 kHz: the running sum is re-anchored
    every window, so the end is exact to the rounding of one window of the
    present signal, not of the transient (the classic resonator keeps ~1e-10 of it)."""
    cfg = FeatureConfig()
    N = cfg.window_n
    rng = np.random.default_rng(5)
    n = 300_000
    cur = 0.1 * rng.standard_normal(n)
    cur[100:1100] += 1e6
    s = StreamingFeatures(cfg)
    for x in cur:
        s.update(x, 0.0, 0.0)
    row = s.update(0.0, 0.0, 0.0)
    win = np.append(cur, 0.0)[-N:]
    want = 2 * np.abs(np.fft.fft(win)[1]) / N
    assert row[0] == pytest.approx(want, abs=16 * N * EPS * 0.5)


def test_reversal_state_is_a_schmitt_trigger():
    i = np.array([0.0, 0.01, 0.05, 0.01, -0.01, -0.05, -0.01, 0.03])
    d, anchor = reversal_state(i, 0.02)
    assert d.tolist() == [0, 0, 1, 1, 1, -1, -1, 1]
    assert anchor.tolist() == [0, 0, 2, 2, 2, 5, 5, 7]


def test_theta_er_and_mr_are_relative_to_the_last_reversal():
    e = np.concatenate([np.linspace(0, 10, 11), np.linspace(9, 0, 10)])
    m = e - 1.0
    f, d = batch_features(np.zeros_like(e), m, e, FeatureConfig(window_s=0.005, diff_s=0.001))
    k = 11  # first sample of the falling stroke
    assert d[k] == -1 and d[k - 1] == 1
    assert f[k:, 5].tolist() == pytest.approx((e[k:] - e[k]).tolist())
    assert f[k:, 6].tolist() == pytest.approx((m[k:] - m[k]).tolist())


def test_motor_turning_points_set_the_direction_and_anchor_at_the_turn():
    # the motor stalls at its top for 300 samples, then turns: the turn is the
    # stall's last sample, known once the motor has come back the deadband
    up = np.linspace(0, 10, 101)
    m = np.concatenate([up, np.full(300, 10.0), 10 - up[1:]])
    f, d = batch_features(np.zeros_like(m), m, np.zeros_like(m), FeatureConfig(reversal_source="motor", motor_deadband_deg=0.25))
    turn, detect, dirs = turning_points(m, 0.25)
    assert turn.tolist() == [0, 400] and dirs.tolist() == [1, -1]
    k = detect[1]
    assert m[turn[1]] - m[k] > 0.25 and d[k] == -1 and d[k - 1] == 1
    # θmr and θmx count from the turn itself, not from the detection
    assert f[k, 6] == pytest.approx(m[k] - 10.0) and f[k, 7] == pytest.approx(m[k] - 10.0)


def test_travel_from_the_extreme_and_the_clipped_speed():
    # θe turns at sample 50, the motor follows 10 samples late: θmx counts from where it turned
    e = np.concatenate([np.linspace(0, 5, 51), np.linspace(4.9, 0, 50)])
    m = np.concatenate([np.zeros(10), e[:-10]])
    cfg = FeatureConfig(window_s=0.005, diff_s=0.001, speed_span_s=0.002, speed_clip_deg_per_s=50.0)
    f, d = batch_features(np.zeros_like(e), m, e, cfg)
    k0 = int(np.argmax(m))
    assert d[51] == -1 and f[51, 6] == pytest.approx(m[51] - m[51])
    assert np.all(f[51 : k0 + 1, 7] == 0.0)  # still overshooting upwards: nothing crossed yet
    assert f[-1, 7] == pytest.approx(m[-1] - m[k0])
    # s·θ̇m: 100 deg/s, clipped to 50; still going up while θe already points down, it reads negative
    assert f[30, 8] == pytest.approx(50.0) and f[55, 8] == pytest.approx(-50.0) and f[k0 + 5, 8] == pytest.approx(50.0)


def test_transformer_is_a_clonable_sklearn_estimator():
    cur, mot, exp = _signals(n=800)
    X = np.column_stack([cur, mot, exp])
    tr = clone(CurrentFeatures(window_s=0.05))
    out = tr.fit_transform(X)
    ref, d = batch_features(cur, mot, exp, FeatureConfig(window_s=0.05))
    assert np.array_equal(out, ref) and np.array_equal(tr.direction_, d)
    assert list(tr.get_feature_names_out()) == list(FEATURE_NAMES)
    with pytest.raises(ValueError):
        tr.transform(X[:, :2])


def _play_runs(scale, growth_per_s=0.0, duration_s=20.0):
    from dataclasses import replace

    from jawgauge.control.engagement import engagement_plays
    from jawgauge.control.plant import PlantConfig
    from jawgauge.pipeline.train import simulated_run

    seed = PlantConfig.seed_instrument()
    pc = replace(seed, clearance_deg=seed.clearance_deg * scale, clearance_growth_per_s=growth_per_s)
    r = simulated_run("sine", duration_s=duration_s, seed=5, plant_config=pc)
    cfg = FeatureConfig()
    F, d = batch_features(r.motor_current_A, r.motor_angle_deg, r.expected_deg, cfg)
    w, measured = current_plays(r.motor_current_A, F[:, 7], d, cfg, motor_angle_deg=r.motor_angle_deg)
    return w, measured, engagement_plays(r.motor_angle_deg, d, r.true_stage), F, d


@pytest.mark.parametrize("scale", [0.7, 1.0, 1.3])
def test_play_tracker_follows_the_clearance_without_the_jaw(scale):
    """The current's take-up of the load gives the play of a clearance ±30 % off the seed's,
    in a fixed ratio to the true engagement travel (the simulator's stage, never given to the tracker)."""
    w, measured, true_plays, _, _ = _play_runs(scale)
    # every finished stroke after the first gives a play (true_plays also counts the last, unfinished one)
    assert len(measured) >= len(true_plays) - 1, (len(measured), len(true_plays))
    ratio = np.median(measured) / np.median(true_plays)
    # the load rises as the cable stretches, before the jaw moves: the take-up reads ≈ 0.7 deg early
    assert 0.85 < ratio < 1.0, ratio
    assert abs(w[-1] - np.median(measured)) < 0.05 * np.median(measured)


def test_play_tracker_follows_a_growing_play():
    w, measured, true_plays, _, d = _play_runs(1.0, growth_per_s=0.3 / 20.0)
    # the clearance grows by 30 % over the run, 21 % from a quarter of it to its end: so does
    # the estimate, less the tracker's lag (the median of the last 5 strokes, ≈ 2 s here)
    assert w[-1] > 1.12 * w[len(w) // 4]
    assert 1.0 < true_plays[-1] / w[-1] < 1.12


def test_play_tracker_keeps_its_prior_without_a_take_up():
    """A current that never steps (here: constant) gives no play: the prior stays, θmx_rel = θmx / prior."""
    cfg = FeatureConfig(play_prior_deg=2.5)
    _, mot, exp = _signals()
    F, d = batch_features(np.full(len(mot), 0.1), mot, exp, cfg)
    assert np.allclose(F[:, 9], F[:, 7] / 2.5)
    tr = PlayTracker(prior_deg=2.5)
    assert tr.play_for(1) == tr.play_for(-1) == 2.5


def test_take_up_follows_the_spindle_torque_and_streams_as_batch():
    """``load_take_up`` from the spindle torque: streaming equals batch, and it reads the torque's slope per degree."""
    cfg = FeatureConfig(load_stream="spindle_torque")
    cur, mot, exp = _signals()
    # a torque that rises 40 mN·m/deg over the first 1.5° of each stroke, then stays flat (a cable taking up its play)
    F0, d = batch_features(cur, mot, exp, FeatureConfig())
    torque = np.where(np.abs(F0[:, 7]) < 1.5, 0.04 * np.abs(F0[:, 7]), 0.06) * np.where(d >= 0, 1, -1)
    batch, direction = batch_features(cur, mot, exp, cfg, spindle_torque_Nm=torque)
    s = StreamingFeatures(cfg)
    rows = np.array([s.update(a, b, c, t) for a, b, c, t in zip(cur, mot, exp, torque)])
    col = FEATURE_NAMES.index("load_take_up")
    assert np.array_equal(rows[:, col], batch[:, col])
    # inside the take-up and past it by more than the span's travel (≤ 150 deg/s · 20 ms = 3°):
    # tanh(40/5) ≈ 1 and tanh(0) = 0, up to the quantised encoder's jitter in Δθm
    x = np.abs(batch[:, 7])
    speed = batch[:, 8]
    inside, past = (x > 0.5) & (x < 1.2) & (speed > 2), (x > 1.5 + 3.5) & (speed > 2)
    assert inside.sum() > 100 and past.sum() > 1000
    assert np.median(batch[inside, col]) > 0.95
    assert np.max(np.abs(batch[past, col])) < 0.05
    # the current is not looked at for this column: another current gives the same column
    other, _ = batch_features(2 * cur + 0.3, mot, exp, cfg, spindle_torque_Nm=torque)
    assert np.array_equal(other[:, col], batch[:, col])


def test_take_up_from_the_torque_needs_the_torque():
    cur, mot, exp = _signals(500)
    cfg = FeatureConfig(load_stream="spindle_torque")
    with pytest.raises(ValueError, match="spindle_torque_Nm"):
        batch_features(cur, mot, exp, cfg)
    with pytest.raises(ValueError, match="spindle_torque_Nm"):
        StreamingFeatures(cfg).update(cur[0], mot[0], exp[0])
    with pytest.raises(ValueError, match="same clock"):
        batch_features(cur, mot, exp, cfg, spindle_torque_Nm=np.zeros(499))
    with pytest.raises(ValueError, match="load_stream"):
        FeatureConfig(load_stream="torque")


def test_play_tracker_load_observer_finds_a_take_up_the_current_hides():
    """A motor driven ever harder across the play spends as much current accelerating itself as it
    later spends on the load: the current rises through the crossing and reads a take-up far too
    early (or none); the load observer's residual steps at the play."""
    w, n1, load = 3.0, 80, 0.1  # play (deg), samples to cross it, load current (A)
    jerk = 6 * w / n1**3  # deg/sample³: the acceleration grows linearly across the play
    g = load / (jerk * n1)  # A per deg/sample²: the current at the contact equals the load's
    k = np.arange(600)
    v1 = 0.5 * jerk * n1**2
    travel = np.where(k < n1, jerk * k**3 / 6, w + v1 * (k - n1))
    current = np.where(k < n1, g * jerk * k, load)
    raw = PlayTracker(prior_deg=2.5)
    obs = PlayTracker(prior_deg=2.5, observer_n=4)
    base = 0.0
    for stroke in range(6):
        s = 1 if stroke % 2 == 0 else -1
        for tr_k, i_k in zip(travel, current):
            m = base + s * tr_k
            raw.update(s, s * tr_k, s * i_k, m)
            obs.update(s, s * tr_k, s * i_k, m)
        base += s * travel[-1]
    assert all(abs(p - w) > 1.0 for p in raw.measured), raw.measured
    assert len(obs.measured) == 4 and np.allclose(obs.measured, w, atol=0.3), obs.measured

"""Sliding-DFT current features: streaming equals batch, exact DFT, no drift."""

import numpy as np
import pytest
from sklearn.base import clone

from jawgauge.control.features import (
    FEATURE_NAMES,
    CurrentFeatures,
    FeatureConfig,
    StreamingFeatures,
    batch_features,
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
    return np.array([base, 2 * base / hd, 4 * base / hd**2, 2 * ang / hd, 4 * ang / hd**2, 0.0, 0.0, 0.0, 2 * ang / hs])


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

"""The effect vocabulary and its physics operators (jawgauge.control.effects)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from jawgauge.control.effects import (
    EFFECT_RANGES,
    EFFECTS,
    Effect,
    bouc_wen,
    coulomb_current,
    delay_signal,
    parse_effect,
    play_operator,
    scale_signal,
    second_order_lag,
)
from jawgauge.io import InputError


# ------------------------------------------------------------------ vocabulary
def test_vocabulary_matches_design():
    assert EFFECTS == {
        "backlash": "width_deg",
        "coulomb_friction": "current_A",
        "cable_elasticity": "natural_hz",
        "time_delay": "delay_s",
        "hysteresis": "amplitude_deg",
        "scale_error": "gain",
    }
    assert set(EFFECT_RANGES) == set(EFFECTS) | {"none"}


@pytest.mark.parametrize(
    "text, name, value",
    [("backlash=2.5", "backlash", 2.5), (" time_delay = 0.02 ", "time_delay", 0.02),
     ("coulomb_friction=0.1", "coulomb_friction", 0.1), ("cable_elasticity=3", "cable_elasticity", 3.0),
     ("hysteresis=1.5", "hysteresis", 1.5), ("scale_error=1.05", "scale_error", 1.05), ("none", "none", 0.0)],
)
def test_parse_effect(text, name, value):
    e = parse_effect(text)
    assert e == Effect(name, value)
    assert parse_effect(str(e)) == e  # round trip through its text form


@pytest.mark.parametrize(
    "text, words",
    [("friction=1", ["unknown effect", "backlash=<width_deg>", "none"]),
     ("backlash", ["no value", "backlash=<width_deg>"]),
     ("backlash=wide", ["not a number"]),
     ("backlash=-1", ["outside", "width_deg"]),
     ("scale_error=0", ["outside", "gain"]),
     ("time_delay=nan", ["outside"]),
     ("cable_elasticity=0", ["outside"])],
)
def test_parse_effect_rejects_with_fix(text, words):
    with pytest.raises(InputError) as exc:
        parse_effect(text)
    msg = str(exc.value)
    assert "Fix:" in msg
    for w in words:
        assert w in msg
    assert isinstance(exc.value, ValueError)


def test_effect_dataclass_validates():
    with pytest.raises(InputError):
        Effect("gravity", 1.0)
    with pytest.raises(InputError):
        Effect("hysteresis", 100.0)
    assert Effect("backlash", 0).value == 0.0


# ------------------------------------------------------------------- operators
def test_play_operator_hand_worked():
    # width 2 (half-width 1), starting centred: worked by hand from y = clip(y, x-1, x+1)
    x = [0, 1, 2, 3, 2, 1, 0, -1, -2, -1, 0]
    want = [0, 0, 1, 2, 2, 2, 1, 0, -1, -1, -1]
    assert play_operator(x, 2.0).tolist() == want
    # a given initial output is clipped into the band around x[0]
    assert play_operator([0, 0.5], 2.0, initial_deg=5.0).tolist() == [1.0, 1.0]
    assert play_operator(x, 0.0).tolist() == [float(v) for v in x]


def test_play_operator_loses_width_at_each_reversal():
    t = np.arange(0, 10, 1e-3)
    x = 30 * np.sin(2 * np.pi * 0.5 * t)
    y = play_operator(x, 4.0)
    # in steady state the output swings the input's range minus the width
    assert (y[2000:].max() - y[2000:].min()) == pytest.approx(60.0 - 4.0, abs=1e-3)
    with pytest.raises(ValueError):
        play_operator(x, -1.0)


def test_bouc_wen_saturates_without_dead_band():
    up = np.linspace(0.0, 40.0, 4001)
    x = np.r_[up, up[::-1][1:]]
    t = np.arange(x.size) * 1e-3
    a, shape = 2.0, 0.5
    y = bouc_wen(t, x, a, shape=shape)
    lag = x - y
    k_top = up.size - 1
    # saturates at the amplitude after a long sweep (exponential scale a/shape = 4 deg of travel)
    assert lag[k_top] == pytest.approx(a, abs=a * math.exp(-shape * 40.0 / a) + 1e-9)
    assert np.all(np.abs(lag) <= a + 1e-12)
    # no dead band: right after the reversal the output moves at slope 1 - shape
    slope = np.diff(y[k_top:k_top + 200]) / np.diff(x[k_top:k_top + 200])
    assert np.all(slope >= 1.0 - shape - 1e-9)
    assert slope[0] == pytest.approx(1.0 - shape, abs=1e-9)
    # saturated in the other direction at the end of the down sweep
    travel = 40.0 - a / shape  # the lag unloads linearly over a/shape, then loads
    assert lag[-1] == pytest.approx(-a, abs=a * math.exp(-shape * travel / a) + 1e-9)
    assert lag[-1] != pytest.approx(-a, abs=0.5 * a * math.exp(-shape * travel / a))


def test_bouc_wen_is_rate_independent():
    x = 20 * np.sin(np.linspace(0, 6 * np.pi, 3001))
    y1 = bouc_wen(np.arange(x.size) * 1e-3, x, 1.5)
    y2 = bouc_wen(np.arange(x.size) * 1e-2, x, 1.5)
    np.testing.assert_array_equal(y1, y2)
    # exact for piecewise-linear input: refining the sampling of a ramp does not change it
    coarse = bouc_wen(np.arange(3), np.array([0.0, 5.0, 10.0]), 1.0)
    fine = bouc_wen(np.arange(11), np.linspace(0, 10, 11), 1.0)
    assert coarse[-1] == pytest.approx(fine[-1], abs=1e-12)


@pytest.mark.parametrize("f_in", [0.47, 3.0, 8.0])
def test_second_order_lag_gain_and_phase(f_in):
    fn, zeta = 3.0, 0.4
    t = np.arange(0, 20, 1e-3)
    x = np.sin(2 * np.pi * f_in * t)
    y = second_order_lag(t, x, fn, zeta)
    # steady-state lock-in over whole cycles after t = 10 s (transient < exp(-zeta*wn*10) ~ 1e-33)
    n_cyc = math.floor((t[-1] - 10.0) * f_in)
    sel = (t >= 10.0) & (t < 10.0 + n_cyc / f_in)
    ref = np.exp(-2j * np.pi * f_in * t[sel])
    Y = 2 * np.mean(y[sel] * ref)
    X = 2 * np.mean(x[sel] * ref)
    H = Y / X
    w, wn = 2 * np.pi * f_in, 2 * np.pi * fn
    H_true = wn**2 / (wn**2 - w**2 + 2j * zeta * wn * w)
    assert abs(H) == pytest.approx(abs(H_true), rel=2e-3)
    assert np.angle(H) == pytest.approx(np.angle(H_true), abs=2e-3)


def test_second_order_lag_nonuniform_and_rest_start():
    rng = np.random.default_rng(3)
    t = np.r_[0.0, np.cumsum(rng.uniform(0.5e-3, 1.5e-3, 3999))]
    x = 5.0 + 0.0 * t
    np.testing.assert_allclose(second_order_lag(t, x, 2.0, 0.7), 5.0, atol=1e-12)  # at rest at x[0]
    tu = np.arange(0, 4, 1e-3)
    xu = np.sin(2 * np.pi * tu)
    yu = second_order_lag(tu, xu, 5.0, 0.5)
    yn = second_order_lag(t, np.sin(2 * np.pi * t), 5.0, 0.5)
    np.testing.assert_allclose(np.interp(t, tu, yu), yn, atol=2e-3)


def test_delay_signal_subsample_exact_on_ramp():
    t = np.arange(0, 1, 1e-3)
    x = 3.0 * t + 1.0
    d = 0.37e-3
    y = delay_signal(t, x, d)
    np.testing.assert_allclose(y[1:], 3.0 * (t[1:] - d) + 1.0, rtol=0, atol=1e-12)
    assert y[0] == x[0]  # before the first sample the first value is held
    np.testing.assert_array_equal(delay_signal(t, x, 0.0), x)


def test_coulomb_current_and_scale():
    v = np.array([-50.0, -1e-3, 0.0, 1e-3, 50.0])
    c = coulomb_current(v, 0.2, smooth_deg_s=1.0)
    assert c[0] == pytest.approx(-0.2) and c[-1] == pytest.approx(0.2)
    assert c[2] == 0.0 and abs(c[1]) < 1e-3
    np.testing.assert_allclose(scale_signal([1.0, -2.0], 1.1), [1.1, -2.2])

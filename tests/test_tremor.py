"""The tremor filter: the seed's coefficients from their design, its three forms, the canceller, and `jawgauge filter-tremor`."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from jawgauge.cli import main
from jawgauge.control.tremor import (
    SEED_A,
    SEED_B,
    WFLC,
    StreamingFilter,
    butterworth_bandstop,
    check_rate,
    filter_causal,
    filter_figures,
    filter_zero_phase,
    score_filter,
    seed_bandstop,
    simulate_hand_motion,
    tf2sos,
)
from jawgauge.io import InputError, ParameterError, read_csv_columns, write_csv


def _bilinear_bandstop(f1, f2, fs):
    """The band-stop of a first-order analogue prototype through the bilinear transform, written out by hand:
    pre-warped edges w_i = tan(pi f_i / fs), H(s) = (s^2 + w0^2) / (s^2 + B s + w0^2), s = (1 - z^-1)/(1 + z^-1)."""
    w1, w2 = math.tan(math.pi * f1 / fs), math.tan(math.pi * f2 / fs)
    w0sq, B = w1 * w2, w2 - w1
    b = np.array([1 + w0sq, 2 * (w0sq - 1), 1 + w0sq])
    a = np.array([1 + B + w0sq, 2 * (w0sq - 1), 1 - B + w0sq])
    return b / a[0], a / a[0]


def test_the_seed_coefficients_are_a_first_order_butterworth_bandstop_at_8_12_hz():
    b, a = seed_bandstop(100.0)
    assert np.round(b, 2).tolist() == list(SEED_B) and np.round(a, 2).tolist() == list(SEED_A)
    hb, ha = _bilinear_bandstop(8.0, 12.0, 100.0)
    assert np.allclose(b, hb, atol=1e-12) and np.allclose(a, ha, atol=1e-12)
    f = filter_figures(tf2sos(b, a), 100.0)
    # the -3 dB edges where they were put, the notch at the pre-warped geometric centre
    assert f.attenuation_db[8.0] == pytest.approx(10 * math.log10(2), abs=1e-9) and f.attenuation_db[12.0] == pytest.approx(10 * math.log10(2), abs=1e-9)
    f0 = 100.0 / math.pi * math.atan(math.sqrt(math.tan(math.pi * 0.08) * math.tan(math.pi * 0.12)))
    assert f.notch_hz == pytest.approx(f0, abs=1e-3)
    # group delay against scipy's own
    _, gd = signal.group_delay((b, a), w=[0.5, 1.0, 2.0], fs=100.0)
    assert [f.group_delay_ms[k] for k in (0.5, 1.0, 2.0)] == pytest.approx(list(gd * 10.0), rel=1e-4)
    # the printed (rounded) coefficients: their notch lies near 9.85 Hz, unit gain at 0 Hz
    fs = filter_figures(tf2sos(SEED_B, SEED_A), 100.0)
    assert fs.notch_hz == pytest.approx(100 / (2 * math.pi) * math.acos(1.45 / (2 * 0.89)), abs=2e-3)
    assert sum(SEED_B) / sum(SEED_A) == pytest.approx(1.0)


def test_streaming_causal_and_zero_phase_forms():
    rng = np.random.default_rng(0)
    x = np.cumsum(rng.normal(0, 1e-3, (500, 3)), axis=0) + [0.1, 0.2, 0.3]
    sos = tf2sos(*seed_bandstop(100.0))
    live = StreamingFilter(sos)
    one_by_one = np.array([live.step(row) for row in x])
    assert np.allclose(one_by_one, filter_causal(x, sos), atol=1e-14)
    b, a = seed_bandstop(100.0)
    zi = signal.lfilter_zi(b, a) * x[0, 0]
    assert np.allclose(filter_causal(x[:, 0], sos), signal.lfilter(b, a, x[:, 0], zi=zi)[0], atol=1e-12)
    # zero phase: a 1 Hz sine comes out where it went in, the causal one 7 ms late (its group delay)
    t = np.arange(0, 20, 0.01)
    s = np.sin(2 * np.pi * 1.0 * t)
    mid = slice(500, 1500)
    assert np.abs(filter_zero_phase(s, sos) - s)[mid].max() < 2e-3
    lag = filter_figures(sos, 100.0).group_delay_ms[1.0] * 1e-3
    assert np.abs(filter_causal(s, sos) - np.sin(2 * np.pi * (t - lag)))[mid].max() < 2e-3


def test_butterworth_order_and_the_canceller_on_simulated_hand_motion():
    m = simulate_hand_motion(40.0, 100.0, seed=3, tremor_hz=(8.0, 12.0), frequency_period_s=40.0)
    seed = score_filter(m, filter_causal(m.position_m, tf2sos(*seed_bandstop(100.0))), rate_hz=100.0)
    b4 = score_filter(m, filter_causal(m.position_m, butterworth_bandstop(4, 100.0, (7.0, 13.0))), rate_hz=100.0)
    wflc = score_filter(m, WFLC(100.0).filter(m.position_m), rate_hz=100.0)
    # the seed's filter passes its band edges at -3 dB: a tremor sweeping 8-12 Hz is only partly removed
    assert 0.3 < seed.tremor_removed < 0.7 and seed.delay_ms == pytest.approx(7.0, abs=1.0)
    assert b4.tremor_removed > 0.8 and b4.delay_ms > 2 * seed.delay_ms
    assert wflc.tremor_removed > 0.85 and abs(wflc.delay_ms) <= 1.0
    with pytest.raises(InputError, match="Nyquist"):
        WFLC(20.0)


def test_a_rate_the_filter_cannot_serve():
    with pytest.raises(InputError, match="Nyquist frequency is 10 Hz"):
        check_rate(20.0)
    with pytest.raises(ParameterError, match="rate_hz nan is not a positive sample rate"):
        check_rate(float("nan"))
    assert check_rate(25.0) == 25.0


def _hand_csv(path, rate=100.0, seconds=6.0, **extra):
    t = np.arange(0, seconds, 1 / rate)
    cols = {"t_s": t, "x_m": 0.01 * np.sin(2 * np.pi * 0.4 * t) + 5e-4 * np.sin(2 * np.pi * 9.8 * t), "y_m": 0.002 * np.cos(2 * np.pi * 0.2 * t)}
    cols.update(extra)
    write_csv(path, cols, {"t_s": "%.6f"})
    return t


_DELAY_MS = {"seed": filter_figures(tf2sos(*seed_bandstop(100.0)), 100.0).group_delay_ms[0.5],
             "butterworth": filter_figures(butterworth_bandstop(2, 100.0), 100.0).group_delay_ms[0.5]}


@pytest.mark.parametrize("extra, delay_ms", [([], _DELAY_MS["seed"]), (["--zero-phase"], 0.0), (["--filter", "butterworth", "--order", "2"], _DELAY_MS["butterworth"]),
                                             (["--filter", "wflc"], 0.0)])
def test_filter_tremor_cli(tmp_path, extra, delay_ms):
    t = _hand_csv(tmp_path / "hand.csv")
    out = tmp_path / "out.csv"
    assert main(["filter-tremor", str(tmp_path / "hand.csv"), "--rate-hz", "100", "--out", str(out)] + extra) == 0
    assert out.read_text().splitlines()[0] == "t_s,x_m,y_m"
    got = read_csv_columns(out, ["t_s", "x_m", "y_m"])
    assert np.allclose(got["t_s"], t, atol=1e-12)
    slow = 0.01 * np.sin(2 * np.pi * 0.4 * t)
    mid = (t > 3) & (t < 5)  # after the causal start, before the zero-phase end
    # the 9.8 Hz tone (0.5 mm) is gone to a tenth, the slow motion kept but for the filter's own delay
    assert np.abs(got["x_m"] - slow)[mid].max() < 0.01 * 2 * np.pi * 0.4 * delay_ms * 1e-3 + 5e-5


def test_filter_tremor_bad_inputs(tmp_path, capsys):
    _hand_csv(tmp_path / "hand.csv")
    args = ["--out", str(tmp_path / "o.csv")]
    assert main(["filter-tremor", str(tmp_path / "hand.csv"), "--rate-hz", "20"] + args) == 2
    assert "cannot serve a band-stop at 8-12 Hz" in capsys.readouterr().err
    assert main(["filter-tremor", str(tmp_path / "hand.csv"), "--rate-hz", "50"] + args) == 2
    assert "pass --rate-hz 100" in capsys.readouterr().err
    gap = tmp_path / "gap.csv"
    lines = (tmp_path / "hand.csv").read_text().splitlines()
    gap.write_text("\n".join(lines[:100] + lines[101:]) + "\n")
    assert main(["filter-tremor", str(gap), "--rate-hz", "100"] + args) == 2
    assert "gap.csv, line 101: t_s steps by 0.02 s" in capsys.readouterr().err
    assert main(["filter-tremor", str(tmp_path / "hand.csv"), "--rate-hz", "100", "--filter", "wflc", "--zero-phase"] + args) == 2
    ms = tmp_path / "ms.csv"
    ms.write_text("t_ms,x_m\n0,1\n10,2\n")
    assert main(["filter-tremor", str(ms), "--rate-hz", "100"] + args) == 2
    assert "unit 'ms'" in capsys.readouterr().err
    assert main(["filter-tremor", str(tmp_path / "hand.csv"), "--rate-hz", "100", "--band-hz", "12"] + args) == 2
    assert main(["filter-tremor", str(tmp_path / "hand.csv"), "--rate-hz", "100", "--out", str(tmp_path / "hand.csv")]) == 2
    assert not (tmp_path / "o.csv").exists()

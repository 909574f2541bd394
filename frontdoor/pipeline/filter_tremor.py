"""The filter-tremor step: a CSV with ``t_s`` and numeric columns → each column with the tremor removed.

The filters are :mod:`jawgauge.control.tremor`'s: ``seed`` (the seed's
second-order band-stop, designed as ``butter(1, band, "bandstop")``),
``butterworth`` (a band-stop of prototype order ``order``) or ``wflc`` (the
adaptive WFLC-FLC canceller, one per column, causal only). Causal unless
``zero_phase``. The samples must be uniform at ``rate_hz``: an IIR filter's
frequencies are in samples, so a gap, a jitter or another rate would move the
notch; such input is refused with the line where it happens.

Examples
--------
>>> import tempfile, pathlib
>>> from jawgauge.io import read_csv_columns, write_csv
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> t = np.arange(0, 10, 0.01)
>>> _ = write_csv(d / "hand.csv", {"t_s": t, "x_m": 0.01 * np.sin(2 * np.pi * 0.5 * t) + 1e-3 * np.sin(2 * np.pi * 9.82 * t)})
>>> run = filter_tremor_csv(d / "hand.csv", d / "out.csv", rate_hz=100.0, zero_phase=True)
>>> out = read_csv_columns(d / "out.csv", ["t_s", "x_m"])
>>> bool(np.abs(out["x_m"] - 0.01 * np.sin(2 * np.pi * 0.5 * t))[200:-200].max() < 2e-5)   # the 9.82 Hz notch removes the tone
True
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..control.tremor import WFLC, butterworth_bandstop, check_rate, filter_causal, filter_figures, filter_zero_phase, seed_bandstop, tf2sos
from ..io import InputError, check_rows, csv_header, read_csv_columns, write_csv
from ..rerun_log import TREMOR, as_times, open_run_log, path_safe, run_logger, spatial_blueprint

__all__ = ["FILTERS", "FilterRun", "filter_tremor_csv", "check_uniform_rate", "log_filter_series"]

FILTERS = ("seed", "butterworth", "wflc")


@dataclass(frozen=True)
class FilterRun:
    """What was filtered: rows, the columns, the filter and (LTI filters) its figures."""

    n_rows: int
    columns: tuple[str, ...]
    filter: str
    zero_phase: bool
    figures: object | None

    def summary(self) -> str:
        text = f"{self.n_rows} rows, {len(self.columns)} column(s) {', '.join(self.columns)}, {self.filter}{' zero-phase' if self.zero_phase else ' causal'}"
        f = self.figures
        if f is not None:
            twice = 2.0 if self.zero_phase else 1.0  # forwards and backwards: the magnitude squared
            att = ", ".join(f"{twice * v:.1f} dB at {k:g} Hz" for k, v in f.attenuation_db.items())
            delay = 0.0 if self.zero_phase else f.group_delay_ms[1.0]
            text += f" ({att}; delay {delay:.1f} ms at 1 Hz)"
        return text


def check_uniform_rate(path, t_s: np.ndarray, rate_hz: float) -> None:
    """Refuse times that are not uniform at ``rate_hz`` (the step within ±25 %, their median within 1 %), naming the line."""
    step = 1.0 / rate_hz
    if len(t_s) < 2:
        raise InputError(path, "one sample cannot be filtered", "give a record of many samples", line=2)
    dt = np.diff(t_s)
    med = float(np.median(dt))
    if abs(med - step) > 0.01 * step:
        raise InputError(path, f"t_s steps by {med:.6g} s ({1.0 / med:.4g} Hz) but --rate-hz {rate_hz:g} means {step:.6g} s",
                         f"pass --rate-hz {1.0 / med:.4g}, the rate the samples were taken at", line=3)
    bad = np.concatenate([[False], np.abs(dt - step) > 0.25 * step])
    check_rows(path, bad, lambda i: f"t_s steps by {dt[i - 1]:.6g} s here where {rate_hz:g} Hz means {step:.6g} s (a gap or jitter)",
               "resample the record to a uniform rate first (an IIR filter counts in samples)")


def _filter_columns(x: np.ndarray, method: str, rate_hz: float, band_hz, order: int, zero_phase: bool):
    """The filtered columns (N, k) and the LTI filter's figures (None for the canceller)."""
    if method == "wflc":
        if zero_phase:
            raise InputError(None, "--zero-phase does not apply to the adaptive canceller (it runs forwards, sample by sample)",
                             "drop --zero-phase, or use --filter seed or butterworth")
        return np.column_stack([WFLC(rate_hz, band_hz=(band_hz[0] - 2.0, band_hz[1] + 2.0)).filter(col) for col in x.T]), None
    if method == "seed":
        sos = tf2sos(*seed_bandstop(rate_hz, band_hz))
    elif method == "butterworth":
        sos = butterworth_bandstop(order, rate_hz, band_hz)
    else:
        raise InputError(None, f"unknown filter {method!r}", f"choose one of {', '.join(FILTERS)}")
    y = filter_zero_phase(x, sos) if zero_phase else filter_causal(x, sos)
    return y, filter_figures(sos, rate_hz)


def filter_tremor_csv(input_path, out_path, *, rate_hz: float, method: str = "seed", band_hz=(8.0, 12.0), order: int = 4,
                      zero_phase: bool = False, rrd=None) -> FilterRun:
    """Filter every column but ``t_s`` of ``input_path``; write ``out_path`` with the same columns (whole or not at all)."""
    path = Path(input_path)
    check_rate(rate_hz, band_hz)
    header = csv_header(path, ("t_s", "x_m", "..."))
    data = [h for h in header if h != "t_s"]
    cols = read_csv_columns(path, ["t_s"] + data, increasing="t_s")  # a 't_ms' is refused here with its unit named
    if not data:
        raise InputError(path, "there is no column to filter besides t_s", "add the numeric columns to filter (e.g. x_m, y_m, z_m)", line=1)
    t = cols["t_s"]
    check_uniform_rate(path, t, rate_hz)
    x = np.column_stack([cols[c] for c in data])
    y, figures = _filter_columns(x, method, float(rate_hz), band_hz, order, zero_phase)
    out = {c: (t if c == "t_s" else y[:, data.index(c)]) for c in header}
    write_csv(out_path, out, {"t_s": "%.15g"})
    if rrd is not None:
        with open_run_log(rrd, recording_name=f"filter-tremor {path.name}", blueprint=spatial_blueprint()) as log:
            for k, c in enumerate(data):
                log_filter_series(log, c, t, x[:, k], y[:, k])
    return FilterRun(len(t), tuple(data), method, bool(zero_phase), figures)


@run_logger
def log_filter_series(log, column: str, t_s, input_values, output_values) -> None:
    """A tremor filter's input and output of one column, ``tremor/<column>/input|output`` (the column's name made path-safe)."""
    t = as_times(t_s, "log_filter_series")
    entity = path_safe(column, "column")
    for which, values, color in (("input", input_values, (150, 150, 150)), ("output", output_values, (230, 85, 13))):
        log.log_series(f"{TREMOR}/{entity}/{which}", t, values, name=f"{column} {which}", color=color, what=f"{column} {which}")

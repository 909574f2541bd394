"""Import an MRD da Vinci tool bench file into a ``jawgauge-recording/1`` folder.

The MRD lab's da Vinci tool bench (``MRDLab/mis-tool-characterization``,
ODbL/DbCL; see ``../shared/data/README.md``): spindle encoder, motor current,
trajectory target and a jaw encoder at 1 kHz. The spindle→jaw ratio is not in
the file: it is estimated from the data (:func:`jawgauge.calibration.transmission.estimate_transmission`)
and recorded in meta.json. Start-up transients (the jaw rings while the spindle
still stands, when the load motor's torque is switched on) are detected,
reported in meta.json ``glitches`` and, by default, trimmed — said so in
meta.json ``trimmed`` and in the summary.

The command θe (``command_deg``) is the trajectory target (column 10) when
it moves. Some sessions store it as all zeros (tool 5, ``Tool_5_Maryland_L_3``):
then the bench's sine is rebuilt from the header (:func:`header_sine_target`)
and checked against the spindle's motion, or, where the header names none, the
spindle angle itself stands in; either is a warning and is said in meta.json
``command_source``. Nothing is left constant without a word: a constant θe
gives no motor direction to train or evaluate on.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from jawgauge.calibration.transmission import Transmission, estimate_transmission
from jawgauge.io import InputError, check_rows, not_increasing, read_input_bytes
from jawgauge.recording import DriveStream, JawStream

from .result import Glitch, ImportResult, write_imported

__all__ = [
    "MRD_SPINDLE_COUNTS_PER_REV",
    "MRD_JAW_COUNTS_PER_REV",
    "MRD_COLUMNS",
    "MRD_COMMAND_SOURCES",
    "read_mrd",
    "detect_mrd_glitches",
    "header_sine_target",
    "import_mrd",
]

MRD_SPINDLE_COUNTS_PER_REV = 8192  # back-end CUI encoder (column 2)
MRD_JAW_COUNTS_PER_REV = 4000  # front-end Maxon encoder (column 5)
MRD_MOTOR_COUNTS_PER_REV = 4196 * 35  # back-end Maxon encoder behind the 35:1 gearbox (column 9)
MRD_TORQUE_NM_PER_COUNT = 0.000039811  # Futek torque sensors (columns 3 and 6)
MRD_COLUMNS = (
    "time_s",
    "spindle_counts",
    "spindle_torque_counts",
    "current_A",
    "jaw_counts",
    "jaw_torque_counts",
    "load_command_A",
    "drive_command",
    "motor_counts",
    "target_counts",
)
MRD_COMMAND_SOURCES = ("auto", "target", "header", "spindle")
#: meta.json conditions and the ``%Name=value`` header lines that state them too (the roll session's)
HEADER_CONDITION_LINES = {"sine_frequency_hz": "Freq_Hz", "reaction_torque_percent": "Torque_Pct"}
# the rebuilt sine must follow the spindle as closely as a real target does
# (tool 4's targets: spindle/target gain 1.02-1.03, 0.5-0.9 deg RMS after the lag)
HEADER_SINE_GAIN_TOLERANCE = 0.1
HEADER_SINE_MAX_RMS_DEG = 2.0
MRD_SOURCE = "MRDLab/mis-tool-characterization (University of Minnesota), ODbL 1.0 database / DbCL contents"


def read_mrd(txt_path) -> tuple[dict[str, np.ndarray], list[str]]:
    """Read an MRD bench ``XY.TXT``: 10 comma-separated columns, '%' header lines.

    Returns the columns by name (:data:`MRD_COLUMNS`) and the header lines.

    Raises
    ------
    InputError
        Missing file, wrong column count, non-numbers, time not increasing,
        each naming the line.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "00.TXT"
    >>> _ = p.write_text("%Back-end Time [ms], ...\\n0.000,0,0,0.1,0,0,0,0,0,0\\n0.001,1,0,0.1,2,0,0,0,0,1\\n")
    >>> cols, header = read_mrd(p)
    >>> cols["jaw_counts"].tolist(), header
    ([0.0, 2.0], ['%Back-end Time [ms], ...'])
    """
    path = Path(txt_path)
    raw = read_input_bytes(path, "one MRD XY.TXT file", "check the path to the MRD .TXT file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    lines = text.splitlines()
    header = [ln for ln in lines if ln.startswith("%")]
    rows, linenos = [], []
    for i, ln in enumerate(lines, start=1):
        s = ln.strip()
        if not s or s.startswith("%"):
            continue
        rows.append(s)
        linenos.append(i)
    if not rows:
        raise InputError(path, "no data rows (only '%' header lines or nothing)", "pass an MRD bench file with its 10 data columns")
    cells = [r.split(",") for r in rows]
    check_rows(path, [len(c) != len(MRD_COLUMNS) for c in cells], lambda i: f"{len(cells[i])} fields where an MRD bench file has {len(MRD_COLUMNS)}",
               "pass an unmodified MRD XY.TXT file (10 columns)", lines=linenos)
    try:
        data = np.asarray(cells, dtype=np.float64)
    except ValueError:
        for c, ln in zip(cells, linenos):
            for v in c:
                try:
                    float(v)
                except ValueError:
                    raise InputError(path, f"'{v.strip()}' is not a number", "repair or re-download the file", line=ln) from None
        raise
    check_rows(path, ~np.isfinite(data).all(axis=1), "a non-finite value", "repair or re-download the file", lines=linenos)
    check_rows(path, not_increasing(data[:, 0]), lambda i: f"time is not increasing ({data[i - 1, 0]} then {data[i, 0]})",
               "pass an unmodified MRD file; time (column 1) must increase", lines=linenos)
    return {name: data[:, j] for j, name in enumerate(MRD_COLUMNS)}, header


def _parse_mrd_header(header: list[str]) -> dict:
    out = {}
    for ln in header:
        if ln.startswith("%Used"):
            out["description"] = ln.lstrip("%").strip()
            for key, pat in (
                ("sine_frequency_hz", r"([\d.]+)\s*Hz"),
                ("sine_amplitude_deg", r"amplitude of\s*([\d.]+)\s*degrees"),
                ("reaction_torque_percent", r"torque of\s*([\d.]+)\s*percent"),
            ):
                m = re.search(pat, ln)
                if m:
                    out[key] = float(m.group(1))
        elif "=" in ln and not ln.startswith("%Back-end"):
            k, _, v = ln.lstrip("%").partition("=")
            try:
                out.setdefault("header_values", {})[k.strip()] = float(v)
            except ValueError:
                out.setdefault("header_values", {})[k.strip()] = v.strip()
    # some sessions (the roll session) state the conditions again as %Name=value lines:
    # they stand in where the %Used line names none
    values = out.get("header_values", {})
    for key, name in HEADER_CONDITION_LINES.items():
        if key not in out and isinstance(values.get(name), float):
            out[key] = values[name]
    return out


def _header_disagreements(header_info: dict) -> list[str]:
    """Where the ``%Used`` line and a ``%Name=value`` line state one condition differently (a warning each)."""
    values = header_info.get("header_values", {})
    out = []
    for key, name in HEADER_CONDITION_LINES.items():
        v = values.get(name)
        if isinstance(v, float) and key in header_info and abs(header_info[key] - v) > 1e-6 * max(1.0, abs(v)):
            out.append(f"the header states {key} {header_info[key]:g} in its %Used line and {v:g} in %{name}=: meta.json keeps the %Used value")
    return out


def detect_mrd_glitches(cols: dict[str, np.ndarray], *, still_counts: int = 2, jaw_tolerance_counts: int = 2) -> list[Glitch]:
    """Find stretches of an MRD run that are not part of the intended test.

    ``start_transient``: at the start the spindle stands (within ``still_counts``
    of its first reading) while the jaw moves by more than ``jaw_tolerance_counts``
    encoder counts (one count of dither each way is normal): the jaw rings after
    the load motor's torque is applied. The glitch runs from the first sample to
    the last sample before the spindle starts to move.

    ``jump``: a single-sample jump of the jaw or spindle encoder larger than the
    fastest the run moves elsewhere (10× the 99.9th percentile of |Δ| per
    sample, at least 20 counts): an encoder read error.
    """
    t = cols["time_s"]
    sp = cols["spindle_counts"]
    jaw = cols["jaw_counts"]
    out: list[Glitch] = []
    moving = np.flatnonzero(np.abs(sp - sp[0]) > still_counts)
    start = int(moving[0]) if moving.size else len(sp)
    if start > 1:
        p2p = float(np.ptp(jaw[:start]))
        if p2p > jaw_tolerance_counts:
            dev = np.abs(jaw[:start] - jaw[0])
            last_move = int(np.flatnonzero(np.abs(np.diff(jaw[:start])) > 0)[-1]) + 1 if p2p else 0
            size = p2p * 360.0 / MRD_JAW_COUNTS_PER_REV
            out.append(
                Glitch(
                    kind="start_transient",
                    first_sample=0,
                    last_sample=start - 1,
                    t_first_s=float(t[0]),
                    t_last_s=float(t[start - 1]),
                    size_deg=size,
                    description=(
                        f"the jaw moved {size:.2f} deg peak to peak (max {dev.max() * 360.0 / MRD_JAW_COUNTS_PER_REV:.2f} deg from its first reading, "
                        f"last change at sample {last_move}) while the spindle stood still for the first {start} samples: "
                        "a start-up transient (load torque switched on), not a response to the drive"
                    ),
                )
            )
    for name, cpr in (("jaw_counts", MRD_JAW_COUNTS_PER_REV), ("spindle_counts", MRD_SPINDLE_COUNTS_PER_REV)):
        x = cols[name]
        d = np.abs(np.diff(x))
        if len(d) < 10:
            continue
        limit = max(20.0, 10.0 * float(np.quantile(d, 0.999)))
        for i in np.flatnonzero(d > limit):
            out.append(
                Glitch(
                    kind="jump",
                    first_sample=int(i),
                    last_sample=int(i + 1),
                    t_first_s=float(t[i]),
                    t_last_s=float(t[i + 1]),
                    size_deg=float(d[i] * 360.0 / cpr),
                    description=f"{name.split('_')[0]} encoder jumped {d[i]:.0f} counts in one sample (limit {limit:.0f}): a read error",
                )
            )
    return out


def header_sine_target(t_s, header_info: dict) -> np.ndarray | None:
    """The bench's sine target in spindle degrees, rebuilt from the header's ``%Used`` line.

    The MRD bench drives ``A·(1 + cos(2π·f·t))`` (A the amplitude, f the
    frequency of the header, t the file's own time): the target columns of the
    sessions that store one (tool 4, ``Tool_4_Maryland_L_4``) are that sine to
    0.002° RMS. Returns None when the header names no frequency or amplitude.

    Examples
    --------
    >>> header_sine_target(np.array([0.0, 2.5, 5.0]), {"sine_frequency_hz": 0.1, "sine_amplitude_deg": 30.0}).round(6).tolist()
    [60.0, 30.0, 0.0]
    >>> header_sine_target(np.array([0.0]), {}) is None
    True
    """
    f, a = header_info.get("sine_frequency_hz"), header_info.get("sine_amplitude_deg")
    if not f or not a:
        return None
    t = np.asarray(t_s, dtype=float)
    return a * (1.0 + np.cos(2.0 * np.pi * f * t))


def import_mrd(
    txt_path,
    out_dir,
    *,
    jaw_per_motor: float | None = None,
    trim_glitches: bool = True,
    command: str = "auto",
    overwrite: bool = False,
) -> ImportResult:
    """Convert one MRD da Vinci tool bench file into a recording folder.

    * ``drive.csv``: ``motor_angle_deg`` = spindle angle (column 2, 8192 counts/rev)
      made jaw-equivalent, ``g·spindle_deg + c`` (g the estimated jaw/spindle gain,
      i.e. divided by the ratio 1/g; c aligns the encoders' arbitrary zeros so
      that a rigid transmission gives jaw = motor); ``motor_current_A`` = the
      measured current (column 4); ``command_deg`` = the trajectory target
      (column 10, which counts the spindle encoder, 8192/rev), converted the same way;
      see ``command`` for a target column that never moves.
      ``spindle_torque_Nm`` and ``load_torque_Nm``: the two Futek torques
      (columns 3 and 6, the jaw side), 0.000039811 N·m/count.
    * ``jaw.csv``: the jaw encoder (column 5, 4000 counts/rev) in degrees.
    * ``meta.json``: the source, the header's conditions (``sine_frequency_hz``,
      ``sine_amplitude_deg``, ``reaction_torque_percent`` from the ``%Used``
      line, every ``%Name=value`` line under ``header_values``), the estimated
      transmission and how, units, the glitches found and what was trimmed.

    Parameters
    ----------
    txt_path : path-like
        The ``XY.TXT`` file.
    out_dir : path-like
        The recording folder to create.
    jaw_per_motor : float, optional
        Use this jaw/spindle gain instead of estimating it (e.g. one value for all
        runs of a tool). The estimate is still computed and stored for comparison.
    trim_glitches : bool
        Drop the samples of a detected start transient (and say so); with
        ``False`` they are kept and still reported.
    command : {"auto", "target", "header", "spindle"}
        Where ``command_deg`` comes from. ``target``: column 10 (refused when
        it never moves); ``header``: the header's sine
        (:func:`header_sine_target`), refused unless it follows the spindle
        (gain within 10 %, ≤ 2° RMS after the spindle's lag); ``spindle``: the
        spindle angle itself (what the drive did, not what it was told);
        ``auto`` (default): the target if it moves, else the header's sine if
        it follows the spindle, else the spindle, with a warning.
    overwrite : bool
        Replace ``out_dir`` if it exists.

    Returns
    -------
    ImportResult
    """
    path = Path(txt_path)
    if command not in MRD_COMMAND_SOURCES:
        raise InputError(None, f"unknown command source {command!r}", f"use one of {', '.join(MRD_COMMAND_SOURCES)}")
    cols, header = read_mrd(path)
    n_raw = len(cols["time_s"])
    if n_raw < 100:
        raise InputError(path, f"only {n_raw} data rows", "pass a complete MRD run (20 s at 1 kHz)")
    glitches = detect_mrd_glitches(cols)
    keep, trimmed = _trim_start_transient(cols, glitches) if trim_glitches else (np.ones(n_raw, dtype=bool), None)
    c = {k: v[keep] for k, v in cols.items()}
    spindle_deg = c["spindle_counts"] * (360.0 / MRD_SPINDLE_COUNTS_PER_REV)
    jaw_deg = c["jaw_counts"] * (360.0 / MRD_JAW_COUNTS_PER_REV)
    target_deg = c["target_counts"] * (360.0 / MRD_SPINDLE_COUNTS_PER_REV)
    _check_motion(path, spindle_deg, jaw_deg, n_raw, trimmed)
    tr = estimate_transmission(spindle_deg, jaw_deg)
    g, offset, chosen = _jaw_equivalent_gain(path, tr, jaw_per_motor, spindle_deg, jaw_deg)
    motor_deg = g * spindle_deg + offset
    t = c["time_s"]
    header_info = _parse_mrd_header(header)
    source, command_spindle_deg, source_check, note = _command_source(path, command, t, target_deg, spindle_deg, header_info)
    command_deg = g * command_spindle_deg + offset
    drive = DriveStream(t_s=t, motor_angle_deg=motor_deg, motor_current_A=c["current_A"], command_deg=command_deg,
                        spindle_torque_Nm=c["spindle_torque_counts"] * MRD_TORQUE_NM_PER_COUNT,
                        load_torque_Nm=c["jaw_torque_counts"] * MRD_TORQUE_NM_PER_COUNT)
    jaw = JawStream(t_s=t, jaw_angle_deg=jaw_deg)
    warnings = []
    for gl in glitches:
        kept = not (trimmed and gl.kind == "start_transient")
        warnings.append(f"{path.name}: {gl.kind} at samples {gl.first_sample}-{gl.last_sample} ({gl.size_deg:.2f} deg): {'kept' if kept else 'trimmed'}")
    if note:
        warnings.append(f"{path.name}: {note}")
    warnings += [f"{path.name}: {w}" for w in _header_disagreements(header_info)]
    # the target's units, checked on the data: it spans what the spindle spans
    units_check = _target_check(target_deg, spindle_deg)
    meta = _mrd_meta(path, header, t, tr, g, offset, chosen, units_check, glitches, trimmed)
    meta["command_source"] = {"source": source, "requested": command, "check": source_check, "note": note}
    meta["columns"]["drive.command_deg"] = _COMMAND_COLUMN_NOTES[source]
    return write_imported(out_dir, meta, drive, jaw, overwrite=overwrite, glitches=glitches,
                          trimmed_samples=trimmed["samples"] if trimmed else 0, warnings=warnings)


def _check_motion(path: Path, spindle_deg: np.ndarray, jaw_deg: np.ndarray, n_raw: int, trimmed: dict | None) -> None:
    """A run to import: at least 100 samples after the trim, in which spindle and jaw both move (else no ratio can be estimated)."""
    cut = f" ({trimmed['samples']} of its {n_raw} samples are a start transient, trimmed)" if trimmed else ""
    if len(spindle_deg) < 100:
        raise InputError(path, f"only {len(spindle_deg)} samples are left to import{cut}", "pass a complete MRD run (20 s at 1 kHz), or --keep-glitches")
    for name, x, cpr in (("spindle (column 2)", spindle_deg, MRD_SPINDLE_COUNTS_PER_REV), ("jaw (column 5)", jaw_deg, MRD_JAW_COUNTS_PER_REV)):
        if np.ptp(x) < 10 * 360.0 / cpr:
            raise InputError(path, f"the {name} moves by {np.ptp(x):.3f} deg only{cut}: the spindle-to-jaw ratio cannot be estimated",
                             "pass a complete MRD run in which the spindle drives the jaw")


_COMMAND_COLUMN_NOTES = {
    "target": "column 10 trajectory target, in spindle encoder counts (8192/rev), made jaw-equivalent like the spindle",
    "header": "the header's sine A*(1 + cos(2*pi*f*t)) in spindle degrees (column 10 never moves), made jaw-equivalent like the spindle",
    "spindle": "the spindle angle itself (column 10 never moves and the header names no sine): what the drive did, not what it was told",
}


def _command_source(path: Path, command: str, t, target_deg, spindle_deg, header_info: dict) -> tuple[str, np.ndarray, dict | None, str]:
    """``(source, command in spindle degrees, its check against the spindle, warning or "")`` for ``command``."""
    moves = np.ptp(target_deg) > 360.0 / MRD_SPINDLE_COUNTS_PER_REV  # more than one count
    if command in ("auto", "target") and moves:
        return "target", target_deg, None, ""
    if command == "target":
        raise InputError(path, "the trajectory target (column 10) never moves (it is constant at "
                         f"{target_deg[0]:g} deg): it gives no command to follow and no motor direction",
                         "import with --command header (the header's sine) or --command spindle (the spindle angle)")
    why = "the trajectory target (column 10) never moves" if not moves else f"--command {command}"
    if command in ("auto", "header"):
        sine = header_sine_target(t, header_info)
        if sine is not None:
            check = _target_check(sine, spindle_deg)
            good = abs(check["spindle_per_target"] - 1.0) <= HEADER_SINE_GAIN_TOLERANCE and check["rms_deg"] <= HEADER_SINE_MAX_RMS_DEG
            if good:
                f, a = header_info["sine_frequency_hz"], header_info["sine_amplitude_deg"]
                return "header", sine, check, (f"{why}: command_deg is the header's sine {a:g}*(1 + cos(2*pi*{f:g}*t)) deg, "
                                               f"which the spindle follows {check['lag_samples']} samples late, {check['rms_deg']:.2f} deg RMS")
            if command == "header":
                raise InputError(path, f"the header's sine does not follow the spindle (spindle/sine gain {check['spindle_per_target']:.3f}, "
                                 f"{check['rms_deg']:.2f} deg RMS after the best lag)", "import with --command spindle (the spindle angle)")
        elif command == "header":
            raise InputError(path, "the header names no sine frequency and amplitude ('%Used ... Hz ... amplitude of ... degrees')",
                             "import with --command spindle (the spindle angle)")
    return "spindle", spindle_deg, None, f"{why} and no sine from the header fits: command_deg is the spindle angle itself (what the drive did)"


def _trim_start_transient(cols: dict[str, np.ndarray], glitches: list[Glitch]) -> tuple[np.ndarray, dict | None]:
    """The samples to keep once a detected start transient is cut, and meta.json's ``trimmed`` (None: nothing cut)."""
    keep = np.ones(len(cols["time_s"]), dtype=bool)
    starts = [g for g in glitches if g.kind == "start_transient"]
    if not starts:
        return keep, None
    keep[: starts[0].last_sample + 1] = False
    trimmed = {
        "samples": int(starts[0].last_sample + 1),
        "t_first_s": float(cols["time_s"][0]),
        "t_last_s": float(cols["time_s"][starts[0].last_sample]),
        "reason": "start_transient (see glitches); times are kept as in the file, not shifted",
    }
    return keep, trimmed


def _jaw_equivalent_gain(path: Path, tr: Transmission, jaw_per_motor, spindle_deg, jaw_deg) -> tuple[float, float, str]:
    """``(g, offset_deg, chosen)`` of ``motor_angle_deg = g·spindle_deg + offset_deg``: the estimate, or the gain given."""
    if jaw_per_motor is None:
        return tr.jaw_per_motor, tr.offset_deg, "estimated"
    if not np.isfinite(jaw_per_motor) or jaw_per_motor == 0:
        raise InputError(path, f"jaw/spindle gain {jaw_per_motor} is not a finite non-zero number", "pass e.g. --gain -0.89")
    g = float(jaw_per_motor)
    # the given gain comes without a zero: align the encoders' zeros on the data
    return g, float(np.mean(jaw_deg - g * spindle_deg)), "given"


def _mrd_meta(path: Path, header: list[str], t, tr: Transmission, g: float, offset: float, chosen: str,
              units_check: dict, glitches: list[Glitch], trimmed: dict | None) -> dict:
    """meta.json of an imported MRD run: source, header values, transmission, column meanings, glitches."""
    rate = float(1.0 / np.median(np.diff(t)))
    meta = {
        "source": MRD_SOURCE,
        "source_format": "mrd",
        "source_file": path.name,
        "licence": "ODbL 1.0 (database), DbCL 1.0 (contents): cite MRDLab/mis-tool-characterization",
        "rates_hz": {"drive": rate, "jaw": rate},
        "duration_s": float(t[-1] - t[0]),
        **_parse_mrd_header(header),
        "transmission": {
            "jaw_per_motor": g,
            "ratio": 1.0 / g,
            "offset_deg": offset,
            "chosen": chosen,
            "estimated_jaw_per_motor": tr.jaw_per_motor,
            "estimated_std": tr.std_jaw_per_motor,
            "plain_regression_jaw_per_motor": tr.plain_jaw_per_motor,
            "loop_half_width_deg": tr.loop_half_width_deg,
            "fit_residual_rms_deg": tr.residual_rms_deg,
            "method": tr.method,
            "note": "the nominal spindle->jaw ratio is not in the file; motor_angle_deg = jaw_per_motor*spindle_deg + offset_deg, i.e. the spindle angle divided by ratio = 1/jaw_per_motor, zero aligned to the jaw encoder",
        },
        "transmission_ratio": 1.0 / g,
        "transmission_ratio_estimated": chosen == "estimated",
        "columns": {
            "drive.t_s": "column 1 back-end time (labelled [ms] in the header, but the values are seconds, 0.001 apart)",
            "drive.motor_angle_deg": "column 2 back-end CUI spindle encoder, 8192 counts/rev, made jaw-equivalent",
            "drive.motor_current_A": "column 4 measured motor current [A] (Maxon controller)",
            "drive.command_deg": "column 10 trajectory target, in spindle encoder counts (8192/rev), made jaw-equivalent like the spindle",
            "drive.spindle_torque_Nm": f"column 3 back-end Futek torque [counts] x {MRD_TORQUE_NM_PER_COUNT} N*m/count: the spindle (drive side) torque, the sensor's zero as in the file",
            "drive.load_torque_Nm": f"column 6 front-end Futek torque [counts] x {MRD_TORQUE_NM_PER_COUNT} N*m/count: the jaw side (load) torque, the sensor's zero as in the file",
            "jaw.jaw_angle_deg": "column 5 front-end Maxon encoder, 4000 counts/rev: the jaw angle (ground truth)",
        },
        "command_units_check": units_check,
        "glitches": [gl.to_json() for gl in glitches],
        "trimmed": trimmed,
        "notes": "jaw.csv is the jaw encoder on the drive clock (same sampling as drive.csv). Not imported: load command (7), drive command (8), motor-shaft encoder (9).",
    }
    jumps = [gl for gl in glitches if gl.kind == "jump"]
    if jumps:
        meta["notes"] += f" {len(jumps)} single-sample encoder jump(s) were found and kept (see glitches)."
    return meta


def _target_check(target_deg: np.ndarray, spindle_deg: np.ndarray, max_lag: int = 200) -> dict:
    """How the trajectory target relates to the spindle angle: gain, offset, lag, rms."""
    best = None
    for lag in range(0, min(max_lag, len(target_deg) // 4), 2):
        a = target_deg[: len(target_deg) - lag]
        b = spindle_deg[lag:]
        A = np.c_[a, np.ones_like(a)]
        coef, *_ = np.linalg.lstsq(A, b, rcond=None)
        rms = float(np.sqrt(np.mean((b - A @ coef) ** 2)))
        if best is None or rms < best[0]:
            best = (rms, lag, coef)
    rms, lag, coef = best
    return {
        "target_span_deg": float(np.ptp(target_deg)),
        "spindle_span_deg": float(np.ptp(spindle_deg)),
        "spindle_per_target": float(coef[0]),
        "lag_samples": int(lag),
        "rms_deg": rms,
        "conclusion": "the target counts the spindle encoder (8192/rev) when spindle_per_target is close to 1",
    }



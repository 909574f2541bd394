"""Diagnose a session: ``jawgauge diagnose REC1 REC2 ... --out DIR`` (DESIGN.md, Sessions).

Several recordings of one instrument go to
:func:`jawgauge.calibration.session.select_session_model`, which chooses one
model (the same effects for every run; a parameter constant or depending on a
run's condition or on the load torque) by leave-one-run-out prediction. Each
run is also diagnosed alone, through the single-run step of ``jawgauge batch
diagnose`` (:class:`jawgauge.pipeline.batch.DiagnoseStep`) on the same Dask
engine (a local cluster by default, ``--scheduler`` for a running one), into
``DIR/runs/NAME/`` (``diagnosis.json``, ``.png``, ``.rrd``), which gives the
run's ``verdict_alone``. The LORO folds run on the same engine.

Written into ``DIR`` (whole or not at all): ``diagnosis.json`` (format
``jawgauge-diagnosis/1``, with ``session``), ``session.png`` (the LORO table and
each parameter against the runs' conditions), and per run
``runs/NAME/session.png`` and ``runs/NAME/session.rrd`` (the held-out run's
residuals: rigid baseline before, session model after).

Examples
--------
>>> d = run_session_diagnosis(["r00", "r09", "r22"], "out")    # doctest: +SKIP
>>> d["session"]["runs"][0]["gap_after"]["angle_rms_deg"]      # doctest: +SKIP
0.31
"""

from __future__ import annotations

import re
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..calibration.discrepancy import FORMAT, model_from_dict
from ..calibration.session import (
    SESSION_MARGIN,
    SessionModel,
    alone_parameters,
    current_gaps,
    predict_run,
    select_session_model,
    session_run,
)
from ..io import InputError, atomic_directory, atomic_write_bytes, read_json, write_json
from ..recording import load_recording
from ..report import JsonReport
from .figures import png_bytes, pyplot

__all__ = ["SessionDiagnosis", "recording_run", "instrument_of", "run_session_diagnosis", "session_model_for", "is_session_model"]

#: the conditions read from meta.json
CONDITIONS = ("sine_frequency_hz", "reaction_torque_percent", "sine_amplitude_deg")


def instrument_of(rec) -> str:
    """What instrument a recording is of, in words (runs of different instruments are not one session).

    An MRD bench file names its tool, lot and spindle in its header description;
    a simulated run its simulated instrument; anything else its source format.
    """
    meta = rec.meta
    if meta.get("source_format") == "mrd":
        m = re.search(r"Used (\w+) spindle of tool number (\S+) Lot (\S+ \S+)", str(meta.get("description", "")))
        return f"mrd tool {m.group(2)} lot {m.group(3)} ({m.group(1)} spindle)" if m else "mrd (no tool in the header)"
    if meta.get("synthetic"):
        return f"simulated ({meta.get('instrument', 'instrument')})"
    return str(meta.get("source_format") or meta.get("instrument") or "unknown")


def recording_run(rec, *, need_torque: bool = False, fit_rate_hz: float = 100.0):
    """A loaded recording as a :class:`~jawgauge.calibration.session.SessionRun` (InputError naming it when it cannot be one)."""
    name = rec.path.name if rec.path else "run"
    if rec.jaw is None:
        fix = "run `jawgauge measure` and `jawgauge sync` on it first (they write jaw.csv)" if rec.frames is not None else "add the measured jaw angle (jaw.csv)"
        raise InputError(rec.path, "the recording has no jaw angle (jaw.csv): a session is fitted on the jaw angle", fix)
    dr = rec.drive
    if need_torque and dr.load_torque_Nm is None:
        raise InputError(rec.path / "drive.csv" if rec.path else None,
                         "it has no load_torque_Nm column, and the other runs of the session have one (a session model's parameters may depend on it)",
                         "import the run again with `jawgauge import mrd` (it keeps the Futek torques), or leave this run out")
    cond = {k: float(rec.meta[k]) for k in CONDITIONS if isinstance(rec.meta.get(k), (int, float))}
    try:
        return session_run(name, dr.t_s, dr.motor_angle_deg, rec.jaw.t_s, rec.jaw.jaw_angle_deg, current_A=dr.motor_current_A,
                           load_torque_Nm=dr.load_torque_Nm, conditions=cond, fit_rate_hz=fit_rate_hz)
    except ValueError as exc:
        raise InputError(rec.path, f"cannot use the run in a session ({exc})", "record a longer run in which the motor reverses several times") from None


@dataclass(frozen=True, eq=False)
class SessionDiagnosis(JsonReport):
    """A session diagnosis: the ``diagnosis.json`` document, the selection behind it and the runs it was fitted on."""

    selection: object
    runs: tuple
    recordings: tuple

    def write(self, out) -> Path:
        """``diagnosis.json``, ``session.png`` and each run's ``runs/NAME/session.png``, ``session.rrd`` into ``out``."""
        out = Path(out)
        write_json(out / "diagnosis.json", self.to_json())
        atomic_write_bytes(out / "session.png", plot_session(self))
        for run, rec in zip(self.runs, self.recordings):
            folder = out / "runs" / run.name
            folder.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(folder / "session.png", plot_run(self, run))
            write_session_rrd(folder / "session.rrd", rec, self, run)
        return out / "diagnosis.json"


def _gap(angle, current):
    return {"angle_rms_deg": None if angle is None else float(angle), "current_rms_A": None if current is None else float(current)}


def _single_run_effects(effects, values: dict) -> list:
    """A single-run model's ``effects`` list from each effect's parameter values (a session has no hysteresis shape: 0.5)."""
    out = []
    for e in effects:
        params = {n: float(v) for n, v in values[e].items()}
        if e == "hysteresis":
            params.setdefault("shape", 0.5)
        out.append({"effect": e, "params": params})
    return out


def _single_model_dict(sel) -> dict:
    """The session's model as a single-run ``model`` (values at the session's mean conditions) plus how they vary."""
    at_mean = {}  # base: the values at the session's mean conditions
    for k, p in sel.model.params.items():
        e, n = k.split(".")
        at_mean.setdefault(e, {})[n] = p["base"]
    return {
        "baseline": "rigid",
        "effects": _single_run_effects(sel.model.effects, at_mean),
        "offset_deg": 0.0,
        "current_coef": {},
        "structure": "jaw = " + " -> ".join(["motor"] + list(sel.model.effects)) + " (each run its own gain and offset_deg)",
        "session": sel.model.to_dict(),
    }


def _build_report(sel, runs, alone: dict, plain, alone_params: dict, loro_current: dict, rigid_current: dict, notes,
                  without_current: dict) -> dict:
    """diagnosis.json of a session; ``alone``: run name → its single-run verdict and path, ``plain``: the plain play's LORO
    result (or None), ``alone_params``: run name → the model's parameters fitted on that run alone, ``without_current``:
    effect → each run's LORO current gap of the model without it (as ``loro_current``)."""
    rigid_score = sel.rigid_score
    final_score = sel.loro.score
    found = []
    order = sorted(sel.model.effects, key=lambda e: -sel.evidence.get(e, 0.0))
    for e in order:
        params = {k.split(".")[1]: p["base"] for k, p in sel.model.params.items() if k.startswith(e + ".")}
        dep = [f"{k.split('.')[1]} varies with {p['varies_with']} (slope {p['slope']:.4g} per unit)" for k, p in sel.model.params.items()
               if k.startswith(e + ".") and p["varies_with"]]
        found.append({
            "effect": e, "params": params,
            "where": f"across the session's {len(runs)} runs, each predicted from the others: " + (", ".join(dep) or "constant over the runs"),
            # as the angle's (means over the runs of the LORO gaps), the current's: without the effect, and the chosen model's
            "gap_before": _gap(sel.evidence.get(e), _mean(without_current[e])),
            "gap_after": _gap(final_score, _mean(loro_current)),
        })
    per_run = []
    for r in runs:
        per_run.append({
            "name": r.name,
            "conditions": {**r.conditions, **({"load_torque_abs_mean_Nm": r.mean_variable("load_torque_Nm")} if r.load_abs_Nm is not None else {})},
            "gap_before": _gap(sel.rigid[r.name], rigid_current.get(r.name)),
            "gap_after": _gap(sel.loro.gaps[r.name], loro_current.get(r.name)),
            "plain_play": _gap(plain.gaps[r.name], None) if plain is not None else None,
            "verdict_alone": alone.get(r.name, {}).get("verdict"),
            "diagnosis_alone": alone.get(r.name, {}).get("path"),
        })
    parameters = {}
    for k, p in sel.model.params.items():
        e, n = k.split(".")
        parameters[k] = {
            "varies_with": p["varies_with"],
            "base": p["base"], "slope": p["slope"], "x_ref": p["x_ref"],
            "per_run": {r.name: {"session": sel.model.at_run(r)[e][n],
                                 "held_out_fit": sel.loro.folds[r.name].at_run(r)[e][n] if r.name in sel.loro.folds else None,
                                 "alone": alone_params.get(r.name, {}).get(e, {}).get(n)} for r in runs},
        }
    return {
        "format": FORMAT,
        "baseline": "rigid",
        "verdict": sel.verdict,
        "found": found,
        "model": _single_model_dict(sel),
        "baseline_gap": _gap(rigid_score, _mean(rigid_current)),
        "final_gap": _gap(final_score, _mean(loro_current)),
        "session": {
            "held_out": "run",
            "runs": per_run,
            "parameters": parameters,
            "model": sel.model.describe(),
            "candidates": [{"model": c.model.describe(), "n_params": c.model.n_params, "loro_angle_rms_deg": c.score} for c in sel.candidates],
            "selection": {"margin": SESSION_MARGIN,
                          "rule": "LORO gap = mean over runs of the held-out run's angle RMS (every effect parameter fitted on the other runs, "
                                  "the run's own gain and offset on it); chosen: the fewest parameters among the candidates within margin of the "
                                  "best LORO gap and below the rigid baseline's by margin, so every simpler candidate scored worse",
                          "variables": list(sel.variables)},
            "scored_on": "each run from its first motor reversal on, at 100 Hz",
        },
        "notes": list(notes),
    }


def _mean(d):
    vals = [v for v in d.values() if v is not None]
    return float(np.mean(vals)) if vals else None


def _dask_map(client):
    def map_fn(fn, items):
        items = list(items)
        return client.gather(client.map(fn, items, pure=False))
    return map_fn


def run_session_diagnosis(recordings, out, *, scheduler=None, workers=None, max_effects: int = 2, alone: bool = True, alone_max_effects: int = 3,
                          show_progress=None, dashboard_address: str = ":0") -> SessionDiagnosis:
    """Diagnose the recordings of one instrument together into ``out``.

    Parameters
    ----------
    recordings : sequence of path or Recording
        Three or more runs of one instrument, each with ``jaw.csv``.
    out : path
        The output folder (written whole or not at all; it must not exist yet or is replaced).
    scheduler, workers :
        The Dask engine (:func:`jawgauge.pipeline.batch.open_engine`): a scheduler's address, else a local
        cluster of ``workers`` processes.
    max_effects : int
        At most this many effects in the session model.
    alone : bool
        Also diagnose each run alone (``runs/NAME/``, ``verdict_alone``), with at most ``alone_max_effects`` effects.

    Raises
    ------
    InputError
        Fewer than three runs, runs of different instruments, a run without a jaw angle, or a run without the
        load torque when the others have it (naming the file and the fix).
    """
    from .batch import DiagnoseStep, make_items, open_engine, run_batch

    recs = [r if not isinstance(r, (str, Path)) else load_recording(r) for r in recordings]
    if len(recs) < 3:
        raise InputError(None, f"a session diagnosis needs at least 3 recordings (two to fit, one to predict); got {len(recs)}",
                         "pass three or more runs of the instrument, or one recording for a single-run diagnosis")
    kinds = {}
    for rec in recs:
        kinds.setdefault(instrument_of(rec), []).append(rec.path)
    if len(kinds) > 1:
        (k1, p1), (k2, p2) = list(kinds.items())[:2]
        raise InputError(p2[0], f"the recordings are of different instruments: {p1[0]} is {k1}, {p2[0]} is {k2}",
                         "diagnose each instrument's runs separately (a session is one instrument)")
    with_torque = [rec.drive.load_torque_Nm is not None for rec in recs]
    need_torque = any(with_torque)
    runs = [recording_run(rec, need_torque=need_torque) for rec in recs]
    out = Path(out)
    notes = []
    with open_engine(scheduler, workers=workers, dashboard_address=dashboard_address) as engine:
        holder = {}

        def fit():
            try:
                sel = select_session_model(runs, max_effects=max_effects, map_fn=_dask_map(engine.client))
                holder["sel"] = sel
                # the plain play: one constant width for every run (a candidate the search scored first)
                holder["plain"] = next((c for c in sel.candidates if c.model.effects == ("backlash",)
                                        and all(p["varies_with"] is None for p in c.model.params.values())), None)
            except BaseException as exc:  # handed to the main thread
                holder["error"] = exc

        worker = threading.Thread(target=fit, name="session-fit", daemon=True)  # Ctrl-C must not wait for the fit
        worker.start()
        alone_rows = {}
        with atomic_directory(out, overwrite=True) as tmp:
            if alone:
                step = DiagnoseStep(max_effects=alone_max_effects)
                items = make_items(step, [str(r.path) for r in recs], Path(tmp) / "runs")
                res = run_batch(engine, step, items, Path(tmp) / "runs", show_progress=show_progress)
                for item, row in zip(items, res.rows):
                    if row.status == "ok":
                        doc = read_json(item.output / "diagnosis.json")
                        alone_rows[item.name] = {"verdict": doc["verdict"], "path": f"runs/{item.name}/diagnosis.json"}
                    else:
                        notes.append(f"{item.name}: the single-run diagnosis failed ({row.message})")
            worker.join()
            if "error" in holder:
                exc = holder["error"]
                if isinstance(exc, ValueError):
                    raise InputError(None, f"cannot diagnose the session ({exc})", "pass three or more runs of one instrument, each with several reversals") from None
                raise exc
            sel = holder["sel"]
            alone_params = {r.name: alone_parameters(sel.model, r) for r in runs} if sel.model.effects else {}
            cur_before = current_gaps(None, runs)
            cur_after = current_gaps(sel.model, runs) if sel.model.effects else cur_before
            cur_without = {e: current_gaps(m, runs) if m.effects else cur_before for e, m in sel.without.items()}
            report = _build_report(sel, runs, alone_rows, holder["plain"], alone_params, cur_after, cur_before, notes, cur_without)
            diag = SessionDiagnosis(report, sel, tuple(runs), tuple(recs))
            diag.write(tmp)
    return diag


# ------------------------------------------------------------------ the model elsewhere
def is_session_model(doc: dict) -> bool:
    """True when a diagnosis.json (or its ``model``) holds a session's model."""
    m = doc.get("model", doc) if isinstance(doc, dict) else {}
    return isinstance(m, dict) and isinstance(m.get("session"), dict)


def session_model_for(doc: dict, recording, *, source=None):
    """A session's model evaluated on one recording's conditions, as a single-run :class:`~jawgauge.calibration.discrepancy.Model`.

    Each parameter takes the value the session model gives at the recording's conditions (a stream's mean);
    ``simulate --like`` and ``diagnose --model`` use it. A recording without a variable the model depends on is an
    :class:`InputError` naming it and the fix.
    """
    m = doc.get("model", doc)
    smodel = SessionModel.from_dict(m["session"])
    need = {p["varies_with"] for p in smodel.params.values() if p["varies_with"]}
    if not need:
        return model_from_dict(m, source=source)
    rec = recording if not isinstance(recording, (str, Path)) else load_recording(recording)
    if "load_torque_Nm" in need and rec.drive.load_torque_Nm is None:
        raise InputError(rec.path / "drive.csv" if rec.path else None, "it has no load_torque_Nm column, which the session model's parameters depend on",
                         "import the run again with `jawgauge import mrd` (it keeps the Futek torques), or use a single-run model")
    for v in need - {"load_torque_Nm"}:
        if not isinstance(rec.meta.get(v), (int, float)):
            raise InputError(rec.path / "meta.json" if rec.path else None, f"it has no {v}, which the session model's parameters depend on",
                             f"add \"{v}\" to meta.json, or use a single-run model")
    return model_from_dict({**m, "effects": _single_run_effects(smodel.effects, smodel.at_run(recording_run(rec)))}, source=source)


# ------------------------------------------------------------------ figures and Rerun
def plot_session(diag: SessionDiagnosis) -> bytes:
    """The LORO table as bars (rigid → session, the plain play beside) and each parameter against the runs' conditions."""
    rep = diag.report["session"]
    runs = rep["runs"]
    params = rep["parameters"]
    ncol = 1 + max(1, len(params))
    fig, axes = pyplot().subplots(1, ncol, figsize=(5 * ncol, 4), squeeze=False)
    ax = axes[0, 0]
    x = np.arange(len(runs))
    ax.bar(x - 0.27, [r["gap_before"]["angle_rms_deg"] for r in runs], 0.27, color="0.6", label="rigid (own gain, offset)")
    if runs and runs[0].get("plain_play"):
        ax.bar(x, [r["plain_play"]["angle_rms_deg"] for r in runs], 0.27, color="tab:blue", label="plain play (w from the others)")
    ax.bar(x + 0.27, [r["gap_after"]["angle_rms_deg"] for r in runs], 0.27, color="tab:orange", label="session model (LORO)")
    ax.set_xticks(x, [r["name"] for r in runs], rotation=60, fontsize=7)
    ax.set_ylabel("held-out run angle RMS [deg]")
    ax.legend(fontsize=7)
    ax.set_title(f"verdict {diag.report['verdict']}: {rep['model']}"[:90], fontsize=8)
    for ax, (key, p) in zip(axes[0, 1:], params.items()):
        var = p["varies_with"] or "reaction_torque_percent"
        xs, alone, sess = [], [], []
        for r in runs:
            c = r["conditions"]
            xv = c.get("load_torque_abs_mean_Nm") if var == "load_torque_Nm" else c.get(var)
            if xv is None:
                continue
            xs.append(xv)
            alone.append(p["per_run"][r["name"]]["alone"])
            sess.append(p["per_run"][r["name"]]["session"])
        ax.plot(xs, alone, "o", color="tab:blue", label="fitted on the run alone")
        ax.plot(xs, sess, "x", color="tab:orange", label="session model")
        ax.set_xlabel(var if var != "load_torque_Nm" else "mean |load torque| [N·m]")
        ax.set_ylabel(key)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    return png_bytes(fig)


def _run_residuals(diag: SessionDiagnosis, run):
    sel = diag.selection
    before, _ = predict_run(SessionModel(), run)
    model = sel.loro.folds.get(run.name, sel.model)
    after, _ = predict_run(model, run) if sel.model.effects else (before, None)
    return before, after


def plot_run(diag: SessionDiagnosis, run) -> bytes:
    """One run's held-out angle residual: rigid baseline and the session model fitted on the other runs."""
    before, after = _run_residuals(diag, run)
    fig, ax = pyplot().subplots(1, 1, figsize=(10, 3.2))
    ax.plot(run.scored_t_s, before, color="0.6", lw=0.8, label=f"rigid baseline (RMS {np.sqrt(np.mean(before**2)):.3g} deg)")
    ax.plot(run.scored_t_s, after, color="tab:orange", lw=0.8, label=f"session model, fitted without this run (RMS {np.sqrt(np.mean(after**2)):.3g} deg)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("angle residual [deg]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    ax.set_title(f"{run.name}: held out of the session fit", fontsize=10)
    return png_bytes(fig)


def write_session_rrd(path, rec, diag: SessionDiagnosis, run) -> Path:
    """One Rerun recording of a held-out run: drive streams, jaw angle, angle residuals before/after (``diagnosis/angle/...``)."""
    from ..rerun_log import RunLog, log_drive, log_jaw_angle
    from .diagnose import log_residuals

    before, after = _run_residuals(diag, run)
    dr = rec.drive
    with RunLog(path, recording_name=f"diagnose session {run.name}") as log:
        log_drive(log, dr.t_s, dr.motor_angle_deg, dr.motor_current_A, dr.command_deg, dr.expected_deg)
        log_jaw_angle(log, rec.jaw.t_s, rec.jaw.jaw_angle_deg, rec.jaw.sigma_deg)
        log_residuals(log, run.scored_t_s, "angle", before, after)
        log.log_text(f"session verdict: {diag.report['verdict']}; {diag.report['session']['model']}; this run held out", t_s=float(run.t_s[-1]))
    return Path(path)

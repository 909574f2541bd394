"""The identify step: a poses table → the wire model identified, what can be identified, and what is missing.

:func:`run_identification` reads the poses table (:mod:`jawgauge.poses`),
identifies the wire model (:func:`jawgauge.calibration.identify.identify`),
hands the residuals to the arm's diagnosis
(:func:`jawgauge.calibration.arm_discrepancy.diagnose_arm`) and writes
``identification.json``, ``diagnosis.json``, ``residuals.csv`` and a Rerun
recording into the output folder.

Examples
--------
>>> import tempfile, pathlib
>>> from jawgauge.control.wire import WireModel, protocol_joint_angles_deg
>>> from jawgauge.poses import PosesTable, write_poses_csv
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> q = protocol_joint_angles_deg()
>>> _ = write_poses_csv(d / "poses.csv", PosesTable(q, WireModel.nominal().replace(h2=2.3).motor_angles_deg(q)))
>>> run = run_identification(d / "poses.csv", d / "out", rrd=False)
>>> run.result["rank"], round(run.result["parameters"]["h2"]["identified"], 6)
(17, 2.3)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..calibration.arm_discrepancy import ArmDiagnosis, diagnose_arm
from ..calibration.identify import Identification, identify
from ..control.wire import WireModel, motor_angles_deg
from ..io import InputError, read_json, write_csv, write_json
from ..poses import read_poses_csv

__all__ = ["read_nominal", "run_identification", "IdentificationRun", "write_identification_rrd"]


def read_nominal(path) -> WireModel:
    """A nominal model from JSON: ``{NAME: mm, ...}`` or ``{"parameters": {NAME: mm or {"nominal": mm}}}`` (the 19 names)."""
    data = read_json(path)
    params = data.get("parameters", data)
    if isinstance(params, dict):
        params = {k: (v.get("nominal") if isinstance(v, dict) else v) for k, v in params.items()}
    return WireModel.from_dict(params, source=path)


@dataclass(frozen=True)
class IdentificationRun:
    """What :func:`run_identification` did: the result, the diagnosis, and the files written."""

    result: Identification
    diagnosis: ArmDiagnosis | None
    json_path: Path
    rrd_path: Path | None


def run_identification(poses, out, *, method: str = "lm", nominal=None, seed: int = 0, heldout=None, rrd=None,
                       diagnose: bool = True, pso=None) -> IdentificationRun:
    """Identify the wire model from the poses table ``poses`` into the folder ``out``.

    ``nominal`` a JSON file (or a :class:`WireModel`), ``heldout`` a second
    poses table of unseen poses, ``rrd`` the Rerun file (default
    ``out/identification.rrd``; False for none).
    """
    if method not in ("lm", "pso", "both"):
        raise InputError(None, f"unknown method {method!r}", "use --method pso, lm or both")
    table = read_poses_csv(poses)
    test = read_poses_csv(heldout) if heldout is not None else None
    nom = nominal if isinstance(nominal, WireModel) else (read_nominal(nominal) if nominal is not None else WireModel.nominal())
    result = identify(table, method=method, nominal=nom, seed=seed, heldout=test, pso=pso)
    diag = diagnose_arm(table, nominal=nom, heldout=test) if diagnose and np.count_nonzero(~table.heldout) >= 10 else None
    if diag is not None:
        result = result.with_entries(diagnosis={"verdict": diag["verdict"], "found": diag["found"], "file": "diagnosis.json"})
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "identification.json", result)
    if diag is not None:
        write_json(out / "diagnosis.json", diag)
    est = result.estimator
    fit = table.subset(~table.heldout)
    before = motor_angles_deg(fit.joint_deg, nom.vector) - fit.motor_deg
    after = est.predict(fit.joint_deg) - fit.motor_deg
    cols = {"pose": np.flatnonzero(~table.heldout)}
    for j in range(6):
        cols[f"motor{j + 1}_residual_deg_before"] = before[:, j]
        cols[f"motor{j + 1}_residual_deg_after"] = after[:, j]
    write_csv(out / "residuals.csv", cols)
    rrd_path = None
    if rrd is not False:
        rrd_path = Path(rrd) if rrd else out / "identification.rrd"
        write_identification_rrd(rrd_path, table, result, before, after, diag)
    return IdentificationRun(result, diag, out / "identification.json", rrd_path)


def write_identification_rrd(path, table, result: dict, before, after, diag=None) -> Path:
    """A Rerun recording of the identification: joint and motor angles per pose, motor residuals before/after.

    A poses table has no time: every row is on the ``frame`` timeline alone, at its pose number (row), never on ``time``.
    """
    from ..rerun_log import RunLog, arm_blueprint, arm_path

    rows = np.flatnonzero(~table.heldout)
    with RunLog(path, recording_name=f"identify {table.path.name if table.path else ''}".strip(), blueprint=arm_blueprint()) as log:
        poses = np.arange(len(table))
        for j in range(6):
            log.log_series(arm_path("joint", j + 1), None, table.joint_deg[:, j], frame=poses, name=f"joint {j + 1}")
            log.log_series(arm_path("motor", j + 1), None, table.motor_deg[:, j], frame=poses, name=f"motor {j + 1}")
            log.log_series(arm_path("identify", j + 1, "before"), None, before[:, j], frame=rows, name=f"motor {j + 1}, nominal")
            log.log_series(arm_path("identify", j + 1, "after"), None, after[:, j], frame=rows, name=f"motor {j + 1}, identified")
        fit = result["fit"]
        last = int(poses[-1])
        log.log_text(f"identified ({result['fit']['method']}): rank {result['rank']} of {result['n_parameters']}; motor RMS "
                     f"{fit['motor_rms_deg_before']:.4f} -> {fit['motor_rms_deg_after']:.4f} deg", frame=last)
        for words in result["null_directions"]:
            log.log_text(words, frame=last)
        if diag is not None:
            log.log_text(f"diagnosis verdict: {diag['verdict']}", frame=last)
    return Path(path)

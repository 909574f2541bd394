"""What the identified wire model misses on an arm: structured residuals, the effect named, the gap closed.

Seed 001 ends with residual errors at the motion boundaries that "highlight the
need for nonlinear friction compensation". The wire model is static and
memoryless: a motor angle depends on the joint angles alone. A joint effect that
makes it depend on how the pose was reached, or that shifts every reading,
leaves residuals with a structure the model cannot take up. The vocabulary:

=================  ==============================  ===========================================
effect             parameter (one per motor)       what it does to the motor angles
=================  ==============================  ===========================================
``dead_band``      ``width_deg``                   friction dead band at reversals: the motor
                                                   leads the joint by half the width in the
                                                   direction it approached the pose from
``motor_offset``   ``offset_deg``                  every reading of the motor is shifted (an
                                                   encoder zeroed off the joint's zero)
``none``                                           nothing beyond the noise
=================  ==============================  ===========================================

Each is a linear term added to the wire model and fitted with it
(:class:`~jawgauge.calibration.identify.WireIdentifier` with a ``basis``). The
gap is the motor-angle RMS on poses the fit did not see: k-fold
cross-validation over the table's rows and, when the table has them, its
held-out poses. An effect is named when it shrinks the gap by a fifth and its
fitted parameters stand clear of their noise.

Examples
--------
>>> from jawgauge.control.wire import WireModel, protocol_joint_angles_deg
>>> from jawgauge.poses import PosesTable, approach_signs
>>> q = protocol_joint_angles_deg()
>>> m = WireModel.nominal().motor_angles_deg(q)
>>> m = m + 0.4 * approach_signs(m)          # a 0.8 deg dead band on every motor
>>> diag = diagnose_arm(PosesTable(q, m))
>>> diag["verdict"], round(diag["found"][0]["params"]["width_deg"][3], 3)
('dead_band', 0.8)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from jawgauge.control.arm import ARM_EFFECTS
from jawgauge.report import JsonReport
from jawgauge.control.wire import N_JOINTS, WireModel
from jawgauge.poses import approach_signs

from .discrepancy import FORMAT  # one diagnosis.json format for the instrument and the arm
from .identify import WireIdentifier, rms

__all__ = ["DIAGNOSED_EFFECTS", "effect_basis", "diagnose_arm", "ArmDiagnosis", "FORMAT"]

#: the effects a diagnosis tests → (parameter name, what it does); the dead band's parameter is the
#: simulator's own (:data:`jawgauge.control.arm.ARM_EFFECTS`, the effects a simulated arm can hide)
DIAGNOSED_EFFECTS = {
    "dead_band": (ARM_EFFECTS["dead_band"], "friction dead band at reversals: the motor leads the joint by half the width in the direction of approach"),
    "motor_offset": ("offset_deg", "every reading of the motor is shifted by a constant"),
}


def effect_basis(effect: str, signs) -> np.ndarray:
    """The linear term of ``effect`` per pose: ``(N, 6, 6)``, coefficient k acting on motor k.

    ``dead_band``: ``sign/2`` (so the coefficient is the width); ``motor_offset``: 1.
    """
    s = np.asarray(signs, float)
    n = len(s)
    eye = np.eye(N_JOINTS)
    if effect == "dead_band":
        return 0.5 * s[:, :, None] * eye
    if effect == "motor_offset":
        return np.broadcast_to(eye, (n, N_JOINTS, N_JOINTS)).copy()
    raise ValueError(f"unknown arm effect {effect!r}; use one of {', '.join(DIAGNOSED_EFFECTS)}")


def _fit(q, m, nominal, basis=None):
    return WireIdentifier(method="lm", nominal=nominal).fit(q, m, basis)


def _cvrms(q, m, nominal, basis, folds: int) -> float:
    """Motor RMS of k-fold cross-validation: each fold predicted by a fit on the others."""
    idx = np.arange(len(q)) % folds
    res = []
    for k in range(folds):
        tr, te = idx != k, idx == k
        est = _fit(q[tr], m[tr], nominal, None if basis is None else basis[tr])
        res.append(est.predict(q[te], None if basis is None else basis[te]) - m[te])
    return rms(np.concatenate(res))


def _where(effect: str, resid, signs) -> str:
    """In words, where the baseline's residuals show the effect."""
    if effect == "dead_band":
        up = [float(np.mean(resid[signs[:, j] > 0, j])) if np.any(signs[:, j] > 0) else 0.0 for j in range(N_JOINTS)]
        down = [float(np.mean(resid[signs[:, j] < 0, j])) if np.any(signs[:, j] < 0) else 0.0 for j in range(N_JOINTS)]
        split = np.abs(np.subtract(up, down))
        worst = np.argsort(-split)[:2]
        parts = ", ".join(f"motor {j + 1} {up[j]:+.3f} deg after moving up, {down[j]:+.3f} deg after moving down" for j in worst)
        return f"the motor residuals follow the direction each motor approached its pose from ({parts})"
    mean = resid.mean(axis=0)
    worst = np.argsort(-np.abs(mean))[:2]
    return "the motor residuals have a constant part (" + ", ".join(f"motor {j + 1} {mean[j]:+.3f} deg" for j in worst) + ")"


@dataclass(frozen=True, eq=False)
class ArmDiagnosis(JsonReport):
    """What :func:`diagnose_arm` found: read as its ``diagnosis.json`` (``jawgauge-diagnosis/1``), plus the residuals.

    ``residual_before_deg`` / ``residual_after_deg`` are the fitted poses'
    motor residuals (pose × motor, deg) of the wire model alone and with the
    named effect (the same array when none is named); they are not written.

    Examples
    --------
    >>> d = ArmDiagnosis({"format": FORMAT, "verdict": "none"}, np.zeros((2, 6)), np.zeros((2, 6)))
    >>> d["verdict"], sorted(d.to_json())
    ('none', ['format', 'verdict'])
    """

    residual_before_deg: np.ndarray = field(default=None, repr=False)
    residual_after_deg: np.ndarray = field(default=None, repr=False)


def diagnose_arm(table, *, nominal: WireModel | None = None, heldout=None, folds: int = 5, min_shrink: float = 0.2) -> ArmDiagnosis:
    """Fit the wire model, test each effect of :data:`DIAGNOSED_EFFECTS` on unseen poses, name the one that closes the gap.

    Parameters
    ----------
    table : jawgauge.poses.PosesTable
        In the order the poses were visited (the direction of approach of
        each motor comes from the row before). Rows marked ``heldout`` are not
        fitted; they test the gap on poses never seen.
    heldout : PosesTable, optional
        More unseen poses (in their own visiting order, from rest).
    folds : the k of the cross-validation over the fitted rows.
    min_shrink : the share by which an effect must shrink the gap to be named.

    Returns
    -------
    ArmDiagnosis
        Reads as ``jawgauge-diagnosis/1``: ``baseline`` ``"wire"``, ``verdict``,
        ``found`` [{``effect``, ``params``, ``where``, ``gap_before``,
        ``gap_after``}], ``candidates`` (every effect's gaps), ``model``;
        gaps are ``{"motor_rms_deg": x, "on": ...}``.
    """
    nominal = nominal or WireModel.nominal()
    signs_all = approach_signs(table.motor_deg)
    fit = ~table.heldout
    q, m, s = table.joint_deg[fit], table.motor_deg[fit], signs_all[fit]
    tests = []
    if table.heldout.any():
        tests.append((table.joint_deg[table.heldout], table.motor_deg[table.heldout], signs_all[table.heldout]))
    if heldout is not None and len(heldout):
        tests.append((heldout.joint_deg, heldout.motor_deg, approach_signs(heldout.motor_deg)))
    base = _fit(q, m, nominal)
    resid = base.predict(q) - m
    sigma = base.noise_deg_

    def gaps(effect):
        b = None if effect is None else effect_basis(effect, s)
        out = {"motor_rms_deg": _cvrms(q, m, nominal, b, folds), "on": f"{folds}-fold cross-validation over {len(q)} poses"}
        if tests:
            est = _fit(q, m, nominal, b)
            hq = np.vstack([t[0] for t in tests])
            hm = np.vstack([t[1] for t in tests])
            hb = None if effect is None else effect_basis(effect, np.vstack([t[2] for t in tests]))
            out["heldout_motor_rms_deg"] = rms(est.predict(hq, hb) - hm)
            out["heldout_poses"] = int(len(hq))
        return out

    before = gaps(None)
    candidates, best = {}, None
    for effect, (param, text) in DIAGNOSED_EFFECTS.items():
        b = effect_basis(effect, s)
        est = _fit(q, m, nominal, b)
        coef_sigma = np.sqrt(np.clip(np.diag(est.coef_cov_), 0, None))
        significant = bool(np.any(np.abs(est.coef_) > 4.0 * coef_sigma + 1e-12))
        after = gaps(effect)
        shrink = 1.0 - after["motor_rms_deg"] / before["motor_rms_deg"] if before["motor_rms_deg"] > 0 else 0.0
        candidates[effect] = {"params": {param: est.coef_.tolist(), f"{param}_sigma": coef_sigma.tolist()},
                              "gap_after": after, "shrink": shrink, "significant": significant}
        if significant and shrink >= min_shrink and (best is None or shrink > candidates[best]["shrink"]):
            best = effect
    found = []
    model = {"wire": dict(zip(nominal.to_dict(), base.params_.tolist())), "effects": {}}
    if best is not None:
        c = candidates[best]
        found.append({"effect": best, "params": {k: v for k, v in c["params"].items() if not k.endswith("_sigma")},
                      "where": _where(best, resid, s), "gap_before": before, "gap_after": c["gap_after"]})
        final = _fit(q, m, nominal, effect_basis(best, s))
        model = {"wire": dict(zip(nominal.to_dict(), final.params_.tolist())), "effects": {best: found[0]["params"]}}
    return ArmDiagnosis({
        "format": FORMAT,
        "baseline": "wire",
        "verdict": best or "none",
        "found": found,
        "baseline_gap": before,
        "final_gap": found[0]["gap_after"] if found else before,
        "noise_motor_deg": sigma,
        "candidates": candidates,
        "where_after": "" if found else f"the residuals show no structure the vocabulary explains (RMS {rms(resid):.4f} deg)",
        "model": model,
    }, residual_before_deg=resid, residual_after_deg=(final.predict(q, effect_basis(best, s)) - m) if best else resid)

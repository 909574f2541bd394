"""Seed 001's hybrid arm in 3-D: rigid shoulder and elbow, continuum wrist (constant curvature), DLS inverse.

The arm (seed Fig. 3, Table 2's lengths L1…L7, joints 1…6 of :mod:`jawgauge.control.wire`):

* joint 1, the **rotary** joint: a roll of the whole arm about its own axis;
* joints 2–4, **rigid** revolute joints: shoulder 1 (yaw), shoulder 2
  (pitch) and the elbow (pitch) — a yaw-pitch-pitch arm that places the wrist
  in 3-D;
* joints 5–6, the **continuum wrist**: two sections of arc length L5 and L6
  that bend under the constant-curvature assumption (Fig. 3b), wrist 1 in
  the yaw plane, wrist 2 in the pitch plane; the joint angle is the
  section's whole bending angle θ (curvature θ/L);
* the tool, L7, straight beyond the wrist; its tip is the end effector.

Frames: the base frame has x along the arm at rest (all joints zero), z up,
y = z × x. Every link and section starts along its local x. A rigid joint
turns its successors about its axis through its origin (joint 1: x; joint 2:
z; joints 3, 4: y). A section bending θ about a local axis ``a`` (z or y) ends
at ``s·(sin θ/θ)·x + s·((1 − cos θ)/θ)·(a × x)`` turned by θ about ``a``
(series near θ = 0). Positive pitch (about y) lowers the tip (x towards −z).

Every joint angle comes from its motor through the closed-loop wire model
(:class:`jawgauge.control.wire.WireModel`, seed Eq. 6–7: the rigid joints'
wires and the wrist's alike); :func:`motor_commands_deg` and
:func:`tip_from_motors_mm` go through it.

The inverse (:func:`solve_position`) places the tip at a 3-D point: six
joints for three coordinates, so it is redundant, and damped least squares
from the previous solution gives the smallest joint step. The damping grows
as the Jacobian's smallest singular value falls below ``singular_mm_per_rad``
(Nakamura & Hanafusa), so the step stays bounded at a singularity; joints are
held within their limits. The result says whether the point was reached (a
point beyond the joint limits or the arm's reach is not: the nearest point
found is returned, flagged ``out of workspace``) and whether the arm is near a
singularity there. ``validation/arm3d.py`` is a second implementation of the
forward kinematics written apart (products of exponentials).

Units: millimetres, degrees (the wire model's).

Examples
--------
>>> arm = HybridArm()
>>> tip_position_mm(np.zeros(6), arm).round(6).tolist()   # straight along x: the sum of the lengths
[253.55, 0.0, 0.0]
>>> q = np.array([5.0, 10.0, -20.0, 35.0, 15.0, -10.0])
>>> r = solve_position(tip_position_mm(q, arm), HOME_JOINTS_DEG, arm)
>>> r.status, bool(r.error_mm < 1e-6)
('ok', True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .arm import SEED_LINK_LENGTHS_MM
from .wire import N_JOINTS, WireModel

__all__ = [
    "JOINT_KINDS",
    "HOME_JOINTS_DEG",
    "HybridArm",
    "joint_frames",
    "end_pose",
    "tip_position_mm",
    "position_jacobian",
    "IKResult",
    "solve_position",
    "motor_commands_deg",
    "tip_from_motors_mm",
    "round_trip_error_mm",
]

#: per joint: its kind and its (local) axis
JOINT_KINDS = (("rigid", "x"), ("rigid", "z"), ("rigid", "y"), ("rigid", "y"), ("continuum", "z"), ("continuum", "y"))

#: a comfortable start for teleoperation: elbow and wrist bent, far from the stretched-arm singularity
HOME_JOINTS_DEG = (0.0, 0.0, 20.0, -35.0, 10.0, 15.0)

_AXES = {"x": np.array([1.0, 0.0, 0.0]), "y": np.array([0.0, 1.0, 0.0]), "z": np.array([0.0, 0.0, 1.0])}
#: a × x per bending axis: the direction a section's tip leaves its tangent towards
_BEND = {"y": np.array([0.0, 0.0, -1.0]), "z": np.array([0.0, 1.0, 0.0])}


def _cross(a, b) -> np.ndarray:
    """a × b of two 3-vectors (np.cross is slow on single vectors: the loop's inner step)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@dataclass(frozen=True)
class HybridArm:
    """The arm's geometry and its wire model.

    Parameters
    ----------
    link_lengths_mm : 7 lengths
        L1…L7 of seed Table 2: after the rotary joint, shoulder 1, shoulder 2,
        the elbow, the arc lengths of wrist sections 1 and 2, and the tool.
    joint_limit_deg : float
        Every joint within ±this (the seed's protocol range).
    wire : WireModel
        Motor angles ↔ joint angles.
    """

    link_lengths_mm: tuple = SEED_LINK_LENGTHS_MM
    joint_limit_deg: float = 40.0
    wire: WireModel = field(default_factory=WireModel.nominal)

    def __post_init__(self):
        lengths = tuple(float(v) for v in self.link_lengths_mm)
        if len(lengths) != N_JOINTS + 1 or not all(math.isfinite(v) and v > 0 for v in lengths):
            raise ValueError(f"the arm needs {N_JOINTS + 1} positive link lengths in mm, got {self.link_lengths_mm!r}")
        if not 0 < self.joint_limit_deg < 180:
            raise ValueError(f"joint_limit_deg must be in (0, 180), got {self.joint_limit_deg}")
        object.__setattr__(self, "link_lengths_mm", lengths)

    @property
    def reach_mm(self) -> float:
        return float(sum(self.link_lengths_mm))


def _rot(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    """Rotation about a unit axis (Rodrigues)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return _EYE3 + math.sin(angle_rad) * k + (1.0 - math.cos(angle_rad)) * (k @ k)


_EYE3 = np.eye(3)


def _arc_coefficients(theta: float) -> tuple[float, float, float, float]:
    """sin θ/θ, (1 − cos θ)/θ and their derivatives in θ (series below 1e-3 rad, exact to ~1e-18)."""
    if abs(theta) < 1e-3:
        t2 = theta * theta
        return (1.0 - t2 / 6.0 + t2 * t2 / 120.0, theta / 2.0 - theta * t2 / 24.0 + theta * t2 * t2 / 720.0,
                -theta / 3.0 + theta * t2 / 30.0, 0.5 - t2 / 8.0 + t2 * t2 / 144.0)
    s, c = math.sin(theta), math.cos(theta)
    return s / theta, (1.0 - c) / theta, (theta * c - s) / (theta * theta), (theta * s - 1.0 + c) / (theta * theta)


def _check_joints(joint_deg) -> np.ndarray:
    q = np.asarray(joint_deg, float)
    if q.shape[-1] != N_JOINTS:
        raise ValueError(f"joint angles come in rows of {N_JOINTS}, got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError("joint angles must be finite")
    return q


def joint_frames(joint_deg, arm: HybridArm = HybridArm()) -> np.ndarray:
    """The frame at the start of every joint and at the tip, ``(8, 4, 4)`` (mm) for one pose.

    Rows 0…5 are joints 1…6 (before each turns or bends), 6 the end of wrist
    section 2, 7 the tool tip. Each frame's x is the link's direction.
    """
    q = np.radians(_check_joints(joint_deg).reshape(N_JOINTS))
    L = arm.link_lengths_mm
    frames = np.empty((N_JOINTS + 2, 4, 4))
    T = np.eye(4)
    for i, (kind, axis_name) in enumerate(JOINT_KINDS):
        frames[i] = T
        a = _AXES[axis_name]
        step = np.eye(4)
        if kind == "rigid":
            step[:3, :3] = _rot(a, q[i])
            step[:3, 3] = step[:3, :3] @ np.array([L[i], 0.0, 0.0])
        else:
            sinc, cosc, _, _ = _arc_coefficients(q[i])
            step[:3, :3] = _rot(a, q[i])
            step[:3, 3] = L[i] * (sinc * _AXES["x"] + cosc * _BEND[axis_name])
        T = T @ step
    frames[N_JOINTS] = T
    tool = np.eye(4)
    tool[0, 3] = L[N_JOINTS]
    frames[N_JOINTS + 1] = T @ tool
    return frames


def end_pose(joint_deg, arm: HybridArm = HybridArm()) -> np.ndarray:
    """The tool tip's pose ``(4, 4)`` (mm) in the base frame for one pose; rows of poses give ``(N, 4, 4)``."""
    q = _check_joints(joint_deg)
    if q.ndim == 1:
        return joint_frames(q, arm)[-1]
    return np.stack([joint_frames(row, arm)[-1] for row in q.reshape(-1, N_JOINTS)]).reshape(q.shape[:-1] + (4, 4))


def tip_position_mm(joint_deg, arm: HybridArm = HybridArm()) -> np.ndarray:
    """The tool tip (the end effector) in the base frame, mm: ``(3,)`` for one pose, ``(..., 3)`` for many.

    Examples
    --------
    >>> tip_position_mm([0, 90.0, 0, 0, 0, 0], HybridArm(link_lengths_mm=(1, 1, 1, 1, 1, 1, 1))).round(9).tolist()
    [1.0, 6.0, 0.0]
    """
    return end_pose(joint_deg, arm)[..., :3, 3]


def position_jacobian(joint_deg, arm: HybridArm = HybridArm()) -> np.ndarray:
    """∂tip/∂θ, ``(3, 6)`` in mm per radian, analytic, for one pose.

    A rigid joint: ``a × (p − o)`` (its world axis a through its origin o); a
    continuum section: the derivative of its own arc in the world plus
    ``a × (p − o_end)`` for everything beyond it (o_end: the section's end).
    """
    q_deg = _check_joints(joint_deg).reshape(N_JOINTS)
    return _jacobian(joint_frames(q_deg, arm), np.radians(q_deg), arm.link_lengths_mm)


def _jacobian(frames: np.ndarray, q: np.ndarray, L) -> np.ndarray:
    p = frames[-1, :3, 3]
    J = np.empty((3, N_JOINTS))
    for i, (kind, axis_name) in enumerate(JOINT_KINDS):
        R_b, o_b = frames[i, :3, :3], frames[i, :3, 3]
        a_loc = _AXES[axis_name]
        a_w = R_b @ a_loc
        if kind == "rigid":
            J[:, i] = _cross(a_w, p - o_b)
        else:
            _, _, dsinc, dcosc = _arc_coefficients(q[i])
            d_arc = L[i] * (dsinc * _AXES["x"] + dcosc * _BEND[axis_name])
            J[:, i] = R_b @ d_arc + _cross(a_w, p - frames[i + 1, :3, 3])
    return J


@dataclass(frozen=True)
class IKResult:
    """One inverse solution: the joints, where they put the tip, and what the solver met.

    ``status``: ``"ok"`` (reached, well conditioned), ``"singular"`` (reached,
    but the Jacobian's smallest singular value is below the threshold: the
    arm can hardly move in some direction there), ``"out of workspace"``
    (not reached within ``tol_mm``: the point lies beyond the reach or the
    joint limits; the joints are the nearest point found).
    """

    joint_deg: np.ndarray
    position_mm: np.ndarray
    error_mm: float
    iterations: int
    reached: bool
    singular: bool
    min_singular_mm_per_rad: float
    at_limit: tuple

    @property
    def status(self) -> str:
        if not self.reached:
            return "out of workspace"
        return "singular" if self.singular else "ok"


def solve_position(target_mm, start_deg, arm: HybridArm = HybridArm(), *, tol_mm: float = 1e-7, max_iter: int = 100,
                   damping_mm_per_rad: float = 0.5, singular_mm_per_rad: float = 5.0, max_step_deg: float = 10.0) -> IKResult:
    """Damped least squares for the joints that put the tool tip at ``target_mm`` (3-D), from ``start_deg``.

    Parameters
    ----------
    target_mm : (3,) the point in the base frame
    start_deg : (6,) the joints to start from (the previous solution, in a loop)
    tol_mm : the tip within this of the target is reached
    damping_mm_per_rad : the damping λ where the Jacobian is well conditioned
    singular_mm_per_rad : below this smallest singular value the damping grows
        towards 10·λ + this (and the pose is reported singular)
    max_step_deg : the largest joint step of one iteration

    Examples
    --------
    >>> arm = HybridArm()
    >>> r = solve_position([400.0, 0.0, 0.0], HOME_JOINTS_DEG, arm)   # beyond the reach (253.55 mm)
    >>> r.status, bool(r.position_mm[0] < 253.56)
    ('out of workspace', True)
    """
    target = np.asarray(target_mm, float).reshape(3)
    if not np.all(np.isfinite(target)):
        raise ValueError("the target must be a finite 3-D point")
    limit = math.radians(arm.joint_limit_deg)
    q = np.clip(np.radians(_check_joints(start_deg).reshape(N_JOINTS)), -limit, limit)
    max_step = math.radians(max_step_deg)
    lam0, eps = float(damping_mm_per_rad), float(singular_mm_per_rad)
    best_q, best_err = q.copy(), math.inf
    it = 0
    for it in range(1, max_iter + 1):
        frames = joint_frames(np.degrees(q), arm)
        e = target - frames[-1, :3, 3]
        err = float(np.linalg.norm(e))
        if err < best_err:
            best_q, best_err = q.copy(), err
        if err < tol_mm:
            break
        J = _jacobian(frames, q, arm.link_lengths_mm)
        # joints at a limit that the step would push further are frozen for this step (their column dropped)
        free = ~(((q >= limit - 1e-12) & (J.T @ e > 0)) | ((q <= -limit + 1e-12) & (J.T @ e < 0)))
        Jf = J[:, free]
        sigma_min = float(np.linalg.svd(Jf, compute_uv=False)[-1]) if Jf.shape[1] >= 3 else 0.0
        lam2 = lam0 ** 2 + (max(0.0, 1.0 - (sigma_min / eps) ** 2) * (10.0 * lam0 + eps) ** 2 if sigma_min < eps else 0.0)
        dq = np.zeros(N_JOINTS)
        if Jf.shape[1]:
            dq[free] = Jf.T @ np.linalg.solve(Jf @ Jf.T + lam2 * np.eye(3), e)
        big = float(np.abs(dq).max())
        if big > max_step:
            dq *= max_step / big
        q_new = np.clip(q + dq, -limit, limit)
        if np.allclose(q_new, q, rtol=0.0, atol=1e-15):
            break  # nothing left to move: a limit or the reach's boundary
        q = q_new
    q = best_q
    p = tip_position_mm(np.degrees(q), arm)
    sv = np.linalg.svd(position_jacobian(np.degrees(q), arm), compute_uv=False)
    at_limit = tuple(bool(abs(v) >= limit - 1e-9) for v in q)
    return IKResult(np.degrees(q), p, best_err, it, best_err < tol_mm, bool(sv[-1] < eps), float(sv[-1]), at_limit)


def motor_commands_deg(joint_deg, arm: HybridArm = HybridArm()) -> np.ndarray:
    """The motor angles that set these joints, through the wire model (seed Eq. 6–7)."""
    return arm.wire.motor_angles_deg(_check_joints(joint_deg))


def tip_from_motors_mm(motor_deg, arm: HybridArm = HybridArm()) -> np.ndarray:
    """Where motor angles put the tool tip: the wire model inverse, then the forward kinematics (mm)."""
    return tip_position_mm(arm.wire.joint_angles_deg(np.asarray(motor_deg, float)), arm)


def round_trip_error_mm(joint_deg, arm: HybridArm = HybridArm(), *, start_deg=HOME_JOINTS_DEG) -> np.ndarray:
    """For each pose: forward, then the inverse from ``start_deg``, then forward again; the tip's distance (mm).

    The arm is redundant, so the joints found may differ from the pose's; the
    tip must not. Poses the inverse could not reach give ``nan``.
    """
    q = np.atleast_2d(_check_joints(joint_deg))
    out = np.empty(len(q))
    for k, row in enumerate(q):
        target = tip_position_mm(row, arm)
        r = solve_position(target, start_deg, arm, max_iter=300)
        out[k] = float(np.linalg.norm(tip_position_mm(r.joint_deg, arm) - target)) if r.reached else math.nan
    return out

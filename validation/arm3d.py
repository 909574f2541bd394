"""Seed 001's hybrid arm in 3-D by a second implementation: products of exponentials, written apart.

Written apart from :mod:`jawgauge.control.kinematics3d` (which chains one
homogeneous transform per link): here the rigid joints are **screws in the
space frame** at the home pose (all joints zero, the arm straight along x)
and the continuum wrist sections are **body twists integrated over their arc
length** (a section of constant curvature is the exponential of the twist
"move along the tangent at unit speed while turning at the curvature"):

    T(θ) = e^[S1]θ1 · e^[S2]θ2 · e^[S3]θ3 · e^[S4]θ4 · M4 · e^[V5]L5 · e^[V6]L6 · Tool

with S1 the x axis through the base, S2 the z axis through (L1, 0, 0), S3
and S4 the y axis through (L1+L2, 0, 0) and (L1+L2+L3, 0, 0), M4 the wrist's
home frame at (L1+…+L4, 0, 0), V5 = (ω = (0, 0, θ5/L5), v = (1, 0, 0)),
V6 = (ω = (0, θ6/L6, 0), v = (1, 0, 0)) and Tool a translation by L7 along x.
The exponential of a twist is the closed form of Lynch & Park (2017, Prop.
3.25) with its own series near zero. Plain Python ``math`` on nested lists,
one pose at a time; the joint angles from motor angles come from
:mod:`jawgauge.validation.arm_poses`' own wire model, inverted here by
bisection (not the project's closed form). Nothing here imports the project's
control code.

Units: millimetres and degrees.

Examples
--------
>>> [round(v, 6) for v in tip_mm([0.0] * 6)]
[253.55, 0.0, 0.0]
>>> [round(v, 9) for v in tip_mm([0.0, 90.0, 0, 0, 0, 0], lengths_mm=(1, 1, 1, 1, 1, 1, 1))]
[1.0, 6.0, 0.0]
"""

from __future__ import annotations

import math

from .arm_poses import SEED_TABLE5_MM, motor_angles

__all__ = ["SEED_LENGTHS_MM", "twist_exp", "tip_mm", "pose", "joints_from_motors", "tip_from_motors_mm"]

#: seed 001 Table 2's lengths L1…L7 (mm), typed in again
SEED_LENGTHS_MM = (63.53, 19.09, 38.49, 49.04, 37.40, 26.00, 20.00)


def _matmul(A, B):
    return [[sum(A[i][k] * B[k][j] for k in range(4)) for j in range(4)] for i in range(4)]


def _skew(w):
    return [[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]]


def _m3(A, B):
    return [[sum(A[i][k] * B[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def _mv(A, v):
    return [sum(A[i][k] * v[k] for k in range(3)) for i in range(3)]


def twist_exp(omega, v, t: float = 1.0):
    """e^([ξ]t) for the twist ξ = (ω, v) (ω not necessarily unit): a 4×4 nested list.

    R = I + (sin θ/θ)[w] + ((1 − cos θ)/θ²)[w]², p = (I·t + ((1 − cos θ)/θ²)[w]·t + ((θ − sin θ)/θ³)[w]²·t) v
    with w = ω·t, θ = |w|.

    Examples
    --------
    >>> T = twist_exp((0.0, 0.0, math.pi / 2), (1.0, 0.0, 0.0))   # a quarter circle of radius 2/pi
    >>> [round(T[0][3], 9), round(T[1][3], 9)] == [round(2 / math.pi, 9), round(2 / math.pi, 9)]
    True
    """
    w = [float(c) * t for c in omega]
    u = [float(c) * t for c in v]
    th = math.sqrt(sum(c * c for c in w))
    if th < 1e-4:
        a = 1.0 - th * th / 6.0 + th ** 4 / 120.0
        b = 0.5 - th * th / 24.0 + th ** 4 / 720.0
        c = 1.0 / 6.0 - th * th / 120.0 + th ** 4 / 5040.0
    else:
        a = math.sin(th) / th
        b = (1.0 - math.cos(th)) / (th * th)
        c = (th - math.sin(th)) / th ** 3
    W = _skew(w)
    W2 = _m3(W, W)
    eye = [[1.0 if i == j else 0.0 for j in range(3)] for i in range(3)]
    R = [[eye[i][j] + a * W[i][j] + b * W2[i][j] for j in range(3)] for i in range(3)]
    G = [[eye[i][j] + b * W[i][j] + c * W2[i][j] for j in range(3)] for i in range(3)]
    p = _mv(G, u)
    return [R[0] + [p[0]], R[1] + [p[1]], R[2] + [p[2]], [0.0, 0.0, 0.0, 1.0]]


def _screw(axis, point):
    """A revolute screw (ω, v = −ω × q) through ``point`` along unit ``axis``."""
    w = list(axis)
    q = list(point)
    return w, [-(w[1] * q[2] - w[2] * q[1]), -(w[2] * q[0] - w[0] * q[2]), -(w[0] * q[1] - w[1] * q[0])]


def pose(joints_deg, lengths_mm=SEED_LENGTHS_MM):
    """The tool tip's pose (4×4 nested list, mm) for joints θ1…θ6 (deg)."""
    L = [float(v) for v in lengths_mm]
    th = [math.radians(float(v)) for v in joints_deg]
    screws = [_screw((1.0, 0.0, 0.0), (0.0, 0.0, 0.0)), _screw((0.0, 0.0, 1.0), (L[0], 0.0, 0.0)),
              _screw((0.0, 1.0, 0.0), (L[0] + L[1], 0.0, 0.0)), _screw((0.0, 1.0, 0.0), (L[0] + L[1] + L[2], 0.0, 0.0))]
    T = [[1.0 if i == j else 0.0 for j in range(4)] for i in range(4)]
    for (w, v), q in zip(screws, th[:4]):
        T = _matmul(T, twist_exp(w, v, q))
    M4 = [[1.0, 0.0, 0.0, L[0] + L[1] + L[2] + L[3]], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
    T = _matmul(T, M4)
    T = _matmul(T, twist_exp((0.0, 0.0, th[4] / L[4]), (1.0, 0.0, 0.0), L[4]))
    T = _matmul(T, twist_exp((0.0, th[5] / L[5], 0.0), (1.0, 0.0, 0.0), L[5]))
    tool = [[1.0, 0.0, 0.0, L[6]], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
    return _matmul(T, tool)


def tip_mm(joints_deg, lengths_mm=SEED_LENGTHS_MM) -> list:
    """The tool tip (mm) for joints θ1…θ6 (deg)."""
    T = pose(joints_deg, lengths_mm)
    return [T[0][3], T[1][3], T[2][3]]


def joints_from_motors(motors_deg, params_mm=None, *, limit_deg: float = 179.0) -> list:
    """θ1…θ6 from θd1…θd6 by bisection on the wire model's rows, joint after joint (each row is monotonic in its own joint).

    Examples
    --------
    >>> q = [10.0, -20.0, 5.0, 30.0, -35.0, 12.0]
    >>> [round(v, 9) for v in joints_from_motors(motor_angles(SEED_TABLE5_MM, q))] == q
    True
    """
    p = dict(SEED_TABLE5_MM if params_mm is None else params_mm)
    target = [float(m) for m in motors_deg]
    q = [target[0] * p["D"] / p["d"]] + [0.0] * 5
    for j in range(1, 6):
        lo, hi = -limit_deg, limit_deg
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            q[j] = mid
            if motor_angles(p, q)[j] < target[j]:
                lo = mid
            else:
                hi = mid
            if hi - lo < 1e-13:
                break
        q[j] = 0.5 * (lo + hi)
    return q


def tip_from_motors_mm(motors_deg, params_mm=None, lengths_mm=SEED_LENGTHS_MM) -> list:
    """Where the motor angles put the tool tip (mm): bisection through the wire model, then the exponentials."""
    return tip_mm(joints_from_motors(motors_deg, params_mm), lengths_mm)

"""Poses tables of seed 001's arm made by a second implementation of the wire model.

Written apart from :mod:`jawgauge.control.wire`, from the paper's matrix form
(Eq. 6): row j of the lower-triangular matrix holds ΔL_ij(θ_i) for the proximal
joints i ≤ j, and θd_j = 180/(π·R)·Σ_i ΔL_ij, θd_1 = (d/D)·θ1. Plain Python
``math`` on one pose at a time, its own parameter handling and its own CSV
writer (the standard library's ``csv``), so that a mistake in the project's
model, its poses reader or its writer does not repeat here. Nothing here
imports :mod:`jawgauge`.

A table is what a lab would record: joint angles as a camera measures them
(true angle plus Gaussian noise), motor angles from the encoders (the true
model's motor angle, rounded to the encoder's step), one row per pose, and an
optional ``heldout`` column marking poses kept out of the fit.

Examples
--------
>>> true = dict(SEED_TABLE5_MM, R=3.1)
>>> rows = poses_rows(true, seed_protocol(), joint_noise_deg=0.0, encoder_step_deg=0.0)
>>> len(rows), round(rows[16]["motor1_deg"], 6)
(102, 20.0)
"""

from __future__ import annotations

import csv
import math
import os
import random
import tempfile

__all__ = ["SEED_TABLE5_MM", "seed_protocol", "random_poses", "motor_angles", "poses_rows", "write_poses_table"]

#: seed 001 Table 5, theoretical values (mm), typed in again from the paper
SEED_TABLE5_MM = {
    "d": 14.0, "D": 28.0, "R": 3.0, "h2": 2.18, "h23": 1.01, "h24": 2.18, "h25": 1.7, "h26": 1.7,
    "h3": 2.18, "h34": 1.01, "h35": 1.7, "h36": 1.7, "h4": 2.18, "h45": 1.7, "h46": 1.7,
    "h5": 1.7, "h56": 1.7, "h6": 1.7, "r": 0.8,
}


def _sgn(x: float) -> float:
    x = float(x)
    return float((x > 0) - (x < 0))


def _delta_l(h: float, r: float, theta_deg: float) -> float:
    """Eq. 4/5: one joint's share of one wire's length change (mm)."""
    t = math.radians(theta_deg)
    return 2.0 * h * math.sin(t / 2.0) + _sgn(theta_deg) * (2.0 * r - 2.0 * r * math.cos(t / 2.0))


def _lever(p: dict, i: int, j: int) -> float:
    return p["h%d" % i] if i == j else p["h%d%d" % (i, j)]


def motor_angles(p: dict, joints_deg) -> list:
    """θd1…θd6 (deg) of one pose θ1…θ6 (deg), by the rows of Eq. 6."""
    th = list(joints_deg)
    out = [p["d"] / p["D"] * th[0]]
    for j in range(2, 7):
        row = [_delta_l(_lever(p, i, j), p["r"], th[i - 1]) for i in range(2, j + 1)]
        out.append(180.0 / (math.pi * p["R"]) * sum(row))
    return out


def seed_protocol(range_deg: float = 40.0, step_deg: float = 5.0) -> list:
    """Each joint in turn from −range to +range in steps, the others at zero (seed §3.2.2)."""
    n = int(round(2 * range_deg / step_deg)) + 1
    poses = []
    for j in range(6):
        for k in range(n):
            q = [0.0] * 6
            q[j] = -range_deg + k * step_deg
            poses.append(q)
    return poses


def random_poses(n: int, seed: int, range_deg: float = 40.0) -> list:
    """``n`` poses with every joint uniform in ±range (the seed's "randomly selected within the joint limits")."""
    g = random.Random(seed)
    return [[g.uniform(-range_deg, range_deg) for _ in range(6)] for _ in range(n)]


def poses_rows(p: dict, poses, *, joint_noise_deg: float, encoder_step_deg: float, seed: int = 0, heldout=None) -> list:
    """One dict per pose: noisy joint angles, encoder motor angles, the noise σ (and ``heldout`` if given)."""
    g = random.Random(seed)
    rows = []
    for k, q in enumerate(poses):
        m = motor_angles(p, q)
        if encoder_step_deg > 0:
            m = [encoder_step_deg * round(v / encoder_step_deg) for v in m]
        row = {}
        for i in range(6):
            row["joint%d_deg" % (i + 1)] = q[i] + (g.gauss(0.0, joint_noise_deg) if joint_noise_deg > 0 else 0.0)
        for i in range(6):
            row["motor%d_deg" % (i + 1)] = m[i]
        if joint_noise_deg > 0:
            for i in range(6):
                row["joint%d_sigma_deg" % (i + 1)] = joint_noise_deg
        if heldout is not None:
            row["heldout"] = int(heldout[k])
        rows.append(row)
    return rows


def write_poses_table(path, rows) -> str:
    """Write ``rows`` as CSV with the standard library (temp file + rename)."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".poses.", suffix=".tmp", dir=folder)
    with os.fdopen(fd, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for row in rows:
            w.writerow({k: repr(v) if isinstance(v, float) else v for k, v in row.items()})
    os.replace(tmp, path)
    return path

"""The poses table of a multi-joint arm (docs/identification.md, "Poses table"; seed 001): one row per static pose.

Columns ``joint1_deg … joint6_deg`` (joint angles, from vision) and
``motor1_deg … motor6_deg`` (motor angles from the drive's encoders, at rest),
optional ``joint{i}_sigma_deg`` (1-σ of each joint angle) and, an extension,
``heldout`` (0/1: 1 marks a pose kept out of the fit and used only to test
the identified model's predictions). Rows are in the order the poses were
visited, starting from rest: a motor's direction of approach to a pose is the
sign of its change from the row before (see :func:`approach_signs`).

Examples
--------
>>> import tempfile, pathlib
>>> p = pathlib.Path(tempfile.mkdtemp()) / "poses.csv"
>>> t = PosesTable(np.zeros((2, 6)) + [[1], [2]], np.ones((2, 6)))
>>> _ = write_poses_csv(p, t)
>>> read_poses_csv(p).joint_deg[:, 0].tolist()
[1.0, 2.0]
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .io import InputError, check_rows, read_csv_columns, write_csv

__all__ = ["N_JOINTS", "JOINT_COLUMNS", "MOTOR_COLUMNS", "SIGMA_COLUMNS", "PosesTable", "read_poses_csv", "write_poses_csv", "approach_signs"]

N_JOINTS = 6
JOINT_COLUMNS = tuple(f"joint{i}_deg" for i in range(1, N_JOINTS + 1))
MOTOR_COLUMNS = tuple(f"motor{i}_deg" for i in range(1, N_JOINTS + 1))
SIGMA_COLUMNS = tuple(f"joint{i}_sigma_deg" for i in range(1, N_JOINTS + 1))


@dataclass(frozen=True)
class PosesTable:
    """Joint and motor angles of static poses: ``(N, 6)`` arrays in degrees.

    ``sigma_deg`` is ``(N, 6)`` or None; ``heldout`` ``(N,)`` bool (all False
    when the table has no such column); ``path`` where it was read from.
    """

    joint_deg: np.ndarray
    motor_deg: np.ndarray
    sigma_deg: np.ndarray | None = None
    heldout: np.ndarray | None = None
    path: Path | None = None

    def __post_init__(self):
        q = np.asarray(self.joint_deg, float)
        m = np.asarray(self.motor_deg, float)
        if q.ndim != 2 or q.shape[1] != N_JOINTS or m.shape != q.shape:
            raise ValueError(f"joint_deg and motor_deg must both be (N, {N_JOINTS}), got {q.shape} and {m.shape}")
        object.__setattr__(self, "joint_deg", q)
        object.__setattr__(self, "motor_deg", m)
        if self.sigma_deg is not None:
            object.__setattr__(self, "sigma_deg", np.broadcast_to(np.asarray(self.sigma_deg, float), q.shape).copy())
        held = np.zeros(len(q), bool) if self.heldout is None else np.asarray(self.heldout, bool).reshape(-1)
        if held.shape != (len(q),):
            raise ValueError("heldout must have one entry per pose")
        object.__setattr__(self, "heldout", held)

    def __len__(self) -> int:
        return len(self.joint_deg)

    def subset(self, mask) -> "PosesTable":
        mask = np.asarray(mask, bool)
        return PosesTable(self.joint_deg[mask], self.motor_deg[mask], None if self.sigma_deg is None else self.sigma_deg[mask],
                          self.heldout[mask], self.path)

    def columns(self) -> dict:
        cols = {n: self.joint_deg[:, i] for i, n in enumerate(JOINT_COLUMNS)}
        cols.update({n: self.motor_deg[:, i] for i, n in enumerate(MOTOR_COLUMNS)})
        if self.sigma_deg is not None:
            cols.update({n: self.sigma_deg[:, i] for i, n in enumerate(SIGMA_COLUMNS)})
        if self.heldout.any():
            cols["heldout"] = self.heldout.astype(np.int64)
        return cols


def read_poses_csv(path) -> PosesTable:
    """Read a poses table, strictly (:func:`jawgauge.io.read_csv_columns`).

    Raises
    ------
    InputError
        A missing column, a cell that is not a number, a negative σ, a
        ``heldout`` other than 0/1, σ columns for only some joints; naming the
        file and the line.
    """
    c = read_csv_columns(path, JOINT_COLUMNS + MOTOR_COLUMNS, SIGMA_COLUMNS + ("heldout",), integer=("heldout",))
    have = [n for n in SIGMA_COLUMNS if n in c]
    if have and len(have) != N_JOINTS:
        missing = [n for n in SIGMA_COLUMNS if n not in c]
        raise InputError(path, f"sigma columns for only some joints (missing {', '.join(missing)})", "give joint{i}_sigma_deg for all six joints or for none", line=1)
    sigma = None
    if have:
        sigma = np.column_stack([c[n] for n in SIGMA_COLUMNS])
        check_rows(path, (sigma < 0).any(axis=1), "a joint sigma is negative", "write each 1-sigma as zero or more")
    held = None
    if "heldout" in c:
        check_rows(path, ~np.isin(c["heldout"], (0, 1)), lambda i: f"heldout is {c['heldout'][i]}, not 0 or 1", "write heldout as 0 (fit) or 1 (test only)")
        held = c["heldout"].astype(bool)
    return PosesTable(np.column_stack([c[n] for n in JOINT_COLUMNS]), np.column_stack([c[n] for n in MOTOR_COLUMNS]), sigma, held, Path(path))


def write_poses_csv(path, table: PosesTable) -> Path:
    """Write a poses table (temp file + rename); ``heldout`` only when some pose is held out."""
    return write_csv(path, table.columns(), formats={n: "%.9g" for n in JOINT_COLUMNS + MOTOR_COLUMNS})


def approach_signs(motor_deg, *, rest_deg=None, min_step_deg: float = 0.0) -> np.ndarray:
    """Per pose and motor, the direction the motor last moved in to get there: +1, −1 or 0 (never moved yet).

    The arm starts at ``rest_deg`` (default all zero); a motor that moves by
    ``min_step_deg`` or less between two rows keeps its direction.

    Examples
    --------
    >>> approach_signs([[0, 0, 0, 0, 0, 0], [2, 0, 0, 0, 0, 0], [2, 0, 0, 0, 0, 0], [1, 0, 0, 0, 0, 0]])[:, 0].tolist()
    [0.0, 1.0, 1.0, -1.0]
    """
    m = np.asarray(motor_deg, float)
    prev = np.zeros(m.shape[1]) if rest_deg is None else np.asarray(rest_deg, float)
    diff = np.diff(np.vstack([prev, m]), axis=0)
    step = np.where(np.abs(diff) > min_step_deg, np.sign(diff), 0.0)
    out = np.zeros_like(m)
    last = np.zeros(m.shape[1])
    for k in range(len(m)):
        last = np.where(step[k] != 0, step[k], last)
        out[k] = last
    return out

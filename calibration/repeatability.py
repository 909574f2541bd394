"""Repeatability and accuracy of attained positions (ISO 9283; seed 001 §3.2.3, the contract's RP).

For the n positions attained at one target: the barycentre x̄; l_j the distance
of position j to it; ``RP = l̄ + 3·S_l`` with ``S_l`` the standard deviation of
the l_j (n − 1); ``AP`` the distance of the barycentre to the commanded position.
Repeatability is scatter, accuracy is bias: a wrong kinematic model moves the
barycentre (AP) and leaves the scatter (RP) to the motors, the encoders and
the joints' play.

Examples
--------
>>> pos = np.array([[0.0, 0, 0], [1.0, 0, 0], [0.0, 1, 0], [1.0, 1, 0]])
>>> r = repeatability(pos, commanded_m=[0.5, 0.5, 1.0])
>>> round(r["rp_m"], 6), round(r["ap_m"], 6), r["n"]
(0.707107, 1.0, 4)
"""

from __future__ import annotations

import numpy as np

__all__ = ["repeatability", "repeatability_by_target"]


def repeatability(positions_m, *, commanded_m=None) -> dict:
    """RP (and AP) of positions attained at one target: ``{"n", "barycentre_m", "l_mean_m", "s_l_m", "rp_m", "ap_m"}``.

    Positions are ``(n, 2)`` or ``(n, 3)`` (2-D ones get z = 0); n ≥ 2.
    """
    p = np.atleast_2d(np.asarray(positions_m, float))
    if p.shape[1] == 2:
        p = np.column_stack([p, np.zeros(len(p))])
    if p.shape[1] != 3 or len(p) < 2:
        raise ValueError("repeatability needs two or more positions of 2 or 3 coordinates")
    bary = p.mean(axis=0)
    l = np.linalg.norm(p - bary, axis=1)
    s = float(np.std(l, ddof=1))
    ap = None
    if commanded_m is not None:
        c = np.asarray(commanded_m, float)
        c = np.r_[c, 0.0] if c.size == 2 else c
        ap = float(np.linalg.norm(bary - c))
    return {"n": int(len(p)), "barycentre_m": bary.tolist(), "l_mean_m": float(l.mean()), "s_l_m": s, "rp_m": float(l.mean() + 3.0 * s), "ap_m": ap}


def repeatability_by_target(target_ids, positions_m, *, commanded_m=None) -> list:
    """One :func:`repeatability` per target, in the order targets are first reached (the contract's ``targets``).

    ``commanded_m`` maps a target id to its commanded position (optional).
    """
    ids = list(target_ids)
    p = np.asarray(positions_m, float)
    order = list(dict.fromkeys(ids))
    out = []
    for t in order:
        rows = [k for k, i in enumerate(ids) if i == t]
        r = repeatability(p[rows], commanded_m=None if commanded_m is None else commanded_m.get(t))
        out.append({"id": t, **r})
    return out

"""Seed 001's closed-loop wire model of the six-joint arm (Guo et al. 2025, Eq. 3–7).

The six joint angles θ1…θ6 map to the six motor angles θd1…θd6:

* θd1 = (d/D)·θ1 (the rotary joint, a gear pair);
* for j = 2…6 the drive wire of joint j changes length by
  ΔLdj = Σ_{i=2..j} [2·h_ij·sin(θi/2) + sgn(θi)·(2r − 2r·cos(θi/2))]
  (h_jj written ``hj``: joint j's own lever; h_ij, i < j, the coupling of the
  proximal joint i into wire j), and θdj = 180/(π·R)·ΔLdj.

The matrix of Eq. 6 is lower triangular, so the inverse (motor → joint angles)
is solved joint by joint, each in closed form (:func:`joint_angles_deg`).

What the motor angles can tell (:func:`ratio_groups`): θd1 depends on d and D
only through d/D, and θdj (j ≥ 2) on the h's, r and R only through h/R and r/R.
Scaling (d, D) together, or (R, every h, r) together, leaves every motor angle
unchanged: of the 19 parameters only 17 combinations can be identified from any
data, and the Jacobian with respect to the parameters has rank 17 at best
(:func:`jacobian_rank`).

Units: angles in degrees, lengths in millimetres. The joint angle's sign is the
arm's own (positive is the direction a positive motor angle turns the joint).

Examples
--------
>>> m = WireModel.nominal()
>>> theta = np.array([10.0, 20.0, -15.0, 5.0, 30.0, -40.0])
>>> motors = m.motor_angles_deg(theta)
>>> np.allclose(m.joint_angles_deg(motors), theta)
True
>>> jacobian_rank(protocol_joint_angles_deg(), m.vector)[0]
17
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from jawgauge.io import InputError

__all__ = [
    "N_JOINTS",
    "JOINT_NAMES",
    "PARAMETER_NAMES",
    "TABLE5_NOMINAL_MM",
    "lever_name",
    "WireModel",
    "motor_angles_deg",
    "joint_angles_deg",
    "parameter_jacobian",
    "joint_jacobian",
    "coupling_table",
    "format_coupling_table",
    "ratio_groups",
    "jacobian_rank",
    "protocol_joint_angles_deg",
]

N_JOINTS = 6

#: Seed Table 1's names of the joints 1…6.
JOINT_NAMES = ("rotary joint", "shoulder joint 1", "shoulder joint 2", "elbow joint", "wrist joint 1", "wrist joint 2")


def lever_name(i: int, j: int) -> str:
    """The name of the lever of proximal joint ``i`` in the wire of joint ``j`` (2 ≤ i ≤ j ≤ 6).

    Examples
    --------
    >>> lever_name(2, 2), lever_name(3, 5)
    ('h2', 'h35')
    """
    if not 2 <= i <= j <= N_JOINTS:
        raise ValueError(f"levers exist for 2 <= i <= j <= 6, got i={i}, j={j}")
    return f"h{i}" if i == j else f"h{i}{j}"


#: The 19 parameters in seed Table 5's order.
PARAMETER_NAMES = ("d", "D", "R") + tuple(lever_name(i, j) for i in range(2, 7) for j in range(i, 7)) + ("r",)

#: Seed Table 5, "theoretical value" (mm): the nominal model.
TABLE5_NOMINAL_MM = {
    "d": 14.0, "D": 28.0, "R": 3.0,
    "h2": 2.18, "h23": 1.01, "h24": 2.18, "h25": 1.7, "h26": 1.7,
    "h3": 2.18, "h34": 1.01, "h35": 1.7, "h36": 1.7,
    "h4": 2.18, "h45": 1.7, "h46": 1.7,
    "h5": 1.7, "h56": 1.7,
    "h6": 1.7,
    "r": 0.8,
}

_INDEX = {name: k for k, name in enumerate(PARAMETER_NAMES)}
# (wire j, joint i) → position of h_ij in the parameter vector, for j, i in 2..6 (0-based 1..5)
_LEVER = np.full((N_JOINTS, N_JOINTS), -1, dtype=int)
for _i in range(2, 7):
    for _j in range(_i, 7):
        _LEVER[_j - 1, _i - 1] = _INDEX[lever_name(_i, _j)]
_D, _DD, _R, _r = _INDEX["d"], _INDEX["D"], _INDEX["R"], _INDEX["r"]


def _as_params(params) -> np.ndarray:
    """A parameter vector (…, 19) from an array or a name → mm mapping."""
    if isinstance(params, Mapping):
        return np.array([float(params[n]) for n in PARAMETER_NAMES])
    if isinstance(params, WireModel):
        return params.vector
    p = np.asarray(params, dtype=float)
    if p.shape[-1] != len(PARAMETER_NAMES):
        raise ValueError(f"a parameter vector has {len(PARAMETER_NAMES)} entries ({', '.join(PARAMETER_NAMES)}), got shape {p.shape}")
    return p


def _as_joints(joint_deg) -> np.ndarray:
    q = np.asarray(joint_deg, dtype=float)
    if q.shape[-1] != N_JOINTS:
        raise ValueError(f"joint angles come in rows of {N_JOINTS}, got shape {q.shape}")
    return q


def _lever_matrix(p: np.ndarray) -> np.ndarray:
    """(…, 6, 6): ``H[..., j, i] = h_ij`` (0-based rows/columns 1..5), zero elsewhere."""
    H = np.zeros(p.shape[:-1] + (N_JOINTS, N_JOINTS))
    rows, cols = np.nonzero(_LEVER >= 0)
    H[..., rows, cols] = p[..., _LEVER[rows, cols]]
    return H


def _wire_terms(q_deg: np.ndarray):
    """Per joint: ``2 sin(θ/2)`` and ``sgn(θ)·2(1 − cos(θ/2))`` (the lever and the r term, per mm)."""
    half = np.radians(q_deg) / 2.0
    return 2.0 * np.sin(half), np.sign(q_deg) * 2.0 * (1.0 - np.cos(half))


def motor_angles_deg(joint_deg, params) -> np.ndarray:
    """The wire model forward: joint angles → motor angles (seed Eq. 6–7).

    Parameters
    ----------
    joint_deg : (..., 6) array
        θ1…θ6 in degrees.
    params : (19,) or (P, 19) array, or a name → mm mapping
        The parameters in :data:`PARAMETER_NAMES` order. With P parameter sets
        the result gains a leading axis of P (a particle swarm is evaluated in
        one call).

    Returns
    -------
    ndarray
        θd1…θd6 in degrees, shape ``joint_deg.shape`` (or ``(P,) + joint_deg.shape``).

    Examples
    --------
    >>> float(motor_angles_deg([[20.0, 0, 0, 0, 0, 0]], TABLE5_NOMINAL_MM)[0, 0])
    10.0
    """
    p = _as_params(params)
    q = _as_joints(joint_deg)
    s, c = _wire_terms(q)
    batch = p.shape[:-1]
    pb = p.reshape(batch + (1,) * (q.ndim - 1) + (p.shape[-1],))
    H = _lever_matrix(pb)  # (..., 6, 6)
    levers = np.einsum("...ji,...i->...j", H, s)
    r_term = np.cumsum(np.where(np.arange(N_JOINTS) >= 1, c, 0.0), axis=-1)
    dl = levers + pb[..., _r, None] * r_term
    out = dl * (180.0 / (math.pi * pb[..., _R, None]))
    out[..., 0] = pb[..., _D] / pb[..., _DD] * q[..., 0]
    return out


def joint_angles_deg(motor_deg, params) -> np.ndarray:
    """The wire model inverse: motor angles → joint angles, joint by joint in closed form.

    The matrix is lower triangular: θ1 = θd1·D/d; for j ≥ 2 the proximal
    joints' share of wire j is taken off ΔLdj and the joint's own
    ``2h·sin(x) + sgn·2r(1 − cos x)`` (x = θj/2, odd in θj and monotonic for
    |θj| < 180°) is inverted: for c ≥ 0, ``x = φ + asin((c/2 − r)/ρ)`` with
    ``ρ = √(h² + r²)``, ``φ = atan2(r, h)``.

    Examples
    --------
    >>> float(joint_angles_deg([[10.0, 0, 0, 0, 0, 0]], TABLE5_NOMINAL_MM)[0, 0])
    20.0
    """
    p = _as_params(params)
    if p.ndim != 1:
        raise ValueError("joint_angles_deg takes one parameter set")
    m = np.asarray(motor_deg, dtype=float)
    if m.shape[-1] != N_JOINTS:
        raise ValueError(f"motor angles come in rows of {N_JOINTS}, got shape {m.shape}")
    q = np.zeros_like(m)
    q[..., 0] = m[..., 0] * p[_DD] / p[_D]
    dl = m * (math.pi * p[_R] / 180.0)
    r = p[_r]
    for j in range(1, N_JOINTS):
        s, c = _wire_terms(q[..., 1:j])
        levers = p[_LEVER[j, 1:j]]
        own = dl[..., j] - (s @ levers if j > 1 else 0.0) - r * (c.sum(axis=-1) if j > 1 else 0.0)
        h = p[_LEVER[j, j]]
        rho, phi = math.hypot(h, r), math.atan2(r, h)
        arg = (np.abs(own) / 2.0 - r) / rho
        if np.any(arg > 1.0):
            raise ValueError(f"motor {j + 1}: the wire length change is beyond what joint {j + 1} can take up (|θ| ≥ 180°)")
        q[..., j] = np.sign(own) * np.degrees(2.0 * (phi + np.arcsin(arg)))
    return q


def parameter_jacobian(joint_deg, params) -> np.ndarray:
    """∂θd/∂p (deg per mm): shape ``(N, 6, 19)`` for joint angles ``(N, 6)``.

    Analytic: ∂θd1/∂d = θ1/D, ∂θd1/∂D = −d·θ1/D²; for j ≥ 2, with K = 180/(πR),
    ∂θdj/∂h_ij = K·2sin(θi/2), ∂θdj/∂r = K·Σ_i sgn(θi)·2(1 − cos(θi/2)),
    ∂θdj/∂R = −θdj/R.

    Examples
    --------
    >>> J = parameter_jacobian([[20.0, 0, 0, 0, 0, 0]], TABLE5_NOMINAL_MM)
    >>> J.shape, float(J[0, 0, 0])
    ((1, 6, 19), 0.7142857142857143)
    """
    p = _as_params(params)
    q = np.atleast_2d(_as_joints(joint_deg))
    s, c = _wire_terms(q)
    n = len(q)
    J = np.zeros((n, N_JOINTS, len(PARAMETER_NAMES)))
    J[:, 0, _D] = q[:, 0] / p[_DD]
    J[:, 0, _DD] = -p[_D] * q[:, 0] / p[_DD] ** 2
    K = 180.0 / (math.pi * p[_R])
    motors = motor_angles_deg(q, p)
    for j in range(1, N_JOINTS):
        for i in range(1, j + 1):
            J[:, j, _LEVER[j, i]] = K * s[:, i]
        J[:, j, _r] = K * c[:, 1:j + 1].sum(axis=1)
        J[:, j, _R] = -motors[:, j] / p[_R]
    return J


def joint_jacobian(joint_deg, params) -> np.ndarray:
    """∂θd/∂θ (deg per deg): shape ``(N, 6, 6)``, lower triangular (seed Eq. 6's structure).

    Examples
    --------
    >>> Jq = joint_jacobian([[0.0] * 6], TABLE5_NOMINAL_MM)[0]
    >>> round(float(Jq[0, 0]), 3), bool(np.allclose(np.triu(Jq, 1), 0))
    (0.5, True)
    """
    p = _as_params(params)
    q = np.atleast_2d(_as_joints(joint_deg))
    half = np.radians(q) / 2.0
    ds = np.cos(half) * math.pi / 180.0  # d(2 sin(θ/2))/dθ, θ in degrees
    dc = np.sign(q) * np.sin(half) * math.pi / 180.0  # d(sgn·2(1 − cos(θ/2)))/dθ
    K = 180.0 / (math.pi * p[_R])
    Jq = np.zeros((len(q), N_JOINTS, N_JOINTS))
    Jq[:, 0, 0] = p[_D] / p[_DD]
    for j in range(1, N_JOINTS):
        for i in range(1, j + 1):
            Jq[:, j, i] = K * (p[_LEVER[j, i]] * ds[:, i] + p[_r] * dc[:, i])
    return Jq


def coupling_table(params=TABLE5_NOMINAL_MM, joint_deg=None) -> np.ndarray:
    """Seed Table 1 derived from the model: ``T[j, i]`` says what moving joint ``i`` does to joint ``j``'s drive.

    ``"self"`` on the diagonal, ``"coupled"`` where ∂θdj/∂θi ≠ 0 (a proximal
    joint's motion changes the distal joint's wire), ``"none"`` elsewhere.
    Evaluated at a generic pose (default every joint at 10°) where no
    derivative vanishes by accident.

    Examples
    --------
    >>> t = coupling_table()
    >>> t[3, 1], t[1, 3], t[3, 0]
    ('coupled', 'none', 'none')
    """
    q = np.full((1, N_JOINTS), 10.0) if joint_deg is None else np.atleast_2d(joint_deg)
    Jq = np.abs(joint_jacobian(q, params)).max(axis=0)
    table = np.where(Jq > 1e-12, "coupled", "none").astype(object)
    np.fill_diagonal(table, "self")
    return table


def format_coupling_table(table=None) -> str:
    """Seed Table 1's layout: ◎ self, √ the proximal joint (column) moves the distal one's (row) drive, × no coupling.

    Examples
    --------
    >>> print(format_coupling_table().splitlines()[3])
    shoulder joint 2   ×  √  ◎  ×  ×  ×
    """
    table = coupling_table() if table is None else table
    mark = {"self": "◎", "coupled": "√", "none": "×"}
    width = max(len(n) for n in JOINT_NAMES)
    head = " " * (width + 2) + "  ".join(str(i + 1) for i in range(N_JOINTS))
    rows = [f"{name:<{width}}  " + "  ".join(mark[v] for v in row) for name, row in zip(JOINT_NAMES, table)]
    return "\n".join([head] + rows)


def ratio_groups() -> tuple:
    """The model's two scale invariances, analytically: ``((names, words), ...)``.

    Scaling every parameter of a group by the same factor leaves every motor
    angle unchanged (θd1 = (d/D)·θ1; θdj = 180/(π·R)·ΔLdj with ΔLdj linear in
    the h's and r), so only ratios within a group can be identified.

    Examples
    --------
    >>> [g[0][:3] for g in ratio_groups()]
    [('d', 'D'), ('R', 'h2', 'h23')]
    """
    wire = ("R",) + tuple(n for n in PARAMETER_NAMES if n.startswith("h")) + ("r",)
    return (
        (("d", "D"), "d and D enter only as d/D (θd1 = (d/D)·θ1)"),
        (wire, "the levers h, r and R enter only as h/R and r/R (θdj = 180/(π·R)·ΔLdj, ΔLdj linear in h and r)"),
    )


def jacobian_rank(joint_deg, params, *, rtol: float = 1e-9):
    """Numerical rank of the model's Jacobian with respect to the 19 parameters at ``joint_deg``.

    The Jacobian is taken per relative change of each parameter (∂θd/∂ln p),
    so that millimetre-sized and 28-mm-sized parameters weigh alike; singular
    values below ``rtol`` times the largest count as zero.

    Returns
    -------
    (rank, singular_values, null_vectors)
        ``null_vectors`` is ``(19, 19 - rank)``, relative coordinates (δp/p).

    Examples
    --------
    >>> rank, sv, null = jacobian_rank(protocol_joint_angles_deg(), TABLE5_NOMINAL_MM)
    >>> rank, null.shape
    (17, (19, 2))
    """
    p = _as_params(params)
    J = parameter_jacobian(joint_deg, p).reshape(-1, len(PARAMETER_NAMES)) * p
    _, sv, vt = np.linalg.svd(J, full_matrices=True)
    sv_full = np.zeros(len(PARAMETER_NAMES))
    sv_full[: len(sv)] = sv
    rank = int(np.count_nonzero(sv_full > rtol * sv_full[0])) if sv_full[0] > 0 else 0
    return rank, sv_full, vt[rank:].T


def protocol_joint_angles_deg(range_deg: float = 40.0, step_deg: float = 5.0) -> np.ndarray:
    """Seed §3.2.2's poses: each joint in turn swept −range…+range in ``step_deg`` steps, the others at rest.

    Examples
    --------
    >>> q = protocol_joint_angles_deg()
    >>> q.shape, q[0].tolist()
    ((102, 6), [-40.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    """
    n = int(round(2 * range_deg / step_deg)) + 1
    sweep = np.linspace(-range_deg, range_deg, n)
    q = np.zeros((N_JOINTS * n, N_JOINTS))
    for j in range(N_JOINTS):
        q[j * n:(j + 1) * n, j] = sweep
    return q


@dataclass(frozen=True)
class WireModel:
    """The 19 parameters of the wire model (mm), in :data:`PARAMETER_NAMES` order.

    Examples
    --------
    >>> m = WireModel.nominal().replace(R=3.1)
    >>> m["R"], len(m.to_dict())
    (3.1, 19)
    """

    params_mm: tuple

    def __post_init__(self):
        p = tuple(float(v) for v in self.params_mm)
        if len(p) != len(PARAMETER_NAMES):
            raise ValueError(f"the wire model has {len(PARAMETER_NAMES)} parameters, got {len(p)}")
        if not all(math.isfinite(v) and v > 0 for v in p):
            raise ValueError("every wire model parameter is a positive length in mm")
        object.__setattr__(self, "params_mm", p)

    @classmethod
    def nominal(cls) -> "WireModel":
        """Seed Table 5's theoretical values."""
        return cls.from_dict(TABLE5_NOMINAL_MM)

    @classmethod
    def from_dict(cls, d: Mapping, *, source=None) -> "WireModel":
        """From a name → mm mapping with exactly the 19 names (an :class:`InputError` names what is wrong)."""
        missing = [n for n in PARAMETER_NAMES if n not in d]
        extra = sorted(set(d) - set(PARAMETER_NAMES))
        if missing or extra:
            problem = "; ".join(x for x in (f"missing {missing}" if missing else "", f"unknown {extra}" if extra else "") if x)
            raise InputError(source, f"the wire model parameters are not the 19 of seed Table 5 ({problem})", f"give exactly {', '.join(PARAMETER_NAMES)} in mm")
        try:
            values = [float(d[n]) for n in PARAMETER_NAMES]
        except (TypeError, ValueError):
            raise InputError(source, "a wire model parameter is not a number", "give every parameter in mm as a number") from None
        bad = [n for n, v in zip(PARAMETER_NAMES, values) if not (math.isfinite(v) and v > 0)]
        if bad:
            raise InputError(source, f"parameters {bad} are not positive lengths", "give every parameter as a positive length in mm")
        return cls(tuple(values))

    def to_dict(self) -> dict:
        return dict(zip(PARAMETER_NAMES, self.params_mm))

    @property
    def vector(self) -> np.ndarray:
        return np.array(self.params_mm)

    def __getitem__(self, name: str) -> float:
        return self.params_mm[_INDEX[name]]

    def replace(self, **changes) -> "WireModel":
        d = self.to_dict()
        unknown = sorted(set(changes) - set(d))
        if unknown:
            raise ValueError(f"unknown parameters {unknown}")
        d.update(changes)
        return WireModel.from_dict(d)

    def motor_angles_deg(self, joint_deg) -> np.ndarray:
        return motor_angles_deg(joint_deg, self.vector)

    def joint_angles_deg(self, motor_deg) -> np.ndarray:
        return joint_angles_deg(motor_deg, self.vector)

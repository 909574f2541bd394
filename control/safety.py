"""Safety zones for the master hand: a spring–damper pushes it back (seed 001 §2.4.3).

Two zones, as in the seed:

* :class:`LinearZone`, for inserting and retracting the tool: the segment
  between two points (optionally a capsule of radius ``tolerance_m`` around it);
  the hand may move along it, nowhere else;
* :class:`SphericalZone`, the region of the tumour: a centre and a radius
  (:meth:`SphericalZone.from_points` makes it as the seed's surgeon does, from
  the centre and a point on the surface).

Outside a zone, P is the vector from the nearest point of the zone to the
hand ("the projection vector of the current position"), V the hand's
velocity, and the device renders F = −K·P − C·V (:func:`zone_force`); inside,
F = 0. ``damping="normal"`` damps only the velocity along P (the part that
leaves the zone), so that sliding along the boundary is not braked.

How hard a zone can be is set by the haptic loop, not by the formula: the
device samples the hand at ``rate_hz``, estimates V by a backward difference
and holds F until the next sample. :func:`simulate_push` simulates an operator
(a mass held by the arm's spring and damper towards an intended position,
:class:`Operator`) pushing through the boundary under that loop, with the
continuous dynamics integrated exactly between samples;
:func:`contact_spectral_radius` is the independent check: the eigenvalues of
the same sampled loop while in contact, whose magnitude below 1 means the
oscillation dies away. The static penetration of a steady push is
k_h·d/(k_h + K) for an intent d beyond the boundary (the two springs in
series), which the simulation must reach.

In contact the hand obeys m·y'' + (b + C)·y' + (k_h + K)·y = k_h·d(t) (y the
depth, m, k_h, b the hand's, :class:`Operator`). The seed leaves C open;
:func:`critical_damping_n_s_per_m` chooses b + C = 2·√(m·(k_h + K)), the
smallest C whose impulse response h(t) never turns negative. Then a push that
*starts at rest* on the boundary never goes deeper than the static depth of its
largest intent (y = ∫h·k_h·d ≤ k_h·d_max·∫h = k_h·d_max/(k_h + K)). A hand
that *arrives* at speed v0 adds its free response m·v0·h(t):
:func:`dynamic_depth_bound_m` is k_h·d_max·∫|h| + m·v0·max h, the depth no
contact of the continuous hand can exceed (for ζ ≥ 1 the first term is the
static depth).

Examples
--------
>>> zone = SphericalZone(centre_m=(0, 0, 0), radius_m=0.05)
>>> zone.penetration([[0.06, 0, 0], [0.01, 0, 0]]).round(6).tolist()
[[0.01, 0.0, 0.0], [0.0, 0.0, 0.0]]
>>> zone_force(zone, [[0.06, 0, 0]], [[0.1, 0, 0]], stiffness_n_per_m=300.0, damping_n_s_per_m=5.0)[0, 0].round(6)   # -300*0.01 - 5*0.1
np.float64(-3.5)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

__all__ = [
    "SphericalZone",
    "LinearZone",
    "zone_force",
    "hold_within",
    "Operator",
    "PushResult",
    "simulate_push",
    "contact_spectral_radius",
    "growing_oscillation",
    "critical_damping_n_s_per_m",
    "contact_damping_ratio",
    "dynamic_depth_bound_m",
]


def _points(x) -> np.ndarray:
    p = np.asarray(x, float)
    return p.reshape(1, 3) if p.ndim == 1 else p.reshape(-1, 3)


def _check_depth_limit(depth_limit_m) -> None:
    if depth_limit_m is not None and not (np.isfinite(depth_limit_m) and depth_limit_m >= 0):
        raise ValueError(f"a zone's depth limit must be >= 0 metres (or None for none), got {depth_limit_m}")


@dataclass(frozen=True)
class SphericalZone:
    """A sphere the hand must stay inside (metres).

    ``depth_limit_m``: the depth outside the zone a teleoperated slave is never commanded beyond
    (:func:`hold_within`; ``None``: no limit, the force on the master alone, as in the seed).
    """

    centre_m: tuple
    radius_m: float
    depth_limit_m: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "centre_m", tuple(float(v) for v in np.ravel(self.centre_m)))
        if len(self.centre_m) != 3 or not (self.radius_m > 0):
            raise ValueError("a spherical zone needs a 3-D centre and a positive radius")
        _check_depth_limit(self.depth_limit_m)

    @classmethod
    def from_points(cls, centre_m, surface_m) -> "SphericalZone":
        """The zone the seed's surgeon sets: the centre, then a point on the surface."""
        c = np.asarray(centre_m, float)
        return cls(tuple(c), float(np.linalg.norm(np.asarray(surface_m, float) - c)))

    def penetration(self, x_m) -> np.ndarray:
        """P: from the nearest point of the sphere to each position (zero inside), (N, 3)."""
        d = _points(x_m) - np.array(self.centre_m)
        r = np.linalg.norm(d, axis=1, keepdims=True)
        out = np.clip(r - self.radius_m, 0.0, None)
        return np.where(r > 0, d / np.where(r > 0, r, 1.0), 0.0) * out


@dataclass(frozen=True)
class LinearZone:
    """A segment from ``a_m`` to ``b_m`` the hand must stay on, within ``tolerance_m`` (metres);
    ``depth_limit_m`` as for :class:`SphericalZone`."""

    a_m: tuple
    b_m: tuple
    tolerance_m: float = 0.0
    depth_limit_m: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "a_m", tuple(float(v) for v in np.ravel(self.a_m)))
        object.__setattr__(self, "b_m", tuple(float(v) for v in np.ravel(self.b_m)))
        if len(self.a_m) != 3 or len(self.b_m) != 3 or np.allclose(self.a_m, self.b_m) or self.tolerance_m < 0:
            raise ValueError("a linear zone needs two distinct 3-D points and a tolerance >= 0")
        _check_depth_limit(self.depth_limit_m)

    def nearest(self, x_m) -> np.ndarray:
        """The nearest point of the segment to each position, (N, 3)."""
        a, b = np.array(self.a_m), np.array(self.b_m)
        ab = b - a
        s = np.clip(((_points(x_m) - a) @ ab) / (ab @ ab), 0.0, 1.0)
        return a + s[:, None] * ab

    def penetration(self, x_m) -> np.ndarray:
        """P: from the nearest point of the tube to each position (zero inside), (N, 3).

        Examples
        --------
        >>> LinearZone((0, 0, 0), (0, 0, 0.1)).penetration([[0.002, 0, 0.05], [0, 0, 0.12]]).round(6).tolist()
        [[0.002, 0.0, 0.0], [0.0, 0.0, 0.02]]
        """
        d = _points(x_m) - self.nearest(x_m)
        r = np.linalg.norm(d, axis=1, keepdims=True)
        out = np.clip(r - self.tolerance_m, 0.0, None)
        return np.where(r > 0, d / np.where(r > 0, r, 1.0), 0.0) * out


def hold_within(zone, x_m, depth_m: float) -> np.ndarray:
    """Each position moved back along its penetration P until it is at most ``depth_m`` outside the zone, (N, 3).

    Positions within the depth are returned as they are.

    Examples
    --------
    >>> hold_within(SphericalZone((0, 0, 0), 0.05), [[0.06, 0, 0], [0.0505, 0, 0]], 0.001).round(6).tolist()
    [[0.051, 0.0, 0.0], [0.0505, 0.0, 0.0]]
    """
    x = _points(x_m)
    P = zone.penetration(x)
    depth = np.linalg.norm(P, axis=1, keepdims=True)
    excess = np.clip(depth - float(depth_m), 0.0, None)
    return x - np.where(depth > 0, P / np.where(depth > 0, depth, 1.0), 0.0) * excess


def zone_force(zone, x_m, v_m_per_s, *, stiffness_n_per_m: float, damping_n_s_per_m: float, damping: str = "full") -> np.ndarray:
    """F = −K·P − C·V outside the zone, 0 inside (N), per position (N, 3).

    ``damping="full"`` uses the whole velocity, as the seed writes it;
    ``"normal"`` only its component along P.
    """
    P = zone.penetration(x_m)
    V = _points(v_m_per_s)
    outside = np.linalg.norm(P, axis=1) > 0
    if damping == "normal":
        n = np.where(outside[:, None], P / np.where(outside, np.linalg.norm(P, axis=1), 1.0)[:, None], 0.0)
        V = n * np.sum(V * n, axis=1, keepdims=True)
    elif damping != "full":
        raise ValueError(f"damping must be 'full' or 'normal', got {damping!r}")
    return np.where(outside[:, None], -stiffness_n_per_m * P - damping_n_s_per_m * V, 0.0)


@dataclass(frozen=True)
class Operator:
    """The operator's hand on the master: a mass held towards the intended position by the arm's spring and damper.

    Defaults are assumed, typical of a relaxed grip on a desktop haptic
    device (mass of hand and handle, arm stiffness and damping in fine
    manipulation); a sweep over them is a figure of its own.
    """

    mass_kg: float = 0.5
    stiffness_n_per_m: float = 200.0
    damping_n_s_per_m: float = 4.0

    def matrices(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact zero-order-hold discretisation of one axis: state (x, v), input (force held over the step)."""
        m, k, b = self.mass_kg, self.stiffness_n_per_m, self.damping_n_s_per_m
        A = np.array([[0.0, 1.0], [-k / m, -b / m]])
        B = np.array([[0.0], [1.0 / m]])
        M = expm(np.block([[A, B], [np.zeros((1, 3))]]) * dt_s)
        return M[:2, :2], M[:2, 2:]


@dataclass(frozen=True)
class PushResult:
    """One simulated push: time, hand position and velocity, rendered force, depth outside the zone."""

    t_s: np.ndarray
    position_m: np.ndarray
    velocity_m_per_s: np.ndarray
    force_n: np.ndarray
    depth_m: np.ndarray
    intent_m: np.ndarray

    @property
    def max_depth_m(self) -> float:
        return float(self.depth_m.max())

    @property
    def final_depth_m(self) -> float:
        """Mean depth over the last tenth (the steady push)."""
        n = max(1, len(self.depth_m) // 10)
        return float(self.depth_m[-n:].mean())


def simulate_push(zone, start_m, intent_m, *, stiffness_n_per_m: float, damping_n_s_per_m: float, operator: Operator = Operator(),
                  rate_hz: float = 1000.0, reach_s: float = 0.5, duration_s: float = 3.0, damping: str = "full") -> PushResult:
    """The operator moves their intent from ``start_m`` to ``intent_m`` (outside the zone) in ``reach_s``
    (minimum jerk) and holds it there; the device renders the zone's force at ``rate_hz``.

    The device's velocity is a backward difference of its sampled positions;
    the force is held between samples; the hand's dynamics are integrated
    exactly between them (:meth:`Operator.matrices`).

    Examples
    --------
    >>> zone = SphericalZone((0, 0, 0), 0.05)
    >>> r = simulate_push(zone, (0, 0, 0), (0.07, 0, 0), stiffness_n_per_m=800.0, damping_n_s_per_m=10.0)
    >>> round(r.final_depth_m * 1e3, 2), round(0.02 * 200 / (200 + 800) * 1e3, 2)   # springs in series
    (4.0, 4.0)
    """
    dt = 1.0 / float(rate_hz)
    n = int(round(duration_s * rate_hz)) + 1
    t = np.arange(n) * dt
    tau = np.clip(t / reach_s, 0.0, 1.0)
    s = tau**3 * (10 - 15 * tau + 6 * tau * tau)
    start, goal = np.asarray(start_m, float), np.asarray(intent_m, float)
    intent = start + s[:, None] * (goal - start)
    Ad, Bd = operator.matrices(dt)
    k_h = operator.stiffness_n_per_m
    x = np.empty((n, 3))
    v = np.empty((n, 3))
    f = np.zeros((n, 3))
    x[0], v[0] = start, 0.0
    prev = start
    for i in range(n - 1):
        v_est = (x[i] - prev) / dt
        prev = x[i]
        f[i] = zone_force(zone, x[i], v_est, stiffness_n_per_m=stiffness_n_per_m, damping_n_s_per_m=damping_n_s_per_m, damping=damping)[0]
        u = k_h * intent[i] + f[i]  # the arm's spring pulls towards the intent; the damper acts on the hand's own velocity
        state = Ad @ np.vstack([x[i], v[i]]) + Bd @ u[None, :]
        x[i + 1], v[i + 1] = state
    f[-1] = f[-2]
    depth = np.linalg.norm(zone.penetration(x), axis=1)
    return PushResult(t, x, v, f, depth, intent)


def contact_spectral_radius(stiffness_n_per_m: float, damping_n_s_per_m: float, *, operator: Operator = Operator(), rate_hz: float = 1000.0) -> float:
    """Largest eigenvalue magnitude of the sampled loop while the hand is outside the zone (one axis, along P).

    State ``(x_k, v_k, x_{k-1})``: the hand's position and velocity and the
    previous sample the backward difference needs. Below 1 a disturbance in
    contact dies away; at or above 1 it grows (until the hand leaves the
    contact).

    Examples
    --------
    >>> round(contact_spectral_radius(5000.0, 5.0, rate_hz=1000.0), 3), round(contact_spectral_radius(5000.0, 5.0, rate_hz=100.0), 3)
    (0.993, 1.161)
    """
    dt = 1.0 / float(rate_hz)
    Ad, Bd = operator.matrices(dt)
    K, C = float(stiffness_n_per_m), float(damping_n_s_per_m)
    # u = -K x - C (x_k - x_{k-1}) / dt  (the wall at 0, the intent's constant pull drops out of the dynamics)
    gain = np.array([[-K - C / dt, 0.0, C / dt]])
    M = np.zeros((3, 3))
    M[:2, :2] = Ad
    M[:2, :] += Bd @ gain
    M[2, 0] = 1.0
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def growing_oscillation(result: PushResult, *, settle_s: float | None = None, floor_m: float = 1e-6) -> bool:
    """Whether the depth outside the zone still oscillates without dying away at the end of a push.

    The oscillation (depth about its running mean) is compared over the last
    two quarters of the hold: a stable contact shrinks, an unstable one does
    not (it grows, or bounces off the boundary in a limit cycle).
    """
    t = result.t_s
    start = t[-1] * 0.5 if settle_s is None else settle_s
    span = t[-1] - start
    q3 = (t >= start) & (t < start + span / 2)
    q4 = t >= start + span / 2
    a3, a4 = (float(np.std(result.depth_m[q])) for q in (q3, q4))
    return a4 > floor_m and a4 >= 0.8 * a3



def critical_damping_n_s_per_m(stiffness_n_per_m: float, operator: Operator = Operator()) -> float:
    """The zone damping C that makes the hand's contact critically damped: b + C = 2·√(m·(k_h + K)) (0 if b alone does).

    With it the contact's impulse response is never negative, so a push from
    rest on the boundary stays within the static depth k_h·d/(k_h + K).

    Examples
    --------
    >>> round(critical_damping_n_s_per_m(300.0), 2)   # 0.5 kg, 200 N/m, 4 N s/m: 2*sqrt(0.5*500) - 4
    27.62
    """
    m, k_h, b = operator.mass_kg, operator.stiffness_n_per_m, operator.damping_n_s_per_m
    return max(0.0, 2.0 * float(np.sqrt(m * (k_h + float(stiffness_n_per_m)))) - b)


def contact_damping_ratio(stiffness_n_per_m: float, damping_n_s_per_m: float, operator: Operator = Operator()) -> float:
    """ζ = (b + C) / (2·√(m·(k_h + K))) of the hand in contact.

    >>> round(contact_damping_ratio(300.0, 2.0), 3)
    0.19
    """
    m, k_h, b = operator.mass_kg, operator.stiffness_n_per_m, operator.damping_n_s_per_m
    return (b + float(damping_n_s_per_m)) / (2.0 * float(np.sqrt(m * (k_h + float(stiffness_n_per_m)))))


def _contact_impulse(stiffness_n_per_m, damping_n_s_per_m, operator):
    """h(t) of 1/(m s² + (b + C) s + (k_h + K)) on a grid fine against its fastest time scale, to 30 slow time constants."""
    m = operator.mass_kg
    k = operator.stiffness_n_per_m + float(stiffness_n_per_m)
    c = operator.damping_n_s_per_m + float(damping_n_s_per_m)
    roots = np.roots([m, c, k])
    fast, slow = np.max(np.abs(roots)), np.min(np.abs(roots.real))
    t = np.linspace(0.0, 30.0 / slow, 200_001)
    if abs(roots[0] - roots[1]) < 1e-9 * fast:  # critical: a double root
        h = t * np.exp(roots[0].real * t) / m
    else:
        h = np.real((np.exp(roots[0] * t) - np.exp(roots[1] * t)) / (m * (roots[0] - roots[1])))
    return t, h


def dynamic_depth_bound_m(intent_depth_m: float, approach_speed_m_per_s: float, *, stiffness_n_per_m: float, damping_n_s_per_m: float,
                          operator: Operator = Operator()) -> float:
    """The deepest a contact of the continuous hand can go: k_h·d_max·∫|h| + m·v0·max h.

    ``intent_depth_m`` is the largest intent depth d_max during the contact
    (the intent no deeper inside the zone than that either), ``approach_speed_m_per_s``
    the hand's speed along the zone's normal as it crosses the boundary; h the
    contact's impulse response (module docstring). The y = 0, y' = v0 start
    and the intent's forcing add (the contact is linear). For ζ ≥ 1 the first
    term is the static depth; the second is v0/(e·ω) at ζ = 1. The sampled
    device (force held over a sample, V by backward difference) and the
    tremor are not in it.

    Examples
    --------
    >>> static = 0.003 * 200 / (200 + 300)
    >>> C = critical_damping_n_s_per_m(300.0)
    >>> round(dynamic_depth_bound_m(0.003, 0.0, stiffness_n_per_m=300.0, damping_n_s_per_m=C) / static, 4)   # at rest: the static depth
    1.0
    >>> round((dynamic_depth_bound_m(0.003, 0.05, stiffness_n_per_m=300.0, damping_n_s_per_m=C) - static) * 1e3, 3)   # + v0/(e·ω), ω = √(500/0.5)
    0.582
    """
    if intent_depth_m < 0 or approach_speed_m_per_s < 0:
        raise ValueError("intent depth and approach speed must be >= 0")
    t, h = _contact_impulse(stiffness_n_per_m, damping_n_s_per_m, operator)
    integral_abs = float(np.sum((np.abs(h[1:]) + np.abs(h[:-1])) * 0.5 * np.diff(t)))
    return operator.stiffness_n_per_m * float(intent_depth_m) * integral_abs + operator.mass_kg * float(approach_speed_m_per_s) * float(np.max(h))

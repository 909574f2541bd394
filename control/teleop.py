"""Seed 001's master–slave loop (§2.4.1, §2.4.3): incremental Cartesian mapping, clutch, tremor filter, safety zones, IK.

At the master's rate (the seed's Omega.7: 100 Hz), every sample k:

1. **Increment.** While the clutch is held in this sample and the one before,
   the master's increment Δm = m[k] − m[k−1] (m); otherwise 0. Letting go of
   the clutch freezes the slave; taking it again starts the increments from
   where the hand is then (re-indexing), so the master's and the slave's
   workspaces need not coincide (seed §2.4.1: the bases and workspaces differ).
2. **Tremor filter**, streaming, on the increments (one causal filter per
   axis: :class:`jawgauge.control.tremor.StreamingFilter` for the seed's band-stop
   and the Butterworth band-stops, :class:`jawgauge.control.tremor.WFLC` for the
   canceller). An LTI filter of unit gain at 0 Hz commutes with the sum, so the
   slave's path is the filtered master path; a clutch pause adds zeros, not a jump.
3. **Mapping**: Δs = scale · R · Δm_filtered (R: master base → slave base), the
   slave command c[k] = c[k−1] + Δs (mm). The *reference* r[k] (the scaled
   master path) sums the unfiltered increments alike: what the slave should
   follow, tremor included.
4. **Inverse kinematics** of the hybrid arm (:func:`jawgauge.control.kinematics3d.solve_position`)
   from the previous joints, then the wire model to motor angles. A command
   the arm cannot reach leaves the slave at the nearest point found, the
   sample is flagged and the command is re-anchored there (no wind-up).
5. **Safety zones** (:mod:`jawgauge.control.safety`, F = −K·P − C·V): a zone is
   stated in the slave's base frame (it guards anatomy, and must not move when
   the operator re-indexes); its penetration P is taken at the reference and
   brought back to the master (Rᵀ·P/scale), V is the master's backward-difference
   velocity, and the force goes to the master (zero while the clutch is open).
   ``zone_on="filtered"`` takes P at the slave's command and V from the
   filtered increments instead. A zone with a ``depth_limit_m`` also holds the
   slave: a command deeper than that outside it is moved back to that depth
   (:func:`jawgauge.control.safety.hold_within`) and re-anchored there, before
   the inverse kinematics. The force alone cannot keep the slave within the
   static depth of a push: a hand that arrives at speed overshoots it, and the
   filter's residual tremor adds to it (``benchmarks/bench_teleop.py``).

:func:`run_teleop` runs a recorded master trajectory (the force is computed
and returned, but cannot act on a recording); :func:`simulate_operator` closes
the loop with a simulated operator: the hand (:class:`jawgauge.control.safety.Operator`,
a mass held by the arm's spring and damper towards the intent, integrated
exactly between samples, the zone's force on it) follows a reach-and-grasp
intent (:func:`reach_and_grasp`), and the master reads the hand plus the
tremor of the tremor bench's hand model
(:func:`jawgauge.control.tremor.simulate_hand_motion`, 8–12 Hz, one seed per
axis from the Generator). :func:`loop_figures` measures a slave path against
the reference: consistency (RMS, max, mm), the 8–12 Hz power removed, the
delay added, zone depths against the static depth k_h·d/(k_h + K).

Examples
--------
>>> cfg = TeleopConfig(zones=(), motion_scale=0.5)
>>> plan = reach_and_grasp(cfg)
>>> sim = simulate_operator(plan, cfg, np.random.default_rng(0))
>>> run = sim.run
>>> run.reference_mm.shape == run.slave_mm.shape == (len(plan.t_s), 3), bool(run.reached.all())
(True, True)
>>> f = loop_figures(run.t_s, run.reference_mm, run.slave_mm, rate_hz=cfg.rate_hz)
>>> bool(f.rms_mm < 0.5), bool(f.tremor_power_removed > 0.9)
(True, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import signal

from .kinematics3d import HOME_JOINTS_DEG, HybridArm, motor_commands_deg, solve_position, tip_position_mm
from .safety import Operator, SphericalZone, critical_damping_n_s_per_m, dynamic_depth_bound_m, hold_within, zone_force
from .tremor import TREMOR_BAND_HZ, WFLC, StreamingFilter, butterworth_bandstop, check_rate, seed_bandstop, simulate_hand_motion, slow_lag, tf2sos

__all__ = [
    "TREMOR_FILTERS",
    "TeleopConfig",
    "rotation_about_z",
    "TeleopRun",
    "run_teleop",
    "ReachPlan",
    "reach_and_grasp",
    "OperatorSession",
    "simulate_operator",
    "LoopFigures",
    "loop_figures",
    "band_power",
    "best_lag_s",
    "static_depth_m",
    "reference_path_mm",
    "task_static_depth_m",
    "depth_limit_check",
    "zone_depths",
    "in_slave_frame",
]

TREMOR_FILTERS = ("seed", "butterworth", "wflc", "none")


def rotation_about_z(angle_deg: float) -> tuple:
    """A 3×3 rotation (nested tuples) about z: the usual master → slave base turn of a desk beside a table."""
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    return ((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True)
class TeleopConfig:
    """The loop's settings.

    Parameters
    ----------
    rate_hz : the master's sample rate (Hz)
    motion_scale : slave motion per master motion (mm/mm; default 1, the command's contract)
    rotation : 3×3, master base → slave base
    tremor_filter : ``wflc`` (default: the adaptive canceller, no delay; on the simulated reach-and-grasp the only
        one that removes >= 90 % of the 8–12 Hz power without delay, ``benchmarks/bench_teleop.py``), ``seed`` (the seed's band-stop, 8–12 Hz), ``butterworth`` (prototype order ``filter_order``, −3 dB
        edges ``filter_band_hz``) or ``none``
    zones : safety zones in the slave's base frame (metres)
    zone_stiffness_n_per_m, zone_damping_n_s_per_m : K and C at the master. C ``None`` (default) is derived:
        critical damping of the hand in contact, b + C = 2·√(m·(k_h + K)) for the hand ``hand``
        (:func:`jawgauge.control.safety.critical_damping_n_s_per_m`; 27.6 N s/m at K 300 N/m with the default
        hand). The seed leaves C open; below it the contact rings (ζ 0.19 at C 2) and a push overshoots its
        static depth k_h·d/(k_h + K); at or above it a push from rest cannot.
    hand : the operator's hand the zone's damping is chosen for (:class:`jawgauge.control.safety.Operator`;
        the simulated operator's by default)
    zone_on : ``raw`` (default, the seed's zone on the device's own reading): P at the reference (the
        unfiltered scaled master), V the raw master velocity; ``filtered``: P at the slave's command, V the
        filtered master velocity (the tremor does not shake the force; no smaller depths on the reach-and-grasp)
    arm : the slave arm; ``home_deg`` its joints at the start
    """

    rate_hz: float = 100.0
    motion_scale: float = 1.0
    rotation: tuple = rotation_about_z(90.0)
    tremor_filter: str = "wflc"
    filter_order: int = 4
    filter_band_hz: tuple = (7.0, 13.0)
    zones: tuple = ()
    zone_stiffness_n_per_m: float = 300.0
    zone_damping_n_s_per_m: float | None = None
    zone_on: str = "raw"
    hand: Operator = field(default_factory=Operator)
    arm: HybridArm = field(default_factory=HybridArm)
    home_deg: tuple = HOME_JOINTS_DEG

    def __post_init__(self):
        check_rate(self.rate_hz, TREMOR_BAND_HZ)
        R = np.asarray(self.rotation, float)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
            raise ValueError("rotation must be a 3x3 rotation matrix (orthonormal, determinant +1)")
        object.__setattr__(self, "rotation", tuple(tuple(float(v) for v in row) for row in R))
        if not (math.isfinite(self.motion_scale) and self.motion_scale > 0):
            raise ValueError(f"motion_scale must be positive, got {self.motion_scale}")
        if self.tremor_filter not in TREMOR_FILTERS:
            raise ValueError(f"tremor_filter must be one of {TREMOR_FILTERS}, got {self.tremor_filter!r}")
        if self.zone_on not in ("filtered", "raw"):
            raise ValueError(f"zone_on must be 'filtered' or 'raw', got {self.zone_on!r}")
        if self.zone_damping_n_s_per_m is None:
            object.__setattr__(self, "zone_damping_n_s_per_m", critical_damping_n_s_per_m(self.zone_stiffness_n_per_m, self.hand))
        if self.zone_stiffness_n_per_m < 0 or self.zone_damping_n_s_per_m < 0:
            raise ValueError("zone stiffness and damping must be >= 0")
        object.__setattr__(self, "zones", tuple(self.zones))

    @property
    def R(self) -> np.ndarray:
        return np.asarray(self.rotation, float)

    def make_filter(self):
        """A fresh streaming filter for 3 axes: ``step(increment (3,)) -> filtered (3,)``."""
        if self.tremor_filter == "none":
            return _Pass()
        if self.tremor_filter == "wflc":
            return _PerAxis([WFLC(self.rate_hz) for _ in range(3)])
        sos = tf2sos(*seed_bandstop(self.rate_hz)) if self.tremor_filter == "seed" else butterworth_bandstop(self.filter_order, self.rate_hz, self.filter_band_hz)
        f = StreamingFilter(sos)
        f.reset(np.zeros(3))  # at rest: no increment before the first sample
        return f


class _Pass:
    def step(self, x):
        return np.asarray(x, float)


class _PerAxis:
    def __init__(self, filters):
        self.filters = filters

    def step(self, x):
        return np.array([f.step(v) for f, v in zip(self.filters, np.asarray(x, float))])


class _ZoneAtMaster:
    """A slave-frame zone seen from the master: its penetration at the reference, brought back by Rᵀ/scale."""

    def __init__(self, zone, reference_m, R, scale):
        self.zone, self.reference_m, self.R, self.scale = zone, reference_m, R, scale

    def penetration(self, _x_m):
        return (self.zone.penetration(self.reference_m) @ self.R) / self.scale  # rows: (Rᵀ P)ᵀ = Pᵀ R


class _Loop:
    """The loop's state between samples (one instance per run)."""

    def __init__(self, config: TeleopConfig, start_m):
        self.cfg = config
        self.filter = config.make_filter()
        self.q = np.asarray(config.home_deg, float)
        home = tip_position_mm(self.q, config.arm)
        self.command = home.copy()
        self.reference = home.copy()
        self.prev_m = np.asarray(start_m, float)
        self.prev_clutch = False
        self.held = False

    def force(self, m, v, clutch: bool) -> np.ndarray:
        """The zones' force on the master (N) at master position m, velocity v, at the command (or the reference)."""
        f = np.zeros(3)
        if not clutch:
            return f
        at = self.command if self.cfg.zone_on == "filtered" else self.reference
        for zone in self.cfg.zones:
            seen = _ZoneAtMaster(zone, at * 1e-3, self.cfg.R, self.cfg.motion_scale)
            f += zone_force(seen, m, v, stiffness_n_per_m=self.cfg.zone_stiffness_n_per_m, damping_n_s_per_m=self.cfg.zone_damping_n_s_per_m)[0]
        return f

    def step(self, m, clutch: bool):
        m = np.asarray(m, float)
        dm = (m - self.prev_m) if (clutch and self.prev_clutch) else np.zeros(3)
        v = (m - self.prev_m) * self.cfg.rate_hz
        self.prev_m, self.prev_clutch = m, bool(clutch)
        df = self.filter.step(dm)
        scale_R = self.cfg.motion_scale * self.cfg.R
        self.reference = self.reference + scale_R @ dm * 1e3
        self.command = self.command + scale_R @ df * 1e3
        held = False
        for zone in self.cfg.zones:
            if zone.depth_limit_m is not None:
                at_m = self.command * 1e-3
                kept_m = hold_within(zone, at_m, zone.depth_limit_m)[0]
                # compared in metres, where hold_within returns a point within the limit unchanged: the command is
                # touched (and the sample flagged) only where the limit moved it, not by the mm -> m -> mm round trip
                if not np.array_equal(kept_m, at_m):
                    held, self.command = True, kept_m * 1e3  # re-anchored: the slave resumes from the limit when the master turns back
        self.held = held
        r = solve_position(self.command, self.q, self.cfg.arm, tol_mm=1e-6, max_iter=50)
        self.q = r.joint_deg
        if not r.reached:
            self.command = r.position_mm.copy()  # re-anchor: the slave cannot follow further
        if self.cfg.zone_on == "filtered":
            v = df * self.cfg.rate_hz
        return r, self.force(m, v, clutch)

    def record(self, r, f) -> tuple:
        """This sample's row of the run: the reference and command after it, the IK's result, the force."""
        return (self.reference.copy(), self.command.copy(), r.joint_deg, r.position_mm, f, r.reached, r.singular, self.held)


@dataclass(frozen=True)
class TeleopRun:
    """One run of the loop, per master sample: the master, the scaled master path (reference, slave frame, mm), the
    filtered command, the IK's joints and where they put the tip (slave, mm), the motor commands, the force on the master (N),
    whether the IK reached the command and met a singularity, and whether a zone's depth limit held the command."""

    t_s: np.ndarray
    master_m: np.ndarray
    clutch: np.ndarray
    reference_mm: np.ndarray
    command_mm: np.ndarray
    joint_deg: np.ndarray
    motor_deg: np.ndarray
    slave_mm: np.ndarray
    force_n: np.ndarray
    reached: np.ndarray
    singular: np.ndarray
    held: np.ndarray

    @property
    def n(self) -> int:
        return len(self.t_s)


def _teleop_run(t, master, clutch, rows, config: TeleopConfig) -> TeleopRun:
    """The run from the loop's rows (:meth:`_Loop.record`), the motor commands from its joints."""
    ref, cmd, q, tip, f, reached, sing, held = (np.array(v) for v in zip(*rows))
    return TeleopRun(t, master, clutch, ref, cmd, q, motor_commands_deg(q, config.arm), tip, f, reached.astype(bool), sing.astype(bool),
                     held.astype(bool))


def run_teleop(t_s, master_m, clutch, config: TeleopConfig = TeleopConfig()) -> TeleopRun:
    """The loop over a recorded master trajectory (``master_m`` (N, 3) metres in the master's base frame, ``clutch`` (N,) 0/1).

    Examples
    --------
    >>> t = np.arange(200) / 100.0
    >>> m = np.column_stack([0.01 * np.sin(np.pi * t), np.zeros(200), np.zeros(200)])
    >>> run = run_teleop(t, m, np.ones(200, bool), TeleopConfig(tremor_filter="none", rotation=np.eye(3), motion_scale=0.5))
    >>> bool(np.abs(run.slave_mm - run.reference_mm).max() < 1e-5)   # no filter: the slave follows to the IK's tolerance
    True
    >>> bool(abs(run.reference_mm[-1, 0] - run.reference_mm[0, 0] - 0.5 * (m[-1, 0] - m[0, 0]) * 1e3) < 1e-9)   # scale 0.5
    True
    """
    t = np.asarray(t_s, float)
    m = np.asarray(master_m, float).reshape(-1, 3)
    c = np.asarray(clutch).astype(bool).ravel()
    if not (len(t) == len(m) == len(c)) or len(t) < 2:
        raise ValueError("t_s, master_m and clutch need the same number (>= 2) of samples")
    loop = _Loop(config, m[0])
    rows = []
    for k in range(len(t)):
        rows.append(loop.record(*loop.step(m[k], c[k])))
    return _teleop_run(t, m, c, rows, config)


# ------------------------------------------------------------------ the simulated operator
def _min_jerk(tau):
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10 - 15 * tau + 6 * tau * tau)


@dataclass(frozen=True)
class ReachPlan:
    """The operator's intent (master frame, m), the clutch they hold, and the task's named instants."""

    t_s: np.ndarray
    intent_m: np.ndarray
    clutch: np.ndarray
    events: tuple


def reach_and_grasp(config: TeleopConfig = TeleopConfig(), *, rate_hz: float | None = None, ring_mm=(-4.0, 16.0, -10.0), lift_mm: float = 12.0,
                    carry_mm=(0.0, -36.0, 10.0), reindex_m=(0.0, 0.0, -0.03), start_m=(0.0, 0.0, 0.1)) -> ReachPlan:
    """The seed's ring-grasping task as an intent: reach the ring, grasp, lift it off the cylinder, let go of the
    clutch and bring the hand back (re-index), take the clutch again, carry the ring, release, return.

    Slave displacements (mm, the slave's base frame) are turned into master
    motion through the configuration's scale and rotation; ``reindex_m`` is
    the hand's own move (master frame) while the clutch is open.
    """
    rate = float(config.rate_hz if rate_hz is None else rate_hz)
    to_master = config.R.T / config.motion_scale * 1e-3  # slave mm → master m
    start = np.asarray(start_m, float)
    ring = to_master @ np.asarray(ring_mm, float)
    lift = to_master @ np.array([0.0, 0.0, lift_mm])
    carry = to_master @ np.asarray(carry_mm, float)
    back = np.asarray(reindex_m, float)
    # (name, duration s, displacement of the hand, clutch held)
    phases = [("rest", 0.6, 0 * start, True), ("reach", 1.6, ring, True), ("grasp", 0.6, 0 * start, True), ("lift", 1.0, lift, True),
              ("let go", 0.3, 0 * start, False), ("re-index", 0.9, back, False), ("take clutch", 0.3, 0 * start, False),
              ("carry", 1.5, carry, True), ("release", 0.6, 0 * start, True), ("return", 1.6, -(ring + lift + carry), True), ("rest", 0.6, 0 * start, True)]
    n = int(round(sum(p[1] for p in phases) * rate))
    t = np.arange(n) / rate
    intent = np.tile(start, (n, 1))
    clutch = np.ones(n, bool)
    pos = start.copy()
    t0 = 0.0
    events = []
    for name, dur, disp, held in phases:
        inside = (t >= t0 - 1e-12) & (t < t0 + dur - 1e-12)
        intent[inside] = pos + _min_jerk((t[inside] - t0) / dur)[:, None] * disp
        clutch[inside] = held
        events.append((name, round(t0, 6)))
        pos = pos + disp
        t0 += dur
    return ReachPlan(t, intent, clutch, tuple(events))


@dataclass(frozen=True)
class OperatorSession:
    """A simulated session: the plan, the hand's own motion (m), the tremor added (m), and the loop's run."""

    plan: ReachPlan
    hand_m: np.ndarray
    tremor_m: np.ndarray
    run: TeleopRun
    operator: Operator


def simulate_operator(plan: ReachPlan, config: TeleopConfig, rng: np.random.Generator, *, operator: Operator = Operator(),
                      tremor_rms_m: float = 3e-4, tremor_hz=TREMOR_BAND_HZ) -> OperatorSession:
    """The loop closed with a simulated operator: hand dynamics towards the intent under the zones' force, plus tremor.

    The tremor of each axis is the tremor bench's (:func:`jawgauge.control.tremor.simulate_hand_motion`, its
    ``tremor_m``: 8–12 Hz, amplitude swinging ±60 %), seeded from ``rng``.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError("rng must be a numpy.random.Generator (np.random.default_rng(seed))")
    t = plan.t_s
    n = len(t)
    dt = 1.0 / config.rate_hz
    seeds = rng.integers(0, 2**31 - 1, size=3)
    duration = n / config.rate_hz
    tremor = np.column_stack([simulate_hand_motion(duration, config.rate_hz, seed=int(s), tremor_rms_m=tremor_rms_m, tremor_hz=tremor_hz).tremor_m[:n]
                              for s in seeds])
    Ad, Bd = operator.matrices(dt)
    x = plan.intent_m[0].copy()
    v = np.zeros(3)
    hand = np.empty((n, 3))
    master = np.empty((n, 3))
    loop = _Loop(config, x + tremor[0])
    rows = []
    for k in range(n):
        hand[k] = x
        master[k] = x + tremor[k]
        r, f = loop.step(master[k], plan.clutch[k])
        rows.append(loop.record(r, f))
        u = operator.stiffness_n_per_m * plan.intent_m[k] + f  # the force is held until the next sample
        state = Ad @ np.vstack([x, v]) + Bd @ u[None, :]
        x, v = state[0].copy(), state[1].copy()
    return OperatorSession(plan, hand, tremor, _teleop_run(t, master, plan.clutch.copy(), rows, config), operator)


# ------------------------------------------------------------------ figures
def in_slave_frame(run: TeleopRun, position_m, config: TeleopConfig) -> np.ndarray:
    """Where the reference would be with the master at ``position_m`` (N, 3, master frame, m) instead, with the same
    clutch anchoring: r + scale·R·(x − master), slave frame, mm (the intent's or the hand's path beside the reference)."""
    return run.reference_mm + config.motion_scale * ((np.asarray(position_m, float) - run.master_m) @ config.R.T) * 1e3


def static_depth_m(intent_depth_m: float, *, hand_stiffness_n_per_m: float, zone_stiffness_n_per_m: float) -> float:
    """The depth a steady push settles at: the hand's spring and the zone's in series, k_h·d/(k_h + K).

    >>> static_depth_m(0.01, hand_stiffness_n_per_m=200.0, zone_stiffness_n_per_m=300.0)
    0.004
    """
    return float(intent_depth_m) * hand_stiffness_n_per_m / (hand_stiffness_n_per_m + zone_stiffness_n_per_m)


def reference_path_mm(master_m, clutch, config: TeleopConfig) -> np.ndarray:
    """The scaled master path the loop builds (slave frame, mm): the home tip plus scale·R times the master's
    increments while the clutch is held in a sample and the one before (the loop's reference, at once).

    >>> cfg = TeleopConfig(rotation=np.eye(3), motion_scale=0.5)
    >>> m = np.array([[0.0, 0, 0], [0.002, 0, 0], [0.004, 0, 0], [0.010, 0, 0]])
    >>> r = reference_path_mm(m, [1, 1, 0, 1], cfg)
    >>> (r - r[0])[:, 0].round(6).tolist()   # the let-go sample moves nothing, nor the sample that takes the clutch again
    [0.0, 1.0, 1.0, 1.0]
    """
    m = np.asarray(master_m, float).reshape(-1, 3)
    c = np.asarray(clutch).astype(bool).ravel()
    dm = np.zeros_like(m)
    held = c[1:] & c[:-1]
    dm[1:][held] = np.diff(m, axis=0)[held]
    home = tip_position_mm(np.asarray(config.home_deg, float), config.arm)
    return home + np.cumsum(config.motion_scale * (dm @ config.R.T) * 1e3, axis=0)


def task_static_depth_m(plan: ReachPlan, config: TeleopConfig, zone, *, operator: Operator = Operator()) -> float:
    """The static depth of a task's push into ``zone`` (slave frame, m), stated before the run: k_h·d/(k_h + K), d the
    deepest the intent goes outside the zone while the clutch is held, mapped to the slave as the loop maps the
    master (:func:`reference_path_mm`, without tremor). ``jawgauge teleop --simulate`` holds the slave to it."""
    ref = reference_path_mm(plan.intent_m, plan.clutch, config)
    d = np.linalg.norm(zone.penetration(ref * 1e-3), axis=1) * np.asarray(plan.clutch, bool)
    return static_depth_m(float(d.max()), hand_stiffness_n_per_m=operator.stiffness_n_per_m, zone_stiffness_n_per_m=config.zone_stiffness_n_per_m)


def zone_depths(session: OperatorSession, config: TeleopConfig) -> list[dict]:
    """Per zone of a simulated session (slave frame, mm): how deep the intent, the hand and the slave went, against
    the static depth k_h·d/(k_h + K) and the dynamic bound (:func:`jawgauge.control.safety.dynamic_depth_bound_m`).

    The intent and the hand are mapped to the slave as the master is (the reference plus scale·R·(x − master)),
    so depths compare in one frame; the bound is linear in depth and speed, so it holds there too. Each contact
    (a run of clutched samples with the hand outside) is bounded by its own largest intent depth and its entry
    speed: the hand's speed along the normal, the larger backward difference of its first two samples outside.
    The hand's depth is of its own position (the master's reading without the tremor added to it), which
    includes its response to the part of the zone's force the tremor drives; the slave's adds the filter's
    residual tremor. Neither tremor effect is a term of the bound.
    """
    run, plan = session.run, session.plan
    intent, hand = in_slave_frame(run, plan.intent_m, config), in_slave_frame(run, session.hand_m, config)
    K, C = config.zone_stiffness_n_per_m, config.zone_damping_n_s_per_m
    out = []
    for zone in config.zones:
        depth = lambda p: np.linalg.norm(zone.penetration(p * 1e-3), axis=1) * 1e3
        d_int, d_hand = depth(intent) * run.clutch, depth(hand) * run.clutch
        P = zone.penetration(hand * 1e-3)
        normal = P / np.maximum(np.linalg.norm(P, axis=1, keepdims=True), 1e-300)
        speed = np.zeros(len(hand))
        speed[1:] = np.sum(np.diff(hand, axis=0) * normal[1:], axis=1) * config.rate_hz  # mm/s along the normal, into the zone's outside
        outside = d_hand > 0
        starts = np.flatnonzero(outside & ~np.r_[False, outside[:-1]])
        bound, v_max = 0.0, 0.0
        for i0 in starts:
            i1 = i0 + int(np.argmin(outside[i0:])) if not outside[i0:].all() else len(outside)
            v0 = max(0.0, float(np.max(speed[i0:min(i0 + 2, i1)])))
            v_max = max(v_max, v0)
            bound = max(bound, dynamic_depth_bound_m(float(d_int[i0:i1].max()) * 1e-3, v0 * 1e-3, stiffness_n_per_m=K, damping_n_s_per_m=C,
                                                     operator=session.operator) * 1e3)
        static = static_depth_m(float(d_int.max()), hand_stiffness_n_per_m=session.operator.stiffness_n_per_m, zone_stiffness_n_per_m=K)
        slave = float(np.max(depth(run.slave_mm)))
        out.append({"intent_depth_mm": float(d_int.max()), "static_depth_mm": static, "hand_depth_mm": float(d_hand.max()),
                    "slave_depth_mm": slave, "approach_speed_mm_per_s": v_max, "dynamic_depth_mm": bound,
                    "within_static_depth": bool(slave <= static + 1e-9), "within_dynamic_depth": bool(slave <= bound + 1e-9),
                    "hand_within_dynamic_depth": bool(float(d_hand.max()) <= bound + 1e-9)} | depth_limit_check(zone, slave))
    return out


def depth_limit_check(zone, slave_depth_mm: float, *, tolerance_mm: float = 1e-6) -> dict:
    """The zone's stated depth limit (mm, or ``None``) and whether a slave depth keeps it (``None`` without a limit);
    ``tolerance_mm``: the inverse kinematics' (the slave is placed at its command to 1e-6 mm)."""
    if zone.depth_limit_m is None:
        return {"depth_limit_mm": None, "within_depth_limit": None}
    limit = zone.depth_limit_m * 1e3
    return {"depth_limit_mm": limit, "within_depth_limit": bool(slave_depth_mm <= limit + tolerance_mm)}


def band_power(x, rate_hz: float, band_hz=TREMOR_BAND_HZ) -> float:
    """Mean power of ``x`` (N, d) in ``band_hz`` (zero-phase 4th-order band-pass), summed over columns."""
    x = np.asarray(x, float).reshape(len(x), -1)
    bp = signal.butter(4, band_hz, btype="bandpass", fs=rate_hz, output="sos")
    y = signal.sosfiltfilt(bp, x - x.mean(axis=0), axis=0)
    return float(np.mean(np.sum(y * y, axis=1)))


def best_lag_s(t_s, reference, output, *, slow_hz: float = 3.0, max_s: float = 0.1, step_s: float = 0.0005, rate_hz: float | None = None) -> float:
    """The lag that best aligns ``output``'s slow part (below ``slow_hz``) with ``reference``'s (s; positive: output late):
    :func:`jawgauge.control.tremor.slow_lag`, the tremor bench's delay."""
    t = np.asarray(t_s, float)
    rate = rate_hz or 1.0 / float(np.median(np.diff(t)))
    return slow_lag(t, reference, output, rate_hz=rate, slow_hz=slow_hz, max_s=max_s, step_s=step_s)[0]


@dataclass(frozen=True)
class LoopFigures:
    """A slave path against the scaled master path: distance RMS and max (mm), the 8–12 Hz power removed (share),
    the delay added (ms), and per zone the largest depth outside it (mm)."""

    rms_mm: float
    max_mm: float
    tremor_power_removed: float
    delay_ms: float
    n_samples: int
    zone_depth_mm: tuple = ()

    def to_dict(self) -> dict:
        return {"rms_mm": self.rms_mm, "max_mm": self.max_mm, "tremor_power_removed": self.tremor_power_removed, "delay_ms": self.delay_ms,
                "n_samples": self.n_samples, "zone_depth_mm": list(self.zone_depth_mm)}


def loop_figures(t_s, reference_mm, slave_mm, *, rate_hz: float, zones=(), band_hz=TREMOR_BAND_HZ) -> LoopFigures:
    """Consistency of ``slave_mm`` with ``reference_mm`` (both (N, 3), slave frame, uniform at ``rate_hz``).

    ``tremor_power_removed`` = 1 − (8–12 Hz power of the slave path) / (that of the reference);
    ``delay_ms`` = :func:`best_lag_s`; zone depths are of the slave path.
    """
    ref = np.asarray(reference_mm, float)
    out = np.asarray(slave_mm, float)
    d = np.linalg.norm(out - ref, axis=1)
    removed = 1.0 - band_power(out, rate_hz, band_hz) / band_power(ref, rate_hz, band_hz)
    lag = best_lag_s(t_s, ref, out, rate_hz=rate_hz)
    depths = tuple(float(np.max(np.linalg.norm(z.penetration(out * 1e-3), axis=1)) * 1e3) for z in zones)
    return LoopFigures(float(np.sqrt(np.mean(d * d))), float(d.max()), float(removed), lag * 1e3, len(d), depths)


def default_zone(config: TeleopConfig = TeleopConfig(), *, radius_mm: float = 24.0, centre_offset_mm=(-2.0, 4.0, 0.0),
                 depth_limit_m: float | None = None) -> SphericalZone:
    """The ring task's spherical zone (slave frame, m): about the slave's home tip, the tumour's region of the demo task."""
    home = tip_position_mm(np.asarray(config.home_deg, float), config.arm)
    return SphericalZone(tuple((home + np.asarray(centre_offset_mm, float)) * 1e-3), radius_mm * 1e-3, depth_limit_m)


__all__.append("default_zone")

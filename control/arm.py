"""The simulated arm of seed 001: a true wire model, encoders, hidden joint effects, poses and planar kinematics.

A pose is set the way a lab sets it: the controller turns the desired joint
angles into motor commands with the model it believes (the nominal one), the
motors settle on them within the servo's error, the encoders read them to
their step, and the joints go where the *true* wire model (nominal plus the
manufacturing errors) and the hidden effects put them:

* ``dead_band`` (``width_deg``, motor degrees): friction at reversals; the
  joint lags the motor by half the width in the direction the motor
  approached the pose from (a play operator on each wire, :func:`play`);
* ``elasticity`` (``stretch_deg``): the wire stretches under the joint's
  elastic load (a spring-like backbone whose torque grows with the joint's
  deflection), so the joint falls short of the motor by ``stretch_deg`` at
  40° of deflection, in proportion below that. A load that grows linearly with
  the angle looks to static data like a slightly longer lever: identification
  takes it up into h/R (it is there to show that, not to be named).

The poses follow seed §3.2.2 (each joint swept −40…40° in 5° steps, the others
at rest, 17 poses per joint) and, for validation, random poses with every joint
uniform within the limits. The motors travel straight from one pose to the
next, starting from rest, so the direction of approach of every motor is the
sign of its change from the row before.

Examples
--------
>>> cfg = ArmConfig.seeded(3)
>>> q_true, motors, signs = simulate_poses(protocol_joint_angles_deg(), cfg, rng=0)
>>> q_true.shape, bool(np.abs(q_true).max() < 41.0)
((102, 6), True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from jawgauge.io import InputError
from jawgauge.poses import approach_signs

from .effects import parse_name_value, play_operator
from .wire import N_JOINTS, PARAMETER_NAMES, WireModel, protocol_joint_angles_deg

__all__ = [
    "ARM_EFFECTS",
    "SEED_LINK_LENGTHS_MM",
    "ArmConfig",
    "parse_arm_effect",
    "simulate_poses",
    "play",
    "random_joint_angles_deg",
    "planar_positions_mm",
    "protocol_joint_angles_deg",
]

#: hidden joint effect → its parameter (motor degrees)
ARM_EFFECTS = {"dead_band": "width_deg", "elasticity": "stretch_deg"}

#: seed Table 2's lengths L_i (mm), ordered from joint 1 (rotary) to the end fixture
SEED_LINK_LENGTHS_MM = (63.53, 19.09, 38.49, 49.04, 37.40, 26.00, 20.00)


def parse_arm_effect(text: str) -> tuple[str, float]:
    """``"dead_band=0.5"`` → ``("dead_band", 0.5)``.

    Examples
    --------
    >>> parse_arm_effect("elasticity=0.3")
    ('elasticity', 0.3)
    """
    name, v = parse_name_value(text, ARM_EFFECTS, what="arm effect")
    if not (math.isfinite(v) and 0 <= v <= 10):
        raise InputError(None, f"{name}={v:g} is outside 0…10 deg", f"give {ARM_EFFECTS[name]} between 0 and 10")
    return name, v


@dataclass(frozen=True)
class ArmConfig:
    """The simulated arm.

    Parameters
    ----------
    true_model : WireModel
        The arm as built (nominal plus manufacturing errors).
    nominal_model : WireModel
        What the controller believes (default seed Table 5).
    encoder_step_deg : float
        Encoder resolution at the motor angle θd (readings are multiples of it).
    servo_error_deg : float
        The motor settles within ± this of its command (uniform).
    effects : tuple of (name, value)
        Hidden joint effects (:data:`ARM_EFFECTS`).
    link_lengths_mm : the planar kinematics' link lengths, joint 1 to the tool tip.
    """

    true_model: WireModel = field(default_factory=WireModel.nominal)
    nominal_model: WireModel = field(default_factory=WireModel.nominal)
    encoder_step_deg: float = 0.01
    servo_error_deg: float = 0.005
    effects: tuple = ()
    link_lengths_mm: tuple = SEED_LINK_LENGTHS_MM

    def __post_init__(self):
        object.__setattr__(self, "effects", tuple((str(n), float(v)) for n, v in self.effects))
        for n, _ in self.effects:
            if n not in ARM_EFFECTS:
                raise ValueError(f"unknown arm effect {n!r}")
        if self.encoder_step_deg < 0 or self.servo_error_deg < 0:
            raise ValueError("encoder_step_deg and servo_error_deg must be >= 0")
        if len(self.link_lengths_mm) != N_JOINTS + 1:
            raise ValueError("link_lengths_mm has one length per joint plus the tool")

    @classmethod
    def seeded(cls, seed: int, *, error_mm: float = 0.1, **kw) -> "ArmConfig":
        """An arm with manufacturing errors uniform in ±``error_mm`` on all 19 parameters, drawn from ``seed``."""
        nom = WireModel.nominal()
        err = np.random.default_rng([seed, 11]).uniform(-error_mm, error_mm, len(PARAMETER_NAMES))
        return cls(true_model=WireModel(tuple(nom.vector + err)), nominal_model=nom, **kw)

    def effect(self, name: str) -> float:
        return sum(v for n, v in self.effects if n == name)

    @property
    def errors_mm(self) -> dict:
        return {n: t - m for n, t, m in zip(PARAMETER_NAMES, self.true_model.params_mm, self.nominal_model.params_mm)}

    def to_dict(self) -> dict:
        return {"true_model_mm": self.true_model.to_dict(), "nominal_model_mm": self.nominal_model.to_dict(),
                "manufacturing_errors_mm": self.errors_mm, "encoder_step_deg": self.encoder_step_deg,
                "servo_error_deg": self.servo_error_deg, "effects": {n: {ARM_EFFECTS[n]: v} for n, v in self.effects},
                "link_lengths_mm": list(self.link_lengths_mm)}


def random_joint_angles_deg(n: int, rng, *, range_deg: float = 40.0) -> np.ndarray:
    """``n`` poses with every joint uniform in ±``range_deg`` (the seed's random joint sets)."""
    return np.random.default_rng(rng).uniform(-range_deg, range_deg, (n, N_JOINTS))


def simulate_poses(target_deg, config: ArmConfig, rng, *, model: WireModel | None = None):
    """Set each pose in turn; return the true joint angles, the encoder readings and the approach signs.

    Parameters
    ----------
    target_deg : (N, 6) desired joint angles, in the order visited (from rest)
    config : ArmConfig
    rng : seed or Generator for the servo error
    model : the model the controller commands with (default ``config.nominal_model``)

    Returns
    -------
    (joint_deg, motor_reading_deg, signs)
        ``(N, 6)`` each: where the joints are, what the encoders read, and the
        direction each motor approached the pose from.
    """
    rng = np.random.default_rng(rng)
    targets = np.atleast_2d(np.asarray(target_deg, float))
    command = (model or config.nominal_model).motor_angles_deg(targets)
    # a motor whose command does not change stays where it is; one that moves settles within the servo's error
    moved = np.diff(np.vstack([np.zeros(N_JOINTS), command]), axis=0) != 0
    error = rng.uniform(-config.servo_error_deg, config.servo_error_deg, command.shape)
    for k in range(1, len(error)):
        error[k] = np.where(moved[k], error[k], error[k - 1])
    motor = command + np.where(moved.cumsum(axis=0) > 0, error, 0.0)
    step = config.encoder_step_deg
    reading = np.round(motor / step) * step if step > 0 else motor.copy()
    signs = approach_signs(command)
    effective = play(motor, config.effect("dead_band"))
    joints = config.true_model.joint_angles_deg(effective)
    stretch = config.effect("elasticity")
    if stretch > 0:
        # the wire's stretch grows with the joint's deflection: solve θ = f⁻¹(θd − s·θ/40) by fixed point
        for _ in range(50):
            load = effective.copy()
            load[:, 1:] -= stretch * joints[:, 1:] / 40.0
            new = config.true_model.joint_angles_deg(load)
            if np.abs(new - joints).max() < 1e-12:
                break
            joints = new
    return joints, reading, signs


def play(motor_deg, width_deg: float) -> np.ndarray:
    """The wire's end behind a dead band of ``width_deg``, pose by pose: it moves only when the motor pushes it.

    A play operator per motor, from the centre of the band at rest:
    ``y_k = clip(y_{k-1}, m_k - w/2, m_k + w/2)``.

    Examples
    --------
    >>> play([[1.0] * 6, [3.0] * 6, [2.5] * 6], 1.0)[:, 0].tolist()
    [0.5, 2.5, 2.5]
    """
    m = np.atleast_2d(np.asarray(motor_deg, float))
    if width_deg <= 0:
        return m.copy()
    return np.column_stack([play_operator(m[:, j], width_deg, initial_deg=0.0) for j in range(m.shape[1])])


def planar_positions_mm(joint_deg, link_lengths_mm=SEED_LINK_LENGTHS_MM) -> np.ndarray:
    """Planar forward kinematics: the far end of every link, ``(N, 7, 2)`` mm, joint 1 at the origin.

    Rows are joints 2…6, the end of link 6 and the tool tip (the last is the end effector).

    Every joint turns about an axis normal to the plane; link k (after joint
    k) points at the sum of joints 1…k from the x axis; the last length is the
    tool beyond joint 6.

    Examples
    --------
    >>> planar_positions_mm([[90.0, 0, 0, 0, 0, 0]], (1, 1, 1, 1, 1, 1, 1))[0, -1].round(9).tolist()
    [0.0, 7.0]
    """
    q = np.atleast_2d(np.asarray(joint_deg, float))
    heading = np.radians(np.cumsum(q, axis=1))  # (N, 6)
    lengths = np.asarray(link_lengths_mm, float)
    heading = np.concatenate([heading, heading[:, -1:]], axis=1)  # the tool continues link 6
    steps = lengths * np.stack([np.cos(heading), np.sin(heading)], axis=-1).transpose(2, 0, 1)
    return np.cumsum(steps.transpose(1, 2, 0), axis=1)

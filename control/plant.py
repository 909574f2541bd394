"""Closed-loop simulator of the seed 000 cable-pulley instrument (§2.1, Eq. 1–10).

Model
-----
A position-controlled DC motor drives a drum; a closed, pre-tensioned cable
loop runs from the drum over idler pulleys to the jaw pulley and back
(seed Fig. 5 and Eq. 1: the ring M–1–2–I–3–4–M)::

    motor ──clearance── drum ─k,c─ idler 1 ─k,c─ idler 2 ─k,c─ JAW
                          └──k,c── idler 4 ─k,c─ idler 3 ─k,c───┘

* motor: rotor + gearhead inertia, Coulomb + viscous friction, torque
  ``τ = Ct·I`` (Eq. 10) with ``I`` the PID output (an ideal current loop);
* clearance: the lumped play of gearhead, drum key and cable slack between the
  motor and the drum. Inside it the motor runs free (stage I of Fig. 6); at
  contact the two bodies join in an inelastic impact and move as one body as
  long as the contact pushes;
* every cable segment is a spring–damper (``k``, ``c``, jaw-equivalent
  torsional values ``k·r²``). The pre-tension keeps both strands taut, so it
  cancels and the loop is linear: the seed's ``[K]``, ``[C]`` matrices;
* every pulley (idlers, jaw) has its inertia, a Coulomb friction moment
  (stick–slip, Karnopp) and a viscous moment (Eq. 1's ``f``);
* the drive: PID on the encoder angle against the command θc at the 1 kHz
  drive clock, current sensor with Gaussian noise, encoder quantisation.

Units: motor-side quantities (inertia, friction, Ct) are given at the motor
shaft; everything on the cable side (drum, pulleys, jaw, cable) is
*jaw-equivalent*, i.e. reflected to the jaw axis, and angles are jaw-equivalent
degrees throughout (motor angle = encoder angle / nominal ratio).

Integrator
----------
Semi-implicit (symplectic) Euler with ``n`` equal sub-steps per 1 kHz tick
(the motor torque is held over the tick, as a drive's current loop does).
``n`` is chosen from the fastest cable mode so that ``ω_max·dt ≤ 0.35``
(seed instrument: 220 Hz pulley modes, 4 sub-steps, dt = 0.25 ms; clean
instrument: 780 Hz, 19 sub-steps). 60 s of drive clock take ≈ 1–2 s of
wall time (benchmarks/bench_plant.py). Coulomb friction
uses Karnopp's stick rule (a pulley at rest stays at rest while the spring
forces on it are within its friction moment; a moving pulley whose velocity
would change sign within a step stops). The cable-side inertias are
*effective* values: large enough to keep the cable modes near 220 Hz, far
above the motion band and below the drive's Nyquist limit, so that they
neither show in 1 kHz data nor force tiny steps (real pulleys are lighter;
set them and the sub-step count follows). Their inertial torque is < 0.1 % of the
friction moments, so the data do not depend on them.

Movement stage (truth)
----------------------
``stage = +1`` / ``-1`` while the jaw moves (slips) in the positive / negative
direction driven by the motor (clearance taken up in that direction);
``stage = 0`` while the jaw is not driven: the clearance is open (Fig. 6
stage I: small current, motor inertia and friction only) or it is closed but
the cable tension is still below the pulleys' and jaw's breakaway, so the
cable stretches while the jaw sticks (stage II: rising current). This is
the seed's ξ (§2.3): 0 = backlash hysteresis, ±1 = normal movement. After a
reversal the stage-0 interval runs: the stretched cable relaxes (the current
falls to ≈ 0, the drum still touching the motor), the clearance is crossed
(``engaged == 0``, stage I), the cable stretches the other way (``engaged`` =
new direction, stage II) until the jaw breaks away (stage III, ±1). The jaw
counts as moving when it slipped during the last tick or sits at breakaway
(cable moment ≥ 99 % of its friction) while the drum still advances, so the
slow crawl into a turn does not flicker between stick and slip.

Effects (``PlantConfig.effects``, the vocabulary of docs/diagnosis.md)
--------------------------------------------------------
``backlash=w``        clearance width w (jaw-equivalent degrees), replacing the default;
``coulomb_friction=F`` an extra Coulomb moment ``F·Ct·N`` on the jaw: ±F amperes;
``cable_elasticity=f`` cable stiffness, jaw inertia and the jaw's viscous load set
                       so that the jaw on the cable is a second-order system of
                       natural frequency f and damping ratio ``elastic_damping_ratio``
                       (the cable's own damping is then zero);
``time_delay=d``       ``jaw_measured_deg`` is the true jaw angle d seconds late;
``hysteresis=a``       a Bouc–Wen element (:func:`~jawgauge.control.effects.bouc_wen_step`)
                       between drum and cable: smooth lag saturating at a;
``scale_error=g``      the true ratio differs from the nominal one: the cable
                       moves g × the motor (jaw-equivalent), torque scales by g.

They act in :data:`~jawgauge.control.effects.TRANSMISSION_ORDER`, the order the
diagnosis' model uses too: clearance at the motor → Bouc–Wen between drum and
cable → ratio → the cable with the jaw's friction and elasticity → the
observer's delay.

A play that drifts
------------------
``clearance_growth_per_s``, ``clearance_swing`` (at ``clearance_swing_hz``) and
``clearance_load_per_Nm`` make the clearance change during a run (wear, cable
tension and temperature, a key that yields under load); ``PlantResult.clearance_deg``
holds it tick by tick.

Replaying a recording
---------------------
:func:`replay_plant` imposes a recorded motor angle (an ideal position drive in
place of the PID) and simulates the cable side: the re-simulation of
``jawgauge simulate --like RECORDING --model diagnosis.json``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from jawgauge.progress import progress

from .effects import EFFECTS, Effect, bouc_wen_step, delay_signal

__all__ = ["PlantConfig", "PlantResult", "simulate_plant", "replay_plant", "DRIFT_FIELDS"]

#: the PlantConfig fields that make the play drift during a run (``jawgauge simulate --play-drift FIELD=VALUE``)
DRIFT_FIELDS = ("clearance_growth_per_s", "clearance_swing", "clearance_swing_hz", "clearance_load_per_Nm", "clearance_load_time_s")

_DEG = math.pi / 180.0


@dataclass(frozen=True)
class PlantConfig:
    """Physical parameters of the instrument and its drive (defaults: the seed instrument).

    Motor-side values are at the motor shaft; cable-side values (``drum_*``,
    ``cable_*``, ``idler_*``, ``jaw_*``, ``clearance_deg``) are jaw-equivalent,
    i.e. reflected to the jaw axis (a pulley of radius r_i and inertia J_i on a
    cable that turns the jaw pulley of radius r_J adds J_i·(r_J/r_i)²; a linear
    cable stiffness k adds k·r_J²).
    """

    # --- drive
    rate_hz: float = 1000.0  #: drive clock (PID, sampling), Hz
    torque_constant_Nm_per_A: float = 0.0234  #: Ct of Eq. 10 (Maxon RE 25 class), N·m/A
    gear_ratio: float = 19.0  #: planetary gearhead, motor turns per drum turn
    drum_radius_m: float = 0.006  #: motor drum radius r_M
    jaw_pulley_radius_m: float = 0.005  #: jaw pulley radius r_I; nominal ratio = gear·r_I/r_M
    encoder_counts_per_rev: int = 4096  #: motor-shaft encoder (1024 lines, quadrature)
    motor_inertia_kgm2: float = 1.2e-6  #: rotor + gearhead at the motor shaft
    motor_friction_Nm: float = 4.0e-4  #: Coulomb friction at the motor shaft (brushes, gearhead)
    motor_viscous_Nms: float = 1.0e-6  #: viscous friction at the motor shaft, N·m·s/rad
    # PID: ≈ 40 Hz bandwidth on the reflected motor inertia (3.0e-4 kg·m²), 12 % overshoot
    # on a step; the encoder's quantisation makes ≈ 9 mA rms of current dither.
    kp_A_per_deg: float = 0.5  #: PID proportional gain (jaw-equivalent error → current)
    ki_A_per_deg_s: float = 10.0  #: PID integral gain
    kd_A_s_per_deg: float = 5.0e-3  #: PID derivative gain (on the error, low-passed)
    derivative_cutoff_hz: float = 200.0  #: first-order low-pass of the derivative term
    max_current_A: float = 3.0  #: drive current limit (anti-windup: integrator holds)
    current_noise_A: float = 0.005  #: current-sensor noise, 1 σ
    current_offset_A: float = 0.0  #: current-sensor offset
    # --- transmission (jaw-equivalent)
    clearance_deg: float = 5.8  #: total clearance (play) between motor and drum
    drum_inertia_kgm2: float = 3.0e-6  #: drum (cable side of the clearance)
    cable_stiffness_Nm_per_rad: float = 2.9  #: per segment, k·r_J² (k ≈ 1.2e5 N/m)
    cable_damping_Nms: float = 1.2e-3  #: per segment, c·r_J²
    idler_inertia_kgm2: tuple = (3.0e-6, 3.0e-6, 3.0e-6, 3.0e-6)  #: idlers; first half on the drum→jaw strand
    idler_friction_Nm: tuple = (6.0e-3, 6.0e-3, 6.0e-3, 6.0e-3)  #: Coulomb friction moments of the idlers
    idler_viscous_Nms: float = 1.0e-4  #: viscous moment of each idler
    jaw_inertia_kgm2: float = 5.0e-6  #: jaw + jaw pulley
    jaw_friction_Nm: float = 1.6e-2  #: Coulomb friction of the jaw (pivot, seal)
    jaw_viscous_Nms: float = 1.0e-3  #: viscous load on the jaw
    elastic_damping_ratio: float = 0.5  #: ζ used by the cable_elasticity effect
    hysteresis_shape: float = 0.5  #: Bouc–Wen A used by the hysteresis effect
    substeps: int = 0  #: integrator sub-steps per tick; 0 = automatic (ω_max·dt ≤ 0.35)
    effects: tuple = ()  #: extra effects (tuple of Effect) on top of this instrument
    # --- a play that drifts during a run (wear, temperature, cable tension, load):
    # clearance(t) = clearance · (1 + growth·t + swing·sin(2π·swing_hz·t) + load·|T̄|),
    # T̄ the cable moment at the drum low-passed over clearance_load_time_s
    clearance_growth_per_s: float = 0.0  #: relative growth of the clearance per second (wear, loosening)
    clearance_swing: float = 0.0  #: relative amplitude of a slow oscillation of the clearance (temperature, tension)
    clearance_swing_hz: float = 0.0  #: its frequency, Hz
    clearance_load_per_Nm: float = 0.0  #: relative widening of the clearance per N·m of cable moment (a key that yields)
    clearance_load_time_s: float = 0.05  #: time constant of the load the clearance follows, s

    def __post_init__(self):
        effs = []
        for e in self.effects:
            if isinstance(e, str):
                from .effects import parse_effect

                e = parse_effect(e)
            elif isinstance(e, dict):
                e = Effect(e["effect"], e[EFFECTS.get(e["effect"], "value")] if e["effect"] != "none" else 0.0)
            if not isinstance(e, Effect):
                raise TypeError(f"effects must be Effect objects, got {type(e).__name__}")
            effs.append(e)
        names = [e.name for e in effs if e.name != "none"]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            from jawgauge.io import ParameterError

            raise ParameterError("effect", f"{{name}} {sorted(dup)[0]} given twice", "give each {name} once")
        object.__setattr__(self, "effects", tuple(effs))
        object.__setattr__(self, "idler_inertia_kgm2", tuple(float(v) for v in self.idler_inertia_kgm2))
        object.__setattr__(self, "idler_friction_Nm", tuple(float(v) for v in self.idler_friction_Nm))
        if len(self.idler_inertia_kgm2) != len(self.idler_friction_Nm):
            raise ValueError("idler_inertia_kgm2 and idler_friction_Nm must have the same length")
        positive = ("rate_hz", "torque_constant_Nm_per_A", "gear_ratio", "drum_radius_m", "jaw_pulley_radius_m",
                    "encoder_counts_per_rev", "motor_inertia_kgm2", "drum_inertia_kgm2", "jaw_inertia_kgm2",
                    "cable_stiffness_Nm_per_rad", "max_current_A", "derivative_cutoff_hz")
        for name in positive:
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"PlantConfig.{name} must be > 0, got {v!r}")
        for name in ("motor_friction_Nm", "motor_viscous_Nms", "clearance_deg", "cable_damping_Nms",
                     "idler_viscous_Nms", "jaw_friction_Nm", "jaw_viscous_Nms", "current_noise_A",
                     "kp_A_per_deg", "ki_A_per_deg_s", "kd_A_s_per_deg", "clearance_swing", "clearance_swing_hz",
                     "clearance_load_per_Nm", "clearance_load_time_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"PlantConfig.{name} must be >= 0, got {v!r}")
        if any(v <= 0 for v in self.idler_inertia_kgm2) or any(v < 0 for v in self.idler_friction_Nm):
            raise ValueError("idler inertias must be > 0 and friction moments >= 0")

    # ------------------------------------------------------------ factories
    @classmethod
    def seed_instrument(cls, effects=()) -> "PlantConfig":
        """The seed 000 instrument: clearance + elastic cable + pulley friction.

        Gives the three movement stages of Fig. 6 and ≈ 3.4° per-cycle MAE on
        θe = 30·sin(2π·0.47 t) without compensation.
        """
        return cls(effects=tuple(effects))

    @classmethod
    def clean(cls, effects=()) -> "PlantConfig":
        """A clean, nearly rigid instrument (the ``rigid`` baseline of docs/diagnosis.md) plus ``effects``.

        No clearance, no idlers, no Coulomb friction anywhere (the current is
        ``a·θ̈ + b·θ̇`` + noise), a cable stiff enough that the jaw lags the motor
        by < 0.01° under its viscous load; the jaw's viscous load keeps it from
        coasting (time constant J/b = 2.5 ms) so that an added clearance acts
        as a play operator.
        """
        return cls(
            motor_friction_Nm=0.0,
            clearance_deg=0.0,
            idler_inertia_kgm2=(),
            idler_friction_Nm=(),
            cable_stiffness_Nm_per_rad=60.0,  # two strands: 120 N·m/rad drum→jaw, 780 Hz mode
            cable_damping_Nms=2.0e-3,
            jaw_inertia_kgm2=5.0e-6,
            jaw_friction_Nm=0.0,
            jaw_viscous_Nms=2.0e-3,
            effects=tuple(effects),
        )

    def with_effects(self, *effects) -> "PlantConfig":
        """A copy with ``effects`` (Effect or "name=value") added."""
        return replace(self, effects=tuple(self.effects) + tuple(effects))

    # ------------------------------------------------------------- plain data
    def to_dict(self) -> dict:
        d = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "effects":
                v = [e.to_dict() for e in v]
            elif isinstance(v, tuple):
                v = list(v)
            d[f.name] = v
        d["nominal_ratio"] = self.nominal_ratio
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "PlantConfig":
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names - {"nominal_ratio"}
        if unknown:
            raise ValueError(f"unknown PlantConfig field(s): {sorted(unknown)}")
        kw = {k: v for k, v in d.items() if k in names}
        for k in ("idler_inertia_kgm2", "idler_friction_Nm", "effects"):
            if k in kw:
                kw[k] = tuple(kw[k])
        return cls(**kw)

    # ----------------------------------------------------------- derived
    @property
    def play_drifts(self) -> bool:
        """True when the clearance changes during a run (growth, swing or load)."""
        return bool(self.clearance_growth_per_s or (self.clearance_swing and self.clearance_swing_hz) or self.clearance_load_per_Nm)

    def clearance_factor(self, t_s, load_Nm=0.0):
        """The clearance at time ``t_s`` under the low-passed cable moment ``load_Nm``, relative to its start value.

        Examples
        --------
        >>> cfg = PlantConfig(clearance_growth_per_s=0.01)
        >>> round(float(cfg.clearance_factor(25.0)), 3)
        1.25
        """
        f = (1.0 + self.clearance_growth_per_s * np.asarray(t_s, float)
             + self.clearance_swing * np.sin(2.0 * math.pi * self.clearance_swing_hz * np.asarray(t_s, float))
             + self.clearance_load_per_Nm * np.abs(load_Nm))
        return np.maximum(f, 0.0)

    @property
    def nominal_ratio(self) -> float:
        """Motor turns per jaw turn: gear ratio × jaw pulley radius / drum radius."""
        return self.gear_ratio * self.jaw_pulley_radius_m / self.drum_radius_m

    def effect(self, name: str) -> float | None:
        """The value of effect ``name`` if present, else None."""
        for e in self.effects:
            if e.name == name:
                return e.value
        return None

    def effective_parameters(self) -> dict:
        """The SI values the simulator runs with after applying the effects (plain data).

        Jaw-equivalent: ``cable_stiffness_Nm_per_rad`` per segment,
        ``drive_stiffness_Nm_per_rad`` drum→jaw (both strands),
        ``pulley_inertia_kgm2`` / ``pulley_friction_Nm`` / ``pulley_viscous_Nms``
        ring order drum→idlers→jaw→idlers, ``jaw_index``; ``clearance_deg``,
        ``scale_gain``, ``delay_s``, ``hysteresis_amplitude_deg``, and for the
        jaw and pulleys as one mass on the drive stiffness ``jaw_natural_hz`` and
        ``jaw_damping_ratio`` (from their viscous loads; the cable's own damping
        is not counted).
        """
        p = self._resolved()
        n_up = p.jaw + 1
        n_dn = len(p.J) - p.jaw
        K = p.ks / n_up + p.ks / n_dn
        Jc = sum(p.J)
        return {
            "nominal_ratio": p.N,
            "clearance_deg": 2.0 * p.h / _DEG,
            "scale_gain": p.g,
            "delay_s": p.delay,
            "hysteresis_amplitude_deg": p.amp / _DEG,
            "hysteresis_shape": p.shape,
            "cable_stiffness_Nm_per_rad": p.ks,
            "cable_damping_Nms": p.cs,
            "drive_stiffness_Nm_per_rad": K,
            "motor_inertia_jaw_eq_kgm2": p.Jm,
            "pulley_inertia_kgm2": list(p.J),
            "pulley_friction_Nm": list(p.F),
            "pulley_viscous_Nms": list(p.B),
            "jaw_index": p.jaw,
            "jaw_natural_hz": math.sqrt(K / Jc) / (2.0 * math.pi),
            "jaw_damping_ratio": sum(p.B) / (2.0 * math.sqrt(K * Jc)),
            "substeps": self.substeps if self.substeps > 0 else p.substeps(self.rate_hz),
        }

    def _resolved(self) -> "_Resolved":
        N = self.nominal_ratio
        NCt = N * self.torque_constant_Nm_per_A
        h = 0.5 * self.clearance_deg * _DEG
        ks, cs = self.cable_stiffness_Nm_per_rad, self.cable_damping_Nms
        n_up = len(self.idler_inertia_kgm2) // 2 + len(self.idler_inertia_kgm2) % 2
        J = list(self.idler_inertia_kgm2[:n_up]) + [self.jaw_inertia_kgm2] + list(self.idler_inertia_kgm2[n_up:])
        F = list(self.idler_friction_Nm[:n_up]) + [self.jaw_friction_Nm] + list(self.idler_friction_Nm[n_up:])
        B = [self.idler_viscous_Nms] * n_up + [self.jaw_viscous_Nms] + [self.idler_viscous_Nms] * (len(J) - n_up - 1)
        jaw = n_up
        g, delay, amp = 1.0, 0.0, 0.0
        for e in self.effects:
            if e.name == "backlash":
                h = 0.5 * e.value * _DEG
            elif e.name == "coulomb_friction":
                F[jaw] += e.value * NCt
            elif e.name == "scale_error":
                g = e.value
            elif e.name == "time_delay":
                delay = e.value
            elif e.name == "hysteresis":
                amp = e.value * _DEG
        fe = self.effect("cable_elasticity")
        if fe is not None:
            # Jaw (plus idlers) on the drum→jaw stiffness K of both strands: ω² = K/J,
            # ζ = b/(2·sqrt(K·J)) from the jaw's viscous load  ⇒  J = b/(2ζω), K = J·ω².
            # The jaw's inertia is raised where needed so that its own viscous load gives
            # ζ without a negative viscous term; then the jaw's viscous moment is set to
            # make ζ exact: Σb = 2ζω·ΣJ.
            w = 2.0 * math.pi * fe
            zeta = self.elastic_damping_ratio
            b_other = sum(B) - B[jaw]
            j_need = (B[jaw] + b_other) / (2.0 * zeta * w) if zeta > 0 else 0.0
            J[jaw] += max(0.0, j_need - sum(J))
            B[jaw] = max(0.0, 2.0 * zeta * w * sum(J) - b_other)
            K = sum(J) * w * w
            # series stiffness of one strand of m segments is ks/m; two strands in parallel
            m_up, m_dn = n_up + 1, len(J) - n_up
            ks = K / (1.0 / m_up + 1.0 / m_dn)
            cs = 0.0
        Jm = self.motor_inertia_kgm2 * N * N
        return _Resolved(
            N=N, NCt=NCt, g=g, h=h, Jm=Jm, Fm=self.motor_friction_Nm * N, Bm=self.motor_viscous_Nms * N * N,
            Jd=self.drum_inertia_kgm2, ks=ks, cs=cs, J=J, F=F, B=B, jaw=jaw, delay=delay, amp=amp,
            shape=self.hysteresis_shape,
        )


@dataclass(frozen=True)
class _Resolved:
    """Effective SI parameters (jaw-equivalent rad, N·m) after applying the effects."""

    N: float
    NCt: float
    g: float
    h: float
    Jm: float
    Fm: float
    Bm: float
    Jd: float
    ks: float
    cs: float
    J: list
    F: list
    B: list
    jaw: int
    delay: float
    amp: float
    shape: float

    def substeps(self, rate_hz: float) -> int:
        w2 = [2.0 * self.ks / j for j in self.J]
        w2.append(2.0 * self.ks * self.g * self.g / self.Jd)
        w_max = math.sqrt(max(w2))
        zeta_rate = max([4.0 * self.cs / j + b / j for j, b in zip(self.J, self.B)] + [4.0 * self.cs / self.Jd])
        dt = 1.0 / rate_hz
        return max(2, math.ceil(w_max * dt / 0.35), math.ceil(zeta_rate * dt / 0.5))


@dataclass(frozen=True)
class PlantResult:
    """Sampled output of :func:`simulate_plant`, one row per 1 kHz drive tick.

    Attributes
    ----------
    t_s, expected_deg, command_deg : drive clock, θe, θc.
    motor_angle_deg : encoder angle / nominal ratio (quantised, jaw-equivalent), θm.
    motor_current_A : measured motor current (sensor noise + offset).
    jaw_angle_deg : true jaw angle θa (no delay, no noise).
    jaw_measured_deg : what a perfect external sensor reports (time_delay applied).
    stage : int8, −1/0/+1 true movement stage (see module docstring).
    current_true_A : noise-free current (the PID output).
    motor_true_deg : motor angle before quantisation (jaw-equivalent).
    drum_angle_deg : drum angle (jaw-equivalent; the cable side of the clearance).
    cable_torque_Nm : net cable moment on the drum (jaw-equivalent), > 0 pulling it back.
    engaged : int8, clearance contact +1 / −1 (motor pushing the drum that way), 0 open;
        always 0 for an instrument without clearance (the drum is then fixed to the motor).
    substeps : integrator sub-steps per tick used.
    """

    t_s: np.ndarray
    expected_deg: np.ndarray
    command_deg: np.ndarray
    motor_angle_deg: np.ndarray
    motor_current_A: np.ndarray
    jaw_angle_deg: np.ndarray
    jaw_measured_deg: np.ndarray
    stage: np.ndarray
    current_true_A: np.ndarray
    motor_true_deg: np.ndarray
    drum_angle_deg: np.ndarray
    cable_torque_Nm: np.ndarray
    engaged: np.ndarray
    substeps: int
    config: PlantConfig = field(repr=False, default=None)
    clearance_deg: np.ndarray = field(repr=False, default=None)  #: the clearance at each tick (it drifts with PlantConfig.clearance_*)

    def __len__(self) -> int:
        return len(self.t_s)

    def drive_columns(self) -> dict:
        """``drive.csv`` columns (docs/recording.md): t_s, motor_angle_deg, motor_current_A, command_deg, expected_deg."""
        return {"t_s": self.t_s, "motor_angle_deg": self.motor_angle_deg, "motor_current_A": self.motor_current_A,
                "command_deg": self.command_deg, "expected_deg": self.expected_deg}

    def truth_columns(self) -> dict:
        """``truth.csv`` columns: t_s, jaw_angle_deg (true, undelayed), stage (−1/0/+1)."""
        return {"t_s": self.t_s, "jaw_angle_deg": self.jaw_angle_deg, "stage": self.stage.astype(np.int64)}

    def jaw_columns(self) -> dict:
        """``jaw.csv`` of an ideal external angle sensor (time_delay applied, no noise)."""
        return {"t_s": self.t_s, "jaw_angle_deg": self.jaw_measured_deg}


def simulate_plant(t_s, expected_deg, config: PlantConfig | None = None, *, rng, controller=None) -> PlantResult:
    """Simulate the closed-loop instrument on the drive clock.

    Parameters
    ----------
    t_s : (N,) array
        Drive clock, uniform at ``config.rate_hz`` (from
        :func:`~jawgauge.control.profiles.motion_profile`).
    expected_deg : (N,) array
        Expected jaw angle θe, degrees.
    config : PlantConfig, optional
        The instrument; default :meth:`PlantConfig.seed_instrument`.
    rng : numpy.random.Generator or int
        Source of the current-sensor noise.
    controller : object, optional
        A compensator in the loop with ``reset()`` and
        ``step(k, t_s, expected_deg, motor_angle_deg, motor_current_A) -> command_deg``,
        called once per tick with the encoder angle sampled at tick ``k`` and the
        latest current measurement (that of tick ``k−1``; 0 at ``k = 0``).
        Without one the command is θe. If it also has
        ``observe_truth(k, stage)``, that is called at the end of each tick with
        the true stage of row ``k`` (so ``step(k+1)`` can use it one tick late:
        the oracle compensator).

    Returns
    -------
    PlantResult

    Examples
    --------
    >>> from jawgauge.control.profiles import motion_profile
    >>> t, th = motion_profile("sine", duration_s=2.0)
    >>> r = simulate_plant(t, th, rng=np.random.default_rng(0))
    >>> sorted(set(r.stage.tolist()))
    [-1, 0, 1]
    """
    cfg, t, xe, p, nsub, noise = _prelude(t_s, expected_deg, config, rng)
    n = t.size
    if controller is not None and hasattr(controller, "reset"):
        controller.reset()
    out = _run_ticks(t, xe, cfg, p, nsub, noise, controller)
    jaw_true = out["jaw"]
    jaw_meas = delay_signal(t, jaw_true, p.delay) if p.delay > 0 else jaw_true.copy()
    return PlantResult(
        t_s=t.copy(), expected_deg=xe.copy(), command_deg=out["cmd"], motor_angle_deg=out["meas"],
        motor_current_A=out["Im"], jaw_angle_deg=jaw_true, jaw_measured_deg=jaw_meas, stage=out["stage"],
        current_true_A=out["I"], motor_true_deg=out["mot"], drum_angle_deg=out["drum"], cable_torque_Nm=out["ten"],
        engaged=out["eng"], substeps=nsub, config=cfg, clearance_deg=out["clear"],
    )


def replay_plant(t_s, motor_deg, config: PlantConfig | None = None, *, rng, expected_deg=None) -> PlantResult:
    """Replay a recorded motor angle through the instrument: the motor follows it exactly, the cable side is simulated.

    An ideal position drive takes the place of the PID, so the plant's jaw
    answers the very motor motion a recording holds (a real rig's drive and
    its tracking error are not those of the simulated drive). The current is
    the inverse dynamics of the imposed motion (motor and, while the
    clearance is closed, drum inertia, motor friction, the cable's moment) plus
    the sensor's noise.

    Parameters
    ----------
    t_s : (N,) array
        Drive clock, uniform at ``config.rate_hz``.
    motor_deg : (N,) array
        Motor angle (jaw-equivalent degrees), e.g. a recording's ``motor_angle_deg``.
    config : PlantConfig, optional
        The instrument; default :meth:`PlantConfig.seed_instrument`.
    rng : numpy.random.Generator or int
        Source of the current-sensor noise.
    expected_deg : (N,) array, optional
        Kept as the result's θe and θc (default ``motor_deg``).

    Examples
    --------
    >>> t = np.arange(0, 4, 1e-3)
    >>> m = 20 * np.sin(2 * np.pi * 0.5 * t)
    >>> r = replay_plant(t, m, PlantConfig.clean(["backlash=2"]), rng=0)
    >>> bool(np.abs(r.motor_angle_deg - m).max() < 1e-9), round(float(np.ptp(r.motor_angle_deg - r.jaw_angle_deg)), 1)
    (True, 2.0)
    """
    cfg, t, xm, p, nsub, noise = _prelude(t_s, motor_deg, config, rng)
    xe = xm if expected_deg is None else np.asarray(expected_deg, dtype=float)
    n = t.size
    mech = _Mechanics(p, 1.0 / cfg.rate_hz / nsub, nsub)
    mech.thm = mech.thd = xm[0] * _DEG  # at rest at the first angle, centred in the clearance
    mech.x = [mech.g * mech.thd] * mech.m
    drift = _PlayDrift(cfg, p.h) if cfg.play_drifts and p.h > 0 else None
    out = {k: np.empty(n) for k in ("jaw", "drum", "ten", "clear")}
    stage, eng = np.zeros(n, dtype=np.int8), np.zeros(n, dtype=np.int8)
    xm_rad = (xm * _DEG).tolist()
    xj_prev = mech.x[mech.jaw]
    for k in range(n):
        if drift is not None:
            mech.h = drift.half_width(float(t[k]), out["ten"][k - 1] if k else 0.0)
        out["clear"][k] = 2.0 * mech.h / _DEG
        xj = mech.x[mech.jaw]
        out["jaw"][k], out["drum"][k], eng[k] = xj / _DEG, mech.thd / _DEG, mech.eng
        stage[k] = mech.stage(xj_prev)
        xj_prev = xj
        out["ten"][k] = -mech.advance_imposed(xm_rad[min(k + 1, n - 1)])
    # inverse dynamics of the imposed motion: τ = J·θ̈ + B·θ̇ + F·sgn(θ̇) + cable moment (drum only while in contact)
    dt = 1.0 / cfg.rate_hz
    w = np.gradient(xm * _DEG, dt)
    a = np.gradient(w, dt)
    J = p.Jm + np.where((eng != 0) | (p.h <= 0), p.Jd, 0.0)
    load = np.where((eng != 0) | (p.h <= 0), out["ten"], 0.0)
    current = (J * a + p.Bm * w + p.Fm * np.sign(w) + load) / p.NCt
    jaw_meas = delay_signal(t, out["jaw"], p.delay) if p.delay > 0 else out["jaw"].copy()
    return PlantResult(
        t_s=t.copy(), expected_deg=np.asarray(xe, float).copy(), command_deg=np.asarray(xe, float).copy(), motor_angle_deg=xm.copy(),
        motor_current_A=current + cfg.current_offset_A + noise, jaw_angle_deg=out["jaw"], jaw_measured_deg=jaw_meas, stage=stage,
        current_true_A=current, motor_true_deg=xm.copy(), drum_angle_deg=out["drum"], cable_torque_Nm=out["ten"], engaged=eng,
        substeps=nsub, config=cfg, clearance_deg=out["clear"],
    )


def _prelude(t_s, angle_deg, config, rng):
    """What both runs start from: the config (default the seed instrument), the checked drive clock and
    angle, the resolved parameters, the substeps per tick and the current sensor's noise (the rng's only draw)."""
    cfg = PlantConfig.seed_instrument() if config is None else config
    if not isinstance(rng, np.random.Generator):
        rng = np.random.default_rng(rng)
    t, x = _drive_clock(t_s, angle_deg, cfg.rate_hz)
    p = cfg._resolved()
    nsub = cfg.substeps if cfg.substeps > 0 else p.substeps(cfg.rate_hz)
    noise = rng.normal(0.0, cfg.current_noise_A, t.size) if cfg.current_noise_A > 0 else np.zeros(t.size)
    return cfg, t, x, p, nsub, noise


def _drive_clock(t_s, expected_deg, rate_hz: float):
    """``t_s`` and θe as float arrays, checked: 1-D, equal length >= 2, finite, uniform at ``rate_hz``."""
    t = np.asarray(t_s, dtype=float)
    xe = np.asarray(expected_deg, dtype=float)
    if t.ndim != 1 or t.shape != xe.shape or t.size < 2:
        raise ValueError("t_s and expected_deg must be 1-D arrays of the same length (>= 2)")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(xe))):
        raise ValueError("t_s and expected_deg must be finite")
    dt_tick = 1.0 / rate_hz
    if not np.allclose(np.diff(t), dt_tick, rtol=1e-6, atol=1e-9):
        raise ValueError(f"t_s must be uniform at rate_hz = {rate_hz:g} (step {dt_tick:g} s)")
    return t, xe


def _run_ticks(t, xe, cfg: PlantConfig, p: "_Resolved", nsub: int, noise: np.ndarray, controller) -> dict:
    """The 1 kHz loop: sample the encoder, ask the controller, run the drive, integrate the mechanics.

    Returns the per-tick output arrays by name (degrees, amperes, N·m).
    """
    n = t.size
    out = {k: np.empty(n) for k in ("cmd", "meas", "I", "Im", "jaw", "mot", "drum", "ten")}
    out["stage"] = np.zeros(n, dtype=np.int8)
    out["eng"] = np.zeros(n, dtype=np.int8)
    out["clear"] = np.full(n, 2.0 * p.h / _DEG)
    out_cmd, out_meas, out_I, out_Im = out["cmd"], out["meas"], out["I"], out["Im"]
    out_jaw, out_mot, out_drum, out_ten, out_stage, out_eng = out["jaw"], out["mot"], out["drum"], out["ten"], out["stage"], out["eng"]
    drive = _Drive(cfg)
    mech = _Mechanics(p, 1.0 / cfg.rate_hz / nsub, nsub)
    enc_per_deg = cfg.encoder_counts_per_rev * p.N / 360.0  # counts per jaw-equivalent degree
    offset = cfg.current_offset_A
    NCt = p.NCt
    noise_l = noise.tolist()
    xe_l = xe.tolist()
    t_l = t.tolist()
    last_meas_I = 0.0
    ctrl_step = controller.step if controller is not None else None
    observe = getattr(controller, "observe_truth", None) if controller is not None else None
    xj_prev = 0.0
    drift = _PlayDrift(cfg, p.h) if cfg.play_drifts and p.h > 0 else None
    bar = progress(desc="plant", total=n, unit="tick")
    for k in range(n):
        if k % 5000 == 4999:
            bar.update(5000)
        if drift is not None:
            mech.h = drift.half_width(t_l[k], out_ten[k - 1] if k else 0.0)
            out["clear"][k] = 2.0 * mech.h / _DEG
        # ---------------------------------------------------------- sample
        meas = round(mech.thm / _DEG * enc_per_deg) / enc_per_deg
        cmd = xe_l[k] if ctrl_step is None else float(ctrl_step(k, t_l[k], xe_l[k], meas, last_meas_I))
        I = drive.current(cmd, meas)
        meas_I = I + offset + noise_l[k]
        last_meas_I = meas_I
        out_cmd[k] = cmd
        out_meas[k] = meas
        out_I[k] = I
        out_Im[k] = meas_I
        # ------------------------------------------------- state at tick k
        xj = mech.x[mech.jaw]
        out_jaw[k] = xj / _DEG
        out_mot[k] = mech.thm / _DEG
        out_drum[k] = mech.thd / _DEG
        out_eng[k] = mech.eng
        out_stage[k] = mech.stage(xj_prev)
        xj_prev = xj
        # ----------------------------------------------------- integrate tick
        out_ten[k] = -mech.advance(I * NCt)
        if observe is not None:
            observe(k, int(out_stage[k]))
    bar.update(n - bar.n)
    bar.close()
    return out


class _PlayDrift:
    """The half-clearance of a play that drifts (:meth:`PlantConfig.clearance_factor`), tick by tick."""

    __slots__ = ("cfg", "h0", "load", "alpha")

    def __init__(self, cfg: PlantConfig, h0: float):
        self.cfg, self.h0, self.load = cfg, h0, 0.0
        # the load the clearance follows is low-passed: a key yields over tens of
        # milliseconds, and a clearance that jumped with the cable moment would chatter
        self.alpha = 1.0 - math.exp(-1.0 / (cfg.rate_hz * max(cfg.clearance_load_time_s, 1e-9)))

    def half_width(self, t_s: float, cable_torque_Nm: float) -> float:
        self.load += self.alpha * (abs(cable_torque_Nm) - self.load)
        c = self.cfg  # clearance_factor on plain floats: this runs every tick, numpy's scalar overhead tripled its cost
        f = 1.0 + c.clearance_growth_per_s * t_s + c.clearance_swing * math.sin(2.0 * math.pi * c.clearance_swing_hz * t_s) + c.clearance_load_per_Nm * abs(self.load)
        return self.h0 * max(f, 0.0)


class _Drive:
    """The drive's PID on the encoder angle (derivative low-passed, conditional integration at the current limit)."""

    __slots__ = ("kp", "ki", "kd", "alpha", "Imax", "dt", "integ", "dfilt", "prev_err")

    def __init__(self, cfg: PlantConfig):
        self.kp, self.ki, self.kd = cfg.kp_A_per_deg, cfg.ki_A_per_deg_s, cfg.kd_A_s_per_deg
        self.dt = 1.0 / cfg.rate_hz
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * cfg.derivative_cutoff_hz * self.dt)
        self.Imax = cfg.max_current_A
        self.integ = 0.0
        self.dfilt = 0.0
        self.prev_err = None

    def current(self, cmd: float, meas: float) -> float:
        """The current for one tick: command θc against the encoder angle, both jaw-equivalent degrees."""
        dt_tick = self.dt
        err = cmd - meas
        draw = 0.0 if self.prev_err is None else (err - self.prev_err) / dt_tick
        self.prev_err = err
        self.dfilt += self.alpha * (draw - self.dfilt)
        I = self.kp * err + self.ki * (self.integ + err * dt_tick) + self.kd * self.dfilt
        Imax = self.Imax
        if I > Imax:
            I = Imax
        elif I < -Imax:
            I = -Imax
        else:
            self.integ += err * dt_tick  # conditional integration: no wind-up at the limit
        return I


class _Mechanics:
    """Motor, clearance, drum, hysteresis and cable ring: the state (rad, rad/s) and its integrator.

    At rest, centred in the clearance. :meth:`advance` integrates one tick
    (semi-implicit Euler, ``nsub`` sub-steps, the motor torque held);
    :meth:`stage` is the true movement stage at the tick's start.
    """

    __slots__ = ("g", "h", "Jm", "Fm", "Bm", "Jd", "ks", "cs", "Jn", "Fn", "Bn", "m", "jaw", "amp", "shape", "has_clear",
                 "dt", "nsub", "thm", "wm", "thd", "wd", "eng", "z", "zr", "x", "v")

    def __init__(self, p: "_Resolved", dt: float, nsub: int):
        self.g, self.h, self.Jm, self.Fm, self.Bm, self.Jd, self.ks, self.cs = p.g, p.h, p.Jm, p.Fm, p.Bm, p.Jd, p.ks, p.cs
        self.Jn, self.Fn, self.Bn = list(p.J), list(p.F), list(p.B)
        self.m = len(self.Jn)
        self.jaw = p.jaw
        self.amp, self.shape = p.amp, p.shape
        self.has_clear = p.h > 0.0
        self.dt, self.nsub = dt, nsub
        self.thm = self.wm = 0.0
        self.thd = self.wd = 0.0
        self.eng = 0  # clearance contact direction, 0 = open
        self.z = 0.0  # hysteresis lag
        self.zr = 0.0  # its rate (for the drive point's velocity)
        self.x = [0.0] * self.m
        self.v = [0.0] * self.m

    def stage(self, xj_prev: float) -> int:
        """The drive moves the jaw in direction s (±1) or not (0), given the jaw's angle one tick ago.

        The jaw slipped during the last tick, or it is at breakaway (cable
        moment within 1 % of its friction) while the drum still advances in
        direction s: a slow crawl at the end of a sweep does not flicker
        between stick and slip. With a clearance, the motor must push the drum that way.
        """
        x, v, jaw, m = self.x, self.v, self.jaw, self.m
        xj = x[jaw]
        F_jaw = self.Fn[jaw]
        if F_jaw > 0.0:
            drive_point = self.g * (self.thd - self.z)
            xl = x[jaw - 1] if jaw > 0 else drive_point
            xr = x[jaw + 1] if jaw + 1 < m else drive_point
            f_jaw = self.ks * (xl - xj) - self.ks * (xj - xr)
        else:
            f_jaw = 0.0
        wd = self.wd
        s = 0
        if xj != xj_prev:
            s = 1 if xj > xj_prev else -1
        elif v[jaw] != 0.0:
            s = 1 if v[jaw] > 0.0 else -1
        elif f_jaw >= 0.99 * F_jaw > 0.0 and wd > 0.0:
            s = 1
        elif -f_jaw >= 0.99 * F_jaw > 0.0 and wd < 0.0:
            s = -1
        return s if s != 0 and (not self.has_clear or self.eng == s) else 0

    def _ring(self, xD: float, vD: float) -> float:
        """One sub-step of the cable ring driven at the drive point (angle ``xD``, rate ``vD``); the net cable moment there.

        Segment j joins ring node j and j+1 (node 0 = the drive point).
        """
        ks, cs, Jn, Fn, Bn, m, dt, x, v = self.ks, self.cs, self.Jn, self.Fn, self.Bn, self.m, self.dt, self.x, self.v
        f_prev = ks * (xD - x[0]) + cs * (vD - v[0])
        fD = -f_prev
        for i in range(m):
            xi = x[i]
            vi = v[i]
            if i + 1 < m:
                f_next = ks * (xi - x[i + 1]) + cs * (vi - v[i + 1])
            else:
                f_next = ks * (xi - xD) + cs * (vi - vD)
            Fs = Fn[i]
            fnf = f_prev - f_next - Bn[i] * vi
            if vi == 0.0:
                if fnf > Fs:
                    vi = (fnf - Fs) / Jn[i] * dt
                elif fnf < -Fs:
                    vi = (fnf + Fs) / Jn[i] * dt
            else:
                vn = vi + (fnf - (Fs if vi > 0.0 else -Fs)) / Jn[i] * dt
                if Fs > 0.0 and vn * vi < 0.0:
                    vn = 0.0  # friction stops the pulley within the step: stick
                vi = vn
            v[i] = vi
            x[i] = xi + vi * dt
            f_prev = f_next
        return fD + f_prev

    def _lag_step(self, z: float, dthd: float) -> tuple:
        """The Bouc–Wen lag between drum and cable after a drum increment ``dthd``: ``(z, its rate)``."""
        z_new = bouc_wen_step(z, dthd, self.amp, self.shape)
        return z_new, (z_new - z) / self.dt

    def advance_imposed(self, thm_end: float) -> float:
        """Integrate one tick with the motor angle imposed (moving linearly to ``thm_end``, rad).

        An ideal position drive: the motor follows a recorded encoder angle
        whatever the load (:func:`replay_plant`). The drum is carried by the
        motor while the clearance is closed and the contact pushes; free inside
        it; at contact it takes the motor's velocity (the motor's inertia is
        infinite). Returns the cable's net moment at the drive point, as
        :meth:`advance`.
        """
        g, h, Jd, amp, has_clear, dt, nsub = self.g, self.h, self.Jd, self.amp, self.has_clear, self.dt, self.nsub
        thm, thd, wd, eng, z, zr = self.thm, self.thd, self.wd, self.eng, self.z, self.zr
        wm = (thm_end - thm) / (dt * nsub)
        fD = 0.0
        for _ in range(nsub):
            fD = self._ring(g * (thd - z), g * (wd - zr))
            Tc = g * fD
            thm += wm * dt
            if has_clear and eng != 0 and (Jd * (wm - wd) / dt - Tc) * eng < 0.0:
                eng = 0  # the contact would pull: the drum separates
            if not has_clear or eng != 0:
                thd_new = thm - eng * h if has_clear else thm
                dthd = thd_new - thd
                thd, wd = thd_new, wm
            else:
                wd += Tc / Jd * dt
                dthd = wd * dt
                thd += dthd
                gap = thm - thd
                if (gap >= h and wm >= wd) or (gap <= -h and wm <= wd):
                    eng = 1 if gap > 0 else -1
                    thd_new = thm - eng * h
                    dthd += thd_new - thd
                    thd, wd = thd_new, wm
            if amp > 0.0:
                z, zr = self._lag_step(z, dthd)
        self.thm, self.wm, self.thd, self.wd, self.eng, self.z, self.zr = thm, wm, thd, wd, eng, z, zr
        return fD

    def advance(self, tau: float) -> float:
        """Integrate one tick under the motor torque ``tau`` (N·m, jaw-equivalent).

        Returns the cable's net moment at the drive point at the end of the
        tick (jaw-equivalent N·m; its negative is the tick's ``cable_torque_Nm``).
        """
        # parameters and state as locals: the sub-step loop is the simulator's hot path
        g, h, Jm, Fm, Bm, Jd = self.g, self.h, self.Jm, self.Fm, self.Bm, self.Jd
        amp, has_clear, dt = self.amp, self.has_clear, self.dt
        thm, wm, thd, wd, eng, z, zr = self.thm, self.wm, self.thd, self.wd, self.eng, self.z, self.zr
        fD = 0.0
        ring = self._ring
        for _ in range(self.nsub):
            fD = ring(g * (thd - z), g * (wd - zr))
            Tc = g * fD  # cable moment on the drum, motor-side coordinates
            # -- motor and drum
            merged = (not has_clear) or eng != 0
            if merged:
                Jt = Jm + Jd
                fnf = tau + Tc - Bm * wm
                if wm == 0.0:
                    if fnf > Fm:
                        a = (fnf - Fm) / Jt
                    elif fnf < -Fm:
                        a = (fnf + Fm) / Jt
                    else:
                        a = 0.0
                else:
                    a = (fnf - (Fm if wm > 0.0 else -Fm)) / Jt
                if has_clear and (Jd * a - Tc) * eng < 0.0:
                    eng = 0  # the contact would pull: the drum separates
                    merged = False
                else:
                    wn = wm + a * dt
                    if Fm > 0.0 and wm != 0.0 and wn * wm < 0.0:
                        wn = 0.0
                    wm = wn
                    thm += wm * dt
                    thd_new = thm - eng * h if has_clear else thm
                    dthd = thd_new - thd
                    wd = wm
                    thd = thd_new
            if not merged:
                fnf = tau - Bm * wm
                if wm == 0.0:
                    if fnf > Fm:
                        wm = (fnf - Fm) / Jm * dt
                    elif fnf < -Fm:
                        wm = (fnf + Fm) / Jm * dt
                else:
                    wn = wm + (fnf - (Fm if wm > 0.0 else -Fm)) / Jm * dt
                    if Fm > 0.0 and wn * wm < 0.0:
                        wn = 0.0
                    wm = wn
                thm += wm * dt
                wd += Tc / Jd * dt
                dthd = wd * dt
                thd += dthd
                gap = thm - thd
                if gap >= h and wm >= wd:
                    eng = 1
                elif gap <= -h and wm <= wd:
                    eng = -1
                if eng != 0:  # inelastic impact: common velocity, momentum kept
                    w = (Jm * wm + Jd * wd) / (Jm + Jd)
                    wm = wd = w
                    thd_new = thm - eng * h
                    dthd += thd_new - thd
                    thd = thd_new
            if amp > 0.0:
                z, zr = self._lag_step(z, dthd)
        self.thm, self.wm, self.thd, self.wd, self.eng, self.z, self.zr = thm, wm, thd, wd, eng, z, zr
        return fD

"""Feedforward backlash compensation (seed 000, Fig. 8, Eq. 11–14) as 1 kHz controllers.

Every controller has ``reset()`` and ``step(k, t_s, expected_deg,
motor_angle_deg, motor_current_A) -> command_deg`` (the plant simulator's
``controller`` hook) and returns θc = θe + θf (Eq. 13).

The law (Eq. 14) and how we read it
------------------------------------
The seed writes θf = θer·sgn(current) while ξ = 0 and θf(t) = θf(t−1) while
ξ = ±1. Taken literally (θf *equal to* θer, restarting from zero at each
reversal) the feedforward only ever adds a fraction of the play: if the motor
follows the command, engagement comes when the motor has crossed the play w,
i.e. when θer + θf − θf(t_k) = w, and holding θf from then on leaves a residual
of about w/4 on every stroke. What makes physical sense, and what we implement:

1. A stroke begins at a reversal (by default of θe, which the feedforward
   controller plans; ``FeatureConfig(reversal_source="current")`` uses the
   current's sign as in the seed, see :mod:`.features` for why θe is the
   default). Remember θf(t_k) and the direction s.
2. While ξ = 0 (the motor in the play, the jaw at rest) *drive* the motor
   across the play: θf = θf(t_k) + s·K·|θer| with the gain K = ``gap_gain``
   (K = 1 is the seed's literal term; K = 4 by default crosses the play about
   five times faster than θe would, without the impact that launches the jaw
   off the motor at K ≳ 10), clamped to ±``cap_factor``·ŵ/2 so that a
   classifier that misses the engagement cannot run the motor away.
3. When ξ turns to s (confirmed by ``confirm_samples`` hits; short flickers
   while the jaw bounces at contact do not restart the count), the jaw has
   just started to move: the motor has crossed the play, which the encoder
   measures as its travel from the stroke's turning point (θmr of Eq. 11,
   taken from where the motor actually turned) at the sample before the
   first hit (the stage seen is a tick old; :class:`~.engagement.EngagementDetector`,
   the same detector the offline play-bias calibration runs over recorded
   runs). That play updates the estimate ŵ
   (median of the last ``play_memory`` plays within ``play_tolerance`` of the
   present one; the trained play seeds it; outliers are counted as
   misdetections), and θf = s·ŵ/2 is held (ξ = ±1) until the next reversal:
   with the jaw centred in the play at rest, jaw = motor − s·w/2 while driven
   in s, so this offset puts the jaw on θe. ``play_bias_deg`` removes the
   classifier's systematic early/late detection measured on training runs.
   That bias depends on how fast the motor meets the drum: the current's
   features (F1–F3) see the acceleration the drive needs to cross the play
   quickly, so the faster the crossing, the earlier the classifier answers
   (a model trained on the seed instrument: ≈ 0 at 90 °/s, ≈ −1° at 170 °/s). With
   ``play_bias_curve=(speeds_deg_per_s, biases_deg)`` each stroke's travel is
   corrected by the bias at its own motor speed |θ̇m| at the run's first hit
   (linear interpolation, held beyond the ends) instead of by one number.
   The bias also differs between the directions (one classifier each, each
   with its own boundary: up to 0.9° apart at equal speed), and the median of
   alternating strokes with two biases jumps between them, so a dict
   ``{+1: curve, −1: curve}`` corrects each direction by its own curve.

The same law runs on three stage sources: the SVM (:class:`SvmCompensator`,
streaming features + :class:`~.stage.StageModel`), the simulator's true stage
(:class:`OracleCompensator`, an upper bound for the law), and none at all.
:class:`InverseCompensator` is the classic model-based alternative:
θc = θe + (ŵ/2)·sgn(θ̇e) with the play width ŵ identified from data.

Examples
--------
>>> c = NoCompensation(); c.reset(); c.step(0, 0.0, 1.5, 0.0, 0.0)
1.5
"""

from __future__ import annotations

import math

import numpy as np

from jawgauge.rerun_paths import COMPENSATORS  # the names, in order, live with the eval/cycle_error contract

from .engagement import EngagementDetector, bias_curves_by_direction
from .features import FeatureConfig, StreamingFeatures

__all__ = [
    "CompensatorConfig",
    "NoCompensation",
    "StageFeedforward",
    "SvmCompensator",
    "OracleCompensator",
    "InverseCompensator",
    "make_compensator",
    "COMPENSATORS",
]


class CompensatorConfig:
    """Parameters of the Eq. 14 law (plain object, read-only by convention)."""

    __slots__ = ("gap_gain", "confirm_samples", "cap_factor", "max_play_deg", "play_memory", "play_tolerance")

    def __init__(self, gap_gain: float = 4.0, confirm_samples: int = 3, cap_factor: float = 1.0, max_play_deg: float = 20.0, play_memory: int = 5, play_tolerance: float = 0.3):
        if not (gap_gain > 0 and confirm_samples >= 1 and cap_factor >= 1 and max_play_deg > 0 and play_memory >= 1 and play_tolerance > 0):
            raise ValueError("need gap_gain > 0, confirm_samples >= 1, cap_factor >= 1, max_play_deg > 0, play_memory >= 1, play_tolerance > 0")
        self.gap_gain = float(gap_gain)
        self.confirm_samples = int(confirm_samples)
        self.cap_factor = float(cap_factor)
        self.max_play_deg = float(max_play_deg)
        self.play_memory = int(play_memory)
        self.play_tolerance = float(play_tolerance)

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__slots__}


class NoCompensation:
    """θc = θe."""

    name = "none"

    def reset(self) -> None:
        self.stage_log = []

    def step(self, k, t_s, expected_deg, motor_angle_deg, motor_current_A) -> float:
        return float(expected_deg)


class StageFeedforward:
    """The Eq. 13–14 law on a stage source ``stage_at(k, row, direction) -> ξ``.

    Subclasses provide :meth:`stage_at`. ``stage_log`` (ξ used each tick) and
    ``play_log_deg`` (play measured at each engagement) are kept for reports.
    """

    name = "feedforward"

    def __init__(self, feature_config: FeatureConfig = FeatureConfig(), config: CompensatorConfig | None = None, play_bias_deg: float = 0.0, prior_play_deg: float | None = None, play_bias_curve=None):
        self.feature_config = feature_config
        self.config = config or CompensatorConfig()
        self.play_bias_deg = float(play_bias_deg)
        self.play_bias_curve = _bias_curve(play_bias_curve)
        self.prior_play_deg = None if prior_play_deg is None or not math.isfinite(prior_play_deg) else float(prior_play_deg)
        if feature_config.load_stream != "current":
            # stage_at is fed the motor current only (the plant and the loop have no torque sensor)
            raise ValueError(f"the stage model's features follow the {feature_config.load_stream} (load_stream), which the compensator is not given: "
                             "use a model trained on runs without a spindle torque, or with features that do not include load_take_up")
        self._features = StreamingFeatures(feature_config)
        self.reset()

    def stage_at(self, k: int, row: np.ndarray, direction: int) -> int:  # pragma: no cover - abstract
        raise NotImplementedError

    def reset(self) -> None:
        self._features.reset()
        self._engagement = EngagementDetector(self.config.confirm_samples)
        self._theta_f = 0.0
        self._theta_f_k = 0.0
        # the play identified in training (if known) seeds the estimate, so the
        # first strokes are compensated and misdetections are judged against it;
        # the list holds plays already corrected for the detection bias
        self._plays: list[float] = [] if self.prior_play_deg is None else [self.prior_play_deg]
        self.rejected_plays = 0
        self.play_log_deg = []
        self.stage_log = []

    def _median_play(self) -> float:
        return float(np.median(self._plays[-self.config.play_memory :])) if self._plays else math.nan

    @property
    def play_deg(self) -> float:
        """Present play estimate ŵ: median of the last accepted engagement plays,
        each less the detection bias (nan before the first)."""
        return self._median_play()

    def detection_bias_deg(self, speed_deg_per_s: float, direction: int = 0) -> float:
        """The classifier's engagement-travel bias at motor speed |θ̇m| in a stroke direction."""
        if self.play_bias_curve is None:
            return self.play_bias_deg
        curve = self.play_bias_curve.get(direction) or self.play_bias_curve.get(0)
        if curve is None:
            return self.play_bias_deg
        v, b = curve
        return float(np.interp(abs(speed_deg_per_s), v, b))

    def accept_play(self, travel: float, speed_deg_per_s: float = 0.0, direction: int = 0) -> None:
        """Keep a measured play if it is within ``play_tolerance`` of the present
        median (which starts at the trained play); others are misdetections of
        the engagement and are only counted. A real change of the play beyond
        the tolerance needs retraining. ``play_log_deg`` keeps the raw travel."""
        play = travel - self.detection_bias_deg(speed_deg_per_s, direction)
        w = self._median_play()
        if math.isnan(w) or abs(play - w) <= self.config.play_tolerance * w:
            self._plays.append(play)
        else:
            self.rejected_plays += 1
        self.play_log_deg.append(travel)

    def step(self, k, t_s, expected_deg, motor_angle_deg, motor_current_A) -> float:
        row = self._features.update(motor_current_A, motor_angle_deg, expected_deg)
        s = self._features.direction
        det = self._engagement
        if s != det.direction:  # a reversal: a new stroke begins from the present θf
            self._theta_f_k = self._theta_f
        xi = self.stage_at(k, row, s)
        self.stage_log.append(xi)
        confirmed = det.update(k, s, motor_angle_deg, xi, row[3])
        if s == 0 or (det.engaged and not confirmed):  # before the first reversal, or θf held (ξ = ±1)
            return float(expected_deg) + self._theta_f
        if confirmed:
            if not det.first_stroke:  # the first stroke starts from an unknown place in the play
                self.accept_play(det.play_deg, det.speed_deg_per_s, s)
            w = self.play_deg
            if not math.isnan(w):
                self._theta_f = 0.5 * s * w
        else:
            w = self.play_deg
            limit = self.config.max_play_deg if math.isnan(w) else w
            target = self._theta_f_k + s * self.config.gap_gain * abs(row[5])
            bound = 0.5 * self.config.cap_factor * limit
            self._theta_f = min(max(target, -bound), bound)
        return float(expected_deg) + self._theta_f


class SvmCompensator(StageFeedforward):
    """Eq. 14 on the streaming SVM stage (:class:`~.stage.StageModel`)."""

    name = "svm"

    def __init__(self, model, config: CompensatorConfig | None = None, play_bias_deg: float | None = None):
        self.model = model
        fc = FeatureConfig.from_model(model)
        curve = None
        if play_bias_deg is None:
            play_bias_deg = float(model.info.get("play_bias_deg") or 0.0)
            # the speed-aware bias measured in training, when the model has one
            # (an explicit play_bias_deg overrides it with a constant)
            curve = bias_curves_by_direction(model.info.get("play_bias_curve"))
        super().__init__(fc, config, play_bias_deg, model.info.get("width_deg"), curve)

    def stage_at(self, k, row, direction):
        return self.model.predict_one(row, direction)


class OracleCompensator(StageFeedforward):
    """Eq. 14 on the simulator's true stage (the law's upper bound).

    The plant reports its true stage after each tick through
    :meth:`observe_truth` (``simulate_plant`` calls a controller's
    ``observe_truth(k, stage)`` when it has one); the oracle uses it at the next
    tick, one tick late, as any real sensor would be. ``truths_seen`` counts
    the reports since the last :meth:`reset`, so a loop can check the oracle
    was shown the truth at all.
    """

    name = "oracle"

    def __init__(self, feature_config: FeatureConfig = FeatureConfig(), config: CompensatorConfig | None = None, play_bias_deg: float = 0.0, prior_play_deg: float | None = None, play_bias_curve=None):
        super().__init__(feature_config, config, play_bias_deg, prior_play_deg, play_bias_curve)

    def reset(self) -> None:
        super().reset()
        self._truth = 0
        self.truths_seen = 0

    def observe_truth(self, k: int, stage: int) -> None:
        self._truth = int(stage)
        self.truths_seen += 1

    def stage_at(self, k, row, direction):
        return self._truth


class InverseCompensator:
    """Classic backlash inverse: θc = θe + (ŵ/2)·sgn(θ̇e).

    The sign of θ̇e comes from the expected trajectory's last change larger
    than ``deadband_deg`` (held through pauses), and ``centre_deg`` is an
    optional offset of the play's centre (identified from data, 0 for a
    centred play).
    """

    name = "inverse"

    def __init__(self, width_deg: float, centre_deg: float = 0.0, deadband_deg: float = 1e-6):
        if not (width_deg >= 0 and math.isfinite(width_deg)):
            raise ValueError("width_deg must be a finite number >= 0")
        self.width_deg = float(width_deg)
        self.centre_deg = float(centre_deg)
        self.deadband_deg = float(deadband_deg)
        self.reset()

    def reset(self) -> None:
        self._prev = None
        self._sign = 0
        self.stage_log = []

    def step(self, k, t_s, expected_deg, motor_angle_deg, motor_current_A) -> float:
        e = float(expected_deg)
        if self._prev is not None and abs(e - self._prev) > self.deadband_deg:
            self._sign = 1 if e > self._prev else -1
        self._prev = e
        return e + self.centre_deg + 0.5 * self.width_deg * self._sign


def _bias_curve(curve):
    """``{direction: (speeds, biases)}`` (direction 0 = both) from one curve or such a dict, validated."""
    if curve is None:
        return None
    if isinstance(curve, dict):
        out = {int(k): _one_curve(c) for k, c in curve.items()}
        if not out or set(out) - {-1, 0, 1}:
            raise ValueError("play_bias_curve keys must be the directions +1, -1 (and 0 for both)")
        return out
    return {0: _one_curve(curve)}


def _one_curve(curve):
    """Validate ``(speeds_deg_per_s, biases_deg)``: equal lengths ≥ 1, speeds increasing."""
    v = np.asarray(curve[0], dtype=float)
    b = np.asarray(curve[1], dtype=float)
    if v.ndim != 1 or v.shape != b.shape or len(v) < 1 or not (np.all(np.isfinite(v)) and np.all(np.isfinite(b))) or np.any(np.diff(v) <= 0):
        raise ValueError("play_bias_curve must be two equal-length finite 1-D sequences with increasing speeds")
    return v, b


def make_compensator(name: str, *, model=None, width_deg=None, feature_config=None, config=None, play_bias_deg=None):
    """Build a controller by name (one of :data:`COMPENSATORS`)."""
    if name == "none":
        return NoCompensation()
    if name == "svm":
        if model is None:
            raise ValueError("the svm compensator needs a trained model")
        return SvmCompensator(model, config, play_bias_deg)
    if name == "oracle":
        fc = feature_config or FeatureConfig.from_model(model)
        prior = width_deg if width_deg is not None else (model.info.get("width_deg") if model is not None else None)
        return OracleCompensator(fc, config, play_bias_deg or 0.0, prior)
    if name == "inverse":
        if width_deg is None:
            raise ValueError("the inverse compensator needs the identified play width")
        return InverseCompensator(width_deg)
    raise ValueError(f"unknown compensator {name!r}; use one of {COMPENSATORS}")

"""Where a stroke's play ends: the compensator's engagement detection, online and offline.

After a reversal the motor crosses the play before it drives the jaw again.
The movement stage ξ (from the classifier, the simulator's truth or the
labels) says when the jaw is driven in the stroke's direction s; the encoder
says how far the motor travelled from its turning point until then. That
travel is the play the Eq. 14 compensator measures on every stroke
(:class:`~jawgauge.control.compensate.StageFeedforward`), and the same
measurement run offline over a recorded run calibrates the classifier's
detection bias (:func:`play_bias_curves`): one detector,
:class:`EngagementDetector`, serves both.

The rule, sample by sample:

* a stroke starts where the direction s changes; the motor's turning point is
  its running extreme against s (the motor lags θe a little at a reversal, so
  the play is crossed from where it actually turned);
* a run of hits ξ = s starts at a hit after a pause longer than
  ``2·confirm_samples`` (short flickers while the jaw bounces at contact do
  not restart it) and is confirmed at its ``confirm_samples``-th hit;
* the play is the motor's travel from the turning point to the encoder sample
  *before* the run's first hit (the stage seen at a tick is a tick old), and
  the speed |θ̇m| is read at that first hit;
* the first stroke starts from an unknown place in the play: its engagement
  is confirmed, but its travel is no play.

Examples
--------
A 20° sine through an ideal play of 4°: every stroke after the first
measures the play to within the motor's travel in one sample.

>>> import numpy as np
>>> from jawgauge.control.effects import play_operator
>>> m = 10 * np.sin(np.linspace(0, 6 * np.pi, 3000))
>>> d = np.sign(np.diff(m, prepend=m[0])).astype(int)
>>> jaw = play_operator(m, 4.0, initial_deg=0.0)
>>> xi = np.sign(np.diff(jaw, prepend=jaw[0])).astype(int)
>>> np.round(engagement_plays(m, d, xi), 1).tolist()
[4.0, 4.0, 4.0, 4.0, 4.0, 4.0]
"""

from __future__ import annotations

import numpy as np

__all__ = ["EngagementDetector", "engagement_plays", "play_bias_curve", "play_bias_curves", "bias_curves_by_direction"]


class EngagementDetector:
    """Streaming detection of each stroke's engagement and the play crossed before it.

    Step it once per sample with :meth:`update`; it returns True at the sample
    where a stroke's engagement is confirmed (once per stroke). Then
    ``play_deg`` holds the motor travel from the turning point,
    ``speed_deg_per_s`` the motor speed at the run's first hit, and
    ``first_stroke`` says whether the travel is unknown (the first stroke).

    Parameters
    ----------
    confirm_samples : int
        Hits ξ = s that confirm an engagement.

    Examples
    --------
    >>> det = EngagementDetector(confirm_samples=1)
    >>> [det.update(k, s, m, xi) for k, (s, m, xi) in enumerate([(1, 0.0, 0), (-1, 1.0, 0), (-1, 0.5, 0), (-1, -2.0, -1)])]
    [False, False, False, True]
    >>> det.play_deg, det.first_stroke
    (0.5, False)
    """

    def __init__(self, confirm_samples: int = 3):
        if confirm_samples < 1:
            raise ValueError("confirm_samples must be >= 1")
        self.confirm_samples = int(confirm_samples)
        self.reset()

    def reset(self) -> None:
        self.direction = 0
        self.strokes = 0
        self.engaged = False
        self.play_deg = 0.0
        self.speed_deg_per_s = 0.0
        self._run = 0
        self._turn = 0.0
        self._prev_m = None
        self._last_hit = -(10**9)

    @property
    def first_stroke(self) -> bool:
        """True in the first stroke, which starts from an unknown place in the play."""
        return self.strokes <= 1

    def update(self, k: int, direction: int, motor_angle_deg: float, xi: int, speed_deg_per_s: float = 0.0) -> bool:
        """One sample: sample index ``k``, stroke direction s, encoder angle, stage ξ, |θ̇m|.

        Returns True when this sample confirms the stroke's engagement.
        """
        m = float(motor_angle_deg)
        prev_m, self._prev_m = (m if self._prev_m is None else self._prev_m), m
        s = direction
        if s != self.direction:  # a reversal: a new stroke begins
            self.direction = s
            self.strokes += 1
            self.engaged = False
            self._run = 0
            self._turn = m
        if s == 0 or self.engaged:
            return False
        self._turn = min(self._turn, m) if s > 0 else max(self._turn, m)
        if xi != s:  # not yet driven in the new direction (−s: still coasting the old way)
            return False
        if self._run == 0 or k - self._last_hit > 2 * self.confirm_samples:
            self._run = 0
            self.play_deg = abs(prev_m - self._turn)
            self.speed_deg_per_s = abs(speed_deg_per_s)
        self._run += 1
        self._last_hit = k
        if self._run < self.confirm_samples:
            return False
        self.engaged = True
        return True


def engagement_plays(motor_angle_deg, direction, xi, *, confirm_samples=3, speed_deg_per_s=None):
    """The play measured at every confirmed engagement of a recorded run (:class:`EngagementDetector` offline).

    Parameters
    ----------
    motor_angle_deg, direction, xi : (N,) arrays
        Encoder angle, stroke direction s (−1/0/+1, e.g. from
        :func:`~jawgauge.control.features.batch_features`) and stage ξ.
    confirm_samples : int
        As the compensator's ``CompensatorConfig.confirm_samples``.
    speed_deg_per_s : (N,) array, optional
        θ̇m per sample (e.g. the features' ``motor_velocity_deg_per_s``
        column). With it the function returns ``(plays, speeds, directions)``:
        also |θ̇m| at each run's first hit (the speed the compensator corrects
        the detection bias with) and the stroke's direction.

    Returns
    -------
    plays : (n,) float array, one per stroke after the first; with
        ``speed_deg_per_s`` also speeds (n,) and directions (n,) int64.
    """
    want_speed = speed_deg_per_s is not None
    m = np.asarray(motor_angle_deg, float).tolist()
    d = np.asarray(direction).tolist()
    x = np.asarray(xi).tolist()
    v = np.abs(np.asarray(speed_deg_per_s, float)).tolist() if want_speed else [0.0] * len(m)
    det = EngagementDetector(confirm_samples)
    plays, speeds, dirs = [], [], []
    for k in range(len(m)):
        if det.update(k, d[k], m[k], x[k], v[k]) and not det.first_stroke:
            plays.append(det.play_deg)
            speeds.append(det.speed_deg_per_s)
            dirs.append(det.direction)
    if want_speed:
        return np.array(plays, dtype=float), np.array(speeds, dtype=float), np.array(dirs, dtype=np.int64)
    return np.array(plays, dtype=float)


def play_bias_curves(plays_deg, speeds_deg_per_s, directions, width_deg, **kw) -> dict | None:
    """:func:`play_bias_curve` per stroke direction and for both together.

    One classifier per direction, each with its own boundary, so each has its
    own bias; the pooled curve (``"both"``) is the fallback of a direction
    without enough strokes. Returns ``{"both", "positive", "negative"}`` (a
    direction's entry None without enough strokes), or None when even the
    pooled curve is.
    """
    d = np.asarray(directions)
    both = play_bias_curve(plays_deg, speeds_deg_per_s, width_deg, **kw)
    if both is None:
        return None
    p, v = np.asarray(plays_deg, float), np.asarray(speeds_deg_per_s, float)
    return {"both": both, **{name: play_bias_curve(p[d == sd], v[d == sd], width_deg, **kw) for name, sd in (("positive", 1), ("negative", -1))}}


def play_bias_curve(plays_deg, speeds_deg_per_s, width_deg, *, tolerance=0.3, min_strokes=5, relative_gap=0.1):
    """The classifier's engagement-travel bias as a function of motor speed.

    Strokes whose travel is within ``tolerance``·width of the width (the
    compensator's own acceptance rule; the rest are misdetections) are sorted
    by speed and grouped where consecutive speeds differ by less than
    ``relative_gap`` (the crossing speed is set by the motion and the
    compensator's drive, so strokes come in clusters); each group of at least
    ``min_strokes`` gives (median speed, median travel − width). Returns None
    without such a group.

    Examples
    --------
    >>> c = play_bias_curve([7.6] * 5 + [6.5] * 5, [90.0] * 5 + [170.0] * 5, 7.5)
    >>> c["speed_deg_per_s"], [round(b, 3) for b in c["bias_deg"]], c["strokes"]
    ([90.0, 170.0], [0.1, -1.0], [5, 5])
    """
    p = np.asarray(plays_deg, float)
    v = np.asarray(speeds_deg_per_s, float)
    ok = np.isfinite(p) & np.isfinite(v) & (np.abs(p - width_deg) <= tolerance * width_deg)
    p, v = p[ok], v[ok]
    if len(p) < min_strokes:
        return None
    order = np.argsort(v, kind="stable")
    vs = v[order]
    cuts = np.flatnonzero(vs[1:] > vs[:-1] * (1.0 + relative_gap)) + 1
    groups = [g for g in np.split(order, cuts) if len(g) >= min_strokes]
    if not groups:
        return None
    return {
        "speed_deg_per_s": [float(np.median(v[g])) for g in groups],
        "bias_deg": [float(np.median(p[g]) - width_deg) for g in groups],
        "strokes": [int(len(g)) for g in groups],
    }


def bias_curves_by_direction(curves: dict | None) -> dict | None:
    """The compensator's ``play_bias_curve`` (``{direction: (speeds, biases)}``, 0 = both) from :func:`play_bias_curves`' dict.

    Examples
    --------
    >>> bias_curves_by_direction({"both": {"speed_deg_per_s": [90.0], "bias_deg": [0.1]}, "positive": None, "negative": None})
    {0: ([90.0], [0.1])}
    """
    if not curves:
        return None
    return {sd: (c["speed_deg_per_s"], c["bias_deg"]) for sd, key in ((0, "both"), (1, "positive"), (-1, "negative")) if (c := curves.get(key))}

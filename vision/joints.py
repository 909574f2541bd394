"""Every joint angle of an arm from one frame: each link's straight sides by the jaw's sub-pixel fit, relative angles.

A ``joints.json`` (format ``jawgauge-joints/1``) describes the arm in the image:

.. code-block:: json

    {"format": "jawgauge-joints/1",
     "base": {"roi_px": [x, y, w, h], "toward_px": [x, y]},
     "links": [{"joint": "joint1", "pivot_px": [x, y], "length_px": 150, "width_px": 26},
               {"joint": "joint2", "length_px": 125, "width_px": 26}, ...],
     "clearance_px": 43, "sign": 1}

``base``: the fixed link joint 1 turns against, measured in every frame inside
``roi_px`` (``toward_px``, default the first pivot, says which way it points),
or a fixed ``angle_deg``. ``links``: in chain order, one per joint; the first
needs its pivot (a hint: the housing's centre in the image), the others take
theirs from the link before (its pivot plus ``length_px`` along its measured
direction) unless they give one. ``clearance_px`` is how much of each end of a
link is left out (the joint housings and the neighbours' edges; default
``width + 17``: a housing of radius ``width/2 + 12``, and 5 px), ``sign`` −1 when the camera sees the arm from the side where
its positive joint angles are clockwise.

Per frame and link (:func:`measure_joints_image`):

1. the link's direction roughly: the image on a circle about its pivot
   (radius half the link's length), the arcs that differ from the background,
   the one nearest the link before's direction (the proximal link's own arc,
   pointing back, left out);
2. the box around the link's middle, clear of the joints at both ends;
3. the link's axis inside it by :func:`jawgauge.vision.measure.measure_image`
   with ``edge="axis"``: both straight sides at sub-pixel precision, their
   bisector, its 1-σ; the line's 180° ambiguity resolved by the rough
   direction;
4. the next pivot from this link's direction and length.

Joint k's angle is link k's direction less link k−1's (the base's for joint 1),
wrapped into (−180, 180]; its σ the two links' in quadrature. ``method="avm"``
measures step 3 with seed 001's AVM instead (the baseline).

Examples
--------
>>> from jawgauge.vision.arm_render import ArmView, render_arm
>>> view = ArmView(image_size=(480, 360), base_px=(60, 180), link_length_px=(70,) * 6, tool_length_px=10,
...                link_width_px=16, joint_radius_px=10, base_length_px=50)
>>> cfg = joints_config_for(view)
>>> m = measure_joints_image(render_arm([5, -10, 8, 12, -6, 4], view, rng=1), cfg)
>>> bool(m.ok.all()), bool(np.abs(m.joint_deg - [5, -10, 8, 12, -6, 4]).max() < 0.2)
(True, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import map_coordinates

from jawgauge.io import InputError, read_json, write_csv

from .baselines import avm_angle
from .measure import MeasureConfig, measure_image

__all__ = ["LinkSpec", "JointsConfig", "JointsMeasurement", "JointsResult", "read_joints_config", "joints_config_for",
           "measure_joints_image", "measure_joint_frames", "FORMAT"]

FORMAT = "jawgauge-joints/1"


@dataclass(frozen=True)
class LinkSpec:
    """One link: the joint it turns about, its pivot hint (px, or None: from the link before), length and width (px)."""

    joint: str
    length_px: float
    width_px: float
    pivot_px: tuple | None = None


@dataclass(frozen=True)
class JointsConfig:
    """What ``joints.json`` says (see the module's docstring)."""

    links: tuple
    base_roi_px: tuple | None = None
    base_toward_px: tuple | None = None
    base_angle_deg: float | None = None
    clearance_px: float | None = None
    sign: float = 1.0

    def __post_init__(self):
        if not self.links:
            raise ValueError("a joints configuration needs at least one link")
        if self.links[0].pivot_px is None:
            raise ValueError("the first link needs its pivot_px")
        if (self.base_roi_px is None) == (self.base_angle_deg is None):
            raise ValueError("give the base either a roi_px (measured) or an angle_deg (fixed)")

    @property
    def joints(self) -> tuple:
        return tuple(lk.joint for lk in self.links)

    def clearance(self, link: LinkSpec) -> float:
        return self.clearance_px if self.clearance_px is not None else link.width_px + 17.0  # housing (w/2 + 12) + w/2 + 5

    def to_dict(self) -> dict:
        base = {"roi_px": list(self.base_roi_px)} if self.base_roi_px is not None else {"angle_deg": self.base_angle_deg}
        if self.base_toward_px is not None:
            base["toward_px"] = list(self.base_toward_px)
        links = [{"joint": lk.joint, "length_px": lk.length_px, "width_px": lk.width_px,
                  **({"pivot_px": list(lk.pivot_px)} if lk.pivot_px is not None else {})} for lk in self.links]
        out = {"format": FORMAT, "base": base, "links": links, "sign": self.sign}
        if self.clearance_px is not None:
            out["clearance_px"] = self.clearance_px
        return out


def _pair(v, path, what):
    if not (isinstance(v, (list, tuple)) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v)):
        raise InputError(path, f"{what} is not two numbers [x, y]", f"write {what} as [x, y] in pixels")
    return tuple(float(x) for x in v)


def read_joints_config(path) -> JointsConfig:
    """Read and check a ``joints.json``; every problem is an :class:`InputError` naming the entry and the fix."""
    d = read_json(path)
    if d.get("format") != FORMAT:
        raise InputError(path, f"format is {d.get('format')!r}, not {FORMAT!r}", f'set "format": "{FORMAT}"')
    base = d.get("base")
    if not isinstance(base, dict) or ("roi_px" in base) == ("angle_deg" in base):
        raise InputError(path, "base must hold either roi_px (the fixed link, measured) or angle_deg (its fixed direction)", 'write e.g. "base": {"roi_px": [20, 360, 100, 50]}')
    roi = None
    if "roi_px" in base:
        r = base["roi_px"]
        if not (isinstance(r, list) and len(r) == 4 and all(isinstance(x, (int, float)) for x in r) and r[2] > 0 and r[3] > 0):
            raise InputError(path, "base.roi_px is not [x, y, w, h] with w, h > 0", "give the box around the base link in pixels")
        roi = tuple(int(x) for x in r)
    links_raw = d.get("links")
    if not isinstance(links_raw, list) or not links_raw:
        raise InputError(path, "links is missing or empty", "list the links in chain order, one per joint")
    links = []
    for k, lk in enumerate(links_raw):
        where = f"links[{k}]"
        if not isinstance(lk, dict) or "length_px" not in lk or "width_px" not in lk:
            raise InputError(path, f"{where} needs length_px and width_px", "give each link's pivot-to-pivot length and its width in pixels")
        length, width = lk["length_px"], lk["width_px"]
        if not (isinstance(length, (int, float)) and isinstance(width, (int, float)) and length > 0 and width > 0):
            raise InputError(path, f"{where}: length_px and width_px must be positive numbers", "measure them in one frame, in pixels")
        pivot = _pair(lk["pivot_px"], path, f"{where}.pivot_px") if "pivot_px" in lk else None
        if k == 0 and pivot is None:
            raise InputError(path, "links[0] has no pivot_px", "give the first link's pivot (its joint housing's centre) in pixels")
        links.append(LinkSpec(str(lk.get("joint", f"joint{k + 1}")), float(length), float(width), pivot))
    sign = d.get("sign", 1)
    if sign not in (1, -1):
        raise InputError(path, f"sign is {sign!r}", "write 1, or -1 when positive joint angles are clockwise as the camera sees them")
    toward = _pair(base["toward_px"], path, "base.toward_px") if "toward_px" in base else None
    return JointsConfig(tuple(links), roi, toward, float(base["angle_deg"]) if "angle_deg" in base else None,
                        float(d["clearance_px"]) if "clearance_px" in d else None, float(sign))


def joints_config_for(view) -> JointsConfig:
    """The ``joints.json`` of a rendered rig (:class:`jawgauge.vision.arm_render.ArmView`)."""
    b = np.asarray(view.base_px)
    u = np.array([math.cos(math.radians(view.base_angle_deg)), -math.sin(math.radians(view.base_angle_deg))])
    c = view.joint_radius_px + view.link_width_px / 2.0 + 5.0
    a, e = b - u * (view.base_length_px - 8.0), b - u * c
    lo, hi = np.minimum(a, e) - view.link_width_px, np.maximum(a, e) + view.link_width_px
    lo = np.maximum(lo, 0)
    roi = (int(lo[0]), int(lo[1]), int(hi[0] - lo[0]), int(hi[1] - lo[1]))
    lengths = list(view.link_length_px)
    lengths[-1] += view.tool_length_px
    links = tuple(LinkSpec(f"joint{k + 1}", float(lengths[k]), float(view.link_width_px), tuple(view.base_px) if k == 0 else None)
                  for k in range(6))
    return JointsConfig(links, base_roi_px=roi, base_toward_px=tuple(view.base_px), clearance_px=c)


# -------------------------------------------------------------------- one frame
def _wrap180(a):
    return (np.asarray(a, float) + 180.0) % 360.0 - 180.0


def _unit(deg):
    a = math.radians(deg)
    return np.array([math.cos(a), -math.sin(a)])


def _grey(image) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim == 3:
        img = img[..., :3].mean(axis=2)
    return img.astype(np.float64)


def _rough_direction(grey, pivot, radius, expect_deg, back_deg):
    """The link's direction from the arcs a circle about its pivot cuts through the arm, or None."""
    ang = np.arange(0.0, 360.0, 0.5)
    pts = pivot[None, :] + radius * np.stack([np.cos(np.radians(ang)), -np.sin(np.radians(ang))], axis=1)
    h, w = grey.shape
    inside = (pts[:, 0] >= 0) & (pts[:, 0] <= w - 1) & (pts[:, 1] >= 0) & (pts[:, 1] <= h - 1)
    if inside.mean() < 0.5:
        return None
    v = map_coordinates(grey, [pts[:, 1], pts[:, 0]], order=1, mode="nearest")
    bg = np.median(v[inside])
    dev = np.abs(v - bg)
    on = (dev > 0.5 * dev.max()) & inside
    if not on.any() or on.all():
        return None
    start = int(np.flatnonzero(~on)[0])  # walk the circle from an "off" sample, so no arc is split at 0°
    order = np.roll(np.arange(len(ang)), -start)
    arcs, cur = [], []
    for i in order:
        if on[i]:
            cur.append(i)
        elif cur:
            arcs.append(cur)
            cur = []
    if cur:
        arcs.append(cur)
    centres = []
    for arc in arcs:
        a = ang[arc]
        wts = dev[arc]
        centres.append(float(np.degrees(np.angle(np.sum(wts * np.exp(1j * np.radians(a)))))))
    cand = [c for c in centres if back_deg is None or abs(_wrap180(c - back_deg)) > 25.0]
    if not cand:
        return None
    return min(cand, key=lambda c: abs(_wrap180(c - expect_deg)))


def _box(a, b, width_px, shape):
    h, w = shape
    lo = np.floor(np.minimum(a, b) - width_px / 2.0 - 6.0).astype(int)
    hi = np.ceil(np.maximum(a, b) + width_px / 2.0 + 6.0).astype(int)
    lo = np.maximum(lo, 0)
    hi = np.minimum(hi, [w, h])
    if np.any(hi - lo < 8):
        return None
    return (int(lo[0]), int(lo[1]), int(hi[0] - lo[0]), int(hi[1] - lo[1]))


def _axis_in_box(image, roi, rough_deg, method, min_len):
    """The link's direction (deg), σ, line (2, 2 px), ok and reason, measured inside ``roi``."""
    if method == "avm":
        r = avm_angle(image, roi_px=roi)
        angle, sigma, line, ok, why = r.angle_deg, float("nan"), r.line_px, np.isfinite(r.angle_deg), r.reason
    else:
        m = measure_image(image, MeasureConfig(roi_px=roi, edge="axis", min_edge_length_px=min_len, track=False))
        angle, sigma, line, ok, why = m.angle_deg, m.sigma_deg, m.line_px, m.ok, m.reason
    if not ok:
        return float("nan"), float("nan"), np.full((2, 2), np.nan), False, why or "no straight edge"
    direction = float(angle + 180.0 * np.round((rough_deg - angle) / 180.0))
    if abs(_wrap180(direction - rough_deg)) > 4.0:
        return float("nan"), float("nan"), line, False, f"the fitted line ({direction:.1f} deg) is off the link's rough direction ({rough_deg:.1f} deg)"
    return direction, sigma, line, True, ""


@dataclass(frozen=True)
class JointsMeasurement:
    """One frame: per link (index 0 the base) direction, σ, line, ok, reason; per joint angle and σ (NaN unless ok)."""

    link_deg: np.ndarray
    link_sigma_deg: np.ndarray
    lines_px: np.ndarray
    link_ok: np.ndarray
    reasons: tuple
    joint_deg: np.ndarray
    joint_sigma_deg: np.ndarray
    ok: np.ndarray
    pivots_px: np.ndarray = field(default=None, repr=False)


def measure_joints_image(image, config: JointsConfig, *, method: str = "ours") -> JointsMeasurement:
    """Measure every link and joint angle of one frame (see the module's docstring).

    Parameters
    ----------
    image : 2-D grey or 3-D BGR frame
    config : JointsConfig
    method : "ours" (sub-pixel edges, the jaw's fit) or "avm" (seed 001's baseline)
    """
    if method not in ("ours", "avm"):
        raise ValueError(f"method must be 'ours' or 'avm', got {method!r}")
    grey = _grey(image)
    n = len(config.links)
    link_deg = np.full(n + 1, np.nan)
    sig = np.full(n + 1, np.nan)
    lines = np.full((n + 1, 2, 2), np.nan)
    ok = np.zeros(n + 1, bool)
    reasons = [""] * (n + 1)
    pivots = np.full((n + 1, 2), np.nan)
    first = np.asarray(config.links[0].pivot_px, float)
    if config.base_roi_px is not None:
        x, y, w, h = config.base_roi_px
        toward = np.asarray(config.base_toward_px if config.base_toward_px is not None else first, float)
        centre = np.array([x + w / 2.0, y + h / 2.0])
        rough = math.degrees(math.atan2(-(toward[1] - centre[1]), toward[0] - centre[0]))
        link_deg[0], sig[0], lines[0], ok[0], reasons[0] = _axis_in_box(image, config.base_roi_px, rough, method, min(40.0, 0.5 * max(w, h)))
    else:
        link_deg[0], sig[0], ok[0] = config.base_angle_deg, 0.0, True
    pivot, prev = first, link_deg[0] if ok[0] else float("nan")
    for k, lk in enumerate(config.links, start=1):
        if lk.pivot_px is not None:
            pivot = np.asarray(lk.pivot_px, float)
        pivots[k] = pivot
        expect = prev if np.isfinite(prev) else 0.0
        rough = _rough_direction(grey, pivot, 0.5 * lk.length_px, expect, None if not np.isfinite(prev) else prev + 180.0)
        if rough is None:
            reasons[k] = "the link is not found on a circle about its pivot"
            prev = float("nan")
            continue
        c = config.clearance(lk)
        u = _unit(rough)
        roi = _box(pivot + c * u, pivot + (lk.length_px - c) * u, lk.width_px, grey.shape)
        if roi is None:
            reasons[k] = "the link's middle lies outside the frame"
            prev = rough
            pivot = pivot + lk.length_px * u
            continue
        link_deg[k], sig[k], lines[k], ok[k], reasons[k] = _axis_in_box(image, roi, rough, method, min(40.0, 0.5 * (lk.length_px - 2 * c)))
        prev = link_deg[k] if ok[k] else rough
        pivot = pivot + lk.length_px * _unit(prev)
    joint = config.sign * _wrap180(np.diff(link_deg))
    jok = ok[1:] & ok[:-1]
    jsig = np.hypot(sig[1:], sig[:-1])
    return JointsMeasurement(link_deg, sig, lines, ok, tuple(reasons), np.where(jok, joint, np.nan), np.where(jok, jsig, np.nan), jok, pivots)


# -------------------------------------------------------------------- a sequence
@dataclass(frozen=True)
class JointsResult:
    """Joint angles of a sequence of frames: ``(F, n)`` arrays, NaN where a joint is not ok."""

    frame: np.ndarray
    time_s: np.ndarray
    joint_deg: np.ndarray
    joint_sigma_deg: np.ndarray
    ok: np.ndarray
    link_deg: np.ndarray
    joints: tuple
    reasons: tuple
    lines_px: np.ndarray | None = None

    def columns(self) -> dict:
        cols = {"frame": self.frame.astype(np.int64), "time_s": self.time_s}
        for j, name in enumerate(self.joints):
            cols[f"{name}_deg"] = self.joint_deg[:, j]
        for j, name in enumerate(self.joints):
            cols[f"{name}_sigma_deg"] = self.joint_sigma_deg[:, j]
        cols["ok"] = self.ok.all(axis=1).astype(np.int64)
        for k in range(self.link_deg.shape[1]):
            cols[f"link{k}_deg"] = self.link_deg[:, k]
        return cols

    def to_csv(self, path):
        """``frame, time_s, <joint>_deg…, <joint>_sigma_deg…, ok, link0_deg…`` (empty cells where not ok)."""
        return write_csv(path, self.columns(), formats={"time_s": "%.9f"})

    def summary(self) -> str:
        n = len(self.frame)
        k = int(np.count_nonzero(self.ok.all(axis=1)))
        med = float(np.nanmedian(self.joint_sigma_deg)) if np.isfinite(self.joint_sigma_deg).any() else float("nan")
        line = f"{n} frames, {k} with every joint ok, median joint sigma {med:.2g} deg"
        if k < n:
            bad = [r for rs in self.reasons for r in rs if r]
            if bad:
                line += f"; most common failure: {max(set(bad), key=bad.count)}"
        return line


def measure_joint_frames(frames, config: JointsConfig, *, method: str = "ours", on_frame=None, show_progress=None, total=None) -> JointsResult:
    """Measure every frame of an iterable of ``(frame_number, time_s, image)``; ``on_frame(image, n, t, m)`` after each."""
    from jawgauge.progress import progress

    rows, numbers, times = [], [], []
    for n, t, image in progress(frames, desc="measure joints", total=total, unit="frame", enabled=show_progress):
        m = measure_joints_image(image, config, method=method)
        if on_frame is not None:
            on_frame(image, int(n), float(t), m)
        rows.append(m)
        numbers.append(int(n))
        times.append(float(t))
    if not rows:
        raise InputError(None, "no frames to measure", "point to a folder, video or arm recording with frames")
    return JointsResult(
        frame=np.array(numbers), time_s=np.array(times),
        joint_deg=np.array([r.joint_deg for r in rows]), joint_sigma_deg=np.array([r.joint_sigma_deg for r in rows]),
        ok=np.array([r.ok for r in rows]), link_deg=np.array([r.link_deg for r in rows]), joints=config.joints,
        reasons=tuple(r.reasons for r in rows), lines_px=np.array([r.lines_px for r in rows]),
    )

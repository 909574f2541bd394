"""Synthetic camera for seed 001's arm rig: a top view of the arm's links at known joint angles.

The arm is a planar chain seen from above (seed Fig. 10): a fixed base link,
then six rigid links, each a rectangle with straight edges, turning about a
pivot at the end of the one before; a round joint housing (a disc) sits on
every pivot. Link k points at ``base_angle_deg + θ1 + … + θk`` (counter-clockwise
as seen by the camera, screen y up: the direction ``(cos φ, −sin φ)`` in
pixels).

Each frame is the union of the shapes' signed distance fields (computed only
in each shape's box, grown by the edge band), the edge profile ``Φ(−d/σ_eff)``
with ``σ_eff² = blur_px² + 1/12`` (optics blur and the pixel's box footprint,
as :mod:`jawgauge.vision.render` does for the jaw), the two levels, Gaussian
noise of variance ``read² + gain·S`` and rounding to 8 bit. Far from the
joints the straight edges of a noise-free frame lie exactly on the truth
lines (:func:`link_lines_px`).

Examples
--------
>>> view = ArmView(image_size=(320, 240), base_px=(40, 120), link_length_px=(40,) * 6, tool_length_px=10,
...                link_width_px=12, joint_radius_px=8, base_length_px=30)
>>> img = render_arm([10, -10, 5, 0, 0, 0], view, rng=0)
>>> img.shape, img.dtype
((240, 320), dtype('uint8'))
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

__all__ = ["ArmView", "link_headings_deg", "pivots_px", "link_lines_px", "render_arm", "frame_fits"]

N_LINKS = 6


@dataclass(frozen=True)
class ArmView:
    """The rig's geometry in the image and its camera.

    Parameters
    ----------
    image_size : (w, h) pixels
    base_px : joint 1's pivot in the image
    base_angle_deg : the base link's direction (from its far end to joint 1)
    base_length_px : how far the fixed base link reaches back from joint 1
    link_length_px : pivot-to-pivot lengths of links 1…6
    tool_length_px : how far link 6 reaches beyond its own length (the end fixture)
    link_width_px, joint_radius_px : rectangle width and joint disc radius
    background_dn, link_dn : levels (8 bit)
    blur_px : optics blur (Gaussian σ)
    read_noise_dn, gain_dn_per_e : noise: variance ``read² + gain·S``
    """

    image_size: tuple = (1600, 1200)
    base_px: tuple = (170.0, 600.0)
    base_angle_deg: float = 0.0
    base_length_px: float = 140.0
    link_length_px: tuple = (140.0, 135.0, 135.0, 135.0, 130.0, 125.0)
    tool_length_px: float = 50.0
    link_width_px: float = 22.0
    joint_radius_px: float = 14.0
    background_dn: float = 200.0
    link_dn: float = 50.0
    blur_px: float = 1.0
    read_noise_dn: float = 2.0
    gain_dn_per_e: float = 0.02

    def __post_init__(self):
        object.__setattr__(self, "image_size", tuple(int(v) for v in self.image_size))
        object.__setattr__(self, "base_px", tuple(float(v) for v in self.base_px))
        object.__setattr__(self, "link_length_px", tuple(float(v) for v in self.link_length_px))
        if len(self.link_length_px) != N_LINKS:
            raise ValueError(f"link_length_px has {N_LINKS} lengths")
        if min(self.link_length_px) <= 2 * self.joint_radius_px or self.link_width_px <= 0:
            raise ValueError("each link must be longer than two joint radii, and wider than 0")

    @property
    def effective_blur_px(self) -> float:
        return math.sqrt(self.blur_px**2 + 1.0 / 12.0)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["image_size"], d["base_px"], d["link_length_px"] = list(self.image_size), list(self.base_px), list(self.link_length_px)
        return d

    def scaled(self, image_size) -> "ArmView":
        """The same rig filmed at another image size: every length scaled by the smaller ratio.

        Examples
        --------
        >>> ArmView().scaled((800, 600)).link_width_px
        11.0
        """
        w, h = (int(v) for v in image_size)
        f = min(w / self.image_size[0], h / self.image_size[1])
        return dataclasses.replace(
            self, image_size=(w, h), base_px=(self.base_px[0] * f, self.base_px[1] * f), base_length_px=self.base_length_px * f,
            link_length_px=tuple(v * f for v in self.link_length_px), tool_length_px=self.tool_length_px * f,
            link_width_px=self.link_width_px * f, joint_radius_px=self.joint_radius_px * f, blur_px=self.blur_px)

    @classmethod
    def from_dict(cls, d: dict) -> "ArmView":
        return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()})


def _unit(deg):
    a = np.radians(deg)
    return np.stack([np.cos(a), -np.sin(a)], axis=-1)  # screen y down


def link_headings_deg(joint_deg, view: ArmView) -> np.ndarray:
    """Directions of the base (index 0) and links 1…6: ``(…, 7)`` degrees, CCW-positive."""
    q = np.asarray(joint_deg, float)
    return np.concatenate([np.full(q.shape[:-1] + (1,), view.base_angle_deg), view.base_angle_deg + np.cumsum(q, axis=-1)], axis=-1)


def pivots_px(joint_deg, view: ArmView) -> np.ndarray:
    """Joint 1…6's pivots and link 6's far end (with the tool): ``(7, 2)`` pixels for one pose."""
    head = link_headings_deg(joint_deg, view)[1:]
    lengths = np.array(view.link_length_px)
    lengths[-1] += view.tool_length_px
    steps = _unit(head) * lengths[:, None]
    return np.vstack([view.base_px, np.asarray(view.base_px) + np.cumsum(steps, axis=0)])


def link_lines_px(joint_deg, view: ArmView, *, clearance_px: float | None = None) -> np.ndarray:
    """The axis of the base and each link, clear of the joints: ``(7, 2, 2)`` end points (px)."""
    head = link_headings_deg(joint_deg, view)
    piv = pivots_px(joint_deg, view)
    c = view.joint_radius_px + view.link_width_px / 2.0 + 5.0 if clearance_px is None else clearance_px
    out = np.zeros((N_LINKS + 1, 2, 2))
    base = np.asarray(view.base_px)
    out[0] = [base - _unit(head[0]) * (view.base_length_px - c), base - _unit(head[0]) * c]
    for k in range(N_LINKS):
        u = _unit(head[k + 1])
        length = float(np.hypot(*(piv[k + 1] - piv[k])))
        out[k + 1] = [piv[k] + c * u, piv[k] + (length - c) * u]
    return out


def _shapes(joint_deg, view: ArmView):
    """Boxes ``(centre, unit, half_length, half_width)`` and discs ``(centre, radius)``."""
    head = link_headings_deg(joint_deg, view)
    piv = pivots_px(joint_deg, view)
    hw = view.link_width_px / 2.0
    base = np.asarray(view.base_px)
    ub = _unit(head[0])
    boxes = [(base - ub * view.base_length_px / 2.0, ub, view.base_length_px / 2.0, hw * 1.3)]
    for k in range(N_LINKS):
        u = _unit(head[k + 1])
        length = float(np.hypot(*(piv[k + 1] - piv[k])))
        boxes.append(((piv[k] + piv[k + 1]) / 2.0, u, length / 2.0, hw))
    discs = [(piv[k], view.joint_radius_px) for k in range(N_LINKS)]
    return boxes, discs


def _sdf_into(d, shape_box, fn, w, h):
    x0, y0, x1, y1 = (int(v) for v in shape_box)
    x0, y0, x1, y1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
    if x1 <= x0 or y1 <= y0:
        return
    yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float64)
    np.minimum(d[y0:y1, x0:x1], fn(xx, yy), out=d[y0:y1, x0:x1])


def render_arm(joint_deg, view: ArmView, rng=None, *, quantize: bool = True) -> np.ndarray:
    """Render the arm at ``joint_deg`` (θ1…θ6): an 8-bit grey frame (noise-free with ``rng=None``).

    Parameters
    ----------
    joint_deg : (6,) joint angles in degrees
    view : ArmView
    rng : seed or Generator for the sensor noise; None: the expected image
    quantize : round and clip to uint8 (else float DN)
    """
    w, h = view.image_size
    band = 7.0 * view.effective_blur_px + 2.0
    d = np.full((h, w), np.inf)
    boxes, discs = _shapes(np.asarray(joint_deg, float), view)
    for c, u, hl, hw in boxes:
        def box_sdf(xx, yy, c=c, u=u, hl=hl, hw=hw):
            px, py = xx - c[0], yy - c[1]
            a = np.abs(px * u[0] + py * u[1]) - hl
            b = np.abs(-px * u[1] + py * u[0]) - hw
            return np.hypot(np.maximum(a, 0), np.maximum(b, 0)) + np.minimum(np.maximum(a, b), 0)
        reach = hl * np.abs(u) + hw * np.abs(u[::-1]) + band
        _sdf_into(d, (c[0] - reach[0], c[1] - reach[1], c[0] + reach[0] + 2, c[1] + reach[1] + 2), box_sdf, w, h)
    for c, r in discs:
        def disc_sdf(xx, yy, c=c, r=r):
            return np.hypot(xx - c[0], yy - c[1]) - r
        _sdf_into(d, (c[0] - r - band, c[1] - r - band, c[0] + r + band + 2, c[1] + r + band + 2), disc_sdf, w, h)
    cover = np.zeros_like(d)  # far from every shape (d = +inf) nothing is covered: ndtr(-inf) = 0 exactly
    near = np.isfinite(d)
    cover[near] = ndtr(-d[near] / view.effective_blur_px)
    img = view.background_dn + (view.link_dn - view.background_dn) * cover
    if rng is not None:
        g = np.random.default_rng(rng)
        img = img + g.standard_normal(img.shape) * np.sqrt(view.read_noise_dn**2 + view.gain_dn_per_e * np.clip(img, 0, None))
    if not quantize:
        return img
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def frame_fits(joint_deg, view: ArmView, margin_px: float = 4.0) -> bool:
    """Whether the arm at ``joint_deg`` lies in the frame and no two links that do not share a joint come close.

    Used to keep random poses a camera can film: a real arm cannot pass
    through itself, and a link outside the frame cannot be measured.
    """
    piv = pivots_px(joint_deg, view)
    w, h = view.image_size
    r = view.joint_radius_px + margin_px
    if np.any(piv[:-1] < r) or np.any(piv[:, 0] > w - 1 - r) or np.any(piv[:, 1] > h - 1 - r) or np.any(piv[-1] < r):
        return False
    base_far = np.asarray(view.base_px) - _unit(view.base_angle_deg) * view.base_length_px
    segs = [(base_far, piv[0])] + [(piv[k], piv[k + 1]) for k in range(N_LINKS)]
    clear = view.link_width_px + 2 * view.joint_radius_px
    for i in range(len(segs)):
        for j in range(i + 2, len(segs)):
            if _segment_distance(*segs[i], *segs[j]) < clear:
                return False
    return True


def _segment_distance(a, b, c, d) -> float:
    """Shortest distance between segments ab and cd (2-D)."""
    def point_seg(p, s0, s1):
        v = s1 - s0
        t = np.clip(np.dot(p - s0, v) / max(np.dot(v, v), 1e-12), 0.0, 1.0)
        return float(np.hypot(*(p - s0 - t * v)))

    def cross(o, p, q):
        return (p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0])

    if cross(a, b, c) * cross(a, b, d) < 0 and cross(c, d, a) * cross(c, d, b) < 0:
        return 0.0
    return min(point_seg(a, c, d), point_seg(b, c, d), point_seg(c, a, b), point_seg(d, a, b))

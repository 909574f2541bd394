"""Seed 001's arm drawn by the second synthetic camera (:mod:`jawgauge.validation.polyrender`).

Written apart from :mod:`jawgauge.vision.arm_render`: the rig is given by the
plain numbers an arm rig's ``meta.json`` states (``ArmView.to_dict()``), the
forward kinematics are worked out here, and every shape is a polygon filled
by ``cv2.fillPoly`` with supersampled coverage, blurred by a sampled PSF
(a defocus disc and/or a Gaussian) with the pixel's box footprint, under
optional vignetting and a light gradient, with shot and read noise.
``vision/arm_render.py`` instead evaluates an analytic erf of signed
distances: a mistake in either shows as a difference between the two.

The scene: the fixed base link and links 1-5 are static rectangles, the
joint housings static discs (all one grey level); link 6 with its tool is
polyrender's bar (a square-ended body of the link's width, its clevis the
sixth joint housing), at the heading of link 6.

Angle convention (docs/README.md): degrees, CCW-positive with screen y up;
link k points at ``base_angle_deg + θ1 + … + θk``, the direction
``(cos φ, −sin φ)`` in pixels.

Examples
--------
>>> rig = dict(image_size=[320, 240], base_px=[40, 120], base_angle_deg=0.0, base_length_px=30.0,
...            link_length_px=[40.0] * 6, tool_length_px=10.0, link_width_px=12.0, joint_radius_px=8.0,
...            background_dn=200.0, link_dn=50.0, blur_px=1.0, read_noise_dn=2.0, gain_dn_per_e=0.02)
>>> img = render_arm_pose([10, -10, 5, 0, 0, 0], rig, rng=np.random.default_rng(0))
>>> img.shape, img.dtype
((240, 320), dtype('uint8'))
>>> abs(int(img[120, 5]) - 200) < 12, abs(int(img[120, 60]) - 50) < 12  # background, and link 1 (noise of 2-3 DN)
(True, True)
"""

from __future__ import annotations

import math

import numpy as np

from .polyrender import PSF, JawBar, PolyScene, disc, rectangle, render_frame

__all__ = ["pivots", "arm_scene", "render_arm_pose"]


def pivots(joint_deg, rig: dict) -> tuple[np.ndarray, np.ndarray]:
    """``(points, headings)``: joint 1…6's pivots and link 6's far end (tool included), ``(7, 2)`` px; the links' headings, ``(6,)`` deg."""
    heading = float(rig["base_angle_deg"]) + np.cumsum(np.asarray(joint_deg, float))
    lengths = np.array(rig["link_length_px"], float)
    lengths[-1] += float(rig["tool_length_px"])
    pts = [np.asarray(rig["base_px"], float)]
    for h, length in zip(heading, lengths):
        a = math.radians(h)
        pts.append(pts[-1] + length * np.array([math.cos(a), -math.sin(a)]))
    return np.array(pts), heading


def arm_scene(joint_deg, rig: dict, *, psf: PSF | None = None, vignetting: float = 0.0, light_gradient: float = 0.0,
              light_angle_deg: float = 30.0) -> tuple[PolyScene, float]:
    """The arm at ``joint_deg`` as a :class:`PolyScene`, and the angle to render its bar (link 6) at.

    ``psf`` defaults to a Gaussian of the rig's ``blur_px`` (as the rig's own
    camera); give e.g. ``PSF.from_rms(1.2)`` for a defocus disc.
    """
    pts, heading = pivots(joint_deg, rig)
    width = float(rig["link_width_px"])
    level = float(rig["link_dn"])
    radius = float(rig["joint_radius_px"])
    base_dir = math.radians(float(rig["base_angle_deg"]))
    base_len = float(rig["base_length_px"])
    base_centre = pts[0] - 0.5 * base_len * np.array([math.cos(base_dir), -math.sin(base_dir)])
    shapes = [rectangle("base", base_centre, (base_len, 1.3 * width), level, float(rig["base_angle_deg"]))]
    for k in range(5):
        length = float(np.hypot(*(pts[k + 1] - pts[k])))
        shapes.append(rectangle(f"link{k + 1}", (pts[k] + pts[k + 1]) / 2.0, (length, width), level, float(heading[k])))
    shapes += [disc(f"joint{k + 1}", pts[k], radius, level) for k in range(5)]
    bar = JawBar(length_px=float(np.hypot(*(pts[6] - pts[5]))), root_width_px=width, tip_width_px=width, clevis_radius_px=radius, tip="square")
    scene = PolyScene(
        size_px=tuple(int(v) for v in rig["image_size"]), pivot_px=tuple(pts[5]), bar=bar,
        background_dn=float(rig["background_dn"]), bar_dn=level, shapes=tuple(shapes),
        psf=psf if psf is not None else PSF(disc_radius_px=0.0, gauss_sigma_px=float(rig["blur_px"])),
        vignetting=vignetting, light_gradient=light_gradient, light_angle_deg=light_angle_deg,
        read_noise_dn=float(rig["read_noise_dn"]), gain_dn_per_e=float(rig["gain_dn_per_e"]),
    )
    return scene, float(heading[5])


def render_arm_pose(joint_deg, rig: dict, *, rng: np.random.Generator, **scene_options) -> np.ndarray:
    """One 8-bit frame of the arm at ``joint_deg`` (see :func:`arm_scene` for the options)."""
    scene, theta = arm_scene(joint_deg, rig, **scene_options)
    return render_frame(scene, theta, rng=rng)

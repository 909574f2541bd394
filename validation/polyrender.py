"""A second synthetic camera, written apart from :mod:`jawgauge.vision.render`.

Scene: a dark jaw-like bar (optionally tapered) with a round clevis at its
pivot and a round or square far end, swept about the pivot over a bright
background that may be textured, unevenly lit and cluttered with static
shapes. Coordinates are OpenCV's: ``(x, y)`` = (column, row), the centre of
the top-left pixel at ``(0, 0)``; a pixel's value is the light that falls on
its whole square.

Method (every step differs from render.py's signed-distance camera):

1. Each shape is a convex polygon in pixels (the clevis a 256-gon), drawn by
   ``cv2.fillPoly`` on a ``supersample``x grid (16x by default) with 8
   fractional bits per vertex (``shift``). ``fillPoly`` rounds each vertex to
   a whole row and paints the outline with Bresenham lines (half a sample of
   bias, more where a polygon is clipped), so the samples within a few
   samples of an edge are decided again by an exact centre-inside test:
   every sample is then inside exactly when its centre is.
2. Only 16x16-pixel tiles that a boundary crosses are supersampled (a row's
   adjacent tiles in one piece); the rest take one sample per cell of a
   ``psf_oversample``x grid (4x), where the scene is uniform. Coverage is
   area-averaged (``cv2.resize(..., INTER_AREA)``) from the samples to that
   grid.
3. On the 4x grid the scene is composed: background (flat, or a procedural
   texture of low-frequency waves) under static shapes in painter's order,
   the bar over them by its coverage, all lit by a linear light gradient.
   Motion blur averages the bar's coverage over sub-exposures (the bar is
   redrawn at each); the truth is the mid-exposure angle.
4. The point-spread function, a defocus disc (pillbox, optionally elliptical)
   convolved with a Gaussian, is sampled on the 4x grid and applied by
   ``cv2.filter2D``; area-averaging to pixels adds the pixel's box footprint.
5. Radial vignetting, Poisson shot noise and Gaussian read noise, rounding
   and clipping to 8 bit.

Only the region around the bar is rendered per frame; the static scene is
rendered once per sweep and the bar's region pasted into it.

How exact: the straight edges of a noise-free render lie on the truth
table's lines to about 2e-4 deg and 1e-4 px at 16x supersampling (3e-5 deg
at 32x; tests/test_validation.py checks both against column sums and the
supersampled samples). Edges within a few hundredths of a degree of a pixel
axis are drawn as a regular staircase of 1/16 px steps and may be off by
more; the benchmark's sweeps avoid whole-degree angles.

Angle convention (docs/README.md): degrees, counter-clockwise positive with screen
y up; a line's orientation in (-90, 90]. The jaw angle ``theta`` may be any
number (sweeps past +-90 deg are fine); the axis points along
``(cos theta, -sin theta)`` in pixels. The jaw's *lower* edge is the one on
its clockwise side (lower on screen while the axis points right); its
orientation is ``theta + taper_deg``, the upper edge's ``theta - taper_deg``.

Examples
--------
>>> scene = PolyScene(size_px=(320, 240), bar=JawBar(length_px=150, root_width_px=36,
...                   tip_width_px=26, clevis_radius_px=24))
>>> img = render_frame(scene, 10.0, rng=np.random.default_rng(0))
>>> img.shape, img.dtype
((240, 320), dtype('uint8'))
>>> t = truth_table(scene, [10.0])
>>> round(float(t.lower_deg[0]), 4), round(float(t.upper_deg[0]), 4)
(11.9092, 8.0908)
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from jawgauge.io import write_csv

__all__ = [
    "JawBar",
    "PSF",
    "Shape",
    "PolyScene",
    "TruthTable",
    "rectangle",
    "table_edge",
    "pole",
    "disc",
    "wrap_line_deg",
    "render_expected",
    "render_frame",
    "add_noise",
    "sweep",
    "truth_table",
    "bar_alpha",
    "bar_mask",
    "check_in_frame",
    "n_subexposures",
]

#: fractional bits of the vertices handed to cv2.fillPoly
_SHIFT = 8
_ONE = 1 << _SHIFT
#: side of the tiles that are supersampled where a boundary crosses them (pixels)
_TILE_PX = 16
_CIRCLE_VERTICES = 256


def wrap_line_deg(angle_deg):
    """Wrap a line orientation into (-90, 90] degrees (written here, not imported).

    Examples
    --------
    >>> [float(a) for a in wrap_line_deg([-90.0, 90.0, 135.0, 180.5])]
    [90.0, 90.0, -45.0, 0.5]
    """
    a = np.mod(np.asarray(angle_deg, dtype=float) + 90.0, 180.0) - 90.0
    return np.where(a <= -90.0, a + 180.0, a)


# ======================================================================= geometry
@dataclass(frozen=True)
class JawBar:
    """The bar: a tapered body from the pivot to its far end, and a round clevis.

    In the jaw frame (origin at the pivot, x along the axis towards the tip,
    y counter-clockwise) the body lies between the straight edges
    ``y = +-(root_width_px / 2 - s x)``, ``s = (root - tip) / (2 length)``,
    from ``x = 0`` to its far end: a straight cut at ``x = length_px``
    (``tip="square"``), or an arc tangent to both edges whose farthest point
    is at ``x = length_px`` (``tip="round"``). The clevis is a disc of
    ``clevis_radius_px`` about the pivot.

    Examples
    --------
    >>> b = JawBar(length_px=300, root_width_px=70, tip_width_px=50)
    >>> round(b.taper_deg, 4)
    1.9092
    >>> [round(v, 2) for v in b.straight_range_px()]
    [34.02, 275.01]
    """

    length_px: float = 300.0
    root_width_px: float = 70.0
    tip_width_px: float = 50.0
    clevis_radius_px: float = 48.0
    tip: str = "round"

    def __post_init__(self):
        for name in ("length_px", "root_width_px", "tip_width_px", "clevis_radius_px"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}")
        if self.tip not in ("round", "square"):
            raise ValueError(f"tip must be 'round' or 'square', got {self.tip!r}")
        if self.length_px <= max(self.clevis_radius_px, self.root_width_px / 2, self.tip_width_px / 2):
            raise ValueError("length_px must exceed the clevis radius and the half widths")

    @property
    def taper_slope(self) -> float:
        return (self.root_width_px - self.tip_width_px) / (2.0 * self.length_px)

    @property
    def taper_deg(self) -> float:
        """Angle of each straight edge against the axis (the lower edge turned CCW by it)."""
        return math.degrees(math.atan(self.taper_slope))

    def half_width_px(self, x_px):
        return self.root_width_px / 2.0 - self.taper_slope * np.asarray(x_px, float)

    def _tip_circle(self):
        s = self.taper_slope
        q = math.hypot(1.0, s)
        r = (self.tip_width_px / 2.0) / (q - s)
        return self.length_px - r, r

    def straight_range_px(self) -> tuple[float, float]:
        """Axial range ``(x0, x1)`` of the straight edges seen outside the clevis and before the tip."""
        s, h0, big_r = self.taper_slope, self.root_width_px / 2.0, self.clevis_radius_px
        a, b, c = 1.0 + s * s, -2.0 * h0 * s, h0 * h0 - big_r * big_r
        disc = b * b - 4.0 * a * c
        x0 = max(0.0, (-b + math.sqrt(disc)) / (2.0 * a)) if disc > 0 else 0.0
        if self.tip == "square":
            x1 = self.length_px
        else:
            xc, r = self._tip_circle()
            x1 = xc + r * s / math.hypot(1.0, s)
        return float(x0), float(x1)

    @property
    def reach_px(self) -> float:
        """Largest distance of the bar from the pivot."""
        far = self.length_px if self.tip == "round" else math.hypot(self.length_px, self.tip_width_px / 2.0)
        return float(max(far, self.clevis_radius_px))

    def body_jaw(self, tweaks=None) -> np.ndarray:
        """Body outline in the jaw frame, counter-clockwise (y up), ``(N, 2)``.

        ``tweaks`` maps ``"lower"``/``"upper"`` to ``(dtheta_deg, doffset_px)``:
        that straight edge turned about the middle of its visible part and
        moved along its outward normal (for the Cramér–Rao derivatives).
        """
        s, h0 = self.taper_slope, self.root_width_px / 2.0
        x0, x1 = self.straight_range_px()
        h1 = h0 - s * x1
        low = np.array([[0.0, -h0], [x1, -h1]])
        up = np.array([[x1, h1], [0.0, h0]])
        if self.tip == "square":
            arc = np.zeros((0, 2))
        else:
            xc, r = self._tip_circle()
            phi = math.atan2(1.0, s)  # direction of the upper tangent point from the centre
            n = max(16, int(np.ceil(2.0 * phi / (2.0 * math.pi) * _CIRCLE_VERTICES)))
            ang = np.linspace(-phi, phi, n + 1)[1:-1]
            arc = np.stack([xc + r * np.cos(ang), r * np.sin(ang)], axis=1)
        for name, pts, sign in (("lower", low, -1.0), ("upper", up, 1.0)):
            if tweaks and name in tweaks:
                dth, dd = tweaks[name]
                xm = 0.5 * (x0 + x1)
                centre = np.array([xm, sign * (h0 - s * xm)])
                a = math.radians(dth)
                rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
                outward = np.array([s, sign]) / math.hypot(1.0, s)
                pts[:] = centre + (pts - centre) @ rot.T + dd * outward
        return np.concatenate([low, arc, up], axis=0)

    def clevis_jaw(self) -> np.ndarray:
        ang = np.linspace(0.0, 2.0 * math.pi, _CIRCLE_VERTICES, endpoint=False)
        return self.clevis_radius_px * np.stack([np.cos(ang), np.sin(ang)], axis=1)

    def scaled(self, factor: float) -> "JawBar":
        return replace(self, length_px=self.length_px * factor, root_width_px=self.root_width_px * factor,
                       tip_width_px=self.tip_width_px * factor, clevis_radius_px=self.clevis_radius_px * factor)


def _jaw_to_image(pts, pivot, theta_deg):
    """Jaw frame (y up) → image pixels (y down)."""
    a = math.radians(theta_deg)
    u = np.array([math.cos(a), -math.sin(a)])
    v = np.array([-math.sin(a), -math.cos(a)])
    return np.asarray(pivot, float) + pts[:, :1] * u + pts[:, 1:2] * v


@dataclass(frozen=True)
class PSF:
    """Point-spread function: a defocus disc convolved with a Gaussian.

    ``aspect`` stretches both by ``sqrt(aspect)`` along ``angle_deg`` (CCW,
    screen up) and shrinks them by it across (same area); 1 is round. A zero
    radius and sigma is no blur (only the pixel's own box).

    Examples
    --------
    >>> p = PSF.from_rms(1.2)
    >>> round(p.rms_px, 3), round(p.disc_radius_px, 3), round(p.gauss_sigma_px, 3)
    (1.2, 2.008, 0.657)
    >>> k = p.kernel(4)
    >>> k.shape, round(float(k.sum()), 9)
    ((39, 39), 1.0)
    """

    disc_radius_px: float = 2.0
    gauss_sigma_px: float = 0.66
    aspect: float = 1.0
    angle_deg: float = 0.0

    def __post_init__(self):
        if not (self.disc_radius_px >= 0 and self.gauss_sigma_px >= 0 and self.aspect > 0):
            raise ValueError("disc_radius_px and gauss_sigma_px must be >= 0, aspect > 0")

    @classmethod
    def from_rms(cls, blur_px: float, disc_share: float = 0.7, aspect: float = 1.0, angle_deg: float = 0.0) -> "PSF":
        """A PSF of per-axis RMS width ``blur_px``, ``disc_share`` of its variance from the disc."""
        if not (0.0 <= disc_share <= 1.0):
            raise ValueError("disc_share must be in [0, 1]")
        # a disc of radius r has per-axis variance r^2 / 4
        return cls(2.0 * blur_px * math.sqrt(disc_share), blur_px * math.sqrt(1.0 - disc_share), aspect, angle_deg)

    @property
    def rms_px(self) -> float:
        """Per-axis RMS width, sqrt of the mean of the variances along and across."""
        var_disc = self.disc_radius_px**2 / 4.0 * 0.5 * (self.aspect + 1.0 / self.aspect)
        var_g = self.gauss_sigma_px**2 * 0.5 * (self.aspect + 1.0 / self.aspect)
        return math.sqrt(var_disc + var_g)

    def radius_px(self, scale: float = 1.0) -> float:
        """Radius outside which the PSF is zero (disc) or below 1e-4 of its peak (Gaussian)."""
        st = math.sqrt(max(self.aspect, 1.0 / self.aspect))
        return scale * st * (self.disc_radius_px + 4.0 * self.gauss_sigma_px)

    def kernel(self, oversample: int = 4, scale: float = 1.0) -> np.ndarray:
        """The PSF on a grid of ``oversample`` cells per pixel, each cell's average, summing to 1."""
        k = int(oversample)
        rad = self.radius_px(scale)
        half = int(math.ceil(rad * k))
        if half == 0:
            return np.ones((1, 1))
        fine = 7  # sub-samples per cell side (odd, so the fine grid has a centre sample): a disc's rim is averaged, not aliased
        n = (2 * half + 1) * fine
        c = (np.arange(n) + 0.5) / (fine * k) - (2 * half + 1) / (2.0 * k)  # pixels from the centre
        x, y = np.meshgrid(c, -c)  # y up
        a = math.radians(self.angle_deg)
        xu = x * math.cos(a) + y * math.sin(a)
        yu = -x * math.sin(a) + y * math.cos(a)
        st = math.sqrt(self.aspect)
        xu, yu = xu / st, yu * st
        r_disc = self.disc_radius_px * scale
        sg = self.gauss_sigma_px * scale
        if r_disc > 0:
            disc = (xu * xu + yu * yu <= r_disc * r_disc).astype(float)
            if disc.sum() == 0:
                disc[n // 2, n // 2] = 1.0
        else:
            disc = None
        g = np.exp(-0.5 * (xu * xu + yu * yu) / (sg * sg)) if sg > 0 else None
        if disc is not None and g is not None:
            ker = cv2.filter2D(disc.astype(np.float32), cv2.CV_32F, (g / g.sum()).astype(np.float32),
                               borderType=cv2.BORDER_CONSTANT).astype(float)
        else:
            ker = disc if disc is not None else g
        ker = ker.reshape(2 * half + 1, fine, 2 * half + 1, fine).sum(axis=(1, 3))
        return ker / ker.sum()

    def scaled(self, factor: float) -> "PSF":
        return replace(self, disc_radius_px=self.disc_radius_px * factor, gauss_sigma_px=self.gauss_sigma_px * factor)


@dataclass(frozen=True)
class Shape:
    """A static convex polygon (pixels, any winding) of one grey level, drawn behind the bar."""

    name: str
    polygon_px: tuple
    level_dn: float

    def __post_init__(self):
        p = np.asarray(self.polygon_px, float)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3 or not np.all(np.isfinite(p)):
            raise ValueError(f"shape {self.name!r}: polygon_px must be three or more finite (x, y) points")
        object.__setattr__(self, "polygon_px", tuple(map(tuple, p.tolist())))

    @property
    def points(self) -> np.ndarray:
        return np.asarray(self.polygon_px, float)


def rectangle(name: str, centre_px, size_px, level_dn: float, angle_deg: float = 0.0) -> Shape:
    """A rectangle ``size_px = (w, h)`` about ``centre_px``, turned by ``angle_deg`` (CCW).

    Examples
    --------
    >>> rectangle("servo", (60, 200), (100, 300), 15.0).points.min(axis=0).tolist()
    [10.0, 50.0]
    """
    w, h = size_px
    corners = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
    a = math.radians(-angle_deg)  # image y is down
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    return Shape(name, tuple(map(tuple, (np.asarray(centre_px, float) + corners @ rot.T).tolist())), level_dn)


def table_edge(size_px, y_px: float, level_dn: float, angle_deg: float = 2.0) -> Shape:
    """The half-plane below a line through ``(w/2, y_px)`` at ``angle_deg``: a table edge across the frame."""
    w, h = size_px
    big = 2.0 * (w + h)
    a = math.radians(angle_deg)
    u = np.array([math.cos(a), -math.sin(a)])
    down = np.array([math.sin(a), math.cos(a)])
    c = np.array([w / 2.0, y_px])
    pts = [c - big * u, c + big * u, c + big * u + big * down, c - big * u + big * down]
    return Shape("table", tuple(map(tuple, np.array(pts).tolist())), level_dn)


def disc(name: str, centre_px, radius_px: float, level_dn: float) -> Shape:
    """A round object (a 256-gon): it changes the contrast along an edge without adding a straight edge."""
    ang = np.linspace(0.0, 2.0 * math.pi, _CIRCLE_VERTICES, endpoint=False)
    pts = np.asarray(centre_px, float) + radius_px * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    return Shape(name, tuple(map(tuple, pts.tolist())), level_dn)


def pole(size_px, x_px: float, width_px: float, level_dn: float, angle_deg: float = 88.0) -> Shape:
    """A thin straight bar through ``(x_px, h/2)`` across the whole frame, at ``angle_deg``."""
    w, h = size_px
    return rectangle("pole", (x_px, h / 2.0), (3.0 * (w + h), width_px), level_dn, angle_deg)


@dataclass(frozen=True)
class PolyScene:
    """Everything the renderer needs besides the angle.

    Parameters
    ----------
    size_px : (w, h)
    pivot_px : (x, y), optional
        Default ``(0.3 w, 0.5 h)``.
    bar : JawBar
    background_dn, bar_dn : float
        Levels (DN, before light and vignetting).
    texture : float
        RMS of the background texture (low-frequency waves, wavelengths
        60–400 px) as a share of ``background_dn``; 0 for a flat background.
    texture_seed : int
    light_gradient : float
        The light rises linearly by this share from the frame's centre to its
        edge along ``light_angle_deg`` (and falls by it on the other side).
    light_angle_deg : float
    vignetting : float
        Share of the light lost in the corners: ``1 - v (r / r_corner)^2``.
    psf : PSF
    read_noise_dn : float
        Gaussian read noise (DN).
    gain_dn_per_e : float
        DN per electron: shot-noise variance ``gain * S`` at level ``S``; 0 for none.
    shapes : tuple of Shape
        Static shapes, drawn in order behind the bar.
    supersample, psf_oversample : int
        Samples per pixel side for the coverage; grid (per pixel side) of the
        PSF convolution. ``psf_oversample`` must divide ``supersample``.
    """

    size_px: tuple = (640, 480)
    pivot_px: tuple | None = None
    bar: JawBar = JawBar()
    background_dn: float = 210.0
    bar_dn: float = 50.0
    texture: float = 0.0
    texture_seed: int = 0
    light_gradient: float = 0.0
    light_angle_deg: float = 30.0
    vignetting: float = 0.0
    psf: PSF = PSF()
    read_noise_dn: float = 2.0
    gain_dn_per_e: float = 0.005
    shapes: tuple = ()
    supersample: int = 16
    psf_oversample: int = 4

    def __post_init__(self):
        w, h = (int(v) for v in self.size_px)
        if w < 16 or h < 16:
            raise ValueError(f"size_px must be at least 16 x 16, got {self.size_px}")
        object.__setattr__(self, "size_px", (w, h))
        if self.pivot_px is None:
            object.__setattr__(self, "pivot_px", (0.3 * w, 0.5 * h))
        else:
            object.__setattr__(self, "pivot_px", tuple(float(v) for v in self.pivot_px))
        if self.supersample < 1 or self.psf_oversample < 1 or self.supersample % self.psf_oversample:
            raise ValueError("psf_oversample must divide supersample (both >= 1)")
        if self.read_noise_dn < 0 or self.gain_dn_per_e < 0:
            raise ValueError("read_noise_dn and gain_dn_per_e must be >= 0")
        if not (0.0 <= self.vignetting < 1.0) or not (0.0 <= abs(self.light_gradient) < 1.0):
            raise ValueError("vignetting and |light_gradient| must be in [0, 1)")
        object.__setattr__(self, "shapes", tuple(self.shapes))

    @property
    def contrast_dn(self) -> float:
        return float(self.background_dn - self.bar_dn)

    def bar_polygons(self, theta_deg: float, tweaks=None) -> list:
        """The bar's two convex polygons (body, clevis) in image pixels at ``theta_deg``."""
        return [_jaw_to_image(self.bar.body_jaw(tweaks), self.pivot_px, theta_deg),
                _jaw_to_image(self.bar.clevis_jaw(), self.pivot_px, theta_deg)]

    def edge_segment_px(self, theta_deg: float, edge: str) -> np.ndarray:
        """End points ``(2, 2)`` (pixels) of the visible straight part of ``edge`` ("lower"/"upper")."""
        if edge not in ("lower", "upper"):
            raise ValueError(f"edge must be 'lower' or 'upper', got {edge!r}")
        x0, x1 = self.bar.straight_range_px()
        sign = -1.0 if edge == "lower" else 1.0
        pts = np.array([[x0, sign * float(self.bar.half_width_px(x0))], [x1, sign * float(self.bar.half_width_px(x1))]])
        return _jaw_to_image(pts, self.pivot_px, theta_deg)


def check_in_frame(scene: PolyScene, angles_deg, motion_deg: float = 0.0, margin_px: float | None = None) -> None:
    """Raise ValueError if the bar leaves the frame (with a PSF-wide margin) at any angle."""
    w, h = scene.size_px
    m = scene.psf.radius_px() + 2.0 if margin_px is None else margin_px
    for th in np.atleast_1d(np.asarray(angles_deg, float)):
        for a in (th - motion_deg / 2, th + motion_deg / 2):
            for p in scene.bar_polygons(float(a)):
                lo, hi = p.min(axis=0), p.max(axis=0)
                if lo[0] < m or lo[1] < m or hi[0] > w - 1 - m or hi[1] > h - 1 - m:
                    raise ValueError(f"the bar leaves the {w}x{h} frame at {a:.2f} deg; move the pivot or shorten the bar")


# ======================================================================= rasterisation
def _to_samples(poly_px, origin_px, ss):
    """Pixels → sample coordinates of an ``ss``x grid whose sample centres are whole numbers."""
    return ss * (np.asarray(poly_px, float) - np.asarray(origin_px, float) + 0.5) - 0.5


@dataclass(frozen=True)
class _Poly:
    """A convex polygon in sample coordinates, ready for tiles: bounding box and
    what the exact inside test needs."""

    pts: np.ndarray  # (n, 2) float, counter-clockwise in (x, y-down) coordinates
    lo: np.ndarray
    hi: np.ndarray
    centre: np.ndarray
    angles: np.ndarray  # vertex angles about the centre, increasing from angles[0]


def _prep_poly(poly_px, origin_px, ss) -> _Poly:
    p = _to_samples(poly_px, origin_px, ss)
    d = np.roll(p, -1, axis=0) - p
    p = p[np.hypot(d[:, 0], d[:, 1]) > 1e-9]
    area2 = np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
    if area2 < 0:
        p = p[::-1]
    c = p.mean(axis=0)
    ang = np.arctan2(p[:, 1] - c[1], p[:, 0] - c[0])
    i0 = int(np.argmin(ang))
    p = np.roll(p, -i0, axis=0)
    ang = np.unwrap(np.roll(ang, -i0))
    return _Poly(p, p.min(axis=0), p.max(axis=0), c, ang)


def _inside(poly: _Poly, xy) -> np.ndarray:
    """Exact test: are the points ``xy`` (sample coordinates) inside the convex polygon?

    The sector of each point about the polygon's centre gives the one edge
    it must be inside of (binary search over the vertex angles).
    """
    a = np.arctan2(xy[:, 1] - poly.centre[1], xy[:, 0] - poly.centre[0])
    a = poly.angles[0] + np.mod(a - poly.angles[0], 2 * np.pi)
    n = len(poly.pts)
    i = np.clip(np.searchsorted(poly.angles, a, side="right") - 1, 0, n - 1)
    p0 = poly.pts[i]
    p1 = poly.pts[(i + 1) % n]
    cross = (p1[:, 0] - p0[:, 0]) * (xy[:, 1] - p0[:, 1]) - (p1[:, 1] - p0[:, 1]) * (xy[:, 0] - p0[:, 0])
    return cross >= 0.0


#: half-width (samples, along the minor axis) of the band along each edge decided by the exact test
_BAND_SAMPLES = 3


def _band_index(edges, shape) -> np.ndarray:
    """Flat indices of the samples within ``_BAND_SAMPLES`` (along its minor axis) of each
    edge ``(m, 2, 2)`` (local sample coordinates), and as far beyond its ends."""
    h, w = shape
    a, b = edges[:, 0], edges[:, 1]
    d = b - a
    steep = np.abs(d[:, 1]) > np.abs(d[:, 0])
    amaj, amin = np.where(steep, a[:, 1], a[:, 0]), np.where(steep, a[:, 0], a[:, 1])
    bmaj = np.where(steep, b[:, 1], b[:, 0])
    dmaj, dmin = np.where(steep, d[:, 1], d[:, 0]), np.where(steep, d[:, 0], d[:, 1])
    lim = np.where(steep, h, w) - 1
    start = np.clip(np.floor(np.minimum(amaj, bmaj)) - _BAND_SAMPLES, 0, lim).astype(int)
    stop = np.clip(np.ceil(np.maximum(amaj, bmaj)) + _BAND_SAMPLES, 0, lim).astype(int)
    n = np.maximum(stop - start + 1, 0)
    seg = np.repeat(np.arange(len(edges)), n)
    pos = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n) + start[seg]
    slope = dmin[seg] / np.where(dmaj[seg] == 0, 1.0, dmaj[seg])
    along = np.clip(pos, np.minimum(amaj, bmaj)[seg], np.maximum(amaj, bmaj)[seg])
    centre = np.rint(amin[seg] + (along - amaj[seg]) * slope).astype(int)
    k = 2 * _BAND_SAMPLES + 1
    minor = (centre[:, None] + np.arange(-_BAND_SAMPLES, _BAND_SAMPLES + 1)).ravel()
    pos = np.repeat(pos, k)
    st = np.repeat(steep[seg], k)
    x = np.where(st, minor, pos)
    y = np.where(st, pos, minor)
    ok = (x >= 0) & (x < w) & (y >= 0) & (y < h)
    return y[ok] * w + x[ok]


def _clip_convex(pts, lo, hi) -> np.ndarray:
    """Clip a convex polygon ``(n, 2)`` to the box ``lo``–``hi`` (Sutherland–Hodgman, vectorised per side).

    Points made by the clip sit exactly on the box (so its own edges can be told apart).
    """
    p = pts
    if np.all(p.min(axis=0) >= lo) and np.all(p.max(axis=0) <= hi):
        return p
    for axis, bound, below in ((0, lo[0], False), (0, hi[0], True), (1, lo[1], False), (1, hi[1], True)):
        n = len(p)
        if n == 0:
            break
        v = p[:, axis] - bound
        inside = v <= 0 if below else v >= 0
        if inside.all():
            continue
        nxt = np.r_[1:n, 0]
        q, vq = p[nxt], v[nxt]
        cross = inside != inside[nxt]
        hit = p + (v / np.where(cross, v - vq, 1.0))[:, None] * (q - p)
        hit[:, axis] = bound
        # each edge p -> q contributes p (if inside) and then its crossing (if any)
        out = np.empty((n, 2, 2))
        out[:, 0] = p
        out[:, 1] = hit
        keep = np.stack([inside, cross], axis=1).ravel()
        p = out.reshape(-1, 2)[keep]
    return p


def _label_samples(layers, ox: int, oy: int, shape, out=None, value=None) -> np.ndarray:
    """Labels (painter's order, 0 background) of the samples of a region of the sample grid.

    Each polygon is first clipped to the region (with a margin of 4 samples)
    and filled by ``fillPoly``; the samples within a few samples of an edge
    are then decided again by the exact centre-inside test, because
    ``fillPoly`` rounds each vertex to a whole row and paints the outline by
    Bresenham lines (up to a sample of bias; and a far-away edge, clipped by
    OpenCV's integer clipping, can paint a whole border column). With
    ``value`` (one layer) the samples are ``value`` or 0 in a float array.
    """
    h, w = shape
    if out is None:
        out = np.zeros(shape, np.float32 if value is not None else np.uint8)
    else:
        out.fill(0)
    lo = np.array([ox - 4.0, oy - 4.0])
    hi = np.array([ox + w + 3.0, oy + h + 3.0])
    origin = np.array([ox, oy], float)
    hits = []
    for i, layer in enumerate(layers, 1):
        for p in layer:
            if p.hi[0] < lo[0] or p.hi[1] < lo[1] or p.lo[0] > hi[0] or p.lo[1] > hi[1]:
                continue  # the polygon misses this region
            c = _clip_convex(p.pts, lo, hi)
            if len(c) < 3:
                continue
            cv2.fillPoly(out, [np.round((c - origin) * _ONE).astype(np.int32)], value if value is not None else i, shift=_SHIFT)
            hits.append((i, p, c))
    if not hits:
        return out
    edges = []
    for _, p, c in hits:
        # the real edges inside the margin (the clip's own edges lie outside the region)
        q = c[np.r_[1:len(c), 0]]
        on_clip = ((c[:, 0] == q[:, 0]) & ((c[:, 0] == lo[0]) | (c[:, 0] == hi[0]))) | \
                  ((c[:, 1] == q[:, 1]) & ((c[:, 1] == lo[1]) | (c[:, 1] == hi[1])))
        edges.append(np.stack([c[~on_clip], q[~on_clip]], axis=1) - origin)
    edges = np.concatenate(edges)
    if len(edges) == 0:
        return out
    flat = _band_index(edges, shape)
    ys, xs = np.divmod(flat, w)
    xy = np.stack([xs + float(ox), ys + float(oy)], axis=1)
    lab = np.zeros(len(xy), np.uint8)
    for i, p, _ in hits:
        lab[_inside(p, xy)] = i
    out[ys, xs] = (lab > 0) * value if value is not None else lab
    return out


_NEAR = np.ones((5, 5), np.uint8)


def _coverage(layers, crop, ss: int, k: int, values) -> np.ndarray:
    """Painter's-order coverage of ``layers`` on the ``k``x grid of ``crop``, weighted by ``values``.

    Parameters
    ----------
    layers : list of list of (N, 2) arrays
        Each layer a union of convex polygons (pixels), later layers on top.
    crop : (x0, y0, w, h), whole pixels
    values : list
        ``len(layers) + 1`` values (index 0 the background): scalars or
        arrays of the grid's shape ``(h k, w k)``.

    Returns
    -------
    (h k, w k) float32: each cell's area-weighted value.

    Notes
    -----
    One sample per pixel finds where the scene is uniform: a pixel whose 5x5
    neighbourhood has one label is uniform (a straight boundary through a
    pixel separates the centres of its 3x3 neighbours, and fillPoly's own
    rounding moves a boundary by less than a pixel). Tiles holding any other
    pixel are drawn at ``ss`` samples per pixel (:func:`_label_samples`) and
    area-averaged to the grid.
    """
    x0, y0, w, h = crop
    shape = (h * k, w * k)
    vals = [np.asarray(v, np.float32) for v in values]
    lab1 = np.zeros((h, w), np.uint8)
    for i, layer in enumerate(layers, 1):
        for poly in layer:
            cv2.fillPoly(lab1, [np.round(_to_samples(poly, (x0, y0), 1) * _ONE).astype(np.int32)], i, shift=_SHIFT)
    if all(v.ndim == 0 for v in vals):
        out = np.asarray(vals, np.float32)[lab1]
        out = cv2.resize(out, (shape[1], shape[0]), interpolation=cv2.INTER_NEAREST) if k > 1 else out
    else:
        lab = cv2.resize(lab1, (shape[1], shape[0]), interpolation=cv2.INTER_NEAREST) if k > 1 else lab1
        out = np.array(np.broadcast_to(vals[0], shape), np.float32)
        for i in range(1, len(vals)):
            m = lab == i
            if m.any():
                out[m] = np.broadcast_to(vals[i], shape)[m]
    if not layers:
        return out
    mixed = cv2.dilate(lab1, _NEAR) != cv2.erode(lab1, _NEAR)
    tp = _TILE_PX
    nty, ntx = -(-h // tp), -(-w // tp)
    pad = np.zeros((nty * tp, ntx * tp), bool)
    pad[:h, :w] = mixed
    marked = pad.reshape(nty, tp, ntx, tp).any(axis=(1, 3))
    if not marked.any():
        return out
    # runs of marked tiles along each row of tiles: one region each (fewer, larger calls)
    runs = []
    for ty in np.flatnonzero(marked.any(axis=1)):
        cols = np.flatnonzero(marked[ty])
        cut = np.flatnonzero(np.diff(cols) > 1)
        for a0, a1 in zip(np.r_[0, cut + 1], np.r_[cut, len(cols) - 1]):
            runs.append((int(ty), int(cols[a0]), int(cols[a1])))
    polys = [[_prep_poly(p, (x0, y0), ss) for p in layer] for layer in layers]
    side = tp * ss
    t = tp * k
    one_layer = len(layers) == 1
    v0 = np.broadcast_to(vals[0], shape)
    vs = [np.broadcast_to(v, shape) for v in vals]
    for ty, tx0, tx1 in runs:
        n_t = tx1 - tx0 + 1
        reg = _label_samples(polys, tx0 * side, ty * side, (side, n_t * side), value=1.0 if one_layer else None)
        r0, c0 = ty * t, tx0 * t
        r1, c1 = min(r0 + t, shape[0]), min(c0 + n_t * t, shape[1])
        nr, nc = r1 - r0, c1 - c0
        # each sample has one label: value = v0 + sum over the other labels of coverage * (v_i - v0)
        acc = np.array(v0[r0:r1, c0:c1], np.float32)
        if one_layer:
            cov = cv2.resize(reg, (n_t * t, t), interpolation=cv2.INTER_AREA)[:nr, :nc]
            acc += cov * (vs[1][r0:r1, c0:c1] - v0[r0:r1, c0:c1])
        else:
            near = lab1[max(0, ty * tp - 2):ty * tp + tp + 2, max(0, tx0 * tp - 2):(tx1 + 1) * tp + 2]
            for i in np.flatnonzero(np.bincount(near.ravel(), minlength=len(vals))[1:]) + 1:
                cov = cv2.resize((reg == i).astype(np.float32), (n_t * t, t), interpolation=cv2.INTER_AREA)[:nr, :nc]
                acc += cov * (vs[i][r0:r1, c0:c1] - v0[r0:r1, c0:c1])
        out[r0:r1, c0:c1] = acc
    return out


def bar_mask(scene: PolyScene, theta_deg: float, crop_px, supersample: int | None = None) -> np.ndarray:
    """The bar's samples on the full supersampled grid of ``crop_px`` (uint8 0/1).

    Drawn as the renderer's supersampled tiles are (:func:`_label_samples`),
    in one piece: for checking the rasterisation. Sample ``(i, j)`` has its
    centre at pixel ``(x0 + (j + 0.5)/ss - 0.5, y0 + (i + 0.5)/ss - 0.5)``.
    """
    ss = int(supersample or scene.supersample)
    x0, y0, w, h = (int(v) for v in crop_px)
    layers = [[_prep_poly(p, (x0, y0), ss) for p in scene.bar_polygons(theta_deg)]]
    return (_label_samples(layers, 0, 0, (h * ss, w * ss)) > 0).astype(np.uint8)


# ======================================================================= scene fields
def grid_centres(crop, k):
    """Pixel coordinates of the k-grid cell centres of ``crop``: (xs, ys) 1-D."""
    x0, y0, w, h = crop
    xs = x0 - 0.5 + (np.arange(w * k) + 0.5) / k
    ys = y0 - 0.5 + (np.arange(h * k) + 0.5) / k
    return xs, ys


def _texture(scene: PolyScene, xs, ys) -> np.ndarray:
    """Background level times (1 + texture), a sum of plane waves, evaluated separably."""
    if scene.texture <= 0:
        return np.full((len(ys), len(xs)), scene.background_dn, np.float32)
    rng = np.random.default_rng(scene.texture_seed)
    n = 12
    lam = np.exp(rng.uniform(np.log(60.0), np.log(400.0), n))
    phi = rng.uniform(0, 2 * np.pi, n)
    ori = rng.uniform(0, np.pi, n)
    amp = rng.uniform(0.5, 1.0, n)
    amp *= scene.texture * math.sqrt(2.0) / math.sqrt(np.sum(amp**2))  # RMS of the sum = texture
    kx, ky = 2 * np.pi / lam * np.cos(ori), 2 * np.pi / lam * np.sin(ori)
    # cos(kx x + ky y + phi) = cos(kx x + phi) cos(ky y) - sin(kx x + phi) sin(ky y)
    ax = np.concatenate([np.cos(np.outer(xs, kx) + phi), np.sin(np.outer(xs, kx) + phi)], axis=1) * np.r_[amp, amp]
    ay = np.concatenate([np.cos(np.outer(ys, ky)), -np.sin(np.outer(ys, ky))], axis=1)
    return (scene.background_dn * (1.0 + ay @ ax.T)).astype(np.float32)


def light_at(scene: PolyScene, xs, ys):
    """Light falling on the scene (a share, 1 = nominal) at the grid cells; a scalar when even."""
    w, h = scene.size_px
    if scene.light_gradient == 0:
        return np.float32(1.0)
    a = math.radians(scene.light_angle_deg)
    half = 0.5 * math.hypot(w, h)
    gx = scene.light_gradient * math.cos(a) / half * (xs - (w - 1) / 2.0)
    gy = -scene.light_gradient * math.sin(a) / half * (ys - (h - 1) / 2.0)  # screen y up
    return (1.0 + gy[:, None] + gx[None, :]).astype(np.float32)


def vignette_map(scene: PolyScene) -> np.ndarray:
    w, h = scene.size_px
    if scene.vignetting == 0:
        return np.ones((h, w))
    x = np.arange(w) - (w - 1) / 2.0
    y = np.arange(h) - (h - 1) / 2.0
    r2 = (x[None, :] ** 2 + y[:, None] ** 2) / (((w - 1) / 2.0) ** 2 + ((h - 1) / 2.0) ** 2)
    return 1.0 - scene.vignetting * r2


def static_grid(scene: PolyScene, crop, bg_offset_dn: float = 0.0) -> np.ndarray:
    """The static scene (background, shapes) on the k-grid of ``crop``, unlit."""
    k = scene.psf_oversample
    xs, ys = grid_centres(crop, k)
    bg = _texture(scene, xs, ys) + np.float32(bg_offset_dn)
    layers = [[s.points] for s in scene.shapes]
    return _coverage(layers, crop, scene.supersample, k, [bg] + [s.level_dn for s in scene.shapes])


def alpha_grid(scene: PolyScene, crop, angles_deg, tweaks=None) -> np.ndarray:
    """The bar's coverage on the k-grid of ``crop``, averaged over the sub-exposure angles."""
    k = scene.psf_oversample
    acc = None
    for a in angles_deg:
        cov = _coverage([scene.bar_polygons(float(a), tweaks)], crop, scene.supersample, k, [0.0, 1.0])
        acc = cov if acc is None else acc + cov
    return acc / len(angles_deg)


def blur_down(img_k, kernel, k) -> np.ndarray:
    """PSF on the k-grid, then each pixel the mean of its k x k cells."""
    if kernel.size > 1:
        # the kernel is point-symmetric, so filter2D's correlation is a convolution
        img_k = cv2.filter2D(img_k, cv2.CV_32F, kernel.astype(np.float32), borderType=cv2.BORDER_REFLECT)
    h, w = img_k.shape[0] // k, img_k.shape[1] // k
    return cv2.resize(img_k, (w, h), interpolation=cv2.INTER_AREA) if k > 1 else img_k


def n_subexposures(scene: PolyScene, motion_deg: float) -> int:
    """Sub-exposures for a turn of ``motion_deg``: the tip moves at most half the blur's RMS width between them.

    Sampling a uniform motion in steps of ``d`` leaves a ripple of relative
    size about ``exp(-2 pi^2 sigma^2 / d^2)`` after a blur of RMS ``sigma``:
    below 1e-8 at ``d = sigma / 2``.
    """
    if motion_deg == 0:
        return 1
    travel = scene.bar.reach_px * math.radians(abs(motion_deg))
    return max(2, int(math.ceil(travel / (0.5 * max(scene.psf.rms_px, 0.5)))))


def sub_angles(scene, theta_deg, motion_deg):
    n = n_subexposures(scene, motion_deg)
    return theta_deg + motion_deg * ((np.arange(n) + 0.5) / n - 0.5)


def bar_box(scene, angles_deg, grow_px):
    """Whole-pixel box ``(x0, y0, w, h)`` around the bar at all angles, grown and clipped to the frame."""
    w, h = scene.size_px
    a = np.asarray(angles_deg, float)
    pick = np.unique(np.r_[a[:: max(1, len(a) // 8)], a[-1]])  # the swept region's extremes and between
    pts = np.concatenate([p for t in pick for p in scene.bar_polygons(float(t))])
    lo = np.floor(pts.min(axis=0) - grow_px).astype(int)
    hi = np.ceil(pts.max(axis=0) + grow_px).astype(int)
    x0, y0 = max(0, lo[0]), max(0, lo[1])
    x1, y1 = min(w, hi[0] + 1), min(h, hi[1] + 1)
    return (int(x0), int(y0), int(x1 - x0), int(y1 - y0))


def grow_box(box, by, size):
    w, h = size
    x0, y0 = max(0, box[0] - by), max(0, box[1] - by)
    x1, y1 = min(w, box[0] + box[2] + by), min(h, box[1] + box[3] + by)
    return (x0, y0, x1 - x0, y1 - y0)


@dataclass(frozen=True)
class _Model:
    """What the renderer needs again and again for one scene (made once per sweep)."""

    kernel: np.ndarray
    static_k: np.ndarray | None = field(repr=False)  # full frame, k-grid, unlit; None: flat
    static_1: np.ndarray = field(repr=False)  # full frame: static scene, lit, blurred, per pixel
    vignette: np.ndarray = field(repr=False)
    margin_px: int = 0


def _flat(scene: PolyScene) -> bool:
    return not scene.shapes and scene.texture <= 0


def _prepare(scene: PolyScene) -> _Model:
    k = scene.psf_oversample
    kernel = scene.psf.kernel(k)
    w, h = scene.size_px
    full = (0, 0, w, h)
    margin = int(math.ceil(scene.psf.radius_px(1.1))) + 2
    if _flat(scene) and scene.light_gradient == 0:
        return _Model(kernel, None, np.full((h, w), float(scene.background_dn)), vignette_map(scene), margin)
    static = None if _flat(scene) else static_grid(scene, full)
    xs, ys = grid_centres(full, k)
    lit = (static if static is not None else np.float32(scene.background_dn)) * light_at(scene, xs, ys)
    return _Model(kernel, static, blur_down(lit, kernel, k).astype(np.float64), vignette_map(scene), margin)


def _crop_image(scene, crop, angles, *, kernel, static):
    """Lit, blurred, per-pixel image of ``crop`` (valid a PSF radius inside its border), no vignetting."""
    k = scene.psf_oversample
    alpha = alpha_grid(scene, crop, angles)
    img = static + (np.float32(scene.bar_dn) - static) * alpha
    if scene.light_gradient != 0:
        img *= light_at(scene, *grid_centres(crop, k))
    return blur_down(img, kernel, k)


def _expected(scene: PolyScene, theta_deg: float, motion_deg: float, model: _Model) -> np.ndarray:
    angles = sub_angles(scene, theta_deg, motion_deg)
    inner = bar_box(scene, angles, model.margin_px)  # every pixel the bar can reach
    outer = grow_box(inner, model.margin_px, scene.size_px)  # plus room for the PSF
    k = scene.psf_oversample
    if model.static_k is None:
        static = np.float32(scene.background_dn)
    else:
        x0, y0, w, h = outer
        static = model.static_k[y0 * k:(y0 + h) * k, x0 * k:(x0 + w) * k]
    img = model.static_1.copy()
    part = _crop_image(scene, outer, angles, kernel=model.kernel, static=static)
    ox, oy = inner[0] - outer[0], inner[1] - outer[1]
    img[inner[1]:inner[1] + inner[3], inner[0]:inner[0] + inner[2]] = part[oy:oy + inner[3], ox:ox + inner[2]]
    return img * model.vignette


def render_expected(scene: PolyScene, theta_deg: float, *, motion_deg: float = 0.0) -> np.ndarray:
    """Noise-free expected image (DN, float64, not rounded) at jaw angle ``theta_deg``.

    With ``motion_deg`` the jaw turns uniformly through that angle during the
    exposure, centred on ``theta_deg`` (the mid-exposure angle).

    Examples
    --------
    >>> scene = PolyScene(size_px=(160, 120), bar=JawBar(80, 20, 14, 12), psf=PSF(0, 0))
    >>> img = render_expected(scene, 0.0)
    >>> float(img[60, 100]), float(img[10, 10])
    (50.0, 210.0)
    """
    return _expected(scene, float(theta_deg), float(motion_deg), _prepare(scene))


def add_noise(expected_dn, scene: PolyScene, rng: np.random.Generator) -> np.ndarray:
    """Poisson shot noise (``gain_dn_per_e``), Gaussian read noise, rounding and clipping to 8 bit."""
    s = np.clip(np.asarray(expected_dn, float), 0.0, None)
    if scene.gain_dn_per_e > 0:
        s = rng.poisson(s / scene.gain_dn_per_e) * scene.gain_dn_per_e
    if scene.read_noise_dn > 0:
        s = s + rng.normal(0.0, scene.read_noise_dn, s.shape)
    return np.clip(np.rint(s), 0, 255).astype(np.uint8)


def render_frame(scene: PolyScene, theta_deg: float, *, motion_deg: float = 0.0, rng: np.random.Generator) -> np.ndarray:
    """One 8-bit frame: :func:`render_expected` plus :func:`add_noise`."""
    return add_noise(render_expected(scene, theta_deg, motion_deg=motion_deg), scene, rng)


def sweep(scene: PolyScene, angles_deg: Sequence[float], *, fps: float = 30.0, motion_deg: float = 0.0, seed: int = 0) -> Iterator[tuple[int, float, np.ndarray]]:
    """Yield ``(frame_number, time_s, image)`` for each jaw angle, as
    :func:`jawgauge.vision.measure.measure_frames` expects.

    ``time_s = frame / fps`` (the exposure midpoint). The noise comes from
    ``numpy.random.default_rng(seed)``: the same seed gives the same frames.

    Examples
    --------
    >>> scene = PolyScene(size_px=(160, 120), bar=JawBar(80, 20, 14, 12))
    >>> frames = list(sweep(scene, [0.0, 5.0], fps=10.0, seed=1))
    >>> [(n, t, img.shape) for n, t, img in frames]
    [(0, 0.0, (120, 160)), (1, 0.1, (120, 160))]
    """
    angles = np.asarray(angles_deg, float)
    check_in_frame(scene, angles, motion_deg)
    rng = np.random.default_rng(seed)
    model = _prepare(scene)
    for n, a in enumerate(angles):
        yield n, n / fps, add_noise(_expected(scene, float(a), motion_deg, model), scene, rng)


# ======================================================================= truth
@dataclass(frozen=True)
class TruthTable:
    """Per-frame truth of a sweep.

    ``jaw_deg`` is the (unwrapped) mid-exposure jaw angle; ``lower_deg``,
    ``upper_deg``, ``axis_deg`` the image orientations (CCW-positive, screen
    y up, in (-90, 90]) of the lower straight edge, the upper straight edge and
    the axis (their bisector); ``pivot_px`` ``(n, 2)``; ``lower_px`` /
    ``upper_px`` ``(n, 2, 2)`` the visible straight parts' end points;
    ``lower_on_screen`` whether the jaw's lower edge is the lower one on screen.
    """

    frame: np.ndarray
    time_s: np.ndarray
    jaw_deg: np.ndarray
    lower_deg: np.ndarray
    upper_deg: np.ndarray
    axis_deg: np.ndarray
    pivot_px: np.ndarray
    lower_px: np.ndarray
    upper_px: np.ndarray
    lower_on_screen: np.ndarray
    taper_deg: float
    motion_deg: float = 0.0
    bar_width_px: float = float("nan")

    def __len__(self) -> int:
        return len(self.frame)

    def edge_deg(self, edge: str) -> np.ndarray:
        return {"lower": self.lower_deg, "upper": self.upper_deg, "axis": self.axis_deg}[edge]

    def columns(self) -> dict:
        return {
            "frame": self.frame, "time_s": self.time_s, "jaw_deg": self.jaw_deg,
            "lower_deg": self.lower_deg, "upper_deg": self.upper_deg, "axis_deg": self.axis_deg,
            "pivot_x_px": self.pivot_px[:, 0], "pivot_y_px": self.pivot_px[:, 1],
            "taper_deg": np.full(len(self), self.taper_deg), "motion_deg": np.full(len(self), self.motion_deg),
        }

    def to_csv(self, path) -> Path:
        """Write the truth table as CSV."""
        return write_csv(path, self.columns(), formats={k: "%.9f" for k in ("time_s", "jaw_deg", "lower_deg", "upper_deg", "axis_deg")})


def truth_table(scene: PolyScene, angles_deg: Sequence[float], *, fps: float = 30.0, motion_deg: float = 0.0) -> TruthTable:
    """The truth of :func:`sweep` over the same angles (see :class:`TruthTable`)."""
    a = np.asarray(angles_deg, float)
    n = len(a)
    tap = scene.bar.taper_deg
    low = np.array([scene.edge_segment_px(float(t), "lower") for t in a]).reshape(n, 2, 2)
    up = np.array([scene.edge_segment_px(float(t), "upper") for t in a]).reshape(n, 2, 2)
    return TruthTable(
        frame=np.arange(n), time_s=np.arange(n) / fps, jaw_deg=a,
        lower_deg=wrap_line_deg(a + tap), upper_deg=wrap_line_deg(a - tap), axis_deg=wrap_line_deg(a),
        pivot_px=np.tile(np.asarray(scene.pivot_px, float), (n, 1)), lower_px=low, upper_px=up,
        lower_on_screen=low[:, :, 1].mean(axis=1) >= up[:, :, 1].mean(axis=1),
        taper_deg=tap, motion_deg=float(motion_deg),
        bar_width_px=0.5 * (scene.bar.root_width_px + scene.bar.tip_width_px),
    )


def bar_alpha(scene: PolyScene, theta_deg: float, *, motion_deg: float = 0.0, tweaks=None, psf_scale: float = 1.0, crop_px=None) -> tuple[np.ndarray, tuple]:
    """The bar's PSF-blurred, area-averaged coverage in pixels (0–1), and its crop.

    Returns ``(alpha, crop)``: ``alpha`` of shape ``(h, w)`` for ``crop =
    (x0, y0, w, h)`` (default: the bar's region, grown by the PSF; the whole
    frame is ``(0, 0, w, h)``); zero light, no lighting, no vignetting.
    """
    angles = sub_angles(scene, float(theta_deg), float(motion_deg))
    k = scene.psf_oversample
    margin = int(math.ceil(scene.psf.radius_px(max(1.1, psf_scale)))) + 2
    if crop_px is None:
        crop_px = grow_box(bar_box(scene, angles, margin), margin, scene.size_px)
    crop_px = tuple(int(v) for v in crop_px)
    alpha = alpha_grid(scene, crop_px, angles, tweaks)
    return blur_down(alpha, scene.psf.kernel(k, psf_scale), k).astype(np.float64), crop_px

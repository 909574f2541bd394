"""Synthetic camera: renders the jaw tip at a known angle, with the imperfections of a real one.

The jaw silhouette lives in the joint plane (units: millimetres, pivot at the
plane origin); the camera model (:mod:`.camera`, OpenCV conventions) maps it to
pixels, with an optional tilt of the plane and lens distortion. Each frame is

1. a signed distance field (SDF) of the silhouette, converted to pixels,
   evaluated only in 16×16 tiles that an edge passes through (tiles wholly
   inside or outside the silhouette are filled with a constant);
2. an edge profile ``Φ(-d/σ_eff)`` (``Φ`` the normal CDF) with
   ``σ_eff² = blur_px² + 1/12``: a Gaussian optics blur convolved with the
   pixel's box footprint, approximated by a Gaussian of the same variance.
   The profile is symmetric about ``d = 0``, so the 50 % crossing of a
   noise-free rendering lies exactly on the geometric edge;
3. motion blur: the coverage is averaged over the exposure. The exposure is
   cut into pieces over which each pixel's distance to the edge changes
   linearly (to ``motion_tolerance_px``), and the average of the profile over
   each piece is integrated in closed form, so a fast sweep costs a few
   pieces, not dozens of sub-frames;
4. background (optional clutter shapes) and jaw levels, vignetting, then
   Poisson–Gaussian noise (variance ``gain·S + read²`` about the expected
   level ``S``; Gaussian by Box–Muller, or true Poisson electron counts with
   ``exact_poisson``) and rounding/clipping to 8, 12 or 16 bit.

Pixel coordinates are OpenCV's: ``(u, v)`` = (column, row), the centre of the
top-left pixel at ``(0, 0)``; a pixel's value is its centre's profile value.

Angle convention (contract): the jaw angle θ is counter-clockwise positive as
seen by the camera, measured in the joint plane from plane x (image right for a
fronto-parallel plane) towards plane y (image **up**). With an ideal camera
and a fronto-parallel plane the jaw axis at θ points along
``(du, dv) = (cos θ, -sin θ)`` in pixels (rows go down), and the straight
lower edge has the image orientation ``θ + geometry.edge_angle_offset_deg("lower")``
(CCW-positive). Tilt and distortion change the image orientation
(:func:`expected_image_angle_deg` gives it); calibration removes that.

Examples
--------
>>> cfg = RenderConfig()
>>> img = render_frame(10.0, cfg)
>>> img.shape, img.dtype
((480, 640), dtype('uint8'))
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np
from scipy.special import erfc

from jawgauge.clock import ClockModel

from .camera import CameraModel, image_to_plane, plane_pose, project_plane_points
from .linefit import edge_angle_bound_deg, wrap_line_deg
from .special import half_erfc_and_gauss

__all__ = [
    "JawGeometry",
    "RenderConfig",
    "FrameRenderer",
    "render_frame",
    "render_frames",
    "CameraClock",
    "camera_timestamps",
    "edge_segment_px",
    "expected_image_angle_deg",
]

_TILE = 16
#: half-width of the evaluated edge band in units of σ_eff: Φ(-7) ≈ 1.3e-12, below float32 resolution
_BAND_SIGMAS = 7.0
_MAX_SEGMENTS = 512
#: how many times a tile may cut the exposure pieces (rounded up to one of these)
_PIECE_LEVELS = np.unique(np.r_[np.arange(1, 9), np.round(np.geomspace(8, _MAX_SEGMENTS, 19))]).astype(int)
#: tiles evaluated at once (bounds the memory of long motion sweeps)
_CHUNK = 64
#: share of (tile, piece) pairs touching an edge above which a chunk is evaluated densely
_DENSE_SHARE = 0.5


# ======================================================================= geometry
@dataclass(frozen=True)
class JawGeometry:
    """The jaw tip silhouette in the joint plane, in millimetres.

    Jaw frame: origin at the pivot (the clevis centre), x along the jaw axis
    towards the tip, y counter-clockwise from x. The silhouette is the union of

    * the clevis: a disc of radius ``clevis_radius_mm`` about the pivot;
    * the tapered jaw: between the straight **upper** edge from
      ``(0, +root_width_mm/2)`` to ``(length_mm, +tip_width_mm/2)`` and the
      straight **lower** edge from ``(0, -root_width_mm/2)`` to
      ``(length_mm, -tip_width_mm/2)``, closed at ``x = 0`` (hidden by the
      clevis when it is wide enough) and at the tip end by either a straight
      cut at ``x = length_mm`` (``tip="square"``) or a circular arc tangent to
      both edges at ``x = length_mm`` (``tip="round"``).

    The jaw axis is at the jaw angle θ. The straight edges are tilted against
    it by the taper: ``edge_angle_offset_deg(edge)``, so that the orientation
    of that edge in the plane (CCW-positive) is exactly
    ``measured_edge_angle = θ + edge_angle_offset_deg(edge)``, with
    ``offset_lower = +atan((root - tip) / (2·length))`` and
    ``offset_upper = -offset_lower`` (a jaw narrowing towards its tip has its
    lower edge rising towards the tip).

    Examples
    --------
    >>> g = JawGeometry(length_mm=10.0, root_width_mm=3.0, tip_width_mm=1.0)
    >>> round(g.edge_angle_offset_deg("lower"), 6), round(g.edge_angle_offset_deg("upper"), 6)
    (5.710593, -5.710593)
    """

    clevis_radius_mm: float = 1.8
    length_mm: float = 10.0
    root_width_mm: float = 3.0
    tip_width_mm: float = 1.2
    tip: str = "round"

    def __post_init__(self):
        for name in ("clevis_radius_mm", "length_mm", "root_width_mm", "tip_width_mm"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}")
        if self.tip not in ("round", "square"):
            raise ValueError(f"tip must be 'round' or 'square', got {self.tip!r}")

    @property
    def taper_slope(self) -> float:
        """``(root - tip) / (2·length)``: how fast each edge closes in per mm along the axis."""
        return (self.root_width_mm - self.tip_width_mm) / (2.0 * self.length_mm)

    def edge_angle_offset_deg(self, edge: str = "lower") -> float:
        """Orientation of the straight ``edge`` relative to the jaw angle (degrees, CCW-positive)."""
        off = math.degrees(math.atan(self.taper_slope))
        if edge == "lower":
            return off
        if edge == "upper":
            return -off
        raise ValueError(f"edge must be 'lower' or 'upper', got {edge!r}")

    @property
    def tip_circle(self) -> tuple[float, float]:
        """``(x_centre_mm, radius_mm)`` of the round tip (tangent to both edges at ``x = length``)."""
        s = self.taper_slope
        return self.length_mm - s * self.tip_width_mm / 2.0, (self.tip_width_mm / 2.0) * math.sqrt(1.0 + s * s)

    @property
    def reach_mm(self) -> float:
        """Largest distance of any silhouette point from the pivot."""
        if self.tip == "round":
            xc, r = self.tip_circle
            far = xc + r
        else:
            far = math.hypot(self.length_mm, self.tip_width_mm / 2.0)
        return max(far, self.clevis_radius_mm, math.hypot(0.0, self.root_width_mm / 2.0))

    def edge_endpoints_mm(self, edge: str = "lower", visible: bool = True) -> np.ndarray:
        """End points ``[[x0, y0], [x1, y1]]`` (jaw frame, mm) of the straight ``edge``.

        With ``visible`` the segment starts where it leaves the clevis disc.
        """
        sign = -1.0 if edge == "lower" else 1.0
        if edge not in ("lower", "upper"):
            raise ValueError(f"edge must be 'lower' or 'upper', got {edge!r}")
        h0 = self.root_width_mm / 2.0
        s = self.taper_slope
        x0 = 0.0
        if visible:
            # |(x, sign*(h0 - s x))| = R  →  (1 + s²) x² - 2 h0 s x + h0² - R² = 0, larger root
            a, b, c = 1.0 + s * s, -2.0 * h0 * s, h0 * h0 - self.clevis_radius_mm**2
            disc = b * b - 4 * a * c
            if disc > 0:
                x0 = max(0.0, (-b + math.sqrt(disc)) / (2 * a))
            x0 = min(x0, self.length_mm)
        x1 = self.length_mm
        return np.array([[x0, sign * (h0 - s * x0)], [x1, sign * (h0 - s * x1)]])

    def straight_edge_length_mm(self, edge: str = "lower") -> float:
        """Length of the straight ``edge`` visible outside the clevis disc."""
        p = self.edge_endpoints_mm(edge)
        return float(np.hypot(*(p[1] - p[0])))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


# ======================================================================= config
@dataclass(frozen=True)
class RenderConfig:
    """Everything the synthetic camera needs besides the angle.

    Placement: if ``camera`` has a joint-plane pose, the pivot is the plane's
    origin (use :func:`.camera.plane_pose` to place and tilt it). Otherwise the
    plane is parallel to the image, the pivot appears at ``pivot_px``
    (default ``(0.3·w, 0.5·h)``) and one pixel spans ``mm_per_px`` at the
    pivot (default: the jaw length is 45 % of ``min(w, h)``); giving
    ``pivot_px``/``mm_per_px`` together with a plane pose is an error.

    Levels and noise are in digital numbers (DN) of the chosen ``bit_depth``
    (full scale ``2**bit_depth - 1``; 12-bit values are stored in uint16 without
    shifting). ``None`` picks a default that scales with the bit depth:
    background 0.8 and jaw 0.2 of full scale (dark jaw on a bright background;
    swap them for the reverse), and a sensor with a 10 000 e⁻ full well
    (``gain_dn_per_e = full_scale / 10000``) and 10 e⁻ read noise.

    Parameters
    ----------
    camera : CameraModel
    geometry : JawGeometry
    pivot_px, mm_per_px : optional placement for a camera without a plane pose.
    bit_depth : 8, 12 or 16
    background_dn, jaw_dn : float, optional
        Mean levels of the background and of the jaw (before vignetting).
    blur_px : float
        Optics blur, Gaussian σ in pixels (0 allowed: only the pixel box remains).
    exposure_s : float
        Exposure time; the motion blur of :func:`render_frames` integrates the
        jaw angle over ``[t - exposure_s/2, t + exposure_s/2]``.
    read_noise_dn : float, optional
        Gaussian read noise σ in DN.
    gain_dn_per_e : float, optional
        Photon transfer gain (DN per photo-electron): the signal ``S`` DN holds
        ``S / gain`` electrons with Poisson statistics, so its variance is
        ``gain·S``. 0 switches shot noise off.
    exact_poisson : bool
        Draw true Poisson electron counts (slower) instead of a Gaussian with
        the same mean and variance (indistinguishable above a few tens of e⁻;
        the Gaussian is Box–Muller on float32 uniforms, tails cut at 5.77σ).
    vignetting : float
        Relative light fall-off at the image corners,
        ``V(r) = 1 - vignetting·(r / r_corner)²`` about the principal point.
    clutter_shapes, clutter_seed : int
        Number of static background shapes (discs and bars at intermediate
        levels, anti-aliased), placed reproducibly from ``clutter_seed``.
    motion_tolerance_px : float
        Accuracy of the motion blur: the exposure is cut into pieces over which
        each pixel's distance to the edge changes linearly to within this many
        pixels, and each piece is integrated in closed form. For a straight
        edge this bounds ``reach·Δθ²/8``; near the round tip (radius ρ) the
        pieces there are cut until ``step²/(8ρ)`` meets it too.
    motion_corner_step_px : float
        Near a corner (where an edge meets the clevis, a square tip's corners)
        the distance field has a kink and the error of a piece grows like its
        length, not its square: the pieces there are cut to at most this
        travel (error ≲ step/8 px on the few pixels next to the corner).
    """

    camera: CameraModel = field(default_factory=CameraModel.ideal)
    geometry: JawGeometry = field(default_factory=JawGeometry)
    pivot_px: tuple[float, float] | None = None
    mm_per_px: float | None = None
    bit_depth: int = 8
    background_dn: float | None = None
    jaw_dn: float | None = None
    blur_px: float = 0.8
    exposure_s: float = 0.0
    read_noise_dn: float | None = None
    gain_dn_per_e: float | None = None
    exact_poisson: bool = False
    vignetting: float = 0.0
    clutter_shapes: int = 0
    clutter_seed: int = 0
    motion_tolerance_px: float = 0.002
    motion_corner_step_px: float = 0.1

    def __post_init__(self):
        if self.bit_depth not in (8, 12, 16):
            raise ValueError(f"bit_depth must be 8, 12 or 16, got {self.bit_depth!r}")
        if self.camera.plane_rvec is not None and (self.pivot_px is not None or self.mm_per_px is not None):
            raise ValueError("the camera has a joint-plane pose, which places the pivot: leave pivot_px and mm_per_px unset")
        if self.mm_per_px is not None and not (self.mm_per_px > 0):
            raise ValueError("mm_per_px must be positive")
        fs = self.full_scale_dn
        bg, jaw = self.levels_dn()
        if not (0 <= bg <= fs and 0 <= jaw <= fs):
            raise ValueError(f"background_dn and jaw_dn must lie in [0, {fs}]")
        if bg == jaw:
            raise ValueError("background_dn equals jaw_dn: the jaw would be invisible")
        r, g = self.noise_params()
        if r < 0 or g < 0 or self.blur_px < 0 or self.exposure_s < 0:
            raise ValueError("read_noise_dn, gain_dn_per_e, blur_px and exposure_s must be non-negative")
        if not (0 <= self.vignetting < 1):
            raise ValueError("vignetting must lie in [0, 1)")
        if self.motion_tolerance_px <= 0 or self.motion_corner_step_px <= 0:
            raise ValueError("motion_tolerance_px and motion_corner_step_px must be positive")
        if self.clutter_shapes < 0:
            raise ValueError("clutter_shapes must be >= 0")

    # ------------------------------------------------------------- resolved values
    @property
    def full_scale_dn(self) -> int:
        return (1 << self.bit_depth) - 1

    @property
    def dtype(self) -> np.dtype:
        return np.dtype(np.uint8 if self.bit_depth == 8 else np.uint16)

    def levels_dn(self) -> tuple[float, float]:
        """``(background_dn, jaw_dn)`` with the defaults resolved."""
        fs = self.full_scale_dn
        bg = 0.8 * fs if self.background_dn is None else float(self.background_dn)
        jaw = 0.2 * fs if self.jaw_dn is None else float(self.jaw_dn)
        return bg, jaw

    def noise_params(self) -> tuple[float, float]:
        """``(read_noise_dn, gain_dn_per_e)`` with the defaults resolved."""
        gain = self.full_scale_dn / 10000.0 if self.gain_dn_per_e is None else float(self.gain_dn_per_e)
        read = 10.0 * self.full_scale_dn / 10000.0 if self.read_noise_dn is None else float(self.read_noise_dn)
        return read, gain

    def contrast_dn(self) -> float:
        """Edge contrast ``A = |background - jaw|`` in DN (before vignetting)."""
        bg, jaw = self.levels_dn()
        return abs(bg - jaw)

    def effective_blur_px(self) -> float:
        """σ of the rendered edge profile: ``sqrt(blur_px² + 1/12)`` (optics ⊗ pixel box)."""
        return math.sqrt(self.blur_px**2 + 1.0 / 12.0)

    def noise_sigma_dn(self, level_dn: float | None = None, *, include_quantization: bool = True) -> float:
        """Effective noise σ (DN) at ``level_dn`` (default: the edge's mid level ``(bg + jaw)/2``).

        ``σ² = read_noise² + gain·level (+ 1/12 for the rounding to integers)``,
        vignetting not included. This is the σ of the Cramér–Rao figure.
        """
        bg, jaw = self.levels_dn()
        level = 0.5 * (bg + jaw) if level_dn is None else float(level_dn)
        read, gain = self.noise_params()
        var = read * read + gain * max(level, 0.0) + (1.0 / 12.0 if include_quantization else 0.0)
        return math.sqrt(var)

    def resolved_camera(self) -> CameraModel:
        """The camera with the joint-plane pose actually used (pivot at the plane origin)."""
        cam = self.camera
        if cam.plane_rvec is not None:
            return cam
        w, h = cam.image_size
        pivot = self.pivot_px if self.pivot_px is not None else (0.3 * w, 0.5 * h)
        mm_per_px = self.mm_per_px if self.mm_per_px is not None else self.geometry.length_mm / (0.45 * min(w, h))
        distance_m = cam.K[0, 0] * mm_per_px * 1e-3
        rvec, tvec = plane_pose(cam, pivot, distance_m)
        return cam.with_plane(rvec, tvec)

    def pivot_image_px(self) -> np.ndarray:
        """Pixel position ``(u, v)`` of the pivot."""
        return project_plane_points([[0.0, 0.0]], self.resolved_camera())[0]

    def mm_per_px_at_pivot(self) -> float:
        """Plane millimetres per pixel at the pivot (geometric mean of the two directions)."""
        cam = self.resolved_camera()
        p0 = self.pivot_image_px()
        q = image_to_plane(np.array([p0, p0 + [1.0, 0.0], p0 + [0.0, 1.0]]), cam) * 1e3
        a, b = q[1] - q[0], q[2] - q[0]
        return float(math.sqrt(abs(a[0] * b[1] - a[1] * b[0])))

    def edge_length_px(self, edge: str = "lower") -> float:
        """Visible straight-edge length in pixels (at the pivot's scale), for the Cramér–Rao figure."""
        return self.geometry.straight_edge_length_mm(edge) / self.mm_per_px_at_pivot()

    def cramer_rao_sigma_deg(self, edge: str = "lower") -> float:
        """The edge-angle bound (:func:`~jawgauge.vision.linefit.edge_angle_bound_deg`) of this camera's ``edge``."""
        return edge_angle_bound_deg(contrast=self.contrast_dn(), noise=self.noise_sigma_dn(),
                                    blur_px=self.effective_blur_px(), length_px=self.edge_length_px(edge))

    def to_dict(self) -> dict:
        """Plain data (for ``meta.json``): every field, with the defaults resolved."""
        bg, jaw = self.levels_dn()
        read, gain = self.noise_params()
        cam = self.resolved_camera()
        return {
            "camera": cam.to_dict(),
            "geometry": self.geometry.to_dict(),
            "pivot_px": [float(v) for v in self.pivot_image_px()],
            "mm_per_px_at_pivot": self.mm_per_px_at_pivot(),
            "bit_depth": self.bit_depth,
            "background_dn": bg,
            "jaw_dn": jaw,
            "blur_px": self.blur_px,
            "effective_blur_px": self.effective_blur_px(),
            "exposure_s": self.exposure_s,
            "read_noise_dn": read,
            "gain_dn_per_e": gain,
            "exact_poisson": self.exact_poisson,
            "vignetting": self.vignetting,
            "clutter_shapes": self.clutter_shapes,
            "clutter_seed": self.clutter_seed,
            "motion_tolerance_px": self.motion_tolerance_px,
            "motion_corner_step_px": self.motion_corner_step_px,
            "noise_sigma_dn": self.noise_sigma_dn(),
            "edge_angle_offset_deg": {e: self.geometry.edge_angle_offset_deg(e) for e in ("lower", "upper")},
            "edge_length_px": {e: self.edge_length_px(e) for e in ("lower", "upper")},
        }


# ======================================================================= renderer
def _phi_upper(d_px: np.ndarray, sigma_px: float) -> np.ndarray:
    """Coverage ``Φ(-d/σ) = erfc(d / (σ√2)) / 2`` (1 inside, 0 outside)."""
    return half_erfc_and_gauss(d_px * np.float32(1.0 / (sigma_px * math.sqrt(2.0))))[0]


class FrameRenderer:
    """Pre-computed maps for one :class:`RenderConfig`; renders many frames fast.

    Building one costs a pass over the image (plane coordinates of every
    pixel centre, through the distortion if there is any); each frame then
    touches only the tiles an edge passes through. :func:`render_frame` builds
    one per call, :func:`render_frames` one per sequence.

    Examples
    --------
    >>> r = FrameRenderer(RenderConfig(camera=CameraModel.ideal((320, 240))))
    >>> r.render(0.0).shape
    (240, 320)
    """

    def __init__(self, config: RenderConfig):
        self.config = config
        cam = config.resolved_camera()
        self.camera = cam
        w, h = cam.image_size
        self._w, self._h = w, h
        T = _TILE
        self._ny, self._nx = -(-h // T), -(-w // T)
        H, W = self._ny * T, self._nx * T
        self.sigma_px = config.effective_blur_px()
        geo = config.geometry

        # Uniform case: no distortion, square pixels, no skew and a plane parallel to the image:
        # plane mm ↔ pixels is a similarity, so the SDF is computed directly in pixels.
        R = cam.plane_rotation
        K = cam.K
        fronto = np.allclose(R, np.diag([1.0, -1.0, -1.0]), atol=1e-12)
        self.uniform = (not cam.has_distortion) and fronto and K[0, 1] == 0 and K[0, 0] == K[1, 1]
        cols = np.arange(W, dtype=np.float64)
        rows = np.arange(H, dtype=np.float64)
        if self.uniform:
            pivot = project_plane_points([[0.0, 0.0]], cam)[0]
            scale = 1.0 / (cam.plane_tvec[2] * 1e3 / K[0, 0])  # px per mm
            u = np.broadcast_to(cols[None, :] - pivot[0], (H, W))
            v = np.broadcast_to(-(rows[:, None] - pivot[1]), (H, W))
            self.units_per_px = 1.0 / scale
            smax = np.full((self._ny, self._nx), 1.0)
        else:
            scale = 1.0  # maps in mm
            grid = np.stack(np.meshgrid(cols, rows), axis=-1).reshape(-1, 2)
            plane = image_to_plane(grid, cam).reshape(H, W, 2) * 1e3
            u, v = plane[..., 0], plane[..., 1]
            # local mm-per-px (largest singular value of the Jacobian), per tile, for the band test
            du_c, du_r = np.gradient(u, axis=1), np.gradient(u, axis=0)
            dv_c, dv_r = np.gradient(v, axis=1), np.gradient(v, axis=0)
            a = du_c**2 + dv_c**2
            b = du_c * du_r + dv_c * dv_r
            c = du_r**2 + dv_r**2
            root = np.sqrt(0.25 * (a - c) ** 2 + b * b)
            sv = np.sqrt(0.5 * (a + c) + root)
            smax = self._to_tiles(sv).max(axis=(2, 3)).reshape(self._ny, self._nx) * 1.02
            # smallest mm-per-px per tile: the most pixels a millimetre of the jaw can span there
            smin = self._to_tiles(np.sqrt(np.maximum(0.5 * (a + c) - root, 1e-30))).min(axis=(2, 3)).ravel() / 1.02
            self.units_per_px = None
        self._scale = scale  # map units per mm
        ut = self._to_tiles(np.asarray(u, dtype=np.float64))
        vt = self._to_tiles(np.asarray(v, dtype=np.float64))
        self._uc = ut.mean(axis=(2, 3)).ravel()
        self._vc = vt.mean(axis=(2, 3)).ravel()
        self._tile_radius = np.sqrt((ut - self._uc.reshape(self._ny, self._nx, 1, 1)) ** 2 + (vt - self._vc.reshape(self._ny, self._nx, 1, 1)) ** 2).max(axis=(2, 3)).ravel() * 1.0001 + 1e-9
        self._band = (_BAND_SIGMAS * self.sigma_px) * smax.ravel()  # in map units
        self._smax = float(smax.max())
        self._lim = self._tile_radius + self._band
        self._ut = ut.reshape(-1, T, T).astype(np.float32)
        self._vt = vt.reshape(-1, T, T).astype(np.float32)

        # geometry in map units
        s = geo.taper_slope
        self._k = 1.0 / math.sqrt(1.0 + s * s)
        self._s = s
        self._h0 = geo.root_width_mm / 2.0 * scale
        self._L = geo.length_mm * scale
        self._R = geo.clevis_radius_mm * scale
        xc, rc = geo.tip_circle
        self._xc, self._rc = xc * scale, rc * scale
        self._round = geo.tip == "round"
        if self.uniform:
            px_per_unit = 1.0
        else:
            near_jaw = np.hypot(self._uc, self._vc) <= geo.reach_mm + self._tile_radius
            px_per_unit = float(np.max(1.0 / smin[near_jaw])) if near_jaw.any() else 1.0 / self._min_mm_per_px()
        self.reach_px = geo.reach_mm * scale * px_per_unit
        self._px_per_unit = px_per_unit
        self._far_px = (np.hypot(self._uc, self._vc) + self._tile_radius) * px_per_unit  # tile's farthest pixel from the pivot
        # where the distance field is not a rotating straight line: (x, y, radius) in the jaw frame (map units)
        # and the longest travel per piece allowed there (px). The clevis disc turns into itself: not listed.
        cfg = config
        corner_step = cfg.motion_corner_step_px
        feats = []
        for edge in ("lower", "upper"):
            x0, y0 = geo.edge_endpoints_mm(edge)[0] * scale  # the edge leaves the clevis (or the root corner)
            feats.append((x0, y0, 0.0, corner_step))
        if self._round:
            rho_px = max(self._rc * px_per_unit - 3.0 * self.sigma_px, self.sigma_px)
            feats.append((self._xc, 0.0, self._rc, math.sqrt(8.0 * cfg.motion_tolerance_px * rho_px)))
        else:
            for sgn in (-1.0, 1.0):
                feats.append((self._L, sgn * geo.tip_width_mm / 2.0 * scale, 0.0, corner_step))
        self._features = feats

        # levels, padded to whole tiles: background B and jaw J (with vignetting), and J - B
        bg_map, jaw_map = self._levels_maps()
        self._B = np.zeros((H, W), dtype=np.float32)
        self._B[:h, :w] = bg_map
        self._J = np.zeros((H, W), dtype=np.float32)
        self._J[:h, :w] = jaw_map
        self._Bt = self._B.reshape(self._ny, T, self._nx, T)  # views: [ty, :, tx, :] is one tile
        self._work = None
        self._Jt = self._J.reshape(self._ny, T, self._nx, T)

    # ----------------------------------------------------------------- helpers
    def _min_mm_per_px(self) -> float:
        # the smallest mm/px near the pivot, halved: a conservative (large) pixel reach of the jaw
        cam = self.camera
        p0 = project_plane_points([[0.0, 0.0]], cam)[0]
        q = image_to_plane(np.array([p0, p0 + [1.0, 0.0], p0 + [0.0, 1.0]]), cam) * 1e3
        return 0.5 * min(np.hypot(*(q[1] - q[0])), np.hypot(*(q[2] - q[0])))

    def _to_tiles(self, img: np.ndarray) -> np.ndarray:
        T = _TILE
        return img.reshape(self._ny, T, self._nx, T).transpose(0, 2, 1, 3)

    def _levels_maps(self) -> tuple[np.ndarray, np.ndarray]:
        cfg = self.config
        w, h = self._w, self._h
        bg, jaw = cfg.levels_dn()
        background = np.full((h, w), bg, dtype=np.float64)
        if cfg.clutter_shapes:
            background = _clutter(background, cfg, bg, jaw, self.sigma_px)
        jaw_map = np.full((h, w), jaw, dtype=np.float64)
        if cfg.vignetting > 0:
            K = self.camera.K
            cx, cy = K[0, 2], K[1, 2]
            r2_corner = max((x - cx) ** 2 + (y - cy) ** 2 for x in (0, w - 1) for y in (0, h - 1))
            yy, xx = np.mgrid[0:h, 0:w]
            vig = 1.0 - cfg.vignetting * ((xx - cx) ** 2 + (yy - cy) ** 2) / r2_corner
            background *= vig
            jaw_map *= vig
        return background, jaw_map

    def _sdf(self, x, y):
        """Signed distance (map units, > 0 outside) of jaw-frame points."""
        k, s, h0 = self._k, self._s, self._h0
        sx = s * x - h0
        body = np.maximum(np.maximum((y + sx) * k, (sx - y) * k), np.maximum(-x, x - self._L))
        if self._round:
            dx = x - self._xc
            body = np.minimum(body, np.sqrt(dx * dx + y * y) - self._rc)
        return np.minimum(body, np.sqrt(x * x + y * y) - self._R)

    # ---------------------------------------------------------------- exposure
    def exposure_segments(self, angles_deg) -> tuple[np.ndarray, np.ndarray]:
        """The exposure as pieces over which the jaw angle is linear in time.

        ``angles_deg`` are the jaw angles at evenly spaced instants from the start
        to the end of the exposure; θ(t) is their linear interpolant. Returns
        the knot angles ``theta_deg`` (n + 1) and the time weights ``w`` (n,
        summing to 1); a still jaw gives one angle and no weights. Knots are
        dropped (Douglas–Peucker) where θ(t) is straight to within
        ``motion_tolerance_px`` at the silhouette's reach. :meth:`tile_coverage`
        then cuts each piece, tile by tile, until the motion past every pixel
        is linear to the tolerance.
        """
        a = np.atleast_1d(np.asarray(angles_deg, dtype=np.float64)).ravel()
        if a.size == 0 or not np.all(np.isfinite(a)):
            raise ValueError("angles must be finite and non-empty")
        if a.size == 1 or np.all(a == a[0]):
            return a[:1], np.empty(0)
        cfg = self.config
        tau = np.linspace(0.0, 1.0, a.size)
        rad = np.deg2rad(a)
        keep = _douglas_peucker(tau, rad, cfg.motion_tolerance_px / self.reach_px)
        return a[keep], np.diff(tau[keep])

    # ---------------------------------------------------------------- coverage
    def _distance_px(self, tile_idx: np.ndarray, ang_rad: np.ndarray) -> np.ndarray:
        """Signed distance in pixels (> 0 outside) over whole tiles (float32), one jaw angle per entry."""
        u, v = self._ut[tile_idx], self._vt[tile_idx]
        c = np.cos(ang_rad).astype(np.float32)[:, None, None]
        s = np.sin(ang_rad).astype(np.float32)[:, None, None]
        d = self._sdf(c * u + s * v, c * v - s * u)
        if self.uniform:
            return d
        # map-unit (mm) distance → pixels: divide by its gradient norm over the pixel grid (first order,
        # exact at d = 0, so the edge position is unaffected; only the profile width is approximate)
        gr, gc = np.gradient(d, axis=(1, 2))
        return d / np.maximum(np.sqrt(gr * gr + gc * gc), np.float32(1e-12))

    def _centre_distance(self, ang_rad: np.ndarray, subset=slice(None)) -> np.ndarray:
        c, s = np.cos(ang_rad)[:, None], np.sin(ang_rad)[:, None]
        uc, vc = self._uc[subset], self._vc[subset]
        return self._sdf(c * uc + s * vc, c * vc - s * uc)

    def tile_coverage(self, angles_deg):
        """Jaw coverage over the exposure, tile by tile.

        Returns ``(const_idx, const_cov, edge_idx, edge_cov)``: tiles with one
        coverage value for all their pixels (only those > 0 are listed) and the
        tiles an edge passes through with their per-pixel coverage (E, 16, 16).
        """
        theta_deg, w = self.exposure_segments(angles_deg)
        if w.size == 0:
            return self._static_coverage(math.radians(float(theta_deg[0])))
        theta = np.deg2rad(theta_deg)
        # Each tile cuts the pieces m times so that, for its pixels, the motion past them is linear:
        # rotation bends a straight edge's path by r·Δθ²/8 (r: the pixel's distance from the pivot); near the
        # round tip (radius ρ) the curved field adds step²/(8ρ), near a corner the kink adds ~step/8.
        cfg = self.config
        dth = float(np.max(np.abs(np.diff(theta))))
        m = np.ceil(dth / np.sqrt(8.0 * cfg.motion_tolerance_px / np.maximum(self._far_px, 1.0)))
        c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
        for fx, fy, frad, max_step_px in self._features:
            arm = math.hypot(fx, fy)
            px, py = c * fx - s * fy, s * fx + c * fy  # the feature at each knot angle
            dist = np.sqrt(np.min((self._uc - px) ** 2 + (self._vc - py) ** 2, axis=0))
            near = dist <= self._lim + frad + 0.5 * dth * arm
            m[near] = np.maximum(m[near], math.ceil(dth * (arm + frad) * self._px_per_unit / max_step_px))
        # a few group sizes only (each group is one vectorised pass); extreme sweeps are capped
        m = _PIECE_LEVELS[np.searchsorted(_PIECE_LEVELS, np.clip(m, 1, _MAX_SEGMENTS))]
        parts = []
        for k in np.unique(m):
            subset = np.flatnonzero(m == k)
            if k == 1:
                parts.append(self._motion_coverage(theta, w, subset))
            else:
                fine = np.concatenate([theta[:1]] + [np.linspace(a, b, k + 1)[1:] for a, b in zip(theta[:-1], theta[1:])])
                parts.append(self._motion_coverage(fine, np.repeat(w / k, k), subset))
        if len(parts) == 1:
            return parts[0]
        return tuple(np.concatenate([p[i] for p in parts]) for i in range(4))

    def _static_coverage(self, ang: float):
        d = self._centre_distance(np.array([ang]))[0]
        band = np.abs(d) <= self._lim
        const_idx = np.flatnonzero((d < 0) & ~band)
        edge_idx = np.flatnonzero(band)
        cov = np.empty((edge_idx.size, _TILE, _TILE), dtype=np.float32)
        for i0 in range(0, edge_idx.size, _CHUNK):
            sl = slice(i0, i0 + _CHUNK)
            dpx = self._distance_px(edge_idx[sl], np.full(cov[sl].shape[0], ang))
            cov[sl] = _phi_upper(dpx, self.sigma_px)
        return const_idx, np.ones(const_idx.size, dtype=np.float32), edge_idx, cov

    def _motion_coverage(self, theta: np.ndarray, w: np.ndarray, subset: np.ndarray):
        # Within a piece each pixel's distance d moves linearly (to the tolerance), so the time average of
        # Φ(-d/σ) is exact: (G(d_b) - G(d_a)) / (d_b - d_a), G' = Φ(-x/σ). In float32 it is written as
        # G = G~ + min(x, 0), with G~(x) = x·(Φ(-x/σ) - [x < 0]) - σ·φ(x/σ) bounded by σ·φ(0), and the
        # min(x, 0) part as the share of the piece spent inside: no cancellation.
        n = w.size
        D = self._centre_distance(theta, subset)  # (n + 1, n_subset)
        near = np.abs(D) <= self._lim[subset]
        neg = D < 0
        seg = near[:-1] | near[1:] | (neg[:-1] != neg[1:])  # pieces where an edge may touch the tile
        const = (w[:, None] * (neg[:-1] & neg[1:] & ~seg)).sum(axis=0)
        edge_local = np.flatnonzero(seg.any(axis=0))
        const_local = np.flatnonzero((const > 0) & ~seg.any(axis=0))
        edge_idx = subset[edge_local]
        cov = np.empty((edge_idx.size, _TILE, _TILE), dtype=np.float32)
        w32 = w.astype(np.float32)
        step = max(1, (8 * _CHUNK) // (n + 1))  # tiles per chunk: bounds the (tiles, boundaries, 16, 16) arrays
        for i0 in range(0, edge_idx.size, step):
            local = edge_local[i0 : i0 + step]
            tiles = subset[local]
            sub = seg[:, local]  # (n, m)
            if sub.mean() > _DENSE_SHARE:
                # most pieces touch these tiles (a short sweep): evaluate every boundary, pieces are plain slices
                nb = n + 1
                dpx = self._distance_px(np.repeat(tiles, nb), np.tile(theta, tiles.size)).reshape(tiles.size, nb, _TILE, _TILE)
                phi, gt = self._profile_terms(dpx)
                avg = _piece_average(dpx[:, :-1], dpx[:, 1:], phi[:, :-1], phi[:, 1:], gt[:, :-1], gt[:, 1:])
                cov[i0 : i0 + step] = np.einsum("mnij,n->mij", avg, w32)
                continue
            # a long sweep: each tile meets the edge during a few pieces only; the rest are constant
            need = np.zeros((n + 1, tiles.size), dtype=bool)
            need[:-1] |= sub
            need[1:] |= sub
            bk, bt = np.nonzero(need)
            dpx = self._distance_px(tiles[bt], theta[bk])
            phi, gt = self._profile_terms(dpx)
            pos = np.full(need.shape, -1)
            pos[bk, bt] = np.arange(bk.size)
            st, sk = np.nonzero(sub.T)  # grouped by tile
            ia, ib = pos[sk, st], pos[sk + 1, st]
            avg = _piece_average(dpx[ia], dpx[ib], phi[ia], phi[ib], gt[ia], gt[ib])
            avg *= w32[sk][:, None, None]
            starts = np.flatnonzero(np.r_[True, st[1:] != st[:-1]])  # every tile here has >= 1 piece
            cov[i0 : i0 + step] = np.add.reduceat(avg, starts, axis=0) + const[local].astype(np.float32)[:, None, None]
        return subset[const_local], const[const_local].astype(np.float32), edge_idx, cov

    def _profile_terms(self, dpx: np.ndarray):
        """``Φ(-d/σ)`` and ``G~(d) = d·(Φ(-d/σ) - [d < 0]) - σ·φ(d/σ)`` (float32)."""
        sig = self.sigma_px
        phi, e = half_erfc_and_gauss(dpx * np.float32(1.0 / (sig * math.sqrt(2.0))))  # e = exp(-d²/2σ²)
        gt = phi - (dpx < 0)
        gt *= dpx
        e *= np.float32(sig / math.sqrt(2.0 * math.pi))
        gt -= e
        return phi, gt

    def coverage(self, angles_deg) -> np.ndarray:
        """Mean jaw coverage (0..1) as a float32 image; see :meth:`exposure_segments`."""
        const_idx, const_cov, edge_idx, edge_cov = self.tile_coverage(angles_deg)
        img = np.zeros((self._ny * _TILE, self._nx * _TILE), dtype=np.float32)
        view = img.reshape(self._ny, _TILE, self._nx, _TILE)
        ty, tx = np.divmod(const_idx, self._nx)
        view[ty, :, tx, :] = const_cov[:, None, None]
        ty, tx = np.divmod(edge_idx, self._nx)
        view[ty, :, tx, :] = edge_cov
        return img[: self._h, : self._w]

    # ------------------------------------------------------------------ render
    def _mean_into(self, img: np.ndarray, angles_deg) -> np.ndarray:
        """Write the expected image (padded, float32) into ``img``; returns the (h, w) view."""
        const_idx, const_cov, edge_idx, edge_cov = self.tile_coverage(angles_deg)
        np.copyto(img, self._B)
        view = img.reshape(self._ny, _TILE, self._nx, _TILE)
        for idx, cov in ((const_idx, const_cov[:, None, None]), (edge_idx, edge_cov)):
            ty, tx = np.divmod(idx, self._nx)
            b = self._Bt[ty, :, tx, :]
            view[ty, :, tx, :] = b + (self._Jt[ty, :, tx, :] - b) * cov
        return img[: self._h, : self._w]

    def mean_image(self, angle_deg: float, *, angles_during_exposure_deg=None) -> np.ndarray:
        """Noise-free expected image in DN (float32, unquantised, a new array)."""
        a = angle_deg if angles_during_exposure_deg is None else angles_during_exposure_deg
        return np.ascontiguousarray(self._mean_into(np.empty_like(self._B), a))

    def render(
        self,
        angle_deg: float,
        rng: np.random.Generator | int | None = None,
        *,
        angles_during_exposure_deg=None,
        quantize: bool = True,
    ) -> np.ndarray:
        """One frame; see :func:`render_frame`."""
        a = angle_deg if angles_during_exposure_deg is None else angles_during_exposure_deg
        if self._work is None:  # scratch images reused frame after frame (no page faults per frame)
            self._work = (np.empty_like(self._B), np.empty((self._h, self._w), np.float32), np.empty((self._h, self._w), np.float32))
        pad, tmp, z = self._work
        img = self._mean_into(pad, a)
        if rng is not None:
            _add_noise_inplace(img, self.config, np.random.default_rng(rng), tmp, z)
        if not quantize:
            return np.array(img)  # a copy: the scratch image is reused
        np.rint(img, out=img)
        np.clip(img, 0, self.config.full_scale_dn, out=img)
        return img.astype(self.config.dtype)


def _piece_average(da, db, phi_a, phi_b, gt_a, gt_b) -> np.ndarray:
    """Time average of ``Φ(-d/σ)`` while ``d`` moves linearly from ``da`` to ``db``.

    ``(G(db) - G(da)) / (db - da)`` with ``G = G~ + min(d, 0)``: the ``G~`` part is
    bounded (no cancellation in float32) and the ``min(d, 0)`` part is the share
    of the piece spent inside. Where ``|db - da| < 0.01`` px the trapezoid rule
    (exact to ~1e-6 there) replaces the quotient.
    """
    dd = db - da
    add = np.abs(dd)
    small = add < 0.01
    one = np.float32(1.0)
    na, nb = da < 0, db < 0
    share_in = np.where(na == nb, na.astype(np.float32), np.where(na, -da, -db) / np.where(small, one, add))
    quotient = (gt_b - gt_a) / np.where(small, one, dd)
    quotient += share_in
    return np.where(small, np.float32(0.5) * (phi_a + phi_b), quotient)


def _standard_normal_f32(rng: np.random.Generator, out: np.ndarray) -> None:
    """Fill ``out`` (float32, C-contiguous) with N(0, 1) by Box–Muller on float32 uniforms.

    About 3× faster than ``Generator.standard_normal(dtype=float32)`` (ziggurat) here; exact in
    distribution except that 24-bit uniforms cut the tails at 5.77σ (probability 8e-9 per pixel).
    """
    flat = out.reshape(-1)
    n = flat.size
    half = (n + 1) // 2
    u = rng.random(half, dtype=np.float32)
    v = rng.random(half, dtype=np.float32)
    np.subtract(np.float32(1.0), u, out=u)  # (0, 1]: log is finite
    np.log(u, out=u)
    u *= np.float32(-2.0)
    np.sqrt(u, out=u)
    v *= np.float32(2.0 * math.pi)
    np.multiply(u, np.cos(v), out=flat[:half])
    np.sin(v, out=v)
    np.multiply(u[: n - half], v[: n - half], out=flat[half:])


def _add_noise_inplace(img: np.ndarray, cfg: RenderConfig, rng: np.random.Generator, tmp: np.ndarray, z: np.ndarray) -> None:
    """Poisson–Gaussian noise added to the expected image ``img`` (DN) in place; ``tmp``, ``z`` are scratch."""
    read, gain = cfg.noise_params()
    if gain > 0 and cfg.exact_poisson:
        np.maximum(img, 0, out=tmp)
        tmp /= np.float32(gain)
        img[...] = rng.poisson(tmp)  # electrons
        img *= np.float32(gain)
        if read > 0:
            _standard_normal_f32(rng, z)
            z *= np.float32(read)
            img += z
        return
    # Gaussian with the Poisson–Gaussian variance gain·S + read²
    np.multiply(img, np.float32(gain), out=tmp)
    tmp += np.float32(read * read)
    np.maximum(tmp, 0, out=tmp)
    np.sqrt(tmp, out=tmp)
    _standard_normal_f32(rng, z)
    tmp *= z
    img += tmp


def _clutter(background: np.ndarray, cfg: RenderConfig, bg: float, jaw: float, sigma_px: float) -> np.ndarray:
    """Static anti-aliased discs and bars at levels between the background and half the contrast."""
    rng = np.random.default_rng(cfg.clutter_seed)
    h, w = background.shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    out = background.copy()
    size = min(w, h)
    for _ in range(cfg.clutter_shapes):
        level = bg + (jaw - bg) * rng.uniform(0.15, 0.5)
        cx, cy = rng.uniform(0, w), rng.uniform(0, h)
        if rng.random() < 0.5:
            d = np.hypot(xx - cx, yy - cy) - rng.uniform(0.03, 0.12) * size
        else:
            a = rng.uniform(0, np.pi)
            hl, hw = rng.uniform(0.05, 0.25) * size, rng.uniform(0.01, 0.04) * size
            px = (xx - cx) * np.cos(a) + (yy - cy) * np.sin(a)
            py = -(xx - cx) * np.sin(a) + (yy - cy) * np.cos(a)
            d = np.maximum(np.abs(px) - hl, np.abs(py) - hw)
        cov = 0.5 * erfc(d / (sigma_px * math.sqrt(2.0)))
        out += (level - out) * cov
    return out


def render_frame(
    angle_deg: float,
    config: RenderConfig,
    rng: np.random.Generator | int | None = None,
    *,
    angles_during_exposure_deg=None,
    quantize: bool = True,
) -> np.ndarray:
    """Render one grey frame of the jaw at ``angle_deg``.

    Parameters
    ----------
    angle_deg : float
        True jaw angle θ (CCW-positive as seen by the camera).
    config : RenderConfig
    rng : numpy.random.Generator or int, optional
        Source of the sensor noise; ``None`` renders the noise-free expected
        image (exact up to float32 and, unless ``quantize=False``, rounding).
    angles_during_exposure_deg : array_like, optional
        Jaw angles at evenly spaced instants across the exposure, first to
        last; the frame is their time average (motion blur) with the angle
        linear in time between them, integrated to ``config.motion_tolerance_px``.
        ``angle_deg`` is then only the nominal angle and is not used.
    quantize : bool
        Round and clip to integers of ``config.bit_depth`` (uint8 for 8 bit,
        uint16 for 12/16 bit). ``False`` returns the float32 DN values.

    Returns
    -------
    ndarray, shape (h, w)

    Notes
    -----
    Builds a :class:`FrameRenderer` each call; for many frames use
    :func:`render_frames` or one ``FrameRenderer``.

    Examples
    --------
    >>> cfg = RenderConfig(camera=CameraModel.ideal((160, 120)), bit_depth=12)
    >>> img = render_frame(30.0, cfg, rng=np.random.default_rng(0))
    >>> img.dtype, int(img.max()) <= 4095
    (dtype('uint16'), True)
    """
    return FrameRenderer(config).render(angle_deg, rng, angles_during_exposure_deg=angles_during_exposure_deg, quantize=quantize)


def render_frames(
    frame_times_s,
    jaw_angle_at,
    config: RenderConfig,
    rng: np.random.Generator | int | None = None,
    *,
    exposure_s: float | None = None,
    exposure_samples: int = 17,
    quantize: bool = True,
) -> Iterator[np.ndarray]:
    """Render a sequence: one frame per instant in ``frame_times_s`` (exposure midpoints).

    Parameters
    ----------
    frame_times_s : array_like
        Exposure midpoints on the clock of ``jaw_angle_at`` (the drive clock
        for a simulation: ``t_drive_s`` from :func:`camera_timestamps`).
    jaw_angle_at : callable or (t_s, jaw_deg) pair of arrays
        The true jaw angle: a vectorised function of time (called with an
        array) or samples, linearly interpolated.
    config : RenderConfig
    rng : Generator, int or None
        Noise source (``None``: noise-free).
    exposure_s : float, optional
        Overrides ``config.exposure_s``. The motion blur averages the angle
        over ``[t - exposure_s/2, t + exposure_s/2]``, sampled at
        ``exposure_samples`` instants and refined by the renderer.

    Yields
    ------
    ndarray
        One frame per time, as :func:`render_frame` returns it.

    Examples
    --------
    >>> cfg = RenderConfig(camera=CameraModel.ideal((160, 120)), exposure_s=0.01)
    >>> frames = list(render_frames([0.0, 0.05], lambda t: 100.0 * t, cfg))
    >>> len(frames), frames[0].shape
    (2, (120, 160))
    """
    t = np.asarray(frame_times_s, dtype=np.float64).ravel()
    if callable(jaw_angle_at):
        angle_fn: Callable = jaw_angle_at
    else:
        ts, js = (np.asarray(a, dtype=np.float64) for a in jaw_angle_at)
        if ts.shape != js.shape or ts.ndim != 1 or ts.size < 2 or np.any(np.diff(ts) <= 0):
            raise ValueError("jaw_angle_at as arrays must be (t_s, jaw_deg) of equal length with increasing t_s")

        def angle_fn(tt):
            return np.interp(tt, ts, js)

    exp = config.exposure_s if exposure_s is None else float(exposure_s)
    if exp < 0:
        raise ValueError("exposure_s must be non-negative")
    offsets = np.linspace(-0.5, 0.5, exposure_samples) * exp if exp > 0 else np.zeros(1)
    rng = None if rng is None else np.random.default_rng(rng)
    renderer = FrameRenderer(config)
    for ti in t:
        angles = np.asarray(angle_fn(ti + offsets), dtype=np.float64).reshape(offsets.shape)
        yield renderer.render(float(angles[len(angles) // 2]), rng, angles_during_exposure_deg=angles, quantize=quantize)


# ======================================================================= truth helpers
def edge_segment_px(angle_deg: float, config: RenderConfig, edge: str = "lower", n_points: int = 2) -> np.ndarray:
    """Pixel coordinates of ``n_points`` along the visible straight ``edge`` at jaw angle ``angle_deg``.

    Under lens distortion the projected edge is curved; ask for more points to see it.
    """
    ends = config.geometry.edge_endpoints_mm(edge)
    t = np.linspace(0.0, 1.0, n_points)[:, None]
    pts = ends[0] + t * (ends[1] - ends[0])
    a = math.radians(angle_deg)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    plane_m = (pts @ rot.T) * 1e-3
    return project_plane_points(plane_m, config.resolved_camera())


def expected_image_angle_deg(angle_deg: float, config: RenderConfig, edge: str = "lower") -> float:
    """Orientation in the image (CCW-positive, in (-90, 90]) of the straight ``edge`` at jaw angle ``angle_deg``.

    For an ideal camera with a fronto-parallel plane this is exactly
    ``angle_deg + edge_angle_offset_deg(edge)`` (wrapped); with tilt or
    distortion it is the orientation of the chord between the visible
    segment's end points, which is what an uncalibrated line fit sees.
    """
    p = edge_segment_px(angle_deg, config, edge)
    du, dv = p[1] - p[0]
    a = math.degrees(math.atan2(-dv, du))
    return wrap_line_deg(a)


# ======================================================================= clock
@dataclass(frozen=True)
class CameraClock:
    """The camera's clock against the drive clock (:class:`jawgauge.clock.ClockModel`).

    The camera stamps frame ``n`` with ``t_cam = n / rate_hz`` (exposure
    midpoint, camera clock). The true capture instant is late by a random
    jitter (Gaussian, σ ``jitter_s``, on the camera clock), and on the drive
    clock it is ``t_drive = t_cam_true·(1 + drift_ppm·1e-6) + offset_s``.
    Each frame is dropped independently with ``drop_probability``: it is
    absent and its number is skipped.
    """

    rate_hz: float = 20.0
    offset_s: float = 0.0
    drift_ppm: float = 0.0
    jitter_s: float = 0.0
    drop_probability: float = 0.0
    exposure_s: float = 0.005

    def __post_init__(self):
        if not (self.rate_hz > 0 and math.isfinite(self.rate_hz)):
            raise ValueError("rate_hz must be positive")
        if self.jitter_s < 0 or self.exposure_s < 0:
            raise ValueError("jitter_s and exposure_s must be non-negative")
        if self.exposure_s > 1.0 / self.rate_hz:
            raise ValueError("exposure_s is longer than the frame period")
        if not (0 <= self.drop_probability < 1):
            raise ValueError("drop_probability must lie in [0, 1)")
        ClockModel(self.offset_s, self.drift_ppm)  # raises unless both are finite

    @property
    def model(self) -> ClockModel:
        """The offset and drift as the shared clock model."""
        return ClockModel(self.offset_s, self.drift_ppm)

    def to_drive(self, t_cam_s):
        """Camera-clock time → drive-clock time (no jitter)."""
        return self.model.to_drive(t_cam_s)

    def to_camera(self, t_drive_s):
        """Drive-clock time → camera-clock time: ``(t_drive - offset) / (1 + drift)``."""
        return self.model.to_camera(t_drive_s)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def camera_timestamps(duration_s: float, clock: CameraClock, rng: np.random.Generator | int | None = None):
    """Frames of a camera running beside a drive recording of ``duration_s`` seconds.

    Every frame ``n >= 0`` whose exposure ``[t_drive ± exposure/2]`` lies within
    the drive recording ``[0, duration_s]`` is kept, unless dropped.

    Returns
    -------
    frame_numbers : ndarray of int64
        Increasing, with gaps where frames were dropped.
    t_camera_s : ndarray
        Camera timestamps ``n / rate_hz`` (what ``frames.csv`` holds).
    t_drive_s : ndarray
        True exposure midpoints on the drive clock (to render the truth).

    Examples
    --------
    >>> n, tc, td = camera_timestamps(1.0, CameraClock(rate_hz=10.0, offset_s=0.25))
    >>> n.tolist()
    [0, 1, 2, 3, 4, 5, 6, 7]
    >>> td[:2].tolist()
    [0.25, 0.35]
    """
    if not (duration_s > 0 and math.isfinite(duration_s)):
        raise ValueError("duration_s must be positive")
    rng = np.random.default_rng(rng)
    half = clock.exposure_s / 2.0
    margin = 6.0 * clock.jitter_s
    t_first = clock.to_camera(half - margin)
    t_last = clock.to_camera(duration_s - half + margin)
    n0 = max(0, math.floor(t_first * clock.rate_hz))
    n1 = math.ceil(t_last * clock.rate_hz)
    n = np.arange(n0, max(n0, n1 + 1), dtype=np.int64)
    t_cam = n / clock.rate_hz
    # draw jitter and drops for every candidate, so one seed gives the same frames whatever is kept
    jitter = rng.standard_normal(n.size) * clock.jitter_s
    dropped = rng.random(n.size) < clock.drop_probability
    t_drive = clock.to_drive(t_cam + jitter)
    keep = (t_drive - half >= 0) & (t_drive + half <= duration_s) & ~dropped
    return n[keep], t_cam[keep], t_drive[keep]


def _douglas_peucker(t: np.ndarray, y: np.ndarray, tol: float) -> np.ndarray:
    """Indices of the knots to keep so that the polyline ``(t, y)`` is met to ``tol`` in ``y``."""
    keep = np.zeros(t.size, dtype=bool)
    keep[[0, -1]] = True
    stack = [(0, t.size - 1)]
    while stack:  # a handful of exposure samples: a loop over knots, not over pixels
        i, j = stack.pop()
        if j <= i + 1:
            continue
        chord = y[i] + (y[j] - y[i]) * (t[i + 1 : j] - t[i]) / (t[j] - t[i])
        err = np.abs(y[i + 1 : j] - chord)
        k = int(np.argmax(err))
        if err[k] > tol:
            m = i + 1 + k
            keep[m] = True
            stack += [(i, m), (m, j)]
    return np.flatnonzero(keep)

"""Cramér–Rao reference for the jaw's straight edges, computed from the
renderer's own noise-free images.

For one frame the expected image ``mu`` (DN) is rendered around the bar, and
its derivatives with respect to the parameters are taken by central finite
differences *of the noise-free render itself* (not of an analytic edge
model): each straight edge's orientation (turned about the middle of its
visible part) and normal offset, the bar's level (the contrast), the
background level, and the PSF's scale (the blur width). The Fisher
information of the pixels in a band around the straight part of an edge is

    F = J^T diag(1 / var) J,   var = read^2 + gain * mu + 1/12,

the last term the 8-bit rounding. The band keeps pixels within a PSF radius
(plus a pixel) of the edge, along its visible straight part, and drops every
pixel within a PSF radius (plus a pixel) of any other boundary: the clevis,
the tip, the corners, static shapes (and with motion blur, as far again as
those move during the exposure). The bound on an edge's orientation is
``sqrt((F^-1)_00)`` with the four nuisance parameters free; the axis (the
bisector of both edges, each with its own orientation and offset) gets
``sqrt(g^T F^-1 g)`` with ``g`` halving both orientations, over both bands.

With motion blur the model is the blurred image (coverage averaged over the
exposure), and the parameter is the mid-exposure orientation: the bound is
the one for the mid-exposure angle given the blurred image model.

The variance neglects that shot noise's variance itself depends on the
parameters (a relative change of order ``gain / var``, below 1e-3 here), and
treats quantisation as 1/12 DN^2 of white noise (valid for noise above about
0.5 DN).

Examples
--------
>>> from jawgauge.validation.polyrender import PolyScene, JawBar, PSF
>>> scene = PolyScene(size_px=(320, 240), bar=JawBar(150, 36, 26, 24), psf=PSF(0, 1.0),
...                   read_noise_dn=2.0, gain_dn_per_e=0.0)
>>> b = edge_bounds(scene, 12.3)
>>> f = design_bound_deg(160.0, (4 + 1 / 12) ** 0.5, (1 + 1 / 12) ** 0.5, b.lower_length_px)
>>> bool(abs(b.lower_deg / f - 1) < 0.1)
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .polyrender import PolyScene, alpha_grid, blur_down, grid_centres, light_at, static_grid, sub_angles, vignette_map, bar_box, grow_box

__all__ = ["EdgeBound", "SweepBound", "edge_bounds", "sweep_bounds", "fisher_sigma", "design_bound_deg", "band_mask"]


@dataclass(frozen=True)
class EdgeBound:
    """Cramér–Rao bounds (1-σ, degrees) at one jaw angle.

    ``lower_deg``/``upper_deg``: orientation of that straight edge;
    ``axis_deg``: the bisector of both. ``*_length_px``: extent of the band
    along the edge (the straight part used); ``*_pixels``: pixels in it.
    """

    theta_deg: float
    motion_deg: float
    lower_deg: float
    upper_deg: float
    axis_deg: float
    lower_length_px: float
    upper_length_px: float
    lower_pixels: int
    upper_pixels: int

    def edge_deg(self, edge: str) -> float:
        return {"lower": self.lower_deg, "upper": self.upper_deg, "axis": self.axis_deg}[edge]


@dataclass(frozen=True)
class SweepBound:
    """Bounds at a few angles of a sweep; ``lower_deg`` etc. are their RMS
    (what an efficient estimator's RMSE over the sweep would be)."""

    samples: tuple
    lower_deg: float
    upper_deg: float
    axis_deg: float

    def edge_deg(self, edge: str) -> float:
        return {"lower": self.lower_deg, "upper": self.upper_deg, "axis": self.axis_deg}[edge]


def design_bound_deg(contrast_dn: float, noise_dn: float, blur_px: float, length_px: float) -> float:
    """The closed form of docs/measure.md (``jawgauge.vision.linefit.edge_angle_bound_deg``, written apart here): ``sqrt(12) sigma_x / L^1.5``, ``sigma_x = 1.88 (sigma / A) sqrt(sigma_b)``.

    ``noise_dn`` is the whole per-pixel noise (include 1/12 DN^2 of rounding),
    ``blur_px`` the edge-spread function's RMS width (include the pixel's box, 1/12 px^2).

    Examples
    --------
    >>> round(design_bound_deg(150.0, 2.0, 1.0, 300.0), 6)
    0.000957
    """
    sigma_x = 1.88 * (noise_dn / contrast_dn) * math.sqrt(blur_px)
    return math.degrees(math.sqrt(12.0) * sigma_x / length_px**1.5)


def fisher_sigma(jacobian, variance, interest) -> float:
    """``sqrt(g^T F^-1 g)`` with ``F = J^T diag(1/var) J``.

    Parameters
    ----------
    jacobian : (n, p) derivatives of the n pixel means by the p parameters
    variance : (n,) pixel noise variances
    interest : (p,) the combination ``g`` of parameters whose bound is wanted

    Examples
    --------
    >>> j = np.stack([np.linspace(-1, 1, 101), np.ones(101)], axis=1)
    >>> round(fisher_sigma(j, np.ones(101), [1.0, 0.0]), 6)  # slope of a straight-line fit
    0.170647
    """
    j = np.asarray(jacobian, float)
    w = 1.0 / np.asarray(variance, float)
    f = j.T @ (j * w[:, None])
    d = np.sqrt(np.diag(f))
    if np.any(d == 0) or not np.all(np.isfinite(d)):
        return float("inf")
    fs = f / np.outer(d, d)  # scaled: parameters in different units
    g = np.asarray(interest, float) / d
    try:
        return float(math.sqrt(max(g @ np.linalg.solve(fs, g), 0.0)))
    except np.linalg.LinAlgError:
        return float("inf")


def _segments_of(poly):
    p = np.asarray(poly, float)
    return np.stack([p, np.roll(p, -1, axis=0)], axis=1)


def _dist_to_segments(xy, segs) -> np.ndarray:
    """Distance of points ``(n, 2)`` to the nearest of segments ``(m, 2, 2)``."""
    if len(segs) == 0 or len(xy) == 0:
        return np.full(len(xy), np.inf)
    a, b = segs[:, 0], segs[:, 1]
    ab = b - a
    den = np.maximum(np.sum(ab * ab, axis=1), 1e-12)
    best = np.full(len(xy), np.inf)
    for k in range(0, len(segs), 64):  # chunks bound the memory
        ak, abk, dk = a[k:k + 64], ab[k:k + 64], den[k:k + 64]
        t = np.clip(np.einsum("nmj,mj->nm", xy[:, None, :] - ak[None], abk) / dk, 0.0, 1.0)
        p = ak[None] + t[..., None] * abk[None]
        best = np.minimum(best, np.min(np.hypot(*(xy[:, None, :] - p).transpose(2, 0, 1)), axis=1))
    return best


def band_mask(scene: PolyScene, theta_deg: float, edge: str, crop, *, motion_deg: float = 0.0, other_segments=None, half_px: float | None = None, clearance_px: float | None = None):
    """Pixels of ``crop`` in the band around the straight part of ``edge``, and the band's length.

    Returns ``(mask (h, w) bool, length_px)``. ``other_segments`` (``(m, 2,
    2)`` pixels) are boundaries besides the bar's own (static shapes);
    pixels within ``clearance_px`` of any boundary but the edge itself are
    left out. Defaults: half width and clearance a PSF radius plus 1.5 px.
    """
    rad = scene.psf.radius_px()
    half = rad + 1.5 if half_px is None else half_px
    clear = rad + 1.5 if clearance_px is None else clearance_px
    x0c, y0c, w, h = crop
    seg = scene.edge_segment_px(theta_deg, edge)
    u = (seg[1] - seg[0]) / np.linalg.norm(seg[1] - seg[0])
    yy, xx = np.mgrid[y0c:y0c + h, x0c:x0c + w]
    rel = np.stack([xx.ravel() - seg[0, 0], yy.ravel() - seg[0, 1]], axis=1)
    t = rel @ u  # along the edge from its visible start
    d = rel @ np.array([-u[1], u[0]])
    length = float(np.linalg.norm(seg[1] - seg[0]))
    # with motion, everything at distance r from the pivot moves by up to r * motion / 2
    r_piv = np.hypot(xx.ravel() - scene.pivot_px[0], yy.ravel() - scene.pivot_px[1])
    travel = r_piv * math.radians(abs(motion_deg)) / 2.0
    cand = (np.abs(d) <= half + travel) & (t >= 0.0) & (t <= length)
    idx = np.flatnonzero(cand)
    xy = np.stack([xx.ravel()[idx], yy.ravel()[idx]], axis=1).astype(float)
    body, clevis = scene.bar_polygons(theta_deg)
    segs = [_segments_of(clevis)]
    bs = _segments_of(body)
    # the body's own outline minus the target edge (vertex 0 -> 1 is the lower edge, n-2 -> n-1 the upper)
    n = len(body)
    drop = 0 if edge == "lower" else n - 2
    segs.append(np.delete(bs, drop, axis=0))
    if other_segments is not None and len(other_segments):
        segs.append(np.asarray(other_segments, float).reshape(-1, 2, 2))
    segs = np.concatenate(segs)
    # only boundaries near the band matter (in edge coordinates)
    st = (segs - seg[0]) @ u
    sd = (segs - seg[0]) @ np.array([-u[1], u[0]])
    reach = half + clear + 2.0 * float(travel.max()) + 1.0
    near = (np.min(np.abs(sd), axis=1) - np.hypot(*(segs[:, 1] - segs[:, 0]).T) <= reach) & \
           (st.max(axis=1) >= -reach) & (st.min(axis=1) <= length + reach)
    dist = _dist_to_segments(xy, segs[near])
    blocked = dist <= clear + 2.0 * travel[idx]
    # the band is the stretches of the edge (all the way across the band) clear of other
    # boundaries: a rectangle in edge coordinates, or several where something crosses the edge
    tb = np.sort(np.r_[t[idx][blocked], -0.5, length + 0.5])
    tc = t[idx]
    j = np.searchsorted(tb, tc)
    below, above = tb[np.maximum(j - 1, 0)], tb[np.minimum(j, len(tb) - 1)]
    keep = ~blocked & (tc - below > 0.5) & (above - tc > 0.5) & (above - below >= 6.0)
    mask = np.zeros(h * w, bool)
    mask[idx[keep]] = True
    pieces = np.unique(np.stack([below[keep], above[keep]], axis=1), axis=0)
    total = float(np.sum(np.minimum(pieces[:, 1] - 0.5, length) - np.maximum(pieces[:, 0] + 0.5, 0.0))) if len(pieces) else 0.0
    return mask.reshape(h, w), max(total, 0.0)


def shape_segments(scene: PolyScene):
    """The scene's static shapes' outlines as ``(k, 2, 2)`` segments (a band must not cross them)."""
    if not scene.shapes:
        return np.zeros((0, 2, 2))
    return np.concatenate([_segments_of(s.points) for s in scene.shapes])


def _derivatives(scene: PolyScene, theta_deg: float, motion_deg: float, step_px: float, blur_step: float):
    """Crop, expected image, derivatives (dict of arrays over the crop, zero away from the
    bands) and the band masks."""
    angles = sub_angles(scene, float(theta_deg), float(motion_deg))
    k = scene.psf_oversample
    margin = int(math.ceil(scene.psf.radius_px(1.0 + blur_step))) + 2
    crop = grow_box(bar_box(scene, angles, margin), margin, scene.size_px)
    masks, lengths = {}, {}
    for edge in ("lower", "upper"):
        masks[edge], lengths[edge] = band_mask(scene, theta_deg, edge, crop, motion_deg=motion_deg, other_segments=shape_segments(scene))
    xs, ys = grid_centres(crop, k)
    light = light_at(scene, xs, ys)
    vig = vignette_map(scene)[crop[1]:crop[1] + crop[3], crop[0]:crop[0] + crop[2]]
    kern = scene.psf.kernel(k)
    static0 = static_grid(scene, crop)
    bg_cov = static_grid(scene, crop, 1.0) - static0  # where the background shows (linear in its level)
    bar_dn = np.float32(scene.bar_dn)

    def boxes(m):
        # the band's bounding box (crop pixels), grown by the PSF: only there are derivatives needed
        yy, xx = np.nonzero(m)
        if len(yy) == 0:
            return (0, 0, 0, 0)
        b = (int(xx.min()) - margin, int(yy.min()) - margin, int(xx.max()) + margin + 1, int(yy.max()) + margin + 1)
        return (max(b[0], 0), max(b[1], 0), min(b[2], crop[2]), min(b[3], crop[3]))

    box = {e: boxes(m) for e, m in masks.items()}
    both = (min(box["lower"][0], box["upper"][0]), min(box["lower"][1], box["upper"][1]),
            max(box["lower"][2], box["upper"][2]), max(box["lower"][3], box["upper"][3]))

    def blur(img_k, region, kernel=kern, local=False):
        # img_k: the k-grid of the whole crop, or (local) of the region only
        x0, y0, x1, y1 = region
        out = np.zeros((crop[3], crop[2]))
        if x1 > x0 and y1 > y0:
            part = img_k if local else img_k[y0 * k:y1 * k, x0 * k:x1 * k]
            out[y0:y1, x0:x1] = blur_down(np.ascontiguousarray(part), kernel, k) * vig[y0:y1, x0:x1]
        return out

    def scene_k(alpha, static=static0):
        return (static * (1.0 - alpha) + bar_dn * alpha) * light

    alpha0 = alpha_grid(scene, crop, angles)
    mu = blur(scene_k(alpha0), (0, 0, crop[2], crop[3]))
    x0, x1 = scene.bar.straight_range_px()
    dtheta = math.degrees(step_px / (0.5 * (x1 - x0)))  # the ends move by step_px
    der = {}
    for edge in ("lower", "upper"):
        bx0, by0, bx1, by1 = box[edge]
        sub = (crop[0] + bx0, crop[1] + by0, bx1 - bx0, by1 - by0)  # only the band's region changes
        ks = (slice(by0 * k, by1 * k), slice(bx0 * k, bx1 * k))
        gain = (bar_dn - (static0[ks] if np.ndim(static0) else static0)) * (light[ks] if np.ndim(light) else light)
        for name, tw, h in (("theta", (dtheta, 0.0), dtheta), ("offset", (0.0, step_px), step_px)):
            if sub[2] <= 0 or sub[3] <= 0:
                der[f"{name}_{edge}"] = np.zeros((crop[3], crop[2]))
                continue
            plus = alpha_grid(scene, sub, angles, {edge: tw})
            minus = alpha_grid(scene, sub, angles, {edge: (-tw[0], -tw[1])})
            # linear in the coverage: one blur of the difference
            der[f"{name}_{edge}"] = blur((plus - minus) * gain / np.float32(2.0 * h), box[edge], local=True)
    der["contrast"] = blur(alpha0 * light, both)  # d mu / d bar level
    der["background"] = blur(bg_cov * (1.0 - alpha0) * light, both)
    img0 = scene_k(alpha0)
    der["blur"] = (blur(img0, both, scene.psf.kernel(k, 1.0 + blur_step)) - blur(img0, both, scene.psf.kernel(k, 1.0 - blur_step))) / (2.0 * blur_step)
    return crop, mu, der, masks, lengths


def edge_bounds_from(scene, theta_deg, motion_deg, mu, der, masks, lengths) -> EdgeBound:
    var = scene.read_noise_dn**2 + scene.gain_dn_per_e * np.clip(mu, 0, None) + 1.0 / 12.0
    nuis = ["contrast", "background", "blur"]
    out = {}
    for edge in ("lower", "upper"):
        m = masks[edge]
        cols = [f"theta_{edge}", f"offset_{edge}"] + nuis
        j = np.stack([der[c][m] for c in cols], axis=1)
        out[edge] = fisher_sigma(j, var[m], [1.0] + [0.0] * (len(cols) - 1))
    m = masks["lower"] | masks["upper"]
    cols = ["theta_lower", "offset_lower", "theta_upper", "offset_upper"] + nuis
    j = np.stack([der[c][m] for c in cols], axis=1)
    axis = fisher_sigma(j, var[m], [0.5, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0])
    return EdgeBound(float(theta_deg), float(motion_deg), out["lower"], out["upper"], axis,
                     lengths["lower"], lengths["upper"], int(masks["lower"].sum()), int(masks["upper"].sum()))


def edge_bounds(scene: PolyScene, theta_deg: float, *, motion_deg: float = 0.0, step_px: float = 0.25, blur_step: float = 0.05) -> EdgeBound:
    """Cramér–Rao bounds of the lower edge, upper edge and axis at ``theta_deg``.

    Parameters
    ----------
    scene : PolyScene
    theta_deg : float
        Jaw angle (mid-exposure with ``motion_deg``).
    step_px : float
        Finite-difference step: the offset step, and the turn that moves the
        edge's ends by this much. Central differences of a 1.2 px blur with
        0.25 px steps are within about 1 % of the derivative.
    blur_step : float
        Relative step of the PSF scale.

    Returns
    -------
    EdgeBound
    """
    _, mu, der, masks, lengths = _derivatives(scene, theta_deg, motion_deg, step_px, blur_step)
    return edge_bounds_from(scene, theta_deg, motion_deg, mu, der, masks, lengths)


def sweep_bounds(scene: PolyScene, angles_deg, *, motion_deg: float = 0.0, samples: int = 3) -> SweepBound:
    """:func:`edge_bounds` at ``samples`` angles spread over the sweep, and their RMS.

    Examples
    --------
    >>> from jawgauge.validation.polyrender import PolyScene, JawBar
    >>> scene = PolyScene(size_px=(320, 240), bar=JawBar(150, 36, 26, 24))
    >>> b = sweep_bounds(scene, np.linspace(-20, 20, 9), samples=2)
    >>> len(b.samples), bool(0 < b.lower_deg < 0.05)
    (2, True)
    """
    a = np.asarray(angles_deg, float)
    idx = np.unique(np.round(np.linspace(0, len(a) - 1, max(1, samples))).astype(int))
    bs = tuple(edge_bounds(scene, float(a[i]), motion_deg=motion_deg) for i in idx)
    rms = lambda v: float(np.sqrt(np.mean(np.square(v))))  # noqa: E731
    return SweepBound(bs, rms([b.lower_deg for b in bs]), rms([b.upper_deg for b in bs]), rms([b.axis_deg for b in bs]))

"""The static scene behind a moving jaw, from frames of a sequence.

A camera that stands still while the jaw turns sees every pixel beside the
jaw's edge uncovered in most frames: the per-pixel median of a sample of
frames spread over the sequence is the scene behind the jaw (texture,
clutter, objects darker or brighter than the jaw, uneven light). The profile
fit (:func:`jawgauge.vision.profile.fit_edge_profile` with ``background``)
then models the edge as the jaw in front of that scene instead of as a step
between smooth levels.

The median holds only where the jaw covers a pixel in fewer than half of the
sampled frames; nearer the pivot (or where the jaw rested for most of the
sample) it is the jaw's own level, which the fit notices as a misfit and the
measurement falls back to the smooth levels. A camera that moves is noticed
too: the frames then disagree with their median far more than their noise
allows, and no background is returned.

Examples
--------
>>> rng = np.random.default_rng(0)
>>> scene = rng.uniform(0.3, 0.7, (40, 60)).astype(np.float32)
>>> frames = [scene + rng.normal(0, 0.01, scene.shape).astype(np.float32) for _ in range(9)]
>>> for k, f in enumerate(frames):
...     f[5:15, 5 * k:5 * k + 10] = 0.1      # the "jaw", somewhere else each time
>>> bg = static_scene(frames)
>>> float(np.median(np.abs(bg.image - scene))) < 0.01
True
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from jawgauge.robust import MAD_TO_SIGMA

from .edges import to_float_image

__all__ = ["StaticScene", "static_scene"]


@dataclass(frozen=True)
class StaticScene:
    """The scene behind the jaw (0–1 floats, as :func:`~jawgauge.vision.edges.to_float_image`).

    ``spread`` is the robust σ of the frames about it, ``noise`` their pixel
    noise; ``n_frames`` how many frames it was made from; ``views`` how many of
    them saw each pixel uncovered (the median of ``n`` views has a variance of
    about ``(π/2)·noise²/n``, which the profile fit weighs in).
    """

    image: np.ndarray
    n_frames: int
    spread: float
    noise: float
    views: np.ndarray | None = None


def _pixel_noise(img: np.ndarray) -> float:
    """White-noise σ of an image from its second differences along the rows (robust)."""
    d2 = img[:, 2:] - 2.0 * img[:, 1:-1] + img[:, :-2]
    step = max(1, int(math.sqrt(d2.size / 20000)))
    return float(MAD_TO_SIGMA * np.median(np.abs(d2[::step, ::step])) / math.sqrt(6.0))


def static_scene(images, *, covered=None, min_frames: int = 8, min_views: int = 3, rows_per_chunk: int = 64) -> StaticScene | None:
    """The per-pixel median of ``images`` (grey or colour, any depth), or None.

    ``covered`` (one boolean mask per image, or None for an image where the
    jaw is unknown) leaves out the pixels where the jaw lay in that image, so
    the median is the scene even where the jaw covers a pixel in most frames;
    a pixel seen uncovered in fewer than ``min_views`` images is NaN.

    None when there are fewer than ``min_frames`` images, they differ in
    size, no pixel is seen uncovered in ``min_views`` of them, or they disagree with their median by more than three times their
    noise (plus 0.4 % of full scale for compression): the camera moved, or
    the light changed.
    """
    frames = [to_float_image(im)[0] for im in images]
    if len(frames) < min_frames or len({f.shape for f in frames}) != 1:
        return None
    h, w = frames[0].shape
    masks = list(covered) if covered is not None else [None] * len(frames)
    median = np.empty((h, w), np.float32)
    seen = np.full((h, w), len(frames), np.uint16)
    for y0 in range(0, h, rows_per_chunk):  # bounded memory on large frames
        chunk = np.stack([f[y0:y0 + rows_per_chunk] for f in frames])
        if any(m is not None for m in masks):
            hide = np.stack([m[y0:y0 + rows_per_chunk] if m is not None else np.zeros(chunk.shape[1:], bool) for m in masks])
            chunk = np.where(hide, np.nan, chunk)
            views = np.count_nonzero(~hide, axis=0)
            with warnings.catch_warnings():  # pixels the jaw covered in every frame: NaN, as meant
                warnings.simplefilter("ignore", RuntimeWarning)
                rows = np.nanmedian(chunk, axis=0)
            rows[views < min_views] = np.nan
            median[y0:y0 + rows_per_chunk] = rows
            seen[y0:y0 + rows_per_chunk] = views
        else:
            median[y0:y0 + rows_per_chunk] = np.median(chunk, axis=0)
    step = max(1, int(math.sqrt(h * w / 50000)))
    grid = median[::step, ::step]
    known = np.isfinite(grid)
    if not known.any():
        # no pixel was seen uncovered often enough (the jaw was found in too few of the
        # frames): there is no scene to model, and the fit keeps its smooth levels
        return None
    spreads = [MAD_TO_SIGMA * float(np.median(np.abs(f[::step, ::step][known] - grid[known]))) for f in frames]
    noise = float(np.median([_pixel_noise(f) for f in frames]))
    spread = float(np.median(spreads))
    if spread > 3.0 * noise + 0.004:
        return None
    median.flags.writeable = seen.flags.writeable = False
    return StaticScene(median, len(frames), spread, noise, seen)

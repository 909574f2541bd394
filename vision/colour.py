"""The colour channel that carries the jaw's edge.

Grey throws away what a colour camera sees: a green jaw over a black body and
a white wall is darker than one and brighter than the other, so in grey its
edge is weak and its contrast flips along it, while in colour it stands out
from both. Over a sequence the pixels the jaw sweeps show the jaw in some
frames and the scene behind it in the others: :func:`choose_channel` finds
the linear combination of the colour channels that best separates the two
(Fisher's discriminant: the largest jaw/background difference against the
spread within each, so the black-to-white spread of a mixed background is
left out), and keeps it when it beats grey clearly. :func:`to_channel` then
makes every frame one channel on a 0–1 scale.

Examples
--------
>>> rng = np.random.default_rng(0)
>>> frames = []
>>> for k in range(8):                        # a green bar sweeping over a black/white scene
...     im = np.zeros((40, 60, 3), np.uint8)
...     im[:, 30:] = 230                      # white half, black half
...     im[10 + 3 * k:14 + 3 * k, 5:55] = (40, 180, 50)
...     frames.append(np.clip(im + rng.normal(0, 2, im.shape), 0, 255).astype(np.uint8))
>>> ch = choose_channel(frames)
>>> ch is not None and ch.gain > 1.5
True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .edges import to_float_image

__all__ = ["Channel", "choose_channel", "to_channel"]

#: the least colour (channels' spread about their mean, 0-1) of the jaw or the scene behind it
#: worth a channel of its own: 10/255, well above JPEG's and video codecs' chroma noise
MIN_CHROMA = 10.0 / 255.0

#: OpenCV's grey conversion (BGR order)
GREY_BGR = np.array([0.114, 0.587, 0.299])


@dataclass(frozen=True)
class Channel:
    """One channel made from BGR colour: ``weights · bgr + offset`` (0–1 values in, 0–1 out).

    ``gain`` is how much better than grey it separates the jaw from what lies
    behind it (ratio of Fisher scores); ``weights`` sum to 1 in absolute value.
    """

    weights: np.ndarray
    offset: float
    gain: float

    def describe(self) -> str:
        """In words, e.g. ``"colour channel 0.50 G - 0.25 B - 0.25 R (x3.1 the contrast of grey)"``."""
        terms = sorted(zip(self.weights, "BGR"), key=lambda t: -abs(t[0]))
        text = " ".join(f"{'-' if w < 0 else '+'} {abs(w):.2f} {c}" for w, c in terms if abs(w) >= 0.005).lstrip("+ ")
        return f"colour channel {text} (x{np.sqrt(self.gain):.1f} the contrast-to-spread of grey)"


def _fisher(v, delta, spread) -> float:
    den = float(v @ spread @ v)
    return float((v @ delta) ** 2 / den) if den > 0 else 0.0


def choose_channel(images, *, min_gain: float = 2.0, step_px: int = 2) -> Channel | None:
    """The channel that best separates the jaw from the scene behind it, or None for grey.

    Parameters
    ----------
    images : sequence of (H, W, 3) BGR arrays
        Frames spread over the sequence (the jaw in different places).
    min_gain : float
        The channel must beat grey's Fisher score by this factor, else grey is kept
        (a grey or evenly coloured scene gains nothing from colour).
    step_px : int
        Every ``step_px``-th pixel is looked at (speed).

    Returns
    -------
    Channel or None
        None for grey frames, too few frames or too little motion, or no clear gain.

    Notes
    -----
    The per-pixel median of the frames is the scene where the jaw passed
    through (it covers each swept pixel in a minority of the frames); a
    pixel that differs from it by more than six noise σ shows the jaw. The
    channel is Fisher's direction ``(S_jaw + S_scene)^-1 (m_jaw - m_scene)``
    between those jaw samples and the scene at the same pixels.
    """
    imgs = [np.asarray(im) for im in images]
    if len(imgs) < 4 or any(im.ndim != 3 or im.shape[2] != 3 for im in imgs) or len({im.shape for im in imgs}) != 1:
        return None
    stack = np.stack([to_float_rgb(im[::step_px, ::step_px]) for im in imgs])  # (n, h, w, 3)
    scene = np.median(stack, axis=0)
    diff = stack - scene
    # a frame's exposure or white balance drifting moves every pixel a little: not the jaw
    diff -= np.median(diff, axis=(1, 2), keepdims=True)
    noise = 1.4826 * np.median(np.abs(diff), axis=(0, 1, 2)) + 1e-4
    moving = np.max(np.abs(diff) / noise, axis=-1) > 6.0
    moving &= np.max(np.abs(diff), axis=-1) > 0.06  # well above JPEG and lighting flicker
    if np.count_nonzero(moving) < 200:
        return None
    jaw = stack[moving].astype(np.float64)
    behind = (stack - diff)[moving].astype(np.float64)  # the scene, at each frame's exposure
    # grey frames stored as colour (a grey video, say) carry only the codec's chroma noise:
    # nothing a channel could gain from
    def chroma(c):
        return float(np.median(np.max(np.abs(c - c.mean(1, keepdims=True)), axis=1)))
    if max(chroma(jaw), chroma(behind)) < MIN_CHROMA:
        return None
    delta = jaw.mean(0) - behind.mean(0)
    spread = np.cov(jaw.T) + np.cov(behind.T) + np.diag(noise.astype(np.float64) ** 2)
    w = np.linalg.solve(spread, delta)
    gain = _fisher(w, delta, spread) / max(_fisher(GREY_BGR, delta, spread), 1e-12)
    if not np.isfinite(gain) or gain < min_gain:
        return None
    w = w / np.sum(np.abs(w))
    if w @ delta < 0:
        w = -w  # the jaw the brighter side (either is fine: edges of either polarity are found)
    return Channel(weights=w, offset=float(np.sum(np.abs(w[w < 0]))), gain=float(gain))


def to_float_rgb(image) -> np.ndarray:
    """A colour image's three channels on a 0–1 scale (float32, BGR order kept)."""
    a = np.asarray(image)
    if a.dtype == np.uint8:
        return np.multiply(a, np.float32(1 / 255), dtype=np.float32)
    if a.dtype == np.uint16:
        return np.multiply(a, np.float32(1 / 65535), dtype=np.float32)
    return a.astype(np.float32)


def to_channel(image, channel: Channel | None) -> tuple[np.ndarray, float]:
    """The frame as one 0–1 float32 channel and the value that means saturated.

    With ``channel`` None, or a grey frame, it is :func:`~jawgauge.vision.edges.to_float_image`
    (grey). A mixed channel has no single clipping value: its saturation is ``inf``.
    """
    a = np.asarray(image)
    if channel is None or a.ndim != 3 or a.shape[2] != 3:
        return to_float_image(a)
    out = to_float_rgb(a) @ channel.weights.astype(np.float32) + np.float32(channel.offset)
    return out.astype(np.float32, copy=False), float("inf")

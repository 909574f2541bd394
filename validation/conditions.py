"""The benchmark's conditions: scenes, sweeps and encodings, made reusable.

:func:`standard_conditions` lists them; :func:`render_condition` makes a
condition's frames, their lossless originals (for encoded conditions), the
truth table and the Cramér–Rao reference, caching what conditions share
(the JPEG and video conditions encode the clean condition's frames).

Examples
--------
>>> conds = standard_conditions(quick=True, fourccs=("mp4v",), photo=None)
>>> [c.name for c in conds][:3]
['clean', 'noisy', 'motion 1.5 deg']
>>> conds[0].scene.contrast_dn, len(conds[0].angles_deg)
(160.0, 20)
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .composite import composite_sweep, composite_sweep_bounds, load_photo
from .crb import SweepBound, sweep_bounds
from .lossy import jpeg_frames, video_roundtrip, writable_fourccs
from .polyrender import PSF, JawBar, PolyScene, TruthTable, disc, pole, rectangle, sweep, table_edge, truth_table

__all__ = ["Condition", "RenderedCondition", "standard_conditions", "render_condition", "clean_scene"]

#: sweeps start a little off whole degrees, so no frame has an edge exactly along a pixel axis
_OFFSET_DEG = 0.0123


@dataclass(frozen=True)
class Condition:
    """One benchmark condition.

    ``encoding``: None (lossless 8-bit), ``"jpeg95"``/``"jpeg85"``/``"jpeg75"``
    or a video FOURCC (``"mp4v"``, ``"avc1"``). ``photo``: path of a real
    photograph to composite the bar over (the scene's background is then
    unused). ``bound_samples``: angles at which the Cramér–Rao reference is
    computed.
    """

    name: str
    description: str
    scene: PolyScene
    angles_deg: tuple
    fps: float = 30.0
    motion_deg: float = 0.0
    encoding: str | None = None
    photo: str | None = None
    seed: int = 1
    bound_samples: int = 3

    def __post_init__(self):
        object.__setattr__(self, "angles_deg", tuple(float(a) for a in self.angles_deg))

    @property
    def source_key(self):
        """What the lossless frames depend on (conditions sharing it share frames)."""
        return (self.scene, self.angles_deg, self.fps, self.motion_deg, self.photo, self.seed)


@dataclass(frozen=True)
class RenderedCondition:
    condition: Condition
    frames: list = field(repr=False)
    lossless: list | None = field(repr=False)
    truth: TruthTable = field(repr=False)
    bound: SweepBound = field(repr=False)


def clean_scene(**changes) -> PolyScene:
    """The reference scene: 640x480, contrast 160 DN (210 on 50), read noise 2 DN plus shot
    noise, PSF of 1.2 px RMS (70 % of its variance a defocus disc), bar 300 px long,
    70 → 50 px wide (taper 1.9 deg), clevis radius 48 px, round tip."""
    base = PolyScene(size_px=(640, 480), bar=JawBar(300.0, 70.0, 50.0, 48.0, "round"), background_dn=210.0, bar_dn=50.0,
                     psf=PSF.from_rms(1.2), read_noise_dn=2.0, gain_dn_per_e=0.005)
    if "size_px" in changes and "pivot_px" not in changes:
        changes["pivot_px"] = None  # the default pivot of the new frame size
    return replace(base, **changes)


def _sweep(lo, hi, n):
    return tuple(np.linspace(lo, hi, n) + _OFFSET_DEG)


def standard_conditions(*, quick: bool = False, photo="auto", fourccs=None) -> tuple[Condition, ...]:
    """The benchmark's conditions (60 frames each; ``quick``: 20, motion blur 12, 1600x1200 8).

    ``photo``: a photograph for the composite condition; ``"auto"`` takes
    OpenCV's ``left02.jpg`` beside the repository if present; None leaves the
    condition out. ``fourccs``: video codecs to try (default: those of
    ``("mp4v", "avc1")`` this OpenCV can write).
    """
    n = 20 if quick else 60
    samples = 2 if quick else 4
    clean = clean_scene()
    sw = _sweep(-30.0, 30.0, n)
    w, h = clean.size_px
    conds = [
        Condition("clean", "640x480, contrast 160 DN, read noise 2 DN + shot, blur 1.2 px, +-30 deg", clean, sw, bound_samples=samples),
        Condition("noisy", "contrast 90 DN, read noise 6 DN, blur 1.8 px", clean_scene(background_dn=170.0, bar_dn=80.0, read_noise_dn=6.0, psf=PSF.from_rms(1.8)),
                  sw, seed=2, bound_samples=samples),
        Condition("motion 1.5 deg", "the jaw turns 1.5 deg during each exposure (truth: mid-exposure)", clean,
                  _sweep(-30.0, 30.0, 12 if quick else n), motion_deg=1.5, seed=3, bound_samples=1 if quick else 3),
        Condition("1600x1200", "1600x1200, bar 750 px (all lengths x2.5), blur 1.2 px", clean_scene(size_px=(1600, 1200), bar=clean.bar.scaled(2.5)),
                  _sweep(-10.0, 10.0, 8) if quick else _sweep(-30.0, 30.0, 30), seed=4, bound_samples=1 if quick else 3),
        Condition("light+vignette+texture", "textured background (6 % RMS), light gradient +-15 %, vignetting 18 %, background 190 DN",
                  clean_scene(background_dn=190.0, texture=0.06, texture_seed=5, light_gradient=0.15, vignetting=0.18), sw, seed=5, bound_samples=samples),
    ]
    for q in (95, 85, 75):
        conds.append(Condition(f"jpeg q{q}", f"the clean frames as JPEG, quality {q}", clean, sw, encoding=f"jpeg{q}", bound_samples=samples))
    for cc in writable_fourccs() if fourccs is None else fourccs:
        conds.append(Condition(f"video {cc}", f"the clean frames through a {cc} video (cv2.VideoWriter / VideoCapture)", clean, sw, encoding=cc,
                               bound_samples=samples))
    if photo == "auto":
        from .chessboard import chessboard_folder

        folder = chessboard_folder()
        photo = str(folder / "left02.jpg") if folder is not None else None
    if photo is not None:
        conds.append(Condition("composite over photo", "the bar (40 DN, read noise 2 DN) over OpenCV's chessboard photo left02.jpg",
                               clean_scene(bar_dn=40.0), sw, photo=str(photo), seed=6, bound_samples=samples))
    distractors = (
        table_edge((w, h), 440.0, 15.0, angle_deg=2.0),  # across the frame, contrast 195 DN
        rectangle("servo body", (72.0, 240.0), (110.0, 380.0), 15.0),
        pole((w, h), 575.0, 6.0, 20.0, angle_deg=88.0),
    )
    conds += [
        Condition("static distractors", "a table edge (640 px, 195 DN), a servo body (380 px sides) and a pole, longer and stronger than the jaw's edges",
                  clean_scene(shapes=distractors), sw, seed=7, bound_samples=samples),
        Condition("dark object behind", "a round 15 DN object (r 80 px) behind the middle of the jaw: along the edge the contrast flips sign "
                  "(+160 -> -35 DN)", clean_scene(shapes=(disc("object", (380.0, 240.0), 80.0, 15.0),)), sw, seed=8, bound_samples=samples),
        Condition("bright object behind", "background 120 DN, a round 245 DN object (r 80 px) behind the middle of the jaw: along the edge the "
                  "contrast grows from 70 to 195 DN", clean_scene(background_dn=120.0, shapes=(disc("object", (380.0, 240.0), 80.0, 245.0),)),
                  sw, seed=9, bound_samples=samples),
        Condition("sweep 0-180 deg", "pivot low in the frame, bar 260 px, swept 0 -> 180 deg (past 90; the baselines pick the lower edge on "
                  "screen in each frame, so past 90 deg they measure the other physical edge, 2 x taper = 3.8 deg away)",
                  clean_scene(pivot_px=(320.0, 400.0), bar=JawBar(260.0, 70.0, 50.0, 48.0, "round")), _sweep(0.0, 180.0, n), seed=10,
                  bound_samples=samples),
    ]
    return tuple(conds)


def _lossless(cond: Condition):
    if cond.photo is not None:
        photo = load_photo(cond.photo, size_px=cond.scene.size_px)
        return list(composite_sweep(photo, cond.scene, cond.angles_deg, fps=cond.fps, motion_deg=cond.motion_deg, seed=cond.seed))
    return list(sweep(cond.scene, cond.angles_deg, fps=cond.fps, motion_deg=cond.motion_deg, seed=cond.seed))


def _bound(cond: Condition) -> SweepBound:
    if cond.photo is not None:
        photo = load_photo(cond.photo, size_px=cond.scene.size_px)
        return composite_sweep_bounds(photo, cond.scene, cond.angles_deg, motion_deg=cond.motion_deg, samples=cond.bound_samples)
    return sweep_bounds(cond.scene, cond.angles_deg, motion_deg=cond.motion_deg, samples=cond.bound_samples)


def render_condition(cond: Condition, cache: dict | None = None) -> RenderedCondition:
    """Frames (encoded if the condition says so), lossless originals, truth and bound.

    ``cache`` (a dict the caller keeps) shares the lossless frames and the
    bound between conditions with the same :attr:`Condition.source_key`.
    """
    cache = {} if cache is None else cache
    key = cond.source_key
    if ("frames", key) not in cache:
        cache[("frames", key)] = _lossless(cond)
    bkey = ("bound", key, cond.bound_samples)
    if bkey not in cache:
        cache[bkey] = _bound(cond)
    frames = cache[("frames", key)]
    lossless = None
    if cond.encoding is not None:
        lossless = frames
        if cond.encoding.startswith("jpeg"):
            frames = list(jpeg_frames(frames, int(cond.encoding[4:])))
        else:
            frames = video_roundtrip(frames, cond.encoding, fps=cond.fps)
    truth = truth_table(cond.scene, cond.angles_deg, fps=cond.fps, motion_deg=cond.motion_deg)
    return RenderedCondition(cond, frames, lossless, truth, cache[bkey])

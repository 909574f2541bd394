"""The front door's ``simulate``: control's plant + vision's synthetic camera → a recording.

The plant runs on the 1 kHz drive clock; the camera runs on its own clock
(offset, drift, jitter, dropped frames) and renders the jaw angle that an
external observer sees (the ``time_delay`` effect applied) over each exposure.

Examples
--------
>>> import tempfile, pathlib
>>> out = pathlib.Path(tempfile.mkdtemp()) / "rec"
>>> rec, timing = simulate_recording(out, SimulationSpec(duration_s=1.0, video=False))
>>> rec.drive.rate_hz, rec.jaw is not None, rec.frames is None
(1000.0, True, True)
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from ..clock import CLOCK_MODEL, ClockModel
from ..control.effects import Effect, delay_signal, parse_effect
from ..control.plant import DRIFT_FIELDS, PlantConfig, PlantResult, replay_plant, simulate_plant
from ..control.profiles import PROFILES, motion_profile
from ..frames import write_image_folder, write_video
from ..io import InputError
from ..recording import DriveStream, FramesStream, JawStream, Recording, TruthStream, load_recording, write_recording
from ..report import JsonReport, Unpacks
from ..vision.camera import CameraModel
from ..vision.render import CameraClock, RenderConfig, camera_timestamps, render_frames

__all__ = ["resimulate", "replay_gap", "simulate_like", "Simulation", "Replay", "Resimulation", "SimulationSpec", "SimulationTiming", "simulate_recording", "simulate_streams", "add_camera", "observed_jaw_deg", "true_clock", "render_config_for"]

_VIDEO = {"png": None, "mkv": ("video.mkv", "FFV1"), "mp4": ("video.mp4", "mp4v")}


@dataclass(frozen=True)
class SimulationSpec:
    """What to simulate. ``effects=None`` is the seed instrument; a tuple is the clean instrument plus those effects."""

    profile: str = "sine"
    duration_s: float = 20.0
    seed: int = 0
    effects: tuple | None = None
    camera_fps: float = 20.0
    video: bool = True
    video_format: str = "png"
    image_size: tuple[int, int] = (640, 480)
    exposure_s: float = 0.005
    blur_px: float = 0.8
    bit_depth: int = 8
    clock_offset_s: float = 0.0123
    clock_drift_ppm: float = 35.0
    clock_jitter_s: float = 50e-6
    drop_probability: float = 0.01
    trigger: bool = False
    jaw_noise_deg: float = 0.01
    amplitude_deg: float = 30.0
    frequency_hz: float = 0.47
    #: ``(field, value)`` pairs of :data:`~jawgauge.control.plant.DRIFT_FIELDS`: a play that drifts during the run
    play_drift: tuple = ()
    #: log the drive's torque on the drum as drive.csv ``spindle_torque_Nm`` (off by default: ``train`` takes its
    #: load from a torque present in every run, and the compensator works from the current)
    drive_torque: bool = False
    #: 1-σ white noise of that torque sensor, jaw-equivalent N·m
    torque_noise_Nm: float = 1e-3

    def __post_init__(self):
        if self.profile not in PROFILES:
            raise InputError(None, f"unknown profile {self.profile!r}", f"use one of {', '.join(PROFILES)}")
        if not (self.duration_s > 0 and np.isfinite(self.duration_s)):
            raise InputError(None, f"duration {self.duration_s!r} s is not positive", "give --duration in seconds, e.g. 20")
        if self.video and not (self.camera_fps > 0):
            raise InputError(None, f"camera rate {self.camera_fps!r} fps is not positive", "give --camera-fps, e.g. 20")
        if self.video_format not in _VIDEO:
            raise InputError(None, f"unknown video format {self.video_format!r}", "use png, mkv or mp4")
        if self.effects is not None:
            object.__setattr__(self, "effects", tuple(e if isinstance(e, Effect) else parse_effect(str(e)) for e in self.effects))
        object.__setattr__(self, "play_drift", tuple((str(k), float(v)) for k, v in self.play_drift))
        for name, value in self.play_drift:
            if name not in DRIFT_FIELDS:
                raise InputError(None, f"unknown --play-drift field {name!r}", f"use one of {', '.join(DRIFT_FIELDS)}, e.g. clearance_growth_per_s=0.015")
            if not math.isfinite(value) or (value < 0 and name not in ("clearance_growth_per_s", "clearance_load_per_Nm")):
                raise InputError(None, f"--play-drift {name}={value:g} is not a usable value", "give a finite number (frequencies, amplitudes and times >= 0)")
        if not (self.torque_noise_Nm >= 0 and math.isfinite(self.torque_noise_Nm)):
            raise InputError(None, f"torque noise {self.torque_noise_Nm!r} N*m is not >= 0", "give a finite torque_noise_Nm >= 0")

    def plant_config(self) -> PlantConfig:
        base = PlantConfig.seed_instrument() if self.effects is None else PlantConfig.clean(effects=tuple(e for e in self.effects if e.name != "none"))
        return dataclasses.replace(base, **dict(self.play_drift)) if self.play_drift else base

    def camera_clock(self) -> CameraClock:
        return CameraClock(
            rate_hz=self.camera_fps,
            offset_s=self.clock_offset_s,
            drift_ppm=self.clock_drift_ppm,
            jitter_s=self.clock_jitter_s,
            drop_probability=self.drop_probability,
            exposure_s=self.exposure_s,
        )

    @classmethod
    def from_dict(cls, d: dict) -> "SimulationSpec":
        """Rebuild from :meth:`to_dict` (meta.json's ``simulation``); unknown keys are an error."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise InputError(None, f"unknown simulation settings {unknown}", f"use only {sorted(names)}")
        d = dict(d)
        if "image_size" in d:
            d["image_size"] = tuple(d["image_size"])
        if d.get("effects") is not None:
            d["effects"] = tuple(d["effects"])
        return cls(**d)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["effects"] = None if self.effects is None else [str(e) for e in self.effects]
        d["image_size"] = list(self.image_size)
        if not self.drive_torque:
            # a run without the torque writes the meta.json it wrote before the option existed (the shipped sample)
            del d["drive_torque"], d["torque_noise_Nm"]
        return d


@dataclass(frozen=True)
class SimulationTiming:
    """Wall-clock seconds of each part of a simulation."""

    plant_s: float
    camera_s: float
    write_s: float

    @property
    def total_s(self) -> float:
        return self.plant_s + self.camera_s + self.write_s


@dataclass(frozen=True, eq=False)
class Simulation(Unpacks):
    """A simulated recording as loaded back from its folder, and the time each part took.

    It unpacks as ``(recording, timing)``, the pair the step returned before it had a type.

    Examples
    --------
    >>> s = Simulation(None, SimulationTiming(1.0, 2.0, 0.5))
    >>> rec, timing = s
    >>> s.timing.total_s
    3.5
    """

    recording: Recording
    timing: SimulationTiming


@dataclass(frozen=True, eq=False)
class Replay(JsonReport):
    """What a re-simulation did, read as ``meta.json``'s ``replay`` (docs/recording.md, docs/diagnosis.md): ``like``, ``model``,
    ``effects``, ``notes``, ``drive`` and, when the run holds enough cycles, ``gap_before`` / ``gap_after`` / ``shrink``."""


@dataclass(frozen=True, eq=False)
class Resimulation(Unpacks):
    """The re-simulated recording (:func:`simulate_like`) and its :class:`Replay`; unpacks as ``(recording, replay)``."""

    recording: Recording
    replay: Replay


def render_config_for(spec: SimulationSpec) -> RenderConfig:
    """The synthetic camera of a simulation: an ideal pinhole looking straight at the joint plane."""
    return RenderConfig(
        camera=CameraModel.ideal(image_size=tuple(spec.image_size)),
        bit_depth=spec.bit_depth,
        blur_px=spec.blur_px,
        exposure_s=spec.exposure_s,
    )


def simulate_streams(spec: SimulationSpec) -> tuple[PlantResult, Recording]:
    """Run the plant and build the drive, truth (and, without video, jaw) streams."""
    rng = np.random.default_rng(spec.seed)
    plant_rng, jaw_rng = rng.spawn(2)
    t, expected = motion_profile(spec.profile, duration_s=spec.duration_s, amplitude_deg=spec.amplitude_deg, frequency_hz=spec.frequency_hz)
    config = spec.plant_config()
    res = simulate_plant(t, expected, config, rng=plant_rng)
    # the drive's torque sensor on the drum: the plant's cable moment plus white noise, from a third child so
    # that the plant's and the jaw sensor's draws (and so every other column) stay as they were
    torque = None
    if spec.drive_torque:
        torque_rng = rng.spawn(1)[0]
        torque = res.cable_torque_Nm + (torque_rng.normal(0.0, spec.torque_noise_Nm, len(t)) if spec.torque_noise_Nm > 0 else 0.0)
    drive = DriveStream(**res.drive_columns(), spindle_torque_Nm=torque)
    truth = TruthStream(**res.truth_columns())
    jaw = None
    if not spec.video:
        # an ideal external angle sensor (as the jaw encoder of a bench): what the
        # observer sees (time_delay applied) plus white noise of jaw_noise_deg
        noise = jaw_rng.normal(0.0, spec.jaw_noise_deg, len(t)) if spec.jaw_noise_deg > 0 else 0.0
        jaw = JawStream(t_s=t, jaw_angle_deg=res.jaw_measured_deg + noise, sigma_deg=np.full(len(t), spec.jaw_noise_deg))
    meta = {
        "generator": f"jawgauge {__version__} simulate",
        "synthetic": True,
        "notes": "Synthetic recording: drive on the 1 kHz drive clock, frames on the camera clock; truth.csv holds the true jaw angle and stage.",
        "rates_hz": {"drive": float(config.rate_hz), **({"camera": spec.camera_fps} if spec.video else {})},
        **({"drive_torque": ("drive.csv spindle_torque_Nm: the plant's cable moment on the drum (jaw-equivalent N*m, > 0 pulling it "
                             "back) plus white noise of simulation.torque_noise_Nm")} if spec.drive_torque else {}),
        "simulation": spec.to_dict(),
        "instrument": "seed" if spec.effects is None else "clean",
        "effects": [str(e) for e in config.effects],
        "true_parameters": {"plant": config.to_dict(), "effective": config.effective_parameters()},
    }
    if not spec.video:
        meta["jaw_source"] = f"ideal external angle sensor, white noise {spec.jaw_noise_deg} deg (1-sigma), time_delay effect applied"
    return res, Recording(meta=meta, drive=drive, truth=truth, jaw=jaw)


def simulate_recording(out, spec: SimulationSpec = SimulationSpec(), *, overwrite: bool = False) -> Simulation:
    """Simulate ``spec`` into the recording folder ``out``, whole or not at all.

    Returns
    -------
    Simulation
        The recording as loaded back from ``out`` and the time each part took.
    """
    out = Path(out)
    if out.exists() and not overwrite:
        raise InputError(out, "the output folder already exists", "choose a new output path or remove the folder first")
    t0 = time.perf_counter()
    _, rec = simulate_streams(spec)
    plant_s = time.perf_counter() - t0
    if spec.video:
        filmed = add_camera(rec, out, spec, overwrite=overwrite)
        return dataclasses.replace(filmed, timing=dataclasses.replace(filmed.timing, plant_s=plant_s))
    tw = time.perf_counter()
    write_recording(out, rec, overwrite=overwrite)
    return Simulation(load_recording(out), SimulationTiming(plant_s=plant_s, camera_s=0.0, write_s=time.perf_counter() - tw))


def observed_jaw_deg(rec: Recording) -> np.ndarray:
    """The jaw angle an external observer sees: the truth, late by the ``time_delay`` effect if the instrument has one."""
    plant = rec.meta.get("true_parameters", {}).get("plant", {})
    delay = sum(e.get("delay_s", 0.0) for e in plant.get("effects", []) if e.get("effect") == "time_delay")
    return delay_signal(rec.truth.t_s, rec.truth.jaw_angle_deg, delay)


def true_clock(rec: Recording) -> ClockModel:
    """The true camera → drive clock of a simulated recording with frames (from its meta.json)."""
    cam = rec.meta["camera"]
    return ClockModel(cam["true_offset_s"], cam["true_drift_ppm"])


def add_camera(rec: Recording, out, spec: SimulationSpec, *, overwrite: bool = False) -> Simulation:
    """Film a simulated recording with the synthetic camera of ``spec`` into ``out``.

    ``rec`` needs its truth stream (a simulated recording). The frames show
    :func:`observed_jaw_deg` over each exposure on the camera clock of
    ``spec``; a ``jaw.csv`` of ``rec`` is left out, because the camera takes
    the place of the ideal angle sensor.
    """
    if rec.truth is None:
        raise InputError(rec.path, "the recording has no truth.csv to film", "use a recording made by `jawgauge simulate`")
    clock = spec.camera_clock()
    cam_rng, noise_rng = np.random.default_rng([spec.seed, 1]).spawn(2)
    duration_s = float(rec.drive.t_s[-1] - rec.drive.t_s[0])
    numbers, t_cam, t_drive = camera_timestamps(duration_s, clock, cam_rng)
    t_drive = t_drive + rec.drive.t_s[0]
    cfg = render_config_for(spec)
    frames = FramesStream(frame=numbers, t_s=t_cam, exposure_s=np.full(len(numbers), spec.exposure_s), image_dir=Path("frames"))
    meta = {
        **rec.meta,
        "rates_hz": {**rec.meta.get("rates_hz", {}), "camera": spec.camera_fps},
        "camera": {
            "render": cfg.to_dict(),
            "clock": dataclasses.asdict(clock),
            "sync_model": CLOCK_MODEL,
            "true_offset_s": clock.offset_s + float(rec.drive.t_s[0]),
            "true_drift_ppm": clock.drift_ppm,
            "cramer_rao_sigma_deg": {e: cfg.cramer_rao_sigma_deg(e) for e in ("lower", "upper")},
            "video_format": spec.video_format,
        },
    }
    meta.pop("jaw_source", None)
    drive = rec.drive
    if spec.trigger:
        drive = dataclasses.replace(drive, trigger=_trigger_column(drive.t_s, t_drive, spec.exposure_s))
    filmed = rec.replace(frames=frames, meta=meta, drive=drive, jaw=None)
    observed = observed_jaw_deg(rec)
    timings = {"camera_s": 0.0}

    def frame_writer(folder: Path):
        tc = time.perf_counter()
        it = render_frames(t_drive, (rec.truth.t_s, observed), cfg, noise_rng)
        if _VIDEO[spec.video_format] is None:
            write_image_folder(folder / "frames", it, numbers)
        else:
            name, codec = _VIDEO[spec.video_format]
            write_video(folder / name, it, spec.camera_fps, codec=codec, total=len(numbers))
        timings["camera_s"] = time.perf_counter() - tc

    tw = time.perf_counter()
    write_recording(out, filmed, overwrite=overwrite, frame_writer=frame_writer)
    write_s = time.perf_counter() - tw - timings["camera_s"]
    return Simulation(load_recording(out), SimulationTiming(plant_s=0.0, camera_s=timings["camera_s"], write_s=write_s))


def _trigger_column(t_drive_s: np.ndarray, frame_mid_drive_s: np.ndarray, exposure_s: float) -> np.ndarray:
    """1 on the drive tick at which each exposure starts (a hardware trigger line), else 0."""
    trig = np.zeros(len(t_drive_s), dtype=np.int64)
    starts = frame_mid_drive_s - exposure_s / 2
    idx = np.searchsorted(t_drive_s, starts)
    trig[idx[(idx >= 0) & (idx < len(trig))]] = 1
    return trig


# ------------------------------------------------------------------ simulate --like RECORDING
def resimulate(recording, model=None, *, seed: int = 0) -> tuple[PlantResult, list]:
    """Replay a recording's motor angle through the plant with a diagnosis' effects.

    The plant is the clean instrument (the diagnosis' ``rigid`` baseline)
    plus the effects of ``model`` mapped onto its own parameters
    (:func:`~jawgauge.calibration.discrepancy.plant_effects`); without a model it is the
    nominal simulator (the clean instrument alone). The motor follows the
    recorded angle exactly (:func:`~jawgauge.control.plant.replay_plant`): a
    real rig's drive is not the simulated PID, so imposing its motion is what
    makes the jaws comparable.

    Returns
    -------
    (PlantResult, notes)
    """
    from ..calibration.discrepancy import plant_effects

    rec = recording if isinstance(recording, Recording) else load_recording(recording)
    effects, overrides, notes = plant_effects(model) if model is not None else ((), {}, [])
    dr = rec.drive
    rate = float(dr.rate_hz)
    cfg = dataclasses.replace(PlantConfig.clean(effects=effects), rate_hz=rate, **overrides)
    t = dr.t_s[0] + np.arange(len(dr.t_s)) / rate  # the drive clock, made exactly uniform
    motor = np.interp(t, dr.t_s, dr.motor_angle_deg)
    if np.max(np.abs(t - dr.t_s)) > 0.5 / rate:
        notes.append("the drive clock is not uniform: the motor angle was interpolated onto a uniform clock")
    return replay_plant(t, motor, cfg, rng=np.random.default_rng(seed), expected_deg=np.interp(t, dr.t_s, dr.command_deg)), notes


def replay_gap(recording, result: PlantResult) -> dict | None:
    """RMS angle gap between a re-simulated jaw and the recording's measured one.

    On the diagnosis' held-out cycles (every other motion cycle,
    :func:`~jawgauge.calibration.discrepancy.prepare_data`), after removing the
    mean difference on the other (fitting) cycles, as the diagnosis fits its
    offset (the jaw sensor's zero is arbitrary), in degrees. None when the
    recording holds too few motion cycles to split into fitting and held-out ones.
    """
    from ..calibration.discrepancy import prepare_data

    rec = recording if isinstance(recording, Recording) else load_recording(recording)
    if rec.jaw is None:
        raise InputError(rec.path, "the recording has no jaw.csv to compare the re-simulated jaw with",
                         "run `jawgauge measure` and `jawgauge sync` on it first")
    dr = rec.drive
    d = prepare_data(dr.t_s, dr.motor_angle_deg, dr.motor_current_A, rec.jaw.t_s, rec.jaw.jaw_angle_deg)
    m = d.jaw_test
    if not m.any() or not d.jaw_train.any():
        return None
    diff = d.jaw_deg - np.interp(d.jaw_t_s, result.t_s, result.jaw_measured_deg)
    diff = diff - float(np.mean(diff[d.jaw_train]))
    return {"angle_rms_deg": float(np.sqrt(np.mean(diff[m] ** 2))), "samples": int(m.sum()), "cycles": "held out (odd motion cycles)"}


def simulate_like(out, recording, model=None, *, model_source=None, seed: int = 0, overwrite: bool = False) -> Resimulation:
    """``jawgauge simulate OUT --like RECORDING [--model diagnosis.json]``: the re-simulated run as a recording.

    ``out`` holds the replayed drive (the recorded motor angle, the plant's
    current), the plant's truth and an ideal jaw sensor (``jaw.csv``, the
    ``time_delay`` effect applied). ``meta.json``'s ``replay`` says the source,
    the plant's effects and the angle gap to the measured jaw before (the
    nominal simulator) and after (with the diagnosis' effects).
    """
    rec = recording if isinstance(recording, Recording) else load_recording(recording)
    out = Path(out)
    if out.exists() and not overwrite:
        raise InputError(out, "the output folder already exists", "choose a new output path or remove the folder first")
    nominal, _ = resimulate(rec, None, seed=seed)
    res, notes = resimulate(rec, model, seed=seed) if model is not None else (nominal, [])
    replay = {"like": str(rec.path) if rec.path else None, "model": str(model_source) if model_source else None,
              "effects": [str(e) for e in res.config.effects], "notes": notes,
              "drive": "the recorded motor angle imposed (ideal position drive); the current is the plant's inverse dynamics"}
    before = replay_gap(rec, nominal) if rec.jaw is not None else None
    if rec.jaw is not None and before is None:
        notes.append("the recording holds too few motion cycles to hold some out: no angle gap to the measured jaw")
    if before is not None:
        replay["gap_before"] = before
        replay["gap_after"] = replay_gap(rec, res)
        b, a = replay["gap_before"]["angle_rms_deg"], replay["gap_after"]["angle_rms_deg"]
        replay["shrink"] = 1.0 - a / b if b > 0 else None
    meta = {
        "generator": f"jawgauge {__version__} simulate --like",
        "synthetic": True,
        "notes": "Re-simulated run: a recording's motor angle replayed through the plant with the effects a diagnosis found.",
        "rates_hz": {"drive": float(res.config.rate_hz)},
        "instrument": "clean",
        "effects": replay["effects"],
        "true_parameters": {"plant": res.config.to_dict(), "effective": res.config.effective_parameters()},
        "jaw_source": "ideal external angle sensor of the re-simulated jaw (time_delay effect applied), no noise",
        "replay": replay,
    }
    streams = Recording(meta=meta, drive=DriveStream(**res.drive_columns()), truth=TruthStream(**res.truth_columns()), jaw=JawStream(**res.jaw_columns()))
    write_recording(out, streams, overwrite=overwrite)
    return Resimulation(load_recording(out), Replay(replay))

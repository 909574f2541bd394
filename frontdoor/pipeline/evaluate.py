"""Evaluate the compensators in closed loop: the ``jawgauge evaluate`` step.

For each motion profile and compensator (``none``, ``svm``, ``oracle``,
``inverse``, :mod:`jawgauge.control.compensate`) the simulated instrument
(:mod:`jawgauge.control.plant`) runs in closed loop with the compensator at
1 kHz; θa is then obtained **through the vision pipeline** (frames of the jaw
trajectory rendered at the camera rate by :mod:`jawgauge.vision.render`,
measured by :mod:`jawgauge.vision.measure`) or from the simulator's truth, and
compared with θe cycle by cycle (:mod:`jawgauge.control.evaluate`). Beside the
step: its writers (``cycles.csv``, ``evaluation.json``), its per-cycle error
plot and its Rerun logging.

Runs made on a rig (:func:`run_recorded_evaluation`) have no instrument to
run: their θe (``expected_deg``, else ``command_deg``) is compared with their
measured jaw angle (``jaw.csv``, or their frames measured and synced first),
cut into the same cycles, with ERR against an uncompensated baseline run.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr

from ..control.compensate import COMPENSATORS, CompensatorConfig, make_compensator
from ..control.evaluate import cycle_bounds, cycle_errors, error_reduction
from ..control.plant import PlantConfig, simulate_plant
from ..control.profiles import PROFILES, motion_profile
from ..control.stage import StageModel
from ..io import InputError, atomic_directory, atomic_write_bytes, write_csv, write_json
from ..progress import progress
from ..recording import JAW_FILE, SYNC_FILE, Recording, load_recording
from ..report import JsonReport
from ..rerun_log import (
    CONTROL_COMPENSATION,
    EVAL_CYCLE_ERROR,
    as_series,
    as_times,
    check_name,
    log_drive,
    log_jaw_angle,
    log_recording,
    log_stage,
    log_truth,
    path_safe,
    run_logger,
)
from .figures import png_bytes, pyplot
from .train import train_simulated

__all__ = [
    "ClosedLoopConfig",
    "Evaluation",
    "RecordedEvaluation",
    "closed_loop_config",
    "plant_from_recording",
    "evaluate_closed_loop",
    "evaluation_columns",
    "write_evaluation",
    "plot_cycle_errors",
    "EVALUATION_MODES",
    "evaluation_mode",
    "run_closed_loop_evaluation",
    "log_cycle_errors",
    "log_cycle_error_series",
    "log_recorded_cycle_error",
    "log_compensation",
    "RecordedRun",
    "recorded_run",
    "recorded_cycle_errors",
    "lag_mae_shift",
    "evaluate_recorded",
    "recorded_columns",
    "measured_by_words",
    "plot_recorded_cycles",
    "run_recorded_evaluation",
]


def plant_from_recording(recording) -> PlantConfig:
    """The simulated instrument a synthetic recording names (``meta.json``'s ``true_parameters.plant``).

    Raises
    ------
    InputError
        For a recording that names none (a real rig's): a closed loop cannot be run on recorded data.
    """
    rec = recording if isinstance(recording, Recording) else load_recording(recording)
    params = rec.meta.get("true_parameters", {}).get("plant")
    if params is None:
        raise InputError(
            Path(rec.path) / "meta.json",
            "the recording names no simulated instrument (true_parameters.plant): a closed loop cannot be run on recorded data",
            "train on it with `jawgauge train RECORDING --out M`, then evaluate with `jawgauge evaluate --simulate --model M --out DIR`",
        )
    return PlantConfig.from_dict(params)


def _run_closed_loop(t, e, cfg, controller, seed, oracle=False):
    """Run the plant with ``controller``; the oracle must have been shown the true stage.

    ``simulate_plant`` reports the true stage after each tick to a controller
    that has ``observe_truth(k, stage)``; the oracle uses it one tick late.
    """
    r = simulate_plant(t, e, cfg, rng=np.random.default_rng(seed), controller=controller)
    if oracle and controller.truths_seen == 0:
        raise RuntimeError("simulate_plant did not report the true stage (controller.observe_truth): the oracle cannot run")
    return r


def _vision_theta(t_s, jaw_deg, *, camera_fps, seed):
    """θa through the vision pipeline: render frames of the jaw at the camera rate, measure them."""
    from ..vision.measure import MeasureConfig, measure_frames
    from ..vision.render import CameraClock, RenderConfig, camera_timestamps, render_frames

    clock = CameraClock(rate_hz=camera_fps, exposure_s=min(0.002, 0.5 / camera_fps))
    duration = float(t_s[-1] - t_s[0])
    _, _, t_drive = camera_timestamps(duration, clock, rng=np.random.default_rng(seed))
    # a reference frame of the jaw at rest at the start (its zero, as an
    # experimenter takes one before the motion), then the run's frames
    t_drive = np.concatenate([[0.0], t_drive]) + float(t_s[0])
    n = np.arange(len(t_drive))
    frames = render_frames(t_drive, (np.asarray(t_s), np.asarray(jaw_deg)), RenderConfig(exposure_s=clock.exposure_s), rng=np.random.default_rng(seed + 1))
    items = ((int(k), float(td), img) for k, td, img in zip(n, t_drive, frames))
    # tracked frame to frame: the tracker now keeps (or re-acquires) the jaw
    # through its jumps after a dwell in the play; on the seed's sine the
    # angles agree with measuring every frame afresh to 0.0005 deg, all frames
    # ok, in 0.6x the time (issue 24). The lower edge is the one the seed
    # measures (Fig. 13b)
    res = measure_frames(items, MeasureConfig(edge="lower"), total=len(n))
    # θ is relative to the reference frame: the jaw starts at rest at 0°
    # (θe(0) = 0, the motor inside the play)
    if not res.ok[0]:
        raise RuntimeError("the vision pipeline found no edge in the reference frame of the jaw at rest")
    theta = np.asarray(res.theta_deg, dtype=float) + float(jaw_deg[0])
    truth = np.interp(res.time_s, t_s, jaw_deg)
    ok = res.ok & np.isfinite(theta)
    return res.time_s, theta, ok, truth


@dataclass(frozen=True)
class ClosedLoopConfig:
    """What a closed-loop evaluation runs (:func:`evaluate_closed_loop`).

    Parameters
    ----------
    profiles : motion profiles (:data:`~jawgauge.control.profiles.PROFILES`);
        the first is the headline (the seed's θe = 30·sin(2π·0.47 t) for ``"sine"``).
    cycles : cycles per run (the first ``warmup_cycles`` are not in ``overall``).
    frequency_hz, amplitude_deg : the profiles' frequency and amplitude.
    seed : seed of the plant's noise, the camera and a training made here.
    measured_by : ``"vision"`` (rendered frames measured by the vision
        pipeline, at ``camera_fps``) or ``"truth"`` (the simulator's jaw angle
        at 1 kHz).
    plant_config : the instrument; default the seed instrument.
    compensators : which of :data:`~jawgauge.control.compensate.COMPENSATORS` to run.
    compensator_config : parameters of the Eq. 14 law.
    inverse_width_deg : play width for the classic inverse; default the width
        identified from the training data's labels (``model.info``).
    train_kwargs : for :func:`~jawgauge.pipeline.train.train_simulated` when no model is given.
    """

    profiles: tuple = ("sine",)
    cycles: int = 11
    frequency_hz: float = 0.47
    amplitude_deg: float = 30.0
    seed: int = 0
    measured_by: str = "vision"
    camera_fps: float = 50.0
    plant_config: PlantConfig | None = None
    compensators: tuple = COMPENSATORS
    compensator_config: CompensatorConfig | None = None
    inverse_width_deg: float | None = None
    warmup_cycles: int = 1
    train_kwargs: dict | None = None

    def __post_init__(self):
        object.__setattr__(self, "profiles", tuple(self.profiles))
        object.__setattr__(self, "compensators", tuple(self.compensators))
        if self.measured_by not in ("vision", "truth"):
            raise ValueError("measured_by must be 'vision' or 'truth'")
        unknown = [p for p in self.profiles if p not in PROFILES]
        if unknown:
            raise ValueError(f"unknown profiles {unknown}; use {PROFILES}")

    @property
    def needs_model(self) -> bool:
        """A model is needed for the svm compensator, or for the inverse's play width when none is given."""
        return "svm" in self.compensators or self.inverse_width_deg is None


@dataclass(frozen=True, eq=False)
class Evaluation(JsonReport):
    """The closed loop's result: reads as (and :meth:`to_json` writes) ``evaluation.json`` (docs/evaluation.md)."""

    @property
    def headline(self) -> dict:
        """The headline (first) profile's entry: per compensator, its cycles, stage agreement and plays."""
        return self.report["profiles"][self.report["profile"]]

    def overall(self, compensator: str) -> dict:
        """``{"mae_deg": overall MAE, "err": error reduction}`` of one compensator on the headline profile."""
        return {"mae_deg": self.report[compensator]["mae_deg"]["overall"], "err": self.report[compensator]["err"]}


@dataclass(frozen=True, eq=False)
class RecordedEvaluation(JsonReport):
    """Recorded runs' result: reads as (and :meth:`to_json` writes) ``evaluation.json`` of recorded runs (docs/evaluation.md)."""


def closed_loop_config(*, profiles=("sine",), cycles: int | None = None, seed: int = 0, measured_by: str | None = None, camera_fps: float | None = None,
                       warmup_cycles: int | None = None, **more) -> ClosedLoopConfig:
    """A :class:`ClosedLoopConfig` from a command's options, checked: an :class:`InputError` names the option and the fix.

    An option left at None takes :class:`ClosedLoopConfig`'s default (a
    command can then tell an option given from one left out).

    Examples
    --------
    >>> closed_loop_config(profiles=["uniform"], cycles=3).profiles
    ('uniform',)
    >>> closed_loop_config(cycles=1)
    Traceback (most recent call last):
    ...
    jawgauge.io.InputError: <input>: --cycles must be at least 2 (the first is warm-up). Fix: give --cycles 11 (the seed's experiment has about 10)
    """
    given = {"cycles": cycles, "measured_by": measured_by, "camera_fps": camera_fps, "warmup_cycles": warmup_cycles}
    opts = {k: getattr(ClosedLoopConfig, k) if v is None else v for k, v in given.items()}
    warmup = opts["warmup_cycles"]
    if warmup < 0:
        raise InputError(None, "--warmup-cycles is negative", "give 0 or more")
    if opts["cycles"] < warmup + 1:
        first = "the first is" if warmup == 1 else f"the first {warmup} are"
        raise InputError(None, f"--cycles must be at least {warmup + 1} ({first} warm-up)", "give --cycles 11 (the seed's experiment has about 10)")
    if not (opts["camera_fps"] > 0):
        raise InputError(None, "--camera-fps must be positive", "give e.g. --camera-fps 50")
    unknown = [p for p in profiles if p not in PROFILES]
    if unknown:
        raise InputError(None, f"unknown --profile {', '.join(map(repr, unknown))}", f"choose from {', '.join(PROFILES)}")
    return ClosedLoopConfig(profiles=tuple(profiles), seed=seed, **opts, **more)


def evaluate_closed_loop(model: StageModel | None = None, config: ClosedLoopConfig = ClosedLoopConfig(), *, log=None, run_log=None) -> Evaluation:
    """Closed-loop evaluation of the compensators on the simulated instrument.

    Parameters
    ----------
    model : trained :class:`StageModel`; None trains one first on separate
        simulated runs (:func:`~jawgauge.pipeline.train.train_simulated`) when
        the configuration needs one.
    config : :class:`ClosedLoopConfig`.
    log : callable, optional
        Takes a line of progress text.
    run_log : jawgauge.rerun_log.RunLog, optional
        Logs the headline profile's ``svm`` run on the contract paths (drive
        streams, true and measured jaw angle, classifier stage, compensation
        θf) and every compensator's per-cycle error.

    Returns
    -------
    Evaluation : reads as (and writes) the evaluation.json contract for the first profile, plus
    ``profiles`` (the same per profile), ``truth_mae_deg`` (truth-sampled
    figures beside the vision ones), ``model`` info and timings.
    """
    say = log or (lambda msg: None)
    cfg = config
    plant = cfg.plant_config or PlantConfig.seed_instrument()
    trained_here = model is None and cfg.needs_model
    train_report = None
    if trained_here:
        say("no --model given: training first on separate simulated runs (open loop + closed-loop rounds)")
        training = train_simulated(seed=cfg.seed, plant_config=plant, compensator_config=cfg.compensator_config, **(cfg.train_kwargs or {}))
        model, train_report = training.model, training.report
    info = model.info if model is not None else {}
    width = cfg.inverse_width_deg if cfg.inverse_width_deg is not None else info.get("width_deg")
    out_profiles = {}
    for pi, prof in enumerate(progress(list(cfg.profiles), desc="profiles", unit="profile")):
        out_profiles[prof] = _evaluate_profile(pi, prof, model, cfg, plant, width, info.get("true_stage_play_bias_deg"), run_log)
        res = {k: v for k, v in out_profiles[prof].items() if k in cfg.compensators}
        say(f"{prof}: " + ", ".join(f"{k} MAE {v['mae_deg']['overall']:.3f}° ERR {v['err']:.3f}" for k, v in res.items() if v.get("err") is not None))
    head = out_profiles[cfg.profiles[0]]
    result = {name: {"mae_deg": head[name]["mae_deg"], "err": head[name]["err"]} for name in cfg.compensators}
    result.update(
        {
            "measured_by": cfg.measured_by,
            "vision_error_deg": head["vision_error_deg"],
            "camera_fps": cfg.camera_fps if cfg.measured_by == "vision" else None,
            "profile": cfg.profiles[0],
            "profiles": out_profiles,
            "warmup_cycles": cfg.warmup_cycles,
            "trajectory": {"amplitude_deg": cfg.amplitude_deg, "frequency_hz": cfg.frequency_hz, "cycles": cfg.cycles},
            "model": None if model is None else {"trained_here": trained_here, "features": list(model.features), "method": model.method, **model.info},
            "inverse_width_deg": width,
        }
    )
    if train_report is not None:
        result["training"] = {k: train_report[k] for k in ("n_samples", "train_seconds", "error_rates", "training_runs") if k in train_report}
    if run_log is not None:
        log_cycle_errors(run_log, result)
    return Evaluation(result)


def _evaluate_profile(pi, prof, model, cfg: ClosedLoopConfig, plant: PlantConfig, width, bias_true, run_log) -> dict:
    """Every compensator on one motion profile: per-cycle errors, ERR, and the profile's cycles."""
    duration = (cfg.cycles + 0.05) / cfg.frequency_hz  # the crossing that closes the last cycle must be inside
    t, e = motion_profile(prof, duration_s=duration, amplitude_deg=cfg.amplitude_deg, frequency_hz=cfg.frequency_hz)
    bounds = cycle_bounds(t, e)
    res = {}
    vision_err = []
    for name in cfg.compensators:
        t0 = time.perf_counter()
        c = make_compensator(name, model=model, width_deg=width, config=cfg.compensator_config, play_bias_deg=(bias_true or 0.0) if name == "oracle" else None)
        r = _run_closed_loop(t, e, plant, c, cfg.seed + 17 * pi, oracle=(name == "oracle"))
        sim_s = time.perf_counter() - t0
        truth_mae = cycle_errors(t, e, t, r.jaw_angle_deg, bounds, warmup_cycles=cfg.warmup_cycles)
        entry = {"truth_mae_deg": {"overall": truth_mae["overall"], "per_cycle": truth_mae["per_cycle"]}}
        vision = None
        if cfg.measured_by == "vision":
            t1 = time.perf_counter()
            vision = _vision_theta(t, r.jaw_angle_deg, camera_fps=cfg.camera_fps, seed=cfg.seed + 101 * pi + 7)
            ta, theta, ok, truth_at = vision
            m = cycle_errors(t, e, ta, theta, bounds, warmup_cycles=cfg.warmup_cycles, valid=ok)
            dv = theta[ok] - truth_at[ok]
            vision_err.append(dv)
            entry["vision"] = {"frames": int(len(ta)), "ok_frames": int(ok.sum()), "rms_error_deg": float(np.sqrt(np.mean(dv**2))) if dv.size else None, "seconds": time.perf_counter() - t1}
            # the same figure sampled at the frame times from the truth, to separate sampling from vision error
            mt = cycle_errors(t, e, ta, truth_at, bounds, warmup_cycles=cfg.warmup_cycles)
            entry["truth_at_frames_mae_deg"] = {"overall": mt["overall"], "per_cycle": mt["per_cycle"]}
        else:
            m = truth_mae
        entry["mae_deg"] = {"overall": m["overall"], "per_cycle": m["per_cycle"]}
        if name in ("svm", "oracle"):
            entry.update(_stage_and_play_report(name, c, r))
        entry["simulation_seconds"] = sim_s
        res[name] = entry
        if run_log is not None and pi == 0 and name == "svm":
            _log_closed_loop(run_log, r, c, vision)
    none = res.get("none", {}).get("mae_deg", {}).get("overall")
    for name, entry in res.items():
        entry["err"] = error_reduction(entry["mae_deg"]["overall"], none) if none is not None else None
        if "truth_mae_deg" in entry and "none" in res:
            entry["truth_err"] = error_reduction(entry["truth_mae_deg"]["overall"], res["none"]["truth_mae_deg"]["overall"])
    ve = np.concatenate(vision_err) if vision_err else np.array([])
    return {
        **res,
        "cycles": int(len(bounds) - 1),
        "cycle_start_s": [float(t[i]) for i in bounds[:-1]],
        "cycle_end_s": [float(t[i]) for i in bounds[1:]],
        "vision_error_deg": float(np.sqrt(np.mean(ve**2))) if ve.size else (0.0 if cfg.measured_by == "truth" else None),
    }


def _stage_and_play_report(name: str, compensator, r) -> dict:
    """How well a stage-driven compensator saw the true stage, and the plays it measured."""
    used = np.asarray(compensator.stage_log[: len(r.stage)])
    true = np.asarray(r.stage)
    return {
        # the oracle sees the stage of the previous tick
        "stage_agreement": float(np.mean(used[1:] == true[:-1])) if name == "oracle" else float(np.mean(used == true)),
        "play_deg": compensator.play_deg,
        "plays_measured": len(compensator.play_log_deg),
        "plays_rejected": compensator.rejected_plays,
    }


def evaluation_columns(res: dict) -> dict:
    """The ``cycles.csv`` columns of an evaluation: cycle, warm-up flag, MAE per compensator (and per extra profile)."""
    profiles = list(res["profiles"])
    head = res["profiles"][profiles[0]]
    n = head["cycles"]
    cols = {"cycle": np.arange(1, n + 1), "warmup": (np.arange(1, n + 1) <= res["warmup_cycles"]).astype(np.int64)}
    for name in COMPENSATORS:
        if name in head:
            cols[f"{name}_mae_deg"] = np.asarray(head[name]["mae_deg"]["per_cycle"], dtype=float)
    for prof in profiles[1:]:
        d = res["profiles"][prof]
        if d["cycles"] == n:
            for name in COMPENSATORS:
                if name in d:
                    cols[f"{prof}_{name}_mae_deg"] = np.asarray(d[name]["mae_deg"]["per_cycle"], dtype=float)
    return cols


def write_evaluation(out, res: dict, *, overwrite: bool = False) -> Path:
    """Write ``out/cycles.csv`` and ``out/evaluation.json`` (whole folder or nothing)."""
    out = Path(out)
    with atomic_directory(out, overwrite=overwrite) as tmp:
        write_csv(tmp / "cycles.csv", evaluation_columns(res), {"cycle": "%d"})
        write_json(tmp / "evaluation.json", res)
    return out


def _log_closed_loop(run_log, r, compensator, vision):
    """One closed-loop run in the Rerun recording: drive, jaw (true, measured), stage, θf."""
    log_drive(run_log, r.t_s, r.motor_angle_deg, r.motor_current_A, r.command_deg, expected_deg=r.expected_deg)
    log_truth(run_log, r.t_s, r.jaw_angle_deg)
    log_stage(run_log, r.t_s, np.asarray(r.stage), label="true")
    xi = np.asarray(compensator.stage_log[: len(r.t_s)])
    log_stage(run_log, r.t_s[: len(xi)], xi, label="svm")
    log_compensation(run_log, r.t_s, np.asarray(r.command_deg) - np.asarray(r.expected_deg))
    if vision is not None:
        ta, theta, ok, truth_at = vision
        # θ is relative to the zero frame: put it on the truth's zero for the plot
        zero = float(np.mean(truth_at[ok] - theta[ok])) if ok.any() else 0.0
        log_jaw_angle(run_log, ta[ok], theta[ok] + zero)


def log_cycle_errors(run_log, evaluation: dict) -> None:
    """Every compensator's per-cycle error of the headline profile at ``eval/cycle_error`` (one row per cycle end)."""
    head = evaluation["profiles"][evaluation["profile"]]
    names = [k for k in evaluation if k in COMPENSATORS]  # in the order they were run
    log_cycle_error_series(run_log, np.asarray(head["cycle_end_s"], float), {k: evaluation[k]["mae_deg"]["per_cycle"] for k in names})


@run_logger
def log_cycle_error_series(log, t_s_cycle_end, mae_deg_by_name: Mapping[str, Sequence[float]]) -> None:
    """Per-cycle MAE of every compensator at ``eval/cycle_error``, one series per name.

    All compensators share the entity (the contract path), one scalar per
    name in each row, in the order of the first call; later calls must give
    the same names.
    """
    t = as_times(t_s_cycle_end, "log_cycle_errors")
    names = tuple(check_name("compensator name", n) for n in mae_deg_by_name)
    if not names:
        raise ValueError("log_cycle_errors: no compensators given")
    first = log.series_names(EVAL_CYCLE_ERROR)
    if first is None:
        log.log_series_names(EVAL_CYCLE_ERROR, names)
        first = names
    elif set(names) != set(first):
        raise ValueError(f"log_cycle_errors: names {sorted(names)} differ from the first call's {sorted(first)}")
    values = np.column_stack([as_series(mae_deg_by_name[n], t.size, f"mae_deg[{n}]") for n in first])
    if not np.all(np.isfinite(values)):
        raise ValueError("log_cycle_errors: per-cycle errors must be finite")
    log.send_columns(EVAL_CYCLE_ERROR, t, rr.Scalars.columns(scalars=values))


@run_logger
def log_recorded_cycle_error(log, name: str, t_s_cycle_end, mae_deg, *, contract_label: str | None = None) -> str:
    """One recorded run's per-cycle MAE at ``eval/cycle_error/<entity>``, on that run's own drive clock.

    Recorded runs differ in their cycles' times and count, so each gets its
    own series beneath the contract path (the compensators of a simulated
    run share one entity, :func:`log_cycle_error_series`). ``name`` is the
    series' label; the entity is ``name`` made path-safe. With
    ``contract_label`` the same rows (and colour) also go to
    ``eval/cycle_error`` itself, under that label: one run's, the
    evaluation's reference. Cycles without a valid sample (NaN) are left
    out. Returns the entity path.
    """
    t = as_times(t_s_cycle_end, "log_recorded_cycle_error")
    v = as_series(mae_deg, t.size, "mae_deg")
    path = f"{EVAL_CYCLE_ERROR}/{path_safe(name, 'run')}"
    ok = np.isfinite(v)
    colour = log.next_colour(EVAL_CYCLE_ERROR)
    for entity, label in ((path, name), (EVAL_CYCLE_ERROR, contract_label)):
        if label is None:
            continue
        log.log_series_names(entity, [label], [colour])
        if ok.any():
            log.send_columns(entity, t[ok], rr.Scalars.columns(scalars=v[ok]))
    return path


@run_logger
def log_compensation(log, t_s, theta_f_deg) -> None:
    """Feedforward compensation theta_f added to the command (deg)."""
    log.log_series(CONTROL_COMPENSATION, as_times(t_s, "log_compensation"), theta_f_deg, what="theta_f_deg")


def plot_cycle_errors(evaluation: dict) -> bytes:
    """Per-cycle MAE of every compensator (seed Fig. 15), as PNG bytes."""
    fig, ax = pyplot().subplots(figsize=(8, 4))
    for name, style in (("none", "o-"), ("inverse", "s-"), ("svm", "^-"), ("oracle", "d--")):
        per = evaluation[name]["mae_deg"]["per_cycle"]
        ax.plot(np.arange(1, len(per) + 1), per, style, label=f"{name}: {evaluation[name]['mae_deg']['overall']:.3f}° (ERR {evaluation[name]['err']:.3f})")
    ax.set_xlabel("cycle")
    ax.set_ylabel("MAE θe − θa [deg]")
    ax.set_yscale("log")
    ax.set_title(f"per-cycle tracking error, θa measured by {evaluation['measured_by']} (seed Fig. 15)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return png_bytes(fig)


# ------------------------------------------------------------ recorded runs
@dataclass(frozen=True)
class RecordedRun:
    """A run made on a rig, ready to be cut into cycles: θe and θa on the drive clock.

    ``measured_by`` is ``"jaw.csv"`` (the recording's own jaw angle) or
    ``"vision"`` (its frames measured and synced here, ``sync`` the fit);
    ``theta_e_from`` names the drive.csv column θe came from.
    """

    name: str
    path: Path
    t_s: np.ndarray
    expected_deg: np.ndarray
    jaw_t_s: np.ndarray
    jaw_deg: np.ndarray
    measured_by: str
    theta_e_from: str
    sync: dict | None = None


def recorded_run(recording, work_dir) -> RecordedRun:
    """θe and the measured jaw angle of a recorded run; frames without ``jaw.csv`` are measured and synced into ``work_dir``.

    Raises
    ------
    InputError
        Without a jaw angle and without frames to measure one from.
    """
    from .sync import with_measured_jaw

    rec = recording if isinstance(recording, Recording) else load_recording(recording)
    path = Path(rec.path)
    rec, sync = with_measured_jaw(rec, Path(work_dir) / path.name)
    if rec.jaw is None:
        raise InputError(path / JAW_FILE, "the recording has neither a measured jaw angle (jaw.csv) nor frames to measure one from",
                         "add jaw.csv (the jaw angle on the drive clock) or the camera's frames (frames.csv with video.* or frames/)")
    d = rec.drive
    from_expected = d.expected_deg is not None
    if sync is not None:
        sync_keys = {"method": sync.method, "offset_s": sync.offset_s, "drift_ppm": sync.drift_ppm, "jaw_csv": f"{path.name}/{JAW_FILE}",
                     "offset_sigma_s": sync.offset_sigma_s, "transmission_lag_sigma_s": sync.transmission_lag_sigma_s,
                     "lag_limited": sync.lag_limited}
    else:
        sync_keys = _recorded_sync(path)
    return RecordedRun(
        name=path.name, path=path, t_s=np.asarray(d.t_s), expected_deg=np.asarray(d.expected_deg if from_expected else d.command_deg),
        jaw_t_s=np.asarray(rec.jaw.t_s), jaw_deg=np.asarray(rec.jaw.jaw_angle_deg), measured_by="vision" if sync is not None else JAW_FILE,
        theta_e_from="expected_deg" if from_expected else "command_deg", sync=sync_keys,
    )


def _recorded_sync(path: Path) -> dict | None:
    """The clock keys of the ``sync.json`` that ``jawgauge sync`` wrote beside the recording's own ``jaw.csv`` (None without one).

    Its jaw angle then came from the camera on a fitted clock, so the lag's σ stated there (the torque
    route's, a given lag's, or the class bound) moves the per-cycle MAE as it does for frames measured here.
    """
    from ..io import read_json

    if not (path / SYNC_FILE).is_file():
        return None
    doc = read_json(path / SYNC_FILE)
    keys = ("method", "offset_s", "drift_ppm", "offset_sigma_s", "transmission_lag_sigma_s", "lag_limited")
    out = {k: doc[k] for k in keys if k in doc}
    sigma = out.get("transmission_lag_sigma_s", 0.0)
    if not isinstance(sigma, (int, float)) or isinstance(sigma, bool) or not np.isfinite(sigma) or sigma < 0:
        raise InputError(path / SYNC_FILE, f"transmission_lag_sigma_s is {sigma!r}, not a non-negative number of seconds",
                         "run `jawgauge sync` on the recording again (--force) to rewrite jaw.csv and sync.json")
    return {**out, "jaw_csv": f"{path.name}/{JAW_FILE}", "from": SYNC_FILE}


def lag_mae_shift(t_s, expected_deg, jaw_t_s, jaw_deg, bounds, sigma_s: float, *, warmup_cycles: int = 0) -> dict:
    """How a clock error of ``sigma_s`` (the sync's remaining lag uncertainty) moves the per-cycle MAE.

    The jaw's times are moved by ``+sigma_s`` and ``-sigma_s``; per cycle the
    larger change of the MAE is kept (degrees, ≥ 0).

    Returns
    -------
    dict
        ``sigma_s``, ``per_cycle`` (list), ``max`` and ``overall`` (the change
        of the overall MAE).

    Examples
    --------
    >>> t = np.linspace(0, 4, 4001); e = 30 * np.sin(2 * np.pi * 0.5 * t)
    >>> b = cycle_bounds(t, e)
    >>> d = lag_mae_shift(t, e, t, e, b, 0.01)
    >>> 0.5 < d["max"] < 1.1  # 30° at 0.5 Hz: |ė| ≈ 60°/s mean → 0.6° per 10 ms
    True
    """
    base = cycle_errors(t_s, expected_deg, jaw_t_s, jaw_deg, bounds, warmup_cycles=warmup_cycles)
    shifted = [cycle_errors(t_s, expected_deg, np.asarray(jaw_t_s) + d, jaw_deg, bounds, warmup_cycles=warmup_cycles) for d in (sigma_s, -sigma_s)]
    per = np.max([np.abs(np.asarray(c["per_cycle"], float) - np.asarray(base["per_cycle"], float)) for c in shifted], axis=0)
    return {"sigma_s": float(sigma_s), "per_cycle": [float(v) for v in per], "max": float(np.nanmax(per)) if per.size else float("nan"),
            "overall": float(max(abs(c["overall"] - base["overall"]) for c in shifted))}


def recorded_cycle_errors(run: RecordedRun, *, warmup_cycles: int = 0) -> dict:
    """Per-cycle MAE of a recorded run: cycles cut on θe as for simulated runs (:func:`~jawgauge.control.evaluate.cycle_bounds`).

    Raises
    ------
    InputError
        When θe does not move, has no complete cycle, the jaw angle misses
        every cycle, or the warm-up leaves no cycle to count.
    """
    where = run.path / "drive.csv"
    try:
        bounds = cycle_bounds(run.t_s, run.expected_deg)
    except ValueError:
        raise InputError(where, f"theta_e ({run.theta_e_from}) does not move: there are no cycles to cut",
                         "evaluate runs that follow a cyclic trajectory (expected_deg or command_deg)") from None
    if len(bounds) < 2:
        raise InputError(where, f"theta_e ({run.theta_e_from}) holds no complete cycle (one upward crossing of its midline to the next)",
                         "record at least one whole cycle of the trajectory")
    ce = cycle_errors(run.t_s, run.expected_deg, run.jaw_t_s, run.jaw_deg, bounds, warmup_cycles=warmup_cycles)
    if not any(c > 0 for c in ce["samples"]):
        raise InputError(run.path / JAW_FILE, "the jaw angle has no sample inside any cycle of theta_e",
                         "check the clocks: jaw.csv must be on the drive clock (jawgauge sync)")
    if not np.isfinite(ce["overall"]):
        raise InputError(None, f"--warmup-cycles {warmup_cycles} leaves none of the {len(bounds) - 1} cycle(s) of {run.name} to count",
                         "give a smaller --warmup-cycles (0 counts every cycle)")
    return {
        "mae_deg": {"overall": ce["overall"], "per_cycle": ce["per_cycle"]},
        "cycles": int(len(bounds) - 1),
        "samples_per_cycle": ce["samples"],
        "cycle_start_s": [float(run.t_s[i]) for i in bounds[:-1]],
        "cycle_end_s": [float(run.t_s[min(i, len(run.t_s) - 1)]) for i in bounds[1:]],
        "measured_by": run.measured_by,
        "theta_e_from": run.theta_e_from,
        "path": str(run.path),
        **({"sync": run.sync} if run.sync else {}),
        # the sync's remaining lag uncertainty in degrees of MAE (vision-synced runs only)
        **({"lag_mae_shift_deg": lag_mae_shift(run.t_s, run.expected_deg, run.jaw_t_s, run.jaw_deg, bounds,
                                               run.sync["transmission_lag_sigma_s"], warmup_cycles=warmup_cycles)}
           if run.sync and run.sync.get("transmission_lag_sigma_s") else {}),
    }


def evaluate_recorded(recordings, *, baseline=None, warmup_cycles: int = 0, work_dir, run_log=None) -> RecordedEvaluation:
    """The per-cycle error of runs recorded on a rig, and their ERR against a baseline run.

    Parameters
    ----------
    recordings : recording folders (or :class:`Recording`) of runs made on a rig.
    baseline : the uncompensated run of the same profile; ``err`` = 1 −
        MAE/MAE_baseline for every run (it is evaluated too, with err 0).
    warmup_cycles : first cycles listed but not counted in ``overall``.
    work_dir : where recordings with frames only are measured and synced (a
        folder per recording, holding its ``jaw.csv`` and ``sync.json``).
    run_log : jawgauge.rerun_log.RunLog, optional
        The first run's streams and every run's per-cycle error (at
        ``eval/cycle_error/<NAME>``; the baseline's, else the first run's, at
        ``eval/cycle_error`` too).

    Returns
    -------
    dict in the evaluation.json contract for recorded runs (``recorded``,
    ``baseline``, ``measured_by``: the baseline's, else the first run's) plus
    ``measured_by_runs`` (each run's) and ``warmup_cycles``.

    Raises
    ------
    InputError
        For a run that cannot be cut into cycles or measured, and for two runs
        of one folder name (the name is their key).
    """
    if warmup_cycles < 0:
        raise InputError(None, "--warmup-cycles is negative", "give 0 or more")
    recs = [r if isinstance(r, Recording) else load_recording(r) for r in recordings]
    base = None if baseline is None else (baseline if isinstance(baseline, Recording) else load_recording(baseline))
    if base is not None and all(Path(r.path).resolve() != Path(base.path).resolve() for r in recs):
        recs.append(base)
    names = [Path(r.path).name for r in recs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(dup[0], "two recordings have this folder name, which is their key in evaluation.json",
                         "evaluate recordings of different folder names (copy or rename one)")
    bad = [n for n in names if any(c in n for c in ',"\n')]
    if bad:
        raise InputError(bad[0], "the folder name holds a comma, quote or line break, which cycles.csv cannot hold", "rename the folder")
    runs = [recorded_run(r, work_dir) for r in progress(recs, desc="recordings", unit="run")]
    out = {run.name: recorded_cycle_errors(run, warmup_cycles=warmup_cycles) for run in runs}
    base_name = None if base is None else Path(base.path).name
    for entry in out.values():
        entry["err"] = error_reduction(entry["mae_deg"]["overall"], out[base_name]["mae_deg"]["overall"]) if base_name else None
    by_run = {run.name: run.measured_by for run in runs}
    ref = base_name or runs[0].name  # the reference run: the baseline, else the first
    # the contract's one value: the reference run's way; each run's way beside it
    result = {"recorded": out, "baseline": base_name, "measured_by": by_run[ref], "measured_by_runs": by_run, "warmup_cycles": int(warmup_cycles)}
    if run_log is not None:
        log_recording(run_log, recs[0])
        if runs[0].measured_by == "vision":  # measured here: the jaw angle the errors were computed from
            log_jaw_angle(run_log, runs[0].jaw_t_s, runs[0].jaw_deg)
        for name, entry in out.items():
            label = None if name != ref else f"{name} ({'baseline' if base_name else 'first run'})"  # also on the contract path itself
            log_recorded_cycle_error(run_log, name, entry["cycle_end_s"], entry["mae_deg"]["per_cycle"], contract_label=label)
    return RecordedEvaluation(result)


def recorded_columns(res: dict) -> dict:
    """``cycles.csv`` of recorded runs, one row per run and cycle: recording, cycle, warmup, mae_deg, samples, start_s, end_s."""
    rows = [(name, c + 1, int(c < res["warmup_cycles"]), e["mae_deg"]["per_cycle"][c], e["samples_per_cycle"][c], e["cycle_start_s"][c], e["cycle_end_s"][c])
            for name, e in res["recorded"].items() for c in range(e["cycles"])]
    names = ("recording", "cycle", "warmup", "mae_deg", "samples", "start_s", "end_s")
    cols = {n: [r[i] for r in rows] for i, n in enumerate(names)}
    return {**cols, **{n: np.asarray(cols[n], dtype=np.int64) for n in ("cycle", "warmup", "samples")},
            **{n: np.asarray(cols[n], dtype=float) for n in ("mae_deg", "start_s", "end_s")}}


def measured_by_words(res: dict) -> str:
    """How the recorded runs' θa was obtained, in words: the one way, or each run's where they differ."""
    by_run = res["measured_by_runs"]
    if len(set(by_run.values())) <= 1:
        return res["measured_by"]
    return ", ".join(f"{name} {how}" for name, how in by_run.items())


def plot_recorded_cycles(res: dict) -> bytes:
    """Per-cycle MAE of every recorded run (and ERR against the baseline), as PNG bytes."""
    fig, ax = pyplot().subplots(figsize=(8, 4))
    for name, e in res["recorded"].items():
        per = e["mae_deg"]["per_cycle"]
        err = f", ERR {e['err']:.3f}" if e["err"] is not None and np.isfinite(e["err"]) else ""
        tag = " (baseline)" if name == res["baseline"] else ""
        ax.plot(np.arange(1, len(per) + 1), per, "o-", label=f"{name}{tag}: {e['mae_deg']['overall']:.3f}°{err}")
    ax.set_xlabel("cycle")
    ax.set_ylabel("MAE θe − θa [deg]")
    values = np.array([v for e in res["recorded"].values() for v in e["mae_deg"]["per_cycle"]], dtype=float)
    if np.all(values[np.isfinite(values)] > 0):  # a log axis needs positive errors
        ax.set_yscale("log")
    ax.set_title(f"per-cycle tracking error of recorded runs, θa from {measured_by_words(res)}")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return png_bytes(fig)


def run_recorded_evaluation(recordings, out, *, baseline=None, warmup_cycles: int = 0, overwrite: bool = False, rrd=None) -> RecordedEvaluation:
    """Evaluate recorded runs into the folder ``out`` (whole or not at all): cycles.csv, evaluation.json, cycles.png, and the synced jaw angles.

    ``rrd`` is finished before ``out`` is put in place.
    """
    from ..rerun_log import open_run_log

    with atomic_directory(Path(out), overwrite=overwrite) as tmp:
        with open_run_log(rrd, recording_name="evaluate recorded") as run_log:
            res = evaluate_recorded(recordings, baseline=baseline, warmup_cycles=warmup_cycles, work_dir=tmp, run_log=None if rrd is None else run_log)
        write_csv(tmp / "cycles.csv", recorded_columns(res), {"cycle": "%d", "warmup": "%d", "samples": "%d", "start_s": "%.6f", "end_s": "%.6f"})
        write_json(tmp / "evaluation.json", res)
        atomic_write_bytes(tmp / "cycles.png", plot_recorded_cycles(res))
    return res


#: the two evaluations: the compensators in closed loop on a simulated instrument, or runs recorded on a rig
EVALUATION_MODES = ("closed_loop", "recorded")


def evaluation_mode(recordings, *, simulate: bool = False, as_recorded: bool = False, baseline=None) -> str:
    """Which evaluation ``jawgauge evaluate`` runs: ``"closed_loop"`` or ``"recorded"``.

    The closed loop for ``simulate``, or for one synthetic recording (its
    ``meta.json`` names its instrument, ``true_parameters.plant``) unless it is
    to be evaluated ``as_recorded`` or against a ``baseline``; every other set
    of recordings is evaluated as recorded runs.

    Examples
    --------
    >>> evaluation_mode([], simulate=True)
    'closed_loop'
    """
    synthetic = len(recordings) == 1 and recordings[0].meta.get("true_parameters", {}).get("plant") is not None
    return "closed_loop" if simulate or (synthetic and not as_recorded and baseline is None) else "recorded"


def run_closed_loop_evaluation(recording=None, out=None, *, model=None, config: ClosedLoopConfig = ClosedLoopConfig(), log=None,
                               rrd=None, overwrite: bool = False) -> Evaluation:
    """The closed loop on ``recording``'s simulated instrument (None: the built-in one), written to ``out``.

    Without ``model`` the classifier is trained first: on ``recording`` when
    one is given (``log`` says so), else by :func:`evaluate_closed_loop` on
    separate simulated runs. ``rrd`` (a path) gets the headline profile's svm
    run and every compensator's per-cycle error; ``out`` (when given) gets
    ``cycles.csv`` and ``evaluation.json`` (:func:`write_evaluation`).
    Returns the evaluation.
    """
    from dataclasses import replace

    from ..rerun_log import open_run_log
    from .train import train_recordings

    plant = None
    if recording is not None:
        plant = plant_from_recording(recording)
        if model is None:
            if log is not None:
                log(f"training on {recording.path} first (no --model given)")
            model = train_recordings([recording]).model
    with open_run_log(rrd, recording_name="evaluate") as run_log:
        res = evaluate_closed_loop(model, replace(config, plant_config=plant), log=log, run_log=None if rrd is None else run_log)
    if out is not None:
        write_evaluation(out, res, overwrite=overwrite)
    return res

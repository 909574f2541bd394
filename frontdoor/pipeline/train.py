"""Train the movement-stage classifier: the ``jawgauge train`` step.

Recordings (or in-memory runs) with a measured, synchronised jaw angle →
labels ξ (:mod:`jawgauge.control.labels`) → streaming-equal features
(:mod:`jawgauge.control.features`) → MI ranking, 70/30 split, RBF classifier
(:mod:`jawgauge.control.stage`) → a :class:`~jawgauge.control.stage.StageModel`
and its :class:`TrainReport` (:func:`train_recordings`; report.json). :func:`train_simulated` trains
on simulated open- and closed-loop runs and calibrates the detection bias the
compensator corrects with (:mod:`jawgauge.control.engagement`). The Rerun
logging of a training recording (:func:`log_training`) and the classifier's
stage on a recording (:func:`predict_recording_stages`) sit here too.

Examples
--------
>>> runs = [simulated_run("sine", duration_s=6.0, seed=1)]
>>> model, report = train_recordings(runs, seed=0)
>>> sorted(report["error_rates"])
['test', 'train']
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..control.compensate import make_compensator
from ..control.engagement import engagement_plays, play_bias_curves
from ..control.features import FEATURE_NAMES, REVERSAL_SOURCES, SEED_SYMBOLS, FeatureConfig, batch_features, current_plays
from ..control.labels import label_agreement, label_floor, stage_labels
from ..control.plant import PlantConfig, simulate_plant
from ..control.profiles import motion_profile
from ..control.stage import StageClassifier, StageModel, error_rates, normal_target, save_model, with_direction
from ..io import InputError, atomic_directory, write_json
from ..recording import JAW_FILE, Recording, load_recording
from ..report import JsonReport, Unpacks
from ..rerun_log import log_recording, log_stage

__all__ = [
    "Training",
    "DEFAULT_FEATURES",
    "TORQUE_FEATURES",
    "SEED_FEATURES",
    "TrainingRun",
    "TrainReport",
    "simulated_run",
    "run_from_recording",
    "train_recordings",
    "train_simulated",
    "write_training",
    "write_training_rrd",
    "predict_recording_stages",
    "log_training",
    "log_stages",
    "RETRAIN",
]

#: the fix for a model file that cannot be used, in the command line's words (``control.stage.load_model(path, retrain=RETRAIN)``)
RETRAIN = "retrain with this version: jawgauge train RECORDING --out DIR"

#: the motor's travel from its turn, in degrees, and whether it moves (see control.features;
#: benchmarks/bench_cross_session.py and bench_cross_instrument.py for the figures). ``features="play"``
#: (opt-in) uses PLAY_FEATURES where the training runs' drive shows the take-up of the load in at least
#: PLAY_SHARE_MIN of the strokes (the simulator: every stroke; the MRD bench: 10-30 %, so there it stays on
#: these): their travel follows a play that changes from run to run or within one (benchmarks/bench_drift.py
#: --features play). Not the default: under a play that swings within a run it loses to the fixed inverse by
#: more than the default does, and on a constant play it gives up 0.01-0.02 of ERR
DEFAULT_FEATURES = ("theta_mx_deg", "motor_speed_deg_per_s")
#: the travel as a share of the play the drive's current shows online (control.features.PlayTracker)
PLAY_FEATURES = ("theta_mx_rel", "motor_speed_deg_per_s")
TRAVEL_FEATURES = DEFAULT_FEATURES
#: where every run logs the spindle torque (MRD): the travel, the speed, and how fast the torque rises per degree of
#: travel (control.features, ``load_take_up``; benchmarks/bench_cross_session.py for the figures)
TORQUE_FEATURES = DEFAULT_FEATURES + ("load_take_up",)
#: the default before: the seed's current features F1-F3 and θmr, kept for comparison
SEED_FEATURES = ("F1_A", "F2_A_per_s", "F3_A_per_s2", "theta_mr_deg")


@dataclass(frozen=True)
class TrainingRun:
    """One contiguous run of drive streams with the jaw angle on the drive clock.

    ``jaw_angle_deg`` is the measured, synchronised jaw angle resampled onto
    ``t_s``; ``true_stage`` is the simulator's (None for real data).
    """

    name: str
    t_s: np.ndarray
    motor_angle_deg: np.ndarray
    motor_current_A: np.ndarray
    expected_deg: np.ndarray
    jaw_angle_deg: np.ndarray
    true_stage: np.ndarray | None = None
    rate_hz: float = 1000.0
    closed_loop: bool = False
    jaw_noise_deg: float | None = None
    spindle_torque_Nm: np.ndarray | None = None


def simulated_run(profile="mixed", *, duration_s=40.0, seed=0, plant_config=None, controller=None, name=None) -> TrainingRun:
    """A simulated run (open loop unless ``controller``) with the plant's measured jaw angle."""
    t, e = motion_profile(profile, duration_s=duration_s)
    r = simulate_plant(t, e, plant_config or PlantConfig.seed_instrument(), rng=np.random.default_rng(seed), controller=controller)
    return TrainingRun(
        name=name or f"sim:{profile}:{seed}",
        t_s=r.t_s,
        motor_angle_deg=r.motor_angle_deg,
        motor_current_A=r.motor_current_A,
        expected_deg=r.expected_deg,
        jaw_angle_deg=r.jaw_measured_deg,
        true_stage=np.asarray(r.stage, dtype=np.int64),
        rate_hz=float(1.0 / np.median(np.diff(r.t_s))),
        closed_loop=controller is not None,
    )


def run_from_recording(rec) -> TrainingRun:
    """A :class:`TrainingRun` from a recording folder (path or :class:`Recording`).

    The jaw angle comes from ``jaw.csv`` (measured, on the drive clock),
    linearly interpolated onto the drive samples inside its time range; θe is
    ``expected_deg`` if present, else ``command_deg``. The jaw's noise is the
    median of ``sigma_deg`` where jaw.csv has it (a camera's angle,
    interpolated between frames, looks smoother than it is).

    Raises
    ------
    InputError
        Without ``jaw.csv`` (the fix: run ``jawgauge sync`` first).
    """
    if not isinstance(rec, Recording):
        rec = load_recording(rec)
    where = rec.path if rec.path is not None else Path("<recording>")
    if rec.jaw is None:
        raise InputError(
            Path(where) / JAW_FILE,
            "the recording has no measured jaw angle (jaw.csv) to label the movement stages from",
            "run `jawgauge sync RECORDING` first (it measures the frames and writes jaw.csv on the drive clock)",
        )
    d = rec.drive
    t = np.asarray(d.t_s)
    inside = (t >= rec.jaw.t_s[0]) & (t <= rec.jaw.t_s[-1])
    if inside.sum() < 100:
        raise InputError(Path(where) / JAW_FILE, "jaw.csv overlaps fewer than 100 drive samples", "check the clocks: jaw.csv must be on the drive clock (jawgauge sync)")
    # the drive clock only increases: the samples inside the jaw's time range are one contiguous block
    idx = np.flatnonzero(inside)
    sl = slice(int(idx[0]), int(idx[-1]) + 1)
    jaw = np.interp(t[sl], rec.jaw.t_s, rec.jaw.jaw_angle_deg)
    expected = d.expected_deg if d.expected_deg is not None else d.command_deg
    stage = None
    if rec.truth is not None and rec.truth.stage is not None and len(rec.truth.t_s) == len(t):
        stage = np.asarray(rec.truth.stage)[sl]
    sigma = rec.jaw.sigma_deg
    noise = float(np.nanmedian(sigma)) if sigma is not None and np.isfinite(sigma).any() else None
    return TrainingRun(
        name=str(where),
        t_s=t[sl],
        motor_angle_deg=np.asarray(d.motor_angle_deg)[sl],
        motor_current_A=np.asarray(d.motor_current_A)[sl],
        expected_deg=np.asarray(expected)[sl],
        jaw_angle_deg=jaw,
        true_stage=stage,
        rate_hz=float(d.rate_hz),
        jaw_noise_deg=noise,
        spindle_torque_Nm=None if d.spindle_torque_Nm is None else np.asarray(d.spindle_torque_Nm)[sl],
    )


SPLITS = ("random", "strokes")
#: the share of samples (or strokes) held out for the test part
TEST_FRACTION = 0.3


def _split(direction: np.ndarray, rng, how: str = "random", test_fraction: float = TEST_FRACTION):
    """``(train, test)`` masks: a random share of the samples, or of whole strokes.

    ``"strokes"`` keeps every stroke (a run of one direction) whole on one
    side: neighbouring samples are nearly the same sample, and a random split
    puts them on both sides, so its test rate says little about a new run.
    """
    n = len(direction)
    if how == "strokes":
        starts = np.r_[0, np.flatnonzero(np.diff(direction) != 0) + 1]
        stroke = np.searchsorted(starts, np.arange(n), side="right") - 1
        test = rng.random(len(starts))[stroke] < test_fraction
        return ~test, test
    perm = rng.permutation(n)
    k = int(round(test_fraction * n))
    test = np.zeros(n, dtype=bool)
    test[perm[:k]] = True
    return ~test, test


@dataclass(frozen=True, eq=False)
class TrainReport(JsonReport):
    """What a training found, read as report.json (docs/train.md): ``report["error_rates"]`` etc.

    Examples
    --------
    >>> r = TrainReport({"n_samples": 10, "error_rates": {}})
    >>> r.with_entries(training_runs=["sim:sine"]).to_json()
    {'n_samples': 10, 'error_rates': {}, 'training_runs': ['sim:sine']}
    >>> r["n_samples"], len(r)
    (10, 2)
    """


@dataclass(frozen=True, eq=False)
class Training(Unpacks):
    """A trained stage classifier and what its training found: the result of :func:`train_recordings`.

    ``model`` is the :class:`~jawgauge.control.stage.StageModel` (``save_model``
    writes it), ``report`` its :class:`TrainReport` (report.json, which
    :meth:`to_json` writes). It unpacks as ``(model, report)``, the pair the
    step returned before it had a type.

    Examples
    --------
    >>> t = Training(None, TrainReport({"n_samples": 10}))
    >>> t.to_json(), t.report["n_samples"]
    ({'n_samples': 10}, 10)
    >>> model, report = t
    """

    model: StageModel
    report: TrainReport

    def to_json(self) -> dict:
        """report.json."""
        return self.report.to_json()


def train_recordings(
    recordings,
    *,
    feature_config: FeatureConfig | None = None,
    features="default",
    method: str = "exact",
    max_samples: int | None = None,
    seed: int = 0,
    classifier_params: dict | None = None,
    label_params: dict | None = None,
    test_recordings=(),
    split: str = "random",
    direction: str = "auto",
) -> Training:
    """Train the stage classifier on recordings (or :class:`TrainingRun` objects).

    Parameters
    ----------
    recordings : iterable of recording paths, :class:`Recording` or :class:`TrainingRun`.
    feature_config : defaults to :class:`FeatureConfig` at the drive rate,
        with the direction source ``direction``.
    features : feature names for the classifier, ``"auto"`` (MI ranking,
        see :class:`StageClassifier`), ``"default"``: :data:`DEFAULT_FEATURES`, ``"play"``:
        :data:`PLAY_FEATURES` where the training runs' drive shows the take-up of the load in at
        least :data:`PLAY_SHARE_MIN` of the strokes (``report["play_tracking"]``), else
        :data:`DEFAULT_FEATURES` (opt-in),
        or ``"torque"``: :data:`TORQUE_FEATURES` (adds ``load_take_up``; opt-in, since on the
        shared sessions it moved the rates within their spread and a torque model
        cannot run in the current-only compensator). :data:`DEFAULT_FEATURES` is the motor's travel from
        where it turned (θmx; :data:`PLAY_FEATURES` has it as a share of the
        play the run's current showed, θmx/ŵ) and its clipped speed in the direction s: on
        real sessions the seed's current features F1–F3 carry little, and the
        motor's own encoder tells how far the play has been crossed (θer stops
        telling it in the compensated loop, where the motor no longer follows
        θe through the play). :data:`SEED_FEATURES` is the previous default.
    method : ``"exact"`` (RBF SVC on a stratified subsample, support vectors
        kept) or ``"nystroem"`` (Nystroem map + LinearSVC on all samples).
    max_samples : use at most this many samples (evenly thinned per run).
    seed : split, subsampling and MI seed.
    classifier_params : extra :class:`StageClassifier` parameters.
    label_params : extra :func:`stage_labels` parameters (e.g.
        ``method="velocity"`` with a longer ``jaw_span_s``).
    test_recordings : recordings the training never sees (another session):
        their error rates are ``error_rates["heldout"]``.
    split : ``"random"`` (a random 30 % of the samples) or ``"strokes"``
        (a random 30 % of whole strokes) for ``error_rates["test"]``.
    direction : where the motor direction s comes from when no
        ``feature_config`` is given: ``"expected"`` (θe), ``"current"``,
        ``"motor"`` (its turning points), or ``"auto"`` (θe when it moves in
        every recording, else the motor; the report says which).

    Returns
    -------
    Training
        ``model``, a StageModel (with ``info`` holding the identified play width and the
        detection bias the compensator corrects with), and ``report``, a TrainReport (report.json) — ``n_samples``, ``train_seconds``, ``features`` (Table 1),
        ``error_rates`` (Table 2), ``labels`` (their floor, and their agreement
        with the true stage where known), ``error_rates_vs_true_stage`` (where
        the simulator's stage is known), ``split``, ``hyper_parameters``.

    Raises
    ------
    InputError
        When the recordings cannot train a classifier (no direction, a
        direction without both stages, too few samples), naming them and the fix.
    """
    t_all = time.perf_counter()
    if split not in SPLITS:
        raise InputError(None, f"unknown split {split!r}", f"use one of {', '.join(SPLITS)}")
    runs = _training_runs(recordings)
    held = [r if isinstance(r, TrainingRun) else run_from_recording(r) for r in test_recordings]
    # the torque is followed only where the features use it: a model that needs it cannot run in the
    # compensator, which sees only the current
    wants_torque = features in ("torque", "auto") or (not isinstance(features, str) and "load_take_up" in tuple(features))
    fc, direction_note = _feature_config(runs + held, feature_config, direction, wants_torque=wants_torque)
    _check_rates(runs, held)
    lab = _label_runs(runs, fc, label_params)
    fc, play_note = _with_play_prior(runs, fc, lab)
    if isinstance(features, str) and features in ("default", "torque", "play"):
        features = {"torque": TORQUE_FEATURES, "default": DEFAULT_FEATURES}.get(features) or _play_features(play_note)
        play_note = {**play_note, "features": list(features)}
    F, xi, d = np.vstack(lab.features), np.concatenate(lab.labels), np.concatenate(lab.directions)
    keep = _thinned(d != 0, max_samples)  # before the first reversal there is no stroke to classify
    Fk, xk, dk = F[keep], xi[keep], d[keep]
    tr, te = _split(dk, np.random.default_rng(seed), split)
    _check_trainable(runs, xk[tr], dk[tr])
    clf = StageClassifier(features=features, method=method, seed=seed, feature_config=fc.to_dict(), **dict(classifier_params or {}))
    t0 = time.perf_counter()
    try:
        clf.fit(with_direction(Fk[tr], dk[tr]), xk[tr])
    except ValueError as exc:
        raise InputError(_names(runs), f"the classifier cannot be trained on these runs ({exc})", "train on longer runs that reverse several times in both directions") from None
    train_seconds = time.perf_counter() - t0
    model = clf.model_
    parts = {"train": tr, "test": te}
    normal = {part: model.normal(Fk[sel], dk[sel]) for part, sel in parts.items()}  # scored against the labels and, where known, the true stage
    rates_out = {part: error_rates(normal_target(xk[sel], dk[sel]), normal[part], dk[sel]) for part, sel in parts.items()}
    truth = np.concatenate([r.true_stage for r in runs])[keep] if all(r.true_stage is not None for r in runs) else None
    held_lab = _label_runs(held, fc, label_params) if held else None
    if held_lab is not None:
        rates_out["heldout"], n_held, held_per_run = _heldout_rates(model, held_lab)
    info = _play_info(model, runs, lab, n_train=int(tr.sum()))
    model = replace(model, info=info)
    selected = set(model.features)
    table1 = [
        {**row, "symbol": SEED_SYMBOLS.get(row["name"], row["name"]), "selected": row["name"] in selected}
        for row in clf.mutual_information_
    ]
    report = {  # report.json, in this order
        "n_samples": int(len(xk)),
        "train_seconds": float(train_seconds),
        "total_seconds": float(time.perf_counter() - t_all),
        "features": table1,
        "selected_features": list(model.features),
        "error_rates": rates_out,
        "split": {"train": int(tr.sum()), "test": int(te.sum()), "test_fraction": TEST_FRACTION, "seed": int(seed), "how": split},
        "method": method,
        "hyper_parameters": model.hyper_parameters,
        "labels": _labels_report(lab, held_lab, xk, dk, truth),
        "direction": direction_note,
        "play": info,
        "play_tracking": play_note,
        "feature_config": fc.to_dict(),
    }
    if truth is not None:
        report["error_rates_vs_true_stage"] = {part: error_rates(normal_target(truth[sel], dk[sel]), normal[part], dk[sel]) for part, sel in parts.items()}
    if held_lab is not None:
        report["heldout"] = {"recordings": [r.name for r in held], "n_samples": n_held, "per_run": held_per_run}
    return Training(model, TrainReport(report))


def _heldout_rates(model: StageModel, held_lab) -> tuple[dict, int, list]:
    """Table 2 of the model on held-out runs (each labelled from its own jaw angle), the samples scored, and the same per run.

    Per run: ``name``, ``n_samples``, ``error_rates`` and the labels' ``floor``
    of that run (a pooled figure hides the one run of a new session that fails).
    """
    pooled_true, pooled_pred, pooled_d, per_run = [], [], [], []
    for F, xi, d, entry in zip(held_lab.features, held_lab.labels, held_lab.directions, held_lab.entries):
        on = d != 0
        t, p = normal_target(xi[on], d[on]), model.normal(F[on], d[on])
        pooled_true.append(t)
        pooled_pred.append(p)
        pooled_d.append(d[on])
        per_run.append({"name": entry["name"], "n_samples": int(on.sum()), "error_rates": error_rates(t, p, d[on]), "floor": entry["floor"]})
    d_all = np.concatenate(pooled_d)
    return error_rates(np.concatenate(pooled_true), np.concatenate(pooled_pred), d_all), int(len(d_all)), per_run


def _names(runs) -> str:
    """The runs' names for a message's WHERE (the first one and how many more)."""
    return runs[0].name + (f" (and {len(runs) - 1} more)" if len(runs) > 1 else "")


def _feature_config(runs, feature_config: FeatureConfig | None, direction: str, *, wants_torque: bool = True) -> tuple[FeatureConfig, dict]:
    """The feature extractor and where its direction comes from, checked on every run.

    A run whose θe never moves gives the θe direction nothing to follow: with
    ``direction="auto"`` the motor's turning points stand in, otherwise it is
    an InputError naming the run.
    """
    if direction not in ("auto",) + REVERSAL_SOURCES:
        raise InputError(None, f"unknown direction source {direction!r}", f"use auto or one of {', '.join(REVERSAL_SOURCES)}")
    flat = [r.name for r in runs if not (np.ptp(r.expected_deg) > 0)]
    if feature_config is not None:
        fc, chosen, why = feature_config, feature_config.reversal_source, "given"
    elif direction == "auto":
        chosen = "motor" if flat else "expected"
        why = f"theta_e never moves in {', '.join(flat)}: the motor's turning points give the direction" if flat else "theta_e moves in every recording"
        fc = FeatureConfig(rate_hz=runs[0].rate_hz, reversal_source=chosen)
    else:
        fc, chosen, why = FeatureConfig(rate_hz=runs[0].rate_hz, reversal_source=direction), direction, "asked for"
    if feature_config is None:
        # the spindle torque shows the cable taking up the play far more plainly than the current
        # (control.features, load_take_up); it must be there in every run, held-out ones included
        fc = replace(fc, load_stream="spindle_torque" if wants_torque and all(r.spindle_torque_Nm is not None for r in runs) else "current")
    if chosen == "expected" and flat:
        raise InputError(flat[0], "theta_e (expected_deg, else command_deg) never moves: it gives no motor direction to classify the stages in",
                         "record or import the command (e.g. `jawgauge import mrd --command header`), add expected_deg, or train with --direction motor")
    return fc, {"source": chosen, "why": why, "load_stream": fc.load_stream}


def _with_play_prior(runs, fc: FeatureConfig, lab) -> tuple[FeatureConfig, dict]:
    """The extractor with the play ``theta_mx_rel`` starts from, and the training features recomputed with it.

    The prior only serves a run's first strokes, until the drive has shown
    the run's own play (:class:`~jawgauge.control.features.PlayTracker`). It is
    the median of the plays the tracker measured on the training runs; where
    their drive shows no take-up of the load (fewer than five strokes), the
    median travel to the labels' engagement. The tracker itself starts from
    that labels' travel (its load observer fits the motor's own motion over
    the first half of the play it expects). The last feature column of every
    training run is recomputed with the prior (as ``batch_features`` would give).
    """
    strokes = sum(max(0, int(np.count_nonzero(np.diff(d[d != 0]))) - 1) for d in lab.directions)  # each run's first stroke and its last (unfinished) give no play
    engaged = np.concatenate([engagement_plays(r.motor_angle_deg, d, x) for r, d, x in zip(runs, lab.directions, lab.labels)])
    engaged = engaged[engaged > 0]
    guess = fc.play_prior_deg or (float(np.median(engaged)) if engaged.size else None)
    fc_guess = replace(fc, play_prior_deg=guess)
    measured = [p for F, d, r in zip(lab.features, lab.directions, runs) for p in current_plays(r.motor_current_A, F[:, 7], d, fc_guess, motor_angle_deg=r.motor_angle_deg)[1]]
    if fc.play_prior_deg is not None:
        return fc, {"prior_deg": fc.play_prior_deg, "prior_from": "given", "measured_strokes": len(measured), "strokes": strokes}
    if len(measured) >= 5:
        prior, source = float(np.median(measured)), "the drive's take-up of the load in the training runs"
    else:
        prior, source = (guess, "the labels' engagements (the training runs' drive shows no take-up)") if guess else (1.0, "none found: 1 deg")
    fc = replace(fc, play_prior_deg=prior)
    for F, d, r in zip(lab.features, lab.directions, runs):
        F[:, _REL] = F[:, 7] / current_plays(r.motor_current_A, F[:, 7], d, fc, motor_angle_deg=r.motor_angle_deg)[0]
    return fc, {"prior_deg": prior, "prior_from": source, "measured_strokes": len(measured), "strokes": strokes}


#: the share of the training strokes whose drive showed the take-up of the load (PlayTracker) above which
#: ``features="play"`` divides the travel by the play read online (PLAY_FEATURES); below it the play is
#: mostly the prior and the travel in degrees serves (DEFAULT_FEATURES). The simulator shows it in ≈ every
#: stroke, the three MRD sessions in 10-30 % (and at ≈ 1 deg, against plays of 2.4-4.8 deg fitted per run)
PLAY_SHARE_MIN = 0.5


def _play_features(play_note: dict) -> tuple:
    """``features="play"``: the play-relative travel where the training runs' drive shows the play, else the travel in degrees."""
    strokes = play_note.get("strokes") or 0
    return PLAY_FEATURES if strokes and play_note.get("measured_strokes", 0) >= PLAY_SHARE_MIN * strokes else DEFAULT_FEATURES


_REL = FEATURE_NAMES.index("theta_mx_rel")


def _check_rates(runs, held) -> None:
    """Every run, held-out ones included, at one drive rate (the features' windows are in samples)."""
    rates = {round(r.rate_hz, 6) for r in runs + held}
    if len(rates) > 1:
        raise InputError(None, f"the recordings have different drive rates {sorted(rates)}", "train and test on recordings of one drive rate")


def _check_trainable(runs, xi: np.ndarray, direction: np.ndarray) -> None:
    """Both directions need both stages among the training samples: else an InputError naming the runs."""
    for name, s in (("positive", 1), ("negative", -1)):
        sel = direction == s
        normal = int(np.sum(xi[sel] == s))
        backlash = int(sel.sum()) - normal
        if min(normal, backlash) < 10:
            raise InputError(_names(runs), f"the {name} direction holds {backlash} backlash and {normal} normal samples (at least 10 of each are needed)",
                             "train on runs in which the motor reverses several times in both directions and the jaw follows it")


def _labels_report(lab, held_lab, xk, dk, truth) -> dict:
    """The report's ``labels``: per run, the labels' floor, their agreement with (and Table 2 against) the true stage."""
    agreement = None
    if lab.truth_pairs:
        agreement = label_agreement(np.concatenate([a for a, _ in lab.truth_pairs]), np.concatenate([b for _, b in lab.truth_pairs]))
    out = {"runs": lab.entries, "agreement_with_true_stage": agreement, "floor": _pooled_floor(lab.entries)}
    if truth is not None:
        out["error_rates_vs_true_stage"] = error_rates(normal_target(truth, dk), normal_target(xk, dk), dk)
    if held_lab is not None:
        out["heldout_runs"] = held_lab.entries
        out["heldout_floor"] = _pooled_floor(held_lab.entries)
    return out


def _pooled_floor(entries) -> dict:
    """The runs' label floors pooled, each rate weighted by the run's samples of that class."""
    out = {}
    for kind, cls in (("B->N", "backlash"), ("N->B", "normal")):
        out[kind] = {}
        for name in ("positive", "negative"):
            w = np.array([e["class_samples"][name][cls] for e in entries], float)
            v = np.array([e["floor"][kind][name] for e in entries], float)
            ok = np.isfinite(v) & (w > 0)
            out[kind][name] = float(np.sum(v[ok] * w[ok]) / np.sum(w[ok])) if ok.any() else float("nan")
    return out


def _training_runs(recordings) -> list:
    """:class:`TrainingRun` objects of the recordings, all at one drive rate."""
    runs = [r if isinstance(r, TrainingRun) else run_from_recording(r) for r in recordings]
    if not runs:
        raise InputError(None, "no recordings to train on", "give at least one recording folder")
    return runs


@dataclass(frozen=True)
class _LabelledRuns:
    """Per run: features, directions and labels ξ; the labels' play width and report entry; (ξ, true stage) where known."""

    features: list
    directions: list
    labels: list
    widths: list
    entries: list
    truth_pairs: list


def _label_params(run: TrainingRun, label_params: dict | None) -> dict:
    """:func:`stage_labels`' parameters for one run: the jaw's own noise (its ``sigma_deg``) unless the caller set one."""
    params = dict(label_params or {})
    if run.jaw_noise_deg is not None and "jaw_noise_deg" not in params:
        params["jaw_noise_deg"] = run.jaw_noise_deg
    return params


def _label_runs(runs, fc: FeatureConfig, label_params: dict | None) -> _LabelledRuns:
    """Label every run from its measured jaw angle and compute its features."""
    features, directions, labels, widths, entries, truth_pairs = [], [], [], [], [], []
    for r in runs:
        rp = _label_params(r, label_params)
        try:
            xi, info = stage_labels(r.motor_angle_deg, r.jaw_angle_deg, rate_hz=r.rate_hz, **rp)
        except ValueError as exc:
            raise InputError(r.name, f"cannot label movement stages ({exc})", "record a run in which the motor reverses several times") from None
        F, d = batch_features(r.motor_current_A, r.motor_angle_deg, r.expected_deg, fc, spindle_torque_Nm=r.spindle_torque_Nm)
        features.append(F)
        labels.append(xi)
        directions.append(d)
        widths.append(info["width_deg"])
        on = d != 0
        nt = normal_target(xi[on], d[on])
        classes = {name: {"normal": int(np.sum(nt & (d[on] == s))), "backlash": int(np.sum(~nt & (d[on] == s)))} for name, s in (("positive", 1), ("negative", -1))}
        try:
            floor = label_floor(r.motor_angle_deg[on], r.jaw_angle_deg[on], d[on], xi[on], rate_hz=r.rate_hz, **rp)
        except ValueError:  # too little after the first reversal to label on its own
            floor = _NO_FLOOR
        entry = {"name": r.name, "samples": int(len(xi)), "method": info["method"], "width_deg": info["width_deg"], "gain": info["gain"],
                 "shares": info["shares"], "class_samples": classes, "floor": floor}
        if r.true_stage is not None:
            entry["agreement_with_true_stage"] = label_agreement(xi, r.true_stage)
            truth_pairs.append((xi, r.true_stage))
        entries.append(entry)
    return _LabelledRuns(features, directions, labels, widths, entries, truth_pairs)


_NO_FLOOR = {kind: {"positive": float("nan"), "negative": float("nan")} for kind in ("B->N", "N->B")}


def _thinned(keep: np.ndarray, max_samples: int | None) -> np.ndarray:
    """``keep`` evenly thinned to at most ``max_samples`` True entries."""
    if max_samples is None or keep.sum() <= max_samples:
        return keep
    step = keep.sum() / max_samples
    idx = np.flatnonzero(keep)[np.floor(np.arange(max_samples) * step).astype(np.int64)]
    out = np.zeros_like(keep)
    out[idx] = True
    return out


def _play_info(model: StageModel, runs, lab: _LabelledRuns, *, n_train: int) -> dict:
    """The model's ``info``: the play width (the labels' fit) and the bias of the classifier's engagement detection."""
    width = float(np.median(lab.widths))
    # the detection bias is taken from compensated runs when there are any: the
    # compensator drives the motor through the play faster than θe, which is
    # what the classifier will meet in use
    closed = any(r.closed_loop for r in runs)
    plays_pred, speeds_pred, dirs_pred, plays_label, plays_true = [], [], [], [], []
    for F_r, x_r, d_r, r in zip(lab.features, lab.labels, lab.directions, runs):
        if closed and not r.closed_loop:
            continue
        pp_r, sp_r, dp_r = engagement_plays(r.motor_angle_deg, d_r, model.predict(F_r, d_r), speed_deg_per_s=F_r[:, 3])
        plays_pred.append(pp_r)
        speeds_pred.append(sp_r)
        dirs_pred.append(dp_r)
        plays_label.append(engagement_plays(r.motor_angle_deg, d_r, x_r))
        if r.true_stage is not None:
            plays_true.append(engagement_plays(r.motor_angle_deg, d_r, r.true_stage))
    pp = np.concatenate(plays_pred) if plays_pred else np.array([])
    pl = np.concatenate(plays_label) if plays_label else np.array([])
    pt = np.concatenate(plays_true) if plays_true else np.array([])
    return {
        "n_train_samples": n_train,
        "width_deg": width,
        "play_bias_deg": float(np.median(pp) - width) if pp.size else 0.0,
        "play_bias_from": "closed-loop runs" if closed else "all runs",
        # the same bias against the motor speed at detection (the compensator
        # interpolates it per stroke, see control.compensate)
        "play_bias_curve": play_bias_curves(pp, np.concatenate(speeds_pred), np.concatenate(dirs_pred), width) if pp.size else None,
        "true_stage_play_bias_deg": float(np.median(pt) - width) if pt.size else None,
        "engagement_play_deg": {"svm": float(np.median(pp)) if pp.size else None, "labels": float(np.median(pl)) if pl.size else None},
        "trained_on": [r.name for r in runs],
    }


def train_simulated(
    *,
    seed=0,
    duration_s=40.0,
    rounds=2,
    closed_loop_profiles=("mixed", "sine", "uniform", "accel", "variable"),
    closed_loop_duration_s=15.0,
    plant_config=None,
    compensator_config=None,
    method="exact",
    features=DEFAULT_FEATURES,
    max_samples=None,
    feature_config=None,
    log=None,
) -> Training:
    """Train on separate simulated runs: open loop first, then closed-loop runs with the model itself (a :class:`Training`).

    The compensator changes how the motor crosses the play (it drives it
    faster than θe), so a classifier trained on open-loop runs alone meets
    features it has not seen. Each extra round runs the instrument in closed
    loop with the latest model, labels the run from its measured jaw angle like
    any recording, and retrains on everything so far (data aggregation). The
    seeds differ from any evaluation seed by construction (``seed`` + 1000…).
    """
    runs = [
        simulated_run("mixed", duration_s=duration_s, seed=seed + 1000, plant_config=plant_config),
        simulated_run("sine", duration_s=duration_s / 2, seed=seed + 1001, plant_config=plant_config),
    ]
    model, report = train_recordings(runs, seed=seed, method=method, features=features, max_samples=max_samples, feature_config=feature_config)
    for k in range(1, rounds):
        for j, prof in enumerate(closed_loop_profiles):
            c = make_compensator("svm", model=model, config=compensator_config)
            runs.append(simulated_run(prof, duration_s=closed_loop_duration_s, seed=seed + 1000 + 10 * k + j, plant_config=plant_config, controller=c, name=f"sim:{prof}:closed-loop-round{k}"))
        model, report = train_recordings(runs, seed=seed, method=method, features=features, max_samples=max_samples, feature_config=feature_config)
        if log:
            log(f"training round {k + 1}: {report['n_samples']} samples")
    if rounds > 1:
        model = _calibrate_play_bias(model, closed_loop_profiles, seed=seed + 1900, duration_s=closed_loop_duration_s, plant_config=plant_config, compensator_config=compensator_config)
        report = report.with_entries(play=model.info)
    return Training(model, report.with_entries(training_runs=[r.name for r in runs]))


def _calibrate_play_bias(model, profiles, *, seed, duration_s, plant_config, compensator_config):
    """Measure the engagement-detection bias against speed in runs driven by ``model`` itself.

    The closed-loop training runs were driven by the models of earlier rounds,
    which engage at other moments and so meet the drum at other speeds; the
    bias the final model needs is the one it shows when it drives. The travel
    at the model's own detections (batch predictions, equal to the streaming
    ones) is compared with the width identified from the training labels (the
    measured jaw angle); the simulator's stage is never used, and these runs
    are not trained on.
    """
    fc = FeatureConfig.from_model(model)
    width = model.info["width_deg"]
    plays, speeds, dirs = [], [], []
    for j, prof in enumerate(profiles):
        c = make_compensator("svm", model=model, config=compensator_config)
        r = simulated_run(prof, duration_s=duration_s, seed=seed + j, plant_config=plant_config, controller=c, name=f"sim:{prof}:calibration")
        F, d = batch_features(r.motor_current_A, r.motor_angle_deg, r.expected_deg, fc)
        p, v, s = engagement_plays(r.motor_angle_deg, d, model.predict(F, d), speed_deg_per_s=F[:, 3])
        plays.append(p)
        speeds.append(v)
        dirs.append(s)
    curve = play_bias_curves(np.concatenate(plays), np.concatenate(speeds), np.concatenate(dirs), width)
    if curve is None:
        return model
    info = {**model.info, "play_bias_curve": curve, "play_bias_curve_from": f"closed-loop calibration runs driven by this model ({', '.join(profiles)})"}
    return replace(model, info=info)


def write_training(out, model: StageModel, report: TrainReport, *, overwrite: bool = False) -> Path:
    """Write ``out/model.json`` and ``out/report.json`` (whole folder or nothing)."""
    out = Path(out)
    with atomic_directory(out, overwrite=overwrite) as tmp:
        save_model(model, tmp)
        write_json(tmp / "report.json", report)
    return out


def write_training_rrd(path, model: StageModel, recordings, *, label_params: dict | None = None) -> Path:
    """A Rerun recording of a training: the first recording's streams, its labels and the trained classifier's stage."""
    from ..rerun_log import RunLog

    first = Path(recordings[0])
    with RunLog(path, recording_name=f"train {first.name}") as run_log:
        log_training(run_log, model, first, label_params=label_params)
        if len(recordings) > 1:
            run_log.log_text(f"trained on {len(recordings)} recordings; this file shows the first")
    return Path(path)


def predict_recording_stages(model: StageModel, recording) -> tuple[np.ndarray, np.ndarray]:
    """The classifier's movement stage ξ on every drive sample of a recording (batch features, as streaming gives).

    Returns ``(t_s, xi)``. θe is ``expected_deg`` if present, else ``command_deg``.
    """
    rec = recording if isinstance(recording, Recording) else load_recording(recording)
    d = rec.drive
    expected = d.expected_deg if d.expected_deg is not None else d.command_deg
    fc = FeatureConfig.from_model(model, rate_hz=d.rate_hz)
    try:
        F, direction = batch_features(d.motor_current_A, d.motor_angle_deg, expected, fc, spindle_torque_Nm=d.spindle_torque_Nm)
    except ValueError as exc:
        raise InputError(Path(rec.path or "<recording>") / "drive.csv", str(exc), "use a model trained on recordings with the same drive columns") from None
    return np.asarray(d.t_s), np.asarray(model.predict(F, direction), dtype=np.int64)


def log_training(run_log, model: StageModel, recording, *, label_params: dict | None = None) -> None:
    """A training recording in the Rerun recording: its streams, the labels ξ and the trained classifier's stage."""
    rec = recording if isinstance(recording, Recording) else load_recording(recording)
    log_recording(run_log, rec)
    r = run_from_recording(rec)
    xi, _ = stage_labels(r.motor_angle_deg, r.jaw_angle_deg, rate_hz=r.rate_hz, **_label_params(r, label_params))  # as trained on
    log_stage(run_log, r.t_s, xi, label="label")
    log_stages(run_log, rec, model)


def log_stages(run_log, recording, model: StageModel) -> None:
    """The classifier's stage on a recording (its true stage, where it has one, comes with
    :func:`~jawgauge.rerun_recording.log_recording`)."""
    rec = recording if isinstance(recording, Recording) else load_recording(recording)
    t, xi = predict_recording_stages(model, rec)
    log_stage(run_log, t, xi, label="svm")

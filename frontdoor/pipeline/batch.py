"""Many inputs at once: the ``jawgauge batch`` step, on Dask distributed.

Each input runs through the same library function as its single command
(:func:`jawgauge.importers.mrd.import_mrd`,
:func:`jawgauge.pipeline.measure.measure_input`,
:func:`jawgauge.pipeline.sync.sync_recording`,
:func:`jawgauge.pipeline.diagnose.run_diagnosis`,
:func:`jawgauge.pipeline.evaluate.evaluate_closed_loop`), as one Dask task on
a worker process. The engine is a :class:`distributed.Client`: connected to a
:class:`distributed.LocalCluster` of N single-threaded worker processes on
this machine, or to a running scheduler's address; from then on the code
path is the same (:func:`open_engine`, :func:`run_batch`).

What one input gives (:class:`ItemResult`) never stops the others: a bad
input's :class:`~jawgauge.io.InputError`, a bug's exception, even a worker
that died, become a ``failed`` row of ``OUT/batch.csv`` with the message.
Beside the table, ``OUT/summary.json`` (format ``jawgauge-batch/1``) has the
counts, the timings and each worker's peak memory.

Resuming: after each input's output is complete, its worker writes a
provenance record ``OUT/.batch/NAME.json`` (the step and its options, and a
fingerprint of the input's files: sizes and modification times). An input
is skipped when its output exists, validates (the step reads it back) and
its record matches the current input and options; otherwise it is done
again (``force`` does every input again).

Memory: the client sends paths, not data; each worker runs one input at a
time (one thread) and streams a video frame by frame
(:func:`jawgauge.frames.open_source`), so a batch holds at most one input
per worker, whatever the number and size of the inputs.

Examples
--------
>>> [item.name for item in make_items(ImportMrdStep(), ["a/00.TXT", "a/09.TXT"], "out")]
['00', '09']
>>> [item.name for item in make_items(ImportMrdStep(), ["tool4/00.TXT", "tool5/00.TXT"], "out")]
['tool4_00', 'tool5_00']
>>> sweep_cases(["sine", "uniform"], ["0-1"])
['sine:0', 'sine:1', 'uniform:0', 'uniform:1']
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import logging
import os
import signal
import socket
import sys
import threading
import time
import traceback
import uuid
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import ClassVar

from ..io import InputError, ParameterError, atomic_directory, atomic_write_text, check_outside_input, read_json, write_json
from ..progress import progress
from ..report import JsonReport

__all__ = [
    "BATCH_FORMAT",
    "BATCH_COLUMNS",
    "INSTALL_HINT",
    "BatchItem",
    "ItemResult",
    "BatchResult",
    "BatchSummary",
    "Engine",
    "ImportMrdStep",
    "MeasureStep",
    "SyncStep",
    "DiagnoseStep",
    "EvaluateStep",
    "make_items",
    "sweep_cases",
    "parse_case",
    "run_item",
    "open_engine",
    "run_batch",
    "batch_lock",
    "BatchInterrupted",
    "input_fingerprint",
    "read_batch_csv",
]

BATCH_FORMAT = "jawgauge-batch/1"
#: batch.csv's columns: the five of the contract, then where it ran, that worker's peak memory and its CPU time on the input
BATCH_COLUMNS = ("input", "status", "output", "seconds", "message", "worker", "worker_peak_rss_MiB", "cpu_seconds")
INSTALL_HINT = "pip install 'jawgauge[batch]' (or: pip install 'dask[distributed]' bokeh)"
PROVENANCE_DIR = ".batch"


# ------------------------------------------------------------------ the steps
# Each step is a small frozen dataclass: its fields are the single command's
# options, ``run`` calls that command's library function on one input and
# returns a one-line summary, ``check_output`` reads an output back (an
# InputError if it is not whole and valid), ``modules`` are imported on every
# worker before the first input. They are sent to the workers as they are,
# so they hold plain values and paths only.

@dataclass(frozen=True)
class ImportMrdStep:
    """``jawgauge import mrd FILE.TXT OUT`` for each input: ``OUT/NAME/`` is a recording folder."""

    jaw_per_motor: float | None = None
    trim_glitches: bool = True
    command_source: str = "auto"
    title: ClassVar[str] = "import mrd"
    modules: ClassVar[tuple] = ("jawgauge.importers.mrd",)

    def output(self, out_dir: Path, name: str) -> Path:
        return out_dir / name

    def run(self, item: BatchItem) -> str:
        from ..importers.mrd import import_mrd

        res = import_mrd(item.source, item.output, jaw_per_motor=self.jaw_per_motor, trim_glitches=self.trim_glitches, command=self.command_source, overwrite=True)
        return "; ".join([res.summary(), *(f"warning: {w}" for w in res.warnings)])

    def check_output(self, path: Path) -> None:
        from ..recording import load_recording

        drive = load_recording(path).drive
        # an output of an import that predates the torque columns: made again on resume
        if drive.spindle_torque_Nm is None or drive.load_torque_Nm is None:
            raise InputError(path / "drive.csv", "it has no torque columns (an import mrd older than spindle_torque_Nm/load_torque_Nm)",
                             "run the batch again: the import is redone")


@dataclass(frozen=True)
class MeasureStep:
    """``jawgauge measure INPUT --out OUT/NAME_angles.csv`` for each recording folder, video or image folder."""

    config: object = None  # a vision.measure.MeasureConfig; None is its default
    fps: float | None = None
    title: ClassVar[str] = "measure"
    modules: ClassVar[tuple] = ("jawgauge.pipeline.measure",)

    def output(self, out_dir: Path, name: str) -> Path:
        return out_dir / f"{name}_angles.csv"

    def run(self, item: BatchItem) -> str:
        from ..vision.measure import MeasureConfig
        from .measure import measure_input

        result = measure_input(Path(item.source), self.config or MeasureConfig(), fps=self.fps, out=item.output, show_progress=False)
        return result.summary()

    def check_output(self, path: Path) -> None:
        from ..angles import read_angles_csv

        read_angles_csv(path)


@dataclass(frozen=True)
class SyncStep:
    """``jawgauge sync RECORDING --out OUT/NAME`` for each recording: ``jaw.csv`` and ``sync.json``, never into the input.

    With ``angles_dir`` the angles come from ``angles_dir/NAME_angles.csv``
    (a ``batch measure`` output folder), else from ``RECORDING/angles.csv``
    or the frames measured now, as the single command does.
    """

    config: object = None  # a calibration.timesync.SyncConfig; None is its default
    angles_dir: str | None = None
    title: ClassVar[str] = "sync"
    modules: ClassVar[tuple] = ("jawgauge.pipeline.sync", "jawgauge.vision.measure")

    def output(self, out_dir: Path, name: str) -> Path:
        return out_dir / name

    def angles_path(self, item: BatchItem) -> Path | None:
        return None if self.angles_dir is None else Path(self.angles_dir) / f"{item.name}_angles.csv"

    def run(self, item: BatchItem) -> str:
        from ..calibration.timesync import SyncConfig
        from .sync import sync_recording

        angles = self.angles_path(item)
        if angles is not None and not angles.exists():
            raise InputError(angles, "no angles for this recording", f"run `jawgauge batch measure ... --out {self.angles_dir}` first, or leave out --angles-dir")
        with atomic_directory(item.output, overwrite=True) as tmp:
            run = sync_recording(item.source, out_path=tmp, angles=angles, config=self.config or SyncConfig())
        res, doc = run
        warning = run.trust_warning()
        return (f"{res.method}, offset {res.offset_s * 1e3:.4f} ± {res.offset_sigma_s * 1e3:.4f} ms, drift {res.drift_ppm:.2f} ± "
                f"{res.drift_sigma_ppm:.2f} ppm, {res.n_used}/{res.n_frames} frames used, {doc['jaw_rows']} jaw rows"
                + (f"; {warning}" if warning else ""))

    def check_output(self, path: Path) -> None:
        from ..recording import JAW_FILE, SYNC_FILE, load_jaw

        load_jaw(path / JAW_FILE)
        _require_keys(path / SYNC_FILE, ("offset_s", "drift_ppm"))

    def extra_sources(self, item: BatchItem) -> list[Path]:
        angles = self.angles_path(item)
        return [] if angles is None else [angles]


@dataclass(frozen=True)
class DiagnoseStep:
    """``jawgauge diagnose RECORDING --out OUT/NAME`` for each recording."""

    max_effects: int = 3
    model_path: str | None = None  # a diagnosis.json whose `model` to start from
    title: ClassVar[str] = "diagnose"
    modules: ClassVar[tuple] = ("jawgauge.pipeline.diagnose", "jawgauge.pipeline.sync", "jawgauge.rerun_log")

    def output(self, out_dir: Path, name: str) -> Path:
        return out_dir / name

    def run(self, item: BatchItem) -> str:
        from .diagnose import format_params, read_start_model, run_diagnosis

        model = read_start_model(self.model_path) if self.model_path else None
        with atomic_directory(item.output, overwrite=True) as tmp:
            done = run_diagnosis(item.source, tmp, model=model, max_effects=self.max_effects)
        diag = done.diagnosis
        found = ", ".join(f"{f['effect']} {format_params(f['params'])}" for f in diag["found"]) or "nothing beyond the noise"
        return f"verdict {diag['verdict']}; found {found}" + ("; measured and synced the frames first" if done.sync is not None else "")

    def check_output(self, path: Path) -> None:
        doc = _require_keys(path / "diagnosis.json", ("format", "verdict", "found"))
        if doc["format"] != "jawgauge-diagnosis/1":
            raise InputError(path / "diagnosis.json", f"format is {doc['format']!r}", "run the diagnosis again")
        for name in ("diagnosis.png", "diagnosis.rrd"):
            if not (path / name).is_file() or (path / name).stat().st_size == 0:
                raise InputError(path / name, "missing or empty", "run the diagnosis again")

    def extra_sources(self, item: BatchItem) -> list[Path]:
        return [Path(self.model_path)] if self.model_path else []


@dataclass(frozen=True)
class EvaluateStep:
    """``jawgauge evaluate --simulate --profile P --seed S --out OUT/P-seedS`` for each case ``P:S`` of a sweep.

    ``config`` holds everything but the profile and the seed, which each case
    sets; without ``model_path`` each case trains its own model first (seeded
    by its seed), as the single command does.
    """

    config: object = None  # a pipeline.evaluate.ClosedLoopConfig; None is its default
    model_path: str | None = None  # a `jawgauge train` folder
    title: ClassVar[str] = "evaluate"
    modules: ClassVar[tuple] = ("jawgauge.pipeline.evaluate", "jawgauge.vision.measure", "jawgauge.vision.render")

    def __post_init__(self):
        # the cases set profile and seed: keep them out of the options, so that
        # widening a sweep does not make the finished cases look out of date
        if self.config is not None:
            object.__setattr__(self, "config", dataclasses.replace(self.config, profiles=("sine",), seed=0))

    def output(self, out_dir: Path, name: str) -> Path:
        return out_dir / name

    def run(self, item: BatchItem) -> str:
        from ..control.stage import load_model
        from .train import RETRAIN
        from .evaluate import ClosedLoopConfig, evaluate_closed_loop, write_evaluation

        profile, seed = parse_case(item.source)
        base = self.config or ClosedLoopConfig()
        try:
            config = dataclasses.replace(base, profiles=(profile,), seed=seed)
        except ValueError as exc:
            raise InputError(None, f"case {item.source!r}: {exc}", "give cases as PROFILE:SEED with a profile of sine, uniform, accel, variable, mixed") from None
        model = load_model(self.model_path, retrain=RETRAIN) if self.model_path else None
        res = evaluate_closed_loop(model, config)
        write_evaluation(item.output, res, overwrite=True)
        return f"{profile}, {res['profiles'][profile]['cycles']} cycles, measured by {res['measured_by']}: " + ", ".join(
            f"{k} MAE {res[k]['mae_deg']['overall']:.3f} deg" for k in config.compensators)

    def check_output(self, path: Path) -> None:
        from ..io import read_csv_columns

        _require_keys(path / "evaluation.json", ("measured_by", "profiles"))
        read_csv_columns(path / "cycles.csv", ("cycle",), integer=("cycle",))

    def extra_sources(self, item: BatchItem) -> list[Path]:
        return [Path(self.model_path)] if self.model_path else []


def _require_keys(path: Path, keys) -> dict:
    doc = read_json(path)
    missing = [k for k in keys if k not in doc]
    if missing:
        raise InputError(path, f"no {', '.join(missing)}", "run the step again")
    return doc


def parse_case(text: str) -> tuple[str, int]:
    """``"sine:3"`` → ``("sine", 3)``: one case of an evaluation sweep.

    Examples
    --------
    >>> parse_case("uniform:12")
    ('uniform', 12)
    """
    profile, sep, seed = str(text).partition(":")
    try:
        if not sep or not profile:
            raise ValueError
        return profile, int(seed)
    except ValueError:
        raise InputError(None, f"case {text!r} is not PROFILE:SEED", "give cases like sine:0 uniform:3") from None


def sweep_cases(profiles, seeds) -> list[str]:
    """Every ``PROFILE:SEED`` of ``profiles`` × ``seeds``; a seed is ``N`` or a range ``A-B`` (both included)."""
    out = []
    for spec in seeds:
        first, sep, last = str(spec).partition("-")
        try:
            lo, hi = (int(first), int(last)) if sep else (int(first), int(first))
        except ValueError:
            raise InputError(None, f"--seed {spec!r} is not N or A-B", "give e.g. --seed 3 or --seed 0-9") from None
        if hi < lo:
            raise InputError(None, f"--seed {spec!r}: the range ends before it starts", "give A-B with A <= B")
        out += [str(s) for s in range(lo, hi + 1)]
    return [f"{p}:{s}" for p in profiles for s in out]


# ------------------------------------------------------------ inputs, outputs
@dataclass(frozen=True)
class BatchItem:
    """One input: as given, its source (absolute path, or a sweep case), its output name and path."""

    input: str
    source: str
    name: str
    output: Path


def make_items(step, inputs, out_dir) -> list[BatchItem]:
    """The batch's inputs with their outputs under ``out_dir``, one name each.

    A file is named by its stem, a folder by its name; names that two inputs
    share get the parent folder's name in front (``tool4_00``). Raises
    :class:`InputError` for an input given twice, names that stay ambiguous,
    or an output folder inside an input (inputs are never modified).
    """
    out_dir = Path(out_dir).absolute()
    if not inputs:
        raise InputError(None, "no inputs were given", "pass the files or folders to process (or sweep cases for evaluate)")
    if isinstance(step, EvaluateStep):
        sources = [_normal_case(s) for s in inputs]
        names = [s.replace(":", "-seed", 1).replace("/", "_") for s in sources]
    else:
        paths = [Path(s).expanduser().absolute() for s in inputs]
        sources = [str(p.resolve()) for p in paths]
        names = _unique_names([Path(s) for s in sources])
        for p in sources:
            check_outside_input(p, out_dir)
    seen = {}
    for given, src in zip(inputs, sources):
        if src in seen:
            raise InputError(None, f"{given!r} is given twice (also as {seen[src]!r})", "pass each input once")
        seen[src] = given
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(out_dir, f"inputs would share the output name(s) {', '.join(dup)}", "rename them, or run them as separate batches into different --out folders")
    return [BatchItem(str(g), s, n, step.output(out_dir, n)) for g, s, n in zip(inputs, sources, names)]


def _normal_case(text) -> str:
    """``"sine:007"`` → ``"sine:7"``; a case that does not parse stays as it is (it fails when it runs)."""
    try:
        profile, seed = parse_case(text)
    except InputError:
        return str(text)
    return f"{profile}:{seed}"


def _unique_names(paths: list[Path]) -> list[str]:
    names = [p.stem if p.suffix and not p.is_dir() else p.name for p in paths]
    return [f"{p.parent.name}_{n}" if names.count(n) > 1 else n for p, n in zip(paths, names)]


def input_fingerprint(paths) -> str:
    """A digest of the files at ``paths`` (recursively for folders): names, sizes, modification times.

    A changed, added or removed file changes it; reading the contents is not
    needed (a recording's frames can be gigabytes). Missing paths count as
    missing.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp()); _ = (d / "a.txt").write_text("1")
    >>> before = input_fingerprint([d])
    >>> _ = (d / "b.txt").write_text("2")
    >>> before == input_fingerprint([d])
    False
    """
    h = hashlib.sha256()
    for p in map(Path, paths):
        if p.is_dir():
            for root, dirs, files in os.walk(p):
                dirs.sort()
                for f in sorted(files):
                    st = os.stat(os.path.join(root, f))
                    h.update(f"{os.path.relpath(os.path.join(root, f), p)}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
        elif p.exists():
            st = p.stat()
            h.update(f"{p.name}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
        else:
            h.update(f"{p} missing\n".encode())
        h.update(b"\1")
    return h.hexdigest()


def _sources(step, item: BatchItem) -> list[Path]:
    own = [] if isinstance(step, EvaluateStep) else [Path(item.source)]
    return own + list(getattr(step, "extra_sources", lambda _: [])(item))


def _provenance_path(item: BatchItem) -> Path:
    return item.output.parent / PROVENANCE_DIR / f"{item.name}.json"


def _provenance(step, item: BatchItem) -> dict:
    return {"format": "jawgauge-batch-item/1", "step": step.title, "options": repr(step), "input": item.source,
            "output": str(item.output), "fingerprint": input_fingerprint(_sources(step, item))}


def _reason_to_redo(step, item: BatchItem, now: dict) -> str | None:
    """Why an existing output must be made again (``now``: this run's provenance record); None when it can be kept."""
    try:
        record = read_json(_provenance_path(item))
    except InputError:
        return "it has no readable record of the run that made it"
    if record.get("options") != now["options"] or record.get("step") != now["step"]:
        return "it was made with other options"
    if record.get("input") != now["input"] or record.get("fingerprint") != now["fingerprint"]:
        return "the input changed since"
    try:
        step.check_output(item.output)
    except InputError as exc:
        return f"it does not validate ({exc})"
    return None


# ---------------------------------------------------------------- one input
@dataclass(frozen=True)
class ItemResult:
    """What became of one input: a row of ``batch.csv``."""

    input: str
    status: str  # ok | skipped | failed | cancelled
    output: str
    seconds: float
    message: str
    worker: str = ""
    worker_peak_rss_MiB: float = float("nan")
    cpu_seconds: float = float("nan")
    traceback: str | None = None

    def row(self) -> list[str]:
        def num(x, fmt):
            return "" if x != x else format(x, fmt)

        return [self.input, self.status, self.output, num(self.seconds, ".3f"), " ".join(self.message.split()), self.worker,
                num(self.worker_peak_rss_MiB, ".1f"), num(self.cpu_seconds, ".3f")]


def run_item(step, item: BatchItem, force: bool = False) -> ItemResult:
    """Run ``step`` on one input, in whatever process calls it (a Dask worker): never raises for a bad input.

    Skips the input when its output exists, validates and was made from this
    input with these options (unless ``force``); otherwise runs the step,
    then writes the provenance record. An :class:`InputError`, a
    :class:`~jawgauge.io.ParameterError` (said with its flag) or any other
    exception becomes a ``failed`` result with its message (and, for an
    unexpected one, the traceback).
    """
    t0 = (time.perf_counter(), time.process_time())
    note = ""
    try:
        record = _provenance(step, item)  # the input as it was read
        if item.output.exists() and not force:
            reason = _reason_to_redo(step, item, record)
            if reason is None:
                return _result(item, "skipped", t0, "output exists and validates (pass --force to redo)")
            note = f" (made again: {reason})"
        _provenance_path(item).unlink(missing_ok=True)
        message = step.run(item)
        write_json(_provenance_path(item), {**record, "finished_utc": _utc_now()})
        return _result(item, "ok", t0, message + note)
    except InputError as exc:
        return _result(item, "failed", t0, str(exc))
    except ParameterError as exc:  # a bad option, said with its flag (the single command's wording)
        return _result(item, "failed", t0, str(exc.as_input_error()))
    except Exception as exc:  # a bug, not a bad input: keep going, keep the traceback
        return _result(item, "failed", t0, f"unexpected {type(exc).__name__}: {exc} (a bug: please report it with summary.json)",
                       traceback.format_exc())


def _result(item: BatchItem, status: str, t0: tuple, message: str, tb: str | None = None) -> ItemResult:
    """The row of an input that started at ``t0`` = (wall clock, this process's CPU clock)."""
    return ItemResult(item.input, status, str(item.output), time.perf_counter() - t0[0], message, _worker_name(), peak_rss_mib(),
                      time.process_time() - t0[1], tb)


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return "local"


def peak_rss_mib() -> float:
    """This process's peak resident memory so far, in MiB.

    On Linux the kernel's high-water mark of this program image (``VmHWM``):
    ``getrusage``'s ``ru_maxrss`` carries the parent's memory over a
    fork + exec, so every worker would report at least its parent's size.
    """
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 2**10  # kB
    except OSError:
        pass
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 2**10  # bytes on macOS, KiB elsewhere


def _utc_now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


# ----------------------------------------------------------------- the lock
LOCK_NAME = "lock"


@contextmanager
def batch_lock(out_dir):
    """Hold ``out_dir/.batch/lock`` (this process's pid and host) while a batch writes into ``out_dir``.

    A second batch into the same folder stops with an :class:`InputError`
    naming the process that holds it; a lock left by a process that is gone
    (on this host) is taken over.
    """
    lock = Path(out_dir) / PROVENANCE_DIR / LOCK_NAME
    lock.parent.mkdir(parents=True, exist_ok=True)
    mine = f"{os.getpid()} {socket.gethostname()}\n"
    while True:
        try:
            fd = os.open(lock, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            holder = _lock_holder(lock)
            if holder is not None:
                pid, host = holder
                raise InputError(lock, f"another batch (pid {pid} on {host}) is writing into {out_dir}",
                                 "wait for it to finish, or choose another --out; if that process is gone, delete the lock file") from None
            lock.unlink(missing_ok=True)  # stale: its process is gone
            continue
        with os.fdopen(fd, "w") as fh:
            fh.write(mine)
        break
    try:
        yield lock
    finally:
        try:
            if lock.read_text() == mine:
                lock.unlink()
        except OSError:
            pass


def _lock_holder(lock: Path) -> tuple[int, str] | None:
    """The (pid, host) of a lock's live holder; None when the lock is stale (its process on this host is gone, or it is unreadable)."""
    try:
        pid_text, host = lock.read_text().split()
        pid = int(pid_text)
    except (OSError, ValueError):
        return None  # half-written or removed meanwhile: taken as stale
    if host != socket.gethostname():
        return pid, host  # a process on another machine cannot be checked from here
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None
    except PermissionError:
        pass  # it exists, under another user
    return pid, host


# --------------------------------------------------------------- the engine
@dataclass(frozen=True)
class Engine:
    """A connected Dask client and what it runs on."""

    client: object
    scheduler: str
    dashboard: str | None
    workers: int
    threads: int
    local: bool
    startup_seconds: float

    def describe(self) -> str:
        where = f"a local cluster of {self.workers} worker process(es)" if self.local else f"the cluster at {self.scheduler} ({self.workers} workers, {self.threads} threads)"
        return f"{where}; dashboard {self.dashboard or 'off (install bokeh for it)'}"


def _distributed():
    try:
        import distributed
    except ImportError:
        raise InputError(None, "jawgauge batch runs on Dask distributed, which is not installed", INSTALL_HINT) from None
    return distributed


@contextmanager
def open_engine(scheduler: str | None = None, *, workers: int | None = None, scheduler_file=None, dashboard_address: str = ":8787", timeout_s: float = 30.0):
    """A :class:`distributed.Client` on a scheduler's address (or scheduler file), else on a new local cluster.

    The local cluster has ``workers`` single-threaded worker processes
    (default: one per CPU this process may use), a nanny each that restarts a
    worker that dies, and progress bars off in the workers. The client and
    any cluster it started are closed on exit.
    """
    distributed = _distributed()
    t0 = time.perf_counter()
    cluster = None
    if scheduler and scheduler_file:
        raise InputError(None, "both --scheduler and --scheduler-file were given", "give one of them")
    if (scheduler or scheduler_file) and workers is not None:
        raise InputError(None, "--workers sets the size of a local cluster, but a scheduler was given",
                         "leave out --workers (the cluster's own workers run the inputs), or leave out --scheduler")
    if scheduler or scheduler_file:
        try:
            client = distributed.Client(scheduler, scheduler_file=None if scheduler_file is None else str(scheduler_file), timeout=f"{timeout_s}s")
        except (OSError, TimeoutError, ValueError) as exc:
            where = scheduler or scheduler_file
            raise InputError(None, f"cannot reach the Dask scheduler at {where} ({exc})",
                             "start one with `dask scheduler` and workers with `dask worker ADDRESS --nthreads 1`, or leave out --scheduler to run on this machine") from None
    else:
        from dask.system import CPU_COUNT

        n = CPU_COUNT if workers is None else int(workers)
        if n < 1:
            raise InputError(None, f"--workers {workers} is not a positive number", "give --workers 1 or more")
        cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=dashboard_address,
                                           env={"JAWGAUGE_PROGRESS": "0"})
        client = distributed.Client(cluster)
        _keep_sigint_from_the_workers(distributed, client)
    try:
        if cluster is None:
            _wait_for_a_worker(client, timeout_s)
        info = client.scheduler_info(n_workers=-1)
        ws = info.get("workers", {})
        engine = Engine(client, client.scheduler.address, client.dashboard_link if _has_dashboard(info) else None, len(ws),
                        sum(w.get("nthreads", 1) for w in ws.values()), cluster is not None, time.perf_counter() - t0)
        yield engine
    finally:
        client.close()
        if cluster is not None:
            cluster.sync(_stop_workers, list(cluster.workers.values()))
            cluster.close()


async def _stop_workers(nannies) -> None:
    """Stop the local workers, each once its running task (a cancelled batch's) has returned: a worker its nanny
    has to kill mid-task leaks its semaphores."""
    import asyncio

    await asyncio.gather(*(n.close(timeout=_STOP_TIMEOUT_S) for n in nannies))


#: how long a local worker may take to finish its running task when the batch stops (then it is killed)
_STOP_TIMEOUT_S = 120.0


def _keep_sigint_from_the_workers(distributed, client) -> None:
    """Ctrl-C at a terminal goes to the whole process group: a local worker killed by it mid-task prints tracebacks
    and leaks its semaphores. The workers ignore SIGINT (a plugin: a worker the nanny restarts too), so that only
    this process gets it, and shuts the cluster down."""

    class IgnoreSigint(distributed.WorkerPlugin):
        name = "jawgauge-ignore-sigint"

        def setup(self, worker):
            if threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGINT, signal.SIG_IGN)
            # a task the batch cancelled is logged as a warning in the worker: the batch's own message says it better
            logging.getLogger("distributed.worker.state_machine").setLevel(logging.ERROR)

    client.register_plugin(IgnoreSigint())


def _wait_for_a_worker(client, timeout_s: float) -> None:
    """A scheduler without workers would take the inputs and never run them: wait for one, then give up clearly."""
    try:
        client.wait_for_workers(1, timeout=timeout_s)
    except TimeoutError:
        raise InputError(None, f"the Dask scheduler at {client.scheduler.address} has had no worker for {timeout_s:g} s",
                         "start workers with `dask worker ADDRESS --nthreads 1` (jawgauge installed), then run the batch again") from None


def _has_dashboard(info: dict) -> bool:
    return "dashboard" in info.get("services", {})


# ------------------------------------------------------------------ a batch
@dataclass(frozen=True, eq=False)
class BatchSummary(JsonReport):
    """A batch's ``summary.json`` (``jawgauge-batch/1``, docs/batch.md): counts, seconds, engine, workers, failures, versions."""


@dataclass(frozen=True)
class BatchResult:
    """A finished batch: one row per input (in input order), the summary, and where both were written."""

    rows: tuple
    summary: BatchSummary
    csv_path: Path
    json_path: Path

    def to_json(self) -> dict:
        """summary.json."""
        return self.summary.to_json()

    @property
    def failed(self) -> list[ItemResult]:
        return [r for r in self.rows if r.status in ("failed", "cancelled")]


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`run_batch`: ``finished`` of ``total`` inputs were done; the table at ``csv_path`` lists the rest as cancelled."""

    def __init__(self, finished: int, total: int, csv_path: Path):
        super().__init__(f"interrupted after {finished} of {total}")
        self.finished, self.total, self.csv_path = finished, total, csv_path


def run_batch(engine: Engine, step, items: list[BatchItem], out_dir, *, force: bool = False, show_progress: bool | None = None) -> BatchResult:
    """Run ``step`` on every item on the engine's workers; write ``out_dir/batch.csv`` and ``out_dir/summary.json``.

    One task per input, submitted together; the scheduler hands each worker
    the next input as it finishes one. Interrupted (Ctrl-C), the tasks are
    cancelled, the table lists the unfinished inputs as ``cancelled``, and
    :class:`BatchInterrupted` (a :class:`KeyboardInterrupt`) says how many
    were finished: run the batch again to resume.
    """
    distributed = _distributed()
    t0 = time.perf_counter()
    _warm_up(engine, step)
    warmup_s = time.perf_counter() - t0
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    token = uuid.uuid4().hex[:8]
    slug = step.title.replace(" ", "-")
    futures = {engine.client.submit(run_item, step, item, force, key=f"{slug}-{token}-{i}", pure=False): i for i, item in enumerate(items)}
    rows: list[ItemResult | None] = [None] * len(items)
    bar = progress(total=len(items), desc=f"batch {step.title}", unit="input", enabled=show_progress)
    try:
        for fut in distributed.as_completed(futures):
            i = futures[fut]
            rows[i] = _collect(fut, items[i])
            bar.update(1)
    except KeyboardInterrupt:
        engine.client.cancel(list(futures))
        done = _write_outputs(engine, step, items, _fill(rows, items, "cancelled", "interrupted before it finished"), out_dir, (time.perf_counter() - t0, warmup_s), force)
        raise BatchInterrupted(sum(r is not None for r in rows), len(items), done.csv_path) from None
    finally:
        bar.close()
    return _write_outputs(engine, step, items, rows, out_dir, (time.perf_counter() - t0, warmup_s), force)


def _warm_up(engine: Engine, step) -> None:
    """Import the step's modules on every worker at once (so that an input's seconds are its own work), and check
    that every worker runs this jawgauge: a worker without it, or with another version, stops the batch before it starts."""
    from .. import __version__

    try:
        versions = engine.client.run(import_modules, step.modules)
    except Exception as exc:
        raise InputError(None, f"the workers cannot import {', '.join(step.modules)} ({type(exc).__name__}: {exc})",
                         f"install jawgauge {__version__} on every worker: {INSTALL_HINT}") from None
    other = {w: v for w, v in versions.items() if v != __version__}
    if other:
        w, v = next(iter(other.items()))
        raise InputError(None, f"{len(other)} worker(s) run jawgauge {v} (e.g. {w}), this client {__version__}",
                         f"install jawgauge {__version__} on every worker")


def import_modules(names) -> str:
    """Import ``names`` in this process; jawgauge's version."""
    import importlib

    for name in names:
        importlib.import_module(name)
    from .. import __version__

    return __version__


def _collect(fut, item: BatchItem) -> ItemResult:
    """The item's result, or a ``failed`` row when the task itself failed (a worker died, the scheduler lost it)."""
    try:
        return fut.result()
    except Exception as exc:
        return ItemResult(item.input, "failed", str(item.output), float("nan"),
                          f"the task failed on the cluster ({type(exc).__name__}: {exc}); a worker may have died (out of memory?)",
                          traceback="".join(traceback.format_exception(exc)))


def _fill(rows, items, status: str, message: str) -> list[ItemResult]:
    return [r if r is not None else ItemResult(it.input, status, str(it.output), float("nan"), message) for r, it in zip(rows, items)]


def _write_outputs(engine: Engine, step, items, rows, out_dir: Path, seconds: tuple, force: bool) -> BatchResult:
    rows = tuple(_fill(rows, items, "cancelled", "not run"))
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(BATCH_COLUMNS)
    writer.writerows(r.row() for r in rows)
    csv_path = atomic_write_text(out_dir / "batch.csv", buf.getvalue())
    summary = BatchSummary(_summary(engine, step, rows, out_dir, seconds, force))
    json_path = write_json(out_dir / "summary.json", summary)
    return BatchResult(rows, summary, csv_path, json_path)


def _summary(engine: Engine, step, rows, out_dir: Path, seconds: tuple, force: bool) -> dict:
    wall_s, warmup_s = seconds
    counts = {s: sum(r.status == s for r in rows) for s in ("ok", "skipped", "failed", "cancelled")}
    workers: dict[str, dict] = {}
    for r in rows:
        if r.worker:
            w = workers.setdefault(r.worker, {"inputs": 0, "seconds": 0.0, "cpu_seconds": 0.0, "peak_rss_MiB": 0.0})
            w["inputs"] += 1
            w["seconds"] += r.seconds
            w["cpu_seconds"] += r.cpu_seconds
            w["peak_rss_MiB"] = max(w["peak_rss_MiB"], r.worker_peak_rss_MiB)
    done = [r.seconds for r in rows if r.status == "ok"]
    return {
        "format": BATCH_FORMAT,
        "step": step.title,
        "options": repr(step),
        "out": str(out_dir),
        "force": force,
        "inputs": len(rows),
        **counts,
        "wall_seconds": wall_s,
        "warmup_seconds": warmup_s,
        "work_seconds": float(sum(done)),
        "work_cpu_seconds": float(sum(r.cpu_seconds for r in rows if r.status == "ok")),
        "longest_input_seconds": float(max(done)) if done else None,
        "engine": {"scheduler": engine.scheduler, "dashboard": engine.dashboard, "local_cluster": engine.local, "workers": engine.workers,
                   "threads": engine.threads, "startup_seconds": engine.startup_seconds},
        "workers": workers,
        "client_peak_rss_MiB": peak_rss_mib(),
        "failures": [{"input": r.input, "message": r.message, "traceback": r.traceback} for r in rows if r.status in ("failed", "cancelled")],
        "versions": _versions(),
        "finished_utc": _utc_now(),
    }


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in ("jawgauge", "dask", "distributed"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def read_batch_csv(path) -> list[dict]:
    """The rows of a ``batch.csv`` as dicts of strings (the file is RFC 4180 CSV: messages are quoted where they hold commas).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "batch.csv"
    >>> _ = p.write_text('input,status,output,seconds,message,worker,worker_peak_rss_MiB\\na.TXT,failed,out/a,0.1,"a.TXT: bad, really. Fix: x",local,90.0\\n')
    >>> read_batch_csv(p)[0]["message"]
    'a.TXT: bad, really. Fix: x'
    """
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


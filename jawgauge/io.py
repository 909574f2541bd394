"""Whole-or-nothing output and strict, line-aware CSV input.

Every file jawgauge writes goes through :func:`atomic_write_bytes` (temp file in
the same folder + ``os.replace``), so a crash never leaves half a file behind.
Every CSV it reads goes through :func:`read_csv_columns`, which names the file,
the line and the fix for anything it cannot take as it is.
"""

from __future__ import annotations

import csv
import errno
import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np

__all__ = [
    "InputError",
    "FileSystemError",
    "file_system_error",
    "ParameterError",
    "atomic_write_bytes",
    "atomic_write_text",
    "write_json",
    "write_csv",
    "atomic_directory",
    "read_csv_columns",
    "csv_header",
    "read_json",
    "read_input_bytes",
    "check_rows",
    "not_increasing",
    "format_csv",
]


class InputError(ValueError):
    """Bad input: the message names the file, the line (or frame) and the fix."""

    def __init__(self, path, problem: str, fix: str, line: int | None = None, what: str = "line"):
        self.path = Path(path) if path is not None else None
        self.line = line
        self.problem = problem
        self.fix = fix
        where = f"{self.path}" if self.path is not None else "<input>"
        if line is not None:
            where += f", {what} {line}"
        super().__init__(f"{where}: {problem}. Fix: {fix}")


#: what the operating system's refusals mean to a user, and what to do: errno → (problem, fix)
_FILE_SYSTEM_FAULTS = {
    errno.ENOSPC: ("no space is left on the device", "free some space there, or write to another disk"),
    errno.EDQUOT: ("the disk quota is exhausted", "free some space there, or write to another disk"),
    errno.EROFS: ("the file system is read-only", "write to a folder on a writable disk"),
    errno.EACCES: ("permission denied", "write to a folder you may write to, or change its permissions"),
    errno.EPERM: ("the operation is not permitted", "write to a folder you may write to, or change its permissions"),
    errno.ENOENT: ("the path vanished while jawgauge was using it (removed, or its disk unmounted)", "check that the path is still there, then run the command again"),
}


class FileSystemError(Exception):
    """The system refused a file operation (disk full, read-only, permission, a path that vanished): a user's error.

    ``path`` is the file the user named (not a temporary file), ``errno`` the system's error number.

    Examples
    --------
    >>> print(FileSystemError("out/angles.csv", errno.ENOSPC))
    out/angles.csv: no space is left on the device. Fix: free some space there, or write to another disk
    """

    def __init__(self, path, error_number: int, detail: str = ""):
        self.path = Path(path) if path is not None else None
        self.errno = error_number
        problem, self.fix = _FILE_SYSTEM_FAULTS[error_number]
        self.problem = problem + (f" ({detail})" if detail else "")
        super().__init__(f"{self.path if self.path is not None else '<output>'}: {self.problem}. Fix: {self.fix}")


def file_system_error(exc: OSError, path=None) -> FileSystemError | None:
    """``exc`` as a :class:`FileSystemError` naming ``path`` (default the path the system named), or None if it is no such fault."""
    if isinstance(exc, FileSystemError):
        return exc
    if not isinstance(exc, OSError) or exc.errno not in _FILE_SYSTEM_FAULTS:
        return None
    where = path if path is not None else exc.filename
    detail = f"at {exc.filename}" if path is not None and exc.filename and Path(exc.filename) != Path(path) and exc.errno == errno.ENOENT else ""
    return FileSystemError(where, exc.errno, detail)


@contextmanager
def naming_the_output(path):
    """Turn the system's refusal (:func:`file_system_error`) inside the block into a :class:`FileSystemError` naming ``path``."""
    try:
        yield
    except OSError as exc:
        fault = file_system_error(exc, path)
        if fault is None:
            raise
        raise FileSystemError(path, fault.errno) from exc


class ParameterError(ValueError):
    """A parameter value a library function cannot use, in the library's words (no command-line flags).

    ``problem`` and ``fix`` name the parameter as ``{name}``: from Python that
    reads as the parameter itself (``rate_hz``); the front door turns the
    error into an :class:`InputError` with the command-line flag there
    (:meth:`as_input_error`, ``--rate-hz``), which is where the wording of the
    CLI lives. A text that names further parameters lists them in ``others``
    and writes each as ``{parameter}`` (``{speed_m_per_s}``).

    Examples
    --------
    >>> e = ParameterError("rate_hz", "{name} 0 is not a positive sample rate", "give the rate in Hz")
    >>> str(e)
    'rate_hz 0 is not a positive sample rate. Fix: give the rate in Hz'
    >>> str(e.as_input_error())
    '<input>: --rate-hz 0 is not a positive sample rate. Fix: give the rate in Hz'
    >>> e = ParameterError("min_dwell_s", "no stop", "lower {name} or raise {speed_m_per_s}", others=("speed_m_per_s",))
    >>> str(e)
    'no stop. Fix: lower min_dwell_s or raise speed_m_per_s'
    >>> str(e.as_input_error(flag_of={"speed_m_per_s": "--speed"}.get))
    '<input>: no stop. Fix: lower --min-dwell-s or raise --speed'
    """

    def __init__(self, parameter: str, problem: str, fix: str, *, path=None, line: int | None = None, what: str = "line",
                 others: tuple[str, ...] = ()):
        self.parameter, self.problem, self.fix = parameter, problem, fix
        self.others = tuple(others)  # further parameters the text names, each as {parameter}
        self.where = {"path": path, "line": line, "what": what}  # the file (and line or frame) the value was used on, if any
        text = f"{self._said(problem, _same_name)}. Fix: {self._said(fix, _same_name)}"
        if path is not None or line is not None:
            text = str(self._input_error(_same_name))
        super().__init__(text)

    @property
    def parameters(self) -> tuple[str, ...]:
        """Every parameter the text names, the one at fault first."""
        return (self.parameter, *self.others)

    def _said(self, text: str, name_of) -> str:
        text = text.replace("{name}", name_of(self.parameter))
        for other in self.others:
            text = text.replace("{" + other + "}", name_of(other))
        return text

    def _input_error(self, name_of) -> InputError:
        path = self.where["path"]
        if isinstance(path, str):  # a path may name the parameter too (``{name} chessboard:9x6``)
            path = self._said(path, name_of)
        return InputError(path, self._said(self.problem, name_of), self._said(self.fix, name_of), self.where["line"], self.where["what"])

    def as_input_error(self, flag: str | None = None, *, flag_of=None) -> InputError:
        """The same error for the command line: each parameter becomes its flag.

        ``flag`` is the flag of :attr:`parameter`, ``flag_of(parameter)`` that of
        any parameter (None where there is none); the default is ``--`` + the
        parameter, '_' → '-'.
        """
        def name_of(parameter: str) -> str:
            given = flag if parameter == self.parameter and flag else (flag_of(parameter) if flag_of is not None else None)
            return given or "--" + parameter.replace("_", "-")
        return self._input_error(name_of)


def _same_name(parameter: str) -> str:
    return parameter


# --------------------------------------------------------------------- output
def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` whole or not at all (temp file + rename)."""
    path = Path(path)
    with naming_the_output(path):
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file ordinary permissions
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
    return path


def atomic_write_text(path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def _json_default(obj):
    if hasattr(obj, "to_json"):  # a step's typed result writes its own document
        return obj.to_json()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _finite_or_none(obj):
    """JSON has no NaN/inf: write them as null rather than emitting invalid JSON."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_or_none(v) for v in obj]
    return obj


def write_json(path, obj) -> Path:
    """Write ``obj`` as indented, strictly valid JSON (NaN/inf become null)."""
    text = json.dumps(json.loads(json.dumps(obj, default=_json_default)), indent=2)
    # the round trip above turns numpy scalars into floats; now drop non-finite values
    text = json.dumps(_finite_or_none(json.loads(text)), indent=2, allow_nan=False)
    return atomic_write_text(path, text + "\n")


def format_csv(columns: Mapping[str, Sequence], formats: Mapping[str, str] | None = None) -> str:
    """Format equal-length columns as CSV text; ``None``/NaN cells are left empty."""
    names = list(columns)
    if not names:
        raise ValueError("no columns to write")
    arrays = [np.asarray(columns[n]) for n in names]
    n = len(arrays[0])
    if any(len(a) != n for a in arrays):
        raise ValueError("columns differ in length: " + ", ".join(f"{k}={len(a)}" for k, a in zip(names, arrays)))
    formats = dict(formats or {})
    cols_txt = []
    for name, a in zip(names, arrays):
        fmt = formats.get(name)
        if a.dtype.kind in "iub":
            cols_txt.append(a.astype(np.int64).astype(str))
        elif a.dtype.kind == "f":
            fmt = fmt or "%.10g"
            txt = np.char.mod(fmt, a)
            txt[~np.isfinite(a)] = ""
            cols_txt.append(txt)
        else:
            cols_txt.append(np.array(["" if v is None else _quoted(str(v)) for v in a]))
    body = "\n".join(",".join(row) for row in zip(*cols_txt)) if n else ""
    return ",".join(names) + "\n" + (body + "\n" if n else "")


def _quoted(text: str) -> str:
    """A text cell as RFC 4180 has it: quoted (quotes doubled) only when it holds a comma, quote or line break."""
    return '"' + text.replace('"', '""') + '"' if any(c in text for c in ',"\r\n') else text


def write_csv(path, columns: Mapping[str, Sequence], formats: Mapping[str, str] | None = None) -> Path:
    """Write equal-length columns to ``path`` as CSV, atomically."""
    return atomic_write_text(path, format_csv(columns, formats))


@contextmanager
def atomic_directory(path, overwrite: bool = False):
    """Build a folder under a temporary name and rename it into place on success.

    Yields the temporary folder. If the block raises, the temporary folder is
    removed and ``path`` is left as it was.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise InputError(path, "the output folder already exists", "choose a new output path or remove the folder first")
    with naming_the_output(path):
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        # a file inside refused by the system is named by the folder the user asked for, not the temporary one
        with naming_the_output(path):
            try:
                yield tmp
            except FileSystemError as exc:
                raise FileSystemError(path, exc.errno) from exc
            os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes 0700
            if path.exists():
                shutil.rmtree(path)
            os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


# ---------------------------------------------------------------------- input
def read_json(path) -> dict:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(path, "the file does not exist", "check the path") from None
    except UnicodeDecodeError:
        raise InputError(path, "the file is not UTF-8 text", "write it as UTF-8 JSON") from None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(path, f"invalid JSON ({exc.msg})", "repair or regenerate the file", line=exc.lineno) from None
    if not isinstance(obj, dict):
        raise InputError(path, "the top level is not a JSON object", "write a JSON object {...}")
    return obj


def check_rows(path, bad, problem, fix: str, *, lines=None) -> None:
    """Raise :class:`InputError` at the first data row where ``bad`` is true.

    Every reader checks its columns the same way: find the first offending
    row, say what is wrong with it, name its line and the fix.

    Parameters
    ----------
    path : path-like
        The file, for the message.
    bad : (N,) bool array
        One entry per data row.
    problem : str or callable
        What is wrong; a callable is given the row index ``i`` and returns
        the text (to quote the row's values).
    fix : str
        What to do about it.
    lines : sequence of int, optional
        The line number of each row; default that of a header-first CSV,
        ``i + 2`` (line 1 is the header).

    Examples
    --------
    >>> stage = np.array([0, 1, 3])
    >>> check_rows("truth.csv", ~np.isin(stage, (-1, 0, 1)), lambda i: f"stage {stage[i]} is not -1, 0 or 1", "label stages -1, 0 or 1")
    Traceback (most recent call last):
    ...
    jawgauge.io.InputError: truth.csv, line 4: stage 3 is not -1, 0 or 1. Fix: label stages -1, 0 or 1
    """
    rows = np.flatnonzero(np.asarray(bad))
    if rows.size:
        i = int(rows[0])
        raise InputError(path, problem(i) if callable(problem) else problem, fix, line=int(lines[i]) if lines is not None else i + 2)


def not_increasing(values) -> np.ndarray:
    """Per row, whether it fails to increase on the row before (the first row never does).

    Examples
    --------
    >>> not_increasing(np.array([0.0, 0.1, 0.1, 0.05])).tolist()
    [False, False, True, True]
    """
    values = np.asarray(values)
    return np.concatenate([[False], np.diff(values) <= 0]) if values.size else np.zeros(0, bool)


def check_outside_input(source, *outputs, option: str = "--out") -> None:
    """An :class:`InputError` if an output is the input itself or lies inside an input folder (inputs are never modified).

    Examples
    --------
    >>> import tempfile
    >>> d = Path(tempfile.mkdtemp())
    >>> check_outside_input(d / "video.mp4", d / "angles.csv")
    >>> check_outside_input(d / "video.mp4", d / "video.mp4")
    Traceback (most recent call last):
    ...
    jawgauge.io.InputError: ...video.mp4: the output would be written inside the input ...video.mp4. Fix: choose --out outside the input (the input is never modified)
    """
    src = Path(source).resolve()
    for out in map(Path, outputs):
        target = out.resolve()
        if target == src or (src.is_dir() and src in target.parents):
            raise InputError(out, f"the output would be written inside the input {source}", f"choose {option} outside the input (the input is never modified)")


def read_input_bytes(path, what: str, fix_missing: str) -> bytes:
    """The bytes of an input file, or :class:`InputError` if it is missing or a folder.

    ``what`` names the expected file ("a CSV file"), ``fix_missing`` says what to do if it does not exist.
    """
    path = Path(path)
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise InputError(path, "the file does not exist", fix_missing) from None
    except IsADirectoryError:
        raise InputError(path, f"expected {what} but found a folder", f"point to {what}") from None


def _split_unit(name: str) -> tuple[str, str]:
    base, _, unit = name.rpartition("_")
    return (base, unit) if base else (name, "")


def read_csv_columns(
    path,
    required: Sequence[str],
    optional: Sequence[str] = (),
    integer: Sequence[str] = (),
    allow_empty_cells: Sequence[str] = (),
    increasing: str | None = None,
    allow_empty: bool = False,
    known_extra: Callable[[str], bool] | None = None,
    text: Sequence[str] = (),
) -> dict[str, np.ndarray]:
    """Read a header-first CSV into float (or int) columns, strictly.

    Parameters
    ----------
    path : path-like
        The CSV file.
    required, optional : sequence of str
        Column names with their unit suffix (``t_s``, ``motor_angle_deg``).
        A column whose base name matches but whose unit differs (``t_ms``)
        is reported as an unknown unit; a missing required column is reported
        with the columns that were found.
    integer : sequence of str
        Columns parsed as integers.
    allow_empty_cells : sequence of str
        Columns where an empty cell means "no value" (NaN); elsewhere an
        empty cell is an error.
    increasing : str, optional
        Column that must be strictly increasing (timestamps, frame numbers).
    allow_empty : bool
        Accept a file with a header and no rows.
    text : sequence of str
        Columns kept as text (file names; a cell may be quoted as RFC 4180 has it).

    Returns
    -------
    dict of str to ndarray
        One array per column that is present.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "jaw.csv"
    >>> _ = p.write_text("t_s,jaw_angle_deg\\n0,1.5\\n0.001,1.6\\n")
    >>> read_csv_columns(p, ["t_s", "jaw_angle_deg"], increasing="t_s")["jaw_angle_deg"]
    array([1.5, 1.6])
    """
    path = Path(path)
    lines = _csv_lines(path, required)
    header = _csv_header(path, lines[0], list(required), list(optional))
    rows = lines[1:]
    if not rows and not allow_empty:
        raise InputError(path, "the stream is empty (a header but no data rows)", "record at least one sample, or leave the file out", line=2)
    cells = _csv_cells(path, rows, len(header))
    out: dict[str, np.ndarray] = {}
    for name in list(required) + list(optional):
        if name in header:
            j = header.index(name)
            col = [c[j].strip() for c in cells]
            if name in text:
                out[name] = np.array(col, dtype=object)
            else:
                out[name] = _parse_column(path, name, col, name in integer, name in allow_empty_cells)
    if increasing is not None and increasing in out and len(out[increasing]) > 1:
        _check_increasing(path, increasing, out[increasing])
    return out


def csv_header(path, expected: Sequence[str] = ()) -> list[str]:
    """The column names of a header-first CSV (its first line), stripped; checked as :func:`read_csv_columns` does.

    ``expected`` names columns the file should have, for the message when it has no header.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "hand.csv"
    >>> _ = p.write_text("t_s, x_m ,y_m\\n0,1,2\\n")
    >>> csv_header(p)
    ['t_s', 'x_m', 'y_m']
    """
    path = Path(path)
    return _csv_header(path, _csv_lines(path, list(expected) or ["..."])[0], [], [])


def _csv_lines(path: Path, required: Sequence[str]) -> list[str]:
    """The file's lines (UTF-8, a BOM dropped, no line ends); the first is a non-blank header."""
    raw = read_input_bytes(path, "a CSV file", "check the path, or write the file")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise InputError(path, "the file is not UTF-8 text", "save it as UTF-8 CSV", line=line) from None
    if "\x00" in text:
        line = text[: text.index("\x00")].count("\n") + 1
        raise InputError(path, "the file contains NUL bytes (binary or corrupt)", "regenerate the CSV file", line=line)
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    lines = [ln.rstrip("\r") for ln in lines]
    if not lines or not lines[0].strip():
        raise InputError(path, "the file is empty (no header line)", "write a header line: " + ",".join(required), line=1)
    return lines


def _csv_header(path: Path, line: str, required: list[str], optional: list[str]) -> list[str]:
    """The column names of the header line, checked: unique, every required one there, no known name in an unknown unit."""
    header = [h.strip() for h in line.split(",")]
    if len(set(header)) != len(header):
        dup = sorted({h for h in header if header.count(h) > 1})
        raise InputError(path, f"duplicate column names {dup}", "give each column a unique name", line=1)
    by_base = {}
    for h in header:
        by_base.setdefault(_split_unit(h)[0], []).append(h)
    for name in required + optional:
        if name in header:
            continue
        base, unit = _split_unit(name)
        candidates = [h for h in by_base.get(base, []) if h != name]
        if candidates:
            got_unit = _split_unit(candidates[0])[1]
            raise InputError(
                path,
                f"column '{candidates[0]}' has unit '{got_unit}', which jawgauge does not know here",
                f"convert it to '{unit}' and name the column '{name}'",
                line=1,
            )
        if name in required:
            raise InputError(
                path,
                f"required column '{name}' is missing (found: {', '.join(header)})",
                f"add a '{name}' column",
                line=1,
            )
    return header


def _csv_cells(path: Path, rows: list[str], ncol: int) -> list[list[str]]:
    """The data rows split into fields; a row with another field count than the header's is an error."""
    cells = []
    for i, ln in enumerate(rows):
        # a quoted text cell (a file name holding a comma) is split as RFC 4180 has it
        parts = next(csv.reader([ln])) if '"' in ln else ln.split(",")
        if len(parts) != ncol:
            lineno = i + 2
            last = lineno == len(rows) + 1
            problem = f"{len(parts)} fields where the header has {ncol}"
            if last and len(parts) < ncol:
                problem += " (the file looks truncated)"
            raise InputError(path, problem, "complete or remove this row; every row needs one value per column", line=lineno)
        cells.append(parts)
    return cells


def _check_increasing(path: Path, name: str, values: np.ndarray) -> None:
    """InputError at the first row where column ``name`` does not strictly increase."""
    check_rows(
        path,
        not_increasing(values),
        lambda i: f"'{name}' is not strictly increasing: {'duplicate' if values[i] - values[i - 1] == 0 else 'decreasing'} "
                  f"value {values[i]!r} after {values[i - 1]!r}",
        "sort the rows by time and drop repeated samples",
    )


def _parse_column(path, name, col, is_int, empty_ok):
    """Convert one column of strings; fast path first, exact diagnosis on failure."""
    if not is_int:
        try:
            values = np.asarray(col, dtype=np.float64) if col else np.empty(0)
            finite = np.isfinite(values)
            if finite.all():
                return values
        except ValueError:
            pass
    values = np.empty(len(col), dtype=np.int64 if is_int else np.float64)
    for i, s in enumerate(col):
        if s == "" and empty_ok and not is_int:
            values[i] = np.nan
            continue
        try:
            v = int(s) if is_int else float(s)
        except ValueError:
            if is_int:
                try:
                    fv = float(s)
                except ValueError:
                    fv = None
                if fv is not None and fv.is_integer():
                    values[i] = int(fv)
                    continue
            raise InputError(
                path,
                f"column '{name}' holds '{s}', which is not {'an integer' if is_int else 'a number'}",
                "write a plain decimal number",
                line=i + 2,
            ) from None
        if not is_int and not math.isfinite(v):
            raise InputError(path, f"column '{name}' holds a non-finite value '{s}'", "remove the sample or replace it with a measured value", line=i + 2)
        values[i] = v
    return values

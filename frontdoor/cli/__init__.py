"""The front door: ``jawgauge COMMAND ...``.

Every command prints a one-line summary and writes machine-readable results
(CSV/JSON) beside its human output. Bad input ends with exit code 2 and a
message that names the file, the line or frame, and the fix; a file operation
the system refuses (disk full, read-only, permission, a path gone) with exit
code 4, naming the path and the fix.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from pathlib import Path

from .. import __version__
from ..io import FileSystemError, InputError, ParameterError, file_system_error

# Commands in the order `jawgauge --help` lists them; each is a module in
# jawgauge.commands exposing register(subparsers).
COMMANDS = (
    "demo",
    "simulate",
    "info",
    "import",
    "calibrate",
    "measure",
    "sync",
    "train",
    "evaluate",
    "diagnose",
    "identify",
    "batch",
    "track-markers",
    "repeatability",
    "filter-tremor",
    "teleop",
    "view",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jawgauge",
        description="A camera as a ground-truth angle sensor for cable-driven surgical instruments.",
    )
    parser.add_argument("--version", action="version", version=f"jawgauge {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        module = "import_" if name == "import" else name.replace("-", "_")  # `import` is a Python keyword
        importlib.import_module(f"..commands.{module}", __package__).register(sub)
    return parser


#: exit code when the system refused a file operation (disk full, read-only, permission denied, a path that vanished)
EXIT_FILE_SYSTEM = 4
#: exit code when the reader of stdout went away (`jawgauge info REC | head`): 128 + SIGPIPE, as Unix tools end
EXIT_BROKEN_PIPE = 141
#: arguments that name a command's files, for the message of an unexpected error
_FILE_ARGS = ("recording", "recordings", "file", "input", "images", "test", "baseline", "model", "out")


def _check_rrd_option(args) -> None:
    """Every command's ``--rrd FILE`` is checked before any work: a name that is not ``*.rrd`` is an InputError."""
    rrd = getattr(args, "rrd", None)
    if rrd and Path(rrd).suffix != ".rrd":
        raise InputError(rrd, "a Rerun recording file ends in .rrd", f"name it e.g. {args.command}.rrd")


def _flag(parser: argparse.ArgumentParser, command: str, parameter: str) -> str | None:
    """The command's flag whose value is the library's ``parameter`` (``dest``), e.g. ``--dict`` for ``dictionary``; None if none."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction) and command in action.choices:
            for option in action.choices[command]._actions:
                if option.dest == parameter and option.option_strings:
                    return max(option.option_strings, key=len)
    return None


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        _check_rrd_option(args)
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"jawgauge {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except ParameterError as exc:  # a library's bad parameter: said with its command-line flag
        said = exc.as_input_error(flag_of=lambda parameter: _flag(parser, args.command, parameter))
        print(f"jawgauge {args.command}: error: {said}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"jawgauge {args.command}: interrupted; nothing was written", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader closed the pipe: stop quietly, and keep Python's exit flush from complaining again
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except (FileSystemError, OSError) as exc:
        # the system refused a file operation (disk full, read-only, permission, a path gone): the user's to fix
        fault = file_system_error(exc)
        if fault is None:
            return _internal_error(args, exc)
        print(f"jawgauge {args.command}: error: {fault}", file=sys.stderr)
        return EXIT_FILE_SYSTEM
    except Exception as exc:  # the last resort: every known failure is an InputError raised where it happens
        return _internal_error(args, exc)


def _internal_error(args, exc: Exception) -> int:
    if os.environ.get("JAWGAUGE_DEBUG"):
        raise exc
    print(f"jawgauge {args.command}: internal error: {type(exc).__name__}: {exc} ({_files(args)}). "
          "This is a bug in jawgauge: please report it with the command line (JAWGAUGE_DEBUG=1 shows the traceback)", file=sys.stderr)
    return 1


def _files(args) -> str:
    """The files the failed command was given, as the user gave them (``recording a, out b``)."""
    given = []
    for name in _FILE_ARGS:
        v = getattr(args, name, None)
        if v:
            given.append(f"{name} {', '.join(str(x) for x in (v if isinstance(v, (list, tuple)) else [v]))}")
    return "; ".join(given) or "no files"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

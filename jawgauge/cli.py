"""The front door: ``jawgauge COMMAND ...``.

Every command prints a one-line summary and writes machine-readable results
(CSV/JSON) beside its human output. Bad input ends with exit code 2 and a
message that names the file, the line or frame, and the fix.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from . import __version__
from .io import InputError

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
        importlib.import_module(f".commands.{module}", __package__).register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"jawgauge {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"jawgauge {args.command}: interrupted; nothing was written", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

"""The import graph of the front door (issue #24): a command imports what it uses, when it uses it.

Building the parser, ``--help`` of every command, a bad argument and ``info`` must not load the heavy
libraries (SciPy's signal/optimize, Rerun, OpenCV, scikit-learn, Matplotlib, Dask): each check runs in
a fresh interpreter, so what an earlier test imported cannot hide a regression. Speed itself is
measured in ``benchmarks/bench_startup.py``, not here.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import jawgauge

HEAVY = ("scipy.signal", "scipy.optimize", "rerun", "cv2", "sklearn", "matplotlib", "dask", "distributed")
SEED_SINE = Path(jawgauge.__file__).resolve().parent.parent / "samples" / "seed_sine"


def _loaded_after(code: str) -> list[str]:
    """The heavy modules in ``sys.modules`` after running ``code`` in a fresh interpreter."""
    probe = f"{code}\nimport json, sys\nprint(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def _main(argv: list[str]) -> str:
    """Code that runs ``jawgauge ARGV`` through ``main`` and swallows argparse's exit (for --help, bad arguments)."""
    return (
        "import contextlib, io, jawgauge.cli\n"
        "with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):\n"
        f"    try:\n        code = jawgauge.cli.main({argv!r})\n    except SystemExit as exc:\n        code = exc.code\n"
        "print('exit', code)"
    )


def test_the_probe_sees_a_heavy_import():
    # the check can fail: the simulator does pull scipy.signal in (through control.effects)
    assert "scipy.signal" in _loaded_after("import jawgauge.pipeline.simulate")


def test_building_the_parser_loads_no_heavy_module():
    assert _loaded_after("import jawgauge.cli\njawgauge.cli.build_parser()") == []


def test_help_of_every_command_loads_no_heavy_module():
    from jawgauge.cli import COMMANDS

    argvs = [["--help"]] + [[c, "--help"] for c in COMMANDS] + [["import", "mrd", "--help"], ["batch", "sync", "--help"]]
    code = "\n".join(_main(a) for a in argvs)
    assert _loaded_after(code) == []


def test_a_bad_argument_loads_no_heavy_module():
    assert _loaded_after(_main(["measure", "--no-such-option"])) == []
    assert _loaded_after(_main(["simulate", "out", "--profile", "no-such-profile"])) == []


@pytest.mark.skipif(not SEED_SINE.is_dir(), reason="samples/seed_sine is not in this tree")
def test_info_loads_only_what_validating_a_recording_needs():
    code = _main(["info", str(SEED_SINE)])
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys, json\nprint(json.dumps(sorted(sys.modules)))"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    exit_line, modules = out.stdout.strip().splitlines()[-2:]
    assert exit_line == "exit 0"
    loaded = json.loads(modules)
    assert [m for m in HEAVY if m in loaded] == []
    # no pipeline step, no wing: a recording is validated by the core alone
    assert [m for m in loaded if m.startswith(("jawgauge.pipeline.", "jawgauge.vision.", "jawgauge.calibration.", "jawgauge.rerun"))] == []

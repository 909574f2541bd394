"""How fast the front door answers: `jawgauge --help`, `info`, a bad argument, against `import numpy`.

Issue #24's target: ``--help``, ``info samples/seed_sine`` and a bad argument answer in at most
3x ``python -c "import numpy"``. Each command is a fresh process, timed by its wall clock from
start to exit, the median of ``--runs`` runs. This tree and a baseline tree (``--baseline-python``,
default ``/work/venvs/base/bin/python``, the Python that has the baseline's jawgauge installed) run
side by side in the same run, interleaved run by run, so that both meet the same load on a shared
machine; the ratio to ``import numpy`` (timed with the same interleaving) is printed beside each.

Then where the time goes: each command once more under ``python -X importtime``, its import time
summed per top-level package (self times, so nothing is counted twice), the largest first.

Run: ``python benchmarks/bench_startup.py [--quick] [--runs N] [--baseline-python PY]``
(``--quick``: 3 runs; ``--baseline-python ''``: this tree only).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

TREE = Path(__file__).resolve().parent.parent
# `python -c` puts the current folder on sys.path: run from an empty one, so no tree's folders shadow packages
CLI_CODE = "import sys; from jawgauge.cli import main; sys.exit(main(sys.argv[1:]))"


def cases(tree: Path) -> list[tuple[str, list[str]]]:
    """(label, python arguments) of what is timed; the sample is the tree's own."""
    sample = str(tree / "samples" / "seed_sine")
    return [
        ('python -c "import numpy"', ["-c", "import numpy"]),
        ("jawgauge --help", ["-c", CLI_CODE, "--help"]),
        ("jawgauge info samples/seed_sine", ["-c", CLI_CODE, "info", sample]),
        ("jawgauge measure --bogus (bad argument)", ["-c", CLI_CODE, "measure", "--bogus"]),
    ]


def tree_of(python: str) -> Path:
    """The source tree whose jawgauge this Python imports."""
    out = subprocess.run([python, "-c", "import jawgauge, pathlib; print(pathlib.Path(jawgauge.__file__).resolve().parent.parent)"],
                         capture_output=True, text=True, check=True, cwd=tempfile.gettempdir())
    return Path(out.stdout.strip())


def wall_s(python: str, argv: list[str], cwd: str) -> float:
    t0 = time.perf_counter()
    subprocess.run([python, *argv], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=cwd)
    return time.perf_counter() - t0


def import_profile(python: str, argv: list[str], cwd: str) -> list[tuple[str, float]]:
    """Import self-time per top-level package (seconds) of one run under ``-X importtime``, largest first."""
    out = subprocess.run([python, "-X", "importtime", *argv], capture_output=True, text=True, cwd=cwd)
    per_package: dict[str, float] = defaultdict(float)
    for line in out.stderr.splitlines():
        if not line.startswith("import time:") or "self [us]" in line:
            continue
        self_us = line.split(":", 1)[1].split("|")[0]
        name = line.rsplit("|", 1)[1].strip()
        package = name.split(".")[0]
        if package == "jawgauge" and name.count(".") >= 1:
            package = ".".join(name.split(".")[:2])  # jawgauge.pipeline, jawgauge.control, ...: the front door's own layers
        per_package[package] += int(self_us) / 1e6
    return sorted(per_package.items(), key=lambda kv: -kv[1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7, help="runs per command (median reported; default 7)")
    ap.add_argument("--quick", action="store_true", help="3 runs per command")
    ap.add_argument("--baseline-python", default="/work/venvs/base/bin/python",
                    help="Python of the baseline tree ('' for this tree only)")
    ap.add_argument("--top", type=int, default=6, help="packages listed per command in the import table")
    args = ap.parse_args(argv)
    runs = 3 if args.quick else args.runs

    pythons = {"this tree": sys.executable}
    if args.baseline_python:
        pythons["baseline"] = args.baseline_python
    trees = {side: tree_of(py) for side, py in pythons.items()}
    for side, tree in trees.items():
        print(f"{side}: {tree} ({pythons[side]})")
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}; {runs} runs per command, median wall time\n")

    cwd = tempfile.mkdtemp(prefix="bench_startup_")
    try:
        times: dict[tuple[str, str], list[float]] = defaultdict(list)
        for side, py in pythons.items():  # a first run of each, not timed: bytecode compiled, files in the page cache
            for _, a in cases(trees[side]):
                wall_s(py, a, cwd)
        for _ in range(runs):
            for i in range(len(cases(TREE))):
                for side, py in pythons.items():
                    label, a = cases(trees[side])[i]
                    times[(side, label)].append(wall_s(py, a, cwd))

        sides = list(pythons)
        numpy_label = cases(TREE)[0][0]
        med = {k: statistics.median(v) for k, v in times.items()}
        head = f"{'command':42s}" + "".join(f"{s + ' s':>14s}{'x numpy':>9s}" for s in sides)
        print(head)
        print("-" * len(head))
        for label, _ in cases(TREE):
            row = f"{label:42s}"
            for s in sides:
                row += f"{med[(s, label)]:14.3f}{med[(s, label)] / med[(s, numpy_label)]:9.2f}"
            print(row)
        print("\ntarget (issue #24): --help, info and a bad argument <= 3.00 x numpy")

        print("\nwhere the time goes: import self-time per package, one run under -X importtime (s)")
        for label, _ in cases(TREE)[1:]:
            for s in sides:
                a = dict(cases(trees[s]))[label]
                prof = import_profile(pythons[s], a, cwd)
                total = sum(t for _, t in prof)
                print(f"  {label} [{s}] all imports {total:.3f} s: " + ", ".join(f"{p} {t:.3f}" for p, t in prof[:args.top]))
    finally:
        os.rmdir(cwd)
    print(f"\nload average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Every Examples section in the package's docstrings runs and shows what it says."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest



def _modules():
    names = []
    for pkg in ("jawgauge", "jawgauge.importers", "jawgauge.pipeline", "jawgauge.vision", "jawgauge.control", "jawgauge.calibration", "jawgauge.validation"):
        mod = importlib.import_module(pkg)
        names.append(pkg)
        names += [f"{pkg}.{m.name}" for m in pkgutil.iter_modules(mod.__path__) if m.name not in ("__main__",)]
    names += ["jawgauge.cli", "jawgauge.commands"]  # the front door's, installed from frontdoor/ (not under jawgauge/'s folder)
    return sorted(set(names) - {"jawgauge.vision", "jawgauge.control", "jawgauge.calibration", "jawgauge.validation"})


@pytest.mark.parametrize("name", _modules())
def test_docstring_examples(name):
    mod = importlib.import_module(name)
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE, verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"

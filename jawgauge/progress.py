"""Progress bars that show on a terminal and stay quiet in CI or in a pipe.

``JAWGAUGE_PROGRESS=0`` in the environment turns them off as well: the local
cluster of ``jawgauge batch`` sets it for its worker processes, whose stderr
is the user's terminal, so that only the batch's own bar shows.
"""

from __future__ import annotations

import os
import sys

from tqdm.auto import tqdm

__all__ = ["progress"]


def _interactive() -> bool:
    return sys.stderr.isatty() and not os.environ.get("CI") and os.environ.get("JAWGAUGE_PROGRESS", "1") != "0"


def progress(iterable=None, *, desc: str = "", total: int | None = None, unit: str = "it", enabled: bool | None = None):
    """Wrap ``iterable`` in a progress bar on an interactive terminal only.

    Parameters
    ----------
    iterable : iterable, optional
        What to iterate over; ``None`` gives a manual bar (use ``.update``).
    desc, total, unit :
        Passed to tqdm.
    enabled : bool, optional
        Force the bar on or off; by default it shows only when stderr is a
        terminal, ``CI`` is not set and ``JAWGAUGE_PROGRESS`` is not ``0``.

    Examples
    --------
    >>> sum(progress(range(3), desc="adding", enabled=False))
    3
    """
    show = _interactive() if enabled is None else enabled
    return tqdm(iterable, desc=desc, total=total, unit=unit, disable=not show, leave=False, file=sys.stderr)

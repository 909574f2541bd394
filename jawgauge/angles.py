"""The ``jawgauge measure`` CSV: one row per frame, ``frame, time_s, angle_deg, theta_deg, sigma_deg, ok``
(and ``taper_deg`` for the jaw's axis, ``source`` — the image's file name — for an image folder).

docs/measure.md: ``angle_deg`` is the edge's orientation in the image,
CCW-positive, in (−90, 90]; ``theta_deg`` is relative to the zero reference;
``sigma_deg`` a 1-σ estimate; ``ok`` 0/1, and a frame without a trustworthy
edge has ``ok = 0`` and empty angle cells. The vision wing writes the file
(``MeasureResult.to_csv``); :func:`read_angles_csv` reads it back, strictly,
for whoever uses measured angles (``jawgauge sync``).

Examples
--------
>>> import tempfile, pathlib
>>> p = pathlib.Path(tempfile.mkdtemp()) / "angles.csv"
>>> _ = p.write_text("frame,time_s,angle_deg,theta_deg,sigma_deg,ok\\n0,0.00,12.5,0.0,0.01,1\\n2,0.10,,,,0\\n")
>>> c = read_angles_csv(p)
>>> c["frame"].tolist(), c["theta_deg"].tolist(), c["ok"].tolist()
([0, 2], [0.0, nan], [1, 0])
"""

from __future__ import annotations

import numpy as np

from .io import check_rows, read_csv_columns

__all__ = ["ANGLE_COLUMNS", "OPTIONAL_ANGLE_COLUMNS", "read_angles_csv"]

#: the columns of a ``jawgauge measure`` CSV, in contract order
ANGLE_COLUMNS = ("frame", "time_s", "angle_deg", "theta_deg", "sigma_deg", "ok")
#: columns some runs add: the angle between the jaw's sides (``--edge axis``), an image folder's file names
OPTIONAL_ANGLE_COLUMNS = ("taper_deg", "source")


def read_angles_csv(path) -> dict[str, np.ndarray]:
    """Read a ``jawgauge measure`` CSV into its columns.

    ``frame`` and ``ok`` are integers, the angles float with NaN in the
    empty cells of frames that are not ok (``time_s`` is NaN where the input had
    no timestamps and no ``--fps`` was given); the optional ``taper_deg`` likewise,
    and the optional ``source`` (an image folder's file names) text.

    Raises
    ------
    InputError
        Anything :func:`jawgauge.io.read_csv_columns` refuses (missing
        columns, frame numbers not increasing, ...), an ``ok`` other than 0 or
        1, or an ok frame without ``theta_deg``; naming the file and the line.
    """
    c = read_csv_columns(path, ANGLE_COLUMNS, optional=OPTIONAL_ANGLE_COLUMNS, integer=("frame", "ok"),
                         allow_empty_cells=("time_s", "angle_deg", "theta_deg", "sigma_deg", "taper_deg"), increasing="frame", text=("source",))
    check_rows(path, ~np.isin(c["ok"], (0, 1)), lambda i: f"ok is {c['ok'][i]}, not 0 or 1", "write ok as 0 or 1")
    check_rows(path, (c["ok"] == 1) & ~np.isfinite(c["theta_deg"]), "a frame marked ok has no theta_deg",
               "leave ok=0 for frames without an angle")
    return c

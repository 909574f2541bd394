"""Rerun for jawgauge: one import for the entity paths, the writer, the recording's streams, the layouts and the reader.

The pieces live apart, each with one job:

* :mod:`jawgauge.rerun_paths` — the entity-path contract (timelines, paths, docs/rerun.md);
* :mod:`jawgauge.rerun_writer` — :class:`RunLog`, the generic writer (series, frames,
  any archetype, text; whole or not at all), :class:`NullRunLog`;
* :mod:`jawgauge.rerun_recording` — a recording's own streams (drive, jaw, truth, stages), :func:`log_recording_rrd`;
* :mod:`jawgauge.rerun_blueprint` — the default layouts;
* :mod:`jawgauge.rerun_reader` — an .rrd read back.

What each step logs beyond a recording's streams (per-cycle errors, diagnosis
residuals, markers, the arm, the tremor filter) is logged by a ``log_*``
function beside that step in ``jawgauge.pipeline``. This module only re-exports.

Examples
--------
>>> import numpy as np, tempfile, pathlib
>>> out = pathlib.Path(tempfile.mkdtemp()) / "run.rrd"
>>> t_s = np.arange(1000) / 1000.0
>>> with RunLog(out) as log:
...     log_drive(log, t_s, np.sin(t_s), 0.1 * np.cos(t_s), np.sin(t_s))
>>> read_rrd(out)[DRIVE_MOTOR_ANGLE].rows
1000
"""

from __future__ import annotations

from . import rerun_blueprint, rerun_paths, rerun_reader, rerun_recording, rerun_writer
from .rerun_blueprint import *  # noqa: F403
from .rerun_paths import *  # noqa: F403
from .rerun_reader import *  # noqa: F403
from .rerun_recording import *  # noqa: F403
from .rerun_writer import *  # noqa: F403

__all__ = [*rerun_paths.__all__, *rerun_writer.__all__, *rerun_recording.__all__, *rerun_blueprint.__all__, *rerun_reader.__all__]

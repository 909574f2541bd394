"""The camera-to-drive clock model, shared by the synthetic camera, the sync and the viewer.

A recording has two clocks: the drive's (``drive.csv``, ``jaw.csv``) and the
camera's (``frames.csv``). They are related by an offset and a drift
(``docs/README.md``, "Clocks")::

    t_drive = t_cam · (1 + drift_ppm · 1e-6) + offset_s

Examples
--------
>>> c = ClockModel(offset_s=0.25, drift_ppm=100.0)
>>> float(c.to_drive(10.0))
10.251
>>> round(float(c.to_camera(c.to_drive(3.0))), 12)
3.0
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ClockModel", "CLOCK_MODEL"]

#: the model in words, as sync.json and meta.json state it
CLOCK_MODEL = "t_drive = t_cam*(1 + drift_ppm*1e-6) + offset_s"


@dataclass(frozen=True)
class ClockModel:
    """Camera clock → drive clock: ``t_drive = t_cam·(1 + drift_ppm·1e-6) + offset_s``.

    Parameters
    ----------
    offset_s : float
        Drive-clock time at camera time 0.
    drift_ppm : float
        How much faster the drive clock runs, in parts per million.
    """

    offset_s: float = 0.0
    drift_ppm: float = 0.0

    def __post_init__(self):
        if not (math.isfinite(self.offset_s) and math.isfinite(self.drift_ppm)):
            raise ValueError("offset_s and drift_ppm must be finite")

    @property
    def rate(self) -> float:
        """Drive seconds per camera second, ``1 + drift_ppm·1e-6``."""
        return 1.0 + self.drift_ppm * 1e-6

    def to_drive(self, t_cam_s):
        """Camera-clock times → drive-clock times."""
        return np.asarray(t_cam_s, dtype=np.float64) * self.rate + self.offset_s

    def to_camera(self, t_drive_s):
        """Drive-clock times → camera-clock times: ``(t_drive - offset) / (1 + drift)``."""
        return (np.asarray(t_drive_s, dtype=np.float64) - self.offset_s) / self.rate

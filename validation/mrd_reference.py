"""The per-cycle tracking error of an MRD bench run, straight from its ``.TXT``, apart from jawgauge.

A reference for ``jawgauge evaluate`` on imported MRD runs: it reads the raw
file with :func:`numpy.loadtxt` (not the importer), fits its own
jaw/spindle transmission, and cuts its cycles from the header's frequency
(not from crossings of θe). It shares only the physics: the jaw follows the
spindle through a gain, an offset and a direction-dependent loop.

* θa: the jaw encoder (column 5, 4000 counts/rev) in degrees.
* θe: the trajectory target (column 10, spindle counts at 8192/rev); where a
  session stores it as all zeros (tool 5, ``Tool_5_Maryland_L_3``), the sine
  the header states, ``A·(1 + cos 2πft)``, which is what the target column of
  the sessions that store one holds.
* jaw-equivalent: ``θe_jaw = g·θe + c`` with ``jaw = g·spindle + c + h·sgn(v)``
  fitted by least squares on the 80 % fastest samples (``v`` the spindle's
  velocity over 51 ms); a plain regression is pulled towards zero by the loop.
* cycles: θe rises through its midline at ``t = (k + ¼)/f`` (g < 0) or
  ``(k + ¾)/f`` (g > 0); every whole period inside the file is one cycle.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

__all__ = ["raw_mrd_cycle_mae"]


def raw_mrd_cycle_mae(txt_path) -> list[float]:
    """Mean |θa − θe| of every whole cycle of an MRD run, in degrees.

    Examples
    --------
    >>> import tempfile
    >>> t = np.arange(0, 20, 1e-3)
    >>> target = 682.67 * (1 + np.cos(2 * np.pi * 0.1 * t))  # 30 deg amplitude, in spindle counts
    >>> jaw_deg = -0.9 * target * 360 / 8192 + 40 - 1.5 * np.sign(np.sin(2 * np.pi * 0.1 * t))
    >>> rows = np.c_[t, target, 0 * t, 0 * t, jaw_deg * 4000 / 360, 0 * t, 0 * t, 0 * t, 0 * t, target]
    >>> p = Path(tempfile.mkdtemp()) / "00.TXT"
    >>> _ = p.write_text("%Used a 0.10 Hz Sine wave with and amplitude of 30.00 degrees\\n" + "\\n".join(",".join(f"{v:.6f}" for v in r) for r in rows))
    >>> [round(v, 3) for v in raw_mrd_cycle_mae(p)]
    [1.5]
    """
    path = Path(txt_path)
    text = path.read_text(encoding="latin-1")
    used = next(ln for ln in text.splitlines() if ln.startswith("%Used"))
    f = float(re.search(r"([\d.]+)\s*Hz", used).group(1))
    amp = float(re.search(r"amplitude of\s*([\d.]+)\s*degrees", used).group(1))
    a = np.loadtxt(path, delimiter=",", comments="%", encoding="latin-1")
    t, spindle, jaw, target = a[:, 0], a[:, 1] * 360 / 8192, a[:, 4] * 360 / 4000, a[:, 9] * 360 / 8192
    if np.ptp(target) == 0:
        target = amp * (1 + np.cos(2 * np.pi * f * t))
    v = np.convolve(np.gradient(spindle), np.ones(51) / 51, mode="same")
    fast = np.abs(v) > np.quantile(np.abs(v), 0.2)
    g, c, _ = np.linalg.lstsq(np.c_[spindle, np.ones_like(spindle), np.sign(v)][fast], jaw[fast], rcond=None)[0]
    e = g * target + c
    first = 0.25 if g < 0 else 0.75
    starts = (np.arange(int(f * t[-1]) + 1) + first) / f
    starts = starts[starts + 1 / f <= t[-1]]
    return [float(np.mean(np.abs(jaw - e)[(t >= s) & (t < s + 1 / f)])) for s in starts]

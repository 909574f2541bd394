"""Robust noise scales shared by the wings (vision, control, calibration).

Examples
--------
>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> x = np.linspace(0, 50, 100_000) + rng.normal(0, 0.01, 100_000)
>>> round(difference_noise_sigma(x, order=2), 3)
0.01
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["MAD_TO_SIGMA", "median", "mad_sigma", "difference_noise_sigma"]

#: the median absolute deviation of a normal distribution is 0.6745 σ
MAD_TO_SIGMA = 1.4826


def median(a) -> float:
    """Median of a non-empty 1-D array by one selection (``np.partition``).

    The per-frame vision calls it many times on small arrays, where
    ``np.median``'s overhead dominates.

    Examples
    --------
    >>> median(np.array([3.0, 1.0, 2.0, 10.0]))
    2.5
    """
    a = np.asarray(a)
    n = len(a)
    k = n // 2
    # one selection: partitioning at two indices costs nearly twice as much,
    # and the largest of the lower half is the other middle value
    p = np.partition(a, k)
    return float(0.5 * (p[:k].max() + p[k])) if n % 2 == 0 and n > 1 else float(p[k])


def mad_sigma(x) -> float:
    """σ of the bulk of ``x`` from its median absolute deviation (nan if empty)."""
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        return float("nan")
    return float(MAD_TO_SIGMA * np.median(np.abs(x - np.median(x))))


def difference_noise_sigma(x, order: int = 2) -> float:
    """σ of white noise on a smooth, densely sampled signal, from its ``order``-th differences.

    White noise of σ gives differences of σ·√C(2·order, order); a smooth
    signal adds almost nothing to them, and the MAD keeps jumps (reversals,
    steps) out. Returns nan when ``x`` has no ``order``-th difference.
    """
    x = np.asarray(x, dtype=float)
    if x.size <= order:
        return float("nan")
    return mad_sigma(np.diff(x, n=order)) / math.sqrt(math.comb(2 * order, order))

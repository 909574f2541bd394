"""Fast special functions for the per-pixel models of the synthetic camera and the profile fit.

Examples
--------
>>> from scipy.special import erfc
>>> x = np.linspace(-3, 3, 7, dtype=np.float32)
>>> half, gauss = half_erfc_and_gauss(x)
>>> bool(np.allclose(half, erfc(x) / 2, atol=4e-7)), bool(np.allclose(gauss, np.exp(-x * x)))
(True, True)
"""

from __future__ import annotations

import numpy as np

__all__ = ["half_erfc_and_gauss"]

# Abramowitz & Stegun 7.1.26: erfc(x) = t·(a1 + t·(a2 + ...))·exp(-x²), t = 1/(1 + p·x), x >= 0, |error| <= 1.5e-7
_AS_P = np.float32(0.3275911)
_AS_A = tuple(np.float32(a) for a in (1.061405429, -1.453152027, 1.421413741, -0.284496736, 0.254829592))


def half_erfc_and_gauss(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(erfc(x)/2, exp(-x²))`` for float32 ``x``, to 4e-7 absolute, ~4× faster than scipy's erfc.

    Built odd-symmetric (``erfc(-x) = 2 - erfc(x)``), so a coverage ``erfc(x)/2``
    is exactly ``1 - `` its mirror and the 50 % level sits at ``x = 0`` (to 5e-10).
    The normal CDF is ``Φ(z) = erfc(-z/√2)/2`` and its density ``exp(-z²/2)/√(2π)``:
    one call with ``x = -z/√2`` gives both.
    """
    x = np.asarray(x, dtype=np.float32)
    ax = np.abs(x)
    t = ax * _AS_P
    t += np.float32(1.0)
    np.reciprocal(t, out=t)
    poly = t * _AS_A[0]
    for a in _AS_A[1:]:
        poly += a
        poly *= t
    g = np.multiply(x, x)
    np.negative(g, out=g)
    np.exp(g, out=g)
    poly *= g
    poly *= np.float32(0.5)  # erfc(|x|)/2
    neg = x < 0
    np.subtract(np.float32(1.0), poly, out=poly, where=neg)
    return poly, g

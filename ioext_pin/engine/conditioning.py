"""One definition of a matrix's conditioning, used by every check, map and study.

For a matrix ``M`` (p x m) with singular values ``sigma_max = s_1 >= ... >= s_r = sigma_min``,
``r = min(p, m)``:

- *undefined*: ``M`` has a non-finite entry (or its singular values are NaN);
- *singular*: defined and ``sigma_min <= SINGULAR_RTOL * sigma_max`` (numerically rank deficient:
  for a wide Γ, not of full row rank; a zero matrix is singular);
- *condition number*: ``sigma_max / sigma_min`` (``inf`` when ``sigma_min = 0``, NaN where
  undefined).

``SINGULAR_RTOL = 1e-9``: above the relative accuracy of the singular values we compute (LAPACK,
and the batch kernel's Jacobi SVD, ~1e-10 relative), far below any conditioning a controller can
use (a condition number of 1e9). The rank of ``M`` counts the singular values above
``SINGULAR_RTOL * sigma_max``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SINGULAR_RTOL", "condition_number", "singular_mask", "undefined_mask", "rank"]

SINGULAR_RTOL = 1e-9


def condition_number(smin: np.ndarray, smax: np.ndarray) -> np.ndarray:
    """``sigma_max / sigma_min``: ``inf`` where ``sigma_min = 0``, NaN where undefined.

    Examples
    --------
    >>> condition_number([0.5, 0.0, float("nan")], [2.0, 1.0, 1.0]).tolist()
    [4.0, inf, nan]
    >>> singular_mask([1e-10, 1e-8, float("nan")], [1.0, 1.0, 1.0]).tolist()
    [True, False, False]
    """
    smin, smax = np.asarray(smin, float), np.asarray(smax, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(smin == 0.0, np.inf, smax / smin)


def undefined_mask(smin: np.ndarray, smax: np.ndarray) -> np.ndarray:
    """True where the singular values are not finite (the matrix is undefined there)."""
    return ~(np.isfinite(np.asarray(smin, float)) & np.isfinite(np.asarray(smax, float)))


def singular_mask(smin: np.ndarray, smax: np.ndarray) -> np.ndarray:
    """True where the matrix is defined and ``sigma_min <= SINGULAR_RTOL * sigma_max``."""
    smin, smax = np.asarray(smin, float), np.asarray(smax, float)
    with np.errstate(invalid="ignore"):
        return ~undefined_mask(smin, smax) & (smin <= SINGULAR_RTOL * smax)


def rank(singular_values: np.ndarray) -> np.ndarray:
    """Numerical rank from singular values (..., r) sorted descending: the count above
    ``SINGULAR_RTOL * sigma_max`` (0 for a zero matrix)."""
    s = np.asarray(singular_values, float)
    return np.sum(s > SINGULAR_RTOL * s[..., :1], axis=-1)

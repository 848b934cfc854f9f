"""Time derivatives of logged signals by smoothing splines (``scipy.interpolate``)."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import make_smoothing_spline

__all__ = ["spline_derivatives"]


def spline_derivatives(t: np.ndarray, y: np.ndarray, orders: int,
                       lam: float | None = None) -> np.ndarray:
    """``(N, orders + 1)`` values and derivatives ``y^(0..orders)`` of a sampled signal.

    A cubic smoothing spline (``make_smoothing_spline``; ``lam`` None = generalised
    cross-validation) fitted to ``y`` (N,) at ``t`` (s) and differentiated (orders above 3 are
    zero for a cubic: a quintic interpolant of the smoothed values is used instead).
    """
    t, y = np.asarray(t, float), np.asarray(y, float)
    spline = make_smoothing_spline(t, y, lam=lam)
    if orders > 2:
        from scipy.interpolate import make_interp_spline
        spline = make_interp_spline(t, spline(t), k=5)
    return np.column_stack([spline(t, nu=k) for k in range(orders + 1)])

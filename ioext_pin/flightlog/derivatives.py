"""Time derivatives of logged signals by smoothing splines (``scipy.interpolate``)."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import make_interp_spline, make_smoothing_spline

__all__ = ["spline_derivatives", "DEFAULT_CUTOFF_HZ", "REFERENCE_CUTOFF_HZ"]

#: Default half-power frequency (Hz) for signals the autopilot computes at its control rate (the
#: thrust set-point's df3, d2f3): near the best on a simulated identification flight logged at
#: 250 Hz (5, 10, 20, 40, 60, 100, 200 Hz compared on one seed); lower it for noisy real logs.
DEFAULT_CUTOFF_HZ = 50.0
#: Default for the velocity / yaw set-points' derivatives up to snap: leaves the identification
#: excitation's band (<= 0.8 Hz) unbiased; for PX4 default-profile logs (``trajectory_setpoint``
#: at 5 Hz, interpolated onto the rate time base) use about 1 Hz.
REFERENCE_CUTOFF_HZ = 5.0


def spline_derivatives(t: np.ndarray, y: np.ndarray, orders: int,
                       cutoff_hz: float = DEFAULT_CUTOFF_HZ) -> np.ndarray:
    """``(N, orders + 1)`` values and derivatives ``y^(0..orders)`` of a sampled signal.

    A cubic smoothing spline (``make_smoothing_spline``) with penalty
    ``lam = 1 / (dt (2 pi cutoff_hz)^4)``: on samples ``dt`` apart it acts as the filter
    ``1 / (1 + (f / cutoff_hz)^4)``, so ``cutoff_hz`` (Hz) is its half-power frequency. The
    smoothed values are then interpolated by a quintic spline, differentiated ``orders`` times
    (a cubic's third derivative would be piecewise constant).
    """
    t, y = np.asarray(t, float), np.asarray(y, float)
    if not cutoff_hz > 0:
        from ioext_pin.errors import ConfigError
        raise ConfigError(f"smoothing cutoff must be > 0 Hz, got {cutoff_hz}")
    dt = float(np.median(np.diff(t)))
    smooth = make_smoothing_spline(t, y, lam=1.0 / (dt * (2 * np.pi * cutoff_hz) ** 4))(t)
    spline = make_interp_spline(t, smooth, k=5)
    return np.column_stack([spline(t, nu=k) for k in range(orders + 1)])

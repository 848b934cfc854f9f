"""PX4's hover-thrust estimator (MPC_USE_HTE, on by default in v1.15.2).

``ZeroOrderHoverThrustEkf`` (src/modules/mc_hover_thrust_estimator/
zero_order_hover_thrust_ekf.cpp) and its module (MulticopterHoverThrustEstimator.cpp): a scalar
EKF on the hover thrust ``h`` with the measurement ``a_z = g T / h - g`` (up positive, ``T`` the
collective thrust set-point), the innovation gate HTE_ACC_GATE, the recovery bump, the learned
measurement noise, the noise scale above HTE_VXY_THR / HTE_VZ_THR, bounds ``MPC_THR_HOVER +-
HTE_THR_RANGE``; the estimate is *valid* once its variance has stayed below 1e-3 (and, at
first, the innovation test passed) for 2 s. The position controller then takes it with
``PositionControl::updateHoverThrust`` (:func:`hover_thrust_update`).
"""

from __future__ import annotations

import math

from ioext_pin.px4.parameters import Px4Parameters
from ioext_pin.px4.stages import ONE_G

__all__ = ["HoverThrustEstimator", "hover_thrust_update"]


def hover_thrust_update(integral_z: float, acc_sp_z: float, previous: float,
                        new: float) -> tuple[float, float]:
    """``PositionControl::updateHoverThrust``: the new hover thrust (clamped to [0.05, 0.9])
    and the vertical velocity integral corrected so that the thrust is unchanged:
    ``i += (a_z - g) h_prev / h + g - a_z`` (NED acceleration set-point ``a_z``, m/s^2)."""
    h = min(max(new, 0.05), 0.9)
    return h, integral_z + (acc_sp_z - ONE_G) * previous / h + ONE_G - acc_sp_z


class HoverThrustEstimator:
    """The estimator with its state (module docstring); :meth:`update` once per position-loop
    run."""

    LPF_TC = 1.0            # _lpf_time_constant (s)
    NOISE_TC = 2.0          # _noise_learning_time_constant (s)
    VALID_AFTER = 2.0       # _valid_hysteresis (s)

    def __init__(self, params: Px4Parameters) -> None:
        g = params.get
        hover = g("MPC_THR_HOVER")
        self.h = min(max(hover, 0.1), 0.9)
        self.var = g("HTE_HT_ERR_INIT") ** 2
        self.process_var = g("HTE_HT_NOISE") ** 2
        self.gate = g("HTE_ACC_GATE")
        self.h_min = min(max(hover - g("HTE_THR_RANGE"), 0.0), 0.8)
        self.h_max = min(max(hover + g("HTE_THR_RANGE"), 0.2), 0.9)
        self.vxy_thr, self.vz_thr = g("HTE_VXY_THR"), g("HTE_VZ_THR")
        self.acc_var = 5.0
        self.residual_lpf = self.ratio_lpf = 0.0
        self.dt = 0.02
        self.valid = False
        self.valid_since: float | None = None

    def update(self, t: float, dt: float, acc_up: float, thrust_up: float,
               vel_ned: tuple[float, float, float]) -> None:
        """One run at ``t`` (s): predict over ``dt`` and fuse the measured upward acceleration
        (m/s^2) with the thrust set-point ``thrust_up`` (normalized) at the velocity
        ``vel_ned`` (m/s)."""
        if not 0.001 < dt < 1.0:
            return
        self.var += self.process_var * dt * dt
        self.dt = dt
        scale = max(abs(vel_ned[2]) - self.vz_thr + 1.0,
                    math.hypot(vel_ned[0], vel_ned[1]) - self.vxy_thr + 1.0, 1.0)
        H = -ONE_G * thrust_up / (self.h * self.h)
        R = self.acc_var * scale * scale
        innov_var = max(H * self.var * H + R, R)
        innov = acc_up - (ONE_G * thrust_up / self.h - ONE_G)
        K = self.var * H / innov_var
        ratio = innov * innov / (self.gate * self.gate * innov_var)
        residual = innov
        if ratio < 1.0:
            self.h = min(max(self.h + K * innov, self.h_min), self.h_max)
            self.var = min(max((1.0 - K * H) * self.var, 1e-10), 1.0)
            residual = acc_up - (ONE_G * thrust_up / self.h - ONE_G)
        elif abs(self.ratio_lpf) > 0.2:
            self.var += 1e3 * self.process_var * dt * dt
        alpha = dt / (self.LPF_TC + dt)
        self.residual_lpf = (1.0 - alpha) * self.residual_lpf + alpha * residual
        signed = math.copysign(ratio, innov) if innov != 0.0 else 0.0
        self.ratio_lpf = (1.0 - alpha) * self.ratio_lpf + alpha * min(max(signed, -1.0), 1.0)
        beta = dt / (self.NOISE_TC + dt)
        res = residual - self.residual_lpf
        self.acc_var = min(max((1.0 - beta) * self.acc_var
                               + beta * (res * res + H * self.var * H), 1.0), 400.0)
        candidate = self.var < 0.001 and (self.valid or ratio < 1.0)
        if not candidate:
            self.valid, self.valid_since = False, None
        else:
            if self.valid_since is None:
                self.valid_since = t
            self.valid = t - self.valid_since >= self.VALID_AFTER

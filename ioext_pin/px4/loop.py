"""PX4's cascade at PX4's rates, flying the plant's legacy rotors.

One :class:`Px4Loop` holds the controller's memory (velocity and rate integrators, the velocity
derivative, the gyro low pass and the derivative filter, the held setpoints) and is called once
per simulator step with the plant's state and the reference slots. Each loop runs when its
period has elapsed (the first simulator step at or after each tick; ``dt`` the time since its
last run, as PX4 computes it from sample timestamps): the velocity loop every
``EKF2_PREDICT_US``, the attitude loop at ``IMU_INTEG_RATE``, the rate loop, the gyro filters
and the control allocation at ``IMU_GYRO_RATEMAX`` (:mod:`ioext_pin.px4.parameters`). Between
runs the outputs are held (zero-order hold). With MPC_USE_HTE the hover-thrust estimator
(:mod:`ioext_pin.px4.hover_thrust`) runs after each velocity-loop run on the upward
acceleration measured as the velocity difference over that period and the thrust set-point held
during it (EKF2's ``az`` in PX4); its valid estimate replaces the hover thrust at the next run.

What PX4 reads (:class:`Airframe`, frames converted from the plant's ENU world / FLU body):
velocity, heading and attitude are the plant's true values (no estimator); the gyro is the true
body rate sampled at the rate loop and filtered there by IMU_GYRO_CUTOFF (a real IMU samples at
1-8 kHz and filters at that rate); the acceleration feed-forward and setpoints are the
reference slots: ``vx, vy, vz`` orders 0 and 1 -> ``trajectory_setpoint.velocity`` and
``acceleration`` (position NaN: velocity mode), ``psi`` orders 0 and 1 -> ``yaw``, ``yawspeed``.
Higher slots (jerk, snap, yaw acceleration) have no input in PX4's position controller and are
not read.

The actuators: the allocation's command ``u_i`` in ``[0, 1]`` gives rotor ``i`` the thrust
``u_i f_max,i`` (the linear thrust model, THR_MDL_FAC = 0), so PX4's effectiveness is the
legacy rotors' wrench about the CoM times ``f_max,i`` (what CA_ROTORn_* and CA_ROTORn_CT
describe for this airframe). Their wrench is returned as the plant's commanded collective thrust
and torque ``[f3_c, tau]`` (FLU, about the CoM; the plant mixes it back to the same rotor
thrusts for a 4-rotor legacy set). The plant's chart carries ``f3`` with a double integrator:
its command follows ``f3_c`` through a critically damped second-order motor model,
``d2f3 = w^2 (f3_c - f3) - 2 w df3`` with ``w = 1 / motor_time_constant`` (an assumption of this
tool, not PX4's); the torque reaches the plant at once (the chart's torque input).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ioext_pin.errors import ConfigError
from ioext_pin.px4.hover_thrust import HoverThrustEstimator, hover_thrust_update
from ioext_pin.px4.parameters import Px4Parameters
from ioext_pin.px4.stages import (
    AlphaFilter,
    Derivative,
    LowPass2p,
    VelocityLimits,
    allocate,
    attitude_control,
    constrain_velocity_setpoint,
    mix_matrix,
    quat_from_dcm,
    rate_control,
    thrust_to_attitude,
    velocity_control,
)

if TYPE_CHECKING:
    from ioext_pin.platforms.model import Platform

__all__ = ["ENU_TO_NED", "FLU_TO_FRD", "Airframe", "Px4Loop", "ned_attitude", "rpy_matrix"]

#: world ENU -> NED and body FLU -> FRD (both their own inverse)
ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])


def rpy_matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    """``R = Rz(psi) Ry(theta) Rx(phi)`` (body to world), the plant's chart."""
    cf, sf, ct, st, cp, sp = (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                              math.cos(psi), math.sin(psi))
    return np.array([[cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
                     [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
                     [-st, ct * sf, ct * cf]])


def ned_attitude(rpy: Sequence[float] | np.ndarray) -> np.ndarray:
    """PX4's attitude quaternion (FRD body to NED world) of the plant's ENU/FLU RPY angles."""
    phi, theta, psi = (float(a) for a in rpy)
    return quat_from_dcm(ENU_TO_NED @ rpy_matrix(phi, theta, psi) @ FLU_TO_FRD)


@dataclass(frozen=True)
class Airframe:
    """The legacy rotors as PX4's allocator sees them.

    Attributes
    ----------
    effectiveness : (6, n) rows torque (N m), force (N), FRD, about the CoM, per unit command.
    wrench_rows : (4, n) rows ``[f_z, tau]`` (FLU, about the CoM) per newton of rotor thrust.
    thrust_max : (n,) N.
    """

    effectiveness: np.ndarray
    wrench_rows: np.ndarray
    thrust_max: np.ndarray

    @classmethod
    def from_platform(cls, platform: Platform) -> Airframe:
        """The legacy rotors of a :class:`~ioext_pin.platforms.model.Platform` about its CoM."""
        rotors = platform.legacy_rotors
        com = np.array(platform.model.inertias[1].lever)
        if not rotors:
            raise ConfigError("the px4 internal controller needs legacy rotors")
        fmax = np.array([float(r.thrust_max) for r in rotors])
        if not np.all(np.isfinite(fmax)) or np.any(fmax <= 0.0):
            raise ConfigError("the px4 internal controller needs every legacy rotor's "
                              "thrust_max finite and > 0 (its thrust at command 1)")
        W = np.column_stack([r.wrench_per_thrust(com) for r in rotors])       # FLU, per N
        E = np.vstack([FLU_TO_FRD @ W[3:], FLU_TO_FRD @ W[:3]]) * fmax
        if np.linalg.matrix_rank(E[[0, 1, 2, 5]]) < 4:
            raise ConfigError("the px4 internal controller: the legacy rotors cannot produce "
                              "roll, pitch, yaw torque and thrust independently")
        return cls(E, W[2:6], fmax)


class Px4Loop:
    """PX4's controller with its memory (module docstring).

    Parameters
    ----------
    params : the parameter set. airframe : the legacy rotors. slot_offsets : index of order 0
        of ``vx, vy, vz, psi`` in the reference-slot vector. motor_time_constant : s.
    """

    def __init__(self, params: Px4Parameters, airframe: Airframe, slot_offsets: Sequence[int],
                 motor_time_constant: float) -> None:
        g = params.get
        self.params, self.airframe = params, airframe
        self.slots = tuple(int(i) for i in slot_offsets)
        self.omega_m = 1.0 / float(motor_time_constant)
        self.periods = (g("EKF2_PREDICT_US") * 1e-6, 1.0 / g("IMU_INTEG_RATE"),
                        1.0 / g("IMU_GYRO_RATEMAX"))
        self.limits = VelocityLimits(
            xy=g("MPC_XY_VEL_MAX"), up=g("MPC_Z_VEL_MAX_UP"), down=g("MPC_Z_VEL_MAX_DN"),
            tilt=math.radians(g("MPC_TILTMAX_AIR")), thr_min=g("MPC_THR_MIN"),
            thr_max=g("MPC_THR_MAX"), xy_margin=g("MPC_THR_XY_MARG"), hover=g("MPC_THR_HOVER"),
            decouple=bool(g("MPC_ACC_DECOUPLE")))
        xy, z = "MPC_XY_VEL_", "MPC_Z_VEL_"
        self.vel_gains = np.array([[g(xy + k), g(xy + k), g(z + k)]
                                   for k in ("P_ACC", "I_ACC", "D_ACC")])
        self.att_gains = np.array([g("MC_ROLL_P"), g("MC_PITCH_P"), g("MC_YAW_P")])
        self.yaw_weight = g("MC_YAW_WEIGHT")
        self.rate_limit = np.radians([g("MC_ROLLRATE_MAX"), g("MC_PITCHRATE_MAX"),
                                      g("MC_YAWRATE_MAX")])
        axes = ("MC_ROLLRATE_", "MC_PITCHRATE_", "MC_YAWRATE_")
        K = np.array([g(a + "K") for a in axes])
        self.rate_gains = np.array([K * [g(a + k) for a in axes] for k in ("P", "I", "D")]
                                   + [[g(a + "FF") for a in axes]])
        self.int_limit = np.array([g("MC_RR_INT_LIM"), g("MC_PR_INT_LIM"), g("MC_YR_INT_LIM")])
        self.mix, self.scale = mix_matrix(airframe.effectiveness)
        self.hover0 = self.limits.hover
        self.reset()

    def reset(self) -> None:
        """Forget everything (a fresh boot): integrators 0, filters empty, no setpoint yet."""
        g = self.params.get
        rate_hz = g("IMU_GYRO_RATEMAX")
        self.limits = dataclasses.replace(self.limits, hover=self.hover0)
        self.hte = (HoverThrustEstimator(self.params) if self.params.get("MPC_USE_HTE")
                    else None)
        self.acc_sp = np.zeros(3)
        self.vel_prev: np.ndarray | None = None
        self.thrust_up_prev = self.hover0
        self.vel_int = np.zeros(3)
        self.rate_int = np.zeros(3)
        self.vel_deriv = Derivative(g("MPC_VELD_LP"))
        self.gyro_lp = LowPass2p(rate_hz, g("IMU_GYRO_CUTOFF"))
        self.dgyro = AlphaFilter(rate_hz, g("IMU_DGYRO_CUTOFF"))
        self.gyro_prev: np.ndarray | None = None
        self.last = [math.nan, math.nan, math.nan]          # last run of each loop (s)
        self.next = [0.0, 0.0, 0.0]
        self.q_d = np.array([1.0, 0.0, 0.0, 0.0])
        self.thrust = self.limits.hover
        self.yawspeed = 0.0
        self.rates_sp = np.zeros(3)
        self.actuators = np.full(len(self.airframe.thrust_max), self.limits.hover)
        self.saturated = (np.zeros(3, bool), np.zeros(3, bool))

    def _due(self, loop: int, t: float) -> float | None:
        """The loop's ``dt`` when it runs at ``t``, else None."""
        if t + 1e-9 < self.next[loop]:
            return None
        period = self.periods[loop]
        while self.next[loop] <= t + 1e-9:
            self.next[loop] += period
        dt = period if math.isnan(self.last[loop]) else t - self.last[loop]
        self.last[loop] = t
        return dt

    def step(self, t: float, x: np.ndarray, refs: np.ndarray) -> np.ndarray:
        """The plant's ``v1 = [d2f3 (N/s^2), tau (3, N m, FLU)]`` at time ``t`` (s), plant
        state ``x`` (the plant's layout: ``p, v, phi, theta, psi, Omega, f3, df3, ...``) and
        reference slots ``refs`` (ENU; module docstring)."""
        dt = self._due(0, t)
        if dt is not None:
            self._velocity_loop(t, dt, ENU_TO_NED @ x[3:6], refs)
        if self._due(1, t) is not None:
            self.rates_sp = attitude_control(ned_attitude(x[6:9]), self.q_d, self.yawspeed,
                                             self.att_gains, self.yaw_weight, self.rate_limit)
        dt = self._due(2, t)
        if dt is not None:
            self._rate_loop(dt, FLU_TO_FRD @ x[9:12])
        f3_c, tau_c = self.command()
        w = self.omega_m
        d2f3 = w * w * (f3_c - x[12]) - 2.0 * w * x[13]
        return np.concatenate([[d2f3], tau_c])

    def command(self) -> tuple[float, np.ndarray]:
        """The held rotor commands as the collective thrust (N) and torque (3, N m, FLU, about
        the CoM) they produce."""
        thrusts = self.actuators * self.airframe.thrust_max
        return (float(self.airframe.wrench_rows[0] @ thrusts),
                self.airframe.wrench_rows[1:] @ thrusts)

    def _velocity_loop(self, t: float, dt: float, vel: np.ndarray, refs: np.ndarray) -> None:
        vx, vy, vz, yaw = self.slots
        if self.hte is not None and self.hte.valid:     # mc_pos_control takes a valid estimate
            hover, self.vel_int[2] = hover_thrust_update(self.vel_int[2], self.acc_sp[2],
                                                         self.limits.hover, self.hte.h)
            self.limits = dataclasses.replace(self.limits, hover=hover)
        vel_sp = ENU_TO_NED @ refs[[vx, vy, vz]]
        acc_ff = ENU_TO_NED @ refs[[vx + 1, vy + 1, vz + 1]]
        vel_dot = self.vel_deriv.update(vel, dt)
        vel_sp = constrain_velocity_setpoint(vel_sp, self.limits)
        thr, self.acc_sp, self.vel_int = velocity_control(vel_sp, acc_ff, vel, vel_dot,
                                                          self.vel_int, dt, self.vel_gains,
                                                          self.limits)
        self.q_d, self.thrust = thrust_to_attitude(thr, math.pi / 2.0 - refs[yaw])
        self.yawspeed = -float(refs[yaw + 1])
        if self.hte is not None and self.vel_prev is not None:
            # the measured upward acceleration over the last period, under the thrust held then
            self.hte.update(t, dt, -(vel[2] - self.vel_prev[2]) / dt, self.thrust_up_prev,
                            (float(vel[0]), float(vel[1]), float(vel[2])))
        self.vel_prev, self.thrust_up_prev = vel.copy(), float(-thr[2])

    def _rate_loop(self, dt: float, gyro: np.ndarray) -> None:
        if self.gyro_prev is None:
            rate = self.gyro_lp.reset(gyro)
            self.gyro_prev = rate
        else:
            rate = self.gyro_lp.apply(gyro)
        accel = self.dgyro.update((rate - self.gyro_prev) / dt)
        self.gyro_prev = rate
        torque, self.rate_int = rate_control(rate, self.rates_sp, accel, self.rate_int, dt,
                                             self.rate_gains, self.int_limit, *self.saturated)
        control = np.concatenate([torque, [0.0, 0.0, -self.thrust]])
        self.actuators = allocate(self.mix, control)
        unallocated = (control[:3]
                       - (self.airframe.effectiveness @ self.actuators)[:3] * self.scale[:3])
        achieved = unallocated @ unallocated < 1e-6
        self.saturated = (~achieved & (unallocated > 1.1920929e-07),
                          ~achieved & (unallocated < -1.1920929e-07))

"""The stages of PX4 v1.15.2's multicopter controller, one function (or filter) each.

Transcribed from the files named in each docstring (paths in PX4-Autopilot at
:data:`ioext_pin.px4.PX4_COMMIT`), in float64 (PX4 computes in float32: results agree to
float32 round-off). Frames are PX4's: world NED, body FRD; quaternions ``[w, x, y, z]``
(Hamilton, body to world, as PX4's ``matrix::Quatf``); thrust normalized (``1`` = every legacy
rotor at its maximum), torque normalized (the allocator's scale).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "ONE_G",
    "AlphaFilter",
    "Derivative",
    "LowPass2p",
    "VelocityLimits",
    "acceleration_control",
    "allocate",
    "attitude_control",
    "body_z_to_attitude",
    "constrain_velocity_setpoint",
    "limit_tilt",
    "mix_matrix",
    "quat_between",
    "quat_conjugate",
    "quat_dcm",
    "quat_from_dcm",
    "quat_multiply",
    "rate_control",
    "thrust_to_attitude",
    "velocity_control",
]

#: CONSTANTS_ONE_G of PX4 (src/lib/geo/geo.h), m/s^2
ONE_G = 9.80665


# ---------------------------------------------------------------- quaternions (matrix::Quatf)

def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` of 3-vectors (numpy.cross is slow on single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def quat_multiply(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Hamilton product ``q * p`` (``[w, x, y, z]``)."""
    w1, x1, y1, z1 = q
    w2, x2, y2, z2 = p
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """The inverse of a unit quaternion."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


def _canonical(q: np.ndarray) -> np.ndarray:
    """``Quaternion::canonical``: the sign with the first non-zero entry positive."""
    for v in q:
        if abs(v) > 1e-6:
            return q if v > 0 else -q
    return q


def quat_dcm(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (body to world) of a unit quaternion."""
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def quat_from_dcm(R: np.ndarray) -> np.ndarray:
    """A unit quaternion of the rotation ``R`` (either sign: every use is sign-invariant)."""
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        v = [0.0, 0.0, 0.0]
        v[i] = 0.25 * s
        v[j] = (R[j, i] + R[i, j]) / s
        v[k] = (R[k, i] + R[i, k]) / s
        q = [(R[k, j] - R[j, k]) / s] + v
    out = np.array(q)
    return out / np.linalg.norm(out)


def quat_between(src: np.ndarray, dst: np.ndarray, eps: float = 1e-5) -> np.ndarray:
    """``Quaternion(src, dst)``: the shortest rotation taking ``src`` to ``dst``
    (src/lib/matrix/matrix/Quaternion.hpp, with its 180-degree corner case)."""
    cr = _cross(src, dst)
    dot = float(np.dot(src, dst))
    if np.linalg.norm(cr) < eps and dot < 0:
        a = np.abs(src)
        if a[0] < a[1]:
            axis = np.array([1.0, 0, 0]) if a[0] < a[2] else np.array([0, 0, 1.0])
        else:
            axis = np.array([0, 1.0, 0]) if a[1] < a[2] else np.array([0, 0, 1.0])
        q = np.concatenate([[0.0], _cross(src, axis)])
    else:
        q = np.concatenate([[dot + math.sqrt(np.dot(src, src) * np.dot(dst, dst))], cr])
    return q / np.linalg.norm(q)


# ---------------------------------------------------------------- filters

class LowPass2p:
    """``math::LowPassFilter2p`` (src/lib/mathlib/math/filter/LowPassFilter2p.hpp): 2nd-order
    Butterworth, direct form II; disabled (identity) when ``cutoff`` is 0 or ``>= fs / 2``."""

    def __init__(self, sample_hz: float, cutoff_hz: float, n: int = 3) -> None:
        if cutoff_hz <= 0.0 or cutoff_hz >= sample_hz / 2.0:
            self.b = (1.0, 0.0, 0.0)
            self.a = (0.0, 0.0)
        else:
            ohm = math.tan(math.pi / (sample_hz / max(cutoff_hz, sample_hz * 0.001)))
            c = 1.0 + 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm
            b0 = ohm * ohm / c
            self.b = (b0, 2.0 * b0, b0)
            self.a = (2.0 * (ohm * ohm - 1.0) / c,
                      (1.0 - 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm) / c)
        self.d1, self.d2 = np.zeros(n), np.zeros(n)

    def reset(self, sample: np.ndarray) -> np.ndarray:
        """Steady state at ``sample`` (``reset``), and the output for it."""
        a1, a2 = self.a
        self.d1 = self.d2 = np.asarray(sample, float) / (1.0 + a1 + a2)
        return self.apply(sample)

    def apply(self, sample: np.ndarray) -> np.ndarray:
        """Filter one sample."""
        a1, a2 = self.a
        b0, b1, b2 = self.b
        d0 = np.asarray(sample, float) - self.d1 * a1 - self.d2 * a2
        out = d0 * b0 + self.d1 * b1 + self.d2 * b2
        self.d2, self.d1 = self.d1, d0
        return out


class AlphaFilter:
    """``AlphaFilter`` (src/lib/mathlib/math/filter/AlphaFilter.hpp) set by ``setCutoffFreq``:
    ``alpha = dt / (dt + 1 / (2 pi f_c))``; ``alpha = 1`` (no filtering) when the cutoff is
    invalid (0 or ``>= fs / 2``), as VehicleAngularVelocity does for IMU_DGYRO_CUTOFF."""

    def __init__(self, sample_hz: float, cutoff_hz: float, n: int = 3) -> None:
        if cutoff_hz <= 0.0 or cutoff_hz >= sample_hz / 2.0:
            self.alpha = 1.0
        else:
            dt, tau = 1.0 / sample_hz, 1.0 / (2.0 * math.pi * cutoff_hz)
            self.alpha = dt / (dt + tau)
        self.state = np.zeros(n)

    def update(self, sample: np.ndarray) -> np.ndarray:
        """Filter one sample."""
        self.state = self.state + self.alpha * (np.asarray(sample, float) - self.state)
        return self.state


class Derivative:
    """controllib ``BlockDerivative`` + ``BlockLowPass`` (src/lib/controllib/BlockDerivative.cpp,
    BlockLowPass.cpp): ``(u - u_prev) / dt`` low-passed with ``a = b / (1 + b)``,
    ``b = 2 pi f_c dt``; the first call outputs 0 (and feeds 0 to the low pass)."""

    def __init__(self, cutoff_hz: float, n: int = 3) -> None:
        self.cutoff = float(cutoff_hz)
        self.previous: np.ndarray | None = None
        self.state = np.full(n, np.nan)

    def update(self, u: np.ndarray, dt: float) -> np.ndarray:
        """The filtered derivative of ``u`` after a step of ``dt`` s."""
        u = np.asarray(u, float)
        raw = np.zeros_like(u) if self.previous is None else (u - self.previous) / dt
        if not np.all(np.isfinite(self.state)):
            self.state = raw.copy()
        b = 2.0 * math.pi * self.cutoff * dt
        a = b / (1.0 + b)
        self.state = a * raw + (1.0 - a) * self.state
        out = np.zeros_like(u) if self.previous is None else self.state.copy()
        self.previous = u.copy()
        return out


# ---------------------------------------------------------------- position control

@dataclass(frozen=True)
class VelocityLimits:
    """The velocity loop's limits: horizontal speed MPC_XY_VEL_MAX, MPC_Z_VEL_MAX_UP/DN (m/s),
    tilt MPC_TILTMAX_AIR (rad), thrust MPC_THR_MIN/MAX and margin MPC_THR_XY_MARG (normalized),
    hover thrust MPC_THR_HOVER, MPC_ACC_DECOUPLE."""

    xy: float
    up: float
    down: float
    tilt: float
    thr_min: float
    thr_max: float
    xy_margin: float
    hover: float
    decouple: bool = True


def _constrain_xy(v0: np.ndarray, v1: np.ndarray, vmax: float) -> np.ndarray:
    """``ControlMath::constrainXY`` (src/modules/mc_pos_control/PositionControl/ControlMath.cpp):
    ``v0 + v1`` limited to ``vmax`` giving ``v0`` priority."""
    if np.linalg.norm(v0 + v1) <= vmax:
        return v0 + v1
    if np.linalg.norm(v0) >= vmax:
        return v0 / np.linalg.norm(v0) * vmax
    if abs(np.linalg.norm(v1 - v0)) < 0.001:
        return v0 / np.linalg.norm(v0) * vmax
    if np.linalg.norm(v0) < 0.001:
        return v1 / np.linalg.norm(v1) * vmax
    u1 = v1 / np.linalg.norm(v1)
    m = float(u1 @ v0)
    c = float(v0 @ v0) - vmax * vmax
    return v0 + u1 * (-m + math.sqrt(m * m - c))


def constrain_velocity_setpoint(vel_sp: np.ndarray, lim: VelocityLimits) -> np.ndarray:
    """``PositionControl::_positionControl`` without a position setpoint (velocity mode, the
    offboard ``trajectory_setpoint`` with ``position = NaN``): the horizontal speed limited to
    MPC_XY_VEL_MAX, the vertical to ``[-MPC_Z_VEL_MAX_UP, MPC_Z_VEL_MAX_DN]`` (NED, m/s)."""
    out = np.array(vel_sp, float)
    out[:2] = _constrain_xy(np.zeros(2), out[:2], lim.xy)
    out[2] = min(max(out[2], -lim.up), lim.down)
    return out


def limit_tilt(body_unit: np.ndarray, world_unit: np.ndarray, max_angle: float) -> np.ndarray:
    """``ControlMath::limitTilt``: ``body_unit`` rotated towards ``world_unit`` so that the
    angle between them is at most ``max_angle`` (rad)."""
    dot = float(body_unit @ world_unit)
    angle = min(math.acos(max(-1.0, min(1.0, dot))), max_angle)
    rejection = body_unit - dot * world_unit
    if rejection @ rejection < 1.1920929e-07:               # FLT_EPSILON
        rejection = np.array([1.0, rejection[1], rejection[2]])
    return math.cos(angle) * world_unit + math.sin(angle) * rejection / np.linalg.norm(rejection)


def acceleration_control(acc_sp: np.ndarray, lim: VelocityLimits) -> np.ndarray:
    """``PositionControl::_accelerationControl`` (src/modules/mc_pos_control/PositionControl/
    PositionControl.cpp): the NED acceleration setpoint (m/s^2) to a normalized thrust vector
    (NED): body z from ``(-a_x, -a_y, g)`` (``g - a_z`` without MPC_ACC_DECOUPLE), tilt-limited,
    collective ``min((a_z h / g - h) / cos, -MPC_THR_MIN)``."""
    z_specific = -ONE_G if lim.decouple else -ONE_G + acc_sp[2]
    body_z = np.array([-acc_sp[0], -acc_sp[1], -z_specific])
    body_z = limit_tilt(body_z / np.linalg.norm(body_z), np.array([0.0, 0.0, 1.0]), lim.tilt)
    thrust_ned_z = acc_sp[2] * (lim.hover / ONE_G) - lim.hover
    collective = min(thrust_ned_z / body_z[2], -max(lim.thr_min, 10e-4))
    return body_z * collective


def velocity_control(vel_sp: np.ndarray, acc_ff: np.ndarray, vel: np.ndarray,
                     vel_dot: np.ndarray, integral: np.ndarray, dt: float, gains: np.ndarray,
                     lim: VelocityLimits) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``PositionControl::_velocityControl`` (PositionControl.cpp): PID on the velocity error
    with the acceleration feed-forward, thrust saturation with vertical priority and horizontal
    margin, vertical anti-windup, horizontal tracking anti-windup (gain ``2 / P_xy``).

    Parameters: NED velocity setpoint and acceleration feed-forward (NaN: none, per axis),
    velocity and its filtered derivative (m/s, m/s^2), the integral (m/s^2), ``dt`` (s),
    ``gains`` (3, 3) rows P, I, D per axis ``x, y, z`` (MPC_XY/Z_VEL_P/I/D_ACC).

    Returns ``(thrust_sp, acc_sp, integral_next)``: normalized NED thrust vector, the
    acceleration setpoint that produced it, the next integral.
    """
    P, I, D = gains
    integral = integral.copy()
    integral[2] = min(max(integral[2], -ONE_G), ONE_G)
    error = vel_sp - vel
    acc_pid = error * P + integral - vel_dot * D
    # ControlMath::addIfNotNanVector3f: a NaN setpoint or addition does not contribute
    acc_sp = np.where(np.isfinite(acc_ff),
                      np.where(np.isfinite(acc_pid), acc_ff + acc_pid, acc_ff), acc_pid)
    thr = acceleration_control(acc_sp, lim)
    thr_min = max(lim.thr_min, 10e-4)
    if (thr[2] >= -thr_min and error[2] >= 0.0) or (thr[2] <= -lim.thr_max and error[2] <= 0.0):
        error[2] = 0.0
    xy = thr[:2].copy()
    xy_norm = float(np.linalg.norm(xy))
    allocated = min(xy_norm, lim.xy_margin)
    thr[2] = max(thr[2], -math.sqrt(lim.thr_max ** 2 - allocated ** 2))
    left = lim.thr_max ** 2 - thr[2] ** 2
    xy_max = math.sqrt(left) if left > 0.0 else 0.0
    if xy_norm > xy_max:
        thr[:2] = xy / xy_norm * xy_max
    produced = thr[:2] * (ONE_G / lim.hover)
    limited = produced if acc_sp[:2] @ acc_sp[:2] > produced @ produced else acc_sp[:2]
    error[:2] = error[:2] - (2.0 / P[0]) * (acc_sp[:2] - limited)
    error = np.where(np.isfinite(error), error, 0.0)
    return thr, acc_sp, integral + error * I * dt


def body_z_to_attitude(body_z: np.ndarray, yaw: float) -> np.ndarray:
    """``ControlMath::bodyzToAttitude``: the attitude (quaternion) whose body z is ``body_z``
    and whose heading is ``yaw`` (rad, NED)."""
    body_z = np.array(body_z, float)
    if body_z @ body_z < 1.1920929e-07:
        body_z[2] = 1.0
    body_z = body_z / np.linalg.norm(body_z)
    y_c = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    body_x = _cross(y_c, body_z)
    if body_z[2] < 0.0:
        body_x = -body_x
    if abs(body_z[2]) < 0.000001:
        body_x = np.array([0.0, 0.0, 1.0])
    body_x = body_x / np.linalg.norm(body_x)
    body_y = _cross(body_z, body_x)
    return quat_from_dcm(np.column_stack([body_x, body_y, body_z]))


def thrust_to_attitude(thrust_sp: np.ndarray, yaw: float) -> tuple[np.ndarray, float]:
    """``ControlMath::thrustToAttitude``: ``(q_d, |thrust|)`` of a normalized NED thrust
    vector and a yaw setpoint (the body thrust is ``[0, 0, -|thrust|]`` FRD)."""
    return body_z_to_attitude(-thrust_sp, yaw), float(np.linalg.norm(thrust_sp))


# ---------------------------------------------------------------- attitude and rate control

def attitude_control(q: np.ndarray, q_d: np.ndarray, yawspeed: float, gains: np.ndarray,
                     yaw_weight: float, rate_limit: np.ndarray) -> np.ndarray:
    """``AttitudeControl::update`` (src/modules/mc_att_control/AttitudeControl/
    AttitudeControl.cpp): the body rate setpoint (rad/s, FRD) from the attitude ``q`` and the
    setpoint ``q_d``: the reduced (roll-pitch) rotation first, the yaw part scaled by
    MC_YAW_WEIGHT, ``2 sign(q_e,w) q_e,xyz`` times the gains (MC_ROLL_P, MC_PITCH_P,
    MC_YAW_P / MC_YAW_WEIGHT, as ``setProportionalGain`` stores it), the yaw-rate feed-forward
    about world z, limited to MC_*RATE_MAX (rad/s)."""
    w = min(max(yaw_weight, 0.0), 1.0)
    k = np.array(gains, float)
    if w > 1e-4:
        k[2] /= w
    q_d = q_d / np.linalg.norm(q_d)
    e_z, e_z_d = quat_dcm(q)[:, 2], quat_dcm(q_d)[:, 2]
    qd_red = quat_between(e_z, e_z_d)
    if abs(qd_red[1]) > 1.0 - 1e-5 or abs(qd_red[2]) > 1.0 - 1e-5:
        qd_red = q_d
    else:
        qd_red = quat_multiply(qd_red, q)
    q_mix = _canonical(quat_multiply(quat_conjugate(qd_red), q_d))
    c0, c3 = min(max(q_mix[0], -1.0), 1.0), min(max(q_mix[3], -1.0), 1.0)
    qd = quat_multiply(qd_red, np.array([math.cos(w * math.acos(c0)), 0.0, 0.0,
                                         math.sin(w * math.asin(c3))]))
    qe = _canonical(quat_multiply(quat_conjugate(q), qd))
    rate_sp = 2.0 * qe[1:] * k
    if math.isfinite(yawspeed):
        rate_sp = rate_sp + quat_dcm(q).T[:, 2] * yawspeed
    return np.clip(rate_sp, -rate_limit, rate_limit)


def rate_control(rate: np.ndarray, rate_sp: np.ndarray, angular_accel: np.ndarray,
                 integral: np.ndarray, dt: float, gains: np.ndarray, int_limit: np.ndarray,
                 saturated_pos: np.ndarray, saturated_neg: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """``RateControl::update`` (src/lib/rate_control/rate_control.cpp): normalized torque
    ``P e + i - D dw + FF w_sp`` (``gains`` rows P, I, D, FF per axis, already times
    MC_*RATE_K), and the next integral: the error clipped where the allocator saturates,
    ``i += (1 - (e / 400 deg/s)^2)_+ I e dt`` limited to MC_*_INT_LIM.

    Returns ``(torque, integral_next)``."""
    P, I, D, FF = gains
    error = rate_sp - rate
    torque = P * error + integral - D * angular_accel + FF * rate_sp
    e = error.copy()
    e = np.where(saturated_pos, np.minimum(e, 0.0), e)
    e = np.where(saturated_neg, np.maximum(e, 0.0), e)
    factor = np.maximum(0.0, 1.0 - (e / math.radians(400.0)) ** 2)
    nxt = integral + factor * I * e * dt
    nxt = np.where(np.isfinite(nxt), np.clip(nxt, -int_limit, int_limit), integral)
    return torque, nxt


# ---------------------------------------------------------------- control allocation

def mix_matrix(effectiveness: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``ControlAllocationPseudoInverse`` (src/modules/control_allocator/ControlAllocation/
    ControlAllocationPseudoInverse.cpp) with ``normalize_rpy`` (multirotors): the pseudo-inverse
    of the (6, n) effectiveness (rows torque FRD, thrust FRD per unit actuator command), its
    roll/pitch columns scaled by the larger of ``sqrt(|col|^2 / (n_nonzero / 2))``, the yaw
    column by its maximum, the thrust columns by their mean absolute non-zero entry; entries
    below 1e-3 set to zero. Returns ``(mix (n, 6), scale (6))``."""
    mix = np.linalg.pinv(effectiveness)
    scale = np.ones(6)
    rp = []
    for col in (0, 1):
        nz = int(np.sum(np.abs(mix[:, col]) > 1e-3))
        rp.append(math.sqrt(mix[:, col] @ mix[:, col] / (nz / 2.0)) if nz else 1.0)
    scale[0] = scale[1] = max(rp)
    scale[2] = float(mix[:, 2].max())
    scale[5] = 1.0
    for axis in (2, 1, 0):
        entries = np.abs(mix[:, 3 + axis])
        nz = int(np.sum(entries > 1.1920929e-07))
        scale[3 + axis] = entries.sum() / nz if nz else scale[5]
    out = mix.copy()
    if scale[0] > 1.1920929e-07:
        out[:, 0] /= scale[0]
        out[:, 1] /= scale[1]
    if scale[2] > 1.1920929e-07:
        out[:, 2] /= scale[2]
    if scale[3] > 1.1920929e-07:
        out[:, 3:] /= scale[3:]
    out[np.abs(out) < 1e-3] = 0.0
    return out, scale


def _desaturation_gain(vector: np.ndarray, u: np.ndarray, lo: np.ndarray,
                       hi: np.ndarray) -> float:
    """``computeDesaturationGain``: ``k_min + k_max`` over the saturated actuators whose
    entry of ``vector`` is at least 0.2 (both start at 0)."""
    k_min = k_max = 0.0
    for v, x, a, b in zip(vector.tolist(), u.tolist(), lo.tolist(), hi.tolist()):
        if abs(v) < 0.2:
            continue
        for bound in ((a,) if x < a else ()) + ((b,) if x > b else ()):
            k = (bound - x) / v
            k_min, k_max = min(k_min, k), max(k_max, k)
    return k_min + k_max


def _desaturate(u: np.ndarray, vector: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                increase_only: bool = False) -> np.ndarray:
    gain = _desaturation_gain(vector, u, lo, hi)
    if increase_only and gain < 0.0:
        return u
    u = u + gain * vector
    return u + 0.5 * _desaturation_gain(vector, u, lo, hi) * vector


def allocate(mix: np.ndarray, control: np.ndarray) -> np.ndarray:
    """``ControlAllocationSequentialDesaturation`` with MC_AIRMODE = 0 (the default; src/modules/
    control_allocator/ControlAllocation/ControlAllocationSequentialDesaturation.cpp), actuators
    in ``[0, 1]``, then ``clipActuatorSetpoint``: the actuator commands of the normalized
    ``control = [torque (3), thrust (3)]`` (FRD)."""
    lo, hi = np.zeros(mix.shape[0]), np.ones(mix.shape[0])
    no_yaw = control.copy()
    no_yaw[2] = 0.0
    u = mix @ no_yaw
    u = _desaturate(u, mix[:, 5], lo, hi, increase_only=True)
    u = _desaturate(u, mix[:, 0], lo, hi)
    u = _desaturate(u, mix[:, 1], lo, hi)
    u = u + mix[:, 2] * control[2]
    u = _desaturate(u, mix[:, 2], lo, hi + 0.15 * (hi - lo))
    u = _desaturate(u, mix[:, 5], lo, hi, increase_only=True)
    return np.clip(u, lo, hi)

"""The vehicle with PX4's multicopter cascade inside, in continuous time, for the engine.

The composite of the vehicle (:func:`ioext_pin.platforms.quadrotor.rigid_body_plant`, the
legacy rotors' thrust through the second-order motor model of :mod:`ioext_pin.px4.loop`) and
PX4 v1.15.2's cascade (:mod:`ioext_pin.px4.stages`) as a
:class:`~ioext_pin.engine.known_loop.KnownLoopSystem`, so that relative degrees, Condition 1,
Γ and its proof are the engine's (:func:`ioext_pin.engine.theorem.check`).

State (``x = [x1, x2]``): the 12 plant states and ``f3, df3`` (N, N/s); PX4's memory in PX4's
frames: ``vint_n/e/d`` (the velocity PID's integral, m/s^2, NED), ``vdot_n/e/d`` (the
MPC_VELD_LP-filtered velocity derivative, m/s^2), ``gyro_x/y/z`` and ``dgyro_x/y/z`` (the
IMU_GYRO_CUTOFF Butterworth's output, rad/s FRD, and its derivative, rad/s^2), ``dterm_x/y/z``
(the IMU_DGYRO_CUTOFF-filtered angular acceleration the rate D term reads, rad/s^2; absent
when that filter is off), ``rint_x/y/z`` (the rate PID's integral, normalized torque); the
setpoints the outer loop holds, ENU: ``vsp_x/y/z`` (velocity setpoint, m/s), ``asp_x/y/z``
(PX4's acceleration setpoint ``acc_sp``, m/s^2), ``psi_sp``, ``dpsi_sp`` (yaw and yaw rate
setpoints, rad, rad/s); with a contact point (``contact_tip``), ``fc_x/y/z`` and
``dfc_x/y/z``: the measured contact force on the vehicle (N, world frame, at the tip) and its
rate (N/s), a ramp (``fc' = dfc``, ``dfc' = 0``: a known input the outer loop sets from the
force sensor at every tick, extrapolated between ticks); then the auxiliary rotors' chains of
integrators.

The contact wrench ``(R^T F, tip x R^T F)`` (body, about the CoM) adds ``F / m`` to the
vehicle's acceleration and ``J^-1 (tip x R^T F)`` to its angular acceleration, and so reaches
PX4's filtered velocity derivative ``vdot`` (PX4 differentiates the measured velocity); it
enters no input matrix, so Γ and the relative degrees are the contact-free composite's, while
the output derivatives and ``l`` carry it (exact for a force that is a ramp). The moment
reaches the angles at order 2 and the velocities at order 3, one order before the inputs: the
force's rate is part of ``l`` (``y^(rho)`` depends on ``F'``), unlike the certified class,
where the wrench enters at the inputs' order.

Inputs: ``u1 = [dasp_x, dasp_y, dasp_z, d2psi_sp]`` (the rate of the acceleration setpoint,
m/s^3, and the yaw-rate setpoint's rate, rad/s^2), ``u2`` the top of each auxiliary chain.
This is the **dynamic extension of the setpoints**: PX4's loop is not affine in its setpoints
(``acc_sp -> body z -> q_d -> rate_sp`` normalizes and takes angles), so the setpoints are
states and their rates the inputs. What PX4 reads (``trajectory_setpoint``) is a function of
the state: ``velocity = vsp``, ``yaw = psi_sp``, ``yawspeed = dpsi_sp`` (NED: converted), and
``acceleration = a_ff = acc_sp - (P (vsp - v) + vint - D vdot)`` (NED), with the velocity
setpoint consistent with it (``vsp' = a_ff``). Writing the state with ``acc_sp`` rather than
``a_ff`` is a linear change of coordinates (exact) that makes Γ depend on few states.

Approximations (each a stated departure from PX4's code, valid inside the envelope):

- **continuous time**: the multi-rate loops (velocity 100 Hz, attitude 200 Hz, rate 400 Hz)
  are taken continuous; the Butterworth is the analog prototype whose bilinear transform at
  IMU_GYRO_RATEMAX is PX4's filter (cutoff pre-warped, ``2 fs tan(pi fc / fs)``); the
  one-pole filters (MPC_VELD_LP, IMU_DGYRO_CUTOFF) are ``y' = 2 pi fc (u - y)``;
- **saturations off**: tilt (MPC_TILTMAX_AIR), thrust (MPC_THR_MIN/MAX, MPC_THR_XY_MARG),
  velocity limits, rate limits (MC_*RATE_MAX), integrator limits and anti-windup, allocator
  desaturation: none is active inside the envelope, so each is the identity there;
- the rate integrator's factor ``1 - (e / 400 deg/s)^2`` is kept (it is not a saturation);
- attitude errors below 180 deg (PX4's ``canonical()`` sign choices become smooth: the yaw
  part's half angle is ``atan(q_z / q_w)``, sign-invariant, equal to PX4's ``acos``/``asin``
  pair of the canonical quaternion); the setpoint attitude of ``bodyzToAttitude`` as
  ``Rz(yaw) Ry(theta) Rx(phi)`` (the same matrix: its body x is normal to ``[-sin yaw, cos
  yaw, 0]``);
- the hover thrust is the constant MPC_THR_HOVER (the estimator, MPC_USE_HTE, is a slow
  adaptation left out); the velocity and attitude are the true ones (no EKF).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ioext_pin.engine.envelope import Envelope, StateRange
from ioext_pin.engine.known_loop import KnownLoopSystem
from ioext_pin.engine.systems import Actuation
from ioext_pin.engine.theorem import IOExtProblem
from ioext_pin.errors import ConfigError
from ioext_pin.platforms.model import Platform
from ioext_pin.platforms.quadrotor import aux_channel_names, default_envelope, rigid_body_plant
from ioext_pin.platforms.rigid_body import contact_accelerations, rotation_rpy
from ioext_pin.px4.loop import ENU_TO_NED, FLU_TO_FRD, Airframe, Px4Loop
from ioext_pin.px4.parameters import Px4Parameters
from ioext_pin.px4.stages import ONE_G

__all__ = ["Px4CompositeProblem", "Px4Signals", "build_composite", "PX4_STATES",
           "SETPOINT_STATES", "SETPOINT_INPUTS", "CONTACT_STATES", "CONTACT_RATE_STATES",
           "quat_rpy", "smooth_attitude_control",
           "smooth_thrust_vector", "setpoint_attitude"]

#: PX4's memory (filter states as ``dterm`` only when IMU_DGYRO_CUTOFF filters)
PX4_STATES = tuple(f"{s}_{a}" for s in ("vint", "vdot") for a in "ned") + tuple(
    f"{s}_{a}" for s in ("gyro", "dgyro", "dterm", "rint") for a in "xyz")
SETPOINT_STATES = ("vsp_x", "vsp_y", "vsp_z", "asp_x", "asp_y", "asp_z", "psi_sp", "dpsi_sp")
SETPOINT_INPUTS = ("dasp_x", "dasp_y", "dasp_z", "d2psi_sp")
#: the measured contact force (N, world, on the vehicle at the tip), with ``contact_tip``
CONTACT_STATES = ("fc_x", "fc_y", "fc_z")
#: its rate (N/s)
CONTACT_RATE_STATES = ("dfc_x", "dfc_y", "dfc_z")
#: the rate integrator's error scale (rate_control.cpp: ``1 - (e / 400 deg/s)^2``)
_RATE_I_SCALE = math.radians(400.0)


# ---------------------------------------------------------------- quaternions in SX

def _qmul(q: ca.SX, p: ca.SX) -> ca.SX:
    w1, x1, y1, z1 = q[0], q[1], q[2], q[3]
    w2, x2, y2, z2 = p[0], p[1], p[2], p[3]
    return ca.vertcat(w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                      w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)


def _qconj(q: ca.SX) -> ca.SX:
    return ca.vertcat(q[0], -q[1], -q[2], -q[3])


def _dcm(q: ca.SX) -> ca.SX:
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def quat_rpy(phi: ca.SX, theta: ca.SX, psi: ca.SX) -> ca.SX:
    """The unit quaternion ``[w, x, y, z]`` of ``Rz(psi) Ry(theta) Rx(phi)`` (rad)."""
    cf, sf = ca.cos(phi / 2), ca.sin(phi / 2)
    ct, st = ca.cos(theta / 2), ca.sin(theta / 2)
    cp, sp = ca.cos(psi / 2), ca.sin(psi / 2)
    return _qmul(_qmul(ca.vertcat(cp, 0, 0, sp), ca.vertcat(ct, 0, st, 0)),
                 ca.vertcat(cf, sf, 0, 0))


# ---------------------------------------------------------------- PX4's stages, smooth forms

def smooth_thrust_vector(acc_sp: ca.SX, hover: float, decouple: bool) -> tuple[ca.SX, ca.SX]:
    """``PositionControl::_accelerationControl`` without its limits (tilt, MPC_THR_MIN):
    ``(body_z, thrust)``: the unit body z (NED, pointing down from the thrust) and the
    normalized collective thrust ``|thr_sp|`` of the NED acceleration setpoint (m/s^2)."""
    z_specific = -ONE_G if decouple else -ONE_G + acc_sp[2]
    bz = ca.vertcat(-acc_sp[0], -acc_sp[1], -z_specific)
    bz = bz / ca.norm_2(bz)
    collective = (acc_sp[2] * (hover / ONE_G) - hover) / bz[2]
    return bz, -collective


def setpoint_attitude(body_z: ca.SX, yaw: ca.SX) -> ca.SX:
    """``ControlMath::bodyzToAttitude`` for a body z with a positive down component: the
    quaternion of ``Rz(yaw) Ry(theta) Rx(phi)`` whose body z is ``body_z`` (NED)."""
    c, s = ca.cos(yaw), ca.sin(yaw)
    zx, zy = c * body_z[0] + s * body_z[1], -s * body_z[0] + c * body_z[1]
    return quat_rpy(ca.asin(-zy), ca.atan2(zx, body_z[2]), yaw)


def smooth_attitude_control(q: ca.SX, q_d: ca.SX, yawspeed: ca.SX, gains: np.ndarray,
                            yaw_weight: float) -> ca.SX:
    """``AttitudeControl::update`` (see :func:`ioext_pin.px4.stages.attitude_control`) without
    the rate limit, attitude errors below 180 deg (module docstring): the FRD rate setpoint
    (rad/s)."""
    w = min(max(yaw_weight, 0.0), 1.0)
    k = np.array(gains, float)
    if w > 1e-4:
        k[2] /= w
    e_z, e_z_d = _dcm(q)[:, 2], _dcm(q_d)[:, 2]
    cross = ca.cross(e_z, e_z_d)
    red = ca.vertcat(ca.dot(e_z, e_z_d) + ca.sqrt(ca.dot(e_z, e_z) * ca.dot(e_z_d, e_z_d)), cross)
    qd_red = _qmul(red / ca.norm_2(red), q)
    q_mix = _qmul(_qconj(qd_red), q_d)
    half = ca.atan(q_mix[3] / q_mix[0])
    qd = _qmul(qd_red, ca.vertcat(ca.cos(w * half), 0, 0, ca.sin(w * half)))
    qe = _qmul(_qconj(q), qd)
    return 2.0 * qe[1:] * ca.DM(k) + _dcm(q)[2, :].T * yawspeed


@dataclass(frozen=True)
class Px4Signals:
    """PX4's signals of the composite as SX expressions of its state (for tests and the outer
    loop): the NED acceleration setpoint, thrust vector direction and collective (normalized),
    the attitude and its setpoint (quaternions, NED/FRD), the FRD rate setpoint, the
    normalized torque, the commanded collective thrust (N) and torque (N m, FLU), and the
    acceleration feed-forward PX4 is sent (NED)."""

    acc_sp: ca.SX
    body_z: ca.SX
    thrust: ca.SX
    q: ca.SX
    q_d: ca.SX
    rate_sp: ca.SX
    torque: ca.SX
    f3_c: ca.SX
    tau_c: ca.SX
    acc_ff: ca.SX


class Px4CompositeProblem(IOExtProblem):
    """The :class:`~ioext_pin.engine.theorem.IOExtProblem` of the vehicle with PX4 inside.

    Attributes (beyond the engine's): ``platform``, ``params`` (the PX4 parameters),
    ``motor_time_constant`` (s), ``aux_order`` (integrators on each auxiliary thrust),
    ``aux_channel_names``, ``signals`` (:class:`Px4Signals`, in ``system.x``),
    ``signals_fn`` (``x -> [body_z, thrust, rate_sp, torque, f3_c, tau_c, acc_ff, acc_sp]``:
    NED/FRD, normalized thrust and torque, N and N m FLU for ``f3_c, tau_c``),
    ``contact_tip`` (body frame about the CoM, m; None: no contact states).
    """

    def __init__(self, platform: Platform, params: Px4Parameters, motor_time_constant: float,
                 aux_order: int = 3,
                 contact_tip: tuple[float, float, float] | None = None) -> None:
        system, signals, trim, self._mix = _build(platform, params, motor_time_constant,
                                                  aux_order, contact_tip)
        self.contact_tip = None if contact_tip is None else tuple(float(v) for v in contact_tip)
        self.platform, self.params = platform, params
        self.motor_time_constant, self.aux_order = float(motor_time_constant), int(aux_order)
        self.aux_channel_names = aux_channel_names(len(platform.auxiliary_rotors))
        self.auxiliary_rotor_names = tuple(r.name for r in platform.auxiliary_rotors)
        self.signals = signals
        self._trim = trim
        super().__init__(system, weight=float(platform.weight),
                         default_envelope=composite_envelope(platform, params, system.state_names),
                         description=f"{platform.name} with PX4 {_release()} inside "
                                     f"(setpoints extended, aux: {aux_order} integrators"
                                     f"{'' if contact_tip is None else ', contact force'})",
                         auxiliary_input_labels=tuple(
                             f"{u} of rotor {r}" for u, r in
                             zip(system.input_names[4:], self.auxiliary_rotor_names)))
        s = signals
        self.signals_fn = ca.Function(
            "px4_signals", [system.x],
            [s.body_z, s.thrust, s.rate_sp, s.torque, s.f3_c, s.tau_c, s.acc_ff, s.acc_sp],
            ["x"], ["body_z", "thrust", "rate_sp", "torque", "f3_c", "tau_c", "acc_ff", "acc_sp"])

    def limits_inactive(self, X: np.ndarray) -> np.ndarray:
        """Per state (rows of ``X``): whether every PX4 limit the model leaves out is inactive
        there (the model is PX4's cascade only there): velocity setpoint within MPC_XY_VEL_MAX
        and MPC_Z_VEL_MAX_UP/DN, vertical integral within g, setpoint tilt within
        MPC_TILTMAX_AIR, collective within MPC_THR_MIN..MAX, rate setpoint within
        MC_*RATE_MAX, rate integral within MC_*_INT_LIM, every actuator command in [0, 1] with
        and without the yaw torque (ControlAllocationSequentialDesaturation's two stages)."""
        X = np.atleast_2d(np.asarray(X, float))
        g, names = self.params.get, self.state_names
        out = np.asarray(self.signals_fn.map(X.shape[0])(X.T)[0:4], dtype=object)
        body_z, thrust, rate_sp, torque = (np.asarray(v, float) for v in out)
        vint_d = X[:, names.index("vint_d")]
        vsp_ned = X[:, [names.index(f"vsp_{a}") for a in "yxz"]] * [1.0, 1.0, -1.0]
        rate_max = np.radians([g("MC_ROLLRATE_MAX"), g("MC_PITCHRATE_MAX"), g("MC_YAWRATE_MAX")])
        int_lim = np.array([g("MC_RR_INT_LIM"), g("MC_PR_INT_LIM"), g("MC_YR_INT_LIM")])
        rint = X[:, [names.index(f"rint_{a}") for a in "xyz"]]
        control = np.vstack([torque, np.zeros((2, X.shape[0])), -thrust])
        no_yaw = control.copy()
        no_yaw[2] = 0.0                 # the allocator desaturates roll-pitch before adding yaw
        actuators = np.hstack([self._mix @ control, self._mix @ no_yaw])
        return ((np.hypot(vsp_ned[:, 0], vsp_ned[:, 1]) <= g("MPC_XY_VEL_MAX"))
                & (vsp_ned[:, 2] >= -g("MPC_Z_VEL_MAX_UP"))
                & (vsp_ned[:, 2] <= g("MPC_Z_VEL_MAX_DN"))
                & (np.abs(vint_d) <= ONE_G)
                & (body_z[2] >= math.cos(math.radians(g("MPC_TILTMAX_AIR"))))
                & (thrust[0] >= max(g("MPC_THR_MIN"), 1e-3)) & (thrust[0] <= g("MPC_THR_MAX"))
                & np.all(np.abs(rate_sp) <= rate_max[:, None], axis=0)
                & np.all(np.abs(rint) <= int_lim, axis=1)
                & np.all((actuators >= 0.0) & (actuators <= 1.0), axis=0).reshape(2, -1).all(0))

    def hover_trim_state(self) -> np.ndarray:
        """The equilibrium at hover (ENU yaw 0): ``f3 = m g``, and PX4's vertical integral and
        acceleration setpoint holding the difference between MPC_THR_HOVER and the thrust
        that hovers (both 0 when MPC_THR_HOVER is that thrust)."""
        return self._trim.copy()


def _release() -> str:
    from ioext_pin.px4 import PX4_RELEASE

    return PX4_RELEASE


def build_composite(platform: Platform, params: Px4Parameters | None = None,
                    motor_time_constant: float = 0.02, aux_order: int = 3,
                    contact_tip: tuple[float, float, float] | None = None
                    ) -> Px4CompositeProblem:
    """The composite problem (module docstring) of ``platform`` with PX4 ``params`` (default:
    v1.15.2's defaults), the motor model's time constant (s), ``aux_order`` integrators on
    each auxiliary thrust (3: the extension that keeps Condition 1; 2: the Quad-IO's own
    actuation, which then violates it) and, with ``contact_tip`` (the tool tip about the CoM,
    body frame, m), the measured contact force as held states ``fc_x/y/z``."""
    return Px4CompositeProblem(platform, params or Px4Parameters.defaults(),
                               motor_time_constant, aux_order, contact_tip)


def _build(platform: Platform, params: Px4Parameters, tau_m: float, aux_order: int,
           contact_tip: tuple[float, float, float] | None = None
           ) -> tuple[KnownLoopSystem, Px4Signals, np.ndarray, np.ndarray]:
    g = params.get
    fs = g("IMU_GYRO_RATEMAX")
    fc, fd = g("IMU_GYRO_CUTOFF"), g("IMU_DGYRO_CUTOFF")
    if not 0.0 < fc < fs / 2.0:
        raise ConfigError(f"the PX4 composite needs the gyro low pass on (0 < IMU_GYRO_CUTOFF "
                          f"< IMU_GYRO_RATEMAX / 2 = {fs / 2:g} Hz), got {fc:g}: without it "
                          "the rate D term differentiates the torque (an algebraic loop)")
    if aux_order < 1:
        raise ConfigError("the PX4 composite needs at least one integrator per auxiliary thrust")
    if not platform.auxiliary_rotors:
        raise ConfigError("the PX4 composite needs at least one auxiliary rotor")
    dterm_on = 0.0 < fd < fs / 2.0
    loop = Px4Loop(params, Airframe.from_platform(platform), (0, 4, 8, 12), tau_m)
    W4 = loop.airframe.wrench_rows @ np.diag(loop.airframe.thrust_max) @ loop.mix  # (4, 6)
    plant, aux_output = rigid_body_plant(platform)
    k = len(platform.auxiliary_rotors)
    aux = Actuation.integrator_chains(aux_channel_names(k), (aux_order,) * k)
    px4_names = tuple(n for n in PX4_STATES if dterm_on or not n.startswith("dterm"))
    contact = CONTACT_STATES + CONTACT_RATE_STATES if contact_tip is not None else ()
    names = (plant.state_names + ("f3", "df3") + px4_names + SETPOINT_STATES + contact
             + aux.state_names)
    n1 = len(names) - len(aux.state_names)
    x = ca.SX.sym("x", len(names))
    s = {nm: x[i] for i, nm in enumerate(names)}

    def vec(*keys: str) -> ca.SX:
        return ca.vertcat(*[s[key] for key in keys])

    C, D = ca.DM(ENU_TO_NED), ca.DM(FLU_TO_FRD)
    z = x[:12]
    xi2 = x[n1:]
    P, I_v, D_v = (ca.DM(row) for row in loop.vel_gains)
    Pr, Ir, Dr, FFr = (ca.DM(row) for row in loop.rate_gains)
    hover = loop.limits.hover
    vel_ned = ca.mtimes(C, z[3:6])
    vint, vdot = vec("vint_n", "vint_e", "vint_d"), vec("vdot_n", "vdot_e", "vdot_d")
    gyro, dgyro = vec("gyro_x", "gyro_y", "gyro_z"), vec("dgyro_x", "dgyro_y", "dgyro_z")
    dterm = vec("dterm_x", "dterm_y", "dterm_z") if dterm_on else dgyro
    rint = vec("rint_x", "rint_y", "rint_z")
    vsp_ned = ca.mtimes(C, vec("vsp_x", "vsp_y", "vsp_z"))
    acc_sp = ca.mtimes(C, vec("asp_x", "asp_y", "asp_z"))
    yaw_sp, yawspeed = math.pi / 2 - s["psi_sp"], -s["dpsi_sp"]

    body_z, thrust = smooth_thrust_vector(acc_sp, hover, loop.limits.decouple)
    q_d = setpoint_attitude(body_z, yaw_sp)
    q = quat_rpy(s["phi"], -s["theta"], math.pi / 2 - s["psi"])
    rate_sp = smooth_attitude_control(q, q_d, yawspeed, loop.att_gains, loop.yaw_weight)
    error = rate_sp - gyro
    torque = Pr * error + rint - Dr * dterm + FFr * rate_sp
    wrench = ca.mtimes(ca.DM(W4), ca.vertcat(torque, 0, 0, -thrust))
    f3_c, tau_c = wrench[0], wrench[1:4]
    acc_ff = acc_sp - (P * (vsp_ned - vel_ned) + vint - D_v * vdot)

    c2 = aux.alpha(xi2)
    zdot = plant.d(z) + ca.mtimes(plant.G_s(z), ca.vertcat(s["f3"], tau_c)) + ca.mtimes(
        plant.G_t(z), c2)
    if contact_tip is not None:
        zdot = zdot + _contact_rates(platform, z, vec(*CONTACT_STATES), contact_tip)
    w_m = 1.0 / float(tau_m)
    w_v, w_d = 2 * math.pi * g("MPC_VELD_LP"), 2 * math.pi * fd
    w_a = 2.0 * fs * math.tan(math.pi * fc / fs)
    parts = {
        "vint": I_v * (vsp_ned - vel_ned),
        "vdot": w_v * (ca.mtimes(C, zdot[3:6]) - vdot),
        "gyro": dgyro,
        "dgyro": w_a * w_a * (ca.mtimes(D, z[9:12]) - gyro) - math.sqrt(2.0) * w_a * dgyro,
        "dterm": w_d * (dgyro - dterm),
        "rint": Ir * error * (1.0 - (error / _RATE_I_SCALE) ** 2),
    }
    px4_dot = ca.vertcat(*[parts[key] for key in ("vint", "vdot", "gyro", "dgyro", "dterm", "rint")
                           if key != "dterm" or dterm_on])
    f = ca.vertcat(zdot, s["df3"], w_m * w_m * (f3_c - s["f3"]) - 2.0 * w_m * s["df3"],
                   px4_dot, ca.mtimes(C, acc_ff), ca.SX.zeros(3), s["dpsi_sp"], 0,
                   *([vec(*CONTACT_RATE_STATES), ca.SX.zeros(3)] if contact else []),
                   aux.phi(xi2))
    G1 = ca.SX.zeros(len(names), 4)
    for j, key in enumerate(("asp_x", "asp_y", "asp_z", "dpsi_sp")):
        G1[names.index(key), j] = 1
    G2 = ca.vertcat(ca.SX.zeros(n1, k), aux.G_a(xi2))
    system = KnownLoopSystem(
        name="vehicle + PX4", x=x, f=f, G1=G1, G2=G2, h1=plant.h1(z), h2=aux_output.h2(z),
        n1=n1, state_names=names, output_names=plant.output_names + aux_output.output_names,
        input_names=SETPOINT_INPUTS + aux.input_names)
    signals = Px4Signals(acc_sp, body_z, thrust, q, q_d, rate_sp, torque, f3_c, tau_c, acc_ff)
    return system, signals, _trim(platform, names, W4, hover), loop.mix


def _contact_rates(platform: Platform, z: ca.SX, force: ca.SX,
                   tip: tuple[float, float, float]) -> ca.SX:
    """What the contact force ``force`` (N, world, on the vehicle at the body point ``tip``
    about the CoM) adds to the 12 rigid-body states' derivative: ``F / m`` to the velocity,
    ``J^-1 (tip x R^T F)`` to the body rates (no gravity, no gyroscopic term: those are the
    vehicle's own)."""
    acc, alpha = contact_accelerations(float(platform.mass),
                                       ca.DM(np.asarray(platform.inertia, float)),
                                       rotation_rpy(z[6:9]), force, tip)
    return ca.vertcat(ca.SX.zeros(3), acc, ca.SX.zeros(3), alpha)


def _trim(platform: Platform, names: tuple[str, ...], W4: np.ndarray,
          hover: float) -> np.ndarray:
    """The hover equilibrium (:meth:`Px4CompositeProblem.hover_trim_state`)."""
    x = np.zeros(len(names))
    weight = float(platform.weight)
    x[names.index("f3")] = weight
    thrust = weight / -W4[0, 5]                     # normalized collective that hovers
    acc_z = ONE_G * (1.0 - thrust / hover)          # NED acc_sp that gives it
    x[names.index("vint_d")] = acc_z
    x[names.index("asp_z")] = -acc_z
    # the torque the thrust alone would make (zero for a symmetric airframe), held by rint
    rint = np.linalg.solve(W4[1:4, :3], W4[1:4, 5] * thrust)
    rint[np.abs(rint) <= 1e-12 * thrust] = 0.0      # round-off of a symmetric airframe
    for a, v in zip("xyz", rint):
        x[names.index(f"rint_{a}")] = v
    return x


def composite_envelope(platform: Platform, params: Px4Parameters,
                       names: tuple[str, ...]) -> Envelope:
    """The composite's default envelope: the Quad-IO's for the velocities, body rates,
    collective thrust and auxiliary thrusts; roll and pitch within two thirds of
    MPC_TILTMAX_AIR; PX4's acceleration setpoint with a horizontal part of at most half of
    ``g tan(MPC_TILTMAX_AIR)`` per axis and a vertical part of +-3 m/s^2, so that PX4's tilt and
    thrust limits are not reached from hover; its memory over ranges it reaches when flying
    the envelope (velocity integral +-3 m/s^2, filtered derivatives as the acceleration,
    the rate integral within MC_*_INT_LIM); a contact force within +-2 m g per axis and its
    rate within +-20 m g/s."""
    base = default_envelope(platform).ranges
    tilt = math.radians(params.get("MPC_TILTMAX_AIR"))
    lean = math.degrees(2.0 * tilt / 3.0)
    a_h = 0.5 * ONE_G * math.tan(min(tilt, math.radians(60.0)))
    r: dict[str, StateRange] = {n: base[n] for n in base if n in names}
    r["phi"] = r["theta"] = StateRange(-lean, lean, "deg")
    acc = {"x": StateRange(-a_h, a_h), "y": StateRange(-a_h, a_h), "z": StateRange(-3.0, 3.0)}
    for a, b in zip("xyz", "ned"):
        r[f"vsp_{a}"] = base[f"v{a}"]
        r[f"asp_{a}"] = acc[a]
        r[f"vint_{b}"] = StateRange(-3.0, 3.0)
        r[f"vdot_{b}"] = acc["z" if b == "d" else "x"]
        r[f"gyro_{a}"] = base[f"w{a}"]
        r[f"dgyro_{a}"] = r[f"dterm_{a}"] = StateRange(-10.0, 10.0)
    for a, lim in zip("xyz", ("MC_RR_INT_LIM", "MC_PR_INT_LIM", "MC_YR_INT_LIM")):
        r[f"rint_{a}"] = StateRange(-params.get(lim), params.get(lim))
    r["psi_sp"], r["dpsi_sp"] = base["psi"], base["wz"]
    for name in CONTACT_STATES:
        r[name] = StateRange(-2.0, 2.0, "weight")       # a push of up to twice the weight
        r[f"d{name}"] = StateRange(-20.0, 20.0, "weight")     # ... reached in 0.1 s
    for n in names:
        if n not in r and n.startswith("d2f"):
            r[n] = StateRange(-100.0, 100.0)
        if n not in r and n.startswith("d") and n[1:] in r:
            r[n] = base["df1"]
    return Envelope({n: r[n] for n in names}, "PX4 composite default envelope")

"""The input-output extension problem of an aerial manipulator (:mod:`.manipulator`).

Subsystems (paper notation), from the exact multibody dynamics
(:class:`ioext_pin.platforms.multibody.Multibody` over the platform's Pinocchio model):

- plant ``z = [p, v, phi, theta, psi, Omega, q, dq]``: world position and velocity of the point
  the flight controller regulates (``[manipulator] internal_velocity``: the base origin, or the
  robot's centre of mass, whose acceleration is then the external force over the total mass,
  exactly), roll-pitch-yaw and body angular velocity of the base (the paper's conventions,
  :mod:`ioext_pin.platforms.rigid_body`), the joint positions ``q_ALIAS`` and velocities
  ``dq_ALIAS``. ``c1 = [f3, tau]``: the legacy rotors' collective thrust along the base's z axis
  and torque about the base origin (base frame); ``c2``: one channel per joint (its torque
  ``tau_ALIAS``, or a servo's position reference ``qr_ALIAS`` with ``ddq = wn^2 (qr - q) - 2 zeta
  wn dq``), then one thrust per auxiliary rotor (``f1, f2, f4, ...``, its wrench about the base
  origin);
- primary actuation ``xi_a1 = [f3, df3]``, ``v1 = [d2f3, tau]`` (the paper's);
- auxiliary actuation: ``[[joints]] integrators`` (default 0) on each joint's command, the
  chain ``aux`` on each auxiliary rotor's thrust (the paper's double integrator by default);
- the certified internal controller is the paper's, *untouched*: designed on the single rigid
  body of the vehicle with the arm locked at home (``m_c, J_c`` =
  ``Manipulator.vehicle.mass, .inertia``, CoM at its frame's origin, as the paper models it),
  with ``rho1 = (3, 3, 3, 2)``. It measures its state ``z_c = [p, v, Phi, Omega]`` = the first
  12 plant states: ``p, v`` of the point ``internal_velocity`` names (``"base"``, where a flight
  controller's IMU is, or ``"com"``). The primary outputs ``y1 = [vx, vy, vz, psi]`` are that
  point's velocity and the base's yaw (:class:`ioext_pin.engine.systems.InternalModel`);
- auxiliary outputs ``y2``: the declared names (:func:`~.manipulator.output_vocabulary`).

Which of them satisfy Theorem 1 is the engine's finding (``ioext check PLATFORM``).
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

from ioext_pin.engine.envelope import Envelope, StateRange
from ioext_pin.engine.systems import (
    Actuation,
    AuxiliaryOutput,
    CompactSystem,
    InternalModel,
    Plant,
    compose,
    derivative_name,
)
from ioext_pin.engine.theorem import IOExtProblem
from ioext_pin.errors import ConfigError
from ioext_pin.platforms.manipulator import Manipulator, is_manipulator, load_manipulator
from ioext_pin.platforms.multibody import Kinematics, Multibody
from ioext_pin.platforms.quadrotor import (
    AUX_KINDS,
    PLANT_STATES,
    PRIMARY_OUTPUTS,
    REFERENCE_NAMES,
    QuadrotorProblem,
    aux_channel_names,
    default_envelope,
    load_problem,
)
from ioext_pin.platforms.rigid_body import euler_rates, newton_euler, rotation_rpy
from ioext_pin.platforms.rotors import wrench_matrix

__all__ = ["ManipulatorProblem", "build_system", "load_manipulator_problem", "load_any_problem",
           "plant_state_names", "plant_kinematics",
           "TORQUE_RATE_PER_EFFORT"]

#: Envelope of a torque channel's derivative: +- this many efforts per second (assumed).
TORQUE_RATE_PER_EFFORT = 10.0


def plant_state_names(manip: Manipulator) -> tuple[str, ...]:
    """``px .. wz`` then ``q_ALIAS`` and ``dq_ALIAS`` for every joint."""
    return (PLANT_STATES + tuple(f"q_{j.alias}" for j in manip.joints)
            + tuple(f"dq_{j.alias}" for j in manip.joints))


def _rpy_of(R: ca.SX) -> ca.SX:
    """Roll-pitch-yaw ``[phi, theta, psi]`` of ``R = Rz(psi) Ry(theta) Rx(phi)`` (``|theta| <
    pi/2``)."""
    return ca.vertcat(ca.atan2(R[2, 1], R[2, 2]),
                      ca.atan2(-R[2, 0], ca.sqrt(R[0, 0] ** 2 + R[1, 0] ** 2)),
                      ca.atan2(R[1, 0], R[0, 0]))


def _output(name: str, manip: Manipulator, z: ca.SX, kin: Kinematics) -> ca.SX:
    """The auxiliary output ``name`` as an expression of the plant state ``z``."""
    if name in ("phi", "theta"):
        return z[6 + ("phi", "theta").index(name)]
    if name.startswith("q_"):
        aliases = [j.alias for j in manip.joints]
        return z[12 + aliases.index(name[2:])]
    R, p, v, _ = kin.frame(manip.model, manip.end_effector)
    kind, axis = name[3:-1], name[-1]
    if kind == "p":
        return p["xyz".index(axis)]
    if kind == "v":
        return v["xyz".index(axis)]
    if name in ("ee_phi", "ee_theta", "ee_psi"):
        return _rpy_of(R)[("ee_phi", "ee_theta", "ee_psi").index(name)]
    raise ConfigError(f"unknown manipulator output {name!r}")


def _internal_plant(manip: Manipulator) -> Plant:
    """The flight controller's model: the paper's single body of mass ``m_c`` and inertia
    ``J_c`` (the vehicle with the arm at home), CoM at its frame's origin, ``c1 = [f3, tau]``."""
    z, c1, c2 = ca.SX.sym("zc", 12), ca.SX.sym("c1", 4), ca.SX.sym("c2", 0)
    vehicle = manip.vehicle
    acc, omega_dot = newton_euler(float(vehicle.mass), ca.DM.zeros(3),
                                  ca.DM(np.asarray(vehicle.inertia, float)),
                                  float(vehicle.gravity), rotation_rpy(z[6:9]), z[9:12],
                                  ca.vertcat(0, 0, c1[0]), c1[1:4])
    zdot = ca.vertcat(z[3:6], acc, euler_rates(z[6:9], z[9:12]), omega_dot)
    return Plant.from_dynamics(z, c1, c2, zdot, ca.vertcat(z[3:6], z[8]), PLANT_STATES,
                               PRIMARY_OUTPUTS)


def plant_kinematics(manip: Manipulator, mb: Multibody,
                     z: ca.SX) -> tuple[Kinematics, ca.SX, ca.SX]:
    """The kinematics of every joint, the base's rotation ``R`` (world from base) and local
    velocity ``nu = [v_b, w_b]`` at the plant state ``z`` (module docstring; with
    ``internal_velocity = "com"`` the base's position and velocity follow from the CoM's and
    its offset ``c(q)`` in the base frame)."""
    nj = mb.nj
    p, v, omega = z[0:3], z[3:6], z[9:12]
    q, dq = z[12:12 + nj], z[12 + nj:12 + 2 * nj]
    R = rotation_rpy(z[6:9])
    if manip.internal_velocity == "com":
        # z holds the CoM's position and velocity: the base's follow from the CoM's offset
        # c(q) in the base frame, and the CoM accelerates by the external force alone.
        local = mb.kinematics(ca.SX.eye(3), ca.SX.zeros(3), ca.SX.zeros(6), q, dq)
        c_q, dc_q = mb.com(local)
        p_base = p - ca.mtimes(R, c_q)
        v_base = v - ca.mtimes(R, ca.cross(omega, c_q) + dc_q)
    else:
        p_base, v_base = p, v
    nu = ca.vertcat(ca.mtimes(R.T, v_base), omega)
    return mb.kinematics(R, p_base, nu, q, dq), R, nu


def build_system(manip: Manipulator, *, aux: str = "double_integrator") -> CompactSystem:
    """The compact system of an aerial manipulator (module docstring)."""
    if aux not in AUX_KINDS:
        raise ConfigError(f"unknown auxiliary actuation {aux!r} (one of {', '.join(AUX_KINDS)})")
    mb = Multibody(manip.model)
    nj = mb.nj
    names = [manip.model.names[manip.model.getJointId(j.name)] for j in manip.joints]
    if tuple(names) != mb.joint_names:
        raise ConfigError("manipulator: every free joint of the model must be declared")
    rotors = manip.vehicle.auxiliary_rotors
    k = len(rotors)
    z = ca.SX.sym("z", 12 + 2 * nj)
    c1, c2 = ca.SX.sym("c1", 4), ca.SX.sym("c2", nj + k)
    v, rpy, omega = z[3:6], z[6:9], z[9:12]
    q, dq = z[12:12 + nj], z[12 + nj:]
    kin, R, nu = plant_kinematics(manip, mb, z)
    inputs = []
    for i, joint in enumerate(manip.joints):
        if joint.actuator == "torque":
            inputs.append(c2[i])
        else:
            assert joint.bandwidth is not None
            wn, zeta = joint.bandwidth, joint.damping_ratio
            inputs.append(wn ** 2 * (c2[i] - q[i]) - 2 * zeta * wn * dq[i])
    wrench = ca.vertcat(0, 0, c1[0], c1[1:4])
    if k:
        wrench += ca.mtimes(ca.DM(wrench_matrix(rotors, np.zeros(3))), c2[nj:])
    acc = mb.forward_dynamics(R, nu, q, dq, ca.vertcat(*inputs),
                              [j.actuator == "servo" for j in manip.joints], wrench)
    if manip.internal_velocity == "com":
        v_dot = ca.mtimes(R, wrench[:3]) / mb.mass - ca.vertcat(0, 0, mb.gravity)
    else:
        v_dot = ca.mtimes(R, acc.base[:3] + ca.cross(omega, nu[:3]))
    zdot = ca.vertcat(v, v_dot, euler_rates(rpy, omega), acc.base[3:], dq, acc.joints)
    plant = Plant.from_dynamics(z, c1, c2, zdot, ca.vertcat(v, rpy[2]),
                                plant_state_names(manip), PRIMARY_OUTPUTS)
    internal = InternalModel(_internal_plant(manip),
                             ca.Function("measure", [z], [z[:12]], ["z"], ["z_c"]))
    primary = Actuation.integrator_chains(("f3", "tau_x", "tau_y", "tau_z"), (2, 0, 0, 0))
    channels = tuple(j.channel for j in manip.joints) + aux_channel_names(k)
    orders = tuple(j.integrators for j in manip.joints) + (AUX_KINDS[aux],) * k
    auxiliary = Actuation.integrator_chains(channels, orders)
    h2 = ca.vertcat(*[_output(n, manip, z, kin) for n in manip.auxiliary_outputs])
    aux_output = AuxiliaryOutput.from_expression(z, h2, manip.auxiliary_outputs)
    return compose(plant, primary, auxiliary, aux_output, rho1=(3, 3, 3, 2),
                   reference_names=REFERENCE_NAMES,
                   name=f"{manip.name} (aux: {aux}, internal velocity: "
                        f"{manip.internal_velocity})",
                   internal_model=internal)


class ManipulatorProblem(IOExtProblem):
    """The :class:`~ioext_pin.engine.theorem.IOExtProblem` of an aerial manipulator.

    Attributes (beyond the engine's): ``manipulator``; ``platform`` (the vehicle with the arm
    locked at home: hover trim and rotor feasibility); ``aux``; ``aux_channel_names`` (the
    auxiliary *rotors'* thrust channels ``f1, f2, ...``, none for the bundled robots);
    ``joint_channel_names`` (``tau_ALIAS`` / ``qr_ALIAS``).
    """

    def __init__(self, manip: Manipulator, *, aux: str = "double_integrator") -> None:
        system = build_system(manip, aux=aux)
        self.manipulator = manip
        self.platform = manip.vehicle
        self.aux = aux
        self.aux_channel_names = aux_channel_names(len(manip.vehicle.auxiliary_rotors))
        self.joint_channel_names = tuple(j.channel for j in manip.joints)
        labels = [f"{u} of joint {j.name}" for u, j in
                  zip(system.input_names[4:], manip.joints)]
        labels += [f"{u} of rotor {r.name}" for u, r in
                   zip(system.input_names[4 + len(manip.joints):], manip.vehicle.auxiliary_rotors)]
        super().__init__(system, weight=float(manip.vehicle.weight),
                         default_envelope=self._envelope(manip, system), description=system.name,
                         auxiliary_input_labels=labels)

    @staticmethod
    def _envelope(manip: Manipulator, system: CompactSystem) -> Envelope:
        """The vehicle's default envelope plus the arm: each joint over its limits and
        ``+-max_velocity``; a torque channel over ``+-effort`` (its derivatives over
        ``+-TORQUE_RATE_PER_EFFORT`` efforts per second), a servo reference over the limits
        (its derivatives over ``+-max_velocity``)."""
        base = default_envelope(manip.vehicle)
        ranges = dict(base.ranges)
        for j in manip.joints:
            ranges[f"q_{j.alias}"] = StateRange(j.lower, j.upper)
            ranges[f"dq_{j.alias}"] = StateRange(-j.max_velocity, j.max_velocity)
            if j.actuator == "torque":
                ranges[j.channel] = StateRange(-j.effort, j.effort)
                rate = TORQUE_RATE_PER_EFFORT * j.effort
            else:
                ranges[j.channel] = StateRange(j.lower, j.upper)
                rate = j.max_velocity
            for lvl in range(1, j.integrators):
                ranges[derivative_name(j.channel, lvl)] = StateRange(-rate, rate)
        return Envelope({n: ranges[n] for n in system.state_names}, base.source)

    def hover_trim_state(self) -> np.ndarray:
        """Hover with the arm at home (SI): base level at rest at ``(0, 0, 10)`` m, ``f3 = m
        g``, every torque channel at the torque that holds its joint against gravity
        (``pin.computeGeneralizedGravity``), every servo reference at home, derivatives 0."""
        manip = self.manipulator
        x = np.zeros(self.n)
        names = self.state_names
        x[names.index("pz")] = 10.0
        x[names.index("f3")] = float(manip.vehicle.weight)
        q_home = manip.home_configuration()
        gravity = pin.computeGeneralizedGravity(manip.model, manip.model.createData(), q_home)
        for k, j in enumerate(manip.joints):
            x[names.index(f"q_{j.alias}")] = j.home
            if j.channel in names:
                x[names.index(j.channel)] = (gravity[6 + k] if j.actuator == "torque"
                                             else j.home)
        return x


def load_manipulator_problem(path: str | Path | None, *,
                             aux: str = "double_integrator") -> ManipulatorProblem:
    """Load an aerial manipulator's platform file and build its problem."""
    return ManipulatorProblem(load_manipulator(path), aux=aux)


def load_any_problem(path: str | Path | None, *,
                     aux: str = "double_integrator") -> QuadrotorProblem | ManipulatorProblem:
    """The problem of any platform file: an aerial manipulator's when it declares
    ``[[joints]]``, else the rigid platform's
    (:func:`ioext_pin.platforms.quadrotor.load_problem`)."""
    if is_manipulator(path):
        return load_manipulator_problem(path, aux=aux)
    return load_problem(path, aux=aux)

"""The true plant: the platform's rigid body (from Pinocchio) driven by rotor and contact wrenches.

State (18, the Quad-IO chart): ``x = [p (3), v (3), phi, theta, psi, Omega (3), f3, df3, f1, f2,
df1, df2]`` with ``p``, ``v`` the world position and velocity of the body origin (m, m/s), RPY
angles (rad, ``R = Rz(psi) Ry(theta) Rx(phi)``), ``Omega`` the body angular velocity (rad/s),
the collective thrust ``f3`` (N) with its rate, and the auxiliary thrusts ``f1, f2`` (N) with
their rates.

Inputs over one step: the internal controller's command ``v1 = [d2f3, tau]`` (N/s^2, N m),
the auxiliary command ``u2 = [d2f1, d2f2]`` (N/s^2) and the actuation noise
``n = [n_f1, n_f2, n_f3, n_tau]`` (see :mod:`ioext_pin.sim.noise`).

Actuation (both back-ends): the commanded collective thrust and torque ``[f3 + n_f3, tau + n_tau]``
are mixed to the legacy rotors with the pseudo-inverse of the rows ``[f_z, tau]`` of the legacy
wrench matrix about the body origin, optionally clipped to the rotors' thrust limits, and mapped
back through the full 6xN wrench matrix; the auxiliary thrusts ``[f1 + n_f1, f2 + n_f2]`` are
optionally clipped to their limits. Without saturation the legacy wrench is exactly
``[0, 0, f3, tau]``. The contact force at the tool tip (world frame) adds its force and its
moment ``tip x F`` about the body origin.

Two back-ends integrate the same ODE in the same chart:

- :class:`PinocchioPlant` (the reference): ``pinocchio.aba`` on the platform's free-flyer model,
  rotor and contact wrenches given as the free-flyer's joint torque (body frame, about the origin).
- :func:`casadi_plant`: the same equations in CasADi through
  :func:`ioext_pin.platforms.rigid_body.newton_euler` with mass, CoM and inertia read from the Pinocchio
  model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from ioext_pin.errors import ConfigError
from ioext_pin.platforms.model import Platform
from ioext_pin.platforms.rigid_body import euler_rates, newton_euler, rotation_rpy
from ioext_pin.sim.contact import Wall

__all__ = ["PlantParameters", "PinocchioPlant", "casadi_plant", "STATE_NAMES", "N_STATE", "N_THETA"]

STATE_NAMES = ("px", "py", "pz", "vx", "vy", "vz", "phi", "theta", "psi", "wx", "wy", "wz",
               "f3", "df3", "f1", "f2", "df1", "df2")
N_STATE = len(STATE_NAMES)
N_THETA = 10


@dataclass(frozen=True)
class PlantParameters:
    """Numbers the plant needs, read from a platform's Pinocchio model and rotor table.

    Attributes
    ----------
    mass, com, inertia : total mass (kg), CoM (m, body), inertia about the CoM (kg m^2, body axes),
        read from ``model.inertias[1]`` (the whole rigid body, tool included).
    gravity : g (m/s^2) from ``model.gravity``.
    tip : tool-tip position in the body frame (m); zeros when the platform has no tool.
    legacy_wrench, auxiliary_wrench : (6, n) body-frame wrench per unit thrust about the body
        ORIGIN.
    mixer : (n_legacy, 4) map from ``[f3, tau]`` to legacy rotor thrusts.
    legacy_limits, auxiliary_limits : (n, 2) thrust limits [min, max] (N).
    saturation : whether thrust limits are applied.
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray
    gravity: float
    tip: np.ndarray
    legacy_wrench: np.ndarray
    auxiliary_wrench: np.ndarray
    mixer: np.ndarray
    legacy_limits: np.ndarray
    auxiliary_limits: np.ndarray
    saturation: bool

    @property
    def theta(self) -> np.ndarray:
        """``[mass, inertia.ravel(order="F")]`` (10,): the input of :func:`casadi_plant`."""
        return np.concatenate([[self.mass], self.inertia.ravel(order="F")])

    @property
    def actuation_matrix(self) -> np.ndarray:
        """(6, 4) body wrench about the origin per ``[f3, tau]`` when no limit is active
        (``legacy_wrench @ mixer``, round-off below 1e-12 of its largest entry set to zero)."""
        B = self.legacy_wrench @ self.mixer
        B[np.abs(B) < 1e-12 * np.abs(B).max()] = 0.0
        return B

    @classmethod
    def from_platform(cls, platform: Platform, *, saturation: bool = False) -> PlantParameters:
        """Read the parameters of ``platform`` (its Pinocchio model for the rigid body)."""
        body = platform.model.inertias[1]
        if len(platform.auxiliary_rotors) != 2:
            raise ConfigError(f"{platform.name}: the Quad-IO plant needs exactly 2 auxiliary "
                              f"rotors (f1, f2), found {len(platform.auxiliary_rotors)}")
        origin = np.zeros(3)
        legacy = np.column_stack([r.wrench_per_thrust(origin) for r in platform.legacy_rotors])
        aux = np.column_stack([r.wrench_per_thrust(origin) for r in platform.auxiliary_rotors])
        allocation = legacy[2:6, :]
        if np.linalg.matrix_rank(allocation) < 4:
            raise ConfigError(f"{platform.name}: legacy rotors cannot produce [f3, tau] "
                              f"independently (allocation rank < 4)")
        tip = np.zeros(3) if platform.tip is None else np.array(platform.tip, dtype=float)
        return cls(
            mass=float(body.mass), com=np.array(body.lever), inertia=np.array(body.inertia),
            gravity=float(-platform.model.gravity.linear[2]), tip=tip,
            legacy_wrench=legacy, auxiliary_wrench=aux, mixer=np.linalg.pinv(allocation),
            legacy_limits=np.array([[r.thrust_min, r.thrust_max] for r in platform.legacy_rotors]),
            auxiliary_limits=np.array([[r.thrust_min, r.thrust_max]
                                       for r in platform.auxiliary_rotors]),
            saturation=saturation,
        )


def casadi_plant(params: PlantParameters, wall: Wall | None) -> ca.Function:
    """The plant as a CasADi Function.

    ``plant(x, v1, u2, n, theta) -> (xdot, contact_force, tip_position, aux_thrust)``: state
    derivative (18), contact force on the robot (3, N, world), tool-tip position (3, m, world)
    and applied auxiliary thrusts (2, N). Mass and inertia are an input,
    ``theta = [mass, inertia about the CoM (9, column-major)]`` (:attr:`PlantParameters.theta`),
    so one compiled function serves every mass/inertia mismatch; CoM, rotor geometry, limits,
    tool tip and wall are constants. Without saturation the mixing and the wrench map are
    folded into :attr:`PlantParameters.actuation_matrix`.
    """
    x = ca.SX.sym("x", N_STATE)
    v1 = ca.SX.sym("v1", 4)
    u2 = ca.SX.sym("u2", 2)
    n = ca.SX.sym("n", 6)
    theta = ca.SX.sym("theta", N_THETA)
    rpy, omega = x[6:9], x[9:12]
    rot = rotation_rpy(rpy)
    aux = x[14:16] + n[0:2]
    command = ca.vertcat(x[12] + n[2], v1[1:4] + n[3:6])
    if params.saturation:
        thrust = ca.mtimes(ca.DM(params.mixer), command)
        aux = ca.fmin(ca.fmax(aux, params.auxiliary_limits[:, 0]), params.auxiliary_limits[:, 1])
        thrust = ca.fmin(ca.fmax(thrust, params.legacy_limits[:, 0]), params.legacy_limits[:, 1])
        legacy = ca.mtimes(ca.DM(params.legacy_wrench), thrust)
    else:
        legacy = ca.mtimes(ca.sparsify(ca.DM(params.actuation_matrix)), command)
    wrench = legacy + ca.mtimes(ca.sparsify(ca.DM(params.auxiliary_wrench)), aux)
    tip = ca.DM(params.tip)
    tip_position = x[0:3] + ca.mtimes(rot, tip)
    if wall is None:
        force_world = ca.SX.zeros(3)
        force_body, torque_body = wrench[0:3], wrench[3:6]
    else:
        tip_velocity = x[3:6] + ca.mtimes(rot, ca.cross(omega, tip))
        force_world = ca.vertcat(*wall.force(tip_position, tip_velocity, ca))
        contact_body = ca.mtimes(rot.T, force_world)
        force_body = wrench[0:3] + contact_body
        torque_body = wrench[3:6] + ca.cross(tip, contact_body)
    acc, omega_dot = newton_euler(theta[0], ca.DM(params.com), ca.reshape(theta[1:10], 3, 3),
                                  params.gravity, rot, omega, force_body, torque_body)
    xdot = ca.vertcat(x[3:6], acc, euler_rates(rpy, omega), omega_dot,
                      x[13], v1[0], x[16], x[17], u2[0], u2[1])
    return ca.Function("plant", [x, v1, u2, n, theta], [xdot, force_world, tip_position, aux],
                       ["x", "v1", "u2", "n", "theta"],
                       ["xdot", "contact_force", "tip_position", "aux_thrust"])


class PinocchioPlant:
    """The reference plant: ``pinocchio.aba`` on the free-flyer model, in the 18-state chart.

    Mutable work buffers live here, the model stays untouched. ``rhs`` is written for speed
    (scalar ``math``, no ``np.cross``) because it runs four times per step.
    """

    def __init__(self, platform: Platform, params: PlantParameters, wall: Wall | None) -> None:
        self.model = platform.model
        self.data = self.model.createData()
        self.params = params
        self.wall = wall
        self._q = np.zeros(7)
        self._v = np.zeros(6)
        self._tau = np.zeros(6)
        self._command = np.zeros(4)
        self._xdot = np.zeros(N_STATE)
        self.contact_force = np.zeros(3)
        self.tip_position = np.zeros(3)
        self.aux_thrust = np.zeros(2)

    def observe(self, x: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(contact_force, tip_position, aux_thrust)`` at state ``x`` with noise ``n`` (world
        frame N, m; applied auxiliary thrusts N), what the sensors and the recorder see."""
        self.rhs(x, np.zeros(4), np.zeros(2), n)
        return self.contact_force, self.tip_position, self.aux_thrust

    def rhs(self, x: np.ndarray, v1: np.ndarray, u2: np.ndarray, n: np.ndarray) -> np.ndarray:
        """State derivative (18,) at ``x`` under held inputs; also updates ``contact_force``,
        ``tip_position`` and ``aux_thrust`` (world frame, N / m / N) for this state."""
        p = self.params
        phi, theta, psi = float(x[6]), float(x[7]), float(x[8])
        wx, wy, wz = float(x[9]), float(x[10]), float(x[11])
        cf, sf = math.cos(phi), math.sin(phi)
        ct, st = math.cos(theta), math.sin(theta)
        cp, sp = math.cos(psi), math.sin(psi)
        r00, r01, r02 = cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf
        r10, r11, r12 = sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf
        r20, r21, r22 = -st, ct * sf, ct * cf
        vx, vy, vz = float(x[3]), float(x[4]), float(x[5])
        # actuation -> body wrench about the origin
        aux = x[14:16] + n[0:2]
        cmd = self._command
        cmd[0] = x[12] + n[2]
        cmd[1:4] = v1[1:4] + n[3:6]
        thrust = p.mixer @ cmd
        if p.saturation:
            aux = np.minimum(np.maximum(aux, p.auxiliary_limits[:, 0]), p.auxiliary_limits[:, 1])
            thrust = np.minimum(np.maximum(thrust, p.legacy_limits[:, 0]), p.legacy_limits[:, 1])
        tau = self._tau
        tau[:] = p.legacy_wrench @ thrust
        tau += p.auxiliary_wrench @ aux
        self.aux_thrust = aux
        # tool tip and contact
        tx, ty, tz = p.tip
        px = x[0] + r00 * tx + r01 * ty + r02 * tz
        py = x[1] + r10 * tx + r11 * ty + r12 * tz
        pz = x[2] + r20 * tx + r21 * ty + r22 * tz
        self.tip_position = np.array((px, py, pz))
        if self.wall is not None:
            ox, oy, oz = wy * tz - wz * ty, wz * tx - wx * tz, wx * ty - wy * tx
            tvel = (vx + r00 * ox + r01 * oy + r02 * oz, vy + r10 * ox + r11 * oy + r12 * oz,
                    vz + r20 * ox + r21 * oy + r22 * oz)
            fw = self.wall.force((px, py, pz), tvel, np)
            fbx = r00 * fw[0] + r10 * fw[1] + r20 * fw[2]
            fby = r01 * fw[0] + r11 * fw[1] + r21 * fw[2]
            fbz = r02 * fw[0] + r12 * fw[1] + r22 * fw[2]
            tau[0] += fbx
            tau[1] += fby
            tau[2] += fbz
            tau[3] += ty * fbz - tz * fby
            tau[4] += tz * fbx - tx * fbz
            tau[5] += tx * fby - ty * fbx
            self.contact_force = np.array((float(fw[0]), float(fw[1]), float(fw[2])))
        # chart -> Pinocchio configuration and LOCAL velocity
        q = self._q
        q[0:3] = x[0:3]
        h = 0.5
        chf, shf = math.cos(h * phi), math.sin(h * phi)
        cht, sht = math.cos(h * theta), math.sin(h * theta)
        chp, shp = math.cos(h * psi), math.sin(h * psi)
        q[3] = shf * cht * chp - chf * sht * shp
        q[4] = chf * sht * chp + shf * cht * shp
        q[5] = chf * cht * shp - shf * sht * chp
        q[6] = chf * cht * chp + shf * sht * shp
        v = self._v
        lx = r00 * vx + r10 * vy + r20 * vz
        ly = r01 * vx + r11 * vy + r21 * vz
        lz = r02 * vx + r12 * vy + r22 * vz
        v[0], v[1], v[2] = lx, ly, lz
        v[3], v[4], v[5] = wx, wy, wz
        ddq = pin.aba(self.model, self.data, q, v, tau)
        # spatial (LOCAL) acceleration -> world acceleration of the origin: R (a + Omega x v)
        ax = ddq[0] + wy * lz - wz * ly
        ay = ddq[1] + wz * lx - wx * lz
        az = ddq[2] + wx * ly - wy * lx
        out = self._xdot
        out[0], out[1], out[2] = vx, vy, vz
        out[3] = r00 * ax + r01 * ay + r02 * az
        out[4] = r10 * ax + r11 * ay + r12 * az
        out[5] = r20 * ax + r21 * ay + r22 * az
        tt = st / ct
        out[6] = wx + (wy * sf + wz * cf) * tt
        out[7] = wy * cf - wz * sf
        out[8] = (wy * sf + wz * cf) / ct
        out[9:12] = ddq[3:6]
        out[12] = x[13]
        out[13] = v1[0]
        out[14] = x[16]
        out[15] = x[17]
        out[16] = u2[0]
        out[17] = u2[1]
        return out.copy()

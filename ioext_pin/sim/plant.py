"""The true plant: the platform's rigid body (from Pinocchio) driven by rotor and contact wrenches.

State (``14 + 2 k`` for ``k`` auxiliary rotors, the Quad-IO chart): ``x = [p (3), v (3), phi,
theta, psi, Omega (3), f3, df3, f_aux (k), df_aux (k)]`` with ``p``, ``v`` the world position and
velocity of the body origin (m, m/s), RPY angles (rad, ``R = Rz(psi) Ry(theta) Rx(phi)``),
``Omega`` the body angular velocity (rad/s), the collective thrust ``f3`` (N) with its rate, and
the auxiliary thrusts (N, named ``f1, f2, f4, f5, ...``: ``f3`` is the collective thrust) with
their rates (:func:`state_names`).

Inputs over one step: the internal controller's command ``v1 = [d2f3, tau]`` (N/s^2, N m),
the auxiliary command ``u2`` (k, N/s^2) and the actuation noise
``n = [n_aux (k), n_f3, n_tau (3)]`` (see :mod:`ioext_pin.sim.noise`).

Actuation (both back-ends): the commanded collective thrust and torque ``[f3 + n_f3, tau + n_tau]``
(about the CoM, the model's convention) are mixed to the legacy rotors with the pseudo-inverse of
the rows ``[f_z, tau]`` of the legacy wrench matrix about the CoM, optionally clipped to the rotors' thrust limits, and mapped
back through the full 6xN wrench matrix; the auxiliary thrusts ``f_aux + n_aux`` are optionally
clipped to their limits. Without saturation the legacy wrench about the CoM is exactly
``[0, 0, f3, tau]``. The
contact force at the tool tip (world frame) adds its force and its moment ``tip x F`` about the
body origin. The demanded rotor thrusts (before clipping, noise included) are an output: every
run reports them against the rotors' ranges.

Two back-ends integrate the same ODE in the same chart:

- :class:`PinocchioPlant` (the reference, written for clarity): ``pinocchio.aba`` on the
  platform's free-flyer model, the configuration from ``pin.rpy.rpyToMatrix`` and
  ``pin.Quaternion``, the RPY rates from ``pin.rpy.computeRpyJacobianInverse``;
- :func:`casadi_plant`: the same equations in CasADi through
  :func:`ioext_pin.platforms.rigid_body.newton_euler` with mass, CoM and inertia read from the
  Pinocchio model.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from ioext_pin.errors import ConfigError
from ioext_pin.platforms.model import Platform
from ioext_pin.platforms.rigid_body import euler_rates, newton_euler, rotation_rpy
from ioext_pin.sim.contact import Wall

__all__ = ["PlantParameters", "PlantKey", "PinocchioPlant", "casadi_plant", "state_names",
           "auxiliary_names", "N_THETA", "BODY_STATES"]

BODY_STATES = ("px", "py", "pz", "vx", "vy", "vz", "phi", "theta", "psi", "wx", "wy", "wz")
N_THETA = 10


def auxiliary_names(k: int) -> tuple[str, ...]:
    """Names of ``k`` auxiliary thrusts: ``f1, f2, f4, f5, ...`` (``f3`` is the collective)."""
    numbers = [i for i in range(1, k + 2) if i != 3][:k]
    return tuple(f"f{i}" for i in numbers)


def state_names(k: int) -> tuple[str, ...]:
    """The plant's state names for ``k`` auxiliary rotors (module docstring)."""
    aux = auxiliary_names(k)
    return BODY_STATES + ("f3", "df3") + aux + tuple(f"d{a}" for a in aux)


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
    mixer : (n_legacy, 4) map from ``[f3, tau]`` (thrust and torque about the CoM) to legacy
        rotor thrusts.
    legacy_limits, auxiliary_limits : (n, 2) thrust limits [min, max] (N).
    rotor_names : legacy then auxiliary rotor names.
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
    rotor_names: tuple[str, ...]
    saturation: bool

    @property
    def n_aux(self) -> int:
        """Number of auxiliary rotors ``k``."""
        return self.auxiliary_wrench.shape[1]

    @property
    def n_state(self) -> int:
        """State size ``14 + 2 k``."""
        return 14 + 2 * self.n_aux

    @property
    def n_noise(self) -> int:
        """Actuation-noise channels ``k + 4``."""
        return self.n_aux + 4

    @property
    def state_names(self) -> tuple[str, ...]:
        """The state layout (:func:`state_names`)."""
        return state_names(self.n_aux)

    @property
    def limits(self) -> np.ndarray:
        """(n_legacy + k, 2) thrust limits of every rotor (N), legacy first."""
        return np.vstack([self.legacy_limits, self.auxiliary_limits])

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

    @property
    def key(self) -> PlantKey:
        """Everything of the plant but mass and inertia (those are inputs), as a value."""
        return PlantKey(self)

    @classmethod
    def from_platform(cls, platform: Platform, *, saturation: bool = False) -> PlantParameters:
        """Read the parameters of ``platform`` (its Pinocchio model for the rigid body)."""
        body = platform.model.inertias[1]
        if not platform.auxiliary_rotors:
            raise ConfigError(f"{platform.name}: the Quad-IO plant needs auxiliary rotors")
        origin = np.zeros(3)
        legacy = np.column_stack([r.wrench_per_thrust(origin) for r in platform.legacy_rotors])
        aux = np.column_stack([r.wrench_per_thrust(origin) for r in platform.auxiliary_rotors])
        # the commanded [f3, tau] is the thrust and the torque about the CoM (the model's
        # convention): the mixer inverts the rows [f_z, tau] of the wrench about the CoM
        com = np.array(body.lever)
        allocation = np.column_stack([r.wrench_per_thrust(com)
                                      for r in platform.legacy_rotors])[2:6, :]
        if np.linalg.matrix_rank(allocation) < 4:
            raise ConfigError(f"{platform.name}: legacy rotors cannot produce [f3, tau] "
                              f"independently (allocation rank < 4)")
        tip = np.zeros(3) if platform.tip is None else np.array(platform.tip, dtype=float)
        rotors = platform.legacy_rotors + platform.auxiliary_rotors
        return cls(
            mass=float(body.mass), com=np.array(body.lever), inertia=np.array(body.inertia),
            gravity=float(-platform.model.gravity.linear[2]), tip=tip,
            legacy_wrench=legacy, auxiliary_wrench=aux, mixer=np.linalg.pinv(allocation),
            legacy_limits=np.array([[r.thrust_min, r.thrust_max] for r in platform.legacy_rotors]),
            auxiliary_limits=np.array([[r.thrust_min, r.thrust_max]
                                       for r in platform.auxiliary_rotors]),
            rotor_names=tuple(r.name for r in rotors), saturation=saturation,
        )


class PlantKey:
    """:class:`PlantParameters` without mass and inertia, equal and hashed by value (the
    compiled fold depends on these numbers only)."""

    def __init__(self, params: PlantParameters) -> None:
        self.params = params
        p = params
        self._key = (p.gravity, p.saturation, p.com.tobytes(), p.tip.tobytes(),
                     p.legacy_wrench.shape, p.legacy_wrench.tobytes(),
                     p.auxiliary_wrench.shape, p.auxiliary_wrench.tobytes(), p.mixer.tobytes(),
                     p.legacy_limits.tobytes(), p.auxiliary_limits.tobytes())

    def __hash__(self) -> int:
        return hash(self._key)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, PlantKey) and self._key == other._key


def casadi_plant(params: PlantParameters, wall: Wall | None) -> ca.Function:
    """The plant as a CasADi Function.

    ``plant(x, v1, u2, n, theta) -> (xdot, contact_force, tip_position, aux_thrust,
    rotor_thrust)``: state derivative, contact force on the robot (3, N, world), tool-tip
    position (3, m, world), applied auxiliary thrusts (k, N) and the demanded thrust of every
    rotor (legacy then auxiliary, N, before clipping). Mass and inertia are an input,
    ``theta = [mass, inertia about the CoM (9, column-major)]`` (:attr:`PlantParameters.theta`),
    so one compiled function serves every mass/inertia mismatch; CoM, rotor geometry, limits,
    tool tip and wall are constants. Without saturation the mixing and the wrench map are
    folded into :attr:`PlantParameters.actuation_matrix`.
    """
    k = params.n_aux
    x = ca.SX.sym("x", params.n_state)
    v1 = ca.SX.sym("v1", 4)
    u2 = ca.SX.sym("u2", k)
    n = ca.SX.sym("n", params.n_noise)
    theta = ca.SX.sym("theta", N_THETA)
    rpy, omega = x[6:9], x[9:12]
    rot = rotation_rpy(rpy)
    demanded_aux = x[14:14 + k] + n[0:k]
    aux = demanded_aux
    command = ca.vertcat(x[12] + n[k], v1[1:4] + n[k + 1:k + 4])
    demanded_legacy = ca.mtimes(ca.DM(params.mixer), command)
    if params.saturation:
        aux = ca.fmin(ca.fmax(aux, params.auxiliary_limits[:, 0]), params.auxiliary_limits[:, 1])
        thrust = ca.fmin(ca.fmax(demanded_legacy, params.legacy_limits[:, 0]),
                         params.legacy_limits[:, 1])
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
                      x[13], v1[0], x[14 + k:14 + 2 * k], u2)
    rotor_thrust = ca.vertcat(demanded_legacy, demanded_aux)
    return ca.Function("plant", [x, v1, u2, n, theta],
                       [xdot, force_world, tip_position, aux, rotor_thrust],
                       ["x", "v1", "u2", "n", "theta"],
                       ["xdot", "contact_force", "tip_position", "aux_thrust", "rotor_thrust"])


class PinocchioPlant:
    """The reference plant: ``pinocchio.aba`` on the free-flyer model, in the Quad-IO chart.

    Written for clarity, not speed (the compiled back-end is the fast one). The model stays
    untouched; ``data`` is this plant's Pinocchio workspace.
    """

    def __init__(self, platform: Platform, params: PlantParameters, wall: Wall | None) -> None:
        self.model = platform.model
        self.data = self.model.createData()
        self.params = params
        self.wall = wall
        self.k = params.n_aux
        self.actuation_matrix = params.actuation_matrix
        self.tip_moment = pin.skew(params.tip)       # r_tip x (.)

    def _command(self, x: np.ndarray, v1: np.ndarray, n: np.ndarray) -> np.ndarray:
        """``[f3 + n_f3, tau + n_tau]``: the collective thrust and torque commanded."""
        k = self.k
        return np.concatenate([[x[12] + n[k]], v1[1:4] + n[k + 1:k + 4]])

    def actuation(self, x: np.ndarray, v1: np.ndarray, n: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(wrench, aux_thrust, rotor_thrust)``: body wrench about the origin of the rotors
        (6), the applied auxiliary thrusts (k, N) and every rotor's demanded thrust (N)."""
        p, k = self.params, self.k
        demanded_aux = x[14:14 + k] + n[:k]
        demanded_legacy = p.mixer @ self._command(x, v1, n)
        aux, legacy = demanded_aux, demanded_legacy
        if p.saturation:
            aux = np.clip(aux, p.auxiliary_limits[:, 0], p.auxiliary_limits[:, 1])
            legacy = np.clip(legacy, p.legacy_limits[:, 0], p.legacy_limits[:, 1])
        wrench = p.legacy_wrench @ legacy + p.auxiliary_wrench @ aux
        return wrench, aux, np.concatenate([demanded_legacy, demanded_aux])

    def wrench(self, x: np.ndarray, v1: np.ndarray, n: np.ndarray) -> np.ndarray:
        """Body wrench of the rotors about the origin (6): :meth:`actuation`'s, through
        :attr:`PlantParameters.actuation_matrix` when no limit applies (as the compiled plant)."""
        if self.params.saturation:
            return self.actuation(x, v1, n)[0]
        k = self.k
        return (self.actuation_matrix @ self._command(x, v1, n)
                + self.params.auxiliary_wrench @ (x[14:14 + k] + n[:k]))

    def tip_motion(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World position (m) and velocity (m/s) of the tool tip."""
        R = pin.rpy.rpyToMatrix(x[6:9])
        tip = self.params.tip
        return x[0:3] + R @ tip, x[3:6] + R @ (pin.skew(x[9:12]) @ tip)

    def contact_force(self, x: np.ndarray) -> np.ndarray:
        """Force on the robot at the tool tip (N, world frame); zeros without a wall."""
        if self.wall is None:
            return np.zeros(3)
        position, velocity = self.tip_motion(x)
        return np.array(self.wall.force(position, velocity, np), dtype=float)

    def rhs(self, x: np.ndarray, v1: np.ndarray, u2: np.ndarray, n: np.ndarray) -> np.ndarray:
        """State derivative at ``x`` under held inputs ``v1``, ``u2`` and noise ``n``."""
        k = self.k
        rpy, omega = x[6:9], x[9:12]
        R = pin.rpy.rpyToMatrix(rpy)
        wrench = self.wrench(x, v1, n)
        if self.wall is not None:
            force_body = R.T @ self.contact_force(x)
            wrench[:3] += force_body
            wrench[3:] += self.tip_moment @ force_body
        q = np.concatenate([x[0:3], pin.Quaternion(R).coeffs()])
        v_local = np.concatenate([R.T @ x[3:6], omega])      # free-flyer velocity, LOCAL
        ddq = pin.aba(self.model, self.data, q, v_local, wrench)
        # spatial (LOCAL) acceleration -> world acceleration of the origin: R (a + Omega x v)
        acc = R @ (ddq[:3] + pin.skew(omega) @ v_local[:3])
        rpy_rate = pin.rpy.computeRpyJacobianInverse(rpy, pin.LOCAL) @ omega
        return np.concatenate([x[3:6], acc, rpy_rate, ddq[3:6], [x[13], v1[0]],
                               x[14 + k:14 + 2 * k], u2])

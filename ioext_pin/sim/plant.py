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
the rows ``[f_z, tau]`` of the legacy wrench matrix about the CoM, optionally clipped to the rotors'
thrust limits, and mapped
back through the full 6xN wrench matrix; the auxiliary thrusts ``f_aux + n_aux`` are optionally
clipped to their limits. Without saturation the legacy wrench about the CoM is exactly
``[0, 0, f3, tau]``. The
contact force at the tool tip (world frame) adds its force and its moment ``tip x F`` about the
body origin. The demanded rotor thrusts (before clipping, noise included) are an output: every
run reports them against the rotors' ranges.

The truer plant of :mod:`ioext_pin.sim.realism` (opt in; off, the equations above, the same
arithmetic): rotor thrusts as first-order states after the chart's (:func:`plant_size`), the
delayed command ``held = [f3, tau, f_aux]`` in place of the current one, and body and rotor drag
(:func:`drag_wrench`) added to the rotors' wrench.

Two back-ends integrate the same ODE in the same chart:

- :class:`PinocchioPlant` (the reference, written for clarity): ``pinocchio.aba`` on the
  platform's free-flyer model, the configuration from ``pin.rpy.rpyToMatrix`` and
  ``pin.SE3ToXYZQUAT``, the RPY rates from ``pin.rpy.computeRpyJacobianInverse``;
- :func:`casadi_plant`: the same equations in CasADi through
  :func:`ioext_pin.platforms.rigid_body.newton_euler` with mass, CoM and inertia read from the
  Pinocchio model.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from ioext_pin.errors import ConfigError
from ioext_pin.platforms.model import Platform
from ioext_pin.platforms.rigid_body import euler_rates, newton_euler, rotation_rpy
from ioext_pin.sim.contact import Wall
from ioext_pin.sim.realism import PlantDynamics

__all__ = ["PlantParameters", "PlantKey", "PinocchioPlant", "casadi_plant", "state_names",
           "auxiliary_names", "N_THETA", "BODY_STATES", "drag_wrench", "plant_size",
           "actuator_command", "trim_thrusts"]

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
    rotor_positions, rotor_axes : (n_legacy + k, 3) hub positions (m) and unit thrust axes,
        body frame, legacy first (the rotor drag of :mod:`ioext_pin.sim.realism`).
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
    rotor_positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    rotor_axes: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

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
    def n_rotors(self) -> int:
        """Number of rotors, legacy and auxiliary."""
        return len(self.rotor_names)

    @property
    def allocation(self) -> np.ndarray:
        """(4, n_legacy) ``[f_z, tau about the CoM]`` per unit thrust of each legacy rotor."""
        W = self.legacy_wrench
        return np.vstack([W[2:3], W[3:6] - np.cross(self.com, W[0:3].T).T])

    @property
    def max_torque(self) -> np.ndarray:
        """(3,) the largest torque (N m) the legacy rotors produce about each body axis through
        the CoM within their thrust limits (either sign, the others' torques free)."""
        lo, hi = self.legacy_limits[:, 0], self.legacy_limits[:, 1]
        rows = self.allocation[1:4]
        most = np.maximum(rows * lo, rows * hi).sum(axis=1)
        least = np.minimum(rows * lo, rows * hi).sum(axis=1)
        return np.maximum(most, -least)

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
            rotor_positions=np.array([r.position for r in rotors], dtype=float),
            rotor_axes=np.array([r.axis for r in rotors], dtype=float),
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
                     p.legacy_limits.tobytes(), p.auxiliary_limits.tobytes(),
                     p.rotor_positions.tobytes(), p.rotor_axes.tobytes())

    def __hash__(self) -> int:
        return hash(self._key)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, PlantKey) and self._key == other._key


def _cross(a: Any, b: Any) -> list[Any]:
    """``a x b`` as a 3-list (NumPy or CasADi entries alike)."""
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def drag_wrench(params: PlantParameters, dynamics: PlantDynamics, velocity_body: Any,
                omega: Any, thrust: Any, fabs: Any) -> tuple[list[Any], list[Any]]:
    """Body and rotor drag (:mod:`ioext_pin.sim.realism`) as ``(force, torque)``: 3-lists of the
    body-frame force (N) and its torque about the body ORIGIN (N m), for the origin's velocity
    ``velocity_body`` (m/s, body frame), body rates ``omega`` (rad/s) and the rotors' applied
    thrusts ``thrust`` (N, legacy then auxiliary); ``fabs`` is ``numpy.abs`` or
    ``casadi.fabs``."""
    com = params.com
    spin = _cross(omega, com)
    v = [velocity_body[j] + spin[j] for j in range(3)]          # CoM velocity, body frame
    d1, d2 = dynamics.drag_linear, dynamics.drag_quadratic
    force = [-(d1[j] * v[j] + d2[j] * fabs(v[j]) * v[j]) for j in range(3)]
    torque = _cross(com, force)
    if dynamics.rotor_drag > 0.0:
        for i in range(params.n_rotors):
            r, a = params.rotor_positions[i], params.rotor_axes[i]
            spin = _cross(omega, r)
            vi = [velocity_body[j] + spin[j] for j in range(3)]
            along = sum(a[j] * vi[j] for j in range(3))
            fi = [-dynamics.rotor_drag * fabs(thrust[i]) * (vi[j] - along * a[j])
                  for j in range(3)]
            ti = _cross(r, fi)
            force = [force[j] + fi[j] for j in range(3)]
            torque = [torque[j] + ti[j] for j in range(3)]
    return force, torque


def casadi_plant(params: PlantParameters, wall: Wall | None,
                 dynamics: PlantDynamics | None = None) -> ca.Function:
    """The plant as a CasADi Function.

    ``plant(x, v1, u2, n, theta) -> (xdot, contact_force, tip_position, aux_thrust,
    rotor_thrust)``: state derivative, contact force on the robot (3, N, world), tool-tip
    position (3, m, world), applied auxiliary thrusts (k, N) and the demanded thrust of every
    rotor (legacy then auxiliary, N, before clipping). Mass and inertia are an input,
    ``theta = [mass, inertia about the CoM (9, column-major)]`` (:attr:`PlantParameters.theta`),
    so one compiled function serves every mass/inertia mismatch; CoM, rotor geometry, limits,
    tool tip and wall are constants. Without saturation the mixing and the wrench map are
    folded into :attr:`PlantParameters.actuation_matrix`.

    With ``dynamics`` (:class:`~ioext_pin.sim.realism.PlantDynamics`) the function takes a sixth
    input ``held``, the delayed command ``[f3, tau, f_aux]`` (4 + k; size 0 without delay), and
    ``x`` carries the rotor thrusts after the chart's states when there is motor lag
    (:func:`plant_size`); drag adds to the rotors' wrench.
    """
    k = params.n_aux
    motors = dynamics is not None and dynamics.motors
    delayed = dynamics is not None and dynamics.delay > 0.0
    ns = params.n_state
    x = ca.SX.sym("x", plant_size(params, dynamics))
    v1 = ca.SX.sym("v1", 4)
    u2 = ca.SX.sym("u2", k)
    n = ca.SX.sym("n", params.n_noise)
    theta = ca.SX.sym("theta", N_THETA)
    held = ca.SX.sym("held", 4 + k if delayed else 0)
    rpy, omega = x[6:9], x[9:12]
    rot = rotation_rpy(rpy)
    f3, tau, f_aux = (held[0], held[1:4], held[4:]) if delayed else (x[12], v1[1:4],
                                                                       x[14:14 + k])
    demanded_aux = f_aux + n[0:k]
    aux = demanded_aux
    command = ca.vertcat(f3 + n[k], tau + n[k + 1:k + 4])
    demanded_legacy = ca.mtimes(ca.DM(params.mixer), command)
    thrust = demanded_legacy
    motor_rates = ca.SX.zeros(0)
    if params.saturation or motors:
        if params.saturation:
            aux = ca.fmin(ca.fmax(aux, params.auxiliary_limits[:, 0]),
                          params.auxiliary_limits[:, 1])
            thrust = ca.fmin(ca.fmax(demanded_legacy, params.legacy_limits[:, 0]),
                             params.legacy_limits[:, 1])
        if motors:
            assert dynamics is not None
            setpoint = ca.vertcat(thrust, aux)
            applied = x[ns:]
            motor_rates = (setpoint - applied) / ca.DM(
                dynamics.time_constants(params.rotor_names))
            thrust, aux = applied[:len(params.legacy_limits)], applied[len(params.legacy_limits):]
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
    if dynamics is not None and dynamics.drag:
        drag_force, drag_torque = drag_wrench(params, dynamics, ca.mtimes(rot.T, x[3:6]), omega,
                                              ca.vertcat(thrust, aux), ca.fabs)
        force_body = force_body + ca.vertcat(*drag_force)
        torque_body = torque_body + ca.vertcat(*drag_torque)
    acc, omega_dot = newton_euler(theta[0], ca.DM(params.com), ca.reshape(theta[1:10], 3, 3),
                                  params.gravity, rot, omega, force_body, torque_body)
    xdot = ca.vertcat(x[3:6], acc, euler_rates(rpy, omega), omega_dot,
                      x[13], v1[0], x[14 + k:14 + 2 * k], u2, motor_rates)
    rotor_thrust = ca.vertcat(demanded_legacy, demanded_aux)
    inputs, names = [x, v1, u2, n, theta], ["x", "v1", "u2", "n", "theta"]
    if dynamics is not None:
        inputs, names = inputs + [held], names + ["held"]
    return ca.Function("plant", inputs,
                       [xdot, force_world, tip_position, aux, rotor_thrust], names,
                       ["xdot", "contact_force", "tip_position", "aux_thrust", "rotor_thrust"])


def plant_size(params: PlantParameters, dynamics: PlantDynamics | None) -> int:
    """The plant's state size: the chart's ``14 + 2 k``, plus every rotor's thrust with motor
    lag."""
    return params.n_state + (params.n_rotors if dynamics is not None and dynamics.motors else 0)


def actuator_command(x: Any, v1: Any, k: int) -> Any:
    """The command ``c = [f3, tau, f_aux]`` (4 + k) the rotors receive (delayed with
    ``realism.delay``), from the state ``x`` and the internal controller's ``v1`` (NumPy or
    CasADi)."""
    if isinstance(x, np.ndarray):
        return np.concatenate([x[12:13], v1[1:4], x[14:14 + k]])
    return ca.vertcat(x[12], v1[1:4], x[14:14 + k])


def trim_thrusts(params: PlantParameters, x: np.ndarray) -> np.ndarray:
    """The rotor thrust setpoints (N, legacy then auxiliary) of state ``x`` without noise and
    torque: the motors' initial state."""
    k = params.n_aux
    thrust = params.mixer @ np.concatenate([[x[12]], np.zeros(3)])
    aux = x[14:14 + k]
    if params.saturation:
        thrust = np.clip(thrust, params.legacy_limits[:, 0], params.legacy_limits[:, 1])
        aux = np.clip(aux, params.auxiliary_limits[:, 0], params.auxiliary_limits[:, 1])
    return np.concatenate([thrust, aux])


class PinocchioPlant:
    """The reference plant: ``pinocchio.aba`` on the free-flyer model, in the Quad-IO chart.

    Written for clarity, not speed (the compiled back-end is the fast one), with one habit of
    the stepped loops: small products as ``A.dot(v)``, the same product as ``A @ v`` at a third
    of its call cost on 3-vectors (``analysis/bench/bench_plant_rhs.py``). The model stays
    untouched; ``data`` is this plant's Pinocchio workspace. ``dynamics``: the truer plant of
    :mod:`ioext_pin.sim.realism` (``x`` then carries the rotor thrusts with motor lag, and
    ``held`` is the delayed command), as :func:`casadi_plant`.
    """

    def __init__(self, platform: Platform, params: PlantParameters, wall: Wall | None,
                 dynamics: PlantDynamics | None = None) -> None:
        self.model = platform.model
        self.data = self.model.createData()
        self.params = params
        self.wall = wall
        self.k = params.n_aux
        self.actuation_matrix = params.actuation_matrix
        self.tip_moment = pin.skew(params.tip)       # r_tip x (.)
        self.dynamics = dynamics if dynamics is not None and dynamics.active else None
        if self.dynamics is not None and self.dynamics.motors:
            self.time_constants = self.dynamics.time_constants(params.rotor_names)
        # read once, not per call of the right-hand side
        self._limited = params.saturation or (self.dynamics is not None and self.dynamics.motors)
        self.auxiliary_wrench = params.auxiliary_wrench
        self.n_state = params.n_state

    def _command(self, x: np.ndarray, v1: np.ndarray, n: np.ndarray,
                 held: np.ndarray | None = None) -> np.ndarray:
        """``[f3 + n_f3, tau + n_tau]``: the collective thrust and torque commanded (from the
        delayed command ``held`` when given)."""
        k = self.k
        if held is not None:
            return held[0:4] + n[k:k + 4]
        command = v1 + n[k:k + 4]           # v1[0] (d2f3) is replaced by the state's f3
        command[0] = x[12] + n[k]
        return command

    def setpoints(self, x: np.ndarray, v1: np.ndarray, n: np.ndarray,
                  held: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(setpoint, demanded)``: every rotor's thrust setpoint (clipped with saturation)
        and demanded thrust (N, legacy then auxiliary)."""
        p, k = self.params, self.k
        demanded_aux = (x[14:14 + k] if held is None else held[4:]) + n[:k]
        demanded_legacy = p.mixer @ self._command(x, v1, n, held)
        aux, legacy = demanded_aux, demanded_legacy
        if p.saturation:
            aux = np.clip(aux, p.auxiliary_limits[:, 0], p.auxiliary_limits[:, 1])
            legacy = np.clip(legacy, p.legacy_limits[:, 0], p.legacy_limits[:, 1])
        return np.concatenate([legacy, aux]), np.concatenate([demanded_legacy, demanded_aux])

    def actuation(self, x: np.ndarray, v1: np.ndarray, n: np.ndarray,
                  held: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(wrench, aux_thrust, rotor_thrust)``: body wrench about the origin of the rotors
        (6), the applied auxiliary thrusts (k, N) and every rotor's demanded thrust (N)."""
        p = self.params
        nl = len(p.legacy_limits)
        setpoint, demanded = self.setpoints(x, v1, n, held)
        if self.dynamics is not None and self.dynamics.motors:
            setpoint = x[p.n_state:]                      # the motors' thrusts
        legacy, aux = setpoint[:nl], setpoint[nl:]
        wrench = p.legacy_wrench @ legacy + p.auxiliary_wrench @ aux
        return wrench, aux, demanded

    def wrench(self, x: np.ndarray, v1: np.ndarray, n: np.ndarray,
               held: np.ndarray | None = None) -> np.ndarray:
        """Body wrench of the rotors about the origin (6): :meth:`actuation`'s, through
        :attr:`PlantParameters.actuation_matrix` when no limit or motor applies (as the compiled
        plant)."""
        if self._limited:
            return self.actuation(x, v1, n, held)[0]
        k = self.k
        aux = (x[14:14 + k] if held is None else held[4:]) + n[:k]
        return (self.actuation_matrix.dot(self._command(x, v1, n, held))
                + self.auxiliary_wrench.dot(aux))

    def tip_motion(self, x: np.ndarray, R: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        """World position (m) and velocity (m/s) of the tool tip (``R``: the body's rotation
        at ``x`` when the caller has it)."""
        if R is None:
            R = pin.rpy.rpyToMatrix(x[6:9])
        tip = self.params.tip
        return x[0:3] + R.dot(tip), x[3:6] + R.dot(pin.skew(x[9:12]).dot(tip))

    def contact_force(self, x: np.ndarray, R: np.ndarray | None = None) -> np.ndarray:
        """Force on the robot at the tool tip (N, world frame); zeros without a wall (``R`` as
        :meth:`tip_motion`)."""
        if self.wall is None:
            return np.zeros(3)
        position, velocity = self.tip_motion(x, R)
        # the contact law on Python floats: the same operations, without NumPy's per-scalar cost
        return np.array(self.wall.force(position.tolist(), velocity.tolist(), np), dtype=float)

    def rhs(self, x: np.ndarray, v1: np.ndarray, u2: np.ndarray, n: np.ndarray,
            held: np.ndarray | None = None) -> np.ndarray:
        """State derivative at ``x`` under held inputs ``v1``, ``u2`` and noise ``n`` (and the
        delayed command ``held``)."""
        k = self.k
        rpy, omega = x[6:9], x[9:12]
        R = pin.rpy.rpyToMatrix(rpy)
        wrench = self.wrench(x, v1, n, held)
        if self.wall is not None:
            force_body = R.T.dot(self.contact_force(x, R))
            wrench[:3] += force_body
            wrench[3:] += self.tip_moment.dot(force_body)
        dyn = self.dynamics
        tail = []
        if dyn is not None:
            setpoint = self.setpoints(x, v1, n, held)[0]
            applied = x[self.n_state:] if dyn.motors else setpoint
            if dyn.motors:
                tail.append((setpoint - applied) / self.time_constants)     # motor rates
            if dyn.drag:
                force, torque = drag_wrench(self.params, dyn, R.T @ x[3:6], omega, applied, np.abs)
                wrench = wrench + np.concatenate([force, torque])
        q = pin.SE3ToXYZQUAT(pin.SE3(R, x[0:3]))             # free-flyer configuration
        v_local = np.concatenate([R.T.dot(x[3:6]), omega])      # free-flyer velocity, LOCAL
        ddq = pin.aba(self.model, self.data, q, v_local, wrench)
        # spatial (LOCAL) acceleration -> world acceleration of the origin: R (a + Omega x v)
        acc = R.dot(ddq[:3] + pin.skew(omega).dot(v_local[:3]))
        rpy_rate = pin.rpy.computeRpyJacobianInverse(rpy, pin.LOCAL).dot(omega)
        return np.concatenate([x[3:6], acc, rpy_rate, ddq[3:6], x[13:14], v1[0:1],
                               x[14 + k:14 + 2 * k], u2, *tail])

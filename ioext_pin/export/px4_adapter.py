"""The PX4 offboard adapter of the exported outer loop: the Python reference of ``ioext_px4.c``.

``ioext export --target px4`` wraps the outer loop (:mod:`ioext_pin.export.outer_loop`) in an
adapter whose inputs are PX4's estimates and whose outputs are PX4's offboard setpoint. One
:meth:`Px4Adapter.step` (and ``ioext_px4_step`` in C, the same rules):

1. **Inputs** (PX4 v1.15.2 uORB, NED world / FRD body): ``vehicle_local_position`` ``x, y, z``
   (m) and ``vx, vy, vz`` (m/s); ``vehicle_attitude.q`` (``w, x, y, z``, FRD body to NED);
   ``vehicle_angular_velocity.xyz`` (rad/s, FRD); ``vehicle_thrust_setpoint.xyz[2]`` (the last
   normalised body-z thrust, negative up); the auxiliary rotors' last commands ``f_i`` (N) and
   their rates ``df_i`` (N/s), as the previous step returned them. The law's desired slots ``yd``
   are in its own frames (ENU world, FLU body; ``IOEXT_YD_*``).
2. **Frames**: ``p, v`` ENU ``= E p, E v`` with ``E`` = :data:`~ioext_pin.px4.loop.ENU_TO_NED`
   (its own inverse); the chart's roll, pitch, yaw (Z-Y-X, body FLU to world ENU) of
   ``R = E R(q) F``, ``F`` = :data:`~ioext_pin.px4.loop.FLU_TO_FRD`; body rate FLU ``= F w``.
3. **Collective thrust** ``f3`` and its rate (PX4 estimates neither) from the motor model of
   :mod:`ioext_pin.px4.loop`: a critically damped second-order response of time constant
   ``tau`` to the commanded thrust ``f3_c = -thrust_z * s``, ``s = m g / MPC_THR_HOVER`` (N per
   unit normalised thrust), propagated exactly over the time since the previous step with the
   command held at the mean of the previous and the current set-point (the set-point changes
   between the adapter's samples). The first step starts the model at ``f3 = f3_c``,
   ``df3 = 0``.
4. **The law** (:class:`~ioext_pin.export.controller.InProcessController`, ``ioext_step``) on the
   legacy state ``[p, v, phi, theta, psi, w, f3, df3, f_aux, df_aux]``.
5. **Outputs**: ``trajectory_setpoint`` (msg/TrajectorySetpoint.msg of v1.15.2) with
   ``position`` NaN (velocity control), ``velocity = E vx^(0)``, ``acceleration = E vx^(1)``,
   ``jerk = E vx^(2)``, ``yaw = wrap(pi/2 - psi^(0))``, ``yawspeed = -psi^(1)``; the higher
   reference slots (snap, yaw acceleration) have no field. The auxiliary commands at the next
   step ``f + dt df + dt^2/2 d2f`` and ``df + dt d2f`` (the double-integrator auxiliary model,
   ``d2f = u2``).

Source: PX4 v1.15.2 (:data:`~ioext_pin.px4.PX4_COMMIT`): the inputs' fields and frames are those
of ``msg/VehicleLocalPosition.msg``, ``msg/VehicleAttitude.msg`` ("FRD body frame to the NED
earth frame", Hamilton, ``w, x, y, z``), ``msg/VehicleAngularVelocity.msg`` and
``msg/VehicleThrustSetpoint.msg`` (``xyz`` in ``[-1, 1]``, body axes); the output's are
``msg/TrajectorySetpoint.msg`` (``jerk`` "for logging only"): PX4's position controller reads
``position, velocity, acceleration, yaw, yawspeed`` (``PositionControl::setInputSetpoint``,
``src/modules/mc_pos_control/PositionControl/PositionControl.cpp``).

Invalid steps: ``dt`` or ``t`` not finite, ``dt < 0`` or ``t`` before the previous step ->
``BAD_ARGUMENT``; a non-finite estimate -> ``NON_FINITE``; in both cases the motor model is
untouched. Any status but OK (the law's too) returns the setpoint of the law's safe command and
holds the auxiliary thrusts (rates 0). The outputs are never NaN except ``position``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np

from ioext_pin.errors import ConfigError
from ioext_pin.export.controller import InProcessController, Status
from ioext_pin.export.outer_loop import OuterLoop
from ioext_pin.px4.loop import ENU_TO_NED, FLU_TO_FRD
from ioext_pin.px4.stages import quat_dcm
from ioext_pin.sim.px4_step import slot_offsets

if TYPE_CHECKING:
    from ioext_pin.platforms.model import Platform

__all__ = ["MotorModel", "ThrustEstimate", "AdapterLayout", "Px4Adapter", "Px4Step",
           "legacy_state", "core_state", "chart_angles", "setpoint_of", "trajectory_setpoint",
           "N_SETPOINT", "estimate_width", "platform_of"]

#: trajectory_setpoint fields written: position (3), velocity (3), acceleration (3), jerk (3),
#: yaw, yawspeed
N_SETPOINT = 14
_CORE = ("px", "py", "pz", "vx", "vy", "vz", "phi", "theta", "psi", "wx", "wy", "wz", "f3", "df3")


def platform_of(law: OuterLoop) -> Platform:
    """The :class:`~ioext_pin.platforms.model.Platform` ``law``'s problem was built from."""
    return cast("Platform", law.problem.platform)


def estimate_width(n_aux: int) -> int:
    """Doubles of one flat estimate: position 3, velocity 3, q 4, rate 3, thrust_z 1, aux 2k."""
    return 14 + 2 * n_aux


@dataclass(frozen=True)
class MotorModel:
    """The collective-thrust estimate (module docstring, step 3).

    Attributes
    ----------
    time_constant : s, > 0. thrust_scale : N per unit normalised thrust, > 0.
    """

    time_constant: float
    thrust_scale: float

    def __post_init__(self) -> None:
        for name in ("time_constant", "thrust_scale"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"the PX4 motor model's {name} must be finite and > 0, "
                                  f"got {value}")

    def propagate(self, f: float, df: float, command: float, dt: float) -> tuple[float, float]:
        """``(f, df)`` (N, N/s) after ``dt`` s of ``f'' = w^2 (command - f) - 2 w f'``,
        ``w = 1 / time_constant``, exactly (the error decays as
        ``(e0 + (de0 + w e0) t) e^{-wt}``)."""
        w = 1.0 / self.time_constant
        e = f - command
        b = df + w * e
        decay = math.exp(-w * dt)
        return command + (e + b * dt) * decay, (df - w * b * dt) * decay


class ThrustEstimate:
    """The motor model's running estimate of ``f3, df3`` from PX4's thrust set-points (module
    docstring, step 3): the first update starts it at ``f3 = f3_c``, ``df3 = 0``."""

    def __init__(self, motor: MotorModel) -> None:
        self.motor = motor
        self.started = False
        self.t_last, self.thrust_z, self.f3, self.df3 = 0.0, 0.0, 0.0, 0.0

    def accepts(self, t: float) -> bool:
        """Whether ``t`` (s) may follow the previous update (not before it)."""
        return not self.started or t >= self.t_last

    def update(self, t: float, thrust_z: float) -> None:
        """Advance to ``t`` (s) with the new set-point ``thrust_z`` (normalised, < 0 up)."""
        scale = self.motor.thrust_scale
        if self.started:
            held = -0.5 * (self.thrust_z + thrust_z) * scale
            self.f3, self.df3 = self.motor.propagate(self.f3, self.df3, held, t - self.t_last)
        else:
            self.f3, self.df3, self.started = -thrust_z * scale, 0.0, True
        self.t_last, self.thrust_z = t, thrust_z


@dataclass(frozen=True)
class AdapterLayout:
    """Where the adapter's quantities sit in the law's vectors.

    Attributes
    ----------
    aux : auxiliary rotor names (``f1, f2, ...``). state_index : (n_x,) index into
        ``[core (14), f_aux (k), df_aux (k)]`` of every state. slots : index of order 0 of
        ``vx, vy, vz, psi`` in the reference slots.
    """

    aux: tuple[str, ...]
    state_index: tuple[int, ...]
    slots: tuple[int, ...]

    @classmethod
    def of(cls, law: OuterLoop) -> AdapterLayout:
        """The layout of ``law``; ConfigError (one line) when it is not the legacy multirotor
        with double-integrator auxiliary rotors that PX4's setpoint can carry."""
        problem = law.problem
        aux_inputs = problem.input_names[problem.p1:]
        if not all(n.startswith("d2f") for n in aux_inputs):
            raise ConfigError("--target px4 needs the double-integrator auxiliary model "
                              f"(--aux double_integrator); the auxiliary inputs are "
                              f"{', '.join(aux_inputs)}")
        aux = tuple(n[2:] for n in aux_inputs)
        known = (*_CORE, *aux, *("d" + a for a in aux))
        missing = [n for n in (*_CORE, *aux, *("d" + a for a in aux))
                   if n not in problem.state_names]
        extra = [n for n in problem.state_names if n not in known]
        if missing or extra:
            raise ConfigError("--target px4 needs the legacy multirotor state; "
                              + (f"missing {', '.join(missing)}" if missing else
                                 f"unknown states {', '.join(extra)}"))
        return cls(aux, tuple(known.index(n) for n in problem.state_names),
                   slot_offsets(problem.output_names, tuple(problem.rho1)))


def chart_angles(q: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad; Z-Y-X, FLU body to ENU world) of PX4's attitude ``q``
    (``w, x, y, z``, FRD body to NED); yaw in ``(-pi, pi]``."""
    R = ENU_TO_NED @ quat_dcm(np.asarray(q, float)) @ FLU_TO_FRD
    return (math.atan2(R[2, 1], R[2, 2]), math.asin(min(1.0, max(-1.0, -R[2, 0]))),
            math.atan2(R[1, 0], R[0, 0]))


def core_state(estimate: np.ndarray, f3: float, df3: float) -> np.ndarray:
    """``[p, v, phi, theta, psi, w, f3, df3, f_aux, df_aux]`` (ENU/FLU) of one flat PX4
    estimate (:func:`estimate_width`) and the thrust estimate ``f3`` (N), ``df3`` (N/s)."""
    e = np.asarray(estimate, float)
    return np.concatenate([ENU_TO_NED @ e[0:3], ENU_TO_NED @ e[3:6], chart_angles(e[6:10]),
                           FLU_TO_FRD @ e[10:13], [f3, df3], e[14:]])


def legacy_state(layout: AdapterLayout, estimate: np.ndarray, f3: float,
                 df3: float) -> np.ndarray:
    """The law's state ``x`` of one flat PX4 estimate and the thrust estimate (:func:`core_state`
    in the law's layout)."""
    return core_state(estimate, f3, df3)[list(layout.state_index)]


def trajectory_setpoint(velocity: np.ndarray, acceleration: np.ndarray, yaw: float,
                        yaw_rate: float, jerk: np.ndarray | None) -> np.ndarray:
    """``trajectory_setpoint`` (:data:`N_SETPOINT`: position NaN, velocity, acceleration, jerk
    (NaN when None) NED; yaw, yawspeed) of NED ``velocity``, ``acceleration``, ``jerk`` and the
    ENU ``yaw`` (rad) and ``yaw_rate`` (rad/s): ``yaw = wrap(pi/2 - yaw)``, ``-yaw_rate``."""
    heading = math.pi / 2.0 - float(yaw)
    return np.concatenate([np.full(3, math.nan), velocity, acceleration,
                           np.full(3, math.nan) if jerk is None else jerk,
                           [math.atan2(math.sin(heading), math.cos(heading)), -float(yaw_rate)]])


def setpoint_of(layout: AdapterLayout, refs: np.ndarray) -> np.ndarray:
    """``trajectory_setpoint`` (:func:`trajectory_setpoint`) of the law's reference slots (ENU;
    module docstring, step 5)."""
    vx, vy, vz, yaw = layout.slots
    order = [ENU_TO_NED @ refs[[vx + i, vy + i, vz + i]] for i in range(3)]
    return trajectory_setpoint(order[0], order[1], float(refs[yaw]), float(refs[yaw + 1]),
                               order[2])


@dataclass(frozen=True)
class Px4Step:
    """One step's outputs.

    Attributes
    ----------
    setpoint : (14,) trajectory_setpoint (:func:`setpoint_of`). aux_thrust, aux_rate : (k,)
        the auxiliary commands (N, N/s). status : :class:`Status`. f3, df3 : the motor model's
        estimate used (N, N/s). x : the law's state of the step.
    """

    setpoint: np.ndarray
    aux_thrust: np.ndarray
    aux_rate: np.ndarray
    status: Status
    f3: float
    df3: float
    x: np.ndarray


class Px4Adapter:
    """The adapter of the module docstring over ``law`` with ``motor``."""

    def __init__(self, law: OuterLoop, motor: MotorModel) -> None:
        self.layout = AdapterLayout.of(law)
        self.motor = motor
        self.law = InProcessController(law)
        self.reset()

    def reset(self) -> None:
        """A fresh start: the law's reset, no motor-model state."""
        self.law.reset()
        self.thrust = ThrustEstimate(self.motor)

    def step(self, t: float, estimate: np.ndarray, yd: np.ndarray, dt: float) -> Px4Step:
        """One step at ``t`` (s) with the flat ``estimate``, desired slots ``yd`` and ``dt``
        (s) until the next step (module docstring)."""
        e = np.asarray(estimate, float)
        k = len(self.layout.aux)
        if not (math.isfinite(t) and math.isfinite(dt) and dt >= 0.0) or (
                not self.thrust.accepts(t)):
            return self._safe(e, Status.BAD_ARGUMENT)
        if not np.isfinite(e).all():
            return self._safe(e, Status.NON_FINITE)
        self.thrust.update(t, float(e[13]))
        x = legacy_state(self.layout, e, self.thrust.f3, self.thrust.df3)
        result = self.law.step(t, x, yd, dt)
        if result.status != Status.OK:
            return self._safe(e, result.status, x)
        f, df = e[14:14 + k], e[14 + k:14 + 2 * k]
        return Px4Step(setpoint_of(self.layout, result.refs), f + dt * df + 0.5 * dt * dt *
                       result.u2, df + dt * result.u2, Status.OK, self.thrust.f3,
                       self.thrust.df3, x)

    def _safe(self, e: np.ndarray, status: Status, x: np.ndarray | None = None) -> Px4Step:
        k = len(self.layout.aux)
        held = e[14:14 + k] if np.isfinite(e[14:14 + k]).all() else np.zeros(k)
        return Px4Step(setpoint_of(self.layout, self.law.safe_command[0]), held.copy(),
                       np.zeros(k), status, self.thrust.f3, self.thrust.df3,
                       np.full(len(self.layout.state_index), math.nan) if x is None else x)

"""Reference kinds: what the vehicle is asked to do, one class per kind.

A reference gives the desired slots ``yd_i^(0..r_i)`` of the three velocity outputs ``vx, vy,
vz`` (world frame, m/s and derivatives); the yaw output ``psi`` gets the constant ``yaw`` (rad)
and every other output (``phi``, ``theta`` or a declared auxiliary output) the set-point 0 with
zero derivatives. A kind may carry its own states (``n_states``, integrated by the controller
with forward Euler) and may read the measured state and contact force.

Kinds (``[reference] kind = ...`` in a scenario file; each class lists its own keys):

- :class:`LissajousReference` (``"lissajous"``): ``v_d = [-A w sin(w t), A w cos(2 w t), 0]``;
- :class:`LineReference` (``"line"``): constant ``v_d``;
- :class:`ForceReference` (``"force"``): approach a wall, touch it and hold a force on it;
- :class:`~ioext_pin.flightlog.references.LogReference` (``"log"``): a PX4 log's velocity and
  yaw set-points; :class:`~ioext_pin.flightlog.references.IdentReference` (``"ident"``): the
  identification flight's multisines (module :mod:`ioext_pin.flightlog.references`).

Adding a kind means adding one subclass of :class:`Reference` with a unique ``kind``: the
scenario parser finds it in :data:`REFERENCE_KINDS`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np

from ioext_pin.errors import ConfigError
from ioext_pin.platforms.rigid_body import rotation_rpy
from ioext_pin.sim.contact import Wall

__all__ = ["Reference", "ReferenceContext", "LissajousReference", "LineReference",
           "ForceReference", "ForceLaw", "REFERENCE_KINDS", "VELOCITY_OUTPUTS",
           "derivative_slots"]

#: The outputs a reference kind sets (world velocity components).
VELOCITY_OUTPUTS = ("vx", "vy", "vz")

#: kind name -> class, filled by :meth:`Reference.__init_subclass__`.
REFERENCE_KINDS: dict[str, type[Reference]] = {}


@dataclass(frozen=True)
class ReferenceContext:
    """The symbols and model numbers a reference kind may use (one controller build).

    Attributes
    ----------
    t : time (s). x : the controller's state (CoM chart, ``state_names`` layout).
    contact_force : measured force on the robot (world frame, N).
    states : the kind's own states (``n_states``).
    degrees : relative degrees of ``vx, vy, vz``.
    index : state name -> index in ``x``.
    mass : the model's mass (kg). tip : tool tip about the CoM (body frame, m) or None.
    wall : the contact wall or None.
    model_derivatives : (6,) the model's world acceleration and jerk at ``x`` (no contact).
    thrust_gain : the force task's thrust-integral gain (1/s).
    """

    t: ca.SX
    x: ca.SX
    contact_force: ca.SX
    states: ca.SX
    degrees: tuple[int, int, int]
    index: dict[str, int]
    mass: float
    tip: np.ndarray | None
    wall: Wall | None
    model_derivatives: ca.SX
    thrust_gain: float

    def block(self, *names: str) -> ca.SX:
        """The state components ``names`` as a column."""
        return ca.vertcat(*[self.x[self.index[n]] for n in names])


@dataclass(frozen=True)
class Reference:
    """Base of the reference kinds (module docstring). ``yaw``: desired yaw (rad)."""

    kind: ClassVar[str] = ""
    #: number of the kind's own states
    n_states: ClassVar[int] = 0
    #: whether the kind needs a ``[wall]``
    needs_wall: ClassVar[bool] = False
    #: the kind's keys that name files (relative to the scenario file's folder)
    PATH_KEYS: ClassVar[tuple[str, ...]] = ()

    yaw: float = 0.0

    def __init_subclass__(cls, **kwargs: object) -> None:
        super().__init_subclass__(**kwargs)
        if cls.kind:
            REFERENCE_KINDS[cls.kind] = cls

    def __post_init__(self) -> None:
        if not math.isfinite(self.yaw):
            raise ConfigError(f"reference.yaw must be finite, got {self.yaw!r}")

    @property
    def depends_on_time_only(self) -> bool:
        """True when the desired outputs are a function of time alone (linearizable loop)."""
        return self.n_states == 0 and not self.needs_wall

    def velocity_slots(self, ctx: ReferenceContext) -> tuple[list[list[ca.SX]], ca.SX]:
        """Desired slots ``[[v_i, v_i', ..., v_i^(r_i)] for vx, vy, vz]`` and the derivative of
        the kind's own states."""
        raise NotImplementedError

    def yaw_slots(self, t: ca.SX, order: int) -> list[ca.SX]:
        """Desired yaw and its derivatives ``psi_d^(0..order)`` (rad, rad/s^k): the constant
        ``yaw`` unless a kind says otherwise."""
        return [ca.SX(self.yaw)] + [ca.SX(0.0)] * order


def derivative_slots(expr: ca.SX, t: ca.SX, order: int) -> list[ca.SX]:
    """``[expr, d expr/dt, ..., d^order expr/dt^order]`` (CasADi AD in ``t``)."""
    out = [expr]
    for _ in range(order):
        out.append(ca.jacobian(out[-1], t))
    return out


@dataclass(frozen=True)
class LissajousReference(Reference):
    """``v_d = [-A w sin(w t), A w cos(2 w t), 0]`` (``amplitude`` A in m, ``frequency`` w in
    rad/s); the derivatives are exact (CasADi AD in ``t``)."""

    kind: ClassVar[str] = "lissajous"

    amplitude: float = 3.0
    frequency: float = 0.25

    def velocity_slots(self, ctx: ReferenceContext) -> tuple[list[list[ca.SX]], ca.SX]:
        a, w, t = self.amplitude, self.frequency, ctx.t
        vel = [-a * w * ca.sin(w * t), a * w * ca.cos(2 * w * t), 0 * t]
        return [derivative_slots(v, t, r) for v, r in zip(vel, ctx.degrees)], ca.SX(0, 1)


@dataclass(frozen=True)
class LineReference(Reference):
    """Constant ``v_d = velocity`` (m/s, world frame)."""

    kind: ClassVar[str] = "line"

    velocity: tuple[float, float, float] = (0.0, 3.0, 0.0)

    def velocity_slots(self, ctx: ReferenceContext) -> tuple[list[list[ca.SX]], ca.SX]:
        return ([[ca.SX(v)] + [ca.SX(0.0)] * r for v, r in zip(self.velocity, ctx.degrees)],
                ca.SX(0, 1))


@dataclass(frozen=True)
class ForceLaw:
    """The force law's constants (:class:`ForceReference`; a ``[force_task]`` table sets them
    too): ``force`` F_des (N), ``approach_speed`` v_max (m/s, > 0), ``approach_gain`` k_a (1/s,
    > 0), ``contact_speed`` v_touch (m/s, in [0, v_max)), ``force_gain`` k_i (1/s, > 0),
    ``ramp_factor`` (> 0), ``thrust_factor`` (in (0, 1): the loop ``s^3 + L2 s^2 + L1 s + L1
    k_T`` is Hurwitz), ``contact_damping`` D (N s/m, >= 0)."""

    #: the keys, and the table named in error messages
    LAW_KEYS: ClassVar[tuple[str, ...]] = ("force", "approach_speed", "approach_gain",
                                           "contact_speed", "force_gain", "ramp_factor",
                                           "thrust_factor", "contact_damping")
    TABLE: ClassVar[str] = "reference"

    force: float = 5.0
    approach_speed: float = 1.0
    approach_gain: float = 1.0
    contact_speed: float = 0.05
    force_gain: float = 1.0
    ramp_factor: float = 4.0
    thrust_factor: float = 0.25
    contact_damping: float = 20.0

    def check_law(self) -> None:
        """:class:`ConfigError` naming the first constant out of its range."""
        where = self.TABLE
        for key in self.LAW_KEYS:
            if not math.isfinite(getattr(self, key)):
                raise ConfigError(f"{where}.{key} must be finite, got {getattr(self, key)!r}")
        checks = (("approach_speed", self.approach_speed > 0.0, "> 0 m/s"),
                  ("approach_gain", self.approach_gain > 0.0, "> 0 1/s"),
                  ("contact_speed", 0.0 <= self.contact_speed < self.approach_speed,
                   f"in [0, approach_speed = {self.approach_speed:g}) m/s"),
                  ("force_gain", self.force_gain > 0.0, "> 0 1/s"),
                  ("ramp_factor", self.ramp_factor > 0.0, "> 0"),
                  ("thrust_factor", 0.0 < self.thrust_factor < 1.0,
                   "in (0, 1) (thrust-integral loop Hurwitz)"),
                  ("contact_damping", self.contact_damping >= 0.0, ">= 0 N s/m"))
        for key, ok, wanted in checks:
            if not ok:
                raise ConfigError(f"{where}.{key} must be {wanted}, got {getattr(self, key)!r}")

    def law_values(self) -> dict[str, float]:
        """The force law's constants by key."""
        return {key: getattr(self, key) for key in self.LAW_KEYS}


@dataclass(frozen=True)
class ForceReference(LineReference, ForceLaw):
    """The force task along the wall normal ``n`` (needs a ``[wall]``; the tangential components
    of ``velocity`` are kept). With ``d`` the tool tip's distance to the wall, ``F_n = -n . F_c``
    the measured normal force, ``m`` the model mass and ``c = [F_n > 0]`` the contact flag:

    - approach (c = 0): ``v_n = v_touch + (v_max - v_touch) tanh(k_a d / v_max)`` with its rate
      along the motion in the acceleration slot: cruise, decelerate at most ``k_a v_max``, touch
      at ``v_touch``;
    - contact (c = 1): the command ``F_cmd`` follows ``c F_des`` through a third-order filter
      (poles at ``-ramp_factor k_i``), ``a_d = (F_cmd + k_i zeta_F) / m + k_T zeta_T - D v_n / m``
      with ``zeta_F' = F_cmd - F_n`` and ``zeta_T' = (F_cmd + k_i zeta_F) / m - a_n`` (thrust
      integral, ``k_T = thrust_factor L2``), the damping ``D`` injected with its derivatives
      (jerk and snap slots from the measured acceleration ``a_n - F_n / m`` and the model jerk);
      the normal velocity slot is the measured one; a loop on outputs of degree 4 (the PX4
      composite) gets the command's third derivative over ``m`` as its order-4 slot (the
      damping's share of that order, the model's snap, is left out).

    States ``[zeta_F, F_cmd, F_cmd', F_cmd'', zeta_T]``; constants: :class:`ForceLaw`.
    """

    kind: ClassVar[str] = "force"
    n_states: ClassVar[int] = 5
    needs_wall: ClassVar[bool] = True

    def __post_init__(self) -> None:
        super().__post_init__()
        self.check_law()

    def velocity_slots(self, ctx: ReferenceContext) -> tuple[list[list[ca.SX]], ca.SX]:
        if ctx.wall is None:
            raise ConfigError("the force task needs a wall")
        if ctx.tip is None:
            raise ConfigError("the force task needs a platform with a tool tip")
        wall, tip, fc, mass = ctx.wall, ctx.tip, ctx.contact_force, ctx.mass
        n = ca.DM(wall.normal)
        R = rotation_rpy(ctx.block("phi", "theta", "psi"))
        position, velocity = ctx.block("px", "py", "pz"), ctx.block("vx", "vy", "vz")
        omega = ctx.block("wx", "wy", "wz")
        tip_world = position + ca.mtimes(R, ca.DM(tip))
        tip_velocity = velocity + ca.mtimes(R, ca.cross(omega, ca.DM(tip)))
        distance = ca.fmax(-wall.penetration(tip_world), 0.0)
        pushing = -ca.dot(n, fc)
        contact = ca.if_else(pushing > 0.0, 1.0, 0.0)
        free = 1.0 - contact
        v_max, v_touch = self.approach_speed, self.contact_speed
        profile = ca.tanh(self.approach_gain * distance / v_max)
        speed = v_touch + (v_max - v_touch) * profile
        speed_rate = (-self.approach_gain * (v_max - v_touch) / v_max * (1.0 - profile ** 2)
                      * ca.dot(n, tip_velocity))
        zeta_f, command, command_rate, command_acc, zeta_t = (ctx.states[i] for i in range(5))
        k_i = self.force_gain
        bw = self.ramp_factor * k_i
        command_jerk = (bw ** 3 * (contact * self.force - command)
                        - 3.0 * bw ** 2 * command_rate - 3.0 * bw * command_acc)
        push = (command + k_i * zeta_f) / mass
        d_m = self.contact_damping / mass
        normal_speed = ca.dot(n, velocity)
        derivs = ctx.model_derivatives
        model_acc, model_jerk = ca.dot(n, derivs[0:3]), ca.dot(n, derivs[3:6])
        true_acc = model_acc - pushing / mass
        v_ref = ca.DM(self.velocity)
        tangential = v_ref - ca.dot(n, v_ref) * n
        vel = tangential + (free * speed + contact * normal_speed) * n
        acc = (free * speed_rate + push + ctx.thrust_gain * zeta_t
               - contact * d_m * normal_speed) * n
        jerk = (command_rate / mass - contact * d_m * true_acc) * n
        snap = (command_acc / mass - contact * d_m * model_jerk) * n
        crackle = command_jerk / mass * n
        slots = [[vel[i], acc[i], jerk[i], snap[i], crackle[i]][:r + 1]
                 + [ca.SX(0.0)] * max(0, r - 4) for i, r in enumerate(ctx.degrees)]
        states_dot = ca.vertcat(contact * (command - pushing), command_rate, command_acc,
                                command_jerk, contact * (push - model_acc))
        return slots, states_dot

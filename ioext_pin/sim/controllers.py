"""The two closed loops the simulator compares, as one CasADi Function each.

Both are built from the NOMINAL Quad-IO problem (:func:`ioext_pin.platforms.quadrotor.load_problem`:
m = 2.25 kg, J = 0.0207 I, no tool, no contact model) and its certified internal controller
(a black box fed only through its reference slots, default gains from
:meth:`ioext_pin.engine.systems.InternalController.default`, never read by the outer loop):

- ``"quad"``, the commercial platform alone: the internal controller tracks the desired
  velocity and yaw directly, ``y1r^(i) = yd^(i)`` for ``i = 0..rho1`` (+ perturbations), and the
  auxiliary rotors are commanded to zero (``u2 = 0``). Integral action is not available (the
  certified controller cannot be changed). Recorded ``u = [yd^(rho1), 0, 0]``.
- ``"quad-io"``, the outer loop of Theorem 1: output derivatives from the nominal model,
  tracking law ``w`` (:func:`ioext_pin.engine.tracking.tracking_law_fn`, the scenario's ``[gains]``,
  default the paper's; optional integral action on all six outputs with the default integral
  gains of :meth:`ioext_pin.engine.tracking.TrackingGains.with_integral`), compensator
  ``u = Gamma^-1 (w - l)``, reference assignment
  ``refs = assignment(x, u1)`` (+ perturbations) into the internal controller, ``u2`` to the
  auxiliary actuators.

Force task (``reference.kind = "force"``, the same reference for both controllers; n the wall
normal, d the tool tip's distance to the wall, F_n = -n . F_c the measured normal force, m the
nominal mass, c = [F_n > 0] the contact flag):

- approach (c = 0): ``v_n = v_touch + (v_max - v_touch) tanh(k_a d / v_max)``
  (``contact_speed``, ``approach_speed``, ``approach_gain``) with its rate along the motion in the
  acceleration slot: cruise, decelerate at most ``k_a v_max``, touch at ``v_touch``;
- contact (c = 1): the normal channel regulates the pushing force through the model
  acceleration (``m a = F`` at rest on the wall). The command ``F_cmd`` follows ``c F_des`` through
  a third-order filter (poles at ``-ramp_factor k_i``, jerk continuous: the lightly damped contact
  mode of the tool, ~22 rad/s, is not kicked), ``a_d = (F_cmd + k_i zeta_F) / m + k_T zeta_T -
  D v_n / m`` with ``zeta_F' = F_cmd - F_n`` (``force_gain`` k_i: what the model does not know),
  ``zeta_T' = (F_cmd + k_i zeta_F) / m - a_n`` (thrust integral, ``k_T = thrust_factor L2``: rejects
  the torque noise's effect on the model acceleration) and the damping ``D`` injected with its
  derivatives (jerk and snap slots from the measured acceleration ``a_n - F_n / m`` and the model
  jerk). The normal velocity slot is the measured one (no velocity feedback along ``n`` in
  contact: through the thrust loop's lag it would anti-damp the contact mode). ``D`` is
  ``contact_damping`` (N s/m); every constant of the law is a ``[reference]`` key
  (:class:`ioext_pin.sim.scenario.Reference`), ``L2`` the last velocity gain of the run's
  ``[gains]`` (the force task's come from ``[force_task]``);
- Quad-IO only: the measured contact wrench is fed forward (:func:`contact_feedforward`: its
  moment about the CoM through the known tip offset, and its effect on the model jerk), which
  removes the destabilising "push on a stick" moment ``~0.5 F_n`` N m/rad of the 0.5 m tool.

Signature of :attr:`ControlLaw.function`::

    (x[18], t, zeta[n_integral], delta[15], contact_force[3])
        -> (v1[4], u2[2], u[6], y[6], yd[6], zeta_dot[n_integral])

``zeta`` holds the outer loop's integral states (one per output with integral action, Quad-IO
only) followed, for the force task, by its :data:`N_FORCE_STATES` states ``[zeta_F, F_cmd,
F_cmd', F_cmd'', zeta_T]`` (both controllers).
``delta`` perturbs every internal reference slot (output-major ``[vx^(0..3), vy^(0..3),
vz^(0..3), psi^(0..2)]``), ``contact_force`` is the measured force on the robot (world frame, N;
used by the force task only). :attr:`ControlLaw.decoupling` is the matrix the loop inverts,
``Gamma(x)`` (Quad-IO) or the internal ``A(x1)`` (Quad): the simulator calls the run singular
when its condition number exceeds a threshold.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from ioext_pin.errors import ConfigError
from ioext_pin.sim.contact import Wall
from ioext_pin.sim.scenario import Gains, Reference, Scenario
from ioext_pin.engine.tracking import TrackingGains, tracking_law_fn

__all__ = ["ControlLaw", "control_law", "reference_function", "nominal_problem",
           "contact_feedforward", "N_FORCE_STATES"]


@dataclass(frozen=True, eq=False)
class ControlLaw:
    """A closed-loop controller as one CasADi Function (signature in the module docstring).

    Attributes
    ----------
    kind : ``"quad"`` or ``"quad-io"``.
    function : the SX Function.
    n_integral : size of the outer loop's integral state ``zeta``.
    n_slots : number of internal reference slots (size of ``delta``).
    decoupling : ``x -> M`` the matrix the loop inverts (``Gamma`` or ``A``).
    info : JSON-ready description (gains, integral outputs) recorded with each run.
    """

    kind: str
    function: ca.Function
    n_integral: int
    n_slots: int
    decoupling: ca.Function
    info: dict[str, Any] = field(default_factory=dict)


def nominal_gravity() -> float:
    """g (m/s^2) of the controllers' nominal platform."""
    from ioext_pin.platforms.model import load_platform

    return float(load_platform().gravity)


@lru_cache(maxsize=1)
def nominal_problem() -> Any:
    """The controllers' model: the bundled nominal Quad-IO problem (built once per process)."""
    from ioext_pin.platforms.quadrotor import load_problem

    return load_problem()


def _derivative_slots(expr: ca.SX, t: ca.SX, order: int) -> list[ca.SX]:
    out = [expr]
    for _ in range(order):
        out.append(ca.jacobian(out[-1], t))
    return out


N_FORCE_STATES = 5


def _force_task_slots(reference: Reference, wall: Wall, tip: np.ndarray, x: ca.SX, fc: ca.SX,
                      zeta: ca.SX, relative_degree: tuple[int, ...], mass: float,
                      model_derivatives: ca.SX,
                      thrust_gain: float) -> tuple[list[list[ca.SX]], ca.SX]:
    """Desired slots of ``vx, vy, vz`` and the force-law state derivative (module docstring).

    ``model_derivatives`` (6,) is the nominal model's acceleration and jerk (world, no contact).
    """
    from ioext_pin.platforms.rigid_body import rotation_rpy

    n = ca.DM(wall.normal)
    R = rotation_rpy(x[6:9])
    tip_world = x[0:3] + ca.mtimes(R, ca.DM(tip))
    tip_velocity = x[3:6] + ca.mtimes(R, ca.cross(x[9:12], ca.DM(tip)))
    distance = ca.fmax(-wall.penetration(tip_world), 0.0)
    pushing = -ca.dot(n, fc)
    contact = ca.if_else(pushing > 0.0, 1.0, 0.0)
    free = 1.0 - contact
    # approach: v = v_touch + (v_max - v_touch) tanh(k_a d / v_max), its rate along the motion
    v_max, v_touch = reference.approach_speed, reference.contact_speed
    profile = ca.tanh(reference.approach_gain * distance / v_max)
    speed = v_touch + (v_max - v_touch) * profile
    speed_rate = (-reference.approach_gain * (v_max - v_touch) / v_max * (1.0 - profile ** 2)
                  * ca.dot(n, tip_velocity))
    # contact: third-order command filter, force integral, thrust integral, damping
    zeta_f, command, command_rate, command_acc, zeta_t = (zeta[i] for i in range(5))
    k_i = reference.force_gain
    bw = reference.ramp_factor * k_i
    command_jerk = (bw ** 3 * (contact * reference.force - command)
                    - 3.0 * bw ** 2 * command_rate - 3.0 * bw * command_acc)
    push = (command + k_i * zeta_f) / mass
    d_m = reference.contact_damping / mass
    normal_speed = ca.dot(n, x[3:6])
    model_acc, model_jerk = ca.dot(n, model_derivatives[0:3]), ca.dot(n, model_derivatives[3:6])
    true_acc = model_acc - pushing / mass
    v_ref = ca.DM(reference.velocity)
    tangential = v_ref - ca.dot(n, v_ref) * n
    vel = tangential + (free * speed + contact * normal_speed) * n
    acc = (free * speed_rate + push + thrust_gain * zeta_t - contact * d_m * normal_speed) * n
    jerk = (command_rate / mass - contact * d_m * true_acc) * n
    snap = (command_acc / mass - contact * d_m * model_jerk) * n
    slots = [[vel[i], acc[i], jerk[i], snap[i]][:r + 1] + [ca.SX(0.0)] * max(0, r - 3)
             for i, r in enumerate(relative_degree[:3])]
    zeta_dot = ca.vertcat(contact * (command - pushing), command_rate, command_acc, command_jerk,
                          contact * (push - model_acc))
    return slots, zeta_dot


def reference_function(reference: Reference, wall: Wall | None, tip: np.ndarray,
                       relative_degree: tuple[int, ...], mass: float,
                       model_derivatives: ca.Function | None = None,
                       thrust_gain: float = 0.0) -> ca.Function:
    """Desired output slots ``(t, x, contact_force, zeta_ref) -> (yd, zeta_ref_dot)``.

    ``yd`` is output-major with orders ``0..r_i``. ``"lissajous"`` and ``"line"`` depend on ``t``
    only (derivatives exact, by CasADi AD; ``zeta_ref`` is empty). ``"force"`` is the force task
    of the module docstring with its :data:`N_FORCE_STATES` states; it needs
    ``model_derivatives`` (``x -> [a, j]``, the nominal model's acceleration and jerk, world) and
    the thrust-integral gain ``thrust_gain`` (1/s). ``tip`` (body frame, m) locates the tool tip,
    ``mass`` (kg) is the controller's nominal mass. Roll and pitch set-points are zero.
    """
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 18)
    fc = ca.SX.sym("contact_force", 3)
    n_ref = N_FORCE_STATES if reference.kind == "force" else 0
    zeta = ca.SX.sym("zeta_ref", n_ref)
    zeta_dot = ca.SX(0, 1)
    if reference.kind == "lissajous":
        a, w = reference.amplitude, reference.frequency
        vel = [-a * w * ca.sin(w * t), a * w * ca.cos(2 * w * t), 0 * t]
        setpoints = [_derivative_slots(v, t, r) for v, r in zip(vel, relative_degree)]
    elif reference.kind == "line":
        setpoints = [[ca.SX(v)] + [ca.SX(0.0)] * r
                     for v, r in zip(reference.velocity, relative_degree)]
    else:
        if wall is None:
            raise ConfigError("the force task needs a wall")
        setpoints, zeta_dot = _force_task_slots(reference, wall, tip, x, fc, zeta,
                                                relative_degree, mass, model_derivatives(x),
                                                thrust_gain)
    setpoints = setpoints[:3] + [[ca.SX(s)] + [ca.SX(0.0)] * r for s, r in
                                 zip((reference.yaw, 0.0, 0.0), relative_degree[3:])]
    slots = ca.vertcat(*[e for row in setpoints for e in row])
    return ca.Function("reference", [t, x, fc, zeta], [slots, zeta_dot],
                       ["t", "x", "contact_force", "zeta_ref"], ["yd", "zeta_ref_dot"])


def _model_derivatives(problem: Any) -> ca.Function:
    """``x -> [a (3), j (3)]``: the nominal model's acceleration and jerk (world frame)."""
    x = ca.SX.sym("x", problem.n)
    slots = problem.output_derivatives_fn(x)
    offsets = np.concatenate([[0], np.cumsum(problem.relative_degree)]).astype(int)
    acc = [slots[int(offsets[i]) + 1] for i in range(3)]
    jerk = [slots[int(offsets[i]) + 2] for i in range(3)]
    return ca.Function("model_derivatives", [x], [ca.vertcat(*acc, *jerk)])


def contact_feedforward(problem: Any, x: ca.SX, contact_force: ca.SX,
                        tip: np.ndarray) -> ca.SX:
    """Contribution of the measured contact wrench to ``y^(rho)`` under the nominal model.

    The contact force ``F`` (world frame, N, on the robot at the body-frame point ``tip``) adds
    the state derivative ``dx_c`` (accelerations of the nominal rigid body under the wrench
    ``(R^T F, tip x R^T F)``, no gravity); the top measured output derivatives ``Y_{r-1}(x)``
    change at the rate ``dY_{r-1}/dx . dx_c``, which is returned (6,) in output order. Subtracting
    it from ``w`` makes the outer loop's ``y^(rho) = w`` exact again in contact (up to the
    mismatch of the true plant).
    """
    from ioext_pin.platforms.model import load_platform
    from ioext_pin.platforms.rigid_body import newton_euler, rotation_rpy

    nominal = load_platform()
    R = rotation_rpy(x[6:9])
    force_body = ca.mtimes(R.T, contact_force)
    acc, alpha = newton_euler(nominal.mass, ca.DM(nominal.com), ca.DM(nominal.inertia), 0.0, R,
                              ca.SX.zeros(3), force_body, ca.cross(ca.DM(tip), force_body))
    dx = ca.vertcat(ca.SX.zeros(3), acc, ca.SX.zeros(3), alpha, ca.SX.zeros(problem.n - 12))
    slots = problem.output_derivatives_fn(x)
    top = np.cumsum(problem.relative_degree) - 1
    return ca.vertcat(*[ca.dot(ca.gradient(slots[int(i)], x), dx) for i in top])


def control_law(kind: str, scenario: Scenario) -> ControlLaw:
    """The controller ``kind`` (``"quad"`` or ``"quad-io"``) for ``scenario`` (cached per process
    on what it depends on: reference, integral action, wall and tool geometry)."""
    tip = None
    if scenario.reference.kind == "force":
        from ioext_pin.platforms.model import load_platform

        platform = load_platform(scenario.platform_path)
        if platform.tip is None:
            raise ConfigError(f"{platform.name}: the force task needs a platform with a tool tip")
        tip = tuple(float(v) for v in platform.tip)
    return _control_law(kind, scenario.reference, scenario.integral and kind == "quad-io",
                        scenario.wall, tip, scenario.gains)


@lru_cache(maxsize=16)
def _control_law(kind: str, reference: Reference, integral: bool, wall: Wall | None,
                 tip: tuple[float, float, float] | None, settings: Gains) -> ControlLaw:
    if kind not in ("quad", "quad-io"):
        raise ConfigError(f"controller must be quad or quad-io, got {kind!r}")
    problem = nominal_problem()
    rho = problem.relative_degree
    rho1 = problem.rho1
    n1 = problem.system.n1
    internal = problem.internal_controller.function()
    mass = problem.weight / nominal_gravity()
    yd_fn = reference_function(reference, wall, np.zeros(3) if tip is None else np.array(tip),
                               rho, mass, _model_derivatives(problem),
                               reference.thrust_factor * settings.velocity[-1])
    n_slots = sum(rho1) + len(rho1)
    rows = [settings.velocity if r == 3 else settings.attitude for r in rho]
    gains = TrackingGains(problem.output_names, tuple(rows)).with_integral(
        problem.output_names if integral else ())
    n_track = len(gains.integral_indices)
    n_force = N_FORCE_STATES if reference.kind == "force" else 0
    nz = n_track + n_force

    x = ca.SX.sym("x", problem.n)
    t = ca.SX.sym("t")
    zeta = ca.SX.sym("zeta", nz)
    delta = ca.SX.sym("delta", n_slots)
    fc = ca.SX.sym("contact_force", 3)
    yd_slots, zf_dot = yd_fn(t, x, fc, zeta[n_track:])
    offsets = np.concatenate([[0], np.cumsum([r + 1 for r in rho])]).astype(int)
    yd = ca.vertcat(*[yd_slots[int(o)] for o in offsets[:-1]])
    y = problem.h_fn(x)
    if kind == "quad":
        refs = yd_slots[:n_slots]
        top = [yd_slots[int(offsets[j] + rho[j])] for j in range(len(rho1))]
        u = ca.vertcat(*top, ca.SX.zeros(problem.p - len(rho1)))
        u2 = ca.SX.zeros(problem.p - len(rho1))
        zdot = ca.SX(0, 1)
        decoupling = problem.internal_A_fn
        info = {"kind": kind, "internal_gains": [list(g) for g in
                                                 problem.internal_controller.gains]}
    else:
        w, zdot = tracking_law_fn(gains)(yd_slots, problem.output_derivatives_fn(x),
                                         zeta[:n_track])
        if reference.kind == "force":
            w = w - contact_feedforward(problem, x, fc, np.array(tip))
        u = problem.compensator_fn(x, w)
        refs = problem.reference_assignment_fn(x, u[:len(rho1)])
        u2 = u[len(rho1):]
        decoupling = problem.Gamma_fn
        info = {"kind": kind, "tracking_gains": [list(g) for g in gains.gains],
                "integral_gains": list(gains.integral),
                "integral_outputs": [problem.output_names[i] for i in gains.integral_indices]}
    if n_force:
        zdot = ca.vertcat(zdot, zf_dot)
    v1 = internal(x[:n1], refs + delta)
    fn = ca.Function(f"control_{kind.replace('-', '_')}", [x, t, zeta, delta, fc],
                     ca.cse([ca.densify(e) for e in (v1, u2, u, y, yd, zdot)]),
                     ["x", "t", "zeta", "delta", "contact_force"],
                     ["v1", "u2", "u", "y", "yd", "zeta_dot"])
    return ControlLaw(kind=kind, function=fn, n_integral=nz, n_slots=n_slots,
                      decoupling=decoupling, info=info)

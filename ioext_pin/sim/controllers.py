"""The two closed loops the simulator compares, as one CasADi Function each.

Both are built from the NOMINAL Quad-IO problem (:func:`ioext_pin.quadrotor.load_problem`:
m = 2.25 kg, J = 0.0207 I, no tool, no contact model) and its certified internal controller
(a black box fed only through its reference slots, default gains from
:meth:`ioext_pin.systems.InternalController.default`, never read by the outer loop):

- ``"quad"``, the commercial platform alone: the internal controller tracks the desired
  velocity and yaw directly, ``y1r^(i) = yd^(i)`` for ``i = 0..rho1`` (+ perturbations), and the
  auxiliary rotors are commanded to zero (``u2 = 0``). Integral action is not available (the
  certified controller cannot be changed). Recorded ``u = [yd^(rho1), 0, 0]``.
- ``"quad-io"``, the outer loop of Theorem 1: output derivatives from the nominal model,
  tracking law ``w`` (:func:`ioext_pin.tracking.tracking_law_fn`, the scenario's ``[gains]``,
  default the paper's; optional integral action on all six outputs with the default integral
  gains of :meth:`ioext_pin.tracking.TrackingGains.with_integral`), compensator
  ``u = Gamma^-1 (w - l)``, reference assignment
  ``refs = assignment(x, u1)`` (+ perturbations) into the internal controller, ``u2`` to the
  auxiliary actuators.

Signature of :attr:`ControlLaw.function`::

    (x[18], t, zeta[n_integral], delta[15], contact_force[3])
        -> (v1[4], u2[2], u[6], y[6], yd[6], zeta_dot[n_integral])

``zeta`` holds the outer loop's integral states (one per output with integral action, Quad-IO
only) followed, for the force task, by the force integral ``zeta_F`` (both controllers).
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
from ioext_pin.tracking import TrackingGains, tracking_law_fn

__all__ = ["ControlLaw", "control_law", "reference_function", "nominal_problem"]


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
    from ioext_pin.model import load_platform

    return float(load_platform().gravity)


@lru_cache(maxsize=1)
def nominal_problem() -> Any:
    """The controllers' model: the bundled nominal Quad-IO problem (built once per process)."""
    from ioext_pin.quadrotor import load_problem

    return load_problem()


def _derivative_slots(expr: ca.SX, t: ca.SX, order: int) -> list[ca.SX]:
    out = [expr]
    for _ in range(order):
        out.append(ca.jacobian(out[-1], t))
    return out


def reference_function(reference: Reference, wall: Wall | None, tip: np.ndarray,
                       relative_degree: tuple[int, ...], mass: float) -> ca.Function:
    """Desired output slots ``(t, x, contact_force, zeta_F) -> (yd, zeta_F_dot)``.

    ``yd`` is output-major with orders ``0..r_i``. ``"lissajous"`` and ``"line"`` depend on ``t``
    only (derivatives exact, by CasADi AD). ``"force"`` is the force task of
    :class:`~ioext_pin.sim.scenario.Reference`: a state-dependent velocity set-point in free
    flight, an acceleration (force) command in contact, with the force integral ``zeta_F``
    (``zeta_F_dot`` is 0 for the other kinds). ``tip`` (body frame, m) locates the tool tip,
    ``mass`` (kg) is the controller's nominal mass. Roll and pitch set-points are zero.
    """
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 18)
    fc = ca.SX.sym("contact_force", 3)
    zeta_f = ca.SX.sym("zeta_F")
    zeta_dot = ca.SX(0.0)
    setpoints = []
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
        from ioext_pin.rigid_body import rotation_rpy

        n = ca.DM(wall.normal)
        tip_world = x[0:3] + ca.mtimes(rotation_rpy(x[6:9]), ca.DM(tip))
        distance = -wall.penetration(tip_world)
        pushing = -ca.dot(n, fc)
        contact = ca.if_else(pushing > 0.0, 1.0, 0.0)
        engage = ca.fmin(ca.fmax(1.0 - distance / reference.engage_distance, 0.0), 1.0)
        v_free = ca.fmin(reference.approach_speed,
                         reference.approach_gain * ca.fmax(distance, 0.0) + reference.contact_speed)
        v_ref = ca.DM(reference.velocity)
        v = v_ref - ca.dot(n, v_ref) * n + (1.0 - engage) * v_free * n
        acc = engage * (reference.force + reference.force_gain * zeta_f) / mass * n
        zeta_dot = contact * (reference.force - pushing)
        setpoints = [[v[i], acc[i]] + [ca.SX(0.0)] * (r - 1)
                     for i, r in enumerate(relative_degree[:3])]
    setpoints = setpoints[:3] + [[ca.SX(s)] + [ca.SX(0.0)] * r for s, r in
                                 zip((reference.yaw, 0.0, 0.0), relative_degree[3:])]
    slots = ca.vertcat(*[e for row in setpoints for e in row])
    return ca.Function("reference", [t, x, fc, zeta_f], [slots, zeta_dot],
                       ["t", "x", "contact_force", "zeta_F"], ["yd", "zeta_F_dot"])


def control_law(kind: str, scenario: Scenario) -> ControlLaw:
    """The controller ``kind`` (``"quad"`` or ``"quad-io"``) for ``scenario`` (cached per process
    on what it depends on: reference, integral action, wall and tool geometry)."""
    tip = None
    if scenario.reference.kind == "force":
        from ioext_pin.model import load_platform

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
                               rho, mass)
    n_slots = sum(rho1) + len(rho1)
    rows = [settings.velocity if r == 3 else settings.attitude for r in rho]
    gains = TrackingGains(problem.output_names, tuple(rows)).with_integral(
        problem.output_names if integral else ())
    n_track = len(gains.integral_indices)
    n_force = 1 if reference.kind == "force" else 0
    nz = n_track + n_force

    x = ca.SX.sym("x", problem.n)
    t = ca.SX.sym("t")
    zeta = ca.SX.sym("zeta", nz)
    delta = ca.SX.sym("delta", n_slots)
    fc = ca.SX.sym("contact_force", 3)
    zeta_f = zeta[n_track] if n_force else ca.SX(0.0)
    yd_slots, zf_dot = yd_fn(t, x, fc, zeta_f)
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

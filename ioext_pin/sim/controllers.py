"""The two closed loops the simulator compares, as value objects that build one CasADi Function.

Both are built from the scenario's nominal :class:`~ioext_pin.sim.model.Model` (the platform the
user names) and its certified internal controller (a black box fed only through its reference
slots, default gains from :meth:`ioext_pin.engine.systems.InternalController.default`, never read
by the outer loop):

- :class:`QuadController`, the commercial platform alone: the internal controller tracks the
  desired velocity and yaw directly, ``y1r^(i) = yd^(i)`` for ``i = 0..rho1`` (+ perturbations),
  and the auxiliary rotors are commanded to zero (``u2 = 0``). Integral action is not available
  (the certified controller cannot be changed). Recorded ``u = [yd^(rho1), 0]``.
- :class:`QuadIOController`, the outer loop of Theorem 1: output derivatives from the model,
  tracking law ``w`` (:func:`ioext_pin.engine.tracking.tracking_law_fn` with the scenario's gains
  matched to the outputs by name, :meth:`ioext_pin.sim.scenario.Gains.tracking`; optional
  integral action on every output with the default integral gains), compensator
  ``u = Gamma^-1 (w - l)``, reference assignment ``refs = assignment(x, u1)`` (+ perturbations)
  into the internal controller, ``u2`` to the auxiliary actuators. For the force task the
  measured contact wrench is fed forward (:func:`contact_feedforward`).

The desired outputs come from the scenario's reference kind (:mod:`ioext_pin.sim.reference`).
A controller is a frozen dataclass, equal by value (model, reference, gains, wall, tool tip):
:meth:`Controller.law` builds its :class:`ControlLaw` once per distinct value. The exported C
library runs as :class:`ExportedQuadIOController` (:mod:`ioext_pin.export.sim_controller`,
step by step).

Signature of :attr:`ControlLaw.function` (``n`` states, ``p`` outputs, ``k`` auxiliary inputs)::

    (x[n], t, zeta[n_integral], delta[n_slots], contact_force[3])
        -> (v1[n_v1], u2[k], u[p], y[p], yd[p], zeta_dot[n_integral], refs[n_slots])

``v1`` is the internal controller's output (``[d2f3, tau]`` for the quadrotor: thrust
acceleration N/s^2, body torque N m), ``refs`` the reference slots it received (after the
assignment and the perturbation ``delta``). The internal controller is the model's unless the
controller's ``internal`` (:class:`~ioext_pin.sim.internal.InternalSpec`) says otherwise: the
flying certified controller, unknown to the outer loop (which keeps the model's assignment).

``x`` is the plant's state (body origin; the controller converts it to the CoM chart,
:meth:`~ioext_pin.sim.model.Model.sensed_state`). ``zeta`` holds the outer loop's integral
states (one per output with integral action, Quad-IO only) followed by the reference kind's
states. ``delta`` perturbs every internal reference slot (output-major ``y1^(0..rho1)``),
``contact_force`` is the measured force on the robot (world frame, N).
:attr:`ControlLaw.decoupling` is the matrix the loop inverts, ``Gamma(x)`` (Quad-IO) or the
internal ``A(x1)`` (Quad): the simulator calls the run singular when its condition number
exceeds a threshold.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING, Any, ClassVar

import casadi as ca
import numpy as np

from ioext_pin.engine.theorem import IOExtProblem
from ioext_pin.engine.tracking import TrackingGains, tracking_law_fn
from ioext_pin.errors import ConfigError
from ioext_pin.platforms.rigid_body import contact_accelerations, rotation_rpy
from ioext_pin.sim.contact import Wall
from ioext_pin.sim.internal import InternalSpec, assignment_for, internal_controller_function
from ioext_pin.sim.model import Model
from ioext_pin.sim.reference import VELOCITY_OUTPUTS, Reference, ReferenceContext

if TYPE_CHECKING:
    from ioext_pin.sim.stepping import ControlStep

__all__ = ["ControlLaw", "Controller", "QuadController", "QuadIOController", "CONTROLLERS",
           "LIBRARY_CONTROLLERS",
           "contact_feedforward", "model_derivatives"]


@dataclass(frozen=True, eq=False)
class ControlLaw:
    """A built controller: one CasADi Function (signature in the module docstring).

    Attributes
    ----------
    function : the SX Function.
    n_integral : size of ``zeta``.
    n_slots : number of internal reference slots (size of ``delta``).
    decoupling : ``x -> M`` the matrix the loop inverts (``Gamma`` or ``A``), plant state in.
    decoupling_name : ``"Gamma"`` or ``"internal A"``.
    info : JSON-ready description (gains, integral outputs, model) recorded with each run.
    """

    function: ca.Function
    n_integral: int
    n_slots: int
    decoupling: ca.Function
    decoupling_name: str
    info: dict[str, Any] = field(default_factory=dict)


def model_derivatives(problem: IOExtProblem) -> ca.Function:
    """``x -> [a (3), j (3)]``: the model's world acceleration and jerk (orders 1 and 2 of the
    velocity outputs)."""
    x = ca.SX.sym("x", problem.n)
    slots = problem.output_derivatives_fn(x)
    offsets = np.concatenate([[0], np.cumsum(problem.defined_relative_degree())]).astype(int)
    rows = [problem.output_names.index(n) for n in VELOCITY_OUTPUTS]
    acc = [slots[int(offsets[i]) + 1] for i in rows]
    jerk = [slots[int(offsets[i]) + 2] for i in rows]
    return ca.Function("model_derivatives", [x], [ca.vertcat(*acc, *jerk)])


def contact_feedforward(model: Model, x: ca.SX, contact_force: ca.SX, tip: np.ndarray) -> ca.SX:
    """Contribution of the measured contact wrench to ``y^(rho)`` under the nominal model.

    The contact force ``F`` (world frame, N, on the robot at the body-frame point ``tip`` about
    the CoM) adds the state derivative ``dx_c`` (accelerations of the model's rigid body under
    the wrench ``(R^T F, tip x R^T F)``, no gravity); the top measured output derivatives
    ``Y_{r-1}(x)`` change at the rate ``dY_{r-1}/dx . dx_c``, returned (p,) in output order.
    Subtracting it from ``w`` makes ``y^(rho) = w`` exact again in contact (up to the mismatch
    of the true plant). ``x`` is the controller's (CoM) state.
    """
    problem = model.problem
    names = problem.state_names
    i_rpy, i_v, i_w = names.index("phi"), names.index("vx"), names.index("wx")
    platform = model.platform
    acc, alpha = contact_accelerations(platform.mass, ca.DM(platform.inertia),
                                       rotation_rpy(x[i_rpy:i_rpy + 3]), contact_force, tip)
    entries = [ca.SX(0.0)] * problem.n
    for k in range(3):
        entries[i_v + k], entries[i_w + k] = acc[k], alpha[k]
    dx = ca.vertcat(*entries)
    slots = problem.output_derivatives_fn(x)
    top = np.cumsum(problem.defined_relative_degree()) - 1
    return ca.vertcat(*[ca.dot(ca.gradient(slots[int(i)], x), dx) for i in top])


@dataclass(frozen=True)
class _Outer:
    """What a controller kind adds to the shared parts of a law (see :meth:`Controller._outer`)."""

    refs: ca.SX
    u: ca.SX
    u2: ca.SX
    zeta_dot: ca.SX
    decoupling: ca.Function
    decoupling_name: str
    info: dict[str, Any]


@dataclass(frozen=True)
class Controller:
    """A closed-loop controller (module docstring), equal by value.

    Attributes
    ----------
    model : the nominal model the controller is built from.
    reference : the desired outputs.
    wall : the wall the reference may need (force task), else None.
    tip : tool tip about the model's CoM (body frame, m), or None.
    internal : the flying internal controller's numbers when they are not the model's
        (:class:`~ioext_pin.sim.internal.InternalSpec`; its gains may be the outer loop's).
    force_sensor : False: the controller measures no contact force (its ``contact_force``
        input is ignored: no wrench feedforward, the force law sees ``F_n = 0``).
    """

    name: ClassVar[str] = ""

    model: Model
    reference: Reference
    wall: Wall | None = None
    tip: tuple[float, float, float] | None = None
    internal: InternalSpec | None = None
    force_sensor: bool = True

    @property
    def n_own_states(self) -> int:
        """Integral states of the controller itself (before the reference's)."""
        return 0

    def thrust_gain(self) -> float:
        """Gain of the force task's thrust integral (1/s); 0 without one."""
        return 0.0

    def law(self) -> ControlLaw:
        """The built law (once per distinct controller value)."""
        return _law(self)

    @property
    def px4_inside(self) -> bool:
        """PX4's controller flies as the internal controller (``[internal] kind = "px4"``)."""
        return self.internal is not None and self.internal.px4 is not None

    @property
    def step_by_step(self) -> bool:
        """The controller runs outside the compiled fold (its own stepper, or PX4 inside)."""
        return type(self).stepper is not Controller.stepper or self.px4_inside

    def undefined_reason(self) -> str | None:
        """Why a completed run of this controller is not a valid flight of its law, or None."""
        return None

    def stepper(self, dt: float) -> ControlStep:
        """One control step at a time for the step-by-step back-end (the compiled law; with
        PX4 inside, the law's reference slots into :class:`~ioext_pin.sim.px4_step.Px4Step`)."""
        from ioext_pin.sim.stepping import LawStep

        if self.px4_inside:
            from ioext_pin.sim.px4_step import Px4Step

            return Px4Step(self, LawStep(self, dt))
        return LawStep(self, dt)

    def _outer(self, x: ca.SX, yd_slots: ca.SX, zeta: ca.SX, fc: ca.SX) -> _Outer:
        raise NotImplementedError

    def slot_degrees(self) -> tuple[int, ...]:
        """The highest order of each output's desired slots (the model's relative degrees;
        a loop on another system's outputs, e.g. the PX4 composite, may need more)."""
        return tuple(self.model.problem.defined_relative_degree())

    def _desired_slots(self, t: ca.SX, x: ca.SX, fc: ca.SX,
                       states: ca.SX) -> tuple[ca.SX, ca.SX]:
        """Desired slots ``yd_i^(0..r_i)`` (output-major) and the reference states' derivative
        at the sensed state ``x``."""
        problem = self.model.problem
        rho = self.slot_degrees()
        names = problem.output_names
        vx, vy, vz = (rho[names.index(n)] for n in VELOCITY_OUTPUTS)
        degrees = (vx, vy, vz)
        ctx = ReferenceContext(
            t=t, x=x, contact_force=fc, states=states, degrees=degrees,
            index={n: i for i, n in enumerate(problem.state_names)}, mass=self.model.mass,
            tip=None if self.tip is None else np.array(self.tip), wall=self.wall,
            model_derivatives=(model_derivatives(problem)(x) if self.reference.needs_wall
                               else ca.SX.zeros(6)),
            thrust_gain=self.thrust_gain())
        velocity, ref_dot = self.reference.velocity_slots(ctx)
        rows = {n: row for n, row in zip(VELOCITY_OUTPUTS, velocity)}
        rows["psi"] = self.reference.yaw_slots(t, rho[names.index("psi")])
        setpoints = [rows.get(n, [ca.SX(0.0)] + [ca.SX(0.0)] * r) for n, r in zip(names, rho)]
        return ca.vertcat(*[e for row in setpoints for e in row]), ref_dot

    def desired_slots_function(self) -> ca.Function:
        """``(t, x, contact_force, zeta_ref) -> (yd, zeta_ref_dot)``: the desired slots
        ``yd_i^(0..r_i)`` (output-major, ``problem.output_names``) the controller tracks, at the
        plant state ``x`` (s, ``state_names`` layout, world-frame contact force in N)."""
        problem = self.model.problem
        t, fc = ca.SX.sym("t"), ca.SX.sym("contact_force", 3)
        x_plant = ca.SX.sym("x", problem.n)
        states = ca.SX.sym("zeta_ref", self.reference.n_states)
        sensed = fc if self.force_sensor else ca.SX.zeros(3)
        yd, ref_dot = self._desired_slots(t, self.model.sensed_state(x_plant), sensed, states)
        return ca.Function("reference", [t, x_plant, fc, states], [yd, ref_dot],
                           ["t", "x", "contact_force", "zeta_ref"], ["yd", "zeta_ref_dot"])

    def internal_gain_rows(self) -> tuple[tuple[float, ...], ...]:
        """The flying internal controller's gains ``K_0..K_{r_j-1}`` per primary output (the
        model's default where :attr:`internal` sets none)."""
        default = self.model.problem.internal_controller.gains
        own = self.internal.gains if self.internal is not None and self.internal.gains else None
        return tuple(tuple(own[i]) if own and own[i] else tuple(default[i])
                     for i in range(len(default)))

    def internal_function(self) -> ca.Function:
        """``(x1, refs) -> v1``: the internal controller that flies (the model's, or the one
        :attr:`internal` describes)."""
        return internal_controller_function(self.model, self.internal)

    def _build(self) -> ControlLaw:
        problem = self.model.problem
        rho = self.slot_degrees()
        n_own, n_ref = self.n_own_states, self.reference.n_states
        nz = n_own + n_ref
        x_plant = ca.SX.sym("x", problem.n)
        t = ca.SX.sym("t")
        zeta = ca.SX.sym("zeta", nz)
        n_slots = sum(problem.rho1) + len(problem.rho1)
        delta = ca.SX.sym("delta", n_slots)
        fc_in = ca.SX.sym("contact_force", 3)
        fc = fc_in if self.force_sensor else ca.SX.zeros(3)
        x = self.model.sensed_state(x_plant)
        yd_slots, ref_dot = self._desired_slots(t, x, fc, zeta[n_own:])
        offsets = np.concatenate([[0], np.cumsum([r + 1 for r in rho])]).astype(int)
        yd = ca.vertcat(*[yd_slots[int(o)] for o in offsets[:-1]])
        y = problem.h_fn(x)
        outer = self._outer(x, yd_slots, zeta[:n_own], fc)
        zdot = ca.vertcat(outer.zeta_dot, ref_dot) if n_ref else outer.zeta_dot
        internal = self.internal_function()
        refs = outer.refs + delta
        v1 = internal(x[:problem.system.n1], refs)
        fn = ca.Function(f"control_{self.name.replace('-', '_')}", [x_plant, t, zeta, delta, fc_in],
                         ca.cse([ca.densify(e) for e in (v1, outer.u2, outer.u, y, yd, zdot,
                                                         refs)]),
                         ["x", "t", "zeta", "delta", "contact_force"],
                         ["v1", "u2", "u", "y", "yd", "zeta_dot", "refs"])
        decoupling = outer.decoupling
        if self.model.com_offset:
            decoupling = ca.Function(decoupling.name(), [x_plant],
                                     [decoupling(self.model.sensed_state(x_plant))], ["x"],
                                     [decoupling.name_out(0)])
        info = dict(outer.info, kind=self.name, model=str(self.model.platform.platform_file),
                    reference=self.reference.kind, force_sensor=self.force_sensor,
                    internal=None if self.internal is None else self.internal.to_dict(),
                    internal_gains=None if self.px4_inside
                    else [list(r) for r in self.internal_gain_rows()])
        return ControlLaw(function=fn, n_integral=nz, n_slots=n_slots, decoupling=decoupling,
                          decoupling_name=outer.decoupling_name, info=info)


@lru_cache(maxsize=16)
def _law(controller: Controller) -> ControlLaw:
    return controller._build()


@dataclass(frozen=True)
class QuadController(Controller):
    """The commercial platform alone (module docstring)."""

    name: ClassVar[str] = "quad"

    #: the velocity gain ``L2`` the force task's thrust integral scales (``thrust_factor L2``)
    thrust_reference_gain: float = 0.0

    def thrust_gain(self) -> float:
        return float(getattr(self.reference, "thrust_factor", 0.0)) * self.thrust_reference_gain

    def _outer(self, x: ca.SX, yd_slots: ca.SX, zeta: ca.SX, fc: ca.SX) -> _Outer:
        problem = self.model.problem
        rho, rho1 = problem.defined_relative_degree(), problem.rho1
        offsets = np.concatenate([[0], np.cumsum([r + 1 for r in rho])]).astype(int)
        n_slots = sum(rho1) + len(rho1)
        top = [yd_slots[int(offsets[j] + rho[j])] for j in range(len(rho1))]
        k = problem.p - len(rho1)
        return _Outer(refs=yd_slots[:n_slots], u=ca.vertcat(*top, ca.SX.zeros(k)),
                      u2=ca.SX.zeros(k), zeta_dot=ca.SX(0, 1), decoupling=problem.internal_A_fn,
                      decoupling_name="internal A", info={})


@dataclass(frozen=True)
class QuadIOController(Controller):
    """The Theorem 1 outer loop (module docstring); ``gains`` per output, by name."""

    name: ClassVar[str] = "quad-io"

    gains: TrackingGains = field(kw_only=True)
    #: the internal controller the outer loop is built for (None: the model's own)
    internal_model: InternalSpec | None = None

    def __post_init__(self) -> None:
        if self.gains.output_names != self.model.problem.output_names:
            raise ConfigError("QuadIOController needs tracking gains for the model's outputs")

    def assignment_function(self) -> ca.Function:
        """``(x, u1) -> refs``: the reference assignment, for the model's internal controller
        or for :attr:`internal_model` (:func:`ioext_pin.sim.internal.assignment_for`)."""
        if self.internal_model is None:
            return self.model.problem.reference_assignment_fn
        return assignment_for(self.model, internal_controller_function(self.model,
                                                                       self.internal_model))

    @property
    def n_own_states(self) -> int:
        return len(self.gains.integral_indices)

    def undefined_reason(self) -> str | None:
        if self.px4_inside:
            return ("the Theorem 1 outer loop is not valid with PX4's controller inside (its "
                    "reference assignment writes the jerk/snap slots PX4 does not read; the "
                    "loop for PX4 is the composite's: ioext check --internal px4): the run "
                    "flew, tracking is not claimed")
        return None

    def thrust_gain(self) -> float:
        vz = self.gains.gains[self.gains.output_names.index("vz")]
        return float(getattr(self.reference, "thrust_factor", 0.0)) * vz[-1]

    def _outer(self, x: ca.SX, yd_slots: ca.SX, zeta: ca.SX, fc: ca.SX) -> _Outer:
        problem = self.model.problem
        p1 = len(problem.rho1)
        w, zdot = tracking_law_fn(self.gains)(yd_slots, problem.output_derivatives_fn(x), zeta)
        if self.reference.needs_wall:
            w = w - contact_feedforward(self.model, x, fc, np.array(self.tip))
        u = problem.compensator_fn(x, w)
        g = self.gains
        return _Outer(refs=self.assignment_function()(x, u[:p1]), u=u, u2=u[p1:],
                      zeta_dot=zdot, decoupling=problem.Gamma_fn, decoupling_name="Gamma",
                      info={"tracking_gains": [list(r) for r in g.gains],
                            "integral_gains": list(g.integral),
                            "integral_outputs": [g.output_names[i] for i in g.integral_indices],
                            "internal_model": None if self.internal_model is None
                            else self.internal_model.to_dict()})


#: controller name -> class
CONTROLLERS: dict[str, type[Controller]] = {c.name: c for c in (QuadController,
                                                                  QuadIOController)}

#: controller name -> the class flying an exported library in its place (``controller_library``);
#: filled by :mod:`ioext_pin.export.sim_controller` on import (the export layer owns the library)
LIBRARY_CONTROLLERS: dict[str, Callable[..., QuadIOController]] = {}

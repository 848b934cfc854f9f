"""The exact outer loop over PX4 as a scenario controller (``controller = "quad-io-px4"``).

It needs ``[internal] kind = "px4"`` (PX4's multicopter controller flies, :mod:`ioext_pin.px4`)
and flies :class:`~ioext_pin.px4.outer_loop.Px4OuterLoop` on the composite of the model platform
with those PX4 parameters (:func:`~ioext_pin.px4.composite.build_composite`): every
``1 / rate`` seconds the loop reads the plant's state and sends PX4 the ``trajectory_setpoint``
(velocity, acceleration feed-forward, yaw, yaw rate) and the auxiliary rotors their ``d2f``
(held until the next tick); PX4 (:class:`~ioext_pin.px4.loop.Px4Loop`) turns the setpoints into
the plant's ``v1`` at its own rates. The desired slots come from the scenario's reference kind
at the composite's relative degrees (one order more than the Quad-IO's); the reference
perturbations ``delta`` are added to the reference slots PX4 receives. Records: ``u`` is the
composite's input (setpoint extension, auxiliary ``d3f``), ``refs`` the slots PX4 received.

A singular Γ at the mirror's state stops the run ``singular``
(:class:`~ioext_pin.sim.stepping.StepStopped`).

**The force task** (``reference.kind = "force"``): the composite is built with the tool tip's
contact states (:func:`~ioext_pin.px4.composite.build_composite` ``contact_tip``) and the loop
gives it the measured contact force at every tick (``force_task.force_sensor``; false: zero),
so the mirror and ``l`` carry the contact wrench (exact for a force held over the tick). The
force law's slots (:class:`~ioext_pin.sim.reference.ForceReference`) are the model's
(actuator) accelerations; the composite's order-1 derivative with the contact is the vehicle's
true acceleration, so the loop adds the measured normal force's share ``n (n . F) / m`` to the
order-1 slots and that of its rate to the order-2 slots (the tangential contact force,
friction, is compensated as a known input); in contact, the damping ``D`` the law injects
(``- D v_n / m`` in the order-1 slot, its derivatives above) gets the rate's share of the true
jerk in the order-3 slot, ``- D n (n . F') / m^2`` (the law has the model's jerk there; without
it the injected damping lags the wall's 23 rad/s contact mode and grows it). The force's rate
is the backward difference of the measured force over a tick (``px4_outer.contact_rate``;
false: zero, the force held). Its
thrust integral's gain is ``thrust_factor`` times the largest gain that keeps ``s^4 + L3 s^3 +
L2 s^2 + L1 s + L1 k_T`` Hurwitz, ``(L3 L2 - L1) / L3^2`` (:func:`thrust_gain_bound`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache
from typing import ClassVar

import casadi as ca
import numpy as np

from ioext_pin.engine.tracking import TrackingGains
from ioext_pin.errors import ConfigError, SingularityError
from ioext_pin.px4.composite import Px4CompositeProblem, build_composite
from ioext_pin.px4.outer_loop import Px4OuterLoop, pole_gains
from ioext_pin.sim.controllers import Controller, _Outer
from ioext_pin.sim.px4_step import Px4Step, slot_offsets
from ioext_pin.sim.scenario import Px4Outer
from ioext_pin.sim.stepping import ControlOutputs, LawStep, StepStopped

__all__ = ["QuadIOPx4Controller", "Px4OuterStep", "composite_for", "thrust_gain_bound"]


@lru_cache(maxsize=8)
def composite_for(controller: QuadIOPx4Controller) -> Px4CompositeProblem:
    """The composite of the controller's model platform with the flying PX4's parameters."""
    spec = controller.internal
    assert spec is not None and spec.px4 is not None
    tip = controller.tip if controller.reference.needs_wall else None
    return build_composite(controller.model.platform, spec.px4, spec.motor_time_constant,
                           contact_tip=tip)


def thrust_gain_bound(gains: tuple[float, ...]) -> float:
    """The largest ``k_T`` (1/s) for which ``s^4 + L3 s^3 + L2 s^2 + L1 s + L1 k_T`` is Hurwitz
    (Routh: ``L3 L2 L1 > L1^2 + L3^2 L1 k_T``), ``gains = (L0, L1, L2, L3)`` the tracking law's
    of a degree-4 output (order-0 error first): the force task's thrust loop in contact, where
    the normal velocity error is zero by construction. :class:`ConfigError` unless positive."""
    if len(gains) != 4:
        raise ConfigError(f"the thrust integral's bound needs 4 gains, got {len(gains)}")
    _, l1, l2, l3 = gains
    bound = (l3 * l2 - l1) / l3 ** 2
    if not (l1 > 0.0 and l3 > 0.0 and bound > 0.0):
        raise ConfigError(f"no Hurwitz thrust integral for the gains {gains}")
    return float(bound)


@dataclass(frozen=True)
class QuadIOPx4Controller(Controller):
    """The exact outer loop over PX4 (module docstring) with the ``[px4_outer]`` settings
    (:class:`~ioext_pin.sim.scenario.Px4Outer`: poles, tick rate, mirror substeps)."""

    name: ClassVar[str] = "quad-io-px4"

    settings: Px4Outer = Px4Outer()

    def __post_init__(self) -> None:
        if not self.px4_inside:
            raise ConfigError("controller quad-io-px4 needs [internal] kind = \"px4\" (PX4's "
                              "controller inside)")
        if self.reference.needs_wall and (self.tip is None or self.wall is None):
            raise ConfigError("controller quad-io-px4: the force task needs a wall and a tool "
                              "tip")
        self.settings.check()

    def tracking_gains(self) -> TrackingGains:
        """The loop's tracking gains: ``(s + pole)^rho_i`` on every composite output."""
        return pole_gains(self.composite(), self.settings.pole)

    def thrust_gain(self) -> float:
        if not self.reference.needs_wall:
            return 0.0
        g = self.tracking_gains()
        row = g.gains[g.output_names.index("vz")]
        return float(getattr(self.reference, "thrust_factor", 0.0)) * thrust_gain_bound(row)

    def composite(self) -> Px4CompositeProblem:
        """The composite the loop is Theorem 1 on (built once per controller value)."""
        return composite_for(self)

    def slot_degrees(self) -> tuple[int, ...]:
        composite = self.composite()
        if composite.output_names != self.model.problem.output_names:
            raise ConfigError(f"the PX4 composite's outputs {composite.output_names} are not "
                              f"the model's {self.model.problem.output_names}")
        return tuple(int(r) for r in composite.defined_relative_degree())

    def _outer(self, x: ca.SX, yd_slots: ca.SX, zeta: ca.SX, fc: ca.SX) -> _Outer:
        """PX4 alone's reference slots (the step replaces them with the mirror's)."""
        problem = self.model.problem
        rho, rho1 = self.slot_degrees(), problem.rho1
        offsets = np.concatenate([[0], np.cumsum([r + 1 for r in rho])]).astype(int)
        refs = ca.vertcat(*[yd_slots[int(offsets[j]) + i] for j, r in enumerate(rho1)
                            for i in range(r + 1)])
        k = problem.p - len(rho1)
        return _Outer(refs=refs, u=ca.SX.zeros(problem.p), u2=ca.SX.zeros(k),
                      zeta_dot=ca.SX(0, 1), decoupling=problem.internal_A_fn,
                      decoupling_name="internal A",
                      info={"outer_loop": "exact over PX4 (mirror of PX4's states)",
                            **dataclasses.asdict(self.settings),
                            "contact_states": self.reference.needs_wall,
                            "thrust_integral_gain": self.thrust_gain(),
                            "composite_relative_degree": list(rho)})

    def stepper(self, dt: float) -> Px4OuterStep:
        return Px4OuterStep(self, LawStep(self, dt))


class Px4OuterStep:
    """``(t, x, z, delta, contact_force) -> ControlOutputs``: the law's records, the outer
    loop's setpoints every tick, PX4's ``v1`` every step (a fresh PX4 and mirror per run)."""

    def __init__(self, controller: QuadIOPx4Controller, law: LawStep) -> None:
        self.controller, self.law = controller, law
        self.ticks = controller.settings.ticks(law.dt)
        self.px4 = Px4Step(controller, law)              # PX4's loop (and its dt check)
        problem = controller.model.problem
        self.offsets = slot_offsets(problem.output_names, tuple(problem.rho1))
        self.desired = controller.desired_slots_function()
        self.outer: Px4OuterLoop | None = None
        self.count = 0
        k = controller.model.problem.p - len(controller.model.problem.rho1)
        self.d2f, self.u = np.zeros(k), np.zeros(controller.model.problem.p)
        self.sent = np.zeros(8)
        self.normal = None if controller.wall is None else np.asarray(controller.wall.normal,
                                                                      float)
        rho = controller.slot_degrees()
        starts = np.concatenate([[0], np.cumsum([r + 1 for r in rho])[:-1]]).astype(int)
        self.acc_slots = [int(starts[problem.output_names.index(n)]) + 1
                          for n in ("vx", "vy", "vz")]
        self.jerk_slots = [i + 1 for i in self.acc_slots]
        self.snap_slots = [i + 2 for i in self.acc_slots]
        self.damping = float(getattr(controller.reference, "contact_damping", 0.0))
        self.last_fc: np.ndarray | None = None

    def __call__(self, t: float, x: np.ndarray, z: np.ndarray, delta: np.ndarray,
                 contact_force: np.ndarray) -> ControlOutputs:
        out = self.law(t, x, z, delta, contact_force)
        if self.count % self.ticks == 0:
            problem = self.controller.composite()
            if self.outer is None:
                settings = self.controller.settings
                self.outer = Px4OuterLoop(problem, x, self.ticks * self.law.dt,
                                          settings.pole, settings.substeps)
            yd = np.asarray(self.desired(t, x, contact_force, z)[0], float).ravel()
            fc = rate = None
            if self.normal is not None:
                fc = (np.array(contact_force, float) if self.controller.force_sensor
                      else np.zeros(3))
                rate = np.zeros(3)
                if self.controller.settings.contact_rate and self.last_fc is not None:
                    rate = (fc - self.last_fc) / (self.ticks * self.law.dt)
                self.last_fc = fc
                n, mass = self.normal, problem.platform.mass
                yd[self.acc_slots] += n * (n @ fc) / mass
                yd[self.jerk_slots] += n * (n @ rate) / mass
                if n @ fc < 0.0:        # pushing: the damping's share of the true jerk
                    yd[self.snap_slots] -= self.damping / mass * n * (n @ rate) / mass
            try:
                sp = self.outer.tick(x, yd, contact_force=fc, contact_rate=rate)
            except SingularityError as exc:
                raise StepStopped(f"singular at t = {t:.3f} s: Gamma of the PX4 composite at "
                                  f"the mirror's state ({exc})") from exc
            self.d2f, self.u = sp.d2f_aux, sp.u
            self.sent = np.concatenate([sp.velocity, sp.acceleration, [sp.yaw, sp.yaw_rate]])
        self.count += 1
        refs = np.array(delta, float)
        o = self.offsets
        refs[[o[0], o[1], o[2]]] += self.sent[:3]
        refs[[o[0] + 1, o[1] + 1, o[2] + 1]] += self.sent[3:6]
        refs[o[3]] += self.sent[6]
        refs[o[3] + 1] += self.sent[7]
        v1 = self.px4.loop.step(float(t), x, refs)
        return out._replace(v1=v1, u2=self.d2f, u=self.u, refs=refs)

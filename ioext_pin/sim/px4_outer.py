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
(:class:`~ioext_pin.sim.stepping.StepStopped`). The force task (a reference that needs the
wall) is not offered: its slots are built for the Quad-IO's degrees.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache
from typing import ClassVar

import casadi as ca
import numpy as np

from ioext_pin.errors import ConfigError, SingularityError
from ioext_pin.px4.composite import Px4CompositeProblem, build_composite
from ioext_pin.px4.outer_loop import Px4OuterLoop
from ioext_pin.sim.controllers import Controller, _Outer
from ioext_pin.sim.px4_step import Px4Step, slot_offsets
from ioext_pin.sim.scenario import Px4Outer
from ioext_pin.sim.stepping import ControlOutputs, LawStep, StepStopped

__all__ = ["QuadIOPx4Controller", "Px4OuterStep", "composite_for"]


@lru_cache(maxsize=8)
def composite_for(controller: QuadIOPx4Controller) -> Px4CompositeProblem:
    """The composite of the controller's model platform with the flying PX4's parameters."""
    spec = controller.internal
    assert spec is not None and spec.px4 is not None
    return build_composite(controller.model.platform, spec.px4, spec.motor_time_constant)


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
        if self.reference.needs_wall:
            raise ConfigError(f"controller quad-io-px4 does not fly reference.kind = "
                              f"{self.reference.kind!r} (the force task's slots are the "
                              "Quad-IO's)")
        self.settings.check()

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
            try:
                sp = self.outer.tick(x, yd)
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

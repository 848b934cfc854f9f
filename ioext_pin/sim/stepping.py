"""One control step of the step-by-step (pinocchio) back-end, on NumPy memory.

:class:`LawStep` evaluates a controller's compiled :class:`~ioext_pin.sim.controllers.ControlLaw`
(the in-process law); :class:`ioext_pin.export.sim_controller.LibraryStep` the exported C
library in its place.
Both return :class:`ControlOutputs`; the integral state advances by forward Euler,
``z_next = z + dt zeta_dot``.
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING, NamedTuple, Protocol

import casadi as ca
import numpy as np

from ioext_pin.codegen import compile_function

if TYPE_CHECKING:
    from ioext_pin.sim.controllers import Controller

__all__ = ["ControlOutputs", "ControlStep", "LawStep", "StepStopped", "compiled_law"]


class ControlOutputs(NamedTuple):
    """What one control step gives the loop: ``v1`` (internal controller's output), ``u2``
    (auxiliary inputs), the records ``u``, ``y``, ``yd``, ``refs`` (reference slots the internal
    controller received) and the next integral state ``z_next``."""

    v1: np.ndarray
    u2: np.ndarray
    u: np.ndarray
    y: np.ndarray
    yd: np.ndarray
    refs: np.ndarray
    z_next: np.ndarray


class StepStopped(Exception):
    """A control step cannot give a command (e.g. a singular Γ inside the step's own loop): the
    run stops there with :attr:`status` (a word of :mod:`ioext_pin.sim.status`)."""

    def __init__(self, status: str) -> None:
        super().__init__(status)
        self.status = status


class ControlStep(Protocol):
    """``(t, x, z, delta, contact_force) -> ControlOutputs`` at time ``t`` (s), plant state
    ``x``, integral states ``z``, perturbation ``delta``, world contact force (N)."""

    def __call__(self, t: float, x: np.ndarray, z: np.ndarray, delta: np.ndarray,
                 contact_force: np.ndarray) -> ControlOutputs: ...


@lru_cache(maxsize=16)
def compiled_law(controller: Controller) -> ca.Function:
    """The controller's law compiled to C (once per distinct controller)."""
    return compile_function(controller.law().function)


class LawStep:
    """The in-process compiled law (outputs are views of its buffers: read before the next
    call)."""

    def __init__(self, controller: Controller, dt: float) -> None:
        fn = compiled_law(controller)
        law = controller.law()
        self.dt = float(dt)
        self._buf, self._trigger = fn.buffer()
        self._inputs = (np.zeros(fn.size1_in(0)), np.zeros(1), np.zeros(law.n_integral),
                        np.zeros(law.n_slots), np.zeros(3))
        self._outputs = [np.zeros(fn.size1_out(i)) for i in range(fn.n_out())]
        for i, arr in enumerate(self._inputs):
            self._buf.set_arg(i, arr.data)  # type: ignore[call-arg]  # the binding takes the size
        for i, arr in enumerate(self._outputs):
            self._buf.set_res(i, arr.data)  # type: ignore[call-arg]  # the binding takes the size

    def __call__(self, t: float, x: np.ndarray, z: np.ndarray, delta: np.ndarray,
                 contact_force: np.ndarray) -> ControlOutputs:
        x_in, t_in, z_in, d_in, fc_in = self._inputs
        x_in[:], t_in[0], z_in[:], d_in[:], fc_in[:] = x, t, z, delta, contact_force
        self._trigger()
        v1, u2, u, y, yd, zdot, refs = self._outputs
        return ControlOutputs(v1, u2, u, y, yd, refs, z + self.dt * zdot)

"""A small closed loop for software-in-the-loop checks: any :class:`Controller` on the nominal model.

The plant is the problem's own nominal open loop (``problem.open_loop_fn``: rigid body plus
both actuation systems) driven by the certified internal controller
(``problem.internal_controller.function()``) that receives the controller's reference slots,
and the auxiliary inputs ``u2``; one classical RK4 step per control period, inputs held (the
simulator's discretisation, without noise, perturbations, contact or model mismatch). It is
generic over the problem's sizes. :func:`closed_loop` runs it with the desired slots of a
:class:`~ioext_pin.export.vectors.Replay` (a time-only reference) from the replay's first state.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ioext_pin.codegen import compile_function
from ioext_pin.engine.theorem import IOExtProblem
from ioext_pin.export.controller import Controller
from ioext_pin.export.vectors import Replay

__all__ = ["ClosedLoopRun", "nominal_step_function", "closed_loop"]


def nominal_step_function(problem: IOExtProblem, dt: float) -> ca.Function:
    """``(x, refs, u2) -> x_next``: one RK4 step of ``dt`` s of the nominal loop (compiled)."""
    x = ca.SX.sym("x", problem.n)
    internal = problem.internal_controller.function()
    refs = ca.SX.sym("refs", internal.nnz_in(1))
    u2 = ca.SX.sym("u2", problem.open_loop_fn.nnz_in(2))
    v1 = internal(x[:problem.system.n1], refs)

    def rhs(state: ca.SX) -> ca.SX:
        return problem.open_loop_fn(state, v1, u2)

    k1 = rhs(x)
    k2 = rhs(x + 0.5 * dt * k1)
    k3 = rhs(x + 0.5 * dt * k2)
    k4 = rhs(x + dt * k3)
    x_next = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    fn = ca.Function("nominal_rk4_step", [x, refs, u2], [x_next], ["x", "refs", "u2"],
                     ["x_next"])
    return compile_function(fn)


@dataclass(frozen=True)
class ClosedLoopRun:
    """One closed-loop run.

    Attributes
    ----------
    x : (N, n) states at the replay's times (row 0 the initial state).
    status : (N,) controller status of each step.
    tracking_error : (N, p) ``yd^(0) - y`` at each step (output units).
    """

    x: np.ndarray
    status: np.ndarray
    tracking_error: np.ndarray


def closed_loop(controller: Controller, problem: IOExtProblem, replay: Replay,
                step: ca.Function) -> ClosedLoopRun:
    """Run ``controller`` (reset first) in closed loop with ``step``
    (:func:`nominal_step_function`) over the times and desired slots of ``replay``."""
    controller.reset()
    n = len(replay.t)
    xs = np.empty((n, problem.n))
    status = np.empty(n, dtype=int)
    x = replay.x[0].copy()
    for k in range(n):
        xs[k] = x
        result = controller.step(replay.t[k], x, replay.yd[k], replay.dt[k])
        status[k] = int(result.status)
        x = np.asarray(step(x, result.refs, result.u2), float).ravel()
    offsets = np.concatenate([[0], np.cumsum([r + 1 for r in problem.relative_degree])])
    y = np.asarray(problem.h_fn.map(n)(xs.T), float).T
    return ClosedLoopRun(xs, status, replay.yd[:, offsets[:-1]] - y)

"""The compiled simulation back-end: one CasADi step function folded over blocks of steps.

``sim_step(X, t, n, delta) -> (X_next, rec)`` with ``X = [x, zeta, theta]`` evaluates the
controller once at ``t_k`` and integrates the plant over ``[t_k, t_k + dt]`` with classical RK4
(``substeps`` steps of ``dt / substeps``), ``v1``, ``u2`` and the actuation noise held; the outer
loop's integral state advances by ``dt * zeta_dot`` (forward Euler). ``mapaccum`` folds it over
``CHUNK`` (or ``TAIL``) steps; the fold is compiled to C by
:func:`ioext_pin.codegen.compile_function` and evaluated through ``Function.buffer`` on NumPy memory, block after block, writing the run's
arrays in place. The compiled kernel releases the GIL.

Record layout of one step (:data:`RECORD`): y (6), yd (6), u (6), contact force (3), tip (3),
auxiliary thrust (2).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from ioext_pin.codegen import compile_function
from ioext_pin.sim.contact import Wall
from ioext_pin.sim.controllers import ControlLaw
from ioext_pin.sim.plant import N_STATE, N_THETA, PlantParameters, casadi_plant

__all__ = ["run_compiled", "prepare_folds", "RECORD", "N_REC", "CHUNK", "TAIL"]

#: Steps per compiled fold; the remainder of a run goes in folds of ``TAIL`` steps.
CHUNK = 2000
TAIL = 50
#: Columns of one step's record.
RECORD = {"y": slice(0, 6), "yd": slice(6, 12), "u": slice(12, 18),
          "contact_force": slice(18, 21), "tip_position": slice(21, 24),
          "aux_thrust": slice(24, 26)}
N_REC = 26


def _rk4_function(plant: ca.Function, h: float) -> ca.Function:
    """One classical RK4 step of length ``h`` with held inputs: ``(x, v1, u2, n, theta) -> x+``."""
    x, v1, u2 = ca.SX.sym("x", N_STATE), ca.SX.sym("v1", 4), ca.SX.sym("u2", 2)
    n, theta = ca.SX.sym("n", 6), ca.SX.sym("theta", N_THETA)

    def f(xs: ca.SX) -> ca.SX:
        return plant(xs, v1, u2, n, theta)[0]

    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    x_next = ca.cse(x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
    return ca.Function("rk4", [x, v1, u2, n, theta], [x_next], ["x", "v1", "u2", "n", "theta"],
                       ["x_next"])


def _step_function(law: ControlLaw, plant: ca.Function, dt: float, substeps: int) -> ca.Function:
    """``sim_step(X, t, n, delta) -> (X_next, rec)`` with ``X = [x, zeta, theta]``: the controller
    once, then ``substeps`` RK4 steps of ``dt / substeps`` (folded, not unrolled, when > 1)."""
    nz = law.n_integral
    X = ca.SX.sym("X", N_STATE + nz + N_THETA)
    x, z, theta = X[:N_STATE], X[N_STATE:N_STATE + nz], X[N_STATE + nz:]
    t, n, delta = ca.SX.sym("t"), ca.SX.sym("n", 6), ca.SX.sym("delta", law.n_slots)
    _, fc, tip, aux = plant(x, ca.SX.zeros(4), ca.SX.zeros(2), n, theta)
    v1, u2, u, y, yd, zdot = law.function(x, t, z, delta, fc)
    rk4 = _rk4_function(plant, dt / substeps)
    if substeps == 1:
        x_next = rk4(x, v1, u2, n, theta)
    else:
        sub = rk4.mapaccum("rk4_substeps", substeps)
        assert sub.size_in(1) == (4, substeps)               # held inputs repeated per substep
        held = [ca.repmat(v, 1, substeps) for v in (v1, u2, n, theta)]
        x_next = sub(x, *held)[:, -1]
    X_next = ca.vertcat(x_next, z + dt * zdot, theta)
    rec = ca.vertcat(y, yd, u, fc, tip, aux)
    # dense outputs (Function.buffer writes nonzeros only, structural zeros would shift columns);
    # common subexpressions of controller and plant merged (halves the instruction count)
    X_next, rec = ca.cse([ca.densify(X_next), ca.densify(rec)])
    return ca.Function("sim_step", [X, t, n, delta], [X_next, rec],
                       ["X", "t", "n", "delta"], ["X_next", "rec"])


@lru_cache(maxsize=16)
def _compiled_chunk(law: ControlLaw, params_key: Any, wall: Wall | None, dt: float,
                    substeps: int, chunk: int) -> ca.Function:
    params = params_key.params
    step = _step_function(law, casadi_plant(params, wall), dt, substeps)
    folded = step.mapaccum("sim_chunk", chunk)
    assert folded.size_in(0) == (step.size1_in(0), 1)      # only X is accumulated
    assert folded.size_in(2) == (6, chunk)                  # noise mapped over the chunk
    return compile_function(folded)


@dataclass(frozen=True)
class _ParamsKey:
    """Hashable wrapper: everything of the plant but mass and inertia (those are inputs)."""

    params: PlantParameters

    def _key(self) -> tuple:
        p = self.params
        return (p.gravity, p.saturation, p.com.tobytes(), p.tip.tobytes(),
                p.legacy_wrench.tobytes(),
                p.auxiliary_wrench.tobytes(), p.mixer.tobytes(), p.legacy_limits.tobytes(),
                p.auxiliary_limits.tobytes())

    def __hash__(self) -> int:
        return hash(self._key())

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _ParamsKey) and self._key() == other._key()


class _Fold:
    """One compiled fold of ``size`` steps bound to NumPy memory through ``Function.buffer``."""

    def __init__(self, fn: ca.Function, size: int, n_state: int, n_slots: int) -> None:
        self.size = size
        self.buffer, self.trigger = fn.buffer()
        # a partial block is padded (held last time, zero noise/perturbation) and its extra
        # steps discarded
        self.pad_in = (np.empty(size), np.zeros((size, 6)), np.zeros((size, n_slots)))
        self.pad_out = (np.empty((size, n_state)), np.empty((size, N_REC)))

    def run(self, x0: np.ndarray, t: np.ndarray, n: np.ndarray, d: np.ndarray,
            x_out: np.ndarray, r_out: np.ndarray) -> None:
        """``len(t) <= size`` steps from ``x0``: states into ``x_out``, records into ``r_out``."""
        m = len(t)
        full = m == self.size
        if not full:
            for pad, arr in zip(self.pad_in, (t, n, d)):
                pad[:m] = arr
            self.pad_in[0][m:] = t[-1]
            t, n, d = self.pad_in
        xo, ro = (x_out, r_out) if full else self.pad_out
        buf = self.buffer
        for i, arr in enumerate((x0, t, n, d)):
            buf.set_arg(i, memoryview(arr))
        buf.set_res(0, memoryview(xo))
        buf.set_res(1, memoryview(ro))
        self.trigger()
        if not full:
            x_out[:] = xo[:m]
            r_out[:] = ro[:m]


def run_compiled(law: ControlLaw, params: PlantParameters, wall: Wall | None, dt: float,
                 substeps: int, X0: np.ndarray, times: np.ndarray, noise: np.ndarray,
                 delta: np.ndarray, check: Callable[[np.ndarray, np.ndarray, int], bool],
                 ready: Callable[[int], None]) -> tuple[np.ndarray, np.ndarray]:
    """Run ``len(times)`` steps from ``X0 = [x, zeta, theta]``: blocks of ``CHUNK`` steps (the
    remainder in blocks of ``TAIL``), the kernel reading and writing the run's arrays in place.

    ``check(xs, recs, offset)`` sees each block before the next one starts and stops the run by
    returning True; ``ready(n)`` returns once the first ``n`` rows of ``noise`` and ``delta`` are
    final. Returns the states (steps + 1, len(X0)) and the records (steps, N_REC).
    """
    steps = len(times)
    key = _ParamsKey(params)
    S = len(X0)
    xs = np.empty((steps + 1, S))
    recs = np.empty((steps, N_REC))
    xs[0] = X0
    times, noise, delta = (np.ascontiguousarray(a, dtype=float) for a in (times, noise, delta))
    folds: dict[int, _Fold] = {}
    done = 0
    while done < steps:
        size = CHUNK if steps - done >= CHUNK else TAIL
        if size not in folds:
            fn = _compiled_chunk(law, key, wall, dt, substeps, size)
            folds[size] = _Fold(fn, size, S, delta.shape[1])
        end = min(done + size, steps)
        ready(end)
        folds[size].run(xs[done], times[done:end], noise[done:end], delta[done:end],
                        xs[done + 1:end + 1], recs[done:end])
        if check(xs[done:end], recs[done:end], done):
            break
        done = end
    return xs, recs


def prepare_folds(law: ControlLaw, params: PlantParameters, wall: Wall | None, dt: float,
                  substeps: int) -> None:
    """Build (and compile, or load from the disk cache) the folds :func:`run_compiled` uses."""
    for size in (CHUNK, TAIL):
        _compiled_chunk(law, _ParamsKey(params), wall, dt, substeps, size)

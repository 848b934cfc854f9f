"""The compiled simulation back-end: one CasADi step function folded over blocks of steps.

``sim_step(X, theta, t, n, delta) -> (X_next, rec)`` with ``X = [x, zeta]`` and the plant's
mass and inertia ``theta`` (held: the same column for every step of a run) evaluates the
controller once at ``t_k`` and integrates the plant over ``[t_k, t_k + dt]`` with classical RK4
(``substeps`` steps of ``dt / substeps``), ``v1``, ``u2`` and the actuation noise held; the outer
loop's integral state advances by ``dt * zeta_dot`` (forward Euler). ``mapaccum`` folds it over
``CHUNK`` (or ``TAIL``) steps; both folds are compiled to C into one library (one ``gcc`` run,
the step function emitted once) at ``-O`` :data:`FOLD_OPT_LEVEL` by
:func:`ioext_pin.codegen.compile_libraries` and evaluated through ``Function.buffer`` on NumPy
memory, block after block, writing the run's arrays in place (the compiled code releases the
GIL).

A fold depends on values only: the controller (a frozen dataclass,
:mod:`ioext_pin.sim.controllers`),
the plant's structure (:class:`~ioext_pin.sim.plant.PlantKey`: everything but mass and inertia,
which are inputs), the wall, ``dt``, ``substeps`` and the block size, and is built once per
distinct value and process (:func:`compiled_folds`, which compiles the missing libraries of many
values concurrently, with the actuation noise's filter of each plant,
:mod:`ioext_pin.sim.noise_filter`). :class:`Folds` binds them to a workspace's buffers.
The record of one step is laid out by :class:`~ioext_pin.sim.result.RecordLayout`.

Speed-up (:class:`InputPipeline`): the deterministic rest of a run's inputs (noise filter,
perturbation draws) may be produced block by block in a helper thread while the compiled fold,
which releases the GIL, runs the blocks already produced; the plain reference produces them all
first, and the tests compare both bit for bit.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator, Sequence
from typing import NamedTuple

import casadi as ca
import numpy as np

from ioext_pin.codegen import Library, compile_libraries
from ioext_pin.sim.contact import Wall
from ioext_pin.sim.controllers import ControlLaw, Controller
from ioext_pin.sim.noise_filter import filter_library, keep_filter, missing_filters
from ioext_pin.sim.plant import (
    N_THETA,
    PlantKey,
    PlantParameters,
    actuator_command,
    casadi_plant,
    plant_size,
)
from ioext_pin.sim.realism import ESTIMATED_STATES, PlantDynamics

__all__ = ["FoldKey", "compiled_folds", "compiled_fold", "step_function", "Folds",
           "BoundFold", "run_blocks", "rk4_function", "rk4_substeps", "sim_step_function",
           "extra_states", "measurement_channels",
           "InputPipeline", "CHUNK", "TAIL", "FOLD_OPT_LEVEL"]

#: Steps per compiled fold; the remainder of a run goes in folds of ``TAIL`` steps.
CHUNK = 2000
TAIL = 50

#: gcc ``-O`` level of the folds (:mod:`ioext_pin.codegen`: the same results at every level).
#: Measured (``analysis/bench/bench_demo.py``, ``bench_sim.py``): a 40 s Scenario 1 run costs
#: 48 ms CPU at -O1 and 42-44 ms at -O3 (the Monte-Carlo studies' figure), for 0.2 s more gcc
#: CPU per library. -O3: simulations are what Monte-Carlo users wait for.
#: The RK4 substeps are one C loop over one RK4 function (``never_inline``), not unrolled: the
#: Scenario 2 Quad-IO library (10 substeps, contact) went from 10065 to 1693 SX instructions and
#: from 1.6-1.9 to 0.53-0.57 s of gcc CPU at -O3, with bit-identical runs at 3.8 -> 4.0 us per
#: control step (the unrolled code shared the held inputs' arithmetic between substeps).
FOLD_OPT_LEVEL = 3


def _rk4_function(plant: ca.Function, h: float, n_held: int | None = None) -> ca.Function:
    """One classical RK4 step of length ``h`` with held inputs: ``(x, v1, u2, n, theta) -> x+``
    (and the delayed command ``held`` last when ``n_held`` is given: the truer plant's)."""
    return rk4_function(plant, h, ["x", "v1", "u2", "n", "theta"]
                        + ([] if n_held is None else ["held"]))


def rk4_function(derivative: ca.Function, h: float, names: Sequence[str]) -> ca.Function:
    """One classical RK4 step of length ``h`` of ``x' = derivative(x, *held)`` (its first
    output) with the other inputs held: ``rk4(x, *held) -> x_next``; ``names`` name the
    inputs (``x`` first)."""
    x, *held = (ca.SX.sym(name, derivative.size1_in(i)) for i, name in enumerate(names))

    def f(xs: ca.SX) -> ca.SX:
        return derivative.call([xs, *held])[0]

    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    x_next = ca.cse(x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
    return ca.Function("rk4", [x, *held], [x_next], list(names), ["x_next"])


def step_function(law: ControlLaw, params: PlantParameters, wall: Wall | None, dt: float,
                  substeps: int, dynamics: PlantDynamics | None = None) -> ca.Function:
    """``sim_step(X, theta, t, n, delta) -> (X_next, rec)`` with ``X = [x, zeta]``: the
    controller once, then ``substeps`` RK4 steps of ``dt / substeps`` (when > 1, a loop over one
    RK4 function that the SX graph calls instead of inlining it: the code, and its compile time,
    do not grow with ``substeps``).

    With an active ``dynamics`` (:mod:`ioext_pin.sim.realism`) ``X = [x, zeta, motors, buffer,
    xh]`` (:func:`extra_states`): the rotor thrusts (motor lag), the ``d`` delayed commands
    ``c_{k-d}, ..., c_{k-1}`` and the estimate ``xh_{k-1}`` of the body states; ``n`` carries
    the measurement noise (12) after the actuation noise when the estimator is noisy."""
    if dynamics is not None and dynamics.active:
        return _realism_step_function(law, params, wall, dt, substeps, dynamics)
    plant = casadi_plant(params, wall)
    ns, nz = params.n_state, law.n_integral
    X = ca.SX.sym("X", ns + nz)
    theta = ca.SX.sym("theta", N_THETA)
    x, z = X[:ns], X[ns:]
    t, n = ca.SX.sym("t"), ca.SX.sym("n", params.n_noise)
    delta = ca.SX.sym("delta", law.n_slots)
    _, fc, tip, aux, thrust = plant(x, ca.SX.zeros(4), ca.SX.zeros(params.n_aux), n, theta)
    v1, u2, u, y, yd, zdot, refs = law.function(x, t, z, delta, fc)
    rk4 = _rk4_function(plant, dt / substeps)
    x_next = rk4_substeps(rk4, substeps, x, (v1, u2, n, theta))
    X_next = ca.vertcat(x_next, z + dt * zdot)
    rec = ca.vertcat(y, yd, u, fc, tip, aux, thrust, v1, refs)
    return sim_step_function(X, theta, t, n, delta, X_next, rec)


def rk4_substeps(rk4: ca.Function, substeps: int, x: ca.SX, held: tuple[ca.SX, ...]) -> ca.SX:
    """``substeps`` calls of ``rk4`` from ``x`` with the inputs ``held``."""
    if substeps == 1:
        return rk4(x, *held)
    sub = rk4.mapaccum("rk4_substeps", substeps, {"never_inline": True})
    return sub(x, *[ca.repmat(v, 1, substeps) for v in held])[:, -1]


def sim_step_function(X: ca.SX, theta: ca.SX, t: ca.SX, n: ca.SX, delta: ca.SX,
                      X_next: ca.SX, rec: ca.SX, name: str = "sim_step") -> ca.Function:
    """``name(X, theta, t, n, delta) -> (X_next, rec)``: the signature every fold is built
    on (:class:`BoundFold` binds it)."""
    # dense outputs (Function.buffer writes nonzeros only, structural zeros would shift columns);
    # common subexpressions of controller and plant merged (halves the instruction count)
    X_next, rec = ca.cse([ca.densify(X_next), ca.densify(rec)])
    return ca.Function(name, [X, theta, t, n, delta], [X_next, rec],
                       ["X", "theta", "t", "n", "delta"], ["X_next", "rec"])


def extra_states(params: PlantParameters, dynamics: PlantDynamics | None, dt: float) -> int:
    """States after ``[x, zeta]`` in the step function's ``X``: rotor thrusts (motor lag), the
    delay line and the estimate (:func:`step_function`)."""
    if dynamics is None or not dynamics.active:
        return 0
    motors = plant_size(params, dynamics) - params.n_state
    line = dynamics.delay_steps(dt) * (4 + params.n_aux)
    return motors + line + (ESTIMATED_STATES if dynamics.estimator else 0)


def measurement_channels(dynamics: PlantDynamics | None) -> int:
    """Measurement-noise channels after the actuation noise in ``n`` (12 with a noisy
    estimator, else 0)."""
    return ESTIMATED_STATES if dynamics is not None and any(dynamics.estimator_noise) else 0


def _realism_step_function(law: ControlLaw, params: PlantParameters, wall: Wall | None,
                           dt: float, substeps: int, dynamics: PlantDynamics) -> ca.Function:
    plant = casadi_plant(params, wall, dynamics)
    ns, nz, k = params.n_state, law.n_integral, params.n_aux
    na = plant_size(params, dynamics)
    d, nc = dynamics.delay_steps(dt), 4 + k
    ne = ESTIMATED_STATES if dynamics.estimator else 0
    X = ca.SX.sym("X", ns + nz + extra_states(params, dynamics, dt))
    theta = ca.SX.sym("theta", N_THETA)
    x, z = X[:ns], X[ns:ns + nz]
    xa = ca.vertcat(x, X[ns + nz:ns + nz + na - ns])
    line = X[ns + nz + na - ns:ns + nz + na - ns + d * nc]
    xh_prev = X[X.numel() - ne:]
    nm = measurement_channels(dynamics)
    t, n = ca.SX.sym("t"), ca.SX.sym("n", params.n_noise + nm)
    na_noise = n[:params.n_noise]
    delta = ca.SX.sym("delta", law.n_slots)
    held = line[:nc] if d else ca.SX.zeros(0)
    _, fc, tip, aux, thrust = plant(xa, ca.SX.zeros(4), ca.SX.zeros(k), na_noise, theta, held)
    sensed, xh = x, ca.SX.zeros(0)
    if ne:
        alpha = dynamics.estimator_gain(dt)
        xh = xh_prev + alpha * (x[:ne] - xh_prev)
        noisy = xh + n[params.n_noise:] if nm else xh
        sensed = ca.vertcat(noisy, x[ne:])
    v1, u2, u, y, yd, zdot, refs = law.function(sensed, t, z, delta, fc)
    if d:       # the command of this step reaches the rotors d steps later
        line_next = ca.vertcat(line[nc:], actuator_command(x, v1, k))
    else:
        line_next = ca.SX.zeros(0)
    rk4 = _rk4_function(plant, dt / substeps, held.numel())
    xa_next = rk4_substeps(rk4, substeps, xa, (v1, u2, na_noise, theta, held))
    X_next = ca.vertcat(xa_next[:ns], z + dt * zdot, xa_next[ns:], line_next, xh)
    rec = ca.vertcat(y, yd, u, fc, tip, aux, thrust, v1, refs)
    return sim_step_function(X, theta, t, n, delta, X_next, rec)


class FoldKey(NamedTuple):
    """What a compiled fold depends on: the controller, the plant's structure, the wall, the
    control step ``dt`` (s) and the RK4 ``substeps`` per step."""

    controller: Controller
    plant: PlantKey
    wall: Wall | None
    dt: float
    substeps: int
    dynamics: PlantDynamics | None = None


_FOLDS: dict[tuple[FoldKey, int, int], dict[int, ca.Function]] = {}   # (key, CHUNK, TAIL)
_FOLDS_KEPT = 32          # values memoised per process (the oldest is forgotten first)


def compiled_folds(keys: Sequence[FoldKey],
                   jobs: int | None = None) -> list[dict[int, ca.Function]]:
    """The compiled folds ``{CHUNK: fold, TAIL: fold}`` of each key: taken from this process's
    memo, else built and compiled (or loaded from the disk cache), the libraries missing from
    the cache compiled by up to ``jobs`` concurrent compilers
    (:func:`ioext_pin.codegen.compile_libraries`)."""
    sizes = (CHUNK, TAIL)
    missing = list(dict.fromkeys(k for k in keys if (k, *sizes) not in _FOLDS))
    libraries = []
    for key in missing:
        step = step_function(key.controller.law(), key.plant.params, key.wall, key.dt,
                             key.substeps, key.dynamics)
        folds = tuple(step.mapaccum(f"sim_fold{size}", size) for size in sizes)
        assert all(f.size_in(0) == (step.size1_in(0), 1) for f in folds)  # only X accumulates
        libraries.append(Library(folds, FOLD_OPT_LEVEL))
    filters = missing_filters(key.plant.params.n_noise for key in keys)   # the noise's, alongside
    compiled = compile_libraries(libraries + [filter_library(c) for c in filters], jobs)
    for key, folds in zip(missing, compiled):
        _FOLDS[(key, *sizes)] = dict(zip(sizes, folds))
    for channels, (fn,) in zip(filters, compiled[len(missing):]):
        keep_filter(channels, fn)
    found = [_FOLDS[(k, *sizes)] for k in keys]
    while len(_FOLDS) > max(_FOLDS_KEPT, len(keys)):
        del _FOLDS[next(iter(_FOLDS))]
    return found


def compiled_fold(controller: Controller, plant: PlantKey, wall: Wall | None, dt: float,
                  substeps: int, size: int, dynamics: PlantDynamics | None = None
                  ) -> ca.Function:
    """The compiled fold of ``size`` steps (:data:`CHUNK` or :data:`TAIL`) of one value
    (:func:`compiled_folds`)."""
    return compiled_folds([FoldKey(controller, plant, wall, dt, substeps, dynamics)])[0][size]


class BoundFold:
    """One compiled fold bound to NumPy memory through ``Function.buffer``; a partial block is
    padded (held last time, zero noise and perturbation) and its extra steps discarded."""

    def __init__(self, fn: ca.Function, size: int, n_state: int, n_noise: int, n_slots: int,
                 n_rec: int, theta: np.ndarray) -> None:
        self.size = size
        self.buffer, self.trigger = fn.buffer()
        self.theta = np.ascontiguousarray(np.tile(theta, (size, 1)))     # held parameters
        self.pad_in = (np.empty(size), np.zeros((size, n_noise)), np.zeros((size, n_slots)))
        self.pad_out = (np.empty((size, n_state)), np.empty((size, n_rec)))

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
        for i, arr in enumerate((x0, self.theta, t, n, d)):
            buf.set_arg(i, arr.data)  # type: ignore[call-arg]  # the binding takes the size
        buf.set_res(0, xo.data)  # type: ignore[call-arg]  # the binding takes the size
        buf.set_res(1, ro.data)  # type: ignore[call-arg]  # the binding takes the size
        self.trigger()
        if not full:
            x_out[:] = xo[:m]
            r_out[:] = ro[:m]


class Folds:
    """The compiled folds of one simulator (:data:`CHUNK` and :data:`TAIL` steps), bound to
    their own padding buffers; :meth:`run` advances a whole run block by block."""

    def __init__(self, controller: Controller, params: PlantParameters, wall: Wall | None,
                 dt: float, substeps: int, n_rec: int,
                 dynamics: PlantDynamics | None = None) -> None:
        law = controller.law()
        width = params.n_state + law.n_integral + extra_states(params, dynamics, dt)
        (compiled,) = compiled_folds([FoldKey(controller, params.key, wall, dt, substeps,
                                              dynamics)])
        channels = params.n_noise + measurement_channels(dynamics)
        self.folds = {size: BoundFold(fn, size, width, channels, law.n_slots, n_rec,
                                  params.theta) for size, fn in compiled.items()}

    def run(self, xs: np.ndarray, recs: np.ndarray, times: np.ndarray, noise: np.ndarray,
            delta: np.ndarray, check: Callable[[np.ndarray, np.ndarray, int], bool],
            ready: Callable[[int], None] = lambda rows: None) -> None:
        """:func:`run_blocks` over this simulator's folds."""
        run_blocks(self.folds, xs, recs, times, noise, delta, check, ready)


def run_blocks(folds: dict[int, BoundFold], xs: np.ndarray, recs: np.ndarray,
               times: np.ndarray, noise: np.ndarray, delta: np.ndarray,
               check: Callable[[np.ndarray, np.ndarray, int], bool],
               ready: Callable[[int], None] = lambda rows: None) -> None:
    """Fill ``xs[1:]`` (from ``xs[0]``) and ``recs`` for ``len(times)`` steps with the bound
    ``folds`` (:data:`CHUNK` and :data:`TAIL` steps): blocks of ``CHUNK`` steps, the remainder
    in blocks of ``TAIL``. ``check(xs, recs, offset)`` sees each block before the next one
    starts and stops the run by returning True; ``ready(n)`` returns once the first ``n`` rows
    of ``noise`` and ``delta`` are final (:meth:`InputPipeline.wait`)."""
    steps = len(times)
    done = 0
    while done < steps:
        size = CHUNK if steps - done >= CHUNK else TAIL
        end = min(done + size, steps)
        ready(end)
        folds[size].run(xs[done], times[done:end], noise[done:end], delta[done:end],
                        xs[done + 1:end + 1], recs[done:end])
        if check(xs[done:end], recs[done:end], done):
            break
        done = end


class InputPipeline:
    """Runs ``blocks`` (an iterator yielding how many input rows are final after each block),
    in a helper thread when ``background`` (the speed-up) or at once here (the plain
    reference); :meth:`wait` returns once enough rows are final, re-raising the producer's
    exception. A helper thread pays only with a free core: the caller decides (Monte-Carlo
    workers already keep every core busy and pass ``background=False``)."""

    def __init__(self, blocks: Iterator[int], background: bool) -> None:
        self._done = 0
        self._error: BaseException | None = None
        self._finished = False
        self._cond = threading.Condition()
        self._thread = None
        if background:
            self._thread = threading.Thread(target=self._work, args=(blocks,), daemon=True,
                                            name="ioext-sim-inputs")
            self._thread.start()
        else:
            self._work(blocks)

    def _work(self, blocks: Iterator[int]) -> None:
        try:
            for done in blocks:
                with self._cond:
                    self._done = done
                    self._cond.notify_all()
        except BaseException as exc:      # handed to the waiting thread
            self._error = exc
        finally:
            with self._cond:
                self._finished = True
                self._cond.notify_all()

    def wait(self, rows: int) -> None:
        """Return once ``rows`` rows are final."""
        with self._cond:
            self._cond.wait_for(lambda: self._done >= rows or self._finished)
        if self._error is not None:
            raise self._error
        if self._done < rows:
            raise RuntimeError(f"simulation inputs stopped at row {self._done} of {rows}")

    def join(self) -> None:
        """Wait for the helper thread (if any) to end."""
        if self._thread is not None:
            self._thread.join()

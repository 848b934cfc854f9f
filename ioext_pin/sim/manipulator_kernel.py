"""The compiled closed loop of an aerial manipulator: one CasADi step folded over blocks of steps.

``arm_step(X, theta, t, n, yd) -> (X_next, rec)`` (the fold signature of :mod:`ioext_pin.sim.fold`:
``theta`` and ``n`` are empty, ``t`` is unused) is the loop of :mod:`ioext_pin.sim.manipulator`
as one expression: from the state ``X = x = [z, f3, df3]`` and the desired slots ``yd`` of the
step (:meth:`~ioext_pin.sim.arm_reference.ArmReference.table`), the tracking law ``w``
(:func:`ioext_pin.engine.tracking.tracking_law_fn`), the compensator ``u = Gamma^-1 (w - l)``
(``problem.compensator_fn``), the reference assignment and the certified controller (its own
gains, ``InternalController.function``), then ``substeps`` classical RK4 steps of the plant
with ``v1`` and ``u2`` held (:func:`ioext_pin.sim.fold.rk4_function`). The plant is the
problem's own open loop (``open_loop_fn``): the CasADi multibody ABA of
:mod:`ioext_pin.platforms.multibody` on the platform's Pinocchio model, servo joints
prescribed, ``f3`` through its double integrator; Pinocchio's ABA stepped in Python
(``ArmSimulation`` with ``backend = "pinocchio"``) is the reference it is tested against.

The record ``rec`` is laid out by :class:`~ioext_pin.sim.result.RecordLayout` as the stepped
run's: outputs ``y = h(x)``, the order-0 desired slots, ``u``, no contact, the end effector's
world position (the tip), the legacy rotors' thrusts (mixer about the base origin), ``v1`` and
the reference slots.

Both folds (:data:`~ioext_pin.sim.fold.CHUNK` and :data:`~ioext_pin.sim.fold.TAIL` steps) are
compiled into one library by :func:`ioext_pin.codegen.compile_libraries` at
:data:`~ioext_pin.sim.fold.FOLD_OPT_LEVEL` (cached on disk by the function's value) and bound to
NumPy memory (:class:`~ioext_pin.sim.fold.BoundFold`); :func:`arm_folds` memoises them per
process by the same key as the cache entry below.
Building the folds' expressions costs ~0.25 s (Borinot: the SX step 0.1 s, CasADi's fold of it
0.15 s), half of a 40 s run: the serialized folds are kept in the cache folder too
(:func:`ioext_pin.codegen.write_cache_file`, JSON; read back only from a folder and a file of
this user, :func:`~ioext_pin.codegen.read_cache_file`, as the libraries are), keyed by a hash of
everything they are made of: the serialized functions of the problem they call, the mixer, the
gains, ``dt``, ``substeps``, the fold sizes, CasADi's version and the text of this module and of
:mod:`ioext_pin.sim.fold`; an entry that does not read back as the two folds is rebuilt.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import sys
from collections.abc import Callable

import casadi as ca
import numpy as np

from ioext_pin.codegen import Library, compile_libraries, read_cache_file, write_cache_file
from ioext_pin.engine.tracking import TrackingGains, tracking_law_fn
from ioext_pin.platforms.manipulator_problem import ManipulatorProblem, plant_kinematics
from ioext_pin.platforms.multibody import Multibody
from ioext_pin.sim import fold
from ioext_pin.sim.fold import (
    CHUNK,
    FOLD_OPT_LEVEL,
    TAIL,
    BoundFold,
    rk4_function,
    rk4_substeps,
    run_blocks,
    sim_step_function,
)

__all__ = ["ArmFolds", "arm_step_function", "arm_folds", "fold_functions",
           "end_effector_position"]


def end_effector_position(problem: ManipulatorProblem) -> ca.Function:
    """``z -> p`` the end-effector frame's world position (m) at the plant state ``z``."""
    manip = problem.manipulator
    z = ca.SX.sym("z", problem.system.n1 - 2)
    kin, _, _ = plant_kinematics(manip, Multibody(manip.model), z)
    return ca.Function("end_effector_position", [z], [kin.frame(manip.model,
                                                                 manip.end_effector)[1]])


def arm_step_function(problem: ManipulatorProblem, gains: TrackingGains, dt: float,
                      substeps: int) -> ca.Function:
    """``arm_step(X, theta, t, n, yd) -> (X_next, rec)`` (module docstring)."""
    system = problem.system
    n, n1, p1 = problem.n, system.n1, problem.p1
    rho = problem.defined_relative_degree()
    x = ca.SX.sym("X", n)
    yd = ca.SX.sym("yd", sum(rho) + problem.p)
    w, _ = tracking_law_fn(gains)(yd, problem.output_derivatives_fn(x), ca.SX(0, 1))
    u = problem.compensator_fn(x, w)
    refs = problem.reference_assignment_fn(x, u[:p1])
    v1 = problem.internal_controller.function()(x[:n1], refs)
    rk4 = rk4_function(system.open_loop_fn, dt / substeps, ["x", "v1", "u2"])
    x_next = rk4_substeps(rk4, substeps, x, (v1, u[p1:]))
    first = np.r_[0, np.cumsum(np.array(rho) + 1)][:-1]
    mixer = ca.DM(problem.manipulator.vehicle.mixer(np.zeros(3)))
    rec = ca.vertcat(problem.h_fn(x), yd[[int(i) for i in first]], u, ca.SX.zeros(3),
                     end_effector_position(problem)(x[:n1 - 2]),
                     ca.mtimes(mixer, ca.vertcat(x[n1 - 2], v1[1:4])), v1, refs)
    return sim_step_function(x, ca.SX(0, 1), ca.SX.sym("t"), ca.SX(0, 1), yd, x_next, rec,
                             name="arm_step")


#: steps per inner fold of the long fold (``mapaccum``'s ``base``): CasADi builds a flat
#: ``mapaccum`` of this loop in time linear in its length (0.27 s for 2000 steps of Borinot's),
#: nested folds of 50 in 0.10 s; the same results (tested)
_BASE = TAIL


_FOLDS: dict[str, dict[int, ca.Function]] = {}     # by _folds_key
_FOLDS_KEPT = 8            # values memoised per process (the oldest is forgotten first)


def arm_folds(problem: ManipulatorProblem, gains: TrackingGains, dt: float,
              substeps: int) -> dict[int, ca.Function]:
    """The compiled folds ``{CHUNK: fold, TAIL: fold}`` of the loop (from this process's memo,
    else built and compiled or loaded from the disk cache)."""
    key = _folds_key(problem, gains, dt, substeps)
    if key not in _FOLDS:
        (compiled,) = compile_libraries([Library(fold_functions(problem, gains, dt, substeps,
                                                                key), FOLD_OPT_LEVEL)])
        _FOLDS[key] = dict(zip((CHUNK, TAIL), compiled))
        while len(_FOLDS) > _FOLDS_KEPT:
            del _FOLDS[next(iter(_FOLDS))]
    return _FOLDS[key]


def _folds_key(problem: ManipulatorProblem, gains: TrackingGains, dt: float,
                substeps: int) -> str:
    """SHA-256 of everything the folds are made of (module docstring)."""
    digest = hashlib.sha256()
    functions = (problem.output_derivatives_fn, problem.compensator_fn,
                 problem.reference_assignment_fn, problem.internal_controller.function(),
                 problem.system.open_loop_fn, problem.h_fn, end_effector_position(problem))
    for fn in functions:
        digest.update(fn.serialize().encode())
    mixer = problem.manipulator.vehicle.mixer(np.zeros(3))
    digest.update(repr((mixer.shape, mixer.tobytes().hex(), gains, dt.hex(), substeps, CHUNK,
                        TAIL, _BASE, ca.CasadiMeta.version())).encode())
    for module in (fold, sys.modules[__name__]):
        digest.update(inspect.getsource(module).encode())
    return digest.hexdigest()


def fold_functions(problem: ManipulatorProblem, gains: TrackingGains, dt: float,
                   substeps: int, key: str | None = None) -> tuple[ca.Function, ca.Function]:
    """The folds of :data:`~ioext_pin.sim.fold.CHUNK` and :data:`~ioext_pin.sim.fold.TAIL`
    steps of :func:`arm_step_function`, read from the cache folder or built (and kept there);
    ``key``: their :func:`_folds_key` when known."""
    name = f"arm_folds_{key or _folds_key(problem, gains, dt, substeps)}.json"
    n_yd = sum(problem.defined_relative_degree()) + problem.p
    cached = read_cache_file(name)
    if cached is not None:
        try:
            folds = tuple(ca.Function.deserialize(text) for text in json.loads(cached))
            if [(f.name(), f.size_in(0), f.size_in(4)) for f in folds] == [
                    (f"arm_fold{size}", (problem.n, 1), (n_yd, size)) for size in (CHUNK, TAIL)]:
                return folds[0], folds[1]
        except (ValueError, TypeError, RuntimeError):
            pass                                  # not the two folds: rebuilt below
    step = arm_step_function(problem, gains, dt, substeps)
    built = (step.mapaccum(f"arm_fold{CHUNK}", CHUNK, {"base": _BASE}),
             step.mapaccum(f"arm_fold{TAIL}", TAIL))
    write_cache_file(name, json.dumps([f.serialize() for f in built]).encode())
    return built[0], built[1]


class ArmFolds:
    """The compiled folds of one aerial manipulator's loop bound to their padding buffers;
    :meth:`run` advances a whole run block by block."""

    def __init__(self, problem: ManipulatorProblem, gains: TrackingGains, dt: float,
                 substeps: int, n_rec: int) -> None:
        n_yd = sum(problem.defined_relative_degree()) + problem.p
        self.folds = {size: BoundFold(fn, size, problem.n, 0, n_yd, n_rec, np.zeros(0))
                      for size, fn in arm_folds(problem, gains, dt, substeps).items()}

    def run(self, xs: np.ndarray, recs: np.ndarray, times: np.ndarray, yd: np.ndarray,
            check: Callable[[np.ndarray, np.ndarray, int], bool]) -> None:
        """Fill ``xs[1:]`` (from ``xs[0]``) and ``recs`` for ``len(times)`` steps with the
        desired slots ``yd`` (one row per step); ``check(xs, recs, offset)`` sees each block
        and stops the run by returning True (:func:`ioext_pin.sim.fold.run_blocks`)."""
        run_blocks(self.folds, xs, recs, times, np.zeros((len(times), 0)), yd, check)

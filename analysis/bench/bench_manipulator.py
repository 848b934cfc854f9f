"""Benchmark: aerial manipulators beside the single-body Quad-IO (issue 26).

Prints per platform (process CPU time, best of ``--repeats``; the load average beside), the
single-body Quad-IO first, then the two example-robot-data manipulators:
- building the problem (multibody dynamics, the controller's model, Lie chains, Γ),
- Γ over ``--states`` envelope states with the CasADi virtual machine (``Function.map``), per
  state (the interpreted baseline),
- σ_min of Γ over 10^6 envelope states and on a 1000 x 1000 grid (the map: ``q_j1`` x ``q_j2``
  for a manipulator, ``phi`` x ``theta`` for Quad-IO) with the compiled batch kernel of
  :mod:`ioext_pin.gamma.batch` (``ioext map``'s path; issue 26's target for the 2-joint robot:
  <= 1 s),
- for the manipulators, one forward-dynamics evaluation of the symbolic ABA
  (:mod:`ioext_pin.platforms.multibody`, CasADi VM) beside Pinocchio's ``pin.aba``,
- a 40 s Scenario-1 closed loop at 1 kHz, noise free: Quad-IO's compiled fold (today's
  single-body figure), each manipulator's compiled loop (:mod:`ioext_pin.sim.manipulator_kernel`;
  issue 26's targets, one core, warm cache: <= 0.5 s for the 2-joint robot, <= 2 s for the
  5-joint one), its first run in the process (building the step function and loading the cached
  library included) and the best of the warm ones, and the Python baseline (``backend =
  "pinocchio"``: Pinocchio's plant stepped in Python) measured over ``--baseline-seconds`` and
  scaled to 40 s.

The kernels are compiled for ``$IOEXT_ISA`` (default: this CPU's instruction set; e.g.
``IOEXT_ISA=avx2``). The compile itself (cold cache) is not timed: run once to fill the cache.

Run: ``.venv/bin/python analysis/bench/bench_manipulator.py [--states N] [--repeats R]
[--baseline-seconds S]``.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")           # numpy/LAPACK on one core as well
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import casadi as ca
import numpy as np
import pinocchio as pin

from ioext_pin.engine.theorem import IOExtProblem
from ioext_pin.gamma.batch import batch_kernel
from ioext_pin.instruction_set import instruction_set
from ioext_pin.platforms.manipulator import load_manipulator
from ioext_pin.platforms.manipulator_problem import ManipulatorProblem
from ioext_pin.platforms.multibody import Multibody
from ioext_pin.platforms.quadrotor import load_problem
from ioext_pin.sim import simulate
from ioext_pin.sim.manipulator import ArmSimulation
from ioext_pin.sim.scenario import load_scenario
from ioext_pin.studies.setup import load_setup

URDF = Path(__file__).resolve().parents[2] / "urdf"
#: forward-dynamics calls timed per repeat
CALLS = 2000
#: states of the compiled Γ figures (issue 26: a 10^6-state map)
MAP_STATES = 10 ** 6
QUIET = ["noise=false", "ref_perturbation=false"]
#: the scenario settings each manipulator flies (its tracking set-up in the tests)
FLIGHTS = {"borinot_fa2_com": ("arm.line=[0.02, 0, 0.01]",),
           "hextilt_fa5_com": ("reference.amplitude=0.5", "initial.velocity=[0, 0.125, 0]")}


def best(fn: Callable[[], object], repeats: int) -> float:
    """Smallest process CPU time (s) of ``fn`` over ``repeats`` runs."""
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return min(times)


def gamma_figures(problem: IOExtProblem, x: str, y: str, repeats: int) -> str:
    """σ_min of Γ by the compiled batch kernel: 10^6 envelope states, a 1000 x 1000 grid."""
    kernel = batch_kernel(problem.Gamma_fn)
    lo, hi = problem.default_envelope.bounds(problem)
    X = lo + (hi - lo) * np.random.default_rng(0).uniform(size=(MAP_STATES, problem.n))
    t_states = best(lambda: kernel.sigma_min(X), repeats)
    names = problem.state_names
    ix, iy = names.index(x), names.index(y)
    grid = [np.linspace(lo[i], hi[i], 1000) if hi[i] > lo[i] else np.linspace(-1, 1, 1000)
            for i in (ix, iy)]
    x0 = problem.hover_trim_state() if hasattr(problem, "hover_trim_state") else (lo + hi) / 2
    t_grid = best(lambda: kernel.grid(x0, ix, grid[0], iy, grid[1], "sigma_min"), repeats)
    mode = kernel.isa.name if kernel.isa is not None else "CasADi VM (not compiled)"
    return (f"   Gamma sigma_min compiled ({mode}, {problem.p}x{problem.m}): 10^6 states "
            f"{t_states:.3f} s, map 1000x1000 {y} x {x} {t_grid:.3f} s")


def loop_figures(name: str, problem: ManipulatorProblem, repeats: int,
                 baseline_seconds: float) -> str:
    """A 40 s closed loop: compiled (first run in the process, best warm run) and the Python
    baseline scaled to 40 s."""
    sets = [f"platform={URDF / (name + '.toml')}", *QUIET, *FLIGHTS[name]]
    scenario = load_scenario("scenario1", sets)
    t0 = time.process_time()
    result = ArmSimulation(scenario, problem).run()
    first = time.process_time() - t0
    warm = best(lambda: ArmSimulation(scenario, problem).run(), repeats)
    slow = load_scenario("scenario1", sets + ["backend=pinocchio",
                                              f"duration={baseline_seconds:g}"])
    t_slow = best(lambda: ArmSimulation(slow, problem).run(), 1) * 40.0 / baseline_seconds
    return (f"   40 s loop compiled: first run {first:.3f} s, warm {warm:.3f} s "
            f"({1e6 * warm / scenario.steps:.1f} us/step, {result.status}); Python + "
            f"Pinocchio baseline {t_slow:.1f} s ({baseline_seconds:g} s run x "
            f"{40.0 / baseline_seconds:g}): x{t_slow / warm:.0f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=10_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--baseline-seconds", type=float, default=2.0)
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}; instruction set {instruction_set().name}; "
          f"{args.states} states (VM), best of {args.repeats}; CPU time")
    builders = {"quad_io (single body)": lambda: load_problem("quad_io"),
                "borinot_fa2_com": lambda: ManipulatorProblem(
                    load_manipulator(URDF / "borinot_fa2_com.toml")),
                "hextilt_fa5_com": lambda: ManipulatorProblem(
                    load_manipulator(URDF / "hextilt_fa5_com.toml"))}
    for name, build in builders.items():
        t_build = best(build, args.repeats)
        problem = build()
        lo, hi = problem.default_envelope.bounds(problem)
        X = lo[:, None] + (hi - lo)[:, None] * np.random.default_rng(0).uniform(
            size=(problem.n, args.states))
        mapped = problem.Gamma_fn.map(args.states)
        t_gamma = best(lambda f=mapped, X=X: f(X), args.repeats) / args.states
        print(f"{name:<24} n={problem.n:<3} p={problem.p}  build {t_build:.2f} s   "
              f"Gamma VM {1e6 * t_gamma:.1f} us/state")
        manipulator = isinstance(problem, ManipulatorProblem)
        print(gamma_figures(problem, *(("q_j1", "q_j2") if manipulator else ("phi", "theta")),
                            args.repeats))
        if not manipulator:
            setup = load_setup("scenario1", QUIET)
            simulate(setup)                                  # build, load, page in
            t_run = best(lambda s=setup: simulate(s), args.repeats)
            print(f"   40 s loop compiled (sim.fold, today's single body): {t_run:.3f} s")
            continue
        model = problem.manipulator.model
        mb = Multibody(model)
        R, nu = ca.SX.sym("R", 3, 3), ca.SX.sym("nu", 6)
        q, dq, u, w = (ca.SX.sym(s, k) for s, k in (("q", mb.nj), ("dq", mb.nj),
                                                   ("u", mb.nj), ("w", 6)))
        acc = mb.forward_dynamics(R, nu, q, dq, u, [False] * mb.nj, w)
        fd = ca.Function("fd", [R, nu, q, dq, u, w], [acc.base, acc.joints])
        data = model.createData()
        qq, vv = pin.neutral(model), np.full(model.nv, 0.1)
        t_fd = best(lambda f=fd, q0=qq, v0=vv: [
            f(np.eye(3), v0[:6], q0[7:], v0[6:], v0[6:], v0[:6]) for _ in range(CALLS)],
            args.repeats) / CALLS
        t_pin = best(lambda m=model, d=data, q0=qq, v0=vv: [
            pin.aba(m, d, q0, v0, v0) for _ in range(CALLS)], args.repeats) / CALLS
        print(f"   ABA: symbolic {1e6 * t_fd:.1f} us ({fd.n_instructions()} SX "
              f"instructions), pin.aba {1e6 * t_pin:.1f} us")
        print(loop_figures(name, problem, args.repeats, args.baseline_seconds))


if __name__ == "__main__":
    main()

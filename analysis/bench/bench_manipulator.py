"""Benchmark: aerial manipulators beside the single-body Quad-IO (issue 26).

Prints per platform (process CPU time, best of ``--repeats``; the load average beside):
- building the problem (multibody dynamics, the controller's model, Lie chains, Γ),
- Γ over ``--states`` envelope states with the CasADi virtual machine (``Function.map``), per
  state,
- for the manipulators, one forward-dynamics evaluation of the symbolic ABA
  (:mod:`ioext_pin.platforms.multibody`, CasADi VM) beside Pinocchio's ``pin.aba``.

No compiled closed loop or Γ map of a manipulator exists yet (issue 26's speed targets: a 40 s
compiled run of the 2-joint robot in 0.5 s, of the 5-joint one in 2 s; a 10^6-state map of the
2-joint robot in 1 s): these figures are the interpreted baseline they will be measured against.

Run: ``.venv/bin/python analysis/bench/bench_manipulator.py [--states N] [--repeats R]``.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

from ioext_pin.platforms.manipulator import load_manipulator
from ioext_pin.platforms.manipulator_problem import ManipulatorProblem
from ioext_pin.platforms.multibody import Multibody
from ioext_pin.platforms.quadrotor import load_problem

URDF = Path(__file__).resolve().parents[2] / "urdf"
#: forward-dynamics calls timed per repeat
CALLS = 2000


def best(fn: Callable[[], object], repeats: int) -> float:
    """Smallest process CPU time (s) of ``fn`` over ``repeats`` runs."""
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=10_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}; {args.states} states, best of {args.repeats}")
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
        line = (f"{name:<24} n={problem.n:<3} p={problem.p}  build {t_build:.2f} s   "
                f"Gamma {1e6 * t_gamma:.1f} us/state")
        if hasattr(problem, "manipulator"):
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
            line += (f"   ABA: symbolic {1e6 * t_fd:.1f} us ({fd.n_instructions()} SX "
                     f"instructions), pin.aba {1e6 * t_pin:.1f} us")
        print(line)


if __name__ == "__main__":
    main()

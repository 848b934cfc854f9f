"""Benchmark: ``check --prove`` (interval branch and bound) beside a 10^5-sample check.

For each platform (bundled quad_io, hexa_io, quad_io_single and the PVTOL example): the wall and
CPU time of the sampled check (:func:`ioext_pin.engine.theorem.check` with 10^5 samples, the
operating points included, no proof) and of the proof of Γ and of the internal A over the
default envelope (:func:`ioext_pin.engine.certify.certify`), with its status, bound, boxes and
depth; the CPU time of the body-frame rewriting (:func:`ioext_pin.engine.frame.reduce_frame`,
sympy, once per problem) is printed apart ("rewrite s"), like a cold compile. The proof's budget
per matrix (CPU seconds) is 10x the sampled check's CPU time, so that the two proofs together
stay within issue 22's ceiling of 20x, unless ``--budget`` is given; goals and ratios use CPU
time (the machine is shared). Problems are built and every CasADi Function used once first, so no
build or cold compile is timed. Goals (issue 22): Quad-IO proven in <= 2 s on one core, hexa_io
and quad_io_single in <= 5 s, never slower than 20x the sampled check.

Run: ``.venv/bin/python analysis/bench/bench_prove.py [--budget S] [--platforms a,b]``.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")

GOALS = {"quad_io": 2.0, "hexa_io": 5.0, "quad_io_single": 5.0}


def _timed(fn: Callable[[], T]) -> tuple[T, float, float]:
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=float, default=None,
                        help="proof budget per matrix in s (default 10x the sampled check: "
                             "20x for both)")
    parser.add_argument("--platforms", default="quad_io,hexa_io,quad_io_single,pvtol")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    from ioext_pin.engine.certify import certify
    from ioext_pin.engine.frame import reduce_frame
    from ioext_pin.engine.proof import ProofBudget
    from ioext_pin.engine.theorem import check
    from ioext_pin.platforms.model import bundled_platform
    from ioext_pin.platforms.pvtol import load_pvtol
    from ioext_pin.platforms.quadrotor import load_problem

    print(f"load average {os.getloadavg()[0]:.2f} (shared machine: wall times inflate, CPU "
          "times much less)")
    print(f"{'platform':<15} {'sampled 1e5 wall/CPU s':>22} {'rewrite s':>9} "
          f"{'proof wall s':>13} {'CPU s':>7} "
          f"{'x CPU':>9}  status (Gamma / A), bound, boxes, depth   goal")
    for name in args.platforms.split(","):
        problem = load_pvtol() if name == "pvtol" else load_problem(bundled_platform(name))
        check(problem, samples=100, seed=0, prove=False)   # warm: every Function built once
        _, sampled, sampled_cpu = _timed(lambda: check(problem, samples=100_000, seed=0,
                                                       prove=False))
        envelope = problem.default_envelope
        assert envelope is not None
        budget = ProofBudget(seconds=args.budget if args.budget is not None
                             else 10 * sampled_cpu)
        # the body-frame rewriting (sympy, once per problem, kept on it): timed apart
        _, _, rewrite_cpu = _timed(lambda: reduce_frame(problem))
        cert, wall, cpu = _timed(lambda: certify(problem, envelope, budget=budget,
                                                 use_cache=False))   # the proof, not the cache
        parts = []
        for mc in (cert.gamma, cert.internal):
            pr = mc.proof
            if pr is None:
                parts.append(f"{mc.status} (operating point)")
            else:
                bound = "-" if pr.bound is None else f"{pr.bound:.3g}"
                parts.append(f"{pr.status} {bound} {pr.boxes} boxes d{pr.depth}")
        goal = GOALS.get(name)
        met = cert.status == "proven" and cpu <= (goal or 0.0)
        goal_text = "-" if goal is None else f"<= {goal:g} CPU s: {'met' if met else 'NOT met'}"
        print(f"{name:<15} {sampled:>11.2f} / {sampled_cpu:>8.2f} {rewrite_cpu:>9.2f} "
              f"{wall:>13.2f} {cpu:>7.2f} {cpu / sampled_cpu:>9.1f}  {' / '.join(parts)}   "
              f"{goal_text}")


if __name__ == "__main__":
    main()

"""Benchmark: the interval evaluation behind the proofs (:class:`ioext_pin.engine.interval.
IntervalProgram`) beside CasADi's point evaluation of the same matrix.

For each platform: Γ and the internal A (the equilibrated Functions the proof bounds, plain
CasADi here) evaluated on 2048 random boxes of the default envelope (1 % of its width each, the
size of the proof's batches): CPU microseconds per box, and per point for CasADi's own mapped
evaluation at the boxes' centres (the baseline: what one sampled state costs). ``before`` is the
interval figure measured on the same machine before the product and quotient inclusions and
the outward rounding were rewritten (issue 28: the same bounds bit for bit, fewer numpy passes,
``nextafter`` by integer steps), where one was recorded. CPU time (the
machine is shared), best of ``--repeat``.

Run: ``.venv/bin/python analysis/bench/bench_interval.py [--platforms a,b] [--repeat R]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

#: us per box of the interval evaluation before issue 28's rewrite (stacked corner products
#: with NaN masks, ``numpy.nextafter``), measured by this script (AMD EPYC, AVX-512, shared)
BEFORE = {("quad_io", "Gamma"): 21.1, ("quad_io", "internal A"): 4.55,
          ("hextilt_fa5_com", "Gamma"): 234.0, ("hextilt_fa5_com", "internal A"): 6.85}


def _best(fn, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        c0 = time.process_time()
        fn()
        best = min(best, time.process_time() - c0)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--platforms", default="quad_io,hextilt_fa5_com")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    from ioext_pin.engine.interval import IntervalProgram
    from ioext_pin.platforms.manipulator_problem import load_any_problem

    n = 2048
    print(f"{'platform':<16} {'matrix':<10} {'instr':>7} {'interval us/box':>16} "
          f"{'before':>7} {'CasADi us/point':>16} {'ratio':>6}")
    for name in args.platforms.split(","):
        problem = load_any_problem(name)
        lo, hi = problem.default_envelope.bounds(problem)
        rng = np.random.default_rng(0)
        centre = lo + (hi - lo) * rng.random((n, lo.size))
        half = 0.005 * (hi - lo)
        for label, fn in (("Gamma", problem.Gamma_fn), ("internal A", problem.internal_A_fn)):
            program = IntervalProgram(fn)
            program.evaluate(centre - half, centre + half)
            interval = _best(lambda: program.evaluate(centre - half, centre + half), args.repeat)
            mapped = fn.map(n)
            point = _best(lambda: mapped(centre.T), args.repeat)
            before = BEFORE.get((name, label))
            print(f"{name:<16} {label:<10} {fn.n_instructions():>7} {1e6 * interval / n:>16.2f} "
                  f"{'-' if before is None else f'{before:.1f}':>7} {1e6 * point / n:>16.3f} "
                  f"{interval / point:>6.0f}")


if __name__ == "__main__":
    main()

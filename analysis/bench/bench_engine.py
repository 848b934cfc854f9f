"""Benchmark of the Theorem 1 engine on Quad-IO (figures quoted in issue 3's closing note).

Prints, after imports: the time to load the platform, build the problem (all symbolic work and
Functions) and check it over 2000 envelope samples (goal: build + check <= 1 s), and the cost of one
Gamma evaluation through the numpy-facing ``problem.Gamma(x)`` and the raw ``Gamma_fn(x)`` call,
plus the per-state cost of a mapped batch evaluation.

Run: ``python analysis/bench/bench_engine.py [--repeat N] [--samples N]``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from ioext_pin.engine.theorem import check
from ioext_pin.platforms.model import load_platform
from ioext_pin.platforms.quadrotor import build_problem


def _median_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(repeat: int = 5, samples: int = 2000) -> None:
    """Run the benchmark and print one line per figure."""
    rows = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        platform = load_platform()
        t1 = time.perf_counter()
        problem = build_problem(platform)
        t2 = time.perf_counter()
        report = check(problem, samples=samples, seed=0, prove=False)  # the proof: bench_prove
        t3 = time.perf_counter()
        assert report.status == "undecided"          # no failure on the samples
        rows.append((t1 - t0, t2 - t1, t3 - t2, t3 - t0))
    med = [statistics.median(col) for col in zip(*rows)]
    print(f"Quad-IO from scratch (median of {repeat}, {samples} samples):")
    print(f"  load platform      {med[0] * 1e3:8.1f} ms")
    print(f"  build problem      {med[1] * 1e3:8.1f} ms")
    print(f"  check              {med[2] * 1e3:8.1f} ms")
    print(f"  total              {med[3] * 1e3:8.1f} ms   (goal <= 1000 ms)")

    x = problem.default_envelope.sample(problem, 1, seed=1)[0]
    n_calls = 2000
    numpy_cost = _median_time(lambda: [problem.Gamma(x) for _ in range(n_calls)], 5) / n_calls
    raw_cost = _median_time(lambda: [problem.Gamma_fn(x) for _ in range(n_calls)], 5) / n_calls
    X = problem.default_envelope.sample(problem, 10_000, seed=2)
    batch = problem.Gamma_fn.map(X.shape[0])
    batch_cost = _median_time(lambda: np.asarray(batch(X.T)), 5) / X.shape[0]
    print("one Gamma evaluation (CasADi VM, SX):")
    print(f"  problem.Gamma(x) (numpy in/out)  {numpy_cost * 1e6:8.2f} us")
    print(f"  Gamma_fn(x) (raw call, DM out)   {raw_cost * 1e6:8.2f} us")
    print(f"  Gamma_fn.map(10000), per state   {batch_cost * 1e6:8.2f} us")
    print(f"  expression size: {problem.Gamma_fn.n_instructions()} instructions")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--samples", type=int, default=2000)
    args = parser.parse_args()
    main(args.repeat, args.samples)

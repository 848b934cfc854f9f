"""Simulator speed: one 40 s Scenario-1 run at 1 kHz per back-end, and a 100-run Monte-Carlo.

Targets (issue 5): compiled back-end <= 50 ms per run after the one-off (cached) compile,
pinocchio back-end <= 5 s per run, 100 Monte-Carlo runs <= 3 s on 2 cores.
Usage: python analysis/bench/bench_sim.py [--runs 100] [--workers 2] [--repeat 5]
"""

from __future__ import annotations

import argparse
import time

from ioext_pin.sim.montecarlo import LocalExecutor, run_study
from ioext_pin.sim.scenario import load_scenario
from ioext_pin.sim.simulate import prepare, simulate
from ioext_pin.sim.studies import monte_carlo_specs


def best_of(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    scenario = load_scenario("scenario1")
    start = time.perf_counter()
    prepare(scenario, "quad-io")
    print(f"build + compile (or load from cache): {time.perf_counter() - start:8.3f} s")
    t_compiled = best_of(lambda: simulate(scenario), args.repeat)
    print(f"compiled  40 s run at 1 kHz (best of {args.repeat}): {1e3 * t_compiled:8.1f} ms"
          f"   (target <= 50 ms)")
    slow = scenario.replace(backend="pinocchio")
    prepare(slow, "quad-io")
    t_pin = best_of(lambda: simulate(slow), 1)
    print(f"pinocchio 40 s run at 1 kHz:               {t_pin:8.2f} s    (target <= 5 s)")

    mc = scenario.replace(mass_mismatch=0.1, inertia_mismatch=0.3)
    specs = monte_carlo_specs(mc, args.runs, seed=0, controllers=("quad-io",))
    executor = LocalExecutor(args.workers)
    start = time.perf_counter()
    digests = run_study(specs, executor)
    t_mc = time.perf_counter() - start
    done = sum(d.status == "completed" for d in digests)
    print(f"Monte-Carlo {args.runs} runs on {args.workers} workers: {t_mc:8.2f} s    "
          f"(target <= 3 s; {done}/{args.runs} completed)")


if __name__ == "__main__":
    main()

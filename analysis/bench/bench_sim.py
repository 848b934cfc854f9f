"""Simulator speed: one 40 s Scenario-1 run at 1 kHz per back-end, and a 100-run Monte-Carlo.

Targets (issue 5): compiled back-end <= 50 ms per run after the one-off (cached) compile,
pinocchio back-end <= 5 s per run, 100 Monte-Carlo runs <= 3 s on 2 cores.
Wall-clock figures are only meaningful on an idle machine, so the load average is printed and
every figure comes with the CPU time it used (this process, plus the workers for Monte-Carlo).
Usage: python analysis/bench/bench_sim.py [--runs 100] [--workers 2] [--repeat 15] [--mc-repeat 3]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import time
from collections.abc import Callable

from ioext_pin.sim import Simulator, Workspace, simulate
from ioext_pin.studies.montecarlo import LocalExecutor, run_study
from ioext_pin.studies.paper import monte_carlo_specs
from ioext_pin.studies.setup import load_setup


def _cpu() -> float:
    """CPU seconds of this process and its reaped children (user + system)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def measure(fn: Callable[[], object], repeat: int) -> tuple[list[float], list[float]]:
    """Wall and CPU seconds of ``repeat`` calls of ``fn``."""
    wall, cpu = [], []
    for _ in range(repeat):
        c0, w0 = _cpu(), time.perf_counter()
        fn()
        wall.append(time.perf_counter() - w0)
        cpu.append(_cpu() - c0)
    return wall, cpu


def line(label: str, wall: list[float], cpu: list[float], scale: float, unit: str,
         target: str) -> str:
    return (f"{label:34s} wall best {scale * min(wall):8.2f} median "
            f"{scale * statistics.median(wall):8.2f} {unit}  cpu best {scale * min(cpu):8.2f} "
            f"{unit}   (target {target})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=15)
    parser.add_argument("--mc-repeat", type=int, default=3)
    args = parser.parse_args()

    print("load average (1, 5, 15 min): " + ", ".join(f"{v:.2f}" for v in os.getloadavg()))
    scenario = load_setup("scenario1")
    start = time.perf_counter()
    Simulator.for_scenario(scenario, "quad-io")
    print(f"build + compile (or load from cache): {time.perf_counter() - start:8.3f} s")
    simulate(scenario)                                           # first call: page-in, buffers
    wall, cpu = measure(lambda: simulate(scenario), args.repeat)
    print(line(f"compiled 40 s run ({args.repeat} runs)", wall, cpu, 1e3, "ms", "<= 50 ms"))
    simulator, workspace = Simulator.for_scenario(scenario, "quad-io"), Workspace()
    simulator.run(scenario, workspace=workspace)
    wall, cpu = measure(lambda: simulator.run(scenario, workspace=workspace), args.repeat)
    print(line("  same, one Workspace kept", wall, cpu, 1e3, "ms", "<= 50 ms"))
    slow = scenario.replace(backend="pinocchio")
    Simulator.for_scenario(slow, "quad-io")
    wall, cpu = measure(lambda: simulate(slow), 1)
    print(line("pinocchio 40 s run", wall, cpu, 1.0, "s ", "<= 5 s"))

    mc = scenario.replace(mass_mismatch=0.1, inertia_mismatch=0.3)
    specs = monte_carlo_specs(mc, args.runs, seed=0, controllers=("quad-io",))
    executor = LocalExecutor(args.workers)
    digests: list = []
    wall, cpu = measure(lambda: digests.extend(run_study(specs, executor)), args.mc_repeat)
    done = sum(d.status == "completed" for d in digests[-args.runs:])
    print(line(f"Monte-Carlo {args.runs} runs, {args.workers} workers", wall, cpu, 1.0, "s ",
               f"<= 3 s; {done}/{args.runs} completed"))
    print(f"  -> {1e3 * min(cpu) / args.runs:.1f} ms CPU per Monte-Carlo run")


if __name__ == "__main__":
    main()

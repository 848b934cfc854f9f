"""Monte-Carlo overhead: a 100-run Scenario 2 study through the local worker pool against the
same runs simulated one after another in this process.

Target (issue 28): the study costs at most 2 s CPU beyond the simulations' own time (the serial
runs' CPU), per-run overhead a few ms; the pool's digests are the serial ones, array for array
(the same code on the same machine: equal, not close). The 100 runs are ``ioext simulate
scenario2 --mc 50``'s: 50 seeds, Quad and Quad-IO each. CPU is this process plus its reaped
workers (``getrusage``), so the figures hold on a loaded machine; the load average is printed.
The last figure is the command itself (start-up, the runs archived, ``index.json``) beyond the
same simulations.
Usage: python analysis/bench/bench_montecarlo.py [--runs 100] [--workers 2] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ioext_pin.sim.scenario import load_scenario
from ioext_pin.sim.simulation import prepare_simulators
from ioext_pin.studies.montecarlo import LocalExecutor, RunDigest, run_digest, run_study
from ioext_pin.studies.paper import monte_carlo_specs

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_gamma import cli_runs  # noqa: E402  (one set of timing helpers)

#: issue 28's figures on a 2-core EPYC (Zen 3): 100 runs 10.4 s CPU, 85-89 ms per run beyond
#: the simulation, ~1 s to start each worker; the goal: <= 2 s CPU beyond the simulations
BASELINE_S, TARGET_S = 10.4, 2.0


def _cpu() -> float:
    """CPU seconds of this process and its reaped children (user + system)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def same(a: list[RunDigest], b: list[RunDigest]) -> bool:
    """Two studies' digests hold the same statuses, seeds and error arrays."""
    return len(a) == len(b) and all(
        (x.seed, x.controller, x.status, x.summary) == (y.seed, y.controller, y.status, y.summary)
        and np.array_equal(x.abs_error, y.abs_error, equal_nan=True)
        and np.array_equal(x.t, y.t) for x, y in zip(a, b))


def overhead_figures(runs: int, workers: int, repeat: int) -> dict[str, float]:
    """Medians (s CPU) of ``runs`` Scenario 2 runs one after another in this process, through
    the pool of ``workers``, and of ``ioext simulate scenario2 --mc runs/2``, each printed
    beside the target and the baseline."""
    print("load average (1, 5, 15 min): " + ", ".join(f"{v:.2f}" for v in os.getloadavg()))
    scenario = load_scenario("scenario2")
    specs = monte_carlo_specs(scenario, runs // 2, seed=0)
    prepare_simulators((s.scenario, s.controller) for s in specs)      # compiled or cached
    run_digest(specs[0]), run_digest(specs[1])                          # page-in, buffers
    serial_cpu, serial = [], []
    for _ in range(repeat):
        c0 = _cpu()
        serial = [run_digest(s) for s in specs]
        serial_cpu.append(_cpu() - c0)
    sims = statistics.median(serial_cpu)
    print(f"{len(specs)} runs in this process, one after another: {sims:7.2f} s CPU "
          f"({1e3 * sims / len(specs):.1f} ms per run: the simulations' own time)")
    pool_cpu, pool_wall, pooled = [], [], []
    for _ in range(repeat):
        c0, w0 = _cpu(), time.perf_counter()
        pooled = run_study(specs, LocalExecutor(workers))
        pool_wall.append(time.perf_counter() - w0)
        pool_cpu.append(_cpu() - c0)
    study = statistics.median(pool_cpu)
    beyond = study - sims
    print(f"{len(specs)} runs, {workers} workers: {study:7.2f} s CPU, "
          f"{statistics.median(pool_wall):6.2f} s wall (medians of {repeat})")
    print(f"  beyond the simulations: {beyond:6.2f} s CPU, {1e3 * beyond / len(specs):6.1f} ms "
          f"per run   (target <= {TARGET_S:g} s; baseline {BASELINE_S:g} s CPU in all)")
    identical = same(serial, pooled)
    print(f"  digests identical to the serial runs: {identical}")
    command_cpu = []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as out:
            command_cpu += cli_runs([sys.executable, "-m", "ioext_pin", "simulate", "scenario2",
                                     "--mc", str(runs // 2), "--seed", "0", "--jobs",
                                     str(workers), "--out", out, "--force"], 1)[1]
    command = statistics.median(command_cpu)
    print(f"ioext simulate scenario2 --mc {runs // 2}: {command:7.2f} s CPU, "
          f"{command - sims:6.2f} s beyond the simulations   (target <= {TARGET_S:g} s)")
    return {"runs": len(specs), "simulations_cpu_s": sims, "pool_cpu_s": study,
            "pool_beyond_cpu_s": beyond, "command_cpu_s": command,
            "command_beyond_cpu_s": command - sims, "digests_identical": identical}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=100, help="runs in all (even)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    overhead_figures(args.runs, args.workers, args.repeat)


if __name__ == "__main__":
    main()

"""Benchmark: PX4's controller inside the simulator (``[internal] kind = "px4"``).

Prints, beside the baselines, the time of one :class:`ioext_pin.px4.loop.Px4Loop` step at a
1 ms simulator step (every loop at PX4's default rates: 100 / 200 / 400 Hz) and the wall time
of Scenario 1 flown by PX4 alone (pinocchio back-end, step by step), best of ``--repeats``;
for the composite with PX4 inside (:mod:`ioext_pin.px4.composite`, issue 29 item 3): its build
(symbolic model and the engine's Lie chains) and one tick of its exact outer loop (Γ^-1 (w - l)
at a state, as ``analysis/px4_outer_loop.py`` computes every 4 ms).

Run: ``.venv/bin/python analysis/bench/bench_px4.py [--repeats R] [--duration S]``.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from ioext_pin.platforms.model import load_platform
from ioext_pin.px4.loop import Airframe, Px4Loop
from ioext_pin.px4.parameters import Px4Parameters
from ioext_pin.sim import load_scenario, simulate

BASELINE_STEP = "157 us per step (first version, AMD EPYC Zen 1, shared)"
BASELINE_FLIGHT = "40 s of Scenario 1 in 20-25 s wall (first version, shared 2 cores)"
BASELINE_BUILD = "0.04-0.06 s (first version, shared EPYC)"
BASELINE_TICK = "0.084 ms (first version, shared EPYC)"


def composite_times(calls: int = 2000) -> tuple[float, float]:
    """(s to build the composite problem, s per compensator evaluation at the hover trim)."""
    from ioext_pin.px4.composite import build_composite

    start = time.perf_counter()
    problem = build_composite(load_platform(None))
    build = time.perf_counter() - start
    x, w = problem.hover_trim_state(), np.ones(problem.p)
    problem.compensator_fn(x, w)
    start = time.perf_counter()
    for _ in range(calls):
        problem.compensator_fn(x, w)
    return build, (time.perf_counter() - start) / calls


def step_time(steps: int = 20000) -> float:
    """Seconds per :meth:`Px4Loop.step` at 1 ms, hovering with a 1 m/s north set-point."""
    platform = load_platform(load_scenario("scenario1", []).platform_path)
    loop = Px4Loop(Px4Parameters.defaults(), Airframe.from_platform(platform), (0, 4, 8, 12),
                   0.02)
    x = np.zeros(18)
    x[2], x[12] = 10.0, platform.mass * platform.gravity
    refs = np.zeros(15)
    refs[4] = 1.0
    start = time.perf_counter()
    for k in range(steps):
        loop.step(k * 1e-3, x, refs)
    return (time.perf_counter() - start) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration", type=float, default=40.0)
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}")
    best = min(step_time() for _ in range(args.repeats))
    print(f"Px4Loop.step          {best * 1e6:8.1f} us   (baseline {BASELINE_STEP})")
    times = [composite_times() for _ in range(args.repeats)]
    print(f"composite build       {min(t[0] for t in times):8.2f} s    (baseline {BASELINE_BUILD})")
    print(f"composite tick        {min(t[1] for t in times) * 1e3:8.3f} ms   "
          f"(baseline {BASELINE_TICK})")
    scenario = load_scenario("scenario1", ['internal.kind="px4"', "controller=quad",
                                           f"duration={args.duration:g}"])
    walls = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        run = simulate(scenario)
        walls.append(time.perf_counter() - start)
    print(f"Scenario 1, {args.duration:g} s   {min(walls):8.1f} s wall best, "
          f"{float(np.median(walls)):.1f} median ({run.status}; baseline {BASELINE_FLIGHT})")


if __name__ == "__main__":
    main()

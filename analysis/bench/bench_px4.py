"""Benchmark: PX4's controller inside the simulator (``[internal] kind = "px4"``).

Prints, beside the baselines, the time of one :class:`ioext_pin.px4.loop.Px4Loop` step at a
1 ms simulator step (every loop at PX4's default rates: 100 / 200 / 400 Hz) and the wall time
of Scenario 1 flown by PX4 alone (pinocchio back-end, step by step), best of ``--repeats``.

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

"""Benchmark: ``ioext demo`` (``make demo`` after the install) with an empty and a warm compile
cache.

Each cold run gets a fresh, empty ``IOEXT_CACHE`` in a temporary folder (every kernel is
compiled); the warm runs reuse the last cold run's cache. Prints, beside the baselines and the
goals of issue 15, the best and median wall and CPU time (user + sys of the demo and of every
process it waited for) over ``--repeats`` runs with the load average (the machine is shared:
wall times are inflated by other load, CPU times much less), the per-stage wall and CPU seconds
of the last cold and warm runs (``logs/stages.json``), the compiled libraries of the last cold
cache (count, sizes), and the simulation fold's compile and run time at each optimisation level
(the measurement behind :data:`ioext_pin.sim.fold.FOLD_OPT_LEVEL`).

Run: ``.venv/bin/python analysis/bench/bench_demo.py [--repeats R] [--jobs N] [--no-levels]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_gamma import cli_runs, cold_cli_runs, figure, load  # noqa: E402  (one set of timing helpers)

BASELINE_COLD = "~120 s (mount study 33 s, verify 26 s, Scenario 2 25 s)"   # issue 15
BASELINE_WARM = "~59 s"                                                     # issue 15
GOAL_COLD, GOAL_WARM = "<= 60 s on 2 cores", "<= 20 s"


def stage_table(out: Path) -> list[str]:
    """One line per stage of ``out/logs/stages.json``: start, wall and CPU seconds."""
    log = json.loads((out / "logs" / "stages.json").read_text())
    lines = [f"  {'stage':<12} {'start s':>8} {'wall s':>8} {'CPU s':>8}  (--jobs {log['jobs']},"
             f" demo {log['seconds']:.1f} s wall)"]
    for key, entry in sorted(log["stages"].items(), key=lambda kv: kv[1]["started"]):
        lines.append(f"  {key:<12} {entry['started']:>8.1f} {entry['seconds']:>8.1f} "
                     f"{entry['cpu_seconds']:>8.1f}")
    return lines


def library_table(cache: Path) -> list[str]:
    """The compiled libraries of a cache: count and size per kind (name prefix)."""
    kinds: dict[str, list[int]] = {}
    for so in cache.glob("*.so"):
        kinds.setdefault(so.name.rsplit("_", 1)[0], []).append(so.stat().st_size)
    return [f"  {kind}: {len(sizes)} libraries, {sum(sizes) / 1024:.0f} KB "
            f"({min(sizes) / 1024:.0f}-{max(sizes) / 1024:.0f} KB each)"
            for kind, sizes in sorted(kinds.items())]


def fold_levels(scenario: str = "scenario2", runs: int = 3) -> list[str]:
    """Compile time (gcc CPU) and run time (CPU, best of ``runs``) of the Quad-IO fold library
    of ``scenario`` at -O0..-O3, each in an empty cache."""
    from ioext_pin.sim import fold
    from ioext_pin.sim.simulation import Simulator, build_controller
    from ioext_pin.studies.setup import load_setup

    setup = load_setup(scenario)
    key = fold.FoldKey(build_controller("quad-io", setup), setup.plant_parameters.key,
                       setup.wall, setup.dt, setup.substeps)
    lines = []
    for level in (0, 1, 2, 3):
        with tempfile.TemporaryDirectory() as cache:
            os.environ["IOEXT_CACHE"] = cache
            fold._FOLDS.clear()
            old, fold.FOLD_OPT_LEVEL = fold.FOLD_OPT_LEVEL, level
            before = os.times()
            try:
                fold.compiled_folds([key])
            finally:
                fold.FOLD_OPT_LEVEL = old
            after = os.times()
            gcc = after.children_user + after.children_system - before.children_user \
                - before.children_system
            simulator = Simulator(key.controller, key.plant.params, key.wall, key.dt,
                                  key.substeps)
            best = float("inf")
            for seed in range(runs):
                c0 = time.process_time()
                simulator.run(setup, seed=seed, background=False)
                best = min(best, time.process_time() - c0)
            lines.append(f"  -O{level}: compile (gcc CPU) {gcc:.2f} s, one {setup.duration:g} s "
                         f"run ({setup.steps} steps x {setup.substeps} RK4 substeps) {best:.3f} s "
                         f"CPU = {best / setup.steps * 1e6:.2f} us/step"
                         + ("  <- FOLD_OPT_LEVEL" if level == fold.FOLD_OPT_LEVEL else ""))
    fold._FOLDS.clear()
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--jobs", type=int, default=None,
                        help="ioext demo --jobs (default: the demo's, the usable cores)")
    parser.add_argument("--no-levels", action="store_true",
                        help="skip the fold's optimisation-level measurement")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as root:
        out = Path(root) / "demo-output"
        cmd = [sys.executable, "-m", "ioext_pin", "demo", "--out", str(out)]
        cmd += [] if args.jobs is None else ["--jobs", str(args.jobs)]
        walls, cpus = cold_cli_runs(cmd, args.repeats, root)
        print(f"`ioext demo` cold (empty compile cache): {figure(walls, cpus, 1)}; "
              f"baseline {BASELINE_COLD}; goal {GOAL_COLD}")
        cold_stages = stage_table(out)
        libraries = library_table(Path(os.environ["IOEXT_CACHE"]))
        walls, cpus = cli_runs(cmd, args.repeats)           # the last cold cache, now warm
        print(f"`ioext demo` warm: {figure(walls, cpus, 1)}; baseline {BASELINE_WARM}; "
              f"goal {GOAL_WARM}")
        print("per stage, last cold run:")
        print("\n".join(cold_stages))
        print("per stage, last warm run:")
        print("\n".join(stage_table(out)))
        print("compiled libraries of the last cold run:")
        print("\n".join(libraries))
    if not args.no_levels:
        print(f"Scenario 2 Quad-IO simulation fold (CHUNK + TAIL in one library) per gcc "
              f"optimisation level ({load()}):")
        print("\n".join(fold_levels()))


if __name__ == "__main__":
    main()

"""Issue 28's Speed list in one run: every figure measured, beside its goal, in one table.

The figures come from the benchmarks beside this script (their functions, so each prints its
own lines as it goes):
- σ_min of Quad-IO's Γ per state, built for AVX2 (``IOEXT_ISA=avx2``) and for the detected
  instruction set, each against numpy's batched SVD of the same matrices in the same process
  (``bench_gamma.py --sigma-min-only``, one subprocess per instruction set; CPU medians, one
  core);
- ``ioext simulate scenario1`` at ``duration=400`` against ``duration=40`` (wall medians, warm)
  and the 40 s run end to end (``bench_outputs.py``);
- the default ``ioext map --mount`` from an empty compile cache (``bench_mount.py``'s command)
  and ``ioext demo --quick`` from an empty compile cache: each cold run gets a fresh temporary
  ``IOEXT_CACHE``, the configured one is restored after;
- a warm 1000² ``ioext map`` (start-up included) against numpy's SVD of 10^6 matrices, the one
  measured by the detected-ISA σ_min run (``bench_gamma.py``);
- the 100-run Monte Carlo of Scenario 2: CPU beyond the simulations' own time, through the
  worker pool and as ``ioext simulate scenario2 --mc 50`` (``bench_montecarlo.py``);
- with ``--with-suite``: the pytest step of ``make test`` (``-n 2 -m "not slow"``) from an
  empty compile cache, then warm on that cache (two suite runs: about an hour on a loaded
  2-core machine).

The warm figures use the configured compile cache (each benchmark runs its command once before
timing it). The table gives each figure measured, its goal and whether it is met, with the CPU
model (``/proc/cpuinfo``), the detected instruction set and the load average before and after;
the same as strict JSON in ``analysis/out/bench/speed_list.json`` (``--json FILE``), written
atomically. ``--quick`` runs every figure at small sizes (10^4 states, a 100² map, 2 s and 20 s
runs, 4 Monte-Carlo runs, one repeat) as a smoke run: its figures are not the list's, so
``met`` is ``null`` there.

Run: ``.venv/bin/python analysis/bench/speed_list.py [--quick] [--with-suite] [--json FILE]``
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))
from bench_gamma import cli_runs, cold_cli_runs, load, map_figures  # noqa: E402

DEFAULT_JSON = ROOT / "analysis" / "out" / "bench" / "speed_list.json"


@dataclass(frozen=True)
class Sizes:
    """How much each figure measures (the list's sizes, or ``--quick``'s)."""

    states: int = 1_000_000           # σ_min states; the map is its square root squared
    kernel_repeats: int = 5
    short: float = 40.0               # s simulated
    long: float = 400.0
    sim_repeats: int = 3
    cold_repeats: int = 3             # mount study cold runs (the demo: one)
    map_repeats: int = 3
    mc_runs: int = 100
    mc_repeats: int = 3

    @property
    def res(self) -> int:
        return math.isqrt(self.states)


QUICK = Sizes(states=10_000, kernel_repeats=1, short=2.0, long=20.0, sim_repeats=1,
              cold_repeats=1, map_repeats=1, mc_runs=4, mc_repeats=1)


@dataclass(frozen=True)
class Figure:
    """One row: ``measured`` (in ``unit``) against ``goal`` (``at_most``: measured <= goal,
    else >=); ``met`` is ``None`` when not judged (``--quick``'s sizes)."""

    figure: str
    measured: float
    unit: str
    goal: float
    at_most: bool
    met: bool | None
    detail: str


def row(figure: str, measured: float, unit: str, goal: float, detail: str, judged: bool,
        at_most: bool = True) -> Figure:
    """A :class:`Figure`, judged when ``judged``."""
    met = (measured <= goal if at_most else measured >= goal) if judged else None
    return Figure(figure, float(measured), unit, goal, at_most, met, detail)


@contextlib.contextmanager
def environment(**values: str | None) -> Iterator[None]:
    """``os.environ`` with ``values`` set (``None``: removed), restored after."""
    saved = {k: os.environ.get(k) for k in values}
    try:
        for key, value in values.items():
            os.environ.pop(key, None) if value is None else os.environ.__setitem__(key, value)
        yield
    finally:
        for key, value in saved.items():
            os.environ.pop(key, None) if value is None else os.environ.__setitem__(key, value)


def avx2_runs() -> bool:
    """True when this CPU runs kernels built for AVX2 (``IOEXT_ISA=avx2`` is accepted)."""
    from ioext_pin.errors import ConfigError
    from ioext_pin.instruction_set import instruction_set

    with environment(IOEXT_ISA="avx2"):
        try:
            return instruction_set().name == "avx2"
        except ConfigError:
            return False


def sigma_min_run(isa: str | None, sizes: Sizes) -> dict[str, float | int | str]:
    """``bench_gamma.py --sigma-min-only`` in a subprocess with ``IOEXT_ISA=isa`` (``None``:
    unset, the detected set): its figures (its lines go to the terminal)."""
    with tempfile.TemporaryDirectory() as tmp, environment(IOEXT_ISA=isa):
        found = Path(tmp) / "sigma_min.json"
        done = subprocess.run([sys.executable, str(HERE / "bench_gamma.py"), "--sigma-min-only",
                               "--states", str(sizes.states), "--repeats",
                               str(sizes.kernel_repeats), "--json", str(found)])
        if done.returncode != 0:
            sys.exit(f"bench_gamma.py --sigma-min-only (IOEXT_ISA={isa}) exited "
                     f"{done.returncode}")
        return json.loads(found.read_text())


def sigma_min_rows(sizes: Sizes, judged: bool) -> tuple[list[Figure], float]:
    """σ_min per state and its speed-up over numpy, for AVX2 (when this CPU runs it) and the
    detected set; also numpy's SVD wall seconds of the detected-set run (for the map)."""
    rows = []
    runs = [("avx2", "avx2")] if avx2_runs() else []
    for isa, label in runs + [(None, "detected")]:
        found = sigma_min_run(isa, sizes)
        ns = 1e9 * float(found["sigma_min_cpu_s"]) / sizes.states
        speedup = float(found["numpy_svd_cpu_s"]) / float(found["sigma_min_cpu_s"])
        name = f"{found['isa']} ({found['lanes']} lanes)" if label == "detected" else \
            f"AVX2 ({found['lanes']} lanes)"
        detail = (f"{sizes.states} states, CPU median of {sizes.kernel_repeats}; max rel. "
                  f"error vs numpy {float(found['max_relative_error']):.1e}")
        rows.append(row(f"σ_min per state, {name}", ns, "ns", 100.0, detail, judged))
        rows.append(row(f"σ_min vs numpy's batched SVD, {name}", speedup, "x", 30.0,
                        f"numpy {float(found['numpy_svd_cpu_s']):.3f} s CPU in the same run",
                        judged, at_most=False))
    return rows, float(found["numpy_svd_wall_s"])


def simulate_rows(sizes: Sizes, judged: bool) -> list[Figure]:
    """``ioext simulate scenario1``: the long run against the short one, and the short one."""
    from bench_outputs import duration_figures

    f = duration_figures(sizes.short, sizes.long, sizes.sim_repeats, compress=False)
    return [row(f"simulate scenario1 duration={sizes.long:g} vs {sizes.short:g}, wall",
                f["long_wall_s"] / f["short_wall_s"], "x", 2.0,
                f"CPU {f['long_cpu_s'] / f['short_cpu_s']:.2f}x; medians of "
                f"{sizes.sim_repeats}, warm", judged),
            row(f"simulate scenario1 duration={sizes.short:g} end to end, warm",
                f["short_wall_s"], "s wall", 1.5, f"CPU {f['short_cpu_s']:.2f} s", judged)]


def cold_rows(sizes: Sizes, judged: bool) -> list[Figure]:
    """The mount study and ``ioext demo --quick``, each from empty temporary caches."""
    from bench_mount import command

    rows = []
    with tempfile.TemporaryDirectory() as root, environment(IOEXT_CACHE=None):
        walls, cpus = cold_cli_runs(command(root), sizes.cold_repeats, root)
        print(f"mount study, empty cache: wall median {statistics.median(walls):.2f} s, CPU "
              f"{statistics.median(cpus):.2f} s ({load()})")
        rows.append(row("mount study (ioext map --mount), empty cache",
                        statistics.median(walls), "s wall", 5.0,
                        f"CPU {statistics.median(cpus):.2f} s; median of {len(walls)}", judged))
    with tempfile.TemporaryDirectory() as root, environment(IOEXT_CACHE=None):
        demo = [sys.executable, "-m", "ioext_pin", "demo", "--quick", "--no-progress",
                "--out", f"{root}/demo-output"]
        walls, cpus = cold_cli_runs(demo, 1, root)
        print(f"ioext demo --quick, empty cache: wall {walls[0]:.1f} s, CPU {cpus[0]:.1f} s "
              f"({load()})")
        rows.append(row("ioext demo --quick, empty cache", walls[0], "s wall", 60.0,
                        f"CPU {cpus[0]:.1f} s; one run", judged))
    return rows


def map_rows(sizes: Sizes, numpy_svd: float, judged: bool) -> list[Figure]:
    """A warm ``ioext map`` of ``res²`` points against numpy's SVD of as many matrices."""
    f = map_figures(sizes.res, sizes.map_repeats, numpy_svd)
    return [row(f"warm {sizes.res}² ioext map vs numpy's SVD", f["wall_s"] / numpy_svd, "x",
                0.4, f"map {f['wall_s']:.2f} s wall incl. start-up, numpy {numpy_svd:.2f} s "
                f"wall; median of {sizes.map_repeats}", judged)]


def montecarlo_rows(sizes: Sizes, judged: bool) -> list[Figure]:
    """The Monte Carlo's CPU beyond the simulations: the pool's and the command's."""
    from bench_montecarlo import overhead_figures

    f = overhead_figures(sizes.mc_runs, 2, sizes.mc_repeats)
    runs = int(f["runs"])
    sims = f"simulations {f['simulations_cpu_s']:.2f} s CPU"
    return [row(f"{runs}-run Monte Carlo of Scenario 2 (pool), CPU beyond the simulations",
                f["pool_beyond_cpu_s"], "s CPU", 2.0,
                f"{sims}; digests identical: {bool(f['digests_identical'])}", judged),
            row(f"ioext simulate scenario2 --mc {runs // 2}, CPU beyond the simulations",
                f["command_beyond_cpu_s"], "s CPU", 2.0, sims, judged)]


def suite_rows(judged: bool) -> list[Figure]:
    """``make test``'s pytest step from an empty cache, then warm on that cache."""
    cmd = [sys.executable, "-m", "pytest", "-n", "2", "-q", "-m", "not slow", "-p",
           "no:cacheprovider", str(ROOT / "tests")]
    with tempfile.TemporaryDirectory() as root, environment(IOEXT_CACHE=None):
        cold, cold_cpu = cold_cli_runs(cmd, 1, root)
        warm, warm_cpu = cli_runs(cmd, 1)
    print(f"make test (pytest step): cold {cold[0]:.0f} s wall, warm {warm[0]:.0f} s wall "
          f"({load()})")
    return [row("make test (pytest -n 2 -m 'not slow'), empty cache", cold[0], "s wall", 300.0,
                f"CPU {cold_cpu[0]:.0f} s", judged),
            row("make test (pytest -n 2 -m 'not slow'), warm", warm[0], "s wall", 120.0,
                f"CPU {warm_cpu[0]:.0f} s", judged)]


def table(rows: list[Figure]) -> list[str]:
    """The rows as aligned text: figure, measured, goal, met."""
    def shown(value: float) -> str:
        return f"{value:.3g}" if abs(value) < 1000 else f"{value:.0f}"

    cells = [(r.figure, f"{shown(r.measured)} {r.unit}",
              f"{'<=' if r.at_most else '>='} {shown(r.goal)} {r.unit}",
              "-" if r.met is None else ("yes" if r.met else "no"), r.detail) for r in rows]
    head = ("figure", "measured", "goal", "met", "detail")
    widths = [max(len(c[i]) for c in [head, *cells]) for i in range(4)]
    return ["  ".join(c[i].ljust(widths[i]) for i in range(4)) + "  " + c[4]
            for c in [head, *cells]]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="every figure at small sizes (a smoke run; not judged)")
    parser.add_argument("--with-suite", action="store_true",
                        help="also make test's pytest step, cold then warm (two suite runs)")
    parser.add_argument("--json", metavar="FILE", default=str(DEFAULT_JSON),
                        help=f"where the JSON goes (default {DEFAULT_JSON.relative_to(ROOT)})")
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

    from ioext_pin.export.cost import cpu_model
    from ioext_pin.instruction_set import detected_instruction_set
    from ioext_pin.outputs import strict_json_dumps, write_atomic

    sizes, judged = (QUICK, False) if args.quick else (Sizes(), True)
    before, w0 = os.getloadavg(), time.perf_counter()
    cpu, isa = cpu_model(), detected_instruction_set().name
    print(f"Speed list (issue 28){' --quick' if args.quick else ''}: {cpu}, {os.cpu_count()} "
          f"cores, {isa} detected; {load()}")
    sections = 6 if args.with_suite else 5

    def section(k: int, name: str) -> None:
        print(f"\n[{k}/{sections}] {name}", flush=True)

    section(1, "σ_min per state, AVX2 and detected, vs numpy")
    rows, numpy_svd = sigma_min_rows(sizes, judged)
    section(2, "simulate: long vs short run, the short one end to end")
    rows += simulate_rows(sizes, judged)
    section(3, "cold start: mount study and demo --quick from empty caches")
    rows += cold_rows(sizes, judged)
    section(4, "warm map vs numpy's SVD")
    rows += map_rows(sizes, numpy_svd, judged)
    section(5, "Monte Carlo of Scenario 2 beyond the simulations")
    rows += montecarlo_rows(sizes, judged)
    if args.with_suite:
        section(6, "make test, cold then warm")
        rows += suite_rows(judged)
    after = os.getloadavg()
    lines = table(rows)
    print(f"\nSpeed list: {cpu}; {isa} detected; load average before "
          f"{before[0]:.2f} {before[1]:.2f} {before[2]:.2f}, after {after[0]:.2f} "
          f"{after[1]:.2f} {after[2]:.2f}; {time.perf_counter() - w0:.0f} s"
          + ("; --quick: small sizes, not judged" if args.quick else ""))
    print("\n".join(lines))
    report = {"cpu": cpu, "cores": os.cpu_count(), "isa_detected": isa,
              "isa_override": os.environ.get("IOEXT_ISA") or None, "quick": args.quick,
              "load_before": list(before), "load_after": list(after),
              "seconds": time.perf_counter() - w0, "sizes": asdict(sizes),
              "figures": [asdict(r) for r in rows]}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    write_atomic(args.json, strict_json_dumps(report, indent=1) + "\n")
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()

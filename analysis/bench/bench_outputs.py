"""Benchmark: what a long run costs beyond its simulation (figure, run file), warm cache.

Prints the wall and CPU seconds (the child's user + sys) of ``ioext simulate scenario1 --set
duration=D`` for a short and a long duration, their ratio (issue 28's goals: <= 2 for 400 s vs
40 s, the 40 s run <= 1.5 s warm; baselines: ~9x when the figure searched a legend place over
every sample and the NPZ was deflated, 2.2x with the NPZ written uncompressed after the run,
before it was streamed while the run proceeds; 1.65x CPU with the figure decimated after the
run, before its columns were gathered while the run proceeds), the same with ``--compress``,
and the load average (wall figures only mean something on an idle machine).

Run: ``.venv/bin/python analysis/bench/bench_outputs.py [--short 40] [--long 400] [--repeats 3]``
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

BASELINE_RATIO = ("~9x (issue 28: 100 s run 36.7 s wall, of which plot 20.9 s, NPZ 10.3 s); "
                  "2.16x wall, 2.04x CPU with the NPZ written after the run (0.91 s / 1.95 s); "
                  "1.65x CPU with the figure decimated after the run (0.91 s / 1.49 s)")
BASELINE_SHORT = "0.91 s wall, 1.01 s CPU before the run file was streamed"


def run(duration: float, extra: list[str], out: str) -> tuple[float, float]:
    """Wall and CPU seconds of one ``ioext simulate`` run of ``duration`` s."""
    cmd = [sys.executable, "-m", "ioext_pin", "simulate", "scenario1", "--set",
           f"duration={duration:g}", "--force", "--out", out, *extra]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    w0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - w0
    if done.returncode != 0:
        tail = (done.stdout + done.stderr).strip().splitlines()[-15:]
        sys.exit(f"{' '.join(cmd)} exited {done.returncode}:\n" + "\n".join(tail))
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime


def duration_figures(short: float, long: float, repeats: int,
                     compress: bool = True) -> dict[str, float]:
    """Medians (s) over ``repeats`` warm runs of the ``short`` and the ``long`` run (and the
    long one with ``--compress`` when ``compress``), each printed with its best and the load
    average, then their ratios beside the goals and baselines."""
    with tempfile.TemporaryDirectory() as out:
        run(short, [], out)                                      # the kernels compiled once
        medians = {}
        cases = [("short", short, []), ("long", long, [])]
        cases += [("long --compress", long, ["--compress"])] if compress else []
        for label, duration, extra in cases:
            runs = [run(duration, extra, out) for _ in range(repeats)]
            walls, cpus = zip(*runs)
            medians[label] = statistics.median(walls), statistics.median(cpus)
            load = "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
            print(f"ioext simulate scenario1 --set duration={duration:g} {' '.join(extra)}: "
                  f"wall best {min(walls):.2f} s, median {medians[label][0]:.2f} s; CPU best "
                  f"{min(cpus):.2f} s, median {medians[label][1]:.2f} s ({len(runs)} runs; "
                  f"{load})")
    (ws, cs), (wl, cl) = medians["short"], medians["long"]
    print(f"{long:g} s vs {short:g} s (medians): wall {wl / ws:.2f}x, CPU "
          f"{cl / cs:.2f}x; goal <= 2x; baseline {BASELINE_RATIO}")
    print(f"{short:g} s run end to end (median): wall {ws:.2f} s, CPU {cs:.2f} s; goal "
          f"<= 1.5 s warm; baseline {BASELINE_SHORT}")
    return {"short_wall_s": ws, "short_cpu_s": cs, "long_wall_s": wl, "long_cpu_s": cl}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--short", type=float, default=40.0)
    parser.add_argument("--long", type=float, default=400.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    duration_figures(args.short, args.long, args.repeats)


if __name__ == "__main__":
    main()

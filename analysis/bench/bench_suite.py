"""Benchmark: ``make test`` as a fresh clone and a second run see it: the checks (ruff,
import-linter, mypy) and the suite (``pytest -n 2 -q -m "not slow"``), empty and warm caches.

Each cold run gets a fresh, empty ``IOEXT_CACHE`` (every compiled kernel of the suite is built,
as on a fresh machine) and mypy an empty ``--cache-dir``; the warm runs reuse the last cold run's
caches (a second ``make test`` on the same machine). Prints, beside the goal of issue 28 (<= 5
min cold, <= 2 min warm on 2 cores) and the baseline measured at the start of that work, the
best and median wall and CPU time (user + sys of the processes and their children) over
``--repeats`` runs, the number of tests and the load average, and for the cold runs the CPU
time spent in the C compiler (``CC`` is a small shell wrapper that records the user + sys time
of each compiler run; the cache keys then name the wrapper, so the warm runs use it too). On a
shared machine the CPU figures are the comparable ones (the wall time grows with the load).
Run from the repository root (the suite is the source tree's ``tests/``); a failing check or
suite is an error.

Run: ``.venv/bin/python analysis/bench/bench_suite.py [--repeats R]`` (default 2 runs of each:
one run takes about two minutes on a quiet machine, so ``make bench`` stays under half an
hour).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_gamma import cli_runs, cold_cli_runs, figure  # noqa: E402  (one set of timing helpers)

BASELINE = ("pytest 1524 tests warm: 158 s wall on a quiet machine; 262 s wall, 320 s CPU at "
            "load ~3.3 (before issue 28's suite work); 722 s wall cold (issue 28)")
GOAL = "<= 5 min wall cold, <= 2 min warm on 2 cores (issue 28)"
ROOT = Path(__file__).resolve().parents[2]


def test_count() -> int:
    """Number of tests ``make test`` runs (the slow ones deselected)."""
    out = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-m",
                          "not slow"], cwd=ROOT, check=True, capture_output=True, text=True).stdout
    found = re.search(r"(\d+)(?:/\d+)? tests? collected", out)
    return int(found.group(1)) if found else -1


#: ``CC`` for the suite: the real compiler, then the shell's ``times`` (its own, then its
#: children's user and sys time: the compiler's) appended to the log
WRAPPER = """#!/bin/sh
"{real}" "$@"
status=$?
times >> "{log}"
exit $status
"""


def compiler_seconds(log: Path) -> tuple[float, int]:
    """Total user + sys seconds and count of the compiler runs recorded in ``log``."""
    total, runs = 0.0, 0
    lines = log.read_text().splitlines() if log.exists() else []
    for line in lines[1::2]:               # "0m1.234s 0m0.056s": the children's user, sys
        for field in line.split():
            minutes, _, seconds = field.rstrip("s").partition("m")
            total += 60.0 * float(minutes) + float(seconds)
        runs += 1
    return total, runs


def check_commands(mypy_cache: str) -> list[str]:
    """``make test``'s three checks as one shell command (each must pass), mypy's cache in
    ``mypy_cache``."""
    bin_dir = Path(sys.executable).parent
    return ["sh", "-c", f'cd "{ROOT}" && "{bin_dir}/ruff" check ioext_pin tests analysis docs && '
            f'"{bin_dir}/lint-imports" --no-cache && "{bin_dir}/mypy" --cache-dir "{mypy_cache}"']


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    cmd = [sys.executable, "-m", "pytest", "-n", "2", "-q", "-m", "not slow", "-p",
           "no:cacheprovider", str(ROOT / "tests")]
    print(f"`make test`: {test_count()} tests; goal {GOAL}; baseline {BASELINE}")
    with tempfile.TemporaryDirectory() as root:
        checks = check_commands(f"{root}/mypy-cache")
        walls, cpus = cli_runs(checks, 1)
        print(f"ruff, lint-imports, mypy, empty mypy cache: {figure(walls, cpus, 1)}")
        walls, cpus = cli_runs(checks, args.repeats)
        print(f"the same, warm mypy cache: {figure(walls, cpus, 1)}")
        real = shutil.which(os.environ.get("CC", "gcc")) or "gcc"
        log = Path(root) / "compiler-times.txt"
        wrapper = Path(root) / "cc"
        wrapper.write_text(WRAPPER.format(real=real, log=log))
        wrapper.chmod(0o755)
        os.environ["CC"] = str(wrapper)
        walls, cpus, compiles = [], [], []
        for k in range(args.repeats):
            log.unlink(missing_ok=True)
            wall, cpu = cold_cli_runs(cmd, 1, f"{root}/run{k}")
            walls += wall
            cpus += cpu
            compiles.append(compiler_seconds(log))
        print(f"`make test` suite, empty compile cache: {figure(walls, cpus, 1)}")
        seconds = [c for c, _ in compiles]
        print(f"  of which the C compiler ({real}): best {min(seconds):.1f} s, median "
              f"{statistics.median(seconds):.1f} s CPU in {compiles[-1][1]} runs")
        walls, cpus = cli_runs(cmd, args.repeats)
        print(f"`make test` suite, warm compile cache: {figure(walls, cpus, 1)}")


if __name__ == "__main__":
    main()

"""Benchmark: the test suite as ``make test`` runs it (``pytest -n 2 -q``), empty and warm compile cache.

Each cold run gets a fresh, empty ``IOEXT_CACHE`` (every compiled kernel of the suite is built,
as on a fresh machine); the warm runs reuse the last cold run's cache (a second ``make test`` on
the same machine). Prints, beside the goal of issue 15 (<= 90 s on 2 cores) and the baseline
measured at the start of that work, the best and median wall and CPU time (user + sys of pytest
and its workers) over ``--repeats`` runs, the number of tests and the load average. Run from the
repository root (the suite is the source tree's ``tests/``); a failing suite is an error.

Run: ``.venv/bin/python analysis/bench/bench_suite.py [--repeats R]`` (default 2 runs of each:
one run takes about two minutes, so ``make bench`` stays under half an hour).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_gamma import cli_runs, cold_cli_runs, figure  # noqa: E402  (one set of timing helpers)

BASELINE = "128 s wall, 224 s CPU warm (681 tests, quiet machine, before issue 15's suite work)"
GOAL = "<= 90 s on 2 cores"
ROOT = Path(__file__).resolve().parents[2]


def test_count() -> int:
    """Number of tests ``make test`` collects."""
    out = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q"], cwd=ROOT,
                         check=True, capture_output=True, text=True).stdout
    found = re.search(r"(\d+) tests? collected", out)
    return int(found.group(1)) if found else -1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    cmd = [sys.executable, "-m", "pytest", "-n", "2", "-q", "-p", "no:cacheprovider",
           str(ROOT / "tests")]
    print(f"test suite: {test_count()} tests; goal {GOAL}; baseline {BASELINE}")
    with tempfile.TemporaryDirectory() as root:
        walls, cpus = cold_cli_runs(cmd, args.repeats, root)
        print(f"`make test` suite, empty compile cache: {figure(walls, cpus, 1)}")
        walls, cpus = cli_runs(cmd, args.repeats)
        print(f"`make test` suite, warm compile cache: {figure(walls, cpus, 1)}")


if __name__ == "__main__":
    main()

"""Benchmark: the default ``ioext map --mount`` cold (empty compile cache) and warm.

Each cold run gets a fresh ``IOEXT_CACHE`` (so it compiles the one batch kernel of the mounted Γ
and derives nothing from earlier runs); warm runs reuse one cache. Prints best and median wall
and CPU (user + sys of the child) over ``--repeats`` runs with the load average, beside the
baseline from issue 15.

Run: ``.venv/bin/python analysis/bench/bench_mount.py [--repeats R]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_gamma import cli_runs, cold_cli_runs, figure  # noqa: E402  (one set of timing helpers)

BASELINE = "~33 s cold (issue 15); 5.5-7.2 s at --res 41 after the engine generalization"


def command(root: str) -> list[str]:
    """The default ``ioext map --mount``, writing into ``root/out`` (replaced by every run)."""
    return [sys.executable, "-m", "ioext_pin", "map", "--mount", "--out", f"{root}/out", "--force"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as root:
        cmd = command(root)
        walls, cpus = cold_cli_runs(cmd, args.repeats, root)
        print(f"`ioext map --mount` (default: 121x121 mountings x 256 envelope states + the "
              f"worst-case searches) cold: {figure(walls, cpus, 2)}; baseline {BASELINE}")
        walls, cpus = cli_runs(cmd, args.repeats)           # the last cold cache, now warm
        print(f"same, warm cache: {figure(walls, cpus, 2)}")


if __name__ == "__main__":
    main()

"""Benchmark: the figures of ``ioext verify --quick``
(:func:`ioext_pin.linear.plots.write_figures`).

Runs the quick verification once in-process, then times ``write_figures`` (all six PNGs): its
first call (what ``ioext verify`` pays: matplotlib's import and font set-up included), then it and
each figure on its own over ``--repeats`` runs, and the whole ``ioext verify --quick`` command as a
subprocess (``--cli-repeats`` runs; 0 skips it). Prints best and median wall and CPU seconds with
the load average (the machine is shared: CPU times are the ones to compare) and the PNG sizes.

Run: ``.venv/bin/python analysis/bench/bench_verify_figures.py [--repeats R] [--cli-repeats R]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_gamma import cli_runs, figure, timed  # noqa: E402  (one set of timing helpers)

BASELINE = "write_figures ~4.3 s CPU of ~6 s for verify --quick"   # issue 15


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--cli-repeats", type=int, default=5)
    args = parser.parse_args()

    from ioext_pin.linear import plots
    from ioext_pin.linear.verification import verify

    _, arrays = verify(quick=True)
    print(f"baseline (issue 15): {BASELINE}")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        walls, cpus, _ = timed(1, lambda: plots.write_figures(arrays, out))
        print(f"write_figures, first call (imports matplotlib, fonts): {figure(walls, cpus)}")
        walls, cpus, _ = timed(args.repeats, lambda: plots.write_figures(arrays, out))
        print(f"write_figures (6 PNGs): {figure(walls, cpus)}")
        for name in plots.FIGURES:
            print(f"  {name:<24} {(out / name).stat().st_size / 1024:6.0f} KB")
        for name in plots.FIGURES:
            walls, cpus, _ = timed(args.repeats,
                                   lambda: plots.write_figure(name, arrays, out))
            print(f"  {name:<24} {figure(walls, cpus)}")
        if args.cli_repeats:
            cmd = [sys.executable, "-m", "ioext_pin.cli", "verify", "--quick", "--out",
                   str(out / "cli"), "--force"]
            walls, cpus = cli_runs(cmd, args.cli_repeats)
            print(f"ioext verify --quick: {figure(walls, cpus, digits=2)}")


if __name__ == "__main__":
    main()

"""Benchmark of the exported exact outer loop over PX4 (``ioext export --target px4``, issue 29
item 5): cost of one ``ioext_px4_step`` beside the Python loop's tick.

Exports the bundled Quad-IO with ``--outer-loop exact`` (``--duration`` s of Scenario 1 and 2 s of
Scenario 2 as test data) into a temporary folder and prints:

- the C step: ``ioext_px4_test``'s mean per ``ioext_px4_step`` over the records
  (``clock_gettime`` around each call; best of ``--repeats`` runs) and its agreement in digits;
- the Python loop: one :meth:`ioext_pin.px4.outer_loop.Px4OuterLoop.tick` (CasADi's virtual
  machine and NumPy), best of ``--repeats`` over 500 ticks at hover;
- the operation count of the generated tick and its flop bound (:mod:`ioext_pin.export.cost`).

Run: ``python analysis/bench/bench_px4_export.py [--repeats R] [--duration S]``.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from ioext_pin.cli import main as cli
from ioext_pin.export.cost import clock_hz, flop_bound_ns, operation_counts
from ioext_pin.export.px4_exact import exact_loop
from ioext_pin.platforms.model import load_platform
from ioext_pin.px4.composite import build_composite
from ioext_pin.px4.outer_loop import Px4OuterLoop

BASELINE_C = "16.6 us per step (first version, -O2, AMD EPYC shared by 6 sessions)"
BASELINE_PYTHON = "0.5-0.9 ms per tick (first version, same machine)"


def python_tick(ticks: int = 500) -> float:
    """Seconds per :meth:`Px4OuterLoop.tick` at hover (zero desired slots)."""
    composite = build_composite(load_platform(None))
    x = np.zeros(18)
    x[2], x[12] = 10.0, composite.hover_trim_state()[12]
    loop = Px4OuterLoop(composite, x, 0.004, 6.0, 4)
    yd = np.zeros(sum(r + 1 for r in composite.defined_relative_degree()))
    start = time.perf_counter()
    for _ in range(ticks):
        loop.tick(x, yd)
    return (time.perf_counter() - start) / ticks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration", type=float, default=4.0)
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "export"
        assert cli(["export", "--target", "px4", "--out", str(out), "--duration",
                    f"{args.duration:g}", "--bench-calls", "0", "--samples", "50"]) == 0
        runs = []
        for _ in range(args.repeats):
            text = subprocess.run([str(out / "ioext_px4_test"), str(out / "px4_vectors.bin")],
                                  capture_output=True, text=True, check=True).stdout
            match = re.search(r"([\d.]+) digits.*?([\d.]+) us per ioext_px4_step", text)
            assert match, text
            runs.append((float(match.group(2)), float(match.group(1))))
    best = min(r[0] for r in runs)
    print(f"ioext_px4_step (C)      {best:8.2f} us   ({runs[0][1]:.1f} digits; baseline "
          f"{BASELINE_C})")
    tick = min(python_tick() for _ in range(args.repeats))
    print(f"Px4OuterLoop.tick (Py)  {tick * 1e3:8.3f} ms   (baseline {BASELINE_PYTHON}); "
          f"C is {tick * 1e6 / best:.0f}x faster")
    ops = operation_counts(exact_loop(build_composite(load_platform(None)), 0.004, 6.0).tick)
    bound = flop_bound_ns(ops["flops"], clock_hz())
    print(f"generated tick          {ops['flops']} flops in {ops['instructions']} instructions"
          + (f"; flop bound {bound / 1000:.2f} us ({best * 1000 / bound:.1f}x)" if bound else ""))


if __name__ == "__main__":
    main()

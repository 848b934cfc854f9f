"""Benchmark of the exported outer loop (issue 16): cost of one ``ioext_step`` call.

Exports the bundled Quad-IO (with and without integral action) into a temporary folder, then
prints, per variant:

- the exported step measured in C (``make bench``: ``clock_gettime`` around each of N calls
  cycling through the valid Scenario 1 records; median, 99th percentile, the mean of a loop
  without timers);
- the in-process compiled law in the same run: :func:`ioext_pin.codegen.compile_function` of
  the same Function, called through ``Function.buffer`` from Python (``perf_counter_ns`` around
  each call: the Python call overhead is included, the step's bookkeeping -- validity test,
  safe command, integral update -- is not);
- the operation count of the generated function and the flop bound
  ``flops / (2 f_clock)`` (:mod:`ioext_pin.export.cost`), and how far the median is from it.

Goal: <= 2 us per call. Run: ``python analysis/bench/bench_export.py [--calls N]``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from ioext_pin.codegen import compile_function
from ioext_pin.export.cost import clock_hz, cpu_model, flop_bound_ns, operation_counts, run_bench
from ioext_pin.export.gains import export_gains
from ioext_pin.export.library import export_library
from ioext_pin.export.outer_loop import OuterLoop, outer_loop
from ioext_pin.export.vectors import read_vectors
from ioext_pin.platforms.quadrotor import load_problem


def in_process_times(law: OuterLoop, directory: Path, calls: int) -> np.ndarray:
    """Per-call times (ns) of the compiled Function through ``Function.buffer``."""
    vectors = read_vectors(directory / "vectors.bin")
    valid = np.flatnonzero(vectors.status == 0)
    X, YD = vectors.inputs.x[valid], vectors.inputs.yd[valid]
    compiled = compile_function(law.function)
    buf, trigger = compiled.buffer()
    x, yd, zeta = np.zeros(X.shape[1]), np.zeros(YD.shape[1]), np.zeros(law.sizes["n_zeta"])
    outs = [np.zeros(compiled.nnz_out(i)) for i in range(compiled.n_out())]
    for i, arr in enumerate((x, yd, zeta)):
        buf.set_arg(i, memoryview(arr))
    for i, arr in enumerate(outs):
        buf.set_res(i, memoryview(arr))
    times = np.empty(calls)
    clock = time.perf_counter_ns
    n = len(valid)
    for k in range(calls):
        x[:] = X[k % n]
        yd[:] = YD[k % n]
        t0 = clock()
        trigger()
        times[k] = clock() - t0
    return times


def main(calls: int = 1_000_000) -> None:
    """Run the benchmark and print one block per variant."""
    problem = load_problem()
    clock = clock_hz()
    print("load average (1, 5, 15 min): " + ", ".join(f"{v:.2f}" for v in os.getloadavg()))
    print(f"CPU: {cpu_model()}, clock {clock / 1e9 if clock else float('nan'):.2f} GHz; "
          f"{calls} calls per figure")
    for integral in (False, True):
        law = outer_loop(problem, export_gains(problem, None, integral=integral))
        with tempfile.TemporaryDirectory(prefix="ioext-bench-") as tmp:
            directory = Path(tmp)
            export_library(law, directory, "bundled", duration=5.0, bench_calls=0)
            c = run_bench(directory, calls)
            py = in_process_times(law, directory, calls)
        ops = operation_counts(law.function)
        bound = flop_bound_ns(ops["flops"], clock)
        print(f"Quad-IO outer loop{' with integral action' if integral else ''}:")
        print(f"  exported ioext_step (C)      median {c['median_ns'] / 1e3:6.3f} us, "
              f"p99 {c['p99_ns'] / 1e3:6.3f} us, loop mean (best of 5) "
              f"{c['batch_mean_ns'] / 1e3:6.3f} us, context {c['ctx_bytes']} bytes "
              f"(timer {c['timer_ns']:.0f} ns)")
        print(f"  in-process compiled (buffer) median {np.median(py) / 1e3:6.3f} us, "
              f"p99 {np.percentile(py, 99) / 1e3:6.3f} us (Python call included)")
        print(f"  operations                   {ops['flops']} flops ({ops['add']} add, "
              f"{ops['mul']} mul, {ops['div']} div, {ops['transcendental']} transcendental), "
              f"{ops['other']} other, {ops['instructions']} instructions")
        if bound:
            print(f"  flop bound (2 ops/cycle)     {bound / 1e3:6.3f} us -> median is "
                  f"{c['median_ns'] / bound:.2f}x the bound; goal 2 us: "
                  f"{'met' if c['median_ns'] <= 2000 else 'NOT met'}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=1_000_000, help="calls per figure")
    main(parser.parse_args().calls)

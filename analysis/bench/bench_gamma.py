"""Benchmark: sigma_min of Quad-IO's Γ over 10^6 envelope states, compiled vs numpy vs the VM.

Prints (one core; CPU time = process time, robust to other load on the machine):
- the compiled batch kernel (generated SIMD C: Γ + one-sided Jacobi SVD) on 10^6 states,
- the same Γ matrices through ``numpy.linalg.svd`` on a stacked (10^6, 6, 6) array,
- the CasADi virtual machine (``Function.map`` + ``buffer``) on 10^5 states, scaled,
- a 1000x1000 grid map in the kernel, and ``ioext map ... --res 1000`` wall time.

Run: ``.venv/bin/python analysis/bench/bench_gamma.py [--states N]``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
import warnings

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")           # numpy/LAPACK on one core as well
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def best_of(repeats: int, fn) -> tuple[float, float, object]:
    """(best wall s, best CPU s, last result) over ``repeats`` runs."""
    walls, cpus, out = [], [], None
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return min(walls), min(cpus), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=1_000_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    from ioext_pin.gamma.batch import BatchKernel, batch_kernel
    from ioext_pin.codegen import CodegenWarning
    from ioext_pin.platforms.quadrotor import load_problem

    problem = load_problem()
    X = problem.default_envelope.sample(problem, args.states, args.seed)
    print(f"Quad-IO Gamma: {problem.Gamma_fn.n_instructions()} SX instructions; "
          f"{args.states} envelope states (seed {args.seed})")

    w0 = time.perf_counter()
    kernel = batch_kernel(problem.Gamma_fn)
    print(f"batch kernel ready in {time.perf_counter() - w0:.3f} s (compiled: {kernel.compiled}, "
          f"{kernel.library})")

    wall, cpu, (smin, smax) = best_of(3, lambda: kernel.singular_values(X))
    print(f"compiled sigma_min (+ sigma_max) of Gamma: {wall:.3f} s wall, {cpu:.3f} s CPU "
          f"({1e9 * cpu / args.states:.0f} ns/state)")
    wall_e, cpu_e, G = best_of(1, lambda: kernel.evaluate(X))
    print(f"compiled Gamma into a (N, 6, 6) buffer: {wall_e:.3f} s wall, {cpu_e:.3f} s CPU")
    wall_n, cpu_n, s = best_of(1, lambda: np.linalg.svd(G, compute_uv=False))
    print(f"numpy.linalg.svd on the stacked matrices: {wall_n:.3f} s wall, {cpu_n:.3f} s CPU "
          f"(+ Gamma: {cpu_e + cpu_n:.3f} s CPU; compiled is {(cpu_e + cpu_n) / cpu:.1f}x faster)")
    rel = np.abs(smin - s[:, -1]) / s[:, -1]
    print(f"agreement: max |sigma_min - numpy| / sigma_min = {rel.max():.2e}, sigma_max "
          f"{(np.abs(smax - s[:, 0]) / s[:, 0]).max():.2e}")
    del G, s

    m = min(100_000, args.states)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CodegenWarning)
        vm = BatchKernel(kernel.function, None)
    wall_v, cpu_v, _ = best_of(1, lambda: vm.singular_values(X[:m]))
    print(f"CasADi VM (map + buffer) + numpy svd on {m} states: {cpu_v:.3f} s CPU "
          f"(~{cpu_v * args.states / m:.1f} s for {args.states})")

    x0 = np.zeros(18)
    x0[12] = problem.weight
    xs, ys = np.linspace(-np.pi, np.pi, 1000), np.linspace(-np.pi, np.pi, 1000)
    wall_g, cpu_g, _ = best_of(3, lambda: kernel.grid_singular_values(x0, 6, xs, 7, ys))
    print(f"1000x1000 (phi, theta) grid at hover, sigma_min+max: {wall_g:.3f} s wall, "
          f"{cpu_g:.3f} s CPU")

    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "ioext_pin", "map", "--x", "phi", "--y", "theta",
               "--res", "1000", "--no-worst-case", "--out", out]
        w0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        print(f"`ioext map --x phi --y theta --res 1000 --no-worst-case`: "
              f"{time.perf_counter() - w0:.2f} s wall including start-up")
        w0 = time.perf_counter()
        subprocess.run([a for a in cmd if a != "--no-worst-case"], check=True, capture_output=True)
        print(f"same with the worst-case search: {time.perf_counter() - w0:.2f} s wall")


if __name__ == "__main__":
    main()

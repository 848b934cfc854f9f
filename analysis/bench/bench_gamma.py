"""Benchmark: sigma_min of Quad-IO's Γ over 10^6 envelope states, and a 1000x1000 ``ioext map``.

Prints, each beside its baseline from issue 15 and numpy's SVD measured in the same run (best and
median over ``--repeats`` runs; CPU = process time, robust to other load on a shared machine;
the load average is printed with every figure; ``IOEXT_ISA=avx2`` measures the AVX2 kernel on an
AVX-512 machine):
- the compiled batch kernel's sigma_min path (Γ + certified sigma_min, Jacobi fallback), the
  evaluation of Γ alone inside the same kernel (so the sigma_min part by difference), and its
  sigma_min + sigma_max path (Γ + one-sided Jacobi SVD) on 10^6 states, and their accuracy
  against ``numpy.linalg.svd``,
- ``numpy.linalg.svd`` on the stacked (10^6, 6, 6) matrices,
- the CasADi virtual machine (``Function.map`` + ``buffer``) on 10^5 states, scaled,
- ``ioext map --x phi --y theta --res 1000`` wall time including start-up (and its CPU time).

Run: ``.venv/bin/python analysis/bench/bench_gamma.py [--states N] [--repeats R]
[--sigma-min-only] [--json FILE]`` (``--sigma-min-only``: the kernel figures and their accuracy
alone; ``--json``: those figures also as JSON, for ``speed_list.py``).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")           # numpy/LAPACK on one core as well
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

BASELINE_SIGMA_MIN = "0.33-0.37 s"                      # baseline (issue 15): full Jacobi SVD
BASELINE_MAP = "3.4-3.7 s"                              # baseline (issue 15), warm cache


def load() -> str:
    return "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def timed(repeats: int, fn: Callable[[], object]) -> tuple[list[float], list[float], object]:
    """(wall s, CPU s, last result) of ``repeats`` runs."""
    walls, cpus, out = [], [], None
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return walls, cpus, out


def figure(walls: list[float], cpus: list[float], digits: int = 3) -> str:
    """Best and median wall and CPU seconds, the run count and the load average."""
    return (f"wall best {min(walls):.{digits}f} s, median {statistics.median(walls):.{digits}f} s;"
            f" CPU best {min(cpus):.{digits}f} s, median {statistics.median(cpus):.{digits}f} s "
            f"({len(walls)} runs; {load()})")


def cli_runs(cmd: list[str], repeats: int) -> tuple[list[float], list[float]]:
    """Wall and CPU (user + sys of the child) seconds of ``repeats`` runs of ``cmd``."""
    walls, cpus = [], []
    for _ in range(repeats):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        w0 = time.perf_counter()
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:                 # the failure itself, not only its exit code
            tail = (done.stdout + done.stderr).strip().splitlines()[-15:]
            sys.exit(f"{' '.join(cmd)} exited {done.returncode}:\n" + "\n".join(tail))
        walls.append(time.perf_counter() - w0)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return walls, cpus


def cold_cli_runs(cmd: list[str], repeats: int, root: str) -> tuple[list[float], list[float]]:
    """:func:`cli_runs` of ``cmd``, each run with a fresh, empty ``IOEXT_CACHE`` under ``root``
    (the last one stays set: warm runs may follow)."""
    walls, cpus = [], []
    for k in range(repeats):
        os.environ["IOEXT_CACHE"] = f"{root}/cold{k}"
        w, c = cli_runs(cmd, 1)
        walls += w
        cpus += c
    return walls, cpus


def sigma_min_figures(states: int, repeats: int, seed: int) -> dict[str, float | int | str]:
    """The kernel's figures on ``states`` envelope states of Quad-IO (seed ``seed``), each
    printed beside its baseline, and numpy's batched SVD of the same matrices in the same run:
    returns the medians (s), the accuracy and the instruction set the kernel was built for."""
    from ioext_pin.gamma.batch import batch_kernel
    from ioext_pin.instruction_set import instruction_set
    from ioext_pin.platforms.quadrotor import load_problem

    problem = load_problem()
    X = problem.default_envelope.sample(problem, states, seed)
    w0 = time.perf_counter()
    kernel = batch_kernel(problem.Gamma_fn)
    isa = instruction_set()
    print(f"Quad-IO Gamma: {kernel.function.n_instructions()} SX instructions after CSE; "
          f"{states} envelope states (seed {seed}); kernel ready in "
          f"{time.perf_counter() - w0:.3f} s (compiled: {kernel.compiled}; {isa.name}, "
          f"{isa.lanes} lanes)")

    walls, cpus, (smin, singular) = timed(repeats, lambda: kernel.sigma_min(X))
    print(f"sigma_min of Gamma (sigma_min path): {figure(walls, cpus)}; "
          f"baseline (issue 15) {BASELINE_SIGMA_MIN}; goal 0.1 s")
    walls_g, cpus_g, _ = timed(repeats, lambda: kernel.evaluate_discard(X))
    print(f"  of which Gamma alone (the kernel's evaluation, nothing written): "
          f"{figure(walls_g, cpus_g)}; the sigma_min part by difference (CPU medians): "
          f"{statistics.median(cpus) - statistics.median(cpus_g):.3f} s")
    walls_j, cpus_j, (jmin, jmax) = timed(repeats, lambda: kernel.singular_values(X))
    print(f"sigma_min + sigma_max of Gamma (Jacobi SVD path, also 'cond'): "
          f"{figure(walls_j, cpus_j)}")
    _, cpu_e, G = timed(1, lambda: kernel.evaluate(X))
    walls_n, cpus_n, s = timed(repeats, lambda: np.linalg.svd(G, compute_uv=False))  # noqa: F821
    print(f"numpy.linalg.svd on the stacked (N, 6, 6) matrices: {figure(walls_n, cpus_n)} "
          f"(+ Gamma into the buffer {cpu_e[0]:.3f} s CPU)")
    rel = np.abs(smin - s[:, -1]) / s[:, -1]
    print(f"accuracy vs numpy: sigma_min path max rel. {rel.max():.2e} (median "
          f"{np.median(rel):.1e}), Jacobi path sigma_min "
          f"{(np.abs(jmin - s[:, -1]) / s[:, -1]).max():.2e}"
          f", sigma_max {(np.abs(jmax - s[:, 0]) / s[:, 0]).max():.2e}; singular states "
          f"{int(np.nansum(singular))}")
    per_state = 1e9 * statistics.median(cpus) / states
    print(f"sigma_min path against numpy's SVD (CPU medians, same run): "
          f"{statistics.median(cpus_n) / statistics.median(cpus):.1f}x (best "
          f"{min(cpus_n) / min(cpus):.1f}x), {per_state:.0f} ns per state ({isa.name}); "
          f"goal >= 30x and <= 100 ns on one AVX2 core")
    return {"states": states, "isa": isa.name, "lanes": isa.lanes,
            "compiled": bool(kernel.compiled),
            "sigma_min_cpu_s": statistics.median(cpus),
            "sigma_min_wall_s": statistics.median(walls),
            "numpy_svd_cpu_s": statistics.median(cpus_n),
            "numpy_svd_wall_s": statistics.median(walls_n),
            "max_relative_error": float(rel.max())}


def map_figures(res: int, repeats: int, numpy_svd: float | None) -> dict[str, float]:
    """Wall and CPU medians (s) of a warm ``ioext map --x phi --y theta --res RES
    --no-worst-case`` (start-up included; one run first fills the cache), printed beside
    ``numpy_svd`` (numpy's SVD wall seconds on the same count, when given) and the baseline."""
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "ioext_pin", "map", "--x", "phi", "--y", "theta",
               "--res", str(res), "--no-worst-case", "--force", "--out", out]
        cli_runs(cmd, 1)                                            # closed form cached
        walls, cpus = cli_runs(cmd, repeats)
        ratio = "" if numpy_svd is None else \
            f"; {statistics.median(walls) / numpy_svd:.2f}x numpy's SVD on the same count (median)"
        print(f"`ioext map --x phi --y theta --res {res} --no-worst-case` including start-up: "
              f"{figure(walls, cpus)}{ratio}; baseline (issue 15, res 1000) {BASELINE_MAP}")
        if res == 1000:
            walls_w, cpus_w = cli_runs([a for a in cmd if a != "--no-worst-case"], repeats)
            print(f"same with the worst-case search: {figure(walls_w, cpus_w)}")
    return {"wall_s": statistics.median(walls), "cpu_s": statistics.median(cpus)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--sigma-min-only", action="store_true",
                        help="only the kernel figures and their accuracy (no VM, no ioext map)")
    parser.add_argument("--json", metavar="FILE",
                        help="also write the kernel's figures (sigma_min_figures) as JSON")
    args = parser.parse_args()
    found = sigma_min_figures(args.states, args.repeats, args.seed)
    if args.json:
        from ioext_pin.outputs import write_atomic

        write_atomic(args.json, json.dumps(found, allow_nan=False))
    if args.sigma_min_only:
        return

    from ioext_pin.codegen import CodegenWarning
    from ioext_pin.gamma.batch import BatchKernel, batch_kernel
    from ioext_pin.platforms.quadrotor import load_problem

    problem = load_problem()
    X = problem.default_envelope.sample(problem, args.states, args.seed)
    kernel = batch_kernel(problem.Gamma_fn)
    m = min(100_000, args.states)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CodegenWarning)
        vm = BatchKernel(kernel.function, None)
    _, cpu_v, _ = timed(1, lambda: vm.singular_values(X[:m]))
    print(f"CasADi VM (map + buffer) + numpy svd on {m} states: {cpu_v[0]:.3f} s CPU "
          f"(~{cpu_v[0] * args.states / m:.1f} s for {args.states})")
    map_figures(1000, args.repeats, float(found["numpy_svd_wall_s"]))


if __name__ == "__main__":
    main()

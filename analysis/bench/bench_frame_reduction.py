"""Benchmark: the exact body-frame rewriting (:func:`ioext_pin.engine.frame.reduce_frame`) beside
the first implementation (``tests/_trig_reference.py``: ``together`` / ``expand`` / ``cancel`` on
sympy expression trees), in one run.

For each case (the bundled quad_io, hexa_io, iris_io, quad_io_single, the RotorS Firefly of
``tests/data``, and Quad-IO with two rotations that are not its own: the quarter turn about z of
``tests/test_frame.py`` and the rotation about x by the yaw), the CPU time of ``reduce_frame`` on
a freshly loaded problem (median of ``--repeats``, sympy's cache cleared before each) and of the
reference (its ``Γ_b``, ``Â`` and the same :func:`~ioext_pin.engine.symbolic.to_casadi`, once),
their ratio, and whether the two give the same expressions ("identical"; "mod circle" where the
reference's denominators keep a sine, so that its form is not canonical: then the two are checked
equal modulo ``cos^2 + sin^2 = 1``). CPU time (``time.process_time``): the machine is shared.
Goals (issue 28's suite): ``reduce_frame(quad_io)`` <= 0.3 s CPU, the quarter-turn test <= 1.5 s.

Run: ``.venv/bin/python analysis/bench/bench_frame_reduction.py [--repeats N] [--cases a,b]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests"))

GOALS = {"quad_io": 0.3}


def _cases() -> dict[str, Callable[[], Any]]:
    import casadi as ca

    from ioext_pin.platforms.model import bundled_platform
    from ioext_pin.platforms.quadrotor import load_problem
    from ioext_pin.platforms.rigid_body import rotation_rpy

    def turned(rotation: Callable[[Any], Any]) -> Callable[[], Any]:
        def load() -> Any:
            problem = load_problem(bundled_platform("quad_io"))
            problem.frame_rotation = ((0, 1, 2), rotation(problem.system.x))
            return problem
        return load

    cases: dict[str, Callable[[], Any]] = {
        name: (lambda name=name: load_problem(bundled_platform(name)))
        for name in ("quad_io", "hexa_io", "iris_io", "quad_io_single")}
    cases["firefly_io"] = lambda: load_problem(ROOT / "tests" / "data" / "firefly_io.toml")
    cases["quarter-turn"] = turned(lambda x: ca.SX(ca.DM([[0, -1, 0], [1, 0, 0], [0, 0, 1]])))
    cases["R_x(psi)"] = turned(lambda x: rotation_rpy(ca.vertcat(x[8], 0, 0)))
    return cases


def _cpu(fn: Callable[[], Any]) -> tuple[Any, float]:
    from sympy.core.cache import clear_cache
    clear_cache()
    c0 = time.process_time()
    out = fn()
    return out, time.process_time() - c0


def _compare(new: tuple[Any, ...], old: tuple[Any, ...]) -> str:
    """"identical", "mod circle" (equal modulo cos^2 + sin^2 = 1, the reference's denominators
    with a sine) or "DIFFERENT"."""
    import _trig_reference as ref
    import sympy as sp
    names = new[2]
    if all(list(a) == list(b) for a, b in zip(new[:2], old)):
        return "identical"
    back = {c: sp.cos(t) for t, (c, _) in names.items()} | \
        {s: sp.sin(t) for t, (_, s) in names.items()}
    same = all(ref.reduce_trig((u - v).xreplace(back), names) == 0
               for a, b in zip(new[:2], old) for u, v in zip(a, b) if u != v)
    return "mod circle" if same else "DIFFERENT"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cases", default=None, help="comma-separated subset of the cases")
    args = parser.parse_args()
    import _trig_reference as ref
    import sympy as sp

    from ioext_pin.engine.frame import body_matrices, reduce_frame
    from ioext_pin.engine.symbolic import to_casadi
    from ioext_pin.export.cost import cpu_model

    cases = _cases()
    chosen = list(cases) if args.cases is None else args.cases.split(",")
    print(f"CPU: {cpu_model()}, {os.cpu_count()} cores; load average "
          f"{os.getloadavg()[0]:.2f} (shared machine: CPU seconds are the comparable figures)")
    print(f"{'case':<16} {'reduce_frame CPU s':>18} {'reference CPU s':>16} {'x faster':>9}  "
          f"forms        goal")
    for name in chosen:
        new_times = []
        for _ in range(max(1, args.repeats)):
            problem = cases[name]()
            _, cpu = _cpu(lambda: reduce_frame(problem))
            new_times.append(cpu)
        problem = cases[name]()
        ours = body_matrices(problem)       # the new matrices, to compare; and the names
        symbols = sp.symbols(list(problem.state_names))
        names = ours[2] if ours is not None else {}

        def reference() -> Any:
            old = ref.body_matrices(problem)
            return old, None if old is None else [to_casadi(m, symbols, names, "r") for m in old]

        (old, _), ref_cpu = _cpu(reference)
        new = statistics.median(new_times)
        goal = GOALS.get(name)
        verdict = "" if goal is None else f"<= {goal} s: {'met' if new <= goal else 'MISSED'}"
        forms = "none" if ours is None or old is None else _compare(ours, old)
        print(f"{name:<16} {new:>18.3f} {ref_cpu:>16.2f} {ref_cpu / new:>9.1f}  {forms:<12} "
              f"{verdict}", flush=True)


if __name__ == "__main__":
    main()

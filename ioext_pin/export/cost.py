"""Cost of the exported step: operation counts of the generated function, measured time per call.

:func:`operation_counts` classifies the instructions of an SX Function by CasADi opcode:
``add`` (add, sub, neg, twice), ``mul`` (mul, sq), ``div`` (div, inv), ``transcendental``
(sin, cos, tan, sqrt, exp, log, pow, atan2, ...), ``other`` (fabs, fmin, fmax, comparisons,
if-else); ``flops`` is the sum of the first four. :func:`flop_bound_ns` is the lower bound
``flops / (2 f_clock)``: two scalar floating-point operations per cycle (one add port and one
multiply port; no SIMD, no FMA -- the library is built with ``-ffp-contract=off``).
:func:`run_bench` runs the generated ``ioext_bench`` (``make -C DIR bench``).
"""

from __future__ import annotations

import json
import platform as _platform
import re
from collections import Counter
from pathlib import Path

import casadi as ca

from ioext_pin.errors import SimulationError
from ioext_pin.export.build import make

__all__ = ["operation_counts", "clock_hz", "cpu_model", "flop_bound_ns", "run_bench"]

_KINDS = {
    "add": ("OP_ADD", "OP_SUB", "OP_NEG", "OP_TWICE"),
    "mul": ("OP_MUL", "OP_SQ"),
    "div": ("OP_DIV", "OP_INV"),
    "transcendental": ("OP_SIN", "OP_COS", "OP_TAN", "OP_SQRT", "OP_EXP", "OP_LOG", "OP_POW",
                       "OP_CONSTPOW", "OP_ATAN2", "OP_ATAN", "OP_ASIN", "OP_ACOS", "OP_TANH",
                       "OP_SINH", "OP_COSH", "OP_HYPOT"),
    "data": ("OP_CONST", "OP_INPUT", "OP_OUTPUT", "OP_ASSIGN", "OP_PARAMETER"),
}
_OPCODE = {getattr(ca, name): kind for kind, names in _KINDS.items() for name in names
           if hasattr(ca, name)}


def operation_counts(fn: ca.Function) -> dict[str, int]:
    """Counts per kind (module docstring) of the instructions of the SX Function ``fn``."""
    counts = Counter(_OPCODE.get(fn.instruction_id(k), "other")
                     for k in range(fn.n_instructions()))
    out = {kind: int(counts.get(kind, 0)) for kind in ("add", "mul", "div", "transcendental",
                                                        "other")}
    out["flops"] = out["add"] + out["mul"] + out["div"] + out["transcendental"]
    out["instructions"] = int(fn.n_instructions())
    return out


def _cpuinfo(field: str) -> str | None:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return None
    match = re.search(rf"^{field}\s*:\s*(.+)$", text, re.MULTILINE)
    return match.group(1).strip() if match else None


def clock_hz() -> float | None:
    """The CPU clock from ``/proc/cpuinfo`` (Hz), or None when unknown."""
    mhz = _cpuinfo("cpu MHz")
    return float(mhz) * 1e6 if mhz else None


def cpu_model() -> str:
    """The CPU model from ``/proc/cpuinfo`` (else the machine type)."""
    return _cpuinfo("model name") or _platform.machine() or "unknown CPU"


def flop_bound_ns(flops: int, clock: float | None) -> float | None:
    """``flops / (2 clock)`` in ns (module docstring), or None without a clock."""
    return None if not clock else 1e9 * flops / (2.0 * clock)


def run_bench(directory: Path, calls: int) -> dict[str, float]:
    """Build and run the library's bench program over ``calls`` calls; its JSON figures (ns)."""
    lines = [line for line in make(directory, "bench", f"BENCH_CALLS={calls}").splitlines()
             if line.startswith("{")]
    if not lines:
        raise SimulationError(f"the bench program of {directory} printed no figures")
    figures = json.loads(lines[-1])
    figures.pop("sink", None)
    return figures

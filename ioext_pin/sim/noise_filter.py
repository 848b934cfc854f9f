"""The actuation noise's first-order filter, compiled: ``y_k = z_k + v_k``, ``z_{k+1} = a y_k``.

:func:`first_order_filter` runs down the rows of ``v`` (N, C), each channel on its own, every
operation rounded once in double precision in the order of ``scipy.signal.lfilter([s], [1, -a],
x, zi=z)`` on ``v = s x`` (its direct form II transposed: ``y = z + b0 x``, ``z' = 0 x - a1 y``):
on a scipy built without fused multiply-adds (the x86-64 wheels) the same numbers, without
importing ``scipy.signal`` (0.5 s of every start-up). The recursion is one CasADi ``mapaccum``
over :data:`FILTER_ROWS` rows compiled to C by :mod:`ioext_pin.codegen` (``-ffp-contract=off``:
no fused multiply-add, the same numbers at every optimisation level and instruction set; the
CasADi virtual machine without a compiler, the same numbers slower), evaluated through
``Function.buffer`` on NumPy memory (the GIL released): ~1 ns per value against ~60 ns for a
loop over Python floats, which the tests keep as the reference. A longer block is filtered in
pieces of :data:`FILTER_ROWS` rows, a shorter one padded with zeros (the filter is causal: the
padding changes no row before it). The filter of a plant's channel count is compiled with the
simulation's folds (:func:`ioext_pin.sim.fold.compiled_folds`: concurrently, ~0.1 s of gcc once
per cache folder, loaded before a Monte-Carlo study forks its workers), else on first use.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable

import casadi as ca
import numpy as np

from ioext_pin.codegen import Library, compile_libraries

__all__ = ["first_order_filter", "filter_library", "missing_filters", "keep_filter",
           "FILTER_ROWS", "FILTER_OPT_LEVEL"]

#: Rows of one compiled filter call (the simulation's input blocks, ioext_pin.sim.fold.CHUNK).
FILTER_ROWS = 2000
#: gcc ``-O`` level of the filter: one loop of two operations, the shortest build.
FILTER_OPT_LEVEL = 1


_COMPILED: dict[int, ca.Function] = {}       # channels -> the compiled filter, per process
_LOCK = threading.Lock()


def filter_library(channels: int) -> Library:
    """The compile request of the filter of ``channels`` channels: ``(z (C,), v (C, N), a (1, N))
    -> (z_next (C, N), y (C, N))``, ``N = FILTER_ROWS``."""
    z, v, a = ca.SX.sym("z", channels), ca.SX.sym("v", channels), ca.SX.sym("a")
    y = z + v
    step = ca.Function("noise_filter_step", [z, v, a], [a * y, y])
    return Library((step.mapaccum("noise_filter", FILTER_ROWS),), FILTER_OPT_LEVEL)  # z accumulates


def missing_filters(channels: Iterable[int]) -> list[int]:
    """The channel counts among ``channels`` whose filter this process has not loaded."""
    return [c for c in dict.fromkeys(channels) if c not in _COMPILED]


def keep_filter(channels: int, fn: ca.Function) -> None:
    """Remember the compiled filter ``fn`` (of :func:`filter_library`) for ``channels``: the
    simulation folds compile the filters of their plants with them, concurrently
    (:func:`ioext_pin.sim.fold.compiled_folds`), so forked workers inherit them."""
    with _LOCK:
        _COMPILED.setdefault(channels, fn)


def _compiled(channels: int) -> ca.Function:
    fn = _COMPILED.get(channels)
    if fn is None:
        keep_filter(channels, compile_libraries([filter_library(channels)])[0][0])
        fn = _COMPILED[channels]
    return fn


def first_order_filter(v: np.ndarray, a: float, z: np.ndarray) -> np.ndarray:
    """The filtered rows ``y`` (N, C) of ``v`` (N, C) from the state ``z`` (C,) (the module
    docstring); the state after the last row is ``a * y[-1]``."""
    v = np.ascontiguousarray(v, dtype=np.float64)
    rows, channels = v.shape
    out = np.empty((rows, channels))
    if not rows:
        return out
    fn = _compiled(channels)
    buffer, trigger = fn.buffer()
    pad = np.zeros((FILTER_ROWS, channels))
    states, ys = np.empty((FILTER_ROWS, channels)), np.empty((FILTER_ROWS, channels))
    pole = np.full(FILTER_ROWS, float(a))
    state = np.array(z, dtype=np.float64).reshape(channels)
    for start in range(0, rows, FILTER_ROWS):
        stop = min(start + FILTER_ROWS, rows)
        m = stop - start
        pad[:m] = v[start:stop]
        pad[m:] = 0.0
        for i, arr in enumerate((state, pad, pole)):
            buffer.set_arg(i, arr.data)  # type: ignore[call-arg]  # the binding takes the size
        buffer.set_res(0, states.data)  # type: ignore[call-arg]  # the binding takes the size
        buffer.set_res(1, ys.data)  # type: ignore[call-arg]  # the binding takes the size
        trigger()
        out[start:stop] = ys[:m]
        state = states[m - 1].copy()
    return out

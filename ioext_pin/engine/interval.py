"""Interval arithmetic over a CasADi SX Function's instruction list, vectorised over boxes.

:class:`IntervalProgram` reads the algorithm of a one-input, one-output SX ``Function``
(``n_instructions``, ``instruction_id/input/output/constant`` with the ``casadi.OP_*`` opcodes)
once and then evaluates it on ``N`` boxes at a time: every work slot holds two arrays (lower and
upper bounds, shape ``(N,)``), one numpy operation per instruction for the whole batch.

Soundness in floating point: after every operation the bounds are rounded outwards. IEEE
operations (``+ - * /``, ``sqrt``) are correctly rounded, so one ``numpy.nextafter`` step per
bound covers their error; transcendental functions (``sin``, ``cos``, ``tan``, ``atan``,
``atan2``, ``exp``, ``log``, ``pow``, ...) come from libm or numpy's SIMD code (documented
maximum error 4 ulp on AVX-512 builds), so their bounds are widened by :data:`LIBM_ULPS` ulps
relative plus the smallest subnormal. Exact operations (negation, ``fabs``, ``fmin``/``fmax``,
constants, inputs) are not widened. A NaN bound (e.g. ``0 * inf``) becomes ``-inf``/``+inf``; an
operation whose box leaves its domain (``sqrt`` or ``log`` of a box reaching below 0, a
division by a box containing 0, a pole of ``tan``) gives ``[-inf, inf]``: "no information",
never a wrong bound. An opcode without an inclusion raises :class:`UnsupportedOperation` when
the program is built, so a caller cannot evaluate a function it cannot bound.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import casadi as ca
import numpy as np

__all__ = ["IntervalProgram", "UnsupportedOperation", "LIBM_ULPS", "opcode_name", "next_down",
           "next_up"]

#: Widening (ulps, relative) of the bounds of a transcendental function's value.
LIBM_ULPS = 8
_EPS = np.finfo(float).eps
_TINY = np.nextafter(0.0, 1.0)
_MAX = float(np.finfo(float).max)
_PI_LO = np.nextafter(math.pi, 0.0)
_PI_HI = np.nextafter(math.pi, 4.0)

Pair = tuple[np.ndarray, np.ndarray]


class UnsupportedOperation(ValueError):
    """The Function uses an opcode :class:`IntervalProgram` has no inclusion for."""


def opcode_name(op: int) -> str:
    """``"OP_SIN"`` for ``casadi.OP_SIN`` (``"OP_<number>"`` when unknown)."""
    for name in dir(ca):
        if name.startswith("OP_") and getattr(ca, name) == op:
            return name
    return f"OP_{op}"


def _clean(lo: np.ndarray, hi: np.ndarray) -> Pair:
    """NaN bounds mean "no information": ``-inf`` / ``+inf`` (``fmax``/``fmin`` return the
    other operand for a NaN, and ``lo``/``hi`` unchanged otherwise)."""
    return np.fmax(lo, -np.inf), np.fmin(hi, np.inf)


def next_down(x: np.ndarray) -> np.ndarray:
    """``numpy.nextafter(x, -inf)`` bit for bit at a third of its cost, with NaN read as
    ``-inf`` ("no information"). On ``y = fmax(x, -max)`` (NaN and -inf become the largest
    negative double, whose neighbour below is -inf) the neighbour below is the bit pattern one
    step away from zero (negative ``y``) or towards it (positive); the step gives a NaN only for
    ``y = +0``, where ``fmin`` with ``y - tiny`` (``y`` itself for every other ``y``) answers."""
    y = np.fmax(np.asarray(x, dtype=float), -_MAX)
    i = y.view(np.int64)
    return np.fmin((i - ((i >> 63) | 1)).view(np.float64), y - _TINY)


def next_up(x: np.ndarray) -> np.ndarray:
    """``numpy.nextafter(x, inf)`` bit for bit, NaN read as ``+inf``: ``-next_down(-x)`` (IEEE
    is symmetric under negation)."""
    return -next_down(-np.asarray(x, dtype=float))


def _round(lo: np.ndarray, hi: np.ndarray) -> Pair:
    """One ulp outwards (correctly rounded IEEE operations), NaN bounds unbounded."""
    return next_down(lo), next_up(hi)


def _widen(lo: np.ndarray, hi: np.ndarray) -> Pair:
    """:data:`LIBM_ULPS` ulps relative outwards (library functions)."""
    lo, hi = _clean(lo, hi)
    k = LIBM_ULPS * _EPS
    return (np.nextafter(lo - np.abs(lo) * k - _TINY, -np.inf),
            np.nextafter(hi + np.abs(hi) * k + _TINY, np.inf))


def _unbounded_where(mask: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> Pair:
    return np.where(mask, -np.inf, lo), np.where(mask, np.inf, hi)


def _add(a: Pair, b: Pair) -> Pair:
    return _round(a[0] + b[0], a[1] + b[1])


def _sub(a: Pair, b: Pair) -> Pair:
    return _round(a[0] - b[1], a[1] - b[0])


def _hull4(p: np.ndarray, q: np.ndarray, r: np.ndarray, s: np.ndarray) -> Pair:
    """Elementwise min and max of four arrays; NaN where any of them is NaN (``minimum`` and
    ``maximum`` propagate it), which :func:`_round` turns into ``-inf`` / ``+inf``."""
    return (np.minimum(np.minimum(np.minimum(p, q), r), s),
            np.maximum(np.maximum(np.maximum(p, q), r), s))


def _mul(a: Pair, b: Pair) -> Pair:
    # 0 * inf is NaN: the product of a zero bound with an unbounded one is unbounded.
    with np.errstate(invalid="ignore", over="ignore"):
        return _round(*_hull4(a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1]))


def _div(a: Pair, b: Pair) -> Pair:
    zero = (b[0] <= 0.0) & (b[1] >= 0.0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        lo, hi = _hull4(a[0] / b[0], a[0] / b[1], a[1] / b[0], a[1] / b[1])
    return _round(*_unbounded_where(zero, lo, hi))


def _neg(a: Pair) -> Pair:
    return -a[1], -a[0]


def _twice(a: Pair) -> Pair:
    return 2.0 * a[0], 2.0 * a[1]  # exact (power of two; overflow gives inf, still a bound)


def _sq(a: Pair) -> Pair:
    lo2, hi2 = a[0] * a[0], a[1] * a[1]
    straddle = (a[0] < 0.0) & (a[1] > 0.0)
    lo = np.where(straddle, 0.0, np.minimum(lo2, hi2))
    return _round(lo, np.maximum(lo2, hi2))


def _inv(a: Pair) -> Pair:
    one = np.ones_like(a[0])
    return _div((one, one), a)


def _sqrt(a: Pair) -> Pair:
    bad = a[0] < 0.0
    with np.errstate(invalid="ignore"):
        lo, hi = np.sqrt(np.maximum(a[0], 0.0)), np.sqrt(np.maximum(a[1], 0.0))
    lo, hi = _round(lo, hi)
    return _unbounded_where(bad, np.maximum(lo, 0.0), hi)


def _exp(a: Pair) -> Pair:
    with np.errstate(over="ignore"):
        lo, hi = _widen(np.exp(a[0]), np.exp(a[1]))
    return np.maximum(lo, 0.0), hi


def _log(a: Pair) -> Pair:
    bad = a[0] < 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        lo, hi = _widen(np.log(np.maximum(a[0], 0.0)), np.log(np.maximum(a[1], 0.0)))
    return _unbounded_where(bad, lo, hi)


def _contains_point(a: Pair, offset: float, period: float) -> np.ndarray:
    """Does ``[lo, hi]`` (slightly widened) contain ``offset + k period`` for an integer k?"""
    slack = 1e-9 * (1.0 + np.abs(a[0]) + np.abs(a[1]))
    with np.errstate(invalid="ignore"):
        k = np.ceil((a[0] - slack - offset) / period)
        return ~((offset + k * period) > a[1] + slack)


def _sin_like(a: Pair, fn: Callable[[np.ndarray], np.ndarray], peak: float) -> Pair:
    """sin (``peak = pi/2``) or cos (``peak = 0``): endpoint values, +-1 where the box holds a
    maximum (``peak + 2 k pi``) or a minimum (``peak + pi + 2 k pi``)."""
    finite = np.isfinite(a[0]) & np.isfinite(a[1])
    with np.errstate(invalid="ignore"):
        va, vb = fn(np.where(finite, a[0], 0.0)), fn(np.where(finite, a[1], 0.0))
    lo, hi = _widen(np.minimum(va, vb), np.maximum(va, vb))
    full = ~finite | ((a[1] - a[0]) >= 2.0 * _PI_LO)
    hi = np.where(full | _contains_point(a, peak, 2.0 * math.pi), 1.0, np.minimum(hi, 1.0))
    lo = np.where(full | _contains_point(a, peak + math.pi, 2.0 * math.pi), -1.0,
                  np.maximum(lo, -1.0))
    return lo, hi


def _sin(a: Pair) -> Pair:
    return _sin_like(a, np.sin, math.pi / 2.0)


def _cos(a: Pair) -> Pair:
    return _sin_like(a, np.cos, 0.0)


def _tan(a: Pair) -> Pair:
    pole = ((a[1] - a[0]) >= _PI_LO) | _contains_point(a, math.pi / 2.0, math.pi)
    pole |= ~(np.isfinite(a[0]) & np.isfinite(a[1]))
    with np.errstate(invalid="ignore"):
        lo, hi = _widen(np.tan(np.where(pole, 0.0, a[0])), np.tan(np.where(pole, 0.0, a[1])))
    return _unbounded_where(pole, lo, hi)


def _monotone(fn: Callable[[np.ndarray], np.ndarray], lo_clip: float = -np.inf,
              hi_clip: float = np.inf) -> Callable[[Pair], Pair]:
    """Inclusion of an increasing function defined on the whole line."""
    def op(a: Pair) -> Pair:
        with np.errstate(over="ignore", invalid="ignore"):
            lo, hi = _widen(fn(a[0]), fn(a[1]))
        return np.maximum(lo, lo_clip), np.minimum(hi, hi_clip)
    return op


def _domain(fn: Callable[[np.ndarray], np.ndarray], lo_dom: float,
            hi_dom: float) -> Callable[[Pair], Pair]:
    """Inclusion of an increasing function on ``[lo_dom, hi_dom]`` (asin, acos reversed below)."""
    def op(a: Pair) -> Pair:
        bad = (a[0] < lo_dom) | (a[1] > hi_dom)
        with np.errstate(invalid="ignore"):
            lo, hi = _widen(fn(np.clip(a[0], lo_dom, hi_dom)), fn(np.clip(a[1], lo_dom, hi_dom)))
        return _unbounded_where(bad, lo, hi)
    return op


def _acos(a: Pair) -> Pair:
    lo, hi = _domain(lambda v: -np.arccos(v), -1.0, 1.0)(a)
    return -hi, -lo


def _cosh(a: Pair) -> Pair:
    mag_lo, mag_hi = _fabs(a)  # cosh is even and increasing in |x|
    with np.errstate(over="ignore"):
        lo, hi = _widen(np.cosh(mag_lo), np.cosh(mag_hi))
    return np.maximum(lo, 1.0), hi


def _fabs(a: Pair) -> Pair:
    straddle = (a[0] < 0.0) & (a[1] > 0.0)
    lo = np.where(straddle, 0.0, np.minimum(np.abs(a[0]), np.abs(a[1])))
    return lo, np.maximum(np.abs(a[0]), np.abs(a[1]))


def _fmin(a: Pair, b: Pair) -> Pair:
    return np.minimum(a[0], b[0]), np.minimum(a[1], b[1])


def _fmax(a: Pair, b: Pair) -> Pair:
    return np.maximum(a[0], b[0]), np.maximum(a[1], b[1])


def _atan2(y: Pair, x: Pair) -> Pair:
    """atan2 over a box: corner values where the box avoids the origin and the branch cut
    (``y = 0, x < 0``), else ``[-pi, pi]`` (atan2 has no interior extremum: its gradient
    ``(-y, x) / r^2`` never vanishes, and it is monotone along every edge)."""
    corners = np.stack([np.arctan2(yy, xx) for yy in y for xx in x])
    lo, hi = _widen(corners.min(axis=0), corners.max(axis=0))
    cut = (y[0] <= 0.0) & (y[1] >= 0.0) & (x[0] <= 0.0)
    cut |= ~(np.isfinite(x[0]) & np.isfinite(x[1]) & np.isfinite(y[0]) & np.isfinite(y[1]))
    return (np.where(cut, -_PI_HI, np.maximum(lo, -_PI_HI)),
            np.where(cut, _PI_HI, np.minimum(hi, _PI_HI)))


def _pow(a: Pair, b: Pair) -> Pair:
    """``a ** b``: integer constant exponents exactly (sign rules), otherwise ``exp(b log a)``
    for a positive base (``[-inf, inf]`` where the base can be negative)."""
    point = (b[0] == b[1]) & np.isfinite(b[0])
    n = np.where(point, b[0], 0.0)
    integer = point & (n == np.round(n)) & (np.abs(n) <= 64)
    out_lo, out_hi = np.full_like(a[0], -np.inf), np.full_like(a[0], np.inf)
    if integer.any():
        for value in np.unique(n[integer]):
            sel = integer & (n == value)
            lo, hi = _int_pow((a[0], a[1]), int(value))
            out_lo, out_hi = np.where(sel, lo, out_lo), np.where(sel, hi, out_hi)
    rest = ~integer & (a[0] > 0.0)
    if rest.any():
        safe = (np.where(rest, a[0], 1.0), np.where(rest, a[1], 1.0))
        lo, hi = _exp(_mul(b, _log(safe)))
        out_lo, out_hi = np.where(rest, lo, out_lo), np.where(rest, hi, out_hi)
    return out_lo, out_hi


def _int_pow(a: Pair, n: int) -> Pair:
    if n == 0:
        return np.ones_like(a[0]), np.ones_like(a[0])
    if n < 0:
        return _inv(_int_pow(a, -n))
    with np.errstate(over="ignore"):
        pa, pb = np.power(a[0], n), np.power(a[1], n)
    if n % 2:  # odd: increasing
        return _widen(pa, pb)
    lo, hi = _widen(np.minimum(pa, pb), np.maximum(pa, pb))
    straddle = (a[0] < 0.0) & (a[1] > 0.0)
    return np.where(straddle, 0.0, np.maximum(lo, 0.0)), hi


def _compare(strict: bool, swap: bool = False) -> Callable[[Pair, Pair], Pair]:
    """``a < b`` (or ``<=``) as a 0/1 interval: certain where the boxes are ordered."""
    def op(a: Pair, b: Pair) -> Pair:
        if swap:
            a, b = b, a
        true = (a[1] < b[0]) if strict else (a[1] <= b[0])
        false = (a[0] >= b[1]) if strict else (a[0] > b[1])
        return np.where(true, 1.0, 0.0), np.where(false, 0.0, 1.0)
    return op


def _if_else_zero(c: Pair, x: Pair) -> Pair:
    """``c != 0 ? x : 0``: x where c excludes 0, 0 where c is exactly 0, else hull of both."""
    surely = (c[0] > 0.0) | (c[1] < 0.0)
    never = (c[0] == 0.0) & (c[1] == 0.0)
    lo = np.where(surely, x[0], np.where(never, 0.0, np.minimum(x[0], 0.0)))
    hi = np.where(surely, x[1], np.where(never, 0.0, np.maximum(x[1], 0.0)))
    return lo, hi


def _sign(a: Pair) -> Pair:
    return np.sign(a[0]), np.sign(a[1])


_UNARY: dict[int, Callable[[Pair], Pair]] = {
    ca.OP_NEG: _neg, ca.OP_TWICE: _twice, ca.OP_SQ: _sq, ca.OP_INV: _inv, ca.OP_SQRT: _sqrt,
    ca.OP_SIN: _sin, ca.OP_COS: _cos, ca.OP_TAN: _tan, ca.OP_EXP: _exp, ca.OP_LOG: _log,
    ca.OP_FABS: _fabs, ca.OP_SIGN: _sign,
    ca.OP_ATAN: _monotone(np.arctan, -_PI_HI / 2, _PI_HI / 2),
    ca.OP_SINH: _monotone(np.sinh), ca.OP_TANH: _monotone(np.tanh, -1.0, 1.0),
    ca.OP_ASINH: _monotone(np.arcsinh), ca.OP_COSH: _cosh,
    ca.OP_ASIN: _domain(np.arcsin, -1.0, 1.0), ca.OP_ACOS: _acos,
    ca.OP_FLOOR: lambda a: (np.floor(a[0]), np.floor(a[1])),
    ca.OP_CEIL: lambda a: (np.ceil(a[0]), np.ceil(a[1])),
}
_BINARY: dict[int, Callable[[Pair, Pair], Pair]] = {
    ca.OP_ADD: _add, ca.OP_SUB: _sub, ca.OP_MUL: _mul, ca.OP_DIV: _div, ca.OP_POW: _pow,
    ca.OP_CONSTPOW: _pow, ca.OP_ATAN2: _atan2, ca.OP_FMIN: _fmin, ca.OP_FMAX: _fmax,
    ca.OP_LT: _compare(True), ca.OP_LE: _compare(False),
    ca.OP_IF_ELSE_ZERO: _if_else_zero,
}
_COPY = ca.OP_ASSIGN


class IntervalProgram:
    """Interval evaluation of a one-input (dense vector), one-output SX Function.

    ``evaluate(lo, hi)`` takes ``(N, n_in)`` bounds of N boxes and returns ``(N, rows, cols)``
    lower and upper bounds of the output (zero where the output is structurally zero). With
    ``constants=(k_lo, k_hi)`` the Function has a second input ``k`` held in those bounds
    for every box (exact constants a double cannot hold, :mod:`ioext_pin.engine.symbolic`).
    Raises :class:`UnsupportedOperation` (at construction) naming an opcode it cannot bound.
    """

    def __init__(self, fn: ca.Function,
                 constants: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        if not fn.is_a("SXFunction"):
            fn = fn.expand()
        n_in = 1 if constants is None else 2
        if fn.n_in() != n_in or fn.n_out() != 1:
            raise ValueError(f"{fn.name()}: interval evaluation needs one input (and a second "
                             "one with constants=) and one output")
        self._k = (np.zeros(0), np.zeros(0)) if constants is None else \
            (np.asarray(constants[0], float), np.asarray(constants[1], float))
        self.n_in = fn.nnz_in(0)
        sp = fn.sparsity_out(0)
        self.shape = (sp.size1(), sp.size2())
        rows, cols = sp.get_triplet()
        self._out_index = np.array(rows, int) + self.shape[0] * np.array(cols, int)
        self.n_work = fn.sz_w()
        self.opcodes: set[int] = set()
        program: list[tuple[int, tuple[int, ...], int, float]] = []
        for k in range(fn.n_instructions()):
            op = int(fn.instruction_id(k))
            self.opcodes.add(op)
            ins = tuple(int(v) for v in fn.instruction_input(k))
            outs = [int(v) for v in fn.instruction_output(k)]
            if op == ca.OP_INPUT:
                program.append((op, (ins[1],) if ins[0] == 0 else (-1 - ins[1],), outs[0], 0.0))
            elif op == ca.OP_OUTPUT:
                program.append((op, (ins[0],), outs[1], 0.0))
            elif op == ca.OP_CONST:
                program.append((op, (), outs[0], float(fn.instruction_constant(k))))
            elif op == ca.OP_PARAMETER:
                raise UnsupportedOperation(f"{fn.name()}: free parameter in the expression")
            elif op in _UNARY or op == _COPY:
                program.append((op, ins[:1], outs[0], 0.0))
            elif op in _BINARY:
                program.append((op, ins[:2], outs[0], 0.0))
            else:
                raise UnsupportedOperation(f"{fn.name()}: no interval inclusion for "
                                           f"{opcode_name(op)}")
        self._program = program

    def evaluate(self, lo: np.ndarray, hi: np.ndarray) -> Pair:
        """Bounds ``(Lo, Hi)``, each ``(N, rows, cols)``, of the output over N boxes."""
        lo, hi = np.atleast_2d(np.asarray(lo, float)), np.atleast_2d(np.asarray(hi, float))
        n_boxes = lo.shape[0]
        work: list[Pair] = [(np.empty(0), np.empty(0))] * self.n_work
        rows, cols = self.shape
        out_lo = np.zeros((rows * cols, n_boxes))
        out_hi = np.zeros((rows * cols, n_boxes))
        nz_lo = np.zeros((self._out_index.size, n_boxes))
        nz_hi = np.zeros((self._out_index.size, n_boxes))
        for op, ins, out, const in self._program:
            if op == ca.OP_INPUT and ins[0] < 0:  # a constant of the second input
                j = -1 - ins[0]
                work[out] = (np.full(n_boxes, self._k[0][j]), np.full(n_boxes, self._k[1][j]))
            elif op == ca.OP_INPUT:
                work[out] = (lo[:, ins[0]], hi[:, ins[0]])
            elif op == ca.OP_CONST:
                c = np.full(n_boxes, const)
                work[out] = (c, c)
            elif op == ca.OP_OUTPUT:
                nz_lo[out], nz_hi[out] = work[ins[0]]
            elif op == _COPY:
                work[out] = work[ins[0]]
            elif len(ins) == 1:
                work[out] = _UNARY[op](work[ins[0]])
            else:
                work[out] = _BINARY[op](work[ins[0]], work[ins[1]])
        out_lo[self._out_index], out_hi[self._out_index] = nz_lo, nz_hi
        shape = (cols, rows, n_boxes)
        return (out_lo.reshape(shape).transpose(2, 1, 0), out_hi.reshape(shape).transpose(2, 1, 0))

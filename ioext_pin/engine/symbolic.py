"""Exact symbolic rewriting of CasADi SX matrices (sympy), for tighter interval inclusions.

:func:`to_sympy` reads a one-input SX ``Function``'s instruction list into a sympy matrix in the
state symbols, every float constant as the exact rational it stores (no rounding).
:func:`reduce_trig` puts an expression in canonical form modulo ``cos(a)^2 + sin(a)^2 = 1`` for
every angle ``a`` it takes the sine or cosine of (``tan = sin / cos``): over a common
denominator, numerator and denominator are expanded in the symbols ``C_a = cos a``,
``S_a = sin a`` and every ``S_a^k`` becomes ``S_a^(k mod 2) (1 - C_a^2)^(k // 2)``. The ring
``Q[C, S] / (C^2 + S^2 - 1)`` has the basis ``C^i S^(0 or 1)``, so this form is unique: an
identity such as ``R^T R = I`` reduces to exactly zero, and ``R^T (R N)`` to ``N`` (an angle
the result no longer contains is gone from the expression graph, not only numerically).

:func:`to_casadi` turns a reduced sympy matrix back into an SX ``Function`` of ``(x, k)``:
rational constants a double cannot hold exactly become entries of the second input ``k``, with
the doubles just below and above them (``constants``), so that interval evaluation with ``k``
in ``[k_lo, k_hi]`` (:class:`~ioext_pin.engine.interval.IntervalProgram` ``constants=``)
encloses the exact rewritten matrix; the value at ``k_lo`` is within an ulp per constant.
Every step is exact rational arithmetic: the rewritten matrix equals the original one as a
function of the states, which is what a proof on it needs.
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction
from typing import Any

import casadi as ca
import numpy as np
import sympy as sp

__all__ = ["to_sympy", "reduce_trig", "trig_symbols", "to_casadi", "Rewritten"]

_UNARY = {ca.OP_NEG: lambda a: -a, ca.OP_SQ: lambda a: a ** 2, ca.OP_TWICE: lambda a: 2 * a,
          ca.OP_INV: lambda a: 1 / a, ca.OP_SIN: sp.sin, ca.OP_COS: sp.cos, ca.OP_TAN: sp.tan,
          ca.OP_SQRT: sp.sqrt}
_BINARY = {ca.OP_ADD: lambda a, b: a + b, ca.OP_SUB: lambda a, b: a - b,
           ca.OP_MUL: lambda a, b: a * b, ca.OP_DIV: lambda a, b: a / b}


def to_sympy(fn: ca.Function, symbols: Sequence[sp.Symbol]) -> sp.Matrix:
    """``fn`` (one dense input, one output; + - * /, sq, sqrt, sin, cos, tan) as a sympy
    matrix in ``symbols`` (one per input entry), constants exact; ValueError on another
    operation."""
    if not fn.is_a("SXFunction"):
        fn = fn.expand()
    work: list[Any] = [None] * fn.sz_w()
    values: list[Any] = [sp.Integer(0)] * fn.nnz_out(0)
    for k in range(fn.n_instructions()):
        op = int(fn.instruction_id(k))
        ins, outs = fn.instruction_input(k), fn.instruction_output(k)
        if op == ca.OP_INPUT:
            work[outs[0]] = symbols[ins[1]]
        elif op == ca.OP_OUTPUT:
            values[outs[1]] = work[ins[0]]
        elif op == ca.OP_CONST:
            work[outs[0]] = sp.Rational(Fraction(float(fn.instruction_constant(k))))
        elif op == ca.OP_ASSIGN:
            work[outs[0]] = work[ins[0]]
        elif op in _UNARY:
            work[outs[0]] = _UNARY[op](work[ins[0]])
        elif op in _BINARY:
            work[outs[0]] = _BINARY[op](work[ins[0]], work[ins[1]])
        else:
            raise ValueError(f"{fn.name()}: no exact rewriting of opcode {op}")
    sparsity = fn.sparsity_out(0)
    out = sp.zeros(sparsity.size1(), sparsity.size2())
    for value, i, j in zip(values, *sparsity.get_triplet()):
        out[i, j] = value
    return out


def trig_symbols(expr: sp.Basic) -> dict[sp.Symbol, tuple[sp.Symbol, sp.Symbol]]:
    """``{a: (C_a, S_a)}`` for every state ``a`` that ``expr`` takes a sine, cosine or tangent
    of; ValueError when the argument is not a state symbol."""
    angles = {f.args[0] for f in expr.atoms(sp.sin, sp.cos, sp.tan)}
    if not all(isinstance(a, sp.Symbol) for a in angles):
        raise ValueError("reduce_trig: sine or cosine of an expression that is not a state")
    return {a: (sp.Symbol(f"C_{a}"), sp.Symbol(f"S_{a}")) for a in angles}


def reduce_trig(expr: sp.Basic,
                names: dict[sp.Symbol, tuple[sp.Symbol, sp.Symbol]] | None = None) -> sp.Expr:
    """Canonical form of ``expr`` modulo ``C_a^2 + S_a^2 = 1`` (module docstring), in the
    symbols ``C_a``, ``S_a`` (``names``: angle -> (C_a, S_a); found in ``expr`` if None)."""
    names = trig_symbols(expr) if names is None else names
    sub: dict[sp.Basic, sp.Basic] = {}
    for a, (c, s) in names.items():
        sub.update({sp.cos(a): c, sp.sin(a): s, sp.tan(a): s / c})
    num, den = sp.fraction(sp.together(sp.sympify(expr).xreplace(sub)))

    def canonical(e: sp.Expr) -> sp.Expr:
        e = sp.expand(e)
        for c, s in names.values():
            poly = sp.Poly(e, s)
            e = sp.expand(sum(coef * s ** (k % 2) * (1 - c ** 2) ** (k // 2)
                              for (k,), coef in poly.terms()))
        return e

    num, den = canonical(num), canonical(den)
    if num == 0:
        return sp.Integer(0)
    return sp.cancel(num / den)


class Rewritten:
    """An SX ``Function`` ``(x, k) -> F`` with its constants' bounds ``k_lo <= k <= k_hi``
    (:func:`to_casadi`); ``point`` is ``x -> F(x, k_lo)`` for point values."""

    def __init__(self, fn: ca.Function, k_lo: np.ndarray, k_hi: np.ndarray) -> None:
        self.fn, self.k_lo, self.k_hi = fn, k_lo, k_hi
        x = ca.SX.sym("x", fn.nnz_in(0))
        self.point = ca.Function(f"{fn.name()}_point", [x], [fn(x, ca.DM(k_lo))])

    @property
    def constants(self) -> tuple[np.ndarray, np.ndarray]:
        return self.k_lo, self.k_hi


def to_casadi(matrix: sp.Matrix, symbols: Sequence[sp.Symbol],
              names: dict[sp.Symbol, tuple[sp.Symbol, sp.Symbol]], name: str) -> Rewritten:
    """The sympy ``matrix`` (in ``symbols`` and the ``C_a``, ``S_a`` of ``names``) as a
    :class:`Rewritten` SX Function of ``(x, k)`` (module docstring)."""
    x = ca.SX.sym("x", len(symbols))
    leaf: dict[sp.Symbol, Any] = {s: x[i] for i, s in enumerate(symbols)}
    for a, (c, s) in names.items():
        leaf[c], leaf[s] = ca.cos(leaf[a]), ca.sin(leaf[a])
    bounds: list[tuple[float, float]] = []
    k_syms: list[ca.SX] = []

    def constant(q: sp.Rational) -> Any:
        frac = Fraction(int(q.p), int(q.q))
        f = float(frac)
        if Fraction(f) == frac:
            return ca.SX(f)
        lo, hi = (f, float(np.nextafter(f, np.inf))) if Fraction(f) < frac else \
            (float(np.nextafter(f, -np.inf)), f)
        bounds.append((lo, hi))
        k_syms.append(ca.SX.sym(f"k{len(k_syms)}"))
        return k_syms[-1]

    def walk(e: sp.Basic) -> Any:
        if isinstance(e, sp.Symbol):
            return leaf[e]
        if isinstance(e, sp.Rational):
            return constant(e)
        if isinstance(e, sp.Add):
            terms = [walk(a) for a in e.args]
            return sum(terms[1:], terms[0])
        if isinstance(e, sp.Mul):
            factors = [walk(a) for a in e.args]
            out = factors[0]
            for f in factors[1:]:
                out = out * f
            return out
        if isinstance(e, sp.Pow) and e.exp.is_Integer:
            base, n = walk(e.base), int(e.exp)
            power = base if abs(n) == 1 else base ** abs(n)
            return 1 / power if n < 0 else power
        if isinstance(e, (sp.sin, sp.cos, sp.tan)):
            return {sp.sin: ca.sin, sp.cos: ca.cos, sp.tan: ca.tan}[type(e)](walk(e.args[0]))
        raise ValueError(f"to_casadi: cannot rewrite {type(e).__name__}")

    rows, cols = matrix.shape
    entries = [[ca.SX(0) if matrix[i, j] == 0 else ca.SX(walk(matrix[i, j]))
                for j in range(cols)] for i in range(rows)]
    out = ca.vertcat(*[ca.horzcat(*row) for row in entries])
    k = ca.vertcat(*k_syms) if k_syms else ca.SX(0, 1)
    lo = np.array([b[0] for b in bounds], float)
    hi = np.array([b[1] for b in bounds], float)
    return Rewritten(ca.Function(name, [x, k], [out]), lo, hi)

"""Exact symbolic rewriting of CasADi SX matrices (sympy), for tighter interval inclusions.

:func:`to_sympy` reads a one-input SX ``Function``'s instruction list into a sympy matrix in the
state symbols, every float constant as the exact rational it stores (no rounding).
:func:`reduce_trig` puts an expression in canonical form modulo ``cos(a)^2 + sin(a)^2 = 1`` for
every angle ``a`` it takes the sine or cosine of (``tan = sin / cos``): a fraction of polynomials
in the state symbols and ``C_a = cos a``, ``S_a = sin a`` (:class:`TrigRing`, sympy's sparse
``PolyRing`` over QQ) whose numerator has every ``S_a^k`` replaced by ``S_a^(k mod 2) (1 -
C_a^2)^(k // 2)``, whose denominator contains no ``S_a`` (both sides multiplied by its conjugate
``S_a -> -S_a`` otherwise), numerator and denominator divided by their gcd and normalised as
``sp.cancel`` does. The ring ``Q[C, S] / (C^2 + S^2 - 1)`` has the basis ``C^i S^(0 or 1)``, and
a denominator free of the ``S_a`` commutes with the reduction, so this form is unique: an
identity such as ``R^T R = I`` reduces to exactly zero, and ``R^T (R N)`` to ``N`` (an angle
the result no longer contains is gone from the expression graph, not only numerically).
Products are reduced as they are formed, in the ring, never as expanded expression trees.

:func:`to_casadi` turns a reduced sympy matrix back into an SX ``Function`` of ``(x, k)``:
rational constants a double cannot hold exactly become entries of the second input ``k``, with
the doubles just below and above them (``constants``), so that interval evaluation with ``k``
in ``[k_lo, k_hi]`` (:class:`~ioext_pin.engine.interval.IntervalProgram` ``constants=``)
encloses the exact rewritten matrix; the value at ``k_lo`` is within an ulp per constant.
Every step is exact rational arithmetic: the rewritten matrix equals the original one as a
function of the states, which is what a proof on it needs.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from fractions import Fraction
from typing import Any

import casadi as ca
import numpy as np
import sympy as sp
from sympy.polys.domains import QQ
from sympy.polys.orderings import lex
from sympy.polys.rings import PolyElement, PolyRing

__all__ = ["to_sympy", "reduce_trig", "trig_symbols", "TrigRing", "Frac", "to_casadi", "Rewritten"]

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
    symbols ``C_a``, ``S_a`` (``names``: angle -> (C_a, S_a); found in ``expr`` if None);
    ValueError on an operation other than + - * /, integer powers and sin/cos/tan of an angle
    of ``names``, ZeroDivisionError on a division by zero."""
    expr = sp.sympify(expr)
    names = trig_symbols(expr) if names is None else names
    ring = TrigRing(expr.free_symbols, names)
    return ring.to_expr(ring.from_expr(expr))


Frac = tuple[PolyElement, PolyElement]
"""A rational function as (numerator, denominator) in a :class:`TrigRing`'s ring."""


class TrigRing:
    """Exact rational functions of ``symbols`` and the ``C_a``, ``S_a`` of ``names``, as pairs of
    sparse polynomials over QQ (sympy's ``PolyRing``, generators in sympy's own order, that of
    ``sp.cancel``): every result has its denominator free of the ``S_a`` (multiplied by its
    conjugate ``S_a -> -S_a`` otherwise) and every ``S_a`` of degree at most one; :meth:`cancel`
    removes the common factor, which gives the canonical form of the module docstring. Products
    are reduced as they are formed, so no ``S_a^k`` with ``k > 2`` is ever expanded."""

    def __init__(self, symbols: Iterable[sp.Symbol],
                 names: dict[sp.Symbol, tuple[sp.Symbol, sp.Symbol]]) -> None:
        trig = [g for pair in names.values() for g in pair]
        pool = set(symbols) | set(names) | set(trig)
        gens = sp.Poly(sp.Add(*pool)).gens if pool else ()
        self.ring = PolyRing(gens, QQ, lex)
        index = {g: i for i, g in enumerate(gens)}
        self._gen = dict(zip(gens, self.ring.gens))
        self._trig = {a: (self._gen[c], self._gen[s]) for a, (c, s) in names.items()}
        self._pairs = [(index[c], index[s]) for c, s in names.values()]
        self._memo: dict[sp.Basic, Frac] = {}
        self._one_minus_c2: dict[tuple[int, int], PolyElement] = {}

    # -- conversion ------------------------------------------------------------------------

    def from_expr(self, expr: sp.Basic) -> Frac:
        """``expr`` (symbols, rationals, +, *, integer powers and sin/cos/tan of an angle of
        ``names``) as a :data:`Frac` reduced by :meth:`normal` (:meth:`cancel` makes it
        canonical); subexpressions converted once; ValueError on anything else,
        ZeroDivisionError on a negative power of zero."""
        memo = self._memo
        if expr in memo:
            return memo[expr]
        one = self.ring.one
        if expr.is_Symbol:
            if expr not in self._gen:
                raise ValueError(f"reduce_trig: unknown symbol {expr}")
            out = (self._gen[expr], one)
        elif expr.is_Rational:
            out = (self.ring.ground_new(QQ(int(expr.p), int(expr.q))), one)
        elif expr.is_Add:
            out = self.sum([self.from_expr(a) for a in expr.args])
        elif expr.is_Mul:
            out = self.product([self.from_expr(a) for a in expr.args])
        elif expr.is_Pow and expr.exp.is_Integer:
            out = self.power(self.from_expr(expr.base), int(expr.exp))
        elif isinstance(expr, (sp.sin, sp.cos, sp.tan)) and expr.args[0] in self._trig:
            c, s = self._trig[expr.args[0]]
            out = (s, one) if isinstance(expr, sp.sin) else (c, one) \
                if isinstance(expr, sp.cos) else (s, c)
        else:
            raise ValueError(f"reduce_trig: no exact ring form of {type(expr).__name__}")
        memo[expr] = out
        return out

    def to_expr(self, frac: Frac) -> sp.Expr:
        """The canonical ``frac`` as a sympy expression (``numerator / denominator``, as
        ``sp.cancel`` writes it)."""
        num, den = self.cancel(frac)
        if not num:
            return sp.Integer(0)
        return num.as_expr() / den.as_expr()

    def matrix(self, m: sp.Matrix) -> list[list[Frac]]:
        """The entries of the sympy matrix ``m`` (:meth:`from_expr`), row by row."""
        return [[self.from_expr(m[i, j]) for j in range(m.shape[1])] for i in range(m.shape[0])]

    def to_matrix(self, rows: Sequence[Sequence[Frac]]) -> sp.Matrix:
        """A matrix of :data:`Frac` as a sympy matrix of canonical expressions."""
        return sp.Matrix([[self.to_expr(e) for e in row] for row in rows])

    def matmul(self, a: Sequence[Sequence[Frac]], b: Sequence[Sequence[Frac]]) -> list[list[Frac]]:
        """The matrix product ``a b``, every entry canonical."""
        return [[self.cancel(self.sum([self.product([row[k], b[k][j]]) for k in range(len(b))
                                       if row[k][0] and b[k][j][0]]))
                 for j in range(len(b[0]))] for row in a]

    def inverse_matrix(self, a: Sequence[Sequence[Frac]]) -> list[list[Frac]]:
        """``a^-1`` by Gauss-Jordan elimination on canonical entries (a pivot is zero only when
        it reduces to zero); ZeroDivisionError when ``a`` is singular."""
        n, one, zero = len(a), (self.ring.one, self.ring.one), (self.ring.zero, self.ring.one)
        aug = [[self.cancel(e) for e in row] + [one if i == j else zero for j in range(n)]
               for i, row in enumerate(a)]
        for col in range(n):
            pivot = next((r for r in range(col, n) if aug[r][col][0]), None)
            if pivot is None:
                raise ZeroDivisionError("inverse_matrix: singular matrix")
            aug[col], aug[pivot] = aug[pivot], aug[col]
            scale = self.inverse(aug[col][col])
            aug[col] = [self.cancel(self.product([scale, e])) for e in aug[col]]
            for r in range(n):
                f = aug[r][col]
                if r != col and f[0]:
                    aug[r] = [self.cancel(self.sum([e, self.product([(-f[0], f[1]), p])]))
                              for e, p in zip(aug[r], aug[col])]
        return [row[n:] for row in aug]

    # -- arithmetic (results canonical up to the common factor: see cancel) ------------------

    def sum(self, terms: Sequence[Frac]) -> Frac:
        """``sum(terms)``, reduced."""
        num, den = self.ring.zero, self.ring.one
        for n, d in terms:
            if d == den:
                num = num + n
            else:
                num, den = num * d + n * den, den * d
        return self.normal((num, den))

    def product(self, factors: Sequence[Frac]) -> Frac:
        """The product of ``factors``, reduced."""
        num, den = self.ring.one, self.ring.one
        for n, d in factors:
            num, den = self.reduce(num * n), den * d
        return self.normal((num, den))

    def power(self, frac: Frac, k: int) -> Frac:
        """``frac ** k`` (``k`` an integer; ZeroDivisionError for ``0 ** -k``)."""
        num, den = frac if k >= 0 else self.inverse(frac)
        out = (self.ring.one, self.ring.one)
        for _ in range(abs(k)):
            out = self.product([out, (num, den)])
        return out

    def inverse(self, frac: Frac) -> Frac:
        """``1 / frac``, its denominator made free of every ``S_a``; ZeroDivisionError for 0."""
        num, den = frac
        if not num:
            raise ZeroDivisionError("reduce_trig: division by an expression that reduces to 0")
        return self.normal((den, num))

    def normal(self, frac: Frac) -> Frac:
        """``frac`` with its numerator reduced, its denominator free of every ``S_a`` and a
        constant denominator folded into the numerator (no gcd: :meth:`cancel`)."""
        num, den = frac
        den = self.reduce(den)
        for _, s in self._pairs:
            if any(m[s] for m in den.itermonoms()):
                conj = den.ring({m: -v if m[s] % 2 else v for m, v in den.items()})
                num, den = num * conj, self.reduce(den * conj)
        num = self.reduce(num)
        if den.is_ground:
            return num.quo_ground(den.LC), self.ring.one
        return num, den

    def cancel(self, frac: Frac) -> Frac:
        """``frac`` without common factor, numerator and denominator normalised as
        ``sp.cancel`` does (``PolyElement.cancel``): the canonical form."""
        num, den = self.normal(frac)
        if not num:
            return num, self.ring.one
        return num.cancel(den)

    def reduce(self, poly: PolyElement) -> PolyElement:
        """``poly`` with every ``S_a^k`` (``k >= 2``) replaced by ``S_a^(k mod 2) (1 -
        C_a^2)^(k // 2)``."""
        pairs = self._pairs
        if not any(m[s] > 1 for m in poly.itermonoms() for _, s in pairs):
            return poly
        out = self.ring.zero
        plain: dict[tuple[int, ...], Any] = {}
        for monom, coeff in poly.items():
            factors = [(c, monom[s] // 2) for c, s in pairs if monom[s] > 1]
            if not factors:
                plain[monom] = coeff
                continue
            m = list(monom)
            for _, s in pairs:
                m[s] %= 2
            term = self.ring({tuple(m): coeff})
            for c, k in factors:
                term = term * self._power_of_one_minus_c2(c, k)
            out = out + term
        return out + self.ring(plain)

    def _power_of_one_minus_c2(self, c: int, k: int) -> PolyElement:
        key = (c, k)
        if key not in self._one_minus_c2:
            self._one_minus_c2[key] = (self.ring.one - self.ring.gens[c] ** 2) ** k
        return self._one_minus_c2[key]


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

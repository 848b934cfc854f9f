"""The first implementation of the exact body-frame rewriting, kept as the slow reference of
``tests/test_trig_reduction.py``: :func:`reduce_trig` on sympy expression trees (``together``,
``expand`` per angle, ``cancel``) and :func:`body_matrices`, the ``Γ_b`` and ``Â`` that
``ioext_pin.engine.frame`` derived with it (sympy matrices; ``None`` where it refused).
Not product code: it is what the ring-based implementation must reproduce exactly."""

from __future__ import annotations

from typing import Any

import numpy as np
import sympy as sp

from ioext_pin.engine.frame import sympy_inputs
from ioext_pin.engine.symbolic import trig_symbols


def reduce_trig(expr: sp.Basic,
                names: dict[sp.Symbol, tuple[sp.Symbol, sp.Symbol]] | None = None) -> sp.Expr:
    """Canonical form of ``expr`` modulo ``C_a^2 + S_a^2 = 1`` (the original Expr version)."""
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


def body_matrices(problem: Any) -> tuple[sp.Matrix, sp.Matrix] | None:
    """``(Γ_b, Â)`` of ``problem`` as the original ``frame._derive`` computed them (sympy
    matrices in the state symbols and ``C_a``, ``S_a``), or None where it gave no rewriting."""
    inputs = sympy_inputs(problem)
    if inputs is None:
        return None
    rows, Ms, As, Rs, names = inputs
    reduce = np.vectorize(lambda e: reduce_trig(e, names), otypes=[object])
    if any(e != 0 for e in reduce(np.array(Rs.T * Rs - sp.eye(len(rows)), dtype=object)).ravel()):
        return None

    def rotated(mat: sp.Matrix) -> sp.Matrix:
        Q = sp.eye(mat.shape[0])
        for a, i in enumerate(rows):
            for b, j in enumerate(rows):
                Q[i, j] = Rs[a, b]
        return sp.Matrix(reduce(np.array(Q.T * mat, dtype=object)))

    N, Ah = rotated(Ms), rotated(As)
    p1 = problem.p1
    block = sp.eye(N.shape[1])
    block[:p1, :p1] = Ah.inv(method="LU")
    Gb = sp.Matrix(reduce(np.array(N * block, dtype=object)))
    return Gb, Ah

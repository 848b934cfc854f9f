"""Lie derivatives of output functions along control-affine vector fields (CasADi SX).

For ``x' = f(x) + G(x) u`` and a scalar output ``h(x)`` the chain ``L_f^k h`` and the input terms
``L_G L_f^k h = [L_g1 L_f^k h, ..., L_gp L_f^k h]`` are computed with one forward-mode
Jacobian-vector product per order (``casadi.jtimes`` with the directions ``[f, G]``), so no full
Jacobian of a vector field is ever formed and the expression graph stays small.
:func:`input_rows` derives several outputs' chains together (one product per order for all of
them): the subexpressions the chains share (the derivatives of ``f`` and ``G`` along ``f``) are
built once, where one :class:`LieChain` per output builds them once per output.

A term is *structurally zero* when CasADi's simplification reduces every entry to the constant 0
(it folds ``0*a``, ``a-a`` and the structural zeros of sparse matrices); anything else is decided
numerically by :mod:`ioext_pin.engine.theorem` over envelope samples.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

__all__ = ["LieChain", "input_rows", "lie_derivatives", "is_structural_zero"]


def lie_derivatives(phi: ca.SX, x: ca.SX, f: ca.SX, G: ca.SX) -> tuple[ca.SX, ca.SX]:
    """``(L_f phi, L_G phi)`` of a scalar ``phi(x)``: a scalar and a ``1 x p`` row."""
    both = ca.jtimes(phi, x, ca.horzcat(f, G))
    return both[0, 0], both[0, 1:]


def input_rows(h: Sequence[ca.SX], x: ca.SX, f: ca.SX, G: ca.SX, orders: Sequence[int]
               ) -> list[list[ca.SX]]:
    """``rows[i][k] = L_G L_f^k h_i`` (``1 x p``) for ``k < orders[i]``: the rows of one
    :class:`LieChain` per output, derived with one ``jtimes`` per order over every output still
    short of its order. Forward-mode products compute each entry by the same operations either
    way, so the values are the chains' own; only the shared subexpressions are built once
    (a graph a third the size for the aerial manipulators' compact chains)."""
    drift = [ca.SX(hi) for hi in h]
    rows: list[list[ca.SX]] = [[] for _ in h]
    for k in range(max(orders, default=0)):
        todo = [i for i, r in enumerate(orders) if k < r]
        both = ca.jtimes(ca.vertcat(*[drift[i] for i in todo]), x, ca.horzcat(f, G))
        for j, i in enumerate(todo):
            drift[i] = both[j, 0]
            rows[i].append(both[j, 1:])
    return rows


def is_structural_zero(expr: ca.SX) -> bool:
    """True when every entry of ``expr`` simplifies to the constant zero."""
    expr = ca.simplify(ca.SX(expr))
    return all(expr.nz[k].is_zero() for k in range(expr.nnz()))


class LieChain:
    """The Lie chain of one scalar output, extended on demand.

    ``drift(k)`` is ``L_f^k h`` and ``inputs(k)`` is the ``1 x p`` row ``L_G L_f^k h``.
    """

    def __init__(self, h: ca.SX, x: ca.SX, f: ca.SX, G: ca.SX) -> None:
        self._x, self._f, self._G = x, f, G
        self._drift: list[ca.SX] = [ca.SX(h)]
        self._inputs: list[ca.SX] = []

    def _extend(self, k: int) -> None:
        while len(self._inputs) <= k:
            lf, lg = lie_derivatives(self._drift[-1], self._x, self._f, self._G)
            self._drift.append(lf)
            self._inputs.append(lg)

    def drift(self, k: int) -> ca.SX:
        """``L_f^k h`` (scalar SX)."""
        if k > 0:
            self._extend(k - 1)
        return self._drift[k]

    def inputs(self, k: int) -> ca.SX:
        """``L_G L_f^k h`` (``1 x p`` SX row)."""
        self._extend(k)
        return self._inputs[k]

    def structural_relative_degree(self, limit: int) -> int | None:
        """Smallest ``r <= limit`` with ``L_G L_f^(r-1) h`` not structurally zero, else None."""
        for k in range(limit):
            if not is_structural_zero(self.inputs(k)):
                return k + 1
        return None

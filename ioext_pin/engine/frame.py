"""Γ and the internal A rewritten in the body frame: the same singular values, fewer states.

When the first primary outputs are a world-frame vector (a platform's velocity ``v``) with the
body-to-world rotation ``R(x)`` (``problem.frame_rotation = (rows, R)``), the open-loop
decoupling matrix ``M`` (``Γ = [M1 A^-1, M2]``) and the internal ``A`` have ``R`` as a left
factor of those rows: ``M = Q N``, ``A = Q_A Â`` with ``Q = blockdiag(R on rows)``, and

    Γ = Q Γ_b blockdiag(Q_A^T, I),    Γ_b = N blockdiag(Â^-1, I).

:func:`reduce_frame` computes ``N = Q^T M``, ``Â = Q_A^T A`` and ``Γ_b`` exactly with
:mod:`ioext_pin.engine.symbolic` (sympy, exact rationals, canonical modulo ``cos^2 + sin^2 =
1``): an identity, not an approximation, checked to hold only after ``R^T R - I`` has reduced to
exactly zero (``R`` orthogonal); the angles that cancel (yaw, and roll and pitch in the velocity
rows of the paper's platform) leave the expression graph, so a proof runs over fewer states on
expressions of tens instead of hundreds of operations. With the equilibration's positive
diagonal scales ``S_r``, ``S_c`` (powers of two), ``S_r Q S_r^-1`` has ``sigma_min >= kappa(S_r)
= min / max`` of the rotated rows' scales, so

    sigma_min(S_r Γ S_c) >= kappa(S_r) kappa(S_c) sigma_min(S_r Γ_b S_c)

(``kappa(S_c)`` over the rotated columns; ``= 1`` when those scales are equal), and likewise
``sigma_min(S_r A S_c) >= kappa(S_r) sigma_min(S_r Â S_c)``. ``None`` when a problem has no
``frame_rotation``, no open-loop factor, or an expression sympy cannot take exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from ioext_pin.engine.symbolic import Rewritten

if TYPE_CHECKING:       # sympy only when a rewriting is derived
    import sympy as sp

    from ioext_pin.engine.symbolic import Frac

TrigNames = dict[Any, tuple[Any, Any]]
"""angle symbol -> (C_a, S_a) (:func:`ioext_pin.engine.symbolic.trig_symbols`)."""

__all__ = ["FrameReduction", "reduce_frame", "body_matrices", "sympy_inputs", "kappa"]


@dataclass(frozen=True)
class FrameReduction:
    """``Γ_b`` and ``Â`` (module docstring) and the rotated rows (of Γ and of A; the same
    indices are Γ's rotated columns)."""

    gamma: Rewritten
    internal: Rewritten
    rows: tuple[int, ...]


def kappa(scale: np.ndarray, rows: tuple[int, ...]) -> float:
    """``min / max`` of ``scale`` over ``rows`` (1 for no rows): a power of two when the scales
    are, so multiplying by it is exact."""
    if not rows:
        return 1.0
    block = np.asarray(scale, float)[list(rows)]
    return float(block.min() / block.max())


def reduce_frame(problem: Any) -> FrameReduction | None:
    """The body-frame rewriting of ``problem``'s Γ and internal A (module docstring); derived
    once per problem (some 0.05 s of sympy's polynomial rings) and kept on it."""
    cached = problem.__dict__.get("_frame_reduction", False)
    if cached is not False:
        return cached
    import sympy as sp
    try:
        out = _derive(problem)
    except (ValueError, ZeroDivisionError, sp.PolynomialError):
        out = None  # an expression sympy cannot take exactly, or A not invertible symbolically
    problem.__dict__["_frame_reduction"] = out
    return out


def sympy_inputs(problem: Any) -> tuple[tuple[int, ...], sp.Matrix, sp.Matrix, sp.Matrix,
                                        TrigNames] | None:
    """``(rows, M, A, R, names)`` of ``problem``: the rotated rows, the open-loop factor ``M``,
    the internal ``A`` and the rotation ``R`` as sympy matrices in the state symbols
    (:func:`~ioext_pin.engine.symbolic.to_sympy`, constants exact) and the angles' ``C_a``,
    ``S_a``; None without ``frame_rotation`` or open-loop factor, or with rows that do not fit."""
    spec = getattr(problem, "frame_rotation", None)
    M = getattr(problem, "open_loop_M", None)
    if spec is None or M is None:
        return None
    rows, R = tuple(int(i) for i in spec[0]), spec[1]
    if not rows or max(rows) >= problem.p1 or R.shape != (len(rows), len(rows)):
        return None
    import sympy as sp

    from ioext_pin.engine.symbolic import to_sympy, trig_symbols

    x = problem.system.x
    symbols = sp.symbols(list(problem.state_names))
    Ms = to_sympy(ca.Function("M", [x], [M]), symbols)
    As = to_sympy(problem.internal_A_fn, symbols)
    Rs = to_sympy(ca.Function("R", [x], [R]), symbols)
    return rows, Ms, As, Rs, trig_symbols(sp.Tuple(*Ms, *As, *Rs))


def body_matrices(problem: Any) -> tuple[sp.Matrix, sp.Matrix, TrigNames] | None:
    """``(Γ_b, Â, names)`` of ``problem`` (module docstring): sympy matrices of canonical
    expressions in the state symbols and the ``C_a``, ``S_a`` of ``names`` (angle -> (C_a,
    S_a)); None without a rewriting (:func:`sympy_inputs`, or ``R`` not orthogonal). Computed
    in one :class:`~ioext_pin.engine.symbolic.TrigRing`: every entry converted once, the
    products and the inverse of ``Â`` formed on reduced polynomials."""
    inputs = sympy_inputs(problem)
    if inputs is None:
        return None
    import sympy as sp

    from ioext_pin.engine.symbolic import TrigRing

    rows, Ms, As, Rs, names = inputs
    ring = TrigRing(sp.symbols(list(problem.state_names)), names)
    r = ring.matrix(Rs)
    rt = [list(col) for col in zip(*r)]
    gram = ring.matmul(rt, r)
    if any(e[0] != (1 if i == j else 0) or e[1] != 1
           for i, row in enumerate(gram) for j, e in enumerate(row)):
        return None  # not orthogonal: no rewriting

    def rotated(mat: sp.Matrix) -> list[list[Frac]]:
        out = ring.matrix(mat)
        for i, new in zip(rows, ring.matmul(rt, [out[j] for j in rows])):
            out[i] = new
        return [[ring.cancel(e) for e in row] for row in out]

    N, Ah = rotated(Ms), rotated(As)
    p1 = problem.p1
    left = ring.matmul([row[:p1] for row in N], ring.inverse_matrix(Ah))
    Gb = [head + row[p1:] for head, row in zip(left, N)]
    return ring.to_matrix(Gb), ring.to_matrix(Ah), names


def _derive(problem: Any) -> FrameReduction | None:
    matrices = body_matrices(problem)
    if matrices is None:
        return None
    import sympy as sp

    from ioext_pin.engine.symbolic import to_casadi

    Gb, Ah, names = matrices
    symbols = sp.symbols(list(problem.state_names))
    return FrameReduction(to_casadi(Gb, symbols, names, "Gamma_body"),
                          to_casadi(Ah, symbols, names, "internal_A_body"),
                          tuple(int(i) for i in problem.frame_rotation[0]))

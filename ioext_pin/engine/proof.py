"""Branch and bound: a rigorous lower bound of sigma_min of a matrix function over a box of states.

For a matrix function ``F(x)`` (a CasADi SX ``Function``, p x m with p <= m: ``sigma_min`` is the
p-th singular value, positive iff ``F`` has full row rank) and the box ``lo <= x <= hi``,
:func:`prove_full_rank` answers

- ``"proven"``: ``sigma_min(S_r F(x) S_c) >= bound > threshold`` for every ``x`` in the box;
- ``"violated"``: a state ``x`` in the box with ``sigma_min(S_r F(x) S_c) <= threshold`` (found at
  a box centre, then polished by local minimisation with ``scipy.optimize.minimize``);
- ``"undecided"``: neither within the budget (boxes, depth, seconds); the volume fraction left
  open and the smallest bound found are reported, never rounded up to proven.

``S_r``, ``S_c`` are fixed positive diagonal scalings (the caller's equilibration, see
:mod:`ioext_pin.engine.operating`; ones by default). The search runs only over the states ``F``
depends on (read from the expression graph with ``casadi.which_depends``); the others cannot
change ``F``. Per box, :class:`~ioext_pin.engine.interval.IntervalProgram` gives entrywise bounds
``[L, U]`` of ``S_r F S_c`` (outward-rounded); with the midpoint ``M = (L + U) / 2`` and radius
``R = max(U - M, M - L)`` (rounded up), every ``F(x)`` in the box is ``M + E`` with
``|E_ij| <= R_ij``, and Weyl's inequality for singular values gives

    sigma_min(M + E) >= sigma_min(M) - ||E||_2 >= sigma_min(M) - ||R||_F.

``sigma_min(M)`` comes from ``numpy.linalg.svd`` (LAPACK, backward stable: the computed values
are the exact ones of ``M + dM`` with ``||dM||_2`` a small multiple of ``eps ||M||_2``), so the
bound subtracts the allowance :data:`SVD_ALLOWANCE` ``* max(p, m)^2 * eps * ||M||_F`` and is
rounded down. A box whose bound is at most ``threshold`` is bisected along the state whose
half width contributes most to the mean-value form's ``eta`` (:func:`centered_terms`; its
widest side, relative to the whole box, where that form is undefined). Once every box is above
the threshold, the boxes whose bound is the current minimum are refined until their bound is
at least ``tightness`` times ``sigma_min`` at the box centre,
or until the smallest bound is at least ``tightness / (2 - tightness)`` times the smallest
``sigma_min`` evaluated at a point (box centres and polished states: an upper bound of the true
minimum, up to LAPACK's rounding), whichever comes first: the reported
bound is then within a factor ``(2 - tightness) / tightness`` (3 for the default 0.5) of the
true minimum of ``sigma_min`` over the box.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache
from typing import Any

import casadi as ca
import numpy as np

from ioext_pin.engine.interval import IntervalProgram, UnsupportedOperation, next_down, next_up
from ioext_pin.outputs import finite_or_none

__all__ = ["ProofBudget", "ProofResult", "Counterexample", "prove_full_rank", "depends_on",
           "point_values", "box_bounds",
           "SVD_ALLOWANCE", "POLISH_DROP", "DEFAULT_TIGHTNESS", "STATUSES"]

SVD_ALLOWANCE = 16.0
#: A box centre's sigma_min is polished (local minimisation towards a counterexample) when it
#: is at most this share of the value last polished (and always when at most the threshold).
POLISH_DROP = 0.5
DEFAULT_TIGHTNESS = 0.5
STATUSES = ("proven", "violated", "undecided")
_EPS = float(np.finfo(float).eps)
_TINY_NORMAL = float(np.finfo(float).tiny)


@dataclass(frozen=True)
class ProofBudget:
    """Limits of the search: boxes evaluated, bisections per box, ``seconds`` of CPU time of
    this process (stable on a shared machine, unlike wall-clock time), and the number of boxes
    evaluated per vectorised batch."""

    max_boxes: int = 400_000
    max_depth: int = 60
    seconds: float = 30.0
    batch: int = 2048


@dataclass(frozen=True)
class Counterexample:
    """A state (SI, every state name) where the scaled ``sigma_min`` is at most the threshold."""

    state: dict[str, float]
    sigma_min: float

    def to_dict(self) -> dict[str, Any]:
        return {"state": self.state, "sigma_min": self.sigma_min}


@dataclass(frozen=True)
class ProofResult:
    """Outcome of :func:`prove_full_rank` (see the module docstring)."""

    status: str
    bound: float | None          # proven: sigma_min >= bound everywhere; else smallest bound
    threshold: float
    boxes: int                   # boxes evaluated
    depth: int                   # deepest bisection level reached
    seconds: float
    open_fraction: float         # volume share (of the searched sub-box) left undecided
    depends_on: tuple[str, ...]
    counterexample: Counterexample | None = None
    message: str = ""
    smallest_seen: float | None = field(default=None)  # smallest point value of sigma_min
    tight: bool = False          # proven and refined until within the stated factor
    cached: str | None = None    # the key when read from the proof cache (engine.proof_cache)

    @property
    def factor(self) -> float | None:
        """When ``tight``: the true minimum of sigma_min is at most ``factor * bound``."""
        return (2.0 - DEFAULT_TIGHTNESS) / DEFAULT_TIGHTNESS if self.tight else None

    def to_dict(self) -> dict[str, Any]:
        return {"status": self.status, "bound": finite_or_none(self.bound),
                "threshold": self.threshold, "boxes": self.boxes, "depth": self.depth,
                "seconds": round(self.seconds, 4),
                "open_fraction": finite_or_none(self.open_fraction),
                "depends_on": list(self.depends_on),
                "smallest_sigma_min_seen": finite_or_none(self.smallest_seen),
                "tight": self.tight, "factor": self.factor,
                "counterexample": None if self.counterexample is None
                else self.counterexample.to_dict(),
                "message": self.message, "cached": self.cached is not None,
                "cache_key": self.cached}


def depends_on(fn: ca.Function) -> np.ndarray:
    """Indices of the entries of ``fn``'s (only) input its output depends on (expression
    graph, ``casadi.which_depends``)."""
    x = fn.sx_in(0)
    expr = fn.call([x] + [fn.sx_in(i) for i in range(1, fn.n_in())])[0]
    if expr.nnz() == 0:
        return np.zeros(0, int)
    flags = ca.which_depends(ca.vec(expr), x, 1, False)  # per entry of x
    assert len(flags) == x.nnz()
    return np.flatnonzero(np.asarray(flags, bool))


def _scaled_bounds(Lo: np.ndarray, Hi: np.ndarray, rows: np.ndarray,
                   cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of ``diag(rows) [Lo, Hi] diag(cols)`` (positive scales), rounded outwards."""
    if np.all(rows == 1.0) and np.all(cols == 1.0):
        return Lo, Hi
    s = rows[:, None] * cols[None, :] if rows.ndim == 1 else rows * cols
    if np.all(np.frexp(s)[0] == 0.5) and np.all(s > 0):
        # powers of two (the equilibration's): the products are exact unless they leave the
        # normal range, where one ulp outwards covers the subnormal rounding
        with np.errstate(over="ignore"):
            lo, hi = Lo * s, Hi * s
        big = float(np.finfo(float).max)  # an overflow towards the inside is not a bound
        lo = np.where(np.isposinf(lo) & np.isfinite(Lo), big, lo)
        hi = np.where(np.isneginf(hi) & np.isfinite(Hi), -big, hi)
        small = _TINY_NORMAL
        return (np.where(np.abs(lo) < small, next_down(lo), lo),
                np.where(np.abs(hi) < small, next_up(hi), hi))
    s_hi = np.nextafter(s, np.inf)
    lo = np.where(Lo >= 0, Lo * s, Lo * s_hi)
    hi = np.where(Hi >= 0, Hi * s_hi, Hi * s)
    return np.nextafter(lo, -np.inf), np.nextafter(hi, np.inf)


def box_bounds(Lo: np.ndarray, Hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per box: a rigorous lower bound of ``sigma_min`` over the entrywise bounds ``[Lo, Hi]``
    (N, p, m), and (an estimate of) ``sigma_min`` of their midpoint ``M``.

    The bound is the larger of

    - Weyl's ``sigma_min(M) - ||R||_F``, with ``sigma_min(M)^2 = lambda_min(M M^T)`` from
      ``numpy.linalg.eigvalsh`` minus the allowance :data:`SVD_ALLOWANCE` ``* max(p, m)^2 * eps
      * ||M||_F^2`` (forming ``M M^T`` and the symmetric eigensolver are backward stable with
      errors a small multiple of ``eps ||M||^2``);
    - the preconditioned ``(1 - || |I - M Y| + R |Y| ||_F) / ||Y||_2`` for ``Y = M^T (M M^T)^-1``
      (any ``Y`` works: ``F Y = I + (M Y - I) + E Y`` for ``F = M + E``, and ``sigma_p(F) ||Y||_2
      >= sigma_min(F Y)``), with ``||Y||_2 <= min(||Y||_F, sqrt(||Y||_1 ||Y||_inf))``; far
      tighter than Weyl when the entries that vary most meet small entries of ``Y``.

    Every norm is rounded up by a relative ``4 (p m + 2) eps`` and the result one ulp down.
    """
    n, p, m = Lo.shape
    finite = np.isfinite(Lo).all(axis=(1, 2)) & np.isfinite(Hi).all(axis=(1, 2))
    Lo = np.where(finite[:, None, None], Lo, 0.0)
    Hi = np.where(finite[:, None, None], Hi, 0.0)
    M = 0.5 * Lo + 0.5 * Hi
    R = np.maximum(next_up(np.maximum(Hi - M, M - Lo)), 0.0)
    up = 1.0 + 4.0 * (p * m + 2) * _EPS
    G = M @ M.transpose(0, 2, 1)
    lam = np.linalg.eigvalsh(G)[:, 0]
    frob_m2 = np.sum(M * M, axis=(1, 2)) * up
    allowance = SVD_ALLOWANCE * max(p, m) ** 2 * _EPS * frob_m2
    smin_lo = np.sqrt(np.maximum(lam - allowance, 0.0)) * (1.0 - 4.0 * _EPS)
    frob_r = np.sqrt(np.sum(R * R, axis=(1, 2))) * up
    weyl = smin_lo - frob_r
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ok = lam > allowance
        Gs = np.where(ok[:, None, None], G, np.eye(p)[None])
        Y = M.transpose(0, 2, 1) @ np.linalg.inv(Gs)
        absY = np.abs(Y)
        ER = (np.abs(np.eye(p)[None] - M @ Y) + R @ absY) * up * up
        eta = _norm2_upper(ER) * up
        norm1 = absY.sum(axis=1).max(axis=1) * up
        norm_inf = absY.sum(axis=2).max(axis=1) * up
        y2 = np.minimum(np.sqrt(np.sum(absY * absY, axis=(1, 2))), np.sqrt(norm1 * norm_inf))
        pre = np.where(ok & (eta < 1.0), (1.0 - eta) / (y2 * up * up), -np.inf)
    pre = np.where(np.isfinite(pre), pre, -np.inf)
    bound = np.nextafter(np.maximum(weyl, pre) * (1.0 - 4.0 * _EPS), -np.inf)
    bound = np.where(finite & np.isfinite(bound), bound, -np.inf)
    return bound, np.where(finite, np.sqrt(np.maximum(lam, 0.0)), np.nan)


def centered_bounds(Lc: np.ndarray, Hc: np.ndarray, JL: np.ndarray, JH: np.ndarray,
                    h: np.ndarray) -> np.ndarray:
    """Per box: a rigorous lower bound of ``sigma_min`` from the mean-value form.

    ``[Lc, Hc]`` (N, p, m) encloses ``F(c)`` at the box centre, ``[JL, JH]`` (N, p, m, d) the
    partial derivatives over the box, ``h`` (N, d) the half widths (``|x - c| <= h``). With
    ``M = mid [Lc, Hc]``, ``Rc`` its radius, ``J_k = Jm_k +- Jr_k`` and ``Y = M^T (M M^T)^-1``,
    every ``F(x)`` in the box satisfies ``F(x) Y = M Y + (F(c) - M) Y + sum_k D_k Y (x_k - c_k)``
    with ``|D_k - Jm_k| <= Jr_k`` entrywise (mean value theorem per entry), so

        || F(x) Y - I ||_2 <= eta = || |M Y - I| + Rc |Y| + sum_k (|Jm_k Y| + Jr_k |Y|) h_k ||_F

    and ``sigma_p(F(x)) >= (1 - eta) / ||Y||_2``. The products ``Jm_k Y`` keep their
    cancellations (a rotation's derivative times its inverse), which makes this far tighter
    than the entrywise bounds of :func:`box_bounds` on ill-conditioned matrices.
    """
    return centered_terms(Lc, Hc, JL, JH, h)[0]


def centered_terms(Lc: np.ndarray, Hc: np.ndarray, JL: np.ndarray, JH: np.ndarray,
                   h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`centered_bounds` and, per box and state (N, d), the share of ``eta`` that state's
    half width contributes (``|| |Jm_k Y| + Jr_k |Y| ||_F h_k``; NaN where the form is not
    defined): the state to bisect is the one that widens the bound most."""
    n, p, m = Lc.shape
    finite = (np.isfinite(Lc).all(axis=(1, 2)) & np.isfinite(Hc).all(axis=(1, 2))
              & np.isfinite(JL).all(axis=(1, 2, 3)) & np.isfinite(JH).all(axis=(1, 2, 3)))
    z3, z4 = finite[:, None, None], finite[:, None, None, None]
    Lc, Hc = np.where(z3, Lc, 0.0), np.where(z3, Hc, 0.0)
    JL, JH = np.where(z4, JL, 0.0), np.where(z4, JH, 0.0)
    up = 1.0 + 4.0 * (p * m + 2) * _EPS
    M = 0.5 * Lc + 0.5 * Hc
    Rc = np.maximum(next_up(np.maximum(Hc - M, M - Lc)), 0.0)
    Jm = 0.5 * JL + 0.5 * JH
    Jr = np.maximum(next_up(np.maximum(JH - Jm, Jm - JL)), 0.0)
    G = M @ M.transpose(0, 2, 1)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        lam = np.linalg.eigvalsh(G)[:, 0]
        ok = finite & (lam > SVD_ALLOWANCE * max(p, m) ** 2 * _EPS * np.sum(M * M, axis=(1, 2)))
        Y = M.transpose(0, 2, 1) @ np.linalg.inv(np.where(ok[:, None, None], G, np.eye(p)[None]))
        absY = np.abs(Y)
        err = np.abs(np.eye(p)[None] - M @ Y) + Rc @ absY
        Jt = np.moveaxis(Jm, 3, 1)                      # (N, d, p, m)
        # |Jm_k Y| (with the rounding of that product, 2 m eps |Jm_k| |Y|) + Jr_k |Y|: the two
        # nonnegative products with |Y| as one, (N, d, p, p)
        wide = 2.0 * m * _EPS * np.abs(Jt) + np.moveaxis(Jr, 3, 1)
        terms = (np.abs(Jt @ Y[:, None]) + wide @ absY[:, None]) * up
        err = err + np.einsum("ndij,nd->nij", terms, h)
        eta = _norm2_upper(err) * up * up
        smear = np.where(ok[:, None], np.sqrt(np.sum(terms * terms, axis=(2, 3))) * h, np.nan)
        norm1 = absY.sum(axis=1).max(axis=1) * up
        norm_inf = absY.sum(axis=2).max(axis=1) * up
        y2 = np.minimum(np.sqrt(np.sum(absY * absY, axis=(1, 2))), np.sqrt(norm1 * norm_inf))
        bound = np.where(ok & (eta < 1.0), (1.0 - eta) / (y2 * up * up), -np.inf)
    bound = np.where(np.isfinite(bound), bound, -np.inf)
    return next_down(bound * (1.0 - 4.0 * _EPS)), smear


def _norm2_upper(E: np.ndarray) -> np.ndarray:
    """Per matrix of ``E`` (N, p, q, entries >= 0, finite): an upper bound of its spectral norm
    (hence of that of every matrix whose entries are bounded by it in magnitude), the smaller
    of the Frobenius norm and ``sqrt(lambda_max(E^T E))``. Forming ``E^T E`` sums nonnegative
    products (relative error at most ``(q + 1) eps`` per entry, and ``lambda_max`` of a
    nonnegative matrix grows with its entries), and the symmetric eigensolver's error is a
    small multiple of ``eps ||E^T E||``: :data:`SVD_ALLOWANCE` ``* p q eps * trace`` covers both
    (``trace >= lambda_max``)."""
    p, q = E.shape[1:]
    frob2 = np.sum(E * E, axis=(1, 2))
    up = 1.0 + 4.0 * (p * q + 2) * _EPS
    G = E.transpose(0, 2, 1) @ E if q <= p else E @ E.transpose(0, 2, 1)
    with np.errstate(invalid="ignore", over="ignore"):
        lam = (np.linalg.eigvalsh(G)[:, -1] if np.all(np.isfinite(G))
               else np.full(E.shape[0], np.inf))
    lam = np.where(np.isfinite(lam), lam + SVD_ALLOWANCE * p * q * _EPS * frob2 * up, np.inf)
    return np.sqrt(np.minimum(frob2, lam) * up) * up


def point_values(fn: ca.Function, X: np.ndarray) -> np.ndarray:
    """``fn`` at the rows of X: (N, p, m)."""
    out = np.asarray(fn.map(X.shape[0])(X.T), dtype=float)
    rows, cols = fn.size1_out(0), fn.size2_out(0)
    return out.reshape(rows, X.shape[0], cols).transpose(1, 0, 2)


def _sigma_min(mats: np.ndarray) -> np.ndarray:
    """Smallest singular value (p-th) of each (p x m, p <= m) matrix; 0 where undefined."""
    finite = np.isfinite(mats).all(axis=(1, 2))
    out = np.full(mats.shape[0], 0.0)  # undefined (non-finite) counts as singular
    if finite.any():
        out[finite] = np.linalg.svd(mats[finite], compute_uv=False)[:, -1]
    return out


def prove_full_rank(fn: ca.Function, state_names: Sequence[str], lo: np.ndarray,
                    hi: np.ndarray, *, threshold: float,
                    row_scale: np.ndarray | None = None, col_scale: np.ndarray | None = None,
                    budget: ProofBudget | None = None,
                    tightness: float = DEFAULT_TIGHTNESS, centered: bool = True,
                    constants: tuple[np.ndarray, np.ndarray] | None = None) -> ProofResult:
    """Prove ``sigma_min(S_r fn(x) S_c) > threshold`` on the box ``[lo, hi]`` (SI, in the order
    of ``state_names``), or find a state where it fails (module docstring).

    ``threshold`` >= 0 in the units of the scaled matrix; ``budget`` bounds the search (an
    exhausted budget gives "undecided"); ``tightness`` in (0, 1] as in the module docstring;
    ``centered`` adds the mean-value bound (:func:`centered_bounds`) to the entrywise one.
    ``constants=(k_lo, k_hi)``: ``fn`` is ``(x, k)`` with its constants ``k`` enclosed by
    those bounds (:class:`~ioext_pin.engine.symbolic.Rewritten`); point values use ``k_lo``.
    """
    start, cpu_start = time.perf_counter(), time.process_time()
    budget = budget or ProofBudget()
    lo, hi = np.asarray(lo, float).copy(), np.asarray(hi, float).copy()
    rows_n, cols_n = fn.size1_out(0), fn.size2_out(0)
    r_s = np.ones(rows_n) if row_scale is None else np.asarray(row_scale, float)
    c_s = np.ones(cols_n) if col_scale is None else np.asarray(col_scale, float)
    if rows_n > cols_n:
        raise ValueError("prove_full_rank needs p <= m (full row rank)")
    dep = depends_on(fn)
    names = tuple(state_names[i] for i in dep)
    center = 0.5 * (lo + hi)

    def elapsed() -> float:
        return time.perf_counter() - start

    def cpu() -> float:
        return time.process_time() - cpu_start

    def result(status: str, bound: float | None, boxes: int, depth: int, open_frac: float,
               cex: Counterexample | None = None, message: str = "",
               seen: float | None = None, tight: bool = False) -> ProofResult:
        return ProofResult(status, bound, threshold, boxes, depth, elapsed(), open_frac, names,
                           cex, message, seen, tight and tightness == DEFAULT_TIGHTNESS)

    try:
        program = IntervalProgram(fn, constants)
        jacobian = (IntervalProgram(_jacobian_function(fn, dep), constants) if centered
                    else None)
    except UnsupportedOperation as exc:
        return result("undecided", None, 0, 0, 1.0, message=str(exc))
    if constants is not None:
        xs = ca.SX.sym("x", fn.nnz_in(0))
        fn = ca.Function(fn.name(), [xs], [fn(xs, ca.DM(constants[0]))])
    if len(dep) == 0:      # a constant matrix: its enclosure at one state is the whole answer
        x = center[None, :]
        Lo, Hi = program.evaluate(x, x)
        exact = float(box_bounds(*_scaled_bounds(Lo, Hi, r_s, c_s))[0][0])
        value = float(_sigma_min(point_values(fn, x) * r_s[None, :, None]
                                 * c_s[None, None, :])[0])
        if exact > threshold:
            return result("proven", exact, 1, 0, 0.0, seen=value, tight=True)
        if value <= threshold:
            at = Counterexample(dict(zip(state_names, map(float, x[0]))), value)
            return result("violated", None, 1, 0, 1.0, at, seen=value)
        return result("undecided", None, 1, 0, 1.0, message="a constant matrix within rounding "
                      "of the threshold", seen=value)

    def full_states(sub: np.ndarray) -> np.ndarray:
        X = np.repeat(center[None, :], sub.shape[0], axis=0)
        X[:, dep] = sub
        return X

    def scaled_sigma(sub: np.ndarray) -> np.ndarray:
        mats = point_values(fn, full_states(sub)) * r_s[None, :, None] * c_s[None, None, :]
        return _sigma_min(mats)

    d_lo, d_hi = lo[dep], hi[dep]
    width = d_hi - d_lo
    norm = np.where(width > 0, width, 1.0)
    total_volume = 1.0  # volumes are normalised by the searched box

    seen = math.inf                # smallest point value of sigma_min
    polished = math.inf            # the smallest value seen when the search last polished

    def counterexample_from(points: np.ndarray) -> Counterexample | None:
        nonlocal seen
        x, value = _polish(scaled_sigma, points, d_lo, d_hi)
        seen = min(seen, value)
        if value <= threshold:
            return Counterexample(dict(zip(state_names, map(float, full_states(x[None])[0]))),
                                  float(value))
        return None

    # Queue of boxes: lower, upper (sub-coordinates), depth, inherited (parent's) bound.
    q_lo, q_hi = d_lo[None, :].copy(), d_hi[None, :].copy()
    q_depth = np.zeros(1, int)
    q_inh = np.full(1, -np.inf)
    closed_min = math.inf          # smallest bound among tight (closed) boxes
    boxes, max_depth = 0, 0
    batch = min(budget.batch, 256)  # grows once the cost of a box is known
    stuck_volume = 0.0             # boxes at the depth limit whose bound is not above threshold
    stuck_bound = math.inf
    refined = False                # the tightness phase ran to its end
    loose_at_limit = False         # a box closed by the depth limit without being tight
    while q_lo.shape[0]:
        need = q_inh <= threshold
        if need.any():
            order = np.flatnonzero(need)
        else:
            order = np.flatnonzero(q_inh <= closed_min)  # boxes that may hold the minimum
            low = min([closed_min] + ([float(q_inh.min())] if q_inh.size else []))
            # seen >= the true minimum: within the stated factor once low >= seen / factor
            if order.size == 0 or low * (2.0 - tightness) >= tightness * seen:
                refined = True
                break
            order = order[np.argsort(q_inh[order])]
        exhausted = (boxes >= budget.max_boxes or cpu() >= budget.seconds)
        if exhausted:
            break
        take = order[:batch]
        keep = np.ones(q_lo.shape[0], bool)
        keep[take] = False
        b_lo, b_hi, b_depth = q_lo[take], q_hi[take], q_depth[take]
        b_inh = q_inh[take]
        rest = (q_lo[keep], q_hi[keep], q_depth[keep], q_inh[keep])
        boxes += take.size
        max_depth = max(max_depth, int(b_depth.max()))
        smear = np.full(b_lo.shape, np.nan)
        bound = np.full(take.size, -np.inf)
        if jacobian is not None:
            bound, smear = _centered(program, jacobian, full_states, b_lo, b_hi,
                                     r_s, c_s, rows_n, cols_n)
        weak = bound <= threshold  # the entrywise bounds where the mean-value one fails
        if weak.any():
            Lo, Hi = program.evaluate(full_states(b_lo[weak]), full_states(b_hi[weak]))
            bound[weak] = np.maximum(bound[weak], box_bounds(*_scaled_bounds(Lo, Hi, r_s,
                                                                             c_s))[0])
        bound = np.maximum(bound, b_inh)  # the parent's bound holds on its children too
        mid = 0.5 * (b_lo + b_hi)
        sc = scaled_sigma(mid)
        seen = min(seen, float(sc.min()))
        if np.any(sc <= threshold) or seen <= POLISH_DROP * polished:
            # a smallest value well below the last one polished: polish it (a thin singular set
            # is found from nearby; polishing every new minimum cost more than the proof)
            polished = seen
            bad = mid[np.argsort(sc)[:2]]
            cex = counterexample_from(bad)
            if cex is not None:
                return result("violated", None, boxes, max_depth, math.nan, cex,
                              "a state in the envelope where the matrix is singular", seen)
        spent = cpu()
        per_box = max(spent, 1e-6) / boxes
        batch = int(max(16, min(budget.batch, (budget.seconds - spent) / (4.0 * per_box))))
        tight = (bound > threshold) & (bound >= tightness * sc)  # sc >= the box's minimum
        above = bound > threshold
        at_limit = b_depth >= budget.max_depth
        loose_at_limit = loose_at_limit or bool(np.any(above & at_limit & ~tight))
        if np.any(tight | (above & at_limit)):
            closed_min = min(closed_min, float(bound[tight | (above & at_limit)].min()))
        stuck = ~above & at_limit
        if stuck.any():
            stuck_volume += float(np.sum(np.prod((b_hi[stuck] - b_lo[stuck]) / norm, axis=1)))
            stuck_bound = min(stuck_bound, float(bound[stuck].min()))
        split = ~tight & ~at_limit
        # A loose box keeps its own bound for its children; a failing one passes -inf.
        inherit = np.where(above, bound, -np.inf)[split]
        c_lo, c_hi, c_depth = _bisect(b_lo[split], b_hi[split], b_depth[split], norm,
                                      smear[split])
        q_lo = np.concatenate([rest[0], c_lo])
        q_hi = np.concatenate([rest[1], c_hi])
        q_depth = np.concatenate([rest[2], c_depth])
        q_inh = np.concatenate([rest[3], np.tile(inherit, 2)])  # _bisect: all left, all right
    # Budget spent or refinement finished: what is left is proven by its inherited bound or open.
    open_mask = q_inh <= threshold
    open_volume = stuck_volume + float(np.sum(np.prod((q_hi[open_mask] - q_lo[open_mask]) / norm,
                                                      axis=1))) if q_lo.shape[0] else stuck_volume
    proven_bounds = [closed_min] + ([float(q_inh[~open_mask].min())] if (~open_mask).any() else [])
    smallest = min(proven_bounds)
    if open_volume > 0.0 or stuck_volume > 0.0:
        # Try the open boxes' centres and the smallest point values once more before giving up.
        candidates = 0.5 * (q_lo[open_mask] + q_hi[open_mask])[:8]
        if candidates.shape[0]:
            cex = counterexample_from(candidates)
            if cex is not None:
                return result("violated", None, boxes, max_depth, math.nan, cex,
                              "a state in the envelope where the matrix is singular", seen)
        low = min([smallest, stuck_bound] + ([float(q_inh[open_mask].min())]
                                             if open_mask.any() else []))
        why = ("depth limit" if stuck_volume > 0 and open_volume <= stuck_volume
               else "budget exhausted")
        return result("undecided", low, boxes, max_depth, open_volume / total_volume,
                      message=why, seen=seen)
    if not math.isfinite(smallest):
        return result("undecided", None, boxes, max_depth, 1.0, message="no box evaluated",
                      seen=seen)
    refined = (refined or q_lo.shape[0] == 0) and not loose_at_limit
    return result("proven", smallest, boxes, max_depth, 0.0, seen=seen, tight=refined)


def _jacobian_function(fn: ca.Function, dep: np.ndarray) -> ca.Function:
    """``x -> d vec(F) / d x[dep]`` ((p m) x d, column-major ``vec``)."""
    x, rest = fn.sx_in(0), [fn.sx_in(i) for i in range(1, fn.n_in())]
    expr = ca.vec(fn.call([x] + rest)[0])
    return ca.Function("jacobian", [x] + rest,
                       [ca.densify(ca.jacobian(expr, x[[int(i) for i in dep]]))])


def _centered(program: IntervalProgram, jacobian: IntervalProgram, full_states: Any,
              lo: np.ndarray, hi: np.ndarray, r_s: np.ndarray, c_s: np.ndarray, p: int,
              m: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`centered_terms` for sub-boxes ``[lo, hi]`` of the scaled matrix."""
    c = 0.5 * lo + 0.5 * hi
    h = np.nextafter(np.maximum(hi - c, c - lo), np.inf)
    Xc = full_states(c)
    Lc, Hc = _scaled_bounds(*program.evaluate(Xc, Xc), r_s, c_s)
    JL, JH = jacobian.evaluate(full_states(lo), full_states(hi))   # (N, p m, d)
    d = JL.shape[2]
    JL = JL.reshape(-1, m, p, d).transpose(0, 2, 1, 3)                 # vec is column-major
    JH = JH.reshape(-1, m, p, d).transpose(0, 2, 1, 3)
    scale = (r_s[:, None] * c_s[None, :])[None, :, :, None]
    JL, JH = _scaled_bounds(JL, JH, scale, np.ones(1))
    return centered_terms(Lc, Hc, JL, JH, h)


def _bisect(lo: np.ndarray, hi: np.ndarray, depth: np.ndarray, norm: np.ndarray,
            smear: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Both halves of every box, cut at the midpoint of the side whose width widens the
    mean-value bound most (``smear``, see :func:`centered_terms`), or of its widest
    (normalised) side where that is undefined (any cut is sound: both halves are kept)."""
    if lo.shape[0] == 0:
        return lo, hi, depth
    axis = np.argmax((hi - lo) / norm, axis=1)
    defined = np.isfinite(smear).all(axis=1) & (smear.max(axis=1, initial=0.0) > 0.0)
    axis = np.where(defined, np.argmax(np.where(np.isfinite(smear), smear, 0.0), axis=1), axis)
    rows = np.arange(lo.shape[0])
    mid = 0.5 * (lo[rows, axis] + hi[rows, axis])
    left_hi = hi.copy()
    left_hi[rows, axis] = mid
    right_lo = lo.copy()
    right_lo[rows, axis] = mid
    return (np.concatenate([lo, right_lo]), np.concatenate([left_hi, hi]),
            np.concatenate([depth + 1, depth + 1]))


@cache
def _blas_pools() -> Any:
    """The BLAS thread pools of the loaded libraries (numpy's and scipy's OpenBLAS), read
    once, after scipy's is loaded."""
    import scipy.optimize  # noqa: F401  (loads scipy's BLAS)
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def _polish(sigma: Any, starts: np.ndarray, lo: np.ndarray,
            hi: np.ndarray) -> tuple[np.ndarray, float]:
    """Local minimisation of ``sigma(x)`` (one state per row) from each start, inside
    ``[lo, hi]`` (L-BFGS-B on ``sigma^2``, smooth near a simple singular point, with a
    finite-difference gradient); the best point and its value. BLAS runs on one thread here:
    L-BFGS-B's products are of a few states, where OpenBLAS's thread hand-offs cost 7x the CPU
    time of the work (the same operations, so the same result)."""
    with _blas_pools().limit(limits=1, user_api="blas"):
        return _polish_from(sigma, starts, lo, hi)


def _polish_from(sigma: Any, starts: np.ndarray, lo: np.ndarray,
                 hi: np.ndarray) -> tuple[np.ndarray, float]:
    """:func:`_polish` at the current BLAS threading."""
    from scipy.optimize import minimize

    best_x, best = starts[0], float(sigma(starts[:1])[0])
    for x0 in starts:
        v0 = float(sigma(x0[None])[0])
        if v0 < best:
            best_x, best = x0, v0
        if best == 0.0:
            break
        res = minimize(lambda v: float(sigma(np.asarray(v)[None])[0]) ** 2, x0,
                       method="L-BFGS-B", bounds=list(zip(lo, hi)),
                       options={"maxiter": 100, "ftol": 0.0, "gtol": 0.0})
        x = np.clip(np.asarray(res.x, float), lo, hi)
        value = float(sigma(x[None])[0])
        if value < best:
            best_x, best = x, value
    return np.asarray(best_x, float), best

"""Condition 2 as a certificate: the operating points exactly, then a proof over the envelope.

:func:`certify` evaluates Γ and the internal controller's A exactly at the hover trim and at
every operating point the envelope declares (:meth:`~ioext_pin.engine.envelope.Envelope.
operating_points`), then, with ``prove=True``, runs :func:`~ioext_pin.engine.proof.
prove_full_rank` on both over the envelope box. Both matrices are equilibrated first
(:mod:`ioext_pin.engine.operating`: unit-free, singular at ``sigma_min <= SINGULAR_SIGMA``).
The raw bound quoted beside the equilibrated one follows from ``Γ = S_r^-1 Γ~ S_c^-1``:
``sigma_min(Γ) >= sigma_min(Γ~) / (max S_r * max S_c)`` (exact: the scales are powers of two).
Where the problem declares a world-frame row block (``frame_rotation``), both proofs run on the
exact body-frame rewriting (:mod:`ioext_pin.engine.frame`: fewer states, far smaller
expressions) and their bounds carry its factor ``kappa``.

The proofs are kept in :mod:`ioext_pin.engine.proof_cache` (keyed by the functions, the box,
the operating points, the scales, the threshold and the budget): a second check of the same
platform and envelope reads them back, marked as cached.

``status``: ``"violated"`` when an operating point is singular or undefined or a proof found a
singular state; ``"proven"`` when both proofs hold (``prove=True``); ``"undecided"`` when a
proof ran out of budget; ``"unproven"`` when no proof was asked for (sampled check).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Protocol

import casadi as ca
import numpy as np

from ioext_pin.engine.envelope import Envelope
from ioext_pin.engine.operating import (
    SCALE_SAMPLES,
    SINGULAR_SIGMA,
    PointCheck,
    check_point,
    equilibration,
    hover_state,
)
from ioext_pin.engine.proof import ProofBudget, ProofResult, point_values, prove_full_rank
from ioext_pin.limits import PROOF_SECONDS

if TYPE_CHECKING:       # sympy (the body-frame rewriting) is imported only by a proof
    from ioext_pin.engine.symbolic import Rewritten

__all__ = ["Certificate", "MatrixCertificate", "certify", "describe"]


class _Problem(Protocol):
    state_names: tuple[str, ...]
    ignored_state_names: tuple[str, ...]
    weight: float | None
    f_fn: ca.Function
    Gamma_fn: ca.Function
    internal_A_fn: ca.Function


@dataclass(frozen=True)
class MatrixCertificate:
    """One matrix (Γ or A): its checks at the operating points, its scales and its proof."""

    matrix: str
    points: tuple[PointCheck, ...]
    row_scale: tuple[float, ...]
    col_scale: tuple[float, ...]
    proof: ProofResult | None

    @property
    def status(self) -> str:
        if not all(pt.holds for pt in self.points):
            return "violated"
        if self.proof is None:
            return "unproven"
        return self.proof.status

    @property
    def raw_bound(self) -> float | None:
        """Lower bound of ``sigma_min`` of the matrix itself (its own units) when proven."""
        if self.proof is None or self.proof.status != "proven" or self.proof.bound is None:
            return None
        return float(self.proof.bound / (max(self.row_scale) * max(self.col_scale)))

    def failing_point(self) -> PointCheck | None:
        return next((pt for pt in self.points if not pt.holds), None)

    def to_dict(self) -> dict[str, Any]:
        return {"status": self.status, "matrix": self.matrix,
                "operating_points": [pt.to_dict() for pt in self.points],
                "equilibration": {"row_scale": list(self.row_scale),
                                  "col_scale": list(self.col_scale),
                                  "singular_sigma": SINGULAR_SIGMA},
                "bound": None if self.proof is None else self.proof.to_dict()["bound"],
                "bound_raw": self.raw_bound,
                "proof": None if self.proof is None else self.proof.to_dict()}


@dataclass(frozen=True)
class Certificate:
    """Γ's and A's :class:`MatrixCertificate`; ``status`` combines them (module docstring)."""

    gamma: MatrixCertificate
    internal: MatrixCertificate

    @property
    def status(self) -> str:
        states = (self.gamma.status, self.internal.status)
        for word in ("violated", "undecided", "unproven"):
            if word in states:
                return word
        return "proven"

    def to_dict(self) -> dict[str, Any]:
        return {"status": self.status, "gamma": self.gamma.to_dict(),
                "internal_A": self.internal.to_dict()}


def _check_matrix(fn: ca.Function, matrix: str, problem: _Problem,
                  points: list[tuple[str, np.ndarray]], lo: np.ndarray, hi: np.ndarray
                  ) -> MatrixCertificate:
    """The matrix at the operating points, with its equilibration scales; no proof yet."""
    rng = np.random.default_rng(0)
    X = np.vstack([np.array([x for _, x in points]),
                   lo + (hi - lo) * rng.random((SCALE_SAMPLES, lo.size))])
    spec = getattr(problem, "frame_rotation", None)
    rows = () if spec is None else tuple(int(i) for i in spec[0])
    r, c = equilibration(point_values(fn, X), rows, rows if matrix == "Gamma" else ())
    checks = tuple(check_point(fn, label, matrix, x, problem.state_names, r, c)
                   for label, x in points)
    return MatrixCertificate(matrix, checks, tuple(map(float, r)), tuple(map(float, c)), None)


def _prove(fn: ca.Function, problem: _Problem, lo: np.ndarray, hi: np.ndarray, r: np.ndarray,
           c: np.ndarray, budget: ProofBudget | None,
           rewritten: tuple[Rewritten, tuple[int, ...], bool] | None) -> ProofResult:
    """The proof on the body-frame rewriting when there is one (:mod:`ioext_pin.engine.frame`:
    the bound times ``kappa``), else (or when it finds a singular state: the counterexample
    must be the matrix's own) on ``fn`` itself."""
    if rewritten is not None:
        from ioext_pin.engine.frame import kappa

        body, rows, columns_rotate = rewritten
        k = kappa(r, rows) * (kappa(c, rows) if columns_rotate else 1.0)
        res = prove_full_rank(body.fn, problem.state_names, lo, hi, threshold=SINGULAR_SIGMA / k,
                              row_scale=r, col_scale=c, budget=budget, constants=body.constants)
        if res.status != "violated":
            note = f"proof on the body-frame rewriting (bound x {k:g})"
            return replace(res, bound=None if res.bound is None else res.bound * k,
                           threshold=SINGULAR_SIGMA, tight=res.tight and k == 1.0,
                           smallest_seen=None,
                           message=f"{res.message}; {note}" if res.message else note)
    return prove_full_rank(fn, problem.state_names, lo, hi, threshold=SINGULAR_SIGMA,
                           row_scale=r, col_scale=c, budget=budget)


def certify(problem: _Problem, envelope: Envelope, *, prove: bool = True,
            budget: ProofBudget | None = None, use_cache: bool = True) -> Certificate:
    """Operating points (hover trim first) and, with ``prove``, the proof over the envelope
    for Γ and the internal A (of each whose operating points hold). ``budget`` is per matrix
    (default :data:`ioext_pin.limits.PROOF_SECONDS` of CPU time). With ``use_cache`` the proofs
    are looked up in, and stored to, :mod:`ioext_pin.engine.proof_cache` (a cached result says
    so: ``ProofResult.cached``)."""
    lo, hi = envelope.bounds(problem)
    hover = hover_state(problem)
    points = [("hover trim", hover)] + envelope.operating_points(problem, hover)
    certs = [_check_matrix(problem.Gamma_fn, "Gamma", problem, points, lo, hi),
             _check_matrix(problem.internal_A_fn, "internal A", problem, points, lo, hi)]
    todo = [prove and all(pt.holds for pt in cert.points) for cert in certs]
    if not any(todo):
        return Certificate(*certs)
    budget = budget or ProofBudget(seconds=PROOF_SECONDS)
    key = _cache_key(problem, lo, hi, [x for _, x in points], certs, budget) if use_cache else ""
    from ioext_pin.engine import proof_cache

    proofs = proof_cache.lookup(key, problem.state_names, todo) if use_cache else None
    if proofs is None:
        from ioext_pin.engine.frame import reduce_frame  # sympy: only for a proof

        frame = reduce_frame(problem)
        parts = (None, None) if frame is None else (
            (frame.gamma, frame.rows, True), (frame.internal, frame.rows, False))
        proofs = tuple(
            _prove(fn, problem, lo, hi, np.asarray(cert.row_scale), np.asarray(cert.col_scale),
                   budget, part) if wanted else None
            for fn, cert, part, wanted in zip((problem.Gamma_fn, problem.internal_A_fn), certs,
                                              parts, todo))
        if use_cache:
            proof_cache.store(key, proofs)
    gamma, internal = (replace(cert, proof=proof) for cert, proof in zip(certs, proofs))
    return Certificate(gamma, internal)


def _cache_key(problem: _Problem, lo: np.ndarray, hi: np.ndarray, points: list[np.ndarray],
               certs: list[MatrixCertificate], budget: ProofBudget) -> str:
    """:func:`ioext_pin.engine.proof_cache.proof_key` of the proofs of ``problem``: Γ, A and
    the inputs of the body-frame rewriting (the open-loop factor M and the rotation R)."""
    from ioext_pin.engine.proof_cache import proof_key

    functions = [problem.Gamma_fn, problem.internal_A_fn]
    spec, M = getattr(problem, "frame_rotation", None), getattr(problem, "open_loop_M", None)
    system = getattr(problem, "system", None)
    if spec is not None and M is not None and system is not None:
        functions += [ca.Function("M", [system.x], [M]), ca.Function("R", [system.x], [spec[1]])]
        rows = np.asarray(spec[0], float)
    else:
        rows = np.zeros(0)
    scales = [np.asarray(v) for cert in certs for v in (cert.row_scale, cert.col_scale)]
    return proof_key(functions, problem.state_names, lo, hi, points, scales + [rows],
                     SINGULAR_SIGMA, budget)


def describe(cert: MatrixCertificate) -> str:
    """One line for the text output: the status with its bound or its failing state."""
    bad = cert.failing_point()
    if bad is not None:
        return f"{cert.matrix} {bad.status} at the {bad.name}:{bad.line().split(':', 1)[1]}"
    proof = cert.proof
    if proof is None:
        return f"{cert.matrix}: not proven (sampled check only)"
    dims = ", ".join(proof.depends_on)
    cost = f"{proof.boxes} boxes, depth {proof.depth}, {proof.seconds:.2f} s, over ({dims})"
    if proof.cached is not None:
        cost += f"; cached proof {proof.cached[:12]}, not recomputed"
    if proof.status == "proven":
        assert proof.bound is not None
        tight = (f", within a factor {proof.factor:g} of the true minimum" if proof.tight
                 else ", not refined to the stated factor within the budget")
        return (f"{cert.matrix} proven: sigma_min >= {proof.bound:.3g} (equilibrated; "
                f">= {cert.raw_bound:.3g} in its own units) on the whole envelope{tight} "
                f"({cost})")
    if proof.status == "violated":
        assert proof.counterexample is not None
        state = ", ".join(f"{k}={v:.6g}" for k, v in proof.counterexample.state.items()
                          if k in proof.depends_on)
        return (f"{cert.matrix} VIOLATED: singular at {state} (equilibrated sigma_min "
                f"{proof.counterexample.sigma_min:.3g}) ({cost})")
    low = "none" if proof.bound is None or not math.isfinite(proof.bound) else f"{proof.bound:.3g}"
    return (f"{cert.matrix} UNDECIDED: {proof.message}; open volume "
            f"{100 * proof.open_fraction:.3g} %, smallest bound {low} ({cost})")

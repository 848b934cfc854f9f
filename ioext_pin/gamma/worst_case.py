"""Worst case of Condition 2 over an operating envelope: multi-start optimisation, not sampling.

Finds the state of smallest ``sigma_min`` (or largest condition number) of a matrix function
``M(x)`` (Γ by default) in a box. Seeded uniform samples are evaluated by the compiled batch
kernel; the best ``starts`` of them start bounded quasi-Newton searches (scipy L-BFGS-B) on the
exact gradient of the singular value, ``d sigma_k / dx_i = u_k^T (dM/dx_i) v_k``, with ``M`` and
its Jacobian in CasADi's virtual machine (a search makes a few hundred calls).

The result records the sampling baseline with the *same* number of evaluations (the start pool
plus as many extra samples as the searches used), so a report can show what sampling misses: the
worst states sit on faces and corners of the box, where uniform samples rarely land.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ioext_pin.engine.envelope import Envelope
from ioext_pin.engine.theorem import IOExtProblem
from ioext_pin.errors import ConfigError

__all__ = ["WorstCase", "find_worst_case", "problem_worst_case", "WORST_METRICS"]

WORST_METRICS = ("sigma_min", "cond")
_BAD = 1e30


@dataclass(frozen=True)
class WorstCase:
    """The worst state found and the sampling baseline.

    Attributes
    ----------
    metric : ``"sigma_min"`` (minimised) or ``"cond"`` (maximised).
    value, state : the worst metric found and the state (name -> SI value).
    sampled_value, sampled_state : the worst of ``sampled`` uniform samples (same budget).
    sampled : number of samples of the baseline (= start pool + optimiser evaluations).
    starts, evaluations : local searches run and their total function evaluations.
    at_bounds : names of the states at a bound of the envelope in the worst state.
    seed : seed of the samples.
    """

    metric: str
    value: float
    state: dict[str, float]
    sampled_value: float
    sampled_state: dict[str, float]
    sampled: int
    starts: int
    evaluations: int
    at_bounds: tuple[str, ...]
    seed: int

    @property
    def improves_on_sampling(self) -> bool:
        """True when the search found a strictly worse state than sampling with its budget."""
        if self.metric == "sigma_min":
            return self.value < self.sampled_value
        return self.value > self.sampled_value

    def to_dict(self) -> dict[str, Any]:
        return {"metric": self.metric, "value": self.value, "state": self.state,
                "sampled_value": self.sampled_value, "sampled_state": self.sampled_state,
                "sampled": self.sampled, "starts": self.starts, "evaluations": self.evaluations,
                "at_bounds": list(self.at_bounds), "seed": self.seed,
                "improves_on_sampling": self.improves_on_sampling}

    def summary_text(self) -> str:
        word = "smallest sigma_min" if self.metric == "sigma_min" else "largest condition number"
        return (f"{word}: {self.value:.6g} by {self.starts} searches ({self.evaluations} "
                f"evaluations) vs {self.sampled_value:.6g} from {self.sampled} samples "
                f"(seed {self.seed}); at bounds: {', '.join(self.at_bounds) or 'none'}")


class _Objective:
    """f(x) = sigma_min(M(x)) or -log cond(M(x)), with its exact gradient."""

    def __init__(self, fn: ca.Function, metric: str) -> None:
        x = ca.SX.sym("x", fn.nnz_in(0))
        M = ca.densify(fn(x))
        jac = ca.jacobian(ca.vec(M), x)
        self.shape = M.shape
        # CasADi's virtual machine: ~50 us a call for Quad-IO's Γ and its Jacobian, so the few
        # hundred calls of a search cost less than compiling them (~1 s)
        self.fn = ca.Function(f"{fn.name()}_with_jacobian", [x], [M, jac])
        self.metric = metric
        self.evaluations = 0

    def __call__(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        self.evaluations += 1
        M_dm, J_dm = self.fn(x)
        M, J = np.array(M_dm), np.array(J_dm)
        if not (np.isfinite(M).all() and np.isfinite(J).all()):
            return _BAD, np.zeros_like(x)
        U, s, Vt = np.linalg.svd(M)
        # dM/dx_i as (rows, cols, n): vec is column-major
        dM = J.reshape(self.shape[1], self.shape[0], -1).transpose(1, 0, 2)
        k = len(s) - 1

        def ds(i: int) -> np.ndarray:
            return np.einsum("r,rcn,c->n", U[:, i], dM, Vt[i])

        if self.metric == "sigma_min":
            return float(s[k]), ds(k)
        if s[k] <= 0:
            return -_BAD, np.zeros_like(x)
        return float(np.log(s[k]) - np.log(s[0])), ds(k) / s[k] - ds(0) / s[0]


def find_worst_case(fn: ca.Function, lo: np.ndarray, hi: np.ndarray, *,
                    names: tuple[str, ...] | None = None, metric: str = "sigma_min",
                    samples: int = 20000, starts: int = 12, seed: int = 0,
                    maxiter: int = 300) -> WorstCase:
    """Worst ``metric`` of ``fn`` (one vector input, a matrix output) over the box [lo, hi].

    Parameters
    ----------
    fn : CasADi Function ``x -> M(x)``.
    lo, hi : box bounds (SI), equal bounds fix a coordinate.
    names : coordinate names for the report (default ``x0, x1, ...``).
    metric : ``"sigma_min"`` (find the smallest) or ``"cond"`` (find the largest).
    samples : size of the seeded uniform start pool.
    starts : local searches from the best samples.
    seed : seed of the samples (recorded in the result).
    maxiter : iteration limit of each L-BFGS-B search.
    """
    from scipy.optimize import minimize

    from ioext_pin.gamma.batch import batch_kernel

    if metric not in WORST_METRICS:
        raise ConfigError(f"unknown worst-case metric {metric!r} "
                          f"(one of {', '.join(WORST_METRICS)})")
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    if lo.shape != hi.shape or lo.size != fn.nnz_in(0) or np.any(lo > hi):
        raise ConfigError(f"worst case: bounds must be {fn.nnz_in(0)} pairs with lo <= hi")
    if samples < 1 or starts < 1:
        raise ConfigError("worst case: samples and starts must be >= 1")
    names = tuple(names) if names is not None else tuple(f"x{i}" for i in range(lo.size))
    rng = np.random.default_rng(seed)
    kernel = batch_kernel(fn)
    sign = 1.0 if metric == "sigma_min" else -1.0

    def score(X: np.ndarray) -> np.ndarray:
        v = sign * kernel.metric(X, metric)
        return np.where(np.isfinite(v), v, np.inf)

    pool = lo + (hi - lo) * rng.random((int(samples), lo.size))
    pool_scores = score(pool)
    order = np.argsort(pool_scores)[:int(starts)]
    objective = _Objective(fn, metric)
    bounds = list(zip(lo, hi))
    best_x, best_f = pool[order[0]], pool_scores[order[0]]
    for i in order:
        res = minimize(objective, pool[i], jac=True, method="L-BFGS-B", bounds=bounds,
                       options={"maxiter": maxiter, "ftol": 1e-15, "gtol": 1e-12})
        x = np.clip(res.x, lo, hi)
        f = float(score(x[None])[0])
        if f < best_f:
            best_x, best_f = x, f
    extra = lo + (hi - lo) * rng.random((objective.evaluations, lo.size))
    base = np.vstack([pool, extra])
    base_scores = np.concatenate([pool_scores, score(extra)])
    j = int(np.argmin(base_scores))
    span = np.maximum(hi - lo, 1e-300)
    at_bounds = tuple(n for n, x, a, b, w in zip(names, best_x, lo, hi, span)
                      if a < b and min(x - a, b - x) <= 1e-9 * w)
    return WorstCase(
        metric=metric, value=float(sign * best_f), state=dict(zip(names, map(float, best_x))),
        sampled_value=float(sign * base_scores[j]),
        sampled_state=dict(zip(names, map(float, base[j]))), sampled=int(base.shape[0]),
        starts=int(len(order)), evaluations=int(objective.evaluations), at_bounds=at_bounds,
        seed=int(seed))


def problem_worst_case(problem: IOExtProblem, envelope: Envelope | None = None, *,
                       matrix: str = "Gamma", **kwargs: Any) -> WorstCase:
    """:func:`find_worst_case` of ``problem.Gamma_fn`` (or ``"internal_A"``) over an envelope
    (default ``problem.default_envelope``)."""
    fns = {"Gamma": problem.Gamma_fn, "internal_A": problem.internal_A_fn}
    if matrix not in fns:
        raise ConfigError(f"unknown matrix {matrix!r} (Gamma or internal_A)")
    envelope = envelope if envelope is not None else problem.default_envelope
    if envelope is None:
        raise ConfigError("worst case: no envelope given and the problem has no default")
    lo, hi = envelope.bounds(problem)
    return find_worst_case(fns[matrix], lo, hi, names=tuple(problem.state_names), **kwargs)

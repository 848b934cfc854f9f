"""Operating points: the hover trim, unit-free conditioning of Γ, and exact checks at a state.

Units. Γ's rows carry the units of the outputs' derivatives and its columns those of the inputs,
so ``sigma_min(Γ)`` and ``sigma_min / sigma_max`` change when a user writes an output in degrees
instead of radians. Every verdict here uses the *equilibrated* matrix

    Γ~(x) = S_r Γ(x) S_c,   S_r = diag(1 / max_k |row_i Γ(x_k)|),
                            S_c = diag(1 / max_k |col_j (S_r Γ(x_k))|),

with the maxima over a fixed set of states ``x_k`` (the hover trim and :data:`SCALE_SAMPLES`
envelope states, seed 0; a row or column that is zero there keeps scale 1). A change of units
multiplies Γ by diagonal matrices on both sides and leaves Γ~ unchanged, and over the envelope
its rows and columns have norms of at most about 1. A matrix is **singular** (ill-conditioned
beyond use) where ``sigma_min(Γ~) <= SINGULAR_SIGMA = 1e-6`` (an equilibrated condition number
of at least about ``1e6``), or where an entry is not finite (undefined).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import casadi as ca
import numpy as np

__all__ = ["SINGULAR_SIGMA", "PointCheck", "hover_state", "named_state", "equilibration",
           "check_point"]

#: sigma_min of the equilibrated matrix at or below which it counts as singular.
SINGULAR_SIGMA = 1e-6
#: Envelope states (besides the hover trim) the equilibration's maxima are taken over.
SCALE_SAMPLES = 256
#: Relative drift residual below which a candidate hover state is an equilibrium.
_EQUILIBRIUM_RTOL = 1e-9


class _Problem(Protocol):
    state_names: tuple[str, ...]
    weight: float | None
    f_fn: ca.Function


def hover_state(problem: _Problem) -> np.ndarray:
    """The hover trim (SI): every state 0 except the primary thrust state, which holds the weight
    ``m g`` (N). That state is found as the one for which the drift ``f(x)`` (all inputs 0)
    vanishes; without a weight, or when no state makes ``f`` vanish, all zeros. A problem whose
    hover needs more than that (an aerial manipulator: the arm's joint states and the torques
    that hold its weight) gives it as ``problem.hover_trim_state()``."""
    own = getattr(problem, "hover_trim_state", None)
    if callable(own):
        return np.asarray(own(), dtype=float)
    n = len(problem.state_names)
    x = np.zeros(n)
    if problem.weight is None:
        return x
    best, best_res = None, math.inf
    for j in range(n):
        trial = x.copy()
        trial[j] = float(problem.weight)
        res = float(np.max(np.abs(np.asarray(problem.f_fn(trial), float))))
        if res < best_res:
            best, best_res = j, res
    if best is not None and best_res <= _EQUILIBRIUM_RTOL * max(1.0, float(problem.weight)):
        x[best] = float(problem.weight)
    return x


def named_state(names: Sequence[str], base: np.ndarray, values: Mapping[str, float],
                what: str = "state") -> np.ndarray:
    """A copy of ``base`` (one entry per name of ``names``) with the entries named in ``values``
    replaced (SI units: m, m/s, rad, rad/s, N, N/s, ...).

    Raises :class:`~ioext_pin.errors.ConfigError` (one line) for a name ``names`` lacks (with the
    closest name, ``did you mean``) or a value that is not a finite real number."""
    from ioext_pin.errors import ConfigError
    from ioext_pin.schema import did_you_mean

    x = np.array(base, dtype=float)
    index = {n: i for i, n in enumerate(names)}
    for name, value in values.items():
        if name not in index:
            raise ConfigError(f"unknown {what} {name!r}{did_you_mean(name, tuple(names))}; "
                              f"{what}s: {', '.join(names)}")
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating,
                                                            np.integer)):
            raise ConfigError(f"{what} {name} must be a number, got {type(value).__name__}")
        if not math.isfinite(float(value)):
            raise ConfigError(f"{what} {name} must be finite, got {float(value)}")
        x[index[name]] = float(value)
    return x


def equilibration(mats: np.ndarray, shared: tuple[int, ...] = (),
                  shared_columns: tuple[int, ...] = ()) -> tuple[np.ndarray, np.ndarray]:
    """``(S_r, S_c)`` of the module docstring from matrices ``(K, p, m)`` (non-finite ones are
    skipped); powers of two, so that scaling is exact in floating point. The rows ``shared``
    (the components of one world-frame vector, e.g. ``vx, vy, vz``: one unit) take one scale,
    the smallest of theirs, and so do the columns ``shared_columns`` (Γ's columns of that
    vector's references), so that the scaling commutes with a rotation of that vector
    (:mod:`ioext_pin.engine.frame`)."""
    mats = np.asarray(mats, float).reshape((-1,) + np.shape(mats)[-2:])
    mats = mats[np.isfinite(mats).all(axis=(1, 2))]
    p, m = mats.shape[1:]
    if mats.shape[0] == 0:
        return np.ones(p), np.ones(m)
    rows = np.linalg.norm(mats, axis=2).max(axis=0)
    r = np.where(rows > 0, 2.0 ** -np.round(np.log2(np.where(rows > 0, rows, 1.0))), 1.0)
    if shared:
        r[list(shared)] = r[list(shared)].min()
    cols = np.linalg.norm(r[None, :, None] * mats, axis=1).max(axis=0)
    c = np.where(cols > 0, 2.0 ** -np.round(np.log2(np.where(cols > 0, cols, 1.0))), 1.0)
    if shared_columns:
        c[list(shared_columns)] = c[list(shared_columns)].min()
    return r, c


@dataclass(frozen=True)
class PointCheck:
    """A matrix evaluated exactly at one state: ``status`` is ``"nonsingular"``,
    ``"singular"`` (equilibrated ``sigma_min <= SINGULAR_SIGMA``) or ``"undefined"``."""

    name: str
    matrix: str
    state: dict[str, float]
    status: str
    sigma_min: float          # of the matrix itself (its own units)
    sigma_min_scaled: float   # of the equilibrated matrix
    cond_scaled: float

    @property
    def holds(self) -> bool:
        return self.status == "nonsingular"

    def to_dict(self) -> dict[str, Any]:
        def fin(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None
        return {"name": self.name, "matrix": self.matrix, "status": self.status,
                "state": self.state, "sigma_min": fin(self.sigma_min),
                "sigma_min_equilibrated": fin(self.sigma_min_scaled),
                "cond_equilibrated": fin(self.cond_scaled)}

    def line(self) -> str:
        nonzero = ", ".join(f"{k}={v:.4g}" for k, v in self.state.items() if v != 0.0) or "0"
        if self.status == "undefined":
            return f"  {self.name}: {self.matrix} undefined (non-finite) at {nonzero}"
        return (f"  {self.name}: {self.matrix} {self.status}, sigma_min {self.sigma_min:.4g} "
                f"(equilibrated {self.sigma_min_scaled:.3g}, cond {self.cond_scaled:.3g}) "
                f"at {nonzero}")


def check_point(fn: ca.Function, name: str, matrix: str, x: np.ndarray,
                state_names: Sequence[str], row_scale: np.ndarray,
                col_scale: np.ndarray) -> PointCheck:
    """Evaluate ``fn`` (p x m, p <= m) at ``x`` and classify it (module docstring)."""
    M = np.asarray(fn(np.asarray(x, float)), float)
    state = {n: float(v) for n, v in zip(state_names, np.asarray(x, float))}
    if not np.all(np.isfinite(M)):
        return PointCheck(name, matrix, state, "undefined", math.nan, math.nan, math.inf)
    s = np.linalg.svd(M, compute_uv=False)
    st = np.linalg.svd(row_scale[:, None] * M * col_scale[None, :], compute_uv=False)
    cond = math.inf if st[-1] == 0 else float(st[0] / st[-1])
    status = "singular" if not st[-1] > SINGULAR_SIGMA else "nonsingular"
    return PointCheck(name, matrix, state, status, float(s[-1]), float(st[-1]), cond)


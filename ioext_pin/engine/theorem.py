"""Theorem 1: relative degree, Conditions 1 and 2, Gamma(x), l(x), the compensator, ``check``.

For the compact system ``x' = f + G1 u1 + G2 u2``, ``y = h`` of a :class:`~ioext_pin.engine.systems.
CompactSystem`, :class:`IOExtProblem` builds, for ``rho = (rho1, rho2)`` (``rho1`` = the internal
controller's design relative degree, ``rho2`` = the structural relative degree of ``h2``):

- ``Gamma_fn``: ``x -> Gamma`` with ``Gamma_ij = L_gj L_f^(r_i - 1) h_i`` (p x m, m = p1 + p2),
- ``l_fn``: ``x -> l`` with ``l_i = L_f^(r_i) h_i``, so ``y^(rho) = l + Gamma u``,
- ``compensator_fn``: ``(x, w) -> u = Gamma^-1 (w - l)`` (eq. ctrl_w_unk) when Gamma is square;
  when it is wide (more inputs than outputs) the weighted right inverse
  ``u = W Gamma^T (Gamma W Gamma^T)^-1 (w - l)``, ``W = diag(input_weights)`` (all ones: the
  minimum-norm solution ``pinv(Gamma) (w - l)``), which still gives ``y^(rho) = w``; undefined
  (``problem.defect``) when Gamma is tall or an auxiliary output has no relative degree,

``Gamma`` and the compensator evaluated through the open loop before the internal controller
when Condition 1 holds structurally (``Gamma = [M1 A^-1, M2]``, see
:meth:`IOExtProblem._open_loop_decoupling`): the same matrices with smaller expressions; the
compact system's own Lie chains define Condition 1 and ``l``, and the tests compare both forms,
- ``output_derivatives_fn``: ``x -> y_derivs`` = ``y_i^(k)`` for ``k < r_i`` (output-major),
- ``lie_terms_fn``: ``x -> terms``: every ``L_G L_f^k h_i``, ``k < r_i``, as a flat vector
  (row-major over ``(i, k)`` blocks of ``p`` entries; the last block of each output is a row of
  Gamma), derived for all outputs together (:func:`~ioext_pin.engine.lie.input_rows`: the
  chains' values in a graph without their repeated subexpressions).

:func:`check` decides the conditions. Condition 1 is exact: a Lie term counts as zero only when
CasADi reduces it to the constant 0 (:func:`~ioext_pin.engine.lie.is_structural_zero`); a term
that is not symbolically zero is a violation when it is nonzero on an envelope sample and
"unproven" (verdict undecided) when it is tiny on every sample (largest magnitude at most
``tol * max(1, max |Gamma|)``, ``tol = DEFAULT_TOL = 1e-9``). Condition 2 and the internal
matrix A: exact evaluation at the hover trim and the envelope's operating points, then (with
``prove=True``, the default) a proof over the whole envelope (:mod:`ioext_pin.engine.certify`);
the samples add statistics (full row rank ``p`` counted with ``SINGULAR_RTOL``,
:mod:`ioext_pin.engine.conditioning`) and a sample is a violation by the operating points'
criterion (equilibrated ``sigma_min <= SINGULAR_SIGMA`` with the certificate's scales), so that
a sampled check and an exact one call the same matrix singular.
"""

from __future__ import annotations

import math
import threading
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from ioext_pin.engine.certify import Certificate, certify, describe
from ioext_pin.engine.conditioning import SINGULAR_RTOL, condition_number, singular_mask
from ioext_pin.engine.conditioning import rank as numerical_rank
from ioext_pin.engine.envelope import Envelope
from ioext_pin.engine.known_loop import KnownLoopSystem
from ioext_pin.engine.lie import LieChain, input_rows, is_structural_zero
from ioext_pin.engine.operating import SINGULAR_SIGMA, hover_state
from ioext_pin.engine.proof import ProofBudget, point_values
from ioext_pin.engine.systems import CompactSystem, InternalController
from ioext_pin.errors import ConfigError, SingularityError
from ioext_pin.outputs import finite_or_none

__all__ = [
    "IOExtProblem",
    "CheckReport",
    "Condition1Term",
    "MatrixStats",
    "StructuralFailure",
    "check",
    "DEFAULT_TOL",
    "DEFAULT_RANK_TOL",
    "SINGULAR_COND",
]

DEFAULT_TOL = 1e-9
#: Relative singular-value threshold of Condition 2 (:mod:`ioext_pin.engine.conditioning`).
DEFAULT_RANK_TOL = SINGULAR_RTOL
#: :meth:`IOExtProblem.compensator` refuses Gamma with a condition number at or above this.
SINGULAR_COND = 1.0 / SINGULAR_RTOL


def _as_vector(value: ArrayLike, size: int, what: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float).ravel()
    if arr.size != size:
        raise ConfigError(f"{what}: expected {size} entries, got {arr.size}")
    return arr


class IOExtProblem:
    """An input-output extension problem: a compact system plus everything Theorem 1 needs.

    Parameters
    ----------
    system : CompactSystem or KnownLoopSystem
        The composed system (:func:`ioext_pin.engine.systems.compose`), or a closed loop whose
        internal controller is given as dynamics (:mod:`ioext_pin.engine.known_loop`).
    weight : float or None
        ``m g`` (N) for envelopes written in units of weight.
    ignored_state_names : sequence of str
        State names an envelope may list although this variant lacks them.
    default_envelope : Envelope or None
        Envelope :func:`check` uses when none is given.
    description : str
        Label for reports (e.g. ``"Quad-IO (aux: double_integrator)"``).
    input_weights : sequence of float or None
        ``W`` of the right inverse when Γ is wide (one positive weight per input; default ones:
        the minimum-norm solution).
    auxiliary_input_labels : sequence of str or None
        How reports name the auxiliary inputs (e.g. ``"d2f1 of rotor aux_x"``).

    Attributes
    ----------
    p, m : int
        Number of outputs and of inputs (``m = p1 + p2``); Γ is p x m.
    defect : str or None
        Why Theorem 1 cannot hold at any state (an auxiliary output without relative degree, or
        ``p > m``), else None; then ``Gamma_fn``, ``compensator_fn`` ... raise it as a
        :class:`ConfigError` where they are undefined.
    """

    def __init__(self, system: CompactSystem | KnownLoopSystem, *, weight: float | None = None,
                 ignored_state_names: Sequence[str] = (),
                 default_envelope: Envelope | None = None, description: str = "",
                 input_weights: Sequence[float] | None = None,
                 auxiliary_input_labels: Sequence[str] | None = None) -> None:
        self.system = system
        self.description = description or system.name
        self.weight = weight
        self.ignored_state_names = tuple(ignored_state_names)
        self.default_envelope = default_envelope
        self.state_names = system.state_names
        self.output_names = system.output_names
        self.input_names = system.input_names
        self.p1, self.p2, self.n = system.p1, system.p2, system.n
        self.p, self.m = len(system.output_names), system.p1 + system.p2
        self.auxiliary_input_labels = tuple(auxiliary_input_labels or
                                            system.input_names[self.p1:])
        weights = np.ones(self.m) if input_weights is None else np.asarray(input_weights, float)
        if weights.shape != (self.m,) or not np.all(weights > 0):
            raise ConfigError(f"{self.description}: input_weights needs {self.m} positive entries")
        self.input_weights = tuple(float(v) for v in weights)
        x = system.x
        self.chains = [LieChain(system.h[i], x, system.f, system.G) for i in range(self.p)]
        rho2 = [self.chains[i].structural_relative_degree(self.n) for i in range(self.p1, self.p)]
        self.rho1 = system.rho1
        self.relative_degree = tuple(self.rho1) + tuple(rho2)
        self.defect = self._structural_defect()
        self.internal_controller = InternalController.default(system)
        for attr in ("f_fn", "G_fn", "h_fn", "internal_A_fn", "internal_b_fn",
                     "internal_controller_fn", "internal_derivatives_fn",
                     "reference_assignment_fn", "open_loop_fn"):
            setattr(self, attr, getattr(system, attr))
        self._functions: dict[str, ca.Function] = {}
        #: how each of the Functions below is built, on first use (:meth:`__getattr__`)
        self._builders: dict[str, Callable[[], ca.Function]] = {}
        if None in self.relative_degree:
            return  # nothing below is defined; check() reports the defect
        rho = self.defined_relative_degree()
        w = ca.SX.sym("w", self.p)

        def drift() -> ca.SX:
            return ca.vertcat(*[self.chains[i].drift(r) for i, r in enumerate(rho)])

        open_loop = self._open_loop_decoupling()
        #: the open-loop factor M of Γ = [M1 A^-1, M2] (SX in ``system.x``), or None
        self.open_loop_M: ca.SX | None = None if open_loop is None else open_loop[0]
        if open_loop is None:  # the compact system's own chains (Condition 1 fails)
            Gamma = ca.vertcat(*[self.chains[i].inputs(r - 1) for i, r in enumerate(rho)])

            def compensator() -> ca.SX:
                u = self._solve(Gamma, w - drift())
                assert u is not None  # p <= m (built only then)
                return u
        else:
            M, l0 = open_loop
            p1 = self.p1
            Gamma = ca.horzcat(ca.mtimes(M[:, :p1], ca.solve(system.A, ca.SX.eye(p1))),
                               M[:, p1:])

            def compensator() -> ca.SX:
                if self.p == self.m:
                    v = ca.solve(M, w - l0)
                    return ca.vertcat(ca.mtimes(system.A, v[:p1]) + system.b1, v[p1:])
                # l = l0 - M1 A^-1 b1 (the compact chains' drift, smaller expressions)
                u = self._solve(Gamma, w - l0 + ca.mtimes(M[:, :p1], ca.solve(system.A,
                                                                              system.b1)))
                assert u is not None  # p <= m (built only then)
                return u
        self._functions["Gamma_fn"] = ca.Function("Gamma", [x], [Gamma], ["x"], ["Gamma"])
        self._builders["l_fn"] = lambda: ca.Function("l", [x], [drift()], ["x"], ["l"])
        if self.p <= self.m:
            self._builders["compensator_fn"] = lambda: ca.Function(
                "compensator", [x, w], [compensator()], ["x", "w"], ["u"])
        self._builders["output_derivatives_fn"] = lambda: ca.Function(
            "output_derivatives", [x],
            [ca.vertcat(*[self.chains[i].drift(k) for i, r in enumerate(rho) for k in range(r)])],
            ["x"], ["y_derivs"])
        self.term_index = [(i, k) for i, r in enumerate(rho) for k in range(r)]

        def lie_terms() -> ca.Function:
            rows = input_rows([system.h[i] for i in range(self.p)], x, system.f, system.G, rho)
            return ca.Function("lie_terms", [x], [ca.vertcat(*[rows[i][k].T for i, k in
                                                               self.term_index])],
                               ["x"], ["terms"])
        self._builders["lie_terms_fn"] = lie_terms

    def __getattr__(self, name: str) -> ca.Function:
        """The Functions that need every relative degree (and, for the compensator, p <= m):
        ``Gamma_fn``, ``l_fn``, ``compensator_fn``, ``output_derivatives_fn``, ``lie_terms_fn``
        (each but Γ built on first use: a check needs no compensator, a simulation no Lie
        terms); :class:`ConfigError` naming the structural defect when they do not exist."""
        functions = self.__dict__.get("_functions")
        if name not in _DERIVED or functions is None:
            raise AttributeError(name)
        with _BUILDING:
            if name not in functions and name in self.__dict__.get("_builders", {}):
                functions[name] = self._builders.pop(name)()
        if name in functions:
            return functions[name]
        raise ConfigError(f"{self.description}: {name[:-3]} is undefined: {self.defect}")

    def defined_relative_degree(self) -> tuple[int, ...]:
        """:attr:`relative_degree` when every output has one (a :class:`ConfigError` naming the
        defect otherwise): for code that needs Γ, l or the compensator."""
        rho = tuple(r for r in self.relative_degree if r is not None)
        if len(rho) != self.p:
            raise ConfigError(f"{self.description}: relative degree undefined: {self.defect}")
        return rho

    def _structural_defect(self) -> str | None:
        """One line saying why Theorem 1 cannot hold whatever the state, or None."""
        aux_out = self.output_names[self.p1:]
        undefined = [aux_out[i] for i, r in enumerate(self.relative_degree[self.p1:]) if r is None]
        labels = ", ".join(self.auxiliary_input_labels)
        if undefined:
            many = len(undefined) > 1
            return (f"auxiliary output{'s' if many else ''} {', '.join(undefined)} "
                    f"{'have' if many else 'has'} no relative degree: no input reaches "
                    f"{'them' if many else 'it'} within {self.n} derivatives (auxiliary inputs "
                    f"[{labels}])")
        if self.p > self.m:
            return (f"{self.p - self.p1} auxiliary outputs ({', '.join(aux_out)}) for "
                    f"{self.p2} auxiliary input{'s' if self.p2 > 1 else ''} [{labels}]: Gamma is "
                    f"{self.p}x{self.m} and cannot have rank {self.p}; declare at most {self.p2} "
                    f"auxiliary output{'s' if self.p2 > 1 else ''} or add rotors")
        return None

    def _solve(self, Gamma: ca.SX, rhs: ca.SX) -> ca.SX | None:
        """``Gamma^-1 rhs`` (square), the weighted right inverse ``W Gamma^T (Gamma W Gamma^T)^-1
        rhs`` (wide: minimises ``sum u_j^2 / W_j`` among the solutions), None (tall)."""
        if self.p == self.m:
            return ca.solve(Gamma, rhs)
        if self.p > self.m:
            return None
        WGt = ca.mtimes(ca.diag(ca.DM(self.input_weights)), Gamma.T)
        return ca.mtimes(WGt, ca.solve(ca.mtimes(Gamma, WGt), rhs))

    # -- states by name (notebooks) ----------------------------------------------------------
    def hover_state(self) -> np.ndarray:
        """The hover trim (SI, layout of :attr:`state_names`): every state 0 but the thrust
        state holding the weight (:func:`ioext_pin.engine.operating.hover_state`)."""
        return hover_state(self)

    def state(self, **values: float) -> np.ndarray:
        """A state vector (SI, layout of :attr:`state_names`) from named components, the rest at
        the hover trim: ``problem.state(phi=0.2, f3=30.0)`` (rad, N).

        Raises :class:`ConfigError` (one line, the closest name) for a name the problem's
        states lack, or a value that is not a finite number."""
        from ioext_pin.engine.operating import named_state

        return named_state(self.state_names, self.hover_state(), values)

    def named(self, x: ArrayLike) -> dict[str, float]:
        """``{state name: value}`` of a state vector ``x`` (SI)."""
        return dict(zip(self.state_names, self._x(x).tolist()))

    # -- notebook representations -------------------------------------------------------------
    def _facts(self) -> list[tuple[str, object]]:
        rho = tuple("none" if r is None else r for r in self.relative_degree)
        return [("states", self.n), ("outputs", self.output_names), ("relative degree", rho),
                ("inputs", self.input_names)] + ([("defect", self.defect)] if self.defect else [])

    def __repr__(self) -> str:
        from ioext_pin.reprs import one_line

        return one_line(type(self).__name__, self.description, self._facts())

    def _repr_html_(self) -> str:
        from ioext_pin.reprs import html_table

        facts = [f for f in self._facts() if f[0] not in ("outputs", "relative degree")]
        return html_table(self.description, facts + [("state names", self.state_names)],
                          columns=("output", "relative degree"),
                          table=[(o, "none" if r is None else r) for o, r in
                                 zip(self.output_names, self.relative_degree)])

    def _x(self, x: ArrayLike) -> np.ndarray:
        return _as_vector(x, self.n, "state x")

    def Gamma(self, x: ArrayLike) -> np.ndarray:
        """Decoupling matrix ``Gamma(x)`` (p x m) of the compact system."""
        return np.asarray(self.Gamma_fn(self._x(x)), dtype=float)

    def l(self, x: ArrayLike) -> np.ndarray:
        """Drift ``l(x)`` (p) with ``y^(rho) = l + Gamma u``."""
        return np.asarray(self.l_fn(self._x(x)), dtype=float).ravel()

    def _x_or_x1(self, x: ArrayLike) -> np.ndarray:
        arr = np.asarray(x, dtype=float).ravel()
        if arr.size == self.system.n1:
            arr = np.concatenate([arr, np.zeros(self.n - self.system.n1)])
        return self._x(arr)

    def internal_A(self, x: ArrayLike) -> np.ndarray:
        """Internal decoupling matrix ``A(x1)`` (p1 x p1); accepts ``x1`` or the full ``x``."""
        return np.asarray(self.internal_A_fn(self._x_or_x1(x)), dtype=float)

    def internal_b(self, x: ArrayLike) -> np.ndarray:
        """Internal drift ``b1(x1)`` (p1); accepts ``x1`` or the full ``x``."""
        return np.asarray(self.internal_b_fn(self._x_or_x1(x)), dtype=float).ravel()

    def output_derivatives(self, x: ArrayLike) -> np.ndarray:
        """``y_i^(k)`` for ``k < r_i`` (output-major slots)."""
        return np.asarray(self.output_derivatives_fn(self._x(x)), dtype=float).ravel()

    def reference_assignment(self, x: ArrayLike, u1: ArrayLike) -> np.ndarray:
        """Reference slots ``y1r^(i) = y1^(i)`` (internal model), ``y1r^(rho1) = u1``."""
        out = self.reference_assignment_fn(self._x(x), _as_vector(u1, self.p1, "u1"))
        return np.asarray(out, dtype=float).ravel()

    def _open_loop_decoupling(self) -> tuple[ca.SX, ca.SX] | None:
        """``(M, l0)``: decoupling matrix and drift of the open loop at the relative degree.

        With ``v1 = A^-1 (u1 - b1)`` the compact loop is the open loop
        ``x' = f_open + G_open [v1; u2]``. When the open loop has the same relative degree
        (Condition 1, checked structurally here) the compact system's Lie derivatives below that
        order coincide, so ``Gamma = [M1 A^-1, M2]`` and ``l = l0 - M1 A^-1 b1`` with
        ``M = [M1, M2]``; and ``u = Gamma^-1 (w - l)`` is ``[v1; u2] = M^-1 (w - l0)``,
        ``u1 = A v1 + b1``, smaller expressions than the compact chains' (whose drift carries
        ``A^-1`` through every derivative). ``None`` when the structure fails.
        """
        system = self.system
        chains = [LieChain(system.h[i], system.x, system.f_open, system.G_open)
                  for i in range(self.p)]
        rho = self.defined_relative_degree()
        if not all(is_structural_zero(chains[i].inputs(k))
                   for i, r in enumerate(rho) for k in range(r - 1)):
            return None
        M = ca.vertcat(*[chains[i].inputs(r - 1) for i, r in enumerate(rho)])
        l0 = ca.vertcat(*[chains[i].drift(r) for i, r in enumerate(rho)])
        return M, l0

    def compensator(self, x: ArrayLike, w: ArrayLike) -> np.ndarray:
        """``u = Gamma^-1 (w - l)`` (eq. ctrl_w_unk); for a wide Gamma the weighted right inverse
        ``u = W Gamma^T (Gamma W Gamma^T)^-1 (w - l)`` (``W = diag(input_weights)``).

        Raises :class:`SingularityError` when Gamma is singular or undefined at ``x``
        (:mod:`ioext_pin.engine.conditioning`).
        """
        x = self._x(x)
        w = _as_vector(w, self.p, "w")
        Gam, l = self.Gamma(x), self.l(x)
        s = np.linalg.svd(Gam, compute_uv=False) if np.all(np.isfinite(Gam)) else None
        if s is None or not np.all(np.isfinite(l)) or singular_mask(s[-1], s[0]):
            cond = math.inf if s is None else float(condition_number(s[-1], s[0]))
            raise SingularityError(f"Gamma is singular at x (condition number {cond:.3g}); "
                                   "the compensator is undefined there")
        if self.p == self.m:
            return np.linalg.solve(Gam, w - l)
        return np.asarray(self.compensator_fn(x, w), dtype=float).ravel()


#: held while a Function of :class:`IOExtProblem` is built (one build when threads share it)
_BUILDING = threading.RLock()
_DERIVED = ("Gamma_fn", "l_fn", "compensator_fn", "output_derivatives_fn", "lie_terms_fn")


@dataclass(frozen=True)
class Condition1Term:
    """One ``L_gj L_f^k h_i`` that Condition 1 requires to vanish."""

    output: str
    input: str
    order: int
    structural: bool
    value: float
    violated: bool
    repair: str = ""

    @property
    def status(self) -> str:
        """``"zero"`` (symbolically), ``"nonzero"`` (violates Condition 1) or ``"unproven"``
        (not reduced to 0 by CasADi although tiny on every sample: not shown to vanish)."""
        return "zero" if self.structural else ("nonzero" if self.violated else "unproven")

    def to_dict(self) -> dict[str, Any]:
        out = {"output": self.output, "input": self.input, "order": self.order,
               "structural_zero": self.structural, "status": self.status,
               "value": finite_or_none(self.value)}
        if self.violated:
            out["repair"] = self.repair
        return out


@dataclass(frozen=True)
class MatrixStats:
    """Singular-value statistics of a matrix function (p x m) over the samples; ``size`` = p,
    the rank Condition 2 needs (full row rank)."""

    holds: bool
    size: int
    rank_min: int
    sigma_min: tuple[float, float, float]  # min / median / max over samples of sigma_min
    cond: tuple[float, float, float]       # min / median / max of the condition number
    worst_index: int
    worst_state: dict[str, float]
    non_finite: int
    columns: int
    sigma_min_equilibrated: float = math.nan   # smallest over the samples (S_r M S_c)

    @property
    def shape(self) -> tuple[int, int]:
        return self.size, self.columns

    def to_dict(self) -> dict[str, Any]:
        return {"holds": self.holds, "size": self.size, "shape": list(self.shape),
                "rank_min": self.rank_min,
                "sigma_min": finite_or_none(self.sigma_min[0]),
                "cond_max": finite_or_none(self.cond[2]),
                "sigma_min_stats": dict(zip(_STATS, map(finite_or_none, self.sigma_min))),
                "cond_stats": dict(zip(_STATS, map(finite_or_none, self.cond))),
                "sigma_min_equilibrated": finite_or_none(self.sigma_min_equilibrated),
                "non_finite_samples": self.non_finite, "worst_state": self.worst_state}


_STATS = ("min", "median", "max")


def _matrix_stats(mats: np.ndarray, X: np.ndarray, names: Sequence[str],
                  row_scale: Sequence[float], col_scale: Sequence[float]) -> MatrixStats:
    """Condition 2 statistics of (N, p, m) matrices: holds when every sample is defined, has
    rank p (full row rank; :mod:`ioext_pin.engine.conditioning`) and is nonsingular by the
    operating points' criterion (equilibrated ``sigma_min > SINGULAR_SIGMA`` with the
    certificate's scales, :mod:`ioext_pin.engine.operating`)."""
    n_s, rows, cols = mats.shape
    finite = np.all(np.isfinite(mats.reshape(n_s, -1)), axis=1)
    sv = np.full((n_s, min(rows, cols)), np.nan)
    if finite.any():
        sv[finite] = np.linalg.svd(mats[finite], compute_uv=False)
    smin = np.where(finite, sv[:, -1], np.nan)
    cond = np.where(finite, condition_number(sv[:, -1], sv[:, 0]), np.inf)
    rank = np.where(finite, numerical_rank(np.where(finite[:, None], sv, 0.0)), 0)
    worst = int(np.argmax(cond))
    fin_smin = smin[finite] if finite.any() else np.array([np.nan])
    eq_min = math.nan
    if finite.any():
        scaled = (np.asarray(row_scale)[None, :, None] * mats[finite]
                  * np.asarray(col_scale)[None, None, :])
        eq_min = float(np.linalg.svd(scaled, compute_uv=False)[:, -1].min())
    return MatrixStats(
        holds=bool(finite.all() and rank.min() == rows and eq_min > SINGULAR_SIGMA),
        size=rows, rank_min=int(rank.min()), sigma_min_equilibrated=eq_min,
        sigma_min=(float(np.min(fin_smin)), float(np.median(fin_smin)), float(np.max(fin_smin))),
        cond=(float(np.min(cond)), float(np.median(cond)), float(np.max(cond))),
        worst_index=worst, worst_state={n: float(v) for n, v in zip(names, X[worst])},
        non_finite=int((~finite).sum()), columns=cols)


@dataclass(frozen=True)
class CheckReport:
    """Verdict of :func:`check`: ``holds``, ``to_dict()`` (JSON-ready), ``summary_text()``
    (text)."""

    problem: str
    output_names: tuple[str, ...]
    input_names: tuple[str, ...]
    p1: int
    rho: tuple[int, ...]
    envelope_relative_degree: tuple[int | str | None, ...]
    relative_degree_counts: tuple[dict[str, int], ...]
    condition1: tuple[Condition1Term, ...]
    condition2: MatrixStats
    internal: MatrixStats
    envelope: dict[str, Any]
    samples: int
    seed: int
    tol: float
    zero_threshold: float
    certificate: Certificate
    defined_at_hover: tuple[bool, ...]

    @property
    def proved(self) -> bool:
        """Whether Condition 2 was proven over the envelope (not only sampled)."""
        return self.certificate.status != "unproven"

    @property
    def condition1_holds(self) -> bool:
        """Condition 1 holds exactly: every required term is symbolically zero."""
        return all(t.structural for t in self.condition1)

    @property
    def status(self) -> str:
        """``proven`` / ``violated`` / ``undecided``. A sampled check (no proof) can only show a
        violation: without one it is ``undecided`` (a sample, not a proof)."""
        cert = self.certificate.status
        sampled_fail = not (self.condition2.holds and self.internal.holds)
        if any(t.violated for t in self.condition1) or cert == "violated" or sampled_fail:
            return "violated"
        if not self.condition1_holds or cert != "proven":
            return "undecided"
        return "proven"

    @property
    def holds(self) -> bool:
        """Theorem 1's conditions are shown: Condition 1 exactly and Condition 2 proven over the
        envelope (never on samples alone)."""
        return self.status == "proven"

    @property
    def cached(self) -> str | None:
        """The proof cache's key when the proofs were read from it
        (:mod:`ioext_pin.engine.proof_cache`), else None."""
        keys = [c.proof.cached for c in (self.certificate.gamma, self.certificate.internal)
                if c.proof is not None and c.proof.cached is not None]
        return keys[0] if keys else None

    @property
    def violations(self) -> tuple[Condition1Term, ...]:
        return tuple(t for t in self.condition1 if t.violated)

    def to_dict(self) -> dict[str, Any]:
        p1 = self.p1
        cert = self.certificate.to_dict()
        gamma, internal = cert["gamma"], cert["internal_A"]
        c2 = self.condition2.to_dict() | {
            "holds": self.condition2.holds and gamma["status"] == "proven",
            "status": gamma["status"], "bound": gamma["bound"], "bound_raw": gamma["bound_raw"],
            "proof": gamma["proof"], "operating_points": gamma["operating_points"],
            "equilibration": gamma["equilibration"]}
        ia = self.internal.to_dict() | {
            "holds": self.internal.holds and internal["status"] == "proven",
            "status": internal["status"], "bound": internal["bound"],
            "bound_raw": internal["bound_raw"], "proof": internal["proof"],
            "operating_points": internal["operating_points"]}
        return {
            "verdict": self.status,
            "method": "proof" if self.proved else "samples",
            "cached": self.cached is not None, "cache_key": self.cached,
            "problem": self.problem,
            "outputs": {"primary": list(self.output_names[:p1]),
                        "auxiliary": list(self.output_names[p1:])},
            "inputs": list(self.input_names),
            "relative_degree": {
                "primary": list(self.envelope_relative_degree[:p1]),
                "auxiliary": list(self.envelope_relative_degree[p1:]),
                "design_primary": list(self.rho[:p1]),
                "theorem": list(self.rho),
                "counts": {n: c for n, c in zip(self.output_names, self.relative_degree_counts)},
                "defined_at_hover": dict(zip(self.output_names, self.defined_at_hover)),
            },
            "condition1": {"holds": self.condition1_holds,
                           "exact": True,
                           "violations": [t.to_dict() for t in self.violations],
                           "unproven": [t.to_dict() for t in self.condition1
                                        if t.status == "unproven"],
                           "terms": [t.to_dict() for t in self.condition1]},
            "condition2": c2,
            "internal_A": ia,
            "envelope": self.envelope,
            "samples": self.samples,
            "seed": self.seed,
            "tolerance": {"relative": self.tol, "zero_threshold": self.zero_threshold},
        }

    def _facts(self) -> list[tuple[str, object]]:
        c1 = ("holds exactly" if self.condition1_holds else
              "violated" if self.violations else "unproven")
        return [("verdict", self.status), ("Condition 1", c1),
                ("Gamma sigma_min (min over samples)", self.condition2.sigma_min[0]),
                ("internal A sigma_min (min over samples)", self.internal.sigma_min[0]),
                ("samples", self.samples), ("seed", self.seed)]

    def __repr__(self) -> str:
        from ioext_pin.reprs import one_line

        return one_line(type(self).__name__, self.problem, self._facts()[:2])

    def _repr_html_(self) -> str:
        from ioext_pin.reprs import html_table

        return html_table(f"{self.problem}: {self.verdict_line()}", self._facts())

    def verdict_line(self) -> str:
        status = self.status
        gamma, internal = self.certificate.gamma, self.certificate.internal
        cached = (f"cached proof {self.cached[:12]}: " if self.cached is not None else "")
        if status == "proven":
            assert gamma.proof is not None and internal.proof is not None
            return (f"verdict: proven ({cached}Theorem 1 holds on the whole envelope: Condition 1 "
                    f"exactly, Gamma sigma_min >= {gamma.proof.bound:.3g} and internal A "
                    f"sigma_min >= {internal.proof.bound:.3g}, equilibrated)")
        why = [cached[:-2]] if cached else []
        for v in self.violations[:1]:
            why.append(f"Condition 1 fails: {v.input} enters {v.output} at order {v.order}; "
                       f"{v.repair}")
        unproven = [t for t in self.condition1 if t.status == "unproven"]
        if unproven:
            t = unproven[0]
            why.append(f"Condition 1 unproven: L_{t.input} L_f^{t.order} {t.output} is not "
                       "symbolically zero")
        for cert, stats in ((gamma, self.condition2), (internal, self.internal)):
            if cert.status in ("violated", "undecided"):
                why.append(describe(cert))
            elif not stats.holds:
                worst = ", ".join(f"{k}={v:.4g}" for k, v in stats.worst_state.items()
                                  if v != 0.0)
                why.append(f"{cert.matrix} singular or undefined on a sample (rank min "
                           f"{stats.rank_min}/{stats.size}, equilibrated sigma_min "
                           f"{stats.sigma_min_equilibrated:.3g} <= {SINGULAR_SIGMA:g} or "
                           f"undefined; worst at {worst})")
        if status == "undecided" and self.certificate.status == "unproven" \
                and self.condition1_holds:
            why.append(f"Condition 2: no failure in {self.samples} samples and at the operating "
                       "points; a sample, not a proof (run without --no-prove to prove it)")
        return f"verdict: {status} (" + "; ".join(why) + ")"

    def summary_text(self) -> str:
        p1, names = self.p1, self.output_names
        rd = self.envelope_relative_degree

        def tup(vals: Sequence[Any]) -> str:
            return "(" + ", ".join(str(v) for v in vals) + ")"

        lines = [f"{self.problem}: {self.samples} samples, seed {self.seed}, "
                 f"envelope {self.envelope.get('source', '?')}",
                 f"relative degree  primary {tup(names[:p1])} = {tup(rd[:p1])}, auxiliary "
                 f"{tup(names[p1:])} = {tup(rd[p1:])} (over the envelope)",
                 f"                 Theorem 1 uses rho = {tup(self.rho)} (rho1 = "
                 f"{tup(self.rho[:p1])}: the internal controller's design) in Condition 1 and "
                 f"Gamma" + ("" if tuple(rd) == tuple(self.rho) else
                             ": not the relative degree over the envelope")]
        for name, counts in zip(names, self.relative_degree_counts):
            if len(counts) > 1:
                lines.append(f"  {name}: relative degree varies over the envelope {counts}")
        lines.append("Condition 1 (invariance of rho1): L_gj L_f^k h_i = 0 for k < r_i - 1")
        width = max([len(n) for n in self.input_names] + [9])
        lines.append("  " + f"{'output':<8}{'k':>2}  " + "".join(f"{n:>{width + 1}}"
                                                                  for n in self.input_names))
        rows: dict[tuple[str, int], list[Condition1Term]] = {}
        for t in self.condition1:
            rows.setdefault((t.output, t.order), []).append(t)
        for (out, k), terms in rows.items():
            cells = ["0" if t.structural else (f"{t.value:.2e}" + ("!" if t.violated else ""))
                     for t in terms]
            lines.append("  " + f"{out:<8}{k:>2}  " + "".join(f"{c:>{width + 1}}" for c in cells))
        if not rows:
            lines.append("  (no terms: every primary output has relative degree 1)")
        lines.append(f"  0 = symbolically zero; numbers = max |.| over samples (not zero: "
                     f"Condition 1 needs symbolic zeros); ! = above {self.zero_threshold:.1e}")
        for v in self.violations:
            lines.append(f"  violated: {v.input} enters {v.output} at order {v.order} "
                         f"(max |L_g L_f^k h| = {v.value:.3g}); {v.repair}")
        c1 = ("holds (exactly)" if self.condition1_holds else
              "VIOLATED" if self.violations else "UNPROVEN (a term is not symbolically zero)")
        lines.append(f"  -> {c1}")
        n_rows, n_cols = self.condition2.shape
        gamma_title = (f"Condition 2 (Gamma at rho = {tup(self.rho)} nonsingular)"
                       if n_rows == n_cols else
                       f"Condition 2 (Gamma {n_rows}x{n_cols} at rho = {tup(self.rho)} of full "
                       "row rank)")
        for title, st in ((gamma_title, self.condition2),
                          ("Internal controller A (well-posedness)", self.internal)):
            lines.append(f"{title}: rank min {st.rank_min}/{st.size}, sigma_min min/median/max = "
                         f"{st.sigma_min[0]:.4g} / {st.sigma_min[1]:.4g} / {st.sigma_min[2]:.4g}, "
                         f"cond min/median/max = {st.cond[0]:.4g} / {st.cond[1]:.4g} / "
                         f"{st.cond[2]:.4g}")
            if st.non_finite:
                lines.append(f"  undefined (non-finite) at {st.non_finite} samples")
            worst = ", ".join(f"{k}={v:.4g}" for k, v in st.worst_state.items())
            lines.append(f"  worst state: {worst}")
            lines.append(f"  -> {'no failure on the samples' if st.holds else 'VIOLATED'}")
        lines.append("Operating points (exact; equilibrated sigma_min <= 1e-6 is singular):")
        for cert in (self.certificate.gamma, self.certificate.internal):
            lines += [pt.line() for pt in cert.points]
        undefined = [n for n, ok in zip(names, self.defined_at_hover) if not ok]
        if undefined:
            lines.append(f"  relative degree not defined at the hover trim for "
                         f"{', '.join(undefined)} (its row of Gamma vanishes there)")
        if self.proved:
            lines.append("Proof over the envelope (interval branch and bound):")
            lines += ["  " + describe(c) for c in (self.certificate.gamma,
                                                   self.certificate.internal)]
        elif self.violations:
            lines.append("Proof over the envelope: not run (Condition 1 fails: Theorem 1 is "
                         "violated whatever Condition 2 says)")
        else:
            lines.append("Proof over the envelope: not run (--no-prove: the samples can show a "
                         "violation, never that Condition 2 holds)")
        lines.append(self.verdict_line())
        return "\n".join(lines)


@dataclass(frozen=True)
class StructuralFailure:
    """Verdict of :func:`check` for a problem that fails whatever the state (``reason``)."""

    problem: str
    output_names: tuple[str, ...]
    input_names: tuple[str, ...]
    p1: int
    rho: tuple[int | None, ...]
    reason: str
    envelope: dict[str, Any]
    holds: bool = False

    def to_dict(self) -> dict[str, Any]:
        p1 = self.p1
        return {"verdict": "violated", "reason": self.reason, "problem": self.problem,
                "outputs": {"primary": list(self.output_names[:p1]),
                            "auxiliary": list(self.output_names[p1:])},
                "inputs": list(self.input_names),
                "relative_degree": {"primary": list(self.rho[:p1]),
                                    "auxiliary": list(self.rho[p1:]), "theorem": list(self.rho)},
                "condition1": None, "condition2": None, "envelope": self.envelope,
                "samples": 0}

    def verdict_line(self) -> str:
        return f"verdict: violated ({self.reason})"

    def __repr__(self) -> str:
        from ioext_pin.reprs import one_line

        return one_line(type(self).__name__, self.problem, [("verdict", "violated"),
                                                            ("reason", self.reason)])

    def _repr_html_(self) -> str:
        from ioext_pin.reprs import html_table

        return html_table(self.problem, [("verdict", "violated"), ("reason", self.reason)])

    def summary_text(self) -> str:
        names = ", ".join(f"{n}: {'none' if r is None else r}"
                          for n, r in zip(self.output_names, self.rho))
        return f"{self.problem}: relative degrees {names}\n{self.verdict_line()}"


def _first_nonzero(block: np.ndarray, threshold: float) -> np.ndarray:
    """Per sample: is any entry of ``block`` (N, p) above ``threshold`` (or non-finite)?"""
    return np.any(~(np.abs(block) <= threshold), axis=1)


def check(problem: IOExtProblem, envelope: Envelope | None = None, *, samples: int = 2000,
          seed: int = 0, tol: float = DEFAULT_TOL, prove: bool = True,
          budget: ProofBudget | None = None) -> CheckReport | StructuralFailure:
    """Check Theorem 1's conditions for ``problem``: Condition 1 exactly (symbolic zeros), Γ and
    the internal A exactly at the hover trim and the envelope's operating points
    (:mod:`ioext_pin.engine.certify`), with ``prove`` a proof of Condition 2 over the whole
    envelope (``budget`` per matrix, default :data:`ioext_pin.limits.PROOF_SECONDS`; cached on disk,
    :mod:`ioext_pin.engine.proof_cache`; skipped when Condition 1 fails, which decides the
    verdict), and statistics over ``samples`` states of ``envelope``. Without ``prove`` the
    verdict is ``violated`` or ``undecided``, never ``proven``.

    Parameters
    ----------
    problem : the problem (e.g. :func:`ioext_pin.platforms.quadrotor.load_problem`).
    envelope : operating envelope; default ``problem.default_envelope``.
    samples, seed : number of uniform samples and the seed of ``numpy.random.default_rng``.
    tol : relative tolerance for zero tests (module docstring); ranks use
        :data:`ioext_pin.engine.conditioning.SINGULAR_RTOL`.

    Notes
    -----
    Returns a :class:`StructuralFailure` (verdict violated, no sampling) when the problem cannot
    satisfy Theorem 1 at any state (``problem.defect``: an auxiliary output without relative
    degree, or more outputs than inputs).

    Examples
    --------
    >>> from ioext_pin.platforms.quadrotor import load_problem
    >>> report = check(load_problem(), samples=200, seed=0)
    >>> report.holds, report.status, report.condition2.shape, report.rho
    (True, 'proven', (6, 6), (3, 3, 3, 2, 2, 2))
    >>> check(load_problem(), samples=200, seed=0, prove=False).status
    'undecided'
    """
    envelope = envelope if envelope is not None else problem.default_envelope
    if envelope is None:
        raise ConfigError(f"{problem.description}: no envelope given and no default envelope")
    if problem.defect is not None:
        return StructuralFailure(problem.description, problem.output_names, problem.input_names,
                                 problem.p1, problem.relative_degree, problem.defect,
                                 envelope.to_dict(problem))
    X = envelope.sample(problem, samples, seed)
    N, m, rho = X.shape[0], problem.m, problem.defined_relative_degree()
    terms = point_values(problem.lie_terms_fn, X).reshape(N, len(problem.term_index), m)
    index = {ik: m for m, ik in enumerate(problem.term_index)}
    Gam = terms[:, [index[(i, r - 1)] for i, r in enumerate(rho)], :]
    finite = Gam[np.isfinite(Gam)]
    threshold = tol * max(1.0, float(np.max(np.abs(finite))) if finite.size else 1.0)

    # Relative degree at every sample, extending the Lie chain where all computed terms vanish.
    env_rd, counts = [], []
    for i, r in enumerate(rho):
        rd = np.zeros(N, dtype=int)
        for k in range(r):
            hit = (rd == 0) & _first_nonzero(terms[:, index[(i, k)], :], threshold)
            rd[hit] = k + 1
        k = r
        while (rd == 0).any() and k < problem.n:
            pending = np.flatnonzero(rd == 0)
            fn = ca.Function("lie_term", [problem.system.x], [problem.chains[i].inputs(k)])
            block = point_values(fn, X[pending]).reshape(pending.size, m)
            rd[pending[_first_nonzero(block, threshold)]] = k + 1
            k += 1
        c = Counter(int(v) for v in rd)
        counts.append({("none" if v == 0 else str(v)): n for v, n in sorted(c.items())})
        env_rd.append((None if rd[0] == 0 else int(rd[0])) if len(c) == 1 else "varies")

    # Condition 1: L_gj L_f^k h_i = 0 for primary outputs, k < r_i - 1, every input j.
    cond1 = []
    for i in range(problem.p1):
        for k in range(rho[i] - 1):
            row = problem.chains[i].inputs(k)
            for j, jname in enumerate(problem.input_names):
                structural = is_structural_zero(row[0, j])
                vals = terms[:, index[(i, k)], j]
                value = 0.0 if structural else (
                    float(np.max(np.abs(vals))) if np.all(np.isfinite(vals)) else math.inf)
                violated = not structural and not value <= threshold
                more = rho[i] - 1 - k
                repair = (f"add {more} integrator{'s' if more > 1 else ''} on {jname} "
                          f"(dynamic extension) so that it enters {problem.output_names[i]} "
                          f"at order {rho[i] - 1}") if violated else ""
                cond1.append(Condition1Term(problem.output_names[i], jname, k, structural,
                                            value, violated, repair))

    A = point_values(problem.internal_A_fn, X)
    cert = certify(problem, envelope, prove=prove and not any(t.violated for t in cond1),
                   budget=budget)
    hover = hover_state(problem)
    at_hover = np.asarray(problem.Gamma_fn(hover), float)
    defined_at_hover = tuple(bool(np.any(at_hover[i] != 0.0)) for i in range(problem.p))
    report = CheckReport(
        problem=problem.description, output_names=problem.output_names,
        input_names=problem.input_names, p1=problem.p1, rho=rho,
        envelope_relative_degree=tuple(env_rd), relative_degree_counts=tuple(counts),
        condition1=tuple(cond1),
        condition2=_matrix_stats(Gam, X, problem.state_names, cert.gamma.row_scale,
                                 cert.gamma.col_scale),
        internal=_matrix_stats(A, X, problem.state_names, cert.internal.row_scale,
                               cert.internal.col_scale),
        envelope=envelope.to_dict(problem), samples=N, seed=int(seed), tol=tol,
        zero_threshold=threshold,
        certificate=cert,
        defined_at_hover=defined_at_hover)
    return report

"""Tracking law of the outer loop (eq. control2) with gains checked Hurwitz.

With ``y^(rho) = w`` (Theorem 1), the law

    w_i = yd_i^(r_i) + sum_{k=0}^{r_i-1} L_{i,k} (yd_i^(k) - y_i^(k)) + L_{I,i} zeta_i,
    zeta_i' = yd_i - y_i                      (integral action, only on chosen outputs)

gives per output the error dynamics ``e^(r) + L_{r-1} e^(r-1) + ... + L_0 e (+ L_I zeta) = 0`` with
``e = yd - y``: characteristic polynomial ``s^r + L_{r-1} s^{r-1} + ... + L_0``, or with integral
action ``s^(r+1) + L_{r-1} s^r + ... + L_0 s + L_I``. ``L_{i,k}`` multiplies the order-``k`` error,
so the paper's ``L1, L2, L3`` are orders 0, 1, 2 here.

Defaults: the paper's values (order 3: ``30, 20, 7.5``; order 2: ``32, 15``), otherwise the
coefficients of ``(s + 3)^r``. The default integral gain places the extra pole at about half the
slowest tracking pole: ``L_I = L_0 * lambda_min / 2`` with ``lambda_min`` the smallest ``|Re|``
of the roots, then the augmented polynomial is checked Hurwitz like every other gain.

Slot layouts (shared with :mod:`ioext_pin.engine.systems`): desired derivatives ``yd`` output-major
with
orders ``0..r_i`` (``sum(r) + p`` entries); measured derivatives ``y`` with orders ``0..r_i - 1``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from ioext_pin.errors import GainError

__all__ = [
    "PAPER_GAINS",
    "TrackingGains",
    "characteristic_polynomial",
    "hurwitz_roots_check",
    "default_gains",
    "default_integral_gain",
    "tracking_law",
    "tracking_law_fn",
    "error_dynamics_matrices",
]

PAPER_GAINS: dict[int, tuple[float, ...]] = {3: (30.0, 20.0, 7.5), 2: (32.0, 15.0)}


def characteristic_polynomial(gains: ArrayLike, integral: float = 0.0) -> np.ndarray:
    """Coefficients (highest power first) of the error polynomial of one output.

    ``gains[k]`` is ``L_k``; with ``integral != 0`` the polynomial is ``s p(s) + L_I``.
    """
    poly = np.concatenate([[1.0], np.asarray(gains, float)[::-1]])
    return np.append(poly, float(integral)) if integral else poly


def _format_poly(poly: np.ndarray) -> str:
    deg = len(poly) - 1
    terms = [f"{c:g} s^{deg - k}" if deg - k > 1 else (f"{c:g} s" if deg - k == 1 else f"{c:g}")
             for k, c in enumerate(poly)]
    return " + ".join(terms)


def hurwitz_roots_check(what: str, gains: ArrayLike, integral: float = 0.0) -> np.ndarray:
    """Roots of the error polynomial; raise :class:`GainError` unless all have ``Re < 0``."""
    values = np.asarray(gains, float)
    if not np.all(np.isfinite(values)) or not np.isfinite(integral):
        raise GainError(f"{what}: gains must be finite numbers, got {list(values)}")
    poly = characteristic_polynomial(values, integral)
    roots = np.roots(poly)
    if roots.size and np.max(roots.real) >= 0.0:
        shown = ", ".join(f"{r.real:.4g}{r.imag:+.4g}j" for r in roots)
        raise GainError(f"{what}: {_format_poly(poly)} is not Hurwitz (roots {shown})")
    return roots


def default_gains(order: int) -> tuple[float, ...]:
    """Paper gains for orders 2 and 3, else the coefficients of ``(s + 3)^order`` (low first)."""
    if order in PAPER_GAINS:
        return PAPER_GAINS[order]
    return tuple(float(c) for c in np.poly(np.full(order, -3.0))[1:][::-1])


def default_integral_gain(gains: Sequence[float]) -> float:
    """``L_0 * lambda_min / 2``: the integral pole near half the slowest tracking pole's rate."""
    roots = hurwitz_roots_check("tracking gains", gains)
    return float(gains[0]) * float(np.min(np.abs(roots.real))) / 2.0


@dataclass(frozen=True)
class TrackingGains:
    """Per-output tracking gains ``L_{i,0..r_i-1}`` and optional integral gains.

    ``integral[i] == 0`` means no integral action on output ``i``. Every polynomial is checked
    Hurwitz on construction (:class:`GainError` names the output and the roots).
    """

    output_names: tuple[str, ...]
    gains: tuple[tuple[float, ...], ...]
    integral: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        names = tuple(self.output_names)
        gains = tuple(tuple(float(g) for g in row) for row in self.gains)
        integral = tuple(float(v) for v in self.integral) or (0.0,) * len(gains)
        if len(names) != len(gains) or len(integral) != len(gains):
            raise GainError("tracking gains: one gain row and one integral gain per output")
        if any(len(row) == 0 for row in gains):
            raise GainError("tracking gains: every output needs at least one gain")
        for name, row, li in zip(names, gains, integral):
            hurwitz_roots_check(f"output {name}", row)
            if li:
                hurwitz_roots_check(f"output {name} with integral action", row, li)
        object.__setattr__(self, "output_names", names)
        object.__setattr__(self, "gains", gains)
        object.__setattr__(self, "integral", integral)

    @classmethod
    def defaults(cls, output_names: Sequence[str], relative_degree: Sequence[int],
                 integral_on: Iterable[str] = ()) -> TrackingGains:
        """Default gains (module docstring) with default integral action on ``integral_on``."""
        gains = [default_gains(int(r)) for r in relative_degree]
        return cls(tuple(output_names), tuple(gains)).with_integral(integral_on)

    def with_integral(self, outputs: Iterable[str] | Mapping[str, float]) -> TrackingGains:
        """Copy with integral action on ``outputs`` (names; a mapping gives explicit gains)."""
        chosen = dict(outputs) if isinstance(outputs, Mapping) else {n: None for n in outputs}
        unknown = sorted(set(chosen) - set(self.output_names))
        if unknown:
            raise GainError(f"integral action: unknown outputs {unknown} "
                            f"(outputs: {list(self.output_names)})")
        integral = [
            (default_integral_gain(row) if (given := chosen[name]) is None else float(given))
            if name in chosen else li
            for name, row, li in zip(self.output_names, self.gains, self.integral)]
        return TrackingGains(self.output_names, self.gains, tuple(integral))

    @property
    def relative_degree(self) -> tuple[int, ...]:
        """Number of gains per output (the relative degree the gains are for)."""
        return tuple(len(row) for row in self.gains)

    @property
    def integral_indices(self) -> tuple[int, ...]:
        """Indices of the outputs with integral action (order of the ``zeta`` state)."""
        return tuple(i for i, li in enumerate(self.integral) if li)

    def flat(self) -> np.ndarray:
        """Gains in slot layout (output-major, orders ``0..r_i - 1``)."""
        return np.concatenate([np.asarray(row) for row in self.gains])


def _offsets(orders: Sequence[int], extra: int) -> np.ndarray:
    return np.concatenate([[0], np.cumsum([r + extra for r in orders])]).astype(int)


def tracking_law(gains: TrackingGains, yd: np.ndarray, y: np.ndarray,
                 zeta: np.ndarray | None = None) -> np.ndarray:
    """``w`` (eq. control2) from desired slots ``yd`` (orders ``0..r``), measured slots ``y``
    (orders ``0..r-1``) and the integral state ``zeta`` (one entry per integral output)."""
    r = gains.relative_degree
    od, om = _offsets(r, 1), _offsets(r, 0)
    yd, y = np.asarray(yd, float), np.asarray(y, float)
    zeta = np.zeros(len(gains.integral_indices)) if zeta is None else np.asarray(zeta, float)
    w = np.array([yd[od[i] + ri] + np.dot(gains.gains[i], yd[od[i]:od[i] + ri] - y[om[i]:om[i + 1]])
                  for i, ri in enumerate(r)])
    for slot, i in enumerate(gains.integral_indices):
        w[i] += gains.integral[i] * zeta[slot]
    return w


def tracking_law_fn(gains: TrackingGains) -> ca.Function:
    """CasADi ``(yd, y, zeta) -> (w, zeta_dot)`` with the gains baked in (``zeta_dot = yd - y``
    on the integral outputs)."""
    r = gains.relative_degree
    od, om = _offsets(r, 1), _offsets(r, 0)
    idx = gains.integral_indices
    yd, y = ca.SX.sym("yd", int(od[-1])), ca.SX.sym("y", int(om[-1]))
    zeta = ca.SX.sym("zeta", len(idx))
    w = []
    for i, ri in enumerate(r):
        wi = yd[od[i] + ri]
        for k in range(ri):
            wi += gains.gains[i][k] * (yd[od[i] + k] - y[om[i] + k])
        w.append(wi)
    for slot, i in enumerate(idx):
        w[i] += gains.integral[i] * zeta[slot]
    zdot = ca.vertcat(*[yd[od[i]] - y[om[i]] for i in idx]) if idx else ca.SX(0, 1)
    return ca.Function("tracking_law", [yd, y, zeta], [ca.vertcat(*w), zdot],
                       ["yd", "y", "zeta"], ["w", "zeta_dot"])


def error_dynamics_matrices(gains: TrackingGains) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C)`` of the closed-loop error dynamics ``eps' = A eps + B d``, ``e = C eps``.

    Per output ``i`` the state block is ``[zeta_i (integral outputs only), e_i, ..., e_i^(r_i-1)]``
    (blocks in output order), ``d`` (``p``) is an additive disturbance on ``y^(rho)`` (``y^(rho) =
    w + d``, so ``e^(r)`` receives ``-d``) and ``C`` picks ``e_i``. ``A`` is block-diagonal with
    companion blocks whose characteristic polynomials are :func:`characteristic_polynomial`.
    Feed them to ``control.StateSpace(A, B, C, 0)``.
    """
    blocks, sizes = [], []
    for row, li in zip(gains.gains, gains.integral):
        poly = characteristic_polynomial(row, li)
        m = len(poly) - 1
        block = np.zeros((m, m))
        block[:-1, 1:] = np.eye(m - 1)
        block[-1, :] = -poly[1:][::-1]
        blocks.append(block)
        sizes.append(m)
    n, p = sum(sizes), len(sizes)
    A, B, C = np.zeros((n, n)), np.zeros((n, p)), np.zeros((p, n))
    start = 0
    for i, (block, m, li) in enumerate(zip(blocks, sizes, gains.integral)):
        A[start:start + m, start:start + m] = block
        B[start + m - 1, i] = -1.0
        C[i, start + (1 if li else 0)] = 1.0
        start += m
    return A, B, C

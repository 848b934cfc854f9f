"""Closed forms of det Γ and of the internal det A for a Quad-IO platform (sympy).

An independent second derivation of the engine's matrices, straight from the paper's equations
(eq. sigma_p_quad, sigma_a_1_quad, sigma_a_quad) rather than through Lie derivatives: the outputs
``y = [v, psi, phi, theta]`` are differentiated along the open-loop plant with the inputs
``v1 = [d2f3, tau]`` and ``u2 = [d2f1, d2f2]`` until an input appears, which gives
``y^(rho) = l0(x) + D(x) [v1; u2]``. The certified internal controller computes its ``A(x1)`` from
the same rows with the auxiliary thrusts off (``c2 = 0``) and applies ``v1 = A^-1 (u1 - b1)``, so

    Γ(x) = D(x) blockdiag(A(x1)^-1, I2),        det Γ = det D / det A.

The platform's parameters enter as exact rationals; determinants are taken over a polynomial
domain in ``cos``/``sin`` symbols and reduced modulo ``cos^2 + sin^2 = 1``. For the bundled
platform this gives ``det Γ = 1 / (f3^2 cos(phi))`` and ``det A = f3^2 cos(phi) / (m^3 J^3
cos(theta))``: Γ is never singular where it is defined; it is undefined where the internal
controller is (``f3 = 0`` or ``cos(phi) = 0``) and at the Euler-angle singularity
``cos(theta) = 0``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np
import sympy as sp

from ioext_pin.errors import ConfigError
from ioext_pin.gamma.closed_form_parameters import axis_factor, parameters
from ioext_pin.platforms.model import Platform
from ioext_pin.platforms.quadrotor import OUTPUT_NAMES, STATE_NAMES

__all__ = ["ClosedForm", "derive", "summary_data", "evaluate"]

_OUTPUTS = tuple(zip(OUTPUT_NAMES, (3, 3, 3, 2, 2, 2)))
_MAX_DENOMINATOR = 10**12


def _exact(value: float) -> sp.Rational:
    """A float parameter as an exact rational (denominator <= 1e12)."""
    frac = Fraction(float(value)).limit_denominator(_MAX_DENOMINATOR)
    return sp.Rational(frac.numerator, frac.denominator)


def _exact_matrix(values: Any) -> sp.Matrix:
    arr = np.atleast_2d(np.asarray(values, float))
    return sp.Matrix(arr.shape[0], arr.shape[1], [_exact(v) for v in arr.ravel()])


@dataclass(frozen=True)
class ClosedForm:
    """det Γ, det A and the sets where Γ is singular or undefined, in the state symbols.

    Attributes
    ----------
    platform : name of the platform the parameters came from.
    symbols : state name -> sympy Symbol (angles in rad, thrusts in N).
    det_gamma, det_A : simplified determinants (sympy expressions of the states).
    singular_factors : factors of det Γ's numerator: Γ is singular exactly where one vanishes
        (empty: never singular where defined).
    A_singular_factors : factors of det A's numerator: the internal controller (and so Γ) is
        undefined where one vanishes.
    pole_factors : factors of the denominators of D's and A's entries (Euler-angle singularity).
    D, A : the open-loop decoupling matrix D (6x6) and the internal A (4x4), sympy.
    """

    platform: str
    symbols: dict[str, sp.Symbol]
    det_gamma: sp.Expr
    det_A: sp.Expr
    singular_factors: tuple[sp.Expr, ...]
    A_singular_factors: tuple[sp.Expr, ...]
    pole_factors: tuple[sp.Expr, ...]
    D: sp.Matrix = field(repr=False)
    A: sp.Matrix = field(repr=False)

    @functools.cached_property
    def _numeric(self) -> dict[str, Any]:
        x = [self.symbols[n] for n in STATE_NAMES]
        return {
            "det_gamma": sp.lambdify([x], self.det_gamma, "numpy"),
            "det_A": sp.lambdify([x], self.det_A, "numpy"),
            "D": sp.lambdify([x], self.D, "numpy"),
            "A": sp.lambdify([x], self.A, "numpy"),
        }

    def _columns(self, X: np.ndarray) -> list[np.ndarray]:
        X = np.atleast_2d(np.asarray(X, float))
        if X.shape[-1] != len(STATE_NAMES):
            raise ConfigError(f"states must have {len(STATE_NAMES)} columns, got {X.shape}")
        return list(X.T)

    def det_gamma_at(self, X: np.ndarray) -> np.ndarray:
        """det Γ at states X (N, 18) by the closed form, (N,)."""
        cols = self._columns(X)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.broadcast_to(self._numeric["det_gamma"](cols), (len(cols[0]),)).astype(float)

    def det_A_at(self, X: np.ndarray) -> np.ndarray:
        """det A at states X (N, 18) (only the first 14 states matter), (N,)."""
        cols = self._columns(X)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.broadcast_to(self._numeric["det_A"](cols), (len(cols[0]),)).astype(float)

    def gamma_at(self, x: np.ndarray) -> np.ndarray:
        """Γ(x) = D(x) blockdiag(A^-1, I2) from this derivation, (6, 6); one state (18,)."""
        x = np.asarray(x, float).reshape(-1)
        D = np.array(self._numeric["D"](x), float)
        A = np.array(self._numeric["A"](x), float)
        return np.hstack([D[:, :4] @ np.linalg.inv(A), D[:, 4:]])

    @property
    def identically_singular(self) -> bool:
        """det Γ ≡ 0: Γ is singular at every state (structurally singular)."""
        return self.det_gamma == 0

    def singular_set(self) -> str:
        """The set where Γ is singular, as a formula (``"empty"`` when there is none,
        ``"everywhere"`` when det Γ ≡ 0)."""
        if self.identically_singular:
            return "everywhere (det Gamma = 0 identically)"
        return _zero_set(self.singular_factors)

    def undefined_set(self) -> str:
        """The set where Γ is undefined (A singular or a pole of the equations), as a formula."""
        return _zero_set(self.A_singular_factors + self.pole_factors)

    def to_dict(self) -> dict[str, str | bool]:
        """Plain-text and LaTeX forms for reports (JSON-ready)."""
        return {
            "platform": self.platform,
            "det_gamma": sp.sstr(self.det_gamma),
            "det_A": sp.sstr(self.det_A),
            "det_gamma_latex": sp.latex(_readable(self.det_gamma)),
            "det_A_latex": sp.latex(_readable(self.det_A)),
            "singular_set": self.singular_set(),
            "undefined_set": self.undefined_set(),
            "identically_singular": self.identically_singular,
        }


def _readable(expr: sp.Expr, digits: int = 4) -> sp.Expr:
    """``expr`` with its non-integer rational constants (exact binary values of the platform's
    numbers, e.g. 64000000000000/6466042647) shown as ``digits``-digit decimals: for reading
    only (the plain-text form stays exact)."""
    return expr.xreplace({r: sp.Float(r, digits) for r in expr.atoms(sp.Rational) if r.q != 1})


def _zero_set(factors: tuple[sp.Expr, ...]) -> str:
    if not factors:
        return "empty"
    return " or ".join(f"{sp.sstr(f)} = 0" for f in factors)


def _state_symbols() -> dict[str, sp.Symbol]:
    return {name: sp.Symbol(name, real=True) for name in STATE_NAMES}


def _open_loop_decoupling(mass: sp.Expr, inertia: sp.Matrix, gravity: sp.Expr,
                          aux_wrench: sp.Matrix, s: dict[str, sp.Symbol],
                          trig: dict[str, sp.Symbol]) -> sp.Matrix:
    """D(x): coefficients of [d2f3, tau, d2f1, d2f2] in y^(rho), trig as symbols ``c_*``/``s_*``.

    Also asserts the lower derivatives are input-free (Condition 1 / the relative degree)."""
    cf, sf, ct, st, cp, sp_ = (trig[k] for k in ("c_phi", "s_phi", "c_theta", "s_theta",
                                                  "c_psi", "s_psi"))
    R = (sp.Matrix([[cp, -sp_, 0], [sp_, cp, 0], [0, 0, 1]])
         * sp.Matrix([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])
         * sp.Matrix([[1, 0, 0], [0, cf, -sf], [0, sf, cf]]))
    omega = sp.Matrix([s["wx"], s["wy"], s["wz"]])
    c2 = sp.Matrix([s["f1"], s["f2"]])
    tau = sp.Matrix(sp.symbols("tau_x tau_y tau_z", real=True))
    d2 = sp.symbols("d2f3 d2f1 d2f2", real=True)
    inputs = [d2[0], *tau, d2[1], d2[2]]
    force = sp.Matrix([0, 0, s["f3"]]) + aux_wrench[:3, :] * c2
    torque = tau + aux_wrench[3:, :] * c2
    acc = sp.Matrix([0, 0, -gravity]) + R * force / mass
    wy, wz = omega[1], omega[2]
    rpy_rate = sp.Matrix([omega[0] + (wy * sf + wz * cf) * st / ct, wy * cf - wz * sf,
                          (wy * sf + wz * cf) / ct])
    omega_dot = inertia.inv() * (torque - omega.cross(inertia * omega))
    rates = {  # time derivative of every symbol (states and trig symbols)
        **{s[n]: e for n, e in zip(("px", "py", "pz"), (s["vx"], s["vy"], s["vz"]))},
        **{s[n]: acc[i] for i, n in enumerate(("vx", "vy", "vz"))},
        **{s[n]: rpy_rate[i] for i, n in enumerate(("phi", "theta", "psi"))},
        **{s[n]: omega_dot[i] for i, n in enumerate(("wx", "wy", "wz"))},
        s["f3"]: s["df3"], s["df3"]: d2[0], s["f1"]: s["df1"], s["f2"]: s["df2"],
        s["df1"]: d2[1], s["df2"]: d2[2],
    }
    for k, angle in enumerate(("phi", "theta", "psi")):
        rates[trig[f"c_{angle}"]] = -trig[f"s_{angle}"] * rpy_rate[k]
        rates[trig[f"s_{angle}"]] = trig[f"c_{angle}"] * rpy_rate[k]

    def dt(expr: sp.Expr) -> sp.Expr:
        return sp.expand(sum(sp.diff(expr, v) * r for v, r in rates.items() if expr.has(v)))

    start = {"vx": s["vx"], "vy": s["vy"], "vz": s["vz"], "psi": s["psi"], "phi": s["phi"],
             "theta": s["theta"]}
    rows = []
    for name, order in _OUTPUTS:
        expr = start[name]
        for k in range(order):
            if k > 0 and any(sp.diff(expr, u) != 0 for u in inputs):
                raise AssertionError(f"an input reaches {name} at derivative {k}")
            expr = dt(expr)
        rows.append([sp.diff(expr, u) for u in inputs])
    return sp.Matrix(rows)


def _reduce(expr: sp.Expr, trig_pairs: list[tuple[sp.Symbol, sp.Symbol]]) -> sp.Expr:
    """Cancel and reduce modulo cos^2 + sin^2 = 1."""
    expr = sp.cancel(sp.together(expr))
    ideal = [c**2 + s**2 - 1 for c, s in trig_pairs]
    gens = [g for pair in trig_pairs for g in pair]
    return sp.factor(sp.ratsimpmodprime(expr, ideal, *gens))


def _nonconstant_factors(expr: sp.Expr) -> tuple[sp.Expr, ...]:
    _, factors = sp.factor_list(expr)
    return tuple(f for f, _ in factors if f.free_symbols)


@functools.lru_cache(maxsize=16)
def _derive_cached(name: str, params: tuple) -> ClosedForm:
    mass, inertia, gravity, wrench = params
    s = _state_symbols()
    trig = {f"{f}_{a}": sp.Symbol(f"{f}_{a}", real=True)
            for a in ("phi", "theta", "psi") for f in ("c", "s")}
    pairs = [(trig[f"c_{a}"], trig[f"s_{a}"]) for a in ("phi", "theta", "psi")]
    D = _open_loop_decoupling(_exact(mass), _exact_matrix(inertia).reshape(3, 3), _exact(gravity),
                              _exact_matrix(wrench).reshape(6, 2), s, trig)
    A = D[:4, :4].subs({s["f1"]: 0, s["f2"]: 0})
    det_A = _reduce(A.det(method="domain-ge"), pairs)
    det_D = _reduce(D.det(method="domain-ge"), pairs)
    det_gamma = sp.factor(sp.cancel(det_D / det_A))
    poles: set[sp.Expr] = set()
    for entry in list(D) + list(A):
        poles.update(_nonconstant_factors(sp.denom(sp.together(entry))))
    back = {trig[f"{f}_{a}"]: (sp.cos if f == "c" else sp.sin)(s[a])
            for a in ("phi", "theta", "psi") for f in ("c", "s")}

    def restore(e: sp.Expr) -> sp.Expr:
        return e.subs(back)

    return ClosedForm(
        platform=name, symbols=s,
        det_gamma=restore(det_gamma), det_A=restore(det_A),
        singular_factors=tuple(restore(f) for f in _nonconstant_factors(sp.numer(det_gamma))),
        A_singular_factors=tuple(restore(f) for f in _nonconstant_factors(sp.numer(det_A))),
        pole_factors=tuple(sorted((restore(f) for f in poles), key=sp.default_sort_key)),
        D=D.applyfunc(restore), A=A.applyfunc(restore))


def derive(platform: Platform) -> ClosedForm:
    """Closed forms for a :class:`ioext_pin.platforms.model.Platform` (nominal model, CoM at the
    origin).

    Uses the platform's mass (kg), inertia about the CoM (kg m^2, body axes), gravity (m/s^2)
    and auxiliary wrench per unit thrust (6x2, body frame, about the CoM). Takes about a second;
    results are memoised per parameter set.
    """
    return _derive_cached(str(platform.name), parameters(platform))


def expression_tree(expr: sp.Expr) -> list[Any]:
    """``expr`` as the data of :func:`ioext_pin.gamma.closed_form_summary.evaluate_tree`:
    nested lists ``[operation, *operands]`` of state names and exact numbers (no code: a cached
    tree is validated and interpreted, never evaluated as Python). ValueError for an operation
    outside :data:`~ioext_pin.gamma.closed_form_summary.TREE_OPERATIONS`."""
    if expr.is_Symbol:
        return ["sym", expr.name]
    if expr.is_Integer:
        return ["int", int(expr)]
    if expr.is_Rational:
        return ["rat", int(expr.p), int(expr.q)]
    if expr.is_Float:
        return ["float", float(expr)]
    for kind, op in ((sp.Add, "add"), (sp.Mul, "mul"), (sp.Pow, "pow"), (sp.cos, "cos"),
                     (sp.sin, "sin"), (sp.tan, "tan"), (sp.Abs, "abs")):
        if isinstance(expr, kind):
            return [op, *(expression_tree(a) for a in expr.args)]
    raise ValueError(f"no tree operation for {type(expr).__name__} in {expr}")


def summary_data(platform: Platform) -> dict[str, Any]:
    """:meth:`ClosedForm.to_dict` of ``derive(platform)`` plus what a map needs without sympy:
    the factors of det Γ and det A whose zero sets are drawn (``gamma_factors``,
    ``A_factors``), every expression also as a tree (``trees``: expression text -> tree of
    :func:`expression_tree`, evaluated by :func:`ioext_pin.gamma.closed_form_summary.evaluate`)
    and, when det Γ ≡ 0, the ``structural_reason``. The expression texts are for display and
    lookup only: nothing here parses them. Uncached: use
    :func:`ioext_pin.gamma.closed_form_summary.summary`."""
    form = derive(platform)
    data: dict[str, Any] = dict(form.to_dict())
    if data["identically_singular"]:
        a1, a2 = ((np.round(platform.auxiliary_wrench[:3, i], 6) + 0.0).tolist() for i in (0, 1))
        data["structural_reason"] = (
            f"det Gamma = e3.(a1 x a2) / (f3^2 cos(phi)) and e3.(a1 x a2) = "
            f"{axis_factor(platform) + 0.0:.3g} for the auxiliary thrust axes "
            f"a1 = {a1}, a2 = {a2}: "
            "they and body z are coplanar, so Gamma is singular at every state")

    def factors(expr: sp.Expr) -> list[sp.Expr]:
        num, den = sp.fraction(sp.together(expr))
        return [f for part in (num, den) for f, _ in sp.factor_list(part)[1] if f.free_symbols]

    gamma_factors = factors(form.det_gamma)
    gamma_factors += [f for f in factors(form.det_A) if f not in gamma_factors]
    expressions = {sp.sstr(e): e for e in (form.det_gamma, form.det_A, *gamma_factors,
                                           *factors(form.det_A))}
    data["gamma_factors"] = [sp.sstr(f) for f in gamma_factors]
    data["A_factors"] = [sp.sstr(f) for f in factors(form.det_A)]
    data["trees"] = {text: expression_tree(e) for text, e in expressions.items()}
    return data


def evaluate(expr: sp.Expr, X: np.ndarray) -> np.ndarray:
    """Evaluate a closed-form expression of the state symbols (e.g. ``derive(p).det_gamma``)
    at states X (N, 18) with sympy's ``lambdify``; (N,), inf/NaN where it has a pole."""
    symbols = _state_symbols()
    fn = sp.lambdify([[symbols[n] for n in STATE_NAMES]], expr, "numpy")
    X = np.atleast_2d(np.asarray(X, float))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.broadcast_to(np.asarray(fn(list(X.T)), float), (X.shape[0],)).copy()

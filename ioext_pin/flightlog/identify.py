"""Identification of the certified internal controller ``(m_c, J_c, K)`` from a flight record.

Model class (the paper's Sigma_c for the quadrotor): ``v1 = A(x1; m_c, J_c)^-1 (u~ -
b1(x1; m_c, J_c))``, ``u~ = y1r^(rho1) + sum_i K_i (y1r^(i) - y1^(i)(x1; m_c))`` with
``v1 = [d2f3, tau_x, tau_y, tau_z]`` (:class:`~ioext_pin.platforms.internal_model.
ParametricController`). Data per sample: the measured ``x1 = [p, v, RPY, Omega, f3, df3]``, the
reference slots the controller received and its outputs ``v1``. Signals a log lacks are derived
(and listed in ``derived``): ``df3``, ``d2f3`` by smoothing-spline derivatives of the thrust
set-point; the reference slots from ``trajectory_setpoint`` (velocity, yaw and their spline
derivatives). The yaw reference is taken within pi of the measured yaw (wrapped error).

Estimator: ``scipy.optimize.least_squares`` (trust-region reflective, exact CasADi Jacobian) on
the residuals ``(v1_model - v1_logged) / s_c``, ``s_c`` the standard deviation of channel ``c``
(every channel weighs the same); ``m_c, J_c`` diagonal bounded below by 0. Standard errors:
``sqrt(diag(s^2 (J^T J)^-1))``, ``s^2 = RSS / (M - P)`` (white-residual assumption: with
low-pass noise they are optimistic). Fit: per channel RMS residual and ``R^2 = 1 - SS_res /
SS_tot``; the log *fits the class* when every ``R^2 >= r2_threshold`` (default 0.8: the
paper's actuation noise alone leaves R^2 near 0.9 on weakly excited torque channels).

Inertia structure (:func:`compare_inertia`): R^2 cannot tell a wrong structure (a diagonal
``J_c`` fitted to a vehicle with products of inertia keeps R^2 ~0.97: the gains absorb most of
it), so both structures are fitted and compared by the Bayesian information criterion of the
channel-scaled residuals, ``BIC = M ln(RSS / M) + P ln(M)`` (``M = 4 N`` residuals, ``P``
parameters; Gaussian residuals of one variance). The structure with the lower BIC fits; a
difference below :data:`BIC_MARGIN` is a tie, which the smaller (diagonal) structure wins.
A diagonal identification whose data prefer the full structure does not fit the class (the
message says to re-run with ``inertia="full"``); a full one whose data need no products of
inertia still fits (the diagonal structure is its special case). With the paper's low-pass
noise (correlated residuals) the criterion preferred the true structure by 21 to 26 (diagonal
vehicle, 3 seeds) and by 50 to 1600 (products of inertia 1.5 % to 6 % of the smallest
principal moment); ``tests/test_flightlog_identify.py`` checks both.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
from scipy.optimize import least_squares

from ioext_pin.engine.angles import wrap_angle
from ioext_pin.engine.systems import DEFAULT_INTERNAL_POLE
from ioext_pin.errors import FlightLogError
from ioext_pin.flightlog.derivatives import (
    DEFAULT_CUTOFF_HZ,
    REFERENCE_CUTOFF_HZ,
    spline_derivatives,
)
from ioext_pin.flightlog.record import FlightRecord
from ioext_pin.platforms.internal_model import RHO1, ParametricController, inertia_matrix

if TYPE_CHECKING:
    from ioext_pin.platforms.model import Platform

__all__ = ["IdentificationData", "Estimate", "identification_data", "identify", "CHANNELS",
           "default_gains", "R2_THRESHOLD", "InertiaComparison", "compare_inertia",
           "information_criterion", "BIC_MARGIN"]

CHANNELS = ("d2f3", "tau_x", "tau_y", "tau_z")
R2_THRESHOLD = 0.8
#: BIC difference below which two inertia structures tie (the smaller one is kept)
BIC_MARGIN = 10.0


def default_gains() -> np.ndarray:
    """The engine's default internal gains (all poles at ``-DEFAULT_INTERNAL_POLE``), slot
    layout."""
    return np.concatenate([np.poly(np.full(r, -DEFAULT_INTERNAL_POLE))[1:][::-1] for r in RHO1])


@dataclass(frozen=True)
class IdentificationData:
    """Samples for the estimator: ``x1`` (N, 14), ``refs`` (N, 15), ``v1`` (N, 4) at ``t`` (N,);
    ``derived`` names the signals obtained by differentiation instead of read from the log."""

    t: np.ndarray
    x1: np.ndarray
    refs: np.ndarray
    v1: np.ndarray
    derived: tuple[str, ...] = ()


def identification_data(record: FlightRecord, *, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                        reference_cutoff_hz: float = REFERENCE_CUTOFF_HZ) -> IdentificationData:
    """Assemble :class:`IdentificationData` from a record (see module docstring); ``cutoff_hz``
    and ``reference_cutoff_hz`` (Hz) smooth the derived thrust and reference derivatives."""
    derived = []
    if record.torque is None:
        raise FlightLogError(f"{record.source}: identification needs the torque set-points "
                             "(vehicle_torque_setpoint)")
    t = record.t
    if record.thrust_rate is None or record.thrust_acceleration is None:
        d = spline_derivatives(t, record.thrust, 2, cutoff_hz)
        df3, d2f3 = d[:, 1], d[:, 2]
        derived += ["df3", "d2f3"]
    else:
        df3, d2f3 = record.thrust_rate, record.thrust_acceleration
    if record.internal_reference is not None:
        refs = record.internal_reference
    elif record.velocity_setpoint is not None and record.yaw_setpoint is not None:
        refs = np.column_stack(
            [spline_derivatives(t, record.velocity_setpoint[:, i], 3, reference_cutoff_hz)
             for i in range(3)]
            + [spline_derivatives(t, np.unwrap(record.yaw_setpoint), 2, reference_cutoff_hz)])
        derived.append("reference slots (trajectory_setpoint + spline derivatives)")
    else:
        raise FlightLogError(f"{record.source}: identification needs the references "
                             "(trajectory_setpoint or ioext_internal_controller)")
    x1 = np.column_stack([record.position, record.velocity, record.rpy, record.body_rates,
                          record.thrust, df3])
    refs = refs.copy()                   # yaw error is an angle: reference within pi of yaw
    refs[:, 12] = x1[:, 8] + wrap_angle(refs[:, 12] - x1[:, 8])
    return IdentificationData(t, x1, refs, np.column_stack([d2f3, record.torque]), tuple(derived))


@dataclass(frozen=True)
class Estimate:
    """Identified internal-controller parameters with standard errors and fit quality.

    Attributes
    ----------
    names, values, std : parameter names (``m_c``, ``Jxx``.., ``K_vx_0``..), estimates and
        standard errors (kg, kg m^2, gains in 1/s^k).
    inertia_kind : ``"diagonal"`` or ``"full"``.
    fit : per channel ``{"rms", "r2", "scale"}`` (channel units: N/s^2, N m).
    fits : every channel's R^2 >= ``r2_threshold`` and the solver converged.
    message : one line saying whether the log fits the model class and why not.
    derived : signals derived by differentiation.
    samples, cost, solver : samples used, final ``0.5 * sum r^2``, solver status text.
    """

    names: tuple[str, ...]
    values: np.ndarray
    std: np.ndarray
    inertia_kind: str
    fit: dict[str, dict[str, float]]
    fits: bool
    message: str
    derived: tuple[str, ...] = ()
    samples: int = 0
    cost: float = 0.0
    solver: str = ""
    r2_threshold: float = R2_THRESHOLD
    extra: dict[str, Any] = field(default_factory=dict)

    def value(self, name: str) -> float:
        return float(self.values[self.names.index(name)])

    @property
    def mass(self) -> float:
        """``m_c`` (kg)."""
        return self.value("m_c")

    @property
    def inertia(self) -> np.ndarray:
        """``J_c`` (3x3, kg m^2, body FLU)."""
        return inertia_matrix(self.values[1:1 + (3 if self.inertia_kind == "diagonal" else 6)],
                              self.inertia_kind)

    @property
    def gains(self) -> np.ndarray:
        """The 11 internal gains in slot layout."""
        return self.values[-sum(RHO1):].copy()

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``parameters`` (each ``{value, std}``; std None when not estimable),
        ``fit`` (per channel), ``fits``, ``message``, ``derived``, ``samples``, ``inertia``."""
        def finite(v: float) -> float | None:
            return float(v) if np.isfinite(v) else None
        out = {"parameters": {n: {"value": float(v), "std": finite(s)}
                              for n, v, s in zip(self.names, self.values, self.std)},
               "fit": self.fit, "fits": self.fits, "message": self.message,
               "derived": list(self.derived), "samples": self.samples,
               "inertia": self.inertia_kind, "cost": self.cost, "solver": self.solver,
               "r2_threshold": self.r2_threshold}
        if "inertia_comparison" in self.extra:
            out["inertia_comparison"] = self.extra["inertia_comparison"]
        return out


def _model_and_jacobian(pc: ParametricController, data: IdentificationData) -> ca.Function:
    """``theta -> (v1 (4, N), dv1/dtheta (4, N * p))``: one SX function per sample (value and
    exact Jacobian) mapped over the samples, the data baked in as constants."""
    n_model, n_gain = pc.fn.size1_in(3), pc.fn.size1_in(2)
    x1, refs = ca.SX.sym("x1", pc.fn.size1_in(0)), ca.SX.sym("refs", pc.fn.size1_in(1))
    theta = ca.SX.sym("theta", n_model + n_gain)
    v1 = pc.fn(x1, refs, theta[n_model:], theta[:n_model])
    one = ca.Function("v1_and_jacobian", [x1, refs, theta], [v1, ca.jacobian(v1, theta)])
    th = ca.MX.sym("theta", theta.numel())
    v, J = one.map(len(data.t), "thread", 2)(ca.DM(data.x1.T), ca.DM(data.refs.T), th)
    return ca.Function("identification_model", [th], [v, J])


def identify(data: IdentificationData, platform: Platform, *, inertia: str = "diagonal",
             initial: np.ndarray | None = None,
             r2_threshold: float = R2_THRESHOLD) -> Estimate:
    """Estimate ``(m_c, J_c, K)`` by nonlinear least squares (module docstring).

    Parameters
    ----------
    data : samples (:func:`identification_data`).
    platform : structure of the model class (gravity, rotors); its mass and inertia and the
        default gains are the initial guess unless ``initial`` is given.
    inertia : ``"diagonal"`` (3 parameters) or ``"full"`` (6).
    initial : initial parameter vector (model then gains).
    r2_threshold : smallest per-channel R^2 for the log to fit the class.
    """
    pc = ParametricController.build(platform, inertia=inertia)
    names = pc.model_names + pc.gain_names
    x0 = (np.concatenate([pc.model_vector(platform.mass, platform.inertia), default_gains()])
          if initial is None else np.asarray(initial, float))
    if len(data.t) < len(names) * 4:
        raise FlightLogError(f"identification needs at least {len(names) * 4} samples, "
                             f"got {len(data.t)}")
    spread = data.v1.std(axis=0)
    if not np.all(spread > 0):
        flat = [c for c, s in zip(CHANNELS, spread) if not s > 0]
        raise FlightLogError(f"identification: channel(s) {', '.join(flat)} never change in the "
                             "log (no excitation)")
    scale = spread[:, None]
    model = _model_and_jacobian(pc, data)
    n, p = len(data.t), len(names)
    cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def evaluate(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = theta.tobytes()
        if key not in cache:
            cache.clear()
            v, J = (np.asarray(a) for a in model(theta))
            res = ((v.T - data.v1) / scale.T).ravel()             # sample-major, 4 per sample
            jac = (J.reshape(4, n, p) / scale[:, :, None]).transpose(1, 0, 2).reshape(4 * n, p)
            cache[key] = (res, jac)
        return cache[key]

    def fun(theta: np.ndarray) -> np.ndarray:
        return evaluate(theta)[0]

    def jac(theta: np.ndarray) -> np.ndarray:
        return evaluate(theta)[1]

    n_model = len(pc.model_names)
    lower = np.full(len(names), -np.inf)
    lower[:4] = 0.0                                  # m_c, Jxx, Jyy, Jzz
    typical = np.abs(x0) + (np.abs(x0) == 0) * 0.1 * np.mean(np.abs(x0[1:4]))
    x0 = np.maximum(x0, lower + 1e-9)
    sol = least_squares(fun, x0, jac=jac, bounds=(lower, np.inf), x_scale=typical,
                        method="trf", xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=60)
    r = sol.fun.reshape(-1, 4)
    m = r.size
    s2 = 2.0 * sol.cost / max(m - p, 1)
    try:
        cov = s2 * np.linalg.inv(sol.jac.T @ sol.jac)
        std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        std = np.full(p, np.nan)
    resid = r * spread
    fit = {}
    for i, c in enumerate(CHANNELS):
        ss_tot = float(np.sum((data.v1[:, i] - data.v1[:, i].mean()) ** 2))
        fit[c] = {"rms": float(np.sqrt(np.mean(resid[:, i] ** 2))),
                  "r2": float(1.0 - np.sum(resid[:, i] ** 2) / ss_tot), "scale": float(spread[i])}
    worst = min(fit, key=lambda c: fit[c]["r2"])
    fits = bool(sol.success) and fit[worst]["r2"] >= r2_threshold
    if fits:
        message = (f"the log fits the certified-controller class (lowest R^2 = "
                   f"{fit[worst]['r2']:.4f} on {worst})")
    else:
        bad = [f"{c} R^2 = {fit[c]['r2']:.3f}" for c in CHANNELS if fit[c]["r2"] < r2_threshold]
        why = ", ".join(bad) if bad else f"solver did not converge ({sol.message})"
        message = (f"the log does NOT fit the certified-controller class ({why}; threshold "
                   f"{r2_threshold:g}): another internal controller, or signals too noisy")
    return Estimate(names, sol.x.copy(), std, inertia, fit, fits, message, data.derived,
                    len(data.t), float(sol.cost), str(sol.message), r2_threshold,
                    {"n_model": n_model, "nfev": int(sol.nfev)})


def information_criterion(estimate: Estimate) -> float:
    """``BIC = M ln(RSS / M) + P ln(M)`` of an estimate's channel-scaled residuals (module
    docstring: ``M = 4 N`` residuals, ``RSS = 2 cost``, ``P`` parameters)."""
    m = len(CHANNELS) * estimate.samples
    rss = max(2.0 * estimate.cost, 1e-300)
    return float(m * np.log(rss / m) + len(estimate.names) * np.log(m))


@dataclass(frozen=True)
class InertiaComparison:
    """Both inertia structures fitted to one log (:func:`compare_inertia`).

    Attributes
    ----------
    bic, r2_min : per structure (``diagonal``, ``full``) the information criterion and the
        lowest channel R^2.
    preferred : the structure that fits (lower BIC by more than :data:`BIC_MARGIN`, else
        ``diagonal``).
    products : the full fit's products of inertia ``Jxy, Jxz, Jyz`` (kg m^2) with their
        standard errors (None when not estimable).
    """

    bic: dict[str, float]
    r2_min: dict[str, float]
    preferred: str
    products: dict[str, dict[str, float | None]]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready, with the criterion's definition."""
        return {"criterion": "BIC = M ln(RSS/M) + P ln(M) over the M = 4 N channel-scaled "
                             f"residuals; a difference below {BIC_MARGIN:g} is a tie (diagonal)",
                "bic": self.bic, "r2_min": self.r2_min, "preferred": self.preferred,
                "products_of_inertia": self.products}

    def line(self) -> str:
        """One line: which structure fits and by how much."""
        gap = self.bic["diagonal"] - self.bic["full"]
        products = ", ".join(f"{n} {p['value']:.3g}" + ("" if p["std"] is None else
                                                         f" (std {p['std']:.2g})")
                             for n, p in self.products.items())
        if self.preferred == "full":
            reason = (f"BIC full {self.bic['full']:.1f} vs diagonal "
                      f"{self.bic['diagonal']:.1f}, lower by {gap:.1f}")
        else:
            reason = (f"BIC diagonal {self.bic['diagonal']:.1f} vs full {self.bic['full']:.1f}"
                      + (f": the full one is higher by {-gap:.1f}" if gap < 0 else
                         f", lower by only {gap:.1f} < {BIC_MARGIN:g}")
                      + ", the products of inertia are not worth their 3 parameters")
        return (f"{self.preferred} inertia fits ({reason}; lowest R^2 diagonal "
                f"{self.r2_min['diagonal']:.4f}, full {self.r2_min['full']:.4f}; full fit's "
                f"products {products} kg m^2)")


def compare_inertia(data: IdentificationData, platform: Platform, estimate: Estimate
                    ) -> tuple[Estimate, InertiaComparison]:
    """Fit the other inertia structure than ``estimate``'s (started from it), compare both
    (module docstring) and return ``estimate`` with the comparison in ``extra`` and in its
    verdict: a diagonal estimate whose data prefer the full structure does not fit."""
    kind = estimate.inertia_kind
    other = "full" if kind == "diagonal" else "diagonal"
    pc = ParametricController.build(platform, inertia=other)
    start = np.concatenate([pc.model_vector(estimate.mass, estimate.inertia), estimate.gains])
    fitted = {kind: estimate, other: identify(data, platform, inertia=other, initial=start,
                                              r2_threshold=estimate.r2_threshold)}
    bic = {k: information_criterion(fitted[k]) for k in ("diagonal", "full")}
    full = fitted["full"]
    products = {}
    for n in ("Jxy", "Jxz", "Jyz"):
        std = float(full.std[full.names.index(n)])
        products[n] = {"value": full.value(n), "std": std if np.isfinite(std) else None}
    comparison = InertiaComparison(
        bic, {k: min(q["r2"] for q in fitted[k].fit.values()) for k in ("diagonal", "full")},
        "full" if bic["diagonal"] - bic["full"] > BIC_MARGIN else "diagonal", products)
    fits, message = estimate.fits, estimate.message
    if kind == "diagonal" and comparison.preferred == "full":
        fits = False
        message = ("the log does NOT fit the class with a diagonal inertia: the full inertia "
                   f"fits (BIC lower by {bic['diagonal'] - bic['full']:.1f}); identify with "
                   "--inertia full")
    extra = {**estimate.extra, "inertia_comparison": comparison.to_dict()}
    return replace(estimate, fits=fits, message=message, extra=extra), comparison

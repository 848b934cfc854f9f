"""The simulator's closed loop in CasADi and its exact linearization in error coordinates.

The loop is assembled from the very pieces :func:`ioext_pin.sim.simulate` flies, with no
second copy: the true plant :func:`ioext_pin.sim.plant.casadi_plant` (no wall, no noise) driven by
the scenario's controller (:func:`ioext_pin.sim.simulation.build_controller`, built from the
scenario's MODEL platform; reference perturbations ``delta = 0``, contact force 0). Its state is
``X = [x (n, the Quad-IO chart), zeta (integral states)]`` and

    X' = F(X, t, theta) = [plant(x, v1, u2, 0, theta).xdot ; zeta_dot],
    (v1, u2, ..., zeta_dot) = law(x, t, zeta, 0, 0),

with ``theta = [m, vec J]`` (mass and the inertia about the CoM, column-major) the TRUE plant's
rigid-body parameters (:attr:`~ioext_pin.sim.plant.PlantParameters.theta`): a mismatch is a
different ``theta``; the plant's CoM, rotors and tip are fixed by its platform.

Error coordinates (time-varying reference)
------------------------------------------
The reference ``yd(t)`` makes the loop non-autonomous, so the frozen Jacobian ``dF/dX`` along a
trajectory is not the error dynamics (its eigenvalues are not invariant under the time-varying
change of coordinates). We therefore linearize in the coordinates the design is stated in:

    xi = Phi(X, t) = [eps(X, t) ; eta(X)],
    eps = per tracked output i: [zeta_i (integral outputs), yd_i^(k)(t) - y_i^(k)(x), k < r_i],

with ``y_i^(k)(x)`` the derivatives as the controller computes them (Quad-IO:
``problem.output_derivatives_fn``; Quad: the internal controller's ``internal_derivatives_fn``),
``yd^(k)`` the law's own desired output ``yd(t)`` differentiated ``k`` times by CasADi AD, and
``eta`` the state components the error coordinates do not depend on (positions, and for the plain
Quad the idle auxiliary-actuator states), which completes ``Phi`` to a change of coordinates
(``Phi_X`` is checked invertible). The exact error dynamics are ``xi' = g(X, t) = Phi_X F +
Phi_t``, and their linearization at any state ``X*`` and time ``t*`` is

    A_xi = (dg/dX) Phi_X^-1        (CasADi AD, second derivatives of Phi included),
    C_xi = (dy/dX) Phi_X^-1,       b_xi = dg/dtheta . dtheta/ddm   (mass-mismatch input).

Under the exact model the error block of ``A_xi`` equals ``A_design`` at EVERY state and time,
and the complement is either downstream of the errors (positions: ``p' = vd - e_v``) or upstream
and autonomous (the plain Quad's idle actuators, ``f'' = 0``), so the spectrum is the designed
poles plus the complement's zeros; with a mismatch the error block itself changes.
At a (relative) equilibrium ``Phi_X`` is constant along the solution and ``A_xi`` is similar to
the frozen ``dF/dX``. Cross-checks: :meth:`ClosedLoop.nlsys` (``F`` as a ``control.nlsys``) and
:meth:`ClosedLoop.error_nlsys` (``g`` in ``xi`` coordinates, ``Phi^-1`` by Newton) linearized by
``control.linearize`` (finite differences).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import control
import numpy as np

from ioext_pin.engine.tracking import TrackingGains
from ioext_pin.errors import ConfigError, SingularityError
from ioext_pin.linear.design import DesignedErrorDynamics, designed_error_dynamics
from ioext_pin.platforms.model import Platform
from ioext_pin.sim.plant import PlantParameters, casadi_plant
from ioext_pin.sim.reference import LineReference
from ioext_pin.sim.scenario import Scenario
from ioext_pin.sim.setup import Setup, as_setup
from ioext_pin.sim.simulation import build_controller

__all__ = ["ClosedLoop", "Linearization", "LOOP_KINDS", "hover_reference"]

LOOP_KINDS = ("quad", "quad-io")


def hover_reference(yaw: float = 0.0) -> LineReference:
    """The hover reference: zero velocity, constant yaw (rad), zero roll and pitch."""
    return LineReference(velocity=(0.0, 0.0, 0.0), yaw=float(yaw))


@dataclass(frozen=True, eq=False)
class Linearization:
    """The closed loop linearized at ``(X, t)`` in error coordinates.

    Attributes
    ----------
    label : where (``"hover"``, ``"t = 10 s"``).
    t : time (s). X : the state linearized at (``ClosedLoop.state_names``).
    A : ``A_xi`` (1/s). b : (n, 1) derivative of ``xi'`` w.r.t. the mass mismatch ``dm``.
    C : outputs ``dy/dxi`` (tracked outputs of the loop). Phi_X : ``dxi/dX`` at the point.
    coordinate_names : names of ``xi`` (error coordinates first, ``n_error`` of them).
    output_names : tracked outputs.
    """

    label: str
    t: float
    X: np.ndarray
    A: np.ndarray
    b: np.ndarray
    C: np.ndarray
    Phi_X: np.ndarray
    coordinate_names: tuple[str, ...]
    n_error: int
    output_names: tuple[str, ...]

    @property
    def system(self) -> control.StateSpace:
        """``control.StateSpace(A, b, C, 0)`` (input: the mass mismatch ``dm``)."""
        return control.StateSpace(self.A, self.b, self.C, np.zeros((self.C.shape[0], 1)),
                                  states=list(self.coordinate_names), inputs=["dm"],
                                  outputs=list(self.output_names), name=f"loop_{self.label}")

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of ``A_xi`` (1/s), sorted."""
        return np.sort_complex(np.linalg.eigvals(self.A))

    def to_state(self, v: np.ndarray) -> np.ndarray:
        """Map a vector (or columns) in error coordinates to the loop state ``X``."""
        return np.linalg.solve(self.Phi_X, v)


class ClosedLoop:
    """The simulator's closed loop ``X' = F(X, t, theta)`` for ``kind`` and ``scenario``.

    Parameters
    ----------
    kind : ``"quad"`` (commercial platform, internal controller tracking velocity and yaw) or
        ``"quad-io"`` (Theorem 1 outer loop).
    scenario : supplies the reference, integral action, the gains, the controllers' model
        (``platform``) and the true plant's platform file (``plant``).
    platform : the true plant (default: the scenario's plant, no mismatch).
    """

    def __init__(self, kind: str, scenario: Setup | Scenario,
                 platform: Platform | None = None) -> None:
        if kind not in LOOP_KINDS:
            raise ConfigError(f"closed loop must be one of {', '.join(LOOP_KINDS)}, got {kind!r}")
        if not scenario.reference.depends_on_time_only:
            raise ConfigError(f"the {scenario.reference.kind} reference (contact) is not "
                              "linearized: use a velocity reference (lissajous or line)")
        self.kind = kind
        self.scenario = scenario = as_setup(scenario)
        self.platform = platform if platform is not None else scenario.plant
        self.params = PlantParameters.from_platform(self.platform)
        self.controller = build_controller(kind, scenario)
        self.law = self.controller.law()
        problem = self.controller.model.problem
        self.problem = problem
        if self.params.state_names != problem.state_names:
            raise ConfigError(f"the plant {self.platform.name} ({self.params.n_aux} auxiliary "
                              f"rotors) does not match the model's states")
        self.gains = self._gains()
        self.designed: DesignedErrorDynamics = designed_error_dynamics(self.gains)
        nz = self.law.n_integral
        self.n_plant = problem.n
        self.n = problem.n + nz
        self.state_names = problem.state_names + tuple(
            f"zeta_{problem.output_names[i]}" for i in self.gains.integral_indices)
        self.output_names = self.gains.output_names
        self._build()

    def _gains(self) -> TrackingGains:
        info = self.law.info
        names = self.problem.output_names
        if self.kind == "quad-io":
            return TrackingGains(names, info["tracking_gains"], info["integral_gains"])
        return TrackingGains(names[:len(self.problem.rho1)], info["internal_gains"])

    # -- symbolic construction ----------------------------------------------------------------
    def _build(self) -> None:
        problem, law, gains = self.problem, self.law, self.gains
        X = ca.SX.sym("X", self.n)
        t = ca.SX.sym("t")
        theta = ca.SX.sym("theta", self.params.theta.size)
        x, zeta = X[:self.n_plant], X[self.n_plant:]
        plant = casadi_plant(self.params, None)
        v1, u2, _, y, yd, zdot, _ = law.function(x, t, zeta, ca.DM.zeros(law.n_slots),
                                              ca.DM.zeros(3))
        F = ca.vertcat(plant(x, v1, u2, ca.DM.zeros(self.params.n_noise), theta)[0], zdot)
        p = len(gains.output_names)
        y = y[:p]
        if ca.depends_on(yd, X):
            raise ConfigError("the reference depends on the state: only time references "
                              "(lissajous, line) are linearized")
        if self.kind == "quad-io":
            measured = problem.output_derivatives_fn(self.controller.model.sensed_state(x))
        else:
            sensed = self.controller.model.sensed_state(x)
            measured = problem.system.internal_derivatives_fn(sensed[:problem.system.n1])
        om = np.concatenate([[0], np.cumsum(gains.relative_degree)]).astype(int)
        zslot = {i: s for s, i in enumerate(gains.integral_indices)}
        entries = []
        for i, r in enumerate(gains.relative_degree):
            if i in zslot:
                entries.append(zeta[zslot[i]])
            yd_k = yd[i]                       # the law's own desired output, differentiated
            for k in range(r):
                entries.append(yd_k - measured[int(om[i]) + k])
                yd_k = ca.jacobian(yd_k, t)
        eps = ca.vertcat(*entries)
        depends = [bool(ca.depends_on(eps, X[j])) for j in range(self.n)]
        self.complement = tuple(j for j in range(self.n) if not depends[j])
        Phi = ca.vertcat(eps, X[list(self.complement)]) if self.complement else eps
        if Phi.numel() != self.n:
            raise SingularityError(f"{self.kind}: {eps.numel()} error coordinates and "
                                   f"{len(self.complement)} complement states do not make "
                                   f"{self.n} coordinates")
        self.n_error = int(eps.numel())
        self.coordinate_names = self.designed.state_names + tuple(
            self.state_names[j] for j in self.complement)
        Phi_X = ca.jacobian(Phi, X)
        g = ca.mtimes(Phi_X, F) + ca.jacobian(Phi, t)
        self._F = ca.Function("closed_loop", [X, t, theta], [F], ["X", "t", "theta"], ["Xdot"])
        self._F_jac = ca.Function("closed_loop_jac", [X, t, theta],
                                  [ca.jacobian(F, X), ca.jacobian(F, theta)],
                                  ["X", "t", "theta"], ["F_X", "F_theta"])
        self._y = ca.Function("outputs", [X], [y, ca.jacobian(y, X)], ["X"], ["y", "y_X"])
        self._Phi = ca.Function("error_coordinates", [X, t], [Phi, Phi_X], ["X", "t"],
                                ["xi", "Phi_X"])
        self._g = ca.Function("error_dynamics", [X, t, theta], [g], ["X", "t", "theta"], ["xi_dot"])
        self._g_jac = ca.Function("error_dynamics_jac", [X, t, theta],
                                  [ca.jacobian(g, X), ca.jacobian(g, theta)],
                                  ["X", "t", "theta"], ["g_X", "g_theta"])

    # -- parameters ---------------------------------------------------------------------------
    def theta(self, delta_m: float = 0.0, delta_J: np.ndarray | None = None) -> np.ndarray:
        """True-plant parameters with the mismatch ``m = (1 + dm) m``, ``J = (I + dJ) J`` applied
        exactly as the simulator applies it
        (:meth:`ioext_pin.platforms.model.Platform.with_mismatch`)."""
        if delta_m == 0.0 and delta_J is None:
            return self.params.theta
        return PlantParameters.from_platform(self.platform.with_mismatch(delta_m, delta_J)).theta

    @cached_property
    def dtheta_dm(self) -> np.ndarray:
        """``d theta / d dm`` (theta is linear in ``dm``: only the mass changes)."""
        return self.theta(0.5) - self.theta(-0.5)

    # -- numeric evaluation -------------------------------------------------------------------
    def _theta(self, theta: np.ndarray | None) -> np.ndarray:
        return self.params.theta if theta is None else np.asarray(theta, float)

    def rhs(self, X: np.ndarray, t: float, theta: np.ndarray | None = None) -> np.ndarray:
        """``F(X, t, theta)`` (units of ``X`` per second)."""
        return np.asarray(self._F(X, t, self._theta(theta)), float).ravel()

    def jacobian(self, X: np.ndarray, t: float,
                 theta: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(dF/dX, dF/dtheta)`` by CasADi AD."""
        FX, Ft = self._F_jac(X, t, self._theta(theta))
        return np.asarray(FX, float), np.asarray(Ft, float)

    def outputs(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tracked outputs ``y`` (m/s, rad) and ``dy/dX``."""
        y, yX = self._y(X)
        return np.asarray(y, float).ravel(), np.asarray(yX, float)

    def coordinates(self, X: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(xi, Phi_X)``: error coordinates and their Jacobian at ``(X, t)``."""
        xi, PX = self._Phi(X, t)
        return np.asarray(xi, float).ravel(), np.asarray(PX, float)

    def error_rhs(self, X: np.ndarray, t: float, theta: np.ndarray | None = None) -> np.ndarray:
        """``xi' = g(X, t, theta)`` (the error dynamics evaluated at the state ``X``)."""
        return np.asarray(self._g(X, t, self._theta(theta)), float).ravel()

    def state_from_coordinates(self, xi: np.ndarray, t: float, guess: np.ndarray, *,
                               tol: float = 1e-13, max_iter: int = 30) -> np.ndarray:
        """``X = Phi^-1(xi, t)`` by Newton's method from ``guess``."""
        X = np.array(guess, float)
        xi = np.asarray(xi, float)
        for _ in range(max_iter):
            value, PX = self.coordinates(X, t)
            r = value - xi
            if np.max(np.abs(r)) <= tol * max(1.0, np.max(np.abs(xi))):
                return X
            X = X - np.linalg.solve(PX, r)
        raise SingularityError(f"error coordinates could not be inverted at t = {t:g} s "
                               f"(residual {np.max(np.abs(r)):.3g} after {max_iter} iterations)")

    def linearize(self, X: np.ndarray, t: float, theta: np.ndarray | None = None, *,
                  label: str = "") -> Linearization:
        """Exact linearization of the error dynamics at ``(X, t)`` (module docstring)."""
        X = np.asarray(X, float)
        _, PX = self.coordinates(X, t)
        if not np.all(np.isfinite(PX)) or np.linalg.cond(PX) > 1e12:
            raise SingularityError(f"{self.kind}: the error coordinates are singular at "
                                   f"t = {t:g} s (cond Phi_X = {np.linalg.cond(PX):.3g})")
        gX, gt = self._g_jac(X, t, self._theta(theta))
        gX, gt = np.asarray(gX, float), np.asarray(gt, float)
        _, yX = self.outputs(X)
        Pinv = np.linalg.inv(PX)
        return Linearization(label=label or f"t = {t:g} s", t=float(t), X=X, A=gX @ Pinv,
                             b=(gt @ self.dtheta_dm)[:, None], C=yX @ Pinv, Phi_X=PX,
                             coordinate_names=self.coordinate_names, n_error=self.n_error,
                             output_names=self.output_names)

    # -- operating points ---------------------------------------------------------------------
    def hover_state(self, position: tuple[float, float, float] = (0.0, 0.0, 10.0),
                    theta: np.ndarray | None = None) -> np.ndarray:
        """Trimmed hover: at rest, level, ``f3`` = the true weight, zero integral states."""
        X = np.zeros(self.n)
        X[0:3] = position
        X[self.state_names.index("f3")] = self._theta(theta)[0] * self.params.gravity
        return X

    # -- python-control views (finite-difference cross-checks) --------------------------------
    def nlsys(self) -> control.NonlinearIOSystem:
        """``F`` as a ``control.nlsys``: states ``X``, input the mass mismatch ``dm``, outputs the
        tracked outputs."""
        theta0, dtheta = self.params.theta, self.dtheta_dm
        return control.nlsys(
            lambda t, X, u, params: self.rhs(X, t, theta0 + dtheta * u[0]),
            lambda t, X, u, params: self.outputs(X)[0],
            states=list(self.state_names), inputs=["dm"], outputs=list(self.output_names),
            name=f"closed_loop_{self.kind}")

    def error_nlsys(self, X: np.ndarray, t: float) -> control.NonlinearIOSystem:
        """The error dynamics in ``xi`` coordinates as a ``control.nlsys`` valid near ``(X, t)``:
        ``xi' = g(Phi^-1(xi, t), t)`` with ``Phi^-1`` by Newton from ``X``."""
        theta0, dtheta, guess = self.params.theta, self.dtheta_dm, np.asarray(X, float)

        def state(ti: float, xi: np.ndarray) -> np.ndarray:
            return self.state_from_coordinates(xi, ti, guess)

        return control.nlsys(
            lambda ti, xi, u, params: self.error_rhs(state(ti, xi), ti, theta0 + dtheta * u[0]),
            lambda ti, xi, u, params: self.outputs(state(ti, xi))[0],
            states=list(self.coordinate_names), inputs=["dm"], outputs=list(self.output_names),
            name=f"error_dynamics_{self.kind}")

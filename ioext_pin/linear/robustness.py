"""Robustness of the closed loop to mass and inertia mismatch, by exact linearization.

With a mismatched true plant ``theta = theta(dm, dJ)`` the trimmed hover is no longer an
equilibrium: a heavier body settles at a constant sink rate. Positions never feed back (they are
cyclic: ``F`` does not depend on them), so the loop has a RELATIVE equilibrium: all other states
constant, positions drifting. :func:`relative_equilibrium` finds it by Newton's method on the
non-cyclic states (the loop's complement states are held: positions, and the plain Quad's idle
auxiliary actuators). The poles at a mismatch are the eigenvalues of ``dF/dX`` restricted to the
non-cyclic states at that point (the cyclic states add exact zeros); the loop is stable when
their largest real part is negative.

Steady-state error under a constant mass mismatch (final-value theorem on the linearization at
the exact-model hover, input ``dm``): ``e_ss = -C_r A_r^-1 b_r dm`` (restricted to the non-cyclic
states), exact to first order in ``dm``; with integral action the ``zeta`` rows force
``e_ss = 0``. :func:`simulated_steady_state_error` measures the same on the simulator.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ioext_pin.arrays import FloatArray
from ioext_pin.errors import SingularityError
from ioext_pin.linear.loop import ClosedLoop
from ioext_pin.sim.scenario import Scenario
from ioext_pin.sim.setup import Setup

__all__ = ["relative_equilibrium", "mismatch_poles", "max_real_part", "StabilityBoundary",
           "stability_boundary", "mass_migration", "inertia_migration",
           "predicted_steady_state_error", "equilibrium_steady_state_error",
           "simulated_steady_state_error"]


def _active(loop: ClosedLoop) -> np.ndarray:
    return np.array([j for j in range(loop.n) if j not in loop.complement], int)


def relative_equilibrium(loop: ClosedLoop, theta: np.ndarray, X0: np.ndarray | None = None, *,
                         tol: float = 1e-11, max_iter: int = 50) -> np.ndarray:
    """The loop's relative equilibrium (hover reference) for true parameters ``theta``."""
    X = loop.hover_state(theta=theta) if X0 is None else np.array(X0, float)
    act = _active(loop)
    for _ in range(max_iter):
        F = loop.rhs(X, 0.0, theta)[act]
        if np.max(np.abs(F)) <= tol:
            return X
        FX, _ = loop.jacobian(X, 0.0, theta)
        X[act] -= np.linalg.solve(FX[np.ix_(act, act)], F)
    raise SingularityError(f"no relative equilibrium found for mass {theta[0]:.4g} kg "
                           f"(residual {np.max(np.abs(F)):.3g})")


def mismatch_poles(loop: ClosedLoop, delta_m: float = 0.0,
                   delta_J: np.ndarray | None = None) -> np.ndarray:
    """Poles (1/s) of the non-cyclic states at the relative equilibrium of the mismatched loop."""
    theta = loop.theta(delta_m, delta_J)
    X = relative_equilibrium(loop, theta)
    FX, _ = loop.jacobian(X, 0.0, theta)
    act = _active(loop)
    return np.sort_complex(np.linalg.eigvals(FX[np.ix_(act, act)]))


def max_real_part(loop: ClosedLoop, delta_m: float = 0.0,
                  delta_J: np.ndarray | None = None) -> float:
    """Largest real part (1/s) of the mismatched loop's poles (negative = stable)."""
    return float(np.max(mismatch_poles(loop, delta_m, delta_J).real))


@dataclass(frozen=True)
class StabilityBoundary:
    """Where the loop loses stability along a mismatch parameter.

    Attributes
    ----------
    lower, upper : first unstable value below / above 0 (bisection, ``None``: stable up to the
        end of the searched range).
    searched : the range searched.
    max_real_part : largest real part over the grid of the searched range (1/s).
    argmax : parameter value where it occurs.
    """

    lower: float | None
    upper: float | None
    searched: tuple[float, float]
    max_real_part: float
    argmax: float

    @property
    def stable_over_range(self) -> bool:
        """True when no loss of stability was found in the searched range."""
        return self.lower is None and self.upper is None

    def to_dict(self) -> dict[str, object]:
        """JSON-ready description."""
        return {"lower": self.lower, "upper": self.upper, "searched": list(self.searched),
                "stable_over_range": self.stable_over_range,
                "max_real_part": self.max_real_part, "argmax": self.argmax}


def _bisect(f: Callable[[float], float], stable: float, unstable: float, tol: float) -> float:
    while abs(unstable - stable) > tol:
        mid = 0.5 * (stable + unstable)
        if f(mid) < 0.0:
            stable = mid
        else:
            unstable = mid
    return unstable


def stability_boundary(f: Callable[[float], float], lo: float, hi: float, *, grid: int = 21,
                       tol: float = 1e-4) -> StabilityBoundary:
    """Bisection for the stability boundary of ``f(s) = max real part`` on ``[lo, hi]`` around 0.

    The grid brackets the first sign change on each side of 0; bisection refines it to ``tol``.
    """
    if f(0.0) >= 0.0:
        raise SingularityError("the nominal loop (no mismatch) is already unstable")
    up = np.linspace(0.0, hi, grid)
    down = np.linspace(0.0, lo, grid)
    values = {float(s): f(float(s)) for s in np.concatenate([up, down])}
    edges = []
    for side in (down, up):
        edge = None
        for a, b in zip(side[:-1], side[1:]):
            if values[float(b)] >= 0.0:
                edge = _bisect(f, float(a), float(b), tol)
                break
        edges.append(edge)
    worst = max(values, key=lambda s: values[s])
    return StabilityBoundary(lower=edges[0], upper=edges[1], searched=(float(lo), float(hi)),
                             max_real_part=float(values[worst]), argmax=worst)


def mass_migration(loop: ClosedLoop, delta_m: Sequence[float] | FloatArray) -> np.ndarray:
    """Poles (rows) of the loop for each mass mismatch in ``delta_m``."""
    return np.array([mismatch_poles(loop, float(dm)) for dm in delta_m])


def inertia_migration(loop: ClosedLoop, norms: Sequence[float] | FloatArray,
                      directions: np.ndarray) -> np.ndarray:
    """Poles ``[direction, norm, pole]`` for ``delta_J = norm * direction`` (unit-norm symmetric
    directions, shape ``(k, 3, 3)``)."""
    return np.array([[mismatch_poles(loop, 0.0, float(s) * D) for s in norms]
                     for D in directions])


def predicted_steady_state_error(loop: ClosedLoop, delta_m: float) -> np.ndarray:
    """``e_ss`` (tracked outputs; m/s, rad) predicted by the final-value theorem on the
    linearization at the exact-model hover (module docstring)."""
    X = loop.hover_state()
    FX, Ft = loop.jacobian(X, 0.0)
    b = Ft @ loop.dtheta_dm
    _, C = loop.outputs(X)
    act = _active(loop)
    dX = -np.linalg.solve(FX[np.ix_(act, act)], b[act]) * float(delta_m)
    return -(C[:, act] @ dX)          # e = yd - y, yd constant


def equilibrium_steady_state_error(loop: ClosedLoop, delta_m: float) -> np.ndarray:
    """``e_ss`` at the nonlinear relative equilibrium of the mismatched loop (hover reference)."""
    X = relative_equilibrium(loop, loop.theta(delta_m))
    y, _ = loop.outputs(X)
    y0, _ = loop.outputs(loop.hover_state())
    return y0 - y


def simulated_steady_state_error(scenario: Setup | Scenario, controller: str,
                                 delta_m: float, *,
                                 duration: float = 20.0, window: float = 5.0) -> np.ndarray:
    """Mean tracking error ``yd - y`` over the last ``window`` s of a noise-free simulation of
    ``scenario`` with mass mismatch ``delta_m`` (tracked outputs of ``controller``)."""
    from ioext_pin.sim.simulation import simulate

    run = simulate(scenario.replace(mass_mismatch=float(delta_m), noise=False,
                                    ref_perturbation=False, duration=float(duration)),
                   controller=controller)
    if not run.completed:
        raise SingularityError(f"steady-state run (dm = {delta_m:g}) did not complete: "
                               f"{run.status}")
    tail = run.t >= run.t[-1] - window
    p = run.y.shape[1] if controller == "quad-io" else len(run.config["controller_info"][
        "internal_gains"])
    return (run.yd - run.y)[tail, :p].mean(axis=0)

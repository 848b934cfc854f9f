"""Linear verification of an aerial manipulator's closed loop at hover, the arm at home.

The simulator's closed loop (:class:`~ioext_pin.sim.manipulator.ArmSimulation`: Pinocchio's
plant, the certified controller as a black box, the compensator and the tracking law, in
continuous time: the commands evaluated at ``x``) with the references held at the hover
outputs, ``x' = F(x)``, is linearized at the hover trim
(:meth:`~ioext_pin.platforms.manipulator_problem.ManipulatorProblem.hover_trim_state`):

- ``A`` by central differences of ``F`` (step ``h`` per state, Richardson-extrapolated with
  ``h/2``); cross-checked against ``A`` of the *symbolic* compact system (CasADi's exact
  Jacobian of ``f + G u(x)`` with the same compensator and tracking law, the multibody dynamics
  of :mod:`ioext_pin.platforms.multibody`): two derivations, two dynamics codes;
- its eigenvalues (``control.ss(A, ...).poles()``) against the designed error poles
  (:func:`ioext_pin.linear.design.designed_error_dynamics`): each designed pole matched to the
  nearest unused eigenvalue, the relative distance reported;
- the ``n - sum(rho)`` eigenvalues left over are the zero dynamics (what the outputs do not
  fix: for the CoM-velocity reading the CoM's position, neutral, and whatever the arm
  leaves): a zero-dynamics eigenvalue with ``Re > ZERO_DYNAMICS_TOL`` makes the loop unstable
  at hover whatever the gains.

Verdict: ``matched`` when every designed pole is matched within ``POLE_TOL`` (relative), and
the loop is ``stable`` when no zero-dynamics eigenvalue has a positive real part beyond
``ZERO_DYNAMICS_TOL`` (1/s; neutral modes, ``|Re|`` below it, are reported as such).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import control
import numpy as np

from ioext_pin.engine.tracking import tracking_law, tracking_law_fn
from ioext_pin.errors import ConfigError, SimulationError
from ioext_pin.linear.design import designed_error_dynamics
from ioext_pin.platforms.manipulator_problem import ManipulatorProblem
from ioext_pin.schema import did_you_mean
from ioext_pin.sim.manipulator import ArmSimulation
from ioext_pin.sim.scenario import Scenario

__all__ = ["ArmLinearization", "linearize_arm", "POLE_TOL", "ZERO_DYNAMICS_TOL"]

#: largest relative distance of a designed pole from its closed-loop eigenvalue
POLE_TOL = 1e-6
#: real part (1/s) beyond which a zero-dynamics eigenvalue is unstable; below it in magnitude,
#: neutral
ZERO_DYNAMICS_TOL = 1e-6


@dataclass(frozen=True)
class ArmLinearization:
    """The hover linearization of an aerial manipulator's loop (module docstring).

    Attributes
    ----------
    x0 : hover trim state (``state_names``). A : ``dF/dx`` (central differences, Pinocchio).
    A_symbolic : the symbolic model's ``dF/dx`` (CasADi). crosscheck : ``max |A - A_sym|`` over
        ``max |A_sym|``. designed : designed poles (1/s). matched : the eigenvalue matched to each
        designed pole. pole_errors : their relative distances. zero_dynamics : the eigenvalues
        left over (1/s).
    """

    problem: ManipulatorProblem
    x0: np.ndarray
    A: np.ndarray
    A_symbolic: np.ndarray
    crosscheck: float
    designed: np.ndarray
    matched: np.ndarray
    pole_errors: np.ndarray
    zero_dynamics: np.ndarray

    @property
    def poles(self) -> np.ndarray:
        """Every closed-loop eigenvalue (1/s), sorted."""
        return np.sort_complex(np.asarray(control.ss(self.A, np.zeros((len(self.A), 1)),
                                                     np.zeros((1, len(self.A))), 0).poles()))

    @property
    def poles_matched(self) -> bool:
        """Every designed pole matched within :data:`POLE_TOL`."""
        return bool(np.all(self.pole_errors <= POLE_TOL))

    @property
    def unstable(self) -> np.ndarray:
        """The zero-dynamics eigenvalues with ``Re > ZERO_DYNAMICS_TOL``."""
        return self.zero_dynamics[self.zero_dynamics.real > ZERO_DYNAMICS_TOL]

    @property
    def verdict(self) -> str:
        """``verified`` when the poles match and no zero dynamics is unstable, else
        ``FAILED: ...`` naming what failed."""
        failed = []
        if not self.poles_matched:
            failed.append(f"designed poles not matched (worst relative error "
                          f"{self.pole_errors.max():.3g} > {POLE_TOL:g})")
        if self.unstable.size:
            failed.append("unstable zero dynamics at hover: " + ", ".join(
                f"{p.real:.4g}{p.imag:+.4g}j" for p in self.unstable))
        return "verified" if not failed else "FAILED: " + "; ".join(failed)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready record."""
        pair = lambda z: [float(np.real(z)), float(np.imag(z))]  # noqa: E731
        names = self.problem.state_names
        return {"platform": self.problem.manipulator.name,
                "hover_state": dict(zip(names, map(float, self.x0))),
                "designed_poles": [pair(p) for p in self.designed],
                "matched_poles": [pair(p) for p in self.matched],
                "pole_errors": [float(e) for e in self.pole_errors],
                "pole_tolerance": POLE_TOL, "poles_matched": self.poles_matched,
                "zero_dynamics": [pair(p) for p in self.zero_dynamics],
                "zero_dynamics_tolerance": ZERO_DYNAMICS_TOL,
                "unstable_zero_dynamics": [pair(p) for p in self.unstable],
                "jacobian_crosscheck": self.crosscheck, "verdict": self.verdict}


def _numeric_jacobian(F: Any, x0: np.ndarray, h: np.ndarray) -> np.ndarray:
    """``dF/dx`` at ``x0``: central differences with ``h`` and ``h/2``, Richardson."""
    def central(step: np.ndarray) -> np.ndarray:
        cols = []
        for i, hi in enumerate(step):
            e = np.zeros_like(x0)
            e[i] = hi
            cols.append((F(x0 + e) - F(x0 - e)) / (2 * hi))
        return np.column_stack(cols)
    return (4 * central(h / 2) - central(h)) / 3


def _symbolic_jacobian(problem: ManipulatorProblem, sim: ArmSimulation, yd: np.ndarray,
                       x0: np.ndarray) -> np.ndarray:
    """``d/dx (f + G u)`` of the compact system at ``x0`` (CasADi AD), the same law."""
    x = ca.SX.sym("x", problem.n)
    w, _ = tracking_law_fn(sim.gains)(ca.DM(yd), problem.output_derivatives_fn(x),
                                      ca.SX(0, 1))
    u = problem.compensator_fn(x, w)
    G1, G2 = problem.G_fn(x)
    xdot = problem.f_fn(x) + ca.mtimes(ca.horzcat(G1, G2), u)
    J = ca.Function("J", [x], [ca.jacobian(xdot, x)])
    return np.asarray(J(x0), float)


def _match(designed: np.ndarray, eig: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each designed pole's nearest unused eigenvalue (greedy, closest pairs first), the
    relative distances, and the eigenvalues left over."""
    free = list(range(len(eig)))
    pairs = sorted(((abs(d - eig[j]), i, j) for i, d in enumerate(designed)
                    for j in free), key=lambda p: p[0])
    taken_d: dict[int, int] = {}
    used: set[int] = set()
    for _, i, j in pairs:
        if i not in taken_d and j not in used:
            taken_d[i] = j
            used.add(j)
    matched = np.array([eig[taken_d[i]] for i in range(len(designed))])
    errors = np.abs(matched - designed) / np.abs(designed)
    rest = np.sort_complex(np.array([eig[j] for j in free if j not in used]))
    return matched, errors, rest


def linearize_arm(scenario: Scenario, problem: ManipulatorProblem | None = None,
                  joints: Mapping[str, float] | None = None) -> ArmLinearization:
    """Linearize the aerial manipulator of ``scenario`` (its ``[gains]``) at hover with the arm
    at home, or with the joints ``joints`` (alias -> position, rad or m) elsewhere (module
    docstring)."""
    sim = ArmSimulation(scenario, problem)
    problem = sim.problem
    x0 = problem.hover_trim_state()
    aliases = [j.alias for j in problem.manipulator.joints]
    for alias, value in (joints or {}).items():
        if alias not in aliases:
            raise ConfigError(f"no joint {alias!r}{did_you_mean(alias, aliases)} (joints: "
                              f"{', '.join(aliases)})")
        x0[problem.state_names.index(f"q_{alias}")] = float(value)
    y0 = problem.output_derivatives(x0)
    rho = sim.rho
    first = np.r_[0, np.cumsum(rho)][:-1]
    yd = np.concatenate([np.r_[y0[f], np.zeros(r)] for f, r in zip(first, rho)])

    def F(x: np.ndarray) -> np.ndarray:
        w = tracking_law(sim.gains, yd, problem.output_derivatives(x))
        u = problem.compensator(x, w)
        v1 = sim.controller(x[:problem.system.n1], problem.reference_assignment(x, u[:4]))
        return sim.derivative(x, v1, u[problem.p1:])

    residual = float(np.abs(F(x0)).max())
    if not residual <= 1e-9 * max(1.0, float(np.abs(x0).max())):
        raise SimulationError(f"{problem.manipulator.name}: the hover trim is not an "
                              f"equilibrium of the closed loop (|x'| = {residual:.3g})")
    h = 1e-4 * np.maximum(1.0, np.abs(x0))
    A = _numeric_jacobian(F, x0, h)
    A_sym = _symbolic_jacobian(problem, sim, yd, x0)
    cross = float(np.abs(A - A_sym).max() / max(np.abs(A_sym).max(), 1e-300))
    designed = designed_error_dynamics(sim.gains).poles
    eig = np.linalg.eigvals(A)
    matched, errors, rest = _match(designed, eig)
    return ArmLinearization(problem, x0, A, A_sym, cross, designed, matched, errors, rest)

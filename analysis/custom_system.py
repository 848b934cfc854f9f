"""A user-defined system in the paper's four-subsystem form, checked and controlled with ioext_pin.

The example: a hovercraft whose certified autopilot tracks surge speed ``u`` and heading ``psi``
with thrust ``F`` and yaw torque ``T`` (static primary actuation, ``k1 = 0``). A bow thruster with
a first-order lag (time constant ``tau_a``) is added so that the sway speed ``v`` becomes an
output. Steps a user follows:

1. write the plant ``z' = d(z) + G_s(z) c1 + G_t(z) c2`` and ``y1 = h1(z)`` as CasADi expressions
   (:meth:`Plant.from_dynamics` splits an affine right-hand side for you);
2. describe the primary and auxiliary actuation (:meth:`Actuation.integrator_chains` for chains
   of integrators, :meth:`Actuation.from_expressions` for anything else, like the lag here);
3. give the auxiliary output ``y2 = h2(z)``;
4. :func:`compose` them (the certified internal controller is built at ``rho1``), wrap the result in
   :class:`IOExtProblem`, and run :func:`check` over an :class:`Envelope`;
5. close the loop with ``problem.compensator_fn`` and a tracking law from
   :mod:`ioext_pin.engine.tracking`.

Run: ``python analysis/custom_system.py [--samples N] [--seed S]``.
"""

from __future__ import annotations

import argparse

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from ioext_pin.engine.envelope import Envelope
from ioext_pin.engine.systems import Actuation, AuxiliaryOutput, Plant, compose
from ioext_pin.engine.theorem import CheckReport, IOExtProblem, check
from ioext_pin.engine.tracking import TrackingGains, tracking_law_fn

MASS, YAW_INERTIA, LAG = 20.0, 4.0, 0.2           # kg, kg m^2, s
DAMPING = (2.0, 6.0, 1.5)                          # surge, sway, yaw linear damping (1/s)


def build_problem() -> IOExtProblem:
    """The hovercraft + bow thruster problem."""
    z = ca.SX.sym("z", 6)                          # px, py, psi, u, v, r
    c1, c2 = ca.SX.sym("c1", 2), ca.SX.sym("c2", 1)  # [F, T], [F_bow]
    psi, u, v, r = z[2], z[3], z[4], z[5]
    du, dv, dr = DAMPING
    zdot = ca.vertcat(
        u * ca.cos(psi) - v * ca.sin(psi),
        u * ca.sin(psi) + v * ca.cos(psi),
        r,
        c1[0] / MASS + r * v - du * u,
        c2[0] / MASS - r * u - dv * v,
        c1[1] / YAW_INERTIA - dr * r,
    )
    plant = Plant.from_dynamics(z, c1, c2, zdot, ca.vertcat(u, psi),
                                ("px", "py", "psi", "u", "v", "r"), ("u", "psi"))
    primary = Actuation.integrator_chains(("F", "T"), (0, 0))      # static: c1 = v1
    xi = ca.SX.sym("xi", 1)                                        # bow thrust with a lag
    auxiliary = Actuation.from_expressions(
        xi, phi=-xi / LAG, G_a=ca.SX(1.0 / LAG), alpha=xi, beta=ca.SX.zeros(1, 1),
        state_names=("F_bow",), input_names=("F_bow_cmd",))
    system = compose(plant, primary, auxiliary,
                     AuxiliaryOutput.from_expression(z, v, ("v",)),
                     reference_names=("surge_acc", "yaw_acc"), name="hovercraft + bow thruster")
    return IOExtProblem(system, description=system.name)


ENVELOPE = Envelope.from_ranges({
    "px": (-50.0, 50.0), "py": (-50.0, 50.0), "psi": (-np.pi, np.pi),
    "u": (-3.0, 3.0), "v": (-1.0, 1.0), "r": (-1.0, 1.0), "F_bow": (-40.0, 40.0)})


def simulate(problem: IOExtProblem, T: float = 5.0) -> np.ndarray:
    """Track u = 1 m/s, psi = 0.5 rad, v = 0.3 m/s from rest; returns the final output errors.

    The closed loop ``x' = f + G Gamma^-1 (w - l)`` with the tracking law ``w`` is folded into one
    CasADi Function and integrated with SciPy's adaptive RK45 over ``T`` seconds.
    """
    gains = TrackingGains.defaults(problem.output_names, problem.relative_degree)
    yd = np.zeros(sum(problem.relative_degree) + problem.p)  # slots (u, u'), (psi, ...), (v, ...)
    yd[[0, 2, 5]] = [1.0, 0.5, 0.3]
    x = ca.SX.sym("x", problem.n)
    w = tracking_law_fn(gains)(yd, problem.output_derivatives_fn(x), ca.DM(0, 1))[0]
    u = problem.compensator_fn(x, w)
    G1, G2 = problem.G_fn(x)
    rhs = ca.Function("closed_loop", [x], [problem.f_fn(x) + ca.mtimes(G1, u[:problem.p1])
                                           + ca.mtimes(G2, u[problem.p1:])])
    sol = solve_ivp(lambda _t, s: np.asarray(rhs(s)).ravel(), (0.0, T), np.zeros(problem.n),
                    max_step=0.05, rtol=1e-9, atol=1e-12)
    s = sol.y[:, -1]
    return yd[[0, 2, 5]] - np.asarray(problem.h_fn(s)).ravel()


def main(samples: int = 2000, seed: int = 0, simulate_seconds: float = 5.0) -> CheckReport:
    """Build, check and (if the check holds) simulate; prints the report and the final errors."""
    problem = build_problem()
    report = check(problem, ENVELOPE, samples=samples, seed=seed)
    print(report.summary_text())
    if report.holds and simulate_seconds > 0:
        err = simulate(problem, T=simulate_seconds)
        print(f"final tracking errors after {simulate_seconds:g} s (u, psi, v): "
              + ", ".join(f"{e:.2e}" for e in err))
    return report


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    raise SystemExit(0 if main(args.samples, args.seed).holds else 1)

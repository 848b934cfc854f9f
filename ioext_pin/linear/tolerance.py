"""How much motor lag and command delay the loop tolerates at hover before it loses stability.

The hover loop is linearized with the truer plant of :mod:`ioext_pin.sim.realism`, built from
the very pieces the simulator flies (:func:`ioext_pin.sim.plant.casadi_plant` with motor states
and a delayed-command input, the scenario's control law):

    X = [x, zeta, T],   X' = A X + B c_held,   c = C X,

with ``T`` the rotor thrusts (motor lag ``tau_m``: ``T' = (T_set(X, c_held) - T) / tau_m``,
linearized once with ``tau_m = 1`` and its rows scaled by ``1 / tau_m``, exact since they are
linear in ``1 / tau_m``; without lag the plant without motor states), ``c = [f3, tau, f_aux]``
the actuator command and ``c_held`` what reaches the rotors: ``c`` itself without delay,
``e^{-s T_d} c`` on every channel with delay ``T_d`` (a Padé approximant of order
:data:`PADE_ORDER` per channel, :func:`control.pade`). The positions are dropped (their columns
are zero: nothing feeds them back under a velocity reference), so the loop is stable iff every
remaining eigenvalue has a negative real part.

Boundaries (:func:`tolerance_boundary`): the first loss of stability on a log grid from
:data:`SCAN_RANGE`, refined by bisection to :data:`BISECTION_RTOL`. Each boundary is then
checked in simulation on both sides (:func:`simulation_check`): the scenario flown at hover
(line reference, zero velocity) from :data:`DISTURBED` (every output off its reference: the
I/O-extended loop decouples the channels exactly, so a start that disturbs only some of them
leaves an unstable mode of another one excited by rounding alone), noise and perturbations
off, with the lag or delay at ``(1 - SIDE) x`` and ``(1 + SIDE) x`` the boundary (the delay
rounded to whole control steps, away from the boundary): the first must complete with the
output error ``|y - y_d|`` decayed below :data:`DECAYED` of its start, the second must diverge
(a limit stops it) or end with a larger error than it started with. A run that flies to the
end while demanding thrusts out of range (``infeasible``) is judged by its error: the question
is stability, not feasibility.

The boundaries depend on the outputs and gains, not on the airframe, when model and plant
agree: the I/O-extended law cancels the rigid body exactly, so the hover loop from the rotors'
command back to it is the same chain of integrators and designed gains for every platform with
the same outputs (the bundled two-auxiliary-rotor vehicles share one pair of numbers, the
one-rotor ``quad_io_single`` has its own).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import casadi as ca
import control
import numpy as np

from ioext_pin.errors import ConfigError
from ioext_pin.linear.loop import ClosedLoop, hover_reference
from ioext_pin.sim.plant import actuator_command, casadi_plant, trim_thrusts
from ioext_pin.sim.realism import PlantDynamics
from ioext_pin.sim.scenario import InitialState, Scenario
from ioext_pin.sim.setup import Setup

__all__ = ["HoverRealismLoop", "tolerance_boundary", "exact_delay_margin", "linear_boundaries",
           "tolerance_summary", "simulation_check", "tolerance_report",
           "tolerance_curves", "tolerance_figure",
           "PADE_ORDER", "SCAN_RANGE", "BISECTION_RTOL", "SIDE", "DECAYED", "DISTURBED"]

#: Padé order per delayed channel
PADE_ORDER = 6
#: scanned interval of lags and delays (s), log-spaced, and its number of points
SCAN_RANGE = (1e-4, 2.0, 80)
#: relative width of a bisected boundary
BISECTION_RTOL = 1e-4
#: the simulated sides of a boundary: (1 - SIDE) x and (1 + SIDE) x
SIDE = 0.3
#: the stable side's output error at the end, as a share of its start
DECAYED = 0.1
#: largest state derivative at the hover trim of an equilibrium (SI units per second)
EQUILIBRIUM_TOL = 1e-9
#: the simulated start: velocity (m/s), RPY (rad) and body rates (rad/s) off hover
DISTURBED = InitialState(velocity=(0.5, 1.0, -0.5), rpy=(0.05, -0.05, 0.2),
                         omega=(0.1, -0.1, 0.1))


class HoverRealismLoop:
    """The hover loop of ``kind`` (``"quad-io"``: the I/O-extended loop) with motor lag and
    command delay as parameters (module docstring)."""

    def __init__(self, scenario: Setup | Scenario, kind: str = "quad-io") -> None:
        scenario = scenario.replace(reference=hover_reference(),
                                       realism=PlantDynamics())
        self.loop = loop = ClosedLoop(kind, scenario)
        self.params = params = loop.params
        self.k = params.n_aux
        self.n_command = 4 + self.k
        keep = [i for i, n in enumerate(loop.state_names) if n not in ("px", "py", "pz")]
        self.without_lag = self._linearize(PlantDynamics(delay=1.0), keep)
        self.with_lag = self._linearize(PlantDynamics(motor_time_constant=1.0, delay=1.0),
                                        keep + list(range(loop.n, loop.n + params.n_rotors)))
        self.n_motor_rows = params.n_rotors

    def _linearize(self, dynamics: PlantDynamics, keep: list[int]
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        loop, params, law = self.loop, self.params, self.loop.law
        n, ns = loop.n, params.n_state
        nm = params.n_rotors if dynamics.motors else 0
        X = ca.SX.sym("X", n + nm)
        held = ca.SX.sym("held", self.n_command)
        x, zeta, motors = X[:ns], X[ns:n], X[n:]
        v1, u2, _, _, _, zdot, _ = law.function(x, ca.SX(0.0), zeta, ca.DM.zeros(law.n_slots),
                                                ca.DM.zeros(3))
        plant = casadi_plant(params, None, dynamics)
        xdot = plant(ca.vertcat(x, motors), v1, u2, ca.DM.zeros(params.n_noise), params.theta,
                     held)[0]
        F = ca.vertcat(xdot[:ns], zdot, xdot[ns:])
        c = actuator_command(x, v1, self.k)
        jac = ca.Function("hover_jacobians", [X, held],
                          [ca.jacobian(F, X), ca.jacobian(F, held), ca.jacobian(c, X), F])
        X0 = loop.hover_state()
        if nm:
            X0 = np.concatenate([X0, trim_thrusts(params, X0[:ns])])
        c0 = actuator_command(X0[:ns], np.zeros(4), self.k)
        A, B, C, F0 = (np.asarray(m, float) for m in jac(X0, c0))
        if not np.abs(F0).max() <= EQUILIBRIUM_TOL:
            worst = int(np.argmax(np.abs(F0)))
            names = loop.state_names + params.rotor_names
            raise ConfigError(
                f"hover is no equilibrium of this loop (d{names[worst]}/dt = "
                f"{F0.ravel()[worst]:.3g} at the trim): the plant differs from the model and the "
                f"loop settles at a steady error; the lag and delay boundaries are found at a "
                f"hover equilibrium: give the plant's platform as the model")
        dropped = sorted(set(range(n + nm)) - set(keep))
        assert not np.any(A[:, dropped]) and not np.any(C[:, dropped]), "positions feed back"
        return A[np.ix_(keep, keep)], B[keep], C[:, keep]

    def matrices(self, motor_time_constant: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C)`` of the loop opened at the rotors' command (module docstring) for the
        motor lag ``motor_time_constant`` (s; 0: no motor states)."""
        if motor_time_constant == 0.0:
            return self.without_lag
        A, B, C = (m.copy() for m in self.with_lag)
        rows = slice(A.shape[0] - self.n_motor_rows, None)
        A[rows] /= motor_time_constant
        B[rows] /= motor_time_constant
        return A, B, C

    def closed(self, motor_time_constant: float = 0.0, delay: float = 0.0,
               order: int = PADE_ORDER) -> np.ndarray:
        """The closed loop's state matrix for the lag (s) and delay (s; Padé of ``order``)."""
        A, B, C = self.matrices(motor_time_constant)
        if delay == 0.0:
            return A + B @ C
        num, den = control.pade(delay, order)
        pade = control.ss(control.tf(num, den))
        eye = np.eye(self.n_command)
        Ad, Bd = np.kron(eye, pade.A), np.kron(eye, pade.B)
        Cd, Dd = np.kron(eye, pade.C), np.kron(eye, pade.D)
        return np.block([[A + B @ Dd @ C, B @ Cd], [Bd @ C, Ad]])

    def max_real_part(self, motor_time_constant: float = 0.0, delay: float = 0.0,
                      order: int = PADE_ORDER) -> float:
        """Largest real part (1/s) of the closed loop's eigenvalues."""
        return float(np.linalg.eigvals(self.closed(motor_time_constant, delay, order)).real.max())


def exact_delay_margin(loop: HoverRealismLoop, motor_time_constant: float = 0.0,
                       frequencies: np.ndarray | None = None) -> float | None:
    """The exact delay margin (s) of the uniform delay on every command channel, without Padé:
    the closed loop's characteristic equation ``det(I - e^{-sT} L(s)) = 0`` with ``L(s) = C (sI -
    A)^-1 B`` has a root ``s = j w`` iff an eigenvalue ``lambda`` of ``L(j w)`` has
    ``|lambda| = 1`` and ``w T = arg(lambda) mod 2 pi``; the margin is the smallest such ``T``
    over the frequencies (rad/s, default 1e-3..1e4, 4000 log points) where a sorted eigenvalue
    magnitude crosses 1, each crossing refined by Brent's method. None without a crossing."""
    from scipy.optimize import brentq

    A, B, C = loop.matrices(motor_time_constant)
    eye = np.eye(A.shape[0])
    w = np.geomspace(1e-3, 1e4, 4000) if frequencies is None else frequencies

    def eig(omega: float) -> np.ndarray:
        return np.linalg.eigvals(C @ np.linalg.solve(1j * omega * eye - A, B))

    def magnitude(omega: float, j: int) -> float:
        return float(np.sort(np.abs(eig(omega)))[j] - 1.0)

    mags = np.array([np.sort(np.abs(eig(float(o)))) for o in w]) - 1.0
    best = None
    for j in range(mags.shape[1]):
        for i in np.nonzero(np.sign(mags[:-1, j]) * np.sign(mags[1:, j]) < 0)[0]:
            omega = brentq(magnitude, w[i], w[i + 1], args=(j,), xtol=1e-14, rtol=1e-13)
            lam = eig(omega)
            at = lam[np.argmin(np.abs(np.abs(lam) - 1.0))]
            T = float(np.mod(np.angle(at), 2 * math.pi) / omega)
            best = T if best is None else min(best, T)
    return best


def tolerance_boundary(max_real_part: Callable[[float], float],
                       scan: tuple[float, float, int] = SCAN_RANGE,
                       rtol: float = BISECTION_RTOL) -> dict[str, Any]:
    """The smallest value (s) of the scan at which ``max_real_part`` turns >= 0, refined by
    bisection: ``{"boundary", "stable_below", "unstable_at", "max_real_part_at_zero"}``;
    ``boundary`` None when the loop is stable over the whole scan (``"beyond"`` its end), 0
    when it is unstable without any."""
    at_zero = max_real_part(0.0)
    out: dict[str, Any] = {"max_real_part_at_zero": at_zero, "scan_s": [scan[0], scan[1]]}
    if not at_zero < 0.0:
        return {**out, "boundary": 0.0, "stable_below": 0.0, "unstable_at": 0.0}
    grid = np.geomspace(scan[0], scan[1], scan[2])
    lo = 0.0
    for value in grid:
        if not max_real_part(float(value)) < 0.0:
            hi = float(value)
            break
        lo = float(value)
    else:
        return {**out, "boundary": None, "beyond": float(scan[1])}
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if max_real_part(mid) < 0.0:
            lo = mid
        else:
            hi = mid
    return {**out, "boundary": 0.5 * (lo + hi), "stable_below": lo, "unstable_at": hi}


def _side(scenario: Setup | Scenario, what: str, value: float) -> dict[str, Any]:
    """One simulated side: the hover run with ``what`` (``motor_time_constant`` or ``delay``)
    set to ``value``; its verdict ``stable`` / ``unstable`` / ``undecided``."""
    from ioext_pin.sim.simulation import simulate

    initial = dataclasses.replace(DISTURBED, position=scenario.initial.position)
    change: dict[str, Any] = {what: value}
    run = simulate(scenario.replace(
        reference=hover_reference(), noise=False, ref_perturbation=False, initial=initial,
        realism=dataclasses.replace(scenario.realism, **change)), controller="quad-io")
    error = np.linalg.norm(run.y - run.yd, axis=1)
    start, end = float(error[0]), float(error[-1])
    flown = len(run.t) == scenario.steps + 1      # not stopped by a limit (feasibility aside)
    if flown and end < DECAYED * start:
        verdict = "stable"
    elif not flown or end > start:
        verdict = "unstable"
    else:
        verdict = "undecided"
    return {"value_s": value, "status": run.status, "output_error_start": start,
            "output_error_end": end, "verdict": verdict}


def simulation_check(scenario: Setup | Scenario, what: str, boundary: float) -> dict[str, Any]:
    """The boundary's two sides flown (module docstring): ``{"below", "above", "confirmed"}``."""
    below, above = (1.0 - SIDE) * boundary, (1.0 + SIDE) * boundary
    if what == "delay":        # whole control steps, away from the boundary
        below = math.floor(below / scenario.dt) * scenario.dt
        above = math.ceil(above / scenario.dt) * scenario.dt
    low, high = _side(scenario, what, below), _side(scenario, what, above)
    return {"below": low, "above": high,
            "confirmed": low["verdict"] == "stable" and high["verdict"] == "unstable"}


def tolerance_curves(loop: HoverRealismLoop, points: int = 120) -> dict[str, np.ndarray]:
    """The largest real part (1/s) over the scan: ``{"values", "lag", "delay"}`` (s, 1/s)."""
    values = np.geomspace(SCAN_RANGE[0], SCAN_RANGE[1], points)
    return {"values": values,
            "lag": np.array([loop.max_real_part(motor_time_constant=float(v)) for v in values]),
            "delay": np.array([loop.max_real_part(delay=float(v)) for v in values])}


def linear_boundaries(loop: HoverRealismLoop,
                      progress: Callable[[str], None] = lambda message: None
                      ) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(lag, delay)``: the :func:`tolerance_boundary` of each on the linearized loop, the
    delay's with the boundary at twice the Padé order and the exact delay margin."""
    progress("motor lag boundary (bisection on the linearized hover loop)")
    lag = tolerance_boundary(lambda tau: loop.max_real_part(motor_time_constant=tau))
    progress("delay boundary (Padé, bisection)")
    delay = tolerance_boundary(lambda T: loop.max_real_part(delay=T))
    high = tolerance_boundary(lambda T: loop.max_real_part(delay=T, order=2 * PADE_ORDER))
    delay["boundary_pade_double_order"] = high["boundary"]
    delay["exact_delay_margin"] = exact_delay_margin(loop)
    return lag, delay


def tolerance_summary(scenario: Setup | Scenario) -> dict[str, Any]:
    """The linear boundaries alone, for ``ioext verify``'s report: ``{"motor_time_constant_s",
    "delay_s", "exact_delay_margin_s"}`` (None: stable over the scan), or ``{"skipped":
    reason}`` when hover is no equilibrium of the loop."""
    try:
        loop = HoverRealismLoop(scenario)
    except ConfigError as exc:
        return {"skipped": str(exc)}
    lag, delay = linear_boundaries(loop)
    return {"motor_time_constant_s": lag["boundary"], "delay_s": delay["boundary"],
            "exact_delay_margin_s": delay["exact_delay_margin"], "pade_order": PADE_ORDER,
            "simulated": False}


def tolerance_report(scenario: Setup | Scenario, *, duration: float = 20.0, check: bool = True,
                     progress: Callable[[str], None] = lambda message: None
                     ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The motor-lag and delay boundaries of the I/O-extended loop at hover on the scenario's
    platform (model and plant) by :func:`linear_boundaries` and, with ``check``, flown on both
    sides (``duration`` s each). ``passed``: every boundary found within the scan was confirmed
    by simulation. Returns ``(report, curves)`` (:func:`tolerance_curves`)."""
    scenario = scenario.replace(duration=float(duration))
    loop = HoverRealismLoop(scenario)
    report: dict[str, Any] = {"platform": str(scenario.platform_path),
                              "plant": str(scenario.plant_path), "pade_order": PADE_ORDER,
                              "side": SIDE, "duration_s": float(duration)}
    lag, delay = linear_boundaries(loop, progress)
    reasons = []
    for what, entry in (("motor_time_constant", lag), ("delay", delay)):
        if check and entry["boundary"]:
            progress(f"{what}: simulating both sides of {entry['boundary'] * 1e3:.4g} ms")
            entry["simulation"] = simulation_check(scenario, what, entry["boundary"])
            if not entry["simulation"]["confirmed"]:
                sides = entry["simulation"]
                reasons.append(f"{what} boundary {entry['boundary'] * 1e3:.4g} ms not confirmed "
                               f"by simulation (below: {sides['below']['verdict']}, above: "
                               f"{sides['above']['verdict']})")
        if entry["boundary"] == 0.0:
            reasons.append(f"the loop is unstable without {what}")
    report.update(motor_time_constant=lag, delay=delay, passed=not reasons, reasons=reasons)
    return report, tolerance_curves(loop)


def tolerance_figure(report: dict[str, Any], curves: dict[str, np.ndarray]) -> Any:
    """The largest real part against motor lag and against delay, the boundaries and the
    simulated sides marked (a :func:`~ioext_pin.figures.agg_figure`)."""
    from ioext_pin.figures import agg_figure

    fig = agg_figure(figsize=(9.0, 3.6), layout="constrained")
    for ax, key, what, title in ((fig.add_subplot(1, 2, 1), "lag", "motor_time_constant",
                                  "motor time constant"),
                                 (fig.add_subplot(1, 2, 2), "delay", "delay", "command delay")):
        ax.semilogx(curves["values"] * 1e3, curves[key], color="C0")
        ax.axhline(0.0, color="0.5", lw=0.8)
        entry = report[what]
        if entry.get("boundary"):
            ax.axvline(entry["boundary"] * 1e3, color="C3", ls="--",
                       label=f"boundary {entry['boundary'] * 1e3:.4g} ms")
            for side in ("below", "above"):
                sim = entry.get("simulation", {}).get(side)
                if sim is not None:
                    ax.plot(sim["value_s"] * 1e3, 0.0, "o" if sim["verdict"] == "stable" else "x",
                            color="C2" if sim["verdict"] == "stable" else "C3",
                            label=f"simulated {sim['value_s'] * 1e3:.4g} ms: {sim['verdict']}")
            ax.legend(fontsize=7)
        ax.set_xlabel(f"{title} (ms)")
        ax.set_ylabel("largest real part (1/s)")
        ax.set_title(f"hover loop vs {title}", fontsize=9)
    return fig

"""The exact outer loop over PX4 (issue 29 item 4): Theorem 1 on the PX4 composite, sampled.

Every ``period`` seconds (250 Hz by default, a usual offboard rate) :meth:`Px4OuterLoop.tick`
reads the vehicle's measured state (position, velocity, attitude, body rate: ENU/FLU, the
plant's first 12 states) and the auxiliary thrusts it commands itself, completes them with its
**mirror** (PX4's integrators and filters, the collective thrust and its rate through the
motor model, integrated by the loop from the continuous composite
:class:`~ioext_pin.px4.composite.Px4CompositeProblem`), computes ``u = Γ^-1 (w - l)`` with the
engine's tracking law ``w`` (poles at ``-pole``, ``(s + pole)^rho_i``) on the composite's
outputs ``vx, vy, vz, psi, phi, theta``, integrates its own setpoint states and auxiliary
chains over the period (RK4, ``substeps`` steps, ``u`` held), and returns what PX4 reads: the
mirror's values at mid-period (PX4 holds them until the next tick; the mid value halves the
hold's lag): the ``trajectory_setpoint`` velocity, acceleration feed-forward (ENU, the loop
converts to NED), yaw and yaw rate, and the auxiliary rotors' ``d2f`` command.

A composite with contact states (``contact_tip``) takes the measured contact force and its
rate at every tick (``contact_force``, ``contact_rate``) into its ``fc``, ``dfc`` states, a
ramp over the period: the mirror integrates the contact's effect on the vehicle and on PX4's
velocity derivative, and ``l`` carries it.

With ``sync`` the mirror's velocity and rate integrals are set to PX4's at every tick (what PX4
publishes: ``rate_ctrl_status``, and the acceleration setpoint of
``vehicle_local_position_setpoint`` less the P, D and feed-forward terms).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ioext_pin.engine.systems import derivative_name
from ioext_pin.engine.tracking import TrackingGains, tracking_law_fn
from ioext_pin.px4.composite import CONTACT_RATE_STATES, CONTACT_STATES, Px4CompositeProblem
from ioext_pin.px4.loop import ENU_TO_NED

__all__ = ["Px4OuterLoop", "Px4Setpoints", "mirror_step", "pole_gains"]


def pole_gains(problem: Px4CompositeProblem, pole: float) -> TrackingGains:
    """The tracking gains of ``(s + pole)^rho_i`` per output (``pole`` in 1/s)."""
    return TrackingGains(problem.output_names, tuple(
        tuple(float(c) for c in np.poly(np.full(r, -pole))[1:][::-1])
        for r in problem.defined_relative_degree()))


def mirror_step(problem: Px4CompositeProblem, period: float, substeps: int) -> ca.Function:
    """RK4 over one outer-loop ``period`` (s) of the composite in ``2 * substeps`` steps with
    ``u`` held: ``(x, u) -> (x at mid-period, x at the end)``."""
    x, u = problem.system.x, ca.SX.sym("u", problem.m)
    f = ca.Function("f", [x, u], [problem.open_loop_fn(x, u[:4], u[4:])])
    s, h, mid = x, period / (2 * substeps), x
    for i in range(2 * substeps):
        k1 = f(s, u)
        k2 = f(s + h / 2 * k1, u)
        k3 = f(s + h / 2 * k2, u)
        k4 = f(s + h * k3, u)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if i == substeps - 1:
            mid = s
    return ca.Function("mirror", [x, u], [mid, s])


@dataclass(frozen=True)
class Px4Setpoints:
    """What one tick sends: velocity setpoint and acceleration feed-forward (ENU, m/s and
    m/s^2), yaw (rad, ENU) and yaw rate (rad/s), the auxiliary rotors' ``d2f`` (N/s^2), the
    composite input ``u`` (the records), and whether PX4's limits are inactive at the mirror's
    state (where the composite is PX4's law)."""

    velocity: np.ndarray
    acceleration: np.ndarray
    yaw: float
    yaw_rate: float
    d2f_aux: np.ndarray
    u: np.ndarray
    limits_inactive: bool


class Px4OuterLoop:
    """The sampled exact outer loop (module docstring) of one flight (a fresh one per run).

    Parameters
    ----------
    problem : the composite (its PX4 parameters are the flying PX4's).
    x0 : the plant's initial state (ENU, the 12 rigid-body states first); the mirror starts at
        the hover trim with these states, the velocity setpoint at the initial velocity and
        PX4's vertical integral empty (PX4 boots with empty integrators).
    period : the outer loop's period (s). pole : tracking poles at ``-pole`` (1/s).
    substeps : RK4 steps per half period of the mirror.
    """

    def __init__(self, problem: Px4CompositeProblem, x0: np.ndarray, period: float = 0.004,
                 pole: float = 6.0, substeps: int = 4) -> None:
        self.problem, self.period, self.pole = problem, float(period), float(pole)
        names = problem.state_names
        self.names = names
        mirror = problem.hover_trim_state()
        mirror[:12] = np.asarray(x0, float)[:12]
        for a, i in zip("xyz", range(3, 6)):
            mirror[names.index(f"vsp_{a}")] = mirror[i]
        mirror[names.index("vint_d")] = 0.0
        self.mirror = mirror
        self.rho = problem.relative_degree
        self._law = tracking_law_fn(pole_gains(problem, self.pole))
        self._advance = mirror_step(problem, self.period, substeps)
        self._aux = [names.index(derivative_name(c, lvl)) for lvl in (0, 1)
                     for c in problem.aux_channel_names]
        self._d2f = [names.index(f"d2{c}") for c in problem.aux_channel_names]
        self._sp = [names.index(n) for n in ("vsp_x", "vsp_y", "vsp_z", "psi_sp", "dpsi_sp")]
        self._fc = [names.index(n) for n in CONTACT_STATES + CONTACT_RATE_STATES
                    if n in names]

    def measured(self, x: np.ndarray, contact_force: np.ndarray | None = None,
                 contact_rate: np.ndarray | None = None) -> np.ndarray:
        """A copy of the mirror with what a tick measures put in (:meth:`tick`'s ``x``,
        ``contact_force``, ``contact_rate``): the 12 rigid-body states, the auxiliary thrusts
        and their rates (its own commands), the contact force and its rate."""
        mirror = self.mirror.copy()
        x = np.asarray(x, float)
        mirror[:12] = x[:12]                              # measured; the rest is the mirror's
        mirror[self._aux] = x[14:14 + len(self._aux)]     # the aux thrusts: its own commands
        if self._fc:
            mirror[self._fc] = np.concatenate([np.zeros(3) if v is None else np.asarray(v, float)
                                               for v in (contact_force, contact_rate)])
        return mirror

    def tick(self, x: np.ndarray, yd: np.ndarray,
             integrals: tuple[np.ndarray, np.ndarray] | None = None,
             contact_force: np.ndarray | None = None,
             contact_rate: np.ndarray | None = None) -> Px4Setpoints:
        """One tick at the plant state ``x`` (its 12 rigid-body states, then ``f3, df3``, the
        auxiliary thrusts and their rates) with the desired slots ``yd`` (output-major,
        ``y_i^(0..rho_i)`` of the composite's outputs); ``integrals``: PX4's velocity (NED)
        and rate integrals to sync the mirror to, or None; ``contact_force``: the measured
        contact force (N, world, on the vehicle) and ``contact_rate`` its rate (N/s), for a
        composite with contact states (None: zero). Raises
        :class:`~ioext_pin.errors.SingularityError` where Γ of the mirror's state is singular."""
        mirror, names = self.measured(x, contact_force, contact_rate), self.names
        self.mirror = mirror
        if integrals is not None:
            for key, vec in zip(("vint", "rint"), integrals):
                for a, v in zip("ned" if key == "vint" else "xyz", vec):
                    mirror[names.index(f"{key}_{a}")] = v
        w = np.asarray(self._law(yd, self.problem.output_derivatives_fn(mirror),
                                 ca.DM(0, 1))[0], float).ravel()
        u = self.problem.compensator(mirror, w)
        inside = bool(self.problem.limits_inactive(mirror[None])[0])
        sent, end = (np.asarray(v, float).ravel() for v in self._advance(mirror, u))
        self.mirror = end
        acc_ff = ENU_TO_NED @ np.asarray(self.problem.signals_fn(sent)[6], float).ravel()
        vsp = sent[self._sp]
        return Px4Setpoints(velocity=vsp[:3], acceleration=acc_ff, yaw=float(vsp[3]),
                            yaw_rate=float(vsp[4]), d2f_aux=sent[self._d2f], u=np.asarray(u),
                            limits_inactive=inside)

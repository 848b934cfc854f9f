"""A flight in the tool's state space: states, Γ's conditioning, envelope membership, and the
logged velocity / yaw as a reference for the simulator.

:func:`state_trajectory` lays a record out as ``problem.state_names``: plant states, ``f3`` from
the thrust set-point, ``df3`` from the log (``ioext_internal_controller``) or a smoothing-spline
derivative, auxiliary thrusts from ``ioext_auxiliary_thrust`` (their rates by spline) or zero.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ioext_pin.flightlog.derivatives import (
    DEFAULT_CUTOFF_HZ,
    REFERENCE_CUTOFF_HZ,
    spline_derivatives,
)
from ioext_pin.flightlog.record import FlightRecord

if TYPE_CHECKING:
    from ioext_pin.engine.envelope import Envelope
    from ioext_pin.engine.theorem import IOExtProblem

__all__ = ["state_trajectory", "FlightConditioning", "flight_conditioning", "LogReference",
           "log_reference"]


def state_trajectory(record: FlightRecord, state_names: tuple[str, ...],
                     cutoff_hz: float = DEFAULT_CUTOFF_HZ) -> np.ndarray:
    """(N, n) states in the order ``state_names`` (Quad-IO layout; unknown names are errors)."""
    t = record.t
    df3 = (record.thrust_rate if record.thrust_rate is not None
           else spline_derivatives(t, record.thrust, 1, cutoff_hz)[:, 1])
    aux = record.aux_thrust if record.aux_thrust is not None else np.zeros((len(t), 2))
    daux = (np.column_stack([spline_derivatives(t, aux[:, i], 1, cutoff_hz)[:, 1]
                             for i in range(2)])
            if record.aux_thrust is not None and np.ptp(aux) > 0 else np.zeros_like(aux))
    columns = {
        **{n: record.position[:, i] for i, n in enumerate(("px", "py", "pz"))},
        **{n: record.velocity[:, i] for i, n in enumerate(("vx", "vy", "vz"))},
        **{n: record.rpy[:, i] for i, n in enumerate(("phi", "theta", "psi"))},
        **{n: record.body_rates[:, i] for i, n in enumerate(("wx", "wy", "wz"))},
        "f3": record.thrust, "df3": df3, "f1": aux[:, 0], "f2": aux[:, 1],
        "df1": daux[:, 0], "df2": daux[:, 1],
    }
    unknown = [n for n in state_names if n not in columns]
    if unknown:
        from ioext_pin.errors import ConfigError
        raise ConfigError(f"a flight log has no state(s) {', '.join(unknown)}")
    return np.column_stack([columns[n] for n in state_names])


@dataclass(frozen=True)
class FlightConditioning:
    """Γ along a flight and the envelope membership.

    Attributes
    ----------
    t : (N,) s. sigma_min, cond : (N,) smallest singular value and condition number of Γ (NaN
    where Γ is undefined: f3 = 0, cos(phi) = 0, cos(theta) = 0). inside : (N,) every state Γ
    depends on (attitude, thrusts: not position or velocity) within the envelope.
    outside_states : state name -> fraction of samples outside its range (every state).
    """

    t: np.ndarray
    sigma_min: np.ndarray
    cond: np.ndarray
    inside: np.ndarray
    outside_states: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no NaN: undefined samples are counted, statistics are over the
        defined ones, None when there are none)."""
        ok = np.isfinite(self.sigma_min) & np.isfinite(self.cond)

        def stat(a: np.ndarray, f) -> float | None:
            return float(f(a[ok])) if ok.any() else None
        return {"samples": int(len(self.t)), "undefined_samples": int((~ok).sum()),
                "sigma_min": {"min": stat(self.sigma_min, np.min),
                              "median": stat(self.sigma_min, np.median)},
                "cond": {"median": stat(self.cond, np.median), "max": stat(self.cond, np.max)},
                "inside_envelope_fraction": float(self.inside.mean()),
                "outside_states": self.outside_states}


def flight_conditioning(problem: IOExtProblem, envelope: Envelope, t: np.ndarray,
                        X: np.ndarray) -> FlightConditioning:
    """Γ's singular values at every state ``X`` (N, n) and the membership in ``envelope``
    (:class:`ioext_pin.engine.envelope.Envelope`) of ``problem``."""
    G = np.asarray(problem.Gamma_fn.map(len(X))(X.T)).T.reshape(len(X), problem.p, problem.p)
    G = np.transpose(G, (0, 2, 1))                      # column-major blocks -> row-major
    finite = np.isfinite(G).all(axis=(1, 2))
    sv = np.full((len(X), problem.p), np.nan)
    sv[finite] = np.linalg.svd(G[finite], compute_uv=False)
    with np.errstate(divide="ignore", invalid="ignore"):
        cond = np.where(sv[:, -1] > 0, sv[:, 0] / sv[:, -1], np.inf)
    cond[~finite] = np.nan
    lo, hi = envelope.bounds(problem)
    out = (X < lo) | (X > hi)
    # the envelope is where Condition 2 is claimed: a position or velocity outside its box
    # cannot change Γ, so only the states Γ depends on (its expression graph) count
    from ioext_pin.engine.proof import depends_on

    used = depends_on(problem.Gamma_fn)
    return FlightConditioning(t, sv[:, -1], cond, np.asarray(~out[:, used].any(axis=1)),
                              {n: float(out[:, i].mean()) for i, n in
                               enumerate(problem.state_names) if out[:, i].any()})


@dataclass(frozen=True)
class LogReference:
    """Desired velocity and yaw from a log, with derivatives, for the simulator.

    ``slots`` (N, 15) at ``t`` (N,): ``[vx^(0..3), vy^(0..3), vz^(0..3), psi^(0..2)]`` (world
    ENU, rad), i.e. the layout of the internal controller's reference slots and of a Quad-IO
    ``yd`` with its derivatives. :meth:`at` interpolates them linearly at any times.
    """

    t: np.ndarray
    slots: np.ndarray

    def at(self, times: np.ndarray) -> np.ndarray:
        """(M, 15) slots at ``times`` (s, clamped to the logged interval)."""
        times = np.clip(np.atleast_1d(np.asarray(times, float)), self.t[0], self.t[-1])
        return np.column_stack([np.interp(times, self.t, self.slots[:, j]) for j in range(15)])


def log_reference(record: FlightRecord,
                  cutoff_hz: float = REFERENCE_CUTOFF_HZ) -> LogReference:
    """The logged ``trajectory_setpoint`` velocity and yaw as a :class:`LogReference`:
    derivatives by smoothing splines (half-power ``cutoff_hz``, Hz), yaw unwrapped; time
    starts at 0 at the segment's first sample.

    For ``simulate`` (``reference.kind = "log"``): the desired output ``yd = [v, psi, 0, 0]``
    and its derivatives are ``slots`` (velocity orders 0..3, yaw orders 0..2); roll and pitch
    references are zero (the paper's choice for Quad-IO); the plain Quad takes the same slots as
    its internal controller's references.
    """
    from ioext_pin.errors import FlightLogError

    if record.velocity_setpoint is None or record.yaw_setpoint is None:
        raise FlightLogError(f"{record.source}: no velocity / yaw set-points "
                             "(trajectory_setpoint) to use as a reference")
    t = record.t
    slots = np.column_stack(
        [spline_derivatives(t, record.velocity_setpoint[:, i], 3, cutoff_hz) for i in range(3)]
        + [spline_derivatives(t, np.unwrap(record.yaw_setpoint), 2, cutoff_hz)])
    return LogReference(t - t[0], slots)

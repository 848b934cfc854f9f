"""Identification with PX4's controller inside: the log's parameters build the controller, the
flight fits what they leave open (``ioext identify FILE --internal px4``).

1. **Replay** (how well the parameters explain the logged set-points):
   :class:`~ioext_pin.px4.loop.Px4Loop` with the log's parameters
   (:func:`~ioext_pin.flightlog.px4_log.px4_parameters_from_ulog`) and the platform's legacy
   rotors is driven by the logged states (velocity, attitude, body rates) and set-points (the
   reference slots of :func:`~ioext_pin.flightlog.identify.identification_data`: velocity,
   acceleration, yaw, yaw rate) at the log's sample times (each loop at the first sample at or
   after its tick); its commanded collective thrust (N) and torque (N m) are compared with the
   logged set-points. The replay's integrators and filters start empty: the first
   :data:`WARMUP_S` seconds are not scored. Per channel: the least-squares scale ``s`` of the
   replay onto the log (``s != 1``: the log's set-point normalization differs from PX4's
   allocator on this platform, or the thrust model), the RMS residual and ``R^2 = 1 - SS_res /
   SS_tot`` of ``s * replay``. The parameters *explain* the log when every ``R^2 >= r2_threshold``.
2. **Rigid body** (what the parameters leave open): the mass from ``m (a + g e_z) = f3 R e_z``
   (``a`` the spline derivative of the logged velocity) by least squares, the hover thrust
   ``m g / F`` (``F`` the collective thrust of a normalized set-point of 1) that MPC_THR_HOVER
   should be, and a diagonal inertia from ``J dw + w x J w = tau`` (linear in ``Jxx, Jyy, Jzz``;
   ``dw`` the spline derivative of the body rates), with standard errors
   ``sqrt(diag(s^2 (A^T A)^-1))`` (white-residual assumption: optimistic with coloured noise).
   The inertia is biased in closed loop: a torque disturbance the log does not carry
   (actuation noise, wind) drives ``dw`` while the logged command opposes it, so ``J`` comes out
   low (Scenario 1 with the paper's noise: 0.011-0.020 against 0.0207 kg m^2, Jzz worst); and
   the log samples the rate loop's held torques below their rate (250 Hz vs 400 Hz), which
   also distorts ``dw`` on a quiet flight. Treat it as an order of magnitude; the mass and the
   hover thrust (a slow, well-excited balance) come out to 0.1 %.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ioext_pin.errors import FlightLogError
from ioext_pin.flightlog.derivatives import DEFAULT_CUTOFF_HZ, spline_derivatives
from ioext_pin.flightlog.identify import R2_THRESHOLD, IdentificationData
from ioext_pin.flightlog.px4_log import LoggedPx4
from ioext_pin.px4.loop import Airframe, Px4Loop, rpy_matrix

if TYPE_CHECKING:
    from ioext_pin.platforms.model import Platform

__all__ = ["CHANNELS", "WARMUP_S", "Px4Identification", "px4_identify", "px4_replay"]

CHANNELS = ("thrust", "tau_x", "tau_y", "tau_z")
WARMUP_S = 2.0
SLOTS = (0, 4, 8, 12)


def px4_replay(data: IdentificationData, logged: LoggedPx4, platform: Platform,
               motor_time_constant: float = 0.02) -> np.ndarray:
    """``(N, 4)``: PX4's commanded ``[f3 (N), tau (3, N m, FLU)]`` at every sample of ``data``
    (module docstring, step 1)."""
    loop = Px4Loop(logged.parameters, Airframe.from_platform(platform), SLOTS,
                   motor_time_constant)
    out = np.empty((len(data.t), 4))
    x = np.zeros(14)
    t0 = float(data.t[0])
    for k in range(len(data.t)):
        x[:] = data.x1[k]
        loop.step(float(data.t[k]) - t0, x, data.refs[k])
        f3, tau = loop.command()
        out[k, 0], out[k, 1:] = f3, tau
    return out


def _scaled_fit(logged: np.ndarray, replay: np.ndarray) -> dict[str, float]:
    den = float(replay @ replay)
    scale = float(logged @ replay) / den if den > 0 else math.nan
    residual = logged - scale * replay
    ss_tot = float(((logged - logged.mean()) ** 2).sum())
    r2 = 1.0 - float(residual @ residual) / ss_tot if ss_tot > 0 else math.nan
    return {"scale": scale, "rms": float(np.sqrt(np.mean(residual ** 2))), "r2": r2}


def _lstsq(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    dof = max(len(b) - A.shape[1], 1)
    s2 = float(((b - A @ sol) ** 2).sum()) / dof
    cov = s2 * np.linalg.pinv(A.T @ A)
    return sol, np.sqrt(np.maximum(np.diag(cov), 0.0))


@dataclass(frozen=True)
class Px4Identification:
    """PX4's controller from a log and the rigid body it flew.

    Attributes
    ----------
    logged : the parameters (:class:`~ioext_pin.flightlog.px4_log.LoggedPx4`).
    fit : per channel (:data:`CHANNELS`) ``{"scale", "rms", "r2"}`` (N, N m).
    explains : every channel's R^2 >= the threshold.
    mass, mass_std : kg. hover_thrust : normalized (what MPC_THR_HOVER should be).
    inertia, inertia_std : ``Jxx, Jyy, Jzz`` (kg m^2).
    samples : scored samples. message : one line.
    """

    logged: LoggedPx4
    fit: dict[str, dict[str, float]]
    explains: bool
    mass: float
    mass_std: float
    hover_thrust: float
    inertia: tuple[float, float, float]
    inertia_std: tuple[float, float, float]
    samples: int
    message: str
    derived: tuple[str, ...] = field(default_factory=tuple)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {"internal": self.logged.to_dict(), "fit": self.fit, "explains": self.explains,
                "mass": {"value": self.mass, "std": self.mass_std},
                "hover_thrust": {"value": self.hover_thrust,
                                 "logged_MPC_THR_HOVER":
                                     self.logged.parameters.get("MPC_THR_HOVER")},
                "inertia": {n: {"value": v, "std": s} for n, v, s in
                            zip(("Jxx", "Jyy", "Jzz"), self.inertia, self.inertia_std)},
                "samples": self.samples, "warmup_s": WARMUP_S, "message": self.message,
                "derived": list(self.derived)}


def px4_identify(data: IdentificationData, logged: LoggedPx4, platform: Platform, *,
                 thrust_full_scale: float, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                 r2_threshold: float = R2_THRESHOLD) -> tuple[Px4Identification, np.ndarray]:
    """The identification (module docstring) and the replay ``(N, 4)``. ``data.v1[:, 1:]`` are
    the logged torques (N m), ``data.x1[:, 12]`` the logged collective thrust (N);
    ``thrust_full_scale`` (N) the thrust of a normalized set-point of 1."""
    t = data.t
    scored = t >= t[0] + WARMUP_S
    if int(scored.sum()) < 10:
        raise FlightLogError(f"the segment is {t[-1] - t[0]:.2f} s long: PX4's replay needs "
                             f"more than its {WARMUP_S:g} s warm-up")
    replay = px4_replay(data, logged, platform)
    measured = np.column_stack([data.x1[:, 12], data.v1[:, 1:]])
    fit = {c: _scaled_fit(measured[scored, i], replay[scored, i])
           for i, c in enumerate(CHANNELS)}
    bad = [c for c in CHANNELS if not fit[c]["r2"] >= r2_threshold]
    g = float(platform.gravity)
    acc = np.column_stack([spline_derivatives(t, data.x1[:, 3 + i], 1, cutoff_hz)[:, 1]
                           for i in range(3)])
    dw = np.column_stack([spline_derivatives(t, data.x1[:, 9 + i], 1, cutoff_hz)[:, 1]
                          for i in range(3)])
    b3 = np.array([rpy_matrix(*map(float, r))[:, 2] for r in data.x1[:, 6:9]])
    w = acc + np.array([0.0, 0.0, g])
    (mass,), (mass_std,) = _lstsq(w[scored].reshape(-1, 1),
                                  (data.x1[scored, 12:13] * b3[scored]).reshape(-1))
    om = data.x1[scored, 9:12]
    d = dw[scored]
    wx, wy, wz = om[:, 0], om[:, 1], om[:, 2]
    A = np.vstack([np.column_stack([d[:, 0], -wy * wz, wy * wz]),
                   np.column_stack([wx * wz, d[:, 1], -wx * wz]),
                   np.column_stack([-wx * wy, wx * wy, d[:, 2]])])
    J, J_std = _lstsq(A, data.v1[scored, 1:].T.reshape(-1))
    message = ("the log's PX4 parameters explain the logged set-points" if not bad else
               f"the log's PX4 parameters do not explain {', '.join(bad)} (R^2 < "
               f"{r2_threshold:g})")
    return Px4Identification(
        logged, fit, not bad, float(mass), float(mass_std), float(mass * g / thrust_full_scale),
        (float(J[0]), float(J[1]), float(J[2])),
        (float(J_std[0]), float(J_std[1]), float(J_std[2])), int(scored.sum()), message,
        data.derived), replay

"""Reference vectors of the PX4 adapter: PX4's estimates logged on a simulated PX4 flight, and
the Python adapter's outputs on them.

:func:`px4_flight` flies a scenario with PX4's controller as the internal controller
(``[internal] kind = "px4"``, :mod:`ioext_pin.px4`; the bundled reference feeds PX4's velocity
and yaw set-points, ``controller = "quad"``) and logs at the offboard rate what PX4 would
publish: position, velocity (NED), attitude quaternion (FRD to NED), body rate (FRD), the
thrust set-point held at that sample (normalised: the commanded collective thrust over the
airframe's thrust per unit command), the auxiliary rotors' thrusts and rates, and the true motor
state ``f3, df3`` (for the motor model's test). The commanded thrust is recovered from the
recorded ``d2f3`` exactly: ``f3_c = f3 + (d2f3 + 2 w df3) / w^2``.

File format (``px4_vectors.bin``, read by ``ioext_px4_test.c``): little-endian binary64;
magic ``IOEXTP01``, then 6 doubles ``[1.0, n_records, n_est, n_yd, n_aux, n_x]``, then records
``t, dt, estimate (n_est), yd (n_yd), status, setpoint (14), aux_thrust (n_aux),
aux_rate (n_aux), f3, df3, x (n_x), f3_true, df3_true`` (``*_true``: the simulated motor).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ioext_pin.errors import SimulationError
from ioext_pin.export.outer_loop import OuterLoop
from ioext_pin.export.px4_adapter import (
    N_SETPOINT,
    MotorModel,
    Px4Adapter,
    estimate_width,
    platform_of,
)
from ioext_pin.export.vectors import flight_replay
from ioext_pin.outputs import atomic_target
from ioext_pin.px4.loop import ENU_TO_NED, FLU_TO_FRD, Airframe, ned_attitude
from ioext_pin.px4.stages import mix_matrix

if TYPE_CHECKING:
    from ioext_pin.sim.result import SimResult

__all__ = ["Px4Flight", "px4_flight", "estimates_of", "thrust_per_command", "Px4Vectors",
           "px4_vectors", "write_px4_vectors", "MAGIC", "OFFBOARD_HZ"]

MAGIC = b"IOEXTP01"
#: rate of the logged estimates and of the adapter's steps (Hz)
OFFBOARD_HZ = 250.0


def thrust_per_command(airframe: Airframe) -> float:
    """Collective thrust (N) per unit normalised thrust set-point of PX4's allocation onto
    ``airframe`` (its thrust column, unsaturated)."""
    mix, _ = mix_matrix(airframe.effectiveness)
    return float(airframe.wrench_rows[0] @ (-mix[:, 5] * airframe.thrust_max))


@dataclass(frozen=True)
class Px4Flight:
    """A logged PX4 flight at :data:`OFFBOARD_HZ`.

    Attributes
    ----------
    t : (N,) s. estimate : (N, n_est) flat estimates (:func:`estimate_width`). yd : (N, n_yd)
    the law's desired slots. motor : (N, 2) simulated ``f3, df3``. source : what it is.
    """

    t: np.ndarray
    estimate: np.ndarray
    yd: np.ndarray
    motor: np.ndarray
    source: str


def estimates_of(run: SimResult, aux: list[str], scale: float, time_constant: float,
                 rows: np.ndarray) -> np.ndarray:
    """The flat PX4 estimates (:func:`estimate_width`) of ``run``'s samples ``rows`` (module
    docstring): NED position and velocity, the FRD-to-NED quaternion, the FRD rate, the thrust
    set-point ``-f3_c / scale`` (``scale`` N per unit; ``f3_c`` recovered from the recorded
    ``d2f3`` through the motor model of time constant ``time_constant`` s), the auxiliary
    rotors ``aux`` (``f1, ...``) and their rates."""
    if run.v1 is None:
        raise SimulationError("the PX4 run recorded no internal command")
    names = run.state_names
    x = run.x[rows]

    def cols(*keys: str) -> np.ndarray:
        return x[:, [names.index(k) for k in keys]]

    w = 1.0 / time_constant
    f3, df3 = cols("f3", "df3").T
    f3_c = f3 + (run.v1[rows, 0] + 2.0 * w * df3) / (w * w)
    estimate = np.column_stack([
        cols("px", "py", "pz") @ ENU_TO_NED.T, cols("vx", "vy", "vz") @ ENU_TO_NED.T,
        np.array([ned_attitude(r) for r in cols("phi", "theta", "psi")]),
        cols("wx", "wy", "wz") @ FLU_TO_FRD.T, -f3_c / scale,
        cols(*aux), cols(*("d" + a for a in aux))])
    assert estimate.shape[1] == estimate_width(len(aux))
    return estimate


def px4_flight(law: OuterLoop, scenario: str, duration: float | None, hover_thrust: float,
               time_constant: float) -> Px4Flight:
    """Fly ``scenario`` with PX4 inside (``MPC_THR_HOVER = hover_thrust``, motor time constant
    ``time_constant`` s) and log it (module docstring)."""
    overrides = ["controller=quad", 'internal.kind="px4"',
                 f"internal.parameters.MPC_THR_HOVER={hover_thrust!r}",
                 f"internal.motor_time_constant={time_constant!r}"]
    replay, run = flight_replay(law, scenario, overrides
                                + ([f"duration={duration}"] if duration else []))
    aux = [n[2:] for n in law.problem.input_names[law.problem.p1:]]
    every = max(1, int(round(1.0 / (OFFBOARD_HZ * float(replay.dt[0])))))
    rows = np.arange(0, len(run.t), every)
    estimate = estimates_of(run, aux, thrust_per_command(Airframe.from_platform(
        platform_of(law))), time_constant, rows)
    col = {n: run.x[:, run.state_names.index(n)] for n in ("f3", "df3")}
    return Px4Flight(run.t[rows].copy(), estimate, replay.yd[rows].copy(),
                     np.column_stack([col["f3"][rows], col["df3"][rows]]),
                     f"{replay.source} with PX4 inside, logged at {OFFBOARD_HZ:g} Hz")


@dataclass(frozen=True)
class Px4Vectors:
    """Inputs and the Python adapter's outputs, one row per step (probes included).

    Attributes
    ----------
    t, dt : (N,). estimate : (N, n_est). yd : (N, n_yd). status : (N,). setpoint : (N, 14).
    aux_thrust, aux_rate : (N, k). thrust : (N, 2) the estimate ``f3, df3``. x : (N, n_x).
    motor : (N, 2) simulated ``f3, df3`` (NaN on probes). source : the flight.
    """

    t: np.ndarray
    dt: np.ndarray
    estimate: np.ndarray
    yd: np.ndarray
    status: np.ndarray
    setpoint: np.ndarray
    aux_thrust: np.ndarray
    aux_rate: np.ndarray
    thrust: np.ndarray
    x: np.ndarray
    motor: np.ndarray
    source: str


def _with_probes(flight: Px4Flight) -> list[tuple[float, float, np.ndarray, np.ndarray,
                                                  np.ndarray]]:
    """Rows ``(t, dt, estimate, yd, motor)``; after step N/2: a NaN quaternion, a negative dt,
    a time before the previous step (each must leave the adapter's state as it was)."""
    dt = 1.0 / OFFBOARD_HZ
    nan2 = np.full(2, math.nan)
    rows = []
    half = len(flight.t) // 2
    for k in range(len(flight.t)):
        rows.append((float(flight.t[k]), dt, flight.estimate[k], flight.yd[k], flight.motor[k]))
        if k == half:
            bad = flight.estimate[k].copy()
            bad[6] = math.nan
            t = float(flight.t[k])
            rows += [(t, dt, bad, flight.yd[k], nan2), (t, -dt, flight.estimate[k],
                                                        flight.yd[k], nan2),
                     (t - dt, dt, flight.estimate[k], flight.yd[k], nan2)]
    return rows


def px4_vectors(law: OuterLoop, motor: MotorModel, flight: Px4Flight) -> Px4Vectors:
    """The Python adapter over ``flight`` with probes (:func:`_with_probes`)."""
    adapter = Px4Adapter(law, motor)
    rows = _with_probes(flight)
    steps = [adapter.step(t, e, yd, dt) for t, dt, e, yd, _ in rows]
    if not any(s.status == 0 for s in steps):
        raise SimulationError(f"{flight.source}: no valid step of the adapter")
    t, dt, est, yd, true = (np.array(c) for c in zip(*rows))
    return Px4Vectors(
        t, dt, est, yd, np.array([int(s.status) for s in steps]),
        np.array([s.setpoint for s in steps]), np.array([s.aux_thrust for s in steps]),
        np.array([s.aux_rate for s in steps]), np.array([[s.f3, s.df3] for s in steps]),
        np.array([s.x for s in steps]), true, flight.source)


def write_px4_vectors(path: Path, v: Px4Vectors) -> None:
    """Write ``v`` in the format of the module docstring."""
    n = len(v.t)
    records = np.column_stack([v.t, v.dt, v.estimate, v.yd, v.status.astype(float), v.setpoint,
                               v.aux_thrust.reshape(n, -1), v.aux_rate.reshape(n, -1),
                               v.thrust, v.x, v.motor])
    assert v.setpoint.shape[1] == N_SETPOINT
    header = np.array([1.0, n, v.estimate.shape[1], v.yd.shape[1], v.aux_thrust.shape[1],
                       v.x.shape[1]])
    with atomic_target(path) as tmp, open(tmp, "wb") as fh:
        fh.write(MAGIC)
        fh.write(header.astype("<f8").tobytes())
        fh.write(np.ascontiguousarray(records, dtype="<f8").tobytes())

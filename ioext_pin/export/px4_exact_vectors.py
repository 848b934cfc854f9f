"""Reference vectors of the exact PX4 loop: flights of ``controller = "quad-io-px4"`` over the
simulated PX4, logged as PX4 publishes them, and the Python loop's outputs on them.

:func:`exact_flights` flies each scenario with the exact outer loop over PX4's controller
(:mod:`ioext_pin.sim.px4_outer`: the loop's own period and poles, PX4 inside with the given
parameters) and logs at every tick of the loop what PX4 would publish (the flat estimates of
:func:`~ioext_pin.export.px4_vectors.estimates_of`), the loop's desired slots and the simulated
motor. :func:`exact_vectors` replays the logs through :class:`~ioext_pin.export.px4_exact.
ExactPx4Adapter` (the loop :class:`~ioext_pin.px4.outer_loop.Px4OuterLoop` itself, fresh per
flight), with probe steps inserted in the first flight after its middle tick: a NaN quaternion,
a NaN desired slot, a negative ``dt``, a ``dt`` of three periods, a time before the previous
step, an attitude pitched 90 deg (Γ singular at the mirror: the Z-Y-X chart's singularity); each
must leave the loop as it was.

File format (``px4_vectors.bin``, read by the exact loop's ``ioext_px4_test.c``): little-endian
binary64; magic ``IOEXTX01``, then 7 doubles ``[1.0, n_records, n_est, n_yd, n_aux, n_mirror,
n_u]``, then records ``t, dt, estimate (n_est), yd (n_yd), status, setpoint (14), aux_thrust
(k), aux_rate (k), d2f (k), u (n_u), f3, df3, mirror (n_mirror), f3_true, df3_true``; a record
with ``t`` NaN starts a flight (a fresh context).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ioext_pin.errors import SimulationError
from ioext_pin.export.controller import Status
from ioext_pin.export.outer_loop import DEFAULT_MAX_CONDITION
from ioext_pin.export.px4_adapter import N_SETPOINT, MotorModel
from ioext_pin.export.px4_exact import ExactLoop, ExactPx4Adapter, exact_loop
from ioext_pin.export.px4_vectors import estimates_of
from ioext_pin.outputs import atomic_target

__all__ = ["ExactFlight", "exact_flights", "ExactVectors", "exact_vectors",
           "write_exact_vectors", "MAGIC"]

MAGIC = b"IOEXTX01"


@dataclass(frozen=True)
class ExactFlight:
    """One flight of the exact loop logged at its ticks.

    Attributes
    ----------
    t : (N,) s. estimate : (N, n_est). yd : (N, n_yd). motor : (N, 2) simulated ``f3, df3``.
    u : (N, m) the flight's own loop input at each tick (the check that the replay is it).
    source : what it is.
    """

    t: np.ndarray
    estimate: np.ndarray
    yd: np.ndarray
    motor: np.ndarray
    u: np.ndarray
    source: str


def exact_flights(scenarios: list[tuple[str, float | None]], overrides: list[str],
                  scale: float, time_constant: float,
                  max_condition: float = DEFAULT_MAX_CONDITION
                  ) -> tuple[list[ExactFlight], ExactLoop]:
    """Fly each ``(scenario, duration)`` (None: as shipped) with ``controller = "quad-io-px4"``
    and ``overrides`` (``[internal]`` PX4 settings, the platform, ``[px4_outer]`` keys), the
    C's ``max_condition``; the thrust set-point is ``-f3_c / scale``. Returns the logs and the
    exact loop of the first flight's composite with its ``[px4_outer]`` settings (poles, rate,
    substeps); every flight must have the same loop (ConfigError otherwise)."""
    from ioext_pin.errors import ConfigError
    from ioext_pin.sim import build_controller, load_scenario, simulate
    from ioext_pin.sim.setup import resolve

    flights: list[ExactFlight] = []
    loop: ExactLoop | None = None
    for scenario, duration in scenarios:
        setup = resolve(load_scenario(scenario, ["controller=quad-io-px4", *overrides]
                                      + ([f"duration={duration}"] if duration else [])))
        controller = build_controller("quad-io-px4", setup)
        settings, dt = controller.settings, setup.scenario.dt
        ticks = settings.ticks(dt)
        composite = controller.composite()
        if loop is None:
            loop = exact_loop(composite, ticks * dt, settings.pole, settings.substeps,
                              max_condition)
        elif (composite.description != loop.composite.description
              or (settings.pole, settings.substeps) != (loop.pole, loop.substeps)
              or not math.isclose(ticks * dt, loop.period, rel_tol=1e-12)):
            raise ConfigError(f"{scenario}: its exact loop is not the first scenario's")
        run = simulate(setup)
        rows = np.arange(0, len(run.t) - 1, ticks)      # the last sample has no step
        if len(rows) < 2:
            raise SimulationError(f"{scenario}: the exact PX4 loop stopped at once ({run.status})")
        aux = list(composite.aux_channel_names)
        desired = controller.desired_slots_function()
        yd = np.array([np.asarray(desired(run.t[r], run.x[r], run.contact_force[r],
                                          np.zeros(0))[0], float).ravel() for r in rows])
        motor = run.x[rows][:, [run.state_names.index(n) for n in ("f3", "df3")]]
        flights.append(ExactFlight(
            run.t[rows].copy(), estimates_of(run, aux, scale, time_constant, rows), yd, motor,
            run.u[rows].copy(), f"{setup.name} with quad-io-px4 over PX4, {run.t[-1]:.3f} s, "
                                f"{run.status}, logged at {settings.rate_hz:g} Hz"))
    assert loop is not None
    return flights, loop


@dataclass(frozen=True)
class ExactVectors:
    """Inputs and the Python loop's outputs, one row per step (flight starts and probes
    included; module docstring).

    Attributes
    ----------
    records : (N, width) the file's records. flight_deviation : the largest deviation of the
    replay's ``u`` from the flights' own, relative to its size (the replay is the flight's
    loop). limits_inactive : share of the valid steps where PX4's limits are inactive at the
    mirror. n_valid : valid steps. status : (N,) per record (-1 on flight starts).
    source : the flights.
    """

    records: np.ndarray
    flight_deviation: float
    limits_inactive: float
    n_valid: int
    status: np.ndarray
    header: np.ndarray
    source: str


def _probes(flight: ExactFlight, k: int, period: float) -> list[tuple[float, float, np.ndarray,
                                                                       np.ndarray]]:
    """The probe rows after tick ``k`` (module docstring)."""
    t, e, yd = float(flight.t[k]), flight.estimate[k], flight.yd[k]
    bad_q, bad_yd, pitched = e.copy(), yd.copy(), e.copy()
    bad_q[6] = math.nan
    bad_yd[0] = math.nan
    pitched[6:10] = [math.sqrt(0.5), 0.0, math.sqrt(0.5), 0.0]
    return [(t, period, bad_q, yd), (t, period, e, bad_yd), (t, -period, e, yd),
            (t, 3.0 * period, e, yd), (t - period, period, e, yd), (t, period, pitched, yd)]


def exact_vectors(loop: ExactLoop, motor: MotorModel, flights: list[ExactFlight]
                  ) -> ExactVectors:
    """Replay ``flights`` through a fresh :class:`ExactPx4Adapter` each (module docstring)."""
    adapter = ExactPx4Adapter(loop, motor)
    c = loop.composite
    k, n_est, n_yd = loop.n_aux, flights[0].estimate.shape[1], flights[0].yd.shape[1]
    width = 2 + n_est + n_yd + 1 + N_SETPOINT + 3 * k + c.m + 2 + c.n + 2
    rows: list[np.ndarray] = []
    status: list[int] = []
    deviation, inside, valid = 0.0, 0, 0
    for i, flight in enumerate(flights):
        start = np.zeros(width)
        start[0] = math.nan
        rows.append(start)
        status.append(-1)
        adapter.reset()
        steps = [(float(flight.t[j]), loop.period, flight.estimate[j], flight.yd[j],
                  flight.motor[j], j) for j in range(len(flight.t))]
        if i == 0:
            half = len(steps) // 2
            nan2 = np.full(2, math.nan)
            steps[half + 1:half + 1] = [(*p, nan2, -1) for p in _probes(flight, half,
                                                                        loop.period)]
        for t, dt, e, yd, true, j in steps:
            s = adapter.step(t, e, yd, dt)
            if s.status == Status.OK and j >= 0:
                ref = flight.u[j]
                deviation = max(deviation, float(np.abs(s.u - ref).max()
                                                 / max(np.abs(ref).max(), 1e-300)))
                valid += 1
                inside += int(s.limits_inactive)
            rows.append(np.concatenate([[t, dt], e, yd, [float(s.status)], s.setpoint,
                                        s.aux_thrust, s.aux_rate, s.d2f, s.u, [s.f3, s.df3],
                                        s.mirror, true]))
            status.append(int(s.status))
    if not valid:
        raise SimulationError("no valid step of the exact PX4 loop on the flights")
    header = np.array([1.0, len(rows), n_est, n_yd, k, c.n, c.m])
    return ExactVectors(np.array(rows), deviation, inside / valid, valid, np.array(status),
                        header, "; ".join(f.source for f in flights))


def write_exact_vectors(path: Path, v: ExactVectors) -> None:
    """Write ``v`` in the format of the module docstring."""
    with atomic_target(path) as tmp, open(tmp, "wb") as fh:
        fh.write(MAGIC)
        fh.write(v.header.astype("<f8").tobytes())
        fh.write(np.ascontiguousarray(v.records, dtype="<f8").tobytes())


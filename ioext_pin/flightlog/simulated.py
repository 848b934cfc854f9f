"""Simulated runs as PX4 flight logs (``ioext simulate ... --ulog``).

:func:`run_record` turns a :class:`~ioext_pin.sim.result.SimResult` into a
:class:`~ioext_pin.flightlog.record.FlightRecord` with everything the simulator records: the
internal controller's output ``v1 = [d2f3, tau]`` (thrust acceleration N/s^2, body torque N m)
as the thrust-acceleration and torque set-points, and the reference slots it received (after
the assignment and the perturbation) as the ``ioext_internal_controller`` topic;
:func:`write_run_ulog` writes it with :func:`~ioext_pin.flightlog.ulog_io.write_ulog`.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from ioext_pin.errors import ConfigError
from ioext_pin.flightlog.record import REFERENCE_SLOTS, FlightRecord
from ioext_pin.flightlog.ulog_io import write_ulog

if TYPE_CHECKING:
    from ioext_pin.platforms.model import Platform
    from ioext_pin.sim.result import SimResult

__all__ = ["run_record", "write_run_ulog"]


def run_record(result: SimResult, platform: Platform) -> FlightRecord:
    """The run as a flight record (module docstring); ``platform`` gives PX4's scales (the
    controllers' model platform)."""
    if result.v1 is None or result.internal_reference is None:
        raise ConfigError("this run file has no internal-controller records (written before "
                          "they existed): simulate it again to log it")
    if result.v1.shape[1] != 4 or result.internal_reference.shape[1] != REFERENCE_SLOTS:
        raise ConfigError(f"a PX4 log needs the quadrotor internal controller (v1 = [d2f3, tau], "
                          f"{REFERENCE_SLOTS} reference slots), the run has "
                          f"{result.v1.shape[1]} and {result.internal_reference.shape[1]}")
    return FlightRecord.from_sim_result(result, platform, torque=result.v1[:, 1:4],
                                        thrust_acceleration=result.v1[:, 0],
                                        internal_reference=result.internal_reference)


def write_run_ulog(result: SimResult, platform: Platform, path: str | Path,
                   profile: str = "default",
                   parameters: Mapping[str, float] | None = None) -> Path:
    """Write the run as a ``.ulg`` (``profile``: ``"default"`` PX4 rates or ``"sysid"``;
    ``parameters``: PX4 parameters to store, e.g. the flying PX4 controller's)."""
    return write_ulog(run_record(result, platform), path, profile=profile,
                      parameters=parameters)

"""PX4's controller from a log: the multicopter-controller parameters a ULog stored at boot.

:func:`px4_parameters_from_ulog` reads ``ULog.initial_parameters``
(:func:`~ioext_pin.flightlog.reader.ulog_parameters`) and keeps the names of
:data:`ioext_pin.px4.parameters.DEFAULTS`; a name the log does not carry (older firmware)
keeps PX4 v1.15.2's default and is listed. The result builds ``[internal] kind = "px4"`` with
``parameters = "FILE.ulg"``: importing this module registers the reader with
:data:`ioext_pin.sim.internal.ULOG_PARAMETERS` (the simulator does not import the flight-log
layer).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ioext_pin.errors import ConfigError, FlightLogError
from ioext_pin.px4.parameters import DEFAULTS, Px4Parameters
from ioext_pin.sim import internal

__all__ = ["LoggedPx4", "px4_parameters_from_ulog"]


@dataclass(frozen=True)
class LoggedPx4:
    """PX4's parameters as a log stored them.

    Attributes
    ----------
    parameters : the full set (log values, defaults where the log has none).
    missing : names the log does not carry. firmware : the log's firmware text.
    """

    parameters: Px4Parameters
    missing: tuple[str, ...]
    firmware: str

    def to_dict(self) -> dict[str, object]:
        """JSON-ready."""
        return dict(self.parameters.to_dict(), missing_from_log=list(self.missing),
                    log_firmware=self.firmware)


def px4_parameters_from_ulog(path: str | Path) -> LoggedPx4:
    """The PX4 controller parameters of the ULog ``path``; FlightLogError (one line) when the
    file cannot be read or its values cannot fly (a hover thrust outside the thrust range, ...).
    """
    from ioext_pin.flightlog.reader import ulog_parameters   # scipy: only when a log is read

    logged, firmware = ulog_parameters(path)
    found = {k: v for k, v in logged.items() if k in DEFAULTS}
    try:
        params = Px4Parameters.from_mapping(found, str(path), f"{path}", strict=False)
    except ConfigError as exc:
        raise FlightLogError(str(exc)) from None
    return LoggedPx4(params, tuple(k for k in DEFAULTS if k not in logged), firmware)


# ``[internal] kind = "px4"`` with ``parameters = "FILE.ulg"`` reads the log through this module
internal.ULOG_PARAMETERS = lambda path: px4_parameters_from_ulog(path).parameters

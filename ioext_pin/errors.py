"""Exception types: every user-facing failure is one line that names the problem.

The CLI turns an :class:`IOExtError` into ``ioext: error: <message>`` on stderr and exit code 2,
except a :class:`SingularityError`: a singular design is a verdict (``ioext: singular: ...``,
exit 1), the same on every command.
"""

from __future__ import annotations

import signal
from pathlib import Path

__all__ = [
    "IOExtError",
    "PlatformError",
    "ConfigError",
    "GainError",
    "SingularityError",
    "SimulationError",
    "FlightLogError",
    "EXIT_OK", "EXIT_NEGATIVE", "EXIT_BAD_INPUT", "EXIT_INTERNAL", "EXIT_INTERRUPTED",
    "EXIT_HANGUP", "EXIT_TERMINATED", "EXIT_BROKEN_PIPE",
]

#: Exit codes of every command (meanings: :data:`ioext_pin.cli.EXIT_CODES`): the same fact
#: has the same code everywhere (1: a verdict failed, 2: bad input, 3: a bug of the tool).
EXIT_OK = 0
EXIT_NEGATIVE = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3
EXIT_INTERRUPTED = 130
EXIT_HANGUP = 128 + signal.SIGHUP          # 129
EXIT_TERMINATED = 128 + signal.SIGTERM     # 143
EXIT_BROKEN_PIPE = 141          # 128 + SIGPIPE, what a shell reports for `yes | head -1`


class IOExtError(Exception):
    """Base class of all errors the tool reports to its users (bad input, failed preconditions)."""


class PlatformError(IOExtError):
    """A platform file or its URDF is missing, malformed or physically invalid."""

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class ConfigError(IOExtError):
    """An envelope, scenario or command-line setting is missing or out of range."""


class GainError(IOExtError):
    """Tracking or internal-controller gains do not give Hurwitz error dynamics."""


class SingularityError(IOExtError):
    """A decoupling matrix (Γ or the internal A) is singular where it must be inverted: a verdict
    on the design (exit 1), not bad input."""


class SimulationError(IOExtError):
    """A simulation could not be set up or its result file cannot be read."""


class FlightLogError(IOExtError):
    """A flight log cannot be used: unreadable, missing topics, no airborne multirotor segment."""

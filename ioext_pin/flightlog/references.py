"""Reference kinds from flight logs and for identification flights.

- :class:`LogReference` (``reference.kind = "log"``, ``reference.file = "FILE.ulg"``): the
  velocity and yaw set-points (``trajectory_setpoint``) of a PX4 log read by
  :func:`ioext_pin.flightlog.reader.read_ulog` (its longest airborne segment, time 0 at the
  segment's start) with smoothing-spline derivatives
  (:func:`ioext_pin.flightlog.trajectory.log_reference`, half-power ``cutoff`` Hz). Each slot
  ``v_i^(k)``, ``psi^(k)`` is the **linear interpolant** (``casadi.interpolant``, a CasADi
  expression of ``t``) of its sampled values: every slot is continuous (C0) and piecewise linear
  in ``t``; slot ``k + 1`` is the sampled derivative of slot ``k``, not the exact derivative of
  its interpolant (they agree at the log's samples). Before 0 and after the segment the slots are
  held at their end values. ``file`` is relative to the scenario file's folder (to the current
  folder when given with ``--set``).
- :class:`IdentReference` (``reference.kind = "ident"``): the multisine excitation of
  :func:`ioext_pin.flightlog.excitation.identification_excitation` (``duration`` s, ``seed``),
  written in CasADi with exact derivatives (AD of the same window x multisine).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import ClassVar

import casadi as ca
import numpy as np

from ioext_pin.errors import ConfigError, FlightLogError
from ioext_pin.sim.reference import Reference, ReferenceContext, derivative_slots

__all__ = ["LogReference", "IdentReference", "log_slots_function"]

_ORDERS = (3, 3, 3, 2)          # the log's slots: vx, vy, vz orders 0..3, psi 0..2


def _pad(slots: list[ca.SX], order: int) -> list[ca.SX]:
    """The first ``order + 1`` slots (zeros beyond what the source has)."""
    return (slots + [ca.SX(0.0)] * (order + 1))[:order + 1]


@lru_cache(maxsize=8)
def _log_slots(path: str, mtime: float, cutoff: float) -> tuple[np.ndarray, np.ndarray]:
    from ioext_pin.flightlog.reader import read_ulog
    from ioext_pin.flightlog.trajectory import log_reference
    from ioext_pin.platforms.model import bundled_platform, load_platform

    try:       # the set-points do not depend on the platform's scales: the bundled one reads
        log = read_ulog(path, load_platform(bundled_platform("quad_io")))
        ref = log_reference(log.record, cutoff)
    except FlightLogError as exc:
        raise ConfigError(f"reference.file: {exc}") from None
    return ref.t, ref.slots


def log_slots_function(path: str | Path, cutoff: float) -> ca.Function:
    """``t -> slots (15)``: the log's interpolated slots (module docstring)."""
    path = Path(path)
    t, slots = _log_slots(str(path), path.stat().st_mtime, float(cutoff))
    if len(t) < 2:
        raise ConfigError(f"reference.file {path}: fewer than 2 set-point samples")
    table = ca.interpolant("log_slots", "linear", [t], slots.ravel(order="C").tolist())
    ts = ca.SX.sym("t")
    clamped = ca.fmin(ca.fmax(ts, float(t[0])), float(t[-1]))
    return ca.Function("log_reference", [ts], [table(clamped)], ["t"], ["slots"])


@dataclass(frozen=True)
class LogReference(Reference):
    """A PX4 log's velocity and yaw set-points (module docstring); ``file`` (.ulg),
    ``cutoff`` (Hz, > 0) of the derivatives' smoothing splines."""

    kind: ClassVar[str] = "log"
    PATH_KEYS: ClassVar[tuple[str, ...]] = ("file",)

    file: str = ""
    cutoff: float = 5.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.file and not Path(self.file).is_file():
            raise ConfigError(f"reference.file not found: {self.file}")
        if not (math.isfinite(self.cutoff) and self.cutoff > 0.0):
            raise ConfigError(f"reference.cutoff must be > 0 Hz, got {self.cutoff}")
        if self.file:
            object.__setattr__(self, "file", str(Path(self.file).resolve()))

    def _slots(self, t: ca.SX) -> list[list[ca.SX]]:
        if not self.file:
            raise ConfigError('reference.kind = "log" needs reference.file = "FILE.ulg"')
        flat = log_slots_function(self.file, self.cutoff)(t)
        cuts = np.cumsum((0,) + tuple(r + 1 for r in _ORDERS))
        return [[flat[int(k)] for k in range(a, b)] for a, b in zip(cuts[:-1], cuts[1:])]

    def velocity_slots(self, ctx: ReferenceContext) -> tuple[list[list[ca.SX]], ca.SX]:
        rows = self._slots(ctx.t)
        return [_pad(rows[i], r) for i, r in enumerate(ctx.degrees)], ca.SX(0, 1)

    def yaw_slots(self, t: ca.SX, order: int) -> list[ca.SX]:
        return _pad(self._slots(t)[3], order)


@dataclass(frozen=True)
class IdentReference(Reference):
    """The identification flight's multisines (module docstring): ``duration`` (s, the fade
    out ends there: set it to the scenario's), ``seed``; ``yaw`` is ignored (the yaw is
    excited)."""

    kind: ClassVar[str] = "ident"

    duration: float = 60.0
    seed: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.seed < 0:
            raise ConfigError(f"reference.seed must be >= 0, got {self.seed}")
        self.excitation()                  # validates the duration

    def excitation(self):
        """The :class:`~ioext_pin.flightlog.excitation.Excitation` of this reference."""
        from ioext_pin.flightlog.excitation import identification_excitation

        return identification_excitation(self.duration, self.seed)

    def _output(self, j: int, t: ca.SX) -> ca.SX:
        """Output ``j`` (vx, vy, vz, psi) as an expression of ``t``: window x multisine."""
        from ioext_pin.flightlog.excitation import WINDOW

        e = self.excitation()

        def smooth(u: ca.SX) -> ca.SX:
            u = ca.fmin(ca.fmax(u, 0.0), 1.0)
            return sum((float(c) * u ** k for k, c in enumerate(WINDOW.coef) if c), ca.SX(0.0))

        up, down = t / e.ramp, (e.duration - t) / e.ramp
        window = ca.if_else(t < 0, 0, ca.if_else(t > e.duration, 0,
                            ca.if_else(up < 1, smooth(up), ca.if_else(down < 1, smooth(down), 1))))
        waves = sum(float(a) * ca.sin(2 * np.pi * float(f) * t + float(p))
                    for a, f, p in zip(e.amplitude[j], e.frequency[j], e.phase[j]))
        return window * waves

    def velocity_slots(self, ctx: ReferenceContext) -> tuple[list[list[ca.SX]], ca.SX]:
        return [derivative_slots(self._output(j, ctx.t), ctx.t, r)
                for j, r in enumerate(ctx.degrees)], ca.SX(0, 1)

    def yaw_slots(self, t: ca.SX, order: int) -> list[ca.SX]:
        return derivative_slots(self._output(3, t), t, order)

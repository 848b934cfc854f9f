"""Airborne segments of a PX4 log.

A time is *airborne multirotor* when

- ``vehicle_land_detected.landed`` is false (each message holds until the next), and
- ``vehicle_status.vehicle_type`` is 1 (rotary wing) when the log has ``vehicle_status`` (a VTOL
  in fixed-wing mode is not a multirotor);

without ``vehicle_land_detected`` the fallback is the height: airborne where ``-z`` of
``vehicle_local_position`` exceeds its minimum over the log by ``min_height`` (default 0.3 m).
Segments shorter than ``min_duration`` (default 2 s) are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Segment", "airborne_segments", "held", "MIN_DURATION", "MIN_HEIGHT"]

MIN_DURATION = 2.0
MIN_HEIGHT = 0.3


@dataclass(frozen=True)
class Segment:
    """An airborne interval ``[t0, t1]`` (s since boot)."""

    t0: float
    t1: float

    @property
    def duration(self) -> float:
        return self.t1 - self.t0

    def to_dict(self) -> dict[str, float]:
        return {"t0": self.t0, "t1": self.t1, "duration": self.duration}


def held(t_msg: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Zero-order hold of message ``values`` (sent at ``t_msg``) at times ``t``; before the
    first message, the first value."""
    i = np.searchsorted(t_msg, t, side="right") - 1
    return np.asarray(values)[np.clip(i, 0, len(values) - 1)]


def _intervals(t: np.ndarray, mask: np.ndarray) -> list[Segment]:
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(int), 0]))
    return [Segment(float(t[a]), float(t[b - 1])) for a, b in zip(edges[::2], edges[1::2])]


def airborne_segments(t: np.ndarray, *, landed: tuple[np.ndarray, np.ndarray] | None,
                      rotary_wing: tuple[np.ndarray, np.ndarray] | None,
                      height: np.ndarray, min_duration: float = MIN_DURATION,
                      min_height: float = MIN_HEIGHT) -> tuple[list[Segment], list[Segment]]:
    """``(kept, all)`` airborne segments on the time base ``t`` (s).

    ``landed`` and ``rotary_wing`` are ``(times, flags)`` of the messages (or None);
    ``height`` (N,) is ``-z`` NED on ``t`` (m), used only when ``landed`` is None.
    """
    if landed is not None:
        mask = ~held(landed[0], landed[1].astype(bool), t)
    else:
        mask = height - np.min(height) > min_height
    if rotary_wing is not None:
        mask &= held(rotary_wing[0], rotary_wing[1].astype(bool), t)
    found = _intervals(t, mask)
    return [s for s in found if s.duration >= min_duration], found

"""Rotors: a thrust along an axis at a point of the body, and the wrenches they make.

Frames: the body frame is the platform's root link frame; positions in m, thrusts in N.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Rotor", "TrimThrust", "ThrustDemand", "allocation_rank", "wrench_matrix", "frozen"]


def frozen(array: Any, shape: tuple[int, ...]) -> np.ndarray:
    """A read-only float copy of ``array`` with ``shape``."""
    out = np.array(array, dtype=float).reshape(shape)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class Rotor:
    """One rotor: a thrust ``f`` (N) along ``axis`` applied at ``position`` (body frame).

    ``spin`` is +1 for counter-clockwise rotation about ``axis``, -1 for clockwise; the rotor's
    reaction torque is ``-spin * drag_torque_per_thrust * f * axis`` (N m).
    """

    name: str
    frame: str
    role: str
    position: np.ndarray
    axis: np.ndarray
    spin: int
    drag_torque_per_thrust: float
    thrust_min: float
    thrust_max: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", frozen(self.position, (3,)))
        object.__setattr__(self, "axis", frozen(self.axis, (3,)))

    def wrench_per_thrust(self, about: np.ndarray | None = None) -> np.ndarray:
        """Body-frame wrench ``[force; torque about `about`]`` per newton of thrust (shape (6,))."""
        about = np.zeros(3) if about is None else np.asarray(about, dtype=float)
        torque = np.cross(self.position - about, self.axis)
        torque = torque - self.spin * self.drag_torque_per_thrust * self.axis
        return np.concatenate([self.axis, torque])


@dataclass(frozen=True)
class TrimThrust:
    """One rotor's thrust (N) at hover trim and its range ``[thrust_min, thrust_max]``."""

    name: str
    role: str
    thrust: float
    thrust_min: float
    thrust_max: float

    @property
    def within_limits(self) -> bool:
        return self.thrust_min <= self.thrust <= self.thrust_max

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "role": self.role, "thrust_N": self.thrust,
                "limits_N": [self.thrust_min, self.thrust_max],
                "within_limits": self.within_limits}


@dataclass(frozen=True)
class ThrustDemand:
    """The thrust range (N) a rotor must produce over an envelope, and its own range."""

    name: str
    role: str
    low: float
    high: float
    thrust_min: float
    thrust_max: float

    @property
    def within_limits(self) -> bool:
        return self.thrust_min <= self.low and self.high <= self.thrust_max

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "role": self.role, "demand_N": [self.low, self.high],
                "limits_N": [self.thrust_min, self.thrust_max],
                "within_limits": self.within_limits}


def allocation_rank(rotors: tuple[Rotor, ...], about: np.ndarray) -> int:
    """Rank of the ``[f_z, tau_x, tau_y, tau_z]`` allocation of ``rotors`` about ``about`` (<= 4).

    Rank 4 means the rotors produce collective thrust and roll, pitch and yaw torques
    independently (what the certified internal controller needs).
    """
    if not rotors:
        return 0
    return int(np.linalg.matrix_rank(wrench_matrix(rotors, about)[2:6]))



def wrench_matrix(rotors: tuple[Rotor, ...], about: np.ndarray) -> np.ndarray:
    """(6, n) body-frame ``[force; torque about `about`]`` per unit thrust of each rotor."""
    if not rotors:
        return np.zeros((6, 0))
    return np.column_stack([r.wrench_per_thrust(about) for r in rotors])


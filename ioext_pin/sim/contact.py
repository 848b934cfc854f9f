"""Contact with a flat wall: Hunt-Crossley normal force and regularised Coulomb friction.

The wall is the half-space ``n . p >= offset`` with unit normal ``n`` pointing from free space
INTO the wall (the bundled scenario: ``n = [0, 1, 0]``, ``offset = 24.6`` m, i.e. the plane
``y = 24.6`` m approached from ``y < 24.6``). For a contact point at world position ``p`` moving
with world velocity ``v``:

- penetration ``delta = n . p - offset`` (m) and its rate ``delta_dot = n . v`` (m/s);
- normal force (Hunt-Crossley) ``F_n = max(0, k_c delta+^1.5 + b_c delta+^1.5 delta_dot)`` with
  ``delta+ = max(delta, 0)`` (N), so no force out of contact and no adhesion when pulling away;
- tangential velocity ``v_t = v - (n . v) n`` and friction
  ``F_t = -mu F_n v_t / sqrt(|v_t|^2 + v_reg^2)``: Coulomb's law with the sign function replaced
  by the smooth ``v / sqrt(v^2 + v_reg^2)`` (it reaches 71 % of the Coulomb bound at
  ``|v_t| = v_reg`` and 99.5 % at ``10 v_reg``);
- force ON the robot, world frame: ``F = -F_n n + F_t``.

The same expression serves NumPy (``math=numpy``) and CasADi (``math=casadi``): both modules
provide ``fmax`` and ``sqrt`` with these semantics.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np

from ioext_pin.errors import ConfigError

__all__ = ["Wall"]


@dataclass(frozen=True)
class Wall:
    """A rigid flat wall with Hunt-Crossley contact and regularised Coulomb friction.

    Attributes
    ----------
    normal : unit normal (3,) pointing from free space into the wall, world frame.
    offset : plane offset (m): the wall surface is ``normal . p = offset``.
    stiffness : ``k_c`` (N / m^1.5).
    damping : ``b_c`` (N s / m^2.5).
    friction : Coulomb coefficient ``mu`` (-).
    friction_velocity : regularisation velocity ``v_reg`` (m/s).
    """

    normal: tuple[float, float, float] = (0.0, 1.0, 0.0)
    offset: float = 24.6
    stiffness: float = 1.0e4
    damping: float = 2.0e3
    friction: float = 0.3
    friction_velocity: float = 0.01

    def __post_init__(self) -> None:
        n = np.asarray(self.normal, dtype=float)
        if n.shape != (3,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) < 1e-9:
            raise ConfigError(f"wall.normal must be a non-zero 3-vector, got {self.normal}")
        object.__setattr__(self, "normal", tuple(float(c) for c in n / np.linalg.norm(n)))
        for name in ("stiffness", "damping", "friction"):
            if not getattr(self, name) >= 0.0:
                raise ConfigError(f"wall.{name} must be >= 0, got {getattr(self, name)}")
        if not self.friction_velocity > 0.0:
            raise ConfigError(f"wall.friction_velocity must be > 0, got {self.friction_velocity}")
        if not np.isfinite(self.offset):
            raise ConfigError(f"wall.offset must be finite, got {self.offset}")

    def penetration(self, point: Any) -> Any:
        """Penetration depth ``n . p - offset`` (m) of a world point; positive inside the wall."""
        n = self.normal
        return n[0] * point[0] + n[1] * point[1] + n[2] * point[2] - self.offset

    def normal_force(self, delta: Any, delta_dot: Any, math: ModuleType = np) -> Any:
        """Hunt-Crossley normal force magnitude (N) from penetration (m) and its rate (m/s)."""
        d15 = math.fmax(delta, 0.0) ** 1.5
        return math.fmax(0.0, self.stiffness * d15 + self.damping * d15 * delta_dot)

    def force(self, point: Any, velocity: Any, math: ModuleType = np) -> list[Any]:
        """Contact force ON the robot (N, world frame) at a world point with world velocity.

        Parameters
        ----------
        point, velocity : indexable 3-vectors (m, m/s), NumPy or CasADi.
        math : ``numpy`` or ``casadi`` (elementwise ``fmax`` and ``sqrt``).

        Returns
        -------
        list of the three force components (N).
        """
        n = self.normal
        delta = self.penetration(point)
        delta_dot = n[0] * velocity[0] + n[1] * velocity[1] + n[2] * velocity[2]
        fn = self.normal_force(delta, delta_dot, math)
        vt = [velocity[i] - delta_dot * n[i] for i in range(3)]
        scale = -self.friction * fn / math.sqrt(
            vt[0] * vt[0] + vt[1] * vt[1] + vt[2] * vt[2] + self.friction_velocity ** 2)
        return [-fn * n[i] + scale * vt[i] for i in range(3)]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready parameters (the run-file contract's ``wall`` entry plus the contact law)."""
        return {"normal": list(self.normal), "offset": self.offset, "stiffness": self.stiffness,
                "damping": self.damping, "friction": self.friction,
                "friction_velocity": self.friction_velocity}

"""The controllers' nominal model and the record of a platform file.

:class:`Model` is the platform the user names (``platform`` in a scenario) and its Quad-IO
problem (:func:`ioext_pin.platforms.quadrotor.build_problem`): the outer loop, the certified
internal controller, the reference assignment, the force-task law and the linearizations are all
built from it. It is a value: two models are equal when their platforms describe the same body
and rotors (:meth:`ioext_pin.platforms.model.Platform.summary`), so compiled loops are shared by
value, never by object identity.

The nominal model is written about the CoM (rotor wrenches about the CoM, ``com = 0`` in the
model) while the plant's state is the body origin's. When the model platform's CoM ``c`` (body
frame) is not at the origin, the controller is fed the CoM state :meth:`Model.sensed_state`:
``p_c = p + R c`` and ``v_c = v + R (Omega x c)``, the rest unchanged; a tool tip ``r`` given
about the origin is ``r - c`` about the CoM.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import casadi as ca
import numpy as np

from ioext_pin.engine.theorem import IOExtProblem
from ioext_pin.platforms.model import Platform, file_sha256
from ioext_pin.platforms.rigid_body import rotation_rpy

__all__ = ["Model", "platform_record", "file_sha256"]


def platform_record(platform: Platform) -> dict[str, object]:
    """``{"file", "sha256", "urdf", "urdf_sha256"}`` of a platform (recorded with every run; a
    xacro adds its arguments and the expanded URDF's digest: :meth:`Platform.record`)."""
    return platform.record()


@lru_cache(maxsize=8)
def _problem(model: Model) -> IOExtProblem:
    from ioext_pin.platforms.quadrotor import build_problem

    return build_problem(model.platform)


@dataclass(frozen=True)
class Model:
    """The controllers' model (module docstring); compare and hash by ``fingerprint``.

    Attributes
    ----------
    fingerprint : the platform's JSON summary (mass, CoM, inertia, rotors, tip, file).
    platform : the loaded platform.
    """

    fingerprint: str
    platform: Platform = field(compare=False, repr=False)

    @classmethod
    def from_platform(cls, platform: Platform) -> Model:
        """The model of a loaded platform."""
        return cls(json.dumps(platform.summary(), sort_keys=True, default=str), platform)

    @property
    def problem(self) -> IOExtProblem:
        """The Quad-IO problem of the platform (built once per distinct model)."""
        return _problem(self)

    @property
    def mass(self) -> float:
        """Model mass (kg), as the controllers compute it: weight / g."""
        weight = self.problem.weight
        assert weight is not None  # the Quad-IO problem carries the platform's weight
        return weight / float(self.platform.gravity)

    @cached_property
    def com(self) -> np.ndarray:
        """The platform's CoM in the body frame (m)."""
        return np.asarray(self.platform.com, float)

    @property
    def com_offset(self) -> bool:
        """True when the CoM is not at the body origin (the controller needs
        :meth:`sensed_state`)."""
        return bool(np.any(self.com != 0.0))

    def sensed_state(self, x: ca.SX) -> ca.SX:
        """The controller's state (CoM position and velocity) from the plant's (body origin)."""
        if not self.com_offset:
            return x
        names = self.problem.state_names
        i = {n: names.index(n) for n in ("px", "vx", "phi", "wx")}
        c = ca.DM(self.com)
        R = rotation_rpy(x[i["phi"]:i["phi"] + 3])
        position = x[i["px"]:i["px"] + 3] + ca.mtimes(R, c)
        velocity = x[i["vx"]:i["vx"] + 3] + ca.mtimes(R, ca.cross(x[i["wx"]:i["wx"] + 3], c))
        parts = [x[j] for j in range(x.numel())]
        for k in range(3):
            parts[i["px"] + k] = position[k]
            parts[i["vx"] + k] = velocity[k]
        return ca.vertcat(*parts)

    def about_com(self, point: np.ndarray) -> np.ndarray:
        """A body-frame point given about the origin, about the CoM (m)."""
        return np.asarray(point, float) - self.com

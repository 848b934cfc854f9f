"""Joint-torque feasibility of an aerial manipulator's arm: the torques its joints must give.

A joint's motor can give at most its effort (``Joint.effort``: the URDF's ``effort``, narrowed by
the platform file), in either direction: its range is ``[-effort, effort]`` (N m, or N for a
prismatic joint). A torque-actuated joint (``[[joints]] actuator = "torque"``) gives the torque
the outer loop commands; a servo (``actuator = "servo"``, a position loop) gives whatever torque
realises the joint motion its loop prescribes: the joint row of the inverse dynamics
(``pin.rnea``) at the motion. At hover with the arm at home the whole robot is at rest, so each
joint, of either kind, holds the weight of the bodies beyond it:

    tau_j = -a_j . sum_{b beyond j} (c_b - o_j) x (m_b g)      (revolute; a_j its world axis,
    tau_j = -a_j . sum_{b beyond j} m_b g                        prismatic)   o_j its origin

with ``g`` the world gravity vector, ``m_b, c_b`` each body's mass and world centre of mass
(Pinocchio's forward kinematics of the platform's model at the home configuration, its
subtrees). This is the joint part of the generalized gravity ``pin.computeGeneralizedGravity``
(the tests compare both).

``ioext check`` reports these torques beside the rotors' hover trim and calls the platform
infeasible when one exceeds its effort; ``ioext simulate`` judges the torques a run demanded
as it judges the rotors' thrusts (:func:`ioext_pin.sim.status.feasibility_status`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from ioext_pin.platforms.manipulator import Joint, Manipulator

__all__ = ["JointTorque", "hover_joint_torques", "joint_unit"]


def joint_unit(joint: Joint) -> str:
    """``"N m"`` for a revolute joint's torque, ``"N"`` for a prismatic joint's force."""
    return "N m" if joint.revolute else "N"


@dataclass(frozen=True)
class JointTorque:
    """One joint at hover: ``torque`` (N m or N, signed) its motor must give against its
    ``effort`` limit (the range is ``[-effort, effort]``); ``actuator`` ``"torque"`` or
    ``"servo"``."""

    name: str
    joint: str
    torque: float
    effort: float
    unit: str
    actuator: str

    @property
    def within_limits(self) -> bool:
        return abs(self.torque) <= self.effort

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "joint": self.joint, "torque": self.torque,
                "effort": self.effort, "unit": self.unit, "actuator": self.actuator,
                "within_limits": self.within_limits}


def hover_joint_torques(manip: Manipulator) -> tuple[JointTorque, ...]:
    """The torque each joint gives at hover with the arm at home (module docstring), from the
    subtrees' weights."""
    model = manip.model
    data = model.createData()
    pin.forwardKinematics(model, data, manip.home_configuration())
    gravity = np.asarray(model.gravity.linear, float)
    out = []
    for joint in manip.joints:
        jid = model.getJointId(joint.name)
        placement = data.oMi[jid]
        subspace = np.asarray(data.joints[jid].S).reshape(6)
        axis = placement.rotation @ (subspace[3:] if joint.revolute else subspace[:3])
        weight, moment = np.zeros(3), np.zeros(3)
        for body in model.subtrees[jid]:
            inertia = model.inertias[body]
            force = inertia.mass * gravity
            weight += force
            centre = data.oMi[body].act(np.asarray(inertia.lever, float))
            moment += np.cross(centre - placement.translation, force)
        torque = -float(axis @ (moment if joint.revolute else weight))
        out.append(JointTorque(joint.alias, joint.name, torque, joint.effort,
                               joint_unit(joint), joint.actuator))
    return tuple(out)

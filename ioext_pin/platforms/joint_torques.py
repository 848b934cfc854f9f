"""Joint-torque feasibility of an aerial manipulator's arm: the torques its joints must give.

A torque-actuated joint (``[[joints]] actuator = "torque"``) can give at most its effort
(``Joint.effort``: the URDF's ``effort``, narrowed by the platform file), in either direction:
its range is ``[-effort, effort]`` (N m, or N for a prismatic joint). At hover with the arm at
home the whole robot is at rest, so each joint holds the weight of the bodies beyond it:

    tau_j = -a_j . sum_{b beyond j} (c_b - o_j) x (m_b g)      (revolute; a_j its world axis,
    tau_j = -a_j . sum_{b beyond j} m_b g                        prismatic)   o_j its origin

with ``g`` the world gravity vector, ``m_b, c_b`` each body's mass and world centre of mass
(Pinocchio's forward kinematics of the platform's model at the home configuration, its
subtrees). This is the joint part of the generalized gravity ``pin.computeGeneralizedGravity``
(the tests compare both). A servo joint (``actuator = "servo"``) is a position loop whose
torque the outer loop does not command: it is not judged here.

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

__all__ = ["JointTorque", "hover_joint_torques", "torque_joints", "joint_unit"]


def joint_unit(joint: Joint) -> str:
    """``"N m"`` for a revolute joint's torque, ``"N"`` for a prismatic joint's force."""
    return "N m" if joint.revolute else "N"


def torque_joints(manip: Manipulator) -> tuple[tuple[int, Joint], ...]:
    """``(k, joint)`` of the torque-actuated joints, ``k`` the joint's index in
    ``Manipulator.joints`` (its channel is auxiliary input ``k``)."""
    return tuple((k, j) for k, j in enumerate(manip.joints) if j.actuator == "torque")


@dataclass(frozen=True)
class JointTorque:
    """One torque-actuated joint at hover: ``torque`` (N m or N, signed) it must give against
    its ``effort`` limit (the range is ``[-effort, effort]``)."""

    name: str
    joint: str
    torque: float
    effort: float
    unit: str

    @property
    def within_limits(self) -> bool:
        return abs(self.torque) <= self.effort

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "joint": self.joint, "torque": self.torque,
                "effort": self.effort, "unit": self.unit, "within_limits": self.within_limits}


def hover_joint_torques(manip: Manipulator) -> tuple[JointTorque, ...]:
    """The torque each torque-actuated joint gives at hover with the arm at home (module
    docstring), from the subtrees' weights."""
    model = manip.model
    data = model.createData()
    pin.forwardKinematics(model, data, manip.home_configuration())
    gravity = np.asarray(model.gravity.linear, float)
    out = []
    for _, joint in torque_joints(manip):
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
                               joint_unit(joint)))
    return tuple(out)

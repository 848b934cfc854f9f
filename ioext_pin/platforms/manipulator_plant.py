"""The true plant of an aerial manipulator: Pinocchio's own dynamics, numerically.

The symbolic model (:mod:`.manipulator_problem`, over :mod:`.multibody`) is what the controllers
are built from; this is what they are checked against: the same Pinocchio model
(``Manipulator.model``) integrated with ``pin.crba`` and ``pin.nonLinearEffects`` (hybrid:
servo joints have their acceleration prescribed, the base and the torque-driven joints solve
``M a = tau - nle``), the CoM's acceleration from ``pin.centerOfMass``, frames from
``pin.updateFramePlacements``. State layout: the problem's plant state ``z`` (``p, v`` of the
point the flight controller regulates, ``phi, theta, psi``, ``Omega``, ``q``, ``dq``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from ioext_pin.platforms.manipulator import Manipulator
from ioext_pin.platforms.rotors import wrench_matrix

__all__ = ["ManipulatorPlant", "rpy_rates"]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` of two 3-vectors: ``numpy.cross``'s arithmetic on Python floats (a twentieth of
    its call cost)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def rpy_rates(rpy: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """``dPhi/dt`` (rad/s) from the body angular velocity ``Omega`` (rad/s): ``T(Phi)^-1 Omega``
    (the paper's ``T``, ``Omega = T(Phi) dPhi/dt``), Pinocchio's closed-form inverse of the
    RPY Jacobian in the body (LOCAL) frame, as the rigid-body plant's."""
    return pin.rpy.computeRpyJacobianInverse(rpy, pin.LOCAL).dot(omega)


class ManipulatorPlant:
    """``z' = F(z, c1, c2)`` of an aerial manipulator with Pinocchio (module docstring).

    ``c1 = [f3, tau]`` (N, N m: thrust along the base's z axis, torque about the base origin,
    base frame); ``c2`` = per joint its torque (N m) or servo reference (rad), then the auxiliary
    rotors' thrusts (N).

    The right-hand side is stepped in Python (the reference back-end): what depends on the
    model only is read once here, small products are ``A.dot(v)`` (the same product as
    ``A @ v``, a third of its call cost on 3-vectors).
    """

    def __init__(self, manip: Manipulator) -> None:
        self.manip = manip
        self.model = manip.model
        self.data = self.model.createData()
        self.nj = len(manip.joints)
        self.aux_wrench = wrench_matrix(manip.vehicle.auxiliary_rotors, np.zeros(3))
        self._com = manip.internal_velocity == "com"
        nv = self.model.nv
        self._origin = np.r_[np.zeros(6), 1.0]      # the base at the origin, level
        self._servos = [(6 + k, j.bandwidth, j.damping_ratio)
                        for k, j in enumerate(manip.joints) if j.actuator != "torque"]
        self._torques = [6 + k for k, j in enumerate(manip.joints) if j.actuator == "torque"]
        free = np.ones(nv, bool)                     # accelerations solved for, not prescribed
        free[[i for i, _, _ in self._servos]] = False
        # without servos every one: slices (views, the same numbers) in place of masks (copies)
        self._free: Any = free if self._servos else slice(None)
        self._free_block: Any = np.ix_(free, free) if self._servos else slice(None)
        self._lower = np.tril_indices(nv, -1)
        self._end_effector = self.model.getFrameId(manip.end_effector)
        self._plain = {"vx": 3, "vy": 4, "vz": 5, "phi": 6, "theta": 7, "psi": 8}  # z's entries
        self._plain.update({f"q_{j.alias}": 12 + k for k, j in enumerate(manip.joints)})

    def configuration(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pinocchio ``(q, v)`` (free-flyer configuration, local base velocity) of ``z``."""
        nj, model, data = self.nj, self.model, self.data
        p, v, rpy, omega = z[0:3], z[3:6], z[6:9], z[9:12]
        q, dq = z[12:12 + nj], z[12 + nj:12 + 2 * nj]
        R = pin.rpy.rpyToMatrix(rpy)
        if self._com:
            c = pin.centerOfMass(model, data, np.concatenate([self._origin, q]),
                                 np.concatenate([np.zeros(6), dq]))
            p_base = p - R.dot(c)
            v_base = v - R.dot(_cross(omega, c) + data.vcom[0])
        else:
            p_base, v_base = p, v
        return (np.concatenate([pin.SE3ToXYZQUAT(pin.SE3(R, p_base)), q]),
                np.concatenate([R.T.dot(v_base), omega, dq]))

    def acceleration(self, z: np.ndarray, c1: np.ndarray, c2: np.ndarray,
                     external: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pinocchio ``(q, v, a)`` at ``z`` under ``c1, c2``: ``a`` the generalized
        acceleration (local base acceleration, then the joints'), servo joints prescribed;
        ``external``: generalized forces (``model.nv``, Pinocchio's velocity coordinates, e.g.
        ``J^T F`` of a contact force) added to the actuation."""
        nj, model, data = self.nj, self.model, self.data
        qp, vp = self.configuration(z)
        tau = np.zeros(model.nv)                     # the base's wrench, then the joints'
        tau[2], tau[3:6] = c1[0], c1[1:4]
        tau[:6] += self.aux_wrench.dot(np.asarray(c2[nj:], float))
        acc = np.zeros(model.nv)
        for i in self._torques:
            tau[i] = c2[i - 6]
        for i, wn, zeta in self._servos:             # servo joints: acceleration prescribed
            assert wn is not None
            k = i - 6
            acc[i] = wn ** 2 * (c2[k] - z[12 + k]) - 2 * zeta * wn * z[12 + nj + k]
        if external is not None:
            tau = tau + external
        M = np.array(pin.crba(model, data, qp))      # the upper triangle, mirrored below
        M[self._lower] = M.T[self._lower]
        nle = pin.nonLinearEffects(model, data, qp, vp)
        free = self._free
        acc[free] = np.linalg.solve(M[self._free_block], (tau - nle - M.dot(acc))[free])
        return qp, vp, acc

    def joint_torques(self, z: np.ndarray, c1: np.ndarray, c2: np.ndarray) -> np.ndarray:
        """The torque each joint gives at ``z`` under ``c1, c2`` (N m, or N): the joint rows of
        ``pin.rnea`` at :meth:`acceleration` (a torque joint's command, a servo's motor
        torque)."""
        qp, vp, acc = self.acceleration(z, c1, c2)
        return np.array(pin.rnea(self.model, self.data, qp, vp, acc)[6:])

    def derivative(self, z: np.ndarray, c1: np.ndarray, c2: np.ndarray,
                   external: np.ndarray | None = None) -> np.ndarray:
        """``z'`` under the primary actuation outputs ``c1`` and the auxiliary ``c2``, plus the
        generalized forces ``external`` (:meth:`acceleration`)."""
        nj, model, data = self.nj, self.model, self.data
        qp, vp, acc = self.acceleration(z, c1, c2, external)
        if self._com:
            pin.centerOfMass(model, data, qp, vp, acc)
            v_dot = np.array(data.acom[0])
        else:
            R = pin.rpy.rpyToMatrix(z[6:9])
            v_dot = R.dot(acc[:3] + _cross(vp[3:6], vp[:3]))
        return np.concatenate([z[3:6], v_dot, rpy_rates(z[6:9], z[9:12]), acc[3:6],
                               z[12 + nj:12 + 2 * nj], acc[6:]])

    def outputs(self, z: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
        """The outputs ``names`` at ``z`` from Pinocchio's kinematics (``vx .. psi``, ``phi``,
        ``theta`` and ``q_ALIAS`` are entries of ``z``)."""
        qp, vp = self.configuration(z)
        pin.forwardKinematics(self.model, self.data, qp, vp)
        pin.updateFramePlacements(self.model, self.data)
        fid, plain = self._end_effector, self._plain
        placement = self.data.oMf[fid]
        out = []
        for name in names:
            if name in plain:
                out.append(z[plain[name]])
            elif name.startswith("ee_p"):
                out.append(placement.translation["xyz".index(name[-1])])
            elif name.startswith("ee_v"):
                vel = pin.getFrameVelocity(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)
                out.append(vel.linear["xyz".index(name[-1])])
            else:  # ee_phi, ee_theta, ee_psi
                rpy = pin.rpy.matrixToRpy(placement.rotation)
                out.append(rpy[("ee_phi", "ee_theta", "ee_psi").index(name)])
        return np.array(out, dtype=float)

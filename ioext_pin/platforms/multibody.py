"""Free-flyer multibody dynamics in CasADi SX, written over a Pinocchio model's parameters.

The engine's Lie derivatives need the dynamics of an aerial manipulator (a free-flying base with
revolute or prismatic joints) as expressions. The pip ``pin`` wheel has no ``pinocchio.casadi``,
so this module writes Featherstone's recursive algorithms over the numbers of a ``pin.Model``
built with a ``pin.JointModelFreeFlyer()`` root: joint placements, motion subspaces and spatial
inertias are read from the model, so every frame and mass the platform file adds (rotors by
placement, locked joints) is in it, and the same model is the true plant (``pin.aba``).

Conventions (Pinocchio's): spatial vectors ``[linear; angular]``; the base velocity
``nu = [v_b, w_b]`` is the *local* one (base frame, at the base origin); a joint's velocity
``v_i`` and the spatial inertias are in the joint's own frame; gravity ``-g e3`` (world).

:class:`Multibody` gives

- :meth:`Multibody.forward_dynamics`: hybrid articulated-body algorithm. Each joint is either
  *torque-driven* (its input is the joint torque, N m or N) or *prescribed* (its input is its
  acceleration, rad/s^2 or m/s^2: an ideal position servo); a wrench on the base (base frame,
  about the base origin) and on any joint's body; returns the base's spatial acceleration (local
  frame), every joint's acceleration and every joint's torque (N m or N: the given one of a
  torque-driven joint, the one a prescribed joint's motor must give; the joint rows of
  ``pin.rnea`` at the accelerations found). With every joint torque-driven it is ``pin.aba``.
- :meth:`Multibody.kinematics`: world placement and velocity of every joint and frame;
  :meth:`Multibody.com`: centre of mass and its velocity (world).

Checked against ``pin.aba``, ``pin.rnea``, ``pin.crba`` and ``pin.getFrameVelocity`` in
``tests/test_multibody.py``. Joint damping and friction in a URDF are not modelled (Pinocchio's
``aba`` ignores them too).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from ioext_pin.errors import ConfigError

__all__ = ["Multibody", "Kinematics", "BaseAcceleration", "skew", "rodrigues"]


def skew(a: ca.SX) -> ca.SX:
    """``[a]x`` with ``[a]x b = a x b``."""
    return ca.vertcat(ca.horzcat(0, -a[2], a[1]), ca.horzcat(a[2], 0, -a[0]),
                      ca.horzcat(-a[1], a[0], 0))


def rodrigues(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rotation by ``angle`` (rad) about the unit ``axis``."""
    K = ca.DM(np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]]))
    return ca.DM.eye(3) + ca.sin(angle) * K + (1 - ca.cos(angle)) * ca.mtimes(K, K)


def _motion_cross(v: ca.SX, m: ca.SX) -> ca.SX:
    """``v x m`` of two spatial motions ``[linear; angular]``."""
    return ca.vertcat(ca.cross(v[3:], m[:3]) + ca.cross(v[:3], m[3:]), ca.cross(v[3:], m[3:]))


def _force_cross(v: ca.SX, f: ca.SX) -> ca.SX:
    """``v x* f`` of a spatial motion and a spatial force ``[force; torque]``."""
    return ca.vertcat(ca.cross(v[3:], f[:3]), ca.cross(v[3:], f[3:]) + ca.cross(v[:3], f[:3]))


def _inverse_motion_transform(R: ca.SX, p: ca.SX) -> ca.SX:
    """``6 x 6`` map of a motion from the parent frame to the child placed at ``(R, p)``."""
    Rt = R.T
    return ca.vertcat(ca.horzcat(Rt, -ca.mtimes(Rt, skew(p))), ca.horzcat(ca.SX.zeros(3, 3), Rt))


@dataclass(frozen=True)
class _Joint:
    """One 1-dof joint of the model: index, parent, placement in the parent, subspace."""

    index: int
    parent: int
    name: str
    rotation: np.ndarray
    translation: np.ndarray
    subspace: np.ndarray          # (6,) [linear; angular] in the joint frame
    revolute: bool
    inertia: np.ndarray           # 6x6 spatial inertia of the body in the joint frame


@dataclass(frozen=True)
class Kinematics:
    """World placements and velocities (SX) of the joints (index = Pinocchio joint id, the
    universe entry unused) and of every frame by name: rotation ``R`` (world from local),
    position ``p`` (m), local spatial velocity ``v`` ``[linear; angular]`` (m/s, rad/s)."""

    joint_R: tuple[ca.SX, ...]
    joint_p: tuple[ca.SX, ...]
    joint_v: tuple[ca.SX, ...]

    def frame(self, model: pin.Model, name: str) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        """``(R, p, v_world, w_world)`` of a frame: rotation, world position, world linear
        velocity of its origin and world angular velocity (LOCAL_WORLD_ALIGNED)."""
        if not model.existFrame(name):
            raise ConfigError(f"unknown frame {name!r}")
        frame = model.frames[model.getFrameId(name)]
        i = frame.parentJoint
        Rf = ca.DM(frame.placement.rotation)
        pf = ca.DM(frame.placement.translation)
        R, p, v = self.joint_R[i], self.joint_p[i], self.joint_v[i]
        w_local = v[3:]
        lin_local = v[:3] + ca.cross(w_local, pf)
        return (ca.mtimes(R, Rf), p + ca.mtimes(R, pf), ca.mtimes(R, lin_local),
                ca.mtimes(R, w_local))


@dataclass(frozen=True)
class BaseAcceleration:
    """Result of :meth:`Multibody.forward_dynamics`: the base's spatial acceleration
    ``[dv_b, dw_b]`` (local frame, Pinocchio's ``a``), the joint accelerations ``ddq`` and the
    joint torques ``tau`` (N m or N) that go with them (inverse dynamics: ``S_i^T f_i``, ``f_i``
    the force the parent exerts on body ``i`` through its joint)."""

    base: ca.SX
    joints: ca.SX
    torques: ca.SX


class Multibody:
    """The recursive dynamics of a free-flyer ``pin.Model`` whose other joints have one dof.

    Parameters
    ----------
    model : built with a ``pin.JointModelFreeFlyer()`` root (joint 1); joints 2.. revolute or
        prismatic (any axis). ``model.gravity`` gives ``g`` (its linear part along world -z).
    """

    def __init__(self, model: pin.Model) -> None:
        if model.njoints < 2 or model.joints[1].shortname() != "JointModelFreeFlyer":
            raise ConfigError("multibody: the model's root joint must be a free flyer")
        self.model = model
        data = model.createData()
        pin.forwardKinematics(model, data, pin.neutral(model))
        joints = []
        for i in range(2, model.njoints):
            jm = model.joints[i]
            if jm.nq != 1 or jm.nv != 1:
                raise ConfigError(f"multibody: joint {model.names[i]} ({jm.shortname()}) has "
                                  f"{jm.nv} dofs; only revolute and prismatic joints are handled")
            S = np.asarray(data.joints[i].S).reshape(6)
            revolute = bool(np.linalg.norm(S[3:]) > 0.5)
            if revolute == bool(np.linalg.norm(S[:3]) > 0.5) or abs(np.linalg.norm(S) - 1) > 1e-12:
                raise ConfigError(f"multibody: joint {model.names[i]} is neither revolute nor "
                                  "prismatic")
            place = model.jointPlacements[i]
            joints.append(_Joint(i, int(model.parents[i]), str(model.names[i]),
                                 np.array(place.rotation), np.array(place.translation), S,
                                 revolute, np.array(model.inertias[i].matrix())))
        self.joints = tuple(joints)
        self.nj = len(joints)
        self.base_inertia = np.array(model.inertias[1].matrix())
        self.gravity = -float(model.gravity.linear[2])
        self.mass = float(sum(model.inertias[i].mass for i in range(1, model.njoints)))

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the 1-dof joints in the order of ``q`` (Pinocchio's)."""
        return tuple(j.name for j in self.joints)

    def _local_placement(self, joint: _Joint, q: ca.SX) -> tuple[ca.SX, ca.SX]:
        """``(R, p)`` of the joint's frame in its parent's frame at position ``q``."""
        Rf, pf = ca.SX(ca.DM(joint.rotation)), ca.SX(ca.DM(joint.translation))
        if joint.revolute:
            return ca.mtimes(Rf, rodrigues(joint.subspace[3:], q)), pf
        return Rf, pf + ca.mtimes(Rf, ca.DM(joint.subspace[:3])) * q

    def kinematics(self, R0: ca.SX, p0: ca.SX, nu: ca.SX, q: ca.SX, dq: ca.SX) -> Kinematics:
        """Placements and local velocities of every joint for the base at ``(R0, p0)`` (world
        from base, m) with local velocity ``nu`` and joint positions/velocities ``q, dq``."""
        Rs: list[ca.SX] = [ca.SX.eye(3), R0]
        ps: list[ca.SX] = [ca.SX.zeros(3), p0]
        vs: list[ca.SX] = [ca.SX.zeros(6), nu]
        for k, joint in enumerate(self.joints):
            R, p = self._local_placement(joint, q[k])
            X = _inverse_motion_transform(R, p)
            lam = joint.parent
            Rs.append(ca.mtimes(Rs[lam], R))
            ps.append(ps[lam] + ca.mtimes(Rs[lam], p))
            vs.append(ca.mtimes(X, vs[lam]) + ca.DM(joint.subspace) * dq[k])
        return Kinematics(tuple(Rs), tuple(ps), tuple(vs))

    def com(self, kin: Kinematics) -> tuple[ca.SX, ca.SX]:
        """World position (m) and velocity (m/s) of the centre of mass."""
        pos, vel = ca.SX.zeros(3), ca.SX.zeros(3)
        for i in range(1, self.model.njoints):
            inertia = self.model.inertias[i]
            c = ca.DM(np.array(inertia.lever))
            v = kin.joint_v[i]
            pos += inertia.mass * (kin.joint_p[i] + ca.mtimes(kin.joint_R[i], c))
            vel += inertia.mass * ca.mtimes(kin.joint_R[i], v[:3] + ca.cross(v[3:], c))
        return pos / self.mass, vel / self.mass

    def forward_dynamics(self, R0: ca.SX, nu: ca.SX, q: ca.SX, dq: ca.SX, inputs: ca.SX,
                         prescribed: Sequence[bool], base_wrench: ca.SX,
                         body_wrenches: Mapping[int, ca.SX] | None = None) -> BaseAcceleration:
        """Hybrid articulated-body algorithm (Featherstone, with prescribed joints).

        Parameters
        ----------
        R0 : world-from-base rotation. nu : base local velocity ``[v_b, w_b]``.
        q, dq : joint positions and velocities (``nj``).
        inputs : per joint its torque (torque-driven) or its acceleration (prescribed).
        prescribed : per joint, True when its acceleration is given.
        base_wrench : ``[force; torque]`` on the base, base frame, about the base origin.
        body_wrenches : Pinocchio joint id -> wrench on that body in its joint frame.

        Notes
        -----
        Gravity is added as the uniform acceleration it is: ``[R0^T g; 0]`` on the base's
        acceleration, no change to the joint accelerations.
        """
        if len(prescribed) != self.nj:
            raise ConfigError(f"multibody: {len(prescribed)} joint kinds for {self.nj} joints")
        wrenches = dict(body_wrenches or {})
        n = self.model.njoints
        X: list[ca.SX] = [ca.SX.eye(6)] * n
        v: list[ca.SX] = [ca.SX.zeros(6)] * n
        c: list[ca.SX] = [ca.SX.zeros(6)] * n
        IA: list[ca.SX] = [ca.SX.zeros(6, 6)] * n
        pA: list[ca.SX] = [ca.SX.zeros(6)] * n
        v[1] = nu
        IA[1] = ca.SX(ca.DM(self.base_inertia))
        pA[1] = _force_cross(nu, ca.mtimes(IA[1], nu)) - base_wrench - wrenches.get(1, 0)
        for k, joint in enumerate(self.joints):
            i, lam = joint.index, joint.parent
            R, p = self._local_placement(joint, q[k])
            X[i] = _inverse_motion_transform(R, p)
            vJ = ca.DM(joint.subspace) * dq[k]
            v[i] = ca.mtimes(X[i], v[lam]) + vJ
            c[i] = _motion_cross(v[i], vJ)
            IA[i] = ca.SX(ca.DM(joint.inertia))
            pA[i] = _force_cross(v[i], ca.mtimes(IA[i], v[i])) - wrenches.get(i, 0)
        U: dict[int, ca.SX] = {}
        D: dict[int, ca.SX] = {}
        u: dict[int, ca.SX] = {}
        for k in reversed(range(self.nj)):
            joint = self.joints[k]
            i, lam = joint.index, joint.parent
            S = ca.DM(joint.subspace)
            if prescribed[k]:
                Ia = IA[i]
                pa = pA[i] + ca.mtimes(IA[i], c[i] + S * inputs[k])
            else:
                U[i] = ca.mtimes(IA[i], S)
                D[i] = ca.mtimes(S.T, U[i])
                u[i] = inputs[k] - ca.mtimes(S.T, pA[i])
                Ia = IA[i] - ca.mtimes(U[i], U[i].T) / D[i]
                pa = pA[i] + ca.mtimes(Ia, c[i]) + U[i] * u[i] / D[i]
            IA[lam] = IA[lam] + ca.mtimes(ca.mtimes(X[i].T, Ia), X[i])
            pA[lam] = pA[lam] + ca.mtimes(X[i].T, pa)
        a: list[ca.SX] = [ca.SX.zeros(6)] * n
        a[1] = -ca.solve(IA[1], pA[1])
        ddq, tau = [], []
        for k, joint in enumerate(self.joints):
            i, lam = joint.index, joint.parent
            S = ca.DM(joint.subspace)
            a_in = ca.mtimes(X[i], a[lam]) + c[i]
            qdd = inputs[k] if prescribed[k] else (u[i] - ca.mtimes(U[i].T, a_in)) / D[i]
            ddq.append(qdd)
            a[i] = a_in + S * qdd
            # the subtree's articulated-body equation: f_i = IA_i a_i + pA_i (gravity is in
            # a_i as the uniform acceleration it is)
            tau.append(inputs[k] if not prescribed[k]
                       else ca.mtimes(S.T, ca.mtimes(IA[i], a[i]) + pA[i]))
        gravity = ca.mtimes(R0.T, ca.vertcat(0, 0, -self.gravity))
        return BaseAcceleration(a[1] + ca.vertcat(gravity, ca.SX.zeros(3)),
                                ca.vertcat(*ddq) if ddq else ca.SX.zeros(0),
                                ca.vertcat(*tau) if tau else ca.SX.zeros(0))

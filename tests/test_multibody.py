"""Issue 26 item 3: the symbolic free-flyer multibody dynamics of ioext_pin.platforms.multibody
against Pinocchio's own algorithms (aba, rnea, crba, frame velocities and Jacobians, centre of
mass) at random states, on example-robot-data's two aerial manipulators as they are installed
(borinot_flying_arm_2: a quadrotor with a 2-joint arm; hextilt_flying_arm_5: a tilted hexarotor
with a 5-joint arm). Relative tolerance 1e-12 of the largest entry compared."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from ioext_pin.errors import ConfigError
from ioext_pin.platforms.files import resolve_uri
from ioext_pin.platforms.multibody import Multibody

ROBOTS = {
    "borinot_flying_arm_2": ("borinot_description/urdf/borinot_flying_arm_2.urdf",
                             "flying_arm_2__ee"),
    "hextilt_flying_arm_5": ("hextilt_description/urdf/hextilt_flying_arm_5.urdf",
                             "flying_arm_5__gripper"),
}
RTOL = 1e-12


def _model(robot: str) -> pin.Model:
    uri = f"package://example-robot-data/robots/{ROBOTS[robot][0]}"
    path = resolve_uri(uri, Path("."))
    if not path.is_file():
        pytest.skip(f"example-robot-data does not ship {uri}")
    model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    model.gravity.linear = np.array([0.0, 0.0, -9.81])
    return model


def _symbols(nj: int):
    return (ca.SX.sym("R", 3, 3), ca.SX.sym("p", 3), ca.SX.sym("nu", 6), ca.SX.sym("q", nj),
            ca.SX.sym("dq", nj))


def _random_state(model: pin.Model, rng: np.random.Generator):
    # Pinocchio's generator is global: seeded from ``rng``, the states are the test's own, not
    # whatever the worker's earlier tests drew (one such state has joint torques below 1e-2)
    pin.seed(int(rng.integers(2**31)))
    q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
    q[:3] = rng.normal(size=3)
    return q, rng.normal(scale=1.5, size=model.nv)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b))))


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("kinds", ["torque", "servo", "mixed"])
def test_forward_dynamics_matches_pinocchio(robot, kinds):
    """Every joint torque-driven: equal to pin.aba; with prescribed joints (servos): the
    accelerations found satisfy pin.rnea (the base wrench and the torque-driven joints' torques
    are reproduced, the prescribed accelerations are the ones given), and the joint torques it
    returns (what a servo's motor gives) are the joint rows of pin.rnea there."""
    model = _model(robot)
    data = model.createData()
    mb = Multibody(model)
    nj = mb.nj
    prescribed = {"torque": [False] * nj, "servo": [True] * nj,
                  "mixed": [k % 2 == 0 for k in range(nj)]}[kinds]
    R, _, nu, q, dq = _symbols(nj)
    u, wrench = ca.SX.sym("u", nj), ca.SX.sym("w", 6)
    acc = mb.forward_dynamics(R, nu, q, dq, u, prescribed, wrench)
    fd = ca.Function("fd", [R, nu, q, dq, u, wrench], [ca.vertcat(acc.base, acc.joints),
                                                         acc.torques])
    rng = np.random.default_rng(26)
    for _ in range(20):
        qq, vv = _random_state(model, rng)
        uu, ww = rng.normal(size=nj), rng.normal(scale=5.0, size=6)
        Rb = pin.Quaternion(qq[3:7]).toRotationMatrix()
        a, torques = (np.asarray(v).ravel() for v in fd(Rb, vv[:6], qq[7:], vv[6:], uu, ww))
        tau = pin.rnea(model, data, qq, vv, a)
        expected = np.r_[ww, [tau[6 + k] if prescribed[k] else uu[k] for k in range(nj)]]
        assert _rel(tau, expected) < RTOL
        assert np.abs(tau[6:]).max() > 1e-2            # loaded joints: not a trivial zero
        scale = np.abs(tau[6:]).max()
        assert np.abs(torques - tau[6:]).max() < RTOL * scale
        for k in range(nj):
            if prescribed[k]:
                assert a[6 + k] == uu[k]
        if not any(prescribed):
            assert _rel(a, pin.aba(model, data, qq, vv, np.r_[ww, uu])) < RTOL


@pytest.mark.parametrize("robot", ROBOTS)
def test_input_sensitivity_is_the_inverse_mass_matrix(robot):
    """d(accelerations)/d([base wrench; joint torques]) = M(q)^-1, M from pin.crba, compared
    after the diagonal scaling ``D^-1/2 M D^-1/2`` (a 5 kg base and 1e-5 kg m^2 wrist links
    make M itself ill-conditioned, 1e5): the product with the scaled M is the identity to
    ``RTOL`` times the scaled condition number (below 100 for both robots)."""
    model = _model(robot)
    data = model.createData()
    mb = Multibody(model)
    R, _, nu, q, dq = _symbols(mb.nj)
    u, wrench = ca.SX.sym("u", mb.nj), ca.SX.sym("w", 6)
    acc = mb.forward_dynamics(R, nu, q, dq, u, [False] * mb.nj, wrench)
    sens = ca.Function("sens", [R, nu, q, dq], [ca.jacobian(ca.vertcat(acc.base, acc.joints),
                                                            ca.vertcat(wrench, u))])
    rng = np.random.default_rng(7)
    for _ in range(10):
        qq, vv = _random_state(model, rng)
        Rb = pin.Quaternion(qq[3:7]).toRotationMatrix()
        Minv = np.asarray(sens(Rb, vv[:6], qq[7:], vv[6:]))
        M = pin.crba(model, data, qq)
        M = np.triu(M) + np.triu(M, 1).T
        scale = np.outer(np.sqrt(np.diag(M)), np.sqrt(np.diag(M)))
        scaled = M / scale
        assert _rel((Minv * scale) @ scaled, np.eye(model.nv)) < RTOL * np.linalg.cond(scaled)


@pytest.mark.parametrize("robot", ROBOTS)
def test_frame_kinematics_and_com_match_pinocchio(robot):
    """World placement and LOCAL_WORLD_ALIGNED velocity of the end-effector frame, its frame
    Jacobian (d velocity / d [nu, dq]) against pin.computeFrameJacobian, the centre of mass
    and its velocity against pin.centerOfMass."""
    model = _model(robot)
    data = model.createData()
    frame = ROBOTS[robot][1]
    mb = Multibody(model)
    R, p, nu, q, dq = _symbols(mb.nj)
    kin = mb.kinematics(R, p, nu, q, dq)
    Rf, pf, vf, wf = kin.frame(model, frame)
    com, vcom = mb.com(kin)
    vel = ca.vertcat(vf, wf)
    fn = ca.Function("kin", [R, p, nu, q, dq],
                     [Rf, pf, vel, ca.jacobian(vel, ca.vertcat(nu, dq)), com, vcom])
    fid = model.getFrameId(frame)
    rng = np.random.default_rng(3)
    for _ in range(20):
        qq, vv = _random_state(model, rng)
        Rb = pin.Quaternion(qq[3:7]).toRotationMatrix()
        out = [np.asarray(o) for o in fn(Rb, qq[:3], vv[:6], qq[7:], vv[6:])]
        pin.forwardKinematics(model, data, qq, vv)
        pin.updateFramePlacements(model, data)
        assert _rel(out[0], data.oMf[fid].rotation) < RTOL
        assert _rel(out[1].ravel(), data.oMf[fid].translation) < RTOL
        v_ref = pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
        assert _rel(out[2].ravel(), v_ref) < RTOL
        J = pin.computeFrameJacobian(model, data, qq, fid, pin.LOCAL_WORLD_ALIGNED)
        assert _rel(out[3], J) < RTOL
        c_ref = pin.centerOfMass(model, data, qq, vv)
        assert _rel(out[4].ravel(), c_ref) < RTOL
        assert _rel(out[5].ravel(), data.vcom[0]) < RTOL


def test_refuses_a_model_without_free_flyer_root():
    uri = f"package://example-robot-data/robots/{ROBOTS['borinot_flying_arm_2'][0]}"
    model = pin.buildModelFromUrdf(str(resolve_uri(uri, Path("."))))
    with pytest.raises(ConfigError, match="free flyer"):
        Multibody(model)

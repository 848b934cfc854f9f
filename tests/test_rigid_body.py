"""The rigid-body equations of ioext_pin.platforms.rigid_body against pinocchio.aba on the loaded
models."""

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from ioext_pin.platforms.model import bundled_platform, load_platform
from ioext_pin.platforms.rigid_body import (
    euler_rate_matrix,
    euler_rates,
    newton_euler,
    rotation_rpy,
)


def _casadi_dynamics(platform):
    rpy, omega = ca.SX.sym("rpy", 3), ca.SX.sym("omega", 3)
    force, torque = ca.SX.sym("force", 3), ca.SX.sym("torque", 3)
    acc, omega_dot = newton_euler(platform.mass, platform.com, platform.inertia, platform.gravity,
                                  rotation_rpy(rpy), omega, force, torque)
    return ca.Function("dyn", [rpy, omega, force, torque], [acc, omega_dot])


@pytest.mark.parametrize("variant", ["quad_io", "quad_io_tool", "quad_io_tool_tip"])
def test_newton_euler_matches_aba(variant):
    platform = load_platform(bundled_platform(variant))
    dyn = _casadi_dynamics(platform)
    model = platform.model
    data = model.createData()
    rotors = platform.legacy_rotors + platform.auxiliary_rotors
    wrench_at_origin = np.column_stack([r.wrench_per_thrust(np.zeros(3)) for r in rotors])
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(50):
        p = rng.normal(size=3)
        v_world = rng.normal(size=3)
        rpy = rng.uniform([-1.2, -1.2, -np.pi], [1.2, 1.2, np.pi])
        omega = rng.normal(scale=2.0, size=3)
        thrust = rng.uniform(-8.0, 12.0, size=len(rotors))
        wrench = wrench_at_origin @ thrust
        R = pin.rpy.rpyToMatrix(rpy)
        q = np.concatenate([p, pin.Quaternion(R).coeffs()])
        v = np.concatenate([R.T @ v_world, omega])
        a = pin.aba(model, data, q, v, wrench)
        acc_ref = R @ (a[:3] + np.cross(omega, v[:3]))
        acc, omega_dot = (np.asarray(o).ravel() for o in dyn(rpy, omega, wrench[:3], wrench[3:]))
        worst = max(worst, np.abs(acc - acc_ref).max(), np.abs(omega_dot - a[3:]).max())
    assert worst < 1e-10, worst


def test_rotation_and_rate_matrix_conventions():
    rng = np.random.default_rng(1)
    rpy_s = ca.SX.sym("rpy", 3)
    om_s = ca.SX.sym("om", 3)
    fun = ca.Function("f", [rpy_s, om_s], [rotation_rpy(rpy_s), euler_rate_matrix(rpy_s),
                                            euler_rates(rpy_s, om_s)])
    for _ in range(20):
        rpy = rng.uniform(-1.3, 1.3, size=3)
        omega = rng.normal(size=3)
        R, T, rates = (np.asarray(o) for o in fun(rpy, omega))
        assert np.allclose(R, pin.rpy.rpyToMatrix(rpy), atol=1e-14)
        assert np.allclose(T @ rates.ravel(), omega, atol=1e-12)
        # independent check of T: R^T dR/dt = skew(Omega) with dR/dt by central differences
        h = 1e-6
        dR = (pin.rpy.rpyToMatrix(rpy + h * rates.ravel())
              - pin.rpy.rpyToMatrix(rpy - h * rates.ravel())) / (2 * h)
        W = R.T @ dR
        assert np.allclose([W[2, 1], W[0, 2], W[1, 0]], omega, atol=1e-7)

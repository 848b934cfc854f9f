"""Rigid-body equations in CasADi: the one place the symbolic models and the plant get them from.

Conventions (the paper's): world frame z up, gravity ``-g e3``; body frame at the airframe's
reference point; attitude ``R = Rz(psi) Ry(theta) Rx(phi)`` (roll-pitch-yaw, as
``pinocchio.rpy.rpyToMatrix``); body angular velocity ``Omega = T(Phi) dPhi/dt``.
Every function accepts CasADi ``SX``/``MX`` (or numbers) and returns the same kind.
They are checked against ``pinocchio.aba`` in ``tests/test_rigid_body.py``.
"""

from __future__ import annotations

from collections.abc import Iterable

import casadi as ca

__all__ = [
    "rotation_rpy",
    "euler_rate_matrix",
    "euler_rates",
    "newton_euler",
    "contact_accelerations",
]


def rotation_rpy(rpy: ca.SX) -> ca.SX:
    """World-from-body rotation ``Rz(psi) Ry(theta) Rx(phi)`` of ``rpy = [phi, theta, psi]``
    (rad)."""
    phi, theta, psi = rpy[0], rpy[1], rpy[2]
    cf, sf = ca.cos(phi), ca.sin(phi)
    ct, st = ca.cos(theta), ca.sin(theta)
    cp, sp = ca.cos(psi), ca.sin(psi)
    return ca.vertcat(
        ca.horzcat(cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf),
        ca.horzcat(sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf),
        ca.horzcat(-st, ct * sf, ct * cf),
    )


def euler_rate_matrix(rpy: ca.SX) -> ca.SX:
    """The paper's ``T(Phi)`` with ``Omega = T(Phi) dPhi/dt`` (body angular velocity, rad/s)."""
    phi, theta = rpy[0], rpy[1]
    cf, sf = ca.cos(phi), ca.sin(phi)
    ct, st = ca.cos(theta), ca.sin(theta)
    return ca.vertcat(
        ca.horzcat(1, 0, -st),
        ca.horzcat(0, cf, ct * sf),
        ca.horzcat(0, -sf, ct * cf),
    )


def euler_rates(rpy: ca.SX, omega: ca.SX) -> ca.SX:
    """``dPhi/dt = T(Phi)^-1 Omega`` in closed form (singular at ``cos(theta) = 0``)."""
    phi, theta = rpy[0], rpy[1]
    cf, sf = ca.cos(phi), ca.sin(phi)
    ct, tt = ca.cos(theta), ca.tan(theta)
    p, q, r = omega[0], omega[1], omega[2]
    return ca.vertcat(
        p + (q * sf + r * cf) * tt,
        q * cf - r * sf,
        (q * sf + r * cf) / ct,
    )


def newton_euler(
    mass: float | ca.SX,
    com: ca.SX | ca.DM,
    inertia_com: ca.SX | ca.DM,
    gravity: float | ca.SX,
    rotation: ca.SX,
    omega: ca.SX,
    force_body: ca.SX,
    torque_body: ca.SX,
) -> tuple[ca.SX, ca.SX]:
    """Accelerations of one rigid body under a body-frame wrench and gravity.

    Parameters
    ----------
    mass : total mass (kg).
    com : centre of mass in the body frame (m); the body origin need not be the CoM.
    inertia_com : 3x3 inertia about the CoM in body axes (kg m^2).
    gravity : magnitude g (m/s^2), acting along world ``-z``.
    rotation : world-from-body rotation.
    omega : body angular velocity, body frame (rad/s).
    force_body, torque_body : applied force (N) and torque about the body **origin** (N m),
        both in body axes, gravity excluded.

    Returns
    -------
    (acc, omega_dot) : world-frame acceleration of the body origin (m/s^2) and body-frame
        angular acceleration (rad/s^2).
    """
    com = ca.vertcat(com)
    torque_com = torque_body - ca.cross(com, force_body)
    omega_dot = ca.solve(inertia_com, torque_com - ca.cross(omega, ca.mtimes(inertia_com, omega)))
    acc_com = ca.mtimes(rotation, force_body) / mass - ca.vertcat(0, 0, gravity)
    transport = ca.cross(omega_dot, com) + ca.cross(omega, ca.cross(omega, com))
    return acc_com - ca.mtimes(rotation, transport), omega_dot


def contact_accelerations(mass: float | ca.SX, inertia_com: ca.SX | ca.DM, rotation: ca.SX,
                          force: ca.SX, tip: Iterable[float]) -> tuple[ca.SX, ca.SX]:
    """What a contact force ``force`` (N, world frame, on the body at the body-frame point
    ``tip`` about the CoM, m) adds to the accelerations: the world-frame ``F / m`` (m/s^2) and
    the body-frame ``J^-1 (tip x R^T F)`` (rad/s^2) of the wrench ``(R^T F, tip x R^T F)``
    (:func:`newton_euler` without gravity and gyroscopic term: those are the body's own)."""
    force_body = ca.mtimes(rotation.T, force)
    return newton_euler(mass, ca.DM.zeros(3), inertia_com, 0.0, rotation, ca.SX.zeros(3),
                        force_body, ca.cross(ca.DM([float(v) for v in tip]), force_body))

"""PX4's frames (world NED, body FRD) and the tool's (world ENU, body FLU), converted exactly.

PX4 logs positions and velocities in a local **NED** frame (x north, y east, z down), attitude
as the quaternion ``q = [w, x, y, z]`` of the rotation from body **FRD** (x forward, y right,
z down) to NED, and body rates, thrust and torque set-points in FRD. The tool's models use a
world frame with z **up** and a body frame with z up along the thrust (FLU): the tool reads a
log in **ENU** (x east, y north, z up; ROS REP 103, the MAVROS convention) and body **FLU**::

    p_enu = C p_ned,  C = [[0, 1, 0], [1, 0, 0], [0, 0, -1]]     (C = C^T = C^-1, det C = 1)
    R_enu_flu = C R_ned_frd B,  B = diag(1, -1, -1)              (B = Rx(pi), body FRD <-> FLU)
    w_flu = B w_frd,  tau_flu = B tau_frd,  f3 (along +z_flu) = -F_z_frd
    psi_enu = pi/2 - psi_ned (yaw rates and accelerations change sign)

RPY angles are the paper's ``R = Rz(psi) Ry(theta) Rx(phi)`` of ``R_enu_flu``. Every function
here is its own inverse's partner: ``*_to_px4`` undoes ``*_from_px4`` (tested both ways).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["C_ENU_NED", "B_FLU_FRD", "world_from_ned", "world_to_ned", "body_from_frd",
           "body_to_frd", "rpy_from_px4_quaternion", "rpy_to_px4_quaternion", "yaw_from_ned",
           "yaw_to_ned", "rotation_matrix_rpy", "reference_slots_ned"]

C_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
B_FLU_FRD = np.diag([1.0, -1.0, -1.0])


def world_from_ned(v: np.ndarray) -> np.ndarray:
    """(N, 3) NED vectors (m, m/s, ...) -> ENU."""
    return np.asarray(v, float) @ C_ENU_NED.T


def world_to_ned(v: np.ndarray) -> np.ndarray:
    """(N, 3) ENU vectors -> NED (the same matrix: ``C`` is an involution)."""
    return np.asarray(v, float) @ C_ENU_NED.T


def body_from_frd(v: np.ndarray) -> np.ndarray:
    """(N, 3) body FRD vectors (rad/s, N m, N) -> FLU."""
    return np.asarray(v, float) @ B_FLU_FRD.T


def body_to_frd(v: np.ndarray) -> np.ndarray:
    """(N, 3) body FLU vectors -> FRD."""
    return np.asarray(v, float) @ B_FLU_FRD.T


def rotation_matrix_rpy(rpy: np.ndarray) -> np.ndarray:
    """(N, 3, 3) world-from-body ``Rz(psi) Ry(theta) Rx(phi)`` of (N, 3) ``[phi, theta, psi]``."""
    return Rotation.from_euler("ZYX", np.asarray(rpy, float)[:, ::-1]).as_matrix()


def rpy_from_px4_quaternion(q: np.ndarray) -> np.ndarray:
    """(N, 4) PX4 quaternions ``[w, x, y, z]`` (FRD -> NED) -> (N, 3) tool RPY (rad, ENU/FLU)."""
    q = np.asarray(q, float)
    R_ned_frd = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    R = C_ENU_NED @ R_ned_frd @ B_FLU_FRD
    return Rotation.from_matrix(R).as_euler("ZYX")[:, ::-1]


def rpy_to_px4_quaternion(rpy: np.ndarray) -> np.ndarray:
    """(N, 3) tool RPY -> (N, 4) PX4 quaternions ``[w, x, y, z]`` with ``w >= 0``."""
    R_ned_frd = C_ENU_NED @ rotation_matrix_rpy(rpy) @ B_FLU_FRD
    q = Rotation.from_matrix(R_ned_frd).as_quat()[:, [3, 0, 1, 2]]
    return q * np.where(q[:, :1] < 0.0, -1.0, 1.0)


def yaw_from_ned(psi_ned: np.ndarray) -> np.ndarray:
    """PX4 yaw (rad, from north towards east) -> tool yaw (from east towards north), wrapped."""
    psi = np.pi / 2 - np.asarray(psi_ned, float)
    return np.arctan2(np.sin(psi), np.cos(psi))


def yaw_to_ned(psi: np.ndarray) -> np.ndarray:
    """Tool yaw -> PX4 yaw, wrapped to [-pi, pi]."""
    return yaw_from_ned(psi)


def reference_slots_ned(slots: np.ndarray) -> np.ndarray:
    """(N, 15) internal reference slots ``[vx^(0..3), vy^(0..3), vz^(0..3), psi^(0..2)]`` between
    ENU and NED (the map is its own inverse): velocity derivatives by ``C``, yaw by
    ``pi/2 - psi`` and sign-flipped yaw derivatives."""
    s = np.asarray(slots, float)
    out = np.empty_like(s)
    v = s[:, :12].reshape(-1, 3, 4)                      # (N, axis, order)
    out[:, :12] = np.einsum("ij,njk->nik", C_ENU_NED, v).reshape(-1, 12)
    out[:, 12] = yaw_from_ned(s[:, 12])
    out[:, 13:] = -s[:, 13:]
    return out

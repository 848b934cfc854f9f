"""PX4 NED/FRD <-> tool ENU/FLU: both directions, and one physical vector seen in both frames."""

import numpy as np
from scipy.spatial.transform import Rotation

from ioext_pin.flightlog import frames


def _rpy(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-1.2, 1.2, n), rng.uniform(-1.2, 1.2, n),
                            rng.uniform(-np.pi, np.pi, n)])


def test_attitude_round_trips_both_ways():
    rpy = _rpy(200)
    back = frames.rpy_from_px4_quaternion(frames.rpy_to_px4_quaternion(rpy))
    assert np.allclose(back, rpy, atol=1e-12)
    q = Rotation.random(200, random_state=1).as_quat()[:, [3, 0, 1, 2]]
    q *= np.where(q[:, :1] < 0, -1, 1)
    assert np.allclose(frames.rpy_to_px4_quaternion(frames.rpy_from_px4_quaternion(q)), q,
                       atol=1e-12)


def test_one_physical_vector_in_both_frames():
    """A body vector given in FRD and rotated to NED is the same arrow as the FLU vector rotated
    to ENU: R_enu_flu (B v) == C (R_ned_frd v); independent of the RPY extraction."""
    rng = np.random.default_rng(2)
    q = Rotation.random(50, random_state=3).as_quat()           # scipy order x, y, z, w
    R_ned = Rotation.from_quat(q).as_matrix()
    rpy = frames.rpy_from_px4_quaternion(q[:, [3, 0, 1, 2]])
    R_enu = frames.rotation_matrix_rpy(rpy)
    for k in range(50):
        v = rng.normal(size=3)
        assert np.allclose(R_enu[k] @ frames.body_from_frd(v[None])[0],
                           frames.world_from_ned((R_ned[k] @ v)[None])[0], atol=1e-12)


def test_known_attitudes():
    # level, nose north (PX4 q = identity): tool yaw = +90 deg (north is ENU +y), no roll/pitch
    assert np.allclose(frames.rpy_from_px4_quaternion(np.array([[1.0, 0, 0, 0]])),
                       [[0, 0, np.pi / 2]], atol=1e-12)
    # nose east in NED (yaw +90 deg about down) is tool yaw 0
    q = Rotation.from_euler("z", 90, degrees=True).as_quat()[[3, 0, 1, 2]]
    assert np.allclose(frames.rpy_from_px4_quaternion(q[None]), 0.0, atol=1e-12)
    # PX4 nose-up pitch (positive about FRD y = right) is tool pitch about FLU y = left: negative
    q = Rotation.from_euler("y", 10, degrees=True).as_quat()[[3, 0, 1, 2]]
    rpy = frames.rpy_from_px4_quaternion(q[None])[0]
    assert np.isclose(rpy[1], -np.radians(10)) and np.isclose(rpy[0], 0, atol=1e-12)


def test_vectors_yaw_and_reference_slots_are_involutions():
    rng = np.random.default_rng(4)
    v = rng.normal(size=(20, 3))
    assert np.allclose(frames.world_to_ned(frames.world_from_ned(v)), v)
    assert np.allclose(frames.world_from_ned(np.array([[1.0, 2.0, 3.0]])), [[2.0, 1.0, -3.0]])
    assert np.allclose(frames.body_from_frd(np.array([[1.0, 2.0, 3.0]])), [[1.0, -2.0, -3.0]])
    psi = rng.uniform(-np.pi, np.pi, 20)
    assert np.allclose(np.cos(frames.yaw_to_ned(frames.yaw_from_ned(psi))), np.cos(psi))
    slots = rng.normal(size=(20, 15))
    slots[:, 12] = psi
    back = frames.reference_slots_ned(frames.reference_slots_ned(slots))
    assert np.allclose(back, slots)
    ned = frames.reference_slots_ned(slots)
    assert np.allclose(ned[:, [0, 4, 8]], frames.world_to_ned(slots[:, [0, 4, 8]]))
    assert np.allclose(ned[:, 14], -slots[:, 14])

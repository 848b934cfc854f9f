"""The mount study states its failing set from the closed form and the nominal mounting's
distance from it (:func:`ioext_pin.gamma.mounting.coplanar_distance`), checked by rotating the
axis by that angle (independent: the mixed product vanishes there and not before)."""

from __future__ import annotations

import numpy as np
import pytest

from ioext_pin.gamma.mounting import coplanar_distance


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


@pytest.mark.parametrize("seed", range(5))
def test_rotating_by_the_distance_reaches_the_coplanar_set(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a1, a2 = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
    d = np.radians(coplanar_distance(a1, a2))
    e3 = np.array([0.0, 0.0, 1.0])
    # which axis is moved: the one with the longer lever |a x e3|
    moved, fixed = (a2, a1) if np.linalg.norm(np.cross(a1, e3)) >= np.linalg.norm(
        np.cross(a2, e3)) else (a1, a2)
    normal = np.cross(fixed, e3)
    normal /= np.linalg.norm(normal)
    # rotate `moved` towards the plane of (fixed, e3) about the axis normal x moved
    axis = np.cross(normal, moved) * np.sign(np.dot(moved, normal))
    reached = _rot(axis, d) @ moved
    assert abs(np.dot(e3, np.cross(fixed, reached))) <= 1e-9
    # a smaller rotation (of either axis, in any direction) does not reach it
    t0 = np.sign(np.dot(e3, np.cross(a1, a2)))
    for _ in range(500):
        R = _rot(rng.normal(size=3), 0.999 * d)
        assert np.sign(np.dot(e3, np.cross(R @ a1, a2))) == t0
        assert np.sign(np.dot(e3, np.cross(a1, R @ a2))) == t0


def test_bundled_mounting_is_90_degrees_from_failing() -> None:
    assert coplanar_distance(np.array([1.0, 0, 0]), np.array([0, 1.0, 0])) == pytest.approx(90.0)
    assert coplanar_distance(np.array([1.0, 0, 0]), np.array([1.0, 0, 0])) == 0.0

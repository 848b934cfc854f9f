"""Multi-start worst-case search: known answers, and better than sampling on Quad-IO."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from ioext_pin.errors import ConfigError
from ioext_pin.gamma.worst_case import find_worst_case, problem_worst_case
from ioext_pin.platforms.quadrotor import load_problem


def bowl(center: np.ndarray, floor: float) -> ca.Function:
    """sigma_min = floor + sum w_i (x_i - c_i)^2 (below the other singular values 1, 2)."""
    x = ca.SX.sym("x", center.size)
    w = np.linspace(1.0, 3.0, center.size)
    s = floor + ca.sum1(ca.DM(w) * (x - ca.DM(center)) ** 2)
    R = ca.DM([[0.8, -0.6, 0.0], [0.6, 0.8, 0.0], [0.0, 0.0, 1.0]])
    return ca.Function("bowl", [x], [R @ ca.diag(ca.vertcat(s, 1 + s, 2 + s)) @ R.T])


def test_known_minimum_inside_the_box_that_sampling_misses():
    center = np.array([0.31, -0.42, 0.17, 0.55, -0.23, 0.08])
    lo, hi = -np.ones(6), np.ones(6)
    result = find_worst_case(bowl(center, 0.05), lo, hi, samples=2000, starts=4, seed=3)
    assert result.value == pytest.approx(0.05, abs=1e-9)
    np.testing.assert_allclose(list(result.state.values()), center, atol=1e-4)
    assert result.sampled_value > 0.1               # uniform samples stay far from the well
    assert result.improves_on_sampling and result.at_bounds == ()
    assert result.seed == 3 and result.sampled == 2000 + result.evaluations


def test_known_maximum_condition_number_on_a_corner():
    """cond = (1 + 4 (x0 + 1)^2) / (0.5 + (x1 - 1)^2) on [-1, 1]^2: largest at x = (1, 1)."""
    x = ca.SX.sym("x", 2)
    M = ca.diag(ca.vertcat(1 + 4 * (x[0] + 1) ** 2, 0.5 + (x[1] - 1) ** 2))
    result = find_worst_case(ca.Function("c", [x], [M]), [-1, -1], [1, 1], metric="cond",
                             samples=50, starts=3, seed=1, names=("a", "b"))
    assert result.value == pytest.approx(34.0, rel=1e-9)
    assert result.state == pytest.approx({"a": 1.0, "b": 1.0})
    assert set(result.at_bounds) == {"a", "b"}


def test_quad_io_worst_case_beats_sampling_with_the_same_budget():
    result = problem_worst_case(load_problem(), samples=5000, starts=8, seed=0)
    assert result.improves_on_sampling
    assert result.value < 0.995 * result.sampled_value
    assert {"theta", "f3"} <= set(result.at_bounds)      # the worst states sit on the faces
    assert result.state["f3"] == pytest.approx(2.0 * 2.25 * 9.81)
    assert set(result.to_dict()) >= {"value", "state", "sampled_value", "seed", "evaluations"}


def test_bad_arguments():
    fn = bowl(np.zeros(2), 0.1)
    with pytest.raises(ConfigError, match="metric"):
        find_worst_case(fn, [-1, -1], [1, 1], metric="trace")
    with pytest.raises(ConfigError, match="bounds"):
        find_worst_case(fn, [1, -1], [-1, 1])

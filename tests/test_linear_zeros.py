"""Tip-velocity zero dynamics of Quad and Quad-IO at hover."""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest

from ioext_pin.errors import ConfigError
from ioext_pin.linear.zeros import tip_velocity_system, tip_zeros
from ioext_pin.platforms.model import bundled_platform, load_platform
from ioext_pin.platforms.quadrotor import build_problem

TOOL = load_platform(bundled_platform("quad_io_tool"))
PROBLEM = build_problem(TOOL)


def _with_tip(z: float):
    return dataclasses.replace(TOOL, tip=np.array([0.0, 0.5, z]))


def test_horizontal_tool_has_no_zeros_on_either_platform():
    for kind in ("quad", "quad-io"):
        z = tip_zeros(PROBLEM, TOOL, kind)
        assert z.zeros.size == 0 and z.to_dict()["minimum_phase"]


@pytest.mark.parametrize("height", [-0.2, 0.1])
def test_vertical_offset_gives_the_pendulum_zeros_on_the_quad_only(height):
    quad = tip_zeros(PROBLEM, _with_tip(height), "quad")
    root = np.sqrt(TOOL.gravity / abs(height))      # s^2 = g / rz (hand derivation)
    expected = np.array([root, root, -root, -root]) * (1.0 if height < 0 else 1j)
    np.testing.assert_allclose(np.sort_complex(quad.zeros), np.sort_complex(expected), atol=1e-8)
    assert quad.nonminimum_phase.size == (2 if height < 0 else 0)
    assert quad.marginal.size == (0 if height < 0 else 4)
    assert tip_zeros(PROBLEM, _with_tip(height), "quad-io").zeros.size == 0


def test_zeros_do_not_depend_on_the_internal_controller():
    platform = _with_tip(-0.2)
    for kind in ("quad", "quad-io"):
        compact = tip_zeros(PROBLEM, platform, kind).zeros
        raw = control.zeros(tip_velocity_system(PROBLEM, platform, kind, raw_inputs=True))
        np.testing.assert_allclose(np.sort_complex(raw), compact, atol=1e-8)


def test_needs_a_tool():
    with pytest.raises(ConfigError, match="tool"):
        tip_zeros(PROBLEM, dataclasses.replace(TOOL, tip=None), "quad")

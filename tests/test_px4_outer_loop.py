"""analysis/px4_outer_loop.py (issue 29 item 4): the exact outer loop of the PX4 composite flown
over PX4's discrete cascade, 7 s of Scenario 1 with the paper's noise: with poles at -6 it holds
roll and pitch near zero and tracks the velocity; with the default poles -3 it goes singular
(the failure the docs report)."""

from __future__ import annotations

import pytest
from _analysis import analysis_module

from ioext_pin.platforms.model import load_platform
from ioext_pin.px4.composite import build_composite
from ioext_pin.px4.parameters import Px4Parameters


@pytest.fixture(scope="module")
def study():
    return analysis_module("px4_outer_loop")


def test_exact_loop_over_px4(study) -> None:
    model = load_platform(None)
    params = Px4Parameters.from_mapping({"MPC_USE_HTE": 0.0}, "test")
    problem = build_composite(model, params)
    fast = study.fly(model, model, params, "exact", 0, 7.0, problem, 4, 6.0)
    assert fast["status"] == "completed"
    assert fast["rms_roll_pitch_deg"] < 1.0 and fast["rms_velocity_error"] < 0.2
    alone = study.fly(model, model, params, "px4", 0, 7.0)
    assert alone["status"] == "completed" and alone["rms_roll_pitch_deg"] > fast[
        "rms_roll_pitch_deg"]
    slow = study.fly(model, model, params, "exact", 0, 7.0, problem, 4, 3.0)
    assert slow["status"].startswith(("singular", "diverged"))

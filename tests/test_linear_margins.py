"""The closed loop at hover as a python-control StateSpace, and its plant-input margins."""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest

from ioext_pin.linear.loop import ClosedLoop, hover_reference
from ioext_pin.linear.margins import closed_loop_system, plant_input_margins
from ioext_pin.linear.modes import match_poles
from ioext_pin.sim.scenario import load_scenario


@pytest.fixture(scope="module", params=["quad-io", "quad"])
def hover(request):
    loop = ClosedLoop(request.param, load_scenario("scenario1").replace(
        reference=hover_reference()))
    X = loop.hover_state()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)      # python-control on pole-zero
        return loop, X, closed_loop_system(loop, X), plant_input_margins(
            closed_loop_system(loop, X))


def test_state_space_is_the_loops_jacobian_with_named_signals(hover):
    loop, X, sys, _ = hover
    F_X, _ = loop.jacobian(X, 0.0)                 # the loop's own CasADi model
    assert np.abs(sys.A - F_X).max() < 1e-9
    assert match_poles(loop.designed.poles, sys.poles()).error < 1e-6
    assert sys.input_labels[:4] == ["d_v1_vx", "d_v1_vy", "d_v1_vz", "d_v1_psi"]
    assert "delta[0]" in sys.input_labels and "vx" in sys.output_labels
    assert "v1_vx_in" in sys.output_labels
    block = sys[["vx", "vy"], ["d_v1_vx"]]          # one call to a sub-system
    assert control.frequency_response(block, [1.0]).magnitude.shape == (2, 1, 1)


def test_input_sensitivity_is_one_over_one_plus_the_return_ratio(hover):
    """Independent of the margins' construction: S_kk from the closed loop vs 1 / (1 + L_k)."""
    _, _, sys, _ = hover
    k = sys.input_labels.index("d_v1_vx")
    j = sys.output_labels.index("v1_vx_in")
    b, c = sys.B[:, [k]], sys.C[[j]]
    L = control.ss(sys.A - b @ c, b, -c, 0.0)
    others_closed = control.ss(sys.A, b, c, 1.0)    # d -> total plant input, all loops closed
    for w in (0.3, 2.0, 9.0):
        s_kk = complex(np.squeeze(others_closed(1j * w)))
        assert s_kk == pytest.approx(1.0 / (1.0 + complex(np.squeeze(L(1j * w)))), rel=1e-8)


def test_gain_margin_puts_a_pole_on_the_imaginary_axis(hover):
    _, _, sys, margins = hover
    m = margins["channels"]["v1_vx"]
    assert m["phase_margin_deg"] > 30.0
    k = sys.input_labels.index("d_v1_vx")
    j = sys.output_labels.index("v1_vx_in")
    b, c = sys.B[:, [k]], sys.C[[j]]
    scaled = sys.A - b @ c + m["gain_margin"] * b @ c
    poles = np.linalg.eigvals(scaled)
    assert np.min(np.abs(poles - 1j * m["phase_crossover_rad_s"])) < 1e-6
    assert margins["input_sensitivity_peak"] >= 1.0 - 1e-4       # S -> 1 at high frequency
    assert margins["disturbance_to_output_peak"] > 0.0

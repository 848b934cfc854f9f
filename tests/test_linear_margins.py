"""The closed loop at hover as a python-control StateSpace, and its plant-input margins."""

from __future__ import annotations

import json
import math
import warnings

import control
import numpy as np
import pytest

from ioext_pin.linear.loop import ClosedLoop, hover_reference
from _platforms import tilted_platform
from ioext_pin.linear.margins import (MARGIN_FLOOR_RAD_S, channel_loop, closed_loop_system,
                                      plant_input_margins)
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
    b, c = channel_loop(sys, "v1_vx")
    scaled = sys.A - b @ c + m["gain_margin"] * b @ c
    poles = np.linalg.eigvals(scaled)
    assert np.min(np.abs(poles - 1j * m["phase_crossover_rad_s"])) < 1e-6
    assert margins["input_sensitivity_peak"] >= 1.0 - 1e-4       # S -> 1 at high frequency
    assert margins["disturbance_to_output_peak"] > 0.0


def _unstable(A: np.ndarray) -> bool:
    """An eigenvalue in the open right half-plane; the structural modes at the origin (the
    positions, unobservable from y) and their rounding (|Re| ~ 1e-14) are not."""
    return bool(np.linalg.eigvals(A).real.max() > 1e-7)


def _scanned_gain_margin(sys, channel: str) -> tuple[float | None, float | None]:
    """Independent of python-control: the loop with channel ``channel``'s gain scaled by ``k``
    is ``A - b c + k b c``; scan k on a log grid from 1 down to 1e-4 and up to 1e4 for the first
    unstable k and bisect it. Returns (lower, upper) destabilizing gains, None where none."""
    b, c = channel_loop(sys, channel)
    A0 = sys.A - b @ c

    def unstable(k: float) -> bool:
        return _unstable(A0 + k * b @ c)

    assert not unstable(1.0)
    found = []
    for grid in (np.logspace(0, -4, 161), np.logspace(0, 4, 161)):
        hit = next((i for i, k in enumerate(grid) if unstable(k)), None)
        if hit is None:
            found.append(None)
            continue
        lo, hi = grid[hit - 1], grid[hit]           # stable, unstable
        for _ in range(60):
            mid = math.sqrt(lo * hi)
            lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
        found.append(float(math.sqrt(lo * hi)))
    return found[0], found[1]


def _check_margins_against_the_scan(sys, margins) -> list[str]:
    checked = []
    for channel, m in margins["channels"].items():
        lower, upper = _scanned_gain_margin(sys, channel)
        gm = m["gain_margin"]
        if gm is None:
            assert lower is None and upper is None, (channel, lower, upper)
            assert "no phase crossover" in m["gain_margin_reason"]
        else:
            scanned = lower if gm < 1 else upper
            assert scanned == pytest.approx(gm, rel=1e-6), (channel, gm, lower, upper)
        assert all(w < MARGIN_FLOOR_RAD_S for w in m["phase_crossovers_discarded_rad_s"])
        checked.append(channel)
    return checked


def test_gain_margins_match_an_eigenvalue_scan_of_the_loop_gain(hover):
    """No 4e-15 gain margins from the integrators' numerically split poles: every reported gain
    margin is where the scanned closed loop turns unstable; a null one never turns unstable."""
    _, _, sys, margins = hover
    checked = _check_margins_against_the_scan(sys, margins)
    assert {"v1_vy", "v1_vz", "v1_psi"} <= set(checked)
    for name in ("v1_vy", "v1_vz"):
        if "quad-io" in sys.name:                       # the double integrator of v1_vy / v1_vz
            m = margins["channels"][name]
            assert m["gain_margin"] is None and m["phase_crossovers_discarded_rad_s"]
    json.loads(json.dumps(margins, allow_nan=False))


def test_gain_margins_on_a_platform_that_is_not_ours(tmp_path):
    path = tilted_platform(tmp_path)
    scenario = load_scenario("scenario1", [f"platform={path}"])
    loop = ClosedLoop("quad-io", scenario.replace(reference=hover_reference()))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        sys = closed_loop_system(loop, loop.hover_state())
        margins = plant_input_margins(sys)
    assert len(_check_margins_against_the_scan(sys, margins)) == 6


def test_scaled_input_sensitivity_peak_is_the_scaled_loops_own(hover):
    """The scaled peak is what python-control's frequency response of ``D S D^-1`` gives at the
    reported scaling (an independent evaluation), never above the unscaled peak (D = I is a
    candidate), and close to 1 or above (S tends to I at high frequency)."""
    _, _, sys, margins = hover
    scaling = margins["input_scaling"]
    names = list(scaling)
    d = np.array([scaling[n] for n in names])
    assert d.max() == 1.0 and np.all(d > 0)
    inputs = [sys.input_labels.index(f"d_{n}") for n in names]
    outputs = [sys.output_labels.index(f"{n}_in") for n in names]
    scaled = control.ss(sys.A, sys.B[:, inputs] / d, d[:, None] * sys.C[outputs],
                        d[:, None] * sys.D[np.ix_(outputs, inputs)] / d)
    w = np.logspace(-3, 3, 600)
    response = scaled(1j * w)
    peak = max(np.linalg.svd(response[:, :, k], compute_uv=False)[0] for k in range(len(w)))
    assert margins["input_sensitivity_peak_scaled"] == pytest.approx(peak, rel=1e-9)
    assert margins["input_sensitivity_peak_scaled"] <= margins["input_sensitivity_peak"] * (
        1 + 1e-9)
    assert margins["input_sensitivity_peak_scaled"] >= 0.99     # S(jw) -> I as w grows

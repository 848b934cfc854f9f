"""Robustness: steady-state error predicted (linearization, final value) vs simulated, stability
boundary by bisection, pole migration."""

from __future__ import annotations

import numpy as np
import pytest

from ioext_pin.linear import robustness as R
from ioext_pin.linear.loop import ClosedLoop, hover_reference
from ioext_pin.linear.modes import match_poles
from ioext_pin.sim.scenario import load_scenario

SC = load_scenario("scenario1")
G = 9.81
#: tolerance of predicted vs simulated vz bias (m/s): the hover prediction applied to the
#: Lissajous run, whose vz channel sees the horizontal manoeuvre only through round-off
VZ_TOL = 1e-3


def _hover(kind: str, integral: bool = False) -> ClosedLoop:
    return ClosedLoop(kind, SC.replace(integral=integral, reference=hover_reference()))


@pytest.mark.parametrize("kind, integral", [("quad-io", False), ("quad-io", True),
                                            ("quad", False)])
def test_predicted_vz_bias_matches_the_simulator(kind, integral):
    loop = _hover(kind, integral)
    vz = loop.output_names.index("vz")
    dm = 0.1
    predicted = R.predicted_steady_state_error(loop, dm)[vz]
    simulated = R.simulated_steady_state_error(SC.replace(integral=integral), kind, dm)[vz]
    assert predicted == pytest.approx(simulated, abs=VZ_TOL)
    # independent hand derivation: the controller's model sees vz' = dm g at the true trim, so
    # L0 e + L1 (-dm g) = 0 -> e_ss = L1 g dm / L0 (internal gains K for the plain Quad)
    gains = loop.gains.gains[vz]
    expected = 0.0 if integral else gains[1] * G * dm / gains[0]
    assert predicted == pytest.approx(expected, abs=1e-9)
    assert R.equilibrium_steady_state_error(loop, dm)[vz] == pytest.approx(expected, abs=1e-9)


def test_bisection_finds_a_known_boundary():
    b = R.stability_boundary(lambda s: abs(s) - 0.3 - (0.1 if s < 0 else 0.0), -0.95, 0.95,
                             grid=11, tol=1e-6)
    assert b.upper == pytest.approx(0.3, abs=2e-6)
    assert b.lower == pytest.approx(-0.4, abs=2e-6)
    stable = R.stability_boundary(lambda s: -1.0 + s ** 2, -0.5, 0.5, grid=5)
    assert stable.stable_over_range and stable.max_real_part == pytest.approx(-0.75)


def test_quad_io_mass_boundary_is_bracketed():
    loop = _hover("quad-io")
    f = lambda s: R.max_real_part(loop, s)  # noqa: E731
    inside = R.stability_boundary(f, -0.5, 0.5, grid=5)
    assert inside.stable_over_range and inside.max_real_part < 0.0
    wide = R.stability_boundary(f, -0.95, 0.95, grid=9, tol=1e-3)
    assert wide.lower is not None and wide.upper is None
    assert f(wide.lower) >= 0.0 > f(wide.lower + 2e-3)


def test_mass_migration_leaves_the_designed_poles_at_zero_mismatch():
    loop = _hover("quad-io")
    poles = R.mass_migration(loop, [0.0, 0.3])
    assert match_poles(loop.designed.poles, poles[0]).spread < 1e-9
    assert np.max(np.abs(poles[1] - poles[0])) > 0.1
    directions = np.eye(3)[None] * 1.0
    inertia = R.inertia_migration(loop, [0.0, 0.4], directions)
    assert match_poles(loop.designed.poles, inertia[0, 0]).spread < 1e-9
    assert np.max(inertia[0, 1].real) < 0.0

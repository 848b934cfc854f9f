"""Designed error dynamics: poles, damping and responses against independent computations."""

from __future__ import annotations

import control
import numpy as np
import pytest

from ioext_pin.engine.tracking import TrackingGains
from ioext_pin.errors import GainError
from ioext_pin.linear.design import designed_error_dynamics, error_state_names

NAMES = ("vx", "vy", "vz", "psi", "phi", "theta")
RHO = (3, 3, 3, 2, 2, 2)


@pytest.mark.parametrize("integral", [(), NAMES])
def test_poles_are_the_roots_of_the_paper_polynomials(integral):
    gains = TrackingGains.defaults(NAMES, RHO, integral_on=integral)
    designed = designed_error_dynamics(gains)
    expected = []
    for row, li in zip(gains.gains, gains.integral):
        # independent: s^r + L_{r-1} s^{r-1} + ... (+ L_I / s) written out by hand
        coeffs = [1.0, *row[::-1]] + ([li] if li else [])
        expected += list(np.roots(coeffs))
    np.testing.assert_allclose(np.sort_complex(np.array(expected)), designed.poles, atol=1e-9)
    assert designed.system.nstates == sum(RHO) + len(integral)
    assert designed.state_names[:4 if integral else 3] == (
        ("zeta_vx", "e_vx", "de_vx", "d2e_vx") if integral else ("e_vx", "de_vx", "d2e_vx"))


def test_paper_gains_give_the_expected_velocity_poles():
    gains = TrackingGains.defaults(NAMES, RHO)
    poles = designed_error_dynamics(gains).poles
    for p in poles:    # every pole is a root of s^3+7.5s^2+20s+30 or s^2+15s+32
        residual = min(abs(p ** 3 + 7.5 * p ** 2 + 20 * p + 30), abs(p ** 2 + 15 * p + 32))
        assert residual < 1e-9


def test_damping_from_control_damp_matches_pole_geometry():
    designed = designed_error_dynamics(TrackingGains.defaults(NAMES, RHO))
    for row in designed.damping():
        p = complex(*row["pole"])
        assert row["wn"] == pytest.approx(abs(p), rel=1e-12)
        assert row["zeta"] == pytest.approx(-p.real / abs(p), rel=1e-12)


def test_step_disturbance_steady_state_and_initial_error():
    t = np.linspace(0.0, 20.0, 2001)
    plain = designed_error_dynamics(TrackingGains.defaults(NAMES, RHO))
    integral = designed_error_dynamics(TrackingGains.defaults(NAMES, RHO, integral_on=NAMES))
    out = np.asarray(plain.step(t).outputs)
    # final-value theorem: e_ss = -d / L_0 without integral action, 0 with it
    for i, row in enumerate(plain.gains.gains):
        assert out[i, i, -1] == pytest.approx(-1.0 / row[0], rel=1e-6)
    np.testing.assert_allclose(np.diag(control.dcgain(integral.system)), 0.0, atol=1e-12)
    init = np.asarray(integral.initial(t).outputs)
    np.testing.assert_allclose(init[:, 0], 1.0)
    assert np.max(np.abs(init[:, -1])) < 1e-4


def test_non_hurwitz_gains_are_rejected():
    with pytest.raises(GainError, match="not Hurwitz"):
        designed_error_dynamics(TrackingGains(("vx",), ((30.0, -20.0, 7.5),)))
    with pytest.raises(GainError, match="integral"):
        TrackingGains(("vx",), ((30.0, 20.0, 7.5),), (1000.0,))


def test_state_names_follow_the_block_layout():
    gains = TrackingGains(("a", "b"), ((2.0, 3.0), (1.0,)), (0.5, 0.0))
    assert error_state_names(gains) == ("zeta_a", "e_a", "de_a", "e_b")

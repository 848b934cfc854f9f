"""References for the simulator: the identification excitation (analytic derivatives) and the
logged velocity / yaw with spline derivatives, both checked against independent derivatives."""

import numpy as np
import pytest

from ioext_pin.engine.envelope import Envelope
from ioext_pin.flightlog.excitation import identification_excitation
from ioext_pin.flightlog.record import FlightRecord
from ioext_pin.flightlog.trajectory import log_reference


@pytest.mark.slow
def test_excitation_derivatives_and_bounds():
    e = identification_excitation(duration=30.0, seed=3)
    t = np.linspace(0, 30, 300001)
    S = e.slots(t)
    dt = t[1] - t[0]
    for a in (0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13):      # order k vs finite difference of k - 1
        fd = np.gradient(S[:, a], dt)[5:-5]
        assert np.abs(fd - S[5:-5, a + 1]).max() < 1e-5 * (1 + np.abs(S[:, a + 1]).max())
    assert np.allclose(S[[0, -1]], 0.0, atol=1e-12)      # starts and ends at hover
    assert np.abs(S[:, 0]).max() == pytest.approx(1.5, rel=1e-3)
    env = Envelope.default().ranges
    assert np.abs(S[:, 8]).max() <= env["vz"].hi and np.abs(S[:, 12]).max() <= np.pi


def test_log_reference_matches_analytic_derivatives():
    t = np.arange(0, 20, 0.004)
    w = 0.7
    v = np.column_stack([np.sin(w * t), np.cos(w * t), 0.2 * np.sin(2 * w * t)])
    yaw = np.angle(np.exp(1j * 0.8 * t))                   # wrapped ramp: 0.8 rad/s
    rec = FlightRecord(t=t, position=np.zeros((len(t), 3)), velocity=v, rpy=np.zeros((len(t), 3)),
                       body_rates=np.zeros((len(t), 3)), thrust=np.full(len(t), 22.0),
                       thrust_full_scale=48.0, torque_full_scale=np.ones(3),
                       velocity_setpoint=v, yaw_setpoint=yaw)
    ref = log_reference(rec, cutoff_hz=20.0)
    inner = slice(250, -250)
    assert np.allclose(ref.slots[inner, 1], w * np.cos(w * t[inner]), atol=1e-4)
    assert np.allclose(ref.slots[inner, 3], -w ** 3 * np.cos(w * t[inner]), atol=2e-3)
    assert np.allclose(ref.slots[inner, 13], 0.8, atol=1e-4)     # unwrapped yaw rate
    assert np.allclose(ref.at([1.0])[0, 0], np.sin(w * 1.0), atol=1e-6)

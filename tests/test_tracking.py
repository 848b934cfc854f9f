"""Tracking gains (Hurwitz checks, integral action), the law w and the error-dynamics matrices."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ioext_pin.engine.tracking import (
    TrackingGains,
    characteristic_polynomial,
    default_gains,
    error_dynamics_matrices,
    tracking_law,
    tracking_law_fn,
)
from ioext_pin.errors import GainError

NAMES = ("vx", "vy", "vz", "psi", "phi", "theta")
RHO = (3, 3, 3, 2, 2, 2)


def test_paper_defaults():
    g = TrackingGains.defaults(NAMES, RHO)
    assert g.gains[0] == (30.0, 20.0, 7.5) and g.gains[3] == (32.0, 15.0)
    assert g.integral == (0.0,) * 6 and g.relative_degree == RHO
    np.testing.assert_allclose(characteristic_polynomial(g.gains[0]), [1, 7.5, 20, 30])
    np.testing.assert_allclose(np.poly(np.full(4, -3.0))[1:][::-1], default_gains(4))


@pytest.mark.parametrize("row", [(30.0, 20.0, 1.0), (-1.0, 3.0), (1.0, 0.0)])
def test_bad_gains_name_output_and_roots(row):
    gains = [default_gains(r) for r in RHO]
    idx = 1 if len(row) == 3 else 4
    gains[idx] = row
    with pytest.raises(GainError, match=rf"output {NAMES[idx]}: .* not Hurwitz \(roots "):
        TrackingGains(NAMES, tuple(gains))


def test_wrong_shapes_and_unknown_integral_output():
    with pytest.raises(GainError):
        TrackingGains(NAMES[:2], ((1.0,),))
    with pytest.raises(GainError, match="unknown outputs"):
        TrackingGains.defaults(NAMES, RHO, integral_on=("vw",))


def test_integral_action_default_and_check():
    g = TrackingGains.defaults(NAMES, RHO, integral_on=("vz", "psi"))
    assert g.integral_indices == (2, 3)
    for i in g.integral_indices:
        roots = np.roots(characteristic_polynomial(g.gains[i], g.integral[i]))
        assert roots.size == RHO[i] + 1 and np.max(roots.real) < 0
    # Routh bound for s^4 + 7.5 s^3 + 20 s^2 + 30 s + kI is kI < 64: 70 must be refused.
    with pytest.raises(GainError, match="vz with integral action"):
        TrackingGains.defaults(NAMES, RHO).with_integral({"vz": 70.0})
    TrackingGains.defaults(NAMES, RHO).with_integral({"vz": 60.0})


def test_law_numpy_matches_casadi():
    g = TrackingGains.defaults(NAMES, RHO, integral_on=("vz",))
    rng = np.random.default_rng(0)
    yd, y, zeta = rng.normal(size=21), rng.normal(size=15), rng.normal(size=1)
    w, zdot = tracking_law_fn(g)(yd, y, zeta)
    np.testing.assert_allclose(np.asarray(w).ravel(), tracking_law(g, yd, y, zeta), rtol=1e-14)
    assert float(zdot) == pytest.approx(yd[8] - y[6])
    # first output by hand: w = yd''' + 30 e + 20 e' + 7.5 e''
    e = yd[0:3] - y[0:3]
    by_hand = yd[3] + 30 * e[0] + 20 * e[1] + 7.5 * e[2]
    assert tracking_law(g, yd, y, zeta)[0] == pytest.approx(by_hand)


def test_error_dynamics_matrices_match_simulated_chain():
    g = TrackingGains.defaults(NAMES, RHO, integral_on=("psi",))
    A, B, C = error_dynamics_matrices(g)
    assert A.shape == (16, 16) and B.shape == (16, 6) and C.shape == (6, 16)
    eig = np.sort_complex(np.linalg.eigvals(A))
    roots = np.sort_complex(np.concatenate([np.roots(characteristic_polynomial(r, li))
                                            for r, li in zip(g.gains, g.integral)]))
    np.testing.assert_allclose(eig, roots, rtol=1e-8, atol=1e-8)
    # Independent: integrate y^(rho) = w + d with the law for yd = 0 and compare e = C eps.
    d = np.array([0.0, 0.0, 0.0, 0.3, 0.0, 0.0])
    rng = np.random.default_rng(1)
    y0 = rng.normal(size=15)

    def rhs(_, s):
        y, zeta = s[:15], s[15:]
        w = tracking_law(g, np.zeros(21), y, zeta)
        out, k = [], 0
        for i, r in enumerate(RHO):
            out.extend(y[k + 1:k + r])
            out.append(w[i] + d[i])
            k += r
        return np.concatenate([out, -y[[9]]])  # zeta' = yd - y for psi

    sol = solve_ivp(rhs, (0, 1.0), np.concatenate([y0, [0.0]]), rtol=1e-10, atol=1e-12)
    eps0 = np.concatenate([-y0[:9], [0.0], -y0[9:]])  # e = -y; zeta_psi precedes e_psi
    lin = solve_ivp(lambda _, e: A @ e + B @ d, (0, 1.0), eps0, rtol=1e-10, atol=1e-12)
    e_sim = -sol.y[[0, 3, 6, 9, 11, 13], -1]
    np.testing.assert_allclose(C @ lin.y[:, -1], e_sim, rtol=1e-6, atol=1e-8)

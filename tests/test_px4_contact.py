"""The PX4 composite with the measured contact force as a known input (the force task over PX4,
issue 29 item 4): its contact term by hand, relative degrees and Γ with the contact against the
contact-free composite and against finite differences, ``y^(rho) = w`` with a constant contact
force on the outputs alone, and the thrust integral's Hurwitz bound."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ioext_pin.platforms.model import load_platform
from ioext_pin.px4.composite import CONTACT_RATE_STATES, CONTACT_STATES, build_composite
from ioext_pin.px4.parameters import Px4Parameters
from ioext_pin.sim.px4_outer import thrust_gain_bound

TIP = (0.05, 0.5, -0.03)


@pytest.fixture(scope="module")
def platform():
    return load_platform(None)


@pytest.fixture(scope="module")
def pair(platform):
    params = Px4Parameters.from_mapping({"MPC_USE_HTE": 0.0}, "test")
    return build_composite(platform, params), build_composite(platform, params, contact_tip=TIP)


def _states(free, contact, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` states near hover where PX4's limits are inactive, in the contact-free layout and
    in the contact layout with a contact force of up to 3 N per axis and a rate of up to
    10 N/s (a push the loop meets without driving PX4 to its limits within 0.1 s)."""
    rng = np.random.default_rng(seed)
    lo, hi = free.default_envelope.bounds(free)
    near = free.hover_trim_state() + 0.2 * (hi - lo) / 2 * rng.uniform(-1, 1, (60, lo.size))
    near = near[free.limits_inactive(near)][:n]
    assert len(near) == n
    out = np.zeros((n, contact.n))
    for name in free.state_names:
        out[:, contact.state_names.index(name)] = near[:, free.state_names.index(name)]
    for name in CONTACT_STATES:
        out[:, contact.state_names.index(name)] = rng.uniform(-3.0, 3.0, n)
    for name in CONTACT_RATE_STATES:
        out[:, contact.state_names.index(name)] = rng.uniform(-10.0, 10.0, n)
    return near, out


def _rpy_matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    c, s = np.cos, np.sin
    rz = np.array([[c(psi), -s(psi), 0], [s(psi), c(psi), 0], [0, 0, 1]])
    ry = np.array([[c(theta), 0, s(theta)], [0, 1, 0], [-s(theta), 0, c(theta)]])
    rx = np.array([[1, 0, 0], [0, c(phi), -s(phi)], [0, s(phi), c(phi)]])
    return rz @ ry @ rx


def test_contact_term_by_hand(pair, platform) -> None:
    """The contact composite's drift less the contact-free one is, by hand: ``F / m`` on the
    velocity, ``J^-1 (tip x R^T F)`` on the body rates, ``2 pi MPC_VELD_LP`` times the NED
    ``F / m`` on PX4's filtered velocity derivative, the rate on the force, zero elsewhere
    (the force is a ramp)."""
    free, contact = pair
    near, states = _states(free, contact, 5, 1)
    names = contact.state_names
    w_v = 2 * math.pi * free.params.get("MPC_VELD_LP")
    J = np.asarray(platform.inertia, float)
    for x0, x in zip(near, states):
        diff = np.asarray(contact.f_fn(x), float).ravel()
        base = np.asarray(free.f_fn(x0), float).ravel()
        for name in free.state_names:
            diff[names.index(name)] -= base[free.state_names.index(name)]
        F = x[[names.index(n) for n in CONTACT_STATES]]
        R = _rpy_matrix(*x[6:9])
        want = np.zeros(contact.n)
        want[3:6] = F / platform.mass
        want[9:12] = np.linalg.solve(J, np.cross(TIP, R.T @ F))
        ned = np.array([F[1], F[0], -F[2]]) / platform.mass
        for a, v in zip("ned", ned):
            want[names.index(f"vdot_{a}")] = w_v * v
        for f, d in zip(CONTACT_STATES, CONTACT_RATE_STATES):
            want[names.index(f)] = x[names.index(d)]
        assert diff == pytest.approx(want, rel=1e-9, abs=1e-9 * np.abs(want).max())


def test_relative_degrees_and_gamma_with_contact(pair) -> None:
    """The contact force enters no input matrix: the relative degrees are the contact-free
    composite's (4, 4, 4, 3, 3, 3) and so is Γ at the same vehicle state whatever the force
    (rel. 1e-9); Γ's columns are the central differences of the top output derivative
    ``Y_{rho-1}`` (with the contact) along the input directions (1e-6)."""
    free, contact = pair
    assert contact.relative_degree == free.relative_degree == (4, 4, 4, 3, 3, 3)
    near, states = _states(free, contact, 4, 2)
    import casadi as ca

    x = contact.system.x
    Gsym = ca.Function("G", [x], [ca.horzcat(contact.system.G1, contact.system.G2)])
    top = np.cumsum(contact.relative_degree) - 1
    for x0, xs in zip(near, states):
        gamma = contact.Gamma(xs)
        assert gamma == pytest.approx(free.Gamma(x0), rel=1e-9, abs=1e-9 * np.abs(gamma).max())
        G = np.asarray(Gsym(xs), float)
        h = 1e-6
        fd = np.column_stack([
            (np.asarray(contact.output_derivatives_fn(xs + h * G[:, j]), float).ravel()[top]
             - np.asarray(contact.output_derivatives_fn(xs - h * G[:, j]), float).ravel()[top])
            / (2 * h) for j in range(contact.m)])
        assert fd == pytest.approx(gamma, rel=1e-6, abs=1e-6 * np.abs(gamma).max())


def test_outputs_are_polynomials_with_a_contact_force_ramp(pair) -> None:
    """Under ``u = Γ^-1 (w - l)`` with a constant ``w`` and a contact force ramp, every
    output of the flown composite (the contact in its vector field) is a polynomial of degree
    ``rho_i`` in time with top coefficient ``w_i / rho_i!`` (a fit to 81 samples over 0.1 s of
    DOP853 flight); with the contact-free ``l`` instead, or with the force's rate left out of
    it, the fit (over 0.05 s) misses it (the contact moment reaches the outputs before the
    inputs do)."""
    import casadi as ca

    free, contact = pair
    x, w = contact.system.x, ca.SX.sym("w", 6)
    u = contact.compensator_fn(x, w)
    closed = ca.Function("closed", [x, w], [contact.open_loop_fn(x, u[:4], u[4:])])

    def loop_reading(hidden: tuple[str, ...]) -> ca.Function:
        """The loop whose compensator reads the states ``hidden`` as zero."""
        index = [contact.state_names.index(n) for n in hidden]
        seen = ca.vertcat(*[x[i] if i not in index else 0 for i in range(contact.n)])
        u_seen = contact.compensator_fn(seen, w)
        return ca.Function("seen", [x, w], [contact.open_loop_fn(x, u_seen[:4], u_seen[4:])])

    _, states = _states(free, contact, 3, 3)
    rng = np.random.default_rng(4)
    missed = {"blind": 0.0, "held": 0.0}
    loops = ((closed, None), (loop_reading(CONTACT_STATES + CONTACT_RATE_STATES), "blind"),
             (loop_reading(CONTACT_RATE_STATES), "held"))
    for x0 in states:
        wv = rng.normal(size=6) * np.array([2, 2, 2, 1, 1, 1])
        for fn, inexact in loops:
            # the inexact loops drive the vehicle off within 0.1 s: fitted over 0.05 s
            T = 0.1 if inexact is None else 0.05
            ts = np.linspace(0.0, T, 81)
            sol = solve_ivp(lambda _t, s, wv=wv, fn=fn: np.asarray(fn(s, wv), float).ravel(),
                            (0, T), x0, method="DOP853", t_eval=ts, rtol=1e-12, atol=1e-12)
            Y = np.array([np.asarray(contact.h_fn(sol.y[:, i]), float).ravel()
                          for i in range(ts.size)])
            for i, r in enumerate(contact.relative_degree):
                coef = np.linalg.lstsq(np.vander(ts / T, r + 3, increasing=True), Y[:, i],
                                       rcond=None)[0] * math.factorial(r) / T ** r
                if inexact is None:
                    assert coef[r] == pytest.approx(wv[i], rel=1e-5, abs=1e-5 * np.abs(wv).max())
                    assert np.abs(coef[r + 1:]).max() <= 1e-5 * np.abs(wv).max()
                else:
                    missed[inexact] = max(missed[inexact],
                                          abs(coef[r] - wv[i]) / np.abs(wv).max())
    assert min(missed.values()) > 1e-2, missed


def test_thrust_gain_bound_is_the_hurwitz_edge() -> None:
    """``s^4 + L3 s^3 + L2 s^2 + L1 s + L1 k_T`` has all roots in the open left half-plane
    for ``k_T`` 1 % below :func:`thrust_gain_bound` and a root in the right half-plane 1 %
    above (numpy's roots, two gain sets)."""
    for pole in (6.0, 2.5):
        gains = tuple(float(c) for c in np.poly(np.full(4, -pole))[1:][::-1])
        bound = thrust_gain_bound(gains)
        L0, L1, L2, L3 = gains
        for k, stable in ((0.99 * bound, True), (1.01 * bound, False)):
            roots = np.roots([1.0, L3, L2, L1, L1 * k])
            assert bool(roots.real.max() < 0.0) is stable
    assert thrust_gain_bound((1296.0, 864.0, 216.0, 24.0)) == pytest.approx(7.5, rel=1e-12)


def test_linear_contact_mode_grows_without_the_true_jerk() -> None:
    """``analysis/px4_contact_mode.py``: along the wall normal, with the force law's order-3
    damping term on the model's jerk, poles -6 have a growing mode at the contact's frequency
    (the wall's stiffness by central differences of :class:`Wall`'s law at 5 N, on Scenario
    2's plant ``quad_io_tool``; the loop moves it by under 15 %); with the true jerk every mode
    decays, at poles 6, 8 and 12."""
    from _analysis import analysis_module

    from ioext_pin.sim.contact import Wall
    mode = analysis_module("px4_contact_mode")
    wall = Wall()
    depth = (5.0 / wall.stiffness) ** (2.0 / 3.0)
    h = 1e-6 * depth
    stiffness = (wall.normal_force(depth + h, 0.0) - wall.normal_force(depth - h, 0.0)) / (2 * h)
    mass = float(load_platform("quad_io_tool").mass)
    old = np.linalg.eigvals(mode.contact_matrix(6.0, fixed=False, mass=mass))
    top = old[np.argmax(old.real)]
    assert top.real > 0.1
    assert abs(top.imag) == pytest.approx(np.sqrt(stiffness / mass), rel=0.15)
    for pole in (6.0, 8.0, 12.0):
        fixed = mode.contact_matrix(pole, fixed=True, mass=mass)
        assert np.linalg.eigvals(fixed).real.max() < -0.5

"""Quad-IO instance: model vs the paper's equations, y^(rho) = w, Gamma by finite differences,
independence from the internal gains, counterexamples and singularities."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from ioext_pin.engine.systems import InternalController
from ioext_pin.engine.theorem import check
from ioext_pin.engine.tracking import TrackingGains, tracking_law_fn
from ioext_pin.errors import ConfigError, GainError, PlatformError, SingularityError
from ioext_pin.platforms.model import load_platform
from ioext_pin.platforms.quadrotor import (
    INPUT_NAMES,
    OUTPUT_NAMES,
    STATE_NAMES,
    build_problem,
    load_problem,
)

# Output indices in the state, written out here (not taken from the problem's h).
OUTPUT_STATE = [3, 4, 5, 8, 6, 7]


@pytest.fixture(scope="module")
def problem():
    return load_problem()


@pytest.fixture(scope="module")
def states(problem):
    return problem.default_envelope.sample(problem, 8, seed=3)


def _paper_rhs(x, v1, u2, m, J, g):
    """Eq. (sigma_p_quad) + (sigma_a_1_quad) + (sigma_a_quad), written with numpy."""
    v, (phi, theta, psi), om = x[3:6], x[6:9], x[9:12]
    f3, df3, f1, f2, df1, df2 = x[12:18]
    R = pin.rpy.rpyToMatrix(phi, theta, psi)
    T = np.array([[1, 0, -np.sin(theta)],
                  [0, np.cos(phi), np.cos(theta) * np.sin(phi)],
                  [0, -np.sin(phi), np.cos(theta) * np.cos(phi)]])
    acc = -g * np.array([0, 0, 1.0]) + R @ np.array([f1, f2, f3]) / m
    om_dot = np.linalg.solve(J, -np.cross(om, J @ om) + v1[1:4])
    return np.concatenate([v, acc, np.linalg.solve(T, om), om_dot,
                           [df3, v1[0], df1, df2, u2[0], u2[1]]])


def test_names_and_relative_degree(problem):
    assert problem.state_names == STATE_NAMES
    assert problem.output_names == OUTPUT_NAMES
    assert problem.input_names == INPUT_NAMES
    assert problem.relative_degree == (3, 3, 3, 2, 2, 2)
    assert problem.rho1 == (3, 3, 3, 2)
    assert problem.Gamma_fn.name_in() == ["x"] and problem.l_fn.name_in() == ["x"]


def test_open_loop_matches_paper_equations(problem, states):
    plat = load_platform()
    rng = np.random.default_rng(0)
    for x in states:
        v1, u2 = rng.normal(size=4), rng.normal(size=2)
        ours = np.asarray(problem.open_loop_fn(x, v1, u2)).ravel()
        ref = _paper_rhs(x, v1, u2, plat.mass, plat.inertia, plat.gravity)
        np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-12)


def _closed_loop(problem, gains_vec, *, assignment="paper"):
    """Closed loop x' = F(x, w) composed from the black boxes (not from f, G, Gamma, l)."""
    x, w = ca.SX.sym("x", problem.n), ca.SX.sym("w", problem.p)
    u = problem.compensator_fn(x, w)
    p1 = problem.p1
    if assignment == "paper":
        refs = problem.reference_assignment_fn(x, u[:p1])
    else:  # naive: true compact-model derivatives (they include c2) instead of the internal ones
        d = problem.output_derivatives_fn(x)
        refs = ca.vertcat(d[0:3], u[0], d[3:6], u[1], d[6:9], u[2], d[9:11], u[3])
    v1 = problem.internal_controller_fn(x[:problem.system.n1], refs, gains_vec)
    return x, w, problem.open_loop_fn(x, v1, u[p1:])


def test_output_derivatives_equal_w(problem, states):
    K = problem.internal_controller.gains_vector
    x, w, xdot = _closed_loop(problem, K)
    outs, lower = [], []
    for i, r in zip(OUTPUT_STATE, problem.relative_degree):
        d = x[i]
        for _ in range(r):
            lower.append(ca.jacobian(d, w))
            d = ca.jtimes(d, x, xdot)
        outs.append(d)
    fn = ca.Function("yr", [x, w], [ca.vertcat(*outs), ca.vertcat(*lower)])
    rng = np.random.default_rng(1)
    for xs in states:
        ws = rng.normal(scale=5.0, size=6)
        yr, dlow = (np.asarray(v) for v in fn(xs, ws))
        np.testing.assert_allclose(yr.ravel(), ws, rtol=1e-8, atol=1e-8 * np.max(np.abs(ws)))
        assert np.max(np.abs(dlow)) < 1e-12


def test_gamma_and_l_by_finite_differences(problem, states):
    K = problem.internal_controller.gains_vector
    x, u = ca.SX.sym("x", problem.n), ca.SX.sym("u", problem.p)
    refs = problem.reference_assignment_fn(x, u[:4])
    xdot = problem.open_loop_fn(x, problem.internal_controller_fn(x[:14], refs, K), u[4:])
    top = []
    for i, r in zip(OUTPUT_STATE, problem.relative_degree):
        d = x[i]
        for _ in range(r):
            d = ca.jtimes(d, x, xdot)
        top.append(d)
    yr = ca.Function("yr", [x, u], [ca.vertcat(*top)])
    h = 1e-3
    for xs in states:
        u0 = np.random.default_rng(2).normal(size=6)
        fd = np.column_stack([
            (np.asarray(yr(xs, u0 + h * e)) - np.asarray(yr(xs, u0 - h * e))).ravel() / (2 * h)
            for e in np.eye(6)])
        G = problem.Gamma(xs)
        np.testing.assert_allclose(fd, G, rtol=1e-6, atol=1e-8 * np.max(np.abs(G)))
        np.testing.assert_allclose(np.asarray(yr(xs, np.zeros(6))).ravel(), problem.l(xs),
                                   rtol=1e-9, atol=1e-9)


def _simulate(problem, K, *, assignment="paper", T=1.0, dt=2e-3):
    x, w, xdot = _closed_loop(problem, K, assignment=assignment)
    gains = TrackingGains.defaults(problem.output_names, problem.relative_degree)
    law = tracking_law_fn(gains)
    yd = np.zeros(21)
    yd[[0, 4, 8, 12, 15, 18]] = [0.5, -0.3, 0.2, 0.3, 0.1, -0.1]  # set-points, orders 0
    wlaw = law(yd, problem.output_derivatives_fn(x), ca.DM(0, 1))[0]
    F = ca.Function("F", [x], [ca.substitute(xdot, w, wlaw)])
    s = np.zeros(18)
    s[12] = problem.weight
    s[[14, 15]] = [1.5, -1.0]  # auxiliary thrusts on: c2 != 0
    traj = [s]
    for _ in range(int(round(T / dt))):
        k1 = np.asarray(F(s)).ravel()
        k2 = np.asarray(F(s + dt / 2 * k1)).ravel()
        k3 = np.asarray(F(s + dt / 2 * k2)).ravel()
        k4 = np.asarray(F(s + dt * k3)).ravel()
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        traj.append(s)
    return np.array(traj)


GAIN_SETS = [
    [[8, 12, 6], [8, 12, 6], [8, 12, 6], [4, 4]],
    [[1, 3, 3], [27, 27, 9], [0.5, 2, 2], [100, 20]],
    [[64, 48, 12], [6, 11, 6], [125, 75, 15], [1, 2]],
]


def test_internal_gains_do_not_matter(problem):
    trajs = [_simulate(problem, InternalController(problem.system, g).gains_vector)
             for g in GAIN_SETS]
    assert np.all(np.isfinite(trajs[0])) and np.ptp(trajs[0][:, 3]) > 1e-2  # it moved
    for other in trajs[1:]:
        np.testing.assert_allclose(other, trajs[0], rtol=0, atol=1e-10)
    # The test can fail: with the naive assignment (true derivatives) the gains leak in.
    naive = [_simulate(problem, InternalController(problem.system, g).gains_vector,
                       assignment="naive", T=0.2) for g in GAIN_SETS[:2]]
    assert np.max(np.abs(naive[0] - naive[1])) > 1e-6


def test_internal_controller_black_box(problem, states):
    x1 = states[0][:14]
    refs = problem.reference_assignment(states[0], np.arange(4.0))
    ic = problem.internal_controller
    v1 = ic(x1, refs)
    np.testing.assert_allclose(np.asarray(ic.function()(x1, refs)).ravel(), v1, rtol=1e-14)
    # With the assignment v1 = A^-1 (u1 - b1) (the paper's cancellation).
    A, b = problem.internal_A(x1), problem.internal_b(x1)
    np.testing.assert_allclose(v1, np.linalg.solve(A, np.arange(4.0) - b), rtol=1e-9)


def test_counterexamples_fail_with_repair():
    single = check(load_problem(aux="single_integrator"), samples=200, seed=1)
    static = check(load_problem(aux="static"), samples=200, seed=1)
    assert not single.holds and not static.holds
    assert {(v.output, v.input, v.order) for v in single.violations} == {
        (o, j, 1) for o in ("vx", "vy", "vz") for j in ("df1", "df2")}
    assert {(v.output, v.input, v.order) for v in static.violations} == {
        (o, j, 0) for o in ("vx", "vy", "vz") for j in ("f1", "f2")}
    assert "add 1 integrator on df1" in single.violations[0].repair
    assert "add 2 integrators on f1" in static.violations[0].repair
    assert single.envelope_relative_degree[:4] == (2, 2, 2, 2)
    assert static.envelope_relative_degree[:4] == (1, 1, 1, 2)
    assert static.condition2.rank_min < 6
    assert len(load_problem(aux="static").state_names) == 14


def test_nominal_check_holds(problem):
    report = check(problem, samples=300, seed=4)
    assert report.holds
    assert report.envelope_relative_degree == (3, 3, 3, 2, 2, 2)
    assert all(t.structural for t in report.condition1)


def test_singular_gamma_raises(problem):
    x = np.zeros(18)  # f3 = 0: the internal A (and so Gamma) is singular
    with pytest.raises(SingularityError):
        problem.compensator(x, np.zeros(6))
    x[12] = problem.weight
    problem.compensator(x, np.ones(6))
    with pytest.raises(SingularityError):
        load_problem(aux="static").compensator(x[:14], np.ones(6))


def test_auxiliary_wrench_from_rotor_geometry():
    plat = load_platform()
    moved = tuple(dataclasses.replace(r, position=np.array([0.0, 0.0, 0.1]))
                  for r in plat.auxiliary_rotors)
    plat2 = plat.with_auxiliary_rotors(moved)
    prob = build_problem(plat2)
    x = np.zeros(18)
    x[12] = plat.weight
    u2 = np.array([1.0, 2.0])
    x[14:16] = u2  # the auxiliary thrusts are states: their wrench appears in the drift
    xdot = np.asarray(prob.open_loop_fn(x, np.zeros(4), np.zeros(2))).ravel()
    W = plat2.auxiliary_wrench
    np.testing.assert_allclose(xdot[9:12], np.linalg.solve(plat2.inertia, W[3:] @ u2), rtol=1e-12)
    np.testing.assert_allclose(xdot[3:6], W[:3] @ u2 / plat2.mass, rtol=1e-12, atol=1e-12)
    assert np.linalg.norm(W[3:] @ u2) > 0.05


def test_bad_inputs():
    with pytest.raises(ConfigError):
        load_problem(aux="triple")
    plat = load_platform()
    with pytest.raises(PlatformError, match="at least one auxiliary rotor"):
        build_problem(plat.with_auxiliary_rotors(()))
    # one rotor left for the two outputs (phi, theta): built, structurally defective
    one = build_problem(plat.with_auxiliary_rotors(plat.auxiliary_rotors[:1]))
    assert "phi, theta" in one.defect and "d2f1 of rotor aux_x" in one.defect
    with pytest.raises(ConfigError, match="compensator is undefined"):
        one.compensator_fn


def test_bad_internal_gains(problem):
    with pytest.raises(GainError, match="internal controller, output vy: .* not Hurwitz"):
        InternalController(problem.system, [[8, 12, 6], [30, 20, 1], [8, 12, 6], [4, 4]])
    with pytest.raises(GainError, match="entries per primary output"):
        InternalController(problem.system, [[8, 12, 6]])


def test_open_loop_form_equals_the_compact_chains(problem, states):
    """Gamma, l and the compensator are evaluated through the open loop (no A^-1 inside the Lie
    derivatives); they must equal the compact system's own chains L_G L_f^(r-1) h, L_f^r h."""
    rho = problem.relative_degree
    x, w = problem.system.x, ca.SX.sym("w", 6)
    Gamma = ca.vertcat(*[problem.chains[i].inputs(r - 1) for i, r in enumerate(rho)])
    l = ca.vertcat(*[problem.chains[i].drift(r) for i, r in enumerate(rho)])
    compact = ca.Function("compact", [x], [Gamma, l])
    rng = np.random.default_rng(7)
    for xs in states:
        G_ref, l_ref = (np.asarray(v) for v in compact(xs))
        np.testing.assert_allclose(problem.Gamma(xs), G_ref, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(problem.l(xs), l_ref.ravel(), rtol=1e-10,
                                   atol=1e-10 * np.abs(l_ref).max())
        ws = rng.normal(scale=5.0, size=6)
        u_ref = np.linalg.solve(G_ref, ws - l_ref.ravel())
        np.testing.assert_allclose(np.asarray(problem.compensator_fn(xs, ws)).ravel(), u_ref,
                                   rtol=1e-9, atol=1e-9 * np.abs(u_ref).max())
    # the point of the open-loop form: smaller expressions than the compact chains
    direct = ca.Function("direct", [x, w], [ca.solve(Gamma, w - l)])
    assert problem.compensator_fn.n_instructions() < direct.n_instructions()
    assert problem.Gamma_fn.n_instructions() < ca.Function("G", [x], [Gamma]).n_instructions()

"""The general engine on small systems: sampled zero tests, violations, varying relative degree,
report serialisation, and the user-defined example of analysis/custom_system.py."""

from __future__ import annotations

import json
import runpy
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from ioext_pin.engine.envelope import Envelope
from ioext_pin.engine.systems import Actuation, AuxiliaryOutput, Plant, compose
from ioext_pin.engine.theorem import IOExtProblem, check
from ioext_pin.errors import ConfigError

ENV = Envelope.from_ranges({"z1": (-1.0, 1.0), "z2": (-1.0, 1.0), "z3": (-1.0, 1.0)})
CUSTOM = Path(__file__).resolve().parent.parent / "analysis" / "custom_system.py"


def _toy(leak, gain):
    """z1' = z2 + leak(z1) c2, z2' = c1, z3' = gain(z1) c2; y1 = z1 (rho1 = 2), y2 = z3."""
    z, c1, c2 = ca.SX.sym("z", 3), ca.SX.sym("c1", 1), ca.SX.sym("c2", 1)
    zdot = ca.vertcat(z[1] + leak(z[0]) * c2, c1, gain(z[0]) * c2)
    plant = Plant.from_dynamics(z, c1, c2, zdot, z[0], ("z1", "z2", "z3"), ("y",))
    system = compose(plant, Actuation.integrator_chains(("c1",), (0,)),
                     Actuation.integrator_chains(("c2",), (0,)),
                     AuxiliaryOutput.from_expression(z, z[2], ("y2",)))
    return IOExtProblem(system, default_envelope=ENV)


def test_numerical_zero_that_casadi_cannot_prove():
    prob = _toy(lambda a: ca.sin(2 * a) - 2 * ca.sin(a) * ca.cos(a), lambda a: 1 + a ** 2)
    assert prob.relative_degree == (2, 1)
    report = check(prob, samples=300, seed=0)
    term = next(t for t in report.condition1 if t.input == "c2")
    assert not term.structural and 0 < term.value <= report.zero_threshold and not term.violated
    # issue 22: "identically zero" only when symbolically zero; tiny on samples is not a proof
    assert term.status == "unproven" and report.status == "undecided" and not report.holds
    assert "Condition 1 unproven" in report.verdict_line()


def test_small_leak_is_a_violation_with_repair():
    prob = _toy(lambda a: 1e-3 * ca.cos(a), lambda a: 1 + a ** 2)
    report = check(prob, samples=300, seed=0)
    assert not report.holds and not report.condition1_holds
    (v,) = report.violations
    assert (v.output, v.input, v.order) == ("y", "c2", 0)
    assert v.value == pytest.approx(1e-3, rel=1e-3)
    assert "add 1 integrator on c2" in v.repair
    assert "c2 enters y at order 0" in report.verdict_line()
    json.dumps(report.to_dict(), allow_nan=False)


def test_relative_degree_that_varies_over_the_envelope():
    prob = _toy(lambda a: 0 * a, lambda a: ca.fmax(a, 0))
    report = check(prob, samples=400, seed=1)
    assert report.envelope_relative_degree == (2, "varies")
    counts = report.relative_degree_counts[1]
    assert set(counts) == {"1", "none"} and sum(counts.values()) == 400
    assert not report.condition2.holds and report.condition2.rank_min == 1
    assert report.condition2.worst_state["z1"] <= 0
    assert "varies" in report.summary_text()
    data = report.to_dict()
    json.dumps(data, allow_nan=False)
    assert data["condition2"]["cond_max"] is None  # infinite condition number -> null


def test_composition_errors():
    z, c1, c2 = ca.SX.sym("z", 2), ca.SX.sym("c1", 1), ca.SX.sym("c2", 1)
    with pytest.raises(ConfigError, match="not affine"):
        Plant.from_dynamics(z, c1, c2, ca.vertcat(z[1], c1 ** 2 + c2), z[0], ("a", "b"), ("y",))
    plant = Plant.from_dynamics(z, c1, c2, ca.vertcat(z[1], c1 + c2), z[0], ("a", "b"), ("y",))
    with pytest.raises(ConfigError, match="G_s"):
        compose(plant, Actuation.integrator_chains(("p", "q"), (0, 0)),
                Actuation.integrator_chains(("c2",), (0,)),
                AuxiliaryOutput.from_expression(z, z[1], ("y2",)))
    with pytest.raises(ConfigError, match="duplicate"):
        Plant.from_dynamics(z, c1, c2, ca.vertcat(z[1], c1 + c2), z[0], ("a", "a"), ("y",))


def test_custom_system_example_runs_and_holds(capsys):
    module = runpy.run_path(str(CUSTOM))
    report = module["main"](samples=200, seed=0, simulate_seconds=1.0)
    out = capsys.readouterr().out
    assert report.holds and "verdict: proven" in out and "final tracking errors" in out
    prob = module["build_problem"]()
    assert prob.rho1 == (1, 2) and prob.relative_degree == (1, 2, 2)
    # y^(rho) = w by differentiating the closed loop composed from the black boxes.
    x, w = ca.SX.sym("x", prob.n), ca.SX.sym("w", prob.p)
    u = prob.compensator_fn(x, w)
    refs = prob.reference_assignment_fn(x, u[:prob.p1])
    v1 = prob.internal_controller_fn(x[:prob.system.n1], refs, [3.0, 5.0, 2.0])
    xdot = prob.open_loop_fn(x, v1, u[prob.p1:])
    y = prob.h_fn(x)
    tops = []
    for i, r in enumerate(prob.relative_degree):
        d = y[i]
        for _ in range(r):
            d = ca.jtimes(d, x, xdot)
        tops.append(d)
    fn = ca.Function("top", [x, w], [ca.vertcat(*tops)])
    rng = np.random.default_rng(0)
    for xs in module["ENVELOPE"].sample(prob, 5, seed=2):
        ws = rng.normal(size=3)
        np.testing.assert_allclose(np.asarray(fn(xs, ws)).ravel(), ws, rtol=1e-8, atol=1e-10)


def test_output_without_relative_degree_is_a_structural_failure():
    """y2 = z3 with z3' = 0: no input ever reaches it. The problem builds; check() says which
    output and why in one verdict line; the compensator is undefined."""
    prob = _toy(lambda a: 0 * a, lambda a: 0 * a)
    assert prob.relative_degree == (2, None)
    assert "y2 has no relative degree" in prob.defect and "c2" in prob.defect
    report = check(prob, samples=10)
    assert not report.holds and report.verdict_line().count("\n") == 0
    assert "y2 has no relative degree" in report.verdict_line()
    data = report.to_dict()
    assert data["verdict"] == "violated" and data["relative_degree"]["auxiliary"] == [None]
    json.dumps(data, allow_nan=False)
    with pytest.raises(ConfigError, match="Gamma is undefined: auxiliary output y2"):
        prob.Gamma_fn


def test_functions_are_built_on_first_use_once_per_problem():
    """A sampled check builds the Lie terms but no compensator; the compensator is built on
    first use, once (the same Function after), per problem; its values match the Lie terms'
    Γ (u = Γ^-1 (w - l), so Γ u + l = w) at a random state, an independent route."""
    from ioext_pin.platforms.quadrotor import load_problem

    problem = load_problem()
    check(problem, samples=50, seed=0, prove=False)
    assert "lie_terms_fn" in problem._functions and "compensator_fn" not in problem._functions
    u_fn = problem.compensator_fn
    assert problem.compensator_fn is u_fn and load_problem().compensator_fn is not u_fn
    x = problem.default_envelope.sample(problem, 1, 3)[0]
    w = np.random.default_rng(3).normal(size=problem.p)
    u = np.asarray(u_fn(x, w)).ravel()
    terms = np.asarray(problem.lie_terms_fn(x)).reshape(len(problem.term_index), problem.m)
    rho = problem.relative_degree
    gamma = terms[[problem.term_index.index((i, r - 1)) for i, r in enumerate(rho)]]
    l = np.asarray(problem.l_fn(x)).ravel()
    np.testing.assert_allclose(gamma @ u + l, w, rtol=1e-9, atol=1e-9 * np.abs(w).max())

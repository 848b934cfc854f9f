"""Lie derivatives and structural zeros against hand-derived expressions."""

from __future__ import annotations

import casadi as ca
import numpy as np

from ioext_pin.engine.lie import LieChain, input_rows, is_structural_zero, lie_derivatives


def _pendulum():
    x = ca.SX.sym("x", 2)
    f = ca.vertcat(x[1], -ca.sin(x[0]))
    G = ca.horzcat(ca.vertcat(0, 1 + x[0] ** 2), ca.vertcat(x[1], 0))
    return x, f, G


def test_first_order_by_hand():
    x, f, G = _pendulum()
    h = x[0] * x[1]
    lf, lg = lie_derivatives(h, x, f, G)
    fn = ca.Function("t", [x], [lf, lg])
    rng = np.random.default_rng(0)
    for a, b in rng.normal(size=(5, 2)):
        lf_v, lg_v = (np.asarray(v).ravel() for v in fn([a, b]))
        # grad h = [b, a]; L_f h = b*b + a*(-sin a); L_g1 h = a (1 + a^2); L_g2 h = b*b
        np.testing.assert_allclose(lf_v, [b * b - a * np.sin(a)], rtol=1e-14)
        np.testing.assert_allclose(lg_v, [a * (1 + a * a), b * b], rtol=1e-14)


def test_chain_and_structural_relative_degree():
    x = ca.SX.sym("x", 3)
    f = ca.vertcat(x[1], x[2], -x[0])
    G = ca.vertcat(0, 0, ca.cos(x[0]) + 2)
    chain = LieChain(x[0], x, f, G)
    assert chain.structural_relative_degree(3) == 3
    fn = ca.Function("t", [x], [chain.drift(3), chain.inputs(2)])
    d3, g2 = (float(v) for v in fn([0.3, -0.2, 0.5]))
    assert d3 == -0.3 and g2 == np.cos(0.3) + 2
    assert LieChain(ca.SX(1.0), x, f, G).structural_relative_degree(3) is None


def test_structural_zero():
    x = ca.SX.sym("x", 2)
    assert is_structural_zero(0 * x[0])
    assert is_structural_zero(x[0] - x[0])
    assert is_structural_zero(ca.SX(2, 3))
    assert not is_structural_zero(ca.vertcat(0, x[1]))
    assert is_structural_zero(ca.sin(x[0]) ** 2 + ca.cos(x[0]) ** 2 - 1)  # simplify knows this
    # numerically zero but not provably: left to the sampled test of the theorem module
    assert not is_structural_zero(ca.sin(2 * x[0]) - 2 * ca.sin(x[0]) * ca.cos(x[0]))


def test_joint_rows_are_the_chains_rows_in_a_smaller_graph():
    """:func:`input_rows` of three outputs sharing the dynamics against one LieChain each (the
    independent derivation): the same values (within 4 ulps) at random states, every order
    asked and no more, and fewer instructions than the separate chains'."""
    x = ca.SX.sym("x", 4)
    f = ca.vertcat(x[1], -ca.sin(x[0]) * ca.exp(x[2]), x[3], ca.cos(x[0] * x[2]))
    G = ca.horzcat(ca.vertcat(0, 1 + x[2] ** 2, 0, 0), ca.vertcat(0, 0, 0, ca.cosh(x[1])))
    h, orders = [x[0], x[0] + x[2], x[0] * x[2]], [4, 3, 4]
    rows = input_rows(h, x, f, G, orders)
    assert [len(r) for r in rows] == orders
    chains = [LieChain(hi, x, f, G) for hi in h]
    joint = ca.Function("j", [x], [ca.vertcat(*[r for rs in rows for r in rs])])
    apart = ca.Function("a", [x], [ca.vertcat(*[c.inputs(k) for c, r in zip(chains, orders)
                                                for k in range(r)])])
    assert joint.n_instructions() < apart.n_instructions()
    for state in np.random.default_rng(1).uniform(-1.5, 1.5, (20, 4)):
        a, b = np.asarray(joint(state)), np.asarray(apart(state))
        assert np.all(np.abs(a - b) <= 4 * np.finfo(float).eps * np.abs(b)), (a, b)

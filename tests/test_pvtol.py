"""PVTOL instance against an independent sympy derivation of the composed system."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from ioext_pin.engine.theorem import check
from ioext_pin.platforms.pvtol import GRAVITY, INERTIA, MASS, STATE_NAMES, load_pvtol


@pytest.fixture(scope="module")
def problem():
    return load_pvtol()


@pytest.fixture(scope="module")
def derivation():
    """Relative degrees, A, b1, Gamma and l derived by hand-written sympy differentiation."""
    x = sp.symbols(STATE_NAMES, real=True)
    px, pz, vx, vz, th, om, f, df, fl, dfl = x
    v1 = sp.symbols("d2f tau", real=True)
    u = sp.symbols("u1x u1z u2", real=True)
    m, J, g = sp.Float(MASS), sp.Float(INERTIA), sp.Float(GRAVITY)
    s, c = sp.sin(th), sp.cos(th)

    def rhs(c2, v, u2):
        return sp.Matrix([vx, vz, (f * s + c2 * c) / m, (f * c - c2 * s) / m - g, om, v[1] / J,
                          df, v[0], dfl, u2])

    def ddt(phi, xdot):
        return sum(sp.diff(phi, xi) * xdi for xi, xdi in zip(x, xdot))

    # Internal controller model: c2 = 0, inputs v1; relative degree of vx, vz w.r.t. v1.
    internal = rhs(0, v1, 0)
    rho1, A_rows, b_rows = [], [], []
    for y in (vx, vz):
        phi, k = y, 0
        while all(sp.diff(phi, vi) == 0 for vi in v1):
            phi, k = sp.expand(ddt(phi, internal)), k + 1
        rho1.append(k)
        A_rows.append([sp.diff(phi, vi) for vi in v1])
        b_rows.append(phi.subs({v1[0]: 0, v1[1]: 0}))
    A, b1 = sp.Matrix(A_rows), sp.Matrix(b_rows)
    # Compact system: true plant (c2 = f_lat), v1 = A^-1 (u1 - b1), u2 = d2f_lat.
    v1_law = A.inv() * (sp.Matrix(u[:2]) - b1)
    compact = rhs(fl, list(v1_law), u[2])
    tops, rho = [], []
    for y in (vx, vz, th):
        phi, k = y, 0
        while True:
            nxt = ddt(phi, compact)
            k += 1
            if any(sp.diff(nxt, ui) != 0 for ui in u):
                break
            phi = nxt
        rho.append(k)
        tops.append(nxt)
    tops = sp.Matrix(tops)
    Gamma = tops.jacobian(u)
    l = tops.subs({ui: 0 for ui in u})
    lam = {name: sp.lambdify([x], expr, "numpy")
           for name, expr in (("A", A), ("b1", b1), ("Gamma", Gamma), ("l", l))}
    return rho1, rho, lam


def test_relative_degrees(problem, derivation):
    rho1, rho, _ = derivation
    assert problem.rho1 == tuple(rho1) == (3, 3)
    assert problem.relative_degree == tuple(rho) == (3, 3, 2)
    assert problem.input_names == ("snap_x", "snap_z", "d2f_lat")


def test_matrices_match_sympy(problem, derivation):
    _, _, lam = derivation
    for xs in problem.default_envelope.sample(problem, 20, seed=5):
        np.testing.assert_allclose(problem.internal_A(xs), lam["A"](xs), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(problem.internal_b(xs), np.ravel(lam["b1"](xs)), rtol=1e-10,
                                   atol=1e-10)
        np.testing.assert_allclose(problem.Gamma(xs), lam["Gamma"](xs), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(problem.l(xs), np.ravel(lam["l"](xs)), rtol=1e-9, atol=1e-9)


def test_check_verdict(problem):
    report = check(problem, samples=500, seed=2)
    assert report.holds
    assert report.envelope_relative_degree == (3, 3, 2)
    assert report.condition2.rank_min == 3

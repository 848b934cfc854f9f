"""Closed forms (sympy, second derivation) against the engine's numeric Γ and A."""

from __future__ import annotations

import json

import numpy as np
import pytest
import sympy as sp

from ioext_pin.gamma import closed_form, closed_form_summary
from ioext_pin.gamma.batch import batch_kernel
from ioext_pin.platforms.model import load_platform
from ioext_pin.platforms.quadrotor import build_problem


@pytest.fixture(scope="module")
def platform():
    return load_platform()


@pytest.fixture(scope="module")
def form(platform):
    return closed_form.derive(platform)


@pytest.fixture(scope="module")
def problem(platform):
    return build_problem(platform)


@pytest.mark.xdist_group("quad-io-closed-form")   # one form and problem fixture
def test_shipped_platform_closed_forms_are_exact(form, platform):
    s = form.symbols
    m = sp.Rational(9, 4)
    j = sp.Rational(207, 10000)
    assert float(m) == platform.mass and np.allclose(platform.inertia, float(j) * np.eye(3))
    assert sp.simplify(form.det_gamma - 1 / (s["f3"] ** 2 * sp.cos(s["phi"]))) == 0
    expected_A = s["f3"] ** 2 * sp.cos(s["phi"]) / (m**3 * j**3 * sp.cos(s["theta"]))
    assert sp.simplify(form.det_A - expected_A) == 0
    assert form.singular_set() == "empty"
    assert set(map(str, form.A_singular_factors)) == {"f3", "cos(phi)"}
    assert set(map(str, form.pole_factors)) == {"cos(theta)"}


@pytest.mark.xdist_group("quad-io-closed-form")   # one form and problem fixture
def test_second_derivation_matches_engine_gamma(form, problem):
    rng = np.random.default_rng(11)
    for _ in range(8):
        x = rng.uniform(-1.0, 1.0, 18)
        x[12] = rng.uniform(5.0, 40.0)
        np.testing.assert_allclose(form.gamma_at(x), problem.Gamma(x), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.array(form._numeric["A"](x), float), problem.internal_A(x),
                                   rtol=1e-12, atol=1e-9)


@pytest.mark.xdist_group("quad-io-closed-form")   # one form and problem fixture
def test_closed_form_matches_numeric_map(form, problem):
    """det Γ and det A over a (phi, f3) and a (phi, theta) grid, compiled numerics vs formula."""
    g, a = batch_kernel(problem.Gamma_fn), batch_kernel(problem.internal_A_fn)
    x0 = np.zeros(18)
    x0[12] = problem.weight
    x0[[3, 9, 10, 14, 15]] = [1.0, 0.3, -0.2, 2.0, -3.0]
    for (ix, xs), (iy, ys) in (((6, np.linspace(-1.5, 1.5, 120)), (12, np.linspace(0.5, 45, 90))),
                               ((6, np.linspace(-1.5, 1.5, 100)), (7, np.linspace(-1.5, 1.5, 80)))):
        X, Y = np.meshgrid(xs, ys)
        states = np.repeat(x0[None], X.size, axis=0)
        states[:, ix], states[:, iy] = X.ravel(), Y.ravel()
        np.testing.assert_allclose(g.grid_det(x0, ix, xs, iy, ys).ravel(),
                                   form.det_gamma_at(states), rtol=1e-9)
        np.testing.assert_allclose(a.grid_det(x0, ix, xs, iy, ys).ravel(),
                                   form.det_A_at(states), rtol=1e-9)


@pytest.mark.xdist_group("quad-io-closed-form")   # one form and problem fixture
def test_undefined_set_is_where_the_numeric_gamma_is_undefined(problem):
    """f3 = 0 (A singular): the engine's Gamma is non-finite there and finite nearby."""
    g = batch_kernel(problem.Gamma_fn)
    x = np.zeros((2, 18))
    x[1, 12] = 1e-3
    smin, _ = g.singular_values(x)
    assert np.isnan(smin[0]) and np.isfinite(smin[1])


def test_remounted_platform_closed_form(platform):
    """A tilted second rotor: det Γ = e3.(a1 x a2) / (f3^2 cos phi), checked numerically."""
    import dataclasses

    first, second = platform.auxiliary_rotors
    axis = np.array([0.6, 0.48, 0.64])
    tilted = platform.with_auxiliary_rotors((first, dataclasses.replace(second, axis=axis)))
    form = closed_form.derive(tilted)
    s = form.symbols
    factor = np.cross(first.axis, axis)[2]
    value = form.det_gamma.subs({s["f3"]: 10.0, s["phi"]: 0.3})
    assert float(value) == pytest.approx(factor / (100.0 * np.cos(0.3)), rel=1e-9)
    problem = build_problem(tilted)
    x = np.zeros(18)
    x[[6, 7, 12, 14]] = [0.3, -0.4, 10.0, 1.5]
    assert np.linalg.det(problem.Gamma(x)) == pytest.approx(factor / (100.0 * np.cos(0.3)),
                                                            rel=1e-9)


def test_summary_is_cached_on_disk(platform, tmp_path, monkeypatch):
    monkeypatch.setenv("IOEXT_CACHE", str(tmp_path))
    first = closed_form_summary.summary(platform)
    files = list(tmp_path.glob("closed_form_*.json"))
    assert len(files) == 1 and first["det_gamma"] == "1/(f3**2*cos(phi))"
    assert closed_form_summary.summary(platform) == first
    X = np.array([[0.0] * 6 + [0.5] + [0.0] * 5 + [2.0] + [0.0] * 5])
    assert closed_form.evaluate(_parsed(first["det_gamma"]), X)[0] == pytest.approx(
        1 / (4 * np.cos(0.5)))


def _parsed(text: str) -> sp.Expr:
    """The displayed text of an expression parsed back by sympy (the test's own data: the tool
    never parses cached text)."""
    from ioext_pin.platforms.quadrotor import STATE_NAMES

    return sp.sympify(text, locals={n: sp.Symbol(n, real=True) for n in STATE_NAMES})


def test_a_changed_derivation_does_not_reuse_old_summaries(platform, tmp_path, monkeypatch):
    """The on-disk key holds a digest of the derivation's source: another source (here: a
    stale summary written under another digest) is never read back."""
    from ioext_pin.gamma import closed_form_summary

    monkeypatch.setenv("IOEXT_CACHE", str(tmp_path))
    assert len(closed_form_summary.derivation_id()) == 16
    monkeypatch.setattr(closed_form_summary, "derivation_id", lambda: "an older derivation")
    stale = closed_form_summary.summary(platform)
    (path,) = tmp_path.glob("closed_form_*.json")
    path.write_text(json.dumps(dict(stale, det_A_latex="stale")))
    assert closed_form_summary.summary(platform)["det_A_latex"] == "stale"    # same digest
    monkeypatch.undo()
    monkeypatch.setenv("IOEXT_CACHE", str(tmp_path))
    fresh = closed_form_summary.summary(platform)
    assert fresh["det_A_latex"] != "stale" and len(list(tmp_path.glob("closed_form_*.json"))) == 2


def test_cached_trees_equal_the_sympy_expressions(platform, tmp_path, monkeypatch):
    """Every expression of the cached summary, evaluated from its tree on broadcast grid axes
    (no sympy), equals sympy's own lambdified expression (of its displayed text) on the
    stacked states."""
    from ioext_pin.gamma import closed_form_summary
    from ioext_pin.platforms.quadrotor import STATE_NAMES

    monkeypatch.setenv("IOEXT_CACHE", str(tmp_path))
    data = closed_form_summary.summary(platform)
    rng = np.random.default_rng(7)
    base = rng.uniform(-1, 1, 18)
    base[12] = 20.0
    xs, ys = np.linspace(-3, 3, 11), np.linspace(-1.5, 1.5, 7)
    values = {n: base[i] for i, n in enumerate(STATE_NAMES)}
    values["theta"], values["phi"] = xs[None, :], ys[:, None]
    X = np.repeat(base[None], xs.size * ys.size, axis=0)
    X[:, STATE_NAMES.index("theta")] = np.tile(xs, ys.size)
    X[:, STATE_NAMES.index("phi")] = np.repeat(ys, xs.size)
    assert set(data["trees"]) >= {data["det_gamma"], data["det_A"], *data["gamma_factors"]}
    for expression in data["trees"]:
        got = closed_form_summary.evaluate(data, expression, values)
        assert got.shape == (7, 11)
        np.testing.assert_allclose(got.ravel(), closed_form.evaluate(_parsed(expression), X),
                                   rtol=1e-13)


def test_report_latex_shows_decimals_not_long_rationals():
    """The LaTeX for reading rounds non-integer rational constants to 4 digits (the exact binary
    value 64000000000000/6466042647 reads as 9898.0); the plain-text form stays exact."""
    f3, phi = sp.symbols("f3 phi")
    exact = sp.Rational(64000000000000, 6466042647) * f3**2 * sp.cos(phi) + sp.Rational(1, 2)
    readable = closed_form._readable(exact)
    assert "64000000000000" not in sp.latex(readable) and "9898.0" in sp.latex(readable)
    point = {f3: 3.0, phi: 0.2}
    assert float(readable.subs(point)) == pytest.approx(float(exact.subs(point)), rel=1e-3)
    assert closed_form._readable(1 / (f3**2 * sp.cos(phi))) == 1 / (f3**2 * sp.cos(phi))

"""The exact trig reduction in sympy's polynomial rings (ioext_pin.engine.symbolic.TrigRing,
ioext_pin.engine.frame.body_matrices) against the first implementation on expression trees
(tests/_trig_reference.py): the same canonical expressions, compared with sympy's structural
equality (no floats), on every entry and product of the bundled Quad-IO, hexa_io, the RotorS
Firefly (a public platform) and a state-dependent rotation that is not the platform's, and on
random trigonometric polynomials and fractions; a denominator with a sine is made free of it, so
two writings of one fraction give one form; what the ring cannot hold exactly is refused."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import _trig_reference as ref
import casadi as ca
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from ioext_pin.engine.frame import body_matrices, reduce_frame
from ioext_pin.engine.symbolic import TrigRing, reduce_trig, to_sympy, trig_symbols
from ioext_pin.platforms.model import bundled_platform
from ioext_pin.platforms.quadrotor import load_problem
from ioext_pin.platforms.rigid_body import rotation_rpy

DATA = Path(__file__).parent / "data"
_PROFILE = settings(derandomize=True, database=None, deadline=None, print_blob=False,
                    max_examples=40)
a, b, x = sp.symbols("a b x")
ATOMS = [sp.sin(a), sp.cos(a), sp.sin(b), sp.cos(b), sp.tan(a), x]


def _roll_by_yaw(problem):
    problem.frame_rotation = ((0, 1, 2), rotation_rpy(ca.vertcat(problem.system.x[8], 0, 0)))
    return problem


def _quad():
    return load_problem(bundled_platform("quad_io"))


PLATFORMS = {
    "quad_io": _quad,
    "hexa_io": lambda: load_problem(bundled_platform("hexa_io")),
    "firefly_io": lambda: load_problem(DATA / "firefly_io.toml"),
    "quad_io R_x(psi)": lambda: _roll_by_yaw(_quad()),
}


def _back(names) -> dict[sp.Symbol, sp.Expr]:
    """``C_a -> cos a``, ``S_a -> sin a``."""
    return {c: sp.cos(t) for t, (c, _) in names.items()} | \
        {s: sp.sin(t) for t, (_, s) in names.items()}


def _assert_same_form(new: sp.Expr, old: sp.Expr, names) -> bool:
    """``new`` is ``old`` where the reference's denominator has no sine (then its form is the
    canonical one); otherwise ``new`` has a denominator without sines and equals ``old``
    modulo the circle. True when the two are identical."""
    sines = {s for _, s in names.values()}
    if not sp.fraction(old)[1].free_symbols & sines:
        assert new == old
        return True
    assert not sp.fraction(new)[1].free_symbols & sines
    assert ref.reduce_trig((new - old).xreplace(_back(names)), names) == 0
    return False


@pytest.mark.parametrize("name", [
    "quad_io",
    pytest.param("hexa_io", marks=pytest.mark.slow),            # the reference: ~1 s CPU each
    pytest.param("firefly_io", marks=pytest.mark.slow),
    pytest.param("quad_io R_x(psi)", marks=pytest.mark.slow),   # the reference: ~20 s CPU
])
def test_body_frame_matrices_are_the_references(name):
    """Γ_b and Â of the ring-based derivation are, entry by entry, the expressions of the
    original derivation on the platforms (no sine in a denominator: the same canonical form);
    on the rotation about x by the yaw, where the original's denominators keep sines (a form
    that depends on how the products were written), they are the same functions modulo the
    circle with denominators free of sines."""
    problem = PLATFORMS[name]()
    new, old = body_matrices(problem), ref.body_matrices(problem)
    assert new is not None and old is not None
    identical = [_assert_same_form(u, v, new[2]) for fast, slow in zip(new[:2], old)
                 for u, v in zip(fast, slow)]
    assert all(identical) == (name != "quad_io R_x(psi)")


@pytest.mark.slow       # the reference on every entry: ~1.5 s CPU per platform
@pytest.mark.parametrize("name", ["quad_io", "hexa_io", "firefly_io"])
def test_every_entry_reduces_as_the_reference(name):
    """The reduction of every entry of M, A, R, R^T M and R^T R is the reference's."""
    problem = PLATFORMS[name]()
    symbols = sp.symbols(list(problem.state_names))
    v = problem.system.x
    Ms = to_sympy(ca.Function("M", [v], [problem.open_loop_M]), symbols)
    As = to_sympy(problem.internal_A_fn, symbols)
    Rs = to_sympy(ca.Function("R", [v], [problem.frame_rotation[1]]), symbols)
    names = trig_symbols(sp.Tuple(*Ms, *As, *Rs))
    entries = [*Ms, *As, *Rs, *(Rs.T * Ms[:3, :]), *(Rs.T * Rs)]
    assert [reduce_trig(e, names) for e in entries] == [ref.reduce_trig(e, names) for e in entries]


def _term(draw) -> sp.Expr:
    coeff = sp.Rational(Fraction(draw(st.integers(-9, 9)), draw(st.integers(1, 7))))
    atoms = draw(st.lists(st.sampled_from(ATOMS), max_size=5))
    return sp.Mul(coeff, *atoms)


@st.composite
def _polynomials(draw) -> sp.Expr:
    """A sum of up to five rational multiples of products of up to five of ATOMS (tan a: a
    cosine in the denominator)."""
    return sp.Add(*[_term(draw) for _ in range(draw(st.integers(1, 5)))])


@st.composite
def _fractions(draw) -> sp.Expr:
    """A polynomial over one without sines (``cos``, ``x`` and constants)."""
    den = draw(st.sampled_from([sp.Integer(3), sp.cos(a), x ** 2 + 1, sp.cos(a) * sp.cos(b) + 2,
                                sp.cos(b) ** 2 * x - 5]))
    return draw(_polynomials()) / den


@_PROFILE
@given(_fractions())
def test_random_trig_fractions_reduce_as_the_reference(expr):
    assert reduce_trig(expr) == ref.reduce_trig(expr)


@_PROFILE
@given(_polynomials(), _polynomials())
def test_the_reduction_is_modulo_the_circle_only(p, q):
    """Adding a multiple of ``sin^2 + cos^2 - 1`` does not change the form, reducing a form
    again gives it back, and the form is zero exactly when the reference reduces to zero."""
    unit = sp.sin(a) ** 2 + sp.cos(a) ** 2 - 1
    form = reduce_trig(p + q * unit)
    assert form == reduce_trig(p)
    assert reduce_trig(form, trig_symbols(p + q * unit)) == form       # a fixed point
    assert (reduce_trig(p - q) == 0) == (ref.reduce_trig(p - q) == 0)


@_PROFILE
@given(_polynomials(), st.sampled_from([sp.sin(a) + 2, sp.sin(a) * sp.cos(b) + 3,
                                        sp.sin(a) * sp.sin(b) - 4 * sp.cos(a)]))
def test_a_denominator_with_a_sine_is_made_free_of_it(p, den):
    """With a sine in the denominator the reference's form depends on how ``together`` wrote
    the fraction; the ring's does not (two writings, one form), has a denominator without
    sines, and equals the reference's modulo the circle (the reference reduces the difference
    to zero)."""
    form = reduce_trig(p / den)
    names = trig_symbols(p / den + sp.sin(b) + sp.sin(a))
    sines = {s for _, s in names.values()}
    assert not sp.fraction(form)[1].free_symbols & sines
    other = p * (sp.cos(b) + sp.sin(a)) / sp.expand(den * (sp.cos(b) + sp.sin(a)))
    assert reduce_trig(other, names) == reduce_trig(p / den, names)
    assert ref.reduce_trig(form.xreplace(_back(names)) - p / den, names) == 0


def test_what_the_ring_cannot_hold_exactly_is_refused():
    with pytest.raises(ValueError):
        reduce_trig(sp.sqrt(x) * sp.cos(a))
    with pytest.raises(ValueError):
        reduce_trig(sp.sin(a + b))
    with pytest.raises(ValueError):
        reduce_trig(sp.Float(0.1) * sp.cos(a))
    with pytest.raises(ZeroDivisionError):
        reduce_trig(1 / (sp.sin(a) ** 2 + sp.cos(a) ** 2 - 1))
    problem = _quad()
    v = problem.system.x
    problem.frame_rotation = ((0, 1, 2), rotation_rpy(v[6:9]) * ca.sqrt(1 + v[0] ** 2))
    assert reduce_frame(problem) is None


def test_the_ring_inverse_is_exact_and_refuses_a_matrix_singular_on_the_circle():
    """``A A^-1 = I`` exactly for a matrix with a sine on its diagonal (a denominator with a
    sine, made free of it); a matrix whose rows agree modulo the circle has no inverse."""
    m = sp.Matrix([[sp.sin(a) + 2, sp.cos(a) * x], [sp.tan(b), 1 / (sp.cos(b) + 3)]])
    ring = TrigRing([x], trig_symbols(m))
    inv = ring.inverse_matrix(ring.matrix(m))
    identity = ring.to_matrix(ring.matmul(ring.matrix(m), inv))
    assert identity == sp.eye(2)
    sines = {s for _, s in trig_symbols(m).values()}
    assert not any(sp.fraction(e)[1].free_symbols & sines for e in ring.to_matrix(inv))
    singular = sp.Matrix([[sp.sin(a) ** 2, x], [1 - sp.cos(a) ** 2, x]])
    ring = TrigRing([x], trig_symbols(singular))
    with pytest.raises(ZeroDivisionError):
        ring.inverse_matrix(ring.matrix(singular))

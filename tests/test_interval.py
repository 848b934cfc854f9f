"""Interval inclusions over CasADi SX graphs (:mod:`ioext_pin.engine.interval`).

Every operation's inclusion must contain the values at 10^6 random points of its boxes (values
computed by CasADi's own evaluation of the same expression), including boxes across the branch
cut of atan2, sqrt and log near 0 and division near 0; IEEE operations on point boxes must
contain the exact real result (rational arithmetic), which fails without outward rounding.
"""

from __future__ import annotations

import math
from fractions import Fraction

import casadi as ca
import numpy as np
import pytest

from ioext_pin.engine.interval import IntervalProgram, UnsupportedOperation

N_BOXES = 1000
N_POINTS = 100       # 10^5 points per operation in the default suite
N_POINTS_SLOW = 1000  # 10^6 in the slow test

UNARY = {
    "neg": lambda a: -a, "sq": lambda a: a * a, "sqrt": ca.sqrt, "sin": ca.sin, "cos": ca.cos,
    "tan": ca.tan, "exp": ca.exp, "log": ca.log, "fabs": ca.fabs, "inv": lambda a: 1 / a,
    "atan": ca.atan, "twice": lambda a: a + a, "pow3": lambda a: a ** 3,
    "pow_half": lambda a: a ** 0.5, "pow_m2": lambda a: a ** -2, "tanh": ca.tanh,
    "sinh": ca.sinh, "cosh": ca.cosh, "asin": ca.asin, "acos": ca.acos,
}
BINARY = {
    "add": lambda a, b: a + b, "sub": lambda a, b: a - b, "mul": lambda a, b: a * b,
    "div": lambda a, b: a / b, "atan2": ca.atan2, "fmin": ca.fmin, "fmax": ca.fmax,
    "pow": lambda a, b: a ** b,
}


def _boxes(rng: np.random.Generator, n: int, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Boxes of every kind: wide, thin, straddling 0, touching 0, near the +-pi/2 and +-pi
    points, around the negative x axis (atan2's cut)."""
    c = rng.normal(0.0, scale, n)
    w = scale * 10.0 ** rng.uniform(-8, 0.5, n)
    special = rng.integers(0, 6, n)
    c = np.where(special == 1, 0.0, c)                                # straddling 0
    c = np.where(special == 2, w / 2, c)                              # touching 0 from above
    c = np.where(special == 3, np.pi / 2 * rng.choice([-1, 1, 3], n), c)
    c = np.where(special == 4, np.pi * rng.choice([-1, 1], n), c)
    c = np.where(special == 5, 1e-9 * rng.normal(size=n), c)           # near 0, thin
    return c - w / 2, c + w / 2


def _points(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray,
            n_points: int) -> np.ndarray:
    """n_points points per box (the corners included), shape (n_boxes, n_points)."""
    t = rng.random((lo.size, n_points))
    t[:, 0], t[:, 1] = 0.0, 1.0
    return np.clip(lo[:, None] + (hi - lo)[:, None] * t, lo[:, None], hi[:, None])


def _check_inclusion(expr_fn, n_args: int, seed: int, n_points: int = N_POINTS,
                     scale: float = 3.0) -> None:
    rng = np.random.default_rng(seed)
    x = ca.SX.sym("x", n_args)
    expr = expr_fn(*[x[i] for i in range(n_args)])
    fn = ca.Function("f", [x], [expr])
    program = IntervalProgram(fn)
    bounds = [_boxes(rng, N_BOXES, scale) for _ in range(n_args)]
    if n_args == 2:  # every third first-argument box straddles 0 (atan2's cut, x / y near 0)
        ylo, yhi = bounds[0]
        bounds[0] = (np.where(np.arange(N_BOXES) % 3 == 0, -np.abs(ylo) - 1e-3, ylo),
                     np.where(np.arange(N_BOXES) % 3 == 0, np.abs(yhi) + 1e-3, yhi))
    lo = np.stack([b[0] for b in bounds], axis=1)
    hi = np.stack([b[1] for b in bounds], axis=1)
    Lo, Hi = program.evaluate(lo, hi)
    Lo, Hi = Lo[:, 0, 0], Hi[:, 0, 0]
    pts = np.stack([_points(rng, lo[:, i], hi[:, i], n_points) for i in range(n_args)], axis=-1)
    flat = pts.reshape(-1, n_args)
    vals = np.asarray(fn.map(flat.shape[0])(flat.T), float).reshape(N_BOXES, n_points)
    defined = np.isfinite(vals)
    inside = (vals >= Lo[:, None]) & (vals <= Hi[:, None])
    bad = defined & ~inside
    assert not bad.any(), (
        f"{int(bad.sum())} points outside; first box {lo[np.argmax(bad.any(1))]}"
        f"..{hi[np.argmax(bad.any(1))]} -> [{Lo[np.argmax(bad.any(1))]}, "
        f"{Hi[np.argmax(bad.any(1))]}]")
    # A box where the function is undefined somewhere must not claim a finite range there.
    undefined_box = (~defined).any(axis=1) & ~np.isnan(vals).all(axis=1)
    nan_box = np.isnan(vals).any(axis=1)
    assert np.all(~nan_box | (Lo == -np.inf) | (Hi == np.inf) | undefined_box)


@pytest.mark.parametrize("name", sorted(UNARY))
def test_unary_inclusion_contains_sampled_values(name: str) -> None:
    _check_inclusion(UNARY[name], 1, seed=sorted(UNARY).index(name))


@pytest.mark.parametrize("name", sorted(BINARY))
def test_binary_inclusion_contains_sampled_values(name: str) -> None:
    _check_inclusion(BINARY[name], 2, seed=100 + sorted(BINARY).index(name))


@pytest.mark.slow
def test_every_inclusion_contains_a_million_sampled_values() -> None:
    for k, name in enumerate(sorted(UNARY)):
        _check_inclusion(UNARY[name], 1, seed=1000 + k, n_points=N_POINTS_SLOW)
    for k, name in enumerate(sorted(BINARY)):
        _check_inclusion(BINARY[name], 2, seed=2000 + k, n_points=N_POINTS_SLOW)


def test_atan2_across_the_branch_cut_is_the_full_circle() -> None:
    x = ca.SX.sym("x", 2)
    program = IntervalProgram(ca.Function("f", [x], [ca.atan2(x[0], x[1])]))
    Lo, Hi = program.evaluate(np.array([[-1e-3, -2.0]]), np.array([[1e-3, -1.0]]))
    assert Lo[0, 0, 0] <= -np.pi and Hi[0, 0, 0] >= np.pi
    Lo, Hi = program.evaluate(np.array([[0.5, 1.0]]), np.array([[1.0, 2.0]]))  # no cut
    assert 0.0 < Lo[0, 0, 0] and Hi[0, 0, 0] < np.pi / 2


def test_division_by_a_box_holding_zero_is_unbounded() -> None:
    x = ca.SX.sym("x", 2)
    program = IntervalProgram(ca.Function("f", [x], [x[0] / x[1]]))
    Lo, Hi = program.evaluate(np.array([[1.0, -1e-12]]), np.array([[2.0, 1e-12]]))
    assert Lo[0, 0, 0] == -np.inf and Hi[0, 0, 0] == np.inf


# Values whose exact sums, products, quotients and roots are not doubles.
_EXACT_CASES = [(0.1, 0.2), (1.0 / 3.0, 3.0), (2.0 / 3.0, 0.7), (1e16, 1.0), (0.3, -0.1)]


@pytest.mark.parametrize("a,b", _EXACT_CASES)
def test_ieee_operations_contain_the_exact_real_result(a: float, b: float) -> None:
    """Without outward rounding the point box [fl(a op b)] misses the exact result: this is
    what breaks if the rounding is dropped."""
    x = ca.SX.sym("x", 2)
    fn = ca.Function("f", [x], [ca.vertcat(x[0] + x[1], x[0] - x[1], x[0] * x[1], x[0] / x[1],
                                           ca.sqrt(ca.fabs(x[0])))])
    Lo, Hi = IntervalProgram(fn).evaluate(np.array([[a, b]]), np.array([[a, b]]))
    fa, fb = Fraction(a), Fraction(b)
    exact = [fa + fb, fa - fb, fa * fb, fa / fb]
    for k, value in enumerate(exact):
        assert Fraction(Lo[0, k, 0]) <= value <= Fraction(Hi[0, k, 0]), k
    assert Fraction(Lo[0, 4, 0]) ** 2 <= abs(fa) <= Fraction(Hi[0, 4, 0]) ** 2
    # At least one of these is inexact in binary, so its box must have positive width.
    inexact = [k for k, value in enumerate(exact) if Fraction(float(value)) != value]
    assert inexact and all(Lo[0, k, 0] < Hi[0, k, 0] for k in inexact)


def test_matrix_output_layout_and_structural_zeros() -> None:
    x = ca.SX.sym("x", 2)
    M = ca.SX(3, 2)
    M[0, 1] = x[0]
    M[2, 0] = x[1] * 2
    M[1, 1] = 5.0
    fn = ca.Function("f", [x], [M])
    Lo, Hi = IntervalProgram(fn).evaluate(np.array([[1.0, 2.0]]), np.array([[1.5, 3.0]]))
    assert Lo.shape == (1, 3, 2)
    ref = np.array([[0.0, 1.0], [0.0, 5.0], [4.0, 0.0]])
    ref_hi = np.array([[0.0, 1.5], [0.0, 5.0], [6.0, 0.0]])
    np.testing.assert_allclose(Lo[0], ref, rtol=1e-15)
    np.testing.assert_allclose(Hi[0], ref_hi, rtol=1e-15)


def test_unsupported_opcode_is_refused() -> None:
    x = ca.SX.sym("x", 1)
    with pytest.raises(UnsupportedOperation, match="OP_"):
        IntervalProgram(ca.Function("f", [x], [ca.erf(x)]))


def test_product_and_quotient_are_the_rounded_hull_of_the_corners() -> None:
    """``*`` and ``/`` give exactly the textbook inclusion: the min and max of the four corner
    values (all four formed and compared one by one here, in Python floats), unbounded where a
    corner is NaN (``0 * inf``) or the divisor box holds 0, then one ulp outwards; on boxes
    with zero, signed-zero, infinite and ordinary bounds."""
    rng = np.random.default_rng(3)
    pool = np.array([0.0, -0.0, np.inf, -np.inf, 1.0, -2.5, 1e-310, -1e300, 3.0, 0.5])
    ends = np.concatenate([rng.choice(pool, (400, 4)), rng.normal(size=(400, 4))])
    a, b = np.sort(ends[:, :2], axis=1), np.sort(ends[:, 2:], axis=1)
    x = ca.SX.sym("x", 4)
    fn = ca.Function("f", [x], [ca.vertcat(x[0] * x[1], x[2] / x[3])])
    Lo, Hi = IntervalProgram(fn).evaluate(np.column_stack([a[:, 0], b[:, 0]] * 2),  # x0, x2 in a
                                          np.column_stack([a[:, 1], b[:, 1]] * 2))
    for k, ((a0, a1), (b0, b1)) in enumerate(zip(a, b)):
        for j, (op, pole) in enumerate([(lambda u, v: u * v, False),
                                        (lambda u, v: u / v if v != 0 else math.nan,
                                         b0 <= 0.0 <= b1)]):
            with np.errstate(all="ignore"):
                corners = [float(np.float64(op(np.float64(u), np.float64(v))))
                           for u in (a0, a1) for v in (b0, b1)]
            if pole or any(math.isnan(c) for c in corners):
                want = (-math.inf, math.inf)
            else:
                want = (float(np.nextafter(min(corners), -np.inf)),
                        float(np.nextafter(max(corners), np.inf)))
            assert (Lo[k, j, 0], Hi[k, j, 0]) == want, (k, j, a0, a1, b0, b1)


def test_outward_rounding_is_nextafter_bit_for_bit() -> None:
    """The rounding's one step down (and, by negation, up) equals ``numpy.nextafter`` on every
    kind of double: 10^6 random bit patterns (every exponent, subnormals), signed zeros, the
    smallest subnormals, the largest finite values and the infinities."""
    from ioext_pin.engine.interval import _round, next_down, next_up

    rng = np.random.default_rng(5)
    bits = rng.integers(np.iinfo(np.int64).min, np.iinfo(np.int64).max, 10**6, dtype=np.int64)
    big, tiny = np.finfo(float).max, np.nextafter(0.0, 1.0)
    special = np.array([0.0, -0.0, np.inf, -np.inf, tiny, -tiny, 2 * tiny, -2 * tiny, big, -big,
                        np.finfo(float).tiny, -np.finfo(float).tiny, 1.0, -1.0, 0.5, -2.0])
    x = np.concatenate([bits.view(np.float64), special])
    x = x[~np.isnan(x)]
    lo, hi = _round(x, x)
    with np.errstate(over="ignore"):
        want_lo, want_hi = np.nextafter(x, -np.inf), np.nextafter(x, np.inf)
    assert np.array_equal(lo.view(np.int64), want_lo.view(np.int64))
    assert np.array_equal(hi.view(np.int64), want_hi.view(np.int64))
    assert np.array_equal(next_down(x).view(np.int64), want_lo.view(np.int64))
    assert np.array_equal(next_up(x).view(np.int64), want_hi.view(np.int64))
    nan_lo, nan_hi = _round(np.array([np.nan]), np.array([np.nan]))
    assert nan_lo[0] == -np.inf and nan_hi[0] == np.inf   # "no information"

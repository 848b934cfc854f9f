"""The branch-and-bound proof of full row rank (:mod:`ioext_pin.engine.proof`) and the
Condition 2 certificate (:mod:`ioext_pin.engine.certify`), each against an independent
computation: numpy's SVD on random and locally minimised states, a closed form, a synthetic
matrix whose singular set is known exactly."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import minimize

from ioext_pin.engine.certify import certify
from ioext_pin.engine.envelope import Envelope
from ioext_pin.engine.operating import SINGULAR_SIGMA, equilibration, hover_state
from ioext_pin.engine.proof import (
    ProofBudget,
    box_bounds,
    centered_bounds,
    point_values,
    prove_full_rank,
)
from ioext_pin.platforms.pvtol import load_pvtol


def _sigma_min(mats: np.ndarray) -> np.ndarray:
    return np.linalg.svd(mats, compute_uv=False)[:, -1]


def _sampled_minimum(fn: ca.Function, lo: np.ndarray, hi: np.ndarray, r: np.ndarray,
                     c: np.ndarray, n_random: int, n_polished: int, seed: int) -> float:
    """min sigma_min(S_r fn S_c) over random states and locally minimised ones (Nelder-Mead
    from the smallest random ones): an upper bound of the true minimum."""
    rng = np.random.default_rng(seed)
    X = lo + (hi - lo) * rng.random((n_random, lo.size))
    vals = _sigma_min(r[None, :, None] * point_values(fn, X) * c[None, None, :])
    best = float(vals.min())

    def f(v: np.ndarray) -> float:
        x = np.clip(v, lo, hi)
        return float(_sigma_min(r[None, :, None] * point_values(fn, x[None]) * c[None, None, :])[0])

    for i in np.argsort(vals)[:n_polished]:
        res = minimize(f, X[i], method="Nelder-Mead", options={"maxiter": 400})
        best = min(best, f(res.x))
    return best


def _slab_function(a: float) -> ca.Function:
    """F(x) = [[x0 - a, x1], [0, 1 + x1^2]] on [-1, 1]^2: sigma_min = 0 exactly on x0 = a."""
    x = ca.SX.sym("x", 2)
    F = ca.SX(2, 2)
    F[0, 0] = x[0] - a
    F[0, 1] = 0.01 * x[1]
    F[1, 1] = 1 + x[1] ** 2
    return ca.Function("F", [x], [F])


LO2, HI2 = np.array([-1.0, -1.0]), np.array([1.0, 1.0])


@pytest.mark.parametrize("a", [0.7316952, -0.4839161])
def test_thin_slab_is_found_where_samples_miss_it(a: float) -> None:
    """The singular set x0 = a is a line; sigma_min <= 1e-6 only in a slab of width ~2e-6 which
    10^4 random samples miss. The proof must find a state inside it, on either side of the
    first bisection (a proof that skipped one half of a box would report "proven")."""
    fn = _slab_function(a)
    X = LO2 + (HI2 - LO2) * np.random.default_rng(1).random((10_000, 2))
    assert _sigma_min(point_values(fn, X)).min() > SINGULAR_SIGMA   # the samples miss it
    res = prove_full_rank(fn, ("x0", "x1"), LO2, HI2, threshold=SINGULAR_SIGMA)
    assert res.status == "violated"
    cex = res.counterexample
    assert cex is not None and abs(cex.state["x0"] - a) <= 2e-6
    # independent check of the counterexample
    M = np.array([[cex.state["x0"] - a, 0.01 * cex.state["x1"]], [0, 1 + cex.state["x1"] ** 2]])
    assert np.linalg.svd(M, compute_uv=False)[-1] <= SINGULAR_SIGMA


def _near_singular_function(a: float, expanded: bool = False) -> ca.Function:
    """F(x) = [[(x0 - a)^2 + 1e-4, 0.01 x1], [0, 1 + x1^2]]: nonsingular (sigma_min about 1e-4
    near x0 = a). ``expanded``: the first entry written ``x0^2 - 2 a x0 + a^2 + 1e-4``, whose
    natural inclusion reaches below 0 on every box much wider than 1e-4 around x0 = a (the
    dependency problem), so that no small budget can prove it."""
    x = ca.SX.sym("x", 2)
    F = ca.SX(2, 2)
    F[0, 0] = (x[0] * x[0] - 2 * a * x[0] + a * a + 1e-4 if expanded
               else (x[0] - a) ** 2 + 1e-4)
    F[0, 1] = 0.01 * x[1]
    F[1, 1] = 1 + x[1] ** 2
    return ca.Function("F", [x], [F])


def test_exhausted_budget_is_undecided_never_proven() -> None:
    """With a budget of a few boxes the answer is undecided, with an open volume; with the
    default budget proven, below the sampled minimum and within the stated factor 3."""
    fn = _near_singular_function(0.7316952, expanded=True)
    small = prove_full_rank(fn, ("x0", "x1"), LO2, HI2, threshold=SINGULAR_SIGMA,
                            budget=ProofBudget(max_boxes=3))
    assert small.status == "undecided" and small.open_fraction > 0.0
    timed = prove_full_rank(fn, ("x0", "x1"), LO2, HI2, threshold=SINGULAR_SIGMA,
                            budget=ProofBudget(seconds=0.0))
    assert timed.status == "undecided"
    full = prove_full_rank(fn, ("x0", "x1"), LO2, HI2, threshold=SINGULAR_SIGMA,
                           budget=ProofBudget(seconds=600.0))
    assert full.status == "proven" and full.tight
    true_min = _sampled_minimum(fn, LO2, HI2, np.ones(2), np.ones(2), 100_000, 5, seed=2)
    assert 0 < full.bound <= true_min
    assert true_min <= 3.0 * full.bound   # the stated tightness factor (2 - t) / t, t = 0.5


def test_depth_limit_is_undecided() -> None:
    fn = _near_singular_function(0.7316952, expanded=True)
    res = prove_full_rank(fn, ("x0", "x1"), LO2, HI2, threshold=SINGULAR_SIGMA,
                          budget=ProofBudget(max_depth=1))
    assert res.status == "undecided" and 0.0 < res.open_fraction <= 1.0


def test_only_the_states_the_matrix_depends_on_are_searched() -> None:
    x = ca.SX.sym("x", 4)
    fn = ca.Function("F", [x], [ca.vertcat(ca.horzcat(2 + ca.sin(x[2]), 0, 1),
                                           ca.horzcat(0, 1, x[2]))])
    lo, hi = -np.ones(4), np.ones(4)
    res = prove_full_rank(fn, ("a", "b", "c", "d"), lo, hi, threshold=SINGULAR_SIGMA)
    assert res.depends_on == ("c",) and res.status == "proven"


def test_wide_matrix_rank_is_the_row_rank() -> None:
    """A 2x3 matrix whose square parts are singular but whose rows stay independent."""
    x = ca.SX.sym("x", 1)
    F = ca.vertcat(ca.horzcat(x[0], 0, 1), ca.horzcat(0, 1, x[0]))
    fn = ca.Function("F", [x], [F])
    res = prove_full_rank(fn, ("x",), np.array([-1.0]), np.array([1.0]),
                          threshold=SINGULAR_SIGMA)
    assert res.status == "proven"
    X = np.linspace(-1, 1, 2001)[:, None]
    assert res.bound <= _sigma_min(point_values(fn, X)).min()


def test_box_bounds_are_below_every_matrix_of_the_box() -> None:
    """Weyl and preconditioned bounds against numpy's SVD of random members of random interval
    matrices (square and wide)."""
    rng = np.random.default_rng(3)
    for p, m in ((3, 3), (2, 4), (5, 5)):
        M = rng.normal(size=(200, p, m))
        R = np.abs(rng.normal(size=(200, p, m))) * 10.0 ** rng.uniform(-4, -1, (200, 1, 1))
        bound, _ = box_bounds(M - R, M + R)
        for _ in range(50):
            F = M + R * rng.uniform(-1, 1, size=M.shape)
            assert np.all(bound <= _sigma_min(F))


def test_centered_bounds_are_below_every_matrix_of_the_box() -> None:
    """Mean-value bound on F(x) = A + x B + x^2 C, x in [-h, h], against numpy's SVD."""
    rng = np.random.default_rng(4)
    n, p = 300, 3
    A, B, C = (rng.normal(size=(n, p, p)) for _ in range(3))
    h = 10.0 ** rng.uniform(-4, -1, (n, 1))
    JL = (B - 2 * np.abs(C) * h[:, :, None])[..., None]   # dF/dx = B + 2 x C over the box
    JH = (B + 2 * np.abs(C) * h[:, :, None])[..., None]
    bound = centered_bounds(A, A, JL, JH, h)
    assert np.isfinite(bound).any()
    for t in np.linspace(-1, 1, 21):
        x = (t * h)[:, :, None]
        assert np.all(bound <= _sigma_min(A + x * B + x * x * C))


def test_pvtol_gamma_and_A_proven_and_sound() -> None:
    """PVTOL: both matrices proven over the default envelope; each bound is below the minimum
    of sigma_min (equilibrated) over 10^5 random and locally minimised states."""
    problem = load_pvtol()
    cert = certify(problem, problem.default_envelope, budget=ProofBudget(seconds=600.0))
    assert cert.status == "proven"
    lo, hi = problem.default_envelope.bounds(problem)
    for mc, fn in ((cert.gamma, problem.Gamma_fn), (cert.internal, problem.internal_A_fn)):
        assert mc.proof is not None and mc.proof.bound is not None
        r, c = np.array(mc.row_scale), np.array(mc.col_scale)
        true_min = _sampled_minimum(fn, lo, hi, r, c, 100_000, 10, seed=5)
        assert SINGULAR_SIGMA < mc.proof.bound <= true_min
        assert mc.proof.tight and mc.proof.factor == 3.0
        assert true_min <= 3.0 * mc.proof.bound
        raw = _sigma_min(point_values(fn, lo + (hi - lo) * np.random.default_rng(6).random(
            (20_000, lo.size)))).min()
        assert mc.raw_bound is not None and mc.raw_bound <= raw


def test_quad_io_near_hover_proven_below_the_closed_form() -> None:
    """Quad-IO over a small box around hover: proven, and the bound lies below the closed
    form's (sympy, a second derivation) minimum of sigma_min and within the stated factor 3.
    (Over the whole default envelope the proof is undecided within its budget: the natural
    inclusions of this Γ's expression graph are too wide on 6-D boxes.)"""
    from ioext_pin.gamma.closed_form import derive
    from ioext_pin.platforms.quadrotor import load_problem

    problem = load_problem()
    x0 = hover_state(problem)
    half = {"phi": 0.005, "theta": 0.005, "psi": 0.005, "f3": 0.1, "f1": 0.03, "f2": 0.03}
    lo, hi = x0.copy(), x0.copy()
    for name, h in half.items():
        i = problem.state_names.index(name)
        lo[i], hi[i] = x0[i] - h, x0[i] + h
    res = prove_full_rank(problem.Gamma_fn, problem.state_names, lo, hi,
                          threshold=SINGULAR_SIGMA, budget=ProofBudget(seconds=600.0))
    assert res.status == "proven" and res.tight
    closed = derive(problem.platform)
    rng = np.random.default_rng(7)
    X = lo + (hi - lo) * rng.random((300, lo.size))
    smin = np.array([np.linalg.svd(closed.gamma_at(x), compute_uv=False)[-1] for x in X])
    best = float(smin.min())

    def f(v: np.ndarray) -> float:
        return float(np.linalg.svd(closed.gamma_at(np.clip(v, lo, hi)),
                                   compute_uv=False)[-1])

    for i in np.argsort(smin)[:3]:
        best = min(best, f(minimize(f, X[i], method="Nelder-Mead",
                                    options={"maxiter": 300}).x))
    assert res.bound <= best <= 3.0 * res.bound


def test_unsupported_operation_is_undecided() -> None:
    x = ca.SX.sym("x", 1)
    fn = ca.Function("F", [x], [ca.erf(x) + 2])
    res = prove_full_rank(fn, ("x",), np.array([0.0]), np.array([1.0]), threshold=1e-6)
    assert res.status == "undecided" and "OP_" in res.message


def test_equilibration_is_unit_free() -> None:
    """Changing units (diagonal scalings of rows and columns by powers of ten) leaves the
    equilibrated matrix's sigma_min unchanged up to the power-of-two rounding of the scales."""
    rng = np.random.default_rng(8)
    mats = rng.normal(size=(50, 3, 3))
    Dr, Dc = np.diag([1e3, 1.0, 1e-2]), np.diag([1.0, 1e4, 0.1])
    r1, c1 = equilibration(mats)
    scaled = Dr @ mats @ Dc
    r2, c2 = equilibration(scaled)
    s1 = _sigma_min(r1[None, :, None] * mats * c1[None, None, :])
    s2 = _sigma_min(r2[None, :, None] * scaled * c2[None, None, :])
    assert np.all(np.abs(np.log2(s1 / s2)) <= 2.0)


def test_operating_points_are_checked_exactly() -> None:
    """An operating point where PVTOL's internal A is singular (f = 0) is a violation at that
    point, named and printed, before any proof."""
    problem = load_pvtol()
    data = {"state": {k: [v.lo, v.hi] for k, v in problem.default_envelope.ranges.items()},
            "operating_points": {"idle": {"f": 0.0}, "fast": {"vx": 4.0}}}
    data["state"]["f"] = [0.0, 30.0]
    envelope = Envelope.from_mapping(data, "test envelope")
    cert = certify(problem, envelope, prove=False)
    assert cert.status == "violated"
    bad = cert.internal.failing_point()
    assert bad is not None and bad.name == "idle" and bad.state["f"] == 0.0
    assert [pt.name for pt in cert.gamma.points] == ["hover trim", "idle", "fast"]
    assert math.isclose(cert.gamma.points[0].state["f"], problem.weight)


def test_spectral_norm_bound_is_above_numpys_and_below_frobenius() -> None:
    from ioext_pin.engine.proof import _norm2_upper
    rng = np.random.default_rng(11)
    E = np.abs(rng.standard_normal((5000, 6, 7))) * 10.0 ** rng.uniform(-6, 6, (5000, 1, 1))
    E[:100, :, 0] *= 1e12                             # one dominant column
    bound = _norm2_upper(E)
    assert np.all(bound >= np.linalg.norm(E, 2, axis=(1, 2)))
    assert np.all(bound <= np.sqrt(np.sum(E * E, axis=(1, 2))) * (1 + 1e-12))


def test_power_of_two_scaling_is_exact_and_rounds_only_outside_the_normal_range() -> None:
    from ioext_pin.engine.proof import _scaled_bounds
    rng = np.random.default_rng(12)
    Lo = rng.standard_normal((50, 3, 4))
    Hi = Lo + np.abs(rng.standard_normal((50, 3, 4)))
    rows, cols = 2.0 ** rng.integers(-20, 20, 3), 2.0 ** rng.integers(-20, 20, 4)
    lo, hi = _scaled_bounds(Lo, Hi, rows, cols)
    s = rows[:, None] * cols[None, :]
    assert np.array_equal(lo, Lo * s) and np.array_equal(hi, Hi * s)
    tiny = np.full((1, 3, 4), 3e-300)
    lo, hi = _scaled_bounds(tiny, tiny, 2.0 ** -60 * np.ones(3), np.ones(4))
    assert np.all(lo < tiny * 2.0 ** -60) and np.all(hi > tiny * 2.0 ** -60)  # subnormal: widened
    huge = np.full((1, 3, 4), 1e300)
    lo, hi = _scaled_bounds(huge, huge, 2.0 ** 60 * np.ones(3), np.ones(4))
    assert np.all(np.isfinite(lo)) and np.all(hi == np.inf)   # overflow: never an inf lower bound


def test_polish_runs_blas_on_one_thread_and_restores_it():
    """The counterexample's local minimisation runs with one BLAS thread (its products are of
    a few states) and finds the minimum of a smooth function inside its box; the pools are
    as before afterwards."""
    from threadpoolctl import threadpool_info

    from ioext_pin.engine.proof import _polish

    before = [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"]
    seen: list[int] = []

    def sigma(x: np.ndarray) -> np.ndarray:
        if len(seen) < 8:         # (reading the pools is slow)
            seen.extend(pool["num_threads"] for pool in threadpool_info()
                        if pool["user_api"] == "blas")
        return np.sqrt(np.sum((x - [0.3, -0.2]) ** 2, axis=1) + 0.01)

    x, value = _polish(sigma, np.array([[1.0, 1.0]]), np.array([-1.0, -1.0]), np.ones(2))
    assert seen and set(seen) == {1}
    assert np.allclose(x, [0.3, -0.2], atol=1e-4) and value == pytest.approx(0.1, rel=1e-6)
    assert [pool["num_threads"] for pool in threadpool_info()
            if pool["user_api"] == "blas"] == before

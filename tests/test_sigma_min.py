"""The batch kernel's sigma_min path (ioext_pin.gamma.batch, ``BatchKernel.sigma_min``) against
the slow reference: numpy's SVD and the one definition of singular in engine.conditioning."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from _matrices import matrix_function, states, vm_matrices

from ioext_pin.engine.conditioning import singular_mask
from ioext_pin.gamma import batch

URDF = Path(__file__).resolve().parents[1] / "urdf"

# the kernels go to the suite's compile cache (no cache behaviour is tested here: see
# test_batch.py and test_codegen.py), so a second `make test` does not build them again


#: ulps of sigma_max every backward-stable sigma_min carries beside its relative accuracy (the
#: rounding of the matrix itself: ~eps |M|_2 absolute, LAPACK's and the kernel's alike, so two
#: such values of an ill-conditioned matrix differ by a few of them on any CPU)
ULPS_OF_SIGMA_MAX = 32


def reference(M: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Slow reference: (sigma_min, singular flag, sigma_max), NaN where M has a non-finite
    entry."""
    bad = ~np.isfinite(M).all(axis=(1, 2))
    s = np.linalg.svd(np.where(bad[:, None, None], 0.0, M), compute_uv=False)
    smin = np.where(bad, np.nan, s[:, -1])
    flag = np.where(bad, np.nan, singular_mask(s[:, -1], s[:, 0]).astype(float))
    return smin, flag, s[:, 0]


def check(kernel: batch.BatchKernel, X: np.ndarray, rtol: float = 1e-10) -> None:
    """The kernel's sigma_min path against numpy's SVD: the same undefined states and singular
    verdicts, and regular values within ``rtol`` relative plus ULPS_OF_SIGMA_MAX ulps of
    sigma_max."""
    smin, flag = kernel.sigma_min(X)
    ref_min, ref_flag, ref_max = reference(kernel.evaluate(X))
    np.testing.assert_array_equal(np.isnan(smin), np.isnan(ref_min))
    np.testing.assert_array_equal(flag, ref_flag)
    ok = ~np.isnan(ref_min) & (ref_flag == 0)
    allowed = rtol * ref_min[ok] + ULPS_OF_SIGMA_MAX * np.finfo(float).eps * ref_max[ok]
    err = np.abs(smin[ok] - ref_min[ok])
    assert (err <= allowed).all(), (f"sigma_min off by up to {np.max(err / allowed):.2f}x the "
                                    f"allowance (rtol {rtol:g} + {ULPS_OF_SIGMA_MAX} ulps of "
                                    f"sigma_max)")
    np.testing.assert_allclose(kernel.metric(X, "sigma_min"), smin)


def test_random_matrices_match_numpy():
    kernel = batch.batch_kernel(matrix_function())
    check(kernel, states(1003, seed=2))            # tail block padded


def _scaled(name: str, diag: list) -> ca.Function:
    """U diag(...) V^T with fixed random orthogonal U, V and the diagonal's entries given as
    expressions of x (2 inputs)."""
    x = ca.SX.sym("x", 2)
    rng = np.random.default_rng(11)
    U, _ = np.linalg.qr(rng.normal(size=(len(diag), len(diag))))
    V, _ = np.linalg.qr(rng.normal(size=(len(diag), len(diag))))
    D = ca.diag(ca.vertcat(*[d(x) for d in diag]))
    return ca.Function(name, [x], [ca.DM(U) @ D @ ca.DM(V.T)])


def test_clustered_ill_conditioned_singular_and_undefined():
    """Clustered smallest values (the certificate fails: exact fallback), cond up to 1e12,
    exact rank loss, the 1e-9 threshold from both sides, and NaN/inf entries."""
    fn = _scaled("cluster", [lambda x: 1.0, lambda x: 0.7, lambda x: 0.3,
                             lambda x: x[0] * (1 + x[1]), lambda x: x[0] / (1 + x[1])])
    kernel = batch.batch_kernel(fn)
    X = np.array([[0.2, 0.0], [0.2, 1e-9], [0.2, 1e-3], [0.2, 0.5], [1e-6, 0.1], [1e-12, 0.1],
                  [0.0, 0.3], [2e-9, 0.0], [5e-10, 0.0], [np.nan, 0.1], [np.inf, 0.2],
                  [0.25, -1.0]] * 3)
    check(kernel, X, rtol=1e-8)
    smin, flag = kernel.sigma_min(X[:12])
    assert flag.tolist()[:9] == [0, 0, 0, 0, 0, 1, 1, 0, 1]
    assert np.isnan(flag[9:]).all() and np.isnan(smin[9:]).all()


def test_scales_on_both_sides_of_the_plane_range():
    """Matrices scaled by e^x0 from 1e-75 to 1e75: tr S = |R^-1|_F^2 from ~1e150 to ~1e-150,
    inside the range [1e-140, 1e140] where the kernel squares S unscaled and outside it (S / tr
    S), lanes of both kinds in one block: numpy's values either way."""
    fn = _scaled("scaled", [lambda x, w=w: w * ca.exp(x[0]) for w in (1.0, 0.7, 0.3, 0.2, 0.1)])
    kernel = batch.batch_kernel(fn)
    X = np.array([[-172.0, 0.0], [-138.0, 0.0], [0.0, 0.0], [138.0, 0.0], [172.0, 0.0]] * 3)
    check(kernel, X)


def test_wide_and_tall():
    x = ca.SX.sym("x", 3)
    rows = [ca.horzcat(x[0], 1, ca.sin(x[1]), 0.5), ca.horzcat(ca.cos(x[2]), x[1], 2, x[0] * x[2])]
    M = ca.vertcat(*rows)
    X = states(64, seed=3)[:, :3]
    for m in (M, M.T):
        check(batch.batch_kernel(ca.Function("wide", [x], [m])), X)


@pytest.mark.parametrize("name", ["quad_io", "quad_io_tool", "quad_io_tool_tip", "hexa_io",
                                  "quad_io_single"])
def test_every_bundled_platform(name):
    from ioext_pin.platforms.model import load_platform
    from ioext_pin.platforms.quadrotor import build_problem

    problem = build_problem(load_platform(URDF / f"{name}.toml"))
    X = problem.default_envelope.sample(problem, 4000, 1)
    kernel = batch.batch_kernel(problem.Gamma_fn)
    check(kernel, X)
    a = batch.batch_kernel(problem.internal_A_fn)
    check(a, X)


def test_a_platform_that_is_not_ours(tmp_path):
    """Tilted, offset auxiliary rotors: the certified path still agrees with numpy."""
    from _platforms import tilted_platform

    from ioext_pin.platforms.model import load_platform
    from ioext_pin.platforms.quadrotor import build_problem

    problem = build_problem(load_platform(tilted_platform(tmp_path)))
    check(batch.batch_kernel(problem.Gamma_fn), problem.default_envelope.sample(problem, 4000, 2))


def test_vm_fallback_same_results(monkeypatch):
    fn = matrix_function("Msmin_vm")
    compiled = batch.batch_kernel(fn)
    monkeypatch.setenv("CC", "/nonexistent/cc")
    with pytest.warns(batch.CodegenWarning if hasattr(batch, "CodegenWarning") else Warning):
        vm = batch.batch_kernel(fn)
    X = states(40, seed=5)
    for a, b in zip(vm.sigma_min(X), compiled.sigma_min(X)):
        np.testing.assert_allclose(a, b, rtol=1e-10)
    ref = vm_matrices(fn, X)
    np.testing.assert_allclose(vm.sigma_min(X)[0], np.linalg.svd(ref, compute_uv=False)[:, -1],
                               rtol=1e-12)


def _pattern_fill_ok(nonzero: np.ndarray, rows: list, cols: list, extent: list) -> bool:
    """Slow reference of householder_qr's claim: in the permuted order, reflector k's support
    (column k's possible nonzeros at rows >= k after reflectors 0..k-1) lies below extent[k]."""
    P = nonzero[np.ix_(rows, cols)].copy()
    for k in range(P.shape[1]):
        support = np.flatnonzero(P[k:, k]) + k
        if support.size and support.max() >= extent[k]:
            return False
        if support.size:                      # the reflector mixes these rows in later columns
            touched = P[support, k + 1:].any(axis=0)
            P[np.ix_(support, np.arange(k + 1, P.shape[1])[touched])] = True
    return True


def test_qr_profile_skips_only_structural_zeros():
    quad = np.ones((6, 6), dtype=bool)
    quad[3:, 4:] = False                             # Quad-IO's Γ
    assert batch._qr_profile(quad) == ([0, 1, 2, 3, 4, 5], [4, 5, 0, 1, 2, 3],
                                       [3, 3, 6, 6, 6, 6])
    assert batch._qr_profile(np.ones((7, 4), dtype=bool))[2] == [7, 7, 7, 7]
    rng = np.random.default_rng(4)
    for _ in range(300):
        shape = (int(rng.integers(2, 8)),) * 2 if rng.random() < 0.5 else (7, 4)
        nonzero = rng.random(shape) < rng.uniform(0.2, 0.9)
        rows, cols, extent = batch._qr_profile(nonzero)
        assert sorted(rows) == list(range(shape[0])) and sorted(cols) == list(range(shape[1]))
        assert _pattern_fill_ok(nonzero, rows, cols, extent)


def _patterned(name: str, zeros: list[tuple[int, int]], shape: tuple[int, int]) -> ca.Function:
    """A matrix of 3 inputs with fixed random weights, trigonometric entries and the given
    structural zeros."""
    x = ca.SX.sym("x", 3)
    rng = np.random.default_rng(sum(map(sum, zeros)) + shape[0])
    W = rng.normal(size=shape)
    M = ca.SX(*shape)
    for r in range(shape[0]):
        for c in range(shape[1]):
            if (r, c) not in zeros:
                M[r, c] = W[r, c] * ca.cos(x[(r + c) % 3]) + 0.3 * ca.sin(x[r % 3]) * (r == c)
    return ca.Function(name, [x], [M])


@pytest.mark.parametrize("zeros, shape", [
    ([(0, 5), (2, 1), (3, 3), (4, 0), (5, 2), (1, 4)], (6, 6)),            # scattered
    ([(r, 2) for r in range(6)], (6, 6)),                                  # a zero column
    ([(0, 0), (1, 0), (2, 1), (5, 3), (6, 3)], (7, 4)),                    # tall
    ([(0, 0), (0, 1), (3, 5)], (4, 6)),                                    # wide
], ids=["scattered", "zero_column", "tall", "wide"])
def test_structural_zero_patterns_match_numpy(zeros, shape):
    """The QR specialised to each function's own zeros gives numpy's sigma_min (a zero column:
    singular everywhere); no pattern is assumed that the function does not have (Quad-IO's own
    block of zeros: test_every_bundled_platform)."""
    kernel = batch.batch_kernel(_patterned("pattern", zeros, shape))
    assert kernel.compiled
    X = states(203, seed=7)[:, :3]
    check(kernel, X)
    if all(c == 2 for _, c in zeros):
        assert (kernel.sigma_min(X)[1] == 1).all()


def test_shared_denominators_one_reciprocal_each():
    """Divisions by a repeated value become one reciprocal and multiplications (4 by d, 2 by e;
    1 / e is CasADi's own inverse, x[0] / (3 + x[2]) stays a division); results agree with the
    CasADi VM."""
    x = ca.SX.sym("x", 3)
    d = 1.5 + ca.sin(x[0])
    e = 2.0 + x[1] * x[1]
    M = ca.vertcat(ca.horzcat(x[0] / d, x[1] / d, 1 / e),
                   ca.horzcat(x[2] / e, ca.cos(x[2]) / d, x[0] / (3 + x[2])),
                   ca.horzcat(x[1] / e, 1.0, x[2] / d))
    sx = batch._as_sx(ca.Function("shared", [x], [M]))
    shared = batch._shared_denominators(sx)
    assert len({number for number, _ in shared.values()}) == 2
    assert sum(first for _, first in shared.values()) == 2 and len(shared) == 6
    kernel = batch.batch_kernel(sx)
    X = states(40, seed=8)[:, :3]
    # quotients and products only (no cancellation): relative to 8 ulps entry by entry (one
    # reciprocal per shared denominator: 1.5 ulps; fused multiply-adds where the CPU has them)
    np.testing.assert_allclose(kernel.evaluate(X), vm_matrices(sx, X),
                               rtol=8 * np.finfo(float).eps, atol=0)

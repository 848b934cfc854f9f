"""Batch kernels (ioext_pin.gamma.batch) against the CasADi virtual machine and numpy.linalg."""

from __future__ import annotations

import multiprocessing
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from _matrices import fresh_cache, matrix_function, small_function, states, vm_matrices  # noqa: F401

from ioext_pin.codegen import CodegenWarning, cache_key
from ioext_pin.errors import ConfigError
from ioext_pin.gamma import batch

EPS = np.finfo(float).eps

# The kernels go to the suite's compile cache (a second `make test` builds none of them); the
# tests of cache behaviour take a fresh one (_matrices.fresh_cache).


def test_batch_kernel_evaluate_and_metrics_match_numpy():
    fn = matrix_function()
    kernel = batch.batch_kernel(fn)
    assert kernel.compiled
    X = states(203)                                 # not a multiple of LANES: padded tail block
    M = kernel.evaluate(X)
    ref = vm_matrices(fn, X)
    np.testing.assert_allclose(M, ref, rtol=1e-12, atol=1e-13)
    smin, smax = kernel.singular_values(X)
    s = np.linalg.svd(ref, compute_uv=False)
    np.testing.assert_allclose(smin, s[:, -1], rtol=1e-9)
    np.testing.assert_allclose(smax, s[:, 0], rtol=1e-12)
    np.testing.assert_allclose(kernel.metric(X, "cond"), s[:, 0] / s[:, -1], rtol=1e-9)
    np.testing.assert_allclose(kernel.det(X), np.linalg.det(ref), rtol=1e-10)
    np.testing.assert_allclose(kernel.metric(X, "det"), np.abs(np.linalg.det(ref)), rtol=1e-10)


def test_singular_values_ill_conditioned_and_singular():
    """Jacobi keeps relative accuracy of tiny singular values (cond 1e10), and exact rank loss."""
    x = ca.SX.sym("x", 2)
    rng = np.random.default_rng(5)
    U, _ = np.linalg.qr(rng.normal(size=(5, 5)))
    V, _ = np.linalg.qr(rng.normal(size=(5, 5)))
    M = ca.DM(U) @ ca.diag(ca.vertcat(1.0, 0.5, 0.1, x[0], x[1])) @ ca.DM(V.T)
    kernel = batch.batch_kernel(ca.Function("svd_case", [x], [M]))
    X = np.array([[1e-10, 0.3], [1e-4, 1e-4], [0.0, 0.2], [0.7, 0.7]])
    smin, smax = kernel.singular_values(X)
    np.testing.assert_allclose(smin[[0, 1, 3]], [1e-10, 1e-4, 0.1], rtol=1e-6)
    assert smin[2] < 1e-15
    np.testing.assert_allclose(smax, 1.0, rtol=1e-14)
    assert kernel.metric(X[2:3], "cond")[0] > 1e14


def test_rectangular_outputs():
    x = ca.SX.sym("x", 3)
    tall = ca.vertcat(ca.horzcat(x[0], 1), ca.horzcat(ca.sin(x[1]), x[2]),
                      ca.horzcat(2, x[0] * x[1]))
    rng_X = states(11)[:, :3]
    for M in (tall, tall.T):
        kernel = batch.batch_kernel(ca.Function("rect", [x], [M]))
        got = kernel.evaluate(rng_X)
        ref = vm_matrices(kernel.function, rng_X)
        np.testing.assert_allclose(got, ref, rtol=1e-13)
        smin, smax = kernel.singular_values(rng_X)
        s = np.linalg.svd(ref, compute_uv=False)
        np.testing.assert_allclose(smin, s[:, -1], rtol=1e-9)
        np.testing.assert_allclose(smax, s[:, 0], rtol=1e-12)
    with pytest.raises(ConfigError, match="square"):
        kernel.det(rng_X)


def test_undefined_states_give_nan_not_numbers():
    x = ca.SX.sym("x", 2)
    kernel = batch.batch_kernel(ca.Function("pole", [x], [ca.diag(ca.vertcat(1 / x[0], x[1]))]))
    X = np.array([[0.0, 1.0], [2.0, 1.0], [np.nan, 1.0]])
    smin, smax = kernel.singular_values(X)
    assert np.isnan(smin[[0, 2]]).all() and np.isnan(smax[[0, 2]]).all()
    np.testing.assert_allclose([smin[1], smax[1]], [0.5, 1.0])
    det = kernel.det(X)
    assert np.isnan(det[[0, 2]]).all() and det[1] == pytest.approx(0.5)


def test_grid_matches_explicit_states():
    fn = matrix_function()
    kernel = batch.batch_kernel(fn)
    x0 = states(1, seed=9)[0]
    xs, ys = np.linspace(-1, 1, 13), np.linspace(-0.5, 0.5, 7)
    for metric in ("sigma_min", "cond", "det"):
        grid = kernel.grid(x0, 6, xs, 3, ys, metric)
        assert grid.shape == (7, 13)
        X = np.repeat(x0[None], xs.size * ys.size, axis=0)
        X[:, 6] = np.tile(xs, ys.size)
        X[:, 3] = np.repeat(ys, xs.size)
        np.testing.assert_allclose(grid, kernel.metric(X, metric).reshape(7, 13), rtol=1e-13)
    with pytest.raises(ConfigError):
        kernel.grid(x0, 6, xs, 6, ys, "sigma_min")


def test_bad_inputs():
    kernel = batch.batch_kernel(matrix_function())
    with pytest.raises(ConfigError, match=r"\(N, 18\)"):
        kernel.evaluate(np.zeros((4, 17)))
    with pytest.raises(ConfigError, match=r"\(N, 18\)"):
        kernel.evaluate_discard(np.zeros((4, 17)))
    assert kernel.evaluate_discard(states(9)) is None
    with pytest.raises(ConfigError, match="unknown metric"):
        kernel.metric(states(2), "trace")
    x, y = ca.SX.sym("x", 2), ca.SX.sym("y", 1)
    with pytest.raises(ConfigError, match="one input"):
        batch.batch_kernel(ca.Function("two", [x, y], [x * y]))


def test_cache_is_reused(fresh_cache):
    fn = small_function("Mcache")
    batch.batch_kernel(fn)
    libs = {p: p.stat().st_mtime_ns for p in fresh_cache.glob("ioext_batch_*.so")}
    assert len(libs) == 1                          # built into the empty cache
    batch._KERNELS.clear()                         # as in a fresh process
    kernel = batch.batch_kernel(fn)
    assert kernel.library in libs
    assert {p: p.stat().st_mtime_ns for p in fresh_cache.glob("ioext_batch_*.so")} == libs
    assert not list(fresh_cache.glob(".build-*"))


def test_functions_of_one_shape_and_zero_pattern_share_the_algebra_object(fresh_cache,
                                                                           monkeypatch):
    """The linear algebra is compiled once per output shape and zero pattern: a second function
    of the same pattern links the first one's object (another pattern has another algebra
    source, hence its own object); each kernel still matches numpy."""
    built: list[str] = []
    real = batch.build_library

    def counting(source, target, *args):
        built.append(target.suffix)
        real(source, target, *args)
    monkeypatch.setattr(batch, "build_library", counting)
    x = ca.SX.sym("x", 18)
    M = small_function("Mshape_a")(x)
    M[2, 0] = 0                                  # a zero pattern no other test has
    first = ca.Function("Mshape_a", [x], [M * ca.sin(x[16])])
    same = ca.Function("Mshape_b", [x], [M * ca.cos(x[17]) + 2.0 * ca.sparsify(M != 0)])
    other = ca.Function("Mshape_c", [x], [ca.vertcat(M[:2, :], ca.DM.zeros(1, 3))])
    kernels = [batch.batch_kernel(first)]
    assert built == [".o", ".so"]                              # a new pattern: its object
    kernels.append(batch.batch_kernel(same))
    assert built == [".o", ".so", ".so"]                       # the same pattern: linked
    algebra = [batch._emit_source(batch._as_sx(f), "p", True, 4).algebra
               for f in (first, same, other)]
    assert algebra[0] == algebra[1] != algebra[2]
    X = states(40, seed=11)
    for kernel in kernels:
        assert kernel.compiled
        want = np.linalg.svd(vm_matrices(kernel.function, X), compute_uv=False)
        smin, smax = kernel.singular_values(X)
        np.testing.assert_allclose(smax, want[:, 0], rtol=1e-12)
        # the smallest to the Jacobi SVD's 1e-10 relative, or 64 ulps of sigma_max (its
        # absolute rounding, for a matrix near rank loss)
        for got in (smin, kernel.sigma_min(X)[0]):
            error = np.abs(got - want[:, -1])
            assert np.all(error <= 1e-10 * want[:, -1] + 64 * EPS * want[:, 0])


def _build_in_child(queue) -> None:
    kernel = batch.batch_kernel(small_function("Mrace"))
    queue.put((kernel.compiled, float(kernel.singular_values(states(8))[0].sum())))


@pytest.mark.slow
def test_concurrent_builds_do_not_corrupt_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("IOEXT_CACHE", str(tmp_path))
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    procs = [ctx.Process(target=_build_in_child, args=(queue,)) for _ in range(3)]
    for p in procs:
        p.start()
    results = [queue.get(timeout=120) for _ in procs]
    for p in procs:
        p.join(timeout=60)
    assert all(ok for ok, _ in results)
    assert len({round(v, 12) for _, v in results}) == 1
    assert len(list(tmp_path.glob("ioext_batch_*.so"))) == 1
    assert not list(tmp_path.glob(".build-*"))


def test_no_compiler_falls_back_to_vm_with_warning(monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    fn = matrix_function("Mvm")
    with pytest.warns(CodegenWarning, match="virtual machine"):
        kernel = batch.batch_kernel(fn)
    assert not kernel.compiled
    X = states(40)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        smin, smax = kernel.singular_values(X)
        M = kernel.evaluate(X)
    ref = vm_matrices(fn, X)
    np.testing.assert_allclose(M, ref, rtol=1e-14)
    s = np.linalg.svd(ref, compute_uv=False)
    np.testing.assert_allclose(smin, s[:, -1], rtol=1e-12)
    np.testing.assert_allclose(kernel.grid(X[0], 0, [0.1, 0.2], 1, [0.3], "cond").shape, (1, 2))


def test_engine_gamma_compiled_matches_engine():
    quadrotor = pytest.importorskip("ioext_pin.platforms.quadrotor")
    problem = quadrotor.load_problem()
    kernel = batch.batch_kernel(problem.Gamma_fn)
    X = states(16, seed=4)
    X[:, 12] = np.linspace(5.0, 40.0, 16)
    np.testing.assert_allclose(kernel.evaluate(X), np.stack([problem.Gamma(x) for x in X]),
                               rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name, change", [("_HEADER_TEMPLATE", lambda v: v + "/* v2 */"),
                                          ("_FUNCTION_TEMPLATE", lambda v: v + "/* v2 */"),
                                          ("_ALGEBRA_TEMPLATE", lambda v: v + "/* v2 */"),
                                          ("SIGMA_MIN_SOURCE", lambda v: v + "/* v2 */"),
                                          ("_SIMD_MATH", lambda v: v[:-1])])
def test_batch_cache_key_covers_the_generator(monkeypatch, name, change):
    """A change of the generated C (template or emitters) must give a new cache entry."""
    fn, cc = matrix_function("Mgen"), "gcc"
    before = cache_key(fn, "batch", cc, batch._OPT_FLAGS, batch._generator_id())
    monkeypatch.setattr(batch, name, change(getattr(batch, name)))
    batch._generator_id.cache_clear()
    try:
        after = cache_key(fn, "batch", cc, batch._OPT_FLAGS, batch._generator_id())
    finally:
        batch._generator_id.cache_clear()
    assert before != after


def test_pairs_match_explicit_states(monkeypatch):
    """pair_singular_values([A[i]; B[j]]) equals singular_values of the stacked states, compiled
    and in the VM."""
    fn = matrix_function()
    kernel = batch.batch_kernel(fn)
    X = states(30, seed=6)
    A, B = X[:5, :13], X[:, 13:]
    stacked = np.hstack([np.repeat(A, len(B), axis=0), np.tile(B, (len(A), 1))])
    ref = kernel.singular_values(stacked)
    for got, want in zip(kernel.pair_singular_values(A, B), ref):
        assert got.shape == (5, 30)
        np.testing.assert_allclose(got.ravel(), want, rtol=1e-14)
    with pytest.raises(ConfigError, match="pairs"):
        kernel.pair_singular_values(A, B[:, 1:])
    monkeypatch.setenv("CC", "/nonexistent/cc")
    with pytest.warns(CodegenWarning):
        vm = batch.batch_kernel(matrix_function("Mpairs_vm"))
    np.testing.assert_allclose(vm.pair_singular_values(A, B)[0].ravel(), ref[0], rtol=1e-9)


def test_a_damaged_kernel_in_the_cache_is_rebuilt(tmp_path):
    """A truncated batch-kernel entry is detected by its checksum sidecar before it is loaded
    (loading a truncated library would kill the process) and rebuilt (every damaged form of a
    cache entry is tested on the shared cache in test_codegen.py)."""
    import os
    import subprocess
    import sys

    script = ("import numpy as np\n"
              "from _matrices import small_function, states, vm_matrices\n"
              "from ioext_pin.gamma.batch import batch_kernel\n"
              "fn = small_function('Mdamaged_kernel')\n"
              "k = batch_kernel(fn)\n"
              "x = states(5)\n"
              "print(k.compiled, float(np.abs(k.metric(x, 'cond') - "
              "np.linalg.cond(vm_matrices(fn, x))).max()))\n")
    env = dict(os.environ, IOEXT_CACHE=str(tmp_path))

    def run() -> str:
        out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                             text=True, timeout=300, cwd=Path(__file__).parent)
        assert out.returncode == 0, out.stderr
        return out.stdout.split()

    compiled, err = run()
    assert compiled == "True" and float(err) < 1e-6
    (entry,) = [p for p in tmp_path.glob("ioext_batch_*.so")]
    size = entry.stat().st_size
    entry.write_bytes(entry.read_bytes()[:100])
    compiled, err = run()
    assert compiled == "True" and float(err) < 1e-6
    assert entry.stat().st_size == size                     # rebuilt in place

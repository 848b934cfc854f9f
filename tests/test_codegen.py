"""Compiled CasADi code (ioext_pin.codegen) against the CasADi virtual machine and numpy.linalg."""

from __future__ import annotations

import multiprocessing
import warnings

import casadi as ca
import numpy as np
import pytest

from ioext_pin import codegen
from ioext_pin.errors import ConfigError


@pytest.fixture(scope="module", autouse=True)
def cache(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    path = tmp_path_factory.mktemp("ioext-cache")
    mp.setenv("IOEXT_CACHE", str(path))
    yield path
    mp.undo()


def matrix_function(name: str = "M") -> ca.Function:
    """A 6x6 matrix of 18 inputs using every kind of operation the engine's Gamma uses."""
    x = ca.SX.sym("x", 18)
    rng = np.random.default_rng(3)
    B = ca.DM(rng.normal(size=(6, 6)))
    c, s = ca.cos(x[6]), ca.sin(x[7])
    rows = [ca.horzcat(c, s * x[0], x[1] / (1.5 + ca.sin(x[2])), ca.exp(0.1 * x[3]),
                       ca.sqrt(1 + x[4] ** 2), ca.tan(0.5 * x[8]))]
    for i in range(1, 6):
        rows.append(ca.horzcat(*[x[(i + j) % 18] * B[i, j] + (c if j == i else 0) for j in range(6)]))
    M = ca.vertcat(*rows)
    M[5, 5] = 0                                   # a structural zero
    return ca.Function(name, [x], [M], ["x"], ["M"])


def states(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, 18))


def vm_matrices(fn: ca.Function, X: np.ndarray) -> np.ndarray:
    return np.stack([np.array(ca.densify(fn(x))) for x in X])


def test_compile_function_matches_vm(cache):
    fn = matrix_function("Mext")
    compiled = codegen.compile_function(fn)
    assert compiled.is_a("External") and compiled.name() == "Mext"
    assert compiled.size_out(0) == fn.size_out(0)
    for x in states(5):
        np.testing.assert_allclose(np.array(compiled(x)), np.array(fn(x)), rtol=1e-13, atol=1e-13)
    assert list(cache.glob("Mext_*.so"))



def test_native_flags_are_bit_identical_to_a_portable_build(tmp_path):
    """-march=native with -ffp-contract=off (no fused multiply-adds): same bits as plain -O2."""
    fn = matrix_function("Mbits")
    generator = ca.CodeGenerator("Mbits.c", {"with_header": False})
    generator.add(fn)
    compiler = codegen.find_compiler()
    outputs = []
    for tag, flags in (("native", codegen._FUNCTION_FLAGS), ("portable", codegen._PORTABLE_FLAGS)):
        target = tmp_path / f"Mbits_{tag}.so"
        codegen._build(generator.dump(), target, compiler, flags, ("-lm",))
        lib = ca.external("Mbits", str(target))
        outputs.append(np.stack([np.array(lib(x)) for x in states(64, seed=7)]))
    assert np.array_equal(outputs[0], outputs[1])


def test_cache_key_covers_flags_and_cpu():
    fn, cc = matrix_function("Mkey"), "gcc"
    keys = {codegen._cache_key(fn, "casadi-codegen", cc, flags)
            for flags in (codegen._FUNCTION_FLAGS, codegen._PORTABLE_FLAGS)}
    assert len(keys) == 2
    model, isa = codegen._cpu_fingerprint().rsplit("|", 1)
    assert model and len(isa) == 16
    assert codegen._cpu_fingerprint() in codegen._toolchain_id(cc)


def test_unsupported_native_flags_fall_back_to_a_portable_build(cache, monkeypatch):
    monkeypatch.setattr(codegen, "_FUNCTION_FLAGS", ("-fno-such-flag-ioext", "-fPIC", "-shared"))
    fn = matrix_function("Mportable")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        compiled = codegen.compile_function(fn)
    assert compiled.is_a("External")
    x = states(1)[0]
    np.testing.assert_array_equal(np.array(compiled(x)), np.array(fn(x)))

def test_batch_kernel_evaluate_and_metrics_match_numpy():
    fn = matrix_function()
    kernel = codegen.batch_kernel(fn)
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
    kernel = codegen.batch_kernel(ca.Function("svd_case", [x], [M]))
    X = np.array([[1e-10, 0.3], [1e-4, 1e-4], [0.0, 0.2], [0.7, 0.7]])
    smin, smax = kernel.singular_values(X)
    np.testing.assert_allclose(smin[[0, 1, 3]], [1e-10, 1e-4, 0.1], rtol=1e-6)
    assert smin[2] < 1e-15
    np.testing.assert_allclose(smax, 1.0, rtol=1e-14)
    assert kernel.metric(X[2:3], "cond")[0] > 1e14


def test_rectangular_outputs():
    x = ca.SX.sym("x", 3)
    tall = ca.vertcat(ca.horzcat(x[0], 1), ca.horzcat(ca.sin(x[1]), x[2]), ca.horzcat(2, x[0] * x[1]))
    rng_X = states(11)[:, :3]
    for M in (tall, tall.T):
        kernel = codegen.batch_kernel(ca.Function("rect", [x], [M]))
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
    kernel = codegen.batch_kernel(ca.Function("pole", [x], [ca.diag(ca.vertcat(1 / x[0], x[1]))]))
    X = np.array([[0.0, 1.0], [2.0, 1.0], [np.nan, 1.0]])
    smin, smax = kernel.singular_values(X)
    assert np.isnan(smin[[0, 2]]).all() and np.isnan(smax[[0, 2]]).all()
    np.testing.assert_allclose([smin[1], smax[1]], [0.5, 1.0])
    det = kernel.det(X)
    assert np.isnan(det[[0, 2]]).all() and det[1] == pytest.approx(0.5)


def test_grid_matches_explicit_states():
    fn = matrix_function()
    kernel = codegen.batch_kernel(fn)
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
    kernel = codegen.batch_kernel(matrix_function())
    with pytest.raises(ConfigError, match=r"\(N, 18\)"):
        kernel.evaluate(np.zeros((4, 17)))
    with pytest.raises(ConfigError, match="unknown metric"):
        kernel.metric(states(2), "trace")
    x, y = ca.SX.sym("x", 2), ca.SX.sym("y", 1)
    with pytest.raises(ConfigError, match="one input"):
        codegen.batch_kernel(ca.Function("two", [x, y], [x * y]))


def test_cache_is_reused(cache):
    fn = matrix_function("Mcache")
    codegen.batch_kernel(fn)
    libs = {p: p.stat().st_mtime_ns for p in cache.glob("ioext_batch_*.so")}
    codegen._KERNELS.clear()                         # as in a fresh process
    kernel = codegen.batch_kernel(fn)
    assert kernel.library in libs
    assert {p: p.stat().st_mtime_ns for p in cache.glob("ioext_batch_*.so")} == libs
    assert not list(cache.glob(".build-*"))


def _build_in_child(queue) -> None:
    kernel = codegen.batch_kernel(matrix_function("Mrace"))
    queue.put((kernel.compiled, float(kernel.singular_values(states(8))[0].sum())))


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
    with pytest.warns(codegen.CodegenWarning, match="virtual machine"):
        kernel = codegen.batch_kernel(fn)
    assert not kernel.compiled
    with pytest.warns(codegen.CodegenWarning):
        assert codegen.compile_function(fn) is fn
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
    quadrotor = pytest.importorskip("ioext_pin.quadrotor")
    problem = quadrotor.load_problem()
    kernel = codegen.batch_kernel(problem.Gamma_fn)
    X = states(16, seed=4)
    X[:, 12] = np.linspace(5.0, 40.0, 16)
    np.testing.assert_allclose(kernel.evaluate(X), np.stack([problem.Gamma(x) for x in X]),
                               rtol=1e-12, atol=1e-12)


def test_batch_cache_key_covers_the_generator(monkeypatch):
    """A change of the generated C (template or emitters) must give a new cache entry."""
    fn, cc = matrix_function("Mgen"), "gcc"
    before = codegen._cache_key(fn, "batch", cc, codegen._OPT_FLAGS, codegen._generator_id())
    monkeypatch.setattr(codegen, "_KERNEL_TEMPLATE", codegen._KERNEL_TEMPLATE + "/* v2 */")
    codegen._generator_id.cache_clear()
    try:
        after = codegen._cache_key(fn, "batch", cc, codegen._OPT_FLAGS, codegen._generator_id())
    finally:
        codegen._generator_id.cache_clear()
    assert before != after

"""CasADi's C code generator + gcc (ioext_pin.codegen) against the CasADi virtual machine."""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np
import pytest
from _matrices import cache, matrix_function, states  # noqa: F401  (cache: autouse fixture)

from ioext_pin import codegen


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
        codegen.build_library(generator.dump(), target, compiler, flags, ("-lm",))
        lib = ca.external("Mbits", str(target))
        outputs.append(np.stack([np.array(lib(x)) for x in states(64, seed=7)]))
    assert np.array_equal(outputs[0], outputs[1])


def test_cache_key_covers_flags_and_cpu():
    fn, cc = matrix_function("Mkey"), "gcc"
    keys = {codegen.cache_key(fn, "casadi-codegen", cc, flags)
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


def test_no_compiler_falls_back_to_vm_with_warning(monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    fn = matrix_function("Mvm")
    with pytest.warns(codegen.CodegenWarning, match="virtual machine"):
        assert codegen.compile_function(fn) is fn

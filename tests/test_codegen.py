"""CasADi's C code generator + gcc (ioext_pin.codegen) against the CasADi virtual machine."""

from __future__ import annotations

import hashlib
import json
import math
import os
import subprocess
import sys
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from _matrices import cache, fresh_cache, matrix_function, states  # noqa: F401  (fixtures)

from ioext_pin import codegen


def test_compile_function_matches_vm(cache):
    fn = matrix_function("Mext")
    compiled = codegen.compile_function(fn)
    assert compiled.is_a("External") and compiled.name() == "Mext"
    assert compiled.size_out(0) == fn.size_out(0)
    for x in states(5):
        np.testing.assert_allclose(np.array(compiled(x)), np.array(fn(x)), rtol=1e-13, atol=1e-13)
    assert list(cache.glob("Mext_*.so"))


def test_target_flags_are_bit_identical_to_a_portable_build_at_every_level(tmp_path):
    """The instruction set's target (-march=x86-64-v3, ...) with -ffp-contract=off (no fused
    multiply-adds): the same IEEE operations as plain -O2, so the same bits (one C source, one
    libm: not two floating-point paths), and the optimisation level (a per-kernel choice)
    changes no bit either."""
    fn = matrix_function("Mbits")
    generator = ca.CodeGenerator("Mbits.c", {"with_header": False})
    generator.add(fn)
    compiler = codegen.find_compiler()
    outputs = []
    builds = [("portable", codegen.function_flags(2, portable=True))] + [
        (f"targeted{level}", codegen.function_flags(level)) for level in (0, 1, 3)]
    for tag, flags in builds:
        target = tmp_path / f"Mbits_{tag}.so"
        codegen.build_library(generator.dump(), target, compiler, flags, ("-lm",))
        lib = ca.external("Mbits", str(target))
        outputs.append(np.stack([np.array(lib(x)) for x in states(64, seed=7)]))
    for tag_output in outputs[1:]:
        assert np.array_equal(outputs[0], tag_output)
    with pytest.raises(ValueError, match="opt_level"):
        codegen.function_flags(4)


def test_cache_key_covers_flags_and_cpu(monkeypatch):
    """The flags (level, instruction set) are in the key; the CPU model only for -march=native
    code (IOEXT_ISA=native), which runs on that model alone."""
    fn, cc = matrix_function("Mkey"), "gcc"
    monkeypatch.setenv("IOEXT_ISA", "sse2")
    keys = {codegen.cache_key(fn, "casadi-codegen", cc, flags)
            for flags in (codegen.function_flags(3), codegen.function_flags(1),
                          codegen.function_flags(3, portable=True))}
    monkeypatch.setenv("IOEXT_ISA", "native")
    native = codegen.cache_key(fn, "casadi-codegen", cc, codegen.function_flags(3))
    assert len(keys | {native}) == 4
    model, isa = codegen._cpu_fingerprint().rsplit("|", 1)
    assert model and len(isa) == 16
    monkeypatch.setattr(codegen, "_cpu_fingerprint", lambda: "another CPU|0")
    assert codegen.cache_key(fn, "casadi-codegen", cc, codegen.function_flags(3)) != native
    monkeypatch.setenv("IOEXT_ISA", "sse2")
    assert codegen.cache_key(fn, "casadi-codegen", cc, codegen.function_flags(3)) in keys


def test_unsupported_native_flags_fall_back_to_a_portable_build(cache, monkeypatch):
    monkeypatch.setattr(codegen, "_TARGETED_FLAGS", ("-fno-such-flag-ioext", "-fPIC", "-shared"))
    fn = matrix_function("Mportable")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        compiled = codegen.compile_function(fn)
    assert compiled.is_a("External")
    x = states(1)[0]
    # gcc's code against the CasADi VM: two floating-point paths (the same operations, but not
    # promised bit for bit): 4 ulps relative, the matrix's largest entry the scale near zero
    want = np.array(fn(x))
    np.testing.assert_allclose(np.array(compiled(x)), want, rtol=4 * np.finfo(float).eps,
                               atol=4 * np.finfo(float).eps * np.abs(want).max())


def test_no_compiler_falls_back_to_vm_with_warning(monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    fn = matrix_function("Mvm")
    with pytest.warns(codegen.CodegenWarning, match="virtual machine"):
        assert codegen.compile_function(fn) is fn


# --- a self-healing cache ------------------------------------------------------------------


def _entry(fn: ca.Function) -> str:
    """The cache file name :func:`codegen.compile_function` uses for ``fn``."""
    key = codegen.cache_key(fn, "casadi-codegen", codegen.find_compiler(),
                            codegen.function_flags(codegen.DEFAULT_OPT_LEVEL))
    return f"{fn.name()}_{key}.so"


def _good_library(fn: ca.Function, folder) -> bytes:
    """The bytes of a correct build of ``fn`` (built in ``folder``, never loaded here)."""
    generator = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": False})
    generator.add(fn)
    target = folder / "reference.so"
    codegen.build_library(generator.dump(), target, codegen.find_compiler(),
                          codegen.function_flags(2, portable=True), ("-lm",))
    return target.read_bytes()


def _assert_compiled_and_correct(fn, compiled):
    assert compiled.is_a("External")
    for x in states(3, seed=11):
        np.testing.assert_allclose(np.array(compiled(x)), np.array(fn(x)), rtol=1e-13, atol=1e-13)


def _write_sidecar(entry, content: bytes) -> None:
    """The sidecar build_library writes, for a library of ``content``."""
    (entry.parent / (entry.name + ".sha256")).write_text(
        f"{hashlib.sha256(content).hexdigest()} {len(content)}\n")


def _compile_without_warnings(fn):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return codegen.compile_function(fn)


@pytest.mark.parametrize("form", ["truncated", "empty", "garbage", "garbage-no-sidecar"])
def test_a_damaged_entry_is_rebuilt_before_it_is_loaded(form, fresh_cache, tmp_path):
    """A previous process left a damaged library (loading a truncated one kills the process
    with SIGBUS): compile_function verifies it against its sidecar and rebuilds it."""
    fn = matrix_function(f"Mdamaged_{form.replace('-', '_')}")
    good = _good_library(fn, tmp_path)
    fresh_cache.mkdir()
    entry = fresh_cache / _entry(fn)
    entry.write_bytes({"truncated": good[: len(good) // 2], "empty": b"",
                       "garbage": bytes(range(256)) * (len(good) // 256),
                       "garbage-no-sidecar": b"\x7fELF" + b"\xff" * 1000}[form])
    if form != "garbage-no-sidecar":   # the sidecar of the good build: the file does not match
        _write_sidecar(entry, good)
    _assert_compiled_and_correct(fn, _compile_without_warnings(fn))
    digest, size = (fresh_cache / (entry.name + ".sha256")).read_text().split()
    assert hashlib.sha256(entry.read_bytes()).hexdigest() == digest
    assert entry.stat().st_size == int(size) > 1000


def test_an_entry_that_matches_its_sidecar_but_does_not_load_is_rebuilt(fresh_cache):
    fn = matrix_function("Mforged")
    fresh_cache.mkdir()
    entry = fresh_cache / _entry(fn)
    entry.write_bytes(b"not a shared library" * 50)
    _write_sidecar(entry, entry.read_bytes())
    _assert_compiled_and_correct(fn, _compile_without_warnings(fn))
    assert entry.read_bytes()[:4] == b"\x7fELF"


def _make_read_only(folder, monkeypatch):
    """chmod a-w, and (root ignores modes) make os.access report what a read-only mount says."""
    folder.chmod(0o555)
    real_access = os.access

    def access(path, mode, **kwargs):
        inside = Path(os.path.abspath(path)).is_relative_to(folder)
        return False if inside and mode & os.W_OK else real_access(path, mode, **kwargs)
    monkeypatch.setattr(codegen.os, "access", access)


def test_a_read_only_cache_that_needs_a_build_uses_a_private_cache(fresh_cache, monkeypatch):
    fresh_cache.mkdir()
    _make_read_only(fresh_cache, monkeypatch)
    fn = matrix_function("Mreadonly")
    try:
        with pytest.warns(codegen.CodegenWarning, match="cannot be written .*temporary cache"):
            compiled = codegen.compile_function(fn)
        _assert_compiled_and_correct(fn, compiled)
        assert list(fresh_cache.iterdir()) == []
        assert list(codegen._private_cache.glob("Mreadonly_*.so"))
    finally:
        fresh_cache.chmod(0o755)


def test_a_read_only_cache_with_the_entry_is_used_without_a_build(fresh_cache, monkeypatch):
    fn = matrix_function("Mreadonly_hit")
    codegen.compile_function(fn)
    _make_read_only(fresh_cache, monkeypatch)
    try:
        _assert_compiled_and_correct(fn, _compile_without_warnings(fn))
        assert codegen._private_cache is None
    finally:
        fresh_cache.chmod(0o755)


def test_a_cache_path_that_is_a_file_uses_a_private_cache(tmp_path, monkeypatch):
    blocker = tmp_path / "cache-is-a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("IOEXT_CACHE", str(blocker / "sub"))
    monkeypatch.setattr(codegen, "_private_cache", None)
    fn = matrix_function("Mfilecache")
    with pytest.warns(codegen.CodegenWarning, match="cache-is-a-file/sub cannot be written"):
        compiled = codegen.compile_function(fn)
    _assert_compiled_and_correct(fn, compiled)
    assert blocker.read_text() == "not a folder"


def test_cached_library_builds_once_and_reports_a_broken_build(fresh_cache):
    calls = []

    def build(target):
        calls.append(target)
        target.write_bytes(b"published without a sidecar")

    with pytest.raises(RuntimeError, match="does not match its checksum"):
        codegen.cached_library("broken.so", build)
    assert len(calls) == 1


def test_concurrent_processes_share_one_empty_cache(tmp_path):
    """Three processes compile the same function into one empty cache at once: all load a
    correct library, none falls back to the VM, one verified entry remains and the compiler ran
    once (the entry's lock)."""
    script = ("import warnings, numpy as np; warnings.simplefilter('error');"
              "from _matrices import matrix_function, states; from ioext_pin import codegen;"
              "real = codegen.build_library;"
              "codegen.build_library = lambda *a: (print('built'), real(*a))[1];"
              "fn = matrix_function('Mshared'); c = codegen.compile_function(fn);"
              "x = states(1)[0]; assert c.is_a('External');"
              "np.testing.assert_allclose(np.array(c(x)), np.array(fn(x)), rtol=1e-13);"
              "print('ok')")
    env = {**os.environ, "IOEXT_CACHE": str(tmp_path)}
    procs = [subprocess.Popen([sys.executable, "-c", script], cwd=Path(__file__).parent, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(3)]
    results = [(p.wait(timeout=300), p.stdout.read(), p.stderr.read()) for p in procs]
    assert [(code, out.replace("built\n", "")) for code, out, _ in results] == [(0, "ok\n")] * 3, \
        results
    assert sum(out.count("built") for _, out, _ in results) == 1
    entries = list(tmp_path.glob("Mshared_*.so"))
    assert len(entries) == 1 and codegen._verified(entries[0])
    assert not list(tmp_path.glob(".build-*"))


# --- libraries of several functions, concurrent builds, one build per entry -----------------


def _counting_builds(monkeypatch) -> list[str]:
    """Record the target name of every build_library call (the compiler runs)."""
    built: list[str] = []
    real = codegen.build_library

    def counting(source, target, compiler, flags, libs):
        built.append(target.name)
        return real(source, target, compiler, flags, libs)
    monkeypatch.setattr(codegen, "build_library", counting)
    return built


def test_a_library_of_two_functions_is_one_build_at_its_level(fresh_cache, monkeypatch):
    built = _counting_builds(monkeypatch)
    first, second = matrix_function("Mlib_a"), matrix_function("Mlib_b")
    (a, b), = codegen.compile_libraries([codegen.Library((first, second), opt_level=1)])
    _assert_compiled_and_correct(first, a)
    _assert_compiled_and_correct(second, b)
    assert a.name() == "Mlib_a" and b.name() == "Mlib_b"
    assert len(built) == 1 and built[0].startswith("Mlib_a_")
    assert [p.name for p in fresh_cache.glob("*.so")] == built
    # the level is part of the key: -O3 is another entry, the same -O1 library is a cache hit
    codegen.compile_libraries([codegen.Library((first, second), opt_level=1)])
    codegen.compile_libraries([codegen.Library((first, second), opt_level=3)])
    assert len(built) == 2 and len(set(built)) == 2


def test_concurrent_builds_compile_each_entry_once(fresh_cache, monkeypatch):
    """Three requests, the first two the same library, built by two threads at once: two
    compiler runs (the lock makes the second request of the same entry wait and load it)."""
    built = _counting_builds(monkeypatch)
    same, other = matrix_function("Mpar_same"), matrix_function("Mpar_other")
    libraries = [codegen.Library((same,)), codegen.Library((same,)), codegen.Library((other,))]
    results = codegen.compile_libraries(libraries, jobs=2)
    assert sorted(n.split("_")[1] for n in built) == ["other", "same"]
    for (compiled,), fn in zip(results, (same, same, other)):
        _assert_compiled_and_correct(fn, compiled)
    assert len(list(fresh_cache.glob(".*.lock"))) == 2 and not list(fresh_cache.glob(".build-*"))


def _notices(capsys) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines()
            if line.startswith("ioext: compiling")]


def test_the_compile_notice_shows_once_before_a_cold_compile_and_never_warm(
        fresh_cache, monkeypatch, capsys):
    """Cold: one line naming the missing kernels and the default estimate; the same command
    compiling more says nothing more; a new command with everything cached says nothing; a
    kernel whose recorded compile took under a second is built without a notice."""
    from ioext_pin import terminal

    monkeypatch.setenv("IOEXT_PROGRESS", "1")             # stderr is no terminal here
    monkeypatch.delenv("IOEXT_NO_PROGRESS", raising=False)
    monkeypatch.delenv("NO_COLOR", raising=False)
    terminal.reset_compile_notice()
    a, b = matrix_function("Mnote_a"), matrix_function("Mnote_b")
    codegen.compile_libraries([codegen.Library((a,), 1), codegen.Library((b,), 1)], jobs=2)
    seconds = math.ceil(codegen.LIBRARY_COMPILE_SECONDS)   # none recorded: the default each
    assert _notices(capsys) == [f"ioext: compiling 2 kernels (first run, ~{seconds} s)"]
    recorded = json.loads((fresh_cache / "compile_seconds.json").read_text())
    level1 = f"-O1 {codegen.instruction_set().name}"
    assert {f"Mnote_a {level1}", f"Mnote_b {level1}"} <= set(recorded)
    codegen.compile_function(matrix_function("Mnote_c"), 1)
    assert _notices(capsys) == []                          # once per command
    terminal.reset_compile_notice()                        # the next command, warm
    codegen.compile_libraries([codegen.Library((a,), 1), codegen.Library((b,), 1)])
    assert _notices(capsys) == []
    codegen.record_compile_seconds(f"Mnote_d {level1}", 0.3)
    codegen.compile_function(matrix_function("Mnote_d"), 1)   # short, by its record
    assert _notices(capsys) == []
    codegen.compile_function(matrix_function("Mnote_e"), 1)   # unknown: the default again
    assert _notices(capsys) == [f"ioext: compiling 1 kernel (first run, ~{seconds} s)"]


def test_no_compile_notice_off_a_terminal_or_with_no_progress(fresh_cache, monkeypatch, capsys):
    from ioext_pin import terminal

    monkeypatch.delenv("IOEXT_PROGRESS", raising=False)
    terminal.reset_compile_notice()
    codegen.compile_function(matrix_function("Mquiet_a"), 1)
    monkeypatch.setenv("IOEXT_PROGRESS", "1")
    with terminal.no_progress():
        codegen.compile_function(matrix_function("Mquiet_b"), 1)
    assert capsys.readouterr().err == ""


def test_a_batch_kernel_compiled_in_a_helper_thread_beside_a_library_loads(
        fresh_cache, monkeypatch, capsys):
    """The simulator's way (a batch kernel's compiler in a helper thread while the libraries
    compile): one notice counting both, both entries built and loadable, both correct (the
    batch kernel against the CasADi VM)."""
    from _matrices import vm_matrices

    from ioext_pin import terminal
    from ioext_pin.gamma import batch

    monkeypatch.setenv("IOEXT_PROGRESS", "1")
    monkeypatch.delenv("IOEXT_NO_PROGRESS", raising=False)
    monkeypatch.delenv("NO_COLOR", raising=False)
    terminal.reset_compile_notice()
    matrix, fn = matrix_function("Mthread_batch"), matrix_function("Mthread_lib")
    pending = batch.start_batch_kernel(matrix, announce=False)
    assert pending.label is not None and pending.label.startswith("batch Mthread_batch ")
    (compiled,), = codegen.compile_libraries([codegen.Library((fn,), 1)],
                                             others=[(pending.label, 5.0)])
    kernel = pending.finish()
    assert _notices(capsys) == ["ioext: compiling 2 kernels (first run, ~5 s)"]
    _assert_compiled_and_correct(fn, compiled)
    assert kernel.compiled and kernel.library is not None and kernel.library.is_file()
    X = states(40, seed=4)
    np.testing.assert_allclose(kernel.evaluate(X), vm_matrices(matrix, X), rtol=1e-12,
                               atol=1e-12)
    again = batch.start_batch_kernel(matrix, announce=False)   # memoised: nothing to compile
    assert again.label is None and again.finish() is kernel

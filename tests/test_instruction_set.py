"""The kernels' instruction set (ioext_pin.instruction_set): detection from the CPU's flags, the
IOEXT_ISA override, its place in the compile-cache key, and batch kernels built for two
instruction sets: each honoured (its registers in the machine code), both served from one cache
folder, and both within stated ulps of numpy's SVD and of each other."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest
from _matrices import cache, fresh_cache, matrix_function, small_function, states  # noqa: F401

from ioext_pin import codegen, instruction_set
from ioext_pin.errors import ConfigError
from ioext_pin.gamma import batch

EPS = np.finfo(float).eps
CERTIFIED = 5e-13         # the sigma_min path's certified relative accuracy (sigma_min_kernel)
#: the one-sided Jacobi SVD's (singular_values; "~1e-10" in batch's template: its sweeps stop
#: once every lane of a block has its pairs orthogonal to 1e-6; max 1.5e-10 measured over 10^6
#: Quad-IO states with 4 lanes, bench_gamma.py)
JACOBI = 2e-10
#: /proc/cpuinfo flags of real CPUs (abridged to what the levels test)
ZEN1 = "fpu sse sse2 ssse3 fma sse4_1 sse4_2 movbe avx f16c abm bmi1 avx2 bmi2 xsave"
SKYLAKE_X = ZEN1 + " avx512f avx512dq avx512cd avx512bw avx512vl"
KNIGHTS_LANDING = ZEN1 + " avx512f avx512cd avx512er avx512pf"     # no BW/DQ/VL: not v4
NEHALEM = "fpu sse sse2 ssse3 sse4_1 sse4_2"


@pytest.fixture
def cpu(monkeypatch):
    """Pretend to run on a CPU of the given machine type and /proc/cpuinfo flags."""
    def pretend(machine: str, flags: str) -> None:
        monkeypatch.setattr(instruction_set, "_cpu",
                            lambda: (machine, frozenset(flags.split())))
    monkeypatch.delenv("IOEXT_ISA", raising=False)
    return pretend


@pytest.mark.parametrize("machine, flags, name, lanes", [
    ("x86_64", SKYLAKE_X, "avx512", 8), ("x86_64", ZEN1, "avx2", 4),
    ("x86_64", KNIGHTS_LANDING, "avx2", 4), ("x86_64", NEHALEM, "sse2", 2),
    ("x86_64", "", "sse2", 2), ("aarch64", "fp asimd evtstrm", "neon", 2),
    ("riscv64", "", "generic", 2)])
def test_the_widest_level_the_cpu_runs(cpu, machine, flags, name, lanes):
    cpu(machine, flags)
    chosen = instruction_set.instruction_set()
    assert (chosen.name, chosen.lanes) == (name, lanes) and not chosen.native


def test_the_override(cpu, monkeypatch):
    """IOEXT_ISA picks a narrower level, or native (-march=native, the detected lanes); a level
    the CPU cannot run or an unknown name is a one-line ConfigError naming the problem."""
    cpu("x86_64", SKYLAKE_X)
    for name, lanes, march in (("avx2", 4, "-march=x86-64-v3"), ("SSE2", 2, "-march=x86-64"),
                               ("native", 8, "-march=native")):
        monkeypatch.setenv("IOEXT_ISA", name)
        chosen = instruction_set.instruction_set()
        assert chosen.lanes == lanes and chosen.flags[0] == march
        assert chosen.native == (name == "native")
    cpu("x86_64", ZEN1)
    monkeypatch.setenv("IOEXT_ISA", "avx512")
    with pytest.raises(ConfigError, match=r"IOEXT_ISA=avx512: .*no avx512bw, .*runs avx2, sse2"):
        instruction_set.instruction_set()
    for bad in ("neon", "generic", "avx3"):
        monkeypatch.setenv("IOEXT_ISA", bad)
        with pytest.raises(ConfigError, match="IOEXT_ISA"):
            instruction_set.instruction_set()


def test_the_cache_key_names_the_level_and_the_cpu_only_for_native_code(monkeypatch):
    """Level flags (-march=x86-64-v3): the key is the same on every CPU of the level; native
    flags: the CPU model is in the key; two levels: two keys."""
    fn = matrix_function("Mlevel")
    flags = {name: batch._opt_flags(level) for name, level in instruction_set.LEVELS.items()}

    def keys(fingerprint: str) -> dict[str, str]:
        monkeypatch.setattr(codegen, "_cpu_fingerprint", lambda: fingerprint)
        return {name: codegen.cache_key(fn, "batch", "gcc", f) for name, f in
                [*flags.items(), ("native", ("-march=native",) + batch._OPT_FLAGS)]}

    laptop, workstation = keys("laptop|0"), keys("workstation|1")
    assert len(set(laptop.values())) == len(laptop)
    assert all(laptop[n] == workstation[n] for n in instruction_set.LEVELS)
    assert laptop["native"] != workstation["native"]


def _runnable_levels() -> list[str]:
    return [n for n in ("avx512", "avx2", "sse2") if n in instruction_set._runnable()]


def _kernel(monkeypatch, fn, isa: str) -> batch.BatchKernel:
    monkeypatch.setenv("IOEXT_ISA", isa)
    kernel = batch.batch_kernel(fn)
    assert kernel.compiled and kernel.isa is not None
    return kernel


def _registers(library) -> set[str]:
    """The SIMD register files (xmm, ymm, zmm) the machine code of ``library`` uses."""
    text = subprocess.run(["objdump", "-d", "--no-show-raw-insn", str(library)],
                          capture_output=True, text=True, check=True).stdout
    return {r for r in ("xmm", "ymm", "zmm") if f"%{r}" in text}


@pytest.mark.skipif(len(_runnable_levels()) < 2, reason="needs a CPU running two x86 levels")
def test_one_cache_folder_serves_two_instruction_sets(fresh_cache, monkeypatch):
    """The kernel of one function built for two levels: two entries in one folder, each loaded
    again without a build, each with its level's registers (objdump) and lanes; the matrices
    within 8 ulps of each other, the singular values within :func:`_within_ulps` of numpy's."""
    wide, narrow = _runnable_levels()[:2]
    fn = small_function("Mshared")
    kernels = {isa: _kernel(monkeypatch, fn, isa) for isa in (wide, narrow)}
    entries = sorted(fresh_cache.glob("ioext_batch_*.so"))
    assert len(entries) == 2 and {k.library for k in kernels.values()} == set(entries)
    assert {k.isa.lanes for k in kernels.values()} == {instruction_set.LEVELS[wide].lanes,
                                                      instruction_set.LEVELS[narrow].lanes}
    if shutil.which("objdump"):
        wide_regs = {"avx512": "zmm", "avx2": "ymm"}[wide]
        assert wide_regs in _registers(kernels[wide].library)
        assert _registers(kernels[narrow].library) <= {"xmm", "ymm"} - {wide_regs}
    monkeypatch.setattr(batch, "_KERNELS", {})
    monkeypatch.setattr(codegen, "build_library", lambda *a, **k: pytest.fail("rebuilt"))
    again = {isa: _kernel(monkeypatch, fn, isa) for isa in (wide, narrow)}
    assert all(again[isa].library == kernels[isa].library for isa in again)
    X = states(203, seed=4)
    M = [k.evaluate(X) for k in kernels.values()]
    np.testing.assert_allclose(M[0], M[1], rtol=8 * EPS, atol=8 * EPS * np.abs(M[0]).max())
    s = np.linalg.svd(M[0], compute_uv=False)
    for kernel in kernels.values():
        _within_ulps(kernel.sigma_min(X)[0], s[:, -1], s[:, 0] / s[:, -1])
        lo, hi = kernel.singular_values(X)
        _within_ulps(lo, s[:, -1], s[:, 0] / s[:, -1], JACOBI)
        _within_ulps(hi, s[:, 0], s[:, 0] / s[:, -1], JACOBI)


def _within_ulps(got: np.ndarray, want: np.ndarray, cond: np.ndarray,
                 accuracy: float = CERTIFIED, ulps: float = 64) -> None:
    """|got - want| <= (accuracy + ulps eps cond) |want|: the path's stated relative accuracy
    in exact arithmetic, plus rounding: a singular value moves by ~eps cond relatively when
    the matrix is rounded (Weyl), and two builds round differently (fused multiply-adds, another
    summation order in numpy's LAPACK)."""
    bound = (accuracy + ulps * EPS * cond) * np.abs(want)
    excess = np.abs(got - want) - bound
    assert excess.max() <= 0, f"beyond {ulps} ulps x cond + {accuracy} by {excess.max():.2e}"


@pytest.mark.parametrize("isa", ["avx2", "sse2", "native"])
def test_sigma_min_of_each_level_within_ulps_of_numpy_and_of_the_native_build(monkeypatch, isa):
    """The 6x6 kernel's sigma_min and both extreme singular values, built for a level (or
    native), against numpy's SVD and against the kernel of the detected level: within
    64 ulps x cond + the path's stated accuracy (sigma_min 5e-13, Jacobi 1e-10)."""
    if isa != "native" and isa not in instruction_set._runnable():
        pytest.skip(f"this CPU does not run {isa}")
    fn = matrix_function("Mlevels")
    kernel = _kernel(monkeypatch, fn, isa)
    monkeypatch.delenv("IOEXT_ISA")
    reference = batch.batch_kernel(fn)
    X = states(1003, seed=9)
    G = kernel.evaluate(X)
    s = np.linalg.svd(G, compute_uv=False)
    cond = s[:, 0] / s[:, -1]
    smin, flag = kernel.sigma_min(X)
    assert not flag.any() and cond.max() < 1e6
    _within_ulps(smin, s[:, -1], cond)
    lo, hi = kernel.singular_values(X)
    _within_ulps(lo, s[:, -1], cond, JACOBI)
    _within_ulps(hi, s[:, 0], cond, JACOBI)
    _within_ulps(smin, reference.sigma_min(X)[0], cond)


def test_a_bad_override_is_one_line_and_exit_code_2(tmp_path):
    """The command as the user runs it: IOEXT_ISA=avx3 (no such level) stops `ioext map` with one
    line naming the variable, exit code 2, no traceback and no output folder filled."""
    import os
    import sys

    done = subprocess.run([sys.executable, "-m", "ioext_pin", "map", "--x", "phi", "--y", "theta",
                           "--res", "4", "--no-worst-case", "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, cwd=tmp_path,
                          env=os.environ | {"IOEXT_ISA": "avx3"}, timeout=600)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [
        "ioext: error: IOEXT_ISA='avx3' is not an instruction set (use avx512, avx2, sse2, neon, "
        "native)"]
    assert not list((tmp_path / "out").glob("*.npz"))

"""Compiled CasADi functions: CasADi's C code generator, the machine's C compiler, a build cache.

:func:`compile_function` turns a :class:`casadi.Function` into C with :class:`casadi.CodeGenerator`,
builds it with ``gcc`` and loads it back with :func:`casadi.external`: a drop-in Function with the
same signature. Artefacts are cached on disk under :func:`cache_directory` (``$IOEXT_CACHE`` or
``~/.cache/ioext-pin``), keyed by :func:`cache_key`: a SHA-256 of the function's serialization,
the compiler version, the flags and the CPU (``-march=native`` code only runs on that CPU model).
Concurrent processes share the cache safely: :func:`build_library` compiles in a private temporary
directory and publishes with :func:`os.replace`.

Without a compiler, or when compilation fails, the CasADi virtual machine is used with a
:class:`CodegenWarning`. The same plumbing serves the SIMD batch kernels of :mod:`ioext_pin.gamma.batch`.
"""

from __future__ import annotations

import functools
import hashlib
import os
import platform as _platform
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path

import casadi as ca

__all__ = [
    "CodegenWarning",
    "cache_directory",
    "find_compiler",
    "cache_key",
    "build_library",
    "warn_fallback",
    "compile_function",
]

#: Flags of :func:`compile_function`. ``-march=native`` code only runs on this CPU model, hence
#: the CPU fingerprint in every cache key; ``-ffp-contract=off`` forbids fused multiply-adds, so
#: the results stay bit-identical to a portable ``-O2`` build (the fallback when these fail).
_FUNCTION_FLAGS = ("-O3", "-march=native", "-ffp-contract=off", "-fno-math-errno", "-fPIC",
                   "-shared")
_PORTABLE_FLAGS = ("-O2", "-fPIC", "-shared")


class CodegenWarning(RuntimeWarning):
    """Compiled code is unavailable and the (much slower) CasADi virtual machine is used."""


def cache_directory() -> Path:
    """Directory of compiled artefacts: ``$IOEXT_CACHE`` or ``~/.cache/ioext-pin`` (created)."""
    root = os.environ.get("IOEXT_CACHE") or os.path.join(Path.home(), ".cache", "ioext-pin")
    path = Path(root).expanduser()
    path.mkdir(parents=True, exist_ok=True)
    return path


def find_compiler() -> str | None:
    """Path of the C compiler (``$CC``, else ``gcc``, else ``cc``), or None when there is none."""
    candidates = [os.environ["CC"]] if os.environ.get("CC") else ["gcc", "cc"]
    for name in candidates:
        found = shutil.which(name)
        if found:
            return found
    return None


@functools.cache
def _toolchain_id(compiler: str) -> str:
    """Compiler version and CPU model: part of every cache key (``-march=native`` code)."""
    try:
        version = subprocess.run([compiler, "--version"], capture_output=True, text=True,
                                 timeout=30).stdout.splitlines()[:1]
    except (OSError, subprocess.SubprocessError):
        version = []
    return f"{compiler}|{''.join(version)}|{_cpu_fingerprint()}|casadi {ca.__version__}"


def _cpu_fingerprint() -> str:
    """CPU model and a digest of its instruction-set flags (what ``-march=native`` targets)."""
    fields: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            fields.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    model = fields.get("model name") or _platform.processor() or _platform.machine()
    flags = " ".join(sorted((fields.get("flags") or fields.get("Features", "")).split()))
    return f"{model}|{hashlib.sha256(flags.encode()).hexdigest()[:16]}"


def cache_key(fn: ca.Function, kind: str, compiler: str, flags: Sequence[str],
              extra: str = "") -> str:
    """Cache key of an artefact of ``fn``: 24 hex digits of a SHA-256 of the function's
    serialization, the artefact ``kind``, the toolchain and CPU, the ``flags`` and ``extra``
    (e.g. the text of the code generator)."""
    digest = hashlib.sha256()
    for part in (fn.serialize().encode(), kind.encode(), _toolchain_id(compiler).encode(),
                 " ".join(flags).encode(), extra.encode()):
        digest.update(part)
        digest.update(b"\0")
    return digest.hexdigest()[:24]


def build_library(source: str, target: Path, compiler: str, flags: Sequence[str],
                  libs: Sequence[str]) -> None:
    """Compile ``source`` into the shared library ``target`` atomically (temp dir + replace)."""
    with tempfile.TemporaryDirectory(dir=target.parent, prefix=".build-") as tmp:
        c_file = Path(tmp) / (target.stem + ".c")
        c_file.write_text(source)
        so_tmp = Path(tmp) / target.name
        proc = subprocess.run([compiler, *flags, str(c_file), "-o", str(so_tmp), *libs],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(proc.stderr.strip().splitlines()[-1] if proc.stderr.strip()
                               else f"{compiler} failed with exit code {proc.returncode}")
        os.replace(so_tmp, target)


def warn_fallback(message: str) -> None:
    """Issue a :class:`CodegenWarning` attributed to the caller of the compiling function."""
    warnings.warn(message, CodegenWarning, stacklevel=3)


def compile_function(fn: ca.Function) -> ca.Function:
    """Compile ``fn`` to C and load it back: the same signature, evaluated by native code.

    Parameters
    ----------
    fn : any CasADi Function that supports code generation.

    Returns
    -------
    casadi.Function
        An external Function backed by a cached shared library, or ``fn`` itself (with a
        :class:`CodegenWarning`) when no C compiler is available or compilation fails.
    """
    compiler = find_compiler()
    if compiler is None:
        warn_fallback(f"no C compiler found (set CC): {fn.name()} runs in the CasADi virtual "
                      "machine")
        return fn
    key = cache_key(fn, "casadi-codegen", compiler, _FUNCTION_FLAGS)
    target = cache_directory() / f"{fn.name()}_{key}.so"
    if not target.exists():
        generator = ca.CodeGenerator(f"{fn.name()}_{key}.c", {"with_header": False})
        generator.add(fn)
        source = generator.dump()
        try:
            try:
                build_library(source, target, compiler, _FUNCTION_FLAGS, ("-lm",))
            except RuntimeError:                 # e.g. a compiler without -march=native
                build_library(source, target, compiler, _PORTABLE_FLAGS, ("-lm",))
        except RuntimeError as exc:
            warn_fallback(f"compiling {fn.name()} failed ({exc}): using the CasADi virtual "
                          "machine")
            return fn
    return ca.external(fn.name(), str(target))

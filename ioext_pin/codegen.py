"""Compiled CasADi functions: CasADi's C code generator, the machine's C compiler, a build cache.

:func:`compile_function` turns a :class:`casadi.Function` into C with :class:`casadi.CodeGenerator`,
builds it with ``gcc`` and loads it back with :func:`casadi.external`: a drop-in Function with the
same signature. Artefacts are cached on disk under :func:`cache_directory` (``$IOEXT_CACHE`` or
``~/.cache/ioext-pin``), keyed by :func:`cache_key`: a SHA-256 of the function's serialization,
the compiler version, the flags and the CPU (``-march=native`` code only runs on that CPU model).
Concurrent processes share the cache safely: :func:`build_library` compiles in a private temporary
directory and publishes with :func:`os.replace`, after a sidecar ``<name>.sha256`` holding the
library's SHA-256 and size. :func:`cached_library` loads only entries that match their sidecar and
rebuilds damaged ones (truncated, empty, garbage); when the cache cannot be written (read-only, or
the path is a file) compiled code goes to a private temporary cache for the process, with a
:class:`CodegenWarning`.

Without a compiler, or when compilation fails, the CasADi virtual machine is used with a
:class:`CodegenWarning`. The same plumbing serves the SIMD batch kernels of :mod:`ioext_pin.gamma.batch`.
"""

from __future__ import annotations

import atexit
import functools
import hashlib
import os
import platform as _platform
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import casadi as ca

__all__ = [
    "CodegenWarning",
    "cache_directory",
    "configured_cache",
    "cached_library",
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


def configured_cache() -> Path:
    """The configured cache folder: ``$IOEXT_CACHE`` or ``~/.cache/ioext-pin`` (not created)."""
    root = os.environ.get("IOEXT_CACHE") or os.path.join(Path.home(), ".cache", "ioext-pin")
    return Path(root).expanduser()


_private_cache: Path | None = None


def _private_cache_directory(unusable: Path, reason: str) -> Path:
    """This process's private temporary cache (created once, removed at exit), with a warning."""
    global _private_cache
    if _private_cache is None:
        _private_cache = Path(tempfile.mkdtemp(prefix="ioext-cache-"))
        atexit.register(shutil.rmtree, _private_cache, True)
        warnings.warn(f"compile cache {unusable} cannot be written ({reason}): compiled code goes "
                      f"to the temporary cache {_private_cache} for this run (set IOEXT_CACHE to "
                      "a writable folder to keep it)", CodegenWarning, stacklevel=3)
    return _private_cache


def cache_directory() -> Path:
    """A writable directory for compiled artefacts: :func:`configured_cache` (created), or this
    process's private temporary cache (with a :class:`CodegenWarning`) when that cannot be
    created or written."""
    path = configured_cache()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return _private_cache_directory(path, (exc.strerror or str(exc)).lower())
    if not os.access(path, os.W_OK | os.X_OK):
        return _private_cache_directory(path, "not writable")
    return path


def _sidecar(library: Path) -> Path:
    return library.with_name(library.name + ".sha256")


def _digest(path: Path) -> str:
    with open(path, "rb") as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


def _verified(library: Path) -> bool:
    """True when ``library`` exists and matches the SHA-256 and size of its sidecar."""
    try:
        digest, size = _sidecar(library).read_text().split()
        return library.stat().st_size == int(size) and _digest(library) == digest
    except (OSError, ValueError):
        return False


def _discard(library: Path) -> None:
    """Remove a damaged cache entry and its sidecar (when the cache can be written)."""
    for path in (_sidecar(library), library):
        try:
            path.unlink(missing_ok=True)
        except OSError:
            pass


def cached_library(name: str, build: Callable[[Path], None]) -> Path:
    """Path of the verified shared library ``name`` of the cache, built when missing or damaged.

    Parameters
    ----------
    name : file name of the library (its cache key included).
    build : ``build(target)`` writes the library to ``target`` with :func:`build_library`
        (which publishes it with its sidecar); it may raise RuntimeError (compilation failed).

    Returns
    -------
    Path
        An entry of :func:`configured_cache` (also a read-only one) or of the private temporary
        cache whose content matches its sidecar. A damaged entry is replaced atomically by a
        new build (sidecar first, then library); when the cache cannot be written the library
        is built in the private temporary cache.
    """
    folders = [configured_cache()] + ([_private_cache] if _private_cache is not None else [])
    for folder in folders:
        if _verified(folder / name):
            return folder / name
    target = cache_directory() / name   # not deleted first: another process may be publishing it
    try:
        build(target)
    except OSError as exc:                # writable by its mode, yet not (read-only mount, quota)
        target = _private_cache_directory(target.parent, (exc.strerror or str(exc)).lower()) / name
        build(target)
    if not _verified(target):
        raise RuntimeError(f"{target} does not match its checksum right after the build")
    return target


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
    casadi_version = ca.__version__  # type: ignore[attr-defined]  # not in casadi's stubs
    return f"{compiler}|{''.join(version)}|{_cpu_fingerprint()}|casadi {casadi_version}"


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
    """Compile ``source`` into the shared library ``target`` atomically (temp dir + replace),
    with the sidecar ``target.sha256`` (SHA-256 and size) that :func:`cached_library` checks."""
    with tempfile.TemporaryDirectory(dir=target.parent, prefix=".build-") as tmp:
        c_file = Path(tmp) / (target.stem + ".c")
        c_file.write_text(source)
        so_tmp = Path(tmp) / target.name
        proc = subprocess.run([compiler, *flags, str(c_file), "-o", str(so_tmp), *libs],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(proc.stderr.strip().splitlines()[-1] if proc.stderr.strip()
                               else f"{compiler} failed with exit code {proc.returncode}")
        sidecar_tmp = Path(tmp) / _sidecar(target).name
        sidecar_tmp.write_text(f"{_digest(so_tmp)} {so_tmp.stat().st_size}\n")
        os.replace(sidecar_tmp, _sidecar(target))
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
    name = f"{fn.name()}_{key}.so"

    def build(target: Path) -> None:
        generator = ca.CodeGenerator(f"{fn.name()}_{key}.c", {"with_header": False})
        generator.add(fn)
        source = generator.dump()
        try:
            build_library(source, target, compiler, _FUNCTION_FLAGS, ("-lm",))
        except RuntimeError:                     # e.g. a compiler without -march=native
            build_library(source, target, compiler, _PORTABLE_FLAGS, ("-lm",))

    for _ in range(2):
        try:
            library = cached_library(name, build)
        except RuntimeError as exc:
            warn_fallback(f"compiling {fn.name()} failed ({exc}): using the CasADi virtual "
                          "machine")
            return fn
        try:
            return ca.external(fn.name(), str(library))
        except RuntimeError as exc:              # matches its checksum, yet does not load
            _discard(library)
            problem = str(exc).strip().splitlines()[0] if str(exc).strip() else "load failed"
    warn_fallback(f"the compiled {fn.name()} does not load ({problem}): using the CasADi "
                  "virtual machine")
    return fn

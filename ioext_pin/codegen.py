"""Compiled CasADi functions: CasADi's C code generator, the machine's C compiler, a build cache.

:func:`compile_function` turns a :class:`casadi.Function` into C with :class:`casadi.CodeGenerator`,
builds it with ``gcc`` and loads it back with :func:`casadi.external`: a drop-in Function with the
same signature. Artefacts are cached on disk under :func:`cache_directory` (``$IOEXT_CACHE`` or
``~/.cache/ioext-pin``), keyed by :func:`cache_key`: a SHA-256 of the function's serialization,
the compiler version and the flags, whose target part comes from the instruction set
(:func:`ioext_pin.instruction_set.instruction_set`: ``-march=x86-64-v3`` code runs on every AVX2
CPU, so one folder holds one entry per instruction set; ``IOEXT_ISA=native`` code only on this
CPU model, whose fingerprint then enters the key).
Concurrent processes share the cache safely: :func:`build_library` compiles in a private temporary
directory and publishes with :func:`os.replace`, after a sidecar ``<name>.sha256`` holding the
library's SHA-256 and size. :func:`cached_library` loads only entries that match their sidecar and
rebuilds damaged ones (truncated, empty, garbage); when the cache cannot be written (read-only, or
the path is a file) compiled code goes to a private temporary cache for the process, with a
:class:`CodegenWarning`.

Concurrent builds of one entry compile it once: :func:`cached_library` holds an exclusive
``flock`` on ``.<name>.lock`` in the cache while it checks and builds, so a second process (or
thread) waits for the first build and loads it.

The optimisation level is a per-kernel choice (``opt_level``, gcc's ``-O0`` .. ``-O3``, part of
the cache key). It never changes a result: without ``-ffast-math`` and with
``-ffp-contract=off`` every level computes the same IEEE operations, bit for bit (tested); only
the compile time and the speed differ. :data:`DEFAULT_OPT_LEVEL` (3) is for code evaluated
millions of times (the batch kernels of Γ, the simulation folds:
:data:`ioext_pin.sim.fold.FOLD_OPT_LEVEL`, measured by ``analysis/bench/bench_demo.py``); a
kernel used once may take a lower level (a shorter build).

:func:`compile_libraries` compiles several :class:`Library` requests at once: the C sources
are generated in the calling thread (CasADi), the missing libraries are compiled by up to
``jobs`` concurrent ``gcc`` processes (default: the usable cores), then loaded. A
:class:`Library` may hold several functions (one ``gcc`` run; shared dependencies are emitted
once), e.g. a simulation fold of 2000 and of 50 steps around the same step function.

Before a compile expected to take a second or more, :func:`announce_compiles` prints the
one-line notice of :func:`ioext_pin.terminal.compile_notice` (``ioext: compiling N kernels
(first run, ~M s)``, once per command): N counts the entries missing from the cache, M comes
from what each kernel took the last time it was built here (:func:`record_compile_seconds`,
the cache's data file ``compile_seconds.json``; a default per kind for a kernel never built),
shared among the concurrent compilers.

Without a compiler, or when compilation fails, the CasADi virtual machine is used with a
:class:`CodegenWarning`. The same plumbing serves the SIMD batch kernels of
:mod:`ioext_pin.gamma.batch`.

Threat model of the cache (issue 23). Loading a cached library runs its code (``dlopen`` runs
its constructors before any symbol can be checked), so whoever can write the cache folder or an
entry can run code as the user. No digest stored in the cache defends against that writer: a
sidecar, a key or an embedded identifier can all be rewritten by the same hand (the key is a
hash of the in-memory function, which an attacker with the same tool can compute). The defence
is therefore who may write, checked before anything is read (:func:`untrusted_reason`):

- the cache folder (symbolic links resolved) is a directory owned by this user and not
  writable by group or others, and every folder above it is owned by this user or root and
  not writable by group or others unless sticky (``/tmp``); a new cache folder is created 0700;
- an entry and its sidecar are opened with ``O_NOFOLLOW`` (a link is refused) and must be
  regular files owned by this user, not writable by group or others (published 0700/0600).

A configured cache that fails these checks is ignored with one :class:`CodegenWarning`: the
process compiles into a private temporary cache (0700, removed at exit). Against a writer who
passes them (this user) nothing can be done; the sidecar's SHA-256 and size then only guard
against damage: truncated, garbage or stale entries. An entry that matches its sidecar and still
does not load is discarded and rebuilt once (:func:`compile_libraries`, :func:`cached_load`).

Ctrl-C during a cold compile: the compilers run in their own process groups, which are killed
at once (also those of the worker threads), so the interrupt ends the process within a second.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import hashlib
import os
import platform as _platform
import shutil
import signal
import stat
import subprocess
import tempfile
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import casadi as ca

from ioext_pin.instruction_set import instruction_set
from ioext_pin.outputs import strict_json_dumps, strict_json_loads
from ioext_pin.terminal import compile_notice

__all__ = [
    "CodegenWarning",
    "cache_directory",
    "configured_cache",
    "cached_library",
    "cached_load",
    "untrusted_reason",
    "read_cache_file",
    "write_cache_file",
    "find_compiler",
    "cache_key",
    "build_library",
    "warn_fallback",
    "DEFAULT_OPT_LEVEL",
    "function_flags",
    "Library",
    "compile_libraries",
    "compile_function",
    "is_cached",
    "record_compile_seconds",
    "announce_compiles",
    "LIBRARY_COMPILE_SECONDS",
]

#: Optimisation level of :func:`compile_function` unless the kernel chooses another.
DEFAULT_OPT_LEVEL = 3

#: Flags of :func:`compile_function` after ``-O<level>`` and the instruction set's target flags
#: (:func:`ioext_pin.instruction_set.instruction_set`). ``-ffp-contract=off`` forbids fused
#: multiply-adds, so the results stay bit-identical to a portable build (:data:`_PORTABLE_FLAGS`,
#: the fallback when these fail), across optimisation levels and across instruction sets.
_TARGETED_FLAGS = ("-ffp-contract=off", "-fno-math-errno", "-fPIC", "-shared")
_PORTABLE_FLAGS = ("-ffp-contract=off", "-fPIC", "-shared")


def function_flags(opt_level: int = DEFAULT_OPT_LEVEL, portable: bool = False) -> tuple[str, ...]:
    """gcc flags of a compiled CasADi function at ``opt_level`` (0..3): the instruction set's
    target without fused multiply-adds, or the ``portable`` fallback (no target flags)."""
    if opt_level not in (0, 1, 2, 3):
        raise ValueError(f"opt_level must be 0, 1, 2 or 3, got {opt_level!r}")
    if portable:
        return (f"-O{opt_level}",) + _PORTABLE_FLAGS
    return (f"-O{opt_level}", *instruction_set().flags) + _TARGETED_FLAGS


class CodegenWarning(RuntimeWarning):
    """Compiled code is unavailable and the (much slower) CasADi virtual machine is used."""


def configured_cache() -> Path:
    """The configured cache folder: ``$IOEXT_CACHE`` or ``~/.cache/ioext-pin`` (not created)."""
    root = os.environ.get("IOEXT_CACHE") or os.path.join(Path.home(), ".cache", "ioext-pin")
    return Path(root).expanduser()


_private_cache: Path | None = None


_private_lock = threading.Lock()


def _private_cache_directory(unusable: Path, reason: str) -> Path:
    """This process's private temporary cache (created once, also by concurrent builder
    threads; 0700, removed at exit), with one warning saying ``reason``."""
    global _private_cache
    with _private_lock:
        if _private_cache is None:
            from ioext_pin.escape import printable

            _private_cache = Path(tempfile.mkdtemp(prefix="ioext-cache-"))
            atexit.register(shutil.rmtree, _private_cache, True)
            warnings.warn(f"compile cache {printable(unusable)} {reason}: compiled code goes "
                          f"to the temporary cache {_private_cache} for this run (set "
                          "IOEXT_CACHE to a folder of yours to keep it)", CodegenWarning,
                          stacklevel=3)
        return _private_cache


def _unsafe_mode(info: os.stat_result) -> bool:
    """Writable by group or others."""
    return bool(info.st_mode & (stat.S_IWGRP | stat.S_IWOTH))


def untrusted_reason(folder: Path) -> str | None:
    """Why the existing cache ``folder`` must not be used (module docstring: owned by another
    user, writable by others, or below a folder others may change), or None when it may."""
    real = Path(os.path.realpath(folder))
    me = os.geteuid()
    try:
        info = os.lstat(real)
    except OSError as exc:
        return (exc.strerror or str(exc)).lower()
    if not stat.S_ISDIR(info.st_mode):
        return "not a folder"
    if info.st_uid != me:
        return f"owned by uid {info.st_uid}, not by this user (uid {me})"
    if _unsafe_mode(info):
        return f"writable by other users (mode {stat.S_IMODE(info.st_mode):04o})"
    for parent in real.parents:
        try:
            above = os.lstat(parent)
        except OSError as exc:
            return f"{parent}: {(exc.strerror or str(exc)).lower()}"
        if above.st_uid not in (0, me):
            return f"inside {parent}, owned by uid {above.st_uid}"
        if _unsafe_mode(above) and not above.st_mode & stat.S_ISVTX:
            return f"inside {parent}, writable by other users"
    return None


def _usable_cache() -> Path | None:
    """:func:`configured_cache` when it exists and passes :func:`untrusted_reason`."""
    path = configured_cache()
    return path if path.is_dir() and untrusted_reason(path) is None else None


def cache_directory() -> Path:
    """A writable directory for compiled artefacts: :func:`configured_cache` (created 0700), or
    this process's private temporary cache (with a :class:`CodegenWarning`) when that cannot be
    created or written, or is not safe (:func:`untrusted_reason`)."""
    path = configured_cache()
    try:
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError as exc:
        return _private_cache_directory(path, "cannot be written ("
                                        f"{(exc.strerror or str(exc)).lower()})")
    reason = untrusted_reason(path)
    if reason is not None:            # loading from it could run another user's code
        return _private_cache_directory(path, f"is ignored: {reason}")
    if not os.access(path, os.W_OK | os.X_OK):
        return _private_cache_directory(path, "cannot be written (not writable)")
    return path


def _open_entry(path: Path) -> int:
    """A read descriptor of the cache file ``path``: not a link (``O_NOFOLLOW``), a regular
    file owned by this user and not writable by others; OSError otherwise."""
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0))
    info = os.fstat(fd)
    if (not stat.S_ISREG(info.st_mode) or info.st_uid != os.geteuid()
            or _unsafe_mode(info)):
        os.close(fd)
        raise PermissionError(f"{path}: not a private regular file of this user")
    return fd


def read_cache_file(name: str) -> bytes | None:
    """The bytes of the cache file ``name`` (a data file: JSON, NPY), or None when it is
    missing or not safe (:func:`untrusted_reason`, :func:`_open_entry`)."""
    private = [_private_cache] if _private_cache is not None else []
    for folder in [_usable_cache(), *private]:
        if folder is None:
            continue
        try:
            with os.fdopen(_open_entry(folder / name), "rb") as handle:
                return handle.read()
        except OSError:
            continue
    return None


def write_cache_file(name: str, data: bytes) -> None:
    """Write the data file ``name`` into :func:`cache_directory` atomically (a private
    temporary name, then :func:`os.replace`), mode 0600; a failure to write is ignored (the
    cache is an optimisation)."""
    folder = cache_directory()
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{name}.")
    except OSError:
        return
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.replace(tmp, folder / name)
    except OSError:
        with contextlib.suppress(OSError):
            os.unlink(tmp)


def _sidecar(library: Path) -> Path:
    return library.with_name(library.name + ".sha256")


def _digest(path: Path) -> str:
    with open(path, "rb") as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


def _verified(library: Path) -> bool:
    """True when ``library`` and its sidecar are private files of this user
    (:func:`_open_entry`: no links) and the library matches the SHA-256 and size of the
    sidecar."""
    try:
        with os.fdopen(_open_entry(_sidecar(library)), "r") as handle:
            digest, size = handle.read(200).split()
        with os.fdopen(_open_entry(library), "rb") as handle:
            return (os.fstat(handle.fileno()).st_size == int(size)
                    and hashlib.file_digest(handle, "sha256").hexdigest() == digest)
    except (OSError, ValueError):
        return False


def _discard(library: Path) -> None:
    """Remove a damaged cache entry and its sidecar (when the cache can be written)."""
    for path in (_sidecar(library), library):
        try:
            path.unlink(missing_ok=True)
        except OSError:
            pass


@contextlib.contextmanager
def _build_lock(target: Path) -> Iterator[None]:
    """Hold an exclusive ``flock`` on ``.<name>.lock`` beside ``target`` (no lock where none
    can be taken: a read-only cache, a platform without ``fcntl``)."""
    try:
        import fcntl
        handle = open(target.with_name(f".{target.name}.lock"), "a")
    except (ImportError, OSError):
        yield
        return
    with handle:
        fcntl.flock(handle, fcntl.LOCK_EX)     # released when the handle closes
        yield


def _cached(name: str) -> Path | None:
    """The verified entry ``name`` of the configured cache (when it is safe:
    :func:`untrusted_reason`) or of the private cache, if any."""
    private = [_private_cache] if _private_cache is not None else []
    for folder in [_usable_cache(), *private]:
        if folder is not None and _verified(folder / name):
            return folder / name
    return None


def is_cached(name: str) -> bool:
    """Whether the cache holds a verified entry ``name`` (nothing to compile for it)."""
    return _cached(name) is not None


#: The cache's data file of compile times: ``{label: seconds}``.
_COMPILE_SECONDS = "compile_seconds.json"
#: Expected compile time (s) of a CasADi library never built here.
LIBRARY_COMPILE_SECONDS = 2.0
_costs_lock = threading.Lock()


def _recorded_seconds() -> dict[str, float]:
    """The compile times recorded in the cache (an unreadable or damaged file: none)."""
    data = read_cache_file(_COMPILE_SECONDS)
    try:
        costs = strict_json_loads(data) if data is not None else {}
    except ValueError:
        return {}
    if not isinstance(costs, dict):
        return {}
    return {str(k): float(v) for k, v in costs.items()
            if isinstance(v, (int, float)) and not isinstance(v, bool) and 0 <= v < 1e6}


def record_compile_seconds(label: str, seconds: float) -> None:
    """Remember that building the kernel ``label`` (a name without the cache key: the
    functions, the level, the instruction set) took ``seconds`` (wall, s)."""
    with _costs_lock:
        costs = _recorded_seconds()
        costs[label] = round(float(seconds), 2)
        write_cache_file(_COMPILE_SECONDS, strict_json_dumps(costs, indent=1).encode())


def announce_compiles(kernels: Sequence[tuple[str, float]], jobs: int = 1) -> None:
    """Announce (:func:`ioext_pin.terminal.compile_notice`) the compile of the missing
    ``kernels``, ``(label, default seconds)`` each: each expected to take its recorded time
    (:func:`record_compile_seconds`) or its default, ``jobs`` of them at once."""
    if not kernels:
        return
    costs = _recorded_seconds()
    each = [costs.get(label, default) for label, default in kernels]
    compile_notice(len(kernels), max(max(each), sum(each) / max(1, min(jobs, len(each)))))


def cached_library(name: str, build: Callable[[Path], None]) -> Path:
    """Path of the verified cache entry ``name`` (a shared library, or an object file that
    libraries link), built when missing or damaged.

    Parameters
    ----------
    name : file name of the entry (its cache key included).
    build : ``build(target)`` writes the entry to ``target`` with :func:`build_library`
        (which publishes it with its sidecar); it may raise RuntimeError (compilation failed).

    Returns
    -------
    Path
        An entry of :func:`configured_cache` (also a read-only one) or of the private temporary
        cache whose content matches its sidecar. A damaged entry is replaced atomically by a
        new build (sidecar first, then library); when the cache cannot be written the library
        is built in the private temporary cache. The check and the build hold the entry's
        lock (:func:`_build_lock`): of concurrent callers one builds, the others load its
        build.
    """
    found = _cached(name)
    if found is not None:
        return found
    target = cache_directory() / name   # not deleted first: another process may be publishing it
    with _build_lock(target):
        if _verified(target):             # built by another process while this one waited
            return target
        try:
            build(target)
        except OSError as exc:            # writable by its mode, yet not (read-only mount, quota)
            target = _private_cache_directory(
                target.parent, f"cannot be written ({(exc.strerror or str(exc)).lower()})") / name
            build(target)
    if not _verified(target):
        raise RuntimeError(f"{target} does not match its checksum right after the build")
    return target


_Loaded = TypeVar("_Loaded")


def cached_load(name: str, build: Callable[[Path], None],
                load: Callable[[Path], _Loaded]) -> _Loaded:
    """``load(cached_library(name, build))``; an entry that matches its sidecar yet does not
    load (``load`` raises OSError, AttributeError or RuntimeError: not a library, a missing
    symbol) is discarded and rebuilt once, so the cache heals instead of failing every run.
    The second failure propagates."""
    path = cached_library(name, build)
    try:
        return load(path)
    except (OSError, AttributeError, RuntimeError):
        _discard(path)
    return load(cached_library(name, build))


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
    """Compiler and CasADi versions: part of every cache key."""
    try:
        version = subprocess.run([compiler, "--version"], capture_output=True, text=True,
                                 timeout=30).stdout.splitlines()[:1]
    except (OSError, subprocess.SubprocessError):
        version = []
    casadi_version = ca.__version__  # type: ignore[attr-defined]  # not in casadi's stubs
    return f"{compiler}|{''.join(version)}|casadi {casadi_version}"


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


def cache_key(fn: ca.Function | Sequence[ca.Function], kind: str, compiler: str,
              flags: Sequence[str], extra: str = "") -> str:
    """Cache key of an artefact of ``fn`` (one function or the functions of one library): 24
    hex digits of a SHA-256 of the functions' serializations, the artefact ``kind``, the
    toolchain, the ``flags`` (the instruction set's target among them), the CPU model when a
    flag targets it (``-march=native``) and ``extra`` (e.g. the text of the code generator)."""
    fns = [fn] if isinstance(fn, ca.Function) else list(fn)
    cpu = _cpu_fingerprint() if any(f.endswith("=native") for f in flags) else "any CPU"
    digest = hashlib.sha256()
    for part in ([f.serialize().encode() for f in fns] + [
            kind.encode(), _toolchain_id(compiler).encode(), " ".join(flags).encode(),
            cpu.encode(), extra.encode()]):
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
        returncode, stderr = _run_compiler([compiler, *flags, str(c_file), "-o", str(so_tmp),
                                            *libs])
        if returncode != 0:
            raise RuntimeError(stderr.strip().splitlines()[-1] if stderr.strip()
                               else f"{compiler} failed with exit code {returncode}")
        os.chmod(so_tmp, 0o700)               # private: no group or other write (nor read)
        sidecar_tmp = Path(tmp) / _sidecar(target).name
        sidecar_tmp.write_text(f"{_digest(so_tmp)} {so_tmp.stat().st_size}\n")
        os.chmod(sidecar_tmp, 0o600)
        os.replace(sidecar_tmp, _sidecar(target))
        os.replace(so_tmp, target)


#: Running compilers (their process groups are killed on an interrupt) and whether new ones
#: may start.
_compilers: set[subprocess.Popen[str]] = set()
_compilers_lock = threading.Lock()
_interrupted = threading.Event()


def _run_compiler(argv: list[str]) -> tuple[int, str]:
    """Run a compiler in its own process group: ``(exit code, standard error)``. Any exception
    while it runs (Ctrl-C) kills every running compiler's group (:func:`_kill_compilers`)."""
    with _compilers_lock:
        if _interrupted.is_set():
            raise RuntimeError("interrupted")
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, start_new_session=True)
        _compilers.add(proc)
    try:
        _, stderr = proc.communicate()
    except BaseException:
        _kill_compilers()
        raise
    finally:
        with _compilers_lock:
            _compilers.discard(proc)
    return proc.returncode, stderr


def _kill_compilers() -> None:
    """SIGKILL the process group of every running compiler and reap them."""
    with _compilers_lock:
        running = list(_compilers)
    for proc in running:
        with contextlib.suppress(OSError):
            os.killpg(proc.pid, signal.SIGKILL)
    for proc in running:
        with contextlib.suppress(OSError, subprocess.SubprocessError):
            proc.wait(timeout=5)


atexit.register(lambda: _kill_compilers())    # a helper thread's compiler ends with the process


def warn_fallback(message: str) -> None:
    """Issue a :class:`CodegenWarning` attributed to the caller of the compiling function."""
    warnings.warn(message, CodegenWarning, stacklevel=3)


@dataclass(frozen=True)
class Library:
    """CasADi functions compiled into one shared library at one optimisation level.

    Attributes
    ----------
    functions : the functions (distinct names; dependencies they share are emitted once).
    opt_level : gcc's ``-O`` level, 0..3 (:func:`function_flags`): 3 for code evaluated
        millions of times, 1 where the compile time dominates (same results either way).
    """

    functions: tuple[ca.Function, ...]
    opt_level: int = DEFAULT_OPT_LEVEL

    @property
    def label(self) -> str:
        """The functions' names, for messages."""
        return "+".join(f.name() for f in self.functions)

    @property
    def cost_label(self) -> str:
        """The label of its compile time (:func:`record_compile_seconds`): the functions, the
        level and the instruction set."""
        return f"{self.label} -O{self.opt_level} {instruction_set().name}"


@dataclass
class _Request:
    """A :class:`Library` on its way through :func:`compile_libraries`."""

    library: Library
    name: str                                  # cache file name
    source: str = ""                           # C source, generated when it must be built
    path: Path | None = None                   # the verified library, once built or found
    functions: tuple[ca.Function, ...] | None = None     # loaded from ``path``
    problem: str = ""                          # why the CasADi VM is used instead


def _generate(library: Library, stem: str) -> str:
    """The C source of ``library`` (CasADi's code generator; calling thread only)."""
    generator = ca.CodeGenerator(f"{stem}.c", {"with_header": False})
    for fn in library.functions:
        generator.add(fn)
    return generator.dump()


def _build(request: _Request, compiler: str) -> None:
    """Find or build ``request``'s library in the cache (safe in a worker thread: no CasADi
    calls, only files and the compiler)."""
    level = request.library.opt_level

    def build(target: Path) -> None:
        began = time.perf_counter()
        try:
            build_library(request.source, target, compiler, function_flags(level), ("-lm",))
        except RuntimeError:                     # e.g. a compiler without -march=x86-64-v3
            build_library(request.source, target, compiler, function_flags(level, True),
                          ("-lm",))
        record_compile_seconds(request.library.cost_label, time.perf_counter() - began)
    try:
        request.path = cached_library(request.name, build)
    except RuntimeError as exc:
        request.problem = f"compiling {request.library.label} failed ({exc})"


def _missing(request: _Request) -> bool:
    """Whether ``request``'s library must be built (its ``path`` set when it is cached)."""
    request.path = _cached(request.name)
    return request.path is None


def _build_all(requests: Sequence[_Request], compiler: str, jobs: int | None,
               others: Sequence[tuple[str, float]] = ()) -> None:
    """Find or build every request: the sources of the missing ones generated here, then up
    to ``jobs`` compilers at once (default: the usable cores)."""
    from ioext_pin.limits import worker_count

    todo = [request for request in requests if _missing(request)]
    workers = 1 if jobs == 1 else worker_count(jobs, max(1, len(todo)))
    unique = {r.name: (r.library.cost_label, LIBRARY_COMPILE_SECONDS) for r in todo}
    kernels = [*unique.values(), *others]                         # one build per entry
    announce_compiles(kernels, 1 if jobs == 1 else worker_count(jobs, max(1, len(kernels))))
    for request in todo:
        request.source = request.source or _generate(request.library, Path(request.name).stem)
    if len(todo) <= 1 or workers == 1:
        for request in todo:
            _build(request, compiler)
        return
    pool = ThreadPoolExecutor(workers)
    try:
        list(pool.map(lambda request: _build(request, compiler), todo))
    except BaseException:                 # Ctrl-C: stop the workers' compilers, start no more
        _interrupted.set()
        _kill_compilers()
        pool.shutdown(wait=True, cancel_futures=True)
        _interrupted.clear()
        raise
    pool.shutdown()


def _load(request: _Request) -> None:
    """Load the functions of a built request with :func:`casadi.external`; an entry that
    matches its checksum yet does not load is discarded (``path`` reset)."""
    assert request.path is not None
    try:
        request.functions = tuple(ca.external(fn.name(), str(request.path))
                                  for fn in request.library.functions)
    except RuntimeError as exc:
        _discard(request.path)
        request.path = None
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "load failed"
        request.problem = f"the compiled {request.library.label} does not load ({first})"


def compile_libraries(libraries: Sequence[Library], jobs: int | None = None,
                      others: Sequence[tuple[str, float]] = ()
                      ) -> list[tuple[ca.Function, ...]]:
    """Compile each :class:`Library` to C and load its functions back: the same signatures,
    evaluated by native code.

    Parameters
    ----------
    libraries : what to compile; each is one cache entry (keyed by its functions, the
        toolchain, the CPU and its flags) and one ``gcc`` run when missing.
    jobs : compilers run at once for the missing entries (default: the usable cores,
        :func:`ioext_pin.limits.worker_count`); 1 builds them one after the other.
    others : ``(label, default seconds)`` of kernels the caller compiles beside these (e.g. a
        batch kernel in a helper thread): counted in the same compile notice.

    Returns
    -------
    list of tuple of casadi.Function
        Per library, its functions as externals backed by the cached shared library, or the
        functions themselves (with a :class:`CodegenWarning`) when no C compiler is available or
        compilation fails.
    """
    compiler = find_compiler()
    if compiler is None:
        for library in libraries:
            warn_fallback(f"no C compiler found (set CC): {library.label} runs in the CasADi "
                          "virtual machine")
        return [library.functions for library in libraries]
    requests = [_Request(library, f"{library.functions[0].name()}_" + cache_key(
        library.functions, "casadi-codegen", compiler, function_flags(library.opt_level))
        + ".so") for library in libraries]
    _build_all(requests, compiler, jobs, others)
    for request in requests:
        if request.path is not None:
            _load(request)
    retry = [r for r in requests if r.functions is None and r.problem.startswith("the compiled")]
    _build_all(retry, compiler, jobs)            # once more for entries that did not load
    for request in retry:
        if request.path is not None:
            _load(request)
    results = []
    for request in requests:
        if request.functions is None:
            warn_fallback(f"{request.problem}: using the CasADi virtual machine")
        results.append(request.functions or request.library.functions)
    return results


def compile_function(fn: ca.Function, opt_level: int = DEFAULT_OPT_LEVEL) -> ca.Function:
    """Compile ``fn`` to C and load it back: the same signature, evaluated by native code.

    Parameters
    ----------
    fn : any CasADi Function that supports code generation.
    opt_level : gcc's ``-O`` level (module docstring: a per-kernel choice, same results).

    Returns
    -------
    casadi.Function
        An external Function backed by a cached shared library, or ``fn`` itself (with a
        :class:`CodegenWarning`) when no C compiler is available or compilation fails.
    """
    return compile_libraries([Library((fn,), opt_level)])[0][0]

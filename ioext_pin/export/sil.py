"""Software in the loop: the exported C library through ctypes, as a :class:`Controller`.

:class:`LibraryController` loads ``DIR/libioext.so`` (built by ``ioext export``, or by hand
with ``make -C DIR shared``: never built here), allocates one ``ioext_ctx`` (its size from
``ioext_ctx_size()``), checks the library's sizes and law digest against ``DIR/layout.json``
and exposes the call semantics of :class:`~ioext_pin.export.controller.InProcessController`::

    controller = LibraryController("export-dir")
    controller.reset()                                   # ioext_init
    result = controller.step(t, x, yd, dt)               # ioext_step
    result.refs, result.u2, result.status                # (n_refs,), (n_u2,), Status
    controller.zeta                                      # integral state (copy)
    controller.layout                                    # layout.json as a dict

Inputs are float64 arrays of the sizes in ``layout.json`` (``n_x``, ``n_yd``); a wrong size is
a :class:`~ioext_pin.errors.ConfigError`.

Loading a library runs its code (``dlopen`` runs its constructors before any check of its
content can be made), and a scenario file naming the folder may come from someone else. So
(issue 23) nothing is built as a side effect: a missing or out-of-date ``libioext.so`` is a
one-line error saying how to build it. Before loading, :func:`library_file` refuses a library
that is a link, is not owned by this user, or that group or others may write (or whose folder
they may: :func:`ioext_pin.codegen.untrusted_reason`), and the path is named on stderr. After
loading, the library's own ``ioext_law_digest()`` (a constant compiled into it by the export)
must equal ``layout.json``'s ``function_digest`` (and the caller's law's, when given): a stale
or mismatched build is refused -- which guards against mistakes, not against a hostile
library, which has already run by then.
"""

from __future__ import annotations

import ctypes
import json
import os
import stat
from pathlib import Path

import numpy as np

from ioext_pin.errors import ConfigError
from ioext_pin.escape import printable
from ioext_pin.export.build import export_sources
from ioext_pin.export.controller import Status, StepResult

__all__ = ["LibraryController", "library_file"]

_DOUBLES = ctypes.POINTER(ctypes.c_double)
_announced: set[str] = set()


def library_file(directory: str | Path) -> Path:
    """``DIR/libioext.so``, checked before it is loaded (module docstring): present, not older
    than its sources, a regular file (not a link) owned by this user in a folder only this user
    may change; a one-line :class:`ConfigError` otherwise."""
    from ioext_pin.codegen import untrusted_reason

    directory = Path(directory)
    sources = export_sources(directory)
    target = directory / "libioext.so"
    shown = printable(target)
    build = f"build it with `make -C {printable(directory)} shared` (runs that folder's " \
            "Makefile: only for a folder you trust) or re-export it"
    try:
        info = os.lstat(target)
    except OSError:
        raise ConfigError(f"{shown} does not exist: {build}") from None
    if stat.S_ISLNK(info.st_mode) or not stat.S_ISREG(info.st_mode):
        raise ConfigError(f"{shown} is not a regular file (a link?): refusing to load it")
    if info.st_uid != os.geteuid() or info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise ConfigError(f"{shown} is owned by uid {info.st_uid} or writable by other users "
                          f"(mode {stat.S_IMODE(info.st_mode):04o}): refusing to load it")
    reason = untrusted_reason(directory)
    if reason is not None:
        raise ConfigError(f"{printable(directory)} is {reason}: refusing to load its "
                          "libioext.so (another user could have replaced it)")
    if info.st_mtime < max(p.stat().st_mtime for p in sources):
        raise ConfigError(f"{shown} is older than its sources: {build}")
    return target


def _pointer(array: np.ndarray) -> ctypes._Pointer:
    return array.ctypes.data_as(_DOUBLES)


class LibraryController:
    """The exported library of ``directory`` as a controller (module docstring).

    Parameters
    ----------
    directory : a folder written by ``ioext export`` (with its ``libioext.so``).
    digest : the law's :func:`~ioext_pin.export.library.function_digest` the library must
        carry (default: ``layout.json``'s).
    """

    def __init__(self, directory: str | Path, digest: str | None = None) -> None:
        self.directory = Path(directory)
        try:
            self.layout = json.loads((self.directory / "layout.json").read_text())
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{printable(self.directory)}: cannot read layout.json "
                              f"({printable(exc)})") from None
        path = os.path.abspath(library_file(self.directory))
        if path not in _announced:
            _announced.add(path)
            from ioext_pin.terminal import note

            note(f"ioext: loading the exported library {printable(path)} (its code runs in "
                 "this process)")
        lib = ctypes.CDLL(path)
        if not hasattr(lib, "ioext_law_digest"):
            raise ConfigError(f"{printable(path)} has no ioext_law_digest(): not an export of "
                              "this ioext version, re-export it")
        lib.ioext_law_digest.restype = ctypes.c_char_p
        embedded = (lib.ioext_law_digest() or b"").decode("ascii", "replace")
        for want, what in ((self.layout.get("function_digest"), "layout.json"),
                           (digest, "the law")):
            if want is not None and embedded != want:
                raise ConfigError(f"{printable(path)} was built for another law (digest "
                                  f"{printable(embedded)[:24]}, {what} {printable(want)[:24]}): "
                                  "rebuild it (make clean shared) or re-export")
        lib.ioext_ctx_size.restype = ctypes.c_ulong
        lib.ioext_init.argtypes = [ctypes.c_void_p]
        lib.ioext_step.argtypes = [ctypes.c_void_p, ctypes.c_double, _DOUBLES, _DOUBLES,
                                   ctypes.c_double, _DOUBLES, _DOUBLES]
        lib.ioext_step.restype = ctypes.c_int
        lib.ioext_integral_state.argtypes = [ctypes.c_void_p]
        lib.ioext_integral_state.restype = _DOUBLES
        sizes = (ctypes.c_int * 5)()
        lib.ioext_sizes(sizes)
        expected = [self.layout[k] for k in ("n_x", "n_yd", "n_refs", "n_u2", "n_zeta")]
        if list(sizes) != expected:
            raise ConfigError(f"{printable(self.directory)}: libioext.so has sizes {list(sizes)}, "
                              f"layout.json {expected}: rebuild it (make clean shared)")
        self._lib = lib
        self._n_x, self._n_yd, n_refs, n_u2, self._n_zeta = expected
        self._ctx = ctypes.create_string_buffer(int(lib.ioext_ctx_size()))
        self._refs, self._u2 = np.zeros(n_refs), np.zeros(n_u2)
        self.reset()

    @property
    def zeta(self) -> np.ndarray:
        """Integral state of the context (copy)."""
        state = self._lib.ioext_integral_state(self._ctx)
        return np.ctypeslib.as_array(state, shape=(max(self._n_zeta, 1),))[:self._n_zeta].copy()

    def reset(self) -> None:
        """``ioext_init``: zeta = 0, safe command = hover."""
        self._lib.ioext_init(self._ctx)

    def _input(self, value: np.ndarray, size: int, what: str) -> np.ndarray:
        array = np.ascontiguousarray(value, dtype=float).ravel()
        if array.size != size:
            raise ConfigError(f"{what}: expected {size} entries, got {array.size}")
        return array

    def step(self, t: float, x: np.ndarray, yd: np.ndarray, dt: float) -> StepResult:
        """``ioext_step`` (semantics in :mod:`ioext_pin.export.controller`)."""
        x = self._input(x, self._n_x, "state x")
        yd = self._input(yd, self._n_yd, "desired slots yd")
        status = self._lib.ioext_step(self._ctx, float(t), _pointer(x), _pointer(yd), float(dt),
                                      _pointer(self._refs), _pointer(self._u2))
        return StepResult(self._refs.copy(), self._u2.copy(), Status(status))

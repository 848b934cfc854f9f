"""Software in the loop: the exported C library through ctypes, as a :class:`Controller`.

:class:`LibraryController` loads ``DIR/libioext.so`` (built by ``make -C DIR shared`` when
missing or older than the sources), allocates one ``ioext_ctx`` (its size from
``ioext_ctx_size()``), checks the library's sizes against ``DIR/layout.json`` and exposes the
call semantics of :class:`~ioext_pin.export.controller.InProcessController`::

    controller = LibraryController("export-dir")
    controller.reset()                                   # ioext_init
    result = controller.step(t, x, yd, dt)               # ioext_step
    result.refs, result.u2, result.status                # (n_refs,), (n_u2,), Status
    controller.zeta                                      # integral state (copy)
    controller.layout                                    # layout.json as a dict

Inputs are float64 arrays of the sizes in ``layout.json`` (``n_x``, ``n_yd``); a wrong size is
a :class:`~ioext_pin.errors.ConfigError`.
"""

from __future__ import annotations

import ctypes
import json
from pathlib import Path

import numpy as np

from ioext_pin.errors import ConfigError
from ioext_pin.export.controller import Status, StepResult
from ioext_pin.export.build import make

__all__ = ["LibraryController", "build_shared"]

_SOURCES = ("ioext.c", "ioext.h", "ioext_outer_loop.c", "ioext_outer_loop.h", "Makefile")
_DOUBLES = ctypes.POINTER(ctypes.c_double)


def build_shared(directory: str | Path) -> Path:
    """``DIR/libioext.so``, (re)built with ``make shared`` when missing or out of date."""
    directory = Path(directory)
    target = directory / "libioext.so"
    sources = [directory / name for name in _SOURCES]
    missing = [p.name for p in sources if not p.exists()]
    if missing:
        raise ConfigError(f"{directory}: not an exported library (missing {', '.join(missing)})")
    if not target.exists() or target.stat().st_mtime < max(p.stat().st_mtime for p in sources):
        make(directory, "shared")
    return target


def _pointer(array: np.ndarray) -> ctypes._Pointer:
    return array.ctypes.data_as(_DOUBLES)


class LibraryController:
    """The exported library of ``directory`` as a controller (module docstring).

    Parameters
    ----------
    directory : a folder written by ``ioext export``.
    """

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        try:
            self.layout = json.loads((self.directory / "layout.json").read_text())
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{self.directory}: cannot read layout.json ({exc})") from None
        lib = ctypes.CDLL(str(build_shared(self.directory).resolve()))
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
            raise ConfigError(f"{self.directory}: libioext.so has sizes {list(sizes)}, "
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

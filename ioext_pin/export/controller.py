"""Step semantics of the exported outer loop, and the in-process (Python/CasADi) reference of it.

Every controller of this package -- :class:`InProcessController` here (the outer-loop Function
evaluated by CasADi) and :class:`ioext_pin.export.sil.LibraryController` (the exported C library
through ctypes) -- implements :class:`Controller` with the same rules, those of ``ioext_step`` in
the generated ``ioext.h``:

1. ``dt`` must be finite and >= 0 and ``t`` finite, else :attr:`Status.BAD_ARGUMENT`;
2. evaluate ``(refs, u2, zeta_dot, cond) = outer_loop(x, yd, zeta)``;
3. ``cond`` (1-norm condition number of Gamma) must satisfy ``cond <= max_condition`` (a NaN
   fails), else :attr:`Status.SINGULAR`; every output must be finite, else
   :attr:`Status.NON_FINITE`;
4. valid step: the outputs become the new *safe command* and ``zeta += dt * zeta_dot``
   (forward Euler, as the simulator); invalid step: the outputs are the safe command (the last
   valid one, or the hover command -- every slot 0 -- before the first) and ``zeta`` is unchanged.

The outputs are therefore never NaN.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Protocol

import numpy as np

from ioext_pin.export.outer_loop import OuterLoop

__all__ = ["Status", "StepResult", "Controller", "InProcessController"]


class Status(IntEnum):
    """Return codes of ``ioext_step`` (``IOEXT_OK`` ...)."""

    OK = 0
    SINGULAR = 1
    NON_FINITE = 2
    BAD_ARGUMENT = 3


@dataclass(frozen=True)
class StepResult:
    """Outputs of one step.

    Attributes
    ----------
    refs : (n_refs,) reference slots for the internal controller (output-major, orders 0..rho1).
    u2 : (n_u2,) auxiliary inputs.
    status : what happened (:class:`Status`); not OK means ``refs``/``u2`` are the safe command.
    """

    refs: np.ndarray
    u2: np.ndarray
    status: Status


class Controller(Protocol):
    """What the simulator (or a user) calls: one step per control period."""

    @property
    def zeta(self) -> np.ndarray:
        """Integral state (copy), one entry per output with integral action."""

    def reset(self) -> None:
        """Back to the initial state: zeta = 0, safe command = hover."""

    def step(self, t: float, x: np.ndarray, yd: np.ndarray, dt: float) -> StepResult:
        """One control step at time ``t`` (s) from state ``x`` and desired slots ``yd``; ``dt``
        (s) advances the integral state after a valid step."""


class InProcessController:
    """The reference controller: the outer-loop Function evaluated by CasADi in this process.

    Parameters
    ----------
    law : the outer loop (:func:`ioext_pin.export.outer_loop.outer_loop`).
    """

    def __init__(self, law: OuterLoop) -> None:
        self.law = law
        sizes = law.sizes
        self._n_x, self._n_yd = sizes["n_x"], sizes["n_yd"]
        self._hover = (np.zeros(sizes["n_refs"]), np.zeros(sizes["n_u2"]))
        self._zeta_size = sizes["n_zeta"]
        self.reset()

    @property
    def zeta(self) -> np.ndarray:
        return self._zeta.copy()

    @property
    def safe_command(self) -> tuple[np.ndarray, np.ndarray]:
        """The current safe command ``(refs, u2)`` (copies): the last valid one, else hover."""
        return self._safe[0].copy(), self._safe[1].copy()

    def reset(self) -> None:
        self._zeta = np.zeros(self._zeta_size)
        self._safe = self._hover

    def step(self, t: float, x: np.ndarray, yd: np.ndarray, dt: float) -> StepResult:
        x = np.asarray(x, float).reshape(self._n_x)
        yd = np.asarray(yd, float).reshape(self._n_yd)
        if not (np.isfinite(dt) and dt >= 0.0 and np.isfinite(t)):
            return self._safe_result(Status.BAD_ARGUMENT)
        refs, u2, zeta_dot, cond = (np.asarray(v, float).ravel()
                                    for v in self.law.function(x, yd, self._zeta))
        if not float(cond[0]) <= self.law.max_condition:
            return self._safe_result(Status.SINGULAR)
        if not (np.isfinite(refs).all() and np.isfinite(u2).all() and np.isfinite(zeta_dot).all()):
            return self._safe_result(Status.NON_FINITE)
        self._safe = (refs, u2)
        self._zeta = self._zeta + dt * zeta_dot
        return StepResult(refs.copy(), u2.copy(), Status.OK)

    def _safe_result(self, status: Status) -> StepResult:
        return StepResult(self._safe[0].copy(), self._safe[1].copy(), status)

"""The hover trim, evaluated exactly: the state every controller is designed at.

:func:`hover_state` is the trimmed hover of a problem's nominal model (at rest, level, yaw 0,
``f3`` the weight ``m g``, every other thrust and derivative 0; position ``(0, 0, 10)`` m, which
Γ does not depend on). :func:`hover_decoupling` evaluates the two matrices the controllers invert
there, Γ (the compensator) and the internal controller's ``A`` (the reference assignment), and
calls a matrix ``singular`` when it is rank deficient (:mod:`ioext_pin.engine.conditioning`) or
its condition number ``sigma_max / sigma_min`` exceeds :data:`MAX_CONDITION` -- the simulator's
``limits.max_condition`` and the exported library's default threshold, so that the commands that
evaluate the design (``verify``, ``export``, ``simulate``, ``demo``) agree: a design singular at
hover is ``singular`` everywhere (exit 1).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ioext_pin.engine.conditioning import condition_number, singular_mask, undefined_mask
from ioext_pin.engine.theorem import IOExtProblem
from ioext_pin.outputs import finite_or_none

__all__ = ["MAX_CONDITION", "HoverMatrix", "hover_state", "hover_decoupling",
           "hover_singularity", "state_text"]

#: condition number beyond which a matrix at hover is called singular (the simulator's
#: ``limits.max_condition``, the export's ``--max-condition`` default)
MAX_CONDITION = 1.0e8


@dataclass(frozen=True)
class HoverMatrix:
    """One matrix at the hover trim: ``name`` (``"Gamma"``, ``"internal A"``), its extreme
    singular values and condition number (NaN when undefined), and the verdict word
    (``"nonsingular"``, ``"singular"`` or ``"undefined"``)."""

    name: str
    sigma_min: float
    sigma_max: float
    cond: float
    verdict: str

    def to_dict(self) -> dict[str, object]:
        return {"matrix": self.name, "sigma_min": finite_or_none(self.sigma_min),
                "sigma_max": finite_or_none(self.sigma_max),
                "cond": finite_or_none(self.cond),
                "verdict": self.verdict}


def state_text(x: np.ndarray, names: Sequence[str]) -> str:
    """``(name value, ...)`` of a state, positions left out (Γ does not depend on them)."""
    return "(" + ", ".join(f"{n} {float(v):.4g}" for n, v in zip(names, x)
                           if n not in ("px", "py", "pz")) + ")"


def hover_state(problem: IOExtProblem) -> np.ndarray:
    """The hover trim of ``problem``'s nominal model (module docstring), in its state layout."""
    names = problem.state_names
    x = np.zeros(len(names))
    for axis, value in zip(("px", "py", "pz"), (0.0, 0.0, 10.0)):
        if axis in names:
            x[names.index(axis)] = value
    if "f3" in names:
        if problem.weight is None:
            raise ValueError(f"{problem.description}: no weight, no hover trim")
        x[names.index("f3")] = float(problem.weight)
    return x


def _matrix(name: str, M: np.ndarray) -> HoverMatrix:
    M = np.asarray(M, float)
    if np.all(np.isfinite(M)):
        s = np.linalg.svd(M, compute_uv=False)
        smin, smax = float(s[-1]), float(s[0])
    else:
        smin = smax = math.nan
    lo, hi = np.array(smin), np.array(smax)
    cond = float(condition_number(lo, hi))
    if bool(undefined_mask(lo, hi)):
        verdict = "undefined"
    elif bool(singular_mask(lo, hi)) or not cond <= MAX_CONDITION:
        verdict = "singular"
    else:
        verdict = "nonsingular"
    return HoverMatrix(name, smin, smax, cond, verdict)


def hover_decoupling(problem: IOExtProblem) -> tuple[np.ndarray, tuple[HoverMatrix, ...]]:
    """The hover state and Γ and the internal ``A`` evaluated there."""
    x = hover_state(problem)
    return x, (_matrix("Gamma", problem.Gamma(x)), _matrix("internal A", problem.internal_A(x)))


def hover_singularity(problem: IOExtProblem) -> str | None:
    """``"singular at hover: cond(Gamma) = ... > 1e+08 at x = (...)"`` (or ``undefined at
    hover: ...``) when a matrix the controllers invert is singular or undefined at the hover
    trim, else None."""
    x, matrices = hover_decoupling(problem)
    for m in matrices:
        if m.verdict != "nonsingular":
            return (f"{m.verdict} at hover: cond({m.name}) = {m.cond:.3g} > {MAX_CONDITION:g} "
                    f"(sigma_min {m.sigma_min:.3g}, sigma_max {m.sigma_max:.3g}) at x = "
                    f"{state_text(x, problem.state_names)}")
    return None

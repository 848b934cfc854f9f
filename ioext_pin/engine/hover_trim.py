"""The design verdict at the hover trim: one state, one criterion, for every command.

The hover trim is :func:`ioext_pin.engine.operating.hover_state` (every state 0 but the thrust
state holding the weight ``m g``), the state every controller is designed at. A matrix the
controllers invert there -- Γ (the compensator) and the internal controller's ``A`` (the
reference assignment) -- is ``singular`` when its equilibrated ``sigma_min`` is at most
:data:`~ioext_pin.engine.operating.SINGULAR_SIGMA` and ``undefined`` when an entry is not
finite: the exact operating-point check of ``ioext check``
(:func:`ioext_pin.engine.certify.certify`, the same scales over the same envelope), so that
``check``, ``verify``, ``export`` and ``demo`` give the same fact with the same word (exit 1).

The simulator's ``limits.max_condition`` (a condition number of the raw Γ along a run,
:mod:`ioext_pin.sim.status`) and the exported library's ``--max-condition`` are runtime guards
of a single step, not design verdicts.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ioext_pin.engine.certify import certify
from ioext_pin.engine.envelope import Envelope
from ioext_pin.engine.operating import SINGULAR_SIGMA, PointCheck
from ioext_pin.engine.theorem import IOExtProblem
from ioext_pin.errors import ConfigError

__all__ = ["hover_checks", "hover_singularity", "state_text"]


def state_text(x: np.ndarray, names: Sequence[str]) -> str:
    """``(name value, ...)`` of a state, positions left out (Γ does not depend on them)."""
    return "(" + ", ".join(f"{n} {float(v):.4g}" for n, v in zip(names, x)
                           if n not in ("px", "py", "pz")) + ")"


def hover_checks(problem: IOExtProblem,
                 envelope: Envelope | None = None) -> tuple[PointCheck, PointCheck]:
    """Γ and the internal A evaluated exactly at the hover trim, equilibrated over ``envelope``
    (default ``problem.default_envelope``) as by ``ioext check``."""
    envelope = envelope if envelope is not None else problem.default_envelope
    if envelope is None:
        raise ConfigError(f"{problem.description}: no default envelope to scale Gamma over")
    cert = certify(problem, envelope, prove=False)
    return cert.gamma.points[0], cert.internal.points[0]


def hover_singularity(problem: IOExtProblem, envelope: Envelope | None = None) -> str | None:
    """``"singular at hover: Gamma equilibrated sigma_min 0 <= 1e-06 (...) at x = (...)"`` (or
    ``undefined at hover: ...``) when a matrix the controllers invert fails the check at the
    hover trim (module docstring), else None."""
    for pt in hover_checks(problem, envelope):
        if pt.holds:
            continue
        x = np.array([pt.state[n] for n in problem.state_names])
        where = f"at x = {state_text(x, problem.state_names)}"
        if pt.status == "undefined":
            return f"undefined at hover: {pt.matrix} has non-finite entries {where}"
        return (f"{pt.status} at hover: {pt.matrix} equilibrated sigma_min "
                f"{pt.sigma_min_scaled:.3g} <= {SINGULAR_SIGMA:g} (cond {pt.cond_scaled:.3g}, "
                f"sigma_min {pt.sigma_min:.3g} in its own units) {where}")
    return None

"""What the outer loop must know about the internal controller (issue 17, part 1).

The Quad-IO outer loop is built from the model's certified internal controller: its reference
assignment inverts that controller's law ``v1 = A(x1)^-1 (u~ - b1(x1))`` (model mass and
inertia, the internal derivatives ``y1^(i)``, gains ``K``). Here the controller that *flies*
differs from the assumed one by an :class:`InternalMismatch`:

- ``mass = dm``: certified mass ``m_c = (1 + dm) m``;
- ``inertia = dJ``: certified inertia ``J_c = (1 + dJ) J`` (every entry scaled);
- ``gains = dg``: the internal poles move from ``-p`` to ``-(1 + dg) p`` (``K`` from
  ``(s + (1 + dg) p)^r_j``; ``p`` = the engine's default internal pole, 2 rad/s), always Hurwitz.

The true plant is the model (no plant mismatch): every effect is the internal controller's.
:func:`evaluate` reports, for the Quad-IO loop of a scenario,

- linearized: the poles of the loop at its relative equilibrium under the hover reference (the
  largest real part: stability) and the steady-state output error there (``yd - y``, exact
  nonlinear equilibrium of :func:`ioext_pin.linear.robustness.relative_equilibrium`);
- simulated: the scenario (Scenario 1) flown with the mismatch, noise and perturbations off and
  on: status and mean ``|e|`` per output.

:func:`boundary` finds where stability is lost along one parameter (bisection,
:func:`ioext_pin.linear.robustness.stability_boundary`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ioext_pin.engine.systems import DEFAULT_INTERNAL_POLE
from ioext_pin.errors import ConfigError
from ioext_pin.sim.internal import InternalSpec
from ioext_pin.sim.scenario import Scenario
from ioext_pin.sim.setup import Setup, as_setup

__all__ = ["InternalMismatch", "parse_mismatch", "internal_spec", "evaluate", "boundary",
           "linearized", "simulated", "max_real_part",
           "PARAMETERS"]

PARAMETERS = ("mass", "inertia", "gains")


@dataclass(frozen=True)
class InternalMismatch:
    """Relative mismatch of the flying internal controller (module docstring); each > -1."""

    mass: float = 0.0
    inertia: float = 0.0
    gains: float = 0.0

    def __post_init__(self) -> None:
        for name in PARAMETERS:
            value = getattr(self, name)
            if not (np.isfinite(value) and value > -1.0):
                raise ConfigError(f"--internal-mismatch {name} must be a number > -1, got "
                                  f"{value}")

    def to_dict(self) -> dict[str, float]:
        """JSON-ready."""
        return {n: float(getattr(self, n)) for n in PARAMETERS}


def parse_mismatch(text: str) -> InternalMismatch:
    """``"mass=0.1,inertia=0.2,gains=0.5"`` (any subset) -> :class:`InternalMismatch`."""
    values: dict[str, float] = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        key, sep, value = item.partition("=")
        if not sep or key.strip() not in PARAMETERS:
            raise ConfigError(f"--internal-mismatch expects NAME=VALUE with NAME among "
                              f"{', '.join(PARAMETERS)}, got {item!r}")
        try:
            values[key.strip()] = float(value)
        except ValueError:
            raise ConfigError(f"--internal-mismatch {key.strip()}: not a number: "
                              f"{value!r}") from None
    return InternalMismatch(**values)


def internal_spec(scenario: Setup | Scenario, mismatch: InternalMismatch) -> InternalSpec:
    """The flying internal controller of ``scenario``'s model under ``mismatch``."""
    scenario = as_setup(scenario)
    platform = scenario.platform
    J = (1.0 + mismatch.inertia) * np.asarray(platform.inertia, float)
    pole = (1.0 + mismatch.gains) * DEFAULT_INTERNAL_POLE
    gains = tuple(tuple(float(g) for g in np.poly(np.full(r, -pole))[1:][::-1])
                  for r in (3, 3, 3, 2))
    return InternalSpec((1.0 + mismatch.mass) * float(platform.mass),
                        tuple(tuple(map(float, r)) for r in J), gains,
                        f"internal mismatch {mismatch.to_dict()}")


def linearized(scenario: Setup | Scenario,
               mismatch: InternalMismatch | InternalSpec) -> dict[str, Any]:
    """Poles (1/s) at the relative equilibrium, largest real part, steady-state ``yd - y``
    (``mismatch``: relative, or the flying controller's numbers, e.g. an identified model)."""
    scenario = as_setup(scenario)
    from ioext_pin.linear.loop import ClosedLoop, hover_reference
    from ioext_pin.linear.robustness import mismatch_poles, relative_equilibrium

    spec = (mismatch if isinstance(mismatch, InternalSpec)
            else internal_spec(scenario, mismatch))
    loop = ClosedLoop("quad-io", scenario.replace(reference=hover_reference(), internal=spec))
    X = relative_equilibrium(loop, loop.theta(0.0))
    y, _ = loop.outputs(X)
    y0, _ = loop.outputs(loop.hover_state())
    poles = mismatch_poles(loop, 0.0)
    return {"max_real_part": float(poles.real.max()),
            "poles": [[float(p.real), float(p.imag)] for p in poles],
            "steady_state_error": dict(zip(loop.output_names, (y0 - y).tolist()))}


def max_real_part(scenario: Setup | Scenario, mismatch: InternalMismatch) -> float:
    """Largest real part (1/s) of the loop's poles; +inf when no equilibrium exists."""
    from ioext_pin.errors import SingularityError

    try:
        return linearized(scenario, mismatch)["max_real_part"]
    except SingularityError:
        return float("inf")


def simulated(scenario: Setup | Scenario, mismatch: InternalMismatch,
              duration: float) -> dict[str, Any]:
    """The scenario's Quad-IO run with the mismatch, noise off and on: status, mean ``|e|``."""
    scenario = as_setup(scenario)
    from ioext_pin.sim.simulation import simulate

    out = {}
    base = scenario.replace(internal=internal_spec(scenario, mismatch), duration=duration)
    for label, noise in (("noise_off", False), ("noise_on", True)):
        run = simulate(base.replace(noise=noise, ref_perturbation=noise), controller="quad-io")
        out[label] = {"status": run.status,
                      "mean_abs_error": {n: e["mean"] for n, e in run.error_stats().items()}}
    return out


def evaluate(scenario: Setup | Scenario, mismatch: InternalMismatch, *,
             duration: float = 20.0) -> dict[str, Any]:
    """Linearized and simulated effect of ``mismatch`` (module docstring)."""
    scenario = as_setup(scenario)
    return {"mismatch": mismatch.to_dict(), "linearized": linearized(scenario, mismatch),
            "simulated": simulated(scenario, mismatch, duration)}


def boundary(scenario: Setup | Scenario, parameter: str, lo: float, hi: float, *, grid: int = 11,
             tol: float = 1e-3) -> dict[str, object]:
    """Stability boundary along ``parameter`` (``mass``, ``inertia`` or ``gains``) in
    ``[lo, hi]`` (bisection)."""
    scenario = as_setup(scenario)
    from ioext_pin.linear.robustness import stability_boundary

    if parameter not in PARAMETERS:
        raise ConfigError(f"parameter must be one of {', '.join(PARAMETERS)}")
    found = stability_boundary(
        lambda s: max_real_part(scenario, InternalMismatch(**{parameter: s})), lo, hi,
        grid=grid, tol=tol)
    return found.to_dict()

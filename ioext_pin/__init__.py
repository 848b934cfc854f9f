"""ioext-pin: input-output extension of underactuated robots (Mizzoni, Afifi, Franchi).

The Python API for scripts and notebooks, in one place (every name imported lazily, on first
use, so that ``import ioext_pin`` and the CLI start fast; guide: ``docs/python-api.md``):

- platforms and problems: :func:`load_platform` / :func:`bundled_platform` (a
  :class:`Platform`: masses, rotors, ``.model``, ``.visual_model``, ``.collision_model``,
  ``.robot_wrapper()``), :func:`load_problem` (the Quad-IO problem: ``.state(phi=...)``,
  ``.hover_state()``, ``.Gamma(x)``, ``.compensator(x, w)``);
- Theorem 1: :func:`check` over an :class:`Envelope`; singularity maps: :func:`compute_map`;
- simulation: :func:`load_scenario` (a :class:`Scenario`, ``.replace(...)``), :func:`simulate`
  (a :class:`SimResult`: ``.plot()``, ``.to_timeresp()``, ``.to_dataframe()``,
  ``.configurations(origin)`` for Pinocchio viewers); playback: :func:`show`;
- linear analysis at hover: :func:`hover_loop` (a python-control ``StateSpace``) and
  :func:`hover_margins` (:class:`Margins`, ``.passed``).
"""

from __future__ import annotations

from ioext_pin._lazy import lazy_dir, lazy_getattr

__version__ = "0.1.0"

_LAZY = {
    "Platform": "ioext_pin.platforms.model",
    "Rotor": "ioext_pin.platforms.model",
    "load_platform": "ioext_pin.platforms.model",
    "bundled_platform": "ioext_pin.platforms.model",
    "load_problem": "ioext_pin.platforms.quadrotor",
    "check": "ioext_pin.engine.theorem",
    "Envelope": "ioext_pin.engine.envelope",
    "compute_map": "ioext_pin.gamma.maps",
    "Scenario": "ioext_pin.sim.scenario",
    "load_scenario": "ioext_pin.sim.scenario",
    "simulate": "ioext_pin.sim.simulation",
    "SimResult": "ioext_pin.sim.result",
    "hover_loop": "ioext_pin.linear.hover",
    "hover_margins": "ioext_pin.linear.hover",
    "Margins": "ioext_pin.linear.hover",
    "show": "ioext_pin.viz.show",
}

__all__ = sorted(_LAZY)


__getattr__ = lazy_getattr(__name__, _LAZY)
__dir__ = lazy_dir(globals(), _LAZY)

"""Closed-loop simulation: the true plant (Pinocchio model), the certified internal controller
as a black box, the Quad-IO outer loop, contact, noise, scenarios, Monte-Carlo and studies.

Objects: :class:`Scenario` (TOML set-up, :func:`load_scenario`), the reference kinds
(:mod:`~ioext_pin.sim.reference`: :class:`LissajousReference`, :class:`LineReference`,
:class:`ForceReference`), the controllers' :class:`Model` (the platform the user names), the
controllers (:class:`QuadController`, :class:`QuadIOController`), the plant back-ends
(:class:`PinocchioPlant`, :func:`~ioext_pin.sim.plant.casadi_plant` compiled by
:mod:`~ioext_pin.sim.fold`), the contact :class:`Wall`, the :class:`Simulator` with its
:class:`Workspace`, and :class:`SimResult`. :mod:`~ioext_pin.sim.status` decides when a run
stops, :mod:`~ioext_pin.sim.montecarlo` runs studies through executors,
:mod:`~ioext_pin.sim.studies` holds the paper's studies.

Typical use::

    from ioext_pin.sim import load_scenario, simulate

    result = simulate(load_scenario("scenario1", ["mass_mismatch=0.1"]))
    result.save("run.npz"); result.plot("run.png")
"""

from __future__ import annotations

from ioext_pin._lazy import lazy_getattr

_LAZY = {
    "SimResult": "ioext_pin.sim.result",
    "Scenario": "ioext_pin.sim.scenario",
    "load_scenario": "ioext_pin.sim.scenario",
    "simulate": "ioext_pin.sim.simulation",
    "run_scenario": "ioext_pin.sim.simulation",
    "Simulator": "ioext_pin.sim.simulation",
    "Workspace": "ioext_pin.sim.simulation",
    "build_controller": "ioext_pin.sim.simulation",
    "Model": "ioext_pin.sim.model",
    "Controller": "ioext_pin.sim.controllers",
    "QuadController": "ioext_pin.sim.controllers",
    "QuadIOController": "ioext_pin.sim.controllers",
    "Reference": "ioext_pin.sim.reference",
    "LissajousReference": "ioext_pin.sim.reference",
    "LineReference": "ioext_pin.sim.reference",
    "ForceReference": "ioext_pin.sim.reference",
    "PinocchioPlant": "ioext_pin.sim.plant",
    "PlantParameters": "ioext_pin.sim.plant",
    "Wall": "ioext_pin.sim.contact",
    "ActuationNoise": "ioext_pin.sim.noise",
    "ReferencePerturbation": "ioext_pin.sim.noise",
    "make_executor": "ioext_pin.sim.montecarlo",
    "run_study": "ioext_pin.sim.montecarlo",
}

__all__ = sorted(_LAZY)


__getattr__ = lazy_getattr(__name__, _LAZY)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))

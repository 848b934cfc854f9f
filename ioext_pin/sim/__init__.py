"""Closed-loop simulation: the true plant (Pinocchio model), the certified internal controller
as a black box, the Quad-IO outer loop, contact, noise and scenarios.

Objects: :class:`Scenario` (TOML set-up, :func:`load_scenario`), the reference kinds
(:mod:`~ioext_pin.sim.reference`: :class:`LissajousReference`, :class:`LineReference`,
:class:`ForceReference`; the flight-log kinds are registered by
:mod:`ioext_pin.flightlog.references`), the controllers' :class:`Model` (the platform the user
names), the controllers (:class:`QuadController`, :class:`QuadIOController`; the exported C
library in the loop is :mod:`ioext_pin.export.sim_controller`), the flying internal
controller when it is not the model's (:class:`InternalSpec`,
:mod:`~ioext_pin.sim.internal`), the plant back-ends
(:class:`PinocchioPlant`, :func:`~ioext_pin.sim.plant.casadi_plant` compiled by
:mod:`~ioext_pin.sim.fold`), the contact :class:`Wall`, the :class:`Simulator` with its
:class:`Workspace`, and :class:`SimResult`. :mod:`~ioext_pin.sim.status` decides when a run
stops. Studies, Monte Carlo, archives and figures of runs are one layer up, in
:mod:`ioext_pin.studies`.

Typical use::

    from ioext_pin.sim import load_scenario, simulate

    result = simulate(load_scenario("scenario1", ["mass_mismatch=0.1"]))
    result.save("run.npz")      # figures: ioext_pin.studies.figures.plot_run
"""

from __future__ import annotations

from ioext_pin._lazy import lazy_dir, lazy_getattr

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
    "InternalSpec": "ioext_pin.sim.internal",
    "PinocchioPlant": "ioext_pin.sim.plant",
    "PlantParameters": "ioext_pin.sim.plant",
    "Wall": "ioext_pin.sim.contact",
    "ActuationNoise": "ioext_pin.sim.noise",
    "ReferencePerturbation": "ioext_pin.sim.noise",
}

__all__ = sorted(_LAZY)


__getattr__ = lazy_getattr(__name__, _LAZY)
__dir__ = lazy_dir(globals(), _LAZY)

"""Closed-loop simulation: the true plant (Pinocchio model), the certified internal controller
as a black box, the Quad-IO outer loop, contact, noise, scenarios, Monte-Carlo and studies.

Modules: :mod:`~ioext_pin.sim.plant` (true plant back-ends), :mod:`~ioext_pin.sim.contact` (wall),
:mod:`~ioext_pin.sim.noise`, :mod:`~ioext_pin.sim.controllers` (Quad, Quad-IO),
:mod:`~ioext_pin.sim.scenario` (TOML scenarios), :mod:`~ioext_pin.sim.simulate` (the run),
:mod:`~ioext_pin.sim.kernel` (compiled back-end), :mod:`~ioext_pin.sim.status` (divergence and
singularity checks), :mod:`~ioext_pin.sim.result` (:class:`SimResult`, run files),
:mod:`~ioext_pin.sim.montecarlo` (executors), :mod:`~ioext_pin.sim.studies` (the paper's studies).

Typical use::

    from ioext_pin.sim import load_scenario
    from ioext_pin.sim.simulate import simulate    # (the module shares the function's name)

    result = simulate(load_scenario("scenario1", ["mass_mismatch=0.1"]))
    result.save("run.npz"); result.plot("run.png")
"""

from __future__ import annotations

from ioext_pin._lazy import lazy_getattr

_LAZY = {
    "SimResult": "ioext_pin.sim.result",
    "Scenario": "ioext_pin.sim.scenario",
    "load_scenario": "ioext_pin.sim.scenario",
    "run_scenario": "ioext_pin.sim.simulate",
    "Wall": "ioext_pin.sim.contact",
    "ActuationNoise": "ioext_pin.sim.noise",
    "ReferencePerturbation": "ioext_pin.sim.noise",
    "make_executor": "ioext_pin.sim.montecarlo",
    "run_study": "ioext_pin.sim.montecarlo",
}

__all__ = sorted(_LAZY)


__getattr__ = lazy_getattr(__name__, _LAZY)

"""Scenarios with every kind the package has: loading through this module registers the kinds
that live above the simulator (the flight-log references ``log`` and ``ident``,
:mod:`ioext_pin.flightlog.references`, PX4 parameters read from a ULog,
:mod:`ioext_pin.flightlog.px4_log`, and the exported-library controller,
:mod:`ioext_pin.export.sim_controller`), then reads the scenario (:mod:`ioext_pin.sim.scenario`)
and resolves it once (:func:`load_setup`: :class:`~ioext_pin.sim.setup.Setup`, what commands
and studies take).
The simulator itself knows only its own kinds: the layers import downward."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from ioext_pin.export import sim_controller  # noqa: F401  (registers the library controller)
from ioext_pin.flightlog import (
    px4_log,  # noqa: F401  (registers the ULog parameter reader)
    references,  # noqa: F401  (registers "log" and "ident")
)
from ioext_pin.sim.scenario import Scenario
from ioext_pin.sim.scenario import load_scenario as _load
from ioext_pin.sim.setup import Setup, resolve

__all__ = ["load_scenario", "load_setup", "resolve", "Setup"]


def load_scenario(source: str | Path, overrides: Iterable[str] = ()) -> Scenario:
    """:func:`ioext_pin.sim.scenario.load_scenario` with every reference kind and controller of
    the package registered."""
    return _load(source, overrides)


def load_setup(source: str | Path, overrides: Iterable[str] = ()) -> Setup:
    """The scenario ``source`` with ``overrides`` (:func:`load_scenario`), resolved once
    (:func:`ioext_pin.sim.setup.resolve`: platforms, plant, library and their paths)."""
    return resolve(load_scenario(source, overrides))

"""A scenario resolved once: the objects its files name, loaded together.

A :class:`~ioext_pin.sim.scenario.Scenario` is the set-up as written (names and settings, a
small value that travels to worker processes); :func:`resolve` turns it into a :class:`Setup`:
the controllers' :class:`~ioext_pin.sim.model.Model` (the model :class:`Platform` with its
Pinocchio model and Quad-IO problem), the true plant's :class:`Platform` and
:class:`~ioext_pin.sim.plant.PlantParameters`, the internal controller and the reference (the
scenario's, validated when it was read), the exported library's folder when there is one, and
the paths they came from. Each file is resolved and read once per :func:`resolve`; the
commands and studies resolve a scenario once and pass the setup on (:meth:`Setup.replace`
keeps the loaded objects for settings that do not name files).

Paths: every relative path in a scenario file is relative to that file's folder, a path given
with ``--set`` to the current folder (:func:`ioext_pin.sim.scenario.load_scenario`); a bundled
platform name (``quad_io``, ...) is the bundled platform unless written as a path
(``./quad_io.toml``, :func:`ioext_pin.platforms.files.platform_path`).

The scenario's settings read through the setup (``setup.duration``, ``setup.controllers``).
A setup pickles as its scenario (platforms hold Pinocchio objects that do not pickle): a worker
process that receives one resolves the scenario again, from the absolute paths it holds.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ioext_pin.platforms.model import Platform, load_platform
from ioext_pin.sim.internal import InternalSpec
from ioext_pin.sim.model import Model
from ioext_pin.sim.plant import PlantParameters
from ioext_pin.sim.reference import Reference
from ioext_pin.sim.scenario import Scenario

__all__ = ["Setup", "resolve", "as_setup", "FILE_KEYS"]

#: the scenario keys that name files or folders: changing one resolves the scenario again
FILE_KEYS = ("platform", "plant", "controller_library", "base_dir")


@dataclass(frozen=True, eq=False)
class Setup:
    """A scenario and what its files resolve to (module docstring).

    Attributes
    ----------
    scenario : the settings as written (validated).
    model : the controllers' model (``model.platform``: the model platform).
    plant : the true plant's platform, without mismatch.
    plant_parameters : the plant's parameters (the scenario's ``saturation``), no mismatch.
    library : the exported library's folder (``controller_library``), or None.
    paths : ``"platform"``, ``"plant"`` (and ``"controller_library"``): absolute paths.
    """

    scenario: Scenario
    model: Model
    plant: Platform
    plant_parameters: PlantParameters
    library: Path | None = None
    paths: Mapping[str, Path] = field(default_factory=dict)

    @property
    def platform(self) -> Platform:
        """The controllers' model platform."""
        return self.model.platform

    @property
    def reference(self) -> Reference:
        """What the vehicle is asked to do (the scenario's reference)."""
        return self.scenario.reference

    @property
    def internal(self) -> InternalSpec | None:
        """The flying internal controller when it is not the model's."""
        return self.scenario.internal

    def __getattr__(self, name: str) -> Any:
        """The scenario's settings read through the setup (``setup.duration``, ...)."""
        if name.startswith("__") or name in ("scenario", "model", "plant"):
            raise AttributeError(name)
        return getattr(self.scenario, name)

    def replace(self, **changes: Any) -> Setup:
        """The setup of ``scenario.replace(**changes)``: the loaded objects are kept unless a
        change names a file (:data:`FILE_KEYS`) or the plant's saturation."""
        scenario = self.scenario.replace(**changes)
        if any(k in FILE_KEYS for k in changes):
            return resolve(scenario)
        plant = self.plant_parameters
        if scenario.saturation != self.scenario.saturation:
            plant = PlantParameters.from_platform(self.plant, saturation=scenario.saturation)
        return dataclasses.replace(self, scenario=scenario, plant_parameters=plant)

    def to_dict(self) -> dict[str, Any]:
        """The scenario's JSON-ready configuration with its files as resolved paths."""
        out = self.scenario.to_dict()
        out["platform"] = str(self.paths["platform"])
        out["plant"] = str(self.paths["plant"])
        return out

    def __eq__(self, other: object) -> bool:
        """Equal setups: the same settings resolved to equal models and plants (by value)."""
        if not isinstance(other, Setup):
            return NotImplemented
        return (self.scenario, self.model, self.plant_parameters.key, self.library) == (
            other.scenario, other.model, other.plant_parameters.key, other.library)

    def __hash__(self) -> int:
        return hash((self.scenario, self.model))

    def __reduce__(self) -> tuple[Any, tuple[Scenario]]:
        return resolve, (self.scenario,)


def resolve(scenario: Scenario) -> Setup:
    """Resolve ``scenario``'s files (module docstring) and load them, each once."""
    paths = {"platform": scenario.platform_path, "plant": scenario.plant_path}
    platform = load_platform(paths["platform"])
    plant = platform if paths["plant"] == paths["platform"] else load_platform(paths["plant"])
    library = None
    if scenario.controller_library:
        library = paths["controller_library"] = scenario.library_path
    return Setup(scenario, Model.from_platform(platform), plant,
                 PlantParameters.from_platform(plant, saturation=scenario.saturation), library,
                 paths)


def as_setup(setup: Setup | Scenario) -> Setup:
    """``setup`` itself, or a scenario resolved (:func:`resolve`)."""
    return setup if isinstance(setup, Setup) else resolve(setup)

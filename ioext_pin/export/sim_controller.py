"""Software in the loop: the exported C library flying the simulator's Quad-IO loop.

``--set controller_library=DIR`` (scenario key ``controller_library``) makes the Quad-IO
controller an :class:`ExportedQuadIOController`: at every control step
(:class:`LibraryStep`) the simulator computes the desired slots ``yd`` from the scenario's
reference (:meth:`~ioext_pin.sim.controllers.Controller.desired_slots_function`), calls the
library's ``ioext_step(t, x, yd, dt)`` through ctypes
(:class:`ioext_pin.export.sil.LibraryController`, ``x`` in the model's CoM chart), adds the
reference perturbation to the library's ``refs`` and feeds them to the flying internal
controller; the library's ``u2`` drives the auxiliary rotors and its context owns the integral
state (recorded in the run's integral columns). The records ``y``, ``yd``, ``u`` come from the
in-process law at the same sample (the library does not return ``u1``); ``v1`` and the
reference slots are the library loop's.

Back-end: the compiled back-end folds a CasADi step and cannot call ctypes, so an exported
controller always runs on the step-by-step ``pinocchio`` back-end (a scenario's ``backend =
"compiled"`` is switched, and the run's ``backend`` says so). The in-process reference of a SIL
run is the same scenario with ``backend = "pinocchio"`` and no library.

The library must have been exported for the scenario's model and gains (``ioext export
PLATFORM [--gains FILE] [--integral]``): its ``layout.json`` is compared with the in-process
outer loop (states, slots, gains, then the law's digest) and a mismatch is one line. Reading a
scenario builds nothing: ``DIR/libioext.so`` is loaded only when it exists, is newer than its
sources and passes the ownership checks of :func:`ioext_pin.export.sil.library_file`; its path
is named on stderr and its embedded digest compared after loading
(:class:`~ioext_pin.export.sil.LibraryController`). ``controller_library`` is relative to the
scenario file's folder (:attr:`~ioext_pin.sim.scenario.Scenario.library_path`). Only
references that depend on time alone run through it (the force task's contact feed-forward is
not part of the exported law).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import ClassVar

import casadi as ca
import numpy as np

from ioext_pin.codegen import compile_function
from ioext_pin.errors import ConfigError
from ioext_pin.sim.controllers import LIBRARY_CONTROLLERS, QuadIOController
from ioext_pin.sim.stepping import ControlOutputs, LawStep

__all__ = ["ExportedQuadIOController", "LibraryStep", "check_library"]


@dataclass(frozen=True)
class ExportedQuadIOController(QuadIOController):
    """The Quad-IO outer loop run by the exported library in ``library`` (a folder written by
    ``ioext export``; module docstring)."""

    name: ClassVar[str] = "quad-io"

    library: str = ""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.reference.depends_on_time_only:
            raise ConfigError(f"controller_library: the exported law runs time-only references "
                              f"(lissajous, line, log, ident), not {self.reference.kind!r}")
        check_library(self)

    def stepper(self, dt: float) -> LibraryStep:
        return LibraryStep(self, dt)


LIBRARY_CONTROLLERS[ExportedQuadIOController.name] = ExportedQuadIOController


def _layout(directory: Path) -> dict:
    try:
        return json.loads((directory / "layout.json").read_text())
    except OSError:
        raise ConfigError(f"controller_library {directory}: not an exported library (no "
                          f"layout.json; run ioext export --out {directory})") from None
    except ValueError as exc:
        raise ConfigError(f"controller_library {directory}: bad layout.json ({exc})") from None


@lru_cache(maxsize=16)
def check_library(controller: ExportedQuadIOController) -> None:
    """Raise a one-line :class:`ConfigError` unless ``controller.library`` holds the export of
    this controller's outer loop (model, gains; any threshold)."""
    from ioext_pin.export.library import function_digest
    from ioext_pin.export.outer_loop import outer_loop

    directory = Path(controller.library)
    found = _layout(directory)
    law = outer_loop(controller.model.problem, controller.gains,
                     float(found.get("max_condition", 1e8)), controller.assignment_function())
    want = law.to_dict()
    platform = controller.model.platform.name
    for key in ("state", "desired", "references", "auxiliary"):
        if found.get(key) != want[key]:
            raise ConfigError(
                f"controller_library {directory}: built for another platform or sizes "
                f"({found.get('problem', '?')}: {len(found.get(key) or [])} {key} slots, the "
                f"model {platform} has {len(want[key])}): re-export it for this platform")
    for key in ("tracking_gains", "integral_gains"):
        if found.get(key) != want[key]:
            raise ConfigError(f"controller_library {directory}: exported with other "
                              f"{key.replace('_', ' ')} ({found.get(key)}) than the scenario's "
                              f"({want[key]}): re-export with the scenario's gains")
    if found.get("function_digest") != function_digest(law):
        raise ConfigError(f"controller_library {directory}: its law differs from the model "
                          f"{platform}'s outer loop (digest): re-export it for this platform "
                          f"(and the same --internal model as the scenario's internal_model)")


class LibraryStep:
    """One control step through the library (module docstring); a new step object resets the
    library's context (``ioext_init``)."""

    def __init__(self, controller: ExportedQuadIOController, dt: float) -> None:
        from ioext_pin.export.sil import LibraryController

        self.dt = float(dt)
        self.library = LibraryController(controller.library)
        self.library.reset()
        self.records = LawStep(controller, dt)
        self._pre, self._post = _library_io(controller)

    def __call__(self, t: float, x: np.ndarray, z: np.ndarray, delta: np.ndarray,
                 contact_force: np.ndarray) -> ControlOutputs:
        rec = self.records(t, x, z, delta, contact_force)
        sensed, yd = (np.asarray(v, float).ravel() for v in self._pre(t, x, contact_force))
        result = self.library.step(t, sensed, yd, self.dt)
        refs = result.refs + delta
        v1 = np.asarray(self._post(x, refs), float).ravel()
        return ControlOutputs(v1, result.u2, rec.u.copy(), rec.y.copy(), rec.yd.copy(), refs,
                              self.library.zeta)


@lru_cache(maxsize=16)
def _library_io(controller: ExportedQuadIOController) -> tuple[ca.Function, ca.Function]:
    """Compiled ``(t, x, fc) -> (x_sensed, yd)`` and ``(x, refs) -> v1`` around the library."""
    model = controller.model
    n = model.problem.n
    t, x, fc = ca.SX.sym("t"), ca.SX.sym("x", n), ca.SX.sym("contact_force", 3)
    yd, _ = controller.desired_slots_function()(t, x, fc, ca.SX(0, 1))
    sensed = model.sensed_state(x)
    pre = ca.Function("sil_inputs", [t, x, fc], [ca.densify(sensed), ca.densify(yd)])
    internal = controller.internal_function()
    refs = ca.SX.sym("refs", internal.size1_in(1))
    post = ca.Function("sil_internal", [x, refs],
                       [internal(sensed[:model.problem.system.n1], refs)])
    return compile_function(pre), compile_function(post)

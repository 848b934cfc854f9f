"""``ioext export --verify``: the exported library against the in-process law.

Open loop (:func:`verify_library`): for each scenario (default Scenario 1 and Scenario 2, Quad-IO)
the recorded states and desired
slots of a simulated run (:func:`~ioext_pin.export.vectors.scenario_replay`, probe steps where
Gamma is undefined inserted) are replayed open loop through both controllers from a reset: the
library through ctypes (:class:`~ioext_pin.export.sil.LibraryController`) and the outer-loop
Function in CasADi (:class:`~ioext_pin.export.controller.InProcessController`). Compared at every
step: the status, ``refs``, ``u2`` and the integral state after the step. A scenario passes when
every status agrees and every value agrees to ``tol`` relative to its vector
(``|c_i - p_i| <= tol max_j |p_j|`` per step and vector; default 1e-12, the criterion of the
library's own test: round-off noise around 0 is judged against the vector's size).

Closed loop (:func:`verify_closed_loop`): the simulator flies each scenario twice on its
step-by-step ``pinocchio`` back-end, same seed (noise, perturbations, mismatch as shipped):
with the in-process Quad-IO law and with the library in its place (software in the loop,
:mod:`ioext_pin.export.sim_controller`), both with the export's gains; the model and plant are
the export's
platform (the scenario's plant when the export is for the scenario's own platform: Scenario 2
keeps its tool). The state trajectories must agree to ``tol`` relative to the state vector at
each step (default 1e-9) and the runs end with the same status, which must be ``completed``
(or ``infeasible``, noted: the Scenario 2 wall push asks more of the auxiliary rotors than
they have): a closed loop that diverged, was stopped by a limit or met a singular Γ fails the
check (the library agrees with a law that cannot fly). The run's tracking error over its last
10 % is reported beside it (the exported law does control the loop). An aerial manipulator's
law flies :class:`~ioext_pin.sim.manipulator.ArmSimulation` instead, noise free, Scenario 1 only
(:mod:`ioext_pin.export.arm`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ioext_pin.errors import ConfigError
from ioext_pin.export.controller import InProcessController
from ioext_pin.export.outer_loop import OuterLoop
from ioext_pin.export.sil import LibraryController
from ioext_pin.export.vectors import ReferenceVectors, run_controller, scenario_replay, with_probes
from ioext_pin.sim.internal import InternalSpec
from ioext_pin.sim.status import COMPLETED, INFEASIBLE, status_kind

#: closed-loop statuses of a run that flew the scenario to its end (an infeasible run did: its
#: demanded thrust left a rotor's range, which the verdict line notes)
FLOWN = (COMPLETED, INFEASIBLE)

__all__ = ["Deviation", "compare_runs", "verify_library", "verify_closed_loop",
           "relative_deviations",
           "DEFAULT_SCENARIOS", "DEFAULT_TOL", "DEFAULT_CLOSED_LOOP_TOL"]

DEFAULT_SCENARIOS = ("scenario1", "scenario2")
DEFAULT_TOL = 1e-12
DEFAULT_CLOSED_LOOP_TOL = 1e-9


@dataclass(frozen=True)
class Deviation:
    """Library vs in-process over one replay.

    Attributes
    ----------
    scenario : name and provenance of the replay.
    steps : number of steps compared.
    error_steps : steps the in-process law flagged (probes).
    status_mismatches : steps whose status differs.
    max_abs, max_rel : largest absolute and relative deviation over refs, u2 and zeta.
    tol : relative tolerance of the verdict.
    kind : ``"open loop"`` (outputs compared) or ``"closed loop"`` (states compared).
    tracking_error : closed loop only: max ``|yd - y|`` over the last 10 % of the run.
    run_status : closed loop only: the status of the in-process run (the vocabulary of
        :mod:`ioext_pin.sim.status`); a run that diverged, was stopped by a limit or met a
        singular matrix fails the check (a library that agrees with a law that cannot fly the
        scenario is not verified); an infeasible run (the scenario asks more thrust than a rotor
        has) is noted in :attr:`verdict`.
    """

    scenario: str
    steps: int
    error_steps: int
    status_mismatches: int
    max_abs: float
    max_rel: float
    tol: float
    kind: str = "open loop"
    tracking_error: float | None = None
    run_status: str | None = None

    @property
    def passed(self) -> bool:
        return (self.status_mismatches == 0 and self.max_rel <= self.tol
                and not self._did_not_fly)

    @property
    def _did_not_fly(self) -> bool:
        return self.run_status is not None and status_kind(self.run_status) not in FLOWN

    @property
    def verdict(self) -> str:
        """``ok``, or why not: the closed-loop run's status when it did not fly the scenario,
        else ``FAILED`` (a deviation or a status mismatch); an infeasible run is noted."""
        if self._did_not_fly:
            return f"FAILED: the closed loop is {self.run_status}"
        if not self.passed:
            return "FAILED"
        if self.run_status is not None and status_kind(self.run_status) == INFEASIBLE:
            return f"ok (note: the scenario is {self.run_status})"
        return "ok"

    def to_dict(self) -> dict[str, object]:
        return {"scenario": self.scenario, "kind": self.kind, "steps": self.steps,
                "error_steps": self.error_steps, "status_mismatches": self.status_mismatches,
                "max_abs_deviation": self.max_abs, "max_rel_deviation": self.max_rel,
                "tolerance": self.tol, "tracking_error": self.tracking_error,
                "run_status": self.run_status, "passed": self.passed}


def relative_deviations(pairs: list[tuple[np.ndarray, np.ndarray]]) -> tuple[float, float]:
    """Largest ``|a - b|`` and largest ``|a_i - b_i| / max_j |b_j|`` per row (``(N, k)`` pairs:
    one vector per step; a zero row with a non-zero difference counts as relative deviation 1)."""
    max_abs = max_rel = 0.0
    for a, b in pairs:
        err = np.abs(a - b)
        scale = np.abs(b).max(axis=1, initial=0.0)[:, None]
        rel = np.divide(err, scale, out=np.where(err > 0.0, 1.0, 0.0), where=scale > 0.0)
        max_abs = max(max_abs, float(err.max(initial=0.0)))
        max_rel = max(max_rel, float(rel.max(initial=0.0)))
    return max_abs, max_rel


def compare_runs(scenario: str, got: ReferenceVectors, want: ReferenceVectors,
                 tol: float = DEFAULT_TOL) -> Deviation:
    """Deviation of ``got`` from ``want`` (relative to each step's ``refs``, ``u2`` and ``zeta``
    vectors, see the module docstring)."""
    max_abs, max_rel = relative_deviations([(got.refs, want.refs), (got.u2, want.u2),
                                    (got.zeta, want.zeta)])
    return Deviation(scenario, len(want.status), int(np.count_nonzero(want.status)),
                     int(np.count_nonzero(got.status != want.status)), max_abs, max_rel, tol)


def verify_library(law: OuterLoop, directory: str, scenarios: tuple[str, ...] = DEFAULT_SCENARIOS,
                   duration: float | None = None, tol: float = DEFAULT_TOL) -> list[Deviation]:
    """Replay each scenario through the library of ``directory`` and the in-process ``law``.

    ``duration`` (s) shortens every scenario (None: as shipped).
    """
    from ioext_pin.export.library import function_digest

    library = LibraryController(directory, function_digest(law))
    reference = InProcessController(law)
    out = []
    for name in scenarios:
        inputs = with_probes(law, scenario_replay(law, name, duration))
        out.append(compare_runs(inputs.source, run_controller(library, inputs),
                                run_controller(reference, inputs), tol))
    return out


def _sil_setup(law: OuterLoop, name: str, duration: float | None):
    """The scenario ``name`` on the export's platform (pinocchio back-end, Quad-IO)."""
    from ioext_pin.platforms.quadrotor import QuadrotorProblem
    from ioext_pin.sim import load_scenario
    from ioext_pin.sim.setup import resolve

    if not isinstance(law.problem, QuadrotorProblem):
        raise ConfigError(f"{law.problem.description}: the closed-loop check flies quadrotor "
                          "platforms only")
    setup = load_scenario(name, ["controller=quad-io", "backend=pinocchio"]
                          + ([f"duration={duration}"] if duration else []))
    platform = str(law.problem.platform.platform_file)
    if Path(platform).resolve() != setup.platform_path.resolve():
        setup = setup.replace(platform=platform, plant=platform)
    return resolve(setup)


def verify_closed_loop(law: OuterLoop, directory: str,
                       scenarios: tuple[str, ...] = DEFAULT_SCENARIOS,
                       duration: float | None = None,
                       tol: float = DEFAULT_CLOSED_LOOP_TOL,
                       internal: InternalSpec | None = None) -> list[Deviation]:
    """Fly each scenario in the simulator with the library and with the in-process law
    (module docstring); ``duration`` (s) shortens every scenario; ``internal``: the law was
    exported for this internal controller, which then also flies."""
    from ioext_pin.export.arm import is_arm_law, verify_arm_closed_loop
    from ioext_pin.export.sim_controller import ExportedQuadIOController
    from ioext_pin.sim import Simulator
    from ioext_pin.sim.controllers import QuadIOController

    if is_arm_law(law):
        return [verify_arm_closed_loop(law, directory, name, duration, tol) for name in scenarios]
    out = []
    for name in scenarios:
        setup = _sil_setup(law, name, duration).replace(internal=internal)
        model, plant = setup.model, setup.plant_parameters
        runs = []
        for controller in (QuadIOController(model, setup.reference, internal=internal,
                                            gains=law.gains, internal_model=internal),
                           ExportedQuadIOController(model, setup.reference, internal=internal,
                                                    gains=law.gains, internal_model=internal,
                                                    library=str(Path(directory).resolve()))):
            sim = Simulator(controller, plant, None, setup.dt, setup.substeps, "pinocchio")
            runs.append(sim.run(setup))
        want, got = runs
        steps = min(len(want.t), len(got.t))
        max_abs, max_rel = relative_deviations([(got.x[:steps], want.x[:steps])])
        tail = got.errors[int(0.9 * len(got.t)):, :len(law.problem.output_names)]
        out.append(Deviation(f"{setup.name}, {want.t_end:.3f} s, {want.status}", steps, 0,
                             int(want.status != got.status or len(want.t) != len(got.t)),
                             max_abs, max_rel, tol, "closed loop",
                             float(np.abs(tail).max(initial=0.0)), want.status))
    return out

"""``ioext export`` of an aerial manipulator: its replays and its closed-loop check.

The exported law of an aerial manipulator (:class:`~ioext_pin.platforms.manipulator_problem.
ManipulatorProblem`) takes the whole plant state: the base's (position and velocity of the point
its flight controller regulates, attitude, rates), then the actuated joints' positions and
velocities (``IOEXT_X_Q_<ALIAS>``, ``IOEXT_X_DQ_<ALIAS>``), then ``f3, df3``; its auxiliary
inputs ``u2`` are the joints' commands (``tau_<ALIAS>`` efforts or ``qr_<ALIAS>`` servo
references). The simulator that flies it is :class:`~ioext_pin.sim.manipulator.ArmSimulation`
(Pinocchio's multibody plant), so:

- :func:`arm_replay`: the states and desired slots of a noise-free Scenario 1 run
  (:data:`ARM_SETTINGS`, ``duration`` s, default :data:`ARM_DURATION`) of the platform;
- :func:`verify_arm_closed_loop`: the scenario flown twice from the same initial state, with
  the in-process law (the engine's compensator, the export's gains) and with the exported C
  library in its place (:class:`LibraryArmSimulation`); the state trajectories must agree to a
  relative tolerance at every step and the run must complete.

Scenario 2 (a wall) is not flown: the manipulator's simulation has no contact model.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ioext_pin.errors import ConfigError, SimulationError, SingularityError
from ioext_pin.export.controller import Status
from ioext_pin.export.outer_loop import OuterLoop
from ioext_pin.export.sil import LibraryController
from ioext_pin.platforms.manipulator_problem import ManipulatorProblem
from ioext_pin.sim.manipulator import ArmSimulation
from ioext_pin.sim.scenario import Scenario

if TYPE_CHECKING:
    from ioext_pin.export.verify import Deviation

__all__ = ["ARM_SETTINGS", "ARM_DURATION", "arm_scenario", "arm_replay",
           "LibraryArmSimulation", "verify_arm_closed_loop", "is_arm_law"]

#: Scenario 1's settings an aerial manipulator's simulation flies here: no noise and no
#: reference perturbation (not modelled: :func:`ioext_pin.sim.manipulator.unsupported_settings`)
#: and the step-by-step back-end, whose outer loop the library replaces
#: (:meth:`~ioext_pin.sim.manipulator.ArmSimulation.outer_loop`).
ARM_SETTINGS = ("noise=false", "ref_perturbation=false", "backend=pinocchio")
#: Default length (s) of an aerial manipulator's replays: the step-by-step back-end takes about
#: 1.5 ms per 1 ms step for Borinot, so not the scenario's 40 s.
ARM_DURATION = 4.0


def is_arm_law(law: OuterLoop) -> bool:
    """Whether ``law`` is an aerial manipulator's."""
    return isinstance(law.problem, ManipulatorProblem)


def arm_scenario(law: OuterLoop, scenario: str, duration: float | None) -> Scenario:
    """``scenario`` on the law's aerial manipulator, with :data:`ARM_SETTINGS`, ``duration``
    s (default :data:`ARM_DURATION`)."""
    from ioext_pin.sim.scenario import load_scenario

    problem = law.problem
    assert isinstance(problem, ManipulatorProblem)
    if law.gains.integral_indices:
        raise ConfigError(f"{problem.description}: integral action is not modelled by an aerial "
                          "manipulator's simulation (export without --integral / [integral])")
    return load_scenario(scenario, [
        f"platform={problem.manipulator.platform_file}", *ARM_SETTINGS,
        f"duration={duration or ARM_DURATION}"])


def _simulation(law: OuterLoop, scenario: Scenario) -> ArmSimulation:
    """The in-process closed loop with the export's gains."""
    problem = law.problem
    assert isinstance(problem, ManipulatorProblem)
    sim = ArmSimulation(scenario, problem)
    sim.gains = law.gains
    return sim


def arm_replay(law: OuterLoop, scenario: str, duration: float | None = None) -> tuple[
        np.ndarray, np.ndarray, np.ndarray, str, float]:
    """Fly ``scenario`` (:func:`arm_scenario`) with the in-process law; its times (s), states
    ``[z, f3, df3]`` (the law's layout), desired slots (the law's layout: output-major, orders
    ``0..r_i``), provenance text and step (s)."""
    from ioext_pin.sim.arm_reference import ArmReference

    setup = arm_scenario(law, scenario, duration)
    sim = _simulation(law, setup)
    run = sim.run(seed=setup.seed)
    if len(run.t) < 2:
        raise SimulationError(f"{scenario}: the run stopped at once ({run.status})")
    problem = sim.problem
    y0 = sim.plant.outputs(run.x[0, :sim.nz], problem.output_names)
    reference = ArmReference(setup.reference, setup.arm, problem.output_names, sim.rho, y0)
    slots = []
    for _ in run.t:                     # the slots the simulator read at each step
        slots.append(reference.slots())
        reference.advance(setup.dt)
    return (run.t.copy(), np.array(run.x), np.array(slots),
            f"{setup.name} ({problem.manipulator.name}), {run.t[-1]:.3f} s, {run.status}",
            setup.dt)


class LibraryArmSimulation(ArmSimulation):
    """:class:`ArmSimulation` with the exported C library as its outer loop: each step calls
    ``ioext_step`` (through :class:`LibraryController`) for the certified controller's
    reference slots and the joints' commands. The library gives no ``u1`` (its reference slots
    are what fly): the run's ``u`` records 0 there."""

    def __init__(self, scenario: Scenario, problem: ManipulatorProblem,
                 library: LibraryController) -> None:
        super().__init__(scenario, problem)
        self.library = library
        library.reset()

    def outer_loop(self, t: float, x: np.ndarray, yd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        result = self.library.step(t, x, yd, self.scenario.dt)
        if result.status != Status.OK:
            raise SingularityError(f"the exported library returned {result.status.name}")
        return np.r_[np.zeros(self.problem.p1), result.u2], result.refs


def verify_arm_closed_loop(law: OuterLoop, directory: str, scenario: str = "scenario1",
                           duration: float | None = None, tol: float = 1e-9) -> Deviation:
    """Fly ``scenario`` with the in-process law and with the library of ``directory`` (module
    docstring): the states compared at every step relative to the step's largest state entry
    (``tol``), the tracking error over the last 10 % and the in-process run's status reported
    (:class:`~ioext_pin.export.verify.Deviation`)."""
    from ioext_pin.export.library import function_digest
    from ioext_pin.export.verify import Deviation, relative_deviations

    setup = arm_scenario(law, scenario, duration)
    problem = law.problem
    assert isinstance(problem, ManipulatorProblem)
    want = _simulation(law, setup).run(seed=setup.seed)
    library = LibraryArmSimulation(setup, problem, LibraryController(directory,
                                                                     function_digest(law)))
    library.gains = law.gains
    got = library.run(seed=setup.seed)
    steps = min(len(want.t), len(got.t))
    max_abs, max_rel = relative_deviations([(got.x[:steps], want.x[:steps])])
    tail = got.errors[int(0.9 * len(got.t)):]
    return Deviation(f"{setup.name} ({problem.manipulator.name}), {want.t_end:.3f} s, "
                     f"{want.status}", steps, 0,
                     int(want.status != got.status or len(want.t) != len(got.t)), max_abs,
                     max_rel, tol, "closed loop", float(np.abs(tail).max(initial=0.0)),
                     want.status)

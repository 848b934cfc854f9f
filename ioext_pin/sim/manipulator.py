"""Closed-loop simulation of an aerial manipulator: Pinocchio's multibody plant, the certified
flight controller as a black box, the engine's compensator for the composite problem.

One step from ``t_k`` (step ``dt``), as for a rigid platform (:mod:`ioext_pin.sim.simulation`):

1. the outer loop reads the state ``x_k = [z, f3, df3]`` (``z``: the plant state of
   :mod:`ioext_pin.platforms.manipulator_problem`, joints included) and the desired slots of
   :class:`~ioext_pin.sim.arm_reference.ArmReference`: ``w`` from the tracking law
   (:func:`ioext_pin.engine.tracking.tracking_law`, the scenario's ``[gains]`` by output name),
   ``u = Gamma^-1 (w - l)`` (:meth:`~ioext_pin.engine.theorem.IOExtProblem.compensator`);
2. the reference assignment turns ``u1`` into the certified controller's reference slots and the
   controller (its own gains, unknown to the outer loop) returns ``v1 = [d2f3, tau]``;
3. the true plant (:class:`~ioext_pin.platforms.manipulator_plant.ManipulatorPlant`: ``pin.crba``
   and ``pin.nonLinearEffects`` on the platform's multibody model, servo joints prescribed) is
   integrated over ``[t_k, t_k + dt]`` with classical RK4 (``substeps`` steps), ``v1`` and the
   joint commands ``u2`` held; ``f3`` integrates ``d2f3`` twice.

Back-ends (the scenario's ``backend``):

- ``"compiled"`` (the default): the whole loop, with the CasADi multibody ABA of the problem as
  the plant, compiled and folded over blocks of steps (:mod:`ioext_pin.sim.manipulator_kernel`);
  the desired slots of every step computed at once (:meth:`ArmReference.table`); a 40 s run of
  Borinot takes ~0.2 s (``analysis/bench/bench_manipulator.py``);
- ``"pinocchio"``: the reference, this loop in Python step by step with Pinocchio's plant
  (``--set backend=pinocchio``), ~1 ms per step. The tests compare both to 1e-9 relative.

Not modelled here (refused with one line): noise, reference perturbations, mismatch, a wall,
``[realism]``, integral action, another flying internal controller or plant, an exported
library, the plain Quad (``controller = "quad"``), joint integrators and auxiliary rotors.
The run is judged by :class:`~ioext_pin.sim.status.StatusChecker` (the one status vocabulary;
``Gamma``'s condition number: :class:`GammaCondition` stepped, the compiled batch kernel of
:mod:`ioext_pin.gamma.batch` compiled), stopped when a joint leaves its position limits
(``stopped by the joint limits at t = ... s: q_ALIAS = ... outside [lo, hi]``: the arm cannot
go there, and the bundled limits keep the elbows off their stretched singularity), and, when it
completed, judged for feasibility as a rigid platform's rotors are
(:func:`~ioext_pin.sim.status.feasibility_status`, the same tolerances): the legacy rotors'
thrusts (through the vehicle's mixer about the base origin) and each joint's torque against
``[-effort, effort]`` (``infeasible: joint j1 demanded ... N m``;
:mod:`ioext_pin.platforms.joint_torques`; the rows are ``config["joint_torques"]``): a
torque-actuated joint's demanded torque, a servo's inverse-dynamics torque (what its motor must
give to realise the joint motion: ``problem.joint_torques_fn`` in the compiled loop,
:meth:`ManipulatorPlant.joint_torques`, ``pin.rnea``, stepped).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ioext_pin.engine.tracking import tracking_law
from ioext_pin.errors import ConfigError, SingularityError
from ioext_pin.gamma.batch import batch_kernel
from ioext_pin.platforms.joint_torques import joint_unit
from ioext_pin.platforms.manipulator import Manipulator, load_manipulator
from ioext_pin.platforms.manipulator_plant import ManipulatorPlant
from ioext_pin.platforms.manipulator_problem import ManipulatorProblem
from ioext_pin.sim.arm_reference import ArmReference
from ioext_pin.sim.manipulator_kernel import ArmFolds
from ioext_pin.sim.result import RecordLayout, SimResult, actuator_usage
from ioext_pin.sim.scenario import Scenario
from ioext_pin.sim.status import (
    SINGULAR,
    STOPPED,
    MatrixMetric,
    StatusChecker,
    feasibility_status,
)

__all__ = ["ArmSimulation", "simulate_manipulator", "GammaCondition", "unsupported_settings",
           "SteppedBlocks"]

#: samples checked together by the status checker (the stepped back-end)
_BLOCK = 250


class SteppedBlocks:
    """A stepped run's rows handed to the status checker every :data:`_BLOCK` steps, and the
    progress reported at each block's end (run time, s)."""

    def __init__(self, checker: StatusChecker, xs: np.ndarray, recs: np.ndarray,
                 progress: Callable[[float], None] | None) -> None:
        self.checker, self.xs, self.recs, self.progress = checker, xs, recs, progress
        self.start = 0

    def stepped(self, k: int) -> bool:
        """Step ``k`` is done (rows ``0..k`` filled): at a block's end, check the block; True
        when the checker stops the run."""
        if (k + 1) % _BLOCK:
            return False
        if self.checker(self.xs[self.start:k + 1], self.recs[self.start:k + 1], self.start):
            return True
        self.start = k + 1
        if self.progress is not None:
            self.progress(float(self.checker.times[k + 1]))
        return False

    def finish(self, end: int) -> None:
        """The run ended at row ``end`` (exclusive): check the rows since the last block."""
        if self.checker.bad is None and end > self.start:
            self.checker(self.xs[self.start:end], self.recs[self.start:end], self.start)
#: a stop the status checker does not see: (sample, status), or None
_Stop = tuple[int, str] | None


class GammaCondition:
    """``metric(X, "cond")``: the condition number of the problem's Γ at each state (NumPy
    SVD; +inf where Γ is not finite), what :class:`StatusChecker` reads."""

    def __init__(self, problem: ManipulatorProblem) -> None:
        self.problem = problem

    def metric(self, X: np.ndarray, name: str) -> np.ndarray:
        if name != "cond":
            raise ValueError(f"GammaCondition gives 'cond', not {name!r}")
        out = np.full(len(X), np.inf)
        for i, x in enumerate(X):
            if np.all(np.isfinite(x)):
                G = self.problem.Gamma(x)
                if np.all(np.isfinite(G)):
                    s = np.linalg.svd(G, compute_uv=False)
                    out[i] = s[0] / s[-1] if s[-1] > 0 else np.inf
        return out


def unsupported_settings(scenario: Scenario, manip: Manipulator) -> list[str]:
    """The scenario's settings this simulation does not model (module docstring), as
    ``key = value`` texts; empty when the run can go."""
    bad = [f"{k} = {getattr(scenario, k)!r}" for k in
           ("noise", "ref_perturbation", "integral", "saturation") if getattr(scenario, k)]
    bad += [f"{k} = {getattr(scenario, k):g}" for k in ("mass_mismatch", "inertia_mismatch")
            if getattr(scenario, k)]
    if scenario.controller != "quad-io":
        bad.append(f"controller = {scenario.controller!r} (only quad-io)")
    if scenario.wall is not None:
        bad.append("[wall]")
    if scenario.realism.active:
        bad.append("[realism]")
    if scenario.internal is not None or scenario.internal_model is not None:
        bad.append("internal / internal_model")
    if scenario.controller_library:
        bad.append("controller_library")
    if scenario.plant and scenario.plant_path != scenario.platform_path:
        bad.append("plant (the plant is the platform's multibody model)")
    if any(j.integrators for j in manip.joints):
        bad.append("[[joints]] integrators")
    if manip.vehicle.auxiliary_rotors:
        bad.append("auxiliary rotors")
    return bad


class ArmSimulation:
    """One aerial manipulator's closed loop (module docstring); :meth:`run` flies it."""

    def __init__(self, scenario: Scenario, problem: ManipulatorProblem | None = None) -> None:
        manip = problem.manipulator if problem is not None else load_manipulator(
            scenario.platform_path)
        bad = unsupported_settings(scenario, manip)
        if bad:
            raise ConfigError(f"{manip.name}: an aerial manipulator's simulation does not model "
                              f"{', '.join(bad)} (set them off)")
        self.scenario = scenario
        self.problem = problem if problem is not None else ManipulatorProblem(manip)
        self.manip = manip
        self.plant = ManipulatorPlant(manip)
        self.rho = self.problem.defined_relative_degree()
        self.gains = scenario.gains.tracking(self.problem.output_names, self.rho)
        self.controller = self.problem.internal_controller
        self.mixer = manip.vehicle.mixer(np.zeros(3))
        self.nz = self.problem.system.n1 - 2
        names = self.problem.state_names
        self._joint_columns = [names.index(f"q_{j.alias}") for j in manip.joints]
        self._joint_lower = np.array([j.lower for j in manip.joints])
        self._joint_upper = np.array([j.upper for j in manip.joints])

    def initial_state(self) -> np.ndarray:
        """``[z, f3, df3]`` at ``t = 0``: the scenario's ``[initial]`` position, velocity,
        attitude and rates of the point the flight controller regulates, the arm at home at
        rest, ``f3`` at the weight."""
        problem = self.problem
        x = self.scenario.initial.state(float(self.manip.vehicle.weight), problem.state_names)
        for j in self.manip.joints:
            x[problem.state_names.index(f"q_{j.alias}")] = j.home
        return x

    def derivative(self, x: np.ndarray, v1: np.ndarray, u2: np.ndarray) -> np.ndarray:
        """``x'`` with the certified controller's ``v1`` and the joint commands ``u2`` held."""
        nz = self.nz
        c1 = np.array(v1, dtype=float)  # [f3, tau]: the thrust from the state
        c1[0] = x[nz]
        zdot = self.plant.derivative(x[:nz], c1, u2)
        return np.concatenate([zdot, x[nz + 1:nz + 2], v1[0:1]])

    def outer_loop(self, t: float, x: np.ndarray, yd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The stepped loop's outer loop at time ``t`` (s), state ``x`` and desired slots
        ``yd``: the compensator's inputs ``u = Gamma^-1 (w - l)`` (``u[p1:]`` drive the joints)
        and the certified controller's reference slots. Raises :class:`SingularityError`. (A
        subclass may put another implementation of the same law here: ``ioext export
        --verify``.)"""
        problem = self.problem
        w = tracking_law(self.gains, yd, problem.output_derivatives(x))
        u = problem.compensator(x, w)
        return u, problem.reference_assignment(x, u[:problem.p1])

    def joints_outside(self, x: np.ndarray) -> np.ndarray:
        """(N,) True at the states ``x`` (N, n) where a joint is beyond its position limits
        (the platform file's, within the URDF's)."""
        q = x[:, self._joint_columns]
        return np.any((q < self._joint_lower) | (q > self._joint_upper), axis=1)

    def joint_stop(self, k: int, x: np.ndarray, times: np.ndarray) -> tuple[int, str]:
        """The stop at sample ``k`` (state ``x``) for the first joint beyond its limits:
        ``stopped by the joint limits at t = ... s: q_ALIAS = v outside [lower, upper]``."""
        for j, column in zip(self.manip.joints, self._joint_columns):
            q = x[column]
            if not j.lower <= q <= j.upper:
                return k, (f"{STOPPED} by the joint limits at t = {times[k]:.3f} s: "
                           f"q_{j.alias} = {q:.4g} outside [{j.lower:.4g}, {j.upper:.4g}] "
                           "(platform file)")
        raise AssertionError("no joint outside its limits")

    def _step(self, x: np.ndarray, v1: np.ndarray, u2: np.ndarray, dt: float,
              substeps: int) -> np.ndarray:
        """``x(t + dt)``: classical RK4, ``substeps`` steps, the commands held."""
        h = dt / substeps
        for _ in range(substeps):
            k1 = self.derivative(x, v1, u2)
            k2 = self.derivative(x + h / 2 * k1, v1, u2)
            k3 = self.derivative(x + h / 2 * k2, v1, u2)
            k4 = self.derivative(x + h * k3, v1, u2)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x

    def run(self, seed: int | None = None,
            progress: Callable[[float], None] | None = None) -> SimResult:
        """Fly the scenario with the scenario's ``backend`` (module docstring);
        ``progress(t)`` is called every block of samples."""
        scenario, problem, nz = self.scenario, self.problem, self.nz
        dt, steps = scenario.dt, scenario.steps
        x = self.initial_state()
        y0 = self.plant.outputs(x[:nz], problem.output_names)
        ref = ArmReference(scenario.reference, scenario.arm, problem.output_names, self.rho, y0)
        n_refs = problem.system.internal_controller_fn.size1_in(1)
        layout = RecordLayout(p=problem.p, m=problem.m, k=0, r=len(self.mixer), v=4, s=n_refs,
                              j=len(self.manip.joints))
        times = np.arange(steps + 1) * dt
        xs = np.full((steps + 2, problem.n), np.nan)   # one more: the compiled fold's last
        recs = np.full((steps + 1, layout.width), np.nan)
        xs[0] = x
        compiled = scenario.backend == "compiled"
        evaluator: MatrixMetric = (batch_kernel(problem.Gamma_fn) if compiled
                                   else GammaCondition(problem))
        checker = StatusChecker(scenario.limits, times, evaluator, "Gamma", layout,
                                problem.output_names, problem.state_names)
        run = self._run_compiled if compiled else self._run_stepped
        end, stop = run(ref, xs, recs, layout, checker, progress)
        if checker.bad is None and stop is not None:
            checker.mark(*stop)
        n = checker.bad if checker.bad is not None else end
        return self._result(checker.status, times[:n], xs[:n], recs[:n], layout, seed)

    def _run_compiled(self, ref: ArmReference, xs: np.ndarray, recs: np.ndarray,
                      layout: RecordLayout, checker: StatusChecker,
                      progress: Callable[[float], None] | None) -> tuple[int, _Stop]:
        """The compiled loop (:mod:`ioext_pin.sim.manipulator_kernel`): ``(end, stop)``, the
        samples flown and a stop the checker does not see (the joint limits)."""
        scenario = self.scenario
        steps = scenario.steps
        times = checker.times
        folds = ArmFolds(self.problem, self.gains, scenario.dt, scenario.substeps,
                         layout.width)
        yd = ref.table(steps, scenario.dt)
        outcome: list[tuple[int, _Stop]] = [(steps + 1, None)]

        def check(x: np.ndarray, r: np.ndarray, offset: int) -> bool:
            outside = self.joints_outside(x)
            k = int(np.argmax(outside)) if outside.any() else len(x)
            if k and checker(x[:k], r[:k], offset):
                return True
            if k < len(x):
                outcome[0] = (offset + k, self.joint_stop(offset + k, x[k], times))
                return True
            if progress is not None:
                progress(float(times[min(offset + len(x), steps)]))
            return False

        folds.run(xs, recs, times, yd, check)
        return outcome[0]

    def _run_stepped(self, ref: ArmReference, xs: np.ndarray, recs: np.ndarray,
                     layout: RecordLayout, checker: StatusChecker,
                     progress: Callable[[float], None] | None) -> tuple[int, _Stop]:
        """The reference loop, step by step in Python on Pinocchio's plant: ``(end, stop)``
        as :meth:`_run_compiled`."""
        scenario, problem, nz = self.scenario, self.problem, self.nz
        dt, steps, sub = scenario.dt, scenario.steps, scenario.substeps
        sl = layout.slices
        times = checker.times
        fid = self.manip.model.getFrameId(self.manip.end_effector)
        first = np.r_[0, np.cumsum(np.array(self.rho) + 1)][:-1]     # order-0 slots of yd
        stop: _Stop = None                       # a bad sample the checker does not see
        blocks = SteppedBlocks(checker, xs, recs, progress)
        end = steps + 1
        x = xs[0].copy()
        for k in range(steps + 1):
            xs[k] = x
            if not np.all(np.isfinite(x)):
                end = k + 1                      # the checker names it: diverged
                break
            if self.joints_outside(x[None])[0]:
                stop, end = self.joint_stop(k, x, times), k
                break
            try:
                yd = ref.slots()
                u, refs = self.outer_loop(float(times[k]), x, yd)
                v1 = self.controller(x[:problem.system.n1], refs)
            except SingularityError as exc:
                stop, end = (k, f"{SINGULAR} at t = {times[k]:.3f} s: {exc}"), k
                break
            row = recs[k]
            row[sl["y"]] = self.plant.outputs(x[:nz], problem.output_names)
            row[sl["yd"]] = yd[first]
            row[sl["u"]] = u
            row[sl["contact_force"]] = 0.0
            row[sl["tip_position"]] = self.plant.data.oMf[fid].translation
            c1 = np.concatenate([x[nz:nz + 1], v1[1:4]])       # [f3, tau] applied
            row[sl["rotor_thrust"]] = self.mixer @ c1
            row[sl["v1"]] = v1
            row[sl["refs"]] = refs
            row[sl["joint_torque"]] = self.plant.joint_torques(x[:nz], c1, u[problem.p1:])
            if k == steps:
                break
            x = self._step(x, v1, u[problem.p1:], dt, sub)
            ref.advance(dt)
            if blocks.stepped(k):
                break
        blocks.finish(end)
        return end, stop

    def _result(self, status: str, times: np.ndarray, xs: np.ndarray, recs: np.ndarray,
                layout: RecordLayout, seed: int | None) -> SimResult:
        """The run's :class:`SimResult`; a completed run judged for the rotors' thrusts and
        the torque joints' efforts (:func:`~ioext_pin.sim.status.feasibility_status`)."""
        scenario, problem = self.scenario, self.problem
        sl = layout.slices
        limits = self.manip.vehicle.legacy_rotors
        rotor_limits = np.array([[r.thrust_min, r.thrust_max] for r in limits])
        rotor_names = tuple(r.name for r in limits)
        joints = self.joint_usage(recs[:, sl["u"]], recs[:, sl["joint_torque"]])
        usage: list[dict[str, Any]] | None = None
        if status == "completed":
            usage = actuator_usage(recs[:, sl["rotor_thrust"]], rotor_limits, rotor_names)
            status = feasibility_status(usage + joints, scenario.limits) or status
        config = {"scenario": scenario.name, "controller": "quad-io", "seed": seed,
                  "platform": str(scenario.platform_path), "backend": scenario.backend,
                  "dt": scenario.dt, "substeps": scenario.substeps,
                  "duration": scenario.duration,
                  "input_names": list(problem.input_names), "manipulator": True,
                  "end_effector": self.manip.end_effector,
                  "relative_degree": list(self.rho), "arm": {
                      "line": list(scenario.arm.line), "line_start": scenario.arm.line_start,
                      "line_duration": scenario.arm.line_duration,
                      "follow_base": scenario.arm.follow_base},
                  "joint_torques": joints}
        return SimResult(t=times, x=xs, y=recs[:, sl["y"]], yd=recs[:, sl["yd"]],
                         u=recs[:, sl["u"]], contact_force=recs[:, sl["contact_force"]],
                         tip_position=recs[:, sl["tip_position"]],
                         aux_thrust=np.zeros((len(times), 0)),
                         rotor_thrust=recs[:, sl["rotor_thrust"]], status=status,
                         state_names=problem.state_names, output_names=problem.output_names,
                         rotor_names=rotor_names, rotor_limits=rotor_limits, config=config,
                         v1=recs[:, sl["v1"]], internal_reference=recs[:, sl["refs"]],
                         usage=usage)

    def joint_usage(self, u: np.ndarray, torques: np.ndarray) -> list[dict[str, Any]]:
        """Per joint, the rows of :func:`~ioext_pin.sim.result.actuator_usage` of the torque it
        gave (N m or N) against ``[-effort, effort]``: a torque joint's demanded torque (its
        column of the inputs ``u``), a servo's inverse-dynamics torque (its column of
        ``torques``, the recorded joint torques); marked ``kind = "joint"`` with their
        ``unit``."""
        joints = self.manip.joints
        given = np.column_stack([u[:, self.problem.p1 + k] if j.actuator == "torque"
                                 else torques[:, k] for k, j in enumerate(joints)]
                                ).reshape(len(u), len(joints))
        limits = np.array([[-j.effort, j.effort] for j in joints]).reshape(-1, 2)
        rows = actuator_usage(given, limits, tuple(j.alias for j in joints))
        return [row | {"kind": "joint", "unit": joint_unit(j)}
                for row, j in zip(rows, joints)]


def simulate_manipulator(scenario: Scenario, *, seed: int | None = None,
                         progress: Callable[[float], None] | None = None) -> SimResult:
    """Fly ``scenario`` on its aerial manipulator (:class:`ArmSimulation`)."""
    return ArmSimulation(scenario).run(seed=scenario.seed if seed is None else seed,
                                       progress=progress)

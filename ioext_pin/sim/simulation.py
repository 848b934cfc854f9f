"""Fixed-step closed-loop simulation: RK4 on the true plant, the controller held over each step.

One step from ``t_k`` (step ``dt``):

1. the sensors read the state ``x_k`` and the contact force ``F_c(x_k)``;
2. the controller (:class:`~ioext_pin.sim.controllers.Controller`, built from the scenario's
   model platform) returns the internal controller's command ``v1`` and the auxiliary command
   ``u2`` (plus records);
3. the plant (the scenario's ``plant`` platform with the mismatch applied) is integrated over
   ``[t_k, t_k + dt]`` with classical RK4, ``v1``, ``u2`` and the actuation noise ``n_k`` held
   constant; the outer loop's integral state is advanced by ``dt * zeta_dot_k`` (forward
   Euler, the discrete-time controller).

Randomness comes from one ``numpy`` Generator seeded by the run's seed, drawn in this order:
the inertia-mismatch direction (a symmetric 3x3 matrix of unit spectral norm), the actuation
noise sequence (per channel ``q`` of :meth:`~ioext_pin.sim.noise.ActuationNoise.channel_q`),
the reference perturbations; the estimator's measurement noise of ``[realism]`` comes from its
own generator (``default_rng([seed, 1])``). The same arrays feed both back-ends. With an active
``[realism]`` (:mod:`ioext_pin.sim.realism`) a run's state rows carry the motors, the delay line
and the estimate after ``[x, zeta]`` (:func:`~ioext_pin.sim.fold.extra_states`; the result's
``x`` is the chart's states alone).

The objects (Crocoddyl's model/data split): a :class:`Simulator` is what does not change from
run to run of a study -- the controller, the plant's structure, the wall, ``dt`` and the
back-end, hence the compiled folds (:mod:`ioext_pin.sim.fold`, built once per distinct value) --
and :meth:`Simulator.run` flies one scenario (mismatch, noise, seed, initial state, limits,
duration) with the input buffers of a :class:`Workspace`. Back-ends: ``"compiled"``
(default) and ``"pinocchio"`` (the same loop in Python with ``pinocchio.aba``, the reference).
Every block is checked by :class:`~ioext_pin.sim.status.StatusChecker` before the next one;
a completed run is then judged for thrust feasibility
(:func:`~ioext_pin.sim.status.feasibility_status`).
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from functools import lru_cache, partial
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ioext_pin.codegen import announce_compiles
from ioext_pin.errors import ConfigError
from ioext_pin.gamma.batch import BATCH_COMPILE_SECONDS
from ioext_pin.platforms.model import Platform
from ioext_pin.sim.contact import Wall
from ioext_pin.sim.controllers import (
    CONTROLLERS,
    LIBRARY_CONTROLLERS,
    Controller,
    QuadController,
    QuadIOController,
)
from ioext_pin.sim.fold import (
    CHUNK,
    FoldKey,
    Folds,
    InputPipeline,
    compiled_folds,
    extra_states,
    keep_block,
    measurement_channels,
)
from ioext_pin.sim.model import Model, platform_record
from ioext_pin.sim.noise import noise_channels
from ioext_pin.sim.plant import (
    PinocchioPlant,
    PlantKey,
    PlantParameters,
    actuator_command,
    auxiliary_names,
    trim_thrusts,
)
from ioext_pin.sim.px4_outer import QuadIOPx4Controller
from ioext_pin.sim.realism import ESTIMATED_STATES, MEASUREMENT_SEED_TAG, PlantDynamics
from ioext_pin.sim.result import RecordLayout, RunFileStream, SimResult, actuator_usage
from ioext_pin.sim.scenario import BACKENDS, CONTROLLER_NAMES, Scenario
from ioext_pin.sim.setup import Setup, as_setup
from ioext_pin.sim.status import StatusChecker, feasibility_status, start_decoupling_evaluator
from ioext_pin.sim.stepping import StepStopped, compiled_law

if TYPE_CHECKING:
    from ioext_pin.sim.run_figure import RunFigureStream

__all__ = ["simulate", "run_scenario", "Simulator", "prepare_simulators", "Workspace",
           "build_controller",
           "true_platform", "random_symmetric_direction"]


def random_symmetric_direction(rng: np.random.Generator) -> np.ndarray:
    """A random symmetric 3x3 matrix with spectral norm 1 (inertia-mismatch direction)."""
    a = rng.normal(size=(3, 3))
    a = 0.5 * (a + a.T)
    return a / np.linalg.norm(a, 2)


def true_platform(setup: Setup, rng: np.random.Generator) -> tuple[Platform, np.ndarray]:
    """The true plant's platform with the scenario's mismatch applied, and ``delta_J`` used.

    Draws the inertia-mismatch direction from ``rng`` (always, so the later streams do not depend
    on whether inertia mismatch is on).
    """
    scenario = setup.scenario
    direction = random_symmetric_direction(rng)
    delta_J = scenario.inertia_mismatch * direction
    platform = setup.plant
    if scenario.mass_mismatch or scenario.inertia_mismatch:
        platform = platform.with_mismatch(scenario.mass_mismatch, delta_J)
    return platform, delta_J


def _tool_tip(setup: Setup, model: Model) -> tuple[tuple[float, float, float] | None, str]:
    """The tool tip the force task's law uses, about the model's CoM, and where it comes from:
    the model platform's tool when it has one, else the plant's (the tool is mounted on the
    plant and its placement measured; the bundled Scenario 2 flies the tool-less ``quad_io``
    model on the ``quad_io_tool`` plant)."""
    if not setup.reference.needs_wall:
        return None, "none"
    source, tip = "model", model.platform.tip
    if tip is None:
        source, tip = "plant", setup.plant.tip
    if tip is None:
        raise ConfigError(f"{model.platform.name}: the force task needs a platform with a tool "
                          f"tip (model or plant)")
    x, y, z = (float(v) for v in model.about_com(tip))
    return (x, y, z), source


def build_controller(name: str, setup: Setup | Scenario) -> Controller:
    """The controller ``name`` (``"quad"``, ``"quad-io"`` or ``"quad-io-px4"``) of ``setup``,
    built from its model (:class:`~ioext_pin.sim.model.Model`; a scenario is resolved first)."""
    if name not in CONTROLLER_NAMES:
        raise ConfigError(f"controller must be quad, quad-io or quad-io-px4, got {name!r}")
    setup = as_setup(setup)
    scenario, model = setup.scenario, setup.model
    problem = model.problem
    tip, _ = _tool_tip(setup, model)
    wall = scenario.wall if scenario.reference.needs_wall else None
    vz = problem.output_names.index("vz")
    primary = problem.output_names[:len(problem.rho1)]
    internal = scenario.internal
    if internal is not None:
        internal = internal.with_outer_gains(
            [scenario.gains.row(n, int(r), "internal (outer reading)")
             for n, r in zip(primary, problem.rho1)])
    force_sensor = scenario.force_task.force_sensor or not scenario.reference.needs_wall
    rho = problem.defined_relative_degree()
    if name == QuadIOPx4Controller.name:
        return QuadIOPx4Controller(model, scenario.reference, wall, tip, internal=internal,
                                   force_sensor=force_sensor, settings=scenario.px4_outer)
    if CONTROLLERS[name] is QuadController:
        L2 = scenario.gains.row("vz", rho[vz])[-1]
        return QuadController(model, scenario.reference, wall, tip, thrust_reference_gain=L2,
                              internal=internal, force_sensor=force_sensor)
    gains = scenario.gains.tracking(problem.output_names, rho,
                                    integral=scenario.integral_names(problem.output_names))
    if scenario.controller_library:
        if internal is not None and internal.px4 is not None:
            raise ConfigError("controller_library flies the exported outer loop over the "
                              "certified class; with [internal] kind = \"px4\" it is not "
                              "supported (PX4's offboard export is issue 29 item 5)")
        if name not in LIBRARY_CONTROLLERS:
            raise ConfigError("controller_library: the exported-library controller is not "
                              "loaded (load the scenario with ioext_pin.studies.setup)")
        return LIBRARY_CONTROLLERS[name](model, scenario.reference, wall, tip, gains=gains,
                                        internal_model=scenario.internal_model,
                                        library=str(setup.library), internal=internal,
                                        force_sensor=force_sensor)
    return QuadIOController(model, scenario.reference, wall, tip, gains=gains,
                            internal_model=scenario.internal_model, internal=internal,
                            force_sensor=force_sensor)


@dataclass(frozen=True)
class _LoopKey:
    """What a :class:`Simulator` is built from (values): controller, plant structure, wall,
    ``dt``, substeps, back-end."""

    controller: Controller
    plant: PlantKey
    wall: Wall | None
    dt: float
    substeps: int
    backend: str
    dynamics: PlantDynamics | None = None


def _dynamics(scenario: Scenario) -> PlantDynamics | None:
    """The scenario's truer plant, or None when every addition is off (the paper's plant)."""
    return scenario.realism if scenario.realism.active else None


class Workspace:
    """The input buffers of a run (the "data" of the model/data split): actuation noise and
    reference perturbations, rewritten by every run. A caller flying many runs in sequence may
    keep one and pass it to :meth:`Simulator.run` (a fresh multi-megabyte array costs a page
    fault per page on first touch); results never share its memory.

    Attributes
    ----------
    noise : (steps, channels) actuation noise. delta : (steps, slots) reference perturbations.
    """

    def __init__(self, steps: int = 0, n_noise: int = 6, n_slots: int = 15) -> None:
        self.noise = np.zeros((steps, n_noise))
        self.delta = np.zeros((steps, n_slots))

    def reserve(self, steps: int, n_noise: int, n_slots: int) -> None:
        """Make the buffers ``(steps, n_noise)`` and ``(steps, n_slots)`` (kept when they are)."""
        if self.noise.shape != (steps, n_noise):
            self.noise = np.zeros((steps, n_noise))
        if self.delta.shape != (steps, n_slots):
            self.delta = np.zeros((steps, n_slots))


class Simulator:
    """A closed loop ready to fly: controller, plant structure, wall, step and back-end (the
    "model" of the model/data split), with a :class:`Workspace` of its own (the "data") that a
    run uses when no other run holds it (a lock: one simulator may serve several threads, a run
    that finds the workspace busy gets fresh buffers). Results never share its memory.

    Parameters
    ----------
    controller : the controller (its model platform fixes the state layout).
    plant : the true plant's parameters without mismatch (its structure is what compiles;
        mass and inertia are run inputs).
    wall : the contact wall or None. dt : control step (s). substeps : RK4 steps per control
        step. backend : ``"compiled"`` or ``"pinocchio"``. dynamics : the truer plant
        (:mod:`ioext_pin.sim.realism`) or None.
    """

    def __init__(self, controller: Controller, plant: PlantParameters, wall: Wall | None,
                 dt: float, substeps: int, backend: str = "compiled",
                 dynamics: PlantDynamics | None = None) -> None:
        if backend not in BACKENDS:
            raise ConfigError(f"backend must be compiled or pinocchio, got {backend!r}")
        if backend == "compiled" and controller.step_by_step:
            raise ConfigError(f"{type(controller).__name__} runs step by step: use the "
                              f"pinocchio back-end")
        problem = controller.model.problem
        if plant.state_names != problem.state_names:
            raise ConfigError(
                f"the plant ({plant.n_aux} auxiliary rotors, states "
                f"{', '.join(plant.state_names)}) "
                f"does not match the model {controller.model.platform.name} (states "
                f"{', '.join(problem.state_names)})")
        self.controller, self.plant, self.wall = controller, plant, wall
        self.dt, self.substeps, self.backend = float(dt), int(substeps), backend
        self.dynamics = dynamics if dynamics is not None and dynamics.active else None
        self.n_extra = extra_states(plant, self.dynamics, self.dt)
        self.law = controller.law()
        self.layout = RecordLayout(p=problem.p, m=len(problem.input_names), k=plant.n_aux,
                                   r=len(plant.rotor_names), v=self.law.function.nnz_out(0),
                                   s=self.law.n_slots)
        # the kernels compiled at once: the decoupling matrix's by a helper thread while the
        # folds (or the law) compile, one notice for all of them
        evaluator = start_decoupling_evaluator(controller)
        others = [] if evaluator.label is None else [(evaluator.label, BATCH_COMPILE_SECONDS)]
        self.workspace = Workspace()
        self._workspace_free = threading.Lock()
        if backend == "compiled":
            Folds(controller, plant, wall, self.dt, self.substeps, self.layout.width,
                  self.dynamics, others)                                        # compile
        else:
            announce_compiles(others)
            compiled_law(controller)                                            # compile
        self.evaluator = evaluator.finish()

    @classmethod
    def for_scenario(cls, setup: Setup | Scenario, controller: str,
                     backend: str | None = None) -> Simulator:
        """The simulator of ``setup`` for ``controller`` (built once per distinct value)."""
        return _simulator(_loop_key(as_setup(setup), controller, backend))

    def run(self, setup: Setup | Scenario, *, seed: int | None = None,
            workspace: Workspace | None = None, background: bool = True,
            run_file: str | Path | None = None,
            figure: RunFigureStream | None = None) -> SimResult:
        """Fly ``setup`` (a scenario is resolved first; its mismatch, noise, perturbations, initial
        state, limits and
        duration; its dt, substeps, wall and structure must be this simulator's) once, with the
        input buffers of ``workspace`` (default: the simulator's own when no other run holds
        them, else fresh ones). ``background``: finish the inputs in a helper thread while the
        compiled fold runs (:class:`~ioext_pin.sim.fold.InputPipeline`; the same numbers).
        ``run_file``: also write the run file (:meth:`SimResult.save`, uncompressed) to this new
        path; the compiled back-end streams it block by block while it runs
        (:class:`~ioext_pin.sim.result.RunFileStream`) and the result's arrays then map it.
        ``figure``: gathers the saved run figure's lines block by block as the run proceeds
        (:class:`~ioext_pin.sim.run_figure.RunFigureStream`; pass it to
        :func:`~ioext_pin.sim.run_figure.plot_run`).

        Returns
        -------
        SimResult with ``t`` the sample times ``0, dt, ..., T`` (s), truncated at the first bad
        sample.
        """
        setup = as_setup(setup)
        if workspace is None and self._workspace_free.acquire(blocking=False):
            try:                                 # the simulator's own buffers, when free
                return self.run(setup, seed=seed, workspace=self.workspace,
                                background=background, run_file=run_file, figure=figure)
            finally:
                self._workspace_free.release()
        scenario = setup.scenario
        if (scenario.dt, scenario.substeps) != (self.dt, self.substeps):
            raise ConfigError("the scenario's dt/substeps differ from the simulator's")
        seed = scenario.seed if seed is None else int(seed)
        rng = np.random.default_rng(seed)
        platform, delta_J = true_platform(setup, rng)
        if setup.plant_parameters.key != self.plant.key:
            raise ConfigError("the scenario's plant differs from the simulator's")
        if _dynamics(scenario) != self.dynamics:
            raise ConfigError("the scenario's [realism] differs from the simulator's")
        # the mismatch changes mass and inertia only (the compiled inputs)
        params = dataclasses.replace(self.plant, mass=float(platform.mass),
                                     inertia=np.array(platform.inertia))
        law, names = self.law, self.controller.model.problem.state_names
        steps = scenario.steps + 1                      # samples t_0 .. t_N inclusive
        times = np.arange(steps) * self.dt
        n = params.n_state
        work = Workspace() if workspace is None else workspace
        work.reserve(steps, params.n_noise, law.n_slots)
        compiled = self.backend == "compiled"
        stream = (RunFileStream(run_file, times, n, self.layout)
                  if compiled and run_file is not None else None)
        # the compiled back-end computes in blocks: kept here, or only written (stream)
        xs = np.empty((1 if stream else steps + 1, n + law.n_integral + self.n_extra))
        recs = np.empty((0 if stream else steps, self.layout.width))
        channel_q = self.channel_q(scenario)
        if scenario.noise:
            scenario.noise_model.draw(rng, steps, params.n_noise, out=work.noise, q=channel_q)
        measured = measurement_channels(self.dynamics)
        inputs = InputPipeline(self._finish_inputs(scenario, rng, work, params.n_aux),
                               background and self.backend == "compiled" and not measured)
        x0 = scenario.initial.state(params.mass * params.gravity, names)
        xs[0] = np.concatenate([x0, np.zeros(law.n_integral), self._extra_initial(params, x0)])
        check = StatusChecker(scenario.limits, times, self.evaluator, self.law.decoupling_name,
                              self.layout, self.controller.model.problem.output_names,
                              params.state_names)
        noise = work.noise
        sink: Callable[[int, np.ndarray, np.ndarray], None] = (
            stream or partial(keep_block, xs, recs))
        if figure is not None:
            figure.begin(times, self.layout, self.controller.model.problem.output_names,
                         params.state_names, params.rotor_names, self.wall is not None)
            sink = _both(sink, figure)
        try:
            if measured:        # the measurement noise follows the actuation noise in n
                inputs.wait(steps)
                assert self.dynamics is not None
                meas = np.random.default_rng([seed, MEASUREMENT_SEED_TAG]).standard_normal(
                    (steps, measured)) * np.repeat(self.dynamics.estimator_noise, 3)
                noise = np.ascontiguousarray(np.hstack([work.noise, meas]))
            if compiled:
                folds = Folds(self.controller, params, self.wall, self.dt, self.substeps,
                              self.layout.width, self.dynamics)
                folds.run(xs[0], times, noise, work.delta, check, sink, inputs.wait)
            else:
                self._run_pinocchio(platform, params, noise, work.delta, xs, recs, times, check)
                if figure is not None:
                    figure(0, xs[:steps], recs)
        except BaseException:
            if stream is not None:
                stream.abort()
            raise
        finally:
            inputs.join()                   # the workspace is free again for the next run
        m = steps if check.bad is None else check.bad
        if figure is not None:
            figure.finish(m)
        arrays: dict[str, np.ndarray] = (
            stream.arrays(m) if stream is not None else
            {"x": xs[:m, :n]} | {name: recs[:m, columns]
                                 for name, columns in self.layout.fields.items()})
        status, usage = check.status, None
        if check.bad is None:         # a completed run: is its thrust demand within reach?
            usage = actuator_usage(arrays["rotor_thrust"], params.limits, params.rotor_names)
            status = feasibility_status(usage, scenario.limits) or status
            reason = self.controller.undefined_reason()
            if reason is not None and status == "completed":
                status = f"undefined: {reason}"
        arrays["t"] = times[:m]
        result = SimResult(**arrays, status=status, state_names=params.state_names,
                           output_names=self.controller.model.problem.output_names,
                           rotor_names=params.rotor_names, rotor_limits=params.limits,
                           config=self._config(setup, seed, params, delta_J, channel_q),
                           usage=usage)
        if stream is not None:
            stream.finish(result)
        elif run_file is not None:
            result.save(run_file)
        return result

    def channel_q(self, scenario: Scenario) -> np.ndarray:
        """The actuation noise's per-channel ``q`` in channel units (N, N m) for this vehicle
        (:meth:`~ioext_pin.sim.noise.ActuationNoise.channel_q`: the plant without mismatch
        sizes the relative readings)."""
        p = self.plant
        return scenario.noise_model.channel_q(noise_channels(auxiliary_names(p.n_aux)),
                                              p.mass * p.gravity, p.max_torque)

    def _extra_initial(self, params: PlantParameters, x0: np.ndarray) -> np.ndarray:
        """The initial states after ``[x, zeta]``: motors at the trim setpoints, the delay line
        full of the initial command, the estimate at the true body state."""
        dyn = self.dynamics
        if dyn is None:
            return np.zeros(0)
        parts = []
        if dyn.motors:
            parts.append(trim_thrusts(params, x0))
        parts.append(np.tile(actuator_command(x0, np.zeros(4), params.n_aux),
                             dyn.delay_steps(self.dt)))
        if dyn.estimator:
            parts.append(x0[:ESTIMATED_STATES])
        return np.concatenate(parts)

    def _finish_inputs(self, scenario: Scenario, rng: np.random.Generator, work: Workspace,
                       n_aux: int) -> Iterator[int]:
        """Complete the inputs after the noise draws, block by block, yielding the rows final
        after each: the noise filter, the Quad's zero auxiliary channels, the perturbation
        draws (the generator's last use)."""
        steps = len(work.noise)
        state = np.zeros((1, work.noise.shape[1]))
        for start in range(0, steps, CHUNK):
            stop = min(start + CHUNK, steps)
            if scenario.noise:
                scenario.noise_model.filter_rows(work.noise, self.dt, start, stop, state)
                if isinstance(self.controller, QuadController):
                    # the commercial platform flies without auxiliary rotors: their noise is 0;
                    # the same draws are kept for the legacy channels (Quad and Quad-IO share)
                    work.noise[start:stop, :n_aux] = 0.0
            else:
                work.noise[start:stop] = 0.0
            if scenario.ref_perturbation:
                scenario.perturbation.sample_rows(rng, work.delta, start, stop)
            else:
                work.delta[start:stop] = 0.0
            yield stop

    def _config(self, setup: Setup, seed: int, params: PlantParameters,
                delta_J: np.ndarray, channel_q: np.ndarray) -> dict:
        scenario = setup.scenario
        config = setup.to_dict()
        config["noise_channel_q"] = dict(zip(noise_channels(auxiliary_names(params.n_aux)),
                                             channel_q.tolist()))
        _, tip_source = _tool_tip(setup, self.controller.model)
        config.update(controller=self.controller.name, seed=seed, backend=self.backend,
                      input_names=list(self.controller.model.problem.input_names),
                      delta_J=delta_J.tolist(), true_mass=params.mass,
                      true_inertia=params.inertia.tolist(), controller_info=self.law.info,
                      model_platform=platform_record(self.controller.model.platform),
                      plant_platform=platform_record(setup.plant),
                      tool_tip_source=tip_source)
        if scenario.wall is not None:
            config["wall"] = scenario.wall.to_dict()
        return config

    def _run_pinocchio(self, platform: Platform, params: PlantParameters, noises: np.ndarray,
                       deltas: np.ndarray, xs: np.ndarray, recs: np.ndarray, times: np.ndarray,
                       check: StatusChecker) -> None:
        """The reference loop: the controller's step (:meth:`Controller.stepper`: the compiled
        law, or the exported library), then RK4 on :class:`PinocchioPlant` (with the truer
        plant's motors, delay line and estimator of :mod:`ioext_pin.sim.realism`)."""
        plant = PinocchioPlant(platform, params, self.wall, self.dynamics)
        control = self.controller.stepper(self.dt)
        sl = self.layout.slices
        n, nz = params.n_state, self.law.n_integral
        dyn, k, nn = self.dynamics, params.n_aux, params.n_noise
        na = n + (params.n_rotors if dyn is not None and dyn.motors else 0)
        d = 0 if dyn is None else dyn.delay_steps(self.dt)
        ne = ESTIMATED_STATES if dyn is not None and dyn.estimator else 0
        alpha = 1.0 if dyn is None else dyn.estimator_gain(self.dt)
        x = np.concatenate([xs[0, :n], xs[0, n + nz:n + nz + na - n]])
        z = xs[0, n:n + nz].copy()
        line = [c for c in xs[0, n + nz + na - n:n + nz + na - n + d * (4 + k)].reshape(d, 4 + k)]
        xh = xs[0, xs.shape[1] - ne:].copy()
        h = self.dt / self.substeps
        half, sixth, rhs = 0.5 * h, h / 6.0, plant.rhs      # read once for the RK4 stages
        start = 0
        with np.errstate(over="ignore", invalid="ignore"):   # a diverging run is caught
            for step in range(len(times)):
                noise = noises[step, :nn]
                held = line[0] if d else None
                sensed = x[:n]
                if ne:
                    xh = xh + alpha * (x[:ne] - xh)
                    sensed = np.concatenate([xh + noises[step, nn:] if noises.shape[1] > nn
                                             else xh, x[ne:n]])
                fc = plant.contact_force(x)
                try:
                    out = control(times[step], sensed, z, deltas[step], fc)
                except StepStopped as stop:     # the samples before it are checked first
                    if step == start or not check(xs[start:step], recs[start:step], start):
                        check.mark(step, stop.status)
                    break
                v1, u2 = out.v1, out.u2
                _, aux, thrust = plant.actuation(x, np.zeros(4), noise, held)
                rec = recs[step]
                rec[sl["y"]], rec[sl["yd"]], rec[sl["u"]] = out.y, out.yd, out.u
                rec[sl["contact_force"]], rec[sl["tip_position"]] = fc, plant.tip_motion(x)[0]
                rec[sl["aux_thrust"]], rec[sl["rotor_thrust"]] = aux, thrust
                rec[sl["v1"]], rec[sl["refs"]] = v1, out.refs
                if d:
                    line = line[1:] + [actuator_command(x, v1, k)]
                args = (v1, u2, noise) if dyn is None else (v1, u2, noise, held)
                for _ in range(self.substeps):
                    k1 = rhs(x, *args)  # (v1, u2 held over the step)
                    k2 = rhs(x + half * k1, *args)
                    k3 = rhs(x + half * k2, *args)
                    k4 = rhs(x + h * k3, *args)
                    x = x + sixth * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
                z = out.z_next
                xs[step + 1] = np.concatenate([x[:n], z, x[n:], *line, xh])
                finite = math.isfinite(x.sum())
                if step + 1 - start == CHUNK or step + 1 == len(times) or not finite:
                    if check(xs[start:step + 1], recs[start:step + 1], start):
                        break
                    if not finite:
                        check.mark_diverged(step + 1, "non-finite state")
                        break
                    start = step + 1


def _both(first: Callable[[int, np.ndarray, np.ndarray], None],
          second: Callable[[int, np.ndarray, np.ndarray], None]
          ) -> Callable[[int, np.ndarray, np.ndarray], None]:
    """A sink of blocks handing each to ``first`` then ``second``."""
    def sink(offset: int, xs: np.ndarray, recs: np.ndarray) -> None:
        first(offset, xs, recs)
        second(offset, xs, recs)
    return sink


def _loop_key(setup: Setup, controller: str, backend: str | None = None) -> _LoopKey:
    """The value the simulator of ``setup`` for ``controller`` is built from."""
    scenario, params = setup.scenario, setup.plant_parameters
    built = build_controller(controller, setup)
    backend = backend or scenario.backend
    if built.step_by_step and backend == "compiled":
        backend = "pinocchio"           # an external controller runs step by step
    return _LoopKey(built, params.key, scenario.wall, scenario.dt, scenario.substeps, backend,
                    _dynamics(scenario))


def prepare_simulators(runs: Iterable[tuple[Setup | Scenario, str]]) -> None:
    """Build the simulators of the ``(setup, controller)`` pairs ``runs`` (once per distinct
    value, as :meth:`Simulator.for_scenario`), first compiling the folds missing from the
    compile cache concurrently (:func:`~ioext_pin.sim.fold.compiled_folds`): a study calls it
    before its first run, so its kernels build in parallel and forked workers inherit them."""
    keys = list(dict.fromkeys(_loop_key(as_setup(setup), controller) for setup, controller in runs))
    compiled_folds([FoldKey(k.controller, k.plant, k.wall, k.dt, k.substeps, k.dynamics)
                    for k in keys if k.backend == "compiled"])
    for key in keys:
        _simulator(key)




@lru_cache(maxsize=16)
def _simulator(key: _LoopKey) -> Simulator:
    return Simulator(key.controller, key.plant.params, key.wall, key.dt, key.substeps,
                     key.backend, key.dynamics)


def simulate(setup: Setup | Scenario, *, controller: str | None = None,
             seed: int | None = None, backend: str | None = None,
             run_file: str | Path | None = None,
             figure: RunFigureStream | None = None) -> SimResult:
    """Run one closed-loop simulation.

    Parameters
    ----------
    setup : the resolved set-up (:func:`~ioext_pin.sim.setup.resolve`), or a validated
        scenario (:func:`~ioext_pin.sim.scenario.load_scenario`), resolved here.
    controller : ``"quad"`` or ``"quad-io"``; default the scenario's (which must then not be
        ``"both"``).
    seed : overrides ``scenario.seed``; all randomness of the run derives from it.
    backend : overrides ``scenario.backend`` (``"compiled"`` or ``"pinocchio"``).
    run_file : a new path: the run file is written there as the run proceeds
        (:meth:`Simulator.run`), as :meth:`SimResult.save` would write it.
    figure : gathers the saved run figure's lines while the run proceeds
        (:class:`~ioext_pin.sim.run_figure.RunFigureStream`, :meth:`Simulator.run`).

    Returns
    -------
    SimResult with ``t`` the sample times ``0, dt, ..., T`` (s), truncated at the first bad sample.

    Examples
    --------
    >>> from ioext_pin.sim import load_scenario, simulate
    >>> run = simulate(load_scenario("scenario1", ["duration=0.5", "noise=false"]))
    >>> run.status, run.x.shape
    ('completed', (501, 18))
    """
    setup = as_setup(setup)
    controller = controller or setup.scenario.controller
    if controller not in CONTROLLER_NAMES:
        raise ConfigError(f"simulate() runs one controller ({', '.join(CONTROLLER_NAMES)}), got "
                          f"{controller!r}")
    return Simulator.for_scenario(setup, controller, backend).run(setup, seed=seed,
                                                                  run_file=run_file,
                                                                  figure=figure)


def run_scenario(setup: Setup | Scenario, *, seed: int | None = None) -> list[SimResult]:
    """Run every controller of the scenario (``"both"``: Quad then Quad-IO) with identical
    conditions (same seed, hence the same noise and perturbation sequences)."""
    setup = as_setup(setup)
    controllers = setup.scenario.controllers
    prepare_simulators((setup, c) for c in controllers)    # compiled concurrently
    return [simulate(setup, controller=c, seed=seed) for c in controllers]

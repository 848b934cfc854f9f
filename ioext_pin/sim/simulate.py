"""Fixed-step closed-loop simulation: RK4 on the true plant, the controller held over each step.

One step from ``t_k`` (step ``dt``):

1. the sensors read the state ``x_k`` and the contact force ``F_c(x_k)``;
2. the controller (:class:`~ioext_pin.sim.controllers.ControlLaw`) returns the internal
   controller's command ``v1`` and the auxiliary command ``u2`` (plus records);
3. the plant is integrated over ``[t_k, t_k + dt]`` with classical RK4, ``v1``, ``u2`` and the
   actuation noise ``n_k`` held constant; the outer loop's integral state is advanced by
   ``dt * zeta_dot_k`` (forward Euler, the discrete-time controller).

Randomness comes from one ``numpy`` Generator seeded by the run's seed, drawn in this order:
the inertia-mismatch direction (a symmetric 3x3 matrix of unit spectral norm), the actuation
noise sequence, the reference perturbations. The same arrays feed both back-ends. In a main
process the noise filter and the perturbation draws run in a helper thread, block by block,
while the first kernel blocks run (same numbers); the two input arrays are per-thread scratch
buffers reused across runs.

Back-ends: ``"compiled"`` (default, :mod:`ioext_pin.sim.kernel`) folds one compiled CasADi step
function over blocks of steps; ``"pinocchio"`` runs the same loop here in Python with
``pinocchio.aba`` (the reference). Every block is checked by
:class:`~ioext_pin.sim.status.StatusChecker` (divergence, singularity) before the next one.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import threading
from collections.abc import Iterator
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from ioext_pin.codegen import compile_function
from ioext_pin.errors import ConfigError
from ioext_pin.platforms.model import Platform, load_platform
from ioext_pin.sim.contact import Wall
from ioext_pin.sim.controllers import ControlLaw, control_law
from ioext_pin.sim.kernel import CHUNK, N_REC, RECORD, prepare_folds, run_compiled
from ioext_pin.sim.noise import BLOCK
from ioext_pin.sim.plant import N_STATE, N_THETA, PinocchioPlant, PlantParameters
from ioext_pin.sim.result import SimResult
from ioext_pin.sim.scenario import Scenario
from ioext_pin.sim.status import StatusChecker, decoupling_kernel

__all__ = ["simulate", "run_scenario", "prepare", "true_platform", "random_symmetric_direction"]


_SCRATCH = threading.local()
_SCRATCH_KEEP = 4                        # arrays kept per thread
_SCRATCH_MAX = 64 * 2**20                # bytes: larger arrays are not kept


def _scratch(name: str, shape: tuple[int, int]) -> np.ndarray:
    """A per-thread array reused across runs, for the kernel's inputs only (never part of a
    result): a fresh multi-megabyte array costs a page fault per page on first touch (several
    ms of a 40 s run). Contents are undefined."""
    store: dict = _SCRATCH.__dict__.setdefault("arrays", {})
    key = (name, shape)
    buf = store.pop(key, None)
    if buf is None:
        buf = np.empty(shape)
        if buf.nbytes > _SCRATCH_MAX:
            return buf
        while len(store) >= _SCRATCH_KEEP:
            store.pop(next(iter(store)))         # least recently used first
    store[key] = buf
    return buf


def random_symmetric_direction(rng: np.random.Generator) -> np.ndarray:
    """A random symmetric 3x3 matrix with spectral norm 1 (inertia-mismatch direction)."""
    a = rng.normal(size=(3, 3))
    a = 0.5 * (a + a.T)
    return a / np.linalg.norm(a, 2)


@lru_cache(maxsize=8)
def _platform(path: Any) -> Platform:
    """Platforms are immutable: parse each platform file once per process."""
    return load_platform(path)


def true_platform(scenario: Scenario, rng: np.random.Generator) -> tuple[Platform, np.ndarray]:
    """The true plant's platform with the scenario's mismatch applied, and ``delta_J`` used.

    Draws the inertia-mismatch direction from ``rng`` (always, so the later streams do not depend
    on whether inertia mismatch is on).
    """
    direction = random_symmetric_direction(rng)
    delta_J = scenario.inertia_mismatch * direction
    platform = _platform(scenario.platform_path)
    if scenario.mass_mismatch or scenario.inertia_mismatch:
        platform = platform.with_mismatch(scenario.mass_mismatch, delta_J)
    return platform, delta_J


def _run_pinocchio(law: ControlLaw, platform: Platform, params: PlantParameters,
                   wall: Wall | None, dt: float, substeps: int, X0: np.ndarray, times: np.ndarray,
                   noise: np.ndarray, delta: np.ndarray,
                   check: StatusChecker) -> tuple[np.ndarray, np.ndarray]:
    plant = PinocchioPlant(platform, params, wall)
    buf, trigger = _compiled_control(law).buffer()
    nz = law.n_integral
    steps = len(times)
    xs = np.empty((steps + 1, N_STATE + nz + N_THETA))
    recs = np.empty((steps, N_REC))
    xs[0] = X0
    x = X0[:N_STATE].copy()
    z = X0[N_STATE:N_STATE + nz].copy()
    theta = X0[N_STATE + nz:]
    t_in, d_in, fc_in = np.zeros(1), np.zeros(law.n_slots), np.zeros(3)
    v1, u2, u, y, yd = (np.zeros(k) for k in (4, 2, 6, 6, 6))
    zdot = np.zeros(nz)
    for i, arr in enumerate((x, t_in, z, d_in, fc_in)):
        buf.set_arg(i, memoryview(arr))
    for i, arr in enumerate((v1, u2, u, y, yd, zdot)):
        buf.set_res(i, memoryview(arr))
    rhs = plant.rhs
    h = dt / substeps
    h2, h6 = 0.5 * h, h / 6.0
    start = 0
    for k in range(steps):
        n = noise[k]
        fc, tip, aux = plant.observe(x, n)
        fc_in[:] = fc
        t_in[0] = times[k]
        d_in[:] = delta[k]
        trigger()
        rec = recs[k]
        rec[0:6], rec[6:12], rec[12:18] = y, yd, u
        rec[18:21], rec[21:24], rec[24:26] = fc, tip, aux
        for _ in range(substeps):
            k1 = rhs(x, v1, u2, n)
            k2 = rhs(x + h2 * k1, v1, u2, n)
            k3 = rhs(x + h2 * k2, v1, u2, n)
            k4 = rhs(x + h * k3, v1, u2, n)
            x += h6 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        z += dt * zdot
        row = xs[k + 1]
        row[:N_STATE], row[N_STATE:N_STATE + nz], row[N_STATE + nz:] = x, z, theta
        finite = math.isfinite(x.sum())
        if k + 1 - start == CHUNK or k + 1 == steps or not finite:
            if check(xs[start:k + 1], recs[start:k + 1], start):
                break
            if not finite:
                check.mark(k + 1, "diverged", "non-finite state")
                break
            start = k + 1
    return xs, recs


def _finish_inputs(scenario: Scenario, controller: str, rng: np.random.Generator,
                   noise: np.ndarray, delta: np.ndarray) -> Iterator[int]:
    """Complete ``noise`` (after :meth:`ActuationNoise.draw`) and ``delta`` block by block,
    yielding the rows final after each block: the noise filter, the Quad's ``f1 = f2 = 0``,
    then the perturbation draws (the last consumer of ``rng``)."""
    steps = len(noise)
    filtered = (scenario.noise_model.filter_blocks(noise, scenario.dt) if scenario.noise
                else _zero_blocks(noise))
    drawn = (scenario.perturbation.sample_blocks(rng, delta) if scenario.ref_perturbation
             else _zero_blocks(delta))
    start = 0
    for end, _ in zip(filtered, drawn, strict=True):
        if controller == "quad":
            # the commercial platform flies without auxiliary rotors: f1 = f2 = 0 exactly. The
            # same draws are kept for the legacy channels, so Quad and Quad-IO share f3 / tau.
            noise[start:end, :2] = 0.0
        start = end
        yield end
    assert start == steps


def _zero_blocks(a: np.ndarray) -> Iterator[int]:
    """Zero ``a`` in blocks of :data:`~ioext_pin.sim.noise.BLOCK` rows, yielding rows done."""
    for i in range(0, len(a), BLOCK):
        a[i:i + BLOCK] = 0.0
        yield min(i + BLOCK, len(a))


class _Inputs:
    """Runs an iterator of "rows done" counts, in a thread when ``background``; :meth:`wait`
    blocks until enough rows are done (re-raising the iterator's exception). The compiled
    kernel releases the GIL, so in the background the noise filter and the perturbation draws
    overlap the first kernel blocks (a few ms of a 40 s run, given a free core)."""

    def __init__(self, blocks: Iterator[int], background: bool) -> None:
        self._done = 0
        self._error: BaseException | None = None
        self._finished = False
        self._cond = threading.Condition()
        self._thread = None
        if background:
            self._thread = threading.Thread(target=self._work, args=(blocks,), daemon=True,
                                            name="ioext-sim-inputs")
            self._thread.start()
        else:
            self._work(blocks)

    def _work(self, blocks: Iterator[int]) -> None:
        try:
            for done in blocks:
                with self._cond:
                    self._done = done
                    self._cond.notify_all()
        except BaseException as exc:      # handed to the waiting thread
            self._error = exc
        finally:
            with self._cond:
                self._finished = True
                self._cond.notify_all()

    def wait(self, rows: int) -> None:
        """Return once ``rows`` rows are done."""
        with self._cond:
            self._cond.wait_for(lambda: self._done >= rows or self._finished)
        if self._error is not None:
            raise self._error
        if self._done < rows:
            raise RuntimeError(f"simulation inputs stopped at row {self._done} of {rows}")

    def join(self) -> None:
        """Wait for the background thread (if any) to end."""
        if self._thread is not None:
            self._thread.join()


def _spare_core() -> bool:
    """Whether a helper thread can expect a free core: not inside a worker process of a pool
    (Monte-Carlo workers already keep every core busy; measured slower there)."""
    return (os.cpu_count() or 1) > 1 and mp.parent_process() is None


def prepare(scenario: Scenario, controller: str) -> None:
    """Build (and compile, or load from the disk cache) what a run of ``scenario`` with
    ``controller`` needs, without running it: lets worker processes inherit ready kernels."""
    law = control_law(controller, scenario)
    decoupling_kernel(law)
    platform = _platform(scenario.platform_path)
    params = PlantParameters.from_platform(platform, saturation=scenario.saturation)
    if scenario.backend == "compiled":
        prepare_folds(law, params, scenario.wall, scenario.dt, scenario.substeps)
    else:
        _compiled_control(law)


@lru_cache(maxsize=8)
def _compiled_control(law: ControlLaw) -> ca.Function:
    return compile_function(law.function)


def simulate(scenario: Scenario, *, controller: str | None = None, seed: int | None = None,
             backend: str | None = None) -> SimResult:
    """Run one closed-loop simulation.

    Parameters
    ----------
    scenario : the validated set-up (:func:`~ioext_pin.sim.scenario.load_scenario`).
    controller : ``"quad"`` or ``"quad-io"``; default the scenario's (which must then not be
        ``"both"``).
    seed : overrides ``scenario.seed``; all randomness of the run derives from it.
    backend : overrides ``scenario.backend`` (``"compiled"`` or ``"pinocchio"``).

    Returns
    -------
    SimResult with ``t`` the sample times ``0, dt, ..., T`` (s), truncated at the first bad sample.
    """
    controller = controller or scenario.controller
    if controller not in ("quad", "quad-io"):
        raise ConfigError(f"simulate() runs one controller (quad or quad-io), got {controller!r}")
    seed = scenario.seed if seed is None else int(seed)
    backend = backend or scenario.backend
    if backend not in ("compiled", "pinocchio"):
        raise ConfigError(f"backend must be compiled or pinocchio, got {backend!r}")
    rng = np.random.default_rng(seed)
    platform, delta_J = true_platform(scenario, rng)
    params = PlantParameters.from_platform(platform, saturation=scenario.saturation)
    law = control_law(controller, scenario)
    steps = scenario.steps + 1                      # samples t_0 .. t_N inclusive
    dt = scenario.dt
    times = np.arange(steps) * dt
    noise = _scratch("noise", (steps, 6))
    delta = _scratch("delta", (steps, law.n_slots))
    if scenario.noise:
        scenario.noise_model.draw(rng, steps, out=noise)
    X0 = np.concatenate([scenario.initial.state(params.mass * params.gravity),
                         np.zeros(law.n_integral), params.theta])
    check = StatusChecker(scenario, times, law)
    inputs = _Inputs(_finish_inputs(scenario, controller, rng, noise, delta), _spare_core())
    try:
        if backend == "compiled":
            xs, recs = run_compiled(law, params, scenario.wall, dt, scenario.substeps, X0,
                                    times, noise, delta, check, inputs.wait)
        else:
            inputs.wait(steps)
            xs, recs = _run_pinocchio(law, platform, params, scenario.wall, dt,
                                      scenario.substeps, X0, times, noise, delta, check)
    finally:
        inputs.join()                   # the scratch arrays are free again for the next run
    m = steps if check.bad is None else check.bad
    xs, rec = xs[:m, :N_STATE], recs[:m]
    config = scenario.to_dict()
    config.update(controller=controller, seed=seed, backend=backend,
                  delta_J=delta_J.tolist(), true_mass=params.mass,
                  true_inertia=params.inertia.tolist(), controller_info=law.info)
    if scenario.wall is not None:
        config["wall"] = scenario.wall.to_dict()
    return SimResult(t=times[:m], x=xs, y=rec[:, RECORD["y"]],
                     yd=rec[:, RECORD["yd"]], u=rec[:, RECORD["u"]],
                     contact_force=rec[:, RECORD["contact_force"]],
                     tip_position=rec[:, RECORD["tip_position"]],
                     aux_thrust=rec[:, RECORD["aux_thrust"]], status=check.status, config=config,
                     verified=True)      # every returned sample passed the checker's finite test


def run_scenario(scenario: Scenario, *, seed: int | None = None) -> list[SimResult]:
    """Run every controller of the scenario (``"both"``: Quad then Quad-IO) with identical
    conditions (same seed, hence the same noise and perturbation sequences)."""
    return [simulate(scenario, controller=c, seed=seed) for c in scenario.controllers]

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

Back-ends: ``"compiled"`` (default) folds one CasADi step function over chunks of steps
(``mapaccum``, compiled to C, evaluated through ``Function.buffer`` on NumPy memory);
``"pinocchio"`` runs the same loop in Python with ``pinocchio.aba`` (the reference).

Status: the run stops at the first bad sample and the arrays are truncated before it:
non-finite values, ``|phi|`` or ``|theta|`` beyond ``limits.max_attitude_deg`` (the RPY chart
ends at 90 deg), an attitude tracking error (wrapped) beyond ``limits.max_attitude_error_deg``,
speed beyond ``limits.max_speed`` -> ``"diverged at t = ... s: <reason>"``; the condition
number of the decoupling matrix beyond ``limits.max_condition`` -> ``"singular at t = ... s"``.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import threading
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from ioext_pin.errors import ConfigError
from ioext_pin.model import Platform, load_platform
from ioext_pin.sim.contact import Wall
from ioext_pin.sim.controllers import ControlLaw, control_law
from ioext_pin.sim.noise import BLOCK
from ioext_pin.sim.plant import N_STATE, N_THETA, PinocchioPlant, PlantParameters, casadi_plant
from ioext_pin.sim.result import SimResult
from ioext_pin.sim.scenario import Scenario

__all__ = ["simulate", "run_scenario", "prepare", "true_platform", "random_symmetric_direction",
           "compile_function", "CHUNK"]

#: Steps per compiled fold; the remainder of a run goes in folds of ``TAIL`` steps.
CHUNK = 2000
TAIL = 50
COND_STRIDE = 10
# record layout of one step: y (6), yd (6), u (6), contact force (3), tip (3), aux thrust (2)
_REC = {"y": slice(0, 6), "yd": slice(6, 12), "u": slice(12, 18), "contact_force": slice(18, 21),
        "tip_position": slice(21, 24), "aux_thrust": slice(24, 26)}
N_REC = 26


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


def compile_function(fn: ca.Function) -> ca.Function:
    """Compile a CasADi Function to C (cached on disk) via :mod:`ioext_pin.codegen`.

    The one place the simulator compiles; without the code generator module the CasADi virtual
    machine is used (same results, slower) and a warning says so.
    """
    try:
        from ioext_pin.codegen import compile_function as _compile
    except ImportError:
        warnings.warn("ioext_pin.codegen not available: running CasADi functions in the virtual "
                      "machine (slow)", RuntimeWarning, stacklevel=2)
        return fn
    return _compile(fn)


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


def _rk4_function(plant: ca.Function, h: float) -> ca.Function:
    """One classical RK4 step of length ``h`` with held inputs: ``(x, v1, u2, n, theta) -> x+``."""
    x, v1, u2 = ca.SX.sym("x", N_STATE), ca.SX.sym("v1", 4), ca.SX.sym("u2", 2)
    n, theta = ca.SX.sym("n", 6), ca.SX.sym("theta", N_THETA)

    def f(xs: ca.SX) -> ca.SX:
        return plant(xs, v1, u2, n, theta)[0]

    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    x_next = ca.cse(x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
    return ca.Function("rk4", [x, v1, u2, n, theta], [x_next], ["x", "v1", "u2", "n", "theta"],
                       ["x_next"])


def _step_function(law: ControlLaw, plant: ca.Function, dt: float, substeps: int) -> ca.Function:
    """``sim_step(X, t, n, delta) -> (X_next, rec)`` with ``X = [x, zeta, theta]``: the controller
    once, then ``substeps`` RK4 steps of ``dt / substeps`` (folded, not unrolled, when > 1)."""
    nz = law.n_integral
    X = ca.SX.sym("X", N_STATE + nz + N_THETA)
    x, z, theta = X[:N_STATE], X[N_STATE:N_STATE + nz], X[N_STATE + nz:]
    t, n, delta = ca.SX.sym("t"), ca.SX.sym("n", 6), ca.SX.sym("delta", law.n_slots)
    _, fc, tip, aux = plant(x, ca.SX.zeros(4), ca.SX.zeros(2), n, theta)
    v1, u2, u, y, yd, zdot = law.function(x, t, z, delta, fc)
    rk4 = _rk4_function(plant, dt / substeps)
    if substeps == 1:
        x_next = rk4(x, v1, u2, n, theta)
    else:
        sub = rk4.mapaccum("rk4_substeps", substeps)
        assert sub.size_in(1) == (4, substeps)               # held inputs repeated per substep
        held = [ca.repmat(v, 1, substeps) for v in (v1, u2, n, theta)]
        x_next = sub(x, *held)[:, -1]
    X_next = ca.vertcat(x_next, z + dt * zdot, theta)
    rec = ca.vertcat(y, yd, u, fc, tip, aux)
    # dense outputs (Function.buffer writes nonzeros only, structural zeros would shift columns);
    # common subexpressions of controller and plant merged (halves the instruction count)
    X_next, rec = ca.cse([ca.densify(X_next), ca.densify(rec)])
    return ca.Function("sim_step", [X, t, n, delta], [X_next, rec],
                       ["X", "t", "n", "delta"], ["X_next", "rec"])


@lru_cache(maxsize=16)
def _compiled_chunk(law: ControlLaw, params_key: Any, wall: Wall | None, dt: float,
                    substeps: int, chunk: int) -> ca.Function:
    params = params_key.params
    step = _step_function(law, casadi_plant(params, wall), dt, substeps)
    folded = step.mapaccum("sim_chunk", chunk)
    assert folded.size_in(0) == (step.size1_in(0), 1)      # only X is accumulated
    assert folded.size_in(2) == (6, chunk)                  # noise mapped over the chunk
    return compile_function(folded)


@dataclass(frozen=True)
class _ParamsKey:
    """Hashable wrapper: everything of the plant but mass and inertia (those are inputs)."""

    params: PlantParameters

    def _key(self) -> tuple:
        p = self.params
        return (p.gravity, p.saturation, p.com.tobytes(), p.tip.tobytes(),
                p.legacy_wrench.tobytes(),
                p.auxiliary_wrench.tobytes(), p.mixer.tobytes(), p.legacy_limits.tobytes(),
                p.auxiliary_limits.tobytes())

    def __hash__(self) -> int:
        return hash(self._key())

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _ParamsKey) and self._key() == other._key()


class _Fold:
    """One compiled fold of ``size`` steps bound to NumPy memory through ``Function.buffer``."""

    def __init__(self, fn: ca.Function, size: int, n_state: int, n_slots: int) -> None:
        self.size = size
        self.buffer, self.trigger = fn.buffer()
        # a partial block is padded (held last time, zero noise/perturbation) and its extra
        # steps discarded
        self.pad_in = (np.empty(size), np.zeros((size, 6)), np.zeros((size, n_slots)))
        self.pad_out = (np.empty((size, n_state)), np.empty((size, N_REC)))

    def run(self, x0: np.ndarray, t: np.ndarray, n: np.ndarray, d: np.ndarray,
            x_out: np.ndarray, r_out: np.ndarray) -> None:
        """``len(t) <= size`` steps from ``x0``: states into ``x_out``, records into ``r_out``."""
        m = len(t)
        full = m == self.size
        if not full:
            for pad, arr in zip(self.pad_in, (t, n, d)):
                pad[:m] = arr
            self.pad_in[0][m:] = t[-1]
            t, n, d = self.pad_in
        xo, ro = (x_out, r_out) if full else self.pad_out
        buf = self.buffer
        for i, arr in enumerate((x0, t, n, d)):
            buf.set_arg(i, memoryview(arr))
        buf.set_res(0, memoryview(xo))
        buf.set_res(1, memoryview(ro))
        self.trigger()
        if not full:
            x_out[:] = xo[:m]
            r_out[:] = ro[:m]


def _run_compiled(law: ControlLaw, params: PlantParameters, wall: Wall | None, dt: float,
                  substeps: int, X0: np.ndarray, times: np.ndarray, noise: np.ndarray,
                  delta: np.ndarray, check: _Checker,
                  ready: Callable[[int], None]) -> tuple[np.ndarray, np.ndarray]:
    """Blocks of ``CHUNK`` steps (the remainder in blocks of ``TAIL``), the kernel reading and
    writing the run's arrays in place; each block is checked before the next one starts.
    ``ready(n)`` returns once the first ``n`` rows of ``noise`` and ``delta`` are final."""
    steps = len(times)
    key = _ParamsKey(params)
    S = len(X0)
    xs = np.empty((steps + 1, S))
    recs = np.empty((steps, N_REC))
    xs[0] = X0
    times, noise, delta = (np.ascontiguousarray(a, dtype=float) for a in (times, noise, delta))
    folds: dict[int, _Fold] = {}
    done = 0
    while done < steps:
        size = CHUNK if steps - done >= CHUNK else TAIL
        if size not in folds:
            fn = _compiled_chunk(law, key, wall, dt, substeps, size)
            folds[size] = _Fold(fn, size, S, delta.shape[1])
        end = min(done + size, steps)
        ready(end)
        folds[size].run(xs[done], times[done:end], noise[done:end], delta[done:end],
                        xs[done + 1:end + 1], recs[done:end])
        if check(xs[done:end], recs[done:end], done):
            break
        done = end
    return xs, recs


def _run_pinocchio(law: ControlLaw, platform: Platform, params: PlantParameters,
                   wall: Wall | None, dt: float, substeps: int, X0: np.ndarray, times: np.ndarray,
                   noise: np.ndarray, delta: np.ndarray,
                   check: _Checker) -> tuple[np.ndarray, np.ndarray]:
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


@lru_cache(maxsize=4)
def _decoupling_kernel(law: ControlLaw) -> Any:
    from ioext_pin.codegen import batch_kernel

    return batch_kernel(law.decoupling)


class _Checker:
    """Finds the first bad sample and records the status (see the module docstring)."""

    def __init__(self, scenario: Scenario, times: np.ndarray, law: ControlLaw) -> None:
        self.limits = scenario.limits
        self.kernel = _decoupling_kernel(law)
        self.matrix = "Gamma" if law.kind == "quad-io" else "internal A"
        self.times = times
        self.status = "completed"
        self.bad: int | None = None

    def _condition(self, x: np.ndarray) -> np.ndarray:
        """Condition numbers on every ``COND_STRIDE``-th sample, refined to every sample in the
        stretch before the first one beyond the threshold (+inf marks unchecked samples)."""
        cond = np.zeros(len(x))
        coarse = self.kernel.metric(x[::COND_STRIDE], "cond")
        bad = np.flatnonzero(~(coarse <= self.limits.max_condition))
        if bad.size:
            stop = bad[0] * COND_STRIDE + 1
            start = max(stop - COND_STRIDE, 0)
            cond[start:stop] = self.kernel.metric(x[start:stop], "cond")
            cond[stop:] = np.inf
        return cond

    def mark(self, index: int, kind: str, reason: str) -> None:
        """Record that sample ``index`` is the first bad one."""
        self.bad = index
        t = self.times[min(index, len(self.times) - 1)]
        self.status = f"{kind} at t = {t:.3f} s: {reason}"

    def _clean(self, xs: np.ndarray, recs: np.ndarray, cond: np.ndarray) -> bool:
        """Whole-block bounds (cheap): True guarantees that no sample breaks a limit.

        ``xs`` are whole rows ``[x, zeta, theta]``: one contiguous sum for finiteness (a
        non-finite ``zeta`` or ``theta`` only sends the block to the exact per-sample tests)."""
        lim = self.limits
        x = xs[:, :N_STATE]
        with np.errstate(invalid="ignore", over="ignore"):
            if not (math.isfinite(float(xs.sum()) + float(recs.sum()))
                    and np.abs(x[:, 6:8]).max() <= math.radians(min(lim.max_attitude_deg, 1e300))
                    and np.einsum("ij,ij->i", x[:, 3:6], x[:, 3:6]).max()
                    <= min(lim.max_speed, 1e150) ** 2
                    and cond.max() <= lim.max_condition):
                return False
            # the wrapped attitude error is at most the raw one
            return (lim.max_attitude_error_deg >= 180.0
                    or np.abs(recs[:, 3:6] - recs[:, 9:12]).max()
                    <= math.radians(lim.max_attitude_error_deg))

    def __call__(self, xs: np.ndarray, recs: np.ndarray, offset: int) -> bool:
        """Check a block of samples starting at ``offset``; True when a bad one was found."""
        x = xs[:, :N_STATE]
        cond = self._condition(x)
        if self._clean(xs, recs, cond):
            return False
        lim = self.limits
        max_att = math.radians(min(lim.max_attitude_deg, 1e300))
        max_speed2 = min(lim.max_speed, 1e150) ** 2
        with np.errstate(invalid="ignore", over="ignore"):
            finite = np.isfinite(x.sum(axis=1) + recs.sum(axis=1))
            speed2 = np.einsum("ij,ij->i", x[:, 3:6], x[:, 3:6])
            tests = [
                (~finite, "diverged", lambda i: "non-finite state"),
                (np.abs(x[:, 7]) > max_att, "diverged",
                 lambda i: f"|theta| = {math.degrees(abs(x[i, 7])):.1f} deg beyond the RPY chart "
                           f"(limits.max_attitude_deg = {lim.max_attitude_deg:g})"),
                (np.abs(x[:, 6]) > max_att, "diverged",
                 lambda i: f"|phi| = {math.degrees(abs(x[i, 6])):.1f} deg > "
                           f"limits.max_attitude_deg = {lim.max_attitude_deg:g}"),
                (speed2 > max_speed2, "diverged",
                 lambda i: f"speed {math.sqrt(speed2[i]):.1f} m/s > limits.max_speed = "
                           f"{lim.max_speed:g}"),
                (~(cond <= lim.max_condition), "singular",
                 lambda i: f"cond({self.matrix}) = {cond[i]:.3g} > limits.max_condition = "
                           f"{lim.max_condition:g}"),
            ]
            if lim.max_attitude_error_deg < 180.0:
                err = np.remainder(recs[:, 3:6] - recs[:, 9:12] + math.pi, 2.0 * math.pi)
                att_err = np.degrees(np.abs(err - math.pi).max(axis=1))   # wrapped to [-pi, pi)
                tests.append((att_err > lim.max_attitude_error_deg, "diverged",
                              lambda i: f"attitude error {att_err[i]:.1f} deg > "
                                        f"limits.max_attitude_error_deg = "
                                        f"{lim.max_attitude_error_deg:g}"))
        hits = [(int(np.argmax(mask)), kind, reason) for mask, kind, reason in tests if mask.any()]
        if not hits:
            return False
        i, kind, reason = min(hits, key=lambda item: item[0])
        self.mark(offset + i, kind, reason(i))
        return True


def prepare(scenario: Scenario, controller: str) -> None:
    """Build (and compile, or load from the disk cache) what a run of ``scenario`` with
    ``controller`` needs, without running it: lets worker processes inherit ready kernels."""
    law = control_law(controller, scenario)
    _decoupling_kernel(law)
    platform = _platform(scenario.platform_path)
    params = PlantParameters.from_platform(platform, saturation=scenario.saturation)
    if scenario.backend == "compiled":
        for size in (CHUNK, TAIL):
            _compiled_chunk(law, _ParamsKey(params), scenario.wall, scenario.dt,
                            scenario.substeps, size)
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
    check = _Checker(scenario, times, law)
    inputs = _Inputs(_finish_inputs(scenario, controller, rng, noise, delta), _spare_core())
    try:
        if backend == "compiled":
            xs, recs = _run_compiled(law, params, scenario.wall, dt, scenario.substeps, X0,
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
    return SimResult(t=times[:m], x=xs, y=rec[:, _REC["y"]],
                     yd=rec[:, _REC["yd"]], u=rec[:, _REC["u"]],
                     contact_force=rec[:, _REC["contact_force"]],
                     tip_position=rec[:, _REC["tip_position"]],
                     aux_thrust=rec[:, _REC["aux_thrust"]], status=check.status, config=config,
                     verified=True)      # every returned sample passed the checker's finite test


def run_scenario(scenario: Scenario, *, seed: int | None = None) -> list[SimResult]:
    """Run every controller of the scenario (``"both"``: Quad then Quad-IO) with identical
    conditions (same seed, hence the same noise and perturbation sequences)."""
    return [simulate(scenario, controller=c, seed=seed) for c in scenario.controllers]

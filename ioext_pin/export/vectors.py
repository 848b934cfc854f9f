"""Reference vectors: inputs replayed from a simulated scenario, outputs of the in-process law.

:func:`scenario_replay` runs a scenario with the public simulator (Quad-IO, the bundled nominal
controller) and returns its recorded states and desired output slots, mapped BY NAME onto the
exported problem's layout (states and outputs the simulator does not have are 0; desired orders
above the simulator's are 0); an aerial manipulator's law replays its own noise-free run
(:func:`ioext_pin.export.arm.arm_replay`). :func:`reference_vectors` replays them open loop
through the in-process controller (:class:`~ioext_pin.export.controller.InProcessController`),
with *probe* steps inserted: Gamma undefined (``f3 = 0``, ``phi = pi/2``, when the problem has
those states), a NaN desired slot, a negative ``dt``; the expected outputs are then the safe command
and the integral state stays. The first record is such a probe on a fresh controller (hover
command expected).

File format (``vectors.bin``, read by the generated ``ioext_test.c`` and ``ioext_bench.c``):
little-endian IEEE-754 binary64 throughout. 8 bytes magic ``IOEXTV01``, then 7 doubles
``[1.0, n_records, n_x, n_yd, n_refs, n_u2, n_zeta]`` (the 1.0 checks the byte order), then
``n_records`` records of ``2 + n_x + n_yd + 1 + n_refs + n_u2 + n_zeta`` doubles:
``t, dt, x, yd, status, refs, u2, zeta_after`` (``zeta_after`` = integral state after the step).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ioext_pin.errors import ConfigError, SimulationError
from ioext_pin.export.controller import Controller, InProcessController, Status
from ioext_pin.export.outer_loop import OuterLoop
from ioext_pin.outputs import atomic_target

if TYPE_CHECKING:
    from ioext_pin.sim.result import SimResult

__all__ = ["Replay", "scenario_replay", "with_probes", "ReferenceVectors", "run_controller",
           "reference_vectors", "flight_replay", "write_vectors", "read_vectors", "MAGIC"]

MAGIC = b"IOEXTV01"


@dataclass(frozen=True)
class Replay:
    """Controller inputs, one row per step.

    Attributes
    ----------
    t : (N,) times (s).
    dt : (N,) step used for the integral state (s).
    x : (N, n_x) states in the problem's layout.
    yd : (N, n_yd) desired slots in the problem's layout.
    source : what they come from (scenario, duration, status of the run).
    """

    t: np.ndarray
    dt: np.ndarray
    x: np.ndarray
    yd: np.ndarray
    source: str


def scenario_replay(law: OuterLoop, scenario: str, duration: float | None = None) -> Replay:
    """Simulate ``scenario`` (name or TOML file; Quad-IO controller) and map its states and
    desired slots onto ``law``'s layout (module docstring)."""
    from ioext_pin.export.arm import arm_replay, is_arm_law

    if is_arm_law(law):                 # an aerial manipulator: its own simulation
        t, x, yd, source, dt = arm_replay(law, scenario, duration)
        return Replay(t, np.full(len(t), dt), x, yd, source)
    replay, _ = flight_replay(law, scenario, ["controller=quad-io"]
                              + ([f"duration={duration}"] if duration else []))
    return replay


def flight_replay(law: OuterLoop, scenario: str,
                  overrides: list[str]) -> tuple[Replay, SimResult]:
    """Simulate ``scenario`` with ``overrides`` and map its states and the Quad-IO controller's
    desired slots onto ``law``'s layout (module docstring); also the run itself."""
    from ioext_pin.flightlog import references  # noqa: F401  (the log and ident kinds)
    from ioext_pin.sim import build_controller, load_scenario, simulate
    from ioext_pin.sim.setup import resolve

    setup = resolve(load_scenario(scenario, overrides))
    if not setup.reference.depends_on_time_only:
        raise ConfigError(f"{scenario}: reference vectors need a time-only reference "
                          f"(lissajous or line), got {setup.reference.kind!r}")
    run = simulate(setup)
    if len(run.t) < 2:
        raise SimulationError(f"{scenario}: the run stopped at once ({run.status})")
    controller = build_controller("quad-io", setup)
    sim_rho = controller.model.problem.relative_degree
    yd_fn = controller.desired_slots_function()
    n = len(run.t)
    sim_yd = np.asarray(yd_fn.map(n)(run.t[None, :], ca.DM.zeros(yd_fn.nnz_in(1), n),
                                     ca.DM.zeros(3, n),
                                     ca.DM.zeros(0, n))[0], float).T
    problem = law.problem
    x = np.zeros((n, problem.n))
    for j, name in enumerate(problem.state_names):
        if name in run.state_names:
            x[:, j] = run.x[:, run.state_names.index(name)]
    sim_offsets = np.concatenate([[0], np.cumsum([r + 1 for r in sim_rho])]).astype(int)
    yd = np.zeros((n, len(law.desired_slots)))
    column = 0
    for name, r in zip(problem.output_names, problem.defined_relative_degree()):
        if name in run.output_names:
            i = run.output_names.index(name)
            k = min(r, sim_rho[i]) + 1
            yd[:, column:column + k] = sim_yd[:, sim_offsets[i]:sim_offsets[i] + k]
        column += r + 1
    return Replay(run.t.copy(), np.full(n, setup.dt), x, yd,
                  f"{setup.name}, {run.t[-1]:.3f} s, {run.status}"), run


@dataclass(frozen=True)
class ReferenceVectors:
    """Inputs and expected outputs (see :func:`reference_vectors`).

    Attributes
    ----------
    inputs : the replayed inputs (probes included).
    status : (N,) expected :class:`~ioext_pin.export.controller.Status` codes.
    refs, u2 : (N, n_refs), (N, n_u2) expected outputs.
    zeta : (N, n_zeta) integral state after each step.
    """

    inputs: Replay
    status: np.ndarray
    refs: np.ndarray
    u2: np.ndarray
    zeta: np.ndarray


def _probes(law: OuterLoop, x: np.ndarray,
            yd: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Probe steps ``(x, yd, dt)`` from ``(x, yd)``: Gamma undefined (``f3 = 0``,
    ``phi = pi/2`` when the problem has those states), a NaN desired slot, a negative ``dt``."""
    names = law.problem.state_names
    out = []
    for name, value in (("f3", 0.0), ("phi", math.pi / 2)):
        if name in names:
            probe = x.copy()
            probe[names.index(name)] = value
            out.append((probe, yd, 0.001))
    bad_yd = yd.copy()
    bad_yd[0] = math.nan
    out.append((x, bad_yd, 0.001))
    out.append((x, yd, -0.001))
    return out


def with_probes(law: OuterLoop, replay: Replay) -> Replay:
    """``replay`` with probe steps (module docstring): the first before step 0, all of them
    after steps N/3 and 2N/3."""
    n = len(replay.t)
    rows: list[tuple[float, float, np.ndarray, np.ndarray]] = []
    x0, yd0, dt0 = _probes(law, replay.x[0], replay.yd[0])[0]
    rows.append((replay.t[0], dt0, x0, yd0))
    where = {n // 3, (2 * n) // 3}
    for k in range(n):
        rows.append((replay.t[k], replay.dt[k], replay.x[k], replay.yd[k]))
        if k in where:
            rows.extend((replay.t[k], dt, x, yd)
                        for x, yd, dt in _probes(law, replay.x[k], replay.yd[k]))
    t, dt, x, yd = (np.array(column) for column in zip(*rows))
    return Replay(t, dt, x, yd, replay.source + ", with probes")


def run_controller(controller: Controller, inputs: Replay) -> ReferenceVectors:
    """Reset ``controller`` and step it over every row of ``inputs``; its outputs and integral
    state after every step."""
    controller.reset()
    status, refs, u2, zeta = [], [], [], []
    for t, dt, x, yd in zip(inputs.t, inputs.dt, inputs.x, inputs.yd):
        result = controller.step(t, x, yd, dt)
        status.append(int(result.status))
        refs.append(result.refs)
        u2.append(result.u2)
        zeta.append(controller.zeta)
    n = len(status)
    return ReferenceVectors(inputs, np.array(status), np.array(refs).reshape(n, -1),
                            np.array(u2).reshape(n, -1), np.array(zeta).reshape(n, -1))


def reference_vectors(law: OuterLoop, replay: Replay) -> ReferenceVectors:
    """Expected outputs of the in-process controller over ``replay`` with probes inserted."""
    vectors = run_controller(InProcessController(law), with_probes(law, replay))
    if vectors.status[0] == Status.OK:
        raise SimulationError("the first probe state was expected to make Gamma undefined")
    if not (vectors.status == Status.OK).any():
        raise SimulationError(f"{replay.source}: Gamma is singular or undefined at every step "
                              "of the replay; no reference vectors")
    return vectors


def write_vectors(path: Path, vectors: ReferenceVectors) -> None:
    """Write ``vectors`` in the binary format of the module docstring."""
    inp = vectors.inputs
    n = len(inp.t)
    records = np.column_stack([inp.t, inp.dt, inp.x, inp.yd, vectors.status.astype(float),
                               vectors.refs, vectors.u2, vectors.zeta])
    header = np.array([1.0, n, inp.x.shape[1], inp.yd.shape[1], vectors.refs.shape[1],
                       vectors.u2.shape[1], vectors.zeta.shape[1]])
    with atomic_target(path) as tmp, open(tmp, "wb") as fh:
        fh.write(MAGIC)
        fh.write(header.astype("<f8").tobytes())
        fh.write(np.ascontiguousarray(records, dtype="<f8").tobytes())


def read_vectors(path: Path) -> ReferenceVectors:
    """Read a file written by :func:`write_vectors`."""
    raw = Path(path).read_bytes()
    if raw[:8] != MAGIC:
        raise ConfigError(f"{path}: not an ioext reference-vector file")
    header = np.frombuffer(raw, "<f8", 7, 8)
    n, n_x, n_yd, n_refs, n_u2, n_zeta = (int(v) for v in header[1:])
    width = 2 + n_x + n_yd + 1 + n_refs + n_u2 + n_zeta
    data = np.frombuffer(raw, "<f8", n * width, 64).reshape(n, width).copy()
    cuts = np.cumsum([1, 1, n_x, n_yd, 1, n_refs, n_u2])
    t, dt, x, yd, status, refs, u2, zeta = np.split(data, cuts, axis=1)
    return ReferenceVectors(Replay(t.ravel(), dt.ravel(), x, yd, str(path)),
                            status.ravel().astype(int), refs, u2, zeta)

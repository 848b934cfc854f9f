"""The certified internal controller that actually flies, when it is not the model's.

The outer loop (and the plain Quad) are built from the scenario's model platform, whose
certified internal controller uses the platform's mass and inertia and the default gains
(:meth:`ioext_pin.engine.systems.InternalController.default`). A vehicle's real internal
controller may have been certified with another model ``m_c, J_c`` and other gains ``K``
(hidden from the outer loop, which keeps assuming the model's): the scenario table::

    [internal]                    # every key optional: default the model's
    mass = 2.4                    # m_c (kg)
    inertia = [0.02, 0.021, 0.03] # J_c (kg m^2): 3 diagonal entries or a 3x3 symmetric matrix
    [internal.gains]              # K_i per primary output, orders 0 .. r_j - 1
    vx = [8.0, 12.0, 6.0]
    psi = [4.0, 4.0]

``gains`` may instead be a reading: ``gains = "default"`` (every internal polynomial ``(s +
2)^r``, :meth:`ioext_pin.engine.systems.InternalController.default`, the soft reading) or
``gains = "outer"`` (the outer loop's characteristic polynomials: the run's ``[gains]`` rows of
``vx, vy, vz, psi``, the paper's "identical parameters", Scenario 2's reading; the force task,
which flies the ``[force_task]`` gains, gives them to the internal controller too). Quad-IO's
outer loop never reads the gains: its reference assignment cancels them.

or ``internal = "FILE.toml"`` (the ``ioext-internal-controller/1`` file written by
``ioext identify``, :func:`ioext_pin.platforms.internal_file.read_model`; relative to the scenario
file, or to the current directory for ``--set``). The controller then runs
:class:`~ioext_pin.platforms.internal_model.ParametricController` (the engine's own composition
with ``m_c, J_c`` as constant states) at these numbers instead of the model's controller.

or PX4's multicopter controller (:mod:`ioext_pin.px4`, PX4 v1.15.2)::

    [internal]
    kind = "px4"
    motor_time_constant = 0.02    # s, the legacy rotors' thrust response (default 0.02)
    [internal.parameters]         # PX4's names; every other parameter keeps v1.15.2's default
    MPC_THR_HOVER = 0.46
    MC_ROLLRATE_P = 0.12

or ``parameters = "FLIGHT.ulg"``: the PX4 parameters a ULog stored at boot
(:func:`ioext_pin.flightlog.px4_log.px4_parameters_from_ulog`; relative to the scenario file).

It runs step by step outside the compiled law (:class:`ioext_pin.sim.px4_step.Px4Step`; the
pinocchio back-end), at PX4's loop rates, reading the velocity, acceleration, yaw and yaw-rate
reference slots. The Theorem 1 outer loop is not valid on top of it (its reference assignment
writes the top slots, which PX4 does not read): a Quad-IO run with it is reported
``undefined`` (the outer loop for PX4 is the composite's, :mod:`ioext_pin.px4.composite`).

What the outer loop *assumes* is a separate choice (``internal_model = "FILE.toml"`` or a
table of the same keys; ``ioext export --internal FILE``): :func:`assignment_for` builds the
reference assignment for that controller instead of the model's, so that a known (identified)
internal controller is inverted exactly.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import casadi as ca
import numpy as np

from ioext_pin.errors import ConfigError
from ioext_pin.px4.parameters import Px4Parameters
from ioext_pin.schema import INERTIA_RANGE, finite_numbers, rigid_body_problem

if TYPE_CHECKING:
    from ioext_pin.platforms.internal_model import ParametricController
    from ioext_pin.sim.model import Model

__all__ = ["InternalSpec", "internal_spec_from", "internal_controller_function",
           "assignment_for"]

OUTPUTS = ("vx", "vy", "vz", "psi")


@dataclass(frozen=True)
class InternalSpec:
    """The flying internal controller's numbers (None: the model's).

    Attributes
    ----------
    mass : m_c (kg). inertia : J_c (3x3, kg m^2, body frame) as nested tuples.
    gains : per primary output (``vx, vy, vz, psi``) the gains ``K_0 .. K_{r-1}``.
    source : where the numbers come from (file or ``"[internal]"``).
    """

    mass: float | None = None
    inertia: tuple[tuple[float, ...], ...] | None = None
    gains: tuple[tuple[float, ...], ...] | None = None
    source: str = "[internal]"
    #: ``"outer"``: :attr:`gains` are the run's outer-loop rows (:meth:`with_outer_gains`)
    reading: str = "default"

    #: PX4's controller flies instead of the certified class (``kind = "px4"``)
    px4: Px4Parameters | None = None
    #: the legacy rotors' second-order thrust response (s), px4 kind only
    motor_time_constant: float = 0.02

    READINGS: ClassVar[tuple[str, ...]] = ("default", "outer")

    def with_outer_gains(self, rows: Sequence[Sequence[float]]) -> InternalSpec:
        """The spec with the outer loop's rows as gains when its reading is ``"outer"``."""
        if self.reading != "outer":
            return self
        return dataclasses.replace(self, gains=tuple(tuple(map(float, r)) for r in rows))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        if self.px4 is not None:
            return dict(self.px4.to_dict(), motor_time_constant=self.motor_time_constant)
        return {"mass": self.mass, "inertia": None if self.inertia is None else
                [list(r) for r in self.inertia],
                "gains": None if self.gains is None else dict(zip(OUTPUTS, map(list, self.gains))),
                "reading": self.reading, "source": self.source}


def _from_file(path: Path) -> InternalSpec:
    from ioext_pin.platforms.internal_file import read_model

    model = read_model(path)
    return InternalSpec(float(model.mass), tuple(tuple(map(float, r)) for r in model.inertia),
                        tuple(tuple(r) for r in model.gain_rows()), str(path))


def internal_spec_from(value: Any, base_dir: str | Path = "",
                       key: str = "internal") -> InternalSpec:
    """The spec of a scenario's ``internal`` (or ``internal_model``: ``key``) value: a table
    (module docstring) or a file name."""
    if isinstance(value, str):
        path = Path(value)
        return _from_file(path if path.is_absolute() else Path(base_dir or ".").resolve() / path)
    if not isinstance(value, Mapping):
        raise ConfigError(f"{key} must be a table or a model file name, got {value!r}")
    if "kind" in value:
        if key != "internal":
            raise ConfigError(f"{key}.kind: the outer loop cannot assume PX4's controller "
                              "(the loop for PX4 is the composite's: ioext check --internal px4); "
                              "fly it with [internal] kind = \"px4\"")
        return _px4_spec(value, key, base_dir)
    unknown = sorted(set(value) - {"mass", "inertia", "gains"})
    if unknown:
        raise ConfigError(f"unknown key '{key}.{unknown[0]}' (known: gains, inertia, mass)")
    mass = inertia = gains = None
    if "mass" in value:
        mass = finite_numbers(f"{key}.mass", [value["mass"]])[0]
        problem = rigid_body_problem(mass, np.eye(3))
        if problem is not None:
            raise ConfigError(f"{key}.{problem}")
    if "inertia" in value:
        raw = value["inertia"]
        J = (np.diag(finite_numbers(f"{key}.inertia", raw))
             if raw and not isinstance(raw[0], list)
             else np.array([finite_numbers(f"{key}.inertia", r) for r in raw]))
        if J.shape != (3, 3) or rigid_body_problem(1.0, J) is not None:
            raise ConfigError(f"{key}.inertia must be 3 positive diagonal entries or a 3x3 "
                              "symmetric positive definite matrix (kg m^2; principal moments "
                              f"in [{INERTIA_RANGE[0]:g}, {INERTIA_RANGE[1]:g}])")
        inertia = tuple(tuple(map(float, r)) for r in J)
    reading = "default"
    if isinstance(value.get("gains"), str):
        reading = value["gains"]
        if reading not in InternalSpec.READINGS:
            raise ConfigError(f"{key}.gains must be one of {', '.join(InternalSpec.READINGS)} "
                              f"or a table of rows, got {reading!r}")
    elif "gains" in value:
        table = value["gains"]
        if not isinstance(table, Mapping) or set(table) - set(OUTPUTS):
            raise ConfigError(f"{key}.gains must be a table with keys among "
                              f"{', '.join(OUTPUTS)}")
        gains = tuple(tuple(finite_numbers(f"{key}.gains.{y}", table[y])) if y in table else ()
                      for y in OUTPUTS)
    return InternalSpec(mass, inertia, gains, reading=reading)


def _px4_spec(value: Mapping[str, Any], key: str, base_dir: str | Path) -> InternalSpec:
    """The spec of an ``[internal]`` table with ``kind`` (module docstring)."""
    if value["kind"] != "px4":
        raise ConfigError(f"{key}.kind must be \"px4\" (or absent: the certified class), got "
                          f"{value['kind']!r}")
    unknown = sorted(set(value) - {"kind", "parameters", "motor_time_constant"})
    if unknown:
        raise ConfigError(f"unknown key '{key}.{unknown[0]}' for kind = \"px4\" (known: "
                          "kind, motor_time_constant, parameters)")
    table = value.get("parameters", {})
    tau = finite_numbers(f"{key}.motor_time_constant", [value.get("motor_time_constant", 0.02)])[0]
    if not 1e-3 <= tau <= 1.0:
        raise ConfigError(f"{key}.motor_time_constant must be in [0.001, 1] s, got {tau:g}")
    if isinstance(table, str):                 # a ULog: the parameters it stored at boot
        if ULOG_PARAMETERS is None:
            raise ConfigError(f"{key}.parameters = {table!r}: reading PX4 parameters from a "
                              "ULog needs the flight-log reader (load the scenario with "
                              "ioext_pin.studies.setup)")
        path = Path(table)
        path = path if path.is_absolute() else Path(base_dir or ".").resolve() / path
        return InternalSpec(px4=ULOG_PARAMETERS(path), motor_time_constant=tau,
                            source=str(path))
    if not isinstance(table, Mapping):
        raise ConfigError(f"{key}.parameters must be a table of PX4 parameters or a ULog file")
    params = Px4Parameters.from_mapping(table, "[internal.parameters]" if table else "defaults",
                                        f"{key}.parameters")
    return InternalSpec(px4=params, motor_time_constant=tau)


#: The reader of the PX4 parameters a ULog stored at boot (``[internal] parameters =
#: "FILE.ulg"``), registered by :mod:`ioext_pin.flightlog.px4_log` (a layer above this one).
ULOG_PARAMETERS: Callable[[Path], Px4Parameters] | None = None


@lru_cache(maxsize=8)
def _parametric(model: Model) -> ParametricController:
    from ioext_pin.platforms.internal_model import ParametricController

    return ParametricController.build(model.platform, inertia="full")


@lru_cache(maxsize=64)
def internal_controller_function(model: Model, spec: InternalSpec | None) -> ca.Function:
    """``(x1, refs) -> v1``: the flying internal controller of ``model`` (the model's own when
    ``spec`` is None or sets nothing)."""
    from ioext_pin.engine.systems import InternalController

    default = model.problem.internal_controller
    if spec is not None and spec.px4 is not None:
        # PX4 has memory and its own rates: Px4Step computes v1 outside the law (these zeros
        # are replaced at every step; the compiled back-end refuses such a controller)
        x1 = ca.SX.sym("x1", model.problem.system.n1)
        refs = ca.SX.sym("refs", default.function().size1_in(1))
        return ca.Function("internal_controller_px4_outside", [x1, refs],
                           [ca.SX.zeros(default.function().size1_out(0))], ["x1", "refs"],
                           ["v1"])
    if spec is None or (spec.mass is None and spec.inertia is None and not spec.gains):
        return default.function()
    if spec.mass is None and spec.inertia is None and spec.gains:  # other gains: engine's own
        rows = [list(spec.gains[i]) if spec.gains[i] else list(default.gains[i])
                for i in range(len(default.gains))]
        return InternalController(model.problem.system, rows).function()
    platform = model.platform
    if model.problem.system.n1 != 14 or tuple(model.problem.rho1) != (3, 3, 3, 2):
        raise ConfigError(f"{platform.name}: [internal] needs the quadrotor structure "
                          f"(rho1 = 3, 3, 3, 2)")
    rows = [list(spec.gains[i]) if spec.gains and spec.gains[i] else list(default.gains[i])
            for i in range(len(OUTPUTS))]
    gains = InternalController(model.problem.system, rows).gains_vector   # Hurwitz-checked
    J = np.asarray(spec.inertia if spec.inertia is not None else platform.inertia, float)
    mass = spec.mass if spec.mass is not None else float(platform.mass)
    par = _parametric(model)
    x1 = ca.SX.sym("x1", 14)
    refs = ca.SX.sym("refs", par.fn.size1_in(1))
    v1 = par.fn(x1, refs, ca.DM(gains), ca.DM(par.model_vector(mass, J)))
    return ca.Function("internal_controller_flying", [x1, refs], [v1], ["x1", "refs"], ["v1"])


def assignment_for(model: Model, flying: ca.Function) -> ca.Function:
    """``(x, u1) -> refs``: the reference assignment that makes the internal controller
    ``flying`` (``(x1, refs) -> v1``, e.g. an identified model) output exactly the ``v1`` the
    model's own controller outputs under the model's assignment
    (``problem.reference_assignment_fn``), so the loop is the model's compact system again.

    The lower slots stay the model's (``y1^(i)``); the top slot of every primary output is
    corrected through the controller's affine dependence on it: ``r_top = r0_top +
    (d v1 / d r_top)^-1 (v1_model - flying(x1, r0))``, exact because ``v1`` is affine in the
    top slots (``d v1 / d r_top = A_c^-1``). ``x`` is the controller's (CoM) state.
    """
    problem = model.problem
    x, u1 = ca.SX.sym("x", problem.n), ca.SX.sym("u1", problem.p1)
    x1 = x[:problem.system.n1]
    r0 = problem.reference_assignment_fn(x, u1)
    v1_model = problem.internal_controller.function()(x1, r0)
    top = np.cumsum([r + 1 for r in problem.rho1]) - 1
    r_top = ca.SX.sym("r_top", len(top))
    refs = ca.vertcat(*[r_top[list(top).index(i)] if i in top else r0[i]
                        for i in range(r0.numel())])
    v1 = flying(x1, refs)
    jac = ca.substitute(ca.jacobian(v1, r_top), r_top, r0[list(top)])
    v1_r0 = ca.substitute(v1, r_top, r0[list(top)])
    corrected = r0[list(top)] + ca.solve(jac, v1_model - v1_r0)
    assigned = ca.substitute(refs, r_top, corrected)
    return ca.Function("reference_assignment_for_internal", [x, u1], [assigned], ["x", "u1"],
                       ["refs"])

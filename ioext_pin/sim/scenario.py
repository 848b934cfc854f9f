"""Scenario files (TOML) loaded into frozen dataclasses, with ``KEY=VALUE`` overrides.

A scenario file has top-level run settings and a few tables (every key optional, defaults are the
paper's set-up)::

    name = "scenario1"  controller = "quad-io"   # "quad" | "quad-io" | "both" | "quad-io-px4"
    baseline = ""                 # a controller expected to fail (Scenario 2: "quad")
    platform = "quad_io"          # the controllers' model: bundled name or platform file
    plant = ""                    # the true plant (default "": the same platform)
    duration = 40.0  dt = 0.001   backend = "compiled"     # or "pinocchio"
    substeps = 1                  # RK4 steps of dt / substeps per control step (stiff contact)
    noise = true  ref_perturbation = true  integral = false  saturation = false
    integral_outputs = "all"      # with integral = true: "all" or names, e.g. "vz"
    mass_mismatch = 0.0           # Delta m of the true plant
    inertia_mismatch = 0.0        # ||Delta J|| (spectral norm); direction drawn from the seed
    seed = 0
    [noise_model]  q, k, discretisation, units = "absolute" | "relative",
                   [noise_model.channels] f3, tau_x, ..., f1, torque, auxiliary (per channel)
    [perturbation]  eps
    [realism]  motor_time_constant, delay, drag_linear, drag_quadratic, rotor_drag,
               estimator_time_constant, estimator_noise   (the truer plant, all off),
               [realism.motor_time_constants] ROTOR = s   (per rotor)
    [initial]  position, velocity, rpy, omega
    [reference]  kind = "lissajous" (amplitude, frequency) | "line" (velocity) | "force", yaw
    [limits]  max_attitude_deg, max_attitude_error_deg, max_speed, max_velocity_error,
              max_condition, max_thrust_outside_fraction, max_thrust_excess
    [gains]  velocity = [L0, L1, L2], attitude = [L0, L1], OUTPUT = [...]   (Quad-IO outer loop)
    [internal]  mass, inertia, gains = "default" | "outer" | [internal.gains] rows, or
                internal = "FILE.toml" (the certified internal controller that flies)
    [force_task]  velocity, attitude, force, approach_speed, ...   (the force task's settings)
    [px4_outer]  pole, rate_hz, substeps   (controller = "quad-io-px4": the exact loop over PX4)
    [wall]  normal, offset, stiffness, damping, friction, friction_velocity   (contact runs only)
    [arm]  line, line_start, line_duration, follow_base, reach_fraction   (aerial manipulators:
           the arm's motion)
    [arm_wall]  force, approach_start, approach_duration, force_gain, joint_stiffness,
                joint_damping   (aerial manipulators: the end effector pushing the [wall])

Every relative path in a scenario file (``platform``, ``plant``, ``controller_library``,
``internal``, ``internal_model``, ``reference.file``) is relative to the file's folder; one given
with ``--set``, to the current folder. A bundled platform name (``quad_io``, ``quad_io_tool``,
``quad_io_tool_tip``, ...) is the bundled platform unless written as a path (``./quad_io.toml``).
The files are loaded by :func:`ioext_pin.sim.setup.resolve`, once. The mismatch keys apply on top of
the true plant.
Overrides use dotted keys (``reference.amplitude=2``, ``wall.stiffness=5e3``); values are TOML
literals, bare words are strings; an override of ``reference.kind`` drops the file's
``[reference]`` keys that the new kind does not have. Unknown keys (a key of another reference kind
is one), wrong
types, out-of-range values and gains whose error polynomials are not Hurwitz raise
:class:`ConfigError`.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from ioext_pin.engine.tracking import TrackingGains
from ioext_pin.errors import ConfigError
from ioext_pin.inputs import missing_path_problem, parse_toml, read_text_file
from ioext_pin.platforms.files import BUNDLED_MANIPULATORS
from ioext_pin.platforms.model import BUNDLED_PLATFORMS, platform_path
from ioext_pin.schema import did_you_mean, finite_numbers, toml_value
from ioext_pin.sim.arm_reference import ArmMotion, ArmWallTask
from ioext_pin.sim.contact import Wall
from ioext_pin.sim.internal import InternalSpec, internal_spec_from
from ioext_pin.sim.noise import ActuationNoise, ReferencePerturbation
from ioext_pin.sim.realism import PlantDynamics
from ioext_pin.sim.reference import REFERENCE_KINDS, ForceLaw, ForceReference, Reference

__all__ = ["Scenario", "InitialState", "Limits", "Gains", "ForceTask", "Px4Outer",
           "load_scenario", "scenario_from_dict", "BUNDLED_SCENARIOS",
           "CONTROLLER_NAMES", "BACKENDS", "scenario_keys"]

BUNDLED_SCENARIOS = ("scenario1", "scenario2", "ident", "arm_hold", "arm_wall")
CONTROLLER_NAMES = ("quad", "quad-io", "quad-io-px4")
#: what ``controller = "both"`` runs
BOTH = ("quad", "quad-io")
BACKENDS = ("compiled", "pinocchio")


@dataclass(frozen=True)
class InitialState:
    """Initial body state: position (m, world), velocity (m/s, world), RPY (rad), body rates
    (rad/s) of the body origin. Actuators start trimmed: ``f3 = m g`` of the true plant, the
    auxiliary thrusts and every rate 0."""

    position: tuple[float, float, float] = (0.0, 0.0, 10.0)
    velocity: tuple[float, float, float] = (0.0, 1.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    omega: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def state(self, weight: float, state_names: Sequence[str]) -> np.ndarray:
        """The initial condition in the layout ``state_names`` with ``f3`` at ``weight`` (N)."""
        x = np.zeros(len(state_names))
        index = {n: i for i, n in enumerate(state_names)}
        for names, values in ((("px", "py", "pz"), self.position),
                              (("vx", "vy", "vz"), self.velocity),
                              (("phi", "theta", "psi"), self.rpy),
                              (("wx", "wy", "wz"), self.omega)):
            for n, v in zip(names, values):
                x[index[n]] = v
        x[index["f3"]] = weight
        return x


@dataclass(frozen=True)
class Gains:
    """Outer-loop (Quad-IO) tracking gains ``L_0..L_{r-1}`` (order-``k`` error first), matched
    to the model's outputs BY NAME (:meth:`tracking`): ``velocity`` for ``vx, vy, vz``,
    ``attitude`` for ``psi`` and the angle outputs ``phi, theta``; ``outputs`` gives one
    output its own row (the ``[gains]`` key of that output's name, e.g. ``tip_px = [27, 27, 9]``;
    it takes precedence over the groups). An output in no group and without its own row gets
    :func:`ioext_pin.engine.tracking.default_gains` of its relative degree (the paper's gains
    for degrees 2 and 3, else ``(s + 3)^r``). Defaults: the paper's ``30, 20, 7.5`` and
    ``32, 15``. The internal controller's gains are fixed (certified) and not set here."""

    velocity: tuple[float, float, float] = (30.0, 20.0, 7.5)
    attitude: tuple[float, float] = (32.0, 15.0)
    outputs: tuple[tuple[str, tuple[float, ...]], ...] = ()

    #: output names each group applies to
    GROUPS: ClassVar[dict[str, tuple[str, ...]]] = {"velocity": ("vx", "vy", "vz"),
                                                    "attitude": ("psi", "phi", "theta")}

    def row(self, name: str, relative_degree: int, where: str = "gains") -> tuple[float, ...]:
        """The gain row of output ``name`` (:class:`ConfigError` when its length is not the
        output's relative degree)."""
        from ioext_pin.engine.tracking import default_gains

        own = dict(self.outputs)
        if name in own:
            row, key = own[name], f"{where}.{name}"
        else:
            group = next((g for g, members in self.GROUPS.items() if name in members), None)
            if group is None:
                return default_gains(relative_degree)
            row, key = getattr(self, group), f"{where}.{group}"
        if len(row) != relative_degree:
            raise ConfigError(f"{key} has {len(row)} gains but output {name} has relative "
                              f"degree {relative_degree}")
        return tuple(row)

    def tracking(self, output_names: Sequence[str], relative_degree: Sequence[int], *,
                 integral: bool | Sequence[str] = False, where: str = "gains") -> TrackingGains:
        """The engine's :class:`~ioext_pin.engine.tracking.TrackingGains` for these outputs
        (integral action with the default integral gains on all of them when ``integral`` is
        True, on the named outputs when it is a sequence of names)."""
        from ioext_pin.errors import GainError

        unknown = sorted(set(dict(self.outputs)) - set(output_names))
        if unknown:
            raise ConfigError(f"{where}.{unknown[0]}: the model has no output {unknown[0]} "
                              f"(outputs: {', '.join(output_names)})")
        rows = tuple(self.row(n, int(r), where) for n, r in zip(output_names, relative_degree))
        try:
            gains = TrackingGains(tuple(output_names), rows)
            chosen = (output_names if integral is True else () if integral is False
                      else tuple(integral))
            return gains.with_integral(chosen)
        except GainError as exc:
            raise ConfigError(str(exc)) from None


@dataclass(frozen=True)
class ForceTask(Gains, ForceLaw):
    """The ``[force_task]`` table: the force task's outer-loop gains (used in place of
    ``[gains]`` by :func:`ioext_pin.studies.paper.force_task_scenario`, with integral action on
    all outputs) and the force law's constants (:class:`~ioext_pin.sim.reference.ForceLaw`,
    also the defaults of a ``[reference]`` of kind ``"force"``). Default gains: ``(s + 6)^3`` for
    the velocities (thrust loop ``s^2 + 18 s + 108``, 10 rad/s: the torque noise's effect on the
    pushing force ``~ m g tau / (J L_1)`` is 5x smaller than with the paper's ``L_1 = 20``) and
    ``(s + 10)^2`` for the angles (attitude stiffness ``J L_0 = 2.07`` N m/rad: tilt under the
    0.028 N m torque noise ~0.1 deg). ``force_sensor``: the controllers measure the contact
    force (a force sensor the paper does not mention: the wrench feedforward and the force
    law's ``F_n``); ``false`` flies the same law blind (``F_n = 0`` to the controller)."""

    TABLE: ClassVar[str] = "force_task"

    velocity: tuple[float, float, float] = (216.0, 108.0, 18.0)
    attitude: tuple[float, float] = (100.0, 20.0)
    force_sensor: bool = True

    def __post_init__(self) -> None:
        self.check_law()

    def gains(self) -> Gains:
        """The task's gains as a plain :class:`Gains` (the force-task run's ``gains``)."""
        return Gains(velocity=self.velocity, attitude=self.attitude, outputs=self.outputs)

    def reference(self, velocity: tuple[float, float, float] = (0.0, 3.0, 0.0),
                  yaw: float = 0.0) -> ForceReference:
        """The force reference with this task's law, tangential ``velocity`` and ``yaw``."""
        return ForceReference(velocity=velocity, yaw=yaw, **self.law_values())


def _check_gains(where: str, gains: Gains) -> None:
    """:class:`ConfigError` unless the error polynomials of ``gains`` are Hurwitz (the default
    integral gain of :func:`ioext_pin.engine.tracking.default_integral_gain` keeps them Hurwitz;
    the control law checks the augmented polynomials again)."""
    from ioext_pin.engine.tracking import hurwitz_roots_check
    from ioext_pin.errors import GainError

    rows = [("velocity", gains.velocity), ("attitude", gains.attitude)] + list(gains.outputs)
    for key, row in rows:
        try:
            hurwitz_roots_check(f"{where}.{key}", row)
        except GainError as exc:
            raise ConfigError(str(exc)) from None


@dataclass(frozen=True)
class Limits:
    """When a run stops (:mod:`ioext_pin.sim.status`): ``|phi|, |theta|`` (deg; the RPY chart
    ends at 90), the wrapped attitude tracking error of yaw, roll and pitch (deg; 180 = off),
    speed (m/s), the velocity tracking error ``|v - v_d|`` (m/s, norm over ``vx, vy, vz``: a
    model that is far from the plant, e.g. a 3.5 kg airframe flown with a 2.25 kg model, keeps a
    3.6 m/s sink error and falls; the paper's robustness study, ``|dm| <= 0.1``, stays below
    0.7 m/s), and the condition number of the decoupling matrix beyond which the run is called
    singular; then the thrust feasibility of a completed run: the share of samples a rotor's
    demanded thrust may spend outside its range, and how far beyond it (share of the range's
    width), before the run is infeasible."""

    max_attitude_deg: float = 85.0
    max_attitude_error_deg: float = 180.0
    max_speed: float = 50.0
    max_velocity_error: float = 2.0
    max_condition: float = 1.0e8
    max_thrust_outside_fraction: float = 0.02
    max_thrust_excess: float = 0.1


@dataclass(frozen=True)
class Px4Outer:
    """The exact outer loop over PX4 (``controller = "quad-io-px4"``,
    :mod:`ioext_pin.sim.px4_outer`): tracking poles at ``-pole`` (1/s, every output's error
    polynomial ``(s + pole)^rho_i``), the loop's tick rate ``rate_hz`` (Hz, a whole number of
    steps ``dt`` per tick) and its mirror's RK4 steps per half tick ``substeps``; in the force
    task, whether the loop feeds the measured contact force's rate forward (``contact_rate``,
    a backward difference over a tick; false: the force held over the tick)."""

    pole: float = 6.0
    rate_hz: float = 250.0
    substeps: int = 4
    contact_rate: bool = True

    def check(self, dt: float | None = None) -> None:
        """:class:`ConfigError` naming the first key out of its range; with ``dt`` (s), also
        when a tick is not a whole number of steps."""
        if not 0.0 < self.pole <= 1.0e3:
            raise ConfigError(f"px4_outer.pole must be in (0, 1000] 1/s, got {self.pole!r}")
        if not 0.0 < self.rate_hz <= 1.0e4:
            raise ConfigError(f"px4_outer.rate_hz must be in (0, 10000] Hz, got "
                              f"{self.rate_hz!r}")
        if not 1 <= self.substeps <= 100:
            raise ConfigError(f"px4_outer.substeps must be in [1, 100], got {self.substeps!r}")
        if dt is not None:
            self.ticks(dt)

    def ticks(self, dt: float) -> int:
        """Simulator steps of ``dt`` (s) per tick; :class:`ConfigError` unless whole and >= 1."""
        ticks = 1.0 / (self.rate_hz * dt)
        if abs(ticks - round(ticks)) > 1e-9 * ticks or round(ticks) < 1:
            raise ConfigError(f"px4_outer.rate_hz = {self.rate_hz:g} Hz is not 1 / (dt = "
                              f"{dt * 1e3:g} ms times a whole number)")
        return int(round(ticks))


@dataclass(frozen=True)
class Scenario:
    """A complete, validated simulation set-up (see the module docstring for the keys)."""

    name: str = "custom"
    description: str = ""
    controller: str = "quad-io"
    #: the controller whose runs are the comparison the scenario expects to fail (Scenario 2's
    #: plain Quad): reported, not counted in ``simulate``'s exit code (``--strict`` counts them)
    baseline: str = ""
    platform: str = "quad_io"
    plant: str = ""
    duration: float = 40.0
    dt: float = 0.001
    substeps: int = 1
    backend: str = "compiled"
    noise: bool = True
    ref_perturbation: bool = True
    mass_mismatch: float = 0.0
    inertia_mismatch: float = 0.0
    integral: bool = False
    integral_outputs: str = "all"
    saturation: bool = False
    seed: int = 0
    noise_model: ActuationNoise = field(default_factory=ActuationNoise)
    perturbation: ReferencePerturbation = field(default_factory=ReferencePerturbation)
    realism: PlantDynamics = field(default_factory=PlantDynamics)
    initial: InitialState = field(default_factory=InitialState)
    reference: Reference = field(default_factory=lambda: REFERENCE_KINDS["lissajous"]())
    limits: Limits = field(default_factory=Limits)
    gains: Gains = field(default_factory=Gains)
    force_task: ForceTask = field(default_factory=ForceTask)
    #: the exact outer loop over PX4's settings (``controller = "quad-io-px4"``)
    px4_outer: Px4Outer = field(default_factory=Px4Outer)
    wall: Wall | None = None
    #: the arm's motion (aerial manipulators, ``ioext_pin.sim.arm_reference``)
    arm: ArmMotion = field(default_factory=ArmMotion)
    #: the end effector pushing the wall (aerial manipulators, ``ioext_pin.sim.arm_wall``)
    arm_wall: ArmWallTask = field(default_factory=ArmWallTask)
    #: folder of an exported library flying the Quad-IO loop
    #: (``ioext_pin.export.sim_controller``), or ""
    controller_library: str = ""
    #: the flying internal controller when it is not the model's (``ioext_pin.sim.internal``)
    internal: InternalSpec | None = None
    #: the internal controller the Quad-IO outer loop is built for (default: the model's)
    internal_model: InternalSpec | None = None
    base_dir: str = ""

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLER_NAMES + ("both",):
            raise ConfigError(f"controller must be quad, quad-io, quad-io-px4 or both, got "
                              f"{self.controller!r}")
        if self.baseline not in CONTROLLER_NAMES + ("",):
            raise ConfigError(f"baseline must be \"\", quad or quad-io, got {self.baseline!r}")
        if self.backend not in BACKENDS:
            raise ConfigError(f"backend must be one of {', '.join(BACKENDS)}, got {self.backend!r}")
        if self.reference.needs_wall and self.wall is None:
            raise ConfigError(f"reference.kind = '{self.reference.kind}' needs a [wall] table")
        if not 0.0 < self.dt <= 0.1:
            raise ConfigError(f"dt must be in (0, 0.1] s, got {self.dt}")
        if not 1 <= self.substeps <= 1000:
            raise ConfigError(f"substeps must be in [1, 1000], got {self.substeps}")
        if not self.dt <= self.duration <= 1.0e5:
            raise ConfigError(f"duration must be in [dt, 1e5] s, got {self.duration}")
        if not abs(self.mass_mismatch) < 1.0:
            raise ConfigError(f"mass_mismatch must satisfy |dm| < 1, got {self.mass_mismatch}")
        if not 0.0 <= self.inertia_mismatch < 1.0:
            raise ConfigError(f"inertia_mismatch (||dJ||) must be in [0, 1), got "
                              f"{self.inertia_mismatch}")
        if self.seed < 0:
            raise ConfigError(f"seed must be >= 0, got {self.seed}")
        for limit in dataclasses.fields(Limits):
            value = getattr(self.limits, limit.name)
            if not value > 0.0:
                unit = _KEY_DOCS[f"limits.{limit.name}"][0]
                raise ConfigError(f"limits.{limit.name} must be > 0"
                                  f"{'' if unit == '-' else f' {unit}'}, got {value}")
        _check_gains("gains", self.gains)
        _check_gains("force_task", self.force_task)
        self.px4_outer.check(self.dt if "quad-io-px4" in self.controllers else None)
        self.realism.delay_steps(self.dt)          # a whole number of control steps
        if not self.integral_outputs.strip():
            raise ConfigError("integral_outputs must be \"all\" or output names separated by "
                              "commas (e.g. \"vz\")")

    def integral_names(self, output_names: Sequence[str]) -> tuple[str, ...]:
        """The outputs that carry integral action (none unless ``integral``; ``integral_outputs``
        ``"all"`` or comma-separated names); :class:`ConfigError` for a name the model lacks."""
        if not self.integral:
            return ()
        if self.integral_outputs.strip() == "all":
            return tuple(output_names)
        names = tuple(n.strip() for n in self.integral_outputs.split(",") if n.strip())
        unknown = [n for n in names if n not in output_names]
        if unknown:
            raise ConfigError(f"integral_outputs: the model has no output {unknown[0]} "
                              f"(outputs: {', '.join(output_names)})")
        return names

    @property
    def controllers(self) -> tuple[str, ...]:
        """The controllers this scenario runs (``"both"`` = Quad then Quad-IO)."""
        return BOTH if self.controller == "both" else (self.controller,)

    @property
    def steps(self) -> int:
        """Number of integration steps."""
        return int(round(self.duration / self.dt))

    def _resolve(self, name: str) -> Path:
        return platform_path(name, self.base_dir or ".")

    @property
    def platform_path(self) -> Path:
        """The controllers' model platform file."""
        return self._resolve(self.platform)

    @property
    def library_path(self) -> Path:
        """The exported library's folder (``controller_library``, relative to the scenario
        file's folder like the platform; given with ``--set``, to the current folder)."""
        return (Path(self.base_dir or ".") / self.controller_library).resolve()

    @property
    def plant_path(self) -> Path:
        """The true plant's platform file (``plant``, default the model's)."""
        return self._resolve(self.plant or self.platform)

    def replace(self, **changes: Any) -> Scenario:
        """A copy with top-level fields changed (validated again); :class:`ConfigError` (one
        line, the closest key) for a key that is not a field (nested keys: ``load_scenario``'s
        dotted overrides, or ``replace(wall=...)`` with a whole table)."""
        fields = tuple(f.name for f in dataclasses.fields(self) if f.init)
        for key in changes:
            if key not in fields:
                raise ConfigError(f"Scenario.replace: unknown key {key!r}"
                                  f"{did_you_mean(key, fields)}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready configuration (platform files as written; resolved:
        :meth:`ioext_pin.sim.setup.Setup.to_dict`)."""
        out = dataclasses.asdict(self)
        out.pop("base_dir")
        out["reference"] = {"kind": self.reference.kind, **out["reference"]}
        out["gains"]["outputs"] = {k: list(v) for k, v in self.gains.outputs}
        out["force_task"]["outputs"] = {k: list(v) for k, v in self.force_task.outputs}
        out["noise_model"]["channels"] = dict(self.noise_model.channels)
        out["realism"]["motor_time_constants"] = dict(self.realism.motor_time_constants)
        out["scenario"] = out.pop("name")
        return out


def _relative_to(base_dir: str | Path, value: str) -> str:
    """``value`` (a path) against ``base_dir`` when it is relative."""
    return value if Path(value).is_absolute() else str(Path(base_dir or ".") / value)


def _path_keys() -> set[str]:
    """The keys whose values name files or folders (the bundled platform names aside)."""
    return {"platform", "plant", "controller_library", "internal", "internal_model"} | {
        f"reference.{k}" for cls in REFERENCE_KINDS.values() for k in cls.PATH_KEYS}


def _override_path(key: str, value: Any) -> Any:
    """A ``--set`` value of a path key made absolute against the current folder (a path in a
    file is relative to the file's folder; one on the command line to where it was typed);
    a bundled platform name stays a name."""
    if (not isinstance(value, str) or not value or key not in _path_keys()
            or (key in ("platform", "plant")
                and (value in BUNDLED_PLATFORMS or value in BUNDLED_MANIPULATORS))):
        return value
    return _relative_to(Path.cwd(), value)


def _parse_value(text: str) -> Any:
    try:
        return parse_toml(f"v = {text}", "--set value")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _set(table: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split(".")
    for part in parts[:-1]:
        sub = table.setdefault(part, {})
        if not isinstance(sub, dict):
            raise ConfigError(f"--set {key}: '{part}' is not a table")
        table = sub
    table[parts[-1]] = value


def _coerce(where: str, default: Any, value: Any) -> Any:
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {value!r}")
        return value
    if isinstance(default, int) and not isinstance(default, bool):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where} must be an integer, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{where} must be finite, got {value!r}")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{where} must be a string, got {value!r}")
        return value
    if isinstance(default, tuple):
        return finite_numbers(where, value, len(default))
    raise ConfigError(f"{where}: unsupported setting")


def _build(cls: type, table: Mapping[str, Any], where: str, skip: Iterable[str] = (),
           defaults: Any = None) -> Any:
    defaults = cls() if defaults is None else defaults
    names = {f.name for f in dataclasses.fields(cls)} - set(skip)
    unknown = sorted(set(table) - names)
    if unknown:
        raise ConfigError(f"unknown key '{where}{unknown[0]}'"
                          f"{did_you_mean(unknown[0], sorted(names))} "
                          f"(known: {', '.join(sorted(names))})")
    values = {k: _coerce(f"{where}{k}", getattr(defaults, k), v) for k, v in table.items()}
    return dataclasses.replace(defaults, **values)


def _build_gains(cls: type, table: Mapping[str, Any], where: str) -> Gains:
    """``[gains]`` / ``[force_task]``: the group keys, the force law's keys, and one row per
    other key (an output's own gains)."""
    fields = {f.name for f in dataclasses.fields(cls)} - {"outputs"}
    own = {}
    for key, value in table.items():
        if key in fields:
            continue
        if (not isinstance(value, list) or not value
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)):
            raise ConfigError(f"unknown key '{where}{key}'{did_you_mean(key, sorted(fields))} "
                              f"(known: {', '.join(sorted(fields))}, or an output name with a "
                              "list of gains)")
        own[key] = finite_numbers(f"{where}{key}", value)
    built = _build(cls, {k: v for k, v in table.items() if k in fields}, where)
    return dataclasses.replace(built, outputs=tuple(sorted(own.items())))


def _build_reference(table: Mapping[str, Any], force_task: ForceTask,
                     base_dir: str | Path = "") -> Reference:
    """``[reference]``: the class of its ``kind``; a force reference's law defaults to the
    ``[force_task]`` constants; its file keys (``PATH_KEYS``) relative to ``base_dir``."""
    table = dict(table)
    kind = table.pop("kind", "lissajous")
    if kind not in REFERENCE_KINDS:
        raise ConfigError(f"reference.kind must be one of {', '.join(REFERENCE_KINDS)}, "
                          f"got {kind!r}")
    cls = REFERENCE_KINDS[kind]
    for key in cls.PATH_KEYS:
        if isinstance(table.get(key), str) and table[key]:
            table[key] = _relative_to(base_dir, table[key])
    defaults = force_task.reference() if cls is ForceReference else cls()
    own = {f.name for f in dataclasses.fields(cls)}
    for key in table:
        if key not in own:
            other = [k for k, c in REFERENCE_KINDS.items()
                     if key in {f.name for f in dataclasses.fields(c)}]
            if other:
                raise ConfigError(f"reference.{key} is a key of kind {' / '.join(other)}, not "
                                  f"of kind '{kind}'")
    return _build(cls, table, "reference.", defaults=defaults)


_TABLES = {"perturbation": ReferencePerturbation, "initial": InitialState, "limits": Limits,
           "wall": Wall, "arm": ArmMotion, "arm_wall": ArmWallTask, "px4_outer": Px4Outer}


#: tables with a sub-table of named numbers (``[noise_model.channels]``: noise channels,
#: ``[realism.motor_time_constants]``: rotors), checked against the vehicle when a run starts
_NAMED = {"noise_model": (ActuationNoise, "channels", "channel"),
          "realism": (PlantDynamics, "motor_time_constants", "rotor")}


def _build_named(key: str, table: Mapping[str, Any]) -> Any:
    """A table of :data:`_NAMED`: its keys and its sub-table of ``name = number``."""
    cls, sub, what = _NAMED[key]
    table = dict(table)
    named = table.pop(sub, {})
    if not isinstance(named, dict):
        raise ConfigError(f"'{key}.{sub}' must be a table ({what} = value)")
    own = []
    for name, value in named.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
                value):
            raise ConfigError(f"{key}.{sub}.{name} must be a finite number, got {value!r}")
        own.append((name, float(value)))
    built = _build(cls, table, f"{key}.", skip=(sub,))
    return dataclasses.replace(built, **{sub: tuple(sorted(own))})


def _table(raw: dict[str, Any], key: str) -> dict[str, Any] | None:
    if key not in raw:
        return None
    sub = raw.pop(key)
    if not isinstance(sub, dict):
        raise ConfigError(f"'{key}' must be a table")
    return sub


def scenario_from_dict(raw: Mapping[str, Any], base_dir: str | Path = "") -> Scenario:
    """Validate a raw (TOML) mapping into a :class:`Scenario`."""
    raw = dict(raw)
    tables: dict[str, Any] = {}
    for key, cls in _TABLES.items():
        sub = _table(raw, key)
        if sub is not None:
            tables[key] = _build(cls, sub, f"{key}.")
    for key in _NAMED:
        sub = _table(raw, key)
        if sub is not None:
            tables[key] = _build_named(key, sub)
    for key, cls in (("gains", Gains), ("force_task", ForceTask)):
        sub = _table(raw, key)
        if sub is not None:
            tables[key] = _build_gains(cls, sub, f"{key}.")
    reference = _table(raw, "reference")
    tables["reference"] = _build_reference(reference or {},
                                           tables.get("force_task", ForceTask()), base_dir)
    for key in ("internal", "internal_model"):
        if key in raw:
            tables[key] = internal_spec_from(raw.pop(key), base_dir, key)
    scenario = _build(Scenario, raw, "", skip=tuple(_TABLES) + tuple(_NAMED) + (
        "gains", "force_task", "reference", "base_dir", "internal", "internal_model"))
    return dataclasses.replace(scenario, **tables, base_dir=str(base_dir))


def load_scenario(source: str | Path, overrides: Iterable[str] = ()) -> Scenario:
    """Load ``scenario1``/``scenario2`` (bundled) or a scenario TOML file, then apply
    ``KEY=VALUE`` overrides.

    Raises
    ------
    ConfigError
        Missing or malformed file, unknown key, wrong type or out-of-range value.
    """
    if str(source) in BUNDLED_SCENARIOS:
        text = resources.files("ioext_pin.data").joinpath(f"{source}.toml").read_text()
        base_dir: Path = Path.cwd()
        where = f"{source}.toml"
    else:
        path = Path(source)
        if not path.exists() and path.is_symlink():
            raise ConfigError(f"scenario file {path}: {missing_path_problem(path)}")
        if not path.exists():
            raise ConfigError(f"scenario file not found: {path}"
                              f"{did_you_mean(str(source), BUNDLED_SCENARIOS)} (or use "
                              f"{' / '.join(BUNDLED_SCENARIOS)})")
        text = read_text_file(path, "scenario file")
        base_dir, where = path.resolve().parent, str(path)
    try:
        raw = parse_toml(text, where)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where}: malformed TOML: {exc}") from None
    changed = set()
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set expects KEY=VALUE, got {item!r}")
        _set(raw, key.strip(), _override_path(key.strip(), _parse_value(value.strip())))
        changed.add(key.strip())
    if "reference.kind" in changed and isinstance(raw.get("reference"), dict):
        # switching the kind from the command line drops the file's keys of the old kind
        kind = REFERENCE_KINDS.get(raw["reference"]["kind"])
        if kind is not None:
            own = {f.name for f in dataclasses.fields(kind)} | {"kind"}
            raw["reference"] = {k: v for k, v in raw["reference"].items()
                                if k in own or f"reference.{k}" in changed}
    return scenario_from_dict(raw, base_dir)


#: the force law's constants (:class:`~ioext_pin.sim.reference.ForceLaw`): keys of both
#: ``[reference]`` (kind "force") and ``[force_task]``
_LAW_DOCS: dict[str, tuple[str, str]] = {
    "force": ("N", "pushing force on the wall"),
    "approach_speed": ("m/s", "speed towards the wall"),
    "approach_gain": ("1/s", "k_a: how fast the approach slows near the wall, > 0"),
    "contact_speed": ("m/s", "speed at contact"),
    "force_gain": ("1/s", "k_i: integral gain of the force error, > 0"),
    "ramp_factor": ("-", "the force command's filter poles at -ramp_factor k_i, > 0"),
    "thrust_factor": ("-", "k_T = thrust_factor L2 of the thrust integral, in (0, 1)"),
    "contact_damping": ("N s/m", "damping along the wall normal"),
}
#: Unit and one-line doc of the scenario keys (``--keys``); their types and defaults come from the
#: dataclasses above, which are the scenario's schema.
_KEY_DOCS: dict[str, tuple[str, str]] = {
    "name": ("-", "scenario name (file names: passed through outputs.safe_name)"),
    "description": ("-", "free text"),
    "controller": ("-", "quad, quad-io, quad-io-px4 (the exact outer loop over PX4: [internal] "
                        "kind = \"px4\") or both"),
    "baseline": ("-", "a controller expected to fail (reported, not in the exit code), or \"\""),
    "platform": ("-", "controllers' model: bundled name or platform file"),
    "plant": ("-", "true plant's platform file (default: the model's)"),
    "duration": ("s", "simulated time, in [dt, 1e5]"),
    "dt": ("s", "control and RK4 step, in (0, 0.1]"),
    "substeps": ("-", "RK4 steps per control step, in [1, 1000]"),
    "backend": ("-", "compiled or pinocchio"),
    "noise": ("-", "actuation noise on the applied thrust and torque"),
    "ref_perturbation": ("-", "bounded perturbations on the internal reference slots"),
    "mass_mismatch": ("fraction of m", "true plant m = (1 + dm) m, |dm| < 1 (--mc: bound)"),
    "inertia_mismatch": ("fraction of ||J||", "||dJ|| in [0, 1) (--mc: bound)"),
    "integral": ("-", "integral action in the outer loop"),
    "integral_outputs": ("-", "with integral = true: \"all\" or the outputs that carry it, "
                              "comma-separated (e.g. \"vz\" or \"vx, vy, vz\")"),
    "saturation": ("-", "clip rotor thrusts to [thrust_min, thrust_max] in the plant"),
    "seed": ("-", "seed of noise, perturbations and draws, >= 0"),
    "controller_library": ("-", "folder of a C library written by `ioext export`: it flies the "
                                "Quad-IO loop in place of the built-in law (\"\": none)"),
    "internal": ("-", "the internal controller that flies, when not the model's: an identified "
                      "model file (ioext-internal-controller/1) or a table [internal] (mass, "
                      "inertia, gains; or kind = \"px4\"); absent: the model's"),
    "internal_model": ("-", "the internal controller the Quad-IO outer loop is built for: a "
                            "model file or a table [internal_model] (mass, inertia, gains); "
                            "absent: the model's"),
    "internal.mass": ("kg", "m_c of the flying internal controller (absent: the model's)"),
    "internal.inertia": ("kg m^2", "J_c: 3 diagonal entries or a 3x3 symmetric matrix"),
    "internal.gains": ("-", "\"default\" ((s + 2)^r), \"outer\" (the [gains] rows) or a "
                            "table of K_0 .. K_{r-1} per output vx, vy, vz, psi"),
    "internal.kind": ("-", "\"px4\": PX4 v1.15.2's multicopter controller flies instead"),
    "internal.motor_time_constant": ("s", "kind = \"px4\": the legacy rotors' thrust "
                                          "response"),
    "internal.parameters": ("-", "kind = \"px4\": a table of PX4 parameters (PX4's names) or "
                                 "a ULog file whose stored parameters are used"),
    "noise_model.q": ("-", "std of the noise's white input mu"),
    "noise_model.k": ("1/s", "low-pass pole of the noise filter"),
    "noise_model.discretisation": ("-", "paper, euler-maruyama or exact"),
    "noise_model.units": ("-", "absolute (channel units, the paper's) or relative (shares of "
                               "the hover thrust m g and of each axis' maximum rotor torque)"),
    "[noise_model.channels]": ("-", "per-channel q: f3, tau_x, tau_y, tau_z, an auxiliary "
                                    "thrust (f1, f2, ...), or the groups torque, auxiliary"),
    "realism.motor_time_constant": ("s", "first-order lag of every rotor's thrust, >= 0"),
    "[realism.motor_time_constants]": ("s", "a rotor's own motor time constant, by rotor "
                                            "name"),
    "realism.delay": ("s", "transport delay of the rotor commands, whole control steps"),
    "realism.drag_linear": ("N s/m", "body drag at the CoM per body axis, -D1 v"),
    "realism.drag_quadratic": ("N s^2/m^2", "body drag per body axis, -D2 |v| v"),
    "realism.rotor_drag": ("s/m", "rotor drag -c |T| v_perp at every hub"),
    "realism.estimator_time_constant": ("s", "first-order lag of the body states the outer "
                                             "loop receives"),
    "realism.estimator_noise": ("m, m/s, rad, rad/s", "std of white noise on position, "
                                                      "velocity, attitude, body rates"),
    "perturbation.eps": ("-", "half width of the uniform reference perturbation"),
    "initial.position": ("m", "body origin, world frame"),
    "initial.velocity": ("m/s", "world frame"),
    "initial.rpy": ("rad", "roll, pitch, yaw"),
    "initial.omega": ("rad/s", "body rates"),
    "limits.max_attitude_deg": ("deg", "|phi|, |theta| beyond which a run is stopped by this "
                                       "limit, > 0"),
    "limits.max_attitude_error_deg": ("deg", "wrapped attitude tracking error beyond which a "
                                             "run is stopped by this limit (180: off), > 0"),
    "limits.max_speed": ("m/s", "speed beyond which a run is stopped by this limit, > 0"),
    "limits.max_velocity_error": ("m/s", "|v - v_d| (norm over vx, vy, vz) beyond which a run "
                                         "is stopped by this limit, > 0"),
    "limits.max_condition": ("-", "condition number of Gamma beyond which a run is singular"),
    "limits.max_thrust_outside_fraction": ("-", "share of a run a rotor's demanded thrust may "
                                                "spend outside its range, > 0 (default 0.02)"),
    "limits.max_thrust_excess": ("-", "how far a rotor's demanded thrust may go beyond its "
                                      "range, share of the range's width, > 0 (default 0.1)"),
    "gains.velocity": ("-", "L0, L1, L2 of vx, vy, vz (order-0 error first)"),
    "gains.attitude": ("-", "L0, L1 of psi, phi, theta"),
    "wall.normal": ("-", "unit normal of the wall, world frame"),
    "wall.offset": ("m", "wall plane: normal . p = offset"),
    "wall.stiffness": ("N/m^1.5", "Hunt-Crossley k_c: F = k_c d^1.5 + b_c d^1.5 d'"),
    "wall.damping": ("N s/m^2.5", "Hunt-Crossley b_c (d: penetration, m)"),
    "wall.friction": ("-", "Coulomb coefficient mu"),
    "wall.friction_velocity": ("m/s", "friction regularisation v_reg"),
    "reference.yaw": ("rad", "desired yaw"),
    "reference.amplitude": ("m", "Lissajous amplitude A"),
    "reference.frequency": ("rad/s", "Lissajous frequency w"),
    "reference.velocity": ("m/s", "constant (line) or tangential (force) velocity"),
    "reference.file": ("-", "kind = \"log\": the PX4 ULog whose velocity and yaw set-points "
                            "are flown"),
    "reference.cutoff": ("Hz", "kind = \"log\": half-power frequency of the set-points' "
                               "smoothing splines, > 0"),
    "reference.duration": ("s", "kind = \"ident\": length of the multisine excitation (its "
                                "fade out ends there: set it to the scenario's duration)"),
    "reference.seed": ("-", "kind = \"ident\": seed of the multisines' phases, >= 0"),
    "force_task.velocity": ("-", "force-task gains of vx, vy, vz"),
    "force_task.attitude": ("-", "force-task gains of psi, phi, theta"),
    "force_task.force_sensor": ("-", "the controllers measure the contact force (false: the "
                                     "same law flown blind, F_n = 0)"),
    "px4_outer.pole": ("1/s", "quad-io-px4: tracking poles at -pole ((s + pole)^rho_i), in "
                              "(0, 1000]; 3 goes singular within 3 s on Scenario 1"),
    "px4_outer.rate_hz": ("Hz", "quad-io-px4: the loop's tick rate (setpoints sent, held), "
                                "1 / (dt times a whole number), <= 10000"),
    "px4_outer.substeps": ("-", "quad-io-px4: RK4 steps of the mirror per half tick, in "
                                "[1, 100]"),
    "px4_outer.contact_rate": ("-", "quad-io-px4, force task: feed the measured contact "
                                    "force's rate forward (backward difference over a tick; "
                                    "false: the force held)"),
    "arm.line": ("m", "aerial manipulator: the end effector's straight move (world)"),
    "arm.line_start": ("s", "when the move starts"),
    "arm.line_duration": ("s", "how long it lasts (minimum-snap, rest to rest), > 0"),
    "arm.follow_base": ("-", "the end effector's reference moves with the base's path"),
    "arm_wall.force": ("N", "aerial manipulator: the end effector's set force on the wall "
                            "(0: off)"),
    "arm_wall.approach_start": ("s", "when the end effector starts towards the wall"),
    "arm_wall.approach_duration": ("s", "how long the approach lasts (minimum-snap), > 0"),
    "arm_wall.force_gain": ("m/(N s)", "Quad-IO: integral gain of the force error on the end "
                                       "effector's depth (0: none)"),
    "arm_wall.joint_stiffness": ("N m/rad", "plain vehicle: the arm's joint PD stiffness"),
    "arm_wall.joint_damping": ("N m s/rad", "plain vehicle: the arm's joint PD damping"),
    "arm.reach_fraction": ("-", "scenario (a): the Lissajous scaled to this share of the largest "
                                "amplitude the arm absorbs, end effector held (0: off)"),
    **{f"{table}.{key}": doc for table in ("reference", "force_task")
       for key, doc in _LAW_DOCS.items()},
}


#: the ``--keys`` line of a table whose class docstring does not start with a short sentence
_TABLE_DOCS = {
    "limits": "when a run is stopped (stopped by limits.KEY), called singular, or infeasible",
    "gains": "the Quad-IO outer loop's tracking gains L_0 .. L_{r-1} (order-0 first), by output",
    "force_task": "the force task's outer-loop gains and force-law constants",
    "px4_outer": "controller = \"quad-io-px4\" (the exact outer loop over PX4): its poles, rate "
                 "and mirror steps",
    "arm": "the arm's motion (aerial manipulators): the end effector's straight move",
}
#: the type of a key whose default (None) does not show it
_KEY_TYPES = {"internal": "string or table", "internal_model": "string or table"}
#: the sub-keys of ``[internal]`` (:mod:`ioext_pin.sim.internal`; absent: the model's)
_INTERNAL_KEYS = (("mass", "number"), ("inertia", "list of 3 numbers or 3x3 list"),
                  ("gains", "string or table"), ("kind", "string"),
                  ("motor_time_constant", "number"), ("parameters", "table or string"))


def _summary(doc: str | None) -> str:
    """The first sentence of a docstring as one line, without reST markup."""
    text = " ".join((doc or "").strip().split("\n\n")[0].split()).replace("``", "")
    end = text.find(". ")
    return text if end < 0 else text[:end + 1]


def _type_name(value: Any) -> str:
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, tuple):
        return f"list of {len(value)} numbers"
    return {int: "integer", float: "number", str: "string"}.get(type(value), type(value).__name__)


def _field_rows(instance: Any, prefix: str,
                skip: Iterable[str] = ()) -> list[tuple[str, str, str, str, str]]:
    rows = []
    for f in dataclasses.fields(instance):
        value = getattr(instance, f.name)
        if f.name in skip:
            continue
        key = f"{prefix}{f.name}"
        unit, doc = _KEY_DOCS.get(key, ("-", ""))
        rows.append((key, _KEY_TYPES.get(key, _type_name(value)), unit,
                     "-" if value is None else toml_value(value), doc))
        if key == "internal":
            rows += [(f"internal.{name}", kind, *_KEY_DOCS[f"internal.{name}"][:1], "-",
                      _KEY_DOCS[f"internal.{name}"][1]) for name, kind in _INTERNAL_KEYS]
    return rows


def scenario_keys() -> list[tuple[str, str, str, str, str]]:
    """``(key, type, unit, default, doc)`` of every settable scenario key (``--set`` / file):
    the top-level keys, then each table's keys dotted (``[reference]`` per kind, ``[wall]``);
    ``default`` a TOML literal (``key = default`` pastes into a scenario file: a dotted key is
    its table's key), ``-`` when absence has its own meaning (the doc says which)."""
    base = Scenario()
    tables = {"noise_model": base.noise_model, "perturbation": base.perturbation,
              "realism": base.realism, "initial": base.initial, "limits": base.limits,
              "gains": base.gains, "force_task": base.force_task,
              "px4_outer": base.px4_outer, "wall": Wall(),
              "arm": base.arm, "arm_wall": base.arm_wall}
    rows = _field_rows(base, "", skip=(*tables, "reference", "base_dir"))
    for table, instance in tables.items():
        rows.append((f"[{table}]", "table", "-", "-",
                     _TABLE_DOCS.get(table) or _summary(type(instance).__doc__)))
        rows += _field_rows(instance, f"{table}.",
                            skip=("outputs", "channels", "motor_time_constants"))
        if table in _NAMED:
            sub = f"[{table}.{_NAMED[table][1]}]"
            rows.append((sub, "table", _KEY_DOCS[sub][0], "-", _KEY_DOCS[sub][1]))
    for kind, cls in REFERENCE_KINDS.items():
        instance = ForceTask().reference() if cls is ForceReference else cls()
        rows.append(("reference.kind", "string", "-", toml_value(kind),
                      f"the [reference] kind ({', '.join(REFERENCE_KINDS)}); this one: "
                      + _summary(cls.__doc__) + " Its keys:"))
        rows += _field_rows(instance, "reference.")
    return rows

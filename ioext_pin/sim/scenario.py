"""Scenario files (TOML) loaded into frozen dataclasses, with ``KEY=VALUE`` overrides.

A scenario file has top-level run settings and a few tables (every key optional, defaults are the
paper's set-up)::

    name = "scenario1"            controller = "quad-io"   # "quad" | "quad-io" | "both"
    platform = "quad_io"          # true plant: bundled name or platform file (relative to here)
    duration = 40.0  dt = 0.001   backend = "compiled"     # or "pinocchio"
    substeps = 1                  # RK4 steps of dt / substeps per control step (stiff contact)
    noise = true  ref_perturbation = true  integral = false  saturation = false
    mass_mismatch = 0.0           # Delta m
    inertia_mismatch = 0.0        # ||Delta J|| (spectral norm); direction drawn from the seed
    seed = 0
    [noise_model]  q, k, discretisation          [perturbation]  eps
    [initial]  position, velocity, rpy, omega    [reference]  kind = "lissajous"|"line"|"force", ...
    [limits]  max_attitude_deg, max_attitude_error_deg, max_speed, max_condition
    [gains]  velocity = [L0, L1, L2], attitude = [L0, L1]       (Quad-IO outer loop)
    [force_task]  velocity, attitude          (the force task's gains, used in place of [gains])
    [wall]  normal, offset, stiffness, damping, friction, friction_velocity   (contact runs only)

Overrides use dotted keys (``reference.amplitude=2``, ``wall.stiffness=5e3``); values are TOML
literals, bare words are strings. Unknown keys, wrong types, out-of-range values and gains whose
error polynomials are not Hurwitz raise :class:`ConfigError`.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ioext_pin.errors import ConfigError
from ioext_pin.platforms.model import BUNDLED_PLATFORMS, bundled_platform
from ioext_pin.sim.contact import Wall
from ioext_pin.sim.noise import ActuationNoise, ReferencePerturbation

__all__ = ["Scenario", "InitialState", "Reference", "Limits", "Gains", "ForceTaskGains",
           "load_scenario", "scenario_from_dict", "BUNDLED_SCENARIOS",
           "CONTROLLERS", "BACKENDS", "REFERENCE_KINDS"]

BUNDLED_SCENARIOS = ("scenario1", "scenario2")
CONTROLLERS = ("quad", "quad-io")
BACKENDS = ("compiled", "pinocchio")
REFERENCE_KINDS = ("lissajous", "line", "force")


@dataclass(frozen=True)
class InitialState:
    """Initial body state: position (m, world), velocity (m/s, world), RPY (rad), body rates
    (rad/s). Actuators start trimmed: ``f3 = m g`` of the true plant, ``f1 = f2 = 0``."""

    position: tuple[float, float, float] = (0.0, 0.0, 10.0)
    velocity: tuple[float, float, float] = (0.0, 1.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    omega: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def state(self, weight: float) -> np.ndarray:
        """The 18-state initial condition with the collective thrust at ``weight`` (N)."""
        x = np.zeros(18)
        x[0:3], x[3:6], x[6:9], x[9:12] = self.position, self.velocity, self.rpy, self.omega
        x[12] = weight
        return x


_FORCE_KEYS = ("force", "approach_speed", "approach_gain", "contact_speed", "force_gain",
               "ramp_factor", "thrust_factor", "contact_damping")


@dataclass(frozen=True)
class Reference:
    """Desired outputs ``yd = [v_d, psi_d, 0, 0]`` (roll and pitch set-points always zero).

    ``kind``:

    - ``"lissajous"``: ``v_d = [-A w sin(w t), A w cos(2 w t), 0]`` (``amplitude`` A m,
      ``frequency`` w rad/s);
    - ``"line"``: constant ``v_d = velocity`` (m/s);
    - ``"force"``: the force task along the wall normal (needs ``[wall]``; the tangential
      components of ``velocity`` are kept): approach, slow down before the wall, touch it and hold
      ``force`` on it through the outer loop. The law is documented in
      :mod:`ioext_pin.sim.controllers`; its keys (all ignored by the other kinds):

      - ``force``: F_des (N) pushed along the wall normal;
      - ``approach_speed``: cruise speed v_max (m/s, > 0);
      - ``approach_gain``: k_a (1/s, > 0) of the tanh approach profile (deceleration
        <= k_a v_max);
      - ``contact_speed``: touch-down speed v_touch (m/s, in [0, v_max));
      - ``force_gain``: k_i (1/s, > 0), gain of the integral of the force error;
      - ``ramp_factor``: the force command follows F_des through a third-order filter with poles
        at ``-ramp_factor * k_i`` rad/s (> 0);
      - ``thrust_factor``: thrust-integral gain ``k_T = thrust_factor * L_2`` (1/s; ``L_2`` the
        last velocity gain of the run's ``[gains]``); its loop ``s^3 + L_2 s^2 + L_1 s + L_1
        k_T`` is Hurwitz iff ``0 < thrust_factor < 1``;
      - ``contact_damping``: damping D (N s/m, >= 0; 0 = none) injected along the normal in
        contact.

    ``yaw`` is the constant desired yaw (rad).
    """

    kind: str = "lissajous"
    amplitude: float = 3.0
    frequency: float = 0.25
    velocity: tuple[float, float, float] = (0.0, 3.0, 0.0)
    yaw: float = 0.0
    force: float = 5.0
    approach_speed: float = 1.0
    approach_gain: float = 1.0
    contact_speed: float = 0.05
    force_gain: float = 1.0
    ramp_factor: float = 4.0
    thrust_factor: float = 0.25
    contact_damping: float = 20.0

    def __post_init__(self) -> None:
        for key in _FORCE_KEYS:
            if not math.isfinite(getattr(self, key)):
                raise ConfigError(f"reference.{key} must be finite, got {getattr(self, key)!r}")
        checks = (("approach_speed", self.approach_speed > 0.0, "> 0 m/s"),
                  ("approach_gain", self.approach_gain > 0.0, "> 0 1/s"),
                  ("contact_speed", 0.0 <= self.contact_speed < self.approach_speed,
                   f"in [0, approach_speed = {self.approach_speed:g}) m/s"),
                  ("force_gain", self.force_gain > 0.0, "> 0 1/s"),
                  ("ramp_factor", self.ramp_factor > 0.0, "> 0"),
                  ("thrust_factor", 0.0 < self.thrust_factor < 1.0,
                   "in (0, 1) (thrust-integral loop Hurwitz)"),
                  ("contact_damping", self.contact_damping >= 0.0, ">= 0 N s/m"))
        for key, ok, wanted in checks:
            if not ok:
                raise ConfigError(f"reference.{key} must be {wanted}, got {getattr(self, key)!r}")


@dataclass(frozen=True)
class Gains:
    """Outer-loop (Quad-IO) tracking gains ``L_0..L_{r-1}`` (order-``k`` error first): ``velocity``
    for ``vx, vy, vz`` (relative degree 3), ``attitude`` for ``psi, phi, theta`` (degree 2).
    Defaults: the paper's ``30, 20, 7.5`` and ``32, 15``. The internal controller's gains are
    fixed (certified) and not set here."""

    velocity: tuple[float, float, float] = (30.0, 20.0, 7.5)
    attitude: tuple[float, float] = (32.0, 15.0)


@dataclass(frozen=True)
class ForceTaskGains(Gains):
    """The ``[force_task]`` table: the outer-loop gains the force task
    (:func:`ioext_pin.sim.studies.force_task_scenario`) runs with, in place of ``[gains]``, with
    integral action on all six outputs. Defaults: ``(s + 6)^3`` for the velocities (thrust loop
    ``s^2 + 18 s + 108``, 10 rad/s: the torque noise's effect on the pushing force ``~ m g tau /
    (J L_1)`` is 5x smaller than with the paper's ``L_1 = 20``) and ``(s + 10)^2`` for the angles
    (attitude stiffness ``J L_0 = 2.07`` N m/rad: tilt under the 0.028 N m torque noise
    ~0.1 deg)."""

    velocity: tuple[float, float, float] = (216.0, 108.0, 18.0)
    attitude: tuple[float, float] = (100.0, 20.0)

    def tracking(self) -> Gains:
        """The same gains as a plain :class:`Gains` (the force-task run's ``gains``)."""
        return Gains(velocity=self.velocity, attitude=self.attitude)


def _check_gains(where: str, gains: Gains) -> None:
    """:class:`ConfigError` unless both error polynomials of ``gains`` are Hurwitz (the default
    integral gain of :func:`ioext_pin.engine.tracking.default_integral_gain` keeps them Hurwitz; the
    control law checks the augmented polynomials again)."""
    from ioext_pin.errors import GainError
    from ioext_pin.engine.tracking import hurwitz_roots_check

    for key, row in (("velocity", gains.velocity), ("attitude", gains.attitude)):
        try:
            hurwitz_roots_check(f"{where}.{key}", row)
        except GainError as exc:
            raise ConfigError(str(exc)) from None


@dataclass(frozen=True)
class Limits:
    """Divergence bounds: ``|phi|, |theta|`` (deg; the RPY chart ends at 90), the wrapped attitude
    tracking error ``|yd - y|`` of yaw, roll and pitch (deg; 180 = off), speed (m/s), and the
    condition number of the decoupling matrix beyond which the run is called singular."""

    max_attitude_deg: float = 85.0
    max_attitude_error_deg: float = 180.0
    max_speed: float = 50.0
    max_condition: float = 1.0e8


@dataclass(frozen=True)
class Scenario:
    """A complete, validated simulation set-up (see the module docstring for the keys)."""

    name: str = "custom"
    description: str = ""
    controller: str = "quad-io"
    platform: str = "quad_io_tool"
    duration: float = 40.0
    dt: float = 0.001
    substeps: int = 1
    backend: str = "compiled"
    noise: bool = True
    ref_perturbation: bool = True
    mass_mismatch: float = 0.0
    inertia_mismatch: float = 0.0
    integral: bool = False
    saturation: bool = False
    seed: int = 0
    noise_model: ActuationNoise = field(default_factory=ActuationNoise)
    perturbation: ReferencePerturbation = field(default_factory=ReferencePerturbation)
    initial: InitialState = field(default_factory=InitialState)
    reference: Reference = field(default_factory=Reference)
    limits: Limits = field(default_factory=Limits)
    gains: Gains = field(default_factory=Gains)
    force_task: ForceTaskGains = field(default_factory=ForceTaskGains)
    wall: Wall | None = None
    base_dir: str = ""

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS + ("both",):
            raise ConfigError(f"controller must be quad, quad-io or both, got {self.controller!r}")
        if self.backend not in BACKENDS:
            raise ConfigError(f"backend must be one of {', '.join(BACKENDS)}, got {self.backend!r}")
        if self.reference.kind not in REFERENCE_KINDS:
            raise ConfigError(f"reference.kind must be one of {', '.join(REFERENCE_KINDS)}, "
                              f"got {self.reference.kind!r}")
        if self.reference.kind == "force" and self.wall is None:
            raise ConfigError("reference.kind = 'force' needs a [wall] table")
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
        _check_gains("gains", self.gains)
        _check_gains("force_task", self.force_task)

    @property
    def controllers(self) -> tuple[str, ...]:
        """The controllers this scenario runs (``"both"`` = Quad then Quad-IO)."""
        return CONTROLLERS if self.controller == "both" else (self.controller,)

    @property
    def steps(self) -> int:
        """Number of integration steps."""
        return int(round(self.duration / self.dt))

    @property
    def platform_path(self) -> Path:
        """The true plant's platform file."""
        if self.platform in BUNDLED_PLATFORMS:
            return bundled_platform(self.platform)
        path = Path(self.platform)
        return path if path.is_absolute() else (Path(self.base_dir or ".") / path).resolve()

    def replace(self, **changes: Any) -> Scenario:
        """A copy with top-level fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready configuration (platform as a resolved file path)."""
        out = dataclasses.asdict(self)
        out.pop("base_dir")
        out["platform"] = str(self.platform_path)
        out["scenario"] = out.pop("name")
        return out


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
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
        if (not isinstance(value, list) or len(value) != len(default)
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)):
            raise ConfigError(f"{where} must be a list of {len(default)} numbers, got {value!r}")
        if not all(math.isfinite(v) for v in value):
            raise ConfigError(f"{where} must be finite, got {value!r}")
        return tuple(float(v) for v in value)
    raise ConfigError(f"{where}: unsupported setting")


def _build(cls: type, table: Mapping[str, Any], where: str, skip: Iterable[str] = ()) -> Any:
    defaults = cls()
    names = {f.name for f in dataclasses.fields(cls)} - set(skip)
    unknown = sorted(set(table) - names)
    if unknown:
        raise ConfigError(f"unknown key '{where}{unknown[0]}' (known: {', '.join(sorted(names))})")
    values = {k: _coerce(f"{where}{k}", getattr(defaults, k), v) for k, v in table.items()}
    return cls(**values)


_TABLES = {"noise_model": ActuationNoise, "perturbation": ReferencePerturbation,
           "initial": InitialState, "reference": Reference, "limits": Limits, "gains": Gains,
           "force_task": ForceTaskGains, "wall": Wall}


def scenario_from_dict(raw: Mapping[str, Any], base_dir: str | Path = "") -> Scenario:
    """Validate a raw (TOML) mapping into a :class:`Scenario`."""
    raw = dict(raw)
    tables = {}
    for key, cls in _TABLES.items():
        if key in raw:
            sub = raw.pop(key)
            if not isinstance(sub, dict):
                raise ConfigError(f"'{key}' must be a table")
            tables["wall" if key == "wall" else key] = _build(cls, sub, f"{key}.")
    scenario = _build(Scenario, raw, "", skip=tuple(_TABLES) + ("base_dir",))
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
        if not path.is_file():
            raise ConfigError(f"scenario file not found: {path} (or use "
                              f"{' / '.join(BUNDLED_SCENARIOS)})")
        text, base_dir, where = path.read_text(), path.resolve().parent, str(path)
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where}: malformed TOML: {exc}") from None
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set expects KEY=VALUE, got {item!r}")
        _set(raw, key.strip(), _parse_value(value.strip()))
    return scenario_from_dict(raw, base_dir)

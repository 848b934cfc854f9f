"""Operating envelopes: a box of states (TOML), validated against a problem and sampled with a seed.

File format (every state of the problem needs a range; values are SI unless a unit is given)::

    [state]
    vx  = [-5.0, 5.0]                               # m/s
    phi = { range = [-60, 60], unit = "deg" }       # converted to rad
    f3  = { range = [0.3, 2.0], unit = "weight" }   # multiples of the platform weight m g (N)

``unit`` is one of ``"si"`` (default), ``"deg"`` and ``"weight"``. ``lo == hi`` fixes a state.

Optional named operating points, checked exactly by ``ioext check`` besides the hover trim (a
state not listed keeps its hover value; every value must lie inside the envelope)::

    [operating_points.fast_forward]
    vx = 4.0                                        # m/s
    theta = { value = -20, unit = "deg" }
A state a problem variant does not have (listed in its ``ignored_state_names``, e.g. ``df1`` for
the single-integrator counterexample) is ignored; any other unknown name is an error.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ioext_pin.errors import ConfigError
from ioext_pin.inputs import missing_path_problem, parse_toml, read_text_file
from ioext_pin.schema import did_you_mean

__all__ = ["Envelope", "StateRange", "DEFAULT_ENVELOPE", "UNITS"]

#: The shipped envelope (package data of ``ioext_pin.data``).
DEFAULT_ENVELOPE = Path(str(resources.files("ioext_pin.data") / "quad_io_envelope.toml"))
UNITS = ("si", "deg", "weight")


class _HasStates(Protocol):
    state_names: tuple[str, ...]
    ignored_state_names: tuple[str, ...]
    weight: float | None


@dataclass(frozen=True)
class StateRange:
    """A closed interval ``[lo, hi]`` in ``unit`` (``"si"``, ``"deg"`` or ``"weight"``)."""

    lo: float
    hi: float
    unit: str = "si"

    def si(self, weight: float | None, where: str) -> tuple[float, float]:
        """The interval in SI units (``weight`` is ``m g`` in N for ``unit = "weight"``)."""
        if self.unit == "deg":
            return math.radians(self.lo), math.radians(self.hi)
        if self.unit == "weight":
            if weight is None:
                raise ConfigError(f"{where}: unit 'weight' needs a problem with a weight (m g)")
            return self.lo * weight, self.hi * weight
        return self.lo, self.hi


def _unit_table(where: str, spec: Any, key: str, form: str, list_keys: bool) -> tuple[Any, str]:
    """``(payload, unit)`` of an entry written bare or as ``{ KEY = ..., unit = ... }`` (``form``
    shows the table in messages; ``list_keys``: a missing KEY names the keys given)."""
    if not isinstance(spec, Mapping):
        return spec, "si"
    for k in spec:
        if k not in (key, "unit"):
            raise ConfigError(f"{where}: unknown key '{k}'{did_you_mean(k, (key, 'unit'))} "
                              f"(expected {form})")
    if key not in spec:
        raise ConfigError(f"{where}: expected {form}"
                          + (f", got keys {sorted(spec)}" if list_keys else ""))
    unit = spec.get("unit", "si")
    if unit not in UNITS:
        raise ConfigError(f"{where}: unknown unit {unit!r} (one of {', '.join(UNITS)})")
    return spec[key], unit


def _parse_range(source: str, name: str, spec: Any) -> StateRange:
    where = f"{source}: state.{name}"
    spec, unit = _unit_table(where, spec, "range", "{ range = [lo, hi], unit = ... }", True)
    if (not isinstance(spec, list) or len(spec) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in spec)):
        raise ConfigError(f"{where}: range must be [lo, hi] with two numbers, got {spec!r}")
    lo, hi = float(spec[0]), float(spec[1])
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ConfigError(f"{where}: range must be finite, got [{lo}, {hi}]")
    if lo > hi:
        raise ConfigError(f"{where}: lo > hi ({lo} > {hi})")
    return StateRange(lo, hi, unit)


def _parse_value(source: str, where: str, spec: Any) -> tuple[float, str]:
    spec, unit = _unit_table(where, spec, "value", "{ value = v, unit = ... }", False)
    if not isinstance(spec, (int, float)) or isinstance(spec, bool) or not math.isfinite(spec):
        raise ConfigError(f"{where}: expected a finite number, got {spec!r}")
    return float(spec), unit


def _parse_points(source: str, data: Any) -> dict[str, dict[str, StateRange]]:
    """``[operating_points.NAME]`` tables: name -> state -> a point range (lo == hi)."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: operating_points must be a table of named points")
    points: dict[str, dict[str, StateRange]] = {}
    for label, table in data.items():
        where = f"{source}: operating_points.{label}"
        if not isinstance(table, Mapping):
            raise ConfigError(f"{where}: expected a table of state = value")
        values = {}
        for state, spec in table.items():
            value, unit = _parse_value(source, f"{where}.{state}", spec)
            values[str(state)] = StateRange(value, value, unit)
        points[str(label)] = values
    return points


@dataclass(frozen=True)
class Envelope:
    """A box of states, one :class:`StateRange` per state name."""

    ranges: Mapping[str, StateRange]
    source: str = field(default="<code>")
    points: Mapping[str, Mapping[str, StateRange]] = field(default_factory=dict)

    @classmethod
    def load(cls, path: str | Path) -> Envelope:
        """Read an envelope TOML file (:class:`ConfigError` with one line on any problem)."""
        path = Path(path)
        if not path.exists():
            problem = missing_path_problem(path) if path.is_symlink() else "not found"
            raise ConfigError(f"{path}: envelope file {problem}")
        try:
            data = parse_toml(read_text_file(path, "envelope file"), f"envelope file {path}")
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: malformed TOML ({exc})") from None
        return cls.from_mapping(data, str(path))

    @classmethod
    def default(cls) -> Envelope:
        """The shipped Quad-IO envelope (``ioext_pin/data/quad_io_envelope.toml``)."""
        return cls.load(DEFAULT_ENVELOPE)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], source: str = "<code>") -> Envelope:
        """Envelope from parsed TOML (``{"state": {name: [lo, hi] | {range, unit}}}``)."""
        known = ("state", "name", "description", "operating_points")
        extra = sorted(set(data) - set(known))
        if extra:
            raise ConfigError(f"{source}: unknown top-level key '{extra[0]}'"
                              f"{did_you_mean(extra[0], known)} (expected [state], name, "
                              "description, [operating_points.NAME])")
        states = data.get("state")
        if not isinstance(states, Mapping) or not states:
            raise ConfigError(f"{source}: missing [state] table with one range per state")
        points = _parse_points(source, data.get("operating_points", {}))
        return cls({str(k): _parse_range(source, str(k), v) for k, v in states.items()}, source,
                   points)

    @classmethod
    def from_ranges(cls, ranges: Mapping[str, tuple[float, float]]) -> Envelope:
        """Envelope from SI ranges given in code."""
        return cls.from_mapping({"state": {k: list(v) for k, v in ranges.items()}})

    def bounds(self, problem: _HasStates) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)`` in SI, in the order of ``problem.state_names``."""
        names = problem.state_names
        missing = [n for n in names if n not in self.ranges]
        if missing:
            raise ConfigError(f"{self.source}: no range for state(s) {', '.join(missing)}")
        unknown = sorted(set(self.ranges) - set(names) - set(problem.ignored_state_names))
        if unknown:
            raise ConfigError(f"{self.source}: unknown state name(s) {', '.join(unknown)}"
                              f"{did_you_mean(unknown[0], names)} (states: {', '.join(names)})")
        pairs = [self.ranges[n].si(problem.weight, f"{self.source}: state.{n}") for n in names]
        return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])

    def operating_points(self, problem: _HasStates,
                         base: np.ndarray) -> list[tuple[str, np.ndarray]]:
        """The named operating points as states (SI, ``problem.state_names`` order): ``base``
        (the hover trim) with the listed states replaced; :class:`ConfigError` for an unknown
        state or a value outside the envelope."""
        lo, hi = self.bounds(problem)
        names = problem.state_names
        out = []
        for label, values in self.points.items():
            x = np.array(base, float)
            for state, point in values.items():
                where = f"{self.source}: operating_points.{label}.{state}"
                if state not in names:
                    if state in problem.ignored_state_names:
                        continue
                    raise ConfigError(f"{where}: unknown state{did_you_mean(state, names)} "
                                      f"(states: {', '.join(names)})")
                x[names.index(state)] = point.si(problem.weight, where)[0]
            outside = [n for n, v, a, b in zip(names, x, lo, hi) if not a <= v <= b]
            if outside:
                raise ConfigError(f"{self.source}: operating point {label!r} is outside the "
                                  f"envelope in {', '.join(outside)}")
            out.append((label, x))
        return out

    def sample(self, problem: _HasStates, samples: int, seed: int) -> np.ndarray:
        """``(samples, n)`` uniform states from the box (``numpy.random.default_rng(seed)``)."""
        if samples < 1:
            raise ConfigError(f"samples must be >= 1, got {samples}")
        lo, hi = self.bounds(problem)
        return lo + (hi - lo) * np.random.default_rng(seed).random((int(samples), lo.size))

    def to_dict(self, problem: _HasStates) -> dict[str, Any]:
        """``{"source": ..., "state": {name: [lo, hi]}}`` in SI (rad, N, m/s, ...)."""
        lo, hi = self.bounds(problem)
        return {"source": self.source,
                "state": {n: [float(a), float(b)] for n, a, b in zip(problem.state_names, lo, hi)}}

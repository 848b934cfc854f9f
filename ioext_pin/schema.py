"""Declarative schemas of the user's files: every key's type, unit, default, range and doc.

A :class:`Schema` is a tuple of :class:`Key`; :meth:`Schema.validate` checks one TOML table
against it (unknown keys with "did you mean", missing required keys, types, finiteness, ranges)
and returns a copy with the defaults filled in, so that a file is read in one place and every
failure is one line naming the key. :meth:`Schema.rows` lists the keys for ``--keys``.
The platform file's schema lives in :mod:`ioext_pin.platforms.model` (``PLATFORM_SCHEMA``).
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeGuard, cast

from ioext_pin.errors import ConfigError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = ["REQUIRED", "Key", "Schema", "did_you_mean", "finite_numbers", "positive",
           "non_negative", "one_of",
           "format_rows", "toml_value", "MASS_RANGE", "INERTIA_RANGE", "rigid_body_problem"]


class _Required:
    def __repr__(self) -> str:
        return "required"


#: Default of a key that must be given.
REQUIRED = _Required()


def did_you_mean(word: str, choices: list[str] | tuple[str, ...]) -> str:
    """`` (did you mean 'X'?)`` for the closest of ``choices`` (difflib), else ``""``."""
    close = difflib.get_close_matches(word, list(choices), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def toml_value(value: object) -> str:
    """``value`` (bool, int, float, str, tuple/list, mapping) as a TOML literal, the text a user
    can paste after ``key = `` (``--keys`` prints defaults so)."""
    import json

    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("nan" if math.isnan(value) else
                                                          "inf" if value > 0 else "-inf")
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)     # a TOML basic string
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {toml_value(v)}"
                               for k, v in value.items()) + "}" if value else "{}"
    raise TypeError(f"no TOML literal for {value!r}")


def _number(value: object) -> TypeGuard[int | float]:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _numbers(value: object, n: int | None) -> bool:
    return (isinstance(value, list) and (n is None or len(value) == n)
            and all(_number(v) for v in value))


#: a test of a TOML value
_Test = Callable[[object], bool]
#: type name -> (test of a TOML value, phrase for the message)
_TYPES: dict[str, tuple[_Test, str]] = {
    "number": (cast(_Test, _number), "a number"),
    "integer": (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
    "string": (lambda v: isinstance(v, str), "a string"),
    "boolean": (lambda v: isinstance(v, bool), "true or false"),
    "vector3": (lambda v: _numbers(v, 3), "a list of three numbers"),
    "range": (lambda v: _numbers(v, 2), "a list [lo, hi] of two numbers"),
    "strings": (lambda v: isinstance(v, list) and all(isinstance(s, str) for s in v),
                "a list of strings"),
    "table": (lambda v: isinstance(v, Mapping), "a table"),
    "tables": (lambda v: isinstance(v, list) and all(isinstance(t, Mapping) for t in v),
               "an array of tables ([[...]])"),
}


def finite_numbers(where: str, value: object, n: int | None = None) -> tuple[float, ...]:
    """``value`` (a TOML value) as floats: a non-empty list of ``n`` numbers (any count when
    ``n`` is None), all finite; else a one-line :class:`ConfigError` naming ``where``."""
    if not _numbers(value, n) or not value:
        count = "" if n is None else f"{n} "
        raise ConfigError(f"{where} must be a list of {count}numbers, got {value!r}")
    numbers = cast(list, value)
    if not _finite(numbers):
        raise ConfigError(f"{where} must be finite, got {value!r}")
    return tuple(float(v) for v in numbers)


def _finite(value: object) -> bool:
    if _number(value):
        return math.isfinite(value)
    if isinstance(value, list):
        return all(_finite(v) for v in value)
    return True


def positive(value: object) -> str | None:
    """A :attr:`Key.check`: the number must be > 0."""
    return None if _number(value) and value > 0 else f"must be > 0, got {value}"


def non_negative(value: object) -> str | None:
    """A :attr:`Key.check`: the number must be >= 0."""
    return None if _number(value) and value >= 0 else f"must be >= 0, got {value}"


#: Masses (kg) and principal moments of inertia (kg m^2) accepted for a vehicle model: beyond
#: them the model is not a robot's and ``1/m``, ``J^-1`` or the gains built on them overflow.
MASS_RANGE = (1.0e-6, 1.0e6)
INERTIA_RANGE = (1.0e-12, 1.0e9)


def rigid_body_problem(mass: float, inertia: ArrayLike) -> str | None:
    """What is wrong with a rigid body's ``mass`` (kg) and 3x3 ``inertia`` (kg m^2, any frame),
    or None: finite, mass in :data:`MASS_RANGE`, inertia symmetric with principal moments in
    :data:`INERTIA_RANGE`."""
    import numpy as np

    lo, hi = MASS_RANGE
    if not lo <= mass <= hi:
        return f"mass must be > 0 kg and within [{lo:g}, {hi:g}] kg, got {mass:g}"
    J = np.asarray(inertia, dtype=float)
    if J.shape != (3, 3) or not np.isfinite(J).all() or not np.allclose(J, J.T):
        return "inertia must be a symmetric 3x3 matrix of finite numbers (kg m^2)"
    lo, hi = INERTIA_RANGE
    moments = np.linalg.eigvalsh(J)
    if not (lo <= moments.min() and moments.max() <= hi):
        return (f"inertia's principal moments must be in [{lo:g}, {hi:g}] kg m^2, got "
                f"{', '.join(f'{m:.3g}' for m in moments)}")
    return None


def one_of(*choices: str) -> Callable[[object], str | None]:
    """A :attr:`Key.check`: the string must be one of ``choices``."""
    def check(value: object) -> str | None:
        if value in choices:
            return None
        return (f"must be one of {', '.join(choices)}, got {value!r}"
                f"{did_you_mean(str(value), choices)}")
    return check


@dataclass(frozen=True)
class Key:
    """One settable key of a file.

    Parameters
    ----------
    name : the TOML key.
    type : one of ``number`` (finite), ``integer``, ``string``, ``boolean``, ``vector3`` (three
        finite numbers), ``range`` ([lo, hi], finite, lo <= hi), ``strings``, ``table`` (checked
        against ``schema`` when given), ``tables`` (array of tables, each against ``schema``).
    default : the value when absent; :data:`REQUIRED` when it must be given; None when its
        absence has a meaning of its own (documented in ``doc``).
    unit : physical unit of the value (``""`` when none).
    doc : one line: what the key is.
    check : further test of a well-typed value, returning a problem text or None.
    schema : the :class:`Schema` of a ``table`` / ``tables`` key.
    """

    name: str
    type: str
    default: object = None
    unit: str = ""
    doc: str = ""
    check: Callable[[object], str | None] | None = None
    schema: Schema | None = None

    def validate(self, value: object, where: str) -> object:
        """``value`` checked (one-line :class:`ConfigError` naming ``where``), sub-tables
        validated by :attr:`schema`."""
        test, phrase = _TYPES[self.type]
        if not test(value):
            shown = repr(value) if not isinstance(value, (dict, list)) else type(value).__name__
            raise ConfigError(f"{where} must be {phrase}, got {shown}")
        if not _finite(value):
            raise ConfigError(f"{where} must be finite, got {value!r}")
        if self.type == "range" and isinstance(value, list) and not value[0] <= value[1]:
            raise ConfigError(f"{where} must be [lo, hi] with lo <= hi, got {value!r}")
        if self.check is not None:
            problem = self.check(value)
            if problem:
                raise ConfigError(f"{where} {problem}")
        if self.schema is not None and self.type == "table" and isinstance(value, Mapping):
            return self.schema.validate(value, where)
        if self.schema is not None and self.type == "tables" and isinstance(value, list):
            return [self.schema.validate(t, f"{where} #{i + 1}") for i, t in enumerate(value)]
        return value


@dataclass(frozen=True)
class Schema:
    """The keys of one table of a file (``title`` names it in messages, e.g. ``[tool]``)."""

    title: str
    keys: tuple[Key, ...]

    def key(self, name: str) -> Key:
        """The :class:`Key` called ``name``."""
        return next(k for k in self.keys if k.name == name)

    def validate(self, table: Mapping[str, object], where: str = "") -> dict[str, object]:
        """A copy of ``table`` checked against the schema, with the defaults filled in.

        Parameters
        ----------
        table : the parsed TOML table.
        where : prefix of the messages (the file and the table, e.g. ``"f.toml: [tool]"``).

        Raises
        ------
        ConfigError
            One line: an unknown key (with the closest valid one), a missing required key, or a
            value of the wrong type, not finite or out of range.
        """
        names = [k.name for k in self.keys]
        head = f"{where} " if where else ""
        for name in table:
            if name not in names:
                raise ConfigError(f"{head}unknown key '{name}'{did_you_mean(name, names)} "
                                  f"(valid keys: {', '.join(names)})")
        out: dict[str, object] = {}
        for key in self.keys:
            label = {"table": f"[{key.name}]", "tables": f"[[{key.name}]]"}.get(
                key.type, f"'{key.name}'")
            if key.name in table:
                out[key.name] = key.validate(table[key.name], f"{head}{label}")
            elif key.default is REQUIRED:
                raise ConfigError(f"{head}missing key '{key.name}' ({key.doc})")
            elif key.default is not None:
                out[key.name] = key.validate(key.default, f"{head}{label}")
        return out

    def rows(self, prefix: str = "") -> list[tuple[str, str, str, str, str]]:
        """``(key, type, unit, default, doc)`` of every key, sub-tables' keys dotted after it;
        ``default`` a TOML literal (:func:`toml_value`), ``-`` when absence has its own meaning
        (the doc says which), ``required``."""
        rows = []
        for key in self.keys:
            name = f"{prefix}{key.name}"
            default = ("-" if key.default is None else "required" if key.default is REQUIRED
                       else toml_value(key.default))
            rows.append((name, key.type, key.unit or "-", default, key.doc))
            if key.schema is not None:
                sub = f"{name}[]." if key.type == "tables" else f"{name}."
                rows += key.schema.rows(sub)
        return rows


def format_rows(rows: list[tuple[str, str, str, str, str]]) -> str:
    """The ``--keys`` table: one line per key, aligned columns."""
    head = ("key", "type", "unit", "default", "doc")
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(4)]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r[:4], widths)) + "  " + r[4]
                     for r in [head, *rows])

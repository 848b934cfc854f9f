"""Tracking gains of an export: defaults, a gains file, integral action.

A gains file is TOML with up to two tables, keyed by output name (``problem.output_names``)::

    [gains]            # L_{i,0..r_i-1}: the order-k error gain first (the paper's L1, L2, L3)
    vx = [30.0, 20.0, 7.5]
    phi = [32.0, 15.0]

    [integral]         # optional: integral action on these outputs with these gains L_I
    vz = 10.0

Outputs not listed keep the defaults (:meth:`ioext_pin.engine.tracking.TrackingGains.defaults`:
the paper's gains). ``integral=True`` (``--integral``) adds integral action with the default
integral gain on every output the file does not set (the simulator's ``integral = true``).
Every polynomial is checked Hurwitz (:class:`~ioext_pin.errors.GainError`).
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from ioext_pin.engine.theorem import IOExtProblem
from ioext_pin.engine.tracking import TrackingGains, default_integral_gain
from ioext_pin.errors import ConfigError
from ioext_pin.inputs import parse_toml, read_text_file
from ioext_pin.schema import finite_numbers

__all__ = ["export_gains"]


def _read(path: Path) -> dict[str, Any]:
    try:
        return parse_toml(read_text_file(path, "gains file"), f"gains file {path}")
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"gains file {path}: not valid TOML ({exc})") from None


def export_gains(problem: IOExtProblem, path: str | Path | None = None,
                 integral: bool = False) -> TrackingGains:
    """Gains for ``problem`` from the defaults, the gains file ``path`` and ``integral``.

    Raises :class:`ConfigError` for an unreadable file, unknown tables or outputs, or rows of
    the wrong length, and :class:`~ioext_pin.errors.GainError` for non-Hurwitz gains.
    """
    names, rho = problem.output_names, problem.defined_relative_degree()
    rows = {n: list(g) for n, g in zip(names, TrackingGains.defaults(names, rho).gains)}
    explicit: dict[str, float] = {}
    if path is not None:
        path = Path(path)
        data = _read(path)
        unknown = sorted(set(data) - {"gains", "integral"})
        if unknown:
            raise ConfigError(f"gains file {path}: unknown tables {unknown} "
                              "(expected [gains] and [integral])")
        for table in ("gains", "integral"):
            entries = data.get(table, {})
            if not isinstance(entries, dict):
                raise ConfigError(f"gains file {path}: {table} must be a table")
            bad = sorted(set(entries) - set(names))
            if bad:
                raise ConfigError(f"gains file {path}: [{table}] names unknown outputs {bad} "
                                  f"(outputs: {list(names)})")
        for name, value in data.get("gains", {}).items():
            row = list(finite_numbers(f"gains file {path}: gains.{name}",
                                      value if isinstance(value, list) else [value]))
            r = rho[names.index(name)]
            if len(row) != r:
                raise ConfigError(f"gains file {path}: gains.{name} needs {r} gains (orders "
                                  f"0..{r - 1}), got {len(row)}")
            rows[name] = row
        for name, value in data.get("integral", {}).items():
            gain = finite_numbers(f"gains file {path}: integral.{name}",
                                  value if isinstance(value, list) else [value])
            if len(gain) != 1:
                raise ConfigError(f"gains file {path}: integral.{name} must be one number")
            explicit[name] = gain[0]
    gains = TrackingGains(names, tuple(tuple(rows[n]) for n in names))
    chosen = {n: default_integral_gain(rows[n]) for n in names} if integral else {}
    chosen.update(explicit)
    return gains.with_integral(chosen)

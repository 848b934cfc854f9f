"""The identified internal-controller model file (TOML), for ``check``, ``simulate``, ``export``.

Format (SI units; frames: body FLU)::

    # written by `ioext identify`
    format = "ioext-internal-controller/1"

    [internal_controller]
    mass = 2.25                        # m_c (kg): the mass the controller was certified with
    inertia = [[0.0207, 0.0, 0.0],     # J_c (kg m^2), 3x3 symmetric, body FLU
               [0.0, 0.0207, 0.0],
               [0.0, 0.0, 0.0207]]

    [internal_controller.gains]        # K_i per primary output, orders 0 .. r_j - 1
    vx = [8.0, 12.0, 6.0]              # (slot layout of engine.systems.InternalController)
    vy = [8.0, 12.0, 6.0]
    vz = [8.0, 12.0, 6.0]
    psi = [4.0, 4.0]

    [std]                              # standard errors, same names (m_c, Jxx, ..., K_vx_0, ...)
    m_c = 0.001
    ...

    [fit]                              # per channel: rms, r2, scale; and the verdict
    fits = true
    message = "..."
    [fit.tau_x]
    rms = 0.03
    r2 = 0.95
    scale = 0.2

    [log]
    file = "flight.ulg"
    segment = [12.0, 72.0]             # s since boot
    derived = []                       # signals obtained by differentiation

Only ``format`` and ``[internal_controller]`` are needed by a reader; the rest is provenance.
A consumer builds the internal controller with ``InternalController(problem.system,
model.gain_rows())`` and the certified model from ``mass`` / ``inertia``.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ioext_pin.errors import ConfigError
from ioext_pin.inputs import parse_toml, read_text_file
from ioext_pin.outputs import write_atomic
from ioext_pin.platforms.internal_model import RHO1
from ioext_pin.schema import rigid_body_problem

if TYPE_CHECKING:
    from ioext_pin.flightlog.identify import Estimate

__all__ = ["InternalModel", "write_model", "read_model", "FORMAT"]

FORMAT = "ioext-internal-controller/1"
OUTPUTS = ("vx", "vy", "vz", "psi")


@dataclass(frozen=True)
class InternalModel:
    """The internal controller's model: ``mass`` (kg), ``inertia`` (3x3 kg m^2), ``gains``
    (11, slot layout)."""

    mass: float
    inertia: np.ndarray
    gains: np.ndarray

    def gain_rows(self) -> list[list[float]]:
        """Per primary output the gains ``K_0 .. K_{r-1}`` (``InternalController``'s input)."""
        cuts = np.cumsum((0,) + RHO1)
        return [self.gains[a:b].tolist() for a, b in zip(cuts[:-1], cuts[1:])]


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(float(v))


def write_model(path: str | Path, estimate: Estimate, *, log_file: str,
                segment: tuple[float, float]) -> Path:
    """Write an :class:`~ioext_pin.flightlog.identify.Estimate` as the model file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    J = estimate.inertia
    rows = InternalModel(estimate.mass, J, estimate.gains).gain_rows()
    lines = ["# written by `ioext identify`: the identified certified internal controller",
             f"format = {_toml_value(FORMAT)}", "", "[internal_controller]",
             f"mass = {_toml_value(estimate.mass)}",
             f"inertia = {_toml_value([list(r) for r in J])}", f"inertia_model = "
             f"{_toml_value(estimate.inertia_kind)}", "", "[internal_controller.gains]"]
    lines += [f"{y} = {_toml_value(r)}" for y, r in zip(OUTPUTS, rows)]
    lines += ["", "[std]"]
    lines += [f"{n} = {_toml_value(s) if np.isfinite(s) else _toml_value('not estimable')}"
              for n, s in zip(estimate.names, estimate.std)]
    lines += ["", "[fit]", f"fits = {_toml_value(estimate.fits)}",
              f"message = {_toml_value(estimate.message)}",
              f"r2_threshold = {_toml_value(estimate.r2_threshold)}"]
    for c, q in estimate.fit.items():
        lines += [f"[fit.{c}]"] + [f"{k} = {_toml_value(v)}" for k, v in q.items()]
    lines += ["", "[log]", f"file = {_toml_value(log_file)}",
              f"segment = {_toml_value(list(segment))}",
              f"derived = {_toml_value(list(estimate.derived))}", ""]
    write_atomic(path, "\n".join(lines))
    return path


def read_model(path: str | Path) -> InternalModel:
    """Read a model file (:class:`ConfigError` with one line on any problem)."""
    path = Path(path)
    what = "internal-controller model file"
    if not path.exists() and not path.is_symlink():
        raise ConfigError(f"{path}: {what} not found")
    try:
        data = parse_toml(read_text_file(path, what), f"{what} {path}")
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: cannot read internal-controller model ({exc})") from None
    if data.get("format") != FORMAT:
        raise ConfigError(f"{path}: format must be {FORMAT!r}, got {data.get('format')!r}")
    ic = data.get("internal_controller", {})
    try:
        mass = float(ic["mass"])
        J = np.asarray(ic["inertia"], float)
        gains = np.concatenate([np.asarray(ic["gains"][y], float) for y in OUTPUTS])
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: [internal_controller] needs mass, inertia (3x3) and gains "
                          f"{', '.join(OUTPUTS)} ({exc})") from None
    if gains.shape != (sum(RHO1),) or not np.isfinite(gains).all():
        raise ConfigError(f"{path}: gains must be {list(RHO1)} finite numbers per output "
                          f"({', '.join(OUTPUTS)})")
    problem = rigid_body_problem(mass, J)
    if problem is not None:
        raise ConfigError(f"{path}: [internal_controller] {problem}")
    return InternalModel(mass, J, gains)

"""The hover loop in one call: a python-control ``StateSpace`` and its plant-input margins.

For notebooks: :func:`hover_loop` is the closed loop ``ioext verify`` analyses at hover
(:func:`~ioext_pin.linear.margins.closed_loop_system` of the simulator's own
:class:`~ioext_pin.linear.loop.ClosedLoop`, hover reference, trimmed hover state) with the
three position states removed; :func:`hover_margins` its loop-at-a-time margins at the plant
input as a :class:`Margins` object, computed by the very functions verify uses
(:func:`~ioext_pin.linear.margins.plant_input_margins`,
:func:`~ioext_pin.linear.margins.margin_failures`), so the numbers are verify's.

``source`` names the MODEL platform the controllers are built from: ``None`` (the bundled
Quad-IO), a bundled name or platform file, a loaded :class:`~ioext_pin.platforms.model.Platform`
or a problem built from one (then that platform object is also the true plant: a
``with_mismatch`` platform is a model mismatch), or a scenario / setup (its gains, internal
controller and plant; its reference is replaced by hover).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import control
import numpy as np

from ioext_pin.errors import ConfigError
from ioext_pin.linear.loop import LOOP_KINDS, ClosedLoop, hover_reference
from ioext_pin.linear.margins import (
    MIN_GAIN_MARGIN_DB,
    MIN_PHASE_MARGIN_DEG,
    closed_loop_system,
    margin_failures,
    plant_input_margins,
)
from ioext_pin.platforms.model import Platform
from ioext_pin.schema import did_you_mean
from ioext_pin.sim.scenario import Scenario
from ioext_pin.sim.setup import Setup

__all__ = ["POSITION_STATES", "hover_closed_loop", "hover_loop", "hover_margins",
           "ChannelMargin", "Margins", "channel_names"]

#: the states removed from :func:`hover_loop` (world position of the body origin, m)
POSITION_STATES = ("px", "py", "pz")


def _setup(source: Any) -> tuple[Setup, Platform | None]:
    """The scenario-1 setup of ``source`` (module docstring) and the true plant it names."""
    from ioext_pin.platforms.model import platform_path
    from ioext_pin.sim.scenario import load_scenario
    from ioext_pin.sim.setup import as_setup, resolve

    if isinstance(source, (Setup, Scenario)):
        return as_setup(source), None
    if hasattr(source, "manipulator"):
        raise ConfigError("an aerial manipulator's hover loop is ioext verify's arm analysis "
                          "(ioext_pin.linear.arm), not this rigid-body loop")
    platform = getattr(source, "platform", source)
    if isinstance(platform, Platform):
        file = platform.platform_file
        return resolve(load_scenario("scenario1").replace(platform=str(file))), platform
    if source is not None and not isinstance(source, (str, Path)):
        raise ConfigError(f"hover loop of a {type(source).__name__}: give a platform name or "
                          "file, a Platform, a problem or a scenario")
    file = platform_path(source)
    return resolve(load_scenario("scenario1").replace(platform=str(file))), None


def hover_closed_loop(source: Any = None, *, controller: str = "quad-io",
                      integral: bool = False) -> tuple[ClosedLoop, np.ndarray]:
    """The simulator's closed loop at hover and its trimmed hover state ``X0`` (at rest,
    level, ``f3`` = the true weight, at ``(0, 0, 10)`` m): exactly what ``ioext verify``
    linearizes (``integral``: integral action on the outputs the scenario names)."""
    if controller not in LOOP_KINDS:
        raise ConfigError(f"controller must be one of {', '.join(LOOP_KINDS)}, got "
                          f"{controller!r}{did_you_mean(str(controller), LOOP_KINDS)}")
    setup, plant = _setup(source)
    loop = ClosedLoop(controller, setup.replace(integral=integral, reference=hover_reference()),
                      plant)
    return loop, loop.hover_state()


def hover_loop(source: Any = None, *, controller: str = "quad-io",
               integral: bool = False) -> control.StateSpace:
    """The closed loop linearized at hover as a ``control.StateSpace`` (continuous time, SI).

    Inputs: ``d_v1_<slot>`` / ``d_u2_<i>`` additive disturbances at the plant input (the
    internal controller's references ``v1`` = ``d2f3`` N/s^2 and ``tau`` N m, the auxiliary
    inputs ``u2``) and ``delta[i]`` the internal reference perturbation slots. Outputs: the
    tracked outputs (m/s, rad) then the total plant inputs ``<slot>_in``. States: the loop's
    states (:attr:`ClosedLoop.state_names`) **without the positions** ``px, py, pz``: at hover
    no state and no output depends on where the vehicle is (their columns of ``A`` and ``C``
    are exactly zero, checked), so they are unobservable integrators ``p' = v`` at 0, and
    removing them leaves every transfer function unchanged. What remains has the designed
    error poles (Quad-IO: all 15 states; a :class:`ConfigError` if the positions are coupled).
    Flagged, not removed: the plain ``"quad"`` loop keeps the idle auxiliary actuators
    (``f1, f2, df1, df2``: double integrators at 0 that only ``d_u2_*`` drives, the
    commercial platform has no such rotors), so it has 4 poles at 0 besides its 11 designed.
    """
    loop, X0 = hover_closed_loop(source, controller=controller, integral=integral)
    sys = closed_loop_system(loop, X0)
    names = list(sys.state_labels)
    drop = [names.index(n) for n in POSITION_STATES]
    if np.any(sys.A[:, drop] != 0.0) or np.any(sys.C[:, drop] != 0.0):
        raise ConfigError(f"{controller} hover loop: a state or output depends on the position, "
                          "the positions cannot be removed")
    keep = [i for i in range(len(names)) if i not in drop]
    return control.ss(sys.A[np.ix_(keep, keep)], sys.B[keep], sys.C[:, keep], sys.D,
                      states=[names[i] for i in keep], inputs=list(sys.input_labels),
                      outputs=list(sys.output_labels), name=f"hover_loop_{controller}")


def channel_names(loop: ClosedLoop, slots: list[str]) -> dict[str, str]:
    """Reader names of the plant-input slots of :func:`closed_loop_system`: ``v1_*`` as the
    internal controller's outputs (``d2f3, tau_x, tau_y, tau_z``: the problem's primary
    inputs), ``u2_i`` as the i-th auxiliary input (``d2f1``, ...); the slot itself when the
    counts differ."""
    problem = loop.problem
    v1 = [s for s in slots if s.startswith("v1_")]
    u2 = [s for s in slots if s.startswith("u2_")]
    primary = list(problem.system.primary_input_names)
    aux = list(problem.input_names[problem.p1:])
    names = {s: s for s in slots}
    if len(primary) == len(v1):
        names.update(zip(v1, primary))
    if len(aux) == len(u2):
        names.update(zip(u2, aux))
    return names


@dataclass(frozen=True)
class ChannelMargin:
    """Margins of one plant-input channel, the others closed (python-control's negative
    feedback reading, :func:`~ioext_pin.linear.margins.channel_margins`).

    Attributes
    ----------
    name : the input (``d2f3``, ``tau_x``, ..., ``d2f1``). slot : verify's label (``v1_vx``).
    gain_margin_db : the gain margin closest to 0 dB (dB; negative: a gain DROP by that much
        destabilizes), None without a phase crossover (stable for every gain).
    gain_margins_db : every kept crossover's (dB).
    phase_margin_deg : deg (None without a gain crossover).
    phase_crossover_rad_s, gain_crossover_rad_s : rad/s (None when absent).
    note : why a margin is absent ("" otherwise).
    """

    name: str
    slot: str
    gain_margin_db: float | None
    gain_margins_db: tuple[float, ...]
    phase_margin_deg: float | None
    phase_crossover_rad_s: float | None
    gain_crossover_rad_s: float | None
    note: str = ""


@dataclass(frozen=True)
class Margins:
    """Plant-input margins of a loop at hover, checked against minimums.

    Attributes
    ----------
    controller : ``"quad-io"`` or ``"quad"``. channels : one :class:`ChannelMargin` per closed
    channel. min_gain_margin_db (dB, both ways), min_phase_margin_deg (deg) : the minimums
    (``ioext verify``'s defaults 6 dB, 30 deg). failures : one line per channel below a minimum
    (verify's :func:`~ioext_pin.linear.margins.margin_failures`). input_sensitivity_peak_db :
    peak of the input sensitivity with one diagonal input scaling (dB; 0 dB: no disturbance
    amplified), None when infinite. report : verify's ``plant_input_margins`` dictionary.
    """

    controller: str
    channels: tuple[ChannelMargin, ...]
    min_gain_margin_db: float
    min_phase_margin_deg: float
    failures: tuple[str, ...]
    input_sensitivity_peak_db: float | None
    report: dict[str, Any] = field(repr=False, compare=False)

    @property
    def passed(self) -> bool:
        """Every channel meets both minimums."""
        return not self.failures

    def __getitem__(self, name: str) -> ChannelMargin:
        """The channel named ``name`` (``"d2f3"``) or labelled ``slot`` (``"v1_vx"``)."""
        for c in self.channels:
            if name in (c.name, c.slot):
                return c
        names = tuple(c.name for c in self.channels)
        raise KeyError(f"no channel {name!r}{did_you_mean(name, names)}; channels: "
                       f"{', '.join(names)}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the verdict, minimums, failures and per-channel margins."""
        return {"controller": self.controller, "passed": self.passed,
                "min_gain_margin_db": self.min_gain_margin_db,
                "min_phase_margin_deg": self.min_phase_margin_deg,
                "failures": list(self.failures),
                "input_sensitivity_peak_db": self.input_sensitivity_peak_db,
                "channels": {c.name: {"slot": c.slot, "gain_margin_db": c.gain_margin_db,
                                      "phase_margin_deg": c.phase_margin_deg,
                                      "phase_crossover_rad_s": c.phase_crossover_rad_s,
                                      "gain_crossover_rad_s": c.gain_crossover_rad_s}
                             for c in self.channels}}

    def _verdict(self) -> str:
        return "passed" if self.passed else "FAILED"

    def __repr__(self) -> str:
        from ioext_pin.reprs import one_line

        worst = min((c for c in self.channels if c.phase_margin_deg is not None),
                    key=lambda c: c.phase_margin_deg or 0.0, default=None)
        facts: list[tuple[str, object]] = [("verdict", self._verdict()), (
            "minimums", f"{self.min_gain_margin_db:g} dB, {self.min_phase_margin_deg:g} deg")]
        if worst is not None:
            facts.append(("smallest phase margin [deg]",
                          f"{worst.phase_margin_deg:.3g} at {worst.name}"))
        return one_line("Margins", f"{self.controller} at hover", facts)

    def _repr_html_(self) -> str:
        from ioext_pin.reprs import html_table

        def value(v: float | None, note: str = "none") -> object:
            return note if v is None else v

        rows: list[tuple[str, object]] = [
            ("verdict", self._verdict()),
            ("minimums", f"gain {self.min_gain_margin_db:g} dB both ways, phase "
                         f"{self.min_phase_margin_deg:g} deg"),
            ("input sensitivity peak, scaled [dB]", value(self.input_sensitivity_peak_db))]
        rows += [("failure", line) for line in self.failures]
        return html_table(
            f"plant-input margins of {self.controller} at hover (one channel open at a time)",
            rows, columns=("input", "slot", "gain margin [dB]", "phase margin [deg]",
                           "phase crossover [rad/s]", "gain crossover [rad/s]"),
            table=[(c.name, c.slot, value(c.gain_margin_db, "none (every gain)"),
                    value(c.phase_margin_deg), value(c.phase_crossover_rad_s),
                    value(c.gain_crossover_rad_s)) for c in self.channels])


def _db(ratio: float | None) -> float | None:
    return None if ratio is None or not ratio > 0 else 20.0 * math.log10(ratio)


def hover_margins(source: Any = None, *, controller: str = "quad-io", integral: bool = False,
                  min_gain_margin_db: float = MIN_GAIN_MARGIN_DB,
                  min_phase_margin_deg: float = MIN_PHASE_MARGIN_DEG) -> Margins:
    """Loop-at-a-time plant-input margins of the hover loop (:func:`hover_closed_loop`) as
    ``ioext verify`` computes them, named by input (:func:`channel_names`), with ``passed``
    against the minimums (dB both ways, deg)."""
    loop, X0 = hover_closed_loop(source, controller=controller, integral=integral)
    report = plant_input_margins(closed_loop_system(loop, X0))
    names = channel_names(loop, list(report["channels"]))
    channels = tuple(
        ChannelMargin(name=names[slot], slot=slot, gain_margin_db=m["gain_margin_db"],
                      gain_margins_db=tuple(m["gain_margins_db"]),
                      phase_margin_deg=m["phase_margin_deg"],
                      phase_crossover_rad_s=m["phase_crossover_rad_s"],
                      gain_crossover_rad_s=m["gain_crossover_rad_s"],
                      note="; ".join(m[k] for k in ("gain_margin_reason",
                                                    "phase_margin_deg_reason") if k in m))
        for slot, m in report["channels"].items())
    failures = margin_failures(
        {"channels": {f"{names[s]} ({s})": m for s, m in report["channels"].items()}},
        min_gain_margin_db=min_gain_margin_db, min_phase_margin_deg=min_phase_margin_deg)
    return Margins(controller=controller, channels=channels,
                   min_gain_margin_db=float(min_gain_margin_db),
                   min_phase_margin_deg=float(min_phase_margin_deg), failures=tuple(failures),
                   input_sensitivity_peak_db=_db(report["input_sensitivity_peak_scaled"]),
                   report=report)

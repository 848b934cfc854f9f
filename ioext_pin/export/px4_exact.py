"""The exact outer loop over PX4 for the export: its CasADi functions and its Python reference.

``ioext export --target px4 --outer-loop exact`` (the default over PX4's controller) generates
the C of :class:`~ioext_pin.px4.outer_loop.Px4OuterLoop` (issue 29 item 4) from two SX
Functions of one composite (:class:`~ioext_pin.px4.composite.Px4CompositeProblem`):

- ``start(meas) -> mirror``: the mirror at the first tick (the hover trim with the measured
  rigid-body states, the velocity setpoint at the measured velocity, PX4's vertical integral
  empty: ``Px4OuterLoop.__init__``);
- ``tick(mirror, meas, yd) -> (mirror_next, sent, u, cond)``: one tick of
  ``Px4OuterLoop.tick``: the measured states into the mirror, the tracking law ``w`` (poles at
  ``-pole``), ``u = Γ^-1 (w - l)``, RK4 of the composite over the period with ``u`` held
  (:func:`~ioext_pin.px4.outer_loop.mirror_step`); ``sent`` the mid-period values PX4 reads
  (ENU: velocity setpoint, acceleration feed-forward, yaw, yaw rate, then the auxiliary ``d2f``),
  ``cond`` the 1-norm condition number of Γ at the completed mirror.

``meas`` is ``[p, v, phi, theta, psi, w]`` (ENU/FLU, the plant's first 12 states), then the
auxiliary thrusts and their rates (``f1, f2, ..., df1, df2, ...``). :class:`ExactPx4Adapter` is
the Python reference of the generated ``ioext_px4_step`` (the rules of
:mod:`ioext_pin.export.px4_adapter`, the law :class:`Px4OuterLoop` itself); its records are what
``make test`` compares the C with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ioext_pin.engine.systems import derivative_name
from ioext_pin.engine.tracking import tracking_law_fn
from ioext_pin.errors import ConfigError, SingularityError
from ioext_pin.export.controller import Status
from ioext_pin.export.outer_loop import DEFAULT_MAX_CONDITION, condition_1
from ioext_pin.export.px4_adapter import (
    MotorModel,
    ThrustEstimate,
    core_state,
    trajectory_setpoint,
)
from ioext_pin.px4.composite import Px4CompositeProblem
from ioext_pin.px4.loop import ENU_TO_NED
from ioext_pin.px4.outer_loop import Px4OuterLoop, mirror_step, pole_gains

__all__ = ["ExactLoop", "exact_loop", "ExactPx4Adapter", "ExactStep", "N_SENT"]

#: mid-period values sent per tick before the auxiliary d2f: velocity (3), acceleration (3),
#: yaw, yaw rate (ENU)
N_SENT = 8


@dataclass(frozen=True, eq=False)
class ExactLoop:
    """The exact loop's generated functions (module docstring) and settings.

    Attributes
    ----------
    composite : the composite. period : s. pole : tracking poles at ``-pole`` (1/s).
    substeps : RK4 steps per half period. max_condition : the C's largest accepted
    ``cond_1(Γ)``. start, tick : the SX Functions. aux_index : mirror index of each entry of
    ``meas[12:]``. n_meas : ``12 + 2 k``.
    """

    composite: Px4CompositeProblem
    period: float
    pole: float
    substeps: int
    max_condition: float
    start: ca.Function
    tick: ca.Function
    aux_index: tuple[int, ...]

    @property
    def n_meas(self) -> int:
        return 12 + len(self.aux_index)

    @property
    def n_aux(self) -> int:
        return len(self.composite.aux_channel_names)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready settings and sizes."""
        c = self.composite
        return {"outer_loop": "exact", "period_s": self.period, "rate_hz": 1.0 / self.period,
                "pole": self.pole, "substeps": self.substeps,
                "max_condition": self.max_condition, "n_mirror": c.n, "n_u": c.m,
                "mirror": list(c.state_names), "inputs": list(c.input_names),
                "relative_degree": [int(r) for r in c.defined_relative_degree()],
                "instructions": self.tick.n_instructions(), "composite": c.description}


def exact_loop(composite: Px4CompositeProblem, period: float, pole: float, substeps: int = 4,
               max_condition: float = DEFAULT_MAX_CONDITION) -> ExactLoop:
    """The functions of :class:`ExactLoop` for ``composite`` (ConfigError on bad settings)."""
    for name, value in (("period", period), ("pole", pole)):
        if not (math.isfinite(value) and value > 0.0):
            raise ConfigError(f"the exact PX4 loop's {name} must be finite and > 0, got {value}")
    if not (math.isfinite(max_condition) and max_condition > 1.0):
        raise ConfigError(f"max_condition must be a finite number > 1, got {max_condition}")
    names = composite.state_names
    aux = tuple(names.index(derivative_name(c, lvl)) for lvl in (0, 1)
                for c in composite.aux_channel_names)
    meas = ca.SX.sym("meas", 12 + len(aux))
    index = {i: meas[i] for i in range(12)} | {j: meas[12 + i] for i, j in enumerate(aux)}
    trim = composite.hover_trim_state()
    trim[names.index("vint_d")] = 0.0
    start = [meas[i] if i < 12 else ca.SX(float(v)) for i, v in enumerate(trim)]
    for a, i in zip("xyz", range(3, 6)):
        start[names.index(f"vsp_{a}")] = meas[i]
    start_fn = ca.Function("ioext_px4_start", [meas], [ca.vertcat(*start)], ["meas"], ["mirror"])
    mirror = ca.SX.sym("mirror", composite.n)
    m = ca.vertcat(*[index.get(i, mirror[i]) for i in range(composite.n)])
    n_yd = sum(r + 1 for r in composite.defined_relative_degree())
    yd = ca.SX.sym("yd", n_yd)
    w = tracking_law_fn(pole_gains(composite, pole))(yd, composite.output_derivatives_fn(m),
                                                 ca.SX(0, 1))[0]
    u = composite.compensator_fn(m, w)
    mid, end = mirror_step(composite, float(period), int(substeps))(m, u)
    acc_ff = ca.mtimes(ca.DM(ENU_TO_NED), composite.signals_fn(mid)[6])
    sp = [names.index(n) for n in ("vsp_x", "vsp_y", "vsp_z")]
    sent = ca.vertcat(mid[sp], acc_ff, mid[names.index("psi_sp")], mid[names.index("dpsi_sp")],
                      *[mid[names.index(f"d2{c}")] for c in composite.aux_channel_names])
    cond = condition_1(composite.Gamma_fn(m))
    outputs = ca.cse([ca.densify(e) for e in (end, sent, u, cond)])
    tick = ca.Function("ioext_px4_tick", [mirror, meas, yd], outputs,
                       ["mirror", "meas", "yd"], ["mirror_next", "sent", "u", "cond"])
    return ExactLoop(composite, float(period), float(pole), int(substeps), float(max_condition),
                     start_fn, tick, aux)


@dataclass(frozen=True)
class ExactStep:
    """One step's outputs (the C's ``ioext_px4_step``).

    Attributes
    ----------
    setpoint : (14,) trajectory_setpoint (position and jerk NaN, velocity, acceleration NED,
        yaw, yawspeed). aux_thrust, aux_rate : (k,) the auxiliary commands for the next step
        (N, N/s). d2f : (k,) their d2f (N/s^2). u : (m,) the composite input. status :
        :class:`Status`. f3, df3 : the thrust set-point's motor-model estimate (N, N/s).
        mirror : (n,) the mirror after the step. limits_inactive : whether PX4's limits are
        inactive at the mirror's state (False on errors).
    """

    setpoint: np.ndarray
    aux_thrust: np.ndarray
    aux_rate: np.ndarray
    d2f: np.ndarray
    u: np.ndarray
    status: Status
    f3: float
    df3: float
    mirror: np.ndarray
    limits_inactive: bool


class ExactPx4Adapter:
    """The Python reference of the exact loop's ``ioext_px4_step`` over :class:`Px4OuterLoop`.

    Rules (those of :class:`~ioext_pin.export.px4_adapter.Px4Adapter`, with the mirror): ``t``
    or ``dt`` not finite, ``dt < 0``, ``|dt - period| > period / 2`` or ``t`` before the
    previous step -> ``BAD_ARGUMENT``; a non-finite estimate -> ``NON_FINITE`` (nothing
    changes); the thrust set-point's motor-model estimate ``f3, df3`` advances (reported; the
    law reads the mirror's ``f3, df3``, as :class:`Px4OuterLoop`); the first valid step starts
    the mirror; ``cond_1(Γ)`` of the completed mirror above ``max_condition`` (or NaN) ->
    ``SINGULAR`` with the mirror unchanged. On any error the setpoint is the last valid one
    (hover, yaw north, before the first) and the auxiliary thrusts are held (rates 0).
    """

    def __init__(self, loop: ExactLoop, motor: MotorModel) -> None:
        self.loop, self.motor = loop, motor
        self._cond = ca.Function("cond", [loop.composite.system.x],
                                 [condition_1(loop.composite.Gamma_fn(loop.composite.system.x))])
        self.reset()

    def reset(self) -> None:
        """A fresh start: no mirror, no motor-model state, hover as the safe setpoint."""
        self.outer: Px4OuterLoop | None = None
        self.thrust = ThrustEstimate(self.motor)
        self.safe = trajectory_setpoint(np.zeros(3), np.zeros(3), 0.0, 0.0, jerk=None)

    def step(self, t: float, estimate: np.ndarray, yd: np.ndarray, dt: float) -> ExactStep:
        """One step at ``t`` (s): flat ``estimate`` (:func:`~ioext_pin.export.px4_adapter.
        estimate_width`), the composite's desired slots ``yd``, ``dt`` (s) until the next."""
        e = np.asarray(estimate, float)
        k = self.loop.n_aux
        period = self.loop.period
        if not (math.isfinite(t) and math.isfinite(dt) and dt >= 0.0
                and abs(dt - period) <= 0.5 * period) or not self.thrust.accepts(t):
            return self._safe(e, Status.BAD_ARGUMENT)
        if not np.isfinite(e).all():
            return self._safe(e, Status.NON_FINITE)
        self.thrust.update(t, float(e[13]))
        core = core_state(e, self.thrust.f3, self.thrust.df3)
        x = core[:14 + 2 * k]
        if self.outer is None:
            self.outer = Px4OuterLoop(self.loop.composite, x, period, self.loop.pole,
                                      self.loop.substeps)
        cond = float(self._cond(self.outer.measured(x)))
        if not cond <= self.loop.max_condition:
            return self._safe(e, Status.SINGULAR)
        before = self.outer.mirror.copy()
        try:
            sent = self.outer.tick(x, np.asarray(yd, float))
        except SingularityError:
            self.outer.mirror = before
            return self._safe(e, Status.SINGULAR)
        if not (np.isfinite(self.outer.mirror).all() and np.isfinite(sent.u).all()):
            self.outer.mirror = before
            return self._safe(e, Status.NON_FINITE)
        self.safe = trajectory_setpoint(ENU_TO_NED @ sent.velocity, ENU_TO_NED @ sent.acceleration,
                                        sent.yaw, sent.yaw_rate, jerk=None)
        f, df = e[14:14 + k], e[14 + k:14 + 2 * k]
        return ExactStep(self.safe.copy(), f + dt * df + 0.5 * dt * dt * sent.d2f_aux,
                         df + dt * sent.d2f_aux, sent.d2f_aux.copy(), sent.u.copy(), Status.OK,
                         self.thrust.f3, self.thrust.df3, self.outer.mirror.copy(),
                         sent.limits_inactive)

    def _safe(self, e: np.ndarray, status: Status) -> ExactStep:
        k, n = self.loop.n_aux, self.loop.composite.n
        held = e[14:14 + k] if np.isfinite(e[14:14 + k]).all() else np.zeros(k)
        mirror = np.full(n, math.nan) if self.outer is None else self.outer.mirror.copy()
        return ExactStep(self.safe.copy(), held.copy(), np.zeros(k), np.zeros(k),
                         np.zeros(self.loop.composite.m), status, self.thrust.f3,
                         self.thrust.df3, mirror, False)

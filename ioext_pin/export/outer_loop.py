"""The complete outer loop of Theorem 1 as one CasADi Function, and its slot layouts by name.

:func:`outer_loop` composes the public engine functions of an
:class:`~ioext_pin.engine.theorem.IOExtProblem` exactly as the simulator's Quad-IO controller does
(:mod:`ioext_pin.sim.controllers`, without the simulation-only parts: reference perturbations,
the internal controller itself and the force task's contact feed-forward)::

    y_derivs          = output_derivatives_fn(x)              # y_i^(k), k < r_i
    w, zeta_dot       = tracking_law_fn(gains)(yd, y_derivs, zeta)
    u                 = compensator_fn(x, w)                   # Gamma^-1 (w - l)
    refs              = reference_assignment_fn(x, u[:p1])     # internal controller's slots
    u2                = u[p1:]                                 # auxiliary inputs
    cond              = ||Gamma(x)||_1 ||Gamma(x)^-1||_1       # 1-norm condition number
                        (wide Gamma: sqrt(cond_1(Gamma Gamma^T)))

Signature: ``outer_loop(x[n], yd[n_yd], zeta[n_zeta]) -> (refs[n_refs], u2[m - p1],
zeta_dot[n_zeta], cond)``. Sizes follow the problem: ``n_yd = sum(r_i + 1)`` desired slots
(output-major, orders ``0..r_i``), ``n_refs = sum(rho1_j + 1)`` reference slots (output-major,
orders ``0..rho1_j``), ``m - p1`` auxiliary inputs (``m`` = inputs of the compensator), one
integral state per output with integral action.

The condition number is the safety test of every step (:mod:`ioext_pin.export.controller`): a
step is valid when ``cond <= max_condition`` and every output is finite. The default threshold
is the simulator's (``[limits] max_condition = 1e8`` of the scenarios).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ioext_pin.engine.theorem import IOExtProblem
from ioext_pin.engine.tracking import TrackingGains, tracking_law_fn
from ioext_pin.errors import ConfigError
from ioext_pin.units import state_unit

__all__ = ["OuterLoop", "outer_loop", "DEFAULT_MAX_CONDITION", "FUNCTION_NAME", "Slot",
           "state_unit", "output_unit", "slot_unit", "condition_1"]

#: Largest accepted 1-norm condition number of Gamma (the scenarios' ``max_condition``).
DEFAULT_MAX_CONDITION = 1e8
#: Name of the generated C function (and prefix of its symbols).
FUNCTION_NAME = "ioext_outer_loop"

def slot_unit(problem: IOExtProblem, name: str) -> tuple[str, str]:
    """``(unit, meaning)`` of the state, input or output ``name`` of ``problem``: an aerial
    manipulator's joint states and commands by the joint (revolute: rad, rad/s, N m; prismatic:
    m, m/s, N; the meaning names the URDF joint), the point its flight controller regulates for
    ``p*``, ``v*``; else :func:`ioext_pin.units.state_unit`."""
    from ioext_pin.platforms.joint_torques import joint_unit

    manip = getattr(problem, "manipulator", None)
    if manip is not None:
        for j in manip.joints:
            q, v, f = (("rad", "rad/s") if j.revolute else ("m", "m/s")) + (joint_unit(j),)
            kind = "revolute" if j.revolute else "prismatic"
            table = {f"q_{j.alias}": (q, f"position of the {kind} joint {j.name}"),
                     f"dq_{j.alias}": (v, f"velocity of the {kind} joint {j.name}"),
                     f"tau_{j.alias}": (f, f"effort command of the {kind} joint {j.name}"),
                     f"qr_{j.alias}": (q, f"servo position reference of the {kind} joint "
                                          f"{j.name}")}
            if name in table:
                return table[name]
        if manip.internal_velocity == "com" and name[:1] in "pv" and name[1:] in ("x", "y", "z"):
            unit, meaning = state_unit(name)
            return unit, meaning.replace("the body origin", "the robot's centre of mass")
    return state_unit(name)


def output_unit(name: str, order: int, problem: IOExtProblem | None = None) -> str:
    """Unit of the ``order``-th time derivative of output ``name`` (of ``problem``:
    :func:`slot_unit`)."""
    base = (state_unit(name) if problem is None else slot_unit(problem, name))[0]
    if order == 0:
        return base
    if base.endswith("/s"):
        base, order = base[:-2], order + 1
    return f"{base}/s" if order == 1 else f"{base}/s^{order}"


def _integral_unit(unit: str) -> str:
    return unit[:-2] if unit.endswith("/s") else f"{unit} s"


@dataclass(frozen=True)
class Slot:
    """One named entry of a vector of the interface.

    Attributes
    ----------
    name : readable name, e.g. ``"vx^(2)"`` or ``"phi"``.
    macro : C identifier suffix, e.g. ``"VX_2"``.
    unit : SI unit.
    meaning : what it is (frame, convention).
    """

    name: str
    macro: str
    unit: str
    meaning: str


def _macro(text: str) -> str:
    return re.sub(r"[^0-9A-Za-z]+", "_", text).strip("_").upper()


_ORDER_WORDS = {"m/s": ("velocity", "acceleration", "jerk", "snap"),
                "rad": ("angle", "rate", "acceleration", "jerk", "snap")}


def _order_word(unit: str, order: int) -> str:
    words = _ORDER_WORDS.get(unit, ())
    return words[order] if order < len(words) else f"time derivative {order}"


def _derivative_slots(problem: IOExtProblem, names: tuple[str, ...], orders: tuple[int, ...],
                      what: str) -> list[Slot]:
    return [Slot(f"{name}^({k})", f"{_macro(name)}_{k}", output_unit(name, k, problem),
                 f"{what} {name}, order {k}: "
                 f"{_order_word(slot_unit(problem, name)[0], k)}")
            for name, r in zip(names, orders) for k in range(r + 1)]


@dataclass(frozen=True, eq=False)
class OuterLoop:
    """The outer loop of one problem with its gains (signature in the module docstring).

    Attributes
    ----------
    problem : the problem it was built from.
    gains : tracking gains (and integral gains).
    function : the SX Function ``(x, yd, zeta) -> (refs, u2, zeta_dot, cond)``.
    max_condition : largest accepted condition number of Gamma.
    """

    problem: IOExtProblem
    gains: TrackingGains
    function: ca.Function
    max_condition: float

    @property
    def state_slots(self) -> list[Slot]:
        """The state ``x`` (``problem.state_names``)."""
        return [Slot(n, _macro(n), *slot_unit(self.problem, n)) for n in self.problem.state_names]

    @property
    def desired_slots(self) -> list[Slot]:
        """Desired output derivatives ``yd`` (output-major, orders ``0..r_i``)."""
        problem = self.problem
        return _derivative_slots(problem, problem.output_names, problem.defined_relative_degree(),
                                 "desired")

    @property
    def reference_slots(self) -> list[Slot]:
        """The internal controller's reference slots ``y1r^(k)``, orders ``0..rho1_j``."""
        p1 = self.problem.p1
        return _derivative_slots(self.problem, self.problem.output_names[:p1],
                                 tuple(self.problem.rho1), "internal controller's reference for")

    @property
    def auxiliary_slots(self) -> list[Slot]:
        """The auxiliary inputs ``u2`` (``problem.input_names[p1:]``)."""
        return [Slot(n, _macro(n), *slot_unit(self.problem, n))
                for n in self.problem.input_names[self.problem.p1:]]

    @property
    def integral_slots(self) -> list[Slot]:
        """The integral states ``zeta_i`` (integral of ``yd_i - y_i``), one per integral output."""
        names = [self.problem.output_names[i] for i in self.gains.integral_indices]
        return [Slot(f"zeta_{n}", _macro(n), _integral_unit(output_unit(n, 0, self.problem)),
                     f"integral of the {n} tracking error yd - y") for n in names]

    @property
    def sizes(self) -> dict[str, int]:
        """``n_x``, ``n_yd``, ``n_refs``, ``n_u2``, ``n_zeta``."""
        fn = self.function
        return {"n_x": fn.nnz_in(0), "n_yd": fn.nnz_in(1), "n_zeta": fn.nnz_in(2),
                "n_refs": fn.nnz_out(0), "n_u2": fn.nnz_out(1)}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description: sizes, names, gains, threshold."""
        return {
            "problem": self.problem.description,
            **self.sizes,
            "state": [s.name for s in self.state_slots],
            "desired": [s.name for s in self.desired_slots],
            "references": [s.name for s in self.reference_slots],
            "auxiliary": [s.name for s in self.auxiliary_slots],
            "integral": [s.name for s in self.integral_slots],
            "tracking_gains": {n: list(g) for n, g in zip(self.gains.output_names,
                                                          self.gains.gains)},
            "integral_gains": {self.gains.output_names[i]: self.gains.integral[i]
                               for i in self.gains.integral_indices},
            "max_condition": self.max_condition,
            "instructions": self.function.n_instructions(),
        }


def condition_1(matrix: ca.SX) -> ca.SX:
    """``||M||_1 ||M^-1||_1`` (largest absolute column sum of ``M`` and of its inverse); for a
    wide ``M`` (over-actuated, right inverse) ``sqrt(cond_1(M M^T))``, an estimate of its
    2-norm condition number within a factor ``sqrt(p)``."""
    def norm(m: ca.SX) -> ca.SX:
        return ca.mmax(ca.sum1(ca.fabs(m)))

    if matrix.size1() == matrix.size2():
        return norm(matrix) * norm(ca.inv(matrix))
    return ca.sqrt(condition_1(ca.mtimes(matrix, matrix.T)))


def outer_loop(problem: IOExtProblem, gains: TrackingGains,
               max_condition: float = DEFAULT_MAX_CONDITION,
               assignment: ca.Function | None = None) -> OuterLoop:
    """Build the outer-loop Function of ``problem`` (module docstring).

    Parameters
    ----------
    problem : any problem of the engine (square Gamma; the compensator may be a right inverse).
    gains : tracking gains for ``problem.output_names`` (with integral gains where chosen).
    max_condition : largest accepted condition number (1-norm) of Gamma, > 1.
    assignment : ``(x, u1) -> refs`` (default ``problem.reference_assignment_fn``, for the
        model's internal controller); :func:`ioext_pin.sim.internal.assignment_for` gives the
        one for a known (identified) internal controller.
    """
    if not np.isfinite(max_condition) or max_condition <= 1.0:
        raise ConfigError(f"max_condition must be a finite number > 1, got {max_condition}")
    x = ca.SX.sym("x", problem.n)
    n_yd = sum(r + 1 for r in problem.defined_relative_degree())
    yd = ca.SX.sym("yd", n_yd)
    zeta = ca.SX.sym("zeta", len(gains.integral_indices))
    w, zeta_dot = tracking_law_fn(gains)(yd, problem.output_derivatives_fn(x), zeta)
    u = problem.compensator_fn(x, w)
    refs = (assignment or problem.reference_assignment_fn)(x, u[:problem.p1])
    cond = condition_1(problem.Gamma_fn(x))
    outputs = ca.cse([ca.densify(e) for e in (refs, u[problem.p1:], zeta_dot, cond)])
    fn = ca.Function(FUNCTION_NAME, [x, yd, zeta], outputs, ["x", "yd", "zeta"],
                     ["refs", "u2", "zeta_dot", "cond"])
    return OuterLoop(problem, gains, fn, float(max_condition))

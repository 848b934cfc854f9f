"""Zero dynamics of a task output at the tool tip: transmission zeros at hover.

The task output is the tool-tip velocity in the world frame, ``v_tip = v + R(Phi) (Omega x
r_tip)`` (m/s; ``r_tip`` the tip in the body frame), completed to a square output with the
attitude outputs the platform can still control:

- ``"quad"`` (commercial platform alone): inputs its exposed commands ``u1`` (snap and yaw
  acceleration references, i.e. the internal controller with the reference assignment),
  state ``x1 = [z, f3, df3]``, outputs ``[v_tip, psi]`` (4 x 4);
- ``"quad-io"``: inputs ``u = [u1, u2]``, the compact state ``x`` (n), outputs
  ``[v_tip, psi, auxiliary outputs]`` (``[v_tip, psi, phi, theta]``, 6 x 6, for the paper's
  platform).

The model is the nominal compact system of the model platform (:func:`ioext_pin.platforms.quadrotor.
build_problem`) with the task's tool tip, linearized at the trimmed hover (``f3`` = weight,
everything else 0). The
positions are dropped: no output or state derivative depends on them, so they are pure
integrators the outputs never see (they would only add invariant zeros at 0). Static state
feedback and invertible input maps leave zeros unchanged, so the internal controller's gains do
not matter (checked against the raw plant ``(v1, u2)`` in the tests). Transmission zeros come from
``control.zeros`` (after a normal-rank check); a zero with positive real part is non-minimum
phase (unstable zero dynamics). At hover a tip offset ``r_tip = [rx, ry, rz]`` with ``rz != 0``
gives the pendulum-like zero pair ``s^2 = g / rz`` (``rz < 0``, tip below the CoM: a real pair,
one non-minimum phase; ``rz > 0``: imaginary pair); a purely horizontal offset gives none.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import control
import numpy as np

from ioext_pin.engine.theorem import IOExtProblem
from ioext_pin.errors import ConfigError
from ioext_pin.platforms.model import Platform
from ioext_pin.platforms.rigid_body import rotation_rpy

__all__ = ["TipZeros", "tip_velocity_system", "tip_zeros", "POSITION_STATES"]

POSITION_STATES = ("px", "py", "pz")


def _hover(problem: IOExtProblem, weight: float) -> np.ndarray:
    x = np.zeros(problem.n)
    x[problem.state_names.index("f3")] = weight
    return x


def tip_velocity_system(problem: IOExtProblem, platform: Platform, kind: str, *,
                        raw_inputs: bool = False) -> control.StateSpace:
    """Hover linearization from the platform's inputs to ``[v_tip, attitude outputs]``.

    Parameters
    ----------
    problem : the nominal Quad-IO problem of ``platform``.
    platform : supplies the tool tip (body frame, m).
    kind : ``"quad"`` or ``"quad-io"`` (module docstring).
    raw_inputs : use the open-loop inputs ``v1 = [d2f3, tau]`` (and ``u2``) instead of ``u1``,
        i.e. the plant before the internal controller (same zeros; a cross-check).
    """
    if platform.tip is None:
        raise ConfigError(f"{platform.name}: the tip-velocity task needs a platform with a tool")
    if kind not in ("quad", "quad-io"):
        raise ConfigError(f"kind must be quad or quad-io, got {kind!r}")
    system = problem.system
    x = ca.SX.sym("x", problem.n)
    names = problem.state_names
    rpy = x[[names.index(s) for s in ("phi", "theta", "psi")]]
    v = x[[names.index(s) for s in ("vx", "vy", "vz")]]
    omega = x[[names.index(s) for s in ("wx", "wy", "wz")]]
    v_tip = v + ca.mtimes(rotation_rpy(rpy), ca.cross(omega, ca.DM(platform.tip)))
    # the outputs the platform still controls: yaw, and for Quad-IO its auxiliary outputs
    attitude = ("psi",) + (() if kind == "quad" else tuple(problem.output_names[problem.p1:]))
    h = problem.h_fn(x)
    y = ca.vertcat(v_tip, *[h[problem.output_names.index(s)] for s in attitude])
    if raw_inputs:
        v1, u2 = ca.SX.sym("v1", system.p1), ca.SX.sym("u2", system.p2)
        inputs = ca.vertcat(v1, u2) if kind == "quad-io" else v1
        xdot = system.open_loop_fn(x, v1, u2 if kind == "quad-io" else ca.DM.zeros(system.p2))
    else:
        u = ca.SX.sym("u", problem.p)
        inputs = u if kind == "quad-io" else u[:system.p1]
        u_all = u if kind == "quad-io" else ca.vertcat(u[:system.p1], ca.DM.zeros(system.p2))
        G1, G2 = problem.system.G_fn(x)
        xdot = problem.system.f_fn(x) + ca.mtimes(ca.horzcat(G1, G2), u_all)
    keep_names = [n for n in names if n not in POSITION_STATES
                  and (kind == "quad-io" or names.index(n) < system.n1)]
    keep = [names.index(n) for n in keep_names]
    fn = ca.Function("tip_lin", [x, inputs], [xdot, ca.jacobian(xdot, x), ca.jacobian(xdot, inputs),
                                              ca.jacobian(y, x)])
    x0 = _hover(problem, float(platform.weight))
    f0, A, B, C = (np.asarray(m, float) for m in fn(x0, np.zeros(inputs.numel())))
    if np.max(np.abs(f0)) > 1e-9:
        raise ConfigError(f"{platform.name}: the trimmed hover is not an equilibrium of the "
                          f"nominal model (|xdot| = {np.max(np.abs(f0)):.3g})")
    A, B, C = A[np.ix_(keep, keep)], B[keep], C[:, keep]
    outputs = ["vtip_x", "vtip_y", "vtip_z", *attitude]
    return control.StateSpace(A, B, C, np.zeros((C.shape[0], B.shape[1])), states=keep_names,
                              outputs=outputs, name=f"tip_{kind}")


@dataclass(frozen=True)
class TipZeros:
    """Transmission zeros of one platform's tip-velocity task.

    Attributes
    ----------
    kind : ``"quad"`` or ``"quad-io"``. zeros : the zeros (1/s), sorted.
    system : the square hover linearization they were computed from.
    tip : the tool tip used (body frame, m).
    """

    kind: str
    zeros: np.ndarray
    system: control.StateSpace
    tip: np.ndarray

    @property
    def nonminimum_phase(self) -> np.ndarray:
        """Zeros with positive real part (beyond a 1e-9 relative round-off margin)."""
        scale = max(1.0, float(np.max(np.abs(self.zeros)))) if self.zeros.size else 1.0
        return self.zeros[self.zeros.real > 1e-9 * scale]

    @property
    def marginal(self) -> np.ndarray:
        """Zeros on the imaginary axis (``|Re| <= 1e-9`` relative)."""
        scale = max(1.0, float(np.max(np.abs(self.zeros)))) if self.zeros.size else 1.0
        return self.zeros[np.abs(self.zeros.real) <= 1e-9 * scale]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description."""
        pairs = lambda z: [[float(v.real), float(v.imag)] for v in z]  # noqa: E731
        return {"zeros": pairs(self.zeros), "nonminimum_phase": pairs(self.nonminimum_phase),
                "marginal": pairs(self.marginal), "n_states": int(self.system.nstates),
                "outputs": list(self.system.output_labels), "tip": self.tip.tolist(),
                "minimum_phase": bool(self.nonminimum_phase.size == 0)}


def tip_zeros(problem: IOExtProblem, platform: Platform, kind: str) -> TipZeros:
    """Transmission zeros (``control.zeros``) of the tip-velocity task of ``kind``."""
    system = tip_velocity_system(problem, platform, kind)
    s0 = 0.37 + 1.3j                      # normal rank: a degenerate system has every s as zero
    if np.linalg.matrix_rank(np.asarray(system(s0))) < system.ninputs:
        raise ConfigError(f"{platform.name}: the {kind} tip-velocity system is degenerate "
                          f"(transfer matrix rank-deficient for every s)")
    zeros = np.asarray(control.zeros(system), complex)
    zeros = np.where(np.abs(zeros.imag) <= 1e-9 * np.maximum(1.0, np.abs(zeros)), zeros.real, zeros)
    return TipZeros(kind=kind, zeros=np.sort_complex(zeros), system=system,
                    tip=np.array(platform.tip, float))

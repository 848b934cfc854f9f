"""The certified internal controller as a CasADi function of its model parameters.

The engine builds the internal controller at the platform's numeric mass and inertia. For
identification the model parameters ``m_c`` and ``J_c`` must be symbols: they are appended to the
plant state as **constant states** (``d/dt [m_c, J_c] = 0``), so that the engine's own
:func:`~ioext_pin.engine.systems.compose` (Lie derivatives, ``A``, ``b1``, the internal-model
derivatives ``y1^(i)``, the control law) builds the parametric controller with no change to the
engine. Plant equations: :func:`ioext_pin.platforms.rigid_body.newton_euler` with the nominal
structure of :func:`ioext_pin.platforms.quadrotor.build_system` (CoM at the body origin, ``c1 =
[f3, tau]``, primary actuation ``xi_a1 = [f3, df3]``, ``rho1 = (3, 3, 3, 2)``).

``inertia = "diagonal"``: ``J_c = diag(Jxx, Jyy, Jzz)`` (3 parameters); ``"full"``: symmetric,
``[Jxx, Jyy, Jzz, Jxy, Jxz, Jyz]`` (6).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, overload

import casadi as ca
import numpy as np

from ioext_pin.engine.systems import Actuation, AuxiliaryOutput, Plant, compose
from ioext_pin.errors import ConfigError
from ioext_pin.platforms.quadrotor import OUTPUT_NAMES, PLANT_STATES, REFERENCE_NAMES
from ioext_pin.platforms.rigid_body import euler_rates, newton_euler, rotation_rpy

if TYPE_CHECKING:
    from ioext_pin.platforms.model import Platform

__all__ = ["ParametricController", "INERTIA_KINDS", "inertia_matrix"]

INERTIA_KINDS = {"diagonal": ("Jxx", "Jyy", "Jzz"),
                 "full": ("Jxx", "Jyy", "Jzz", "Jxy", "Jxz", "Jyz")}
RHO1 = (3, 3, 3, 2)


@overload
def inertia_matrix(values: ca.SX, kind: str) -> ca.SX: ...
@overload
def inertia_matrix(values: np.ndarray, kind: str) -> np.ndarray: ...
def inertia_matrix(values: ca.SX | np.ndarray, kind: str) -> ca.SX | np.ndarray:
    """3x3 inertia (same type as ``values``: SX or numpy) from the ``kind``'s parameters."""
    J = ca.SX.zeros(3, 3) if isinstance(values, ca.SX) else np.zeros((3, 3))
    J[0, 0], J[1, 1], J[2, 2] = values[0], values[1], values[2]
    if kind == "full":
        J[0, 1] = J[1, 0] = values[3]
        J[0, 2] = J[2, 0] = values[4]
        J[1, 2] = J[2, 1] = values[5]
    return J


@dataclass(frozen=True)
class ParametricController:
    """``fn(x1, refs, gains, model) -> v1`` with ``model = [m_c, J_c params]``.

    Attributes
    ----------
    fn : CasADi Function; ``x1`` (14) = ``[p, v, phi, theta, psi, Omega, f3, df3]``, ``refs``
        (15) reference slots, ``gains`` (11) internal gains ``K`` (slot layout of
        :class:`~ioext_pin.engine.systems.InternalController`), ``model`` (1 + 3 or 1 + 6).
    inertia : ``"diagonal"`` or ``"full"``.
    model_names : ``("m_c", "Jxx", ...)``.
    gain_names : ``("K_vx_0", ..., "K_psi_1")``.
    """

    fn: ca.Function
    inertia: str
    model_names: tuple[str, ...]
    gain_names: tuple[str, ...]

    @classmethod
    def build(cls, platform: Platform, *, inertia: str = "diagonal") -> ParametricController:
        """The parametric controller of a platform's structure (gravity, auxiliary wrench)."""
        if inertia not in INERTIA_KINDS:
            raise ConfigError(f"inertia model must be one of {', '.join(INERTIA_KINDS)}, "
                              f"got {inertia!r}")
        jnames = INERTIA_KINDS[inertia]
        z = ca.SX.sym("z", 12)
        theta = ca.SX.sym("model", 1 + len(jnames))
        c1, c2 = ca.SX.sym("c1", 4), ca.SX.sym("c2", 2)
        W = np.asarray(platform.auxiliary_wrench, float)
        rpy, omega = z[6:9], z[9:12]
        force = ca.vertcat(0, 0, c1[0]) + ca.mtimes(ca.DM(W[:3]), c2)
        torque = c1[1:4] + ca.mtimes(ca.DM(W[3:]), c2)
        acc, omega_dot = newton_euler(theta[0], ca.DM.zeros(3), inertia_matrix(theta[1:], inertia),
                                      float(platform.gravity), rotation_rpy(rpy), omega, force,
                                      torque)
        za = ca.vertcat(z, theta)
        zdot = ca.vertcat(z[3:6], acc, euler_rates(rpy, omega), omega_dot,
                          ca.SX.zeros(theta.numel()))
        model_names = ("m_c",) + jnames
        plant = Plant.from_dynamics(za, c1, c2, zdot, ca.vertcat(z[3:6], z[8]),
                                    PLANT_STATES + model_names, OUTPUT_NAMES[:4])
        primary = Actuation.integrator_chains(("f3", "tau_x", "tau_y", "tau_z"), (2, 0, 0, 0))
        auxiliary = Actuation.integrator_chains(("f1", "f2"), (2, 2))
        system = compose(plant, primary, auxiliary,
                         AuxiliaryOutput.from_expression(za, z[6:8], OUTPUT_NAMES[4:]),
                         rho1=RHO1, reference_names=REFERENCE_NAMES, name="parametric internal")
        inner = system.internal_controller_fn
        x1 = ca.SX.sym("x1", 14)
        refs, gains = ca.SX.sym("refs", inner.size1_in(1)), ca.SX.sym("gains", inner.size1_in(2))
        model = ca.SX.sym("model", theta.numel())
        v1 = inner(ca.vertcat(x1[:12], model, x1[12:]), refs, gains)
        fn = ca.Function("parametric_internal_controller", [x1, refs, gains, model], [v1],
                         ["x1", "refs", "gains", "model"], ["v1"])
        gain_names = tuple(f"K_{y}_{i}" for y, r in zip(OUTPUT_NAMES[:4], RHO1) for i in range(r))
        return cls(fn, inertia, model_names, gain_names)

    def model_vector(self, mass: float, inertia: np.ndarray) -> np.ndarray:
        """``[m_c, J_c params]`` of a mass (kg) and a 3x3 inertia (kg m^2)."""
        J = np.asarray(inertia, float)
        values = [J[0, 0], J[1, 1], J[2, 2]]
        if self.inertia == "full":
            values += [J[0, 1], J[0, 2], J[1, 2]]
        return np.array([mass] + values)

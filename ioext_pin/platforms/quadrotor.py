"""Quad-IO: the paper's quadrotor with two auxiliary rotors as an input-output extension problem.

Subsystems (nominal model, CoM at the body origin, parameters from the platform file):

- plant ``z = [p, v, phi, theta, psi, Omega]`` (world position/velocity of the body origin, RPY
  angles with ``R = Rz(psi) Ry(theta) Rx(phi)``, body angular velocity), ``c1 = [f3, tau]``
  (collective thrust along body z, body torque about the CoM), ``c2 = [f1, f2]`` auxiliary thrusts
  whose body wrench per unit thrust is ``platform.auxiliary_wrench`` (rotor geometry; ``f1 e1 +
  f2 e2`` for the bundled platform); equations from :func:`ioext_pin.platforms.rigid_body.newton_euler`;
- primary actuation ``xi_a1 = [f3, df3]``, ``v1 = [d2f3, tau_x, tau_y, tau_z]``;
- auxiliary actuation ``xi_a2 = [f1, f2, df1, df2]``, ``u2 = [d2f1, d2f2]`` (``aux =
  "double_integrator"``); the paper's Remark counterexamples ``"single_integrator"`` (``xi_a2 =
  [f1, f2]``, ``u2 = [df1, df2]``) and ``"static"`` (no state, ``u2 = [f1, f2]``);
- outputs ``y1 = [vx, vy, vz, psi]`` (``rho1 = (3, 3, 3, 2)``), ``y2 = [phi, theta]``.

API summary (stable; other modules import these names)
------------------------------------------------------
``load_problem(path=None, *, aux="double_integrator") -> IOExtProblem`` and
``build_problem(platform, *, aux=...)``. The problem (:class:`ioext_pin.engine.theorem.IOExtProblem`) has

- names: ``state_names`` (18 for Quad-IO, 16 / 14 for the counterexamples), ``output_names``
  ``(vx, vy, vz, psi, phi, theta)``, ``input_names`` ``(snap_x, snap_y, snap_z, yaw_acc, d2f1,
  d2f2)``, ``relative_degree`` ``(3, 3, 3, 2, 2, 2)``, ``rho1``, ``p1``, ``n``, ``weight`` (m g);
- numpy: ``Gamma(x)`` (6x6), ``l(x)`` (6), ``internal_A(x1 or x)`` (4x4), ``internal_b(...)`` (4),
  ``compensator(x, w)`` (raises :class:`~ioext_pin.errors.SingularityError`),
  ``output_derivatives(x)``;
- CasADi Functions (SX, input ``"x"`` = compact state unless stated): ``Gamma_fn``, ``l_fn``,
  ``compensator_fn (x, w) -> u``, ``output_derivatives_fn -> y_derivs`` (``y_i^(k)``, ``k < r_i``,
  output-major, 15 entries), ``f_fn -> f``, ``G_fn -> (G1, G2)``, ``h_fn -> y``,
  ``internal_A_fn``, ``internal_b_fn``, ``lie_terms_fn``,
  ``internal_controller_fn (x1, refs, gains) -> v1`` (the certified controller; ``x1`` = first 14
  states, ``refs`` = 15 reference slots ``[vx^(0..3), vy^(0..3), vz^(0..3), psi^(0..2)]``, ``gains``
  = 11 internal gains ``K``), ``reference_assignment_fn (x, u1) -> refs`` (``y1r^(i) = y1^(i)``
  from the controller's own model with ``c2 = 0``, ``y1r^(rho1) = u1``),
  ``internal_derivatives_fn (x1) -> y1_derivs``, ``open_loop_fn (x, v1, u2) -> xdot``;
- ``internal_controller``: an :class:`ioext_pin.engine.systems.InternalController` with default gains
  (``controller(x1, refs) -> v1``; ``.function()`` gives ``(x1, refs) -> v1`` with the gains baked
  in; build another with ``InternalController(problem.system, gains)``);
- ``check(problem, envelope, samples=, seed=)`` in :mod:`ioext_pin.engine.theorem`;
  tracking gains and the law ``w`` in :mod:`ioext_pin.engine.tracking`.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from ioext_pin.engine.envelope import Envelope
from ioext_pin.errors import ConfigError, PlatformError
from ioext_pin.platforms.rigid_body import euler_rates, newton_euler, rotation_rpy
from ioext_pin.engine.systems import Actuation, AuxiliaryOutput, CompactSystem, Plant, compose
from ioext_pin.engine.theorem import IOExtProblem

__all__ = ["load_problem", "build_problem", "build_system", "AUX_KINDS", "STATE_NAMES",
           "OUTPUT_NAMES", "INPUT_NAMES"]

#: Auxiliary actuation variants -> number of integrators on each auxiliary thrust.
AUX_KINDS = {"double_integrator": 2, "single_integrator": 1, "static": 0}
PLANT_STATES = ("px", "py", "pz", "vx", "vy", "vz", "phi", "theta", "psi", "wx", "wy", "wz")
STATE_NAMES = PLANT_STATES + ("f3", "df3", "f1", "f2", "df1", "df2")
OUTPUT_NAMES = ("vx", "vy", "vz", "psi", "phi", "theta")
REFERENCE_NAMES = ("snap_x", "snap_y", "snap_z", "yaw_acc")
INPUT_NAMES = REFERENCE_NAMES + ("d2f1", "d2f2")


def build_system(platform, *, aux: str = "double_integrator") -> CompactSystem:
    """The compact Quad-IO system of a :class:`ioext_pin.platforms.model.Platform`.

    Nominal model: the CoM is taken at the body origin (``platform.com`` is the true plant's
    business); mass, inertia about the CoM, gravity and the auxiliary wrench come from the platform.
    """
    if aux not in AUX_KINDS:
        raise ConfigError(f"unknown auxiliary actuation {aux!r} (one of {', '.join(AUX_KINDS)})")
    W = np.asarray(platform.auxiliary_wrench, float)
    if W.shape != (6, 2):
        raise PlatformError(platform.platform_file, "Quad-IO needs exactly 2 auxiliary rotors "
                            f"(roll and pitch outputs), found {W.shape[1]}")
    z = ca.SX.sym("z", 12)
    c1, c2 = ca.SX.sym("c1", 4), ca.SX.sym("c2", 2)
    rpy, omega = z[6:9], z[9:12]
    force = ca.vertcat(0, 0, c1[0]) + ca.mtimes(ca.DM(W[:3]), c2)
    torque = c1[1:4] + ca.mtimes(ca.DM(W[3:]), c2)
    acc, omega_dot = newton_euler(float(platform.mass), ca.DM.zeros(3),
                                  ca.DM(np.asarray(platform.inertia, float)),
                                  float(platform.gravity), rotation_rpy(rpy), omega, force, torque)
    zdot = ca.vertcat(z[3:6], acc, euler_rates(rpy, omega), omega_dot)
    plant = Plant.from_dynamics(z, c1, c2, zdot, ca.vertcat(z[3:6], z[8]), PLANT_STATES,
                                OUTPUT_NAMES[:4])
    primary = Actuation.integrator_chains(("f3", "tau_x", "tau_y", "tau_z"), (2, 0, 0, 0))
    auxiliary = Actuation.integrator_chains(("f1", "f2"), (AUX_KINDS[aux],) * 2)
    aux_output = AuxiliaryOutput.from_expression(z, z[6:8], OUTPUT_NAMES[4:])
    return compose(plant, primary, auxiliary, aux_output, rho1=(3, 3, 3, 2),
                   reference_names=REFERENCE_NAMES, name=f"{platform.name} (aux: {aux})")


def build_problem(platform, *, aux: str = "double_integrator") -> IOExtProblem:
    """Quad-IO problem of an already loaded platform (e.g. one ``with_mismatch`` applied)."""
    system = build_system(platform, aux=aux)
    return IOExtProblem(
        system, weight=float(platform.weight),
        ignored_state_names=tuple(n for n in STATE_NAMES if n not in system.state_names),
        default_envelope=Envelope.default(), description=system.name)


def load_problem(path: str | Path | None = None, *,
                 aux: str = "double_integrator") -> IOExtProblem:
    """Load a platform file (None = bundled Quad-IO) and build its Quad-IO problem.

    Parameters
    ----------
    path : platform TOML file (see :func:`ioext_pin.platforms.model.load_platform`).
    aux : ``"double_integrator"`` (the paper's design), ``"single_integrator"`` or ``"static"``
        (the paper's Remark: both violate Condition 1).
    """
    from ioext_pin.platforms.model import load_platform

    if aux not in AUX_KINDS:
        raise ConfigError(f"unknown auxiliary actuation {aux!r} (one of {', '.join(AUX_KINDS)})")
    return build_problem(load_platform(path), aux=aux)

"""Quad-IO: a quadrotor-type platform with k >= 1 auxiliary rotors as an input-output extension.

Subsystems (nominal model, CoM at the body origin, parameters from the platform file):

- plant ``z = [p, v, phi, theta, psi, Omega]`` (world position/velocity of the body origin, RPY
  angles with ``R = Rz(psi) Ry(theta) Rx(phi)``, body angular velocity), ``c1 = [f3, tau]``
  (collective thrust along body z, body torque about the CoM), ``c2`` = the k auxiliary thrusts,
  whose body wrench per unit thrust is ``platform.auxiliary_wrench`` (rotor geometry; ``f1 e1 +
  f2 e2`` for the bundled platform); equations from
  :func:`ioext_pin.platforms.rigid_body.newton_euler`;
  any number of legacy rotors: the nominal model sees only ``[f3, tau]``;
- primary actuation ``xi_a1 = [f3, df3]``, ``v1 = [d2f3, tau_x, tau_y, tau_z]``;
- auxiliary actuation: one chain of integrators per auxiliary thrust. Channels are named
  ``f1, f2, f4, f5, ...`` (:func:`aux_channel_names`; ``f3`` is the legacy collective thrust, as in
  the paper). ``aux = "double_integrator"``: states grouped by derivative level ``f1, f2, [f4 ...],
  df1, df2, [df4 ...]``, inputs ``d2f1, d2f2, ...``; the paper's Remark counterexamples
  ``"single_integrator"`` (inputs ``df1, ...``) and ``"static"`` (no state, inputs ``f1, ...``);
- outputs ``y1 = [vx, vy, vz, psi]`` (``rho1 = (3, 3, 3, 2)``) and the declared auxiliary outputs
  ``y2`` (platform file ``[outputs] auxiliary``, default ``[phi, theta]``; vocabulary
  :data:`ioext_pin.platforms.model.AUXILIARY_OUTPUTS`: ``phi``, ``theta``, and with a tool tip
  ``tip_px, tip_py, tip_pz`` = ``p + R r_tip`` and ``tip_vx, tip_vy, tip_vz`` = ``v + R (Omega x
  r_tip)``, ``r_tip`` the tip in the body frame).

k rotors and k outputs: Γ is square (Theorem 1). More rotors than outputs: Γ is wide and the
compensator is a right inverse (``[outputs] allocation``, see :func:`input_weights`). Fewer rotors
than outputs: the problem is built and :func:`ioext_pin.engine.theorem.check` reports it violated.

API summary (stable; other modules import these names)
------------------------------------------------------
``load_problem(path=None, *, aux="double_integrator") -> QuadrotorProblem`` and
``build_problem(platform, *, aux=...)``; ``state_names(k, aux)``, ``aux_channel_names(k)``,
``STATE_NAMES`` / ``OUTPUT_NAMES`` / ``INPUT_NAMES`` (the bundled two-rotor platform). The problem
(:class:`QuadrotorProblem`, an :class:`ioext_pin.engine.theorem.IOExtProblem`) has

- ``platform`` (the :class:`~ioext_pin.platforms.model.Platform` it was built from),
  ``aux_channel_names`` (``f1, f2, ...``), ``auxiliary_rotor_names``, ``aux``;
- names: ``state_names`` (18 for the bundled Quad-IO, 16 / 14 for the counterexamples),
  ``output_names`` ``(vx, vy, vz, psi, phi, theta)``, ``input_names`` ``(snap_x, snap_y, snap_z,
  yaw_acc, d2f1, d2f2)``, ``relative_degree`` ``(3, 3, 3, 2, 2, 2)``, ``rho1``, ``p1``, ``p2``,
  ``n``, ``weight`` (m g);
- numpy: ``Gamma(x)`` (p x m), ``l(x)`` (p), ``internal_A(x1 or x)`` (4x4), ``internal_b(...)``
  (4), ``compensator(x, w)`` (raises :class:`~ioext_pin.errors.SingularityError`),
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
- ``internal_controller``: an :class:`ioext_pin.engine.systems.InternalController` with default
  gains
  (``controller(x1, refs) -> v1``; ``.function()`` gives ``(x1, refs) -> v1`` with the gains baked
  in; build another with ``InternalController(problem.system, gains)``);
- ``check(problem, envelope, samples=, seed=)`` in :mod:`ioext_pin.engine.theorem`;
  tracking gains and the law ``w`` in :mod:`ioext_pin.engine.tracking`.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from ioext_pin.engine.envelope import Envelope, StateRange
from ioext_pin.engine.systems import (
    Actuation,
    AuxiliaryOutput,
    CompactSystem,
    Plant,
    compose,
    derivative_name,
)
from ioext_pin.engine.theorem import IOExtProblem
from ioext_pin.errors import ConfigError, PlatformError
from ioext_pin.platforms.model import AUXILIARY_OUTPUTS, Platform, load_platform
from ioext_pin.platforms.rigid_body import euler_rates, newton_euler, rotation_rpy

__all__ = ["QuadrotorProblem", "load_problem", "build_problem", "build_system", "state_names",
           "rigid_body_plant",
           "aux_channel_names", "input_weights", "default_envelope", "wrench_state_names",
           "output_expression", "AUX_KINDS",
           "PLANT_STATES", "PRIMARY_OUTPUTS", "REFERENCE_NAMES", "STATE_NAMES", "OUTPUT_NAMES",
           "INPUT_NAMES"]

#: Auxiliary actuation variants -> number of integrators on each auxiliary thrust.
AUX_KINDS = {"double_integrator": 2, "single_integrator": 1, "static": 0}
PLANT_STATES = ("px", "py", "pz", "vx", "vy", "vz", "phi", "theta", "psi", "wx", "wy", "wz")
PRIMARY_STATES = ("f3", "df3")
PRIMARY_OUTPUTS = ("vx", "vy", "vz", "psi")
REFERENCE_NAMES = ("snap_x", "snap_y", "snap_z", "yaw_acc")


def aux_channel_names(k: int) -> tuple[str, ...]:
    """Names of k auxiliary thrust channels: ``f1, f2, f4, f5, ...`` (``f3`` is the legacy
    collective thrust)."""
    if k < 0:
        raise ConfigError(f"number of auxiliary rotors must be >= 0, got {k}")
    return tuple(f"f{i}" for i in [1, 2, *range(4, k + 2)][:k])


def _check_aux(aux: str) -> int:
    if aux not in AUX_KINDS:
        raise ConfigError(f"unknown auxiliary actuation {aux!r} (one of {', '.join(AUX_KINDS)})")
    return AUX_KINDS[aux]


def state_names(k: int = 2, aux: str = "double_integrator") -> tuple[str, ...]:
    """Compact state names for k auxiliary rotors: ``z`` (12), ``f3, df3``, then the auxiliary
    states grouped by derivative level (``f1, f2, [f4 ...], df1, df2, [df4 ...]``)."""
    order = _check_aux(aux)
    channels = aux_channel_names(k)
    return (PLANT_STATES + PRIMARY_STATES
            + tuple(derivative_name(c, lvl) for lvl in range(order) for c in channels))


#: The bundled two-rotor Quad-IO (the paper's): 18 states, 6 outputs, 6 inputs.
STATE_NAMES = state_names(2)
OUTPUT_NAMES = PRIMARY_OUTPUTS + ("phi", "theta")
INPUT_NAMES = REFERENCE_NAMES + ("d2f1", "d2f2")


def output_expression(name: str, z: ca.SX, tip: np.ndarray | None) -> ca.SX:
    """The auxiliary output ``name`` (:data:`~ioext_pin.platforms.model.AUXILIARY_OUTPUTS`) as an
    expression of the plant state ``z``; ``tip`` = tool tip in the body frame (m)."""
    if name == "phi":
        return z[6]
    if name == "theta":
        return z[7]
    if name not in AUXILIARY_OUTPUTS or tip is None:
        raise ConfigError(f"unknown auxiliary output {name!r} (or no tool tip for it)")
    R, r = rotation_rpy(z[6:9]), ca.DM(np.asarray(tip, float))
    axis = "xyz".index(name[5])
    if name[4] == "p":
        return (z[0:3] + ca.mtimes(R, r))[axis]
    return (z[3:6] + ca.mtimes(R, ca.cross(z[9:12], r)))[axis]


def input_weights(platform: Platform, aux: str = "double_integrator") -> tuple[float, ...]:
    """Weights ``W`` of the right inverse ``u = W Γᵀ (Γ W Γᵀ)⁻¹ (w − l)`` (one per input).

    ``"min_norm"``: all ones (minimum Euclidean norm of u, ``= pinv(Γ) (w − l)``).
    ``"thrust_range"``: ones for ``u1``; for each auxiliary input the square of its rotor's half
    thrust range divided by the mean half range, so ``u`` minimises ``sum u_j² / W_j``.
    """
    _check_aux(aux)
    k = len(platform.auxiliary_rotors)
    if platform.allocation == "min_norm":
        return (1.0,) * (4 + k)
    half = np.array([(r.thrust_max - r.thrust_min) / 2 for r in platform.auxiliary_rotors])
    return (1.0,) * 4 + tuple(float(v) for v in (half / half.mean()) ** 2)


def default_envelope(platform: Platform) -> Envelope:
    """The shipped envelope for the plant and primary states, its collective thrust ``f3``
    (0.3..2 weights) narrowed to what the legacy rotors can give at zero torque
    (:func:`_collective_range`); each auxiliary thrust ``f_i`` over its rotor's range
    ``[thrust_min, thrust_max]`` and its derivatives over the shipped ``df1`` range (for the
    bundled platform: exactly the shipped file)."""
    shipped = Envelope.default()
    ranges = {n: shipped.ranges[n] for n in PLANT_STATES + PRIMARY_STATES}
    ranges["f3"] = _collective_range(platform, shipped.ranges["f3"])
    for channel, rotor in zip(aux_channel_names(len(platform.auxiliary_rotors)),
                              platform.auxiliary_rotors):
        ranges[channel] = StateRange(rotor.thrust_min, rotor.thrust_max)
        ranges[derivative_name(channel, 1)] = shipped.ranges["df1"]
    return Envelope(ranges, shipped.source)


def _collective_range(platform: Platform, shipped: StateRange) -> StateRange:
    """``shipped`` (in weights) narrowed to the collective thrusts (N) at which every legacy
    rotor stays inside ``[thrust_min, thrust_max]`` at zero torque (``mixer() @ [f3, 0, 0, 0]``,
    linear in f3); unchanged when the rotors cannot hold the hover trim (the check then reports
    the rotors that cannot: infeasible)."""
    weight = platform.weight
    lo, hi = shipped.si(weight, "default envelope: f3")
    share = platform.mixer() @ np.array([1.0, 0.0, 0.0, 0.0])
    top = min((r.thrust_max / s for s, r in zip(share, platform.legacy_rotors) if s > 0),
              default=hi)
    bottom = max((r.thrust_min / s for s, r in zip(share, platform.legacy_rotors) if s > 0),
                 default=lo)
    if top >= hi and bottom <= lo or not bottom <= weight <= top:
        return shipped          # nothing to narrow, or the rotors cannot hover: the check says so
    inside = 1.0 - 1e-12                # the mixer's rounding stays inside the rotors' range
    return StateRange(max(lo, bottom / inside) / weight, min(hi, top * inside) / weight,
                      "weight")


def wrench_state_names(k: int) -> tuple[str, ...]:
    """Names of the auxiliary wrench entries as constant states (column-major, one column of
    ``[force; torque]`` per rotor): ``Wfx_1, Wfy_1, Wfz_1, Wtx_1, Wty_1, Wtz_1, Wfx_2, ...``."""
    return tuple(f"W{q}_{c + 1}" for c in range(k) for q in ("fx", "fy", "fz", "tx", "ty", "tz"))


def rigid_body_plant(platform: Platform, *,
                     wrench_as_states: bool = False) -> tuple[Plant, AuxiliaryOutput]:
    """The plant ``z = [p, v, phi, theta, psi, Omega]`` with ``c1 = [f3, tau]`` (N, N m, body
    FLU about the CoM), ``c2`` = the auxiliary thrusts (N), ``y1 = [vx, vy, vz, psi]``, and the
    declared auxiliary outputs ``y2`` (module docstring; ``wrench_as_states`` as in
    :func:`build_system`)."""
    k = len(platform.auxiliary_rotors)
    outputs = tuple(platform.auxiliary_outputs)
    n_w = 6 * k if wrench_as_states else 0
    zw = ca.SX.sym("z", 12 + n_w)
    z = zw[:12]
    W = (ca.reshape(zw[12:], 6, k) if wrench_as_states
         else ca.DM(np.asarray(platform.auxiliary_wrench, float)))
    c1, c2 = ca.SX.sym("c1", 4), ca.SX.sym("c2", k)
    rpy, omega = z[6:9], z[9:12]
    force = ca.vertcat(0, 0, c1[0]) + ca.mtimes(W[:3, :], c2)
    torque = c1[1:4] + ca.mtimes(W[3:, :], c2)
    acc, omega_dot = newton_euler(float(platform.mass), ca.DM.zeros(3),
                                  ca.DM(np.asarray(platform.inertia, float)),
                                  float(platform.gravity), rotation_rpy(rpy), omega, force, torque)
    zdot = ca.vertcat(z[3:6], acc, euler_rates(rpy, omega), omega_dot, ca.SX.zeros(n_w))
    plant = Plant.from_dynamics(zw, c1, c2, zdot, ca.vertcat(z[3:6], z[8]),
                                PLANT_STATES + (wrench_state_names(k) if n_w else ()),
                                PRIMARY_OUTPUTS)
    h2 = ca.vertcat(*[output_expression(name, z, platform.tip) for name in outputs])
    return plant, AuxiliaryOutput.from_expression(zw, h2, outputs)


def build_system(platform: Platform, *, aux: str = "double_integrator",
                 wrench_as_states: bool = False) -> CompactSystem:
    """The compact Quad-IO system of a :class:`ioext_pin.platforms.model.Platform`.

    Nominal model: the CoM is taken at the body origin (``platform.com`` is the true plant's
    business); mass, inertia about the CoM, gravity, the auxiliary wrench and the declared
    auxiliary outputs come from the platform.

    ``wrench_as_states``: the auxiliary wrench per unit thrust ``W`` (6 x k) is a parameter of the
    model instead of the platform's numbers: ``6 k`` constant states (zero derivative,
    :func:`wrench_state_names`) placed right after the 12 plant states, so one build gives Γ of
    every mounting (:mod:`ioext_pin.gamma.mounting`).
    """
    order = _check_aux(aux)
    k = len(platform.auxiliary_rotors)
    if k == 0:
        raise PlatformError(platform.platform_file, "no [[auxiliary_rotors]]: an input-output "
                            "extension needs at least one auxiliary rotor")
    outputs = tuple(platform.auxiliary_outputs)
    if not outputs:
        raise PlatformError(platform.platform_file, "no auxiliary outputs: declare [outputs] "
                            "auxiliary = [...]")
    plant, aux_output = rigid_body_plant(platform, wrench_as_states=wrench_as_states)
    primary = Actuation.integrator_chains(("f3", "tau_x", "tau_y", "tau_z"), (2, 0, 0, 0))
    auxiliary = Actuation.integrator_chains(aux_channel_names(k), (order,) * k)
    return compose(plant, primary, auxiliary, aux_output, rho1=(3, 3, 3, 2),
                   reference_names=REFERENCE_NAMES, name=f"{platform.name} (aux: {aux})")


class QuadrotorProblem(IOExtProblem):
    """The :class:`~ioext_pin.engine.theorem.IOExtProblem` of a platform, with its provenance.

    Attributes (beyond the engine's)
    --------------------------------
    platform : the :class:`~ioext_pin.platforms.model.Platform` it was built from.
    aux : the auxiliary actuation variant (a key of :data:`AUX_KINDS`).
    aux_channel_names : auxiliary thrust channels ``f1, f2, f4, ...`` (one per auxiliary rotor).
    auxiliary_rotor_names : the platform file's names of those rotors, in the same order.
    """

    def __init__(self, platform: Platform, *, aux: str = "double_integrator",
                 wrench_as_states: bool = False) -> None:
        system = build_system(platform, aux=aux, wrench_as_states=wrench_as_states)
        k = len(platform.auxiliary_rotors)
        self.platform = platform
        self.aux = aux
        self.aux_channel_names = aux_channel_names(k)
        self.auxiliary_rotor_names = tuple(r.name for r in platform.auxiliary_rotors)
        full = state_names(max(k, 2))
        super().__init__(
            system, weight=float(platform.weight),
            ignored_state_names=tuple(n for n in full if n not in system.state_names),
            default_envelope=default_envelope(platform), description=system.name,
            input_weights=input_weights(platform, aux),
            auxiliary_input_labels=tuple(f"{u} of rotor {r}" for u, r in
                                         zip(system.input_names[4:], self.auxiliary_rotor_names)))
        #: the world-frame velocity rows of Γ and A and the body-to-world rotation R(phi,
        #: theta, psi): the body-frame rewriting of the proof (:mod:`ioext_pin.engine.frame`)
        self.frame_rotation = ((0, 1, 2), rotation_rpy(system.x[6:9]))


def build_problem(platform: Platform, *, aux: str = "double_integrator",
                  wrench_as_states: bool = False) -> QuadrotorProblem:
    """Quad-IO problem of an already loaded platform (e.g. one ``with_mismatch`` applied);
    ``wrench_as_states`` as in :func:`build_system`."""
    return QuadrotorProblem(platform, aux=aux, wrench_as_states=wrench_as_states)


def load_problem(path: str | Path | None = None, *,
                 aux: str = "double_integrator") -> QuadrotorProblem:
    """Load a platform file (None = bundled Quad-IO) and build its Quad-IO problem.

    Parameters
    ----------
    path : platform TOML file (see :func:`ioext_pin.platforms.model.load_platform`).
    aux : ``"double_integrator"`` (the paper's design), ``"single_integrator"`` or ``"static"``
        (the paper's Remark: both violate Condition 1).

    Examples
    --------
    >>> from ioext_pin.platforms.model import bundled_platform
    >>> single = load_problem(bundled_platform("quad_io_single"))
    >>> single.output_names, single.relative_degree
    (('vx', 'vy', 'vz', 'psi', 'theta'), (3, 3, 3, 2, 2))
    >>> single.aux_channel_names, single.input_names[4:], single.state_names[12:]
    (('f1',), ('d2f1',), ('f3', 'df3', 'f1', 'df1'))
    >>> state_names(3)[14:]
    ('f1', 'f2', 'f4', 'df1', 'df2', 'df4')
    """
    _check_aux(aux)
    return build_problem(load_platform(path), aux=aux)

"""The paper's four subsystems as data, and their composition into the compact system.

Subsystems (paper equations):

- :class:`Plant` (Sigma_p): ``z' = d(z) + G_s(z) c1 + G_t(z) c2``, primary output ``y1 = h1(z)``.
- :class:`Actuation` (Sigma_a_1 and Sigma_a): ``xi' = phi(xi) + G_a(xi) v``,
  ``c = alpha(xi) + beta(xi) v``; :meth:`Actuation.integrator_chains` builds the usual chains of
  integrators (order 0 is a static actuator ``c = v``).
- :class:`AuxiliaryOutput`: ``y2 = h2(z)``.
- the certified internal controller (Sigma_c) is not given by the user: :func:`compose` builds it
  from the plant (or the controller's own :class:`InternalModel`) and the primary actuation
  with ``c2 = 0`` at the relative degree ``rho1``:
  ``v1 = A(x1)^-1 (u~ - b1(x1))``, ``u~ = y1r^(rho1) + sum_{i=0}^{rho1-1} K_i (y1r^(i) - y1^(i))``,
  where ``y1^(i) = L_F1^i h1`` are the derivatives as the controller's own model computes them.

:func:`compose` returns a :class:`CompactSystem`: state ``x = [x1, x2] = [z, xi_a1, xi_a2]``,
``x' = f(x) + G1(x) u1 + G2(x) u2``, ``y = [h1(z), h2(z)]`` (eq. compact_system), obtained with the
reference assignment ``y1r^(i) = y1^(i)`` (i < rho1), ``y1r^(rho1) = u1``, which makes every
internal error term vanish, so the compact system does not depend on the unknown gains ``K_i``.

Reference slots (``refs``) are laid out output-major: for each primary output ``j`` the orders
``0..r_j`` (``sum(rho1) + p1`` entries); internal gains likewise with orders ``0..r_j - 1``.

CasADi Functions of a :class:`CompactSystem` (all SX, named inputs/outputs):

- ``f_fn``: ``x -> f``; ``G_fn``: ``x -> (G1, G2)``; ``h_fn``: ``x -> y``.
- ``internal_A_fn``: ``x -> A``; ``internal_b_fn``: ``x -> b1`` (depend on ``x1`` only).
- ``internal_derivatives_fn``: ``x1 -> y1_derivs`` (internal-model ``y1^(i)``, i < rho1).
- ``internal_controller_fn``: ``(x1, refs, gains) -> v1``: the certified controller as a black box.
- ``reference_assignment_fn``: ``(x, u1) -> refs``: the outer loop's reference assignment.
- ``open_loop_fn``: ``(x, v1, u2) -> xdot``: plant + both actuation systems, before Sigma_c.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ioext_pin.engine.lie import LieChain
from ioext_pin.errors import ConfigError, GainError

if TYPE_CHECKING:
    from ioext_pin.engine.known_loop import KnownLoopSystem

__all__ = [
    "Plant",
    "Actuation",
    "AuxiliaryOutput",
    "CompactSystem",
    "InternalController",
    "InternalModel",
    "compose",
    "derivative_name",
    "DEFAULT_INTERNAL_POLE",
]

#: The default internal gains place every internal error pole at ``-DEFAULT_INTERNAL_POLE``
#: (the outer loop never uses them: any Hurwitz gains give the same closed loop).
DEFAULT_INTERNAL_POLE = 2.0


def derivative_name(name: str, order: int) -> str:
    """``f1 -> f1, df1, d2f1, ...`` for orders 0, 1, 2, ..."""
    return name if order == 0 else (f"d{name}" if order == 1 else f"d{order}{name}")


def _names(names: Sequence[str], size: int, what: str) -> tuple[str, ...]:
    names = tuple(str(n) for n in names)
    if len(names) != size:
        raise ConfigError(f"{what}: {len(names)} names for {size} entries")
    if len(set(names)) != len(names):
        raise ConfigError(f"{what}: duplicate names in {names}")
    return names


@dataclass(frozen=True)
class Plant:
    """Sigma_p: ``z' = d(z) + G_s(z) c1 + G_t(z) c2``, ``y1 = h1(z)``.

    Functions take the input ``"z"``; ``G_s`` is ``s x p1`` and ``G_t`` is ``s x p2``.
    """

    state_names: tuple[str, ...]
    output_names: tuple[str, ...]
    d: ca.Function
    G_s: ca.Function
    G_t: ca.Function
    h1: ca.Function

    @classmethod
    def from_dynamics(cls, z: ca.SX, c1: ca.SX, c2: ca.SX, zdot: ca.SX, h1: ca.SX,
                      state_names: Sequence[str], output_names: Sequence[str]) -> Plant:
        """Split ``zdot(z, c1, c2)`` (affine in ``c1``, ``c2``) into ``d``, ``G_s``, ``G_t``."""
        G_s, G_t = ca.jacobian(zdot, c1), ca.jacobian(zdot, c2)
        if ca.depends_on(ca.vertcat(ca.vec(G_s), ca.vec(G_t)), ca.vertcat(c1, c2)):
            raise ConfigError("plant dynamics are not affine in the actuation outputs c1, c2")
        d = ca.substitute(zdot, ca.vertcat(c1, c2), ca.DM.zeros(c1.numel() + c2.numel()))
        return cls.from_expressions(z, d, G_s, G_t, h1, state_names, output_names)

    @classmethod
    def from_expressions(cls, z: ca.SX, d: ca.SX, G_s: ca.SX, G_t: ca.SX, h1: ca.SX,
                         state_names: Sequence[str], output_names: Sequence[str]) -> Plant:
        """Plant from SX expressions in the symbol ``z`` (``s x 1``)."""
        s = z.numel()
        if d.shape != (s, 1) or G_s.shape[0] != s or G_t.shape[0] != s:
            raise ConfigError(f"plant: d, G_s, G_t must have {s} rows")
        h1 = ca.vec(h1)
        return cls(
            state_names=_names(state_names, s, "plant states"),
            output_names=_names(output_names, h1.numel(), "primary outputs"),
            d=ca.Function("plant_d", [z], [d], ["z"], ["d"]),
            G_s=ca.Function("plant_G_s", [z], [G_s], ["z"], ["G_s"]),
            G_t=ca.Function("plant_G_t", [z], [G_t], ["z"], ["G_t"]),
            h1=ca.Function("plant_h1", [z], [h1], ["z"], ["y1"]),
        )


@dataclass(frozen=True)
class Actuation:
    """Sigma_a: ``xi' = phi(xi) + G_a(xi) v``, ``c = alpha(xi) + beta(xi) v`` (input ``"xi"``)."""

    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    n_out: int
    phi: ca.Function
    G_a: ca.Function
    alpha: ca.Function
    beta: ca.Function

    @classmethod
    def from_expressions(cls, xi: ca.SX, phi: ca.SX, G_a: ca.SX, alpha: ca.SX, beta: ca.SX,
                         state_names: Sequence[str], input_names: Sequence[str]) -> Actuation:
        """Actuation system from SX expressions in the symbol ``xi`` (may have 0 entries)."""
        k, q = xi.numel(), beta.shape[1]
        if phi.shape != (k, 1) or G_a.shape != (k, q) or alpha.shape[0] != beta.shape[0]:
            raise ConfigError("actuation: inconsistent shapes of phi, G_a, alpha, beta")
        return cls(
            state_names=_names(state_names, k, "actuation states"),
            input_names=_names(input_names, q, "actuation inputs"),
            n_out=int(alpha.shape[0]),
            phi=ca.Function("act_phi", [xi], [phi], ["xi"], ["phi"]),
            G_a=ca.Function("act_G_a", [xi], [G_a], ["xi"], ["G_a"]),
            alpha=ca.Function("act_alpha", [xi], [alpha], ["xi"], ["alpha"]),
            beta=ca.Function("act_beta", [xi], [beta], ["xi"], ["beta"]),
        )

    @classmethod
    def integrator_chains(cls, channels: Sequence[str], orders: Sequence[int]) -> Actuation:
        """Independent chains of integrators: channel ``c_k = xi``, ``xi^(order_k) = v_k``.

        Order 0 is a static actuator (``c_k = v_k``). States are grouped by derivative level
        (``f1, f2, df1, df2``), inputs are named ``d{order}{channel}`` (``d2f1``).
        """
        orders = [int(o) for o in orders]
        if len(orders) != len(channels) or min(orders, default=0) < 0:
            raise ConfigError("integrator_chains: one order >= 0 per channel")
        slots = [(c, lvl) for lvl in range(max(orders, default=0))
                 for c, o in enumerate(orders) if o > lvl]
        index = {slot: i for i, slot in enumerate(slots)}
        xi = ca.SX.sym("xi", len(slots))
        q = len(channels)
        phi, G_a = ca.SX.zeros(len(slots), 1), ca.SX.zeros(len(slots), q)
        for (c, lvl), i in index.items():
            if lvl + 1 < orders[c]:
                phi[i] = xi[index[(c, lvl + 1)]]
            else:
                G_a[i, c] = 1
        alpha, beta = ca.SX.zeros(q, 1), ca.SX.zeros(q, q)
        for c, o in enumerate(orders):
            if o == 0:
                beta[c, c] = 1
            else:
                alpha[c] = xi[index[(c, 0)]]
        return cls.from_expressions(
            xi, phi, G_a, alpha, beta,
            [derivative_name(channels[c], lvl) for c, lvl in slots],
            [derivative_name(ch, o) for ch, o in zip(channels, orders)],
        )


@dataclass(frozen=True)
class InternalModel:
    """The model the certified internal controller was designed with, when it is not the plant
    (an aerial manipulator's flight controller is the paper's single body ``m_c, J_c``): its own
    :class:`Plant` (state ``z_c``, the plant's primary output names; its ``G_t`` is unused) and
    ``measure``, the Function ``"z" -> "z_c"`` by which the controller reads its state from the
    plant's. :func:`compose` then builds ``A``, ``b1`` and the internal derivatives ``y1^(i)``
    from this model at ``[measure(z), xi_a1]``; the plant's own ``h1`` must equal the model's
    ``h1`` at ``measure(z)``."""

    plant: Plant
    measure: ca.Function


@dataclass(frozen=True)
class AuxiliaryOutput:
    """``y2 = h2(z)`` (Function with input ``"z"``)."""

    output_names: tuple[str, ...]
    h2: ca.Function

    @classmethod
    def from_expression(cls, z: ca.SX, h2: ca.SX, output_names: Sequence[str]) -> AuxiliaryOutput:
        """Auxiliary output from an SX expression in the plant state symbol ``z``."""
        h2 = ca.vec(h2)
        return cls(_names(output_names, h2.numel(), "auxiliary outputs"),
                   ca.Function("aux_h2", [z], [h2], ["z"], ["y2"]))


def _slot_offsets(orders: Sequence[int], extra: int) -> list[int]:
    """Start index of each output's block of ``r_j + extra`` slots (output-major)."""
    return [int(v) for v in np.concatenate([[0], np.cumsum([r + extra for r in orders])])]


class CompactSystem:
    """The composed system ``x' = f(x) + G1(x) u1 + G2(x) u2``, ``y = h(x)`` (eq. compact_system).

    Build it with :func:`compose`. Attributes: names (``state_names``, ``output_names`` = primary
    then auxiliary, ``input_names`` = u1 then u2, ``primary_input_names`` = v1), sizes ``n``,
    ``n1`` (length of ``x1 = [z, xi_a1]``), ``p1``, ``p2``, the design relative degree ``rho1``,
    SX expressions ``x, f, G1, G2, h`` and the Functions listed in the module docstring.
    """

    def __init__(self, *, name: str, plant: Plant, primary: Actuation, auxiliary: Actuation,
                 aux_output: AuxiliaryOutput, rho1: Sequence[int] | None,
                 reference_names: Sequence[str] | None,
                 internal_model: InternalModel | None = None) -> None:
        if primary.n_out != plant.G_s.size2_out(0):
            raise ConfigError("primary actuation: c1 must match the plant's G_s columns")
        if auxiliary.n_out != plant.G_t.size2_out(0):
            raise ConfigError("auxiliary actuation: c2 must match the plant's G_t columns")
        if len(primary.input_names) != len(plant.output_names):
            raise ConfigError("the internal controller needs as many primary outputs as inputs v1")
        self.name = name
        s, k1, k2 = len(plant.state_names), len(primary.state_names), len(auxiliary.state_names)
        self.state_names = plant.state_names + primary.state_names + auxiliary.state_names
        _names(self.state_names, s + k1 + k2, "compact state")
        self.n, self.n1 = s + k1 + k2, s + k1
        self.p1, self.p2 = len(primary.input_names), len(auxiliary.input_names)
        self.output_names = _names(plant.output_names + aux_output.output_names,
                                   self.p1 + len(aux_output.output_names), "outputs")
        self.primary_input_names = primary.input_names

        x = ca.SX.sym("x", self.n)
        z, xi1, xi2 = x[:s], x[s:self.n1], x[self.n1:]
        x1 = x[:self.n1]
        Gs, Gt = plant.G_s(z), plant.G_t(z)
        alpha1, beta1 = primary.alpha(xi1), primary.beta(xi1)
        alpha2, beta2 = auxiliary.alpha(xi2), auxiliary.beta(xi2)
        h1 = plant.h1(z)
        # Internal model (c2 = 0): xm' = F1(xm) + Gv(xm) v1, xm = x1 unless the controller has
        # a model of its own (then xm = [z_c, xi_a1], z_c = measure(z)).
        if internal_model is None:
            xm = x1
            F1 = ca.vertcat(plant.d(z) + ca.mtimes(Gs, alpha1), primary.phi(xi1))
            Gv = ca.vertcat(ca.mtimes(Gs, beta1), primary.G_a(xi1))
            h1m = h1
        else:
            model = internal_model.plant
            if model.output_names != plant.output_names:
                raise ConfigError("internal model: its primary outputs must be the plant's")
            sm = len(model.state_names)
            xm = ca.SX.sym("xm", sm + k1)
            zm, xim = xm[:sm], xm[sm:]
            F1 = ca.vertcat(model.d(zm) + ca.mtimes(model.G_s(zm), primary.alpha(xim)),
                            primary.phi(xim))
            Gv = ca.vertcat(ca.mtimes(model.G_s(zm), primary.beta(xim)), primary.G_a(xim))
            h1m = model.h1(zm)
        chains = [LieChain(h1m[j], xm, F1, Gv) for j in range(self.p1)]
        if rho1 is None:
            found = [c.structural_relative_degree(self.n1) for c in chains]
            if None in found:
                bad = plant.output_names[found.index(None)]
                raise ConfigError(f"primary output {bad} has no relative degree w.r.t. v1")
            rho1 = [int(r) for r in found if r is not None]
        self.rho1 = tuple(int(r) for r in rho1)
        if len(self.rho1) != self.p1 or min(self.rho1) < 1:
            raise ConfigError(f"rho1 must give one order >= 1 per primary output, got {rho1}")
        A = ca.vertcat(*[chains[j].inputs(r - 1) for j, r in enumerate(self.rho1)])
        b1 = ca.vertcat(*[chains[j].drift(r) for j, r in enumerate(self.rho1)])
        y1_int = [[chains[j].drift(i) for i in range(r)] for j, r in enumerate(self.rho1)]
        if internal_model is not None:  # the controller's model, at the state it measures
            measured = ca.vertcat(internal_model.measure(z), xi1)
            A, b1 = ca.substitute(A, xm, measured), ca.substitute(b1, xm, measured)
            y1_int = [[ca.substitute(e, xm, measured) for e in row] for row in y1_int]
        self.reference_names = _names(
            reference_names if reference_names is not None
            else [f"{y}^({r})" for y, r in zip(plant.output_names, self.rho1)],
            self.p1, "reference (u1) names")
        self.input_names = self.reference_names + auxiliary.input_names

        # Certified internal controller as a black box of (x1, refs, gains).
        x1s = ca.SX.sym("x1", self.n1)
        refs = ca.SX.sym("refs", sum(self.rho1) + self.p1)
        gains = ca.SX.sym("gains", sum(self.rho1))
        ro, go = _slot_offsets(self.rho1, 1), _slot_offsets(self.rho1, 0)
        u_tilde = ca.vertcat(*[
            refs[ro[j] + r] + sum(gains[go[j] + i] * (refs[ro[j] + i] - y1_int[j][i])
                                  for i in range(r))
            for j, r in enumerate(self.rho1)])
        v1 = ca.solve(A, u_tilde - b1)
        self.internal_controller_fn = ca.Function(
            "internal_controller", [x1s, refs, gains], [ca.substitute(v1, x1, x1s)],
            ["x1", "refs", "gains"], ["v1"])
        y1_flat = ca.vertcat(*[e for row in y1_int for e in row])
        self.internal_derivatives_fn = ca.Function(
            "internal_derivatives", [x1s], [ca.substitute(y1_flat, x1, x1s)], ["x1"], ["y1_derivs"])
        u1 = ca.SX.sym("u1", self.p1)
        assigned = ca.vertcat(*[ca.vertcat(*y1_int[j], u1[j]) for j in range(self.p1)])
        self.reference_assignment_fn = ca.Function(
            "reference_assignment", [x, u1], [assigned], ["x", "u1"], ["refs"])
        self.internal_A_fn = ca.Function("internal_A", [x], [A], ["x"], ["A"])
        self.internal_b_fn = ca.Function("internal_b", [x], [b1], ["x"], ["b1"])

        # Open loop (before Sigma_c) and the compact system after the reference assignment.
        v1s, u2s = ca.SX.sym("v1", self.p1), ca.SX.sym("u2", self.p2)
        xdot = ca.vertcat(
            plant.d(z) + ca.mtimes(Gs, alpha1 + ca.mtimes(beta1, v1s))
            + ca.mtimes(Gt, alpha2 + ca.mtimes(beta2, u2s)),
            primary.phi(xi1) + ca.mtimes(primary.G_a(xi1), v1s),
            auxiliary.phi(xi2) + ca.mtimes(auxiliary.G_a(xi2), u2s))
        self.open_loop_fn = ca.Function("open_loop", [x, v1s, u2s], [xdot],
                                        ["x", "v1", "u2"], ["xdot"])
        # The same loop as x' = f_open(x) + G_open(x) [v1; u2]: the form the structured
        # compensator of the theorem uses (no A^-1 in its Lie derivatives).
        inputs = ca.vertcat(v1s, u2s)
        self.f_open = ca.substitute(xdot, inputs, ca.DM.zeros(inputs.numel()))
        self.G_open = ca.jacobian(xdot, inputs)
        self.A, self.b1 = A, b1
        sol = ca.solve(A, ca.horzcat(b1, ca.SX.eye(self.p1)))
        Ainv_b, Ainv = sol[:, 0], sol[:, 1:]
        zeros2 = ca.SX.zeros(k2, self.p1)
        self.x = x
        self.f = ca.vertcat(
            plant.d(z) + ca.mtimes(Gs, alpha1) - ca.mtimes(Gs, ca.mtimes(beta1, Ainv_b))
            + ca.mtimes(Gt, alpha2),
            primary.phi(xi1) - ca.mtimes(primary.G_a(xi1), Ainv_b),
            auxiliary.phi(xi2))
        self.G1 = ca.vertcat(ca.mtimes(Gs, ca.mtimes(beta1, Ainv)),
                             ca.mtimes(primary.G_a(xi1), Ainv), zeros2)
        self.G2 = ca.vertcat(ca.mtimes(Gt, beta2), ca.SX.zeros(k1, self.p2), auxiliary.G_a(xi2))
        self.h = ca.vertcat(h1, aux_output.h2(z))
        self.f_fn = ca.Function("f", [x], [self.f], ["x"], ["f"])
        self.G_fn = ca.Function("G", [x], [self.G1, self.G2], ["x"], ["G1", "G2"])
        self.h_fn = ca.Function("h", [x], [self.h], ["x"], ["y"])

    @property
    def G(self) -> ca.SX:
        """``[G1, G2]`` (``n x p``)."""
        return ca.horzcat(self.G1, self.G2)


def compose(plant: Plant, primary: Actuation, auxiliary: Actuation, aux_output: AuxiliaryOutput,
            *, rho1: Sequence[int] | None = None, reference_names: Sequence[str] | None = None,
            name: str = "system", internal_model: InternalModel | None = None) -> CompactSystem:
    """Compose the four subsystems into the compact system (eq. Sigma_ioext / compact_system).

    Parameters
    ----------
    plant, primary, auxiliary, aux_output : the subsystems.
    rho1 : relative degree the internal controller is designed at; by default the structural
        relative degree of ``h1`` for the plant + primary actuation with ``c2 = 0``.
    reference_names : names of the exposed inputs ``u1 = y1r^(rho1)`` (default ``"vx^(3)"`` style).
    name : label used in reports.
    internal_model : the model the internal controller was designed with, when it is not the
        plant (default: the plant itself with ``c2 = 0``).
    """
    return CompactSystem(name=name, plant=plant, primary=primary, auxiliary=auxiliary,
                         aux_output=aux_output, rho1=rho1, reference_names=reference_names,
                         internal_model=internal_model)


class InternalController:
    """The certified internal controller with fixed gains ``K_i`` (unknown to the outer loop).

    ``controller(x1, refs) -> v1``; inputs are only the measured primary state ``x1 = [z, xi_a1]``
    and the reference slots (output-major, orders ``0..r_j``).

    Parameters
    ----------
    system : the compact system the controller belongs to.
    gains : per primary output the gains ``K_0..K_{r_j - 1}`` (order ``i`` multiplies the
        order-``i`` error); each polynomial ``s^r + K_{r-1} s^{r-1} + ... + K_0`` must be Hurwitz.
    """

    def __init__(self, system: CompactSystem | KnownLoopSystem,
                 gains: Sequence[Sequence[float] | np.ndarray]) -> None:
        from ioext_pin.engine.tracking import hurwitz_roots_check

        gains = [tuple(float(g) for g in row) for row in gains]
        if [len(g) for g in gains] != list(system.rho1):
            raise GainError(f"internal gains need {list(system.rho1)} entries per primary output")
        for name, row in zip(system.output_names, gains):
            hurwitz_roots_check(f"internal controller, output {name}", row)
        self.system = system
        self.gains = tuple(gains)
        self._gains_vec = np.concatenate([np.asarray(g) for g in gains])

    @classmethod
    def default(cls, system: CompactSystem | KnownLoopSystem) -> InternalController:
        """Gains from ``(s + DEFAULT_INTERNAL_POLE)^r_j`` for every primary output."""
        return cls(system, [np.poly(np.full(r, -DEFAULT_INTERNAL_POLE))[1:][::-1]
                            for r in system.rho1])

    @property
    def gains_vector(self) -> np.ndarray:
        """The gains in slot layout (the ``gains`` input of ``internal_controller_fn``)."""
        return self._gains_vec.copy()

    def function(self) -> ca.Function:
        """``(x1, refs) -> v1`` with the gains baked in (SX, compiles with the C generator)."""
        fn = self.system.internal_controller_fn
        x1, refs = ca.SX.sym("x1", self.system.n1), ca.SX.sym("refs", fn.size1_in(1))
        return ca.Function("internal_controller_fixed", [x1, refs],
                           [fn(x1, refs, ca.DM(self._gains_vec))], ["x1", "refs"], ["v1"])

    def __call__(self, x1: np.ndarray, refs: np.ndarray) -> np.ndarray:
        """``v1`` for one measured primary state ``x1`` and reference slots ``refs``."""
        out = self.system.internal_controller_fn(np.asarray(x1, float), np.asarray(refs, float),
                                                 self._gains_vec)
        return np.asarray(out, dtype=float).ravel()

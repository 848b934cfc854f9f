"""A closed loop whose internal controller is known as dynamics, in the compact system's form.

The paper's compact system (:class:`~ioext_pin.engine.systems.CompactSystem`) builds its
internal controller from the plant (the certified class: ``v1 = A^-1 (u~ - b1)``). An
autopilot whose law is published (PX4: :mod:`ioext_pin.px4.composite`) is not of that class;
its composite with the vehicle, with the controller's memory (integrators, filters, held
setpoints) in the state, is given here directly as

    x' = f(x) + G1(x) u1 + G2(x) u2,    y = [h1(x), h2(x)],

``u1`` the inputs the controller is driven by (here the rates of its setpoints: a dynamic
extension makes the loop affine in them), ``u2`` the auxiliary actuation. The state is ordered
``x = [x1, x2]`` with ``x2`` the auxiliary actuation's states (``n1 = n - len(x2)``).

:class:`KnownLoopSystem` offers what :class:`~ioext_pin.engine.theorem.IOExtProblem` reads from
a compact system, so relative degrees, Condition 1, Γ and its proof are the engine's own:

- ``rho1``: the structural relative degree of each primary output w.r.t. ``u1`` alone (the
  analogue of the internal controller's design degree: Condition 1 then asks that ``u2`` does
  not reach a primary output below it);
- the internal controller's inverse is absent: ``A = I``, ``b1 = 0`` (``u1`` drives the loop
  directly), so ``Γ = [M1, M2]`` is the composite's own decoupling matrix and the internal-A
  check is trivially nonsingular (reports say so);
- ``internal_derivatives_fn`` gives the composite's own ``y1^(i)`` (``i < rho1``, ``u2 = 0``);
  ``reference_assignment_fn`` those plus ``u1``; ``internal_controller_fn`` returns the top
  slots (``v1 = u1``).
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

from ioext_pin.engine.lie import LieChain
from ioext_pin.engine.systems import _names, _slot_offsets
from ioext_pin.errors import ConfigError

__all__ = ["KnownLoopSystem"]


class KnownLoopSystem:
    """``x' = f + G1 u1 + G2 u2``, ``y = h`` (module docstring) with the attributes and
    Functions of :class:`~ioext_pin.engine.systems.CompactSystem`.

    Parameters
    ----------
    x : SX state symbol (n). f : SX drift (n). G1, G2 : SX input matrices (n x p1, n x p2).
    h1, h2 : SX primary and auxiliary outputs. n1 : number of states before the auxiliary
    actuation's. names : of the states, outputs (primary then auxiliary), inputs (u1 then u2).
    """

    def __init__(self, *, name: str, x: ca.SX, f: ca.SX, G1: ca.SX, G2: ca.SX, h1: ca.SX,
                 h2: ca.SX, n1: int, state_names: Sequence[str],
                 output_names: Sequence[str], input_names: Sequence[str]) -> None:
        n = x.numel()
        p1, p2 = G1.shape[1], G2.shape[1]
        if f.shape != (n, 1) or G1.shape[0] != n or G2.shape[0] != n or not 0 <= n1 <= n:
            raise ConfigError(f"{name}: f, G1, G2 must have {n} rows")
        h1, h2 = ca.vec(h1), ca.vec(h2)
        if h1.numel() != p1:
            raise ConfigError(f"{name}: {h1.numel()} primary outputs for {p1} inputs u1")
        self.name = name
        self.n, self.n1, self.p1, self.p2 = n, int(n1), p1, p2
        self.state_names = _names(state_names, n, "states")
        self.output_names = _names(output_names, p1 + h2.numel(), "outputs")
        self.input_names = _names(input_names, p1 + p2, "inputs")
        self.reference_names = self.input_names[:p1]
        self.primary_input_names = self.reference_names
        self.x, self.f, self.G1, self.G2 = x, f, G1, G2
        self.h = ca.vertcat(h1, h2)
        chains = [LieChain(h1[j], x, f, G1) for j in range(p1)]
        rho1 = [c.structural_relative_degree(n) for c in chains]
        if None in rho1:
            bad = self.output_names[rho1.index(None)]
            raise ConfigError(f"{name}: primary output {bad} has no relative degree w.r.t. "
                              f"{', '.join(self.reference_names)}")
        self.rho1 = tuple(int(r) for r in rho1 if r is not None)
        y1 = [[chains[j].drift(i) for i in range(r)] for j, r in enumerate(self.rho1)]
        self.A, self.b1 = ca.SX.eye(p1), ca.SX.zeros(p1, 1)
        self.f_open, self.G_open = f, ca.horzcat(G1, G2)
        self.f_fn = ca.Function("f", [x], [f], ["x"], ["f"])
        self.G_fn = ca.Function("G", [x], [G1, G2], ["x"], ["G1", "G2"])
        self.h_fn = ca.Function("h", [x], [self.h], ["x"], ["y"])
        self.internal_A_fn = ca.Function("internal_A", [x], [self.A], ["x"], ["A"])
        self.internal_b_fn = ca.Function("internal_b", [x], [self.b1], ["x"], ["b1"])
        x1 = ca.SX.sym("x1", self.n1)
        on_x1 = ca.vertcat(x1, ca.SX.zeros(n - self.n1))
        flat = ca.vertcat(*[e for row in y1 for e in row])
        self.internal_derivatives_fn = ca.Function(
            "internal_derivatives", [x1], [ca.substitute(flat, x, on_x1)], ["x1"], ["y1_derivs"])
        u1 = ca.SX.sym("u1", p1)
        self.reference_assignment_fn = ca.Function(
            "reference_assignment", [x, u1],
            [ca.vertcat(*[ca.vertcat(*y1[j], u1[j]) for j in range(p1)])], ["x", "u1"], ["refs"])
        refs = ca.SX.sym("refs", sum(self.rho1) + p1)
        gains = ca.SX.sym("gains", sum(self.rho1))
        tops = _slot_offsets(self.rho1, 1)
        self.internal_controller_fn = ca.Function(
            "internal_controller", [x1, refs, gains],
            [ca.vertcat(*[refs[tops[j] + r] for j, r in enumerate(self.rho1)])],
            ["x1", "refs", "gains"], ["v1"])
        v1, u2 = ca.SX.sym("v1", p1), ca.SX.sym("u2", p2)
        self.open_loop_fn = ca.Function(
            "open_loop", [x, v1, u2], [f + ca.mtimes(G1, v1) + ca.mtimes(G2, u2)],
            ["x", "v1", "u2"], ["xdot"])

    @property
    def G(self) -> ca.SX:
        """``[G1, G2]`` (``n x p``)."""
        return ca.horzcat(self.G1, self.G2)

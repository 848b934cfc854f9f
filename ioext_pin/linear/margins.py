"""The closed loop at an operating point as a python-control ``StateSpace``, and its margins.

:func:`closed_loop_system` linearizes the simulator's loop
(:class:`~ioext_pin.linear.loop.ClosedLoop`: true plant + the scenario's control law) with three groups of named inputs

- ``d_<v1 slot>``, ``d_<u2 slot>``: additive disturbances at the plant input, i.e. on the
  references the outer loop sends into the internal controller (``v1``, one per internal slot
  ``vx, vy, vz, psi``) and on the auxiliary inputs ``u2``;
- ``delta[i]``: the internal-reference perturbation slots of the law (the scenario's
  ``ref_perturbation``);

and outputs the tracked outputs ``y`` followed by the total plant input ``v1 + d``, ``u2 + d``
(named ``<slot>_in``). So ``S_input`` is the block from ``d`` to the plant input and the
disturbance-to-output map the block from ``d`` to ``y``: each is one
``sys[outputs, inputs]`` away, and ``control.bode_plot``, ``control.stability_margins`` apply.

:func:`plant_input_margins` breaks the loop at the plant input one channel at a time (the
others closed): ``L_i(s)`` is the return ratio of channel ``i`` in python-control's
negative-feedback convention, and ``control.stability_margins(L_i)`` gives its gain margin
(ratio), phase margin (deg) and crossovers (rad/s). The peaks are the largest singular value of
``S_input(jw)`` and of the ``d -> y`` block over a logarithmic frequency grid.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import control
import numpy as np

from ioext_pin.linear.loop import ClosedLoop
from ioext_pin.sim.plant import casadi_plant

__all__ = ["closed_loop_system", "plant_input_margins", "FREQUENCIES"]

#: frequency grid of the peaks (rad/s)
FREQUENCIES = np.logspace(-3, 3, 600)


def closed_loop_system(loop: ClosedLoop, X: np.ndarray, t: float = 0.0) -> control.StateSpace:
    """The loop linearized at state ``X`` (the loop's states) and time ``t`` (s), as a
    ``control.StateSpace`` with named inputs and outputs (module docstring). At hover
    (``loop.hover_state()`` with a constant reference) it is time-invariant."""
    law, params = loop.law, loop.params
    Xs = ca.SX.sym("X", loop.n)
    ts = ca.SX.sym("t")
    delta = ca.SX.sym("delta", law.n_slots)
    x, zeta = Xs[:loop.n_plant], Xs[loop.n_plant:]
    v1, u2, _, y, _, zdot, _ = law.function(x, ts, zeta, delta, ca.DM.zeros(3))
    d = ca.SX.sym("d", v1.numel() + u2.numel())
    v1_in, u2_in = v1 + d[:v1.numel()], u2 + d[v1.numel():]
    plant = casadi_plant(params, None)
    F = ca.vertcat(plant(x, v1_in, u2_in, ca.DM.zeros(params.n_noise), params.theta)[0], zdot)
    Y = ca.vertcat(y[:len(loop.output_names)], v1_in, u2_in)
    U = ca.vertcat(d, delta)
    jac = ca.Function("loop_jacobians", [Xs, ts, U], [ca.jacobian(F, Xs), ca.jacobian(F, U),
                                           ca.jacobian(Y, Xs), ca.jacobian(Y, U)])
    A, B, C, D = (np.asarray(m, float) for m in jac(np.asarray(X, float), t,
                                                     np.zeros(U.numel())))
    slots = _slot_names(loop, v1.numel(), u2.numel())
    return control.ss(A, B, C, D, states=list(loop.state_names),
                      inputs=[f"d_{s}" for s in slots] + [f"delta[{i}]" for i in
                                                           range(law.n_slots)],
                      outputs=list(loop.output_names) + [f"{s}_in" for s in slots],
                      name=f"closed_loop_{loop.kind}")


def _slot_names(loop: ClosedLoop, n_v1: int, n_u2: int) -> list[str]:
    internal = list(loop.problem.output_names[:n_v1]) if n_v1 <= len(loop.problem.output_names) \
        else [f"{i}" for i in range(n_v1)]
    return [f"v1_{n}" for n in internal] + [f"u2_{i + 1}" for i in range(n_u2)]


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def plant_input_margins(sys: control.StateSpace) -> dict[str, Any]:
    """Loop-at-a-time margins at the plant input and the sensitivity peaks of
    :func:`closed_loop_system` ``sys``.

    Returns ``{"channels": {name: {"gain_margin", "gain_margin_db", "phase_margin_deg",
    "gain_crossover_rad_s", "phase_crossover_rad_s"}}, "input_sensitivity_peak",
    "disturbance_to_output_peak", "frequencies_rad_s": [lo, hi]}``; a margin that does not
    exist (no crossover) or a peak that is infinite (a pole on the imaginary axis) is
    ``None``. Channels the law does not close (the plain Quad's idle auxiliary inputs) are
    skipped, in the margins and in the peaks.
    """
    d = [i for i, n in enumerate(sys.input_labels) if n.startswith("d_")]
    outs = [sys.output_labels.index(sys.input_labels[i][2:] + "_in") for i in d]
    A, B, C = sys.A, sys.B[:, d], sys.C[outs]
    channels, active = {}, []
    for k, i in enumerate(d):
        b, c = B[:, [k]], C[[k]]      # the command depends on X only
        if not np.any(b) or not np.any(c):
            continue
        active.append(k)
        # channel k open: remove its own feedback b c from the closed loop
        open_loop = control.ss(A - b @ c, b, -c, 0.0)
        with np.errstate(invalid="ignore"):       # python-control compares NaN responses
            gm, pm, _, w_phase, w_gain, _ = control.stability_margins(open_loop)
        channels[sys.input_labels[i][2:]] = {
            "gain_margin": _finite(gm), "gain_margin_db": _finite(20 * math.log10(gm))
            if gm and math.isfinite(gm) and gm > 0 else None,
            "phase_margin_deg": _finite(pm), "phase_crossover_rad_s": _finite(w_phase),
            "gain_crossover_rad_s": _finite(w_gain)}
    y = [sys.output_labels.index(n) for n in sys.output_labels if not n.endswith("_in")]
    fed = [d[k] for k in active]                      # channels the law closes
    return {"channels": channels,
            "input_sensitivity_peak": _finite(_peak(sys, [outs[k] for k in active], fed)),
            "disturbance_to_output_peak": _finite(_peak(sys, y, fed)),
            "frequencies_rad_s": [float(FREQUENCIES[0]), float(FREQUENCIES[-1])]}


def _peak(sys: control.StateSpace, outputs: list[int], inputs: list[int]) -> float:
    """max over :data:`FREQUENCIES` of the largest singular value of ``sys[outputs, inputs]``."""
    block = control.ss(sys.A, sys.B[:, inputs], sys.C[outputs], sys.D[np.ix_(outputs, inputs)])
    response = block(1j * FREQUENCIES)               # (p, m, n_freq)
    return float(max(np.linalg.svd(response[:, :, k], compute_uv=False)[0]
                     for k in range(len(FREQUENCIES))))

"""The closed loop at an operating point as a python-control ``StateSpace``, and its margins.

:func:`closed_loop_system` linearizes the simulator's loop
(:class:`~ioext_pin.linear.loop.ClosedLoop`: true plant + the scenario's control law) with three
groups of named inputs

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
negative-feedback convention, and ``control.stability_margins(L_i, returnall=True)`` gives its
gain margins (ratio), phase margin (deg) and crossovers (rad/s). The peaks are the largest
singular value of ``S_input(jw)`` and of the ``d -> y`` block over :data:`FREQUENCIES`;
``input_sensitivity_peak_scaled`` is that of ``D S_input D^-1`` with one constant diagonal
input scaling ``D`` (``input_scaling``, chosen to minimise it): the unscaled peak mixes units.

:func:`margin_failures` checks them against minimums (defaults :data:`MIN_GAIN_MARGIN_DB` = 6
dB both ways and :data:`MIN_PHASE_MARGIN_DEG` = 30 deg; ``ioext verify --min-gain-margin``,
``--min-phase-margin``): below either, the verification is FAILED.

Phase crossovers below :data:`MARGIN_FLOOR_RAD_S` are not margins. The loops have exact
integrators (the positions, and a double integrator in ``v1_vy``/``v1_vz``: velocity
reference -> attitude -> acceleration): a double pole at the origin splits in floating point
into ``±j sqrt(eps |A|) ≈ ±2.6e-7j`` rad/s, so the computed phase jumps from 0 to -180° near
4.5e-7 rad/s where ``|L| ≈ 2e14``, and python-control reports a gain margin ``1/|L| ≈ 4e-15``
(in exact arithmetic the phase only tends to -180° as ω -> 0 and the loop is stable for every
gain > 0). Such crossovers are listed in ``phase_crossovers_discarded_rad_s``; a channel left
without a crossover has ``gain_margin = None`` with ``gain_margin_reason``.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import control
import numpy as np

from ioext_pin.linear.loop import ClosedLoop
from ioext_pin.sim.plant import casadi_plant

__all__ = ["closed_loop_system", "plant_input_margins", "channel_margins", "channel_loop",
           "sensitivity_curves",
           "margin_failures", "FREQUENCIES", "MARGIN_FLOOR_RAD_S", "MIN_GAIN_MARGIN_DB",
           "MIN_PHASE_MARGIN_DEG"]

#: frequency grid of the peaks (rad/s)
FREQUENCIES = np.logspace(-3, 3, 600)
#: lowest frequency (rad/s) of a phase crossover taken as a gain margin: the grid's lowest,
#: four decades above the rounding-split poles of exact integrators (module docstring)
MARGIN_FLOOR_RAD_S = float(FREQUENCIES[0])
#: default minimum gain margin at the plant input (dB, both directions: the loop must stay
#: stable when one channel's gain is doubled or halved)
MIN_GAIN_MARGIN_DB = 6.0
#: default minimum phase margin at the plant input (deg)
MIN_PHASE_MARGIN_DEG = 30.0


def margin_failures(margins: dict[str, Any], *, min_gain_margin_db: float = MIN_GAIN_MARGIN_DB,
                    min_phase_margin_deg: float = MIN_PHASE_MARGIN_DEG) -> list[str]:
    """The channels of :func:`plant_input_margins` ``margins`` whose margins are below the
    minimums, one line each (empty: every channel meets them).

    A channel fails when a kept phase crossover has ``|gain margin| < min_gain_margin_db`` (dB:
    a gain change up OR down by less than that destabilizes; a gain margin of -1.1 dB means a
    12 % gain drop does), or its phase margin (signed, python-control's reading) is below
    ``min_phase_margin_deg`` (a negative phase margin always fails). A channel without phase
    crossover (gain margin infinite) or gain crossover (phase margin infinite) meets that
    minimum."""
    out = []
    for name, m in margins["channels"].items():
        low = [g for g in m.get("gain_margins_db", []) if not abs(g) >= min_gain_margin_db]
        if low:
            worst = min(low, key=abs)
            out.append(f"{name}: gain margin {worst:+.2f} dB ({10 ** (worst / 20):.3g}x gain "
                       f"destabilizes) below the minimum {min_gain_margin_db:g} dB")
        pm = m["phase_margin_deg"]
        if pm is not None and not pm >= min_phase_margin_deg:
            out.append(f"{name}: phase margin {pm:.1f} deg below the minimum "
                       f"{min_phase_margin_deg:g} deg")
    return out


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


def channel_margins(open_loop: control.StateSpace, *,
                    floor_rad_s: float = MARGIN_FLOOR_RAD_S) -> dict[str, Any]:
    """Gain margin (ratio; below 1 the gain REDUCTION that destabilizes), phase margin (deg) and
    crossovers (rad/s) of one return ratio ``open_loop`` (negative feedback), by
    ``control.stability_margins(..., returnall=True)``, phase crossovers below ``floor_rad_s``
    discarded (module docstring). Of the kept crossovers the gain margin closest to 1 (in log),
    python-control's own choice; none kept gives ``None`` and ``gain_margin_reason``;
    ``gain_margins_db`` lists every kept one (dB; negative: a gain drop destabilizes). The phase
    margin is the one of the gain crossover whose phase is closest to -180 deg, signed as
    python-control reports it (negative: the phase at that crossover is already beyond
    -180 deg)."""
    with np.errstate(invalid="ignore", divide="ignore"):   # python-control on NaN responses
        gms, pms, _, w_phase, w_gain, _ = control.stability_margins(open_loop, returnall=True)
    keep = np.asarray(w_phase) >= floor_rad_s
    discarded = [float(w) for w in np.asarray(w_phase)[~keep]]
    gms, w_phase = np.asarray(gms)[keep], np.asarray(w_phase)[keep]
    entry: dict[str, Any] = {"gain_margin": None, "gain_margin_db": None,
                             "phase_crossover_rad_s": None,
                             "phase_crossovers_discarded_rad_s": discarded}
    if gms.size and np.isfinite(gms).any():
        with np.errstate(divide="ignore"):
            i = int(np.argmin(np.abs(np.log(gms))))
        gm = float(gms[i])
        entry.update(gain_margin=gm, gain_margin_db=20 * math.log10(gm),
                     phase_crossover_rad_s=float(w_phase[i]))
    else:
        entry["gain_margin_reason"] = (
            f"no phase crossover at or above {floor_rad_s:g} rad/s: the loop is stable for "
            "every gain" + (" (numerical crossovers of its integrators discarded at "
                            + ", ".join(f"{w:.2g}" for w in discarded) + " rad/s)"
                            if discarded else ""))
    entry["gain_margins_db"] = [20 * math.log10(g) if g > 0 else -math.inf for g in gms
                                if math.isfinite(g)]
    j = int(np.argmin(np.abs(pms))) if np.size(pms) else None     # the smallest phase margin
    entry["phase_margin_deg"] = _finite(math.inf if j is None else float(pms[j]))
    entry["gain_crossover_rad_s"] = _finite(math.nan if j is None else float(w_gain[j]))
    if entry["phase_margin_deg"] is None:
        entry["phase_margin_deg_reason"] = "no gain crossover (|L| never equals 1)"
    return entry


def plant_input_margins(sys: control.StateSpace, *,
                        floor_rad_s: float = MARGIN_FLOOR_RAD_S) -> dict[str, Any]:
    """Loop-at-a-time margins at the plant input and the sensitivity peaks of
    :func:`closed_loop_system` ``sys``.

    Returns ``{"channels": {name: :func:`channel_margins`}, "input_sensitivity_peak",
    "disturbance_to_output_peak", "frequencies_rad_s": [lo, hi], "margin_floor_rad_s"}``; a
    peak that is infinite (a pole on the imaginary axis) is ``None``. Channels the law does not
    close (the plain Quad's idle auxiliary inputs) are skipped, in the margins and in the peaks.
    """
    d = [i for i, n in enumerate(sys.input_labels) if n.startswith("d_")]
    outs = [sys.output_labels.index(sys.input_labels[i][2:] + "_in") for i in d]
    channels, active = {}, []
    for k, i in enumerate(d):
        b, c = channel_loop(sys, sys.input_labels[i][2:])
        if not np.any(b) or not np.any(c):
            continue
        active.append(k)
        # channel k open: remove its own feedback b c from the closed loop
        open_loop = control.ss(sys.A - b @ c, b, -c, 0.0)
        channels[sys.input_labels[i][2:]] = channel_margins(open_loop, floor_rad_s=floor_rad_s)
    y = [sys.output_labels.index(n) for n in sys.output_labels if not n.endswith("_in")]
    fed = [d[k] for k in active]                      # channels the law closes
    scaled, scales = _scaled_peak(sys, [outs[k] for k in active], fed)
    return {"channels": channels,
            "input_sensitivity_peak": _finite(_peak(sys, [outs[k] for k in active], fed)),
            "input_sensitivity_peak_scaled": _finite(scaled),
            "input_scaling": {sys.input_labels[i][2:]: float(d) for i, d in zip(fed, scales)},
            "disturbance_to_output_peak": _finite(_peak(sys, y, fed)),
            "frequencies_rad_s": [float(FREQUENCIES[0]), float(FREQUENCIES[-1])],
            "margin_floor_rad_s": floor_rad_s}


def channel_loop(sys: control.StateSpace, channel: str) -> tuple[np.ndarray, np.ndarray]:
    """``(b, c)`` of plant-input ``channel`` (e.g. ``"v1_vx"``) of :func:`closed_loop_system`
    ``sys``: its disturbance column and the row of the command it feeds back, so that the loop
    with that channel's gain scaled by ``k`` is ``A - b c + k b c``."""
    k = sys.input_labels.index(f"d_{channel}")
    j = sys.output_labels.index(f"{channel}_in")
    return sys.B[:, [k]], sys.C[[j]]      # the command depends on X only


#: frequencies (rad/s) over which the input scaling of :func:`_scaled_peak` is chosen
_SCALING_FREQUENCIES = np.logspace(-3, 3, 120)


def _scaled_peak(sys: control.StateSpace, outputs: list[int],
                 inputs: list[int]) -> tuple[float, np.ndarray]:
    """The input-sensitivity peak with the plant inputs in commensurate units: one constant
    positive diagonal ``D`` (a unit per input, largest entry 1) chosen by Nelder-Mead to
    minimise ``max_w sigma_max(D S(jw) D^-1)`` over :data:`_SCALING_FREQUENCIES`, the peak then
    taken over :data:`FREQUENCIES`. Unscaled, ``S`` mixes N/s^2 and N m and its peak is a units
    artefact; the scaled peak is the loop's (1 = no amplification of an input disturbance).
    Returns ``(peak, D)``; ``(inf, ones)`` when a response is not finite."""
    from scipy.optimize import minimize

    n = len(inputs)
    if n == 0:
        return math.nan, np.ones(0)
    block = control.ss(sys.A, sys.B[:, inputs], sys.C[outputs], sys.D[np.ix_(outputs, inputs)])
    coarse = np.moveaxis(block(1j * _SCALING_FREQUENCIES), -1, 0)      # (n_freq, p, m)
    if not np.all(np.isfinite(coarse)):
        return math.inf, np.ones(n)

    def peak(log_d: np.ndarray, response: np.ndarray) -> float:
        d = np.exp(np.r_[0.0, log_d])
        scaled = d[None, :, None] * response / d[None, None, :]
        return float(np.linalg.norm(scaled, ord=2, axis=(1, 2)).max())
    found = minimize(peak, np.zeros(n - 1), args=(coarse,), method="Nelder-Mead",
                     options={"maxiter": 200 * n, "xatol": 1e-3, "fatol": 1e-6})
    d = np.exp(np.r_[0.0, found.x])
    d /= d.max()
    fine = np.moveaxis(block(1j * FREQUENCIES), -1, 0)
    return peak(np.log(d[1:] / d[0]), fine), d


def sensitivity_curves(sys: control.StateSpace, margins: dict[str, Any]) -> dict[str, np.ndarray]:
    """The input sensitivity of :func:`closed_loop_system` ``sys`` over :data:`FREQUENCIES`
    for a singular-value plot: ``w`` (rad/s), ``unscaled`` (its largest singular value) and
    ``scaled_max`` / ``scaled_min`` (largest / smallest of ``D S D^-1``, ``D`` the
    ``input_scaling`` of :func:`plant_input_margins` ``margins``)."""
    names = list(margins.get("input_scaling", {}))
    if not names:
        return {"w": FREQUENCIES, "unscaled": np.full(FREQUENCIES.size, np.nan),
                "scaled_max": np.full(FREQUENCIES.size, np.nan),
                "scaled_min": np.full(FREQUENCIES.size, np.nan)}
    d = np.array([margins["input_scaling"][n] for n in names])
    inputs = [sys.input_labels.index(f"d_{n}") for n in names]
    outputs = [sys.output_labels.index(f"{n}_in") for n in names]
    block = control.ss(sys.A, sys.B[:, inputs], sys.C[outputs], sys.D[np.ix_(outputs, inputs)])
    response = np.moveaxis(block(1j * FREQUENCIES), -1, 0)
    plain = np.linalg.svd(response, compute_uv=False)
    scaled = np.linalg.svd(d[None, :, None] * response / d[None, None, :], compute_uv=False)
    return {"w": FREQUENCIES, "unscaled": plain[:, 0], "scaled_max": scaled[:, 0],
            "scaled_min": scaled[:, -1]}


def _peak(sys: control.StateSpace, outputs: list[int], inputs: list[int]) -> float:
    """max over :data:`FREQUENCIES` of the largest singular value of ``sys[outputs, inputs]``."""
    block = control.ss(sys.A, sys.B[:, inputs], sys.C[outputs], sys.D[np.ix_(outputs, inputs)])
    response = block(1j * FREQUENCIES)               # (p, m, n_freq)
    return float(max(np.linalg.svd(response[:, :, k], compute_uv=False)[0]
                     for k in range(len(FREQUENCIES))))

"""Statistics of simulation runs and studies (numbers only; no files, no drawing).

- :func:`aggregate`: mean and standard deviation over Monte-Carlo runs of ``|e_i(t)|`` per
  output (NaN-aware: a run that did not complete drops out after its end);
- :func:`robustness_table`: per case and output, the time averages the paper's figure shows;
- :func:`status_counts`: how the runs of each case ended;
- :func:`force_task_metrics`: how well a force-task run holds its force.
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Sequence
from typing import Any, TypedDict

import numpy as np

from ioext_pin.sim.result import SimResult
from ioext_pin.sim.status import DIVERGED, SINGULAR, STATUS_KINDS, STOPPED, status_kind
from ioext_pin.studies.montecarlo import RunDigest

__all__ = ["aggregate", "ErrorSummary", "robustness_table", "mismatch_impact", "status_counts",
           "force_task_metrics", "contact_row", "contact_table"]


def aggregate(digests: Sequence[RunDigest]) -> dict[str, np.ndarray]:
    """Mean and std over runs of ``|e(t)|`` (NaN-aware: a run that did not complete drops out
    after its end).

    Returns ``{"t", "mean", "std", "count"}`` with ``mean``/``std`` of shape (M, p).
    """
    stack = np.stack([d.abs_error for d in digests])
    count = np.sum(np.isfinite(stack[..., 0]), axis=0)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)      # all-NaN columns after divergence
        mean, std = np.nanmean(stack, axis=0), np.nanstd(stack, axis=0)
    return {"t": digests[0].t, "mean": mean, "std": std, "count": count}


class ErrorSummary(TypedDict):
    """One output of one case of :func:`robustness_table` (units of the output)."""

    mean: float
    std: float
    mean_last_10s: float | None


def robustness_table(cases: dict[str, dict[str, np.ndarray]], output_names: Sequence[str]
                     ) -> dict[str, dict[str, ErrorSummary]]:
    """Per case and output: time-average of the mean ``|e|``, of its std, and the mean over
    the last 10 s (units of the output; None when the runs are shorter than 10 s)."""
    out: dict[str, dict[str, ErrorSummary]] = {}
    for case, agg in cases.items():
        tail = agg["t"] >= agg["t"][-1] - 10.0
        covers = agg["t"][-1] - agg["t"][0] >= 10.0
        out[case] = {name: {"mean": _finite_mean(agg["mean"][:, i]),
                            "std": _finite_mean(agg["std"][:, i]),
                            "mean_last_10s": _finite_mean(agg["mean"][tail, i])
                            if covers else None}
                     for i, name in enumerate(output_names)}
    return out


def _finite_mean(values: np.ndarray) -> float:
    """The mean of the finite ``values``; NaN when there is none (every run stopped before)."""
    finite = values[np.isfinite(values)]
    return float(finite.mean()) if finite.size else math.nan


def mismatch_impact(table: dict[str, dict[str, ErrorSummary]]
                    ) -> dict[str, dict[str, float]]:
    """Per mismatch case and output: its time-averaged mean ``|e|`` minus the ``"nominal"``
    case's (same seeds, no mismatch, no integral action), units of the output. The paper's
    "inertia mismatch has negligible impact" is ``impact["inertia/no integral"]`` near 0."""
    base = table["nominal"]
    return {case: {name: row["mean"] - base[name]["mean"] for name, row in rows.items()}
            for case, rows in table.items() if case != "nominal"}


def status_counts(digests: dict[str, list[RunDigest]]) -> dict[str, dict[str, int]]:
    """Count of run statuses per case, one count per word of the status vocabulary
    (:data:`~ioext_pin.sim.status.STATUS_KINDS`: completed, diverged, stopped, ...)."""
    return {case: {kind: sum(status_kind(d.status) == kind for d in ds)
                   for kind in STATUS_KINDS}
            for case, ds in digests.items()}


def force_task_metrics(result: SimResult, force: float, hold_delay: float = 3.0,
                       band: float = 0.1) -> dict[str, Any]:
    """How well a force-task run holds ``force`` (N).

    With ``F_n = -n . F_c`` the normal contact force (N) and ``t_c`` the first contact:
    ``settling_time`` (s after ``t_c``) is when ``F_n`` enters the ``+-band`` band for good;
    over the hold window ``[t_c + hold_delay, t_end]``: mean, min and max of ``F_n`` and the worst
    relative error; ``max_roll_deg``/``max_pitch_deg`` are ``|phi|``, ``|theta|`` over the whole
    run. ``held``: completed, worst error <= ``band`` and roll and pitch below 2 deg.
    """
    t = result.t
    normal = np.asarray(result.config.get("wall", {}).get("normal", (0.0, 1.0, 0.0)))
    fn = -result.contact_force @ normal if len(t) else np.zeros(0)
    touching = np.flatnonzero(fn > 0.0)
    out: dict[str, Any] = {"controller": result.config.get("controller"), "status": result.status,
                           "t_end": result.t_end, "force_setpoint": force,
                           "hold_window_s": None, "t_first_contact": None, "settling_time": None,
                           "mean_force": None, "min_force": None, "max_force": None,
                           "worst_relative_error": None,
                           "max_roll_deg": float(np.degrees(np.abs(result.x[:, 6])).max())
                           if len(t) else None,
                           "max_pitch_deg": float(np.degrees(np.abs(result.x[:, 7])).max())
                           if len(t) else None,
                           "peak_contact_force": float(fn.max()) if len(fn) else 0.0,
                           "held": False}
    if not touching.size:
        return out
    t_c = float(t[touching[0]])
    outside = np.flatnonzero((np.abs(fn - force) > band * force) & (t >= t_c))
    out.update(t_first_contact=t_c,
               settling_time=float(t[outside[-1]] - t_c) if outside.size else 0.0)
    window = t >= t_c + hold_delay
    if not window.any():
        return out
    worst = float(np.max(np.abs(fn[window] - force)) / force)
    out.update(hold_window_s=[t_c + hold_delay, result.t_end],
               mean_force=float(fn[window].mean()), min_force=float(fn[window].min()),
               max_force=float(fn[window].max()), worst_relative_error=worst)
    out["held"] = bool(result.completed and worst <= band and out["max_roll_deg"] < 2.0
                       and out["max_pitch_deg"] < 2.0)
    return out


def divergence_cause(result: SimResult) -> str | None:
    """Why a run ended early, or None when it completed, in the status vocabulary
    (:mod:`ioext_pin.sim.status`): a run a scenario limit stopped is ``"stopped by limits.KEY
    (<reading>)"``, never "diverged", the reading being what the vehicle was doing: ``flip``
    (``|phi|`` or ``|theta|`` beyond 90 deg), ``loss of roll/pitch``, ``loss of contact direction
    (yaw)`` (the yaw error is the attitude error that broke the limit: the tool turns away from
    the wall) or ``runaway`` (speed or velocity error); a physical divergence keeps its cause
    (``"diverged: non-finite state"``); ``"singular decoupling matrix"``; any other status its
    vocabulary word (``infeasible``, ``undefined``)."""
    status = result.status
    if result.completed:
        return None
    kind = status_kind(status)
    if kind == SINGULAR:
        return "singular decoupling matrix"
    if kind == DIVERGED:
        return f"{DIVERGED}: {status.split(': ', 1)[1] if ': ' in status else status}"
    if kind != STOPPED:
        return kind
    limit = re.match(r"stopped by (limits\.\w+)", status)
    key = limit.group(1) if limit else "limits"
    return f"{STOPPED} by {key} ({_reading(result, key)})"


def _reading(result: SimResult, key: str) -> str:
    """What the vehicle was doing when ``limits.KEY`` stopped the run (:func:`divergence_cause`)."""
    if key in ("limits.max_speed", "limits.max_velocity_error"):
        return "runaway"
    tilt = float(np.degrees(np.abs(result.x[-1, 6:8])).max()) if len(result.t) else 0.0
    if tilt > 90.0:
        return "flip"
    if key == "limits.max_attitude_error_deg":
        names = result.output_names
        err = np.degrees(np.abs(result.errors[-1]))
        yaw = err[names.index("psi")]
        tilts = [err[names.index(n)] for n in ("phi", "theta") if n in names]
        if not tilts or yaw >= max(tilts):
            return "loss of contact direction (yaw)"
    return "loss of roll/pitch"


def contact_row(result: SimResult) -> dict[str, Any]:
    """One Scenario 2 run in numbers: first contact (s, None without), end of a run that did
    not complete (``t_failed``, None when completed: diverged or stopped by a limit) and
    :func:`divergence_cause`, peak contact force (N), max ``|roll|``,
    ``|pitch|``, ``|yaw|`` (deg), whether it still touches the wall at its end, and per rotor
    the peak demanded thrust (N) and the fraction of samples outside its range;
    ``contact_fraction``: the share of the samples from first contact to the end that touch
    the wall (1 = the wall held throughout)."""
    contact = result.in_contact
    deg = np.degrees(np.abs(result.x[:, 6:9])).max(axis=0) if len(result.t) else np.zeros(3)
    return {"controller": result.config.get("controller"), "seed": result.config.get("seed"),
            "noise": bool(result.config.get("noise")),
            "saturation": bool(result.config.get("saturation")),
            "status": result.status, "completed": result.completed, "t_end": result.t_end,
            "t_first_contact": float(result.t[contact][0]) if contact.any() else None,
            "t_failed": None if result.completed else result.t_end,
            "cause": divergence_cause(result),
            "peak_contact_force": result.peak_contact_force,
            "max_abs_roll_deg": float(deg[0]), "max_abs_pitch_deg": float(deg[1]),
            "max_abs_yaw_deg": float(deg[2]),
            "in_contact_at_end": bool(contact[-1]) if len(contact) else False,
            "contact_fraction": (float(contact[np.argmax(contact):].mean()) if contact.any()
                                 else None),
            "rotors": {a["name"]: {"peak_thrust": a["peak_thrust"],
                                   "fraction_outside": a["fraction_outside"]}
                       for a in result.actuators()}}


_TABLE_KEYS = ("t_first_contact", "t_failed", "contact_fraction", "peak_contact_force",
               "max_abs_roll_deg",
               "max_abs_pitch_deg", "max_abs_yaw_deg")


def contact_table(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Mean, min and max over runs (one controller) of :func:`contact_row`'s times, peak force
    and attitude (None where no run has the value; ``n`` counts the runs that have it), the
    completed count, the causes and, per rotor, the largest peak demanded thrust and the mean
    fraction outside the range."""
    out: dict[str, Any] = {"runs": len(rows), "completed": sum(r["completed"] for r in rows),
                           "touched": sum(r["t_first_contact"] is not None for r in rows),
                           "in_contact_at_end": sum(r["in_contact_at_end"] for r in rows),
                           "causes": {}}
    for r in rows:
        if r["cause"] is not None:
            out["causes"][r["cause"]] = out["causes"].get(r["cause"], 0) + 1
    for key in _TABLE_KEYS:
        values = [r[key] for r in rows if r[key] is not None]
        out[key] = ({"mean": float(np.mean(values)), "min": float(np.min(values)),
                     "max": float(np.max(values)), "n": len(values)} if values
                    else {"mean": None, "min": None, "max": None, "n": 0})
    names = list(rows[0]["rotors"]) if rows else []
    out["rotors"] = {n: {"peak_thrust": max(r["rotors"][n]["peak_thrust"] for r in rows),
                         "mean_fraction_outside": float(np.mean(
                             [r["rotors"][n]["fraction_outside"] for r in rows]))}
                     for n in names}
    return out

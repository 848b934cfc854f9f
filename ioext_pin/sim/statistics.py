"""Statistics of simulation runs and studies (numbers only; no files, no drawing).

- :func:`aggregate`: mean and standard deviation over Monte-Carlo runs of ``|e_i(t)|`` per
  output (NaN-aware: diverged runs drop out after their end);
- :func:`robustness_table`: per case and output, the time averages the paper's figure shows;
- :func:`status_counts`: how the runs of each case ended;
- :func:`force_task_metrics`: how well a force-task run holds its force.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from ioext_pin.sim.montecarlo import RunDigest
from ioext_pin.sim.result import SimResult

__all__ = ["aggregate", "robustness_table", "mismatch_impact", "status_counts",
           "force_task_metrics", "contact_row", "contact_table"]


def aggregate(digests: Sequence[RunDigest]) -> dict[str, np.ndarray]:
    """Mean and std over runs of ``|e(t)|`` (NaN-aware: diverged runs drop out after their end).

    Returns ``{"t", "mean", "std", "count"}`` with ``mean``/``std`` of shape (M, p).
    """
    stack = np.stack([d.abs_error for d in digests])
    count = np.sum(np.isfinite(stack[..., 0]), axis=0)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)      # all-NaN columns after divergence
        mean, std = np.nanmean(stack, axis=0), np.nanstd(stack, axis=0)
    return {"t": digests[0].t, "mean": mean, "std": std, "count": count}


def robustness_table(cases: dict[str, dict[str, np.ndarray]], output_names: Sequence[str]
                     ) -> dict[str, dict[str, dict[str, float]]]:
    """Per case and output: time-average of the mean ``|e|``, of its std, and the mean over
    the last 10 s (units of the output; None when the runs are shorter than 10 s)."""
    out = {}
    for case, agg in cases.items():
        tail = agg["t"] >= agg["t"][-1] - 10.0
        covers = agg["t"][-1] - agg["t"][0] >= 10.0
        out[case] = {name: {"mean": float(np.nanmean(agg["mean"][:, i])),
                            "std": float(np.nanmean(agg["std"][:, i])),
                            "mean_last_10s": float(np.nanmean(agg["mean"][tail, i]))
                            if covers else None}
                     for i, name in enumerate(output_names)}
    return out


def mismatch_impact(table: dict[str, dict[str, dict[str, float]]]
                    ) -> dict[str, dict[str, float]]:
    """Per mismatch case and output: its time-averaged mean ``|e|`` minus the ``"nominal"``
    case's (same seeds, no mismatch, no integral action), units of the output. The paper's
    "inertia mismatch has negligible impact" is ``impact["inertia/no integral"]`` near 0."""
    base = table["nominal"]
    return {case: {name: row["mean"] - base[name]["mean"] for name, row in rows.items()}
            for case, rows in table.items() if case != "nominal"}


def status_counts(digests: dict[str, list[RunDigest]]) -> dict[str, dict[str, int]]:
    """Count of run statuses (``completed`` / ``diverged`` / ``singular``) per case."""
    return {case: {kind: sum(d.status.startswith(kind) for d in ds)
                   for kind in ("completed", "diverged", "singular")}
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

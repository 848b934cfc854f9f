"""What an aerial manipulator's run did with its arm: joint margins, joint torques against their
efforts, the end effector's and the base's tracking errors.

All from a :class:`~ioext_pin.sim.result.SimResult` of :mod:`ioext_pin.sim.manipulator` (or the
wall scenario, :mod:`ioext_pin.sim.arm_wall`) and the platform's joints:

- ``joint_margins``: per joint ``min_t min(q - lower, upper - q)`` (rad or m, the platform
  file's limits; negative = left them);
- ``joint_torque_peak``: per torque joint ``max_t |tau|`` (N m) beside its ``effort``, and
  ``joint_torque_outside``: the share of samples beyond it (the arm's counterpart of the rotors'
  ``fraction_outside``);
- ``ee_position_error`` / ``base_velocity_error``: ``max_t`` of the norm over the ``ee_p*``
  outputs (m) and over ``vx, vy, vz`` (m/s), over the run and after ``settle`` s.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ioext_pin.platforms.manipulator import Manipulator
from ioext_pin.sim.result import SimResult

__all__ = ["arm_metrics"]


def _norm_peak(errors: np.ndarray, late: np.ndarray) -> dict[str, float | None]:
    if errors.shape[1] == 0:
        return {"max": None, "max_after_settle": None}
    norm = np.linalg.norm(errors, axis=1)
    return {"max": float(norm.max()) if len(norm) else None,
            "max_after_settle": float(norm[late].max()) if late.any() else None}


def arm_metrics(result: SimResult, manip: Manipulator, settle: float = 8.0) -> dict[str, Any]:
    """JSON-ready metrics of one run (module docstring); ``settle`` (s) the start of the
    settled window."""
    names = result.state_names
    margins = {}
    for j in manip.joints:
        q = result.x[:, names.index(f"q_{j.alias}")]
        margins[f"q_{j.alias}"] = (float(np.min(np.minimum(q - j.lower, j.upper - q)))
                                   if len(q) else None)
    peaks: dict[str, dict[str, float]] = {}
    for k, j in enumerate(manip.joints):
        if j.actuator != "torque":
            continue
        tau = np.abs(result.u[:, 4 + k])
        peaks[f"tau_{j.alias}"] = {"peak": float(tau.max()) if len(tau) else 0.0,
                                   "effort": j.effort,
                                   "fraction_outside": float(np.mean(tau > j.effort))
                                   if len(tau) else 0.0}
    outputs = result.output_names
    late = result.t >= settle
    ee = [i for i, n in enumerate(outputs) if n in ("ee_px", "ee_py", "ee_pz")]
    vel = [i for i, n in enumerate(outputs) if n in ("vx", "vy", "vz")]
    return {"joint_margins": margins, "joint_torques": peaks, "settle_s": settle,
            "ee_position_error": _norm_peak(result.errors[:, ee], late),
            "base_velocity_error": _norm_peak(result.errors[:, vel], late)}

"""Run status: the first bad sample of a simulation, and why.

The run stops at the first bad sample and the arrays are truncated before it: non-finite values,
``|phi|`` or ``|theta|`` beyond ``limits.max_attitude_deg`` (the RPY chart ends at 90 deg), an
attitude tracking error (wrapped, :func:`~ioext_pin.sim.result.wrap_angle`) beyond
``limits.max_attitude_error_deg``, speed beyond ``limits.max_speed``, the velocity tracking
error ``|v - v_d|`` (norm over ``vx, vy, vz``) beyond ``limits.max_velocity_error`` ->
``"diverged at t = ... s: <reason>"``; the condition number of the decoupling matrix (Γ for
Quad-IO, the internal A for the Quad) beyond ``limits.max_condition`` ->
``"singular at t = ... s: <reason>"``. A block is first tested against whole-block bounds
(cheap); only a block that may break a limit is tested sample by sample. The condition number
comes from the compiled batch kernel (:mod:`ioext_pin.gamma.batch`) on every ``COND_STRIDE``-th
sample, refined to every sample of the stride before the first one beyond the threshold.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from ioext_pin.gamma.batch import BatchKernel
from ioext_pin.sim.controllers import Controller
from ioext_pin.sim.result import ANGLE_OUTPUTS, RecordLayout, wrap_angle
from ioext_pin.sim.scenario import Limits

__all__ = ["StatusChecker", "decoupling_evaluator", "COND_STRIDE"]

COND_STRIDE = 10


@lru_cache(maxsize=16)
def decoupling_evaluator(controller: Controller) -> BatchKernel:
    """The batch evaluator (:func:`ioext_pin.gamma.batch.batch_kernel`) of the matrix the
    controller inverts, ``x -> M`` (plant state in), built once per distinct controller value."""
    from ioext_pin.gamma.batch import batch_kernel

    return batch_kernel(controller.law().decoupling)


def _columns(start: int, indices: list[int]) -> slice | list[int]:
    """Record columns ``start + indices``: a slice (a view, no copy) when contiguous."""
    cols = [start + i for i in indices]
    if cols and cols == list(range(cols[0], cols[0] + len(cols))):
        return slice(cols[0], cols[0] + len(cols))
    return cols


class StatusChecker:
    """Finds the first bad sample of a run, block by block, and records the status (module
    docstring). ``status`` and ``bad`` (index of the first bad sample, or None) hold the
    outcome.

    Parameters
    ----------
    limits : the scenario's limits. times : sample times (s), uniform step.
    evaluator : batch evaluator of the decoupling matrix; ``matrix`` names it.
    layout : the record layout; ``output_names`` the recorded outputs; ``n_state`` the plant's
        state size (columns of ``xs`` beyond it are controller states and parameters).
    """

    def __init__(self, limits: Limits, times: np.ndarray, evaluator: BatchKernel, matrix: str,
                 layout: RecordLayout, output_names: tuple[str, ...], n_state: int) -> None:
        self.limits = limits
        self.evaluator = evaluator
        self.matrix = matrix
        self.times = times
        self.dt = float(times[1] - times[0]) if len(times) > 1 else 0.0
        self.n_state = n_state
        y, yd = layout.slices["y"].start, layout.slices["yd"].start
        angles = [i for i, n in enumerate(output_names) if n in ANGLE_OUTPUTS]
        velocity = [output_names.index(n) for n in ("vx", "vy", "vz")]
        self.angle_y, self.angle_yd = _columns(y, angles), _columns(yd, angles)
        self.velocity_y, self.velocity_yd = _columns(y, velocity), _columns(yd, velocity)
        self.status = "completed"
        self.bad: int | None = None

    def _condition(self, x: np.ndarray) -> np.ndarray:
        """Condition numbers on every ``COND_STRIDE``-th sample, refined to every sample in the
        stretch before the first one beyond the threshold (+inf marks unchecked samples)."""
        cond = np.zeros(len(x))
        coarse = self.evaluator.metric(x[::COND_STRIDE], "cond")
        bad = np.flatnonzero(~(coarse <= self.limits.max_condition))
        if bad.size:
            stop = bad[0] * COND_STRIDE + 1
            start = max(stop - COND_STRIDE, 0)
            cond[start:stop] = self.evaluator.metric(x[start:stop], "cond")
            cond[stop:] = np.inf
        return cond

    def _velocity_error(self, recs: np.ndarray) -> np.ndarray:
        """``|v - v_d|`` (m/s) of the block's samples."""
        e = recs[:, self.velocity_y] - recs[:, self.velocity_yd]
        return np.sqrt(np.einsum("ij,ij->i", e, e))

    def mark(self, index: int, kind: str, reason: str) -> None:
        """Record that sample ``index`` is the first bad one."""
        self.bad = index
        t = self.times[min(index, len(self.times) - 1)]
        self.status = f"{kind} at t = {t:.3f} s: {reason}"

    def _clean(self, xs: np.ndarray, recs: np.ndarray, cond: np.ndarray,
               velocity_error: np.ndarray) -> bool:
        """Whole-block bounds (cheap): True guarantees that no sample breaks a limit.

        ``xs`` are whole rows ``[x, zeta]``: one contiguous sum for finiteness (a
        non-finite ``zeta`` or ``theta`` only sends the block to the exact per-sample tests)."""
        lim = self.limits
        x = xs[:, :self.n_state]
        with np.errstate(invalid="ignore", over="ignore"):
            if not (math.isfinite(float(xs.sum()) + float(recs.sum()))
                    and np.abs(x[:, 6:8]).max() <= math.radians(min(lim.max_attitude_deg, 1e300))
                    and np.einsum("ij,ij->i", x[:, 3:6], x[:, 3:6]).max()
                    <= min(lim.max_speed, 1e150) ** 2
                    and velocity_error.max() <= lim.max_velocity_error
                    and cond.max() <= lim.max_condition):
                return False
            # the wrapped attitude error is at most the raw one
            return (lim.max_attitude_error_deg >= 180.0
                    or np.abs(recs[:, self.angle_y] - recs[:, self.angle_yd]).max()
                    <= math.radians(lim.max_attitude_error_deg))

    def __call__(self, xs: np.ndarray, recs: np.ndarray, offset: int) -> bool:
        """Check a block of samples starting at ``offset``; True when a bad one was found."""
        x = xs[:, :self.n_state]
        cond = self._condition(x)
        with np.errstate(invalid="ignore", over="ignore"):
            velocity_error = self._velocity_error(recs)
        if self._clean(xs, recs, cond, velocity_error):
            return False
        lim = self.limits
        max_att = math.radians(min(lim.max_attitude_deg, 1e300))
        max_speed2 = min(lim.max_speed, 1e150) ** 2
        with np.errstate(invalid="ignore", over="ignore"):
            finite = np.isfinite(x.sum(axis=1) + recs.sum(axis=1))
            speed2 = np.einsum("ij,ij->i", x[:, 3:6], x[:, 3:6])
            tests = [
                (~finite, "diverged", lambda i: "non-finite state"),
                (np.abs(x[:, 7]) > max_att, "diverged",
                 lambda i: f"|theta| = {math.degrees(abs(x[i, 7])):.1f} deg beyond the RPY chart "
                           f"(limits.max_attitude_deg = {lim.max_attitude_deg:g})"),
                (np.abs(x[:, 6]) > max_att, "diverged",
                 lambda i: f"|phi| = {math.degrees(abs(x[i, 6])):.1f} deg > "
                           f"limits.max_attitude_deg = {lim.max_attitude_deg:g}"),
                (speed2 > max_speed2, "diverged",
                 lambda i: f"speed {math.sqrt(speed2[i]):.1f} m/s > limits.max_speed = "
                           f"{lim.max_speed:g}"),
                (velocity_error > lim.max_velocity_error, "diverged",
                 lambda i: f"velocity error {velocity_error[i]:.2f} m/s > "
                           f"limits.max_velocity_error = {lim.max_velocity_error:g}"),
                (~(cond <= lim.max_condition), "singular",
                 lambda i: f"cond({self.matrix}) = {cond[i]:.3g} > limits.max_condition = "
                           f"{lim.max_condition:g}"),
            ]
            if lim.max_attitude_error_deg < 180.0:
                err = wrap_angle(recs[:, self.angle_y] - recs[:, self.angle_yd])
                att_err = np.degrees(np.abs(err).max(axis=1))
                tests.append((att_err > lim.max_attitude_error_deg, "diverged",
                              lambda i: f"attitude error {att_err[i]:.1f} deg > "
                                        f"limits.max_attitude_error_deg = "
                                        f"{lim.max_attitude_error_deg:g}"))
        hits = [(int(np.argmax(mask)), kind, reason) for mask, kind, reason in tests if mask.any()]
        if not hits:
            return False
        i, kind, reason = min(hits, key=lambda item: item[0])
        self.mark(offset + i, kind, reason(i))
        return True

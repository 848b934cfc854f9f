"""Run status: the first bad sample of a simulation, and why.

The run stops at the first bad sample and the arrays are truncated before it: non-finite values,
``|phi|`` or ``|theta|`` beyond ``limits.max_attitude_deg`` (the RPY chart ends at 90 deg), an
attitude tracking error (wrapped) beyond ``limits.max_attitude_error_deg``, speed beyond
``limits.max_speed`` -> ``"diverged at t = ... s: <reason>"``; the condition number of the
decoupling matrix (Γ for Quad-IO, the internal A for the Quad) beyond ``limits.max_condition``
-> ``"singular at t = ... s: <reason>"``. A block is first tested against whole-block bounds
(cheap); only a block that may break a limit is tested sample by sample. The condition number
comes from the compiled batch kernel (:mod:`ioext_pin.gamma.batch`) on every ``COND_STRIDE``-th
sample, refined to every sample before the first one beyond the threshold.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any

import numpy as np

from ioext_pin.sim.controllers import ControlLaw
from ioext_pin.sim.plant import N_STATE
from ioext_pin.sim.scenario import Scenario

__all__ = ["StatusChecker", "decoupling_kernel", "COND_STRIDE"]

COND_STRIDE = 10


@lru_cache(maxsize=4)
def decoupling_kernel(law: ControlLaw) -> Any:
    """The batch kernel of the decoupling matrix the status check conditions (Γ or the internal
    A), built once per control law."""
    from ioext_pin.gamma.batch import batch_kernel

    return batch_kernel(law.decoupling)


class StatusChecker:
    """Finds the first bad sample of a run, block by block, and records the status (see the
    module docstring). ``status`` and ``bad`` (index of the first bad sample, or None) hold the
    outcome."""

    def __init__(self, scenario: Scenario, times: np.ndarray, law: ControlLaw) -> None:
        self.limits = scenario.limits
        self.kernel = decoupling_kernel(law)
        self.matrix = "Gamma" if law.kind == "quad-io" else "internal A"
        self.times = times
        self.status = "completed"
        self.bad: int | None = None

    def _condition(self, x: np.ndarray) -> np.ndarray:
        """Condition numbers on every ``COND_STRIDE``-th sample, refined to every sample in the
        stretch before the first one beyond the threshold (+inf marks unchecked samples)."""
        cond = np.zeros(len(x))
        coarse = self.kernel.metric(x[::COND_STRIDE], "cond")
        bad = np.flatnonzero(~(coarse <= self.limits.max_condition))
        if bad.size:
            stop = bad[0] * COND_STRIDE + 1
            start = max(stop - COND_STRIDE, 0)
            cond[start:stop] = self.kernel.metric(x[start:stop], "cond")
            cond[stop:] = np.inf
        return cond

    def mark(self, index: int, kind: str, reason: str) -> None:
        """Record that sample ``index`` is the first bad one."""
        self.bad = index
        t = self.times[min(index, len(self.times) - 1)]
        self.status = f"{kind} at t = {t:.3f} s: {reason}"

    def _clean(self, xs: np.ndarray, recs: np.ndarray, cond: np.ndarray) -> bool:
        """Whole-block bounds (cheap): True guarantees that no sample breaks a limit.

        ``xs`` are whole rows ``[x, zeta, theta]``: one contiguous sum for finiteness (a
        non-finite ``zeta`` or ``theta`` only sends the block to the exact per-sample tests)."""
        lim = self.limits
        x = xs[:, :N_STATE]
        with np.errstate(invalid="ignore", over="ignore"):
            if not (math.isfinite(float(xs.sum()) + float(recs.sum()))
                    and np.abs(x[:, 6:8]).max() <= math.radians(min(lim.max_attitude_deg, 1e300))
                    and np.einsum("ij,ij->i", x[:, 3:6], x[:, 3:6]).max()
                    <= min(lim.max_speed, 1e150) ** 2
                    and cond.max() <= lim.max_condition):
                return False
            # the wrapped attitude error is at most the raw one
            return (lim.max_attitude_error_deg >= 180.0
                    or np.abs(recs[:, 3:6] - recs[:, 9:12]).max()
                    <= math.radians(lim.max_attitude_error_deg))

    def __call__(self, xs: np.ndarray, recs: np.ndarray, offset: int) -> bool:
        """Check a block of samples starting at ``offset``; True when a bad one was found."""
        x = xs[:, :N_STATE]
        cond = self._condition(x)
        if self._clean(xs, recs, cond):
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
                (~(cond <= lim.max_condition), "singular",
                 lambda i: f"cond({self.matrix}) = {cond[i]:.3g} > limits.max_condition = "
                           f"{lim.max_condition:g}"),
            ]
            if lim.max_attitude_error_deg < 180.0:
                err = np.remainder(recs[:, 3:6] - recs[:, 9:12] + math.pi, 2.0 * math.pi)
                att_err = np.degrees(np.abs(err - math.pi).max(axis=1))   # wrapped to [-pi, pi)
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

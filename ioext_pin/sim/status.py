"""Run status: the one status vocabulary of every command, and the first bad sample of a run.

The vocabulary (:data:`STATUS_KINDS`): every status of a run, a closed-loop check or a stage
starts with one of these words, and every command reports the same fact with the same word and
exit code (:func:`exit_code`: 0 for ``completed``, 1 for every other kind; a singular design is
never bad input)::

    completed                                              the run reached its horizon
    diverged at t = T s: <cause>                           the state left the finite numbers
    stopped by limits.<KEY> at t = T s: <reason>           a scenario limit stopped the run
    infeasible: <rotor> demanded ... for .. % of the run   thrust beyond a rotor's range
    singular at t = T s: cond(<M>) = ... > ... at x = (...)  the decoupling matrix cannot be
                                                           inverted at that state
    undefined: <why>                                       the quantity has no value there

A run stops at the first bad sample and the arrays are truncated before it: non-finite values
-> ``diverged``; ``|phi|`` or ``|theta|`` beyond ``limits.max_attitude_deg`` (the RPY chart ends
at 90 deg), an attitude tracking error (wrapped, :func:`~ioext_pin.sim.result.wrap_angle`)
beyond ``limits.max_attitude_error_deg``, speed beyond ``limits.max_speed``, the velocity
tracking error ``|v - v_d|`` (norm over ``vx, vy, vz``) beyond ``limits.max_velocity_error`` ->
``stopped by limits.<KEY>``; the condition number of the decoupling matrix (Γ for Quad-IO, the
internal A for the Quad) beyond ``limits.max_condition`` -> ``singular``, with the state (a
singular matrix makes the next state non-finite: at the same sample ``singular`` is the cause
and wins). A block is first tested against whole-block bounds (cheap); only a block that may
break a limit is tested sample by sample. The condition number comes from the compiled batch
kernel (:mod:`ioext_pin.gamma.batch`) on every ``COND_STRIDE``-th sample, refined to every
sample of the stride before the first one beyond the threshold.

A run that completed is then judged for feasibility (:func:`feasibility_status`): a rotor whose
demanded thrust (legacy rotors through the mixer, both limits; auxiliary rotors) is outside its
range on more than ``limits.max_thrust_outside_fraction`` of the samples, or beyond it by more
than ``limits.max_thrust_excess`` of the range's width, makes the run ``infeasible`` whatever
``saturation`` says (with saturation the plant clips what a rotor cannot give; the demand that
the controller needed is still out of reach).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any, Protocol

import numpy as np

from ioext_pin.engine.angles import wrap_angle
from ioext_pin.engine.hover_trim import state_text
from ioext_pin.gamma.batch import PendingKernel, start_batch_kernel
from ioext_pin.sim.controllers import Controller
from ioext_pin.sim.result import ANGLE_OUTPUTS, RecordLayout
from ioext_pin.sim.scenario import Limits

__all__ = ["StatusChecker", "start_decoupling_evaluator", "COND_STRIDE", "STATUS_KINDS",
           "COMPLETED", "DIVERGED", "STOPPED", "INFEASIBLE", "SINGULAR", "UNDEFINED", "status_kind",
           "exit_code", "failed", "MatrixMetric", "feasibility_status", "stopped_by", "singular_at"]

COND_STRIDE = 10


class MatrixMetric(Protocol):
    """What :class:`StatusChecker` reads the decoupling matrix through: ``metric(X, "cond")``
    (N,) at the states ``X`` (N, n); :class:`~ioext_pin.gamma.batch.BatchKernel` is one."""

    def metric(self, X: np.ndarray, name: str) -> np.ndarray: ...

COMPLETED = "completed"
DIVERGED = "diverged"
STOPPED = "stopped"
INFEASIBLE = "infeasible"
SINGULAR = "singular"
UNDEFINED = "undefined"
#: the first word of every status, in the order a summary lists them
STATUS_KINDS = (COMPLETED, DIVERGED, STOPPED, INFEASIBLE, SINGULAR, UNDEFINED)


def status_kind(status: str) -> str:
    """The vocabulary word (:data:`STATUS_KINDS`) a status starts with; ``ValueError`` for a
    status outside the vocabulary (a bug: every status is built by this module's helpers)."""
    word = status.split(None, 1)[0].rstrip(":") if status.strip() else ""
    if word not in STATUS_KINDS:
        raise ValueError(f"status outside the vocabulary {STATUS_KINDS}: {status!r}")
    return word


def failed(status: str) -> bool:
    """True for every status but ``completed``."""
    return status_kind(status) != COMPLETED


def exit_code(statuses: Iterable[str]) -> int:
    """The command's exit code for these statuses: 0 when all completed, else 1 (a failed run or
    a negative verdict; a singular design is never exit 2 or 3)."""
    return 1 if any(failed(s) for s in statuses) else 0


def stopped_by(key: str, t: float, reason: str) -> str:
    """``stopped by limits.<key> at t = ... s: <reason>``."""
    return f"{STOPPED} by limits.{key} at t = {t:.3f} s: {reason}"


def singular_at(matrix: str, cond: float, threshold: float, x: np.ndarray,
                names: Sequence[str], t: float | None = None) -> str:
    """``singular [at t = ... s]: cond(<matrix>) = ... > ... at x = (...)``; ``undefined
    [at t = ... s]: ...`` when the condition number is NaN (a non-finite entry at a finite
    state)."""
    when = "" if t is None else f" at t = {t:.3f} s"
    if math.isnan(cond):
        return (f"{UNDEFINED}{when}: {matrix} has non-finite entries at x = "
                f"{state_text(x, names)}")
    return (f"{SINGULAR}{when}: cond({matrix}) = {cond:.3g} > limits.max_condition = "
            f"{threshold:g} at x = {state_text(x, names)}")


def feasibility_status(actuators: Sequence[dict[str, Any]], limits: Limits, *,
                       kind: str = "rotor", unit: str = "N") -> str | None:
    """``infeasible: ...`` naming every rotor whose demanded thrust left its range beyond the
    tolerance (module docstring), or None when each stays within it. ``actuators``: the rows of
    :func:`~ioext_pin.sim.result.actuator_usage` (``excess`` and ``fraction_outside``);
    ``kind``, ``unit``: what they are (default ``"rotor"``, ``"N"``; an arm's joints:
    ``"joint"``, ``"N m"``), unless a row says (its own ``kind`` and ``unit``)."""
    bad = []
    for a in actuators:
        lo, hi = a["range"]
        what, per = a.get("kind", kind), a.get("unit", unit)
        relative = a["excess"] / max(hi - lo, 1e-300)
        if (a["fraction_outside"] > limits.max_thrust_outside_fraction
                or relative > limits.max_thrust_excess):
            bad.append(f"{what} {a['name']} demanded {a['min_thrust']:.3g}.."
                       f"{a['max_thrust']:.3g} {per} against [{lo:g}, {hi:g}] {per}, outside "
                       f"for {100 * a['fraction_outside']:.1f} % of the run, by up to "
                       f"{a['excess']:.3g} {per} ({100 * relative:.0f} % of the range)")
    if not bad:
        return None
    return (f"{INFEASIBLE}: " + "; ".join(bad) + f" (tolerance: limits.max_thrust_outside_"
            f"fraction = {limits.max_thrust_outside_fraction:g} of the run, limits.max_thrust_"
            f"excess = {limits.max_thrust_excess:g} of the range)")


def start_decoupling_evaluator(controller: Controller) -> PendingKernel:
    """The batch evaluator (:func:`ioext_pin.gamma.batch.start_batch_kernel`) of the matrix the
    controller inverts, ``x -> M`` (plant state in), started: its compiler (when the cache lacks
    it) runs while the caller compiles the rest; ``finish()`` returns it. Not announced: the
    simulator announces it with its folds."""
    return start_batch_kernel(controller.law().decoupling, announce=False)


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
    layout : the record layout; ``output_names`` the recorded outputs; ``state_names`` the
        plant's states (columns of ``xs`` beyond them are controller states and parameters).
    """

    def __init__(self, limits: Limits, times: np.ndarray, evaluator: MatrixMetric, matrix: str,
                 layout: RecordLayout, output_names: tuple[str, ...],
                 state_names: tuple[str, ...]) -> None:
        self.limits = limits
        self.evaluator = evaluator
        self.matrix = matrix
        self.times = times
        self.dt = float(times[1] - times[0]) if len(times) > 1 else 0.0
        self.state_names = state_names
        self.n_state = len(state_names)
        y, yd = layout.slices["y"].start, layout.slices["yd"].start
        angles = [i for i, n in enumerate(output_names) if n in ANGLE_OUTPUTS]
        velocity = [output_names.index(n) for n in ("vx", "vy", "vz")]
        self.angle_y, self.angle_yd = _columns(y, angles), _columns(yd, angles)
        self.velocity_y, self.velocity_yd = _columns(y, velocity), _columns(yd, velocity)
        self.status = COMPLETED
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

    def time(self, index: int) -> float:
        """The time (s) of sample ``index`` (the last sample time beyond the end)."""
        return float(self.times[min(index, len(self.times) - 1)])

    def mark(self, index: int, status: str) -> None:
        """Record that sample ``index`` is the first bad one, with its ``status``."""
        self.bad = index
        self.status = status

    def mark_diverged(self, index: int, cause: str) -> None:
        """Record ``diverged at t = ... s: <cause>`` at sample ``index``."""
        self.mark(index, f"{DIVERGED} at t = {self.time(index):.3f} s: {cause}")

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
        at = lambda i: self.time(offset + i)  # noqa: E731
        with np.errstate(invalid="ignore", over="ignore"):
            finite_state = np.isfinite(x.sum(axis=1))
            finite = finite_state & np.isfinite(recs.sum(axis=1))
            speed2 = np.einsum("ij,ij->i", x[:, 3:6], x[:, 3:6])
            # at one sample, the first test that fires names the cause: the chart's end is why
            # Γ is singular there, a matrix beyond the threshold at a finite state why the
            # commands (and the next state) are not finite
            tests: list[tuple[np.ndarray, Callable[[int], str]]] = [
                (np.abs(x[:, 7]) > max_att,
                 lambda i: stopped_by("max_attitude_deg", at(i),
                                      f"|theta| = {math.degrees(abs(x[i, 7])):.1f} deg beyond "
                                      f"the RPY chart (limits.max_attitude_deg = "
                                      f"{lim.max_attitude_deg:g})")),
                (~(cond <= lim.max_condition) & finite_state,
                 lambda i: singular_at(self.matrix, cond[i], lim.max_condition, x[i],
                                       self.state_names, at(i))),
                (~finite, lambda i: f"{DIVERGED} at t = {at(i):.3f} s: non-finite state"),
                (np.abs(x[:, 6]) > max_att,
                 lambda i: stopped_by("max_attitude_deg", at(i),
                                      f"|phi| = {math.degrees(abs(x[i, 6])):.1f} deg > "
                                      f"{lim.max_attitude_deg:g}")),
                (speed2 > max_speed2,
                 lambda i: stopped_by("max_speed", at(i),
                                      f"speed {math.sqrt(speed2[i]):.1f} m/s > "
                                      f"{lim.max_speed:g}")),
                (velocity_error > lim.max_velocity_error,
                 lambda i: stopped_by("max_velocity_error", at(i),
                                      f"velocity error {velocity_error[i]:.2f} m/s > "
                                      f"{lim.max_velocity_error:g}")),
            ]
            if lim.max_attitude_error_deg < 180.0:
                err = wrap_angle(recs[:, self.angle_y] - recs[:, self.angle_yd])
                att_err = np.degrees(np.abs(err).max(axis=1))
                tests.append((att_err > lim.max_attitude_error_deg,
                              lambda i: stopped_by("max_attitude_error_deg", at(i),
                                                   f"attitude error {att_err[i]:.1f} deg > "
                                                   f"{lim.max_attitude_error_deg:g}")))
        hits = [(int(np.argmax(mask)), status) for mask, status in tests if mask.any()]
        if not hits:
            return False
        i, status = min(hits, key=lambda item: item[0])
        self.mark(offset + i, status(i))
        return True

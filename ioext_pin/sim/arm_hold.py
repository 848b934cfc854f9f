"""Issue 26 scenario (a): the base flies the paper's Lissajous velocity while the end effector
holds its world position, with the amplitude scaled to what the arm can absorb.

While the point the flight controller regulates (the base origin, or the CoM with
``internal_velocity = "com"``) flies ``v_d = [-A w sin(w t), A w cos(2 w t), 0]`` from rest at
its path, its displacement is ``d(t) = A [cos(w t) - 1, sin(2 w t) / 2, 0]`` (m, world). The end
effector holds its world position along the axes it is an output of (``ee_px, ee_py, ee_pz``);
the other axes and every joint-angle output keep their values. So the arm must put its end
effector at ``r(q) = r(q_home) - d(t)`` relative to the regulated point, held axes only, with
the base level at the reference yaw (the Lissajous' accelerations, ``A w^2 <= 0.06 A`` m/s^2 at
the paper's ``w``, tilt the base by ``< 0.4 A`` degrees; not modelled here, the run shows them).

:func:`absorbable_amplitude` finds the largest ``A`` for which that inverse kinematics has a
solution inside the platform file's joint limits over one period ``2 pi / w`` (or the run, if
shorter): Newton continuation along the path (least squares, so a redundant arm takes the
minimum-norm correction), bisection on ``A``. :func:`hold_scenario` turns a scenario with
``[arm] reach_fraction = f`` (in (0, 1]) into the flown one: amplitude ``f`` times that
largest one (the documented parameter; the bundled ``arm_hold`` scenario flies 0.8), the base
started on its path (``initial.velocity = v_d(0)``), ``follow_base = false``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from ioext_pin.errors import ConfigError
from ioext_pin.platforms.manipulator import Manipulator
from ioext_pin.sim.reference import LissajousReference
from ioext_pin.sim.scenario import Scenario

__all__ = ["HoldReach", "ArmKinematics", "absorbable_amplitude", "hold_scenario",
           "inverse_kinematics", "lissajous_displacement"]

#: path samples per period in the continuation, Newton iterations per sample, residual (m)
_SAMPLES, _ITERATIONS, _TOLERANCE = 400, 30, 1e-11
#: bisection steps on the amplitude and the amplitude searched up to (m)
_BISECTIONS, _A_MAX = 30, 2.0


@dataclass(frozen=True)
class HoldReach:
    """What the arm can absorb: ``amplitude_max`` (m) the largest Lissajous amplitude, ``limit``
    what stops a larger one (``q_j2 = 0.3 (its lower limit) at t = ... s``), ``amplitude`` (m)
    the one flown, ``fraction`` the scenario's ``reach_fraction``, ``held`` the end-effector
    axes held, ``free_joints`` the joints that move for it."""

    amplitude_max: float
    limit: str
    amplitude: float
    fraction: float
    held: tuple[str, ...]
    free_joints: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def lissajous_displacement(amplitude: float, frequency: float, t: np.ndarray) -> np.ndarray:
    """``(len(t), 3)`` displacement ``int_0^t v_d`` (m, world) of the Lissajous of
    :class:`~ioext_pin.sim.reference.LissajousReference`."""
    wt = frequency * np.asarray(t, float)
    return amplitude * np.c_[np.cos(wt) - 1.0, 0.5 * np.sin(2.0 * wt), np.zeros_like(wt)]


class ArmKinematics:
    """``r(q)`` (m): the end effector relative to the regulated point along the world axes
    ``held`` (indices of x, y, z), the base level at yaw ``psi`` (rad), as a function of the
    angles of the joints ``free`` (indices into ``manip.joints``; the others at home)."""

    def __init__(self, manip: Manipulator, held: tuple[int, ...], free: tuple[int, ...],
                 psi: float) -> None:
        self.manip, self.held, self.free = manip, held, free
        self.model = manip.model
        self.data = self.model.createData()
        self.fid = self.model.getFrameId(manip.end_effector)
        self.R = pin.rpy.rpyToMatrix(np.array([0.0, 0.0, psi]))
        self.q = np.array([j.home for j in manip.joints])
        # read once (r is called ~10^5 times by the continuation): the rows of R held, the
        # configuration at home with the base at the origin, level, and the free joints' slots
        self._rows = self.R[list(held)]
        self._home = np.concatenate([np.zeros(6), [1.0], self.q])
        self._slots = 7 + np.array(free, dtype=int)
        self._com = manip.internal_velocity == "com"

    def r(self, q_free: np.ndarray) -> np.ndarray:
        qp = self._home.copy()
        qp[self._slots] = q_free
        pin.framesForwardKinematics(self.model, self.data, qp)
        rel = self.data.oMf[self.fid].translation.copy()
        if self._com:
            rel -= pin.centerOfMass(self.model, self.data, qp)
        return self._rows.dot(rel)

    def jacobian(self, q_free: np.ndarray, h: float = 1e-7) -> np.ndarray:
        cols = []
        for k in range(len(q_free)):
            e = np.zeros(len(q_free))
            e[k] = h
            cols.append((self.r(q_free + e) - self.r(q_free - e)) / (2 * h))
        return np.array(cols).T


def inverse_kinematics(kin: ArmKinematics, goal: np.ndarray, q: np.ndarray) -> np.ndarray | None:
    """The free joints' angles with ``kin.r(q) = goal`` by Newton from ``q`` (least squares),
    or None when it does not converge."""
    for _ in range(_ITERATIONS):
        res = kin.r(q) - goal
        if np.max(np.abs(res)) < _TOLERANCE:
            return q
        q = q - np.linalg.lstsq(kin.jacobian(q), res, rcond=None)[0]
    return None


def _follow(kin: ArmKinematics, target: np.ndarray, lower: np.ndarray,
            upper: np.ndarray, times: np.ndarray) -> tuple[bool, str]:
    """Newton continuation of ``r(q) = target[k]`` along the samples; ``(True, "")`` when
    every sample is solved inside the limits, else ``(False, what failed)``."""
    q: np.ndarray | None = kin.q[list(kin.free)].copy()
    for k, goal in enumerate(target):
        assert q is not None
        q = inverse_kinematics(kin, goal, q)
        if q is None:
            return False, f"no inverse kinematics at t = {times[k]:.3g} s (out of reach)"
        outside = [(i, q[i]) for i in range(len(q)) if not lower[i] <= q[i] <= upper[i]]
        if outside:
            i, value = outside[0]
            joint = kin.manip.joints[kin.free[i]]
            side = "lower" if value < lower[i] else "upper"
            bound = lower[i] if side == "lower" else upper[i]
            return False, (f"q_{joint.alias} reaches its {side} limit {bound:.4g} at "
                           f"t = {times[k]:.3g} s")
    return True, ""


def absorbable_amplitude(manip: Manipulator, outputs: tuple[str, ...], frequency: float,
                         duration: float, yaw: float = 0.0) -> tuple[float, str]:
    """``(A_max, limit)``: the largest Lissajous amplitude (m) whose displacement the arm absorbs
    with the end effector held along its ``ee_p*`` outputs and the ``q_*`` outputs at home
    (module docstring), and what stops a larger one. :class:`ConfigError` when no
    end-effector position is an output or fewer joints are free than axes are held."""
    held = tuple("xyz".index(n[-1]) for n in outputs if n in ("ee_px", "ee_py", "ee_pz"))
    if not held:
        raise ConfigError("arm.reach_fraction: the end effector holds its position along its "
                          "ee_px / ee_py / ee_pz outputs, and this platform has none")
    fixed = {n[2:] for n in outputs if n.startswith("q_")}
    free = tuple(k for k, j in enumerate(manip.joints) if j.alias not in fixed)
    if len(free) < len(held):
        raise ConfigError(f"arm.reach_fraction: {len(held)} end-effector axes held by "
                          f"{len(free)} free joints")
    kin = ArmKinematics(manip, held, free, yaw)
    lower = np.array([manip.joints[k].lower for k in free])
    upper = np.array([manip.joints[k].upper for k in free])
    span = min(duration, 2.0 * math.pi / frequency)
    times = np.linspace(0.0, span, _SAMPLES + 1)
    r0 = kin.r(kin.q[list(free)])

    def feasible(a: float) -> tuple[bool, str]:
        d = lissajous_displacement(a, frequency, times)
        return _follow(kin, r0 - d[:, list(held)], lower, upper, times)

    ok, limit = feasible(_A_MAX)
    if ok:
        return _A_MAX, f"none up to {_A_MAX:g} m"
    lo, hi = 0.0, _A_MAX
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        ok, why = feasible(mid)
        if ok:
            lo = mid
        else:
            hi, limit = mid, why
    return lo, limit


def hold_scenario(scenario: Scenario, manip: Manipulator,
                  outputs: tuple[str, ...]) -> tuple[Scenario, HoldReach]:
    """The flown scenario (a) of ``scenario`` (``[arm] reach_fraction`` > 0, module docstring)
    and the reach behind it; :class:`ConfigError` unless the reference is a Lissajous."""
    fraction = scenario.arm.reach_fraction
    ref = scenario.reference
    if not isinstance(ref, LissajousReference):
        raise ConfigError(f"arm.reach_fraction scales a lissajous reference, not "
                          f"reference.kind = '{ref.kind}'")
    a_max, limit = absorbable_amplitude(manip, outputs, ref.frequency, scenario.duration,
                                        ref.yaw)
    amplitude = fraction * a_max
    flown = dataclasses.replace(
        scenario, reference=dataclasses.replace(ref, amplitude=amplitude),
        initial=dataclasses.replace(scenario.initial,
                                    velocity=(0.0, amplitude * ref.frequency, 0.0)),
        arm=dataclasses.replace(scenario.arm, follow_base=False))
    held = tuple(n for n in outputs if n in ("ee_px", "ee_py", "ee_pz"))
    fixed = {n[2:] for n in outputs if n.startswith("q_")}
    free = tuple(f"q_{j.alias}" for j in manip.joints if j.alias not in fixed)
    return flown, HoldReach(a_max, limit, amplitude, fraction, held, free)

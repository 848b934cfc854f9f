"""What an aerial manipulator is asked to do: the scenario's base velocity plus the arm's motion.

The primary outputs ``vx, vy, vz, psi`` take the scenario's ``[reference]`` (a kind that depends
on time alone: ``lissajous``, ``line``) exactly as for a rigid platform. The auxiliary outputs
(:func:`ioext_pin.platforms.manipulator.output_vocabulary`) start at their values in the initial
state and then:

- ``ee_px, ee_py, ee_pz``: ``p_d(t) = p_0 + F(t) + line s(t)`` with ``F(t) = int_0^t v_d``
  the base's desired displacement when ``[arm] follow_base`` (the arm carried along by the base;
  off: the end effector holds its world position while the base flies, issue 26 scenario (a),
  within the arm's reach), and ``s`` the minimum-snap profile ``35 tau^4 - 84 tau^5 + 70 tau^6 -
  20 tau^7`` of ``tau = (t - line_start) / line_duration`` clipped to [0, 1] (rest to rest,
  three continuous derivatives): the end effector moves by ``line`` (m, world) along a
  straight segment;
- ``ee_vx, ee_vy, ee_vz``: the derivative of the same path;
- the angles (``phi``, ``theta``, ``ee_phi`` ...) and joint angles ``q_ALIAS``: held.

``F`` is integrated with Simpson's rule at each control step (exact for the Lissajous'
sinusoids to ``O(dt^4)``); the derivatives of ``v_d`` are the reference kind's own (CasADi AD).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from ioext_pin.errors import ConfigError
from ioext_pin.sim.reference import Reference, ReferenceContext

__all__ = ["ArmMotion", "ArmReference", "ArmWallTask", "snap_profile"]

#: Minimum-snap rest-to-rest profile ``s(tau)``, coefficients of tau^0..tau^7.
_SNAP = np.polynomial.Polynomial([0, 0, 0, 0, 35, -84, 70, -20])


@lru_cache(maxsize=None)
def _snap_derivative(k: int) -> np.polynomial.Polynomial:
    """``s^(k)`` of :data:`_SNAP` (built once per order: the stepped loop evaluates it every
    step)."""
    return _SNAP.deriv(k)


@dataclass(frozen=True)
class ArmMotion:
    """The arm's motion for an aerial manipulator: ``line`` (m, world) the end effector's
    straight move, from ``line_start`` (s) over ``line_duration`` (s, > 0); ``follow_base``:
    the end effector's reference moves with the base's desired path (else it holds its world
    position); ``reach_fraction`` in (0, 1]: scenario (a), the Lissajous scaled to this share of
    the largest amplitude the arm absorbs with the end effector held
    (:func:`ioext_pin.sim.arm_hold.hold_scenario`; 0: the amplitude as given)."""

    line: tuple[float, float, float] = (0.0, 0.0, 0.0)
    line_start: float = 2.0
    line_duration: float = 4.0
    follow_base: bool = True
    reach_fraction: float = 0.0

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (*self.line, self.line_start)):
            raise ConfigError(f"arm.line and arm.line_start must be finite, got {self.line}, "
                              f"{self.line_start}")
        if not 0.0 <= self.reach_fraction <= 1.0:
            raise ConfigError(f"arm.reach_fraction must be in [0, 1] (0: off), got "
                              f"{self.reach_fraction}")
        if not (math.isfinite(self.line_duration) and self.line_duration > 0.0):
            raise ConfigError(f"arm.line_duration must be a finite number > 0 s, got "
                              f"{self.line_duration}")


@dataclass(frozen=True)
class ArmWallTask:
    """Issue 26 scenario (b), the ``[arm_wall]`` table (:mod:`ioext_pin.sim.arm_wall`): the end
    effector pushes the scenario's ``[wall]`` with ``force`` (N, > 0 makes a run this task; 0:
    off). It approaches from ``approach_start`` (s) over ``approach_duration`` (s, minimum-snap)
    to the depth ``(force / stiffness)^(2/3)`` beyond the wall (Hunt-Crossley's static
    penetration for that force). Quad-IO adds to that reference the integral of ``force_gain``
    (m/(N s), >= 0; 0: the depth alone) times the force error once the approach is done; the
    plain vehicle's arm is its joint PD, ``joint_stiffness`` (N m/rad) and ``joint_damping`` (N m
    s/rad) with gravity compensation, aimed so that it presses with ``force`` when the base
    stays where it started."""

    force: float = 0.0
    approach_start: float = 0.5
    approach_duration: float = 2.0
    force_gain: float = 1.0e-3
    joint_stiffness: float = 20.0
    joint_damping: float = 1.0

    def __post_init__(self) -> None:
        for key in ("force", "approach_start", "force_gain"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"arm_wall.{key} must be a finite number >= 0, got {value}")
        for key in ("approach_duration", "joint_stiffness", "joint_damping"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"arm_wall.{key} must be a finite number > 0, got {value}")


def snap_profile(t: float, start: float, duration: float, order: int) -> np.ndarray:
    """``[s, s', ..., s^(order)]`` (1/s^k) of the minimum-snap profile at time ``t`` (s)."""
    return snap_profiles(np.array([t], float), start, duration, order)[0]


def snap_profiles(t: np.ndarray, start: float, duration: float, order: int) -> np.ndarray:
    """(N, order + 1) :func:`snap_profile` at each of the times ``t`` (s)."""
    tau = (np.asarray(t, float) - start) / duration
    inside = np.clip(tau, 0.0, 1.0)
    out = np.stack([_snap_derivative(k)(inside) / duration ** k if k else _SNAP(inside)
                    for k in range(order + 1)], axis=1)
    out[tau <= 0.0] = 0.0
    out[tau >= 1.0] = np.r_[1.0, np.zeros(order)]
    return out


#: times evaluated by one mapped call of a reference function (:func:`_evaluate_at`)
_CHUNK = 4096


def _densified(fn: ca.Function) -> ca.Function:
    """``fn`` (of the time alone) with a dense output: a buffer writes the nonzeros only."""
    s = ca.SX.sym("t")
    return ca.Function(fn.name(), [s], [ca.densify(fn(s))])


def _evaluate_at(fn: ca.Function, t: np.ndarray) -> np.ndarray:
    """(N, rows, cols) the matrix ``fn(t)`` at each of the times ``t``: one mapped evaluation
    per :data:`_CHUNK` times on NumPy memory (``Function.buffer``, no ``DM`` conversion; the
    output densified: the buffer writes nonzeros only)."""
    t = np.asarray(t, float).ravel()
    rows, cols = fn.size1_out(0), fn.size2_out(0)
    size = min(_CHUNK, max(t.size, 1))
    buffer, trigger = _densified(fn).map(size).buffer()
    out = np.empty((t.size, cols, rows))
    chunk_in, chunk_out = np.empty(size), np.empty((size, cols, rows))
    for start in range(0, t.size, size):
        m = min(size, t.size - start)
        chunk_in[:m] = t[start:start + m]
        chunk_in[m:] = t[start + m - 1]
        buffer.set_arg(0, chunk_in.data)  # type: ignore[call-arg]  # the binding takes the size
        buffer.set_res(0, chunk_out.data)  # type: ignore[call-arg]  # the binding takes the size
        trigger()
        out[start:start + m] = chunk_out[:m]
    return out.transpose(0, 2, 1)


class _AtTime:
    """``fn(t)`` (dense, rows x cols) of a function of time alone, one time per call on NumPy
    memory (``Function.buffer``: no ``DM`` conversion, a hundredth of ``fn(t)``'s call cost;
    the stepped loop calls it every step); each result a fresh array."""

    def __init__(self, fn: ca.Function) -> None:
        self._buffer, self._trigger = _densified(fn).buffer()
        self._t = np.zeros(1)
        self._out = np.zeros((fn.size2_out(0), fn.size1_out(0)))     # column-major
        self._buffer.set_arg(0, self._t.data)  # type: ignore[call-arg]  # the binding takes the size
        self._buffer.set_res(0, self._out.data)  # type: ignore[call-arg]  # the binding takes the size

    def __call__(self, t: float) -> np.ndarray:
        self._t[0] = t
        self._trigger()
        return self._out.T.copy()


class ArmReference:
    """Desired output slots ``yd_i^(0..r_i)`` (output-major) of an aerial manipulator (module
    docstring). ``outputs``, ``rho``: the problem's output names and relative degrees;
    ``y0``: the outputs at ``t = 0`` (the auxiliary ones are the start of their references)."""

    def __init__(self, reference: Reference, arm: ArmMotion, outputs: tuple[str, ...],
                 rho: tuple[int, ...], y0: np.ndarray) -> None:
        if not reference.depends_on_time_only:
            raise ConfigError(f"reference.kind = '{reference.kind}': an aerial manipulator "
                              "flies a reference of time alone (lissajous, line)")
        self.outputs, self.rho, self.arm = outputs, rho, arm
        self.y0 = np.asarray(y0, float)
        self.order = max(rho) + 1
        t = ca.SX.sym("t")
        degrees = (self.order,) * 3
        ctx = ReferenceContext(t=t, x=ca.SX(0, 1), contact_force=ca.SX.zeros(3),
                               states=ca.SX(0, 1), degrees=degrees, index={}, mass=0.0,
                               tip=None, wall=None, model_derivatives=ca.SX.zeros(6),
                               thrust_gain=0.0)
        slots, _ = reference.velocity_slots(ctx)
        yaw = reference.yaw_slots(t, self.order)
        self._velocity = ca.Function("v_d", [t], [ca.horzcat(*[ca.vertcat(*s) for s in slots])])
        self._yaw = ca.Function("psi_d", [t], [ca.vertcat(*yaw)])
        self._velocity_at, self._yaw_at = _AtTime(self._velocity), _AtTime(self._yaw)
        self.displacement = np.zeros(3)
        self.t = 0.0

    def velocity(self, t: float) -> np.ndarray:
        """(order + 1, 3) ``v_d^(k)`` of the base (m/s^(k+1), world)."""
        return self._velocity_at(t)

    def _velocities(self, t: np.ndarray) -> np.ndarray:
        """(N, order + 1, 3) :meth:`velocity` at each of the times ``t``."""
        return _evaluate_at(self._velocity, t)

    def advance(self, dt: float) -> None:
        """Integrate the base's desired displacement ``F`` over ``[t, t + dt]`` (Simpson)."""
        t = self.t
        v = [self.velocity(s)[0] for s in (t, t + dt / 2, t + dt)]
        self.displacement = self.displacement + dt / 6 * (v[0] + 4 * v[1] + v[2])
        self.t = t + dt

    def slots(self) -> np.ndarray:
        """The desired slots at the current time :attr:`t`."""
        yaw = self._yaw_at(self.t).ravel()
        return self._rows(np.array([self.t]), self.velocity(self.t)[None], yaw[None],
                          self.displacement[None])[0]

    def table(self, steps: int, dt: float) -> np.ndarray:
        """(steps + 1, slots) the desired slots at ``t_k = t + k dt`` (s), ``k = 0..steps``:
        what :meth:`slots` gives after ``k`` calls of ``advance(dt)`` (to rounding: the times
        are ``t + k dt``, not sums), all at once; the state is left unchanged."""
        t = self.t + dt * np.arange(steps + 1)
        vel = self._velocities(np.r_[t, t[:-1] + dt / 2])
        v0 = vel[:steps + 1, 0]
        increments = dt / 6 * (v0[:-1] + 4 * vel[steps + 1:, 0] + v0[1:])
        displacement = self.displacement + np.vstack([np.zeros((1, 3)),
                                                      np.cumsum(increments, axis=0)])
        return self._rows(t, vel[:steps + 1], _evaluate_at(self._yaw, t)[:, :, 0], displacement)

    def _rows(self, t: np.ndarray, vel: np.ndarray, yaw: np.ndarray,
              displacement: np.ndarray) -> np.ndarray:
        """(N, slots) the desired slots at the times ``t`` (s) from the base's ``v_d^(k)``
        (N, order + 1, 3), yaw ``psi_d^(k)`` (N, order + 1) and desired displacement (N, 3)
        there."""
        arm = self.arm
        follow = 1.0 if arm.follow_base else 0.0
        s = snap_profiles(t, arm.line_start, arm.line_duration, self.order)
        zeros = np.zeros((t.size, max(self.rho)))
        out: list[np.ndarray] = []
        for name, r, y0 in zip(self.outputs, self.rho, self.y0):
            if name in ("vx", "vy", "vz"):
                block = vel[:, :r + 1, "xyz".index(name[-1])]
            elif name == "psi":
                block = yaw[:, :r + 1]
            elif name.startswith(("ee_p", "ee_v")) and name[-1] in "xyz":
                a = "xyz".index(name[-1])
                # the position path and its derivatives, orders 0..r+1
                path = (np.column_stack([displacement[:, a], vel[:, :r + 1, a]]) * follow
                        + arm.line[a] * s[:, :r + 2])
                block = (path[:, :r + 1] + np.r_[y0, np.zeros(r)] if name.startswith("ee_p")
                         else path[:, 1:r + 2])
            else:
                block = np.column_stack([np.full(t.size, y0), zeros[:, :r]])
            out.append(block)
        return np.hstack(out)

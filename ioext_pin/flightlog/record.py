"""The neutral in-memory flight record: one time base, the tool's frames, SI units.

Frames: world ENU (z up), body FLU (z along the collective thrust), RPY ``R = Rz(psi) Ry(theta)
Rx(phi)`` (see :mod:`ioext_pin.flightlog.frames` for the exact conversion to PX4's NED / FRD).
Optional channels are ``None`` when the source does not have them.

Reference slots (``internal_reference``) follow the engine's layout: ``[vx^(0..3), vy^(0..3),
vz^(0..3), psi^(0..2)]`` (15 entries): what the certified internal controller received.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ioext_pin.errors import ConfigError

if TYPE_CHECKING:
    from ioext_pin.platforms.model import Platform
    from ioext_pin.sim.result import SimResult

__all__ = ["FlightRecord", "REFERENCE_SLOTS", "thrust_full_scales"]

REFERENCE_SLOTS = 15
_OPTIONAL = ("torque", "thrust_rate", "thrust_acceleration", "velocity_setpoint", "yaw_setpoint",
             "yawspeed_setpoint", "internal_reference", "motor_thrust", "aux_thrust", "landed")
_WIDTH = {"position": 3, "velocity": 3, "rpy": 3, "body_rates": 3, "thrust": 0, "torque": 3,
          "thrust_rate": 0, "thrust_acceleration": 0, "velocity_setpoint": 3, "yaw_setpoint": 0,
          "yawspeed_setpoint": 0, "internal_reference": REFERENCE_SLOTS, "motor_thrust": -1,
          "aux_thrust": 2, "landed": 0}


@dataclass(frozen=True)
class FlightRecord:
    """A flight as time series (tool frames, SI).

    Attributes
    ----------
    t : (N,) increasing times (s).
    position, velocity : (N, 3) world ENU (m, m/s).
    rpy : (N, 3) roll, pitch, yaw (rad).
    body_rates : (N, 3) body angular velocity, FLU (rad/s).
    thrust : (N,) collective thrust set-point ``f3`` along body +z (N).
    torque : (N, 3) torque set-point, body FLU (N m).
    thrust_rate, thrust_acceleration : (N,) ``df3`` (N/s) and ``d2f3`` (N/s^2, the internal
        controller's first output).
    velocity_setpoint : (N, 3) desired velocity, world ENU (m/s) (PX4 ``trajectory_setpoint``).
    yaw_setpoint, yawspeed_setpoint : (N,) desired yaw (rad) and yaw rate (rad/s).
    internal_reference : (N, 15) reference slots the internal controller received.
    motor_thrust : (N, k) thrust of each legacy rotor (N).
    aux_thrust : (N, 2) auxiliary rotor thrusts (N) (zeros: no auxiliary rotors).
    landed : (N,) True on the ground.
    thrust_full_scale : collective thrust of a PX4 normalised set-point of 1 (N).
    torque_full_scale : (3,) torque of a normalised torque set-point of 1, per body axis (N m).
    motor_thrust_max : (k,) thrust of an ``actuator_motors`` control of 1 (N), or None.
    source : where the record comes from (file, run).
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    rpy: np.ndarray
    body_rates: np.ndarray
    thrust: np.ndarray
    thrust_full_scale: float
    torque_full_scale: np.ndarray
    torque: np.ndarray | None = None
    thrust_rate: np.ndarray | None = None
    thrust_acceleration: np.ndarray | None = None
    velocity_setpoint: np.ndarray | None = None
    yaw_setpoint: np.ndarray | None = None
    yawspeed_setpoint: np.ndarray | None = None
    internal_reference: np.ndarray | None = None
    motor_thrust: np.ndarray | None = None
    aux_thrust: np.ndarray | None = None
    landed: np.ndarray | None = None
    motor_thrust_max: np.ndarray | None = None
    source: str = "<code>"

    def __post_init__(self) -> None:
        t = np.asarray(self.t, float)
        if t.ndim != 1 or len(t) < 2 or not np.all(np.diff(t) > 0):
            raise ConfigError(f"{self.source}: flight record needs >= 2 increasing times")
        object.__setattr__(self, "t", t)
        for name, width in _WIDTH.items():
            value = getattr(self, name)
            if value is None:
                if name not in _OPTIONAL:
                    raise ConfigError(f"{self.source}: flight record needs {name}")
                continue
            value = np.asarray(value, bool if name == "landed" else float)
            shape_ok = (value.shape == (len(t),) if width == 0 else
                        value.ndim == 2 and len(value) == len(t)
                        and (width < 0 or value.shape[1] == width))
            if not shape_ok:
                raise ConfigError(f"{self.source}: {name} has shape {value.shape} for "
                                  f"{len(t)} samples")
            if name != "landed" and not np.isfinite(value).all():
                raise ConfigError(f"{self.source}: {name} contains non-finite values")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "torque_full_scale",
                           np.asarray(self.torque_full_scale, float).reshape(3))
        if self.motor_thrust_max is not None:
            object.__setattr__(self, "motor_thrust_max", np.asarray(self.motor_thrust_max, float))

    @property
    def duration(self) -> float:
        """``t[-1] - t[0]`` (s)."""
        return float(self.t[-1] - self.t[0])

    @classmethod
    def from_sim_result(cls, result: SimResult, platform: Platform, *,
                        torque: np.ndarray | None = None,
                        thrust_acceleration: np.ndarray | None = None,
                        internal_reference: np.ndarray | None = None) -> FlightRecord:
        """A record of a simulated run (:class:`ioext_pin.sim.result.SimResult`).

        From the run's state: position, velocity, RPY, body rates, ``f3``, ``df3`` (the internal
        controller's thrust states), auxiliary thrusts; ``yd`` gives the velocity and yaw
        set-points (yaw rate by ``numpy.gradient``). The run does not record the internal
        controller's outputs ``v1 = [d2f3, tau]`` nor its reference slots: pass them (``torque``
        (N, 3) N m, ``thrust_acceleration`` (N,) N/s^2, ``internal_reference`` (N, 15)) when the
        simulator provides them; motor thrusts are then the legacy mixing of ``[f3, tau]``.
        ``platform`` (:class:`ioext_pin.platforms.model.Platform`) gives the PX4 scales.
        """
        names = list(result.state_names)
        col = {n: names.index(n) for n in names}
        x = result.x

        def states(*which: str) -> np.ndarray:
            return x[:, [col[n] for n in which]]

        thrust_fs, torque_fs = thrust_full_scales(platform)
        yd = result.yd
        motor = motor_max = None
        if torque is not None:
            W = np.asarray(platform.legacy_wrench, float)[2:]          # rows Fz, tau_x,y,z
            wrench = np.column_stack([x[:, col["f3"]], torque])
            motor = np.linalg.lstsq(W, wrench.T, rcond=None)[0].T
            motor_max = np.array([r.thrust_max for r in platform.legacy_rotors], float)
        return cls(
            t=result.t, position=states("px", "py", "pz"), velocity=states("vx", "vy", "vz"),
            rpy=states("phi", "theta", "psi"), body_rates=states("wx", "wy", "wz"),
            thrust=x[:, col["f3"]], thrust_rate=x[:, col["df3"]],
            thrust_acceleration=thrust_acceleration, torque=torque,
            velocity_setpoint=yd[:, 0:3], yaw_setpoint=yd[:, 3],
            yawspeed_setpoint=np.gradient(np.unwrap(yd[:, 3]), result.t),
            internal_reference=internal_reference, motor_thrust=motor,
            aux_thrust=np.asarray(result.aux_thrust, float), landed=np.zeros(len(result.t), bool),
            thrust_full_scale=thrust_fs, torque_full_scale=torque_fs, motor_thrust_max=motor_max,
            source=f"simulation ({result.config.get('scenario', '?')}, "
                   f"{result.config.get('controller', '?')})")


def thrust_full_scales(platform: Platform) -> tuple[float, np.ndarray]:
    """PX4 normalisation of a platform's legacy rotors: ``(F, tau)``.

    ``F`` = sum of the legacy rotors' ``thrust_max`` (N): the collective thrust of a normalised
    thrust set-point of 1; ``tau_i = sum_j |W[3 + i, j]| thrust_max_j`` (N m): the torque about
    body axis ``i`` with every rotor at full thrust in its favourable direction (``W`` the legacy
    wrench per unit thrust about the CoM).
    """
    tmax = np.array([r.thrust_max for r in platform.legacy_rotors], float)
    W = np.asarray(platform.legacy_wrench, float)
    return float(tmax.sum()), np.abs(W[3:]) @ tmax

"""A truer plant, opt in: the scenario's ``[realism]`` table (every default off: the paper's plant).

- ``motor_time_constant`` (s): every rotor's thrust follows its setpoint (the demanded thrust,
  clipped with ``saturation``) through ``T' = (T_set - T) / tau_m``; the rotor thrusts become plant
  states (after the Quad-IO chart's), starting at the trim setpoints. ``[realism.
  motor_time_constants]`` gives a rotor its own (by rotor name; once one rotor lags, every rotor
  needs a time constant > 0).
- ``delay`` (s, a whole number of control steps ``d``): the actuator commands ``c = [f3, tau,
  f_aux]`` (the collective thrust state, the internal controller's torque, the auxiliary thrust
  states) reach the rotors ``d`` steps late, sampled at the control steps and held over a step
  (without delay the rotors follow the continuous ``f3`` and ``f_aux``); the first ``d`` steps
  hold the initial command. The actuation noise is added at the rotors (not delayed).
- ``drag_linear``, ``drag_quadratic`` (body x, y, z; N s/m and N s^2/m^2): body drag at the CoM,
  ``F = -(D1 v + D2 |v| v)`` per body axis with ``v`` the CoM's velocity in the body frame (still
  air); ``rotor_drag`` (s/m): every rotor ``i`` adds ``-c_r |T_i| v_perp`` at its hub, ``v_perp``
  the hub velocity's component in the rotor plane (the blade-flapping / induced drag, linear in
  thrust; Faessler et al., RA-L 2018).
- ``estimator_time_constant`` (s) and ``estimator_noise`` (standard deviations of position m,
  velocity m/s, attitude rad, body rates rad/s): the outer loop receives the body states
  ``x_b = [p, v, rpy, Omega]`` through a first-order estimator ``xh_k = xh_{k-1} + alpha (x_k -
  xh_{k-1})``, ``alpha = 1 - exp(-dt / tau_e)`` (1 when ``tau_e = 0``), plus white Gaussian noise
  per sample; the actuator states (the controller's own integrators) are exact. The noise comes
  from its own generator, ``numpy.random.default_rng([seed, 1])``, so the run's other draws are
  the same with and without it.

Each addition is checked against an independent computation in ``tests/test_sim_realism.py``
(step response, terminal velocity, shifted input, filter recursion).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ioext_pin.errors import ConfigError
from ioext_pin.schema import did_you_mean

__all__ = ["PlantDynamics", "ESTIMATED_STATES", "MEASUREMENT_SEED_TAG"]

#: states the estimator filters (the body states of the Quad-IO chart)
ESTIMATED_STATES = 12
#: second word of the measurement-noise generator's seed ``[seed, tag]``
MEASUREMENT_SEED_TAG = 1


@dataclass(frozen=True)
class PlantDynamics:
    """Motor lag, command delay, drag and a state estimator (module docstring; all off by
    default)."""

    motor_time_constant: float = 0.0
    delay: float = 0.0
    drag_linear: tuple[float, float, float] = (0.0, 0.0, 0.0)
    drag_quadratic: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotor_drag: float = 0.0
    estimator_time_constant: float = 0.0
    estimator_noise: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    motor_time_constants: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        for name, value in self.motor_time_constants:
            if not value >= 0.0:
                raise ConfigError(f"realism.motor_time_constants.{name} must be >= 0, got "
                                  f"{value}")
        for name in ("motor_time_constant", "delay", "rotor_drag", "estimator_time_constant"):
            if not getattr(self, name) >= 0.0:
                raise ConfigError(f"realism.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("drag_linear", "drag_quadratic", "estimator_noise"):
            if not all(v >= 0.0 for v in getattr(self, name)):
                raise ConfigError(f"realism.{name} must be >= 0, got {list(getattr(self, name))}")
        if self.delay > 10.0:
            raise ConfigError(f"realism.delay must be at most 10 s, got {self.delay}")

    @property
    def active(self) -> bool:
        """Whether any addition is on (off: the paper's plant, the same arithmetic)."""
        return self != PlantDynamics()

    @property
    def motors(self) -> bool:
        """Whether the rotor thrusts are states (a motor time constant > 0)."""
        return self.motor_time_constant > 0.0 or any(v > 0.0 for _, v in
                                                     self.motor_time_constants)

    def time_constants(self, rotor_names: tuple[str, ...]) -> np.ndarray:
        """Every rotor's motor time constant (s), ``rotor_names`` order: its own or
        ``motor_time_constant``. :class:`ConfigError` names an unknown rotor, or a rotor left
        without lag while another lags."""
        own = dict(self.motor_time_constants)
        unknown = sorted(set(own) - set(rotor_names))
        if unknown:
            raise ConfigError(f"unknown rotor 'realism.motor_time_constants.{unknown[0]}'"
                              f"{did_you_mean(unknown[0], list(rotor_names))} (rotors: "
                              f"{', '.join(rotor_names)})")
        values = np.array([own.get(n, self.motor_time_constant) for n in rotor_names])
        if self.motors and not np.all(values > 0.0):
            idle = rotor_names[int(np.argmin(values))]
            raise ConfigError(f"realism: rotor {idle} has no motor time constant while others "
                              f"lag: give every rotor one > 0 (realism.motor_time_constant "
                              f"for all)")
        return values

    @property
    def drag(self) -> bool:
        """Whether body or rotor drag acts."""
        return any(self.drag_linear) or any(self.drag_quadratic) or self.rotor_drag > 0.0

    @property
    def estimator(self) -> bool:
        """Whether the outer loop receives estimated states."""
        return self.estimator_time_constant > 0.0 or any(self.estimator_noise)

    def delay_steps(self, dt: float) -> int:
        """``delay`` in control steps of ``dt`` (s); :class:`ConfigError` unless it is a whole
        number of steps (to 1e-9 of a step)."""
        steps = self.delay / dt
        d = round(steps)
        if abs(steps - d) > 1e-9 * max(1.0, steps):
            raise ConfigError(f"realism.delay = {self.delay} s is not a whole number of control "
                              f"steps (dt = {dt} s)")
        return d

    def estimator_gain(self, dt: float) -> float:
        """``alpha = 1 - exp(-dt / tau_e)`` of the estimator (1 without lag)."""
        if self.estimator_time_constant == 0.0:
            return 1.0
        return -math.expm1(-dt / self.estimator_time_constant)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready values (recorded with every run)."""
        return {"motor_time_constant": self.motor_time_constant, "delay": self.delay,
                "drag_linear": list(self.drag_linear),
                "drag_quadratic": list(self.drag_quadratic), "rotor_drag": self.rotor_drag,
                "estimator_time_constant": self.estimator_time_constant,
                "estimator_noise": list(self.estimator_noise),
                "motor_time_constants": dict(self.motor_time_constants)}

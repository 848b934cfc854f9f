"""The identification flight's reference: velocity and yaw multisines through the certified
controller alone (the plain Quad), analytic derivatives of every order.

Each primary output ``j`` (vx, vy, vz, psi) gets ``sum_k a_k sin(2 pi f_k t + phase_k)`` with
``harmonics`` frequencies log-spaced in ``[f_min, f_max]`` Hz (a different interleaved set per
output so the outputs are uncorrelated), random phases from ``seed``, amplitudes scaled so the
peak of each output is ``peak`` (m/s for velocities, rad for yaw) and faded in and out over
``ramp`` s (a degree-9 smoothstep window, so the flight starts and ends at hover). The reference
slots the internal controller needs are the analytic derivatives (:meth:`Excitation.slots`).
Defaults: 60 s, 0.05 .. 0.8 Hz, peaks 1.5 / 1.5 / 0.8 m/s and 45 deg: inside the default
envelope and exciting the velocity, acceleration, jerk, snap and yaw channels of ``u~``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.polynomial import Polynomial

__all__ = ["Excitation", "identification_excitation", "WINDOW"]


#: The degree-9 smoothstep of the fade window: ``W(0) = 0``, ``W(1) = 1``, its first four
#: derivatives vanish at both ends (the reference's snap stays continuous).
WINDOW = Polynomial([0, 0, 0, 0, 0, 126, -420, 540, -315, 70])


@dataclass(frozen=True)
class Excitation:
    """Multisine reference: ``amplitude``, ``frequency`` (Hz), ``phase`` (rad) per output
    (4, harmonics), fade ``ramp`` (s) and ``duration`` (s), ``seed``."""

    amplitude: np.ndarray
    frequency: np.ndarray
    phase: np.ndarray
    duration: float
    ramp: float
    seed: int

    def _window(self, t: np.ndarray, order: int) -> np.ndarray:
        """``order``-th derivative of the fade window at ``t``: ``W(t / ramp)`` up,
        ``W((duration - t) / ramp)`` down, 1 between, with ``W`` the degree-9 smoothstep whose
        first four derivatives vanish at both ends (snap of the reference stays continuous)."""
        W = WINDOW.deriv(order)
        up, down = t / self.ramp, (self.duration - t) / self.ramp
        scale = self.ramp ** -order
        w = np.where(up < 1, W(np.clip(up, 0, 1)) * scale,
                     np.where(down < 1, W(np.clip(down, 0, 1)) * scale * (-1) ** order,
                              1.0 if order == 0 else 0.0))
        return np.where((t < 0) | (t > self.duration), 0.0, w)

    def _output(self, j: int, t: np.ndarray, order: int) -> np.ndarray:
        w = 2 * np.pi * self.frequency[j]
        arg = np.outer(t, w) + self.phase[j]
        return (self.amplitude[j] * w ** order * np.sin(arg + order * np.pi / 2)).sum(axis=1)

    def derivative(self, j: int, t: np.ndarray, order: int) -> np.ndarray:
        """``order``-th time derivative of output ``j`` (Leibniz rule on window x multisine)."""
        from math import comb
        t = np.asarray(t, float)
        return sum((comb(order, k) * self._window(t, k) * self._output(j, t, order - k)
                    for k in range(order + 1)), start=np.zeros_like(t))

    def slots(self, t: np.ndarray) -> np.ndarray:
        """(N, 15) ``[vx^(0..3), vy^(0..3), vz^(0..3), psi^(0..2)]`` at times ``t`` (s)."""
        t = np.atleast_1d(np.asarray(t, float))
        return np.column_stack([self.derivative(j, t, k) for j, r in enumerate((3, 3, 3, 2))
                                for k in range(r + 1)])


def identification_excitation(duration: float = 60.0, seed: int = 0, *, harmonics: int = 6,
                              f_min: float = 0.05, f_max: float = 0.8,
                              peak: tuple[float, float, float, float] = (1.5, 1.5, 0.8,
                                                                         np.radians(45.0)),
                              ramp: float = 3.0) -> Excitation:
    """The default identification flight's reference (module docstring)."""
    from ioext_pin.errors import ConfigError

    if not (duration > 2 * ramp and harmonics >= 1 and 0 < f_min < f_max):
        raise ConfigError("excitation needs duration > 2 ramp, harmonics >= 1, 0 < f_min < f_max")
    rng = np.random.default_rng(seed)
    grid = np.geomspace(f_min, f_max, 4 * harmonics).reshape(harmonics, 4).T   # interleaved
    phase = rng.uniform(0, 2 * np.pi, grid.shape)
    amp = np.ones_like(grid) / np.sqrt(grid / f_min)          # flatter acceleration spectrum
    probe = Excitation(amp, grid, phase, duration, ramp, seed)
    t = np.linspace(0, duration, 4001)
    peaks = np.array([np.abs(probe.derivative(j, t, 0)).max() for j in range(4)])
    return Excitation(amp * (np.asarray(peak) / peaks)[:, None], grid, phase, duration, ramp, seed)

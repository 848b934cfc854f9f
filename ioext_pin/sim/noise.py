"""Actuation noise and internal-reference perturbations (the paper's simulation set-up).

Actuation noise is the low-pass filtered Gaussian process ``dn/dt = -k n + mu``,
``mu ~ N(0, q^2 I)``, on the actuation channels ``[f_aux (k), f3, tau_x, tau_y, tau_z]``
(N, N, N m; ``k`` auxiliary rotors, six channels for the paper's ``[f1, f2, f3, tau]``). It is
ADDED to the actuation the plant receives, held over each integration step:

- ``f_aux``: added to the auxiliary-rotor thrust states before the auxiliary thrust limits
  (Quad-IO only: the plain Quad has no auxiliary rotors, so its auxiliary channels are zero);
- ``f3``: added to the collective-thrust state before mixing to the legacy rotors;
- ``tau``: added to the internal controller's torque command before mixing.

The controllers never see the noise (they measure the actuator states, not the applied forces).

Sizing (:meth:`ActuationNoise.channel_q`): ``q`` is every channel's default; ``channels`` gives a
channel its own value (by name: ``f3``, ``tau_x``, ``tau_y``, ``tau_z``, an auxiliary thrust
``f1``, ``f2``, ... or the groups ``torque`` and ``auxiliary``). With ``units = "absolute"`` (the
paper's reading: the same ``q = 0.4`` on newtons and newton-metres) the values are in channel
units; with ``units = "relative"`` they are shares of the vehicle: the force channels (``f3`` and
the auxiliary thrusts) of its hover thrust ``m g``, each torque axis of the largest torque its
legacy rotors can produce about that axis within their thrust limits
(:attr:`~ioext_pin.sim.plant.PlantParameters.max_torque`). In both readings a value is the ``q``
of the recursion below; its stationary standard deviation is :meth:`ActuationNoise.stationary_std`
times it.

Discretisations of one step of length ``dt`` (``n_{k+1} = a n_k + s mu_k``):

- ``"paper"`` (default, reproduces the paper's set-up): forward Euler with the white sample used
  as a rate, ``n_{k+1} = n_k + dt (-k n_k + mu_k)``: ``a = 1 - k dt``, ``s = dt``. Its stationary
  standard deviation ``q sqrt(dt / (2k - k^2 dt))`` shrinks with the step size.
- ``"euler-maruyama"``: ``n_{k+1} = n_k - k n_k dt + sqrt(dt) mu_k`` (white-noise intensity
  ``q^2``, step-size independent statistics ``q / sqrt(2k)``).
- ``"exact"``: the exact Ornstein-Uhlenbeck transition, ``a = exp(-k dt)``,
  ``s = sqrt((1 - a^2) / (2k))``.

The process is linear, so the whole sequence is generated before the run (one first-order
filter, compiled: :mod:`ioext_pin.sim.noise_filter`) and passed to either plant back-end as data.
Reference perturbations ``Delta ~ U(-eps, eps)`` are drawn independently for every internal
reference slot at every control step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ioext_pin.errors import ConfigError
from ioext_pin.schema import did_you_mean
from ioext_pin.sim.noise_filter import first_order_filter

__all__ = ["ActuationNoise", "ReferencePerturbation", "noise_channels", "DISCRETISATIONS",
           "NOISE_UNITS", "CHANNEL_GROUPS"]

DISCRETISATIONS = ("paper", "euler-maruyama", "exact")
NOISE_UNITS = ("absolute", "relative")
#: channel groups a ``[noise_model.channels]`` key may name (besides one channel)
CHANNEL_GROUPS = ("torque", "auxiliary")


def noise_channels(auxiliary: tuple[str, ...]) -> tuple[str, ...]:
    """Channel names for the auxiliary thrusts ``auxiliary`` (e.g. ``("f1", "f2")``)."""
    return tuple(auxiliary) + ("f3", "tau_x", "tau_y", "tau_z")


@dataclass(frozen=True)
class ActuationNoise:
    """Low-pass filtered Gaussian actuation noise ``dn/dt = -k n + mu``, ``mu ~ N(0, q^2 I6)``.

    Attributes
    ----------
    q : standard deviation of ``mu`` (channel units per second for ``"paper"``), every
        channel's default.
    k : filter pole (1/s), > 0.
    discretisation : ``"paper"``, ``"euler-maruyama"`` or ``"exact"`` (see module docstring).
    units : ``"absolute"`` (channel units, the paper's) or ``"relative"`` (shares of the vehicle's
        hover thrust and maximum torques; module docstring).
    channels : ``(name, q)`` pairs overriding ``q`` for one channel or a group (sorted by name).
    """

    q: float = 0.4
    k: float = 0.1
    discretisation: str = "paper"
    units: str = "absolute"
    channels: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        if not self.q >= 0.0:
            raise ConfigError(f"noise q must be >= 0, got {self.q}")
        if not self.k > 0.0:
            raise ConfigError(f"noise k must be > 0, got {self.k}")
        if self.discretisation not in DISCRETISATIONS:
            raise ConfigError(f"noise discretisation must be one of {', '.join(DISCRETISATIONS)}, "
                              f"got {self.discretisation!r}")
        if self.units not in NOISE_UNITS:
            raise ConfigError(f"noise_model.units must be absolute or relative, got "
                              f"{self.units!r}")
        for name, value in self.channels:
            if not value >= 0.0:
                raise ConfigError(f"noise_model.channels.{name} must be >= 0, got {value}")

    def channel_q(self, names: tuple[str, ...], hover_thrust: float,
                  max_torque: np.ndarray) -> np.ndarray:
        """The ``q`` of every channel ``names`` (:func:`noise_channels`) in channel units (N,
        N m): ``q`` or the channel's own value (one channel's key before its group's), times
        the vehicle's scale when ``units = "relative"`` (``hover_thrust`` in N for the forces,
        ``max_torque`` (3, N m) per torque axis). :class:`ConfigError` names a key that is no
        channel of this vehicle."""
        own = dict(self.channels)
        known = tuple(names) + CHANNEL_GROUPS
        unknown = sorted(set(own) - set(known))
        if unknown:
            raise ConfigError(f"unknown noise channel 'noise_model.channels.{unknown[0]}'"
                              f"{did_you_mean(unknown[0], sorted(known))} (this vehicle's "
                              f"channels: {', '.join(known)})")
        torques = {"tau_x": 0, "tau_y": 1, "tau_z": 2}
        out = np.empty(len(names))
        for i, name in enumerate(names):
            group = "torque" if name in torques else None if name == "f3" else "auxiliary"
            value = own.get(name, own.get(group, self.q) if group else self.q)
            if self.units == "relative":
                value *= float(max_torque[torques[name]]) if name in torques else hover_thrust
            out[i] = value
        return out

    def coefficients(self, dt: float) -> tuple[float, float]:
        """``(a, s)`` of the one-step recursion ``n_{k+1} = a n_k + s mu_k`` for step ``dt`` (s)."""
        if self.discretisation == "paper":
            return 1.0 - self.k * dt, dt
        if self.discretisation == "euler-maruyama":
            return 1.0 - self.k * dt, float(np.sqrt(dt))
        a = float(np.exp(-self.k * dt))
        return a, float(np.sqrt((1.0 - a * a) / (2.0 * self.k)))

    def stationary_std(self, dt: float, q: float | None = None) -> float:
        """Stationary standard deviation of a channel of input std ``q`` (default the model's
        ``q``) for step ``dt`` (channel units)."""
        a, s = self.coefficients(dt)
        return float((self.q if q is None else q) * s / np.sqrt(1.0 - a * a))

    def sample(self, rng: np.random.Generator, steps: int, dt: float, channels: int = 6,
               out: np.ndarray | None = None, q: np.ndarray | None = None) -> np.ndarray:
        """Noise held over each step, ``(steps, channels)``, starting from ``n_0 = 0``.

        Consumes the numbers of ``rng.normal(0, q, (steps, channels))`` (C order; the last row
        is drawn, not used): ``n_k = a n_{k-1} + s q mu_{k-1}``
        (:mod:`ioext_pin.sim.noise_filter`). ``out``: optional writable C-contiguous float64
        array of that shape to fill and return; ``q``: optional per-channel input std
        (:meth:`channel_q`; default ``q`` on every channel).
        """
        out = self.draw(rng, steps, channels, out, q)
        self.filter_rows(out, dt, 0, steps, np.zeros((1, channels)))
        return out

    def draw(self, rng: np.random.Generator, steps: int, channels: int = 6,
             out: np.ndarray | None = None, q: np.ndarray | None = None) -> np.ndarray:
        """The random half of :meth:`sample`: ``[0; q mu_0; ...; q mu_{steps-2}]``, to be
        filtered in place by :meth:`filter_rows` (``q`` per channel when given)."""
        out = _output(out, (steps, channels))
        if steps:
            out[0] = 0.0
            rng.standard_normal(out=out[1:])
            rng.standard_normal(channels)   # mu_{steps-1}: drawn, unused (keeps the stream)
            out[1:] *= self.q if q is None else q   # normal(0, q) is 0 + q * standard_normal
        return out

    def filter_rows(self, x: np.ndarray, dt: float, start: int, stop: int,
                    state: np.ndarray) -> None:
        """The deterministic half of :meth:`sample`: filter rows ``[start, stop)`` of
        :meth:`draw`'s output in place, ``state`` (1, channels) carrying the filter from the rows
        before (zeros at the start): blocks in order give the numbers of one call."""
        a, s = self.coefficients(dt)
        rows = x[start:stop]
        if not len(rows):
            return
        rows[:] = first_order_filter(rows * s, a, state[0])
        state[0] = a * rows[-1]


@dataclass(frozen=True)
class ReferencePerturbation:
    """Bounded perturbations ``Delta ~ U(-eps, eps)`` on every internal reference slot."""

    eps: float = 0.001

    def __post_init__(self) -> None:
        if not self.eps >= 0.0:
            raise ConfigError(f"ref_perturbation eps must be >= 0, got {self.eps}")

    def sample(self, rng: np.random.Generator, steps: int, slots: int,
               out: np.ndarray | None = None) -> np.ndarray:
        """One perturbation per step and slot, ``(steps, slots)``: the numbers of
        ``rng.uniform(-eps, eps, (steps, slots))``, drawn in place (into ``out`` when given, a
        writable C-contiguous float64 array of that shape)."""
        out = _output(out, (steps, slots))
        self.sample_rows(rng, out, 0, steps)
        return out

    def sample_rows(self, rng: np.random.Generator, out: np.ndarray, start: int,
                    stop: int) -> None:
        """Rows ``[start, stop)`` of :meth:`sample` (blocks in order: the same numbers)."""
        rows = out[start:stop]
        rng.random(out=rows)
        rows *= 2.0 * self.eps           # uniform(lo, hi) is lo + (hi - lo) * random()
        rows -= self.eps


def _output(out: np.ndarray | None, shape: tuple[int, int]) -> np.ndarray:
    if out is None:
        return np.empty(shape)
    if (out.shape != shape or out.dtype != np.float64 or not out.flags.c_contiguous
            or not out.flags.writeable):
        raise ConfigError(f"out must be a writable C-contiguous float64 array of shape {shape}, "
                          f"got {out.dtype} {out.shape}")
    return out

"""Actuation noise and internal-reference perturbations (the paper's simulation set-up).

Actuation noise is the low-pass filtered Gaussian process ``dn/dt = -k n + mu``,
``mu ~ N(0, q^2 I6)``, on the six actuation channels ``[f1, f2, f3, tau_x, tau_y, tau_z]``
(N, N, N, N m, N m, N m). It is ADDED to the actuation the plant receives, held over each
integration step:

- ``f1, f2``: added to the auxiliary-rotor thrust states before the auxiliary thrust limits
  (Quad-IO only: the plain Quad has no auxiliary rotors, so its f1, f2 channels are zero);
- ``f3``: added to the collective-thrust state before mixing to the legacy rotors;
- ``tau``: added to the internal controller's torque command before mixing.

The controllers never see the noise (they measure the actuator states, not the applied forces).

Discretisations of one step of length ``dt`` (``n_{k+1} = a n_k + s mu_k``):

- ``"paper"`` (default, reproduces the paper's set-up): forward Euler with the white sample used
  as a rate, ``n_{k+1} = n_k + dt (-k n_k + mu_k)``: ``a = 1 - k dt``, ``s = dt``. Its stationary
  standard deviation ``q sqrt(dt / (2k - k^2 dt))`` shrinks with the step size.
- ``"euler-maruyama"``: ``n_{k+1} = n_k - k n_k dt + sqrt(dt) mu_k`` (white-noise intensity
  ``q^2``, step-size independent statistics ``q / sqrt(2k)``).
- ``"exact"``: the exact Ornstein-Uhlenbeck transition, ``a = exp(-k dt)``,
  ``s = sqrt((1 - a^2) / (2k))``.

The process is linear, so the whole sequence is generated before the run (one ``lfilter``) and
passed to either plant back-end as data. Reference perturbations ``Delta ~ U(-eps, eps)`` are drawn
independently for every internal reference slot at every control step.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from ioext_pin.errors import ConfigError

__all__ = ["ActuationNoise", "ReferencePerturbation", "NOISE_CHANNELS", "DISCRETISATIONS", "BLOCK"]

NOISE_CHANNELS = ("f1", "f2", "f3", "tau_x", "tau_y", "tau_z")
DISCRETISATIONS = ("paper", "euler-maruyama", "exact")
#: Rows per block of the block-wise samplers (small temporaries, reused by the allocator).
BLOCK = 2048


@dataclass(frozen=True)
class ActuationNoise:
    """Low-pass filtered Gaussian actuation noise ``dn/dt = -k n + mu``, ``mu ~ N(0, q^2 I6)``.

    Attributes
    ----------
    q : standard deviation of ``mu`` (channel units per second for ``"paper"``).
    k : filter pole (1/s), > 0.
    discretisation : ``"paper"``, ``"euler-maruyama"`` or ``"exact"`` (see module docstring).
    """

    q: float = 0.4
    k: float = 0.1
    discretisation: str = "paper"

    def __post_init__(self) -> None:
        if not self.q >= 0.0:
            raise ConfigError(f"noise q must be >= 0, got {self.q}")
        if not self.k > 0.0:
            raise ConfigError(f"noise k must be > 0, got {self.k}")
        if self.discretisation not in DISCRETISATIONS:
            raise ConfigError(f"noise discretisation must be one of {', '.join(DISCRETISATIONS)}, "
                              f"got {self.discretisation!r}")

    def coefficients(self, dt: float) -> tuple[float, float]:
        """``(a, s)`` of the one-step recursion ``n_{k+1} = a n_k + s mu_k`` for step ``dt`` (s)."""
        if self.discretisation == "paper":
            return 1.0 - self.k * dt, dt
        if self.discretisation == "euler-maruyama":
            return 1.0 - self.k * dt, float(np.sqrt(dt))
        a = float(np.exp(-self.k * dt))
        return a, float(np.sqrt((1.0 - a * a) / (2.0 * self.k)))

    def stationary_std(self, dt: float) -> float:
        """Stationary standard deviation of each channel for step ``dt`` (channel units)."""
        a, s = self.coefficients(dt)
        return float(self.q * s / np.sqrt(1.0 - a * a))

    def sample(self, rng: np.random.Generator, steps: int, dt: float,
               out: np.ndarray | None = None) -> np.ndarray:
        """Noise held over each step, ``(steps, 6)``, starting from ``n_0 = 0``.

        Consumes the numbers of ``rng.normal(0, q, (steps, 6))`` (C order; the last row is not
        used). ``out``: optional writable C-contiguous float64 ``(steps, 6)`` array to fill and
        return (e.g. a buffer reused across runs).
        """
        out = self.draw(rng, steps, out)
        for _ in self.filter_blocks(out, dt):
            pass
        return out

    def draw(self, rng: np.random.Generator, steps: int,
             out: np.ndarray | None = None) -> np.ndarray:
        """The random half of :meth:`sample`: ``[0; q mu_0; ...; q mu_{steps-2}]`` (steps, 6),
        to be turned into the noise in place by :meth:`filter_blocks`."""
        out = _output(out, (steps, 6))
        if steps:
            out[0] = 0.0
            rng.standard_normal(out=out[1:])
            rng.standard_normal(6)       # mu_{steps-1}: drawn, unused (keeps the stream's order)
            out[1:] *= self.q            # normal(0, q) is 0 + q * standard_normal
        return out

    def filter_blocks(self, x: np.ndarray, dt: float, block: int = BLOCK) -> Iterator[int]:
        """The deterministic half of :meth:`sample`: filters ``x`` from :meth:`draw` in place,
        ``block`` rows at a time, yielding the number of rows done after each block.

        ``x_0 = 0`` gives ``n_0 = s x_0 = 0`` and leaves the filter state at exactly 0, then
        ``n_k = a n_{k-1} + s q mu_{k-1}`` as documented; the state carried between blocks
        makes the numbers those of one ``lfilter`` over the whole sequence.
        """
        a, s = self.coefficients(dt)
        zi = np.zeros((1, 6))
        for i in range(0, len(x), block):
            x[i:i + block], zi = lfilter([s], [1.0, -a], x[i:i + block], axis=0, zi=zi)
            yield min(i + block, len(x))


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
        for _ in self.sample_blocks(rng, out):
            pass
        return out

    def sample_blocks(self, rng: np.random.Generator, out: np.ndarray,
                      block: int = BLOCK) -> Iterator[int]:
        """:meth:`sample` into ``out`` ``block`` rows at a time (the same numbers: one draw per
        value, in order), yielding the number of rows done after each block."""
        out = _output(out, out.shape)
        for i in range(0, len(out), block):
            rows = out[i:i + block]
            rng.random(out=rows)
            rows *= 2.0 * self.eps       # uniform(lo, hi) is lo + (hi - lo) * random()
            rows -= self.eps
            yield min(i + block, len(out))


def _output(out: np.ndarray | None, shape: tuple[int, int]) -> np.ndarray:
    if out is None:
        return np.empty(shape)
    if (out.shape != shape or out.dtype != np.float64 or not out.flags.c_contiguous
            or not out.flags.writeable):
        raise ConfigError(f"out must be a writable C-contiguous float64 array of shape {shape}, "
                          f"got {out.dtype} {out.shape}")
    return out

"""What the Quad-IO closed forms of det Γ and det A apply to and depend on: read by the sympy
derivation (:mod:`~ioext_pin.gamma.closed_form`) and by its numpy cache
(:mod:`~ioext_pin.gamma.closed_form_summary`) alike, imported by both (neither imports the
other at module level: the cache runs without sympy)."""

from __future__ import annotations

import numpy as np

from ioext_pin.errors import PlatformError
from ioext_pin.platforms.model import Platform
from ioext_pin.platforms.quadrotor import OUTPUT_NAMES, STATE_NAMES

__all__ = ["applies", "axis_factor", "parameters"]


def applies(platform: Platform, state_names: tuple[str, ...] = STATE_NAMES) -> bool:
    """The derivation covers two auxiliary rotors, outputs ``(phi, theta)`` and the 18 states."""
    return (len(platform.auxiliary_rotors) == 2 and
            tuple(platform.auxiliary_outputs) == OUTPUT_NAMES[4:] and
            tuple(state_names) == STATE_NAMES)


def axis_factor(platform: Platform) -> float:
    """``e3 · (a1 × a2)`` of the two auxiliary rotors' force per unit thrust (body frame):
    ``det Γ = e3 · (a1 × a2) / (f3² cos φ)`` (the mounting law)."""
    W = np.asarray(platform.auxiliary_wrench, float)
    return float(np.cross(W[:3, 0], W[:3, 1])[2])


def parameters(platform: Platform) -> tuple:
    """(mass kg, inertia about the CoM (9,), gravity m/s², auxiliary wrench (12,)): everything
    the closed forms depend on; :class:`PlatformError` when they do not apply."""
    wrench = np.asarray(platform.auxiliary_wrench, float)
    if not applies(platform):
        raise PlatformError(platform.platform_file, "the Quad-IO closed forms need 2 auxiliary "
                            f"rotors and the outputs (phi, theta), found {wrench.shape[1]} rotors "
                            f"and outputs {tuple(platform.auxiliary_outputs)}")
    return (float(platform.mass), tuple(np.asarray(platform.inertia, float).ravel()),
            float(platform.gravity), tuple(wrench.ravel()))

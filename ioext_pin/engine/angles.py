"""Angles: wrapping to the principal interval (rad)."""

from __future__ import annotations

import numpy as np

__all__ = ["wrap_angle"]


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Angles (rad) wrapped as the paper does, ``atan2(sin a, cos a)`` (in [-pi, pi])."""
    angle = np.asarray(angle, dtype=float)
    return np.arctan2(np.sin(angle), np.cos(angle))

"""ioext-pin: input-output extension of underactuated robots (Mizzoni, Afifi, Franchi).

Public entry points (imported lazily so that the CLI starts fast):

- :func:`load_platform` -- a platform file (TOML + URDF) as an immutable :class:`Platform`.
- :func:`load_problem` -- the Quad-IO input-output extension problem built from a platform.
- :func:`check` -- Theorem 1's conditions over an operating envelope.
"""

from __future__ import annotations

from ioext_pin._lazy import lazy_dir, lazy_getattr

__version__ = "0.1.0"

_LAZY = {
    "Platform": "ioext_pin.platforms.model",
    "Rotor": "ioext_pin.platforms.model",
    "load_platform": "ioext_pin.platforms.model",
    "bundled_platform": "ioext_pin.platforms.model",
    "load_problem": "ioext_pin.platforms.quadrotor",
    "check": "ioext_pin.engine.theorem",
    "Envelope": "ioext_pin.engine.envelope",
}

__all__ = sorted(_LAZY)


__getattr__ = lazy_getattr(__name__, _LAZY)
__dir__ = lazy_dir(globals(), _LAZY)

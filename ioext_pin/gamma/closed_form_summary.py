"""The closed forms of det Γ and det A as cached data, evaluated with numpy (no sympy import).

:func:`summary` returns :func:`ioext_pin.gamma.closed_form.summary_data` of a platform: derived by
sympy once (about a second, plus sympy's import), then kept as JSON under
:func:`ioext_pin.codegen.cache_directory` (the compiled code's cache), keyed by a hash of the
platform's parameters and the derivation's version. Its expressions come with numpy code, which
:func:`evaluate` computes on broadcast arrays (a map's two grid axes), so a map with a warm cache
never imports sympy.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from ioext_pin.errors import PlatformError
from ioext_pin.platforms.model import Platform
from ioext_pin.platforms.quadrotor import OUTPUT_NAMES, STATE_NAMES

__all__ = ["applies", "axis_factor", "parameters", "summary", "evaluate"]



@cache
def derivation_id() -> str:
    """Digest of the derivation's own source (``closed_form.py``, read as text: no sympy import)
    and of this module's: part of the on-disk cache key, so that a change of either (of the
    derivation or of the summary's content) invalidates the cached summaries."""
    digest = hashlib.sha256()
    for name in ("closed_form.py", "closed_form_summary.py"):
        digest.update(Path(__file__).with_name(name).read_bytes())
    return digest.hexdigest()[:16]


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


def summary(platform: Platform) -> dict[str, Any]:
    """:func:`ioext_pin.gamma.closed_form.summary_data`, cached on disk by parameter hash
    (written to a temporary name, then :func:`os.replace`)."""
    from ioext_pin.codegen import cache_directory

    key = hashlib.sha256(repr((derivation_id(), parameters(platform))).encode()).hexdigest()[:20]
    path = cache_directory() / f"closed_form_{key}.json"
    try:
        data = json.loads(path.read_text())
        if data.get("platform") == str(platform.name):
            return data
    except (OSError, ValueError):
        pass
    from ioext_pin.gamma.closed_form import summary_data

    data = summary_data(platform)
    tmp = path.with_name(f".{path.name}.{os.getpid()}")
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, path)
    return data


def evaluate(data: Mapping[str, Any], expression: str,
             values: Mapping[str, float | np.ndarray]) -> np.ndarray:
    """``expression`` (one of ``data``'s, e.g. ``data["det_gamma"]``) at the states given by
    ``values`` (state name -> number or array; arrays broadcast, e.g. a grid's x axis (1, nx)
    and y axis (ny, 1)); inf/NaN where the expression has a pole."""
    code = data["numpy"][expression]
    namespace = {name: np.asarray(values[name], float) for name in STATE_NAMES}
    shape = np.broadcast_shapes(*(v.shape for v in namespace.values()))
    with np.errstate(divide="ignore", invalid="ignore"):
        result = eval(code, {"numpy": np, "__builtins__": {}}, namespace)  # noqa: S307 (own cache)
    return np.broadcast_to(np.asarray(result, float), shape).copy()

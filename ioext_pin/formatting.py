"""One number formatter for every page, figure title and printed reading.

:func:`format_number` rounds a float to meaningful digits (3 significant, rounding noise shown as
0, errors and tolerances keep their magnitude); :func:`format_complex` prints poles and zeros as
``a ± bj``; :func:`format_value` prints any scalar a page shows (booleans as words, no Python
reprs).
"""

from __future__ import annotations

import math
from collections import Counter

__all__ = ["format_number", "format_complex", "format_value", "format_decibel"]

_NOISE = 1e-9               # |x| below this prints as 0 (angles, forces, gains: rounding noise)
_SPLIT = 1e-4              # |Im| below this (relative) is a numerically split real root


def format_number(value: float, key: str = "") -> str:
    """A float rounded to meaningful digits: 3 significant digits, rounding noise shown as 0.

    Values whose ``key`` names an error, residual or tolerance keep their magnitude
    (``1.6e-14``): there the smallness is the result.
    """
    if not math.isfinite(value):
        return str(value)
    if any(word in key.lower() for word in ("error", "residual", "tol", "threshold")):
        return f"{value:.2g}"
    if abs(value) < _NOISE:
        return "0"
    return f"{value:.3g}"


def format_complex(pairs: list[list[float]]) -> str:
    """``[re, im]`` pairs as ``a ± bj`` (conjugates merged, repeats counted: ``-2 (×2)``)."""
    terms: Counter[str] = Counter()
    for re_, im in pairs:
        if im < -_SPLIT * max(1.0, abs(re_)):
            continue                                   # printed with its conjugate
        if abs(im) <= _SPLIT * max(1.0, abs(re_)):
            terms[format_number(re_)] += 1
        else:
            terms[f"{format_number(re_)} ± {format_number(im)}j"] += 1
    return ", ".join(t if n == 1 else f"{t} (×{n})" for t, n in terms.items())


def format_value(value: object, key: str = "") -> str:
    """A scalar as a reader sees it: floats by :func:`format_number`, ``True``/``False`` as
    ``yes``/``no``, ``None`` as ``none``, anything else by ``str``."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if value is None:
        return "none"
    if isinstance(value, float):
        return format_number(value, key)
    return str(value)


def format_decibel(ratio: float) -> str:
    """An amplitude ratio in dB (``20 log10``, to 0.01 dB), e.g. ``508.8`` -> ``"54.1 dB"``,
    ``0.99999`` -> ``"0 dB"``."""
    if not math.isfinite(ratio) or ratio <= 0:
        return "-inf dB" if ratio == 0 else "undefined"
    return f"{format_number(round(20 * math.log10(ratio), 2))} dB"     # 0.01 dB is plenty

"""Resource limits checked before work starts: memory, time and worker processes.

A command estimates what a request needs (:func:`estimate_memory` for its arrays, its own
per-item timing for the duration) and calls :func:`refuse_if_too_large`, which raises a one-line
:class:`~ioext_pin.errors.ConfigError` with the estimate when the request cannot fit this machine
(more than :data:`MEMORY_FRACTION` of its memory, or longer than ``max_seconds``).
:func:`worker_count` caps worker processes at the number of tasks and of usable cores.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ioext_pin.errors import ConfigError

__all__ = [
    "MEMORY_FRACTION",
    "MAX_SECONDS",
    "PROOF_SECONDS",
    "machine_memory",
    "estimate_memory",
    "format_bytes",
    "format_seconds",
    "refuse_if_too_large",
    "usable_cores",
    "worker_count",
]

#: Share of the machine's memory one request may plan to use.
MEMORY_FRACTION = 0.8
#: Longest run accepted by default (s): 12 hours.
MAX_SECONDS = 12 * 3600.0
#: CPU seconds per matrix (Γ, the internal A) the proof of Condition 2 may take before its
#: answer is "undecided": ``ioext check``'s and ``ioext export``'s default budget. The bundled
#: rigid platforms are proven in 0.5-4 s; an aerial manipulator (no body-frame rewriting) ends
#: violated or undecided within it.
PROOF_SECONDS = 10.0

_CGROUP_LIMITS = (Path("/sys/fs/cgroup/memory.max"),                     # cgroup v2
                  Path("/sys/fs/cgroup/memory/memory.limit_in_bytes"))   # cgroup v1


def machine_memory() -> int:
    """Physical memory of this machine in bytes (``os.sysconf``), capped by the memory limit of
    the process's control group (containers) when one is set."""
    total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    for limit_file in _CGROUP_LIMITS:
        try:
            text = limit_file.read_text().strip()
        except OSError:
            continue
        if text.isdigit():
            total = min(total, int(text))
    return total


def estimate_memory(*shapes: Sequence[int], dtype: np.dtype | type = np.float64) -> int:
    """Bytes of arrays of the given shapes and ``dtype`` (exact integers: no overflow for huge
    requests), e.g. ``estimate_memory((res, res), (res * res, 18))``."""
    itemsize = np.dtype(dtype).itemsize
    return sum(math.prod(int(n) for n in shape) * itemsize for shape in shapes)


def format_bytes(n: float) -> str:
    """``n`` bytes as a short text with binary units (``74.5 GiB``)."""
    units = ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB")
    power = 0
    while abs(n) >= 1024 and power < len(units) - 1:
        n /= 1024
        power += 1
    return f"{n:.0f} B" if power == 0 else f"{n:.1f} {units[power]}"


def format_seconds(s: float) -> str:
    """A duration in s as a short text (``40 s``, ``3.2 h``, ``231 days``)."""
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    if s < 2 * 86400:
        return f"{s / 3600:.1f} h"
    return f"{s / 86400:.3g} days"


def refuse_if_too_large(what: str, nbytes: float, seconds: float | None = None, *,
                        hint: str = "", memory: int | None = None,
                        max_seconds: float = MAX_SECONDS) -> None:
    """Raise :class:`ConfigError` when a request cannot fit this machine.

    Parameters
    ----------
    what : the request as the user typed it, e.g. ``"map --res 100000"``.
    nbytes : estimated peak memory (bytes).
    seconds : estimated duration (s), or None when unknown.
    hint : what to do instead, appended to the message (e.g. ``"lower --res"``).
    memory : memory of the machine in bytes (default :func:`machine_memory`).
    max_seconds : longest duration accepted (default :data:`MAX_SECONDS`).

    Raises
    ------
    ConfigError
        ``<what>: needs about 74.5 GiB of memory, this machine allows 12.5 GiB (80% of 15.6 GiB)``
        or ``<what>: would take about 231 days (limit 12.0 h)``, followed by the hint.
    """
    memory = machine_memory() if memory is None else memory
    allowed = MEMORY_FRACTION * memory
    tail = f": {hint}" if hint else ""
    if not nbytes <= allowed:
        raise ConfigError(f"{what}: needs about {format_bytes(nbytes)} of memory, this machine "
                          f"allows {format_bytes(allowed)} ({MEMORY_FRACTION:.0%} of "
                          f"{format_bytes(memory)}){tail}")
    if seconds is not None and not seconds <= max_seconds:
        raise ConfigError(f"{what}: would take about {format_seconds(seconds)} (limit "
                          f"{format_seconds(max_seconds)}){tail}")


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity, else ``os.cpu_count()``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:                      # not on Linux
        return max(1, os.cpu_count() or 1)


def worker_count(requested: int | None, tasks: int) -> int:
    """Worker processes for ``tasks`` independent tasks: ``requested`` (default: every usable
    core) capped at the number of tasks and of usable cores; at least 1."""
    wanted = usable_cores() if requested is None else requested
    return max(1, min(wanted, tasks, usable_cores()))

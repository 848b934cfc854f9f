"""The SIMD instruction set compiled kernels target: detected once per process, or ``$IOEXT_ISA``.

:func:`instruction_set` names the widest of AVX-512 (x86-64-v4), AVX2 + FMA (x86-64-v3), SSE2
(every x86-64) and NEON (every aarch64) that this CPU runs, from the flags of ``/proc/cpuinfo``
(read once; without it the machine type alone: SSE2 on x86-64, NEON on aarch64). Its
:class:`InstructionSet` gives the doubles in one SIMD register (the ``lanes`` of the batch
kernels of :mod:`ioext_pin.gamma.batch`) and gcc's target flags: a named micro-architecture
level (``-march=x86-64-v3``, ...), not ``-march=native``, so one compiled kernel serves every
CPU of that level and a cache folder shared by an AVX2 laptop and an AVX-512 workstation holds
one entry per level (the flags are part of :func:`ioext_pin.codegen.cache_key`).

``IOEXT_ISA`` overrides the choice: ``avx512``, ``avx2``, ``sse2``, ``neon`` (a level this CPU
runs; a wider one is a :class:`~ioext_pin.errors.ConfigError`: its code would stop on an illegal
instruction) or ``native`` (the detected level's lanes with ``-march=native``: code for this CPU
model only, whose fingerprint then enters the cache key).
"""

from __future__ import annotations

import functools
import os
import platform
from dataclasses import dataclass
from pathlib import Path

from ioext_pin.errors import ConfigError

__all__ = ["InstructionSet", "instruction_set", "detected_instruction_set", "LEVELS"]


@dataclass(frozen=True)
class InstructionSet:
    """A compilation target of the kernels.

    Attributes
    ----------
    name : ``avx512``, ``avx2``, ``sse2``, ``neon``, ``generic`` (an unknown machine: no
        target flags) or ``native``.
    lanes : doubles in one SIMD register: states per block of the batch kernels.
    flags : gcc's target flags (``-march``, ``-mtune``, vector width).
    cpu_flags : the ``/proc/cpuinfo`` flags the level needs (empty: every CPU of its machine).
    """

    name: str
    lanes: int
    flags: tuple[str, ...]
    cpu_flags: frozenset[str] = frozenset()

    @property
    def native(self) -> bool:
        """True when the code is for this CPU model only (``-march=native``)."""
        return any(flag.endswith("=native") for flag in self.flags)


_X86_V3 = frozenset({"avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "abm", "movbe", "xsave"})
_X86_V4 = _X86_V3 | {"avx512f", "avx512bw", "avx512cd", "avx512dq", "avx512vl"}

#: The levels, widest first per machine. -mtune=generic: the same code on every CPU of a level
#: (the cache key names the flags, not the CPU); -mprefer-vector-width=512: the 8-lane blocks in
#: one AVX-512 register (~10% faster than 256-bit halves on the Xeon of bench_gamma.py).
LEVELS: dict[str, InstructionSet] = {
    "avx512": InstructionSet("avx512", 8, ("-march=x86-64-v4", "-mtune=generic",
                                           "-mprefer-vector-width=512"), _X86_V4),
    "avx2": InstructionSet("avx2", 4, ("-march=x86-64-v3", "-mtune=generic"), _X86_V3),
    "sse2": InstructionSet("sse2", 2, ("-march=x86-64", "-mtune=generic")),
    "neon": InstructionSet("neon", 2, ("-march=armv8-a",)),
    "generic": InstructionSet("generic", 2, ()),
}
_MACHINES = {"x86_64": ("avx512", "avx2", "sse2"), "amd64": ("avx512", "avx2", "sse2"),
             "aarch64": ("neon",), "arm64": ("neon",)}


@functools.cache
def _cpu() -> tuple[str, frozenset[str]]:
    """The machine type and the CPU's feature flags (``/proc/cpuinfo``; empty without it)."""
    flags: set[str] = set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() in ("flags", "Features"):
                flags.update(value.split())
                break
    except OSError:
        pass
    return platform.machine().lower(), frozenset(flags)


def _runnable() -> list[str]:
    """The levels this CPU runs, widest first."""
    machine, flags = _cpu()
    names = _MACHINES.get(machine, ())
    if not flags and names:            # no /proc/cpuinfo: the machine's baseline alone
        names = names[-1:]
    return [n for n in names if LEVELS[n].cpu_flags <= flags] or ["generic"]


def detected_instruction_set() -> InstructionSet:
    """The widest level this CPU runs (detected once per process)."""
    return LEVELS[_runnable()[0]]


def instruction_set() -> InstructionSet:
    """The kernels' target: ``$IOEXT_ISA`` when set (module docstring), else
    :func:`detected_instruction_set`. Raises ConfigError for an unknown or unrunnable level."""
    wanted = os.environ.get("IOEXT_ISA", "").strip().lower()
    if not wanted:
        return detected_instruction_set()
    if wanted == "native":
        best = detected_instruction_set()
        tuning = tuple(f for f in best.flags if not f.startswith(("-march=", "-mtune=")))
        return InstructionSet("native", best.lanes, ("-march=native", *tuning), best.cpu_flags)
    if wanted not in LEVELS or wanted == "generic":
        choices = ", ".join([n for n in LEVELS if n != "generic"] + ["native"])
        raise ConfigError(f"IOEXT_ISA={wanted!r} is not an instruction set (use {choices})")
    if wanted not in _runnable():
        machine, flags = _cpu()
        missing = sorted(LEVELS[wanted].cpu_flags - flags)
        lacks = f" (no {', '.join(missing)})" if missing else ""
        raise ConfigError(f"IOEXT_ISA={wanted}: this {machine or 'unknown'} CPU cannot run "
                          f"it{lacks}; it runs {', '.join(_runnable())}")
    return LEVELS[wanted]

"""Running the exported folder's Makefile (``make -C DIR TARGET``) from Python."""

from __future__ import annotations

import subprocess
from pathlib import Path

from ioext_pin.errors import ConfigError, SimulationError

__all__ = ["make", "build_shared", "export_sources", "EXPORT_SOURCES"]

#: The sources of ``libioext.so`` in an exported folder.
EXPORT_SOURCES = ("ioext.c", "ioext.h", "ioext_outer_loop.c", "ioext_outer_loop.h", "Makefile")


def make(directory: Path, target: str, *args: str) -> str:
    """Run ``make -s -C directory -f Makefile target args...`` and return its standard output
    (``-f``: a ``GNUmakefile`` or ``makefile`` beside it is never read). It runs that folder's
    Makefile: an explicit act of ``ioext export`` on the Makefile it has just written, never
    a side effect of reading a scenario (:mod:`ioext_pin.export.sil` does not build).

    Raises :class:`SimulationError` with the last line of the failure when it fails.
    """
    proc = subprocess.run(["make", "-s", "-C", str(directory), "-f", "Makefile", target, *args],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        from ioext_pin.escape import printable

        text = (proc.stderr.strip() or proc.stdout.strip() or f"exit code {proc.returncode}")
        raise SimulationError(f"make {target} in {printable(directory)} failed: "
                              f"{printable(text.splitlines()[-1])}")
    return proc.stdout


def export_sources(directory: Path) -> list[Path]:
    """The :data:`EXPORT_SOURCES` of ``directory``; :class:`ConfigError` when one is missing."""
    from ioext_pin.escape import printable

    sources = [directory / name for name in EXPORT_SOURCES]
    missing = [p.name for p in sources if not p.exists()]
    if missing:
        raise ConfigError(f"{printable(directory)}: not an exported library (missing "
                          f"{', '.join(missing)})")
    return sources


def build_shared(directory: Path) -> Path:
    """Build ``DIR/libioext.so`` with ``make shared`` (DIR's Makefile: an explicit act of
    ``ioext export`` on the folder it has just written)."""
    export_sources(directory)
    make(directory, "shared")
    return directory / "libioext.so"

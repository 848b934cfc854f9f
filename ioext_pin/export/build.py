"""Running the exported folder's Makefile (``make -C DIR TARGET``) from Python."""

from __future__ import annotations

import subprocess
from pathlib import Path

from ioext_pin.errors import SimulationError

__all__ = ["make"]


def make(directory: Path, target: str, *args: str) -> str:
    """Run ``make -s -C directory target args...`` and return its standard output.

    Raises :class:`SimulationError` with the last line of the failure when it fails.
    """
    proc = subprocess.run(["make", "-s", "-C", str(directory), target, *args],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        text = (proc.stderr.strip() or proc.stdout.strip() or f"exit code {proc.returncode}")
        raise SimulationError(f"make {target} in {directory} failed: {text.splitlines()[-1]}")
    return proc.stdout

"""A light start-up: each command imports only the heavy libraries it uses (``python -X
importtime`` of the installed entry point, run from another folder as the user runs it)."""

from __future__ import annotations

import os
import subprocess
import sys

#: libraries no command below needs: plotting, tables, the viewer, python-control (verify)
NEVER = ("pandas", "meshcat", "control", "IPython", "dask")

def imported(args: list[str], cwd) -> set[str]:
    """Module names ``python -X importtime -m ioext_pin ARGS`` reports (every ``import``
    statement; not the command modules the CLI loads by ``importlib.import_module``, but all
    that they import)."""
    done = subprocess.run([sys.executable, "-X", "importtime", "-m", "ioext_pin", *args],
                          capture_output=True, text=True, cwd=cwd, env=os.environ | {
                              "PYTHONWARNINGS": "ignore"}, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    lines = [line for line in done.stderr.splitlines() if line.startswith("import time:")]
    assert len(lines) > 100                      # the report of every import was read
    return {line.rsplit("|", 1)[1].strip() for line in lines[1:]}

def test_check_imports_neither_matplotlib_nor_scipy(tmp_path):
    modules = imported(["check", "--samples", "20"], tmp_path)
    assert "ioext_pin.engine.theorem" in modules and "casadi" in modules
    for heavy in ("matplotlib", "scipy", *NEVER):
        assert heavy not in modules, heavy

def test_simulate_imports_only_what_a_run_needs(tmp_path):
    """A run and its figure: matplotlib (the PNG) is used; scipy (the actuation noise
    is filtered without it, ioext_pin.sim.noise), python-control, pandas and Meshcat are
    not."""
    modules = imported(["simulate", "scenario1", "--set", "duration=0.2", "--out",
                        str(tmp_path / "out")], tmp_path)
    assert "matplotlib" in modules and "ioext_pin.sim.noise" in modules
    for heavy in ("scipy", "scipy.signal", *NEVER):
        assert heavy not in modules, heavy

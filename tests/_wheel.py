"""The wheel built from the source tree and installed into a fresh venv, for the tests that run
the installed ``ioext`` (``tests/test_wheel.py``, ``tests/test_wheel_px4.py``; conftest's
session fixtures ``wheel`` and ``wheel_venv`` build it once per ``make test-slow``).

To stay lean the fresh venv does not reinstall the dependencies (a full install from pip's warm
cache takes about 45 s here): a ``.pth`` file lists this interpreter's ``site-packages``
directories as plain paths. Plain path lines do not run the ``.pth`` files inside those
directories, so the editable install's finder (which maps ``ioext_pin`` to the source tree) is
never installed; ``tests/test_wheel.py`` asserts that ``ioext_pin`` and its bundled data come
from the venv and that no ``sys.path`` entry lies in the source tree.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]


def run_clean(cmd: list[str], cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    """``cmd`` run in ``cwd`` without ``PYTHONPATH`` / ``VIRTUAL_ENV`` (so nothing points at the
    source tree), its output captured as text."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def strict_json(text: str) -> Any:
    """``text`` parsed as strict JSON (no NaN or Infinity:
    :func:`ioext_pin.outputs.strict_json_loads`)."""
    from ioext_pin.outputs import strict_json_loads

    return strict_json_loads(text)


def build_wheel(folder: Path) -> Path:
    """The wheel of the source tree, built into ``folder/dist`` (no dependencies)."""
    built = run_clean([sys.executable, "-m", "pip", "wheel", str(REPO), "--no-deps", "-q",
                       "-w", str(folder / "dist")], cwd=folder)
    assert built.returncode == 0, built.stderr
    return next((folder / "dist").glob("ioext_pin-*.whl"))


def install_wheel(wheel: Path, folder: Path) -> Path:
    """A fresh venv ``folder/venv`` with ``wheel`` installed (not editable) and this
    interpreter's dependencies on its path (the module docstring says how)."""
    venv = folder / "venv"
    made = run_clean([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=folder)
    assert made.returncode == 0, made.stderr
    python = venv / "bin" / "python"
    installed = run_clean([sys.executable, "-m", "pip", "--python", str(python), "install",
                           "-q", "--no-deps", "--no-index", str(wheel)], cwd=folder)
    assert installed.returncode == 0, installed.stderr
    site = run_clean([str(python), "-c",
                      "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                     cwd=folder).stdout.strip()
    deps = [p for p in sys.path if p.endswith("site-packages")]
    (Path(site) / "ioext_dependencies.pth").write_text("\n".join(deps) + "\n")
    return venv

"""A generated C header as the compiler sees it (shared by the export tests)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

CC = shutil.which("gcc") or shutil.which("cc")


def header_code(header: str, directory: Path, name: str = "ioext_check.h") -> str:
    """``header`` without its comments (the preprocessor's view), checked to compile, written as
    ``directory / name``."""
    assert CC is not None
    path = directory / name
    path.write_text(header)
    subprocess.run([CC, "-fsyntax-only", "-x", "c", str(path)], check=True, cwd=directory,
                   capture_output=True)
    return subprocess.run([CC, "-fpreprocessed", "-dD", "-E", "-P", str(path)],
                          capture_output=True, text=True, check=True).stdout

"""A script of ``analysis/`` loaded as a module (the studies are scripts, not package code)."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

ANALYSIS = Path(__file__).resolve().parent.parent / "analysis"


def analysis_module(name: str) -> ModuleType:
    """``analysis/NAME.py`` imported under the module name ``NAME``."""
    spec = importlib.util.spec_from_file_location(name, ANALYSIS / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module

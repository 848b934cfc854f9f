"""Lazy package exports (PEP 562): heavy modules are imported on first attribute access."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_getattr", "lazy_dir"]


def lazy_getattr(package: str, exports: Mapping[str, str]) -> Callable[[str], Any]:
    """A module-level ``__getattr__`` resolving ``exports[name]`` (a module path) on demand."""
    def __getattr__(name: str) -> Any:
        if name in exports:
            return getattr(importlib.import_module(exports[name]), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")
    return __getattr__


def lazy_dir(namespace: Mapping[str, Any], exports: Mapping[str, str]) -> Callable[[], list[str]]:
    """A module-level ``__dir__`` listing the module's names and its lazy ``exports`` (so tab
    completion and ``dir()`` show them before their first use)."""
    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(exports))
    return __dir__

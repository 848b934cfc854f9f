"""Whether long work draws progress bars: only on an interactive terminal, never with
``--no-progress`` (any command) or with ``NO_COLOR`` / ``IOEXT_NO_PROGRESS`` set in the
environment; ``IOEXT_PROGRESS=1`` draws them on a pipe too (watching a long run through
``| tee``). A bar in a log file is otherwise a screenful of carriage returns."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar

__all__ = ["progress_enabled", "no_progress"]

_disabled: ContextVar[bool] = ContextVar("ioext_no_progress", default=False)


def progress_enabled() -> bool:
    """True when a progress bar may be drawn on standard error (see the module docstring)."""
    if _disabled.get() or os.environ.get("NO_COLOR") or os.environ.get("IOEXT_NO_PROGRESS"):
        return False
    if os.environ.get("IOEXT_PROGRESS") == "1":
        return True
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):                 # a closed or replaced stream
        return False


@contextmanager
def no_progress(disabled: bool = True) -> Iterator[None]:
    """Within the block no progress bar is drawn (when ``disabled``)."""
    token = _disabled.set(disabled or _disabled.get())
    try:
        yield
    finally:
        _disabled.reset(token)

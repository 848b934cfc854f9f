"""What the terminal shows besides results: progress bars, notes and details.

Progress bars are drawn only on an interactive terminal, never with ``--no-progress`` (any
command), ``-q`` or with ``NO_COLOR`` / ``IOEXT_NO_PROGRESS`` set in the environment;
``IOEXT_PROGRESS=1`` draws them on a pipe too (watching a long run through ``| tee``). A bar in a
log file is otherwise a screenful of carriage returns.

The verbosity (``-q`` / ``-v``, before or after the command, :func:`verbosity_level`): a
:func:`note` (where the files go, which stage runs, what a flag does not apply to) is printed on
standard error unless ``-q``; a :func:`detail` (timings, cache folders) only with ``-v``.
Results, warnings and errors are printed whatever the verbosity.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar

__all__ = ["progress_enabled", "no_progress", "QUIET", "NORMAL", "VERBOSE", "verbosity",
           "verbosity_level", "note", "detail"]

#: the verbosity levels: ``-q``, default, ``-v``
QUIET, NORMAL, VERBOSE = -1, 0, 1

_disabled: ContextVar[bool] = ContextVar("ioext_no_progress", default=False)
_level: ContextVar[int] = ContextVar("ioext_verbosity", default=NORMAL)


def progress_enabled() -> bool:
    """True when a progress bar may be drawn on standard error (see the module docstring)."""
    if (_disabled.get() or _level.get() <= QUIET or os.environ.get("NO_COLOR")
            or os.environ.get("IOEXT_NO_PROGRESS")):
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


def verbosity() -> int:
    """The current level: :data:`QUIET`, :data:`NORMAL` or :data:`VERBOSE`."""
    return _level.get()


@contextmanager
def verbosity_level(level: int) -> Iterator[None]:
    """Within the block notes and details follow ``level`` (module docstring)."""
    token = _level.set(level)
    try:
        yield
    finally:
        _level.reset(token)


def note(text: str) -> None:
    """Print ``text`` on standard error unless ``-q``."""
    if _level.get() > QUIET:
        print(text, file=sys.stderr)


def detail(text: str) -> None:
    """Print ``text`` on standard error only with ``-v``."""
    if _level.get() >= VERBOSE:
        print(text, file=sys.stderr)

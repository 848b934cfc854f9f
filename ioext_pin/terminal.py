"""What the terminal shows besides results: progress bars, notes and details.

Progress bars are drawn only on an interactive terminal, never with ``--no-progress`` (any
command), ``-q`` or with ``NO_COLOR`` / ``IOEXT_NO_PROGRESS`` set in the environment;
``IOEXT_PROGRESS=1`` draws them on a pipe too (watching a long run through ``| tee``). A bar in a
log file is otherwise a screenful of carriage returns.

The verbosity (``-q`` / ``-v``, before or after the command, :func:`verbosity_level`): a
:func:`note` (where the files go, which stage runs, what a flag does not apply to) is printed on
standard error unless ``-q``; a :func:`detail` (timings, cache folders) only with ``-v``.
Results, warnings and errors are printed whatever the verbosity.

:func:`compile_notice` says, once per command and where a bar would be drawn, that the first
run compiles kernels and about how long that takes (the compile cache,
:mod:`ioext_pin.codegen`, knows what is missing and what it cost before). A command run by
another (a stage of ``ioext demo``, whose standard error is a log file) hands its notice to the
outer command instead (:func:`relayed_compile_notices`), which shows one line per compiling
stage, naming it, on its own terminal.
"""

from __future__ import annotations

import math
import os
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar

__all__ = ["progress_enabled", "no_progress", "QUIET", "NORMAL", "VERBOSE", "verbosity",
           "verbosity_level", "note", "detail", "compile_notice", "reset_compile_notice",
           "relayed_compile_notices", "compile_notice_line", "NOTICE_SECONDS"]

#: the verbosity levels: ``-q``, default, ``-v``
QUIET, NORMAL, VERBOSE = -1, 0, 1
#: Compiles expected to take less than this (s) pass without a notice.
NOTICE_SECONDS = 1.0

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


_notice_lock = threading.Lock()
_notice_shown = False
#: where the notices go instead of the terminal (:func:`relayed_compile_notices`); a module
#: global, not a context variable, so that the compiler threads of a command see it too
_relay: Callable[[int, float], None] | None = None


def compile_notice_line(kernels: int, seconds: float, stage: str | None = None) -> str:
    """``ioext: compiling N kernels (first run, ~M s)`` for ``kernels`` kernels expected to
    take ``seconds`` (wall, s; rounded up); ``ioext: STAGE: compiling ...`` for a stage of
    ``ioext demo``."""
    what = "kernel" if kernels == 1 else "kernels"
    where = "" if stage is None else f"{stage}: "
    return f"ioext: {where}compiling {kernels} {what} (first run, ~{math.ceil(seconds):d} s)"


def compile_notice(kernels: int, seconds: float) -> bool:
    """Print :func:`compile_notice_line` on standard error before a compile of ``kernels``
    kernels expected to take ``seconds`` (wall, s): only the first time in a command
    (:func:`reset_compile_notice`), only when ``seconds`` reaches :data:`NOTICE_SECONDS` and a
    progress bar may be drawn (:func:`progress_enabled`). Within
    :func:`relayed_compile_notices` the notice goes to the relay, whatever this command's
    terminal. Returns whether it was printed or relayed."""
    global _notice_shown
    relay = _relay
    if kernels <= 0 or seconds < NOTICE_SECONDS or (relay is None and not progress_enabled()):
        return False
    with _notice_lock:
        if _notice_shown:
            return False
        _notice_shown = True
    if relay is not None:
        relay(kernels, seconds)
    else:
        print(compile_notice_line(kernels, seconds), file=sys.stderr, flush=True)
    return True


@contextmanager
def relayed_compile_notices(relay: Callable[[int, float], None]) -> Iterator[None]:
    """Within the block (a command run by another: a stage of ``ioext demo``) each command's
    first compile notice calls ``relay(kernels, seconds)`` instead of being printed: the outer
    command decides whether and where it is shown."""
    global _relay
    before, _relay = _relay, relay
    try:
        yield
    finally:
        _relay = before


def reset_compile_notice() -> None:
    """A new command begins: its first long compile is announced again."""
    global _notice_shown
    with _notice_lock:
        _notice_shown = False

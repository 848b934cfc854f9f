"""Files read from a folder someone else may have written: never through a link out of it.

A run folder, an artifacts folder or a platform's mesh folder may come from someone else. A
file is taken from such a folder only when it is a regular file reached from the folder without
passing a symbolic link (:func:`regular_file`, :func:`regular_folder`) and it is opened with
``O_NOFOLLOW`` and checked again on the open descriptor (:func:`read_regular`): a link to
``/proc/self/environ``, a FIFO or a device is never read. :func:`inside` checks that a resolved
path lies under one of a set of folders (meshes of a URDF).
"""

from __future__ import annotations

import os
import stat
from collections.abc import Iterable
from pathlib import Path

__all__ = ["regular_file", "regular_folder", "read_regular", "inside", "MAX_READ_BYTES"]

#: Largest file read whole from a foreign folder (bytes): a figure or table is far smaller.
MAX_READ_BYTES = 64 * 2**20


def _entry_mode(path: Path, root: Path) -> int | None:
    """The ``lstat`` mode of ``path`` (lexically below ``root``) when no component between
    ``root`` and ``path`` (``path`` included) is a symbolic link; None otherwise or missing."""
    try:
        relative = Path(path).relative_to(root)
    except ValueError:
        return None
    current = Path(root).resolve()      # the root itself may be a link the user named
    mode = os.lstat(current).st_mode if relative.parts == () else 0
    for part in relative.parts:
        if part in ("", ".", ".."):
            return None
        current = current / part
        try:
            mode = os.lstat(current).st_mode
        except OSError:
            return None
        if stat.S_ISLNK(mode):
            return None
    return mode


def regular_file(path: str | Path, root: str | Path) -> bool:
    """True when ``path`` (below ``root``) is a regular file reached through no link."""
    mode = _entry_mode(Path(path), Path(root))
    return mode is not None and stat.S_ISREG(mode)


def regular_folder(path: str | Path, root: str | Path) -> bool:
    """True when ``path`` (below ``root``, or ``root`` itself) is a folder reached through no
    link."""
    mode = _entry_mode(Path(path), Path(root))
    return mode is not None and stat.S_ISDIR(mode)


def read_regular(path: str | Path, root: str | Path, *,
                 max_bytes: int = MAX_READ_BYTES) -> bytes | None:
    """The bytes of the regular file ``path`` below ``root``; None when it is a link, lies
    behind one, is not a regular file, cannot be read or is larger than ``max_bytes``."""
    if not regular_file(path, root):
        return None
    target = Path(root).resolve() / Path(path).relative_to(root)
    try:
        fd = os.open(target, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_size > max_bytes:
            return None
        with os.fdopen(fd, "rb", closefd=False) as handle:
            data = handle.read(max_bytes + 1)
    except OSError:
        return None
    finally:
        os.close(fd)
    return data if len(data) <= max_bytes else None


def inside(path: str | Path, folders: Iterable[str | Path]) -> bool:
    """True when ``path``, with every link resolved, is a regular file under one of
    ``folders`` (each resolved too)."""
    real = Path(os.path.realpath(path))
    if not real.is_file():
        return False
    return any(real.is_relative_to(Path(os.path.realpath(folder))) for folder in folders)

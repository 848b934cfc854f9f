"""Conditions on live processes read from ``/proc`` (Linux), for the signal tests: a test waits
until the processes it means to interrupt are really working (not a fixed sleep that is too
long on an idle machine and may be too short on a loaded one), and checks what is left after.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")

_TICK = os.sysconf("SC_CLK_TCK")


def children(pid: int) -> set[int]:
    """The direct children of ``pid`` (every thread's)."""
    found: set[int] = set()
    try:
        tasks = list(Path(f"/proc/{pid}/task").iterdir())
    except FileNotFoundError:                # gone
        return found
    for task in tasks:
        try:
            found |= {int(c) for c in (task / "children").read_text().split()}
        except FileNotFoundError:            # a thread ended meanwhile
            continue
    return found


def _stat(pid: int) -> list[str] | None:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError):
        return None


def alive(pid: int) -> bool:
    """``pid`` exists and is not a zombie."""
    fields = _stat(pid)
    return fields is not None and fields[0] != "Z"


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds ``pid`` used (0 when it is gone)."""
    fields = _stat(pid)
    return 0.0 if fields is None else (int(fields[11]) + int(fields[12])) / _TICK


def cmdline(pid: int) -> str:
    """The command line of ``pid``, arguments joined by spaces ("" when unreadable or gone)."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(
            errors="replace")
    except OSError:
        return ""


def live_pids() -> list[int]:
    """Every process now in ``/proc`` that is not a zombie."""
    return [int(p.name) for p in Path("/proc").glob("[0-9]*") if alive(int(p.name))]


def inside(pid: int, folder: Path) -> bool:
    """``pid`` runs in ``folder`` (its working directory is there) or names it on its command
    line: what a process started by a test in ``folder`` and its forks show."""
    try:
        cwd = os.readlink(f"/proc/{pid}/cwd")
    except OSError:                          # gone, or another user's
        cwd = ""
    return Path(cwd).is_relative_to(folder) or str(folder) in cmdline(pid)


def wait_for(condition: Callable[[], T], timeout: float, what: str,
             interval: float = 0.02) -> T:
    """Poll ``condition`` every ``interval`` s until it returns something true (returned);
    AssertionError naming ``what`` after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        found = condition()
        if found:
            return found
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout} s: {what}")
        time.sleep(interval)


def busy_children(pid: int, count: int, cpu: float = 0.3, timeout: float = 60.0) -> set[int]:
    """Wait until at least ``count`` children of ``pid`` have each used ``cpu`` CPU seconds
    (workers forked and really working, whatever the machine's load); returns the children."""
    def working() -> set[int]:
        assert alive(pid), f"process {pid} ended before {count} children were busy"
        found = children(pid)
        return found if sum(cpu_seconds(c) >= cpu for c in found) >= count else set()

    return wait_for(working, timeout, f"{count} children of {pid} busy for {cpu} s of CPU")


def state(pid: int) -> str:
    """The one-letter state of ``pid`` (R running, S sleeping, T stopped, Z zombie...); "" gone."""
    fields = _stat(pid)
    return "" if fields is None else fields[0]


def flock_holders(path: Path) -> set[int]:
    """The processes holding a ``flock`` on ``path`` (from ``/proc/locks``)."""
    try:
        info = path.stat()
    except FileNotFoundError:
        return set()
    holders = set()
    for line in Path("/proc/locks").read_text().splitlines():
        fields = line.split()
        if len(fields) >= 6 and fields[1] == "FLOCK" and fields[4].isdigit():
            major, minor, inode = fields[5].split(":")
            if (int(inode) == info.st_ino and int(major, 16) == os.major(info.st_dev)
                    and int(minor, 16) == os.minor(info.st_dev)):
                holders.add(int(fields[4]))
    return holders

"""Results that cannot be lost or wrong: strict JSON, atomic files, checked output folders.

Every command that writes results goes through this module:

- :func:`strict_json_dumps` -- JSON that parses with a strict parser: NaN/inf become ``null``
  with a reason beside them (``"<key>_reason"``), numpy scalars and arrays become plain numbers
  and lists; :func:`strict_json_loads` is the matching strict reader.
- :func:`write_atomic` / :func:`write_with` / :func:`atomic_target` -- a file appears complete or
  not at all (temporary
  file in the same folder, then :func:`os.replace`; a link at the final name is replaced, never
  written through); a full disk or the file-size limit (``ulimit -f``) is a one-line
  :class:`~ioext_pin.errors.ConfigError` (:func:`no_space_error`), the partial file removed.
- :func:`prepare_output_dir` -- the output-folder policy, checked before any work: a folder that
  holds results is never mixed with new ones or overwritten silently; ``--force`` replaces the
  previous contents of a folder the tool wrote itself. The folder is locked for the rest of the
  command (``flock`` on the folder): a second command writing into it is refused in one line.
- :func:`output_dir` -- the one default scheme: ``--out DIR`` (prepared as above) or, without
  one, :func:`fresh_output_dir` ``$IOEXT_RUNS_DIR/<command>-<subject>-<UTC time>`` (base
  default ``./ioext-runs``), announced on stderr.
- :func:`safe_name` -- a file-name component from untrusted text (a scenario's ``name``).
"""

from __future__ import annotations

import errno
import fcntl
import json
import math
import os
import re
import secrets
import shutil
import stat
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from ioext_pin.errors import ConfigError

__all__ = [
    "Missing",
    "finite_or_none",
    "strict_json_dumps",
    "strict_json_loads",
    "write_atomic",
    "write_json",
    "write_with",
    "atomic_target",
    "no_space_error",
    "held_output_locks",
    "release_output_locks",
    "OUTPUT_MARKER",
    "prepare_output_dir",
    "RUNS_DIR_ENV",
    "DEFAULT_RUNS_DIR",
    "fresh_output_dir",
    "output_dir",
    "safe_name",
]

#: File that marks a folder as written by ioext (``--force`` only ever empties such folders).
OUTPUT_MARKER = ".ioext-output"


class Missing:
    """A value that could not be computed: written as ``null`` with ``reason`` beside it."""

    __slots__ = ("reason",)

    def __init__(self, reason: str) -> None:
        self.reason = reason

    def __repr__(self) -> str:
        return f"Missing({self.reason!r})"


def finite_or_none(value: float | None) -> float | None:
    """``value`` as a float, or None (JSON ``null``) when it is None, NaN or infinite."""
    return None if value is None or not math.isfinite(value) else float(value)


def _non_finite_reason(value: float) -> str:
    return "not a number (NaN)" if math.isnan(value) else f"{'+' if value > 0 else '-'}infinity"


def _plain(value: object, key: str | None, reasons: Mapping[str, str]) -> tuple[object, str | None]:
    """``value`` as plain JSON data and the reason of the nulls it produced (None: no null)."""
    if isinstance(value, Missing):
        return None, value.reason
    if value is None or isinstance(value, (str, bool)):
        return value, None
    if isinstance(value, np.bool_):
        return bool(value), None
    if isinstance(value, (int, np.integer)):
        return int(value), None
    if isinstance(value, (float, np.floating)):
        number = float(value)
        if math.isfinite(number):
            return number, None
        return None, reasons.get(key or "") or _non_finite_reason(number)
    if isinstance(value, Path):
        return str(value), None
    if isinstance(value, Mapping):
        return _plain_mapping(value, reasons), None
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "biuf":
            raise TypeError(f"cannot write a numpy array of dtype {value.dtype} as JSON")
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        items = [_plain(item, key, reasons) for item in value]
        nulls = [r for _, r in items if r is not None]
        reason = None
        if nulls:
            reason = reasons.get(key or "") or (
                f"{len(nulls)} of {len(items)} values are null: {', '.join(sorted(set(nulls)))}")
        return [v for v, _ in items], reason
    raise TypeError(f"cannot write a {type(value).__name__} as JSON (key {key!r})")


def _plain_mapping(mapping: Mapping, reasons: Mapping[str, str]) -> dict[str, object]:
    out: dict[str, object] = {}
    for raw_key, value in mapping.items():
        key = str(raw_key)
        out[key], reason = _plain(value, key, reasons)
        if reason is not None and f"{key}_reason" not in mapping:
            out[f"{key}_reason"] = reason
    return out


def strict_json_dumps(obj: object, *, indent: int | None = None,
                      reasons: Mapping[str, str] | None = None) -> str:
    """JSON text of ``obj`` that every strict parser accepts (no NaN/Infinity literals).

    Parameters
    ----------
    obj : dicts, lists, tuples, str, bool, None, int/float, numpy scalars and numeric arrays,
        :class:`pathlib.Path` (written as str) and :class:`Missing`.
    indent : as in :func:`json.dumps`.
    reasons : key -> why a non-finite value under that key (anywhere in ``obj``) is missing.

    Returns
    -------
    str
        The JSON text. A non-finite number or a :class:`Missing` under key ``K`` is written as
        ``null`` and ``"K_reason"`` is added beside it: the caller's reason (``Missing.reason`` or
        ``reasons[K]``), else ``"not a number (NaN)"`` / ``"+infinity"`` / ``"-infinity"`` (for a
        list: how many of its values are null and why). An existing ``"K_reason"`` is kept.

    Raises
    ------
    TypeError
        For values that have no JSON form (a bug of the caller).
    """
    plain, _ = _plain(obj, None, reasons or {})
    return json.dumps(plain, indent=indent, allow_nan=False)


def _refuse_constant(name: str) -> None:
    raise ValueError(f"invalid JSON: non-standard constant {name}")


def strict_json_loads(text: str | bytes) -> object:
    """Parse JSON strictly: ``NaN``, ``Infinity`` and ``-Infinity`` raise :class:`ValueError`."""
    return json.loads(text, parse_constant=_refuse_constant)


#: errors of a write that ran out of room: full disk, quota, file-size limit (``ulimit -f``)
_NO_SPACE = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


def no_space_error(exc: OSError, path: str | Path, needed: int | None = None
                   ) -> ConfigError | None:
    """The one-line error of a write to ``path`` that failed with ``exc`` for want of room
    (``needed`` bytes, when known), or None when ``exc`` is another error."""
    if exc.errno not in _NO_SPACE:
        return None
    size = f" ({needed} bytes needed)" if needed is not None else ""
    if exc.errno == errno.EFBIG:
        return ConfigError(f"no space left on {path}{size}: the file-size limit (ulimit -f) "
                           "was reached")
    return ConfigError(f"no space left on {path}{size}: {(exc.strerror or 'disk full').lower()}"
                       "; free some space or choose another --out")


@contextmanager
def atomic_target(path: str | Path, needed: int | None = None) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix, so ``np.savez``/``savefig`` keep the
    format) that replaces ``path`` atomically when the block succeeds; removed when it fails.

    A full disk or the file-size limit while the block writes is a :class:`ConfigError`
    (:func:`no_space_error`, naming ``needed`` bytes when the caller knows the size); ``path``
    then keeps its previous contents (or stays absent)."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}-{secrets.token_hex(4)}.tmp{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        error = no_space_error(exc, path, needed)
        if error is None:
            raise
        raise error from None
    finally:
        tmp.unlink(missing_ok=True)


def write_atomic(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` (str as UTF-8) to ``path`` atomically: readers see the old file or the whole
    new one, never a partial file. Returns ``path``."""
    path = Path(path)
    payload = data.encode() if isinstance(data, str) else data
    with atomic_target(path, len(payload)) as tmp:
        with open(tmp, "xb") as handle:
            handle.write(payload)
            handle.flush()
            os.fsync(handle.fileno())
    return path


def write_with(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Write ``path`` atomically through ``write(tmp)`` (e.g. ``fig.savefig``, ``np.savez``,
    called with a temporary path of the same suffix, see :func:`atomic_target`). Returns
    ``path``."""
    path = Path(path)
    with atomic_target(path) as tmp:
        write(tmp)
    return path


def write_json(path: str | Path, obj: object, *, reasons: Mapping[str, str] | None = None) -> Path:
    """:func:`strict_json_dumps` (indent 1) of ``obj`` written to ``path`` with
    :func:`write_atomic`. Returns ``path``."""
    return write_atomic(path, strict_json_dumps(obj, indent=1, reasons=reasons) + "\n")


def _first_existing(path: Path) -> Path:
    for candidate in (path, *path.parents):
        if os.path.lexists(candidate):
            return candidate
    return Path(path.anchor or ".")


def _holds_results(folder: Path) -> bool:
    return any(child.name != OUTPUT_MARKER for child in folder.iterdir())


def _has_marker(folder: Path) -> bool:
    """True when ``folder`` holds the :data:`OUTPUT_MARKER` as a regular file (not a link)."""
    try:
        return stat.S_ISREG(os.lstat(folder / OUTPUT_MARKER).st_mode)
    except OSError:
        return False


#: the output folders this process holds locked, (st_dev, st_ino) -> descriptor, in the order
#: they were locked (:func:`release_output_locks`)
_LOCKS: dict[tuple[int, int], int] = {}


def _lock(path: Path, what: str) -> None:
    """Lock the folder ``path`` for the rest of this command: an exclusive ``flock`` on the
    folder itself, held until :func:`release_output_locks` (or the process ends; forked
    workers share it). A folder this process already holds is not locked twice."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    except OSError as exc:
        raise ConfigError(f"{what} {path}: cannot open it ({exc.strerror or exc})") from None
    info = os.fstat(fd)
    key = (info.st_dev, info.st_ino)
    if key in _LOCKS:
        os.close(fd)
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        os.close(fd)
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
            raise ConfigError(f"{what} {path}: another ioext command is writing into this "
                              "folder now: wait for it to finish or choose another folder"
                              ) from None
        raise ConfigError(f"{what} {path}: cannot lock it ({exc.strerror or exc})") from None
    _LOCKS[key] = fd


def held_output_locks() -> int:
    """How many output folders this process holds locked (see :func:`release_output_locks`)."""
    return len(_LOCKS)


def release_output_locks(keep: int = 0) -> None:
    """Unlock the output folders locked after the first ``keep`` (the end of a command: the
    CLI passes :func:`held_output_locks` as it was when the command started)."""
    for key in list(_LOCKS)[keep:]:
        os.close(_LOCKS.pop(key))


def prepare_output_dir(path: str | Path, *, force: bool = False, create: bool = True,
                       what: str = "--out") -> Path:
    """Check (and create) an output folder before any work: the one output policy of ioext.

    A folder that already holds results is refused, so results are never mixed or overwritten
    silently; with ``force=True`` its previous contents are deleted first, but only when the
    folder carries the :data:`OUTPUT_MARKER` (a regular file, not a link) that this function
    writes into every folder it prepares (``--force`` never deletes files of a folder the tool
    did not create). An existing folder is locked for the rest of the command (:func:`_lock`):
    a second command preparing it meanwhile is refused.

    Parameters
    ----------
    path : the output folder (created with its parents when missing).
    force : replace the previous results of an ioext output folder.
    create : False only checks (call it before long work), True also empties and creates.
    what : how the user named the folder, for the messages (e.g. ``"--out"``).

    Returns
    -------
    Path
        ``path``, an empty (but for the marker) writable folder when ``create`` is True.

    Raises
    ------
    ConfigError
        One line naming the path: it is a file, lies under a file, is not writable, holds
        results (without ``force``, or not written by ioext) or another command writes into it.
    """
    path = Path(path)
    if os.path.lexists(path) and not path.is_dir():
        raise ConfigError(f"{what} {path}: exists and is not a folder")
    existing = _first_existing(path)
    if not existing.is_dir():
        raise ConfigError(f"{what} {path}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ConfigError(f"{what} {path}: {existing} is not writable (permission denied)")
    if existing == path:
        _lock(path, what)
        _check_contents(path, force, what)
    if not create:
        return path
    try:
        if existing != path:
            path.mkdir(parents=True, exist_ok=True)
            _lock(path, what)
            _check_contents(path, False, what)      # another command may have made it since
        elif force:
            for child in path.iterdir():
                if child.is_dir() and not child.is_symlink():
                    shutil.rmtree(child)
                else:
                    child.unlink()
        write_atomic(path / OUTPUT_MARKER, "written by ioext-pin; `--force` may replace the "
                                           "contents of this folder\n")
    except OSError as exc:
        raise ConfigError(f"{what} {path}: cannot prepare it ({exc.strerror or exc})") from None
    return path


def _check_contents(path: Path, force: bool, what: str) -> None:
    """Refuse the folder ``path`` when it holds results that may not be replaced."""
    if not _holds_results(path):
        return
    if not force:
        raise ConfigError(f"{what} {path}: folder is not empty (results of an earlier run?): "
                          "choose a new folder, or pass --force to replace its contents")
    if not _has_marker(path):
        raise ConfigError(f"{what} {path}: not empty and not written by ioext (no "
                          f"{OUTPUT_MARKER}): its files are not deleted, even with --force")


#: environment variable naming the base of the fresh output folders (commands without ``--out``)
RUNS_DIR_ENV = "IOEXT_RUNS_DIR"
#: their base when :data:`RUNS_DIR_ENV` is unset or empty (relative to the working directory)
DEFAULT_RUNS_DIR = "ioext-runs"


#: fresh folders made by :func:`fresh_output_dir` in this invocation (see
#: :func:`discard_unused_fresh_folders`)
_FRESH: list[Path] = []


def fresh_output_dir(command: str, subject: str) -> Path:
    """A new output folder ``<base>/<command>-<subject>-<UTC date-time>[-k]`` (created, with the
    :data:`OUTPUT_MARKER`), ``<base>`` = ``$IOEXT_RUNS_DIR`` or :data:`DEFAULT_RUNS_DIR`; the
    name passes through :func:`safe_name`. Two invocations never share one (``-k`` suffix)."""
    from datetime import datetime, timezone

    base = Path(os.environ.get(RUNS_DIR_ENV) or DEFAULT_RUNS_DIR)
    what = f"output folder (no --out given; base ${RUNS_DIR_ENV} or ./{DEFAULT_RUNS_DIR})"
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
    name = safe_name(f"{command}-{subject}")
    for k in range(1000):
        folder = base / (f"{name}-{stamp}" + (f"-{k}" if k else ""))
        if os.path.lexists(folder):                           # another invocation's
            continue
        prepare_output_dir(folder, create=False, what=what)   # the base: a file, unwritable
        try:
            folder.mkdir(parents=True)
        except FileExistsError:
            continue
        except OSError as exc:
            raise ConfigError(f"{what} {folder}: cannot create it ({exc.strerror or exc})"
                              ) from None
        _FRESH.append(folder)
        return prepare_output_dir(folder, what=what)
    raise ConfigError(f"{what} {base}: cannot create a fresh folder for {name}")


def discard_unused_fresh_folders() -> None:
    """Remove the fresh folders of this invocation (and the ``--out`` folders it created) that
    hold no results (the command failed before writing any): bad input leaves no empty folder
    behind."""
    while _FRESH:
        folder = _FRESH.pop()
        try:
            if folder.is_dir() and not _holds_results(folder):
                (folder / OUTPUT_MARKER).unlink(missing_ok=True)
                folder.rmdir()
        except OSError:
            pass                                   # not ours to force: leave it


def output_dir(out: str | Path | None, command: str, subject: str, *,
               force: bool = False) -> Path:
    """The output folder of ``ioext <command>``: ``out`` (``--out DIR``) through
    :func:`prepare_output_dir`, or without it a :func:`fresh_output_dir` for ``subject`` (the
    scenario's or platform's name), whose path is printed on stderr (stdout may be JSON)."""
    if out is not None:
        created = not os.path.lexists(out)
        folder = prepare_output_dir(out, force=force)
        if created:                       # made for this command: a typo leaves no folder
            _FRESH.append(folder)
        return folder
    folder = fresh_output_dir(command, subject)
    from ioext_pin.terminal import note

    note(f"ioext {command}: writing into {folder} (no --out given)")
    return folder


_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]+")


def safe_name(text: str, *, default: str = "unnamed", max_length: int = 80) -> str:
    """A file-name component made from untrusted ``text`` (e.g. a scenario's ``name``).

    Runs of characters other than letters, digits, ``._+-`` (path separators included) become
    ``_``; leading dots and underscores are dropped (no hidden names, no ``..``); the result is
    at most ``max_length`` characters, and ``default`` when nothing is left. Joined to a folder,
    it always names an entry directly inside that folder.
    """
    name = _UNSAFE.sub("_", str(text)).lstrip("._")[:max_length].rstrip("._")
    return name or default

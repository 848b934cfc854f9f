"""Reading the user's files (platform, scenario, envelope, study index, run archives): every
failure is one line.

:func:`read_text_file` turns a missing, unreadable, binary, non-UTF-8, oversized path, a folder
or a symbolic-link loop into a :class:`~ioext_pin.errors.ConfigError` naming the file;
:func:`parse_toml` / :func:`read_toml_file` add the TOML parse with the parser's line and column
and :func:`parse_json` the strict JSON parse, both refusing nesting deeper than
:data:`MAX_NESTING` (a hostile file must not exhaust the parser's or a validator's recursion).
:func:`read_npz_file` reads an NPZ archive of plain numeric or text arrays after checking its
table of contents: no pickled objects, each member's declared shape consistent with its size,
and the total uncompressed size bounded before anything is decompressed (a zip bomb or an
array header declaring terabytes is refused, not allocated).
"""

from __future__ import annotations

import errno
import math
import os
import stat
import tomllib
import zipfile
import zlib
from pathlib import Path
from typing import IO, Any

import numpy as np

from ioext_pin.errors import ConfigError

__all__ = ["MAX_TEXT_BYTES", "MAX_NESTING", "MAX_NPZ_BYTES", "missing_path_problem",
           "read_text_file", "check_nesting", "parse_toml", "read_toml_file", "parse_json",
           "read_npz_file"]

#: Largest text input accepted (bytes): configuration files are a few kB; this refuses
#: ``/dev/zero`` or a mistyped data file before reading it whole.
MAX_TEXT_BYTES = 16 * 2**20
#: Deepest nesting of tables and arrays accepted in a TOML or JSON input (the tool's own files
#: nest at most 4 levels).
MAX_NESTING = 32
#: Largest total uncompressed size of an NPZ input (bytes; a 1000 s run at 1 kHz is ~0.6 GB),
#: further capped by the machine's memory (:func:`ioext_pin.limits.machine_memory`).
MAX_NPZ_BYTES = 4 * 2**30


def _open_problem(exc: OSError) -> str:
    """What is wrong with a path that could not be opened for reading, in a few words."""
    if isinstance(exc, FileNotFoundError):
        return "no such file"
    if isinstance(exc, IsADirectoryError):
        return "is a folder, not a file"
    if isinstance(exc, NotADirectoryError):
        return "a parent of it is a file, not a folder"
    if isinstance(exc, PermissionError):
        return "permission denied (not readable)"
    if exc.errno == errno.ELOOP:
        return "symbolic-link loop (too many levels of symbolic links)"
    return f"cannot read it ({exc.strerror or exc})"


def missing_path_problem(path: str | Path) -> str:
    """Why ``path``, which does not exist as far as :meth:`Path.exists` is concerned, cannot be
    read: ``"no such file"``, ``"symbolic-link loop ..."``, ``"broken symbolic link"``, ..."""
    try:
        os.stat(path)
    except FileNotFoundError:
        return "broken symbolic link" if os.path.islink(path) else "no such file"
    except OSError as exc:
        return _open_problem(exc)
    return "no such file"


def read_text_file(path: str | Path, what: str, *, max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of the user's file ``path``.

    Parameters
    ----------
    path : the file (regular file, named pipe or device; at most ``max_bytes`` bytes).
    what : what the file is, for the message (e.g. ``"scenario file"``).

    Raises
    ------
    ConfigError
        ``<what> <path>: <problem>`` for a missing file, a folder, a path under a file, no read
        permission, a symbolic-link loop, more than ``max_bytes`` bytes, NUL bytes (binary data)
        or invalid UTF-8.
    """
    path = Path(path)
    where = f"{what} {path}"
    try:
        with open(path, "rb") as handle:
            data = handle.read(max_bytes + 1)
    except OSError as exc:
        raise ConfigError(f"{where}: {_open_problem(exc)}") from None
    if len(data) > max_bytes:
        raise ConfigError(f"{where}: larger than {max_bytes // 2**20} MiB: not a {what}")
    nul = data.find(b"\0")
    if nul >= 0:
        raise ConfigError(f"{where}: binary data (NUL byte at offset {nul}), expected UTF-8 text")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{where}: not UTF-8 text (invalid byte 0x{data[exc.start]:02x} at "
                          f"offset {exc.start})") from None


def _nesting(value: object) -> int:
    """Depth of nested tables (dicts) and arrays (lists) in ``value`` (0 for a scalar),
    computed without recursion."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        item, depth = stack.pop()
        children = (item.values() if isinstance(item, dict)
                    else item if isinstance(item, list) else None)
        if children is None:
            continue
        deepest = max(deepest, depth + 1)
        if deepest > MAX_NESTING:
            break
        stack.extend((child, depth + 1) for child in children)
    return deepest


def check_nesting(value: Any, where: str) -> Any:
    """``value`` (parsed TOML or JSON) when its tables and arrays nest at most
    :data:`MAX_NESTING` levels, else a :class:`ConfigError` naming ``where``."""
    if _nesting(value) > MAX_NESTING:
        raise ConfigError(f"{where}: tables and arrays nested deeper than {MAX_NESTING} levels")
    return value


def parse_toml(text: str, where: str) -> dict[str, Any]:
    """``tomllib.loads(text)`` with the nesting bounded (``where`` names the text in the
    message: ``"scenario file x.toml"``); :class:`tomllib.TOMLDecodeError` propagates so that
    each reader phrases it.

    Raises
    ------
    ConfigError
        Tables and arrays nested deeper than :data:`MAX_NESTING` levels (also when the parser's
        recursion gives up first).
    """
    try:
        data = tomllib.loads(text)
    except RecursionError:
        raise ConfigError(f"{where}: tables and arrays nested deeper than {MAX_NESTING} "
                          "levels") from None
    return check_nesting(data, where)


def read_toml_file(path: str | Path, what: str) -> dict[str, Any]:
    """The parsed TOML table of the user's file ``path`` (:func:`read_text_file` +
    :func:`parse_toml`).

    Raises
    ------
    ConfigError
        As :func:`read_text_file` and :func:`parse_toml`, or ``<what> <path>: invalid TOML:
        <parser message>``.
    """
    try:
        return parse_toml(read_text_file(path, what), f"{what} {path}")
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} {path}: invalid TOML: {exc}") from None


def parse_json(text: str, where: str) -> Any:
    """The strict JSON value of ``text`` (no ``NaN``/``Infinity``, nesting at most
    :data:`MAX_NESTING`).

    Raises
    ------
    ConfigError
        ``<where>: invalid JSON (<parser message>)`` or nesting too deep.
    """
    from ioext_pin.outputs import strict_json_loads

    try:
        data = strict_json_loads(text)
    except ValueError as exc:
        reason = str(exc).removeprefix("invalid JSON: ")
        raise ConfigError(f"{where}: invalid JSON ({reason})") from None
    except RecursionError:
        raise ConfigError(f"{where}: arrays and objects nested deeper than {MAX_NESTING} "
                          "levels") from None
    return check_nesting(data, where)


#: zip compression methods NumPy writes (``np.savez``: stored, ``np.savez_compressed``: deflate)
_NPZ_METHODS = (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED)
_NPY_HEADER_READERS = {(1, 0): np.lib.format.read_array_header_1_0,
                       (2, 0): np.lib.format.read_array_header_2_0}


def _npz_limit(max_bytes: int) -> int:
    from ioext_pin.limits import MEMORY_FRACTION, machine_memory

    return int(min(max_bytes, MEMORY_FRACTION * machine_memory()))


def _member_array(archive: zipfile.ZipFile, info: zipfile.ZipInfo) -> np.ndarray:
    """The array of one ``.npy`` member; its header is checked against the member's declared
    size before the data is decompressed."""
    with archive.open(info) as member:
        version = np.lib.format.read_magic(member)
        reader = _NPY_HEADER_READERS.get(version)
        if reader is None:
            raise ValueError(f"unsupported .npy format version {version}")
        shape, _, dtype = reader(member)
        if dtype.hasobject:
            raise ValueError("holds Python objects (pickled data is never loaded)")
        data_bytes = math.prod(shape) * dtype.itemsize
        if member.tell() + data_bytes != info.file_size:
            raise ValueError(f"declares shape {shape} of {dtype} ({data_bytes} bytes) but holds "
                             f"{info.file_size - member.tell()} bytes")
        member.seek(0)
        return np.lib.format.read_array(member, allow_pickle=False)


def _read_npz(handle: IO[bytes], max_bytes: int) -> dict[str, np.ndarray]:
    with zipfile.ZipFile(handle) as archive:
        members = archive.infolist()
        total = sum(info.file_size for info in members)
        if total > max_bytes:
            raise ValueError(f"{total} bytes uncompressed, more than the {max_bytes} bytes "
                             "accepted")
        arrays: dict[str, np.ndarray] = {}
        for info in members:
            name = info.filename
            if not name.endswith(".npy") or name[:-4] in arrays:
                raise ValueError(f"member {name!r} is not one .npy array")
            if info.compress_type not in _NPZ_METHODS or info.flag_bits & 0x1:
                raise ValueError(f"member {name!r} is encrypted or compressed in a way NumPy "
                                 "does not write")
            try:
                arrays[name[:-4]] = _member_array(archive, info)
            except ValueError as exc:
                raise ValueError(f"member {name!r} {exc}") from None
        return arrays


def read_npz_file(path: str | Path, what: str, *,
                  max_bytes: int | None = None) -> dict[str, np.ndarray]:
    """Every array of the user's NPZ archive ``path`` (as ``np.savez`` writes it), by name.

    The zip table of contents is checked before any data is decompressed: at most
    ``max_bytes`` (default :data:`MAX_NPZ_BYTES`; capped by the machine's memory) uncompressed
    in total, only ``.npy`` members, stored or deflated, each member's array header (shape,
    dtype) consistent with its declared size, no object arrays (pickles are never loaded).

    Raises
    ------
    ConfigError
        ``<path>: not a <what> (<problem>)`` for a missing or unreadable file, a folder, a
        symbolic-link loop, something that is not a zip archive, a truncated or corrupt one, a
        member as above.
    """
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            if not stat.S_ISREG(os.fstat(handle.fileno()).st_mode):
                raise ConfigError(f"{path}: not a {what} (not a regular file)")
            return _read_npz(handle, _npz_limit(MAX_NPZ_BYTES if max_bytes is None
                                                else max_bytes))
    except OSError as exc:
        raise ConfigError(f"{path}: not a {what} ({_open_problem(exc)})") from None
    except (zipfile.BadZipFile, zlib.error, EOFError, ValueError, SyntaxError) as exc:
        problem = str(exc) or type(exc).__name__
        raise ConfigError(f"{path}: not a {what} ({problem})") from None

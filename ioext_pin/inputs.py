"""Reading the user's text files (platform, scenario, envelope): every failure is one line.

:func:`read_text_file` turns a missing, unreadable, binary, non-UTF-8, oversized path or a folder
into a :class:`~ioext_pin.errors.ConfigError` naming the file; :func:`read_toml_file` adds the
TOML parse with the parser's line and column.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from ioext_pin.errors import ConfigError

__all__ = ["MAX_TEXT_BYTES", "read_text_file", "read_toml_file"]

#: Largest text input accepted (bytes): configuration files are a few kB; this refuses
#: ``/dev/zero`` or a mistyped data file before reading it whole.
MAX_TEXT_BYTES = 16 * 2**20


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
        permission, more than ``max_bytes`` bytes, NUL bytes (binary data) or invalid UTF-8.
    """
    path = Path(path)
    where = f"{what} {path}"
    try:
        with open(path, "rb") as handle:
            data = handle.read(max_bytes + 1)
    except FileNotFoundError:
        raise ConfigError(f"{where}: no such file") from None
    except IsADirectoryError:
        raise ConfigError(f"{where}: is a folder, not a file") from None
    except NotADirectoryError:
        raise ConfigError(f"{where}: a parent of it is a file, not a folder") from None
    except PermissionError:
        raise ConfigError(f"{where}: permission denied (not readable)") from None
    except OSError as exc:
        raise ConfigError(f"{where}: cannot read it ({exc.strerror or exc})") from None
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


def read_toml_file(path: str | Path, what: str) -> dict[str, object]:
    """The parsed TOML table of the user's file ``path`` (:func:`read_text_file` + tomllib).

    Raises
    ------
    ConfigError
        As :func:`read_text_file`, or ``<what> <path>: invalid TOML: <parser message>``.
    """
    text = read_text_file(path, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} {path}: invalid TOML: {exc}") from None
    except RecursionError:  # tomllib recurses once per nesting level
        raise ConfigError(f"{what} {path}: invalid TOML: arrays or tables nested too deeply") \
            from None

"""Values read from the artifacts as the plain text the report shows: rounded numbers
(:mod:`ioext_pin.formatting`), absolute paths made relative to the output folder, long values
cut; and the tolerant getters the section readers use on JSON of unknown shape (a missing key or
a value of the wrong type reads as ``?``, never as an error)."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any, TypeGuard

from ioext_pin.formatting import format_number

__all__ = ["relative_text", "cut", "is_number", "is_complex_list", "json_text", "text", "num",
           "get", "as_dict", "as_list", "numbers"]

_MAX_TEXT = 4000            # characters of one value shown (longer: cut, with "...")

#: an absolute path inside a message: starts the text or follows a space, quote, ``=``, ``(``
#: or ``:``, and has at least two components (``a)/b`` in a formula is not one)
_ABSOLUTE = re.compile(r"""(?:(?<=[\s'"=(:])|^)/[\w.+-]+(?:/[\w.+-]+)+""")
#: JSON fields that hold a file or folder path (or a command line naming some): the only values
#: whose absolute paths are rewritten; every other string is shown as it is
_PATH_KEYS = frozenset({"file", "files", "urdf", "source", "path", "paths", "folder", "out",
                        "platform",
                        "command", "report", "npz", "json", "html", "png", "csv"})


def _is_path_key(key: str) -> bool:
    """Whether JSON field ``key`` holds paths (:data:`_PATH_KEYS`, or ``*_file``, ``*_path``,
    ``*_source``, ``*_dir``)."""
    return key in _PATH_KEYS or key.endswith(("_file", "_path", "_source", "_dir", "_folder"))


def relative_text(text: str, out: Path) -> str:
    """``text`` with absolute paths made relative to ``out`` (outside it: the file name only).
    Only for path fields and messages (:data:`_ABSOLUTE`), never formulas."""
    root = out.resolve()

    def replace(match: re.Match[str]) -> str:
        path = Path(match.group(0))
        try:
            return str(path.relative_to(root)) or "."
        except ValueError:
            return path.name
    return _ABSOLUTE.sub(replace, text)


def cut(text: str) -> str:
    """``text``, cut to the longest value the report shows (with ``...``)."""
    return text if len(text) <= _MAX_TEXT else text[:_MAX_TEXT] + "..."


def is_number(value: Any) -> TypeGuard[int | float]:
    """Whether ``value`` is a JSON number (not a boolean)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def is_complex_list(value: Any) -> TypeGuard[list[list[float]]]:
    """Whether ``value`` is a non-empty list of ``[re, im]`` pairs (poles, zeros)."""
    return (isinstance(value, list) and bool(value) and all(
        isinstance(v, list) and len(v) == 2 and all(is_number(c) for c in v) for v in value))


def json_text(value: Any) -> str:
    """``value`` as its (cut) JSON text; ``?`` when it is not JSON."""
    try:
        return cut(json.dumps(value))
    except (TypeError, ValueError, RecursionError):
        return "?"


def text(value: Any, out: Path, key: str = "", default: str = "?") -> str:
    """A scalar read from an artifact as plain text (rounded numbers, relative paths); other
    JSON values as their JSON text; ``default`` for null/absent."""
    if value is None:
        return default
    if isinstance(value, bool):
        return json.dumps(value)
    if isinstance(value, float):
        return format_number(value, key)
    if isinstance(value, int):
        return json_text(value)
    if isinstance(value, str):
        return cut(relative_text(value, out) if _is_path_key(key) else value)
    return json_text(value)


def num(data: Any, key: str, scale: float = 1.0) -> str:
    """``data[key]`` (times ``scale``) rounded by :func:`format_number`; ``?`` when absent."""
    value = data.get(key) if isinstance(data, dict) else None
    if not is_number(value):
        return "?"
    try:
        return format_number(scale * float(value), key)
    except OverflowError:                        # an integer beyond float
        return "?"


def get(data: Any, *keys: str) -> Any:
    """``data[k1][k2]...``; ``None`` where a level is not an object."""
    for key in keys:
        if not isinstance(data, dict):
            return None
        data = data.get(key)
    return data


def as_dict(value: Any) -> dict[str, Any]:
    """``value`` when it is an object, else ``{}``."""
    return value if isinstance(value, dict) else {}


def as_list(value: Any) -> list[Any]:
    """``value`` when it is a list, else ``[]``."""
    return value if isinstance(value, list) else []


def numbers(value: Any) -> list[float] | None:
    """``value`` as a list of numbers; None when it is not one."""
    if isinstance(value, list) and all(is_number(v) for v in value):
        return [float(v) for v in value]
    return None

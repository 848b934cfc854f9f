"""JSON and CSV data as the plain *views* the report template's ``show`` macro draws
(``templates/report.html.j2``): ``{"text": str} | {"inline": [view]} | {"pairs": [[key,
view]]} | {"table": [[key, view]]} | {"rows": {"keys": [...], "rows": [[view]]}} | {"items":
[view]}``. Every string in a view is plain text (the template escapes it)."""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

from ioext_pin.folder_files import read_regular
from ioext_pin.formatting import format_complex
from ioext_pin.report.text import cut, is_complex_list, json_text, text

__all__ = ["view", "table_view", "csv_view"]

_MAX_CSV_ROWS = 40
_MAX_DEPTH = 8              # JSON nested deeper is shown as its JSON text


def view(value: Any, out: Path, key: str = "", depth: int = 0) -> dict[str, Any]:
    """A JSON value as the plain data the template's ``show`` macro draws (see the template):
    short scalars lists and flat objects inline, the rest as (nested) tables."""
    if depth > _MAX_DEPTH or not isinstance(value, (list, dict)):
        return {"text": text(value, out, key, default="null") if depth <= _MAX_DEPTH
                else json_text(value)}
    if key.endswith(("poles", "zeros", "nonminimum_phase", "marginal", "eigenvalue")) \
            and is_complex_list(value):
        return {"text": format_complex(value)}
    if isinstance(value, list) and len(value) <= 12 and all(
            not isinstance(v, dict) for v in value):
        return {"inline": [view(v, out, key, depth + 1) for v in value]}
    if isinstance(value, dict) and len(value) <= 24 and all(
            not isinstance(v, (dict, list)) for v in value.values()):
        return {"pairs": [(str(k), view(v, out, str(k), depth + 1)) for k, v in value.items()]}
    return table_view(value, out, depth, key)


def table_view(data: Any, out: Path, depth: int = 0, key: str = "") -> dict[str, Any]:
    """A key/value table of a JSON value (nested objects as nested tables); ``key``: the field
    holding it (its list items keep it: paths stay recognisable)."""
    if isinstance(data, dict):
        return {"table": [(str(k), view(v, out, str(k), depth + 1)) for k, v in data.items()]}
    if isinstance(data, list) and data and all(isinstance(row, dict) for row in data):
        keys = list(dict.fromkeys(str(k) for row in data for k in row))
        return {"rows": {"keys": keys, "rows": [[view(row.get(k, ""), out, k, depth + 1)
                                                 for k in keys] for row in data]}}
    if isinstance(data, list):
        return {"items": [view(v, out, key, depth + 1) for v in data]}
    return view(data, out, key, depth)


def csv_view(path: Path, out: Path) -> tuple[dict[str, Any] | str, int]:
    """The first rows of a CSV file as a table view (and how many rows are left out), or a
    plain-text note when it cannot be read."""
    data = read_regular(path, out)
    try:
        rows = list(csv.reader(io.StringIO(data.decode("utf-8"), newline=""))) if data else None
    except (UnicodeDecodeError, csv.Error):
        rows = None
    if rows is None:
        return "not readable", 0
    if not rows:
        return "empty", 0

    def cell(value: str, key: str) -> dict[str, Any]:
        if value in ("", "True", "False"):
            return {"text": cut(value)}
        try:
            return view(float(value), out, key)
        except ValueError:
            return view(value, out)
    head = rows[0]
    body = [[cell(c, k) for c, k in zip(row, head)] for row in rows[1:_MAX_CSV_ROWS + 1]]
    return {"rows": {"keys": [cut(k) for k in head], "rows": body}}, max(
        0, len(rows) - 1 - _MAX_CSV_ROWS)

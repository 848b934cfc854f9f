"""Short representations for notebooks: one line for ``repr()``, a small table for Jupyter.

:func:`one_line` gives ``Kind(title: key value, key value)`` (strings from user files through
:func:`ioext_pin.escape.printable`, numbers through :func:`ioext_pin.formatting.format_value`);
:func:`html_table` renders the same facts, and optionally a table, through the autoescaped
Jinja2 template ``templates/table.html.j2`` (:func:`ioext_pin.html_pages.render_page`), so a
platform name is always text, never markup. The objects users hold in a notebook (problem,
platform, check report, run, margins) build their ``__repr__`` and ``_repr_html_`` from these.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ioext_pin.escape import printable
from ioext_pin.formatting import format_value

__all__ = ["Row", "text", "one_line", "html_table"]

#: one fact: a label and its value (a scalar, or a sequence of scalars)
Row = tuple[str, object]


def text(value: object, key: str = "") -> str:
    """A value as a reader sees it: numbers by :func:`format_value` (numpy scalars too),
    sequences joined by ``", "``, strings made printable."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, (list, tuple, np.ndarray)):
        return ", ".join(text(v, key) for v in value)
    return printable(format_value(value, key))


def one_line(kind: str, title: str, facts: Sequence[Row]) -> str:
    """``Kind(title: key value, key value)`` (no fact: ``Kind(title)``)."""
    body = "; ".join(f"{key} {text(value, key)}" for key, value in facts)
    return f"{kind}({printable(title)}{': ' + body if body else ''})"


def html_table(title: str, rows: Sequence[Row], *, columns: Sequence[str] = (),
               table: Sequence[Sequence[object]] = ()) -> str:
    """An HTML fragment: ``title``, the facts ``rows`` (label, value) and, with ``columns``, a
    table with one row per entry of ``table`` (autoescaped)."""
    from ioext_pin.html_pages import render_page

    return render_page("table.html.j2", {
        "title": printable(title), "rows": [(key, text(value, key)) for key, value in rows],
        "columns": [printable(c) for c in columns],
        "table": [[text(v, str(c)) for v, c in zip(row, columns)] for row in table]})

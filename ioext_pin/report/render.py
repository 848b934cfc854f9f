"""The report page: the sections' parts (:mod:`ioext_pin.report.sections`) and the first screen
(:mod:`ioext_pin.report.stages`) turned into the plain data that ``templates/report.html.j2``
shows (:func:`report_data`), and the page written (:func:`build_report`). Figures are embedded
(data URIs), links are relative to the report's folder; every string is plain text, escaped by
the template."""

from __future__ import annotations

import datetime
import os
import shlex
from pathlib import Path
from typing import Any

from ioext_pin.errors import ConfigError
from ioext_pin.folder_files import read_regular, regular_file
from ioext_pin.formatting import format_number
from ioext_pin.pipeline import STAGE_LOG, stage
from ioext_pin.report.captions import figure_caption
from ioext_pin.report.images import png_uri, thumbnail
from ioext_pin.report.part import read_json
from ioext_pin.report.sections import Section, sections_for
from ioext_pin.report.stages import first_screen, stage_commands
from ioext_pin.report.views import csv_view, table_view

__all__ = ["REPORT_NAME", "report_data", "build_report", "has_results", "missing_sections"]

#: the report's file name in the output folder (the report stage's file)
REPORT_NAME = stage("report").shown()


def _href(path: Path, base: Path) -> str:
    """The link to ``path`` from a page in folder ``base``: relative, URL-quoted."""
    from urllib.parse import quote

    return quote(Path(os.path.relpath(path.resolve(), base.resolve())).as_posix())


def _data_entry(path: Path, out: Path, base: Path) -> dict[str, Any]:
    """A data file for the template: ``name``, ``href`` and, for JSON/CSV, the ``body`` (a
    view, or a plain-text note) with ``more`` rows left out."""
    entry: dict[str, Any] = {"name": str(path.relative_to(out)), "href": _href(path, base),
                             "body": None, "more": 0}
    if path.suffix == ".json":
        data = read_json(path, out)
        entry["body"] = table_view(data, out) if data is not None else "not readable"
    elif path.suffix == ".csv":
        entry["body"], entry["more"] = csv_view(path, out)
    return entry


def has_results(out_dir: str | Path) -> bool:
    """Whether ``out_dir`` holds any part of the report or a demo's stage log."""
    out = Path(out_dir)
    return regular_file(out / STAGE_LOG, out) or len(missing_sections(out)) < len(
        sections_for(out))


def missing_sections(out_dir: str | Path) -> list[Section]:
    """The sections whose artifacts are not in ``out_dir``."""
    return [s for s in sections_for(Path(out_dir)) if s.render(Path(out_dir)) is None]


def report_data(out_dir: str | Path, base: str | Path) -> dict[str, Any]:
    """Everything the report shows, as plain data for ``templates/report.html.j2``.

    Parameters
    ----------
    out_dir : folder holding the artifacts.
    base : folder the report is written to (its links are relative to it).

    Returns
    -------
    dict
        ``folder``, ``stamp``, ``where``, ``report_command``, ``summary`` (``verdict``,
        ``facts`` (label, value) pairs, ``thumbs``, ``missing`` titles) and ``sections``: per
        section ``key``, ``title``, ``needs``, ``command``, ``missing`` and, when present, its
        ``figures`` (``name``, ``href``, ``uri``), ``reading`` lines, ``problems``, ``forms``,
        ``pages`` and ``data`` entries. Every string is plain text (the template escapes it).
    """
    out, base = Path(out_dir), Path(base)
    commands = stage_commands(out)
    where = "this folder"
    if base.resolve() != out.resolve():     # the report elsewhere: its own line says where
        commands["report"] += " --out " + shlex.quote(os.path.relpath(base.resolve(),
                                                                      out.resolve()))
        where = f"the artifacts folder {os.path.relpath(out.resolve(), base.resolve())}"
    sections: list[dict[str, Any]] = []
    facts: list[tuple[str, str]] = []
    thumbs: list[dict[str, str]] = []
    missing: list[str] = []
    verdict = "not checked"
    for section in sections_for(out):
        entry: dict[str, Any] = {
            "key": section.key, "title": section.title, "needs": section.needs,
            "command": " && ".join(commands[key] for key in section.stages)}
        sections.append(entry)
        part = section.render(out)
        entry["missing"] = part is None
        if part is None:
            missing.append(section.title)
            continue
        facts += part.facts
        verdict = dict(part.facts).get("verdict (Theorem 1)", verdict)
        pictures = [(path, read_regular(path, out)) for path in part.figures]
        part.problems += [f"could not read {path.relative_to(out)}"
                          for path, data in pictures if data is None]
        figures = [{"name": str(path.relative_to(out)), "href": _href(path, base),
                    "uri": png_uri(data), "caption": figure_caption(path)}
                   for path, data in pictures if data is not None]
        first = next((data for _, data in pictures if data is not None), None)
        small = thumbnail(first) if first is not None else None
        if small is not None:
            thumbs.append({"key": section.key, "title": section.title, "uri": png_uri(small)})
        elif first is not None:
            part.problems.append(f"{figures[0]['name']}: not an image")
        entry |= {"figures": figures, "reading": [line for line in part.reading if line],
                  "problems": part.problems, "forms": part.forms,
                  "pages": [{"name": p.stem, "href": _href(p, base)} for p in part.pages],
                  "data": [_data_entry(p, out, base) for p in part.data]}
    return {"folder": out.resolve().name,
            "stamp": datetime.datetime.now().isoformat(timespec="seconds"),
            "where": where, "report_command": commands["report"],
            "summary": first_screen(out, facts) | {"verdict": verdict, "thumbs": thumbs,
                                                    "missing": missing},
            "alone": _alone_note(out),
            "sections": sections}


def _folder_size(out: Path) -> int:
    """Bytes of the regular files under ``out`` (links not followed)."""
    total = 0
    for root, dirs, files in os.walk(out, followlinks=False):
        for name in files:
            path = Path(root) / name
            if not path.is_symlink():
                try:
                    total += path.stat().st_size
                except OSError:
                    continue
    return total


def _alone_note(out: Path) -> str:
    """What to send: the page embeds its figures, but the playback and data links need the
    folder."""
    size = _folder_size(out) / 1e6
    return (f"The figures are embedded in this page; the playback and the data links open files "
            f"of the folder {out.resolve().name} ({format_number(size)} MB): to share the "
            "report, send the whole folder, not report.html alone.")


def build_report(out_dir: str | Path, path: str | Path | None = None) -> Path:
    """Write the one-page report for the artifacts in ``out_dir``.

    Parameters
    ----------
    out_dir : folder holding the artifacts (see :mod:`ioext_pin.report`).
    path : report file; default ``out_dir/report.html``. Elsewhere, its links stay relative
        (from the report's folder to the artifacts). Written atomically: a link at ``path`` is
        replaced, never written through.

    Returns
    -------
    The report's path. Missing parts are listed in the report with the command producing them.

    Raises
    ------
    ConfigError
        ``out_dir`` is not a folder.
    """
    from ioext_pin.html_pages import render_page
    from ioext_pin.outputs import write_atomic

    out = Path(out_dir)
    if not out.is_dir():
        raise ConfigError(f"{out}: no such output folder (run `ioext demo --out {out}` first)")
    path = out / REPORT_NAME if path is None else Path(path)
    return write_atomic(path, render_page("report.html.j2", report_data(out, path.parent)))

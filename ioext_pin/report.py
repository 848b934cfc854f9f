"""The one-page HTML report, assembled from the artifacts other commands write into a folder.

Expected layout of the output folder (each part is optional; a missing part is named in the
report together with the command that produces it; the commands are the stages of
:mod:`ioext_pin.pipeline`, which ``ioext demo`` runs)::

    check.json                        ioext check --json > DIR/check.json
    maps/*.png, maps/closed_form.json ioext map --x phi --y theta --out DIR/maps
    mount/mount.json, mount/*.png     ioext map --mount --out DIR/mount
    verify/verify.json, verify/*.png  ioext verify --out DIR/verify
    scenario1/*.{png,json,csv}        ioext simulate scenario1 --study --out DIR/scenario1
    scenario2/*.{png,json,csv,npz}    ioext simulate scenario2 --study --out DIR/scenario2
    playback.html                     ioext play DIR/scenario2/*.npz --html DIR/playback.html

Figures are embedded (data URIs), tables are rendered from the JSON/CSV beside them, and the
playback is shown in an iframe that loads ``playback.html`` from the same folder.
"""

from __future__ import annotations

import base64
import csv
import datetime
import html
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ioext_pin.errors import ConfigError
from ioext_pin.pipeline import stage

__all__ = ["Section", "SECTIONS", "build_report", "missing_sections", "REPORT_NAME"]

REPORT_NAME = "report.html"
_MAX_CSV_ROWS = 40
_MAX_OPEN_ROWS = 12       # longer JSON tables start collapsed


@dataclass(frozen=True)
class Section:
    """One part of the report.

    Attributes
    ----------
    key : anchor name.
    title : heading.
    stages : keys of the :mod:`ioext_pin.pipeline` stages that regenerate the part.
    needs : description of the files the part is built from (shown when they are missing).
    render : ``render(out_dir) -> html | None``; ``None`` when the files are missing.
    """

    key: str
    title: str
    stages: tuple[str, ...]
    needs: str
    render: Callable[[Path], str | None]

    def command(self, out: str | Path) -> str:
        """The command line that regenerates this part into output folder ``out``."""
        return " && ".join(stage(key).command(out) for key in self.stages)


# --------------------------------------------------------------------------- rendering helpers

def _esc(value: Any) -> str:
    return html.escape(str(value))


def _number(value: float) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def _inline(value: Any) -> str:
    """A compact one-cell rendering of a JSON value."""
    if isinstance(value, bool) or value is None:
        return _esc(json.dumps(value))
    if isinstance(value, (int, float)):
        return _esc(_number(value))
    if isinstance(value, str):
        return _esc(value)
    if isinstance(value, list):
        if value and all(isinstance(v, list) and len(v) == 2 and
                         all(isinstance(c, (int, float)) for c in v) for v in value):
            return _esc(", ".join(f"{_number(re)}{'+' if im >= 0 else '-'}{_number(abs(im))}j"
                                  for re, im in value))   # [re, im] pairs: complex numbers
        if len(value) <= 12 and all(not isinstance(v, (dict, list)) for v in value):
            return _esc("[" + ", ".join(_number(v) if isinstance(v, float) else str(v)
                                        for v in value) + "]")
    if isinstance(value, dict) and len(value) <= 24 and all(
            not isinstance(v, (dict, list)) for v in value.values()):
        return ", ".join(f"{_esc(k)} = {_inline(v)}" for k, v in value.items())
    return _json_table(value)


def _json_table(data: Any) -> str:
    """A key/value table of a JSON object (nested objects as nested tables)."""
    if isinstance(data, dict):
        rows = "".join(f"<tr><th>{_esc(k)}</th><td>{_inline(v)}</td></tr>" for k, v in data.items())
        return f'<table class="kv">{rows}</table>'
    if isinstance(data, list):
        if data and all(isinstance(row, dict) for row in data):
            keys = list(dict.fromkeys(k for row in data for k in row))
            head = "".join(f"<th>{_esc(k)}</th>" for k in keys)
            body = "".join("<tr>" + "".join(f"<td>{_inline(row.get(k, ''))}</td>" for k in keys)
                           + "</tr>" for row in data)
            table = f"<table><tr>{head}</tr>{body}</table>"
            if len(data) > _MAX_OPEN_ROWS:
                return f"<details><summary>{len(data)} rows</summary>{table}</details>"
            return table
        return "<ul>" + "".join(f"<li>{_inline(v)}</li>" for v in data) + "</ul>"
    return _inline(data)


def _read_json(path: Path) -> tuple[Any, str | None]:
    try:
        return json.loads(path.read_text()), None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        return None, f'<p class="bad">could not read {_esc(path.name)}: {_esc(exc)}</p>'


def _figure(path: Path, out: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    name = _esc(path.relative_to(out))
    return (f'<figure><img alt="{name}" src="data:image/png;base64,{data}">'
            f"<figcaption>{name}</figcaption></figure>")


def _figures(folder: Path, out: Path) -> str:
    return "".join(_figure(p, out) for p in sorted(folder.glob("*.png")))


def _csv_table(path: Path) -> str:
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        return f'<p class="bad">could not read {_esc(path.name)}: {_esc(exc)}</p>'
    if not rows:
        return f"<p>{_esc(path.name)} is empty</p>"
    head = "".join(f"<th>{_esc(c)}</th>" for c in rows[0])
    body = "".join("<tr>" + "".join(f"<td>{_esc(c)}</td>" for c in row) + "</tr>"
                   for row in rows[1:_MAX_CSV_ROWS + 1])
    more = (f"<p>... {len(rows) - 1 - _MAX_CSV_ROWS} more rows in {_esc(path.name)}</p>"
            if len(rows) - 1 > _MAX_CSV_ROWS else "")
    return f"<h4>{_esc(path.name)}</h4><table><tr>{head}</tr>{body}</table>{more}"


def _runs_table(runs: list[dict[str, Any]]) -> str:
    """The ``ioext simulate --json`` summary: one row per run, errors per output."""
    outputs = list(dict.fromkeys(o for r in runs for o in (r.get("errors") or {})))
    head = ("<tr><th>controller</th><th>status</th><th>t_end (s)</th><th>peak contact (N)</th>"
            + "".join(f"<th>|e| {_esc(o)} mean / std / last 10 s</th>" for o in outputs) + "</tr>")
    body = ""
    for r in runs:
        cells = [r.get("controller", ""), r.get("status", ""), r.get("t_end", ""),
                 r.get("peak_contact_force", "")]
        row = "".join(f"<td>{_inline(c)}</td>" for c in cells)
        for o in outputs:
            e = (r.get("errors") or {}).get(o, {})
            row += "<td>" + " / ".join(_inline(e.get(k, "")) for k in
                                       ("mean", "std", "mean_last_10s")) + "</td>"
        body += f"<tr>{row}</tr>"
    return f"<table>{head}{body}</table>"


def _json_block(path: Path) -> str:
    data, error = _read_json(path)
    if error:
        return error
    if isinstance(data, dict) and isinstance(data.get("runs"), list):
        rest = {k: v for k, v in data.items() if k != "runs"}
        return (f"<h4>{_esc(path.name)}</h4>" + _runs_table(data["runs"])
                + (_json_table(rest) if rest else ""))
    return f"<h4>{_esc(path.name)}</h4>" + _json_table(data)


# --------------------------------------------------------------------------- sections

def _check(out: Path) -> str | None:
    path = out / "check.json"
    if not path.is_file():
        return None
    data, error = _read_json(path)
    if error:
        return error
    verdict = str(data.get("verdict", "unknown")) if isinstance(data, dict) else "unknown"
    css = "good" if verdict == "satisfied" else "bad"
    return f'<p class="verdict {css}">verdict: {_esc(verdict)}</p>' + _json_table(data)


def _maps(out: Path) -> str | None:
    folder = out / "maps"
    if not folder.is_dir() or not any(folder.glob("*.png")) and not any(folder.glob("*.json")):
        return None
    more = [out / "maps_thrust"] if (out / "maps_thrust").is_dir() else []
    parts = []
    closed = folder / "closed_form.json"
    if closed.is_file():
        parts.append("<h3>Closed forms</h3>" + _json_block(closed))
    else:
        parts.append(f'<p class="bad">closed forms missing ({_esc(closed.relative_to(out))})</p>')
    parts += [_json_block(p) for p in sorted(folder.glob("*.json")) if p != closed]
    parts += [_figures(f, out) for f in [folder, *more]]
    parts += [f'<p><a href="{_esc(p.relative_to(out))}">{_esc(p.relative_to(out))}</a></p>'
              for f in [folder, *more] for p in sorted(f.glob("*.html"))]
    return "".join(parts)


def _folder(name: str, required: str) -> Callable[[Path], str | None]:
    """Renderer of a folder holding ``required`` (JSON) and figures, with links to its pages."""
    def render(out: Path) -> str | None:
        folder = out / name
        path = folder / required
        if not path.is_file():
            return None
        links = [f'<p><a href="{_esc(p.relative_to(out))}">{_esc(p.relative_to(out))}</a></p>'
                 for p in sorted(folder.glob("*.html"))]
        return _json_block(path) + _figures(folder, out) + "".join(links)
    return render


def _scenario(name: str) -> Callable[[Path], str | None]:
    def render(out: Path) -> str | None:
        folder = out / name
        files = [p for p in sorted(folder.glob("*")) if p.suffix in (".png", ".json", ".csv")] \
            if folder.is_dir() else []
        if not files:
            return None
        parts = [_json_block(p) for p in files if p.suffix == ".json"]
        parts += [_csv_table(p) for p in files if p.suffix == ".csv"]
        parts.append(_figures(folder, out))
        runs = sorted(folder.glob("*.npz"))
        if runs:
            parts.append("<p>run files: " + ", ".join(
                f'<a href="{_esc(p.relative_to(out))}">{_esc(p.name)}</a>' for p in runs) + "</p>")
        return "".join(parts)

    return render


def _playback(out: Path) -> str | None:
    if not (out / "playback.html").is_file():
        return None
    return ('<iframe class="playback" src="playback.html" title="playback"></iframe>'
            '<p><a href="playback.html">open the playback on its own page</a> '
            "(self-contained: works offline)</p>")


SECTIONS: tuple[Section, ...] = (
    Section("check", "Condition check (Theorem 1)", ("check",), "check.json", _check),
    Section("maps", "Singularity maps and closed forms", ("maps", "maps_thrust"),
            "maps/*.png, maps/closed_form.json, maps_thrust/*.png", _maps),
    Section("mount", "Where to mount the auxiliary rotors", ("mount",),
            "mount/mount.json, mount/*.png", _folder("mount", "mount.json")),
    Section("verify", "Verification (linearization, poles, robustness, zeros)", ("verify",),
            "verify/verify.json, verify/*.png", _folder("verify", "verify.json")),
    Section("scenario1", "Scenario 1: Lissajous path and robustness", ("scenario1",),
            "scenario1/*.png|json|csv", _scenario("scenario1")),
    Section("scenario2", "Scenario 2: wall contact, Quad vs Quad-IO", ("scenario2",),
            "scenario2/*.png|json|csv", _scenario("scenario2")),
    Section("playback", "Playback (Scenario 2)", ("playback",), "playback.html", _playback),
)

_STYLE = """
body { font-family: sans-serif; max-width: 1100px; margin: 1em auto; padding: 0 1em; color: #222; }
h2 { border-bottom: 1px solid #ccc; padding-bottom: 0.2em; margin-top: 1.6em; }
code, pre { background: #f4f4f4; padding: 0.1em 0.3em; border-radius: 3px; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.9em; }
th, td { border: 1px solid #ddd; padding: 0.2em 0.5em; text-align: left; vertical-align: top; }
table.kv th { background: #fafafa; }
figure { display: inline-block; margin: 0.5em; max-width: 100%; }
figure img { max-width: 100%; }
figcaption { font-size: 0.8em; color: #666; }
.verdict { font-size: 1.3em; font-weight: bold; }
.good { color: #1a7f37; } .bad { color: #b42318; }
.missing { background: #fff6e5; border-left: 4px solid #f0a020; padding: 0.4em 0.8em; }
.regen { font-size: 0.85em; color: #555; }
iframe.playback { width: 100%; height: 560px; border: 1px solid #ccc; }
"""


def missing_sections(out_dir: str | Path) -> list[Section]:
    """The sections whose artifacts are not in ``out_dir``."""
    return [s for s in SECTIONS if s.render(Path(out_dir)) is None]


def build_report(out_dir: str | Path, path: str | Path | None = None) -> Path:
    """Write the one-page report for the artifacts in ``out_dir``.

    Parameters
    ----------
    out_dir : folder holding the artifacts (see the module docstring).
    path : report file; default ``out_dir/report.html``.

    Returns
    -------
    The report's path. Missing parts are listed in the report with the command producing them.

    Raises
    ------
    ConfigError
        ``out_dir`` is not a folder.
    """
    out = Path(out_dir)
    if not out.is_dir():
        raise ConfigError(f"{out}: no such output folder (run `ioext demo --out {out}` first)")
    path = out / REPORT_NAME if path is None else Path(path)
    body, missing = [], []
    for section in SECTIONS:
        command = section.command(out)
        content = section.render(out)
        if content is None:
            missing.append(section.title)
            content = (f'<p class="missing">missing: {_esc(section.needs)} in {_esc(out)}; '
                       f"produce it with <code>{_esc(command)}</code></p>")
        body.append(f'<section id="{section.key}"><h2>{_esc(section.title)}</h2>'
                    f'<p class="regen">regenerate: <code>{_esc(command)}</code></p>{content}</section>')
    stamp = datetime.datetime.now().isoformat(timespec="seconds")
    summary = ("all parts present" if not missing
               else "missing: " + ", ".join(_esc(m) for m in missing))
    toc = " | ".join(f'<a href="#{s.key}">{_esc(s.title.split(":")[0])}</a>' for s in SECTIONS)
    page = (f'<!DOCTYPE html><html><head><meta charset="utf-8"><title>ioext-pin report</title>'
            f"<style>{_STYLE}</style></head><body><h1>ioext-pin report</h1>"
            f"<p>{_esc(out.resolve())}, {stamp}. {summary}.</p><p>{toc}</p>"
            f'<p class="regen">regenerate this page: <code>ioext report --out {_esc(out)}</code></p>'
            + "".join(body) + "</body></html>")
    path.write_text(page, encoding="utf-8")
    return path

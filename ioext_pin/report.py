"""The one-page HTML report, assembled from the artifacts other commands write into a folder.

Expected layout of the output folder (each part is optional; a missing part is named in the
report together with the command that produces it; the commands are the stages of
:mod:`ioext_pin.pipeline`, which ``ioext demo`` runs)::

    check.json                        ioext check --json > DIR/check.json
    maps/*.png, maps/closed_form.json ioext map --x phi --y theta --out DIR/maps --force
    mount/mount.json, mount/*.png     ioext map --mount --out DIR/mount --force
    verify/verify.json, verify/*.png  ioext verify --out DIR/verify --force
    scenario1/*.{png,json,csv}        ioext simulate scenario1 --study --out DIR/scenario1 --force
    scenario2/*.{png,json,csv,npz}    ioext simulate scenario2 --study --out DIR/scenario2 --force
    playback.html                     ioext play DIR/scenario2/*.npz --html DIR/playback.html
    logs/stages.json                  written by ``ioext demo``: which arguments each stage used

The page opens with a summary (verdict, the numbers that matter, a thumbnail per section); each
section leads with its figures and a short reading computed from the data; the data files are
collapsed behind ``<details>`` and linked. Figures are embedded (data URIs); the playback is an
iframe loading ``playback.html``. Paths are shown relative to the folder (files outside it by
their name only) and the regenerate lines are meant to be run from inside it; a report written
elsewhere (``ioext report DIR --out OTHER``) links to the artifacts relative to its own folder.
"""

from __future__ import annotations

import base64
import csv
import datetime
import html
import io
import json
import math
import os
import re
import shlex
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ioext_pin.errors import ConfigError
from ioext_pin.pipeline import stage

__all__ = ["Section", "Part", "SECTIONS", "build_report", "missing_sections", "stage_commands",
           "format_number", "format_complex", "REPORT_NAME", "STAGE_LOG"]

REPORT_NAME = "report.html"
#: file (relative to the output folder) in which ``ioext demo`` records the stages it ran
STAGE_LOG = "logs/stages.json"
_MAX_CSV_ROWS = 40
_THUMB_WIDTH = 260          # px, summary thumbnails
_NOISE = 1e-9               # |x| below this prints as 0 (angles, forces, gains: rounding noise)
_SPLIT = 1e-4              # |Im| below this (relative) is a numerically split real root


# --------------------------------------------------------------------------- formatting

def format_number(value: float, key: str = "") -> str:
    """A float rounded to meaningful digits: 3 significant digits, rounding noise shown as 0.

    Values whose ``key`` names an error, residual or tolerance keep their magnitude
    (``1.6e-14``): there the smallness is the result.
    """
    if not math.isfinite(value):
        return str(value)
    if any(word in key.lower() for word in ("error", "residual", "tol", "threshold")):
        return f"{value:.2g}"
    if abs(value) < _NOISE:
        return "0"
    return f"{value:.3g}"


def format_complex(pairs: list[list[float]]) -> str:
    """``[re, im]`` pairs as ``a ± bj`` (conjugates merged, repeats counted: ``-2 (×2)``)."""
    terms: Counter[str] = Counter()
    for re_, im in pairs:
        if im < -_SPLIT * max(1.0, abs(re_)):
            continue                                   # printed with its conjugate
        if abs(im) <= _SPLIT * max(1.0, abs(re_)):
            terms[format_number(re_)] += 1
        else:
            terms[f"{format_number(re_)} ± {format_number(im)}j"] += 1
    return ", ".join(t if n == 1 else f"{t} (×{n})" for t, n in terms.items())


_ABSOLUTE = re.compile(r"(?<![\w.~])/(?:[\w.+-]+/)*[\w.+-]+")


def _relative_text(text: str, out: Path) -> str:
    """``text`` with absolute paths made relative to ``out`` (outside it: the file name only)."""
    root = out.resolve()

    def replace(match: re.Match[str]) -> str:
        path = Path(match.group(0))
        try:
            return str(path.relative_to(root)) or "."
        except ValueError:
            return path.name
    return _ABSOLUTE.sub(replace, text)


def _esc(value: Any) -> str:
    return html.escape(str(value))


def _is_complex_list(value: Any) -> bool:
    return (isinstance(value, list) and bool(value) and all(
        isinstance(v, list) and len(v) == 2 and all(isinstance(c, (int, float)) for c in v)
        for v in value))


@dataclass
class _Renderer:
    """Renders JSON values of one output folder (relative paths, rounded numbers)."""

    out: Path

    def inline(self, value: Any, key: str = "") -> str:
        if isinstance(value, bool) or value is None:
            return _esc(json.dumps(value))
        if isinstance(value, float):
            return _esc(format_number(value, key))
        if isinstance(value, int):
            return _esc(value)
        if isinstance(value, str):
            return _esc(_relative_text(value, self.out))
        if key.endswith(("poles", "zeros", "nonminimum_phase", "marginal", "eigenvalue")) \
                and _is_complex_list(value):
            return _esc(format_complex(value))
        if isinstance(value, list) and len(value) <= 12 and all(
                not isinstance(v, dict) for v in value):
            return "[" + ", ".join(self.inline(v, key) for v in value) + "]"
        if isinstance(value, list) and not value:
            return "[]"
        if isinstance(value, dict) and len(value) <= 24 and all(
                not isinstance(v, (dict, list)) for v in value.values()):
            return ", ".join(f"{_esc(k)} = {self.inline(v, k)}" for k, v in value.items())
        return self.table(value)

    def table(self, data: Any) -> str:
        """A key/value table of a JSON value (nested objects as nested tables)."""
        if isinstance(data, dict):
            rows = "".join(f"<tr><th>{_esc(k)}</th><td>{self.inline(v, k)}</td></tr>"
                           for k, v in data.items())
            return f'<table class="kv">{rows}</table>'
        if isinstance(data, list) and data and all(isinstance(row, dict) for row in data):
            keys = list(dict.fromkeys(k for row in data for k in row))
            head = "".join(f"<th>{_esc(k)}</th>" for k in keys)
            body = "".join("<tr>" + "".join(f"<td>{self.inline(row.get(k, ''), k)}</td>"
                                            for k in keys) + "</tr>" for row in data)
            return f"<table><tr>{head}</tr>{body}</table>"
        if isinstance(data, list):
            return "<ul>" + "".join(f"<li>{self.inline(v)}</li>" for v in data) + "</ul>"
        return self.inline(data)


def _read_json(path: Path) -> Any:
    """The parsed file, or ``None`` when it cannot be read (the report says so)."""
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None


def _num(data: Any, key: str, scale: float = 1.0) -> str:
    """``data[key]`` (times ``scale``) rounded by :func:`format_number`; ``?`` when absent."""
    value = data.get(key) if isinstance(data, dict) else None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return "?"
    return format_number(scale * float(value), key)


def _get(data: Any, *keys: str) -> Any:
    for key in keys:
        if not isinstance(data, dict):
            return None
        data = data.get(key)
    return data


def _png_uri(data: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


def _thumbnail(path: Path) -> bytes:
    from PIL import Image

    with Image.open(path) as image:
        image.thumbnail((_THUMB_WIDTH, 4 * _THUMB_WIDTH))
        buffer = io.BytesIO()
        image.save(buffer, format="PNG", optimize=True)
    return buffer.getvalue()


def _math_image(latex: str) -> str | None:
    """A LaTeX expression rendered by matplotlib's mathtext (``None`` if it cannot parse it)."""
    import matplotlib.mathtext as mathtext

    buffer = io.BytesIO()
    try:
        mathtext.math_to_image(f"${latex}$", buffer, dpi=150, format="png")
    except ValueError:
        return None
    return f'<img class="math" alt="{_esc(latex)}" src="{_png_uri(buffer.getvalue())}">'


# --------------------------------------------------------------------------- parts

@dataclass
class Part:
    """What a section shows, built from the files of one output folder.

    Attributes
    ----------
    figures : PNG files in reading order.
    reading : two-line reading of the figures and numbers (HTML).
    facts : ``(label, value with unit)`` pairs for the opening summary.
    data : the data files behind the part (collapsed tables and links).
    extra : further HTML shown after the figures (closed forms, tables).
    pages : HTML pages shown in an iframe, with a link (the playback).
    problems : files that were present but could not be read.
    """

    figures: list[Path] = field(default_factory=list)
    reading: str = ""
    facts: list[tuple[str, str]] = field(default_factory=list)
    data: list[Path] = field(default_factory=list)
    extra: str = ""
    pages: list[Path] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)


def _ordered(paths: list[Path], order: tuple[str, ...]) -> list[Path]:
    """``paths`` sorted by the first keyword of ``order`` their name contains, then by name."""
    def rank(path: Path) -> tuple[int, str]:
        hits = [i for i, word in enumerate(order) if word in path.stem]
        return (hits[0] if hits else len(order), path.name)
    return sorted(paths, key=rank)


def _loaded(part: Part, path: Path) -> Any:
    data = _read_json(path)
    part.data.append(path)
    if data is None:
        part.problems.append(f"could not read {path.name}")
    return data


def _check(out: Path) -> Part | None:
    path = out / "check.json"
    if not path.is_file():
        return None
    part = Part()
    data = _loaded(part, path)
    if data is None:
        return part
    verdict = str(data.get("verdict", "unknown"))
    c1, c2, a = (_get(data, "condition1", "holds"), data.get("condition2") or {},
                 data.get("internal_A") or {})
    part.facts = [("verdict (Theorem 1)", verdict),
                  ("min σ(Γ) over the envelope", _num(c2, "sigma_min")),
                  ("max cond(Γ)", _num(c2, "cond_max"))]
    part.reading = (
        f"Condition 1 {'holds' if c1 else 'fails'}, Condition 2 "
        f"{'holds' if c2.get('holds') else 'fails'} on {data.get('samples', '?')} states sampled "
        f"from the envelope (seed {data.get('seed', '?')}).<br>Smallest singular value of Γ "
        f"{_num(c2, 'sigma_min')}, of the internal A "
        f"{_num(a, 'sigma_min')}; worst conditioning of Γ "
        f"{_num(c2, 'cond_max')}.")
    return part


def _maps(out: Path) -> Part | None:
    folder = out / "maps"
    if not folder.is_dir() or not any(folder.glob("*.png")) and not any(folder.glob("*.json")):
        return None
    thrust = out / "maps_thrust"                  # the thrust map has its own folder
    pictures = list(folder.glob("*.png")) + (list(thrust.glob("*.png")) if thrust.is_dir() else [])
    part = Part(figures=_ordered(pictures, ("phi_theta", "phi_f3")))
    closed = folder / "closed_form.json"
    forms = _loaded(part, closed) if closed.is_file() else None
    if forms is None:
        part.problems.append(f"closed forms missing ({closed.relative_to(out)})")
    else:
        rows = ""
        for name, label in (("det_gamma", "det Γ"), ("det_A", "det A")):
            if name in forms:
                image = _math_image(str(forms.get(name + "_latex", ""))) or ""
                rows += (f"<tr><th>{label}</th><td>{image}</td>"
                         f"<td><code>{_esc(forms[name])}</code></td></tr>")
        part.extra = f'<table class="forms">{rows}</table>'
        part.reading = (f"det Γ = {_esc(forms.get('det_gamma', '?'))}: singular set "
                        f"{_esc(forms.get('singular_set', '?'))}; undefined where "
                        f"{_esc(forms.get('undefined_set', '?'))}.<br>The closed form matches the "
                        f"numerical grid to {_num(forms, 'grid_max_rel_error')} "
                        f"(relative) on {forms.get('grid_points_compared', '?')} points.")
    worst = folder / "worst_case.json"
    if worst.is_file():
        found = _loaded(part, worst)
        if found is not None:
            part.facts.append((f"worst-case {found.get('metric', 'σ_min')} of Γ",
                               _num(found, "value")))
            part.reading += (f"<br>Worst case over the envelope: {_esc(found.get('metric'))} = "
                             f"{_num(found, 'value')} (seed "
                             f"{found.get('seed', '?')}; at bounds: "
                             f"{_esc(', '.join(found.get('at_bounds') or []) or 'none')}).")
    part.data += sorted(p for p in folder.glob("*.json") if p not in part.data)
    part.data += sorted(folder.glob("*.html"))
    return part


def _mount(out: Path) -> Part | None:
    path = out / "mount" / "mount.json"
    if not path.is_file():
        return None
    part = Part(figures=sorted(path.parent.glob("*.png")))
    data = _loaded(part, path)
    part.data += sorted(path.parent.glob("*.html"))
    if data is None:
        return part
    nominal, best = data.get("nominal") or {}, data.get("best") or {}

    def where(entry: dict[str, Any]) -> str:
        return ", ".join(f"{k} = {format_number(float(v))}°"
                         for k, v in (entry.get("params") or {}).items())
    part.facts.append(("fraction of mounts failing Condition 2",
                       f"{_num(data, 'fail_fraction', 100)} %"))
    part.reading = (
        f"{_num(data, 'fail_fraction', 100)} % of the "
        f"{_esc(data.get('x'))} × {_esc(data.get('y'))} grid fails Condition 2. Nominal mount "
        f"({_esc(where(nominal))}): worst σ_min {_num(nominal, 'worst_sigma_min')};"
        f" best ({_esc(where(best))}): {_num(best, 'worst_sigma_min')}."
        f"<br>{_esc(_relative_text(str(data.get('closed_form', '')), out))}")
    return part



def _robustness_reading(robust: object, boundary: float | None) -> str:
    """One sentence on the linear robustness: the searched mass range, where the loop turns
    unstable (from the extended search), and the inertia study."""
    searched = _get(robust, "mass_mismatch_boundary", "searched")
    span = (f" dm in [{format_number(100 * searched[0])}, {format_number(100 * searched[1])}] %"
            if isinstance(searched, list) and len(searched) == 2 else "")
    stable = _get(robust, "mass_mismatch_boundary", "stable_over_range")
    text = f"Mass mismatch: {'stable' if stable else 'NOT stable'} over{span or ' the searched range'}"
    text += (f"; the loop turns unstable at dm = {format_number(100 * boundary)} %"
             if boundary is not None else "")
    inertia = _get(robust, "inertia_mismatch", "stable")
    norms = _get(robust, "inertia_mismatch", "norms")
    top = f" up to ||dJ|| = {format_number(max(norms))}" if isinstance(norms, list) and norms else ""
    return text + (f". Inertia mismatch: {'stable' if inertia else 'NOT stable'}{top} "
                   "(sampled directions)." if inertia is not None else ".")

def _verify(out: Path) -> Part | None:
    path = out / "verify" / "verify.json"
    if not path.is_file():
        return None
    part = Part(figures=_ordered(list(path.parent.glob("*.png")),
                                 ("poles", "designed", "zeros", "mass", "inertia", "steady")))
    data = _loaded(part, path)
    if data is None:
        return part
    robust = data.get("robustness") or {}
    boundary = _get(robust, "mass_mismatch_boundary_extended", "lower")
    part.facts.append(("max |pole error|, linearization vs design (1/s)",
                       _num(data, "match_error")))
    if boundary is not None:
        part.facts.append(("model mass error at which the loop turns unstable",
                           f"{format_number(100 * boundary)} %"))
    margins = _get(data, "loops", "quad-io", "plant_input_margins")
    if isinstance(margins, dict):
        phases = [float(m["phase_margin_deg"]) for m in (margins.get("channels") or {}).values()
                  if isinstance(m, dict) and isinstance(m.get("phase_margin_deg"), (int, float))]
        if phases:
            part.facts.append(("Quad-IO smallest plant-input phase margin (hover)",
                               f"{format_number(min(phases))}°"))
        peak = margins.get("input_sensitivity_peak")
        if isinstance(peak, float):
            part.facts.append(("Quad-IO input sensitivity peak (hover)", format_number(peak)))
    poles = data.get("designed_poles")
    part.reading = (
        f"Designed poles {_esc(format_complex(poles)) if _is_complex_list(poles) else '?'}; the "
        f"linearized closed loop matches them to {_num(data, 'match_error')}"
        f" (finite-difference cross-check {_num(data, 'crosscheck_error')}).<br>"
        + _robustness_reading(robust, boundary))
    part.data += sorted(path.parent.glob("*.npz"))
    return part


def _error_means(table: dict[str, Any], case: str) -> str:
    row = table.get(case) or {}
    return ", ".join(f"{k} {_num(v, 'mean')}"
                     for k, v in row.items() if isinstance(v, dict))


def _scenario1(out: Path) -> Part | None:
    folder = out / "scenario1"
    files = sorted(folder.glob("*.png")) + sorted(folder.glob("*.json")) if folder.is_dir() else []
    if not files:
        return None
    part = Part(figures=_ordered(list(folder.glob("*.png")), ("mass", "inertia")))
    for path in sorted(folder.glob("*.json")):
        data = _loaded(part, path)
        table = _get(data, "table")
        if not isinstance(table, dict):
            continue
        bounds = data.get("bounds") or {}
        part.reading = (
            f"{data.get('runs', '?')} Monte-Carlo runs per case (seed {data.get('seed', '?')}), "
            f"mass mismatch {_num(bounds, 'mass', 100)} %, inertia "
            f"mismatch {_num(bounds, 'inertia', 100)} % "
            f"({_esc(data.get('draw', 'fixed'))} draw).<br>"
            f"Mean |e| with mass mismatch, with integral action: "
            f"{_esc(_error_means(table, 'mass/integral'))}; without: "
            f"{_esc(_error_means(table, 'mass/no integral'))} (m/s, rad).")
        vz = [_get(table, case, "vz", "mean") for case in ("mass/integral", "mass/no integral")]
        if all(isinstance(v, float) for v in vz):
            part.facts.append(("Scenario 1 mean |e_vz| (mass mismatch), integral / none",
                               f"{format_number(vz[0])} / {format_number(vz[1])} m/s"))
    part.data += sorted(folder.glob("*.csv")) + sorted(folder.glob("*.npz"))
    return part


def _scenario2(out: Path) -> Part | None:
    folder = out / "scenario2"
    if not folder.is_dir() or not any(p.suffix in (".png", ".json", ".csv")
                                      for p in folder.iterdir()):
        return None
    part = Part(figures=_ordered(list(folder.glob("*.png")),
                                 ("comparison", "quad-io", "quad", "force")))
    lines = []
    loaded = [_loaded(part, path) for path in sorted(folder.glob("*.json"))]
    studies = [d for d in loaded if isinstance(d, dict)]
    # the study summary's wall runs; else a plain ``simulate --json`` summary (not index.json)
    key = "wall" if any("wall" in d for d in studies) else "runs"
    for data in studies:
        for run in data.get(key) or []:
            if not isinstance(run, dict):
                continue
            lines.append(f"{_esc(run.get('controller'))}: {_esc(run.get('status'))}, peak contact "
                         f"{_num(run, 'peak_contact_force')} N")
            if run.get("controller") == "quad-io" and _num(run, "peak_contact_force") != "?":
                part.facts.append(("Scenario 2 Quad-IO peak contact force",
                                   f"{_num(run, 'peak_contact_force')} N"))
        for run in data.get("force_task") or []:
            if isinstance(run, dict) and run.get("controller") == "quad-io":
                lines.append(f"force task ({_num(run, 'force_setpoint')} N): held "
                             f"{run.get('held')}, settling {_num(run, 'settling_time')} s")
    part.reading = "Wall task: " + "; ".join(lines[:2]) + ("<br>" + "; ".join(lines[2:])
                                                           if lines[2:] else "") if lines else ""
    part.data += (sorted(folder.glob("*.csv")) + sorted(folder.glob("*.npz")))
    return part


def _playback(out: Path) -> Part | None:
    if not (out / "playback.html").is_file():
        return None
    return Part(reading="Both controllers of Scenario 2 side by side (drag to orbit, use the "
                        "timeline to scrub).", pages=[out / "playback.html"])


@dataclass(frozen=True)
class Section:
    """One part of the report.

    Attributes
    ----------
    key : anchor name.
    title : heading.
    stages : keys of the :mod:`ioext_pin.pipeline` stages that regenerate the part.
    needs : description of the files the part is built from (shown when they are missing).
    render : ``render(out_dir) -> Part | None``; ``None`` when the files are missing.
    """

    key: str
    title: str
    stages: tuple[str, ...]
    needs: str
    render: Callable[[Path], Part | None]

    def command(self, out: str | Path = ".", quick: bool = False) -> str:
        """The command line that regenerates this part into output folder ``out``."""
        return " && ".join(stage(key).command(out, quick) for key in self.stages)


SECTIONS: tuple[Section, ...] = (
    Section("check", "Condition check (Theorem 1)", ("check",), "check.json", _check),
    Section("maps", "Singularity maps and closed forms", ("maps", "maps_thrust"),
            "maps/*.png, maps/closed_form.json", _maps),
    Section("mount", "Where to mount the auxiliary rotors", ("mount",),
            "mount/mount.json, mount/*.png", _mount),
    Section("verify", "Verification (linearization, poles, robustness, zeros)", ("verify",),
            "verify/verify.json, verify/*.png", _verify),
    Section("scenario1", "Scenario 1: Lissajous path and robustness", ("scenario1",),
            "scenario1/*.png|json", _scenario1),
    Section("scenario2", "Scenario 2: wall contact, Quad vs Quad-IO", ("scenario2",),
            "scenario2/*.png|json|csv", _scenario2),
    Section("playback", "Playback (Scenario 2)", ("playback",), "playback.html", _playback),
)


def stage_commands(out_dir: str | Path) -> dict[str, str]:
    """The command line of every stage, as ``ioext demo`` recorded it in ``logs/stages.json``.

    Commands are relative to the output folder (run them from inside it), with the demo's
    ``--quick`` arguments and ``--seed`` when it used them. Without a log (the parts were made
    by hand), the default arguments of :mod:`ioext_pin.pipeline`.
    """
    from ioext_pin.pipeline import STAGES

    log = _read_json(Path(out_dir) / STAGE_LOG)
    log = log if isinstance(log, dict) else {}
    seed = log.get("seed") if isinstance(log.get("seed"), int) else None
    platform = log.get("platform") if isinstance(log.get("platform"), str) else None
    return {s.key: s.command(".", bool(log.get("quick")), seed, platform) for s in STAGES}


_STYLE = """
body { font-family: sans-serif; max-width: 1400px; margin: 1em auto; padding: 0 1em; color: #222; }
h2 { border-bottom: 1px solid #ccc; padding-bottom: 0.2em; margin-top: 1.6em; }
code { background: #f4f4f4; padding: 0.1em 0.3em; border-radius: 3px; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.9em; }
th, td { border: 1px solid #ddd; padding: 0.2em 0.5em; text-align: left; vertical-align: top; }
table.kv th { background: #fafafa; }
figure { display: block; margin: 0.8em 0; }
figure img { max-width: 100%; height: auto; }
figcaption { font-size: 0.8em; color: #666; }
.reading { background: #f3f7fb; border-left: 4px solid #4a7bb7; padding: 0.4em 0.8em; }
.verdict { font-size: 1.3em; font-weight: bold; }
.good { color: #1a7f37; } .bad { color: #b42318; }
.missing { background: #fff6e5; border-left: 4px solid #f0a020; padding: 0.4em 0.8em; }
.regen { font-size: 0.85em; color: #555; }
.thumbs { display: flex; flex-wrap: wrap; gap: 0.8em; }
.thumbs a { display: block; width: 260px; font-size: 0.85em; text-decoration: none; color: #333; }
.thumbs img { width: 260px; max-height: 180px; object-fit: contain; border: 1px solid #ddd; }
img.math { vertical-align: middle; }
iframe.playback { width: 100%; height: 560px; border: 1px solid #ccc; }
"""


def _href(path: Path, base: Path) -> str:
    """The link to ``path`` from a page in folder ``base``: relative, URL-quoted."""
    from urllib.parse import quote

    return _esc(quote(Path(os.path.relpath(path.resolve(), base.resolve())).as_posix()))


def _page_frame(path: Path, base: Path) -> str:
    href = _href(path, base)
    return (f'<iframe class="playback" src="{href}" title="{_esc(path.stem)}"></iframe>'
            f'<p><a href="{href}">open the {_esc(path.stem)} on its own page</a> '
            "(self-contained: works offline)</p>")


def _data_block(paths: list[Path], out: Path, base: Path) -> str:
    """The data files, linked from a page in ``base``, with the JSON/CSV ones as tables behind
    a ``<details>``."""
    renderer, blocks = _Renderer(out), []
    for path in paths:
        name = _esc(path.relative_to(out))
        link = f'<a href="{_href(path, base)}">{name}</a>'
        if path.suffix == ".json":
            data = _read_json(path)
            body = renderer.table(data) if data is not None else "<p>not readable</p>"
        elif path.suffix == ".csv":
            body = _csv_table(path, renderer)
        else:
            blocks.append(f"<li>{link}</li>")
            continue
        blocks.append(f"<li><details><summary>{link}</summary>{body}</details></li>")
    return f'<h4>Data</h4><ul class="data">{"".join(blocks)}</ul>' if blocks else ""


def _csv_table(path: Path, renderer: _Renderer) -> str:
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError, csv.Error):
        return "<p>not readable</p>"
    if not rows:
        return "<p>empty</p>"

    def cell(text: str, key: str) -> str:
        try:
            if text in ("", "True", "False"):
                return _esc(text)
            return renderer.inline(float(text), key)
        except ValueError:
            return renderer.inline(text)
    head = "".join(f"<th>{_esc(c)}</th>" for c in rows[0])
    body = "".join("<tr>" + "".join(f"<td>{cell(c, k)}</td>" for c, k in zip(row, rows[0]))
                   + "</tr>" for row in rows[1:_MAX_CSV_ROWS + 1])
    more = (f"<p>... {len(rows) - 1 - _MAX_CSV_ROWS} more rows</p>"
            if len(rows) - 1 > _MAX_CSV_ROWS else "")
    return f"<table><tr>{head}</tr>{body}</table>{more}"


def _figure(path: Path, out: Path, base: Path) -> str:
    name = _esc(path.relative_to(out))
    return (f'<figure><a href="{_href(path, base)}"><img alt="{name}" '
            f'src="{_png_uri(path.read_bytes())}">'
            f"</a><figcaption>{name}</figcaption></figure>")


def missing_sections(out_dir: str | Path) -> list[Section]:
    """The sections whose artifacts are not in ``out_dir``."""
    return [s for s in SECTIONS if s.render(Path(out_dir)) is None]


def build_report(out_dir: str | Path, path: str | Path | None = None) -> Path:
    """Write the one-page report for the artifacts in ``out_dir``.

    Parameters
    ----------
    out_dir : folder holding the artifacts (see the module docstring).
    path : report file; default ``out_dir/report.html``. Elsewhere, its links stay relative
        (from the report's folder to the artifacts).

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
    base = path.parent
    commands = stage_commands(out)
    where = "this folder"
    if base.resolve() != out.resolve():     # the report elsewhere: its own line says where
        commands["report"] += " --out " + shlex.quote(os.path.relpath(base.resolve(),
                                                                      out.resolve()))
        where = f"the artifacts folder {os.path.relpath(out.resolve(), base.resolve())}"
    body, missing, facts, thumbs = [], [], [], []
    verdict = "not checked"
    for section in SECTIONS:
        command = " && ".join(commands[key] for key in section.stages)
        part = section.render(out)
        regen = (f'<p class="regen">regenerate (from {_esc(where)}): '
                 f"<code>{_esc(command)}</code></p>")
        if part is None:
            missing.append(section.title)
            content = (f'<p class="missing">missing: {_esc(section.needs)}; produce it with '
                       f"<code>{_esc(command)}</code></p>")
        else:
            facts += part.facts
            verdict = dict(part.facts).get("verdict (Theorem 1)", verdict)
            if part.figures:
                thumbs.append(f'<a href="#{section.key}"><img alt="{_esc(section.key)}" '
                              f'src="{_png_uri(_thumbnail(part.figures[0]))}">'
                              f"{_esc(section.title)}</a>")
            content = ("".join(_figure(p, out, base) for p in part.figures)
                       + (f'<p class="reading">{part.reading}</p>' if part.reading else "")
                       + "".join(f'<p class="bad">{_esc(p)}</p>' for p in part.problems)
                       + part.extra + "".join(_page_frame(p, base) for p in part.pages)
                       + _data_block(part.data, out, base))
        body.append(f'<section id="{section.key}"><h2>{_esc(section.title)}</h2>'
                    f"{content}{regen}</section>")
    css = "good" if verdict == "satisfied" else "bad"
    status = ("all parts present" if not missing
              else "missing: " + ", ".join(_esc(m) for m in missing))
    rows = "".join(f"<tr><th>{_esc(k)}</th><td>{_esc(v)}</td></tr>" for k, v in facts)
    summary = (f'<section id="summary"><p class="verdict {css}">verdict: {_esc(verdict)}</p>'
               f'<table class="kv">{rows}</table><div class="thumbs">{"".join(thumbs)}</div>'
               f"<p>{status}.</p></section>")
    stamp = datetime.datetime.now().isoformat(timespec="seconds")
    page = (f'<!DOCTYPE html><html><head><meta charset="utf-8"><title>ioext-pin report</title>'
            f"<style>{_STYLE}</style></head><body><h1>ioext-pin report</h1>"
            f"<p>folder {_esc(out.resolve().name)}, {stamp}</p>{summary}" + "".join(body)
            + f'<p class="regen">regenerate this page (from {_esc(where)}): '
              f"<code>{_esc(commands['report'])}</code></p></body></html>")
    path.write_text(page, encoding="utf-8")
    return path

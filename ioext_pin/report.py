"""The one-page HTML report, assembled from the artifacts other commands write into a folder.

Expected layout of the output folder (each part is optional; a missing part is named in the
report together with the command that produces it; the commands are the stages of
:mod:`ioext_pin.pipeline`, which ``ioext demo`` runs)::

    check.json                        ioext check --prove --json > DIR/check.json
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

The folder may come from someone else: only regular files inside it are read, never through a
symbolic link (:mod:`ioext_pin.folder_files`; a link is named in the report and skipped), and
the page is rendered by one Jinja2 template with autoescape (``templates/report.html.j2``) from
plain data: each section's reader returns a :class:`Part` of strings, numbers and paths, and
:func:`report_data` turns the parts into the dict the template shows. No value read from a file
is markup.
"""

from __future__ import annotations

import base64
import csv
import datetime
import io
import json
import math
import os
import re
import shlex
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeGuard

from ioext_pin.errors import ConfigError
from ioext_pin.folder_files import read_regular, regular_file, regular_folder
from ioext_pin.formatting import format_complex, format_decibel, format_number, format_value
from ioext_pin.pipeline import stage
from ioext_pin.report_summary import logged_option, proof_reading

__all__ = ["Section", "Part", "SECTIONS", "build_report", "missing_sections", "has_results",
           "stage_commands",
           "format_number", "format_complex", "report_data", "REPORT_NAME", "STAGE_LOG"]

REPORT_NAME = "report.html"
#: file (relative to the output folder) in which ``ioext demo`` records the stages it ran
STAGE_LOG = "logs/stages.json"
_MAX_CSV_ROWS = 40
_THUMB_WIDTH = 260          # px, summary thumbnails
_MAX_DEPTH = 8              # JSON nested deeper is shown as its JSON text
_MAX_TEXT = 4000            # characters of one value shown (longer: cut, with "...")
_MAX_LATEX = 2000           # longer LaTeX is not rendered (shown as text only)


# --------------------------------------------------------------------------- formatting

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


def _relative_text(text: str, out: Path) -> str:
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


def _cut(text: str) -> str:
    return text if len(text) <= _MAX_TEXT else text[:_MAX_TEXT] + "..."


def _is_number(value: Any) -> TypeGuard[int | float]:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _is_complex_list(value: Any) -> TypeGuard[list[list[float]]]:
    return (isinstance(value, list) and bool(value) and all(
        isinstance(v, list) and len(v) == 2 and all(_is_number(c) for c in v) for v in value))


def _json_text(value: Any) -> str:
    try:
        return _cut(json.dumps(value))
    except (TypeError, ValueError, RecursionError):
        return "?"


def _text(value: Any, out: Path, key: str = "", default: str = "?") -> str:
    """A scalar read from an artifact as plain text (rounded numbers, relative paths); other
    JSON values as their JSON text; ``default`` for null/absent."""
    if value is None:
        return default
    if isinstance(value, bool):
        return json.dumps(value)
    if isinstance(value, float):
        return format_number(value, key)
    if isinstance(value, int):
        return _json_text(value)
    if isinstance(value, str):
        return _cut(_relative_text(value, out) if _is_path_key(key) else value)
    return _json_text(value)


def _view(value: Any, out: Path, key: str = "", depth: int = 0) -> dict[str, Any]:
    """A JSON value as the plain data the template's ``show`` macro draws (see the template):
    short scalars lists and flat objects inline, the rest as (nested) tables."""
    if depth > _MAX_DEPTH or not isinstance(value, (list, dict)):
        return {"text": _text(value, out, key, default="null") if depth <= _MAX_DEPTH
                else _json_text(value)}
    if key.endswith(("poles", "zeros", "nonminimum_phase", "marginal", "eigenvalue")) \
            and _is_complex_list(value):
        return {"text": format_complex(value)}
    if isinstance(value, list) and len(value) <= 12 and all(
            not isinstance(v, dict) for v in value):
        return {"inline": [_view(v, out, key, depth + 1) for v in value]}
    if isinstance(value, dict) and len(value) <= 24 and all(
            not isinstance(v, (dict, list)) for v in value.values()):
        return {"pairs": [(str(k), _view(v, out, str(k), depth + 1)) for k, v in value.items()]}
    return _table_view(value, out, depth, key)


def _table_view(data: Any, out: Path, depth: int = 0, key: str = "") -> dict[str, Any]:
    """A key/value table of a JSON value (nested objects as nested tables); ``key``: the field
    holding it (its list items keep it: paths stay recognisable)."""
    if isinstance(data, dict):
        return {"table": [(str(k), _view(v, out, str(k), depth + 1)) for k, v in data.items()]}
    if isinstance(data, list) and data and all(isinstance(row, dict) for row in data):
        keys = list(dict.fromkeys(str(k) for row in data for k in row))
        return {"rows": {"keys": keys, "rows": [[_view(row.get(k, ""), out, k, depth + 1)
                                                 for k in keys] for row in data]}}
    if isinstance(data, list):
        return {"items": [_view(v, out, key, depth + 1) for v in data]}
    return _view(data, out, key, depth)


def _read_json(path: Path, out: Path) -> Any:
    """The parsed file (a regular file inside ``out``, reached through no link), or ``None``
    when it cannot be read (the report says so)."""
    data = read_regular(path, out)
    if data is None:
        return None
    try:
        return json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        return None


def _num(data: Any, key: str, scale: float = 1.0) -> str:
    """``data[key]`` (times ``scale``) rounded by :func:`format_number`; ``?`` when absent."""
    value = data.get(key) if isinstance(data, dict) else None
    if not _is_number(value):
        return "?"
    try:
        return format_number(scale * float(value), key)
    except OverflowError:                        # an integer beyond float
        return "?"


def _get(data: Any, *keys: str) -> Any:
    for key in keys:
        if not isinstance(data, dict):
            return None
        data = data.get(key)
    return data


def _dict(value: Any) -> dict[str, Any]:
    return value if isinstance(value, dict) else {}


def _list(value: Any) -> list[Any]:
    return value if isinstance(value, list) else []


def _png_uri(data: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


def _thumbnail(data: bytes) -> bytes | None:
    """A PNG thumbnail of the image ``data``; None when it is not an image PIL can read."""
    from PIL import Image

    try:
        with Image.open(io.BytesIO(data)) as image:
            image.thumbnail((_THUMB_WIDTH, 4 * _THUMB_WIDTH))
            buffer = io.BytesIO()
            image.save(buffer, format="PNG", optimize=True)
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError):
        return None
    return buffer.getvalue()


def _math_image(latex: str) -> str | None:
    """A LaTeX expression rendered by matplotlib's mathtext as a PNG data URI (``None`` if it
    cannot parse it)."""
    import matplotlib.mathtext as mathtext

    if len(latex) > _MAX_LATEX:
        return None
    buffer = io.BytesIO()
    try:
        mathtext.math_to_image(f"${latex}$", buffer, dpi=150, format="png")
    except (ValueError, RuntimeError, OverflowError, RecursionError):
        return None
    return _png_uri(buffer.getvalue())


# --------------------------------------------------------------------------- parts

@dataclass
class Part:
    """What a section shows, built from the files of one output folder (plain data, no markup).

    Attributes
    ----------
    figures : PNG files in reading order.
    reading : the reading of the figures and numbers, one plain-text line per entry.
    facts : ``(label, value with unit)`` pairs for the opening summary.
    data : the data files behind the part (collapsed tables and links).
    forms : closed forms: ``{"label", "latex", "image" (PNG data URI or ""), "text"}``.
    pages : HTML pages shown in an iframe, with a link (the playback).
    problems : files that were present but could not be read (or were skipped: links).
    """

    figures: list[Path] = field(default_factory=list)
    reading: list[str] = field(default_factory=list)
    facts: list[tuple[str, str]] = field(default_factory=list)
    data: list[Path] = field(default_factory=list)
    forms: list[dict[str, str]] = field(default_factory=list)
    pages: list[Path] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)


def _ordered(paths: list[Path], order: tuple[str, ...]) -> list[Path]:
    """``paths`` sorted by the first keyword of ``order`` their name contains, then by name."""
    def rank(path: Path) -> tuple[int, str]:
        hits = [i for i, word in enumerate(order) if word in path.stem]
        return (hits[0] if hits else len(order), path.name)
    return sorted(paths, key=rank)


def _files(folder: Path, pattern: str, out: Path, part: Part | None = None) -> list[Path]:
    """The regular files of ``folder`` (inside ``out``) matching ``pattern``, sorted; links and
    other entries are skipped (named in ``part.problems``)."""
    if not regular_folder(folder, out):
        return []
    found = []
    for path in sorted(folder.glob(pattern)):
        if regular_file(path, out):
            found.append(path)
        elif part is not None:
            part.problems.append(f"skipped {path.relative_to(out)}: a link or not a regular "
                                 "file (only files inside the folder are read)")
    return found


def _loaded(part: Part, path: Path, out: Path) -> Any:
    data = _read_json(path, out)
    part.data.append(path)
    if data is None:
        part.problems.append(f"could not read {path.name}")
    return data


def _loaded_object(part: Part, path: Path, out: Path) -> dict[str, Any] | None:
    """:func:`_loaded`, when the file holds a JSON object (else a problem and None)."""
    data = _loaded(part, path, out)
    if data is not None and not isinstance(data, dict):
        part.problems.append(f"{path.name}: expected a JSON object, found a "
                             f"{type(data).__name__}")
        return None
    return data


def _check(out: Path) -> Part | None:
    path = out / "check.json"
    if not regular_file(path, out):
        return None
    part = Part()
    data = _loaded_object(part, path, out)
    if data is None:
        return part
    verdict = _text(data.get("verdict"), out, default="unknown")
    c1 = _get(data, "condition1", "holds")
    c2, a = _dict(data.get("condition2")), _dict(data.get("internal_A"))
    feasible = _get(data, "feasibility", "status")
    part.facts = [("verdict (Theorem 1)", verdict),
                  ("Condition 2 over the envelope (Γ)", proof_reading("Γ", c2)),
                  ("internal A over the envelope", proof_reading("A", a))]
    if isinstance(feasible, str):
        part.facts.append(("feasibility (rotor ranges)", feasible))
    hover = [p for p in _list(c2.get("operating_points")) if isinstance(p, dict)]
    part.reading = [
        f"Condition 1 {'holds' if c1 is True else 'fails'}. Condition 2: "
        + proof_reading("Γ", c2) + "; internal A: " + proof_reading("A", a) + ".",
        *(f"At the {_text(p.get('name'), out)}: {_text(p.get('matrix'), out)} "
          f"{_text(p.get('status'), out)}, σ_min {_num(p, 'sigma_min')}." for p in hover),
        f"Sampled check ({_text(data.get('samples'), out)} states, seed "
        f"{_text(data.get('seed'), out)}; samples, not a bound): smallest σ_min of Γ "
        f"{_num(c2, 'sigma_min')}, of the internal A {_num(a, 'sigma_min')}; worst "
        f"conditioning of Γ {_num(c2, 'cond_max')}."]
    return part


def _maps(out: Path) -> Part | None:
    folder = out / "maps"
    part = Part()
    pictures = _files(folder, "*.png", out, part)
    tables = _files(folder, "*.json", out, part)
    if not pictures and not tables:
        return None
    pictures += _files(out / "maps_thrust", "*.png", out, part)   # the thrust map's folder
    part.figures = _ordered(pictures, ("phi_theta", "phi_f3"))
    closed = folder / "closed_form.json"
    forms = _loaded_object(part, closed, out) if regular_file(closed, out) else None
    if forms is None:
        part.problems.append(f"closed forms missing ({closed.relative_to(out)})")
    else:
        for name, label in (("det_gamma", "det Γ"), ("det_A", "det A")):
            if name in forms:
                latex = _text(forms.get(name + "_latex"), out, default="")
                part.forms.append({"label": label, "latex": latex,
                                   "image": _math_image(latex) or "",
                                   "text": _text(forms[name], out)})
        part.reading = [
            f"det Γ = {_text(forms.get('det_gamma'), out)}: singular set "
            f"{_text(forms.get('singular_set'), out)}; undefined where "
            f"{_text(forms.get('undefined_set'), out)}.",
            f"The closed form matches the numerical grid to "
            f"{_num(forms, 'grid_max_rel_error')} (relative) on "
            f"{_text(forms.get('grid_points_compared'), out)} points."]
    worst = folder / "worst_case.json"
    if regular_file(worst, out):
        found = _loaded_object(part, worst, out)
        if found is not None:
            bounds = ", ".join(_text(b, out) for b in _list(found.get("at_bounds")))
            part.reading.append(
                f"Worst case found by local search over the envelope (a sample, not a bound): "
                f"{_text(found.get('metric'), out, default='?')} = {_num(found, 'value')} (seed "
                f"{_text(found.get('seed'), out)}; at bounds: {bounds or 'none'}).")
    check = _read_json(out / "check.json", out) if regular_file(out / "check.json", out) else None
    if isinstance(check, dict):
        part.reading.append("Over the whole envelope (ioext check): "
                            + proof_reading("Γ", _dict(check.get("condition2"))) + ".")
    part.data += [p for p in tables if p not in part.data]
    part.data += _files(folder, "*.html", out, part)
    return part


def _where(entry: dict[str, Any], out: Path) -> str:
    """A mount's parameters: ``name = value°`` pairs."""
    return ", ".join(f"{k} = {_text(v, out)}°" for k, v in _dict(entry.get("params")).items())


def _mount(out: Path) -> Part | None:
    path = out / "mount" / "mount.json"
    if not regular_file(path, out):
        return None
    part = Part()
    part.figures = _files(path.parent, "*.png", out, part)
    data = _loaded_object(part, path, out)
    part.data += _files(path.parent, "*.html", out, part)
    if data is None:
        return part
    nominal, best = _dict(data.get("nominal")), _dict(data.get("best"))
    failing = _text(data.get("failing_set") or data.get("closed_form"), out, default="")
    distance = _num(data, "nominal_distance_deg")
    if failing:
        part.facts.append(("mountings failing Condition 2", failing))
    if distance != "?":
        part.facts.append(("nominal mount's distance from the failing set", f"{distance}°"))
    best_note = _text(data.get("best_note"), out, default="")
    part.facts.append(("best mounting (optimiser)", f"{_where(best, out) or '?'}"
                       + (f" ({best_note})" if best_note else "")))
    part.reading = [
        failing + (f"; the nominal mount is {distance}° from it." if distance != "?" else "."),
        f"Nominal mount ({_where(nominal, out)}): worst σ_min over the envelope "
        f"{_num(nominal, 'worst_sigma_min')} (local search); best mounting found by the "
        f"optimiser ({_where(best, out)}): {_num(best, 'worst_sigma_min')}"
        + (f" — {best_note}" if best_note else "") + ".",
        f"The map's red cells ({_text(data.get('x'), out)} × {_text(data.get('y'), out)} grid) "
        "mark where the failing set crosses a cell: a set of measure zero, not a share of "
        "mountings."]
    return part


def _numbers(value: Any) -> list[float] | None:
    """``value`` as a list of numbers; None when it is not one."""
    if isinstance(value, list) and all(_is_number(v) for v in value):
        return [float(v) for v in value]
    return None


def _robustness_reading(robust: object, boundary: float | None) -> str:
    """One sentence on the linear robustness: the searched mass range, where the loop turns
    unstable (from the extended search), and the inertia study."""
    searched = _numbers(_get(robust, "mass_mismatch_boundary", "searched"))
    span = (f" dm in [{format_number(100 * searched[0])}, {format_number(100 * searched[1])}] %"
            if searched is not None and len(searched) == 2 else "")
    stable = _get(robust, "mass_mismatch_boundary", "stable_over_range")
    text = (f"Mass mismatch: {'stable' if stable is True else 'NOT stable'} over"
            f"{span or ' the searched range'}")
    text += (f"; the loop turns unstable at dm = {format_number(100 * boundary)} %"
             if boundary is not None else "")
    inertia = _get(robust, "inertia_mismatch", "stable")
    norms = _numbers(_get(robust, "inertia_mismatch", "norms"))
    top = f" up to ||dJ|| = {format_number(max(norms))}" if norms else ""
    return text + (f". Inertia mismatch: {'stable' if inertia is True else 'NOT stable'}{top} "
                   "(sampled directions)." if inertia is not None else ".")


#: the internal inputs ``v1`` of the multirotor internal model (``d²f3`` and the body torques),
#: in the order of the ``v1_*`` slots of :func:`ioext_pin.linear.margins.closed_loop_system`
#: (which names each slot after the output it is designed for)
V1_INPUTS = ("d²f3", "τx", "τy", "τz")


def channel_names(channels: list[str], inputs: list[Any]) -> dict[str, str]:
    """Reader names of the plant-input margin channels: ``v1_*`` slots as the internal inputs
    (:data:`V1_INPUTS`, when there are four), ``u2_i`` as the i-th auxiliary input of
    ``inputs`` (check.json's input names, auxiliary last), the slot name in brackets."""
    v1 = [c for c in channels if c.startswith("v1_")]
    u2 = [c for c in channels if c.startswith("u2_")]
    aux = [str(n) for n in inputs[len(inputs) - len(u2):]] if len(inputs) >= len(u2) else []
    names = {}
    for i, c in enumerate(v1):
        if len(v1) == len(V1_INPUTS):
            names[c] = f"{V1_INPUTS[i]} ({c})"
    for i, c in enumerate(u2):
        if len(aux) == len(u2):
            names[c] = f"{aux[i]} ({c})"
    return names


def _verify(out: Path) -> Part | None:
    path = out / "verify" / "verify.json"
    if not regular_file(path, out):
        return None
    part = Part()
    part.figures = _ordered(_files(path.parent, "*.png", out, part),
                            ("poles", "designed", "sensitivity", "zeros", "mass", "inertia",
                             "steady"))
    data = _loaded_object(part, path, out)
    if data is None:
        return part
    robust = _dict(data.get("robustness"))
    lower = _get(robust, "mass_mismatch_boundary_extended", "lower")
    boundary = float(lower) if _is_number(lower) and math.isfinite(float(lower)) else None
    part.facts.append(("max |pole error|, linearization vs design (1/s)",
                       _num(data, "match_error")))
    if boundary is not None:
        part.facts.append(("model mass error at which the loop turns unstable",
                           f"{format_number(100 * boundary)} %"))
    margins = _dict(_get(data, "loops", "quad-io", "plant_input_margins"))
    check = _read_json(out / "check.json", out) if regular_file(out / "check.json", out) else None
    names = channel_names(list(_dict(margins.get("channels"))), _list(_get(check, "inputs")))
    lines = []
    for channel, m in _dict(margins.get("channels")).items():
        if not isinstance(m, dict):
            continue
        gm, pm = m.get("gain_margin_db"), m.get("phase_margin_deg")
        lines.append(f"{names.get(channel, channel)}: gain margin "
                     + (f"{format_number(float(gm))} dB" if _is_number(gm) else "none (stable "
                        "for every gain)")
                     + ", phase margin "
                     + (f"{format_number(float(pm))}°" if _is_number(pm) else "none"))
    phases = [(float(m["phase_margin_deg"]), c) for c, m in _dict(margins.get("channels")).items()
              if isinstance(m, dict) and _is_number(m.get("phase_margin_deg"))]
    if phases:
        pm, channel = min(phases)
        part.facts.append(("Quad-IO smallest plant-input phase margin (hover, loop at a time)",
                           f"{format_number(pm)}° at {names.get(channel, channel)}"))
    peak = margins.get("input_sensitivity_peak")
    scaled = margins.get("input_sensitivity_peak_scaled")
    sensitivity = ""
    if _is_number(scaled):
        part.facts.append(("Quad-IO input sensitivity peak (hover, inputs scaled)",
                           format_decibel(float(scaled))))
        sensitivity = (f"Peak of the input sensitivity with the plant inputs in commensurate "
                       f"units (one diagonal scaling): {format_decibel(float(scaled))} "
                       f"({format_number(float(scaled))}; 0 dB: an input disturbance is not "
                       "amplified at any frequency)"
                       + (f"; unscaled {format_decibel(float(peak))}, a units artefact (d²f3 in "
                          "N/s², torques in N m)" if _is_number(peak) else "") + ".")
    elif _is_number(peak):
        sensitivity = (f"Peak of the input sensitivity {format_decibel(float(peak))} (max "
                       "singular value over frequency, unscaled inputs: d²f3 in N/s², torques "
                       "in N m, so its size mixes units and is not a robustness margin; the "
                       "loop-at-a-time margins above are unit-free).")
    poles = data.get("designed_poles")
    part.reading = [
        f"Designed poles {format_complex(poles) if _is_complex_list(poles) else '?'}; the "
        f"linearized closed loop matches them to {_num(data, 'match_error')}"
        f" (finite-difference cross-check {_num(data, 'crosscheck_error')}).",
        _robustness_reading(robust, boundary)]
    if lines:
        part.reading.append("Plant-input margins at hover (one channel opened at a time): "
                            + "; ".join(lines) + ".")
    if sensitivity:
        part.reading.append(sensitivity)
    part.data += _files(path.parent, "*.npz", out, part)
    return part


def _error_means(table: dict[str, Any], case: str) -> str:
    return ", ".join(f"{k} {_num(v, 'mean')}"
                     for k, v in _dict(table.get(case)).items() if isinstance(v, dict))


def _quick_label(out: Path, key: str) -> str:
    """`` (quick: N runs × T s)`` when ``ioext demo --quick`` made stage ``key``, else ``""``."""
    from ioext_pin.report_summary import quick_note

    log = _dict(_read_json(out / STAGE_LOG, out)) if regular_file(out / STAGE_LOG, out) else {}
    if quick_note(log) is None:
        return ""
    command = str(_get(log, "stages", key, "command") or "")
    runs = logged_option(command, "--mc")
    seconds = logged_option(command, "--set", "duration=")
    unit = "seeds per variant" if key == "scenario2" else "runs per case"
    return f" (QUICK run: {runs or 'default'} {unit} × {seconds or 'default'} s)"


def _scenario1(out: Path) -> Part | None:
    folder = out / "scenario1"
    part = Part()
    tables = _files(folder, "*.json", out, part)
    pictures = _files(folder, "*.png", out, part)
    if not pictures and not tables:
        return None
    part.figures = _ordered(pictures, ("mass", "inertia"))
    quick = _quick_label(out, "scenario1")
    for path in tables:
        data = _loaded(part, path, out)
        table = _get(data, "table")
        if not isinstance(table, dict):
            continue
        bounds = _dict(data.get("bounds"))
        statuses = _dict(data.get("statuses"))
        cases = ("mass/integral", "mass/no integral")
        done = [_dict(statuses.get(c)).get("completed") for c in cases]
        total = [sum(v for v in _dict(statuses.get(c)).values() if _is_number(v)) for c in cases]
        complete = bool(statuses) and all(d == t for d, t in zip(done, total))
        runs = ("every run completed" if complete else
                f"from {done[0]} of {total[0]} / {done[1]} of {total[1]} completed runs, the "
                "others did not complete (their means cover the time they flew)"
                if statuses else "run statuses not recorded")
        part.reading = [
            f"{_text(data.get('runs'), out)} Monte-Carlo runs per case{quick} (seed "
            f"{_text(data.get('seed'), out)}), mass mismatch {_num(bounds, 'mass', 100)} %, "
            f"inertia mismatch {_num(bounds, 'inertia', 100)} % "
            f"({_text(data.get('draw'), out, default='fixed')} draw); {runs}.",
            f"Mean |e| with mass mismatch, with integral action: "
            f"{_error_means(table, 'mass/integral')}; without: "
            f"{_error_means(table, 'mass/no integral')} (m/s, rad)."]
        vz = [_get(table, case, "vz", "mean") for case in cases]
        if all(isinstance(v, float) for v in vz):
            part.facts.append((f"Scenario 1 mean |e_vz| (mass mismatch), integral / none{quick}",
                               f"{format_number(vz[0])} / {format_number(vz[1])} m/s"
                               + ("" if complete else f" ({runs})")))
    part.data += _files(folder, "*.csv", out, part) + _files(folder, "*.npz", out, part)
    return part


def _scenario2(out: Path) -> Part | None:
    from ioext_pin.report_summary import paper_headline
    from ioext_pin.sim.status import status_kind

    folder = out / "scenario2"
    part = Part()
    tables = _files(folder, "*.json", out, part)
    pictures = _files(folder, "*.png", out, part)
    csvs = _files(folder, "*.csv", out, part)
    if not (tables or pictures or csvs):
        return None
    part.figures = _ordered(pictures, ("comparison", "quad-io", "quad", "force"))
    quick = _quick_label(out, "scenario2")
    lines = []
    studies = [d for d in (_loaded(part, path, out) for path in tables) if isinstance(d, dict)]
    # the study summary's wall runs; else a plain ``simulate --json`` summary (not index.json)
    key = "wall" if any("wall" in d for d in studies) else "runs"
    for data in studies:
        headline = paper_headline(_dict(data.get("seed_study")))
        if headline is not None:
            part.facts.append(("the paper's result" + quick, headline[0]))
            part.reading.append(headline[0])
        for run in _list(data.get(key)):
            if not isinstance(run, dict):
                continue
            status = _text(run.get("status"), out, default="no status")
            completed = status == "completed"
            lines.append(f"{_text(run.get('controller'), out, default='?')}: {status}, peak "
                         f"contact {_num(run, 'peak_contact_force')} N"
                         + ("" if completed else " (before the run ended)"))
            if run.get("controller") == "quad-io" and _num(run, "peak_contact_force") != "?":
                part.facts.append(("Scenario 2 Quad-IO peak contact force" + quick,
                                   f"{_num(run, 'peak_contact_force')} N" + (
                                       "" if completed else " (from a run that did not "
                                       f"complete: {status_kind(status)})")))
        for run in _list(data.get("force_task")):
            if isinstance(run, dict) and run.get("controller") == "quad-io":
                lines.append(f"force task ({_num(run, 'force_setpoint')} N): held "
                             f"{format_value(run.get('held'))}, settling "
                             f"{_num(run, 'settling_time')} s")
    if lines:
        part.reading += ["Wall task: " + "; ".join(lines[:2])] + (
            ["; ".join(lines[2:])] if lines[2:] else [])
    part.data += csvs + _files(folder, "*.npz", out, part)
    return part


def _playback(out: Path) -> Part | None:
    page = out / "playback.html"
    if not regular_file(page, out):
        return None
    return Part(reading=["Both controllers of Scenario 2 side by side (drag to orbit, use the "
                         "timeline to scrub)."], pages=[page])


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

    log = _dict(_read_json(Path(out_dir) / STAGE_LOG, Path(out_dir)))
    seed = log.get("seed") if isinstance(log.get("seed"), int) else None
    platform = log.get("platform") if isinstance(log.get("platform"), str) else None
    return {s.key: s.command(".", log.get("quick") is True, seed, platform) for s in STAGES}


_STYLE = """
body { font-family: sans-serif; max-width: 1400px; margin: 1em auto; padding: 0 1em; color: #222; }
h2 { border-bottom: 1px solid #ccc; padding-bottom: 0.2em; margin-top: 1.6em; }
code { background: #f4f4f4; padding: 0.1em 0.3em; border-radius: 3px; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.9em; }
th, td { border: 1px solid #ddd; padding: 0.2em 0.5em; text-align: left; vertical-align: top; }
table.kv th { background: #fafafa; }
figure { display: block; margin: 0.8em 0; }
figure img { max-width: 100%; height: auto; }
figcaption { font-size: 0.9em; color: #333; max-width: 60em; } figcaption .file { color: #888; }
.reading { background: #f3f7fb; border-left: 4px solid #4a7bb7; padding: 0.4em 0.8em; }
.verdict { font-size: 1.3em; font-weight: bold; }
.good { color: #1a7f37; } .bad { color: #b42318; } .warn { color: #9a6700; }
.alarm { background: #fde8e6; border-left: 6px solid #b42318; color: #b42318;
         padding: 0.3em 0.8em; margin: 0.5em 0; }
.alarm ul { margin: 0.2em 0; }
.quick { background: #fff6e5; border-left: 6px solid #f0a020; padding: 0.4em 0.8em;
         font-weight: bold; }
.headline { font-size: 1.1em; font-weight: bold; }
table.stages tr.bad td { color: #b42318; } table.stages tr.good td { color: #1a7f37; }
.alone { font-size: 0.85em; color: #555; }
.missing { background: #fff6e5; border-left: 4px solid #f0a020; padding: 0.4em 0.8em; }
.regen { font-size: 0.85em; color: #555; }
.thumbs { display: flex; flex-wrap: wrap; gap: 0.8em; }
.thumbs a { display: block; width: 260px; font-size: 0.85em; text-decoration: none; color: #333; }
.thumbs img { width: 260px; max-height: 180px; object-fit: contain; border: 1px solid #ddd; }
img.math { vertical-align: middle; }
iframe.playback { width: 100%; height: 560px; border: 1px solid #ccc; }
"""


#: what each figure of the demo shows, by file stem (the verification's: its own FIGURES)
_CAPTIONS = {
    "mount": "Mounting study: σ_min(Γ) at hover, the worst σ_min over the envelope and the "
             "closed form's factor |e3·(a1 × a2)| over the rotor's mounting angles; red: "
             "Condition 2 fails, circle: the platform file's mounting, star: the optimiser's best.",
    "scenario1_mass": "Scenario 1 (Lissajous path): mean ± std over the Monte-Carlo runs of each "
                      "output's tracking error with a mass mismatch, with and without integral "
                      "action.",
    "scenario1_inertia": "Scenario 1 (Lissajous path): mean ± std over the Monte-Carlo runs of "
                         "each output's tracking error with an inertia mismatch.",
    "scenario2_comparison": "Scenario 2: the Quad and the Quad-IO flown into the wall: contact "
                            "force, velocity, attitude and rotor thrusts over time.",
    "scenario2_saturated": "Scenario 2 with the rotors' thrust saturated at their ranges.",
    "force_task": "Force task: the Quad-IO holding the set-point contact force (force sensor).",
    "force_task_no_sensor": "Force task without a force sensor (force estimated from the "
                            "model).",
}


def figure_caption(path: Path) -> str:
    """The caption of a figure of the demo (what it shows), by its file name; a singularity
    map's from its swept states (``gamma_<x>_<y>.png``); "" for an unknown figure."""
    from ioext_pin.linear.plots import FIGURES

    if path.name in FIGURES and path.parent.name == "verify":
        text = FIGURES[path.name]
        return text[0].upper() + text[1:] + "."
    if path.stem in _CAPTIONS:
        return _CAPTIONS[path.stem]
    swept = re.fullmatch(r"gamma_([a-z0-9]+)_([a-z0-9]+)", path.stem)
    if swept:
        return (f"Singularity map over {swept.group(1)} and {swept.group(2)} (the other states "
                "at hover): Γ left, the internal A right; red: singular, grey: undefined, "
                "dashed: the envelope.")
    return ""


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
        data = _read_json(path, out)
        entry["body"] = _table_view(data, out) if data is not None else "not readable"
    elif path.suffix == ".csv":
        entry["body"], entry["more"] = _csv_view(path, out)
    return entry


def _csv_view(path: Path, out: Path) -> tuple[dict[str, Any] | str, int]:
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

    def cell(text: str, key: str) -> dict[str, Any]:
        if text in ("", "True", "False"):
            return {"text": _cut(text)}
        try:
            return _view(float(text), out, key)
        except ValueError:
            return _view(text, out)
    head = rows[0]
    body = [[cell(c, k) for c, k in zip(row, head)] for row in rows[1:_MAX_CSV_ROWS + 1]]
    return {"rows": {"keys": [_cut(k) for k in head], "rows": body}}, max(
        0, len(rows) - 1 - _MAX_CSV_ROWS)


def has_results(out_dir: str | Path) -> bool:
    """Whether ``out_dir`` holds any part of the report or a demo's stage log."""
    out = Path(out_dir)
    return regular_file(out / STAGE_LOG, out) or len(missing_sections(out)) < len(SECTIONS)


def missing_sections(out_dir: str | Path) -> list[Section]:
    """The sections whose artifacts are not in ``out_dir``."""
    return [s for s in SECTIONS if s.render(Path(out_dir)) is None]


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
    for section in SECTIONS:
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
                    "uri": _png_uri(data), "caption": figure_caption(path)}
                   for path, data in pictures if data is not None]
        first = next((data for _, data in pictures if data is not None), None)
        small = _thumbnail(first) if first is not None else None
        if small is not None:
            thumbs.append({"key": section.key, "title": section.title, "uri": _png_uri(small)})
        elif first is not None:
            part.problems.append(f"{figures[0]['name']}: not an image")
        entry |= {"figures": figures, "reading": [line for line in part.reading if line],
                  "problems": part.problems, "forms": part.forms,
                  "pages": [{"name": p.stem, "href": _href(p, base)} for p in part.pages],
                  "data": [_data_entry(p, out, base) for p in part.data]}
    return {"folder": out.resolve().name,
            "stamp": datetime.datetime.now().isoformat(timespec="seconds"),
            "where": where, "report_command": commands["report"], "style": _STYLE,
            "summary": _summary(out, facts) | {"verdict": verdict, "thumbs": thumbs,
                                                "missing": missing},
            "alone": _alone_note(out),
            "sections": sections}


def _summary(out: Path, facts: list[tuple[str, str]]) -> dict[str, Any]:
    """The first screen: ``alarm`` lines (red), ``theorem`` line and ``theorem_cls``,
    ``headline`` (the paper's result) and ``headline_cls``, ``quick`` note, ``stages`` rows,
    ``facts`` and ``cls`` of the whole (good only when nothing failed and Theorem 1 is proven).
    """
    from ioext_pin.pipeline import STAGES
    from ioext_pin.report_summary import (
        BAD,
        GOOD,
        WARN,
        alarm,
        quick_note,
        stage_rows,
        theorem_line,
    )

    log = _dict(_read_json(out / STAGE_LOG, out)) if regular_file(out / STAGE_LOG, out) else {}
    check = _read_json(out / "check.json", out) if regular_file(out / "check.json", out) else None
    check = check if isinstance(check, dict) else None
    theorem, theorem_cls = theorem_line(check)
    lines = alarm(log, check)
    headline = next((value for label, value in facts if label.startswith("the paper's result")),
                    None)
    headline_cls = "" if headline is None else (GOOD if "reproduced" in headline else BAD)
    cls = BAD if lines or theorem_cls == BAD else GOOD if theorem_cls == GOOD else WARN
    rows = stage_rows(log, [s.key for s in STAGES]) if log else []
    for row in rows:                                   # messages name files by relative path
        row["reason"] = _relative_text(row["reason"], out)
    return {"alarm": [_relative_text(line, out) for line in lines], "theorem": theorem,
            "theorem_cls": theorem_cls, "headline": headline, "headline_cls": headline_cls,
            "quick": quick_note(log), "stages": rows,
            "facts": [(label, value) for label, value in facts
                      if not label.startswith("the paper's result")], "cls": cls}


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
    out_dir : folder holding the artifacts (see the module docstring).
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

"""The mounting section: where the auxiliary rotors may be mounted, from the mount stage's
``mount.json`` and figures (``ioext map --mount``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ioext_pin.report.part import Part, declared, loaded_object, present, stage_files
from ioext_pin.report.text import as_dict, num, text

__all__ = ["read"]


def _where(entry: dict[str, Any], out: Path) -> str:
    """A mount's parameters: ``name = value°`` pairs."""
    return ", ".join(f"{k} = {text(v, out)}°" for k, v in as_dict(entry.get("params")).items())


def read(out: Path) -> Part | None:
    """The mounting section of output folder ``out``; None without ``mount.json``."""
    if not present(out, "mount"):
        return None
    part = Part()
    part.figures = stage_files(out, "mount", "*.png", part)
    data = loaded_object(part, declared(out, "mount"), out)
    part.data += stage_files(out, "mount", "*.html", part)
    if data is None:
        return part
    nominal, best = as_dict(data.get("nominal")), as_dict(data.get("best"))
    failing = text(data.get("failing_set") or data.get("closed_form"), out, default="")
    distance = num(data, "nominal_distance_deg")
    if failing:
        part.facts.append(("mountings failing Condition 2", failing))
    if distance != "?":
        part.facts.append(("nominal mount's distance from the failing set", f"{distance}°"))
    best_note = text(data.get("best_note"), out, default="")
    part.facts.append(("best mounting (optimiser)", f"{_where(best, out) or '?'}"
                       + (f" ({best_note})" if best_note else "")))
    part.reading = [
        failing + (f"; the nominal mount is {distance}° from it." if distance != "?" else "."),
        f"Nominal mount ({_where(nominal, out)}): worst σ_min over the envelope "
        f"{num(nominal, 'worst_sigma_min')} (local search); best mounting found by the "
        f"optimiser ({_where(best, out)}): {num(best, 'worst_sigma_min')}"
        + (f" — {best_note}" if best_note else "") + ".",
        f"The map's red cells ({text(data.get('x'), out)} × {text(data.get('y'), out)} grid) "
        "mark where the failing set crosses a cell: a set of measure zero, not a share of "
        "mountings."]
    return part

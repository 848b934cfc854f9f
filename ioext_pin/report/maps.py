"""The singularity-map section: the maps of the maps and maps_thrust stages (``ioext map``),
the closed forms of det Γ and det A (``closed_form.json``, rendered from their LaTeX), the
worst case found by local search (``worst_case.json``) and, beside them, the proof over the
envelope from ``check.json``."""

from __future__ import annotations

from pathlib import Path

from ioext_pin.report.check import check_data
from ioext_pin.report.images import math_image
from ioext_pin.report.part import Part, declared, loaded_object, ordered, present, stage_files
from ioext_pin.report.summary import proof_reading
from ioext_pin.report.text import as_dict, as_list, num, text

__all__ = ["read", "search_readings"]


def read(out: Path) -> Part | None:
    """The maps section of output folder ``out``; None without any map or table of the maps
    stage."""
    part = Part()
    pictures = stage_files(out, "maps", "*.png", part)
    tables = stage_files(out, "maps", "*.json", part)
    if not pictures and not tables:
        return None
    pictures += stage_files(out, "maps_thrust", "*.png", part)
    part.figures = ordered(pictures, ("phi_theta", "phi_f3"))
    closed = declared(out, "maps", "closed_form.json")
    forms = loaded_object(part, closed, out) if present(out, "maps", "closed_form.json") else None
    if forms is None:
        part.problems.append(f"closed forms missing ({closed.relative_to(out)})")
    else:
        for name, label in (("det_gamma", "det Γ"), ("det_A", "det A")):
            if name in forms:
                latex = text(forms.get(name + "_latex"), out, default="")
                part.forms.append({"label": label, "latex": latex,
                                   "image": math_image(latex) or "",
                                   "text": text(forms[name], out)})
        part.reading = [
            f"det Γ = {text(forms.get('det_gamma'), out)}: singular set "
            f"{text(forms.get('singular_set'), out)}; undefined where "
            f"{text(forms.get('undefined_set'), out)}.",
            f"The closed form matches the numerical grid to "
            f"{num(forms, 'grid_max_rel_error')} (relative) on "
            f"{text(forms.get('grid_points_compared'), out)} points."]
    search_readings(part, out, "maps")
    part.data += [p for p in tables if p not in part.data]
    part.data += stage_files(out, "maps", "*.html", part)
    return part


def search_readings(part: Part, out: Path, key: str) -> None:
    """Append to ``part.reading`` the worst case of stage ``key``'s ``worst_case.json`` (found
    by local search: a sample) and the proof of Γ over the envelope from ``check.json``."""
    if present(out, key, "worst_case.json"):
        found = loaded_object(part, declared(out, key, "worst_case.json"), out)
        if found is not None:
            bounds = ", ".join(text(b, out) for b in as_list(found.get("at_bounds")))
            part.reading.append(
                f"Worst case found by local search over the envelope (a sample, not a bound): "
                f"{text(found.get('metric'), out, default='?')} = {num(found, 'value')} (seed "
                f"{text(found.get('seed'), out)}; at bounds: {bounds or 'none'}).")
    check = check_data(out)
    if check is not None:
        part.reading.append("Over the whole envelope (ioext check): "
                            + proof_reading("Γ", as_dict(check.get("condition2"))) + ".")

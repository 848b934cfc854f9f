"""The Scenario 1 section: the Lissajous path's Monte-Carlo robustness study (mass and inertia
mismatch, with and without integral action), from the scenario1 stage's JSON tables and figures
(``ioext simulate scenario1 --study``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ioext_pin.formatting import format_number
from ioext_pin.report.part import Part, loaded, ordered, stage_files
from ioext_pin.report.stages import quick_label
from ioext_pin.report.text import as_dict, get, is_number, num, text

__all__ = ["read"]


def _error_means(table: dict[str, Any], case: str) -> str:
    """The mean |e| of every output of study case ``case``: ``vx 0.01, vy 0.02, ...``."""
    return ", ".join(f"{k} {num(v, 'mean')}"
                     for k, v in as_dict(table.get(case)).items() if isinstance(v, dict))


def read(out: Path) -> Part | None:
    """The Scenario 1 section of output folder ``out``; None without any figure or table of
    the scenario1 stage."""
    part = Part()
    tables = stage_files(out, "scenario1", "*.json", part)
    pictures = stage_files(out, "scenario1", "*.png", part)
    if not pictures and not tables:
        return None
    part.figures = ordered(pictures, ("mass", "inertia"))
    quick = quick_label(out, "scenario1")
    for path in tables:
        data = loaded(part, path, out)
        table = get(data, "table")
        if not isinstance(table, dict):
            continue
        bounds = as_dict(data.get("bounds"))
        statuses = as_dict(data.get("statuses"))
        cases = ("mass/integral", "mass/no integral")
        done = [as_dict(statuses.get(c)).get("completed") for c in cases]
        total = [sum(v for v in as_dict(statuses.get(c)).values() if is_number(v)) for c in cases]
        complete = bool(statuses) and all(d == t for d, t in zip(done, total))
        runs = ("every run completed" if complete else
                f"from {done[0]} of {total[0]} / {done[1]} of {total[1]} completed runs, the "
                "others did not complete (their means cover the time they flew)"
                if statuses else "run statuses not recorded")
        part.reading = [
            f"{text(data.get('runs'), out)} Monte-Carlo runs per case{quick} (seed "
            f"{text(data.get('seed'), out)}), mass mismatch {num(bounds, 'mass', 100)} %, "
            f"inertia mismatch {num(bounds, 'inertia', 100)} % "
            f"({text(data.get('draw'), out, default='fixed')} draw); {runs}.",
            f"Mean |e| with mass mismatch, with integral action: "
            f"{_error_means(table, 'mass/integral')}; without: "
            f"{_error_means(table, 'mass/no integral')} (m/s, rad)."]
        vz = [get(table, case, "vz", "mean") for case in cases]
        if all(isinstance(v, float) for v in vz):
            part.facts.append((f"Scenario 1 mean |e_vz| (mass mismatch), integral / none{quick}",
                               f"{format_number(vz[0])} / {format_number(vz[1])} m/s"
                               + ("" if complete else f" ({runs})")))
    part.data += (stage_files(out, "scenario1", "*.csv", part)
                  + stage_files(out, "scenario1", "*.npz", part))
    return part

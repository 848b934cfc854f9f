"""The Scenario 2 section: the wall contact of the Quad and the Quad-IO (the paper's headline
result from the seed study, the peak contact forces, the force task), from the scenario2
stage's JSON tables, figures and CSV files (``ioext simulate scenario2 --study``, or a plain
``simulate --json`` summary)."""

from __future__ import annotations

from pathlib import Path

from ioext_pin.formatting import format_value
from ioext_pin.report.part import Part, loaded, ordered, stage_files
from ioext_pin.report.stages import quick_label
from ioext_pin.report.summary import paper_headline
from ioext_pin.report.text import as_dict, as_list, num, text

__all__ = ["read"]


def read(out: Path) -> Part | None:
    """The Scenario 2 section of output folder ``out``; None without any table, figure or CSV
    of the scenario2 stage."""
    from ioext_pin.sim.status import status_kind

    part = Part()
    tables = stage_files(out, "scenario2", "*.json", part)
    pictures = stage_files(out, "scenario2", "*.png", part)
    csvs = stage_files(out, "scenario2", "*.csv", part)
    if not (tables or pictures or csvs):
        return None
    part.figures = ordered(pictures, ("comparison", "quad-io", "quad", "force"))
    quick = quick_label(out, "scenario2")
    lines = []
    studies = [d for d in (loaded(part, path, out) for path in tables) if isinstance(d, dict)]
    # the study summary's wall runs; else a plain ``simulate --json`` summary (not index.json)
    key = "wall" if any("wall" in d for d in studies) else "runs"
    for data in studies:
        headline = paper_headline(as_dict(data.get("seed_study")))
        if headline is not None:
            part.facts.append(("the paper's result" + quick, headline[0]))
            part.reading.append(headline[0])
        for run in as_list(data.get(key)):
            if not isinstance(run, dict):
                continue
            status = text(run.get("status"), out, default="no status")
            completed = status == "completed"
            lines.append(f"{text(run.get('controller'), out, default='?')}: {status}, peak "
                         f"contact {num(run, 'peak_contact_force')} N"
                         + ("" if completed else " (before the run ended)"))
            if run.get("controller") == "quad-io" and num(run, "peak_contact_force") != "?":
                part.facts.append(("Scenario 2 Quad-IO peak contact force" + quick,
                                   f"{num(run, 'peak_contact_force')} N" + (
                                       "" if completed else " (from a run that did not "
                                       f"complete: {status_kind(status)})")))
        for run in as_list(data.get("force_task")):
            if isinstance(run, dict) and run.get("controller") == "quad-io":
                lines.append(f"force task ({num(run, 'force_setpoint')} N): held "
                             f"{format_value(run.get('held'))}, settling "
                             f"{num(run, 'settling_time')} s")
    if lines:
        part.reading += ["Wall task: " + "; ".join(lines[:2])] + (
            ["; ".join(lines[2:])] if lines[2:] else [])
    part.data += csvs + stage_files(out, "scenario2", "*.npz", part)
    return part

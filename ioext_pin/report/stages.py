"""The demo's stage log (``logs/stages.json``, :data:`ioext_pin.pipeline.STAGE_LOG`, written by
``ioext demo``) as the report reads it: the regenerate line of every stage, the quick-run labels
of the studies and the first screen (:mod:`ioext_pin.report.summary` on the parsed log and
``check.json``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ioext_pin.pipeline import ARM_STAGES, STAGE_LOG, STAGES, Stage
from ioext_pin.report.check import check_data
from ioext_pin.report.part import read_json
from ioext_pin.report.summary import (
    BAD,
    GOOD,
    WARN,
    alarm,
    logged_option,
    plant_note,
    quick_note,
    stage_rows,
    theorem_line,
)
from ioext_pin.report.text import as_dict, get, relative_text

__all__ = ["stage_log", "stage_commands", "logged_stages", "quick_label", "first_screen"]


def stage_log(out: Path) -> dict[str, Any]:
    """The parsed stage log of output folder ``out``; ``{}`` without one (parts made by hand)."""
    return as_dict(read_json(out / STAGE_LOG, out))


def stage_commands(out_dir: str | Path) -> dict[str, str]:
    """The command line of every stage, as ``ioext demo`` recorded it in ``logs/stages.json``.

    Commands are relative to the output folder (run them from inside it), with the demo's
    ``--quick`` arguments and ``--seed`` when it used them. Without a log (the parts were made
    by hand), the default arguments of :mod:`ioext_pin.pipeline`.
    """
    log = stage_log(Path(out_dir))
    seed = log.get("seed") if isinstance(log.get("seed"), int) else None
    platform = log.get("platform") if isinstance(log.get("platform"), str) else None
    plant = log.get("plant") if isinstance(log.get("plant"), str) else None
    recorded = as_dict(log.get("stages"))
    commands = {}
    for s in logged_stages(log):
        line = as_dict(recorded.get(s.key)).get("command")
        commands[s.key] = (line if isinstance(line, str)
                           else s.command(".", log.get("quick") is True, seed, platform, plant))
    return commands


def logged_stages(log: dict[str, Any]) -> tuple[Stage, ...]:
    """The stages of the demo that wrote ``log``: :data:`~ioext_pin.pipeline.ARM_STAGES` when
    it ran an aerial manipulator, else :data:`~ioext_pin.pipeline.STAGES`."""
    return ARM_STAGES if log.get("arm") is True else STAGES


def quick_label(out: Path, key: str) -> str:
    """`` (quick: N runs × T s)`` when ``ioext demo --quick`` made stage ``key``, else ``""``."""
    log = stage_log(out)
    if quick_note(log) is None:
        return ""
    command = str(get(log, "stages", key, "command") or "")
    runs = logged_option(command, "--mc")
    seconds = logged_option(command, "--set", "duration=")
    unit = "seeds per variant" if key == "scenario2" else "runs per case"
    return f" (QUICK run: {runs or 'default'} {unit} × {seconds or 'default'} s)"


def first_screen(out: Path, facts: list[tuple[str, str]]) -> dict[str, Any]:
    """The first screen: ``alarm`` lines (red), ``theorem`` line and ``theorem_cls``,
    ``headline`` (the paper's result) and ``headline_cls``, ``quick`` note, ``plant`` (the
    model and the plant flown), ``stages`` rows,
    ``facts`` (the sections' ``facts``, the headline left out) and ``cls`` of the whole (good
    only when nothing failed and Theorem 1 is proven)."""
    log = stage_log(out)
    check = check_data(out)
    theorem, theorem_cls = theorem_line(check)
    lines = alarm(log, check)
    headline = next((value for label, value in facts if label.startswith("the paper's result")),
                    None)
    headline_cls = "" if headline is None else (GOOD if "reproduced" in headline else BAD)
    cls = BAD if lines or theorem_cls == BAD else GOOD if theorem_cls == GOOD else WARN
    rows = stage_rows(log, [s.key for s in logged_stages(log)]) if log else []
    for row in rows:                                   # messages name files by relative path
        row["reason"] = relative_text(row["reason"], out)
    return {"alarm": [relative_text(line, out) for line in lines], "theorem": theorem,
            "theorem_cls": theorem_cls, "headline": headline, "headline_cls": headline_cls,
            "quick": quick_note(log), "plant": plant_note(log), "stages": rows,
            "facts": [(label, value) for label, value in facts
                      if not label.startswith("the paper's result")], "cls": cls}

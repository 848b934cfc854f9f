"""The report's first screen, from parsed artifacts: what failed (in red, first), every stage's
status, Theorem 1's proof status, the paper's headline result, how quick the run was and which
plant flew.

Plain data in, plain strings out (the template escapes them); nothing here reads a file: the
section readers (:mod:`ioext_pin.report.stages`, :mod:`ioext_pin.report.scenario2`, ...) parse
``logs/stages.json``, ``check.json`` and the studies' JSON and pass them in. The words are
the commands' own (``passed`` / ``failed`` / ``error`` of :mod:`ioext_pin.stage_verdicts`,
``proven`` / ``violated`` / ``undecided`` of ``check``, the run statuses of
:mod:`ioext_pin.sim.status`).
"""

from __future__ import annotations

import shlex
from collections.abc import Iterable
from pathlib import PurePath
from typing import Any

from ioext_pin.formatting import format_number
from ioext_pin.pipeline import ARM_STAGES, STAGES
from ioext_pin.report.text import as_dict, as_list

__all__ = ["stage_rows", "alarm", "logged_option", "theorem_line", "proof_reading", "quick_note",
           "plant_note", "paper_headline", "run_length", "study_counts", "GOOD", "BAD", "WARN"]

GOOD, BAD, WARN = "good", "bad", "warn"
_MAX_REASON = 300          # characters of a stage's reason on the first screen


def _short(text: object) -> str:
    line = str(text)
    return line if len(line) <= _MAX_REASON else line[:_MAX_REASON] + "..."


def stage_rows(log: dict[str, Any], keys: Iterable[str]) -> list[dict[str, str]]:
    """One row per pipeline stage ``keys`` (in that order; the report itself, being written, is
    left out): ``key``, ``status`` (``passed`` / ``failed`` / ``error``, or ``not run`` when the
    log has no entry), ``exit``, ``seconds``, ``reason`` (the first reason, cut) and ``cls``."""
    stages = as_dict(log.get("stages"))
    rows = []
    for key in (k for k in keys if k != "report"):
        entry = as_dict(stages.get(key))
        status = str(entry.get("status", "not run"))
        reasons = as_list(entry.get("reasons"))
        more = f" (+{len(reasons) - 1} more)" if len(reasons) > 1 else ""
        rows.append({"key": key, "status": status,
                     "exit": str(entry.get("exit", "")),
                     "seconds": str(entry.get("seconds", "")),
                     "reason": _short(reasons[0]) + more if reasons else "",
                     "cls": GOOD if status == "passed" else WARN if status == "not run" else BAD})
    return rows


def alarm(log: dict[str, Any], check: dict[str, Any] | None) -> list[str]:
    """The lines of the red banner: every stage the demo recorded as not passed (in pipeline
    order), with its first reason, and Theorem 1 when ``check.json`` says violated (also
    without a demo log)."""
    lines = []
    failures = [as_dict(f) for f in as_list(log.get("failures"))]
    order = {s.key: i for i, s in enumerate(ARM_STAGES if log.get("arm") is True else STAGES)}
    for failure in sorted(failures, key=lambda f: order.get(str(f.get("stage")), len(order))):
        reasons = as_list(failure.get("reasons"))
        lines.append(f"stage {failure.get('stage')} {failure.get('status')}"
                     + (f": {_short(reasons[0])}" if reasons else ""))
    verdict = as_dict(check).get("verdict")
    if verdict == "violated" and not any(line.startswith("stage check") for line in lines):
        lines.append("Theorem 1 violated (check.json)")
    return lines


def _state(state: Any) -> str:
    """A state dict by its nonzero coordinates: ``f3 = 17.7 (every other state 0)``."""
    values = {k: format_number(float(v)) for k, v in as_dict(state).items()
              if isinstance(v, (int, float)) and not isinstance(v, bool)}
    items = [f"{k} = {v}" for k, v in values.items() if v != "0"]
    zeros = len(values) - len(items)
    return (", ".join(items) or "every state 0") + (
        " (every other state 0)" if items and zeros else "")


def proof_reading(matrix: str, entry: dict[str, Any]) -> str:
    """One sentence on the proof of ``matrix`` (``Γ``, ``A``) from a ``check.json`` condition
    entry (``status``, ``bound``, ``proof``): the proven bound, the failing state, or what is
    left open; without a proof, that the sampled minimum is not a bound."""
    proof = as_dict(entry.get("proof"))
    status = str(entry.get("status") or proof.get("status") or "unproven")
    bound = entry.get("bound", proof.get("bound"))
    if status == "proven" and isinstance(bound, (int, float)):
        return (f"σ_min({matrix}) ≥ {format_number(float(bound))} for every state of the "
                f"envelope: proven (interval branch and bound, {proof.get('boxes', '?')} boxes"
                + ("; a cached proof" if proof.get("cached") is True else "") + ")")
    failing = [p for p in entry.get("operating_points", []) if isinstance(p, dict)
               and p.get("status") not in (None, "nonsingular")] \
        if isinstance(entry.get("operating_points"), list) else []
    if failing:                   # the operating point is evaluated exactly, before any proof
        point = failing[0]
        return (f"{matrix} {point.get('status')} at the {point.get('name')} "
                f"({_state(point.get('state'))})")
    if status == "violated":
        found = as_dict(proof.get("counterexample"))
        sigma = found.get("sigma_min")
        return (f"{matrix} singular inside the envelope: violated at {_state(found.get('state'))}"
                + (f" (σ_min {format_number(float(sigma))})"
                   if isinstance(sigma, (int, float)) else ""))
    if status == "undecided":
        seen = proof.get("smallest_sigma_min_seen")
        open_share = proof.get("open_fraction")
        return (f"σ_min({matrix}) undecided: "
                + (f"{format_number(100 * float(open_share))} % of the envelope left open "
                   "when the proof's budget ran out" if isinstance(open_share, (int, float))
                   else f"part of the envelope left open ({proof.get('message') or 'budget'})")
                + "; smallest value seen "
                + (format_number(float(seen)) if isinstance(seen, (int, float)) else "?")
                + " is a sample, not a bound")
    sampled = entry.get("sigma_min")
    return (f"σ_min({matrix}) not proven: smallest of the sampled states "
            + (format_number(float(sampled)) if isinstance(sampled, (int, float)) else "?")
            + " (a sample, not a bound: the check ran with --no-prove; `ioext check` proves it)")


def theorem_line(check: dict[str, Any] | None) -> tuple[str, str]:
    """Theorem 1's verdict line and its colour: green only when proven over the envelope."""
    if not check:
        return "Theorem 1: not checked", WARN
    verdict = str(check.get("verdict", "unknown"))
    c2 = as_dict(check.get("condition2"))
    text = f"Theorem 1: {verdict} — " + proof_reading("Γ", c2)
    if verdict == "proven":
        return text, GOOD
    return text, BAD if verdict in ("violated", "undecided", "unknown") else WARN


def logged_option(command: str, flag: str, prefix: str = "") -> str | None:
    """The last value of ``flag`` (``--set`` with ``prefix``: its ``key=`` value) on a logged
    command line."""
    try:
        words = shlex.split(command)
    except ValueError:
        return None
    found = None
    for i, word in enumerate(words[:-1]):
        if word == flag and words[i + 1].startswith(prefix):
            found = words[i + 1][len(prefix):]
    return found


def quick_note(log: dict[str, Any]) -> str | None:
    """For a ``--quick`` demo, what was shortened (runs x seconds, map resolutions), from the
    logged command lines; ``None`` for a full run."""
    if log.get("quick") is not True:
        return None
    stages = as_dict(log.get("stages"))
    parts = []
    for key, label, unit in (("scenario1", "Scenario 1", "runs per case"),
                             ("scenario2", "Scenario 2", "seeds per variant")):
        command = str(as_dict(stages.get(key)).get("command", ""))
        runs = logged_option(command, "--mc")
        seconds = logged_option(command, "--set", "duration=")
        if runs or seconds:
            parts.append(f"{label} {runs or '?'} {unit} × {seconds or 'default'} s")
    for key, label in (("maps", "maps"), ("mount", "mount study"), ("arm_maps", "joint map")):
        res = logged_option(str(as_dict(stages.get(key)).get("command", "")), "--res")
        if res:
            parts.append(f"{label} at {res} points per axis")
    for key, label in (("arm_run", "Scenario 1 run"), ("export", "export replays")):
        command = str(as_dict(stages.get(key)).get("command", ""))
        seconds = (logged_option(command, "--set", "duration=") if key == "arm_run"
                   else logged_option(command, "--duration"))
        if seconds:
            parts.append(f"{label} {seconds} s")
    return ("QUICK RUN (ioext demo --quick), numbers are smoke-test sized, not the paper's"
            + (": " + "; ".join(parts) if parts else "")
            + ". Run `ioext demo` without --quick for the full studies.")


def plant_note(log: dict[str, Any]) -> str | None:
    """The model of the demo's stages and the true plant its flying stages (verify, Scenario 1,
    Scenario 2) flew, from the log's ``platform`` and ``plant`` (``ioext demo PLATFORM --plant
    PLANT``; file names, not paths); None without a log."""
    if not log:
        return None
    platform, plant = log.get("platform"), log.get("plant")
    model = PurePath(platform).name if isinstance(platform, str) else "the bundled Quad-IO"
    if isinstance(plant, str):
        return (f"Model: {model}; plant flown by verify, Scenario 1 and Scenario 2: "
                f"{PurePath(plant).name} (--plant)")
    if isinstance(platform, str):
        return f"Model and plant flown: {model}"
    return "Model: the bundled Quad-IO; plant flown: each stage's default"


def study_counts(rows: Iterable[Any]) -> dict[str, dict[str, int]]:
    """Run statuses of ``rows`` (dicts with ``controller`` and ``status``) counted by
    controller and vocabulary word (completed / diverged / stopped / infeasible / ...)."""
    from ioext_pin.sim.status import status_kind

    counts: dict[str, dict[str, int]] = {}
    for row in rows:
        row = as_dict(row)
        if "controller" in row and "status" in row:
            kinds = counts.setdefault(str(row["controller"]), {})
            kind = status_kind(str(row["status"]))
            kinds[kind] = kinds.get(kind, 0) + 1
    return counts


def run_length(rows: Iterable[Any]) -> float | None:
    """The longest ``t_end`` (s) of ``rows``: the length of the runs that completed."""
    ends = [float(r["t_end"]) for r in rows
            if isinstance(r, dict) and isinstance(r.get("t_end"), (int, float))]
    return max(ends) if ends else None


def _share(counts: dict[str, int], word: str) -> str:
    return f"{counts.get(word, 0)} of {sum(counts.values())}"


def paper_headline(seed_study: dict[str, Any]) -> tuple[str, str] | None:
    """The paper's Scenario 2 result from the seed study (``rows`` of runs): how many seeds the
    Quad lost (diverged or stopped by a limit) and how many the Quad-IO completed, with the run
    length; green only when every Quad-IO run completed. ``None`` without rows."""
    rows = as_list(seed_study.get("rows"))
    counts = study_counts(rows)
    quad, quad_io = counts.get("quad", {}), counts.get("quad-io", {})
    if not quad and not quad_io:
        return None
    length = run_length(rows)
    lost = sum(n for word, n in quad.items() if word != "completed")
    seeds = seed_study.get("seeds")
    text = (f"Scenario 2 (wall contact, {sum(quad_io.values()) or sum(quad.values())} runs per "
            f"controller" + (f", {seeds} seeds per variant" if isinstance(seeds, int) else "")
            + f", {format_number(length) if length is not None else '?'} s each): Quad lost "
            f"the wall (diverged or stopped) in {lost} of {sum(quad.values())} runs; Quad-IO "
            f"completed {_share(quad_io, 'completed')}")
    others = {w: n for w, n in quad_io.items() if w != "completed"}
    if others:
        text += " (" + ", ".join(f"{n} {w}" for w, n in sorted(others.items())) + ")"
    if quad.get("completed"):
        text += (f"; the {quad['completed']} Quad run(s) that completed had not diverged when "
                 "they stopped")
    paper = lost == sum(quad.values()) and not others and bool(quad_io)
    return text + (". The paper's result reproduced." if paper else
                   ". NOT the paper's result (Quad diverges in every seed, Quad-IO completes)."), \
        GOOD if paper else BAD

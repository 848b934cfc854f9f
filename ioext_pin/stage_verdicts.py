"""The verdict of each stage of the main job (``ioext demo``), read from the files it wrote.

An exit code says whether a stage ran; this says what it found, in the words of the command
that found it, for ``logs/stages.json`` and the report. :func:`stage_verdict` returns
``{"status", "reasons", "runs"?}`` with ``status`` one of

- ``"passed"``: the stage's verdict is positive (Theorem 1 holds, the verification PASSED, every
  Quad-IO run completed);
- ``"failed"``: a negative verdict (exit 1, or a study whose Quad-IO runs did not all complete:
  a study exits 0 once its files are written), ``reasons`` says which, e.g. ``"singular at t =
  0.000 s: cond(Gamma) = ..."``;
- ``"error"``: the stage could not run (exit 2 or 3, or its output is missing).

The Quad runs of Scenario 2 are the paper's comparison (the plain platform is expected to lose
the wall): they are counted in ``runs`` but do not fail the stage. ``runs`` (studies) counts the
statuses by vocabulary word (:data:`ioext_pin.sim.status.STATUS_KINDS`), per controller, so a
mean error can be quoted with the number of runs it comes from.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Iterable
from pathlib import Path
from typing import Any

__all__ = ["stage_verdict", "PASSED", "FAILED", "ERROR"]

PASSED, FAILED, ERROR = "passed", "failed", "error"


def _read(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _counts(rows: Iterable[dict[str, Any]]) -> dict[str, dict[str, int]]:
    """Status counts by controller and vocabulary word."""
    from ioext_pin.sim.status import status_kind

    out: dict[str, Counter[str]] = {}
    for row in rows:
        out.setdefault(str(row.get("controller")), Counter())[status_kind(str(row["status"]))] += 1
    return {c: dict(sorted(k.items())) for c, k in out.items()}


def _first_failures(rows: Iterable[dict[str, Any]], controller: str, limit: int = 3) -> list[str]:
    from ioext_pin.sim.status import failed

    bad = [r for r in rows if r.get("controller") == controller and failed(str(r["status"]))]
    seed = lambda r: "" if "seed" not in r else f" (seed {r['seed']})"  # noqa: E731
    return [f"{controller} run{seed(r)}: {r['status']}" for r in bad[:limit]]


def _study_rows(key: str, folder: Path) -> list[dict[str, Any]] | None:
    """Every run of a study stage with its controller and status, or None without its JSON."""
    if key == "scenario1":
        data = _read(folder / "scenario1_robustness.json")
        if not isinstance(data, dict):
            return None
        return [{"controller": "quad-io", "case": case, **run}
                for case, runs in data.get("runs_detail", {}).items() for run in runs]
    data = _read(folder / "scenario2.json")
    if not isinstance(data, dict):
        return None
    rows = [dict(r) for part in ("wall", "saturated") for r in data.get(part, [])]
    rows += [dict(r) for r in data.get("seed_study", {}).get("rows", [])]
    return rows


def _check_reasons(data: dict[str, Any]) -> list[str]:
    """The negative verdicts of ``ioext check --json``'s output, in the check's words: Theorem
    1's (with the first operating point that failed, or the proof's answer) and feasibility's."""
    out = []
    verdict = data.get("verdict")
    if verdict != "proven":
        why = ""
        for part in ("condition2", "internal_A"):
            block = data.get(part)
            points = block.get("operating_points", []) if isinstance(block, dict) else []
            bad = [p for p in points if isinstance(p, dict) and p.get("status") != "nonsingular"]
            if bad:
                state = bad[0].get("state") or {}
                nonzero = ", ".join(f"{k}={v:.4g}" for k, v in state.items()
                                    if isinstance(v, (int, float)) and v != 0) or "0"
                why = (f": {bad[0].get('matrix')} {bad[0].get('status')} at the "
                       f"{bad[0].get('name')} ({nonzero})")
                break
            if isinstance(block, dict) and block.get("status") in ("violated", "undecided"):
                why = f": {block.get('matrix', part)} {block.get('status')} by the proof"
                break
        out.append(f"Theorem 1 {verdict}{why}")
    feasibility = data.get("feasibility")
    if isinstance(feasibility, dict) and feasibility.get("status") == "infeasible":
        out.append("infeasible: " + "; ".join(map(str, feasibility.get("problems", []))))
    return out


def stage_verdict(key: str, code: int, out: Path, messages: Iterable[str] = ()) -> dict[str, Any]:
    """The verdict of stage ``key`` that exited with ``code``, its files under the demo folder
    ``out``; ``messages``: the ``ioext: ...`` lines it printed on standard error (reasons)."""
    reasons = [m.removeprefix("ioext: ") for m in messages]
    if code not in (0, 1):
        return {"status": ERROR, "reasons": reasons or [f"exit {code}"]}
    if key in ("scenario1", "scenario2"):
        rows = _study_rows(key, out / key)
        if rows is None:
            return {"status": ERROR, "reasons": reasons + [f"{key}: no study JSON written"]}
        runs = _counts(rows)
        failures = _first_failures(rows, "quad-io")
        quad_io = runs.get("quad-io", {})
        done, total = quad_io.get("completed", 0), sum(quad_io.values())
        if failures:
            failures.insert(0, f"{total - done} of {total} Quad-IO runs did not complete")
        return {"status": FAILED if failures or code else PASSED,
                "reasons": failures + reasons, "runs": runs}
    if key == "verify":
        data = _read(out / "verify" / "verify.json")
        if isinstance(data, dict):         # an aerial manipulator's verify: its verdict word
            passed = data.get("passed", data.get("verdict") == "verified")
            return {"status": PASSED if passed and not code else FAILED,
                    "reasons": list(data.get("reasons", [])) or reasons}
    if key == "check":
        data = _read(out / "check.json")
        if isinstance(data, dict) and code:
            return {"status": FAILED, "reasons": _check_reasons(data) or reasons}
    return {"status": FAILED if code else PASSED, "reasons": reasons if code else []}

"""The condition-check section: Theorem 1's verdict, Condition 2's and the internal A's proof
status and the sampled check, from the check stage's ``check.json`` (``ioext check
--json``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ioext_pin.report.part import Part, declared, loaded_object, present, read_json
from ioext_pin.report.summary import proof_reading
from ioext_pin.report.text import as_dict, as_list, get, num, text

__all__ = ["read", "check_data"]


def check_data(out: Path) -> dict[str, Any] | None:
    """The parsed ``check.json`` of ``out`` when it holds an object (other sections and the
    first screen quote it), else None."""
    data = read_json(declared(out, "check"), out)
    return data if isinstance(data, dict) else None


def read(out: Path) -> Part | None:
    """The check section of output folder ``out``; None without ``check.json``."""
    if not present(out, "check"):
        return None
    part = Part()
    data = loaded_object(part, declared(out, "check"), out)
    if data is None:
        return part
    verdict = text(data.get("verdict"), out, default="unknown")
    c1 = get(data, "condition1", "holds")
    c2, a = as_dict(data.get("condition2")), as_dict(data.get("internal_A"))
    feasible = get(data, "feasibility", "status")
    part.facts = [("verdict (Theorem 1)", verdict),
                  ("Condition 2 over the envelope (Γ)", proof_reading("Γ", c2)),
                  ("internal A over the envelope", proof_reading("A", a))]
    if isinstance(feasible, str):
        part.facts.append(("feasibility (rotor ranges)", feasible))
    hover = [p for p in as_list(c2.get("operating_points")) if isinstance(p, dict)]
    part.reading = [
        f"Condition 1 {'holds' if c1 is True else 'fails'}. Condition 2: "
        + proof_reading("Γ", c2) + "; internal A: " + proof_reading("A", a) + ".",
        *(f"At the {text(p.get('name'), out)}: {text(p.get('matrix'), out)} "
          f"{text(p.get('status'), out)}, σ_min {num(p, 'sigma_min')}." for p in hover),
        f"Sampled check ({text(data.get('samples'), out)} states, seed "
        f"{text(data.get('seed'), out)}; samples, not a bound): smallest σ_min of Γ "
        f"{num(c2, 'sigma_min')}, of the internal A {num(a, 'sigma_min')}; worst "
        f"conditioning of Γ {num(c2, 'cond_max')}."]
    return part

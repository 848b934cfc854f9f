"""The captions of the demo's figures: what each shows, by file name (the verification's from
its own :data:`ioext_pin.linear.plots.FIGURES`, a singularity map's from its swept states)."""

from __future__ import annotations

import re
from pathlib import Path

from ioext_pin.pipeline import stage

__all__ = ["figure_caption"]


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

    if path.name in FIGURES and path.parent.name == stage("verify").folder:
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

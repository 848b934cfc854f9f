"""Issue 26 scenario (b) as a study: the plain vehicle against Quad-IO pushing the wall with its
end effector (:mod:`ioext_pin.sim.arm_wall`), per seed, as the paper's Quad vs Quad-IO study.

Cases, each flown by both controllers from the same seed:

- ``nominal``: no noise, no reference perturbations, no mismatch (one run, seed 0);
- ``noise``: the scenario's actuation noise and reference perturbations, no mismatch;
- ``noise+mismatch``: the same with the scenario's ``mass_mismatch``;

the last two for every seed of ``seeds``. Per run (:func:`~ioext_pin.sim.arm_wall.contact_metrics`):
the status (diverged / stopped / infeasible / completed), the contact force error over the hold
window (from 2 s after the approach ends), the share of that window out of contact and the number
of contact losses. Files: ``runs/<case>_<controller>_seed<S>.npz`` (each run in full),
``wall_study.json`` (every row, the seeds, the settings), ``wall_study.csv``, and
``wall_force.png`` (the normal force of every run against the set force, one panel per case).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ioext_pin.figure_style import drawn_in_style, save_figure
from ioext_pin.outputs import atomic_target, write_atomic, write_json
from ioext_pin.sim.arm_wall import WALL_CONTROLLERS, ArmWallSimulation, contact_metrics
from ioext_pin.sim.result import SimResult
from ioext_pin.sim.scenario import Scenario

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["CASES", "wall_study", "plot_wall_force"]

#: case name -> the scenario's settings it changes (None: the scenario's own value)
CASES: dict[str, dict[str, Any]] = {
    "nominal": {"noise": False, "ref_perturbation": False, "mass_mismatch": 0.0},
    "noise": {"mass_mismatch": 0.0},
    "noise+mismatch": {},
}

_COLUMNS = ("case", "controller", "seed", "status", "t_end", "first_contact_s",
            "force_mean", "force_error_mean", "force_error_max", "out_of_contact_fraction",
            "contact_losses")


def _case(scenario: Scenario, case: str) -> Scenario:
    changes = dict(CASES[case])
    if case != "nominal":
        changes |= {"noise": True, "ref_perturbation": True}
    return scenario.replace(**changes)


def wall_study(scenario: Scenario, seeds: Sequence[int], out: Path, *, compress: bool = False,
               progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Fly every case, controller and seed (module docstring), write the files into ``out``
    and return the JSON payload; ``progress(label)`` after each run."""
    task = scenario.arm_wall
    hold_from = task.approach_start + task.approach_duration
    rows: list[dict[str, Any]] = []
    forces: dict[str, list[tuple[str, int, SimResult]]] = {c: [] for c in CASES}
    (out / "runs").mkdir(parents=True, exist_ok=True)
    for case in CASES:
        flown = _case(scenario, case)
        for controller in WALL_CONTROLLERS:
            sim = ArmWallSimulation(flown, controller)
            for seed in ([0] if case == "nominal" else seeds):
                result = sim.run(seed=seed)
                if progress is not None:
                    progress(f"{case} {controller} seed {seed}")
                with atomic_target(out / "runs" / f"{case}_{controller}_seed{seed}.npz") as tmp:
                    result.save(tmp, compress=compress)
                rows.append({"case": case, "controller": controller, "seed": seed}
                            | contact_metrics(result, task.force, hold_from))
                forces[case].append((controller, seed, result))
    summary = {}
    for case in CASES:
        for controller in WALL_CONTROLLERS:
            mine = [r for r in rows if r["case"] == case and r["controller"] == controller]
            done = [r for r in mine if r["status"] == "completed"]
            errors = [r["force_error_mean"] for r in done if r["force_error_mean"] is not None]
            summary[f"{case}/{controller}"] = {
                "runs": len(mine), "completed": len(done),
                "force_error_mean": float(np.mean(errors)) if errors else None,
                "contact_lost_runs": sum(1 for r in mine if r["contact_losses"]
                                         or (r["out_of_contact_fraction"] or 0.0) > 0.0)}
    payload = {"scenario": scenario.name, "seeds": list(seeds), "force_N": task.force,
               "hold_window_from_s": hold_from + 2.0, "mass_mismatch": scenario.mass_mismatch,
               "platform": str(scenario.platform_path), "cases": {
                   k: {**CASES[k], **({"noise": True, "ref_perturbation": True}
                                      if k != "nominal" else {})} for k in CASES},
               "summary": summary, "runs": rows}
    write_json(out / "wall_study.json", payload)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=_COLUMNS, extrasaction="ignore")
    writer.writeheader()
    writer.writerows(rows)
    write_atomic(out / "wall_study.csv", buffer.getvalue())
    plot_wall_force(forces, task.force, out / "wall_force.png")
    return payload


@drawn_in_style
def plot_wall_force(forces: dict[str, list[tuple[str, int, SimResult]]], force: float,
                    path: Path) -> Figure:
    """The normal contact force (N) of every run, one panel per case, the set force dashed
    (drawn in :data:`ioext_pin.figure_style.STYLE`), saved to ``path``; returns the Figure."""
    from ioext_pin.figures import agg_figure, axes_grid

    fig = agg_figure(figsize=(11, 3.2 * len(forces)))
    axes = axes_grid(fig, len(forces), 1, sharex=True, left=0.8, right=0.15, top=0.3,
                     bottom=0.5, hgap=0.35)[:, 0]
    colors = {"quad": "tab:red", "quad-io": "tab:blue"}
    for ax, (case, runs) in zip(axes, forces.items()):
        for controller, seed, result in runs:
            ax.plot(result.t, result.contact_normal_force, color=colors[controller], lw=0.7,
                    alpha=0.8, label=controller if seed == runs[0][1] or case == "nominal"
                    else None)
        ax.axhline(force, color="k", ls="--", lw=0.8, label="set force")
        ax.set_ylabel("F_n (N)")
        ax.set_title(case)
        handles, labels = ax.get_legend_handles_labels()
        unique = dict(zip(labels, handles))
        ax.legend(unique.values(), unique.keys(), loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    save_figure(fig, path)
    return fig

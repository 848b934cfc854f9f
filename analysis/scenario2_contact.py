"""Scenario 2 (the paper's Fig. sim2): wall contact, Quad vs Quad-IO with identical conditions
(internal gains as in scenario2.toml: the outer loop's), the same with thrust saturation, over
``--seeds`` seeds plus the noise-free run (every run saved with ``index.json``), and the force task
the paper only mentions (approach, slow down, hold F_des on the wall) with the
paper's actuation noise and reference perturbations on.

Writes run files (NPZ), ``scenario2_comparison.png``, ``force_task.png`` (contact force with the
+-10 % band, velocity, attitude, auxiliary forces; contact phase shaded), ``scenario2.json`` and
``scenario2.csv`` to ``--out``. Same functions as ``ioext simulate scenario2 --study``
(:func:`ioext_pin.studies.paper.contact_study`).

Usage: python analysis/scenario2_contact.py [--seed 0] [--duration 20] [--force 5]
       [--task-duration 30] [--seeds 20] [--jobs N] [--set KEY=VALUE ...] [--out DIR]
"""

from __future__ import annotations

import argparse

from ioext_pin.studies.figures import contact_lines
from ioext_pin.studies.montecarlo import LocalExecutor
from ioext_pin.studies.paper import contact_study, force_task_scenario
from ioext_pin.studies.setup import load_setup


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--force", type=float, default=5.0)
    parser.add_argument("--task-duration", type=float, default=30.0)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--jobs", "-j", "--workers", type=int, default=None, dest="jobs")
    parser.add_argument("--out", default="analysis/out/scenario2")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a scenario key (repeatable)")
    args = parser.parse_args(argv)

    scenario = load_setup("scenario2", [f"duration={args.duration}",
                                        f"force_task.force={args.force}", *args.overrides])
    task = force_task_scenario(scenario, duration=args.task_duration)
    summary = contact_study(scenario, args.out, seed=args.seed, force_task=task,
                            seeds=args.seeds, executor=LocalExecutor(args.jobs),
                            progress=True)
    print("\n".join(contact_lines(summary)))
    return summary


if __name__ == "__main__":
    main()

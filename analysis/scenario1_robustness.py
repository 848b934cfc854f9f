"""Scenario 1 robustness (the paper's Figs. sim1a/sim1b): Monte-Carlo over noise and perturbations
at a fixed 10 % mass mismatch and a fixed ||dJ|| (random direction per run; ``--draw uniform``:
uniform draws within the bounds), each with and without integral action (on the scenario's
``integral_outputs``, vz as shipped), plus the nominal case; every run saved with ``index.json``.

Writes ``scenario1_mass.png``, ``scenario1_inertia.png`` (mean |e| +- one std over the runs; with
integral action solid blue, without dashed black), ``scenario1_robustness.npz`` and
``scenario1_robustness.json`` (table, statuses, seeds and mismatch draws) to ``--out``.
Same functions as ``ioext simulate scenario1 --study``
(:func:`ioext_pin.studies.paper.robustness_report`).

Usage: python analysis/scenario1_robustness.py [--runs 20] [--draw fixed|uniform] [--seed 0]
       [--mass-bound 0.1] [--inertia-bound 0.3] [--duration 40] [--jobs N]
       [--scheduler ADDR] [--set KEY=VALUE ...] [--out DIR]
"""

from __future__ import annotations

import argparse

from ioext_pin.studies.figures import robustness_lines
from ioext_pin.studies.montecarlo import make_executor
from ioext_pin.studies.paper import robustness_report
from ioext_pin.studies.setup import load_setup


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--mass-bound", type=float, default=0.1)
    parser.add_argument("--inertia-bound", type=float, default=0.3)
    parser.add_argument("--duration", type=float, default=40.0)
    parser.add_argument("--draw", choices=("fixed", "uniform"), default="fixed")
    parser.add_argument("--jobs", "-j", "--workers", type=int, default=None, dest="jobs")
    parser.add_argument("--scheduler", default=None)
    parser.add_argument("--out", default="analysis/out/scenario1")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a scenario key (repeatable)")
    args = parser.parse_args(argv)

    scenario = load_setup("scenario1", [f"duration={args.duration}", *args.overrides])
    executor = make_executor(args.jobs, args.scheduler)
    try:
        report = robustness_report(scenario, args.runs, args.seed, args.out,
                                   mass_bound=args.mass_bound, inertia_bound=args.inertia_bound,
                                   draw=args.draw, executor=executor, progress=True)
    finally:
        close = getattr(executor, "close", None)
        if close is not None:
            close()
    print("\n".join(robustness_lines(report)))
    return report["table"]


if __name__ == "__main__":
    main()

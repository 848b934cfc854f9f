"""Scenario 2 (the paper's Fig. sim2): wall contact, Quad vs Quad-IO with identical conditions,
and the force task the paper only mentions (approach, slow down, hold F_des on the wall).

Writes run files (NPZ), ``scenario2_comparison.png``, ``force_task.png`` (contact force with the
+-10 % band, velocity, attitude, auxiliary forces; contact phase shaded), ``scenario2.json`` and
``scenario2.csv`` to ``--out``. A second force-task pair with the paper's actuation noise goes to
``--out/with_noise`` (reported, not expected to hold the force; see
:func:`ioext_pin.sim.studies.force_task_scenario`).

Usage: python analysis/scenario2_contact.py [--seed 0] [--duration 20] [--force 5]
       [--task-duration 30] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ioext_pin.sim.scenario import load_scenario
from ioext_pin.sim.studies import contact_study, force_task_scenario


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--force", type=float, default=5.0)
    parser.add_argument("--task-duration", type=float, default=30.0)
    parser.add_argument("--out", default="analysis/out/scenario2")
    args = parser.parse_args(argv)

    scenario = load_scenario("scenario2", [f"duration={args.duration}",
                                           f"reference.force={args.force}"])
    task = force_task_scenario(scenario, duration=args.task_duration)
    out = Path(args.out)
    summary = contact_study(scenario, out, seed=args.seed, force_task=task)
    noisy = contact_study(scenario, out / "with_noise", seed=args.seed,
                          force_task=force_task_scenario(scenario, duration=args.task_duration,
                                                         noise=True))
    summary["force_task_with_noise"] = noisy["force_task"]
    (out / "scenario2.json").write_text(json.dumps(summary, indent=1))

    print(f"Scenario 2: wall y = {scenario.wall.offset} m, seed {args.seed}")
    for row in summary["wall"]:
        print(f"  {row['controller']:<8} first contact {row['t_first_contact']} s, peak "
              f"{row['peak_contact_force']:.1f} N, max |roll| {row['max_abs_roll_deg']:.1f} deg, "
              f"max |yaw| {row['max_abs_yaw_deg']:.1f} deg: {row['status']}")
    for title, rows in (("force task (no actuation noise)", summary["force_task"]),
                        ("force task with the paper's noise", summary["force_task_with_noise"])):
        print(f"{title}, F_des = {args.force} N:")
        for m in rows:
            detail = (f"mean {m['mean_force']:.3f} N in [{m['min_force']:.3f}, "
                      f"{m['max_force']:.3f}] over the last 5 s "
                      f"(worst {100 * m['worst_relative_error']:.1f} %), "
                      f"max |roll| {m['max_roll_deg']:.3f}, |pitch| {m['max_pitch_deg']:.3f} deg"
                      if "mean_force" in m else "no sustained contact")
            print(f"  {m['controller']:<8} held={m['held']}: {detail}; {m['status']}")
    print("wrote", out)
    return summary


if __name__ == "__main__":
    main()

"""Issue 29 item 4: Scenario 1 and Scenario 2 with PX4's controller inside, a seeded study.

Three controllers on the same seeds (``ioext simulate`` runs, the project's noise and
reference perturbations on, ``MPC_USE_HTE = 0`` for the PX4 runs):

- ``quad`` over PX4: PX4 alone, the reference's velocity and its derivative as
  ``trajectory_setpoint`` (``controller = "quad"``, ``[internal] kind = "px4"``);
- ``quad-io-px4``: the exact outer loop over PX4 (:mod:`ioext_pin.sim.px4_outer`, 250 Hz,
  poles at -6);
- ``quad-io``: the certified-class Quad-IO of the paper (its own internal controller).

Seed ``s`` also draws the mismatch: seed 0 nominal, else ``mass_mismatch ~ U(-0.1, 0.1)`` and
``inertia_mismatch ~ U(0, 0.2)`` from ``default_rng(1000 + s)`` (recorded). Metrics: status,
``t_end``; Scenario 1: RMS and max ``|v - v_d|`` after 5 s (m/s); Scenario 2: mean ``|e|`` of
``vx, vz, psi`` (m/s, rad; ``vy`` is stopped by the wall by design), peak and final contact
force (mean over the last 2 s, N), its standard deviation over the last 2 s (settled when small),
the share of the run in contact and the time in contact (s).

The force task (``force``: Scenario 2 with ``reference.kind = "force"``, 30 s from y = 18 m,
the measured contact wrench fed forward): the same three controllers, the certified Quad-IO
with the force task's gains and integral action (``scenario2.toml``'s recipe), the PX4 ones
with the force law's slots (``quad-io-px4``: at the composite's degrees, the contact in its
mirror and ``l``; and ``quad-io-px4`` with poles -8, ``FORCE_EXTRA``). Metrics: status,
share of the run in contact, first contact, the RMS and worst error of the normal force from
``reference.force`` over the hold window (3 s after the first contact to the end; contact
lost counts as force 0), the mean force there, ``force_task_metrics``' ``held``, max roll.

Run: ``python analysis/px4_study.py [--seeds 3] [--only force] [--plot-only]``; writes
``analysis/out/px4_study/px4_study.json`` and ``px4_study.png``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from ioext_pin.outputs import strict_json_dumps, write_atomic
from ioext_pin.sim import simulate
from ioext_pin.sim.result import SimResult
from ioext_pin.studies.setup import load_scenario
from ioext_pin.studies.statistics import force_task_metrics

OUT = Path(__file__).parent / "out" / "px4_study"
PX4 = ['internal={kind="px4", parameters={MPC_USE_HTE=0}}']
CONTROLLERS = {"quad over PX4": ["controller=quad", *PX4],
               "quad-io-px4": ["controller=quad-io-px4", *PX4],
               "certified quad-io": ["controller=quad-io"]}
SETTLE = 5.0
#: the force task: Scenario 2 with these changes (all controllers), then per controller
FORCE = ['reference.kind="force"', "initial.position=[0,18,10]", "duration=30"]
FORCE_CONTROLLERS = {"quad over PX4": [], "quad-io-px4": [],
                     "certified quad-io": ["integral=true", "gains.velocity=[216,108,18]",
                                           "gains.attitude=[100,20]"]}
#: the force task only: the exact loop over PX4 with poles -8 (docs/flightlogs-px4.md)
FORCE_EXTRA = {"quad-io-px4 poles -8": ["controller=quad-io-px4", *PX4, "px4_outer.pole=8"]}
HOLD_DELAY = 3.0
SCENARIOS = ("scenario1", "scenario2", "force")


def mismatch(seed: int) -> tuple[float, float]:
    """``(mass_mismatch, inertia_mismatch)`` of seed ``seed`` (module docstring)."""
    if seed == 0:
        return 0.0, 0.0
    rng = np.random.default_rng(1000 + seed)
    return float(rng.uniform(-0.1, 0.1)), float(rng.uniform(0.0, 0.2))


def overrides(scenario: str, label: str) -> tuple[str, list[str]]:
    """The bundled scenario and the ``--set`` overrides of one study cell."""
    if scenario == "force":
        if label in FORCE_EXTRA:
            return "scenario2", [*FORCE_EXTRA[label], *FORCE]
        return "scenario2", [*CONTROLLERS[label], *FORCE, *FORCE_CONTROLLERS[label]]
    return scenario, list(CONTROLLERS[label])


def force_metrics(run: SimResult) -> dict[str, object]:
    """The force task's metrics of one run (module docstring)."""
    force = float(run.config["reference"]["force"])
    held = force_task_metrics(run, force, hold_delay=HOLD_DELAY)
    out: dict[str, object] = {"status": run.status, "t_end": float(run.t_end),
                              "contact_fraction": float(np.mean(run.in_contact)),
                              "t_first_contact": held["t_first_contact"],
                              "mean_force": held["mean_force"], "held": held["held"],
                              "max_roll_deg": held["max_roll_deg"],
                              "peak_contact_force": held["peak_contact_force"],
                              "rms_force_error": None, "worst_force_error": None}
    if held["hold_window_s"] is not None:
        window = run.t >= held["hold_window_s"][0]
        normal = np.asarray(run.config["wall"]["normal"], float)
        err = -run.contact_force[window] @ normal - force          # F_n, not |F| (friction)
        out.update(rms_force_error=float(np.sqrt(np.mean(err ** 2))),
                   worst_force_error=float(np.abs(err).max()))
    return out


def metrics(scenario: str, run: SimResult) -> dict[str, object]:
    """The study's metrics of one run (module docstring)."""
    if scenario == "force":
        return force_metrics(run)
    out: dict[str, object] = {"status": run.status, "t_end": float(run.t_end)}
    names = run.output_names
    e = run.y - run.yd
    if scenario == "scenario1":
        v = np.linalg.norm(e[:, [names.index(n) for n in ("vx", "vy", "vz")]], axis=1)
        v = v[run.t >= SETTLE]
        if v.size:
            out.update(rms_velocity_error=float(np.sqrt(np.mean(v ** 2))),
                       max_velocity_error=float(v.max()))
        return out
    for n in ("vx", "vz", "psi"):
        out[f"mean_abs_error_{n}"] = float(np.mean(np.abs(e[:, names.index(n)])))
    force = run.contact_normal_force
    last = run.t >= run.t_end - 2.0
    out.update(peak_contact_force=float(force.max()), final_contact_force=float(
        force[last].mean()), final_contact_force_std=float(force[last].std()),
        contact_fraction=float(np.mean(run.in_contact)),
        contact_time=float(np.mean(run.in_contact) * run.t_end))
    return out


def main(seeds: int = 3, only: tuple[str, ...] = SCENARIOS) -> dict[str, object]:
    """Fly the study's cells of the scenarios ``only`` (the other scenarios' rows are kept
    from the last JSON)."""
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / "px4_study.json"
    kept = ([r for r in json.loads(path.read_text())["runs"] if r["scenario"] not in only]
            if path.is_file() else [])
    rows = []
    for scenario in SCENARIOS:
        if scenario not in only:
            rows += [r for r in kept if r["scenario"] == scenario]
            continue
        for seed in range(seeds):
            dm, dJ = mismatch(seed)
            row: dict[str, object] = {"scenario": scenario, "seed": seed, "mass_mismatch": dm,
                                      "inertia_mismatch": dJ}
            for label in [*CONTROLLERS, *(FORCE_EXTRA if scenario == "force" else ())]:
                start = time.process_time()
                source, changes = overrides(scenario, label)
                run = simulate(load_scenario(source, [
                    *changes, f"seed={seed}", f"mass_mismatch={dm}",
                    f"inertia_mismatch={dJ}"]))
                m = metrics(scenario, run)
                m["cpu_s"] = time.process_time() - start
                row[label] = m
                print(f"{scenario} seed {seed} dm {dm:+.3f} dJ {dJ:.3f} {label}: {m}", flush=True)
            rows.append(row)
    data = {"controllers": {k: v for k, v in CONTROLLERS.items()}, "settle": SETTLE,
            "force_task": {"common": FORCE, "per_controller": FORCE_CONTROLLERS,
                           "force_only": FORCE_EXTRA,
                           "hold_delay": HOLD_DELAY},
            "seeds": list(range(seeds)), "runs": rows}
    write_atomic(path, strict_json_dumps(data, indent=2))      # the rows read back above
    plot(data)
    return data


def plot(data: dict[str, object]) -> None:
    """Scenario 1's RMS velocity error, Scenario 2's time in contact (s) and the force task's
    share in contact per seed and controller (hollow: the run did not complete)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = data["runs"]
    assert isinstance(runs, list)
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for ax, scenario, metric, label in (
            (axes[0], "scenario1", "rms_velocity_error", "Scenario 1: RMS |v - v_d| (m/s)"),
            (axes[1], "scenario2", "contact_time", "Scenario 2: time in contact (s)"),
            (axes[2], "force", "contact_fraction", "force task: share of the run in contact")):
        keys = [*CONTROLLERS, *(FORCE_EXTRA if scenario == "force" else ())]
        for j, key in enumerate(keys):
            for r in runs:
                if (r["scenario"] != scenario or key not in r
                        or r[key].get(metric) is None):
                    continue
                done = r[key]["status"] == "completed"
                ax.plot(j + 0.1 * r["seed"], r[key][metric], "o", color=f"C{j}",
                        mfc=f"C{j}" if done else "none")
        ax.set_xticks(range(len(keys)), keys, fontsize=8)
        ax.set_ylabel(label)
    axes[0].set_yscale("log")
    fig.suptitle("PX4 inside: PX4 alone, the exact outer loop, the certified Quad-IO "
                 "(hollow: not completed)")
    fig.tight_layout()
    fig.savefig(OUT / "px4_study.png", dpi=110)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--only", nargs="+", choices=SCENARIOS, default=list(SCENARIOS),
                        help="fly only these scenarios (the others' rows kept from the JSON)")
    parser.add_argument("--plot-only", action="store_true",
                        help="redraw the figure from the JSON the last run wrote")
    args = parser.parse_args()
    if args.plot_only:
        plot(json.loads((OUT / "px4_study.json").read_text()))
    else:
        main(args.seeds, tuple(args.only))

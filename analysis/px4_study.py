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

Run: ``python analysis/px4_study.py [--seeds 3] [--plot-only]``; writes
``analysis/out/px4_study/px4_study.json`` and ``px4_study.png``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from ioext_pin.sim import simulate
from ioext_pin.sim.result import SimResult
from ioext_pin.studies.setup import load_scenario

OUT = Path(__file__).parent / "out" / "px4_study"
PX4 = ['internal={kind="px4", parameters={MPC_USE_HTE=0}}']
CONTROLLERS = {"quad over PX4": ["controller=quad", *PX4],
               "quad-io-px4": ["controller=quad-io-px4", *PX4],
               "certified quad-io": ["controller=quad-io"]}
SETTLE = 5.0


def mismatch(seed: int) -> tuple[float, float]:
    """``(mass_mismatch, inertia_mismatch)`` of seed ``seed`` (module docstring)."""
    if seed == 0:
        return 0.0, 0.0
    rng = np.random.default_rng(1000 + seed)
    return float(rng.uniform(-0.1, 0.1)), float(rng.uniform(0.0, 0.2))


def metrics(scenario: str, run: SimResult) -> dict[str, object]:
    """The study's metrics of one run (module docstring)."""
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


def main(seeds: int = 3) -> dict[str, object]:
    OUT.mkdir(parents=True, exist_ok=True)
    rows = []
    for scenario in ("scenario1", "scenario2"):
        for seed in range(seeds):
            dm, dJ = mismatch(seed)
            row: dict[str, object] = {"scenario": scenario, "seed": seed, "mass_mismatch": dm,
                                      "inertia_mismatch": dJ}
            for label, overrides in CONTROLLERS.items():
                start = time.process_time()
                run = simulate(load_scenario(scenario, [
                    *overrides, f"seed={seed}", f"mass_mismatch={dm}",
                    f"inertia_mismatch={dJ}"]))
                m = metrics(scenario, run)
                m["cpu_s"] = time.process_time() - start
                row[label] = m
                print(f"{scenario} seed {seed} dm {dm:+.3f} dJ {dJ:.3f} {label}: {m}", flush=True)
            rows.append(row)
    data = {"controllers": {k: v for k, v in CONTROLLERS.items()}, "settle": SETTLE,
            "seeds": list(range(seeds)), "runs": rows}
    (OUT / "px4_study.json").write_text(json.dumps(data, indent=2))
    plot(data)
    return data


def plot(data: dict[str, object]) -> None:
    """Scenario 1's RMS velocity error and Scenario 2's time in contact (s) per seed and
    controller (hollow: the run did not complete)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = data["runs"]
    assert isinstance(runs, list)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, scenario, metric, label in (
            (axes[0], "scenario1", "rms_velocity_error", "Scenario 1: RMS |v - v_d| (m/s)"),
            (axes[1], "scenario2", "contact_time", "Scenario 2: time in contact (s)")):
        for j, key in enumerate(CONTROLLERS):
            for r in runs:
                if r["scenario"] != scenario or r[key].get(metric) is None:
                    continue
                done = r[key]["status"] == "completed"
                ax.plot(j + 0.1 * r["seed"], r[key][metric], "o", color=f"C{j}",
                        mfc=f"C{j}" if done else "none")
        ax.set_xticks(range(len(CONTROLLERS)), list(CONTROLLERS), fontsize=8)
        ax.set_ylabel(label)
    axes[0].set_yscale("log")
    fig.suptitle("PX4 inside: PX4 alone, the exact outer loop, the certified Quad-IO "
                 "(hollow: not completed)")
    fig.tight_layout()
    fig.savefig(OUT / "px4_study.png", dpi=110)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--plot-only", action="store_true",
                        help="redraw the figure from the JSON the last run wrote")
    args = parser.parse_args()
    if args.plot_only:
        plot(json.loads((OUT / "px4_study.json").read_text()))
    else:
        main(args.seeds)

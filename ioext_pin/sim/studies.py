"""The paper's studies: Scenario 1 robustness Monte-Carlo and Scenario 2 contact comparisons.

- :func:`monte_carlo_specs`: ``runs`` random draws of the parameter mismatch within bounds
  (``Delta m ~ U(-b_m, b_m)``, ``Delta J = s D`` with ``s ~ U(0, b_J)`` and ``D`` a random symmetric
  direction of unit spectral norm drawn by the simulator from the run seed); run ``i`` has seed
  ``seed + i`` and every controller gets the same seeds (identical noise and perturbations).
- :func:`robustness_study`: Scenario 1 under mass uncertainty and under inertia uncertainty, each
  with and without integral action: mean and standard deviation over the runs of ``|e_i(t)|``
  per output (angles wrapped), the paper's figure (mean +- one std; with integral solid, without
  dashed), NPZ + JSON beside it.
- :func:`contact_study`: Scenario 2, Quad vs Quad-IO under identical conditions, and the force
  task; plots with the contact phase shaded, run files, CSV/JSON summaries.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ioext_pin.sim.montecarlo import Executor, RunDigest, RunSpec, run_study
from ioext_pin.sim.result import OUTPUT_NAMES, SimResult, shade_phase
from ioext_pin.sim.scenario import Scenario

__all__ = ["monte_carlo_specs", "aggregate", "robustness_study", "RobustnessStudy",
           "contact_study", "force_task_scenario", "force_task_metrics", "plot_robustness",
           "plot_comparison"]


def monte_carlo_specs(scenario: Scenario, runs: int, seed: int, *,
                      controllers: Sequence[str] | None = None,
                      mass_bound: float | None = None, inertia_bound: float | None = None,
                      label: str = "") -> list[RunSpec]:
    """``runs`` random mismatch draws of ``scenario`` for each controller.

    The bounds default to the scenario's ``mass_mismatch`` (``|Delta m|``) and
    ``inertia_mismatch`` (``||Delta J||``); a bound of 0 disables that uncertainty. Draws come
    from ``numpy.random.default_rng(seed)``; run ``i`` is simulated with seed ``seed + i``.
    """
    controllers = tuple(controllers or scenario.controllers)
    b_m = abs(scenario.mass_mismatch) if mass_bound is None else float(mass_bound)
    b_J = scenario.inertia_mismatch if inertia_bound is None else float(inertia_bound)
    rng = np.random.default_rng(seed)
    dm = rng.uniform(-b_m, b_m, runs)
    dJ = rng.uniform(0.0, b_J, runs)
    specs = []
    for i in range(runs):
        run = scenario.replace(mass_mismatch=float(dm[i]), inertia_mismatch=float(dJ[i]))
        specs += [RunSpec(run, c, seed + i, label) for c in controllers]
    return specs


def aggregate(digests: Sequence[RunDigest]) -> dict[str, np.ndarray]:
    """Mean and std over runs of ``|e(t)|`` (NaN-aware: diverged runs drop out after their end).

    Returns ``{"t", "mean", "std", "count"}`` with ``mean``/``std`` of shape (M, 6).
    """
    stack = np.stack([d.abs_error for d in digests])
    count = np.sum(np.isfinite(stack[..., 0]), axis=0)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)      # all-NaN columns after divergence
        mean, std = np.nanmean(stack, axis=0), np.nanstd(stack, axis=0)
    return {"t": digests[0].t, "mean": mean, "std": std, "count": count}


@dataclass(frozen=True)
class RobustnessStudy:
    """Result of :func:`robustness_study`: per case (``"mass"``/``"inertia"`` x integral on/off)
    the aggregated errors, the digests and the seed."""

    seed: int
    runs: int
    cases: dict[str, dict[str, np.ndarray]]
    digests: dict[str, list[RunDigest]]
    bounds: dict[str, float]

    def table(self) -> dict[str, dict[str, dict[str, float]]]:
        """Per case and output: time-average of the mean ``|e|``, of its std, and the mean over
        the last 10 s (units of the output)."""
        out = {}
        for case, agg in self.cases.items():
            tail = agg["t"] >= agg["t"][-1] - 10.0
            out[case] = {name: {"mean": float(np.nanmean(agg["mean"][:, i])),
                                "std": float(np.nanmean(agg["std"][:, i])),
                                "mean_last_10s": float(np.nanmean(agg["mean"][tail, i]))}
                         for i, name in enumerate(OUTPUT_NAMES)}
        return out

    def statuses(self) -> dict[str, dict[str, int]]:
        """Count of run statuses (``completed`` / ``diverged`` / ``singular``) per case."""
        return {case: {kind: sum(d.status.startswith(kind) for d in ds)
                       for kind in ("completed", "diverged", "singular")}
                for case, ds in self.digests.items()}


def robustness_study(scenario: Scenario, runs: int, seed: int, *, mass_bound: float = 0.1,
                     inertia_bound: float = 0.3, executor: Executor | None = None,
                     progress: bool = False, decimate: int = 10) -> RobustnessStudy:
    """Scenario 1 Monte-Carlo (Quad-IO): mass uncertainty ``|Delta m| <= mass_bound`` and inertia
    uncertainty ``||Delta J|| <= inertia_bound``, each with and without integral action; noise and
    perturbations as in ``scenario``. The same draws and seeds serve both integral settings."""
    specs: list[RunSpec] = []
    for case, mb, jb in (("mass", mass_bound, 0.0), ("inertia", 0.0, inertia_bound)):
        for integral in (True, False):
            label = f"{case}/{'integral' if integral else 'no integral'}"
            specs += monte_carlo_specs(scenario.replace(integral=integral), runs, seed,
                                       controllers=("quad-io",), mass_bound=mb,
                                       inertia_bound=jb, label=label)
    digests = run_study(specs, executor, decimate=decimate, progress=progress,
                        desc="scenario 1 Monte-Carlo")
    by_case: dict[str, list[RunDigest]] = {}
    for d in digests:
        by_case.setdefault(d.label, []).append(d)
    return RobustnessStudy(seed=seed, runs=runs,
                           cases={k: aggregate(v) for k, v in by_case.items()},
                           digests=by_case, bounds={"mass": mass_bound, "inertia": inertia_bound})


_LABELS = {"vx": "$e_{v_x}$ (m/s)", "vy": "$e_{v_y}$ (m/s)", "vz": "$e_{v_z}$ (m/s)",
           "psi": r"$e_\psi$ (rad)", "phi": r"$e_\phi$ (rad)", "theta": r"$e_\theta$ (rad)"}


def plot_robustness(study: RobustnessStudy, out: str | Path) -> list[Path]:
    """The paper's Scenario 1 figure, one PNG per uncertainty (mean +- one std over runs;
    blue solid with integral action, black dashed without)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for case, title in (("mass", "Mass uncertainty"), ("inertia", "Inertia uncertainty")):
        fig, axes = plt.subplots(3, 2, figsize=(10, 8), sharex=True)
        for integral, color, style in ((True, "tab:blue", "-"), (False, "k", "--")):
            agg = study.cases[f"{case}/{'integral' if integral else 'no integral'}"]
            for i, name in enumerate(OUTPUT_NAMES):
                ax = axes[i % 3, i // 3]
                m, s = agg["mean"][:, i], agg["std"][:, i]
                ax.plot(agg["t"], m, style, color=color, lw=1.2,
                        label="with integral" if integral else "without integral")
                ax.fill_between(agg["t"], m - s, m + s, color=color, alpha=0.2, lw=0)
                ax.set_ylabel(_LABELS[name])
        for ax in axes[-1]:
            ax.set_xlabel("t (s)")
        axes[0, 0].legend(loc="upper right", fontsize=8)
        bound = study.bounds[case]
        fig.suptitle(f"Scenario 1, {title.lower()} "
                     f"({'|dm|' if case == 'mass' else '||dJ||'} <= {bound:g}, "
                     f"{study.runs} runs, seed {study.seed})")
        fig.tight_layout()
        path = out / f"scenario1_{case}.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        paths.append(path)
    return paths


def save_robustness(study: RobustnessStudy, out: str | Path) -> list[Path]:
    """Data beside the figures: ``scenario1_robustness.npz`` (t, mean, std, count per case) and
    ``scenario1_robustness.json`` (table, statuses, seeds, mismatch draws)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    arrays = {}
    for case, agg in study.cases.items():
        key = case.replace("/", "_").replace(" ", "_")
        for name, value in agg.items():
            arrays[f"{key}_{name}"] = value
    npz = out / "scenario1_robustness.npz"
    np.savez_compressed(npz, **arrays)
    meta = {"seed": study.seed, "runs": study.runs, "bounds": study.bounds,
            "table": study.table(), "statuses": study.statuses(),
            "runs_detail": {case: [{"seed": d.seed, "status": d.status, **d.mismatch}
                                   for d in ds] for case, ds in study.digests.items()}}
    js = out / "scenario1_robustness.json"
    js.write_text(json.dumps(meta, indent=1))
    return [npz, js]


def force_task_scenario(scenario: Scenario, *, duration: float = 30.0, start_y: float = 18.0,
                        approach_gain: float = 0.3, noise: bool = False,
                        integral: bool = True) -> Scenario:
    """Scenario 2 turned into the force task (reference kind ``"force"``).

    Defaults: start at ``y = start_y`` m (same height and speed as Scenario 2), slow down with
    ``approach_gain`` 1/s, integral action on (it removes the tool's unmodelled weight), 30 s;
    actuation noise OFF by default (reference perturbations stay on): with the paper's noise the
    slowly drifting torque noise and the "push on a stick" yaw/roll moment of the normal force at
    the 0.5 m tool make the contact chatter (see the analysis script's second run).
    """
    import dataclasses

    reference = dataclasses.replace(scenario.reference, kind="force", approach_gain=approach_gain)
    initial = dataclasses.replace(scenario.initial, position=(scenario.initial.position[0],
                                                              start_y,
                                                              scenario.initial.position[2]))
    return dataclasses.replace(scenario, reference=reference, initial=initial, duration=duration,
                               noise=noise, integral=integral)


def force_task_metrics(result: SimResult, force: float, settle: float = 5.0) -> dict[str, Any]:
    """How well a force-task run holds ``force`` (N): over the last ``settle`` seconds, the mean,
    min and max of the normal contact force, the worst relative error, and max ``|roll|``,
    ``|pitch|`` (deg) over the whole contact phase."""
    t = result.t
    in_contact = result.in_contact
    out: dict[str, Any] = {"controller": result.config.get("controller"), "status": result.status,
                           "t_end": result.t_end, "force_setpoint": force,
                           "t_first_contact": float(t[in_contact][0]) if in_contact.any() else None}
    if not in_contact.any() or not result.completed:
        out.update(held=False)
        return out
    fn = result.contact_normal_force
    window = t >= t[-1] - settle
    contact = t >= out["t_first_contact"]
    attitude = np.degrees(np.abs(result.x[contact][:, 6:8])).max(axis=0)
    worst = float(np.max(np.abs(fn[window] - force)) / force)
    out.update(mean_force=float(fn[window].mean()), min_force=float(fn[window].min()),
               max_force=float(fn[window].max()), worst_relative_error=worst,
               max_roll_deg=float(attitude[0]), max_pitch_deg=float(attitude[1]),
               peak_contact_force=result.peak_contact_force,
               held=bool(worst <= 0.1 and attitude.max() < 2.0))
    return out


def plot_comparison(results: Sequence[SimResult], path: str | Path, title: str,
                    force: float | None = None) -> Path:
    """Contact force, velocity, attitude and auxiliary forces of several runs over time, each
    run's contact phase shaded; ``force`` draws the force set-point (and its +-10 % band)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, len(results), figsize=(6 * len(results), 10), sharex=True,
                             squeeze=False)
    for col, r in enumerate(results):
        ax = axes[:, col]
        ax[0].plot(r.t, r.contact_normal_force, "k", lw=0.8)
        if force is not None:
            ax[0].axhline(force, color="tab:red", lw=0.8)
            ax[0].axhspan(0.9 * force, 1.1 * force, color="tab:red", alpha=0.15)
        ax[0].set_ylabel("|contact force| (N)")
        for i, name in enumerate(("vx", "vy", "vz")):
            line, = ax[1].plot(r.t, r.y[:, i], lw=0.9, label=name)
            ax[1].plot(r.t, r.yd[:, i], "--", color=line.get_color(), lw=0.7)
        ax[1].set_ylabel("velocity (m/s)")
        ax[1].legend(fontsize=8, loc="best")
        for i, name in ((4, "roll"), (5, "pitch"), (3, "yaw")):
            ax[2].plot(r.t, np.degrees(r.y[:, i]), lw=0.9, label=name)
        ax[2].set_ylabel("attitude (deg)")
        ax[2].legend(fontsize=8, loc="best")
        ax[3].plot(r.t, r.aux_thrust[:, 0], lw=0.9, label="f1")
        ax[3].plot(r.t, r.aux_thrust[:, 1], lw=0.9, label="f2")
        ax[3].set_ylabel("auxiliary thrust (N)")
        ax[3].set_xlabel("t (s)")
        ax[3].legend(fontsize=8, loc="best")
        ax[0].set_title(f"{r.config.get('controller')}: {r.status}", fontsize=9)
        for a in ax:
            shade_phase(a, r.t, r.in_contact)
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _write_csv(rows: Sequence[dict[str, Any]], path: Path) -> Path:
    keys = list(dict.fromkeys(k for row in rows for k in row))
    lines = [",".join(keys)]
    for row in rows:
        lines.append(",".join("" if row.get(k) is None else str(row.get(k)) for k in keys))
    path.write_text("\n".join(lines) + "\n")
    return path


def contact_study(scenario: Scenario, out: str | Path, *, seed: int | None = None,
                  force_task: Scenario | None = None) -> dict[str, Any]:
    """Scenario 2: Quad and Quad-IO with identical conditions, then the force task (if given).

    Writes to ``out``: ``scenario2_<controller>.npz`` run files, ``scenario2_comparison.png``,
    ``force_task_<controller>.npz``, ``force_task.png``, ``scenario2.json`` and ``scenario2.csv``.
    Returns the JSON content (run summaries, divergence times, force-task metrics).
    """
    from ioext_pin.sim.simulate import simulate

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    both = scenario.replace(controller="both")
    runs = [simulate(both, controller=c, seed=seed) for c in both.controllers]
    rows = []
    for r in runs:
        r.save(out / f"scenario2_{r.config['controller']}.npz")
        contact = r.in_contact
        rows.append({"task": "wall", "controller": r.config["controller"], "status": r.status,
                     "t_end": r.t_end,
                     "t_first_contact": float(r.t[contact][0]) if contact.any() else None,
                     "peak_contact_force": r.peak_contact_force,
                     "max_abs_roll_deg": float(np.degrees(np.abs(r.x[:, 6])).max()),
                     "max_abs_pitch_deg": float(np.degrees(np.abs(r.x[:, 7])).max()),
                     "max_abs_yaw_deg": float(np.degrees(np.abs(r.x[:, 8])).max())})
    plot_comparison(runs, out / "scenario2_comparison.png",
                    f"Scenario 2: wall at y = {scenario.wall.offset:g} m, "
                    f"v_y = {scenario.reference.velocity[1]:g} m/s (seed {runs[0].config['seed']})")
    summary: dict[str, Any] = {"wall": [r.summary() | row for r, row in zip(runs, rows)]}
    if force_task is not None:
        task_runs = [simulate(force_task.replace(controller="both"), controller=c, seed=seed)
                     for c in ("quad", "quad-io")]
        metrics = []
        for r in task_runs:
            r.save(out / f"force_task_{r.config['controller']}.npz")
            metrics.append(force_task_metrics(r, force_task.reference.force))
        plot_comparison(task_runs, out / "force_task.png",
                        f"Force task: hold {force_task.reference.force:g} N on the wall",
                        force=force_task.reference.force)
        summary["force_task"] = metrics
        rows += [{"task": "force"} | m for m in metrics]
    (out / "scenario2.json").write_text(json.dumps(summary, indent=1))
    _write_csv(rows, out / "scenario2.csv")
    return summary

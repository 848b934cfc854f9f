"""The paper's studies: Scenario 1 robustness Monte-Carlo and Scenario 2 contact comparisons.

- :func:`monte_carlo_specs`: ``runs`` random draws of the parameter mismatch within bounds
  (``Delta m ~ U(-b_m, b_m)``, ``Delta J = s D`` with ``s ~ U(0, b_J)`` and ``D`` a random symmetric
  direction of unit spectral norm drawn by the simulator from the run seed); run ``i`` has seed
  ``seed + i`` and every controller gets the same seeds (identical noise and perturbations).
- :func:`robustness_study`: Scenario 1 under mass uncertainty and under inertia uncertainty, each
  with and without integral action: mean and standard deviation over the runs of ``|e_i(t)|``
  per output (angles wrapped), the paper's figure (mean +- one std; with integral solid, without
  dashed), NPZ + JSON beside it.
  :func:`robustness_report` adds the files, :func:`robustness_lines` the one-screen summary.
- :func:`contact_study`: Scenario 2, Quad vs Quad-IO under identical conditions (the paper's
  straight line at 3 m/s, unchanged), and the force task (:func:`force_task_scenario`, noise and
  perturbations on, scored by :func:`force_task_metrics`); plots with the contact phase shaded,
  run files, CSV/JSON summaries; :func:`contact_lines` the one-screen summary.

``ioext simulate scenario1|scenario2 --study`` and the ``analysis/`` scripts call these.
"""

from __future__ import annotations

import json
import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ioext_pin.sim.montecarlo import Executor, RunDigest, RunSpec, run_study
from ioext_pin.sim.result import SimResult, shade_phase
from ioext_pin.sim.scenario import Scenario

__all__ = ["monte_carlo_specs", "aggregate", "robustness_study", "RobustnessStudy",
           "robustness_report", "robustness_lines", "save_robustness", "contact_study",
           "contact_lines", "force_task_scenario", "force_task_metrics",
           "plot_robustness", "plot_comparison"]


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
        names = self.output_names
        for case, agg in self.cases.items():
            tail = agg["t"] >= agg["t"][-1] - 10.0
            out[case] = {name: {"mean": float(np.nanmean(agg["mean"][:, i])),
                                "std": float(np.nanmean(agg["std"][:, i])),
                                "mean_last_10s": float(np.nanmean(agg["mean"][tail, i]))}
                         for i, name in enumerate(names)}
        return out

    @property
    def output_names(self) -> tuple[str, ...]:
        """The outputs of the runs' model."""
        return next(iter(self.digests.values()))[0].output_names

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
            for i, name in enumerate(study.output_names[:6]):
                ax = axes[i % 3, i // 3]
                m, s = agg["mean"][:, i], agg["std"][:, i]
                ax.plot(agg["t"], m, style, color=color, lw=1.2,
                        label="with integral" if integral else "without integral")
                ax.fill_between(agg["t"], m - s, m + s, color=color, alpha=0.2, lw=0)
                ax.set_ylabel(_LABELS.get(name, name))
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


def force_task_scenario(scenario: Scenario, *, duration: float | None = None,
                        start_y: float | None = 18.0) -> Scenario:
    """Scenario 2 turned into the force task (the mode documented in ``scenario2.toml`` and
    :class:`~ioext_pin.sim.reference.ForceReference`).

    Changes: the reference becomes a force reference with the ``[force_task]`` law constants
    (:class:`~ioext_pin.sim.scenario.ForceTask`) and the scenario's velocity and yaw, integral
    action on all outputs, the ``[force_task]`` gains as its ``gains``, start at ``y = start_y``
    m (``None`` keeps the scenario's start), ``duration`` s (``None``: the scenario's; from the
    default start the tool touches the wall after about 10 s). Everything else (noise,
    perturbations, wall, seed, platforms) is the scenario's.
    """
    import dataclasses

    velocity = getattr(scenario.reference, "velocity", (0.0, 3.0, 0.0))
    reference = scenario.force_task.reference(velocity=velocity, yaw=scenario.reference.yaw)
    position = scenario.initial.position
    if start_y is not None:
        position = (position[0], float(start_y), position[2])
    initial = dataclasses.replace(scenario.initial, position=position)
    return dataclasses.replace(scenario, reference=reference, initial=initial,
                               duration=scenario.duration if duration is None else duration,
                               integral=True, gains=scenario.force_task.gains())


def force_task_metrics(result: SimResult, force: float, hold_delay: float = 3.0,
                       band: float = 0.1) -> dict[str, Any]:
    """How well a force-task run holds ``force`` (N).

    With ``F_n = -n . F_c`` the normal contact force (N) and ``t_c`` the first contact:
    ``settling_time`` (s after ``t_c``) is when ``F_n`` enters the ``+-band`` band for good;
    over the hold window ``[t_c + hold_delay, t_end]``: mean, min and max of ``F_n`` and the worst
    relative error; ``max_roll_deg``/``max_pitch_deg`` are ``|phi|``, ``|theta|`` over the whole
    run. ``held``: completed, worst error <= ``band`` and roll and pitch below 2 deg.
    """
    t = result.t
    normal = np.asarray(result.config.get("wall", {}).get("normal", (0.0, 1.0, 0.0)))
    fn = -result.contact_force @ normal if len(t) else np.zeros(0)
    touching = np.flatnonzero(fn > 0.0)
    out: dict[str, Any] = {"controller": result.config.get("controller"), "status": result.status,
                           "t_end": result.t_end, "force_setpoint": force,
                           "hold_window_s": None, "t_first_contact": None, "settling_time": None,
                           "mean_force": None, "min_force": None, "max_force": None,
                           "worst_relative_error": None,
                           "max_roll_deg": float(np.degrees(np.abs(result.x[:, 6])).max())
                           if len(t) else None,
                           "max_pitch_deg": float(np.degrees(np.abs(result.x[:, 7])).max())
                           if len(t) else None,
                           "peak_contact_force": float(fn.max()) if len(fn) else 0.0,
                           "held": False}
    if not touching.size:
        return out
    t_c = float(t[touching[0]])
    outside = np.flatnonzero((np.abs(fn - force) > band * force) & (t >= t_c))
    out.update(t_first_contact=t_c,
               settling_time=float(t[outside[-1]] - t_c) if outside.size else 0.0)
    window = t >= t_c + hold_delay
    if not window.any():
        return out
    worst = float(np.max(np.abs(fn[window] - force)) / force)
    out.update(hold_window_s=[t_c + hold_delay, result.t_end],
               mean_force=float(fn[window].mean()), min_force=float(fn[window].min()),
               max_force=float(fn[window].max()), worst_relative_error=worst)
    out["held"] = bool(result.completed and worst <= band and out["max_roll_deg"] < 2.0
                       and out["max_pitch_deg"] < 2.0)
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
        for name in ("vx", "vy", "vz"):
            i = r.output_names.index(name)
            line, = ax[1].plot(r.t, r.y[:, i], lw=0.9, label=name)
            ax[1].plot(r.t, r.yd[:, i], "--", color=line.get_color(), lw=0.7)
        ax[1].set_ylabel("velocity (m/s)")
        ax[1].legend(fontsize=8, loc="best")
        for i, name in ((6, "roll"), (7, "pitch"), (8, "yaw")):
            ax[2].plot(r.t, np.degrees(r.x[:, i]), lw=0.9, label=name)
        ax[2].set_ylabel("attitude (deg)")
        ax[2].legend(fontsize=8, loc="best")
        for j in range(r.aux_thrust.shape[1]):
            ax[3].plot(r.t, r.aux_thrust[:, j], lw=0.9, label=r.state_names[14 + j])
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
    import csv

    keys = list(dict.fromkeys(k for row in rows for k in row))
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)
    return path


def contact_study(scenario: Scenario, out: str | Path, *, seed: int | None = None,
                  force_task: Scenario | None = None, progress: bool = False) -> dict[str, Any]:
    """Scenario 2: Quad and Quad-IO with identical conditions, then the force task (if given).

    Writes to ``out``: ``scenario2_<controller>.npz`` run files, ``scenario2_comparison.png``,
    ``force_task_<controller>.npz``, ``force_task.png``, ``scenario2.json`` and ``scenario2.csv``.
    Returns the JSON content: ``{"seed", "wall": [run rows], "force_task": [metrics], "files"}``.
    """
    from tqdm import tqdm

    from ioext_pin.sim.simulation import simulate

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    seed = scenario.seed if seed is None else int(seed)
    jobs = [("wall", scenario.replace(controller="both"), c) for c in ("quad", "quad-io")]
    if force_task is not None:
        jobs += [("force", force_task.replace(controller="both"), c) for c in ("quad", "quad-io")]
    runs: dict[str, list[SimResult]] = {"wall": [], "force": []}
    for task, setup, controller in tqdm(jobs, desc="scenario 2 runs", disable=not progress,
                                        file=sys.stderr):
        runs[task].append(simulate(setup, controller=controller, seed=seed))
    files: list[Path] = []
    rows = []
    for r in runs["wall"]:
        files.append(r.save(out / f"scenario2_{r.config['controller']}.npz"))
        contact = r.in_contact
        rows.append({"task": "wall", "controller": r.config["controller"], "status": r.status,
                     "t_end": r.t_end,
                     "t_first_contact": float(r.t[contact][0]) if contact.any() else None,
                     "peak_contact_force": r.peak_contact_force,
                     "max_abs_roll_deg": float(np.degrees(np.abs(r.x[:, 6])).max()),
                     "max_abs_pitch_deg": float(np.degrees(np.abs(r.x[:, 7])).max()),
                     "max_abs_yaw_deg": float(np.degrees(np.abs(r.x[:, 8])).max())})
    files.append(plot_comparison(
        runs["wall"], out / "scenario2_comparison.png",
        f"Scenario 2: wall at y = {scenario.wall.offset:g} m, "
        f"v_y = {scenario.reference.velocity[1]:g} m/s (seed {seed})"))
    summary: dict[str, Any] = {"seed": seed,
                               "wall": [r.summary() | row for r, row in zip(runs["wall"], rows)]}
    if force_task is not None:
        metrics = []
        for r in runs["force"]:
            files.append(r.save(out / f"force_task_{r.config['controller']}.npz"))
            metrics.append(force_task_metrics(r, force_task.reference.force))
        files.append(plot_comparison(
            runs["force"], out / "force_task.png",
            f"Force task: hold {force_task.reference.force:g} N on the wall "
            f"(noise {'on' if force_task.noise else 'off'}, seed {seed})",
            force=force_task.reference.force))
        summary["force_task"] = metrics
        rows += [{"task": "force"} | {k: v for k, v in m.items() if k != "hold_window_s"}
                 for m in metrics]
    files.append(_write_csv(rows, out / "scenario2.csv"))
    files.append(out / "scenario2.json")
    summary["files"] = [str(f) for f in files]
    (out / "scenario2.json").write_text(json.dumps(summary, indent=1))
    return summary


def robustness_report(scenario: Scenario, runs: int, seed: int, out: str | Path, *,
                      mass_bound: float = 0.1, inertia_bound: float = 0.3,
                      executor: Executor | None = None,
                      progress: bool = False) -> dict[str, Any]:
    """:func:`robustness_study` plus its figures and data files in ``out``; returns
    ``{"seed", "runs", "bounds", "table", "statuses", "files"}`` (the JSON file's content
    without the per-run details)."""
    study = robustness_study(scenario, runs, seed, mass_bound=mass_bound,
                             inertia_bound=inertia_bound, executor=executor, progress=progress)
    files = plot_robustness(study, out) + save_robustness(study, out)
    return {"seed": study.seed, "runs": study.runs, "bounds": study.bounds,
            "table": study.table(), "statuses": study.statuses(),
            "files": [str(f) for f in files]}


def robustness_lines(report: dict[str, Any]) -> list[str]:
    """One-screen summary of :func:`robustness_report`."""
    b = report["bounds"]
    lines = [f"Scenario 1 robustness: {report['runs']} runs per case, seed {report['seed']}, "
             f"|dm| <= {b['mass']:g}, ||dJ|| <= {b['inertia']:g} (Quad-IO, noise and "
             f"perturbations as in the scenario)",
             f"{'case':<20} " + " ".join(f"{n:>17}" for n in next(iter(report["table"].values())))]
    for case, rows in report["table"].items():
        lines.append(f"{case:<20} " + " ".join(f"{r['mean']:8.4f}+-{r['std']:<7.4f}"
                                               for r in rows.values()))
    lines.append("(time average of the mean |e| +- its std over the runs; m/s and rad)")
    lines.append("statuses: " + ", ".join(
        f"{case}: {st['completed']}/{sum(st.values())} completed"
        for case, st in report["statuses"].items()))
    lines.append(f"wrote {len(report['files'])} files to {Path(report['files'][0]).parent}")
    return lines


def contact_lines(summary: dict[str, Any]) -> list[str]:
    """One-screen summary of :func:`contact_study`."""
    lines = [f"Scenario 2 (seed {summary['seed']}): straight line into the wall"]
    for row in summary["wall"]:
        touched = row["t_first_contact"]
        contact = "no contact" if touched is None else f"first contact {touched:.3f} s"
        lines.append(f"  {row['controller']:<8} {contact}, peak "
                     f"{row['peak_contact_force']:.1f} N, max |roll| "
                     f"{row['max_abs_roll_deg']:.1f} deg, max |yaw| "
                     f"{row['max_abs_yaw_deg']:.1f} deg: {row['status']}")
    for m in summary.get("force_task", []):
        if m["t_first_contact"] is None:
            detail = "never touched the wall"
        elif m["mean_force"] is None:
            detail = (f"touched at {m['t_first_contact']:.2f} s, ended before the hold window "
                      f"(3 s after contact)")
        else:
            w0, w1 = m["hold_window_s"]
            detail = (f"F_n mean {m['mean_force']:.3f} N in [{m['min_force']:.3f}, "
                      f"{m['max_force']:.3f}] over t = {w0:.1f}..{w1:.1f} s (worst "
                      f"{100 * m['worst_relative_error']:.1f} %), settled "
                      f"{m['settling_time']:.2f} s after contact")
        lines.append(f"  force task {m['controller']:<8} held={m['held']}: {detail}; max |roll| "
                     f"{m['max_roll_deg']:.2f}, |pitch| {m['max_pitch_deg']:.2f} deg; "
                     f"{m['status']}")
    lines.append(f"wrote {len(summary['files'])} files to {Path(summary['files'][0]).parent}")
    return lines

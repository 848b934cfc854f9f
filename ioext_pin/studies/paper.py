"""The paper's studies as data: Scenario 1 robustness Monte-Carlo and Scenario 2 contact runs.

- :func:`monte_carlo_specs`: ``runs`` mismatch draws (``"fixed"``: the bound in every run, the
  paper's study; ``"uniform"``: ``Delta m ~ U(-b_m, b_m)``, ``||Delta J|| ~ U(0, b_J)``; the
  direction of ``Delta J`` is drawn by the simulator from the run seed); run ``i`` has seed
  ``seed + i`` and every controller gets the same seeds (identical noise and perturbations).
- :func:`robustness_study`: Scenario 1, the cases of :data:`ROBUSTNESS_CASES` (nominal, mass and
  inertia mismatch, each with and without integral action on the scenario's
  ``integral_outputs``); :func:`robustness_report` writes the figures
  (:mod:`ioext_pin.studies.figures`), the data beside them (:func:`save_robustness`: table,
  impact of each mismatch against the nominal runs, vz bias against the linear prediction) and
  every run (:mod:`ioext_pin.studies.archive`).
- :func:`contact_study`: Scenario 2, Quad vs Quad-IO under identical conditions (the paper's
  straight line at 3 m/s), the same saturated, the force task with and without force
  measurement (:func:`force_task_scenario`, scored by
  :func:`ioext_pin.studies.statistics.force_task_metrics`) and :func:`contact_seed_study` (the
  multi-seed table, :func:`ioext_pin.studies.statistics.contact_table`); run files, plots, CSV/JSON.

``ioext simulate scenario1|scenario2 --study`` and the ``analysis/`` scripts call these.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ioext_pin.errors import ConfigError
from ioext_pin.outputs import atomic_target, write_json, write_with
from ioext_pin.sim.reference import ForceLaw, LineReference
from ioext_pin.sim.result import SimResult
from ioext_pin.sim.scenario import Scenario
from ioext_pin.sim.setup import Setup, as_setup
from ioext_pin.sim.simulation import build_controller
from ioext_pin.studies.archive import run_file_name, write_index
from ioext_pin.studies.figures import plot_comparison, plot_robustness
from ioext_pin.studies.montecarlo import Executor, RunDigest, RunSpec, run_study
from ioext_pin.studies.statistics import (
    ErrorSummary,
    aggregate,
    contact_row,
    contact_table,
    force_task_metrics,
    mismatch_impact,
    robustness_table,
    status_counts,
)

__all__ = ["write_run_index", "contact_specs", "contact_worker", "contact_seed_study",
           "CONTACT_VARIANTS", "ROBUSTNESS_CASES", "MISMATCH_DRAWS", "monte_carlo_specs",
           "robustness_study", "RobustnessStudy", "robustness_report", "save_robustness",
           "contact_study", "force_task_scenario"]


MISMATCH_DRAWS = ("fixed", "uniform")


def monte_carlo_specs(scenario: Setup | Scenario, runs: int, seed: int, *,
                      controllers: Sequence[str] | None = None,
                      mass_bound: float | None = None, inertia_bound: float | None = None,
                      label: str = "", draw: str = "uniform",
                      archive: str | Path | None = None, first: int = 0) -> list[RunSpec]:
    """``runs`` mismatch draws of ``scenario`` for each controller.

    ``draw = "uniform"``: ``Delta m ~ U(-b_m, b_m)`` and ``||Delta J|| ~ U(0, b_J)``; ``"fixed"``
    (the paper's study): ``Delta m = b_m`` and ``||Delta J|| = b_J`` in every run (the direction
    of ``Delta J`` is still drawn from each run's seed). The bounds default to the scenario's
    ``mass_mismatch`` (``|Delta m|``; ``"fixed"`` keeps its sign) and ``inertia_mismatch``; 0
    disables that uncertainty. Draws come from ``numpy.random.default_rng(seed)``; run ``i`` is
    simulated with seed ``seed + i``. ``archive``: a study folder where each run is saved
    (:func:`ioext_pin.studies.archive.run_file_name`, numbered from ``first``).
    """
    scenario = as_setup(scenario)
    if draw not in MISMATCH_DRAWS:
        raise ConfigError(f"mismatch draw must be one of {', '.join(MISMATCH_DRAWS)}, got "
                          f"{draw!r}")
    controllers = tuple(controllers or scenario.controllers)
    b_m = scenario.mass_mismatch if mass_bound is None else float(mass_bound)
    b_J = scenario.inertia_mismatch if inertia_bound is None else float(inertia_bound)
    rng = np.random.default_rng(seed)
    if draw == "uniform":
        dm, dJ = rng.uniform(-abs(b_m), abs(b_m), runs), rng.uniform(0.0, b_J, runs)
    else:
        dm, dJ = np.full(runs, b_m), np.full(runs, b_J)
    specs: list[RunSpec] = []
    for i in range(runs):
        run = scenario.replace(mass_mismatch=float(dm[i]), inertia_mismatch=float(dJ[i]))
        for c in controllers:
            where = ("" if archive is None
                     else str(Path(archive) / run_file_name(first + len(specs))))
            specs.append(RunSpec(run, c, seed + i, label, where))
    return specs


#: the Scenario 1 study's cases: (name, mass uncertainty on, inertia uncertainty on, integral)
ROBUSTNESS_CASES = (("nominal", False, False, False),
                    ("mass/integral", True, False, True), ("mass/no integral", True, False, False),
                    ("inertia/integral", False, True, True),
                    ("inertia/no integral", False, True, False))


@dataclass(frozen=True)
class RobustnessStudy:
    """Result of :func:`robustness_study`: per case (:data:`ROBUSTNESS_CASES`) the aggregated
    errors, the digests, the seed, the mismatch (``bounds``, ``draw``) and the outputs with
    integral action."""

    seed: int
    runs: int
    cases: dict[str, dict[str, np.ndarray]]
    digests: dict[str, list[RunDigest]]
    bounds: dict[str, float]
    platforms: dict[str, dict[str, object]]
    draw: str = "fixed"
    integral_outputs: tuple[str, ...] = ()

    @property
    def output_names(self) -> tuple[str, ...]:
        """The outputs of the runs' model."""
        return next(iter(self.digests.values()))[0].output_names

    def table(self) -> dict[str, dict[str, ErrorSummary]]:
        """:func:`~ioext_pin.studies.statistics.robustness_table` of the cases."""
        return robustness_table(self.cases, self.output_names)

    def statuses(self) -> dict[str, dict[str, int]]:
        """:func:`~ioext_pin.studies.statistics.status_counts` of the cases."""
        return status_counts(self.digests)


def robustness_study(scenario: Setup | Scenario, runs: int, seed: int, *,
                     mass_bound: float = 0.1,
                     inertia_bound: float = 0.3, draw: str = "fixed",
                     executor: Executor | None = None, progress: bool = False,
                     decimate: int = 10, archive: str | Path | None = None) -> RobustnessStudy:
    """Scenario 1 Monte-Carlo (Quad-IO) over noise and perturbations (``runs`` seeds per case):
    the nominal plant, mass mismatch ``mass_bound`` and inertia mismatch ``inertia_bound``
    (``draw``: :func:`monte_carlo_specs`), each with and without integral action (on the
    scenario's ``integral_outputs``). The same seeds serve every case. ``archive``: a folder
    where every run is saved decimated, with ``index.json`` (:mod:`ioext_pin.studies.archive`)."""
    scenario = as_setup(scenario)
    specs: list[RunSpec] = []
    for label, mass, inertia, integral in ROBUSTNESS_CASES:
        specs += monte_carlo_specs(scenario.replace(integral=integral), runs, seed,
                                   controllers=("quad-io",), mass_bound=mass_bound * mass,
                                   inertia_bound=inertia_bound * inertia, label=label,
                                   draw=draw, archive=archive, first=len(specs))
    digests = run_study(specs, executor, decimate=decimate, progress=progress,
                        desc="scenario 1 Monte-Carlo")
    if archive is not None:
        write_run_index(archive, specs, digests)
    by_case: dict[str, list[RunDigest]] = {}
    for d in digests:
        by_case.setdefault(d.label, []).append(d)
    problem = build_controller("quad-io", scenario).model.problem
    return RobustnessStudy(seed=seed, runs=runs,
                           cases={k: aggregate(v) for k, v in by_case.items()},
                           digests=by_case, bounds={"mass": mass_bound, "inertia": inertia_bound},
                           platforms=_platforms(scenario), draw=draw,
                           integral_outputs=scenario.replace(integral=True).integral_names(
                               problem.output_names))


def write_run_index(folder: str | Path, specs: Sequence[RunSpec],
                    digests: Sequence[RunDigest]) -> Path:
    """``index.json`` of archived Monte-Carlo runs; completed runs score the sum over outputs
    of their mean ``|e|``."""
    def errors(d: RunDigest) -> Callable[[], float]:
        return lambda: sum(e["mean"] for e in d.summary["errors"].values())

    return write_index(folder, [_index_entry(spec, d.status, _failure_score(
        d.status, d.summary["t_end"], errors(d))) for spec, d in zip(specs, digests)])


def _failure_score(status: str, t_end: float, completed_score: Callable[[], float]) -> float:
    """A run's badness for ``index.json``: ``completed_score()`` when it completed, else
    ``1e6 - t_end`` (above every completed run; the earlier the failure, the worse; a run
    that stopped at its first sample has no errors to score)."""
    return float(completed_score()) if status == "completed" else 1.0e6 - float(t_end)


def _index_entry(spec: RunSpec, status: str, score: float) -> dict[str, Any]:
    """A run's line in ``index.json`` (its file relative to the study folder)."""
    file = Path(spec.archive)
    return {"file": str(file.relative_to(file.parents[1])), "controller": spec.controller,
            "seed": spec.seed, "label": spec.label, "status": status, "score": float(score)}


def _internal_reading(scenario: Setup) -> str:
    """How the scenario's certified internal controller is set: its gains reading
    (``"default"``, ``"outer"``), or where its numbers come from."""
    spec = scenario.internal
    if spec is None:
        return "default"
    return spec.reading if spec.mass is None and spec.inertia is None else spec.source


def _platforms(scenario: Setup) -> dict[str, dict[str, object]]:
    """The model and plant platform records (path and SHA-256 of file and URDF)."""
    from ioext_pin.sim.model import platform_record

    return {"model": platform_record(scenario.platform),
            "plant": platform_record(scenario.plant)}


def save_robustness(study: RobustnessStudy, out: str | Path,
                    report: dict[str, Any]) -> list[Path]:
    """Data beside the figures: ``scenario1_robustness.npz`` (t, mean, std, count per case) and
    ``scenario1_robustness.json`` (``report``, statuses, seeds, mismatch draws)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    arrays = {}
    for case, agg in study.cases.items():
        key = case.replace("/", "_").replace(" ", "_")
        for name, value in agg.items():
            arrays[f"{key}_{name}"] = value
    npz = out / "scenario1_robustness.npz"
    write_with(npz, lambda tmp: np.savez_compressed(tmp, allow_pickle=False, **arrays))
    meta = {**report, "model_platform": study.platforms["model"],
            "plant_platform": study.platforms["plant"],
            "runs_detail": {case: [{"seed": d.seed, "status": d.status, **d.mismatch}
                                   for d in ds] for case, ds in study.digests.items()}}
    js = out / "scenario1_robustness.json"
    write_json(js, meta)
    return [npz, js]


def force_task_scenario(scenario: Setup | Scenario, *, duration: float | None = None,
                        start_y: float | None = 18.0) -> Setup:
    """Scenario 2 turned into the force task (the mode documented in ``scenario2.toml`` and
    :class:`~ioext_pin.sim.reference.ForceReference`).

    Changes: the reference becomes a force reference with the ``[force_task]`` law constants
    (:class:`~ioext_pin.sim.scenario.ForceTask`) and the scenario's velocity and yaw, integral
    action on all outputs, the ``[force_task]`` gains as its ``gains``, start at ``y = start_y``
    m (``None`` keeps the scenario's start), ``duration`` s (``None``: the scenario's; from the
    default start the tool touches the wall after about 10 s). Everything else (noise,
    perturbations, wall, seed, platforms) is the scenario's.
    """
    scenario = as_setup(scenario)
    velocity = getattr(scenario.reference, "velocity", (0.0, 3.0, 0.0))
    reference = scenario.force_task.reference(velocity=velocity, yaw=scenario.reference.yaw)
    position = scenario.initial.position
    if start_y is not None:
        position = (position[0], float(start_y), position[2])
    initial = dataclasses.replace(scenario.initial, position=position)
    return scenario.replace(reference=reference, initial=initial,
                            duration=scenario.duration if duration is None else duration,
                            integral=True, gains=scenario.force_task.gains())


def _write_csv(rows: Sequence[dict[str, Any]], path: Path) -> Path:
    import csv

    keys = list(dict.fromkeys(k for row in rows for k in row))
    with atomic_target(path) as tmp, tmp.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)
    return path


#: the Scenario 2 variants of the multi-seed study: name -> scenario changes
CONTACT_VARIANTS: dict[str, dict[str, Any]] = {"paper": {}, "saturated": {"saturation": True}}


def contact_specs(scenario: Setup | Scenario, seeds: int, seed: int,
                  archive: str | Path | None = None) -> list[RunSpec]:
    """Scenario 2's multi-seed runs: per variant (:data:`CONTACT_VARIANTS`) the noise-free run
    (no actuation noise, no perturbations) and ``seeds`` runs with seeds ``seed .. seed +
    seeds - 1``, Quad then Quad-IO each (identical conditions); labels ``variant/noise-free``
    and ``variant/noise``; ``archive``: where each run is saved (decimated)."""
    scenario = as_setup(scenario)
    specs: list[RunSpec] = []
    for variant, changes in CONTACT_VARIANTS.items():
        base = scenario.replace(controller="both", **changes)
        runs = [(base.replace(noise=False, ref_perturbation=False), seed, "noise-free")]
        runs += [(base, seed + i, "noise") for i in range(seeds)]
        for setup, s, kind in runs:
            for c in ("quad", "quad-io"):
                where = "" if archive is None else str(Path(archive) / run_file_name(len(specs)))
                specs.append(RunSpec(setup, c, s, f"{variant}/{kind}", where))
    return specs


def contact_worker(spec: RunSpec) -> dict[str, Any]:
    """Simulate one Scenario 2 spec (saving it when ``spec.archive``) and return its
    :func:`~ioext_pin.studies.statistics.contact_row` with the spec's label."""
    from ioext_pin.sim.simulation import Simulator
    from ioext_pin.studies.archive import save_decimated

    result = Simulator.for_scenario(spec.scenario, spec.controller).run(
        spec.scenario, seed=spec.seed, background=False)
    if spec.archive:
        save_decimated(result, spec.archive)
    return contact_row(result) | {"label": spec.label}


def contact_seed_study(scenario: Setup | Scenario, seeds: int, seed: int, *,
                       executor: Executor | None = None, archive: str | Path | None = None,
                       progress: bool = False) -> dict[str, Any]:
    """:func:`contact_specs` run through ``executor`` (default local processes): returns
    ``{"rows": [...], "table": {variant: {controller: {"noise": contact_table,
    "noise_free": contact_row}}}}``; with ``archive`` the runs and ``index.json`` are saved."""
    scenario = as_setup(scenario)
    from ioext_pin.sim.simulation import prepare_simulators
    from ioext_pin.studies.montecarlo import LocalExecutor

    specs = contact_specs(scenario, seeds, seed, archive)
    executor = executor or LocalExecutor()
    if isinstance(executor, LocalExecutor):    # compiled once here, inherited by the workers
        prepare_simulators((spec.scenario, spec.controller) for spec in specs)
    rows = executor.map(contact_worker, specs, progress=progress, desc="scenario 2 seeds")
    if archive is not None:
        # completed runs: the largest |roll| or |pitch| (deg)
        def tilt(r: dict[str, Any]) -> Callable[[], float]:
            return lambda: max(r["max_abs_roll_deg"], r["max_abs_pitch_deg"])

        write_index(archive, [_index_entry(spec, r["status"], _failure_score(
            r["status"], r["t_end"], tilt(r))) for spec, r in zip(specs, rows)])
    table: dict[str, Any] = {}
    for variant in CONTACT_VARIANTS:
        table[variant] = {}
        for c in ("quad", "quad-io"):
            mine = [r for r in rows if r["controller"] == c]
            table[variant][c] = {
                "noise": contact_table([r for r in mine if r["label"] == f"{variant}/noise"]),
                "noise_free": next(r for r in mine if r["label"] == f"{variant}/noise-free")}
    return {"seeds": seeds, "first_seed": seed, "rows": rows, "table": table}


def _prepare_contact_runs(setups: Sequence[Setup]) -> None:
    """Build the simulators of :func:`_contact_runs` for every setup at once (their folds
    compiled concurrently)."""
    from ioext_pin.sim.simulation import prepare_simulators

    prepare_simulators((setup.replace(controller="both"), c) for setup in setups
                       for c in ("quad", "quad-io"))


def _contact_runs(setup: Setup, seed: int) -> list[SimResult]:
    from ioext_pin.sim.simulation import simulate

    return [simulate(setup.replace(controller="both"), controller=c, seed=seed)
            for c in ("quad", "quad-io")]


def contact_study(scenario: Setup | Scenario, out: str | Path, *, seed: int | None = None,
                  force_task: Setup | Scenario | None = None, seeds: int = 0,
                  executor: Executor | None = None, progress: bool = False) -> dict[str, Any]:
    """Scenario 2: Quad and Quad-IO with identical conditions (seed ``seed``, full rate), the
    same with ``saturation = true``, the force task with and without force measurement (if
    ``force_task`` is given) and, with ``seeds > 0``, :func:`contact_seed_study` (its runs in
    ``out/runs`` with ``index.json``).

    Writes to ``out``: ``scenario2_<controller>.npz`` and ``scenario2_saturated_<controller>.npz``
    run files, ``scenario2_comparison.png``, ``scenario2_saturated.png``,
    ``force_task[_no_sensor]_<controller>.npz``, ``force_task.png``, ``force_task_no_sensor.png``,
    ``scenario2.json`` and ``scenario2.csv``. Returns the JSON content: ``{"seed", "wall": [run
    rows], "saturated": [run rows], "force_task": [metrics], "force_task_no_sensor": [metrics],
    "seed_study": {...}, "files"}``.
    """
    scenario = as_setup(scenario)
    force_task = None if force_task is None else as_setup(force_task)
    reference = scenario.reference
    if scenario.wall is None or not isinstance(reference, LineReference):
        raise ConfigError(f"the contact study flies a straight line into a wall: it needs a "
                          f"[wall] table and reference.kind = 'line' or 'force', got "
                          f"{'no [wall]' if scenario.wall is None else repr(reference.kind)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    seed = scenario.seed if seed is None else int(seed)
    files: list[Path] = []
    rows: list[dict[str, Any]] = []
    summary: dict[str, Any] = {"seed": seed, **{f"{k}_platform": v for k, v in
                                                _platforms(scenario).items()},
                               "internal_gains": _internal_reading(scenario)}
    title = (f"wall at y = {scenario.wall.offset:g} m, v_y = {reference.velocity[1]:g} "
             f"m/s, internal gains '{_internal_reading(scenario)}' (seed {seed})")
    if force_task is not None and all(p.tip is None for p in (force_task.platform,
                                                               force_task.plant)):
        summary["force_task_skipped"] = ("neither the model nor the plant has a tool tip "
                                         "([tool] in the platform file): the force task needs one")
        force_task = None
    if force_task is not None and not isinstance(force_task.reference, ForceLaw):
        raise ConfigError("the force task needs reference.kind = 'force', got "
                          f"{force_task.reference.kind!r}")
    force_setups = [] if force_task is None else [
        ("force_task", "force_task", force_task, "with force measurement"),
        ("force_task_no_sensor", "force_task_no_sensor",
         force_task.replace(force_task=dataclasses.replace(
             force_task.force_task, force_sensor=False)), "without force measurement")]
    _prepare_contact_runs([scenario, scenario.replace(saturation=True)]
                          + [setup for _, _, setup, _ in force_setups])
    for key, stem, figure, setup, what in (
            ("wall", "scenario2", "scenario2_comparison", scenario, "Scenario 2"),
            ("saturated", "scenario2_saturated", "scenario2_saturated",
             scenario.replace(saturation=True), "Scenario 2, thrust saturated in the plant")):
        runs = _contact_runs(setup, seed)
        mine = []
        for r in runs:
            files.append(r.save(out / f"{stem}_{r.config['controller']}.npz"))
            mine.append(r.summary() | contact_row(r))
        files.append(plot_comparison(runs, out / f"{figure}.png", f"{what}: {title}"))
        summary[key] = mine
        rows += [{"task": key} | {k: v for k, v in row.items()
                                  if k not in ("errors", "actuators", "rotors")} for row in mine]
    for key, stem, setup, what in force_setups:
        law = setup.reference
        assert isinstance(law, ForceLaw)                        # checked above
        runs = _contact_runs(setup, seed)
        metrics = []
        for r in runs:
            files.append(r.save(out / f"{stem}_{r.config['controller']}.npz"))
            metrics.append(force_task_metrics(r, law.force))
        files.append(plot_comparison(
            runs, out / f"{stem}.png",
            f"Force task {what}: hold {law.force:g} N on the wall "
            f"(noise {'on' if setup.noise else 'off'}, seed {seed})",
            force=law.force))
        summary[key] = metrics
        rows += [{"task": key} | {k: v for k, v in m.items() if k != "hold_window_s"}
                 for m in metrics]
    if seeds > 0:
        summary["seed_study"] = contact_seed_study(scenario, seeds, seed, executor=executor,
                                                   archive=out, progress=progress)
        files.append(out / "index.json")
    files.append(_write_csv(rows, out / "scenario2.csv"))
    files.append(out / "scenario2.json")
    summary["files"] = [str(f) for f in files]
    write_json(out / "scenario2.json", summary)
    return summary


def robustness_report(scenario: Setup | Scenario, runs: int, seed: int, out: str | Path, *,
                      mass_bound: float = 0.1, inertia_bound: float = 0.3, draw: str = "fixed",
                      executor: Executor | None = None,
                      progress: bool = False) -> dict[str, Any]:
    """:func:`robustness_study` plus its figures, data files and every run (decimated, with
    ``index.json``) in ``out``; returns ``{"seed", "runs", "draw", "bounds", "integral_outputs",
    "table", "impact", "vz_bias", "statuses", "files"}`` (the JSON file's content without the
    per-run details)."""
    scenario = as_setup(scenario)
    out = Path(out)
    study = robustness_study(scenario, runs, seed, mass_bound=mass_bound,
                             inertia_bound=inertia_bound, draw=draw, executor=executor,
                             progress=progress, archive=out)
    report = _report(study, scenario)
    files = plot_robustness(study, out) + save_robustness(study, out, report)
    return report | {"files": [str(f) for f in files] + [str(out / "index.json")]}


def _report(study: RobustnessStudy, scenario: Setup) -> dict[str, Any]:
    """The numbers of the study: table, the impact of each mismatch on the nominal errors and
    the vz bias without integral action against the linear prediction."""
    table = study.table()
    vz_bias: dict[str, Any] = {"simulated_mean_last_10s": table["mass/no integral"]["vz"][
        "mean_last_10s"], "mass_mismatch": study.bounds["mass"]}
    if study.draw == "fixed":
        from ioext_pin.linear.loop import ClosedLoop, hover_reference
        from ioext_pin.linear.robustness import predicted_steady_state_error

        loop = ClosedLoop("quad-io", scenario.replace(integral=False,
                                                      reference=hover_reference()))
        pred = predicted_steady_state_error(loop, study.bounds["mass"])
        vz_bias["linear_prediction"] = float(abs(pred[study.output_names.index("vz")]))
    return {"seed": study.seed, "runs": study.runs, "draw": study.draw, "bounds": study.bounds,
            "integral_outputs": list(study.integral_outputs), "table": table,
            "impact": mismatch_impact(table), "vz_bias": vz_bias,
            "statuses": study.statuses()}

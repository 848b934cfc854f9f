"""``ioext simulate scenario1|scenario2|ident|FILE.toml [--set KEY=VALUE ...] [--platform NAME]
[--plant NAME] [--mc N] [--seed S] [--jobs N] [--scheduler ADDR] [--out DIR] [--study]
[--ulog [PROFILE]] [--json] [--keys]``.

The scenario's ``platform`` is the controllers' model (``--platform NAME``: the same as ``--set
platform=NAME``, a file or a bundled name); ``--plant NAME`` (the scenario key ``plant``) flies
another true plant, the mismatch keys applying on top of it. ``--jobs N`` (``--workers`` is
its old spelling) is the number of local worker processes of ``--mc`` and ``--study``.

Runs a scenario's controllers once each (Scenario 2: Quad and Quad-IO with identical conditions
unless ``controller`` is set), or ``--mc N`` Monte-Carlo runs per controller in which
``mass_mismatch`` and ``inertia_mismatch`` are the bounds of uniform draws (run ``i`` has seed
``S + i``). The run files (NPZ), plots (PNG) and ``summary.json`` go to ``--out DIR``, else to
a fresh folder ``$IOEXT_RUNS_DIR/simulate-<scenario>-<UTC time>`` (default base ``./ioext-runs``,
:func:`ioext_pin.outputs.output_dir`), printed;
``--mc`` saves every run decimated to 25 Hz (``runs/run_NNN.npz``) with ``index.json``, which
``ioext play DIR --run N`` / ``--worst`` reads (:mod:`ioext_pin.studies.archive`).
``--ulog [PROFILE]`` also writes each run as a PX4 ULog ``<scenario>_<controller>.ulg`` (with
``[internal] kind = "px4"`` it stores the flying PX4 controller's parameters too;
:mod:`ioext_pin.flightlog.simulated`; PX4's ``default`` logging rates or ``sysid``, 250 Hz).
``--set controller_library=DIR`` flies the Quad-IO loop with an exported C library
(:mod:`ioext_pin.export.sim_controller`, on the pinocchio back-end).
``--json`` prints ``{"runs": [{"controller", "status", "t_end", "errors": {OUTPUT: {"mean",
"std", "mean_last_10s"}}, "peak_contact_force", "actuators": [{"name", "range", "peak_thrust",
"min_thrust", "max_thrust", "fraction_outside", "excess"}], ...}]}`` (``fraction_outside``: share
of the run a rotor's demanded thrust spent outside its range, below ``thrust_min`` or above
``thrust_max``; ``excess``: how far beyond it, N); one warning line per rotor whose demanded
thrust left its range goes to stderr. Each run's ``status`` is in the vocabulary of
:mod:`ioext_pin.sim.status`. Exit code 0 when every run completed, 1 when a run diverged, was
stopped by a limit, met a singular decoupling matrix (one line per such run on stderr; the run
is still saved, truncated before the first bad sample) or is infeasible: a rotor's demanded
thrust outside its range on more than ``limits.max_thrust_outside_fraction`` of the run
(default 0.02) or beyond it by more than ``limits.max_thrust_excess`` of its width (default
0.1), whatever ``saturation`` says; 2 for bad input. ``--study`` exits 0
once its files are written: failures of the baseline are among its findings.

``--study`` runs the paper's study of the scenario instead (:mod:`ioext_pin.studies.paper`; the
analysis scripts call the same functions), every run saved with ``index.json``: without a wall
(Scenario 1) the robustness Monte-Carlo, ``--mc N`` seeds (default 20) per case: nominal, mass
mismatch ``mass_mismatch`` (default 0.1) and inertia mismatch ``inertia_mismatch`` (default 0.3),
fixed in every run (``--draw uniform``: drawn within them), each with and without integral
action, figures, NPZ and JSON with the seeds; with a wall (Scenario 2) Quad vs Quad-IO under
identical conditions, the same saturated, ``--mc N`` seeds (default 20) plus the noise-free run
of both (the multi-seed table), and the force task with and without force measurement; plots,
run files, CSV and JSON. Files go to ``--out`` (default: a fresh folder as above); ``--json``
prints the study summary.
"""

from __future__ import annotations

import argparse
import sys
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ioext_pin.commands._args import (
    add_jobs_argument,
    add_keys_argument,
    add_output_arguments,
    add_plant_option,
    add_platform_option,
    non_negative_int,
    positive_int,
)
from ioext_pin.errors import EXIT_INTERRUPTED, EXIT_NEGATIVE
from ioext_pin.terminal import progress_enabled

if TYPE_CHECKING:
    from ioext_pin.sim.scenario import Scenario
    from ioext_pin.sim.setup import Setup

NAME = "simulate"
HELP = "simulate a scenario (Quad / Quad-IO closed loop), optionally as a Monte-Carlo study"

#: Samples of one run kept in memory per step (states, inputs, outputs, references, records):
#: an upper bound used for the up-front memory refusal.
_VALUES_PER_STEP = 96
#: Compiled simulation cost per RK4 step (s), measured ~1 us (a 40 s run at 1 kHz in ~40 ms);
#: used for the up-front time refusal.
_SECONDS_PER_STEP = 1.0e-6
#: An aerial manipulator's step per back-end (compiled: ~4-7 us for Borinot and Hextilt; Python
#: with Pinocchio: ~1.5 ms for Borinot; with margin): the up-front time refusal of its runs.
_ARM_SECONDS_PER_STEP = {"compiled": 2.0e-5, "pinocchio": 2.0e-3}
#: Float64 values an aerial manipulator's run holds per step (states, records, the reference
#: table and its velocities: ~200 for Hextilt), the memory estimate.
_ARM_VALUES_PER_STEP = 256


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", nargs="?", default=None,
                        help="scenario1, scenario2, ident, arm_hold, arm_wall (aerial "
                             "manipulators) or a scenario TOML file")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE",
                        help="override a scenario key (dotted for tables, e.g. wall.offset=20); "
                             "repeatable")
    add_platform_option(parser, "the controllers' model (the scenario key platform; same as "
                                "--set platform=NAME)", default="the scenario's")
    add_plant_option(parser, "the scenario's plant, else its platform, the controllers' model")
    parser.add_argument("--internal", default=None, metavar="FILE",
                        help="the internal controller that flies: an identified model file "
                             "(ioext-internal-controller/1; same as --set internal=FILE)")
    parser.add_argument("--mc", type=positive_int, default=None, metavar="N",
                        help="Monte-Carlo: N runs per controller with random mismatch within the "
                             "mass_mismatch / inertia_mismatch bounds")
    parser.add_argument("--seed", type=non_negative_int, default=None, metavar="S",
                        help="seed (default: the scenario's); run i of --mc uses S + i")
    add_jobs_argument(parser, "local worker processes that --mc and --study run at once",
                      "all CPUs")
    parser.add_argument("--workers", type=positive_int, dest="jobs", help=argparse.SUPPRESS)
    parser.add_argument("--scheduler", default=None, metavar="ADDR",
                        help="Dask scheduler address (tcp://host:port) for --mc")
    add_output_arguments(parser)
    parser.add_argument("--study", action="store_true",
                        help="run the scenario's study: robustness Monte-Carlo (no wall) or "
                             "Quad vs Quad-IO plus the force task (wall)")
    parser.add_argument("--draw", choices=("fixed", "uniform"), default="fixed",
                        help="Scenario 1 --study: the mismatch of every run is the bound "
                             "(fixed, the paper's study) or drawn uniformly within it")
    parser.add_argument("--ulog", nargs="?", const="default", default=None,
                        choices=("default", "sysid"), metavar="PROFILE",
                        help="also write each run as a PX4 ULog (.ulg) beside its NPZ: PX4's "
                             "default logging rates, or sysid (250 Hz); not with --mc")
    parser.add_argument("--compress", action="store_true",
                        help="deflate the run files (NPZ; ~3x smaller, ~10x slower to write: "
                             "for archives)")
    parser.add_argument("--strict", action="store_true",
                        help="a run of the scenario's baseline (Scenario 2's Quad, expected to "
                             "lose the wall) that does not complete fails the command too")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    add_keys_argument(parser, "scenario file (and --set)", _scenario_keys)


def _scenario_keys() -> list[tuple[str, str, str, str, str]]:
    from ioext_pin.sim.scenario import scenario_keys

    return scenario_keys()


def _fmt_errors(errors: dict[str, dict[str, float | None]], key: str = "mean") -> str:
    return " ".join("       -" if e[key] is None else f"{e[key]:8.4f}" for e in errors.values())


def _summary_lines(scenario: Setup, runs: list[dict[str, Any]], mc: int | None,
                   files: list[Path]) -> list[str]:
    paths = scenario.paths
    plant = "" if paths["plant"] == paths["platform"] else f", plant {paths['plant'].name}"
    head = (f"{scenario.name}: model {paths['platform'].name}{plant}, "
            f"{scenario.duration:g} s at {1.0 / scenario.dt:g} Hz, backend {scenario.backend}"
            + (" (pinocchio: PX4's controller inside runs step by step)"
               if scenario.internal is not None and scenario.internal.px4 is not None
               and scenario.backend == "compiled" else "") + ", "
            f"noise {'on' if scenario.noise else 'off'}, perturbations "
            f"{'on' if scenario.ref_perturbation else 'off'}, integral "
            f"{'on' if scenario.integral else 'off'}")
    lines = [head] + _sizing_lines(scenario) + [""]
    names = list(runs[0]["errors"]) if runs else []
    cols = " ".join(f"{n:>8}" for n in names)
    if mc is None:
        lines.append(f"{'controller':<10} {'t_end':>7} {'peak|F|':>8}  mean |e|: {cols}   status")
        for r in runs:
            lines.append(f"{r['controller']:<10} {r['t_end']:7.2f} {r['peak_contact_force']:8.2f}"
                         f"            {_fmt_errors(r['errors'])}   {r['status']}")
        for r in runs:
            lines.append(f"{r['controller']:<10} peak thrust (N, % of the run outside the "
                         f"range, excess N): " + ", ".join(
                             f"{a['name']} {a['peak_thrust']:.2f} ("
                             f"{100 * a['fraction_outside']:.0f} %, {a['excess']:.2f})"
                             for a in r["actuators"]))
    else:
        lines.append(f"{'controller':<10} {'runs':>5} {'done':>5}  mean of mean |e|: {cols}")
        for c in dict.fromkeys(r["controller"] for r in runs):
            mine = [r for r in runs if r["controller"] == c]
            done = sum(r["status"] == "completed" for r in mine)
            means = {n: {"mean": _mean([r["errors"][n]["mean"] for r in mine])} for n in names}
            lines.append(f"{c:<10} {len(mine):5d} {done:5d}                    "
                         f"{_fmt_errors(means)}")
            bad = [r for r in mine if r["status"] != "completed"][:3]
            lines += [f"    seed {r['seed']}: {r['status']}" for r in bad]
    if files:
        lines += ["", f"wrote {len(files)} files to {files[0].parent}"
                      + (f" (watch one: ioext play {files[0].parent} --run N, or --worst)"
                         if mc is not None else "")]
    return lines


def _sizing_lines(scenario: Setup) -> list[str]:
    """The noise's reading when it is not the paper's, and the ``[realism]`` additions on."""
    lines = []
    noise = scenario.noise_model
    if scenario.noise and (noise.units != "absolute" or noise.channels):
        lines.append(f"noise {noise.units}: q {noise.q:g}" + "".join(
            f", {name} {value:g}" for name, value in noise.channels))
    real = scenario.realism
    if real.active:
        parts = [f"{key} {value}" for key, value in real.to_dict().items()
                 if value not in (0.0, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], {})]
        lines.append("realism: " + ", ".join(parts))
    return lines


def _mean(values: list[float | None]) -> float | None:
    known = [v for v in values if v is not None]
    return sum(known) / len(known) if known else None


def _actuator_warnings(runs: list[dict[str, Any]]) -> list[str]:
    """One line per rotor (and controller) whose demanded thrust left its range (per torque
    joint of an aerial manipulator, rows with ``kind`` and ``unit``, its demanded torque)."""
    worst: dict[tuple[str, str], dict[str, Any]] = {}
    for r in runs:
        for a in r.get("actuators", []):
            key = (r["controller"], a["name"])
            if a["fraction_outside"] > 0.0 and (key not in worst or a["fraction_outside"]
                                                > worst[key]["fraction_outside"]):
                worst[key] = a
    return [f"ioext: warning: {c}: {a.get('kind', 'rotor')} {name} demanded "
            f"{a['peak_thrust']:.2f} {a.get('unit', 'N')}, outside [{a['range'][0]:g}, "
            f"{a['range'][1]:g}] {a.get('unit', 'N')} for {100 * a['fraction_outside']:.1f} % "
            f"of the run" for (c, name), a in worst.items()]


def _study(scenario: Setup, args: argparse.Namespace, seed: int, out: Path
           ) -> dict[str, Any]:
    from ioext_pin.outputs import strict_json_dumps
    from ioext_pin.studies import figures as presentation
    from ioext_pin.studies import paper as studies

    if scenario.wall is None:
        from ioext_pin.studies.montecarlo import make_executor

        executor = make_executor(args.jobs, args.scheduler)
        try:
            report = studies.robustness_report(
                scenario, args.mc or 20, seed, out,
                mass_bound=scenario.mass_mismatch or 0.1,
                inertia_bound=scenario.inertia_mismatch or 0.3, draw=args.draw,
                executor=executor, progress=True)
        finally:
            close = getattr(executor, "close", None)
            if close is not None:
                close()
        lines = presentation.robustness_lines(report)
    else:
        from ioext_pin.studies.montecarlo import make_executor

        executor = make_executor(args.jobs, args.scheduler)
        try:
            report = studies.contact_study(scenario, out, seed=seed,
                                           force_task=studies.force_task_scenario(scenario),
                                           seeds=args.mc or 20, executor=executor,
                                           progress=True)
        finally:
            close = getattr(executor, "close", None)
            if close is not None:
                close()
        lines = presentation.contact_lines(report)
    if args.json:
        print(strict_json_dumps(report, indent=1))
    else:
        print("\n".join(lines))
    return report


def _refuse_too_large(scenario: Setup, args: argparse.Namespace) -> None:
    """Refuse up front, with the estimate, a request that cannot fit this machine."""
    from ioext_pin.limits import estimate_memory, refuse_if_too_large, worker_count

    steps = scenario.steps + 1
    runs = (args.mc or 1) * len(scenario.controllers)
    if args.study and scenario.wall is None:
        runs = (args.mc or 20) * 4 * 2
    if args.mc is None and not args.study:
        nbytes = estimate_memory((steps, _VALUES_PER_STEP))
    else:   # every digest (decimated errors) is kept, plus one full-rate run per worker
        nbytes = (estimate_memory((runs, steps // 10 + 1, 8))
                  + worker_count(args.jobs, runs) * estimate_memory((steps, _VALUES_PER_STEP)))
    parallel = 1 if args.scheduler else worker_count(args.jobs, runs)
    seconds = runs * steps * _SECONDS_PER_STEP / parallel
    what = "simulate" + (f" --mc {args.mc}" if args.mc else "") + f" ({runs} runs of {steps} steps)"
    refuse_if_too_large(what, nbytes, None if args.scheduler else seconds,
                        hint="lower --mc or duration, or use --scheduler")


def _interrupted(scenario: Setup, payload: dict[str, Any], out: Path | None,
                 finished: int, total: int) -> int:
    """Ctrl-C during a Monte-Carlo study: the finished runs (archived in ``out/runs``) are
    listed in ``out/summary.json`` marked partial; exit 130."""
    from ioext_pin.outputs import write_json

    payload |= {"partial": True, "interrupted": True, "runs_finished": finished,
                "runs_requested": total}
    if out is not None:
        write_json(out / "summary.json", payload)
    where = f"; {finished} finished runs in {out / 'summary.json'} (partial)" if out else ""
    print(f"ioext: interrupted after {finished} of {total} runs{where}", file=sys.stderr)
    return EXIT_INTERRUPTED


def _run_manipulator(scenario: Scenario, args: argparse.Namespace) -> int:
    """An aerial manipulator's run (:mod:`ioext_pin.sim.manipulator`): NPZ, the run figure and
    the arm's figure (``<stem>_arm.png``), ``summary.json``."""
    import numpy as np
    from tqdm import tqdm

    from ioext_pin.errors import ConfigError
    from ioext_pin.limits import estimate_memory, refuse_if_too_large
    from ioext_pin.outputs import (
        atomic_target,
        output_dir,
        safe_name,
        strict_json_dumps,
        write_json,
    )
    from ioext_pin.platforms.manipulator import load_manipulator
    from ioext_pin.sim.arm_hold import hold_scenario
    from ioext_pin.sim.arm_metrics import arm_metrics
    from ioext_pin.sim.manipulator import ArmSimulation
    from ioext_pin.studies.figures import plot_arm_run, plot_run

    if scenario.arm_wall.force > 0.0:
        return _run_arm_wall(scenario, args)
    for given, flag in ((args.mc, "--mc"), (args.study, "--study"), (args.ulog, "--ulog")):
        if given:
            raise ConfigError(f"{flag}: not for an aerial manipulator (one noise-free run)")
    seed = scenario.seed if args.seed is None else args.seed
    manip = load_manipulator(scenario.platform_path)
    reach = None
    if scenario.arm.reach_fraction:                # scenario (a): the amplitude the arm absorbs
        scenario, reach = hold_scenario(scenario, manip, manip.auxiliary_outputs)
    simulation = ArmSimulation(scenario)           # bad settings refused before any file
    steps = scenario.steps + 1
    refuse_if_too_large(f"simulate ({steps} steps of an aerial manipulator)",
                        estimate_memory((steps, _ARM_VALUES_PER_STEP)),
                        steps * scenario.substeps * _ARM_SECONDS_PER_STEP[scenario.backend],
                        hint="lower duration or raise dt")
    out = output_dir(args.out, NAME, scenario.name, force=args.force)
    with tqdm(total=scenario.duration, desc=f"{scenario.name} (arm)", unit="s", file=sys.stderr,
              disable=args.json or not progress_enabled(),
              bar_format="{l_bar}{bar}| {n:.1f}/{total:g} s") as bar:
        result = simulation.run(seed=seed, progress=lambda t: bar.update(t - bar.n))
    stem = f"{safe_name(scenario.name)}_{safe_name('quad-io')}"
    files = []
    for suffix, write in ((".npz", partial(result.save, compress=args.compress)),
                          (".png", partial(plot_run, result)),
                          ("_arm.png", partial(plot_arm_run, result))):
        with atomic_target(out / f"{stem}{suffix}") as tmp:
            write(tmp)
        files.append(out / f"{stem}{suffix}")
    metrics = arm_metrics(result, manip)
    run_record: dict[str, Any] = result.summary() | {"seed": seed, "arm": metrics}
    if reach is not None:
        run_record["reach"] = reach.to_dict()
    errors = result.error_stats()
    payload = {"scenario": scenario.name, "seed": seed, "config": result.config,
               "runs": [run_record], "out": str(out)}
    write_json(out / "summary.json", payload)
    files.append(out / "summary.json")
    if args.json:
        print(strict_json_dumps(payload, indent=1))
    else:
        print(f"{scenario.name}: aerial manipulator {scenario.platform_path.name}, "
              f"{scenario.duration:g} s at {1.0 / scenario.dt:g} Hz, backend "
              f"{scenario.backend}, noise off\n")
        print(f"{'output':<8} {'mean |e|':>10} {'max |e| last 2 s':>17}")
        tail = result.t >= result.t_end - 2.0
        for i, n in enumerate(result.output_names):
            late = float(np.abs(result.errors[tail, i]).max()) if tail.any() else float("nan")
            print(f"{n:<8} {errors[n]['mean'] or 0.0:10.3g} {late:17.3g}")
        if reach is not None:
            print(f"\nend effector held along {', '.join(reach.held)}: Lissajous amplitude "
                  f"{reach.amplitude:.4g} m = {reach.fraction:g} x {reach.amplitude_max:.4g} m "
                  f"(larger: {reach.limit})")
        ee, vel = metrics["ee_position_error"], metrics["base_velocity_error"]
        for label, entry, unit in (("end-effector position error", ee, "m"),
                                   ("base velocity error", vel, "m/s")):
            if entry["max"] is not None:
                after = entry["max_after_settle"]
                print(f"{label}: max {entry['max']:.3g} {unit}"
                      + ("" if after is None else f", after 8 s {after:.3g} {unit}"))
        print("joint margins (rad to the nearest limit): " + ", ".join(
            f"{k} {v:.3g}" for k, v in metrics["joint_margins"].items() if v is not None))
        for k, v in metrics["joint_torques"].items():
            print(f"{k}: peak {v['peak']:.3g} N m of {v['effort']:g} "
                  f"({100 * v['fraction_outside']:.3g} % of the run beyond)")
        print(f"status: {result.status}\n\nwrote {len(files)} files to {out}")
    joints = {"controller": "quad-io", "actuators": result.config["joint_torques"]}
    for line in _actuator_warnings([run_record, joints]):
        print(line, file=sys.stderr)
    if result.status != "completed":
        print(f"ioext: run quad-io (seed {seed}) {result.status}", file=sys.stderr)
        return EXIT_NEGATIVE
    return 0


def _run_arm_wall(scenario: Scenario, args: argparse.Namespace) -> int:
    """Scenario (b) of an aerial manipulator (:mod:`ioext_pin.sim.arm_wall`): each controller
    once (``<scenario>_<controller>.npz``, the run and arm figures, ``summary.json``), or with
    ``--study`` the seeded comparison (:mod:`ioext_pin.studies.arm_wall`, ``--mc N`` seeds from
    ``--seed``, default 3); exit 1 when a run that is not the baseline failed (``--strict``:
    any), 0 after a study."""
    from functools import partial

    from tqdm import tqdm

    from ioext_pin.errors import ConfigError
    from ioext_pin.limits import estimate_memory, refuse_if_too_large
    from ioext_pin.outputs import (
        atomic_target,
        output_dir,
        safe_name,
        strict_json_dumps,
        write_json,
    )
    from ioext_pin.platforms.manipulator import load_manipulator
    from ioext_pin.sim.arm_metrics import arm_metrics
    from ioext_pin.sim.arm_wall import ArmWallSimulation, contact_metrics
    from ioext_pin.sim.status import failed
    from ioext_pin.studies.arm_wall import CASES, wall_study
    from ioext_pin.studies.figures import plot_arm_run, plot_run

    if args.ulog:
        raise ConfigError("--ulog: not for an aerial manipulator")
    if args.mc is not None and not args.study:
        raise ConfigError("--mc: the wall scenario's seeds are a --study (--study --mc N)")
    seed = scenario.seed if args.seed is None else args.seed
    controllers = scenario.controllers
    sims = {c: ArmWallSimulation(scenario, c) for c in controllers}   # bad settings refused
    seeds = list(range(seed, seed + (args.mc or 3))) if args.study else [seed]
    runs = len(controllers) * (len(seeds) * (len(CASES) - 1) + 1 if args.study else 1)
    steps = scenario.steps + 1
    refuse_if_too_large(f"simulate ({runs} runs of {steps} steps of an aerial manipulator)",
                        estimate_memory((steps, _VALUES_PER_STEP)),
                        runs * steps * scenario.substeps * 4 * _ARM_SECONDS_PER_STEP["pinocchio"],
                        hint="lower duration or --mc")
    out = output_dir(args.out, NAME, scenario.name, force=args.force)
    if args.study:
        with tqdm(total=runs, desc=f"{scenario.name} study", unit="run", file=sys.stderr,
                  disable=args.json or not progress_enabled()) as bar:
            def done(label: str) -> None:
                bar.set_postfix_str(label)
                bar.update(1)

            payload = wall_study(scenario, seeds, out, compress=args.compress, progress=done)
        if args.json:
            print(strict_json_dumps(payload, indent=1))
        else:
            for key, row in payload["summary"].items():
                error = row["force_error_mean"]
                print(f"{key:<24} completed {row['completed']}/{row['runs']}, contact lost in "
                      f"{row['contact_lost_runs']}, mean |F_n - F| "
                      f"{'-' if error is None else f'{error:.3g} N'}")
            print(f"\nwrote the study (seeds {seeds[0]}..{seeds[-1]}) to {out}")
        return 0
    task, manip = scenario.arm_wall, load_manipulator(scenario.platform_path)
    records: list[dict[str, Any]] = []
    for controller, sim in sims.items():
        with tqdm(total=scenario.duration, desc=f"{scenario.name} ({controller})", unit="s",
                  file=sys.stderr, disable=args.json or not progress_enabled(),
                  bar_format="{l_bar}{bar}| {n:.1f}/{total:g} s") as bar:
            result = sim.run(seed=seed, progress=lambda t: bar.update(t - bar.n))
        stem = f"{safe_name(scenario.name)}_{safe_name(controller)}"
        for suffix, write in ((".npz", partial(result.save, compress=args.compress)),
                              (".png", partial(plot_run, result)),
                              ("_arm.png", partial(plot_arm_run, result))):
            with atomic_target(out / f"{stem}{suffix}") as tmp:
                write(tmp)
        records.append(result.summary() | {"controller": controller, "seed": seed,
                                           "arm": arm_metrics(result, manip),
                                           "contact": contact_metrics(
                                               result, task.force,
                                               task.approach_start + task.approach_duration)})
    payload = {"scenario": scenario.name, "seed": seed, "runs": records, "out": str(out)}
    write_json(out / "summary.json", payload)
    if args.json:
        print(strict_json_dumps(payload, indent=1))
    else:
        for r in records:
            c = r["contact"]
            error = c["force_error_mean"]
            print(f"{r['controller']:<8} {r['status']}\n         contact losses "
                  f"{c['contact_losses']}, mean |F_n - {task.force:g} N| "
                  f"{'-' if error is None else f'{error:.3g} N'} (hold window)")
        print(f"\nwrote {3 * len(records) + 1} files to {out}")
    bad = [r for r in records if failed(r["status"])
           and (args.strict or r["controller"] != scenario.baseline)]
    for r in records:
        if failed(r["status"]):
            print(f"ioext: run {r['controller']} (seed {seed}) {r['status']}"
                  + ("" if r in bad else " (the scenario's baseline: expected, not counted "
                     "without --strict)"), file=sys.stderr)
    return EXIT_NEGATIVE if bad else 0


def run(args: argparse.Namespace) -> int:
    from ioext_pin.errors import ConfigError
    from ioext_pin.outputs import (
        atomic_target,
        output_dir,
        prepare_output_dir,
        safe_name,
        strict_json_dumps,
        write_json,
    )
    from ioext_pin.studies.setup import load_scenario, resolve

    if args.scenario is None:
        raise ConfigError("simulate needs a scenario: scenario1, scenario2 or a scenario file "
                          "(--keys lists the settable keys)")
    if args.out is not None:
        prepare_output_dir(args.out, force=args.force, create=False)
    import json

    overrides = list(args.overrides)
    if args.platform is not None:                 # as --set platform=..., after the file's
        overrides.append(f"platform={json.dumps(args.platform)}")
    scenario = load_scenario(args.scenario, overrides)
    if args.plant is not None:
        from ioext_pin.platforms.model import platform_path

        plant = platform_path(args.plant)
        if not plant.is_file():
            raise ConfigError(f"plant file not found: {args.plant}")
        scenario = scenario.replace(plant=str(plant))
    if args.internal is not None:
        from ioext_pin.sim.internal import internal_spec_from

        scenario = scenario.replace(internal=internal_spec_from(args.internal))
    from ioext_pin.errors import PlatformError

    try:
        setup = resolve(scenario)                  # every file read once, from here on
    except PlatformError:                          # an aerial manipulator is not a Platform
        from ioext_pin.platforms.manipulator import is_manipulator

        if not is_manipulator(scenario.platform_path):
            raise
        return _run_manipulator(scenario, args)
    seed = setup.seed if args.seed is None else args.seed
    _refuse_too_large(setup, args)
    if args.ulog and args.mc is not None and not args.study:
        raise ConfigError("--ulog writes each run beside its NPZ: not with --mc")
    # before the runs: --mc archives into it
    out = output_dir(args.out, NAME, setup.name, force=args.force)
    if args.study:
        _study(setup, args, seed, out)
        return 0
    files: list[Path] = []
    from ioext_pin.sim.model import platform_record

    payload: dict[str, Any] = {
        "scenario": setup.name, "seed": seed, "config": setup.to_dict(),
        "model_platform": platform_record(setup.platform),
        "plant_platform": platform_record(setup.plant), "out": str(out)}
    if args.mc is None:
        if args.scheduler or args.jobs:
            from ioext_pin.terminal import note

            note("ioext: note: --jobs/--scheduler only apply to --mc and --study")
        from ioext_pin.sim.run_figure import RunFigureStream
        from ioext_pin.sim.simulation import simulate
        from ioext_pin.studies.figures import plot_run

        results = {}
        for controller in setup.controllers:
            stem = f"{safe_name(setup.name)}_{safe_name(controller)}"
            figure = RunFigureStream()                          # the figure's columns too
            with atomic_target(out / f"{stem}.npz") as tmp:     # streamed while it runs
                result = results[controller] = simulate(
                    setup, controller=controller, seed=seed,
                    run_file=None if args.compress else tmp, figure=figure)
                if args.compress:
                    result.save(tmp, compress=True)
            with atomic_target(out / f"{stem}.png") as tmp:
                plot_run(result, tmp, streamed=figure)
            files += [out / f"{stem}.npz", out / f"{stem}.png"]
            if args.ulog:
                from ioext_pin.flightlog.simulated import write_run_ulog

                px4 = setup.internal.px4 if setup.internal is not None else None
                files.append(write_run_ulog(result, setup.platform,
                                            out / f"{stem}.ulg", args.ulog,
                                            None if px4 is None else dict(px4.values)))
        runs = [result.summary() | {"seed": seed} for result in results.values()]
    else:
        from ioext_pin.studies.montecarlo import StudyInterrupted, make_executor, run_study
        from ioext_pin.studies.paper import monte_carlo_specs, write_run_index

        executor = make_executor(args.jobs, args.scheduler)
        try:
            specs = monte_carlo_specs(setup, args.mc, seed, archive=out)
            digests = run_study(specs, executor, progress=True, desc=f"{setup.name} runs")
        except StudyInterrupted as stop:
            done = [d for d in stop.finished if d is not None]
            payload["runs"] = [d.summary | {"seed": d.seed, **d.mismatch} for d in done]
            return _interrupted(setup, payload, out, len(done), len(stop.finished))
        finally:
            close = getattr(executor, "close", None)
            if close is not None:
                close()
        runs = [d.summary | {"seed": d.seed, **d.mismatch} for d in digests]
        files.append(write_run_index(out, specs, digests))
    payload["runs"] = runs
    write_json(out / "summary.json", payload)
    files.append(out / "summary.json")
    if args.json:
        print(strict_json_dumps(payload, indent=1))
    else:
        print("\n".join(_summary_lines(setup, runs, args.mc, files)))
    for line in _actuator_warnings(runs):
        print(line, file=sys.stderr)
    failed = [r for r in runs if r["status"] != "completed"]
    for r in failed[:3]:
        expected = (" (the scenario's baseline: expected, not counted without --strict)"
                    if r["controller"] == setup.baseline and not args.strict else "")
        print(f"ioext: run {r['controller']} (seed {r['seed']}) {r['status']}{expected}",
              file=sys.stderr)
    if len(failed) > 3:
        print(f"ioext: ... {len(failed) - 3} more runs did not complete", file=sys.stderr)
    counted = [r for r in failed if args.strict or r["controller"] != setup.baseline]
    return EXIT_NEGATIVE if counted else 0

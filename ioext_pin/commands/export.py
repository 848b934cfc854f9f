"""``ioext export [PLATFORM] [--aux KIND] [--out DIR] [--gains FILE] [--integral]
[--max-condition C] [--duration S] [--bench-calls N] [--samples N] [--seed S] [--verify]
[--target c|px4] [--outer-loop exact|certified] [--pole P] [--rate HZ] [--hover-thrust H]
[--ulog FILE] [--motor-time-constant S] [--json]``.

Writes into ``DIR`` (default: a fresh folder ``$IOEXT_RUNS_DIR/export-<platform>-<UTC time>``,
:func:`ioext_pin.outputs.output_dir`) a standalone C99 library of the platform's
complete outer loop (:mod:`ioext_pin.export.library`): sources, ``ioext.h``, ``Makefile``,
``CMakeLists.txt``, the test program and its reference vectors (the in-process law over a
Scenario 1 run of ``--duration`` s, default the whole 40 s), a bench program, an example, a
README with the measured cost. With a C compiler it also runs ``make test`` (exit 1 if it fails).

The platform is checked first (:func:`theorem_refusal`: :func:`ioext_pin.engine.theorem.check`
with ``--samples``, ``--seed``, Γ and the internal A at the hover trim exactly first, then the
proof of Condition 2 over the envelope): when Theorem 1 is violated the export is refused with the
verdict (``singular at the hover trim`` with the state, or the proof's counterexample), exit 1;
an undecided proof exports with a note.

An aerial manipulator (a platform file with ``[[joints]]``) exports the same way: its state
vector holds the base's states, then each actuated joint's position and velocity
(``IOEXT_X_Q_<ALIAS>``, ``IOEXT_X_DQ_<ALIAS>``; the alias defaults to the URDF joint name made an
identifier), then ``f3, df3``; ``u2`` are the joints' commands. Its reference vectors and
``--verify`` fly its own noise-free simulation (:mod:`ioext_pin.export.arm`: Scenario 1 only,
``--duration`` default 4 s); ``--internal`` and integral action are refused.

``--internal FILE`` (an identified ``ioext-internal-controller/1`` model) builds the reference
assignment for that internal controller (:func:`ioext_pin.sim.internal.assignment_for`).

``--target px4`` adds the PX4 offboard adapter (:mod:`ioext_pin.export.px4_target`:
``ioext_px4.h``, PX4's estimates in, ``trajectory_setpoint`` out; its test on a simulated PX4
flight runs in ``make test``), with the thrust scale ``m g / MPC_THR_HOVER`` (``--hover-thrust``,
``--ulog``, else the airframe's own hover thrust) and ``--motor-time-constant``. Its outer loop
(``--outer-loop``): ``exact`` (the default; ``certified`` with ``--internal``) generates the
exact loop over PX4's controller (:mod:`ioext_pin.export.px4_exact_target`: PX4's parameters
from ``--ulog``, else v1.15.2's defaults with that hover thrust; ``--pole``, ``--rate`` default
to the scenario's ``[px4_outer]`` ``pole``, ``rate_hz``), tested on flights of that loop over
the simulated PX4; ``certified`` wraps the library's certified-class law.

``--verify`` compares the library in ``DIR`` (exported first when ``DIR`` has none) with the
in-process law built from the same options (:mod:`ioext_pin.export.verify`): open loop over
Scenario 1 and Scenario 2 replays (outputs and integral state, tolerance 1e-12 relative) and in
closed loop on the nominal model (states, 1e-9), and reports the largest deviations; exit 1 when
a status differs, a deviation exceeds its tolerance or a closed-loop run did not fly the
scenario (diverged, stopped by a limit, singular: the status is printed; an infeasible run is
noted), 2 when ``DIR`` was exported with other settings.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from ioext_pin.commands._args import (
    add_aux_argument,
    add_output_arguments,
    add_platform_argument,
    non_negative_int,
    positive_float,
    positive_int,
)
from ioext_pin.errors import EXIT_NEGATIVE, ConfigError
from ioext_pin.limits import PROOF_SECONDS

NAME = "export"
HELP = "export the outer loop as a standalone C99 library (with its test, bench and README)"



def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_platform_argument(parser)
    add_aux_argument(parser)
    add_output_arguments(parser)
    parser.add_argument("--gains", default=None, metavar="FILE",
                        help="tracking gains TOML: [gains] OUTPUT = [L0, L1, ...], "
                             "[integral] OUTPUT = LI (default: the paper's gains)")
    parser.add_argument("--internal", default=None, metavar="FILE",
                        help="the internal controller's identified model (ioext identify's "
                             "internal_controller.toml): the reference assignment inverts it "
                             "instead of the platform's certified controller")
    parser.add_argument("--integral", action="store_true",
                        help="integral action on every output (default integral gains)")
    parser.add_argument("--max-condition", type=positive_float, default=None, metavar="C",
                        help="largest accepted 1-norm condition number of Gamma in one step of the "
                             "library (a runtime guard; default 1e8)")
    parser.add_argument("--duration", type=positive_float, default=None, metavar="S",
                        help="length of the Scenario 1 run of the reference vectors (s; default "
                             "the scenario's 40 s); also shortens --verify's replays")
    parser.add_argument("--bench-calls", type=non_negative_int, default=None, metavar="N",
                        help="calls of the cost measurement for the README (default 100000; "
                             "0 skips it)")
    parser.add_argument("--samples", type=positive_int, default=2000,
                        help="envelope samples of the Theorem 1 check (default 2000)")
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="seed of the check's samples (default 0)")
    parser.add_argument("--verify", action="store_true",
                        help="compare the library in DIR with the in-process law over "
                             "Scenario 1 and 2 (exports first if DIR has no library)")
    parser.add_argument("--target", choices=("c", "px4"), default="c",
                        help="c: the library alone (default); px4: also the PX4 offboard "
                             "adapter (ioext_px4.h: PX4's estimates in, trajectory_setpoint out)")
    parser.add_argument("--outer-loop", choices=("exact", "certified"), default=None,
                        help="--target px4: exact = the outer loop over PX4's own controller "
                             "(default), certified = the library's certified-class law (the "
                             "default with --internal)")
    parser.add_argument("--pole", type=positive_float, default=None, metavar="P",
                        help="--outer-loop exact: tracking poles at -P (1/s; default the "
                             "scenario's [px4_outer] pole)")
    parser.add_argument("--rate", type=positive_float, default=None, metavar="HZ",
                        help="--outer-loop exact: the loop's rate (Hz, a whole number of "
                             "simulator steps per period; default the scenario's [px4_outer] "
                             "rate_hz)")
    parser.add_argument("--hover-thrust", type=positive_float, default=None, metavar="H",
                        help="--target px4: PX4's MPC_THR_HOVER of the vehicle, for the thrust "
                             "scale m g / H (default: from --ulog, else the airframe's own)")
    parser.add_argument("--ulog", default=None, metavar="FILE",
                        help="--target px4: read MPC_THR_HOVER from this ULog's parameters")
    parser.add_argument("--motor-time-constant", type=positive_float, default=0.02, metavar="S",
                        help="--target px4: the rotors' thrust response (s, default 0.02)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _matches(directory: Path, digest: str) -> bool:
    """Whether ``directory`` holds an export of the law with this digest (ConfigError when it
    holds another one)."""
    from ioext_pin.errors import ConfigError

    layout = directory / "layout.json"
    if not layout.is_file():
        return False
    try:
        found = json.loads(layout.read_text()).get("function_digest")
    except ValueError:
        found = None
    if found != digest:
        raise ConfigError(f"{directory} holds a library exported with other settings (platform, "
                          "gains, integral action or threshold): re-export it without --verify "
                          "or pass the same options")
    return True


def _summary_text(summary: dict[str, Any]) -> str:
    """The terminal summary (strings of the platform file escaped: :func:`printable`)."""
    from ioext_pin.escape import printable

    lines = [f"exported {printable(summary['layout']['problem'])} to "
             f"{printable(summary['directory'])}/ "
             f"({len(summary['files'])} files, {summary['records']} reference records, "
             f"{summary['error_records']} of them error probes)"]
    ops = summary["operations"]
    lines.append(f"generated function: {ops['instructions']} instructions, {ops['flops']} flops")
    lines.append(summary["test"] or "make test: not run (no C compiler or make)")
    if summary.get("outer_loop") == "exact":
        loop = summary["exact_loop"]
        lines.append(f"PX4 adapter, exact outer loop over PX4 ({loop['rate_hz']:g} Hz, poles "
                     f"-{loop['pole']:g}, {loop['n_mirror']}-state mirror, {loop['instructions']} "
                     f"instructions per tick): {summary['px4_records']} records of "
                     f"{printable(summary['px4_source'])}; the replay reproduces the flights' "
                     f"loop to {summary['flight_deviation']:.2g}; PX4's limits inactive at "
                     f"{100 * summary['limits_inactive_share']:.1f} % of the steps")
    elif "px4_records" in summary:
        lines.append(f"PX4 adapter: {summary['px4_records']} records of a simulated PX4 flight "
                     f"({printable(summary['px4_source'])}); thrust scale "
                     f"{summary['thrust_scale']:.6g} N (MPC_THR_HOVER "
                     f"{summary['hover_thrust']:.6g}), motor-model f3 within "
                     f"{summary['f3_error_newton']:.3g} N of the simulated motor")
    cost = summary.get("cost")
    if cost:
        b = cost["bench"]
        lines.append(f"cost per ioext_step: median {b['median_ns'] / 1000:.3f} us, p99 "
                     f"{b['p99_ns'] / 1000:.3f} us over {b['calls']} calls")
    return "\n".join(lines)


#: CPU seconds per matrix the export's proof of Condition 2 may take before it is "undecided":
#: ``ioext check``'s default budget (:data:`ioext_pin.limits.PROOF_SECONDS`), so that both quote
#: the same proof (and the export reads check's from the proof cache)
EXPORT_PROOF_SECONDS = PROOF_SECONDS


def theorem_refusal(problem: Any, *, samples: int, seed: int
                    ) -> tuple[str, dict[str, Any]] | None:
    """Why Theorem 1 does not hold for ``problem`` -- ``(verdict line, JSON fields)`` -- or None
    when the export may go ahead. The one place the export asks:
    :func:`ioext_pin.engine.theorem.check` over the platform's default envelope with the proof
    of Condition 2 (:data:`EXPORT_PROOF_SECONDS` per matrix), which evaluates Γ and the internal
    A exactly at the hover trim first (the criterion of :mod:`ioext_pin.engine.hover_trim`,
    shared with ``verify``). ``violated`` (a sample, an operating point or the proof's
    counterexample) refuses; ``undecided`` (the proof's budget ran out) exports and says so on
    standard error: the library's runtime guard (``--max-condition``) is then what stands between
    a near-singular Γ and the rotors."""
    from ioext_pin.engine.proof import ProofBudget
    from ioext_pin.engine.theorem import check
    from ioext_pin.escape import printable

    report = check(problem, samples=samples, seed=seed, prove=True,
                   budget=ProofBudget(seconds=EXPORT_PROOF_SECONDS))
    if getattr(report, "status", "violated") == "undecided":
        from ioext_pin.terminal import note

        note(f"ioext: note: {printable(problem.description)}: Condition 2 not proven over the "
             f"envelope within {EXPORT_PROOF_SECONDS:g} CPU s ({printable(report.verdict_line())}"
             "); exported on the sampled check and the operating points")
        return None
    if not report.holds:
        return report.verdict_line(), {"check": report.to_dict()}
    return None


def _px4_target(args: argparse.Namespace, law: Any) -> Any:
    """The PX4 adapter's settings of ``--target px4`` (None for ``--target c``); ConfigError
    (exit 2) for PX4 options without it or a platform the adapter cannot carry."""
    from ioext_pin.errors import ConfigError

    if args.target != "px4":
        given = [f for f, v in (("--hover-thrust", args.hover_thrust), ("--ulog", args.ulog),
                                ("--outer-loop", args.outer_loop), ("--pole", args.pole),
                                ("--rate", args.rate)) if v is not None]
        if given:
            raise ConfigError(f"{' and '.join(given)} need{'s' if len(given) == 1 else ''} "
                              "--target px4")
        return None
    outer = args.outer_loop or ("certified" if args.internal is not None else "exact")
    if outer == "exact" and args.internal is not None:
        raise ConfigError("--outer-loop exact flies PX4's own controller: --internal (an "
                          "identified certified-class model) goes with --outer-loop certified")
    if outer == "certified" and (args.pole is not None or args.rate is not None):
        raise ConfigError("--pole and --rate are the exact loop's: --outer-loop exact")
    from ioext_pin.export.px4_adapter import AdapterLayout, platform_of
    from ioext_pin.export.px4_target import Px4Target
    from ioext_pin.export.px4_vectors import thrust_per_command
    from ioext_pin.px4.loop import Airframe

    AdapterLayout.of(law)
    platform = platform_of(law)
    if args.hover_thrust is not None:
        hover, source = args.hover_thrust, "--hover-thrust"
    elif args.ulog is not None:
        from ioext_pin.flightlog.px4_log import px4_parameters_from_ulog

        hover = px4_parameters_from_ulog(args.ulog).parameters.get("MPC_THR_HOVER")
        source = f"from {args.ulog}"
    else:
        hover = float(platform.mass * platform.gravity
                      / thrust_per_command(Airframe.from_platform(platform)))
        source = "the airframe's: m g over the rotors' thrust at full command"
    if not 0.0 < hover < 1.0:
        raise ConfigError(f"MPC_THR_HOVER must be in (0, 1), got {hover:g} ({source})")
    if outer == "certified":
        return Px4Target.of(law, hover, args.motor_time_constant, source)
    tau = repr(float(args.motor_time_constant))
    from ioext_pin.escape import toml_string

    parameters = (toml_string(os.path.abspath(args.ulog)) if args.ulog is not None
                  else f"{{MPC_THR_HOVER={hover!r}, MPC_USE_HTE=0}}")
    internal = f'internal={{kind="px4", parameters={parameters}, motor_time_constant={tau}}}'
    return Px4Target.of(law, hover, args.motor_time_constant, source, outer_loop="exact",
                        internal=(internal,), pole=args.pole, rate=args.rate)


def run(args: argparse.Namespace) -> int:
    from ioext_pin.errors import SimulationError
    from ioext_pin.escape import printable
    from ioext_pin.export.gains import export_gains
    from ioext_pin.export.library import DEFAULT_BENCH_CALLS, export_library, function_digest
    from ioext_pin.export.outer_loop import DEFAULT_MAX_CONDITION, outer_loop
    from ioext_pin.outputs import output_dir, prepare_output_dir, strict_json_dumps
    from ioext_pin.platforms.manipulator_problem import ManipulatorProblem, load_any_problem

    reuse = args.verify and args.out is not None and (Path(args.out) / "layout.json").is_file()
    if args.out is not None and not reuse:   # --verify of an existing export re-uses it when
        prepare_output_dir(args.out, force=args.force, create=False)   # its digest matches
    problem = load_any_problem(args.platform, aux=args.aux)
    arm = isinstance(problem, ManipulatorProblem)
    if arm and (args.internal is not None or args.integral):
        raise ConfigError(f"{'--internal' if args.internal is not None else '--integral'}: not "
                          "for an aerial manipulator (its simulation, which makes the reference "
                          "vectors and the closed-loop check, models neither)")
    refusal = theorem_refusal(problem, samples=args.samples, seed=args.seed)
    if refusal is not None:
        if args.json:
            print(strict_json_dumps({"exported": False, **refusal[1]}))
        print(f"ioext: error: {printable(problem.description)}: refusing to export, Theorem 1 "
              f"does not hold: {printable(refusal[0])}", file=sys.stderr)
        return EXIT_NEGATIVE
    gains = export_gains(problem, args.gains, args.integral)
    internal = None
    assignment = None
    if arm and gains.integral_indices:
        raise ConfigError(f"{args.gains}: [integral] is not for an aerial manipulator (its "
                          "simulation models no integral action)")
    if args.internal is not None:
        from ioext_pin.sim.internal import (
            assignment_for,
            internal_controller_function,
            internal_spec_from,
        )
        from ioext_pin.sim.model import Model

        internal = internal_spec_from(args.internal)
        model = Model.from_platform(problem.platform)
        assignment = assignment_for(model, internal_controller_function(model, internal))
    law = outer_loop(problem, gains, args.max_condition or DEFAULT_MAX_CONDITION, assignment)
    px4 = _px4_target(args, law)
    label = args.platform or "the bundled urdf/quad_io.toml"
    if reuse and _matches(Path(args.out), function_digest(law)):
        out = Path(args.out)                  # --verify of this very export: re-used as it is
    else:
        stem = (problem.manipulator.platform_file if isinstance(problem, ManipulatorProblem)
                else problem.platform.platform_file).stem
        out = output_dir(args.out, NAME, stem, force=args.force)
    result: dict[str, Any] = {"exported": False, "directory": str(out)}
    if not reuse:
        try:
            result = {"exported": True, **export_library(
                law, out, label, duration=args.duration,
                bench_calls=DEFAULT_BENCH_CALLS if args.bench_calls is None else args.bench_calls,
                px4=px4)}
        except SimulationError as exc:       # the library's own test (or the run) failed
            print(f"ioext: error: {printable(exc)}", file=sys.stderr)
            return EXIT_NEGATIVE
        if not args.json:
            print(_summary_text(result))
    passed = True
    if args.verify:
        from ioext_pin.export.verify import (
            DEFAULT_SCENARIOS,
            verify_closed_loop,
            verify_library,
        )

        scenarios = ("scenario1",) if arm else DEFAULT_SCENARIOS   # an arm: no wall contact
        deviations = (verify_library(law, str(out), scenarios, duration=args.duration)
                      + verify_closed_loop(law, str(out), scenarios, duration=args.duration,
                                           internal=internal))
        result["verify"] = [d.to_dict() for d in deviations]
        passed = all(d.passed for d in deviations)
        if not args.json:
            for d in deviations:
                what = "outputs" if d.kind == "open loop" else "states"
                extra = ("" if d.tracking_error is None
                         else f"; tracking error over the last 10 % {d.tracking_error:.3g}")
                print(f"verify {d.kind} {d.scenario}: {d.steps} steps ({d.error_steps} errors), "
                      f"status mismatches {d.status_mismatches}, largest deviation of the "
                      f"{what} {d.max_abs:.3g} absolute / {d.max_rel:.3g} relative (tolerance "
                      f"{d.tol:g}){extra} -> {d.verdict}")
        result["verify_passed"] = passed
    if args.json:
        print(strict_json_dumps(result, indent=2))
    if not passed:
        flights = [d for d in deviations if d.verdict.startswith("FAILED: the closed loop")]
        for d in flights:
            print(f"ioext: verify: closed loop {d.scenario.split(',')[0]} {d.run_status}",
                  file=sys.stderr)
        if len(flights) < len([d for d in deviations if not d.passed]):
            print("ioext: error: the exported library deviates from the in-process law",
                  file=sys.stderr)
        return EXIT_NEGATIVE
    return 0

"""``ioext verify [PLATFORM] [--plant FILE] [--json] [--out DIR] [--quick]``: linear verification.

``ioext verify [PLATFORM] [--plant FILE] --tolerance [--duration S] [--json] [--out DIR]``
instead finds how much motor lag and command delay the I/O-extended loop tolerates at hover
(:mod:`ioext_pin.linear.tolerance`: bisection on the linearized loop, each boundary flown on
both sides); writes ``tolerance.json``, ``tolerance.npz`` and ``tolerance.png``; exit 1 when a
boundary is not confirmed by simulation.

``ioext verify [PLATFORM] --internal-mismatch mass=DM,inertia=DJ,gains=DG [--duration S]
[--json]`` instead evaluates one flying internal controller that differs from the model's
(:mod:`ioext_pin.linear.internal_knowledge`); exit 1 when the loop is unstable or a run fails.

Prints the designed error poles, the poles of the exact linearization of the simulator's closed
loop (hover and Scenario-1 points), the match error, the finite-difference cross-check, the
unobservable modes, the mass-mismatch stability boundary, the steady-state error predicted vs
simulated, and the tip-velocity zeros of Quad and Quad-IO. ``PLATFORM`` is the controllers'
model (default: the bundled nominal Quad-IO); ``--plant FILE`` the true plant (default: the same
platform, the exact-model check).

Files written into ``DIR`` (default ``./verify-output``), names stable for the report:
``verify.json`` (the ``--json`` object), ``verify.npz`` (pole arrays: ``<loop>_dm``,
``<loop>_mass_poles``, ``<loop>_norms``, ``<loop>_inertia_poles``, ``<loop>_designed``) and
the figures of :data:`ioext_pin.linear.plots.FIGURES`: ``designed_responses.png``, ``poles.png``,
``mass_migration.png``, ``inertia_migration.png``, ``steady_state.png``, ``zeros.png``.

Exit code 0 when every designed pole is matched, every loop is stable and its plant-input
margins at hover meet ``--min-gain-margin DB`` (default 6, both ways) and ``--min-phase-margin
DEG`` (default 30; a negative margin always fails), 1 otherwise (the report is written and the
verdict line names each failed test; a design singular at the hover trim is FAILED with
``singular at hover: ...`` and only ``verify.json`` is written), 2 for bad input (then nothing
is written, not even the folder).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ioext_pin.commands._args import (
    add_output_arguments,
    add_plant_option,
    add_platform_argument,
    finite_float,
    non_negative_int,
)
from ioext_pin.errors import EXIT_NEGATIVE
from ioext_pin.terminal import note

NAME = "verify"
HELP = "verify the closed loop's linearized error dynamics (poles, modes, robustness, zeros)"



def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_platform_argument(parser, "the controllers' model: platform file")
    add_plant_option(parser, "the model")
    parser.add_argument("--json", action="store_true", help="print the report as one JSON object")
    add_output_arguments(parser)
    parser.add_argument("--quick", action="store_true",
                        help="coarse robustness grids (smoke runs); same pole match and zeros")
    parser.add_argument("--internal-mismatch", default=None, metavar="SPEC",
                        help="instead: evaluate a flying internal controller that differs from "
                             "the model's, e.g. mass=0.1,inertia=0.2,gains=0.5 (relative; "
                             "linearized poles and steady-state error, Scenario 1 simulated "
                             "noise off/on)")
    parser.add_argument("--tolerance", action="store_true",
                        help="instead: the motor lag and command delay the Quad-IO loop "
                             "tolerates at hover (bisection on the linearized loop, both sides "
                             "simulated)")
    parser.add_argument("--duration", type=float, default=20.0, metavar="S",
                        help="length of the --internal-mismatch and --tolerance simulations "
                             "(s, default 20)")
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="seed of the random inertia-mismatch directions (default: 0)")
    parser.add_argument("--min-gain-margin", type=_non_negative_float, default=None,
                        metavar="DB",
                        help="minimum plant-input gain margin of every loop at hover, both "
                             "ways (dB, default 6: a channel's gain doubled or halved stays "
                             "stable)")
    parser.add_argument("--min-phase-margin", type=_non_negative_float, default=None,
                        metavar="DEG",
                        help="minimum plant-input phase margin of every loop at hover (deg, "
                             "default 30; a negative margin always fails)")


def _non_negative_float(text: str) -> float:
    value = finite_float(text)
    if value < 0.0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def _fmt(pairs: list[list[float]]) -> str:
    return ", ".join(f"{re:.4g}{im:+.4g}j" if abs(im) > 1e-12 else f"{re:.4g}" for re, im in pairs)


def summary_text(report: dict[str, Any]) -> str:
    """Human-readable summary of a verification report."""
    lines = [f"model platform: {report['platform']}", f"true plant    : {report['plant']}"]
    if "status" in report:                       # singular at hover: no loop was built
        return "\n".join(lines + ["verdict: FAILED: " + "; ".join(report["reasons"])])
    for label, loop in report["loops"].items():
        lines += _loop_lines(label, loop)
    for kind, z in report["zeros"].items():
        lines.append(f"[zeros {kind}, tip {report['zeros_tip']} from "
                     f"{report['zeros_tip_source']}] "
                     f"{_fmt(z['zeros']) or 'none'}; non-minimum phase: "
                     f"{_fmt(z['nonminimum_phase']) or 'none'}")
    for dz, entry in report["zeros_tip_height_sweep"].items():
        lines.append(f"  tip height {dz} m: quad {_fmt(entry['quad']['zeros']) or 'none'}; "
                     f"quad-io {_fmt(entry['quad-io']['zeros']) or 'none'}")
    lines.append(_tolerated_line(report["lag_and_delay_tolerated"]))
    tol = report["tolerances"]
    if report["passed"]:
        lines.append(f"verdict: PASSED (match error {report['match_error']:.3g} within "
                     f"{tol['match']:g}, cross-check {report['crosscheck_error']:.3g} within "
                     f"{tol['crosscheck']:g}, every loop stable, plant-input margins at least "
                     f"{tol['min_gain_margin_db']:g} dB / {tol['min_phase_margin_deg']:g} deg)")
    else:
        lines.append("verdict: FAILED: " + "; ".join(report["reasons"]))
    return "\n".join(lines)


def _tolerated_line(entry: dict[str, Any]) -> str:
    """The linear lag and delay boundaries
    (:func:`~ioext_pin.linear.tolerance.tolerance_summary`)."""
    if "skipped" in entry:
        return f"[lag and delay tolerated] skipped: {entry['skipped']}"

    def ms(value: float | None) -> str:
        return "beyond the scan" if value is None else f"{value * 1e3:.4g} ms"
    return (f"[lag and delay tolerated at hover, Quad-IO, linearized] motor lag "
            f"{ms(entry['motor_time_constant_s'])}, command delay {ms(entry['delay_s'])} (exact "
            f"delay margin {ms(entry['exact_delay_margin_s'])}); `--tolerance` flies both sides")


def _or_inf(value: float | None) -> str:
    return "inf" if value is None else f"{value:.3g}"


def _margin_lines(margins: dict[str, Any]) -> list[str]:
    """Loop-at-a-time margins at the plant input and the sensitivity peaks (hover)."""
    def cell(m: dict[str, Any]) -> str:
        gm = _or_inf(m["gain_margin"])
        pm = "inf" if m["phase_margin_deg"] is None else f"{m['phase_margin_deg']:.0f} deg"
        return f"GM {gm}, PM {pm}"
    return ["  plant-input margins : " + "; ".join(
                f"{name} {cell(m)}" for name, m in margins["channels"].items()),
            f"  sensitivity peaks   : input S {_or_inf(margins['input_sensitivity_peak'])}, "
            f"disturbance -> output {_or_inf(margins['disturbance_to_output_peak'])} (max singular "
            f"value over {margins['frequencies_rad_s'][0]:g}..{margins['frequencies_rad_s'][1]:g}"
            f" rad/s)"]


def _loop_lines(label: str, loop: dict[str, Any]) -> list[str]:
    lines = [
        f"[{label}]",
        f"  designed poles      : {_fmt(loop['designed_poles'])}",
        f"  linearization (hover): {_fmt(loop['linearization_poles'])}",
        f"  match error         : {loop['match_error']:.3g} over {len(loop['points'])} points "
        f"(spread {max(p['match_spread'] for p in loop['points']):.3g}, structure "
        f"{loop['structure_error']:.3g})",
        f"  control.linearize   : relative error {loop['crosscheck_error']:.3g}",
        "  unobservable modes  : " + (", ".join(
            f"{m['eigenvalue'][0]:.3g} x{m['dimension']} ({'/'.join(m['states'])})"
            for m in loop["unobservable_modes"]) or "none")
        + f"  [PBH {loop['unobservable_dimension_pbh']}, "
          f"obsv {loop['unobservable_dimension_obsv']}]",
        "  other modes         : " + (", ".join(
            f"{m['eigenvalue'][0]:.3g} x{m['dimension']} ({'/'.join(m['states'][:6])})"
            for m in loop["remaining_modes"] if not m["unobservable"]) or "none"),
        f"  Scenario-1 run      : {loop['trajectory_status']}",
    ] + _margin_lines(loop["plant_input_margins"])
    rob = loop["robustness"]
    if "skipped" in rob:
        return lines + [f"  mismatch study      : skipped, {rob['skipped']}"]
    b, bx = rob["mass_mismatch_boundary"], rob["mass_mismatch_boundary_extended"]
    return lines + [
            "  mass mismatch       : "
            + ("stable over dm in [-0.5, 0.5]" if b["stable_over_range"] else
               f"unstable at dm = {b['lower']} / {b['upper']}")
            + f" (max Re {b['max_real_part']:.3g} at dm = {b['argmax']:g}); |dm| < 0.95: "
            + f"boundary lower {bx['lower']}, upper {bx['upper']}",
            f"  inertia mismatch    : max Re {rob['inertia_mismatch']['max_real_part']:.3g} "
            f"over ||dJ|| <= 0.5",
            "  vz steady state     : " + ", ".join(
                f"dm {r['delta_m']:+g}: pred {r['predicted']:.4f} / sim "
                + ("did not complete" if r["simulated"] is None else f"{r['simulated']:.4f}")
                for r in rob["steady_state_vz"]),
    ]


def _internal_mismatch(args: argparse.Namespace) -> int:
    """``--internal-mismatch``: one combination (:mod:`ioext_pin.linear.internal_knowledge`)."""
    from ioext_pin.linear.internal_knowledge import evaluate, parse_mismatch
    from ioext_pin.outputs import strict_json_dumps

    report = evaluate(_scenario(args), parse_mismatch(args.internal_mismatch),
                      duration=args.duration)
    lin, sim = report["linearized"], report["simulated"]
    stable = lin["max_real_part"] < 0.0
    completed = all(r["status"] == "completed" for r in sim.values())
    report["passed"] = stable and completed
    if args.json:
        print(strict_json_dumps(report, indent=2))
    else:
        m = report["mismatch"]
        print(f"internal controller mismatch: mass {m['mass']:+g}, inertia {m['inertia']:+g}, "
              f"gains (poles) {m['gains']:+g}")
        print(f"linearized (hover): max Re {lin['max_real_part']:.4g} 1/s "
              f"({'stable' if stable else 'UNSTABLE'}); steady-state yd - y: " + ", ".join(
                  f"{k} {v:+.4g}" for k, v in lin["steady_state_error"].items()))
        for label, r in sim.items():
            print(f"Scenario 1 ({args.duration:g} s, {label.replace('_', ' ')}): {r['status']}; "
                  f"mean |e|: " + ", ".join(f"{k} {v:.4g}" for k, v in
                                             r["mean_abs_error"].items() if v is not None))
    return 0 if report["passed"] else EXIT_NEGATIVE


def _scenario(args: argparse.Namespace) -> Any:
    """Scenario 1 on the model ``PLATFORM`` and plant ``--plant`` (the defaults: bundled),
    resolved (:class:`ioext_pin.sim.setup.Setup`)."""
    from ioext_pin.errors import ConfigError
    from ioext_pin.platforms.model import platform_path
    from ioext_pin.studies.setup import load_setup

    if not 0.0 < args.duration <= 1e4:
        raise ConfigError(f"--duration must be in (0, 1e4] s, got {args.duration}")
    overrides = [f"platform={platform_path(args.platform)}"] if args.platform else []
    if args.plant:
        overrides.append(f"plant={platform_path(args.plant)}")
    return load_setup("scenario1", overrides)


def tolerance_text(report: dict[str, Any]) -> str:
    """Human-readable summary of a :func:`~ioext_pin.linear.tolerance.tolerance_report`."""
    lines = [f"model platform: {report['platform']}", f"true plant    : {report['plant']}"]
    for what, title in (("motor_time_constant", "motor lag"), ("delay", "command delay")):
        entry = report[what]
        if entry["boundary"] is None:
            lines.append(f"{title:13s}: stable over the whole scan (to {entry['beyond']:g} s)")
            continue
        line = (f"{title:13s}: stable below {entry['boundary'] * 1e3:.4g} ms (bisection, "
                f"[{entry['stable_below'] * 1e3:.5g}, {entry['unstable_at'] * 1e3:.5g}] ms)")
        if what == "delay" and entry.get("boundary_pade_double_order"):
            line += (f"; Padé order {2 * report['pade_order']}: "
                     f"{entry['boundary_pade_double_order'] * 1e3:.4g} ms")
        if what == "delay" and entry.get("exact_delay_margin"):
            line += f"; exact delay margin {entry['exact_delay_margin'] * 1e3:.4g} ms"
        lines.append(line)
        sim = entry.get("simulation")
        if sim is not None:
            lines.append("  simulated    : " + "; ".join(
                f"{sim[s]['value_s'] * 1e3:.4g} ms {sim[s]['verdict']} (|y - yd| "
                f"{sim[s]['output_error_start']:.3g} -> {sim[s]['output_error_end']:.3g})"
                for s in ("below", "above")))
    lines.append("verdict: " + ("PASSED (both boundaries confirmed by simulation on both sides)"
                                if report["passed"] else "FAILED: " + "; ".join(report["reasons"])))
    return "\n".join(lines)


def _tolerance(args: argparse.Namespace) -> int:
    """``--tolerance``: motor-lag and delay boundaries (:mod:`ioext_pin.linear.tolerance`)."""
    import numpy as np

    from ioext_pin.linear.tolerance import tolerance_figure, tolerance_report
    from ioext_pin.outputs import (
        atomic_target,
        output_dir,
        prepare_output_dir,
        strict_json_dumps,
        write_json,
    )
    from ioext_pin.platforms.model import platform_path

    scenario = _scenario(args)
    if args.out is not None:
        prepare_output_dir(args.out, force=args.force, create=False)
    report, curves = tolerance_report(
        scenario, duration=args.duration,
        progress=lambda msg: note(f"ioext verify: {msg}"))
    out = output_dir(args.out, NAME, platform_path(args.platform).stem, force=args.force)
    report["files"] = ["tolerance.json", "tolerance.npz", "tolerance.png"]
    write_json(out / "tolerance.json", report)
    arrays: dict[str, Any] = dict(curves)
    with atomic_target(out / "tolerance.npz") as tmp:
        np.savez(tmp, **arrays)
    with atomic_target(out / "tolerance.png") as tmp:
        tolerance_figure(report, curves).savefig(tmp, format="png", dpi=110)
    print(strict_json_dumps(report, indent=2) if args.json else tolerance_text(report)
          + f"\nfiles in {out}/: " + ", ".join(report["files"]))
    return 0 if report["passed"] else EXIT_NEGATIVE


def _verify_manipulator(args: argparse.Namespace) -> int:
    """An aerial manipulator (:mod:`ioext_pin.linear.arm`): the hover linearization with the
    arm at home, its poles against the designed ones, the zero dynamics; ``verify.json``,
    ``verify.npz`` (``A``, ``A_symbolic``, ``designed``, ``matched``, ``zero_dynamics``,
    ``poles``), ``poles.png``. Exit 1 when the verdict failed."""
    import numpy as np

    from ioext_pin.errors import ConfigError, SimulationError
    from ioext_pin.linear.arm import linearize_arm
    from ioext_pin.linear.plots import write_arm_poles
    from ioext_pin.outputs import (
        atomic_target,
        output_dir,
        prepare_output_dir,
        strict_json_dumps,
        write_json,
    )
    from ioext_pin.platforms.model import platform_path
    from ioext_pin.sim.scenario import load_scenario

    for flag, given in (("--plant", args.plant), ("--tolerance", args.tolerance),
                        ("--internal-mismatch", args.internal_mismatch)):
        if given:
            raise ConfigError(f"{flag}: not for an aerial manipulator (its verify is the hover "
                              "linearization with the arm at home)")
    if args.out is not None:
        prepare_output_dir(args.out, force=args.force, create=False)
    path = platform_path(args.platform)
    scenario = load_scenario("scenario1", [f"platform={path}", "noise=false",
                                           "ref_perturbation=false"])
    out = output_dir(args.out, NAME, path.stem, force=args.force)
    try:
        lin = linearize_arm(scenario)
    except SimulationError as exc:             # no hover equilibrium: nothing to linearize
        failed = {"platform": str(path), "status": f"undefined: {exc}",
                  "verdict": f"FAILED: undefined: {exc}", "files": ["verify.json"]}
        write_json(out / "verify.json", failed)
        print(strict_json_dumps(failed, indent=2) if args.json else
              f"verdict: {failed['verdict']}\nfiles in {out}/: verify.json")
        print(f"ioext: verify: {failed['status']}", file=sys.stderr)
        return EXIT_NEGATIVE
    report = lin.to_dict()
    report["files"] = ["verify.json", "verify.npz", "poles.png"]
    with atomic_target(out / "verify.npz") as tmp:
        np.savez(tmp, A=lin.A, A_symbolic=lin.A_symbolic, designed=lin.designed,
                 matched=lin.matched, zero_dynamics=lin.zero_dynamics, poles=lin.poles,
                 state_names=np.array(lin.problem.state_names))
    write_arm_poles(lin.designed, lin.poles, lin.zero_dynamics, out / "poles.png",
                    f"{report['platform']}: hover, arm at home - {lin.verdict}")
    write_json(out / "verify.json", report)
    if args.json:
        print(strict_json_dumps(report, indent=2))
    else:
        worst = float(lin.pole_errors.max())
        zeros = ", ".join(f"{p.real:.3g}{p.imag:+.3g}j" for p in lin.zero_dynamics)
        print(f"{report['platform']}: hover linearization, arm at home ({len(lin.A)} states)\n"
              f"designed poles matched: {len(lin.designed)}, worst relative error {worst:.3g} "
              f"(tolerance {report['pole_tolerance']:g})\n"
              f"zero dynamics ({len(lin.zero_dynamics)}): {zeros}\n"
              f"Jacobian: Pinocchio (central differences) vs symbolic model (CasADi): "
              f"{lin.crosscheck:.3g} relative\n"
              f"verdict: {lin.verdict}\nfiles in {out}/: " + ", ".join(report["files"]))
    return 0 if lin.verdict == "verified" else EXIT_NEGATIVE


def run(args: argparse.Namespace) -> int:
    from ioext_pin.errors import ConfigError
    from ioext_pin.platforms.manipulator import is_manipulator
    from ioext_pin.platforms.model import platform_path

    for what, name in (("platform", args.platform), ("plant", args.plant)):
        if name is not None and not platform_path(name).is_file():
            raise ConfigError(f"{what} file not found: {name}")
    if args.platform is not None and is_manipulator(args.platform):
        return _verify_manipulator(args)

    import numpy as np  # after the checks: a typo fails in milliseconds

    from ioext_pin.linear.plots import write_figures
    from ioext_pin.linear.verification import verify
    from ioext_pin.outputs import (
        atomic_target,
        output_dir,
        prepare_output_dir,
        strict_json_dumps,
        write_json,
    )

    if args.internal_mismatch is not None and args.tolerance:
        raise ConfigError("--tolerance and --internal-mismatch are two different studies: "
                          "give one")
    if args.internal_mismatch is not None:
        return _internal_mismatch(args)
    if args.tolerance:
        return _tolerance(args)
    if args.out is not None:
        prepare_output_dir(args.out, force=args.force, create=False)
    minimums = {k: v for k, v in (("min_gain_margin_db", args.min_gain_margin),
                                  ("min_phase_margin_deg", args.min_phase_margin))
                if v is not None}
    report, arrays = verify(args.platform, args.plant, quick=args.quick, seed=args.seed,
                            progress=lambda msg: note(f"ioext verify: {msg}"),
                            **minimums)
    out = output_dir(args.out, NAME, platform_path(args.platform).stem, force=args.force)
    if "status" in report:                         # singular at hover: the verdict alone
        report["files"] = ["verify.json"]
        write_json(out / "verify.json", report)
        print(strict_json_dumps(report, indent=2) if args.json else summary_text(report)
              + f"\nfiles in {out}/: verify.json")
        print(f"ioext: verify: {report['status']}", file=sys.stderr)
        return EXIT_NEGATIVE
    paths = write_figures(arrays, out)
    report["files"] = ["verify.json", "verify.npz"] + [p.name for p in paths]
    npz = {}
    for label in report["loops"]:
        a = arrays[label]
        key = label.replace("+", "_").replace("-", "_")
        npz.update({f"{key}_dm": a["dm"], f"{key}_mass_poles": a["mass_poles"],
                    f"{key}_norms": a["norms"], f"{key}_inertia_poles": a["inertia_poles"],
                    f"{key}_designed": a["designed"]})
    with atomic_target(out / "verify.npz") as tmp:
        np.savez(tmp, **npz)
    text = strict_json_dumps(report, indent=2)
    write_json(out / "verify.json", report)
    print(text if args.json else summary_text(report) + f"\nfiles in {out}/: "
          + ", ".join(report["files"]))
    return 0 if report["passed"] else EXIT_NEGATIVE

"""``ioext map``: singularity maps of Γ and the internal A, or the auxiliary-rotor mounting study.

State maps::

    ioext map [PLATFORM] --x NAME --y NAME [--range-x A:B] [--range-y A:B] [--res N]
              [--metric sigma_min|cond|det] [--fix NAME=VALUE ...] [--compress] [--out DIR]

write ``gamma_<x>_<y>.png/.npz/.html`` and ``closed_form.json`` (plus ``worst_case.json``, the
multi-start worst case over the envelope) into ``--out``. Mounting study::

    ioext map [PLATFORM] --mount [--x ROTOR.PARAM --y ROTOR.PARAM] [--range-x A:B] [--res N]
              [--samples N] [--seed S] [--out DIR]

writes ``mount.png/.npz/.json/.html``. Without ``--out`` the files go to a fresh folder
``$IOEXT_RUNS_DIR/map-<platform>-<UTC time>`` (:func:`ioext_pin.outputs.output_dir`). ``--json``
prints one strict JSON object instead of the
text: ``kind`` (``state_map`` / ``mount_study``), ``platform`` (file, URDF and their SHA-256),
the map's settings and statistics (:meth:`MapResult.to_dict`, :meth:`MountStudy.to_dict`), the
closed-form check, ``worst_case``, ``files`` (relative to ``out``) and ``out``. Angles of states are
in rad, mount angles in deg, mount
offsets in m. Exit code 1 when Γ is singular at every point of the state map (structurally
singular, e.g. both auxiliary rotors along one axis, or tall: fewer auxiliary rotors than
auxiliary outputs), else 0; 2 for bad input.
"""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ioext_pin.commands._args import (
    add_aux_argument,
    add_output_arguments,
    add_platform_argument,
    int_at_least,
    non_negative_int,
    positive_int,
)
from ioext_pin.errors import EXIT_NEGATIVE

if TYPE_CHECKING:
    from ioext_pin.engine.envelope import Envelope
    from ioext_pin.engine.theorem import IOExtProblem
    from ioext_pin.platforms.model import Platform

NAME = "map"
HELP = "singularity maps of Gamma and the internal A over two states (or --mount: rotor mounting)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_platform_argument(parser)
    parser.add_argument("--x", help="state to sweep along x (or ROTOR.PARAM with --mount)")
    parser.add_argument("--y", help="state to sweep along y (or ROTOR.PARAM with --mount)")
    parser.add_argument("--range-x", help="A:B (default: the envelope's range)")
    parser.add_argument("--range-y", help="A:B (default: the envelope's range)")
    parser.add_argument("--res", type=int_at_least(2), default=None,
                        help="grid points per axis (default 400; 121 with --mount)")
    parser.add_argument("--metric", default="sigma_min", choices=("sigma_min", "cond", "det"),
                        help="metric of Gamma and A (default sigma_min)")
    parser.add_argument("--fix", action="append", default=[], metavar="NAME=VALUE",
                        help="value of a non-swept state (SI; default hover); repeat per state")
    parser.add_argument("--envelope", help="operating envelope TOML (default: the shipped one)")
    add_aux_argument(parser)
    parser.add_argument("--no-worst-case", action="store_true",
                        help="skip the multi-start worst-case search over the envelope")
    parser.add_argument("--compress", action="store_true",
                        help="zip-compress the NPZ grid (smaller, slower to write)")
    parser.add_argument("--mount", action="store_true",
                        help="map Gamma's conditioning over the auxiliary rotors' mounting")
    parser.add_argument("--samples", type=positive_int, default=256,
                        help="--mount: envelope states per mounting (default 256)")
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="seed of every random sample")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object (what was computed, the files written) and "
                             "nothing else on stdout")
    add_output_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from ioext_pin.engine.envelope import Envelope
    from ioext_pin.errors import ConfigError
    from ioext_pin.gamma.maps import parse_range
    from ioext_pin.limits import estimate_memory, refuse_if_too_large
    from ioext_pin.outputs import output_dir, prepare_output_dir
    from ioext_pin.platforms.model import load_platform

    res = args.res or (121 if args.mount else 400)
    points = res * res * (args.samples if args.mount else 1)
    refuse_if_too_large(f"map{' --mount' if args.mount else ''} --res {res}",
                        estimate_memory((res * res, _VALUES_PER_POINT)),
                        points * _SECONDS_PER_EVALUATION, hint="lower --res")
    if args.out is not None:
        prepare_output_dir(args.out, force=args.force, create=False)
    from ioext_pin.platforms.manipulator import is_manipulator

    problem = None
    if is_manipulator(args.platform):   # an aerial manipulator: its problem, its vehicle
        from ioext_pin.platforms.manipulator_problem import load_manipulator_problem

        if args.mount:
            raise ConfigError("--mount: an aerial manipulator has no auxiliary rotors to mount")
        problem = load_manipulator_problem(args.platform, aux=args.aux)
        platform = problem.platform
    else:
        platform = load_platform(args.platform)
    envelope = Envelope.load(args.envelope) if args.envelope else None
    xr = parse_range(args.range_x, "--range-x") if args.range_x is not None else None
    yr = parse_range(args.range_y, "--range-y") if args.range_y is not None else None
    for flag, rng in (("--range-x", xr), ("--range-y", yr)):
        if rng is not None and not max(abs(rng[0]), abs(rng[1])) <= _LARGEST_BOUND:
            raise ConfigError(f"{flag} {rng[0]:g}:{rng[1]:g}: bounds beyond +-{_LARGEST_BOUND:g} "
                              "(the grid, its width and its axis ticks are not finite numbers)")
        if rng is not None and not rng[1] - rng[0] >= _SMALLEST_SPAN * max(
                1.0, abs(rng[0]), abs(rng[1])):
            raise ConfigError(f"{flag} {rng[0]:g}:{rng[1]:g}: a span below {_SMALLEST_SPAN:g} "
                              "(relative to max(1, |A|, |B|)): the grid's points and its axis "
                              "ticks would not be distinct numbers; widen the range")
    if not args.mount and (not args.x or not args.y):
        raise ConfigError("--x and --y are required (state names, e.g. --x phi --y theta)")
    out = output_dir(args.out, NAME, platform.platform_file.stem, force=args.force)
    command = f"ioext map {shlex.join(_argv(args))}"
    if args.mount:
        return _mount(args, platform, envelope, xr, yr, out, command)
    return _states(args, platform, envelope, xr, yr, res, out, command, problem)


Range = tuple[float, float] | None
#: Float64 values held per map point (states, Γ and A metrics, grids): the memory estimate.
_VALUES_PER_POINT = 32
#: Compiled cost of one Γ evaluation (s, ~0.2 us measured by analysis/bench/bench_gamma.py,
#: with margin): the time estimate.
_SECONDS_PER_EVALUATION = 4.0e-7
#: Largest |bound| of a swept range: beyond it the grid arithmetic overflows.
_LARGEST_BOUND = 1.0e15
#: Smallest span of a swept range, relative to max(1, |bounds|): a res-point grid over it keeps
#: distinct points (about 1e4 ulps apart at res 4000) and readable ticks.
_SMALLEST_SPAN = 1.0e-9


def _states(args: argparse.Namespace, platform: Platform, envelope: Envelope | None, xr: Range,
            yr: Range, res: int, out: Path, command: str,
            problem: IOExtProblem | None = None) -> int:
    """The state map of ``platform``'s problem, or of ``problem`` when given (an aerial
    manipulator's: its joints are states to sweep, no closed forms)."""
    from ioext_pin.gamma.maps import compute_map, map_statistics, parse_fixed
    from ioext_pin.gamma.pages import save_map
    from ioext_pin.gamma.worst_case import problem_worst_case
    from ioext_pin.outputs import write_json
    from ioext_pin.platforms.quadrotor import build_problem

    closed_form = problem is None and args.aux == "double_integrator"
    problem = problem if problem is not None else build_problem(platform, aux=args.aux)
    data = _header(args, platform, out, command, "state_map")
    if problem.defect is not None:  # e.g. fewer auxiliary rotors than outputs: Γ is tall
        data.update(everywhere_singular=True, singular_reason=problem.defect, files={})
        return _finish(args, data, f"Gamma cannot have full row rank anywhere: "
                       f"{problem.defect}", EXIT_NEGATIVE)
    result = compute_map(problem, args.x, args.y, x_range=xr, y_range=yr, res=res,
                         metric=args.metric, fix=parse_fixed(args.fix), envelope=envelope,
                         platform=platform if closed_form else None,
                         command=command)
    files = save_map(result, out, compress=args.compress)
    data.update(result.to_dict(), worst_case=None)
    lines = []
    if result.everywhere_singular:
        data["files"] = _relative(files, out)
        lines.append(f"Gamma is singular everywhere on the map: {result.singular_reason}")
        return _finish(args, data, _file_lines(files) + lines, EXIT_NEGATIVE)
    if not args.no_worst_case:
        worst = problem_worst_case(problem, envelope, metric="sigma_min", seed=args.seed)
        files["worst_case"] = out / "worst_case.json"
        write_json(files["worst_case"], worst.to_dict())
        data["worst_case"] = worst.to_dict()
        lines.append(f"worst case over the envelope: {worst.summary_text()}")
    data["files"] = _relative(files, out)
    stats = map_statistics(result)
    if "min" not in stats["Gamma"]:
        lines.append(f"Gamma is undefined at every point of the map (e.g. f3 = 0: the internal "
                     f"controller is undefined there); files in {out}")
        return _finish(args, data, lines, 0)
    lines.append(f"map {args.y} vs {args.x} ({res}x{res}, {args.metric}) in "
                 f"{result.elapsed:.3f} s: Gamma {stats['Gamma']['min']:.4g}..."
                 f"{stats['Gamma']['max']:.4g}, undefined "
                 f"{100 * stats['Gamma']['undefined_fraction']:.2f}%, singular "
                 f"{100 * stats['Gamma']['singular_fraction']:.2f}%")
    lines += [f"{label}: {stats[key]['constant_reading']}"
              for key, label in (("Gamma", "Gamma"), ("A", "internal A"))
              if stats[key]["constant_reading"]]
    if result.closed_form:
        cf = result.closed_form
        rel = cf["grid_max_rel_error"]
        lines.append(f"closed form: det Gamma = {cf['det_gamma']}; det A = {cf['det_A']}; "
                     f"singular set: {cf['singular_set']}; undefined where "
                     f"{cf['undefined_set']}; max rel. difference to the numeric map "
                     f"{'n/a' if rel is None else format(rel, '.2e')}")
    return _finish(args, data, lines + _file_lines(files), 0)


def _mount(args: argparse.Namespace, platform: Platform, envelope: Envelope | None, xr: Range,
           yr: Range, out: Path, command: str) -> int:
    from ioext_pin.gamma.maps import FLAT_RTOL
    from ioext_pin.gamma.mounting import default_study_axes, mount_study
    from ioext_pin.gamma.pages import save_mount

    x, y, file_xr, file_yr = default_study_axes(platform, args.x, args.y)
    study = mount_study(platform, x, y, x_range=xr or file_xr,
                        y_range=yr or file_yr, res=121 if args.res is None else args.res,
                        samples=args.samples, seed=args.seed, envelope=envelope, aux=args.aux,
                        worst_case=not args.no_worst_case, command=command)
    files = save_mount(study, out)
    data = {**_header(args, platform, out, command, "mount_study"), **study.to_dict(),
            "files": _relative(files, out)}
    best, nominal = study.best, study.nominal
    lines = [f"mounting study {study.y.name} vs {study.x.name} ({study.xs.size}x{study.ys.size},"
             f" {study.samples} envelope states, seed {study.seed}) in {study.elapsed:.2f} s: "
             f"Condition 2 fails on {100 * study.fails.mean():.2f}% of the grid",
             f"platform file mounting {nominal['params']}: worst sigma_min "
             f"{_number(nominal['worst_sigma_min'])}"]
    if best is None:
        lines.append(f"no effect: worst sigma_min does not depend on {study.x.name} and "
                     f"{study.y.name} (flat to rounding, relative spread <= {FLAT_RTOL:g}); "
                     "no best mounting")
    else:
        lines.append(f"best mounting {best['params']}: worst sigma_min "
                     f"{_number(best['worst_sigma_min'])}, axes {best['axes']}")
    lines += [f"{label}: {'Condition 2 FAILS' if entry['fails'] else 'holds'} "
              f"(worst sigma_min {_number(entry['worst_sigma_min'])})"
              for label, entry in study.named.items()]
    return _finish(args, data, lines + _file_lines(files), 0)


def _header(args: argparse.Namespace, platform: Platform, out: Path, command: str,
            kind: str) -> dict[str, Any]:
    """The head of ``--json``: what was mapped, of which platform (path and SHA-256 as runs
    record it), where the files went."""
    from ioext_pin.sim.model import platform_record

    return {"kind": kind, "platform": platform_record(platform), "aux": args.aux,
            "out": str(out), "command": command}


def _relative(files: dict[str, Path], out: Path) -> dict[str, str]:
    return {kind: path.relative_to(out).as_posix() for kind, path in files.items()}


def _file_lines(files: dict[str, Path]) -> list[str]:
    return [f"{kind}: {path}" for kind, path in files.items()]


def _finish(args: argparse.Namespace, data: dict[str, Any], lines: list[str] | str,
            code: int) -> int:
    """Print ``data`` as one strict JSON object (``--json``) or the text ``lines``; return
    ``code``."""
    from ioext_pin.outputs import strict_json_dumps

    if args.json:
        print(strict_json_dumps(data, indent=2))
    else:
        print("\n".join([lines] if isinstance(lines, str) else lines))
    return code


def _number(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.4g}"


def _argv(args: argparse.Namespace) -> list[str]:
    """The command line that reproduces ``args`` (the reports' "regenerate" line): every option
    that changes a result, defaults included, so that it survives a change of defaults."""
    argv = [args.platform] if args.platform else []
    for flag in ("x", "y", "range_x", "range_y", "res", "metric", "envelope", "aux", "seed",
                 "out"):
        value = getattr(args, flag)
        if value is not None:  # --flag=value: values such as -1:1 must not read as options
            argv.append(f"--{flag.replace('_', '-')}={value}")
    if args.fix:
        argv += [token for item in args.fix for token in ("--fix", item)]
    if args.no_worst_case:
        argv.append("--no-worst-case")
    if args.compress:
        argv.append("--compress")
    if args.mount:
        argv += ["--mount", f"--samples={args.samples}"]
    return argv

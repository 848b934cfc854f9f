"""``ioext log FILE.ulg [--json] [--out DIR] [--platform FILE] [--envelope E] ...``.

Reads a PX4 log, finds its airborne multirotor segments, converts the longest (or
``--segment I``) into the tool's state trajectory and evaluates Γ's conditioning and the envelope
membership along the flight. It writes into ``--out DIR`` (default: a fresh folder
``$IOEXT_RUNS_DIR/log-<log file>-<UTC time>``, :func:`ioext_pin.outputs.output_dir`)
``flight.png`` (velocity, attitude, σ_min(Γ), envelope membership), ``flight.csv`` (time, states,
σ_min, cond, inside), ``summary.json`` and,
when the log has ``trajectory_setpoint``, ``reference.npz`` (``t``, ``slots``: the logged
velocity and yaw with spline derivatives, the simulator's ``reference.kind = "log"`` input).
Exit 0; a log that cannot be used (recorded on the ground: never armed or never left the
ground; missing topics, no airborne segment, another vehicle) is one line and exit 2.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from ioext_pin.commands._args import (
    add_keys_argument,
    add_output_arguments,
    add_platform_option,
    platform_keys,
    positive_float,
)
from ioext_pin.figure_style import drawn_in_style

if TYPE_CHECKING:
    import numpy as np
    from matplotlib.figure import Figure

    from ioext_pin.flightlog.record import FlightRecord
    from ioext_pin.flightlog.trajectory import FlightConditioning

NAME = "log"
HELP = "read a PX4 ULog flight log: airborne segments, states, Γ conditioning, envelope"


def add_log_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments shared by ``log`` and ``identify``."""
    parser.add_argument("file", metavar="FILE.ulg", nargs="?", default=None,
                        help="PX4 ULog file")
    add_platform_option(parser, "the vehicle")
    add_keys_argument(parser, "platform file", platform_keys)
    parser.add_argument("--segment", type=int, default=None, metavar="I",
                        help="airborne segment index (default: the longest)")
    parser.add_argument("--min-duration", type=positive_float, default=2.0, metavar="S",
                        help="shortest airborne segment kept, s (default 2)")
    parser.add_argument("--cutoff", type=positive_float, default=50.0, metavar="HZ",
                        help="half-power frequency of the smoothing splines that derive the "
                             "thrust's derivatives a log lacks (default 50 Hz)")
    parser.add_argument("--reference-cutoff", type=positive_float, default=5.0, metavar="HZ",
                        help="the same for the velocity / yaw set-points' derivatives "
                             "(default 5 Hz; about 1 Hz for 5 Hz logs)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    add_output_arguments(parser)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_log_arguments(parser)
    parser.add_argument("--envelope", default=None, metavar="FILE",
                        help="operating envelope TOML (default: the shipped Quad-IO envelope)")


@drawn_in_style
def _plot(path: Path, record: FlightRecord, X: np.ndarray, names: Sequence[str],
          cond: FlightConditioning) -> Figure:
    """``flight.png``: estimated velocity with the logged set-points dashed, attitude (yaw
    set-point dashed), the collective thrust and the rotors' thrusts, σ_min(Γ) and the envelope
    membership (over the states Γ depends on) over time, each series decimated to the pixel
    columns (:class:`ioext_pin.figures.PixelColumns`: every peak kept)."""
    import numpy as np

    from ioext_pin.figure_style import save_figure
    from ioext_pin.figures import PixelColumns, agg_figure, axes_columns, axes_grid, log_scale

    t = record.t
    col = {n: i for i, n in enumerate(names)}
    fig = agg_figure(figsize=(10, 11))
    axes = axes_grid(fig, 5, 1, sharex=True, left=1.0, right=0.15, top=0.35, bottom=0.5,
                     hgap=0.22)[:, 0]                    # left: the log axis' 2×10⁻² labels
    columns = PixelColumns(t, axes_columns(axes[0]))
    plot = columns.plot
    for i, n in enumerate(("vx", "vy", "vz")):
        line = plot(axes[0], X[:, col[n]], label=n)
        if record.velocity_setpoint is not None:
            plot(axes[0], record.velocity_setpoint[:, i], "--", lw=0.8, color=line.get_color())
    axes[0].set_ylabel("velocity ENU [m/s]")
    axes[0].set_title("dashed: logged set-points", fontsize=8)
    for n in ("phi", "theta", "psi"):
        angle = np.unwrap(X[:, col[n]]) if n == "psi" else X[:, col[n]]   # as the set-point
        line = plot(axes[1], np.degrees(angle), label=n)
        if n == "psi" and record.yaw_setpoint is not None:
            plot(axes[1], np.degrees(np.unwrap(record.yaw_setpoint)), "--", lw=0.8,
                 color=line.get_color())
    axes[1].set_ylabel("RPY [deg]")
    plot(axes[2], record.thrust, color="k", label="f3 (collective)")
    if record.motor_thrust is not None:
        for k in range(record.motor_thrust.shape[1]):
            plot(axes[2], record.motor_thrust[:, k], lw=0.6, label=f"rotor {k + 1}")
    if record.aux_thrust is not None and np.any(record.aux_thrust):
        for k in range(record.aux_thrust.shape[1]):
            plot(axes[2], record.aux_thrust[:, k], "--", lw=0.8, label=f"aux {k + 1}")
    axes[2].set_ylabel("thrust [N]")
    plot(axes[3], cond.sigma_min, color="k")
    log_scale(axes[3])
    axes[3].set_ylabel("σ_min(Γ) [SI]")
    inside = cond.inside.astype(float)
    keep = columns.extrema(inside)
    axes[4].fill_between(t[keep], 0, inside[keep], step="post", color="tab:green")
    axes[4].set_ylabel("inside envelope [-]")
    axes[4].set_xlabel("t [s] (since boot)")
    for a in axes[:3]:
        a.legend(loc="upper right", fontsize=7, ncol=3)
    save_figure(fig, path)
    return fig


def _num(value: float | None) -> str:
    return "undefined" if value is None else f"{value:.4g}"


def _px4_controller(path: str) -> dict[str, object]:
    """PX4's controller as the log's parameters build it (``[internal] kind = "px4"``,
    ``parameters = FILE``), or ``{"problem": why not}``."""
    from ioext_pin.errors import FlightLogError
    from ioext_pin.flightlog.px4_log import px4_parameters_from_ulog

    try:
        return px4_parameters_from_ulog(path).to_dict()
    except FlightLogError as exc:
        return {"problem": str(exc)}


def require_log(args: argparse.Namespace) -> None:
    """One line (exit 2) when no ``FILE.ulg`` was named (it is optional only for ``--keys``)."""
    if args.file is None:
        from ioext_pin.errors import ConfigError

        raise ConfigError(f"{args.command} needs a PX4 log FILE.ulg")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ioext_pin.engine.envelope import Envelope
    from ioext_pin.flightlog.reader import read_ulog
    from ioext_pin.flightlog.trajectory import flight_conditioning, log_reference, state_trajectory
    from ioext_pin.outputs import (
        atomic_target,
        output_dir,
        prepare_output_dir,
        strict_json_dumps,
        write_json,
    )
    from ioext_pin.platforms.model import load_platform
    from ioext_pin.platforms.quadrotor import build_problem

    require_log(args)
    if args.out is not None:
        prepare_output_dir(args.out, force=args.force, create=False)
    platform = load_platform(args.platform)
    problem = build_problem(platform)
    envelope = Envelope.load(args.envelope) if args.envelope else Envelope.default()
    flight = read_ulog(args.file, platform, min_duration=args.min_duration, segment=args.segment)
    record = flight.record
    X = state_trajectory(record, problem.state_names, cutoff_hz=args.cutoff)
    cond = flight_conditioning(problem, envelope, record.t, X)
    data = {**flight.summary, "gamma": cond.to_dict(), "envelope": envelope.source,
            "px4_controller": _px4_controller(args.file)}
    out = output_dir(args.out, NAME, Path(args.file).stem, force=args.force)
    with atomic_target(out / "flight.png") as tmp:
        _plot(tmp, record, X, problem.state_names, cond)
    header = ",".join(("t",) + problem.state_names + ("sigma_min", "cond", "inside"))
    with atomic_target(out / "flight.csv") as tmp:
        np.savetxt(tmp, np.column_stack([record.t, X, cond.sigma_min, cond.cond, cond.inside]),
                   delimiter=",", header=header, comments="")
    if record.velocity_setpoint is not None and record.yaw_setpoint is not None:
        ref = log_reference(record, cutoff_hz=args.reference_cutoff)
        with atomic_target(out / "reference.npz") as tmp:
            np.savez_compressed(tmp, t=ref.t, slots=ref.slots,
                                source=np.array(str(args.file)))
    write_json(out / "summary.json", data)
    data["out"] = str(out)
    if args.json:
        print(strict_json_dumps(data, indent=2))
        return 0
    seg = data["segment_used"]
    g = data["gamma"]
    lines = [f"log       {data['file']}  ({data['vehicle']}, {data['duration_s']:.1f} s)",
             f"segment   {seg['t0']:.2f} .. {seg['t1']:.2f} s ({seg['duration']:.1f} s, "
             f"{data['samples']} samples; {len(data['segments'])} airborne segment(s))",
             "topics    " + ", ".join(f"{n} {data['topics'][n]['rate_hz']} Hz"
                                      for n in data["topics_used"]),
             "missing   " + (", ".join(data["topics_missing"]) or "none"),
             f"scales    {data['scales']['source']}",
             f"Gamma     sigma_min min {_num(g['sigma_min']['min'])} median "
             f"{_num(g['sigma_min']['median'])}; cond median {_num(g['cond']['median'])} max "
             f"{_num(g['cond']['max'])}; undefined (f3 = 0, cos phi = 0 or cos theta = 0) at "
             f"{g['undefined_samples']} of {g['samples']} samples",
             f"envelope  {100 * g['inside_envelope_fraction']:.1f} % of the flight inside "
             f"({envelope.source})" + ("" if not g["outside_states"] else "; outside: " + ", ".join(
                 f"{n} {100 * f:.1f} %" for n, f in g["outside_states"].items()))]
    px4 = data["px4_controller"]
    lines.append("px4       " + (f"cannot build PX4's controller: {px4['problem']}"
                                 if "problem" in px4 else
                                 f"PX4 {px4['release']} controller from the parameters of "
                                 f"the log ({px4['log_firmware']}): "
                                 f"{len(px4['changed'])} differ from the defaults"
                                 + (" ("
                                    f"{', '.join(f'{k} {v:g}' for k, v in px4['changed'].items())})"
                                    if px4["changed"] else "")
                                 + ("; not in the log (defaults): "
                                    f"{', '.join(px4['missing_from_log'])}"
                                    if px4["missing_from_log"] else "")))
    lines.append(f"wrote     {out}/flight.png, flight.csv, summary.json")
    print("\n".join(lines))
    return 0

"""``ioext identify FILE.ulg [--json] [--out DIR] [--platform FILE] [--inertia diagonal|full]``.

Estimates the certified internal controller's model ``(m_c, J_c, K)`` from a log of the
commercial platform flying on its own (:mod:`ioext_pin.flightlog.identify`). It writes into
``--out DIR`` (default: a fresh folder ``$IOEXT_RUNS_DIR/identify-<log file>-<UTC time>``,
:func:`ioext_pin.outputs.output_dir`) ``internal_controller.toml`` (the identified model,
format in :mod:`ioext_pin.platforms.internal_file`), ``identify.json`` and ``fit.png`` /
``fit.npz`` (logged vs model set-points per channel). Both inertia structures are fitted and
compared by an information criterion (:func:`ioext_pin.flightlog.identify.compare_inertia`):
the ``inertia`` line and ``inertia_comparison`` in the JSON say which fits. Exit 0 when the log
fits the model class, 1 when it does not (an R^2 below ``--r2-min``, or a diagonal inertia the
data reject for the full one), 2 for a log that cannot be used.

``--internal px4``: PX4's controller (PX4 v1.15.2's cascade, :mod:`ioext_pin.px4`) built from
the parameters the log stored; the flight fits what they leave open (mass, hover thrust,
diagonal inertia) and the replay says how well they explain the logged thrust and torque
set-points (:mod:`ioext_pin.flightlog.px4_identify`). It writes ``identify.json``, ``fit.png``
and ``fit.npz`` (logged vs replayed); exit 0 when every channel's R^2 reaches ``--r2-min``, 1
when not, 2 for a log that cannot be used.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from ioext_pin.commands.log import add_log_arguments, require_log
from ioext_pin.errors import EXIT_NEGATIVE
from ioext_pin.figure_style import drawn_in_style

if TYPE_CHECKING:
    import numpy as np
    from matplotlib.figure import Figure


NAME = "identify"
HELP = "identify the internal controller's mass, inertia and gains from a PX4 ULog log"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_log_arguments(parser)
    parser.add_argument("--inertia", choices=("diagonal", "full"), default="diagonal",
                        help="inertia model of the internal controller (default diagonal); the "
                             "other one is fitted too and the two compared (BIC)")
    parser.add_argument("--r2-min", type=float, default=None, metavar="R2",
                        help="smallest per-channel R^2 for the log to fit the class (default 0.8)")
    parser.add_argument("--internal", choices=("certified", "px4"), default="certified",
                        help="the internal controller's kind: the paper's certified class "
                        "(default) or PX4's controller built from the log's parameters")


#: units of the identified internal inputs ``v1`` (:data:`ioext_pin.flightlog.identify.CHANNELS`)
_CHANNEL_UNITS = {"d2f3": "N/s^2", "tau_x": "N m", "tau_y": "N m", "tau_z": "N m"}


@drawn_in_style
def _plot(path: Path, t: np.ndarray, logged: np.ndarray, model: np.ndarray,
          channels: Sequence[str], r2: dict[str, float]) -> Figure:
    """``fit.png``: per channel (rows) the logged and identified-model set-points (left) and
    their residual, logged minus model, with the channel's R^2 (right), each line decimated
    to its panel's pixel columns (:class:`ioext_pin.figures.PixelColumns`: every peak kept)."""
    from ioext_pin.figure_style import axis_label, save_figure
    from ioext_pin.figures import PixelColumns, agg_figure, axes_columns, axes_grid

    fig = agg_figure(figsize=(12, 8))
    axes = axes_grid(fig, len(channels), 2, sharex=True, width_ratios=(3, 2), left=0.8,
                     right=0.15, top=0.35, bottom=0.5, wgap=0.95, hgap=0.4)
    plot = PixelColumns(t, axes_columns(axes[0, 0])).plot      # the wider column's
    for i, c in enumerate(channels):
        unit = _CHANNEL_UNITS.get(c, "SI")
        fit, resid = axes[i]
        plot(fit, logged[:, i], lw=0.8, label="logged")
        plot(fit, model[:, i], "--", lw=0.8, label="identified model")
        fit.set_ylabel(axis_label(c, unit))
        plot(resid, logged[:, i] - model[:, i], lw=0.6, color="tab:red")
        resid.axhline(0.0, color="k", lw=0.6)
        resid.set_ylabel(axis_label(f"residual {c}", unit))
        resid.set_title(f"R² = {r2[c]:.4f}" if c in r2 else "", fontsize=8)   # as printed
    axes[0, 0].legend(loc="upper right", fontsize=8)     # "best" searches every sample
    for ax in axes[-1]:
        ax.set_xlabel("t [s] (since boot)")
    save_figure(fig, path)
    return fig


def _write_fit(out: Path, t: np.ndarray, logged: np.ndarray, model: np.ndarray,
               channels: Sequence[str], result: dict[str, object], r2: dict[str, float]) -> None:
    """``fit.png`` (with each channel's ``r2``), ``fit.npz`` (logged vs model per channel) and
    ``identify.json`` into ``out``; ``result["out"]`` set after the JSON file is written."""
    import numpy as np

    from ioext_pin.outputs import atomic_target, write_json

    with atomic_target(out / "fit.png") as tmp:
        _plot(tmp, t, logged, model, channels, r2)
    with atomic_target(out / "fit.npz") as tmp:
        np.savez_compressed(tmp, t=t, logged=logged, model=model, channels=np.array(channels))
    write_json(out / "identify.json", result)
    result["out"] = str(out)


def _run_px4(args: argparse.Namespace) -> int:
    """``--internal px4`` (:mod:`ioext_pin.flightlog.px4_identify`)."""
    import numpy as np

    from ioext_pin.flightlog.identify import R2_THRESHOLD, identification_data
    from ioext_pin.flightlog.px4_identify import CHANNELS, px4_identify
    from ioext_pin.flightlog.px4_log import px4_parameters_from_ulog
    from ioext_pin.flightlog.reader import read_ulog
    from ioext_pin.outputs import output_dir, prepare_output_dir, strict_json_dumps
    from ioext_pin.platforms.model import load_platform

    if args.out is not None:
        prepare_output_dir(args.out, force=args.force, create=False)
    platform = load_platform(args.platform)
    flight = read_ulog(args.file, platform, min_duration=args.min_duration, segment=args.segment)
    logged = px4_parameters_from_ulog(args.file)
    data = identification_data(flight.record, cutoff_hz=args.cutoff,
                               reference_cutoff_hz=args.reference_cutoff)
    ident, replay = px4_identify(data, logged, platform,
                                 thrust_full_scale=flight.record.thrust_full_scale,
                                 cutoff_hz=args.cutoff,
                                 r2_threshold=R2_THRESHOLD if args.r2_min is None else args.r2_min)
    result = {**ident.to_dict(),
              "log": {"file": str(args.file), "segment": flight.summary["segment_used"],
                      "topics_used": flight.summary["topics_used"]}}
    out = output_dir(args.out, NAME, Path(args.file).stem, force=args.force)
    _write_fit(out, data.t, np.column_stack([data.x1[:, 12], data.v1[:, 1:]]), replay,
               CHANNELS, result, {c: float(q["r2"]) for c, q in ident.fit.items()})
    if args.json:
        print(strict_json_dumps(result, indent=2))
    else:
        changed = logged.parameters.changed()
        lines = [f"log        {args.file}  ({ident.samples} samples scored)",
                 f"px4        {logged.parameters.to_dict()['release']} controller, "
                 f"{len(changed)} parameters changed from the defaults"
                 + (f"; not in the log (defaults): {', '.join(logged.missing)}"
                    if logged.missing else ""),
                 (f"mass       {ident.mass:.4g} kg (std {ident.mass_std:.2g}); hover thrust "
                  f"{ident.hover_thrust:.4f} (MPC_THR_HOVER "
                  f"{logged.parameters.get('MPC_THR_HOVER'):g})"),
                 "inertia    " + ", ".join(f"{n} {v:.4g} (std {e:.2g})" for n, v, e in
                                          zip(("Jxx", "Jyy", "Jzz"), ident.inertia,
                                              ident.inertia_std)) + " kg m^2",
                 f"{'channel':<10} {'scale':>10} {'rms':>12} {'R^2':>10}"]
        lines += [f"{c:<10} {q['scale']:10.4f} {q['rms']:12.4g} {q['r2']:10.4f}"
                  for c, q in ident.fit.items()]
        lines.append(("explains   " if ident.explains else "NO FIT     ") + ident.message)
        lines.append(f"wrote      {out}/identify.json, fit.png, fit.npz")
        print("\n".join(lines))
    return 0 if ident.explains else EXIT_NEGATIVE


def run(args: argparse.Namespace) -> int:
    require_log(args)
    if args.internal == "px4":
        return _run_px4(args)
    import numpy as np

    from ioext_pin.flightlog.identify import (
        CHANNELS,
        R2_THRESHOLD,
        compare_inertia,
        identification_data,
        identify,
    )
    from ioext_pin.flightlog.reader import read_ulog
    from ioext_pin.outputs import atomic_target, output_dir, prepare_output_dir, strict_json_dumps
    from ioext_pin.platforms.internal_file import write_model
    from ioext_pin.platforms.internal_model import ParametricController
    from ioext_pin.platforms.model import load_platform

    if args.out is not None:
        prepare_output_dir(args.out, force=args.force, create=False)
    platform = load_platform(args.platform)
    flight = read_ulog(args.file, platform, min_duration=args.min_duration, segment=args.segment)
    data = identification_data(flight.record, cutoff_hz=args.cutoff,
                               reference_cutoff_hz=args.reference_cutoff)
    estimate = identify(data, platform, inertia=args.inertia,
                        r2_threshold=R2_THRESHOLD if args.r2_min is None else args.r2_min)
    estimate, comparison = compare_inertia(data, platform, estimate)
    result = {**estimate.to_dict(),
              "log": {"file": str(args.file), "segment": flight.summary["segment_used"],
                      "topics_used": flight.summary["topics_used"]}}
    out = output_dir(args.out, NAME, Path(args.file).stem, force=args.force)
    seg = flight.segment
    with atomic_target(out / "internal_controller.toml") as tmp:
        write_model(tmp, estimate, log_file=str(args.file), segment=(seg.t0, seg.t1))
    pc = ParametricController.build(platform, inertia=args.inertia)
    n_model = len(pc.model_names)
    model = np.asarray(pc.fn.map(len(data.t))(data.x1.T, data.refs.T,
                                              estimate.values[n_model:],
                                              estimate.values[:n_model])).T
    _write_fit(out, data.t, data.v1, model, CHANNELS, result,
               {c: float(v["r2"]) for c, v in estimate.fit.items()})
    if args.json:
        print(strict_json_dumps(result, indent=2))
    else:
        seg = result["log"]["segment"]
        lines = [f"log        {args.file}  segment {seg['t0']:.2f} .. {seg['t1']:.2f} s, "
                 f"{estimate.samples} samples" + (f"; derived: {', '.join(estimate.derived)}"
                                                  if estimate.derived else ""),
                 f"{'parameter':<10} {'value':>12} {'std':>12}"]
        lines += [f"{n:<10} {v:12.6g} {s:12.3g}"
                  for n, v, s in zip(estimate.names, estimate.values, estimate.std)]
        lines += [f"{'channel':<10} {'rms':>12} {'R^2':>12}"]
        lines += [f"{c:<10} {q['rms']:12.4g} {q['r2']:12.4f}" for c, q in estimate.fit.items()]
        lines.append(f"inertia    {comparison.line()}")
        lines.append(("fit        " if estimate.fits else "NO FIT     ") + estimate.message)
        lines.append(f"wrote      {out}/internal_controller.toml, identify.json, "
                     "fit.png, fit.npz")
        print("\n".join(lines))
    return 0 if estimate.fits else EXIT_NEGATIVE

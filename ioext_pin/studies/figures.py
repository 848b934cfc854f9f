"""Presentation of simulation studies: the paper's figures (PNG) and one-screen summaries.

:func:`plot_run` (one run: outputs, references, thrusts; with :func:`shade_phase` it lives in
:mod:`ioext_pin.sim.run_figure`, as ``SimResult.plot``), :func:`plot_arm_run` (an aerial
manipulator's run: errors, joints, end effector), :func:`plot_robustness` /
:func:`robustness_figure` (the Scenario 1 figure),
:func:`plot_comparison` / :func:`comparison_figure` (runs side by side, contact phase shaded;
figures on their own Agg canvas, pyplot untouched), :func:`robustness_lines` and
:func:`contact_lines` (text). Data and statistics live in :mod:`ioext_pin.studies.paper` and
:mod:`ioext_pin.studies.statistics`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ioext_pin.figure_style import DPI, drawn_in_style, save_figure
from ioext_pin.sim.result import SimResult
from ioext_pin.sim.run_figure import plot_run, shade_phase

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ioext_pin.studies.paper import RobustnessStudy

__all__ = ["plot_run", "plot_arm_run", "plot_robustness", "robustness_figure", "plot_comparison",
           "comparison_figure", "shade_phase", "robustness_lines",
           "contact_lines", "seed_table_lines"]


#: resolution of the saved run figure (:func:`plot_run`)
_PLOT_DPI = DPI

#: |e| axis labels of the Scenario 1 figure, as the verification's figures name the errors
#: (plain text: mathtext is parsed anew for every figure)
_LABELS = {"vx": "e_vx [m/s]", "vy": "e_vy [m/s]", "vz": "e_vz [m/s]", "psi": "e_ψ [rad]",
           "phi": "e_φ [rad]", "theta": "e_θ [rad]"}


def plot_robustness(study: RobustnessStudy, out: str | Path) -> list[Path]:
    """The paper's Scenario 1 figure, one PNG per uncertainty (:func:`robustness_figure`):
    ``out/scenario1_mass.png``, ``out/scenario1_inertia.png``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for case in ("mass", "inertia"):
        path = out / f"scenario1_{case}.png"
        figure = robustness_figure(study, case)
        save_figure(figure, path)
        paths.append(path)
    return paths


@drawn_in_style
def robustness_figure(study: RobustnessStudy, case: str) -> Figure:
    """|e| over time under the ``case`` ("mass" or "inertia") mismatch: mean +- one std over
    the runs (blue solid with integral action, black dashed without, grey dotted nominal).
    |e| >= 0, so the band is clipped at 0 (the title says so)."""
    from ioext_pin.figures import agg_figure, axes_grid

    title = {"mass": "Mass uncertainty", "inertia": "Inertia uncertainty"}[case]
    fig = agg_figure(figsize=(10, 8))
    axes = axes_grid(fig, 3, 2, sharex=True, left=0.75, right=0.15, top=0.7, bottom=0.5,
                     wgap=0.85, hgap=0.2)
    integral_label = f"with integral ({', '.join(study.integral_outputs)})"
    for key, color, style, label in (
            (f"{case}/integral", "tab:blue", "-", integral_label),
            (f"{case}/no integral", "k", "--", "without integral"),
            ("nominal", "tab:gray", ":", "no mismatch, no integral")):
        agg = study.cases[key]
        for i, name in enumerate(study.output_names[:6]):
            ax = axes[i % 3, i // 3]
            m, s = agg["mean"][:, i], agg["std"][:, i]
            ax.plot(agg["t"], m, style, color=color, lw=1.2, label=label)
            if key != "nominal":
                ax.fill_between(agg["t"], np.clip(m - s, 0.0, None), m + s, color=color,
                                alpha=0.2, lw=0)
            ax.set_ylabel(_LABELS.get(name, name))
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    bound = study.bounds[case]
    symbol = "dm" if case == "mass" else "||dJ||"
    relation = "=" if study.draw == "fixed" else "<="
    direction = ", random direction per run" if case == "inertia" else ""
    fig.suptitle(f"Scenario 1, {title.lower()} ({symbol} {relation} {bound:g}{direction}, "
                 f"{study.runs} runs, seed {study.seed})\nmean ± std of |e| over the runs, "
                 f"band clipped at 0")
    return fig


def plot_comparison(results: Sequence[SimResult], path: str | Path, title: str,
                    force: float | None = None) -> Path:
    """Save :func:`comparison_figure` as a PNG at ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(comparison_figure(results, title, force), path)
    return path


def _column_title(run: SimResult, width: int = 60) -> str:
    """A run's column title: the controller and its status, wrapped to ``width`` characters
    and cut to two lines (the full status is in the run's JSON), so columns never overlap."""
    from ioext_pin.figures import two_lines

    return two_lines(f"{run.config.get('controller')}: {run.status}", width)


@drawn_in_style
def comparison_figure(results: Sequence[SimResult], title: str,
                      force: float | None = None) -> Figure:
    """Contact force, velocity, attitude, legacy and auxiliary rotor thrusts of several runs
    over time (one column per run, rows share their y axis), each run's contact phase shaded,
    thrust limits dashed red; ``force`` draws the force set-point (and its +-10 % band). A run
    whose auxiliary rotors stay at zero (the Quad) says so instead of drawing flat lines. Each
    line is decimated to its panel's pixel columns (:class:`ioext_pin.figures.PixelColumns`:
    every peak kept)."""
    from ioext_pin.figures import PixelColumns, agg_figure, axes_columns, axes_grid

    fig = agg_figure(figsize=(6 * len(results), 12))
    titles = [_column_title(r) for r in results]
    lines = max(title.count("\n") + 1 for title in titles)      # room for the column titles
    axes = axes_grid(fig, 5, len(results), sharex=True, sharey="row", left=0.8, right=1.5,
                     top=0.7 + 0.17 * lines, bottom=0.5, wgap=0.3, hgap=0.25)
    for col, r in enumerate(results):
        ax = axes[:, col]
        plot = PixelColumns(r.t, axes_columns(ax[0])).plot    # each line at pixel width
        plot(ax[0], r.contact_normal_force, "k", lw=0.8)
        if force is not None:
            ax[0].axhline(force, color="tab:red", lw=0.8)
            ax[0].axhspan(0.9 * force, 1.1 * force, color="tab:red", alpha=0.15)
        for name in ("vx", "vy", "vz"):
            i = r.output_names.index(name)
            line = plot(ax[1], r.y[:, i], lw=0.9, label=name)
            plot(ax[1], r.yd[:, i], "--", color=line.get_color(), lw=0.7)
        for i, name in ((6, "roll"), (7, "pitch"), (8, "yaw")):
            plot(ax[2], np.degrees(r.x[:, i]), lw=0.9, label=name)
        k = r.aux_thrust.shape[1]
        legacy = len(r.rotor_names) - k
        for j in range(legacy):
            plot(ax[3], r.rotor_thrust[:, j], lw=0.8, label=r.rotor_names[j])
        _limit_lines(ax[3], r.rotor_limits[:legacy])
        if not np.any(r.aux_thrust):
            ax[4].text(0.5, 0.5, "auxiliary rotors idle\n(not used by this controller)",
                       transform=ax[4].transAxes, ha="center", va="center", color="0.3")
        else:
            for j in range(k):
                line = plot(ax[4], r.aux_thrust[:, j], lw=0.9,
                            label=f"{r.rotor_names[-k + j]} applied" if r.rotor_names
                            else r.state_names[14 + j])
                if r.rotor_names:
                    plot(ax[4], r.rotor_thrust[:, legacy + j], ":", color=line.get_color(),
                         lw=0.8, label=f"{r.rotor_names[-k + j]} demanded")
        _limit_lines(ax[4], r.rotor_limits[legacy:])
        ax[4].set_xlabel("t [s]")
        ax[0].set_title(titles[col], fontsize=9)
        for a in ax:                                  # the grid: STYLE's
            shade_phase(a, r.t, r.in_contact)
    legends = []
    for row in axes:     # one legend per row, right of the last column (a fixed place:
        labelled = [a for a in row if a.get_legend_handles_labels()[0]]   # "best" costs ~0.5 s)
        if labelled:
            legends.append(row[-1].legend(*labelled[-1].get_legend_handles_labels(), fontsize=7,
                                          loc="upper left", bbox_to_anchor=(1.01, 1.0)))
    _room_on_the_right(fig, legends)
    for a, label in zip(axes[:, 0], ("|contact force| [N]", "velocity [m/s] (dashed: reference)",
                                     "attitude [deg]", "legacy rotor thrust [N]",
                                     "auxiliary thrust [N]")):
        a.set_ylabel(label)
    fig.suptitle(f"{title}\n(shaded: in contact; red dashed: thrust limits)")
    return fig


def _room_on_the_right(fig: Figure, legends: Sequence[Any], gap: float = 0.2) -> None:
    """The right margin set to the widest of ``legends`` (placed right of the axes; their
    texts measured, nothing else) plus ``gap`` inches."""
    renderer = fig.canvas.get_renderer()        # type: ignore[attr-defined]  # an Agg canvas
    widest = max((legend.get_window_extent(renderer).width for legend in legends), default=0.0)
    fig.subplots_adjust(right=1.0 - (widest / fig.dpi + gap) / fig.get_figwidth())


def _limit_lines(ax: Any, limits: np.ndarray) -> None:
    """Dashed red lines at the distinct thrust limits (N) of some rotors."""
    for value in np.unique(np.asarray(limits, dtype=float)):
        ax.axhline(value, color="tab:red", ls="--", lw=0.8)


def robustness_lines(report: dict[str, Any]) -> list[str]:
    """One-screen summary of :func:`~ioext_pin.studies.paper.robustness_report`."""
    b = report["bounds"]
    rel = "=" if report["draw"] == "fixed" else "<="
    names = list(next(iter(report["table"].values())))
    lines = [f"Scenario 1 robustness: {report['runs']} runs per case, seed {report['seed']}, "
             f"dm {rel} {b['mass']:g}, ||dJ|| {rel} {b['inertia']:g} ({report['draw']} draw; "
             f"Quad-IO, noise and perturbations as in the scenario; integral action on "
             f"{', '.join(report['integral_outputs'])})",
             f"{'case':<20} " + " ".join(f"{n:>17}" for n in names)]
    for case, rows in report["table"].items():
        lines.append(f"{case:<20} " + " ".join(f"{r['mean']:8.4f}+-{r['std']:<7.4f}"
                                               for r in rows.values()))
    lines.append("(time average of the mean |e| +- its std over the runs; m/s and rad)")
    lines.append(f"{'impact vs nominal':<20} " + " ".join(f"{n:>9}" for n in names))
    for case, rows in report["impact"].items():
        lines.append(f"{case:<20} " + " ".join(f"{v:+9.4f}" for v in rows.values()))
    bias = report["vz_bias"]
    if bias["simulated_mean_last_10s"] is not None:
        pred = bias.get("linear_prediction")
        lines.append(f"vz bias without integral (dm = {bias['mass_mismatch']:g}): "
                     f"{bias['simulated_mean_last_10s']:.3f} m/s simulated (mean |e| over the "
                     f"last 10 s)" + ("" if pred is None else
                                      f", {pred:.3f} m/s linear final-value prediction"))
    lines.append("statuses: " + ", ".join(
        f"{case}: {st['completed']}/{sum(st.values())} completed"
        for case, st in report["statuses"].items()))
    lines.append(f"wrote {len(report['files'])} files to {Path(report['files'][0]).parent} "
                 f"(every run: `ioext play {Path(report['files'][0]).parent} --run N` or "
                 f"`--worst`)")
    return lines


def _span(cell: dict[str, Any], fmt: str = ".2f") -> str:
    if cell["mean"] is None:
        return "-"
    return (f"{cell['mean']:{fmt}} [{cell['min']:{fmt}}, {cell['max']:{fmt}}]"
            + (f" ({cell['n']})" if "n" in cell else ""))


def seed_table_lines(study: dict[str, Any]) -> list[str]:
    """The multi-seed Scenario 2 table (:func:`~ioext_pin.studies.paper.contact_seed_study`):
    per variant and controller, mean [min, max] (number of runs with the value) over the
    seeds, then the noise-free run."""
    lines = [f"Scenario 2 over {study['seeds']} seeds ({study['first_seed']}.."
             f"{study['first_seed'] + study['seeds'] - 1}) + the noise-free run: mean [min, max] "
             f"(runs with a value)"]
    for variant, controllers in study["table"].items():
        for c, cell in controllers.items():
            t = cell["noise"]
            causes = ", ".join(f"{k} x{v}" for k, v in t["causes"].items()) or "none"
            rotors = ", ".join(
                f"{n} {r['peak_thrust']:.1f} N ({100 * r['mean_fraction_outside']:.0f} %)"
                for n, r in t["rotors"].items() if n.startswith("aux"))
            lines += [f"  {variant:<9} {c:<8} completed {t['completed']}/{t['runs']}, touched "
                      f"{t['touched']}, in contact at end {t['in_contact_at_end']}; failures: "
                      f"{causes}",
                      f"      first contact {_span(t['t_first_contact'])} s, failed runs ended "
                      f"{_span(t['t_failed'])} s, in contact after touching "
                      f"{_span(t['contact_fraction'])} of the time, peak force "
                      f"{_span(t['peak_contact_force'], '.0f')} N",
                      f"      max |roll| {_span(t['max_abs_roll_deg'], '.1f')}, |pitch| "
                      f"{_span(t['max_abs_pitch_deg'], '.1f')}, |yaw| "
                      f"{_span(t['max_abs_yaw_deg'], '.1f')} deg; aux peak (time outside): "
                      f"{rotors}"]
            nf = cell["noise_free"]
            touched = "-" if nf["t_first_contact"] is None else f"{nf['t_first_contact']:.2f}"
            lines.append(f"      noise-free: contact {touched} s, peak "
                         f"{nf['peak_contact_force']:.0f} N, max |roll| "
                         f"{nf['max_abs_roll_deg']:.1f} deg, {nf['status']}")
    return lines


def contact_lines(summary: dict[str, Any]) -> list[str]:
    """One-screen summary of :func:`~ioext_pin.studies.paper.contact_study`."""
    lines = [f"Scenario 2 (seed {summary['seed']}, internal gains "
             f"'{summary['internal_gains']}'): straight line into the wall"]
    for key, what in (("wall", ""), ("saturated", " (saturated)")):
        for row in summary[key]:
            touched = row["t_first_contact"]
            contact = "no contact" if touched is None else f"first contact {touched:.3f} s"
            aux = max((a for a in row["actuators"] if a["name"].startswith("aux")),
                      key=lambda a: abs(a["peak_thrust"]), default=None)
            thrust = ("" if aux is None else f", aux peak {aux['peak_thrust']:.1f} N "
                      f"({100 * aux['fraction_outside']:.0f} % outside)")
            lines.append(f"  {row['controller']:<8}{what} {contact}, peak "
                         f"{row['peak_contact_force']:.1f} N, max |roll| "
                         f"{row['max_abs_roll_deg']:.1f} deg{thrust}: {row['status']}")
    for key, what in (("force_task", ""), ("force_task_no_sensor", " (no force sensor)")):
        for m in summary.get(key, []):
            if m["t_first_contact"] is None:
                detail = "never touched the wall"
            elif m["mean_force"] is None:
                detail = (f"touched at {m['t_first_contact']:.2f} s, ended before the hold "
                          f"window (3 s after contact)")
            else:
                w0, w1 = m["hold_window_s"]
                detail = (f"F_n mean {m['mean_force']:.3f} N in [{m['min_force']:.3f}, "
                          f"{m['max_force']:.3f}] over t = {w0:.1f}..{w1:.1f} s (worst "
                          f"{100 * m['worst_relative_error']:.1f} %), settled "
                          f"{m['settling_time']:.2f} s after contact")
            lines.append(f"  force task{what} {m['controller']:<8} held={m['held']}: {detail}; "
                         f"max |roll| {m['max_roll_deg']:.2f}, |pitch| "
                         f"{m['max_pitch_deg']:.2f} deg; {m['status']}")
    if "seed_study" in summary:
        lines += seed_table_lines(summary["seed_study"])
    lines.append(f"wrote {len(summary['files'])} files to {Path(summary['files'][0]).parent}")
    return lines


@drawn_in_style
def plot_arm_run(result: SimResult, path: str | Path) -> Figure:
    """An aerial manipulator's run (:mod:`ioext_pin.sim.manipulator`): ``|y - yd|`` of every
    output on a log scale (m/s, rad, m), the joint angles ``q_ALIAS`` (rad) and the
    end-effector's world displacement from its start (m, references dashed where they are
    outputs). Saved to
    ``path`` from its own Agg canvas; returns the Figure."""
    from ioext_pin.figures import (
        PixelColumns,
        agg_figure,
        axes_columns,
        axes_grid,
        log_scale,
        two_lines,
    )

    fig = agg_figure(figsize=(11, 8))
    heading = two_lines(f"{result.config.get('scenario', '')} / arm: {result.status}", 110)
    axes = list(axes_grid(fig, 3, 1, sharex=True, left=0.85, right=0.15, bottom=0.5,
                          top=0.45 + 0.2 * heading.count("\n"), hgap=0.22)[:, 0])
    t, names = result.t, result.output_names
    line = PixelColumns(t, axes_columns(axes[0])).plot

    floor = 1e-12                       # exact zeros (the start) drawn at the floor
    for i, name in enumerate(names):
        line(axes[0], np.maximum(np.abs(result.errors[:, i]), floor), label=name)
    log_scale(axes[0])
    axes[0].set_ylabel("|y - yd|")
    for i, name in enumerate(result.state_names):
        if name.startswith("q_"):
            line(axes[1], result.x[:, i], label=name)
    axes[1].set_ylabel("joint angle (rad)")
    start = result.tip_position[0] if len(t) else np.zeros(3)
    for a, axis in enumerate("xyz"):
        drawn = line(axes[2], result.tip_position[:, a] - start[a], label=f"ee_p{axis}")
        if f"ee_p{axis}" in names:
            line(axes[2], result.yd[:, names.index(f"ee_p{axis}")] - start[a], "--",
                 color=drawn.get_color(), lw=0.8)
    axes[2].set_ylabel("end effector - start (m, world)")
    axes[2].set_xlabel("t (s)")
    for ax in axes:                                   # the grid: STYLE's
        ax.legend(loc="upper right", fontsize=8, ncol=3)
    fig.suptitle(heading)
    save_figure(fig, path, dpi=_PLOT_DPI)
    return fig

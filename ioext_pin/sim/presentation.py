"""Presentation of simulation studies: the paper's figures (PNG) and one-screen summaries.

:func:`plot_robustness` (the Scenario 1 figure), :func:`plot_comparison` (runs side by side,
contact phase shaded), :func:`shade_phase`, :func:`robustness_lines` and :func:`contact_lines`
(text). Data and statistics live in :mod:`ioext_pin.sim.studies` and
:mod:`ioext_pin.sim.statistics`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ioext_pin.sim.result import SimResult

if TYPE_CHECKING:
    from ioext_pin.sim.studies import RobustnessStudy

__all__ = ["plot_robustness", "plot_comparison", "shade_phase", "robustness_lines",
           "contact_lines", "seed_table_lines"]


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
                    ax.fill_between(agg["t"], m - s, m + s, color=color, alpha=0.2, lw=0)
                ax.set_ylabel(_LABELS.get(name, name))
        for ax in axes[-1]:
            ax.set_xlabel("t (s)")
        axes[0, 0].legend(loc="upper right", fontsize=8)
        bound = study.bounds[case]
        symbol = "dm" if case == "mass" else "||dJ||"
        relation = "=" if study.draw == "fixed" else "<="
        direction = ", random direction per run" if case == "inertia" else ""
        fig.suptitle(f"Scenario 1, {title.lower()} ({symbol} {relation} {bound:g}{direction}, "
                     f"{study.runs} runs, seed {study.seed}; mean +- std of |e|)")
        fig.tight_layout()
        path = out / f"scenario1_{case}.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        paths.append(path)
    return paths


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
        k = r.aux_thrust.shape[1]
        for j in range(k):
            line, = ax[3].plot(r.t, r.aux_thrust[:, j], lw=0.9,
                               label=f"{r.rotor_names[-k + j]} applied" if r.rotor_names
                               else r.state_names[14 + j])
            if r.rotor_names:
                ax[3].plot(r.t, r.rotor_thrust[:, len(r.rotor_names) - k + j], ":",
                           color=line.get_color(), lw=0.8, label=f"{r.rotor_names[-k + j]} "
                                                                  f"demanded")
        for lo, hi in {tuple(row) for row in r.rotor_limits[len(r.rotor_limits) - k:]}:
            for value in (lo, hi):
                ax[3].axhline(value, color="tab:red", ls="--", lw=0.8)
        ax[3].set_ylabel("auxiliary thrust (N; limits dashed red)")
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


def shade_phase(ax: Any, t: np.ndarray, mask: np.ndarray, color: str = "lightblue") -> None:
    """Shade the time intervals where ``mask`` is true on a matplotlib axis."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(int), 0]))
    for start, stop in zip(edges[::2], edges[1::2]):
        ax.axvspan(t[start], t[min(stop, len(t) - 1)], color=color, alpha=0.4, lw=0)


def robustness_lines(report: dict[str, Any]) -> list[str]:
    """One-screen summary of :func:`~ioext_pin.sim.studies.robustness_report`."""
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
    """The multi-seed Scenario 2 table (:func:`~ioext_pin.sim.studies.contact_seed_study`):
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
                      f"      first contact {_span(t['t_first_contact'])} s, diverged "
                      f"{_span(t['t_diverged'])} s, in contact after touching "
                      f"{_span(t['contact_fraction'])} of the time, peak force "
                      f"{_span(t['peak_contact_force'], '.0f')} N",
                      f"      max |roll| {_span(t['max_abs_roll_deg'], '.1f')}, |pitch| "
                      f"{_span(t['max_abs_pitch_deg'], '.1f')}, |yaw| "
                      f"{_span(t['max_abs_yaw_deg'], '.1f')} deg; aux peak (time outside): "
                      f"{rotors}"]
            nf = cell["noise_free"]
            touched = "-" if nf["t_first_contact"] is None else f"{nf['t_first_contact']:.2f}"
            lines.append(f"      noise-free: contact {touched} s, peak "
                         f"{nf['peak_contact_force']:.0f} N, max |roll| {nf['max_abs_roll_deg']:.1f} deg, {nf['status']}")
    return lines


def contact_lines(summary: dict[str, Any]) -> list[str]:
    """One-screen summary of :func:`~ioext_pin.sim.studies.contact_study`."""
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

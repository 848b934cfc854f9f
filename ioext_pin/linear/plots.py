"""Figures of the linear verification (matplotlib, Agg), written next to ``verify.json``.

File names are stable (the one-page report reads them): see :data:`FIGURES`. Figures are drawn
on :func:`ioext_pin.figures.agg_figure`: the caller's pyplot backend and state are never touched.
Axes sit on a grid with fixed margins in inches (:func:`ioext_pin.figures.axes_grid`), not
matplotlib's constrained layout, which measured every tick label of every axes on each save (~40 %
of the figures' CPU).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ioext_pin.figures import axes_grid, log_scale

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["FIGURES", "draw_figure", "write_figure", "write_figures", "imaginary_half_span",
           "write_arm_poles"]

#: file name -> what it shows
FIGURES = {
    "designed_responses.png": "designed error dynamics of vx, vz (integral action) and psi: "
                              "initial-error and step-disturbance responses, with and without "
                              "integral action",
    "poles.png": "designed poles vs eigenvalues of the exact linearization (hover and "
                 "Scenario-1 points), per loop",
    "mass_migration.png": "pole migration under mass mismatch dm in [-0.5, 0.5] and the largest "
                          "real part over |dm| < 0.95",
    "inertia_migration.png": "pole migration under inertia mismatch ||dJ|| <= 0.5 (seeded "
                             "directions)",
    "steady_state.png": "vz steady-state error under mass mismatch: predicted (linearization) "
                        "vs simulated",
    "zeros.png": "tip-velocity task: transmission zeros at hover, Quad vs Quad-IO, for the tool "
                 "tip and for tips moved vertically",
    "sensitivity.png": "input sensitivity at hover, per loop: singular values of D S(jw) D^-1 "
                       "(plant inputs scaled to commensurate units) and, dotted, the largest "
                       "one unscaled (its size mixes N/s^2 and N m)",
}
#: the mass mismatch is relative: the true mass is (1 + dm) times the model's
_DM_LABEL = "dm = m/m0 - 1 [-]"
#: the loops compared in every figure, one panel or line each
_LOOPS = ("quad-io", "quad-io+integral", "quad")
_LOOP_COLORS = {"quad-io": "tab:blue", "quad-io+integral": "tab:green", "quad": "tab:red"}
_UNITS = {"vx": "m/s", "vy": "m/s", "vz": "m/s", "psi": "rad", "phi": "rad", "theta": "rad"}
#: imaginary axis of a root plot spans at least this fraction of the largest |Re|, so that a
#: repeated real root split numerically (|Im| ~ 1e-5) reads as one root, not as a spread
_MIN_IMAG_SPAN = 0.1


def imaginary_half_span(roots: np.ndarray) -> float:
    """Half-height of the imaginary axis for ``roots`` (1/s): the largest |Im| with a margin,
    but at least :data:`_MIN_IMAG_SPAN` of the largest |Re| (and at least 1)."""
    roots = np.asarray(roots, dtype=complex).ravel()
    roots = roots[np.isfinite(roots)]
    if roots.size == 0:
        return 1.0
    return float(max(1.15 * np.abs(roots.imag).max(), _MIN_IMAG_SPAN * np.abs(roots.real).max(),
                     1.0))


def _imaginary_axis(ax: Any, *roots: np.ndarray) -> None:
    half = imaginary_half_span(np.concatenate([np.asarray(r, dtype=complex).ravel()
                                               for r in roots]))
    ax.set_ylim(-half, half)


def _responses(fig: Any, arrays: dict[str, Any]) -> None:
    t = np.linspace(0.0, 6.0, 601)
    shown = ("vx", "vz", "psi")              # vz: where the scenario's integral action acts
    axes = axes_grid(fig, 2, len(shown))
    for label in _LOOPS:
        designed = arrays[label]["responses"]
        names = designed.gains.output_names
        init = designed.initial(t)
        step = designed.step(t)
        for col, out in enumerate(shown):
            i = names.index(out)
            style = dict(color=_LOOP_COLORS[label], label=label)
            axes[0, col].plot(t, np.asarray(init.outputs)[i], **style)
            axes[1, col].plot(t, np.asarray(step.outputs)[i, i], **style)
            unit = _UNITS.get(out, "")
            axes[0, col].set_title(f"e_{out}: initial error 1 {unit}")
            axes[1, col].set_title(f"e_{out}: unit step disturbance on {out}^(r)")
            for row in (0, 1):
                axes[row, col].set_ylabel(f"e_{out} [{unit}]")
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("t [s]")
    axes[0, 0].legend(loc="upper right")          # initial-error responses decay from 1 there


def _poles(fig: Any, arrays: dict[str, Any]) -> None:
    axes = axes_grid(fig, 1, len(_LOOPS), wgap=0.7)[0]   # one Im label, left
    for ax, label in zip(axes, _LOOPS):
        data = arrays[label]
        for k, (poles, name) in enumerate(zip(data["points"], data["point_labels"])):
            ax.plot(poles.real, poles.imag, "o", ms=9 - k, mfc="none", alpha=0.7,
                    label=name if k < 2 else None)
        d = data["designed"]
        ax.plot(d.real, d.imag, "kx", ms=9, label="designed")
        _imaginary_axis(ax, d, *data["points"])
        ax.set_title(label)
        ax.locator_params(axis="x", nbins=6)        # tick labels of narrow spans stay apart
        ax.set_xlabel("Re [1/s]")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("Im [1/s]")
    axes[0].legend(fontsize=7)


def _mass(fig: Any, arrays: dict[str, Any]) -> None:
    axes = axes_grid(fig, 2, len(_LOOPS), right=1.05)
    _pole_migrations(axes[0], arrays, "mass_poles", "dm", "dm", "coolwarm", 10)
    for ax, label in zip(axes[1], _LOOPS):
        data = arrays[label]
        ax.plot(data["dm_extended"], data["max_re_extended"], color=_LOOP_COLORS[label])
        ax.axhline(0.0, color="k", lw=0.8)
        ax.axvspan(-0.5, 0.5, color="0.9")
        ax.set_xlabel(_DM_LABEL)
        ax.set_ylabel("max Re [1/s]")
        ax.grid(True, alpha=0.3)


def _pole_migrations(axes: np.ndarray, arrays: dict[str, Any], poles_key: str, values_key: str,
                     name: str, cmap: str, size: float) -> None:
    """One loop of :data:`_LOOPS` per axes: ``arrays[loop][poles_key]`` (..., n_values, n_poles)
    scattered coloured by ``arrays[loop][values_key]`` on one colour scale (one colorbar, named
    ``name``, right of the last axes); the designed poles as crosses."""
    from matplotlib.colors import Normalize

    values = [np.asarray(arrays[label][values_key], dtype=float) for label in _LOOPS]
    every = np.concatenate(values)               # empty where robustness was skipped (unstable)
    norm = Normalize(every.min(), every.max()) if every.size else Normalize()
    for ax, label, v in zip(axes, _LOOPS, values):
        poles, designed = arrays[label][poles_key], arrays[label]["designed"]
        colors = np.broadcast_to(v[:, None], poles.shape)
        sc = ax.scatter(poles.real.ravel(), poles.imag.ravel(), c=colors.ravel(), cmap=cmap,
                        norm=norm, s=size)
        ax.plot(designed.real, designed.imag, "kx")
        _imaginary_axis(ax, designed, poles)
        ax.set_title(f"{label}: poles vs {name}")
        ax.set_xlabel("Re [1/s]")
        ax.set_ylabel("Im [1/s]")
        ax.grid(True, alpha=0.3)
    if every.size:
        axes[-1].figure.colorbar(sc, cax=axes[-1].inset_axes((1.03, 0.0, 0.04, 1.0)), label=name)


def _inertia(fig: Any, arrays: dict[str, Any]) -> None:
    # inertia_poles: (seeded direction of dJ, ||dJ||, pole)
    _pole_migrations(axes_grid(fig, 1, len(_LOOPS), right=1.05)[0], arrays, "inertia_poles",
                     "norms", "||dJ||", "viridis", 8)


def _steady(fig: Any, arrays: dict[str, Any]) -> None:
    ax = axes_grid(fig, 1, 1)[0, 0]
    for label in _LOOPS:
        rows = arrays[label]["steady"]
        dm = [r["delta_m"] for r in rows]
        c = _LOOP_COLORS[label]
        ax.plot(dm, [r["predicted"] for r in rows], "-", color=c, label=f"{label} predicted")
        ax.plot(dm, [r["simulated"] for r in rows], "o", color=c, mfc="none",
                label=f"{label} simulated")
    ax.set_xlabel(f"mass mismatch {_DM_LABEL}")
    ax.set_ylabel("steady-state e_vz [m/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)


def _zeros(fig: Any, arrays: dict[str, Any]) -> None:
    zeros, sweep = arrays["zeros"], arrays["zeros_sweep"]
    axes = axes_grid(fig, 1, len(zeros))[0]
    for ax, (kind, z) in zip(axes, zeros.items()):
        tip = ", ".join(f"{v:g}" for v in z.tip)
        ax.plot(z.zeros.real, z.zeros.imag, "ko", ms=10, mfc="none",
                label=f"tip [{tip}]: {z.zeros.size} zeros")
        found = [z.zeros]
        for k, (dz, entry) in enumerate(sweep.items()):
            zz = entry[kind].zeros
            found.append(zz)
            ax.plot(zz.real, zz.imag, "os^v"[k % 4], label=f"tip z = {dz} m: {zz.size} zeros")
        if not any(np.size(f) for f in found):
            ax.text(0.5, 0.5, "no finite zeros\n(for every tip position)", transform=ax.transAxes,
                    ha="center", va="center", fontsize=12, color="0.3")
            ax.set_xlim(-1.0, 1.0)
        _imaginary_axis(ax, *found)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_title(f"{kind}: tip-velocity transmission zeros at hover")
        ax.set_xlabel("Re [1/s]")
        ax.set_ylabel("Im [1/s]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)


def _sensitivity(fig: Any, arrays: dict[str, Any]) -> None:
    from ioext_pin.formatting import format_number

    axes = axes_grid(fig, 1, len(_LOOPS))[0]
    for ax, label in zip(axes, _LOOPS):
        curves = arrays[label]["sensitivity"]
        c = _LOOP_COLORS[label]
        with np.errstate(divide="ignore"):
            db = {k: 20 * np.log10(np.asarray(curves[k], float)) for k in
                  ("unscaled", "scaled_max", "scaled_min")}
        ax.plot(curves["w"], db["scaled_max"], "-", color=c, label="σ_max, inputs scaled")
        ax.plot(curves["w"], db["scaled_min"], "--", color=c, label="σ_min, inputs scaled")
        ax.plot(curves["w"], db["unscaled"], ":", color="0.4", label="σ_max, unscaled")
        log_scale(ax, "x", minor_decades=10)        # the minor grid of a Bode plot
        ax.axhline(0.0, color="k", lw=0.8)
        peak = round(float(np.nanmax(db["scaled_max"])), 2)          # 0.01 dB is plenty
        ax.set_title(f"{label}: peak {format_number(peak)} dB scaled")
        ax.set_xlabel("w [rad/s]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_ylabel("singular value of S_input [dB]")


_WRITERS = {"designed_responses.png": (_responses, (14, 7)), "poles.png": (_poles, (14, 4.5)),
            "mass_migration.png": (_mass, (15, 8)), "inertia_migration.png": (_inertia, (15, 4.5)),
            "steady_state.png": (_steady, (7, 4.5)), "zeros.png": (_zeros, (10, 4.5)),
            "sensitivity.png": (_sensitivity, (15, 4.5))}


def draw_figure(name: str, arrays: dict[str, Any]) -> Figure:
    """The figure ``name`` (a key of :data:`FIGURES`) of ``arrays`` (from
    :func:`~ioext_pin.linear.verification.verify`), drawn but not saved."""
    from ioext_pin.figure_style import styled
    from ioext_pin.figures import agg_figure

    draw, size = _WRITERS[name]
    with styled():                 # titles at a fixed height (STYLE): no tick labels measured
        fig = agg_figure(figsize=size)
        draw(fig, arrays)
    return fig


def write_figure(name: str, arrays: dict[str, Any], out: Path) -> Path:
    """Write the figure ``name`` (a key of :data:`FIGURES`) into ``out``; returns its path."""
    from ioext_pin.figure_style import save_figure

    path = Path(out) / name
    save_figure(draw_figure(name, arrays), path)
    return path


def write_figures(arrays: dict[str, Any], out: Path) -> list[Path]:
    """Write every figure of :data:`FIGURES` into ``out``; returns the paths."""
    return [write_figure(name, arrays, out) for name in FIGURES]


def write_arm_poles(designed: np.ndarray, poles: np.ndarray, zero_dynamics: np.ndarray,
                    path: Path, title: str) -> Path:
    """An aerial manipulator's hover poles (:mod:`ioext_pin.linear.arm`; 1/s): the designed
    error poles (crosses), every closed-loop eigenvalue (circles), the zero dynamics
    (squares), written to ``path`` (PNG)."""
    from ioext_pin.figure_style import save_figure, styled
    from ioext_pin.figures import agg_figure

    with styled():
        fig = agg_figure(figsize=(7, 5))
        ax = axes_grid(fig, 1, 1)[0, 0]
        ax.plot(poles.real, poles.imag, "o", mfc="none", ms=9, label="closed loop (Pinocchio)")
        ax.plot(designed.real, designed.imag, "x", color="k", ms=7, label="designed")
        ax.plot(zero_dynamics.real, zero_dynamics.imag, "s", mfc="none", color="tab:red", ms=11,
                label="zero dynamics")
        ax.axvline(0.0, color="grey", lw=0.8)
        _imaginary_axis(ax, poles, designed)
        ax.set_xlabel("Re (1/s)")
        ax.set_ylabel("Im (1/s)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
        ax.set_title(title, fontsize=9)
    save_figure(fig, path)
    return path

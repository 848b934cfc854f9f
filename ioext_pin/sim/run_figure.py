"""The figure of one run: tracked outputs over their references, contact force, thrusts.

:func:`plot_run` is :meth:`ioext_pin.sim.result.SimResult.plot` and the ``run.png`` of ``ioext
simulate`` (drawn in :data:`ioext_pin.figure_style.STYLE`, ``name [unit]`` on every axis);
:func:`shade_phase` shades a phase (the contact) on an axis. The figures of studies (several
runs) are one layer up, in :mod:`ioext_pin.studies.figures`.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ioext_pin.figure_style import DPI, drawn_in_style, save_figure

if TYPE_CHECKING:
    from ioext_pin.sim.result import SimResult

__all__ = ["plot_run", "shade_phase"]

#: resolution of the saved run figure (:func:`plot_run`)
_PLOT_DPI = DPI


def shade_phase(ax: Any, t: np.ndarray, mask: np.ndarray, color: str = "lightblue") -> None:
    """Shade the time intervals where ``mask`` is true on a matplotlib axis."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(int), 0]))
    for start, stop in zip(edges[::2], edges[1::2]):
        ax.axvspan(t[start], t[min(stop, len(t) - 1)], color=color, alpha=0.4, lw=0)



@drawn_in_style
def plot_run(result: SimResult, path: str | Path | None = None, *,
             title: str | None = None) -> Any:
    """A run's tracked outputs vs their references (velocities in m/s; φ, θ, ψ in deg), the
    contact force (N; only when the run has a wall) and the auxiliary thrusts (N, limits dashed),
    the contact phase shaded. Returns the matplotlib Figure; with ``path`` it is drawn on
    its own Agg canvas and saved (pyplot and the caller's backend are not touched), each
    line decimated to the picture's pixel columns (:func:`ioext_pin.figures.column_extrema`:
    every peak kept, a cost independent of the duration); without it comes from pyplot
    with every sample (``plt.show()`` displays it, zoomable)."""
    from ioext_pin.figures import column_extrema

    wall = bool(result.config.get("wall"))
    size = (11, 9 if wall else 7)
    if path is None:
        import matplotlib.pyplot as plt
        fig = plt.figure(figsize=size)
    else:
        from ioext_pin.figures import agg_figure
        fig = agg_figure(figsize=size)
    axes = list(fig.subplots(4 if wall else 3, 1, sharex=True))
    t, names = result.t, result.output_names
    columns = int(size[0] * _PLOT_DPI)

    def line(ax: Any, y: np.ndarray, *style: str, **kwargs: Any) -> Any:
        keep = column_extrema(t, y, columns) if path is not None else slice(None)
        return ax.plot(t[keep], y[keep], *style, **kwargs)[0]

    for name in ("vx", "vy", "vz"):
        i = names.index(name)
        drawn = line(axes[0], result.y[:, i], label=name)
        line(axes[0], result.yd[:, i], "--", color=drawn.get_color(), lw=0.8)
    axes[0].set_ylabel("velocity [m/s]")
    for name in ("phi", "theta", "psi"):
        if name in names:                 # a tracked output: drawn with its reference
            i = names.index(name)
            drawn = line(axes[1], np.degrees(result.y[:, i]), label=name)
            line(axes[1], np.degrees(result.yd[:, i]), "--", color=drawn.get_color(), lw=0.8)
        else:
            line(axes[1], np.degrees(result.x[:, result.state_names.index(name)]),
                 label=f"{name} (not tracked)")
    axes[1].set_ylabel("attitude [deg]")
    if wall:
        line(axes[2], result.contact_normal_force, color="k")
        axes[2].set_ylabel("|contact force| [N]")
    ax = axes[-1]
    k = result.aux_thrust.shape[1]
    aux_names = (result.rotor_names[len(result.rotor_names) - k:] if result.rotor_names
                 else result.state_names[14:14 + k])
    for i, name in enumerate(aux_names):
        line(ax, result.aux_thrust[:, i], label=name)
    for value in np.unique(result.rotor_limits[len(result.rotor_limits) - k:]):
        ax.axhline(value, color="tab:red", ls="--", lw=0.8)
    ax.set_ylabel("auxiliary thrust [N]")
    ax.set_xlabel("t [s]")
    for a in axes:
        a.grid(True, alpha=0.3)
        if (a is not axes[2] or not wall) and a.get_legend_handles_labels()[0]:
            a.legend(loc="upper right", fontsize=8)   # "best" searches every sample
        if result.in_contact.any():
            shade_phase(a, t, result.in_contact)
    axes[0].set_title("dashed: references; red dashed: thrust limits", fontsize=8)
    fig.suptitle(title or f"{result.config.get('scenario', '')} / "
                          f"{result.config.get('controller', '')}: {result.status}")
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path, dpi=_PLOT_DPI)
    return fig

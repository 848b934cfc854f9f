"""The figure of one run: tracked outputs over their references, contact force, thrusts.

:func:`plot_run` is :meth:`ioext_pin.sim.result.SimResult.plot` and the ``run.png`` of ``ioext
simulate`` (drawn in :data:`ioext_pin.figure_style.STYLE`, ``name [unit]`` on every axis);
:func:`shade_phase` shades a phase (the contact) on an axis. :class:`RunFigureStream` gathers
what the saved figure draws while the run proceeds (a sink of the simulator's blocks,
:meth:`ioext_pin.sim.simulation.Simulator.run`), so the figure of a long run costs its width,
not its duration. The figures of studies (several runs) are one layer up, in
:mod:`ioext_pin.studies.figures`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ioext_pin.figure_style import DPI, drawn_in_style, save_figure
from ioext_pin.sim.result import force_magnitude

if TYPE_CHECKING:
    from ioext_pin.figures import StreamedColumns
    from ioext_pin.sim.result import RecordLayout, SimResult

__all__ = ["plot_run", "shade_phase", "phase_edges", "RunFigureStream"]

#: resolution of the saved run figure (:func:`plot_run`)
_PLOT_DPI = DPI
#: width of the run figure (inches)
_WIDTH = 11


def phase_edges(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The intervals where ``mask`` (N,) is true: first sample indices and one past the last."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(int), 0]))
    return edges[::2], edges[1::2]


def _shade(ax: Any, t: np.ndarray, starts: np.ndarray, stops: np.ndarray,
           color: str = "lightblue") -> None:
    """Shade ``t[start] .. t[stop]`` (the last sample at most) of every interval over the
    axes' height: one collection of rectangles (x in data, y in axes coordinates), not a
    patch per interval, each of which would update the data limits when added."""
    if not len(starts):
        return
    from matplotlib.collections import PolyCollection

    x0, x1 = t[starts], t[np.minimum(stops, len(t) - 1)]
    low, high = np.zeros_like(x0), np.ones_like(x0)
    corners = np.stack([np.column_stack(c) for c in ((x0, low), (x0, high), (x1, high),
                                                     (x1, low))], axis=1)   # (k, 4, 2)
    ax.add_collection(PolyCollection(list(corners), facecolors=color, alpha=0.4, linewidths=0,
                                     transform=ax.get_xaxis_transform()), autolim=False)


def shade_phase(ax: Any, t: np.ndarray, mask: np.ndarray, color: str = "lightblue") -> None:
    """Shade the time intervals where ``mask`` is true on a matplotlib axis."""
    _shade(ax, t, *phase_edges(mask), color=color)


@dataclass(frozen=True)
class _Series:
    """One line of the run figure: on panel ``axis``, the column ``column`` of ``field``
    (``y``, ``yd``, ``aux_thrust``, ``x`` the state, ``force`` the contact force's magnitude),
    in degrees when ``degrees``; ``dashed``: a reference, in the colour of the line before."""

    axis: int
    field: str
    column: int = 0
    label: str | None = None
    degrees: bool = False
    dashed: bool = False
    color: str | None = None

    def values(self, x: np.ndarray, field: Callable[[str], np.ndarray]) -> np.ndarray:
        """Its samples from the states ``x`` (m, n) and the recorded fields ``field(name)``."""
        value = (force_magnitude(field("contact_force")) if self.field == "force" else
                 x[:, self.column] if self.field == "x" else field(self.field)[:, self.column])
        return np.degrees(value) if self.degrees else value


def _series(output_names: Sequence[str], state_names: Sequence[str],
            rotor_names: Sequence[str], k: int, wall: bool) -> list[_Series]:
    """The lines of the run figure, panel by panel (``k`` auxiliary rotors)."""
    out = []
    for name in ("vx", "vy", "vz"):
        i = output_names.index(name)
        out += [_Series(0, "y", i, name), _Series(0, "yd", i, dashed=True)]
    for name in ("phi", "theta", "psi"):
        if name in output_names:               # a tracked output: drawn with its reference
            i = output_names.index(name)
            out += [_Series(1, "y", i, name, True), _Series(1, "yd", i, degrees=True,
                                                            dashed=True)]
        else:
            out.append(_Series(1, "x", state_names.index(name), f"{name} (not tracked)", True))
    if wall:
        out.append(_Series(2, "force", color="k"))
    aux_names = (rotor_names[len(rotor_names) - k:] if rotor_names
                 else state_names[14:14 + k])
    out += [_Series(3 if wall else 2, "aux_thrust", i, name) for i, name in enumerate(aux_names)]
    return out


def _figure_size(wall: bool) -> tuple[int, int]:
    return (_WIDTH, 9 if wall else 7)


class RunFigureStream:
    """What the saved :func:`plot_run` figure draws, gathered block by block while a run
    proceeds (:meth:`~ioext_pin.sim.simulation.Simulator.run` calls :meth:`begin`, then this
    object with every block, then :meth:`finish`): per line the pixel columns' extrema
    (:class:`ioext_pin.figures.StreamedColumns`, the derived lines -- degrees, the contact
    force's magnitude -- computed per block) and the contact phase's intervals. A block is
    taken in only once the next one arrives or :meth:`finish` says how many samples the run
    kept (a run stopped by a bad sample keeps the rows before it)."""

    def __init__(self) -> None:
        self.rows = 0
        self.series: list[_Series] = []
        self._columns: StreamedColumns | None = None
        self._fields: dict[str, slice] = {}
        self._pending: tuple[int, np.ndarray] | None = None
        self._inside = False
        self._edges: tuple[list[int], list[int]] = ([], [])

    def begin(self, times: np.ndarray, layout: RecordLayout, output_names: Sequence[str],
              state_names: Sequence[str], rotor_names: Sequence[str], wall: bool) -> None:
        """A run of the sample times ``times`` (s) begins, its records laid out as ``layout``."""
        from ioext_pin.figures import StreamedColumns

        self.series = _series(output_names, state_names, rotor_names, layout.k, wall)
        self._fields = layout.slices
        self._columns = StreamedColumns(times, int(_WIDTH * _PLOT_DPI), len(self.series))

    def __call__(self, offset: int, xs: np.ndarray, recs: np.ndarray) -> None:
        """One block: ``xs`` (m, n...) its states, ``recs`` its records, from sample
        ``offset`` (the simulator's reusable buffers: read here, not kept)."""
        self._take()
        force = force_magnitude(recs[:, self._fields["contact_force"]])
        self._pending = offset, np.stack(                    # (lines + 1, m); |F| once
            [force if s.field == "force" else
             s.values(xs, lambda name: recs[:, self._fields[name]]) for s in self.series]
            + [force])

    def finish(self, rows: int) -> None:
        """The run kept its first ``rows`` samples."""
        self._take(rows)
        if self._inside:
            self._edges[1].append(self.rows)
            self._inside = False

    def _take(self, rows: int | None = None) -> None:
        """Take in the pending block (up to sample ``rows``)."""
        if self._pending is None:
            return
        assert self._columns is not None
        offset, block = self._pending
        self._pending = None
        block = block[:, :None if rows is None else max(0, rows - offset)]
        self._columns.add(offset, block[:-1])
        mask = block[-1] > 0.0
        change = np.flatnonzero(np.diff(np.r_[int(self._inside), mask.astype(int)]))
        for i in change:
            self._edges[0 if mask[i] else 1].append(offset + int(i))
        if len(mask):
            self._inside = bool(mask[-1])
        self.rows = offset + len(mask)

    def picks(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per line of :attr:`series`: the sample indices drawn and the line's values there."""
        assert self._columns is not None
        return self._columns.picks()

    def phases(self) -> tuple[np.ndarray, np.ndarray]:
        """The contact intervals (:func:`phase_edges` of the kept samples)."""
        return np.array(self._edges[0], dtype=np.intp), np.array(self._edges[1], dtype=np.intp)


@drawn_in_style
def plot_run(result: SimResult, path: str | Path | None = None, *,
             title: str | None = None, streamed: RunFigureStream | None = None) -> Any:
    """A run's tracked outputs vs their references (velocities in m/s; φ, θ, ψ in deg), the
    contact force (N; only when the run has a wall) and the auxiliary thrusts (N, limits dashed),
    the contact phase shaded. Returns the matplotlib Figure; with ``path`` it is drawn on
    its own Agg canvas and saved (pyplot and the caller's backend are not touched), each
    line decimated to the picture's pixel columns (:func:`ioext_pin.figures.column_extrema`:
    every peak kept, a cost independent of the duration) -- taken from ``streamed`` (gathered
    while this run proceeded) when it holds every sample of the result, without reading the
    samples again; without ``path`` it comes from pyplot with every sample (``plt.show()``
    displays it, zoomable)."""
    from ioext_pin.figures import PixelColumns, axes_grid, two_lines

    wall = bool(result.config.get("wall"))
    size = _figure_size(wall)
    if path is None:
        import matplotlib.pyplot as plt
        fig = plt.figure(figsize=size)
    else:
        from ioext_pin.figures import agg_figure
        fig = agg_figure(figsize=size)
    heading = two_lines(title or f"{result.config.get('scenario', '')} / "
                                 f"{result.config.get('controller', '')}: {result.status}", 110)
    axes = list(axes_grid(fig, 4 if wall else 3, 1, sharex=True, bottom=0.5, right=0.15,
                          top=0.62 + 0.2 * heading.count("\n"), hgap=0.22)[:, 0])
    t = result.t
    columns = int(size[0] * _PLOT_DPI)
    series = _series(result.output_names, result.state_names, result.rotor_names,
                     result.aux_thrust.shape[1], wall)
    picks: list[tuple[Any, np.ndarray]]           # per line: sample indices, values
    if (path is not None and streamed is not None and streamed.rows == len(t)
            and streamed.series == series and len(t) > 4 * columns):
        picks = list(streamed.picks())
        starts, stops = streamed.phases()
    else:
        keep = PixelColumns(t, columns) if path is not None else None
        picks = []
        for s in series:
            value = s.values(result.x, lambda name: getattr(result, name))
            index = slice(None) if keep is None else keep.extrema(value)
            picks.append((index, value[index]))
        starts, stops = phase_edges(result.in_contact)
    drawn = None
    for s, (index, value) in zip(series, picks):
        style = ("--",) if s.dashed else ()
        colour = drawn.get_color() if s.dashed and drawn is not None else s.color
        line = axes[s.axis].plot(t[index], value, *style, color=colour,
                                 lw=0.8 if s.dashed else None, label=s.label)[0]
        drawn = drawn if s.dashed else line
    axes[0].set_ylabel("velocity [m/s]")
    axes[1].set_ylabel("attitude [deg]")
    if wall:
        axes[2].set_ylabel("|contact force| [N]")
    ax = axes[-1]
    k = result.aux_thrust.shape[1]
    for value in np.unique(result.rotor_limits[len(result.rotor_limits) - k:]):
        ax.axhline(value, color="tab:red", ls="--", lw=0.8)
    ax.set_ylabel("auxiliary thrust [N]")
    ax.set_xlabel("t [s]")
    for a in axes:                                    # the grid: STYLE's
        if (a is not axes[2] or not wall) and a.get_legend_handles_labels()[0]:
            a.legend(loc="upper right", fontsize=8)   # "best" searches every sample
        if len(starts):
            _shade(a, t, starts, stops)
    axes[0].set_title("dashed: references; red dashed: thrust limits", fontsize=8)
    fig.suptitle(heading)
    if path is not None:
        save_figure(fig, path, dpi=_PLOT_DPI)
    return fig

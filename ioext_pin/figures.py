"""Figures for files without touching the caller's matplotlib state.

:func:`agg_figure` is a :class:`matplotlib.figure.Figure` on its own Agg canvas: it never goes
through pyplot, so saving a picture neither switches the backend (``matplotlib.use``) of an
interactive session nor leaves figures open in pyplot's registry. :func:`axes_grid` places its
axes with fixed margins in inches, laid out once, so that saving it draws it once (no tight or
constrained layout measuring every tick label first), with ticks only inside the view (each
tick is a set of artists made at the first draw); :func:`log_scale` labels a log axis in
Unicode (matplotlib parses its mathtext labels anew for every figure); :func:`two_lines` keeps
a title to two lines.

:func:`column_extrema` decimates a long time series to the pixel columns of its figure: per
column the samples of its minimum and maximum (in time order), so a line drawn through them
covers the same pixels as the full series and every peak survives, at a cost (drawing, file
size) set by the figure's width instead of the run's duration. :class:`PixelColumns` splits
one time axis into its columns once for all the series drawn against it
(:meth:`PixelColumns.plot` draws one; :func:`axes_columns` gives an axes' width in columns);
:class:`StreamedColumns` computes the same picks while a run proceeds, block by block, from
the time span known in advance, so the figure of a long run never reads its samples again.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["agg_figure", "axes_grid", "axes_columns", "log_scale", "two_lines",
           "PixelColumns", "StreamedColumns", "column_extrema"]


#: at most this many intervals between the major ticks of a linear x / y axis of
#: :func:`axes_grid` (each tick is a set of matplotlib artists made when first drawn)
XTICK_BINS = 7
YTICK_BINS = 6


@functools.cache
def _in_view_locator() -> Any:
    """The locator class of :func:`axes_grid` (made once matplotlib is imported: importing
    this module does not import it)."""
    from matplotlib.ticker import MaxNLocator

    class InViewLocator(MaxNLocator):
        """Matplotlib's default ticks (steps 1, 2, 2.5, 5, 10) at most ``nbins`` intervals
        apart, without the ticks beyond the view (matplotlib makes and then hides one on
        each side)."""

        def __init__(self, nbins: int) -> None:
            super().__init__(nbins=nbins, steps=[1, 2, 2.5, 5, 10])

        def __call__(self) -> Any:
            locs = np.asarray(super().__call__())
            assert self.axis is not None                      # set when installed
            low, high = sorted(self.axis.get_view_interval())
            slack = 1e-10 * (high - low)
            return locs[(locs >= low - slack) & (locs <= high + slack)]

    return InViewLocator


_SUPERSCRIPTS = str.maketrans("0123456789-+.", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻⁺·")


def _unicode_label(label: str) -> str:
    """A mathtext tick label of matplotlib's log formatters (``$\\mathdefault{2\\times10^{-3}}$``)
    in plain Unicode (``2×10⁻³``); any other label unchanged."""
    import re

    match = re.fullmatch(r"\$\\mathdefault\{(.*)\}\$", label)
    if match is None:
        return label
    body = match.group(1).replace("\\times", "×").replace("-", "−")
    return re.sub(r"\^\{([^}]*)\}", lambda m: m.group(1).replace("−", "-").translate(
        _SUPERSCRIPTS), body)


@functools.cache
def _unicode_log_formatter() -> Any:
    """The tick formatter class of :func:`log_scale` (made once matplotlib is imported)."""
    from matplotlib.ticker import LogFormatterSciNotation

    class UnicodeLogFormatter(LogFormatterSciNotation):
        """Matplotlib's log-axis labels (decades, and the minor ticks of a short span), as
        text, not mathtext: matplotlib parses mathtext anew for every figure's renderer."""

        def __call__(self, x: float, pos: int | None = None) -> str:
            return _unicode_label(super().__call__(x, pos))

    return UnicodeLogFormatter


#: a log axis spanning more decades than this has no minor ticks by default (their marks
#: would crowd; matplotlib's own limit is 10)
MINOR_LOG_DECADES = 3


@functools.cache
def _in_view_log_locator() -> Any:
    """The log locator class of :func:`log_scale` (made once matplotlib is imported)."""
    from matplotlib.ticker import LogLocator

    class InViewLogLocator(LogLocator):
        """Matplotlib's log ticks (``subs``: ``(1.0,)`` decades, ``"auto"`` the minor ticks
        between them) inside the view only, and none over more than ``decades`` decades."""

        def __init__(self, subs: Any, decades: float = float("inf")) -> None:
            super().__init__(subs=subs)
            self.decades = decades

        def __call__(self) -> Any:
            assert self.axis is not None                      # set when installed
            low, high = sorted(self.axis.get_view_interval())
            if low > 0 and np.log10(high / low) > self.decades:
                return np.zeros(0)
            locs = np.asarray(super().__call__())
            return locs[(locs >= low * (1 - 1e-10)) & (locs <= high * (1 + 1e-10))]

    return InViewLogLocator


def log_scale(ax: Any, which: str = "y", minor_decades: float = MINOR_LOG_DECADES) -> None:
    """Put the ``which`` (``"x"`` or ``"y"``) axis of ``ax`` on a log scale labelled in
    Unicode (``10⁻³``, ``2×10⁻³``): matplotlib's decades and, on a span of at most
    ``minor_decades`` decades, the ticks between them, only those in view."""
    getattr(ax, f"set_{which}scale")("log")
    axis, formatter, locator = (getattr(ax, f"{which}axis"), _unicode_log_formatter(),
                                _in_view_log_locator())
    axis.set_major_locator(locator((1.0,)))
    axis.set_minor_locator(locator("auto", minor_decades))
    axis.set_major_formatter(formatter())
    axis.set_minor_formatter(formatter(labelOnlyBase=False))


def agg_figure(**kwargs: Any) -> Figure:
    """A figure (``kwargs`` passed to :class:`~matplotlib.figure.Figure`) with an Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


def axes_grid(fig: Figure, nrows: int, ncols: int, *, left: float = 0.85, right: float = 0.2,
              bottom: float = 0.55, top: float = 0.35, wgap: float = 1.0, hgap: float = 0.75,
              width_ratios: Sequence[float] | None = None, **subplots: Any) -> np.ndarray:
    """``(nrows, ncols)`` axes on ``fig`` with fixed margins (``left`` .. ``top``) and gaps
    between axes (``wgap``, ``hgap``) in inches: room for tick labels, axis labels, titles,
    legends and colorbars laid out once, instead of matplotlib's tight or constrained layout,
    which measure every tick label of every axes (a draw without rendering) before each save.
    ``width_ratios`` of the columns (the gaps stay fixed); ``subplots`` (``sharex``,
    ``sharey``) passed to :meth:`~matplotlib.figure.Figure.subplots`."""
    width, height = fig.get_size_inches()
    axes_width = (width - left - right - (ncols - 1) * wgap) / ncols     # their mean
    axes_height = (height - bottom - top - (nrows - 1) * hgap) / nrows
    axes = fig.subplots(nrows, ncols, squeeze=False, **subplots, gridspec_kw=dict(
        left=left / width, right=1.0 - right / width, bottom=bottom / height,
        top=1.0 - top / height, wspace=wgap / axes_width, hspace=hgap / axes_height,
        width_ratios=width_ratios))
    locator = _in_view_locator()
    for ax in axes.ravel():
        ax.xaxis.set_major_locator(locator(XTICK_BINS))
        ax.yaxis.set_major_locator(locator(YTICK_BINS))
    return axes


def two_lines(text: str, width: int) -> str:
    """``text`` wrapped to ``width`` characters and cut to two lines (`` ...`` marks the cut):
    a title that never runs off its figure or into its neighbour's."""
    import textwrap

    lines = textwrap.wrap(text, width)
    return "\n".join(lines[:2]) + (" ..." if len(lines) > 2 else "")


def axes_columns(ax: Any) -> int:
    """The pixel columns of the axes ``ax``: its width at its figure's dpi."""
    fig = ax.get_figure()
    return max(1, round(ax.get_position().width * fig.get_figwidth() * fig.dpi))


class PixelColumns:
    """The samples of one time axis split into the ``columns`` pixel columns of a figure
    (consecutive runs of equal time span), computed once for every series drawn against it.

    Parameters
    ----------
    t : (N,) sample times, non-decreasing (any unit).
    columns : pixel columns of the time axis (> 0).
    """

    def __init__(self, t: np.ndarray, columns: int) -> None:
        self.t = t
        n = self.n = len(t)
        self.starts = self.stops = np.zeros(0, dtype=np.intp)
        if n <= 4 * columns or n < 2:            # every sample kept
            return
        span = t[-1] - t[0]
        column = (np.zeros(n, dtype=np.intp) if span <= 0 else
                  np.minimum(((t - t[0]) * (columns / span)).astype(np.intp), columns - 1))
        self.starts = np.flatnonzero(np.r_[True, column[1:] != column[:-1]])
        self.stops = np.r_[self.starts[1:], n]
        self.lengths = self.stops - self.starts

    def extrema(self, y: np.ndarray) -> np.ndarray:
        """Indices of the samples of ``y`` (N,) the figure needs: per column the first and last
        sample, and those of the minimum and maximum (NaN ignored), sorted and unique (all
        indices when the series is not longer than ~4 columns)."""
        if not len(self.starts):
            return np.arange(self.n)
        values = np.asarray(y, dtype=float)
        picks = [self.starts, self.stops - 1] + [self._first(np.equal(values, np.repeat(
            reduce.reduceat(values, self.starts), self.lengths))) for reduce in (np.fmin, np.fmax)]
        return np.unique(np.concatenate(picks))

    def plot(self, ax: Any, y: np.ndarray, *style: Any, **kwargs: Any) -> Any:
        """``ax.plot(t, y, *style, **kwargs)`` of the samples of ``y`` (N,) the columns need
        (:meth:`extrema`); returns the line."""
        keep = self.extrema(y)
        return ax.plot(self.t[keep], np.asarray(y)[keep], *style, **kwargs)[0]

    def _first(self, hit: np.ndarray) -> np.ndarray:
        """Per column the index of its first True sample of ``hit`` (columns without one: none)."""
        where = np.flatnonzero(hit)
        owner = np.searchsorted(self.starts, where, side="right") - 1
        return where[np.r_[True, owner[1:] != owner[:-1]]] if len(where) else where


def column_extrema(t: np.ndarray, y: np.ndarray, columns: int) -> np.ndarray:
    """Indices of the samples of ``y`` that a figure ``columns`` pixels wide needs
    (:meth:`PixelColumns.extrema`; draw several series against one ``t`` through one
    :class:`PixelColumns`).

    Parameters
    ----------
    t : (N,) sample times, non-decreasing (any unit).
    y : (N,) the series.
    columns : pixel columns of the time axis (> 0).
    """
    return PixelColumns(t, columns).extrema(y)


class _Extrema:
    """Per column (rows) and series (columns): the first and last sample (index, value), and
    the first samples of the minimum and maximum (index -1 and value NaN: none; NaN ignored).
    A column without samples has ``first_i == -1``."""

    def __init__(self, columns: int, series: int) -> None:
        shape = (columns, series)
        self.first_i = np.full(columns, -1, dtype=np.intp)
        self.last_i = np.full(columns, -1, dtype=np.intp)
        self.first_v, self.last_v = np.full(shape, np.nan), np.full(shape, np.nan)
        self.min_i = np.full(shape, -1, dtype=np.intp)
        self.max_i = np.full(shape, -1, dtype=np.intp)
        self.min_v, self.max_v = np.full(shape, np.nan), np.full(shape, np.nan)

    def take(self, rows: Any) -> _Extrema:
        """The columns ``rows`` (an index array or a slice), copied."""
        out = _Extrema.__new__(_Extrema)
        for name, value in vars(self).items():
            setattr(out, name, value[rows].copy())
        return out

    def put(self, rows: Any, other: _Extrema) -> None:
        """Overwrite the columns ``rows`` with ``other``'s."""
        for name, value in vars(other).items():
            getattr(self, name)[rows] = value


def _merged(early: _Extrema, late: _Extrema) -> _Extrema:
    """Column by column, the extrema of ``early``'s samples followed by ``late``'s (the same
    shape; on a tie the earlier sample wins, as in :meth:`PixelColumns.extrema`)."""
    out = early.take(slice(None))
    fresh = early.first_i < 0
    out.first_i[fresh] = late.first_i[fresh]
    out.first_v[fresh] = late.first_v[fresh]
    later = late.first_i >= 0
    out.last_i[later] = late.last_i[later]
    out.last_v[later] = late.last_v[later]
    for index, value, better in (("min_i", "min_v", np.less), ("max_i", "max_v", np.greater)):
        old_i, new_i = getattr(early, index), getattr(late, index)
        old_v, new_v = getattr(early, value), getattr(late, value)
        wins = (new_i >= 0) & ((old_i < 0) | better(new_v, old_v))
        getattr(out, index)[wins] = new_i[wins]
        getattr(out, value)[wins] = new_v[wins]
    return out


def _block_extrema(column: np.ndarray, values: np.ndarray, offset: int
                   ) -> tuple[np.ndarray, _Extrema]:
    """The columns a block's samples fall in (``column``: non-decreasing, one per sample of
    ``values`` (S, m); sample indices from ``offset``) and their extrema. Each column's
    samples are gathered into one row padded with its last sample (which never wins a tie),
    so that ``argmin``/``argmax`` find the first extreme sample; a block with a NaN takes the
    slower path that ignores NaN (``fmin``/``fmax`` per column, then its first equal sample)."""
    m = len(column)
    starts = np.flatnonzero(np.r_[True, column[1:] != column[:-1]])
    stops = np.r_[starts[1:], m]
    ext = _Extrema(len(starts), len(values))
    ext.first_i, ext.last_i = starts + offset, stops - 1 + offset
    ext.first_v, ext.last_v = values[:, starts].T, values[:, stops - 1].T
    if np.isnan(values).any():
        for index, value, reduce in (("min_i", "min_v", np.fmin), ("max_i", "max_v", np.fmax)):
            extreme = reduce.reduceat(values, starts, axis=1)
            hit = np.equal(values, np.repeat(extreme, stops - starts, axis=1))
            first = np.minimum.reduceat(np.where(hit, np.arange(m), m), starts, axis=1)
            setattr(ext, index, np.where(first < m, first + offset, -1).T)
            setattr(ext, value, extreme.T)
        return column[starts], ext
    rows = np.minimum(starts[:, None] + np.arange(int((stops - starts).max())), stops[:, None] - 1)
    padded = values[:, rows]                                  # (S, columns, longest)
    for index, value, arg in (("min_i", "min_v", np.argmin), ("max_i", "max_v", np.argmax)):
        where = np.take_along_axis(rows[None], arg(padded, axis=2)[..., None], axis=2)[..., 0]
        setattr(ext, index, (where + offset).T)
        setattr(ext, value, np.take_along_axis(values, where, axis=1).T)
    return column[starts], ext


class StreamedColumns:
    """:meth:`PixelColumns.extrema` of ``S`` series computed while they are produced, block by
    block, over the sample times ``times`` known in advance (a run's schedule), without
    keeping the samples.

    The series are binned into ``4 * columns`` bins of the span ``times[-1] - times[0]``, at
    first ``2**k`` times narrower (the finest bins about one sample each): whenever a sample
    falls beyond the last bin, neighbouring bins are merged into bins twice as wide, which
    bins every sample as binning it anew would (``(t - t0) * s * 2**j`` is ``(t - t0) * s``
    scaled exactly by the power of two, so ``floor`` then halving gives the coarser bin).
    :meth:`picks` then merges neighbours while at least ``2 * columns`` bins hold samples: a
    series that reached its last time gets the ``columns`` columns of :class:`PixelColumns`
    over ``times`` (the same picks), one that stopped early (a failed run) between
    ``columns`` and ``2 * columns`` columns of the span it covers.

    Parameters
    ----------
    times : (N,) the scheduled sample times, non-decreasing (any unit).
    columns : pixel columns of the time axis (> 0).
    series : number of series (S).
    """

    def __init__(self, times: np.ndarray, columns: int, series: int) -> None:
        self.times, self.columns = times, columns
        self.bins = 4 * columns
        span = float(times[-1] - times[0]) if len(times) else 0.0
        self.scale = self.bins / span if span > 0 else 0.0
        self.level = max(0, int(np.ceil(np.log2(max(1.0, len(times) / self.bins)))))
        self.rows = 0
        self._ext = _Extrema(self.bins, series)

    def _columns(self, t: np.ndarray) -> np.ndarray:
        """The bins of the times ``t`` at the current level (the last one: clamped to it)."""
        column = ((t - self.times[0]) * (self.scale * 2.0 ** self.level)).astype(np.intp)
        return np.minimum(column, self.bins - 1) if self.level == 0 else column

    def _widen(self) -> None:
        """Merge neighbouring bins (the level one coarser)."""
        half = self.bins // 2
        merged = _merged(self._ext.take(slice(0, None, 2)), self._ext.take(slice(1, None, 2)))
        self._ext.put(slice(0, half), merged)
        self._ext.put(slice(half, None), _Extrema(self.bins - half, self._ext.min_v.shape[1]))
        self.level -= 1

    def add(self, offset: int, values: np.ndarray) -> None:
        """Take the samples ``offset .. offset + m - 1`` of every series, ``values`` (S, m)
        (one row per series); blocks arrive in order, each starting where the last ended."""
        m = values.shape[1]
        if not m:
            return
        if offset != self.rows:
            raise ValueError(f"a block from sample {offset}, expected {self.rows}")
        t = self.times[offset:offset + m]
        column = self._columns(t)
        while self.level > 0 and column[-1] >= self.bins:
            self._widen()
            column = self._columns(t)
        bins, ext = _block_extrema(column, np.asarray(values, dtype=float), offset)
        if self._ext.first_i[bins[0]] >= 0:      # the block's first column began before it
            ext.put(slice(0, 1), _merged(self._ext.take(bins[:1]), ext.take(slice(0, 1))))
        self._ext.put(bins, ext)
        self.rows = offset + m

    def picks(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per series ``(indices, values)``: the sample indices a figure needs (per column the
        first and last sample and the first of the minimum and maximum, sorted, unique) and
        the series' values there."""
        series = self._ext.min_v.shape[1]
        used = int(np.flatnonzero(self._ext.first_i >= 0)[-1]) + 1 if self.rows else 0
        ext = self._ext.take(slice(0, used))
        while used >= 2 * self.columns:          # neighbours merged: (0, 1), (2, 3), ...
            half = (used + 1) // 2
            even = _Extrema(2 * half, series)
            even.put(slice(0, used), ext)
            ext, used = _merged(even.take(slice(0, None, 2)), even.take(slice(1, None, 2))), half
        out = []
        for s in range(series):
            index = np.concatenate([ext.first_i, ext.last_i, ext.min_i[:, s], ext.max_i[:, s]])
            value = np.concatenate([ext.first_v[:, s], ext.last_v[:, s], ext.min_v[:, s],
                                    ext.max_v[:, s]])
            index, where = np.unique(index, return_index=True)
            keep = index >= 0
            out.append((index[keep], value[where][keep]))
        return out

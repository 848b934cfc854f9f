"""Figures for files without touching the caller's matplotlib state.

:func:`agg_figure` is a :class:`matplotlib.figure.Figure` on its own Agg canvas: it never goes
through pyplot, so saving a picture neither switches the backend (``matplotlib.use``) of an
interactive session nor leaves figures open in pyplot's registry.

:func:`column_extrema` decimates a long time series to the pixel columns of its figure: per
column the samples of its minimum and maximum (in time order), so a line drawn through them
covers the same pixels as the full series and every peak survives, at a cost (drawing, file
size) set by the figure's width instead of the run's duration. :class:`PixelColumns` splits
one time axis into its columns once for all the series drawn against it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["agg_figure", "PixelColumns", "column_extrema"]


def agg_figure(**kwargs: Any) -> Figure:
    """A figure (``kwargs`` passed to :class:`~matplotlib.figure.Figure`) with an Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


class PixelColumns:
    """The samples of one time axis split into the ``columns`` pixel columns of a figure
    (consecutive runs of equal time span), computed once for every series drawn against it.

    Parameters
    ----------
    t : (N,) sample times, non-decreasing (any unit).
    columns : pixel columns of the time axis (> 0).
    """

    def __init__(self, t: np.ndarray, columns: int) -> None:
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

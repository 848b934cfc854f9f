"""Figures for files without touching the caller's matplotlib state.

:func:`agg_figure` is a :class:`matplotlib.figure.Figure` on its own Agg canvas: it never goes
through pyplot, so saving a picture neither switches the backend (``matplotlib.use``) of an
interactive session nor leaves figures open in pyplot's registry.

:func:`column_extrema` decimates a long time series to the pixel columns of its figure: per
column the samples of its minimum and maximum (in time order), so a line drawn through them
covers the same pixels as the full series and every peak survives, at a cost (drawing, file
size) set by the figure's width instead of the run's duration.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["agg_figure", "column_extrema"]


def agg_figure(**kwargs: Any) -> Figure:
    """A figure (``kwargs`` passed to :class:`~matplotlib.figure.Figure`) with an Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


def column_extrema(t: np.ndarray, y: np.ndarray, columns: int) -> np.ndarray:
    """Indices of the samples of ``y`` that a figure ``columns`` pixels wide needs: per column
    of equal time span the first and last sample, and those of the minimum and maximum (NaN
    ignored), sorted and unique (all indices when the series is not longer than ~4 columns).

    Parameters
    ----------
    t : (N,) sample times, non-decreasing (any unit).
    y : (N,) the series.
    columns : pixel columns of the time axis (> 0).
    """
    n = len(t)
    if n <= 4 * columns or n < 2:
        return np.arange(n)
    span = t[-1] - t[0]
    column = (np.zeros(n, dtype=np.intp) if span <= 0 else
              np.minimum(((t - t[0]) * (columns / span)).astype(np.intp), columns - 1))
    starts = np.flatnonzero(np.r_[True, column[1:] != column[:-1]])
    stops = np.r_[starts[1:], n]
    values = np.asarray(y, dtype=float)
    low = np.where(np.isnan(values), np.inf, values)
    high = np.where(np.isnan(values), -np.inf, values)
    picks = [starts, stops - 1, _segment_arg(np.minimum, low, starts, stops),
             _segment_arg(np.maximum, high, starts, stops)]
    return np.unique(np.concatenate(picks))


def _segment_arg(reduce: Any, values: np.ndarray, starts: np.ndarray,
                 stops: np.ndarray) -> np.ndarray:
    """Per segment ``values[starts[k]:stops[k]]`` (consecutive, covering ``values``) the index
    of its first extreme element (``reduce``: np.minimum or np.maximum)."""
    extreme = reduce.reduceat(values, starts)
    hit = np.flatnonzero(values == np.repeat(extreme, stops - starts))
    owner = np.searchsorted(starts, hit, side="right") - 1
    return hit[np.r_[True, owner[1:] != owner[:-1]]]

"""Figures for files without touching the caller's matplotlib state.

:func:`agg_figure` is a :class:`matplotlib.figure.Figure` on its own Agg canvas: it never goes
through pyplot, so saving a picture neither switches the backend (``matplotlib.use``) of an
interactive session nor leaves figures open in pyplot's registry.
"""

from __future__ import annotations

from typing import Any

from matplotlib.figure import Figure

__all__ = ["agg_figure"]


def agg_figure(**kwargs: Any) -> Figure:
    """A figure (``kwargs`` passed to :class:`~matplotlib.figure.Figure`) with an Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig

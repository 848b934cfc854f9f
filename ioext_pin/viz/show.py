"""Play runs from Python or Jupyter: in a meshcat visualizer you already have, or inline.

``show(result)`` in a notebook cell returns an inline player (the self-contained playback page
of :func:`~ioext_pin.viz.export.playback_html` in an iframe: no server, works offline and in a
saved notebook); ``show(results, vis)`` draws into an existing :class:`meshcat.Visualizer` (for
example one whose ``vis.jupyter_cell()`` is already displayed) and returns the scene layout.
"""

from __future__ import annotations

import html
from collections.abc import Sequence
from typing import Any

from ioext_pin.viz.export import playback_html
from ioext_pin.viz.runs import as_playback_runs, run_platforms
from ioext_pin.viz.scene import PlaybackOptions, SceneLayout, build_scene

__all__ = ["show", "InlinePlayback"]


class InlinePlayback:
    """An inline player: displayed by Jupyter through ``_repr_html_`` (an iframe holding the
    self-contained page); ``layout`` is what it shows."""

    def __init__(self, page: str, layout: SceneLayout, height: int = 520) -> None:
        self.page, self.layout, self.height = page, layout, height

    def _repr_html_(self) -> str:
        return (f'<iframe srcdoc="{html.escape(self.page, quote=True)}" style="width: 100%; '
                f'height: {self.height}px; border: 0" title="ioext playback"></iframe>')


def show(runs: Any, vis: Any | None = None, *,
         options: PlaybackOptions | None = None) -> SceneLayout | InlinePlayback:
    """Play one run or several side by side.

    Parameters
    ----------
    runs : a :class:`~ioext_pin.sim.result.SimResult`, a run file path, or a sequence of them.
    vis : a :class:`meshcat.Visualizer` to draw into; ``None`` gives an inline player.
    options : drawing options (speed, frame rate, ghosting).

    Returns
    -------
    The :class:`~ioext_pin.viz.scene.SceneLayout` drawn into ``vis``, or an
    :class:`InlinePlayback` that a notebook displays.
    """
    items = list(runs) if isinstance(runs, Sequence) and not isinstance(runs, str) else [runs]
    prepared = as_playback_runs(items)
    platforms = run_platforms(prepared)
    if vis is not None:
        return build_scene(vis, prepared, platforms, options)
    page, layout = playback_html(prepared, platforms, options)
    return InlinePlayback(page, layout)

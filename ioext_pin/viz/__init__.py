"""Meshcat playback of saved runs: one self-contained HTML file, or a live viewer on loopback.

Modules: :mod:`~ioext_pin.viz.runs` (run files reduced to what is drawn, keyframe decimation),
:mod:`~ioext_pin.viz.scene` (the meshcat scene and its animation),
:mod:`~ioext_pin.viz.export` (the self-contained HTML page), :mod:`~ioext_pin.viz.live` (the
loopback live viewer), :mod:`~ioext_pin.viz.show` (``show(runs, vis=None)`` for Python and
Jupyter).
"""

from ioext_pin.viz.export import external_references, playback_html, write_playback_html
from ioext_pin.viz.live import LOOPBACK, LiveViewer
from ioext_pin.viz.runs import PlaybackRun, frame_indices, playback_run
from ioext_pin.viz.scene import PlaybackOptions, SceneLayout, build_scene, rpy_to_quaternion
from ioext_pin.viz.show import InlinePlayback, show

__all__ = [
    "PlaybackRun",
    "PlaybackOptions",
    "SceneLayout",
    "LiveViewer",
    "LOOPBACK",
    "playback_run",
    "frame_indices",
    "rpy_to_quaternion",
    "build_scene",
    "playback_html",
    "write_playback_html",
    "external_references",
    "show",
    "InlinePlayback",
]

"""Export of a playback scene as one self-contained HTML file (no meshcat server, no network).

The command stream that meshcat would send to a browser is recorded by a stand-in for its
viewer window and replayed synchronously by an inline script next to meshcat's own viewer
bundle; the scene layout is embedded as JSON and a legend is drawn over the viewer. The written
page is checked not to load anything from the network (:func:`external_references`).
"""

from __future__ import annotations

import base64
import html
import json
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ioext_pin.errors import SimulationError
from ioext_pin.formatting import format_number
from ioext_pin.outputs import write_atomic
from ioext_pin.viz.runs import PlaybackRun, as_playback_runs, run_platforms
from ioext_pin.viz.scene import PlaybackOptions, SceneLayout, build_scene

__all__ = ["playback_html", "write_playback_html", "external_references"]


def _ext(value: Any) -> Any:
    """meshcat's arrays (``umsgpack.Ext``) as the C packer's extension type."""
    import msgpack
    import umsgpack

    if isinstance(value, umsgpack.Ext):
        return msgpack.ExtType(value.type, value.data)
    raise TypeError(f"cannot pack {type(value).__name__}")


def _pack_command(data: Any) -> bytes:
    """The MessagePack bytes of one lowered meshcat command: what meshcat's own packer
    (``umsgpack``, pure Python) writes, by msgpack's C packer (the animation's keyframes are
    millions of small values; tests compare the two byte for byte)."""
    import msgpack

    return msgpack.packb(data, default=_ext)


class _CommandRecorder:
    """Stands in for meshcat's ``ViewerWindow``: keeps the packed command stream, no server."""

    def __init__(self) -> None:
        self.commands: list[bytes] = []

    def send(self, command: Any) -> None:
        self.commands.append(_pack_command(command.lower()))


def _viewer_bundle() -> str:
    import meshcat

    return (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text()


_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; font-family: sans-serif; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#ioext-legend {{ position: absolute; left: 8px; top: 8px; padding: 6px 10px; font-size: 13px;
  background: rgba(255, 255, 255, 0.85); border-radius: 4px; line-height: 1.5; }}
#ioext-legend .swatch {{ display: inline-block; width: 12px; height: 12px; margin-right: 6px;
  vertical-align: -1px; border-radius: 2px; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="ioext-legend">{legend}<div>t = <span id="ioext-time">0.00</span> s</div></div>
<script type="application/json" id="ioext-layout">{layout}</script>
<script>
{bundle}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var commands = {commands};
  for (var i = 0; i < commands.length; i++) {{
    var raw = atob(commands[i]);
    var bytes = new Uint8Array(raw.length);
    for (var j = 0; j < raw.length; j++) bytes[j] = raw.charCodeAt(j);
    viewer.handle_command_bytearray(bytes);
  }}
  var clock = document.getElementById("ioext-time");
  var speed = {speed};
  (function tick() {{
    clock.textContent = (viewer.animator.time * speed).toFixed(2);
    requestAnimationFrame(tick);
  }})();
}})();
</script>
</body>
</html>
"""


def _legend(layout: SceneLayout) -> str:
    rows = []
    for run in layout.runs:
        ghost = " (ghost)" if run["ghost"] else ""
        rows.append(f'<div><span class="swatch" style="background:{run["colour"]}"></span>'
                    f'{html.escape(run["label"])}{ghost}: {html.escape(run["status"])}</div>')
    if layout.arrow_scale > 0:
        rows.append(f"<div>arrows (red: contact force; run colour: auxiliary thrust): 1 m = "
                    f"{html.escape(format_number(1 / layout.arrow_scale))} N</div>")
    rows.append("<div>grey line: reference path; coloured line: tool-tip trail</div>")
    if layout.speed != 1.0:
        rows.append(f"<div>playback speed x{layout.speed:g}</div>")
    if layout.loop or layout.paused:
        rows.append("<div>" + ", ".join(w for w, on in (("looping", layout.loop),
                                                        ("starts paused", layout.paused)) if on)
                    + " (meshcat's Animation controls: play / pause)</div>")
    return "\n".join(rows)


def _script_json(data: Any) -> str:
    """JSON text safe inside a ``<script>`` element: no ``<``, ``>`` or ``&`` (escaped as
    ``\\u003c`` etc., which JSON parsers read back unchanged), so no string in it can close
    the element or open a comment."""
    return (json.dumps(data).replace("<", "\\u003c").replace(">", "\\u003e")
            .replace("&", "\\u0026"))


def playback_html(runs: Sequence[PlaybackRun], platforms: Sequence[Any],
                  options: PlaybackOptions | None = None,
                  title: str = "ioext play") -> tuple[str, SceneLayout]:
    """The self-contained playback page (meshcat viewer, scene and animation inlined).

    Returns the HTML text and the :class:`SceneLayout` it shows. The page exposes meshcat's
    viewer as the global ``viewer`` and the layout as JSON in ``<script id="ioext-layout">``.
    """
    import meshcat

    recorder = _CommandRecorder()
    layout = build_scene(meshcat.Visualizer(window=recorder), runs, platforms, options)
    commands = json.dumps([base64.b64encode(c).decode("ascii") for c in recorder.commands])
    page = _PAGE.format(
        title=html.escape(title), legend=_legend(layout),
        layout=_script_json(layout.to_dict()),
        bundle=_viewer_bundle(), commands=commands, speed=repr(float(layout.speed)))
    return page, layout


def write_playback_html(runs: Sequence[Any], path: str | Path, *,
                        options: PlaybackOptions | None = None,
                        platform_loader: Callable[[str | None], Any] | None = None,
                        ) -> tuple[Path, SceneLayout]:
    """Write one self-contained HTML playback of ``runs`` to ``path``.

    Parameters
    ----------
    runs : run files (NPZ paths), :class:`~ioext_pin.sim.result.SimResult` or
        :class:`PlaybackRun` objects.
    path : output file.
    options : drawing options (frame rate, speed, ghosting).
    platform_loader : maps a run's platform file (or ``None``) to a Platform or an aerial
        manipulator; default :func:`ioext_pin.viz.runs.load_flown`.

    Returns
    -------
    The written path and the scene layout.
    """
    prepared = as_playback_runs(runs)
    platforms = run_platforms(prepared, platform_loader)
    title = "ioext play: " + ", ".join(r.label for r in prepared)
    page, layout = playback_html(prepared, platforms, options, title=title)
    leaks = external_references(page)
    if leaks:
        raise SimulationError(f"playback page would load external resources: {leaks[:3]}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, page)
    return path, layout


_LOADING = re.compile(
    r"""(?:\b(?:src|href|action|poster|data)\s*=\s*["']?\s*|url\(\s*["']?|"""
    r"""\b(?:fetch|import|importScripts)\s*\(\s*["'`])((?:https?:)?//[^"'`)\s>]+)""",
    re.IGNORECASE)


def external_references(page: str) -> list[str]:
    """URLs the page would load from the network: ``src=``/``href=`` attributes, CSS ``url()``,
    ``fetch``/``import`` of absolute or protocol-relative http(s) URLs.

    Namespace strings and licence comments (``xmlns="http://..."`` in Collada data, URLs in the
    viewer bundle's comments) are not loads and are not reported.
    """
    return sorted(set(_LOADING.findall(page)))

"""A live meshcat viewer on loopback, for playing runs in a browser on this machine.

meshcat 0.3.2's own server listens on every interface and its ``Visualizer.close`` raises;
:class:`LiveViewer` runs meshcat's server in a background thread with the web server and the
ZeroMQ socket bound to :data:`LOOPBACK` only, and shuts both down on :meth:`LiveViewer.close`.
"""

from __future__ import annotations

import contextlib
import io
import threading
from collections.abc import Callable, Sequence
from typing import Any

from ioext_pin.errors import ConfigError, SimulationError
from ioext_pin.viz.runs import as_playback_runs, run_platforms
from ioext_pin.viz.scene import PlaybackOptions, SceneLayout, build_scene

__all__ = ["LiveViewer", "LOOPBACK"]

LOOPBACK = "127.0.0.1"


class LiveViewer:
    """meshcat's server on loopback (127.0.0.1) in a background thread, plus a connected
    :class:`meshcat.Visualizer`.

    meshcat 0.3.2's own server listens on every interface and its ``Visualizer.close`` raises;
    this one binds the web server and the ZeroMQ socket to ``127.0.0.1`` only, and
    :meth:`close` shuts both down. Use as a context manager.
    """

    def __init__(self, host: str = LOOPBACK) -> None:
        if host not in ("127.0.0.1", "::1", "localhost"):
            raise ConfigError(f"the live viewer binds to loopback only, not {host!r}")
        self.host = host
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._bridge: Any = None
        self._servers: list[Any] = []
        self._thread = threading.Thread(target=self._serve, name="ioext-meshcat", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout=30):
            raise SimulationError("the meshcat server did not start within 30 s")
        if self._error is not None:
            raise SimulationError(f"the meshcat server did not start: {self._error}")
        import meshcat

        with contextlib.redirect_stdout(io.StringIO()):   # meshcat prints the URL itself
            self.visualizer = meshcat.Visualizer(zmq_url=self.zmq_url)

    def _serve(self) -> None:
        import asyncio

        import tornado.web
        from meshcat.servers import zmqserver

        servers = self._servers
        host = self.host

        class LoopbackApplication(tornado.web.Application):
            def listen(self, port: int, address: str | None = None, **kwargs: Any) -> Any:
                server = super().listen(port, address=host, **kwargs)
                servers.append(server)
                return server

        class LoopbackBridge(zmqserver.ZMQWebSocketBridge):
            def make_app(self) -> tornado.web.Application:
                return LoopbackApplication([
                    (r"/static/(.*)", zmqserver.StaticFileHandlerNoCache,
                     {"path": zmqserver.VIEWER_ROOT, "default_filename": zmqserver.VIEWER_HTML}),
                    (r"/", zmqserver.WebSocketHandler, {"bridge": self}),
                ])

        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        try:
            with contextlib.redirect_stderr(io.StringIO()):   # "Port in use, trying another"
                self._bridge = LoopbackBridge(host=host)
        except BaseException as exc:  # reported to the caller by __init__
            self._error = exc
            self._ready.set()
            loop.close()
            return
        self._ready.set()
        try:
            self._bridge.run()
        finally:
            loop.close()

    @property
    def web_url(self) -> str:
        """The viewer page (``http://127.0.0.1:<port>/static/``)."""
        return self._bridge.web_url

    @property
    def zmq_url(self) -> str:
        """The ZeroMQ command socket (``tcp://127.0.0.1:<port>``)."""
        return self._bridge.zmq_url

    @property
    def running(self) -> bool:
        """True until :meth:`close` has stopped the server."""
        return self._thread.is_alive()

    def addresses(self) -> list[tuple[str, int]]:
        """(host, port) of every listening web socket (empty once closed)."""
        return [sock.getsockname()[:2] for server in self._servers
                for sock in server._sockets.values() if sock.fileno() != -1]

    def close(self) -> None:
        """Stop the server and disconnect (idempotent)."""
        if not self._thread.is_alive():
            return
        with contextlib.suppress(Exception):
            self.visualizer.window.zmq_socket.close(linger=0)
        bridge = self._bridge

        def shutdown() -> None:
            for server in self._servers:
                server.stop()
            bridge.zmq_stream.close()
            bridge.ioloop.stop()

        bridge.ioloop.add_callback(shutdown)
        self._thread.join(timeout=10)

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def show(self, runs: Sequence[Any], *, options: PlaybackOptions | None = None,
             platform_loader: Callable[[str | None], Any] | None = None) -> SceneLayout:
        """Draw ``runs`` (as for :func:`write_playback_html`) in the live viewer."""
        prepared = as_playback_runs(runs)
        return build_scene(self.visualizer, prepared, run_platforms(prepared, platform_loader),
                           options)

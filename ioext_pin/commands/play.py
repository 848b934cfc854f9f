"""``ioext play RUN.npz|STUDY_DIR [...] [--run N | --worst] [--html FILE] [--speed X] [--fps N]
[--ghost] [--loop] [--paused] [--open]``.

A study folder (or its ``index.json``, or a data file beside it such as
``scenario1_robustness.npz``) written by ``ioext simulate --study`` / ``--mc`` plays its run
``--run N`` or the ``--worst`` one (:func:`ioext_pin.studies.archive.select_runs`); without either,
one line lists what to pass.

Plays saved runs in meshcat: with ``--html`` it writes one self-contained HTML file (no network
access needed to open it); without, it serves a live viewer reachable from this machine only
(bound to 127.0.0.1) until interrupted. A run of an aerial manipulator draws its arm with the
URDF's meshes (example-robot-data's), its links moving with the run's joint positions.
"""

from __future__ import annotations

import argparse
import sys
import time

NAME = "play"
HELP = "play saved runs in meshcat: a self-contained HTML file (--html) or a local live viewer"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("runs", nargs="+", metavar="RUN.npz|STUDY_DIR",
                        help="run files written by the simulator, or study folders")
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--run", type=int, default=None, metavar="N",
                       help="study folders: play run N of index.json")
    which.add_argument("--worst", action="store_true",
                       help="study folders: play the worst run of index.json")
    parser.add_argument("--html", metavar="FILE", default=None,
                        help="write one self-contained HTML playback to FILE instead of serving")
    parser.add_argument("--speed", type=float, default=1.0,
                        help="playback speed factor (default 1: real time)")
    parser.add_argument("--fps", type=float, default=30.0,
                        help="keyframes per second of run time (default 30)")
    parser.add_argument("--ghost", action="store_true",
                        help="overlay the runs; the second and later ones as translucent ghosts")
    parser.add_argument("--loop", action="store_true",
                        help="replay the animation endlessly (default: once)")
    parser.add_argument("--paused", action="store_true",
                        help="open paused at t = 0 (start it with meshcat's Animation controls)")
    parser.add_argument("--open", action="store_true",
                        help="live mode: also open the viewer in the default web browser")


def _wait_for_interrupt() -> None:
    """Block until Ctrl-C (the live viewer lives as long as this process)."""
    while True:
        time.sleep(3600)


def remote_hint(url: str) -> str:
    """How to reach the loopback viewer at ``url`` from another machine (an SSH tunnel)."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(url)
    return (f"from another machine: ssh -L {parts.port}:127.0.0.1:{parts.port} "
            f"USER@{socket.gethostname()}, then open {url} there")


def run(args: argparse.Namespace) -> int:
    from ioext_pin.studies.archive import select_runs
    from ioext_pin.viz import LiveViewer, PlaybackOptions, playback_run, write_playback_html

    options = PlaybackOptions(fps=args.fps, speed=args.speed, ghost=args.ghost, loop=args.loop,
                              paused=args.paused)
    paths = [p for target in args.runs for p in select_runs(target, args.run, args.worst)]
    runs = [playback_run(path) for path in paths]
    if args.html is not None:
        path, layout = write_playback_html(runs, args.html, options=options)
        size = path.stat().st_size / 1e6
        print(f"wrote {path} ({size:.1f} MB, {layout.duration:.2f} s, "
              f"{', '.join(r['label'] for r in layout.runs)}); self-contained: open it from disk")
        return 0
    with LiveViewer() as live:
        layout = live.show(runs, options=options)
        print(f"meshcat viewer: {live.web_url}")
        print("bound to 127.0.0.1 (loopback): reachable from this machine only")
        print(remote_hint(live.web_url))
        for entry in layout.runs:
            print(f"  {entry['colour']}  {entry['label']}: {entry['status']}")
        print("press Ctrl-C to stop", flush=True)
        if args.open:
            import webbrowser

            webbrowser.open(live.web_url, new=2)
        try:
            _wait_for_interrupt()
        except KeyboardInterrupt:
            print("stopped", file=sys.stderr)
    return 0

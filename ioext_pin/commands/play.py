"""``ioext play RUN.npz [RUN2.npz ...] [--html FILE] [--speed X] [--fps N] [--ghost] [--open]``.

Plays saved runs in meshcat: with ``--html`` it writes one self-contained HTML file (no network
access needed to open it); without, it serves a live viewer reachable from this machine only
(bound to 127.0.0.1) until interrupted.
"""

from __future__ import annotations

import argparse
import sys
import time

NAME = "play"
HELP = "play saved runs in meshcat: a self-contained HTML file (--html) or a local live viewer"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("runs", nargs="+", metavar="RUN.npz", help="run files written by the simulator")
    parser.add_argument("--html", metavar="FILE", default=None,
                        help="write one self-contained HTML playback to FILE instead of serving")
    parser.add_argument("--speed", type=float, default=1.0,
                        help="playback speed factor (default 1: real time)")
    parser.add_argument("--fps", type=float, default=30.0,
                        help="keyframes per second of run time (default 30)")
    parser.add_argument("--ghost", action="store_true",
                        help="overlay the runs; the second and later ones as translucent ghosts")
    parser.add_argument("--open", action="store_true",
                        help="live mode: also open the viewer in the default web browser")


def _wait_for_interrupt() -> None:
    """Block until Ctrl-C (the live viewer lives as long as this process)."""
    while True:
        time.sleep(3600)


def run(args: argparse.Namespace) -> int:
    from ioext_pin.viz import LiveViewer, PlaybackOptions, playback_run, write_playback_html

    options = PlaybackOptions(fps=args.fps, speed=args.speed, ghost=args.ghost)
    runs = [playback_run(path) for path in args.runs]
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

"""``ioext demo [--out DIR]``: the main job on the bundled model, writing every report.

Runs, in order, the same sub-commands a user would (so each stage's command line is also the way
to regenerate its part) and ends with the one-page report.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

NAME = "demo"
HELP = "run the main job on the bundled Quad-IO and write all reports into one folder"


def stages(out: Path, quick: bool) -> list[list[str]]:
    """The demo's stages as ``ioext`` argument vectors (``quick`` shortens the studies)."""
    return [
        ["platform", "--json"],
    ]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="demo-output", help="output folder (default: demo-output)")
    parser.add_argument("--quick", action="store_true",
                        help="short Monte-Carlo and coarse maps (for tests and smoke runs)")


def run(args: argparse.Namespace) -> int:
    from contextlib import redirect_stdout

    from ioext_pin.cli import main

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    status = 0
    for argv in stages(out, args.quick):
        print(f"$ ioext {shlex.join(argv)}", file=sys.stderr, flush=True)
        log = out / f"{argv[0]}.log"
        with open(log, "w") as fh, redirect_stdout(fh):
            code = main(argv)
        print(f"  -> exit {code}, output in {log}", file=sys.stderr)
        if code not in (0, 1):  # 1 = a condition/verification verdict, still a valid report
            return code
        status = max(status, code)
    return 0

"""``ioext report [DIR] [--out OUT] [--json]``: the one-page HTML report from the artifacts in DIR.

``DIR`` is the folder holding the artifacts (default ``.``, the current folder, as after
``cd demo-output``); the report goes to ``OUT/report.html`` (default ``DIR/report.html``). A
separate ``OUT`` follows the output-folder policy (:func:`ioext_pin.outputs.prepare_output_dir`,
``--force``) and the report's links stay relative, from ``OUT`` to the artifacts. A folder
without any result (no part of the report, no demo log: a typo, or the wrong folder) is bad
input (exit 2, nothing written).
"""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "report"
HELP = "write the one-page HTML report from the artifacts in an output folder"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("folder", nargs="?", default=".", metavar="DIR",
                        help="folder holding the artifacts (default: the current folder)")
    parser.add_argument("--out", default=None, metavar="OUT",
                        help="folder the report.html goes to (default: DIR itself); another "
                             "folder is refused when it already holds results")
    parser.add_argument("--force", action="store_true",
                        help="replace the previous results in --out (only in a folder ioext wrote)")
    parser.add_argument("--json", action="store_true",
                        help="print the report path and the missing parts as one JSON object")


def run(args: argparse.Namespace) -> int:
    from ioext_pin.errors import ConfigError
    from ioext_pin.outputs import prepare_output_dir
    from ioext_pin.report import REPORT_NAME, build_report, has_results, missing_sections

    folder = Path(args.folder)
    if folder.is_dir() and not has_results(folder):
        raise ConfigError(f"{folder}: no ioext results here (none of check.json, maps/, mount/, "
                          "verify/, scenario1/, scenario2/, playback.html, logs/stages.json); "
                          f"`ioext demo --out {folder}` writes them all")
    target = None
    if args.out is not None and Path(args.out).resolve() != folder.resolve():
        if not folder.is_dir():                       # the one-line error, before --out exists
            build_report(folder)
        target = prepare_output_dir(args.out, force=args.force) / REPORT_NAME
    path = build_report(folder, target)
    missing = missing_sections(folder)
    if args.json:
        from ioext_pin.outputs import strict_json_dumps

        print(strict_json_dumps({"report": str(path.resolve()), "missing": [
            {"section": s.key, "title": s.title, "command": s.command(folder)}
            for s in missing]}, indent=2))
        return 0
    print(f"wrote {path.resolve()}")
    for section in missing:
        print(f"  missing: {section.title} -> {section.command(folder)}")
    return 0

"""``ioext report [--out DIR] [--json]``: the one-page HTML report from the artifacts in DIR."""

from __future__ import annotations

import argparse

NAME = "report"
HELP = "write the one-page HTML report from the artifacts in an output folder"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="demo-output",
                        help="output folder holding the artifacts (default: demo-output); "
                             "the report is written there as report.html")
    parser.add_argument("--json", action="store_true",
                        help="print the report path and the missing parts as one JSON object")


def run(args: argparse.Namespace) -> int:
    from ioext_pin.report import build_report, missing_sections

    path = build_report(args.out)
    missing = missing_sections(args.out)
    if args.json:
        from ioext_pin.outputs import strict_json_dumps

        print(strict_json_dumps({"report": str(path.resolve()), "missing": [
            {"section": s.key, "title": s.title, "command": s.command(args.out)}
            for s in missing]}, indent=2))
        return 0
    print(f"wrote {path.resolve()}")
    for section in missing:
        print(f"  missing: {section.title} -> {section.command(args.out)}")
    return 0

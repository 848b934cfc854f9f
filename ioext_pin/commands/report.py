"""``ioext report [--out DIR]``: the one-page HTML report built from the artifacts in DIR."""

from __future__ import annotations

import argparse

NAME = "report"
HELP = "write the one-page HTML report from the artifacts in an output folder"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="demo-output",
                        help="output folder holding the artifacts (default: demo-output); "
                             "the report is written there as report.html")


def run(args: argparse.Namespace) -> int:
    from ioext_pin.report import build_report, missing_sections

    path = build_report(args.out)
    print(f"wrote {path.resolve()}")
    for section in missing_sections(args.out):
        print(f"  missing: {section.title} -> {section.command(args.out)}")
    return 0

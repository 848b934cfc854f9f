"""``ioext demo [--out DIR] [--quick]``: the main job on the bundled model, writing every report.

Runs the stages of :mod:`ioext_pin.pipeline` in order -- the same sub-commands a user would, so
each stage's command line is also the way to regenerate its part -- and ends with the one-page
report, whose path it prints.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from contextlib import redirect_stdout
from pathlib import Path

from ioext_pin.commands._args import non_negative_int

NAME = "demo"
HELP = "run the main job on the bundled Quad-IO and write all reports into one folder"

#: exit codes that are verdicts (a condition or verification failed), not failures of the job
VERDICT_CODES = (0, 1)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="demo-output", help="output folder (default: demo-output)")
    parser.add_argument("--quick", action="store_true",
                        help="short Monte-Carlo and coarse maps (smoke runs)")
    parser.add_argument("--seed", type=non_negative_int, default=None,
                        help="seed passed to every stage that samples (default: each "
                             "command's own default)")
    parser.add_argument("--json", action="store_true",
                        help="print the report path and the stages run as one JSON object")


def run(args: argparse.Namespace) -> int:
    from ioext_pin.cli import main
    from ioext_pin.pipeline import STAGES
    from ioext_pin.report import STAGE_LOG

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    verdicts = {}
    seed = getattr(args, "seed", None)
    stages: dict[str, dict[str, object]] = {}
    log = {"quick": bool(args.quick), "seed": seed, "stages": stages}
    for stage in STAGES:
        target = stage.output_file(out)
        target.parent.mkdir(parents=True, exist_ok=True)
        print(f"[demo] $ {stage.command(out, args.quick, seed)}", file=sys.stderr, flush=True)
        start = time.perf_counter()
        with open(target, "w") as fh, redirect_stdout(fh):
            code = main(stage.arguments(out, args.quick, seed))
        print(f"[demo]   exit {code} in {time.perf_counter() - start:.1f} s -> {target}",
              file=sys.stderr, flush=True)
        if code not in VERDICT_CODES:
            print(f"ioext: error: demo stage '{stage.key}' failed (exit {code}); "
                  f"see the message above", file=sys.stderr)
            return code
        verdicts[stage.key] = code
        stages[stage.key] = {"command": stage.command(".", args.quick, seed), "exit": code,
                                    "seconds": round(time.perf_counter() - start, 1)}
        (out / STAGE_LOG).parent.mkdir(parents=True, exist_ok=True)
        (out / STAGE_LOG).write_text(json.dumps(log, indent=2))   # before the report reads it
    failed = [key for key, code in verdicts.items() if code]
    if getattr(args, "json", False):
        from ioext_pin.outputs import strict_json_dumps

        print(strict_json_dumps({"report": str((out / "report.html").resolve()),
                                 "verdicts_to_read": failed, **log}, indent=2))
        return 0
    print(f"report: {(out / 'report.html').resolve()}")
    if failed:
        print(f"note: verdicts to read in the report: {', '.join(failed)} reported a violation")
    return 0

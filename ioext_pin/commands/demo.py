"""``ioext demo [PLATFORM] [--out DIR] [--quick]``: the main job on a platform (default the bundled
Quad-IO), writing every report into ``DIR`` (default: a fresh folder
``$IOEXT_RUNS_DIR/demo-<platform>-<UTC time>``, :func:`ioext_pin.outputs.output_dir`).

Runs the stages of :mod:`ioext_pin.pipeline` in order -- the same sub-commands a user would, so
each stage's command line is also the way to regenerate its part -- and ends with the one-page
report, whose path it prints. ``PLATFORM`` (a file or a bundled name) is the model of every
stage and the true plant of both scenarios (Scenario 2 then flies it into the wall, tool tip from
its ``[tool]`` when it has one).
"""

from __future__ import annotations

import argparse
import sys
import time
from contextlib import redirect_stdout

from ioext_pin.commands._args import add_platform_argument

from ioext_pin.commands._args import non_negative_int

NAME = "demo"
HELP = "run the main job on a platform (default the bundled Quad-IO), all reports in one folder"

#: exit codes that are verdicts (a condition or verification failed), not failures of the job
VERDICT_CODES = (0, 1)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_platform_argument(parser, "the platform of every stage: platform file")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="output folder (default: a fresh folder "
                             "$IOEXT_RUNS_DIR/demo-<platform>-<UTC time>, base ./ioext-runs; "
                             "`make demo` passes --out demo-output); an earlier demo's output "
                             "there is replaced, any other non-empty folder is refused")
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

    from ioext_pin.outputs import output_dir, write_json
    from ioext_pin.platforms.model import platform_path

    # the demo replaces its own earlier output (a folder carrying ioext's marker) and refuses
    # any other non-empty folder; each stage then writes into its own subfolder
    out = output_dir(args.out, NAME, platform_path(args.platform).stem, force=True)
    verdicts = {}
    seed = getattr(args, "seed", None)
    stages: dict[str, dict[str, object]] = {}
    log = {"quick": bool(args.quick), "seed": seed, "platform": args.platform, "stages": stages}
    for stage in STAGES:
        target = stage.output_file(out)
        target.parent.mkdir(parents=True, exist_ok=True)
        print(f"[demo] $ {stage.command(out, args.quick, seed, args.platform)}",
              file=sys.stderr, flush=True)
        start = time.perf_counter()
        with open(target, "w") as fh, redirect_stdout(fh):
            code = main(stage.arguments(out, args.quick, seed, args.platform))
        print(f"[demo]   exit {code} in {time.perf_counter() - start:.1f} s -> {target}",
              file=sys.stderr, flush=True)
        if code not in VERDICT_CODES:
            print(f"ioext: error: demo stage '{stage.key}' failed (exit {code}); "
                  f"see the message above", file=sys.stderr)
            return code
        verdicts[stage.key] = code
        stages[stage.key] = {"command": stage.command(".", args.quick, seed, args.platform),
                             "exit": code, "seconds": round(time.perf_counter() - start, 1)}
        (out / STAGE_LOG).parent.mkdir(parents=True, exist_ok=True)
        write_json(out / STAGE_LOG, log)                         # before the report reads it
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

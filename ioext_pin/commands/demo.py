"""``ioext demo [PLATFORM] [--plant PLANT] [--out DIR] [--quick] [--jobs N]``: the main job on
a platform (default the bundled Quad-IO), writing every report into ``DIR`` (default: a fresh folder
``$IOEXT_RUNS_DIR/demo-<platform>-<UTC time>``, :func:`ioext_pin.outputs.output_dir`).

Runs the stages of :mod:`ioext_pin.pipeline` -- the same sub-commands a user would, so each
stage's command line is also the way to regenerate its part -- and ends with the one-page
report, whose path it prints. ``PLATFORM`` (a file or a bundled name) is the model of every
stage and the true plant of both scenarios (Scenario 2 then flies it into the wall, tool tip from
its ``[tool]`` when it has one). ``--plant PLANT`` flies another true plant (a file or a bundled
name) in the stages that fly one -- the verification and both scenarios (their ``--plant``) --
with ``PLATFORM`` still the model of every stage; ``logs/stages.json`` (``plant``) and the
report's first screen say which plant flew. An aerial manipulator's demo takes no ``--plant``.

An aerial manipulator (a platform file with ``[[joints]]``) runs
:data:`~ioext_pin.pipeline.ARM_STAGES` instead: the check, a map over two joint angles, the hover
verification, one noise-free Scenario 1 run, its playback and the C export with ``--verify``.

``--jobs N`` (default: the usable cores) runs up to N independent stages at once, each in a
forked process that inherits this one's imports (:func:`ioext_pin.pipeline.schedule`: the
heaviest ready stage first; playback waits for Scenario 2, the report for every stage). Each
stage's standard output goes to its file as in a sequential run; its standard error (progress,
warnings) goes to ``logs/<key>.stderr.txt`` and is printed when the stage fails; the first
long compile each stage announces is relayed to this process, which prints it as one line
naming the stage (:func:`ioext_pin.terminal.compile_notice_line`: ``ioext: verify: compiling 3
kernels (first run, ~8 s)``; a stage's kernels are known only when it runs, so the demo has no
one honest total to print before it starts). ``--jobs 1``
(and a platform without ``fork``) runs the stages one after the other in this process, in
:data:`~ioext_pin.pipeline.STAGES` order, with their standard error on the terminal.
``logs/stages.json`` records each stage's command line, exit code, wall time, CPU time (its
process and the workers it waited for), start time and verdict
(:func:`ioext_pin.stage_verdicts.stage_verdict`: ``status`` passed / failed / error,
``reasons``, and for the studies ``runs``, the run statuses counted by controller), and at the
top ``failed`` and ``failures`` (every stage that did not pass, with its reasons). Exit code 0
when every stage passed, 1 when a stage's verdict is negative (the report is still written, the
failures are printed), the failing stage's code when a stage could not run (the demo then
starts no further stage but still writes the report, which lists every stage's status). A stage
that could not run because an earlier stage's verdict was negative (no Quad-IO run to play back
from a singular design) is recorded as an error "after stage X failed"; the demo's answer stays
that verdict (exit 1).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import sys
import time
from collections.abc import Callable
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import TextIO

from ioext_pin.commands._args import (
    add_jobs_argument,
    add_plant_option,
    add_platform_argument,
    non_negative_int,
)
from ioext_pin.terminal import (
    compile_notice_line,
    note,
    progress_enabled,
    relayed_compile_notices,
)

NAME = "demo"
HELP = "run the main job on a platform (default the bundled Quad-IO), all reports in one folder"

#: exit codes that are verdicts (a condition or verification failed), not failures of the job
VERDICT_CODES = (0, 1)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_platform_argument(parser, "the platform of every stage: platform file")
    add_plant_option(parser, "the platform; flown by verify, scenario1 and scenario2")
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
    add_jobs_argument(parser, "independent stages run at once, each in its own process (1: "
                              "one after the other)", "the usable cores")
    parser.add_argument("--json", action="store_true",
                        help="print the report path and the stages run as one JSON object")


@dataclass
class _Outcome:
    """How a stage ended: exit code, wall and CPU seconds, start (s after the demo's start)."""

    code: int
    seconds: float
    cpu_seconds: float
    started: float


def _cpu_seconds(before: os.times_result) -> float:
    """CPU seconds of this process and of its waited-for children since ``before``."""
    now = os.times()
    return (now.user + now.system + now.children_user + now.children_system
            - before.user - before.system - before.children_user - before.children_system)


class _Tee:
    """A text stream writing to two streams (the terminal and the stage's stderr file)."""

    def __init__(self, *streams: TextIO) -> None:
        self.streams = streams

    def write(self, text: str) -> int:
        for stream in self.streams:
            stream.write(text)
        return len(text)

    def flush(self) -> None:
        for stream in self.streams:
            stream.flush()


#: a stage's compile notice handed to the demo: ``relay(kernels, seconds)``
_Relay = Callable[[int, float], None]


class _CompileNotice:
    """The demo's compile notices: the first compile each stage announces (relayed,
    :func:`~ioext_pin.terminal.relayed_compile_notices`) is printed once on the demo's standard
    error with the stage's name (its N and ~M are that stage's, counted from what the cache
    lacks when it starts), when a progress bar may be drawn there (not with ``-q``,
    ``--no-progress``, nor on a pipe: :func:`~ioext_pin.terminal.progress_enabled` where the
    demo starts)."""

    def __init__(self) -> None:
        self.stream, self.enabled = sys.stderr, progress_enabled()
        self.shown: set[str] = set()

    def for_stage(self, key: str) -> _Relay:
        """The relay of stage ``key``'s notice."""
        def relay(kernels: int, seconds: float) -> None:
            if self.enabled and key not in self.shown:
                self.shown.add(key)
                print(compile_notice_line(kernels, seconds, key), file=self.stream, flush=True)
        return relay


def _run_here(main: Callable[[list[str]], int], argv: list[str], target: Path,
              relay: _Relay, errors: Path | None = None) -> tuple[int, float]:
    """Run one stage in this process through the command line's ``main`` (the CLI passes it:
    commands do not import the CLI), its standard output into ``target`` (and a copy of its
    standard error into ``errors``), its compile notice to ``relay``: (exit, CPU s)."""
    before = os.times()
    with open(target, "w") as fh, redirect_stdout(fh), relayed_compile_notices(relay):
        if errors is None:
            code = main(argv)
        else:
            with open(errors, "w") as err:
                with redirect_stderr(_Tee(sys.stderr, err)):
                    code = main(argv)
    return code, _cpu_seconds(before)


def _messages(errors: Path, target: Path, code: int) -> list[str]:
    """The ``ioext: ...`` lines a stage printed on standard error (its verdict's reasons); for a
    negative verdict without one, the last line of its standard output."""
    lines = []
    if errors.is_file():
        lines = [line.strip() for line in errors.read_text(errors="replace").splitlines()
                 if line.startswith("ioext:") and "warning:" not in line]
    if not lines and code == 1 and target.is_file():
        tail = [line.strip() for line in target.read_text(errors="replace").splitlines()
                if line.strip()]
        lines = tail[-1:]
    return lines


def _child(main: Callable[[list[str]], int], argv: list[str], target: Path, errors: Path,
           result: Connection) -> None:
    """Body of a forked stage process: standard output into ``target``, standard error (also
    the C level's) into ``errors``; sends ``("compile", kernels, seconds)`` before its first
    long compile and ``("done", exit, CPU s)`` at the end."""
    with open(errors, "w") as err:
        os.dup2(err.fileno(), 2)
        with redirect_stderr(err):
            code, cpu = _run_here(main, argv, target,
                                  lambda kernels, seconds: result.send(
                                      ("compile", kernels, seconds)))
    result.send(("done", code, cpu))
    result.close()


class _Started:
    """A stage running in a forked process."""

    def __init__(self, main: Callable[[list[str]], int], key: str, argv: list[str],
                 target: Path, errors: Path, started: float) -> None:
        self.key, self.errors, self.started = key, errors, started
        self.clock = time.perf_counter()
        self.code, self.cpu = 3, 0.0
        receive, send = mp.Pipe(duplex=False)
        self.result = receive
        self.process = mp.get_context("fork").Process(
            target=_child, args=(main, argv, target, errors, send), name=f"ioext-demo-{key}")
        self.process.start()
        send.close()

    def receive(self, relay: _Relay) -> bool:
        """Read the stage's next message: a compile it announces goes to ``relay``; True once
        it has ended (its exit and CPU time read, or exit 3 when it died without them)."""
        try:
            message = self.result.recv()
        except EOFError:                               # killed, or crashed in C code
            return True
        if message[0] == "compile":
            relay(message[1], message[2])
            return False
        self.code, self.cpu = message[1], message[2]
        return True

    def finish(self) -> _Outcome:
        """Wait for the ended process (:meth:`receive` True) and return its outcome."""
        code, cpu = self.code, self.cpu
        self.process.join()
        if code == 3 and self.process.exitcode:
            print(f"ioext: internal error: demo stage '{self.key}' ended with exit status "
                  f"{self.process.exitcode}", file=sys.stderr)
        return _Outcome(code, time.perf_counter() - self.clock, cpu, self.started)


def _can_fork() -> bool:
    return "fork" in mp.get_all_start_methods()


#: imported before the stage processes fork, so that each inherits them instead of importing
#: them again (python-control, scipy.signal and matplotlib alone take about 1.5 s CPU)
PRELOADED = ("ioext_pin.cli", "ioext_pin.linear.verification", "ioext_pin.studies.paper",
             "ioext_pin.gamma.maps", "ioext_pin.gamma.mounting", "ioext_pin.report",
             "matplotlib.backends.backend_agg")


def _preload() -> None:
    """Import :data:`PRELOADED`."""
    import importlib

    for name in PRELOADED:
        importlib.import_module(name)


def run(args: argparse.Namespace) -> int:
    from ioext_pin.limits import worker_count
    from ioext_pin.outputs import output_dir, write_json
    from ioext_pin.pipeline import STAGE_LOG, Stage, prerequisites, schedule, stages_for
    from ioext_pin.pipeline import stage as stage_named
    from ioext_pin.platforms.model import platform_path
    from ioext_pin.stage_verdicts import stage_verdict

    seed = getattr(args, "seed", None)
    plan = stages_for(args.platform)       # an aerial manipulator has its own stages
    plant = getattr(args, "plant", None)
    if plant is not None:
        from ioext_pin.errors import ConfigError

        if plan is not stages_for(None):
            raise ConfigError("--plant: an aerial manipulator's demo flies its platform only")
        if not platform_path(plant).is_file():
            raise ConfigError(f"plant file not found: {plant}")
    # the demo replaces its own earlier output (a folder carrying ioext's marker) and refuses
    # any other non-empty folder; each stage then writes into its own subfolder
    out = output_dir(args.out, NAME, platform_path(args.platform).stem, force=True)
    jobs = worker_count(getattr(args, "jobs", 1), len(plan)) if _can_fork() else 1
    stages: dict[str, dict[str, object]] = {}
    log: dict[str, object] = {"quick": bool(args.quick), "seed": seed, "platform": args.platform,
                              "plant": plant,
                              "arm": plan is not stages_for(None), "jobs": jobs, "seconds": 0.0,
                              "failed": False, "failures": [], "stages": stages}
    (out / STAGE_LOG).parent.mkdir(parents=True, exist_ok=True)
    running: dict[str, _Started] = {}
    failed: list[tuple[str, int]] = []
    notice = _CompileNotice()                  # one compile notice per compiling stage
    clock = time.perf_counter()

    def record(stage: Stage, outcome: _Outcome) -> None:
        note(f"[demo]   {stage.key}: exit {outcome.code} in {outcome.seconds:.1f} s (CPU "
             f"{outcome.cpu_seconds:.1f} s) -> {stage.output_file(out)}")
        entry = {"command": stage.command(".", args.quick, seed, args.platform, plant),
                 "exit": outcome.code, "seconds": round(outcome.seconds, 1),
                 "cpu_seconds": round(outcome.cpu_seconds, 1),
                 "started": round(outcome.started, 1)}
        entry |= stage_verdict(stage.key, outcome.code, out, _messages(
            out / "logs" / f"{stage.key}.stderr.txt", stage.output_file(out), outcome.code))
        upstream = [k for k in prerequisites(stage.key, plan)
                    if k in stages and stages[k]["status"] != "passed"]
        if outcome.code not in VERDICT_CODES and upstream and stage.key != "report":
            # a consequence of an earlier negative verdict (no run to play back): recorded,
            # but the demo's answer stays that verdict
            reasons = entry["reasons"]
            assert isinstance(reasons, list)
            entry["reasons"] = [*reasons, (f"after stage {upstream[0]} "
                                           f"{stages[upstream[0]]['status']}")]
        elif outcome.code not in VERDICT_CODES:
            failed.append((stage.key, outcome.code))
        stages[stage.key] = entry                                # in the order they finished
        failures = [{"stage": k, "status": e["status"], "reasons": e["reasons"]}
                    for k, e in stages.items() if e["status"] != "passed"]
        log.update(failed=bool(failures), failures=failures)
        log["seconds"] = round(time.perf_counter() - clock, 1)
        write_json(out / STAGE_LOG, log)                         # before the report reads it

    if jobs > 1:
        _preload()
    try:
        while True:
            ready = [] if failed else schedule(set(stages), set(stages) | set(running), plan)
            if ready and len(running) < jobs:
                stage = ready[0] if jobs == 1 else max(ready, key=lambda s: s.weight)
                target = stage.output_file(out)
                target.parent.mkdir(parents=True, exist_ok=True)
                argv = stage.arguments(out, args.quick, seed, args.platform, plant)
                note(f"[demo] $ {stage.command(out, args.quick, seed, args.platform, plant)}")
                began = time.perf_counter()
                if jobs == 1:
                    code, cpu = _run_here(args._main, argv, target, notice.for_stage(stage.key),
                                          out / "logs" / f"{stage.key}.stderr.txt")
                    record(stage, _Outcome(code, time.perf_counter() - began, cpu, began - clock))
                else:
                    running[stage.key] = _Started(args._main, stage.key, argv, target,
                                                  out / "logs" / f"{stage.key}.stderr.txt",
                                                  began - clock)
                continue
            if not running:
                break
            done = wait([r.result for r in running.values()])
            for key in [k for k, r in running.items() if r.result in done]:
                if running[key].receive(notice.for_stage(key)):
                    record(stage_named(key), running.pop(key).finish())
    except KeyboardInterrupt:
        for started in running.values():       # interrupted too (the same process group)
            started.process.join()
        raise
    if failed and "report" not in stages:        # the report still shows what went wrong
        report = stage_named("report")
        began = time.perf_counter()
        code, cpu = _run_here(args._main, report.arguments(out), report.output_file(out),
                              notice.for_stage(report.key), out / "logs" / "report.stderr.txt")
        record(report, _Outcome(code, time.perf_counter() - began, cpu, began - clock))
    if failed:
        key, code = failed[0]
        errors = out / "logs" / f"{key}.stderr.txt"
        if jobs > 1 and errors.is_file():
            sys.stderr.write(errors.read_text(errors="replace")[-4000:])
        print(f"ioext: error: demo stage '{key}' failed (exit {code}); "
              f"see the message above; the report {out / 'report.html'} lists every stage",
              file=sys.stderr)
        return code
    verdicts = [key for key, entry in stages.items() if entry["status"] != "passed"]
    if getattr(args, "json", False):
        from ioext_pin.outputs import strict_json_dumps

        print(strict_json_dumps({"report": str((out / "report.html").resolve()),
                                 "verdicts_to_read": verdicts, **log}, indent=2))
    else:
        print(f"report: {(out / 'report.html').resolve()}")
    for key in verdicts:
        entry = stages[key]
        reasons = entry["reasons"]
        assert isinstance(reasons, list)
        print(f"ioext: demo: stage {key} {entry['status']}: "
              + ("; ".join(str(r) for r in reasons[:2]) or f"exit {entry['exit']}"),
              file=sys.stderr)
    return 1 if verdicts else 0

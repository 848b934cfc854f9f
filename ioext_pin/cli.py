"""The ``ioext`` command line: one sub-command per module in :mod:`ioext_pin.commands`.

Each command module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``
and imports its heavy dependencies inside ``run`` so that ``ioext --help`` stays fast.
Exit codes (:data:`EXIT_CODES`, also in ``ioext --help``): 0 success, 1 negative verdict or failed
run (a :class:`~ioext_pin.errors.SingularityError` too: a singular design is a verdict, printed
``ioext: singular: ...``), 2 bad input (one line ``ioext: error: ...``: an
:class:`~ioext_pin.errors.IOExtError`, a
usage error, an OS error on a path the user named, a file the user named that is not UTF-8, or
a request that ran out of memory, a full disk or the file-size limit), 3 a bug of the tool, 130
interrupted, 143/129 terminated by SIGTERM/SIGHUP (the same clean shutdown as Ctrl-C: workers
stopped, partial results summarised), 141 standard output closed early (``ioext platform | head
-1``: quiet, like a process killed by SIGPIPE). SIGXFSZ is ignored, so that a write beyond
``ulimit -f`` fails with EFBIG (exit 2, one line) instead of killing the process.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import os
import pkgutil
import signal
import sys
import textwrap
import time
from collections.abc import Iterator, Sequence
from importlib import metadata
from pathlib import Path
from typing import NoReturn

from ioext_pin import __version__, commands
from ioext_pin.commands._args import merge_platform, print_keys
from ioext_pin.errors import (
    EXIT_BAD_INPUT,
    EXIT_BROKEN_PIPE,
    EXIT_HANGUP,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_NEGATIVE,
    EXIT_OK,
    EXIT_TERMINATED,
    ConfigError,
    IOExtError,
    SingularityError,
)
from ioext_pin.figure_style import FORMATS, extra_formats, requested_formats
from ioext_pin.terminal import QUIET, VERBOSE, detail, no_progress, verbosity, verbosity_level

__all__ = ["main", "build_parser", "EXIT_CODES"]

EXIT_CODES = {
    EXIT_OK: "success (check/verify: the conditions hold)",
    EXIT_NEGATIVE: "negative verdict or failed run (a condition is violated, a pole is not "
                   "matched, a margin is below its minimum, a run diverged, was stopped by a "
                   "limit, is infeasible or met a singular matrix: the word is the same on "
                   "every command)",
    EXIT_BAD_INPUT: "bad input you can fix (arguments, files, settings, output folder), "
                    "reported in one line `ioext: error: ...`",
    EXIT_INTERNAL: "internal error: a bug of ioext-pin (re-run with --debug and report it)",
    EXIT_INTERRUPTED: "interrupted (Ctrl-C)",
    EXIT_HANGUP: "hung up (SIGHUP): stopped as after Ctrl-C",
    EXIT_TERMINATED: "terminated (SIGTERM): stopped as after Ctrl-C",
    EXIT_BROKEN_PIPE: "standard output was closed early (e.g. `ioext platform | head -1`); "
                      "nothing is printed",
}


def _epilog() -> str:
    lines = (textwrap.fill(text, 88, initial_indent=f"  {code:<5}", subsequent_indent=" " * 7)
             for code, text in EXIT_CODES.items())
    return "exit codes:\n" + "\n".join(lines)


def _version() -> str:
    try:
        return metadata.version("ioext-pin")
    except metadata.PackageNotFoundError:        # run from a source tree, not installed
        return __version__


def _command_modules() -> list:
    names = sorted(m.name for m in pkgutil.iter_modules(commands.__path__)
                   if not m.name.startswith("_"))
    return [importlib.import_module(f"{commands.__name__}.{name}") for name in names]


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (``ioext: error: ...``), exit 2, and
    whose single-value options accept values that start with ``-`` (``--range-x -0.3:0.3``).

    argparse takes a token starting with ``-`` for an option unless it looks like a plain
    negative number, so ``-0.3:0.3`` or ``-pi:pi`` after an option that needs a value failed with
    "expected one argument". Before parsing, each parser (the sub-command parsers are of this
    class too) rewrites ``--opt -VALUE`` into ``--opt=-VALUE`` when ``--opt`` is one of its own
    options taking one value and ``-VALUE`` is not one of its option strings (``-h``).
    """

    def error(self, message: str) -> NoReturn:
        _print_error(f"ioext: error: {message} (see {self.prog} --help)")
        self.exit(EXIT_BAD_INPUT)

    def parse_known_args(  # type: ignore[override]  # one signature for typeshed's overloads
            self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None,
    ) -> tuple[argparse.Namespace, list[str]]:
        tokens = list(sys.argv[1:] if args is None else args)
        return super().parse_known_args(self.attach_dash_values(tokens), namespace)

    def attach_dash_values(self, tokens: Sequence[str]) -> list[str]:
        """``tokens`` with every ``--opt -VALUE`` of a single-value option as ``--opt=-VALUE``."""
        out: list[str] = []
        i = 0
        while i < len(tokens):
            token = tokens[i]
            if token == "--":
                out.extend(tokens[i:])
                break
            if (self._takes_one_value(token) and i + 1 < len(tokens)
                    and self._dash_value(tokens[i + 1])):
                out.append(f"{token}={tokens[i + 1]}")
                i += 2
            else:
                out.append(token)
                i += 1
        return out

    def _takes_one_value(self, token: str) -> bool:
        if not token.startswith("-") or "=" in token:
            return False
        action = self._option_string_actions.get(token)
        if action is None and token.startswith("--") and self.allow_abbrev:
            matches = {a for s, a in self._option_string_actions.items() if s.startswith(token)}
            action = matches.pop() if len(matches) == 1 else None
        return action is not None and action.nargs in (None, 1)

    def _dash_value(self, token: str) -> bool:
        return (len(token) > 1 and token.startswith("-") and not token.startswith("--")
                and token[:2] not in self._option_string_actions)


#: the commands that write figures (and take ``--format svg|pdf``)
FIGURE_COMMANDS = ("map", "verify", "simulate", "log", "identify", "demo")


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with every available sub-command registered."""
    parser = _Parser(
        prog="ioext",
        description="Input-output extension of underactuated robots (Theorem 1 tooling).",
        epilog=_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"ioext-pin {_version()}")
    parser.add_argument("--debug", action="store_true", help="show full tracebacks on errors")
    _add_verbosity(parser, default=False)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in _command_modules():
        cmd = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(cmd)
        # ``ioext map ... --debug`` as well as ``ioext --debug map ...``
        cmd.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                         help="show full tracebacks on errors")
        _add_verbosity(cmd, default=argparse.SUPPRESS)
        cmd.add_argument("--no-progress", action="store_true", dest="no_progress",
                         help="no progress bars (they are drawn only on a terminal anyway)")
        if module.NAME in FIGURE_COMMANDS:
            cmd.add_argument("--format", action="append", default=[], dest="figure_formats",
                             choices=FORMATS, metavar="svg|pdf",
                             help="also write every figure as SVG or PDF beside its PNG "
                                  "(repeatable)")
        cmd.set_defaults(_run=module.run, _main=main)   # the demo runs stages through main
    return parser


def _add_verbosity(parser: argparse.ArgumentParser, default: object) -> None:
    """``-q`` / ``-v`` (:mod:`ioext_pin.terminal`): on the top-level parser and on every
    command's (``default`` SUPPRESS there, so that ``ioext -q map`` and ``ioext map -q`` both
    count)."""
    parser.add_argument("-q", "--quiet", action="store_true", default=default,
                        help="no notes or progress bars (results, warnings and errors still "
                             "print)")
    parser.add_argument("-v", "--verbose", action="store_true", default=default,
                        help="more detail on standard error (timings, cache folders)")


def _verbosity(args: argparse.Namespace) -> int:
    """The level ``-q`` / ``-v`` ask for (both: a one-line usage error)."""
    if args.quiet and args.verbose:
        raise ConfigError("-q (quiet) and -v (verbose) contradict each other: give one")
    # neither: the level of the caller (a demo stage keeps the demo's -q)
    return QUIET if args.quiet else VERBOSE if args.verbose else verbosity()


def _details(args: argparse.Namespace, wall: float, cpu: os.times_result) -> None:
    """``-v``: the command's wall and CPU time, and the compile cache it used."""
    now = os.times()
    used = (now.user + now.system + now.children_user + now.children_system
            - cpu.user - cpu.system - cpu.children_user - cpu.children_system)
    detail(f"ioext {args.command}: {wall:.2f} s wall, {used:.2f} s CPU")
    if "ioext_pin.codegen" in sys.modules:                   # compiled kernels were used
        from ioext_pin.codegen import cache_directory

        detail(f"ioext {args.command}: compile cache {cache_directory()}")


def _named_paths(args: argparse.Namespace) -> Iterator[Path]:
    """Every string argument of the invocation, as an absolute path (most are not paths)."""
    for name, value in vars(args).items():
        if name.startswith("_"):
            continue
        for item in value if isinstance(value, list) else [value]:
            if isinstance(item, str) and item:
                yield Path(os.path.abspath(item))


def _user_named(filename: str | bytes | os.PathLike | None, args: argparse.Namespace) -> bool:
    """True when an OS error's ``filename`` is a path the user named on the command line, a
    folder above it, something inside it, or a file beside a named file (a platform's URDF)."""
    if filename is None:
        return False
    path = Path(os.path.abspath(os.fsdecode(filename)))
    for named in _named_paths(args):
        if path == named or named in path.parents or path in named.parents:
            return True
        if named.is_file() and named.parent in path.parents:
            return True
    return False


def _os_error_line(exc: OSError) -> str:
    reason = (exc.strerror or type(exc).__name__).lower()
    target = f" -> {exc.filename2}" if exc.filename2 is not None else ""
    return f"{os.fsdecode(exc.filename)}{target}: {reason}"


def _undecodable_input(args: argparse.Namespace) -> ConfigError | None:
    """The error of the first user-named file that is not UTF-8 text, or None."""
    from ioext_pin.inputs import read_text_file

    for path in _named_paths(args):
        if path.is_file():
            try:
                read_text_file(path, "input file")
            except ConfigError as exc:
                return exc
    return None


def _print_error(line: str) -> None:
    """Print one error line on stderr with its control characters (ANSI escapes, newlines of a
    file's strings) and undecodable bytes of file names (surrogate escapes, ``\\udcff``)
    escaped: :func:`ioext_pin.escape.printable`."""
    from ioext_pin.escape import printable

    print(printable(line), file=sys.stderr)


def _quiet_broken_pipe() -> int:
    """Standard output was closed by its reader: point it at /dev/null so that the interpreter's
    final flush stays quiet, and exit like a process killed by SIGPIPE."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):   # stdout without a descriptor (tests)
        pass
    return EXIT_BROKEN_PIPE


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP: raised like Ctrl-C's KeyboardInterrupt, so that every command stops
    the way Ctrl-C stops it (workers terminated, partial results summarised)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


#: the termination signal received during this invocation (0: none)
_received = 0


def _terminate(signum: int, frame: object) -> None:
    global _received
    _received = signum
    raise Terminated(signum)


def _install_signal_handlers() -> None:
    """SIGTERM/SIGHUP as :class:`Terminated`; SIGXFSZ ignored (a write beyond ``ulimit -f``
    then fails with EFBIG, reported in one line). Main thread only (signal's rule)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return
    for signum in (signal.SIGTERM, signal.SIGHUP):
        if signal.getsignal(signum) is not signal.SIG_IGN:       # nohup keeps SIGHUP ignored
            signal.signal(signum, _terminate)
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)


def _run(argv: Sequence[str] | None) -> int:
    from ioext_pin.outputs import (
        discard_unused_fresh_folders,
        held_output_locks,
        release_output_locks,
    )

    locks = held_output_locks()
    try:
        code = _run_command(argv)
        return 128 + _received if _received else code
    finally:
        discard_unused_fresh_folders()
        release_output_locks(locks)


def _undecodable_argument(argv: Sequence[str]) -> str | None:
    """The error line of the first argument that is not valid UTF-8 (a file name's raw bytes,
    decoded by Python as surrogate escapes), or None: arguments are written into JSON, HTML,
    reports and generated code, which hold UTF-8 text only."""
    for position, arg in enumerate(argv, 1):
        try:
            arg.encode("utf-8")
        except UnicodeEncodeError as exc:
            byte = ord(arg[exc.start]) - 0xDC00 if "\udc80" <= arg[exc.start] <= "\udcff" \
                else ord(arg[exc.start])
            return (f"ioext: error: argument {position} ({arg!r}) is not valid UTF-8 (byte "
                    f"0x{byte:02x} at character {exc.start}): ioext writes its arguments into "
                    "UTF-8 results; rename the file or folder")
    return None


def _symlink_loop(exc: RuntimeError) -> str | None:
    """The error line of pathlib's ``RuntimeError("Symlink loop from '<path>'")`` (Python <
    3.13 raises it from ``Path.resolve()`` on a link cycle), or None for any other error."""
    text = str(exc)
    prefix = "Symlink loop from "
    if not text.startswith(prefix):
        return None
    return f"ioext: error: {text[len(prefix):].strip(chr(39))}: symbolic-link loop (too many " \
           "levels of symbolic links)"


def _run_command(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    undecodable = _undecodable_argument(sys.argv[1:] if argv is None else argv)
    if undecodable is not None:
        _print_error(undecodable)
        return EXIT_BAD_INPUT
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version (0) or a usage error (2, printed in one line)
        return int(exc.code or 0)
    try:
        # a stage run by ``ioext demo --format svg`` keeps the demo's formats
        formats = dict.fromkeys([*requested_formats(), *getattr(args, "figure_formats", [])])
        if getattr(args, "keys", False):               # --keys: the file's keys, nothing run
            return print_keys(args._keys(), getattr(args, "json", False), args._keys_of)
        merge_platform(args)
        start, cpu = time.perf_counter(), os.times()
        with extra_formats(list(formats)), no_progress(getattr(args, "no_progress", False)), \
                verbosity_level(_verbosity(args)):
            code = int(args._run(args) or 0)
            _details(args, time.perf_counter() - start, cpu)
        sys.stdout.flush()
        return code
    except BrokenPipeError:
        raise
    except SingularityError as exc:     # a verdict on the design, not bad input
        if args.debug:
            raise
        text = str(exc)
        _print_error(f"ioext: {text if text.startswith('singular') else f'singular: {text}'}")
        return EXIT_NEGATIVE
    except IOExtError as exc:
        if args.debug:
            raise
        _print_error(f"ioext: error: {exc}")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        if _received:                                   # SIGTERM/SIGHUP (see _terminate)
            print(f"ioext: {signal.Signals(_received).name}: stopped", file=sys.stderr)
            return 128 + _received
        print("ioext: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except MemoryError as exc:    # a request too large for this machine: the user can lower it
        if args.debug:
            raise
        what = str(exc) or "allocation failed"
        _print_error(f"ioext: error: out of memory ({what}): ask for less (--res, --samples, "
                     "--mc) or use a larger machine")
        return EXIT_BAD_INPUT
    except Exception as exc:
        if args.debug:
            raise
        user_error: object = None
        if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
            from ioext_pin.outputs import no_space_error

            user_error = no_space_error(exc, os.fsdecode(exc.filename or "the output device"))
        elif isinstance(exc, OSError) and _user_named(exc.filename, args):
            user_error = _os_error_line(exc)
        elif isinstance(exc, UnicodeDecodeError):
            user_error = _undecodable_input(args)
        elif isinstance(exc, RuntimeError) and (loop := _symlink_loop(exc)) is not None:
            _print_error(loop)
            return EXIT_BAD_INPUT
        if user_error is not None:
            _print_error(f"ioext: error: {user_error}")
            return EXIT_BAD_INPUT
        # a bug, not bad input: still one line unless --debug
        _print_error(f"ioext: internal error: {type(exc).__name__}: {exc} (re-run with --debug)")
        return EXIT_INTERNAL


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ioext`` console script; returns the process exit code."""
    _install_signal_handlers()
    try:
        code = _run(argv)
        sys.stdout.flush()
        return code
    except BrokenPipeError:
        return _quiet_broken_pipe()


if __name__ == "__main__":
    sys.exit(main())

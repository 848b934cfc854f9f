"""Argument types and options shared by several sub-commands (not a command itself)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

__all__ = ["int_at_least", "positive_int", "non_negative_int", "finite_float", "positive_float",
           "BUNDLED_NAMES", "add_platform_argument", "add_platform_option", "add_plant_option",
           "platform_names", "merge_platform", "add_aux_argument", "add_output_arguments",
           "add_keys_argument", "add_jobs_argument", "print_keys", "platform_keys"]

AUX_CHOICES = ("double_integrator", "single_integrator", "static")


def int_at_least(lowest: int) -> Callable[[str], int]:
    """An argparse type: an integer >= ``lowest`` (argparse reports the error, exit 2)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < lowest:
            raise argparse.ArgumentTypeError(f"must be >= {lowest}, got {value}")
        return value
    return parse


positive_int = int_at_least(1)
non_negative_int = int_at_least(0)


def finite_float(text: str) -> float:
    """An argparse type: a finite real number (``nan``/``inf`` are refused, exit 2)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0 (exit 2 otherwise)."""
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


#: the bundled platforms' names as the help texts list them (kept light: ``ioext --help`` does
#: not import the platform files' module; tests/test_cli.py checks it against
#: :data:`ioext_pin.platforms.files.BUNDLED_PLATFORMS` and ``BUNDLED_MANIPULATORS``)
BUNDLED_NAMES = ("quad_io", "quad_io_tool", "quad_io_tool_tip", "hexa_io", "quad_io_single",
                 "iris_io", "borinot_fa2", "borinot_fa2_com", "hextilt_fa5", "hextilt_fa5_com")


def platform_names() -> str:
    """The bundled platforms' names, for help texts (``quad_io, hexa_io, ...``)."""
    return ", ".join(BUNDLED_NAMES)


def platform_keys() -> list[tuple[str, str, str, str, str]]:
    """The ``--keys`` rows of a platform file (``ioext_pin.platforms.files.PLATFORM_SCHEMA``)."""
    from ioext_pin.platforms.files import PLATFORM_SCHEMA

    return PLATFORM_SCHEMA.rows()


def add_platform_argument(parser: argparse.ArgumentParser, what: str = "platform file") -> None:
    """The platform a command is about, named one way on every command: the optional positional
    PLATFORM or ``--platform NAME`` (the same; :func:`merge_platform` joins them into
    ``args.platform``), a file or a bundled name (default: the bundled nominal Quad-IO), and
    ``--keys`` (the platform file's keys)."""
    parser.add_argument("platform", nargs="?", default=None, metavar="PLATFORM",
                        help=f"{what} (TOML) or a bundled platform's name ({platform_names()}); "
                             "default: the bundled Quad-IO (urdf/quad_io.toml); the same as "
                             "--platform")
    parser.add_argument("--platform", default=None, metavar="PLATFORM", dest="platform_option",
                        help="the same as the positional PLATFORM")
    add_keys_argument(parser, "platform file", platform_keys)


def add_platform_option(parser: argparse.ArgumentParser, what: str,
                        default: str = "the bundled Quad-IO") -> None:
    """``--platform NAME``: a platform file or a bundled name (commands whose positional is
    something else: a log, a scenario)."""
    parser.add_argument("--platform", default=None, metavar="PLATFORM",
                        help=f"{what}: a platform file (TOML) or a bundled name; default: "
                             f"{default}")


def add_plant_option(parser: argparse.ArgumentParser, default: str) -> None:
    """``--plant NAME``: the true plant flown (a platform file or a bundled name)."""
    parser.add_argument("--plant", default=None, metavar="PLATFORM",
                        help=f"the true plant: a platform file (TOML) or a bundled name "
                             f"(default: {default})")


def merge_platform(args: argparse.Namespace) -> None:
    """``args.platform`` from the positional PLATFORM or ``--platform`` (either; both only when
    they agree, else a one-line :class:`~ioext_pin.errors.ConfigError`)."""
    option = getattr(args, "platform_option", None)
    if option is None:
        return
    if args.platform is not None and args.platform != option:
        from ioext_pin.errors import ConfigError

        raise ConfigError(f"two platforms named: {args.platform!r} (positional) and "
                          f"--platform {option!r}; name it once")
    args.platform = option


def add_jobs_argument(parser: argparse.ArgumentParser, what: str, default: str) -> None:
    """``--jobs N``, the one parallelism flag of every command (``what`` runs at once)."""
    parser.add_argument("--jobs", "-j", type=int_at_least(1), default=None, metavar="N",
                        help=f"{what} (default: {default})")


def add_aux_argument(parser: argparse.ArgumentParser) -> None:
    """``--aux KIND``: the auxiliary actuation model of the Quad-IO problem."""
    parser.add_argument("--aux", default="double_integrator", choices=AUX_CHOICES,
                        help="auxiliary actuation model (default double_integrator; the other two "
                             "are the paper's Remark counterexamples)")


def add_output_arguments(parser: argparse.ArgumentParser) -> None:
    """``--out DIR`` and ``--force``, for :func:`ioext_pin.outputs.output_dir` (an explicit
    folder is checked by ``prepare_output_dir(args.out, force=args.force, create=False)``
    before any work); without ``--out`` a fresh folder under ``$IOEXT_RUNS_DIR``."""
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="output folder (default: a fresh folder "
                             "$IOEXT_RUNS_DIR/<command>-<subject>-<UTC time>, base ./ioext-runs);"
                             " refused when it already holds results")
    parser.add_argument("--force", action="store_true",
                        help="replace the previous results in --out (only in a folder ioext wrote)")


def add_keys_argument(parser: argparse.ArgumentParser, what: str,
                      rows: Callable[[], list[tuple[str, str, str, str, str]]]) -> None:
    """``--keys``: list every settable key of ``what`` (type, unit, TOML default, doc) and
    exit; ``rows`` (imported when asked) gives them, the CLI prints them (:func:`print_keys`)
    before the command runs."""
    parser.add_argument("--keys", action="store_true",
                        help=f"list every key of a {what} (type, unit, default as TOML, doc) and "
                             "exit (with --json: a JSON list)")
    parser.set_defaults(_keys=rows, _keys_of=what)


def print_keys(rows: list[tuple[str, str, str, str, str]], as_json: bool,
               what: str = "") -> int:
    """Print the ``--keys`` table (or, with ``as_json``, a strict JSON list): ``key = default``
    of a row pastes into the file (a dotted key is its table's key); returns 0."""
    from ioext_pin.outputs import strict_json_dumps
    from ioext_pin.schema import format_rows

    if as_json:
        fields = ("key", "type", "unit", "default", "doc")
        print(strict_json_dumps([dict(zip(fields, row)) for row in rows], indent=1))
    else:
        if what:
            print(f"# the keys of a {what}: `key = default` pastes into the file (TOML; a "
                  "dotted key is its table's key)")
        print(format_rows(rows))
    return 0

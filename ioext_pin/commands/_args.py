"""Argument types and options shared by several sub-commands (not a command itself)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

__all__ = ["int_at_least", "positive_int", "non_negative_int", "finite_float", "positive_float",
           "add_platform_argument", "add_aux_argument", "add_output_arguments",
           "add_keys_argument", "print_keys"]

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


def add_platform_argument(parser: argparse.ArgumentParser, what: str = "platform file") -> None:
    """The optional positional PLATFORM (default: the bundled nominal Quad-IO)."""
    parser.add_argument("platform", nargs="?", default=None,
                        help=f"{what} (TOML) or a bundled platform's name (quad_io, "
                             "quad_io_tool, quad_io_tool_tip, hexa_io, quad_io_single); default: "
                             "the bundled Quad-IO (urdf/quad_io.toml)")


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


def add_keys_argument(parser: argparse.ArgumentParser, what: str) -> None:
    """``--keys``: list every settable key of ``what`` (type, unit, default, doc) and exit."""
    parser.add_argument("--keys", action="store_true",
                        help=f"list every key of a {what} (type, unit, default, doc) and exit")


def print_keys(rows: list[tuple[str, str, str, str, str]], as_json: bool) -> int:
    """Print the ``--keys`` table (or, with ``as_json``, a strict JSON list); returns 0."""
    from ioext_pin.outputs import strict_json_dumps
    from ioext_pin.schema import format_rows

    if as_json:
        fields = ("key", "type", "unit", "default", "doc")
        print(strict_json_dumps([dict(zip(fields, row)) for row in rows], indent=1))
    else:
        print(format_rows(rows))
    return 0

"""Argument types and options shared by several sub-commands (not a command itself)."""

from __future__ import annotations

import argparse
from collections.abc import Callable

__all__ = ["int_at_least", "positive_int", "non_negative_int", "add_platform_argument", "add_aux_argument"]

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


def add_platform_argument(parser: argparse.ArgumentParser, what: str = "platform file") -> None:
    """The optional positional PLATFORM (default: the bundled nominal Quad-IO)."""
    parser.add_argument("platform", nargs="?", default=None,
                        help=f"{what} (TOML); default: the bundled Quad-IO (urdf/quad_io.toml)")


def add_aux_argument(parser: argparse.ArgumentParser) -> None:
    """``--aux KIND``: the auxiliary actuation model of the Quad-IO problem."""
    parser.add_argument("--aux", default="double_integrator", choices=AUX_CHOICES,
                        help="auxiliary actuation model (default double_integrator; the other two "
                             "are the paper's Remark counterexamples)")

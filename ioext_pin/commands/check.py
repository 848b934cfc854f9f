"""``ioext check [PLATFORM] [--envelope FILE] [--aux KIND] [--samples N] [--seed S] [--json]``.

Checks Theorem 1's conditions for the Quad-IO problem of a platform over an operating envelope:
relative degrees, the Condition 1 table, Condition 2 statistics of Gamma, the hover trim of every
rotor against its thrust range, one verdict line. Exit code 0 when both conditions hold, 1 when
one fails (or the problem is structurally defective: too few rotors for the declared outputs, an
output without relative degree), 2 for bad input. A hover trim outside a rotor's range is a
warning line (and ``hover_trim.within_limits = false`` in the JSON), not a Theorem 1 verdict.
"""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING

from ioext_pin.commands._args import add_aux_argument, add_platform_argument, positive_int, non_negative_int

if TYPE_CHECKING:
    from ioext_pin.platforms.model import TrimThrust

NAME = "check"
HELP = "check Theorem 1's conditions (relative degree, Condition 1 and 2) over an envelope"

EXIT_VIOLATED = 1


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_platform_argument(parser)
    parser.add_argument("--envelope", default=None, metavar="FILE",
                        help="operating envelope TOML "
                             "(default: ioext_pin/data/quad_io_envelope.toml)")
    add_aux_argument(parser)
    parser.add_argument("--samples", type=positive_int, default=2000,
                        help="number of uniform envelope samples (default 2000)")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="sampling seed (default 0)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    from ioext_pin.engine.envelope import Envelope
    from ioext_pin.platforms.quadrotor import load_problem
    from ioext_pin.engine.theorem import check

    problem = load_problem(args.platform, aux=args.aux)
    envelope = Envelope.load(args.envelope) if args.envelope else None
    report = check(problem, envelope, samples=args.samples, seed=args.seed)
    trim = problem.platform.hover_trim()
    outside = [t for t in trim if not t.within_limits]
    if args.json:
        data = report.to_dict()
        data["platform"] = args.platform or "bundled quad_io"
        data["aux"] = args.aux
        data["hover_trim"] = {"within_limits": not outside, "rotors": [t.to_dict() for t in trim]}
        print(json.dumps(data, indent=2, allow_nan=False))
    else:
        lines = report.summary().splitlines()
        lines[-1:-1] = [format_trim(trim)]
        print("\n".join(lines))
        for t in outside:
            print(f"warning: rotor {t.name}: hover trim {t.thrust:.4g} N outside its range "
                  f"[{t.thrust_min:g}, {t.thrust_max:g}] N")
    return 0 if report.holds else EXIT_VIOLATED


def format_trim(trim: tuple[TrimThrust, ...]) -> str:
    """One line: every rotor's hover thrust (N) and whether it is inside its range."""
    cells = ", ".join(f"{t.name} {t.thrust:.3g}{'' if t.within_limits else ' (OUTSIDE)'}"
                      for t in trim)
    ok = all(t.within_limits for t in trim)
    return f"Hover trim (N): {cells} -> {'within' if ok else 'OUTSIDE'} the thrust ranges"

"""Regenerate the linear-verification figures and tables (issue 6).

Runs :func:`ioext_pin.linear.verification.verify` on the bundled nominal Quad-IO and writes into
``--out`` (default ``analysis/out/verify``): the figures of
:data:`ioext_pin.linear.plots.FIGURES`, ``verify.json`` and three CSV tables:

- ``poles.csv``: loop, point, designed / linearization eigenvalue (re, im);
- ``steady_state.csv``: loop, dm, predicted / equilibrium / simulated vz steady-state error;
- ``zeros.csv``: tip height, platform, transmission zero (re, im), non-minimum phase flag.

``--quick`` uses the coarse robustness grids (CI runs it in a test).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

from ioext_pin.linear.plots import write_figures
from ioext_pin.linear.verification import verify


def write_tables(report: dict, out: Path) -> list[Path]:
    """Write the CSV tables of the module docstring; returns their paths."""
    poles, steady, zeros = out / "poles.csv", out / "steady_state.csv", out / "zeros.csv"
    with open(poles, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["loop", "point", "kind", "re", "im"])
        for label, loop in report["loops"].items():
            w.writerows([label, "-", "designed", re, im] for re, im in loop["designed_poles"])
            for point in loop["points"]:
                w.writerows([label, point["label"], "linearization", re, im]
                            for re, im in point["poles"])
    with open(steady, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["loop", "delta_m", "predicted", "equilibrium", "simulated"])
        for label, loop in report["loops"].items():
            w.writerows([label, r["delta_m"], r["predicted"], r["equilibrium"], r["simulated"]]
                        for r in loop["robustness"]["steady_state_vz"])
    with open(zeros, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["tip_z", "platform", "re", "im", "nonminimum_phase"])
        rows = {f"{report['zeros_tip'][2]:g}": report["zeros"]}
        rows.update(report["zeros_tip_height_sweep"])
        for dz, entry in rows.items():
            for kind, z in entry.items():
                w.writerows([dz, kind, re, im, re > 0] for re, im in z["zeros"])
    return [poles, steady, zeros]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="analysis/out/verify")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report, arrays = verify(quick=args.quick, progress=lambda m: print(m, file=sys.stderr))
    paths = write_figures(arrays, out) + write_tables(report, out)
    (out / "verify.json").write_text(json.dumps(report, indent=2, allow_nan=False))
    print(f"match error {report['match_error']:.3g}, cross-check {report['crosscheck_error']:.3g}, "
          f"passed {report['passed']}; wrote {', '.join(p.name for p in paths)} in {out}")
    return 0 if report["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())

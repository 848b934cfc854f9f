"""Knowledge study (issue 17, part 1): tracking error and stability of the Quad-IO loop versus a
mismatch between the internal controller that flies and the one the outer loop assumes.

Parameters (relative, :mod:`ioext_pin.linear.internal_knowledge`): the certified mass
``m_c = (1 + dm) m``, inertia ``J_c = (1 + dJ) J``, internal poles ``-(1 + dg) 2`` rad/s; the
true plant is the model. For each parameter alone (the others exact) and for the gains on top
of a mass mismatch:

- linearized at hover: largest real part of the loop's poles and the steady-state ``yd - y``
  over a grid, the stability boundary by bisection over a wide range;
- simulated: Scenario 1 (``--duration`` s) noise off and on, mean ``|e|`` per output.

Writes ``internal_knowledge.json``, ``internal_knowledge.csv`` (the grid) and
``internal_knowledge.png`` to ``--out``.

Usage: python analysis/internal_knowledge.py [--duration 20] [--out DIR]
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

from ioext_pin.linear.internal_knowledge import InternalMismatch, boundary, linearized, simulated
from ioext_pin.studies.setup import load_setup

GRIDS = {"mass": np.linspace(-0.3, 0.3, 13), "inertia": np.linspace(-0.5, 0.5, 11),
         "gains": np.linspace(-0.5, 1.0, 11)}
#: the gains again, with a 10 % mass error: K is cancelled only when the model is right
COMBINED = ("gains_at_mass_0.1", {"mass": 0.1})
RANGES = {"mass": (-0.9, 3.0), "inertia": (-0.9, 3.0), "gains": (-0.9, 3.0)}
SIMULATED = [{}, {"mass": 0.1}, {"mass": -0.1}, {"inertia": 0.3}, {"inertia": -0.3},
             {"gains": 0.5}, {"gains": -0.5}, {"mass": 0.1, "gains": 0.5}]


def study(duration: float) -> dict:
    scenario = load_setup("scenario1", [])
    grid = []
    for name, values in list(GRIDS.items()) + [(COMBINED[0], GRIDS["gains"])]:
        base = COMBINED[1] if name == COMBINED[0] else {}
        key = "gains" if name == COMBINED[0] else name
        for v in values:
            lin = linearized(scenario, InternalMismatch(**{**base, key: float(v)}))
            grid.append({"sweep": name, "value": float(v), "max_real_part": lin["max_real_part"],
                         **{f"ss_{k}": e for k, e in lin["steady_state_error"].items()}})
            print(f"{name} {v:+.3f}: max Re {lin['max_real_part']:.4f}, vz ss "
                  f"{lin['steady_state_error']['vz']:+.4f}")
    bounds = {n: boundary(scenario, n, *RANGES[n]) for n in RANGES}
    for n, b in bounds.items():
        print(f"boundary {n}: {b}")
    sims = []
    for case in SIMULATED:
        r = simulated(scenario, InternalMismatch(**case), duration)
        sims.append({"mismatch": case, **r})
        print(case, {k: (v["status"], round(v["mean_abs_error"]["vz"], 4)) for k, v in r.items()})
    return {"scenario": "scenario1", "duration_s": duration, "grid": grid, "boundaries": bounds,
            "simulated": sims}


def figure(result: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    sweeps = dict.fromkeys(r["sweep"] for r in result["grid"])
    for name in sweeps:
        rows = [r for r in result["grid"] if r["sweep"] == name]
        v = [r["value"] for r in rows]
        axes[0].plot(v, [r["max_real_part"] for r in rows], "o-", label=name)
        axes[1].plot(v, [r["ss_vz"] for r in rows], "o-", label=name)
    axes[0].set_xlabel("relative mismatch")
    axes[0].set_ylabel("max Re(pole) at hover (1/s)")
    axes[1].set_xlabel("relative mismatch")
    axes[1].set_ylabel("steady-state vz error yd - y (m/s)")
    for ax in axes[:2]:
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    labels = [", ".join(f"{k} {v:+g}" for k, v in s["mismatch"].items()) or "exact"
              for s in result["simulated"]]
    x = np.arange(len(labels))
    for off, key in ((-0.2, "noise_off"), (0.2, "noise_on")):
        axes[2].bar(x + off, [sum(e for e in s[key]["mean_abs_error"].values()
                                  if e is not None) for s in result["simulated"]], 0.4,
                    label=key.replace("_", " "))
    axes[2].set_xticks(x, labels, rotation=45, ha="right", fontsize=7)
    axes[2].set_ylabel(f"Scenario 1: sum of mean |e| ({result['duration_s']:g} s)")
    axes[2].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--out", default="analysis/out/internal_knowledge")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = study(args.duration)
    (out / "internal_knowledge.json").write_text(json.dumps(result, indent=1, allow_nan=False))
    with open(out / "internal_knowledge.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(result["grid"][0]))
        writer.writeheader()
        writer.writerows(result["grid"])
    figure(result, out / "internal_knowledge.png")
    return result


if __name__ == "__main__":
    main()

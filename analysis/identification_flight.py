"""Identification flight (issue 17): ``ioext simulate ident`` over seeds -- the commercial Quad
alone flies the excitation reference through its certified internal controller with hidden
``(m_c, J_c, K)``; the run is logged as a PX4 ULog (``sysid`` profile), read back and identified
from the file.

The flight is the simulator's (:func:`ioext_pin.sim.simulate` on the bundled ``ident``
scenario: the platform's rigid body on the compiled back-end, RK4 at 1 kHz, the paper's
actuation noise on the applied thrust and torque), with the scenario's ``[internal]`` replaced by
a seeded draw: mass +-20 %, diagonal inertia +-30 %, internal poles in [1.5, 4]; the excitation
and the noise are seeded by the same seed. The ULog is written by
:func:`ioext_pin.flightlog.simulated.write_run_ulog` (what ``ioext simulate ident --ulog sysid``
writes).

Two readings of the log per seed:

- ``full``: the log has the tool's ``ioext_internal_controller`` topic (reference slots, ``df3``,
  ``d2f3``): the set-points are those the controller computed (the noise acts on the plant), so
  recovery is limited by float32 logging only;
- ``px4``: only PX4's own topics (``trajectory_setpoint`` velocity / acceleration / jerk / yaw /
  yawspeed, thrust and torque set-points): ``df3``, ``d2f3``, snap and yaw acceleration are
  smoothing-spline derivatives.

``--setpoint-noise`` adds the same noise process to the logged set-points (a pessimistic case).
Writes ``identification_flight.json`` (per seed: relative errors, R^2, verdict) and
``identification_flight.png`` (relative errors over seeds) to ``--out``.

Usage: python analysis/identification_flight.py [--seeds 10] [--duration 60] [--out DIR]
       [--setpoint-noise]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
from pathlib import Path

import numpy as np

from ioext_pin.flightlog.identify import identification_data, identify
from ioext_pin.flightlog.reader import read_ulog
from ioext_pin.flightlog.record import FlightRecord
from ioext_pin.flightlog.simulated import run_record
from ioext_pin.flightlog.ulog_io import write_ulog
from ioext_pin.platforms.internal_model import ParametricController
from ioext_pin.platforms.model import load_platform
from ioext_pin.sim import simulate
from ioext_pin.sim.internal import InternalSpec
from ioext_pin.sim.noise import ActuationNoise
from ioext_pin.studies.setup import load_setup

DT = 0.001


def hidden_model(platform, rng: np.random.Generator) -> tuple[float, np.ndarray, np.ndarray]:
    """``(m_c, J_c, K)``: mass +-20 %, diagonal inertia +-30 %, internal poles in [1.5, 4]."""
    mass = platform.mass * (1 + rng.uniform(-0.2, 0.2))
    inertia = np.diag(np.diag(platform.inertia) * (1 + rng.uniform(-0.3, 0.3, 3)))
    gains = np.concatenate([np.poly(np.full(r, -p))[1:][::-1]
                            for r, p in zip((3, 3, 3, 2), rng.uniform(1.5, 4, 4))])
    return mass, inertia, gains


def hidden_spec(hidden: tuple[float, np.ndarray, np.ndarray]) -> InternalSpec:
    """The scenario's ``[internal]`` of a hidden model."""
    mass, inertia, gains = hidden
    cuts = np.cumsum((0, 3, 3, 3, 2))
    return InternalSpec(float(mass), tuple(tuple(map(float, r)) for r in inertia),
                        tuple(tuple(map(float, gains[a:b])) for a, b in zip(cuts[:-1], cuts[1:])),
                        "hidden draw")


def fly(platform, duration: float, hidden: tuple[float, np.ndarray, np.ndarray],
        seed: int, setpoint_noise: bool = False) -> FlightRecord:
    """One identification flight of the simulator as a record (``ident`` scenario, seed
    ``seed`` for the excitation and the noise)."""
    scenario = load_setup("ident", [f"duration={duration}", f"reference.duration={duration}",
                                    f"reference.seed={seed}", f"seed={seed}",
                                    "limits.max_velocity_error=10"])
    result = simulate(scenario.replace(internal=hidden_spec(hidden)))
    if not result.completed:
        raise RuntimeError(f"seed {seed}: the identification flight {result.status}")
    record = run_record(result, platform)
    if setpoint_noise:
        rng = np.random.default_rng(seed + 1000)
        V = ActuationNoise(q=0.4, k=0.1).sample(rng, len(record.t), DT)[:, 2:]
        record = dataclasses.replace(record, thrust_acceleration=record.thrust_acceleration
                                     + V[:, 0], torque=record.torque + V[:, 1:])
    return record


def px4_only(record: FlightRecord) -> FlightRecord:
    """The record without what only the tool logs (no ``ioext_internal_controller`` topic)."""
    return dataclasses.replace(record, thrust_rate=None, thrust_acceleration=None,
                               internal_reference=None)


def study(seeds: int, duration: float, out: Path, setpoint_noise: bool = False) -> dict:
    """Fly, log, read and identify ``seeds`` flights; returns the JSON record."""
    platform = load_platform()
    rows = []
    for seed in range(seeds):
        hidden = hidden_model(platform, np.random.default_rng(seed))
        record = fly(platform, duration, hidden, seed, setpoint_noise)
        pc = ParametricController.build(platform)
        truth = np.concatenate([pc.model_vector(hidden[0], hidden[1]), hidden[2]])
        row = {"seed": seed}
        for reading, rec in (("full", record), ("px4", px4_only(record))):
            with tempfile.TemporaryDirectory() as tmp:           # logs are large: not kept
                path = write_ulog(rec, Path(tmp) / f"ident_{reading}_{seed}.ulg", profile="sysid")
                flight = read_ulog(path, platform)
            est = identify(identification_data(flight.record), platform)
            rel = np.abs(est.values - truth) / np.abs(truth)
            row[reading] = {"model_rel_err_max": float(rel[:4].max()),
                            "gain_rel_err_max": float(rel[4:].max()),
                            "rel_err": dict(zip(est.names, rel.tolist())),
                            "r2": {c: q["r2"] for c, q in est.fit.items()}, "fits": est.fits}
        rows.append(row)
        print(f"seed {seed}: full m/J {row['full']['model_rel_err_max']:.2e} "
              f"K {row['full']['gain_rel_err_max']:.2e} | px4 m/J "
              f"{row['px4']['model_rel_err_max']:.2e} K {row['px4']['gain_rel_err_max']:.2e} "
              f"fits {row['px4']['fits']}")
    return {"seeds": seeds, "duration_s": duration, "setpoint_noise": setpoint_noise,
            "runs": rows}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--setpoint-noise", action="store_true")
    parser.add_argument("--out", default="analysis/out/identification_flight")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = study(args.seeds, args.duration, out, args.setpoint_noise)
    (out / "identification_flight.json").write_text(json.dumps(result, indent=2,
                                                               allow_nan=False))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4))
    for reading, marker in (("full", "o"), ("px4", "s")):
        for key, color in (("model_rel_err_max", "tab:blue"), ("gain_rel_err_max", "tab:red")):
            ax.semilogy([r["seed"] for r in result["runs"]], [r[reading][key] for r in
                                                              result["runs"]],
                        marker, color=color, label=f"{reading}: {key}")
    ax.axhline(0.02, color="tab:blue", ls="--", lw=0.8)
    ax.axhline(0.10, color="tab:red", ls="--", lw=0.8)
    ax.set_xlabel("seed")
    ax.set_ylabel("max relative error")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "identification_flight.png", dpi=110)
    return result


if __name__ == "__main__":
    main()

"""Identification flight (issue 17): the commercial Quad alone flies the excitation reference
through its certified internal controller with hidden ``(m_c, J_c, K)``; the run is logged as a
PX4 ULog (``sysid`` profile), read back and identified from the file, over seeds.

Stand-in for ``ioext simulate ident`` until the restructured simulator has it: the plant is the
platform's nominal rigid body (CoM at the body origin, true mass and inertia), integrated by RK4 at
1 kHz in one CasADi ``mapaccum`` with the controller held over each step and the paper's actuation
noise (``q = 0.4``, ``k = 0.1``, "paper" discretisation) added to the applied thrust and torque.
Hidden model: mass +-20 %, diagonal inertia +-30 %, internal poles in [1.5, 4] (seeded).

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

import casadi as ca
import numpy as np

from ioext_pin.flightlog.excitation import Excitation, identification_excitation
from ioext_pin.flightlog.identify import identification_data, identify
from ioext_pin.flightlog.internal_model import ParametricController
from ioext_pin.flightlog.reader import read_ulog
from ioext_pin.flightlog.record import FlightRecord, thrust_full_scales
from ioext_pin.flightlog.ulog_io import write_ulog
from ioext_pin.platforms.model import load_platform
from ioext_pin.platforms.rigid_body import euler_rates, newton_euler, rotation_rpy
from ioext_pin.sim.noise import ActuationNoise

DT = 0.001


def hidden_model(platform, rng: np.random.Generator) -> tuple[float, np.ndarray, np.ndarray]:
    """``(m_c, J_c, K)``: mass +-20 %, diagonal inertia +-30 %, internal poles in [1.5, 4]."""
    mass = platform.mass * (1 + rng.uniform(-0.2, 0.2))
    inertia = np.diag(np.diag(platform.inertia) * (1 + rng.uniform(-0.3, 0.3, 3)))
    gains = np.concatenate([np.poly(np.full(r, -p))[1:][::-1]
                            for r, p in zip((3, 3, 3, 2), rng.uniform(1.5, 4, 4))])
    return mass, inertia, gains


def closed_loop_run(platform, pc: ParametricController, gains: np.ndarray, model: np.ndarray,
                    steps: int) -> ca.Function:
    """``(x0 (14), refs (15, steps), noise (4, steps)) -> (x (14, steps), v1 (4, steps))``:
    state after each step and the controller output held over it."""
    x = ca.SX.sym("x", 14)
    refs, noise = ca.SX.sym("refs", 15), ca.SX.sym("noise", 4)
    v1 = pc.fn(x, refs, ca.DM(gains), ca.DM(model))

    def f(s: ca.SX) -> ca.SX:
        rpy, omega = s[6:9], s[9:12]
        acc, omega_dot = newton_euler(platform.mass, ca.DM.zeros(3), ca.DM(platform.inertia),
                                      platform.gravity, rotation_rpy(rpy), omega,
                                      ca.vertcat(0, 0, s[12] + noise[0]), v1[1:] + noise[1:])
        return ca.vertcat(s[3:6], acc, euler_rates(rpy, omega), omega_dot, s[13], v1[0])
    k1 = f(x)
    k2 = f(x + DT / 2 * k1)
    k3 = f(x + DT / 2 * k2)
    k4 = f(x + DT * k3)
    step = ca.Function("step", [x, refs, noise],
                       [x + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4), v1])
    return step.mapaccum("flight", steps)


def fly(platform, excitation: Excitation, hidden: tuple[float, np.ndarray, np.ndarray],
        seed: int, setpoint_noise: bool = False) -> FlightRecord:
    """One identification flight as a record (1 kHz, world ENU; starts at hover at 10 m)."""
    mass, inertia, gains = hidden
    pc = ParametricController.build(platform)
    steps = int(round(excitation.duration / DT))
    t = np.arange(steps + 1) * DT
    refs = excitation.slots(t)
    rng = np.random.default_rng(seed + 1000)
    noise = ActuationNoise(q=0.4, k=0.1).sample(rng, steps + 1, DT)[:, 2:]
    x0 = np.zeros(14)
    x0[2], x0[12] = 10.0, platform.weight
    run = closed_loop_run(platform, pc, gains, pc.model_vector(mass, inertia), steps)
    X, V = (np.asarray(a).T for a in run(x0, refs[:-1].T, noise[:-1].T))
    X = np.vstack([x0, X[:-1]])                  # state at t[k] and the output held after it
    t, refs = t[:-1], refs[:-1]
    if not np.isfinite(X).all() or np.abs(X[:, 6:8]).max() > 1.2:
        raise RuntimeError(f"seed {seed}: the identification flight diverged")
    if setpoint_noise:
        V = V + ActuationNoise(q=0.4, k=0.1).sample(rng, len(t), DT)[:, 2:]
    F, T = thrust_full_scales(platform)
    return FlightRecord(
        t=t, position=X[:, 0:3], velocity=X[:, 3:6], rpy=X[:, 6:9], body_rates=X[:, 9:12],
        thrust=X[:, 12], thrust_rate=X[:, 13], thrust_acceleration=V[:, 0], torque=V[:, 1:],
        velocity_setpoint=refs[:, [0, 4, 8]], yaw_setpoint=refs[:, 12],
        yawspeed_setpoint=refs[:, 13], internal_reference=refs, aux_thrust=np.zeros((len(t), 2)),
        landed=np.zeros(len(t), bool), thrust_full_scale=F, torque_full_scale=T,
        source=f"identification flight seed {seed}")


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
        record = fly(platform, identification_excitation(duration, seed), hidden, seed,
                     setpoint_noise)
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

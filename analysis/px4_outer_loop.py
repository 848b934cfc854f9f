"""Issue 29 item 4: Scenario 1 flown with PX4's controller inside and the exact outer loop on top.

The outer loop is Theorem 1 on the PX4 composite (:mod:`ioext_pin.px4.composite`): every 4 ms
(250 Hz, a usual offboard rate) it reads the vehicle's measured state (position, velocity,
attitude, body rate), completes it with its **mirror** (PX4's integrators and filters, the
collective thrust and its rate through the motor model, integrated by the loop itself from the
continuous composite; in the ``synced`` runs the velocity and rate integrals are PX4's, which
PX4 publishes: ``rate_ctrl_status``, and the acceleration setpoint of
``vehicle_local_position_setpoint`` less the P, D and feed-forward terms), computes
``u = Γ^-1 (w - l)`` with the engine's tracking law ``w`` (poles at ``-pole``) on the outputs
``vx, vy, vz, psi, phi, theta``, integrates its own setpoint states and auxiliary chains over
the period, and sends PX4 what PX4 reads (the mirror's values at mid-period: PX4 holds them
until the next): the
``trajectory_setpoint`` velocity, acceleration feed-forward, yaw and yaw rate (converted to NED
inside :class:`~ioext_pin.px4.loop.Px4Loop`), and the auxiliary rotors their ``d2f`` command.

The vehicle is the true platform (mass and inertia mismatch drawn from the seed), integrated
with RK4 at 1 ms under the paper's actuation noise (``q = 0.4``, ``k = 0.1``, discretisation
"paper", on ``[f1, f2, f3, tau]``); PX4 is :class:`~ioext_pin.px4.loop.Px4Loop`, PX4 v1.15.2's
cascade at its own rates (velocity 100 Hz, attitude 200 Hz, rates 400 Hz), discrete, with its
limits: the outer loop's model (continuous, limits off) is not the vehicle's PX4, and what that
costs is what is measured. The hover-thrust estimator is off (``MPC_USE_HTE = 0``; the composite
takes MPC_THR_HOVER constant) and MPC_THR_HOVER is left at PX4's default 0.5 (the Quad-IO hovers
at 0.46: PX4's vertical integral holds the difference, and the mirror knows it).

Beside it, on the same seeds: PX4 alone (the Lissajous velocity and its derivative as
``trajectory_setpoint``, yaw 0) in the same simulation, and the certified-class Quad-IO of the
project's simulator (``ioext simulate scenario1``, its own noise stream with that seed and the
same mismatch). Metrics after 5 s: RMS and max ``|v - v_d|`` (m/s), RMS and max roll/pitch
(deg: Quad-IO's auxiliary outputs, set-point 0), and the share of the outer loop's ticks at which
PX4's limits are inactive (where the composite is PX4's law).

Run: ``python analysis/px4_outer_loop.py [--seeds 3] [--duration 40]``; writes
``analysis/out/px4_outer_loop/px4_outer_loop.json`` and ``.png``.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import casadi as ca
import numpy as np

from ioext_pin.errors import SingularityError
from ioext_pin.platforms.model import Platform, load_platform
from ioext_pin.platforms.quadrotor import rigid_body_plant
from ioext_pin.px4.composite import Px4CompositeProblem, build_composite
from ioext_pin.px4.loop import Airframe, Px4Loop
from ioext_pin.px4.outer_loop import Px4OuterLoop
from ioext_pin.px4.parameters import Px4Parameters
from ioext_pin.sim.noise import ActuationNoise
from ioext_pin.sim.simulation import random_symmetric_direction

OUT = Path(__file__).parent / "out" / "px4_outer_loop"
DT = 0.001                               # plant step (s)
A, W = 3.0, 0.25                         # Scenario 1's Lissajous (m, rad/s)
SETTLE = 5.0                             # s: metrics after this


def lissajous(t: float, orders: int) -> np.ndarray:
    """``v_d^(k)`` for ``k = 0 .. orders`` (rows), ENU (m/s ...)."""
    out = np.zeros((orders + 1, 3))
    for k in range(orders + 1):
        out[k, 0] = -A * W * W ** k * math.sin(W * t + k * math.pi / 2)
        out[k, 1] = A * W * (2 * W) ** k * math.cos(2 * W * t + k * math.pi / 2)
    return out


def plant_step(platform: Platform, k: int) -> ca.Function:
    """RK4 over DT of the true vehicle ``[z, f3, df3, f_aux, df_aux]`` with ``d2f3``, torque,
    ``d2f_aux`` held and the actuation noise ``[f_aux, f3, tau]`` added to the applied
    thrusts and torque."""
    plant, _ = rigid_body_plant(platform)
    x = ca.SX.sym("x", 14 + 2 * k)
    d2f3, tau, d2fa = ca.SX.sym("d2f3"), ca.SX.sym("tau", 3), ca.SX.sym("d2fa", k)
    noise = ca.SX.sym("n", k + 4)
    z = x[:12]
    c1 = ca.vertcat(x[12] + noise[k], tau + noise[k + 1:])
    c2 = x[14:14 + k] + noise[:k]
    zdot = plant.d(z) + ca.mtimes(plant.G_s(z), c1) + ca.mtimes(plant.G_t(z), c2)
    held = [d2f3, tau, d2fa, noise]
    rhs = ca.Function("rhs", [x, *held], [ca.vertcat(zdot, x[13], d2f3, x[14 + k:], d2fa)])
    k1 = rhs(x, *held)
    k2 = rhs(x + DT / 2 * k1, *held)
    k3 = rhs(x + DT / 2 * k2, *held)
    k4 = rhs(x + DT * k3, *held)
    return ca.Function("step", [x, d2f3, tau, d2fa, noise],
                       [x + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])


def fly(model: Platform, truth: Platform, params: Px4Parameters, mode: str, seed: int,
        duration: float, problem: Px4CompositeProblem | None = None,
        tick: int = 4, pole: float = 3.0, q: float = 0.4) -> dict[str, object]:
    """One flight (``mode`` ``"px4"``: PX4 alone; ``"exact"``: the outer loop on top with its
    mirror; ``"synced"``: the same with the mirror's integrals set to PX4's at every tick,
    :meth:`~ioext_pin.px4.outer_loop.Px4OuterLoop.tick`), the outer loop every ``tick`` plant
    steps with tracking poles at ``-pole``
    (``(s + pole)^rho_i``). The setpoints sent are the mirror's at mid-period (PX4 holds
    them until the next; the mid value halves the hold's lag). A singular Γ ends the run as
    ``singular``. ``q``: the actuation noise's input std (0: none)."""
    k = len(model.auxiliary_rotors)
    step = plant_step(truth, k)
    loop = Px4Loop(params, Airframe.from_platform(model), (0, 4, 8, 12), 0.02)
    steps = int(round(duration / DT))
    noise = ActuationNoise(q=q, k=0.1, discretisation="paper").sample(
        np.random.default_rng(seed), steps, DT, channels=k + 4)
    x = np.zeros(14 + 2 * k)
    x[2], x[4], x[12] = 10.0, 1.0, truth.weight      # Scenario 1's start: vy = 1 m/s
    refs = np.zeros(15)
    d2fa = np.zeros(k)
    log = {"t": [], "v": [], "vd": [], "rpy": [], "inside": []}
    if mode in ("exact", "synced"):
        assert problem is not None
        outer = Px4OuterLoop(problem, x, tick * DT, pole, tick)
        rho = problem.relative_degree
    status = "completed"
    for i in range(steps):
        t = i * DT
        if i % tick == 0:
            vd = lissajous(t, 4)
            if mode == "px4":
                refs[[0, 4, 8]], refs[[1, 5, 9]] = vd[0], vd[1]
            else:
                yd = np.concatenate([vd[:rho[j] + 1, j] for j in range(3)]
                                    + [np.zeros(r + 1) for r in rho[3:]])
                try:
                    sp = outer.tick(x, yd, (loop.vel_int, loop.rate_int)
                                    if mode == "synced" else None)
                except SingularityError:
                    status = f"singular at {t:.2f} s (Gamma of the mirror's state)"
                    break
                log["inside"].append(sp.limits_inactive)
                refs[[0, 4, 8]], refs[[1, 5, 9]] = sp.velocity, sp.acceleration
                refs[12], refs[13] = sp.yaw, sp.yaw_rate
                d2fa = sp.d2f_aux
            log["t"].append(t)
            log["v"].append(x[3:6].copy())
            log["vd"].append(vd[0])
            log["rpy"].append(x[6:9].copy())
        v1 = loop.step(t, x, refs)
        x = np.asarray(step(x, v1[0], v1[1:], d2fa, noise[i]), float).ravel()
        err = np.linalg.norm(x[3:6] - lissajous(t + DT, 0)[0])
        if not np.all(np.isfinite(x)) or err > 2.0 or np.abs(x[6:8]).max() > math.radians(85):
            status = f"diverged at {t:.2f} s (|v - v_d| {err:.3g} m/s)"
            break
    return _metrics(log, status)


def _metrics(log: dict[str, list], status: str) -> dict[str, object]:
    t, v, vd, rpy = (np.array(log[k]) for k in ("t", "v", "vd", "rpy"))
    after = t >= SETTLE
    e = np.linalg.norm(v - vd, axis=1)[after]
    tilt = np.degrees(rpy[after][:, :2])
    out: dict[str, object] = {"status": status}
    if e.size:
        out.update(rms_velocity_error=float(np.sqrt(np.mean(e ** 2))),
                   max_velocity_error=float(e.max()),
                   rms_roll_pitch_deg=float(np.sqrt(np.mean(tilt ** 2))),
                   max_roll_pitch_deg=float(np.abs(tilt).max()))
    if log["inside"]:
        out["limits_inactive_fraction"] = float(np.mean(log["inside"]))
    return out


def certified(seed: int, dm: float, dJ: float, duration: float) -> dict[str, object]:
    """The project's certified-class Quad-IO on Scenario 1 with that seed and mismatch."""
    from ioext_pin.sim import simulate
    from ioext_pin.studies.setup import load_scenario

    res = simulate(load_scenario("scenario1", [f"seed={seed}", f"mass_mismatch={dm}",
                                               f"inertia_mismatch={dJ}",
                                               f"duration={duration}"]))
    idx = [res.output_names.index(n) for n in ("vx", "vy", "vz")]
    log = {"t": list(res.t), "v": list(res.y[:, idx]), "vd": list(res.yd[:, idx]),
           "rpy": list(res.x[:, 6:9]), "inside": []}
    return _metrics(log, res.status)


def main(seeds: int = 3, duration: float = 40.0) -> dict[str, object]:
    OUT.mkdir(parents=True, exist_ok=True)
    model = load_platform(None)
    params = Px4Parameters.from_mapping({"MPC_USE_HTE": 0.0}, "study")
    problem = build_composite(model, params)
    runs = []
    for seed in range(seeds):
        rng = np.random.default_rng(1000 + seed)
        dm, dJ = (0.0, 0.0) if seed == 0 else (float(rng.uniform(-0.1, 0.1)),
                                                float(rng.uniform(0.0, 0.2)))
        truth = model.with_mismatch(dm, dJ * random_symmetric_direction(
            np.random.default_rng(seed)))
        row: dict[str, object] = {"seed": seed, "mass_mismatch": dm, "inertia_mismatch": dJ}
        for mode, tick, pole in (("px4", 4, 0.0), ("exact", 4, 6.0), ("synced", 4, 3.0),
                                 ("synced", 4, 6.0), ("synced", 4, 10.0)):
            key = mode if mode == "px4" else f"{mode}_{int(round(1 / (tick * DT)))}hz_pole{pole:g}"
            start = time.process_time()
            row[key] = fly(model, truth, params, mode, seed, duration, problem, tick, pole)
            row[key]["cpu_s"] = time.process_time() - start      # type: ignore[index]
            print(f"seed {seed} dm {dm:+.3f} dJ {dJ:+.3f} {key}: {row[key]}", flush=True)
        row["certified_quad_io"] = certified(seed, dm, dJ, duration)
        print(f"seed {seed} certified Quad-IO: {row['certified_quad_io']}", flush=True)
        runs.append(row)
    data = {"duration": duration, "settle": SETTLE, "plant_dt": DT,
            "px4_parameters_changed": params.changed(), "runs": runs}
    (OUT / "px4_outer_loop.json").write_text(json.dumps(data, indent=2))
    plot(data)
    return data


def plot(data: dict[str, object]) -> None:
    """RMS velocity error and roll/pitch per seed and controller (a diverged or singular run
    is drawn at its value until it stopped, hollow)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = data["runs"]
    assert isinstance(runs, list)
    keys = [k for k in runs[0] if isinstance(runs[0][k], dict)]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, metric, label in ((axes[0], "rms_velocity_error", "RMS |v - v_d| (m/s)"),
                              (axes[1], "rms_roll_pitch_deg", "RMS roll/pitch (deg)")):
        for j, key in enumerate(keys):
            for r in runs:
                value = r[key].get(metric)
                if value is None:
                    continue
                done = r[key]["status"] == "completed"
                ax.semilogy(j + 0.1 * r["seed"], value, "o", color=f"C{j}",
                            mfc=f"C{j}" if done else "none")
        ax.set_xticks(range(len(keys)), keys, rotation=30, ha="right", fontsize=7)
        ax.set_ylabel(label)
    fig.suptitle("Scenario 1 with PX4 inside (hollow: the run did not complete)")
    fig.tight_layout()
    fig.savefig(OUT / "px4_outer_loop.png", dpi=110)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--duration", type=float, default=40.0)
    args = parser.parse_args()
    main(args.seeds, args.duration)

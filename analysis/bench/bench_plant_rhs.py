"""Per-call cost of the Python plants' right-hand sides (the reference back-ends' inner loops).

Measured: :meth:`PinocchioPlant.rhs` of the Scenario 1 plant (no wall) and the Scenario 2 plant
(the wall, the tool tip in contact), :meth:`ManipulatorPlant.derivative` of Borinot (base
velocity) and Borinot with the CoM velocity (``borinot_fa2_com``), :meth:`ArmSimulation.derivative`
(the manipulator loop's RK4 stage) and :meth:`ArmKinematics.r` (the arm-hold scenario's inverse
kinematics), each at random states (seeded), as CPU microseconds per call (best of
``--repeat``).

Each figure is printed beside the previous implementation's measured in the same run: the
commit ``--base`` (default :data:`BASE`, the last commit before the speed-up) has its
``ioext_pin`` extracted (``git archive``) into a temporary folder and this script run on it with
``--measure``, so both see the same machine load, and the two results compared (the largest
difference in ulps of each result's largest entry). ``--no-base`` prints
the recorded baseline (:data:`BASELINE_US`, measured with ``BASE`` on the CPU named) instead.
Usage: ``python analysis/bench/bench_plant_rhs.py [--calls N] [--repeat R] [--base COMMIT]``.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

#: the implementation before the speed-up (issue 28, the simulators' Python overhead)
BASE = "4ed9407"
#: microseconds CPU per call at BASE (AMD EPYC, AVX-512, 2 cores shared with 4 sessions)
BASELINE_US = {"scenario1 PinocchioPlant.rhs": 11.7, "scenario2 PinocchioPlant.rhs": 21.5,
               "borinot_fa2 ManipulatorPlant.derivative": 63.4,
               "borinot_fa2_com ManipulatorPlant.derivative": 73.8,
               "borinot_fa2_com ArmSimulation.derivative": 81.1,
               "borinot_fa2_com ArmKinematics.r": 7.0}
#: calls whose results are compared with the previous implementation's
COMPARED = 100
ROOT = Path(__file__).resolve().parents[2]


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``), else the machine type."""
    try:
        for row in Path("/proc/cpuinfo").read_text().splitlines():
            if row.startswith("model name"):
                return row.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform
    return platform.machine() or "unknown CPU"


def per_call(fn: Callable[[int], object], calls: int, repeat: int) -> float:
    """Best CPU microseconds per call of ``fn(i)`` over ``repeat`` rounds of ``calls`` calls."""
    best = float("inf")
    for _ in range(repeat):
        c0 = time.process_time()
        for i in range(calls):
            fn(i)
        best = min(best, time.process_time() - c0)
    return 1e6 * best / calls


def _calls(fn: Callable[..., object], *rows: np.ndarray) -> Callable[[int], object]:
    """``i -> fn(rows[0][i], rows[1][i], ...)`` (the arguments gathered beforehand)."""
    args = list(zip(*rows))

    def call(i: int) -> object:
        return fn(*args[i])
    return call


def workloads(calls: int) -> dict[str, Callable[[int], object]]:
    """The measured calls, each ``fn(i)`` on the ``i``-th of ``calls`` random inputs."""
    from ioext_pin.platforms.manipulator import load_manipulator
    from ioext_pin.platforms.manipulator_plant import ManipulatorPlant
    from ioext_pin.sim.arm_hold import ArmKinematics
    from ioext_pin.sim.manipulator import ArmSimulation
    from ioext_pin.sim.plant import PinocchioPlant
    from ioext_pin.sim.scenario import load_scenario
    from ioext_pin.sim.setup import resolve

    rng = np.random.default_rng(0)
    out: dict[str, Callable[[int], object]] = {}
    for name in ("scenario1", "scenario2"):
        setup = resolve(load_scenario(name))
        params = setup.plant_parameters
        plant = PinocchioPlant(setup.plant, params, setup.scenario.wall)
        x = rng.normal(scale=0.1, size=(calls, params.n_state))
        x[:, 12] = params.mass * params.gravity
        if setup.scenario.wall is not None:     # the tool tip just inside the wall
            offset = setup.scenario.wall.offset
            x[:, 0:3] += np.asarray(setup.scenario.wall.normal) * offset
        v1 = rng.normal(size=(calls, 4))
        u2 = rng.normal(size=(calls, params.n_aux))
        n = rng.normal(scale=0.01, size=(calls, params.n_noise))
        out[f"{name} PinocchioPlant.rhs"] = _calls(plant.rhs, x, v1, u2, n)
    for name in ("borinot_fa2", "borinot_fa2_com"):
        manip = load_manipulator(name)
        mplant = ManipulatorPlant(manip)
        nj = len(manip.joints)
        z = rng.normal(scale=0.1, size=(calls, 12 + 2 * nj))
        z[:, 12:12 + nj] += [j.home for j in manip.joints]
        c1 = np.column_stack([np.full(calls, float(manip.vehicle.weight)),
                              rng.normal(scale=0.01, size=(calls, 3))])
        c2 = rng.normal(scale=0.1, size=(calls, nj)) + [j.home for j in manip.joints]
        out[f"{name} ManipulatorPlant.derivative"] = _calls(mplant.derivative, z, c1, c2)
    scenario = load_scenario("arm_hold", ["duration=0.01"])
    sim = ArmSimulation(scenario)
    x0 = sim.initial_state()
    xs = x0 + rng.normal(scale=0.01, size=(calls, len(x0)))
    v1s = rng.normal(scale=0.1, size=(calls, 4))
    u2s = c2
    out["borinot_fa2_com ArmSimulation.derivative"] = _calls(sim.derivative, xs, v1s, u2s)
    kin = ArmKinematics(manip, (0, 1, 2), tuple(range(len(manip.joints))), 0.0)
    qs = kin.q + rng.normal(scale=0.1, size=(calls, len(kin.q)))
    out["borinot_fa2_com ArmKinematics.r"] = _calls(kin.r, qs)
    return out


def measure(calls: int, repeat: int) -> dict[str, dict]:
    """``{"us": label -> microseconds CPU per call, "values": label -> the results of the first
    :data:`COMPARED` calls}`` of every workload (:func:`workloads`)."""
    figures, values = {}, {}
    for label, fn in workloads(calls).items():
        values[label] = [np.asarray(fn(i), float).tolist() for i in range(min(calls, COMPARED))]
        figures[label] = per_call(fn, calls, repeat)
    return {"us": figures, "values": values}


def ulps(now: list, before: list) -> float:
    """The largest difference of two runs' results, in ulps of each result's largest entry."""
    worst = 0.0
    for a, b in zip(now, before):
        a, b = np.asarray(a), np.asarray(b)
        worst = max(worst, float(np.max(np.abs(a - b)) / np.spacing(np.max(np.abs(b)))))
    return worst


def measure_base(commit: str, calls: int, repeat: int) -> dict[str, dict] | None:
    """The figures of ``commit``'s implementation: this script run on that commit's
    ``ioext_pin`` (``git archive`` into a temporary folder); ``None`` when git cannot give
    it."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit, "ioext_pin"],
                             capture_output=True)
    if archive.returncode:
        print(f"(no base run: git archive {commit}: {archive.stderr.decode().strip()})")
        return None
    with tempfile.TemporaryDirectory(prefix="bench-plant-base-") as tree:
        with tarfile.open(fileobj=io.BytesIO(archive.stdout)) as tar:
            tar.extractall(tree, filter="data")
        env = dict(os.environ, PYTHONPATH=tree)
        run = subprocess.run([sys.executable, __file__, "--measure", "--calls", str(calls),
                              "--repeat", str(repeat)], cwd=tree, env=env,
                             capture_output=True, text=True, check=True)
        return json.loads(run.stdout.splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--base", default=BASE,
                        help="the commit measured beside (default %(default)s)")
    parser.add_argument("--no-base", action="store_true", help="print the recorded baseline")
    parser.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        print(json.dumps(measure(args.calls, args.repeat)))
        return
    print(f"CPU: {cpu_model()}; load average (1, 5, 15 min): "
          + ", ".join(f"{v:.2f}" for v in os.getloadavg()))
    now = measure(args.calls, args.repeat)
    base = None if args.no_base else measure_base(args.base, args.calls, args.repeat)
    source = f"{args.base}, this run" if base is not None else f"{BASE}, recorded"
    print(f"CPU microseconds per call, best of {args.repeat} x {args.calls} calls "
          f"(previous implementation: {source}; results compared over {COMPARED} calls)")
    for label, us in now["us"].items():
        before = (base["us"] if base is not None else BASELINE_US).get(label, float("nan"))
        same = ("" if base is None else
                f"   results within {ulps(now['values'][label], base['values'][label]):.0f} ulp")
        print(f"  {label:44s} {us:8.1f} us   previous {before:8.1f} us   "
              f"x{before / us:5.2f}{same}")

if __name__ == "__main__":
    main()

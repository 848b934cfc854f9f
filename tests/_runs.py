"""Synthetic run files for playback and report tests (the run-file contract, no simulator),
and a decoder for the meshcat command stream embedded in an exported playback page.

The motion is smooth and known in closed form, so tests can compare what a viewer shows with
the saved samples: a straight flight along world +y at 3 m/s from ``[0, 0, 10]`` m until the tool
tip (body ``[0, 0.5, 0]`` m) reaches the wall ``y = 24.6`` m, then a push against it, with small
attitude oscillations and sinusoidal auxiliary thrusts.
"""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import msgpack
import numpy as np
import umsgpack

from ioext_pin.platforms.model import bundled_platform
from ioext_pin.platforms.quadrotor import OUTPUT_NAMES, STATE_NAMES
from ioext_pin.sim.result import SimResult

__all__ = ["synthetic_result", "write_run", "write_arm_run", "page_commands", "page_clips",
           "WALL", "PLAYBACK_READY"]

WALL = {"normal": [0.0, 1.0, 0.0], "offset": 24.6}

#: true in an exported playback page once its viewer has built the scene and its animation
PLAYBACK_READY = "window.viewer && viewer.animator && viewer.animator.actions.length > 0"


def _rotation(rpy: np.ndarray) -> np.ndarray:
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def synthetic_result(duration: float = 12.0, rate: float = 200.0, controller: str = "quad-io",
                     phase: float = 0.0) -> SimResult:
    """A run of ``duration`` s sampled at ``rate`` Hz (see the module docstring)."""
    t = np.arange(0.0, duration + 0.5 / rate, 1.0 / rate)
    n = len(t)
    stop = (WALL["offset"] - 0.5 + 0.05) / 3.0          # tip about 4 cm into the wall
    y = np.where(t < stop, 3.0 * t, 3.0 * stop + 0.01 * np.sin(t - stop))
    vy = np.where(t < stop, 3.0, 0.01 * np.cos(t - stop))
    rpy = np.column_stack([0.15 * np.sin(0.9 * t + phase), 0.1 * np.sin(0.6 * t),
                           0.1 * np.sin(0.2 * t)])
    x = np.zeros((n, 18))
    x[:, 0] = 0.3 * np.sin(0.5 * t + phase)
    x[:, 1] = y
    x[:, 2] = 10.0 + 0.2 * np.sin(0.3 * t)
    x[:, 4] = vy
    x[:, 6:9] = rpy
    tip = np.array([x[k, :3] + _rotation(rpy[k]) @ [0.0, 0.5, 0.0] for k in range(n)])
    depth = np.maximum(tip[:, 1] - WALL["offset"], 0.0)
    force = np.zeros((n, 3))
    force[:, 1] = -1.0e4 * depth ** 1.5
    aux = np.column_stack([6.0 * np.sin(0.7 * t), 4.0 * np.cos(0.4 * t + phase)])
    yd = np.zeros((n, 6))
    yd[:, 1] = 3.0
    y_out = np.column_stack([x[:, 3:6], rpy[:, 2], rpy[:, 0], rpy[:, 1]])
    config = {"platform": str(bundled_platform("quad_io_tool_tip")), "controller": controller,
              "scenario": "scenario2", "seed": 0, "wall": WALL}
    thrust = np.column_stack([np.full((n, 4), 5.6), aux])
    return SimResult(t=t, x=x, y=y_out, yd=yd, u=np.zeros((n, 6)), contact_force=force,
                     tip_position=tip, aux_thrust=aux, rotor_thrust=thrust, status="completed",
                     state_names=STATE_NAMES, output_names=OUTPUT_NAMES,
                     rotor_names=("front_left", "rear_left", "rear_right", "front_right",
                                  "aux_x", "aux_y"),
                     rotor_limits=np.array([[0.0, 12.0]] * 4 + [[-8.0, 8.0]] * 2),
                     config=config)


def write_run(path: str | Path, **kwargs) -> Path:
    """Save :func:`synthetic_result` (``kwargs`` passed on) as a run file at ``path``."""
    return synthetic_result(**kwargs).save(path)


def write_arm_run(path: str | Path) -> Path:
    """1.5 s of Borinot (CoM velocity, ``borinot_fa2_com``) hovering while its end effector
    moves 5 cm forward and 3 cm up (both joints swing by more than 0.05 rad), noise free, saved
    at ``path`` (the aerial manipulator's simulator: a real run, not synthetic)."""
    from ioext_pin.sim.manipulator import ArmSimulation
    from ioext_pin.sim.scenario import load_scenario

    scenario = load_scenario("scenario1", [
        "platform=borinot_fa2_com", "noise=false", "ref_perturbation=false", "duration=1.5",
        "reference={kind='line', velocity=[0, 0, 0]}", "initial.velocity=[0, 0, 0]",
        "arm.line=[0.05, 0, 0.03]", "arm.line_start=0.1", "arm.line_duration=1.2"])
    result = ArmSimulation(scenario).run()
    assert result.status == "completed", result.status
    return result.save(path)


def page_commands(page: str) -> list[dict]:
    """The meshcat commands embedded in an exported playback page, decoded by msgpack's C
    reader (a reader other than the pure-Python umsgpack meshcat writes with, and ~10x faster
    on a page's animation clips); extension types (meshcat's typed arrays) as ``umsgpack.Ext``,
    as umsgpack decodes them."""
    blob = re.search(r"var commands = (\[.*?\]);", page, re.S).group(1)
    return [unpack_command(base64.b64decode(c)) for c in json.loads(blob)]


def unpack_command(raw: bytes) -> dict:
    """One packed meshcat command, decoded as ``umsgpack.unpackb`` does (arrays as
    ``umsgpack.Ext``) by msgpack's C reader."""
    return msgpack.unpackb(raw, strict_map_key=False,
                           ext_hook=lambda code, data: umsgpack.Ext(code, data))


def page_clips(page: str) -> dict[str, dict[str, list]]:
    """``{node path: {track name: keys}}`` of the page's one animation."""
    (animation,) = [c for c in page_commands(page) if c["type"] == "set_animation"]
    return {a["path"]: {tr["name"]: tr["keys"] for tr in a["clip"]["tracks"]}
            for a in animation["animations"]}


if __name__ == "__main__":  # pragma: no cover - manual use
    print(json.dumps(synthetic_result().summary(), indent=1))

"""Synthetic identification data: envelope states, references, the internal controller with
hidden parameters, the paper's low-pass actuation noise on the set-points; the flight record
and ``ioext log``'s figure of it."""

from __future__ import annotations

import numpy as np
from _analysis import analysis_module

from ioext_pin.engine.envelope import Envelope
from ioext_pin.flightlog.identify import IdentificationData
from ioext_pin.flightlog.record import FlightRecord, thrust_full_scales
from ioext_pin.platforms.internal_model import ParametricController
from ioext_pin.platforms.quadrotor import build_problem
from ioext_pin.sim.noise import ActuationNoise

DT = 0.004


STUDY = analysis_module("identification_flight")


def synthetic_data(platform, seed: int, samples: int = 3000, noise: bool = True,
                   tilt_inertia: float = 0.0):
    """``(IdentificationData, truth vector, (mass, inertia, gains))``; ``tilt_inertia`` (rad)
    turns the hidden inertia's principal axes about (1, 1, 1) (products of inertia: a
    vehicle whose inertia is not diagonal in the body axes)."""
    rng = np.random.default_rng(seed)
    problem = build_problem(platform)
    X = Envelope.default().sample(problem, samples, seed)[:, :14]
    y1 = np.asarray(problem.internal_derivatives_fn.map(samples)(X.T)).T
    refs = np.zeros((samples, 15))
    k = j = 0
    for r in (3, 3, 3, 2):              # references near the state, as a tracking flight's
        refs[:, k:k + r] = y1[:, j:j + r] + rng.normal(0, 1, (samples, r)) * [1, 2, 5][:r]
        refs[:, k + r] = rng.normal(0, 10, samples)
        k, j = k + r + 1, j + r
    mass, inertia, gains = STUDY.hidden_model(platform, rng)
    if tilt_inertia:
        from scipy.spatial.transform import Rotation

        R = Rotation.from_rotvec(np.full(3, tilt_inertia / np.sqrt(3.0))).as_matrix()
        inertia = R @ inertia @ R.T
    pc = ParametricController.build(platform, inertia="full" if tilt_inertia else "diagonal")
    model = pc.model_vector(mass, inertia)
    v1 = np.asarray(pc.fn.map(samples)(X.T, refs.T, gains, model)).T
    if noise:                            # channels f3, tau_x, tau_y, tau_z of the paper's noise
        v1 = v1 + ActuationNoise(q=0.4, k=0.1).sample(rng, samples, DT)[:, 2:]
    data = IdentificationData(np.arange(samples) * DT, X, refs, v1)
    return data, np.concatenate([model, gains]), (mass, inertia, gains)


def record_of(data: IdentificationData, platform) -> FlightRecord:
    """The synthetic samples as a flight record (airborne throughout)."""
    F, T = thrust_full_scales(platform)
    X = data.x1
    return FlightRecord(
        t=data.t, position=X[:, 0:3], velocity=X[:, 3:6], rpy=X[:, 6:9], body_rates=X[:, 9:12],
        thrust=X[:, 12], thrust_rate=X[:, 13], thrust_acceleration=data.v1[:, 0],
        torque=data.v1[:, 1:], internal_reference=data.refs,
        velocity_setpoint=data.refs[:, [0, 4, 8]], yaw_setpoint=data.refs[:, 12],
        yawspeed_setpoint=data.refs[:, 13], aux_thrust=np.zeros((len(data.t), 2)),
        landed=np.zeros(len(data.t), bool), thrust_full_scale=F, torque_full_scale=T,
        source="synthetic")


def flight_figure(path):
    """``ioext log``'s ``flight.png`` (:func:`ioext_pin.commands.log._plot`) of a synthetic
    400-sample flight of the bundled platform, saved to ``path``: ``(figure, record)``."""
    from ioext_pin.commands.log import _plot
    from ioext_pin.flightlog.trajectory import flight_conditioning, state_trajectory
    from ioext_pin.platforms.model import load_platform

    platform = load_platform()
    data, _, _ = synthetic_data(platform, 1, samples=400)
    record = record_of(data, platform)
    problem = build_problem(platform)
    X = state_trajectory(record, problem.state_names)
    cond = flight_conditioning(problem, Envelope.default(), record.t, X)
    return _plot(path, record, X, problem.state_names, cond), record

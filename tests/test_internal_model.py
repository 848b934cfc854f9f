"""engine.systems.InternalModel: the certified controller designed on a model of its own (an
aerial manipulator's flight controller is the vehicle's single body), read through a
measurement of the plant's state; without it, or with the plant itself, nothing changes."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from ioext_pin.engine.systems import Actuation, AuxiliaryOutput, InternalModel, Plant, compose
from ioext_pin.engine.theorem import IOExtProblem
from ioext_pin.errors import ConfigError


def _plant(mass: float, names=("vel",)) -> Plant:
    """z = [p, v, s]: v' = c1 / mass + c2, s' = c2 (a second channel of c2's), y1 = v."""
    z, c1, c2 = ca.SX.sym("z", 3), ca.SX.sym("c1", 1), ca.SX.sym("c2", 1)
    zdot = ca.vertcat(z[1], c1[0] / mass + c2[0], c2[0] - z[2])
    return Plant.from_dynamics(z, c1, c2, zdot, z[1], ("p", "v", "s"), names)


def _system(plant: Plant, internal: InternalModel | None):
    z = ca.SX.sym("z", 3)
    aux_out = AuxiliaryOutput.from_expression(z, z[2], ("s",))
    return compose(plant, Actuation.integrator_chains(("c1",), (0,)),
                   Actuation.integrator_chains(("c2",), (0,)), aux_out, rho1=(1,),
                   internal_model=internal)


def test_internal_model_sets_the_controllers_numbers():
    true_mass, model_mass = 2.0, 2.5
    z = ca.SX.sym("z", 3)
    identity = ca.Function("measure", [z], [z], ["z"], ["z_c"])
    plain = IOExtProblem(_system(_plant(true_mass), None))
    own = IOExtProblem(_system(_plant(true_mass), InternalModel(_plant(model_mass), identity)))
    same = IOExtProblem(_system(_plant(true_mass), InternalModel(_plant(true_mass), identity)))
    x = np.array([0.3, -0.7, 0.2])
    assert plain.internal_A(x)[0, 0] == pytest.approx(1 / true_mass, rel=1e-15)
    assert own.internal_A(x)[0, 0] == pytest.approx(1 / model_mass, rel=1e-15)
    # y1' = c1 / m + c2 with c1 = A^-1 u1 = m_c u1: the column of u1 is m_c / m
    assert own.Gamma(x)[0] == pytest.approx([model_mass / true_mass, 1.0], rel=1e-14)
    for fn in ("Gamma", "l", "internal_A", "internal_b"):
        a, b = getattr(plain, fn)(x), getattr(same, fn)(x)
        assert np.max(np.abs(a - b)) <= 1e-14 * max(1.0, np.max(np.abs(a)))


def test_internal_model_reads_the_state_through_its_measurement():
    """The controller's model sees ``z_c = [p, 2 v, s]`` (a scaled sensor): its derivative
    ``y1^(0)`` is the measured 2 v, so the reference assignment hands it 2 v."""
    z = ca.SX.sym("z", 3)
    scaled = ca.Function("measure", [z], [ca.vertcat(z[0], 2 * z[1], z[2])], ["z"], ["z_c"])
    problem = IOExtProblem(_system(_plant(2.0), InternalModel(_plant(2.0), scaled)))
    x = np.array([0.3, -0.7, 0.2])
    refs = problem.reference_assignment(x, [1.5])
    assert refs == pytest.approx([-1.4, 1.5], rel=1e-15)


def test_internal_model_needs_the_plants_primary_outputs():
    z = ca.SX.sym("z", 3)
    identity = ca.Function("measure", [z], [z], ["z"], ["z_c"])
    with pytest.raises(ConfigError, match="primary outputs must be the plant's"):
        _system(_plant(2.0), InternalModel(_plant(2.0, ("other",)), identity))

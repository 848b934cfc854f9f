"""Issue 26 (speed): the compiled closed loop of an aerial manipulator
(:mod:`ioext_pin.sim.manipulator_kernel`) against the reference, Pinocchio's plant stepped in
Python (``backend = "pinocchio"``, :mod:`ioext_pin.sim.manipulator`).

- both back-ends fly the same trajectory: states, outputs, commands and records agree to 9
  digits of each column's largest magnitude (at least 1e-3 SI) over the run, with the same
  status and length, on both example-robot-data robots (a 2-joint torque arm and a 5-joint
  servo arm), the end effector moving;
- the same stop at the joint limits, word for word;
- the arm reference as one table equals the step-by-step reference;
- the nested fold (``mapaccum`` ``base``) equals the flat one.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from ioext_pin.platforms.manipulator_problem import load_manipulator_problem
from ioext_pin.sim.arm_reference import ArmMotion, ArmReference
from ioext_pin.sim.manipulator import ArmSimulation
from ioext_pin.sim.manipulator_kernel import arm_step_function
from ioext_pin.sim.scenario import load_scenario

QUIET = ["noise=false", "ref_perturbation=false"]
#: digits the two back-ends share (relative to each column's largest magnitude)
DIGITS = 9
#: columns smaller than this (SI units) are compared to it instead
FLOOR = 1e-3

CASES = {
    "borinot_fa2_com": ("duration=2", "arm.line=[0.02, 0, 0.01]", "arm.line_start=0.2",
                        "arm.line_duration=1.5"),
    "hextilt_fa5_com": ("duration=1", "reference.amplitude=0.5",
                        "initial.velocity=[0, 0.125, 0]"),
}


def _runs(name: str, *sets: str):
    problem = load_manipulator_problem(name)
    out = {}
    for backend in ("compiled", "pinocchio"):
        scenario = load_scenario("scenario1", [f"platform={name}", *QUIET, *sets,
                                               f"backend={backend}"])
        out[backend] = ArmSimulation(scenario, problem).run()
    return out["compiled"], out["pinocchio"]


def _assert_close(got: np.ndarray, ref: np.ndarray, what: str) -> None:
    scale = np.maximum(np.abs(ref).max(axis=0, initial=0.0), FLOOR)
    err = (np.abs(got - ref) / scale).max(initial=0.0)
    assert err <= 10.0 ** -DIGITS, f"{what}: compiled and Pinocchio differ by {err:.2e} relative"


@pytest.mark.parametrize("name", CASES)
def test_compiled_loop_flies_the_pinocchio_trajectory(name):
    compiled, stepped = _runs(name, *CASES[name])
    assert compiled.status == stepped.status == "completed"
    assert len(compiled.t) == len(stepped.t)
    assert compiled.config["backend"] == "compiled" and stepped.config["backend"] == "pinocchio"
    for what in ("x", "y", "yd", "u", "v1", "internal_reference", "rotor_thrust",
                 "tip_position"):
        _assert_close(getattr(compiled, what), getattr(stepped, what), what)
    # the arm moved: a comparison of two resting arms would prove little
    assert np.ptp(stepped.tip_position, axis=0).max() > 1e-2


def test_both_backends_stop_at_the_joint_limits_alike():
    """A 0.3 m reach drives Borinot's elbow to its limit: the same sample, the same words."""
    compiled, stepped = _runs("borinot_fa2_com", "duration=3", "arm.line=[0.3, 0, 0]",
                              "arm.line_start=0.1", "arm.line_duration=1.0")
    assert stepped.status.startswith("stopped by the joint limits at t = ")
    assert compiled.status == stepped.status
    assert len(compiled.t) == len(stepped.t)


def test_reference_table_is_the_stepped_reference():
    problem = load_manipulator_problem("borinot_fa2_com")
    scenario = load_scenario("scenario1", ["platform=borinot_fa2_com"])
    rho = problem.defined_relative_degree()
    y0 = np.linspace(0.1, 0.6, problem.p)
    motion = ArmMotion(line=(0.05, -0.02, 0.01), line_start=0.1, line_duration=0.3,
                       follow_base=True)
    ref = ArmReference(scenario.reference, motion, problem.output_names, rho, y0)
    dt, steps = 1e-3, 600
    table = ref.table(steps, dt)
    rows = []
    for _ in range(steps + 1):
        rows.append(ref.slots())
        ref.advance(dt)
    stepped = np.array(rows)
    assert table.shape == stepped.shape
    scale = np.maximum(np.abs(stepped).max(axis=0), 1.0)
    assert (np.abs(table - stepped) / scale).max() < 1e-12


def test_nested_fold_equals_the_flat_fold():
    problem = load_manipulator_problem("borinot_fa2_com")
    scenario = load_scenario("scenario1", ["platform=borinot_fa2_com", *QUIET])
    gains = scenario.gains.tracking(problem.output_names, problem.defined_relative_degree())
    step = arm_step_function(problem, gains, 1e-3, 1)
    n = 120
    sim = ArmSimulation(scenario, problem)
    x0 = sim.initial_state()
    y0 = sim.plant.outputs(x0[:sim.nz], problem.output_names)
    motion = ArmMotion(line=(0.02, 0.0, 0.01), line_start=0.0, line_duration=0.2)
    ref = ArmReference(scenario.reference, motion, problem.output_names, sim.rho, y0)
    yd = np.ascontiguousarray(ref.table(n - 1, 1e-3).T)
    args = (x0, np.zeros((0, n)), np.arange(n) * 1e-3, np.zeros((0, n)), yd)
    flat = step.mapaccum("flat", n)(*args)
    nested = step.mapaccum("nested", n, {"base": 50})(*args)
    for a, b in zip(flat, nested):
        a, b = np.array(a), np.array(b)
        assert np.all(np.isfinite(a))
        scale = np.maximum(np.abs(a).max(axis=1, keepdims=True), 1.0)
        assert (np.abs(a - b) / scale).max() < 1e-13
    assert isinstance(flat[0], ca.DM)


@pytest.mark.parametrize("name", CASES)
def test_gamma_batch_kernel_of_a_manipulator_is_compiled_and_exact(name):
    """The map's and the compiled loop's checker's Γ path (:mod:`ioext_pin.gamma.batch`) on a
    manipulator's Γ: native code, sigma_min and sigma_max as NumPy's SVD of the problem's Γ
    (10 digits) at random envelope states."""
    from ioext_pin.gamma.batch import batch_kernel

    problem = load_manipulator_problem(name)
    kernel = batch_kernel(problem.Gamma_fn)
    assert kernel.compiled
    lo, hi = problem.default_envelope.bounds(problem)
    X = lo + (hi - lo) * np.random.default_rng(5).uniform(size=(40, problem.n))
    smin, smax = kernel.singular_values(X)
    s = np.linalg.svd(np.stack([problem.Gamma(x) for x in X]), compute_uv=False)
    assert np.allclose(smin, s[:, -1], rtol=1e-10, atol=0)
    assert np.allclose(smax, s[:, 0], rtol=1e-10, atol=0)
    fast, _ = kernel.sigma_min(X)
    assert np.allclose(fast, s[:, -1], rtol=1e-10, atol=0)


def test_cached_folds_are_the_built_folds():
    """The folds read back from the cache folder are the ones the loop builds (the same
    serialization); a damaged entry is rebuilt, not trusted."""
    from ioext_pin import codegen
    from ioext_pin.sim import manipulator_kernel as kernel
    from ioext_pin.sim.fold import CHUNK, TAIL

    problem = load_manipulator_problem("borinot_fa2_com")
    scenario = load_scenario("scenario1", ["platform=borinot_fa2_com", *QUIET])
    gains = scenario.gains.tracking(problem.output_names, problem.defined_relative_degree())
    step = arm_step_function(problem, gains, 1e-3, 1)
    built = (step.mapaccum(f"arm_fold{CHUNK}", CHUNK, {"base": TAIL}),
             step.mapaccum(f"arm_fold{TAIL}", TAIL))
    kernel.fold_functions(problem, gains, 1e-3, 1)                   # writes the entry
    cached = kernel.fold_functions(problem, gains, 1e-3, 1)
    assert [f.serialize() for f in cached] == [f.serialize() for f in built]
    name = f"arm_folds_{kernel._folds_key(problem, gains, 1e-3, 1)}.json"
    for garbage in (b"not json", b'["not a function", "x"]', b"[]"):
        codegen.write_cache_file(name, garbage)
        again = kernel.fold_functions(problem, gains, 1e-3, 1)
        assert [f.serialize() for f in again] == [f.serialize() for f in built]
    other = kernel._folds_key(problem, gains, 2e-3, 1)
    assert other != kernel._folds_key(problem, gains, 1e-3, 1)

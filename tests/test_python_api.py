"""The Python API for notebooks (``ioext_pin`` exports, docs/python-api.md): each item checked
against an independent computation where it is numeric."""

from __future__ import annotations

import builtins
import dataclasses
import xml.etree.ElementTree as ET
from unittest import mock

import numpy as np
import pinocchio as pin
import pytest
from _runs import synthetic_result

import ioext_pin
from ioext_pin.engine.tracking import characteristic_polynomial
from ioext_pin.errors import ConfigError, PlatformError
from ioext_pin.linear.hover import hover_closed_loop
from ioext_pin.linear.margins import channel_loop, closed_loop_system


@pytest.fixture(scope="module")
def problem():
    return ioext_pin.load_problem()


@pytest.fixture(scope="module")
def run():
    result = synthetic_result(duration=2.0, rate=50.0)
    names = ["snap_x", "snap_y", "snap_z", "yaw_acc", "d2f1", "d2f2"]
    rng = np.random.default_rng(0)
    return dataclasses.replace(result, u=rng.standard_normal(result.u.shape),
                               config=result.config | {"input_names": names})


# -- states by name ----------------------------------------------------------------------------

def test_state_puts_each_value_at_its_named_index(problem):
    hover = problem.hover_state()
    f3 = problem.state_names.index("f3")
    assert hover[f3] == pytest.approx(problem.platform.mass * problem.platform.gravity, rel=1e-15)
    assert np.count_nonzero(hover) == 1                 # every other state 0
    x = problem.state(phi=0.2, theta=-0.1, f3=30.0, df1=2)
    for name, value in {"phi": 0.2, "theta": -0.1, "f3": 30.0, "df1": 2.0}.items():
        assert x[problem.state_names.index(name)] == value
    changed = {problem.state_names[i] for i in np.flatnonzero(x != hover)}
    assert changed == {"phi", "theta", "f3", "df1"}
    assert problem.named(x)["phi"] == 0.2 and list(problem.named(x)) == list(problem.state_names)
    assert np.array_equal(problem.Gamma(x), problem.Gamma(np.where(
        np.arange(problem.n) == problem.state_names.index("phi"), 0.2, 0.0) + np.where(
        np.isin(problem.state_names, ["theta"]), -0.1, 0.0) + np.where(
        np.arange(problem.n) == f3, 30.0, 0.0) + np.where(
        np.isin(problem.state_names, ["df1"]), 2.0, 0.0)))


@pytest.mark.parametrize("values, words", [
    ({"phii": 0.1}, ["unknown state 'phii'", "did you mean 'phi'"]),
    ({"f3": float("nan")}, ["f3 must be finite"]),
    ({"phi": "0.1"}, ["phi must be a number"]),
])
def test_state_refuses_bad_names_and_values_in_one_line(problem, values, words):
    with pytest.raises(ConfigError) as err:
        problem.state(**values)
    assert "\n" not in str(err.value) and all(w in str(err.value) for w in words)


# -- the hover loop ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def hover_quad_io():
    return hover_closed_loop()


@pytest.mark.parametrize("controller, designed_states", [("quad-io", 15), ("quad", 11)])
def test_hover_loop_has_the_designed_poles_and_no_positions(controller, designed_states):
    loop, _ = hover_closed_loop(controller=controller)
    sys = ioext_pin.hover_loop(controller=controller)
    assert sys.nstates == 15 and not {"px", "py", "pz"} & set(sys.state_labels)
    # designed: the product of every output's error polynomial (the tracking gains themselves)
    designed = np.array([1.0])
    for g, li in zip(loop.gains.gains, loop.gains.integral):
        designed = np.polymul(designed, characteristic_polynomial(g, li))
    assert len(designed) - 1 == designed_states
    measured = np.poly(sys.A)
    if controller == "quad":          # the idle auxiliary actuators: 4 integrators at 0
        assert np.allclose(measured[designed_states + 1:], 0.0, atol=1e-9 * np.abs(
            measured).max())
        measured = measured[:designed_states + 1]
    assert np.allclose(measured, designed, rtol=1e-9, atol=0.0)
    assert "d_v1_vx" in sys.input_labels and "vz" in sys.output_labels


def test_removing_the_positions_leaves_the_frequency_response(hover_quad_io):
    loop, X0 = hover_quad_io
    full = closed_loop_system(loop, X0)
    reduced = ioext_pin.hover_loop()
    for w in (0.1, 1.0, 10.0):
        a, b = full(1j * w), reduced(1j * w)
        assert np.allclose(a, b, rtol=1e-9, atol=1e-9 * np.abs(a).max())


def test_margins_are_where_the_loop_loses_stability(hover_quad_io):
    loop, _ = hover_quad_io
    sys = ioext_pin.hover_loop()            # no positions: their integrators sit at 0
    margins = ioext_pin.hover_margins()
    problem = loop.problem
    assert [c.name for c in margins.channels] == list(
        problem.system.primary_input_names) + list(problem.input_names[problem.p1:])
    assert margins.passed and not margins.failures
    d2f3 = margins["d2f3"]
    assert d2f3 is margins["v1_vx"] and d2f3.gain_margin_db < 0
    b, c = channel_loop(sys, "v1_vx")
    k = 10 ** (d2f3.gain_margin_db / 20)          # the gain change the margin says destabilizes
    for scale, stable in ((k * 1.01, True), (k, None), (k * 0.99, False)):
        re = np.linalg.eigvals(sys.A - b @ c + scale * b @ c).real.max()
        if stable is None:
            assert abs(re) < 1e-6
        else:
            assert (re < 0) == stable
    wc = d2f3.gain_crossover_rad_s                  # |L(j wc)| = 1, phase -180 + pm
    L = complex((-c @ np.linalg.solve(1j * wc * np.eye(len(b)) - (sys.A - b @ c), b))[0, 0])
    assert abs(L) == pytest.approx(1.0, rel=1e-6)
    assert (np.degrees(np.angle(L)) + 180.0) % 360.0 == pytest.approx(d2f3.phase_margin_deg,
                                                                       rel=1e-6)
    strict = ioext_pin.hover_margins(min_phase_margin_deg=75.0)
    assert not strict.passed and any(f.startswith("d2f3 (v1_vx): phase margin")
                                     for f in strict.failures)
    with pytest.raises(KeyError, match="did you mean 'tau_x'"):
        margins["tau_xx"]
    text = repr(margins)
    assert "\n" not in text and "passed" in text
    assert "<table" in margins._repr_html_() and "d2f3" in margins._repr_html_()


# -- runs -------------------------------------------------------------------------------------

def test_run_inputs_are_named_and_time_response_holds_the_run(run):
    assert run.input_names == ("snap_x", "snap_y", "snap_z", "yaw_acc", "d2f1", "d2f2")
    old = dataclasses.replace(run, config={})
    assert old.input_names == tuple(f"u[{i}]" for i in range(6))
    response = run.to_timeresp()
    assert response.input_labels == list(run.input_names)
    assert response.state_labels == list(run.state_names)
    assert np.array_equal(response.inputs, run.u.T) and np.array_equal(response.states, run.x.T)
    assert np.array_equal(response.outputs[:6], run.y.T)
    assert np.array_equal(response.outputs[6:], run.yd.T)
    assert np.array_equal(response.time, run.t)


def test_the_simulator_records_the_input_names_and_run_files_keep_them(problem, tmp_path):
    run = ioext_pin.simulate(ioext_pin.load_scenario("scenario1").replace(duration=0.05))
    assert run.input_names == problem.input_names
    again = ioext_pin.SimResult.load(run.save(tmp_path / "run.npz"))
    assert again.input_names == problem.input_names
    assert again.to_timeresp().input_labels == list(problem.input_names)


def test_dataframe_with_pandas_and_one_line_without(run):
    pytest.importorskip("pandas")
    frame = run.to_dataframe()
    assert np.array_equal(frame.index.to_numpy(), run.t)
    assert np.array_equal(frame["d2f1"].to_numpy(), run.u[:, 4])
    assert np.array_equal(frame["vy_ref"].to_numpy(), run.yd[:, 1])
    assert np.array_equal(frame["x_phi"].to_numpy(), run.x[:, 6])
    real_import = builtins.__import__

    def no_pandas(name, *args, **kwargs):
        if name == "pandas":
            raise ImportError("No module named 'pandas'")
        return real_import(name, *args, **kwargs)
    with mock.patch("builtins.__import__", side_effect=no_pandas):
        with pytest.raises(ConfigError, match=r"pip install 'ioext-pin\[pandas\]'") as err:
            run.to_dataframe()
    assert "\n" not in str(err.value)


def test_configurations_put_the_vehicle_at_the_chosen_origin(run):
    platform = ioext_pin.load_platform(run.config["platform"])
    data = platform.model.createData()
    start = run.configurations()
    assert np.array_equal(run.configurations("world"), run.q)
    shifted = run.configurations((1.0, -2.0, 10.0))
    for k in (0, len(run.t) // 2, len(run.t) - 1):
        pin.forwardKinematics(platform.model, data, start[k])
        assert np.allclose(data.oMi[1].translation, run.x[k, :3] - run.x[0, :3], atol=1e-12)
        assert np.allclose(data.oMi[1].rotation, pin.rpy.rpyToMatrix(run.x[k, 6:9]), atol=1e-12)
        assert np.allclose(shifted[k, :3], run.x[k, :3] - [1.0, -2.0, 10.0], atol=1e-12)
    with pytest.raises(ConfigError, match="did you mean 'start'"):
        run.configurations("strat")


def test_plot_has_units_on_every_axis(run, tmp_path):
    fig = run.plot(tmp_path / "run.png")
    assert (tmp_path / "run.png").is_file()
    labels = [ax.get_ylabel() for ax in fig.axes] + [fig.axes[-1].get_xlabel()]
    assert all("[" in label and label.endswith("]") for label in labels), labels


# -- reprs ------------------------------------------------------------------------------------

def test_reprs_are_short_and_html_is_escaped(problem, run):
    platform = problem.platform
    report = ioext_pin.check(problem, samples=20, seed=0)
    for obj in (problem, platform, run, report):
        text = repr(obj)
        assert "\n" not in text and len(text) < 400 and "array(" not in text, text
        assert "<table" in obj._repr_html_()
    assert repr(run).startswith("SimResult(scenario2 / quad-io: status completed")
    hostile = dataclasses.replace(platform, name="<script>alert(1)</script>\x1b[2J")
    page = hostile._repr_html_()
    assert "<script>" not in page and "&lt;script&gt;" in page and "\x1b" not in page
    assert "\x1b" not in repr(hostile) and "\\x1b" in repr(hostile)   # terminal-safe


# -- Pinocchio geometry -------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["quad_io", "iris_io"])      # ours, and example-robot-data's
def test_geometry_models_hold_every_urdf_element(name):
    platform = ioext_pin.load_platform(name)
    root = ET.fromstring(platform.urdf_text) if platform.urdf_text else ET.parse(
        platform.urdf_path).getroot()
    for kind, model in (("visual", platform.visual_model),
                        ("collision", platform.collision_model)):
        assert isinstance(model, pin.GeometryModel)
        assert model.ngeoms == len(root.findall(f"link/{kind}")), kind
    meshes = [g.meshPath for g in platform.visual_model.geometryObjects
              if g.meshPath.endswith((".dae", ".stl", ".STL", ".DAE"))]
    assert meshes and all("example-robot-data" in m for m in meshes)
    robot = platform.robot_wrapper()
    q = pin.neutral(platform.model)
    q[:3] = (1.0, 2.0, 3.0)
    data, gdata = platform.model.createData(), platform.visual_model.createData()
    pin.forwardKinematics(platform.model, data, q)
    pin.updateGeometryPlacements(platform.model, data, platform.visual_model, gdata)
    for g, placed in zip(platform.visual_model.geometryObjects, gdata.oMg):
        assert np.allclose(placed.translation, (data.oMi[g.parentJoint] * g.placement).translation)
    assert robot.nq == platform.model.nq


# -- names ------------------------------------------------------------------------------------

@pytest.mark.parametrize("call, error, hint", [
    (lambda: ioext_pin.bundled_platform("hexa"), ConfigError, "did you mean 'hexa_io'"),
    (lambda: ioext_pin.load_platform("quad_i"), PlatformError, "did you mean 'quad_io'"),
    (lambda: ioext_pin.load_scenario("scenari2"), ConfigError, "did you mean 'scenario2'"),
    (lambda: ioext_pin.load_scenario("scenario2").replace(duraton=3.0), ConfigError,
     "did you mean 'duration'"),
    (lambda: ioext_pin.hover_loop(controller="quad_io"), ConfigError, "did you mean 'quad-io'"),
])
def test_typos_get_the_closest_name(call, error, hint, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(error) as err:
        call()
    assert hint in str(err.value) and "\n" not in str(err.value)


def test_public_api_is_exported_at_the_top():
    for name in ("load_problem", "load_platform", "check", "load_scenario", "simulate",
                 "SimResult", "hover_loop", "hover_margins", "Margins", "compute_map", "show"):
        assert name in ioext_pin.__all__ and getattr(ioext_pin, name) is not None

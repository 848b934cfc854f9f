"""Runs handed to the libraries users already work in: python-control and Pinocchio."""

from __future__ import annotations

from unittest import mock

import numpy as np
import pinocchio as pin
import pytest
from _runs import synthetic_result

from ioext_pin.platforms.model import load_platform


@pytest.fixture(scope="module")
def run():
    return synthetic_result(duration=2.0, rate=50.0)


@pytest.fixture(scope="module")
def platform(run):
    return load_platform(run.config["platform"])


def test_to_timeresp_names_everything(run):
    control = pytest.importorskip("control")
    response = run.to_timeresp()
    assert isinstance(response, control.TimeResponseData)
    assert response.output_labels == list(run.output_names) + [
        f"{n}_ref" for n in run.output_names]
    assert response.state_labels == list(run.state_names)
    assert response.input_labels == [f"u[{i}]" for i in range(run.u.shape[1])]
    i = run.output_names.index("vy")
    assert np.array_equal(response.outputs[i], run.y[:, i])
    assert np.array_equal(response.outputs[len(run.output_names) + i], run.yd[:, i])
    frame = response.to_pandas()
    assert np.allclose(frame["time"], run.t) and np.allclose(frame["theta"], run.y[:, 5])
    assert np.allclose(frame["psi"], run.x[:, run.state_names.index("psi")])
    from matplotlib.figure import Figure
    with mock.patch("matplotlib.pyplot.figure", side_effect=lambda *a, **k: Figure(*a, **k)):
        lines = response.plot()
    assert lines is not None


def test_q_and_v_in_pinocchio_free_flyer_convention(run, platform):
    model = platform.model
    data = model.createData()
    assert run.q.shape == (len(run.t), model.nq) and run.v.shape == (len(run.t), model.nv)
    for k in (0, len(run.t) // 3, len(run.t) - 1):
        pin.forwardKinematics(model, data, run.q[k], run.v[k])
        base = data.oMi[1]
        assert np.allclose(base.translation, run.x[k, 0:3], atol=1e-12)
        assert np.allclose(base.rotation, pin.rpy.rpyToMatrix(run.x[k, 6:9]), atol=1e-12)
        world = pin.getVelocity(model, data, 1, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        assert np.allclose(world.linear, run.x[k, 3:6], atol=1e-12)         # world velocity
        local = pin.getVelocity(model, data, 1, pin.ReferenceFrame.LOCAL)
        assert np.allclose(local.angular, run.x[k, 9:12], atol=1e-12)       # body rates
    assert np.allclose(np.linalg.norm(run.q[:, 3:], axis=1), 1.0)


def test_meshcat_visualizer_plays_a_run(run, platform):
    from pinocchio.visualize import MeshcatVisualizer

    visual = pin.buildGeomFromUrdf(platform.model, str(platform.urdf_path),
                                   pin.GeometryType.VISUAL,
                                   package_dirs=list(platform.package_dirs))
    vis = MeshcatVisualizer(platform.model, pin.GeometryModel(), visual)
    nodes: dict[str, mock.MagicMock] = {}
    viewer = mock.MagicMock()                    # no zmq server: record what would be sent
    viewer.__getitem__.side_effect = lambda key: nodes.setdefault(key, mock.MagicMock())
    vis.initViewer(viewer=viewer)
    vis.loadViewerModel()
    base = next(g for g in visual.geometryObjects if g.parentJoint == 1)
    node = nodes[f"{vis.viewerVisualGroupName}/{base.name}"]
    node.set_transform.reset_mock()
    frames = slice(None, None, 10)
    vis.play(run.q[frames], 0.0)
    sent = [c.args[0] for c in node.set_transform.call_args_list]
    assert len(sent) == len(run.t[frames])
    for T, x in zip(sent, run.x[frames]):
        expected = pin.SE3(pin.rpy.rpyToMatrix(x[6:9]), x[0:3]) * base.placement
        scale = np.diag([*base.meshScale, 1.0])       # Meshcat takes the mesh's scale in T
        assert np.allclose(T, expected.homogeneous @ scale, atol=1e-12)

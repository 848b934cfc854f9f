"""Identification of the internal controller: the parametric controller equals the engine's, the
estimator recovers hidden (m_c, J_c, K) under the paper's noise, rejects another controller class,
and runs end to end from a ULog file through the CLI."""

import json

import numpy as np
import pytest
from _flightlog import STUDY, record_of, synthetic_data

from ioext_pin.cli import main
from ioext_pin.engine.envelope import Envelope
from ioext_pin.flightlog.identify import IdentificationData, identify
from ioext_pin.flightlog.ulog_io import write_ulog
from ioext_pin.platforms.internal_file import read_model
from ioext_pin.platforms.internal_model import ParametricController
from ioext_pin.platforms.model import bundled_platform, load_platform
from ioext_pin.platforms.quadrotor import build_problem


@pytest.fixture(scope="module")
def platform():
    return load_platform()


def test_parametric_controller_is_the_engines(platform):
    """Against the engine's own controller built from a mismatched platform (independent path)."""
    other = platform.with_mismatch(0.13, np.diag([0.1, -0.2, 0.05]))
    problem = build_problem(other)
    pc = ParametricController.build(platform)
    rng = np.random.default_rng(0)
    X = Envelope.default().sample(problem, 20, 1)[:, :14]
    K = problem.internal_controller.gains_vector * rng.uniform(0.5, 2, 11)
    for x in X:
        refs = rng.normal(size=15)
        a = np.asarray(problem.internal_controller_fn(x, refs, K)).ravel()
        b = np.asarray(pc.fn(x, refs, K, pc.model_vector(other.mass, other.inertia))).ravel()
        assert np.allclose(a, b, rtol=1e-10, atol=1e-10 * np.abs(a).max())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_recovers_hidden_parameters_under_paper_noise(platform, seed):
    data, truth, _ = synthetic_data(platform, seed)
    est = identify(data, platform)
    rel = np.abs(est.values - truth) / np.abs(truth)
    assert rel[:4].max() < 0.02, rel[:4]          # m_c, Jxx, Jyy, Jzz within 2 %
    assert rel[4:].max() < 0.10, rel[4:]          # gains within 10 %
    assert est.fits, est.message
    assert np.all(np.isfinite(est.std)) and np.all(est.std > 0)
    # the standard errors are of the size of the actual errors (within a factor 20)
    assert np.all(np.abs(est.values - truth)[:4] < 20 * est.std[:4])


def test_other_platform_and_full_inertia():
    """A platform that is not the nominal one (tool at the tip: CoM offset, other inertia)."""
    tip = load_platform(bundled_platform("quad_io_tool_tip"))
    data, truth, (mass, inertia, gains) = synthetic_data(tip, 5, noise=False)
    est = identify(data, tip, inertia="full")
    assert np.allclose(est.mass, mass, rtol=1e-6)
    assert np.allclose(est.inertia, inertia, atol=1e-7 * np.abs(inertia).max())
    assert np.allclose(est.gains, gains, rtol=1e-5)
    assert min(q["r2"] for q in est.fit.values()) > 0.999999


def test_another_controller_class_does_not_fit(platform):
    data, _, _ = synthetic_data(platform, 3, samples=400, noise=False)
    X = data.x1                  # a cascaded PD attitude law instead of feedback linearisation
    tau = -0.4 * X[:, 6:9] - 0.08 * X[:, 9:12]
    other = IdentificationData(data.t, X, data.refs, np.column_stack([data.v1[:, 0], tau]))
    est = identify(other, platform)
    assert not est.fits and "does NOT fit" in est.message
    assert json.loads(json.dumps(est.to_dict(), allow_nan=False))["fits"] is False


@pytest.fixture
def foreign_backend():
    """A caller's non-Agg backend ("template"), restored afterwards; yields its name."""
    import matplotlib
    import matplotlib.pyplot as plt

    before = matplotlib.get_backend()
    matplotlib.use("template")
    figures = plt.get_fignums()
    yield matplotlib.get_backend()
    assert plt.get_fignums() == figures              # no figure left in pyplot's registry
    matplotlib.use(before)


def test_end_to_end_from_ulog_through_the_cli(tmp_path, platform, capsys, foreign_backend):
    import matplotlib

    data, truth, (mass, inertia, gains) = synthetic_data(platform, 4)
    path = write_ulog(record_of(data, platform), tmp_path / "ident.ulg", profile="sysid")
    assert main(["identify", str(path), "--json", "--out", str(tmp_path / "out")]) == 0
    result = json.loads(capsys.readouterr().out)
    values = np.array([p["value"] for p in result["parameters"].values()])
    rel = np.abs(values - truth) / np.abs(truth)
    assert rel[:4].max() < 0.02 and rel[4:].max() < 0.10, rel
    assert set(result["fit"]) == {"d2f3", "tau_x", "tau_y", "tau_z"}
    assert result["log"]["segment"]["duration"] > 10
    model = read_model(tmp_path / "out" / "internal_controller.toml")
    assert model.mass == pytest.approx(result["parameters"]["m_c"]["value"])
    assert model.gain_rows()[3] == pytest.approx([result["parameters"]["K_psi_0"]["value"],
                                                  result["parameters"]["K_psi_1"]["value"]])
    for name in ("fit.png", "fit.npz", "identify.json"):
        assert (tmp_path / "out" / name).stat().st_size > 0
    # the same file through `ioext log`
    with pytest.MonkeyPatch.context() as patch:             # without --out: a fresh folder
        patch.setenv("IOEXT_RUNS_DIR", str(tmp_path / "runs"))
        assert main(["log", str(path), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["gamma"]["inside_envelope_fraction"] == pytest.approx(1.0)
    assert summary["gamma"]["sigma_min"]["min"] > 0
    (log,) = (tmp_path / "runs").iterdir()
    assert log.name.startswith("log-ident-") and summary["out"] == str(log)
    assert (log / "flight.png").stat().st_size > 0
    assert matplotlib.get_backend() == foreign_backend == "template"   # the caller's, untouched


def test_model_file_rejects_bad_content(tmp_path):
    from ioext_pin.errors import ConfigError

    bad = tmp_path / "m.toml"
    bad.write_text('format = "ioext-internal-controller/1"\n[internal_controller]\nmass = -1\n'
                   'inertia = [[1,0,0],[0,1,0],[0,0,1]]\n[internal_controller.gains]\n'
                   'vx = [1,1,1]\nvy = [1,1,1]\nvz = [1,1,1]\npsi = [1,1]\n')
    with pytest.raises(ConfigError, match="mass must be > 0"):
        read_model(bad)


@pytest.mark.slow
def test_identification_flight_short_version(tmp_path):
    """analysis/identification_flight.py, one 20 s flight: the Quad alone flies the excitation
    with a hidden internal model, logged as ULog, read back, identified."""
    run = STUDY.study(1, 20.0, tmp_path)["runs"][0]
    assert run["full"]["model_rel_err_max"] < 1e-4 and run["full"]["gain_rel_err_max"] < 1e-4
    assert run["px4"]["fits"]
    assert run["px4"]["model_rel_err_max"] < 0.02 and run["px4"]["gain_rel_err_max"] < 0.10


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_diagonal_vehicle_keeps_the_diagonal_inertia(platform, seed):
    """The paper's noise, a diagonal hidden inertia: the criterion prefers the diagonal
    structure (the 3 products of inertia are not worth their parameters)."""
    from ioext_pin.flightlog.identify import BIC_MARGIN, compare_inertia, information_criterion

    data, _, _ = synthetic_data(platform, seed)
    est = identify(data, platform)
    checked, comparison = compare_inertia(data, platform, est)
    assert comparison.preferred == "diagonal" and checked.fits, comparison.line()
    assert comparison.bic["diagonal"] == pytest.approx(information_criterion(est), rel=1e-12)
    assert comparison.bic["diagonal"] < comparison.bic["full"] + BIC_MARGIN
    # BIC from its definition, independently: M ln(RSS / M) + P ln(M) on the residuals
    pc = ParametricController.build(platform)
    n_model = len(pc.model_names)
    model = np.asarray(pc.fn.map(len(data.t))(data.x1.T, data.refs.T, est.values[n_model:],
                                              est.values[:n_model])).T
    scaled = (model - data.v1) / data.v1.std(axis=0)
    m = scaled.size
    assert comparison.bic["diagonal"] == pytest.approx(
        m * np.log(np.sum(scaled ** 2) / m) + len(est.names) * np.log(m), rel=1e-9)


def test_products_of_inertia_reject_the_diagonal_structure(tmp_path, platform, capsys):
    """A vehicle whose inertia is not diagonal in the body axes (principal axes turned 0.2 rad,
    products ~6 % of the smallest moment): the diagonal fit keeps R^2 > 0.95 on every channel,
    yet the criterion prefers the full structure, so `ioext identify` (diagonal by default)
    says NO FIT and exits 1; `--inertia full` fits and recovers the products of inertia."""
    data, truth, (mass, inertia, gains) = synthetic_data(platform, 1, tilt_inertia=0.2)
    assert np.abs(inertia - np.diag(np.diag(inertia))).max() > 0.05 * np.diag(inertia).min()
    path = write_ulog(record_of(data, platform), tmp_path / "tilted.ulg", profile="sysid")
    assert main(["identify", str(path), "--json", "--out", str(tmp_path / "diag")]) == 1
    result = json.loads(capsys.readouterr().out)
    comparison = result["inertia_comparison"]
    assert min(q["r2"] for q in result["fit"].values()) > 0.95      # R^2 alone would accept
    assert comparison["preferred"] == "full" and result["fits"] is False
    assert comparison["bic"]["diagonal"] - comparison["bic"]["full"] > 100
    assert "--inertia full" in result["message"] and "BIC" in comparison["criterion"]
    products = comparison["products_of_inertia"]
    for (i, j), name in (((0, 1), "Jxy"), ((0, 2), "Jxz"), ((1, 2), "Jyz")):
        assert products[name]["value"] == pytest.approx(inertia[i, j], rel=0.1, abs=1e-4)
    assert main(["identify", str(path), "--inertia", "full", "--out", str(tmp_path / "full")]) == 0
    text = capsys.readouterr().out
    assert "inertia    full inertia fits (BIC full" in text and "\nfit        " in text

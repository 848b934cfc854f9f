"""Singularity maps: values, undefined/singular marking, closed-form check, files."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from ioext_pin.gamma import maps
from ioext_pin.errors import ConfigError
from ioext_pin.platforms.model import load_platform
from ioext_pin.platforms.quadrotor import build_problem


@pytest.fixture(scope="module")
def platform():
    return load_platform()


@pytest.fixture(scope="module")
def problem(platform):
    return build_problem(platform)


def test_map_values_match_the_engine_pointwise(problem, platform):
    result = maps.compute_map(problem, "phi", "theta", x_range=(-1.2, 1.2), y_range=(-1, 1),
                              res=41, metric="cond", fix={"f1": 2.0, "wz": 0.5},
                              platform=platform)
    assert result.gamma.shape == (41, 41)
    for j, i in ((0, 0), (7, 30), (40, 40)):
        x = result.base_state.copy()
        x[[6, 7]] = result.xs[i], result.ys[j]
        assert x[14] == 2.0 and x[11] == 0.5 and x[12] == pytest.approx(problem.weight)
        s = np.linalg.svd(problem.Gamma(x), compute_uv=False)
        assert result.gamma[j, i] == pytest.approx(s[0] / s[-1], rel=1e-10)
        sa = np.linalg.svd(problem.internal_A(x), compute_uv=False)
        assert result.internal_A[j, i] == pytest.approx(sa[0] / sa[-1], rel=1e-10)
    cf = result.closed_form
    assert cf["det_gamma"] == "1/(f3**2*cos(phi))"
    assert cf["grid_points_compared"] == 41 * 41 and cf["grid_max_rel_error"] < 1e-10


def test_undefined_points_are_exactly_the_closed_form_set(problem):
    """f3 = 0 lies on the grid: Gamma (needs A^-1) is undefined on that row only."""
    result = maps.compute_map(problem, "phi", "f3", x_range=(-1, 1), y_range=(-4, 4), res=41)
    nan_rows = np.flatnonzero(np.isnan(result.gamma).all(axis=1))
    assert list(nan_rows) == [20] and result.ys[20] == 0.0
    assert np.isfinite(np.delete(result.gamma, 20, axis=0)).all()
    assert np.isfinite(result.internal_A).all()          # A is finite, only singular, at f3 = 0
    assert result.A_singular[20].all() and not np.delete(result.A_singular, 20, axis=0).any()
    assert result.stats()["Gamma"]["undefined_fraction"] == pytest.approx(1 / 41)


def test_collinear_mounting_is_marked_singular(platform):
    first, second = platform.auxiliary_rotors
    collinear = platform.with_auxiliary_rotors((first, dataclasses.replace(second, axis=first.axis)))
    result = maps.compute_map(build_problem(collinear), "phi", "theta", res=16,
                              x_range=(-1, 1), y_range=(-1, 1))
    assert result.gamma_singular.all() and not result.A_singular.any()


def test_save_writes_png_npz_html(problem, platform, tmp_path):
    result = maps.compute_map(problem, "theta", "f3", res=24, metric="det", platform=platform,
                              command="ioext map --x theta --y f3")
    files = result.save(tmp_path)
    assert set(files) == {"png", "npz", "html", "closed_form"}
    assert files["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with np.load(files["npz"]) as data:
        assert data["gamma"].shape == (24, 24) and str(data["x_name"]) == "theta"
        np.testing.assert_allclose(data["gamma"], np.abs(data["gamma_det"]))
        assert json.loads(str(data["summary"]))["metric"] == "det"
    page = files["html"].read_text()
    assert "1/(f3**2*cos(phi))" in page and "ioext map --x theta --y f3" in page
    assert json.loads(files["closed_form"].read_text())["singular_set"] == "empty"


def test_log_scale_only_when_values_span_decades():
    from matplotlib.colors import LogNorm

    assert isinstance(maps._norm(np.array([1e-3, 1.0, np.nan])), LogNorm)
    assert not isinstance(maps._norm(np.array([1.0, 2.0])), LogNorm)


def test_bad_map_arguments(problem):
    with pytest.raises(ConfigError, match="unknown state 'roll'"):
        maps.compute_map(problem, "roll", "theta")
    with pytest.raises(ConfigError, match="differ"):
        maps.compute_map(problem, "phi", "phi")
    with pytest.raises(ConfigError, match="is swept"):
        maps.compute_map(problem, "phi", "theta", fix={"phi": 0.1})
    with pytest.raises(ConfigError, match="A:B"):
        maps.parse_range("1:x", "--range-x")
    with pytest.raises(ConfigError, match="A < B"):
        maps.parse_range("2:1", "--range-x")
    with pytest.raises(ConfigError, match="NAME=VALUE"):
        maps.parse_fixed(["f3"])
    assert maps.parse_fixed(["f3=3", "phi=-0.5"]) == {"f3": 3.0, "phi": -0.5}

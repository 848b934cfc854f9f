"""Singularity maps: values, undefined/singular marking, closed-form check, files."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from ioext_pin.gamma import maps, pages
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
    assert maps.map_statistics(result)["Gamma"]["undefined_fraction"] == pytest.approx(1 / 41)


def test_collinear_mounting_is_marked_singular(platform):
    first, second = platform.auxiliary_rotors
    collinear = platform.with_auxiliary_rotors((first, dataclasses.replace(second, axis=first.axis)))
    result = maps.compute_map(build_problem(collinear), "phi", "theta", res=16,
                              x_range=(-1, 1), y_range=(-1, 1))
    assert result.gamma_singular.all() and not result.A_singular.any()
    assert result.everywhere_singular


def test_structurally_singular_platform_is_reported_with_the_mounting_law(platform, tmp_path):
    """Both auxiliary rotors along +x: det Γ ≡ 0. The closed form says 'everywhere' (not
    'empty'), the reason names e3.(a1 x a2) = 0, and the grid check does not divide by zero."""
    first, second = platform.auxiliary_rotors
    collinear = platform.with_auxiliary_rotors((first, dataclasses.replace(second, axis=first.axis)))
    result = maps.compute_map(build_problem(collinear), "phi", "theta", res=12,
                              x_range=(-1, 1), y_range=(-1, 1), platform=collinear)
    cf = result.closed_form
    assert cf["det_gamma"] == "0" and cf["identically_singular"]
    assert cf["singular_set"].startswith("everywhere")
    assert cf["grid_max_rel_error"] is None and cf["grid_points_where_zero"] == 144
    assert cf["grid_max_abs_det_where_zero"] < 1e-12
    assert result.everywhere_singular and "e3.(a1 x a2) = 0" in result.singular_reason
    json.dumps(result.to_dict(), allow_nan=False)
    page = pages.map_html(result, pages.save_map(result, tmp_path))
    assert "singular everywhere" in page


def test_a_nonsingular_map_is_not_everywhere_singular(problem):
    result = maps.compute_map(problem, "phi", "theta", res=8)
    assert not result.everywhere_singular and result.singular_reason is None


def test_save_writes_png_npz_html(problem, platform, tmp_path):
    result = maps.compute_map(problem, "theta", "f3", res=24, metric="det", platform=platform,
                              command="ioext map --x theta --y f3")
    files = pages.save_map(result, tmp_path)
    assert set(files) == {"png", "npz", "html", "closed_form"}
    assert files["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with np.load(files["npz"]) as data:
        assert data["gamma"].shape == (24, 24) and str(data["x_name"]) == "theta"
        # det Γ = 1 / (f3² cos φ) at φ = 0 (hover), computed here from the grid coordinates
        f3 = data["ys"][:, None] * np.ones((1, 24))
        with np.errstate(divide="ignore"):
            expected = 1.0 / f3**2
        defined = np.isfinite(data["gamma"])
        np.testing.assert_allclose(data["gamma"][defined], expected[defined], rtol=1e-9)
        assert json.loads(str(data["summary"]))["metric"] == "det"
    page = files["html"].read_text()
    assert "1/(f3**2*cos(phi))" in page and "ioext map --x theta --y f3" in page
    assert json.loads(files["closed_form"].read_text())["singular_set"] == "empty"


def test_log_scale_only_when_values_span_decades_and_constant_when_flat():
    from matplotlib.colors import LogNorm

    assert isinstance(pages._norm(np.array([1e-3, 1.0, np.nan])), LogNorm)
    assert not isinstance(pages._norm(np.array([1.0, 2.0])), LogNorm)
    noise = 0.3 + 6e-17 * np.arange(9.0)           # flat to rounding: drawn as one value
    assert np.unique(pages._flat_values(noise)).size == 1
    assert np.unique(pages._flat_values(np.array([0.3, 0.31]))).size == 2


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

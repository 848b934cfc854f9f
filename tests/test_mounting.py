"""Mounting study: affine Γ(x, W) vs direct builds, Condition 2 failures, best mounting."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ioext_pin.errors import ConfigError
from ioext_pin.gamma import mounting, pages
from ioext_pin.platforms.model import load_platform
from ioext_pin.platforms.quadrotor import build_problem


@pytest.fixture(scope="module")
def platform():
    return load_platform()


@pytest.fixture(scope="module")
def study(platform):
    return mounting.mount_study(platform, "aux_y.azimuth", "aux_y.elevation", res=13,
                                samples=16, seed=2, x_range=(-180, 180), y_range=(-90, 90))


def test_mounted_gamma_equals_a_direct_build(platform):
    """Re-mounted rotor (tilt + offset): the interpolated Γ(x, W) equals the engine's own Γ."""
    fn = mounting.mounted_gamma_function(platform)
    params = {mounting.parse_parameter(platform, "aux_y.azimuth"): 30.0,
              mounting.parse_parameter(platform, "aux_y.elevation"): 25.0,
              mounting.parse_parameter(platform, "aux_x.dz"): 0.1}
    remounted = platform.with_auxiliary_rotors(mounting.mounted_rotors(platform, params))
    direct = build_problem(remounted)
    rng = np.random.default_rng(8)
    for _ in range(4):
        x = rng.uniform(-1, 1, 18)
        x[12] = rng.uniform(5, 40)
        got = np.array(fn(np.concatenate([x, remounted.auxiliary_wrench.ravel(order="F")])))
        np.testing.assert_allclose(got, direct.Gamma(x), rtol=1e-10, atol=1e-12)


def test_collinear_and_vertical_mountings_violate_condition_2(study):
    named = study.named
    assert named["both along the axis of aux_x (collinear)"]["fails"]
    assert named["aux_y along body z"]["fails"]
    assert not named["perpendicular in the x-y plane"]["fails"]
    assert not study.nominal["fails"]
    # the failure set on the grid is the closed form's: e3.(a1 x a2) = cos(el) sin(az) = 0
    expected = np.isclose(np.cos(np.radians(study.ys))[:, None]
                          * np.sin(np.radians(study.xs))[None, :], 0.0, atol=1e-12)
    np.testing.assert_array_equal(study.fails, expected)
    np.testing.assert_allclose(study.axis_det, np.cos(np.radians(study.ys))[:, None]
                               * np.sin(np.radians(study.xs))[None, :], atol=1e-12)


def test_best_mounting_is_well_conditioned_and_verified(study):
    best = study.best
    assert not best["fails"] and abs(best["axis_det"]) > 0.9
    grid_best = np.nanmax(np.where(study.fails, np.nan, study.worst_sigma_min))
    if study.best_note:   # issue 22: never a mounting the worst-case search rates below nominal
        assert best["params"] == study.nominal["params"]
    else:                 # the optimiser starts from the grid's best cell and keeps improvements
        assert best["worst_sigma_min"] >= grid_best * (1 - 1e-12)
        assert best["worst_case"]["value"] >= study.nominal["worst_case"]["value"]
    # the search's numpy SVD against the kernel's certified sigma_min of the sampled states: the
    # same value where the search keeps a sample, to the kernel's stated 5e-13 relative
    assert best["worst_case"]["value"] <= best["worst_sigma_min"] * (1 + 1e-12)
    assert study.nominal["worst_case"]["improves_on_sampling"]


def test_position_offsets_do_not_change_gamma_and_are_reported_as_no_effect(platform):
    result = mounting.mount_study(platform, "aux_y.dx", "aux_y.dz", res=5, samples=8, seed=0,
                                  worst_case=False)
    for grid in (result.hover_sigma_min, result.worst_sigma_min):
        np.testing.assert_allclose(grid, grid[0, 0], rtol=1e-9)
    # metres scaled to the airframe: the farthest rotor (aux_x, aux_y) is 0.25 m from the CoM
    assert (result.xs[0], result.xs[-1]) == (-0.25, 0.25)
    assert (result.ys[0], result.ys[-1]) == (-0.25, 0.25)
    assert result.flat and result.best is None
    assert result.to_dict()["effect"].startswith("none")


def test_platform_study_ranges_apply_only_to_their_own_parameters(platform):
    """quad_io.toml's [mount_study] ranges are degrees for aux_y.azimuth/elevation: they must
    not become metres for offsets."""
    assert mounting.default_study_axes(platform) == ("aux_y.azimuth", "aux_y.elevation",
                                                     (-180.0, 180.0), (-90.0, 90.0))
    assert mounting.default_study_axes(platform, "aux_y.dx", "aux_y.dz") == (
        "aux_y.dx", "aux_y.dz", None, None)


def test_mounted_gamma_with_three_rotors(tmp_path):
    """The wrench is a model parameter for any k: a direct build agrees with the mounted one."""
    from _platform_files import bundled_text, rotor_table

    text = bundled_text() + rotor_table("auxiliary", "extra", parent="base_link",
                                        xyz=(0, 0.1, 0.05), axis=(1, 1, 1), limits=(-3, 3)) + """
[outputs]
auxiliary = ["phi", "theta"]
"""
    (tmp_path / "p.toml").write_text(text)
    plat = load_platform(tmp_path / "p.toml")
    fn = mounting.mounted_gamma_function(plat)
    direct = build_problem(plat)
    x = direct.default_envelope.sample(direct, 3, seed=1)
    for xs in x:
        got = np.array(fn(np.concatenate([xs, plat.auxiliary_wrench.ravel(order="F")])))
        np.testing.assert_allclose(got, direct.Gamma(xs), rtol=1e-10, atol=1e-12)


def test_study_files(study, tmp_path):
    files = pages.save_mount(study, tmp_path)
    assert files["png"].read_bytes()[:4] == b"\x89PNG"
    data = json.loads(files["json"].read_text())
    assert data["seed"] == 2 and data["samples"] == 16 and "best" in data
    with np.load(files["npz"]) as npz:
        assert npz["fails"].shape == (13, 13)
    assert "Condition 2" in files["html"].read_text()


def test_bad_mount_parameters(platform):
    with pytest.raises(ConfigError, match="ROTOR.PARAM"):
        mounting.parse_parameter(platform, "aux_z.azimuth")
    with pytest.raises(ConfigError, match="ROTOR.PARAM"):
        mounting.parse_parameter(platform, "aux_y.roll")
    with pytest.raises(ConfigError, match="differ"):
        mounting.mount_study(platform, "aux_y.dx", "aux_y.dx")


def test_vectorised_wrenches_equal_the_remounted_rotors(platform):
    """The study's vectorised wrench (every mounting at once) against Rotor.wrench_per_thrust of
    each re-mounted rotor (the slow reference), for angles and offsets of both rotors."""
    names = ("aux_y.azimuth", "aux_y.elevation", "aux_x.dz", "aux_x.azimuth")
    params = [mounting.parse_parameter(platform, n) for n in names]
    rng = np.random.default_rng(4)
    values = [rng.uniform(-170, 170, 7), rng.uniform(-80, 80, 7), rng.uniform(-0.2, 0.2, 7),
              rng.uniform(-170, 170, 7)]
    got = mounting._wrench(platform, dict(zip(params, values)))
    assert got.shape == (7, 12)
    for m in range(7):
        rotors = mounting.mounted_rotors(platform, {p: v[m] for p, v in zip(params, values)})
        ref = np.concatenate([r.wrench_per_thrust(platform.com) for r in rotors])
        np.testing.assert_allclose(got[m], ref, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(mounting._wrench(platform, {}),
                               platform.auxiliary_wrench.ravel(order="F"), atol=1e-14)

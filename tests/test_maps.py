"""Singularity maps: values, undefined/singular marking, closed-form check, files."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from ioext_pin.errors import ConfigError
from ioext_pin.gamma import maps, mounting, pages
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
    collinear = platform.with_auxiliary_rotors(
        (first, dataclasses.replace(second, axis=first.axis)))
    result = maps.compute_map(build_problem(collinear), "phi", "theta", res=16,
                              x_range=(-1, 1), y_range=(-1, 1))
    assert result.gamma_singular.all() and not result.A_singular.any()
    assert result.everywhere_singular


def test_structurally_singular_platform_is_reported_with_the_mounting_law(platform, tmp_path):
    """Both auxiliary rotors along +x: det Γ ≡ 0. The closed form says 'everywhere' (not
    'empty'), the reason names e3.(a1 x a2) = 0, and the grid check does not divide by zero."""
    first, second = platform.auxiliary_rotors
    collinear = platform.with_auxiliary_rotors(
        (first, dataclasses.replace(second, axis=first.axis)))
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
    from ioext_pin.gamma.raster import Scale

    assert Scale.for_values(np.array([1e-3, 1.0, np.nan]), flat=False).kind == "log"
    assert Scale.for_values(np.array([1.0, 2.0]), flat=False).kind == "linear"
    noise = 0.3 + 6e-17 * np.arange(9.0)           # flat to rounding: drawn as one colour
    flat = Scale.for_values(noise, flat=mounting.is_flat(noise))
    assert flat.kind == "flat" and np.unique(flat.fraction(noise)).size == 1
    assert not mounting.is_flat(np.array([0.3, 0.31]))
    ticks = Scale("log", 2e-3, 0.5).ticks()
    assert [label for _, label in ticks][:3] == ["0.002", "0.005", "0.01"]


def test_pixels_keep_the_worst_value_and_thin_sets():
    """Reduction to pixels keeps minima, single singular/undefined points and zero sets."""
    from ioext_pin.gamma.raster import nice_ticks, reduce_grid

    values = np.ones((1000, 1000))
    values[517, 3] = -2.0
    values[10, 999] = np.nan
    out = reduce_grid(values, 400, 400, "min")
    assert out.shape == (400, 400) and np.nanmin(out) == -2.0
    assert np.isnan(out).sum() == 1 and np.isnan(out[4, 399])
    mask = np.zeros((1000, 1000), bool)
    mask[:, 500] = True                            # a one-point-wide line
    assert reduce_grid(mask, 400, 400, "any")[:, 200].all()
    small = reduce_grid(np.arange(6.0).reshape(2, 3), 4, 6, "max")   # upsampling: nearest
    np.testing.assert_array_equal(small[::2, ::2], np.arange(6.0).reshape(2, 3))
    assert nice_ticks(-np.pi, np.pi) == [-2.0, 0.0, 2.0]
    assert nice_ticks(0.0, 1.0) == [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]


def test_picture_colours_singular_red_and_undefined_grey(problem, tmp_path):
    """The PNG itself: the collinear platform's Γ panel is red where defined, grey at cos θ = 0."""
    from PIL import Image

    from ioext_pin.gamma import raster

    xs, ys = np.linspace(-1, 1, 50), np.linspace(-1, 1, 40)
    values = np.full((40, 50), 0.5)
    values[:, 10] = np.nan
    singular = np.zeros((40, 50), bool)
    singular[30:, :] = True
    panel = raster.Panel(xs=xs, ys=ys, values=values, singular=singular, title="t",
                         xlabel="x", ylabel="y", bar_label="b",
                         scale=raster.Scale.for_values(values, False))
    raster.render([panel], tmp_path / "p.png", "title", [("singular", "singular")])
    image = np.asarray(Image.open(tmp_path / "p.png").convert("RGB"))
    left, top = 10 + raster._LEFT, raster._TOP + 22
    heat = image[top:top + raster.PIXELS, left:left + raster.PIXELS]
    assert (heat[5, 200] == [255, 0, 0]).all()                     # top rows: y >= 0.5, singular
    assert (heat[300, 10 * raster.PIXELS // 50 + 1] == [153, 153, 153]).all()   # undefined column
    assert not (heat[300, 300] == [255, 0, 0]).all()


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


def test_default_range_without_an_envelope_is_one_clear_error(problem):
    # a problem without a default envelope (e.g. a user's IOExtProblem) used to raise
    # AttributeError on None; angles need no envelope
    assert maps.default_range(problem, "phi", None) == (-np.pi, np.pi)
    with pytest.raises(ConfigError, match="no envelope to take the range of f1 from"):
        maps.default_range(problem, "f1", None)


@pytest.mark.parametrize("kind", ["rounding", "exact", "nearly"])
def test_a_constant_map_is_drawn_constant_and_says_so(problem, tmp_path, kind):
    """The internal A's σ_min at hover thrust is 4/9 to rounding (spread ~4e-16): one colour and
    "constant: ..." in the title, on the panel, in the statistics and on the page; the same
    field exactly constant likewise; a field with a relative spread of 1e-6 is NOT called
    constant and gets a colour bar whose labels tell its ends apart."""
    from PIL import Image

    from ioext_pin.gamma import raster

    result = maps.compute_map(problem, "phi", "theta", x_range=(-1, 1), y_range=(-1, 1), res=30)
    a = result.internal_A
    assert a.max() - a.min() < 1e-14 and a.max() == pytest.approx(4 / 9, rel=1e-12)
    if kind == "exact":
        result = dataclasses.replace(result, internal_A=np.full_like(a, 4 / 9))
    elif kind == "nearly":
        ramp = np.linspace(0.0, 1.0, a.size).reshape(a.shape)
        result = dataclasses.replace(result, internal_A=a * (1 + 1e-6 * ramp))
    stats = maps.map_statistics(result)["A"]
    gamma_panel, a_panel = pages.map_panels(result)
    assert gamma_panel.note == "" and not maps.map_statistics(result)["Gamma"]["constant"]
    files = pages.save_map(result, tmp_path)
    image = np.asarray(Image.open(files["png"]).convert("RGB"))
    left = 10 + raster._LEFT + (raster._LEFT + raster.PIXELS + raster._RIGHT)
    top = raster._TOP + 22
    heat = image[top + 60:top + raster.PIXELS, left:left + raster.PIXELS]   # below the note
    colours = np.unique(heat.reshape(-1, 3), axis=0)
    summary = json.loads(str(np.load(files["npz"])["summary"]))["stats"]["A"]
    if kind == "nearly":
        assert not stats["constant"] and stats["constant_reading"] is None
        assert a_panel.scale.kind == "linear" and "constant" not in a_panel.title
        assert len(colours) > 20                                       # a ramp, drawn as one
        labels = [label for _, label in a_panel.scale.ticks()]
        assert len(labels) >= 3 and len(set(labels)) == len(labels)
        assert stats["relative_spread"] == pytest.approx(1e-6, rel=1e-3)
        return
    spread = "0" if kind == "exact" else f"{a.max() - a.min():.1g}"
    reading = f"constant: sigma_min = 0.444 over the whole map (spread {spread})"
    assert stats["constant"] and stats["constant_reading"] == reading
    assert summary["constant_reading"] == reading
    assert a_panel.scale.kind == "flat" and a_panel.title.endswith(": constant")
    assert a_panel.note == reading.replace("sigma_min", "σ_min")
    assert len(colours) == 1                                           # one colour
    assert reading in files["html"].read_text()

"""``ioext map``: exit codes, files written, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from ioext_pin.cli import main


def test_state_map_writes_outputs(tmp_path, capsys):
    code = main(["map", "--x", "phi", "--y", "theta", "--res", "30", "--metric", "cond",
                 "--fix", "f3=15", "--out", str(tmp_path), "--no-worst-case"])
    assert code == 0
    out = capsys.readouterr().out
    assert "det Gamma = 1/(f3**2*cos(phi))" in out
    for name in ("gamma_phi_theta.png", "gamma_phi_theta.npz", "gamma_phi_theta.html",
                 "closed_form.json"):
        assert (tmp_path / name).is_file()
    with np.load(tmp_path / "gamma_phi_theta.npz") as data:
        assert data["gamma"].shape == (30, 30) and data["base_state"][12] == 15.0
    assert "--fix f3=15" in (tmp_path / "gamma_phi_theta.html").read_text()


def test_regenerate_line_reproduces_every_option(tmp_path):
    """The HTML's command line parses back to the same options (it used to drop --aux,
    --no-worst-case and --seed)."""
    import html
    import shlex

    from ioext_pin.cli import build_parser

    argv = ["map", "--x", "phi", "--y", "theta", "--res", "6", "--range-x=-1:1",
            "--aux", "single_integrator", "--no-worst-case", "--seed", "7", "--fix", "f3=12",
            "--out", str(tmp_path)]
    assert main(argv) in (0, 1)  # the counterexample's Γ may be singular everywhere
    page = (tmp_path / "gamma_phi_theta.html").read_text()
    line = html.unescape(page.split("Regenerate: <code>")[1].split("</code>")[0])
    assert line.startswith("ioext map ")
    parser = build_parser()
    again, original = parser.parse_args(shlex.split(line)[1:]), parser.parse_args(argv)
    assert {k: v for k, v in vars(again).items() if k != "_run"} == \
        {k: v for k, v in vars(original).items() if k != "_run"}


def test_structurally_singular_platform_exits_1(tmp_path, capsys):
    from ioext_pin.platforms.model import URDF_DIR

    text = (URDF_DIR / "quad_io.toml").read_text().replace(
        'urdf = "quad_io.urdf"', f'urdf = "{URDF_DIR / "quad_io.urdf"}"').replace(
        'frame = "aux_y"', 'frame = "aux_y"\naxis = [1.0, 0.0, 0.0]')
    # aux_y's frame x axis is body +x: both rotors along +x
    (tmp_path / "p.toml").write_text(text)
    code = main(["map", str(tmp_path / "p.toml"), "--x", "phi", "--y", "theta", "--res", "10",
                 "--out", str(tmp_path / "out")])
    out = capsys.readouterr().out
    assert code == 1
    assert "Gamma is singular everywhere on the map" in out and "e3.(a1 x a2) = 0" in out
    assert "e+2" not in out  # no 3e+283 relative differences


def test_mount_offsets_report_no_effect(tmp_path, capsys):
    assert main(["map", "--mount", "--x", "aux_y.dx", "--y", "aux_y.dz", "--res", "5",
                 "--samples", "4", "--no-worst-case", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "no effect" in out and "best mounting {" not in out
    data = json.loads((tmp_path / "mount.json").read_text())
    assert data["range_x"] == [-0.25, 0.25] and data["best"] is None


def test_worst_case_is_written_with_its_seed(tmp_path, capsys):
    assert main(["map", "--x", "psi", "--y", "f3", "--res", "8", "--seed", "5",
                 "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "worst_case.json").read_text())
    assert data["seed"] == 5 and data["improves_on_sampling"]
    assert "worst case over the envelope" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["--x", "roll", "--y", "theta"], "--x: unknown state 'roll'"),
    (["--x", "phi", "--y", "theta", "--range-x", "2:1"], "--range-x"),
    (["--x", "phi", "--y", "theta", "--range-y", "a:b"], "--range-y"),
    (["--x", "phi"], "--x and --y are required"),
    (["--x", "phi", "--y", "theta", "--fix", "nope=1"], "--fix: unknown state 'nope'"),
    (["--x", "phi", "--y", "theta", "--res", "1"], "--res"),
    (["--mount", "--x", "aux_q.azimuth"], "unknown mount parameter"),
])
def test_bad_input_exits_2_with_one_line(argv, message, tmp_path, capsys):
    assert main(["map", *argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ioext: error: ") and message in err and err.count("\n") == 1


def test_missing_platform_file_exits_2(tmp_path, capsys):
    assert main(["map", str(tmp_path / "none.toml"), "--x", "phi", "--y", "theta"]) == 2
    assert "ioext: error:" in capsys.readouterr().err


def test_mount_mode_via_subprocess(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "ioext_pin", "map", "--mount", "--res", "9",
                           "--samples", "8", "--no-worst-case", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "collinear): Condition 2 FAILS" in proc.stdout
    assert "best mounting" in proc.stdout
    for name in ("mount.png", "mount.npz", "mount.json", "mount.html"):
        assert (tmp_path / name).is_file()


def test_wide_and_tall_gamma_maps(tmp_path, capsys):
    """Three rotors for (phi, theta): a wide Γ maps (sigma_min, no det). One rotor for
    (phi, theta): a tall Γ is reported in one line, exit 1."""
    from _platform_files import bundled_text, rotor_table

    wide = bundled_text() + rotor_table("auxiliary", "extra", parent="base_link",
                                        xyz=(0, 0, 0.1), axis=(1, 1, 1), limits=(-3, 3)) + \
        '\n[outputs]\nauxiliary = ["phi", "theta"]\n'
    (tmp_path / "wide.toml").write_text(wide)
    assert main(["map", str(tmp_path / "wide.toml"), "--x", "phi", "--y", "theta", "--res", "8",
                 "--no-worst-case", "--out", str(tmp_path / "w")]) == 0
    with np.load(tmp_path / "w" / "gamma_phi_theta.npz") as data:
        assert np.isfinite(data["gamma"]).all() and (data["gamma"] > 0).all()
        assert np.isnan(data["gamma_det"]).all()
    assert main(["map", str(tmp_path / "wide.toml"), "--x", "phi", "--y", "theta",
                 "--metric", "det", "--out", str(tmp_path / "w")]) == 2
    capsys.readouterr()
    tall = bundled_text("quad_io_single").replace('auxiliary = ["theta"]',
                                                  'auxiliary = ["phi", "theta"]')
    (tmp_path / "tall.toml").write_text(tall)
    assert main(["map", str(tmp_path / "tall.toml"), "--x", "phi", "--y", "theta",
                 "--out", str(tmp_path / "t")]) == 1
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and "Gamma is 6x5" in out[0]


def test_a_warm_map_imports_neither_sympy_nor_matplotlib(tmp_path):
    """Imports on demand: with the closed form cached, a state map needs neither."""
    import subprocess
    import sys

    code = ("import sys; from ioext_pin.cli import main\n"
            "try:\n    main(['map', '--x', 'phi', '--y', 'theta', '--res', '20', "
            f"'--no-worst-case', '--out', {str(tmp_path)!r}])\n"
            "except SystemExit:\n    pass\n"
            "print(sorted(m for m in ('sympy', 'matplotlib') if m in sys.modules))")
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)   # warm up
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"
    assert (tmp_path / "gamma_phi_theta.png").stat().st_size > 10_000


def _strict(text: str):
    def refuse(name):
        raise ValueError(f"non-strict JSON constant {name}")
    return json.loads(text, parse_constant=refuse)


def test_json_is_one_strict_object_that_matches_the_npz(tmp_path, capsys):
    import hashlib

    from _platforms import tilted_platform

    platform = tilted_platform(tmp_path)                # a platform that is not ours
    out = tmp_path / "out"
    assert main(["map", str(platform), "--x", "phi", "--y", "f3", "--res", "12", "--json",
                 "--seed", "3", "--out", str(out)]) == 0
    data = _strict(capsys.readouterr().out)             # stdout is the object and nothing else
    assert data["kind"] == "state_map" and data["resolution"] == [12, 12]
    assert data["platform"]["file"] == str(platform)
    assert data["platform"]["sha256"] == hashlib.sha256(platform.read_bytes()).hexdigest()
    assert set(data["files"]) == {"png", "npz", "html", "closed_form", "worst_case"}
    assert all((out / name).is_file() for name in data["files"].values())
    assert data["worst_case"]["seed"] == 3
    assert data["closed_form"]["grid_max_rel_error"] < 1e-9
    with np.load(out / data["files"]["npz"]) as npz:
        summary = _strict(str(npz["summary"]))
        for key in ("x", "y", "metric", "range_x", "range_y", "resolution", "fixed", "stats"):
            assert data[key] == summary[key], key
        for label, key in (("Gamma", "gamma"), ("A", "internal_A")):
            grid = npz[key][np.isfinite(npz[key])]
            stats = data["stats"][label]
            assert stats["min"] == grid.min() and stats["max"] == grid.max()
            assert stats["median"] == np.median(grid)
            j, i = np.unravel_index(np.nanargmin(npz[key]), npz[key].shape)
            assert stats["min_at"] == {"phi": npz["xs"][i], "f3": npz["ys"][j]}
        assert data["stats"]["Gamma"]["singular_fraction"] == npz["gamma_singular"].mean()


def test_mount_json_and_a_singular_map_json(tmp_path, capsys):
    assert main(["map", "--mount", "--x", "aux_y.dx", "--y", "aux_y.dz", "--res", "5",
                 "--samples", "4", "--no-worst-case", "--json", "--out", str(tmp_path / "m")]) == 0
    data = _strict(capsys.readouterr().out)
    assert data["kind"] == "mount_study" and data["best"] is None
    assert data["files"]["json"] == "mount.json"
    assert _strict((tmp_path / "m" / "mount.json").read_text())["resolution"] == data["resolution"]
    from ioext_pin.platforms.model import URDF_DIR

    text = (URDF_DIR / "quad_io.toml").read_text().replace(
        'urdf = "quad_io.urdf"', f'urdf = "{URDF_DIR / "quad_io.urdf"}"').replace(
        'frame = "aux_y"', 'frame = "aux_y"\naxis = [1.0, 0.0, 0.0]')
    (tmp_path / "p.toml").write_text(text)
    assert main(["map", str(tmp_path / "p.toml"), "--x", "phi", "--y", "theta", "--res", "6",
                 "--json", "--out", str(tmp_path / "s")]) == 1
    data = _strict(capsys.readouterr().out)
    assert data["everywhere_singular"] and "e3.(a1 x a2) = 0" in data["singular_reason"]

"""``ioext verify``: report keys, files, exit codes; and the analysis script's short run."""

from __future__ import annotations

import copy
import json
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ioext_pin.cli import main
from ioext_pin.linear.plots import FIGURES
from ioext_pin.platforms.model import bundled_platform

ROOT = Path(__file__).resolve().parents[1]


def _no_global_backend_switch(*args, **kwargs):
    raise AssertionError("figures must not call matplotlib.use (the caller's backend)")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """``ioext verify --json --quick`` on the bundled Quad-IO: its folder, its exit code and what
    :func:`~ioext_pin.linear.verification.verify` was called with and returned (copied before
    the command adds to it; the analysis script's test re-uses it)."""
    import matplotlib

    from ioext_pin.linear import verification

    original, calls = verification.verify, []

    def recorded(*args, **kwargs):
        result = original(*args, **kwargs)
        calls.append((args, {k: v for k, v in kwargs.items() if k != "progress"},
                      copy.deepcopy(result)))
        return result

    base = tmp_path_factory.mktemp("runs")
    with pytest.MonkeyPatch.context() as patch:              # without --out: a fresh folder
        patch.setattr(matplotlib, "use", _no_global_backend_switch)
        patch.setattr(verification, "verify", recorded)
        patch.setenv("IOEXT_RUNS_DIR", str(base))
        code = main(["verify", "--json", "--quick"])
    (out,) = base.iterdir()
    assert out.name.startswith("verify-quad_io-")
    return out, code, calls


@pytest.fixture(scope="module")
def verified(quick_run):
    return quick_run[:2]


def test_root_plots_do_not_zoom_into_numerical_splitting():
    from ioext_pin.linear.plots import imaginary_half_span

    split = np.array([-2.0 + 1e-5j, -2.0 - 1e-5j, -12.4 + 0j])   # a repeated pole at -2
    assert imaginary_half_span(split) == pytest.approx(1.24)       # 10 % of |Re|, not 1e-5
    spread = np.array([-1.5 + 2.1j, -1.5 - 2.1j])
    assert imaginary_half_span(spread) == pytest.approx(1.15 * 2.1)
    assert imaginary_half_span(np.array([], dtype=complex)) == 1.0


@pytest.mark.xdist_group("verify-quick")   # one quick_run fixture
def test_json_report_and_files(verified, capsys):
    out, code = verified
    assert code == 0
    report = json.loads((out / "verify.json").read_text())
    for key in ("designed_poles", "linearization_poles", "match_error", "unobservable_modes",
                "robustness", "zeros"):
        assert key in report
    assert all(len(p) == 2 for p in report["designed_poles"] + report["linearization_poles"])
    assert len(report["linearization_poles"]) == 18 and len(report["designed_poles"]) == 15
    assert report["match_error"] < 1e-6 and report["crosscheck_error"] < 1e-5
    assert "mass_mismatch_boundary" in report["robustness"]
    assert set(report["zeros"]) == {"quad", "quad-io"}
    assert [set(m["states"]) for m in report["unobservable_modes"]] == [{"px", "py", "pz"}]
    for name in list(FIGURES) + ["verify.npz"]:
        assert (out / name).stat().st_size > 0
    assert set(report["files"]) == set(FIGURES) | {"verify.json", "verify.npz"}


@pytest.mark.slow
def test_mismatched_true_plant_fails_the_pole_match(tmp_path, capsys):
    # the lumped tool adds 50 g the controllers (the bundled model) do not know about: poles
    # move, exit 1, and the verdict says what failed
    code = main(["verify", "--plant", str(bundled_platform("quad_io_tool")), "--quick",
                 "--out", str(tmp_path)])
    text = capsys.readouterr().out
    assert code == 1
    verdict = text.strip().splitlines()[-2]
    assert verdict.startswith("verdict: FAILED: loop quad-io: designed poles not matched (error ")
    assert "<=" not in verdict
    report = json.loads((tmp_path / "verify.json").read_text())
    assert report["match_error"] > 1e-6 and report["reasons"]
    assert report["plant"].endswith("quad_io_tool.toml")
    assert report["platform"].endswith("quad_io.toml")


def test_bad_platform_is_a_one_line_error(tmp_path):
    out = tmp_path / "never"
    for args in (["no/such/file.toml"], ["--plant", "no/such/plant.toml"]):
        proc = subprocess.run([sys.executable, "-m", "ioext_pin", "verify", *args,
                               "--out", str(out)], capture_output=True, text=True, cwd=ROOT)
        assert proc.returncode == 2
        assert proc.stderr.strip().splitlines()[-1].startswith("ioext: error: ")
        assert "file not found" in proc.stderr
        assert not out.exists()                       # no folder on bad input


@pytest.mark.slow
def test_users_platform_matches_the_designed_poles(tmp_path, capsys):
    """A platform that is not ours (tilted, offset auxiliary rotors) as model and plant: the
    linearizations come from its own model and match the designed poles, but its thrust channel
    has a negative gain margin at the plant input (a 10 % gain drop destabilizes, confirmed by
    the eigenvalues of the loop with that channel's gain scaled): FAILED, exit 1."""
    from _platforms import tilted_platform

    from ioext_pin.linear.loop import ClosedLoop, hover_reference
    from ioext_pin.linear.margins import channel_loop, closed_loop_system
    from ioext_pin.sim.scenario import load_scenario

    path = tilted_platform(tmp_path)
    code = main(["verify", str(path), "--quick", "--json", "--out", str(tmp_path / "v")])
    report = json.loads(capsys.readouterr().out)
    assert code == 1 and not report["passed"] and report["stable"]
    assert report["match_error"] < 1e-6 and report["platform"] == str(path)
    assert report["reasons"] and all("plant-input v1_vz" in r for r in report["reasons"])
    vz = report["loops"]["quad-io"]["plant_input_margins"]["channels"]["v1_vz"]
    assert -3.0 < vz["gain_margin_db"] < 0.0 and vz["phase_margin_deg"] < 0.0
    # independent reading of the sign: scale the channel's gain by k and look at the poles
    scenario = load_scenario("scenario1", [f"platform={path}"])
    loop = ClosedLoop("quad-io", scenario.replace(reference=hover_reference()))
    sys_ = closed_loop_system(loop, loop.hover_state())
    b, c = channel_loop(sys_, "v1_vz")
    def max_re(k: float) -> float:        # the exact integrators (positions) left out
        poles = np.linalg.eigvals(sys_.A - b @ c + k * b @ c)
        return float(np.max(poles[np.abs(poles) > 1e-6].real))

    assert max_re(1.0) < 0.0
    k_margin = 10 ** (vz["gain_margin_db"] / 20)
    assert max_re(0.98 * k_margin) > 0.0 and max_re(1.02 * k_margin) < 0.0


@pytest.mark.xdist_group("verify-quick")   # one quick_run fixture
def test_analysis_script_short_run(tmp_path, quick_run, monkeypatch):
    """The script's tables, figures and JSON from ``verify(quick=True)`` on the bundled Quad-IO.
    That verification is the one ``ioext verify --quick`` ran (checked by
    test_json_report_and_files): its result is handed to the script instead of computed twice."""
    from ioext_pin.linear import verification

    ((args, kwargs, result),) = quick_run[2]
    assert args == (None, None) and kwargs == {"quick": True, "seed": 0}
    asked = []

    def computed(platform_path=None, plant_path=None, *, quick=False, progress=None, seed=0):
        asked.append((platform_path, plant_path, quick, seed))
        return copy.deepcopy(result)

    monkeypatch.setattr(verification, "verify", computed)
    script = runpy.run_path(str(ROOT / "analysis" / "verify_linear.py"))
    assert script["main"](["--quick", "--out", str(tmp_path)]) == 0
    assert asked == [(None, None, True, 0)]
    for name in ("poles.csv", "steady_state.csv", "zeros.csv", "verify.json", *FIGURES):
        assert (tmp_path / name).stat().st_size > 0


def test_unstable_loop_is_a_verdict_with_its_report(tmp_path, capsys):
    """The bundled model on a plant with tilted, offset auxiliary rotors: the Quad-IO loops are
    unstable; verify still writes every file, exits 1 and says which loop failed which test."""
    from _platforms import tilted_platform

    plant = tilted_platform(tmp_path)
    out = tmp_path / "v"
    code = main(["verify", "--plant", str(plant), "--quick", "--out", str(out)])
    verdict = capsys.readouterr().out.strip().splitlines()[-2]
    assert code == 1
    assert verdict.startswith("verdict: FAILED: loop quad-io is unstable at the nominal")
    report = json.loads((out / "verify.json").read_text())
    assert not report["stable"] and not report["loops"]["quad-io"]["stable"]
    assert "skipped" in report["loops"]["quad-io"]["robustness"]
    for name in report["files"]:
        assert (out / name).stat().st_size > 0


@pytest.mark.xdist_group("verify-quick")   # one quick_run fixture
def test_figures_are_labelled_and_fit_their_canvas(quick_run):
    """Every figure of ``verify`` (fixed margins, no layout engine): each plotting axes has axis
    labels with a unit; no axes' labels, ticks or title
    leave the canvas or run into another axes'."""
    from ioext_pin.linear.plots import draw_figure

    (_, _, (_, arrays)), = quick_run[2]
    for name in FIGURES:
        fig = draw_figure(name, arrays)
        renderer = fig.canvas.get_renderer()
        plotting = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
        boxes = [ax.get_tightbbox(renderer) for ax in plotting]
        for ax, box in zip(plotting, boxes):
            assert "[" in ax.get_xlabel(), (name, ax.get_xlabel())
            assert not ax.get_ylabel() or "[" in ax.get_ylabel(), (name, ax.get_ylabel())
            assert (box.x0 >= -1 and box.y0 >= -1 and box.x1 <= fig.bbox.x1 + 1
                    and box.y1 <= fig.bbox.y1 + 1), (name, ax.get_title(), box)
        for i, a in enumerate(boxes):
            for b in boxes[i + 1:]:
                assert a.x1 <= b.x0 or b.x1 <= a.x0 or a.y1 <= b.y0 or b.y1 <= a.y0, name
        rows = {round(ax.get_position().y0, 3): ax for ax in reversed(plotting)}
        assert all(ax.get_ylabel() for ax in rows.values()), name    # first axes of each row

"""The exported outer loop: its Function against independent computations, the generated C
library against the in-process law (from C, ``make test``), the error paths, the README example."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from ioext_pin.engine.tracking import TrackingGains, tracking_law
from ioext_pin.errors import ConfigError, GainError
from ioext_pin.export.build import make
from ioext_pin.export.controller import InProcessController, Status
from ioext_pin.export.cost import operation_counts
from ioext_pin.export.gains import export_gains
from ioext_pin.export.library import export_library
from ioext_pin.export.outer_loop import outer_loop
from ioext_pin.export.vectors import read_vectors, reference_vectors, scenario_replay, write_vectors
from ioext_pin.platforms.quadrotor import load_problem

needs_cc = pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None
                              or shutil.which("make") is None, reason="no C compiler or make")


@pytest.fixture(scope="module")
def problem():
    return load_problem()


@pytest.fixture(scope="module")
def law(problem):
    return outer_loop(problem, export_gains(problem, None, integral=True))


@pytest.fixture(scope="module")
def replay(law):
    return scenario_replay(law, "scenario1", 2.0)


@pytest.fixture(scope="module")
def library(law, tmp_path_factory):
    directory = tmp_path_factory.mktemp("lib")
    summary = export_library(law, directory, "bundled", duration=2.0, bench_calls=2000)
    return directory, summary


def _random_states(problem, n, seed=3):
    rng = np.random.default_rng(seed)
    X = np.zeros((n, problem.n))
    X[:, 3:6] = rng.normal(size=(n, 3))
    X[:, 6:9] = rng.uniform(-0.6, 0.6, size=(n, 3))
    X[:, 9:12] = rng.normal(scale=0.5, size=(n, 3))
    X[:, 12] = problem.weight * rng.uniform(0.7, 1.3, size=n)
    X[:, 13:] = rng.normal(scale=0.5, size=(n, problem.n - 13))
    return X


def test_outer_loop_equals_numpy_composition(problem, law):
    """refs and u2 from numpy (tracking_law, np.linalg.solve of Gamma, reference assignment);
    y^(rho) = l + Gamma u equals w; cond is numpy's 1-norm condition number."""
    rng = np.random.default_rng(0)
    gains = law.gains
    for x in _random_states(problem, 20):
        yd = rng.normal(size=law.sizes["n_yd"])
        zeta = rng.normal(size=law.sizes["n_zeta"])
        refs, u2, zdot, cond = (np.asarray(v).ravel() for v in law.function(x, yd, zeta))
        w = tracking_law(gains, yd, problem.output_derivatives(x), zeta)
        Gam = problem.Gamma(x)
        u = np.linalg.solve(Gam, w - problem.l(x))
        assert np.allclose(u2, u[problem.p1:], rtol=1e-9, atol=1e-9)
        assert np.allclose(refs, problem.reference_assignment(x, u[:problem.p1]), rtol=1e-9,
                           atol=1e-9)
        assert np.allclose(problem.l(x) + Gam @ np.concatenate([refs[[3, 7, 11, 14]], u2]), w,
                           rtol=1e-9, atol=1e-8)
        assert cond[0] == pytest.approx(np.linalg.cond(Gam, 1), rel=1e-9)
        offsets = np.concatenate([[0], np.cumsum([r + 1 for r in problem.relative_degree])])
        assert np.allclose(zdot, yd[offsets[:-1]] - problem.h_fn(x).full().ravel())


def test_outer_loop_matches_simulator_law(problem):
    """The simulator's Quad-IO law (its public controller) gives the same v1, u2, zeta_dot."""
    from ioext_pin.sim import build_controller, load_scenario

    scenario = load_scenario("scenario1", ["integral=true", "integral_outputs=all"])
    controller = build_controller("quad-io", scenario)
    sim = controller.law()
    law = outer_loop(problem, export_gains(problem, None, integral=True))
    internal = problem.internal_controller.function()
    n1 = problem.system.n1
    slots_fn = controller.desired_slots_function()
    rng = np.random.default_rng(1)
    for x in _random_states(problem, 10, seed=5):
        t = float(rng.uniform(0, 40))
        zeta = rng.normal(size=sim.n_integral)
        v1, u2, _, _, yd, zdot, refs_sim = (v.full().ravel() for v in sim.function(
            x, t, zeta, np.zeros(sim.n_slots), np.zeros(3)))
        slots = slots_fn(t, x, np.zeros(3), ca.DM.zeros(0, 1))[0].full().ravel()
        assert np.allclose(slots[[0, 4, 8, 12, 15, 18]], yd)
        refs, mine_u2, mine_zdot, _ = (v.full().ravel() for v in law.function(x, slots, zeta))
        assert np.allclose(internal(x[:n1], refs).full().ravel(), v1, rtol=1e-10, atol=1e-10)
        assert np.allclose(refs, refs_sim, rtol=1e-10, atol=1e-10)     # the recorded slots
        assert np.allclose(mine_u2, u2, rtol=1e-10, atol=1e-10)
        assert np.allclose(mine_zdot, zdot, rtol=1e-12, atol=1e-12)


def test_layout_names_follow_the_problem(law, problem):
    assert [s.name for s in law.state_slots] == list(problem.state_names)
    assert [s.name for s in law.reference_slots][:4] == ["vx^(0)", "vx^(1)", "vx^(2)", "vx^(3)"]
    assert law.reference_slots[12].name == "psi^(0)" and law.reference_slots[12].unit == "rad"
    assert law.desired_slots[3].unit == "m/s^4" and "snap" in law.reference_slots[3].meaning
    assert [s.name for s in law.auxiliary_slots] == ["d2f1", "d2f2"]
    assert law.sizes == {"n_x": 18, "n_yd": 21, "n_zeta": 6, "n_refs": 15, "n_u2": 2}


def test_in_process_controller_safe_command(law, replay):
    """Error steps keep the last valid command (hover = 0 before the first) and the integral."""
    c = InProcessController(law)
    x_bad = replay.x[0].copy()
    x_bad[law.problem.state_names.index("f3")] = 0.0
    first = c.step(0.0, x_bad, replay.yd[0], 0.001)
    assert first.status == Status.SINGULAR and not first.refs.any() and not first.u2.any()
    ok = c.step(0.0, replay.x[0], replay.yd[0], 0.001)
    assert ok.status == Status.OK and np.isfinite(ok.refs).all()
    zeta = c.zeta
    assert np.allclose(zeta, 0.001 * (replay.yd[0][[0, 4, 8, 12, 15, 18]]
                                      - law.problem.h_fn(replay.x[0]).full().ravel()))
    x_roll = replay.x[0].copy()
    x_roll[law.problem.state_names.index("phi")] = np.pi / 2      # cos(phi) = 6e-17, not 0
    for x, dt, status in ((x_roll, 0.001, Status.SINGULAR), (replay.x[0], -1.0,
                                                            Status.BAD_ARGUMENT),
                          (np.full(18, np.nan), 0.001, Status.SINGULAR)):
        bad = c.step(0.0, x, replay.yd[0], dt)
        assert bad.status == status
        assert np.array_equal(bad.refs, ok.refs) and np.array_equal(bad.u2, ok.u2)
        assert np.array_equal(c.zeta, zeta)
    x_nan_yd = replay.yd[0].copy()
    x_nan_yd[0] = np.nan
    assert c.step(0.0, replay.x[0], x_nan_yd, 0.001).status == Status.NON_FINITE


def test_vectors_round_trip_and_probes(law, replay, tmp_path):
    vectors = reference_vectors(law, replay)
    assert vectors.status[0] == Status.SINGULAR                    # fresh context: hover
    assert not vectors.refs[0].any()
    assert set(np.unique(vectors.status)) == {0, 1, 2, 3}          # every code occurs
    path = tmp_path / "v.bin"
    write_vectors(path, vectors)
    back = read_vectors(path)
    for name in ("status", "refs", "u2", "zeta"):
        assert np.array_equal(getattr(back, name), getattr(vectors, name))
    assert np.array_equal(back.inputs.x, vectors.inputs.x)
    assert np.array_equal(back.inputs.yd, vectors.inputs.yd, equal_nan=True)   # a NaN probe


def test_gains_file(problem, tmp_path):
    path = tmp_path / "g.toml"
    path.write_text("[gains]\nvx = [27.0, 27.0, 9.0]\n[integral]\nvz = 5.0\n")
    gains = export_gains(problem, path)
    assert gains.gains[0] == (27.0, 27.0, 9.0) and gains.gains[1] == (30.0, 20.0, 7.5)
    assert gains.integral_indices == (2,) and gains.integral[2] == 5.0
    everywhere = export_gains(problem, path, integral=True)
    assert everywhere.integral_indices == tuple(range(6)) and everywhere.integral[2] == 5.0
    assert everywhere.integral[0] == TrackingGains(("vx",), ((27.0, 27.0, 9.0),)).with_integral(
        ["vx"]).integral[0]
    for text, error in (("[gains]\nvx = [1.0, -2.0, 3.0]\n", GainError),
                        ("[gains]\nvq = [1.0]\n", ConfigError),
                        ("[gains]\nvx = [1.0]\n", ConfigError),
                        ("[gain]\n", ConfigError), ("[gains\n", ConfigError)):
        path.write_text(text)
        with pytest.raises(error):
            export_gains(problem, path)
    with pytest.raises(ConfigError, match="absent.toml: no such file"):
        export_gains(problem, tmp_path / "absent.toml")


def test_operation_counts_add_up(law):
    ops = operation_counts(law.function)
    assert ops["flops"] == ops["add"] + ops["mul"] + ops["div"] + ops["transcendental"]
    assert ops["flops"] + ops["other"] <= ops["instructions"]
    assert ops["transcendental"] >= 6                               # sin/cos of three angles


@needs_cc
@pytest.mark.xdist_group("c-export-library")   # one library fixture
def test_library_passes_its_own_test(library):
    directory, summary = library
    assert "0 mismatches" in summary["test"] and "0 safe-command failures" in summary["test"]
    out = make(directory, "test")
    assert re.search(r"\((\d+) error steps\)", out).group(1) == str(summary["error_records"])
    for name in ("ioext.h", "ioext.c", "Makefile", "CMakeLists.txt", "README.md", "layout.json"):
        assert (directory / name).is_file()
    header = (directory / "ioext.h").read_text()
    assert "#define IOEXT_X_F3" in header and "#define IOEXT_REF_PSI_2" in header
    assert "#define IOEXT_SZ_W" in header
    source = (directory / "ioext_outer_loop.c").read_text() + (directory / "ioext.c").read_text()
    assert "malloc" not in source and "casadi.h" not in source
    assert not re.search(r"^static (?!const)[^(]*;", source, re.M)    # no mutable globals
    assert summary["cost"]["bench"]["median_ns"] > 0


@needs_cc
@pytest.mark.xdist_group("c-export-library")   # one library fixture
def test_library_test_fails_on_a_wrong_vector(library, tmp_path):
    """The C test can fail: the largest expected reference of one record changed by 1e-10
    relative -> exit 1 naming it."""
    directory, _ = library
    copy = tmp_path / "copy"
    shutil.copytree(directory, copy)
    vectors = read_vectors(copy / "vectors.bin")
    k = int(np.flatnonzero(vectors.status == 0)[5])
    i = int(np.argmax(np.abs(vectors.refs[k])))
    vectors.refs[k, i] *= 1.0 + 1e-10
    write_vectors(copy / "vectors.bin", vectors)
    proc = subprocess.run(["make", "-s", "-C", str(copy), "test"], capture_output=True,
                          text=True)
    assert proc.returncode != 0 and f"refs[{i}]" in proc.stderr


@needs_cc
@pytest.mark.xdist_group("c-export-library")   # one library fixture
def test_readme_example_runs(library, tmp_path):
    directory, _ = library
    readme = (directory / "README.md").read_text()
    code = re.search(r"```c\n(.*?)```", readme, re.S).group(1)
    assert "ioext_step(&ctx" in code
    assert "measured median" in readme and "Not measured" not in readme
    (tmp_path / "example.c").write_text(code)
    exe = tmp_path / "example"
    subprocess.run(["cc", "-std=c99", "-O2", f"-I{directory}", str(tmp_path / "example.c"),
                    str(directory / "libioext.a"), "-lm", "-o", str(exe)], check=True)
    proc = subprocess.run([str(exe)], capture_output=True, text=True)
    assert proc.returncode == 0 and "200 steps, 0 invalid" in proc.stdout


@needs_cc
@pytest.mark.xdist_group("c-export-library")   # one library fixture
def test_readme_python_example_runs(library):
    directory, _ = library
    code = re.search(r"```python\n(.*?)```", (directory / "README.md").read_text(), re.S).group(1)
    proc = subprocess.run([sys.executable, "-c", code], cwd=directory, capture_output=True,
                          text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("OK [")


@needs_cc
@pytest.mark.xdist_group("c-export-library")   # one library fixture
def test_cmake_build(library, tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("no cmake")
    directory, _ = library
    build = tmp_path / "build"
    subprocess.run(["cmake", "-S", str(directory), "-B", str(build)], check=True,
                   capture_output=True)
    subprocess.run(["cmake", "--build", str(build)], check=True, capture_output=True)
    proc = subprocess.run(["ctest", "--test-dir", str(build)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout

"""``ioext export --target px4 --outer-loop exact``: the exact outer loop over PX4 in C against
the Python loop (:class:`~ioext_pin.px4.outer_loop.Px4OuterLoop`) on flights of
``controller = "quad-io-px4"``, its generated functions against the loop, the singular mirror,
the layouts, the CLI's choices."""

from __future__ import annotations

import contextlib
import io
import math
import re
import shutil
import subprocess

import numpy as np
import pytest

from ioext_pin.cli import main
from ioext_pin.export.controller import Status
from ioext_pin.export.px4_adapter import MotorModel
from ioext_pin.export.px4_exact import ExactPx4Adapter, exact_loop
from ioext_pin.export.px4_exact_vectors import MAGIC, exact_flights
from ioext_pin.platforms.model import load_platform
from ioext_pin.px4.composite import build_composite
from ioext_pin.px4.loop import ned_attitude
from ioext_pin.px4.outer_loop import Px4OuterLoop

needs_cc = pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None,
                              reason="no C compiler or make")


@pytest.fixture(scope="module")
def composite():
    return build_composite(load_platform())


@pytest.fixture(scope="module")
def export_run(tmp_path_factory):
    """``ioext export --target px4 --ulog FILE --json`` (the exact loop by default), 1 s of each
    flight: the output folder and the printed summary. The ULog is a simulated PX4 flight written
    as ``ioext simulate --ulog`` does, with MPC_THR_HOVER = 0.47 (the airframe's own is not):
    one export serves the loop's tests and :func:`test_hover_thrust_read_from_a_ulog`."""
    import json

    from ioext_pin.flightlog.simulated import write_run_ulog
    from ioext_pin.sim import simulate
    from ioext_pin.studies.setup import load_scenario

    folder = tmp_path_factory.mktemp("px4x")
    scenario = load_scenario("scenario1", ['internal.kind="px4"', "controller=quad",
                                           "duration=1", "internal.parameters.MPC_THR_HOVER=0.47"])
    assert scenario.internal is not None and scenario.internal.px4 is not None
    log = write_run_ulog(simulate(scenario), load_platform(scenario.platform_path),
                         folder / "px4.ulg", "sysid", dict(scenario.internal.px4.values))
    out, printed = folder / "out", io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(["export", "--target", "px4", "--ulog", str(log), "--out", str(out),
                     "--duration", "1", "--bench-calls", "0", "--samples", "50", "--json"])
    assert code == 0
    return out, json.loads(printed.getvalue())


@pytest.fixture(scope="module")
def exported(export_run):
    """The folder of :func:`export_run`."""
    return export_run[0]


def test_generated_tick_is_the_python_loop(composite) -> None:
    """``start`` and ``tick`` (the SX functions the C is generated from) reproduce
    :class:`Px4OuterLoop` over 40 ticks from a perturbed state (mirror and sent values to 1e-11
    of their size): the loop's own numbers, by another evaluation (CasADi's VM against NumPy's
    solve)."""
    loop = exact_loop(composite, 0.004, 6.0)
    rng = np.random.default_rng(5)
    x = np.zeros(18)
    x[:12] = rng.normal(size=12) * 0.05
    x[14:18] = [1.0, 1.2, 0.1, -0.1]
    python = Px4OuterLoop(composite, x, 0.004, 6.0, 4)
    mirror = np.asarray(loop.start(np.r_[x[:12], x[14:18]])).ravel()
    assert mirror == pytest.approx(python.mirror, rel=1e-15, abs=1e-15)
    yd = rng.normal(size=27) * 0.1
    for _ in range(40):
        x[:12] += rng.normal(size=12) * 1e-3
        out = loop.tick(mirror, np.r_[x[:12], x[14:18]], yd)
        sp = python.tick(x, yd)
        mirror, sent, u = (np.asarray(v).ravel() for v in out[:3])
        want = np.r_[sp.velocity, sp.acceleration, sp.yaw, sp.yaw_rate, sp.d2f_aux]
        assert np.abs(sent - want).max() <= 1e-11 * np.abs(want).max()
        assert np.abs(mirror - python.mirror).max() <= 1e-11 * np.abs(python.mirror).max()
        assert np.abs(u - sp.u).max() <= 1e-11 * np.abs(sp.u).max()


def test_singular_mirror_and_invalid_steps(composite) -> None:
    """An attitude pitched 90 deg (the Z-Y-X chart's singularity: Γ's smallest singular value
    below 1e-7 of its largest, by NumPy's SVD) is SINGULAR with the last setpoint repeated, the
    mirror unchanged and finite outputs; a NaN quaternion (NON_FINITE), a dt of three periods
    and a time going back (BAD_ARGUMENT) too; the next valid step equals that of an adapter
    that never saw them."""
    loop = exact_loop(composite, 0.004, 6.0)
    motor = MotorModel(0.02, 48.0)
    estimate = np.r_[0, 0, -10, 0.1, 0.2, 0, ned_attitude([0.02, -0.01, 0.3]), 0, 0, 0, -0.46,
                     1.0, 1.1, 0, 0]
    yd = np.zeros(27)
    clean, probed = ExactPx4Adapter(loop, motor), ExactPx4Adapter(loop, motor)
    first = [a.step(0.0, estimate, yd, 0.004) for a in (clean, probed)][1]
    assert first.status == Status.OK
    pitched = estimate.copy()
    pitched[6:10] = [math.sqrt(0.5), 0, math.sqrt(0.5), 0]
    bad = estimate.copy()
    bad[6] = math.nan
    mirror = probed.outer.mirror.copy()
    trial = mirror.copy()
    trial[7] = math.pi / 2
    s = np.linalg.svd(composite.Gamma(trial), compute_uv=False)
    assert s[-1] < 1e-7 * s[0]
    for t, e, dt, status in ((0.004, pitched, 0.004, Status.SINGULAR),
                             (0.004, bad, 0.004, Status.NON_FINITE),
                             (0.004, estimate, 0.012, Status.BAD_ARGUMENT),
                             (-0.004, estimate, 0.004, Status.BAD_ARGUMENT)):
        step = probed.step(t, e, yd, dt)
        assert step.status == status
        assert np.isfinite(step.setpoint[3:9]).all() and np.isfinite(step.setpoint[12:]).all()
        assert np.array_equal(step.setpoint[3:9], first.setpoint[3:9])
        assert np.array_equal(probed.outer.mirror, mirror)
        assert list(step.aux_thrust) == [1.0, 1.1] and not step.aux_rate.any()
    a, b = clean.step(0.004, estimate, yd, 0.004), probed.step(0.004, estimate, yd, 0.004)
    assert a.status == b.status == Status.OK
    assert np.array_equal(a.mirror, b.mirror) and (a.f3, a.df3) == (b.f3, b.df3)


def test_poles_and_rate_are_the_flights(tmp_path) -> None:
    """The flights' ``[px4_outer]`` pole, rate and substeps are the exported loop's (period
    1 / rate), and the replay on the logged estimates is the flight's own loop (its ``u`` to
    1e-9)."""
    from ioext_pin.export.px4_exact_vectors import exact_vectors

    internal = 'internal={kind="px4", parameters={MPC_USE_HTE=0}, motor_time_constant=0.02}'
    flights, loop = exact_flights([("scenario1", 0.2)], [internal, "px4_outer.pole=8.0",
                                                         "px4_outer.rate_hz=125.0",
                                                         "px4_outer.substeps=3"], 48.0, 0.02)
    assert (loop.pole, loop.period, loop.substeps) == (8.0, pytest.approx(0.008, rel=1e-12), 3)
    assert len(flights[0].t) == 25 and flights[0].t[1] == pytest.approx(0.008)
    vectors = exact_vectors(loop, MotorModel(0.02, 48.0), flights)
    assert vectors.flight_deviation <= 1e-9
    assert vectors.status.tolist().count(int(Status.SINGULAR)) == 1


@needs_cc
@pytest.mark.xdist_group("px4-exact-export")   # one exported fixture
def test_make_test_runs_the_exact_loop_against_python(exported) -> None:
    """``make -C DIR test`` builds the generated loop and the adapter's test passes: every status
    and output of the C equals the Python loop's to 1e-9 of the vector's size (9 digits) over the
    Scenario 1 and Scenario 2 flights with the probes; it prints the digits and the step cost."""
    out = subprocess.run(["make", "-C", str(exported), "test"], capture_output=True, text=True,
                         check=True).stdout
    match = re.search(r"ioext_px4_test: exact loop, (\d+) records, 0 mismatches, agreement with "
                      r"the Python loop ([\d.]+) digits.*?; ([\d.]+) us per ioext_px4_step", out)
    assert match, out
    assert int(match.group(1)) > 500 and float(match.group(2)) >= 9.0
    assert float(match.group(3)) > 0.0
    assert (exported / "ioext_px4_loop.c").is_file()


@needs_cc
@pytest.mark.xdist_group("px4-exact-export")   # one exported fixture
def test_the_exact_test_can_fail(exported, tmp_path) -> None:
    """A perturbed expected composite input (one record, 1e-7 relative) makes
    ``ioext_px4_test`` exit 1 naming ``u``."""
    subprocess.run(["make", "-C", str(exported), "ioext_px4_test"], capture_output=True,
                   check=True)
    raw = bytearray((exported / "px4_vectors.bin").read_bytes())
    assert raw[:8] == MAGIC
    h = np.frombuffer(bytes(raw[8:64]), "<f8")
    n_est, n_yd, k, n, m = (int(v) for v in h[2:7])
    record = 2 + n_est + n_yd + 1 + 14 + 3 * k + m + 2 + n + 2
    at = 64 + 8 * (100 * record + 2 + n_est + n_yd + 1 + 14 + 3 * k)   # record 100, u[0]
    from test_export_px4 import run_on_perturbed_vectors

    run = run_on_perturbed_vectors(exported, raw, at, 1e-7, tmp_path)
    assert run.returncode == 1 and "u[0]" in run.stderr


@pytest.mark.xdist_group("px4-exact-export")   # one exported fixture
def test_header_layouts_against_the_names(exported, composite) -> None:
    """``ioext_px4.h``'s mirror, desired-slot and input macros follow the composite's names and
    orders; period and poles are the scenario's quad-io-px4 settings (250 Hz, -6)."""
    header = (exported / "ioext_px4.h").read_text()
    mirror = re.findall(r"#define IOEXT_PX4_M_(\w+) (\d+)\b", header)
    assert [(int(i), name) for name, i in mirror] == [
        (i, n.upper()) for i, n in enumerate(composite.state_names)]
    desired = re.findall(r"#define IOEXT_PX4_YD_(\w+) (\d+)\b", header)
    assert [name for name, _ in desired] == [f"{n.upper()}_{k}" for n, r in zip(
        composite.output_names, composite.defined_relative_degree()) for k in range(r + 1)]
    inputs = re.findall(r"#define IOEXT_PX4_U_(\w+) (\d+)\b", header)
    assert [name for name, _ in inputs] == [n.upper() for n in composite.input_names]
    assert re.search(r"#define IOEXT_PX4_PERIOD 0\.004\b", header)
    assert re.search(r"#define IOEXT_PX4_POLE 6\.0\b", header)
    assert re.search(r"#define IOEXT_PX4_N_MIRROR 46\b", header)
    readme = (exported / "README_PX4.md").read_text()
    assert "250 Hz" in readme and "ioext_px4_step(&ctx" in readme and "exact" in readme


@needs_cc
@pytest.mark.xdist_group("px4-exact-export")   # one exported fixture
def test_readme_offboard_snippet_compiles(exported, tmp_path) -> None:
    """The README's 250 Hz offboard call of the exact loop compiles (``-Wall -Werror``) against
    stand-ins of PX4's uORB structs."""
    from test_export_px4 import compile_offboard_snippet

    compile_offboard_snippet(exported, tmp_path)


@needs_cc
@pytest.mark.xdist_group("px4-exact-export")   # one exported fixture
def test_hover_thrust_read_from_a_ulog(export_run) -> None:
    """``--ulog FILE``: the thrust scale comes from the MPC_THR_HOVER the log stored (0.47 on a
    simulated PX4 flight written as ``ioext simulate --ulog`` does), ``m g / 0.47`` N."""
    out, summary = export_run
    platform = load_platform()
    assert summary["hover_thrust"] == pytest.approx(0.47, rel=1e-6)
    assert summary["thrust_scale"] == pytest.approx(platform.mass * platform.gravity / 0.47,
                                                    rel=1e-6)
    assert "from " in (out / "README_PX4.md").read_text()


@pytest.mark.parametrize("argv, word", [
    (["--pole", "3"], "--target px4"),
    (["--target", "px4", "--outer-loop", "certified", "--rate", "100"], "--outer-loop exact"),
])
def test_cli_exact_options_bad_input(argv, word, capsys) -> None:
    """The exact loop's options without it are bad input: one line, exit 2."""
    assert main(["export", *argv, "--samples", "50"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err and word in err[-1]


@needs_cc
def test_certified_path_kept(tmp_path, capsys) -> None:
    """``--outer-loop certified`` exports the certified-class adapter as before (no generated
    exact loop; its test passes on a PX4-alone flight)."""
    out = tmp_path / "out"
    code = main(["export", "--target", "px4", "--outer-loop", "certified", "--out", str(out),
                 "--duration", "0.6", "--bench-calls", "0", "--samples", "50"])
    stdout = capsys.readouterr().out
    assert code == 0
    assert re.search(r"ioext_px4_test: \d+ records, 0 mismatches", stdout)
    assert not (out / "ioext_px4_loop.c").exists()
    assert "--outer-loop certified" in (out / "README_PX4.md").read_text()


def test_toml_string_round_trips_hostile_paths() -> None:
    """A path the export passes in a scenario override (``platform = "..."``) reads back as
    itself through TOML, quotes, backslashes, control and non-ASCII characters included; a
    lone surrogate (undecodable bytes) is refused, one line."""
    import tomllib

    from ioext_pin.errors import ConfigError
    from ioext_pin.escape import toml_string

    for text in ('a/b.toml', 'x" = 1\nplatform = "evil', 'c:\\dir\\"q"\t\x1b[31m', 'ü€😀'):
        quoted = toml_string(text)
        assert tomllib.loads(f"k = {quoted}")["k"] == text
        assert "\n" not in quoted and quoted.count('"') == 2
    with pytest.raises(ConfigError, match="TOML"):
        toml_string("bad\udcff")


@needs_cc
def test_cli_pole_and_rate_reach_the_c(tmp_path, capsys) -> None:
    """``--pole 8 --rate 125``: the flights fly them (the scenario's ``[px4_outer]`` keys) and
    the generated loop has them (``IOEXT_PX4_POLE``, ``IOEXT_PX4_PERIOD``); ``make test``
    passes."""
    out = tmp_path / "out"
    code = main(["export", "--target", "px4", "--pole", "8", "--rate", "125", "--out", str(out),
                 "--duration", "0.4", "--bench-calls", "0", "--samples", "50"])
    stdout = capsys.readouterr().out
    assert code == 0 and "ioext_px4_test: exact loop" in stdout and "125 Hz, poles -8" in stdout
    header = (out / "ioext_px4.h").read_text()
    assert re.search(r"#define IOEXT_PX4_POLE 8\.0\b", header)
    assert re.search(r"#define IOEXT_PX4_PERIOD 0\.008\b", header)

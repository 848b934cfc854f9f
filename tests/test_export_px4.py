"""``ioext export --target px4``: the PX4 offboard adapter in C against its Python reference on a
simulated PX4 flight, the frames against hand-worked values, the motor model against an ODE
solver and the simulated motor, the header layout against the names, a hostile name escaped."""

from __future__ import annotations

import math
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ioext_pin.cli import main
from ioext_pin.errors import ConfigError
from ioext_pin.export.gains import export_gains
from ioext_pin.export.library import export_library
from ioext_pin.export.outer_loop import outer_loop
from ioext_pin.export.px4_adapter import (
    AdapterLayout,
    MotorModel,
    chart_angles,
    legacy_state,
    setpoint_of,
)
from ioext_pin.export.px4_target import Px4Target, _defines
from ioext_pin.export.px4_vectors import MAGIC, thrust_per_command
from ioext_pin.platforms.quadrotor import load_problem
from ioext_pin.px4.loop import Airframe, ned_attitude

needs_cc = pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None,
                              reason="no C compiler or make")


@pytest.fixture(scope="module")
def law():
    problem = load_problem()
    return outer_loop(problem, export_gains(problem, None, integral=False))


@pytest.fixture(scope="module")
def exported(law, tmp_path_factory):
    platform = law.problem.platform
    hover = platform.mass * platform.gravity / thrust_per_command(Airframe.from_platform(platform))
    directory = tmp_path_factory.mktemp("px4")
    summary = export_library(law, directory, "bundled", duration=1.5, bench_calls=0,
                             px4=Px4Target.of(law, hover, 0.02, "test"))
    return directory, summary


def test_frames_hand_worked(law) -> None:
    """NED (2, 1, -3) is ENU (1, 2, 3) for position and velocity; q = 1 (FRD = NED: nose north,
    level) is ENU yaw pi/2, roll = pitch = 0; FRD rate (1, 2, 3) is FLU (1, -2, -3)."""
    layout = AdapterLayout.of(law)
    estimate = np.array([2, 1, -3, 2, 1, -3, 1, 0, 0, 0, 1, 2, 3, -0.5, 4, 5, 6, 7], float)
    x = legacy_state(layout, estimate, 20.0, 0.5)
    names = law.problem.state_names
    got = {n: x[names.index(n)] for n in names}
    want = {"px": 1, "py": 2, "pz": 3, "vx": 1, "vy": 2, "vz": 3, "phi": 0, "theta": 0,
            "psi": math.pi / 2, "wx": 1, "wy": -2, "wz": -3, "f3": 20.0, "df3": 0.5,
            "f1": 4, "f2": 5, "df1": 6, "df2": 7}
    assert got == pytest.approx(want, abs=1e-15)


def test_chart_angles_invert_ned_attitude() -> None:
    """The adapter's roll, pitch, yaw of PX4's quaternion recover the ENU/FLU angles that
    :func:`ned_attitude` (the simulator's conversion) turned into it."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        rpy = rng.uniform([-1.2, -1.2, -3.1], [1.2, 1.2, 3.1])
        assert chart_angles(ned_attitude(rpy)) == pytest.approx(tuple(rpy), abs=1e-12)


def test_setpoint_hand_worked(law) -> None:
    """ENU velocity (1, 2, 3), acceleration (0.1, 0.2, 0.3), jerk (4, 5, 6) become NED (2, 1, -3),
    (0.2, 0.1, -0.3), (5, 4, -6); ENU yaw 0 (east) is NED yaw pi/2, ENU yaw pi/2 + 0.5 is -0.5;
    a yaw rate of 0.7 counter-clockwise is yawspeed -0.7; position NaN."""
    layout = AdapterLayout.of(law)
    refs = np.zeros(len(law.reference_slots))
    vx, vy, vz, yaw = layout.slots
    for k, triple in enumerate(([1, 2, 3], [0.1, 0.2, 0.3], [4, 5, 6])):
        refs[[vx + k, vy + k, vz + k]] = triple
    refs[yaw + 1] = 0.7
    sp = setpoint_of(layout, refs)
    assert np.isnan(sp[:3]).all()
    assert sp[3:] == pytest.approx([2, 1, -3, 0.2, 0.1, -0.3, 5, 4, -6, math.pi / 2, -0.7])
    refs[yaw] = math.pi / 2 + 0.5
    assert setpoint_of(layout, refs)[12] == pytest.approx(-0.5)


def test_motor_model_against_an_ode_solver() -> None:
    """The closed-form step equals the critically damped ODE integrated by scipy (rtol 1e-11)."""
    motor = MotorModel(0.02, 48.0)
    w = 1.0 / 0.02
    for f0, df0, u, dt in ((20.0, 3.0, 22.0, 0.004), (0.0, 0.0, 10.0, 0.1),
                           (5.0, -40.0, 1.0, 0.013)):
        sol = solve_ivp(lambda _t, s, u=u: [s[1], w * w * (u - s[0]) - 2 * w * s[1]], (0, dt),
                        [f0, df0], rtol=1e-12, atol=1e-12, method="DOP853")
        assert motor.propagate(f0, df0, u, dt) == pytest.approx(tuple(sol.y[:, -1]), rel=1e-9,
                                                                abs=1e-9)
    with pytest.raises(ConfigError, match="time_constant"):
        MotorModel(0.0, 48.0)


@needs_cc
@pytest.mark.xdist_group("px4-certified-export")   # one exported fixture
def test_make_test_runs_the_adapter_against_python(exported) -> None:
    """``make -C DIR test`` builds both programs and the adapter's test passes: every status and
    output of the C adapter equals the Python adapter's to 1e-12 of the vector's size (12 digits)
    over the PX4 flight with its probes."""
    directory, summary = exported
    out = subprocess.run(["make", "-C", str(directory), "test"], capture_output=True, text=True,
                         check=True).stdout
    match = re.search(r"ioext_px4_test: (\d+) records, 0 mismatches", out)
    assert match and int(match.group(1)) == summary["px4_records"] > 300
    assert summary["px4_error_records"] == 3


@needs_cc
@pytest.mark.xdist_group("px4-certified-export")   # one exported fixture
def test_the_adapter_test_can_fail(exported, tmp_path) -> None:
    """A perturbed expected velocity (one record, 1e-9 relative) makes ``ioext_px4_test`` exit 1."""
    directory, _ = exported
    raw = bytearray((directory / "px4_vectors.bin").read_bytes())
    assert raw[:8] == MAGIC
    header = np.frombuffer(bytes(raw[8:56]), "<f8")
    n_est, n_yd = int(header[2]), int(header[3])
    record = 2 + n_est + n_yd + 1 + 14 + 2 * int(header[4]) + 2 + int(header[5]) + 2
    at = 56 + 8 * (100 * record + 2 + n_est + n_yd + 1 + 3)        # record 100, velocity[0]
    run = run_on_perturbed_vectors(directory, raw, at, 1e-9, tmp_path)
    assert run.returncode == 1 and "setpoint[0]" in run.stderr


def run_on_perturbed_vectors(directory: Path, raw: bytearray, at: int, rel: float,
                             tmp_path: Path) -> subprocess.CompletedProcess:
    """``ioext_px4_test`` of ``directory`` on a copy of the vector file ``raw`` whose double at
    byte ``at`` is moved by ``rel`` (relative, plus ``rel`` absolute)."""
    value = np.frombuffer(bytes(raw[at:at + 8]), "<f8")[0]
    raw[at:at + 8] = np.array([value * (1 + rel) + rel], "<f8").tobytes()
    bad = tmp_path / "bad.bin"
    bad.write_bytes(bytes(raw))
    return subprocess.run([str(directory / "ioext_px4_test"), str(bad)], capture_output=True,
                          text=True)


@pytest.mark.xdist_group("px4-certified-export")   # one exported fixture
def test_thrust_estimate_against_the_simulated_motor(law, exported) -> None:
    """After the first 0.1 s the motor model's f3 is within 1e-4 of the weight of the simulated
    motor state (the model is the simulator's; what remains is the set-point changing between
    the adapter's 250 Hz samples)."""
    _, summary = exported
    platform = law.problem.platform
    assert 0.0 < summary["f3_error_newton"] < 1e-4 * platform.mass * platform.gravity


@pytest.mark.xdist_group("px4-certified-export")   # one exported fixture
def test_header_layout_against_the_names(law, exported) -> None:
    """``ioext_px4.h``'s auxiliary macros and the state map follow the problem's names; the
    adapter's index tables in ``ioext_px4.c`` are the Python layout's."""
    directory, _ = exported
    header = (directory / "ioext_px4.h").read_text()
    aux = dict(re.findall(r"#define\s+IOEXT_PX4_AUX_(\w+)\s+(\d+)\b", header))
    assert {k: int(v) for k, v in aux.items()} == {"F1": 0, "F2": 1}
    assert re.search(r"#define IOEXT_PX4_N_AUX 2\b", header)
    mapped = re.findall(r"x\[(\d+)\] = (\w+) <- (\w+)", header)
    assert [(int(i), a) for i, a, _ in mapped] == list(enumerate(law.problem.state_names))
    assert all(a == b for _, a, b in mapped)
    source = (directory / "ioext_px4.c").read_text()
    layout = AdapterLayout.of(law)
    slots = re.search(r"ioext_px4_slots\[4\] = \{([^}]*)\}", source).group(1)
    assert [int(s) for s in slots.split(",")] == list(layout.slots)
    readme = (directory / "README_PX4.md").read_text()
    assert "250 Hz" in readme and "ioext_px4_step(&ctx" in readme


def test_hostile_name_escaped() -> None:
    """A platform name that would close the C comment and inject code reaches the header only
    as a checked identifier and an escaped comment."""
    text = _defines("IOEXT_PX4_AUX_", ["f1 */ system(\"rm -rf /\"); /*"], "auxiliary rotor")
    assert text.count("*/") == 1 and "system(\"" not in text.split("/*")[0]
    assert re.match(r"#define IOEXT_PX4_AUX_F1_SYSTEM_RM_RF \d+  /\* ", text)


def test_cli_px4_options_need_the_target(capsys) -> None:
    """``--hover-thrust`` without ``--target px4`` is bad input: one line, exit 2."""
    assert main(["export", "--hover-thrust", "0.5", "--samples", "50"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err and "--target px4" in err[-1]


@needs_cc
def test_export_px4_of_a_hostile_platform_runs_no_code(tmp_path, monkeypatch, capsys) -> None:
    """``--target px4`` (the exact loop: the platform's path also reaches the flights' scenario
    as a TOML string) of a platform whose name, auxiliary rotor name and path carry C payloads:
    the adapter's sources compile and pass ``make test``, nothing ran, and with the comments
    removed no source holds the payload (the rotor name shows only in a comment)."""
    from test_security_codegen import CC, INJECTIONS, _hostile_platform

    payload = "".join(INJECTIONS)
    platform = _hostile_platform(tmp_path, payload, INJECTIONS[0] + INJECTIONS[4])
    out = tmp_path / "out"
    monkeypatch.chdir(tmp_path)
    code = main(["export", str(platform), "--target", "px4", "--out", str(out), "--duration",
                 "0.6", "--bench-calls", "0", "--samples", "50"])
    stdout, stderr = capsys.readouterr()
    assert code == 0, stderr
    assert "ioext_px4_test: exact loop" in stdout and not list(tmp_path.rglob("PWNED"))
    header = (out / "ioext_px4.h").read_text()
    assert "rotor Q " in header and "__attribute__((constructor))" in header   # as text
    for name in ("ioext_px4.h", "ioext_px4.c", "ioext_px4_test.c", "ioext_px4_io.h",
                 "ioext_px4_frames.h", "ioext_px4_loop.c", "ioext_px4_loop.h"):
        stripped = subprocess.run([CC, "-fpreprocessed", "-dD", "-E", "-P", str(out / name)],
                                  capture_output=True, text=True, check=True).stdout
        assert "constructor" not in stripped and "system" not in stripped
        assert "\x1b" not in (out / name).read_text()
    readme = (out / "README_PX4.md").read_text()
    assert "<script>" not in readme and "\x1b" not in readme


def compile_offboard_snippet(directory, tmp_path) -> None:
    """Compile the README_PX4.md's offboard call (``-Wall -Werror``) against stand-ins of PX4's
    uORB structs with v1.15.2's field names and float32 types."""
    readme = (directory / "README_PX4.md").read_text()
    snippet = re.search(r"```c\n(.*?)```", readme, re.S).group(1)
    stubs = """
struct vehicle_local_position_s { float x, y, z, vx, vy, vz; };
struct vehicle_attitude_s { float q[4]; };
struct vehicle_angular_velocity_s { float xyz[3]; };
struct vehicle_thrust_setpoint_s { float xyz[3]; };
struct trajectory_setpoint_s { float position[3], velocity[3], acceleration[3], jerk[3], yaw,
                               yawspeed; };
"""
    source = tmp_path / "offboard.c"
    source.write_text(snippet.replace('#include "ioext_px4.h"\n',
                                      '#include "ioext_px4.h"\n' + stubs))
    subprocess.run(["cc", "-std=c99", "-Wall", "-Werror", "-c", f"-I{directory}", str(source),
                    "-o", str(tmp_path / "offboard.o")], check=True, capture_output=True)


@needs_cc
@pytest.mark.xdist_group("px4-certified-export")   # one exported fixture
def test_readme_offboard_snippet_compiles(exported, tmp_path) -> None:
    """The README's 250 Hz offboard call compiles (:func:`compile_offboard_snippet`)."""
    compile_offboard_snippet(exported[0], tmp_path)


def test_invalid_steps_leave_the_adapter_as_it_was(law) -> None:
    """A NaN quaternion (NON_FINITE), ``dt < 0`` and a time going back (BAD_ARGUMENT) return the
    safe set-point with the auxiliary thrusts held, and the next valid step equals the one of an
    adapter that never saw them (motor model and integral state untouched)."""
    from ioext_pin.export.controller import Status
    from ioext_pin.export.px4_adapter import Px4Adapter

    motor = MotorModel(0.02, 48.0)
    estimate = np.array([0, 0, -10, 0.1, 0.2, 0, 1, 0, 0, 0, 0, 0, 0, -0.46, 0.3, 0.1, 0, 0], float)
    yd = np.zeros(len(law.desired_slots))
    clean, probed = Px4Adapter(law, motor), Px4Adapter(law, motor)
    for adapter in (clean, probed):
        adapter.step(0.0, estimate, yd, 0.004)
    bad = estimate.copy()
    bad[6] = math.nan
    later = estimate.copy()
    later[13] = -0.5
    for t, e, dt, status in ((0.004, bad, 0.004, Status.NON_FINITE),
                             (0.004, later, -0.004, Status.BAD_ARGUMENT),
                             (-0.004, later, 0.004, Status.BAD_ARGUMENT)):
        step = probed.step(t, e, yd, dt)
        assert step.status == status and np.isnan(step.setpoint[:3]).all()
        assert np.isfinite(step.setpoint[3:]).all()
        assert list(step.aux_thrust) == [0.3, 0.1] and not step.aux_rate.any()
    a, b = clean.step(0.004, later, yd, 0.004), probed.step(0.004, later, yd, 0.004)
    assert a.status == b.status == Status.OK
    assert (a.f3, a.df3) == (b.f3, b.df3) and np.array_equal(a.setpoint[3:], b.setpoint[3:])

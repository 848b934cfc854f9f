"""Any platform: k auxiliary rotors, declared outputs, the right inverse, structural defects.

Every bundled platform and two that are not ours (over-actuated with unequal thrust ranges and a
placement-declared rotor; a tool-tip output) are checked against the closed loop assembled from
the black boxes (compensator -> reference assignment -> certified internal controller -> open
loop): Γ and l by central finite differences, y^(rho) = w by automatic differentiation.
"""

from __future__ import annotations

import json
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from _platform_files import bundled_text, rotor_table  # tests/ is on the path (rootdir conftest)

from ioext_pin.cli import main
from ioext_pin.engine.theorem import StructuralFailure, check
from ioext_pin.errors import PlatformError
from ioext_pin.platforms.model import BUNDLED_PLATFORMS, bundled_platform, load_platform
from ioext_pin.platforms.quadrotor import build_problem, load_problem, state_names

BASE = bundled_text()
AUX_TABLES = BASE[BASE.index("[[auxiliary_rotors]]"):BASE.index("[mount_study]")]
LEGACY_ONLY = BASE.replace(AUX_TABLES, "")

OVER_ACTUATED = (LEGACY_ONLY + rotor_table("auxiliary", "aux_x", frame="aux_x", limits=(-8, 8))
                 + rotor_table("auxiliary", "aux_y", frame="aux_y", limits=(-4, 4))
                 + rotor_table("auxiliary", "aux_tilted", parent="base_link",
                               xyz=(0.05, -0.1, 0.1), axis=(1, 1, 0.3), limits=(-2, 2))
                 + '''
[outputs]
auxiliary = ["phi", "theta"]
allocation = "ALLOCATION"
''')

TIP_OUTPUT = bundled_text(urdf="quad_io_tool.urdf") + '''
[tool]
tip_frame = "tool_tip"

[outputs]
auxiliary = ["tip_pz", "theta"]
'''


def _write(tmp_path: Path, text: str, name: str = "platform.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _rotation(rpy: ca.SX) -> ca.SX:
    """R = Rz(psi) Ry(theta) Rx(phi), written out here (not the package's rotation_rpy)."""
    def rot(axis: int, a: ca.SX) -> ca.SX:
        c, s = ca.cos(a), ca.sin(a)
        i, j = [k for k in range(3) if k != axis]
        M = ca.SX.eye(3)
        M[i, i], M[i, j], M[j, i], M[j, j] = c, -s, s, c
        return M
    return ca.mtimes(ca.mtimes(rot(2, rpy[2]), rot(1, rpy[1])), rot(0, rpy[0]))


def _outputs(problem, x: ca.SX) -> list[ca.SX]:
    """Each output of the problem from its definition (state entries; tip = p + R r_tip)."""
    names, tip = problem.state_names, problem.platform.tip
    out = []
    for name in problem.output_names:
        if name in names:
            out.append(x[names.index(name)])
            continue
        R, r = _rotation(x[6:9]), ca.DM(tip)
        axis = "xyz".index(name[-1])
        if name.startswith("tip_p"):
            out.append((x[0:3] + ca.mtimes(R, r))[axis])
        else:
            out.append((x[3:6] + ca.mtimes(R, ca.cross(x[9:12], r)))[axis])
    return out


def _loop(problem, u: ca.SX, x: ca.SX) -> ca.SX:
    """x' of the black-box loop for outer inputs u = [u1; u2]."""
    p1, n1 = problem.p1, problem.system.n1
    refs = problem.reference_assignment_fn(x, u[:p1])
    v1 = problem.internal_controller_fn(x[:n1], refs, problem.internal_controller.gains_vector)
    return problem.open_loop_fn(x, v1, u[p1:])


def _top_derivatives(problem, x: ca.SX, xdot: ca.SX, extra: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(y_i^(r_i) stacked, Jacobians of the lower derivatives w.r.t. ``extra`` stacked)."""
    top, lower = [], []
    for y, r in zip(_outputs(problem, x), problem.relative_degree):
        for _ in range(r):
            lower.append(ca.jacobian(y, extra))
            y = ca.jtimes(y, x, xdot)
        top.append(y)
    return ca.vertcat(*top), ca.vertcat(*lower)


def _problems(tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("platforms")
    out = {name: load_problem(bundled_platform(name)) for name in BUNDLED_PLATFORMS}
    out["over_min_norm"] = load_problem(_write(tmp, OVER_ACTUATED.replace("ALLOCATION", "min_norm"),
                                               "over_min.toml"))
    out["over_thrust_range"] = load_problem(
        _write(tmp, OVER_ACTUATED.replace("ALLOCATION", "thrust_range"), "over_range.toml"))
    out["tip_output"] = load_problem(_write(tmp, TIP_OUTPUT, "tip.toml"))
    return out


@pytest.fixture(scope="module")
def problems(tmp_path_factory):
    return _problems(tmp_path_factory)


CASES = [*BUNDLED_PLATFORMS, "over_min_norm", "over_thrust_range", "tip_output"]


@pytest.mark.parametrize("case", CASES)
def test_output_derivatives_equal_w_and_gamma_by_finite_differences(problems, case):
    problem = problems[case]
    assert problem.defect is None
    x, w, u = (ca.SX.sym(n, k) for n, k in (("x", problem.n), ("w", problem.p),
                                            ("u", problem.m)))
    closed = _loop(problem, problem.compensator_fn(x, w), x)
    yr_w, lower = _top_derivatives(problem, x, closed, w)
    by_w = ca.Function("by_w", [x, w], [yr_w, lower])
    by_u = ca.Function("by_u", [x, u], [_top_derivatives(problem, x, _loop(problem, u, x), u)[0]])
    rng = np.random.default_rng(11)
    h = 1e-3
    for xs in problem.default_envelope.sample(problem, 4, seed=5):
        ws = rng.normal(scale=5.0, size=problem.p)
        yr, dlow = (np.asarray(v) for v in by_w(xs, ws))
        np.testing.assert_allclose(yr.ravel(), ws, rtol=1e-8, atol=1e-8 * np.abs(ws).max())
        assert np.abs(dlow).max() < 1e-10  # w reaches no output below its relative degree
        u0 = rng.normal(size=problem.m)
        fd = np.column_stack([(np.asarray(by_u(xs, u0 + h * e)) - np.asarray(by_u(xs, u0 - h * e)))
                              .ravel() / (2 * h) for e in np.eye(problem.m)])
        G = problem.Gamma(xs)
        assert G.shape == (problem.p, problem.m)
        np.testing.assert_allclose(fd, G, rtol=1e-6, atol=1e-7 * np.abs(G).max())
        np.testing.assert_allclose(np.asarray(by_u(xs, np.zeros(problem.m))).ravel(),
                                   problem.l(xs), rtol=1e-8,
                                   atol=1e-8 * np.abs(problem.l(xs)).max())


@pytest.mark.parametrize("allocation", ["min_norm", "thrust_range"])
def test_right_inverse_is_the_weighted_minimum_norm_solution(problems, allocation):
    problem = problems[f"over_{allocation}"]
    assert (problem.p, problem.m) == (6, 7)
    assert problem.input_names[4:] == ("d2f1", "d2f2", "d2f4")
    assert problem.state_names == state_names(3)
    assert problem.state_names[14:] == ("f1", "f2", "f4", "df1", "df2", "df4")
    # independent weights: half thrust ranges 8, 4, 2 N relative to their mean
    half = np.array([8.0, 4.0, 2.0])
    weights = np.ones(7) if allocation == "min_norm" else np.r_[np.ones(4), (half / half.mean())**2]
    D = np.diag(np.sqrt(weights))
    rng = np.random.default_rng(3)
    for xs in problem.default_envelope.sample(problem, 5, seed=9):
        ws = rng.normal(size=6)
        G, r = problem.Gamma(xs), ws - problem.l(xs)
        expected = D @ np.linalg.lstsq(G @ D, r, rcond=None)[0]
        u = problem.compensator(xs, ws)
        np.testing.assert_allclose(u, expected, rtol=1e-8, atol=1e-10 * np.abs(expected).max())
        np.testing.assert_allclose(G @ u, r, rtol=1e-9, atol=1e-9 * np.abs(r).max())
    if allocation == "min_norm":
        np.testing.assert_allclose(u, np.linalg.pinv(G) @ r, rtol=1e-8, atol=1e-10)


def test_over_actuated_check_is_full_row_rank(problems):
    report = check(problems["over_min_norm"], samples=200, seed=0)
    assert report.holds
    assert report.condition2.shape == (6, 7) and report.condition2.rank_min == 6
    assert "Gamma 6x7 at rho = (3, 3, 3, 2, 2, 2) of full row rank" in report.summary_text()


def test_single_rotor_platform(problems):
    problem = problems["quad_io_single"]
    assert problem.output_names == ("vx", "vy", "vz", "psi", "theta")
    assert problem.aux_channel_names == ("f1",) and problem.input_names[4:] == ("d2f1",)
    assert problem.relative_degree == (3, 3, 3, 2, 2)
    assert len(problem.state_names) == 16
    assert check(problem, samples=200, seed=0).holds


def test_fewer_rotors_than_outputs_is_one_verdict_line(tmp_path, capsys):
    text = bundled_text("quad_io_single").replace('auxiliary = ["theta"]',
                                                  'auxiliary = ["phi", "theta"]')
    path = _write(tmp_path, text)
    report = check(load_problem(path), samples=10)
    assert isinstance(report, StructuralFailure) and not report.holds
    assert main(["check", str(path)]) == 1
    out = capsys.readouterr().out.strip().splitlines()
    verdict = [line for line in out if line.startswith("verdict:")]
    assert len(verdict) == 1
    assert all(s in verdict[0]
               for s in ("phi, theta", "aux_x", "6x5", "rank 6", "d2f1 of rotor aux_x"))
    assert main(["check", str(path), "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["verdict"] == "violated" and "aux_x" in data["reason"]


def test_undeclared_outputs_and_unknown_names_are_one_line_errors(tmp_path):
    over = OVER_ACTUATED.replace('auxiliary = ["phi", "theta"]\n', "").replace("ALLOCATION",
                                                                              "min_norm")
    with pytest.raises(PlatformError, match=r"3 auxiliary rotors: declare the auxiliary outputs"):
        load_platform(_write(tmp_path, over, "a.toml"))
    typo = OVER_ACTUATED.replace('"theta"]', '"thetta"]').replace("ALLOCATION", "min_norm")
    with pytest.raises(PlatformError, match=r"unknown output 'thetta' \(did you mean 'theta'\?\)"):
        load_platform(_write(tmp_path, typo, "b.toml"))
    tip = OVER_ACTUATED.replace('"theta"]', '"tip_px"]').replace("ALLOCATION", "min_norm")
    with pytest.raises(PlatformError, match="'tip_px' needs a tool tip"):
        load_platform(_write(tmp_path, tip, "c.toml"))
    bad = OVER_ACTUATED.replace("ALLOCATION", "min_nrom")
    with pytest.raises(PlatformError, match="did you mean 'min_norm'"):
        load_platform(_write(tmp_path, bad, "d.toml"))


PLACEMENT = (LEGACY_ONLY.replace('frame = "rotor_front_left"', 'name = "front_left"\n'
                                 'parent = "base_link"\nxyz = [0.162635, 0.162635, 0.02]')
             + rotor_table("auxiliary", "placed_x", parent="base_link", xyz=(-0.25, 0, 0),
                           axis=(2, 0, 0), limits=(-8, 8))
             + rotor_table("auxiliary", "placed_y", parent="aux_x", xyz=(0, -0.25, 0.25),
                           axis=(0, 1, 0), limits=(-8, 8)))


def test_placement_declared_rotors_equal_frame_declared(tmp_path):
    """Placements in the parent link's frame: aux_y's parent is the (rotated) aux_x link."""
    ours, ref = load_platform(_write(tmp_path, PLACEMENT)), load_platform()
    for a, b in zip(ours.legacy_rotors + ours.auxiliary_rotors,
                    ref.legacy_rotors + ref.auxiliary_rotors, strict=True):
        np.testing.assert_allclose(a.position, b.position, atol=1e-12)
        np.testing.assert_allclose(a.axis, b.axis, atol=1e-12)
    np.testing.assert_allclose(ours.auxiliary_wrench, ref.auxiliary_wrench, atol=1e-12)
    np.testing.assert_allclose(ours.legacy_wrench, ref.legacy_wrench, atol=1e-12)
    assert ours.mass == ref.mass and np.array_equal(ours.inertia, ref.inertia)
    assert ours.model.nframes == ref.model.nframes + 3  # the three frames it added
    assert ours.legacy_rotors[0].frame == "front_left"
    with pytest.raises(PlatformError, match="a frame named 'aux_x' already exists"):
        load_platform(_write(tmp_path, PLACEMENT.replace('"placed_x"', '"aux_x"'), "dup.toml"))
    with pytest.raises(PlatformError, match="parent link 'base_lnk' is not in the URDF "
                                            r"\(did you mean 'base_link'\?\)"):
        load_platform(_write(tmp_path, PLACEMENT.replace('parent = "aux_x"',
                                                         'parent = "base_lnk"'), "bad.toml"))


def test_legacy_allocation_rank_is_checked_at_load(tmp_path):
    no_yaw = BASE.replace("drag_torque_per_thrust = 0.016", "drag_torque_per_thrust = 0.0")
    with pytest.raises(PlatformError, match=r"allocation has rank 3 < 4") as info:
        load_platform(_write(tmp_path, no_yaw))
    assert "\n" not in str(info.value)
    assert main(["check", str(tmp_path / "platform.toml")]) == 2


UNTIDY_URDF = """<?xml version="1.0"?>
<robot name="vendor_quad">
  <link name="base_link">
    <inertial><origin xyz="0 0 0"/><mass value="1.5"/>
      <inertia ixx="0.012" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.022"/></inertial>
    <visual><geometry><mesh filename="meshes/does_not_exist.dae"/></geometry></visual>
    <collision><geometry><mesh filename="../nowhere/collision.stl"/></geometry></collision>
  </link>
  ROTORS
</robot>
"""
ROTOR_LINK = """<link name="rotor_N">
    <inertial><origin xyz="X Y 0.03"/><mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
    <visual><origin xyz="X Y 0.03"/><geometry><mesh filename="meshes/prop.dae"/></geometry></visual>
  </link>
  <joint name="rotor_N_joint" type="fixed"><parent link="base_link"/><child link="rotor_N"/></joint>
  """


def test_untidy_vendor_urdf_with_missing_meshes_goes_through_check(tmp_path, capsys):
    """Rotor links without joint origins (position only in a zero-mass inertial origin), meshes
    at relative paths that do not exist; the rotors are declared by placement."""
    corners = [(0.15, 0.15), (-0.15, 0.15), (-0.15, -0.15), (0.15, -0.15)]
    rotors = "".join(ROTOR_LINK.replace("N", str(i)).replace("X", str(x)).replace("Y", str(y))
                     for i, (x, y) in enumerate(corners))
    (tmp_path / "vendor.urdf").write_text(UNTIDY_URDF.replace("ROTORS", rotors))
    legacy = "".join(f'''
[[legacy_rotors]]
name = "prop_{i}"
parent = "rotor_{i}"
xyz = [{x}, {y}, 0.03]
spin = "{'ccw' if i % 2 == 0 else 'cw'}"
drag_torque_per_thrust = 0.016
thrust_min = 0.0
thrust_max = 9.0
''' for i, (x, y) in enumerate(corners))
    side = rotor_table("auxiliary", "side", parent="base_link", xyz=(0, 0, 0), axis=(1, 0, 0),
                       limits=(-5, 5))
    text = f'''urdf = "vendor.urdf"
base_link = "base_link"
{legacy}{side}
[outputs]
auxiliary = ["theta"]
'''
    platform = load_platform(_write(tmp_path, text))
    assert platform.mass == pytest.approx(1.5)
    np.testing.assert_allclose(platform.legacy_rotors[1].position, [-0.15, 0.15, 0.03])
    assert platform.resolve_mesh("meshes/does_not_exist.dae") is None
    meshes = platform.visual_meshes()
    assert [(link, uri) for link, uri, _ in meshes][:2] == [
        ("base_link", "meshes/does_not_exist.dae"), ("rotor_0", "meshes/prop.dae")]
    assert all(path is None for _, _, path in meshes)
    # Pinocchio geometry: the missing visual meshes and the collision mesh outside the folders
    # (../nowhere) are boxes, one geometry per URDF element
    for model, count in ((platform.visual_model, 5), (platform.collision_model, 1)):
        assert model.ngeoms == count
        assert {type(g.geometry).__name__ for g in model.geometryObjects} == {"Box"}
    assert [t.thrust for t in platform.hover_trim()][:4] == pytest.approx([1.5 * 9.81 / 4] * 4)
    assert main(["check", str(tmp_path / "platform.toml"), "--samples", "100"]) == 0
    assert "verdict: proven" in capsys.readouterr().out
    assert main(["platform", str(tmp_path / "platform.toml")]) == 0
    assert main(["map", str(tmp_path / "platform.toml"), "--x", "phi", "--y", "theta", "--res", "6",
                 "--no-worst-case", "--out", str(tmp_path / "map")]) == 0


def test_hover_trim_outside_the_range_is_reported(tmp_path, capsys):
    weak = BASE.replace("thrust_max = 12.0", "thrust_max = 5.0")
    path = _write(tmp_path, weak)
    # issue 22: feasibility is a verdict beside Theorem 1's (exit 1), not a warning
    assert main(["check", str(path), "--samples", "50"]) == 1
    out = capsys.readouterr().out
    assert "verdict: proven" in out
    assert "rotor rotor_front_left: hover trim 5.518 N above its maximum 5 N" in out
    # rotors that cannot hold the hover trim (4 x 5 N < m g = 22.07 N) keep the shipped f3 range
    # (0.3 .. 2.0 m g): its demand is reported too
    assert "rotor rotor_front_left: the envelope needs 11.04 N, above its maximum 5 N" in out
    assert main(["check", str(path), "--samples", "50", "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["verdict"] == "proven" and data["feasibility"]["status"] == "infeasible"
    trim, demand = data["hover_trim"], data["envelope_thrust"]
    assert trim["within_limits"] is False
    assert [r["thrust_N"] for r in trim["rotors"][:4]] == pytest.approx([2.25 * 9.81 / 4] * 4)
    assert demand["within_limits"] is False
    assert demand["rotors"][0]["demand_N"] == pytest.approx([0.3 * 2.25 * 9.81 / 4,
                                                             2.0 * 2.25 * 9.81 / 4], rel=1e-12)
    assert demand["rotors"][4]["demand_N"] == [-16.0, 16.0]  # aux_x over its own range


def test_bundled_meshes_resolve():
    ((link, uri, path),) = load_platform().visual_meshes()
    assert link == "base_link" and uri.startswith("package://example-robot-data/")
    assert path is not None and path.is_file()


def test_problem_exposes_its_platform_and_names():
    problem = build_problem(load_platform(bundled_platform("hexa_io")))
    assert problem.platform.name == "Hexa-IO" and len(problem.platform.legacy_rotors) == 6
    assert problem.p2 == 2 and problem.aux_channel_names == ("f1", "f2")
    assert problem.auxiliary_rotor_names == ("aux_front", "aux_left")
    assert problem.state_names == state_names(2)


def test_a_vendor_urdf_as_it_is(tmp_path, capsys):
    """example-robot-data's hector quadrotor (one link, no rotor frames, mesh by package URI):
    every rotor declared by placement; the platform goes through check."""
    from ioext_pin.platforms.model import package_dirs

    urdf = Path(package_dirs()[0]) / "example-robot-data/robots/hector_description/robots/" \
        "quadrotor_base.urdf"
    corners = [(0.2, 0.0, "ccw"), (0.0, 0.2, "cw"), (-0.2, 0.0, "ccw"), (0.0, -0.2, "cw")]
    legacy = "".join(rotor_table("legacy", f"prop_{i}", parent="base_link", xyz=(x, y, 0.05),
                                 spin=spin, limits=(0, 8)) + "drag_torque_per_thrust = 0.016\n"
                     for i, (x, y, spin) in enumerate(corners))
    aux = (rotor_table("auxiliary", "lat_x", parent="base_link", xyz=(0, 0, -0.05), axis=(1, 0, 0),
                       limits=(-4, 4))
           + rotor_table("auxiliary", "lat_y", parent="base_link", xyz=(0, 0, -0.05),
                         axis=(0, 1, 0), limits=(-4, 4)))
    path = _write(tmp_path, f'urdf = "{urdf}"\nbase_link = "base_link"\n' + legacy + aux)
    platform = load_platform(path)
    assert platform.mass == pytest.approx(1.477) and platform.model.nframes > 2
    assert platform.visual_meshes()[0][2] is not None
    assert main(["check", str(path), "--samples", "200"]) == 0
    assert "verdict: proven" in capsys.readouterr().out


@pytest.mark.parametrize("allocation", ["min_norm", "thrust_range"])
def test_over_actuated_platform_flies(tmp_path, allocation):
    """Three auxiliary rotors for two auxiliary outputs: the simulator flies the wide Gamma's
    right inverse and tracks (noise free, the platform as model and plant; 4 kHz because the
    tilted third rotor makes the zero-order hold visible at 1 kHz, error ~1e-4 halving with dt)."""
    from ioext_pin.sim import load_scenario, simulate

    path = _write(tmp_path, OVER_ACTUATED.replace("ALLOCATION", allocation))
    scenario = load_scenario("scenario1", [f"platform={path}", "noise=false",
                                           "ref_perturbation=false", "duration=10",
                                           "dt=0.00025"])
    run = simulate(scenario)
    assert run.completed, run.status
    assert run.aux_thrust.shape[1] == 3 and run.u.shape[1] == 4 + 3
    late = np.abs(run.errors[run.t >= 8.0]).max(axis=0)
    assert late.max() < 1e-4, dict(zip(run.output_names, late))
    assert np.abs(run.aux_thrust[:, 2]).max() > 1e-3        # the third rotor takes its share


def test_tip_output_platform_flies(tmp_path):
    """A declared tool-tip output (tip_pz, theta): the reference kinds give it the set-point 0,
    so starting with the tip at 0 the loop holds it there while vx, vy, vz, psi track."""
    from ioext_pin.sim import load_scenario, simulate

    path = _write(tmp_path, TIP_OUTPUT)
    scenario = load_scenario("scenario1", [f"platform={path}", "noise=false",
                                           "ref_perturbation=false", "duration=10",
                                           "initial.position=[0.0, 0.0, 0.0]"])
    run = simulate(scenario)
    assert run.completed, run.status
    assert run.output_names[4:] == ("tip_pz", "theta")
    late = np.abs(run.errors[run.t >= 8.0]).max(axis=0)
    assert late.max() < 1e-4, dict(zip(run.output_names, late))
    z_tip = run.tip_position[:, 2]
    assert np.abs(z_tip - run.y[:, 4]).max() < 1e-9          # the output is the tool tip's z

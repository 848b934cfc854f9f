"""Exact linearization of the simulator's closed loop: pole match, finite-difference
cross-check, remaining modes and their observability."""

from __future__ import annotations

import control
import numpy as np
import pytest

from ioext_pin.linear import modes as M
from ioext_pin.linear.loop import ClosedLoop, hover_reference
from ioext_pin.linear.verification import crosscheck
from ioext_pin.sim.scenario import load_scenario

SC = load_scenario("scenario1")


def _loops(kind: str, integral: bool) -> tuple[ClosedLoop, ClosedLoop]:
    base = SC.replace(integral=integral)
    return ClosedLoop(kind, base.replace(reference=hover_reference())), ClosedLoop(kind, base)


@pytest.fixture(scope="module", params=[("quad-io", False), ("quad-io", True), ("quad", False)],
                ids=["quad-io", "quad-io+integral", "quad"])
def loops(request):
    return _loops(*request.param)


def _off_trajectory_state(loop: ClosedLoop) -> np.ndarray:
    """A state well away from hover and from the reference (tilted, spinning, off-trim)."""
    X = loop.hover_state()
    X[3:6] = (0.4, 1.2, -0.3)
    X[6:9] = (0.05, -0.08, 0.3)
    X[9:12] = (0.1, -0.2, 0.05)
    X[13] = 0.7
    X[18:] = 0.01
    return X


def test_designed_poles_match_at_hover_and_along_the_trajectory(loops):
    hover, moving = loops
    designed = hover.designed.poles
    for lin in (hover.linearize(hover.hover_state(), 0.0),
                moving.linearize(_off_trajectory_state(moving), 7.3)):
        match = M.match_poles(designed, np.linalg.eigvals(lin.A))
        assert match.error < 1e-6
        ne = lin.n_error
        np.testing.assert_allclose(lin.A[:ne, :ne], hover.designed.system.A, atol=1e-9)
        # the remaining eigenvalues are the complement's: exact zeros (cyclic / idle states)
        rest = np.linalg.eigvals(lin.A)[list(match.remaining)]
        assert np.max(np.abs(rest)) < 1e-6


def test_hover_error_coordinates_are_similar_to_the_frozen_jacobian(loops):
    hover, _ = loops
    X = hover.hover_state()
    FX, _ = hover.jacobian(X, 0.0)
    lin = hover.linearize(X, 0.0)
    np.testing.assert_allclose(lin.A, lin.Phi_X @ FX @ np.linalg.inv(lin.Phi_X), atol=1e-9)


def test_casadi_jacobians_agree_with_control_linearize(loops):
    hover, moving = loops
    for loop, X, t in ((hover, hover.hover_state(), 0.0),
                       (moving, _off_trajectory_state(moving), 7.3)):
        errors = crosscheck(loop, X, t)
        assert max(errors.values()) < 1e-5, errors
    # plain control.linearize (forward differences, its default step) in error coordinates
    X = _off_trajectory_state(moving)
    xi, _ = moving.coordinates(X, 7.3)
    fd = control.linearize(moving.error_nlsys(X, 7.3), xi, [0.0], t=7.3)
    lin = moving.linearize(X, 7.3)
    assert np.max(np.abs(fd.A - lin.A)) / np.max(np.abs(lin.A)) < 1e-5


def test_error_coordinates_invert(loops):
    _, moving = loops
    X = _off_trajectory_state(moving)
    xi, _ = moving.coordinates(X, 3.0)
    guess = X + 1e-3
    np.testing.assert_allclose(moving.state_from_coordinates(xi, 3.0, guess), X, atol=1e-10)


def test_positions_are_the_unobservable_modes(loops):
    hover, _ = loops
    lin = hover.linearize(hover.hover_state(), 0.0)
    match = M.match_poles(hover.designed.poles, np.linalg.eigvals(lin.A))
    modes = M.remaining_modes(lin, match, hover.state_names)
    blind = [m for m in modes if m.unobservable]
    assert len(blind) == 1 and blind[0].dimension == 3
    assert set(blind[0].states) == {"px", "py", "pz"}
    assert M.unobservable_dimension(lin.A, lin.C) == 3
    seen = [m for m in modes if not m.unobservable]
    if hover.kind == "quad":       # idle auxiliary actuators: observable (they push the body)
        assert len(seen) == 1 and seen[0].dimension == 4
        assert {"f1", "f2", "df1", "df2"} <= set(seen[0].states)
    else:
        assert seen == []


def test_pbh_and_observability_matrix_on_a_textbook_pair():
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    C = np.array([[0.0, 1.0, 1.0]])       # sees velocity and the stable mode, not position
    assert M.unobservable_dimension(A, C) == 1
    assert M.pbh_unobservable(A, C, 0.0) == 1
    assert M.pbh_unobservable(A, C, -1.0) == 0


def test_mismatch_moves_the_poles_so_the_match_can_fail():
    base = SC.replace(reference=hover_reference())
    nominal = ClosedLoop("quad-io", base)
    heavy = ClosedLoop("quad-io", base, nominal.platform.with_mismatch(0.2))
    lin = heavy.linearize(heavy.hover_state(), 0.0)
    assert M.match_poles(nominal.designed.poles, np.linalg.eigvals(lin.A)).error > 1e-2


def test_cluster_match_of_a_defective_pole():
    # (s + 2)^3: computed eigenvalues scatter ~1e-5, their mean is exact
    J = np.array([[-2.0, 1.0, 0.0], [0.0, -2.0, 1.0], [0.0, 0.0, -2.0]])
    T = np.array([[1.0, 2.0, 0.5], [0.3, 1.0, -1.0], [2.0, 0.1, 1.0]])
    A = T @ J @ np.linalg.inv(T)
    match = M.match_poles(np.full(3, -2.0), np.linalg.eigvals(A))
    assert match.error < 1e-12
    shifted = M.match_poles(np.full(3, -2.0), np.linalg.eigvals(A) + 1e-3)
    assert shifted.error == pytest.approx(1e-3, rel=1e-6)

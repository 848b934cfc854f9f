"""Every verdict against an independent computation: the status vocabulary, thrust feasibility
(both limits of every rotor), the plant-input margins' sign (loops built with python-control,
margins found by root-finding on the frequency response), the verification's verdict (an
unstable loop, a loop that is stable but below the margin minimums), the closed-loop check of
``export --verify``, the force law's thrust gain and the rotors' reaction-torque sign."""

from __future__ import annotations

import dataclasses
import math
import tomllib

import control
import numpy as np
import pytest
from scipy.optimize import brentq

from ioext_pin.engine.tracking import TrackingGains, characteristic_polynomial
from ioext_pin.export.verify import Deviation
from ioext_pin.linear.margins import channel_margins, margin_failures
from ioext_pin.linear.verification import is_stable, loop_verdict
from ioext_pin.platforms.model import bundled_platform, load_platform
from ioext_pin.sim.result import actuator_usage
from ioext_pin.sim.scenario import Limits
from ioext_pin.sim.status import (
    STATUS_KINDS,
    exit_code,
    failed,
    feasibility_status,
    singular_at,
    status_kind,
    stopped_by,
)


# -- the vocabulary ---------------------------------------------------------------------------
def test_every_status_starts_with_a_word_of_the_vocabulary() -> None:
    x, names = np.array([0.0, 0.0, 10.0, 0.1]), ("px", "py", "pz", "phi")
    statuses = {"completed": "completed",
                "diverged": "diverged at t = 1.000 s: non-finite state",
                "stopped": stopped_by("max_speed", 2.0, "speed 51 m/s > 50"),
                "singular": singular_at("Gamma", math.inf, 1e8, x, names, 0.0),
                "infeasible": "infeasible: rotor aux_y ...", "undefined": "undefined: no value"}
    assert set(statuses) == set(STATUS_KINDS)
    for word, status in statuses.items():
        assert status_kind(status) == word
        assert failed(status) == (word != "completed")
        assert exit_code([status]) == (0 if word == "completed" else 1)
    assert statuses["stopped"].startswith("stopped by limits.max_speed at t = 2.000 s")
    single = statuses["singular"]
    assert "cond(Gamma) = inf" in single and "phi 0.1" in single and "pz" not in single
    assert exit_code([]) == 0 and exit_code(["completed", statuses["singular"]]) == 1
    with pytest.raises(ValueError):
        status_kind("ok")


# -- feasibility ------------------------------------------------------------------------------
LIMITS = np.array([[0.0, 12.0], [0.0, 12.0], [-8.0, 8.0]])
NAMES = ("front", "rear", "aux_y")


def _usage(*columns: np.ndarray) -> list[dict]:
    return actuator_usage(np.column_stack(columns), LIMITS, NAMES)


def test_feasibility_reads_both_limits_of_the_legacy_rotors_and_the_auxiliary_ones() -> None:
    n = 1000
    hover = np.full(n, 5.0)
    aux = np.zeros(n)
    assert feasibility_status(_usage(hover, hover, aux), Limits()) is None
    # a legacy rotor demanded a NEGATIVE thrust (below thrust_min = 0) half of the run
    low = np.where(np.arange(n) < n // 2, -3.0, 5.0)
    usage = _usage(hover, low, aux)
    assert usage[1]["fraction_outside"] == 0.5 and usage[1]["excess"] == 3.0
    status = feasibility_status(usage, Limits())
    assert status is not None and status_kind(status) == "infeasible"
    assert "rotor rear" in status and "50.0 %" in status and "front" not in status
    # above thrust_max
    high = np.where(np.arange(n) < n // 4, 14.0, 5.0)
    assert "rotor front" in feasibility_status(_usage(high, hover, aux), Limits())
    # the auxiliary rotor 13.4 N against +-8 N (Scenario 2's wall push)
    push = np.where(np.arange(n) > n // 2, 13.4, 0.0)
    status = feasibility_status(_usage(hover, hover, push), Limits())
    assert "rotor aux_y" in status and "by up to 5.4 N" in status


def test_feasibility_tolerance_is_stated_and_settable() -> None:
    n = 1000
    hover, aux = np.full(n, 5.0), np.zeros(n)
    # 1 % of the run, 0.5 N beyond 12 N (4 % of the range): within the defaults
    brief = np.where(np.arange(n) < 10, 12.5, 5.0)
    assert feasibility_status(_usage(brief, hover, aux), Limits()) is None
    strict = dataclasses.replace(Limits(), max_thrust_outside_fraction=0.005)
    assert "rotor front" in feasibility_status(_usage(brief, hover, aux), strict)
    # one sample far beyond (excess 50 % of the range) is infeasible however short
    spike = np.where(np.arange(n) == 3, 18.0, 5.0)
    assert "rotor front" in feasibility_status(_usage(spike, hover, aux), Limits())
    loose = dataclasses.replace(Limits(), max_thrust_excess=0.6)
    assert feasibility_status(_usage(spike, hover, aux), loose) is None


# -- margins: python-control loops with margins found independently ----------------------------
def _third_order(k: float) -> control.StateSpace:
    """``L(s) = k / (s (s + 1) (s + 2))``."""
    return control.ss(control.tf([k], [1.0, 3.0, 2.0, 0.0]))


def _independent_margins(k: float) -> tuple[float, float]:
    """Gain margin (dB) and phase margin (deg) of :func:`_third_order` from its frequency
    response in closed form: phase ``-90 - atan(w) - atan(w / 2)`` deg, ``|L| = k / (w
    sqrt(1 + w^2) sqrt(4 + w^2))``; phase crossover at ``w = sqrt(2)`` (|L| = k / 6)."""
    mag = lambda w: k / (w * math.sqrt(1 + w * w) * math.sqrt(4 + w * w))  # noqa: E731
    wc = brentq(lambda w: math.log(mag(w)), 1e-6, 1e3)
    phase = -90.0 - math.degrees(math.atan(wc)) - math.degrees(math.atan(wc / 2))
    return 20 * math.log10(6.0 / k), 180.0 + phase


@pytest.mark.parametrize("k", [0.5, 1.0, 4.0, 10.0, 100.0])
def test_margins_match_the_closed_form_with_their_sign(k: float) -> None:
    gm_db, pm = _independent_margins(k)
    m = channel_margins(_third_order(k))
    assert m["gain_margin_db"] == pytest.approx(gm_db, rel=1e-6, abs=1e-9)
    assert m["phase_margin_deg"] == pytest.approx(pm, rel=1e-5, abs=1e-6)
    assert (pm < 0) == (k > 6.0)                 # k = 10: the loop is unstable, PM < 0
    assert (pm < -30.0) == (k == 100.0)          # |PM| above the minimum, PM itself below
    failures = margin_failures({"channels": {"v1_vx": m}})
    assert bool(failures) == (abs(gm_db) < 6.0 or pm < 30.0)
    if pm < 0:
        assert any("phase margin -" in f for f in failures)


def test_positive_margins_pass_and_minimums_are_settable() -> None:
    m = channel_margins(_third_order(0.5))      # GM 21.6 dB, PM 68 deg
    assert margin_failures({"channels": {"c": m}}) == []
    assert margin_failures({"channels": {"c": m}}, min_phase_margin_deg=80.0)
    assert margin_failures({"channels": {"c": m}}, min_gain_margin_db=25.0)


# -- the verification's verdict ---------------------------------------------------------------
TOLERANCES = {"match": 1e-6, "crosscheck": 1e-5, "min_gain_margin_db": 6.0,
              "min_phase_margin_deg": 30.0}


def _loop(max_re: float, k: float = 0.5) -> dict:
    return {"nominal_max_real_part": max_re, "match_error": 1e-9,
            "points": [{"label": "hover", "match_error": 1e-9}], "crosscheck_error": 1e-8,
            "plant_input_margins": {"channels": {"v1_vx": channel_margins(_third_order(k))}}}


def test_an_unstable_nominal_loop_is_failed() -> None:
    assert is_stable(-0.1) and not is_stable(0.0) and not is_stable(0.5)
    assert not is_stable(math.nan)
    verdict = loop_verdict({"quad-io": _loop(0.5)}, TOLERANCES)
    assert not verdict["passed"] and not verdict["stable"]
    assert "unstable" in verdict["reasons"][0]
    assert loop_verdict({"quad-io": _loop(-2.0)}, TOLERANCES)["passed"]


def test_a_stable_loop_below_the_margin_minimums_is_failed() -> None:
    verdict = loop_verdict({"quad-io": _loop(-2.0, k=4.0)}, TOLERANCES)   # GM 3.5 dB
    assert verdict["stable"] and not verdict["passed"]
    assert "gain margin +3.52 dB" in verdict["reasons"][0]
    bad_match = _loop(-2.0) | {"match_error": 1e-3}
    assert not loop_verdict({"quad-io": bad_match}, TOLERANCES)["passed"]


# -- export --verify -------------------------------------------------------------------------
def test_export_verify_fails_on_a_closed_loop_that_did_not_complete() -> None:
    ok = Deviation("scenario1", 100, 0, 0, 0.0, 0.0, 1e-9, "closed loop", 0.01, "completed")
    assert ok.passed and ok.verdict == "ok"
    for status in ("diverged at t = 0.000 s: non-finite state",
                   "singular at t = 0.000 s: cond(Gamma) = inf > limits.max_condition = 1e+08",
                   "stopped by limits.max_attitude_deg at t = 0.120 s: |theta| = 85.4 deg"):
        bad = dataclasses.replace(ok, run_status=status)
        assert not bad.passed and bad.to_dict()["passed"] is False
        assert bad.verdict.startswith("FAILED: the closed loop is " + status.split()[0])
    # a run that flew but asked more thrust than a rotor has: agreement holds, the verdict says so
    pushed = dataclasses.replace(ok, run_status="infeasible: rotor aux_y demanded 13.4 N")
    assert pushed.passed and pushed.verdict.startswith("ok (note: the scenario is infeasible")
    assert not dataclasses.replace(pushed, max_rel=1e-6).passed
    assert Deviation("replay", 10, 0, 0, 0.0, 0.0, 1e-12).passed        # open loop: no run


# -- the force law's thrust gain ----------------------------------------------------------------
def test_force_task_thrust_gain_is_thrust_factor_times_the_vz_s2_coefficient() -> None:
    from ioext_pin.sim.scenario import load_scenario
    from ioext_pin.sim.simulation import build_controller
    from ioext_pin.studies.paper import force_task_scenario

    scenario = force_task_scenario(load_scenario("scenario2"))
    controller = build_controller("quad-io", scenario)
    names = controller.gains.output_names
    # distinct gains per output and per order: a wrong index or output gives another number
    gains = [[float(10 * i + j + 1) for j in range(len(g))]
             for i, g in enumerate(controller.gains.gains)]
    controller = dataclasses.replace(controller, gains=TrackingGains(names, gains))
    poly = characteristic_polynomial(gains[names.index("vz")])    # s^3 + L2 s^2 + L1 s + L0
    factor = scenario.reference.thrust_factor
    assert controller.thrust_gain() == pytest.approx(factor * poly[1], rel=1e-15)
    # the force loop s^3 + L2 s^2 + L1 s + L1 k_T is then Hurwitz for thrust_factor in (0, 1)
    loop = [1.0, poly[1], poly[2], poly[2] * controller.thrust_gain()]
    assert np.all(np.roots(loop).real < 0)


# -- the rotors' reaction torque ---------------------------------------------------------------
@pytest.mark.parametrize("name", ["quad_io", "quad_io_single"])
def test_pure_yaw_torque_speeds_up_the_rotors_whose_reaction_is_plus_z(name: str) -> None:
    """A rotor spinning clockwise seen from above (angular velocity along -z) is slowed by air
    drag along +z; its motor drives it along -z and the airframe feels the reaction along +z.
    So a pure +tau_z from the mixer must raise the thrust (speed) of the rotors declared
    ``spin = "cw"`` and lower the ``ccw`` ones -- read from the file's text, not the model."""
    path = bundled_platform(name)
    declared = [r["spin"] for r in tomllib.loads(path.read_text())["legacy_rotors"]]
    platform = load_platform(path)
    delta = platform.mixer() @ np.array([0.0, 0.0, 0.0, 0.1])
    assert np.all(delta[[s == "cw" for s in declared]] > 0)
    assert np.all(delta[[s == "ccw" for s in declared]] < 0)
    # and the plant's own wrench of that change is +tau_z and nothing else
    wrench = platform.legacy_allocation() @ delta
    assert wrench[3] == pytest.approx(0.1, rel=1e-12)
    assert np.allclose(wrench[:3], 0.0, atol=1e-12)

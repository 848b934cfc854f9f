"""The whole linear verification of ``ioext verify``: numbers (JSON-ready) and arrays for the plots.

Loops analysed (all built by :class:`~ioext_pin.linear.loop.ClosedLoop` from the simulator):
``"quad-io"`` (paper gains), ``"quad-io+integral"`` (integral action on every output) and
``"quad"`` (commercial platform alone, internal gains). For each: the designed error poles and
damping, the exact linearization in error coordinates at hover and at points of the noise-free
Scenario-1 trajectory (states from :func:`ioext_pin.sim.simulate`), the pole match,
the finite-difference cross-check (``control.linearize`` of ``nlsys`` / ``error_nlsys``), the
remaining modes with their observability, and the robustness study (mass and inertia mismatch,
steady-state error predicted vs simulated). Then the tip-velocity zeros of both platforms.

The controllers (and every linearization's error coordinates) are built from the MODEL platform
the user names; the TRUE plant defaults to the same platform (the exact-model check) and may be
another one (a model mismatch). Verdict: ``passed`` when every loop matches its designed poles
to ``MATCH_TOL`` at every point, the finite-difference cross-check agrees to ``CROSSCHECK_TOL``,
every loop is stable at the nominal parameters and its plant-input gain and phase margins at
hover meet the minimums (:func:`~ioext_pin.linear.margins.margin_failures`, defaults 6 dB and 30
deg); otherwise ``reasons`` says which loop failed which test. A design singular at the hover
trim is FAILED before any loop is built (``status``: ``singular at hover: ...``). An unstable
loop still gets its report (no mismatch study: it is already unstable).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import control
import numpy as np

from ioext_pin.linear import modes as M
from ioext_pin.linear import robustness as R
from ioext_pin.linear.loop import ClosedLoop, hover_reference
from ioext_pin.linear.margins import (MIN_GAIN_MARGIN_DB, MIN_PHASE_MARGIN_DEG,
                                      closed_loop_system, margin_failures, plant_input_margins,
                                      sensitivity_curves)
from ioext_pin.linear.tolerance import tolerance_summary
from ioext_pin.linear.zeros import tip_zeros
from ioext_pin.platforms.model import Platform, bundled_platform, load_platform
from ioext_pin.platforms.model import platform_path as resolve_platform
from ioext_pin.sim.scenario import load_scenario
from ioext_pin.sim.setup import Setup, resolve
from ioext_pin.engine.tracking import characteristic_polynomial

__all__ = ["verify", "loop_verdict", "is_stable", "LOOPS", "MATCH_TOL", "CROSSCHECK_TOL",
           "TRAJECTORY_TIMES", "crosscheck"]

#: loop label -> (controller kind, integral action)
LOOPS: dict[str, tuple[str, bool]] = {"quad-io": ("quad-io", False),
                                      "quad-io+integral": ("quad-io", True),
                                      "quad": ("quad", False)}
MATCH_TOL = 1e-6
CROSSCHECK_TOL = 1e-5
#: finite-difference step of the cross-check (control.linearize's default)
FD_STEP = 1e-6
TRAJECTORY_TIMES = (0.0, 5.0, 10.0, 20.0, 30.0)
STEADY_DM = (-0.2, -0.1, 0.1, 0.2)
TIP_HEIGHTS = (-0.2, -0.1, 0.1, 0.2)


def _relative_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


def _central(sys: control.NonlinearIOSystem, x: np.ndarray, t: float,
             step: float) -> control.StateSpace:
    """``control.linearize`` with steps ``+step`` and ``-step`` averaged: central differences."""
    fwd = control.linearize(sys, x, [0.0], t=t, eps=step)
    bwd = control.linearize(sys, x, [0.0], t=t, eps=-step)
    return control.StateSpace(0.5 * (fwd.A + bwd.A), 0.5 * (fwd.B + bwd.B),
                              0.5 * (fwd.C + bwd.C), 0.5 * (fwd.D + bwd.D))


def crosscheck(loop: ClosedLoop, X: np.ndarray, t: float, *,
               step: float = FD_STEP) -> dict[str, float]:
    """Finite differences (``control.linearize`` of :meth:`ClosedLoop.nlsys` and
    :meth:`ClosedLoop.error_nlsys`, steps ``+-step`` averaged, i.e. central differences) vs
    CasADi AD at ``(X, t)``: relative max-norm errors of ``dF/dX`` (state chart) and of
    ``A_xi``, ``b_xi``, ``C_xi`` (error coordinates)."""
    FX, _ = loop.jacobian(X, t)
    fd = _central(loop.nlsys(), X, t, step)
    lin = loop.linearize(X, t)
    xi, _ = loop.coordinates(X, t)
    fde = _central(loop.error_nlsys(X, t), xi, t, step)
    return {"F_X": _relative_error(fd.A, FX), "A_xi": _relative_error(fde.A, lin.A),
            "b_xi": _relative_error(fde.B, lin.b), "C_xi": _relative_error(fde.C, lin.C)}


def _trajectory(scenario: Setup, kind: str) -> tuple[np.ndarray, np.ndarray, str]:
    """States of the noise-free Scenario-1 run at :data:`TRAJECTORY_TIMES` (those reached) and
    the run's status."""
    from ioext_pin.sim.simulation import simulate

    run = simulate(scenario.replace(noise=False, ref_perturbation=False,
                                    duration=max(TRAJECTORY_TIMES)), controller=kind)
    idx = [int(np.argmin(np.abs(run.t - t))) for t in TRAJECTORY_TIMES if t <= run.t_end]
    return run.t[idx], run.x[idx], run.status


def _loop_report(label: str, kind: str, integral: bool, scenario: Setup, platform: Platform,
                 progress: Callable[[str], None], quick: bool, seed: int = 0
                 ) -> tuple[dict[str, Any], dict[str, Any]]:
    base = scenario.replace(integral=integral)
    hover = ClosedLoop(kind, base.replace(reference=hover_reference()), platform)
    moving = ClosedLoop(kind, base, platform)
    designed = hover.designed.poles
    progress(f"{label}: linearizing")
    X0 = hover.hover_state()
    points = [hover.linearize(X0, 0.0, label="hover")]
    times, states, trajectory_status = _trajectory(base, kind)
    nz = moving.law.n_integral
    for t, x in zip(times, states):
        X = np.concatenate([x, np.zeros(nz)])
        points.append(moving.linearize(X, float(t), label=f"scenario1 t = {t:g} s"))
    rows: list[dict[str, Any]] = []
    for lin in points:
        match = M.match_poles(designed, np.linalg.eigvals(lin.A))
        ne = lin.n_error
        rows.append({"label": lin.label, "t": lin.t, "match_error": match.error,
                     "match_spread": match.spread,
                     "structure_error": float(np.max(np.abs(lin.A[:ne, :ne]
                                                            - hover.designed.system.A))),
                     "poles": M.complex_pairs(lin.poles)})
    hover_lin = points[0]
    hover_system = closed_loop_system(hover, X0)
    margins = plant_input_margins(hover_system)
    hover_match = M.match_poles(designed, np.linalg.eigvals(hover_lin.A))
    modes = M.remaining_modes(hover_lin, hover_match, hover.state_names)
    progress(f"{label}: finite-difference cross-check")
    later = points[2] if len(points) > 2 else points[-1]
    checks = {"hover": crosscheck(hover, X0, 0.0),
              "trajectory": crosscheck(moving, later.X, later.t)}
    nominal_max_re = float(np.max(R.mismatch_poles(hover).real))
    stable = is_stable(nominal_max_re)
    if stable:
        progress(f"{label}: robustness")
        robustness, migration = _robustness(hover, base, kind, quick, seed)
    else:
        progress(f"{label}: unstable at the nominal parameters, no mismatch study")
        robustness = {"skipped": f"the nominal loop is unstable (max Re {nominal_max_re:.3g} "
                                 f">= 0)"}
        migration = {"dm": np.zeros(0), "mass_poles": np.zeros((0, hover.n), complex),
                     "norms": np.zeros(0), "inertia_poles": np.zeros((0, 0, hover.n), complex),
                     "dm_extended": np.zeros(0), "max_re_extended": np.zeros(0), "steady": []}
    report = {
        "controller": kind, "integral": integral,
        "designed_poles": M.complex_pairs(designed),
        "damping": hover.designed.damping(),
        "designed_polynomials": {n: characteristic_polynomial(g, li).tolist() for n, g, li in
                                 zip(hover.gains.output_names, hover.gains.gains,
                                     hover.gains.integral)},
        "linearization_poles": M.complex_pairs(hover_lin.poles),
        "points": rows,
        "match_error": max(r["match_error"] for r in rows),
        "structure_error": max(r["structure_error"] for r in rows),
        "crosscheck": checks,
        "crosscheck_error": max(max(c.values()) for c in checks.values()),
        "remaining_modes": [m.to_dict() for m in modes],
        "unobservable_modes": [m.to_dict() for m in modes if m.unobservable],
        "unobservable_dimension_pbh": sum(m.dimension for m in modes if m.unobservable),
        "unobservable_dimension_obsv": M.unobservable_dimension(hover_lin.A, hover_lin.C),
        "nominal_max_real_part": nominal_max_re,
        "stable": stable,
        "trajectory_status": trajectory_status,
        "robustness": robustness,
        "plant_input_margins": margins,
    }
    arrays = {"designed": designed, "points": [lin.poles for lin in points],
              "point_labels": [lin.label for lin in points], "responses": hover.designed,
              "sensitivity": sensitivity_curves(hover_system, margins), **migration}
    return report, arrays


def _robustness(hover: ClosedLoop, base: Setup, kind: str,
                quick: bool, seed: int = 0) -> tuple[dict[str, Any], dict[str, Any]]:
    """Mass and inertia mismatch of a loop stable at the nominal parameters: pole migration,
    stability boundaries, steady-state vz error predicted / at equilibrium / simulated."""
    from ioext_pin.errors import SingularityError
    from ioext_pin.sim.simulation import random_symmetric_direction

    dms = np.linspace(-0.5, 0.5, 5 if quick else 21)
    mass_poles = R.mass_migration(hover, dms)
    f = lambda s: R.max_real_part(hover, s)  # noqa: E731
    grid = 5 if quick else 21
    boundary = R.stability_boundary(f, -0.5, 0.5, grid=grid)
    extended = R.stability_boundary(f, -0.95, 0.95, grid=grid)
    rng = np.random.default_rng(seed)
    directions = np.array([random_symmetric_direction(rng) for _ in range(2 if quick else 6)])
    norms = np.linspace(0.0, 0.5, 3 if quick else 11)
    inertia_poles = R.inertia_migration(hover, norms, directions)
    vz = hover.output_names.index("vz")
    steady = []
    for dm in STEADY_DM[1:3] if quick else STEADY_DM:
        try:
            simulated: float | None = float(R.simulated_steady_state_error(base, kind, dm)[vz])
        except SingularityError:
            simulated = None                 # the run did not complete (recorded as null)
        steady.append({"delta_m": dm,
                       "predicted": float(R.predicted_steady_state_error(hover, dm)[vz]),
                       "equilibrium": float(R.equilibrium_steady_state_error(hover, dm)[vz]),
                       "simulated": simulated})
    extended_dm = np.linspace(-0.95, 0.95, 9 if quick else 39)
    report = {
        "mass_mismatch_boundary": boundary.to_dict(),
        "mass_mismatch_boundary_extended": extended.to_dict(),
        "inertia_mismatch": {"norms": norms.tolist(), "directions": directions.tolist(),
                             "seed": seed, "max_real_part": float(np.max(inertia_poles.real)),
                             "stable": bool(np.max(inertia_poles.real) < 0.0)},
        "steady_state_vz": steady,
    }
    arrays = {"dm": dms, "mass_poles": mass_poles, "norms": norms,
              "inertia_poles": inertia_poles, "dm_extended": extended_dm,
              "max_re_extended": np.array([f(float(s)) for s in extended_dm]), "steady": steady}
    return report, arrays


def is_stable(max_real_part: float) -> bool:
    """A loop is stable at its nominal parameters when its poles' largest real part (1/s) is
    strictly negative (a NaN is not)."""
    return bool(max_real_part < 0.0)


def loop_verdict(loops: dict[str, dict[str, Any]],
                 tolerances: dict[str, float]) -> dict[str, Any]:
    """``{"stable", "passed", "reasons"}`` of the loop reports ``loops`` (each with
    ``nominal_max_real_part``, ``match_error``, ``points``, ``crosscheck_error`` and
    ``plant_input_margins``; its ``margin_failures`` is filled in): ``passed`` when no loop is
    unstable (:func:`is_stable`), unmatched beyond ``tolerances["match"]``, cross-checked
    beyond ``tolerances["crosscheck"]`` or below the margin minimums."""
    reasons = []
    for label, r in loops.items():
        if not is_stable(r["nominal_max_real_part"]):
            reasons.append(f"loop {label} is unstable at the nominal parameters (max Re "
                           f"{r['nominal_max_real_part']:.3g} >= 0)")
        if not r["match_error"] <= tolerances["match"]:
            worst = max(r["points"], key=lambda row: row["match_error"])
            reasons.append(f"loop {label}: designed poles not matched (error "
                           f"{r['match_error']:.3g} > {tolerances['match']:g}, worst at "
                           f"{worst['label']})")
        if not r["crosscheck_error"] <= tolerances["crosscheck"]:
            reasons.append(f"loop {label}: finite differences disagree with AD (relative error "
                           f"{r['crosscheck_error']:.3g} > {tolerances['crosscheck']:g})")
        r["margin_failures"] = margin_failures(
            r["plant_input_margins"], min_gain_margin_db=tolerances["min_gain_margin_db"],
            min_phase_margin_deg=tolerances["min_phase_margin_deg"])
        reasons += [f"loop {label}: plant-input {line}" for line in r["margin_failures"]]
    return {"stable": all(is_stable(r["nominal_max_real_part"]) for r in loops.values()),
            "passed": not reasons, "reasons": reasons}


def _singular_report(scenario: Setup, model: Platform, plant: Platform, reason: str,
                     quick: bool, tolerances: dict[str, float]) -> dict[str, Any]:
    """The report of a design whose decoupling matrix is singular at the hover trim: no loop
    can be built there (the compensator is undefined), the verdict is FAILED, ``singular``."""
    from ioext_pin.sim.model import platform_record

    return {"platform": str(scenario.paths["platform"]), "plant": str(scenario.paths["plant"]),
            "model_platform": platform_record(model), "plant_platform": platform_record(plant),
            "status": reason, "loops": {}, "tolerances": tolerances, "stable": False,
            "quick": quick, "passed": False, "reasons": [f"the design is {reason}"]}


def verify(platform_path: str | Path | None = None, plant_path: str | Path | None = None, *,
           quick: bool = False, progress: Callable[[str], None] = lambda message: None,
           seed: int = 0, min_gain_margin_db: float = MIN_GAIN_MARGIN_DB,
           min_phase_margin_deg: float = MIN_PHASE_MARGIN_DEG
           ) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run the full verification; returns ``(report, arrays)`` (report JSON-ready).

    Parameters
    ----------
    platform_path : the MODEL platform file the controllers are built from (default: the
        bundled nominal Quad-IO).
    plant_path : the TRUE plant's platform file (default: the model's own, the exact-model
        check; another platform is a model mismatch).
    quick : coarse robustness grids (smoke runs and tests); the pole match, cross-check, modes
        and zeros are the same.
    progress : called with a short message before each stage.
    seed : seed of the random inertia-mismatch directions (recorded in the report).
    min_gain_margin_db, min_phase_margin_deg : minimum plant-input margins of every loop at
        hover (:func:`~ioext_pin.linear.margins.margin_failures`; dB both ways, deg).

    Notes
    -----
    A design whose Γ or internal A is singular at the hover trim
    (:func:`~ioext_pin.engine.hover_trim.hover_singularity`) gets a report with ``passed``
    False, ``status`` ``"singular at hover: ..."`` and no loops (nothing can be linearized).
    """
    from ioext_pin.engine.hover_trim import hover_singularity
    from ioext_pin.sim.model import platform_record

    written = load_scenario("scenario1")
    if platform_path is not None:
        written = written.replace(platform=str(resolve_platform(platform_path)))
    if plant_path is not None:
        written = written.replace(plant=str(resolve_platform(plant_path)))
    scenario = resolve(written)
    model, plant = scenario.platform, scenario.plant
    tolerances = {"match": MATCH_TOL, "crosscheck": CROSSCHECK_TOL,
                  "min_gain_margin_db": float(min_gain_margin_db),
                  "min_phase_margin_deg": float(min_phase_margin_deg)}
    singular = hover_singularity(scenario.model.problem)
    if singular is not None:
        progress(f"the design is {singular}")
        return _singular_report(scenario, model, plant, singular, quick, tolerances), {}
    loops, arrays = {}, {}
    for label, (kind, integral) in LOOPS.items():
        loops[label], arrays[label] = _loop_report(label, kind, integral, scenario, plant,
                                                   progress, quick, seed)
    progress("motor lag and command delay tolerated at hover (linearized)")
    tolerance = tolerance_summary(scenario)
    progress("zeros of the tip-velocity task")
    tool, tip_source = _tool_platform(model, plant)
    tip = tool.tip
    assert tip is not None  # _tool_platform gives a platform with a tool tip
    problem = scenario.model.problem
    zeros = {kind: tip_zeros(problem, tool, kind) for kind in ("quad", "quad-io")}
    sweep = {}
    for dz in TIP_HEIGHTS:
        moved = dataclasses.replace(tool, tip=np.array([tip[0], tip[1], dz]))
        sweep[f"{dz:g}"] = {k: tip_zeros(problem, moved, k) for k in ("quad", "quad-io")}
    main = loops["quad-io"]
    match_error = max(r["match_error"] for r in loops.values())
    cross = max(r["crosscheck_error"] for r in loops.values())
    verdict = loop_verdict(loops, tolerances)
    report = {
        "platform": str(scenario.paths["platform"]),
        "plant": str(scenario.paths["plant"]),
        "model_platform": platform_record(model),
        "plant_platform": platform_record(plant),
        "designed_poles": main["designed_poles"],
        "linearization_poles": main["linearization_poles"],
        "match_error": match_error,
        "crosscheck_error": cross,
        "unobservable_modes": main["unobservable_modes"],
        "robustness": main["robustness"],
        "zeros": {k: z.to_dict() for k, z in zeros.items()},
        "zeros_tip": tip.tolist(),
        "zeros_platform": str(tool.platform_file),
        "zeros_tip_source": tip_source,
        "zeros_tip_height_sweep": {dz: {k: z.to_dict() for k, z in entry.items()}
                                   for dz, entry in sweep.items()},
        "loops": loops,
        "lag_and_delay_tolerated": tolerance,
        "tolerances": tolerances,
        "quick": quick,
        **verdict,
    }
    arrays["zeros"] = zeros
    arrays["zeros_sweep"] = sweep
    return report, arrays


def _tool_platform(model: Platform, plant: Platform) -> tuple[Platform, str]:
    """The model platform with the tool tip of the tip-velocity task: the model's tool, else
    the plant's, else the bundled tool's tip ([0, 0.5, 0] m) as an example task."""
    if model.tip is not None:
        return model, "model"
    if plant.tip is not None:
        return dataclasses.replace(model, tip=np.array(plant.tip)), "plant"
    example = load_platform(bundled_platform("quad_io_tool"))
    return dataclasses.replace(model, tip=np.array(example.tip)), "bundled quad_io_tool (example)"
